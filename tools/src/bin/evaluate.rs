//! `evaluate`: accuracy of tracks at the control-point crossings (MQA, eq. 7.2) and against the
//! truth (APE), with tables, a Markdown report and plots.

use anyhow::{bail, Context};
use clap::Parser;
use nlos_io::outputs::Outputs;
use nlos_tools::evaluate::{self, PlotFormat, Request, Summary};
use nlos_tools::{main_with, progress, provenance};
use rayon::prelude::*;
use std::path::PathBuf;

const EXAMPLE: &str = "\
Example:
  evaluate out/t1
      evaluates every out/t1/fuse/*.parquet at the control-point crossings of
      out/t1/raw/camera_events.csv (out/t1/synced/ if present) and, since out/t1/truth/ exists,
      against the truth; writes out/t1/eval/{summary.csv, deviations.csv, report.md, plots}.
  evaluate out/t1 out/t2 out/t3 --summary out/summary.csv      several campaigns, one summary
  evaluate out/t1 --track my.parquet --method uwb --tum out/tum  one track; TUM files for evo_ape

A track needs t, x, y, z (reference clock, m); with q0..q3 the crossing lever arm
(platform.crossing_lever_m) is applied through the orientation and the yaw is evaluated.

With truth/trajectory.parquet the readings are checked too (eval/readings.csv and the report):
each UWB reading of synced/uwb.csv and each MILPS cycle of milps/cycles.parquet (against
truth/milps.parquet) as z = residual at the true state / the σ fuse gives it (--fuse-config,
default fuse's defaults); the mean z² per component within 4σ against its 95 % band, the
readings beyond 4σ (gross) counted apart:
  evaluate out/t1 --fuse-config my-fuse.toml        the σ of my-fuse.toml's [obs]";

/// Evaluate tracks against the control points (MQA, seed eq. 7.2) and the truth.
#[derive(Parser, Debug)]
#[command(name = "evaluate", version, after_help = EXAMPLE)]
struct Args {
    /// campaign folders
    #[arg(required = true)]
    campaigns: Vec<PathBuf>,
    /// track files (one campaign only; default: <campaign>/fuse/*.parquet)
    #[arg(long)]
    track: Vec<PathBuf>,
    /// method names of the tracks, in order (default: the track's `nlos.method` metadata, else its file name)
    #[arg(long)]
    method: Vec<String>,
    /// output folder (one campaign only; default <campaign>/eval)
    #[arg(long)]
    out: Option<PathBuf>,
    /// also write all campaigns' summary rows into this file
    #[arg(long)]
    summary: Option<PathBuf>,
    /// reference yaw from this track instead of the truth (e.g. the gyro-only track of route 3)
    #[arg(long)]
    yaw_ref: Option<PathBuf>,
    /// write TUM trajectory files (each track, and the truth at the track's times) into this folder
    #[arg(long)]
    tum: Option<PathBuf>,
    /// the σ the readings are checked against (fuse's --config; default fuse's own defaults)
    #[arg(long)]
    fuse_config: Option<PathBuf>,
    /// plot formats
    #[arg(long, value_delimiter = ',', default_value = "png,svg")]
    plots: Vec<PlotFormat>,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("evaluate");
    if a.campaigns.len() > 1 && (!a.track.is_empty() || a.out.is_some()) {
        bail!("--track and --out need exactly one campaign (with several, each uses its fuse/*.parquet and eval/)");
    }
    if !a.method.is_empty() && a.method.len() != a.track.len() {
        bail!(
            "--method given {} times for {} --track",
            a.method.len(),
            a.track.len()
        );
    }
    if let Some(s) = &a.summary {
        nlos_io::table::Format::of(s)?;
    }
    let mut outs = Outputs::new("evaluate");
    for d in &a.campaigns {
        nlos_tools::campaign_inputs(&mut outs, d, &["raw", "synced", "truth", "fuse", "milps"])?;
    }
    let summary_tmp = a.summary.as_ref().map(|p| outs.file(p)).transpose()?;
    let fuse = evaluate::fuse_config(a.fuse_config.as_deref())?;
    let req = Request {
        tracks: a.track,
        methods: a.method,
        out: a.out,
        yaw_ref: a.yaw_ref,
        tum: a.tum,
        fuse_config: a.fuse_config,
        plots: a.plots,
    };
    let pb = progress(a.campaigns.len() as u64, "evaluate", a.quiet);
    let results: Vec<anyhow::Result<(Vec<Summary>, Outputs)>> = a
        .campaigns
        .par_iter()
        .map(|d| {
            let r = evaluate::evaluate_campaign(d, &req, &fuse)
                .with_context(|| d.display().to_string());
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    let mut all = Vec::new();
    for r in results {
        let (summaries, staged) = r?;
        all.extend(summaries);
        outs.merge(staged);
    }
    for s in &all {
        eprintln!("{}", evaluate::log_line(s));
    }
    if let Some(path) = &summary_tmp {
        let inputs = a
            .campaigns
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        evaluate::summary_table(&all).write(path, &provenance("evaluate", inputs))?;
    }
    outs.commit()?;
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("evaluate", run)
}
