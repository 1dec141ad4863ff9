//! [`crate::dr::process`] a chunk at a time: the IMU goes in as it is read, the signals come
//! out as soon as they are final, the same numbers bit for bit. Each stage holds what its
//! windows and its runs still need (a smoothing window, the stretch since the last barrier of
//! a peak extraction, an undecided level run), not the recording.
//!
//! One concern per file: `col` (a column from a sample on), `window` (moving average and
//! variance), `peaks` (peak extraction), `tilt` (level runs and gravity compensation), `gentle`
//! (gentle starts and stops). This file wires them in the order of [`crate::dr::process`].

mod col;
mod gentle;
mod peaks;
mod tilt;
mod window;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;

use super::config::DrConfig;
use super::signals::{Corruption, ImuSlices, ProcessParams, Signals};
use crate::inertial::{Channel, Gravity};
use col::Col;
use gentle::{GentleInput, GentleStream};
use peaks::PeakStream;
use tilt::{TiltInput, TiltStream};
use window::MovingWindow;

/// One smoothed and extracted channel in the making.
#[derive(Debug)]
struct ChannelStream {
    window: MovingWindow,
    peaks: PeakStream,
    smooth: Col,
    var: Col,
    extracted: Col,
}

impl ChannelStream {
    fn new(n: usize, p: crate::inertial::PeakParams) -> Self {
        Self {
            window: MovingWindow::new(n, true),
            peaks: PeakStream::new(p),
            smooth: Col::default(),
            var: Col::default(),
            extracted: Col::default(),
        }
    }

    /// Smooth and extract what the samples fed so far allow.
    fn advance(&mut self, finished: bool) {
        let w = self.window.advance(finished);
        let mut ext = Vec::with_capacity(w.mean.len());
        self.peaks.feed(w.mean.iter().copied(), &mut ext);
        if finished {
            self.peaks.finish(&mut ext);
        }
        w.mean.into_iter().for_each(|v| self.smooth.push(v));
        w.var.into_iter().for_each(|v| self.var.push(v));
        ext.into_iter().for_each(|v| self.extracted.push(v));
    }

    /// The rows before `b`, moved out.
    fn take(&mut self, b: usize) -> Channel {
        Channel {
            smooth: self.smooth.take_until(b),
            var: self.var.take_until(b),
            extracted: self.extracted.take_until(b),
        }
    }
}

/// The IMU processing (seed 5.2) over a stream of samples.
#[derive(Debug)]
pub struct SignalStream {
    pp: ProcessParams,
    dt0: f64,
    t_last: Option<f64>,
    finished: bool,
    dt: Col,
    acc: [Col; 3],
    gyr: [ChannelStream; 3],
    acc_raw: [MovingWindow; 3],
    acc_raw_var: [Col; 3],
    az_window: MovingWindow,
    az_level: Col,
    /// samples whose level indicator is pushed
    near_done: usize,
    tilt: TiltStream,
    roll: Col,
    pitch: Col,
    level: Col<bool>,
    dynamic: [Col; 3],
    dyn_acc: [ChannelStream; 3],
    /// samples given to the gentle starts
    gentle_done: usize,
    gentle: Option<GentleStream>,
    /// the forward acceleration's extraction with the gentle starts
    acc0_extracted: Col,
    corruption: Option<(Corruption, crate::rng::Rng)>,
    /// the rows before this one are taken
    taken: usize,
}

impl SignalStream {
    /// A stream processed with `cfg`, its samples `dt0` apart (the median interval, which
    /// sets the windows in samples and the first Δt).
    pub fn new(cfg: &DrConfig, dt0: f64) -> Self {
        let pp = ProcessParams::new(cfg, dt0);
        let ch = |p| ChannelStream::new(pp.n, p);
        Self {
            dt0,
            t_last: None,
            finished: false,
            dt: Col::default(),
            acc: Default::default(),
            gyr: [ch(pp.gyr), ch(pp.gyr), ch(pp.gyr)],
            acc_raw: [0, 1, 2].map(|_| MovingWindow::new(pp.n, true)),
            acc_raw_var: Default::default(),
            az_window: MovingWindow::new(pp.nl, false),
            az_level: Col::default(),
            near_done: 0,
            tilt: TiltStream::new(pp.tilt),
            roll: Col::default(),
            pitch: Col::default(),
            level: Col::default(),
            dynamic: Default::default(),
            dyn_acc: [ch(pp.acc), ch(pp.acc), ch(pp.acc)],
            gentle_done: 0,
            gentle: pp.gentle.map(GentleStream::new),
            acc0_extracted: Col::default(),
            corruption: pp.corruption.map(|c| (c, crate::rng::Rng::new(c.seed))),
            taken: 0,
            pp,
        }
    }

    /// Append the next samples (in time order, after those pushed before).
    pub fn push(&mut self, imu: &ImuSlices) {
        assert!(!self.finished, "push after finish");
        for &t in imu.t {
            self.dt.push(self.t_last.map_or(self.dt0, |t0| t - t0));
            self.t_last = Some(t);
        }
        for i in 0..3 {
            imu.acc[i].iter().for_each(|&v| self.acc[i].push(v));
            self.gyr[i].window.feed(imu.gyr[i].iter().copied());
            self.acc_raw[i].feed(imu.acc[i].iter().copied());
        }
        self.az_window.feed(imu.acc[2].iter().copied());
        self.advance();
    }

    /// The recording is complete: every row becomes final.
    pub fn finish(&mut self) {
        self.finished = true;
        self.advance();
    }

    /// Rows final but not yet taken.
    pub fn ready(&self) -> usize {
        let mut end = self.acc0_extracted.end().min(self.roll.end());
        for i in 0..3 {
            end = end
                .min(self.gyr[i].extracted.end())
                .min(self.dyn_acc[i].extracted.end())
                .min(self.acc_raw_var[i].end());
        }
        end - self.taken
    }

    /// The final rows not taken yet, in order (their first one follows the last taken).
    pub fn take(&mut self) -> Signals {
        let b = self.taken + self.ready();
        let mut gyr = [0, 1, 2].map(|i| self.gyr[i].take(b));
        if let Some((c, rng)) = &mut self.corruption {
            for (e, v) in gyr[2].extracted.iter_mut().zip(&mut gyr[2].var) {
                *e += rng.gauss(c.sigma);
                *v += c.sigma * c.sigma * c.var_factor;
            }
        }
        let mut acc = [0, 1, 2].map(|i| self.dyn_acc[i].take(b));
        acc[0].extracted = self.acc0_extracted.take_until(b);
        self.taken = b;
        Signals {
            dt: self.dt.take_until(b),
            gyr,
            gravity: Gravity {
                roll: self.roll.take_until(b),
                pitch: self.pitch.take_until(b),
                level: self.level.take_until(b),
                dynamic: [0, 1, 2].map(|i| self.dynamic[i].take_until(b)),
            },
            acc,
            acc_raw_var: [0, 1, 2].map(|i| self.acc_raw_var[i].take_until(b)),
        }
    }

    /// Run every stage as far as its inputs allow, in the order of [`crate::dr::process`].
    fn advance(&mut self) {
        let fin = self.finished;
        for i in 0..3 {
            self.gyr[i].advance(fin);
            self.acc_raw_var[i].extend(self.acc_raw[i].advance(fin).var);
        }
        self.az_level.extend(self.az_window.advance(fin).mean);
        self.push_near();
        self.propagate_tilt();
        for c in &mut self.dyn_acc {
            c.advance(fin);
        }
        self.extend_gentle();
    }

    /// The roll and pitch rates that tilt the sensor (smoothed or extracted).
    fn tilt_rate(&self, i: usize, k: usize) -> f64 {
        match self.pp.tilt_smoothed {
            true => self.gyr[i].smooth.get(k),
            false => self.gyr[i].extracted.get(k),
        }
    }

    /// The level indicator of every sample whose inputs are in.
    fn push_near(&mut self) {
        let end = self
            .az_level
            .end()
            .min(self.gyr[0].extracted.end())
            .min(self.gyr[1].extracted.end());
        for k in self.near_done..end {
            let rates = [self.gyr[0].extracted.get(k), self.gyr[1].extracted.get(k)];
            let tilt = [self.tilt_rate(0, k), self.tilt_rate(1, k)];
            let near = self.pp.tilt.near_level(self.az_level.get(k), rates, tilt);
            self.tilt.push_near(near);
        }
        self.near_done = self.near_done.max(end);
        self.az_level.drop_before(self.near_done);
        if self.finished {
            self.tilt.finish();
        }
    }

    /// The tilt and the dynamic accelerations of every sample whose level flag is decided.
    fn propagate_tilt(&mut self) {
        let ready = self.tilt.ready();
        let end = ready.end.min(self.gyr[2].extracted.end());
        for k in ready.start..end {
            let inp = TiltInput {
                w: Vector3::new(
                    self.tilt_rate(0, k),
                    self.tilt_rate(1, k),
                    self.gyr[2].extracted.get(k),
                ),
                dt: self.dt.get(k),
                acc: [0, 1, 2].map(|i| self.acc[i].get(k)),
            };
            let out = self.tilt.step(&inp);
            self.roll.push(out.roll);
            self.pitch.push(out.pitch);
            self.level.push(out.level);
            for i in 0..3 {
                self.dynamic[i].push(out.dynamic[i]);
                self.dyn_acc[i].window.feed([out.dynamic[i]]);
            }
        }
        for c in &mut self.acc {
            c.drop_before(end.max(ready.start));
        }
    }

    /// The forward acceleration's gentle starts and stops, as far as the samples allow.
    fn extend_gentle(&mut self) {
        let a0 = &self.dyn_acc[0];
        let mut end = a0.extracted.end();
        for v in &self.acc_raw_var {
            end = end.min(v.end());
        }
        let Some(g) = &mut self.gentle else {
            for k in self.gentle_done..end {
                self.acc0_extracted.push(a0.extracted.get(k));
            }
            self.gentle_done = self.gentle_done.max(end);
            return;
        };
        for k in self.gentle_done..end {
            let rest = self.acc_raw_var.iter().all(|v| v.get(k) < self.pp.zupt_eps);
            g.push(GentleInput {
                rest,
                smooth: a0.smooth.get(k),
                extracted: a0.extracted.get(k),
            });
        }
        self.gentle_done = self.gentle_done.max(end);
        let mut out = Vec::new();
        g.advance(self.finished, &mut out);
        self.acc0_extracted.extend(out);
    }
}

/// [`crate::dr::process`] through a [`SignalStream`], `chunk` samples at a time (the same
/// numbers; for the tests and for callers that want the whole recording's signals).
pub fn process_chunked(imu: &ImuSlices, cfg: &DrConfig, chunk: usize) -> Signals {
    let dt0 = super::median_dt(imu.t);
    let mut s = SignalStream::new(cfg, dt0);
    let mut all = Signals::default();
    let m = imu.t.len();
    let mut a = 0;
    while a < m {
        let b = (a + chunk.max(1)).min(m);
        s.push(&ImuSlices {
            t: &imu.t[a..b],
            acc: imu.acc.map(|c| &c[a..b]),
            gyr: imu.gyr.map(|c| &c[a..b]),
        });
        all.append(s.take());
        a = b;
    }
    s.finish();
    all.append(s.take());
    all
}
