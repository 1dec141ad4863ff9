//! The tools read long streams a row group at a time (Parquet) or whole (CSV): the results must
//! not depend on where the batches are cut. A campaign of 280 000 IMU samples (two row groups)
//! run from its Parquet files and from CSV copies of them (one batch) gives the same tables.

use crate::util::*;
use nlos_io::Table;
use std::path::Path;

/// A CSV copy of a table beside it (`<stem>.csv`).
fn csv_copy(p: &Path) -> String {
    let out = p.with_extension("csv");
    Table::read(p)
        .unwrap()
        .write(
            &out,
            &nlos_io::provenance::Provenance::now("test", "0", vec![]),
        )
        .unwrap();
    out.to_str().unwrap().to_string()
}

fn same_tables(a: &Path, b: &Path, min_rows: usize) {
    let (x, y) = (Table::read(a).unwrap(), Table::read(b).unwrap());
    assert_eq!(x.names, y.names, "{} vs {}", a.display(), b.display());
    assert!(x.nrows() >= min_rows, "{}: {} rows", a.display(), x.nrows());
    assert!(
        x.columns == y.columns,
        "{} and {} differ",
        a.display(),
        b.display()
    );
}

#[test]
fn results_do_not_depend_on_where_the_row_groups_are_cut() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config("campaigns/t1.toml"))
        .unwrap()
        .replace(
            "../testfield.toml",
            config("testfield.toml").to_str().unwrap(),
        )
        .replacen("\nname = \"t1\"", "\nname = \"t1\"\nlaps = 6", 1);
    assert!(text.contains("laps = 6"), "the name line moved");
    let cfg = d.path().join("t1x6.toml");
    std::fs::write(&cfg, text).unwrap();
    let dir = d.path().join("t1x6");
    let c = dir.to_str().unwrap();
    run_ok(
        "simulate",
        &["--config", cfg.to_str().unwrap(), "--out", c, "-q"],
    );
    run_ok("sync", &[c, "-q"]);
    let (imu, rimu) = (
        dir.join("synced/imu_mobile.parquet"),
        dir.join("synced/imu_ref.parquet"),
    );
    let rows = Table::read(&imu).unwrap().nrows();
    assert!(rows > 262_144, "{rows} IMU rows: one row group only");
    let (imu_csv, ref_csv) = (csv_copy(&imu), csv_copy(&rimu));
    let (imu_pq, ref_pq) = (imu.to_str().unwrap(), rimu.to_str().unwrap());
    let out = |sub: &str, f: &str| d.path().join(sub).join(f);
    // milps-extract: the derotation, white noise and edges across the row groups
    for (sub, i, r) in [
        ("pq", imu_pq, ref_pq),
        ("csv", imu_csv.as_str(), ref_csv.as_str()),
    ] {
        let o = out(sub, "cycles.parquet");
        let campaign = dir.join("campaign.toml");
        run_ok(
            "milps-extract",
            &[
                "--imu",
                i,
                "--ref",
                r,
                "--campaign",
                campaign.to_str().unwrap(),
                "--out",
                o.to_str().unwrap(),
            ],
        );
    }
    same_tables(
        &out("pq", "cycles.parquet"),
        &out("csv", "cycles.parquet"),
        1000,
    );
    // fuse: the dead reckoning and a Kalman method with the barometer and the smoother
    for (sub, i, r) in [
        ("pq", imu_pq, ref_pq),
        ("csv", imu_csv.as_str(), ref_csv.as_str()),
    ] {
        for (m, smooth) in [("dr", false), ("uwb", true)] {
            let o = out(sub, &format!("{m}.parquet"));
            let mut args = vec![
                c,
                "--method",
                m,
                "--baro",
                "--imu",
                i,
                "--ref",
                r,
                "--out",
                o.to_str().unwrap(),
                "-q",
            ];
            if smooth {
                args.push("--smooth");
            }
            run_ok("fuse", &args.iter().map(|s| &**s).collect::<Vec<_>>());
        }
    }
    for f in ["dr.parquet", "uwb.parquet", "uwb+smooth.parquet"] {
        same_tables(&out("pq", f), &out("csv", f), 1000);
    }
    // evaluate: a track of two row groups against its CSV copy, against the truth
    let track = out("pq", "dr.parquet");
    let track_csv = csv_copy(&track);
    for (sub, t) in [
        ("eval-pq", track.to_str().unwrap()),
        ("eval-csv", track_csv.as_str()),
    ] {
        let o = d.path().join(sub);
        run_ok(
            "evaluate",
            &[
                c,
                "--track",
                t,
                "--method",
                "dr",
                "--out",
                o.to_str().unwrap(),
                "-q",
            ],
        );
    }
    for (f, min_rows) in [("summary.csv", 1), ("deviations.csv", 40)] {
        let (a, b) = (d.path().join("eval-pq"), d.path().join("eval-csv"));
        same_tables(&a.join(f), &b.join(f), min_rows);
    }
}
