//! Tests of the dead reckoning.

use super::state::*;
use super::*;
use crate::motion::{self, Cov, State};
use crate::rotation::{quat_from_euler, quat_normalize};
use crate::G0;
use nalgebra::{Vector3, Vector4};

/// m samples at 200 Hz of a signal that is `v` inside `when` (s) and 0 elsewhere: (t, signal)
fn pulse(m: usize, when: std::ops::Range<f64>, v: f64) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..m).map(|k| k as f64 * 0.005).collect();
    let y = t
        .iter()
        .map(|t| if when.contains(t) { v } else { 0.0 })
        .collect();
    (t, y)
}

fn still(m: usize, noise: f64) -> (Vec<f64>, [Vec<f64>; 3], [Vec<f64>; 3]) {
    let t: Vec<f64> = (0..m).map(|k| k as f64 * 0.005).collect();
    let mut rng = crate::rng::Rng::new(7);
    let acc = [0, 1, 2].map(|i| {
        (0..m)
            .map(|_| if i == 2 { G0 } else { 0.0 } + noise * rng.normal())
            .collect::<Vec<f64>>()
    });
    let gyr = [0, 1, 2].map(|_| (0..m).map(|_| 0.0028 * rng.normal()).collect::<Vec<f64>>());
    (t, acc, gyr)
}

#[test]
fn a_level_platform_at_rest_stays_put_with_zupt() {
    let (t, acc, gyr) = still(4000, 0.015);
    let imu = ImuSlices {
        t: &t,
        acc: [&acc[0], &acc[1], &acc[2]],
        gyr: [&gyr[0], &gyr[1], &gyr[2]],
    };
    let cfg = DrConfig::default();
    let sig = process(&imu, &cfg);
    for i in 0..3 {
        assert!(sig.acc[i].extracted.iter().all(|&v| v == 0.0), "axis {i}");
        assert!(sig.gyr[i].extracted.iter().all(|&v| v == 0.0), "axis {i}");
    }
    let tr = run(
        &sig,
        &t,
        &Start::at_rest(Vector3::zeros(), 0.3),
        &cfg,
        None,
        |_| {},
    );
    assert!(tr.flags[1..].iter().all(|f| f.zupt));
    let end = tr.x.last().unwrap();
    assert!(motion::pos(end).norm() < 1e-12);
    assert!((crate::rotation::yaw_of(&motion::quat(end)) - 0.3).abs() < 1e-9);
}

#[test]
fn a_straight_run_integrates_the_extracted_acceleration_peak() {
    // rest 2 s, accelerate 1.5 m/s² for 0.5 s, cruise 0.75 m/s for 8 s: no noise
    let (t, ax) = pulse(2100, 2.0..2.5, 1.5);
    let m = t.len();
    let zero = vec![0.0; m];
    let az = vec![G0; m];
    let imu = ImuSlices {
        t: &t,
        acc: [&ax, &zero, &az],
        gyr: [&zero, &zero, &zero],
    };
    // the moving average keeps the area of the peak; with flank = 0 the whole smoothed peak
    // is kept and the speed is exact; the seed's 10 % flanks lose a little of it
    for (flank, tol) in [(0.0, 1e-9), (0.1, 0.0075)] {
        let cfg = DrConfig {
            zupt: false,
            flank,
            ..DrConfig::default()
        };
        let sig = process(&imu, &cfg);
        let tr = run(
            &sig,
            &t,
            &Start::at_rest(Vector3::zeros(), 0.0),
            &cfg,
            None,
            |_| {},
        );
        let end = tr.x.last().unwrap();
        assert!(
            end[3] <= 0.75 + 1e-9 && (end[3] - 0.75).abs() < tol,
            "speed {}",
            end[3]
        );
        // true distance: 0.5·1.5·0.25 + 0.75·(10.5 − 2.5) = 6.1875 m
        assert!((end[0] - 6.1875).abs() < 0.01 + 8.0 * tol, "x {}", end[0]);
        assert!(end[1].abs() < 1e-12 && end[2].abs() < 1e-12);
    }
}

/// ∂yaw/∂q of a state by central differences.
fn yaw_grad(x: &State) -> Vector4<f64> {
    let mut g = Vector4::zeros();
    let q0 = motion::quat(x);
    for i in 0..4 {
        let h = 1e-7;
        let (mut a, mut b) = (q0, q0);
        a[i] += h;
        b[i] -= h;
        g[i] = crate::rotation::wrap_pi(crate::rotation::yaw_of(&a) - crate::rotation::yaw_of(&b))
            / (2.0 * h);
    }
    g
}

/// Var(yaw) of a state covariance through the finite-difference gradient of the yaw.
fn yaw_var(x: &State, q: &Cov) -> f64 {
    let g = yaw_grad(x);
    (g.transpose() * q.fixed_view::<4, 4>(6, 6) * g)[(0, 0)]
}

#[test]
fn heading_variance_lies_along_a_body_z_rotation_and_has_the_given_size() {
    let mut x = State::zeros();
    let q0 = quat_normalize(&Vector4::new(0.9, 0.05, -0.08, 0.4));
    x.fixed_rows_mut::<4>(6).copy_from(&q0);
    // g against the finite difference of the z part of M_Δq (5.32)
    let eps = 1e-7;
    let fd = (crate::rotation::m_delta_q(&Vector3::new(0.0, 0.0, eps), 1.0) * q0 - q0) / eps;
    let mut q = Cov::zeros();
    add_heading_variance(&x, &mut q, 1.0);
    let blk = q.fixed_view::<4, 4>(6, 6).into_owned();
    assert!(
        (blk - fd * fd.transpose()).amax() < 1e-8,
        "{blk} vs {}",
        fd * fd.transpose()
    );
    // nearly level: the yaw variance is the variance added
    let mut x = State::zeros();
    x.fixed_rows_mut::<4>(6)
        .copy_from(&quat_from_euler(0.01, -0.02, 0.7));
    let mut q = Cov::zeros();
    add_heading_variance(&x, &mut q, 0.03f64.powi(2));
    assert!(
        (yaw_var(&x, &q).sqrt() - 0.03).abs() < 1e-4,
        "{}",
        yaw_var(&x, &q).sqrt()
    );
}

#[test]
fn the_re_laid_velocity_takes_the_heading_variance_and_correlation() {
    // level, heading 40°, moving 0.8 m/s along it; yaw σ 2°, velocity σ 0.01 m/s per axis
    let psi = 40f64.to_radians();
    let mut x = State::zeros();
    x.fixed_rows_mut::<4>(6)
        .copy_from(&quat_from_euler(0.0, 0.0, psi));
    x[3] = 0.8 * psi.cos();
    x[4] = 0.8 * psi.sin();
    let mut q = Cov::zeros();
    for i in 3..6 {
        q[(i, i)] = 1e-4;
    }
    let s_psi = 2f64.to_radians();
    add_heading_variance(&x, &mut q, s_psi * s_psi);
    let before = q;
    let a = level_state_cov(&x, &mut q);
    let j = level_state_jacobian(&x);
    assert_eq!(a, j.fixed_rows::<3>(3).into_owned());
    assert!((q - j * before * j.transpose()).amax() < 1e-15);
    // J against central differences of level_state, here and at a tilted, reversed state
    let mut tilted = x;
    tilted
        .fixed_rows_mut::<4>(6)
        .copy_from(&(quat_from_euler(0.1, -0.2, 2.5) * 1.1));
    tilted[3] = -0.3;
    tilted[4] = -0.5;
    tilted[5] = 0.05;
    for st in [x, tilted] {
        let ja = level_state_jacobian(&st);
        for c in 3..10 {
            let h = 1e-6;
            let (mut a, mut b) = (st, st);
            a[c] += h;
            b[c] -= h;
            level_state(&mut a);
            level_state(&mut b);
            for r in 3..6 {
                let fd = (a[r] - b[r]) / (2.0 * h);
                assert!(
                    (fd - ja[(r, c)]).abs() < 1e-6,
                    "row {r} col {c}: {fd} vs {}",
                    ja[(r, c)]
                );
            }
        }
    }
    // lateral unit vector and the yaw gradient
    let lat = Vector3::new(-psi.sin(), psi.cos(), 0.0);
    let along = Vector3::new(psi.cos(), psi.sin(), 0.0);
    let pv = q.fixed_view::<3, 3>(3, 3).into_owned();
    let var_lat = (lat.transpose() * pv * lat)[(0, 0)];
    let var_along = (along.transpose() * pv * along)[(0, 0)];
    // the lateral velocity is 0.8·δψ: variance 0.8²σψ², the old lateral 1e-4 gone
    assert!(
        (var_lat / (0.64 * s_psi * s_psi) - 1.0).abs() < 1e-3,
        "{var_lat}"
    );
    assert!((var_along / 1e-4 - 1.0).abs() < 1e-3, "{var_along}");
    // and it is fully correlated with the heading
    let yv = yaw_var(&x, &q);
    let g = yaw_grad(&x);
    let cov_lat_yaw = (lat.transpose() * q.fixed_view::<3, 4>(3, 6) * g)[(0, 0)];
    let rho = cov_lat_yaw / (var_lat * yv).sqrt();
    assert!((rho - 1.0).abs() < 1e-3, "correlation {rho}");
}

#[test]
fn a_curve_leaves_its_relative_heading_variance_behind() {
    // rest 1 s, a 90° turn on the spot at 45°/s for 2 s, rest 1 s; no noise
    let (t, gz) = pulse(800, 1.0..3.0, 45f64.to_radians());
    let m = t.len();
    let zero = vec![0.0; m];
    let az = vec![G0; m];
    let imu = ImuSlices {
        t: &t,
        acc: [&zero, &zero, &az],
        gyr: [&zero, &zero, &gz],
    };
    let end_var = |rel: f64| {
        let cfg = DrConfig {
            sigma_turn_rel: rel,
            ..DrConfig::default()
        };
        let sig = process(&imu, &cfg);
        let turned: f64 = sig.gyr[2]
            .extracted
            .iter()
            .zip(&sig.dt)
            .map(|(w, d)| w * d)
            .sum();
        let tr = run(
            &sig,
            &t,
            &Start::at_rest(Vector3::zeros(), 0.0),
            &cfg,
            None,
            |_| {},
        );
        (yaw_var(tr.x.last().unwrap(), &tr.cov_end), turned)
    };
    let (v0, turned) = end_var(0.0);
    let (v1, _) = end_var(0.02);
    assert!(
        (turned - std::f64::consts::FRAC_PI_2).abs() < 0.05,
        "turned {turned}"
    );
    let added = (v1 - v0).sqrt();
    assert!(
        (added / (0.02 * turned) - 1.0).abs() < 0.02,
        "added σ {added} rad for {turned} rad turned"
    );
}

#[test]
fn strapdown_of_a_still_sensor_drifts_quadratically() {
    // a still, level sensor with an accelerometer bias b on x and nothing else: the plain
    // integration drifts by ½·b·t², four times as far in twice the time
    let (t, mut acc, _) = still(4001, 0.0);
    let b = 0.01;
    acc[0].iter_mut().for_each(|a| *a = b);
    let zero = vec![0.0; t.len()];
    let imu = ImuSlices {
        t: &t,
        acc: [&acc[0], &acc[1], &acc[2]],
        gyr: [&zero, &zero, &zero],
    };
    let tr = strapdown(&imu, &Start::at_rest(Vector3::zeros(), 0.0));
    let x_at = |k: usize| motion::pos(&tr.x[k])[0];
    for k in [1000, 2000, 4000] {
        let expected = 0.5 * b * t[k] * t[k];
        assert!(
            (x_at(k) / expected - 1.0).abs() < 1e-9,
            "t = {} s: {} m, not {expected} m",
            t[k],
            x_at(k)
        );
    }
    assert!((x_at(4000) / x_at(2000) - 4.0).abs() < 1e-9);
    assert!(motion::pos(&tr.x[4000]).fixed_rows::<2>(1).norm() < 1e-12);
}

#[test]
fn config_rejects_an_even_window() {
    let c = DrConfig {
        window: 50,
        ..DrConfig::default()
    };
    assert_eq!(c.validate().unwrap_err().key, "dr.window");
    assert!(DrConfig::default().validate().is_ok());
}

#[test]
fn the_prediction_reads_only_the_signals_it_keeps() {
    // rest, accelerate, turn while driving, with noise: every rule of the prediction runs
    let (t, ax) = pulse(3000, 2.0..2.6, 1.2);
    let (_, gz) = pulse(3000, 6.0..8.0, 40f64.to_radians());
    let (_, acc, gyr) = still(3000, 0.02);
    let sum = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x + y).collect::<Vec<f64>>();
    let (ax, gz) = (sum(&ax, &acc[0]), sum(&gz, &gyr[2]));
    let imu = ImuSlices {
        t: &t,
        acc: [&ax, &acc[1], &acc[2]],
        gyr: [&gyr[0], &gyr[1], &gz],
    };
    let cfg = DrConfig::default();
    let full = process(&imu, &cfg);
    let mut kept = full.clone();
    kept.keep_predictor_inputs();
    let freed =
        full.f64_columns().len() - kept.f64_columns().iter().filter(|c| !c.is_empty()).count();
    assert_eq!(freed, 7);
    let start = Start::at_rest(Vector3::zeros(), 0.4);
    let a = run(&full, &t, &start, &cfg, None, |_| {});
    let b = run(&kept, &t, &start, &cfg, None, |_| {});
    assert!(a.flags.iter().any(|f| f.zupt) && a.flags.iter().any(|f| !f.zupt));
    assert_eq!(a.x, b.x);
    assert_eq!(a.sd, b.sd);
}

#[test]
fn a_dead_reckoning_row_reads_back_equal_from_its_numbers() {
    use crate::store::Record;
    let mut x = crate::motion::State::zeros();
    for i in 0..10 {
        x[i] = 0.1 * i as f64 - 0.3;
    }
    for flags in [
        Flags::default(),
        Flags {
            zupt: true,
            curve: false,
            slope: true,
            speed_set: true,
        },
    ] {
        let row = crate::dr::DrRow {
            t: 12.5,
            x,
            sd: [0.1, f64::NAN, 3.0],
            flags,
        };
        let mut v = [0.0; crate::dr::DrRow::LEN];
        row.write(&mut v);
        let back = crate::dr::DrRow::read(&v);
        assert_eq!(back.flags, row.flags);
        assert_eq!((back.t, back.x), (row.t, row.x));
        assert_eq!(back.sd.map(f64::to_bits), row.sd.map(f64::to_bits));
    }
}

#[test]
fn the_barometer_is_fused_once_per_interval_from_the_first_finite_height() {
    let mut pick = crate::dr::BaroPicker::new(1.0);
    let taken: Vec<f64> = [
        (0.0, f64::NAN),
        (0.5, 2.0),
        (1.0, 2.0),
        (1.6, 2.0),
        (2.0, f64::NAN),
        (2.6, 1.0),
    ]
    .iter()
    .filter(|&&(t, z)| pick.take(t, z))
    .map(|&(t, _)| t)
    .collect();
    assert_eq!(taken, vec![0.5, 1.6, 2.6]);
}

#[test]
fn the_levelled_covariance_is_j_q_jt_with_every_correlation() {
    let mut x = State::zeros();
    x.fixed_rows_mut::<4>(6)
        .copy_from(&quat_from_euler(0.05, -0.1, 1.2));
    x[3] = 0.3;
    x[4] = 0.6;
    x[5] = -0.02;
    let m = Cov::from_fn(|i, j| ((i * 5 + j * 7) % 13) as f64 * 0.02 - 0.1);
    let mut q = m * m.transpose() + Cov::identity() * 1e-3;
    let want = {
        let j = level_state_jacobian(&x);
        j * q * j.transpose()
    };
    level_state_cov(&x, &mut q);
    assert!(
        (q - want).amax() < 1e-14 * want.amax(),
        "{}",
        (q - want).amax()
    );
}

#[test]
fn the_columns_to_fill_are_the_columns_read_in_their_order() {
    let mut s = Signals::default();
    for (i, c) in s.f64_columns_mut().into_iter().enumerate() {
        c.extend([i as f64, -(i as f64)]);
    }
    let cols = s.f64_columns();
    assert_eq!(cols.len(), 27);
    for (i, c) in cols.iter().enumerate() {
        assert_eq!(*c, &[i as f64, -(i as f64)][..], "column {i}");
    }
    // the rows read the columns they are named for
    s.gravity.level = vec![true, false];
    let r = s.row(1);
    assert_eq!(r.dt, -0.0);
    assert_eq!(r.pitch, -2.0);
    assert_eq!(r.w[0], -5.0);
    assert_eq!(r.acc_raw_var[2], -26.0);
}
