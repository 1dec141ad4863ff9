//! `fuse`: tracks from the IMU (dead reckoning, seed ch. 5) and, on top of it, the Kalman fusion.

use anyhow::{bail, Context};
use clap::Parser;
use nalgebra::{Vector3, Vector4};
use nlos_core::dr::{self, BaroInput, DrTrack, ImuSlices, Signals, Start};
use nlos_core::fusion::{self, CoilGeom, Event, FilterKind, FuseConfig, Geometry, UwbReading};
use nlos_core::rotation::yaw_of;
use nlos_io::config::{load_campaign, load_toml};
use nlos_io::outputs::Outputs;
use nlos_io::{Column, Table};
use nlos_plot::TimeSeries;
use nlos_tools::{main_with, progress, provenance};
use std::path::{Path, PathBuf};

/// One cycle's slot model: (τ, weight) per sample ([`milps::slot_weights`]).
use nlos_tools::cycles::Slot;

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

The start pose: --start X,Y,Z,YAW_DEG, else the truth at the first IMU sample (simulated
campaigns: the platform placed on its start point), else the route's first control point facing
the second. Parameters: --config FILE ([dr] table with the seed's values as defaults;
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

/// The start pose: --start, else the truth at `t0`, else the route's first control point.
fn start_pose(
    a: &Args,
    dir: &Path,
    campaign: &nlos_io::config::Campaign,
    t0: f64,
) -> anyhow::Result<(Start, String)> {
    if let Some(s) = &a.start {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("--start {s}: expected X,Y,Z,YAW_DEG"))?;
        if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
            bail!("--start {s}: expected X,Y,Z,YAW_DEG");
        }
        return Ok((
            Start::at_rest(Vector3::new(v[0], v[1], v[2]), v[3].to_radians()),
            "--start".into(),
        ));
    }
    let truth = dir.join("truth/trajectory.parquet");
    if truth.exists() {
        let tab = Table::read(&truth)?;
        let tt = tab.f64s("t")?;
        let col = |c: &str| -> anyhow::Result<f64> {
            let v = tab.f64s(c)?;
            Ok(interp(&tt, &v, &[t0])[0])
        };
        let q = Vector4::new(col("q0")?, col("q1")?, col("q2")?, col("q3")?);
        return Ok((
            Start {
                pos: Vector3::new(col("x")?, col("y")?, col("z")?),
                vel: Vector3::new(col("vx")?, col("vy")?, col("vz")?),
                q: q / q.norm(),
            },
            format!("the truth at t = {t0:.3} s ({})", truth.display()),
        ));
    }
    let cfg = &campaign.config;
    let tf = &campaign.testfield;
    let route = tf.route(&cfg.route)?;
    let mut pts = route.lap_points.clone();
    if cfg.reverse {
        pts.reverse();
    }
    let p = |id: &str| {
        tf.point(id, route.two_d)
            .map(|c| c.pos())
            .ok_or_else(|| anyhow::anyhow!("route {}: unknown point {id}", route.id))
    };
    let p0 = p(&pts[0])?;
    let p1 = p(&pts[1])?;
    let yaw = (p1[1] - p0[1]).atan2(p1[0] - p0[0]);
    Ok((
        Start::at_rest(p0 + Vector3::new(0.0, 0.0, cfg.platform.imu_height_m), yaw),
        format!("route {}: at {} facing {}", route.id, pts[0], pts[1]),
    ))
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

fn plots(
    paths: &[PathBuf; 3],
    imu: &Imu,
    sig: &Signals,
    tr: &DrTrack,
    truth_z: Option<(Vec<f64>, Vec<f64>)>,
) -> anyhow::Result<()> {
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
    if let Some((tt, z)) = truth_z {
        series.push(("truth".into(), tt, z));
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
        let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !["png", "svg"].contains(&ext) {
            bail!("--plot {}: the extension must be .png or .svg", p.display());
        }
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
    let (start, start_from) = start_pose(&a, dir, &campaign, imu.t[0])?;
    if filter_method {
        run_filter(
            &a,
            &cfg,
            dir,
            &campaign,
            &imu,
            &imu_path,
            bridged,
            &start,
            &start_from,
            &plan,
        )?;
        return plan.outs.commit().map_err(Into::into);
    }
    let out = plan.out.clone();
    let mut inputs = vec![imu_path.display().to_string()];
    let quiet = a.quiet;
    let pb = progress(imu.t.len() as u64, &run_name, quiet);
    let (track, sig) = if method == "strapdown" {
        (dr::strapdown(&imu.slices(), &start), None)
    } else {
        let sig = dr::process(&imu.slices(), &cfg.dr);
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
        (tr, Some(sig))
    };
    pb.finish_and_clear();
    let prov = provenance("fuse", inputs).with("nlos.method", &run_name);
    track_table(&track, a.every, method).write(&plan.out_tmp, &prov)?;
    if let (Some(sig), Some(p)) = (&sig, &plan.signals) {
        signals_table(&imu, sig, &track).write(p, &prov)?;
    }
    if let (Some(sig), Some(p)) = (&sig, &plan.plots) {
        let truth = dir.join("truth/trajectory.parquet");
        let tz = if truth.exists() {
            let tab = Table::read(&truth)?;
            Some((tab.f64s("t")?, tab.f64s("z")?))
        } else {
            None
        };
        plots(p, &imu, sig, &track, tz)?;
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

/// The slot model of every cycle (`obs.milps_slot_model`): the extraction's weights per cluster
/// size, for the trend methods or for plain where every slope column is 0. The sizes come from
/// the cycles' n_pos and n_neg; where a table lacks them, from the half period less
/// milps-extract's default guard of 0.02 s at each end (said on stderr).
fn slot_models(
    ct: &Table,
    path: &Path,
    rows: usize,
    dt: f64,
    m: &nlos_core::campaign::Milps,
) -> Vec<Slot> {
    nlos_tools::cycles::slot_weights_per_row(ct, dt, m).unwrap_or_else(|| {
        let n = ((m.half_period_s - 0.04) / dt).round().max(1.0) as usize;
        eprintln!(
            "fuse: {}: no n_pos/n_neg columns; the slot model takes {n} samples per half",
            path.display()
        );
        nlos_tools::cycles::slot_weights_for(ct, vec![(n, n); rows], dt, m)
    })
}

/// The Kalman methods: events from the campaign's products, the filter, the smoother, outputs.
fn run_filter(
    a: &Args,
    cfg: &FuseConfig,
    dir: &Path,
    campaign: &nlos_io::config::Campaign,
    imu: &Imu,
    imu_path: &Path,
    bridged: usize,
    start: &Start,
    start_from: &str,
    plan: &Plan,
) -> anyhow::Result<()> {
    let method = a.method.as_str();
    let parts: Vec<&str> = method.split('+').collect();
    let ccfg = &campaign.config;
    let tf = &campaign.testfield;
    let mut inputs = vec![imu_path.display().to_string()];
    let geo = Geometry {
        sensors: tf.uwb_sensors.iter().map(Into::into).collect(),
        levers: nlos_tools::uwb::tag_levers(ccfg),
        coils: tf
            .coils
            .iter()
            .map(|c| CoilGeom {
                pos: c.pos(),
                kappa: c.kappa(),
            })
            .collect(),
    };
    let mut geo = geo;
    let mut events: Vec<Event> = Vec::new();
    let mut sources = Vec::new();
    if parts.contains(&"uwb") {
        let path = dir.join("synced/uwb.csv");
        if !path.exists() {
            bail!(
                "--method {method} needs {}: no such file (run `sync` first)",
                path.display()
            );
        }
        let rs = nlos_tools::uwb::read_campaign_uwb(&path, ccfg, tf)?;
        let mut i = 0;
        while i < rs.len() {
            let (slot, tag) = (rs[i].slot, rs[i].tag);
            let mut readings = Vec::new();
            let t0 = rs[i].t;
            while i < rs.len() && rs[i].slot == slot && rs[i].tag == tag {
                readings.push(UwbReading {
                    sensor: rs[i].sensor,
                    azimuth: rs[i].az,
                    elevation: rs[i].el,
                    tdoa: rs[i].tdoa,
                });
                i += 1;
            }
            events.push(Event::Uwb {
                t: t0,
                tag,
                readings,
            });
        }
        sources.push(format!("{} UWB slots", events.len()));
        inputs.push(path.display().to_string());
    }
    if parts.contains(&"milps") {
        let path = a
            .cycles
            .clone()
            .unwrap_or_else(|| dir.join("milps/cycles.parquet"));
        if !path.exists() {
            bail!(
                "--method {method} needs {}: no such file (run `milps-extract` first)",
                path.display()
            );
        }
        // κ per coil from the reference IMU (milps/kappa.csv) where milps-extract estimated it
        let kpath = path.with_file_name("kappa.csv");
        if kpath.exists() {
            let kt = Table::read(&kpath)?;
            let (ids, kap) = (kt.strs("coil")?, kt.f64s("kappa_mgs_m3")?);
            for (id, k) in ids.iter().zip(kap) {
                if let Some(j) = tf.coils.iter().position(|c| &c.id == id) {
                    geo.coils[j].kappa = k;
                }
            }
            inputs.push(kpath.display().to_string());
        }
        let ct = Table::read(&path)?;
        let (t, coil) = (ct.f64s("t")?, ct.strs("coil")?);
        let b = [ct.f64s("bx")?, ct.f64s("by")?, ct.f64s("bz")?];
        let vb = [ct.f64s("var_bx")?, ct.f64s("var_by")?, ct.f64s("var_bz")?];
        let n0 = events.len();
        let slots = cfg
            .obs
            .milps_slot_model
            .then(|| slot_models(&ct, &path, t.len(), dr::median_dt(&imu.t), &ccfg.milps));
        for i in 0..t.len() {
            let Some(c) = tf.coils.iter().position(|c| c.id == coil[i]) else {
                bail!(
                    "{}: row {}, column `coil`: unknown coil `{}`",
                    path.display(),
                    i + 1,
                    coil[i]
                );
            };
            events.push(Event::Milps {
                t: t[i],
                coil: c,
                b: Vector3::new(b[0][i], b[1][i], b[2][i]),
                var: Vector3::new(vb[0][i], vb[1][i], vb[2][i]),
                slot: slots.as_ref().map(|w| w[i].clone()),
            });
        }
        sources.push(format!("{} MILPS cycles", events.len() - n0));
        inputs.push(path.display().to_string());
    }
    if parts.contains(&"baseline") {
        let path = a
            .baselines
            .clone()
            .unwrap_or_else(|| dir.join("baselines/baselines.parquet"));
        if !path.exists() {
            bail!(
                "--method {method} needs {}: no such file (run `baseline-lsq` first)",
                path.display()
            );
        }
        let bt = Table::read(&path)?;
        let t = bt.f64s("t")?;
        let acc = match bt.column("accepted")? {
            Column::Bool(v) => v.clone(),
            _ => bail!("{}: column `accepted` is not boolean", path.display()),
        };
        let col = |c: &str| bt.f64s_with_nan(c);
        let (rx, ry, rz) = (col("rx")?, col("ry")?, col("rz")?);
        let cv: Vec<Vec<f64>> = ["c_xx", "c_xy", "c_xz", "c_yy", "c_yz", "c_zz"]
            .iter()
            .map(|c| col(c))
            .collect::<Result<_, _>>()?;
        let n0 = events.len();
        for i in 0..t.len() {
            if !acc[i] || !rx[i].is_finite() {
                continue;
            }
            let m = nalgebra::Matrix3::new(
                cv[0][i], cv[1][i], cv[2][i], cv[1][i], cv[3][i], cv[4][i], cv[2][i], cv[4][i],
                cv[5][i],
            );
            events.push(Event::Baseline {
                t: t[i],
                r: Vector3::new(rx[i], ry[i], rz[i]),
                cov: m,
            });
        }
        sources.push(format!("{} accepted baselines", events.len() - n0));
        inputs.push(path.display().to_string());
    }
    let sig = dr::process(&imu.slices(), &cfg.dr);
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
    let fused = fusion::run(&sig, &imu.t, start, cfg, &geo, &events, a.smooth, |k| {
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
