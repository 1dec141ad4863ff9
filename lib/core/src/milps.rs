//! MILPS signal extraction (seed 3.2.2, eq. 3.10): the coil field from a magnetometer stream by
//! cluster differencing, with the seed's trend removal for a moving sensor.
//!
//! The coil current flips every Δt_u; each coil is active for 2·Δt_u (one *slot*: a positive and a
//! negative half, or the reverse). One half's samples form a *cluster*. For a sensor at rest the
//! field of the active coil at positive polarity is `b = (mean₊ − mean₋)/2`; the earth field and
//! every other constant cancel. While the sensor moves, both clusters carry a trend: the seed fits
//! a least-squares line to each cluster separately (slopes s_A, s_B, so that the jump at the flip
//! does not bias the fit), removes one line of slope s = (s_A + s_B)/2 from the whole window and
//! then differences (`Method::Trend`). `Method::Plain` differences the raw cluster means.
//!
//! Guard samples around every switching instant (the coil's L/R rise) are left out. The variance
//! of `b` per axis is `(σ²₊/n₊ + σ²₋/n₋)/4` for `Plain` (σ² the variance of each cluster), and for
//! `Trend` `(σ²₊/n₊ + σ²₋/n₋ + (t̄₊ − t̄₋)²·var(s))/4` with σ² the residuals about each cluster's own
//! line and var(s) = (σ²₊/S₊ + σ²₋/S₋)/4 the variance of the mean slope (S = Σ(t − t̄)²). The
//! slope term dominates at 200 Hz: trend removal costs precision at rest and pays only while the
//! field really drifts.
//!
//! σ² above is the white-noise one only when the residuals are uncorrelated. A periodic
//! disturbance (the 50 Hz mains) averages out of a cluster's mean over whole periods but still
//! adds a²/2 to the residuals' scatter, so that σ² overstates the mean's variance. With a block
//! length (`var_block_s`, one or more whole periods) σ² is instead the batch-means estimate
//! `B · Σ r̄_k² / (K − d)`: the residuals r are averaged over K consecutive full blocks of B samples
//! each, d = 2 for a line (1 for a mean). For white noise it has the same expectation as the sample
//! scatter; what cancels within a block (the mains, over whole periods) no longer counts.

/// The switching schedule, on the clock of the stream it is applied to.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// number of coils, switched in order 0, 1, …, n − 1, 0, …
    pub n_coils: usize,
    /// start of slot 0 (coil 0 switches on)
    pub first_slot_start: f64,
    /// Δt_u, s
    pub half_period: f64,
    /// the first half of each slot carries positive current
    pub positive_first: bool,
}

impl Schedule {
    /// Slot k: (coil index, start, flip, end).
    pub fn slot(&self, k: i64) -> (usize, f64, f64, f64) {
        let s = self.first_slot_start + k as f64 * 2.0 * self.half_period;
        (
            (k.rem_euclid(self.n_coils as i64)) as usize,
            s,
            s + self.half_period,
            s + 2.0 * self.half_period,
        )
    }
}

/// Extraction method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// difference of the raw cluster means
    Plain,
    /// the seed's trend removal: mean slope of the two clusters removed first
    Trend,
}

/// One extracted switching cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// slot index
    pub slot: i64,
    /// coil index
    pub coil: usize,
    /// the flip between the two halves (the cycle's centre), s
    pub t: f64,
    /// field at positive polarity, per axis
    pub b: [f64; 3],
    /// its variance, per axis
    pub var: [f64; 3],
    /// the removed trend, per axis, unit/s (0 for `Plain`)
    pub slope: [f64; 3],
    /// samples in the positive and the negative cluster
    pub n: (usize, usize),
}

/// Why a slot was not extracted.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// slot index
    pub slot: i64,
    /// the slot's flip time
    pub t: f64,
    /// reason
    pub reason: String,
}

/// The per-sample variance of residuals `r` about a fit with `d` parameters: the sample scatter
/// Σr²/(n − d) for `block` ≤ 1, else the batch-means estimate B·Σr̄²/(K − d) over the K full blocks
/// of B = `block` consecutive samples (the trailing partial block is left out). With fewer than
/// d + 2 full blocks the sample scatter is used.
fn scatter(r: &[f64], d: usize, block: usize) -> f64 {
    let n = r.len();
    let k = if block > 1 { n / block } else { 0 };
    if k >= d + 2 {
        let s: f64 = r
            .chunks_exact(block)
            .map(|c| (c.iter().sum::<f64>() / block as f64).powi(2))
            .sum();
        block as f64 * s / (k - d) as f64
    } else if n > d {
        r.iter().map(|v| v * v).sum::<f64>() / (n - d) as f64
    } else {
        f64::NAN
    }
}

/// Least-squares line through (x, y): (mean of y, slope, x̄, residual variance per sample
/// ([`scatter`] with d = 2), Σ(x − x̄)²).
fn line_fit(x: &[f64], y: &[f64], block: usize) -> (f64, f64, f64, f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let res: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| b - my - slope * (a - mx))
        .collect();
    (my, slope, mx, scatter(&res, 2, block), sxx)
}

/// Extract every slot (from slot 0 on, the first switch-on) that lies inside the stream. `t` must increase strictly; samples within
/// `guard` of a switching instant are left out; a cluster needs `min_samples`; a slot containing a
/// gap (a step over 1.5 × the median step) or a NaN is skipped with the reason. `var_block_s` > 0
/// takes σ² from the means of blocks of that length (rounded to whole samples of the median step;
/// see the module's doc), 0 from the samples' scatter.
pub fn extract(
    t: &[f64],
    mag: [&[f64]; 3],
    sched: &Schedule,
    guard: f64,
    min_samples: usize,
    method: Method,
    var_block_s: f64,
) -> (Vec<Cycle>, Vec<Skipped>) {
    let mut cycles = Vec::new();
    let mut skipped = Vec::new();
    if t.len() < 2 {
        return (cycles, skipped);
    }
    let med = crate::dr::median_dt(t);
    let block = if var_block_s > 0.0 && med > 0.0 {
        (var_block_s / med).round() as usize
    } else {
        1
    };
    let h2 = 2.0 * sched.half_period;
    // slot 0 is the first: the coils are off before it
    let k0 = (((t[0] - sched.first_slot_start) / h2).ceil() as i64).max(0);
    let k1 = ((t[t.len() - 1] - sched.first_slot_start) / h2).floor() as i64 - 1;
    for k in k0..=k1 {
        let (coil, s, f, e) = sched.slot(k);
        let i0 = t.partition_point(|&x| x < s);
        let i1 = t.partition_point(|&x| x < e);
        let win = i0..i1;
        let skip = |why: String, skipped: &mut Vec<Skipped>| {
            skipped.push(Skipped {
                slot: k,
                t: f,
                reason: why,
            })
        };
        // every step that ends inside the window, including the one that enters it
        if let Some(j) = (i0.max(1)..i1).find(|&j| t[j] - t[j - 1] > 1.5 * med) {
            skip(
                format!("gap of {:.3} s at t = {:.3} s", t[j] - t[j - 1], t[j - 1]),
                &mut skipped,
            );
            continue;
        }
        if let Some(j) = win.clone().find(|&j| mag.iter().any(|m| !m[j].is_finite())) {
            skip(format!("NaN sample at t = {:.3} s", t[j]), &mut skipped);
            continue;
        }
        let a: Vec<usize> = win
            .clone()
            .filter(|&j| t[j] >= s + guard && t[j] < f - guard)
            .collect();
        let b: Vec<usize> = win
            .clone()
            .filter(|&j| t[j] >= f + guard && t[j] < e - guard)
            .collect();
        if a.len() < min_samples || b.len() < min_samples {
            skip(
                format!(
                    "too few samples ({} and {}, need {min_samples} per half)",
                    a.len(),
                    b.len()
                ),
                &mut skipped,
            );
            continue;
        }
        let (pos, neg) = if sched.positive_first {
            (&a, &b)
        } else {
            (&b, &a)
        };
        let mut out = Cycle {
            slot: k,
            coil,
            t: f,
            b: [0.0; 3],
            var: [0.0; 3],
            slope: [0.0; 3],
            n: (pos.len(), neg.len()),
        };
        for ax in 0..3 {
            let xp: Vec<f64> = pos.iter().map(|&j| t[j] - f).collect();
            let yp: Vec<f64> = pos.iter().map(|&j| mag[ax][j]).collect();
            let xn: Vec<f64> = neg.iter().map(|&j| t[j] - f).collect();
            let yn: Vec<f64> = neg.iter().map(|&j| mag[ax][j]).collect();
            let (mp, sp, cp, vp, sxp) = line_fit(&xp, &yp, block);
            let (mn, sn, cn, vn, sxn) = line_fit(&xn, &yn, block);
            match method {
                Method::Trend => {
                    let sl = (sp + sn) / 2.0;
                    // cluster means after removing sl·(t − t_flip) from every sample
                    let dp = mp - sl * cp;
                    let dn = mn - sl * cn;
                    out.b[ax] = (dp - dn) / 2.0;
                    out.slope[ax] = sl;
                    // the cluster means and the two slopes are uncorrelated (centred fits); the
                    // removed line moves the difference by sl·(cp − cn)
                    let var_sl = (vp / sxp + vn / sxn) / 4.0;
                    out.var[ax] =
                        (vp / xp.len() as f64 + vn / xn.len() as f64 + (cp - cn).powi(2) * var_sl)
                            / 4.0;
                }
                Method::Plain => {
                    out.b[ax] = (mp - mn) / 2.0;
                    let var = |y: &[f64], m: f64| {
                        scatter(&y.iter().map(|v| v - m).collect::<Vec<_>>(), 1, block)
                    };
                    out.var[ax] =
                        (var(&yp, mp) / yp.len() as f64 + var(&yn, mn) / yn.len() as f64) / 4.0;
                }
            }
        }
        cycles.push(out);
    }
    (cycles, skipped)
}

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
    let w = w.max(8);
    let d: Vec<f64> = x.windows(2).map(|p| p[1] - p[0]).collect();
    let mut per: Vec<f64> = d
        .chunks_exact(w)
        .filter(|c| c.iter().all(|v| v.is_finite()))
        .map(|c| {
            let m = c.iter().sum::<f64>() / w as f64;
            let var = c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (w - 1) as f64;
            (var / 2.0).sqrt()
        })
        .collect();
    if per.is_empty() {
        return None;
    }
    per.sort_by(f64::total_cmp);
    let low = 1.0 - 1.645 / (2.0 * (w - 1) as f64).sqrt();
    Some(per[per.len() / 20] / low)
}

/// Rotation compensation (the seed's outlook 8.2: "model the earth-field change under rotation"):
/// every magnetometer sample of a slot is rotated into the body frame at the slot's flip, with the
/// attitude integrated from the gyro of the same stream. A field fixed in the room (the earth's,
/// the mains') is then constant across the slot however the platform turns, and the coil's field
/// is the one the sensor would see at the flip's orientation — the body frame of the cycle's
/// centre that `cycles.parquet` and `truth/milps.parquet` are in. What stays is linear in time
/// (the position's drift, a gyro bias, the rotated hard-iron offset) and goes with the trend.
///
/// The attitude is q_k = q_{k−1} ∘ Δq(ω̄ Δt) with ω̄ the mean of the two samples' rates (rad/s)
/// and Δq exact ([`crate::rotation::quat_from_rotvec`]); a sample j of the slot with flip f
/// becomes R(q_f)ᵀ R(q_j) m_j, q_f interpolated to the flip inside its step. Samples outside
/// every slot are returned unchanged; a NaN rate makes its slot's samples NaN (so the slot is
/// skipped, with the reason, by [`extract`]) and leaves the other slots as they are.
pub fn derotate(t: &[f64], gyr: [&[f64]; 3], mag: [&[f64]; 3], sched: &Schedule) -> [Vec<f64>; 3] {
    use crate::rotation::{quat_from_rotvec, quat_identity, quat_mul, quat_normalize, rot_matrix};
    use nalgebra::Vector3;
    let n = t.len();
    let mut out = [mag[0].to_vec(), mag[1].to_vec(), mag[2].to_vec()];
    if n < 2 || sched.half_period <= 0.0 {
        return out;
    }
    let w = |k: usize| Vector3::new(gyr[0][k], gyr[1][k], gyr[2][k]);
    // the step k−1 → k
    let step = |k: usize, frac: f64| {
        let wm = (w(k - 1) + w(k)) * 0.5;
        quat_from_rotvec(&(wm * ((t[k] - t[k - 1]) * frac)))
    };
    // a step with a NaN rate is not taken (the attitude holds) and marks its sample: the slot
    // that holds it is returned as NaN, the slots after it are unaffected
    let mut q = Vec::with_capacity(n);
    let mut bad = vec![false; n];
    q.push(quat_identity());
    bad[0] = !w(0).iter().all(|v| v.is_finite());
    for k in 1..n {
        let d = step(k, 1.0);
        if d.iter().all(|v| v.is_finite()) {
            q.push(quat_normalize(&quat_mul(&q[k - 1], &d)));
        } else {
            bad[k] = true;
            q.push(q[k - 1]);
        }
    }
    let h2 = 2.0 * sched.half_period;
    let k0 = (((t[0] - sched.first_slot_start) / h2).floor() as i64).max(0);
    let k1 = ((t[n - 1] - sched.first_slot_start) / h2).ceil() as i64;
    for k in k0..=k1 {
        let (_, s, f, e) = sched.slot(k);
        let i0 = t.partition_point(|&x| x < s);
        let i1 = t.partition_point(|&x| x < e);
        if i0 >= i1 {
            continue;
        }
        let i_f = t.partition_point(|&x| x < f).clamp(1, n - 1);
        let frac = ((f - t[i_f - 1]) / (t[i_f] - t[i_f - 1])).clamp(0.0, 1.0);
        let qf = quat_mul(&q[i_f - 1], &step(i_f, frac));
        let rft = rot_matrix(&qf).transpose();
        if bad[i0..i1].iter().any(|&b| b) {
            for o in out.iter_mut() {
                o[i0..i1].fill(f64::NAN);
            }
            continue;
        }
        for j in i0..i1 {
            let m = Vector3::new(mag[0][j], mag[1][j], mag[2][j]);
            let r = rft * rot_matrix(&q[j]) * m;
            for ax in 0..3 {
                out[ax][j] = r[ax];
            }
        }
    }
    out
}

/// A magnetometer's hard-iron offset, fitted from its own samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardIron {
    /// offset in the body frame, mGs; z is 0, not fitted
    pub offset: [f64; 3],
    /// standard deviation of the x and y offsets from the fit, mGs
    pub sd: [f64; 2],
    /// radius of the fitted sphere, mGs
    pub radius: f64,
    /// rms of the radial residuals of the samples used, mGs
    pub rms: f64,
    /// samples used (finite, within 3 robust σ of the sphere)
    pub used: usize,
}

/// Hard-iron offset h = (h_x, h_y, 0) by a sphere fit: a magnetometer that turns in a constant
/// field reads m = Rᵀ B + h, so |m − h|² = |B|², i.e. 2 m_x h_x + 2 m_y h_y + (|B|² − h_x² − h_y²)
/// = |m|², linear in the three unknowns. h_z is not fitted: a platform that turns about its z
/// axis reads B_z + h_z throughout, and the sphere cannot tell the two apart (a free h_z came out
/// at −7 to −420 mGs on the simulated campaigns, whose offset is 1.5 mGs). Least squares over
/// the finite samples, then twice again without those whose radial residual exceeds 3 × 1.4826
/// × its median absolute deviation (the alternating fields next to a coil). `None` with fewer
/// than 10 samples or a singular fit. [`derotate`] of m − h then keeps the ambient field
/// constant across a curve's entry and exit, where a rotated h is not linear in time.
pub fn hard_iron_fit(mag: [&[f64]; 3]) -> Option<HardIron> {
    use nalgebra::{Matrix3, Vector3};
    let n = mag[0].len();
    let finite = |j: usize| (0..3).all(|a| mag[a][j].is_finite());
    let mut use_: Vec<bool> = (0..n).map(finite).collect();
    let mut last = None;
    for _ in 0..3 {
        let (mut ata, mut atb, mut k) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros(), 0usize);
        for j in (0..n).filter(|&j| use_[j]) {
            let r = Vector3::new(2.0 * mag[0][j], 2.0 * mag[1][j], 1.0);
            let y = mag[0][j].powi(2) + mag[1][j].powi(2) + mag[2][j].powi(2);
            ata += r * r.transpose();
            atb += r * y;
            k += 1;
        }
        if k < 10 {
            return None;
        }
        let inv = ata.try_inverse()?;
        let p = inv * atb;
        let h = [p[0], p[1], 0.0];
        let r2 = p[2] + h[0] * h[0] + h[1] * h[1];
        if r2.is_nan() || r2 <= 0.0 {
            return None;
        }
        let radius = r2.sqrt();
        let res: Vec<(usize, f64)> = (0..n)
            .filter(|&j| finite(j))
            .map(|j| {
                let d = (0..3)
                    .map(|a| (mag[a][j] - h[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                (j, d - radius)
            })
            .collect();
        let used: Vec<f64> = res
            .iter()
            .filter(|(j, _)| use_[*j])
            .map(|(_, r)| *r)
            .collect();
        let mut absr: Vec<f64> = used.iter().map(|r| r.abs()).collect();
        absr.sort_by(|a, b| a.total_cmp(b));
        let mad = absr[absr.len() / 2];
        let rms = (used.iter().map(|r| r * r).sum::<f64>() / used.len() as f64).sqrt();
        // σ of the algebraic residual |m|² − rᵀp ≈ 2·radius·(radial residual)
        let s2 = (2.0 * radius * rms).powi(2);
        last = Some(HardIron {
            offset: h,
            sd: [(inv[(0, 0)] * s2).sqrt(), (inv[(1, 1)] * s2).sqrt()],
            radius,
            rms,
            used: k,
        });
        let cut = 3.0 * 1.4826 * mad;
        for (j, r) in &res {
            use_[*j] = r.abs() <= cut;
        }
    }
    last
}

/// Detected switching grid: switching instants (every Δt_u) at `phase + k·half_period`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// one switching instant, s
    pub phase: f64,
    /// Δt_u, s
    pub half_period: f64,
    /// number of edges used
    pub edges: usize,
    /// rms of the edges about the grid, s
    pub rms: f64,
}

/// The step threshold for [`detect_edges`] and [`detect_grid`] with windows of `w` samples: 8 × the
/// standard deviation of the difference of two window means, σ·sqrt(2/w), with the sample noise σ
/// estimated from the median |Δ| of consecutive samples of one axis (0.954σ for white noise; NaN
/// differences are ignored).
pub fn edge_threshold(axis: &[f64], w: usize) -> f64 {
    let mut d: Vec<f64> = axis
        .windows(2)
        .map(|p| (p[1] - p[0]).abs())
        .filter(|v| v.is_finite())
        .collect();
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let sigma = d[d.len() / 2] / 0.954;
    8.0 * sigma * (2.0 / w as f64).sqrt()
}

/// The switching edges of a magnetometer: instants where the field steps. Means of `w` samples
/// before and after each sample are compared (`threshold` in signal units on the norm of the three
/// differences); each step above it gives one edge, midway between the two samples around the
/// largest difference (refined to a fraction of a sample by a parabola through the neighbouring
/// scores), and edges are at least `min_sep` apart.
pub fn detect_edges(
    t: &[f64],
    mag: [&[f64]; 3],
    w: usize,
    threshold: f64,
    min_sep: f64,
) -> Vec<f64> {
    let n = t.len();
    let mut edges: Vec<f64> = Vec::new();
    if n < 2 * w + 2 || w == 0 {
        return edges;
    }
    let mut pre = [vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; n + 1]];
    for ax in 0..3 {
        for i in 0..n {
            pre[ax][i + 1] = pre[ax][i] + mag[ax][i];
        }
    }
    let step = |i: usize| -> f64 {
        (0..3)
            .map(|ax| ((pre[ax][i + w] - pre[ax][i]) - (pre[ax][i] - pre[ax][i - w])).powi(2))
            .sum::<f64>()
            .sqrt()
            / w as f64
    };
    let mut i = w;
    while i + w < n {
        let s = step(i);
        if s > threshold && s.is_finite() {
            let mut best = (i, s);
            let mut j = i + 1;
            while j + w < n && t[j] - t[i] < min_sep {
                let sj = step(j);
                if sj > best.1 {
                    best = (j, sj);
                }
                j += 1;
            }
            // sub-sample position: the vertex of the parabola through the scores around the
            // maximum (a sample caught mid-switch shifts it continuously)
            let k = best.0;
            let (sm, s0, sp) = (
                if k > w { step(k - 1) } else { best.1 },
                best.1,
                if k + 1 + w < n { step(k + 1) } else { best.1 },
            );
            let den = sm - 2.0 * s0 + sp;
            let delta = if den < 0.0 {
                (0.5 * (sm - sp) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            let mid = 0.5 * (t[k - 1] + t[k]);
            let dt = if delta >= 0.0 {
                t[(k + 1).min(n - 1)] - t[k]
            } else {
                t[k] - t[k - 1]
            };
            edges.push(mid + delta * dt);
            i = j;
        } else {
            i += 1;
        }
    }
    edges
}

/// Detect the switching grid of a static magnetometer (e.g. the reference IMU): its edges
/// ([`detect_edges`], at least half a period apart), then the least-squares line through the edge
/// times against their integer indices, with `approx_half_period` only used to number the edges.
pub fn detect_grid(
    t: &[f64],
    mag: [&[f64]; 3],
    w: usize,
    threshold: f64,
    approx_half_period: f64,
) -> Option<Grid> {
    let edges = detect_edges(t, mag, w, threshold, 0.5 * approx_half_period);
    if edges.len() < 3 {
        return None;
    }
    let k: Vec<f64> = edges
        .iter()
        .map(|&e| ((e - edges[0]) / approx_half_period).round())
        .collect();
    let (mean_e, slope, mean_k, var, _) = line_fit(&k, &edges, 1);
    let phase = mean_e - slope * mean_k;
    Some(Grid {
        phase,
        half_period: slope,
        edges: edges.len(),
        rms: var.max(0.0).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::rotation::{quat_from_rotvec, rot_matrix};
    use nalgebra::Vector3;

    /// times, three magnetometer axes, the schedule, the coil fields
    type Synthetic = (Vec<f64>, [Vec<f64>; 3], Schedule, Vec<[f64; 3]>);

    /// [`extract`] with the tests' guard (0.02 s) and cluster minimum (20).
    fn ext(
        t: &[f64],
        m: &[Vec<f64>; 3],
        sched: &Schedule,
        method: Method,
        var_block_s: f64,
    ) -> (Vec<Cycle>, Vec<Skipped>) {
        extract(
            t,
            [&m[0], &m[1], &m[2]],
            sched,
            0.02,
            20,
            method,
            var_block_s,
        )
    }

    fn synthetic(trend: [f64; 3], noise: f64, drop: &[usize]) -> Synthetic {
        let sched = Schedule {
            n_coils: 3,
            first_slot_start: 1.0,
            half_period: 0.5,
            positive_first: true,
        };
        let coil = [[12.0, -3.0, 7.5], [-0.8, 0.4, 2.0], [0.3, 0.1, -0.6]];
        let earth = [150.0, 120.0, -440.0];
        let mut r = Rng::new(4);
        let mut t = Vec::new();
        let mut m = [Vec::new(), Vec::new(), Vec::new()];
        for k in 0..(40 * 200) {
            if drop.contains(&k) {
                continue;
            }
            let tt = 0.003 + k as f64 / 200.0;
            t.push(tt);
            let x = (tt - sched.first_slot_start) / sched.half_period;
            let j = x.floor() as i64;
            let (c, pol) = if j < 0 {
                (0, 0.0)
            } else {
                ((j / 2) as usize % 3, if j % 2 == 0 { 1.0 } else { -1.0 })
            };
            for ax in 0..3 {
                m[ax].push(earth[ax] + trend[ax] * tt + pol * coil[c][ax] + r.gauss(noise));
            }
        }
        (t, m, sched, coil.to_vec())
    }

    #[test]
    fn square_wave_with_trend_and_earth_field_is_recovered_within_the_noise() {
        let (t, m, sched, coil) = synthetic([0.8, -1.5, 2.0], 0.45, &[]);
        let (cyc, skipped) = ext(&t, &m, &sched, Method::Trend, 0.0);
        assert!(skipped.is_empty(), "{skipped:?}");
        assert_eq!(cyc.len(), 38);
        let mut worst: f64 = 0.0;
        for c in &cyc {
            for ax in 0..3 {
                let z = (c.b[ax] - coil[c.coil][ax]) / c.var[ax].sqrt();
                worst = worst.max(z.abs());
                // σ of the mean slope of two 0.45 s clusters at 200 Hz with 0.45 noise: ≈ 0.26
                assert!((c.slope[ax] - [0.8, -1.5, 2.0][ax]).abs() < 1.2);
            }
        }
        // 114 values: within 4σ of their own variance
        assert!(worst < 4.0, "worst {worst}σ");
        // without trend removal the trend biases every cycle: b is off by slope·Δt_u/2
        let (plain, _) = ext(&t, &m, &sched, Method::Plain, 0.0);
        let bias = (plain[5].b[2] - coil[plain[5].coil][2]).abs();
        assert!((bias - 2.0 * 0.5 / 2.0).abs() < 0.15, "plain bias {bias}");
    }

    #[test]
    fn block_means_over_whole_mains_periods_take_the_mains_out_of_the_variance() {
        // white noise 0.45 plus a 50 Hz mains of amplitude 0.5 (4 samples a period at 200 Hz):
        // the mains cancels in every cluster mean over whole periods but adds 0.5²/2 to the scatter
        let white = 0.45f64.powi(2);
        let expect = white / (white + 0.5f64.powi(2) / 2.0);
        // Plain on a signal without trend (a trend is a correlated residual for Plain, and block
        // means rightly count it B times)
        for (method, trend) in [(Method::Trend, [0.8, -1.5, 2.0]), (Method::Plain, [0.0; 3])] {
            let (t, mut m, sched, coil) = synthetic(trend, 0.45, &[]);
            for (i, &tt) in t.iter().enumerate() {
                for (ax, ph) in [0.3, 1.9, 4.0].iter().enumerate() {
                    m[ax][i] += 0.5 * (std::f64::consts::TAU * 50.0 * tt + ph).sin();
                }
            }
            let (scat, _) = ext(&t, &m, &sched, method, 0.0);
            let (blk, _) = ext(&t, &m, &sched, method, 0.02);
            assert_eq!(scat.len(), blk.len());
            let (mut ratio, mut z2_scat, mut z2_blk, mut n) = (0.0, 0.0, 0.0, 0.0);
            for (a, b) in scat.iter().zip(&blk) {
                assert_eq!(a.b, b.b, "the block length changes the variance only");
                for ax in 0..3 {
                    let e = a.b[ax] - coil[a.coil][ax];
                    ratio += b.var[ax] / a.var[ax];
                    z2_scat += e * e / a.var[ax];
                    z2_blk += e * e / b.var[ax];
                    n += 1.0;
                }
            }
            let (ratio, z2_scat, z2_blk) = (ratio / n, z2_scat / n, z2_blk / n);
            assert!(
                (ratio - expect).abs() < 0.1,
                "{method:?}: variance ratio {ratio}, expected {expect}"
            );
            assert!(
                // 114 values of a t² with about 20 degrees of freedom: mean 1.1, σ about 0.15
                (0.75..1.45).contains(&z2_blk) && z2_scat < 0.75 * z2_blk,
                "{method:?}: mean z² {z2_blk} with blocks, {z2_scat} from the scatter"
            );
        }
        // white noise alone: both estimates agree on average
        let (t, m, sched, _) = synthetic([0.8, -1.5, 2.0], 0.45, &[]);
        let (scat, _) = ext(&t, &m, &sched, Method::Trend, 0.0);
        let (blk, _) = ext(&t, &m, &sched, Method::Trend, 0.02);
        let ratio: f64 = scat
            .iter()
            .zip(&blk)
            .flat_map(|(a, b)| (0..3).map(move |ax| b.var[ax] / a.var[ax]))
            .sum::<f64>()
            / (3 * scat.len()) as f64;
        assert!((ratio - 1.0).abs() < 0.1, "white-noise ratio {ratio}");
    }

    #[test]
    fn slot_weights_are_the_extraction_as_a_linear_functional() {
        // a coil field curved in time, no earth field, no noise: extract's b equals Σ w c(τ) to
        // rounding, for both methods and both polarity orders; samples half a step off the flips
        // make both clusters symmetric in their halves
        let c = |tau: f64| {
            [
                (3.0 * tau).sin() + 2.0,
                tau.powi(3) - 0.5 * tau * tau,
                (0.7 * tau).exp(),
            ]
        };
        for positive_first in [true, false] {
            let sched = Schedule {
                n_coils: 1,
                first_slot_start: 1.0,
                half_period: 0.5,
                positive_first,
            };
            let mut t = Vec::new();
            let mut m = [Vec::new(), Vec::new(), Vec::new()];
            for k in 0..2000 {
                let tt = 0.0025 + k as f64 * 0.005;
                let x = (tt - 1.0) / 0.5;
                let j = x.floor() as i64;
                let first = j.rem_euclid(2) == 0;
                let pol = if j < 0 {
                    0.0
                } else if first == positive_first {
                    1.0
                } else {
                    -1.0
                };
                // the field relative to the slot's flip
                let flip = 1.0 + 0.5 * (2 * j.div_euclid(2) + 1) as f64;
                t.push(tt);
                for ax in 0..3 {
                    m[ax].push(pol * c(tt - flip)[ax]);
                }
            }
            for method in [Method::Trend, Method::Plain] {
                let (cyc, skipped) = ext(&t, &m, &sched, method, 0.0);
                assert!(skipped.is_empty() && cyc.len() >= 4, "{skipped:?}");
                for cy in &cyc {
                    let w = slot_weights(method, cy.n.0, cy.n.1, 0.5, 0.005, positive_first);
                    assert_eq!(w.len(), cy.n.0 + cy.n.1);
                    let sum: f64 = w.iter().map(|(_, w)| w).sum();
                    let first: f64 = w.iter().map(|(tau, w)| tau * w).sum();
                    assert!(
                        (sum - 1.0).abs() < 1e-12 && first.abs() < 1e-12,
                        "{sum} {first}"
                    );
                    for ax in 0..3 {
                        let model: f64 = w.iter().map(|&(tau, w)| w * c(tau)[ax]).sum();
                        assert!(
                            (model - cy.b[ax]).abs() < 1e-10,
                            "{method:?} positive_first {positive_first} axis {ax}: {model} vs {}",
                            cy.b[ax]
                        );
                    }
                    // and the curvature is really there (the even part of c): the flip's value differs
                    assert!((cy.b[1] - c(0.0)[1]).abs() > 1e-3, "{}", cy.b[1]);
                }
            }
        }
    }

    #[test]
    fn the_derotation_noise_variance_matches_a_monte_carlo_of_noisy_gyro_rates() {
        // at rest, no magnetometer noise, a gyro with white noise on z only: every cycle's error
        // is the derotation's; its mean square over many cycles against the predicted variance
        let sched = Schedule {
            n_coils: 1,
            first_slot_start: 1.0,
            half_period: 0.5,
            positive_first: true,
        };
        let (dt, sz) = (0.005, 3f64.to_radians());
        let earth = [150.0, 120.0, -440.0];
        let coil = [2.0, -1.0, 0.5];
        let mut r = Rng::new(11);
        let n = 2 * 200 * 400;
        let t: Vec<f64> = (0..n).map(|k| 0.0025 + k as f64 * dt).collect();
        let mut m = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for (k, &tt) in t.iter().enumerate() {
            let j = ((tt - 1.0) / 0.5).floor() as i64;
            let pol = if j < 0 {
                0.0
            } else if j % 2 == 0 {
                1.0
            } else {
                -1.0
            };
            for ax in 0..3 {
                m[ax][k] = earth[ax] + pol * coil[ax];
            }
        }
        let gz: Vec<f64> = (0..n).map(|_| r.gauss(sz)).collect();
        let zero = vec![0.0; n];
        let md = derotate(&t, [&zero, &zero, &gz], [&m[0], &m[1], &m[2]], &sched);
        let (cyc, _) = ext(&t, &md, &sched, Method::Trend, 0.0);
        assert!(cyc.len() > 350);
        let w = slot_weights(Method::Trend, cyc[0].n.0, cyc[0].n.1, 0.5, dt, true);
        // the variance add_derotation_noise gives each cycle (the slot's mean field is the earth's)
        let mut with = cyc.clone();
        add_derotation_noise(
            &mut with,
            &t,
            [&md[0], &md[1], &md[2]],
            &sched,
            Method::Trend,
            [0.0, 0.0, sz],
        );
        let pred = [0, 1, 2].map(|ax| {
            with.iter()
                .zip(&cyc)
                .map(|(a, b)| a.var[ax] - b.var[ax])
                .sum::<f64>()
                / cyc.len() as f64
        });
        let direct_pred =
            derotation_noise_var(derotation_noise_factor(&w, dt), earth, [0.0, 0.0, sz]);
        assert!(
            (pred[0] / direct_pred[0] - 1.0).abs() < 0.01,
            "{pred:?} vs {direct_pred:?}"
        );
        assert!(pred[2] == 0.0 && pred[0] > 0.0);
        for ax in 0..2 {
            let ms: f64 = cyc
                .iter()
                .map(|c| (c.b[ax] - coil[ax]).powi(2))
                .sum::<f64>()
                / cyc.len() as f64;
            // about 400 cycles: the mean square within ±20 % of its expectation
            assert!(
                (ms / pred[ax] - 1.0).abs() < 0.2,
                "axis {ax}: mean square {ms} against predicted {}",
                pred[ax]
            );
        }
        // the factor equals the direct double sum
        let direct: f64 = w
            .iter()
            .flat_map(|&(a, wa)| {
                w.iter().map(move |&(b, wb)| {
                    if a.signum() == b.signum() {
                        wa * wb * a.abs().min(b.abs())
                    } else {
                        0.0
                    }
                })
            })
            .sum::<f64>()
            * dt;
        let f = derotation_noise_factor(&w, dt);
        assert!((f - direct).abs() < 1e-12 * direct.abs(), "{f} vs {direct}");
    }

    #[test]
    fn the_white_noise_of_a_rate_stream_is_found_under_motion() {
        let mut r = Rng::new(5);
        let s = 0.16f64.to_radians();
        // turns of up to 30°/s with a vibration while moving, at rest a tenth of the time, and
        // white noise of 0.16°/s throughout
        let x: Vec<f64> = (0..100_000)
            .map(|k| {
                let tt = k as f64 * 0.005;
                let moving = (tt as i64) % 50 >= 5;
                let motion = if moving {
                    0.5 * (0.3 * tt).sin().max(0.0)
                        + 0.02 * (std::f64::consts::TAU * 23.0 * tt).sin()
                } else {
                    0.0
                };
                motion + r.gauss(s)
            })
            .collect();
        let est = white_noise_sigma(&x, 200).unwrap();
        assert!(est > s * 0.97 && est < s * 1.13, "{est} against {s}");
        // pure noise everywhere: the bias correction holds
        let y: Vec<f64> = (0..100_000).map(|_| r.gauss(0.05)).collect();
        let est = white_noise_sigma(&y, 200).unwrap();
        assert!((est / 0.05 - 1.0).abs() < 0.05, "{est} against 0.05");
        assert!(white_noise_sigma(&x[..100], 200).is_none());
    }

    #[test]
    fn gaps_nans_and_short_clusters_are_skipped_with_a_reason() {
        let drop: Vec<usize> = (1000..1010).collect();
        let (t, mut m, sched, _) = synthetic([0.0; 3], 0.45, &drop);
        m[1][3000] = f64::NAN;
        let (cyc, skipped) = ext(&t, &m, &sched, Method::Trend, 0.0);
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert!(skipped[0].reason.contains("gap") && skipped[1].reason.contains("NaN"));
        assert_eq!(cyc.len(), 36);
        let (_, skipped) = extract(
            &t,
            [&m[0], &m[1], &m[2]],
            &sched,
            0.2,
            70,
            Method::Trend,
            0.0,
        );
        assert!(
            skipped
                .iter()
                .filter(|s| s.reason.contains("too few"))
                .count()
                >= 36
        );
    }

    #[test]
    fn the_schedule_grid_is_detected_from_a_static_signal() {
        let (t, m, _, _) = synthetic([0.0; 3], 0.45, &[]);
        let g = detect_grid(&t, [&m[0], &m[1], &m[2]], 20, 1.0, 0.5).unwrap();
        assert!((g.half_period - 0.5).abs() < 1e-4, "{g:?}");
        // the grid passes through the switching instants 1.0 + k·0.5 (to within a sample)
        let off = ((g.phase - 1.0) / 0.5 - ((g.phase - 1.0) / 0.5).round()) * 0.5;
        assert!(off.abs() < 0.005, "phase {} (offset {off})", g.phase);
        assert!(g.edges > 60);
    }

    #[test]
    fn the_sphere_fit_recovers_a_hard_iron_offset_in_x_and_y_from_turns_about_z() {
        // a level platform turning about z through 1.5 turns in a field of 478 mGs, offset
        // (3, −2, 1.5) mGs: |m − (h_x, h_y, 0)| is constant, the fit exact; h_z is not fitted
        let (b, h) = ([220.0, 0.0, -424.0], [3.0, -2.0, 1.5]);
        let n = 2000;
        let mut m = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for j in 0..n {
            let psi = 3.0 * std::f64::consts::PI * j as f64 / n as f64;
            let (s, c) = psi.sin_cos();
            m[0][j] = c * b[0] + s * b[1] + h[0];
            m[1][j] = -s * b[0] + c * b[1] + h[1];
            m[2][j] = b[2] + h[2];
        }
        m[0][7] = f64::NAN; // skipped
        let f = hard_iron_fit([&m[0], &m[1], &m[2]]).unwrap();
        assert!(
            (f.offset[0] - 3.0).abs() < 1e-6 && (f.offset[1] + 2.0).abs() < 1e-6,
            "{f:?}"
        );
        assert_eq!(f.offset[2], 0.0);
        let r = (b[0] * b[0] + (b[2] + h[2]) * (b[2] + h[2])).sqrt();
        assert!(
            (f.radius - r).abs() < 1e-6 && f.rms < 1e-6 && f.used == n - 1,
            "{f:?}"
        );
        // a platform that never turns cannot show it
        let still = vec![1.0; 50];
        assert!(hard_iron_fit([&still, &still, &still]).is_none());
    }

    #[test]
    fn derotation_holds_a_room_fixed_field_still_while_the_platform_turns() {
        // a platform swinging about a tilted axis at up to 60 °/s (rate 60·sin(2πt/3) °/s): the
        // earth field turns in the body frame by hundreds of mGs per slot, not linearly; the coil
        // fields are given in the body frame at each flip
        let sched = Schedule {
            n_coils: 3,
            first_slot_start: 1.0,
            half_period: 0.5,
            positive_first: true,
        };
        let coil = [
            Vector3::new(12.0, -3.0, 7.5),
            Vector3::new(-0.8, 0.4, 2.0),
            Vector3::new(0.3, 0.1, -0.6),
        ];
        let earth = Vector3::new(150.0, 120.0, -440.0);
        let axis = Vector3::new(0.2, 0.0, 1.0).normalize();
        let (amp, per) = (60f64.to_radians(), 3.0);
        let om = std::f64::consts::TAU / per;
        let rate = |t: f64| amp * (om * t).sin();
        let angle = |t: f64| amp / om * (1.0 - (om * t).cos());
        let att = |t: f64| rot_matrix(&quat_from_rotvec(&(axis * angle(t))));
        let mut r = Rng::new(9);
        let (mut t, mut g, mut m) = (
            Vec::new(),
            [vec![], vec![], vec![]],
            [vec![], vec![], vec![]],
        );
        for k in 0..(40 * 200) {
            let tt = 0.003 + k as f64 / 200.0;
            t.push(tt);
            // body → room after time tt of constant rates
            let rb = att(tt);
            let x = (tt - sched.first_slot_start) / sched.half_period;
            let j = x.floor() as i64;
            let mut b = rb.transpose() * earth;
            if j >= 0 {
                // the coil field, fixed in the body frame of the slot's flip, seen from tt
                let slot = j / 2;
                let (c, _, f, _) = sched.slot(slot);
                let pol = if j % 2 == 0 { 1.0 } else { -1.0 };
                let rf = att(f);
                b += rb.transpose() * rf * coil[c] * pol;
            }
            for ax in 0..3 {
                g[ax].push(axis[ax] * rate(tt));
                m[ax].push(b[ax] + r.gauss(0.45));
            }
        }
        // derotate with the rates g, then the trend method
        let derotated = |g: &[Vec<f64>; 3]| {
            let mr = derotate(&t, [&g[0], &g[1], &g[2]], [&m[0], &m[1], &m[2]], &sched);
            ext(&t, &mr, &sched, Method::Trend, 0.0)
        };
        let (cyc, skipped) = derotated(&g);
        assert!(skipped.is_empty() && cyc.len() == 38, "{skipped:?}");
        let worst = cyc
            .iter()
            .flat_map(|c| {
                (0..3).map(move |ax| ((c.b[ax] - coil[c.coil][ax]) / c.var[ax].sqrt()).abs())
            })
            .fold(0.0f64, f64::max);
        assert!(worst < 4.0, "worst {worst}σ");
        // without the derotation the turn leaves errors of many mGs
        let (raw, _) = ext(&t, &m, &sched, Method::Trend, 0.0);
        let bad = raw
            .iter()
            .map(|c| (Vector3::from(c.b) - coil[c.coil]).norm())
            .fold(0.0f64, f64::max);
        assert!(bad > 5.0, "{bad}");
        // a NaN rate takes its slot out, with a reason
        g[2][3000] = f64::NAN;
        let (c2, sk) = derotated(&g);
        assert!(
            c2.len() == 37 && sk.len() == 1 && sk[0].reason.contains("NaN"),
            "{sk:?}"
        );
    }
}
