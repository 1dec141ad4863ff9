//! `allan`: reference values (NIST SP 1065), the published ADIS16405 curve, bad input.

use crate::util::*;
use nlos_io::Table;
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn nbs14_csv(dir: &Path) -> String {
    let mut s = String::from("y\n");
    let mut x: u64 = 1_234_567_890;
    for _ in 0..1000 {
        s.push_str(&format!("{}\n", x as f64 / 2_147_483_647.0));
        x = (16807 * x) % 2_147_483_647;
    }
    write(dir, "nbs14.csv", &s)
}

#[test]
fn nist_nbs14_through_the_command_line() {
    let d = tempfile::tempdir().unwrap();
    let input = nbs14_csv(d.path());
    let cases = [
        ("adev", [2.922319e-01, 9.965736e-02, 3.897804e-02]),
        ("oadev", [2.922319e-01, 9.159953e-02, 3.241343e-02]),
        ("mdev", [2.922319e-01, 6.172376e-02, 2.170921e-02]),
        ("hdev", [2.943883e-01, 1.052754e-01, 3.910860e-02]),
    ];
    for (kind, want) in cases {
        let out = d.path().join(format!("{kind}.csv"));
        run_ok(
            "allan",
            &[
                &input,
                "--columns",
                "y",
                "--rate",
                "1",
                "--kind",
                kind,
                "--taus",
                "1,10,100",
                "--out",
                out.to_str().unwrap(),
                "-q",
            ],
        );
        let t = Table::read(&out).unwrap();
        let dev = t.f64s("dev").unwrap();
        assert_eq!(t.f64s("tau_s").unwrap(), vec![1.0, 10.0, 100.0]);
        for i in 0..3 {
            assert!(
                ((dev[i] - want[i]) / want[i]).abs() < 1e-6,
                "{kind} τ#{i}: {} vs {}",
                dev[i],
                want[i]
            );
        }
        let lo = t.f64s("ci_low").unwrap();
        let hi = t.f64s("ci_high").unwrap();
        assert!((0..3).all(|i| lo[i] < dev[i] && dev[i] < hi[i]));
    }
    let nine = write(
        d.path(),
        "nine.csv",
        "y\n892\n809\n823\n798\n671\n644\n883\n903\n677\n",
    );
    for (kind, want) in [
        ("adev", [91.22945, 115.8082]),
        ("oadev", [91.22945, 85.95287]),
    ] {
        let out = d.path().join(format!("nine-{kind}.parquet"));
        run_ok(
            "allan",
            &[
                &nine,
                "--columns",
                "y",
                "--rate",
                "1",
                "--kind",
                kind,
                "--out",
                out.to_str().unwrap(),
                "-q",
            ],
        );
        let dev = Table::read(&out).unwrap().f64s("dev").unwrap();
        for i in 0..2 {
            assert!(
                ((dev[i] - want[i]) / want[i]).abs() < 1e-6,
                "{kind}: {dev:?}"
            );
        }
    }
}

#[test]
fn reproduces_the_published_adis16405_overlapping_adev_within_1e_5() {
    let data = shared().join("data/allan");
    assert!(
        data.join("adis_16405_imu1.csv.gz").exists(),
        "the shared ADIS16405 recording is missing at {}",
        data.display()
    );
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("adis.csv");
    let plot = d.path().join("adis.png");
    let o = adis_oadev(&[
        "--out",
        out.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
        "-q",
    ]);
    let ours = Table::read(&out).unwrap();
    let (ch, tau, dev) = (
        ours.strs("channel").unwrap(),
        ours.f64s("tau_s").unwrap(),
        ours.f64s("dev").unwrap(),
    );
    let refs = Table::read(&data.join("adis_av_reference.csv")).unwrap();
    let (rch, rtau, rdev) = (
        refs.strs("channel").unwrap(),
        refs.f64s("tau_s").unwrap(),
        refs.f64s("adev").unwrap(),
    );
    assert_eq!(rch.len(), 6 * 18);
    let mut worst: f64 = 0.0;
    for i in 0..rch.len() {
        let j = (0..ch.len())
            .find(|&j| ch[j] == rch[i] && ((tau[j] - rtau[i]) / rtau[i]).abs() < 1e-9)
            .unwrap_or_else(|| panic!("{} τ={} missing", rch[i], rtau[i]));
        let rel = ((dev[j] - rdev[i]) / rdev[i]).abs();
        worst = worst.max(rel);
        assert!(
            rel < 1e-5,
            "{} τ={}: {} vs {} ({rel:e})",
            rch[i],
            rtau[i],
            dev[j],
            rdev[i]
        );
    }
    assert!(worst > 0.0, "suspiciously exact");
    assert!(std::fs::metadata(&plot).unwrap().len() > 10_000);
    // the coefficients are printed per channel
    let s = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        s.lines()
            .filter(|l| l.starts_with("gyr_") || l.starts_with("acc_"))
            .count(),
        6,
        "{s}"
    );
}

#[test]
fn rate_comes_from_the_t_column_and_must_agree_with_rate() {
    let d = tempfile::tempdir().unwrap();
    let mut s = String::from("t,y\n");
    for k in 0..400 {
        s.push_str(&format!(
            "{},{}\n",
            10.0 + k as f64 * 0.005,
            (k * 7919 % 101) as f64
        ));
    }
    let f = write(d.path(), "t.csv", &s);
    let out = d.path().join("a.csv");
    run_ok(
        "allan",
        &[&f, "--columns", "y", "--out", out.to_str().unwrap(), "-q"],
    );
    let tau = Table::read(&out).unwrap().f64s("tau_s").unwrap();
    assert!(
        (tau[0] - 0.005).abs() < 1e-12 && (tau[1] - 0.010).abs() < 1e-12,
        "{tau:?}"
    );
    let err = run_err(
        "allan",
        &[
            &f,
            "--columns",
            "y",
            "--rate",
            "100",
            "--out",
            d.path().join("b.csv").to_str().unwrap(),
        ],
    );
    assert!(
        err.contains("contradicts the t column") && err.contains("t.csv"),
        "{err}"
    );
    assert!(!d.path().join("b.csv").exists());
}

#[test]
fn bad_input_gets_a_clear_one_line_error_and_no_output() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o.csv");
    let o = out.to_str().unwrap();
    let good = write(d.path(), "good.csv", "y,z\n1,2\n2,3\n3,1\n4,5\n");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                good.clone(),
                "--columns".into(),
                "w".into(),
                "--rate".into(),
                "1".into(),
            ],
            "missing column `w`",
        ),
        (
            vec![
                write(d.path(), "text.csv", "y\n1\n2\nabc\n4\n"),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
            ],
            "row 3 (line 4), column `y`: `abc` is not a number",
        ),
        (
            vec![
                write(d.path(), "nan.csv", "y\n1\nNaN\n3\n4\n"),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
            ],
            "row 2 (line 3), column `y`",
        ),
        (
            vec![
                write(d.path(), "empty.csv", ""),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
            ],
            "empty file",
        ),
        (
            vec![
                write(d.path(), "short.csv", "y\n1\n"),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
            ],
            "too few",
        ),
        (
            vec![
                good.clone(),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
                "--taus".into(),
                "10".into(),
            ],
            "too few for τ = 10 s",
        ),
        (vec![good.clone(), "--columns".into(), "y".into()], "--rate"),
        (
            vec![
                good.clone(),
                "--columns".into(),
                "y".into(),
                "--rate=-5".into(),
            ],
            "--rate -5",
        ),
        (
            vec![good.clone(), "--colums".into(), "y".into()],
            "unexpected argument '--colums'",
        ),
        (
            vec![
                good.clone(),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
                "--kind".into(),
                "xdev".into(),
            ],
            "--kind xdev",
        ),
        (
            vec![
                write(d.path(), "dup.csv", "t,y\n0,1\n0.1,2\n0.1,3\n0.3,4\n"),
                "--columns".into(),
                "y".into(),
            ],
            "row 3 (line 4), column `t`",
        ),
        (
            vec![
                write(
                    d.path(),
                    "gap.csv",
                    "t,y\n0,1\n0.1,2\n0.2,3\n0.5,4\n0.6,5\n",
                ),
                "--columns".into(),
                "y".into(),
            ],
            "gap",
        ),
        (
            vec![
                d.path().join("absent.parquet").to_str().unwrap().into(),
                "--columns".into(),
                "y".into(),
                "--rate".into(),
                "1".into(),
            ],
            "absent.parquet",
        ),
    ];
    for (args, needle) in cases {
        let mut a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        a.extend(["--out", o]);
        let err = run_err("allan", &a);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}: partial output");
    }
}

#[test]
fn help_shows_a_worked_example() {
    let o = run_ok("allan", &["--help"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("Example:"));
}

#[test]
fn window_analyses_exactly_the_rows_inside_it() {
    let d = tempfile::tempdir().unwrap();
    let mut rng = nlos_core::rng::Rng::new(3);
    let rows: Vec<(f64, f64)> = (0..4000).map(|i| (i as f64 * 0.01, rng.normal())).collect();
    let all: String = std::iter::once("t,x".to_string())
        .chain(rows.iter().map(|(t, x)| format!("{t},{x}")))
        .collect::<Vec<_>>()
        .join("\n");
    let cut: String = std::iter::once("t,x".to_string())
        .chain(
            rows.iter()
                .filter(|(t, _)| (5.0..=30.0).contains(t))
                .map(|(t, x)| format!("{t},{x}")),
        )
        .collect::<Vec<_>>()
        .join("\n");
    let (fa, fc) = (
        write(d.path(), "all.csv", &all),
        write(d.path(), "cut.csv", &cut),
    );
    let (oa, oc) = (d.path().join("a.csv"), d.path().join("c.csv"));
    run_ok(
        "allan",
        &[
            &fa,
            "--columns",
            "x",
            "--window",
            "5,30",
            "--out",
            oa.to_str().unwrap(),
            "-q",
        ],
    );
    run_ok(
        "allan",
        &[&fc, "--columns", "x", "--out", oc.to_str().unwrap(), "-q"],
    );
    assert_eq!(
        std::fs::read_to_string(&oa).unwrap(),
        std::fs::read_to_string(&oc).unwrap()
    );
    let e = run_err(
        "allan",
        &[
            &fa,
            "--columns",
            "x",
            "--window",
            "30,5",
            "--out",
            oa.to_str().unwrap(),
        ],
    );
    assert!(e.contains("--window"), "{e}");
    let e = run_err(
        "allan",
        &[
            &fa,
            "--columns",
            "x",
            "--window",
            "100,200",
            "--out",
            oa.to_str().unwrap(),
        ],
    );
    assert!(e.contains("holds 0 rows"), "{e}");
    // a gap inside the window is named by its row in the file (line 2001 holds row 2000), and
    // an unsorted row outside the window is refused too (the window is found by the t order)
    let mut gap = rows.clone();
    for r in gap.iter_mut().skip(1999) {
        r.0 += 0.05;
    }
    let mut unsorted = rows.clone();
    unsorted.swap(100, 101);
    for (name, spoiled, want) in [
        ("gap.csv", gap, "row 2000 (line 2001), column `t`: step"),
        ("unsorted.csv", unsorted, "row 102 (line 103), column `t`"),
    ] {
        let text: String = std::iter::once("t,x".to_string())
            .chain(spoiled.iter().map(|(t, x)| format!("{t},{x}")))
            .collect::<Vec<_>>()
            .join("\n");
        let f = write(d.path(), name, &text);
        let e = run_err(
            "allan",
            &[
                &f,
                "--columns",
                "x",
                "--window",
                "5,30",
                "--out",
                oa.to_str().unwrap(),
            ],
        );
        assert!(e.contains(want), "{name}: {e}");
    }
}

#[test]
fn the_same_input_gives_the_same_bytes_whatever_the_thread_count() {
    // long enough for several fused chunks and every octave τ of both stride-1 kinds
    let d = tempfile::tempdir().unwrap();
    let mut x: u64 = 7;
    let y: Vec<f64> = (0..3_000_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            9.81 + ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.03
        })
        .collect();
    let input = d.path().join("acc.parquet");
    Table::new()
        .with("acc_z", nlos_io::Column::F64(y))
        .write(
            &input,
            &nlos_io::provenance::Provenance::now("test", "0", vec![]),
        )
        .unwrap();
    for kind in ["oadev", "ohdev", "adev", "mdev"] {
        let mut outs = Vec::new();
        for threads in ["1", "2", "3"] {
            let out = d.path().join(format!("{kind}-{threads}.csv"));
            let o = std::process::Command::new(bin("allan"))
                .env("RAYON_NUM_THREADS", threads)
                .args([
                    input.to_str().unwrap(),
                    "--columns",
                    "acc_z",
                    "--rate",
                    "200",
                    "--kind",
                    kind,
                    "--taus",
                    if kind == "mdev" {
                        "0.005,0.1,2"
                    } else {
                        "octave"
                    },
                    "--out",
                    out.to_str().unwrap(),
                    "-q",
                ])
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            outs.push(std::fs::read(&out).unwrap());
        }
        assert!(outs[0].len() > 100);
        assert_eq!(outs[0], outs[1], "{kind}: 1 vs 2 threads");
        assert_eq!(outs[0], outs[2], "{kind}: 1 vs 3 threads");
    }
}

/// Columns analysed one after the other (the second in the first one's memory) give each
/// column's own curve: the same table rows as the column alone.
#[test]
fn each_column_of_several_is_the_column_analysed_alone() {
    let d = tempfile::tempdir().unwrap();
    let mut x: u64 = 11;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let n = 300_000;
    let a: Vec<f64> = (0..n).map(|_| 50.0 + next()).collect();
    let b: Vec<f64> = (0..n).map(|_| 0.01 * next()).collect();
    let input = d.path().join("ab.parquet");
    Table::new()
        .with("a", nlos_io::Column::F64(a))
        .with("b", nlos_io::Column::F64(b))
        .write(
            &input,
            &nlos_io::provenance::Provenance::now("test", "0", vec![]),
        )
        .unwrap();
    let run = |cols: &str| {
        let out = d.path().join(format!("{}.csv", cols.replace(',', "-")));
        let args = [input.to_str().unwrap(), "--columns", cols, "--rate", "200"];
        let o = out.to_str().unwrap();
        run_ok("allan", &[&args[..], &["--out", o, "-q"]].concat());
        let t = Table::read(&out).unwrap();
        let (ch, dev) = (t.strs("channel").unwrap(), t.f64s("dev").unwrap());
        move |c: &str| -> Vec<f64> {
            ch.iter()
                .zip(&dev)
                .filter(|(n, _)| *n == c)
                .map(|(_, v)| *v)
                .collect()
        }
    };
    let (both, alone_b, alone_a) = (run("a,b"), run("b"), run("a"));
    assert!(both("b").len() > 10);
    assert_eq!(both("b"), alone_b("b"));
    assert_eq!(both("a"), alone_a("a"));
}

/// `allan --kalibr` on the ADIS16405 recording: Kalibr's keys, each density the largest over the
/// axes of the −½ line, against the published overlapping ADEV (σ(τ)·√τ at τ = 0.16 s, inside
/// every axis' fitted range), converted to SI (deg/s → rad/s, g → m/s²).
#[test]
fn kalibr_imu_yaml_of_the_adis16405_matches_the_published_curve() {
    let data = shared().join("data/allan");
    let d = tempfile::tempdir().unwrap();
    let yaml = d.path().join("imu.yaml");
    adis_oadev(&[
        "--unit",
        "gyr=deg/s,acc=g",
        "--out",
        d.path().join("o.csv").to_str().unwrap(),
        "--kalibr",
        yaml.to_str().unwrap(),
        "--rostopic",
        "/adis/imu",
        "-q",
    ]);
    let text = std::fs::read_to_string(&yaml).unwrap();
    let value = |key: &str| -> String {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{key}:")))
            .unwrap_or_else(|| panic!("no {key} in {text}"));
        let v = line[key.len() + 1..].split('#').next().unwrap().trim();
        v.to_string()
    };
    let num = |key: &str| value(key).parse::<f64>().unwrap();
    let refs = Table::read(&data.join("adis_av_reference.csv")).unwrap();
    let (rch, rtau, rdev) = (
        refs.strs("channel").unwrap(),
        refs.f64s("tau_s").unwrap(),
        refs.f64s("adev").unwrap(),
    );
    let published = |prefix: &str, si: f64| {
        (0..rch.len())
            .filter(|&i| rch[i].starts_with(prefix) && (rtau[i] - 0.16).abs() < 1e-9)
            .map(|i| rdev[i] * rtau[i].sqrt() * si)
            .fold(0.0, f64::max)
    };
    let gyr = published("gyr", std::f64::consts::PI / 180.0);
    let acc = published("acc", 9.80665);
    let (g, a) = (
        num("gyroscope_noise_density"),
        num("accelerometer_noise_density"),
    );
    eprintln!("ADIS16405 Kalibr: gyroscope {g:e} (published curve {gyr:e}), accelerometer {a:e} ({acc:e})");
    assert!((g / gyr - 1.0).abs() < 0.05, "gyroscope {g} vs {gyr}");
    assert!((a / acc - 1.0).abs() < 0.05, "accelerometer {a} vs {acc}");
    // the random walks are positive and in SI (K of gyr_z: 8.894e-4 deg/s/√s in the printout)
    let gk = num("gyroscope_random_walk");
    assert!((gk - 8.8940e-4f64.to_radians()).abs() < 1e-3 * gk, "{gk}");
    assert!(num("accelerometer_random_walk") > 0.0);
    assert_eq!(value("rostopic"), "\"/adis/imu\"");
    assert_eq!(num("update_rate"), 100.0);
    // a gyro-only run cannot fill the file: refused, nothing written
    let err = run_err(
        "allan",
        &[
            data.join("adis_16405_imu1.csv.gz").to_str().unwrap(),
            "--columns",
            "gyr_x",
            "--rate",
            "100",
            "--unit",
            "deg/s",
            "--out",
            d.path().join("g.csv").to_str().unwrap(),
            "--kalibr",
            d.path().join("g.yaml").to_str().unwrap(),
            "-q",
        ],
    );
    assert!(err.contains("accelerometer channels"), "{err}");
    assert!(!d.path().join("g.yaml").exists() && !d.path().join("g.csv").exists());
}

/// `allan` on the shared ADIS16405 recording: six channels, 100 Hz, oadev, and `extra`.
fn adis_oadev(extra: &[&str]) -> std::process::Output {
    let file = shared().join("data/allan/adis_16405_imu1.csv.gz");
    let mut args = vec![
        file.to_str().unwrap(),
        "--columns",
        "gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z",
        "--rate",
        "100",
        "--kind",
        "oadev",
    ];
    args.extend(extra);
    run_ok("allan", &args)
}
