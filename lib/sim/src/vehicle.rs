//! Vehicle motion along the path: the speed profile from the seed's vehicle physics (seed 5.3.2.3),
//! start from rest, stops, and the full kinematic state (position, velocity, acceleration,
//! orientation, body rates) at any reference time.

use crate::path::Path;
use crate::terrain::Terrain;
use nalgebra::Vector3;
use nlos_core::campaign::CampaignConfig;
use nlos_core::rotation::{quat_from_euler, Quat};
use nlos_core::G0;

/// Internal integration step, s.
pub const STEP: f64 = 1e-3;

/// The kinematic state at one instant (local frame unless stated).
#[derive(Debug, Clone, Copy)]
pub struct Kinematics {
    /// arc length along the horizontal path, m
    pub s: f64,
    /// position of the IMU, m
    pub pos: Vector3<f64>,
    /// velocity, m/s
    pub vel: Vector3<f64>,
    /// acceleration, m/s²
    pub acc: Vector3<f64>,
    /// orientation (body → local)
    pub q: Quat,
    /// angular rate in the body frame, rad/s
    pub omega_body: Vector3<f64>,
    /// speed |v|, m/s
    pub speed: f64,
    /// pitch, rad (positive: nose down, i.e. downhill)
    pub pitch: f64,
    /// yaw, rad
    pub yaw: f64,
}

/// The simulated motion: samples of (s, ṡ, s̈) every [`STEP`] seconds from t = 0.
#[derive(Debug, Clone)]
pub struct Motion {
    /// path
    pub path: Path,
    /// floor
    pub terrain: Terrain,
    s: Vec<f64>,
    sd: Vec<f64>,
    sdd: Vec<f64>,
    /// IMU height above the floor
    pub imu_height: f64,
    /// reference times at which motion starts
    pub starts: Vec<f64>,
    /// reference times at which the platform comes to rest
    pub stops: Vec<f64>,
    /// end of the recording (reference time)
    pub t_end: f64,
}

/// The slowest the platform crawls up a ramp, m/s.
const MIN_UPHILL_MPS: f64 = 0.05;

/// The speed profile never reached the end of the path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the drive stalled at {s:.1} m of the path after {t:.0} s (the speed profile never reached the end)")]
pub struct Stalled {
    /// arc length reached, m
    pub s: f64,
    /// time, s
    pub t: f64,
}

impl Motion {
    /// Integrate the speed profile along `path` with stops at `stops_s` (arc lengths, each held
    /// for `hold_s`) and a final stop at the end.
    pub fn simulate(
        cfg: &CampaignConfig,
        path: Path,
        terrain: Terrain,
        stops_s: &[f64],
    ) -> Result<Self, Stalled> {
        let m = &cfg.motion;
        let veh = &cfg.vehicle;
        let mu = veh.alpha_max_deg.to_radians().tan();
        let alpha_max = veh.alpha_max_deg.to_radians();
        let c = veh.c_mps();
        let omega = m.speed_response_rad_s;
        let len = path.len();
        // a drive that takes twenty times its length at the slowest crawl has stalled
        let holds = m.rest_before_s + m.rest_after_s + m.stop_after_lap_s * stops_s.len() as f64;
        let t_limit = holds + 20.0 * len / MIN_UPHILL_MPS.min(m.speed_mps) + 600.0;
        let mut stop_points: Vec<(f64, f64)> =
            stops_s.iter().map(|&s| (s, m.stop_after_lap_s)).collect();
        stop_points.push((len, m.rest_after_s));
        let (mut s, mut w, mut a) = (0.0f64, 0.0f64, 0.0f64);
        let mut t = 0.0;
        let (mut ss, mut sds, mut sdds) = (Vec::new(), Vec::new(), Vec::new());
        let mut push = |s: f64, sd: f64, sdd: f64| {
            ss.push(s);
            sds.push(sd);
            sdds.push(sdd);
        };
        let mut starts = Vec::new();
        let mut stops = Vec::new();
        let hold = |n: f64, s: f64, push: &mut dyn FnMut(f64, f64, f64), t: &mut f64| {
            let k = (n / STEP).round() as usize;
            for _ in 0..k {
                push(s, 0.0, 0.0);
                *t += STEP;
            }
        };
        hold(m.rest_before_s, 0.0, &mut push, &mut t);
        for &(s_stop, hold_s) in &stop_points {
            starts.push(t);
            loop {
                let (p, h, k) = path.at(s);
                let (_, z1, z2) = terrain.along_path(p, h, k);
                let sec = (1.0 + z1 * z1).sqrt();
                let pitch = -z1.atan();
                // (5.46) uphill; a slow platform on a steep ramp still crawls up (the model, fitted
                // at the seed's speed, would ask for a negative speed and the run would never end)
                let slope_target = |pitch: f64| {
                    if pitch < 0.0 {
                        (m.speed_mps + c * (-pitch).sin()).max(MIN_UPHILL_MPS)
                    } else {
                        m.speed_mps
                    }
                };
                // a driver who slows for the ramp ahead (none: the ramp under the platform only)
                let mut target = slope_target(pitch);
                if m.ramp_lookahead_m > 0.0 {
                    let (pa, ha, ka) = path.at((s + m.ramp_lookahead_m).min(len));
                    target = target.min(slope_target(-terrain.along_path(pa, ha, ka).1.atan()));
                }
                let brake_limit = (2.0 * m.brake_mps2 * (s_stop - s).max(0.0)).sqrt();
                let braking = brake_limit < target;
                target = target.min(brake_limit);
                let rolls = m.downhill == nlos_core::campaign::Downhill::Roll;
                if rolls && pitch > alpha_max && !braking && w > 0.0 {
                    // (5.44): downhill beyond α_max the slope force wins over static friction
                    a = G0 * (pitch.sin() - mu * pitch.cos());
                } else {
                    let jerk = omega * omega * (target - w) - 2.0 * omega * a;
                    a = (a + jerk * STEP).clamp(-4.0 * m.brake_mps2, m.max_accel_mps2);
                }
                w = (w + a * STEP).max(0.0);
                let sd = w / sec;
                let sdd = (a - sd * sd * z1 * z2 / sec) / sec;
                s += sd * STEP;
                t += STEP;
                if t > t_limit {
                    return Err(Stalled { s, t });
                }
                if s >= s_stop - 1e-6 || (w < 1e-3 && s_stop - s < 2e-3) {
                    s = s_stop;
                    w = 0.0;
                    a = 0.0;
                    push(s, 0.0, 0.0);
                    stops.push(t);
                    break;
                }
                push(s, sd, sdd);
            }
            hold(hold_s, s, &mut push, &mut t);
        }
        Ok(Self {
            path,
            terrain,
            s: ss,
            sd: sds,
            sdd: sdds,
            imu_height: cfg.platform.imu_height_m,
            starts,
            stops,
            t_end: t,
        })
    }

    fn interp(&self, t: f64) -> (f64, f64, f64) {
        let n = self.s.len();
        let x = (t / STEP).clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n - 2);
        let f = x - i as f64;
        let lerp = |v: &Vec<f64>| v[i] + f * (v[i + 1] - v[i]);
        (lerp(&self.s), lerp(&self.sd), lerp(&self.sdd))
    }

    /// Kinematic state at reference time `t` (clamped to the recording).
    pub fn at(&self, t: f64) -> Kinematics {
        let (s, sd, sdd) = self.interp(t);
        self.at_s(s, sd, sdd)
    }

    /// Kinematic state from arc length and its derivatives.
    pub fn at_s(&self, s: f64, sd: f64, sdd: f64) -> Kinematics {
        let (p, psi, kappa) = self.path.at(s);
        let (z, z1, z2) = self.terrain.along_path(p, psi, kappa);
        let (sp, cp) = psi.sin_cos();
        let tdir = Vector3::new(cp, sp, z1);
        let vel = tdir * sd;
        let acc = tdir * sdd + Vector3::new(-kappa * sp, kappa * cp, z2) * (sd * sd);
        let pitch = -z1.atan();
        let psi_dot = kappa * sd;
        let pitch_dot = -z2 * sd / (1.0 + z1 * z1);
        let omega_body = Vector3::new(-psi_dot * pitch.sin(), pitch_dot, psi_dot * pitch.cos());
        Kinematics {
            s,
            pos: Vector3::new(p[0], p[1], z + self.imu_height),
            vel,
            acc,
            q: quat_from_euler(0.0, pitch, psi),
            omega_body,
            speed: vel.norm(),
            pitch,
            yaw: psi,
        }
    }

    /// First reference time at which the arc length reaches `s_mark`.
    pub fn time_at(&self, s_mark: f64) -> f64 {
        if s_mark <= 0.0 {
            // the platform rests on its first point until it starts: it crosses it on leaving
            return self.starts.first().copied().unwrap_or(0.0);
        }
        let i = self.s.partition_point(|&x| x < s_mark - 1e-9);
        if i == 0 {
            return 0.0;
        }
        if i >= self.s.len() {
            return self.t_end;
        }
        let (a, b) = (self.s[i - 1], self.s[i]);
        let f = if b > a { (s_mark - a) / (b - a) } else { 0.0 };
        ((i - 1) as f64 + f) * STEP
    }

    /// Reference times at which the arc length crosses each of the given values (sorted output).
    pub fn times_at(&self, marks: &[f64]) -> Vec<f64> {
        let mut v: Vec<f64> = marks.iter().map(|&m| self.time_at(m)).collect();
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v
    }
}
