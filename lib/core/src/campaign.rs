//! The campaign configuration: what a simulated run is. Every parameter has the seed's value as its
//! default (the doc comment names the table or section it comes from), so a campaign file only
//! states what differs. Unknown keys are errors (`deny_unknown_fields`), so a typo never silently
//! falls back to a default.

use crate::testfield::TestField;
use serde::{Deserialize, Serialize};

/// A whole campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignConfig {
    /// campaign name (t1, t2, …)
    pub name: String,
    /// route id in the test field (`1`, `2`, `3`)
    pub route: String,
    /// drive the route's points in reverse order ("return" runs, seed 7.3.1)
    #[serde(default)]
    pub reverse: bool,
    /// number of laps (seed: two)
    #[serde(default = "two")]
    pub laps: usize,
    /// random seed (the command line's `--seed` overrides it)
    #[serde(default = "one")]
    pub seed: u64,
    /// the platform: tags, camera
    #[serde(default)]
    pub platform: Platform,
    /// driving: speed, corners, stops
    #[serde(default)]
    pub motion: Motion,
    /// vehicle physics on slopes (seed 5.3.2.3, Table 5.2)
    #[serde(default)]
    pub vehicle: Vehicle,
    /// the mobile IMU (ADIS16480, Table 3.2)
    #[serde(default)]
    pub imu: Imu,
    /// the static reference IMU
    #[serde(default = "Imu::reference")]
    pub imu_ref: Imu,
    /// vibration and shocks of the moving platform
    #[serde(default)]
    pub vibration: Vibration,
    /// earth field, mains, atmosphere
    #[serde(default)]
    pub environment: Environment,
    /// coil switching schedule (seed 3.2.2, 7.2.1)
    #[serde(default)]
    pub milps: Milps,
    /// UWB (Ubisense, seed 3.1, Table 7.5)
    #[serde(default)]
    pub uwb: Uwb,
    /// the phone camera
    #[serde(default)]
    pub camera: Camera,
    /// sensor clocks against the camera (reference) clock
    #[serde(default)]
    pub clocks: Clocks,
    /// path to the test-field file, relative to this file (or give `[testfield]` inline)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub testfield_file: Option<String>,
    /// the test field inline (written by `simulate` into the campaign folder)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub testfield: Option<TestField>,
    /// what `simulate --vary` drew into this campaign (nlos_sim::vary; no estimator reads it)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vary: Option<VaryRecord>,
}

/// The draws of a varied campaign: the seed of the `vary` stream and each drawn value by key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct VaryRecord {
    /// the seed the draws came from
    pub seed: u64,
    /// each drawn parameter (its config key) and the value drawn
    pub drawn: std::collections::BTreeMap<String, f64>,
}

fn one() -> u64 {
    1
}
fn two() -> usize {
    2
}

/// One UWB tag on the platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tag {
    /// tag id as it appears in `raw/uwb.csv`
    pub id: String,
    /// lever arm in the body frame, m
    pub lever_m: [f64; 3],
}

/// Platform geometry. The body-frame origin is the IMU (SPEC §1); heights in `truth/trajectory`
/// are the IMU's, `imu_height_m` above the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Platform {
    /// IMU height above the floor, m (0: the reference point is the floor point under the IMU,
    /// which is what the control points mark)
    pub imu_height_m: f64,
    /// UWB tags; one for routes 1 and 2, four corners of the rectangle for route 3
    pub tags: Vec<Tag>,
    /// camera lever arm in the body frame, m (≈ 0.20 m above the floor at the rear)
    pub camera_lever_m: [f64; 3],
    /// the point of the platform whose passage over a control point the camera times, body frame
    /// from the IMU, m (0: the IMU's floor point, which the simulator's path puts exactly on every
    /// control point). `evaluate` applies it through the current orientation.
    pub crossing_lever_m: [f64; 3],
    /// where the platform was set down (`fuse`'s start pose); without it, the route's first
    /// control point with the heading found from the data
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start: Option<StartPose>,
}

/// The start pose as the measurement log knows it: a control point or coordinates, and the
/// heading if it was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct StartPose {
    /// a control point of the test field (the IMU's floor point on it)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point: Option<String>,
    /// or the IMU's position, local frame, m
    #[serde(skip_serializing_if = "Option::is_none")]
    pub xyz: Option<[f64; 3]>,
    /// the heading, degrees from the local x-axis, counter-clockwise (unknown: found from the data)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yaw_deg: Option<f64>,
}

impl Default for Platform {
    fn default() -> Self {
        Self {
            imu_height_m: 0.0,
            tags: vec![Tag {
                id: "t1".into(),
                lever_m: [0.0, 0.0, 0.10],
            }],
            camera_lever_m: [-0.20, 0.0, 0.20],
            crossing_lever_m: [0.0, 0.0, 0.0],
            start: None,
        }
    }
}

impl Platform {
    /// The four-tag rectangle of seed 7.4 (0.30 m along x, 0.20 m across), in the cyclic order
    /// P1..P4 of (4.37), so that P2 − P1 points along the body x-axis (4.43).
    pub fn rectangle(long_m: f64, short_m: f64, height_m: f64) -> Vec<Tag> {
        let (a, b) = (long_m / 2.0, short_m / 2.0);
        [[-a, b], [a, b], [a, -b], [-a, -b]]
            .iter()
            .enumerate()
            .map(|(i, c)| Tag {
                id: format!("t{}", i + 1),
                lever_m: [c[0], c[1], height_m],
            })
            .collect()
    }
}

/// Driving.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Motion {
    /// speed on the flat, m/s (seed: about 0.5 m/s)
    pub speed_mps: f64,
    /// corner radius, m
    pub corner_radius_m: f64,
    /// radius of the keyhole turn at dead ends, m
    pub uturn_radius_m: f64,
    /// at rest before the start, s (camera reads the UWB screen then)
    pub rest_before_s: f64,
    /// at rest after the final stop, s
    pub rest_after_s: f64,
    /// stop after each lap but the last, s (route 2: ≥ 2 s ZUPT stop; 0 = none)
    pub stop_after_lap_s: f64,
    /// natural frequency of the speed controller, rad/s (peak acceleration ≈ Δv·ω/e)
    pub speed_response_rad_s: f64,
    /// maximum forward acceleration, m/s²
    pub max_accel_mps2: f64,
    /// braking deceleration used to plan stops, m/s²
    pub brake_mps2: f64,
    /// spacing of floor joints (a shock each), m (0 = none)
    pub joint_spacing_m: f64,
    /// down a ramp steeper than α_max: roll (5.44), or be driven at the flat speed
    pub downhill: Downhill,
    /// the driver slows to an uphill ramp's speed (5.46) this far before the ramp, m (0: on it)
    pub ramp_lookahead_m: f64,
    /// where the platform stands at the start, off the start control point: east, north, m
    pub start_offset_m: [f64; 2],
    /// its heading at the start, off the path's direction towards the next vertex, degrees
    /// (counter-clockwise); with an offset or a yaw the path first steers onto the line to the
    /// next vertex
    pub start_yaw_deg: f64,
}

/// How the platform goes down a ramp steeper than α_max.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Downhill {
    /// it rolls: d|v|/dt = g0 (sin pitch − μ cos pitch) (5.44), the seed's platform
    Roll,
    /// its drive holds the flat speed (a platform with a braking motor)
    Driven,
}

impl Default for Motion {
    fn default() -> Self {
        Self {
            speed_mps: 0.5,
            corner_radius_m: 0.6,
            uturn_radius_m: 0.45,
            rest_before_s: 20.0,
            rest_after_s: 15.0,
            stop_after_lap_s: 0.0,
            speed_response_rad_s: 15.0,
            max_accel_mps2: 1.2,
            brake_mps2: 0.6,
            joint_spacing_m: 3.0,
            downhill: Downhill::Roll,
            ramp_lookahead_m: 0.0,
            start_offset_m: [0.0, 0.0],
            start_yaw_deg: 0.0,
        }
    }
}

/// Vehicle physics on slopes (seed 5.3.2.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicle {
    /// mass, kg (seed: 4.8 kg)
    pub mass_kg: f64,
    /// steepest slope at which the vehicle rests, degrees (5.40: α_max = 13°, μ = tan α_max)
    pub alpha_max_deg: f64,
    /// speed constant c_v, s/kg (Table 5.2, mean of −0.0185, −0.0226, −0.0288); c = m·g0·c_v (5.46)
    pub c_v_s_per_kg: f64,
    /// ramp edge smoothing (wheelbase), m
    pub wheelbase_m: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Self {
            mass_kg: 4.8,
            alpha_max_deg: 13.0,
            c_v_s_per_kg: -(0.0185 + 0.0226 + 0.0288) / 3.0,
            wheelbase_m: 0.3,
        }
    }
}

impl Vehicle {
    /// c = m·g0·c_v (seed 5.3.2.3: −1.097 m/s).
    pub fn c_mps(&self) -> f64 {
        self.mass_kg * crate::G0 * self.c_v_s_per_kg
    }
}

/// An IMU's sensors. Noise figures are the output noise (rms per sample) of Table 3.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Imu {
    /// sample rate, Hz (seed: 200 Hz)
    pub rate_hz: f64,
    /// accelerometer noise, m/s² rms (Table 3.2: 0.015)
    pub acc_noise_mps2: f64,
    /// gyroscope noise, °/s rms (Table 3.2: 0.16)
    pub gyr_noise_dps: f64,
    /// magnetometer noise, mGs rms (Table 3.2: 0.45)
    pub mag_noise_mgs: f64,
    /// barometer noise, mbar rms (Table 3.2: 0.025)
    pub baro_noise_mbar: f64,
    /// temperature noise, °C rms
    pub temp_noise_c: f64,
    /// magnetometer resolution, mGs (Table 3.2: 0.1); 0 = no quantisation
    pub mag_resolution_mgs: f64,
    /// accelerometer turn-on bias, 1σ per axis, m/s²
    pub acc_bias_mps2: f64,
    /// gyroscope turn-on bias, 1σ per axis, °/s (drawn anew for every campaign)
    pub gyr_bias_dps: f64,
    /// gyroscope bias that stays after calibration, the same at every power-up of this unit, per
    /// axis, °/s
    pub gyr_bias_fixed_dps: [f64; 3],
    /// bias instability (first-order Gauss–Markov) of the accelerometers, m/s² (seed Fig. 3.20: ≈ 1e-3)
    pub acc_bias_instability_mps2: f64,
    /// bias instability of the gyroscopes, °/s
    pub gyr_bias_instability_dps: f64,
    /// correlation time of the bias instability, s
    pub bias_correlation_s: f64,
    /// extra white noise on the gyro z-rate, °/s rms (seed 7.4.3 corrupts it on route 3)
    pub gyr_z_extra_noise_dps: f64,
    /// extra constant bias on the gyro z-rate, °/s
    pub gyr_z_extra_bias_dps: f64,
    /// gyroscope scale-factor error per axis [x, y, z], relative (0.01 = the rate reads 1 % high)
    pub gyr_scale_error: [f64; 3],
    /// gyroscope scale-factor asymmetry per axis, relative: positive rates read (1 + error +
    /// asymmetry)·ω, negative ones (1 + error − asymmetry)·ω
    pub gyr_scale_asymmetry: [f64; 3],
    /// magnetometer hard-iron offset in the body frame, mGs
    pub mag_offset_mgs: [f64; 3],
    /// barometer offset, mbar
    pub baro_offset_mbar: f64,
    /// temperature offset from the ambient, °C
    pub temp_offset_c: f64,
}

impl Default for Imu {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            acc_noise_mps2: 0.015,
            gyr_noise_dps: 0.16,
            mag_noise_mgs: 0.45,
            baro_noise_mbar: 0.025,
            temp_noise_c: 0.05,
            mag_resolution_mgs: 0.1,
            acc_bias_mps2: 0.005,
            gyr_bias_dps: 0.005,
            gyr_bias_fixed_dps: [0.0, 0.0, -0.1],
            acc_bias_instability_mps2: 1.0e-3,
            gyr_bias_instability_dps: 2.0e-3,
            bias_correlation_s: 100.0,
            gyr_z_extra_noise_dps: 0.0,
            gyr_z_extra_bias_dps: 0.0,
            gyr_scale_error: [0.0, 0.0, 0.005],
            gyr_scale_asymmetry: [0.0; 3],
            mag_offset_mgs: [3.0, -2.0, 1.5],
            baro_offset_mbar: 0.0,
            temp_offset_c: 1.5,
        }
    }
}

impl Imu {
    /// Defaults of the reference IMU (the same sensor type, another unit).
    pub fn reference() -> Self {
        Self {
            mag_offset_mgs: [-1.0, 2.5, -0.5],
            temp_offset_c: 0.5,
            // another unit: the mobile unit's calibration residuals are its own
            gyr_bias_fixed_dps: [0.0; 3],
            gyr_scale_error: [0.0; 3],
            ..Self::default()
        }
    }
}

/// Vibration and shocks of the moving platform (not in the seed's tables; chosen so that plain
/// strapdown integration drifts metres within seconds, as Klingbeil and Romanovas 2014 report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vibration {
    /// accelerometer vibration rms per axis at `speed_mps` [x, y, z], m/s²
    pub acc_rms_mps2: [f64; 3],
    /// gyroscope vibration rms per axis, °/s
    pub gyr_rms_dps: [f64; 3],
    /// resonance frequency, Hz
    pub resonance_hz: f64,
    /// resonance bandwidth, Hz
    pub bandwidth_hz: f64,
    /// shock amplitude (vertical acceleration) at a floor joint or ramp edge, m/s²
    pub shock_mps2: f64,
    /// shock amplitude on the pitch rate, °/s
    pub shock_dps: f64,
    /// shock oscillation frequency, Hz
    pub shock_hz: f64,
    /// shock decay time, s
    pub shock_decay_s: f64,
}

impl Default for Vibration {
    fn default() -> Self {
        Self {
            acc_rms_mps2: [0.4, 0.3, 0.8],
            gyr_rms_dps: [1.5, 1.5, 0.8],
            resonance_hz: 18.0,
            bandwidth_hz: 6.0,
            shock_mps2: 4.0,
            shock_dps: 15.0,
            shock_hz: 22.0,
            shock_decay_s: 0.04,
        }
    }
}

/// Environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Environment {
    /// earth field in the local frame, mGs (seed 3.2.1: ≈ 480 mGs in central Europe, inclination ≈ 66°)
    pub earth_field_mgs: [f64; 3],
    /// mains amplitude per axis (local frame), mGs (seed: < 1 mGs)
    pub mains_mgs: [f64; 3],
    /// mains frequency, Hz
    pub mains_hz: f64,
    /// air pressure at floor level (z = 0) at the start, mbar
    pub pressure_mbar: f64,
    /// amplitude of the slow common atmospheric pressure change, mbar
    pub pressure_drift_mbar: f64,
    /// its period, s
    pub pressure_drift_period_s: f64,
    /// ambient temperature, °C (also used in the barometric formula)
    pub temperature_c: f64,
    /// temperature change over the run, °C
    pub temperature_drift_c: f64,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            earth_field_mgs: [150.0, 120.0, -440.0],
            mains_mgs: [0.4, 0.3, 0.5],
            mains_hz: 50.0,
            pressure_mbar: 1000.0,
            pressure_drift_mbar: 0.15,
            pressure_drift_period_s: 1800.0,
            temperature_c: 20.0,
            temperature_drift_c: 0.3,
        }
    }
}

/// Which half of a coil's slot carries positive current.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PositiveHalf {
    /// the first half (the simulator's default, CONTRACT.md)
    First,
    /// the second half
    Second,
}

/// Coil switching schedule (seed 3.2.2, 7.2.1), on the reference clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Milps {
    /// coil ids in switching order
    pub coil_order: Vec<String>,
    /// reference time at which the first coil's first slot begins (it switches on); its first
    /// polarity flip is `half_period_s` later
    pub first_slot_start_s: f64,
    /// time between current flips Δt_u, s (seed: 0.5 s; each coil active for 2·Δt_u)
    pub half_period_s: f64,
    /// which half of each slot is positive
    pub positive_half: PositiveHalf,
    /// L/R time constant of the coil current, s
    pub rise_time_s: f64,
}

impl Default for Milps {
    fn default() -> Self {
        Self {
            coil_order: vec!["s1".into(), "s2".into(), "s3".into()],
            first_slot_start_s: 1.0,
            half_period_s: 0.5,
            positive_half: PositiveHalf::First,
            rise_time_s: 0.004,
        }
    }
}

/// UWB system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Uwb {
    /// slot length, s (Ubisense: 27 ms)
    pub slot_s: f64,
    /// slots between two readings of the same tag (37 slots ≈ 1 Hz)
    pub slots_per_update: u64,
    /// AoA noise, degrees (Table 7.5: 0.8°)
    pub sigma_aoa_deg: f64,
    /// TDoA noise, m (Table 7.5: 0.05 m)
    pub sigma_tdoa_m: f64,
    /// probability that a sensor with line of sight reports a reading
    pub detection_prob: f64,
    /// probability of a gross (multipath) error per reported reading
    pub gross_error_rate: f64,
    /// size of a gross AoA error: uniform in [min, max] degrees, random sign
    pub gross_aoa_deg: [f64; 2],
    /// size of a gross TDoA error: uniform in [min, max] m (longer path: positive)
    pub gross_tdoa_m: [f64; 2],
    /// maximum range, m
    pub max_range_m: f64,
    /// where in its slot a tag is read, as a fraction of the slot (0: at the slot's start, as the
    /// estimators assume; a real system need not read at the grid)
    pub read_phase: f64,
}

impl Default for Uwb {
    fn default() -> Self {
        Self {
            slot_s: 0.027,
            slots_per_update: 37,
            sigma_aoa_deg: 0.8,
            sigma_tdoa_m: 0.05,
            detection_prob: 0.95,
            gross_error_rate: 0.03,
            read_phase: 0.0,
            gross_aoa_deg: [3.0, 20.0],
            gross_tdoa_m: [0.3, 2.0],
            max_range_m: 40.0,
        }
    }
}

/// The phone camera (the reference clock).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// frame rate, Hz (seed: 30 fps)
    pub fps: f64,
    /// times (s after recording start) at which the UWB screen is filmed before the run
    pub screen_before_s: Vec<f64>,
    /// times (s after the final stop) at which it is filmed after the run
    pub screen_after_s: Vec<f64>,
    /// consecutive frames of each screen reading (one `uwb_screen` event per frame; the slot
    /// changes every 27 ms, a frame every 33 ms, so a burst pins the UWB clock far better than one
    /// frame: the seed's interpolation between frames)
    pub screen_frames: usize,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            fps: 30.0,
            screen_before_s: vec![3.0, 6.0, 9.0],
            screen_after_s: vec![3.0, 6.0, 9.0],
            screen_frames: 15,
        }
    }
}

/// A sensor clock against the reference: `t_ref = offset_s + (1 + drift_ppm·10⁻⁶)·t_clock`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockModel {
    /// offset, s
    pub offset_s: f64,
    /// drift, ppm
    pub drift_ppm: f64,
}

impl ClockModel {
    /// Reference time of a clock reading.
    pub fn to_ref(&self, t_clock: f64) -> f64 {
        self.offset_s + (1.0 + self.drift_ppm * 1e-6) * t_clock
    }
    /// Clock reading at a reference time.
    pub fn from_ref(&self, t_ref: f64) -> f64 {
        (t_ref - self.offset_s) / (1.0 + self.drift_ppm * 1e-6)
    }
}

/// All sensor clocks (CONTRACT.md names: imu_mobile, imu_ref, uwb; the camera is the reference).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Clocks {
    /// mobile IMU
    pub imu_mobile: ClockModel,
    /// reference IMU
    pub imu_ref: ClockModel,
    /// UWB (t_clock = slot · slot_s)
    pub uwb: ClockModel,
}

impl Default for Clocks {
    fn default() -> Self {
        Self {
            imu_mobile: ClockModel {
                offset_s: -7.3125,
                drift_ppm: 42.0,
            },
            imu_ref: ClockModel {
                offset_s: 4.871,
                drift_ppm: -23.0,
            },
            uwb: ClockModel {
                offset_s: -33_333.309,
                drift_ppm: 11.0,
            },
        }
    }
}

/// A configuration error naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ConfigError {
    /// dotted key path
    pub key: String,
    /// what is wrong
    pub message: String,
}

fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError {
            key: key.into(),
            message: format!("must be a positive number (got {v})"),
        })
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError {
            key: key.into(),
            message: format!("must be zero or positive (got {v})"),
        })
    }
}

impl CampaignConfig {
    /// Check value ranges and cross references against the (resolved) test field.
    pub fn validate(&self, tf: &TestField) -> Result<(), ConfigError> {
        tf.validate().map_err(|e| ConfigError {
            key: "testfield".into(),
            message: e.to_string(),
        })?;
        tf.route(&self.route).map_err(|e| ConfigError {
            key: "route".into(),
            message: e.to_string(),
        })?;
        if self.laps == 0 {
            return Err(ConfigError {
                key: "laps".into(),
                message: "must be at least 1".into(),
            });
        }
        self.validate_motion()?;
        for (name, imu) in [("imu", &self.imu), ("imu_ref", &self.imu_ref)] {
            validate_imu(name, imu)?;
        }
        self.validate_environment()?;
        self.validate_milps(tf)?;
        self.validate_uwb_camera()?;
        self.validate_platform(tf)
    }

    /// motion, vehicle.
    fn validate_motion(&self) -> Result<(), ConfigError> {
        let m = &self.motion;
        positive("motion.speed_mps", m.speed_mps)?;
        positive("motion.corner_radius_m", m.corner_radius_m)?;
        positive("motion.uturn_radius_m", m.uturn_radius_m)?;
        positive("motion.speed_response_rad_s", m.speed_response_rad_s)?;
        positive("motion.max_accel_mps2", m.max_accel_mps2)?;
        positive("motion.brake_mps2", m.brake_mps2)?;
        non_negative("motion.rest_before_s", m.rest_before_s)?;
        non_negative("motion.rest_after_s", m.rest_after_s)?;
        non_negative("motion.stop_after_lap_s", m.stop_after_lap_s)?;
        non_negative("motion.joint_spacing_m", m.joint_spacing_m)?;
        non_negative("motion.ramp_lookahead_m", m.ramp_lookahead_m)?;
        let off = m.start_offset_m[0].hypot(m.start_offset_m[1]);
        if off.is_nan() || off > 1.0 {
            return Err(ConfigError {
                key: "motion.start_offset_m".into(),
                message: format!("must lie within 1 m of the start point (got {off} m)"),
            });
        }
        if m.start_yaw_deg.is_nan() || m.start_yaw_deg.abs() > 45.0 {
            return Err(ConfigError {
                key: "motion.start_yaw_deg".into(),
                message: format!("must lie in [-45, 45] (got {})", m.start_yaw_deg),
            });
        }
        positive("vehicle.mass_kg", self.vehicle.mass_kg)?;
        positive("vehicle.wheelbase_m", self.vehicle.wheelbase_m)?;
        if !(self.vehicle.alpha_max_deg > 0.0 && self.vehicle.alpha_max_deg < 90.0) {
            return Err(ConfigError {
                key: "vehicle.alpha_max_deg".into(),
                message: format!("must lie in (0, 90) (got {})", self.vehicle.alpha_max_deg),
            });
        }
        Ok(())
    }

    /// vibration, environment.
    fn validate_environment(&self) -> Result<(), ConfigError> {
        let v = &self.vibration;
        positive("vibration.resonance_hz", v.resonance_hz)?;
        positive("vibration.bandwidth_hz", v.bandwidth_hz)?;
        positive("vibration.shock_hz", v.shock_hz)?;
        positive("vibration.shock_decay_s", v.shock_decay_s)?;
        if v.resonance_hz >= self.imu.rate_hz / 2.0 {
            return Err(ConfigError {
                key: "vibration.resonance_hz".into(),
                message: format!(
                    "must lie below the IMU's Nyquist frequency {} Hz",
                    self.imu.rate_hz / 2.0
                ),
            });
        }
        positive("environment.pressure_mbar", self.environment.pressure_mbar)?;
        positive(
            "environment.pressure_drift_period_s",
            self.environment.pressure_drift_period_s,
        )?;
        Ok(())
    }

    /// milps, against the test field's coils.
    fn validate_milps(&self, tf: &TestField) -> Result<(), ConfigError> {
        positive("milps.half_period_s", self.milps.half_period_s)?;
        if self.milps.coil_order.is_empty() {
            return Err(ConfigError {
                key: "milps.coil_order".into(),
                message: "names no coil (list the coils in switching order)".into(),
            });
        }
        if !self.milps.first_slot_start_s.is_finite() {
            return Err(ConfigError {
                key: "milps.first_slot_start_s".into(),
                message: "must be finite".into(),
            });
        }
        non_negative("milps.rise_time_s", self.milps.rise_time_s)?;
        for id in &self.milps.coil_order {
            if !tf.coils.iter().any(|c| &c.id == id) {
                return Err(ConfigError {
                    key: "milps.coil_order".into(),
                    message: format!("unknown coil `{id}`"),
                });
            }
        }
        Ok(())
    }

    /// uwb, camera.
    fn validate_uwb_camera(&self) -> Result<(), ConfigError> {
        let u = &self.uwb;
        positive("uwb.slot_s", u.slot_s)?;
        if !(0.0..1.0).contains(&u.read_phase) {
            return Err(ConfigError {
                key: "uwb.read_phase".into(),
                message: format!("must lie in [0, 1) (got {})", u.read_phase),
            });
        }
        if u.slots_per_update < self.platform.tags.len() as u64 {
            return Err(ConfigError {
                key: "uwb.slots_per_update".into(),
                message: format!(
                    "must be at least the number of tags ({})",
                    self.platform.tags.len()
                ),
            });
        }
        positive("uwb.sigma_aoa_deg", u.sigma_aoa_deg)?;
        positive("uwb.sigma_tdoa_m", u.sigma_tdoa_m)?;
        positive("uwb.max_range_m", u.max_range_m)?;
        for (k, p) in [
            ("uwb.detection_prob", u.detection_prob),
            ("uwb.gross_error_rate", u.gross_error_rate),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(ConfigError {
                    key: k.into(),
                    message: format!("must lie in [0, 1] (got {p})"),
                });
            }
        }
        positive("camera.fps", self.camera.fps)?;
        if self.camera.screen_frames == 0 {
            return Err(ConfigError {
                key: "camera.screen_frames".into(),
                message: "must be at least 1".into(),
            });
        }
        Ok(())
    }

    /// platform.start and platform.tags.
    fn validate_platform(&self, tf: &TestField) -> Result<(), ConfigError> {
        if let Some(st) = &self.platform.start {
            let bad = |m: String| ConfigError {
                key: "platform.start".into(),
                message: m,
            };
            match (&st.point, &st.xyz) {
                (Some(_), Some(_)) => return Err(bad("give either point or xyz, not both".into())),
                (None, None) => return Err(bad("needs point or xyz".into())),
                (Some(p), None) if !tf.control_points.iter().any(|c| &c.id == p) => {
                    return Err(bad(format!("unknown control point `{p}`")))
                }
                (None, Some(v)) if v.iter().any(|x| !x.is_finite()) => {
                    return Err(bad("xyz must be finite".into()))
                }
                _ => {}
            }
            if st.yaw_deg.is_some_and(|y| !y.is_finite()) {
                return Err(bad("yaw_deg must be finite".into()));
            }
        }
        if self.platform.tags.is_empty() {
            return Err(ConfigError {
                key: "platform.tags".into(),
                message: "needs at least one tag".into(),
            });
        }
        Ok(())
    }
}

/// One IMU's noise, bias and scale figures.
fn validate_imu(name: &str, imu: &Imu) -> Result<(), ConfigError> {
    positive(&format!("{name}.rate_hz"), imu.rate_hz)?;
    for (k, v) in [
        ("acc_noise_mps2", imu.acc_noise_mps2),
        ("gyr_noise_dps", imu.gyr_noise_dps),
        ("mag_noise_mgs", imu.mag_noise_mgs),
        ("baro_noise_mbar", imu.baro_noise_mbar),
        ("temp_noise_c", imu.temp_noise_c),
        ("mag_resolution_mgs", imu.mag_resolution_mgs),
        ("acc_bias_mps2", imu.acc_bias_mps2),
        ("gyr_bias_dps", imu.gyr_bias_dps),
        ("acc_bias_instability_mps2", imu.acc_bias_instability_mps2),
        ("gyr_bias_instability_dps", imu.gyr_bias_instability_dps),
        ("gyr_z_extra_noise_dps", imu.gyr_z_extra_noise_dps),
    ] {
        non_negative(&format!("{name}.{k}"), v)?;
    }
    positive(
        &format!("{name}.bias_correlation_s"),
        imu.bias_correlation_s,
    )?;
    for i in 0..3 {
        let k = imu.gyr_scale_error[i].abs() + imu.gyr_scale_asymmetry[i].abs();
        if k.is_nan() || k >= 0.5 {
            return Err(ConfigError {
                key: format!("{name}.gyr_scale_error"),
                message: format!(
                    "|gyr_scale_error| + |gyr_scale_asymmetry| must stay below 0.5 (axis {i}: {k})"
                ),
            });
        }
        if !imu.gyr_bias_fixed_dps[i].is_finite() {
            return Err(ConfigError {
                key: format!("{name}.gyr_bias_fixed_dps"),
                message: "must be finite".into(),
            });
        }
    }
    Ok(())
}
