//! `milps-extract`: coil fields per switching cycle from a magnetometer stream (seed 3.2.2, 3.10).

use clap::Parser;
use nlos_tools::main_with;
use nlos_tools::milps_extract::options::{
    parse_clock, parse_gyro_noise, parse_hard_iron, parse_window, ClockMap, Extraction, GyroNoise,
    HardIron, ScheduleSource,
};
use nlos_tools::milps_extract::{self, Request, Settings};
use std::path::PathBuf;

const EXAMPLE: &str = "\
Example:
  milps-extract --imu out/t1/synced/imu_mobile.parquet --campaign out/t1/campaign.toml \\
                --ref out/t1/synced/imu_ref.parquet --out out/t1/milps/cycles.parquet
      one row per coil slot: t (the polarity flip), coil, bx, by, bz (positive polarity, body
      frame, mGs) and their variances; the schedule comes from the campaign, is checked against
      the flips the static reference IMU sees, and the reference IMU at its known point gives each
      coil's constant kappa (out/t1/milps/kappa.csv).
  milps-extract --imu out/t1/raw/imu_mobile.parquet --clock -7.3125,42 ... (a raw stream: its clock)

Streams must be on the reference clock (the schedule's); --clock maps a raw stream's t through
t_ref = offset + (1 + drift_ppm·1e-6)·t until `sync` has run.";

/// Extract the MILPS coil fields by trend-removed cluster differencing.
#[derive(Parser, Debug)]
#[command(name = "milps-extract", version, after_help = EXAMPLE)]
struct Args {
    /// magnetometer stream (t, mag_x, mag_y, mag_z)
    #[arg(long)]
    imu: PathBuf,
    /// the campaign (switching schedule, coils, reference point)
    #[arg(long)]
    campaign: PathBuf,
    /// output table (contract: milps/cycles.parquet)
    #[arg(long)]
    out: PathBuf,
    /// the static reference IMU's stream: checks the schedule and estimates kappa
    #[arg(long = "ref")]
    reference: Option<PathBuf>,
    /// map --imu's t onto the reference clock: OFFSET_S,DRIFT_PPM
    #[arg(long, allow_hyphen_values = true, value_parser = parse_clock)]
    clock: Option<ClockMap>,
    /// map --ref's t onto the reference clock: OFFSET_S,DRIFT_PPM
    #[arg(long, allow_hyphen_values = true, value_parser = parse_clock)]
    ref_clock: Option<ClockMap>,
    /// derotate (each slot's samples rotated into the body frame at its flip with the stream's
    /// gyro, then the seed's trend removal), trend (the seed's trend removal) or plain (raw
    /// cluster means)
    #[arg(long, value_enum, default_value = "derotate")]
    method: Extraction,
    /// with derotate: the magnetometer's hard-iron offset, subtracted before the rotation:
    /// none, auto (x and y from a sphere fit to the stream's own samples, printed; z, which a
    /// platform turning about z cannot show, stays 0) or X,Y,Z in mGs
    #[arg(long, default_value = "none", allow_hyphen_values = true, value_parser = parse_hard_iron)]
    hard_iron: HardIron,
    /// samples this close to a switching instant are left out, s
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    guard: f64,
    /// fewest samples per half-slot cluster
    #[arg(long, default_value_t = 20)]
    min_samples: usize,
    /// each cycle's variance from the means of blocks this long, s: one or more whole periods of
    /// a periodic disturbance (0.02 for 50 Hz mains, 1/60 for 60 Hz), which then no longer
    /// inflates it; 0 takes it from the samples' scatter
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    var_block: f64,
    /// with derotate: the gyro's white rate noise per sample, °/s, whose integration into the
    /// derotation adds to each cycle's variance: auto (estimated from the stream's own rates,
    /// printed), none, X or X,Y,Z
    #[arg(long, default_value = "auto", value_parser = parse_gyro_noise)]
    gyro_noise: GyroNoise,
    /// the switching schedule: config (the campaign's) or detect (from the reference IMU's flips,
    /// identified by the modelled coil fields at the reference point)
    #[arg(long, value_enum, default_value = "config")]
    schedule: ScheduleSource,
    /// where to write the coil constants (default: kappa.csv beside --out)
    #[arg(long)]
    kappa_out: Option<PathBuf>,
    /// plot the raw signal, clusters, trend lines and extracted values (.png or .svg)
    #[arg(long)]
    plot: Option<PathBuf>,
    /// time window of the plot, s (reference clock): T0,T1
    #[arg(long, default_value = "30,36", value_parser = parse_window)]
    window: [f64; 2],
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("milps-extract");
    let req = Request {
        imu: a.imu,
        clock: a.clock.unwrap_or_default(),
        campaign: a.campaign,
        out: a.out,
        reference: a.reference,
        ref_clock: a.ref_clock.unwrap_or_default(),
        method: a.method,
        hard_iron: a.hard_iron,
        gyro_noise: a.gyro_noise,
        schedule: a.schedule,
        kappa_out: a.kappa_out,
        plot: a.plot,
        window: a.window,
        settings: Settings {
            guard: a.guard,
            min_samples: a.min_samples,
            var_block: a.var_block,
        },
    };
    req.check()?;
    let done = milps_extract::run(&req)?;
    // the log is printed once the outputs are in place: a failed run prints its error alone
    done.outs.commit()?;
    for line in done.log {
        eprintln!("{line}");
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("milps-extract", run)
}
