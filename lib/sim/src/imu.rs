//! The two IMUs of a campaign: the field and the air they sit in (earth field, mains, the
//! switched coils; temperature and pressure drift), the platform's vibration and shocks, and the
//! sensor errors of Table 3.2 (noise, biases, bias instability, scale errors, quantisation).

use crate::noise::{GaussMarkov, Resonance};
use crate::sensors::{coil_currents, ImuStream, SimError};
use crate::vehicle::{Kinematics, Motion};
use nalgebra::{Matrix3, Vector3};
use nlos_core::baro::{kelvin, pressure_at_height};
use nlos_core::campaign::{CampaignConfig, ClockModel, Imu};
use nlos_core::coil::coil_field;
use nlos_core::rng::Rng;
use nlos_core::rotation::{quat_from_euler, rot_matrix};
use nlos_core::testfield::TestField;
use nlos_core::G0;

/// The magnetic field, temperature and floor pressure at a place and time.
pub struct Environment<'a> {
    cfg: &'a CampaignConfig,
    /// the coils in schedule order: position and κ
    pub coils: Vec<(Vector3<f64>, f64)>,
    mains_phase: f64,
    press_phase: f64,
    t_end: f64,
}

impl<'a> Environment<'a> {
    /// The campaign's coils and the phases of the mains field and the pressure drift (drawn from
    /// the `environment` stream).
    pub fn new(cfg: &'a CampaignConfig, tf: &TestField, seed: u64, t_end: f64) -> Self {
        let coils = cfg
            .milps
            .coil_order
            .iter()
            .map(|id| {
                let c = tf.coils.iter().find(|c| &c.id == id).expect("validated");
                (c.pos(), c.kappa())
            })
            .collect();
        let mut env_rng = Rng::stream(seed, "environment");
        let mains_phase = env_rng.range(0.0, std::f64::consts::TAU);
        let press_phase = env_rng.range(0.0, std::f64::consts::TAU);
        Environment {
            cfg,
            coils,
            mains_phase,
            press_phase,
            t_end,
        }
    }
    /// Air temperature, °C.
    pub fn ambient(&self, t: f64) -> f64 {
        let env = &self.cfg.environment;
        env.temperature_c + env.temperature_drift_c * t / self.t_end.max(1.0)
    }
    /// Pressure on the floor, mbar.
    pub fn floor_pressure(&self, t: f64) -> f64 {
        let env = &self.cfg.environment;
        env.pressure_mbar
            + env.pressure_drift_mbar
                * (std::f64::consts::TAU * t / env.pressure_drift_period_s + self.press_phase).sin()
    }
    /// Earth field, mains and the coils switched on, room frame, mGs.
    pub fn field(&self, p: &Vector3<f64>, t: f64) -> Vector3<f64> {
        let env = &self.cfg.environment;
        let cur = coil_currents(self.cfg, t);
        let (earth, mains) = (
            Vector3::from(env.earth_field_mgs),
            Vector3::from(env.mains_mgs),
        );
        let mut b =
            earth + mains * (std::f64::consts::TAU * env.mains_hz * t + self.mains_phase).sin();
        for (i, (s, k)) in self.coils.iter().enumerate() {
            if cur[i] != 0.0 {
                b += coil_field(p, s, *k) * cur[i];
            }
        }
        b
    }
    /// Pressure at height z, mbar.
    fn pressure(&self, z: f64, t: f64) -> f64 {
        pressure_at_height(z, self.floor_pressure(t), kelvin(self.ambient(t)), 0.0)
    }
}

/// An IMU's constant biases and bias-instability processes, and its noise stream.
struct ImuNoise {
    rng: Rng,
    acc_bias: [f64; 3],
    gyr_bias: [f64; 3],
    acc_gm: Vec<GaussMarkov>,
    gyr_gm: Vec<GaussMarkov>,
}

impl ImuNoise {
    fn new(imu: &Imu, seed: u64, name: &str) -> Self {
        let mut rng = Rng::stream(seed, name);
        let dt = 1.0 / imu.rate_hz;
        let acc_bias = [0; 3].map(|_| rng.gauss(imu.acc_bias_mps2));
        let g = imu.gyr_bias_dps.to_radians();
        let gyr_bias = [
            rng.gauss(g),
            rng.gauss(g),
            rng.gauss(g) + imu.gyr_z_extra_bias_dps.to_radians(),
        ];
        let acc_gm = (0..3)
            .map(|_| {
                GaussMarkov::new(
                    imu.acc_bias_instability_mps2,
                    imu.bias_correlation_s,
                    dt,
                    &mut rng,
                )
            })
            .collect();
        let gyr_gm = (0..3)
            .map(|_| {
                GaussMarkov::new(
                    imu.gyr_bias_instability_dps.to_radians(),
                    imu.bias_correlation_s,
                    dt,
                    &mut rng,
                )
            })
            .collect();
        Self {
            rng,
            acc_bias,
            gyr_bias,
            acc_gm,
            gyr_gm,
        }
    }
}

fn quantise(x: f64, res: f64) -> f64 {
    if res > 0.0 {
        (x / res).round() * res
    } else {
        x
    }
}

/// Sample times of a sensor clock covering the reference interval [0, t_end]: (clock, reference).
/// The samples of a sensor clock over the recording, computed on demand: sample i at
/// (t on the sensor clock, t on the reference clock).
#[derive(Debug, Clone, Copy)]
struct ClockSamples {
    clock: ClockModel,
    rate: f64,
    k0: i64,
    k1: i64,
}

impl ClockSamples {
    fn new(clock: &ClockModel, rate: f64, t_end: f64) -> Self {
        ClockSamples {
            clock: *clock,
            rate,
            k0: (clock.from_ref(0.0) * rate).ceil() as i64,
            k1: (clock.from_ref(t_end) * rate).floor() as i64,
        }
    }

    fn len(&self) -> usize {
        (self.k1 - self.k0 + 1).max(0) as usize
    }

    fn at(&self, i: usize) -> (f64, f64) {
        let tc = (self.k0 + i as i64) as f64 / self.rate;
        (tc, self.clock.to_ref(tc))
    }
}

/// A shock (a floor joint or a ramp edge) and its strength.
struct Shock {
    t: f64,
    amp: f64,
}

/// The shocks of the drive: a floor joint every `motion.joint_spacing_m`, and each ramp edge.
fn shocks(cfg: &CampaignConfig, motion: &Motion) -> Vec<Shock> {
    let path_length_m = motion.path().len();
    let mut shock_s: Vec<f64> = Vec::new();
    if cfg.motion.joint_spacing_m > 0.0 {
        let mut s = cfg.motion.joint_spacing_m;
        while s < path_length_m {
            shock_s.push(s);
            s += cfg.motion.joint_spacing_m;
        }
    }
    let n = (path_length_m / 0.02) as usize;
    for hump in &motion.terrain().humps {
        let mut prev: Option<f64> = None;
        for i in 0..=n {
            let s = i as f64 * 0.02;
            let (p, _, _) = motion.path().at(s);
            let u = hump.along(p);
            if let (Some(a), Some(b)) = (prev, u) {
                for e in hump.edges() {
                    if (a - e) * (b - e) < 0.0 {
                        shock_s.push(s);
                    }
                }
            }
            prev = u;
        }
    }
    let amp = |t: f64| (motion.at(t).speed / cfg.motion.speed_mps).min(3.0);
    motion
        .times_at(&shock_s)
        .into_iter()
        .map(|t| Shock { t, amp: amp(t) })
        .collect()
}

/// The platform's vibration: a small rotation angle θ (a resonance of bounded rms) whose rate
/// the gyro reads — a structure shakes about its rest attitude and does not drift away, so the
/// vibration rates integrate to nothing, and the magnetometer and accelerometer see the same
/// rotation (rate rms ≈ 2π f₀ · angle rms = gyr_rms_dps) — plus decaying shocks.
struct Vibration<'a> {
    cfg: &'a CampaignConfig,
    rng: Rng,
    res: Vec<Resonance>,
    shocks: Vec<Shock>,
    shock_i: usize,
    prev_ang: Option<(f64, [f64; 3])>,
}

/// The vibration's share of one sample: acceleration, rate and the angle the body is turned by.
struct Shake {
    acc: [f64; 3],
    gyr: [f64; 3],
    angle: Vector3<f64>,
}

impl<'a> Vibration<'a> {
    fn new(cfg: &'a CampaignConfig, motion: &Motion, seed: u64) -> Self {
        let vib = &cfg.vibration;
        let res = (0..6)
            .map(|_| Resonance::new(vib.resonance_hz, vib.bandwidth_hz, cfg.imu.rate_hz))
            .collect();
        Vibration {
            cfg,
            rng: Rng::stream(seed, "vibration"),
            res,
            shocks: shocks(cfg, motion),
            shock_i: 0,
            prev_ang: None,
        }
    }

    /// The vibration at reference time `tr` of a platform moving at `speed`.
    fn at(&mut self, tr: f64, speed: f64) -> Shake {
        let vib = &self.cfg.vibration;
        let scale = (speed / self.cfg.motion.speed_mps).min(3.0);
        let om0 = std::f64::consts::TAU * vib.resonance_hz;
        let mut acc = [0.0; 3];
        let mut ang = [0.0; 3];
        for i in 0..3 {
            acc[i] = self.res[i].next(&mut self.rng) * vib.acc_rms_mps2[i] * scale;
            ang[i] =
                self.res[3 + i].next(&mut self.rng) * vib.gyr_rms_dps[i].to_radians() / om0 * scale;
        }
        let mut gyr = match self.prev_ang {
            Some((tp, pa)) if tr > tp => [0, 1, 2].map(|i| (ang[i] - pa[i]) / (tr - tp)),
            _ => [0.0; 3],
        };
        self.prev_ang = Some((tr, ang));
        ang[1] += self.shock(tr, &mut acc, &mut gyr);
        Shake {
            acc,
            gyr,
            angle: Vector3::new(ang[0], ang[1], ang[2]),
        }
    }

    /// The shocks ringing at `tr`: their accelerations and pitch rates added, their pitch angle
    /// (shock_dps/ω)·e^(−t/τ)·sin ωt returned.
    fn shock(&mut self, tr: f64, acc: &mut [f64; 3], gyr: &mut [f64; 3]) -> f64 {
        let vib = &self.cfg.vibration;
        let om_s = std::f64::consts::TAU * vib.shock_hz;
        let win = 6.0 * vib.shock_decay_s;
        while self.shock_i < self.shocks.len() && self.shocks[self.shock_i].t + win < tr {
            self.shock_i += 1;
        }
        let mut angle = 0.0;
        for sh in self.shocks[self.shock_i..].iter().take_while(|s| s.t <= tr) {
            let dt = tr - sh.t;
            if dt < win {
                let e = (-dt / vib.shock_decay_s).exp() * sh.amp;
                let (sn, cs) = (om_s * dt).sin_cos();
                let osc = e * sn;
                acc[2] += vib.shock_mps2 * osc;
                acc[0] += 0.4 * vib.shock_mps2 * osc;
                let a = vib.shock_dps.to_radians() / om_s;
                angle += a * osc;
                gyr[1] += a * e * (om_s * cs - sn / vib.shock_decay_s);
            }
        }
        angle
    }
}

/// The mobile IMU on its own clock: specific force with gravity, rates, magnetometer, pressure
/// and temperature along the motion, with vibration and every sensor error (the whole stream:
/// [`MobileImu`] a part at a time).
pub fn mobile_imu(
    cfg: &CampaignConfig,
    motion: &Motion,
    env: &Environment,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> ImuStream {
    let mut g = MobileImu::new(cfg, motion, env, seed);
    let n = g.len();
    let mut out = ImuStream::default();
    while g.done() < n {
        out.append(g.next_part(20_000));
        progress("imu_mobile", 0.1 + 0.5 * g.done() as f64 / n as f64);
    }
    out
}

/// The mobile IMU's stream generated a part at a time, in sample order: the same samples as
/// one pass (each sensor error and the vibration carry their state from part to part).
pub struct MobileImu<'a> {
    cfg: &'a CampaignConfig,
    motion: &'a Motion,
    env: &'a Environment<'a>,
    noise: ImuNoise,
    vibration: Vibration<'a>,
    samples: ClockSamples,
    next: usize,
}

impl<'a> MobileImu<'a> {
    /// The stream of campaign `cfg` along `motion` in `env`.
    pub fn new(
        cfg: &'a CampaignConfig,
        motion: &'a Motion,
        env: &'a Environment<'a>,
        seed: u64,
    ) -> Self {
        let imu = &cfg.imu;
        MobileImu {
            cfg,
            motion,
            env,
            noise: ImuNoise::new(imu, seed, "imu_mobile"),
            vibration: Vibration::new(cfg, motion, seed),
            samples: ClockSamples::new(&cfg.clocks.imu_mobile, imu.rate_hz, motion.t_end),
            next: 0,
        }
    }

    /// The stream's samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the stream has no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples generated so far.
    pub fn done(&self) -> usize {
        self.next
    }

    /// The next `n` samples (fewer at the end).
    pub fn next_part(&mut self, n: usize) -> ImuStream {
        let (imu, env) = (&self.cfg.imu, self.env);
        let mut mobile = ImuStream::default();
        let end = (self.next + n).min(self.len());
        for k in self.next..end {
            let (tc, tr) = self.samples.at(k);
            let kin: Kinematics = self.motion.at(tr);
            let rt: Matrix3<f64> = rot_matrix(&kin.q).transpose();
            let sh = self.vibration.at(tr, kin.speed);
            // the body frame turned by the small vibration angle: v_body ← v − θ × v
            let shake = |v: Vector3<f64>| v - sh.angle.cross(&v);
            let f = shake(rt * (kin.acc + Vector3::new(0.0, 0.0, G0)));
            let b = shake(rt * env.field(&kin.pos, tr));
            mobile.t.push(tc);
            for i in 0..3 {
                let truth = [f[i] + sh.acc[i], kin.omega_body[i], b[i]];
                mobile_axis(imu, &mut self.noise, &mut mobile, i, truth, sh.gyr[i]);
            }
            let noise = &mut self.noise;
            let temp = env.ambient(tr) + imu.temp_offset_c;
            mobile.pressure.push(
                env.pressure(kin.pos[2], tr)
                    + imu.baro_offset_mbar
                    + noise.rng.gauss(imu.baro_noise_mbar),
            );
            mobile
                .temperature
                .push(temp + noise.rng.gauss(imu.temp_noise_c));
        }
        self.next = end;
        mobile
    }
}

/// One axis of one mobile sample: `truth` is (specific force with vibration, rate, field), the
/// vibration rate is added after the scale error.
fn mobile_axis(
    imu: &Imu,
    noise: &mut ImuNoise,
    out: &mut ImuStream,
    i: usize,
    truth: [f64; 3],
    vib_g: f64,
) {
    let [f, w, b] = truth;
    let an = noise.rng.gauss(imu.acc_noise_mps2);
    let ab = noise.acc_bias[i] + noise.acc_gm[i].next(&mut noise.rng);
    out.acc[i].push(f + ab + an);
    let mut gn = noise.rng.gauss(imu.gyr_noise_dps.to_radians());
    let gz_extra = imu.gyr_z_extra_noise_dps.to_radians();
    if i == 2 && gz_extra > 0.0 {
        gn += noise.rng.gauss(gz_extra);
    }
    let gb = noise.gyr_bias[i]
        + imu.gyr_bias_fixed_dps[i].to_radians()
        + noise.gyr_gm[i].next(&mut noise.rng);
    let sf = 1.0 + imu.gyr_scale_error[i] + imu.gyr_scale_asymmetry[i] * w.signum();
    out.gyr[i].push(w * sf + vib_g + gb + gn);
    let mn = noise.rng.gauss(imu.mag_noise_mgs);
    out.mag[i].push(quantise(
        b + imu.mag_offset_mgs[i] + mn,
        imu.mag_resolution_mgs,
    ));
}

/// The reference IMU: static at its control point, level, heading yaw_deg; magnetometer,
/// pressure and temperature (the whole stream: [`ReferenceImu`] a part at a time).
pub fn reference_imu(
    cfg: &CampaignConfig,
    tf: &TestField,
    env: &Environment,
    seed: u64,
    t_end: f64,
) -> Result<ImuStream, SimError> {
    let mut g = ReferenceImu::new(cfg, tf, env, seed, t_end)?;
    Ok(g.next_part(g.len()))
}

/// The reference IMU's stream generated a part at a time, in sample order.
pub struct ReferenceImu<'a> {
    cfg: &'a CampaignConfig,
    env: &'a Environment<'a>,
    ref_pos: Vector3<f64>,
    ref_rt: Matrix3<f64>,
    noise: ImuNoise,
    samples: ClockSamples,
    next: usize,
}

impl<'a> ReferenceImu<'a> {
    /// The stream of campaign `cfg` at the test field's reference point, over `t_end` s.
    pub fn new(
        cfg: &'a CampaignConfig,
        tf: &TestField,
        env: &'a Environment<'a>,
        seed: u64,
        t_end: f64,
    ) -> Result<Self, SimError> {
        let imu_r = &cfg.imu_ref;
        let ref_pos = tf
            .reference_position()
            .map_err(|e| nlos_core::campaign::ConfigError {
                key: "testfield.reference_imu".into(),
                message: e.to_string(),
            })?;
        let ref_q = quat_from_euler(0.0, 0.0, tf.reference_imu.yaw_deg.to_radians());
        Ok(ReferenceImu {
            cfg,
            env,
            ref_pos,
            ref_rt: rot_matrix(&ref_q).transpose(),
            noise: ImuNoise::new(imu_r, seed, "imu_ref"),
            samples: ClockSamples::new(&cfg.clocks.imu_ref, imu_r.rate_hz, t_end),
            next: 0,
        })
    }

    /// The stream's samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the stream has no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The next `n` samples (fewer at the end).
    pub fn next_part(&mut self, n: usize) -> ImuStream {
        let end = (self.next + n).min(self.len());
        let (imu_r, env, rnoise) = (&self.cfg.imu_ref, self.env, &mut self.noise);
        let mut reference = ImuStream::default();
        for k in self.next..end {
            let (tc, tr) = self.samples.at(k);
            let b = self.ref_rt * env.field(&self.ref_pos, tr);
            reference.t.push(tc);
            for i in 0..3 {
                let mn = rnoise.rng.gauss(imu_r.mag_noise_mgs);
                reference.mag[i].push(quantise(
                    b[i] + imu_r.mag_offset_mgs[i] + mn,
                    imu_r.mag_resolution_mgs,
                ));
            }
            let p = env.pressure(self.ref_pos[2], tr)
                + imu_r.baro_offset_mbar
                + rnoise.rng.gauss(imu_r.baro_noise_mbar);
            reference.pressure.push(p);
            let temp = env.ambient(tr) + imu_r.temp_offset_c + rnoise.rng.gauss(imu_r.temp_noise_c);
            reference.temperature.push(temp);
        }
        self.next = end;
        reference
    }
}
