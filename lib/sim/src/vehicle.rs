//! Vehicle motion along the path: the speed profile from the seed's vehicle physics (seed 5.3.2.3),
//! start from rest, stops, and the full kinematic state (position, velocity, acceleration,
//! orientation, body rates) at any reference time.

use crate::path::Path;
use crate::terrain::Terrain;
use nalgebra::Vector3;
use nlos_core::campaign::CampaignConfig;
use nlos_core::rotation::{quat_from_euler, Quat};

use crate::profile::Profile;
pub use crate::profile::{Stalled, STEP};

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

/// The simulated motion: the speed profile (s, ṡ, s̈) every [`STEP`] seconds from t = 0
/// ([`Profile`], kept in bounded memory), the path and floor it runs on, its starts and stops.
#[derive(Debug, Clone)]
pub struct Motion {
    profile: Profile,
    /// IMU height above the floor
    pub imu_height: f64,
    /// reference times at which motion starts
    pub starts: Vec<f64>,
    /// reference times at which the platform comes to rest
    pub stops: Vec<f64>,
    /// end of the recording (reference time)
    pub t_end: f64,
}

impl Motion {
    /// Integrate the speed profile along `path` with stops at `stops_s` (arc lengths, each held
    /// for `stop_after_lap_s`) and a final stop at the end.
    pub fn simulate(
        cfg: &CampaignConfig,
        path: Path,
        terrain: Terrain,
        stops_s: &[f64],
    ) -> Result<Self, Stalled> {
        let (profile, tl) = Profile::integrate(cfg, path, terrain, stops_s)?;
        Ok(Self {
            profile,
            imu_height: cfg.platform.imu_height_m,
            starts: tl.starts,
            stops: tl.stops,
            t_end: tl.t_end,
        })
    }

    /// The path driven.
    pub fn path(&self) -> &Path {
        self.profile.path()
    }

    /// The floor.
    pub fn terrain(&self) -> &Terrain {
        self.profile.terrain()
    }

    fn interp(&self, t: f64) -> (f64, f64, f64) {
        let n = self.profile.len();
        let x = (t / STEP).clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n - 2);
        let f = x - i as f64;
        let (a, b) = self.profile.pair(i);
        let lerp = |u: f64, v: f64| u + f * (v - u);
        (lerp(a.s, b.s), lerp(a.sd, b.sd), lerp(a.sdd, b.sdd))
    }

    /// Kinematic state at reference time `t` (clamped to the recording).
    pub fn at(&self, t: f64) -> Kinematics {
        let (s, sd, sdd) = self.interp(t);
        self.at_s(s, sd, sdd)
    }

    /// Kinematic state from arc length and its derivatives.
    pub fn at_s(&self, s: f64, sd: f64, sdd: f64) -> Kinematics {
        let (p, psi, kappa) = self.profile.path_at(s);
        let (z, z1, z2) = self.terrain().along_path(p, psi, kappa);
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
        let i = self.profile.first_reaching(s_mark - 1e-9);
        if i == 0 {
            return 0.0;
        }
        if i >= self.profile.len() {
            return self.t_end;
        }
        let (a, b) = self.profile.pair(i - 1);
        let (a, b) = (a.s, b.s);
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
