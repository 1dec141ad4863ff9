//! The variances the derotation adds, and the white noise of a rate stream.

use super::extract::{Cycle, Method, Schedule};
use super::weights::slot_weights;

/// The variance the derotation's own gyro noise adds to a cycle, per unit of (rate noise σ ×
/// ambient field)². [`derotate`] integrates the rates from the flip outwards, so that a sample at
/// τ carries the rotation error δθ(τ), a random walk from 0 with variance σ²·dt·|τ| (σ the rate
/// noise per sample, rad/s; independent on the two sides of the flip); the error of the sample
/// is δθ × m̄ with m̄ the ambient field (the earth's, in the flip's body frame), and the cycle's
/// error Σ_j a_j (δθ_j × m̄) with a_j the extraction's weights (±`slot`'s). Returns
/// V = dt · Σ_{j,k on one side} w_j w_k min(|τ_j|, |τ_k|); the component a of b then has the
/// added variance V · Σ_c ([m̄]×)²_ac σ_c².
pub fn derotation_noise_factor(slot: &[(f64, f64)], dt: f64) -> f64 {
    let mut v = 0.0;
    for side in [-1.0f64, 1.0] {
        let mut pts: Vec<(f64, f64)> = slot
            .iter()
            .filter(|(tau, _)| tau.signum() == side)
            .map(|&(tau, w)| (tau.abs(), w))
            .collect();
        // min(τ_j, τ_k) = ∫ 1[s < τ_j] 1[s < τ_k] ds, so Σ_jk w_j w_k min(τ_j, τ_k) =
        // Σ_i (τ_i − τ_{i−1}) (Σ_{k ≥ i} w_k)² with the τ sorted
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut tail: f64 = pts.iter().map(|p| p.1).sum();
        let mut prev = 0.0;
        for &(tau, w) in &pts {
            v += (tau - prev) * tail * tail;
            prev = tau;
            tail -= w;
        }
    }
    v * dt
}

/// The added variance of each component of a cycle from the derotation's rate noise `sigma`
/// (rad/s per sample, per gyro axis) with the ambient field `m` (mGs, the flip's body frame) and
/// the factor of [`derotation_noise_factor`].
pub fn derotation_noise_var(factor: f64, m: [f64; 3], sigma: [f64; 3]) -> [f64; 3] {
    // [m]× = [[0, −m_z, m_y], [m_z, 0, −m_x], [−m_y, m_x, 0]]
    let s2 = sigma.map(|s| s * s);
    [
        factor * (m[2] * m[2] * s2[1] + m[1] * m[1] * s2[2]),
        factor * (m[2] * m[2] * s2[0] + m[0] * m[0] * s2[2]),
        factor * (m[1] * m[1] * s2[0] + m[0] * m[0] * s2[1]),
    ]
}

/// Adds to every cycle's variance what the derotation's rate noise `sigma` (rad/s per sample
/// and gyro axis) puts into it ([`derotation_noise_factor`], [`derotation_noise_var`]), with the
/// slot's mean of the derotated stream `mag` as the ambient field (the coil's two halves cancel in
/// it) and the weights of the extraction `method` on the median step of `t`.
pub fn add_derotation_noise(
    cycles: &mut [Cycle],
    t: &[f64],
    mag: [&[f64]; 3],
    sched: &Schedule,
    method: Method,
    sigma: [f64; 3],
) {
    let dt = crate::dr::median_dt(t);
    let mut factors: std::collections::HashMap<(usize, usize), f64> = Default::default();
    for c in cycles.iter_mut() {
        let (_, s, _, e) = sched.slot(c.slot);
        let (i0, i1) = (t.partition_point(|&x| x < s), t.partition_point(|&x| x < e));
        let mean =
            [0, 1, 2].map(|ax| mag[ax][i0..i1].iter().sum::<f64>() / (i1 - i0).max(1) as f64);
        let f = *factors.entry(c.n).or_insert_with(|| {
            let w = slot_weights(
                method,
                c.n.0,
                c.n.1,
                sched.half_period,
                dt,
                sched.positive_first,
            );
            derotation_noise_factor(&w, dt)
        });
        let add = derotation_noise_var(f, mean, sigma);
        for ax in 0..3 {
            c.var[ax] += add[ax];
        }
    }
}

/// The white noise of a rate stream, per sample: in windows of `w` samples the σ of the first
/// differences / √2, and of those the 5th percentile — the quietest windows, at rest, where the
/// motion adds nothing. A window's own estimate scatters by 1/√(2(w − 1)) of itself, so that the
/// 5th percentile of windows of pure noise sits 1.645/√(2(w − 1)) low; the result is divided by
/// 1 − that (the stream needs a twentieth of its windows at rest, or a noise that dominates the
/// motion everywhere; with more at rest the percentile lies further inside the rest windows' own
/// spread and the result up to 1/(1 − 1.645/√(2(w − 1))) high, 9 % at w = 200). `None` with fewer
/// than one full window.
pub fn white_noise_sigma(x: &[f64], w: usize) -> Option<f64> {
    let mut s = WhiteNoise::new(w);
    s.push(x);
    s.finish()
}

/// [`white_noise_sigma`] a batch of samples at a time (the windows' estimates are kept, not
/// the samples).
#[derive(Debug, Clone)]
pub struct WhiteNoise {
    w: usize,
    last: Option<f64>,
    /// the current window's differences
    window: Vec<f64>,
    /// each full window's estimate, where it holds no NaN
    per: Vec<f64>,
}

impl WhiteNoise {
    /// Windows of `w` differences (at least 8).
    pub fn new(w: usize) -> Self {
        let w = w.max(8);
        WhiteNoise {
            w,
            last: None,
            window: Vec::with_capacity(w),
            per: Vec::new(),
        }
    }

    /// The next samples of the stream.
    pub fn push(&mut self, x: &[f64]) {
        let w = self.w;
        for &v in x {
            if let Some(p) = self.last {
                self.window.push(v - p);
            }
            self.last = Some(v);
            if self.window.len() == w {
                let c = &self.window;
                if c.iter().all(|v| v.is_finite()) {
                    let m = c.iter().sum::<f64>() / w as f64;
                    let var = c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (w - 1) as f64;
                    self.per.push((var / 2.0).sqrt());
                }
                self.window.clear();
            }
        }
    }

    /// The estimate, `None` with fewer than one full window.
    pub fn finish(mut self) -> Option<f64> {
        if self.per.is_empty() {
            return None;
        }
        self.per.sort_by(f64::total_cmp);
        let low = 1.0 - 1.645 / (2.0 * (self.w - 1) as f64).sqrt();
        Some(self.per[self.per.len() / 20] / low)
    }
}
