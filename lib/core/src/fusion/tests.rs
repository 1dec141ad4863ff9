//! Tests of the fusion.

use super::update::{attempt, UpdateCtx};
use super::*;
use crate::kalman::Model;
use crate::motion::{self, Cov};
use crate::obs::Sensor;
use crate::rotation::quat_from_euler;
use crate::rotation::rot_matrix;
use nalgebra::{DMatrix, DVector, Vector3};

fn geo() -> Geometry {
    Geometry {
        sensors: vec![
            Sensor {
                pos: Vector3::new(10.0, 2.0, 3.0),
                yaw: 0.2,
                pitch: -0.785,
            },
            Sensor {
                pos: Vector3::new(16.0, 2.5, 3.0),
                yaw: 3.0,
                pitch: -0.785,
            },
        ],
        levers: vec![Vector3::new(0.1, -0.05, 0.2)],
        coils: vec![CoilGeom {
            pos: Vector3::new(12.0, 0.5, 1.0),
            kappa: 1.0e3,
        }],
    }
}

#[test]
fn the_student_scale_takes_f_on_position_and_velocity_and_keeps_the_attitude() {
    // a full, positive definite covariance
    let a =
        Cov::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.01 + if i == j { 0.5 } else { 0.0 });
    let p0 = a * a.transpose();
    let c0 = motion::StateVec::from_fn(|i, _| 0.01 * (i as f64 + 1.0));
    let (nu, nis, dof) = (15.0, 2.0, 6);
    let (mut p, mut c) = (p0, c0);
    let f = student_scale(&mut p, Some(&mut c), nu, nis, dof);
    // (ν + NIS)/(ν + dof): an innovation below its dof shrinks
    assert!((f - 17.0 / 21.0).abs() < 1e-15);
    for i in 0..10 {
        for j in 0..10 {
            let want = match (i < 6, j < 6) {
                (true, true) => f,
                (false, false) => 1.0,
                _ => f.sqrt(),
            };
            assert!((p[(i, j)] - want * p0[(i, j)]).abs() < 1e-15, "({i}, {j})");
        }
        let want = if i < 6 { f.sqrt() } else { 1.0 };
        assert!((c[i] - want * c0[i]).abs() < 1e-15);
    }
    // congruent: still symmetric positive definite; a large innovation widens
    assert!(p.cholesky().is_some() && (p - p.transpose()).amax() == 0.0);
    let mut q = p0;
    let g = student_scale(&mut q, None, nu, 40.0, dof);
    assert!(g > 2.0 && q[(0, 0)] > p0[(0, 0)] && q[(6, 6)] == p0[(6, 6)]);
    // ν → ∞: the Gaussian filter
    let mut r = p0;
    student_scale(&mut r, None, 1e15, 40.0, dof);
    assert!((r - p0).amax() < 1e-12);
}

#[test]
fn the_update_likelihood_is_the_exact_gaussian_for_a_linear_model_and_prices_dropped_rows() {
    // two heights (linear in z, with a lag through v_z): Laplace's approximation is exact
    let g = geo();
    let cfg = FuseConfig::default();
    let rows = vec![Row::Height, Row::Height];
    let lag = 0.01;
    let xd = DVector::from_vec(vec![1.0, 2.0, 0.3, 0.5, 0.0, 0.02, 1.0, 0.0, 0.0, 0.0]);
    let mut pd = DMatrix::<f64>::identity(10, 10) * 0.01;
    pd[(2, 2)] = 0.04;
    pd[(2, 5)] = 0.001;
    pd[(5, 2)] = 0.001;
    let var = vec![0.01, 0.02];
    let h = DMatrix::from_fn(2, 10, |_, c| match c {
        2 => 1.0,
        5 => -lag,
        _ => 0.0,
    });
    let gauss =
        |l: &[f64], idx: &[usize]| {
            let z = xd[2] - xd[5] * lag;
            let v = DVector::from_iterator(idx.len(), idx.iter().map(|&i| l[i] - z));
            let hs = DMatrix::from_fn(idx.len(), 10, |r, c| h[(idx[r], c)]);
            let s =
                &hs * &pd * hs.transpose()
                    + DMatrix::from_fn(idx.len(), idx.len(), |a, b| {
                        if a == b {
                            var[idx[a]]
                        } else {
                            0.0
                        }
                    });
            let n = idx.len() as f64;
            -0.5 * (v.dot(&s.clone().lu().solve(&v).unwrap())
                + s.determinant().ln()
                + n * (2.0 * std::f64::consts::PI).ln())
        };
    let run = |l: &[f64]| {
        let full = Obs {
            rows: rows.clone(),
            geo: &g,
            lag,
            slot: None,
        };
        let v0 = full.residual(&DVector::from_vec(l.to_vec()), &xd);
        let ctx = UpdateCtx {
            cfg: &cfg,
            geo: &g,
            rows: &rows,
            l,
            var: &var,
            v0: &v0,
            kind: EventKind::Baro,
            lag,
            scale_ll: 1.0,
            akf_lambda: 1.0,
            prior_pos: Vector3::new(xd[0], xd[1], xd[2]),
            with_loglik: true,
            slot: None,
        };
        attempt(&ctx, &xd, &pd, &[0, 1])
    };
    let l = [0.35, 0.18];
    let a = run(&l);
    assert_eq!(a.keep, vec![0, 1]);
    assert!(
        (a.loglik - gauss(&l, &[0, 1])).abs() < 1e-9,
        "{} vs {}",
        a.loglik,
        gauss(&l, &[0, 1])
    );
    // a gross second height: χ² drops it, and it counts ln α − ½ (c + ln Q_vv,22 + ln 2π)
    let l = [0.35, 5.0];
    let a = run(&l);
    assert_eq!((a.keep.clone(), a.n_chi2_rejected), (vec![0], 1));
    let c1 = crate::stats::chi2_quantile(1.0 - cfg.outliers.alpha, 1.0);
    let s22 = (h.row(1) * &pd * h.row(1).transpose())[(0, 0)] + var[1];
    let want = gauss(&l, &[0])
        + (cfg.outliers.alpha.ln() - 0.5 * (c1 + s22.ln() + (2.0 * std::f64::consts::PI).ln()));
    assert!((a.loglik - want).abs() < 1e-9, "{} vs {want}", a.loglik);
}

/// `akf-xx` on a linear model (two heights): the state is the Kalman update on λ·Q⁻ (6.12), the
/// covariance carried on that of the update on Q⁻ (`AkfPosterior::Nominal`), or of λ·Q⁻ (`Scaled`).
#[test]
fn the_akf_xx_update_takes_the_scaled_gain_and_the_nominal_covariance() {
    let g = geo();
    let rows = vec![Row::Height, Row::Height];
    let xd = DVector::from_vec(vec![1.0, 2.0, 0.3, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let mut pd = DMatrix::<f64>::identity(10, 10) * 0.01;
    pd[(2, 2)] = 0.04;
    let (var, l) = (vec![0.01, 0.02], [0.35, 0.28]);
    let h = DMatrix::from_fn(2, 10, |_, c| if c == 2 { 1.0 } else { 0.0 });
    let r = DMatrix::from_diagonal(&DVector::from_vec(var.clone()));
    let v = DVector::from_vec(vec![l[0] - xd[2], l[1] - xd[2]]);
    // the textbook update on a prior p
    let kalman = |p: &DMatrix<f64>| {
        let s = &h * p * h.transpose() + &r;
        let k = p * h.transpose() * s.try_inverse().unwrap();
        let i = DMatrix::<f64>::identity(10, 10);
        (&xd + &k * &v, (&i - &k * &h) * p)
    };
    let lambda = 4.0;
    for (posterior, want_p) in [
        (config::AkfPosterior::Nominal, kalman(&pd).1),
        (config::AkfPosterior::Scaled, kalman(&(&pd * lambda)).1),
    ] {
        let mut cfg = FuseConfig::default();
        cfg.filter.kind = FilterKind::AkfXx;
        cfg.filter.akf_xx_posterior = posterior;
        cfg.outliers.chi2 = false;
        let full = Obs {
            rows: rows.clone(),
            geo: &g,
            lag: 0.0,
            slot: None,
        };
        let v0 = full.residual(&DVector::from_vec(l.to_vec()), &xd);
        let ctx = UpdateCtx {
            cfg: &cfg,
            geo: &g,
            rows: &rows,
            l: &l,
            var: &var,
            v0: &v0,
            kind: EventKind::Milps,
            lag: 0.0,
            scale_ll: 1.0,
            akf_lambda: lambda,
            prior_pos: Vector3::new(xd[0], xd[1], xd[2]),
            with_loglik: false,
            slot: None,
        };
        let u = attempt(&ctx, &xd, &pd, &[0, 1]).u.expect("an update");
        let want_x = kalman(&(&pd * lambda)).0;
        assert!((&u.x - &want_x).amax() < 1e-9, "{posterior:?}: x");
        assert!((&u.p - &want_p).amax() < 1e-9, "{posterior:?}: p");
    }
}

#[test]
fn every_observation_jacobian_passes_finite_differences() {
    let g = geo();
    let q = quat_from_euler(0.05, -0.1, 0.8);
    let x = DVector::from_vec(vec![12.7, 2.3, 0.3, 0.4, 0.1, 0.0, q[0], q[1], q[2], q[3]]);
    let rows = vec![
        Row::Azimuth(0, 0),
        Row::Elevation(0, 1),
        Row::Tdoa(0, 1, 0),
        Row::Field(0, 0),
        Row::Field(0, 1),
        Row::Field(0, 2),
        Row::CoilDistance(0),
        Row::CoilElevation(0),
        Row::Direction(0),
        Row::Direction(1),
        Row::Direction(2),
        Row::Height,
        Row::BodyVel(0),
        Row::BodyVel(1),
        Row::BodyVel(2),
    ];
    // the state 4 ms past the observation: the position rows also depend on the velocity;
    // with a slot (the trend extraction's weights) the field rows depend on it through τ too
    let w = crate::milps::slot_weights(crate::milps::Method::Trend, 92, 91, 0.5, 0.005, true);
    for slot in [None, Some(&w[..])] {
        let m = Obs {
            rows: rows.clone(),
            geo: &g,
            lag: 0.004,
            slot,
        };
        let h = m.jacobian(&x);
        let eps = 1e-6;
        for c in 0..10 {
            let mut a = x.clone();
            let mut b = x.clone();
            a[c] += eps;
            b[c] -= eps;
            let fd = (m.value(&a) - m.value(&b)) / (2.0 * eps);
            for r in 0..fd.len() {
                let tol = 1e-6 * (1.0 + fd[r].abs());
                assert!(
                    (fd[r] - h[(r, c)]).abs() < tol,
                    "row {r} ({:?}) col {c}: {} vs {}",
                    m.rows[r],
                    fd[r],
                    h[(r, c)]
                );
            }
        }
    }
}

#[test]
fn the_slot_model_is_the_flip_field_at_rest_and_differs_by_the_curvature_in_motion() {
    let g = geo();
    let q = quat_from_euler(0.05, -0.1, 0.8);
    let rows = vec![Row::Field(0, 0), Row::Field(0, 1), Row::Field(0, 2)];
    let w = crate::milps::slot_weights(crate::milps::Method::Trend, 92, 92, 0.5, 0.005, true);
    let at = |vx: f64, slot| {
        // passing the coil at 0.9 m horizontal distance
        let c = g.coils[0].pos;
        let x = DVector::from_vec(vec![
            c[0] - 0.1,
            c[1] + 0.9,
            0.3,
            vx,
            0.0,
            0.0,
            q[0],
            q[1],
            q[2],
            q[3],
        ]);
        Obs {
            rows: rows.clone(),
            geo: &g,
            lag: 0.0,
            slot,
        }
        .value(&x)
    };
    let rest = (at(0.0, Some(&w[..])) - at(0.0, None)).amax();
    assert!(rest < 1e-9 * at(0.0, None).amax(), "at rest: {rest}");
    // moving at 0.5 m/s: the extraction of the field along the pass is not its value at
    // the flip, by a part per cent (the curvature), and the sum's second-order estimate
    // ½ Σ w τ² · d²b/dτ² agrees
    let (flip, slot) = (at(0.5, None), at(0.5, Some(&w[..])));
    let rel = (&slot - &flip).norm() / flip.norm();
    assert!((1e-4..0.1).contains(&rel), "relative difference {rel}");
    let h = 1e-3;
    let c = g.coils[0].pos;
    let f = |tau: f64| {
        let p = Vector3::new(c[0] - 0.1 + 0.5 * tau, c[1] + 0.9, 0.3);
        rot_matrix(&q).transpose() * coil_field_jac(&p, &g.coils[0]).0
    };
    let d2 = (f(h) - f(0.0) * 2.0 + f(-h)) / (h * h);
    let d2 = DVector::from_column_slice(d2.as_slice());
    let m2: f64 = w.iter().map(|(tau, w)| w * tau * tau).sum();
    let second = &d2 * (0.5 * m2);
    let diff = &slot - &flip;
    assert!(
        (&diff - &second).norm() < 0.3 * second.norm(),
        "slot − flip {diff:?} against ½ Σwτ² b'' {second:?}"
    );
}

#[test]
fn the_non_holonomic_constraint_reads_the_body_velocity_and_pulls_it_onto_the_heading() {
    let g = geo();
    // heading 30°, moving at 0.5 m/s along 40°: the body frame sees a lateral 0.5·sin 10°
    let q = quat_from_euler(0.0, 0.0, 30f64.to_radians());
    let dir = 40f64.to_radians();
    let x = DVector::from_vec(vec![
        1.0,
        2.0,
        0.0,
        0.5 * dir.cos(),
        0.5 * dir.sin(),
        0.0,
        q[0],
        q[1],
        q[2],
        q[3],
    ]);
    let m = Obs {
        rows: vec![Row::BodyVel(0), Row::BodyVel(1), Row::BodyVel(2)],
        geo: &g,
        lag: 0.0,
        slot: None,
    };
    let v = m.value(&x);
    let d = 10f64.to_radians();
    assert!((v[0] - 0.5 * d.cos()).abs() < 1e-12 && (v[1] - 0.5 * d.sin()).abs() < 1e-12);
    assert!(v[2].abs() < 1e-12);
    // one update with the constraint moves the velocity direction towards the heading
    let rows = vec![Row::BodyVel(1), Row::BodyVel(2)];
    let obs = Obs {
        rows,
        geo: &g,
        lag: 0.0,
        slot: None,
    };
    let mut p = DMatrix::<f64>::identity(10, 10) * 1e-4;
    for i in 3..6 {
        p[(i, i)] = 0.01;
    }
    let l = DVector::from_vec(vec![0.0, 0.0]);
    let r = DMatrix::<f64>::identity(2, 2) * 0.05f64.powi(2);
    let u = crate::kalman::ikf_update(
        &x,
        &p,
        &l,
        &r,
        &obs,
        &crate::kalman::IkfOptions {
            max_iter: 10,
            eps_x: 1e-12,
            damped: true,
        },
    )
    .unwrap();
    let after = u.x[4].atan2(u.x[3]);
    assert!(
        after < dir - 0.5 * d && after > 30f64.to_radians() - 1e-3,
        "{}",
        after.to_degrees()
    );
}

#[test]
fn coil_field_matches_the_seed_equations() {
    let c = CoilGeom {
        pos: Vector3::new(1.0, 2.0, 0.5),
        kappa: 700.0,
    };
    let p = Vector3::new(2.3, 1.1, 0.2);
    let (b, _) = coil_field_jac(&p, &c);
    let r = crate::coil::coil_field(&p, &c.pos, c.kappa);
    assert!((b - r).norm() < 1e-12 * r.norm());
}

#[test]
fn a_slots_field_alone_is_the_field_beside_its_jacobians_to_the_bit() {
    let c = CoilGeom {
        pos: Vector3::new(1.0, 2.0, 0.5),
        kappa: 700.0,
    };
    let slot: Vec<(f64, f64)> = (0..40)
        .map(|j| (j as f64 * 0.005 - 0.1, 0.025 + 1e-4 * j as f64))
        .collect();
    for k in 0..25 {
        let p = Vector3::new(2.3 - 0.1 * k as f64, 1.1 + 0.07 * k as f64, 0.2);
        let v = Vector3::new(0.4, -0.1 * (k % 3) as f64, 0.0);
        assert_eq!(
            slot_field(&p, &v, &c, &slot),
            slot_field_jac(&p, &v, &c, &slot).0
        );
        assert_eq!(slot_field(&p, &v, &c, &[]), Vector3::zeros());
    }
}

#[test]
fn the_slot_in_a_few_gauss_points_gives_the_field_and_its_jacobian_of_every_sample() {
    let g = geo();
    let q = quat_from_euler(0.05, -0.1, 0.8);
    let rows = vec![Row::Field(0, 0), Row::Field(0, 1), Row::Field(0, 2)];
    let w = crate::milps::slot_weights(crate::milps::Method::Trend, 92, 91, 0.5, 0.005, true);
    let short = crate::milps::compress_slot(&w, 6);
    assert!(short.len() <= 24, "{} points", short.len());
    let c = g.coils[0].pos;
    // passing the coil at 1.5 m, 0.9 m and 0.6 m, at walking pace and twice that
    for (dist, speed) in [(1.5, 0.5), (0.9, 0.5), (0.9, 1.0), (0.6, 1.0)] {
        let x = DVector::from_vec(vec![
            c[0] - 0.1,
            c[1] + dist,
            c[2],
            speed,
            0.1,
            0.0,
            q[0],
            q[1],
            q[2],
            q[3],
        ]);
        let obs = |slot| Obs {
            rows: rows.clone(),
            geo: &g,
            lag: 0.004,
            slot,
        };
        let (full, few) = (obs(Some(&w[..])), obs(Some(&short[..])));
        let (v_full, v_few) = (full.value(&x), few.value(&x));
        let (h_full, h_few) = (full.jacobian(&x), few.jacobian(&x));
        let dv = (&v_full - &v_few).amax() / v_full.amax();
        let dh = (&h_full - &h_few).amax() / h_full.amax();
        assert!(
            dv < 1e-9 && dh < 1e-8,
            "{dist} m, {speed} m/s: field {dv}, Jacobian {dh}"
        );
    }
}
