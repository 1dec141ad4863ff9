//! `simulate`: the contract files, physical sanity, geometry of the UWB readings, camera frames,
//! clocks, reproducibility and bad input (issue "Workspace, campaign files and `simulate`").

use crate::util::*;
use nalgebra::{Vector3, Vector4};
use nlos_core::rotation::rot_matrix;
use nlos_core::testfield::TestField;
use nlos_io::Table;
use std::path::Path;

fn read(dir: &Path, rel: &str) -> Table {
    Table::read(&dir.join(rel)).unwrap_or_else(|e| panic!("{e}"))
}

fn testfield() -> TestField {
    nlos_io::config::load_toml(&config("testfield.toml")).unwrap()
}

struct Clock {
    offset: f64,
    drift: f64,
}

fn clocks(dir: &Path) -> std::collections::HashMap<String, Clock> {
    let t = read(dir, "truth/clocks.csv");
    let names = t.strs("clock").unwrap();
    let off = t.f64s("offset_s").unwrap();
    let dr = t.f64s("drift_ppm").unwrap();
    names
        .into_iter()
        .zip(off.into_iter().zip(dr))
        .map(|(n, (o, d))| {
            (
                n,
                Clock {
                    offset: o,
                    drift: d,
                },
            )
        })
        .collect()
}

impl Clock {
    fn to_ref(&self, t: f64) -> f64 {
        self.offset + (1.0 + self.drift * 1e-6) * t
    }
}

#[test]
fn writes_every_contract_file_for_the_six_default_campaigns() {
    let d = tempfile::tempdir().unwrap();
    let cols: &[(&str, &[&str])] = &[
        (
            "raw/imu_mobile.parquet",
            &[
                "t",
                "acc_x",
                "acc_y",
                "acc_z",
                "gyr_x",
                "gyr_y",
                "gyr_z",
                "mag_x",
                "mag_y",
                "mag_z",
                "pressure",
                "temperature",
            ],
        ),
        (
            "raw/imu_ref.parquet",
            &["t", "mag_x", "mag_y", "mag_z", "pressure", "temperature"],
        ),
        (
            "raw/uwb.csv",
            &[
                "slot",
                "tag",
                "sensor",
                "azimuth",
                "elevation",
                "tdoa_ref",
                "tdoa",
            ],
        ),
        ("raw/camera_events.csv", &["frame", "t", "kind", "value"]),
        (
            "truth/trajectory.parquet",
            &["t", "x", "y", "z", "vx", "vy", "vz", "q0", "q1", "q2", "q3"],
        ),
        ("truth/clocks.csv", &["clock", "offset_s", "drift_ppm"]),
        ("truth/milps.parquet", &["t", "coil", "bx", "by", "bz"]),
    ];
    for name in ["t1", "t2", "t1r", "t2r", "t3", "t3r"] {
        let dir = simulate(d.path(), name);
        assert!(dir.join("campaign.toml").exists());
        for (rel, want) in cols {
            let t = read(&dir, rel);
            assert_eq!(&t.names, want, "{name}/{rel}");
            assert!(t.nrows() > 0, "{name}/{rel} is empty");
        }
        // the written campaign.toml stands alone and reproduces the campaign
        let again = d.path().join(format!("{name}-again"));
        run_ok(
            "simulate",
            &[
                "--config",
                dir.join("campaign.toml").to_str().unwrap(),
                "--out",
                again.to_str().unwrap(),
                "-q",
            ],
        );
        let a = read(&dir, "raw/imu_mobile.parquet").f64s("gyr_z").unwrap();
        let b = read(&again, "raw/imu_mobile.parquet")
            .f64s("gyr_z")
            .unwrap();
        assert_eq!(a, b, "{name}: campaign.toml does not reproduce the run");
        // four tags on route 3, one elsewhere
        let tags: std::collections::BTreeSet<String> = read(&dir, "raw/uwb.csv")
            .strs("tag")
            .unwrap()
            .into_iter()
            .collect();
        assert_eq!(
            tags.len(),
            if name.starts_with("t3") { 4 } else { 1 },
            "{name}: {tags:?}"
        );
    }
}

#[test]
fn the_path_stays_in_the_corridors_and_crosses_the_points_in_route_order() {
    let tf = testfield();
    let d = tempfile::tempdir().unwrap();
    for name in ["t1", "t2", "t1r", "t2r", "t3", "t3r"] {
        let dir = simulate(d.path(), name);
        let tr = read(&dir, "truth/trajectory.parquet");
        let (x, y) = (tr.f64s("x").unwrap(), tr.f64s("y").unwrap());
        for i in (0..x.len()).step_by(5) {
            assert!(
                tf.floor_plan.walkable([x[i], y[i]]),
                "{name}: leaves the corridors at ({}, {})",
                x[i],
                y[i]
            );
        }
        let cfg: nlos_core::campaign::CampaignConfig =
            nlos_io::config::load_toml(&dir.join("campaign.toml")).unwrap();
        let mut lap = tf.route(&cfg.route).unwrap().lap_points.clone();
        if cfg.reverse {
            lap.reverse();
        }
        let mut want = vec![lap[0].clone()];
        for _ in 0..cfg.laps {
            want.extend(lap[1..].iter().cloned());
        }
        let got = read(&dir, "truth/crossings.csv").strs("point").unwrap();
        assert_eq!(got, want, "{name}");
        let t = read(&dir, "truth/crossings.csv").f64s("t").unwrap();
        assert!(
            t.windows(2).all(|w| w[1] > w[0]),
            "{name}: crossings not in time order"
        );
    }
}

/// `motion.start_offset_m` and `start_yaw_deg` (drawn by `--vary`, ±0.1 m and ±10°): the platform
/// stands off the start point, turned, and still crosses every point of the route.
#[test]
fn a_platform_placed_off_the_start_point_starts_there_and_drives_the_route() {
    let d = tempfile::tempdir().unwrap();
    let plain = simulate(d.path(), "t3");
    let placed = variant(
        d.path(),
        "t3",
        "placed",
        "[motion]\nstart_offset_m = [0.08, -0.06]\nstart_yaw_deg = 9.0\n",
    );
    let first = |dir: &Path| {
        let tr = read(dir, "truth/trajectory.parquet");
        let f = |c: &str| tr.f64s(c).unwrap()[0];
        let q = Vector4::new(f("q0"), f("q1"), f("q2"), f("q3"));
        ([f("x"), f("y")], nlos_core::rotation::yaw_of(&q))
    };
    let ((p0, y0), (p1, y1)) = (first(&plain), first(&placed));
    let dyaw = nlos_core::rotation::wrap_pi(y1 - y0).to_degrees();
    assert!((dyaw - 9.0).abs() < 0.05, "start yaw {dyaw}°");
    // the IMU's lever arm turns with the 9°: within 2 cm of the offset
    let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
    assert!(
        (dx - 0.08).hypot(dy + 0.06) < 0.02,
        "start moved by ({dx:.3}, {dy:.3})"
    );
    let points = |dir: &Path| read(dir, "truth/crossings.csv").strs("point").unwrap();
    assert_eq!(points(&placed), points(&plain));
}

#[test]
fn imu_at_rest_reads_plus_g_on_z_with_the_configured_noise() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let imu = read(&dir, "raw/imu_mobile.parquet");
    let c = clocks(&dir);
    let t: Vec<f64> = imu
        .f64s("t")
        .unwrap()
        .iter()
        .map(|&t| c["imu_mobile"].to_ref(t))
        .collect();
    // the platform rests for the first 20 s (motion.rest_before_s)
    let rest: Vec<usize> = (0..t.len())
        .filter(|&i| t[i] > 0.5 && t[i] < 19.5)
        .collect();
    assert!(rest.len() > 3500);
    let stats = |col: &str| {
        let v = imu.f64s(col).unwrap();
        let x: Vec<f64> = rest.iter().map(|&i| v[i]).collect();
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let s = (x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
        (m, s)
    };
    let (mz, sz) = stats("acc_z");
    // +g0 up to the turn-on bias (1σ 0.005 m/s²) and the bias instability (1e-3)
    assert!((mz - 9.81).abs() < 0.03, "acc_z mean {mz}");
    // Table 3.2: 0.015 m/s² rms; a sample of 3700 estimates σ to ±1.2 %
    assert!((sz - 0.015).abs() < 0.0015, "acc_z sd {sz}");
    for col in ["acc_x", "acc_y"] {
        let (m, s) = stats(col);
        assert!(
            m.abs() < 0.03 && (s - 0.015).abs() < 0.0015,
            "{col}: {m} {s}"
        );
    }
    // the turn-on bias (1σ 0.005 °/s) and instability around the unit's fixed bias
    let fixed = nlos_core::campaign::Imu::default().gyr_bias_fixed_dps;
    for (i, col) in ["gyr_x", "gyr_y", "gyr_z"].into_iter().enumerate() {
        let (m, s) = stats(col);
        let sd = 0.16f64.to_radians();
        assert!(
            (m - fixed[i].to_radians()).abs() < 0.03f64.to_radians() && (s - sd).abs() < 0.1 * sd,
            "{col}: {m} {s} (fixed bias {} °/s)",
            fixed[i]
        );
    }
}

/// Reference time of a UWB slot.
fn slot_time(c: &Clock, slot: i64) -> f64 {
    c.to_ref(slot as f64 * 0.027)
}

#[test]
fn uwb_never_reports_a_sensor_outside_its_view_or_behind_a_wall() {
    let tf = testfield();
    let d = tempfile::tempdir().unwrap();
    for name in ["t1", "t2r", "t3"] {
        let dir = simulate(d.path(), name);
        let c = clocks(&dir);
        let tr = read(&dir, "truth/trajectory.parquet");
        let tt = tr.f64s("t").unwrap();
        let cols: Vec<Vec<f64>> = ["x", "y", "z", "q0", "q1", "q2", "q3"]
            .iter()
            .map(|n| tr.f64s(n).unwrap())
            .collect();
        let cfg: nlos_core::campaign::CampaignConfig =
            nlos_io::config::load_toml(&dir.join("campaign.toml")).unwrap();
        let uwb = read(&dir, "raw/uwb.csv");
        let slots = uwb.i64s("slot").unwrap();
        let tags = uwb.strs("tag").unwrap();
        let sensors = uwb.strs("sensor").unwrap();
        let mut blocked_epochs = 0;
        for i in 0..slots.len() {
            let t = slot_time(&c["uwb"], slots[i]);
            let g = |k: usize| interp(&tt, &cols[k], t);
            let q = Vector4::new(g(3), g(4), g(5), g(6));
            let lever = cfg
                .platform
                .tags
                .iter()
                .find(|x| x.id == tags[i])
                .unwrap()
                .lever_m;
            let p = Vector3::new(g(0), g(1), g(2)) + rot_matrix(&q) * Vector3::from(lever);
            let s = tf.uwb_sensors.iter().find(|s| s.id == sensors[i]).unwrap();
            let az = nlos_core::obs::aoa_azimuth(&p, &s.pos(), s.yaw());
            let el = nlos_core::obs::aoa_elevation(&p, &s.pos(), s.pitch());
            // interpolating the truth at 200 Hz moves p by < 1 mm: allow 0.05° at the edge of the view
            let slack = 0.05f64.to_radians();
            assert!(
                az.abs() <= 30f64.to_radians() + slack && el.abs() <= 45f64.to_radians() + slack,
                "{name} row {i}: {} outside the view ({az}, {el})",
                s.id
            );
            assert!(
                tf.floor_plan.line_of_sight(&p, &s.pos()),
                "{name} row {i}: {} behind a wall",
                s.id
            );
        }
        // the corridors really block: some 1 Hz epochs of the first tag have no reading at all
        let seen: std::collections::BTreeSet<i64> = slots
            .iter()
            .zip(&tags)
            .filter(|(_, t)| *t == "t1")
            .map(|(s, _)| *s)
            .collect();
        let first = *seen.iter().next().unwrap();
        let last = *seen.iter().last().unwrap();
        for k in 0..=((last - first) / 37) {
            if !seen.contains(&(first + 37 * k)) {
                blocked_epochs += 1;
            }
        }
        let total = (last - first) / 37 + 1;
        // route 3 stays in corridors that some sensor always sees; routes 1 and 2 enter the stubs
        if name == "t3" {
            continue;
        }
        assert!(
            blocked_epochs as f64 > 0.1 * total as f64,
            "{name}: only {blocked_epochs} of {total} epochs without UWB"
        );
    }
}

#[test]
fn camera_events_fall_on_frame_times_and_screen_readings_map_back_through_the_clocks() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t2");
    let cam = read(&dir, "raw/camera_events.csv");
    let frames = cam.i64s("frame").unwrap();
    let t = cam.f64s("t").unwrap();
    let kinds = cam.strs("kind").unwrap();
    let values = cam.opt_strs("value").unwrap();
    let c = clocks(&dir);
    let mut n_screen = 0;
    for i in 0..frames.len() {
        assert!(
            (t[i] - frames[i] as f64 / 30.0).abs() < 1e-12,
            "row {i}: {} is not frame {}",
            t[i],
            frames[i]
        );
        if kinds[i] == "uwb_screen" {
            // the slot shown is the one running at the frame time
            let slot: i64 = values[i].as_ref().unwrap().parse().unwrap();
            let t0 = slot_time(&c["uwb"], slot);
            let t1 = slot_time(&c["uwb"], slot + 1);
            assert!(
                t0 <= t[i] + 1e-9 && t[i] < t1 + 1e-9,
                "row {i}: slot {slot} spans [{t0}, {t1}), frame at {}",
                t[i]
            );
            n_screen += 1;
        }
    }
    assert_eq!(n_screen, 6 * 15, "six readings of 15 frames");
    // route 2 stops after lap 1: two starts, two stops
    assert_eq!(kinds.iter().filter(|k| *k == "motion_start").count(), 2);
    assert_eq!(kinds.iter().filter(|k| *k == "motion_stop").count(), 2);
    // every crossing is within half a frame of the true crossing, at the surveyed point
    let cross = read(&dir, "truth/crossings.csv");
    let ct = cross.f64s("t").unwrap();
    let cp: Vec<String> = cross.strs("point").unwrap();
    let cam_cp: Vec<(f64, String)> = (0..frames.len())
        .filter(|&i| kinds[i] == "control_point")
        .map(|i| (t[i], values[i].clone().unwrap()))
        .collect();
    assert_eq!(cam_cp.len(), ct.len());
    let tf = testfield();
    let tr = read(&dir, "truth/trajectory.parquet");
    let tt = tr.f64s("t").unwrap();
    let (x, y) = (tr.f64s("x").unwrap(), tr.f64s("y").unwrap());
    for (k, (tc, id)) in cam_cp.iter().enumerate() {
        assert_eq!(id, &cp[k]);
        assert!((tc - ct[k]).abs() <= 0.5 / 30.0 + 1e-9);
        let p = tf.point(id, false).unwrap();
        let (px, py) = (interp(&tt, &x, ct[k]), interp(&tt, &y, ct[k]));
        assert!(
            ((px - p.x).powi(2) + (py - p.y).powi(2)).sqrt() < 0.005,
            "{id}: truth passes at ({px}, {py})"
        );
    }
}

#[test]
fn sensor_clocks_map_onto_the_recording_and_disagree() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let c = clocks(&dir);
    let dur = *read(&dir, "truth/trajectory.parquet")
        .f64s("t")
        .unwrap()
        .last()
        .unwrap();
    for (name, file) in [
        ("imu_mobile", "raw/imu_mobile.parquet"),
        ("imu_ref", "raw/imu_ref.parquet"),
    ] {
        let t = read(&dir, file).f64s("t").unwrap();
        let r: Vec<f64> = t.iter().map(|&x| c[name].to_ref(x)).collect();
        assert!(
            r[0] >= 0.0 && r[0] < 0.005 * 1.001,
            "{name} starts at {}",
            r[0]
        );
        // the truth's last sample lies on the 200 Hz grid of the reference clock, within one step of the end
        assert!(
            *r.last().unwrap() <= dur + 0.005 && *r.last().unwrap() > dur - 0.005 * 1.001,
            "{name} ends at {}",
            r.last().unwrap()
        );
        let step = (1.0 + c[name].drift * 1e-6) / 200.0;
        for w in r.windows(2) {
            assert!(
                (w[1] - w[0] - step).abs() < 1e-9,
                "{name}: sample spacing {}",
                w[1] - w[0]
            );
        }
    }
    // the clocks really disagree with the camera and with each other
    assert!(
        c["imu_mobile"].offset != c["imu_ref"].offset
            && c["imu_mobile"].drift != 0.0
            && c["uwb"].drift != 0.0
    );
    assert_eq!((c["camera"].offset, c["camera"].drift), (0.0, 0.0));
}

#[test]
fn reference_imu_sees_the_coil_square_wave_of_eq_3_3_to_3_5() {
    let tf = testfield();
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let c = clocks(&dir);
    let imu = read(&dir, "raw/imu_ref.parquet");
    let t: Vec<f64> = imu
        .f64s("t")
        .unwrap()
        .iter()
        .map(|&x| c["imu_ref"].to_ref(x))
        .collect();
    let mag: Vec<Vec<f64>> = ["mag_x", "mag_y", "mag_z"]
        .iter()
        .map(|n| imu.f64s(n).unwrap())
        .collect();
    let p14 = tf.reference_position().unwrap();
    // schedule defaults: first slot at 1.0 s, 0.5 s halves, s1 s2 s3, first half positive
    for (k, coil) in ["s1", "s2", "s3"]
        .iter()
        .enumerate()
        .cycle()
        .take(30)
        .enumerate()
        .map(|(i, (_, c))| (i, c))
    {
        let start = 1.0 + k as f64;
        let mean = |a: f64, b: f64, ax: usize| {
            let v: Vec<f64> = (0..t.len())
                .filter(|&i| t[i] > a && t[i] < b)
                .map(|i| mag[ax][i])
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let coil = tf.coils.iter().find(|c| &c.id == coil).unwrap();
        let truth = nlos_core::coil::coil_field(&p14, &coil.pos(), coil.kappa());
        for ax in 0..3 {
            // guard 50 ms after each flip (coil L/R rise), 95 samples per half
            let b =
                (mean(start + 0.05, start + 0.5, ax) - mean(start + 0.55, start + 1.0, ax)) / 2.0;
            // noise 0.45 mGs / sqrt(90) per half, /2 after differencing, plus mains leakage: < 0.15 mGs
            assert!(
                (b - truth[ax]).abs() < 0.15,
                "cycle {k} {} axis {ax}: {b} vs {}",
                coil.id,
                truth[ax]
            );
        }
    }
}

#[test]
fn the_same_seed_gives_identical_files_and_another_seed_other_noise() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config("campaigns/t3.toml");
    let out = |n: &str| d.path().join(n);
    run_ok(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out("a").to_str().unwrap(),
            "-q",
        ],
    );
    run_ok(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out("b").to_str().unwrap(),
            "-q",
        ],
    );
    run_ok(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out("c").to_str().unwrap(),
            "--seed",
            "99",
            "-q",
        ],
    );
    for rel in [
        "raw/imu_mobile.parquet",
        "raw/imu_ref.parquet",
        "raw/uwb.csv",
        "raw/camera_events.csv",
        "truth/trajectory.parquet",
        "truth/clocks.csv",
        "truth/milps.parquet",
        "truth/crossings.csv",
    ] {
        let a = std::fs::read(out("a").join(rel)).unwrap();
        let b = std::fs::read(out("b").join(rel)).unwrap();
        assert!(a == b, "{rel} differs between two runs with the same seed");
    }
    let a = read(&out("a"), "raw/imu_mobile.parquet")
        .f64s("acc_x")
        .unwrap();
    let c = read(&out("c"), "raw/imu_mobile.parquet")
        .f64s("acc_x")
        .unwrap();
    assert_ne!(a, c);
    // the truth does not depend on the noise seed
    let ta = read(&out("a"), "truth/trajectory.parquet")
        .f64s("x")
        .unwrap();
    let tc = read(&out("c"), "truth/trajectory.parquet")
        .f64s("x")
        .unwrap();
    assert_eq!(ta, tc);
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_input_gets_a_one_line_error_and_no_output_folder() {
    let d = tempfile::tempdir().unwrap();
    let tf = config("testfield.toml");
    let tfs = tf.to_str().unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        ("unknown_key", format!("name = \"x\"\ntestfield_file = \"{tfs}\"\nroute = \"1\"\nspeeed = 3\n"), "speeed"),
        ("unknown_nested_key", format!("name = \"x\"\ntestfield_file = \"{tfs}\"\nroute = \"1\"\n[imu]\nrate = 200\n"), "rate"),
        ("negative_rate", format!("name = \"x\"\ntestfield_file = \"{tfs}\"\nroute = \"1\"\n[imu]\nrate_hz = -200\n"), "imu.rate_hz"),
        ("missing_testfield", "name = \"x\"\ntestfield_file = \"nope.toml\"\nroute = \"1\"\n".to_string(), "nope.toml"),
        ("unknown_route", format!("name = \"x\"\ntestfield_file = \"{tfs}\"\nroute = \"9\"\n"), "route"),
        ("unknown_coil", format!("name = \"x\"\ntestfield_file = \"{tfs}\"\nroute = \"1\"\n[milps]\ncoil_order = [\"s1\", \"s7\"]\n"), "s7"),
        ("scale_error", format!("name = \"x\"\ntestfield_file = \"{tfs}\"\nroute = \"1\"\n[imu]\ngyr_scale_error = [0.0, 0.0, 0.7]\n"), "imu.gyr_scale_error"),
    ];
    for (name, text, needle) in &cases {
        let cfg = write(d.path(), &format!("{name}.toml"), text);
        let out = d.path().join(format!("out-{name}"));
        let err = run_err(
            "simulate",
            &[
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(err.contains(needle), "{name}: {err}");
        assert!(
            err.contains(&format!("{name}.toml")) || err.contains("nope.toml"),
            "{name}: error must name the file: {err}"
        );
        assert!(!out.exists(), "{name}: partial output folder left behind");
    }
    // an unknown control point in a route of the test field
    let text = std::fs::read_to_string(&tf)
        .unwrap()
        .replace("\"p6\", \"p7\"", "\"p6\", \"p99\"");
    let bad_tf = write(d.path(), "bad_testfield.toml", &text);
    let cfg = write(
        d.path(),
        "cp.toml",
        &format!(
            "name = \"x\"\ntestfield_file = \"{}\"\nroute = \"1\"\n",
            bad_tf.display()
        ),
    );
    let out = d.path().join("out-cp");
    let err = run_err(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(err.contains("p99") && err.contains("cp.toml"), "{err}");
    assert!(!out.exists());
    // a missing config file
    let err = run_err(
        "simulate",
        &[
            "--config",
            d.path().join("absent.toml").to_str().unwrap(),
            "--out",
            d.path().join("o").to_str().unwrap(),
        ],
    );
    assert!(err.contains("absent.toml"), "{err}");
    assert!(!d.path().join("o").exists());
    // an existing folder is not replaced without --force
    let ok = simulate(d.path(), "t1");
    let err = run_err(
        "simulate",
        &[
            "--config",
            config("campaigns/t1.toml").to_str().unwrap(),
            "--out",
            ok.to_str().unwrap(),
        ],
    );
    assert!(err.contains("--force"), "{err}");
    // no temporary leftovers anywhere
    for e in std::fs::read_dir(d.path()).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.starts_with('.'), "leftover {n}");
    }
}

#[test]
fn help_shows_a_worked_example() {
    let o = run_ok("simulate", &["--help"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("Example:")
            && s.contains("simulate --config configs/campaigns/t1.toml --out out/t1")
    );
}

#[test]
fn every_campaign_parameter_is_documented() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t3");
    let text = std::fs::read_to_string(dir.join("campaign.toml")).unwrap();
    let v: toml::Table = toml::from_str(&text).unwrap();
    let doc = std::fs::read_to_string(repo().join("docs/campaign-config.md")).unwrap();
    let mut missing = Vec::new();
    for (k, val) in &v {
        if k == "testfield" {
            continue;
        }
        let mut check = |key: &str| {
            if !doc.contains(&format!("`{key}`")) && !doc.contains(&format!("`[{key}]`")) {
                missing.push(key.to_string());
            }
        };
        check(k);
        if let toml::Value::Table(t) = val {
            for kk in t.keys() {
                check(kk);
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/campaign-config.md lacks {missing:?}"
    );
}

#[test]
fn simulate_names_a_campaign_by_name_and_refuses_an_empty_name() {
    let d = tempfile::tempdir().unwrap();
    let cfg = config("campaigns/t1.toml");
    let out = d.path().join("renamed");
    let (c, o) = (cfg.to_str().unwrap(), out.to_str().unwrap());
    let err = run_err("simulate", &["--config", c, "--out", o, "-q", "--name", ""]);
    assert!(err.contains("--name"), "{err}");
    assert!(!out.exists(), "nothing written for a refused name");
    run_ok(
        "simulate",
        &["--config", c, "--out", o, "-q", "--name", "hall-1"],
    );
    let toml = std::fs::read_to_string(out.join("campaign.toml")).unwrap();
    assert!(toml.lines().any(|l| l == "name = \"hall-1\""), "{toml}");
}
