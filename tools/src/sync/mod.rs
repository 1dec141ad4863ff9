//! `sync`: one time base for all sensors, from the camera (seed 7.2.2).

mod clocks;
mod report;
mod stream;
mod tables;

use anyhow::{bail, Context};
use nlos_io::outputs::Outputs;
use nlos_io::table::rewrite_parquet;
use nlos_io::Table;
use std::path::PathBuf;

use crate::camera::EventKind;
use crate::provenance;
use crate::uwb::BadRow;
use clocks::{Clock, ClockName, FitRule, Switching};

/// One run, as the command line gives it.
pub struct Request {
    /// the campaign folder
    pub campaign: PathBuf,
    /// the output folder (default <campaign>/synced)
    pub out: Option<PathBuf>,
    /// outlier limit K
    pub k: f64,
    /// leave unusable UWB rows out instead of stopping
    pub skip_bad_rows: bool,
}

/// The staged outputs, the table to print, the warnings and where the folder goes.
pub struct Finished {
    /// commit() moves them into place
    pub outs: Outputs,
    /// the clock table for stdout
    pub printed: String,
    /// warning lines for stderr
    pub warnings: Vec<String>,
    /// the output folder
    pub target: PathBuf,
}

/// The camera's events: the only clock that needs no model.
pub struct Camera {
    /// raw/camera_events.csv
    pub path: PathBuf,
    /// the table as read (written to synced/ unchanged)
    pub table: Table,
    /// each event's kind
    pub kinds: Vec<EventKind>,
    /// times, s
    pub t: Vec<f64>,
    /// values (slot numbers, point ids)
    pub values: Vec<Option<String>>,
    /// frames per second
    pub fps: f64,
}

impl Camera {
    fn read(path: PathBuf, fps: f64) -> anyhow::Result<Camera> {
        let table = Table::read(&path)?;
        let (kinds, t, values) = (
            table.strs("kind")?,
            table.f64s("t")?,
            table.opt_strs("value")?,
        );
        crate::camera::check_order(&path, &t)?;
        let kinds = crate::camera::check_events(&path, &kinds)?;
        Ok(Camera {
            path,
            table,
            kinds,
            t,
            values,
            fps,
        })
    }
    /// The rows of one kind.
    pub fn of_kind(&self, k: EventKind) -> Vec<usize> {
        (0..self.kinds.len())
            .filter(|&i| self.kinds[i] == k)
            .collect()
    }
    /// Half a frame, s: an event is seen on the first frame after it.
    pub fn half_frame(&self) -> f64 {
        0.5 / self.fps
    }
    /// The frame quantisation's σ, s.
    pub fn frame_sigma(&self) -> f64 {
        (1.0 / self.fps) / 12f64.sqrt()
    }
}

/// raw/uwb.csv checked as it is read: an error at the first bad row, or with `skip` every bad
/// one left out and returned.
fn read_uwb(
    path: &std::path::Path,
    campaign: &nlos_io::config::Campaign,
    skip: bool,
) -> anyhow::Result<Option<(Table, Vec<BadRow>)>> {
    if !path.exists() {
        return Ok(None);
    }
    let tab = Table::read(path)?;
    let (tags, ids) = crate::uwb::campaign_ids(&campaign.config, &campaign.testfield);
    let (_, bad) = crate::uwb::check_uwb_rows(path, &tab, &tags, &ids, skip)?;
    if let (Some(b), false) = (bad.first(), skip) {
        bail!("{} (--skip-bad-rows leaves such rows out)", b.message);
    }
    Ok(Some((tab, bad)))
}

/// An IMU stream copied into synced/ with its t on the reference clock, a row group at a time;
/// the clock is handed back for the tables.
fn copy_synced(
    raw: &std::path::Path,
    staged: &std::path::Path,
    prov: &nlos_io::provenance::Provenance,
    clock: Clock,
) -> anyhow::Result<Clock> {
    let fit = clock.fit;
    rewrite_parquet(raw, staged, prov, |t| tables::map_t(t, fit))?;
    Ok(clock)
}

/// Run one request: read, fit every clock, write the staged folder (the caller commits it).
pub fn run(req: &Request) -> anyhow::Result<Finished> {
    let dir = &req.campaign;
    if !(req.k.is_finite() && req.k > 0.0) {
        bail!("--k {}: must be a positive number", crate::num(req.k));
    }
    let campaign_path = dir.join("campaign.toml");
    let campaign = nlos_io::config::load_campaign(&campaign_path)?;
    let cfg = &campaign.config;
    let target = req.out.clone().unwrap_or_else(|| dir.join("synced"));
    let mut outs = Outputs::new("sync");
    outs.protect(dir)?
        .input(&campaign_path)?
        .input(&dir.join("raw"))?;
    let out = outs.dir(&target)?;
    let cam = Camera::read(dir.join("raw/camera_events.csv"), cfg.camera.fps)?;
    let rule = FitRule { k: req.k };
    let sw = Switching {
        first: cfg.milps.first_slot_start_s,
        half_period: cfg.milps.half_period_s,
    };
    let (uwb_path, ref_path) = (dir.join("raw/uwb.csv"), dir.join("raw/imu_ref.parquet"));
    // streams a recorded campaign may lack: their clocks are skipped, the rest is still tied
    let missing: Vec<String> = [&uwb_path, &ref_path]
        .iter()
        .filter(|p| !p.exists())
        .map(|p| p.display().to_string())
        .collect();
    let raw_uwb = read_uwb(&uwb_path, &campaign, req.skip_bad_rows)?;
    let mut clocks: Vec<Clock> = Vec::new();
    // the UWB readings without the rows left out: the bound's span and synced/uwb.csv
    let kept_uwb = raw_uwb.as_ref().map(|(raw, bad)| {
        let rows: Vec<usize> = bad.iter().map(|b| b.row).collect();
        raw.without_rows(&rows)
    });
    if let Some(kept) = &kept_uwb {
        let span = tables::slot_span(kept, cfg.uwb.slot_s)?;
        clocks.push(clocks::uwb_clock(&cam, cfg.uwb.slot_s, span, rule)?);
    }
    let imu_path = dir.join("raw/imu_mobile.parquet");
    let prov = provenance("sync", vec![dir.join("raw").display().to_string()]);
    // each IMU stream tied from the columns the fit reads, then copied with its clock mapped,
    // both a row group at a time: no whole IMU column in memory (the outputs are staged either
    // way). The mobile stream's motion first and alone: its running sums are the run's largest
    // memory. Then the two streams side by side, each on a thread (they share nothing).
    let motion = stream::motion_events(&imu_path)?;
    let mobile_out = out.path("imu_mobile.parquet")?;
    let ref_out = match ref_path.exists() {
        true => Some(out.path("imu_ref.parquet")?),
        false => None,
    };
    let (mobile, reference) = std::thread::scope(|s| {
        let reference = ref_out.as_ref().map(|dst| {
            s.spawn(|| {
                clocks::reference_clock(&ref_path, sw, rule)
                    .and_then(|c| copy_synced(&ref_path, dst, &prov, c))
            })
        });
        let mobile = clocks::mobile_clock(&imu_path, motion, &cam, sw, rule)
            .and_then(|c| copy_synced(&imu_path, &mobile_out, &prov, c));
        let reference =
            reference.map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        (mobile, reference)
    });
    // the mobile stream's error first, as when the two ran in turn
    clocks.push(mobile?);
    if let Some(reference) = reference {
        clocks.push(reference?);
    }
    let model = |n: ClockName| {
        clocks
            .iter()
            .find(|c| c.name == n)
            .expect("fitted above")
            .fit
    };
    let skipped: &[BadRow] = raw_uwb.as_ref().map_or(&[], |(_, bad)| bad);
    if let Some(kept) = kept_uwb {
        let uwb = tables::synced_uwb(kept, model(ClockName::Uwb), cfg.uwb.slot_s)?;
        uwb.write(&out.path("uwb.csv")?, &prov)?;
    }
    cam.table.write(&out.path("camera_events.csv")?, &prov)?;
    tables::clock_models(&clocks).write(&out.path("clock_models.csv")?, &prov)?;
    tables::ties_table(&clocks).write(&out.path("ties.csv")?, &prov)?;
    let r = report::report(&cfg.name, &clocks, skipped);
    std::fs::write(out.path("report.md")?, &r).context("report.md")?;
    let mut warnings = skipped_warning(&uwb_path, skipped);
    for m in &missing {
        warnings.push(format!("sync: warning: {m}: no such stream; its clock is skipped and synced/ holds no copy of it"));
    }
    for c in &clocks {
        warnings.extend(
            c.warnings
                .iter()
                .map(|w| format!("sync: warning: {}: {w}", c.name.name())),
        );
    }
    Ok(Finished {
        outs,
        printed: report::printed(&clocks),
        warnings,
        target,
    })
}

/// The one warning line for the UWB rows left out (the first ten rows named).
fn skipped_warning(path: &std::path::Path, skipped: &[BadRow]) -> Vec<String> {
    let Some(first) = skipped.first() else {
        return Vec::new();
    };
    let rows: Vec<String> = skipped
        .iter()
        .take(10)
        .map(|b| (b.row + 1).to_string())
        .collect();
    vec![format!(
        "sync: warning: {}: {} rows left out (rows {}{}); the first: {}",
        path.display(),
        skipped.len(),
        rows.join(", "),
        if skipped.len() > 10 { ", …" } else { "" },
        first.message
    )]
}
