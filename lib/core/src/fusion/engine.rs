//! The filter loop: the dead-reckoning prediction at every IMU sample, the updates of the events
//! up to it, the smoother's nodes (in a [`Store`]), and the RTS pass over them
//! ([`crate::kalman::rts_pop`]).

use nalgebra::{DMatrix, DVector};
use std::borrow::Cow;

use super::config::{FilterKind, FuseConfig};
use super::events::{Event, EventKind, Geometry};
use super::integrity::{Checkpoint, Checkpoints, Lengths, LockState, LostLock, Monitor};
use super::model::Obs;
use super::rows::rows_of;
use super::track::{Diag, FusedTrack, TrackRow};
use super::update::{fill_diag, hypotheses, innovation_tests, UpdateCtx};
use super::variants::{dm, dv, student_scale, to_cov, to_state, AkfWindow, BiasState};
use crate::dr::{add_heading_variance, Predictor, SignalRows, Start};
use crate::kalman::{rts_pop, Model, RtsNode};
use crate::motion::{self, Cov, State};
use crate::rotation::quat_normalize;
use crate::store::{Node10, Store};

/// What the run is given (the processed signals come apart, as [`SignalRows`]).
pub struct Inputs<'a> {
    /// the IMU's sample times, s
    pub t: &'a [f64],
    /// their median interval ([`crate::dr::median_dt`] of `t`), s: the smoother's nodes and the
    /// covariance's spans are counted in it (a caller that has it selects it once)
    pub dt: f64,
    /// the start pose
    pub start: &'a Start,
    /// the configuration
    pub cfg: &'a FuseConfig,
    /// sensors, levers, coils
    pub geo: &'a Geometry,
    /// the observation epochs, in time order
    pub events: &'a [Event],
    /// also the smoother
    pub smooth: bool,
}

/// The filter's state between samples.
struct Engine<'a, 's, S: Store<Node10>, R: Store<TrackRow>> {
    inp: &'a Inputs<'a>,
    /// the processed signals, a sample at a time
    sig: &'s mut (dyn SignalRows + Send),
    x: State,
    p: Cov,
    pred: Predictor,
    bias: Option<BiasState>,
    akf: AkfWindow,
    /// the smoother's nodes
    nodes: &'s mut S,
    /// the transition since the last node; `None` for the identity (no span since then), so
    /// that a node's first span is taken as it is instead of multiplied into the identity
    f_acc: Option<Cov>,
    out: FusedTrack<R>,
    /// runs of rejected updates
    monitor: Monitor,
    /// states to go back to after a lost lock
    checkpoints: Checkpoints,
    /// the last re-run's start: a later loss goes back to a later state only
    last_rerun_t: f64,
}

/// The non-holonomic constraint as events every `obs.nhc_interval_s`, merged in time order
/// (after a real event at the same time).
fn with_nhc<'e>(events: &'e [Event], t: &[f64], cfg: &FuseConfig) -> Cow<'e, [Event]> {
    let dt = cfg.obs.nhc_interval_s;
    if !(cfg.obs.sigma_nhc_mps > 0.0 && dt > 0.0) {
        return Cow::Borrowed(events);
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let n = ((t1 - t0) / dt).floor() as usize;
    let mut merged = Vec::with_capacity(events.len() + n + 1);
    let mut it = events.iter().peekable();
    for i in 1..=n {
        let tn = t0 + i as f64 * dt;
        while let Some(e) = it.next_if(|e| e.t() <= tn) {
            merged.push(e.clone());
        }
        merged.push(Event::Nhc { t: tn });
    }
    merged.extend(it.cloned());
    Cow::Owned(merged)
}

/// A transition whose velocity rows are zero (the smoother's span at rest: a ZUPT).
fn without_velocity_rows(mut f: Cov) -> Cov {
    f.fixed_rows_mut::<3>(3).fill(0.0);
    f
}

impl<'a, 's, S: Store<Node10>, R: Store<TrackRow>> Engine<'a, 's, S, R> {
    fn new(
        inp: &'a Inputs<'a>,
        sig: &'s mut (dyn SignalRows + Send),
        nodes: &'s mut S,
        rows: R,
    ) -> Self {
        nodes.truncate(0);
        let (cfg, start) = (inp.cfg, inp.start);
        let mut x = State::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&start.pos);
        x.fixed_rows_mut::<3>(3).copy_from(&start.vel);
        x.fixed_rows_mut::<4>(6)
            .copy_from(&quat_normalize(&start.q));
        Engine {
            inp,
            sig,
            x,
            p: crate::dr::initial_cov(&cfg.dr),
            pred: Predictor::new(&cfg.dr, start.vel.norm()),
            bias: cfg.filter.gyro_z_bias.then(|| BiasState::new(&cfg.filter)),
            akf: AkfWindow::new(),
            nodes,
            f_acc: None,
            out: FusedTrack::with_rows(rows),
            monitor: Monitor::default(),
            checkpoints: Checkpoints::default(),
            last_rerun_t: f64::NEG_INFINITY,
        }
    }

    /// The prediction to sample k; its covariance too where `close` asks for it or its span
    /// is full (a ZUPT zeroes the smoother's velocity rows of the transition).
    fn predict(&mut self, k: usize, close: bool, span_max: usize) {
        self.pred.gyro_z_bias = self.bias.as_ref().map(|b| b.bz);
        let s = self.sig.row(k);
        let st = self
            .pred
            .step_spanned(&s, &mut self.x, &mut self.p, close, span_max);
        if !st.moved {
            return;
        }
        if let Some(b) = &mut self.bias {
            let g = self.pred.last_bias_jacobian;
            b.propagate(&mut self.p, self.pred.transition(), st.flags.zupt, &g, s.dt);
        }
        if self.inp.smooth {
            // at rest the transition's velocity rows are zeroed in a copy; moving, it is read
            // where it lies (an 800-byte copy less per sample)
            let at_rest;
            let f = match motion::vel(&self.x).norm() == 0.0 {
                true => {
                    at_rest = without_velocity_rows(*self.pred.transition());
                    &at_rest
                }
                false => self.pred.transition(),
            };
            // a speed set by a model (Flags::speed_set) is left in F: projecting the
            // along-track rows out made the smoothed IMU/MILPS tracks worse on t2 and t1r
            self.f_acc = Some(match &self.f_acc {
                Some(acc) => motion::f_times(f, acc),
                None => *f,
            });
        }
    }

    /// The prior of an update: ten states, or eleven with the gyro z bias.
    fn joined(&self) -> (DVector<f64>, DMatrix<f64>) {
        match &self.bias {
            Some(b) => b.join(&self.x, &self.p),
            None => (dv(&self.x), dm(&self.p)),
        }
    }

    /// One event's update at sample k; `pp` is the node's prior covariance (with the smoother),
    /// widened by the failure hypothesis' weight. Returns whether the state changed.
    fn update(&mut self, e: &Event, k: usize, pp: Option<&mut Cov>) -> bool {
        let (cfg, geo) = (self.inp.cfg, self.inp.geo);
        let er = rows_of(e, &self.x, cfg, geo);
        let mut d = Diag::empty(e.t(), e.kind(), er.rows.len());
        if er.rows.is_empty() {
            self.out.diag.push(d);
            return false;
        }
        let (xd, pd) = self.joined();
        let lag = self.inp.t[k] - e.t();
        let slot = match e {
            Event::Milps { slot: Some(w), .. } if cfg.obs.milps_slot_model => Some(&w[..]),
            _ => None,
        };
        let full = Obs {
            rows: er.rows.clone(),
            geo,
            lag,
            slot,
        };
        let v0 = full.residual(&DVector::from_vec(er.l.clone()), &xd);
        let kind = e.kind();
        let akf_ll = cfg.filter.kind == FilterKind::AkfLl && kind == EventKind::Milps;
        let ctx = UpdateCtx {
            cfg,
            geo,
            rows: &er.rows,
            l: &er.l,
            var: &er.var,
            v0: &v0,
            kind,
            lag,
            scale_ll: if akf_ll { self.akf.lambda } else { 1.0 },
            akf_lambda: self.akf.lambda,
            prior_pos: motion::pos(&self.x),
            with_loglik: cfg.filter.failure_prob > 0.0,
            slot,
        };
        let (keep, n_innov) = innovation_tests(&ctx, &xd);
        d.n_innov_rejected = n_innov;
        let merged = hypotheses(&ctx, &xd, &pd, &keep);
        d.p_failure = merged.w_failure;
        if let (Some(pp), true) = (pp, merged.w_failure > 0.0) {
            // for the smoother the failure hypothesis is process noise w·J at this sample:
            // without it the backward pass reads the jump as a consistent drift and spreads
            // it over the span before
            for (i, var) in cfg.filter.failure_widening() {
                pp[(i, i)] += merged.w_failure * var;
            }
        }
        d.n_chi2_rejected = merged.attempt.n_chi2_rejected;
        let Some((xu, pu)) = merged.post else {
            d.rejected = true;
            self.out.diag.push(d);
            return false;
        };
        fill_diag(&mut d, &merged.attempt);
        let adaptive = matches!(cfg.filter.kind, FilterKind::AkfLl | FilterKind::AkfXx);
        if let (Some(u), true) = (&merged.attempt.u, kind == EventKind::Milps && adaptive) {
            if u.innov.len() == 3 || cfg.obs.milps_orientation_free {
                self.akf
                    .observe(&cfg.filter, &u.innov, &merged.attempt.q_vv_model);
            }
        }
        self.absorb(&xu, &pu, kind, &mut d);
        self.out.diag.push(d);
        true
    }

    /// Take the posterior: renormalise the quaternion, apply the Student-t scale.
    fn absorb(&mut self, xu: &DVector<f64>, pu: &DMatrix<f64>, kind: EventKind, d: &mut Diag) {
        let cfg = self.inp.cfg;
        (self.x, self.p) = match &mut self.bias {
            Some(b) => b.split(xu, pu),
            None => (to_state(xu), to_cov(pu)),
        };
        let qn = quat_normalize(&motion::quat(&self.x));
        self.x.fixed_rows_mut::<4>(6).copy_from(&qn);
        let nu = cfg.filter.student_nu;
        let scaled = match kind {
            EventKind::Uwb => true,
            EventKind::Milps => cfg.filter.student_milps,
            _ => false,
        };
        if nu > 0.0 && scaled && d.dof > 0 && d.nis.is_finite() {
            let cross = self.bias.as_mut().map(|b| &mut b.cxb);
            d.t_scale = student_scale(&mut self.p, cross, nu, d.nis, d.dof);
        }
    }

    /// The filtered state at sample k, and (with the smoother) a node where one is due, with
    /// the sample's prior `(xp, pp)` (kept where a node may be due).
    fn record(&mut self, k: usize, prior: Option<(State, Cov)>, node: bool) {
        if let (Some((xp, pp)), true) = (prior, node) {
            let f = self.f_acc.take().unwrap_or_else(Cov::identity);
            self.nodes.push(RtsNode {
                xf: self.x,
                pf: self.p,
                xp,
                pp,
                f,
            });
            self.out.smooth_t.push(self.inp.t[k]);
        }
        let p = &self.p;
        self.out.rows.push(TrackRow {
            t: self.inp.t[k],
            x: self.x,
            sd: [p[(0, 0)].sqrt(), p[(1, 1)].sqrt(), p[(2, 2)].sqrt()],
        });
    }

    /// After an update: mark it when it belongs to a re-run, and watch for a lost lock. On a
    /// loss, the checkpoint to run on from (`None`: none kept, the prior is widened here).
    fn watch(&mut self) -> Option<Checkpoint> {
        let cfg = &self.inp.cfg.integrity;
        let d = self.out.diag.last_mut()?;
        if d.t <= self.monitor.relock_until(d.kind) {
            d.lock = LockState::Relock;
        }
        let loss = self.monitor.observe(cfg, d)?;
        let (kind, detected_t) = (d.kind, d.t);
        let cp = self
            .checkpoints
            .before(loss.first_rejected_t, self.last_rerun_t);
        self.monitor.restart(kind, detected_t);
        self.out.lost_locks.push(LostLock {
            kind,
            first_rejected_t: loss.first_rejected_t,
            detected_t,
            rejected: loss.rejected,
            window: cfg.window,
            rerun_from_t: cp.as_ref().map(|c| c.t),
        });
        match cp {
            Some(c) => {
                self.last_rerun_t = c.t;
                self.monitor.forget_after(c.t);
                Some(c)
            }
            None => {
                self.widen();
                None
            }
        }
    }

    /// The whole state after sample k, the next event being `ev`.
    fn checkpoint(&mut self, k: usize, ev: usize) {
        self.checkpoints.push(Checkpoint {
            t: self.inp.t[k],
            k,
            ev,
            x: self.x,
            p: self.p,
            pred: self.pred.clone(),
            bias: self.bias.clone(),
            akf: self.akf.clone(),
            f_acc: self.f_acc,
            lengths: Lengths {
                track: self.out.rows.len(),
                diag: self.out.diag.len(),
                nodes: self.nodes.len(),
            },
        });
    }

    /// Keep only the checkpoints a later loss can go back to: it names a rejection still in
    /// the monitor's windows or one of the events from `next_event_t` on.
    fn prune_checkpoints(&mut self, next_event_t: f64) {
        let t = self
            .monitor
            .oldest_t()
            .map_or(next_event_t, |t| t.min(next_event_t));
        self.checkpoints.prune_before(t);
    }

    /// Go back to a checkpoint, its prior widened; returns its sample and next event.
    fn restore(&mut self, c: Checkpoint) -> (usize, usize) {
        (self.x, self.p, self.pred, self.bias, self.akf, self.f_acc) =
            (c.x, c.p, c.pred, c.bias, c.akf, c.f_acc);
        let n = c.lengths;
        self.out.rows.truncate(n.track);
        self.out.diag.truncate(n.diag);
        self.nodes.truncate(n.nodes);
        self.out.smooth_t.truncate(n.nodes);
        self.widen();
        (c.k, c.ev)
    }

    /// The gyro bias estimate and its σ at the run's end, into the track.
    fn keep_bias(&mut self) {
        if let Some(b) = &self.bias {
            self.out.gyro_z_bias = Some((b.bz, b.pbb.sqrt()));
        }
    }

    /// The re-run's prior: the horizontal position, velocity and heading widened, and the AKF's
    /// window emptied (λ = 1): it holds the innovations of the lost stretch.
    fn widen(&mut self) {
        self.akf = AkfWindow::new();
        let cfg = &self.inp.cfg.integrity;
        let (p, v) = (cfg.sigma_pos_m.powi(2), cfg.sigma_vel_mps.powi(2));
        for (i, var) in [(0, p), (1, p), (3, v), (4, v)] {
            self.p[(i, i)] += var;
        }
        add_heading_variance(&self.x, &mut self.p, cfg.sigma_yaw_deg.to_radians().powi(2));
    }
}

/// What the RTS pass leaves: the smoothed states and σ of x, y, z per node, and how many nodes
/// could not be solved.
struct Smoothed {
    x: Vec<State>,
    sd: Vec<[f64; 3]>,
    failures: usize,
}

impl Smoothed {
    fn into_track<R>(self, out: &mut FusedTrack<R>) {
        out.smooth_x = self.x;
        out.smooth_sd = self.sd;
        out.smoother_failures = self.failures;
    }
}

/// The RTS pass over the nodes (emptied).
fn smooth_nodes<S: Store<Node10>>(nodes: &mut S) -> Smoothed {
    // the smoothed covariances are seen once, back to front: only their σ is kept
    let mut sd = vec![[0.0; 3]; nodes.len()];
    let (x, failed) = rts_pop(
        nodes,
        |x| {
            let qn = quat_normalize(&motion::quat(x));
            x.fixed_rows_mut::<4>(6).copy_from(&qn);
        },
        |k, p: &Cov| sd[k] = [0, 1, 2].map(|i| p[(i, i)].max(0.0).sqrt()),
    );
    Smoothed {
        x,
        sd,
        failures: failed.len(),
    }
}

/// Run the filter over the processed IMU signals `sig` (a row per sample of `inp.t`) and the
/// time-sorted events; with `smooth`, also the RTS smoother over the nodes (the track and the
/// nodes kept in memory). `progress` is called with the sample index.
pub fn run(
    inp: &Inputs,
    mut sig: impl SignalRows + Send,
    progress: impl FnMut(usize),
) -> FusedTrack {
    run_with(inp, &mut sig, &mut Vec::new(), Vec::new(), progress)
}

/// [`run`] with the smoother's nodes kept in `nodes` (emptied first, and again by the smoother)
/// and the filtered track in `rows` (emptied first). A store that could not give back every
/// node leaves fewer smoothed states than node times: the caller asks it why.
pub fn run_with<R: Store<TrackRow>>(
    inp: &Inputs,
    sig: &mut (dyn SignalRows + Send),
    nodes: &mut impl Store<Node10>,
    rows: R,
    mut progress: impl FnMut(usize),
) -> FusedTrack<R> {
    if inp.t.is_empty() {
        return FusedTrack::with_rows(rows);
    }
    let mut run = Run::new(inp, sig, nodes, rows);
    run.advance(inp.t.len(), &mut |_| false, &mut progress);
    run.finish()
}

/// [`run_with`], and `beside` on the filtered rows and the diagnostics while the smoother's
/// backward pass runs on this thread (they touch different stores: the results are those of the
/// two in turn; `fuse` writes the filtered track beside the pass).
pub fn run_with_beside<R: Store<TrackRow> + Send, T: Send>(
    inp: &Inputs,
    sig: &mut (dyn SignalRows + Send),
    nodes: &mut impl Store<Node10>,
    rows: R,
    mut progress: impl FnMut(usize),
    beside: impl FnOnce(&mut R, &[Diag]) -> T + Send,
) -> (FusedTrack<R>, T) {
    if inp.t.is_empty() {
        let mut out = FusedTrack::with_rows(rows);
        let got = beside(&mut out.rows, &out.diag);
        return (out, got);
    }
    let mut run = Run::new(inp, sig, nodes, rows);
    run.advance(inp.t.len(), &mut |_| false, &mut progress);
    run.finish_beside(beside)
}

/// A run taken a stretch of samples at a time ([`Run::advance`]) and then finished: the start
/// search ([`crate::start`]) stops a candidate heading once its misfit is past another's.
pub struct Run<'a, 's, S: Store<Node10>, R: Store<TrackRow>> {
    engine: Engine<'a, 's, S, R>,
    /// the events with the non-holonomic constraint's
    events: Cow<'a, [Event]>,
    /// the next event
    ev: usize,
    /// the next sample
    k: usize,
    /// samples between the smoother's nodes
    node_every: usize,
    /// samples in a span of the covariance's propagation at most (1 with the bias state)
    span_max: usize,
}

impl<'a, 's, S: Store<Node10>, R: Store<TrackRow>> Run<'a, 's, S, R> {
    /// A run over `inp` (at least one sample) and the signals `sig` (a row per sample), its
    /// smoother's nodes in `nodes` (emptied first) and its filtered track in `rows`.
    pub fn new(
        inp: &'a Inputs<'a>,
        sig: &'s mut (dyn SignalRows + Send),
        nodes: &'s mut S,
        rows: R,
    ) -> Self {
        let t = inp.t;
        assert!(!t.is_empty(), "fusion::Run: no sample");
        assert!(
            inp.events.is_sorted_by_key(|e| e.t()),
            "fusion::run_with: the events are not in time order"
        );
        assert_eq!(sig.len(), t.len(), "a signal row per sample");
        let cfg = inp.cfg;
        let events = with_nhc(inp.events, t, cfg);
        let ev = events.iter().take_while(|e| e.t() < t[0]).count();
        let dt = inp.dt.max(1e-9);
        let node_every = crate::dr::samples_in(cfg.smoother.node_interval_s, dt);
        let span_max = match cfg.filter.gyro_z_bias {
            true => 1,
            false => crate::dr::samples_in(cfg.filter.cov_span_s, dt),
        };
        Run {
            engine: Engine::new(inp, sig, nodes, rows),
            events,
            ev,
            k: 0,
            node_every,
            span_max,
        }
    }

    /// The next sample to take (the number of samples taken).
    pub fn next_sample(&self) -> usize {
        self.k
    }

    /// Take the samples before `k_end` (at most all), asking `stop` after each update with its
    /// diagnostics: true stops the run there, for good (the sample's other updates are not
    /// taken). Returns whether `stop` stopped it. `progress` is called with the sample index.
    pub fn advance(
        &mut self,
        k_end: usize,
        stop: &mut dyn FnMut(&Diag) -> bool,
        progress: &mut dyn FnMut(usize),
    ) -> bool {
        let inp = self.engine.inp;
        let (t, events) = (inp.t, &self.events[..]);
        let m = k_end.min(t.len());
        let (engine, ev, k) = (&mut self.engine, &mut self.ev, &mut self.k);
        while *k < m {
            let due = |ev: usize| ev < events.len() && events[ev].t() <= t[*k];
            let node_due = *k % self.node_every == 0 || *k + 1 == t.len();
            if *k > 0 {
                // an update and a node need the covariance at this sample
                engine.predict(*k, node_due || due(*ev), self.span_max);
            }
            // the prior of a node (one is due, or an update may make one): only the smoother's
            let mut prior = match inp.smooth && (node_due || due(*ev)) {
                true => Some((engine.x, engine.p)),
                false => None,
            };
            let (mut updated, mut anchored) = (false, false);
            let mut rerun = None;
            while due(*ev) {
                let changed = engine.update(&events[*ev], *k, prior.as_mut().map(|p| &mut p.1));
                updated |= changed;
                anchored |=
                    changed && matches!(events[*ev].kind(), EventKind::Uwb | EventKind::Milps);
                *ev += 1;
                rerun = engine.watch();
                if engine.out.diag.last().is_some_and(&mut *stop) {
                    return true;
                }
                if rerun.is_some() {
                    break;
                }
            }
            if let Some(cp) = rerun {
                (*k, *ev) = engine.restore(cp);
                *k += 1;
                continue;
            }
            engine.record(*k, prior, node_due || updated);
            if anchored {
                engine.checkpoint(*k, *ev);
                engine.prune_checkpoints(events.get(*ev).map_or(f64::INFINITY, |e| e.t()));
            }
            if *k % 8192 == 0 {
                // a re-run goes back to a kept checkpoint at the earliest
                let oldest = engine.checkpoints.oldest_sample().unwrap_or(*k);
                engine.sig.forget_before(oldest);
                let settled = engine.checkpoints.oldest_track_len();
                let rows = &mut engine.out.rows;
                rows.settle(settled.unwrap_or(rows.len()));
                progress(*k);
            }
            *k += 1;
        }
        false
    }

    /// The run's track after its last sample: the gyro bias, and with the smoother its pass.
    pub fn finish(mut self) -> FusedTrack<R> {
        let engine = &mut self.engine;
        engine.keep_bias();
        if engine.inp.smooth && !engine.nodes.is_empty() {
            smooth_nodes(&mut *engine.nodes).into_track(&mut engine.out);
        }
        self.engine.out
    }

    /// [`Run::finish`], with `beside` run on the filtered rows and the diagnostics on a thread
    /// of its own while the smoother's pass runs here.
    pub fn finish_beside<T: Send>(
        mut self,
        beside: impl FnOnce(&mut R, &[Diag]) -> T + Send,
    ) -> (FusedTrack<R>, T)
    where
        R: Send,
    {
        let engine = &mut self.engine;
        engine.keep_bias();
        let smooth = engine.inp.smooth && !engine.nodes.is_empty();
        let (out, nodes) = (&mut engine.out, &mut *engine.nodes);
        let (rows, diag) = (&mut out.rows, &out.diag);
        let (smoothed, got) = match smooth {
            false => (None, beside(rows, diag)),
            true => std::thread::scope(|s| {
                let other = s.spawn(move || beside(rows, diag));
                let smoothed = smooth_nodes(nodes);
                let got = other
                    .join()
                    .unwrap_or_else(|e| std::panic::resume_unwind(e));
                (Some(smoothed), got)
            }),
        };
        if let Some(sm) = smoothed {
            sm.into_track(out);
        }
        (self.engine.out, got)
    }
}
