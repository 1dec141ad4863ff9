//! `fuse`: dead reckoning on simulated campaigns (accuracy against the seed's DR, strapdown as
//! the baseline, barometric height, NEES), and bad IMU input.

use crate::util::*;
use nlos_io::{Column, Table};
use std::path::{Path, PathBuf};

fn summary(dir: &Path) -> Vec<(String, f64, f64, f64)> {
    let s = Table::read(&dir.join("eval/summary.csv")).unwrap();
    let (m, xy, z, nees) = (
        s.strs("method").unwrap(),
        s.f64s("mqa_xy_m").unwrap(),
        s.f64s("mqa_z_m").unwrap(),
        s.opt_f64s("nees_xy").unwrap(),
    );
    (0..m.len())
        .map(|i| (m[i].clone(), xy[i], z[i], nees[i].unwrap_or(f64::NAN)))
        .collect()
}

/// `evaluate` one track of campaign `c` into `out`; its summary row.
fn evaluate_track(c: &str, track: &Path, out: &Path) -> Table {
    run_ok(
        "evaluate",
        &[
            c,
            "-q",
            "--plots",
            "png",
            "--track",
            track.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    Table::read(&out.join("summary.csv")).unwrap()
}

#[test]
fn dead_reckoning_is_metre_class_and_strapdown_far_worse() {
    let d = tempfile::tempdir().unwrap();
    // seed Table 7.6–7.9 DR xy: t1 1.38 m, t2r 1.20 m
    for (name, seed_xy) in [("t1", 1.38), ("t2r", 1.20)] {
        let dir = simulate(d.path(), name);
        let c = dir.to_str().unwrap();
        run_ok("sync", &[c, "-q"]);
        let sig = dir.join("fuse/dr-signals.parquet");
        let plot = dir.join("fuse/dr.png");
        run_ok(
            "fuse",
            &[
                c,
                "--method",
                "dr",
                "-q",
                "--signals",
                sig.to_str().unwrap(),
                "--plot",
                plot.to_str().unwrap(),
            ],
        );
        run_ok("fuse", &[c, "--method", "dr", "--baro", "-q"]);
        run_ok("fuse", &[c, "--method", "strapdown", "-q"]);
        std::fs::remove_file(&sig).unwrap();
        run_ok("evaluate", &[c, "-q", "--plots", "png"]);
        let s = summary(&dir);
        let get = |m: &str| s.iter().find(|r| r.0 == m).unwrap().clone();
        let (dr, baro, sd) = (get("dr"), get("dr+baro"), get("strapdown"));
        eprintln!("{name}: dr {dr:?} dr+baro {baro:?} strapdown {sd:?}");
        // within the seed's DR band (Tables 7.6–7.9: 1.2–5.5 m); since the curve and ramp-foot
        // rules (docs/fuse.md, "Slow platforms") t1 and t2r lie at 2.0× and 2.3× the seed's own
        eprintln!(
            "{name}: DR xy {:.2} m, {:.2}× the seed's {seed_xy} m",
            dr.1,
            dr.1 / seed_xy
        );
        assert!(
            dr.1 <= 5.5 && dr.1 > 0.05,
            "{name}: DR xy MQA {} m vs the seed's {seed_xy} m",
            dr.1
        );
        assert!(sd.1 > 50.0 * dr.1, "{name}: strapdown {} m", sd.1);
        // the barometer fixes the height only (5.50)
        assert!(baro.2 < 0.2, "{name}: z with barometer {} m", baro.2);
        assert!((baro.1 - dr.1).abs() < 1e-9);
        assert!(dr.3.is_finite() && dr.3 > 0.0, "NEES {}", dr.3);
        // contract columns and a growing, positive σ
        let t = Table::read(&dir.join("fuse/dr.parquet")).unwrap();
        for c in [
            "t", "x", "y", "z", "vx", "vy", "vz", "q0", "q1", "q2", "q3", "sd_x", "sd_y", "sd_z",
            "yaw",
        ] {
            assert!(t.has(c), "{c}");
        }
        assert!(t
            .metadata
            .iter()
            .any(|(k, v)| k == "nlos.method" && v == "dr"));
        let sx = t.f64s("sd_x").unwrap();
        assert!(sx.iter().all(|&v| v > 0.0) && sx[sx.len() - 1] > sx[0]);
        for f in ["dr-rates.png", "dr-acc.png", "dr-height.png"] {
            assert!(dir.join("fuse").join(f).exists(), "{f}");
        }
        if name == "t2r" {
            // dr.brake_after_roll: after each ramp the platform rolls down, the braking peak is
            // integrated back to the flat speed instead of the flat speed being set at once
            let cfg = d.path().join("brake.toml");
            std::fs::write(&cfg, "[dr]\nbrake_after_roll = true\n").unwrap();
            let out = d.path().join("brake.parquet");
            // both from the true start: the option's effect, not the heading search's
            let start = truth_start(&dir);
            let plain = d.path().join("plain.parquet");
            run_ok(
                "fuse",
                &[
                    c,
                    "--method",
                    "dr",
                    "-q",
                    "--start",
                    &start,
                    "--out",
                    plain.to_str().unwrap(),
                ],
            );
            let dr = (
                dr.0.clone(),
                evaluate_track(c, &plain, &d.path().join("ev-plain"))
                    .f64s("mqa_xy_m")
                    .unwrap()[0],
            );
            let o = [c, "--method", "dr", "-q", "--config", cfg.to_str().unwrap()];
            let mut args = o.to_vec();
            args.extend(["--out", out.to_str().unwrap(), "--start", &start]);
            run_ok("fuse", &args);
            let b = evaluate_track(c, &out, &d.path().join("ev-brake"))
                .f64s("mqa_xy_m")
                .unwrap()[0];
            eprintln!("t2r: DR xy {} m, with brake_after_roll {b} m", dr.1);
            assert!(b < 0.8 * dr.1, "brake_after_roll {b} m vs {} m", dr.1);
        }
    }
}

/// Copy the synced IMU with `edit` applied to its table, into `synced/imu_mobile.parquet`.
fn corrupt(dir: &Path, edit: impl Fn(&mut Table)) {
    let p = dir.join("synced/imu_mobile.parquet");
    let keep = dir.join("synced/imu_mobile.orig.parquet");
    if !keep.exists() {
        std::fs::copy(&p, &keep).unwrap();
    }
    let mut t = Table::read(&keep).unwrap();
    edit(&mut t);
    t.write(
        &p,
        &nlos_io::provenance::Provenance::now("test", "0", vec![]),
    )
    .unwrap();
}

fn set(t: &mut Table, col: &str, f: impl Fn(&mut Vec<f64>)) {
    let i = t.names.iter().position(|n| n == col).unwrap();
    let mut v = t.f64s(col).unwrap();
    f(&mut v);
    t.columns[i] = Column::F64(v);
}

fn drop_rows(t: &mut Table, a: usize, b: usize) {
    for i in 0..t.names.len() {
        if let Column::F64(v) = &mut t.columns[i] {
            v.drain(a..b);
        }
    }
}

#[test]
fn bad_imu_input_is_named_by_row_and_time() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let c = dir.to_str().unwrap();
    let e = run_err("fuse", &[c, "-q"]);
    assert!(e.contains("run `sync` first"), "{e}");
    run_ok("sync", &[c, "-q"]);
    let out = dir.join("fuse/dr.parquet");

    // a gap of 1 s: stop with its time
    corrupt(&dir, |t| drop_rows(t, 10_000, 10_200));
    let e = run_err("fuse", &[c, "-q"]);
    assert!(
        e.contains("a gap of 1.005 s") && e.contains("after t = 49.99"),
        "{e}"
    );
    assert!(!out.exists());
    // a gap of three samples: bridged and counted
    corrupt(&dir, |t| drop_rows(t, 10_000, 10_003));
    let o = run_ok("fuse", &[c]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("(1 gaps bridged)"));
    std::fs::remove_file(&out).unwrap();
    // duplicated time stamp
    corrupt(&dir, |t| set(t, "t", |v| v[500] = v[499]));
    let e = run_err("fuse", &[c, "-q"]);
    assert!(e.contains("row 501, column `t`"), "{e}");
    // NaN
    corrupt(&dir, |t| set(t, "gyr_z", |v| v[700] = f64::NAN));
    let e = run_err("fuse", &[c, "-q"]);
    assert!(e.contains("row 701, column `gyr_z`"), "{e}");
    // saturated accelerometer
    corrupt(&dir, |t| set(t, "acc_x", |v| v[900] = 98.1));
    let e = run_err("fuse", &[c, "-q"]);
    assert!(
        e.contains("row 901, column `acc_x`") && e.contains("saturated"),
        "{e}"
    );
    assert!(!out.exists());
    // --baro without the reference IMU
    corrupt(&dir, |_| {});
    std::fs::remove_file(dir.join("synced/imu_ref.parquet")).unwrap();
    let e = run_err("fuse", &[c, "--baro", "-q"]);
    assert!(e.contains("--baro needs the reference IMU"), "{e}");
    // a bad config key
    let cfg = d.path().join("bad.toml");
    std::fs::write(&cfg, "[dr]\nwindow = 50\n").unwrap();
    let e = run_err("fuse", &[c, "-q", "--config", cfg.to_str().unwrap()]);
    assert!(e.contains("dr.window") && e.contains("odd"), "{e}");
    std::fs::write(&cfg, "[dr]\nwindw = 51\n").unwrap();
    let e = run_err("fuse", &[c, "-q", "--config", cfg.to_str().unwrap()]);
    assert!(e.contains("windw"), "{e}");
    // the new σ and random walks: named when out of range
    for (text, key) in [
        (
            "[filter]\nsigma_gyro_z_bias_dps = 0.0\n",
            "filter.sigma_gyro_z_bias_dps",
        ),
        ("[obs]\nmilps_sigma_rel = -0.01\n", "obs.milps_sigma_rel"),
        (
            "[dr]\nlateral_random_walk_mps = -1.0\n",
            "dr.lateral_random_walk_mps",
        ),
        ("[dr]\nbrake_max_s = 0.0\n", "dr.brake_max_s"),
        ("[filter]\nfailure_prob = 1.0\n", "filter.failure_prob"),
        (
            "[filter]\nfailure_sigma_pos_m = -0.5\n",
            "filter.failure_sigma_pos_m",
        ),
    ] {
        std::fs::write(&cfg, text).unwrap();
        let e = run_err("fuse", &[c, "-q", "--config", cfg.to_str().unwrap()]);
        assert!(e.contains(key), "{key}: {e}");
    }
}

#[test]
fn every_fuse_parameter_is_documented_and_the_default_config_is_committed() {
    let o = run_ok("fuse", &["--print-config"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let v: toml::Table = toml::from_str(&text).unwrap();
    let doc = std::fs::read_to_string(repo().join("docs/fuse.md")).unwrap();
    let mut missing = Vec::new();
    fn walk(t: &toml::Table, doc: &str, missing: &mut Vec<String>) {
        for (k, val) in t {
            if !doc.contains(&format!("`{k}`")) && !doc.contains(&format!("`[{k}]`")) {
                missing.push(k.clone());
            }
            if let toml::Value::Table(tt) = val {
                walk(tt, doc, missing);
            }
        }
    }
    for (_, val) in &v {
        if let toml::Value::Table(t) = val {
            walk(t, &doc, &mut missing);
        }
    }
    assert!(missing.is_empty(), "docs/fuse.md lacks {missing:?}");
    let committed = std::fs::read_to_string(repo().join("configs/fuse.toml")).unwrap();
    let c: toml::Table = toml::from_str(&committed).unwrap();
    assert_eq!(c, v, "configs/fuse.toml differs from `fuse --print-config`");
    let h = run_ok("fuse", &["--help"]);
    assert!(String::from_utf8_lossy(&h.stdout).contains("fuse out/t1 --method dr"));
}

#[test]
fn kalman_fusion_halves_the_dr_error_on_t1_imu_uwb_beats_the_seed_and_survives_bad_observations() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced_milps(d.path(), "t1");
    let c = dir.to_str().unwrap();
    run_ok("fuse", &[c, "--method", "uwb", "--smooth", "-q"]);
    tracks_and_nodes_kept_on_disk_give_the_same_tracks(c, d.path());
    run_ok("fuse", &[c, "--method", "milps", "-q"]);
    run_ok("fuse", &[c, "--method", "dr", "-q"]);
    dead_reckoning_from_disk_is_the_dead_reckoning_in_memory(c, d.path());
    run_ok("evaluate", &[c, "-q", "--plots", "png"]);
    let s = summary(&dir);
    let get = |m: &str| s.iter().find(|r| r.0 == m).unwrap().clone();
    // seed Table 7.6: IMU/UWB 0.72 m, IMU/MILPS 0.62 m, DR 1.38 m (measured here: 0.22, 0.28,
    // 2.01 m); both filters also halve the DR error
    let (uwb, sm, milps, dr) = (get("uwb"), get("uwb+smooth"), get("milps"), get("dr"));
    eprintln!("t1: uwb {uwb:?} uwb+smooth {sm:?} milps {milps:?} dr {dr:?}");
    assert!(
        uwb.1 < 0.72 && milps.1 < 0.62,
        "uwb {} milps {}",
        uwb.1,
        milps.1
    );
    assert!(
        uwb.1 < 0.5 * dr.1 && milps.1 < 0.5 * dr.1,
        "uwb {} milps {} dr {}",
        uwb.1,
        milps.1,
        dr.1
    );
    assert!(sm.1 < uwb.1, "smoothed {} vs filtered {}", sm.1, uwb.1);
    let diag = Table::read(&dir.join("fuse/uwb-diag.csv")).unwrap();
    for col in [
        "t",
        "kind",
        "n_obs",
        "n_innov_rejected",
        "n_chi2_rejected",
        "nis",
        "dof",
        "obs_share",
    ] {
        assert!(diag.has(col), "{col}");
    }
    // the observations' share of Q_vv = H Q⁻ Hᵀ + Q_ll is in (0, 1] wherever an update was
    // used, and the UWB updates on t1 are mostly dominated by the prior (AoA σ of 0.8° is a
    // few cm at these ranges): measured 347 of 387 below 0.9
    let (nis, share) = (
        diag.f64s_with_nan("nis").unwrap(),
        diag.f64s_with_nan("obs_share").unwrap(),
    );
    let used: Vec<f64> = nis
        .iter()
        .zip(&share)
        .filter(|(n, _)| n.is_finite())
        .map(|(_, s)| *s)
        .collect();
    assert!(!used.is_empty());
    assert!(
        used.iter().all(|s| *s > 0.0 && *s <= 1.0 + 1e-12),
        "obs_share outside (0, 1]"
    );
    let prior_dominated = used.iter().filter(|s| **s < 0.9).count();
    assert!(
        2 * prior_dominated > used.len(),
        "{prior_dominated} of {} below 0.9",
        used.len()
    );

    // consistency of the defaults: t1's UWB and MILPS NIS per observation inside their 95 %
    // bands 1 ± 1.96·√(2/Σdof) (make demo: UWB 1.03 in 0.942–1.058, MILPS 0.98 in 0.926–1.074).
    // filter.failure_prob: the two-hypothesis update with the smaller random walks of
    // docs/fuse.md stays consistent too (make demo's t1: NIS 1.01, xy 0.19 m) and takes the
    // failure hypothesis where the prior fails
    let nis_of = |t: &Table| {
        let (n, k) = (t.f64s_with_nan("nis").unwrap(), t.i64s("dof").unwrap());
        let used = n.iter().zip(&k).filter(|(n, _)| n.is_finite());
        let (sn, sk) = used.fold((0.0, 0i64), |(a, b), (n, k)| (a + n, b + k));
        (sn / sk as f64, 1.96 * (2.0 / sk as f64).sqrt())
    };
    let (nis_default, band) = nis_of(&diag);
    let (nis_milps, band_milps) = nis_of(&Table::read(&dir.join("fuse/milps-diag.csv")).unwrap());
    eprintln!("t1 NIS: UWB {nis_default:.3} ± {band:.3}, MILPS {nis_milps:.3} ± {band_milps:.3}");
    assert!(
        (nis_default - 1.0).abs() <= band && (nis_milps - 1.0).abs() <= band_milps,
        "NIS UWB {nis_default} (band 1 ± {band:.3}), MILPS {nis_milps} (1 ± {band_milps:.3})"
    );
    let two = d.path().join("two-hypothesis.toml");
    std::fs::write(
        &two,
        "[filter]\nfailure_prob = 0.02\n[dr]\nvel_random_walk = 0.007\nlateral_random_walk_mps = 0.02\n",
    )
    .unwrap();
    let two_track = d.path().join("two-hypothesis.parquet");
    run_ok(
        "fuse",
        &[
            c,
            "--method",
            "uwb",
            "--config",
            two.to_str().unwrap(),
            "--out",
            two_track.to_str().unwrap(),
            "-q",
        ],
    );
    let td = Table::read(&d.path().join("two-hypothesis-diag.csv")).unwrap();
    let pf: Vec<f64> = td
        .f64s_with_nan("p_failure")
        .unwrap()
        .into_iter()
        .filter(|p| p.is_finite())
        .collect();
    let two_xy = evaluate_track(c, &two_track, &d.path().join("ev-two"))
        .f64s("mqa_xy_m")
        .unwrap()[0];
    let (nis_two, _) = nis_of(&td);
    eprintln!("t1 two-hypothesis: NIS {nis_two:.3} (defaults {nis_default:.3}), xy {two_xy:.3} m, failure taken {} times", pf.iter().filter(|p| **p > 0.5).count());
    assert!(
        (nis_two - 1.0).abs() <= band,
        "NIS {nis_two} with the option, band 1 ± {band:.3}"
    );
    assert!(!pf.is_empty() && pf.iter().all(|p| (0.0..=1.0).contains(p)));
    assert!(
        pf.iter().any(|p| *p > 0.5),
        "the failure hypothesis never taken"
    );
    assert!(
        two_xy < uwb.1 && two_xy < 0.3,
        "xy {two_xy} (defaults {})",
        uwb.1
    );

    // robustness: UWB only during the first 30 s, every tenth reading gross, a coil missing
    let uwb_csv = dir.join("synced/uwb.csv");
    let text = std::fs::read_to_string(&uwb_csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let early: Vec<&str> = std::iter::once(lines[0])
        .chain(
            lines[1..]
                .iter()
                .filter(|l| l.split(',').next().unwrap().parse::<f64>().unwrap() < 30.0)
                .copied(),
        )
        .collect();
    std::fs::write(&uwb_csv, early.join("\n") + "\n").unwrap();
    let o = run_ok(
        "fuse",
        &[
            c,
            "--method",
            "uwb",
            "--out",
            d.path().join("early.parquet").to_str().unwrap(),
        ],
    );
    let log = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        log.contains("UWB slots") && d.path().join("early.parquet").exists(),
        "{log}"
    );
    let gross: Vec<String> = std::iter::once(lines[0].to_string())
        .chain(lines[1..].iter().enumerate().map(|(i, l)| {
            let mut f: Vec<String> = l.split(',').map(|s| s.to_string()).collect();
            if i % 10 == 0 {
                let az: f64 = f[4].parse().unwrap();
                f[4] = format!("{}", az + 0.35);
            }
            f.join(",")
        }))
        .collect();
    std::fs::write(&uwb_csv, gross.join("\n") + "\n").unwrap();
    let out = d.path().join("gross.parquet");
    let o = run_ok(
        "fuse",
        &[c, "--method", "uwb", "--out", out.to_str().unwrap()],
    );
    let log = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        log.contains("by innovation test") && log.contains("by χ²"),
        "{log}"
    );
    let s = evaluate_track(c, &out, &d.path().join("ev"));
    let xy = s.f64s("mqa_xy_m").unwrap()[0];
    assert!(xy < 1.0, "with 10 % gross readings: {xy} m");
    // every tenth MILPS cycle with two components 30 mGs off: χ² drops them, and a cycle that
    // loses more than one component is rejected whole (outliers.milps_max_dropped = 1)
    let mut cg = Table::read(&dir.join("milps/cycles.parquet")).unwrap();
    let n_cy = cg.f64s("t").unwrap().len();
    for col in ["bx", "by"] {
        set(&mut cg, col, |v| {
            for (i, b) in v.iter_mut().enumerate() {
                if i % 10 == 5 {
                    *b += 30.0;
                }
            }
        });
    }
    let cgp = d.path().join("cycles-gross.parquet");
    cg.write(
        &cgp,
        &nlos_io::provenance::Provenance::now("test", "0", vec![]),
    )
    .unwrap();
    let gm = d.path().join("gross-milps.parquet");
    run_ok(
        "fuse",
        &[
            c,
            "--method",
            "milps",
            "--cycles",
            cgp.to_str().unwrap(),
            "--out",
            gm.to_str().unwrap(),
            "-q",
        ],
    );
    let gd = Table::read(&d.path().join("gross-milps-diag.csv")).unwrap();
    let (gt, gchi, grej) = (
        gd.f64s("t").unwrap(),
        gd.f64s("n_chi2_rejected").unwrap(),
        gd.strs("rejected").unwrap(),
    );
    let ct = cg.f64s("t").unwrap();
    let bad: Vec<usize> = (0..gt.len())
        .filter(|&i| (0..n_cy).any(|k| k % 10 == 5 && (ct[k] - gt[i]).abs() < 1e-9))
        .collect();
    let two = bad.iter().filter(|&&i| gchi[i] >= 2.0).count();
    let kept = bad
        .iter()
        .filter(|&&i| gchi[i] >= 2.0 && grej[i] != "true")
        .count();
    eprintln!(
        "gross MILPS: {} corrupted cycles, {two} lost two or more components, {kept} of those kept",
        bad.len()
    );
    assert!(
        two > bad.len() / 2 && kept == 0,
        "{two} of {}, {kept} kept",
        bad.len()
    );
    let s = evaluate_track(c, &gm, &d.path().join("evm"));
    let xy = s.f64s("mqa_xy_m").unwrap()[0];
    assert!(xy < 0.62, "IMU/MILPS with 10 % gross cycles: {xy} m");
    // a coil missing from the cycles
    let cy = Table::read(&dir.join("milps/cycles.parquet")).unwrap();
    let coil = cy.strs("coil").unwrap();
    let keep: Vec<usize> = (0..coil.len()).filter(|&i| coil[i] != "s1").collect();
    let mut t2 = Table::new();
    for (n, col) in cy.names.iter().zip(&cy.columns) {
        let c2 = match col {
            nlos_io::Column::F64(v) => nlos_io::Column::F64(keep.iter().map(|&i| v[i]).collect()),
            nlos_io::Column::Str(v) => {
                nlos_io::Column::Str(keep.iter().map(|&i| v[i].clone()).collect())
            }
            nlos_io::Column::I64(v) => nlos_io::Column::I64(keep.iter().map(|&i| v[i]).collect()),
            other => other.clone(),
        };
        t2.push(n, c2);
    }
    let cyc = d.path().join("cycles-no-s1.parquet");
    t2.write(
        &cyc,
        &nlos_io::provenance::Provenance::now("test", "0", vec![]),
    )
    .unwrap();
    let o = run_ok(
        "fuse",
        &[
            c,
            "--method",
            "milps",
            "--cycles",
            cyc.to_str().unwrap(),
            "--out",
            d.path().join("nos1.parquet").to_str().unwrap(),
        ],
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("MILPS cycles"));
    // cycles with only the contract's columns (no n_pos/n_neg): the slot model takes the half
    // period less the default guard, says so, and the track stays below the seed's figure
    let mut bare = Table::new();
    for (n, col) in cy.names.iter().zip(&cy.columns) {
        if ["t", "coil", "bx", "by", "bz", "var_bx", "var_by", "var_bz"].contains(&n.as_str()) {
            bare.push(n, col.clone());
        }
    }
    let bare_p = d.path().join("cycles-bare.csv");
    bare.write(
        &bare_p,
        &nlos_io::provenance::Provenance::now("test", "0", vec![]),
    )
    .unwrap();
    let bare_track = d.path().join("bare.parquet");
    let o = run_ok(
        "fuse",
        &[
            c,
            "--method",
            "milps",
            "--cycles",
            bare_p.to_str().unwrap(),
            "--out",
            bare_track.to_str().unwrap(),
        ],
    );
    let log = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        log.contains("no n_pos/n_neg columns; the slot model takes 92 samples per half"),
        "{log}"
    );
    let xy = evaluate_track(c, &bare_track, &d.path().join("ev-bare"))
        .f64s("mqa_xy_m")
        .unwrap()[0];
    eprintln!("IMU/MILPS from cycles without n_pos/n_neg: {xy:.3} m");
    assert!(
        xy < 0.62,
        "IMU/MILPS from cycles without n_pos/n_neg: {xy} m"
    );
    // no UWB reading at all: a dead-reckoned track, and the log says so
    std::fs::write(&uwb_csv, format!("{}\n", lines[0])).unwrap();
    let none = d.path().join("none.parquet");
    let o = run_ok(
        "fuse",
        &[c, "--method", "uwb", "--out", none.to_str().unwrap()],
    );
    let log = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(none.exists() && log.contains("0 UWB slots"), "{log}");
    // no UWB file: the method cannot run (a pipeline skips it)
    std::fs::remove_file(&uwb_csv).unwrap();
    let e = run_err("fuse", &[c, "--method", "uwb", "-q"]);
    assert!(
        e.contains("uwb.csv") && e.contains("run `sync` first"),
        "{e}"
    );
}

/// `fuse --method dr --baro --memory 0` (signal and track rows in temporary files, read a row
/// group at a time) writes the same track as the run that holds the whole recording in memory
/// (which --signals asks for), and leaves no file behind.
fn dead_reckoning_from_disk_is_the_dead_reckoning_in_memory(c: &str, d: &Path) {
    let (whole, disk) = (d.join("dr-whole"), d.join("dr-disk"));
    let sig = whole.join("signals.parquet");
    let args = |out: &Path| {
        [
            c,
            "--method",
            "dr",
            "--baro",
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
    };
    let mut a = args(&whole.join("dr.parquet")).to_vec();
    a.extend([
        "--signals".into(),
        sig.to_str().unwrap().into(),
        "-q".into(),
    ]);
    run_ok("fuse", &a.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let mut b = args(&disk.join("dr.parquet")).to_vec();
    b.extend(["--memory".into(), "0".into()]);
    let o = run_ok("fuse", &b.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(
        log.contains("rows of the track and the signals waited in temporary files"),
        "{log}"
    );
    let (x, y) = (
        Table::read(&whole.join("dr.parquet")).unwrap(),
        Table::read(&disk.join("dr.parquet")).unwrap(),
    );
    assert_eq!(x.names, y.names);
    assert!(
        x.nrows() > 1000 && x.columns == y.columns,
        "the tracks differ"
    );
    let left: Vec<String> = std::fs::read_dir(&disk)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    assert_eq!(left, ["dr.parquet"]);
}

/// `fuse --memory 0` (every signal row, track row and node but the last two in temporary
/// files) writes the same tracks as the run that held them in memory, and leaves no file behind.
fn tracks_and_nodes_kept_on_disk_give_the_same_tracks(c: &str, d: &Path) {
    let out = d.join("spilled/uwb.parquet");
    let o = run_ok(
        "fuse",
        &[
            c,
            "--method",
            "uwb",
            "--smooth",
            "--memory",
            "0",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let log = String::from_utf8_lossy(&o.stderr);
    // every store spilled: the signal rows alone are all samples but the last two
    let number_before = |what: &str| -> usize {
        let head = &log[..log.find(what).unwrap_or_else(|| panic!("{what}: {log}"))];
        let word = head.trim_end().rsplit([' ', ';']).next().unwrap();
        word.parse().unwrap_or_else(|_| panic!("{word}: {log}"))
    };
    let spilled = number_before(" rows of the track, the smoother's nodes and the signals waited");
    let samples = number_before(" samples (");
    assert!(
        spilled > samples,
        "{spilled} spilled of {samples} samples: {log}"
    );
    for mine in ["uwb.parquet", "uwb+smooth.parquet"] {
        let a = Table::read(&Path::new(c).join("fuse").join(mine)).unwrap();
        let b = Table::read(&d.join("spilled").join(mine)).unwrap();
        assert_eq!(a.names, b.names);
        assert!(
            a.columns == b.columns,
            "{mine} differs from the run in memory"
        );
    }
    let mut left: Vec<String> = std::fs::read_dir(d.join("spilled"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    left.sort();
    assert_eq!(left, ["uwb+smooth.parquet", "uwb-diag.csv", "uwb.parquet"]);
    // every 7th sample, read back from the file a stretch at a time: the same rows
    let every = d.join("every/uwb.csv");
    let e = every.to_str().unwrap();
    let o = run_ok(
        "fuse",
        &[
            c,
            "--method",
            "uwb",
            "--memory",
            "0",
            "--every",
            "7",
            "--out",
            e,
            "-q",
            "--timings",
        ],
    );
    // --timings prints its one line also with -q: every step of a Kalman run, in order
    let log = String::from_utf8_lossy(&o.stderr);
    let line = log
        .lines()
        .find(|l| l.starts_with("fuse: timings: "))
        .unwrap_or_else(|| panic!("no timings: {log}"));
    let (steps, total) = line["fuse: timings: ".len()..]
        .split_once("; ")
        .expect("steps; total");
    let names: Vec<&str> = steps
        .split(", ")
        .map(|st| {
            st.rsplitn(2, " ms")
                .last()
                .unwrap()
                .rsplitn(2, ' ')
                .last()
                .unwrap()
        })
        .collect();
    assert_eq!(
        names,
        [
            "setup",
            "reading",
            "events",
            "start pose",
            "filter",
            "writing",
            "commit"
        ],
        "{line}"
    );
    let ms = |st: &str| -> f64 {
        st.split(" ms")
            .next()
            .unwrap()
            .rsplit(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let sum: f64 = steps.split(", ").map(ms).sum();
    let all = ms(total);
    assert!(
        sum > 0.0 && (sum - all).abs() <= 0.1 * steps.split(", ").count() as f64,
        "{line}"
    );
    let all = Table::read(&Path::new(c).join("fuse/uwb.parquet")).unwrap();
    let some = Table::read(&every).unwrap();
    let n = all.f64s("t").unwrap().len();
    assert_eq!(some.nrows(), n.div_ceil(7));
    for col in ["t", "x", "q3", "sd_y", "yaw"] {
        let want: Vec<f64> = all.f64s(col).unwrap().into_iter().step_by(7).collect();
        // CSV prints each number exactly (shortest round trip)
        assert!(some.f64s(col).unwrap() == want, "{col}");
    }
}

/// t1 with `extra` TOML appended, simulated into `dir/<name>` and synced.
fn synced_t1_variant(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let out = variant(dir, "t1", name, extra);
    run_ok("sync", &[out.to_str().unwrap(), "-q"]);
    out
}

#[test]
fn with_noise_free_sensors_the_filter_converges_to_the_truth() {
    // t1 without sensor noise, biases or gross readings (the platform's vibration stays: the
    // clock ties need it), UWB exact; the filter told σ of a few mm (the clock limit, below)
    let d = tempfile::tempdir().unwrap();
    let dir = synced_t1_variant(
        d.path(),
        "t1z",
        "[imu]\nacc_noise_mps2 = 0.0\ngyr_noise_dps = 0.0\nacc_bias_mps2 = 0.0\ngyr_bias_dps = 0.0\nacc_bias_instability_mps2 = 0.0\ngyr_bias_instability_dps = 0.0\ngyr_bias_fixed_dps = [0.0, 0.0, 0.0]\ngyr_scale_error = [0.0, 0.0, 0.0]\n[uwb]\nsigma_aoa_deg = 1e-6\nsigma_tdoa_m = 1e-6\ngross_error_rate = 0.0\n",
    );
    let c = dir.to_str().unwrap();
    let exact = d.path().join("exact.toml");
    std::fs::write(
        &exact,
        "[obs]\nsigma_aoa_deg = 0.05\nsigma_tdoa_m = 0.005\n",
    )
    .unwrap();
    run_ok(
        "fuse",
        &[
            c,
            "--method",
            "uwb",
            "-q",
            "--config",
            exact.to_str().unwrap(),
            "--start",
            &truth_start(&dir),
        ],
    );
    let tr = Table::read(&dir.join("truth/trajectory.parquet")).unwrap();
    let f = Table::read(&dir.join("fuse/uwb.parquet")).unwrap();
    let g = Table::read(&dir.join("fuse/uwb-diag.csv")).unwrap();
    let (tt, ft) = (tr.f64s("t").unwrap(), f.f64s("t").unwrap());
    let fc: Vec<Vec<f64>> = ["x", "y", "z"].iter().map(|c| f.f64s(c).unwrap()).collect();
    let tc: Vec<Vec<f64>> = ["x", "y", "z"]
        .iter()
        .map(|c| tr.f64s(c).unwrap())
        .collect();
    let err: Vec<f64> = (0..ft.len())
        .map(|i| {
            (0..3)
                .map(|k| (fc[k][i] - interp(&tt, &tc[k], ft[i])).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let gt = g.f64s("t").unwrap();
    let at_updates: Vec<f64> = gt
        .iter()
        .map(|&t| ft.partition_point(|&x| x < t).min(ft.len() - 1))
        .map(|i| err[i])
        .collect();
    let (mu, mall) = (median(at_updates), median(err.clone()));
    eprintln!("noise-free t1: median error at the updates {mu:.4} m, over the run {mall:.4} m");
    // the readings are exact, but the clocks are `sync`'s estimates (the mobile IMU's is 2.8 ms
    // off the truth here, 1.4 mm at walking speed), so the filter is told σ of a few mm: with
    // σ = 0.001° / 0.1 mm it fits the clock error and χ² drops 615 exact readings
    assert!(mu < 0.01 && mall < 0.03, "{mu} {mall}");
}

#[test]
fn the_gyro_z_bias_state_finds_a_simulated_bias() {
    // t1 with a gyro z bias of −0.5 °/s and no scale-factor error; IMU/UWB with and without
    // filter.gyro_z_bias
    let d = tempfile::tempdir().unwrap();
    let dir = synced_t1_variant(
        d.path(),
        "t1b",
        "[imu]\ngyr_bias_fixed_dps = [0.0, 0.0, -0.5]\ngyr_scale_error = [0.0, 0.0, 0.0]\n",
    );
    let ds = dir.to_str().unwrap();
    let mut yaw = Vec::new();
    for on in [true, false] {
        let fc = d.path().join(format!("bias-{on}.toml"));
        std::fs::write(&fc, format!("[filter]\ngyro_z_bias = {on}\n")).unwrap();
        let out = d.path().join(format!("bias-{on}.parquet"));
        let o = run_ok(
            "fuse",
            &[
                ds,
                "--method",
                "uwb",
                "--config",
                fc.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        let log = String::from_utf8_lossy(&o.stderr).into_owned();
        if on {
            // "gyro z bias -0.2499 ± 0.1389 °/s"
            let s = log.split("gyro z bias ").nth(1).expect(&log);
            let v: Vec<f64> = s
                .split([' ', '±'])
                .filter_map(|w| w.parse().ok())
                .take(2)
                .collect();
            let (b, sd) = (v[0], v[1]);
            eprintln!("estimated gyro z bias {b} ± {sd} °/s (simulated −0.5)");
            assert!(
                b < -sd && (b + 0.5).abs() < 2.5 * sd && sd < 0.2,
                "{b} ± {sd}"
            );
        } else {
            assert!(!log.contains("gyro z bias"), "{log}");
        }
        let ev = d.path().join(format!("ev-{on}"));
        yaw.push(evaluate_track(ds, &out, &ev).f64s("mqa_yaw_deg").unwrap()[0]);
    }
    eprintln!(
        "yaw MQA with the bias state {} deg, without {} deg",
        yaw[0], yaw[1]
    );
    assert!(yaw[0] < yaw[1], "{yaw:?}");
}

#[test]
fn the_student_scale_tightens_imu_uwb_on_t2r_and_logs_its_factor() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced_milps(d.path(), "t2r");
    let c = dir.to_str().unwrap();
    // ν = 15 against the default Gaussian filter (ν = 0)
    let cfg = d.path().join("t.toml");
    std::fs::write(&cfg, "[filter]\nstudent_nu = 15.0\n").unwrap();
    let mut xy = Vec::new();
    for (name, extra) in [
        ("plain", vec![]),
        ("t", vec!["--config", cfg.to_str().unwrap()]),
    ] {
        let track = d.path().join(format!("{name}.parquet"));
        let mut args = vec![c, "--method", "uwb", "-q", "--out", track.to_str().unwrap()];
        args.extend(extra);
        run_ok("fuse", &args);
        let s = evaluate_track(c, &track, &d.path().join(format!("ev-{name}")));
        xy.push(s.f64s("mqa_xy_m").unwrap()[0]);
        // the diag's t_scale: (ν + NIS)/(ν + dof) at every used UWB update, NaN without
        let dg = Table::read(&d.path().join(format!("{name}-diag.csv"))).unwrap();
        let (kind, nis, dof, ts, rej) = (
            dg.strs("kind").unwrap(),
            dg.f64s_with_nan("nis").unwrap(),
            dg.i64s("dof").unwrap(),
            dg.f64s_with_nan("t_scale").unwrap(),
            dg.strs("rejected").unwrap(),
        );
        let mut n = 0;
        for i in 0..kind.len() {
            let used = kind[i] == "uwb" && dof[i] > 0 && nis[i].is_finite() && rej[i] == "false";
            if name == "t" && used {
                let want = (15.0 + nis[i]) / (15.0 + dof[i] as f64);
                assert!((ts[i] - want).abs() < 1e-12, "row {i}: {} vs {want}", ts[i]);
                n += 1;
            } else {
                assert!(ts[i].is_nan(), "{name} row {i}: {}", ts[i]);
            }
        }
        assert!(name == "plain" || n > 300, "{n} scaled updates");
    }
    // docs/fuse.md: 0.288 → 0.208 m on make demo's t2r before the DR's curve and ramp-foot
    // rules, 0.132 → 0.127 m since (the filter without it is closer to the track): not worse
    assert!(xy[1] <= xy[0], "xy {xy:?}");
    // MILPS updates are not scaled without filter.student_milps
    let track = d.path().join("m.parquet");
    run_ok(
        "fuse",
        &[
            c,
            "--method",
            "milps",
            "-q",
            "--out",
            track.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    let dg = Table::read(&d.path().join("m-diag.csv")).unwrap();
    assert!(dg
        .f64s_with_nan("t_scale")
        .unwrap()
        .iter()
        .all(|v| v.is_nan()));
}

/// The AKF with Q_xx (6.12) on t1r, where carrying the scaled posterior on breaks away (make demo:
/// 6.97 m against the IKF's 0.22 m; t2's 17.0 m against 0.40 m before the DR's curve and ramp-foot
/// rules; λ compounds over a run of cycles): with the covariance of the unscaled update carried on
/// (the default `filter.akf_xx_posterior`) both adaptive filters stay within twice the IKF; the
/// seed's recursion, kept as `akf_xx_posterior = "scaled"`, does not.
#[test]
fn the_adaptive_filters_stay_within_twice_the_ikf_on_t1r() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced_milps(d.path(), "t1r");
    let c = dir.to_str().unwrap();
    let all = d.path().join("all.toml");
    std::fs::write(&all, "[filter]\nakf_xx_posterior = \"scaled\"\n").unwrap();
    let mut xy = std::collections::BTreeMap::new();
    for (name, extra) in [
        ("ikf", vec!["--filter", "ikf"]),
        ("akf-ll", vec!["--filter", "akf-ll"]),
        ("akf-xx", vec!["--filter", "akf-xx"]),
        (
            "akf-xx-all",
            vec!["--filter", "akf-xx", "--config", all.to_str().unwrap()],
        ),
    ] {
        let track = d.path().join(format!("{name}.parquet"));
        let mut args = vec![
            c,
            "--method",
            "milps",
            "-q",
            "--out",
            track.to_str().unwrap(),
        ];
        args.extend(extra);
        run_ok("fuse", &args);
        let s = evaluate_track(c, &track, &d.path().join(format!("ev-{name}")));
        xy.insert(name, s.f64s("mqa_xy_m").unwrap()[0]);
    }
    eprintln!("t1r IMU/MILPS xy MQA: {xy:?}");
    let ikf = xy["ikf"];
    assert!(
        xy["akf-ll"] <= 2.0 * ikf && xy["akf-xx"] <= 2.0 * ikf,
        "{xy:?}"
    );
    assert!(xy["akf-xx-all"] > 2.0 * ikf, "the seed's scaling: {xy:?}");
}

/// The barometric heights a campaign's runs keep (`fuse/.baro/*.bin`).
fn kept_heights(fuse: &Path) -> Vec<PathBuf> {
    files_with_ext(&fuse.join(".baro"), "bin")
}

#[test]
fn a_campaigns_runs_share_its_barometric_heights_and_get_the_same_tracks() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced(d.path(), "t1");
    let c = dir.to_str().unwrap();
    let fuse = dir.join("fuse");
    let track = || Table::read(&fuse.join("uwb+baro.parquet")).unwrap().columns;
    let uwb_baro = [c, "--method", "uwb", "--baro", "-q"];
    run_ok("fuse", &uwb_baro);
    let kept = kept_heights(&fuse);
    assert_eq!(kept.len(), 1, "{kept:?}");
    let first = track();
    // made afresh: the same heights under the same name, the same track
    std::fs::remove_dir_all(fuse.join(".baro")).unwrap();
    run_ok("fuse", &uwb_baro);
    assert_eq!(kept_heights(&fuse), kept);
    assert_eq!(track(), first);
    // the kept file is what a run reads: every height a metre up changes the track
    let bytes = std::fs::read(&kept[0]).unwrap();
    let mut changed = bytes.clone();
    for k in 0..(bytes.len() - 16) / 16 {
        let at = 16 + 16 * k + 8;
        let z = f64::from_le_bytes(changed[at..at + 8].try_into().unwrap());
        changed[at..at + 8].copy_from_slice(&(z + 1.0).to_le_bytes());
    }
    std::fs::write(&kept[0], &changed).unwrap();
    run_ok("fuse", &uwb_baro);
    assert_ne!(track(), first);
    // a spoilt file is no cache: the heights are made again and kept whole again
    std::fs::write(&kept[0], &bytes[..bytes.len() - 8]).unwrap();
    run_ok("fuse", &uwb_baro);
    assert_eq!(track(), first);
    assert_eq!(std::fs::read(&kept[0]).unwrap(), bytes);
    // another reference pressure, other heights: a second file
    edit_table(&dir.join("synced/imu_ref.parquet"), |t| {
        let k = t.names.iter().position(|n| n == "pressure").unwrap();
        if let Column::F64(p) = &mut t.columns[k] {
            p.iter_mut().for_each(|v| *v += 0.01);
        }
    });
    run_ok("fuse", &uwb_baro);
    assert_eq!(kept_heights(&fuse).len(), 2);
}

/// The processed signals a campaign's runs keep (`fuse/.signals/*.bin`).
fn kept_signals(fuse: &Path) -> Vec<PathBuf> {
    files_with_ext(&fuse.join(".signals"), "bin")
}

#[test]
fn a_campaigns_runs_share_its_processed_signals_and_get_the_same_tracks() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced(d.path(), "t1");
    let c = dir.to_str().unwrap();
    let fuse = dir.join("fuse");
    let columns = |name: &str| Table::read(&fuse.join(name)).unwrap().columns;
    run_ok("fuse", &[c, "--method", "dr", "-q"]);
    let kept = kept_signals(&fuse);
    assert_eq!(kept.len(), 1, "{kept:?}");
    let dr = columns("dr.parquet");
    // a Kalman method reads the same signals: no second file, the same track as processing anew
    run_ok("fuse", &[c, "--method", "uwb", "-q"]);
    assert_eq!(kept_signals(&fuse), kept);
    let uwb = columns("uwb.parquet");
    std::fs::remove_dir_all(fuse.join(".signals")).unwrap();
    run_ok("fuse", &[c, "--method", "uwb", "-q"]);
    assert_eq!(columns("uwb.parquet"), uwb);
    assert_eq!(kept_signals(&fuse), kept, "kept afresh under the same name");
    // the kept file is what a run reads: a changed number there changes the track
    let bytes = std::fs::read(&kept[0]).unwrap();
    let mut changed = bytes.clone();
    // sample 2000's Δt (its first word), doubled
    let at = 16 + 2000 * 28 * 8;
    let dt = f64::from_le_bytes(changed[at..at + 8].try_into().unwrap());
    changed[at..at + 8].copy_from_slice(&(2.0 * dt).to_le_bytes());
    std::fs::write(&kept[0], &changed).unwrap();
    run_ok("fuse", &[c, "--method", "dr", "-q"]);
    assert_ne!(columns("dr.parquet"), dr);
    // a spoilt file is no cache: the signals are processed again, the track is the first's and
    // the file is kept whole again; what another build kept is removed then
    std::fs::write(&kept[0], &bytes[..bytes.len() - 8]).unwrap();
    let stale = fuse.join(".signals/1234abcd-0123456789abcdef.bin");
    std::fs::write(&stale, "kept by another build").unwrap();
    run_ok("fuse", &[c, "--method", "dr", "-q"]);
    assert_eq!(columns("dr.parquet"), dr);
    assert_eq!(std::fs::read(&kept[0]).unwrap(), bytes);
    assert!(!stale.exists(), "another build's signals are removed");
    // other processing settings, other signals: a second file
    let route3 = config("fuse-route3.toml");
    run_ok(
        "fuse",
        &[
            c,
            "--method",
            "dr",
            "-q",
            "--config",
            route3.to_str().unwrap(),
        ],
    );
    assert_eq!(kept_signals(&fuse).len(), 2);
}
