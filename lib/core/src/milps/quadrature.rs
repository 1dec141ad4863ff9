//! The slot model's sum in a few points: a weighted sum Σ_j w_j f(τ_j) over a cycle's samples
//! ([`super::slot_weights`]) replaced by Gauss quadratures of its parts, exact for every f that
//! is a polynomial of degree below 2·`nodes` on each part.
//!
//! A part is a run of samples with weights of one sign and no gap wider than 1.5 steps (one
//! cluster, or the share of it where the trend's weights are positive or negative): its
//! weights are a positive measure, whose Gauss nodes and weights come from the recurrence of
//! its orthogonal polynomials (the Stieltjes procedure) and the eigenvalues of their Jacobi
//! matrix (Golub–Welsch). The coil's field along a cluster is smooth (the platform moves a
//! fraction of its distance to the coil in a half period), so six nodes give it to about 10⁻¹¹
//! of itself 0.6 m from a coil at 1 m/s where the full sum takes 90 samples.

use nalgebra::{DMatrix, SymmetricEigen};

/// The sum's samples (τ, w) as at most `nodes` points per part with the same sums for every
/// polynomial of degree below 2·`nodes` on each part; a part of `nodes` samples or fewer is
/// kept as it is, zero weights are left out. `nodes` 0 keeps every sample.
pub fn compress(slot: &[(f64, f64)], nodes: usize) -> Vec<(f64, f64)> {
    if nodes == 0 {
        return slot.to_vec();
    }
    let mut out = Vec::new();
    for part in parts(slot) {
        let sign = part[0].1.signum();
        let measure: Vec<(f64, f64)> = part.iter().map(|&(t, w)| (t, w.abs())).collect();
        out.extend(
            gauss(&measure, nodes)
                .into_iter()
                .map(|(t, w)| (t, sign * w)),
        );
    }
    out
}

/// The runs of samples with weights of one sign (zero weights dropped) and steps of at most
/// 1.5 times the smallest one.
fn parts(slot: &[(f64, f64)]) -> Vec<&[(f64, f64)]> {
    let step = slot
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).abs())
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let mut parts = Vec::new();
    let mut start = 0;
    for j in 0..=slot.len() {
        let split = j == slot.len()
            || slot[j].1 == 0.0
            || (j > start
                && (slot[j].1.signum() != slot[start].1.signum()
                    || (slot[j].0 - slot[j - 1].0).abs() > 1.5 * step));
        if split {
            if j > start {
                parts.push(&slot[start..j]);
            }
            start = if j < slot.len() && slot[j].1 == 0.0 {
                j + 1
            } else {
                j
            };
        }
    }
    parts
}

/// The `m`-point Gauss quadrature of the positive measure `(τ, μ)` (the points themselves when
/// there are no more than `m`), its nodes in increasing τ.
fn gauss(measure: &[(f64, f64)], m: usize) -> Vec<(f64, f64)> {
    if measure.len() <= m {
        return measure.to_vec();
    }
    let (lo, hi) = measure
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(t, _)| {
            (a.min(t), b.max(t))
        });
    let (mid, half) = ((lo + hi) / 2.0, (hi - lo) / 2.0);
    // on [−1, 1], where the recurrence is well conditioned
    let u: Vec<f64> = measure.iter().map(|&(t, _)| (t - mid) / half).collect();
    let mu: Vec<f64> = measure.iter().map(|&(_, w)| w).collect();
    let (alpha, beta) = stieltjes(&u, &mu, m);
    let mut jacobi = DMatrix::<f64>::zeros(m, m);
    for k in 0..m {
        jacobi[(k, k)] = alpha[k];
        if k + 1 < m {
            let b = beta[k + 1].sqrt();
            jacobi[(k, k + 1)] = b;
            jacobi[(k + 1, k)] = b;
        }
    }
    let eig = SymmetricEigen::new(jacobi);
    let total: f64 = mu.iter().sum();
    let mut out: Vec<(f64, f64)> = (0..m)
        .map(|i| {
            let v0 = eig.eigenvectors[(0, i)];
            (mid + half * eig.eigenvalues[i], total * v0 * v0)
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// The recurrence π_{k+1} = (u − α_k) π_k − β_k π_{k−1} of the monic polynomials orthogonal
/// under the weights `mu` at the points `u`: α_0..α_{m−1} and β_0..β_{m−1} (β_0 = Σ μ).
fn stieltjes(u: &[f64], mu: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
    let n = u.len();
    let (mut alpha, mut beta) = (Vec::with_capacity(m), Vec::with_capacity(m));
    let (mut prev, mut cur) = (vec![0.0; n], vec![1.0; n]);
    let mut norm_prev = 1.0;
    for k in 0..m {
        let norm: f64 = (0..n).map(|j| mu[j] * cur[j] * cur[j]).sum();
        let a = (0..n).map(|j| mu[j] * u[j] * cur[j] * cur[j]).sum::<f64>() / norm;
        let b = if k == 0 { norm } else { norm / norm_prev };
        alpha.push(a);
        beta.push(b);
        let b_rec = if k == 0 { 0.0 } else { b };
        let next: Vec<f64> = (0..n)
            .map(|j| (u[j] - a) * cur[j] - b_rec * prev[j])
            .collect();
        prev = std::mem::replace(&mut cur, next);
        norm_prev = norm;
    }
    (alpha, beta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::milps::{slot_weights, Method};

    fn sum(slot: &[(f64, f64)], f: impl Fn(f64) -> f64) -> f64 {
        slot.iter().map(|&(t, w)| w * f(t)).sum()
    }

    fn trend_slot() -> Vec<(f64, f64)> {
        slot_weights(Method::Trend, 92, 91, 0.5, 0.005, true)
    }

    #[test]
    fn the_parts_are_the_clusters_split_where_the_weights_change_sign() {
        let w = trend_slot();
        let parts = parts(&w);
        // each cluster's line term makes its weights change sign once
        assert_eq!(parts.len(), 4);
        assert_eq!(parts.iter().map(|p| p.len()).sum::<usize>(), w.len());
        for p in &parts {
            assert!(p.iter().all(|x| x.1.signum() == p[0].1.signum()));
        }
        let plain = slot_weights(Method::Plain, 92, 92, 0.5, 0.005, false);
        assert_eq!(super::parts(&plain).len(), 2);
    }

    #[test]
    fn polynomials_below_twice_the_nodes_sum_exactly() {
        let w = trend_slot();
        for nodes in [3, 6] {
            let c = compress(&w, nodes);
            assert!(c.len() <= 4 * nodes, "{} points", c.len());
            for deg in 0..2 * nodes {
                // a polynomial in τ/0.5 of degree deg with growing coefficients
                let f = |t: f64| {
                    (0..=deg)
                        .map(|i| (1.0 + i as f64) * (t / 0.5).powi(i as i32))
                        .sum::<f64>()
                };
                let scale: f64 = w.iter().map(|&(t, x)| (x * f(t)).abs()).sum();
                let (full, short) = (sum(&w, f), sum(&c, f));
                assert!(
                    (full - short).abs() <= 1e-13 * scale,
                    "nodes {nodes}, degree {deg}: {full} against {short}"
                );
            }
            // one degree more is not exact any longer
            let deg = 2 * nodes as i32;
            let f = |t: f64| (t / 0.5).powi(deg);
            let scale: f64 = w.iter().map(|&(t, x)| (x * f(t)).abs()).sum();
            assert!((sum(&w, f) - sum(&c, f)).abs() > 1e-10 * scale);
        }
    }

    #[test]
    fn few_samples_and_no_nodes_keep_the_sum_as_it_is() {
        let w = trend_slot();
        assert_eq!(compress(&w, 0), w);
        let short = slot_weights(Method::Plain, 3, 3, 0.5, 0.005, true);
        assert_eq!(compress(&short, 6), short);
    }
}
