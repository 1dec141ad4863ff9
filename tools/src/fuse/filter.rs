//! The Kalman methods: the observations from the campaign's products, the filter, the smoother,
//! the diagnostics.

use anyhow::bail;
use nlos_core::dr::Start;
use nlos_core::fusion::{self, Diag, Event, EventKind, FuseConfig, Geometry};
use std::path::{Path, PathBuf};

use super::baro::BaroRef;
use super::imu::Imu;
use super::method::Obs;
use super::plan::Plan;
use super::signals::{SpilledRows, READ_TWICE};
use super::tables::{diag_table, write_track, TrackPart};
use super::track_stream::{TrackFile, TrackStream};
use super::{Ctx, Request};
use crate::events::Loaded;
use crate::{progress, provenance};
use nlos_core::store::PackedNodes;
use nlos_io::spill::Spill;

/// The observations the method fuses (uwb, milps, baseline) from their files, in time order; a
/// missing one is an error that says which tool makes it.
pub fn method_events(
    req: &Request,
    cfg: &FuseConfig,
    campaign: &nlos_io::config::Campaign,
    imu: &Imu,
    geo: &mut Geometry,
) -> anyhow::Result<Loaded> {
    let dir = req.campaign.as_path();
    let mut loaded = Loaded::default();
    let need = |path: &Path, tool: &str| -> anyhow::Result<()> {
        if !path.exists() {
            bail!(
                "--method {} needs {}: no such file (run `{tool}` first)",
                req.method.name,
                path.display()
            );
        }
        Ok(())
    };
    if req.method.fuses(Obs::Uwb) {
        let path = dir.join("synced/uwb.csv");
        need(&path, "sync")?;
        crate::events::uwb(&path, campaign, &mut loaded)?;
    }
    if req.method.fuses(Obs::Milps) {
        let path = cycles_path(req);
        need(&path, "milps-extract")?;
        crate::events::milps(&path, cfg, campaign, imu.dt0, geo, &mut loaded)?;
    }
    if req.method.fuses(Obs::Baseline) {
        let default = dir.join("baselines/baselines.parquet");
        let path = req.baselines.clone().unwrap_or(default);
        need(&path, "baseline-lsq")?;
        crate::events::baselines(&path, &mut loaded)?;
    }
    // loaded a kind at a time; the start search and the filter take them in time order
    loaded.events.sort_by(|x, y| x.t().total_cmp(&y.t()));
    Ok(loaded)
}

/// --cycles, else the campaign's milps/cycles.parquet.
pub fn cycles_path(req: &Request) -> PathBuf {
    let default = req.campaign.join("milps/cycles.parquet");
    req.cycles.clone().unwrap_or(default)
}

/// What the filter leaves for the tables and the log line.
pub struct Filtered {
    /// the tracks and diagnostics (the filtered rows were written as they settled)
    fused: fusion::FusedTrack<TrackStream>,
    /// the files read (the provenance)
    inputs: Vec<String>,
    /// what was fused, for the log line
    sources: Vec<String>,
    /// IMU samples
    samples: usize,
    /// the most track rows, smoother nodes and signal rows that waited in temporary files at once
    spilled: usize,
    /// whether the IMU's file was read twice (its columns more than --memory)
    read_twice: bool,
}

/// The events a Kalman run fuses (with --baro also the barometric heights), in time order, and
/// where they came from.
pub struct Prepared {
    events: Vec<Event>,
    /// the files read (the provenance)
    inputs: Vec<String>,
    /// what was fused, for the log line
    sources: Vec<String>,
}

/// The loaded events with the barometric heights (made from `baro`'s reference), sorted.
pub fn prepare(
    ctx: &Ctx,
    loaded: Loaded,
    baro: Option<(Vec<Event>, &BaroRef)>,
) -> anyhow::Result<Prepared> {
    let mut inputs = vec![ctx.imu_path.display().to_string()];
    inputs.extend(loaded.inputs);
    let mut events = loaded.events;
    let mut sources = loaded.sources;
    if let Some((heights, r)) = baro {
        inputs.push(r.path.display().to_string());
        sources.push(format!("{} barometric heights", heights.len()));
        events.extend(heights);
    }
    // the heights merged in (a stable sort: at one time the readings before the heights)
    events.sort_by(|x, y| x.t().total_cmp(&y.t()));
    Ok(Prepared {
        events,
        inputs,
        sources,
    })
}

/// What the filter runs on: the IMU down to its times and signals.
pub struct FilterRun<'a> {
    /// the request
    pub req: &'a Request,
    /// its parameters
    pub cfg: &'a FuseConfig,
    /// sensors, levers, coils
    pub geo: &'a Geometry,
    /// the IMU's times, s
    pub t: &'a [f64],
    /// their median interval, s
    pub dt: f64,
    /// the start pose
    pub start: &'a Start,
    /// the outputs
    pub plan: &'a Plan,
}

/// The filter (and smoother) over the prepared events; the filtered track is written to the
/// plan's temporary path while the smoother runs.
pub fn run_filter(
    r: &FilterRun,
    sig: &mut SpilledRows,
    prepared: Prepared,
) -> anyhow::Result<Filtered> {
    let (req, plan) = (r.req, r.plan);
    let Prepared {
        events,
        inputs,
        sources,
    } = prepared;
    let run_name = plan.run_name.as_str();
    let pb = progress(r.t.len() as u64, run_name, req.quiet);
    let run_inputs = fusion::Inputs {
        t: r.t,
        dt: r.dt,
        start: r.start,
        cfg: r.cfg,
        geo: r.geo,
        events: &events,
        smooth: req.smooth,
    };
    let spill_dir = plan.out_tmp.parent().unwrap_or(Path::new("."));
    let mut nodes = PackedNodes(Spill::new(spill_dir, req.memory_bytes()));
    // the filtered track is written as its rows settle, the rest while the smoother's pass runs
    let file = TrackFile {
        tmp: plan.out_tmp.clone(),
        target: plan.out.clone(),
        prov: provenance("fuse", inputs.clone()).with("nlos.method", run_name),
        every: req.every,
        rows: r.t.len(),
        group: nlos_io::table::ROW_GROUP,
    };
    let rows = TrackStream::start(file, spill_dir, req.memory_bytes())?;
    let write = |rows: &mut TrackStream, _: &[Diag]| rows.finish(&plan.out);
    let progress = |k: usize| pb.set_position(k as u64);
    let (fused, written) =
        fusion::run_with_beside(&run_inputs, sig, &mut nodes, rows, progress, write);
    pb.finish_and_clear();
    written?;
    if let Some(w) = fused.rows.warning() {
        eprintln!("fuse: warning: {run_name}: the track: {w}");
    }
    if let Some(w) = sig
        .check()
        .map_err(|e| anyhow::anyhow!("{run_name}: {e}"))?
    {
        eprintln!("fuse: warning: {run_name}: the processed signals: {w}");
    }
    if let Some(e) = nodes.0.error() {
        bail!("{run_name}: the smoother's nodes: {e}");
    }
    if let Some(w) = nodes.0.warning() {
        eprintln!("fuse: warning: {run_name}: the smoother's nodes: {w}");
    }
    Ok(Filtered {
        inputs,
        sources,
        samples: r.t.len(),
        spilled: nodes.0.most_spilled() + fused.rows.most_spilled() + sig.most_spilled(),
        read_twice: sig.read_twice(),
        fused,
    })
}

/// Write the smoothed track and the diagnostics (the track is written by [`run_filter`]);
/// returns the log line.
pub fn write_filtered(
    done: &Filtered,
    start_from: &str,
    bridged: usize,
    plan: &Plan,
) -> anyhow::Result<String> {
    let run_name = plan.run_name.as_str();
    let prov = provenance("fuse", done.inputs.clone()).with("nlos.method", run_name);
    // (the filtered track was written beside the smoother's pass, `run_filter`)
    let (fused, inputs) = (&done.fused, &done.inputs);
    let mut wrote = vec![plan.out.display().to_string()];
    if let Some((sp, sp_tmp)) = &plan.smooth {
        let sname = format!("{run_name}+smooth");
        let prov = provenance("fuse", inputs.clone()).with("nlos.method", &sname);
        let (t, x, sd) = (&fused.smooth_t, &fused.smooth_x, &fused.smooth_sd);
        write_track(t.len(), 1, sp_tmp, &prov, |idx| {
            Ok(TrackPart::of_slices(t, x, sd, idx))
        })?;
        wrote.push(sp.display().to_string());
    }
    let (dpath, dpath_tmp) = plan.diag.as_ref().expect("planned for the filter methods");
    diag_table(&fused.diag).write(dpath_tmp, &prov)?;
    let mut log = update_counts(&fused.diag);
    if let Some(w) = lost_lock_warning(run_name, &fused.lost_locks) {
        eprintln!("{w}");
    }
    if done.spilled > 0 {
        log.push_str(&format!(
            "; {} rows of the track, the smoother's nodes and the signals waited in temporary files (--memory)",
            done.spilled
        ));
    }
    if done.read_twice {
        log.push_str(&format!("; {READ_TWICE}"));
    }
    if fused.smoother_failures > 0 {
        log.push_str(&format!(
            "; warning: {} smoother nodes could not be solved and keep their filtered estimate",
            fused.smoother_failures
        ));
    }
    if let Some((b, sd)) = fused.gyro_z_bias {
        log.push_str(&format!(
            "; gyro z bias {:+.4} ± {:.4} °/s",
            b.to_degrees(),
            sd.to_degrees()
        ));
    }
    let sources = &done.sources;
    Ok(format!(
        "fuse: {run_name}: {} samples ({} gaps bridged), start from {start_from}; {}{log}; wrote {} and {}",
        done.samples,
        bridged,
        if sources.is_empty() { "no observations".to_string() } else { sources.join(", ") },
        wrote.join(", "),
        dpath.display()
    ))
}

/// The lost locks the warning line spells out; the rest are counted (the diag table's `lock`
/// column has every one).
const LOST_LOCKS_SHOWN: usize = 5;

/// One warning line for the lost locks of a run (docs/fuse.md "Lost lock").
fn lost_lock_warning(run_name: &str, lost: &[fusion::LostLock]) -> Option<String> {
    let mut each: Vec<String> = lost
        .iter()
        .take(LOST_LOCKS_SHOWN)
        .map(|l| {
            let from = match l.rerun_from_t {
                Some(t) => format!("re-run from {t:.1} s with a widened prior"),
                None => "the prior widened there".to_string(),
            };
            format!(
                "at {:.1} s ({} of the last {} {} updates rejected, the first at {:.1} s; {from})",
                l.detected_t, l.rejected, l.window, l.kind, l.first_rejected_t
            )
        })
        .collect();
    if lost.len() > LOST_LOCKS_SHOWN {
        each.push(format!(
            "and {} more, the last at {:.1} s (the diag table's lock column)",
            lost.len() - LOST_LOCKS_SHOWN,
            lost[lost.len() - 1].detected_t
        ));
    }
    (!each.is_empty()).then(|| {
        format!(
            "fuse: warning: {run_name}: lost lock {} time{}: {}",
            lost.len(),
            if lost.len() == 1 { "" } else { "s" },
            each.join("; ")
        )
    })
}

/// Per observation kind: updates, rejections and the NIS per observation.
fn update_counts(dg: &[Diag]) -> String {
    let mut log = String::new();
    for kind in EventKind::OBSERVED {
        let ds: Vec<_> = dg.iter().filter(|d| d.kind == kind).collect();
        if ds.is_empty() {
            continue;
        }
        let used: Vec<_> = ds.iter().filter(|d| !d.rejected && d.dof > 0).collect();
        let nis = used.iter().map(|d| d.nis).sum::<f64>()
            / used.iter().map(|d| d.dof).sum::<usize>().max(1) as f64;
        log.push_str(&format!(
            "; {kind}: {} updates, {} rejected whole, {} readings by innovation test, {} by χ², NIS per observation {:.2}",
            ds.len(),
            ds.len() - used.len(),
            ds.iter().map(|d| d.n_innov_rejected).sum::<usize>(),
            ds.iter().map(|d| d.n_chi2_rejected).sum::<usize>(),
            nis
        ));
    }
    log
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loss(t: f64) -> fusion::LostLock {
        fusion::LostLock {
            kind: EventKind::Milps,
            first_rejected_t: t - 4.0,
            detected_t: t,
            rejected: 4,
            window: 10,
            rerun_from_t: Some(t - 5.0),
        }
    }

    #[test]
    fn the_lost_lock_line_names_five_and_counts_the_rest() {
        assert_eq!(lost_lock_warning("milps", &[]), None);
        let one = lost_lock_warning("milps", &[loss(10.0)]).unwrap();
        assert!(
            one.contains("lost lock 1 time: at 10.0 s") && !one.contains("more"),
            "{one}"
        );
        let many: Vec<_> = (1..=7).map(|i| loss(10.0 * i as f64)).collect();
        let line = lost_lock_warning("milps", &many).unwrap();
        assert!(
            line.starts_with("fuse: warning: milps: lost lock 7 times: at 10.0 s"),
            "{line}"
        );
        assert_eq!(line.matches("updates rejected").count(), 5, "{line}");
        assert!(
            line.ends_with("and 2 more, the last at 70.0 s (the diag table's lock column)"),
            "{line}"
        );
        assert!(!line.contains('\n'));
    }
}
