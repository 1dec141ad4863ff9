//! `milps-extract`: coil fields per switching cycle from a magnetometer stream (seed 3.2.2, 3.10).

use anyhow::{bail, Context};
use clap::Parser;
use nalgebra::Vector3;
use nlos_core::campaign::PositiveHalf;
use nlos_core::coil::{coil_field, distance_from_field, elevation_abs_from_angle, field_angle};
use nlos_core::milps::{detect_grid, edge_threshold, extract, Cycle, Method, Schedule};
use nlos_core::rotation::{quat_from_euler, rot_matrix};
use nlos_io::outputs::Outputs;
use nlos_io::{Column, Table};
use nlos_plot::TimeSeries;
use nlos_tools::{main_with, provenance};
use std::path::{Path, PathBuf};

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
    #[arg(long, allow_hyphen_values = true)]
    clock: Option<String>,
    /// map --ref's t onto the reference clock: OFFSET_S,DRIFT_PPM
    #[arg(long, allow_hyphen_values = true)]
    ref_clock: Option<String>,
    /// derotate (each slot's samples rotated into the body frame at its flip with the stream's
    /// gyro, then the seed's trend removal), trend (the seed's trend removal) or plain (raw
    /// cluster means)
    #[arg(long, default_value = "derotate")]
    method: String,
    /// with derotate: the magnetometer's hard-iron offset, subtracted before the rotation:
    /// none, auto (x and y from a sphere fit to the stream's own samples, printed; z, which a
    /// platform turning about z cannot show, stays 0) or X,Y,Z in mGs
    #[arg(long, default_value = "none", allow_hyphen_values = true)]
    hard_iron: String,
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
    #[arg(long, default_value = "auto")]
    gyro_noise: String,
    /// the switching schedule: config (the campaign's) or detect (from the reference IMU's flips,
    /// identified by the modelled coil fields at the reference point)
    #[arg(long, default_value = "config")]
    schedule: String,
    /// where to write the coil constants (default: kappa.csv beside --out)
    #[arg(long)]
    kappa_out: Option<PathBuf>,
    /// plot the raw signal, clusters, trend lines and extracted values (.png or .svg)
    #[arg(long)]
    plot: Option<PathBuf>,
    /// time window of the plot, s (reference clock): T0,T1
    #[arg(long, default_value = "30,36")]
    window: String,
}

/// A comma-separated list of numbers, `None` if one does not parse.
fn numbers(s: &str) -> Option<Vec<f64>> {
    s.split(',').map(|x| x.trim().parse::<f64>().ok()).collect()
}

fn clock(spec: &Option<String>, what: &str) -> anyhow::Result<(f64, f64)> {
    match spec {
        None => Ok((0.0, 0.0)),
        Some(s) => {
            let v = numbers(s)
                .ok_or_else(|| anyhow::anyhow!("{what} {s}: expected OFFSET_S,DRIFT_PPM"))?;
            if v.len() != 2 || v.iter().any(|x| !x.is_finite()) {
                bail!("{what} {s}: expected OFFSET_S,DRIFT_PPM");
            }
            Ok((v[0], v[1]))
        }
    }
}

/// The three axes of a magnetometer, or of a gyro.
type Axes = [Vec<f64>; 3];

/// t (mapped onto the reference clock), the three magnetometer axes and, with `gyro`, the rates
/// on the same rows; t must increase strictly.
fn read_mag(
    path: &Path,
    clk: (f64, f64),
    gyro: bool,
) -> anyhow::Result<(Vec<f64>, Axes, Option<Axes>)> {
    let t = Table::read(path)?;
    let time = t.f64s("t")?;
    if time.len() < 2 {
        bail!("{}: fewer than two rows", path.display());
    }
    nlos_tools::check_increasing(path, &time)?;
    // NaN samples are allowed here: the slots that hold them are skipped and reported
    let m = [
        t.f64s_with_nan("mag_x")?,
        t.f64s_with_nan("mag_y")?,
        t.f64s_with_nan("mag_z")?,
    ];
    let g = if gyro {
        let col = |c: &str| {
            t.f64s_with_nan(c).with_context(|| {
                "--method derotate needs the stream's gyro; --method trend does without".to_string()
            })
        };
        Some([col("gyr_x")?, col("gyr_y")?, col("gyr_z")?])
    } else {
        None
    };
    let tr = time
        .iter()
        .map(|&x| clk.0 + (1.0 + clk.1 * 1e-6) * x)
        .collect();
    Ok((tr, m, g))
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("milps-extract");
    // the log is printed once the outputs are in place: a failed run prints its error alone
    let mut log: Vec<String> = Vec::new();
    let (method, derotate) = match a.method.as_str() {
        "derotate" => (Method::Trend, true),
        "trend" => (Method::Trend, false),
        "plain" => (Method::Plain, false),
        m => bail!("--method {m}: expected derotate, trend or plain"),
    };
    if !(a.var_block >= 0.0 && a.var_block.is_finite()) {
        bail!("--var-block {} must be zero or positive", a.var_block);
    }
    if !(a.guard >= 0.0 && a.guard.is_finite()) {
        bail!("--guard {} must be zero or positive", a.guard);
    }
    if a.min_samples < 2 {
        bail!("--min-samples {}: must be at least 2", a.min_samples);
    }
    let window = plot_window(&a)?;
    let campaign = nlos_io::config::load_campaign(&a.campaign)?;
    let (cfg, tf) = (campaign.config, campaign.testfield);
    let mut outs = Outputs::new("milps-extract");
    outs.input(&a.imu)?.input(&a.campaign)?;
    if let Some(r) = &a.reference {
        outs.input(r)?;
    }
    let out_tmp = outs.file(&a.out)?;
    let kappa_path = a
        .kappa_out
        .clone()
        .unwrap_or_else(|| a.out.with_file_name("kappa.csv"));
    nlos_io::table::Format::of(&a.out)?;
    nlos_io::table::Format::of(&kappa_path)?;
    let kappa_tmp = match a.reference {
        Some(_) => Some(outs.file(&kappa_path)?),
        None => None,
    };
    let plot_tmp = a.plot.as_ref().map(|p| outs.file(p)).transpose()?;
    let m = &cfg.milps;
    let mut sched = Schedule {
        n_coils: m.coil_order.len(),
        first_slot_start: m.first_slot_start_s,
        half_period: m.half_period_s,
        positive_first: m.positive_half == PositiveHalf::First,
    };
    let coils: Vec<_> = m
        .coil_order
        .iter()
        .map(|id| {
            tf.coils.iter().find(|c| &c.id == id).with_context(|| {
                format!(
                    "{}: milps.coil_order names unknown coil `{id}`",
                    a.campaign.display()
                )
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let detect = match a.schedule.as_str() {
        "config" => false,
        "detect" => true,
        s => bail!("--schedule {s}: expected config or detect"),
    };
    if detect && a.reference.is_none() {
        bail!("--schedule detect needs the reference IMU (--ref)");
    }

    // the reference IMU: the switching grid it sees, the schedule, and the coil constants
    let mut kappa_rows: Vec<(String, f64, f64, f64, usize)> = Vec::new();
    if let Some(rp) = &a.reference {
        let (rt, rm, _) = read_mag(rp, clock(&a.ref_clock, "--ref-clock")?, false)?;
        let rpos = tf
            .reference_position()
            .map_err(|e| anyhow::anyhow!("{}: {e}", a.campaign.display()))?;
        let rrot = rot_matrix(&quat_from_euler(
            0.0,
            0.0,
            tf.reference_imu.yaw_deg.to_radians(),
        ))
        .transpose();
        let unit: Vec<Vector3<f64>> = coils
            .iter()
            .map(|c| rrot * coil_field(&rpos, &c.pos(), 1.0))
            .collect();
        match detect_grid(
            &rt,
            [&rm[0], &rm[1], &rm[2]],
            20,
            edge_threshold(&rm[2], 20),
            sched.half_period,
        ) {
            Some(g) => {
                let off = {
                    let x = (g.phase - sched.first_slot_start) / sched.half_period;
                    (x - x.round()) * sched.half_period
                };
                let dp = (g.half_period / sched.half_period - 1.0) * 1e6;
                log.push(format!("milps-extract: reference IMU sees {} switching edges: half period {:.6} s ({dp:+.0} ppm from the schedule), phase offset {:+.4} s", g.edges, g.half_period, off));
                if detect {
                    // which edge starts coil 0's slot, and which half is positive: the candidate
                    // whose extracted fields best match the modelled fields at the reference point
                    let n = sched.n_coils;
                    let mut best: Option<(f64, Schedule)> = None;
                    for j in 0..2 * n {
                        for positive_first in [true, false] {
                            let cand = Schedule {
                                n_coils: n,
                                first_slot_start: g.phase + j as f64 * g.half_period,
                                half_period: g.half_period,
                                positive_first,
                            };
                            let (rc, _) = extract(
                                &rt,
                                [&rm[0], &rm[1], &rm[2]],
                                &cand,
                                a.guard,
                                a.min_samples,
                                Method::Plain,
                                a.var_block,
                            );
                            let score: f64 = rc
                                .iter()
                                .map(|c| {
                                    (Vector3::from(c.b) - unit[c.coil] * coils[c.coil].kappa())
                                        .norm_squared()
                                })
                                .sum::<f64>()
                                / rc.len().max(1) as f64;
                            if !rc.is_empty() && best.as_ref().map(|b| score < b.0).unwrap_or(true)
                            {
                                best = Some((score, cand));
                            }
                        }
                    }
                    let (score, cand) = best
                        .context("no candidate schedule gives a cycle on the reference stream")?;
                    log.push(format!(
                        "milps-extract: detected schedule: first slot at {:.4} s (+ k·{:.6} s), {} half positive; rms misfit at the reference point {:.3} mGs",
                        cand.first_slot_start,
                        2.0 * cand.half_period,
                        if cand.positive_first { "first" } else { "second" },
                        score.sqrt()
                    ));
                    let shift = {
                        let x = (cand.first_slot_start - m.first_slot_start_s)
                            / (2.0 * n as f64 * cand.half_period);
                        (x - x.round()) * 2.0 * n as f64 * cand.half_period
                    };
                    if shift.abs() > 0.010
                        || cand.positive_first != sched.positive_first
                        || dp.abs() > 100.0
                    {
                        log.push(format!("milps-extract: warning: the detected schedule differs from {} (shift {shift:+.4} s); using the detected one", a.campaign.display()));
                    }
                    sched = cand;
                } else if off.abs() > 0.010 || dp.abs() > 100.0 {
                    log.push(format!("milps-extract: warning: the schedule in {} disagrees with the flips the reference IMU sees", a.campaign.display()));
                }
            }
            None if detect => bail!(
                "{}: no switching edges found, so no schedule can be detected",
                rp.display()
            ),
            None => log.push(format!(
                "milps-extract: warning: no switching edges found in {}",
                rp.display()
            )),
        }
        let (rc, _) = extract(
            &rt,
            [&rm[0], &rm[1], &rm[2]],
            &sched,
            a.guard,
            a.min_samples,
            Method::Plain,
            a.var_block,
        );
        for (ci, coil) in coils.iter().enumerate() {
            // measured = κ · unit field in the reference IMU's frame: least squares per cycle, then the mean
            let u = unit[ci];
            let ms: Vec<&Cycle> = rc.iter().filter(|c| c.coil == ci).collect();
            if ms.is_empty() {
                continue;
            }
            let uu = u.norm_squared();
            let ks: Vec<f64> = ms.iter().map(|c| Vector3::from(c.b).dot(&u) / uu).collect();
            let k = ks.iter().sum::<f64>() / ks.len() as f64;
            let sd = if ks.len() > 1 {
                (ks.iter().map(|x| (x - k).powi(2)).sum::<f64>()
                    / (ks.len() - 1) as f64
                    / ks.len() as f64)
                    .sqrt()
            } else {
                f64::NAN
            };
            kappa_rows.push((coil.id.clone(), k, sd, coil.kappa(), ks.len()));
            log.push(format!("milps-extract: coil {}: kappa {:.2} ± {:.2} mGs·m³ from {} cycles at {} (nominal {:.2})", coil.id, k, sd, ks.len(), tf.reference_imu.point, coil.kappa()));
        }
    }

    let (t, mut mag, gyr) = read_mag(&a.imu, clock(&a.clock, "--clock")?, derotate)?;
    let t_extract = std::time::Instant::now();
    if a.hard_iron != "none" {
        if gyr.is_none() {
            bail!("--hard-iron {}: needs --method derotate (without rotation compensation a constant offset cancels in the cycles)", a.hard_iron);
        }
        let h = if a.hard_iron == "auto" {
            let f = nlos_core::milps::hard_iron_fit([&mag[0], &mag[1], &mag[2]]).with_context(
                || format!("{}: --hard-iron auto: the sphere fit failed (too few finite samples, or the platform did not turn)", a.imu.display()),
            )?;
            log.push(format!(
                "milps-extract: hard-iron offset x {:.2} ± {:.2}, y {:.2} ± {:.2} mGs (z not fitted), sphere radius {:.1} mGs, rms {:.2} mGs from {} samples",
                f.offset[0], f.sd[0], f.offset[1], f.sd[1], f.radius, f.rms, f.used
            ));
            f.offset
        } else {
            let v = numbers(&a.hard_iron)
                .filter(|v| v.len() == 3 && v.iter().all(|x| x.is_finite()))
                .with_context(|| {
                    format!(
                        "--hard-iron {}: expected none, auto or X,Y,Z in mGs",
                        a.hard_iron
                    )
                })?;
            [v[0], v[1], v[2]]
        };
        for ax in 0..3 {
            for m in mag[ax].iter_mut() {
                *m -= h[ax];
            }
        }
    }
    // the derotation's rate noise, rad/s per sample and axis
    let dt = nlos_core::dr::median_dt(&t);
    let gyro_sigma: Option<[f64; 3]> = match (&gyr, a.gyro_noise.as_str()) {
        (None, _) | (_, "none") => None,
        (Some(g), "auto") => {
            // windows of 1 s
            let w = (1.0 / dt.max(1e-6)).round() as usize;
            let est = [0, 1, 2].map(|ax| nlos_core::milps::white_noise_sigma(&g[ax], w));
            if est.iter().any(|e| e.is_none()) {
                log.push("milps-extract: warning: --gyro-noise auto needs a second of gyro samples without a NaN; the derotation's noise is left out where it cannot be estimated".into());
            }
            let est = est.map(|e| e.unwrap_or(0.0));
            log.push(format!(
                "milps-extract: gyro white noise (auto) x {:.3}, y {:.3}, z {:.3} °/s per sample",
                est[0].to_degrees(),
                est[1].to_degrees(),
                est[2].to_degrees()
            ));
            Some(est)
        }
        (Some(_), spec) => {
            let v = numbers(spec)
                .filter(|v| (v.len() == 1 || v.len() == 3) && v.iter().all(|x| x.is_finite() && *x >= 0.0))
                .with_context(|| format!("--gyro-noise {spec}: expected auto, none, X or X,Y,Z in °/s (zero or positive)"))?;
            let v: Vec<f64> = v.iter().map(|x| x.to_radians()).collect();
            Some(if v.len() == 1 {
                [v[0]; 3]
            } else {
                [v[0], v[1], v[2]]
            })
        }
    };
    if let Some(g) = gyr {
        // the rates are on the magnetometer's rows (one IMU); a NaN rate skips its slot
        mag = nlos_core::milps::derotate(
            &t,
            [&g[0], &g[1], &g[2]],
            [&mag[0], &mag[1], &mag[2]],
            &sched,
        );
    }
    let (mut cycles, skipped) = extract(
        &t,
        [&mag[0], &mag[1], &mag[2]],
        &sched,
        a.guard,
        a.min_samples,
        method,
        a.var_block,
    );
    if let Some(sg) = gyro_sigma {
        nlos_core::milps::add_derotation_noise(
            &mut cycles,
            &t,
            [&mag[0], &mag[1], &mag[2]],
            &sched,
            method,
            sg,
        );
    }
    let extract_ms = t_extract.elapsed().as_secs_f64() * 1e3;
    if cycles.is_empty() {
        bail!(
            "{}: no switching cycle could be extracted ({} slots skipped{})",
            a.imu.display(),
            skipped.len(),
            skipped
                .first()
                .map(|s| format!(", e.g. {}", s.reason))
                .unwrap_or_default()
        );
    }
    for s in &skipped {
        log.push(format!(
            "milps-extract: slot {} (flip at {:.3} s) skipped: {}",
            s.slot, s.t, s.reason
        ));
    }

    // orientation-free geometry (3.7)–(3.9) for a level platform (θ from the body-frame z); κ as
    // estimated at the reference point, else the coil's nominal value
    let kappa_of = |ci: usize| {
        kappa_rows
            .iter()
            .find(|r| r.0 == coils[ci].id)
            .map(|r| r.1)
            .unwrap_or_else(|| coils[ci].kappa())
    };
    let geometry: Vec<(f64, f64, f64)> = cycles
        .iter()
        .map(|c| {
            let b = Vector3::from(c.b);
            let theta = field_angle(&b);
            let elev = elevation_abs_from_angle(theta);
            (
                theta,
                elev,
                distance_from_field(b.norm(), elev, kappa_of(c.coil)),
            )
        })
        .collect();
    let prov = provenance(
        "milps-extract",
        vec![
            a.imu.display().to_string(),
            a.campaign.display().to_string(),
            format!("method={} guard={}", a.method, a.guard),
        ],
    );
    let norm = |c: &Cycle| Vector3::from(c.b).norm();
    let table = Table::new()
        .with("t", Column::F64(cycles.iter().map(|c| c.t).collect()))
        .with(
            "coil",
            Column::Str(
                cycles
                    .iter()
                    .map(|c| m.coil_order[c.coil].clone())
                    .collect(),
            ),
        )
        .with("bx", Column::F64(cycles.iter().map(|c| c.b[0]).collect()))
        .with("by", Column::F64(cycles.iter().map(|c| c.b[1]).collect()))
        .with("bz", Column::F64(cycles.iter().map(|c| c.b[2]).collect()))
        .with(
            "var_bx",
            Column::F64(cycles.iter().map(|c| c.var[0]).collect()),
        )
        .with(
            "var_by",
            Column::F64(cycles.iter().map(|c| c.var[1]).collect()),
        )
        .with(
            "var_bz",
            Column::F64(cycles.iter().map(|c| c.var[2]).collect()),
        )
        .with("b_norm", Column::F64(cycles.iter().map(norm).collect()))
        .with(
            "n_pos",
            Column::I64(cycles.iter().map(|c| c.n.0 as i64).collect()),
        )
        .with(
            "n_neg",
            Column::I64(cycles.iter().map(|c| c.n.1 as i64).collect()),
        )
        .with(
            "slope_x",
            Column::F64(cycles.iter().map(|c| c.slope[0]).collect()),
        )
        .with(
            "slope_y",
            Column::F64(cycles.iter().map(|c| c.slope[1]).collect()),
        )
        .with(
            "slope_z",
            Column::F64(cycles.iter().map(|c| c.slope[2]).collect()),
        )
        .with(
            "theta_level",
            Column::F64(geometry.iter().map(|g| g.0).collect()),
        )
        .with(
            "elevation_abs_level",
            Column::F64(geometry.iter().map(|g| g.1).collect()),
        )
        .with(
            "distance_level_m",
            Column::F64(geometry.iter().map(|g| g.2).collect()),
        );
    table.write(&out_tmp, &prov)?;
    if let (Some(kp), true) = (&kappa_tmp, kappa_rows.is_empty()) {
        outs.discard(kp);
    } else if let Some(kp) = &kappa_tmp {
        Table::new()
            .with(
                "coil",
                Column::Str(kappa_rows.iter().map(|r| r.0.clone()).collect()),
            )
            .with(
                "kappa_mgs_m3",
                Column::F64(kappa_rows.iter().map(|r| r.1).collect()),
            )
            .with(
                "sd_mgs_m3",
                Column::OptF64(
                    kappa_rows
                        .iter()
                        .map(|r| r.2.is_finite().then_some(r.2))
                        .collect(),
                ),
            )
            .with(
                "nominal_mgs_m3",
                Column::F64(kappa_rows.iter().map(|r| r.3).collect()),
            )
            .with(
                "n_cycles",
                Column::I64(kappa_rows.iter().map(|r| r.4 as i64).collect()),
            )
            .write(kp, &prov)?;
    }
    log.push(format!(
        "milps-extract: {} cycles written to {}, {} slots skipped; extracting {} samples ({:.0} s) took {extract_ms:.1} ms",
        cycles.len(),
        a.out.display(),
        skipped.len(),
        t.len(),
        t[t.len() - 1] - t[0]
    ));

    if let Some(pp) = &plot_tmp {
        let w = window;
        let idx: Vec<usize> = (0..t.len())
            .filter(|&i| t[i] >= w[0] && t[i] <= w[1])
            .collect();
        let mut series = Vec::new();
        let mut colors = Vec::new();
        for (ax, name) in ["mag_x", "mag_y", "mag_z"].iter().enumerate() {
            // each axis about its window mean, so that the three share one axis
            let mean = idx.iter().map(|&i| mag[ax][i]).sum::<f64>() / idx.len().max(1) as f64;
            series.push((
                format!("{name} (window mean {mean:.1} mGs removed)"),
                idx.iter().map(|&i| t[i]).collect(),
                idx.iter().map(|&i| mag[ax][i] - mean).collect(),
            ));
            colors.push(ax);
            for c in cycles.iter().filter(|c| c.t > w[0] && c.t < w[1]) {
                // the removed trend line through each cluster's level, and ±b around the slot mean
                let h = sched.half_period;
                let level = c.b[ax];
                let (sa, sb) = if sched.positive_first {
                    (level, -level)
                } else {
                    (-level, level)
                };
                let slot_mean = idx
                    .iter()
                    .filter(|&&i| (t[i] - c.t).abs() < h)
                    .map(|&i| mag[ax][i] - mean)
                    .sum::<f64>()
                    / idx
                        .iter()
                        .filter(|&&i| (t[i] - c.t).abs() < h)
                        .count()
                        .max(1) as f64;
                for (x0, x1, v) in [
                    (c.t - h + a.guard, c.t - a.guard, sa),
                    (c.t + a.guard, c.t + h - a.guard, sb),
                ] {
                    let xs = vec![x0, x1];
                    let ys = xs
                        .iter()
                        .map(|x| slot_mean + v + c.slope[ax] * (x - c.t))
                        .collect();
                    series.push((String::new(), xs, ys));
                    colors.push(ax);
                }
            }
        }
        let fig = TimeSeries {
            title: format!(
                "magnetometer, {} .. {} s: clusters with their trend lines at ±b ({} method)",
                w[0], w[1], a.method
            ),
            x_label: "t (s, reference clock)".into(),
            y_label: "field about the window mean (mGs)".into(),
            series,
            y_from_zero: false,
            colors,
        };
        nlos_plot::save(pp, (1400, 600), &fig)?;
    }
    outs.commit()?;
    for line in log {
        eprintln!("{line}");
    }
    Ok(())
}

/// The plot's time window, T0,T1 with T1 > T0 (checked whether or not --plot is given).
fn plot_window(a: &Args) -> anyhow::Result<[f64; 2]> {
    let w = numbers(&a.window)
        .ok_or_else(|| anyhow::anyhow!("--window {}: expected T0,T1", a.window))?;
    if w.len() != 2 || !w.iter().all(|x| x.is_finite()) || w[1] <= w[0] {
        bail!("--window {}: expected T0,T1 with T1 > T0", a.window);
    }
    if let Some(p) = &a.plot {
        nlos_plot::check_type(p)?;
    }
    Ok([w[0], w[1]])
}

fn main() -> std::process::ExitCode {
    main_with("milps-extract", run)
}
