//! Accuracy of a track (seed 7.3.4): deviations at the control-point crossings, the mean square
//! deviation MQA of (7.2), and the absolute position error against a truth track (evo's APE,
//! translation part, no alignment).

use crate::rotation::{rot_matrix, wrap_pi, yaw_of, Quat};
use nalgebra::{Vector3, Vector4};

/// A track: times (sorted), positions, optionally orientations and yaw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    /// reference times, s (strictly increasing)
    pub t: Vec<f64>,
    /// positions, m
    pub pos: Vec<Vector3<f64>>,
    /// orientations (body → local), if the track has them
    pub q: Option<Vec<Quat>>,
}

/// Why a track cannot be read at a time.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AtError {
    /// The time lies outside the track.
    #[error("t = {t} s lies outside the track ({t0} … {t1} s)")]
    Outside {
        /// requested time
        t: f64,
        /// first time of the track
        t0: f64,
        /// last time
        t1: f64,
    },
    /// One of the two samples around the time holds NaN.
    #[error("the track holds NaN at row {row} next to t = {t} s")]
    NaN {
        /// requested time
        t: f64,
        /// 1-based row of the offending sample
        row: usize,
    },
}

/// A track's position and (where it has one) orientation at a time, or why it has none there.
pub type Pose = Result<(Vector3<f64>, Option<Quat>), AtError>;

/// Normalised linear interpolation of quaternions (sign-aligned); exact at the samples.
pub fn nlerp(a: &Quat, b: &Quat, f: f64) -> Quat {
    let b = if a.dot(b) < 0.0 { -b } else { *b };
    let q = a * (1.0 - f) + b * f;
    q / q.norm()
}

impl Track {
    /// `piece`'s samples after this track's (pieces of one track: all with orientations or
    /// none).
    pub fn append(&mut self, piece: Track) {
        self.t.extend(piece.t);
        self.pos.extend(piece.pos);
        if let Some(q) = piece.q {
            self.q.get_or_insert_with(Vec::new).extend(q);
        }
    }

    /// Rows (1-based) whose position or orientation holds a NaN.
    pub fn nan_rows(&self) -> Vec<usize> {
        (0..self.t.len())
            .filter(|&i| {
                !self.t[i].is_finite()
                    || self.pos[i].iter().any(|v| !v.is_finite())
                    || self
                        .q
                        .as_ref()
                        .map(|q| q[i].iter().any(|v| !v.is_finite()))
                        .unwrap_or(false)
            })
            .map(|i| i + 1)
            .collect()
    }

    /// Position (and orientation) at time `t`, linear (and nlerp) between the two nearest samples.
    pub fn at(&self, t: f64) -> Pose {
        let (i0, i1) = self.neighbours(t)?;
        self.between(i0, i1, t)
    }

    /// The two samples [`Track::at`] interpolates between at `t` (the last two at the last time).
    pub(crate) fn neighbours(&self, t: f64) -> Result<(usize, usize), AtError> {
        self.inside(t)?;
        Ok(self.pair(self.t.partition_point(|&x| x <= t)))
    }

    /// [`Track::neighbours`] for a time at or after sample `from`'s (a cursor's last lower
    /// neighbour): the same pair, found by galloping forwards from there.
    pub(crate) fn neighbours_after(&self, t: f64, from: usize) -> Result<(usize, usize), AtError> {
        self.inside(t)?;
        let n = self.t.len();
        let from = if self.t[from.min(n - 1)] <= t {
            from.min(n - 1)
        } else {
            0
        };
        // the first time past t lies after from + step/2 (at most t) and at or before from + step
        let mut step = 1;
        while from + step < n && self.t[from + step] <= t {
            step *= 2;
        }
        let lo = from + step / 2;
        let hi = (from + step).min(n);
        Ok(self.pair(lo + self.t[lo..hi].partition_point(|&x| x <= t)))
    }

    /// An error unless `t` lies within the track's times.
    fn inside(&self, t: f64) -> Result<(), AtError> {
        let n = self.t.len();
        if n == 0 || !(t >= self.t[0] && t <= self.t[n - 1]) {
            return Err(AtError::Outside {
                t,
                t0: self.t.first().copied().unwrap_or(f64::NAN),
                t1: self.t.last().copied().unwrap_or(f64::NAN),
            });
        }
        Ok(())
    }

    /// The pair about `i`, the number of samples at or before the time.
    fn pair(&self, i: usize) -> (usize, usize) {
        let n = self.t.len();
        let i = i.clamp(1, n.max(2) - 1).min(n - 1);
        if n == 1 {
            (0, 0)
        } else {
            (i - 1, i)
        }
    }

    /// The interpolation between samples i0 and i1 at `t` (an error naming the row of a NaN).
    pub(crate) fn between(&self, i0: usize, i1: usize, t: f64) -> Pose {
        let f = if i1 == i0 {
            0.0
        } else {
            (t - self.t[i0]) / (self.t[i1] - self.t[i0])
        };
        for k in [i0, i1] {
            if self.pos[k].iter().any(|v| !v.is_finite())
                || self
                    .q
                    .as_ref()
                    .map(|q| q[k].iter().any(|v| !v.is_finite()))
                    .unwrap_or(false)
            {
                return Err(AtError::NaN { t, row: k + 1 });
            }
        }
        let p = self.pos[i0] * (1.0 - f) + self.pos[i1] * f;
        let q = self.q.as_ref().map(|q| nlerp(&q[i0], &q[i1], f));
        Ok((p, q))
    }
}

/// The deviation of a track from a control point at one crossing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deviation {
    /// estimate − reference, m (x, y of the crossing point; z of the IMU)
    pub d: Vector3<f64>,
    /// horizontal distance, m
    pub dxy: f64,
    /// yaw estimate − reference, rad (wrapped), where both exist
    pub dyaw: Option<f64>,
}

/// Deviation at a crossing at time `t` of the control point `cp` (floor coordinates): the
/// estimated crossing point is `p + R(q)·lever` (the lever arm through the current orientation;
/// horizontal components compared), the height is the IMU's, compared with `cp.z + imu_height`.
/// `yaw_ref` is the reference heading at `t`, if known.
pub fn deviation_at(
    track: &Track,
    t: f64,
    cp: &Vector3<f64>,
    lever: &[f64; 3],
    imu_height: f64,
    yaw_ref: Option<f64>,
) -> Result<Deviation, AtError> {
    let (p, q) = track.at(t)?;
    Ok(deviation_from(
        &p,
        q.as_ref(),
        cp,
        lever,
        imu_height,
        yaw_ref,
    ))
}

/// [`deviation_at`] from the track's position `p` and orientation `q` at the crossing.
pub fn deviation_from(
    p: &Vector3<f64>,
    q: Option<&Quat>,
    cp: &Vector3<f64>,
    lever: &[f64; 3],
    imu_height: f64,
    yaw_ref: Option<f64>,
) -> Deviation {
    let lever = Vector3::from(*lever);
    let arm = match (q, lever.norm() > 0.0) {
        (Some(q), true) => rot_matrix(q) * lever,
        _ => Vector3::zeros(),
    };
    let d = Vector3::new(
        p[0] + arm[0] - cp[0],
        p[1] + arm[1] - cp[1],
        p[2] - (cp[2] + imu_height),
    );
    let dyaw = match (q, yaw_ref) {
        (Some(q), Some(r)) => Some(wrap_pi(yaw_of(q) - r)),
        _ => None,
    };
    Deviation {
        d,
        dxy: d[0].hypot(d[1]),
        dyaw,
    }
}

/// Eq. (7.2): MQA σ = sqrt((1/n) Σ |p_ref − p_est|²) over the crossings, separately for xy, z
/// and yaw (rad). `None` where no crossing carries the quantity.
pub fn mqa(devs: &[Deviation]) -> (Option<f64>, Option<f64>, Option<f64>) {
    if devs.is_empty() {
        return (None, None, None);
    }
    let n = devs.len() as f64;
    let xy = (devs.iter().map(|d| d.dxy * d.dxy).sum::<f64>() / n).sqrt();
    let z = (devs.iter().map(|d| d.d[2] * d.d[2]).sum::<f64>() / n).sqrt();
    let yaws: Vec<f64> = devs.iter().filter_map(|d| d.dyaw).collect();
    let yaw = if yaws.is_empty() {
        None
    } else {
        Some((yaws.iter().map(|y| y * y).sum::<f64>() / yaws.len() as f64).sqrt())
    };
    (Some(xy), Some(z), yaw)
}

/// Absolute position error of `track` against `truth` at the track's own times (truth
/// interpolated): RMS, maximum, and the number of samples used (outside the truth or NaN: skipped
/// and counted in `skipped`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ape {
    /// RMS of |p − p_true|, m
    pub rms: f64,
    /// maximum, m
    pub max: f64,
    /// samples compared
    pub n: usize,
    /// samples skipped
    pub skipped: usize,
}

/// APE (translation, no alignment), as evo_ape computes it for associated poses.
pub fn ape(track: &Track, truth: &Track) -> Ape {
    let mut sum = ApeSum::default();
    for (i, &t) in track.t.iter().enumerate() {
        sum.add(&track.pos[i], truth.at(t).map(|(p, _)| p));
    }
    sum.finish()
}

/// [`ape`] a sample at a time.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApeSum {
    ss: f64,
    max: f64,
    n: usize,
    skipped: usize,
}

impl ApeSum {
    /// A track sample at `p` and the truth at its time (an error: outside the truth, or NaN).
    pub fn add<E>(&mut self, p: &Vector3<f64>, truth: Result<Vector3<f64>, E>) {
        match truth {
            Ok(pt) if p.iter().all(|v| v.is_finite()) => {
                let e = (p - pt).norm();
                self.ss += e * e;
                self.max = self.max.max(e);
                self.n += 1;
            }
            _ => self.skipped += 1,
        }
    }

    /// The figures of the samples added.
    pub fn finish(&self) -> Ape {
        let n = self.n;
        Ape {
            rms: if n > 0 {
                (self.ss / n as f64).sqrt()
            } else {
                f64::NAN
            },
            max: if n > 0 { self.max } else { f64::NAN },
            n,
            skipped: self.skipped,
        }
    }
}

/// Mean normalised estimation error squared of the position against the truth, per degree of
/// freedom: `NEES_xy = mean((Δx/σx)² + (Δy/σy)²)/2`, `NEES_z = mean((Δz/σz)²)`, with the track's
/// own σ (the diagonal it carries). A consistent covariance gives ≈ 1; ≫ 1 means optimistic.
/// Samples outside the truth or with a non-finite σ are skipped. `None` if nothing was compared.
pub fn nees(track: &Track, sd: &[[f64; 3]], truth: &Track) -> Option<(f64, f64, usize)> {
    let mut sum = NeesSum::default();
    for (i, &t) in track.t.iter().enumerate() {
        sum.add(&track.pos[i], &sd[i], truth.at(t).map(|(p, _)| p));
    }
    sum.finish()
}

/// [`nees`] a sample at a time.
#[derive(Debug, Clone, Copy, Default)]
pub struct NeesSum {
    sxy: f64,
    sz: f64,
    n: usize,
}

impl NeesSum {
    /// A track sample at `p` with σ `s`, and the truth at its time.
    pub fn add<E>(&mut self, p: &Vector3<f64>, s: &[f64; 3], truth: Result<Vector3<f64>, E>) {
        if !s.iter().all(|v| v.is_finite() && *v > 0.0) {
            return;
        }
        if let Ok(pt) = truth {
            let e = p - pt;
            if e.iter().all(|v| v.is_finite()) {
                self.sxy += ((e[0] / s[0]).powi(2) + (e[1] / s[1]).powi(2)) / 2.0;
                self.sz += (e[2] / s[2]).powi(2);
                self.n += 1;
            }
        }
    }

    /// (NEES_xy, NEES_z, samples compared), or `None` if nothing was compared.
    pub fn finish(&self) -> Option<(f64, f64, usize)> {
        let n = self.n;
        (n > 0).then(|| (self.sxy / n as f64, self.sz / n as f64, n))
    }
}

/// TUM trajectory format line: `t x y z qx qy qz qw` (scalar last).
pub fn tum_line(t: f64, p: &Vector3<f64>, q: &Quat) -> String {
    format!(
        "{t:.9} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}",
        p[0], p[1], p[2], q[1], q[2], q[3], q[0]
    )
}

/// Identity orientation, for tracks without one.
pub fn no_rotation() -> Quat {
    Vector4::new(1.0, 0.0, 0.0, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quat_from_euler;

    fn line_track(shift: Vector3<f64>) -> Track {
        // along x at 0.5 m/s, heading 0
        let t: Vec<f64> = (0..=100).map(|k| k as f64 * 0.1).collect();
        let pos = t
            .iter()
            .map(|&t| Vector3::new(0.5 * t, 2.0, 0.0) + shift)
            .collect();
        let q = Some(t.iter().map(|_| quat_from_euler(0.0, 0.0, 0.0)).collect());
        Track { t, pos, q }
    }

    #[test]
    fn truth_against_itself_is_zero_and_a_shift_gives_exactly_its_mqa() {
        let truth = line_track(Vector3::zeros());
        let cps = [
            (2.0, Vector3::new(1.0, 2.0, 0.0)),
            (5.0, Vector3::new(2.5, 2.0, 0.0)),
            (9.3, Vector3::new(4.65, 2.0, 0.0)),
        ];
        let devs: Vec<Deviation> = cps
            .iter()
            .map(|(t, p)| deviation_at(&truth, *t, p, &[0.0; 3], 0.0, Some(0.0)).unwrap())
            .collect();
        let (xy, z, yaw) = mqa(&devs);
        assert!(xy.unwrap() < 1e-12 && z.unwrap() < 1e-12 && yaw.unwrap() < 1e-12);
        assert_eq!(ape(&truth, &truth).rms, 0.0);
        let s = Vector3::new(0.3, -0.4, 0.12);
        let shifted = line_track(s);
        let devs: Vec<Deviation> = cps
            .iter()
            .map(|(t, p)| deviation_at(&shifted, *t, p, &[0.0; 3], 0.0, None).unwrap())
            .collect();
        let (xy, z, yaw) = mqa(&devs);
        assert!(
            (xy.unwrap() - 0.5).abs() < 1e-12 && (z.unwrap() - 0.12).abs() < 1e-12 && yaw.is_none()
        );
        let a = ape(&shifted, &truth);
        assert!((a.rms - s.norm()).abs() < 1e-12 && (a.max - s.norm()).abs() < 1e-12 && a.n == 101);
    }

    #[test]
    fn galloping_from_an_earlier_sample_finds_the_pair_the_search_finds() {
        // irregular times (gaps of 1 to 40 units); queries on, between, before and after them
        let t: Vec<f64> = (0..300)
            .scan(0.0, |s, i| {
                *s += 1.0 + ((i * 37) % 40) as f64;
                Some(*s)
            })
            .collect();
        let track = Track {
            pos: vec![Vector3::zeros(); t.len()],
            q: None,
            t: t.clone(),
        };
        let queries = t
            .iter()
            .flat_map(|&x| [x - 0.5, x, x + 0.25])
            .chain([-1.0, 1e9]);
        for q in queries {
            let want = track.neighbours(q);
            let lower = want.map_or(0, |(i0, _)| i0);
            for from in [
                0,
                lower / 3,
                lower.saturating_sub(1),
                lower,
                lower + 1,
                lower + 50,
                10_000,
            ] {
                assert_eq!(
                    track.neighbours_after(q, from),
                    want,
                    "t = {q}, from {from}"
                );
            }
        }
        // one sample, and the last time
        let one = Track {
            t: vec![3.0],
            pos: vec![Vector3::zeros()],
            q: None,
        };
        assert_eq!(one.neighbours_after(3.0, 0), Ok((0, 0)));
        assert_eq!(track.neighbours_after(t[299], 0), Ok((298, 299)));
    }

    #[test]
    fn interpolation_and_lever_arm_on_a_hand_made_case() {
        // two samples: at t=0 at the origin heading east, at t=2 at (2, 0, 0.4) heading north
        let track = Track {
            t: vec![0.0, 2.0],
            pos: vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(2.0, 0.0, 0.4)],
            q: Some(vec![
                quat_from_euler(0.0, 0.0, 0.0),
                quat_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            ]),
        };
        let (p, q) = track.at(0.5).unwrap();
        assert!((p - Vector3::new(0.5, 0.0, 0.1)).norm() < 1e-15);
        // nlerp at a quarter: heading atan2(0.25·sin45·…) — check against the closed form
        let q = q.unwrap();
        let (a, b) = (
            quat_from_euler(0.0, 0.0, 0.0),
            quat_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let want = (a * 0.75 + b * 0.25).normalize();
        assert!((q - want).norm() < 1e-15);
        // the lever arm (0.2 m ahead) at t = 2 points north: crossing point (2, 0.2)
        let dev = deviation_at(
            &track,
            2.0,
            &Vector3::new(2.0, 0.2, 0.3),
            &[0.2, 0.0, 0.0],
            0.1,
            Some(std::f64::consts::FRAC_PI_2),
        )
        .unwrap();
        assert!(dev.dxy < 1e-15, "{:?}", dev);
        assert!((dev.d[2] - 0.0).abs() < 1e-15 && dev.dyaw.unwrap().abs() < 1e-15);
        assert!(matches!(track.at(2.5), Err(AtError::Outside { .. })));
        let mut bad = track.clone();
        bad.pos[1][0] = f64::NAN;
        assert_eq!(bad.at(1.0), Err(AtError::NaN { t: 1.0, row: 2 }));
        assert_eq!(bad.nan_rows(), vec![2]);
    }

    #[test]
    fn nees_of_errors_at_one_sigma_is_one() {
        let t: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let truth = Track {
            t: t.clone(),
            pos: t.iter().map(|_| Vector3::zeros()).collect(),
            q: None,
        };
        let track = Track {
            t: t.clone(),
            pos: t.iter().map(|_| Vector3::new(0.2, -0.3, 0.5)).collect(),
            q: None,
        };
        let sd = vec![[0.2, 0.3, 0.25]; 10];
        let (xy, z, n) = nees(&track, &sd, &truth).unwrap();
        assert_eq!(n, 10);
        assert!(
            (xy - 1.0).abs() < 1e-12 && (z - 4.0).abs() < 1e-12,
            "{xy} {z}"
        );
    }
}
