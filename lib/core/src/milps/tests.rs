//! Tests of the MILPS extraction.

use super::*;
use crate::rng::Rng;
use crate::rotation::{quat_from_rotvec, rot_matrix};
use nalgebra::Vector3;

/// times, three magnetometer axes, the schedule, the coil fields
type Synthetic = (Vec<f64>, [Vec<f64>; 3], Schedule, Vec<[f64; 3]>);

/// [`extract`] with the tests' guard (0.02 s) and cluster minimum (20).
fn ext(
    t: &[f64],
    m: &[Vec<f64>; 3],
    sched: &Schedule,
    method: Method,
    var_block_s: f64,
) -> (Vec<Cycle>, Vec<Skipped>) {
    extract(
        t,
        [&m[0], &m[1], &m[2]],
        sched,
        0.02,
        20,
        method,
        var_block_s,
    )
}

fn synthetic(trend: [f64; 3], noise: f64, drop: &[usize]) -> Synthetic {
    let sched = Schedule {
        n_coils: 3,
        first_slot_start: 1.0,
        half_period: 0.5,
        positive_first: true,
    };
    let coil = [[12.0, -3.0, 7.5], [-0.8, 0.4, 2.0], [0.3, 0.1, -0.6]];
    let earth = [150.0, 120.0, -440.0];
    let mut r = Rng::new(4);
    let mut t = Vec::new();
    let mut m = [Vec::new(), Vec::new(), Vec::new()];
    for k in 0..(40 * 200) {
        if drop.contains(&k) {
            continue;
        }
        let tt = 0.003 + k as f64 / 200.0;
        t.push(tt);
        let x = (tt - sched.first_slot_start) / sched.half_period;
        let j = x.floor() as i64;
        let (c, pol) = if j < 0 {
            (0, 0.0)
        } else {
            ((j / 2) as usize % 3, if j % 2 == 0 { 1.0 } else { -1.0 })
        };
        for ax in 0..3 {
            m[ax].push(earth[ax] + trend[ax] * tt + pol * coil[c][ax] + r.gauss(noise));
        }
    }
    (t, m, sched, coil.to_vec())
}

#[test]
fn square_wave_with_trend_and_earth_field_is_recovered_within_the_noise() {
    let (t, m, sched, coil) = synthetic([0.8, -1.5, 2.0], 0.45, &[]);
    let (cyc, skipped) = ext(&t, &m, &sched, Method::Trend, 0.0);
    assert!(skipped.is_empty(), "{skipped:?}");
    assert_eq!(cyc.len(), 38);
    let mut worst: f64 = 0.0;
    for c in &cyc {
        for ax in 0..3 {
            let z = (c.b[ax] - coil[c.coil][ax]) / c.var[ax].sqrt();
            worst = worst.max(z.abs());
            // σ of the mean slope of two 0.45 s clusters at 200 Hz with 0.45 noise: ≈ 0.26
            assert!((c.slope[ax] - [0.8, -1.5, 2.0][ax]).abs() < 1.2);
        }
    }
    // 114 values: within 4σ of their own variance
    assert!(worst < 4.0, "worst {worst}σ");
    // without trend removal the trend biases every cycle: b is off by slope·Δt_u/2
    let (plain, _) = ext(&t, &m, &sched, Method::Plain, 0.0);
    let bias = (plain[5].b[2] - coil[plain[5].coil][2]).abs();
    assert!((bias - 2.0 * 0.5 / 2.0).abs() < 0.15, "plain bias {bias}");
}

#[test]
fn block_means_over_whole_mains_periods_take_the_mains_out_of_the_variance() {
    // white noise 0.45 plus a 50 Hz mains of amplitude 0.5 (4 samples a period at 200 Hz):
    // the mains cancels in every cluster mean over whole periods but adds 0.5²/2 to the scatter
    let white = 0.45f64.powi(2);
    let expect = white / (white + 0.5f64.powi(2) / 2.0);
    // Plain on a signal without trend (a trend is a correlated residual for Plain, and block
    // means rightly count it B times)
    for (method, trend) in [(Method::Trend, [0.8, -1.5, 2.0]), (Method::Plain, [0.0; 3])] {
        let (t, mut m, sched, coil) = synthetic(trend, 0.45, &[]);
        for (i, &tt) in t.iter().enumerate() {
            for (ax, ph) in [0.3, 1.9, 4.0].iter().enumerate() {
                m[ax][i] += 0.5 * (std::f64::consts::TAU * 50.0 * tt + ph).sin();
            }
        }
        let (scat, _) = ext(&t, &m, &sched, method, 0.0);
        let (blk, _) = ext(&t, &m, &sched, method, 0.02);
        assert_eq!(scat.len(), blk.len());
        let (mut ratio, mut z2_scat, mut z2_blk, mut n) = (0.0, 0.0, 0.0, 0.0);
        for (a, b) in scat.iter().zip(&blk) {
            assert_eq!(a.b, b.b, "the block length changes the variance only");
            for ax in 0..3 {
                let e = a.b[ax] - coil[a.coil][ax];
                ratio += b.var[ax] / a.var[ax];
                z2_scat += e * e / a.var[ax];
                z2_blk += e * e / b.var[ax];
                n += 1.0;
            }
        }
        let (ratio, z2_scat, z2_blk) = (ratio / n, z2_scat / n, z2_blk / n);
        assert!(
            (ratio - expect).abs() < 0.1,
            "{method:?}: variance ratio {ratio}, expected {expect}"
        );
        assert!(
            // 114 values of a t² with about 20 degrees of freedom: mean 1.1, σ about 0.15
            (0.75..1.45).contains(&z2_blk) && z2_scat < 0.75 * z2_blk,
            "{method:?}: mean z² {z2_blk} with blocks, {z2_scat} from the scatter"
        );
    }
    // white noise alone: both estimates agree on average
    let (t, m, sched, _) = synthetic([0.8, -1.5, 2.0], 0.45, &[]);
    let (scat, _) = ext(&t, &m, &sched, Method::Trend, 0.0);
    let (blk, _) = ext(&t, &m, &sched, Method::Trend, 0.02);
    let ratio: f64 = scat
        .iter()
        .zip(&blk)
        .flat_map(|(a, b)| (0..3).map(move |ax| b.var[ax] / a.var[ax]))
        .sum::<f64>()
        / (3 * scat.len()) as f64;
    assert!((ratio - 1.0).abs() < 0.1, "white-noise ratio {ratio}");
}

#[test]
fn slot_weights_are_the_extraction_as_a_linear_functional() {
    // a coil field curved in time, no earth field, no noise: extract's b equals Σ w c(τ) to
    // rounding, for both methods and both polarity orders; samples half a step off the flips
    // make both clusters symmetric in their halves
    let c = |tau: f64| {
        [
            (3.0 * tau).sin() + 2.0,
            tau.powi(3) - 0.5 * tau * tau,
            (0.7 * tau).exp(),
        ]
    };
    for positive_first in [true, false] {
        let sched = Schedule {
            n_coils: 1,
            first_slot_start: 1.0,
            half_period: 0.5,
            positive_first,
        };
        let mut t = Vec::new();
        let mut m = [Vec::new(), Vec::new(), Vec::new()];
        for k in 0..2000 {
            let tt = 0.0025 + k as f64 * 0.005;
            let x = (tt - 1.0) / 0.5;
            let j = x.floor() as i64;
            let first = j.rem_euclid(2) == 0;
            let pol = if j < 0 {
                0.0
            } else if first == positive_first {
                1.0
            } else {
                -1.0
            };
            // the field relative to the slot's flip
            let flip = 1.0 + 0.5 * (2 * j.div_euclid(2) + 1) as f64;
            t.push(tt);
            for ax in 0..3 {
                m[ax].push(pol * c(tt - flip)[ax]);
            }
        }
        for method in [Method::Trend, Method::Plain] {
            let (cyc, skipped) = ext(&t, &m, &sched, method, 0.0);
            assert!(skipped.is_empty() && cyc.len() >= 4, "{skipped:?}");
            for cy in &cyc {
                let w = slot_weights(method, cy.n.0, cy.n.1, 0.5, 0.005, positive_first);
                assert_eq!(w.len(), cy.n.0 + cy.n.1);
                let sum: f64 = w.iter().map(|(_, w)| w).sum();
                let first: f64 = w.iter().map(|(tau, w)| tau * w).sum();
                assert!(
                    (sum - 1.0).abs() < 1e-12 && first.abs() < 1e-12,
                    "{sum} {first}"
                );
                for ax in 0..3 {
                    let model: f64 = w.iter().map(|&(tau, w)| w * c(tau)[ax]).sum();
                    assert!(
                        (model - cy.b[ax]).abs() < 1e-10,
                        "{method:?} positive_first {positive_first} axis {ax}: {model} vs {}",
                        cy.b[ax]
                    );
                }
                // and the curvature is really there (the even part of c): the flip's value differs
                assert!((cy.b[1] - c(0.0)[1]).abs() > 1e-3, "{}", cy.b[1]);
            }
        }
    }
}

#[test]
fn the_derotation_noise_variance_matches_a_monte_carlo_of_noisy_gyro_rates() {
    // at rest, no magnetometer noise, a gyro with white noise on z only: every cycle's error
    // is the derotation's; its mean square over many cycles against the predicted variance
    let sched = Schedule {
        n_coils: 1,
        first_slot_start: 1.0,
        half_period: 0.5,
        positive_first: true,
    };
    let (dt, sz) = (0.005, 3f64.to_radians());
    let earth = [150.0, 120.0, -440.0];
    let coil = [2.0, -1.0, 0.5];
    let mut r = Rng::new(11);
    let n = 2 * 200 * 400;
    let t: Vec<f64> = (0..n).map(|k| 0.0025 + k as f64 * dt).collect();
    let mut m = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    for (k, &tt) in t.iter().enumerate() {
        let j = ((tt - 1.0) / 0.5).floor() as i64;
        let pol = if j < 0 {
            0.0
        } else if j % 2 == 0 {
            1.0
        } else {
            -1.0
        };
        for ax in 0..3 {
            m[ax][k] = earth[ax] + pol * coil[ax];
        }
    }
    let gz: Vec<f64> = (0..n).map(|_| r.gauss(sz)).collect();
    let zero = vec![0.0; n];
    let md = derotate(&t, [&zero, &zero, &gz], [&m[0], &m[1], &m[2]], &sched);
    let (cyc, _) = ext(&t, &md, &sched, Method::Trend, 0.0);
    assert!(cyc.len() > 350);
    let w = slot_weights(Method::Trend, cyc[0].n.0, cyc[0].n.1, 0.5, dt, true);
    // the variance add_derotation_noise gives each cycle (the slot's mean field is the earth's)
    let mut with = cyc.clone();
    add_derotation_noise(
        &mut with,
        &t,
        [&md[0], &md[1], &md[2]],
        &sched,
        Method::Trend,
        [0.0, 0.0, sz],
    );
    let pred = [0, 1, 2].map(|ax| {
        with.iter()
            .zip(&cyc)
            .map(|(a, b)| a.var[ax] - b.var[ax])
            .sum::<f64>()
            / cyc.len() as f64
    });
    let direct_pred = derotation_noise_var(derotation_noise_factor(&w, dt), earth, [0.0, 0.0, sz]);
    assert!(
        (pred[0] / direct_pred[0] - 1.0).abs() < 0.01,
        "{pred:?} vs {direct_pred:?}"
    );
    assert!(pred[2] == 0.0 && pred[0] > 0.0);
    for ax in 0..2 {
        let ms: f64 = cyc
            .iter()
            .map(|c| (c.b[ax] - coil[ax]).powi(2))
            .sum::<f64>()
            / cyc.len() as f64;
        // about 400 cycles: the mean square within ±20 % of its expectation
        assert!(
            (ms / pred[ax] - 1.0).abs() < 0.2,
            "axis {ax}: mean square {ms} against predicted {}",
            pred[ax]
        );
    }
    // the factor equals the direct double sum
    let direct: f64 = w
        .iter()
        .flat_map(|&(a, wa)| {
            w.iter().map(move |&(b, wb)| {
                if a.signum() == b.signum() {
                    wa * wb * a.abs().min(b.abs())
                } else {
                    0.0
                }
            })
        })
        .sum::<f64>()
        * dt;
    let f = derotation_noise_factor(&w, dt);
    assert!((f - direct).abs() < 1e-12 * direct.abs(), "{f} vs {direct}");
}

#[test]
fn the_white_noise_of_a_rate_stream_is_found_under_motion() {
    let mut r = Rng::new(5);
    let s = 0.16f64.to_radians();
    // turns of up to 30°/s with a vibration while moving, at rest a tenth of the time, and
    // white noise of 0.16°/s throughout
    let x: Vec<f64> = (0..100_000)
        .map(|k| {
            let tt = k as f64 * 0.005;
            let moving = (tt as i64) % 50 >= 5;
            let motion = if moving {
                0.5 * (0.3 * tt).sin().max(0.0) + 0.02 * (std::f64::consts::TAU * 23.0 * tt).sin()
            } else {
                0.0
            };
            motion + r.gauss(s)
        })
        .collect();
    let est = white_noise_sigma(&x, 200).unwrap();
    assert!(est > s * 0.97 && est < s * 1.13, "{est} against {s}");
    // pure noise everywhere: the bias correction holds
    let y: Vec<f64> = (0..100_000).map(|_| r.gauss(0.05)).collect();
    let est = white_noise_sigma(&y, 200).unwrap();
    assert!((est / 0.05 - 1.0).abs() < 0.05, "{est} against 0.05");
    assert!(white_noise_sigma(&x[..100], 200).is_none());
}

#[test]
fn gaps_nans_and_short_clusters_are_skipped_with_a_reason() {
    let drop: Vec<usize> = (1000..1010).collect();
    let (t, mut m, sched, _) = synthetic([0.0; 3], 0.45, &drop);
    m[1][3000] = f64::NAN;
    let (cyc, skipped) = ext(&t, &m, &sched, Method::Trend, 0.0);
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert!(
        skipped[0].reason.to_string().contains("gap")
            && skipped[1].reason.to_string().contains("NaN")
    );
    assert_eq!(cyc.len(), 36);
    let (_, skipped) = extract(
        &t,
        [&m[0], &m[1], &m[2]],
        &sched,
        0.2,
        70,
        Method::Trend,
        0.0,
    );
    assert!(
        skipped
            .iter()
            .filter(|s| s.reason.to_string().contains("too few"))
            .count()
            >= 36
    );
}

#[test]
fn the_schedule_grid_is_detected_from_a_static_signal() {
    let (t, m, _, _) = synthetic([0.0; 3], 0.45, &[]);
    let g = detect_grid(&t, [&m[0], &m[1], &m[2]], 20, 1.0, 0.5).unwrap();
    assert!((g.half_period - 0.5).abs() < 1e-4, "{g:?}");
    // the grid passes through the switching instants 1.0 + k·0.5 (to within a sample)
    let off = ((g.phase - 1.0) / 0.5 - ((g.phase - 1.0) / 0.5).round()) * 0.5;
    assert!(off.abs() < 0.005, "phase {} (offset {off})", g.phase);
    assert!(g.edges > 60);
}

#[test]
fn the_sphere_fit_recovers_a_hard_iron_offset_in_x_and_y_from_turns_about_z() {
    // a level platform turning about z through 1.5 turns in a field of 478 mGs, offset
    // (3, −2, 1.5) mGs: |m − (h_x, h_y, 0)| is constant, the fit exact; h_z is not fitted
    let (b, h) = ([220.0, 0.0, -424.0], [3.0, -2.0, 1.5]);
    let n = 2000;
    let mut m = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    for j in 0..n {
        let psi = 3.0 * std::f64::consts::PI * j as f64 / n as f64;
        let (s, c) = psi.sin_cos();
        m[0][j] = c * b[0] + s * b[1] + h[0];
        m[1][j] = -s * b[0] + c * b[1] + h[1];
        m[2][j] = b[2] + h[2];
    }
    m[0][7] = f64::NAN; // skipped
    let f = hard_iron_fit([&m[0], &m[1], &m[2]]).unwrap();
    assert!(
        (f.offset[0] - 3.0).abs() < 1e-6 && (f.offset[1] + 2.0).abs() < 1e-6,
        "{f:?}"
    );
    assert_eq!(f.offset[2], 0.0);
    let r = (b[0] * b[0] + (b[2] + h[2]) * (b[2] + h[2])).sqrt();
    assert!(
        (f.radius - r).abs() < 1e-6 && f.rms < 1e-6 && f.used == n - 1,
        "{f:?}"
    );
    // a platform that never turns cannot show it
    let still = vec![1.0; 50];
    assert!(hard_iron_fit([&still, &still, &still]).is_none());
}

#[test]
fn derotation_holds_a_room_fixed_field_still_while_the_platform_turns() {
    // a platform swinging about a tilted axis at up to 60 °/s (rate 60·sin(2πt/3) °/s): the
    // earth field turns in the body frame by hundreds of mGs per slot, not linearly; the coil
    // fields are given in the body frame at each flip
    let sched = Schedule {
        n_coils: 3,
        first_slot_start: 1.0,
        half_period: 0.5,
        positive_first: true,
    };
    let coil = [
        Vector3::new(12.0, -3.0, 7.5),
        Vector3::new(-0.8, 0.4, 2.0),
        Vector3::new(0.3, 0.1, -0.6),
    ];
    let earth = Vector3::new(150.0, 120.0, -440.0);
    let axis = Vector3::new(0.2, 0.0, 1.0).normalize();
    let (amp, per) = (60f64.to_radians(), 3.0);
    let om = std::f64::consts::TAU / per;
    let rate = |t: f64| amp * (om * t).sin();
    let angle = |t: f64| amp / om * (1.0 - (om * t).cos());
    let att = |t: f64| rot_matrix(&quat_from_rotvec(&(axis * angle(t))));
    let mut r = Rng::new(9);
    let (mut t, mut g, mut m) = (
        Vec::new(),
        [vec![], vec![], vec![]],
        [vec![], vec![], vec![]],
    );
    for k in 0..(40 * 200) {
        let tt = 0.003 + k as f64 / 200.0;
        t.push(tt);
        // body → room after time tt of constant rates
        let rb = att(tt);
        let x = (tt - sched.first_slot_start) / sched.half_period;
        let j = x.floor() as i64;
        let mut b = rb.transpose() * earth;
        if j >= 0 {
            // the coil field, fixed in the body frame of the slot's flip, seen from tt
            let slot = j / 2;
            let (c, _, f, _) = sched.slot(slot);
            let pol = if j % 2 == 0 { 1.0 } else { -1.0 };
            let rf = att(f);
            b += rb.transpose() * rf * coil[c] * pol;
        }
        for ax in 0..3 {
            g[ax].push(axis[ax] * rate(tt));
            m[ax].push(b[ax] + r.gauss(0.45));
        }
    }
    // derotate with the rates g, then the trend method
    let derotated = |g: &[Vec<f64>; 3]| {
        let mr = derotate(&t, [&g[0], &g[1], &g[2]], [&m[0], &m[1], &m[2]], &sched);
        ext(&t, &mr, &sched, Method::Trend, 0.0)
    };
    let (cyc, skipped) = derotated(&g);
    assert!(skipped.is_empty() && cyc.len() == 38, "{skipped:?}");
    let worst = cyc
        .iter()
        .flat_map(|c| (0..3).map(move |ax| ((c.b[ax] - coil[c.coil][ax]) / c.var[ax].sqrt()).abs()))
        .fold(0.0f64, f64::max);
    assert!(worst < 4.0, "worst {worst}σ");
    // without the derotation the turn leaves errors of many mGs
    let (raw, _) = ext(&t, &m, &sched, Method::Trend, 0.0);
    let bad = raw
        .iter()
        .map(|c| (Vector3::from(c.b) - coil[c.coil]).norm())
        .fold(0.0f64, f64::max);
    assert!(bad > 5.0, "{bad}");
    // a NaN rate takes its slot out, with a reason
    g[2][3000] = f64::NAN;
    let (c2, sk) = derotated(&g);
    assert!(
        c2.len() == 37 && sk.len() == 1 && sk[0].reason.to_string().contains("NaN"),
        "{sk:?}"
    );
}
