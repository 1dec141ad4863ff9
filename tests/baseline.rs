//! `baseline-lsq` on the route-3 campaigns: heading error against the truth, the χ² test against
//! the readings the simulator made gross, the two constraint sets, and bad input.

use crate::util::*;
use nalgebra::{Vector3, Vector4};
use nlos_core::eval::Track;
use nlos_core::obs::{aoa_azimuth, aoa_elevation, range};
use nlos_core::rotation::{rot_matrix, wrap_pi, yaw_of};
use nlos_io::Table;
use std::path::Path;

fn truth(dir: &Path) -> Track {
    let t = Table::read(&dir.join("truth/trajectory.parquet")).unwrap();
    let c: Vec<Vec<f64>> = ["t", "x", "y", "z", "q0", "q1", "q2", "q3"]
        .iter()
        .map(|c| t.f64s(c).unwrap())
        .collect();
    Track {
        t: c[0].clone(),
        pos: (0..c[0].len())
            .map(|i| Vector3::new(c[1][i], c[2][i], c[3][i]))
            .collect(),
        q: Some(
            (0..c[0].len())
                .map(|i| Vector4::new(c[4][i], c[5][i], c[6][i], c[7][i]))
                .collect(),
        ),
    }
}

/// Epoch times whose readings hold a gross error (a reading more than 5 σ from the truth).
fn gross_epochs(dir: &Path, tr: &Track) -> Vec<(f64, bool)> {
    let camp = nlos_io::config::load_campaign(&dir.join("campaign.toml")).unwrap();
    let cfg = &camp.config;
    let tf = &camp.testfield;
    let u = Table::read(&dir.join("synced/uwb.csv")).unwrap();
    let (t, slot, tag, sensor, az, el, tref, td) = (
        u.f64s("t").unwrap(),
        u.i64s("slot").unwrap(),
        u.strs("tag").unwrap(),
        u.strs("sensor").unwrap(),
        u.f64s("azimuth").unwrap(),
        u.f64s("elevation").unwrap(),
        u.opt_strs("tdoa_ref").unwrap(),
        u.opt_f64s("tdoa").unwrap(),
    );
    let sa = cfg.uwb.sigma_aoa_deg.to_radians();
    let spu = cfg.uwb.slots_per_update as i64;
    let tag_ix = |id: &str| cfg.platform.tags.iter().position(|t| t.id == id).unwrap();
    let anchor = (0..t.len())
        .map(|i| slot[i] - tag_ix(&tag[i]) as i64)
        .min()
        .unwrap();
    let mut epochs: Vec<(i64, Vec<f64>, bool)> = Vec::new();
    for i in 0..t.len() {
        let j = tag_ix(&tag[i]);
        let Ok((p, q)) = tr.at(t[i]) else {
            continue; // the last reading may lie a fraction of a millisecond after the truth
        };
        let p = p + rot_matrix(&q.unwrap()) * Vector3::from(cfg.platform.tags[j].lever_m);
        let s = tf.uwb_sensors.iter().find(|s| s.id == sensor[i]).unwrap();
        let mut bad = (wrap_pi(az[i] - aoa_azimuth(&p, &s.pos(), s.yaw())) / sa).abs() > 5.0
            || ((el[i] - aoa_elevation(&p, &s.pos(), s.pitch())) / sa).abs() > 5.0;
        if let (Some(r), Some(v)) = (&tref[i], td[i]) {
            let sr = tf.uwb_sensors.iter().find(|s| &s.id == r).unwrap();
            let model = range(&p, &s.pos()) - range(&p, &sr.pos());
            bad |= ((v - model) / cfg.uwb.sigma_tdoa_m).abs() > 5.0;
        }
        let e = (slot[i] - anchor).div_euclid(spu);
        match epochs.last_mut() {
            Some(last) if last.0 == e => {
                last.1.push(t[i]);
                last.2 |= bad;
            }
            _ => epochs.push((e, vec![t[i]], bad)),
        }
    }
    epochs
        .into_iter()
        .map(|(_, ts, bad)| {
            let mut uniq: Vec<f64> = Vec::new();
            for x in ts {
                if !uniq.iter().any(|u| (u - x).abs() < 1e-9) {
                    uniq.push(x);
                }
            }
            (uniq.iter().sum::<f64>() / uniq.len() as f64, bad)
        })
        .collect()
}

struct Stats {
    /// median of |yaw error| / σ_yaw (0.674 for a consistent Σ_rr)
    median_norm: f64,
    median_deg: f64,
    p95_deg: f64,
    accepted: usize,
    rejected: usize,
    adjusted: usize,
    /// rejected among the epochs with a gross reading, and among the clean ones
    gross_rejected: (usize, usize),
    clean_rejected: (usize, usize),
}

fn stats(file: &Path, tr: &Track, gross: &[(f64, bool)]) -> Stats {
    let b = Table::read(file).unwrap();
    let (t, yaw, st) = (
        b.f64s("t").unwrap(),
        b.f64s_with_nan("yaw").unwrap(),
        b.strs("status").unwrap(),
    );
    let (cxx, cxy, cyy) = (
        b.f64s_with_nan("c_xx").unwrap(),
        b.f64s_with_nan("c_xy").unwrap(),
        b.f64s_with_nan("c_yy").unwrap(),
    );
    let (rx, ry) = (
        b.f64s_with_nan("rx").unwrap(),
        b.f64s_with_nan("ry").unwrap(),
    );
    let acc = b.column("accepted").unwrap().clone();
    let acc: Vec<bool> = match acc {
        nlos_io::Column::Bool(v) => v,
        _ => panic!("accepted is not boolean"),
    };
    let mut errs = Vec::new();
    let mut norm = Vec::new();
    let (mut g, mut c) = ((0, 0), (0, 0));
    for i in 0..t.len() {
        if acc[i] && tr.at(t[i]).is_ok() {
            let (_, q) = tr.at(t[i]).unwrap();
            let e = wrap_pi(yaw[i] - yaw_of(&q.unwrap()));
            errs.push(e.abs().to_degrees());
            // σ of yaw = atan2(ry, rx) from Σ_rr
            let n2 = rx[i] * rx[i] + ry[i] * ry[i];
            let var = (ry[i] * ry[i] * cxx[i] - 2.0 * rx[i] * ry[i] * cxy[i]
                + rx[i] * rx[i] * cyy[i])
                / (n2 * n2);
            norm.push(e.abs() / var.sqrt());
        } else {
            // never a NaN written as if valid
            assert!(st[i] != "ok");
        }
        if st[i] == "ok" || st[i] == "rejected" {
            assert!(yaw[i].is_finite());
            let Some(bad) = gross
                .iter()
                .find(|(te, _)| (te - t[i]).abs() < 1e-6)
                .map(|x| x.1)
            else {
                continue;
            };
            let rej = st[i] == "rejected";
            if bad {
                g.1 += 1;
                g.0 += rej as usize;
            } else {
                c.1 += 1;
                c.0 += rej as usize;
            }
        } else {
            assert!(yaw[i].is_nan(), "status {} with a yaw", st[i]);
        }
    }
    errs.sort_by(|a, b| a.total_cmp(b));
    norm.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| errs[((errs.len() - 1) as f64 * p).round() as usize];
    Stats {
        median_norm: norm[norm.len() / 2],
        median_deg: q(0.5),
        p95_deg: q(0.95),
        accepted: errs.len(),
        rejected: st.iter().filter(|s| *s == "rejected").count(),
        adjusted: st.iter().filter(|s| *s == "ok" || *s == "rejected").count(),
        gross_rejected: g,
        clean_rejected: c,
    }
}

#[test]
fn route_3_headings_and_the_chi2_test() {
    let d = tempfile::tempdir().unwrap();
    for name in ["t3", "t3r"] {
        let dir = simulate(d.path(), name);
        let c = dir.to_str().unwrap();
        run_ok("sync", &[c, "-q"]);
        run_ok("fuse", &[c, "--method", "dr", "-q"]);
        let tr = truth(&dir);
        let gross = gross_epochs(&dir, &tr);
        let dr = dir.join("fuse/dr.parquet");
        for (label, extra) in [
            ("angles, own rays", vec![]),
            ("angles, DR track", vec!["--track", dr.to_str().unwrap()]),
            (
                "sides, DR track",
                vec!["--track", dr.to_str().unwrap(), "--constraints", "sides"],
            ),
            (
                "angles 2D, DR track",
                vec!["--track", dr.to_str().unwrap(), "--2d"],
            ),
        ] {
            let out = dir.join(format!(
                "baselines/{}.parquet",
                label.replace([' ', ','], "_")
            ));
            let mut args = vec![c, "-q", "--out", out.to_str().unwrap()];
            args.extend(extra);
            run_ok("baseline-lsq", &args);
            let s = stats(&out, &tr, &gross);
            eprintln!(
                "{name} {label}: heading error median {:.2}°, p95 {:.2}° over {} accepted (median |error|/σ {:.2}); rejected {} of {} adjusted ({:.1} %); epochs with a gross reading rejected {}/{}, clean epochs rejected {}/{}",
                s.median_deg,
                s.p95_deg,
                s.accepted,
                s.median_norm,
                s.rejected,
                s.adjusted,
                100.0 * s.rejected as f64 / s.adjusted as f64,
                s.gross_rejected.0,
                s.gross_rejected.1,
                s.clean_rejected.0,
                s.clean_rejected.1
            );
            assert!(s.accepted > 50, "{name} {label}: {} accepted", s.accepted);
            // single-epoch baselines of 0.3 m under 0.8° AoA at 3–8 m are noisy: σ of a few degrees
            assert!(s.median_deg < 8.0 && s.p95_deg < 45.0, "{name} {label}");
            // Σ_rr describes that scatter: |error|/σ has the median of a standard normal, 0.674
            assert!(
                (0.4..1.1).contains(&s.median_norm),
                "{name} {label}: median |error|/σ = {}",
                s.median_norm
            );
            // χ² at α = 1 %: most gross epochs rejected, few clean ones
            let gr = s.gross_rejected.0 as f64 / s.gross_rejected.1 as f64;
            let cr = s.clean_rejected.0 as f64 / s.clean_rejected.1 as f64;
            // without a track the tags' slots (27 ms apart, ≈ 1.4 cm of motion each) are not
            // brought to one time, which the test sees as misfit
            let clean_max = if label.contains("track") { 0.1 } else { 0.3 };
            assert!(
                gr > 0.7 && cr < clean_max,
                "{name} {label}: gross {gr}, clean {cr}"
            );
        }
    }
}

#[test]
fn bad_uwb_input_gets_a_clear_error() {
    let d = tempfile::tempdir().unwrap();
    let dir = simulate(d.path(), "t3");
    let c = dir.to_str().unwrap();
    let e = run_err("baseline-lsq", &[c, "-q"]);
    assert!(e.contains("run `sync` first"), "{e}");
    run_ok("sync", &[c, "-q"]);
    let uwb = dir.join("synced/uwb.csv");
    let text = std::fs::read_to_string(&uwb).unwrap();
    let mut lines: Vec<String> = text.lines().map(|l| l.to_string()).collect();
    // an unknown sensor on data row 3
    let orig = lines[3].clone();
    lines[3] = lines[3].replacen(",u", ",zz", 1);
    std::fs::write(&uwb, lines.join("\n") + "\n").unwrap();
    let e = run_err("baseline-lsq", &[c, "-q"]);
    assert!(e.contains("row 3") && e.contains("unknown sensor"), "{e}");
    // a non-numeric azimuth
    lines[3] = orig.clone();
    let mut f: Vec<String> = lines[5].split(',').map(|s| s.to_string()).collect();
    f[4] = "abc".into();
    lines[5] = f.join(",");
    std::fs::write(&uwb, lines.join("\n") + "\n").unwrap();
    let e = run_err("baseline-lsq", &[c, "-q"]);
    assert!(e.contains("row 5") && e.contains("azimuth"), "{e}");
    // an empty file (header only)
    std::fs::write(&uwb, format!("{}\n", lines[0])).unwrap();
    let e = run_err("baseline-lsq", &[c, "-q"]);
    assert!(e.contains("no UWB readings"), "{e}");
    assert!(!dir.join("baselines/baselines.parquet").exists());
    // a campaign with one tag
    let t1 = simulate(d.path(), "t1");
    run_ok("sync", &[t1.to_str().unwrap(), "-q"]);
    let e = run_err("baseline-lsq", &[t1.to_str().unwrap(), "-q"]);
    assert!(e.contains("needs four"), "{e}");
}
