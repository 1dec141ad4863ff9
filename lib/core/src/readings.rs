//! Readings against the truth (simulated campaigns): each observation's residual at the true
//! state, in units of the σ the filter gives it. A filter's NIS mixes the readings' own scatter
//! with the prior's; this is the readings' part alone. Its mean z² per stream tells whether the
//! filter's σ fits the data (1 within the band), and how far this campaign's noise draw itself
//! lies from 1 — a bound no filter's NIS on the same readings can be expected to beat.
//!
//! Gross readings (the simulated multipath) are no Gaussian noise: residuals beyond `cut` σ are
//! counted apart, and the mean is taken over the rest, against the mean of a χ²₁ truncated at
//! cut², `P(χ²₃ < c²) / P(χ²₁ < c²)` (the first moment of z² on |z| < c is P(χ²₃ < c²)).

use crate::obs::Sensor;
use crate::obs::{aoa_azimuth, aoa_elevation, tdoa};
use crate::rotation::wrap_pi;
use crate::stats::gamma_p;
use nalgebra::Vector3;

/// The mean z² of a set of residuals against its expectation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZStats {
    /// residuals within the cut (finite ones only)
    pub n: usize,
    /// residuals beyond the cut (gross readings), left out of the mean
    pub n_beyond: usize,
    /// mean z² of the n residuals within the cut (NaN for n = 0)
    pub mean_z2: f64,
    /// its expectation for N(0, 1) residuals truncated at the cut
    pub expected: f64,
    /// its 95 % band, expected ± 1.96·√(Var(z² | |z| < c) / n)
    pub band: (f64, f64),
}

impl ZStats {
    /// Whether the mean lies inside its band.
    pub fn inside(&self) -> bool {
        self.mean_z2 >= self.band.0 && self.mean_z2 <= self.band.1
    }
}

/// Moments of z² for z ~ N(0, 1) restricted to |z| < cut: (mean, variance). With an infinite cut
/// the χ²₁ values 1 and 2.
pub fn truncated_z2_moments(cut: f64) -> (f64, f64) {
    if !cut.is_finite() {
        return (1.0, 2.0);
    }
    let h = cut * cut / 2.0;
    let p0 = gamma_p(0.5, h);
    // E[z²; |z| < c] = P(χ²₃ < c²), E[z⁴; |z| < c] = 3·P(χ²₅ < c²)
    let m1 = gamma_p(1.5, h) / p0;
    let m2 = 3.0 * gamma_p(2.5, h) / p0;
    (m1, m2 - m1 * m1)
}

/// The mean z² of the finite residuals `z` within `cut`, with its band.
pub fn z_stats(z: impl IntoIterator<Item = f64>, cut: f64) -> ZStats {
    let (mut n, mut beyond, mut sum) = (0usize, 0usize, 0.0);
    for v in z.into_iter().filter(|v| v.is_finite()) {
        if v.abs() > cut {
            beyond += 1;
        } else {
            n += 1;
            sum += v * v;
        }
    }
    let (m, var) = truncated_z2_moments(cut);
    let w = if n > 0 {
        1.96 * (var / n as f64).sqrt()
    } else {
        f64::NAN
    };
    ZStats {
        n,
        n_beyond: beyond,
        mean_z2: if n > 0 { sum / n as f64 } else { f64::NAN },
        expected: m,
        band: (m - w, m + w),
    }
}

/// One UWB reading's residuals at a tag position `p`, over σ: azimuth and elevation (2.1)–(2.2),
/// with σ_AoA in rad (the azimuth wrapped to ±π), and the TDoA (2.3) against its reference
/// sensor, over σ_TDoA in m.
pub fn uwb_z(
    p: &Vector3<f64>,
    sensors: &[Sensor],
    sensor: usize,
    reading: (f64, f64, Option<(usize, f64)>),
    sigma_aoa_rad: f64,
    sigma_tdoa_m: f64,
) -> (f64, f64, Option<f64>) {
    let s = &sensors[sensor];
    let (az, el, td) = reading;
    let za = wrap_pi(az - aoa_azimuth(p, &s.pos, s.yaw)) / sigma_aoa_rad;
    let ze = (el - aoa_elevation(p, &s.pos, s.pitch)) / sigma_aoa_rad;
    let zt = td.map(|(r, d)| (d - tdoa(p, &s.pos, &sensors[r].pos)) / sigma_tdoa_m);
    (za, ze, zt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn truncated_moments_match_a_monte_carlo_and_the_untruncated_limit() {
        let (m, v) = truncated_z2_moments(60.0);
        assert!((m - 1.0).abs() < 1e-12 && (v - 2.0).abs() < 1e-9, "{m} {v}");
        assert_eq!(truncated_z2_moments(f64::INFINITY), (1.0, 2.0));
        let mut rng = Rng::stream(7, "trunc");
        for cut in [1.0, 2.0, 4.0] {
            let z: Vec<f64> = (0..400_000).map(|_| rng.gauss(1.0)).collect();
            let kept: Vec<f64> = z.iter().filter(|v| v.abs() <= cut).map(|v| v * v).collect();
            let mc = kept.iter().sum::<f64>() / kept.len() as f64;
            let mc_var = kept.iter().map(|v| (v - mc).powi(2)).sum::<f64>() / kept.len() as f64;
            let (m, v) = truncated_z2_moments(cut);
            assert!((mc - m).abs() < 0.01 * m, "cut {cut}: mean {mc} vs {m}");
            assert!(
                (mc_var - v).abs() < 0.03 * v,
                "cut {cut}: var {mc_var} vs {v}"
            );
            let s = z_stats(z.iter().copied(), cut);
            assert_eq!(s.n, kept.len());
            assert_eq!(s.n_beyond, z.len() - kept.len());
            assert!((s.mean_z2 - mc).abs() < 1e-12);
        }
    }

    #[test]
    fn the_band_holds_pure_noise_and_rejects_a_wrong_sigma() {
        let mut rng = Rng::stream(11, "band");
        let (mut inside, trials) = (0, 200);
        for _ in 0..trials {
            let z: Vec<f64> = (0..500).map(|_| rng.gauss(1.0)).collect();
            inside += z_stats(z, 4.0).inside() as usize;
        }
        // 95 % of the trials, within the binomial scatter of 200 (σ ≈ 3 %)
        assert!((180..=199).contains(&inside), "{inside} of {trials} inside");
        // a σ 10 % too small: z² 1.21
        let z: Vec<f64> = (0..5000).map(|_| rng.gauss(1.1)).collect();
        let s = z_stats(z, 4.0);
        assert!(!s.inside() && s.mean_z2 > s.band.1, "{s:?}");
        // NaN is skipped, gross values counted apart
        let s = z_stats([0.5, f64::NAN, -30.0, 1.0], 4.0);
        assert_eq!((s.n, s.n_beyond), (2, 1));
        assert!((s.mean_z2 - 0.625).abs() < 1e-12);
        assert!(z_stats([], 4.0).mean_z2.is_nan());
    }

    #[test]
    fn uwb_residuals_vanish_at_the_truth_and_scale_with_sigma() {
        let sensors = vec![
            Sensor {
                pos: Vector3::new(10.0, 2.0, 3.0),
                yaw: 3.0,
                pitch: -0.785,
            },
            Sensor {
                pos: Vector3::new(4.0, 6.0, 2.8),
                yaw: -1.0,
                pitch: -0.785,
            },
        ];
        let p = Vector3::new(6.0, 3.0, 0.3);
        let s = &sensors[0];
        let az = aoa_azimuth(&p, &s.pos, s.yaw);
        let el = aoa_elevation(&p, &s.pos, s.pitch);
        let d = tdoa(&p, &s.pos, &sensors[1].pos);
        let sa = 0.8f64.to_radians();
        let (za, ze, zt) = uwb_z(&p, &sensors, 0, (az, el, Some((1, d))), sa, 0.05);
        assert!(za.abs() < 1e-12 && ze.abs() < 1e-12 && zt.unwrap().abs() < 1e-12);
        let r = (az + 2.0 * sa, el - sa, Some((1, d + 0.1)));
        let (za, ze, zt) = uwb_z(&p, &sensors, 0, r, sa, 0.05);
        assert!(
            (za - 2.0).abs() < 1e-9 && (ze + 1.0).abs() < 1e-9,
            "{za} {ze}"
        );
        assert!((zt.unwrap() - 2.0).abs() < 1e-9);
        // across ±π the azimuth residual is the short way round
        let p2 = Vector3::new(12.0, 2.0 - 1e-9, 0.3);
        let az2 = aoa_azimuth(&p2, &s.pos, s.yaw);
        let (za, _, zt) = uwb_z(&p2, &sensors, 0, (wrap_pi(az2 + sa), 0.0, None), sa, 0.05);
        assert!((za - 1.0).abs() < 1e-6 && zt.is_none(), "{za}");
    }
}
