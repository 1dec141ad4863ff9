//! Lost lock: runs of rejected updates of one kind, the checkpoints the filter can go back to,
//! and what a relock leaves in the diagnostics ([`super::config::IntegrityConfig`]).

use std::collections::VecDeque;

use super::config::IntegrityConfig;
use super::events::EventKind;
use super::track::Diag;
use super::variants::{AkfWindow, BiasState};
use crate::dr::Predictor;
use crate::motion::{Cov, State};

/// Where an update stands with the lock (the diagnostics' `lock` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LockState {
    /// the filter ran on as it was
    #[default]
    Held,
    /// an update of a re-run after a lost lock of its kind, up to the time the loss was found
    Relock,
}

impl LockState {
    /// The name in the diagnostics table.
    pub fn name(self) -> &'static str {
        match self {
            LockState::Held => "held",
            LockState::Relock => "relock",
        }
    }
}

/// One lost lock and its recovery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LostLock {
    /// the kind whose updates were rejected
    pub kind: EventKind,
    /// the first rejected update of the run, s
    pub first_rejected_t: f64,
    /// when the run was long enough to call the lock lost, s
    pub detected_t: f64,
    /// rejected updates in the window then
    pub rejected: usize,
    /// the window's length, updates
    pub window: usize,
    /// the time the filter went back to (its state there widened), s; `None`: no earlier state
    /// was kept, the prior was widened where the loss was found
    pub rerun_from_t: Option<f64>,
}

/// Whether a finished update counts as rejected for the lock.
pub(super) fn is_rejection(d: &Diag) -> bool {
    match d.kind {
        EventKind::Milps => d.rejected,
        EventKind::Uwb => d.rejected || 2 * (d.n_innov_rejected + d.n_chi2_rejected) > d.n_obs,
        _ => false,
    }
}

/// The kinds watched, and their index in [`Monitor`]'s windows.
fn slot(kind: EventKind) -> Option<usize> {
    match kind {
        EventKind::Uwb => Some(0),
        EventKind::Milps => Some(1),
        _ => None,
    }
}

/// The last `window` outcomes (time, rejected) of each watched kind.
#[derive(Debug, Clone)]
pub(super) struct Monitor {
    recent: [VecDeque<(f64, bool)>; 2],
    /// a kind re-run after a loss is not watched again before this time
    quiet_until: [f64; 2],
}

impl Default for Monitor {
    fn default() -> Self {
        Monitor {
            recent: Default::default(),
            quiet_until: [f64::NEG_INFINITY; 2],
        }
    }
}

/// A run of rejections long enough to call the lock lost.
pub(super) struct Loss {
    pub first_rejected_t: f64,
    pub rejected: usize,
}

impl Monitor {
    /// Take one finished update; a loss when the window now holds `max_rejected` rejections.
    pub(super) fn observe(&mut self, cfg: &IntegrityConfig, d: &Diag) -> Option<Loss> {
        let i = slot(d.kind)?;
        if cfg.max_rejected == 0 || d.t <= self.quiet_until[i] {
            return None;
        }
        let w = &mut self.recent[i];
        w.push_back((d.t, is_rejection(d)));
        if w.len() > cfg.window {
            w.pop_front();
        }
        let rejected = w.iter().filter(|(_, r)| *r).count();
        if rejected < cfg.max_rejected {
            return None;
        }
        let first_rejected_t = w.iter().find(|(_, r)| *r).map(|(t, _)| *t)?;
        Some(Loss {
            first_rejected_t,
            rejected,
        })
    }

    /// Forget a kind's window and leave it unwatched up to `until`.
    pub(super) fn restart(&mut self, kind: EventKind, until: f64) {
        if let Some(i) = slot(kind) {
            self.recent[i].clear();
            self.quiet_until[i] = until;
        }
    }

    /// Forget the outcomes after `t` (the filter went back to it).
    pub(super) fn forget_after(&mut self, t: f64) {
        for w in &mut self.recent {
            while w.back().is_some_and(|(tw, _)| *tw > t) {
                w.pop_back();
            }
        }
    }

    /// The oldest outcome still in a window: a loss found later names no earlier rejection
    /// (`None`: the windows are empty).
    pub(super) fn oldest_t(&self) -> Option<f64> {
        self.recent
            .iter()
            .filter_map(|w| w.front().map(|(t, _)| *t))
            .reduce(f64::min)
    }

    /// Up to when a kind's updates belong to a re-run.
    pub(super) fn relock_until(&self, kind: EventKind) -> f64 {
        slot(kind).map_or(f64::NEG_INFINITY, |i| self.quiet_until[i])
    }
}

/// How long each of the engine's output lists was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Lengths {
    pub track: usize,
    pub diag: usize,
    pub nodes: usize,
}

/// The filter's whole state after one sample, to go back to.
#[derive(Debug, Clone)]
pub(super) struct Checkpoint {
    /// the sample's time, s
    pub t: f64,
    /// the sample
    pub k: usize,
    /// the next event
    pub ev: usize,
    pub x: State,
    pub p: Cov,
    pub pred: Predictor,
    pub bias: Option<BiasState>,
    pub akf: AkfWindow,
    pub f_acc: Option<Cov>,
    pub lengths: Lengths,
}

/// The checkpoints kept: the last few hundred samples with an accepted UWB or MILPS update.
#[derive(Debug, Clone, Default)]
pub(super) struct Checkpoints {
    kept: VecDeque<Checkpoint>,
}

/// At most this many checkpoints are kept (minutes of MILPS cycles, tens of seconds of UWB).
const KEPT: usize = 512;

impl Checkpoints {
    pub(super) fn push(&mut self, c: Checkpoint) {
        self.kept.push_back(c);
        if self.kept.len() > KEPT {
            self.kept.pop_front();
        }
    }

    /// Let go of the checkpoints that no loss naming a rejection at `t` or later goes back
    /// to: all but the latest before `t` and the ones after it.
    pub(super) fn prune_before(&mut self, t: f64) {
        while self.kept.get(1).is_some_and(|c| c.t < t) {
            self.kept.pop_front();
        }
    }

    /// The sample of the oldest checkpoint kept: no re-run goes back further.
    pub(super) fn oldest_sample(&self) -> Option<usize> {
        self.kept.front().map(|c| c.k)
    }

    /// The track's length at the oldest checkpoint kept: no re-run cuts the track shorter.
    pub(super) fn oldest_track_len(&self) -> Option<usize> {
        self.kept.front().map(|c| c.lengths.track)
    }

    /// The latest checkpoint before `t` that is later than `after`; the later ones are dropped.
    pub(super) fn before(&mut self, t: f64, after: f64) -> Option<Checkpoint> {
        while self.kept.back().is_some_and(|c| c.t >= t) {
            self.kept.pop_back();
        }
        self.kept.back().filter(|c| c.t > after).cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(t: f64, kind: EventKind, rejected: bool) -> Diag {
        Diag {
            rejected,
            ..Diag::empty(t, kind, 3)
        }
    }

    fn cfg() -> IntegrityConfig {
        IntegrityConfig {
            window: 5,
            max_rejected: 2,
            ..Default::default()
        }
    }

    #[test]
    fn a_loss_is_the_window_filling_with_rejections_of_one_kind() {
        let mut m = Monitor::default();
        let c = cfg();
        assert!(m.observe(&c, &diag(1.0, EventKind::Milps, true)).is_none());
        // another kind's rejection does not count towards MILPS, nor do the constraint's
        assert!(m.observe(&c, &diag(1.5, EventKind::Uwb, true)).is_none());
        assert!(m.observe(&c, &diag(1.6, EventKind::Nhc, true)).is_none());
        for t in [2.0, 3.0, 4.0, 5.0] {
            assert!(m.observe(&c, &diag(t, EventKind::Milps, false)).is_none());
        }
        // the first rejection has left the window of 5: one rejection is no loss
        assert!(m.observe(&c, &diag(6.0, EventKind::Milps, true)).is_none());
        let loss = m.observe(&c, &diag(7.0, EventKind::Milps, true)).unwrap();
        assert_eq!((loss.first_rejected_t, loss.rejected), (6.0, 2));
        // off
        let off = IntegrityConfig {
            max_rejected: 0,
            ..cfg()
        };
        let mut m = Monitor::default();
        for t in 0..10 {
            assert!(m
                .observe(&off, &diag(t as f64, EventKind::Milps, true))
                .is_none());
        }
    }

    #[test]
    fn a_restarted_kind_is_quiet_until_the_loss_and_forgets_the_discarded_future() {
        let (mut m, c) = (Monitor::default(), cfg());
        m.observe(&c, &diag(1.0, EventKind::Uwb, true));
        m.observe(&c, &diag(2.0, EventKind::Uwb, true));
        m.restart(EventKind::Uwb, 2.0);
        assert_eq!(m.relock_until(EventKind::Uwb), 2.0);
        assert_eq!(m.relock_until(EventKind::Milps), f64::NEG_INFINITY);
        assert!(m.observe(&c, &diag(1.5, EventKind::Uwb, true)).is_none());
        assert!(m.observe(&c, &diag(2.0, EventKind::Uwb, true)).is_none());
        // MILPS outcomes after the time gone back to are dropped
        m.observe(&c, &diag(3.0, EventKind::Milps, true));
        m.forget_after(2.5);
        assert!(m.observe(&c, &diag(4.0, EventKind::Milps, true)).is_none());
        assert!(m.observe(&c, &diag(5.0, EventKind::Milps, true)).is_some());
    }

    #[test]
    fn a_uwb_update_counts_as_rejected_when_more_than_half_its_rows_are_dropped() {
        let mut d = diag(1.0, EventKind::Uwb, false);
        d.n_obs = 8;
        d.n_chi2_rejected = 3;
        d.n_innov_rejected = 1;
        assert!(!is_rejection(&d));
        d.n_innov_rejected = 2;
        assert!(is_rejection(&d));
        let mut m = diag(1.0, EventKind::Milps, false);
        m.n_chi2_rejected = 1;
        assert!(!is_rejection(&m));
    }

    /// A checkpoint at `t` s, sample `t` (its state does not matter here).
    fn cp(t: f64) -> Checkpoint {
        Checkpoint {
            t,
            k: t as usize,
            ev: 0,
            x: State::zeros(),
            p: Cov::identity(),
            pred: Predictor::new(&crate::dr::DrConfig::default(), 0.0),
            bias: None,
            akf: AkfWindow::new(),
            f_acc: None,
            lengths: Lengths {
                track: 0,
                diag: 0,
                nodes: 0,
            },
        }
    }

    #[test]
    fn the_checkpoint_gone_back_to_is_the_latest_before_the_first_rejection() {
        let mut c = Checkpoints::default();
        for t in [1.0, 2.0, 3.0, 4.0] {
            c.push(cp(t));
        }
        assert_eq!(c.before(3.5, f64::NEG_INFINITY).unwrap().t, 3.0);
        // not to the last re-run's start or before it
        assert!(c.before(3.5, 3.0).is_none());
        assert_eq!(c.before(2.5, 1.0).unwrap().t, 2.0);
    }

    #[test]
    fn pruning_keeps_every_checkpoint_a_later_rejection_can_go_back_to() {
        let fill = || {
            let mut c = Checkpoints::default();
            (1..=8).for_each(|t| c.push(cp(t as f64)));
            c
        };
        let mut pruned = fill();
        pruned.prune_before(5.5);
        // the latest before 5.5 stays, with the ones after it
        assert_eq!(pruned.oldest_sample(), Some(5));
        for t in [5.5, 6.0, 7.25, 9.0] {
            let (a, b) = (fill().before(t, 0.0), pruned.clone().before(t, 0.0));
            assert_eq!(a.map(|c| c.t), b.map(|c| c.t), "a rejection at {t}");
        }
        // never the last one
        pruned.prune_before(f64::INFINITY);
        assert_eq!(pruned.oldest_sample(), Some(8));
    }

    #[test]
    fn the_oldest_outcome_is_the_earliest_front_of_the_windows() {
        let (mut m, c) = (Monitor::default(), cfg());
        assert_eq!(m.oldest_t(), None);
        m.observe(&c, &diag(2.0, EventKind::Milps, false));
        m.observe(&c, &diag(3.0, EventKind::Uwb, false));
        assert_eq!(m.oldest_t(), Some(2.0));
        // a window of five lets its first outcomes go
        for t in [4.0, 5.0, 6.0, 7.0, 8.0] {
            m.observe(&c, &diag(t, EventKind::Milps, false));
        }
        assert_eq!(m.oldest_t(), Some(3.0));
    }
}
