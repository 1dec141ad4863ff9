//! `sync`: recovered clocks against `truth/clocks.csv`, flagged ties, missing events.

use crate::util::*;
use nlos_io::Table;
use std::collections::HashMap;
use std::path::Path;

fn models(path: &Path) -> HashMap<String, (f64, f64)> {
    let t = Table::read(path).unwrap();
    let (c, o, d) = (
        t.strs("clock").unwrap(),
        t.f64s("offset_s").unwrap(),
        t.f64s("drift_ppm").unwrap(),
    );
    (0..c.len()).map(|i| (c[i].clone(), (o[i], d[i]))).collect()
}

/// The bound sync states for the UWB clock.
fn uwb_bound(path: &Path) -> f64 {
    let t = Table::read(path).unwrap();
    let (c, b) = (
        t.strs("clock").unwrap(),
        t.f64s_with_nan("bound_s").unwrap(),
    );
    b[c.iter().position(|c| c == "uwb").unwrap()]
}

fn to_ref(m: (f64, f64), t: f64) -> f64 {
    m.0 + (1.0 + m.1 * 1e-6) * t
}

#[test]
fn recovered_clocks_match_the_truth() {
    let d = tempfile::tempdir().unwrap();
    // t3: the gyro z-rate is corrupted with noise (seed 7.4.3), rest must still be found
    for name in ["t1", "t2", "t3"] {
        let dir = simulate(d.path(), name);
        let o = run_ok("sync", &[dir.to_str().unwrap(), "-q"]);
        assert!(String::from_utf8_lossy(&o.stdout).contains("imu_mobile"));
        let got = models(&dir.join("synced/clock_models.csv"));
        let truth = models(&dir.join("truth/clocks.csv"));
        // the time error over each stream's own span
        let span = |file: &str| -> (f64, f64) {
            let t = Table::read(&dir.join(file)).unwrap();
            let v: Vec<f64> = if t.has("t") {
                t.f64s("t").unwrap()
            } else {
                t.i64s("slot")
                    .unwrap()
                    .iter()
                    .map(|&s| s as f64 * 0.027)
                    .collect()
            };
            (v[0], v[v.len() - 1])
        };
        // the UWB drift rests on six screen bursts: route 3 records 312 s instead of 467–661 s
        let uwb_drift = if name == "t3" { 10.0 } else { 5.0 };
        for (clock, file, max_drift_err) in [
            ("imu_mobile", "raw/imu_mobile.parquet", 3.0),
            ("imu_ref", "raw/imu_ref.parquet", 3.0),
            ("uwb", "raw/uwb.csv", uwb_drift),
        ] {
            let (a, b) = span(file);
            let err = (0..=20)
                .map(|k| a + (b - a) * k as f64 / 20.0)
                .map(|t| (to_ref(got[clock], t) - to_ref(truth[clock], t)).abs())
                .fold(0.0f64, f64::max);
            let derr = (got[clock].1 - truth[clock].1).abs();
            eprintln!("{name} {clock}: max time error over the recording {:.2} ms, drift error {derr:.2} ppm", err * 1e3);
            // the camera's frame resolution is ±17 ms
            assert!(err < 0.017, "{name} {clock}: {err} s");
            if clock == "uwb" {
                // the screen's slots bound the clock: the truth lies within what sync states
                let bound = uwb_bound(&dir.join("synced/clock_models.csv"));
                eprintln!("{name} uwb: bound {:.2} ms", bound * 1e3);
                assert!(
                    bound.is_finite() && err <= bound,
                    "{name} uwb: {err} s beyond the bound {bound} s"
                );
            }
            assert!(
                derr < max_drift_err,
                "{name} {clock}: drift {} vs {}",
                got[clock].1,
                truth[clock].1
            );
        }
        // every stream rewritten onto the reference clock
        let imu = Table::read(&dir.join("synced/imu_mobile.parquet"))
            .unwrap()
            .f64s("t")
            .unwrap();
        assert!(imu[0] >= -0.02 && imu[0] < 0.03, "{}", imu[0]);
        let uwb = Table::read(&dir.join("synced/uwb.csv")).unwrap();
        assert_eq!(&uwb.names[..2], &["t", "slot"]);
        assert!(
            dir.join("synced/report.md").exists()
                && dir.join("synced/ties.csv").exists()
                && dir.join("synced/camera_events.csv").exists()
        );
    }
}

#[test]
fn a_corrupted_tie_is_flagged_and_missing_events_are_handled() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let ev = dir.join("raw/camera_events.csv");
    let text = std::fs::read_to_string(&ev).unwrap();
    // one screen reading off by five slots (135 ms)
    let lines: Vec<&str> = text.lines().collect();
    let i = lines
        .iter()
        .position(|l| l.contains(",uwb_screen,"))
        .unwrap();
    let f: Vec<&str> = lines[i].split(',').collect();
    let bad = format!(
        "{},{},{},{}",
        f[0],
        f[1],
        f[2],
        f[3].parse::<i64>().unwrap() + 5
    );
    let corrupted: String = lines
        .iter()
        .enumerate()
        .map(|(k, l)| if k == i { bad.clone() } else { l.to_string() } + "\n")
        .collect();
    std::fs::write(&ev, &corrupted).unwrap();
    run_ok("sync", &[dir.to_str().unwrap(), "-q"]);
    let ties = Table::read(&dir.join("synced/ties.csv")).unwrap();
    let (clock, flagged) = (ties.strs("clock").unwrap(), ties.strs("flagged").unwrap());
    let n = (0..clock.len())
        .filter(|&k| clock[k] == "uwb" && flagged[k] == "true")
        .count();
    assert_eq!(n, 1, "the corrupted reading is flagged");
    assert!(std::fs::read_to_string(dir.join("synced/report.md"))
        .unwrap()
        .contains("flagged, left out"));
    // no screen readings after the run: offset only, with a warning
    let before: String = text
        .lines()
        .filter(|l| {
            !(l.contains(",uwb_screen,")
                && l.split(',').nth(1).unwrap().parse::<f64>().unwrap() > 100.0)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&ev, &before).unwrap();
    let o = run_ok("sync", &[dir.to_str().unwrap(), "-q"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("warning: uwb") && err.contains("offset only"),
        "{err}"
    );
    assert_eq!(models(&dir.join("synced/clock_models.csv"))["uwb"].1, 0.0);
    // no screen readings at all: no model can be formed
    let none: String = text
        .lines()
        .filter(|l| !l.contains(",uwb_screen,"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&ev, &none).unwrap();
    let e = run_err("sync", &[dir.to_str().unwrap()]);
    assert!(e.contains("no uwb_screen events"), "{e}");
    // events out of order
    let mut rows: Vec<&str> = text.lines().collect();
    rows.swap(3, 8);
    std::fs::write(&ev, rows.join("\n") + "\n").unwrap();
    let e = run_err("sync", &[dir.to_str().unwrap()]);
    assert!(e.contains("frame order"), "{e}");
}

/// Set every value of the f64 columns `cols` of the table at `p` to `v`.
fn flatten(p: &Path, cols: &[&str], v: f64) {
    edit_table(p, |t| {
        for (name, c) in t.names.iter().zip(t.columns.iter_mut()) {
            if let (true, nlos_io::Column::F64(c)) = (cols.contains(&name.as_str()), c) {
                c.fill(v);
            }
        }
    });
}

#[test]
fn a_stream_that_cannot_be_tied_stops_the_run_and_the_mobile_streams_error_comes_first() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    let c = dir.to_str().unwrap();
    let (mobile, reference) = (
        dir.join("raw/imu_mobile.parquet"),
        dir.join("raw/imu_ref.parquet"),
    );
    let ref_copy = d.path().join("imu_ref.parquet");
    std::fs::copy(&reference, &ref_copy).unwrap();
    // the reference's field flat: no coil flip to tie it by (the mobile stream is tied beside it)
    flatten(&reference, &["mag_x", "mag_y", "mag_z"], 1.0);
    let err = run_err("sync", &[c, "-q"]);
    assert!(
        err.contains("imu_ref.parquet") && err.contains("no coil flips"),
        "{err}"
    );
    let entries = || -> Vec<String> {
        let names = std::fs::read_dir(&dir).unwrap();
        let mut v: Vec<String> = (names.map(|e| e.unwrap().file_name()))
            .map(|n| n.to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let before = entries();
    let staged = before.iter().any(|n| n.starts_with("synced"));
    assert!(!staged, "a failed run leaves nothing staged: {before:?}");
    // the mobile stream at rest throughout as well: its error is the one told
    flatten(
        &mobile,
        &["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"],
        0.0,
    );
    let both = run_err("sync", &[c, "-q"]);
    assert!(
        both.contains("imu_mobile.parquet") && !both.contains("imu_ref"),
        "{both}"
    );
    // the reference whole again: the same error
    std::fs::copy(&ref_copy, &reference).unwrap();
    assert_eq!(run_err("sync", &[c, "-q"]), both);
    assert_eq!(entries(), before);
}
