//! Inertial signal processing (seed 5.1–5.2, SPEC §5): moving average and windowed variance,
//! peak extraction, gravity compensation with tilt reset, and the LMS filter of the barometer.
//!
//! Everything works on equally spaced samples (the IMU's 200 Hz); a window of odd order `n` is
//! centred on its sample. At the two ends the window is truncated to the samples that exist
//! (the seed pads with zeros, which would pull a resting accelerometer's 9.81 m/s² towards zero
//! over the first and last (n−1)/2 samples and fake a motion there).

use crate::rotation::{rot_x, rot_y};
use crate::G0;
use nalgebra::{Matrix3, Vector3};

/// Eq. (5.3): centred moving average of odd order `n` (`n = 1` returns the input).
pub fn moving_average(x: &[f64], n: usize) -> Vec<f64> {
    assert!(n % 2 == 1, "moving average needs an odd order");
    let j = n / 2;
    let m = x.len();
    // prefix sums relative to the first sample keep full precision on signals with a large mean
    let x0 = x.first().copied().unwrap_or(0.0);
    let mut pre = Vec::with_capacity(m + 1);
    pre.push(0.0f64);
    let mut s = 0.0;
    for &v in x {
        s += v - x0;
        pre.push(s);
    }
    (0..m)
        .map(|k| {
            let (a, b) = centred_window(k, j, m);
            x0 + (pre[b] - pre[a]) / (b - a) as f64
        })
        .collect()
}

/// Sample k's window `a..b` of half-width `j` among `m` samples, truncated at the ends.
pub(crate) fn centred_window(k: usize, j: usize, m: usize) -> (usize, usize) {
    (k.saturating_sub(j), (k + j + 1).min(m))
}

/// Eq. (5.4): windowed empirical variance about the window mean, divisor `n − 1`, for the same
/// centred windows as [`moving_average`] (truncated at the ends). Computed directly (not from
/// running sums of squares), so it stays exact for a 9.81 m/s² signal with 10⁻⁵ m²/s⁴ variance.
pub fn moving_variance(x: &[f64], mean: &[f64], n: usize) -> Vec<f64> {
    let j = n / 2;
    let m = x.len();
    window_variances(x, &mean[..m], 0, |k| centred_window(k, j, m))
}

/// [`window_variance`] of the samples `first`, `first` + 1, … (one per entry of `mean`, their
/// window means), sample k's window being `x[win(k).0..win(k).1]`; both ends of `win` advance by
/// 0 or 1 from one sample to the next (the centred windows, truncated at the ends). Each sum runs
/// in the same order as [`window_variance`]'s, so the numbers are the same to the bit; runs of
/// `LANES` windows of one length are summed side by side, which keeps the adder busy (one window
/// alone waits on each addition).
pub(crate) fn window_variances(
    x: &[f64],
    mean: &[f64],
    first: usize,
    win: impl Fn(usize) -> (usize, usize),
) -> Vec<f64> {
    const LANES: usize = 8;
    let mut out = Vec::with_capacity(mean.len());
    let mut i = 0;
    while i < mean.len() {
        let (a, b) = win(first + i);
        let lanes = i + LANES <= mean.len() && b - a >= 2 && {
            let (a_last, b_last) = win(first + i + LANES - 1);
            a_last == a + LANES - 1 && b_last == b + LANES - 1
        };
        if lanes {
            let mu: &[f64; LANES] = mean[i..i + LANES].try_into().expect("LANES means");
            out.extend(side_by_side(&x[a..b + LANES - 1], mu, b - a));
            i += LANES;
        } else {
            out.push(window_variance(&x[a..b], mean[i]));
            i += 1;
        }
    }
    out
}

/// The variances of the `L` windows of length `n` starting at x[0], x[1], …, about `mu`.
fn side_by_side<const L: usize>(x: &[f64], mu: &[f64; L], n: usize) -> [f64; L] {
    let mut ss = [0.0f64; L];
    for t in 0..n {
        let w: &[f64; L] = x[t..t + L].try_into().expect("L samples");
        for l in 0..L {
            let d = w[l] - mu[l];
            ss[l] += d * d;
        }
    }
    ss.map(|s| s / (n - 1) as f64)
}

/// The empirical variance of `w` about `mu`, divisor len − 1 (0 for fewer than two samples).
pub(crate) fn window_variance(w: &[f64], mu: f64) -> f64 {
    if w.len() < 2 {
        return 0.0;
    }
    let ss: f64 = w.iter().map(|&v| (v - mu) * (v - mu)).sum();
    ss / (w.len() - 1) as f64
}

/// Peak-extraction parameters (seed 5.2.1, Table 5.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakParams {
    /// threshold ε on |signal|
    pub eps: f64,
    /// the signal must stay beyond ε for at least this many samples (Δt_ε · rate)
    pub min_len: usize,
    /// a kept peak extends down to this fraction of its maximum on both flanks (seed: 10 %)
    pub flank: f64,
}

/// Seed 5.2.1: peak extraction on a smoothed signal. A run of samples with |x| > ε of one sign
/// lasting at least `min_len` samples is real motion; the whole peak around it is kept down to
/// `flank`·max on both flanks (without crossing zero); shorter excursions are disturbances; every
/// other sample is set to zero. Returns the extracted signal.
pub fn extract_peaks(x: &[f64], p: &PeakParams) -> Vec<f64> {
    let m = x.len();
    let mut out = vec![0.0; m];
    let mut k = 0;
    while k < m {
        // (a NaN is no peak: it must not stop the scan)
        if x[k].is_nan() || x[k].abs() <= p.eps {
            k += 1;
            continue;
        }
        let sign = x[k].signum();
        let start = k;
        while k < m && x[k] * sign > p.eps {
            k += 1;
        }
        let end = k; // exclusive
        if end - start < p.min_len.max(1) {
            continue;
        }
        let peak = x[start..end]
            .iter()
            .map(|v| v * sign)
            .fold(0.0f64, f64::max);
        let floor = p.flank * peak;
        let mut a = start;
        while a > 0 && x[a - 1] * sign > floor {
            a -= 1;
        }
        let mut b = end;
        while b < m && x[b] * sign > floor {
            b += 1;
        }
        out[a..b].copy_from_slice(&x[a..b]);
        k = b.max(end);
    }
    out
}

/// One smoothed, extracted channel with its windowed variance.
#[derive(Debug, Clone, Default)]
pub struct Channel {
    /// moving average (5.3)
    pub smooth: Vec<f64>,
    /// windowed variance of the raw samples (5.4)
    pub var: Vec<f64>,
    /// the extracted signal (5.2.1): zero outside real peaks
    pub extracted: Vec<f64>,
}

/// Smooth (5.3), take the windowed variance (5.4) and extract the peaks (5.2.1) of one channel.
pub fn process_channel(raw: &[f64], n: usize, p: &PeakParams) -> Channel {
    let smooth = moving_average(raw, n);
    let var = moving_variance(raw, &smooth, n);
    let extracted = extract_peaks(&smooth, p);
    Channel {
        smooth,
        var,
        extracted,
    }
}

/// Parameters of the gravity compensation (seed 5.2.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltParams {
    /// the sensor counts as level while |smoothed a_z − g0| stays below this, m/s²
    pub level_eps: f64,
    /// … for at least this many samples
    pub level_min_len: usize,
    /// … and while |`tilt_rates`| stay below this, rad/s (∞: the seed, the extracted rates alone
    /// say the sensor turns); a_z leaves g0 by only 1 − cos of the tilt, 0.1 m/s² at 8°
    pub calm_rad_s: f64,
}

/// Result of the gravity compensation.
#[derive(Debug, Clone, Default)]
pub struct Gravity {
    /// tilt roll (about body x) per sample, rad
    pub roll: Vec<f64>,
    /// tilt pitch per sample, rad (positive: nose down, as (4.9))
    pub pitch: Vec<f64>,
    /// true where the tilt was reset to level (5.19)–(5.20)
    pub level: Vec<bool>,
    /// raw accelerations minus g_body (5.13), per axis
    pub dynamic: [Vec<f64>; 3],
}

/// Seed 5.2.2: propagate the tilt `R_body` with `tilt_rates` (roll and pitch rate; the seed's are
/// the extracted `rates`) and the extracted z-rate about carried axes (5.17),
/// `R_{k+1} = R_k · ΔR(φ̇)` (5.28), reset it to the identity wherever the smoothed z-acceleration
/// equals g0 within `level_eps` for `level_min_len` samples (5.19)–(5.20) while no roll or pitch
/// rate is extracted, and subtract
/// `g_body = R_bodyᵀ · g_local` (5.18) from the raw accelerations (5.13). Only roll and pitch
/// are kept (yaw does not change g_body); the matrix is re-orthonormalised through them each step.
pub fn gravity_compensation(
    acc: [&[f64]; 3],
    acc_z_smooth: &[f64],
    rates: [&[f64]; 3],
    tilt_rates: [&[f64]; 2],
    dt: &[f64],
    p: &TiltParams,
) -> Gravity {
    let m = acc[0].len();
    let near: Vec<f64> = acc_z_smooth
        .iter()
        .enumerate()
        .map(|(k, &a)| {
            let rates = [rates[0][k], rates[1][k]];
            let tilt = [tilt_rates[0][k], tilt_rates[1][k]];
            if p.near_level(a, rates, tilt) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    // level where the "near g0" indicator holds for a run of at least level_min_len samples
    let mut level = vec![false; m];
    let mut k = 0;
    while k < m {
        if near[k] == 0.0 {
            k += 1;
            continue;
        }
        let s = k;
        while k < m && near[k] == 1.0 {
            k += 1;
        }
        if k - s >= p.level_min_len.max(1) {
            level[s..k].iter_mut().for_each(|l| *l = true);
        }
    }
    let mut g = Gravity {
        roll: Vec::with_capacity(m),
        pitch: Vec::with_capacity(m),
        level: level.clone(),
        dynamic: [vec![0.0; m], vec![0.0; m], vec![0.0; m]],
    };
    let (mut roll, mut pitch) = (0.0f64, 0.0f64);
    for k in 0..m {
        if level[k] {
            roll = 0.0;
            pitch = 0.0;
        } else if k > 0 {
            let w = Vector3::new(tilt_rates[0][k], tilt_rates[1][k], rates[2][k]);
            (roll, pitch) = tilt_step(roll, pitch, &w, dt[k]);
        }
        g.roll.push(roll);
        g.pitch.push(pitch);
        let gb = gravity_body(roll, pitch);
        for i in 0..3 {
            g.dynamic[i][k] = acc[i][k] - gb[i];
        }
    }
    g
}

impl TiltParams {
    /// The "near g0" indicator of (5.19)–(5.20) at one sample: the smoothed a_z within
    /// `level_eps` of g0 while no roll or pitch rate is extracted (`rates`) and the `tilt`
    /// rates stay calm (a sensor being tilted is not level, even while the averaged a_z has not
    /// yet left g0).
    pub fn near_level(&self, az_smooth: f64, rates: [f64; 2], tilt: [f64; 2]) -> bool {
        let turning = rates[0] != 0.0
            || rates[1] != 0.0
            || tilt[0].abs() > self.calm_rad_s
            || tilt[1].abs() > self.calm_rad_s;
        (az_smooth - G0).abs() < self.level_eps && !turning
    }
}

/// One step of the tilt (5.17), (5.28): roll and pitch after rotating by `w` over `dt`.
pub fn tilt_step(roll: f64, pitch: f64, w: &Vector3<f64>, dt: f64) -> (f64, f64) {
    let r = rot_y(pitch) * rot_x(roll) * delta_r(w, dt);
    // roll and pitch of R = Ry(β) Rx(α) Rz(γ)…: g_body depends on the third row only
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    (r[(2, 1)].atan2(r[(2, 2)]), pitch)
}

/// Eq. (5.18): gravity in the body frame for a tilt of `roll` and `pitch`, `R_bodyᵀ · (0, 0, g0)`.
pub fn gravity_body(roll: f64, pitch: f64) -> Vector3<f64> {
    let r: Matrix3<f64> = rot_y(pitch) * rot_x(roll);
    r.transpose() * Vector3::new(0.0, 0.0, G0)
}

/// Eq. (5.28): the first-order rotation about carried axes for rates `w` over `dt`.
pub fn delta_r(w: &Vector3<f64>, dt: f64) -> Matrix3<f64> {
    let (x, y, z) = (w[0] * dt, w[1] * dt, w[2] * dt);
    Matrix3::new(1.0, -z, y, z, 1.0, -x, -y, x, 1.0)
}

/// LMS adaptive FIR filter (5.6)–(5.12): `y_k = h[k]ᵀ x[k]`, `e_k = d_k − y_k`,
/// `h[k+1] = h[k] + ν·e_k·x[k]`.
#[derive(Debug, Clone)]
pub struct Lms {
    /// the coefficients h
    pub h: Vec<f64>,
    /// step size ν
    pub nu: f64,
}

impl Lms {
    /// A filter of `n` taps starting as the moving average (h = 1/n).
    pub fn new(n: usize, nu: f64) -> Self {
        Self {
            h: vec![1.0 / n as f64; n],
            nu,
        }
    }

    /// Output for the window `x` (5.6).
    pub fn output(&self, x: &[f64]) -> f64 {
        dot(&self.h, x)
    }

    /// One adaptation step on window `x` towards the desired `d` (5.7)–(5.12); returns the error.
    pub fn adapt(&mut self, x: &[f64], d: f64) -> f64 {
        let e = d - self.output(x);
        for (h, &xi) in self.h.iter_mut().zip(x) {
            *h += self.nu * e * xi;
        }
        e
    }
}

/// Σ aᵢ bᵢ as four interleaved partial sums, joined pairwise, then the last `len % 4` terms in
/// order: independent additions a processor overlaps (a 51-tap window's sum in one chain was
/// most of a barometric height's time), the same order whatever the thread.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let whole = n - n % 4;
    let mut lanes = [0.0; 4];
    for (ca, cb) in a[..whole].chunks_exact(4).zip(b[..whole].chunks_exact(4)) {
        for j in 0..4 {
            lanes[j] += ca[j] * cb[j];
        }
    }
    let mut sum = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
    for i in whole..n {
        sum += a[i] * b[i];
    }
    sum
}

/// Barometric height with the differential LMS filter (seed 5.3.2.4): the LMS filter adapts on
/// the reference pressure window towards the desired `d = p0` (5.49); the adapted coefficients
/// are applied to the mobile pressure window of the same samples; height from (5.47) with
/// `ρ_ref = p0` and `z_ref` the reference sensor's height. `p_ref` must be on the mobile IMU's
/// sample times. Returns the height per sample (the first `n − 1` samples use the first full
/// window).
pub fn baro_height(
    p_mobile: &[f64],
    p_ref: &[f64],
    temp_c: &[f64],
    n: usize,
    nu: f64,
    p0: f64,
    z_ref: f64,
) -> Vec<f64> {
    let m = p_mobile.len().min(p_ref.len());
    let mut h = BaroHeights::new(n, nu, p0, z_ref);
    let mut out = Vec::with_capacity(m);
    for k in 0..m {
        h.push(p_mobile[k], p_ref[k], temp_c[k], &mut out);
    }
    h.finish(&mut out);
    out
}

/// [`baro_height`] a sample at a time, the same heights: none for the first `n − 1` samples,
/// then `n` at once (the first full window's height for each), then one per sample.
#[derive(Debug, Clone)]
pub struct BaroHeights {
    lms: Lms,
    n: usize,
    p0: f64,
    z_ref: f64,
    /// the last `n` reference and mobile pressures, each written at `i` and `i + n` of 2n
    /// slots (`i` the sample's index mod n): the window in order is `[i + 1, i + 1 + n)`
    ring_ref: Vec<f64>,
    ring_mob: Vec<f64>,
    seen: usize,
}

impl BaroHeights {
    /// The filter of `n` taps and step `nu` towards `p0`, the reference at height `z_ref`.
    pub fn new(n: usize, nu: f64, p0: f64, z_ref: f64) -> Self {
        Self {
            lms: Lms::new(n, nu),
            n,
            p0,
            z_ref,
            ring_ref: vec![0.0; 2 * n],
            ring_mob: vec![0.0; 2 * n],
            seen: 0,
        }
    }

    /// The next sample's mobile and reference pressure (mbar) and temperature (°C); the
    /// heights now known are appended to `out`.
    pub fn push(&mut self, p_mobile: f64, p_ref: f64, temp_c: f64, out: &mut Vec<f64>) {
        let n = self.n;
        if n == 0 {
            self.seen += 1;
            return;
        }
        let i = self.seen % n;
        (self.ring_ref[i], self.ring_ref[i + n]) = (p_ref, p_ref);
        (self.ring_mob[i], self.ring_mob[i + n]) = (p_mobile, p_mobile);
        self.seen += 1;
        if self.seen < n {
            return;
        }
        let w = i + 1..i + 1 + n;
        // adapted on the reference's window, the filter then gives the mobile's pressure
        self.lms.adapt(&self.ring_ref[w.clone()], self.p0);
        let y = self.lms.output(&self.ring_mob[w]);
        let z =
            crate::baro::height_from_pressure(y, self.p0, crate::baro::kelvin(temp_c), self.z_ref);
        // the first n − 1 samples take the first full window's height
        let copies = if self.seen == self.n { self.n } else { 1 };
        out.extend(std::iter::repeat_n(z, copies));
    }

    /// At the recording's end: one shorter than the window has no height (NaN for each sample).
    pub fn finish(&mut self, out: &mut Vec<f64>) {
        if self.seen < self.n || self.n == 0 {
            out.extend(std::iter::repeat_n(f64::NAN, self.seen));
            self.seen = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_matches_direct_sum_and_keeps_constants() {
        let x: Vec<f64> = (0..40)
            .map(|i| 9.81 + ((i * 7919) % 13) as f64 * 0.01)
            .collect();
        let m = moving_average(&x, 5);
        for k in 2..38 {
            let d: f64 = x[k - 2..=k + 2].iter().sum::<f64>() / 5.0;
            assert!((m[k] - d).abs() < 1e-13, "{k}");
        }
        // truncated windows at the ends
        assert!((m[0] - (x[0] + x[1] + x[2]) / 3.0).abs() < 1e-13);
        let c = moving_average(&[9.81; 10], 51);
        assert!(c.iter().all(|v| (v - 9.81).abs() < 1e-15));
    }

    #[test]
    fn windows_summed_side_by_side_equal_one_at_a_time_to_the_bit() {
        // noisy samples about a large mean, every length around the lane count and both ends
        let x: Vec<f64> = (0..300)
            .map(|i| 9.81 + 1e-3 * (((i * 7919) % 101) as f64 - 50.0) / 7.0)
            .collect();
        for n in [1, 3, 5, 7, 15, 17, 51] {
            for len in [0, 1, 2, 7, 8, 9, 16, 40, 300] {
                let x = &x[..len];
                let mean = moving_average(x, n);
                let j = n / 2;
                let one: Vec<u64> = (0..len)
                    .map(|k| {
                        let (a, b) = (k.saturating_sub(j), (k + j + 1).min(len));
                        window_variance(&x[a..b], mean[k]).to_bits()
                    })
                    .collect();
                let all: Vec<u64> = moving_variance(x, &mean, n)
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                assert_eq!(all, one, "n {n}, {len} samples");
            }
        }
        // a window function whose ends do not move in step is summed one window at a time
        let mean = vec![9.81; 20];
        let v = window_variances(&x, &mean, 0, |k| (k / 2, k + 3));
        for (k, got) in v.iter().enumerate() {
            assert_eq!(
                got.to_bits(),
                window_variance(&x[k / 2..k + 3], 9.81).to_bits()
            );
        }
    }

    #[test]
    fn moving_variance_is_the_sample_variance_of_the_window() {
        let x: Vec<f64> = (0..30)
            .map(|i| 9.81 + 1e-3 * ((i * 31) % 7) as f64)
            .collect();
        let m = moving_average(&x, 7);
        let v = moving_variance(&x, &m, 7);
        let w = &x[10..17];
        let mu = w.iter().sum::<f64>() / 7.0;
        let s2 = w.iter().map(|a| (a - mu).powi(2)).sum::<f64>() / 6.0;
        assert!((v[13] - s2).abs() < 1e-18, "{} {}", v[13], s2);
    }

    #[test]
    fn peaks_shorter_than_min_len_vanish_and_long_ones_keep_their_flanks() {
        let mut x = vec![0.0; 200];
        // a short spike above eps (3 samples) and a long peak (triangle, max 10)
        x[20..23].copy_from_slice(&[6.0, 7.0, 6.0]);
        for i in 0..41 {
            x[100 + i] = 10.0 - (i as f64 - 20.0).abs() * 0.5;
        }
        x[150] = 0.5; // small noise below eps
        let p = PeakParams {
            eps: 5.0,
            min_len: 10,
            flank: 0.1,
        };
        let y = extract_peaks(&x, &p);
        assert!(y[20..23].iter().all(|&v| v == 0.0));
        assert_eq!(y[150], 0.0);
        // the whole triangle is kept down to 10 % of its maximum (values > 1.0)
        for i in 0..41 {
            let v = x[100 + i];
            assert_eq!(y[100 + i], if v > 1.0 { v } else { 0.0 }, "{i}");
        }
        // negative peaks too
        let neg: Vec<f64> = x.iter().map(|v| -v).collect();
        let yn = extract_peaks(&neg, &p);
        assert!((yn.iter().sum::<f64>() + y.iter().sum::<f64>()).abs() < 1e-12);
    }

    #[test]
    fn a_nan_is_no_peak_and_does_not_stop_the_scan() {
        let mut x = vec![0.0; 60];
        x[5] = f64::NAN;
        x[30..50].fill(8.0);
        let p = PeakParams {
            eps: 5.0,
            min_len: 10,
            flank: 0.1,
        };
        let y = extract_peaks(&x, &p);
        assert_eq!(y[5], 0.0);
        assert!(y[30..50].iter().all(|&v| v == 8.0));
    }

    #[test]
    fn level_platform_at_rest_has_zero_dynamic_acceleration() {
        let m = 400;
        let ax = vec![0.0; m];
        let ay = vec![0.0; m];
        let az = vec![G0; m];
        let zero = vec![0.0; m];
        let dt = vec![0.005; m];
        let g = gravity_compensation(
            [&ax, &ay, &az],
            &az,
            [&zero, &zero, &zero],
            [&zero, &zero],
            &dt,
            &TiltParams {
                level_eps: 0.1,
                level_min_len: 50,
                calm_rad_s: f64::INFINITY,
            },
        );
        assert!(g.level.iter().all(|&l| l));
        for i in 0..3 {
            assert!(g.dynamic[i].iter().all(|v| v.abs() < 1e-12));
        }
    }

    #[test]
    fn tilt_follows_the_pitch_rate_and_removes_gravity() {
        // pitch up to 0.3 rad in 1 s at 200 Hz, then hold: a_body = R_bodyᵀ g, no dynamics
        let m = 400;
        let dt = vec![0.005; m];
        let wy: Vec<f64> = (0..m).map(|k| if k < 200 { 0.3 } else { 0.0 }).collect();
        let zero = vec![0.0; m];
        let mut acc = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
        let mut pitch = 0.0;
        for k in 0..m {
            if k > 0 {
                pitch += wy[k] * dt[k];
            }
            let gb = gravity_body(0.0, pitch);
            for i in 0..3 {
                acc[i][k] = gb[i];
            }
        }
        let g = gravity_compensation(
            [&acc[0], &acc[1], &acc[2]],
            &acc[2],
            [&zero, &wy, &zero],
            [&zero, &wy],
            &dt,
            &TiltParams {
                level_eps: 0.01,
                level_min_len: 10_000,
                calm_rad_s: f64::INFINITY,
            },
        );
        assert!(
            (g.pitch[m - 1] - pitch).abs() < 1e-4,
            "{} vs {pitch}",
            g.pitch[m - 1]
        );
        assert!(g.dynamic[0][m - 1].abs() < 0.01, "{}", g.dynamic[0][m - 1]);
        // nose down (positive pitch, (4.9)): the body x-axis points partly down, so a resting
        // accelerometer reads −g0·sin(pitch) on x (5.18)
        assert!((gravity_body(0.0, 0.3)[0] + G0 * 0.3f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn a_slow_rotation_onto_a_ramp_is_kept_with_calm_smoothed_rates() {
        // level for 1 s, then 3 °/s of pitch for 6 s (below a 5 °/s extraction: the extracted
        // rate is 0), then held at 18°: at rest the dynamic acceleration must stay 0
        let (m, dt) = (2400, 0.005);
        let rate = 3f64.to_radians();
        let wy: Vec<f64> = (0..m)
            .map(|k| if (200..1400).contains(&k) { rate } else { 0.0 })
            .collect();
        let mut acc = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
        let mut pitch = 0.0;
        for k in 0..m {
            if k > 0 {
                pitch += wy[k] * dt;
            }
            let gb = gravity_body(0.0, pitch);
            for i in 0..3 {
                acc[i][k] = gb[i];
            }
        }
        let (zero, dts) = (vec![0.0; m], vec![dt; m]);
        let run = |tilt: [&[f64]; 2], calm: f64| {
            gravity_compensation(
                [&acc[0], &acc[1], &acc[2]],
                &acc[2],
                [&zero, &zero, &zero],
                tilt,
                &dts,
                &TiltParams {
                    level_eps: 0.1,
                    level_min_len: 100,
                    calm_rad_s: calm,
                },
            )
        };
        let ours = run([&zero, &wy], 1f64.to_radians());
        assert!(
            (ours.pitch[m - 1] - pitch).abs() < 1e-3,
            "{}",
            ours.pitch[m - 1]
        );
        assert!(
            ours.dynamic[0][m - 1].abs() < 0.02,
            "{}",
            ours.dynamic[0][m - 1]
        );
        // the seed: the extracted rate is 0, the tilt stays level and gravity leaks
        let seed = run([&zero, &zero], f64::INFINITY);
        assert!(
            seed.dynamic[0][m - 1].abs() > 2.5,
            "{}",
            seed.dynamic[0][m - 1]
        );
        // the smoothed rate without the calm test: a_z resets the first 8° away
        let no_calm = run([&zero, &wy], f64::INFINITY);
        assert!(
            no_calm.dynamic[0][m - 1].abs() > 0.5,
            "{}",
            no_calm.dynamic[0][m - 1]
        );
    }

    #[test]
    fn lms_converges_on_a_drifting_reference_pressure_with_the_seed_nu() {
        // reference pressure drifting by 2 mbar; the filter output must track d = 1000 mbar
        let n = 51;
        let m = 4000;
        let p: Vec<f64> = (0..m)
            .map(|k| 1013.0 + 2.0 * (k as f64 / m as f64) + 0.01 * ((k * 37 % 11) as f64 - 5.0))
            .collect();
        let mut lms = Lms::new(n, 1e-9);
        let mut errs = Vec::new();
        for k in (n - 1)..m {
            errs.push(lms.adapt(&p[k + 1 - n..=k], 1000.0).abs());
        }
        assert!(errs[0] > 10.0);
        let tail = &errs[errs.len() - 500..];
        let worst = tail.iter().cloned().fold(0.0, f64::max);
        assert!(worst < 0.05, "LMS error after convergence {worst} mbar");
    }

    #[test]
    fn the_four_lane_dot_product_is_the_sum_of_the_products() {
        for n in 0..14 {
            // integers: every partial sum exact, whatever the order
            let a: Vec<f64> = (0..n).map(|i| (i * 7 % 5) as f64 - 2.0).collect();
            let b: Vec<f64> = (0..n).map(|i| (i * 3 % 4) as f64 + 1.0).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert_eq!(dot(&a, &b), plain, "n = {n}");
            // pressures: to rounding
            let p: Vec<f64> = (0..n).map(|i| 1013.25 + 0.1 * (i as f64).sin()).collect();
            let h = vec![1.0 / 51.0; n];
            let plain: f64 = h.iter().zip(&p).map(|(x, y)| x * y).sum();
            assert!(
                (dot(&h, &p) - plain).abs() <= 1e-14 * plain.abs().max(1.0),
                "n = {n}"
            );
        }
    }

    #[test]
    fn the_heights_a_sample_at_a_time_are_the_windows_filtered_directly_to_the_bit() {
        let (n, m) = (7, 300);
        let wave = |k: usize, a: f64| 1013.0 + a * ((k * 37 % 11) as f64 - 5.0) + 1e-3 * k as f64;
        let p_ref: Vec<f64> = (0..m).map(|k| wave(k, 0.01)).collect();
        let p_mob: Vec<f64> = (0..m).map(|k| wave(k + 3, 0.02) - 0.1).collect();
        let temp = |k: usize| 20.0 + 0.01 * k as f64;
        let mut streamed = Vec::new();
        let mut h = BaroHeights::new(n, 1e-6, 1000.0, 0.5);
        (0..m).for_each(|k| h.push(p_mob[k], p_ref[k], temp(k), &mut streamed));
        h.finish(&mut streamed);
        // the filter on each window as slices of the whole recording (5.6)–(5.12), (5.47)
        let mut lms = Lms::new(n, 1e-6);
        let mut direct = Vec::new();
        for k in n - 1..m {
            let w = k + 1 - n..k + 1;
            lms.adapt(&p_ref[w.clone()], 1000.0);
            let y = lms.output(&p_mob[w]);
            let z = crate::baro::height_from_pressure(y, 1000.0, crate::baro::kelvin(temp(k)), 0.5);
            let copies = if k == n - 1 { n } else { 1 };
            direct.extend(std::iter::repeat_n(z, copies));
        }
        assert_eq!(streamed.len(), m);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&streamed), bits(&direct));
    }

    #[test]
    fn baro_height_recovers_a_step_of_one_metre() {
        let n = 51;
        let m = 2000;
        let t_c = vec![20.0; m];
        // 0.05 mbar in 10 s (18 mbar/h, faster than weather)
        let pref: Vec<f64> = (0..m)
            .map(|k| 1013.0 + 0.05 * k as f64 / m as f64)
            .collect();
        let z: Vec<f64> = (0..m).map(|k| if k < 1000 { 0.0 } else { 1.0 }).collect();
        let pmob: Vec<f64> = (0..m)
            .map(|k| crate::baro::pressure_at_height(z[k], pref[k], crate::baro::kelvin(20.0), 0.0))
            .collect();
        let h = baro_height(&pmob, &pref, &t_c, n, 1e-9, 1000.0, 0.0);
        assert!(h[900].abs() < 0.02, "{}", h[900]);
        assert!((h[1900] - 1.0).abs() < 0.02, "{}", h[1900]);
    }
}
