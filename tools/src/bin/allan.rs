//! `allan`: Allan-type deviations of IMU signals with confidence intervals, noise coefficients and
//! a log-log plot (seed 3.3.3, eqs. 3.12–3.15).

use clap::Parser;
use nlos_core::allan::{Kind, Taus};
use nlos_tools::allan::{self, parse_window, Request};
use nlos_tools::main_with;
use std::path::PathBuf;

const EXAMPLE: &str = "\
Example:
  allan static.parquet --columns gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z --out adev.csv --plot adev.png
      non-overlapping ADEV (the seed's estimator) at octave τ for six channels, the rate taken
      from the t column; prints N (random walk), B (bias instability) and K (rate random walk)
      per channel and draws all curves with their fitted lines.
  allan imu1.csv.gz --columns gyr_x --rate 100 --unit deg/s --kind oadev --taus log:10 --out o.csv
  allan adis.csv.gz --columns gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z --rate 100 --kind oadev \
      --unit gyr=deg/s,acc=g --out o.csv --kalibr imu.yaml --rostopic /imu/data
      also Kalibr's imu.yaml: accelerometer and gyroscope noise density (N) and random walk (K)
      in SI units, each the largest over the three axes, with the τ range of each fit.

Output columns: channel, tau_s, n_clusters, dev, ci_low, ci_high (68.3 % by default, from
equivalent degrees of freedom and the chi-square distribution; docs/allan.md), edf, m, kind.";

/// Allan deviation (adev, oadev, mdev, hdev, ohdev) of rate signals, exact in O(N) per τ.
#[derive(Parser, Debug)]
#[command(name = "allan", version, after_help = EXAMPLE)]
struct Args {
    /// input table (.parquet, .csv or .csv.gz)
    input: PathBuf,
    /// columns to analyse, comma-separated
    #[arg(long, value_delimiter = ',', required = true)]
    columns: Vec<String>,
    /// output table (.csv or .parquet)
    #[arg(long)]
    out: PathBuf,
    /// sample rate in Hz (default: from the t column; both given must agree)
    #[arg(long, allow_negative_numbers = true)]
    rate: Option<f64>,
    /// estimator: adev (non-overlapping, the seed's), oadev, mdev, hdev, ohdev
    #[arg(long, default_value = "adev", value_parser = parse_kind)]
    kind: Kind,
    /// τ values: octave, decade, log:N (N per decade), all (every m, O(N²)), or τ1,τ2,… in seconds
    #[arg(long, default_value = "octave")]
    taus: String,
    /// plot file (.png or .svg); may be given more than once
    #[arg(long)]
    plot: Vec<PathBuf>,
    /// write the noise coefficients to this table (.csv or .parquet)
    #[arg(long)]
    coeffs: Option<PathBuf>,
    /// probability of the confidence interval
    #[arg(long, default_value_t = 0.683, allow_negative_numbers = true)]
    conf: f64,
    /// unit of the input signals, for the coefficients: one for all (deg/s) or per column prefix
    /// (acc=g,gyr=deg/s); default by column name: acc_* m/s², gyr_* rad/s, mag_* mGs
    #[arg(long)]
    unit: Option<String>,
    /// also write Kalibr's IMU noise file (imu.yaml: the acc_* and gyr_* channels' N and K in SI
    /// units, the largest over the axes)
    #[arg(long, value_name = "IMU.yaml")]
    kalibr: Option<PathBuf>,
    /// the rostopic written into the Kalibr file
    #[arg(long, default_value = "/imu0")]
    rostopic: String,
    /// analyse only the rows with T0 ≤ t ≤ T1 (seconds of the t column), e.g. a campaign's rest
    #[arg(long, value_name = "T0,T1", allow_hyphen_values = true, value_parser = parse_window)]
    window: Option<(f64, f64)>,
    /// print the time spent reading and computing to stderr
    #[arg(long)]
    timing: bool,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
}

/// `--kind` (a clap value parser).
fn parse_kind(s: &str) -> Result<Kind, String> {
    Kind::parse(s).ok_or_else(|| format!("--kind {s}: expected adev, oadev, mdev, hdev or ohdev"))
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("allan");
    let taus = Taus::parse(&a.taus).map_err(|e| anyhow::anyhow!("--taus {e}"))?;
    let req = Request {
        input: a.input,
        columns: a.columns,
        out: a.out,
        rate: a.rate,
        kind: a.kind,
        taus: (taus, a.taus),
        plot: a.plot,
        coeffs: a.coeffs,
        conf: a.conf,
        unit: a.unit,
        kalibr: a.kalibr,
        rostopic: a.rostopic,
        window: a.window,
        timing: a.timing,
        quiet: a.quiet,
    };
    req.check()?;
    let done = allan::run(&req)?;
    done.outs.commit()?;
    print!("{}", allan::coefficient_report(&done.channels));
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("allan", run)
}
