//! `fuse`'s configuration: every key of its TOML file with the seed's value as the default
//! (docs/fuse.md lists them), and the range checks.

use crate::dr::{ConfigError, DrConfig};
use serde::{Deserialize, Serialize};

/// Everything `fuse` can be told in its TOML file (`--config`); every key has the seed's value as
/// its default (docs/fuse.md lists them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FuseConfig {
    /// inertial processing and dead reckoning (seed 5.2–5.3)
    pub dr: DrConfig,
    /// the Kalman filter (seed ch. 6)
    pub filter: FilterConfig,
    /// observation σ (Table 7.5) and which observations are used
    pub obs: ObsConfig,
    /// outlier tests (6.2, 7.3.2)
    pub outliers: OutlierConfig,
    /// the fixed-interval smoother (beyond the seed)
    pub smoother: SmootherConfig,
    /// lost-lock detection and recovery (beyond the seed)
    pub integrity: IntegrityConfig,
}

/// Which filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// iterated Kalman filter (6.2)–(6.9), the seed's default
    Ikf,
    /// one iteration of the IKF
    Ekf,
    /// adaptive, Q_ll scaled by the MILPS innovations (6.10)–(6.13)
    AkfLl,
    /// adaptive, Q_xx scaled
    AkfXx,
    /// unscented update (A.1)–(A.15)
    Ukf,
}

/// What the `akf-xx` filter carries on after an update on the scaled prior (6.12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AkfPosterior {
    /// the state from the scaled prior, the covariance of the update on the unscaled one
    Nominal,
    /// the scaled update's covariance (the seed's recursion: λ compounds over the cycles)
    Scaled,
}

impl FilterKind {
    /// The name used in the `method` column (`milps/akf-ll`, …).
    pub fn name(&self) -> &'static str {
        match self {
            FilterKind::Ikf => "ikf",
            FilterKind::Ekf => "ekf",
            FilterKind::AkfLl => "akf-ll",
            FilterKind::AkfXx => "akf-xx",
            FilterKind::Ukf => "ukf",
        }
    }
}

/// The filter's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// ikf, ekf, akf-ll, akf-xx or ukf
    pub kind: FilterKind,
    /// IKF iteration limit
    pub max_iter: usize,
    /// IKF convergence ε_x on the state correction
    pub eps_x: f64,
    /// not in the seed: halve an IKF step until the MAP cost decreases (`kalman::ikf_update`)
    pub line_search: bool,
    /// AKF window m of innovations (6.10)
    pub akf_m: usize,
    /// not in the seed: the AKF's λ is held at or above this (1: the adaptation only inflates
    /// the noise the model gives; 0: the seed's, which lets ten innovations shrink it)
    pub akf_min_lambda: f64,
    /// not in the seed: the covariance `akf-xx` carries on (nominal; scaled = the seed's)
    pub akf_xx_posterior: AkfPosterior,
    /// UKF scaling ζ of the sigma points (A.3): spread sqrt(u + ζ)·σ, u = 10 states; ζ > −10
    pub ukf_zeta: f64,
    /// the seed's outlook (8.2): estimate the gyro z bias as an 11th state (subtracted from the
    /// extracted z-rate inside its peaks, where the extraction lets a bias act)
    pub gyro_z_bias: bool,
    /// its initial σ, °/s
    pub sigma_gyro_z_bias_dps: f64,
    /// its random walk, °/s/√s
    pub gyro_z_bias_rw_dps: f64,
    /// not in the seed: prior probability that the DR failed since the last update (0 = off).
    /// Each UWB or MILPS update is then done twice, on the prior and on the prior widened by
    /// `failure_sigma_pos_m` / `failure_sigma_vel_mps`; the two posteriors are weighted by their
    /// likelihoods (`Attempt::loglik`) and merged into one Gaussian (moment matching) — a
    /// two-component prior for the DR's heavy-tailed errors, which a single random walk can only
    /// cover by being too wide most of the time
    pub failure_prob: f64,
    /// the failure hypothesis' extra horizontal position σ, m
    pub failure_sigma_pos_m: f64,
    /// the failure hypothesis' extra horizontal velocity σ, m/s
    pub failure_sigma_vel_mps: f64,
    /// not in the seed: ν of a Student-t scale on the position and velocity (0 = off). After each
    /// used UWB update (and MILPS update, with `student_milps`) their covariance is scaled by
    /// f = (ν + NIS)/(ν + dof), the scale
    /// a Student-t prior's update gives (Roth et al.): a small innovation says the DR did not
    /// fail, and shrinks it; a large one widens it ([`student_scale`]). The attitude's block is
    /// left as it is (its cross terms take √f)
    pub student_nu: f64,
    /// with `student_nu`: MILPS updates scale too (else only UWB ones)
    pub student_milps: bool,
    /// not in the seed: the covariance (5.52) is propagated over spans of at most this long, s
    /// (and to every update and smoother node), with the product of its samples' transitions
    /// ([`crate::dr::Predictor::step_spanned`]); 0: at every IMU sample, as the seed. With the
    /// gyro z bias state: every sample. (The dead reckoning: `dr.cov_span_s`.)
    pub cov_span_s: f64,
}

impl FilterConfig {
    /// The failure hypothesis' widening J of the prior: (state index, variance) for x, y, v_x, v_y.
    pub fn failure_widening(&self) -> [(usize, f64); 4] {
        let (p, v) = (
            self.failure_sigma_pos_m.powi(2),
            self.failure_sigma_vel_mps.powi(2),
        );
        [(0, p), (1, p), (3, v), (4, v)]
    }
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            kind: FilterKind::Ikf,
            max_iter: 10,
            eps_x: 1e-6,
            line_search: true,
            akf_m: 10,
            akf_min_lambda: 1.0,
            akf_xx_posterior: AkfPosterior::Nominal,
            ukf_zeta: 1.0,
            gyro_z_bias: false,
            sigma_gyro_z_bias_dps: 0.2,
            gyro_z_bias_rw_dps: 1e-3,
            failure_prob: 0.0,
            failure_sigma_pos_m: 0.5,
            failure_sigma_vel_mps: 0.5,
            student_nu: 0.0,
            student_milps: false,
            cov_span_s: 0.05,
        }
    }
}

/// Observation σ and use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObsConfig {
    /// σ of AoA azimuth and elevation, degrees (Table 7.5: 0.8)
    pub sigma_aoa_deg: f64,
    /// σ of TDoA, m (Table 7.5: 0.05)
    pub sigma_tdoa_m: f64,
    /// use the AoA readings
    pub use_aoa: bool,
    /// use the TDoA readings
    pub use_tdoa: bool,
    /// σ of a MILPS field component: σ_b = cbrt(d [m]) · this, mGs (Table 7.5: 1)
    pub sigma_b_mgs: f64,
    /// not in the seed: σ_b² from the extraction's own variances (milps/cycles.parquet var_b*)
    /// plus `milps_sigma_floor_mgs`², instead of Table 7.5's distance model
    pub milps_sigma_from_extraction: bool,
    /// floor added to the extraction's σ, mGs
    pub milps_sigma_floor_mgs: f64,
    /// with `milps_sigma_from_extraction`: a σ relative to the measured |b| added in quadrature —
    /// the platform moves through the 1/r³ field during a cycle and the linear trend removal
    /// leaves an error that grows with the field (measured: 0.4–2 % of |b| above 10 mGs against
    /// the field at the flip); with `milps_slot_model` what a constant velocity through the slot
    /// leaves of it
    pub milps_sigma_rel: f64,
    /// not in the seed: the MILPS field model is the extraction applied to the coil's field
    /// along the slot (the platform moving at the state's velocity through ± the half period
    /// about the flip, [`crate::milps::slot_weights`]) instead of the field at the flip. The
    /// trend removal takes out what is linear in time; near a coil the field's curvature over
    /// the slot is not, and the cycle carries it (measured: 0.6–1 % of |b| at (v·Δt_u/r)² below
    /// 0.01, up to 9 % above 0.05). The slot's samples come from the cycles' n_pos and n_neg
    /// (`fuse` falls back to the half period less milps-extract's default guard without them).
    /// The orientation-free rows (`milps_orientation_free`) keep the flip's geometry
    pub milps_slot_model: bool,
    /// the slot model's sum in this many Gauss points per cluster and sign of its weights
    /// ([`crate::milps::compress_slot`]: exact for the field's polynomial part below twice
    /// that degree; 6 give the sum of every sample to 10⁻¹¹ of the field 0.6 m from a coil at
    /// 1 m/s); 0 sums every sample
    pub milps_slot_nodes: usize,
    /// MILPS as distance and elevation (3.7)–(3.9), which need no heading, instead of the field
    /// vector through (7.1)
    pub milps_orientation_free: bool,
    /// σ of the barometric height as an observation of z, m
    pub sigma_baro_m: f64,
    /// the barometric height is an observation once per this interval, s
    pub baro_interval_s: f64,
    /// added to the diagonal of a baseline's Σ_rr (a unit vector's covariance is singular along r)
    pub baseline_floor: f64,
    /// not in the seed: σ of the non-holonomic constraint of a wheeled platform — the velocity in
    /// the body frame has no lateral and no vertical part, R(q)ᵀ·v = (v, 0, 0) — applied as a
    /// pseudo-observation; it ties the direction of travel to the heading, so that what an update
    /// learns about the one corrects the other, m/s (0 = off)
    pub sigma_nhc_mps: f64,
    /// the constraint is applied once per this interval, s
    pub nhc_interval_s: f64,
}

impl Default for ObsConfig {
    fn default() -> Self {
        Self {
            sigma_aoa_deg: 0.8,
            sigma_tdoa_m: 0.05,
            use_aoa: true,
            use_tdoa: true,
            sigma_b_mgs: 1.0,
            milps_sigma_from_extraction: true,
            milps_sigma_floor_mgs: 0.0,
            milps_sigma_rel: 0.01,
            milps_slot_model: true,
            milps_slot_nodes: 6,
            milps_orientation_free: false,
            sigma_baro_m: 0.15,
            baro_interval_s: 1.0,
            baseline_floor: 1e-6,
            sigma_nhc_mps: 0.0,
            nhc_interval_s: 0.1,
        }
    }
}

/// Outlier tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutlierConfig {
    /// AoA as metres (7.3.2): reject a reading if tan(|v|) · d(x⁻) > this, m (ε_KF = 3 m); 0 = off
    pub aoa_metric_m: f64,
    /// innovation test on TDoA: reject if |v| > this, m (the seed has none; 0 = off)
    pub tdoa_innovation_m: f64,
    /// MILPS plausibility: reject the whole update if |x⁺ − x⁻| ≥ this, m (seed: 3); 0 = off
    pub milps_jump_m: f64,
    /// not in the seed: a MILPS cycle of which χ² data snooping drops more than this many of its
    /// three components is rejected whole — the three are one reading of one field vector, and
    /// the one left after dropping two constrains a single direction where, next to a coil, the
    /// linearisation is poor (3 = never)
    pub milps_max_dropped: usize,
    /// global χ² test with data snooping (6.14)–(6.21) on every update
    pub chi2: bool,
    /// its significance level α (seed: 1–7.5 %)
    pub alpha: f64,
}

impl Default for OutlierConfig {
    fn default() -> Self {
        Self {
            aoa_metric_m: 3.0,
            tdoa_innovation_m: 0.0,
            milps_jump_m: 3.0,
            milps_max_dropped: 1,
            chi2: true,
            alpha: 0.0003,
        }
    }
}

/// Lost lock (not in the seed): a filter that rejects the readings which would correct it drifts
/// further and rejects more. Lost when at least `max_rejected` of the last `window` updates of one
/// kind (UWB or MILPS) were rejected — a MILPS cycle rejected whole, a UWB update rejected whole
/// or with more than half its rows dropped; the filter then goes back to its state before the
/// first of those rejections, widens the prior there and runs on from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrityConfig {
    /// updates of one kind looked at
    pub window: usize,
    /// rejected ones among them that mean a lost lock (0 = off)
    pub max_rejected: usize,
    /// the re-run's extra horizontal position σ, m
    pub sigma_pos_m: f64,
    /// its extra horizontal velocity σ, m/s
    pub sigma_vel_mps: f64,
    /// its extra heading σ, degrees
    pub sigma_yaw_deg: f64,
}

impl Default for IntegrityConfig {
    fn default() -> Self {
        Self {
            window: 10,
            max_rejected: 4,
            sigma_pos_m: 1.0,
            sigma_vel_mps: 0.3,
            sigma_yaw_deg: 0.0,
        }
    }
}

/// The smoother.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmootherConfig {
    /// the filtered states are kept (and smoothed) once per this interval and at every update, s
    pub node_interval_s: f64,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        Self {
            node_interval_s: 0.05,
        }
    }
}

impl FuseConfig {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.dr.validate()?;
        let bad = |k: &str, m: &str| {
            Err(ConfigError {
                key: k.into(),
                message: m.into(),
            })
        };
        for (k, v) in [
            ("obs.sigma_aoa_deg", self.obs.sigma_aoa_deg),
            ("obs.sigma_tdoa_m", self.obs.sigma_tdoa_m),
            ("obs.sigma_b_mgs", self.obs.sigma_b_mgs),
            ("obs.sigma_baro_m", self.obs.sigma_baro_m),
            ("obs.baro_interval_s", self.obs.baro_interval_s),
            ("filter.eps_x", self.filter.eps_x),
            (
                "filter.sigma_gyro_z_bias_dps",
                self.filter.sigma_gyro_z_bias_dps,
            ),
            ("smoother.node_interval_s", self.smoother.node_interval_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, "must be a positive number");
            }
        }
        for (k, v) in [
            ("obs.milps_sigma_floor_mgs", self.obs.milps_sigma_floor_mgs),
            ("obs.milps_sigma_rel", self.obs.milps_sigma_rel),
            ("filter.gyro_z_bias_rw_dps", self.filter.gyro_z_bias_rw_dps),
            ("filter.akf_min_lambda", self.filter.akf_min_lambda),
            (
                "dr.lateral_random_walk_mps",
                self.dr.lateral_random_walk_mps,
            ),
            (
                "filter.failure_sigma_pos_m",
                self.filter.failure_sigma_pos_m,
            ),
            (
                "filter.failure_sigma_vel_mps",
                self.filter.failure_sigma_vel_mps,
            ),
            ("filter.student_nu", self.filter.student_nu),
            ("filter.cov_span_s", self.filter.cov_span_s),
            ("integrity.sigma_pos_m", self.integrity.sigma_pos_m),
            ("integrity.sigma_vel_mps", self.integrity.sigma_vel_mps),
            ("integrity.sigma_yaw_deg", self.integrity.sigma_yaw_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, "must be zero or a positive number");
            }
        }
        if !(self.filter.ukf_zeta.is_finite() && self.filter.ukf_zeta > -10.0) {
            return bad(
                "filter.ukf_zeta",
                "must exceed −10 (u + ζ > 0 for the 10 states)",
            );
        }
        if self.filter.max_iter == 0 {
            return bad("filter.max_iter", "must be at least 1");
        }
        if self.integrity.max_rejected > self.integrity.window {
            return bad("integrity.max_rejected", "must not exceed integrity.window");
        }
        if self.filter.akf_m == 0 {
            return bad("filter.akf_m", "must be at least 1");
        }
        if !(self.filter.failure_prob >= 0.0 && self.filter.failure_prob < 1.0) {
            return bad("filter.failure_prob", "must lie in [0, 1)");
        }
        if !(self.outliers.alpha > 0.0 && self.outliers.alpha < 1.0) {
            return bad("outliers.alpha", "must lie in (0, 1)");
        }
        Ok(())
    }
}
