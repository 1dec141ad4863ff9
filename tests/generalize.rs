//! Varied campaigns (docs/generalize.md): `simulate --vary` draws what real campaigns vary and
//! records it; `evaluate` checks the clocks sync recovered against the truth's.

use crate::util::*;
use nlos_io::Table;
use std::path::Path;

fn vary(dir: &Path, name: &str, seed: u64) -> std::path::PathBuf {
    let c = dir.join(name);
    let cfg = config("campaigns/t3.toml");
    run_ok(
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            c.to_str().unwrap(),
            "--vary",
            &seed.to_string(),
            "-q",
        ],
    );
    c
}

#[test]
fn a_varied_campaign_records_its_draws_and_repeats_with_its_seed() {
    let d = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        vary(d.path(), "a", 3001),
        vary(d.path(), "b", 3001),
        vary(d.path(), "c", 3002),
    );
    let toml = |p: &Path| std::fs::read_to_string(p.join("campaign.toml")).unwrap();
    let body = |s: String| s.lines().skip(1).collect::<Vec<_>>().join("\n");
    assert_eq!(
        body(toml(&a)),
        body(toml(&b)),
        "the same vary seed gives the same campaign"
    );
    assert_ne!(body(toml(&a)), body(toml(&c)));
    let cfg: nlos_core::campaign::CampaignConfig =
        nlos_io::config::load_toml(&a.join("campaign.toml")).unwrap();
    let rec = cfg.vary.expect("a [vary] table");
    assert_eq!(rec.seed, 3001);
    for key in [
        "motion.max_accel_mps2",
        "motion.rest_before_s",
        "vibration.factor",
        "imu.mag_offset_mgs.x",
        "uwb.read_phase",
        "uwb.gross_error_rate",
        "camera.screen_frames",
        "motion.start_offset_m.east",
        "motion.start_yaw_deg",
    ] {
        assert!(rec.drawn.contains_key(key), "{key} not recorded");
    }
    assert_eq!(
        rec.drawn["motion.max_accel_mps2"],
        cfg.motion.max_accel_mps2
    );
    assert_eq!(rec.drawn["uwb.read_phase"], cfg.uwb.read_phase);
    // the raw streams differ from the unvaried campaign's
    let plain = simulate(d.path(), "t3");
    let n = |p: &Path| {
        Table::read(&p.join("raw/imu_mobile.parquet"))
            .unwrap()
            .nrows()
    };
    assert_ne!(n(&a), n(&plain));
}

#[test]
fn evaluate_measures_the_clocks_against_the_truth() {
    let d = tempfile::tempdir().unwrap();
    let c = vary(d.path(), "v", 3001);
    let cs = c.to_str().unwrap();
    run_ok("sync", &[cs, "-q"]);
    run_ok("fuse", &[cs, "--method", "dr", "-q"]);
    run_ok("evaluate", &[cs, "-q", "--plots", "png"]);
    let t = Table::read(&c.join("eval/clocks.csv")).unwrap();
    let (clock, err) = (t.strs("clock").unwrap(), t.f64s("max_error_ms").unwrap());
    assert_eq!(clock.len(), 3, "{clock:?}");
    for (k, e) in clock.iter().zip(&err) {
        assert!(*e >= 0.0 && *e < 10.0, "{k}: mapping error {e} ms");
    }
    // with the true models in place of sync's the error vanishes; with the offset 5 ms off, 5 ms
    let truth = Table::read(&c.join("truth/clocks.csv")).unwrap();
    let (n, o, dr) = (
        truth.strs("clock").unwrap(),
        truth.f64s("offset_s").unwrap(),
        truth.f64s("drift_ppm").unwrap(),
    );
    for shift in [0.0, 0.005] {
        let mut csv = String::from("clock,offset_s,drift_ppm,n_ties,rms_residual_s\n");
        for i in 0..n.len() {
            if n[i] != "camera" {
                csv.push_str(&format!("{},{},{},10,0.001\n", n[i], o[i] + shift, dr[i]));
            }
        }
        std::fs::write(c.join("synced/clock_models.csv"), csv).unwrap();
        run_ok("evaluate", &[cs, "-q", "--plots", "png"]);
        let t = Table::read(&c.join("eval/clocks.csv")).unwrap();
        for e in t.f64s("max_error_ms").unwrap() {
            assert!(
                (e - shift * 1e3).abs() < 1e-6,
                "{e} ms for a shift of {shift} s"
            );
        }
    }
    let report = std::fs::read_to_string(c.join("eval/report.md")).unwrap();
    assert!(report.contains("## Clocks against the truth"));
}

/// Three varied campaigns per route through pipelines/generalize.sh (make generalize's small
/// version): the whole chain runs, every method gives a track, and the pooled figures keep the
/// issue's limits where nine campaigns can say so — the medians of IMU/UWB and IMU/MILPS smoothed,
/// the IMU/UWB tail and every clock, the adaptive filters within twice the IKF, the DR within the
/// seed's worst on each; the MILPS tail (route 2) is bounded as a regression only
/// (docs/generalize.md). Vary seed 1001 is the t1 whose short rests
/// and strong vibration made sync refuse the mobile IMU's pairing (620 ppm) before the rest
/// detector took its thresholds from the quietest second.
#[test]
fn make_generalize_runs_every_method_on_varied_campaigns() {
    let d = tempfile::tempdir().unwrap();
    let bin_dir = bin("simulate").parent().unwrap().to_path_buf();
    let o = std::process::Command::new("pipelines/generalize.sh")
        .current_dir(repo())
        .args(["3", d.path().to_str().unwrap()])
        .env("NO_BUILD", "1")
        .env("BIN", &bin_dir)
        .output()
        .expect("generalize.sh");
    let log = std::fs::read_to_string(d.path().join("chain.log")).unwrap_or_default();
    assert!(
        o.status.success() && !log.contains("rror"),
        "{}\n{log}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut pooled: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    for route in ["t1", "t2", "t3"] {
        for i in 1..=3 {
            let c = format!("{route}v{i}");
            let s = Table::read(&d.path().join(&c).join("eval/summary.csv"))
                .unwrap_or_else(|e| panic!("{c}: {e}"));
            let (runs, xy) = (s.strs("run").unwrap(), s.opt_f64s("mqa_xy_m").unwrap());
            // simulate --name: a varied campaign is named after its folder in every table
            assert!(s.strs("campaign").unwrap().iter().all(|n| *n == c), "{c}");
            assert_eq!(
                runs.len(),
                if route == "t3" { 16 } else { 14 },
                "{c}: {runs:?}"
            );
            for (r, v) in runs.iter().zip(&xy) {
                let v = v.unwrap_or(f64::NAN);
                assert!(v.is_finite(), "{c} {r}: no MQA");
                pooled.entry(r.clone()).or_default().push(v);
            }
            // the adaptive filters within twice the IKF on the same campaign
            let of = |r: &str| xy[runs.iter().position(|x| x == r).unwrap()].unwrap();
            for r in ["milps-akf-ll", "milps-akf-xx"] {
                assert!(
                    of(r) <= 2.0 * of("milps"),
                    "{c}: {r} {} against the IKF's {}",
                    of(r),
                    of("milps")
                );
            }
            let clocks = Table::read(&d.path().join(&c).join("eval/clocks.csv")).unwrap();
            let bounds = clocks.f64s_with_nan("bound_ms").unwrap();
            for (e, b) in clocks.f64s("max_error_ms").unwrap().iter().zip(&bounds) {
                assert!(*e <= 10.0, "{c}: a clock {e} ms off");
                // the UWB clock within the bound sync states (0.01 ms: the campaign's first and
                // last instants may lie a few slots beyond the UWB stream the bound covers)
                assert!(
                    b.is_nan() || *e <= b + 0.01,
                    "{c}: {e} ms beyond the stated {b} ms"
                );
            }
        }
    }
    let stats = |r: &str| {
        let mut v = pooled[r].clone();
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[v.len() - 1])
    };
    let (uwb, milps, dr) = (stats("uwb+smooth"), stats("milps+smooth"), stats("dr"));
    eprintln!(
        "generalize N = 3: IMU/UWB smoothed median {:.3} max {:.3} m, IMU/MILPS smoothed median {:.3} max {:.3} m, DR median {:.2} max {:.2} m",
        uwb.0, uwb.1, milps.0, milps.1, dr.0, dr.1
    );
    assert!(uwb.0 <= 0.3 && uwb.1 <= 0.5, "IMU/UWB smoothed {uwb:?}");
    assert!(
        milps.0 <= 0.5 && milps.1 <= 2.5,
        "IMU/MILPS smoothed {milps:?}"
    );
    // the seed's worst DR (5.5 m) on each of the nine (t1v1 was 7.20 m before the curve and
    // ramp-foot rules of docs/fuse.md "Slow platforms")
    assert!(dr.0 <= 5.5 && dr.1 <= 5.5, "DR {dr:?}");
}
