//! pipelines/campaign.mk on a campaign folder without UWB and without the reference IMU (as a
//! recorded campaign may come): the runs that need neither still run, the others are skipped and
//! the report says which and why.

use crate::util::*;
use nlos_io::Table;
use std::process::Command;

#[test]
fn a_campaign_missing_streams_runs_what_it_can_and_says_what_it_skipped() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t1");
    std::fs::remove_file(dir.join("raw/uwb.csv")).unwrap();
    std::fs::remove_file(dir.join("raw/imu_ref.parquet")).unwrap();
    let bin_dir = bin("fuse").parent().unwrap().to_path_buf();
    let o = Command::new("make")
        .current_dir(repo())
        .args([
            "--no-print-directory",
            "-f",
            "pipelines/campaign.mk",
            &format!("OUT={}", d.path().display()),
            "CAMPAIGNS=t1",
            &format!("BIN={}", bin_dir.display()),
            "CONFIGS=/nonexistent",
        ])
        .output()
        .expect("make");
    assert!(
        o.status.success(),
        "make failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = Table::read(&dir.join("eval/summary.csv")).unwrap();
    let methods = s.strs("method").unwrap();
    for m in ["dr", "strapdown", "milps"] {
        assert!(methods.iter().any(|x| x == m), "{m} missing: {methods:?}");
    }
    assert!(!methods
        .iter()
        .any(|x| x.starts_with("uwb") || x.contains("baro")));
    let stamp = std::fs::read_to_string(dir.join("fuse/uwb.done")).unwrap();
    assert!(
        stamp.starts_with("skipped") && stamp.contains("uwb.csv"),
        "{stamp}"
    );
    let rep = Command::new(repo().join("pipelines/demo-report.sh"))
        .args([d.path().to_str().unwrap(), "t1"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&rep.stdout);
    assert!(
        rep.status.success(),
        "{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    assert!(
        text.contains("t1 uwb: needs") && text.contains("t1 dr+baro: needs"),
        "{text}"
    );
}
