//! `import`: a ROS 2 recording (MCAP with CDR messages) into a campaign's raw/imu_mobile.parquet
//! and raw/imu_ref.parquet, in the contract's columns and units.

use clap::Parser;
use nlos_tools::import::{self, MobileTopics, ReferenceTopics, Request, StampSource, TopicMap};
use nlos_tools::main_with;
use std::path::PathBuf;

const EXAMPLE: &str = "\
Example:
  import run.mcap --campaign out/c1 --imu /imu/data --mag /imu/mag \\
      --pressure /imu/pressure --temperature /imu/temperature \\
      --ref-mag /ref/mag --ref-pressure /ref/pressure --ref-temperature /ref/temperature
      writes out/c1/raw/imu_mobile.parquet (t, acc_x … gyr_z from sensor_msgs/msg/Imu, mag_x …
      mag_z from MagneticField in mGs, pressure from FluidPressure in mbar, temperature) and
      out/c1/raw/imu_ref.parquet (t, mag_x … mag_z, pressure, temperature); rows are the Imu
      (reference: MagneticField) header stamps that every topic of the table has, sorted;
      duplicate stamps, stamps left out and gaps are reported on stderr.
  import run.mcap --campaign out/c1 --topics topics.toml --stamp log
      the topics from a file ([mobile] imu, mag, pressure, temperature; [reference] mag,
      pressure, temperature), filed under the recorder's log time instead of the header stamp.

Add the campaign's campaign.toml, raw/uwb.csv and raw/camera_events.csv (docs/files.md), then
run the chain as on any campaign (README, \"From a ROS 2 recording\").";

/// A ROS 2 recording (MCAP) into a campaign's raw IMU tables.
#[derive(Parser, Debug)]
#[command(name = "import", version, after_help = EXAMPLE)]
struct Args {
    /// the MCAP file (ROS 2, CDR messages; chunks plain, zstd or lz4)
    input: PathBuf,
    /// campaign folder: raw/imu_mobile.parquet and raw/imu_ref.parquet are written into it
    #[arg(long)]
    campaign: PathBuf,
    /// topic mapping (TOML: [mobile] imu, mag, pressure, temperature; [reference] mag, pressure, temperature)
    #[arg(long)]
    topics: Option<PathBuf>,
    /// the mobile IMU's sensor_msgs/msg/Imu topic
    #[arg(long)]
    imu: Option<String>,
    /// the mobile IMU's sensor_msgs/msg/MagneticField topic
    #[arg(long)]
    mag: Option<String>,
    /// the mobile IMU's sensor_msgs/msg/FluidPressure topic
    #[arg(long)]
    pressure: Option<String>,
    /// the mobile IMU's sensor_msgs/msg/Temperature topic
    #[arg(long)]
    temperature: Option<String>,
    /// the reference IMU's MagneticField topic (with the two below: raw/imu_ref.parquet)
    #[arg(long)]
    ref_mag: Option<String>,
    /// the reference IMU's FluidPressure topic
    #[arg(long)]
    ref_pressure: Option<String>,
    /// the reference IMU's Temperature topic
    #[arg(long)]
    ref_temperature: Option<String>,
    /// the time each sample is filed under: header (the sensor's stamp) or log (the recorder's)
    #[arg(long, value_enum, default_value = "header")]
    stamp: StampSource,
    /// replace raw tables that exist
    #[arg(long)]
    force: bool,
    /// no report on stderr
    #[arg(long, short)]
    quiet: bool,
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("import");
    let file = match &a.topics {
        Some(p) => TopicMap::load(p)?,
        None => TopicMap::default(),
    };
    let topics = file.with_flags(
        MobileTopics {
            imu: a.imu,
            mag: a.mag,
            pressure: a.pressure,
            temperature: a.temperature,
        },
        ReferenceTopics {
            mag: a.ref_mag,
            pressure: a.ref_pressure,
            temperature: a.ref_temperature,
        },
    );
    let req = Request {
        input: a.input,
        campaign: a.campaign,
        topics,
        stamp: a.stamp,
        force: a.force,
    };
    let done = import::run(&req)?;
    done.outs.commit()?;
    if !a.quiet {
        for l in &done.log {
            eprintln!("{l}");
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("import", run)
}
