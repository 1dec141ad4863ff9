//! The extraction as a linear functional of the coil's field along its slot.

use super::extract::Method;

/// The extraction as a linear functional of the coil's own field along the slot: `b = Σ_j w_j ·
/// c(τ_j)` for a coil field c(τ) that the platform sees at time τ from the flip (the polarity is
/// folded into w). Returns (τ_j, w_j) for every sample of the two clusters, taken as `n_pos` and
/// `n_neg` samples `dt` apart centred in their halves (the guard is the same at both ends).
///
/// With y_j = ±c(τ_j) + e(t_j), [`extract`]'s `Trend` gives, for a sample of the positive cluster,
/// ∂b/∂y_j = ½ [1/n₊ − ½ (t̄₊ − t̄₋)(τ_j − t̄₊)/S₊], for one of the negative cluster
/// ∂b/∂y_j = ½ [−1/n₋ − ½ (t̄₊ − t̄₋)(τ_j − t̄₋)/S₋] (so that w_j = −∂b/∂y_j there); `Plain` gives
/// 1/(2n₊) and 1/(2n₋). Σ w_j = 1 and Σ w_j τ_j = 0: a field constant or linear in time comes out
/// as its value at the flip, and what is left is the field's curvature over the slot — the error
/// a moving platform's cycle carries near a coil that the field at the flip does not model.
pub fn slot_weights(
    method: Method,
    n_pos: usize,
    n_neg: usize,
    half_period: f64,
    dt: f64,
    positive_first: bool,
) -> Vec<(f64, f64)> {
    let sign = if positive_first { -1.0 } else { 1.0 };
    let taus = |n: usize, centre: f64| -> Vec<f64> {
        (0..n)
            .map(|j| centre + (j as f64 - (n as f64 - 1.0) / 2.0) * dt)
            .collect()
    };
    let (tp, tn) = (
        taus(n_pos, sign * half_period / 2.0),
        taus(n_neg, -sign * half_period / 2.0),
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (cp, cn) = (mean(&tp), mean(&tn));
    let sxx = |v: &[f64], c: f64| v.iter().map(|x| (x - c).powi(2)).sum::<f64>();
    let (sp, sn) = (sxx(&tp, cp), sxx(&tn, cn));
    let mut out = Vec::with_capacity(n_pos + n_neg);
    // the positive cluster's line term enters with −, the negative's with + (w = −∂b/∂y there)
    for (v, c, s, n, pol) in [(&tp, cp, sp, n_pos, 1.0), (&tn, cn, sn, n_neg, -1.0)] {
        for &tau in v.iter() {
            let w = match method {
                Method::Plain => 0.5 / n as f64,
                Method::Trend => {
                    let lever = if s > 0.0 { (tau - c) / s } else { 0.0 };
                    0.5 * (1.0 / n as f64 - pol * 0.5 * (cp - cn) * lever)
                }
            };
            out.push((tau, w));
        }
    }
    out
}
