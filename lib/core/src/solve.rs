//! A Cholesky solve with every right-hand side at once: the same operations, in the same order
//! and to the bit, as nalgebra's `Cholesky::solve` (its forward substitution by `axpy`, its
//! backward one by `dot`), but interleaved across the columns. nalgebra solves column after
//! column, so each division waits for the one before it; here the columns' divisions are
//! independent lanes. The RTS pass's gain solve ([`crate::kalman::rts_pop`]) is where it counts.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DefaultAllocator, Dim, OMatrix};

/// The most right-hand sides solved as lanes (their sums live on the stack); a larger system
/// goes through nalgebra's own solve.
const MAX: usize = 16;

/// `(L Lᵀ)⁻¹ B`, transposed, for a square `B`: bit for bit `ch.solve(B).transpose()`.
pub fn cholesky_solve_transposed<D: Dim>(
    ch: &Cholesky<f64, D>,
    b: &OMatrix<f64, D, D>,
) -> OMatrix<f64, D, D>
where
    DefaultAllocator: Allocator<D, D>,
{
    let n = b.nrows();
    if n > MAX {
        return ch.solve(b).transpose();
    }
    // the lower triangle is L (the upper part is not read)
    let l = ch.l_dirty();
    // xt's column r (contiguous) is row r of the system: lane c is right-hand side c
    let mut xt = b.transpose();
    let x = xt.as_mut_slice();
    forward(l, x, n);
    backward(l, x, n);
    xt
}

/// The inverse `(L Lᵀ)⁻¹`: bit for bit `ch.inverse()` (nalgebra's solve of the identity).
pub fn cholesky_inverse<D: Dim>(ch: &Cholesky<f64, D>) -> OMatrix<f64, D, D>
where
    DefaultAllocator: Allocator<D, D>,
{
    let (r, c) = ch.l_dirty().shape_generic();
    cholesky_solve_transposed(ch, &OMatrix::identity_generic(r, c)).transpose()
}

/// L Y = B, row by row: Y_i = B_i / L_ii, then B_r += (−Y_i)·L_ri for r > i (nalgebra's
/// `solve_lower_triangular_vector_unchecked_mut`: `axpy(−coeff, L[i+1.., i], 1)`).
fn forward<D: Dim>(l: &OMatrix<f64, D, D>, x: &mut [f64], n: usize)
where
    DefaultAllocator: Allocator<D, D>,
{
    for i in 0..n {
        let diag = l[(i, i)];
        let (done, rest) = x.split_at_mut((i + 1) * n);
        let yi = &mut done[i * n..];
        for v in yi.iter_mut() {
            *v /= diag;
        }
        for (r, row) in (i + 1..n).zip(rest.chunks_exact_mut(n)) {
            let lri = l[(r, i)];
            for (v, &y) in row.iter_mut().zip(yi.iter()) {
                // axpy: a·x·1 + 1·y with a = −coeff (the unit products are exact)
                *v += -y * lri;
            }
        }
    }
}

/// Lᵀ X = Y, from the last row up: X_i = (Y_i − Σ_{k>i} L_ki X_k) / L_ii, the sum as nalgebra's
/// `dot` forms it (eight accumulators over whole eights, then the rest in order).
fn backward<D: Dim>(l: &OMatrix<f64, D, D>, x: &mut [f64], n: usize)
where
    DefaultAllocator: Allocator<D, D>,
{
    let mut res = [0.0f64; MAX];
    let mut acc = [[0.0f64; 8]; MAX];
    let (res, acc) = (&mut res[..n], &mut acc[..n]);
    for i in (0..n).rev() {
        res.fill(0.0);
        let (head, below) = x.split_at_mut((i + 1) * n);
        let len = n - i - 1;
        let mut k = 0;
        if len >= 8 {
            acc.fill([0.0; 8]);
            while len - k >= 8 {
                for a in 0..8 {
                    let lk = l[(i + 1 + k + a, i)];
                    let row = &below[(k + a) * n..(k + a + 1) * n];
                    for (acc_c, &xv) in acc.iter_mut().zip(row) {
                        acc_c[a] += lk * xv;
                    }
                }
                k += 8;
            }
            for (r, a) in res.iter_mut().zip(acc.iter()) {
                *r += a[0] + a[4];
                *r += a[1] + a[5];
                *r += a[2] + a[6];
                *r += a[3] + a[7];
            }
        }
        // (under eight terms the eight sums are zeros, and adding them leaves +0.0)
        for kk in k..len {
            let lk = l[(i + 1 + kk, i)];
            let row = &below[kk * n..(kk + 1) * n];
            for (r, &xv) in res.iter_mut().zip(row) {
                *r += lk * xv;
            }
        }
        let diag = l[(i, i)];
        for (v, r) in head[i * n..].iter_mut().zip(res.iter()) {
            *v = (*v - r) / diag;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, SMatrix};

    /// A symmetric positive definite n × n matrix and a right-hand side, from a seed, with some
    /// exact zeros and negative zeros in the right-hand side.
    fn case(n: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut u = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let a = DMatrix::from_fn(n, n, |_, _| u());
        let p = &a * a.transpose() + DMatrix::identity(n, n) * 1e-3;
        let b = DMatrix::from_fn(n, n, |r, c| match (r + 2 * c) % 7 {
            0 => 0.0,
            1 => -0.0,
            _ => u() * 10f64.powi(((r + c) % 5) as i32 - 2),
        });
        (p, b)
    }

    fn bits(m: &DMatrix<f64>) -> Vec<u64> {
        m.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn every_size_gives_nalgebras_bits() {
        for n in 1..=MAX + 2 {
            for seed in 0..6 {
                let (p, b) = case(n, seed + 100 * n as u64);
                let ch = p.clone().cholesky().expect("positive definite");
                let want = ch.solve(&b).transpose();
                let got = cholesky_solve_transposed(&ch, &b);
                assert_eq!(bits(&got), bits(&want), "n = {n}, seed = {seed}");
            }
        }
    }

    #[test]
    fn the_inverse_is_nalgebras_to_the_bit() {
        for n in 1..=MAX + 2 {
            let (p, _) = case(n, 7 + n as u64);
            let ch = p.cholesky().expect("positive definite");
            assert_eq!(bits(&cholesky_inverse(&ch)), bits(&ch.inverse()), "n = {n}");
        }
    }

    #[test]
    fn the_filters_size_gives_nalgebras_bits_and_solves_the_system() {
        for seed in 0..50 {
            let (p, b) = case(10, seed);
            let p = SMatrix::<f64, 10, 10>::from_column_slice(p.as_slice());
            let b = SMatrix::<f64, 10, 10>::from_column_slice(b.as_slice());
            let ch = p.cholesky().expect("positive definite");
            let got = cholesky_solve_transposed(&ch, &b);
            let want = ch.solve(&b).transpose();
            assert!(got
                .iter()
                .zip(want.iter())
                .all(|(g, w)| g.to_bits() == w.to_bits()));
            // and it is a solution: P Xᵀ' = B
            let resid = (p * got.transpose() - b).amax();
            assert!(
                resid < 1e-9 * b.amax().max(1.0),
                "seed {seed}: residual {resid}"
            );
        }
    }
}
