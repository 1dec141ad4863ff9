//! `sync`: one time base for all sensors, from the camera (seed 7.2.2).

use clap::Parser;
use nlos_tools::main_with;
use nlos_tools::sync::{self, Request};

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

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("sync");
    let req = Request {
        campaign: a.campaign,
        out: a.out,
        k: a.k,
        skip_bad_rows: a.skip_bad_rows,
    };
    let done = sync::run(&req)?;
    done.outs.commit()?;
    print!("{}", done.printed);
    for w in &done.warnings {
        eprintln!("{w}");
    }
    if !a.quiet {
        eprintln!("sync: {} written", done.target.display());
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("sync", run)
}
