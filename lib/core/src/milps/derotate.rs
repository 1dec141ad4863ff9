//! Rotation compensation: every sample of a slot in the body frame at its flip.

use super::extract::Schedule;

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
