//! What the plots draw of a track, gathered a sample at a time and bounded: the floor plan's
//! positions (every tenth sample, fewer on a long track) and the horizontal error against the
//! truth (every sample up to [`ERROR_POINTS`], beyond that each bucket's smallest and largest).

use nalgebra::Vector3;

/// Most points a track's floor plan keeps (twice the bound).
pub const MAX_POINTS: usize = 200_000;

/// Most points a track's error over time keeps (two per bucket beyond it): the 1300-pixel plot
/// gets three buckets per pixel column, so the extremes draw the line every sample would.
pub const ERROR_POINTS: usize = 8192;

/// What the plots draw of one track.
pub struct TrackPlot {
    /// (x, y) of every `step`-th sample where both are finite
    pub floor_xy: Vec<(f64, f64)>,
    /// with a truth, the horizontal error over time
    pub error: Option<ErrorSeries>,
}

/// A track's horizontal error against the truth over time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ErrorSeries {
    /// times, s
    pub t: Vec<f64>,
    /// |error xy| there, m (NaN outside the truth)
    pub e: Vec<f64>,
}

/// Every `step`-th sample of a track of `rows` samples for the floor plan: `every`, or more
/// on a track so long that the plan would hold over [`MAX_POINTS`] / 2 points.
pub fn floor_step(rows: usize, every: usize) -> usize {
    every.max(rows.div_ceil(MAX_POINTS / 2))
}

/// A track's [`TrackPlot`], a sample at a time.
pub struct PlotBuilder {
    step: usize,
    floor_xy: Vec<(f64, f64)>,
    error: Option<ErrorBuilder>,
}

impl PlotBuilder {
    /// For a track of `rows` samples, with an error series when there is a truth.
    pub fn new(rows: usize, truth: bool) -> Self {
        PlotBuilder {
            step: floor_step(rows, 10),
            floor_xy: Vec::new(),
            error: truth.then(|| ErrorBuilder::new(rows)),
        }
    }

    /// Sample `row` at `t` and `p`, with the truth's position there (`None`: outside it).
    pub fn add(&mut self, row: usize, t: f64, p: &Vector3<f64>, truth: Option<Vector3<f64>>) {
        if row.is_multiple_of(self.step) && p[0].is_finite() && p[1].is_finite() {
            self.floor_xy.push((p[0], p[1]));
        }
        if let Some(e) = &mut self.error {
            e.add(t, truth.map_or(f64::NAN, |pt| (p - pt).xy().norm()));
        }
    }

    /// The plot's series.
    pub fn finish(self) -> TrackPlot {
        TrackPlot {
            floor_xy: self.floor_xy,
            error: self.error.map(ErrorBuilder::finish),
        }
    }
}

/// The error series: every sample, or per bucket of samples the smallest and the largest
/// finite error in time order (one NaN where a bucket has none).
struct ErrorBuilder {
    bucket: usize,
    out: ErrorSeries,
    /// the current bucket: its samples, first time, smallest and largest (t, e)
    n: usize,
    first_t: f64,
    lo: Option<(f64, f64)>,
    hi: Option<(f64, f64)>,
}

impl ErrorBuilder {
    fn new(rows: usize) -> Self {
        ErrorBuilder {
            bucket: if rows <= ERROR_POINTS {
                1
            } else {
                rows.div_ceil(ERROR_POINTS / 2)
            },
            out: ErrorSeries::default(),
            n: 0,
            first_t: f64::NAN,
            lo: None,
            hi: None,
        }
    }

    fn add(&mut self, t: f64, e: f64) {
        if self.bucket == 1 {
            self.out.t.push(t);
            self.out.e.push(e);
            return;
        }
        if self.n == 0 {
            self.first_t = t;
        }
        if e.is_finite() {
            if self.lo.is_none_or(|(_, v)| e < v) {
                self.lo = Some((t, e));
            }
            if self.hi.is_none_or(|(_, v)| e > v) {
                self.hi = Some((t, e));
            }
        }
        self.n += 1;
        if self.n == self.bucket {
            self.close();
        }
    }

    /// The bucket's points into the series.
    fn close(&mut self) {
        if self.n == 0 {
            return;
        }
        let mut pts: Vec<(f64, f64)> = match (self.lo.take(), self.hi.take()) {
            (Some(a), Some(b)) if a.0 != b.0 => vec![a, b],
            (Some(a), _) => vec![a],
            _ => vec![(self.first_t, f64::NAN)],
        };
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (t, e) in pts {
            self.out.t.push(t);
            self.out.e.push(e);
        }
        self.n = 0;
    }

    fn finish(mut self) -> ErrorSeries {
        self.close();
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_track_keeps_every_sample_and_a_long_one_its_extremes_within_the_bound() {
        let p = Vector3::new(1.0, 2.0, 0.0);
        for rows in [1_000, ERROR_POINTS + 1, 3 * MAX_POINTS] {
            let mut b = PlotBuilder::new(rows, true);
            for i in 0..rows {
                // a spike at one sample, NaN (outside the truth) over a stretch
                let off = if i == rows / 3 {
                    50.0
                } else {
                    (i % 7) as f64 * 0.01
                };
                let truth = (!(rows / 2..rows / 2 + 3000).contains(&i))
                    .then(|| Vector3::new(1.0 + off, 2.0, 0.0));
                b.add(i, i as f64 * 0.005, &p, truth);
            }
            let plot = b.finish();
            let e = plot.error.unwrap();
            assert!(
                e.t.len() <= ERROR_POINTS && e.t.len() == e.e.len(),
                "{rows}: {}",
                e.t.len()
            );
            assert!(
                e.t.windows(2).all(|w| w[0] < w[1]),
                "{rows}: times in order"
            );
            let max =
                e.e.iter()
                    .copied()
                    .filter(|x| x.is_finite())
                    .fold(0.0, f64::max);
            assert_eq!(max, 50.0, "{rows}: the spike is drawn");
            assert!(
                e.e.iter().any(|x| x.is_nan()),
                "{rows}: the stretch outside the truth shows"
            );
            if rows <= ERROR_POINTS {
                assert_eq!(e.t.len(), rows);
            }
            assert!(
                plot.floor_xy.len() <= MAX_POINTS / 2 + 1,
                "{rows}: {}",
                plot.floor_xy.len()
            );
        }
    }
}
