//! `sync`: one time base for all sensors, from the camera (seed 7.2.2).

use anyhow::{bail, Context};
use clap::Parser;
use nlos_core::campaign::CampaignConfig;
use nlos_core::milps::{detect_edges, edge_threshold};
use nlos_core::sync::{fit_clock, flip_ties, motion_events, pair_motion, ClockFit, Tie};
use nlos_io::outputs::Outputs;
use nlos_io::{Column, Table};
use nlos_tools::{main_with, provenance};
use std::fmt::Write as _;

const EXAMPLE: &str = "\
Example:
  sync out/t1
      ties every sensor clock to the camera: UWB through the filmed Ubisense screen, the mobile
      IMU through the start and stop of motion (and the coil flips its magnetometer sees at rest,
      against the campaign's switching schedule), the reference IMU through the coil flips;
      writes out/t1/synced/ (every raw stream with t on the reference clock, clock_models.csv,
      ties.csv, report.md) and prints the clock models.";

/// Estimate each sensor clock's offset and drift onto the camera clock and rewrite the streams.
#[derive(Parser, Debug)]
#[command(name = "sync", version, after_help = EXAMPLE)]
struct Args {
    /// campaign folder (campaign.toml, raw/)
    campaign: std::path::PathBuf,
    /// output folder (default <campaign>/synced)
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// outlier limit: a tie is flagged beyond K·1.4826·MAD of the residuals (and beyond 20 ms)
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    k: f64,
    /// leave out the rows of raw/uwb.csv that cannot be used (unknown tag or sensor, an angle out
    /// of range, a TDoA against the row's own sensor) instead of stopping at the first; each is
    /// counted on stderr and listed in synced/report.md
    #[arg(long)]
    skip_bad_rows: bool,
    /// no progress output
    #[arg(long, short)]
    quiet: bool,
}

struct Clock {
    name: &'static str,
    fit: ClockFit,
    ties: Vec<Tie>,
    warnings: Vec<String>,
}

/// The switching edges of a magnetometer stream (sensor clock).
fn edges(tab: &Table, t: &[f64]) -> anyhow::Result<Vec<f64>> {
    let m = [tab.f64s("mag_x")?, tab.f64s("mag_y")?, tab.f64s("mag_z")?];
    Ok(detect_edges(
        t,
        [&m[0], &m[1], &m[2]],
        20,
        edge_threshold(&m[2], 20),
        0.2,
    ))
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("sync");
    let dir = &a.campaign;
    if !(a.k.is_finite() && a.k > 0.0) {
        bail!("--k {}: must be a positive number", nlos_tools::num(a.k));
    }
    let campaign_path = dir.join("campaign.toml");
    let campaign = nlos_io::config::load_campaign(&campaign_path)?;
    let (cfg, testfield): (CampaignConfig, _) = (campaign.config, campaign.testfield);
    let target = a.out.clone().unwrap_or_else(|| dir.join("synced"));
    let mut outs = Outputs::new("sync");
    outs.protect(dir)?
        .input(&campaign_path)?
        .input(&dir.join("raw"))?;
    let out = outs.dir(&target)?;
    let fps = cfg.camera.fps;
    let slot_s = cfg.uwb.slot_s;
    let (first, h) = (cfg.milps.first_slot_start_s, cfg.milps.half_period_s);
    let cam_path = dir.join("raw/camera_events.csv");
    let cam = Table::read(&cam_path)?;
    let (kinds, ct, values) = (cam.strs("kind")?, cam.f64s("t")?, cam.opt_strs("value")?);
    nlos_tools::camera::check_order(&cam_path, &ct)?;
    nlos_tools::camera::check_events(&cam_path, &kinds)?;
    let of_kind = |k: &str| -> Vec<usize> { (0..kinds.len()).filter(|&i| kinds[i] == k).collect() };
    let half_frame = 0.5 / fps;
    let frame_sigma = (1.0 / fps) / 12f64.sqrt();
    let mut clocks: Vec<Clock> = Vec::new();

    // streams a recorded campaign may lack: their clocks are skipped, the rest is still tied
    let mut missing: Vec<String> = Vec::new();
    let uwb_path = dir.join("raw/uwb.csv");
    let ref_path = dir.join("raw/imu_ref.parquet");
    for p in [&uwb_path, &ref_path] {
        if !p.exists() {
            missing.push(p.display().to_string());
        }
    }

    // the UWB rows checked as they are read: an error at the first bad one, or with
    // --skip-bad-rows every bad one left out and reported
    let mut skipped_uwb: Vec<nlos_tools::uwb::BadRow> = Vec::new();
    let raw_uwb = match uwb_path.exists() {
        true => Some(Table::read(&uwb_path)?),
        false => None,
    };
    if let Some(tab) = &raw_uwb {
        let (tags, ids) = nlos_tools::uwb::campaign_ids(&cfg, &testfield);
        let (_, bad) =
            nlos_tools::uwb::check_uwb_rows(&uwb_path, tab, &tags, &ids, a.skip_bad_rows)?;
        match bad.first() {
            Some(b) if !a.skip_bad_rows => {
                bail!("{} (--skip-bad-rows leaves such rows out)", b.message)
            }
            _ => skipped_uwb = bad,
        }
    }

    // UWB ↔ camera: the slot shown on the filmed screen was running at the frame's time
    if uwb_path.exists() {
        let mut warnings = Vec::new();
        let mut ties: Vec<Tie> = Vec::new();
        for i in of_kind("uwb_screen") {
            let v = values[i].as_deref().unwrap_or("");
            let slot: f64 = v.trim().parse().map_err(|_| {
                anyhow::anyhow!(
                    "{}: row {} (line {}), column `value`: `{v}` is not a slot number",
                    cam_path.display(),
                    i + 1,
                    i + 2
                )
            })?;
            ties.push(Tie::new(
                "uwb_screen",
                (slot + 0.5) * slot_s,
                ct[i],
                slot_s / 12f64.sqrt(),
            ));
        }
        if ties.is_empty() {
            bail!(
                "{}: no uwb_screen events: the UWB clock cannot be tied to the camera",
                cam_path.display()
            );
        }
        let fit = fit_clock(&mut ties, 60.0, a.k, 0.02)?;
        if !fit.with_drift {
            warnings.push("the uwb_screen readings span less than 60 s (none after the run?): offset only, drift set to 0".into());
        }
        clocks.push(Clock {
            name: "uwb",
            fit,
            ties,
            warnings,
        });
    }

    // mobile IMU ↔ camera: start and stop of motion, then the coil flips seen at rest
    let imu_path = dir.join("raw/imu_mobile.parquet");
    let imu = Table::read(&imu_path)?;
    let it = imu.f64s("t")?;
    nlos_tools::check_increasing(&imu_path, &it)?;
    {
        let mut warnings = Vec::new();
        let (ax, gx, gy, gz) = (
            imu.f64s("acc_x")?,
            imu.f64s("gyr_x")?,
            imu.f64s("gyr_y")?,
            imu.f64s("gyr_z")?,
        );
        let (starts, stops) = motion_events(&it, &ax, [&gx, &gy, &gz], 51, 0.01, 0.05, 1.0, 0.05);
        let cs: Vec<f64> = of_kind("motion_start")
            .iter()
            .map(|&i| ct[i] - half_frame)
            .collect();
        let ce: Vec<f64> = of_kind("motion_stop")
            .iter()
            .map(|&i| ct[i] - half_frame)
            .collect();
        if cs.is_empty() && ce.is_empty() {
            bail!("{}: no motion_start or motion_stop events: the mobile IMU cannot be tied to the camera", cam_path.display());
        }
        let paired = pair_motion((&starts, &stops), (&cs, &ce), frame_sigma, 500.0, 3.0)
            .map_err(|e| anyhow::anyhow!("{}: mobile IMU clock: {e}", imu_path.display()))?;
        if starts.len() != cs.len() || stops.len() != ce.len() {
            warnings.push(paired.note.clone());
        }
        let mut ties = paired.ties;
        if ties.is_empty() {
            bail!(
                "{}: no start or stop of motion detected in the accelerometer",
                imu_path.display()
            );
        }
        let coarse = fit_clock(&mut ties, 60.0, a.k, 0.05)?;
        // flips at rest only: before the first start, after the last stop, in long halts
        let rest = paired.rest;
        let e: Vec<f64> = edges(&imu, &it)?
            .into_iter()
            .filter(|&e| rest.iter().any(|r| e > r.0 && e < r.1))
            .collect();
        let flips = flip_ties(
            &e,
            &|x| coarse.to_ref(x),
            first,
            h,
            0.1 * h,
            0.002,
            "coil_flip",
        );
        let n_flips = flips.len();
        ties.extend(flips);
        let fit = fit_clock(&mut ties, 60.0, a.k, 0.02)?;
        if n_flips == 0 {
            warnings.push("no coil flips at rest: motion ties only".into());
        }
        clocks.push(Clock {
            name: "imu_mobile",
            fit,
            ties,
            warnings,
        });
    }

    // reference IMU: every coil flip; the first one is the schedule's first switch-on
    let rimu = if ref_path.exists() {
        let t = Table::read(&ref_path)?;
        nlos_tools::check_increasing(&ref_path, &t.f64s("t")?)?;
        Some(t)
    } else {
        None
    };
    if let Some(rimu) = &rimu {
        let rt = rimu.f64s("t")?;
        let mut warnings = Vec::new();
        let e = edges(rimu, &rt)?;
        if e.len() < 3 {
            bail!(
                "{}: no coil flips found: the reference IMU cannot be tied",
                ref_path.display()
            );
        }
        if e[0] - rt[0] < 0.5 * h {
            warnings.push("the coils were already switching when the reference IMU started: its first edge is taken as the first switch-on all the same".into());
        }
        let coarse = |x: f64| first + (x - e[0]);
        let mut ties = flip_ties(&e, &coarse, first, h, 0.25 * h, 0.002, "coil_flip");
        let fit = fit_clock(&mut ties, 60.0, a.k, 0.02)?;
        clocks.push(Clock {
            name: "imu_ref",
            fit,
            ties,
            warnings,
        });
    }

    // outputs
    let prov = provenance("sync", vec![dir.join("raw").display().to_string()]);
    let model = |n: &str| clocks.iter().find(|c| c.name == n).unwrap().fit;
    let remap = |tab: &Table, fit: ClockFit| -> Table {
        let mut t = tab.clone();
        let i = t.names.iter().position(|n| n == "t").unwrap();
        let v = tab
            .f64s("t")
            .unwrap()
            .iter()
            .map(|&x| fit.to_ref(x))
            .collect();
        t.columns[i] = Column::F64(v);
        t
    };
    remap(&imu, model("imu_mobile")).write(&out.path("imu_mobile.parquet")?, &prov)?;
    if let Some(rimu) = &rimu {
        remap(rimu, model("imu_ref")).write(&out.path("imu_ref.parquet")?, &prov)?;
    }
    if let Some(raw) = &raw_uwb {
        let rows: Vec<usize> = skipped_uwb.iter().map(|b| b.row).collect();
        let uwb = raw.without_rows(&rows);
        let mut uwb2 = uwb.clone();
        let slots = uwb.i64s("slot")?;
        uwb2.names.insert(0, "t".into());
        uwb2.columns.insert(
            0,
            Column::F64(
                slots
                    .iter()
                    .map(|&s| model("uwb").to_ref(s as f64 * slot_s))
                    .collect(),
            ),
        );
        uwb2.write(&out.path("uwb.csv")?, &prov)?;
    }
    if let Some(first) = skipped_uwb.first() {
        let rows: Vec<String> = skipped_uwb
            .iter()
            .take(10)
            .map(|b| (b.row + 1).to_string())
            .collect();
        eprintln!(
            "sync: warning: {}: {} rows left out (rows {}{}); the first: {}",
            uwb_path.display(),
            skipped_uwb.len(),
            rows.join(", "),
            if skipped_uwb.len() > 10 { ", …" } else { "" },
            first.message
        );
    }
    for m in &missing {
        eprintln!("sync: warning: {m}: no such stream; its clock is skipped and synced/ holds no copy of it");
    }
    cam.write(&out.path("camera_events.csv")?, &prov)?;
    Table::new()
        .with(
            "clock",
            Column::Str(clocks.iter().map(|c| c.name.to_string()).collect()),
        )
        .with(
            "offset_s",
            Column::F64(clocks.iter().map(|c| c.fit.offset_s).collect()),
        )
        .with(
            "drift_ppm",
            Column::F64(clocks.iter().map(|c| c.fit.drift_ppm).collect()),
        )
        .with(
            "n_ties",
            Column::I64(clocks.iter().map(|c| c.fit.n_ties as i64).collect()),
        )
        .with(
            "rms_residual_s",
            Column::F64(clocks.iter().map(|c| c.fit.rms_residual_s).collect()),
        )
        .write(&out.path("clock_models.csv")?, &prov)?;
    let all: Vec<(&str, &Tie)> = clocks
        .iter()
        .flat_map(|c| c.ties.iter().map(move |t| (c.name, t)))
        .collect();
    Table::new()
        .with(
            "clock",
            Column::Str(all.iter().map(|(n, _)| n.to_string()).collect()),
        )
        .with(
            "kind",
            Column::Str(all.iter().map(|(_, t)| t.kind.clone()).collect()),
        )
        .with(
            "t_clock",
            Column::F64(all.iter().map(|(_, t)| t.t_clock).collect()),
        )
        .with(
            "t_ref",
            Column::F64(all.iter().map(|(_, t)| t.t_ref).collect()),
        )
        .with(
            "residual_s",
            Column::F64(all.iter().map(|(_, t)| t.residual).collect()),
        )
        .with(
            "flagged",
            Column::Bool(all.iter().map(|(_, t)| t.flagged).collect()),
        )
        .write(&out.path("ties.csv")?, &prov)?;
    let mut r = String::new();
    writeln!(r, "# Clock models of `{}`\n\n`t_ref = offset_s + (1 + drift_ppm·10⁻⁶)·t_clock`, reference = camera.\n", cfg.name).unwrap();
    writeln!(r, "| clock | offset (s) | drift (ppm) | ties | flagged | rms residual (ms) | drift fitted |\n| --- | --- | --- | --- | --- | --- | --- |").unwrap();
    for c in &clocks {
        writeln!(
            r,
            "| {} | {:.6} | {:.2} | {} | {} | {:.2} | {} |",
            c.name,
            c.fit.offset_s,
            c.fit.drift_ppm,
            c.fit.n_ties,
            c.ties.iter().filter(|t| t.flagged).count(),
            c.fit.rms_residual_s * 1e3,
            c.fit.with_drift
        )
        .unwrap();
    }
    if !skipped_uwb.is_empty() {
        writeln!(
            r,
            "\n## UWB rows left out (--skip-bad-rows): {}\n",
            skipped_uwb.len()
        )
        .unwrap();
        for b in &skipped_uwb {
            writeln!(r, "- {}", b.message).unwrap();
        }
    }
    for c in &clocks {
        writeln!(r, "\n## {}\n", c.name).unwrap();
        for w in &c.warnings {
            writeln!(r, "- **warning:** {w}").unwrap();
        }
        writeln!(r, "\n| kind | t_clock (s) | t_ref (s) | residual (ms) | |\n| --- | --- | --- | --- | --- |").unwrap();
        for t in c.ties.iter().filter(|t| t.kind != "coil_flip" || t.flagged) {
            writeln!(
                r,
                "| {} | {:.4} | {:.4} | {:+.2} | {} |",
                t.kind,
                t.t_clock,
                t.t_ref,
                t.residual * 1e3,
                if t.flagged {
                    "**flagged, left out**"
                } else {
                    ""
                }
            )
            .unwrap();
        }
        let flips: Vec<&Tie> = c
            .ties
            .iter()
            .filter(|t| t.kind == "coil_flip" && !t.flagged)
            .collect();
        if !flips.is_empty() {
            let rms =
                (flips.iter().map(|t| t.residual.powi(2)).sum::<f64>() / flips.len() as f64).sqrt();
            writeln!(
                r,
                "| coil_flip × {} | | | rms {:.2} | |",
                flips.len(),
                rms * 1e3
            )
            .unwrap();
        }
    }
    std::fs::write(out.path("report.md")?, &r).context("report.md")?;
    outs.commit()?;
    println!(
        "{:<11} {:>16} {:>12} {:>6} {:>8} {:>10}",
        "clock", "offset_s", "drift_ppm", "ties", "flagged", "rms_ms"
    );
    for c in &clocks {
        println!(
            "{:<11} {:>16.6} {:>12.3} {:>6} {:>8} {:>10.2}",
            c.name,
            c.fit.offset_s,
            c.fit.drift_ppm,
            c.fit.n_ties,
            c.ties.iter().filter(|t| t.flagged).count(),
            c.fit.rms_residual_s * 1e3
        );
        for w in &c.warnings {
            eprintln!("sync: warning: {}: {w}", c.name);
        }
    }
    if !a.quiet {
        eprintln!("sync: {} written", target.display());
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("sync", run)
}
