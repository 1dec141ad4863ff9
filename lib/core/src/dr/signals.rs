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
struct GentleStart {
    eps: f64,
    window: usize,
    min_rest: usize,
    flank: f64,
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

/// Median sample interval.
pub fn median_dt(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(|a, b| a.total_cmp(b));
    d[d.len() / 2]
}

/// Seed 5.2: smooth and extract the rates (5.2.1), compensate gravity with the tilt they give
/// (5.2.2), then smooth and extract the dynamic accelerations.
pub fn process(imu: &ImuSlices, cfg: &DrConfig) -> Signals {
    let m = imu.t.len();
    let dt0 = median_dt(imu.t);
    let rate = if dt0 > 0.0 { 1.0 / dt0 } else { 200.0 };
    let mut dt = Vec::with_capacity(m);
    dt.push(dt0);
    dt.extend(imu.t.windows(2).map(|w| w[1] - w[0]));
    let n = cfg.window;
    let len = |s: f64| (s * rate).round() as usize;
    let pg = PeakParams {
        eps: cfg.gyro_eps_dps.to_radians(),
        min_len: len(cfg.gyro_dt_eps_s),
        flank: cfg.flank,
    };
    let pa = PeakParams {
        eps: cfg.acc_eps_mps2,
        min_len: len(cfg.acc_dt_eps_s),
        flank: cfg.flank,
    };
    let gyr = [0, 1, 2].map(|i| process_channel(imu.gyr[i], n, &pg));
    // of the raw accelerations only the windowed variance (5.4) is kept (the rest test)
    let acc_raw_var = imu
        .acc
        .map(|a| moving_variance(a, &moving_average(a, n), n));
    let nl = (len(cfg.level_window_s) / 2) * 2 + 1;
    let az_level = moving_average(imu.acc[2], nl);
    // beyond the seed: the tilt from the smoothed roll and pitch rates, which keep a slow
    // rotation onto a ramp that the extraction's threshold cuts away
    let tilt_rates = if cfg.tilt_smoothed_rates {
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
        &TiltParams {
            level_eps: cfg.level_eps_mps2,
            level_min_len: len(cfg.level_dt_s),
            calm_rad_s: if cfg.tilt_smoothed_rates {
                cfg.tilt_calm_dps.to_radians()
            } else {
                f64::INFINITY
            },
        },
    );
    let mut acc = [0, 1, 2].map(|i| process_channel(&gravity.dynamic[i], n, &pa));
    if cfg.start_acc_eps_mps2 > 0.0 {
        let rest: Vec<bool> = (0..m)
            .map(|k| (0..3).all(|i| acc_raw_var[i][k] < cfg.zupt_eps))
            .collect();
        let gentle = GentleStart {
            eps: cfg.start_acc_eps_mps2,
            window: len(cfg.start_window_s),
            min_rest: len(0.5),
            flank: cfg.flank,
        };
        gentle.extract(&rest, &mut acc[0]);
    }
    let mut gyr = gyr;
    if cfg.gyro_z_corruption_dps > 0.0 {
        // seed 7.4.3: the extracted z-rate overlaid with noise, its variance adapted
        let s = cfg.gyro_z_corruption_dps.to_radians();
        let mut rng = crate::rng::Rng::new(cfg.gyro_z_corruption_seed);
        for k in 0..m {
            gyr[2].extracted[k] += rng.gauss(s);
            // (5.63) enters Q_φφ divided by n where `variance_of_mean` holds
            gyr[2].var[k] += s
                * s
                * if cfg.variance_of_mean {
                    cfg.window as f64
                } else {
                    1.0
                };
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
