//! The gentle starts and stops of a stream (beyond the seed, see [`crate::dr::process`]),
//! sample for sample the numbers of the batch version: the transitions between rest and motion
//! are taken in time order as soon as their windows and flanks are in, and a sample is given
//! out once no later transition can reach it (for each sign a smoothed value lies between them
//! that a flank of that sign, kept down to flank·peak > flank·ε, does not cross).

use super::col::Col;
use crate::dr::signals::GentleStart as GentleParams;

/// One sample's inputs.
#[derive(Debug, Clone, Copy)]
pub(super) struct GentleInput {
    /// all three windowed variances below ε_ZUPT
    pub rest: bool,
    /// the smoothed forward acceleration
    pub smooth: f64,
    /// its seed extraction
    pub extracted: f64,
}

/// Gentle starts and stops over a stream.
#[derive(Debug)]
pub(super) struct GentleStream {
    p: GentleParams,
    rest: Col<bool>,
    smooth: Col,
    ext: Col,
    /// the next sample whose transition (from the one before) is to be taken
    next: usize,
    /// the start of the rest run holding sample next − 1
    run_start: usize,
    /// samples searched for a barrier
    scanned: usize,
    /// the latest samples that stop a positive and a negative flank
    stop_pos: Option<usize>,
    stop_neg: Option<usize>,
    /// the samples before this one are given out
    given: usize,
    /// the recording's length, once known
    end: Option<usize>,
}

impl GentleStream {
    /// The extension with `p`.
    pub fn new(p: GentleParams) -> Self {
        Self {
            p,
            rest: Col::default(),
            smooth: Col::default(),
            ext: Col::default(),
            next: 1,
            run_start: 0,
            scanned: 0,
            stop_pos: None,
            stop_neg: None,
            given: 0,
            end: None,
        }
    }

    /// Append one sample.
    pub fn push(&mut self, s: GentleInput) {
        self.rest.push(s.rest);
        self.smooth.push(s.smooth);
        self.ext.push(s.extracted);
    }

    /// Take the transitions that can be taken; with `finished` the stream is complete.
    /// Returns the extracted values that are final now, in order.
    pub fn advance(&mut self, finished: bool, out: &mut Vec<f64>) {
        if finished {
            self.end = Some(self.ext.end());
        }
        while self.next < self.rest.end() && self.take(self.next) {
            let k = self.next;
            if !self.rest.get(k - 1) && self.rest.get(k) {
                self.run_start = k;
            }
            self.next += 1;
        }
        let upto = match self.end {
            Some(m) => m,
            None => self.last_barrier().map_or(self.given, |z| z + 1),
        };
        out.extend(self.ext.range(self.given, upto));
        self.given = upto;
        // the last barrier stays (a later flank stops on it), and the rest flag before `next`
        let keep = upto.saturating_sub(1);
        self.smooth.drop_before(keep);
        self.ext.drop_before(keep);
        self.rest.drop_before(self.next - 1);
    }

    /// The latest sample no later transition's flank can reach, if any: a later positive peak's
    /// flank stops at a smoothed value ≤ min(flank, 1)·ε, a negative one's at one ≥ −that.
    fn last_barrier(&mut self) -> Option<usize> {
        // a later transition's window starts at next − window or later
        let bound = self.next.checked_sub(self.p.window + 1)?;
        let lim = self.p.flank.clamp(0.0, 1.0) * self.p.eps;
        for z in self.scanned.max(self.given)..=bound {
            let v = self.smooth.get(z);
            // (a NaN stops both)
            if v.is_nan() || v <= lim {
                self.stop_pos = Some(z);
            }
            if v.is_nan() || v >= -lim {
                self.stop_neg = Some(z);
            }
        }
        self.scanned = self.scanned.max(bound + 1);
        let z = self.stop_pos?.min(self.stop_neg?);
        (z >= self.given).then_some(z)
    }

    /// Take the transition into sample k; false: wait for more samples.
    fn take(&mut self, k: usize) -> bool {
        let (r0, r1) = (self.rest.get(k - 1), self.rest.get(k));
        let w = self.p.window;
        if r0 && !r1 && k - self.run_start >= self.p.min_rest {
            return self.keep(k, k + w, 1.0);
        }
        if !r0 && r1 {
            return match self.rest_run_reaches(k) {
                None => false,
                Some(false) => true,
                Some(true) => self.keep(k.saturating_sub(w), k, -1.0),
            };
        }
        true
    }

    /// Whether the rest run from sample k holds at least `min_rest` samples (`None`: not known yet).
    fn rest_run_reaches(&self, k: usize) -> Option<bool> {
        let have = self.rest.end();
        let n = (k..have)
            .take(self.p.min_rest)
            .take_while(|&j| self.rest.get(j))
            .count();
        if n >= self.p.min_rest || k + n < have || self.end.is_some() {
            return Some(n >= self.p.min_rest);
        }
        None
    }

    /// The batch version's `keep`: the largest peak of `sign` in [a, b) kept with its flanks
    /// unless one is extracted there already. False: its window or flank runs past the samples in.
    fn keep(&mut self, a: usize, b: usize, sign: f64) -> bool {
        let have = self.ext.end();
        let b = match self.end {
            Some(m) => b.min(m),
            None if b > have => return false,
            None => b,
        };
        if a >= b || self.ext.range(a, b).any(|v| v * sign > 0.0) {
            return true;
        }
        let Some((i, peak)) = (a..b)
            .map(|i| (i, self.smooth.get(i) * sign))
            .max_by(|p, q| p.1.total_cmp(&q.1))
        else {
            return true;
        };
        if peak <= self.p.eps {
            return true;
        }
        let floor = self.p.flank * peak;
        let open = |j: usize| self.smooth.get(j) * sign > floor && self.ext.get(j) == 0.0;
        let (mut lo, mut hi) = (i, i + 1);
        while lo > 0 && open(lo - 1) {
            lo -= 1;
        }
        while hi < have && open(hi) {
            hi += 1;
        }
        if hi == have && self.end.is_none() {
            return false;
        }
        for j in lo..hi {
            *self.ext.get_mut(j) = self.smooth.get(j);
        }
        true
    }
}
