//! One prediction step after another (5.22)/(5.52) with the modifications of 5.3.2, as a state machine over the speed's phases.

use super::config::{CurveSelect, DrConfig};
use super::row::SignalRow;
use super::span::{SampleCov, Span};
use super::state::{apply_velocity_rows, relay_state, Flags};

use crate::motion::{self, Cov, State};
use crate::rotation::quat_normalize;
use crate::G0;
use nalgebra::{Vector3, Vector4};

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

/// Whether the platform rolls down a ramp beyond α_max: the forward speed gained by the smoothed
/// dynamic x-acceleration against the gain (5.44) models, both summed since the ramp began.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct RollEvidence {
    measured: f64,
    modelled: f64,
}

impl RollEvidence {
    /// Add this step and say whether the measured gain reaches `share` of the modelled one
    /// (`share` 0: always, the seed).
    fn supports(&mut self, s: &StepView, a_model: f64, share: f64) -> bool {
        self.measured += s.ax * s.dt;
        self.modelled += a_model.max(0.0) * s.dt;
        share == 0.0 || self.measured >= share * self.modelled
    }
}

/// The last braking peak (a negative extracted x-acceleration) on the flat: the speed before it
/// and how long ago it ended.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct BrakeEntry {
    /// the speed when the peak began; `None` before the first
    speed_before: Option<f64>,
    /// inside the peak now
    active: bool,
    /// time since it ended, s
    since_end: f64,
}

impl BrakeEntry {
    fn observe(&mut self, s: &StepView) {
        if s.u0 < 0.0 {
            if !self.active {
                self.speed_before = Some(s.speed_before);
            }
            self.active = true;
            self.since_end = 0.0;
        } else {
            self.active = false;
            self.since_end += s.dt;
        }
    }

    /// The speed before a braking peak that is still on or ended at most `window` s ago.
    fn recent(&self, window: f64) -> Option<f64> {
        (window > 0.0 && (self.active || self.since_end <= window))
            .then_some(self.speed_before)
            .flatten()
    }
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
    /// the same for the vertical acceleration (`dr.exit_hold_z`): at a ramp's foot its peak is the
    /// path's curvature under the ramp's speed, which a model has already replaced
    exit_peak_z: bool,
    /// least-squares fit of (5.35) over the current curve: Σ ÿ·φ̇z, Σ φ̇z²·Δt and Σ Δt
    curve_sums: (f64, f64, f64),
    /// angle turned in the current z-rate peak, rad
    turn: f64,
    /// on the current ramp beyond α_max: the measured and the modelled forward speed gain
    roll: RollEvidence,
    /// the last braking peak on the flat, for an uphill slope that it leads into
    brake: BrakeEntry,
    /// gyro z bias subtracted from the extracted z-rate inside its peaks, rad/s: the Kalman
    /// filter's estimate, `None` without a bias state (nothing subtracted, no sensitivity kept)
    pub gyro_z_bias: Option<f64>,
    /// with a bias: ∂x_k/∂b of the last step, the state's sensitivity to it (zero outside the
    /// peaks)
    pub last_bias_jacobian: motion::StateVec,
    /// the samples whose covariance is still to be propagated ([`Predictor::step_spanned`])
    span: Span,
    /// the transition the covariance last moved with ([`Predictor::transition`])
    transition: Cov,
    /// the last sample's level flag
    was_level: bool,
}

/// What the modifications of one step see.
struct StepView {
    dt: f64,
    /// the smoothed z-rate and x- and y-acceleration (5.3)
    wz: f64,
    ax: f64,
    ay: f64,
    /// the extracted x- and z-acceleration after the exit-peak holds
    u0: f64,
    uz: f64,
    pitch: f64,
    level: bool,
    /// the speed before the step
    speed_before: f64,
    /// the extracted z-rate is inside a peak
    in_peak: bool,
}

/// What a step did ([`Predictor::step_spanned`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stepped {
    /// the modifications' flags
    pub flags: Flags,
    /// the covariance moved at this sample
    pub moved: bool,
}

impl Predictor {
    /// A predictor starting at `speed`.
    pub fn new(cfg: &DrConfig, speed: f64) -> Self {
        Self {
            cfg: cfg.clone(),
            v_flat: speed,
            phase: Phase::Flat,
            exit_peak: false,
            exit_peak_z: false,
            curve_sums: (0.0, 0.0, 0.0),
            turn: 0.0,
            roll: RollEvidence::default(),
            brake: BrakeEntry::default(),
            gyro_z_bias: None,
            last_bias_jacobian: motion::StateVec::zeros(),
            span: Span::default(),
            transition: Cov::identity(),
            was_level: false,
        }
    }

    /// Propagate state `x` and covariance `q` from sample k−1 to sample k.
    pub fn step(&mut self, s: &SignalRow, x: &mut State, q: &mut Cov) -> Flags {
        self.step_spanned(s, x, q, true, 1).flags
    }

    /// Set the speed as the modifications do (along the body axis with `dr.speed_along_body`).
    fn set_speed(&self, x: &mut State, speed: f64) {
        super::state::set_speed(x, self.cfg.speed_along_body, speed);
    }

    /// The step's rates (the bias subtracted inside a z-rate peak) and accelerations (the
    /// x-acceleration held at 0 for the rest of an exit peak).
    fn inputs(&mut self, s: &SignalRow) -> (Vector3<f64>, Vector3<f64>) {
        let wz = s.w[2];
        // the extraction zeroes the rate outside its peaks, and a bias with it
        let wz = if wz != 0.0 {
            wz - self.gyro_z_bias.unwrap_or(0.0)
        } else {
            0.0
        };
        let w = Vector3::new(s.w[0], s.w[1], wz);
        let mut u = Vector3::from(s.u);
        if self.exit_peak_z {
            if u[2] == 0.0 {
                self.exit_peak_z = false;
            } else {
                u[2] = 0.0;
            }
        }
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
        s: &SignalRow,
        x: &mut State,
        q: &mut Cov,
    ) -> (Flags, Cov) {
        let st = self.step_spanned(s, x, q, true, 1);
        assert!(st.moved, "a span of one sample is propagated at once");
        (st.flags, self.transition)
    }

    /// The transition the covariance moved with at the last step that moved it (of two spans,
    /// where a change of the level flag ended one before that sample).
    pub fn transition(&self) -> &Cov {
        &self.transition
    }

    /// One step of the state; the covariance `q` follows once per span ([`super::span`]): when
    /// `close` asks for it, when the span holds `max` samples, or at a modification it must take
    /// at once. Returns the flags and whether `q` moved ([`Predictor::transition`] then holds
    /// the transition). The transition stays in the predictor: most samples move no covariance,
    /// and a 10×10 matrix handed back by value would be copied at every one.
    pub fn step_spanned(
        &mut self,
        s: &SignalRow,
        x: &mut State,
        q: &mut Cov,
        close: bool,
        max: usize,
    ) -> Stepped {
        let mut moved = false;
        if self.span.level_differs(s.level) {
            self.span.propagate(&self.cfg, x, q, &mut self.transition);
            moved = true;
        }
        let (fl, sample) = self.step_state(s, x);
        let must = self.span.push(sample, self.cfg.full_jacobian);
        let mut gb = self.last_bias_jacobian;
        if close || must || self.span.len() >= max {
            let relay_rows = match moved {
                // the two spans' transitions, the later one's leftmost
                true => {
                    let mut after = Cov::zeros();
                    let rows = self.span.propagate(&self.cfg, x, q, &mut after);
                    self.transition = motion::f_times(&after, &self.transition);
                    rows
                }
                false => self.span.propagate(&self.cfg, x, q, &mut self.transition),
            };
            if let Some(a) = &relay_rows {
                apply_velocity_rows(a, &mut gb);
            }
            moved = true;
        }
        if fl.zupt {
            gb.fixed_rows_mut::<3>(3).fill(0.0);
        }
        self.last_bias_jacobian = gb;
        Stepped { flags: fl, moved }
    }

    /// The state's half of a step (5.22) with the modifications of 5.3.2; what the covariance
    /// needs of it is returned. Sets the bias sensitivity before the re-lay and the ZUPT.
    fn step_state(&mut self, s: &SignalRow, x: &mut State) -> (Flags, SampleCov) {
        let dt = s.dt;
        let in_peak = s.w[2] != 0.0;
        let (w, u) = self.inputs(s);
        let cfg = &self.cfg;
        let speed_before = motion::vel(x).norm();
        let f = if cfg.variance_of_mean {
            1.0 / cfg.window as f64
        } else {
            1.0
        };
        let x_before = *x;
        // ∂x_k/∂b = −∂f/∂φ̇z (5.62) inside a z-rate peak; the modifications below map it on
        self.last_bias_jacobian = if in_peak && self.gyro_z_bias.is_some() {
            -motion::a_matrix(x, dt).column(2).into_owned()
        } else {
            motion::StateVec::zeros()
        };
        *x = motion::predict(x, &w, &u, dt);
        let qn = quat_normalize(&motion::quat(x));
        x.fixed_rows_mut::<4>(6).copy_from(&qn);
        // the platform does not drive backwards: a velocity against the heading is a stop
        if motion::vel(x).dot(&crate::rotation::baseline_direction(&qn)) < 0.0 {
            x.fixed_rows_mut::<3>(3).fill(0.0);
        }
        let (pitch, level) = (s.pitch, s.level);
        let mut relay_x = None;
        if level && cfg.level_attitude {
            let with_cov = cfg.level_attitude_cov && motion::vel(x).norm() > 1e-6;
            relay_x = with_cov.then_some(*x);
            relay_state(x);
        }
        let view = StepView {
            dt,
            wz: s.wz_smooth,
            ax: s.axy_smooth[0],
            ay: s.axy_smooth[1],
            u0: u[0],
            uz: u[2],
            pitch,
            level,
            speed_before,
            in_peak,
        };
        let mut fl = Flags::default();
        let phase_changed = self.modify(&view, x, &mut fl);
        let turn_var = self.turn_variance(w[2], dt);
        let moving = motion::vel(x).norm() > 1e-6;
        // at rest: all three windowed variances below ε_ZUPT (5.3.2.1) and no acceleration peak
        // (the variance window reaches into the start of a peak before the platform moves)
        let at_rest =
            s.acc_raw_var.iter().all(|v| *v < self.cfg.zupt_eps) && s.u.iter().all(|v| *v == 0.0);
        let zupt = self.cfg.zupt && at_rest;
        if zupt {
            x.fixed_rows_mut::<3>(3).fill(0.0);
            self.v_flat = 0.0;
            self.phase = Phase::Flat;
            self.exit_peak = false;
            self.exit_peak_z = false;
            self.curve_sums = (0.0, 0.0, 0.0);
            fl.zupt = true;
        }
        let sample = SampleCov {
            x_before,
            w,
            u,
            dt,
            var_u: Vector3::from(s.var_u) * f,
            var_w: Vector3::from(s.var_w) * f,
            level,
            relay_x,
            moving,
            phase_changed: phase_changed && self.cfg.sigma_speed_model_mps > 0.0,
            turn_var,
            zupt,
            level_begins: level && !self.was_level,
        };
        self.was_level = level;
        (fl, sample)
    }

    /// The modifications of 5.3.2.2: in a curve the centripetal speed (5.35), on a slope the
    /// slope speed (5.44)/(5.46), after them the straight-line speed again (or, after a roll,
    /// the braking); on the flat the integrated speed is the straight-line speed. Returns
    /// whether a model started or stopped setting the speed (its covariance gets the model's σ).
    fn modify(&mut self, s: &StepView, x: &mut State, fl: &mut Flags) -> bool {
        let cfg = &self.cfg;
        let lateral = match cfg.curve_select {
            CurveSelect::Measured => s.ay.abs() > cfg.centripetal_min_mps2 && s.ay * s.wz > 0.0,
            CurveSelect::Predicted => self.v_flat * s.wz.abs() > cfg.centripetal_min_mps2,
        };
        let in_curve = cfg.centripetal
            && s.in_peak
            && s.wz.abs() > cfg.gyro_eps_dps.to_radians()
            && lateral
            // while the speed changes (an extracted longitudinal peak) the integration holds
            && s.u0 == 0.0
            && !self.exit_peak;
        let slope_min = cfg.slope_min_deg.to_radians();
        let downhill = cfg.slope && s.pitch > slope_min && !s.level;
        let uphill = cfg.slope && s.pitch < -slope_min && !s.level;
        let was_modelled = matches!(self.phase, Phase::Modelled { .. });
        if !(downhill && s.pitch > cfg.alpha_max_deg.to_radians()) {
            self.roll = RollEvidence::default();
        }
        if uphill && self.phase == Phase::Flat {
            if let Some(v) = self.brake.recent(cfg.uphill_entry_s) {
                self.v_flat = self.v_flat.max(v);
            }
        }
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
                self.brake.observe(s);
                false
            }
        }
    }

    /// (5.35): |v| = ÿ / φ̇z, capped at three times the flat speed; the curve's sums for its
    /// least-squares speed.
    fn curve_speed(&mut self, s: &StepView, x: &mut State) {
        self.set_speed(x, (s.ay / s.wz).min(3.0 * self.v_flat));
        self.curve_sums.0 += s.ay * s.wz * s.dt;
        self.curve_sums.1 += s.wz * s.wz * s.dt;
        self.curve_sums.2 += s.dt;
    }

    /// Downhill: above α_max (or, beyond the seed, once rolling) (5.44) |v|_{k+1} = |v|_k +
    /// (g0 sin(pitch) − μ g0 cos(pitch))·Δt, below α_max friction slows it to the flat speed;
    /// else the flat speed. Uphill (5.46): |v| = |v|_max + c·sin(−pitch). Returns `rolled`.
    fn slope_speed(&mut self, s: &StepView, x: &mut State, downhill: bool, rolled: bool) -> bool {
        let cfg = &self.cfg;
        if !downhill {
            self.set_speed(x, (self.v_flat + cfg.c_mps() * (-s.pitch).sin()).max(0.0));
            return rolled;
        }
        let alpha_max = cfg.alpha_max_deg.to_radians();
        let rolling = rolled && cfg.brake_after_roll && s.speed_before > self.v_flat;
        if !(s.pitch > alpha_max || rolling) {
            self.set_speed(x, self.v_flat);
            return rolled;
        }
        let mu = alpha_max.tan();
        let a = G0 * s.pitch.sin() - mu * G0 * s.pitch.cos();
        if s.pitch > alpha_max && !self.roll.supports(s, a, cfg.roll_evidence) {
            self.set_speed(x, self.v_flat);
            return rolled;
        }
        let v = s.speed_before + a * s.dt;
        self.set_speed(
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
            self.set_speed(x, self.v_flat);
            fl.speed_set = true;
            self.exit_peak = s.u0 != 0.0;
            self.exit_peak_z = cfg.exit_hold_z && s.uz != 0.0;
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
            self.set_speed(x, target);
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

    /// The turn's heading error (the seed's σ relative to the angle turned, not in its
    /// equations): the variance to add where a z-rate peak ends, else 0.
    fn turn_variance(&mut self, wz: f64, dt: f64) -> f64 {
        if wz != 0.0 {
            self.turn += wz * dt;
            return 0.0;
        }
        let var = if self.turn != 0.0 && self.cfg.sigma_turn_rel > 0.0 {
            (self.cfg.sigma_turn_rel * self.turn).powi(2)
        } else {
            0.0
        };
        self.turn = 0.0;
        var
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
