//! `import`: the ROS 2 fixture (written by the official MCAP writer for Python,
//! pipelines/ros2-fixture.sh) round-trips exactly, and each bad input is refused in one line.

use crate::util::*;
use nlos_io::Table;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    repo().join("tests/data/ros2").join(name)
}

const TOPICS: &[&str] = &[
    "--imu",
    "/mobile/imu",
    "--mag",
    "/mobile/mag",
    "--pressure",
    "/mobile/pressure",
    "--temperature",
    "/mobile/temperature",
    "--ref-mag",
    "/ref/mag",
    "--ref-pressure",
    "/ref/pressure",
    "--ref-temperature",
    "/ref/temperature",
];

/// `import` with the fixture's topics; a topic flag in `extra` replaces the fixture's.
fn import(input: &Path, campaign: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        input.to_str().unwrap(),
        "--campaign",
        campaign.to_str().unwrap(),
    ];
    for pair in TOPICS.chunks(2) {
        if !extra.contains(&pair[0]) {
            args.extend(pair);
        }
    }
    args.extend(extra);
    run("import", &args)
}

/// Every value, column and row order against what the Python writer wrote (its repr of each
/// double, read back exactly).
fn assert_same(got: &Table, want: &Table, what: &str) {
    assert_eq!(got.names, want.names, "{what}: columns");
    assert_eq!(got.nrows(), want.nrows(), "{what}: rows");
    for c in &want.names {
        let (g, w) = (got.f64s(c).unwrap(), want.f64s(c).unwrap());
        for i in 0..w.len() {
            assert!(
                g[i] == w[i],
                "{what} row {i} column {c}: {} vs {}",
                g[i],
                w[i]
            );
        }
    }
}

#[test]
fn import_round_trips_the_ros2_fixture_exactly_and_reports_what_it_left_out() {
    let d = tempfile::tempdir().unwrap();
    let c = d.path().join("c");
    let o = import(&fixture("imu.mcap"), &c, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (table, expected) in [
        ("imu_mobile.parquet", "expected_imu_mobile.csv"),
        ("imu_ref.parquet", "expected_imu_ref.csv"),
    ] {
        let got = Table::read(&c.join("raw").join(table)).unwrap();
        let want = Table::read(&fixture(expected)).unwrap();
        assert_same(&got, &want, table);
    }
    let log = String::from_utf8_lossy(&o.stderr);
    assert_eq!(log.lines().count(), 2, "{log}");
    for part in [
        "789 rows",
        "1 duplicate stamp(s) dropped, 0 with other values",
        "1 stamp(s) without a `/mobile/mag` message left out",
        "the longest 0.055 s",
        "197 rows",
    ] {
        assert!(log.contains(part), "`{part}` not in {log}");
    }
    // the same topics from a mapping file; the tables exist now: refused without --force
    let map = d.path().join("topics.toml");
    std::fs::write(
        &map,
        "[mobile]\nimu = \"/mobile/imu\"\nmag = \"/mobile/mag\"\npressure = \"/mobile/pressure\"\ntemperature = \"/mobile/temperature\"\n",
    )
    .unwrap();
    let by_file = |extra: &[&str]| {
        let mut args = vec![
            fixture("imu.mcap").to_str().unwrap().to_string(),
            "--campaign".into(),
            c.to_str().unwrap().into(),
            "--topics".into(),
            map.to_str().unwrap().into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        run("import", &a)
    };
    let o = by_file(&[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    let o = by_file(&["--force", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got = Table::read(&c.join("raw/imu_mobile.parquet")).unwrap();
    assert_same(
        &got,
        &Table::read(&fixture("expected_imu_mobile.csv")).unwrap(),
        "by file",
    );
    // --stamp log: the recorder's times, 0.7 ms after each Imu stamp (the fixture's log delay)
    let l = d.path().join("l");
    let o = import(&fixture("imu.mcap"), &l, &["--stamp", "log", "-q"]);
    let err = String::from_utf8_lossy(&o.stderr);
    // each topic was logged at its own delay: no log time has a message on every topic
    assert!(
        !o.status.success() && err.contains("no stamp has a message on every topic"),
        "{err}"
    );
}

#[test]
fn import_refuses_each_bad_input_in_one_line_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixture("imu.mcap")).unwrap();
    let not_mcap = d.path().join("not.mcap");
    std::fs::write(&not_mcap, b"t,acc_x\n0,1\n").unwrap();
    let truncated = d.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let empty = d.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let cases: Vec<(PathBuf, Vec<&str>, &str)> = vec![
        (not_mcap, vec![], "not a readable MCAP file"),
        (truncated.clone(), vec![], "not a readable MCAP file"),
        (empty, vec![], "not a readable MCAP file"),
        (
            fixture("imu.mcap"),
            vec!["--imu", "/nowhere"],
            "no topic `/nowhere` (the file has",
        ),
        (
            fixture("imu.mcap"),
            vec!["--imu", "/chatter"],
            "carries std_msgs/msg/String",
        ),
        (
            fixture("imu.mcap"),
            vec!["--mag", "/mobile/imu"],
            "not sensor_msgs/msg/MagneticField",
        ),
        (d.path().join("missing.mcap"), vec![], "cannot read"),
    ];
    for (i, (input, extra, want)) in cases.iter().enumerate() {
        let c = d.path().join(format!("c{i}"));
        let o = import(input, &c, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "case {i}: {err}");
        assert_eq!(err.lines().count(), 1, "case {i}: {err}");
        assert!(
            err.starts_with("import: error: ") && err.contains(want),
            "case {i}: {err}"
        );
        assert!(!c.join("raw").exists(), "case {i}: wrote {}", c.display());
    }
    // a topic not named at all
    let c = d.path().join("unnamed");
    let err = run_err(
        "import",
        &[
            fixture("imu.mcap").to_str().unwrap(),
            "--campaign",
            c.to_str().unwrap(),
            "--imu",
            "/mobile/imu",
        ],
    );
    assert!(
        err.contains("sensor_msgs/msg/MagneticField topic is not named"),
        "{err}"
    );
}

#[test]
fn import_help_shows_a_worked_example() {
    let o = run("import", &["--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("Example:") && text.contains("--ref-mag"),
        "{text}"
    );
}
