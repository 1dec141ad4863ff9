//! The bank of candidate headings, each an IKF run from rest over the search's window, scored by
//! the robust misfit of its readings. A run stops once its misfit passes a bound, the whole
//! misfit of a candidate already run: a misfit only grows, so a stopped heading can be neither
//! the best nor the runner-up, and the choice is the one every run taken whole would give, to the
//! bit. Which runs stop depends only on the data, never on the threads.

use super::Candidate;
use crate::dr::{Signals, Start};
use crate::fusion::{self, Diag, Event, EventKind, FuseConfig, Geometry};
use crate::store::{Discard, Node10};
use nalgebra::Vector3;
use rayon::prelude::*;

/// The candidates finished first to set the bound (the best by their misfit early on).
const PROBES: usize = 2;
/// The share of the motion the candidates are ranked on before the probes are finished; it
/// sets how soon the others stop, not what is chosen.
pub(super) const RANK_SHARE: f64 = 0.1;

/// A reading's robust misfit: its share of the NIS, capped; a rejected reading costs the cap
/// (per observation). `None` for what is no reading (the NHC, the barometer).
pub(super) fn reading_misfit(d: &Diag, cap: f64) -> Option<(f64, usize)> {
    if matches!(d.kind, EventKind::Nhc | EventKind::Baro) {
        return None;
    }
    if d.rejected || !d.nis.is_finite() {
        return Some((cap * d.n_obs as f64, d.n_obs));
    }
    let used = d.dof.max(1) as f64;
    let cost = d.nis.min(cap * used) + cap * (d.n_obs.saturating_sub(d.dof)) as f64;
    Some((cost, d.n_obs))
}

/// Where the bank's runs stop.
#[derive(Debug, Clone, Copy)]
pub enum Bound {
    /// at a complete candidate's misfit
    Known(f64),
    /// at the least whole misfit of the [`PROBES`] best ranked on the first [`RANK_SHARE`] of
    /// the motion
    Probed,
}

/// What every candidate of the bank shares: the signals and times of the window, the first
/// sample of motion, the start point, the filter and the window's observations.
pub struct Bank<'a> {
    pub sig: &'a Signals,
    pub t: &'a [f64],
    pub i0: usize,
    pub pos: Vector3<f64>,
    pub cfg: &'a FuseConfig,
    pub geo: &'a Geometry,
    pub events: &'a [Event],
    pub cap: f64,
    /// the median interval of `t` ([`crate::dr::median_dt`]), selected once for every candidate
    pub dt: f64,
}

/// The bank's candidates, and the misfit their runs were stopped past.
pub struct Scored {
    pub candidates: Vec<Candidate>,
    /// (the tests check every stop against it)
    #[cfg_attr(not(test), allow(dead_code))]
    pub bound: f64,
}

/// One candidate's run and its misfit so far.
struct Scoring<'a, 's> {
    yaw: f64,
    run: fusion::Run<'a, 's, Vec<Node10>, Discard>,
    cost: f64,
    readings: usize,
    stopped: bool,
}

impl Scoring<'_, '_> {
    /// Run on up to sample `k_end`, stopping once the misfit passes `bound`.
    fn advance(&mut self, k_end: usize, bound: f64, cap: f64) {
        if self.stopped || self.run.next_sample() >= k_end {
            return;
        }
        if self.cost > bound {
            self.stopped = true;
            return;
        }
        let (cost, readings) = (&mut self.cost, &mut self.readings);
        self.stopped = self.run.advance(
            k_end,
            &mut |d| {
                if let Some((c, n)) = reading_misfit(d, cap) {
                    *cost += c;
                    *readings += n;
                }
                *cost > bound
            },
            &mut |_| {},
        );
    }

    fn candidate(&self) -> Candidate {
        Candidate {
            yaw: self.yaw,
            cost: self.cost,
            readings: self.readings,
            complete: !self.stopped,
        }
    }
}

impl Bank<'_> {
    /// Score every heading of `yaws` from rest at the start point, each run stopped once its
    /// misfit passes `bound`.
    pub fn score(&self, yaws: &[f64], bound: Bound) -> Scored {
        let starts: Vec<Start> = yaws.iter().map(|&y| Start::at_rest(self.pos, y)).collect();
        let inputs: Vec<fusion::Inputs> = (starts.iter())
            .map(|start| fusion::Inputs {
                t: self.t,
                start,
                cfg: self.cfg,
                geo: self.geo,
                events: self.events,
                smooth: false,
                dt: self.dt,
            })
            .collect();
        let mut sigs = vec![self.sig; yaws.len()];
        let mut nodes: Vec<Vec<Node10>> = yaws.iter().map(|_| Vec::new()).collect();
        let mut runs: Vec<Scoring> = (yaws.iter().zip(&inputs))
            .zip(sigs.iter_mut().zip(nodes.iter_mut()))
            .map(|((&yaw, inp), (sig, nodes))| Scoring {
                yaw,
                // the misfit is read from the updates' diagnostics: no track is kept
                run: fusion::Run::new(inp, sig, nodes, Discard::default()),
                cost: 0.0,
                readings: 0,
                stopped: false,
            })
            .collect();
        let bound = match bound {
            Bound::Known(b) => b,
            Bound::Probed => self.probe(&mut runs),
        };
        let (k, cap) = (self.t.len(), self.cap);
        runs.par_iter_mut().for_each(|r| r.advance(k, bound, cap));
        Scored {
            candidates: runs.iter().map(Scoring::candidate).collect(),
            bound,
        }
    }

    /// Rank the runs on the first share of the motion, finish the best few whole: the least of
    /// their misfits.
    fn probe(&self, runs: &mut [Scoring]) -> f64 {
        let (k, cap) = (self.t.len(), self.cap);
        let rank_k = self.rank_end();
        runs.par_iter_mut()
            .for_each(|r| r.advance(rank_k, f64::INFINITY, cap));
        let mut order: Vec<usize> = (0..runs.len()).collect();
        order.sort_by(|&a, &b| runs[a].cost.total_cmp(&runs[b].cost).then(a.cmp(&b)));
        order.truncate(PROBES);
        (runs.par_iter_mut().enumerate())
            .filter(|(i, _)| order.contains(i))
            .map(|(_, r)| {
                r.advance(k, f64::INFINITY, cap);
                r.cost
            })
            .reduce(|| f64::INFINITY, f64::min)
    }

    /// The end (exclusive) of the samples the candidates are ranked on.
    pub(super) fn rank_end(&self) -> usize {
        self.i0 + ((self.t.len() - self.i0) as f64 * RANK_SHARE) as usize
    }

    /// Score one heading whole (a neighbour the parabola needs whose run stopped early).
    pub fn score_whole(&self, yaw: f64) -> Candidate {
        self.score(&[yaw], Bound::Known(f64::INFINITY)).candidates[0]
    }
}
