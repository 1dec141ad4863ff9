//! Rotation compensation: every sample of a slot in the body frame at its flip.

use super::extract::Schedule;
use crate::rotation::{
    quat_from_rotvec, quat_identity, quat_mul, quat_normalize, rot_matrix, Quat,
};
use nalgebra::Vector3;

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
    let mut s = Derotation::new(sched);
    let mut out: [Vec<f64>; 3] = Default::default();
    s.push(t, gyr, mag);
    s.finish();
    s.drain_into(&mut out);
    out
}

/// [`derotate`] a batch of samples at a time: the same numbers bit for bit. `push` the batches
/// in order and [`Derotation::drain_into`] what is final (every sample before the next slot to
/// do); after [`Derotation::finish`] everything is. Holds the samples from the open slot on.
#[derive(Debug, Clone)]
pub struct Derotation {
    sched: Schedule,
    /// samples base.. : times, rates, magnetometer, attitude, bad-rate mark, and the output
    base: usize,
    t: Vec<f64>,
    w: Vec<Vector3<f64>>,
    m: Vec<Vector3<f64>>,
    q: Vec<Quat>,
    bad: Vec<bool>,
    out: Vec<Vector3<f64>>,
    /// samples before this one (from the stream's start) are final and not yet handed out from
    /// `emitted` on
    emitted: usize,
    /// the next slot to rotate (none before the first sample)
    next_slot: Option<i64>,
    ended: bool,
}

impl Derotation {
    /// A stream to be rotated with the schedule `sched`.
    pub fn new(sched: &Schedule) -> Self {
        Derotation {
            sched: sched.clone(),
            base: 0,
            t: Vec::new(),
            w: Vec::new(),
            m: Vec::new(),
            q: Vec::new(),
            bad: Vec::new(),
            out: Vec::new(),
            emitted: 0,
            next_slot: None,
            ended: false,
        }
    }

    /// The next samples: times, rates (rad/s), magnetometer, all of one length.
    pub fn push(&mut self, t: &[f64], gyr: [&[f64]; 3], mag: [&[f64]; 3]) {
        for k in 0..t.len() {
            let w = Vector3::new(gyr[0][k], gyr[1][k], gyr[2][k]);
            let m = Vector3::new(mag[0][k], mag[1][k], mag[2][k]);
            self.append(t[k], w, m);
        }
        self.rotate_slots();
    }

    /// No sample follows: the last slots are rotated.
    pub fn finish(&mut self) {
        self.ended = true;
        self.rotate_slots();
    }

    /// The final samples not handed out yet, appended to `out` (one vector per axis).
    pub fn drain_into(&mut self, out: &mut [Vec<f64>; 3]) {
        let upto = if self.ended {
            self.base + self.t.len()
        } else {
            self.final_before()
        };
        for j in self.emitted..upto {
            let r = self.out[j - self.base];
            for ax in 0..3 {
                out[ax].push(r[ax]);
            }
        }
        self.emitted = upto;
        // what later slots still read: from the sample before the next slot's first on
        let keep = upto.saturating_sub(1).max(self.base);
        if keep > self.base + (1 << 14) {
            let k = keep - self.base;
            self.t.drain(..k);
            self.w.drain(..k);
            self.m.drain(..k);
            self.q.drain(..k);
            self.bad.drain(..k);
            self.out.drain(..k);
            self.base = keep;
        }
    }

    /// Samples before this index are outside every slot still to rotate.
    fn final_before(&self) -> usize {
        match self.next_slot {
            None => self.base,
            Some(k) => {
                let (_, s, _, _) = self.sched.slot(k);
                self.base + self.t.partition_point(|&x| x < s)
            }
        }
    }

    /// One sample's attitude (q_k = q_{k−1} ∘ Δq(ω̄ Δt); a step with a NaN rate is not taken
    /// and marks its sample).
    fn append(&mut self, t: f64, w: Vector3<f64>, m: Vector3<f64>) {
        let (q, bad) = match self.t.len() {
            0 if self.base == 0 => (quat_identity(), !w.iter().all(|v| v.is_finite())),
            n => {
                let d = Self::step(self.w[n - 1], w, t - self.t[n - 1], 1.0);
                match d.iter().all(|v| v.is_finite()) {
                    true => (quat_normalize(&quat_mul(&self.q[n - 1], &d)), false),
                    false => (self.q[n - 1], true),
                }
            }
        };
        if self.next_slot.is_none() {
            let h2 = 2.0 * self.sched.half_period;
            self.next_slot = Some((((t - self.sched.first_slot_start) / h2).floor() as i64).max(0));
        }
        self.t.push(t);
        self.w.push(w);
        self.m.push(m);
        self.q.push(q);
        self.bad.push(bad);
        self.out.push(m);
    }

    /// The rotation of a step of `dt` between rates `w0` and `w1`, for the fraction `frac` of it.
    fn step(w0: Vector3<f64>, w1: Vector3<f64>, dt: f64, frac: f64) -> Quat {
        let wm = (w0 + w1) * 0.5;
        quat_from_rotvec(&(wm * (dt * frac)))
    }

    /// Rotate every slot whose samples are all in (a sample at or after its end, or the end).
    fn rotate_slots(&mut self) {
        let (Some(mut k), n) = (self.next_slot, self.base + self.t.len()) else {
            return;
        };
        // with one sample no step exists (the whole stream's derotation leaves it as it is)
        if self.sched.half_period <= 0.0 || n < 2 {
            return;
        }
        let last = self.t[self.t.len() - 1];
        let h2 = 2.0 * self.sched.half_period;
        let k1 = ((last - self.sched.first_slot_start) / h2).ceil() as i64;
        loop {
            let (_, s, f, e) = self.sched.slot(k);
            if (!self.ended && last < e) || (self.ended && k > k1) {
                break;
            }
            self.rotate_slot(s, f, e, n);
            k += 1;
        }
        self.next_slot = Some(k);
    }

    /// One slot [s, e) with its flip at f; `n`: the samples pushed.
    fn rotate_slot(&mut self, s: f64, f: f64, e: f64, n: usize) {
        let b = self.base;
        let i0 = b + self.t.partition_point(|&x| x < s);
        let i1 = b + self.t.partition_point(|&x| x < e);
        if i0 >= i1 {
            return;
        }
        let i_f = (b + self.t.partition_point(|&x| x < f)).clamp(1, n - 1);
        let (lo, hi) = (i_f - 1 - b, i_f - b);
        let frac = ((f - self.t[lo]) / (self.t[hi] - self.t[lo])).clamp(0.0, 1.0);
        let d = Self::step(self.w[lo], self.w[hi], self.t[hi] - self.t[lo], frac);
        let rft = rot_matrix(&quat_mul(&self.q[lo], &d)).transpose();
        let (j0, j1) = (i0 - b, i1 - b);
        if self.bad[j0..j1].iter().any(|&x| x) {
            self.out[j0..j1].fill(Vector3::repeat(f64::NAN));
            return;
        }
        for j in j0..j1 {
            self.out[j] = rft * rot_matrix(&self.q[j]) * self.m[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// 200 Hz with a gap, turning at varying rates, NaN rates in two places; the schedule's
    /// first slot after the stream's start.
    fn stream(n: usize, seed: u64) -> (Vec<f64>, [Vec<f64>; 3], [Vec<f64>; 3]) {
        let mut r = Rng::new(seed);
        let t: Vec<f64> = (0..n)
            .map(|i| 3.0 + i as f64 * 0.005 + if i > n / 3 { 0.7 } else { 0.0 })
            .collect();
        let mut g: [Vec<f64>; 3] = Default::default();
        let mut m: [Vec<f64>; 3] = Default::default();
        for (i, &ti) in t.iter().enumerate() {
            for ax in 0..3 {
                g[ax].push(0.3 * (0.05 * ti * (ax + 1) as f64).sin() + 0.01 * r.normal());
                m[ax].push(200.0 * (ax as f64 - 1.0) + 5.0 * r.normal() + (i % 50) as f64);
            }
        }
        g[1][n / 2] = f64::NAN;
        g[2][n - 3] = f64::NAN;
        (t, g, m)
    }

    fn chunked(
        t: &[f64],
        g: &[Vec<f64>; 3],
        m: &[Vec<f64>; 3],
        sched: &Schedule,
        size: usize,
    ) -> [Vec<f64>; 3] {
        let mut s = Derotation::new(sched);
        let mut out: [Vec<f64>; 3] = Default::default();
        let mut a = 0;
        while a < t.len() {
            let b = (a + size).min(t.len());
            s.push(
                &t[a..b],
                [&g[0][a..b], &g[1][a..b], &g[2][a..b]],
                [&m[0][a..b], &m[1][a..b], &m[2][a..b]],
            );
            s.drain_into(&mut out);
            a = b;
        }
        s.finish();
        s.drain_into(&mut out);
        out
    }

    #[test]
    fn the_stream_rotates_every_sample_as_the_whole_recording_does_bit_for_bit() {
        for (seed, half, first) in [(1, 0.25, 5.0), (2, 0.1, 0.0), (3, 0.4, 3.0)] {
            let (t, g, m) = stream(60_000, seed);
            let sched = Schedule {
                n_coils: 3,
                first_slot_start: first,
                half_period: half,
                positive_first: true,
            };
            let whole = derotate(&t, [&g[0], &g[1], &g[2]], [&m[0], &m[1], &m[2]], &sched);
            assert!(
                whole[0].iter().any(|x| x.is_nan()),
                "a slot with a NaN rate"
            );
            for size in [1, 2, 37, 4096, 60_000] {
                let got = chunked(&t, &g, &m, &sched, size);
                for ax in 0..3 {
                    assert_eq!(got[ax].len(), t.len());
                    for (j, (a, b)) in got[ax].iter().zip(&whole[ax]).enumerate() {
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "seed {seed}, chunks of {size}, axis {ax}, sample {j}"
                        );
                    }
                }
            }
        }
    }
}
