//! `simulate`: write a ground-truth campaign (raw streams and truth) for a campaign config.

use anyhow::Context;
use clap::Parser;
use nlos_io::config::{load_campaign, to_toml};
use nlos_io::outputs::Outputs;
use nlos_tools::campaign_files::{write_campaign_tables, SimStreams};
use nlos_tools::{main_with, progress, provenance};
use std::path::PathBuf;
use std::time::Instant;

const EXAMPLE: &str = "\
Example:
  simulate --config configs/campaigns/t1.toml --out out/t1
      writes out/t1/campaign.toml, out/t1/raw/{imu_mobile.parquet, imu_ref.parquet, uwb.csv,
      camera_events.csv} and out/t1/truth/{trajectory.parquet, clocks.csv, milps.parquet,
      crossings.csv}; the same config and seed give the same files.
  simulate --config configs/campaigns/t2.toml --out out/t2 --seed 7 --force
  simulate --config configs/campaigns/t1.toml --out out/t1-v3 --vary 3 --name t1-v3
      t1 with its start, speed, turns, ramps, vibration, hard iron, screen readings and UWB
      varied (draws of seed 3; campaign.toml's [vary] lists them), named t1-v3 in its tables

Every parameter has the seed's value as its default (docs/campaign-config.md). The output folder is
assembled aside and moved into place only when complete; an existing folder is replaced only with
--force, and only if simulate wrote it.";

/// Simulate a measurement campaign of the seed's test field: mobile IMU (200 Hz), reference IMU,
/// UWB AoA/TDoA, camera events and the truth, in the files of CONTRACT.md.
#[derive(Parser, Debug)]
#[command(name = "simulate", version, after_help = EXAMPLE)]
struct Args {
    /// campaign configuration (TOML), e.g. configs/campaigns/t1.toml
    #[arg(long)]
    config: PathBuf,
    /// output campaign folder
    #[arg(long)]
    out: PathBuf,
    /// random seed (default: the config's `seed`)
    #[arg(long)]
    seed: Option<u64>,
    /// vary what real campaigns vary (start and stop accelerations, rest, speed, turn radii,
    /// vibration, hard-iron offset, screen readings, the tags' read phase, gross UWB rate, the
    /// way down the ramps, slowing before an uphill ramp) with draws of this seed from the ranges
    /// of docs/generalize.md; written into campaign.toml [vary]
    #[arg(long)]
    vary: Option<u64>,
    /// the campaign's name in campaign.toml and in every table made from it (default: the
    /// config's `name`)
    #[arg(long, value_parser = campaign_name)]
    name: Option<String>,
    /// replace an existing output folder
    #[arg(long)]
    force: bool,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
}

/// A campaign name: not empty, one line.
fn campaign_name(s: &str) -> Result<String, String> {
    if s.trim().is_empty() || s.contains(['\n', '\r']) {
        return Err("a campaign name is one non-empty line".into());
    }
    Ok(s.to_string())
}

fn run() -> anyhow::Result<()> {
    let args = nlos_tools::parse_args::<Args>("simulate");
    let mut campaign = load_campaign(&args.config)?;
    if let Some(name) = &args.name {
        campaign.config.name = name.clone();
    }
    if let Some(v) = args.vary {
        nlos_sim::vary::vary(&mut campaign.config, v);
        campaign
            .config
            .validate(&campaign.testfield)
            .map_err(|e| anyhow::anyhow!("{}: --vary {v}: {e}", args.config.display()))?;
    }
    let seed = args.seed.unwrap_or(campaign.config.seed);
    let mut outs = Outputs::new("simulate");
    outs.input(&args.config)?
        .input(&campaign.testfield_source)?;
    if !args.force && args.out.exists() {
        anyhow::bail!(
            "{}: output folder exists (pass --force to replace it)",
            args.out.display()
        );
    }
    let out = outs.dir(&args.out)?;
    let pb = progress(1000, "simulate", args.quiet);
    let t0 = Instant::now();
    let (cfg, tf) = (&campaign.config, &campaign.testfield);
    let plan =
        nlos_sim::sensors::plan(cfg, tf).with_context(|| format!("{}", args.config.display()))?;
    let env = nlos_sim::imu::Environment::new(cfg, tf, seed, plan.motion.t_end);
    pb.set_message("readings");
    let sim = nlos_sim::sensors::readings(cfg, tf, &plan, &env, seed);
    let mut streams = SimStreams {
        mobile: nlos_sim::imu::MobileImu::new(cfg, &plan.motion, &env, seed),
        reference: nlos_sim::imu::ReferenceImu::new(cfg, tf, &env, seed, plan.motion.t_end)
            .with_context(|| format!("{}", args.config.display()))?,
        truth: nlos_sim::sensors::Truth::new(cfg, &plan.motion),
    };
    let inputs = vec![
        args.config.display().to_string(),
        campaign.testfield_source.display().to_string(),
        format!("seed={seed}"),
    ];
    let prov = provenance("simulate", inputs);
    let imu_samples = streams.mobile.len();
    pb.set_message("simulating and writing");
    write_campaign_tables(&out, &sim, &mut streams, &prov, &mut |f| {
        pb.set_position((f * 1000.0) as u64)
    })?;
    let resolved = campaign.resolved(seed);
    let header = format!(
        "# Written by simulate {} from {} (seed {seed}); the test field is inline so the folder stands alone.\n",
        nlos_tools::VERSION,
        args.config.display()
    );
    let text = to_toml(&resolved, "campaign.toml")?;
    std::fs::write(out.path("campaign.toml")?, header + &text).context("campaign.toml")?;
    let dir = out.target().to_path_buf();
    outs.commit()?;
    pb.finish_and_clear();
    eprintln!(
        "simulate: {} — {:.1} s on the reference clock, {:.1} m driven, {} IMU samples, {} UWB readings, {} crossings; simulated and written in {:.2} s",
        dir.display(),
        sim.duration_s,
        sim.path_length_m,
        imu_samples,
        sim.uwb.len(),
        sim.crossings.len(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("simulate", run)
}
