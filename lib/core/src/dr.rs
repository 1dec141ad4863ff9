//! Dead reckoning: the prediction half of `fuse` (seed ch. 5, SPEC §5–§6).
//!
//! [`process`] turns raw IMU samples into extracted rates and dynamic accelerations with their
//! variances (seed 5.2); [`run`] integrates them with the motion model (5.22)/(5.52) and the
//! seed's modifications (5.3.2): ZUPT, centripetal speed in curves (5.35), slope physics (5.44)/(5.46)
//! and the barometric height (5.47)/(5.50). [`strapdown`] is the plain integration of the raw
//! signals that shows what the processing buys.

use crate::inertial::{
    baro_height, gravity_compensation, process_channel, Channel, Gravity, PeakParams, TiltParams,
};
use crate::motion::{self, Cov, State};
use crate::rotation::{quat_from_euler, quat_from_rotvec, quat_mul, quat_normalize, rot_matrix};
use crate::G0;
use nalgebra::{SMatrix, Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// Parameters of the inertial processing and dead reckoning, with the seed's values as defaults
/// (Table 5.1, 5.3.2, Table 7.5). Every modification can be switched off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DrConfig {
    /// order n of the moving average and windowed variance (5.3)/(5.4); odd (seed: 51 ≈ 0.25 s)
    pub window: usize,
    /// peak threshold ε of the rates, °/s (Table 5.1: 5–10)
    pub gyro_eps_dps: f64,
    /// minimum duration Δt_ε of a rate peak, s (Table 5.1: 0.25–0.5)
    pub gyro_dt_eps_s: f64,
    /// peak threshold ε of the dynamic accelerations, m/s² (Table 5.1: 0.8–1.3)
    pub acc_eps_mps2: f64,
    /// minimum duration Δt_ε of an acceleration peak, s (Table 5.1: 0.25–0.5)
    pub acc_dt_eps_s: f64,
    /// a kept peak extends down to this fraction of its maximum on both flanks (seed 5.2.1: 0.1)
    pub flank: f64,
    /// not in the seed: a start from rest (a stop) that no peak above `acc_eps_mps2` marks, a
    /// gentle one, is taken from the forward acceleration's largest peak above this, m/s²,
    /// within `start_window_s` after leaving rest (before coming to rest); 0: off, the seed's
    /// extraction alone
    pub start_acc_eps_mps2: f64,
    /// … looked for this long after the rest ends (before it begins), s
    pub start_window_s: f64,
    /// tilt reset (5.19)–(5.20): level while |smoothed a_z − g0| < this, m/s²
    pub level_eps_mps2: f64,
    /// … for at least this long, s
    pub level_dt_s: f64,
    /// the level test looks at a_z averaged over this window, s (longer than the (5.3) window:
    /// the platform's vibration leaves ±0.1 m/s² in a 0.25 s mean)
    pub level_window_s: f64,
    /// also reset roll and pitch of the state's quaternion where the sensor is level (not in the
    /// seed: it keeps the velocity horizontal on the flat)
    pub level_attitude: bool,
    /// not in the seed: with `level_attitude`, carry the re-laid velocity's dependence on the
    /// heading into the covariance (`level_state_cov`)
    pub level_attitude_cov: bool,
    /// zero-velocity update (5.3.2.1)
    pub zupt: bool,
    /// ZUPT threshold on the windowed variances (5.4) of all three raw accelerations, m²/s⁴
    pub zupt_eps: f64,
    /// centripetal speed in curves (5.35)
    pub centripetal: bool,
    /// the lateral dynamic acceleration counts as significant above this, m/s²
    pub centripetal_min_mps2: f64,
    /// not in the seed: after a curve of at least `centripetal_min_s`, keep the curve's
    /// least-squares speed Σÿφ̇z/Σφ̇z² (5.35) as the straight-line speed instead of restoring the
    /// speed before the curve (corrects the speed lost in the flanks of the start peak)
    pub centripetal_keep: bool,
    /// shortest curve whose speed is kept, s
    pub centripetal_min_s: f64,
    /// not in the seed: after a ramp down which the platform rolled ((5.44)), integrate the
    /// braking peak that follows down to the flat speed instead of setting the flat speed at once
    pub brake_after_roll: bool,
    /// the braking ends at the flat speed, or after this long, s
    pub brake_max_s: f64,
    /// slope physics (5.44)/(5.46)
    pub slope: bool,
    /// the platform is on a slope where |pitch| exceeds this, degrees
    pub slope_min_deg: f64,
    /// α_max of (5.40), degrees (μ = tan α_max)
    pub alpha_max_deg: f64,
    /// platform mass m, kg (seed: 4.8)
    pub mass_kg: f64,
    /// speed constant c_v, s/kg (Table 5.2, mean); c = m·g0·c_v (5.46)
    pub c_v_s_per_kg: f64,
    /// covariance with the full state Jacobian (∂C/∂q included) instead of the seed's Φ (5.30)
    pub full_jacobian: bool,
    /// Q_uu and Q_φφ (5.53)/(5.63) from the variance of the window mean, (5.4)/n, instead of the
    /// windowed variance itself (the seed): the extracted signals are window means
    pub variance_of_mean: bool,
    /// initial σ of the position, m (Table 7.5: 0.1)
    pub sigma_pos_m: f64,
    /// initial σ of the velocity, m/s (Table 7.5: 0.01)
    pub sigma_vel_mps: f64,
    /// initial σ of each quaternion element (Table 7.5: 0.01)
    pub sigma_quat: f64,
    /// σ of the velocity after a ZUPT, m/s
    pub sigma_zupt_mps: f64,
    /// not in the seed: a velocity random walk added to the covariance, m/s/√s — the speed errors
    /// of the modifications (restored speeds, slope and curve models) are in no term of (5.52);
    /// without it an updated filter grows overconfident and rejects the readings that would
    /// correct it (0 = off)
    pub vel_random_walk: f64,
    /// not in the seed: σ of the along-track speed whenever a model sets it (entering or leaving
    /// a curve or slope, (5.35), (5.44), (5.46)), m/s (0 = off)
    pub sigma_speed_model_mps: f64,
    /// not in the seed: σ of the heading error a curve leaves behind, relative to the angle turned
    /// (a gyro scale-factor error, and a bias, act only inside the rate peaks: the extraction
    /// zeroes the rates outside them). Added to the quaternion's covariance along the heading when
    /// a z-rate peak ends, as one error per curve — within a curve the error is fully correlated,
    /// which no white term of (5.63) describes (0 = off)
    pub sigma_turn_rel: f64,
    /// not in the seed: a horizontal position random walk across the heading, m/√s (0 = off)
    pub lateral_random_walk_mps: f64,
    /// accelerometer range, m/s² (Table 3.2: ±98.1); samples at the range are saturated
    pub acc_range_mps2: f64,
    /// gyroscope range, °/s (Table 3.2: ±450)
    pub gyr_range_dps: f64,
    /// gaps in the IMU stream up to this long are bridged (the step uses the real Δt); a longer
    /// gap stops `fuse` with the time of the gap, s
    pub max_gap_s: f64,
    /// the seed's route-3 experiment (7.4.3): white noise of this σ added to the *extracted*
    /// z-rate φ̂z, with its variance added to Q_φφ, so that the heading drifts, °/s (0 = off)
    pub gyro_z_corruption_dps: f64,
    /// seed of that noise
    pub gyro_z_corruption_seed: u64,
    /// barometer (5.3.2.4)
    pub baro: BaroConfig,
}

/// Barometric height (seed 5.3.2.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaroConfig {
    /// LMS window n (seed: 51)
    pub window: usize,
    /// LMS step size ν, 1/mbar² (seed: 10⁻⁹)
    pub nu: f64,
    /// desired output d and ρ_ref of (5.47), mbar (5.49: 1000)
    pub p0_mbar: f64,
    /// σ of the barometric height, m (seed: 0.1–0.2)
    pub sigma_m: f64,
    /// the height is fused (5.50) once per this interval, s (consecutive barometric heights are
    /// correlated through the LMS window; fusing every sample would over-trust them)
    pub interval_s: f64,
}

impl Default for BaroConfig {
    fn default() -> Self {
        Self {
            window: 51,
            nu: 1e-9,
            p0_mbar: 1000.0,
            sigma_m: 0.15,
            interval_s: 1.0,
        }
    }
}

impl Default for DrConfig {
    fn default() -> Self {
        Self {
            window: 51,
            gyro_eps_dps: 5.0,
            gyro_dt_eps_s: 0.25,
            acc_eps_mps2: 0.8,
            start_acc_eps_mps2: 0.15,
            start_window_s: 4.0,
            acc_dt_eps_s: 0.25,
            flank: 0.1,
            level_eps_mps2: 0.1,
            level_dt_s: 0.5,
            level_window_s: 1.0,
            level_attitude: true,
            level_attitude_cov: true,
            zupt: true,
            zupt_eps: 1e-3,
            centripetal: true,
            centripetal_min_mps2: 0.15,
            centripetal_keep: true,
            centripetal_min_s: 1.0,
            brake_after_roll: false,
            brake_max_s: 3.0,
            slope: true,
            slope_min_deg: 3.0,
            alpha_max_deg: 13.0,
            mass_kg: 4.8,
            c_v_s_per_kg: -(0.0185 + 0.0226 + 0.0288) / 3.0,
            full_jacobian: true,
            variance_of_mean: true,
            sigma_pos_m: 0.1,
            sigma_vel_mps: 0.01,
            sigma_quat: 0.01,
            sigma_zupt_mps: 0.002,
            vel_random_walk: 0.025,
            sigma_speed_model_mps: 0.1,
            sigma_turn_rel: 0.01,
            lateral_random_walk_mps: 0.04,
            acc_range_mps2: 98.1,
            gyr_range_dps: 450.0,
            max_gap_s: 0.1,
            gyro_z_corruption_dps: 0.0,
            gyro_z_corruption_seed: 743,
            baro: BaroConfig::default(),
        }
    }
}

/// A problem with the configuration: the key and why.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ConfigError {
    /// the offending key
    pub key: String,
    /// why
    pub message: String,
}

impl DrConfig {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |k: &str, m: &str| {
            Err(ConfigError {
                key: k.into(),
                message: m.into(),
            })
        };
        if self.window.is_multiple_of(2) || self.window == 0 {
            return bad("dr.window", "must be odd");
        }
        if self.baro.window == 0 {
            return bad("dr.baro.window", "must be positive");
        }
        if !(self.start_acc_eps_mps2.is_finite() && self.start_acc_eps_mps2 >= 0.0) {
            return bad("dr.start_acc_eps_mps2", "must be zero (off) or positive");
        }
        for (k, v) in [
            ("dr.gyro_eps_dps", self.gyro_eps_dps),
            ("dr.acc_eps_mps2", self.acc_eps_mps2),
            ("dr.start_window_s", self.start_window_s),
            ("dr.level_eps_mps2", self.level_eps_mps2),
            ("dr.zupt_eps", self.zupt_eps),
            ("dr.sigma_pos_m", self.sigma_pos_m),
            ("dr.sigma_vel_mps", self.sigma_vel_mps),
            ("dr.sigma_quat", self.sigma_quat),
            ("dr.baro.sigma_m", self.baro.sigma_m),
            ("dr.baro.interval_s", self.baro.interval_s),
            ("dr.acc_range_mps2", self.acc_range_mps2),
            ("dr.gyr_range_dps", self.gyr_range_dps),
            ("dr.max_gap_s", self.max_gap_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, "must be a positive number");
            }
        }
        if !(self.brake_max_s.is_finite() && self.brake_max_s > 0.0) {
            return bad("dr.brake_max_s", "must be a positive number");
        }
        if !(0.0..1.0).contains(&self.flank) {
            return bad("dr.flank", "must lie in [0, 1)");
        }
        Ok(())
    }

    /// c = m·g0·c_v (5.46), m/s.
    pub fn c_mps(&self) -> f64 {
        self.mass_kg * G0 * self.c_v_s_per_kg
    }
}

/// Raw IMU samples on one clock.
#[derive(Debug, Clone, Copy)]
pub struct ImuSlices<'a> {
    /// time, s
    pub t: &'a [f64],
    /// accelerations x, y, z, m/s²
    pub acc: [&'a [f64]; 3],
    /// rates x, y, z, rad/s
    pub gyr: [&'a [f64]; 3],
}

/// The processed signals (seed 5.2).
#[derive(Debug, Clone, Default)]
pub struct Signals {
    /// per-sample Δt (Δt_0 = the median), s
    pub dt: Vec<f64>,
    /// rates: smoothed, variance, extracted
    pub gyr: [Channel; 3],
    /// gravity compensation: tilt, level flags, raw dynamic accelerations
    pub gravity: Gravity,
    /// dynamic accelerations: smoothed, variance (of the raw accelerations), extracted
    pub acc: [Channel; 3],
    /// windowed variance (5.4) of the raw accelerations
    pub acc_raw_var: [Vec<f64>; 3],
}

impl Signals {
    /// The signals of the first `k` samples (a window at the recording's start).
    pub fn prefix(&self, k: usize) -> Signals {
        let cut = |v: &Vec<f64>| v[..k.min(v.len())].to_vec();
        let chan = |c: &crate::inertial::Channel| crate::inertial::Channel {
            smooth: cut(&c.smooth),
            var: cut(&c.var),
            extracted: cut(&c.extracted),
        };
        Signals {
            dt: cut(&self.dt),
            gyr: [chan(&self.gyr[0]), chan(&self.gyr[1]), chan(&self.gyr[2])],
            gravity: crate::inertial::Gravity {
                roll: cut(&self.gravity.roll),
                pitch: cut(&self.gravity.pitch),
                level: self.gravity.level[..k.min(self.gravity.level.len())].to_vec(),
                dynamic: [
                    cut(&self.gravity.dynamic[0]),
                    cut(&self.gravity.dynamic[1]),
                    cut(&self.gravity.dynamic[2]),
                ],
            },
            acc: [chan(&self.acc[0]), chan(&self.acc[1]), chan(&self.acc[2])],
            acc_raw_var: [
                cut(&self.acc_raw_var[0]),
                cut(&self.acc_raw_var[1]),
                cut(&self.acc_raw_var[2]),
            ],
        }
    }
}

/// Gentle starts and stops (beyond the seed, whose ε = 0.8 m/s² of Table 5.1 misses starts and
/// stops of 0.3–0.7 m/s²): where the platform leaves a rest of at least `min_rest` samples (or
/// comes to one) and the seed's extraction keeps no forward peak of that sign within `window`
/// samples after (before) it, the largest smoothed forward peak of that sign beyond `eps` in the
/// window is kept down to `flank` of its maximum, as (5.2.1) keeps a peak.
struct GentleStart {
    eps: f64,
    window: usize,
    min_rest: usize,
    flank: f64,
}

impl GentleStart {
    fn extract(&self, rest: &[bool], ax: &mut crate::inertial::Channel) {
        let m = rest.len();
        // the length of the rest each sample lies in
        let mut run = vec![0usize; m];
        let mut k = 0;
        while k < m {
            let e = (k..m).find(|&j| rest[j] != rest[k]).unwrap_or(m);
            if rest[k] {
                run[k..e].fill(e - k);
            }
            k = e;
        }
        for k in 1..m {
            if rest[k - 1] && !rest[k] && run[k - 1] >= self.min_rest {
                self.keep(ax, k, (k + self.window).min(m), 1.0);
            }
            if !rest[k - 1] && rest[k] && run[k] >= self.min_rest {
                self.keep(ax, k.saturating_sub(self.window), k, -1.0);
            }
        }
    }

    /// Keep the largest peak of `sign` in [a, b) unless one is extracted there already.
    fn keep(&self, ax: &mut crate::inertial::Channel, a: usize, b: usize, sign: f64) {
        if a >= b || ax.extracted[a..b].iter().any(|v| v * sign > 0.0) {
            return;
        }
        let Some((i, peak)) = (a..b)
            .map(|i| (i, ax.smooth[i] * sign))
            .max_by(|p, q| p.1.total_cmp(&q.1))
        else {
            return;
        };
        if peak <= self.eps {
            return;
        }
        let floor = self.flank * peak;
        let m = ax.smooth.len();
        let (mut lo, mut hi) = (i, i + 1);
        while lo > 0 && ax.smooth[lo - 1] * sign > floor && ax.extracted[lo - 1] == 0.0 {
            lo -= 1;
        }
        while hi < m && ax.smooth[hi] * sign > floor && ax.extracted[hi] == 0.0 {
            hi += 1;
        }
        ax.extracted[lo..hi].copy_from_slice(&ax.smooth[lo..hi]);
    }
}

/// Median sample interval.
pub fn median_dt(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(|a, b| a.total_cmp(b));
    d[d.len() / 2]
}

/// Seed 5.2: smooth and extract the rates (5.2.1), compensate gravity with the tilt they give
/// (5.2.2), then smooth and extract the dynamic accelerations.
pub fn process(imu: &ImuSlices, cfg: &DrConfig) -> Signals {
    let m = imu.t.len();
    let dt0 = median_dt(imu.t);
    let rate = if dt0 > 0.0 { 1.0 / dt0 } else { 200.0 };
    let mut dt = Vec::with_capacity(m);
    dt.push(dt0);
    dt.extend(imu.t.windows(2).map(|w| w[1] - w[0]));
    let n = cfg.window;
    let len = |s: f64| (s * rate).round() as usize;
    let pg = PeakParams {
        eps: cfg.gyro_eps_dps.to_radians(),
        min_len: len(cfg.gyro_dt_eps_s),
        flank: cfg.flank,
    };
    let pa = PeakParams {
        eps: cfg.acc_eps_mps2,
        min_len: len(cfg.acc_dt_eps_s),
        flank: cfg.flank,
    };
    let gyr = [0, 1, 2].map(|i| process_channel(imu.gyr[i], n, &pg));
    let raw_acc = [0, 1, 2].map(|i| process_channel(imu.acc[i], n, &pa));
    let nl = (len(cfg.level_window_s) / 2) * 2 + 1;
    let az_level = crate::inertial::moving_average(imu.acc[2], nl);
    let gravity = gravity_compensation(
        imu.acc,
        &az_level,
        [&gyr[0].extracted, &gyr[1].extracted, &gyr[2].extracted],
        &dt,
        &TiltParams {
            level_eps: cfg.level_eps_mps2,
            level_min_len: len(cfg.level_dt_s),
        },
    );
    let mut acc = [0, 1, 2].map(|i| process_channel(&gravity.dynamic[i], n, &pa));
    let acc_raw_var = raw_acc.map(|c| c.var);
    if cfg.start_acc_eps_mps2 > 0.0 {
        let rest: Vec<bool> = (0..m)
            .map(|k| (0..3).all(|i| acc_raw_var[i][k] < cfg.zupt_eps))
            .collect();
        let gentle = GentleStart {
            eps: cfg.start_acc_eps_mps2,
            window: len(cfg.start_window_s),
            min_rest: len(0.5),
            flank: cfg.flank,
        };
        gentle.extract(&rest, &mut acc[0]);
    }
    let mut gyr = gyr;
    if cfg.gyro_z_corruption_dps > 0.0 {
        // seed 7.4.3: the extracted z-rate overlaid with noise, its variance adapted
        let s = cfg.gyro_z_corruption_dps.to_radians();
        let mut rng = crate::rng::Rng::new(cfg.gyro_z_corruption_seed);
        for k in 0..m {
            gyr[2].extracted[k] += rng.gauss(s);
            // (5.63) enters Q_φφ divided by n where `variance_of_mean` holds
            gyr[2].var[k] += s
                * s
                * if cfg.variance_of_mean {
                    cfg.window as f64
                } else {
                    1.0
                };
        }
    }
    Signals {
        dt,
        gyr,
        gravity,
        acc,
        acc_raw_var,
    }
}

/// Initial state: position, velocity, orientation.
#[derive(Debug, Clone, Copy)]
pub struct Start {
    /// position, m
    pub pos: Vector3<f64>,
    /// velocity, m/s
    pub vel: Vector3<f64>,
    /// orientation
    pub q: Vector4<f64>,
}

impl Start {
    /// At rest at `pos`, level, heading `yaw` (rad).
    pub fn at_rest(pos: Vector3<f64>, yaw: f64) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            q: quat_from_euler(0.0, 0.0, yaw),
        }
    }
}

/// Barometric input: mobile and reference pressure (on the mobile sample times), temperature,
/// and the reference sensor's height.
#[derive(Debug, Clone, Copy)]
pub struct BaroInput<'a> {
    /// mobile pressure, mbar
    pub p_mobile: &'a [f64],
    /// reference pressure on the same times, mbar
    pub p_ref: &'a [f64],
    /// temperature, °C
    pub temp_c: &'a [f64],
    /// height of the reference sensor in the local frame, m
    pub z_ref: f64,
}

/// Per-sample flags of the modifications.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Flags {
    /// ZUPT applied
    pub zupt: bool,
    /// centripetal speed applied
    pub curve: bool,
    /// slope physics applied
    pub slope: bool,
    /// the speed was set by a model (curve, slope, or the straight-line speed restored)
    pub speed_set: bool,
}

/// The dead-reckoned track with its covariance.
#[derive(Debug, Clone, Default)]
pub struct DrTrack {
    /// time, s
    pub t: Vec<f64>,
    /// state per sample (5.21), quaternion normalised
    pub x: Vec<State>,
    /// σ of x, y, z per sample, m
    pub sd: Vec<[f64; 3]>,
    /// flags per sample
    pub flags: Vec<Flags>,
    /// barometric height per sample (NaN without barometer), m
    pub z_baro: Vec<f64>,
    /// covariance at the end
    pub cov_end: Cov,
}

/// The initial covariance of Table 7.5.
pub fn initial_cov(cfg: &DrConfig) -> Cov {
    let mut c = Cov::zeros();
    for i in 0..3 {
        c[(i, i)] = cfg.sigma_pos_m.powi(2);
        c[(3 + i, 3 + i)] = cfg.sigma_vel_mps.powi(2);
    }
    for i in 6..10 {
        c[(i, i)] = cfg.sigma_quat.powi(2);
    }
    c
}

/// Scale the velocity of `x` to `speed`, keeping its direction (or the heading r if it is zero).
fn set_speed(x: &mut State, speed: f64) {
    let v = motion::vel(x);
    let n = v.norm();
    let dir = if n > 1e-9 {
        v / n
    } else {
        rot_matrix(&motion::quat(x)).column(0).into_owned()
    };
    let nv = dir * speed.max(0.0);
    x.fixed_rows_mut::<3>(3).copy_from(&nv);
}

/// Keep yaw, zero roll and pitch of the state's quaternion; the velocity is laid horizontal
/// along the new heading with its speed.
fn level_state(x: &mut State) {
    let q = motion::quat(x);
    let r = crate::rotation::baseline_direction(&q);
    let yaw = r[1].atan2(r[0]);
    let qn = quat_from_euler(0.0, 0.0, yaw);
    x.fixed_rows_mut::<4>(6).copy_from(&qn);
    let v = motion::vel(x);
    let speed = v.norm();
    let fwd = v.dot(&r).signum();
    let nv = Vector3::new(yaw.cos(), yaw.sin(), 0.0) * speed * if fwd < 0.0 { -1.0 } else { 1.0 };
    x.fixed_rows_mut::<3>(3).copy_from(&nv);
}

/// The covariance of [`level_state`]'s velocity: the new velocity ±|v|·(cos ψ, sin ψ, 0) is a
/// function of the speed and of the heading ψ = atan2(r₂, r₁) of r = R(q)·e_x, so Q ← J Q Jᵀ with J
/// the identity but for the velocity rows: ∂v_new/∂v = ±d·vᵀ/|v| (d = (cos ψ, sin ψ, 0)) and
/// ∂v_new/∂q = ±|v|·d⊥·∂ψ/∂q, d⊥ = (−sin ψ, cos ψ, 0), ∂ψ/∂q = (r₁·∂r₂/∂q − r₂·∂r₁/∂q)/(r₁² + r₂²)
/// with ∂r/∂q of [`motion::d_rot_times`] (checked against central differences of `level_state`).
/// The velocity's direction then carries the heading's variance and its correlations: what an
/// update learns about where the platform went reaches the heading. Roll and pitch are left as
/// they are in Q. J differs from I only in its velocity rows A = J[3..6, :], which are returned:
/// J·M of any M replaces M's rows 3..6 by A·M ([`apply_velocity_rows`]).
fn level_state_cov(x: &State, q: &mut Cov) -> SMatrix<f64, 3, 10> {
    let a = level_state_jacobian(x).fixed_rows::<3>(3).into_owned();
    // J Q Jᵀ: rows 3..6 become A Q, then columns 3..6 become (J Q) Aᵀ (600 products, not 2000)
    apply_velocity_rows(&a, q);
    let qat = *q * a.transpose();
    q.fixed_columns_mut::<3>(3).copy_from(&qat);
    a
}

/// M ← J·M for the J of [`level_state_cov`], given its velocity rows `a`.
fn apply_velocity_rows<const C: usize>(a: &SMatrix<f64, 3, 10>, m: &mut SMatrix<f64, 10, C>) {
    let am = a * *m;
    m.fixed_rows_mut::<3>(3).copy_from(&am);
}

fn level_state_jacobian(x: &State) -> Cov {
    let qq = motion::quat(x);
    let r = crate::rotation::baseline_direction(&qq);
    let v = motion::vel(x);
    let speed = v.norm();
    let sign = if v.dot(&r) < 0.0 { -1.0 } else { 1.0 };
    let h2 = r[0] * r[0] + r[1] * r[1];
    let mut j = Cov::identity();
    if speed <= 0.0 || h2 <= 0.0 {
        return j;
    }
    let yaw = r[1].atan2(r[0]);
    let d = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let dp = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    let dr = motion::d_rot_times(&qq, &Vector3::x());
    let dyaw = (dr.row(1) * r[0] - dr.row(0) * r[1]) / h2;
    let jv = d * v.transpose() * (sign / speed);
    let jq = dp * dyaw * (sign * speed);
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&jv);
    j.fixed_view_mut::<3, 4>(3, 6).copy_from(&jq);
    j
}

/// Zero the velocity, with a small σ and no correlations.
fn zero_velocity(x: &mut State, q: &mut Cov, sigma: f64) {
    x.fixed_rows_mut::<3>(3).fill(0.0);
    for i in 3..6 {
        for j in 0..10 {
            q[(i, j)] = 0.0;
            q[(j, i)] = 0.0;
        }
        q[(i, i)] = sigma * sigma;
    }
}

/// Eq. (5.50): the inverse-variance weighted mean of the integrated z and the barometric height
/// replaces x(3), as in the seed: nothing but z changes. Its variance becomes 1/(ω_baro + ω_z) and
/// its correlations with the other states shrink by the same factor.
fn fuse_height(x: &mut State, q: &mut Cov, z_baro: f64, sigma: f64) {
    let vz = q[(2, 2)];
    let wb = 1.0 / (sigma * sigma);
    let wz = 1.0 / vz;
    x[2] = (z_baro * wb + x[2] * wz) / (wb + wz);
    let f = (1.0 / (wb + wz)) / vz;
    for j in 0..10 {
        if j != 2 {
            q[(2, j)] *= f;
            q[(j, 2)] *= f;
        }
    }
    q[(2, 2)] = 1.0 / (wb + wz);
}

/// Where the dead reckoning's speed comes from (5.3.2.2).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// on the flat: the integrated speed, which becomes the straight-line speed
    Flat,
    /// in a curve or on a slope: a model sets the speed, the straight-line speed is held;
    /// `rolled`: the slope let the platform roll ((5.44), pitch above α_max)
    Modelled {
        /// the platform rolled in this phase
        rolled: bool,
    },
    /// after a roll: the braking peak is integrated back to `target`, the flat speed, for at most
    /// `dr.brake_max_s`
    Braking {
        /// the flat speed braked to, m/s
        target: f64,
        /// how long the braking has lasted, s
        elapsed: f64,
    },
}

/// One prediction step after another (5.22)/(5.52) with the modifications of 5.3.2; keeps what
/// the modifications remember between samples (the phase, the straight-line speed, the curve's
/// speed fit). `fuse`'s Kalman filter calls [`Predictor::step`] between its updates.
#[derive(Debug, Clone)]
pub struct Predictor {
    cfg: DrConfig,
    /// the straight-line speed on the flat, restored after a curve or a slope (5.3.2.2)
    v_flat: f64,
    phase: Phase,
    /// after a curve, slope or braking, the rest of the acceleration peak that overlaps its end
    /// is the transition's, not a speed change on the flat: it is not integrated
    exit_peak: bool,
    /// least-squares fit of (5.35) over the current curve: Σ ÿ·φ̇z, Σ φ̇z²·Δt and Σ Δt
    curve_sums: (f64, f64, f64),
    /// angle turned in the current z-rate peak, rad
    turn: f64,
    /// gyro z bias subtracted from the extracted z-rate inside its peaks, rad/s: the Kalman
    /// filter's estimate, `None` without a bias state (nothing subtracted, no sensitivity kept)
    pub gyro_z_bias: Option<f64>,
    /// with a bias: ∂x_k/∂b of the last step, the state's sensitivity to it (zero outside the
    /// peaks)
    pub last_bias_jacobian: motion::StateVec,
}

/// What the modifications of one step see.
struct StepView {
    dt: f64,
    /// the smoothed z-rate and y-acceleration (5.3)
    wz: f64,
    ay: f64,
    /// the extracted x-acceleration after the exit-peak hold
    u0: f64,
    pitch: f64,
    level: bool,
    /// the speed before the step
    speed_before: f64,
    /// the extracted z-rate is inside a peak
    in_peak: bool,
}

impl Predictor {
    /// A predictor starting at `speed`.
    pub fn new(cfg: &DrConfig, speed: f64) -> Self {
        Self {
            cfg: cfg.clone(),
            v_flat: speed,
            phase: Phase::Flat,
            exit_peak: false,
            curve_sums: (0.0, 0.0, 0.0),
            turn: 0.0,
            gyro_z_bias: None,
            last_bias_jacobian: motion::StateVec::zeros(),
        }
    }

    /// Propagate state `x` and covariance `q` from sample k−1 to sample k.
    pub fn step(&mut self, sig: &Signals, k: usize, x: &mut State, q: &mut Cov) -> Flags {
        self.step_with_transition(sig, k, x, q).0
    }

    /// The step's rates (the bias subtracted inside a z-rate peak) and accelerations (the
    /// x-acceleration held at 0 for the rest of an exit peak).
    fn inputs(&mut self, sig: &Signals, k: usize) -> (Vector3<f64>, Vector3<f64>) {
        let wz = sig.gyr[2].extracted[k];
        // the extraction zeroes the rate outside its peaks, and a bias with it
        let wz = if wz != 0.0 {
            wz - self.gyro_z_bias.unwrap_or(0.0)
        } else {
            0.0
        };
        let w = Vector3::new(sig.gyr[0].extracted[k], sig.gyr[1].extracted[k], wz);
        let mut u = Vector3::new(
            sig.acc[0].extracted[k],
            sig.acc[1].extracted[k],
            sig.acc[2].extracted[k],
        );
        if self.exit_peak {
            if u[0] == 0.0 {
                self.exit_peak = false;
            } else {
                u[0] = 0.0;
            }
        }
        (w, u)
    }

    /// [`Predictor::step`], also returning the transition matrix the covariance was propagated
    /// with (the smoother's F).
    pub fn step_with_transition(
        &mut self,
        sig: &Signals,
        k: usize,
        x: &mut State,
        q: &mut Cov,
    ) -> (Flags, Cov) {
        let dt = sig.dt[k];
        let in_peak = sig.gyr[2].extracted[k] != 0.0;
        let (w, u) = self.inputs(sig, k);
        let cfg = &self.cfg;
        let speed_before = motion::vel(x).norm();
        let f = if cfg.variance_of_mean {
            1.0 / cfg.window as f64
        } else {
            1.0
        };
        let var_u = Vector3::new(sig.acc[0].var[k], sig.acc[1].var[k], sig.acc[2].var[k]) * f;
        let var_w = Vector3::new(sig.gyr[0].var[k], sig.gyr[1].var[k], sig.gyr[2].var[k]) * f;
        let mut f = motion::transition(x, &w, &u, dt, cfg.full_jacobian);
        // ∂x_k/∂b = −∂f/∂φ̇z (5.62) inside a z-rate peak; the modifications below map it on
        let mut gb = if in_peak && self.gyro_z_bias.is_some() {
            -motion::a_matrix(x, dt).column(2).into_owned()
        } else {
            motion::StateVec::zeros()
        };
        *q = motion::propagate_cov_with(q, &f, x, dt, &var_u, &var_w);
        *x = motion::predict(x, &w, &u, dt);
        let qn = quat_normalize(&motion::quat(x));
        x.fixed_rows_mut::<4>(6).copy_from(&qn);
        // the platform does not drive backwards: a velocity against the heading is a stop
        if motion::vel(x).dot(&crate::rotation::baseline_direction(&qn)) < 0.0 {
            x.fixed_rows_mut::<3>(3).fill(0.0);
        }
        let (pitch, level) = (sig.gravity.pitch[k], sig.gravity.level[k]);
        if level && cfg.level_attitude {
            if cfg.level_attitude_cov && motion::vel(x).norm() > 1e-6 {
                // part of this step's transition: the smoother's F is J·F
                let a = level_state_cov(x, q);
                apply_velocity_rows(&a, &mut f);
                apply_velocity_rows(&a, &mut gb);
            }
            level_state(x);
        }
        let view = StepView {
            dt,
            wz: sig.gyr[2].smooth[k],
            ay: sig.acc[1].smooth[k],
            u0: u[0],
            pitch,
            level,
            speed_before,
            in_peak,
        };
        let mut fl = Flags::default();
        let phase_changed = self.modify(&view, x, &mut fl);
        self.modification_noise(x, q, w[2], dt, phase_changed);
        // at rest: all three windowed variances below ε_ZUPT (5.3.2.1) and no acceleration peak
        // (the variance window reaches into the start of a peak before the platform moves)
        let at_rest = (0..3).all(|i| sig.acc_raw_var[i][k] < self.cfg.zupt_eps)
            && (0..3).all(|i| sig.acc[i].extracted[k] == 0.0);
        if self.cfg.zupt && at_rest {
            zero_velocity(x, q, self.cfg.sigma_zupt_mps);
            self.v_flat = 0.0;
            self.phase = Phase::Flat;
            self.exit_peak = false;
            self.curve_sums = (0.0, 0.0, 0.0);
            fl.zupt = true;
            gb.fixed_rows_mut::<3>(3).fill(0.0);
        }
        self.last_bias_jacobian = gb;
        (fl, f)
    }

    /// The modifications of 5.3.2.2: in a curve the centripetal speed (5.35), on a slope the
    /// slope speed (5.44)/(5.46), after them the straight-line speed again (or, after a roll,
    /// the braking); on the flat the integrated speed is the straight-line speed. Returns
    /// whether a model started or stopped setting the speed (its covariance gets the model's σ).
    fn modify(&mut self, s: &StepView, x: &mut State, fl: &mut Flags) -> bool {
        let cfg = &self.cfg;
        let in_curve = cfg.centripetal
            && s.in_peak
            && s.wz.abs() > cfg.gyro_eps_dps.to_radians()
            && s.ay.abs() > cfg.centripetal_min_mps2
            && s.ay * s.wz > 0.0
            // while the speed changes (an extracted longitudinal peak) the integration holds
            && s.u0 == 0.0
            && !self.exit_peak;
        let slope_min = cfg.slope_min_deg.to_radians();
        let downhill = cfg.slope && s.pitch > slope_min && !s.level;
        let uphill = cfg.slope && s.pitch < -slope_min && !s.level;
        let was_modelled = matches!(self.phase, Phase::Modelled { .. });
        if (in_curve || downhill || uphill) && self.v_flat > 0.0 {
            fl.speed_set = true;
            let rolled = matches!(self.phase, Phase::Modelled { rolled: true });
            // v_flat stays at its value before
            let rolled = if in_curve {
                self.curve_speed(s, x);
                fl.curve = true;
                rolled
            } else {
                fl.slope = true;
                self.slope_speed(s, x, downhill, rolled)
            };
            self.phase = Phase::Modelled { rolled };
            return !was_modelled;
        }
        match self.phase {
            Phase::Modelled { rolled } => {
                self.leave_model(s, x, fl, rolled);
                true
            }
            Phase::Braking { target, elapsed } => self.brake(s, x, fl, target, elapsed + s.dt),
            Phase::Flat => {
                self.v_flat = motion::vel(x).norm();
                false
            }
        }
    }

    /// (5.35): |v| = ÿ / φ̇z, capped at three times the flat speed; the curve's sums for its
    /// least-squares speed.
    fn curve_speed(&mut self, s: &StepView, x: &mut State) {
        set_speed(x, (s.ay / s.wz).min(3.0 * self.v_flat));
        self.curve_sums.0 += s.ay * s.wz * s.dt;
        self.curve_sums.1 += s.wz * s.wz * s.dt;
        self.curve_sums.2 += s.dt;
    }

    /// Downhill: above α_max (or, beyond the seed, once rolling) (5.44) |v|_{k+1} = |v|_k +
    /// (g0 sin(pitch) − μ g0 cos(pitch))·Δt, below α_max friction slows it to the flat speed;
    /// else the flat speed. Uphill (5.46): |v| = |v|_max + c·sin(−pitch). Returns `rolled`.
    fn slope_speed(&self, s: &StepView, x: &mut State, downhill: bool, rolled: bool) -> bool {
        let cfg = &self.cfg;
        if !downhill {
            set_speed(x, (self.v_flat + cfg.c_mps() * (-s.pitch).sin()).max(0.0));
            return rolled;
        }
        let alpha_max = cfg.alpha_max_deg.to_radians();
        let rolling = rolled && cfg.brake_after_roll && s.speed_before > self.v_flat;
        if !(s.pitch > alpha_max || rolling) {
            set_speed(x, self.v_flat);
            return rolled;
        }
        let mu = alpha_max.tan();
        let a = G0 * s.pitch.sin() - mu * G0 * s.pitch.cos();
        let v = s.speed_before + a * s.dt;
        set_speed(
            x,
            if s.pitch > alpha_max {
                v
            } else {
                v.max(self.v_flat)
            },
        );
        true
    }

    /// The end of a curve or slope: beyond the seed the curve's least-squares speed (5.35)
    /// becomes the new straight-line speed; after a roll the braking starts, else the
    /// straight-line speed is set.
    fn leave_model(&mut self, s: &StepView, x: &mut State, fl: &mut Flags, rolled: bool) {
        let cfg = &self.cfg;
        let (sa, sw, st) = self.curve_sums;
        if cfg.centripetal_keep && st >= cfg.centripetal_min_s && sw > 0.0 {
            self.v_flat = sa / sw;
        }
        self.curve_sums = (0.0, 0.0, 0.0);
        if cfg.brake_after_roll && rolled && motion::vel(x).norm() > self.v_flat {
            // after rolling down a ramp the platform brakes back to its flat speed, which the
            // accelerometer's peak measures: integrate it
            self.phase = Phase::Braking {
                target: self.v_flat,
                elapsed: 0.0,
            };
        } else {
            set_speed(x, self.v_flat);
            fl.speed_set = true;
            self.exit_peak = s.u0 != 0.0;
            self.phase = Phase::Flat;
        }
    }

    /// Braking after a roll: done at the flat speed or after `dr.brake_max_s`; returns whether
    /// it ended (the speed is then set by a model).
    fn brake(
        &mut self,
        s: &StepView,
        x: &mut State,
        fl: &mut Flags,
        target: f64,
        elapsed: f64,
    ) -> bool {
        if motion::vel(x).norm() <= target || elapsed > self.cfg.brake_max_s {
            set_speed(x, target);
            fl.speed_set = true;
            self.phase = Phase::Flat;
            // the rest of the braking peak is not a speed change on the flat
            self.exit_peak = s.u0 != 0.0;
            true
        } else {
            self.phase = Phase::Braking { target, elapsed };
            false
        }
    }

    /// The covariance of what the modifications do: a speed set by a model at the transitions,
    /// the heading error of a turn, a lateral and a velocity random walk throughout.
    fn modification_noise(
        &mut self,
        x: &State,
        q: &mut Cov,
        wz: f64,
        dt: f64,
        phase_changed: bool,
    ) {
        let cfg = &self.cfg;
        let r = crate::rotation::baseline_direction(&motion::quat(x));
        if phase_changed && cfg.sigma_speed_model_mps > 0.0 {
            let add = r * r.transpose() * cfg.sigma_speed_model_mps.powi(2);
            let mut blk = q.fixed_view_mut::<3, 3>(3, 3);
            blk += add;
        }
        if wz != 0.0 {
            self.turn += wz * dt;
        } else if self.turn != 0.0 {
            if cfg.sigma_turn_rel > 0.0 {
                add_heading_variance(x, q, (cfg.sigma_turn_rel * self.turn).powi(2));
            }
            self.turn = 0.0;
        }
        if cfg.lateral_random_walk_mps > 0.0 && motion::vel(x).norm() > 1e-6 {
            let n = Vector3::new(-r[1], r[0], 0.0);
            let n = n / n.norm().max(1e-12);
            let add = n * n.transpose() * (cfg.lateral_random_walk_mps.powi(2) * dt);
            let mut blk = q.fixed_view_mut::<3, 3>(0, 0);
            blk += add;
        }
        if cfg.vel_random_walk > 0.0 {
            for i in 3..6 {
                q[(i, i)] += cfg.vel_random_walk.powi(2) * dt;
            }
        }
    }
}

/// Add `var` (rad²) of heading to the quaternion block of `q`: the error of a rotation δψ about
/// the body z-axis, q ⊗ (1, 0, 0, δψ/2) — the z part of M_Δq (5.32) — whose derivative is
/// g = ½·(−q3, q2, −q1, q0); Q += var·g·gᵀ.
pub fn add_heading_variance(x: &State, q: &mut Cov, var: f64) {
    let qq = motion::quat(x);
    let g = Vector4::new(-qq[3], qq[2], -qq[1], qq[0]) * 0.5;
    let mut blk = q.fixed_view_mut::<4, 4>(6, 6);
    blk += g * g.transpose() * var;
}

/// Run the dead reckoning (5.22) with the covariance (5.52) over the processed signals, with the
/// modifications of 5.3.2 as configured. `progress` is called with the sample index now and then.
pub fn run(
    sig: &Signals,
    t: &[f64],
    start: &Start,
    cfg: &DrConfig,
    baro: Option<&BaroInput>,
    mut progress: impl FnMut(usize),
) -> DrTrack {
    let m = t.len();
    let mut out = DrTrack {
        t: t.to_vec(),
        x: Vec::with_capacity(m),
        sd: Vec::with_capacity(m),
        flags: Vec::with_capacity(m),
        z_baro: vec![f64::NAN; m],
        cov_end: Cov::zeros(),
    };
    if m == 0 {
        return out;
    }
    let z_baro = baro.map(|b| {
        baro_height(
            b.p_mobile,
            b.p_ref,
            b.temp_c,
            cfg.baro.window,
            cfg.baro.nu,
            cfg.baro.p0_mbar,
            b.z_ref,
        )
    });
    if let Some(z) = &z_baro {
        out.z_baro.clone_from(z);
    }
    let mut x = State::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(&start.pos);
    x.fixed_rows_mut::<3>(3).copy_from(&start.vel);
    x.fixed_rows_mut::<4>(6)
        .copy_from(&quat_normalize(&start.q));
    let mut qxx = initial_cov(cfg);
    let mut pred = Predictor::new(cfg, start.vel.norm());
    let mut next_baro = t[0];
    for k in 0..m {
        let fl = if k > 0 {
            pred.step(sig, k, &mut x, &mut qxx)
        } else {
            Flags::default()
        };
        if let Some(z) = &z_baro {
            if t[k] >= next_baro && z[k].is_finite() {
                fuse_height(&mut x, &mut qxx, z[k], cfg.baro.sigma_m);
                next_baro = t[k] + cfg.baro.interval_s;
            }
        }
        out.x.push(x);
        out.sd
            .push([qxx[(0, 0)].sqrt(), qxx[(1, 1)].sqrt(), qxx[(2, 2)].sqrt()]);
        out.flags.push(fl);
        if k % 8192 == 0 {
            progress(k);
        }
    }
    out.cov_end = qxx;
    out
}

/// Plain strapdown integration of the raw signals (no smoothing, no extraction, no
/// modifications): `q ∘ exp(ω Δt)`, `v += (R(q)·a − g_local)·Δt`, `p += v·Δt`. The baseline that
/// shows what the seed's processing buys.
pub fn strapdown(imu: &ImuSlices, start: &Start) -> DrTrack {
    let m = imu.t.len();
    let mut out = DrTrack {
        t: imu.t.to_vec(),
        z_baro: vec![f64::NAN; m],
        ..Default::default()
    };
    let mut p = start.pos;
    let mut v = start.vel;
    let mut q = quat_normalize(&start.q);
    let g = Vector3::new(0.0, 0.0, G0);
    for k in 0..m {
        if k > 0 {
            let dt = imu.t[k] - imu.t[k - 1];
            let w = Vector3::new(imu.gyr[0][k], imu.gyr[1][k], imu.gyr[2][k]);
            let a = Vector3::new(imu.acc[0][k], imu.acc[1][k], imu.acc[2][k]);
            let al = rot_matrix(&q) * a - g;
            p += v * dt + al * (0.5 * dt * dt);
            v += al * dt;
            q = quat_normalize(&quat_mul(&q, &quat_from_rotvec(&(w * dt))));
        }
        let mut x = State::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&p);
        x.fixed_rows_mut::<3>(3).copy_from(&v);
        x.fixed_rows_mut::<4>(6).copy_from(&q);
        out.x.push(x);
        out.sd.push([f64::NAN; 3]);
        out.flags.push(Flags::default());
    }
    out
}

/// Normalised estimation error squared of the position, `(Δp)ᵀ Σ_pp⁻¹ Δp` with the diagonal σ of
/// the track (what the output file carries), per axis set: returns (NEES_xy, NEES_z).
pub fn nees_diag(err: &Vector3<f64>, sd: &[f64; 3]) -> (f64, f64) {
    let xy = (err[0] / sd[0]).powi(2) + (err[1] / sd[1]).powi(2);
    let z = (err[2] / sd[2]).powi(2);
    (xy, z)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// m samples at 200 Hz of a signal that is `v` inside `when` (s) and 0 elsewhere: (t, signal)
    fn pulse(m: usize, when: std::ops::Range<f64>, v: f64) -> (Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..m).map(|k| k as f64 * 0.005).collect();
        let y = t
            .iter()
            .map(|t| if when.contains(t) { v } else { 0.0 })
            .collect();
        (t, y)
    }

    fn still(m: usize, noise: f64) -> (Vec<f64>, [Vec<f64>; 3], [Vec<f64>; 3]) {
        let t: Vec<f64> = (0..m).map(|k| k as f64 * 0.005).collect();
        let mut rng = crate::rng::Rng::new(7);
        let acc = [0, 1, 2].map(|i| {
            (0..m)
                .map(|_| if i == 2 { G0 } else { 0.0 } + noise * rng.normal())
                .collect::<Vec<f64>>()
        });
        let gyr = [0, 1, 2].map(|_| (0..m).map(|_| 0.0028 * rng.normal()).collect::<Vec<f64>>());
        (t, acc, gyr)
    }

    #[test]
    fn a_level_platform_at_rest_stays_put_with_zupt() {
        let (t, acc, gyr) = still(4000, 0.015);
        let imu = ImuSlices {
            t: &t,
            acc: [&acc[0], &acc[1], &acc[2]],
            gyr: [&gyr[0], &gyr[1], &gyr[2]],
        };
        let cfg = DrConfig::default();
        let sig = process(&imu, &cfg);
        for i in 0..3 {
            assert!(sig.acc[i].extracted.iter().all(|&v| v == 0.0), "axis {i}");
            assert!(sig.gyr[i].extracted.iter().all(|&v| v == 0.0), "axis {i}");
        }
        let tr = run(
            &sig,
            &t,
            &Start::at_rest(Vector3::zeros(), 0.3),
            &cfg,
            None,
            |_| {},
        );
        assert!(tr.flags[1..].iter().all(|f| f.zupt));
        let end = tr.x.last().unwrap();
        assert!(motion::pos(end).norm() < 1e-12);
        assert!((crate::rotation::yaw_of(&motion::quat(end)) - 0.3).abs() < 1e-9);
    }

    #[test]
    fn a_straight_run_integrates_the_extracted_acceleration_peak() {
        // rest 2 s, accelerate 1.5 m/s² for 0.5 s, cruise 0.75 m/s for 8 s: no noise
        let (t, ax) = pulse(2100, 2.0..2.5, 1.5);
        let m = t.len();
        let zero = vec![0.0; m];
        let az = vec![G0; m];
        let imu = ImuSlices {
            t: &t,
            acc: [&ax, &zero, &az],
            gyr: [&zero, &zero, &zero],
        };
        // the moving average keeps the area of the peak; with flank = 0 the whole smoothed peak
        // is kept and the speed is exact; the seed's 10 % flanks lose a little of it
        for (flank, tol) in [(0.0, 1e-9), (0.1, 0.0075)] {
            let cfg = DrConfig {
                zupt: false,
                flank,
                ..DrConfig::default()
            };
            let sig = process(&imu, &cfg);
            let tr = run(
                &sig,
                &t,
                &Start::at_rest(Vector3::zeros(), 0.0),
                &cfg,
                None,
                |_| {},
            );
            let end = tr.x.last().unwrap();
            assert!(
                end[3] <= 0.75 + 1e-9 && (end[3] - 0.75).abs() < tol,
                "speed {}",
                end[3]
            );
            // true distance: 0.5·1.5·0.25 + 0.75·(10.5 − 2.5) = 6.1875 m
            assert!((end[0] - 6.1875).abs() < 0.01 + 8.0 * tol, "x {}", end[0]);
            assert!(end[1].abs() < 1e-12 && end[2].abs() < 1e-12);
        }
    }

    /// ∂yaw/∂q of a state by central differences.
    fn yaw_grad(x: &State) -> Vector4<f64> {
        let mut g = Vector4::zeros();
        let q0 = motion::quat(x);
        for i in 0..4 {
            let h = 1e-7;
            let (mut a, mut b) = (q0, q0);
            a[i] += h;
            b[i] -= h;
            g[i] =
                crate::rotation::wrap_pi(crate::rotation::yaw_of(&a) - crate::rotation::yaw_of(&b))
                    / (2.0 * h);
        }
        g
    }

    /// Var(yaw) of a state covariance through the finite-difference gradient of the yaw.
    fn yaw_var(x: &State, q: &Cov) -> f64 {
        let g = yaw_grad(x);
        (g.transpose() * q.fixed_view::<4, 4>(6, 6) * g)[(0, 0)]
    }

    #[test]
    fn heading_variance_lies_along_a_body_z_rotation_and_has_the_given_size() {
        let mut x = State::zeros();
        let q0 = quat_normalize(&Vector4::new(0.9, 0.05, -0.08, 0.4));
        x.fixed_rows_mut::<4>(6).copy_from(&q0);
        // g against the finite difference of the z part of M_Δq (5.32)
        let eps = 1e-7;
        let fd = (crate::rotation::m_delta_q(&Vector3::new(0.0, 0.0, eps), 1.0) * q0 - q0) / eps;
        let mut q = Cov::zeros();
        add_heading_variance(&x, &mut q, 1.0);
        let blk = q.fixed_view::<4, 4>(6, 6).into_owned();
        assert!(
            (blk - fd * fd.transpose()).amax() < 1e-8,
            "{blk} vs {}",
            fd * fd.transpose()
        );
        // nearly level: the yaw variance is the variance added
        let mut x = State::zeros();
        x.fixed_rows_mut::<4>(6)
            .copy_from(&quat_from_euler(0.01, -0.02, 0.7));
        let mut q = Cov::zeros();
        add_heading_variance(&x, &mut q, 0.03f64.powi(2));
        assert!(
            (yaw_var(&x, &q).sqrt() - 0.03).abs() < 1e-4,
            "{}",
            yaw_var(&x, &q).sqrt()
        );
    }

    #[test]
    fn the_re_laid_velocity_takes_the_heading_variance_and_correlation() {
        // level, heading 40°, moving 0.8 m/s along it; yaw σ 2°, velocity σ 0.01 m/s per axis
        let psi = 40f64.to_radians();
        let mut x = State::zeros();
        x.fixed_rows_mut::<4>(6)
            .copy_from(&quat_from_euler(0.0, 0.0, psi));
        x[3] = 0.8 * psi.cos();
        x[4] = 0.8 * psi.sin();
        let mut q = Cov::zeros();
        for i in 3..6 {
            q[(i, i)] = 1e-4;
        }
        let s_psi = 2f64.to_radians();
        add_heading_variance(&x, &mut q, s_psi * s_psi);
        let before = q;
        let a = level_state_cov(&x, &mut q);
        let j = level_state_jacobian(&x);
        assert_eq!(a, j.fixed_rows::<3>(3).into_owned());
        assert!((q - j * before * j.transpose()).amax() < 1e-15);
        // J against central differences of level_state, here and at a tilted, reversed state
        let mut tilted = x;
        tilted
            .fixed_rows_mut::<4>(6)
            .copy_from(&(quat_from_euler(0.1, -0.2, 2.5) * 1.1));
        tilted[3] = -0.3;
        tilted[4] = -0.5;
        tilted[5] = 0.05;
        for st in [x, tilted] {
            let ja = level_state_jacobian(&st);
            for c in 3..10 {
                let h = 1e-6;
                let (mut a, mut b) = (st, st);
                a[c] += h;
                b[c] -= h;
                level_state(&mut a);
                level_state(&mut b);
                for r in 3..6 {
                    let fd = (a[r] - b[r]) / (2.0 * h);
                    assert!(
                        (fd - ja[(r, c)]).abs() < 1e-6,
                        "row {r} col {c}: {fd} vs {}",
                        ja[(r, c)]
                    );
                }
            }
        }
        // lateral unit vector and the yaw gradient
        let lat = Vector3::new(-psi.sin(), psi.cos(), 0.0);
        let along = Vector3::new(psi.cos(), psi.sin(), 0.0);
        let pv = q.fixed_view::<3, 3>(3, 3).into_owned();
        let var_lat = (lat.transpose() * pv * lat)[(0, 0)];
        let var_along = (along.transpose() * pv * along)[(0, 0)];
        // the lateral velocity is 0.8·δψ: variance 0.8²σψ², the old lateral 1e-4 gone
        assert!(
            (var_lat / (0.64 * s_psi * s_psi) - 1.0).abs() < 1e-3,
            "{var_lat}"
        );
        assert!((var_along / 1e-4 - 1.0).abs() < 1e-3, "{var_along}");
        // and it is fully correlated with the heading
        let yv = yaw_var(&x, &q);
        let g = yaw_grad(&x);
        let cov_lat_yaw = (lat.transpose() * q.fixed_view::<3, 4>(3, 6) * g)[(0, 0)];
        let rho = cov_lat_yaw / (var_lat * yv).sqrt();
        assert!((rho - 1.0).abs() < 1e-3, "correlation {rho}");
    }

    #[test]
    fn a_curve_leaves_its_relative_heading_variance_behind() {
        // rest 1 s, a 90° turn on the spot at 45°/s for 2 s, rest 1 s; no noise
        let (t, gz) = pulse(800, 1.0..3.0, 45f64.to_radians());
        let m = t.len();
        let zero = vec![0.0; m];
        let az = vec![G0; m];
        let imu = ImuSlices {
            t: &t,
            acc: [&zero, &zero, &az],
            gyr: [&zero, &zero, &gz],
        };
        let end_var = |rel: f64| {
            let cfg = DrConfig {
                sigma_turn_rel: rel,
                ..DrConfig::default()
            };
            let sig = process(&imu, &cfg);
            let turned: f64 = sig.gyr[2]
                .extracted
                .iter()
                .zip(&sig.dt)
                .map(|(w, d)| w * d)
                .sum();
            let tr = run(
                &sig,
                &t,
                &Start::at_rest(Vector3::zeros(), 0.0),
                &cfg,
                None,
                |_| {},
            );
            (yaw_var(tr.x.last().unwrap(), &tr.cov_end), turned)
        };
        let (v0, turned) = end_var(0.0);
        let (v1, _) = end_var(0.02);
        assert!(
            (turned - std::f64::consts::FRAC_PI_2).abs() < 0.05,
            "turned {turned}"
        );
        let added = (v1 - v0).sqrt();
        assert!(
            (added / (0.02 * turned) - 1.0).abs() < 0.02,
            "added σ {added} rad for {turned} rad turned"
        );
    }

    #[test]
    fn strapdown_of_a_still_sensor_drifts_quadratically() {
        // a still, level sensor with an accelerometer bias b on x and nothing else: the plain
        // integration drifts by ½·b·t², four times as far in twice the time
        let (t, mut acc, _) = still(4001, 0.0);
        let b = 0.01;
        acc[0].iter_mut().for_each(|a| *a = b);
        let zero = vec![0.0; t.len()];
        let imu = ImuSlices {
            t: &t,
            acc: [&acc[0], &acc[1], &acc[2]],
            gyr: [&zero, &zero, &zero],
        };
        let tr = strapdown(&imu, &Start::at_rest(Vector3::zeros(), 0.0));
        let x_at = |k: usize| motion::pos(&tr.x[k])[0];
        for k in [1000, 2000, 4000] {
            let expected = 0.5 * b * t[k] * t[k];
            assert!(
                (x_at(k) / expected - 1.0).abs() < 1e-9,
                "t = {} s: {} m, not {expected} m",
                t[k],
                x_at(k)
            );
        }
        assert!((x_at(4000) / x_at(2000) - 4.0).abs() < 1e-9);
        assert!(motion::pos(&tr.x[4000]).fixed_rows::<2>(1).norm() < 1e-12);
    }

    #[test]
    fn config_rejects_an_even_window() {
        let c = DrConfig {
            window: 50,
            ..DrConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "dr.window");
        assert!(DrConfig::default().validate().is_ok());
    }
}
