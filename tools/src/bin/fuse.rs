//! `fuse`: tracks from the IMU (dead reckoning, seed ch. 5) and, on top of it, the Kalman fusion.

use clap::Parser;
use nlos_core::dr::Start;
use nlos_core::fusion::FuseConfig;
use nlos_tools::fuse::method::{FilterArg, Method};
use nlos_tools::fuse::{self, parse_start, Request};
use nlos_tools::main_with;
use std::path::PathBuf;

const EXAMPLE: &str = "\
Example:
  fuse out/t1 --method dr
      dead reckoning (seed ch. 5) from out/t1/synced/imu_mobile.parquet: peak extraction,
      gravity compensation with tilt reset, the motion model (5.22) with its covariance (5.52),
      ZUPT, centripetal and slope speed; writes out/t1/fuse/dr.parquet
      (t, x, y, z, vx, vy, vz, q0..q3, sd_x, sd_y, sd_z, yaw, zupt).
  fuse out/t1 --method dr --baro                  + barometric height (LMS on the reference
                                                   IMU's pressure, 5.47/5.50): fuse/dr+baro.parquet
  fuse out/t1 --method strapdown                  plain integration of the raw signals (baseline)
  fuse out/t1 --method dr --signals out/t1/fuse/dr-signals.parquet --plot out/t1/fuse/dr.png
      also the extracted signals (rates, dynamic accelerations, variances, tilt, ZUPT, baro
      height) as a table, and plots of them (dr-rates.png, dr-acc.png, dr-height.png)
  fuse out/t1 --method uwb --smooth --timings     also one stderr line: each step's wall time
                                                   and page faults, and the peak memory
  evaluate out/t1                                  then: MQA at the control points

The start pose: --start X,Y,Z,YAW_DEG, else [platform.start] of campaign.toml (point or xyz, and
yaw_deg), else the route's first control point with the heading found from the first minute of
UWB (or MILPS) readings; truth/ is never read.
Kept for the campaign's other runs, beside the track: the start search in fuse/.start-search/, the
processed IMU signals in fuse/.signals/ (224 bytes a sample, for recordings whose columns fit
--memory) and the barometric heights in fuse/.baro/; a run with the same inputs reads them, bit for
bit what it would compute.
Parameters: --config FILE ([dr] table with the seed's values as defaults;
`fuse --print-config` prints them all, docs/fuse.md explains each).";

/// Fuse a campaign's streams into a track.
#[derive(Parser, Debug)]
#[command(name = "fuse", version, after_help = EXAMPLE)]
struct Args {
    /// campaign folder (reads synced/ and campaign.toml)
    #[arg(required_unless_present = "print_config")]
    campaign: Option<PathBuf>,
    /// print the default parameters as TOML (every key of --config) and exit
    #[arg(long)]
    print_config: bool,
    /// dr (dead reckoning, seed ch. 5), strapdown (plain integration), or what the Kalman filter
    /// fuses: uwb, milps, uwb+baseline, uwb+milps, milps+baseline, uwb+milps+baseline
    #[arg(long, default_value = "dr")]
    method: Method,
    /// the filter: ikf (default), ekf, akf-ll, akf-xx, ukf (overrides the config's filter.kind)
    #[arg(long, value_enum)]
    filter: Option<FilterArg>,
    /// also run the fixed-interval RTS smoother and write <out stem>+smooth.<ext> beside --out
    #[arg(long)]
    smooth: bool,
    /// Kalman methods and dr: MB each of the processed signals, the track and the smoother's
    /// nodes held in memory (default 32: 17, 13 and 15 minutes at 200 Hz); a longer run keeps
    /// the older ones in temporary files beside the track, which the system removes when fuse
    /// ends. The IMU's columns (50 minutes) are read once when they fit, else twice
    #[arg(long, value_name = "MB")]
    memory: Option<usize>,
    /// MILPS as distance and elevation (3.7)–(3.9), without the heading
    #[arg(long)]
    milps_free: bool,
    /// MILPS cycles (default <campaign>/milps/cycles.parquet)
    #[arg(long)]
    cycles: Option<PathBuf>,
    /// baselines (default <campaign>/baselines/baselines.parquet)
    #[arg(long)]
    baselines: Option<PathBuf>,
    /// per-update diagnostics table (default beside the track: <run>-diag.csv)
    #[arg(long)]
    diag: Option<PathBuf>,
    /// fuse the barometric height (needs the reference IMU's pressure)
    #[arg(long)]
    baro: bool,
    /// parameters (TOML; default: the seed's values)
    #[arg(long)]
    config: Option<PathBuf>,
    /// output track (default <campaign>/fuse/<method>.parquet)
    #[arg(long)]
    out: Option<PathBuf>,
    /// the mobile IMU stream (default <campaign>/synced/imu_mobile.parquet)
    #[arg(long)]
    imu: Option<PathBuf>,
    /// the reference IMU stream (default <campaign>/synced/imu_ref.parquet)
    #[arg(long = "ref")]
    reference: Option<PathBuf>,
    /// start pose X,Y,Z,YAW_DEG (local frame, m and degrees)
    #[arg(long, allow_hyphen_values = true, value_parser = parse_start)]
    start: Option<Start>,
    /// write the extracted signals to this table
    #[arg(long)]
    signals: Option<PathBuf>,
    /// plot the extracted signals (FILE.png → FILE-rates.png, FILE-acc.png, FILE-height.png)
    #[arg(long)]
    plot: Option<PathBuf>,
    /// write every n-th sample of the track
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
    /// print on stderr where the run's time went: each step's wall time and page faults, and
    /// the peak memory (also with --quiet)
    #[arg(long)]
    timings: bool,
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("fuse");
    if a.print_config {
        print!(
            "{}",
            nlos_io::config::to_toml(&FuseConfig::default(), "fuse config")?
        );
        return Ok(());
    }
    let req = Request {
        campaign: a.campaign.expect("required by clap"),
        method: a.method,
        filter: a.filter.map(Into::into),
        smooth: a.smooth,
        memory: a.memory,
        milps_free: a.milps_free,
        cycles: a.cycles,
        baselines: a.baselines,
        diag: a.diag,
        baro: a.baro,
        config: a.config,
        out: a.out,
        imu: a.imu,
        reference: a.reference,
        start: a.start,
        signals: a.signals,
        plot: a.plot,
        every: a.every,
        quiet: a.quiet,
        timings: a.timings,
    };
    req.check()?;
    let mut done = fuse::run(&req)?;
    done.outs.commit()?;
    done.timings.mark(fuse::Phase::Commit);
    if !req.quiet {
        eprintln!("{}", done.log);
    }
    if let Some(line) = done.timings.line("fuse") {
        eprintln!("{line}");
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("fuse", run)
}
