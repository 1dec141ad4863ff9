//! The gravity compensation (5.2.2) of a stream, sample for sample the numbers of
//! [`crate::inertial::gravity_compensation`]: the level runs (5.19)–(5.20) are decided as soon
//! as a run reaches its minimum length or ends, and the tilt is carried from sample to sample.

use nalgebra::Vector3;

use super::col::Col;
use crate::inertial::{gravity_body, tilt_step, TiltParams};

/// One sample's inputs of the tilt propagation.
#[derive(Debug, Clone, Copy)]
pub(super) struct TiltInput {
    /// roll and pitch rate of the tilt, extracted z-rate (rad/s)
    pub w: Vector3<f64>,
    /// Δt to the sample before (s)
    pub dt: f64,
    /// raw accelerations (m/s²)
    pub acc: [f64; 3],
}

/// One sample's result.
#[derive(Debug, Clone, Copy)]
pub(super) struct TiltOutput {
    pub roll: f64,
    pub pitch: f64,
    pub level: bool,
    /// raw accelerations minus g_body (5.13)
    pub dynamic: [f64; 3],
}

/// Level runs and the tilt over a stream.
#[derive(Debug)]
pub(super) struct TiltStream {
    pub p: TiltParams,
    /// the level flags decided so far (from the first sample not yet propagated)
    pub level: Col<bool>,
    /// the current run of "near g0" samples: its start, and whether it is long enough
    run: Option<(usize, bool)>,
    /// samples whose "near" indicator was pushed
    pushed: usize,
    /// the next sample to propagate
    next: usize,
    roll: f64,
    pitch: f64,
}

impl TiltStream {
    /// The compensation with `p`.
    pub fn new(p: TiltParams) -> Self {
        Self {
            p,
            level: Col::default(),
            run: None,
            pushed: 0,
            next: 0,
            roll: 0.0,
            pitch: 0.0,
        }
    }

    /// The next sample's "near g0" indicator: decides the level flags it can.
    pub fn push_near(&mut self, near: bool) {
        let k = self.pushed;
        self.pushed += 1;
        let min = self.p.level_min_len.max(1);
        match (near, self.run) {
            (true, None) => self.run = Some((k, false)),
            (false, Some((s, long))) => {
                if !long {
                    (s..k).for_each(|_| self.level.push(false));
                }
                self.run = None;
            }
            _ => {}
        }
        match self.run {
            Some((s, false)) if k + 1 - s >= min => {
                (s..=k).for_each(|_| self.level.push(true));
                self.run = Some((s, true));
            }
            Some((_, true)) => self.level.push(true),
            Some((_, false)) => {}
            None => self.level.push(false),
        }
    }

    /// At the recording's end: the open run is too short unless decided.
    pub fn finish(&mut self) {
        if let Some((s, false)) = self.run.take() {
            (s..self.pushed).for_each(|_| self.level.push(false));
        }
    }

    /// The samples whose level flag is decided but not yet propagated.
    pub fn ready(&self) -> std::ops::Range<usize> {
        self.next..self.level.end()
    }

    /// Propagate the next sample (one of [`TiltStream::ready`]).
    pub fn step(&mut self, inp: &TiltInput) -> TiltOutput {
        let k = self.next;
        let level = self.level.get(k);
        if level {
            (self.roll, self.pitch) = (0.0, 0.0);
        } else if k > 0 {
            (self.roll, self.pitch) = tilt_step(self.roll, self.pitch, &inp.w, inp.dt);
        }
        self.next += 1;
        self.level.drop_before(self.next);
        let gb = gravity_body(self.roll, self.pitch);
        TiltOutput {
            roll: self.roll,
            pitch: self.pitch,
            level,
            dynamic: [0, 1, 2].map(|i| inp.acc[i] - gb[i]),
        }
    }
}
