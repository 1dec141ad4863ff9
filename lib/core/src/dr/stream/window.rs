//! The centred moving average (5.3) and windowed variance (5.4) of a stream, sample for sample
//! the numbers of [`crate::inertial::moving_average`] and [`crate::inertial::moving_variance`].

use crate::inertial::{centred_window, window_variances};

/// What one call of [`MovingWindow::advance`] gives: the new means (and variances).
#[derive(Debug, Default)]
pub(super) struct Windowed {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
}

/// A moving window of odd order over a stream whose length is known only at its end.
#[derive(Debug)]
pub(super) struct MovingWindow {
    /// half the order
    j: usize,
    with_var: bool,
    /// the first sample: the prefix sums are taken relative to it, as the batch version does
    x0: Option<f64>,
    /// the running prefix sum
    s: f64,
    /// samples base.. (contiguous: the variance sums a slice)
    x: Vec<f64>,
    /// pre[i − base] = Σ_{l<i} (x_l − x0), for i in base..=end
    pre: Vec<f64>,
    base: usize,
    /// the next sample to give out
    next: usize,
}

impl MovingWindow {
    /// Order `n` (odd); `with_var`: also the windowed variance.
    pub fn new(n: usize, with_var: bool) -> Self {
        assert!(n % 2 == 1, "moving average needs an odd order");
        Self {
            j: n / 2,
            with_var,
            x0: None,
            s: 0.0,
            x: Vec::new(),
            pre: vec![0.0],
            base: 0,
            next: 0,
        }
    }

    /// Append samples.
    pub fn feed(&mut self, xs: impl IntoIterator<Item = f64>) {
        for v in xs {
            let x0 = *self.x0.get_or_insert(v);
            self.s += v - x0;
            self.pre.push(self.s);
            self.x.push(v);
        }
    }

    /// The samples whose window is complete (with `finished`, all of them: the windows are
    /// truncated at the end).
    pub fn advance(&mut self, finished: bool) -> Windowed {
        let m = self.base + self.x.len();
        let x0 = self.x0.unwrap_or(0.0);
        let o = self.base;
        let first = self.next;
        let last = match finished {
            true => m,
            false => m.saturating_sub(self.j).max(first),
        };
        let win = |k: usize| centred_window(k, self.j, m);
        let mean: Vec<f64> = (first..last)
            .map(|k| {
                let (a, b) = win(k);
                x0 + (self.pre[b - o] - self.pre[a - o]) / (b - a) as f64
            })
            .collect();
        // a second pass, as the batch version: the windows' sums overlap in the pipeline
        let var = match self.with_var {
            true => window_variances(&self.x, &mean, first, |k| {
                let (a, b) = win(k);
                (a - o, b - o)
            }),
            false => Vec::new(),
        };
        self.next = last;
        let keep = self.next.saturating_sub(self.j);
        self.x.drain(..keep - o);
        self.pre.drain(..keep - o);
        self.base = keep;
        Windowed { mean, var }
    }
}
