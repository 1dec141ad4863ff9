//! Regression guard: the simulated campaign t1 through sync, milps-extract, fuse and evaluate,
//! against the MQA committed in tests/expected/t1-summary.csv. A change that makes any method
//! worse than its committed value by more than 10 % (or 2 cm) fails `make test`; so does one that
//! makes it much better (then the expected values are updated on purpose, in the same commit).

use crate::util::*;
use nlos_io::Table;

#[test]
fn t1_accuracy_matches_the_committed_values() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate_synced_milps(d.path(), "t1");
    let c = dir.to_str().unwrap();
    for args in [
        vec!["--method", "dr"],
        vec!["--method", "dr", "--baro"],
        vec!["--method", "uwb", "--smooth"],
        vec!["--method", "milps"],
        vec!["--method", "milps", "--baro"],
    ] {
        let mut a = vec![c, "-q"];
        a.extend(args);
        run_ok("fuse", &a);
    }
    run_ok("evaluate", &[c, "-q", "--plots", "png"]);
    let got = Table::read(&dir.join("eval/summary.csv")).unwrap();
    let (gm, gxy, gz) = (
        got.strs("method").unwrap(),
        got.f64s("mqa_xy_m").unwrap(),
        got.f64s("mqa_z_m").unwrap(),
    );
    let exp = Table::read(&repo().join("tests/expected/t1-summary.csv")).unwrap();
    let (em, exy, ez) = (
        exp.strs("method").unwrap(),
        exp.f64s("mqa_xy_m").unwrap(),
        exp.f64s("mqa_z_m").unwrap(),
    );
    let mut bad = Vec::new();
    for i in 0..em.len() {
        let j = gm
            .iter()
            .position(|m| m == &em[i])
            .unwrap_or_else(|| panic!("no method {} in the summary", em[i]));
        for (what, e, g) in [("xy", exy[i], gxy[j]), ("z", ez[i], gz[j])] {
            let tol = (0.1 * e).max(0.02);
            if (g - e).abs() > tol {
                bad.push(format!(
                    "{} {what}: {g:.3} m, committed {e:.3} m (±{tol:.3})",
                    em[i]
                ));
            }
        }
    }
    assert!(bad.is_empty(), "accuracy moved: {}", bad.join("; "));
}
