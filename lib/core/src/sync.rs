//! Time alignment (seed 7.2.2): clock models from ties, and the detectors that produce the ties.
//!
//! A clock model maps a sensor's clock onto the reference (camera) clock,
//! `t_ref = offset + (1 + drift_ppm·10⁻⁶)·t_clock` (CONTRACT.md). It is fitted by weighted least
//! squares to ties (t_clock, t_ref, σ); ties whose residual lies far beyond the others are flagged
//! and left out, and the fit is repeated until none is.

/// What ties a sensor clock to the camera's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TieKind {
    /// the UWB slot on the filmed screen
    UwbScreen,
    /// the start of motion
    MotionStart,
    /// the stop of motion
    MotionStop,
    /// a coil's polarity flip against the switching schedule
    CoilFlip,
}

impl TieKind {
    /// The name in ties.csv and the report.
    pub fn name(self) -> &'static str {
        match self {
            TieKind::UwbScreen => "uwb_screen",
            TieKind::MotionStart => "motion_start",
            TieKind::MotionStop => "motion_stop",
            TieKind::CoilFlip => "coil_flip",
        }
    }
}

/// One tie between a sensor clock and the reference clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Tie {
    /// what it is
    pub kind: TieKind,
    /// time on the sensor clock, s
    pub t_clock: f64,
    /// time on the reference clock, s
    pub t_ref: f64,
    /// standard deviation, s
    pub sigma: f64,
    /// residual after the fit, s (t_ref − model)
    pub residual: f64,
    /// left out as an outlier
    pub flagged: bool,
}

impl Tie {
    /// A tie.
    pub fn new(kind: TieKind, t_clock: f64, t_ref: f64, sigma: f64) -> Self {
        Self {
            kind,
            t_clock,
            t_ref,
            sigma,
            residual: f64::NAN,
            flagged: false,
        }
    }
}

/// A fitted clock model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockFit {
    /// offset, s
    pub offset_s: f64,
    /// drift, ppm
    pub drift_ppm: f64,
    /// ties used
    pub n_ties: usize,
    /// rms of the residuals of the used ties, s
    pub rms_residual_s: f64,
    /// the drift was fitted (false: offset only, drift 0)
    pub with_drift: bool,
}

impl ClockFit {
    /// Reference time of a clock reading.
    pub fn to_ref(&self, t: f64) -> f64 {
        self.offset_s + (1.0 + self.drift_ppm * 1e-6) * t
    }
}

/// Why no model could be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyncError {
    /// No usable tie.
    #[error("no usable tie ({0} given, all flagged or none)")]
    NoTies(usize),
}

/// What a weighted line fit over the ties `used` takes from their clock times: the centre c
/// (their mean), the weights 1/σ², the centred times x = t_clock − c, Σw, the weighted mean x̄ of
/// x and Sxx = Σw(x − x̄)².
struct Design {
    c: f64,
    w: Vec<f64>,
    x: Vec<f64>,
    sw: f64,
    mx: f64,
    sxx: f64,
}

impl Design {
    fn of(ties: &[Tie], used: &[usize]) -> Self {
        let c = used.iter().map(|&i| ties[i].t_clock).sum::<f64>() / used.len() as f64;
        let w: Vec<f64> = used.iter().map(|&i| 1.0 / ties[i].sigma.powi(2)).collect();
        let sw: f64 = w.iter().sum();
        let x: Vec<f64> = used.iter().map(|&i| ties[i].t_clock - c).collect();
        let mx = w.iter().zip(&x).map(|(w, x)| w * x).sum::<f64>() / sw;
        let sxx: f64 = w.iter().zip(&x).map(|(w, x)| w * (x - mx).powi(2)).sum();
        Self {
            c,
            w,
            x,
            sw,
            mx,
            sxx,
        }
    }
}

impl Design {
    /// Weighted least squares of `t_ref = a + b·(t_clock − c)` (b = 1 without the drift): (a, b).
    fn fit(&self, ties: &[Tie], used: &[usize], with_drift: bool) -> (f64, f64) {
        let Design {
            w, x, sw, mx, sxx, ..
        } = self;
        let y: Vec<f64> = used.iter().map(|&i| ties[i].t_ref).collect();
        if with_drift {
            let my = w.iter().zip(&y).map(|(w, y)| w * y).sum::<f64>() / sw;
            let sxy: f64 = w
                .iter()
                .zip(x.iter().zip(&y))
                .map(|(w, (x, y))| w * (x - mx) * (y - my))
                .sum();
            let b = sxy / sxx;
            (my - b * mx, b)
        } else {
            let a = w
                .iter()
                .zip(x.iter().zip(&y))
                .map(|(w, (x, y))| w * (y - x))
                .sum::<f64>()
                / sw;
            (a, 1.0)
        }
    }
}

/// Whether the ties `used` fit a drift: at least three, spanning `min_span_s` on the sensor clock.
fn fits_drift(ties: &[Tie], used: &[usize], min_span_s: f64) -> bool {
    let (lo, hi) = used
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, &i| {
            (a.0.min(ties[i].t_clock), a.1.max(ties[i].t_clock))
        });
    hi - lo >= min_span_s && used.len() >= 3
}

/// Weighted least squares of `t_ref = a + b·(t_clock − c)` over the ties `used` (b = 1 when the
/// drift is not fitted): returns (a, b, c, with_drift).
fn solve(ties: &[Tie], used: &[usize], min_span_s: f64) -> (f64, f64, f64, bool) {
    let with_drift = fits_drift(ties, used, min_span_s);
    let d = Design::of(ties, used);
    let (a, b) = d.fit(ties, used, with_drift);
    (a, b, d.c, with_drift)
}

/// Above this many ties the leave-one-out errors come from the leverages (O(n)) rather than
/// from a refit without each tie (O(n²): 16 000 coil flips of a 10-hour reference IMU took 18 s).
const LOO_BY_REFIT_MAX: usize = 200;

/// Each used tie's prediction error by the fit to the others. With many ties, from the full
/// fit's residual and the tie's leverage h: r / (1 − h), h = w·(1/Σw + (x − x̄)²/Sxx) for the line
/// (w/Σw offset only), the same in exact arithmetic while dropping one tie leaves the drift fitted.
fn leave_one_out(ties: &[Tie], used: &[usize], min_span_s: f64) -> Vec<f64> {
    if used.len() <= LOO_BY_REFIT_MAX {
        return used
            .iter()
            .map(|&i| {
                let others: Vec<usize> = used.iter().copied().filter(|&j| j != i).collect();
                let (a, b, c, _) = solve(ties, &others, min_span_s);
                ties[i].t_ref - (a + b * (ties[i].t_clock - c))
            })
            .collect();
    }
    let with_drift = fits_drift(ties, used, min_span_s);
    let d = Design::of(ties, used);
    let (a, b) = d.fit(ties, used, with_drift);
    let Design {
        w, x, sw, mx, sxx, ..
    } = &d;
    used.iter()
        .enumerate()
        .map(|(q, &i)| {
            let r = ties[i].t_ref - (a + b * x[q]);
            let lev = if with_drift {
                w[q] * (1.0 / sw + (x[q] - mx).powi(2) / sxx)
            } else {
                w[q] / sw
            };
            r / (1.0 - lev)
        })
        .collect()
}

/// Fit offset and drift by weighted least squares (drift only if the used ties span at least
/// `min_span_s` on the sensor clock, else offset only).
///
/// Outliers: each tie is predicted by the fit to all the other used ties (leave one out); the tie
/// with the largest prediction error is flagged if that error exceeds `max(k·σ, k·1.4826·MAD,
/// floor_s)` (σ its own standard deviation, MAD over the prediction errors of the used ties, the
/// MAD term only with at least 10 ties), and
/// the test is repeated until no tie is flagged. Leaving one out matters with few ties: a least-
/// squares fit through a bad tie spreads its error over its neighbours.
pub fn fit_clock(
    ties: &mut [Tie],
    min_span_s: f64,
    k: f64,
    floor_s: f64,
) -> Result<ClockFit, SyncError> {
    for t in ties.iter_mut() {
        t.flagged = false;
    }
    loop {
        let used: Vec<usize> = (0..ties.len()).filter(|&i| !ties[i].flagged).collect();
        if used.is_empty() {
            return Err(SyncError::NoTies(ties.len()));
        }
        if used.len() > 3 {
            let loo = leave_one_out(ties, &used, min_span_s);
            let mut r: Vec<f64> = loo.iter().map(|v| v.abs()).collect();
            r.sort_by(|p, q| p.partial_cmp(q).unwrap());
            let mad = r[r.len() / 2];
            let (worst, err) = loo
                .iter()
                .enumerate()
                .map(|(q, v)| (used[q], v.abs()))
                .max_by(|p, q| p.1.partial_cmp(&q.1).unwrap())
                .unwrap();
            // the spread of the prediction errors says more than the stated σ only with many ties
            let spread = if used.len() >= 10 {
                k * 1.4826 * mad
            } else {
                0.0
            };
            if err > (k * ties[worst].sigma).max(spread).max(floor_s) {
                ties[worst].flagged = true;
                continue;
            }
        }
        let (a, b, c, with_drift) = solve(ties, &used, min_span_s);
        for t in ties.iter_mut() {
            t.residual = t.t_ref - (a + b * (t.t_clock - c));
        }
        let rms = (used.iter().map(|&i| ties[i].residual.powi(2)).sum::<f64>() / used.len() as f64)
            .sqrt();
        return Ok(ClockFit {
            offset_s: a - b * c,
            drift_ppm: (b - 1.0) * 1e6,
            n_ties: used.len(),
            rms_residual_s: rms,
            with_drift,
        });
    }
}

/// The mobile IMU's motion ties: the camera's motion events paired with the starts and stops
/// the IMU's motion detector found (both on their own clocks, s).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionTies {
    /// the ties (kind `motion_start` / `motion_stop`)
    pub ties: Vec<Tie>,
    /// the IMU's rest intervals the coil flips may be taken from (sensor clock)
    pub rest: Vec<(f64, f64)>,
    /// how they were paired, for the report
    pub note: String,
}

/// Pair the camera's starts and stops with the IMU's by what can be true: with as many of each,
/// in order; otherwise the camera's first start is the IMU's first start of motion and its last
/// stop the IMU's last stop (a detector that also fires on slow stretches or short halts the camera
/// did not mark). A pairing whose ties imply a clock drift beyond `max_drift_ppm` over more than
/// 60 s is refused. Rest, for the coil flips, is before the first start, after the last stop and
/// in every paired stop-to-start gap of at least `min_rest_s`.
pub fn pair_motion(
    imu: (&[f64], &[f64]),
    camera: (&[f64], &[f64]),
    sigma: f64,
    max_drift_ppm: f64,
    min_rest_s: f64,
) -> Result<MotionTies, String> {
    let ((starts, stops), (cs, ce)) = (imu, camera);
    let mut ties = Vec::new();
    let in_order = starts.len() == cs.len() && stops.len() == ce.len();
    let note = if in_order {
        ties.extend(
            starts
                .iter()
                .zip(cs)
                .map(|(&s, &c)| Tie::new(TieKind::MotionStart, s, c, sigma)),
        );
        ties.extend(
            stops
                .iter()
                .zip(ce)
                .map(|(&s, &c)| Tie::new(TieKind::MotionStop, s, c, sigma)),
        );
        format!(
            "{} starts and {} stops, paired in order",
            cs.len(),
            ce.len()
        )
    } else {
        if let (Some(&s), Some(&c)) = (starts.first(), cs.first()) {
            ties.push(Tie::new(TieKind::MotionStart, s, c, sigma));
        }
        if let (Some(&s), Some(&c)) = (stops.last(), ce.last()) {
            ties.push(Tie::new(TieKind::MotionStop, s, c, sigma));
        }
        format!(
            "the IMU shows {} starts and {} stops, the camera {} and {}: the first start and the last stop paired",
            starts.len(),
            stops.len(),
            cs.len(),
            ce.len()
        )
    };
    if let (Some(a), Some(b)) = (
        ties.iter().min_by(|x, y| x.t_clock.total_cmp(&y.t_clock)),
        ties.iter().max_by(|x, y| x.t_clock.total_cmp(&y.t_clock)),
    ) {
        let span = b.t_clock - a.t_clock;
        if span > 60.0 {
            let drift = ((b.t_ref - a.t_ref) / span - 1.0) * 1e6;
            if drift.abs() > max_drift_ppm {
                return Err(format!(
                    "{note}, which implies a drift of {drift:.0} ppm (more than {max_drift_ppm} ppm): the motion events cannot be paired"
                ));
            }
        }
    }
    let mut rest = Vec::new();
    match (starts.first(), stops.last()) {
        (Some(&s0), Some(&e1)) => {
            rest.push((f64::NEG_INFINITY, s0 - 0.5));
            for (e, s) in stops.iter().zip(starts.iter().skip(1)) {
                if s - e >= min_rest_s {
                    rest.push((e + 0.5, s - 0.5));
                }
            }
            rest.push((e1 + 0.5, f64::INFINITY));
        }
        _ => rest.push((f64::NEG_INFINITY, f64::INFINITY)),
    }
    Ok(MotionTies { ties, rest, note })
}

/// Rest and motion of an IMU: the start and stop instants of every motion between two rests
/// (sensor clock).
///
/// The thresholds of the rest and motion detector [`motion_events`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestDetector {
    /// the moving windows' length, samples
    pub win: usize,
    /// the gyro magnitude's moving σ at rest, rad/s (at least)
    pub gyr_rest: f64,
    /// the x-acceleration's moving σ at rest, m/s² (at least)
    pub acc_rest: f64,
    /// the shortest rest, s
    pub min_rest_s: f64,
    /// how far the x-acceleration leaves a rest's level at a start or stop, m/s²
    pub acc_eps: f64,
}

impl Default for RestDetector {
    /// The detector `sync` ties the mobile IMU's clock with (51 samples, 0.01 rad/s, 0.05 m/s²,
    /// 1 s, 0.05 m/s²).
    fn default() -> Self {
        RestDetector {
            win: 51,
            gyr_rest: 0.01,
            acc_rest: 0.05,
            min_rest_s: 1.0,
            acc_eps: 0.05,
        }
    }
}

/// Rest is where the moving standard deviations (centred window of `win` samples) of the gyro
/// magnitude and of the x-acceleration stay below `gyr_rest` rad/s and `acc_rest` m/s² for at
/// least `min_rest_s` (a slow climb can keep the gyros quiet, never the accelerometers); each
/// threshold is raised to 3 × its moving deviation in the quietest second where the sensor is noisier. Between two rests the start is
/// the last sample before the x-acceleration (moving mean of 5 samples) leaves the first rest's
/// level by more than `acc_eps`, the stop the first sample after it last differs from the second
/// rest's level by more than `acc_eps`.
pub fn motion_events(
    t: &[f64],
    acc_x: &[f64],
    gyr: [&[f64]; 3],
    rd: &RestDetector,
) -> (Vec<f64>, Vec<f64>) {
    let mut sums = RestSums::with_capacity(t.len());
    sums.push_batch(acc_x, gyr);
    motion_events_of_sums(t, &sums, crate::dr::median_dt(t), rd)
}

/// The gyro magnitude [`motion_events`] reads.
pub fn gyro_norm(x: f64, y: f64, z: f64) -> f64 {
    (x.powi(2) + y.powi(2) + z.powi(2)).sqrt()
}

/// The running sums [`motion_events`] reads: of the gyro magnitude, the x-acceleration and
/// their squares, built a sample at a time (a caller reading the IMU a batch at a time keeps
/// these, not the columns).
#[derive(Debug, Clone)]
pub struct RestSums {
    p1: Vec<f64>,
    p2: Vec<f64>,
    pa: Vec<f64>,
    pa2: Vec<f64>,
}

impl RestSums {
    /// Room for `n` samples.
    pub fn with_capacity(n: usize) -> Self {
        let v = || {
            let mut v = Vec::with_capacity(n + 1);
            v.push(0.0);
            v
        };
        Self {
            p1: v(),
            p2: v(),
            pa: v(),
            pa2: v(),
        }
    }

    /// The next samples' x-accelerations and rates (the gyro magnitude taken here).
    pub fn push_batch(&mut self, acc_x: &[f64], gyr: [&[f64]; 3]) {
        for (i, &a) in acc_x.iter().enumerate() {
            self.push(a, gyro_norm(gyr[0][i], gyr[1][i], gyr[2][i]));
        }
    }

    /// The next sample's x-acceleration and gyro magnitude ([`gyro_norm`]).
    pub fn push(&mut self, acc_x: f64, g: f64) {
        let i = self.p1.len() - 1;
        self.p1.push(self.p1[i] + g);
        self.p2.push(self.p2[i] + g * g);
        self.pa.push(self.pa[i] + acc_x);
        self.pa2.push(self.pa2[i] + acc_x * acc_x);
    }
}

/// [`motion_events`] from the running sums of the samples at `t`, `dt0` apart (the median).
pub fn motion_events_of_sums(
    t: &[f64],
    sums: &RestSums,
    dt0: f64,
    rd: &RestDetector,
) -> (Vec<f64>, Vec<f64>) {
    let RestDetector {
        win,
        gyr_rest,
        acc_rest,
        min_rest_s,
        acc_eps,
    } = *rd;
    let n = t.len();
    if n < 2 * win + 2 {
        return (Vec::new(), Vec::new());
    }
    let RestSums { p1, p2, pa, pa2 } = sums;
    let window = |i: usize, h: usize| (i.saturating_sub(h), (i + h + 1).min(n));
    let msd = |s1: &Vec<f64>, s2: &Vec<f64>, i: usize| -> f64 {
        let (a, b) = window(i, win / 2);
        let m = (b - a) as f64;
        let mean = (s1[b] - s1[a]) / m;
        ((s2[b] - s2[a]) / m - mean * mean).max(0.0).sqrt()
    };
    // the thresholds adapt to the sensor: at least 3 × the moving deviation of the quietest
    // second (the smallest median over 1-s blocks: a gyro deliberately corrupted with noise, as on
    // the seed's route 3, still has a quiet rest; a percentile over the whole recording lands in
    // the motion when the rests are short, and a strong vibration then lifts the threshold above
    // the start's own step)
    let block = ((1.0 / dt0.max(1e-9)).round() as usize).max(win);
    let quiet = |f: &dyn Fn(usize) -> f64| -> f64 {
        let mut best = f64::INFINITY;
        for b0 in (0..n).step_by(block) {
            let mut v: Vec<f64> = (b0..(b0 + block).min(n)).step_by(3).map(f).collect();
            v.sort_by(f64::total_cmp);
            best = best.min(v[v.len() / 2]);
        }
        best
    };
    let gyr_lim = gyr_rest.max(3.0 * quiet(&|i| msd(p1, p2, i)));
    let acc_lim = acc_rest.max(3.0 * quiet(&|i| msd(pa, pa2, i)));
    let still = |i: usize| msd(p1, p2, i) < gyr_lim && msd(pa, pa2, i) < acc_lim;
    let ma = |i: usize| -> f64 {
        let (a, b) = window(i, 2);
        (pa[b] - pa[a]) / (b - a) as f64
    };
    let mut rests: Vec<(usize, usize)> = Vec::new();
    let mut i = 0;
    while i < n {
        if still(i) {
            let s = i;
            while i < n && still(i) {
                i += 1;
            }
            if t[i - 1] - t[s] >= min_rest_s {
                rests.push((s, i - 1));
            }
        } else {
            i += 1;
        }
    }
    let level = |(s, e): (usize, usize)| (pa[e + 1] - pa[s]) / (e + 1 - s) as f64;
    let (mut starts, mut stops) = (Vec::new(), Vec::new());
    for w in rests.windows(2) {
        let (r0, r1) = (w[0], w[1]);
        let (l0, l1) = (level(r0), level(r1));
        // the centred windows see motion up to win/2 samples early: search from inside the rests
        let from = r0.1.saturating_sub(win).max(r0.0);
        let to = (r1.0 + win).min(r1.1);
        let Some(j) = (from..to).find(|&j| (ma(j) - l0).abs() > acc_eps) else {
            continue;
        };
        let Some(k) = (from..to).rev().find(|&k| (ma(k) - l1).abs() > acc_eps) else {
            continue;
        };
        if k <= j {
            continue;
        }
        starts.push(t[j.saturating_sub(1)]);
        stops.push(t[(k + 1).min(n - 1)]);
    }
    (starts, stops)
}

/// Ties from switching edges (sensor clock) to the schedule's switching instants
/// `first + j·h` (reference clock): each edge is mapped through the `coarse` model and paired with
/// the nearest instant if it lies within `tol` of it (missing edges leave gaps, nothing else).
pub fn flip_ties(
    edges: &[f64],
    coarse: &dyn Fn(f64) -> f64,
    first: f64,
    h: f64,
    tol: f64,
    sigma: f64,
) -> Vec<Tie> {
    edges
        .iter()
        .filter_map(|&e| {
            let r = coarse(e);
            let j = ((r - first) / h).round();
            let grid = first + j * h;
            (j >= 0.0 && (r - grid).abs() < tol)
                .then(|| Tie::new(TieKind::CoilFlip, e, grid, sigma))
        })
        .collect()
}

/// Ties of every switching edge of a clock that only the flips tie (the reference IMU), its
/// first edge at the schedule's first instant `first`. A model without drift maps the edges only
/// while the clock's drift has moved them less than `tol` (−23 ppm: a quarter of a 0.5 s half
/// period after 1.5 hours), so the edges are matched over a window that doubles, from
/// `start_span_s`, each time with the model fitted to the ties so far (`fit_clock`, k and floor as
/// there); the last fit's ties are returned.
pub fn tracked_flip_ties(
    edges: &[f64],
    first: f64,
    h: f64,
    tol: f64,
    sigma: f64,
    start_span_s: f64,
) -> Vec<Tie> {
    let Some(&e0) = edges.first() else {
        return Vec::new();
    };
    let end = edges[edges.len() - 1];
    let mut model = ClockFit {
        offset_s: first - e0,
        drift_ppm: 0.0,
        n_ties: 0,
        rms_residual_s: 0.0,
        with_drift: false,
    };
    let mut span = start_span_s.max(h);
    loop {
        let upto = edges.partition_point(|&e| e <= e0 + span);
        let mut ties = flip_ties(&edges[..upto], &|x| model.to_ref(x), first, h, tol, sigma);
        if e0 + span >= end {
            return ties;
        }
        if let Ok(fit) = fit_clock(&mut ties, 60.0, 5.0, 0.02) {
            model = fit;
        }
        span *= 2.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn many_detected_stops_pair_first_start_and_last_stop() {
        // the IMU's clock runs 100 s behind the camera's; its detector also sees two halts
        let starts = [10.0, 200.0, 420.0];
        let stops = [150.0, 380.0, 600.0];
        let m = pair_motion((&starts, &stops), (&[110.0], &[700.0]), 0.01, 300.0, 3.0).unwrap();
        assert_eq!(m.ties.len(), 2);
        assert_eq!((m.ties[0].t_clock, m.ties[1].t_clock), (10.0, 600.0));
        assert!(m.note.contains("first start and the last stop"));
        assert_eq!(m.rest.first().unwrap().1, 9.5);
        assert_eq!(m.rest.len(), 4, "{:?}", m.rest);
        // one start and one stop each, paired in order, but the IMU's stop is a halt: refused
        let e = pair_motion(
            (&starts[..1], &stops[..1]),
            (&[110.0], &[700.0]),
            0.01,
            300.0,
            3.0,
        )
        .unwrap_err();
        assert!(e.contains("ppm"), "{e}");
    }
    use crate::rng::Rng;

    #[test]
    fn edge_matching_survives_missing_flips() {
        // a sensor clock 12.3 s ahead with 30 ppm drift; flips every 0.5 s from t_ref = 1.0;
        // every 7th and 11th flip is missing, and the coarse model is 40 ms off
        let (off, drift) = (-12.3, 30.0);
        let clock = |t_ref: f64| (t_ref - off) / (1.0 + drift * 1e-6);
        let edges: Vec<f64> = (0..900)
            .filter(|k| k % 7 != 3 && k % 11 != 5)
            .map(|k| clock(1.0 + 0.5 * k as f64))
            .collect();
        let coarse = |t: f64| off + t + 0.040;
        let mut ties = flip_ties(&edges, &coarse, 1.0, 0.5, 0.1, 0.002);
        assert_eq!(ties.len(), edges.len());
        let f = fit_clock(&mut ties, 60.0, 5.0, 0.01).unwrap();
        assert!(
            (f.offset_s - off).abs() < 1e-9 && (f.drift_ppm - drift).abs() < 1e-6,
            "{f:?}"
        );
    }

    #[test]
    fn leave_one_out_by_leverage_equals_the_refit() {
        let mut rng = crate::rng::Rng::new(3);
        let ties: Vec<Tie> = (0..300)
            .map(|j| {
                let x = j as f64 * 7.3;
                let sigma = if j % 3 == 0 { 0.002 } else { 0.0096 };
                Tie::new(
                    TieKind::CoilFlip,
                    x,
                    4.8 + (1.0 - 20e-6) * x + sigma * rng.normal(),
                    sigma,
                )
            })
            .collect();
        let used: Vec<usize> = (0..ties.len()).collect();
        let fast = leave_one_out(&ties, &used, 60.0);
        for (q, &i) in used.iter().enumerate() {
            let others: Vec<usize> = used.iter().copied().filter(|&j| j != i).collect();
            let (a, b, c, _) = solve(&ties, &others, 60.0);
            let slow = ties[i].t_ref - (a + b * (ties[i].t_clock - c));
            assert!(
                (fast[q] - slow).abs() < 1e-9,
                "tie {i}: {} vs {slow}",
                fast[q]
            );
        }
    }

    #[test]
    fn flips_over_ten_hours_of_a_drifting_clock_are_all_matched() {
        // −23 ppm over 10 h moves the last edge 0.83 s: beyond a half period of 0.5 s
        let (first, h, drift) = (4.87, 0.5, -23e-6);
        let edges: Vec<f64> = (0..72_000)
            .map(|j| (first + j as f64 * h - 4.8) / (1.0 + drift))
            .collect();
        let naive = flip_ties(
            &edges,
            &|x| first + (x - edges[0]),
            first,
            h,
            0.25 * h,
            0.002,
        );
        assert!(
            naive.len() < edges.len() / 2,
            "{} of {}",
            naive.len(),
            edges.len()
        );
        let mut ties = tracked_flip_ties(&edges, first, h, 0.25 * h, 0.002, 60.0);
        assert_eq!(ties.len(), edges.len());
        let fit = fit_clock(&mut ties, 60.0, 5.0, 0.02).unwrap();
        assert!(
            (fit.drift_ppm - drift * 1e6).abs() < 1e-3,
            "{}",
            fit.drift_ppm
        );
        for (j, t) in ties.iter().enumerate() {
            assert!((t.t_ref - (first + j as f64 * h)).abs() < 1e-9, "tie {j}");
        }
    }

    #[test]
    fn a_synthetic_clock_is_recovered_and_a_corrupted_tie_is_flagged() {
        let (off, drift) = (-7.3125, 42.0);
        let mut r = Rng::new(2);
        let mut ties: Vec<Tie> = (0..40)
            .map(|k| {
                let tc = 3.0 + k as f64 * 12.0;
                Tie::new(
                    TieKind::CoilFlip,
                    tc,
                    off + (1.0 + drift * 1e-6) * tc + r.gauss(0.002),
                    0.002,
                )
            })
            .collect();
        ties[17].t_ref += 0.4; // a corrupted tie
        let f = fit_clock(&mut ties, 60.0, 5.0, 0.01).unwrap();
        assert!(ties[17].flagged && ties.iter().filter(|t| t.flagged).count() == 1);
        assert!(
            (f.offset_s - off).abs() < 0.003 && (f.drift_ppm - drift).abs() < 3.0,
            "{f:?}"
        );
        assert!(f.with_drift && f.n_ties == 39 && f.rms_residual_s < 0.004);
        // ties over a short span give the offset only
        let mut short: Vec<Tie> = (0..4)
            .map(|k| Tie::new(TieKind::UwbScreen, k as f64, off + k as f64, 0.01))
            .collect();
        let f = fit_clock(&mut short, 60.0, 5.0, 0.01).unwrap();
        assert!(!f.with_drift && f.drift_ppm == 0.0 && (f.offset_s - off).abs() < 1e-12);
        assert!(fit_clock(&mut [], 60.0, 5.0, 0.01).is_err());
    }
}
