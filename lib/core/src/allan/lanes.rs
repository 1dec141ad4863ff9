//! The overlapping ADEV's inner loop, Σ_i (base + ((a_i − 2b_i) + c_i))², on the widest vectors the
//! processor has (AVX-512 or AVX2, found at run time through `pulp`), else as plain code. Every
//! path does the same operations in the same order: term i goes to lane i mod 8, the terms after
//! the last whole eight to lane 0, the eight lanes are summed in one fixed tree, and each square is
//! rounded before it is added (no fused multiply-add). So the result is the same to the bit
//! whichever path runs; the plain code alone kept the processor's adders the bottleneck
//! (docs/benchmarks.md, "allan").

/// Which instructions the sums run on: chosen once per process.
#[derive(Debug, Clone, Copy)]
pub(super) enum Lanes {
    /// eight f64 in one AVX-512 register
    #[cfg(target_arch = "x86_64")]
    Avx512(pulp::x86::V4),
    /// eight f64 in two AVX2 registers
    #[cfg(target_arch = "x86_64")]
    Avx2(pulp::x86::V3),
    /// the compiler's code for the target's baseline
    Plain,
}

impl Lanes {
    /// The widest path this processor runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(simd) = pulp::x86::V4::try_new() {
                return Lanes::Avx512(simd);
            }
            if let Some(simd) = pulp::x86::V3::try_new() {
                return Lanes::Avx2(simd);
            }
        }
        Lanes::Plain
    }

    /// The path of this process (detected on first use).
    pub fn here() -> Self {
        static HERE: std::sync::OnceLock<Lanes> = std::sync::OnceLock::new();
        *HERE.get_or_init(Lanes::detect)
    }

    /// Σ_i (base + ((a_i − (b_i + b_i)) + c_i))² over equal-length stretches.
    #[inline]
    pub fn second_difference(self, a: &[f64], b: &[f64], c: &[f64], base: f64) -> f64 {
        let n = a.len();
        let (b, c) = (&b[..n], &c[..n]);
        let whole = n - n % 8;
        let mut lanes = match self {
            #[cfg(target_arch = "x86_64")]
            Lanes::Avx512(simd) => simd.vectorize(|| avx512(simd, a, b, c, base, whole)),
            #[cfg(target_arch = "x86_64")]
            Lanes::Avx2(simd) => simd.vectorize(|| avx2(simd, a, b, c, base, whole)),
            Lanes::Plain => plain(a, b, c, base, whole),
        };
        for i in whole..n {
            let d = term(a[i], b[i], c[i], base);
            lanes[0] += d * d;
        }
        ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]))
            + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]))
    }
}

/// One term: 1·a − 2·b + 1·c with the products left out (they are exact), plus the anchors.
#[inline(always)]
fn term(a: f64, b: f64, c: f64, base: f64) -> f64 {
    base + ((a - (b + b)) + c)
}

/// The eight lanes' sums of squares over the first `whole` terms (a multiple of 8).
#[inline(always)]
fn plain(a: &[f64], b: &[f64], c: &[f64], base: f64, whole: usize) -> [f64; 8] {
    let mut lanes = [0.0f64; 8];
    let chunks = a[..whole]
        .chunks_exact(8)
        .zip(b[..whole].chunks_exact(8))
        .zip(c[..whole].chunks_exact(8));
    for ((x, y), z) in chunks {
        for l in 0..8 {
            let d = term(x[l], y[l], z[l], base);
            lanes[l] += d * d;
        }
    }
    lanes
}

/// Eight f64 of `s` from `i` on.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn eight(s: &[f64], i: usize) -> [f64; 8] {
    s[i..i + 8].try_into().expect("eight values")
}

/// [`plain`] in one AVX-512 register of eight lanes.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn avx512(
    simd: pulp::x86::V4,
    a: &[f64],
    b: &[f64],
    c: &[f64],
    base: f64,
    whole: usize,
) -> [f64; 8] {
    use pulp::f64x8;
    let load = |s: &[f64], i: usize| -> f64x8 { pulp::cast(eight(s, i)) };
    let base = simd.splat_f64x8(base);
    let mut acc = simd.splat_f64x8(0.0);
    for i in (0..whole).step_by(8) {
        let (x, y, z) = (load(a, i), load(b, i), load(c, i));
        let d = simd.add_f64x8(
            base,
            simd.add_f64x8(simd.sub_f64x8(x, simd.add_f64x8(y, y)), z),
        );
        acc = simd.add_f64x8(acc, simd.mul_f64x8(d, d));
    }
    pulp::cast(acc)
}

/// [`plain`] in two AVX2 registers: lanes 0–3 and 4–7.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn avx2(simd: pulp::x86::V3, a: &[f64], b: &[f64], c: &[f64], base: f64, whole: usize) -> [f64; 8] {
    use pulp::f64x4;
    let halves = |s: &[f64], i: usize| -> [f64x4; 2] { pulp::cast(eight(s, i)) };
    let base = simd.splat_f64x4(base);
    let mut acc = [simd.splat_f64x4(0.0); 2];
    for i in (0..whole).step_by(8) {
        let (x, y, z) = (halves(a, i), halves(b, i), halves(c, i));
        for h in 0..2 {
            let e = simd.sub_f64x4(x[h], simd.add_f64x4(y[h], y[h]));
            let d = simd.add_f64x4(base, simd.add_f64x4(e, z[h]));
            acc[h] = simd.add_f64x4(acc[h], simd.mul_f64x4(d, d));
        }
    }
    pulp::cast(acc)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stretches of `n` values with mixed magnitudes, from a seed.
    fn stretch(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let u = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                u * 10f64.powi((i % 7) as i32 - 3)
            })
            .collect()
    }

    /// The reference: the loop written out term by term, lane i mod 8.
    fn reference(a: &[f64], b: &[f64], c: &[f64], base: f64) -> f64 {
        let mut lanes = [0.0f64; 8];
        let whole = a.len() - a.len() % 8;
        for i in 0..a.len() {
            let d = base + ((a[i] - (b[i] + b[i])) + c[i]);
            lanes[if i < whole { i % 8 } else { 0 }] += d * d;
        }
        ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]))
            + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]))
    }

    fn every_path() -> Vec<Lanes> {
        let mut paths = vec![Lanes::Plain];
        #[cfg(target_arch = "x86_64")]
        {
            paths.extend(pulp::x86::V4::try_new().map(Lanes::Avx512));
            paths.extend(pulp::x86::V3::try_new().map(Lanes::Avx2));
        }
        paths
    }

    #[test]
    fn every_path_gives_the_reference_bits() {
        let (a, b, c) = (stretch(1100, 1), stretch(1100, 2), stretch(1100, 3));
        for lanes in every_path() {
            for n in (0..40).chain([255, 1021, 1024, 1100]) {
                for base in [0.0, 1.5e-3, -2.75e2] {
                    let got = lanes.second_difference(&a[..n], &b[..n], &c[..n], base);
                    let want = reference(&a[..n], &b[..n], &c[..n], base);
                    assert_eq!(
                        got.to_bits(),
                        want.to_bits(),
                        "{lanes:?}, n = {n}, base = {base}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_process_runs_the_widest_path() {
        let here = Lanes::here();
        #[cfg(target_arch = "x86_64")]
        match pulp::x86::V4::try_new() {
            Some(_) => assert!(matches!(here, Lanes::Avx512(_)), "{here:?}"),
            None if pulp::x86::V3::try_new().is_some() => {
                assert!(matches!(here, Lanes::Avx2(_)), "{here:?}")
            }
            None => assert!(matches!(here, Lanes::Plain), "{here:?}"),
        }
        #[cfg(not(target_arch = "x86_64"))]
        assert!(matches!(here, Lanes::Plain));
    }
}
