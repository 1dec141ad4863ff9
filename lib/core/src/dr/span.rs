//! The covariance's half of the prediction over a span of samples: the state moves a sample at
//! a time ([`super::Predictor`]), the covariance (5.52) once per span, with the product of its
//! samples' transitions (formed as they come), the input noise of its samples summed, and the
//! modifications' covariance (re-lay, model σ, turn, ZUPT) of its last sample. A span of one
//! sample is the per-sample propagation to the bit. (One transition for the whole span, at its
//! first state for its mean rates, is second-order off in a way that keeps its sign: over 11
//! minutes of dead reckoning it doubled the σ; docs/fuse.md, "Covariance in spans".)

use nalgebra::{SMatrix, Vector3};

use super::config::DrConfig;
use super::predictor::add_heading_variance;
use super::state::{apply_velocity_rows, level_state_cov, zero_velocity_cov};
use crate::motion::{self, Cov, State};

/// What one sample's state step leaves for the covariance.
#[derive(Debug, Clone, Copy)]
pub(super) struct SampleCov {
    /// the state before the step
    pub x_before: State,
    /// the rates and accelerations the step integrated
    pub w: Vector3<f64>,
    pub u: Vector3<f64>,
    pub dt: f64,
    /// their variances (5.53), (5.63)
    pub var_u: Vector3<f64>,
    pub var_w: Vector3<f64>,
    /// the sample is level (its attitude re-laid)
    pub level: bool,
    /// the state before its re-lay, where the re-lay carries its covariance
    pub relay_x: Option<State>,
    /// moving after the modifications (the lateral random walk applies)
    pub moving: bool,
    /// a model started or stopped setting the speed (its σ is added)
    pub phase_changed: bool,
    /// the heading variance of a turn that ended here, rad²
    pub turn_var: f64,
    /// at rest: the velocity zeroed
    pub zupt: bool,
    /// the first level sample after one that was not: its re-lay takes what the slope left in
    /// the velocity, which a later sample's re-lay would not stand for
    pub level_begins: bool,
}

impl SampleCov {
    /// A modification the covariance must take at this sample, so the span ends here.
    fn ends_span(&self) -> bool {
        self.zupt || self.phase_changed || self.turn_var > 0.0 || self.level_begins
    }
}

/// The samples since the covariance was last propagated.
#[derive(Debug, Clone, Default)]
pub(super) struct Span {
    /// the state before the first sample
    x0: State,
    n: usize,
    /// Σ Δt
    t: f64,
    /// Σ of the input variances
    var_u: Vector3<f64>,
    var_w: Vector3<f64>,
    /// Σ Δt of the moving samples
    moving_t: f64,
    /// the first sample's level flag
    level: bool,
    /// the last sample
    last: Option<SampleCov>,
    /// the product of the samples' transitions (5.22), the last one's leftmost
    phi: Cov,
}

/// A span's sums, taken out of it ([`Span::empty`]).
struct Sums {
    n: usize,
    t: f64,
    var_u: Vector3<f64>,
    var_w: Vector3<f64>,
    moving_t: f64,
}

impl Span {
    /// Take the span's sums and leave it empty (its first sample sets the rest again), in place:
    /// the span holds a transition and a sample (over a kilobyte), propagated every few samples.
    fn empty(&mut self) -> Sums {
        let sums = Sums {
            n: self.n,
            t: self.t,
            var_u: self.var_u,
            var_w: self.var_w,
            moving_t: self.moving_t,
        };
        self.n = 0;
        self.t = 0.0;
        self.var_u = Vector3::zeros();
        self.var_w = Vector3::zeros();
        self.moving_t = 0.0;
        sums
    }

    /// Samples in the span.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether a sample of this level flag starts a new span (the span's samples are all level
    /// or all not, so that the last one's re-lay stands for all).
    pub fn level_differs(&self, level: bool) -> bool {
        self.n > 0 && self.level != level
    }

    /// Add a sample; true when its modifications end the span.
    pub fn push(&mut self, s: SampleCov, full: bool) -> bool {
        if self.n == 0 {
            self.x0 = s.x_before;
            self.level = s.level;
            self.phi = motion::transition(&s.x_before, &s.w, &s.u, s.dt, full);
        } else if s.w == Vector3::zeros() && s.u == Vector3::zeros() {
            // no rate and no acceleration (outside the extraction's peaks, most samples): the
            // transition is the position's Δt·velocity and the identity, to rounding
            add_velocity_rows_to_position(&mut self.phi, s.dt);
        } else {
            let f = motion::transition(&s.x_before, &s.w, &s.u, s.dt, full);
            self.phi = motion::f_times(&f, &self.phi);
        }
        self.n += 1;
        self.t += s.dt;
        self.var_u += s.var_u;
        self.var_w += s.var_w;
        if s.moving {
            self.moving_t += s.dt;
        }
        self.last = Some(s);
        s.ends_span()
    }

    /// Propagate `q` over the span, which ends at state `x` (5.52), and empty it; its transition
    /// (the smoother's F) is written to `f`. The transition is the product of the samples'
    /// Jacobians of (5.22); the input noise the samples' variances summed at their mean Δt.
    /// Returns the re-lay's velocity rows of the last sample, if it was re-laid with its
    /// covariance (they are in `f`).
    pub fn propagate(
        &mut self,
        cfg: &DrConfig,
        x: &State,
        q: &mut Cov,
        f: &mut Cov,
    ) -> Option<SMatrix<f64, 3, 10>> {
        let last = self.last.take().expect("a span of at least one sample");
        let sp = self.empty();
        *f = self.phi;
        let dt_mean = sp.t / sp.n as f64;
        *q = motion::propagate_cov_with(q, f, &self.x0, dt_mean, &sp.var_u, &sp.var_w);
        let mut relay_rows = None;
        if let Some(xr) = &last.relay_x {
            // the velocity random walk of the earlier samples went through their re-lays
            if sp.n > 1 {
                add_velocity_walk(cfg, q, sp.t - last.dt);
            }
            let a = level_state_cov(xr, q);
            apply_velocity_rows(&a, f);
            relay_rows = Some(a);
        }
        let walk_t = if last.relay_x.is_some() {
            last.dt
        } else {
            sp.t
        };
        modification_noise(cfg, x, q, &last, sp.moving_t, walk_t);
        if last.zupt {
            zero_velocity_cov(q, cfg.sigma_zupt_mps);
        }
        relay_rows
    }
}

/// `p ← F p` for the transition without inputs: the position rows gain Δt times the velocity's.
fn add_velocity_rows_to_position(p: &mut Cov, dt: f64) {
    for i in 0..3 {
        for j in 0..10 {
            p[(i, j)] += dt * p[(3 + i, j)];
        }
    }
}

/// The velocity random walk over `t` s.
fn add_velocity_walk(cfg: &DrConfig, q: &mut Cov, t: f64) {
    if cfg.vel_random_walk > 0.0 {
        for i in 3..6 {
            q[(i, i)] += cfg.vel_random_walk.powi(2) * t;
        }
    }
}

/// The covariance of what the modifications do, at the span's end `x`: a speed set by a model
/// at the transitions, the heading error of a turn, the lateral random walk over the moving
/// time and the velocity random walk over `walk_t`.
fn modification_noise(
    cfg: &DrConfig,
    x: &State,
    q: &mut Cov,
    last: &SampleCov,
    moving_t: f64,
    walk_t: f64,
) {
    let r = crate::rotation::baseline_direction(&motion::quat(x));
    if last.phase_changed {
        let add = r * r.transpose() * cfg.sigma_speed_model_mps.powi(2);
        let mut blk = q.fixed_view_mut::<3, 3>(3, 3);
        blk += add;
    }
    if last.turn_var > 0.0 {
        add_heading_variance(x, q, last.turn_var);
    }
    if cfg.lateral_random_walk_mps > 0.0 && moving_t > 0.0 {
        let n = Vector3::new(-r[1], r[0], 0.0);
        let n = n / n.norm().max(1e-12);
        let add = n * n.transpose() * (cfg.lateral_random_walk_mps.powi(2) * moving_t);
        let mut blk = q.fixed_view_mut::<3, 3>(0, 0);
        blk += add;
    }
    add_velocity_walk(cfg, q, walk_t);
}

#[cfg(test)]
mod tests {
    use super::super::{initial_cov, DrConfig, Predictor, SignalRow};
    use crate::motion::{Cov, State};
    use crate::rotation::quat_from_euler;

    /// A level platform at 1 m/s turning at `wz` rad/s, accelerating a little, or at rest.
    fn row(wz: f64, rest: bool) -> SignalRow {
        SignalRow {
            dt: 0.005,
            w: [0.0, 0.0, wz],
            var_w: [1e-4; 3],
            wz_smooth: wz,
            u: [if rest { 0.0 } else { 0.05 }, 0.0, 0.0],
            var_u: [1e-2; 3],
            axy_smooth: [0.05, 0.0],
            pitch: 0.0,
            level: true,
            acc_raw_var: [if rest { 0.0 } else { 1.0 }; 3],
        }
    }

    fn start(speed: f64) -> (State, Cov) {
        let mut x = State::zeros();
        x[3] = speed;
        x.fixed_rows_mut::<4>(6)
            .copy_from(&quat_from_euler(0.0, 0.0, 0.4));
        x[3] = speed * 0.4f64.cos();
        x[4] = speed * 0.4f64.sin();
        (x, initial_cov(&DrConfig::default()))
    }

    /// The same rows once sample by sample and once in spans of `max` (closed every `max`):
    /// the states and both covariances at the end.
    fn both(rows: &[SignalRow], speed: f64, max: usize) -> ([State; 2], [Cov; 2]) {
        let cfg = DrConfig::default();
        let (mut xa, mut qa) = start(speed);
        let (mut xb, mut qb) = (xa, qa);
        let (mut pa, mut pb) = (Predictor::new(&cfg, speed), Predictor::new(&cfg, speed));
        for (k, s) in rows.iter().enumerate() {
            pa.step_with_transition(s, &mut xa, &mut qa);
            let close = k + 1 == rows.len();
            pb.step_spanned(s, &mut xb, &mut qb, close, max);
        }
        ([xa, xb], [qa, qb])
    }

    fn rel_diff(a: &Cov, b: &Cov) -> f64 {
        (a - b).norm() / a.norm()
    }

    #[test]
    fn spans_move_the_state_as_samples_do_and_the_covariance_nearly_so() {
        // 2 s straight, 2 s of a turn at 0.3 rad/s, 1 s straight: spans of 10 samples
        let rows: Vec<SignalRow> = (0..1000)
            .map(|k| row(if (400..800).contains(&k) { 0.3 } else { 0.0 }, false))
            .collect();
        let ([xa, xb], [qa, qb]) = both(&rows, 1.0, 10);
        assert_eq!(xa, xb, "the state does not depend on the spans");
        let d = rel_diff(&qa, &qb);
        // the noise a span injects reaches the position only at its end: 0.6 % less position
        // variance after 5 s here (measured), the Frobenius norm's difference bounded at 1 %
        assert!(d < 1e-2, "spans of 10: relative difference {d:e}");
        // the position block, what the track's σ and the updates read most
        let (pa, pb) = (qa.fixed_view::<3, 3>(0, 0), qb.fixed_view::<3, 3>(0, 0));
        let dp = (pa - pb).norm() / pa.norm();
        assert!(dp < 1e-2, "position block: relative difference {dp:e}");
        // and it is the span's length that makes the difference: spans of 2 are closer
        let ([_, _], [qa2, qb2]) = both(&rows, 1.0, 2);
        assert!(rel_diff(&qa2, &qb2) < d, "spans of 2 against spans of 10");
    }

    #[test]
    fn spans_keep_a_long_dead_reckoning_s_covariance() {
        // two minutes off the level with rates and accelerations that change within every span
        // (no update to reset the covariance): each span's error, had it a sign, would compound
        let rows: Vec<SignalRow> = (0..24_000)
            .map(|k| {
                let t = k as f64 * 0.005;
                let mut r = row(0.25 * (t * 1.3).sin(), false);
                r.w[1] = 0.4 * (t * 2.1).cos();
                r.u = [
                    0.3 * (t * 0.7).sin(),
                    0.1 * (t * 1.9).cos(),
                    0.2 * (t * 3.1).sin(),
                ];
                r.level = false;
                r
            })
            .collect();
        let ([xa, xb], [qa, qb]) = both(&rows, 1.0, 10);
        assert_eq!(xa, xb);
        let (pa, pb) = (qa.fixed_view::<3, 3>(0, 0), qb.fixed_view::<3, 3>(0, 0));
        let dp = (pa - pb).norm() / pa.norm();
        assert!(
            dp < 5e-3,
            "position block after 2 min: relative difference {dp:e}"
        );
        let d = rel_diff(&qa, &qb);
        assert!(d < 5e-3, "relative difference {d:e}");
    }

    #[test]
    fn the_covariance_stays_exactly_symmetric_through_turns_and_re_lays() {
        // the smoother's nodes keep only the upper triangles (store::Node10)
        let rows: Vec<SignalRow> = (0..600)
            .map(|k| row(if (200..400).contains(&k) { 0.3 } else { 0.0 }, false))
            .collect();
        for max in [1, 10] {
            let ([_, _], [qa, qb]) = both(&rows, 1.0, max);
            for q in [qa, qb] {
                let bits = |i: usize, j: usize| q[(i, j)].to_bits();
                assert!(
                    (0..10).all(|i| (0..i).all(|j| bits(i, j) == bits(j, i))),
                    "spans of {max}: {q:e}"
                );
            }
        }
    }

    #[test]
    fn the_first_level_sample_after_a_slope_takes_its_re_lay_at_once() {
        // 1 s off the level with a vertical acceleration (the velocity tilts), then 1 s level:
        // the first re-lay takes the tilt out of the velocity and its covariance
        let rows: Vec<SignalRow> = (0..400)
            .map(|k| {
                let mut r = row(0.0, false);
                if k < 200 {
                    r.level = false;
                    r.u[2] = 0.5;
                }
                r
            })
            .collect();
        let ([xa, xb], [qa, qb]) = both(&rows, 1.0, 10);
        assert_eq!(xa, xb);
        let d = rel_diff(&qa, &qb);
        assert!(d < 1e-2, "relative difference {d:e}");
    }

    #[test]
    fn at_rest_every_sample_ends_its_span_so_spans_change_nothing() {
        let rows: Vec<SignalRow> = (0..300).map(|_| row(0.0, true)).collect();
        let ([xa, xb], [qa, qb]) = both(&rows, 0.0, 10);
        assert_eq!(xa, xb);
        assert_eq!(qa, qb, "a ZUPT takes its covariance at once");
    }
}
