//! `milps-extract` on simulated campaigns: against `truth/milps.parquet`, at rest, straight and in
//! curves, with and without the trend removal; bad input.

use crate::util::*;
use nlos_io::Table;
use std::path::Path;

fn clock(dir: &Path, name: &str) -> String {
    let t = Table::read(&dir.join("truth/clocks.csv")).unwrap();
    let i = t
        .strs("clock")
        .unwrap()
        .iter()
        .position(|c| c == name)
        .unwrap();
    format!(
        "{},{}",
        t.f64s("offset_s").unwrap()[i],
        t.f64s("drift_ppm").unwrap()[i]
    )
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn extracted_fields_match_the_truth_and_trend_removal_helps_while_moving() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let mut results = Vec::new();
    let mut hard_iron_log = String::new();
    // the median z² = e²/var_b of the components below 10 mGs, per method
    let mut z2_median = Vec::new();
    for method in ["derotate", "hard-iron", "trend", "plain", "scatter"] {
        let out = dir.join(format!("milps/{method}.parquet"));
        let (m, hi) = match method {
            "hard-iron" => ("derotate", "auto"),
            "scatter" => ("derotate", "none"),
            m => (m, "none"),
        };
        // scatter: the cycle variance from the samples' scatter and without the derotation's
        // gyro noise (before --var-block and --gyro-noise)
        let extra: &[&str] = if method == "scatter" {
            &["--var-block", "0", "--gyro-noise", "none"]
        } else {
            &[]
        };
        let (imu, rf, camp) = (
            dir.join("raw/imu_mobile.parquet"),
            dir.join("raw/imu_ref.parquet"),
            dir.join("campaign.toml"),
        );
        let clk = format!("--clock={}", clock(&dir, "imu_mobile"));
        let rclk = format!("--ref-clock={}", clock(&dir, "imu_ref"));
        let mut a = vec![
            "--imu",
            imu.to_str().unwrap(),
            &clk,
            "--ref",
            rf.to_str().unwrap(),
            &rclk,
            "--campaign",
            camp.to_str().unwrap(),
            "--method",
            m,
            "--hard-iron",
            hi,
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend(extra);
        let o = run_ok("milps-extract", &a);
        let log = String::from_utf8_lossy(&o.stderr);
        assert!(!log.contains("warning"), "{log}");
        if method == "hard-iron" {
            hard_iron_log = log.into_owned();
        }
        let got = Table::read(&out).unwrap();
        let truth = Table::read(&dir.join("truth/milps.parquet")).unwrap();
        let tr = Table::read(&dir.join("truth/trajectory.parquet")).unwrap();
        let (tt, vx, vy) = (
            tr.f64s("t").unwrap(),
            tr.f64s("vx").unwrap(),
            tr.f64s("vy").unwrap(),
        );
        let (q0, q3) = (tr.f64s("q0").unwrap(), tr.f64s("q3").unwrap());
        let yaw = |t: f64| 2.0 * interp(&tt, &q3, t).atan2(interp(&tt, &q0, t));
        let (gt, gc) = (got.f64s("t").unwrap(), got.strs("coil").unwrap());
        let (wt, wc) = (truth.f64s("t").unwrap(), truth.strs("coil").unwrap());
        let g: Vec<Vec<f64>> = ["bx", "by", "bz"]
            .iter()
            .map(|c| got.f64s(c).unwrap())
            .collect();
        let w: Vec<Vec<f64>> = ["bx", "by", "bz"]
            .iter()
            .map(|c| truth.f64s(c).unwrap())
            .collect();
        assert_eq!(
            gt.len(),
            wt.len(),
            "{method}: every cycle of the recording is extracted"
        );
        let var: Vec<Vec<f64>> = ["var_bx", "var_by", "var_bz"]
            .iter()
            .map(|c| got.f64s(c).unwrap())
            .collect();
        let (gr, wr, vr) = (&g, &w, &var);
        let mut z2: Vec<f64> = (0..gt.len())
            .filter(|&i| (w[0][i].powi(2) + w[1][i].powi(2) + w[2][i].powi(2)).sqrt() < 10.0)
            .flat_map(|i| (0..3).map(move |ax| (gr[ax][i] - wr[ax][i]).powi(2) / vr[ax][i]))
            .collect();
        z2_median.push((method, pct(&mut z2, 0.5)));
        let mut err = [Vec::new(), Vec::new(), Vec::new()];
        let mut rel = [Vec::new(), Vec::new(), Vec::new()];
        for i in 0..gt.len() {
            assert!((gt[i] - wt[i]).abs() < 1e-9 && gc[i] == wc[i], "cycle {i}");
            let e = ((g[0][i] - w[0][i]).powi(2)
                + (g[1][i] - w[1][i]).powi(2)
                + (g[2][i] - w[2][i]).powi(2))
            .sqrt();
            let b = (w[0][i].powi(2) + w[1][i].powi(2) + w[2][i].powi(2)).sqrt();
            let speed = interp(&tt, &vx, gt[i]).hypot(interp(&tt, &vy, gt[i]));
            let turn = nlos_core::rotation::wrap_pi(yaw(gt[i] + 0.5) - yaw(gt[i] - 0.5)).abs();
            let class = if speed < 0.01 {
                0
            } else if turn > 0.2 {
                2
            } else {
                1
            };
            err[class].push(e);
            rel[class].push(e / b);
        }
        // all cycles while moving: the mean error
        let moving: Vec<f64> = err[1].iter().chain(&err[2]).copied().collect();
        let mean_moving = moving.iter().sum::<f64>() / moving.len() as f64;
        eprintln!(
            "{method:>8}   moving: {:>3} cycles, mean |error| {mean_moving:.3} mGs",
            moving.len()
        );
        results.push((method, 3, mean_moving, mean_moving));
        for (c, name) in ["rest", "straight", "curve"].iter().enumerate() {
            let n = err[c].len();
            let (m50, m95) = (pct(&mut err[c], 0.5), pct(&mut err[c], 0.95));
            let (r50, r95) = (pct(&mut rel[c], 0.5), pct(&mut rel[c], 0.95));
            eprintln!("{method:>8} {name:>8}: {n:>3} cycles, |error| median {m50:.3} mGs, p95 {m95:.3} mGs; relative median {r50:.3}, p95 {r95:.3}");
            results.push((method, c, m50, m95));
        }
    }
    let get = |m: &str, c: usize| *results.iter().find(|r| r.0 == m && r.1 == c).unwrap();
    // the cycles' variances (components below 10 mGs, against truth/milps.parquet): with the
    // defaults the median z² is near χ²₁'s 0.455; from the samples' scatter, which the 50 Hz mains
    // inflates (it averages out of the cluster means over whole periods, not out of the scatter),
    // it is well below (measured on t1: 0.46 against 0.37)
    let zm = |m: &str| z2_median.iter().find(|r| r.0 == m).unwrap().1;
    eprintln!("median z²: {z2_median:?}");
    assert!(
        (0.38..0.6).contains(&zm("derotate")) && zm("scatter") < 0.85 * zm("derotate"),
        "median z²: {z2_median:?}"
    );
    // at rest both are at the noise level (0.45 mGs / sqrt(~90) per half, per axis); the slope
    // estimate costs the trend method about a factor 2 there
    assert!(get("plain", 0).2 < 0.2 && get("trend", 0).2 < 0.4);
    // while driving the trend removal must reduce the error: in curves (the earth field turns
    // through the body frame) and in the tail on straights (ramps, speed changes); the median on
    // straights stays at the noise level, where the plain method is quieter
    assert!(
        get("trend", 2).2 < get("plain", 2).2 / 5.0,
        "curves: trend {:?} vs plain {:?}",
        get("trend", 2),
        get("plain", 2)
    );
    assert!(
        get("trend", 1).3 < get("plain", 1).3,
        "straight p95: trend {:?} vs plain {:?}",
        get("trend", 1),
        get("plain", 1)
    );
    assert!(get("trend", 1).2 < 2.5 * get("plain", 1).2 && get("trend", 1).2 < 0.3);
    // and over all cycles while moving, on average
    assert!(
        get("trend", 3).2 < get("plain", 3).2 / 3.0,
        "moving: trend {:?} vs plain {:?}",
        get("trend", 3),
        get("plain", 3)
    );
    // the rotation compensation (the default): in curves the earth field no longer turns through
    // the cycle, so the curve errors fall well below the trend method's, and the mean while moving
    assert!(
        get("derotate", 2).2 < get("trend", 2).2 / 3.0 && get("derotate", 2).3 < get("trend", 2).3,
        "curves: derotate {:?} vs trend {:?}",
        get("derotate", 2),
        get("trend", 2)
    );
    assert!(
        get("derotate", 3).2 < get("trend", 3).2 / 2.0,
        "moving: derotate {:?} vs trend {:?}",
        get("derotate", 3),
        get("trend", 3)
    );
    // --hard-iron auto: the sphere fit finds the simulated offset's x and y (3.0, −2.0 mGs), and
    // in curves, where the rotated offset is not linear in time, the cycles' errors fall
    // (measured median / p95: 0.142 / 0.375 mGs without, 0.119 / 0.309 mGs with)
    let line = hard_iron_log
        .lines()
        .find(|l| l.contains("hard-iron offset x"))
        .unwrap_or_else(|| panic!("{hard_iron_log}"));
    let num = |key: &str| -> f64 {
        let i = line.find(key).unwrap() + key.len();
        line[i..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (hx, hy) = (num("offset x "), num(", y "));
    eprintln!("{line}");
    assert!((hx - 3.0).abs() < 0.2 && (hy + 2.0).abs() < 0.2, "{line}");
    assert!(
        get("hard-iron", 2).3 < get("derotate", 2).3
            && get("hard-iron", 3).2 < get("derotate", 3).2,
        "curves p95 and moving mean: hard-iron {:?} {:?} vs derotate {:?} {:?}",
        get("hard-iron", 2),
        get("hard-iron", 3),
        get("derotate", 2),
        get("derotate", 3)
    );
    // kappa from the reference IMU at p14: the strongest coil there (s1) within 1 %
    let k = Table::read(&dir.join("milps/kappa.csv")).unwrap();
    let i = k
        .strs("coil")
        .unwrap()
        .iter()
        .position(|c| c == "s1")
        .unwrap();
    assert!((k.f64s("kappa_mgs_m3").unwrap()[i] / 420.0 - 1.0).abs() < 0.01);
}

#[test]
fn bad_input_is_reported() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t3");
    let camp = dir.join("campaign.toml");
    let write = |name: &str, text: &str| {
        let p = d.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let unsorted = write(
        "unsorted.csv",
        "t,mag_x,mag_y,mag_z\n0,1,2,3\n0.01,1,2,3\n0.005,1,2,3\n",
    );
    let out = d.path().join("o.parquet");
    let err = run_err(
        "milps-extract",
        &[
            "--imu",
            unsorted.to_str().unwrap(),
            "--campaign",
            camp.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(
        err.contains("row 3, column `t`") || err.contains("row 3 (line 4)"),
        "{err}"
    );
    let text = write("text.csv", "t,mag_x,mag_y,mag_z\n0,1,2,3\n0.01,1,x,3\n");
    let err = run_err(
        "milps-extract",
        &[
            "--imu",
            text.to_str().unwrap(),
            "--campaign",
            camp.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(err.contains("`x` is not a number"), "{err}");
    // a short stream: no complete slot
    let mut s = String::from("t,mag_x,mag_y,mag_z\n");
    for k in 0..50 {
        s.push_str(&format!("{},1,2,3\n", 1.0 + k as f64 * 0.005));
    }
    let short = write("short.csv", &s);
    let args = [
        "--imu",
        short.to_str().unwrap(),
        "--campaign",
        camp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    // the default derotation needs the gyro on the same rows
    let err = run_err("milps-extract", &args);
    assert!(
        err.contains("gyr_x") && err.contains("--method trend"),
        "{err}"
    );
    let mut trend = args.to_vec();
    trend.extend(["--method", "trend"]);
    let err = run_err("milps-extract", &trend);
    assert!(err.contains("no switching cycle"), "{err}");
    // --hard-iron: only with the derotation, and X,Y,Z or auto
    let mut hi = trend.clone();
    hi.extend(["--hard-iron", "auto"]);
    let err = run_err("milps-extract", &hi);
    assert!(
        err.contains("--hard-iron auto: needs --method derotate"),
        "{err}"
    );
    let raw = dir.join("raw/imu_mobile.parquet");
    let mut hi = args.to_vec();
    hi[1] = raw.to_str().unwrap();
    hi.extend(["--hard-iron", "1,2"]);
    let err = run_err("milps-extract", &hi);
    assert!(
        err.contains("--hard-iron 1,2: expected none, auto or X,Y,Z"),
        "{err}"
    );
    // --gyro-noise and --var-block: bad values are named
    for (flag, msg) in [
        (
            "--gyro-noise=fast",
            "--gyro-noise fast: expected auto, none, X or X,Y,Z",
        ),
        (
            "--gyro-noise=0.2,-1,0.2",
            "--gyro-noise 0.2,-1,0.2: expected",
        ),
        ("--var-block=-1", "--var-block -1 must be zero or positive"),
    ] {
        let mut a = args.to_vec();
        a[1] = raw.to_str().unwrap();
        a.push(flag);
        let err = run_err("milps-extract", &a);
        assert!(err.contains(msg), "{flag}: {err}");
    }
    let err = run_err(
        "milps-extract",
        &[
            "--imu",
            d.path().join("none.parquet").to_str().unwrap(),
            "--campaign",
            camp.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(err.contains("none.parquet"), "{err}");
    assert!(!out.exists());
}

#[test]
fn the_schedule_is_detected_from_the_reference_imu_when_the_config_is_wrong() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t3");
    // a campaign file whose schedule is off by one slot and has the polarity the wrong way round
    let text = std::fs::read_to_string(dir.join("campaign.toml")).unwrap();
    let wrong = text
        .replace("first_slot_start_s = 1.0", "first_slot_start_s = 2.0")
        .replace("positive_half = \"first\"", "positive_half = \"second\"");
    assert_ne!(wrong, text);
    let camp = d.path().join("wrong.toml");
    std::fs::write(&camp, wrong).unwrap();
    let out = d.path().join("detected.parquet");
    let o = run_ok(
        "milps-extract",
        &[
            "--imu",
            dir.join("raw/imu_mobile.parquet").to_str().unwrap(),
            &format!("--clock={}", clock(&dir, "imu_mobile")),
            "--ref",
            dir.join("raw/imu_ref.parquet").to_str().unwrap(),
            &format!("--ref-clock={}", clock(&dir, "imu_ref")),
            "--campaign",
            camp.to_str().unwrap(),
            "--schedule",
            "detect",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(
        log.contains("warning: the detected schedule differs"),
        "{log}"
    );
    let got = Table::read(&out).unwrap();
    let truth = Table::read(&dir.join("truth/milps.parquet")).unwrap();
    let (gt, gc, gz) = (
        got.f64s("t").unwrap(),
        got.strs("coil").unwrap(),
        got.f64s("bz").unwrap(),
    );
    let (wt, wc, wz) = (
        truth.f64s("t").unwrap(),
        truth.strs("coil").unwrap(),
        truth.f64s("bz").unwrap(),
    );
    assert_eq!(gt.len(), wt.len());
    let mut far = 0;
    for i in 0..gt.len() {
        assert!(
            (gt[i] - wt[i]).abs() < 0.01 && gc[i] == wc[i],
            "cycle {i}: {} {} vs {} {}",
            gt[i],
            gc[i],
            wt[i],
            wc[i]
        );
        if (gz[i] - wz[i]).abs() > 1.0 + 0.2 * wz[i].abs() {
            far += 1;
        }
    }
    // the right coil and the right sign: nearly every cycle agrees with the truth
    assert!(far * 20 < gt.len(), "{far} of {} cycles disagree", gt.len());
}
