//! `baseline-lsq`: the platform's heading from four UWB tags by a constrained Gauss–Markov
//! adjustment per epoch (seed 4.3, 7.4; lib/core/src/baseline.rs).

use clap::Parser;
use nlos_tools::baseline::{self, ConstraintSet, Request};
use nlos_tools::main_with;
use std::path::PathBuf;

const EXAMPLE: &str = "\
Example:
  baseline-lsq out/t3
      one adjustment per UWB epoch of out/t3/synced/uwb.csv: the 12 corner coordinates of the
      four tags (campaign.toml [platform] tags, cyclic order, P2 − P1 along the body x-axis)
      under the rectangle constraints, approximate values from each tag's own AoA rays; writes
      out/t3/baselines/baselines.parquet (t, rx, ry, rz, c_xx … c_zz, sigma0_sq, accepted,
      status, …) with the direction r (4.43), Σ_rr (4.44)–(4.46) and the χ² test (α = 1 %).
  baseline-lsq out/t3 --track out/t3/fuse/dr.parquet --2d --constraints sides
      approximate values and the tags' slot-to-epoch motion from a track; tag heights held
      (seed 7.4.2); the known side lengths as extra constraints.";

/// Heading observations from a rectangle of four UWB tags (constrained least squares).
#[derive(Parser, Debug)]
#[command(name = "baseline-lsq", version, after_help = EXAMPLE)]
struct Args {
    /// campaign folder (reads synced/uwb.csv and campaign.toml)
    campaign: PathBuf,
    /// the UWB readings on the reference clock (default <campaign>/synced/uwb.csv)
    #[arg(long)]
    uwb: Option<PathBuf>,
    /// approximate values (and the motion between the tags' slots) from this track
    /// (t, x, y, z, q0..q3; e.g. fuse's dead reckoning)
    #[arg(long)]
    track: Option<PathBuf>,
    /// output table (default <campaign>/baselines/baselines.parquet)
    #[arg(long)]
    out: Option<PathBuf>,
    /// hold the tag heights at their approximate values (the seed's 2D run, 7.4.2)
    #[arg(long = "2d")]
    two_d: bool,
    /// constraint set: angles (right angles, 4.37) or sides (also the two known side lengths)
    #[arg(long, value_enum, default_value = "angles")]
    constraints: ConstraintSet,
    /// significance level of the global χ² test
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    alpha: f64,
    /// σ of AoA azimuth and elevation, degrees (default: the campaign's uwb.sigma_aoa_deg)
    #[arg(long, allow_negative_numbers = true)]
    sigma_aoa_deg: Option<f64>,
    /// σ of TDoA, m (default: the campaign's uwb.sigma_tdoa_m)
    #[arg(long, allow_negative_numbers = true)]
    sigma_tdoa_m: Option<f64>,
    /// slots per epoch (default: the campaign's uwb.slots_per_update)
    #[arg(long, allow_negative_numbers = true)]
    epoch_slots: Option<i64>,
    /// Gauss–Newton iteration cap
    #[arg(long, default_value_t = 50)]
    max_iter: usize,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("baseline-lsq");
    let req = Request {
        campaign: a.campaign,
        uwb: a.uwb,
        track: a.track,
        out: a.out,
        two_d: a.two_d,
        constraints: a.constraints,
        alpha: a.alpha,
        sigma_aoa_deg: a.sigma_aoa_deg,
        sigma_tdoa_m: a.sigma_tdoa_m,
        epoch_slots: a.epoch_slots,
        max_iter: a.max_iter,
        quiet: a.quiet,
    };
    req.check()?;
    let done = baseline::run(&req)?;
    done.outs.commit()?;
    if !req.quiet {
        eprintln!("{}", done.log);
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("baseline-lsq", run)
}
