//! The dead reckoning's parameters with the seed's values as defaults, and their checks.

use crate::G0;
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
    /// which samples of a z-rate peak are the curve's (5.35)
    pub curve_select: CurveSelect,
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
    /// not in the seed: a speed a model sets (curve, slope, the flat speed restored) lies along
    /// the body x-axis, as a wheeled platform moves, instead of along the velocity's direction,
    /// which keeps what the integration put across or up the body (at a ramp's foot the pitch
    /// turns level under a velocity still pointing down the ramp, and the vertical peak integrated
    /// at the model's speed ends as body-z velocity that the level attitude lays into the speed)
    pub speed_along_body: bool,
    /// not in the seed: when a curve or slope ends inside a vertical acceleration peak, the rest of
    /// that peak is not integrated (as the seed's modifications already treat the longitudinal
    /// one): at a ramp's foot it is the path's curvature at the ramp's speed
    pub exit_hold_z: bool,
    /// the platform is on a slope where |pitch| exceeds this, degrees
    pub slope_min_deg: f64,
    /// not in the seed: the tilt (5.2.2) integrates the smoothed roll and pitch rates instead of
    /// the extracted ones, whose threshold (`gyro_eps_dps`) cuts away a slow rotation onto a ramp
    /// (a platform that creeps onto it): gravity then stays in the forward acceleration
    pub tilt_smoothed_rates: bool,
    /// with `tilt_smoothed_rates`: the tilt is reset to level only while both smoothed rates stay
    /// below this, °/s (a_z alone cannot tell the first 8° of a ramp from level)
    pub tilt_calm_dps: f64,
    /// α_max of (5.40), degrees (μ = tan α_max)
    pub alpha_max_deg: f64,
    /// not in the seed: on a ramp beyond α_max the platform rolls ((5.44)) only while the
    /// measured forward acceleration since the ramp began is at least this share of the model's
    /// g0 (sin pitch − μ cos pitch); a platform driven down at its speed measures about none and
    /// keeps the flat speed (0: always roll, the seed)
    pub roll_evidence: f64,
    /// not in the seed: a braking peak that overlaps the start of an uphill slope, or ends at most
    /// this long before it, is the slope's own slowdown, which (5.46) models: |v|_max is the speed
    /// before that peak, not after it (0 = off), s
    pub uphill_entry_s: f64,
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
    /// not in the seed: `fuse --method dr` propagates its covariance (5.52) once per span of at
    /// most this long and at every barometric fix and the last sample
    /// ([`crate::dr::Predictor::step_spanned`]); a row inside a span carries the σ at the span
    /// before. 0: at every IMU sample, as the seed, s. (The Kalman methods: `filter.cov_span_s`.)
    pub cov_span_s: f64,
    /// barometer (5.3.2.4)
    pub baro: BaroConfig,
}

/// Which samples of a z-rate peak (5.35) takes as the curve's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CurveSelect {
    /// the seed: where the measured lateral acceleration ÿ exceeds `centripetal_min_mps2`. Near
    /// that threshold (a slow platform, a wide curve) it keeps the samples that noise pushed up,
    /// and the curve's speed comes out high
    Measured,
    /// not in the seed: where the flat speed and the z-rate predict it, v_flat·|φ̇z| >
    /// `centripetal_min_mps2`; ÿ's noise then averages out of the curve's speed
    Predicted,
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
            curve_select: CurveSelect::Predicted,
            centripetal_keep: true,
            centripetal_min_s: 1.0,
            brake_after_roll: false,
            brake_max_s: 3.0,
            slope: true,
            speed_along_body: true,
            exit_hold_z: true,
            slope_min_deg: 3.0,
            tilt_smoothed_rates: true,
            tilt_calm_dps: 1.0,
            alpha_max_deg: 13.0,
            roll_evidence: 0.5,
            uphill_entry_s: 0.5,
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
            cov_span_s: 0.05,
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
            ("dr.tilt_calm_dps", self.tilt_calm_dps),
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
        if !(self.cov_span_s.is_finite() && self.cov_span_s >= 0.0) {
            return bad("dr.cov_span_s", "must be zero (every sample) or positive");
        }
        if !(self.uphill_entry_s.is_finite() && self.uphill_entry_s >= 0.0) {
            return bad("dr.uphill_entry_s", "must be zero (off) or positive");
        }
        if !(0.0..=1.0).contains(&self.roll_evidence) {
            return bad("dr.roll_evidence", "must lie in [0, 1]");
        }
        Ok(())
    }

    /// c = m·g0·c_v (5.46), m/s.
    pub fn c_mps(&self) -> f64 {
        self.mass_kg * G0 * self.c_v_s_per_kg
    }
}
