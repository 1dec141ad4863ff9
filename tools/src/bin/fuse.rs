//! `fuse`: tracks from the IMU (dead reckoning, seed ch. 5) and, on top of it, the Kalman fusion.

use anyhow::{bail, Context};
use clap::Parser;
use nalgebra::{Vector3, Vector4};
use nlos_core::dr::{self, BaroInput, DrTrack, ImuSlices, Signals, Start};
use nlos_core::fusion::{self, Event, FilterKind, FuseConfig, Geometry};
use nlos_core::rotation::yaw_of;
use nlos_io::config::{load_campaign, load_toml};
use nlos_io::outputs::Outputs;
use nlos_io::{Column, Table};
use nlos_plot::TimeSeries;
use nlos_tools::{main_with, progress, provenance};
use std::path::{Path, PathBuf};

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
  evaluate out/t1                                  then: MQA at the control points

The start pose: --start X,Y,Z,YAW_DEG, else [platform.start] of campaign.toml (point or xyz, and
yaw_deg), else the route's first control point with the heading found from the first minute of
UWB (or MILPS) readings; truth/ is never read.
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
    method: String,
    /// the filter: ikf (default), ekf, akf-ll, akf-xx, ukf (overrides the config's filter.kind)
    #[arg(long)]
    filter: Option<String>,
    /// also run the fixed-interval RTS smoother and write <out stem>+smooth.<ext> beside --out
    #[arg(long)]
    smooth: bool,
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
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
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
}

struct Imu {
    t: Vec<f64>,
    acc: [Vec<f64>; 3],
    gyr: [Vec<f64>; 3],
    pressure: Option<Vec<f64>>,
    temperature: Option<Vec<f64>>,
}

impl Imu {
    fn slices(&self) -> ImuSlices<'_> {
        ImuSlices {
            t: &self.t,
            acc: [&self.acc[0], &self.acc[1], &self.acc[2]],
            gyr: [&self.gyr[0], &self.gyr[1], &self.gyr[2]],
        }
    }
}

/// Read and check the mobile IMU: every cell finite, times strictly increasing, no gap longer
/// than `max_gap`, no saturated sample.
fn read_imu(path: &Path, cfg: &dr::DrConfig) -> anyhow::Result<(Imu, usize)> {
    if !path.exists() {
        bail!(
            "{}: no such file (run `sync` first, or give --imu)",
            path.display()
        );
    }
    let tab = Table::read(path)?;
    let t = tab.f64s("t")?;
    if t.len() < cfg.window.max(3) {
        bail!(
            "{}: {} rows, fewer than the window of {} samples",
            path.display(),
            t.len(),
            cfg.window
        );
    }
    nlos_tools::check_increasing(path, &t)?;
    let acc = [tab.f64s("acc_x")?, tab.f64s("acc_y")?, tab.f64s("acc_z")?];
    let gyr = [tab.f64s("gyr_x")?, tab.f64s("gyr_y")?, tab.f64s("gyr_z")?];
    let dt0 = dr::median_dt(&t);
    let mut bridged = 0;
    for i in 1..t.len() {
        let d = t[i] - t[i - 1];
        if d > cfg.max_gap_s {
            bail!(
                "{}: row {}: a gap of {:.3} s in the IMU stream after t = {:.3} s (longer than dr.max_gap_s = {} s)",
                path.display(),
                i + 1,
                d,
                t[i - 1],
                cfg.max_gap_s
            );
        }
        if d > 1.5 * dt0 {
            bridged += 1;
        }
    }
    let sat = |v: &[f64], range: f64, name: &str| -> anyhow::Result<()> {
        if let Some(i) = v.iter().position(|x| x.abs() >= 0.999 * range) {
            bail!(
                "{}: row {}, column `{name}`: {} is at the sensor's range ±{} (saturated) at t = {:.3} s",
                path.display(),
                i + 1,
                v[i],
                range,
                t[i]
            );
        }
        Ok(())
    };
    for (i, n) in ["acc_x", "acc_y", "acc_z"].iter().enumerate() {
        sat(&acc[i], cfg.acc_range_mps2, n)?;
    }
    for (i, n) in ["gyr_x", "gyr_y", "gyr_z"].iter().enumerate() {
        sat(&gyr[i], cfg.gyr_range_dps.to_radians(), n)?;
    }
    let pressure = if tab.has("pressure") {
        Some(tab.f64s("pressure")?)
    } else {
        None
    };
    let temperature = if tab.has("temperature") {
        Some(tab.f64s("temperature")?)
    } else {
        None
    };
    Ok((
        Imu {
            t,
            acc,
            gyr,
            pressure,
            temperature,
        },
        bridged,
    ))
}

/// Linear interpolation of (t, v) at `at` (held at the ends).
fn interp(t: &[f64], v: &[f64], at: &[f64]) -> Vec<f64> {
    let mut j = 0;
    at.iter()
        .map(|&x| {
            if x <= t[0] {
                return v[0];
            }
            if x >= t[t.len() - 1] {
                return v[v.len() - 1];
            }
            while t[j + 1] < x {
                j += 1;
            }
            let f = (x - t[j]) / (t[j + 1] - t[j]);
            v[j] + f * (v[j + 1] - v[j])
        })
        .collect()
}

/// What the steps of one run share.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    a: &'a Args,
    cfg: &'a FuseConfig,
    dir: &'a Path,
    campaign: &'a nlos_io::config::Campaign,
    imu: &'a Imu,
    imu_path: &'a Path,
    bridged: usize,
    sig: &'a Signals,
    geo: &'a Geometry,
}

/// The observations the dead reckoning's start heading is found from: the UWB slots where
/// `synced/uwb.csv` exists, else the MILPS cycles, else none.
fn search_events(
    a: &Args,
    cfg: &FuseConfig,
    dir: &Path,
    campaign: &nlos_io::config::Campaign,
    imu: &Imu,
    geo: &mut Geometry,
) -> anyhow::Result<nlos_tools::events::Loaded> {
    let mut loaded = nlos_tools::events::Loaded::default();
    let uwb = dir.join("synced/uwb.csv");
    let cycles = a
        .cycles
        .clone()
        .unwrap_or_else(|| dir.join("milps/cycles.parquet"));
    if a.start.is_some()
        || campaign
            .config
            .platform
            .start
            .as_ref()
            .is_some_and(|s| s.yaw_deg.is_some())
    {
        return Ok(loaded);
    }
    if uwb.exists() {
        nlos_tools::events::uwb(&uwb, campaign, &mut loaded)?;
    } else if cycles.exists() {
        let dt = dr::median_dt(&imu.t);
        nlos_tools::events::milps(&cycles, cfg, campaign, dt, geo, &mut loaded)?;
    }
    Ok(loaded)
}

/// `--start X,Y,Z,YAW_DEG`.
fn parse_start(s: &str) -> anyhow::Result<Start> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--start {s}: expected X,Y,Z,YAW_DEG"))?;
    if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
        bail!("--start {s}: expected X,Y,Z,YAW_DEG");
    }
    Ok(Start::at_rest(
        Vector3::new(v[0], v[1], v[2]),
        v[3].to_radians(),
    ))
}

/// The start pose: --start, else campaign.toml's [platform.start], else the route's first control
/// point; a heading not given is searched in the data ([`nlos_core::start`]) against `events`.
fn start_pose(ctx: &Ctx, events: &[Event]) -> anyhow::Result<(Start, String)> {
    if let Some(s) = &ctx.a.start {
        return Ok((parse_start(s)?, "--start".into()));
    }
    let cfg = &ctx.campaign.config;
    let tf = &ctx.campaign.testfield;
    let route = tf.route(&cfg.route)?;
    let mut pts = route.lap_points.clone();
    if cfg.reverse {
        pts.reverse();
    }
    let given = cfg.platform.start.clone().unwrap_or_default();
    let floor = |id: &str| {
        tf.point(id, route.two_d)
            .map(|c| c.pos())
            .ok_or_else(|| anyhow::anyhow!("route {}: unknown point {id}", route.id))
    };
    let (pos, at) = match (&given.point, given.xyz) {
        (_, Some(v)) => (Vector3::from(v), format!("({}, {}, {})", v[0], v[1], v[2])),
        (Some(p), None) => (
            floor(p)? + Vector3::new(0.0, 0.0, cfg.platform.imu_height_m),
            p.clone(),
        ),
        (None, None) => (
            floor(&pts[0])? + Vector3::new(0.0, 0.0, cfg.platform.imu_height_m),
            pts[0].clone(),
        ),
    };
    if let Some(y) = given.yaw_deg {
        return Ok((
            Start::at_rest(pos, y.to_radians()),
            format!("[platform.start]: at {at}, yaw {y}°"),
        ));
    }
    let mut search_cfg = ctx.cfg.clone();
    search_cfg.filter.kind = FilterKind::Ikf;
    let imu = ctx.imu;
    let gyr = [&imu.gyr[0][..], &imu.gyr[1][..], &imu.gyr[2][..]];
    // the rest detector `sync` ties the clocks with (it sees gentle starts the peak extraction misses)
    let (starts, _) =
        nlos_core::sync::motion_events(&imu.t, &imu.acc[0], gyr, 51, 0.01, 0.05, 1.0, 0.05);
    let motion_start = starts.first().copied().unwrap_or(imu.t[0]);
    let found = nlos_core::start::search_heading(
        ctx.sig,
        &ctx.imu.t,
        motion_start,
        &pos,
        &search_cfg,
        ctx.geo,
        &events
            .iter()
            .filter(|e| !matches!(e, Event::Baro { .. }))
            .cloned()
            .collect::<Vec<_>>(),
        &nlos_core::start::SearchConfig::default(),
    );
    match found {
        Some(h) => Ok((
            Start::at_rest(pos, h.yaw),
            format!(
                "at {at}, heading {:.1}° found from the first {:.0} s of motion (misfit {:.0}, the best other heading's {:.0})",
                h.yaw.to_degrees(),
                h.window.1 - h.window.0,
                h.cost,
                h.runner_up
            ),
        )),
        None => {
            let p0 = floor(&pts[0])?;
            let p1 = floor(&pts[1])?;
            let yaw = (p1[1] - p0[1]).atan2(p1[0] - p0[0]);
            eprintln!("fuse: warning: no UWB or MILPS reading in the first minute of motion to find the start heading from: the route's {} facing {} is taken (give --start or [platform.start] yaw_deg)", pts[0], pts[1]);
            Ok((Start::at_rest(pos, yaw), format!("at {at} facing {} (guessed)", pts[1])))
        }
    }
}

fn track_table(tr: &DrTrack, every: usize, method: &str) -> Table {
    let idx: Vec<usize> = (0..tr.t.len()).step_by(every.max(1)).collect();
    let col = |f: &dyn Fn(usize) -> f64| Column::F64(idx.iter().map(|&i| f(i)).collect());
    let mut t = Table::new().with("t", col(&|i| tr.t[i]));
    for (j, n) in ["x", "y", "z", "vx", "vy", "vz", "q0", "q1", "q2", "q3"]
        .iter()
        .enumerate()
    {
        t.push(n, col(&|i| tr.x[i][j]));
    }
    for (j, n) in ["sd_x", "sd_y", "sd_z"].iter().enumerate() {
        t.push(n, col(&|i| tr.sd[i][j]));
    }
    t.push(
        "yaw",
        col(&|i| {
            yaw_of(&Vector4::new(
                tr.x[i][6], tr.x[i][7], tr.x[i][8], tr.x[i][9],
            ))
        }),
    );
    if method != "strapdown" {
        t.push(
            "zupt",
            Column::Bool(idx.iter().map(|&i| tr.flags[i].zupt).collect()),
        );
    }
    t
}

fn signals_table(imu: &Imu, sig: &Signals, tr: &DrTrack) -> Table {
    let f = |v: &[f64]| Column::F64(v.to_vec());
    let mut t = Table::new().with("t", f(&imu.t));
    let ax = ["x", "y", "z"];
    for i in 0..3 {
        t.push(&format!("gyr_{}_smooth", ax[i]), f(&sig.gyr[i].smooth));
        t.push(&format!("gyr_{}", ax[i]), f(&sig.gyr[i].extracted));
        t.push(&format!("var_gyr_{}", ax[i]), f(&sig.gyr[i].var));
    }
    for i in 0..3 {
        t.push(&format!("acc_{}_dyn", ax[i]), f(&sig.gravity.dynamic[i]));
        t.push(&format!("acc_{}_smooth", ax[i]), f(&sig.acc[i].smooth));
        t.push(&format!("acc_{}", ax[i]), f(&sig.acc[i].extracted));
        t.push(&format!("var_acc_{}", ax[i]), f(&sig.acc_raw_var[i]));
    }
    t.push("tilt_roll", f(&sig.gravity.roll));
    t.push("tilt_pitch", f(&sig.gravity.pitch));
    t.push("level", Column::Bool(sig.gravity.level.clone()));
    t.push(
        "zupt",
        Column::Bool(tr.flags.iter().map(|f| f.zupt).collect()),
    );
    t.push(
        "curve",
        Column::Bool(tr.flags.iter().map(|f| f.curve).collect()),
    );
    t.push(
        "slope",
        Column::Bool(tr.flags.iter().map(|f| f.slope).collect()),
    );
    t.push("z_baro", f(&tr.z_baro));
    t
}

fn sibling(p: &Path, suffix: &str) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = p
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "png".into());
    p.with_file_name(format!("{stem}-{suffix}.{ext}"))
}

fn plots(paths: &[PathBuf; 3], imu: &Imu, sig: &Signals, tr: &DrTrack) -> anyhow::Result<()> {
    let t = &imu.t;
    let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<f64>>();
    let rates = TimeSeries {
        title: "z-rate: raw, moving average (5.3) and extracted peaks (5.2.1)".into(),
        x_label: "t (s, reference clock)".into(),
        y_label: "°/s".into(),
        series: vec![
            ("raw".into(), t.clone(), deg(&imu.gyr[2])),
            ("moving average".into(), t.clone(), deg(&sig.gyr[2].smooth)),
            ("extracted".into(), t.clone(), deg(&sig.gyr[2].extracted)),
        ],
        y_from_zero: false,
        colors: vec![7, 0, 1],
    };
    nlos_plot::save(&paths[0], (1400, 500), &rates)?;
    let acc = TimeSeries {
        title: "x-acceleration minus g_body (5.13), moving average and extracted peaks".into(),
        x_label: "t (s, reference clock)".into(),
        y_label: "m/s²".into(),
        series: vec![
            (
                "dynamic, raw".into(),
                t.clone(),
                sig.gravity.dynamic[0].clone(),
            ),
            (
                "moving average".into(),
                t.clone(),
                sig.acc[0].smooth.clone(),
            ),
            ("extracted".into(), t.clone(), sig.acc[0].extracted.clone()),
        ],
        y_from_zero: false,
        colors: vec![7, 0, 1],
    };
    nlos_plot::save(&paths[1], (1400, 500), &acc)?;
    let mut series = vec![(
        "dead reckoning".to_string(),
        tr.t.clone(),
        tr.x.iter().map(|x| x[2]).collect::<Vec<f64>>(),
    )];
    if tr.z_baro.iter().any(|v| v.is_finite()) {
        series.push(("barometric (5.47)".into(), tr.t.clone(), tr.z_baro.clone()));
    }
    let n = series.len();
    let height = TimeSeries {
        title: "height".into(),
        x_label: "t (s, reference clock)".into(),
        y_label: "z (m)".into(),
        series,
        y_from_zero: false,
        colors: (0..n).collect(),
    };
    nlos_plot::save(&paths[2], (1400, 500), &height)?;
    Ok(())
}

/// Mobile pressure, reference pressure on the mobile times, temperature and the reference
/// sensor's height, for the barometric height (5.47).
type BaroData = (Vec<f64>, Vec<f64>, Vec<f64>, f64);

fn load_baro(
    a: &Args,
    dir: &Path,
    imu: &Imu,
    imu_path: &Path,
    campaign: &nlos_io::config::Campaign,
    inputs: &mut Vec<String>,
) -> anyhow::Result<BaroData> {
    let ref_path = a
        .reference
        .clone()
        .unwrap_or_else(|| dir.join("synced/imu_ref.parquet"));
    if !ref_path.exists() {
        bail!(
            "--baro needs the reference IMU's pressure: {}: no such file",
            ref_path.display()
        );
    }
    let rt = Table::read(&ref_path)?;
    let t_ref = rt.f64s("t")?;
    nlos_tools::check_increasing(&ref_path, &t_ref)?;
    let p_ref = rt.f64s("pressure")?;
    let p_mobile = imu.pressure.clone().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no column `pressure` (needed by --baro)",
            imu_path.display()
        )
    })?;
    let temp = imu
        .temperature
        .clone()
        .unwrap_or_else(|| vec![campaign.config.environment.temperature_c; imu.t.len()]);
    let z_ref = campaign.testfield.reference_position()?[2];
    inputs.push(ref_path.display().to_string());
    Ok((p_mobile, interp(&t_ref, &p_ref, &imu.t), temp, z_ref))
}

/// The run's name: the method, `milps-free` for the orientation-free MILPS, `+baro`, and the
/// filter where it is not the IKF (`milps+baro/ukf`).
fn run_name(method: &str, cfg: &FuseConfig, baro: bool) -> String {
    let filter = !["dr", "strapdown"].contains(&method);
    let mut name = method.to_string();
    if filter && cfg.obs.milps_orientation_free && method.split('+').any(|m| m == "milps") {
        name = name.replace("milps", "milps-free");
    }
    if baro {
        name.push_str("+baro");
    }
    if filter && cfg.filter.kind != FilterKind::Ikf {
        name = format!("{name}/{}", cfg.filter.kind.name());
    }
    name
}

/// Every output of a run, declared and checked before anything is read: final path and the
/// temporary path it is written to.
struct Plan {
    outs: Outputs,
    out: PathBuf,
    out_tmp: PathBuf,
    smooth: Option<(PathBuf, PathBuf)>,
    diag: Option<(PathBuf, PathBuf)>,
    signals: Option<PathBuf>,
    plots: Option<[PathBuf; 3]>,
}

fn plan_outputs(
    a: &Args,
    dir: &Path,
    campaign_file: &Path,
    imu_path: &Path,
    run_name: &str,
    filter_method: bool,
) -> anyhow::Result<Plan> {
    let mut outs = Outputs::new("fuse");
    outs.protect(dir)?.input(campaign_file)?.input(imu_path)?;
    for p in [&a.reference, &a.cycles, &a.baselines, &a.config]
        .into_iter()
        .flatten()
    {
        outs.input(p)?;
    }
    for sub in ["raw", "synced", "truth", "milps", "baselines"] {
        if dir.join(sub).exists() {
            outs.input(&dir.join(sub))?;
        }
    }
    let file_stem = run_name.replace('/', "-");
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| dir.join(format!("fuse/{file_stem}.parquet")));
    let out_tmp = outs.file(&out)?;
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or(file_stem);
    let ext = out
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "parquet".into());
    let mut staged = |p: PathBuf| -> anyhow::Result<(PathBuf, PathBuf)> {
        let tmp = outs.file(&p)?;
        Ok((p, tmp))
    };
    let smooth = match a.smooth {
        true => Some(staged(out.with_file_name(format!("{stem}+smooth.{ext}")))?),
        false => None,
    };
    let diag = match filter_method {
        true => {
            Some(staged(a.diag.clone().unwrap_or_else(|| {
                out.with_file_name(format!("{stem}-diag.csv"))
            }))?)
        }
        false => None,
    };
    let signals = a.signals.clone().map(&mut staged).transpose()?.map(|s| s.1);
    let plots = match &a.plot {
        Some(p) => Some([
            staged(sibling(p, "rates"))?.1,
            staged(sibling(p, "acc"))?.1,
            staged(sibling(p, "height"))?.1,
        ]),
        None => None,
    };
    Ok(Plan {
        outs,
        out,
        out_tmp,
        smooth,
        diag,
        signals,
        plots,
    })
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
    let method = a.method.as_str();
    let filter_method = method
        .split('+')
        .all(|m| ["uwb", "milps", "baseline"].contains(&m))
        && method != "baseline";
    let parts: Vec<&str> = method.split('+').collect();
    let repeated = (1..parts.len()).any(|i| parts[..i].contains(&parts[i]));
    if (!["dr", "strapdown"].contains(&method) && !filter_method) || repeated {
        bail!("--method {}: expected dr, strapdown, uwb, milps, uwb+baseline, uwb+milps, milps+baseline or uwb+milps+baseline", nlos_tools::clip(method, 40));
    }
    if a.milps_free && !parts.contains(&"milps") {
        bail!("--milps-free changes the MILPS observations, but --method {method} fuses none");
    }
    if method != "dr" && (a.signals.is_some() || a.plot.is_some()) {
        bail!("--signals and --plot need --method dr");
    }
    if let Some(p) = &a.plot {
        nlos_plot::check_type(p)?;
    }
    for p in [&a.out, &a.signals, &a.diag].into_iter().flatten() {
        nlos_io::table::Format::of(p)?;
    }
    if !filter_method && (a.smooth || a.filter.is_some() || a.milps_free || a.diag.is_some()) {
        bail!("--smooth, --filter, --milps-free and --diag belong to the Kalman methods (uwb, milps, …), not to --method {method}");
    }
    if a.baro && method == "strapdown" {
        bail!("--baro: the barometer is fused by the dr method, not by strapdown");
    }
    if a.every == 0 {
        bail!("--every must be at least 1");
    }
    let dir = a.campaign.as_ref().expect("required by clap");
    let mut cfg: FuseConfig = match &a.config {
        Some(p) => load_toml(p)?,
        None => FuseConfig::default(),
    };
    if let Some(f) = &a.filter {
        cfg.filter.kind = match f.as_str() {
            "ikf" => FilterKind::Ikf,
            "ekf" => FilterKind::Ekf,
            "akf-ll" => FilterKind::AkfLl,
            "akf-xx" => FilterKind::AkfXx,
            "ukf" => FilterKind::Ukf,
            _ => bail!("--filter {f}: expected ikf, ekf, akf-ll, akf-xx or ukf"),
        };
    }
    if a.milps_free {
        cfg.obs.milps_orientation_free = true;
    }
    cfg.validate().map_err(|e| {
        anyhow::anyhow!(
            "{}: {e}",
            a.config
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        )
    })?;
    let campaign_file = dir.join("campaign.toml");
    let campaign =
        load_campaign(&campaign_file).with_context(|| format!("campaign {}", dir.display()))?;
    let imu_path = a
        .imu
        .clone()
        .unwrap_or_else(|| dir.join("synced/imu_mobile.parquet"));
    let run_name = run_name(method, &cfg, a.baro);
    let plan = plan_outputs(&a, dir, &campaign_file, &imu_path, &run_name, filter_method)?;
    let (imu, bridged) = read_imu(&imu_path, &cfg.dr)?;
    let sig = dr::process(&imu.slices(), &cfg.dr);
    let mut geo = nlos_tools::events::geometry(&campaign);
    let parts: Vec<&str> = method.split('+').collect();
    let loaded = match filter_method {
        true => method_events(&a, &cfg, dir, &campaign, &imu, &parts, &mut geo)?,
        false => search_events(&a, &cfg, dir, &campaign, &imu, &mut geo)?,
    };
    let ctx = Ctx {
        a: &a,
        cfg: &cfg,
        dir,
        campaign: &campaign,
        imu: &imu,
        imu_path: &imu_path,
        bridged,
        sig: &sig,
        geo: &geo,
    };
    let (start, start_from) = start_pose(&ctx, &loaded.events)?;
    if filter_method {
        run_filter(&ctx, loaded, &start, &start_from, &plan)?;
        return plan.outs.commit().map_err(Into::into);
    }
    let out = plan.out.clone();
    let mut inputs = vec![imu_path.display().to_string()];
    let quiet = a.quiet;
    let pb = progress(imu.t.len() as u64, &run_name, quiet);
    let (track, sig) = if method == "strapdown" {
        (dr::strapdown(&imu.slices(), &start), None)
    } else {
        let baro_data = if a.baro {
            Some(load_baro(&a, dir, &imu, &imu_path, &campaign, &mut inputs)?)
        } else {
            None
        };
        let baro = baro_data.as_ref().map(|d| BaroInput {
            p_mobile: &d.0,
            p_ref: &d.1,
            temp_c: &d.2,
            z_ref: d.3,
        });
        let tr = dr::run(&sig, &imu.t, &start, &cfg.dr, baro.as_ref(), |k| {
            pb.set_position(k as u64)
        });
        (tr, Some(&sig))
    };
    pb.finish_and_clear();
    let prov = provenance("fuse", inputs).with("nlos.method", &run_name);
    track_table(&track, a.every, method).write(&plan.out_tmp, &prov)?;
    if let (Some(sig), Some(p)) = (&sig, &plan.signals) {
        signals_table(&imu, sig, &track).write(p, &prov)?;
    }
    if let (Some(sig), Some(p)) = (&sig, &plan.plots) {
        plots(p, &imu, sig, &track)?;
    }
    plan.outs.commit()?;
    if !quiet {
        let n_zupt = track.flags.iter().filter(|f| f.zupt).count();
        let n_curve = track.flags.iter().filter(|f| f.curve).count();
        let n_slope = track.flags.iter().filter(|f| f.slope).count();
        eprintln!(
            "fuse: {run_name}: {} samples ({bridged} gaps bridged), start from {start_from}; ZUPT {n_zupt}, curve speed {n_curve}, slope speed {n_slope} samples; wrote {}",
            imu.t.len(),
            out.display()
        );
    }
    Ok(())
}

/// The observations of `parts` (uwb, milps, baseline) from their files; a missing one is an
/// error that says which tool makes it.
fn method_events(
    a: &Args,
    cfg: &FuseConfig,
    dir: &Path,
    campaign: &nlos_io::config::Campaign,
    imu: &Imu,
    parts: &[&str],
    geo: &mut Geometry,
) -> anyhow::Result<nlos_tools::events::Loaded> {
    let mut loaded = nlos_tools::events::Loaded::default();
    let need = |path: &Path, tool: &str| -> anyhow::Result<()> {
        if !path.exists() {
            bail!(
                "--method {} needs {}: no such file (run `{tool}` first)",
                a.method,
                path.display()
            );
        }
        Ok(())
    };
    if parts.contains(&"uwb") {
        let path = dir.join("synced/uwb.csv");
        need(&path, "sync")?;
        nlos_tools::events::uwb(&path, campaign, &mut loaded)?;
    }
    if parts.contains(&"milps") {
        let path = a
            .cycles
            .clone()
            .unwrap_or_else(|| dir.join("milps/cycles.parquet"));
        need(&path, "milps-extract")?;
        let dt = dr::median_dt(&imu.t);
        nlos_tools::events::milps(&path, cfg, campaign, dt, geo, &mut loaded)?;
    }
    if parts.contains(&"baseline") {
        let path = a
            .baselines
            .clone()
            .unwrap_or_else(|| dir.join("baselines/baselines.parquet"));
        need(&path, "baseline-lsq")?;
        nlos_tools::events::baselines(&path, &mut loaded)?;
    }
    Ok(loaded)
}

/// The Kalman methods: events from the campaign's products, the filter, the smoother, outputs.
fn run_filter(
    ctx: &Ctx,
    loaded: nlos_tools::events::Loaded,
    start: &Start,
    start_from: &str,
    plan: &Plan,
) -> anyhow::Result<()> {
    let Ctx {
        a,
        cfg,
        dir,
        campaign,
        imu,
        imu_path,
        bridged,
        sig,
        geo,
    } = *ctx;
    let method = a.method.as_str();
    let mut inputs = vec![imu_path.display().to_string()];
    inputs.extend(loaded.inputs);
    let mut events = loaded.events;
    let mut sources = loaded.sources;
    if a.baro {
        let d = load_baro(a, dir, imu, imu_path, campaign, &mut inputs)?;
        let z = nlos_core::inertial::baro_height(
            &d.0,
            &d.1,
            &d.2,
            cfg.dr.baro.window,
            cfg.dr.baro.nu,
            cfg.dr.baro.p0_mbar,
            d.3,
        );
        let mut next = imu.t[0];
        let n0 = events.len();
        for (k, &tk) in imu.t.iter().enumerate() {
            if tk >= next && z[k].is_finite() {
                events.push(Event::Baro { t: tk, z: z[k] });
                next = tk + cfg.obs.baro_interval_s;
            }
        }
        sources.push(format!("{} barometric heights", events.len() - n0));
    }
    events.sort_by(|x, y| x.t().total_cmp(&y.t()));
    let run_name = run_name(method, cfg, a.baro);
    let out = &plan.out;
    let pb = progress(imu.t.len() as u64, &run_name, a.quiet);
    let fused = fusion::run(sig, &imu.t, start, cfg, geo, &events, a.smooth, |k| {
        pb.set_position(k as u64)
    });
    pb.finish_and_clear();
    let prov = provenance("fuse", inputs.clone()).with("nlos.method", &run_name);
    let as_track = |t: &[f64], x: &[nlos_core::motion::State], sd: &[[f64; 3]]| DrTrack {
        t: t.to_vec(),
        x: x.to_vec(),
        sd: sd.to_vec(),
        flags: vec![Default::default(); t.len()],
        z_baro: vec![f64::NAN; t.len()],
        cov_end: Default::default(),
    };
    track_table(&as_track(&fused.t, &fused.x, &fused.sd), a.every, "filter")
        .write(&plan.out_tmp, &prov)?;
    let mut wrote = vec![out.display().to_string()];
    if let Some((sp, sp_tmp)) = &plan.smooth {
        let sname = format!("{run_name}+smooth");
        let prov = provenance("fuse", inputs.clone()).with("nlos.method", &sname);
        track_table(
            &as_track(&fused.smooth_t, &fused.smooth_x, &fused.smooth_sd),
            1,
            "filter",
        )
        .write(sp_tmp, &prov)?;
        wrote.push(sp.display().to_string());
    }
    // diagnostics per update
    let (dpath, dpath_tmp) = plan.diag.as_ref().expect("planned for the filter methods");
    let dg = &fused.diag;
    Table::new()
        .with("t", Column::F64(dg.iter().map(|d| d.t).collect()))
        .with(
            "kind",
            Column::Str(dg.iter().map(|d| d.kind.to_string()).collect()),
        )
        .with(
            "n_obs",
            Column::I64(dg.iter().map(|d| d.n_obs as i64).collect()),
        )
        .with(
            "n_innov_rejected",
            Column::I64(dg.iter().map(|d| d.n_innov_rejected as i64).collect()),
        )
        .with(
            "n_chi2_rejected",
            Column::I64(dg.iter().map(|d| d.n_chi2_rejected as i64).collect()),
        )
        .with(
            "rejected",
            Column::Bool(dg.iter().map(|d| d.rejected).collect()),
        )
        .with("nis", Column::F64(dg.iter().map(|d| d.nis).collect()))
        .with(
            "dof",
            Column::I64(dg.iter().map(|d| d.dof as i64).collect()),
        )
        .with(
            "obs_share",
            Column::F64(dg.iter().map(|d| d.obs_share).collect()),
        )
        .with(
            "p_failure",
            Column::F64(dg.iter().map(|d| d.p_failure).collect()),
        )
        .with(
            "iterations",
            Column::I64(dg.iter().map(|d| d.iterations as i64).collect()),
        )
        .with(
            "max_innovation",
            Column::F64(dg.iter().map(|d| d.max_innov).collect()),
        )
        .with(
            "t_scale",
            Column::F64(dg.iter().map(|d| d.t_scale).collect()),
        )
        .write(dpath_tmp, &prov)?;
    if !a.quiet {
        let mut log = String::new();
        for kind in ["uwb", "milps", "baseline", "baro"] {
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
        if let Some((b, sd)) = fused.gyro_z_bias {
            log.push_str(&format!(
                "; gyro z bias {:+.4} ± {:.4} °/s",
                b.to_degrees(),
                sd.to_degrees()
            ));
        }
        eprintln!(
            "fuse: {run_name}: {} samples ({bridged} gaps bridged), start from {start_from}; {}{log}; wrote {} and {}",
            imu.t.len(),
            if sources.is_empty() { "no observations".to_string() } else { sources.join(", ") },
            wrote.join(", "),
            dpath.display()
        );
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("fuse", run)
}
