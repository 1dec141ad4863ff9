//! The peak extraction (5.2.1) of a stream, sample for sample the numbers of
//! [`crate::inertial::extract_peaks`].
//!
//! A cut at sample c splits the signal where nothing reaches across: either |x_c| ≤
//! min(flank, 1)·ε (or a NaN), which no run of |x| > ε contains and no flank (kept down to
//! flank·peak > flank·ε) crosses; or a change of sign between c and c + 1, which no run spans
//! and which stops the flanks of each sign on one of the two samples. The samples up to c are
//! then those of the stretch before (read to c, or c + 1 for a change of sign), the ones after c
//! those of the stretch from c. The stream waits for the next cut and extracts the stretch
//! since the last one; it holds the longest stretch without a cut, not the recording.

use crate::inertial::{extract_peaks, PeakParams};

/// Where the stream splits: the samples up to `at` are final once buf[..read] is extracted.
struct Cut {
    at: usize,
    read: usize,
}

/// Peak extraction over a stream.
#[derive(Debug)]
pub(super) struct PeakStream {
    p: PeakParams,
    /// |x| at or below this is a barrier
    barrier: f64,
    /// the samples from the last cut on (buf[lo] is that cut, unless `first`)
    buf: Vec<f64>,
    lo: usize,
    /// the stretch begins at the recording's start (its first sample is not given out yet)
    first: bool,
    /// buf[lo + 1..scanned] holds no cut
    scanned: usize,
}

impl PeakStream {
    /// The extraction with `p`.
    pub fn new(p: PeakParams) -> Self {
        Self {
            p,
            barrier: p.flank.clamp(0.0, 1.0) * p.eps,
            buf: Vec::new(),
            lo: 0,
            first: true,
            scanned: 1,
        }
    }

    /// Append samples; returns the extracted values that are final now, in order.
    pub fn feed(&mut self, xs: impl IntoIterator<Item = f64>, out: &mut Vec<f64>) {
        self.buf.extend(xs);
        while let Some(cut) = self.next_cut() {
            self.give_out(cut.read, cut.at + 1, out);
            // the stretch after the cut is read from it
            self.lo = cut.at;
            self.first = false;
            self.scanned = cut.at + 1;
        }
        // the samples before the current stretch go at once (not a move per cut)
        self.buf.drain(..self.lo);
        self.scanned -= self.lo;
        self.lo = 0;
    }

    /// The rest at the recording's end.
    pub fn finish(&mut self, out: &mut Vec<f64>) {
        self.give_out(self.buf.len(), self.buf.len(), out);
        self.buf.clear();
        self.lo = 0;
        self.scanned = 1;
    }

    /// The first cut after buf[lo], if the samples in show one.
    fn next_cut(&mut self) -> Option<Cut> {
        let n = self.buf.len();
        for i in self.scanned.max(self.lo + 1)..n {
            let x = self.buf[i];
            if x.is_nan() || x.abs() <= self.barrier {
                return Some(Cut { at: i, read: i + 1 });
            }
            if i + 1 == n {
                self.scanned = i;
                return None;
            }
            let y = self.buf[i + 1];
            if (x >= 0.0 && y <= 0.0) || (x <= 0.0 && y >= 0.0) {
                return Some(Cut { at: i, read: i + 2 });
            }
        }
        self.scanned = n.max(self.lo + 1);
        None
    }

    /// Extract buf[lo..read] and give out its samples before `upto` but an already given first.
    fn give_out(&self, read: usize, upto: usize, out: &mut Vec<f64>) {
        let skip = (self.lo + usize::from(!self.first)).min(upto);
        let stretch = &self.buf[self.lo..read];
        // nothing beyond ε (a NaN is not): no peak, every value 0, as extract_peaks would give
        // without its buffer (at rest a cut falls on nearly every sample)
        if !stretch.iter().any(|x| x.abs() > self.p.eps) {
            out.resize(out.len() + (upto - skip), 0.0);
            return;
        }
        let ext = extract_peaks(stretch, &self.p);
        out.extend_from_slice(&ext[skip - self.lo..upto - self.lo]);
    }
}
