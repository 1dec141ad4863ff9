//! Campaigns without truth (issue 23): the start heading from the data, no estimator reading
//! truth/, sync pairing the camera's one start and stop with a detector that sees many, gentle
//! starts, and the recorded campaigns of ../shared/recorded.

use crate::util::*;
use nlos_core::rotation::{wrap_pi, yaw_of};
use nlos_io::Table;
use std::path::{Path, PathBuf};

/// A track's (t, x, y, yaw).
fn track(p: &Path) -> [Vec<f64>; 4] {
    let t = Table::read(p).unwrap();
    let f = |c: &str| t.f64s(c).unwrap();
    let q: Vec<f64> = {
        let (q0, q1, q2, q3) = (f("q0"), f("q1"), f("q2"), f("q3"));
        (0..q0.len())
            .map(|i| yaw_of(&nalgebra::Vector4::new(q0[i], q1[i], q2[i], q3[i])))
            .collect()
    };
    [f("t"), f("x"), f("y"), q]
}

/// The time at which the truth has driven `metres`.
fn after_metres(truth: &[Vec<f64>; 4], metres: f64) -> f64 {
    let mut s = 0.0;
    for i in 1..truth[0].len() {
        s += (truth[1][i] - truth[1][i - 1]).hypot(truth[2][i] - truth[2][i - 1]);
        if s >= metres {
            return truth[0][i];
        }
    }
    panic!("the truth drives less than {metres} m");
}

/// The yaw of a track at `t` (the nearest sample).
fn yaw_at(tr: &[Vec<f64>; 4], t: f64) -> f64 {
    let i = tr[0].partition_point(|&x| x < t).min(tr[0].len() - 1);
    tr[3][i]
}

#[test]
fn the_start_heading_is_found_from_the_data() {
    // routes 2 and 3 first drive away from the route's second point: the old guess was ~70° off
    let d = tempfile::tempdir().unwrap();
    for name in ["t2", "t3"] {
        let dir = simulate(d.path(), name);
        let c = dir.to_str().unwrap();
        // the truth moved away: nothing the estimators could read
        let truth_dir = d.path().join(format!("{name}-truth"));
        std::fs::rename(dir.join("truth"), &truth_dir).unwrap();
        run_ok("sync", &[c, "-q"]);
        let truth = track(&truth_dir.join("trajectory.parquet"));
        let t20 = after_metres(&truth, 20.0);
        for method in ["dr", "uwb"] {
            let o = run_ok("fuse", &[c, "--method", method]);
            let log = String::from_utf8_lossy(&o.stderr);
            assert!(log.contains("found from the first"), "{log}");
            let tr = track(&dir.join(format!("fuse/{method}.parquet")));
            let err = wrap_pi(yaw_at(&tr, t20) - yaw_at(&truth, t20)).to_degrees();
            eprintln!("{name} {method}: heading error after 20 m {err:+.2}°");
            assert!(err.abs() <= 3.0, "{name} {method}: {err}°");
        }
    }
}

/// Every table of `a`'s products equals `b`'s by value.
fn same_products(a: &Path, b: &Path) {
    for sub in ["synced", "milps", "fuse"] {
        let mut n = 0;
        for e in std::fs::read_dir(a.join(sub)).unwrap() {
            let p = e.unwrap().path();
            let ext = p.extension().and_then(|x| x.to_str()).unwrap_or("");
            if !["parquet", "csv"].contains(&ext) {
                continue;
            }
            let q = b.join(sub).join(p.file_name().unwrap());
            let (ta, tb) = (Table::read(&p).unwrap(), Table::read(&q).unwrap());
            assert_eq!(ta.names, tb.names, "{}", p.display());
            assert_eq!(ta.columns, tb.columns, "{} differs", p.display());
            n += 1;
        }
        assert!(n > 0, "{sub}: no tables");
    }
}

#[test]
fn no_estimator_reads_the_truth() {
    let d = tempfile::tempdir().unwrap();
    let a = simulate_synced_milps(d.path(), "t2");
    let b = d.path().join("t2-garbled");
    std::fs::create_dir_all(&b).unwrap();
    for sub in ["campaign.toml", "raw", "truth"] {
        let st = std::process::Command::new("cp")
            .args(["-r", a.join(sub).to_str().unwrap(), b.to_str().unwrap()])
            .status()
            .unwrap();
        assert!(st.success());
    }
    // every truth file unreadable as what it claims to be
    for e in std::fs::read_dir(b.join("truth")).unwrap() {
        std::fs::write(e.unwrap().path(), "not the truth").unwrap();
    }
    run_ok("sync", &[b.to_str().unwrap(), "-q"]);
    milps_extract(&b);
    for dir in [&a, &b] {
        let c = dir.to_str().unwrap();
        run_ok("fuse", &[c, "--method", "dr", "-q"]);
        run_ok("fuse", &[c, "--method", "uwb", "--smooth", "-q"]);
        run_ok("fuse", &[c, "--method", "milps", "-q"]);
    }
    same_products(&a, &b);
}

/// The clock error of `clock` over `file`'s span against truth/clocks.csv, s.
fn clock_error(dir: &Path, clock: &str, file: &str) -> f64 {
    let models = |p: &Path| {
        let t = Table::read(p).unwrap();
        let (c, o, d) = (
            t.strs("clock").unwrap(),
            t.f64s("offset_s").unwrap(),
            t.f64s("drift_ppm").unwrap(),
        );
        let i = c.iter().position(|x| x == clock).unwrap();
        (o[i], d[i])
    };
    let (got, truth) = (
        models(&dir.join("synced/clock_models.csv")),
        models(&dir.join("truth/clocks.csv")),
    );
    let t = Table::read(&dir.join(file)).unwrap().f64s("t").unwrap();
    let (a, b) = (t[0], t[t.len() - 1]);
    (0..=20)
        .map(|k| a + (b - a) * k as f64 / 20.0)
        .map(|x| {
            let m = |m: (f64, f64)| m.0 + (1.0 + m.1 * 1e-6) * x;
            (m(got) - m(truth)).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn sync_pairs_one_camera_start_and_stop_with_many_detected() {
    // a halt after each lap that the camera did not mark: the IMU shows more starts and stops
    let d = tempfile::tempdir().unwrap();
    let dir = variant(d.path(), "t1", "t1h", "[motion]\nstop_after_lap_s = 8.0\n");
    let p = dir.join("raw/camera_events.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let kind = |l: &str| l.split(',').nth(2).unwrap_or("").to_string();
    let first_start = lines
        .iter()
        .position(|l| kind(l) == "motion_start")
        .unwrap();
    let last_stop = lines
        .iter()
        .rposition(|l| kind(l) == "motion_stop")
        .unwrap();
    let kept: Vec<&str> = lines
        .iter()
        .enumerate()
        .filter(|(i, l)| !kind(l).starts_with("motion") || *i == first_start || *i == last_stop)
        .map(|(_, l)| *l)
        .collect();
    assert!(kept.len() < lines.len(), "the variant has no halt");
    std::fs::write(&p, kept.join("\n") + "\n").unwrap();
    let o = run_ok("sync", &[dir.to_str().unwrap(), "-q"]);
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(
        log.contains("the first start and the last stop paired"),
        "{log}"
    );
    for (clock, file) in [
        ("imu_mobile", "raw/imu_mobile.parquet"),
        ("imu_ref", "raw/imu_ref.parquet"),
    ] {
        let e = clock_error(&dir, clock, file);
        eprintln!("{clock}: mapping error {:.2} ms", e * 1e3);
        assert!(e <= 0.010, "{clock}: {e} s");
    }
}

/// `evaluate` the tracks into the campaign's eval/; their xy MQA, in order.
fn xy_of(dir: &Path, tracks: &[&Path]) -> Vec<f64> {
    let mut args = vec![dir.to_str().unwrap(), "-q", "--plots", "png"];
    for t in tracks {
        args.extend(["--track", t.to_str().unwrap()]);
    }
    run_ok("evaluate", &args);
    Table::read(&dir.join("eval/summary.csv"))
        .unwrap()
        .f64s("mqa_xy_m")
        .unwrap()
}

/// Sync a simulated campaign and run its DR with the defaults and with `switch` (a fuse config
/// in `d`): their xy MQA.
fn dr_with_and_without(d: &Path, dir: &Path, switch: &str) -> (f64, f64) {
    let c = dir.to_str().unwrap();
    run_ok("sync", &[c, "-q"]);
    run_ok("fuse", &[c, "--method", "dr", "-q"]);
    let cfg = d.join("switch.toml");
    std::fs::write(&cfg, switch).unwrap();
    let other = d.join("switched.parquet");
    let (s, o) = (cfg.to_str().unwrap(), other.to_str().unwrap());
    run_ok(
        "fuse",
        &[c, "--method", "dr", "-q", "--config", s, "--out", o],
    );
    let xy = xy_of(dir, &[&dir.join("fuse/dr.parquet"), &other]);
    (xy[0], xy[1])
}

#[test]
fn gentle_starts_and_stops_keep_the_dead_reckoning_in_the_seeds_band() {
    // starts and stops of 0.5 m/s², below Table 5.1's ε = 0.8 m/s²: without the gentle-start
    // extraction the DR sat at zero speed (xy 15.7 m)
    let d = tempfile::tempdir().unwrap();
    let dir = variant(
        d.path(),
        "t1",
        "t1g",
        "[motion]\nmax_accel_mps2 = 0.5\nbrake_mps2 = 0.5\n",
    );
    let off = "[dr]\nstart_acc_eps_mps2 = 0.0\n";
    let (ours, seed_only) = dr_with_and_without(d.path(), &dir, off);
    eprintln!("gentle t1: DR xy {ours:.2} m, with the seed's extraction alone {seed_only:.2} m");
    // the seed's worst DR (Tables 7.6–7.9) is 5.5 m
    assert!(ours <= 5.5, "DR {ours} m");
    assert!(
        seed_only > 2.0 * ours,
        "the seed's extraction alone: {seed_only} m"
    );
}

/// A writable copy of ../shared/recorded in `dir`; returns its path.
fn copy_recorded(dir: &Path) -> PathBuf {
    let src = shared().join("recorded");
    assert!(
        src.join("README.md").exists(),
        "{}: the recorded campaigns are missing",
        src.display()
    );
    let st = std::process::Command::new("cp")
        .args(["-r", src.to_str().unwrap(), dir.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
    let root = dir.join("recorded");
    let _ = std::process::Command::new("chmod")
        .args(["-R", "u+w", root.to_str().unwrap()])
        .status();
    root
}

/// After rec2's ZUPT stop IMU/MILPS drifted, then rejected the cycles that would have corrected
/// it and sat 10–14 m off for minutes (issue 24's failure 5; `integrity.max_rejected = 0` is
/// the filter without the lock watch). The loss must be found, said in one warning line and in
/// the diag table, and recovered from, in the smoothed track too.
#[test]
fn the_lost_milps_lock_after_rec2s_stop_is_found_and_recovered() {
    let d = tempfile::tempdir().unwrap();
    let dir = copy_recorded(d.path()).join("rec2");
    let c = dir.to_str().unwrap();
    run_ok("sync", &[c, "-q"]);
    milps_extract(&dir);
    let o = run_ok("fuse", &[c, "--method", "milps", "--smooth", "-q"]);
    let warn = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = warn.lines().filter(|l| l.contains("lost lock")).collect();
    assert_eq!(lines.len(), 1, "one warning line: {warn}");
    assert!(
        lines[0].starts_with("fuse: warning: milps: lost lock"),
        "{}",
        lines[0]
    );
    let diag = Table::read(&dir.join("fuse/milps-diag.csv")).unwrap();
    let relock = diag
        .strs("lock")
        .unwrap()
        .iter()
        .filter(|l| *l == "relock")
        .count();
    assert!(relock > 0, "no relock rows in the diag table");
    let off = d.path().join("off.toml");
    std::fs::write(&off, "[integrity]\nmax_rejected = 0\n").unwrap();
    let unwatched = d.path().join("unwatched.parquet");
    let (f, u) = (off.to_str().unwrap(), unwatched.to_str().unwrap());
    run_ok(
        "fuse",
        &[
            c, "--method", "milps", "--smooth", "-q", "--config", f, "--out", u,
        ],
    );
    let smoothed = dir.join("fuse/milps+smooth.parquet");
    let xy = xy_of(
        &dir,
        &[&smoothed, &d.path().join("unwatched+smooth.parquet")],
    );
    eprintln!(
        "rec2 IMU/MILPS smoothed: {:.3} m with the lock watched ({relock} relock updates), {:.3} m without",
        xy[0], xy[1]
    );
    // issue 24: IMU/MILPS smoothed ≤ 0.6 m on every recorded campaign (the seed's best 0.62 m)
    assert!(xy[0] <= 0.6, "IMU/MILPS smoothed {} m", xy[0]);
    assert!(xy[1] > 2.0, "without the watch: {} m", xy[1]);
}

/// The recorded campaigns of ../shared/recorded: the chain without truth, scored at the
/// camera's crossings.
#[test]
fn recorded_campaigns_run_without_truth() {
    let d = tempfile::tempdir().unwrap();
    let root = copy_recorded(d.path());
    for name in ["rec1r", "rec2", "rec3"] {
        let dir = root.join(name);
        let c = dir.to_str().unwrap();
        run_ok("sync", &[c, "-q"]);
        run_ok("fuse", &[c, "--method", "dr", "-q"]);
        run_ok("fuse", &[c, "--method", "uwb", "--smooth", "-q"]);
        run_ok("evaluate", &[c, "-q", "--plots", "png"]);
        let s = Table::read(&dir.join("eval/summary.csv")).unwrap();
        let (runs, xy) = (s.strs("run").unwrap(), s.f64s("mqa_xy_m").unwrap());
        let get = |r: &str| xy[runs.iter().position(|x| x == r).unwrap()];
        let (dr, uwb) = (get("dr"), get("uwb+smooth"));
        eprintln!("{name}: DR {dr:.3} m, IMU/UWB smoothed {uwb:.3} m");
        // the seed's worst DR is 5.5 m and its best IMU/UWB 0.72 m; before the roll test
        // (dr.roll_evidence) IMU/UWB smoothed was 0.80, 0.59, 0.05 m and the DR 3.37, 2.05, 2.25 m
        assert!(dr <= 5.5, "{name}: DR {dr} m");
        assert!(uwb <= 0.5, "{name}: IMU/UWB smoothed {uwb} m");
    }
}

/// A platform driven down the ramps (the recorded campaigns' habit) instead of rolling (5.44):
/// with the seed's rule (roll whenever the ramp is steeper than α_max, `dr.roll_evidence = 0`)
/// the DR reaches 2 m/s on every ramp and the IMU/UWB filter loses the track for good.
#[test]
fn a_platform_driven_down_the_ramps_is_not_taken_to_roll() {
    let d = tempfile::tempdir().unwrap();
    let dir = variant(d.path(), "t1", "t1d", "[motion]\ndownhill = \"driven\"\n");
    let c = dir.to_str().unwrap();
    run_ok("sync", &[c, "-q"]);
    let seed = d.path().join("seed.toml");
    std::fs::write(&seed, "[dr]\nroll_evidence = 0.0\n").unwrap();
    let mut tracks = Vec::new();
    for (method, cfg) in [
        ("dr", None),
        ("uwb", None),
        ("dr", Some(&seed)),
        ("uwb", Some(&seed)),
    ] {
        let tag = if cfg.is_some() { "seed" } else { "ours" };
        let out = d.path().join(format!("{method}-{tag}.parquet"));
        let mut args = vec![c, "--method", method, "-q", "--out", out.to_str().unwrap()];
        if method == "uwb" {
            args.push("--smooth");
        }
        if let Some(p) = cfg {
            args.extend(["--config", p.to_str().unwrap()]);
        }
        run_ok("fuse", &args);
        tracks.push(if method == "uwb" {
            d.path().join(format!("{method}-{tag}+smooth.parquet"))
        } else {
            out
        });
    }
    let tracks: Vec<&Path> = tracks.iter().map(|t| t.as_path()).collect();
    let xy = xy_of(&dir, &tracks);
    eprintln!(
        "driven downhill t1: DR {:.2} m, IMU/UWB smoothed {:.3} m; rolling always: {:.2} m, {:.2} m",
        xy[0], xy[1], xy[2], xy[3]
    );
    assert!(xy[0] <= 5.5, "DR {} m", xy[0]);
    assert!(xy[1] <= 0.3, "IMU/UWB smoothed {} m", xy[1]);
    assert!(xy[2] > 2.0 * xy[0], "DR rolling always: {} m", xy[2]);
    assert!(xy[3] > 1.0, "IMU/UWB smoothed rolling always: {} m", xy[3]);
}

/// A slow platform (0.33 m/s) whose driver slows before each uphill ramp creeps onto it at the
/// crawl of (5.46): the pitch turns at about 3 °/s, below the extraction's 5 °/s. With the seed's
/// tilt from the extracted rates (`dr.tilt_smoothed_rates = false`) gravity stayed in the
/// forward acceleration and the DR ran away by kilometres (make generalize found it).
#[test]
fn a_platform_creeping_onto_a_ramp_keeps_its_tilt() {
    let d = tempfile::tempdir().unwrap();
    let dir = variant(
        d.path(),
        "t1",
        "t1c",
        "[motion]\nspeed_mps = 0.33\nramp_lookahead_m = 0.9\n",
    );
    let seed = "[dr]\ntilt_smoothed_rates = false\n";
    let (ours, seed_tilt) = dr_with_and_without(d.path(), &dir, seed);
    eprintln!("creeping onto the ramps: DR {ours:.2} m, with the seed's tilt {seed_tilt:.1} m");
    assert!(ours <= 10.0, "DR {ours} m");
    assert!(seed_tilt > 100.0, "the seed's tilt: {seed_tilt} m");
}

/// make generalize's t1v15 (`simulate --vary 1015`): a slow platform (0.39 m/s) in wide curves
/// (0.94 m) with strong vibration (×1.6 at 35 Hz), rolling down the ramps; its DR was 17.5 m. Three
/// rules of `dr` keep the speed: the curve's samples chosen by the rate (`curve_select =
/// "predicted"`; chosen by the measured lateral acceleration, which sits at its 0.15 m/s²
/// threshold, the noise-lifted ones made the curve's speed 18 % high), a model's speed along the
/// body axis (`speed_along_body`) and the vertical peak at a ramp's foot not integrated
/// (`exit_hold_z`): without them 0.55 instead of 0.39 m/s followed each roll.
#[test]
fn a_slow_platform_keeps_its_speed_through_wide_curves_and_ramp_feet() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("t1v15");
    let cfg = config("campaigns/t1.toml");
    let (c, o) = (cfg.to_str().unwrap(), dir.to_str().unwrap());
    run_ok(
        "simulate",
        &["--config", c, "--out", o, "--vary", "1015", "-q"],
    );
    let seed = "[dr]\ncurve_select = \"measured\"\nspeed_along_body = false\nexit_hold_z = false\n";
    let (ours, seed_rules) = dr_with_and_without(d.path(), &dir, seed);
    eprintln!("t1v15: DR {ours:.2} m, with the seed's curve and speed rules {seed_rules:.2} m");
    // the seed's worst DR (Tables 7.6–7.9) is 5.5 m
    assert!(ours <= 5.5, "DR {ours} m");
    assert!(seed_rules > 2.0 * ours, "the seed's rules: {seed_rules} m");
}

/// The start searches a campaign's runs keep (`fuse/.start-search/*.txt`).
fn kept_searches(fuse: &Path) -> Vec<PathBuf> {
    files_with_ext(&fuse.join(".start-search"), "txt")
}

/// The start line of a fuse log.
fn start_line(o: &std::process::Output) -> String {
    let log = String::from_utf8_lossy(&o.stderr).to_string();
    let at = log.find("start from").expect("a start line");
    log[at..].split(';').next().unwrap().to_string()
}

#[test]
fn a_campaigns_runs_share_one_start_search_and_get_the_same_tracks() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced(d.path(), "t1");
    let c = dir.to_str().unwrap();
    let fuse = dir.join("fuse");
    let first = run_ok("fuse", &[c, "--method", "dr"]);
    let kept = kept_searches(&fuse);
    assert_eq!(kept.len(), 1, "{kept:?}");
    let dr = Table::read(&fuse.join("dr.parquet")).unwrap();
    // strapdown searches the same readings with the same settings: the kept search serves it
    let o = run_ok("fuse", &[c, "--method", "strapdown"]);
    assert_eq!(start_line(&o), start_line(&first));
    assert_eq!(kept_searches(&fuse), kept);
    // the UWB filter scores the same UWB slots: the same search
    let o = run_ok("fuse", &[c, "--method", "uwb"]);
    assert_eq!(start_line(&o), start_line(&first));
    assert_eq!(kept_searches(&fuse), kept);
    // other settings, another search: a second one is kept
    let route3 = config("fuse-route3.toml");
    run_ok(
        "fuse",
        &[c, "--method", "dr", "--config", route3.to_str().unwrap()],
    );
    assert_eq!(kept_searches(&fuse).len(), 2);
    // with every search gone the run searches again and writes the same track; what another
    // build of fuse kept is removed then
    std::fs::remove_dir_all(fuse.join(".start-search")).unwrap();
    std::fs::create_dir(fuse.join(".start-search")).unwrap();
    let stale = fuse.join(".start-search/1234abcd-0123456789abcdef.txt");
    std::fs::write(&stale, "kept by another build").unwrap();
    let again = run_ok("fuse", &[c, "--method", "dr"]);
    assert!(!stale.exists(), "another build's search is removed");
    assert_eq!(start_line(&again), start_line(&first));
    let dr2 = Table::read(&fuse.join("dr.parquet")).unwrap();
    assert_eq!(dr.columns, dr2.columns);
    // the kept search is what a run reads: a heading written into it is the start taken
    let kept = kept_searches(&fuse);
    let text = std::fs::read_to_string(&kept[0]).unwrap();
    let (_, rest) = text.split_once(' ').unwrap();
    let yaw = format!("{:016x}", 0.5f64.to_bits());
    std::fs::write(&kept[0], format!("{yaw} {rest}")).unwrap();
    let o = run_ok("fuse", &[c, "--method", "dr"]);
    assert!(
        start_line(&o).contains("heading 28.6°"),
        "{}",
        start_line(&o)
    );
    // a spoilt file is no cache: the search runs again and is kept afresh
    std::fs::write(&kept[0], "spoilt").unwrap();
    let o = run_ok("fuse", &[c, "--method", "dr"]);
    assert_eq!(start_line(&o), start_line(&first));
    assert_ne!(std::fs::read_to_string(&kept[0]).unwrap(), "spoilt");
    // the kept searches are fuse's: simulating the campaign afresh replaces them with it
    let cfg = config("campaigns/t1.toml");
    run_ok(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            c,
            "--force",
            "--quiet",
        ],
    );
    assert!(kept_searches(&fuse).is_empty());
}
