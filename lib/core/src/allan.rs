//! Allan-type deviations of rate (frequency) data (seed 3.3.3, eqs. (3.12)–(3.15); NIST SP 1065).
//!
//! All estimators work on the prefix sums `S_k = Σ_{i<k} (y_i − c)` of the centred signal, so one
//! pass over the data serves every τ and each τ costs O(N). To keep full accuracy over 10⁸ samples
//! the prefix sums are stored *block-anchored*: `S_k = A_b + s_k` with an exact double-double anchor
//! `A_b = S_{bB}` per block of `B = 1024` samples and a local f64 prefix `s_k` within the block.
//! The rounding error of a window sum is then bounded by the block length, not by N (a plain f64
//! cumulative sum of an accelerometer's 9.81 m/s² over 10⁸ samples loses about 10⁻³ m/s² —
//! `tests::block_anchored_sums_keep_full_accuracy_over_1e8_samples` shows both).
//!
//! Estimators, with τ = m·τ0, y the rate samples (N of them) and x = τ0·S the phase (N + 1 points):
//! - `Adev` — the seed's (3.13)–(3.14): non-overlapping cluster means ȳ_i over l = ⌊N/m⌋ clusters,
//!   σ² = Σ_{i=1}^{l−1} (ȳ_{i+1} − ȳ_i)² / (2(l − 1));
//! - `Oadev` — fully overlapping (IEEE Std 952 practice): σ² = Σ_j (x_{j+2m} − 2x_{j+m} + x_j)² /
//!   (2τ²(N − 2m + 1)), j = 0 … N − 2m;
//! - `Mdev` — modified Allan: σ² = Σ_j (Σ_{i=j}^{j+m−1} x_{i+2m} − 2x_{i+m} + x_i)² / (2m²τ²(N − 3m + 2));
//! - `Hdev` — Hadamard, non-overlapping (stride m): σ² = Σ_i (x_{i+3m} − 3x_{i+2m} + 3x_{i+m} − x_i)² / (6τ²M);
//! - `Ohdev` — Hadamard, overlapping (stride 1).
//!
//! Confidence intervals use equivalent degrees of freedom (edf) and the chi-square distribution
//! (68.3 % by default): `σ·sqrt(edf/χ²(1−p/2)) … σ·sqrt(edf/χ²(p/2))`. The edf assume white rate
//! noise (white FM), the noise that dominates short τ for MEMS sensors: for `Oadev` the formula of
//! Howe, Allan and Barnes (1981), edf = (3(N_x − 1)/(2m) − 2(N_x − 2)/N_x) · 4m²/(4m² + 5) with N_x = N + 1
//! phase points; for `Adev` the same formula at m = 1 applied to the l cluster means (white noise
//! stays white under averaging); for `Mdev`, `Hdev` and `Ohdev` the conservative count of
//! non-overlapping terms. Where another noise type dominates, the interval is approximate.

use crate::stats::chi2_quantile;

mod lanes;
use lanes::Lanes;

/// What a sum of squared differences does with each difference besides squaring it: the modified
/// deviation keeps them; where they are dropped, the second difference takes the vector path.
trait Terms {
    /// the differences are wanted
    const KEPT: bool;
    /// the next difference
    fn take(&mut self, d: f64);
}

/// The differences are not wanted.
struct Dropped;

impl Terms for Dropped {
    const KEPT: bool = false;
    #[inline(always)]
    fn take(&mut self, _: f64) {}
}

/// Each difference handed to a closure.
struct Kept<F>(F);

impl<F: FnMut(f64)> Terms for Kept<F> {
    const KEPT: bool = true;
    #[inline(always)]
    fn take(&mut self, d: f64) {
        (self.0)(d)
    }
}

/// Which deviation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// non-overlapping Allan deviation (the seed's, eq. 3.14)
    Adev,
    /// overlapping Allan deviation
    Oadev,
    /// modified Allan deviation
    Mdev,
    /// Hadamard deviation, non-overlapping
    Hdev,
    /// Hadamard deviation, overlapping
    Ohdev,
}

impl Kind {
    /// Name as used on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Kind::Adev => "adev",
            Kind::Oadev => "oadev",
            Kind::Mdev => "mdev",
            Kind::Hdev => "hdev",
            Kind::Ohdev => "ohdev",
        }
    }
    /// Parse a name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "adev" => Kind::Adev,
            "oadev" => Kind::Oadev,
            "mdev" => Kind::Mdev,
            "hdev" => Kind::Hdev,
            "ohdev" => Kind::Ohdev,
            _ => return None,
        })
    }
    /// Largest cluster size with at least one term for N samples.
    pub fn max_m(&self, n: usize) -> usize {
        match self {
            Kind::Adev | Kind::Oadev => n / 2,
            Kind::Mdev => (n + 1) / 3,
            Kind::Hdev | Kind::Ohdev => n / 3,
        }
    }
}

const SHIFT: u32 = 10;
const BLOCK: usize = 1 << SHIFT;
/// Terms per tile of the fused pass: 64 Ki terms = 512 KiB per stretch of prefix sums. Long
/// stretches keep the hardware prefetcher streaming; measured 25 % faster than 1 Ki-term tiles
/// on 5·10⁷ samples (docs/benchmarks.md).
const TILE: usize = BLOCK << 6;

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// Σ_i d_i² with d_i = `term`(a_i, b_i, c_i) over equal-length stretches, in eight lanes
/// (written with exact chunks so that the compiler sees no bounds checks and keeps the lanes in
/// vector registers); `f` sees every term.
#[inline(always)]
fn lanes3(
    a: &[f64],
    b: &[f64],
    c: &[f64],
    term: impl Fn(f64, f64, f64) -> f64,
    f: &mut impl FnMut(f64),
) -> f64 {
    const L: usize = 8;
    let n = a.len();
    let (b, c) = (&b[..n], &c[..n]);
    let mut lanes = [0.0f64; L];
    let (mut ia, mut ib, mut ic) = (a.chunks_exact(L), b.chunks_exact(L), c.chunks_exact(L));
    for ((x, y), z) in (&mut ia).zip(&mut ib).zip(&mut ic) {
        for l in 0..L {
            let d = term(x[l], y[l], z[l]);
            f(d);
            lanes[l] += d * d;
        }
    }
    for ((x, y), z) in ia
        .remainder()
        .iter()
        .zip(ib.remainder())
        .zip(ic.remainder())
    {
        let d = term(*x, *y, *z);
        f(d);
        lanes[0] += d * d;
    }
    ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]))
        + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]))
}

/// Σ_i (base + c0·a_i + c1·b_i + c2·c_i)² over equal-length stretches.
#[inline(always)]
fn kernel3(
    a: &[f64],
    b: &[f64],
    c: &[f64],
    base: f64,
    k: [f64; 3],
    f: &mut impl FnMut(f64),
) -> f64 {
    lanes3(
        a,
        b,
        c,
        |x, y, z| base + (k[0] * x + k[1] * y + k[2] * z),
        f,
    )
}

/// [`kernel3`] for the second difference (1, −2, 1), without the products: 1·a and −2·b are exact,
/// so `(a − (b + b)) + c` is bit for bit `1·a + (−2)·b + 1·c`, in four additions instead of three
/// products and two additions. This path hands each difference on (the modified deviation's);
/// the overlapping ADEV, which drops them, runs the same bits on vectors ([`Lanes`]).
#[inline(always)]
fn kernel_second_difference(
    a: &[f64],
    b: &[f64],
    c: &[f64],
    base: f64,
    f: &mut impl FnMut(f64),
) -> f64 {
    lanes3(a, b, c, |x, y, z| base + ((x - (y + y)) + z), f)
}

/// Builds a [`Prefix`] from a signal handed over piece by piece (the batches of a Parquet column
/// as they are read), so that memory holds the prefix sums and one piece, never the signal. The
/// first block is kept until it is complete (its mean is the centring constant); every sum is the
/// one of a single sequential pass, so the result is the same however the signal is cut. Whole
/// blocks of a piece are summed in parallel (each block's local sums start from 0 and do not
/// depend on the others; only the anchors are chained, in order), so the first touches of the
/// sums' memory are shared by the threads.
#[derive(Debug, Default)]
pub struct PrefixBuilder {
    /// the first block's samples, until the centring constant is known
    head: Vec<f64>,
    /// the centring constant, once the first block is complete
    c: Option<f64>,
    /// the sums' memory: the expected length, written up to `filled` (pushed past it)
    s: Vec<f64>,
    /// the sums written so far
    filled: usize,
    a_hi: Vec<f64>,
    a_lo: Vec<f64>,
    /// the sum so far of the current block
    local: f64,
    /// S at the current block's start, in double-double
    hi: f64,
    lo: f64,
}

impl PrefixBuilder {
    /// A builder for about `n` samples (memory for the sums is reserved once).
    pub fn with_capacity(n: usize) -> Self {
        Self::reusing(n, Vec::new())
    }

    /// [`PrefixBuilder::with_capacity`] writing into `buf`'s memory (its values overwritten; from
    /// [`Prefix::into_buffer`]): a caller analysing column after column touches fresh pages once.
    /// New memory is taken zeroed from the system, so its pages are first touched where the sums
    /// are written.
    pub fn reusing(n: usize, mut buf: Vec<f64>) -> Self {
        if buf.capacity() > n {
            buf.truncate(n + 1);
            buf.resize(n + 1, 0.0);
        } else {
            buf = vec![0.0; n + 1];
        }
        Self {
            s: buf,
            a_hi: Vec::with_capacity((n >> SHIFT) + 2),
            a_lo: Vec::with_capacity((n >> SHIFT) + 2),
            ..Default::default()
        }
    }

    /// The next samples of the signal.
    pub fn push(&mut self, xs: &[f64]) {
        if let Some(c) = self.c {
            self.feed(xs, c);
            return;
        }
        self.head.extend_from_slice(xs);
        if self.head.len() >= BLOCK {
            let head = std::mem::take(&mut self.head);
            let c = mean_of_first_block(&head);
            self.c = Some(c);
            self.feed(&head, c);
        }
    }

    /// The local sums of `xs`: the current block's rest, then the whole blocks that fit the
    /// reserved memory (in parallel), then what is left a block at a time; each new block's
    /// anchor is the running total.
    fn feed(&mut self, mut xs: &[f64], c: f64) {
        if self.filled & (BLOCK - 1) != 0 {
            xs = &xs[self.feed_block(xs, c)..];
        }
        let room = self.s.len().saturating_sub(self.filled);
        let whole = (xs.len().min(room) >> SHIFT) << SHIFT;
        if whole > 0 {
            self.feed_whole_blocks(&xs[..whole], c);
            xs = &xs[whole..];
        }
        while !xs.is_empty() {
            xs = &xs[self.feed_block(xs, c)..];
        }
    }

    /// The samples of `xs` up to the current block's end (a new block anchored first where one
    /// begins), one after the other; returns how many it took.
    fn feed_block(&mut self, xs: &[f64], c: f64) -> usize {
        let at = self.filled & (BLOCK - 1);
        if at == 0 {
            self.start_block();
        }
        let take = (BLOCK - at).min(xs.len());
        let end = self.filled + take;
        if self.s.len() < end {
            // past the reserved length
            self.s.resize(end, 0.0);
        }
        self.local = local_sums(&mut self.s[self.filled..end], &xs[..take], c, self.local);
        self.filled = end;
        take
    }

    /// Whole blocks (`xs` a multiple of the block, starting at a block, inside the reserved
    /// memory): each block's local sums in parallel, then the anchors in order.
    fn feed_whole_blocks(&mut self, xs: &[f64], c: f64) {
        use rayon::prelude::*;
        let first = self.filled;
        let out = &mut self.s[first..first + xs.len()];
        let totals: Vec<f64> = out
            .par_chunks_mut(BLOCK)
            .zip(xs.par_chunks(BLOCK))
            .map(|(o, x)| local_sums(o, x, c, 0.0))
            .collect();
        for (b, total) in totals.into_iter().enumerate() {
            self.filled = first + (b << SHIFT);
            self.start_block();
            self.local = total;
        }
        self.filled = first + xs.len();
    }

    /// Close the block before (its sum into the double-double total) and anchor the next.
    fn start_block(&mut self) {
        if self.filled > 0 {
            let (t, e) = two_sum(self.hi, self.local);
            let (h2, l2) = two_sum(t, self.lo + e);
            self.hi = h2;
            self.lo = l2;
        }
        self.a_hi.push(self.hi);
        self.a_lo.push(self.lo);
        self.local = 0.0;
    }

    /// The prefix sums S_0 … S_N.
    pub fn finish(mut self) -> Prefix {
        if self.c.is_none() {
            let head = std::mem::take(&mut self.head);
            let c = mean_of_first_block(&head);
            self.feed(&head, c);
        }
        let n = self.filled;
        if n.is_multiple_of(BLOCK) {
            // S_N starts a new block: its anchor, local part 0
            self.start_block();
        }
        self.s.truncate(n);
        self.s.push(self.local);
        Prefix {
            n,
            s: self.s,
            a_hi: self.a_hi,
            a_lo: self.a_lo,
        }
    }
}

/// Local prefix sums of `x − c` into `out`, continuing from `local` (0 at a block's start), and
/// the sum after the last.
fn local_sums(out: &mut [f64], x: &[f64], c: f64, mut local: f64) -> f64 {
    for (o, &v) in out.iter_mut().zip(x) {
        *o = local;
        local += v - c;
    }
    local
}

/// The mean of the first block's samples (of all when fewer), summed in order; 0 for none.
fn mean_of_first_block(y: &[f64]) -> f64 {
    let head = y.len().min(BLOCK);
    if head == 0 {
        return 0.0;
    }
    let mut sum = 0.0;
    for &x in &y[..head] {
        sum += x;
    }
    sum / head as f64
}

/// Block-anchored prefix sums of a centred signal (see the module doc).
#[derive(Debug, Clone)]
pub struct Prefix {
    n: usize,
    s: Vec<f64>,
    a_hi: Vec<f64>,
    a_lo: Vec<f64>,
}

impl Prefix {
    /// Prefix sums of `y − c` with c the mean of the first block (any constant cancels).
    pub fn new(y: &[f64]) -> Self {
        Self::from_chunks(&[y])
    }

    /// As [`Prefix::new`] for a signal held in consecutive pieces.
    pub fn from_chunks(chunks: &[&[f64]]) -> Self {
        let mut b = PrefixBuilder::with_capacity(chunks.iter().map(|c| c.len()).sum());
        for c in chunks {
            b.push(c);
        }
        b.finish()
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.n
    }

    /// The memory of the sums, for the next signal's [`PrefixBuilder::reusing`].
    pub fn into_buffer(self) -> Vec<f64> {
        self.s
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Σ_c coeff_c · A_{block(k_c)} in double-double, rounded to f64.
    #[inline]
    fn anchors(&self, idx: &[usize], coeffs: &[f64]) -> f64 {
        let (mut hi, mut lo) = (0.0, 0.0);
        for (&k, &c) in idx.iter().zip(coeffs) {
            let b = k >> SHIFT;
            // c is a small integer: c·a is exact up to one rounding, captured by mul_add
            let p = c * self.a_hi[b];
            let pe = c.mul_add(self.a_hi[b], -p);
            let (t, e) = two_sum(hi, p);
            hi = t;
            lo += e + pe + c * self.a_lo[b];
        }
        hi + lo
    }

    /// Σ over terms j = start, start + stride, … (count terms) of D_j², with
    /// D_j = Σ_c coeffs[c] · S_{j + c·m}.
    fn sum_sq(
        &self,
        coeffs: &[f64],
        m: usize,
        count: usize,
        stride: usize,
        terms: impl Terms,
    ) -> f64 {
        self.sum_sq_range(coeffs, m, 0, count, stride, terms)
    }

    /// As `sum_sq` over the terms t ∈ [t0, t1) (j = t·stride).
    #[inline(always)]
    fn sum_sq_range<T: Terms>(
        &self,
        coeffs: &[f64],
        m: usize,
        t0: usize,
        count: usize,
        stride: usize,
        mut terms: T,
    ) -> f64 {
        let nc = coeffs.len();
        let lanes = Lanes::here();
        let mut f = |d: f64| terms.take(d);
        let mut total = 0.0f64;
        let mut comp = 0.0f64;
        if stride == 1 {
            let mut j = t0;
            let end_all = count;
            let mut idx = [0usize; 4];
            while j < end_all {
                // the run of j over which no index crosses a block boundary
                let mut end = end_all;
                for c in 0..nc {
                    let k = j + c * m;
                    idx[c] = k;
                    let next = ((k >> SHIFT) + 1) << SHIFT;
                    end = end.min(j + (next - k));
                }
                let base = self.anchors(&idx[..nc], coeffs);
                let len = end - j;
                let mut acc = 0.0f64;
                match nc {
                    3 if coeffs == [1.0, -2.0, 1.0] => {
                        let (a, b, c) = (
                            &self.s[j..j + len],
                            &self.s[j + m..j + m + len],
                            &self.s[j + 2 * m..j + 2 * m + len],
                        );
                        acc = match T::KEPT {
                            true => kernel_second_difference(a, b, c, base, &mut f),
                            false => lanes.second_difference(a, b, c, base),
                        };
                    }
                    3 => {
                        acc = kernel3(
                            &self.s[j..j + len],
                            &self.s[j + m..j + m + len],
                            &self.s[j + 2 * m..j + 2 * m + len],
                            base,
                            [coeffs[0], coeffs[1], coeffs[2]],
                            &mut f,
                        );
                    }
                    4 => {
                        let (a, b, c, e) = (
                            &self.s[j..j + len],
                            &self.s[j + m..j + m + len],
                            &self.s[j + 2 * m..j + 2 * m + len],
                            &self.s[j + 3 * m..j + 3 * m + len],
                        );
                        for i in 0..len {
                            let d = base
                                + (coeffs[0] * a[i]
                                    + coeffs[1] * b[i]
                                    + coeffs[2] * c[i]
                                    + coeffs[3] * e[i]);
                            f(d);
                            acc += d * d;
                        }
                    }
                    _ => unreachable!("2nd and 3rd differences only"),
                }
                let y = acc - comp;
                let t = total + y;
                comp = (t - total) - y;
                total = t;
                j = end;
            }
        } else {
            let mut idx = [0usize; 4];
            // the anchor combination changes only when one of the indices enters a new block
            let mut blocks = [usize::MAX; 4];
            let mut base = 0.0;
            for t in t0..count {
                let j = t * stride;
                let mut d = 0.0;
                let mut same = true;
                for c in 0..nc {
                    idx[c] = j + c * m;
                    d += coeffs[c] * self.s[idx[c]];
                    let b = idx[c] >> SHIFT;
                    same &= blocks[c] == b;
                    blocks[c] = b;
                }
                if !same {
                    base = self.anchors(&idx[..nc], coeffs);
                }
                let d = base + d;
                f(d);
                let y = d * d - comp;
                let tt = total + y;
                comp = (tt - total) - y;
                total = tt;
            }
        }
        total
    }
}

impl Prefix {
    /// Σ_j D_j² for several cluster sizes at once over j ∈ [j0, j1) ∩ [0, count_m), tile-major:
    /// each tile of `TILE` terms brings its stretches of the prefix sums into cache once and serves
    /// every cluster size (stride-1 kinds: oadev, ohdev). With octave τ the stretch at j + 2m of one
    /// size is the stretch at j + m' of the next (m' = 2m), so 2^k-spaced sizes share their reads.
    /// `count(m)` is the number of terms of each size.
    fn fused_sums(
        &self,
        coeffs: &[f64],
        ms: &[usize],
        counts: &[usize],
        j0: usize,
        j1: usize,
    ) -> Vec<f64> {
        let mut out = vec![0.0f64; ms.len()];
        let mut j = j0;
        while j < j1 {
            let end = (j + TILE).min(j1);
            for (l, &m) in ms.iter().enumerate() {
                let stop = end.min(counts[l]);
                if stop > j {
                    out[l] += self.sum_sq_range(coeffs, m, j, stop, 1, Dropped);
                }
            }
            j = end;
        }
        out
    }
}

/// All points of a curve for the cluster sizes `ms`, computed in parallel (rayon): the overlapping
/// and Hadamard deviations at m ≥ 1024 in one fused, block-major pass split over ranges of j,
/// everything else one τ per task. `done(k)` is called after k more points are finished. The
/// result does not depend on the number of threads (partial sums are combined in a fixed order).
pub fn deviations(
    p: &Prefix,
    kind: Kind,
    ms: &[usize],
    tau0: f64,
    conf: f64,
    done: &(dyn Fn(usize) + Sync),
) -> Vec<Point> {
    use rayon::prelude::*;
    let n = p.len();
    let valid: Vec<usize> = ms
        .iter()
        .copied()
        .filter(|&m| m > 0 && m <= kind.max_m(n) && !(kind == Kind::Adev && n / m < 2))
        .collect();
    // every cluster size of the overlapping kinds in one tile-major pass: a pass per τ would read
    // the whole signal from memory once per τ (memory-bound), the fused pass reads each stretch
    // once for all τ; the other kinds one τ per task
    let (fused, single): (Vec<usize>, Vec<usize>) = match kind {
        Kind::Oadev | Kind::Ohdev => (valid.clone(), Vec::new()),
        _ => (Vec::new(), valid.clone()),
    };
    let mut points: Vec<Point> = single
        .par_iter()
        .map(|&m| {
            let pt = deviation(p, kind, m, tau0, conf).expect("valid m");
            done(1);
            pt
        })
        .collect();
    if !fused.is_empty() {
        let (coeffs, order): (&[f64], usize) = if kind == Kind::Oadev {
            (&[1.0, -2.0, 1.0], 2)
        } else {
            (&[-1.0, 3.0, -3.0, 1.0], 3)
        };
        let counts: Vec<usize> = fused.iter().map(|&m| n + 1 - order * m).collect();
        let max_count = *counts.iter().max().unwrap();
        const CHUNK: usize = TILE << 3;
        let chunks: Vec<(usize, usize)> = (0..max_count)
            .step_by(CHUNK)
            .map(|a| (a, (a + CHUNK).min(max_count)))
            .collect();
        let partial: Vec<Vec<f64>> = chunks
            .par_iter()
            .map(|&(a, b)| p.fused_sums(coeffs, &fused, &counts, a, b))
            .collect();
        for (l, &m) in fused.iter().enumerate() {
            let (mut ss, mut comp) = (0.0f64, 0.0f64);
            for part in &partial {
                let y = part[l] - comp;
                let t = ss + y;
                comp = (t - ss) - y;
                ss = t;
            }
            let count = counts[l];
            let mf = m as f64;
            let pt = if kind == Kind::Oadev {
                finish(
                    m,
                    tau0,
                    conf,
                    ss / (2.0 * mf * mf * count as f64),
                    count,
                    edf_oadev_white_fm(n + 1, m),
                )
            } else {
                finish(
                    m,
                    tau0,
                    conf,
                    ss / (6.0 * mf * mf * count as f64),
                    count,
                    ((n / m).saturating_sub(3)).max(1) as f64,
                )
            };
            points.push(pt);
        }
        done(fused.len());
    }
    points.sort_by_key(|pt| pt.m);
    points
}

fn finish(m: usize, tau0: f64, conf: f64, var: f64, count: usize, edf: f64) -> Point {
    let dev = var.max(0.0).sqrt();
    let alpha = 1.0 - conf;
    let lo = dev * (edf / chi2_quantile(1.0 - alpha / 2.0, edf)).sqrt();
    let hi = dev * (edf / chi2_quantile(alpha / 2.0, edf)).sqrt();
    Point {
        m,
        tau: m as f64 * tau0,
        n_clusters: count,
        dev,
        edf,
        ci_low: lo,
        ci_high: hi,
    }
}

/// One point of a deviation curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// cluster size m
    pub m: usize,
    /// τ = m·τ0, s
    pub tau: f64,
    /// number of clusters (Adev: l = ⌊N/m⌋) or of terms in the sum (the others)
    pub n_clusters: usize,
    /// the deviation
    pub dev: f64,
    /// equivalent degrees of freedom
    pub edf: f64,
    /// lower bound of the confidence interval
    pub ci_low: f64,
    /// upper bound
    pub ci_high: f64,
}

/// White-FM edf of the overlapping Allan variance (Howe, Allan, Barnes 1981), `nx` phase points.
pub fn edf_oadev_white_fm(nx: usize, m: usize) -> f64 {
    let (nx, m) = (nx as f64, m as f64);
    ((3.0 * (nx - 1.0) / (2.0 * m) - 2.0 * (nx - 2.0) / nx) * 4.0 * m * m / (4.0 * m * m + 5.0))
        .max(1.0)
}

/// The deviation of `kind` at cluster size `m`, sampling interval `tau0`, with a confidence
/// interval of probability `conf` (0.683 for 1σ). `None` if m is 0 or too large for the data.
pub fn deviation(p: &Prefix, kind: Kind, m: usize, tau0: f64, conf: f64) -> Option<Point> {
    let n = p.len();
    if m == 0 || m > kind.max_m(n) {
        return None;
    }
    let mf = m as f64;
    let (var, count, edf) = match kind {
        Kind::Adev => {
            let l = n / m;
            if l < 2 {
                return None;
            }
            let count = l - 1;
            let ss = p.sum_sq(&[1.0, -2.0, 1.0], m, count, m, Dropped);
            (
                ss / (2.0 * mf * mf * count as f64),
                l,
                edf_oadev_white_fm(l + 1, 1),
            )
        }
        Kind::Oadev => {
            let count = n - 2 * m + 1;
            let ss = p.sum_sq(&[1.0, -2.0, 1.0], m, count, 1, Dropped);
            (
                ss / (2.0 * mf * mf * count as f64),
                count,
                edf_oadev_white_fm(n + 1, m),
            )
        }
        Kind::Mdev => {
            let nd = n + 1 - 2 * m; // D_i for i = 0 … N − 2m
            if nd < m {
                return None;
            }
            let mut d = Vec::with_capacity(nd);
            p.sum_sq(&[1.0, -2.0, 1.0], m, nd, 1, Kept(|x| d.push(x)));
            let count = nd - m + 1;
            // sliding window sums of m consecutive D with a compensated running sum
            let (mut w, mut comp) = (0.0f64, 0.0f64);
            let add = |w: &mut f64, comp: &mut f64, x: f64| {
                let y = x - *comp;
                let t = *w + y;
                *comp = (t - *w) - y;
                *w = t;
            };
            for &x in &d[..m] {
                add(&mut w, &mut comp, x);
            }
            let mut ss = w * w;
            for j in 1..count {
                add(&mut w, &mut comp, d[j + m - 1]);
                add(&mut w, &mut comp, -d[j - 1]);
                ss += w * w;
            }
            (
                ss / (2.0 * mf.powi(4) * count as f64),
                count,
                ((n / m).saturating_sub(2)).max(1) as f64,
            )
        }
        Kind::Hdev => {
            let count = (n - 3 * m) / m + 1;
            let ss = p.sum_sq(&[-1.0, 3.0, -3.0, 1.0], m, count, m, Dropped);
            (
                ss / (6.0 * mf * mf * count as f64),
                count,
                count.max(1) as f64,
            )
        }
        Kind::Ohdev => {
            let count = n - 3 * m + 1;
            let ss = p.sum_sq(&[-1.0, 3.0, -3.0, 1.0], m, count, 1, Dropped);
            (
                ss / (6.0 * mf * mf * count as f64),
                count,
                ((n / m).saturating_sub(3)).max(1) as f64,
            )
        }
    };
    let dev = var.max(0.0).sqrt();
    let alpha = 1.0 - conf;
    let lo = dev * (edf / chi2_quantile(1.0 - alpha / 2.0, edf)).sqrt();
    let hi = dev * (edf / chi2_quantile(alpha / 2.0, edf)).sqrt();
    Some(Point {
        m,
        tau: mf * tau0,
        n_clusters: count,
        dev,
        edf,
        ci_low: lo,
        ci_high: hi,
    })
}

/// How the τ values are chosen.
#[derive(Debug, Clone, PartialEq)]
pub enum Taus {
    /// m = 1, 2, 4, 8, …
    Octave,
    /// m = 1, 2, 4, 10, 20, 40, 100, … (allantools' "decade")
    Decade,
    /// n logarithmically spaced m per decade
    Log(usize),
    /// every m = 1 … max (the seed's choice; O(N²) in total)
    All,
    /// explicit τ values in seconds (rounded to whole samples)
    List(Vec<f64>),
}

impl Taus {
    /// Parse `octave`, `decade`, `log:N`, `all` or a comma-separated list of seconds.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "octave" => Ok(Taus::Octave),
            "decade" => Ok(Taus::Decade),
            "all" => Ok(Taus::All),
            _ => {
                if let Some(n) = s.strip_prefix("log:") {
                    let n: usize = n
                        .parse()
                        .map_err(|_| format!("`{s}`: log:N needs a whole number N"))?;
                    if n == 0 {
                        return Err(format!("`{s}`: N must be at least 1"));
                    }
                    return Ok(Taus::Log(n));
                }
                let v: Result<Vec<f64>, _> =
                    s.split(',').map(|x| x.trim().parse::<f64>()).collect();
                match v {
                    Ok(v) if !v.is_empty() && v.iter().all(|t| t.is_finite() && *t > 0.0) => Ok(Taus::List(v)),
                    _ => Err(format!("`{s}`: expected octave, decade, log:N, all, or a list of positive τ in seconds")),
                }
            }
        }
    }

    /// The cluster sizes for N samples at interval `tau0` (sorted, unique, ≤ max_m).
    pub fn cluster_sizes(&self, max_m: usize, tau0: f64) -> Vec<usize> {
        let mut v: Vec<usize> = match self {
            Taus::Octave => (0..64)
                .map(|k| 1usize << k)
                .take_while(|&m| m <= max_m)
                .collect(),
            Taus::Decade => {
                let mut v = Vec::new();
                let mut d = 1usize;
                'outer: loop {
                    for f in [1, 2, 4] {
                        let m = f * d;
                        if m > max_m {
                            break 'outer;
                        }
                        v.push(m);
                    }
                    d *= 10;
                }
                v
            }
            Taus::Log(n) => {
                let mut v = Vec::new();
                let mut k = 0.0f64;
                loop {
                    let m = 10f64.powf(k / *n as f64).round() as usize;
                    if m > max_m {
                        break;
                    }
                    v.push(m.max(1));
                    k += 1.0;
                }
                v
            }
            Taus::All => (1..=max_m).collect(),
            Taus::List(t) => t
                .iter()
                .map(|&t| (t / tau0).round().max(1.0) as usize)
                .filter(|&m| m <= max_m)
                .collect(),
        };
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// A noise coefficient read off a deviation curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficient {
    /// the value (None: the curve does not show the slope)
    pub value: Option<f64>,
    /// the τ it refers to (1 s for N, the minimum for B, 3 s for K)
    pub tau: f64,
    /// τ range of the points that carry the slope
    pub range: (f64, f64),
}

/// The classic IMU noise coefficients (IEEE Std 952 / 1293): angle or velocity random walk N
/// (slope −½, read at τ = 1 s), bias instability B (flat minimum / 0.664) and rate random walk K
/// (slope +½, read at τ = 3 s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// N, in unit·√s (= unit/√Hz)
    pub random_walk: Coefficient,
    /// B, in unit
    pub bias_instability: Coefficient,
    /// K, in unit/√s
    pub rate_random_walk: Coefficient,
}

/// The longest run of consecutive points whose local log-log slopes all lie in `[lo, hi]`, with at
/// least `min_slopes` slopes; returns the index range of the points.
fn slope_run(
    tau: &[f64],
    dev: &[f64],
    lo: f64,
    hi: f64,
    min_slopes: usize,
) -> Option<(usize, usize)> {
    let slopes: Vec<f64> = (1..tau.len())
        .map(|i| (dev[i] / dev[i - 1]).ln() / (tau[i] / tau[i - 1]).ln())
        .collect();
    let mut best: Option<(usize, usize)> = None;
    let mut i = 0;
    while i < slopes.len() {
        if slopes[i] >= lo && slopes[i] <= hi {
            let s = i;
            while i < slopes.len() && slopes[i] >= lo && slopes[i] <= hi {
                i += 1;
            }
            if i - s >= min_slopes && best.map(|(a, b)| i - s > b - a).unwrap_or(true) {
                best = Some((s, i));
            }
        } else {
            i += 1;
        }
    }
    best
}

/// Read N, B and K off a deviation curve (points sorted by τ). A coefficient is reported only
/// where at least two consecutive local slopes lie within ±0.15 of the textbook slope (N, K), or
/// where the curve has an interior minimum (B); otherwise its value is `None`.
pub fn coefficients(points: &[Point]) -> Coefficients {
    let tau: Vec<f64> = points.iter().map(|p| p.tau).collect();
    let dev: Vec<f64> = points.iter().map(|p| p.dev).collect();
    let none = |t: f64| Coefficient {
        value: None,
        tau: t,
        range: (f64::NAN, f64::NAN),
    };
    if points.len() < 3 || dev.iter().any(|&d| d <= 0.0 || !d.is_finite()) {
        return Coefficients {
            random_walk: none(1.0),
            bias_instability: none(f64::NAN),
            rate_random_walk: none(3.0),
        };
    }
    let fit = |run: Option<(usize, usize)>, slope: f64, at: f64| match run {
        Some((a, b)) => {
            let k = b - a + 1;
            let mean = (a..=b)
                .map(|i| dev[i].ln() - slope * (tau[i] / at).ln())
                .sum::<f64>()
                / k as f64;
            Coefficient {
                value: Some(mean.exp()),
                tau: at,
                range: (tau[a], tau[b]),
            }
        }
        None => none(at),
    };
    let n = fit(slope_run(&tau, &dev, -0.65, -0.35, 2), -0.5, 1.0);
    let k = fit(slope_run(&tau, &dev, 0.35, 0.65, 2), 0.5, 3.0);
    let (imin, _) =
        dev.iter().enumerate().fold(
            (0, f64::INFINITY),
            |acc, (i, &d)| if d < acc.1 { (i, d) } else { acc },
        );
    let b = if imin > 0 && imin + 1 < dev.len() {
        Coefficient {
            value: Some(dev[imin] / 0.664),
            tau: tau[imin],
            range: (tau[imin - 1], tau[imin + 1]),
        }
    } else {
        none(f64::NAN)
    };
    Coefficients {
        random_walk: n,
        bias_instability: b,
        rate_random_walk: k,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn nbs14_1000() -> Vec<f64> {
        let mut x: u64 = 1_234_567_890;
        let mut v = Vec::with_capacity(1000);
        for _ in 0..1000 {
            v.push(x as f64 / 2_147_483_647.0);
            x = (16807 * x) % 2_147_483_647;
        }
        v
    }

    fn octave_oadev(y: &[f64], tau0: f64) -> Vec<Point> {
        let ms = Taus::Octave.cluster_sizes(Kind::Oadev.max_m(y.len()), tau0);
        deviations(&Prefix::new(y), Kind::Oadev, &ms, tau0, 0.683, &|_| ())
    }

    fn dev(y: &[f64], kind: Kind, tau: usize) -> f64 {
        deviation(&Prefix::new(y), kind, tau, 1.0, 0.683)
            .unwrap()
            .dev
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        ((a - b) / b).abs() < rel
    }

    #[test]
    fn nist_sp1065_nbs14_1000_point_reference_values() {
        let y = nbs14_1000();
        let table: [(Kind, [f64; 3]); 4] = [
            (Kind::Adev, [2.922319e-01, 9.965736e-02, 3.897804e-02]),
            (Kind::Oadev, [2.922319e-01, 9.159953e-02, 3.241343e-02]),
            (Kind::Mdev, [2.922319e-01, 6.172376e-02, 2.170921e-02]),
            (Kind::Hdev, [2.943883e-01, 1.052754e-01, 3.910860e-02]),
        ];
        for (kind, want) in table {
            for (i, tau) in [1usize, 10, 100].iter().enumerate() {
                let got = dev(&y, kind, *tau);
                assert!(
                    close(got, want[i], 1e-6),
                    "{kind:?} τ={tau}: {got:e} vs {:e}",
                    want[i]
                );
            }
        }
    }

    #[test]
    fn nist_sp1065_nbs14_9_point_reference_values() {
        let y = [
            892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0,
        ];
        assert!(close(dev(&y, Kind::Adev, 1), 91.22945, 1e-6));
        assert!(close(dev(&y, Kind::Adev, 2), 115.8082, 1e-6));
        assert!(close(dev(&y, Kind::Oadev, 1), 91.22945, 1e-6));
        assert!(close(dev(&y, Kind::Oadev, 2), 85.95287, 1e-6));
    }

    #[test]
    fn the_seeds_cluster_formula_3_13_3_14_by_hand() {
        // ȳ_i over non-overlapping clusters, σ² = Σ (ȳ_{i+1} − ȳ_i)² / (2(l − 1))
        let mut r = Rng::new(5);
        let y: Vec<f64> = (0..1003).map(|_| 3.0 + r.gauss(0.2)).collect();
        for m in [1usize, 3, 7, 50, 333, 501] {
            let l = y.len() / m;
            let means: Vec<f64> = (0..l)
                .map(|i| y[i * m..(i + 1) * m].iter().sum::<f64>() / m as f64)
                .collect();
            let var = means.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>()
                / (2.0 * (l - 1) as f64);
            let p = deviation(&Prefix::new(&y), Kind::Adev, m, 0.005, 0.683).unwrap();
            assert!(close(p.dev, var.sqrt(), 1e-12), "m={m}");
            assert_eq!(p.n_clusters, l);
            assert!((p.tau - m as f64 * 0.005).abs() < 1e-15);
        }
        assert!(deviation(&Prefix::new(&y), Kind::Adev, 502, 1.0, 0.683).is_none());
    }

    #[test]
    fn block_anchored_sums_keep_full_accuracy_over_1e8_samples() {
        // an accelerometer z: 9.81 m/s² plus 0.015 m/s² noise, 10⁸ samples (5.8 days at 200 Hz)
        let n = 100_000_000;
        let mut r = Rng::new(11);
        let y: Vec<f64> = (0..n).map(|_| 9.81 + r.gauss(0.015)).collect();
        let p = Prefix::new(&y);
        // m = 1: the overlapping estimate is Σ (y_{j+1} − y_j)² / (2(N − 1)), computable directly
        let mut s = 0.0f64;
        let mut c = 0.0f64;
        for w in y.windows(2) {
            let d = w[1] - w[0];
            let t = s + (d * d - c);
            c = (t - s) - (d * d - c);
            s = t;
        }
        let direct = (s / (2.0 * (n - 1) as f64)).sqrt();
        let ours = deviation(&p, Kind::Oadev, 1, 0.005, 0.683).unwrap().dev;
        assert!(close(ours, direct, 1e-12), "ours {ours} direct {direct}");
        // m = 7: window sums computed directly from the samples
        let m = 7;
        let (mut s, mut c) = (0.0f64, 0.0f64);
        let mut w0: f64 = y[..m].iter().sum();
        let mut w1: f64 = y[m..2 * m].iter().sum();
        for j in 0..=(n - 2 * m) {
            if j > 0 {
                // recompute exactly every step (no running error): 2m additions per term
                w0 = y[j..j + m].iter().sum();
                w1 = y[j + m..j + 2 * m].iter().sum();
            }
            let d = w1 - w0;
            let t = s + (d * d - c);
            c = (t - s) - (d * d - c);
            s = t;
        }
        let direct7 = (s / (2.0 * (m * m) as f64 * (n - 2 * m + 1) as f64)).sqrt();
        let ours7 = deviation(&p, Kind::Oadev, m, 0.005, 0.683).unwrap().dev;
        assert!(
            close(ours7, direct7, 1e-10),
            "m=7: ours {ours7} direct {direct7}"
        );
        // a plain f64 running sum without centring loses this accuracy
        let mut naive = Vec::with_capacity(n + 1);
        let mut acc = 0.0f64;
        naive.push(0.0);
        for &v in &y {
            acc += v;
            naive.push(acc);
        }
        let (mut s, mut c) = (0.0f64, 0.0f64);
        for j in 0..=(n - 2) {
            let d = naive[j + 2] - 2.0 * naive[j + 1] + naive[j];
            let t = s + (d * d - c);
            c = (t - s) - (d * d - c);
            s = t;
        }
        let naive1 = (s / (2.0 * (n - 1) as f64)).sqrt();
        let (e_ours, e_naive) = (
            ((ours - direct) / direct).abs(),
            ((naive1 - direct) / direct).abs(),
        );
        assert!(
            e_naive > 10.0 * e_ours.max(1e-16),
            "naive {e_naive:e} vs ours {e_ours:e}"
        );
    }

    #[test]
    fn white_noise_gives_sigma_over_sqrt_tau_inside_its_interval_and_the_intervals_cover() {
        // white rate noise σ at rate f: ADEV(τ) = σ/sqrt(τ·f)
        let (sigma, rate) = (0.16, 200.0);
        let mut covered = [0usize; 2];
        let mut total = [0usize; 2];
        for rep in 0..200 {
            let mut r = Rng::new(1000 + rep);
            let y: Vec<f64> = (0..20_000).map(|_| r.gauss(sigma)).collect();
            let p = Prefix::new(&y);
            for (ki, kind) in [Kind::Adev, Kind::Oadev].iter().enumerate() {
                for m in [1usize, 16, 256, 2048] {
                    let pt = deviation(&p, *kind, m, 1.0 / rate, 0.683).unwrap();
                    let truth = sigma / (pt.tau * rate).sqrt();
                    total[ki] += 1;
                    if pt.ci_low <= truth && truth <= pt.ci_high {
                        covered[ki] += 1;
                    }
                }
            }
        }
        for k in 0..2 {
            let frac = covered[k] as f64 / total[k] as f64;
            // 800 intervals: 68.3 % ± 3σ of a binomial (±4.9 %)
            assert!((frac - 0.683).abs() < 0.05, "kind {k}: coverage {frac}");
        }
    }

    #[test]
    fn random_walk_gives_plus_half_slope_and_the_right_k() {
        // rate random walk: y_k = y_{k-1} + K·sqrt(τ0)·w_k ⇒ ADEV(τ) = K·sqrt(τ/3)
        let (k, rate) = (2e-3f64, 100.0f64);
        let tau0 = 1.0 / rate;
        let mut r = Rng::new(3);
        let mut y = Vec::with_capacity(2_000_000);
        let mut v = 0.0;
        for _ in 0..2_000_000 {
            v += k * tau0.sqrt() * r.normal();
            y.push(v);
        }
        let c = coefficients(&octave_oadev(&y, tau0));
        let kk = c.rate_random_walk.value.expect("K identified");
        assert!((kk / k - 1.0).abs() < 0.15, "K = {kk}");
        assert!(
            c.random_walk.value.is_none(),
            "no −½ slope in a pure random walk"
        );
    }

    #[test]
    fn white_noise_coefficient_n_and_no_k() {
        let (sigma, rate) = (0.01, 100.0);
        let mut r = Rng::new(9);
        let y: Vec<f64> = (0..1_000_000).map(|_| r.gauss(sigma)).collect();
        let tau0 = 1.0 / rate;
        let c = coefficients(&octave_oadev(&y, tau0));
        // N = σ·sqrt(τ0) (unit·√s)
        let n = c.random_walk.value.unwrap();
        assert!((n / (sigma * tau0.sqrt()) - 1.0).abs() < 0.02, "N = {n}");
        assert!(c.rate_random_walk.value.is_none());
    }

    #[test]
    fn fused_block_aligned_pass_equals_one_tau_at_a_time() {
        let mut r = Rng::new(21);
        let y: Vec<f64> = (0..300_000).map(|_| 1.0 + r.gauss(0.1)).collect();
        let p = Prefix::new(&y);
        let ms: Vec<usize> = vec![1, 3, 1024, 2048, 4096, 3 * 1024, 16384, 65536, 131072];
        let all = deviations(&p, Kind::Oadev, &ms, 0.01, 0.683, &|_| ());
        assert_eq!(all.len(), ms.len());
        for pt in &all {
            let one = deviation(&p, Kind::Oadev, pt.m, 0.01, 0.683).unwrap();
            assert!(
                close(pt.dev, one.dev, 1e-12) && pt.n_clusters == one.n_clusters,
                "m={}",
                pt.m
            );
        }
        for pt in deviations(&p, Kind::Ohdev, &ms, 0.01, 0.683, &|_| ()) {
            let one = deviation(&p, Kind::Ohdev, pt.m, 0.01, 0.683).unwrap();
            assert!(
                close(pt.dev, one.dev, 1e-12)
                    && pt.n_clusters == one.n_clusters
                    && pt.edf == one.edf,
                "ohdev m={}",
                pt.m
            );
        }
        // a signal in pieces (cut anywhere, empty pieces too) gives bit-identical sums
        let (a, rest) = y.split_at(1000);
        let (b, c) = rest.split_at(123_457);
        let q = Prefix::from_chunks(&[a, &[], b, c]);
        assert_eq!(
            (q.s.clone(), q.a_hi.clone(), q.a_lo.clone()),
            (p.s.clone(), p.a_hi.clone(), p.a_lo.clone())
        );
        assert_eq!(
            deviation(&q, Kind::Oadev, 7, 1.0, 0.683),
            deviation(&p, Kind::Oadev, 7, 1.0, 0.683)
        );
        // and the same as the sequential definition S_k = Σ_{i<k} (y_i − c), to rounding
        let c0 = y[..BLOCK].iter().sum::<f64>() / BLOCK as f64;
        let mut exact = 0.0f64;
        for (k, &v) in y.iter().enumerate().take(5000) {
            let sk = q.a_hi[k >> SHIFT] + q.a_lo[k >> SHIFT] + q.s[k];
            assert!((sk - exact).abs() < 1e-9, "S_{k}: {sk} vs {exact}");
            exact += v - c0;
        }
        for n in [0usize, 1, BLOCK - 1, BLOCK, BLOCK + 1, 3 * BLOCK] {
            let z: Vec<f64> = y[..n].to_vec();
            let whole = Prefix::new(&z);
            let cut = z.len() / 3;
            let split = Prefix::from_chunks(&[&z[..cut], &z[cut..]]);
            assert_eq!(whole.s.len(), n + 1);
            assert_eq!(
                (whole.s, whole.a_hi, whole.a_lo),
                (split.s, split.a_hi, split.a_lo),
                "n = {n}"
            );
        }
        assert!(deviations(&p, Kind::Oadev, &[0, 200_000], 0.01, 0.683, &|_| ()).is_empty());
    }

    /// The prefix sums as one sequential pass writes them: (s, a_hi, a_lo).
    fn sequential_prefix(y: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let c = mean_of_first_block(y);
        let (mut s, mut a_hi, mut a_lo) = (Vec::new(), Vec::new(), Vec::new());
        let (mut hi, mut lo, mut local) = (0.0, 0.0, 0.0);
        for k in 0..=y.len() {
            if k % BLOCK == 0 {
                if k > 0 {
                    let (t, e) = two_sum(hi, local);
                    (hi, lo) = two_sum(t, lo + e);
                }
                a_hi.push(hi);
                a_lo.push(lo);
                local = 0.0;
            }
            s.push(local);
            if k < y.len() {
                local += y[k] - c;
            }
        }
        (s, a_hi, a_lo)
    }

    #[test]
    fn sums_built_in_pieces_and_parallel_blocks_are_the_sequential_pass() {
        let mut rng = Rng::new(11);
        let y: Vec<f64> = (0..9 * BLOCK + 333).map(|_| 9.81 + rng.normal()).collect();
        let cuts: [&[usize]; 4] = [
            &[],
            &[1, BLOCK - 1, BLOCK, BLOCK + 1],
            &[5 * BLOCK, 5 * BLOCK + 7],
            &[100, 3 * BLOCK + 5, 8 * BLOCK],
        ];
        for n in [0, 1, BLOCK - 1, BLOCK, BLOCK + 1, 4 * BLOCK, y.len()] {
            let want = sequential_prefix(&y[..n]);
            for cut in cuts {
                // the exact length reserved, too little (the rest pushed), and more than needed
                for reserve in [n, n / 2, 2 * n + BLOCK] {
                    let mut b = PrefixBuilder::with_capacity(reserve);
                    let mut at = 0;
                    for &c in cut.iter().filter(|&&c| c < n).chain([&n]) {
                        b.push(&y[at..c]);
                        at = c;
                    }
                    let p = b.finish();
                    assert_eq!(p.n, n);
                    assert_eq!(
                        (&p.s, &p.a_hi, &p.a_lo),
                        (&want.0, &want.1, &want.2),
                        "n = {n}, cuts {cut:?}, reserve {reserve}"
                    );
                }
            }
        }
    }

    #[test]
    fn sums_built_in_a_reused_buffer_are_the_fresh_ones_in_its_memory() {
        let mut rng = Rng::new(7);
        let first: Vec<f64> = (0..3 * BLOCK + 17).map(|_| rng.normal()).collect();
        let second: Vec<f64> = (0..2 * BLOCK + 5).map(|_| 3.0 + rng.normal()).collect();
        let buf = Prefix::new(&first).into_buffer();
        let (at, cap) = (buf.as_ptr(), buf.capacity());
        let mut b = PrefixBuilder::reusing(second.len(), buf);
        b.push(&second[..100]);
        b.push(&second[100..]);
        let (reused, fresh) = (b.finish(), Prefix::new(&second));
        assert_eq!(
            (&reused.s, &reused.a_hi, &reused.a_lo),
            (&fresh.s, &fresh.a_hi, &fresh.a_lo)
        );
        // a shorter signal fits: the same allocation, none made
        let s = reused.into_buffer();
        assert_eq!((s.as_ptr(), s.capacity()), (at, cap));
    }

    #[test]
    fn tau_specifications() {
        assert_eq!(
            Taus::Octave.cluster_sizes(100, 1.0),
            vec![1, 2, 4, 8, 16, 32, 64]
        );
        assert_eq!(
            Taus::Decade.cluster_sizes(500, 1.0),
            vec![1, 2, 4, 10, 20, 40, 100, 200, 400]
        );
        assert_eq!(
            Taus::parse("log:2").unwrap().cluster_sizes(100, 1.0),
            vec![1, 3, 10, 32, 100]
        );
        assert_eq!(
            Taus::parse("0.01,0.1, 1")
                .unwrap()
                .cluster_sizes(1000, 0.005),
            vec![2, 20, 200]
        );
        assert_eq!(Taus::All.cluster_sizes(4, 1.0), vec![1, 2, 3, 4]);
        assert!(
            Taus::parse("log:x").is_err()
                && Taus::parse("fast").is_err()
                && Taus::parse("-1").is_err()
        );
    }
}
