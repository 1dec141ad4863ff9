//! The simulator's physics against the seed's equations and against itself (finite differences).

use nalgebra::Vector3;
use nlos_core::campaign::CampaignConfig;
use nlos_core::rotation::{quat_conj, quat_from_rotvec, quat_mul, rot_matrix};
use nlos_core::testfield::TestField;
use nlos_core::G0;
use nlos_sim::vehicle::Motion;

fn testfield() -> TestField {
    toml::from_str(include_str!("../../../configs/testfield.toml")).unwrap()
}

fn campaign(extra: &str) -> CampaignConfig {
    toml::from_str(&format!("name = \"x\"\nroute = \"1\"\n{extra}")).unwrap()
}

fn motion(cfg: &CampaignConfig, tf: &TestField) -> Motion {
    nlos_sim::sensors::motion_of(cfg, tf).unwrap()
}

#[test]
fn velocity_acceleration_and_body_rates_are_the_derivatives_of_the_trajectory() {
    let tf = testfield();
    let cfg = campaign("");
    let m = motion(&cfg, &tf);
    let h = 2e-4;
    let (mut n, mut bad_acc, mut bad_w) = (0, 0, 0);
    let mut t = 21.0;
    while t < m.t_end - 20.0 {
        let (a, b, c) = (m.at(t - h), m.at(t), m.at(t + h));
        let fd_v = (c.pos - a.pos) / (2.0 * h);
        assert!(
            (fd_v - b.vel).norm() < 2e-3,
            "velocity at {t}: {} vs {}",
            fd_v,
            b.vel
        );
        let fd_a = (c.vel - a.vel) / (2.0 * h);
        if (fd_a - b.acc).norm() > 0.02 {
            bad_acc += 1;
        }
        // ω from q(t)* ∘ q(t+h) ≈ (1, ω h / 2)
        let dq = quat_mul(&quat_conj(&a.q), &c.q);
        let w = Vector3::new(dq[1], dq[2], dq[3]) * (2.0 / (2.0 * h)) * dq[0].signum();
        if (w - b.omega_body).norm() > 2e-3 {
            bad_w += 1;
        }
        n += 1;
        t += 0.0731;
    }
    // kinks of curvature (line → arc) and of the ramps make single samples jump
    assert!(
        bad_acc * 100 < n * 2,
        "acceleration: {bad_acc} of {n} samples off"
    );
    assert!(
        bad_w * 100 < n * 2,
        "body rates: {bad_w} of {n} samples off"
    );
    // exact body-rate integration reproduces the attitude over a whole lap
    let mut q = m.at(21.0).q;
    let dt = 1e-3;
    let mut t = 21.0;
    while t < 200.0 {
        let w = (m.at(t).omega_body + m.at(t + dt).omega_body) / 2.0;
        q = quat_mul(&q, &quat_from_rotvec(&(w * dt)));
        t += dt;
    }
    let err = (rot_matrix(&q) - rot_matrix(&m.at(t).q)).abs().max();
    assert!(
        err < 0.01,
        "attitude after integrating the body rates: {err}"
    );
}

#[test]
fn slope_speeds_follow_eq_5_44_and_5_46() {
    let tf = testfield();
    let cfg = campaign("");
    let m = motion(&cfg, &tf);
    let c = cfg.vehicle.c_mps();
    assert!((c + 1.097).abs() < 0.001, "c = m g0 c_v = {c}");
    let mu = cfg.vehicle.alpha_max_deg.to_radians().tan();
    let (mut up, mut down) = (0, 0);
    let mut t = 20.0;
    while t < m.t_end {
        let k = m.at(t);
        let tangent = k.vel / k.speed.max(1e-9);
        let a_along = k.acc.dot(&tangent);
        let (k2, k3) = (m.at(t - 1.0), m.at(t + 1.0));
        if k.pitch < -0.2 && (k2.pitch - k.pitch).abs() < 1e-9 && (k3.pitch - k.pitch).abs() < 1e-9
        {
            // (5.46): |v| = |v|max + c·sin(−pitch), once the controller has settled
            assert!(
                (k.speed - (cfg.motion.speed_mps + c * (-k.pitch).sin())).abs() < 0.01,
                "uphill at {t}: {}",
                k.speed
            );
            up += 1;
        }
        if k.pitch > cfg.vehicle.alpha_max_deg.to_radians() + 0.01
            && (k2.pitch - k.pitch).abs() < 1e-9
        {
            // (5.44): d|v|/dt = g0 (sin pitch − μ cos pitch)
            let want = G0 * (k.pitch.sin() - mu * k.pitch.cos());
            assert!(
                (a_along - want).abs() < 1e-3,
                "downhill at {t}: {a_along} vs {want}"
            );
            down += 1;
        }
        t += 0.05;
    }
    assert!(up > 50 && down > 20, "up {up} down {down}");
}

#[test]
fn plain_strapdown_of_the_raw_imu_drifts_metres_within_seconds() {
    let tf = testfield();
    let cfg = campaign("");
    let camp = nlos_sim::simulate(&cfg, &tf, 7, &mut |_, _| {}).unwrap();
    let m = nlos_sim::sensors::motion_of(&cfg, &tf).unwrap();
    let imu = &camp.imu_mobile;
    let clock = cfg.clocks.imu_mobile;
    let tr: Vec<f64> = imu.t.iter().map(|&t| clock.to_ref(t)).collect();
    // start from the true state 5 s after the start of motion, integrate 10 s
    let i0 = tr.partition_point(|&t| t < 25.0);
    let k0 = m.at(tr[i0]);
    let (mut p, mut v, mut q) = (k0.pos, k0.vel, k0.q);
    let mut i = i0;
    let mut errs = Vec::new();
    for horizon in [10.0, 20.0] {
        while tr[i] < tr[i0] + horizon {
            let dt = tr[i + 1] - tr[i];
            let f = Vector3::new(imu.acc[0][i], imu.acc[1][i], imu.acc[2][i]);
            let w = Vector3::new(imu.gyr[0][i], imu.gyr[1][i], imu.gyr[2][i]);
            let a = rot_matrix(&q) * f - Vector3::new(0.0, 0.0, G0);
            p += v * dt + a * (0.5 * dt * dt);
            v += a * dt;
            q = quat_mul(&q, &quat_from_rotvec(&(w * dt)));
            i += 1;
        }
        errs.push((p - m.at(tr[i]).pos).norm());
    }
    eprintln!("plain strapdown from the true state at t = 25 s (route 1, seed 7): error {:.2} m after 10 s, {:.2} m after 20 s", errs[0], errs[1]);
    // metres within seconds, growing faster than linearly (measured 0.61 m and 8.2 m; 3.5 and
    // 15.0 m while the simulated vibration rates still integrated to an attitude drift that the
    // magnetometer and the accelerometers did not share)
    assert!(
        errs[0] > 0.3 && errs[1] > 3.0 && errs[1] > 4.0 * errs[0],
        "strapdown errors {errs:?}"
    );
    // and integrating the truth's own specific force does not drift: the error is the noise
    let k_rest = m.at(5.0);
    let f_rest = rot_matrix(&k_rest.q).transpose() * (k_rest.acc + Vector3::new(0.0, 0.0, G0));
    assert!((f_rest - Vector3::new(0.0, 0.0, G0)).norm() < 1e-12);
}

#[test]
fn the_default_routes_have_continuous_position_and_heading() {
    let tf = testfield();
    for (route, reverse) in [
        ("1", false),
        ("1", true),
        ("2", false),
        ("2", true),
        ("3", false),
        ("3", true),
    ] {
        let cfg: CampaignConfig = toml::from_str(&format!(
            "name = \"x\"\nroute = \"{route}\"\nreverse = {reverse}\n"
        ))
        .unwrap();
        let m = motion(&cfg, &tf);
        let segs = &m.path().segments;
        for w in 0..segs.len() - 1 {
            let (pa, ha, _) = segs[w].at(segs[w].len());
            let (pb, hb, _) = segs[w + 1].at(0.0);
            let gap = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt();
            let kink = nlos_core::rotation::wrap_pi(ha - hb).abs();
            assert!(
                gap < 1e-9 && kink < 1e-9,
                "route {route} reverse {reverse}: segment {w}: gap {gap} kink {kink} at {pa:?}"
            );
        }
    }
}

#[test]
fn streams_made_a_part_at_a_time_are_the_whole_streams_bit_for_bit() {
    let tf = testfield();
    let cfg = campaign("");
    let whole = nlos_sim::simulate(&cfg, &tf, 5, &mut |_, _| {}).unwrap();
    let plan = nlos_sim::sensors::plan(&cfg, &tf).unwrap();
    let env = nlos_sim::imu::Environment::new(&cfg, &tf, 5, plan.motion.t_end);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let same = |a: &nlos_sim::sensors::ImuStream, b: &nlos_sim::sensors::ImuStream| {
        assert_eq!(bits(&a.t), bits(&b.t));
        for i in 0..3 {
            assert_eq!(bits(&a.acc[i]), bits(&b.acc[i]), "acc {i}");
            assert_eq!(bits(&a.gyr[i]), bits(&b.gyr[i]), "gyr {i}");
            assert_eq!(bits(&a.mag[i]), bits(&b.mag[i]), "mag {i}");
        }
        assert_eq!(bits(&a.pressure), bits(&b.pressure));
        assert_eq!(bits(&a.temperature), bits(&b.temperature));
    };
    for size in [1, 777, 262_144] {
        let mut m = nlos_sim::imu::MobileImu::new(&cfg, &plan.motion, &env, 5);
        let mut r =
            nlos_sim::imu::ReferenceImu::new(&cfg, &tf, &env, 5, plan.motion.t_end).unwrap();
        let (mut mp, mut rp) = (
            nlos_sim::sensors::ImuStream::default(),
            nlos_sim::sensors::ImuStream::default(),
        );
        while m.done() < m.len() {
            mp.append(m.next_part(size));
        }
        for _ in 0..r.len().div_ceil(size) {
            rp.append(r.next_part(size));
        }
        assert!(mp.len() > 10_000 && rp.len() > 10_000);
        same(&mp, &whole.imu_mobile);
        same(&rp, &whole.imu_ref);
        let tr = nlos_sim::sensors::Truth::new(&cfg, &plan.motion);
        let parts: Vec<_> = (0..tr.len())
            .step_by(size)
            .flat_map(|a| tr.part(a..(a + size).min(tr.len())))
            .collect();
        assert_eq!(parts, whole.truth);
    }
}
