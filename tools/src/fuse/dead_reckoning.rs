//! `fuse --method dr` and `strapdown`: the dead reckoning over the stored signal rows, its track
//! in a store and written from it ([`streamed`]); or, where the signals are written or plotted
//! and for strapdown, over the whole IMU in memory ([`whole`]).

use nlos_core::dr::{self, BaroFix, BaroInput, DrRow, DrRun, Start};
use nlos_core::fusion::Event;
use nlos_core::store::Store;
use nlos_io::spill::Spill;
use std::path::Path;

use super::method::MethodKind;
use super::plan::Plan;
use super::{baro, imu, plots, signals, start, tables, Ctx, Data};
use crate::{progress, provenance};

/// How many samples each modification touched.
#[derive(Debug, Clone, Copy, Default)]
struct FlagCounts {
    zupt: usize,
    curve: usize,
    slope: usize,
}

impl FlagCounts {
    fn add(&mut self, f: &dr::Flags) {
        self.zupt += f.zupt as usize;
        self.curve += f.curve as usize;
        self.slope += f.slope as usize;
    }
}

/// The run's one-line summary.
fn log_line(ctx: &Ctx, plan: &Plan, start_from: &str, samples: usize, c: FlagCounts) -> String {
    format!(
        "fuse: {}: {samples} samples ({} gaps bridged), start from {start_from}; ZUPT {}, curve speed {}, slope speed {} samples; wrote {}",
        plan.run_name,
        ctx.bridged,
        c.zupt,
        c.curve,
        c.slope,
        plan.out.display()
    )
}

/// Dead reckoning over the stored signal rows: the heights fused are the feed's events, the
/// track goes to a store of `--memory` MB (the rest in a temporary file) and is written from it.
/// Returns the log line.
pub(super) fn streamed(
    ctx: &Ctx,
    plan: &Plan,
    s: signals::Streamed,
    events: &[Event],
    baro_ref: Option<&baro::BaroRef>,
) -> anyhow::Result<String> {
    let start::Started {
        imu,
        mut rows,
        start,
        from: start_from,
        baro_events,
    } = start::start_streamed(ctx, s, events)?;
    let fixes: Vec<BaroFix> = baro_events
        .iter()
        .flatten()
        .filter_map(|e| match *e {
            Event::Baro { t, z } => Some(BaroFix { t, z }),
            _ => None,
        })
        .collect();
    let run = DrRun {
        t: &imu.t,
        dt: imu.dt0,
        start: &start,
        cfg: &ctx.cfg.dr,
        fixes: &fixes,
    };
    let spill_dir = plan.out_tmp.parent().unwrap_or(Path::new("."));
    let mut track: Spill<DrRow> = Spill::new(spill_dir, ctx.req.memory_bytes());
    let mut counts = FlagCounts::default();
    let pb = progress(imu.t.len() as u64, &plan.run_name, ctx.req.quiet);
    let mut keep = |row: &DrRow| {
        counts.add(&row.flags);
        track.push(*row);
    };
    dr::run_rows(&run, &mut rows, &mut keep, &mut |k| {
        pb.set_position(k as u64)
    });
    pb.finish_and_clear();
    let run_name = plan.run_name.as_str();
    if let Some(w) = rows
        .check()
        .map_err(|e| anyhow::anyhow!("{run_name}: {e}"))?
    {
        eprintln!("fuse: warning: {run_name}: the processed signals: {w}");
    }
    let (signals_spilled, read_twice) = (rows.most_spilled(), rows.read_twice());
    drop(rows);
    let mut inputs = vec![ctx.imu_path.display().to_string()];
    inputs.extend(baro_ref.map(|r| r.path.display().to_string()));
    let prov = provenance("fuse", inputs).with("nlos.method", run_name);
    tables::write_track(track.len(), ctx.req.every, &plan.out_tmp, &prov, |idx| {
        tables::TrackPart::of_dr_rows(&mut track, idx)
            .map_err(|e| nlos_io::IoError::content(&plan.out, e))
    })?;
    if let Some(w) = track.warning() {
        eprintln!("fuse: warning: {run_name}: the track: {w}");
    }
    let mut log = log_line(ctx, plan, &start_from, imu.t.len(), counts);
    let spilled = track.most_spilled() + signals_spilled;
    if spilled > 0 {
        log.push_str(&format!(
            "; {spilled} rows of the track and the signals waited in temporary files (--memory)"
        ));
    }
    if read_twice {
        log.push_str(&format!("; {}", super::signals::READ_TWICE));
    }
    Ok(log)
}

/// Dead reckoning or strapdown over the whole IMU (for strapdown, and for `dr` when its signals
/// are written or plotted); returns the log line.
pub(super) fn whole(
    ctx: &Ctx,
    plan: &Plan,
    mut imu: imu::Imu,
    loaded: &crate::events::Loaded,
    baro_ref: Option<&baro::BaroRef>,
    motion_start: Option<f64>,
) -> anyhow::Result<String> {
    let mut sig = dr::process(&imu.slices(), &ctx.cfg.dr);
    let data = Data {
        imu: &imu,
        sig: &sig,
    };
    let (start, start_from) = start::start_pose(ctx, data, &loaded.events, motion_start)?;
    // strapdown reads the raw IMU only; the dead reckoning the times, the barometer and the
    // prediction's signals, unless its signals are written or plotted
    if ctx.req.method.kind == MethodKind::Strapdown {
        sig = Default::default();
    } else if plan.signals.is_none() && plan.plots.is_none() {
        imu.drop_motion();
        sig.keep_predictor_inputs();
    }
    let mut inputs = vec![ctx.imu_path.display().to_string()];
    let baro = match baro_ref {
        Some(r) => {
            inputs.push(r.path.display().to_string());
            Some(baro::load_baro(r, &imu, ctx.imu_path)?)
        }
        None => None,
    };
    let data = Data {
        imu: &imu,
        sig: &sig,
    };
    let dr_start = DrStart {
        start: &start,
        from: &start_from,
    };
    run_dr(ctx, data, baro, inputs, &dr_start, plan)
}

/// The start pose and how it was found (for the log line).
struct DrStart<'a> {
    start: &'a Start,
    from: &'a str,
}

/// Dead reckoning (with `baro` the barometric height) or plain strapdown; returns the log line.
fn run_dr(
    ctx: &Ctx,
    data: Data,
    baro: Option<baro::BaroData>,
    inputs: Vec<String>,
    start: &DrStart,
    plan: &Plan,
) -> anyhow::Result<String> {
    let (req, imu) = (ctx.req, data.imu);
    let (start_from, start) = (start.from, start.start);
    let run_name = plan.run_name.as_str();
    let pb = progress(imu.t.len() as u64, run_name, req.quiet);
    let strapdown = req.method.kind == MethodKind::Strapdown;
    let track = if strapdown {
        dr::strapdown(&imu.slices(), start)
    } else {
        let baro = baro.as_ref().map(|d| BaroInput {
            p_mobile: d.p_mobile,
            p_ref: &d.p_ref,
            temp_c: &d.temp_c,
            z_ref: d.z_ref,
        });
        dr::run(data.sig, &imu.t, start, &ctx.cfg.dr, baro.as_ref(), |k| {
            pb.set_position(k as u64)
        })
    };
    pb.finish_and_clear();
    let prov = provenance("fuse", inputs).with("nlos.method", run_name);
    tables::write_track(track.t.len(), req.every, &plan.out_tmp, &prov, |idx| {
        Ok(tables::TrackPart::of_dr(&track, idx, !strapdown))
    })?;
    if let (false, Some(p)) = (strapdown, &plan.signals) {
        tables::signals_table(imu, data.sig, &track).write(p, &prov)?;
    }
    if let (false, Some(p)) = (strapdown, &plan.plots) {
        plots::plots(p, imu, data.sig, &track)?;
    }
    let mut counts = FlagCounts::default();
    track.flags.iter().for_each(|f| counts.add(f));
    Ok(log_line(ctx, plan, start_from, imu.t.len(), counts))
}
