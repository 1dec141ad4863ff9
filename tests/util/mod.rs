//! Helpers: run a binary, locate the repository, read tables.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The shared folder beside the repository (CI puts a copy there); `NLOS_SHARED` overrides it.
pub fn shared() -> PathBuf {
    std::env::var_os("NLOS_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared"))
}

/// A config file of the repository.
pub fn config(rel: &str) -> PathBuf {
    repo().join("configs").join(rel)
}

/// Path of a tool binary built by cargo for this test run.
pub fn bin(name: &str) -> PathBuf {
    match name {
        "simulate" => PathBuf::from(env!("CARGO_BIN_EXE_simulate")),
        "allan" => PathBuf::from(env!("CARGO_BIN_EXE_allan")),
        "evaluate" => PathBuf::from(env!("CARGO_BIN_EXE_evaluate")),
        "milps-extract" => PathBuf::from(env!("CARGO_BIN_EXE_milps-extract")),
        "sync" => PathBuf::from(env!("CARGO_BIN_EXE_sync")),
        "fuse" => PathBuf::from(env!("CARGO_BIN_EXE_fuse")),
        "baseline-lsq" => PathBuf::from(env!("CARGO_BIN_EXE_baseline-lsq")),
        "import" => PathBuf::from(env!("CARGO_BIN_EXE_import")),
        other => panic!("unknown tool {other}"),
    }
}

/// Run a tool with arguments; returns its output.
pub fn run(tool: &str, args: &[&str]) -> Output {
    Command::new(bin(tool))
        .args(args)
        .env("SOURCE_DATE_EPOCH", "1796601600")
        .output()
        .expect("spawn tool")
}

/// Run a tool and insist on success.
pub fn run_ok(tool: &str, args: &[&str]) -> Output {
    let o = run(tool, args);
    assert!(
        o.status.success(),
        "{tool} {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Run a tool and insist on failure with a one-line error; returns stderr.
pub fn run_err(tool: &str, args: &[&str]) -> String {
    let o = run(tool, args);
    assert!(!o.status.success(), "{tool} {args:?} should have failed");
    let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "error must be one line: {err}");
    err
}

/// Simulate a campaign of `configs/campaigns/<name>.toml` into `dir/<name>`.
pub fn simulate(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    let cfg = config(&format!("campaigns/{name}.toml"));
    run_ok(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ],
    );
    out
}

/// Simulate a campaign and `sync` it.
pub fn simulate_synced(dir: &Path, name: &str) -> PathBuf {
    let out = simulate(dir, name);
    run_ok("sync", &[out.to_str().unwrap(), "-q"]);
    out
}

/// Simulate a campaign, `sync` it and run `milps-extract` on it (into `milps/cycles.parquet`).
pub fn simulate_synced_milps(dir: &Path, name: &str) -> PathBuf {
    let out = simulate_synced(dir, name);
    milps_extract(&out);
    out
}

/// `milps-extract` on a synced campaign, with the reference IMU, into `milps/cycles.parquet`.
pub fn milps_extract(dir: &Path) {
    let sy = dir.join("synced");
    run_ok(
        "milps-extract",
        &[
            "--imu",
            sy.join("imu_mobile.parquet").to_str().unwrap(),
            "--ref",
            sy.join("imu_ref.parquet").to_str().unwrap(),
            "--campaign",
            dir.join("campaign.toml").to_str().unwrap(),
            "--out",
            dir.join("milps/cycles.parquet").to_str().unwrap(),
        ],
    );
}

/// Simulate `configs/campaigns/<base>.toml` with `extra` TOML appended, as campaign `name` in
/// `dir/<name>`.
pub fn variant(dir: &Path, base: &str, name: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(config(&format!("campaigns/{base}.toml")))
        .unwrap()
        .replace(
            "../testfield.toml",
            config("testfield.toml").to_str().unwrap(),
        );
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, format!("{text}\n{extra}")).unwrap();
    let out = dir.join(name);
    let (o, c) = (out.to_str().unwrap(), cfg.to_str().unwrap());
    run_ok("simulate", &["--config", c, "--out", o, "-q"]);
    out
}

/// Linear interpolation of `y(x)` at `x0` (x sorted).
pub fn interp(x: &[f64], y: &[f64], x0: f64) -> f64 {
    let i = x.partition_point(|&v| v < x0).clamp(1, x.len() - 1);
    let f = (x0 - x[i - 1]) / (x[i] - x[i - 1]);
    y[i - 1] + f * (y[i] - y[i - 1])
}

/// `fuse --start` from the truth's first sample (X,Y,Z,YAW_DEG): for the tests of one filter
/// option that should not also measure the start heading search.
pub fn truth_start(dir: &Path) -> String {
    let t = nlos_io::Table::read(&dir.join("truth/trajectory.parquet")).unwrap();
    let c = |n: &str| t.f64s(n).unwrap()[0];
    let q = nalgebra::Vector4::new(c("q0"), c("q1"), c("q2"), c("q3"));
    let yaw = nlos_core::rotation::yaw_of(&q).to_degrees();
    format!("{},{},{},{yaw}", c("x"), c("y"), c("z"))
}

/// The files ending in `.ext` in `dir` (none where it does not exist).
pub fn files_with_ext(dir: &Path, ext: &str) -> Vec<PathBuf> {
    match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == ext))
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// Replace the table at `p`, edited (the file removed first: a copy made by hard link keeps its
/// original).
pub fn edit_table(p: &Path, f: impl FnOnce(&mut nlos_io::Table)) {
    let mut t = nlos_io::Table::read(p).unwrap();
    f(&mut t);
    let _ = std::fs::remove_file(p);
    t.write(
        p,
        &nlos_io::provenance::Provenance::now("test", "0", vec![]),
    )
    .unwrap();
}
