//! The inertial processing (seed 5.2): raw samples into extracted rates and dynamic accelerations with their variances.

use super::config::DrConfig;

use crate::inertial::{
    gravity_compensation, moving_average, moving_variance, process_channel, Channel, Gravity,
    PeakParams, TiltParams,
};

/// Raw IMU samples on one clock.
#[derive(Debug, Clone, Copy)]
pub struct ImuSlices<'a> {
    /// time, s
    pub t: &'a [f64],
    /// accelerations x, y, z, m/s²
    pub acc: [&'a [f64]; 3],
    /// rates x, y, z, rad/s
    pub gyr: [&'a [f64]; 3],
}

/// The processed signals (seed 5.2).
#[derive(Debug, Clone, Default)]
pub struct Signals {
    /// per-sample Δt (Δt_0 = the median), s
    pub dt: Vec<f64>,
    /// rates: smoothed, variance, extracted
    pub gyr: [Channel; 3],
    /// gravity compensation: tilt, level flags, raw dynamic accelerations
    pub gravity: Gravity,
    /// dynamic accelerations: smoothed, variance (of the raw accelerations), extracted
    pub acc: [Channel; 3],
    /// windowed variance (5.4) of the raw accelerations
    pub acc_raw_var: [Vec<f64>; 3],
}

impl Signals {
    /// Free the columns the prediction does not read ([`crate::dr::Predictor`]: the smoothed
    /// roll and pitch rates and z-acceleration, the tilt roll, the raw dynamic accelerations),
    /// once nothing else will: a 10-hour run holds 400 MB less while it filters. A
    /// [`Signals::prefix`] or table of what is left is no longer whole.
    pub fn keep_predictor_inputs(&mut self) {
        let [gx, gy, _] = &mut self.gyr;
        let g = &mut self.gravity;
        let unread = [
            &mut gx.smooth,
            &mut gy.smooth,
            &mut self.acc[2].smooth,
            &mut g.roll,
        ];
        for v in unread.into_iter().chain(g.dynamic.iter_mut()) {
            *v = Vec::new();
        }
    }

    /// Append the rows of `o` (the signals of the samples after these).
    pub fn append(&mut self, o: Signals) {
        let Signals {
            dt,
            gyr,
            gravity,
            acc,
            acc_raw_var,
        } = o;
        self.dt.extend(dt);
        for (a, b) in self
            .gyr
            .iter_mut()
            .chain(&mut self.acc)
            .zip(gyr.into_iter().chain(acc))
        {
            a.smooth.extend(b.smooth);
            a.var.extend(b.var);
            a.extracted.extend(b.extracted);
        }
        let g = &mut self.gravity;
        g.roll.extend(gravity.roll);
        g.pitch.extend(gravity.pitch);
        g.level.extend(gravity.level);
        for (a, b) in g.dynamic.iter_mut().zip(gravity.dynamic) {
            a.extend(b);
        }
        for (a, b) in self.acc_raw_var.iter_mut().zip(acc_raw_var) {
            a.extend(b);
        }
    }

    /// Every per-sample number column (all but the level flags), in a fixed order.
    pub fn f64_columns(&self) -> Vec<&[f64]> {
        let Signals {
            dt,
            gyr,
            gravity,
            acc,
            acc_raw_var,
        } = self;
        let crate::inertial::Gravity {
            roll,
            pitch,
            level: _,
            dynamic,
        } = gravity;
        let mut cols: Vec<&[f64]> = vec![dt, roll, pitch];
        for c in gyr.iter().chain(acc) {
            cols.extend([&c.smooth[..], &c.var, &c.extracted]);
        }
        cols.extend(dynamic.iter().chain(acc_raw_var).map(|v| &v[..]));
        cols
    }

    /// The columns of [`Signals::f64_columns`], in its order, to fill (`fuse`'s kept signals).
    pub fn f64_columns_mut(&mut self) -> Vec<&mut Vec<f64>> {
        let Signals {
            dt,
            gyr,
            gravity,
            acc,
            acc_raw_var,
        } = self;
        let crate::inertial::Gravity {
            roll,
            pitch,
            level: _,
            dynamic,
        } = gravity;
        let mut cols = vec![dt, roll, pitch];
        for c in gyr.iter_mut().chain(acc) {
            cols.extend([&mut c.smooth, &mut c.var, &mut c.extracted]);
        }
        cols.extend(dynamic.iter_mut().chain(acc_raw_var));
        cols
    }

    /// The signals of the first `k` samples (a window at the recording's start).
    pub fn prefix(&self, k: usize) -> Signals {
        let cut = |v: &Vec<f64>| v[..k.min(v.len())].to_vec();
        let chan = |c: &crate::inertial::Channel| crate::inertial::Channel {
            smooth: cut(&c.smooth),
            var: cut(&c.var),
            extracted: cut(&c.extracted),
        };
        Signals {
            dt: cut(&self.dt),
            gyr: [chan(&self.gyr[0]), chan(&self.gyr[1]), chan(&self.gyr[2])],
            gravity: crate::inertial::Gravity {
                roll: cut(&self.gravity.roll),
                pitch: cut(&self.gravity.pitch),
                level: self.gravity.level[..k.min(self.gravity.level.len())].to_vec(),
                dynamic: [
                    cut(&self.gravity.dynamic[0]),
                    cut(&self.gravity.dynamic[1]),
                    cut(&self.gravity.dynamic[2]),
                ],
            },
            acc: [chan(&self.acc[0]), chan(&self.acc[1]), chan(&self.acc[2])],
            acc_raw_var: [
                cut(&self.acc_raw_var[0]),
                cut(&self.acc_raw_var[1]),
                cut(&self.acc_raw_var[2]),
            ],
        }
    }
}

/// Gentle starts and stops (beyond the seed, whose ε = 0.8 m/s² of Table 5.1 misses starts and
/// stops of 0.3–0.7 m/s²): where the platform leaves a rest of at least `min_rest` samples (or
/// comes to one) and the seed's extraction keeps no forward peak of that sign within `window`
/// samples after (before) it, the largest smoothed forward peak of that sign beyond `eps` in the
/// window is kept down to `flank` of its maximum, as (5.2.1) keeps a peak.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GentleStart {
    pub eps: f64,
    pub window: usize,
    pub min_rest: usize,
    pub flank: f64,
}

/// Seed 7.4.3's corruption of the extracted z-rate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Corruption {
    /// σ of the noise, rad/s
    pub sigma: f64,
    pub seed: u64,
    /// the variance added is σ² times this
    pub var_factor: f64,
}

impl GentleStart {
    fn extract(&self, rest: &[bool], ax: &mut crate::inertial::Channel) {
        let m = rest.len();
        // the length of the rest each sample lies in
        let mut run = vec![0usize; m];
        let mut k = 0;
        while k < m {
            let e = (k..m).find(|&j| rest[j] != rest[k]).unwrap_or(m);
            if rest[k] {
                run[k..e].fill(e - k);
            }
            k = e;
        }
        for k in 1..m {
            if rest[k - 1] && !rest[k] && run[k - 1] >= self.min_rest {
                self.keep(ax, k, (k + self.window).min(m), 1.0);
            }
            if !rest[k - 1] && rest[k] && run[k] >= self.min_rest {
                self.keep(ax, k.saturating_sub(self.window), k, -1.0);
            }
        }
    }

    /// Keep the largest peak of `sign` in [a, b) unless one is extracted there already.
    fn keep(&self, ax: &mut crate::inertial::Channel, a: usize, b: usize, sign: f64) {
        if a >= b || ax.extracted[a..b].iter().any(|v| v * sign > 0.0) {
            return;
        }
        let Some((i, peak)) = (a..b)
            .map(|i| (i, ax.smooth[i] * sign))
            .max_by(|p, q| p.1.total_cmp(&q.1))
        else {
            return;
        };
        if peak <= self.eps {
            return;
        }
        let floor = self.flank * peak;
        let m = ax.smooth.len();
        let (mut lo, mut hi) = (i, i + 1);
        while lo > 0 && ax.smooth[lo - 1] * sign > floor && ax.extracted[lo - 1] == 0.0 {
            lo -= 1;
        }
        while hi < m && ax.smooth[hi] * sign > floor && ax.extracted[hi] == 0.0 {
            hi += 1;
        }
        ax.extracted[lo..hi].copy_from_slice(&ax.smooth[lo..hi]);
    }
}

/// Median sample interval (selected, no sorted copy of the intervals: [`crate::select::select_rank`]).
pub fn median_dt(t: &[f64]) -> f64 {
    let n = t.len().saturating_sub(1);
    crate::select::select_rank(n, |i| t[i + 1] - t[i], n / 2).unwrap_or(0.0)
}

/// The samples in `seconds` at the interval `dt` (rounded, at least one): a span of the
/// covariance's propagation at most, the smoother's node interval.
pub fn samples_in(seconds: f64, dt: f64) -> usize {
    ((seconds / dt).round() as usize).max(1)
}

/// The processing's parameters in samples, from the configuration and the median Δt.
#[derive(Debug, Clone)]
pub(crate) struct ProcessParams {
    /// the smoothing window (odd)
    pub n: usize,
    /// the window of the level test's a_z (odd)
    pub nl: usize,
    pub gyr: PeakParams,
    pub acc: PeakParams,
    pub tilt: TiltParams,
    /// the tilt is propagated with the smoothed (else the extracted) roll and pitch rates
    pub tilt_smoothed: bool,
    /// the gentle starts and stops (None: off)
    pub gentle: Option<GentleStart>,
    /// ε_ZUPT of the rest test
    pub zupt_eps: f64,
    pub corruption: Option<Corruption>,
}

impl ProcessParams {
    /// The parameters for samples `dt0` apart.
    pub fn new(cfg: &DrConfig, dt0: f64) -> Self {
        let rate = if dt0 > 0.0 { 1.0 / dt0 } else { 200.0 };
        let len = |s: f64| (s * rate).round() as usize;
        let peaks = |eps: f64, dt_eps: f64| PeakParams {
            eps,
            min_len: len(dt_eps),
            flank: cfg.flank,
        };
        let smoothed = cfg.tilt_smoothed_rates;
        let s = cfg.gyro_z_corruption_dps.to_radians();
        // (5.63) enters Q_φφ divided by n where `variance_of_mean` holds
        let var_factor = if cfg.variance_of_mean {
            cfg.window as f64
        } else {
            1.0
        };
        Self {
            n: cfg.window,
            nl: (len(cfg.level_window_s) / 2) * 2 + 1,
            gyr: peaks(cfg.gyro_eps_dps.to_radians(), cfg.gyro_dt_eps_s),
            acc: peaks(cfg.acc_eps_mps2, cfg.acc_dt_eps_s),
            tilt: TiltParams {
                level_eps: cfg.level_eps_mps2,
                level_min_len: len(cfg.level_dt_s),
                calm_rad_s: match smoothed {
                    true => cfg.tilt_calm_dps.to_radians(),
                    false => f64::INFINITY,
                },
            },
            tilt_smoothed: smoothed,
            gentle: (cfg.start_acc_eps_mps2 > 0.0).then(|| GentleStart {
                eps: cfg.start_acc_eps_mps2,
                window: len(cfg.start_window_s),
                min_rest: len(0.5),
                flank: cfg.flank,
            }),
            zupt_eps: cfg.zupt_eps,
            corruption: (cfg.gyro_z_corruption_dps > 0.0).then_some(Corruption {
                sigma: s,
                seed: cfg.gyro_z_corruption_seed,
                var_factor,
            }),
        }
    }
}

/// The per-sample Δt: Δt_0 = `dt0` (the median), then the differences of `t`.
pub(crate) fn sample_dt(t: &[f64], dt0: f64) -> Vec<f64> {
    let mut dt = Vec::with_capacity(t.len());
    dt.push(dt0);
    dt.extend(t.windows(2).map(|w| w[1] - w[0]));
    dt.truncate(t.len());
    dt
}

/// Seed 5.2: smooth and extract the rates (5.2.1), compensate gravity with the tilt they give
/// (5.2.2), then smooth and extract the dynamic accelerations. [`crate::dr::SignalStream`]
/// gives the same numbers a chunk at a time.
pub fn process(imu: &ImuSlices, cfg: &DrConfig) -> Signals {
    let m = imu.t.len();
    let dt0 = median_dt(imu.t);
    let dt = sample_dt(imu.t, dt0);
    let pp = ProcessParams::new(cfg, dt0);
    let (n, pg, pa) = (pp.n, pp.gyr, pp.acc);
    let gyr = [0, 1, 2].map(|i| process_channel(imu.gyr[i], n, &pg));
    // of the raw accelerations only the windowed variance (5.4) is kept (the rest test)
    let acc_raw_var = imu
        .acc
        .map(|a| moving_variance(a, &moving_average(a, n), n));
    let az_level = moving_average(imu.acc[2], pp.nl);
    // beyond the seed: the tilt from the smoothed roll and pitch rates, which keep a slow
    // rotation onto a ramp that the extraction's threshold cuts away
    let tilt_rates = if pp.tilt_smoothed {
        [&gyr[0].smooth[..], &gyr[1].smooth[..]]
    } else {
        [&gyr[0].extracted[..], &gyr[1].extracted[..]]
    };
    let gravity = gravity_compensation(
        imu.acc,
        &az_level,
        [&gyr[0].extracted, &gyr[1].extracted, &gyr[2].extracted],
        tilt_rates,
        &dt,
        &pp.tilt,
    );
    let mut acc = [0, 1, 2].map(|i| process_channel(&gravity.dynamic[i], n, &pa));
    if let Some(gentle) = pp.gentle {
        let rest: Vec<bool> = (0..m)
            .map(|k| (0..3).all(|i| acc_raw_var[i][k] < pp.zupt_eps))
            .collect();
        gentle.extract(&rest, &mut acc[0]);
    }
    let mut gyr = gyr;
    if let Some(c) = pp.corruption {
        // seed 7.4.3: the extracted z-rate overlaid with noise, its variance adapted
        let mut rng = crate::rng::Rng::new(c.seed);
        for k in 0..m {
            gyr[2].extracted[k] += rng.gauss(c.sigma);
            gyr[2].var[k] += c.sigma * c.sigma * c.var_factor;
        }
    }
    Signals {
        dt,
        gyr,
        gravity,
        acc,
        acc_raw_var,
    }
}
