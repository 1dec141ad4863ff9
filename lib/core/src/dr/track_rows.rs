//! The dead reckoning a sample at a time: its signal rows from a [`SignalRows`] source (memory or
//! a store on disk), each sample's result handed out as a [`DrRow`], the barometric heights
//! as the fixes it fuses ([`BaroPicker`] chooses them). [`super::run`] is this over a whole
//! recording; `fuse dr` runs it over a store, so that a 10-hour track never sits in memory.

use super::config::DrConfig;
use super::predictor::Predictor;
use super::row::SignalRows;
use super::state::{fuse_height, initial_cov, Flags, Start};
use crate::motion::{Cov, State};
use crate::rotation::quat_normalize;
use crate::store::Record;

/// One sample of the dead-reckoned track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrRow {
    /// time, s
    pub t: f64,
    /// the state (5.21), quaternion normalised
    pub x: State,
    /// σ of x, y, z, m
    pub sd: [f64; 3],
    /// the modifications applied
    pub flags: Flags,
}

impl Record for DrRow {
    const LEN: usize = 18;

    fn write(&self, out: &mut [f64]) {
        out[0] = self.t;
        out[1..11].copy_from_slice(self.x.as_slice());
        out[11..14].copy_from_slice(&self.sd);
        let f = self.flags;
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        out[14..18].copy_from_slice(&[b(f.zupt), b(f.curve), b(f.slope), b(f.speed_set)]);
    }

    fn read(v: &[f64]) -> Self {
        DrRow {
            t: v[0],
            x: State::from_column_slice(&v[1..11]),
            sd: [v[11], v[12], v[13]],
            flags: Flags {
                zupt: v[14] != 0.0,
                curve: v[15] != 0.0,
                slope: v[16] != 0.0,
                speed_set: v[17] != 0.0,
            },
        }
    }
}

/// A barometric height (5.47) the dead reckoning fuses at the sample of time `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroFix {
    /// the sample's time, s
    pub t: f64,
    /// the height, m
    pub z: f64,
}

/// Which heights are fused: from the first sample's time on, the first finite one, then the
/// first finite one at least `interval` s after the last one fused (seed 5.3.2.4).
#[derive(Debug, Clone, Copy)]
pub struct BaroPicker {
    next: Option<f64>,
    interval: f64,
}

impl BaroPicker {
    /// One height every `interval` s.
    pub fn new(interval: f64) -> Self {
        BaroPicker {
            next: None,
            interval,
        }
    }

    /// Whether the height `z` of the sample at `t` (the samples in order) is fused.
    pub fn take(&mut self, t: f64, z: f64) -> bool {
        let next = *self.next.get_or_insert(t);
        if t >= next && z.is_finite() {
            self.next = Some(t + self.interval);
            return true;
        }
        false
    }
}

/// What a dead reckoning run is given besides its signal rows.
pub struct DrRun<'a> {
    /// the sample times, s
    pub t: &'a [f64],
    /// their median interval ([`super::median_dt`] of `t`), s: the covariance's spans are
    /// counted in it
    pub dt: f64,
    /// the start pose
    pub start: &'a Start,
    /// the configuration
    pub cfg: &'a DrConfig,
    /// the heights to fuse, in time order, each at a sample's time
    pub fixes: &'a [BaroFix],
}

/// The dead reckoning (5.22) with the covariance (5.52) over the rows of `sig`, with the
/// modifications of 5.3.2 as configured: `each` gets every sample's row in order (its σ from
/// the covariance at the end of the span before, [`DrConfig::cov_span_s`]), `progress` the
/// sample index now and then. Returns the covariance at the end.
pub fn run_rows(
    r: &DrRun,
    sig: &mut dyn SignalRows,
    each: &mut dyn FnMut(&DrRow),
    progress: &mut dyn FnMut(usize),
) -> Cov {
    let (t, cfg, start) = (r.t, r.cfg, r.start);
    let mut x = State::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(&start.pos);
    x.fixed_rows_mut::<3>(3).copy_from(&start.vel);
    x.fixed_rows_mut::<4>(6)
        .copy_from(&quat_normalize(&start.q));
    let mut qxx = initial_cov(cfg);
    let mut pred = Predictor::new(cfg, start.vel.norm());
    // a span of the covariance's propagation at most: `dr.cov_span_s` at the median Δt
    let span_max = super::samples_in(cfg.cov_span_s, r.dt.max(1e-9));
    let mut fixes = r.fixes.iter().peekable();
    for (k, &tk) in t.iter().enumerate() {
        let flags = if k > 0 {
            // a fix, and the covariance returned at the end, need the covariance at their sample
            let close = k + 1 == t.len() || fixes.peek().is_some_and(|f| f.t <= tk);
            pred.step_spanned(&sig.row(k), &mut x, &mut qxx, close, span_max)
                .flags
        } else {
            Flags::default()
        };
        while let Some(f) = fixes.next_if(|f| f.t <= tk) {
            if f.t == tk {
                fuse_height(&mut x, &mut qxx, f.z, cfg.baro.sigma_m);
            }
        }
        each(&DrRow {
            t: tk,
            x,
            sd: [qxx[(0, 0)].sqrt(), qxx[(1, 1)].sqrt(), qxx[(2, 2)].sqrt()],
            flags,
        });
        if k % 8192 == 0 {
            // forwards only: no row before this one is read again
            sig.forget_before(k);
            progress(k);
        }
    }
    qxx
}
