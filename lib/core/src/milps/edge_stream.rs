//! The switching edges of [`super::detect_edges`] and the threshold of [`super::edge_threshold`],
//! found a batch of samples at a time: the same numbers bit for bit, with memory for a few
//! windows of the stream (and, for the threshold, one difference per sample) instead of all of it.

/// The median |Δ| of consecutive samples of one axis, a batch at a time ([`super::edge_threshold`]).
#[derive(Debug, Clone, Default)]
pub struct ThresholdStream {
    /// the finite |Δ| so far
    d: Vec<f64>,
    /// the last sample of the previous batch
    last: Option<f64>,
}

impl ThresholdStream {
    /// The next samples of the axis.
    pub fn push(&mut self, axis: &[f64]) {
        for &x in axis {
            if let Some(p) = self.last {
                let v = (x - p).abs();
                if v.is_finite() {
                    self.d.push(v);
                }
            }
            self.last = Some(x);
        }
    }

    /// The step threshold for windows of `w` samples (infinite without a finite difference).
    pub fn finish(mut self, w: usize) -> f64 {
        if self.d.is_empty() {
            return f64::INFINITY;
        }
        let mid = self.d.len() / 2;
        // the element a full sort puts in the middle: the same value as sorting
        let (_, m, _) = self.d.select_nth_unstable_by(mid, f64::total_cmp);
        let sigma = *m / 0.954;
        8.0 * sigma * (2.0 / w as f64).sqrt()
    }
}

/// Where an edge search at one sample stands.
enum Search {
    /// an edge at this time; the search goes on at sample `next`
    Edge { at: f64, next: usize },
    /// no step above the threshold here
    None,
    /// the stream's end: no sample is left to examine
    End,
    /// more samples are needed to decide
    Wait,
}

/// How many samples behind the search the buffers may lag before they are cut (amortises the cut).
const SLACK: usize = 1 << 16;

/// [`super::detect_edges`] fed a batch of samples at a time: `push` the batches in order, then
/// `finish` for the edges. Keeps the prefix sums and times from a window behind the search on.
#[derive(Debug, Clone)]
pub struct EdgeStream {
    w: usize,
    threshold: f64,
    min_sep: f64,
    /// the index (from the stream's start) of the buffers' first entry
    base: usize,
    /// times of samples base..n
    t: Vec<f64>,
    /// the running sums of each axis before samples base..=n
    pre: [Vec<f64>; 3],
    /// samples pushed
    n: usize,
    /// the next sample to examine
    i: usize,
    edges: Vec<f64>,
}

impl EdgeStream {
    /// Windows of `w` samples, steps above `threshold`, edges at least `min_sep` s apart.
    pub fn new(w: usize, threshold: f64, min_sep: f64) -> Self {
        EdgeStream {
            w,
            threshold,
            min_sep,
            base: 0,
            t: Vec::new(),
            pre: [vec![0.0], vec![0.0], vec![0.0]],
            n: 0,
            i: w,
            edges: Vec::new(),
        }
    }

    /// The next samples: times and the three axes, all of one length.
    pub fn push(&mut self, t: &[f64], mag: [&[f64]; 3]) {
        for (k, &tk) in t.iter().enumerate() {
            self.t.push(tk);
            for (ax, p) in self.pre.iter_mut().enumerate() {
                let last = p[p.len() - 1];
                p.push(last + mag[ax][k]);
            }
        }
        self.n += t.len();
        self.run(None);
        self.cut();
    }

    /// The edges, once every sample is pushed.
    pub fn finish(mut self) -> Vec<f64> {
        if self.n < 2 * self.w + 2 || self.w == 0 {
            return Vec::new();
        }
        self.run(Some(self.n));
        self.edges
    }

    /// Examine samples as far as the pushed ones decide (`end`: the stream's length, once known).
    fn run(&mut self, end: Option<usize>) {
        if self.w == 0 {
            return;
        }
        loop {
            match self.search(self.i, end) {
                Search::Edge { at, next } => {
                    self.edges.push(at);
                    self.i = next;
                }
                Search::None => self.i += 1,
                Search::End | Search::Wait => return,
            }
        }
    }

    /// Drop what no later search reads: before sample i − w − 1.
    fn cut(&mut self) {
        let keep = self.i.saturating_sub(self.w + 1);
        if keep > self.base + SLACK {
            let k = keep - self.base;
            self.t.drain(..k);
            for p in self.pre.iter_mut() {
                p.drain(..k);
            }
            self.base = keep;
        }
    }

    /// Whether sample `idx` exists: `None` while the pushed samples cannot tell.
    fn exists(&self, idx: usize, end: Option<usize>) -> Option<bool> {
        match end {
            Some(n) => Some(idx < n),
            None => (idx < self.n).then_some(true),
        }
    }

    fn time(&self, i: usize) -> f64 {
        self.t[i - self.base]
    }

    /// The step score at sample i: the norm of the differences of the window means after and
    /// before it.
    fn step(&self, i: usize) -> f64 {
        let (w, b) = (self.w, self.base);
        (0..3)
            .map(|ax| {
                let p = &self.pre[ax];
                ((p[i + w - b] - p[i - b]) - (p[i - b] - p[i - w - b])).powi(2)
            })
            .sum::<f64>()
            .sqrt()
            / w as f64
    }

    /// The search of [`super::detect_edges`] at sample i.
    fn search(&self, i: usize, end: Option<usize>) -> Search {
        let w = self.w;
        match self.exists(i + w, end) {
            None => return Search::Wait,
            Some(false) => return Search::End,
            Some(true) => {}
        }
        let s = self.step(i);
        if !(s > self.threshold && s.is_finite()) {
            return Search::None;
        }
        let mut best = (i, s);
        let mut j = i + 1;
        loop {
            match self.exists(j + w, end) {
                None => return Search::Wait,
                Some(false) => break,
                Some(true) => {}
            }
            if self.time(j) - self.time(i) >= self.min_sep {
                break;
            }
            let sj = self.step(j);
            if sj > best.1 {
                best = (j, sj);
            }
            j += 1;
        }
        let k = best.0;
        let sm = if k > w { self.step(k - 1) } else { best.1 };
        let sp = match self.exists(k + 1 + w, end) {
            None => return Search::Wait,
            Some(true) => self.step(k + 1),
            Some(false) => best.1,
        };
        Search::Edge {
            at: self.refined(k, [sm, best.1, sp]),
            next: j,
        }
    }

    /// The edge between samples k − 1 and k, moved by the vertex of the parabola through the
    /// scores around the maximum (a sample caught mid-switch shifts it continuously).
    fn refined(&self, k: usize, [sm, s0, sp]: [f64; 3]) -> f64 {
        let den = sm - 2.0 * s0 + sp;
        let delta = if den < 0.0 {
            (0.5 * (sm - sp) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let mid = 0.5 * (self.time(k - 1) + self.time(k));
        let dt = if delta >= 0.0 {
            self.time((k + 1).min(self.n - 1)) - self.time(k)
        } else {
            self.time(k) - self.time(k - 1)
        };
        mid + delta * dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::milps::{detect_edges, edge_threshold};
    use crate::rng::Rng;

    /// A magnetometer at 200 Hz whose coil flips every `half` s, with noise, a gap of 0.3 s and a
    /// sample caught mid-switch now and then.
    fn switching(n: usize, half: f64, seed: u64) -> (Vec<f64>, [Vec<f64>; 3]) {
        let mut rng = Rng::new(seed);
        let mut t = Vec::with_capacity(n);
        let mut m: [Vec<f64>; 3] = Default::default();
        for i in 0..n {
            let ti = i as f64 * 0.005 + if i > n / 2 { 0.3 } else { 0.0 };
            let phase = (ti / half).floor() as i64;
            let frac = ti / half - phase as f64;
            let on = if phase % 2 == 0 { 1.0 } else { -1.0 };
            let ramp = if frac < 0.004 / half { 0.5 } else { 1.0 };
            t.push(ti);
            for (ax, col) in m.iter_mut().enumerate() {
                col.push(300.0 + 40.0 * (ax as f64 + 1.0) * on * ramp + 2.0 * rng.normal());
            }
        }
        (t, m)
    }

    fn chunked(t: &[f64], m: &[Vec<f64>; 3], thr: f64, sep: f64, size: usize) -> Vec<f64> {
        let mut s = EdgeStream::new(20, thr, sep);
        let mut a = 0;
        while a < t.len() {
            let b = (a + size).min(t.len());
            s.push(&t[a..b], [&m[0][a..b], &m[1][a..b], &m[2][a..b]]);
            a = b;
        }
        s.finish()
    }

    #[test]
    fn the_stream_finds_the_edges_of_the_whole_stream_bit_for_bit() {
        for (seed, half, sep) in [(1, 0.25, 0.2), (2, 0.1, 0.05), (3, 1.0, 0.5)] {
            let (t, m) = switching(150_000, half, seed);
            let thr = edge_threshold(&m[2], 20);
            let whole = detect_edges(&t, [&m[0], &m[1], &m[2]], 20, thr, sep);
            assert!(whole.len() > 100, "{} edges", whole.len());
            for size in [1, 7, 41, 4096, 70_001, t.len()] {
                let got = chunked(&t, &m, thr, sep, size);
                assert_eq!(got.len(), whole.len(), "chunks of {size}");
                for (a, b) in got.iter().zip(&whole) {
                    assert_eq!(a.to_bits(), b.to_bits(), "chunks of {size}");
                }
            }
        }
    }

    #[test]
    fn a_stream_too_short_for_two_windows_has_no_edges() {
        let (t, m) = switching(41, 0.05, 4);
        assert!(chunked(&t, &m, 0.0, 0.01, 5).is_empty());
        assert!(detect_edges(&t, [&m[0], &m[1], &m[2]], 20, 0.0, 0.01).is_empty());
    }

    #[test]
    fn the_threshold_in_batches_is_the_threshold_of_the_whole_axis() {
        let (_, m) = switching(10_001, 0.25, 5);
        let mut z = m[2].clone();
        z[77] = f64::NAN;
        let whole = edge_threshold(&z, 20);
        for size in [1, 3, 1000, z.len()] {
            let mut s = ThresholdStream::default();
            for c in z.chunks(size) {
                s.push(c);
            }
            assert_eq!(s.finish(20).to_bits(), whole.to_bits(), "chunks of {size}");
        }
        assert_eq!(ThresholdStream::default().finish(20), f64::INFINITY);
    }
}
