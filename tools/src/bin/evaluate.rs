//! `evaluate`: accuracy of tracks at the control-point crossings (MQA, eq. 7.2) and against the
//! truth (APE), with tables, a Markdown report and plots.

use anyhow::{bail, Context};
use clap::Parser;
use nalgebra::{Matrix3, Vector3, Vector4};
use nlos_core::baseline::Sensor;
use nlos_core::campaign::CampaignConfig;
use nlos_core::eval::{
    ape, deviation_at, mqa, nees, no_rotation, tum_line, AtError, Deviation, Track,
};
use nlos_core::fusion::{milps_field_var, slot_field_jac, CoilGeom, FuseConfig};
use nlos_core::readings::{uwb_z, z_stats, ZStats};
use nlos_core::rotation::{rot_matrix, yaw_of};
use nlos_io::outputs::Outputs;
use nlos_io::{Column, Table};
use nlos_plot::{Bars, FloorPlan, TimeSeries};
use nlos_tools::camera::EventKind;
use nlos_tools::{main_with, progress, provenance};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const EXAMPLE: &str = "\
Example:
  evaluate out/t1
      evaluates every out/t1/fuse/*.parquet at the control-point crossings of
      out/t1/raw/camera_events.csv (out/t1/synced/ if present) and, since out/t1/truth/ exists,
      against the truth; writes out/t1/eval/{summary.csv, deviations.csv, report.md, plots}.
  evaluate out/t1 out/t2 out/t3 --summary out/summary.csv      several campaigns, one summary
  evaluate out/t1 --track my.parquet --method uwb --tum out/tum  one track; TUM files for evo_ape

A track needs t, x, y, z (reference clock, m); with q0..q3 the crossing lever arm
(platform.crossing_lever_m) is applied through the orientation and the yaw is evaluated.

With truth/trajectory.parquet the readings are checked too (eval/readings.csv and the report):
each UWB reading of synced/uwb.csv and each MILPS cycle of milps/cycles.parquet (against
truth/milps.parquet) as z = residual at the true state / the σ fuse gives it (--fuse-config,
default fuse's defaults); the mean z² per component within 4σ against its 95 % band, the
readings beyond 4σ (gross) counted apart:
  evaluate out/t1 --fuse-config my-fuse.toml        the σ of my-fuse.toml's [obs]";

/// Evaluate tracks against the control points (MQA, seed eq. 7.2) and the truth.
#[derive(Parser, Debug)]
#[command(name = "evaluate", version, after_help = EXAMPLE)]
struct Args {
    /// campaign folders
    #[arg(required = true)]
    campaigns: Vec<PathBuf>,
    /// track files (one campaign only; default: <campaign>/fuse/*.parquet)
    #[arg(long)]
    track: Vec<PathBuf>,
    /// method names of the tracks, in order (default: the track's `nlos.method` metadata, else its file name)
    #[arg(long)]
    method: Vec<String>,
    /// output folder (one campaign only; default <campaign>/eval)
    #[arg(long)]
    out: Option<PathBuf>,
    /// also write all campaigns' summary rows into this file
    #[arg(long)]
    summary: Option<PathBuf>,
    /// reference yaw from this track instead of the truth (e.g. the gyro-only track of route 3)
    #[arg(long)]
    yaw_ref: Option<PathBuf>,
    /// write TUM trajectory files (each track, and the truth at the track's times) into this folder
    #[arg(long)]
    tum: Option<PathBuf>,
    /// the σ the readings are checked against (fuse's --config; default fuse's own defaults)
    #[arg(long)]
    fuse_config: Option<PathBuf>,
    /// plot formats
    #[arg(long, value_delimiter = ',', default_value = "png,svg")]
    plots: Vec<String>,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
}

/// σ of x, y, z per sample (sd_x, sd_y, sd_z), where a track carries them.
type Sd = Option<Vec<[f64; 3]>>;
/// A track, its Parquet metadata and its σ.
type TrackFile = (Track, Vec<(String, String)>, Sd);

/// Read a track table: t, x, y, z and optionally q0..q3 and sd_x, sd_y, sd_z.
fn read_track(path: &Path) -> anyhow::Result<TrackFile> {
    let t = Table::read(path)?;
    // NaN and empty cells are kept as NaN (counted, and reported per crossing); text is an error
    let num = |c: &str| -> anyhow::Result<Vec<f64>> { Ok(t.f64s_with_nan(c)?) };
    let time = t.f64s("t")?;
    nlos_tools::check_increasing(path, &time)?;
    if time.is_empty() {
        bail!("{}: the track has no rows", path.display());
    }
    let (x, y, z) = (num("x")?, num("y")?, num("z")?);
    let pos = (0..time.len())
        .map(|i| Vector3::new(x[i], y[i], z[i]))
        .collect();
    let q = if ["q0", "q1", "q2", "q3"].iter().all(|c| t.has(c)) {
        let q: Vec<Vec<f64>> = ["q0", "q1", "q2", "q3"]
            .iter()
            .map(|c| num(c))
            .collect::<anyhow::Result<_>>()?;
        Some(
            (0..time.len())
                .map(|i| Vector4::new(q[0][i], q[1][i], q[2][i], q[3][i]))
                .collect(),
        )
    } else {
        None
    };
    let sd = if ["sd_x", "sd_y", "sd_z"].iter().all(|c| t.has(c)) {
        let s = [num("sd_x")?, num("sd_y")?, num("sd_z")?];
        Some(
            (0..time.len())
                .map(|i| [s[0][i], s[1][i], s[2][i]])
                .collect(),
        )
    } else {
        None
    };
    Ok((Track { t: time, pos, q }, t.metadata.clone(), sd))
}

/// Writes one figure to a path (the extension decides the format).
type SaveFn = Box<dyn Fn(&Path) -> Result<(), nlos_plot::PlotError>>;

struct Crossing {
    visit: usize,
    point: String,
    t: f64,
}

struct PointRow {
    run: String,
    method: String,
    visit: usize,
    point: String,
    t: f64,
    status: String,
    dev: Option<Deviation>,
}

struct Summary {
    campaign: String,
    run: String,
    method: String,
    n_points: usize,
    n_skipped: usize,
    xy: Option<f64>,
    z: Option<f64>,
    yaw_deg: Option<f64>,
    ape_rms: Option<f64>,
    ape_max: Option<f64>,
    nees_xy: Option<f64>,
    nees_z: Option<f64>,
    nan_rows: usize,
}

/// The runs whose xy MQA exceeds 20 times the median of all runs (and 5 m): drawn with the others
/// they would leave nothing else visible.
fn off_scale(rows: &[Summary]) -> std::collections::HashSet<String> {
    let mut xy: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.xy)
        .filter(|v| v.is_finite())
        .collect();
    if xy.len() < 2 {
        return Default::default();
    }
    xy.sort_by(|a, b| a.total_cmp(b));
    let limit = (20.0 * xy[xy.len() / 2]).max(5.0);
    rows.iter()
        .filter(|r| r.xy.is_some_and(|v| v > limit))
        .map(|r| r.run.clone())
        .collect()
}

fn summary_table(rows: &[Summary]) -> Table {
    Table::new()
        .with(
            "campaign",
            Column::Str(rows.iter().map(|r| r.campaign.clone()).collect()),
        )
        .with(
            "run",
            Column::Str(rows.iter().map(|r| r.run.clone()).collect()),
        )
        .with(
            "method",
            Column::Str(rows.iter().map(|r| r.method.clone()).collect()),
        )
        .with(
            "n_points",
            Column::I64(rows.iter().map(|r| r.n_points as i64).collect()),
        )
        .with(
            "mqa_xy_m",
            Column::OptF64(rows.iter().map(|r| r.xy).collect()),
        )
        .with(
            "mqa_z_m",
            Column::OptF64(rows.iter().map(|r| r.z).collect()),
        )
        .with(
            "mqa_yaw_deg",
            Column::OptF64(rows.iter().map(|r| r.yaw_deg).collect()),
        )
        .with(
            "n_skipped",
            Column::I64(rows.iter().map(|r| r.n_skipped as i64).collect()),
        )
        .with(
            "ape_rms_m",
            Column::OptF64(rows.iter().map(|r| r.ape_rms).collect()),
        )
        .with(
            "ape_max_m",
            Column::OptF64(rows.iter().map(|r| r.ape_max).collect()),
        )
        .with(
            "nan_rows",
            Column::I64(rows.iter().map(|r| r.nan_rows as i64).collect()),
        )
        .with(
            "nees_xy",
            Column::OptF64(rows.iter().map(|r| r.nees_xy).collect()),
        )
        .with(
            "nees_z",
            Column::OptF64(rows.iter().map(|r| r.nees_z).collect()),
        )
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "—".into())
}

/// One row of eval/readings.csv.
struct ReadingRow {
    stream: &'static str,
    component: &'static str,
    stats: ZStats,
}

/// Residuals beyond this many σ are gross readings, counted apart.
const READINGS_CUT: f64 = 4.0;

/// The readings against the truth ([`nlos_core::readings`]): UWB readings of synced/uwb.csv at
/// the true tag position; MILPS cycles of milps/cycles.parquet, the far ones (|b| < 10 mGs)
/// against truth/milps.parquet's field at the flip, the near ones against the slot model
/// (`obs.milps_slot_model`) at the true state — the extraction's weights applied to the coil's
/// field along the slot at the true velocity through the true position at the flip, with the
/// nominal κ — since they also carry the field's curvature over the slot (without the cycles'
/// n_pos/n_neg the near ones are left out; with `milps_slot_model` off, the filter's model is
/// the field at the flip and they are compared with that, as `near_flip_all`). Streams whose
/// files are missing are left out. Also returns the files read.
fn readings_check(
    dir: &Path,
    cfg: &CampaignConfig,
    tf: &nlos_core::testfield::TestField,
    truth: &Track,
    fuse: &FuseConfig,
) -> anyhow::Result<(Vec<ReadingRow>, Vec<String>)> {
    let mut rows = Vec::new();
    let mut inputs = Vec::new();
    let uwb_path = dir.join("synced/uwb.csv");
    if uwb_path.exists() {
        let sensors: Vec<Sensor> = tf.uwb_sensors.iter().map(Into::into).collect();
        let levers = nlos_tools::uwb::tag_levers(cfg);
        let rs = nlos_tools::uwb::read_campaign_uwb(&uwb_path, cfg, tf)?;
        let sa = fuse.obs.sigma_aoa_deg.to_radians();
        let (mut za, mut ze, mut zt) = (Vec::new(), Vec::new(), Vec::new());
        for r in &rs {
            let Ok((p, q)) = truth.at(r.t) else { continue };
            let p = p + q.map_or(Matrix3::identity(), |q| rot_matrix(&q)) * levers[r.tag];
            let (a, e, d) = uwb_z(
                &p,
                &sensors,
                r.sensor,
                (r.az, r.el, r.tdoa),
                sa,
                fuse.obs.sigma_tdoa_m,
            );
            za.push(a);
            ze.push(e);
            zt.extend(d);
        }
        let all: Vec<f64> = za.iter().chain(&ze).chain(&zt).copied().collect();
        for (component, z) in [
            ("azimuth", za),
            ("elevation", ze),
            ("tdoa", zt),
            ("all", all),
        ] {
            rows.push(ReadingRow {
                stream: "uwb",
                component,
                stats: z_stats(z, READINGS_CUT),
            });
        }
        inputs.push(uwb_path.display().to_string());
    }
    let (cyc_path, tm_path) = (
        dir.join("milps/cycles.parquet"),
        dir.join("truth/milps.parquet"),
    );
    if cyc_path.exists() && tm_path.exists() {
        let ct = Table::read(&cyc_path)?;
        let tt = Table::read(&tm_path)?;
        let (t, coil) = (ct.f64s("t")?, ct.strs("coil")?);
        let b = [ct.f64s("bx")?, ct.f64s("by")?, ct.f64s("bz")?];
        let vb = [ct.f64s("var_bx")?, ct.f64s("var_by")?, ct.f64s("var_bz")?];
        let (tt_t, tt_coil) = (tt.f64s("t")?, tt.strs("coil")?);
        let bt = [tt.f64s("bx")?, tt.f64s("by")?, tt.f64s("bz")?];
        // the truth's cycles of each coil, in time order
        let mut by_coil: std::collections::HashMap<&str, Vec<(f64, usize)>> = Default::default();
        for i in 0..tt_t.len() {
            by_coil.entry(&tt_coil[i]).or_default().push((tt_t[i], i));
        }
        for v in by_coil.values_mut() {
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        // the slot model's weights need the cycles' sample counts
        let dt = 1.0 / cfg.imu.rate_hz;
        let weights = nlos_tools::cycles::slot_weights_per_row(&ct, dt, &cfg.milps);
        let mut far: [Vec<f64>; 3] = Default::default();
        let mut near = Vec::new();
        for i in 0..t.len() {
            let Some(list) = by_coil.get(coil[i].as_str()) else {
                bail!(
                    "{}: row {}, column `coil`: `{}` is not in {}",
                    cyc_path.display(),
                    i + 1,
                    coil[i],
                    tm_path.display()
                );
            };
            let k = list.partition_point(|e| e.0 < t[i]);
            let best = [k.checked_sub(1), (k < list.len()).then_some(k)]
                .into_iter()
                .flatten()
                .min_by(|&a, &b| {
                    (list[a].0 - t[i])
                        .abs()
                        .total_cmp(&(list[b].0 - t[i]).abs())
                });
            // the truth is written at the same flips; a cycle without one is not compared
            let Some(j) = best.filter(|&j| (list[j].0 - t[i]).abs() < 1e-3) else {
                continue;
            };
            let j = list[j].1;
            let bi = Vector3::new(b[0][i], b[1][i], b[2][i]);
            let btj = Vector3::new(bt[0][j], bt[1][j], bt[2][j]);
            let vi = Vector3::new(vb[0][i], vb[1][i], vb[2][i]);
            let tc = tf.coils.iter().find(|c| c.id == coil[i]);
            let at_flip = truth.at(t[i]).ok();
            let d = tc
                .zip(at_flip)
                .map_or(f64::NAN, |(c, (p, _))| (p - c.pos()).norm());
            let var = milps_field_var(&fuse.obs, &bi, &vi, d);
            if btj.norm() < 10.0 {
                for k in 0..3 {
                    far[k].push((bi[k] - btj[k]) / var[k].sqrt());
                }
            } else if !fuse.obs.milps_slot_model {
                // the filter's model is then the field at the flip
                near.extend((0..3).map(|k| (bi[k] - btj[k]) / var[k].sqrt()));
            } else if let (Some(w), Some(c)) = (weights.as_ref().map(|w| &w[i]), tc) {
                // the extraction's weights over the slot, applied to the coil's field along the
                // true path, in the body frame at the flip
                let geom = CoilGeom {
                    pos: c.pos(),
                    kappa: c.kappa(),
                };
                // the true position and velocity at the flip (a central difference of the truth)
                let h = 0.5 * dt;
                let (Some((p0, Some(q))), Ok((pa, _)), Ok((pb, _))) =
                    (at_flip, truth.at(t[i] - h), truth.at(t[i] + h))
                else {
                    continue;
                };
                let v = (pb - pa) / (2.0 * h);
                let (room, _, _) = slot_field_jac(&p0, &v, &geom, w);
                let model = rot_matrix(&q).transpose() * room;
                near.extend((0..3).map(|k| (bi[k] - model[k]) / var[k].sqrt()));
            }
        }
        let all: Vec<f64> = far.iter().flatten().copied().collect();
        let [fx, fy, fz] = far;
        for (component, z) in [
            ("far_bx", fx),
            ("far_by", fy),
            ("far_bz", fz),
            ("far_all", all),
            (
                if fuse.obs.milps_slot_model {
                    "near_slot_all"
                } else {
                    "near_flip_all"
                },
                near,
            ),
        ] {
            rows.push(ReadingRow {
                stream: "milps",
                component,
                stats: z_stats(z, READINGS_CUT),
            });
        }
        inputs.push(cyc_path.display().to_string());
        inputs.push(tm_path.display().to_string());
    }
    Ok((rows, inputs))
}

fn readings_table(campaign: &str, rows: &[ReadingRow]) -> Table {
    let f = |g: &dyn Fn(&ZStats) -> f64| Column::F64(rows.iter().map(|r| g(&r.stats)).collect());
    Table::new()
        .with(
            "campaign",
            Column::Str(rows.iter().map(|_| campaign.to_string()).collect()),
        )
        .with(
            "stream",
            Column::Str(rows.iter().map(|r| r.stream.to_string()).collect()),
        )
        .with(
            "component",
            Column::Str(rows.iter().map(|r| r.component.to_string()).collect()),
        )
        .with(
            "n",
            Column::I64(rows.iter().map(|r| r.stats.n as i64).collect()),
        )
        .with(
            "n_beyond",
            Column::I64(rows.iter().map(|r| r.stats.n_beyond as i64).collect()),
        )
        .with("mean_z2", f(&|s| s.mean_z2))
        .with("expected", f(&|s| s.expected))
        .with("band_lo", f(&|s| s.band.0))
        .with("band_hi", f(&|s| s.band.1))
        .with(
            "inside",
            Column::Bool(rows.iter().map(|r| r.stats.inside()).collect()),
        )
}

/// Evaluate one campaign; `fuse` gives the σ the readings are checked against.
/// Returns the summaries and the campaign's outputs, staged (the caller commits them).
fn evaluate_campaign(
    dir: &Path,
    a: &Args,
    fuse: &FuseConfig,
) -> anyhow::Result<(Vec<Summary>, Outputs)> {
    let cfg_path = dir.join("campaign.toml");
    let campaign = nlos_io::config::load_campaign(&cfg_path)?;
    let (cfg, tf) = (campaign.config, campaign.testfield);
    let two_d = tf.route(&cfg.route).map(|r| r.two_d).unwrap_or(false);
    let events_path = if dir.join("synced/camera_events.csv").exists() {
        dir.join("synced/camera_events.csv")
    } else {
        dir.join("raw/camera_events.csv")
    };
    let ev = Table::read(&events_path)?;
    let (kinds, times, values) = (ev.strs("kind")?, ev.f64s("t")?, ev.opt_strs("value")?);
    nlos_tools::camera::check_order(&events_path, &times)?;
    let kinds = nlos_tools::camera::check_events(&events_path, &kinds)?;
    let crossings: Vec<Crossing> = (0..kinds.len())
        .filter(|&i| kinds[i] == EventKind::ControlPoint)
        .enumerate()
        .map(|(k, i)| Crossing {
            visit: k + 1,
            point: values[i].clone().unwrap_or_default(),
            t: times[i],
        })
        .collect();
    if crossings.is_empty() {
        bail!("{}: no control_point events", events_path.display());
    }
    if crossings
        .iter()
        .all(|c| tf.point(&c.point, two_d).is_none())
    {
        bail!(
            "{}: none of the {} control_point events names a point of the test field (the first: `{}`)",
            events_path.display(),
            crossings.len(),
            nlos_tools::clip(&crossings[0].point, 24)
        );
    }
    // tracks
    let tracks: Vec<PathBuf> = if !a.track.is_empty() {
        a.track.clone()
    } else {
        let fuse = dir.join("fuse");
        let mut v: Vec<PathBuf> = std::fs::read_dir(&fuse)
            .with_context(|| {
                format!(
                    "{}: no tracks (give --track, or run fuse first)",
                    fuse.display()
                )
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("parquet"))
            .collect();
        v.sort();
        if v.is_empty() {
            bail!("{}: no tracks (*.parquet)", fuse.display());
        }
        v
    };
    let mut outs = Outputs::new("evaluate");
    let target = a.out.clone().unwrap_or_else(|| dir.join("eval"));
    nlos_tools::campaign_inputs(
        &mut outs,
        dir,
        &["raw", "synced", "truth", "fuse", "milps", "baselines"],
    )?;
    for p in tracks.iter().chain(&a.yaw_ref).chain(&a.fuse_config) {
        outs.input(p)?;
    }
    let out = outs.dir(&target)?;
    let mut tum_files = Vec::new();
    if let Some(tum) = &a.tum {
        for path in &tracks {
            let run = path.file_stem().unwrap_or_default().to_string_lossy();
            let track = outs.file(&tum.join(format!("{}_{run}.tum", cfg.name)))?;
            let truth = match dir.join("truth/trajectory.parquet").exists() {
                true => Some(outs.file(&tum.join(format!("{}_{run}.truth.tum", cfg.name)))?),
                false => None,
            };
            tum_files.push((track, truth));
        }
    }
    let truth_path = dir.join("truth/trajectory.parquet");
    let truth = if truth_path.exists() {
        Some(read_track(&truth_path)?.0)
    } else {
        None
    };
    let yaw_ref = match &a.yaw_ref {
        Some(p) => Some(read_track(p)?.0),
        None => truth.clone(),
    };
    let mut summaries = Vec::new();
    let mut points: Vec<PointRow> = Vec::new();
    let mut loaded: Vec<(String, String, Track)> = Vec::new();
    for (k, path) in tracks.iter().enumerate() {
        let (track, meta, sd) = read_track(path)?;
        let run = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let method = a
            .method
            .get(k)
            .cloned()
            .or_else(|| {
                meta.iter()
                    .find(|(k, _)| k == "nlos.method")
                    .map(|(_, v)| v.clone())
            })
            .unwrap_or_else(|| run.clone());
        let mut devs = Vec::new();
        let mut skipped = 0;
        for c in &crossings {
            let status;
            let mut dev = None;
            match tf.point(&c.point, two_d) {
                None => status = "unknown_point".to_string(),
                Some(cp) => {
                    let yr = yaw_ref
                        .as_ref()
                        .and_then(|y| y.at(c.t).ok())
                        .and_then(|(_, q)| q.map(|q| yaw_of(&q)));
                    match deviation_at(
                        &track,
                        c.t,
                        &cp.pos(),
                        &cfg.platform.crossing_lever_m,
                        cfg.platform.imu_height_m,
                        yr,
                    ) {
                        Ok(d) => {
                            status = "ok".into();
                            dev = Some(d);
                            devs.push(d);
                        }
                        Err(AtError::Outside { .. }) => status = "outside_track".into(),
                        Err(AtError::NaN { row, .. }) => status = format!("nan_track (row {row})"),
                    }
                }
            }
            if dev.is_none() {
                skipped += 1;
            }
            points.push(PointRow {
                run: run.clone(),
                method: method.clone(),
                visit: c.visit,
                point: c.point.clone(),
                t: c.t,
                status,
                dev,
            });
        }
        let (xy, z, yaw) = mqa(&devs);
        let ap = truth.as_ref().map(|tr| ape(&track, tr));
        let nz = match (&truth, &sd) {
            (Some(tr), Some(sd)) => nees(&track, sd, tr),
            _ => None,
        };
        summaries.push(Summary {
            campaign: cfg.name.clone(),
            run: run.clone(),
            method,
            n_points: devs.len(),
            n_skipped: skipped,
            xy,
            z,
            yaw_deg: yaw.map(|y| y.to_degrees()),
            ape_rms: ap.and_then(|a| a.n.gt(&0).then_some(a.rms)),
            ape_max: ap.and_then(|a| a.n.gt(&0).then_some(a.max)),
            nees_xy: nz.map(|v| v.0),
            nees_z: nz.map(|v| v.1),
            nan_rows: track.nan_rows().len(),
        });
        loaded.push((run, summaries.last().unwrap().method.clone(), track));
    }

    let readings = match &truth {
        Some(tr) => Some(readings_check(dir, &cfg, &tf, tr, fuse)?),
        None => None,
    };

    // outputs, assembled aside
    let inputs: Vec<String> = std::iter::once(events_path.display().to_string())
        .chain(tracks.iter().map(|p| p.display().to_string()))
        .collect();
    let prov = provenance("evaluate", inputs);
    summary_table(&summaries).write(&out.path("summary.csv")?, &prov)?;
    let dev_t = Table::new()
        .with(
            "campaign",
            Column::Str(points.iter().map(|_| cfg.name.clone()).collect()),
        )
        .with(
            "run",
            Column::Str(points.iter().map(|p| p.run.clone()).collect()),
        )
        .with(
            "method",
            Column::Str(points.iter().map(|p| p.method.clone()).collect()),
        )
        .with(
            "visit",
            Column::I64(points.iter().map(|p| p.visit as i64).collect()),
        )
        .with(
            "point",
            Column::Str(points.iter().map(|p| p.point.clone()).collect()),
        )
        .with("t", Column::F64(points.iter().map(|p| p.t).collect()))
        .with(
            "dx_m",
            Column::OptF64(points.iter().map(|p| p.dev.map(|d| d.d[0])).collect()),
        )
        .with(
            "dy_m",
            Column::OptF64(points.iter().map(|p| p.dev.map(|d| d.d[1])).collect()),
        )
        .with(
            "dz_m",
            Column::OptF64(points.iter().map(|p| p.dev.map(|d| d.d[2])).collect()),
        )
        .with(
            "dxy_m",
            Column::OptF64(points.iter().map(|p| p.dev.map(|d| d.dxy)).collect()),
        )
        .with(
            "dyaw_deg",
            Column::OptF64(
                points
                    .iter()
                    .map(|p| p.dev.and_then(|d| d.dyaw).map(|y| y.to_degrees()))
                    .collect(),
            ),
        )
        .with(
            "status",
            Column::Str(points.iter().map(|p| p.status.clone()).collect()),
        );
    dev_t.write(&out.path("deviations.csv")?, &prov)?;
    if let Some((rows, inputs)) = readings.as_ref().filter(|(r, _)| !r.is_empty()) {
        let mut inputs = inputs.clone();
        inputs.push(truth_path.display().to_string());
        readings_table(&cfg.name, rows)
            .write(&out.path("readings.csv")?, &provenance("evaluate", inputs))?;
    }

    // TUM files for evo
    if a.tum.is_some() {
        for ((_, _, track), (tum_track, tum_truth)) in loaded.iter().zip(&tum_files) {
            let mut s = String::new();
            let mut s_truth = String::new();
            for i in 0..track.t.len() {
                let q = track.q.as_ref().map(|q| q[i]).unwrap_or_else(no_rotation);
                if track.pos[i].iter().any(|v| !v.is_finite()) {
                    continue;
                }
                if let Some(tr) = &truth {
                    if let Ok((p, qt)) = tr.at(track.t[i]) {
                        writeln!(
                            s_truth,
                            "{}",
                            tum_line(track.t[i], &p, &qt.unwrap_or_else(no_rotation))
                        )
                        .unwrap();
                    } else {
                        continue;
                    }
                }
                writeln!(s, "{}", tum_line(track.t[i], &track.pos[i], &q)).unwrap();
            }
            std::fs::write(tum_track, &s).with_context(|| tum_track.display().to_string())?;
            if let Some(p) = tum_truth {
                std::fs::write(p, &s_truth).with_context(|| p.display().to_string())?;
            }
        }
    }

    // plots; a run far off the others' scale (plain strapdown: kilometres) would flatten every
    // other bar and curve, so it is left out of the plots and named in their titles
    let off = off_scale(&summaries);
    let off_note = if off.is_empty() {
        String::new()
    } else {
        let names: Vec<String> = summaries
            .iter()
            .filter(|s| off.contains(&s.run))
            .map(|s| format!("{} {:.0} m", s.method, s.xy.unwrap_or(f64::NAN)))
            .collect();
        format!(" (off the scale, not drawn: {})", names.join(", "))
    };
    let visits: Vec<String> = crossings.iter().map(|c| c.point.clone()).collect();
    let per_method = |f: &dyn Fn(&Deviation) -> f64| -> Vec<(String, Vec<f64>)> {
        summaries
            .iter()
            .filter(|s| !off.contains(&s.run))
            .map(|s| {
                let v = points
                    .iter()
                    .filter(|p| p.run == s.run)
                    .map(|p| p.dev.map(|d| f(&d)).unwrap_or(f64::NAN))
                    .collect();
                (s.method.clone(), v)
            })
            .collect()
    };
    let bars_xy = Bars {
        title: format!("{}: horizontal deviation per crossing{off_note}", cfg.name),
        y_label: "|dxy| (m)".into(),
        categories: visits.clone(),
        series: per_method(&|d| d.dxy),
        ..Default::default()
    };
    let bars_z = Bars {
        title: format!("{}: height deviation per crossing{off_note}", cfg.name),
        y_label: "dz (m)".into(),
        categories: visits,
        series: per_method(&|d| d.d[2]),
        ..Default::default()
    };
    let mut fp = FloorPlan {
        title: format!("{}: tracks on the floor plan{off_note}", cfg.name),
        corridors: tf
            .floor_plan
            .corridors
            .iter()
            .map(|c| c.polygon.iter().map(|p| (p[0], p[1])).collect())
            .collect(),
        points: tf
            .control_points
            .iter()
            .map(|p| tf.point(&p.id, two_d).unwrap())
            .map(|p| (p.id.clone(), p.x, p.y))
            .collect(),
        sensors: tf
            .uwb_sensors
            .iter()
            .map(|s| (s.id.clone(), s.x, s.y))
            .collect(),
        coils: tf.coils.iter().map(|c| (c.id.clone(), c.x, c.y)).collect(),
        tracks: Vec::new(),
    };
    if let Some(tr) = &truth {
        fp.tracks.push((
            "truth".into(),
            usize::MAX,
            tr.pos.iter().step_by(20).map(|p| (p[0], p[1])).collect(),
        ));
    }
    for (i, (run, method, track)) in loaded.iter().enumerate() {
        if off.contains(run) {
            continue;
        }
        fp.tracks.push((
            method.clone(),
            i,
            track
                .pos
                .iter()
                .step_by(10)
                .filter(|p| p[0].is_finite() && p[1].is_finite())
                .map(|p| (p[0], p[1]))
                .collect(),
        ));
    }
    let mut figures: Vec<(&str, SaveFn)> = vec![
        (
            "floorplan",
            Box::new(move |p: &Path| nlos_plot::save(p, (1500, 620), &fp)),
        ),
        (
            "points_xy",
            Box::new(move |p: &Path| nlos_plot::save(p, (1300, 500), &bars_xy)),
        ),
        (
            "points_z",
            Box::new(move |p: &Path| nlos_plot::save(p, (1300, 500), &bars_z)),
        ),
    ];
    if let Some(tr) = &truth {
        let series: Vec<(String, Vec<f64>, Vec<f64>)> = loaded
            .iter()
            .filter(|(run, _, _)| !off.contains(run))
            .map(|(_, m, track)| {
                let e: Vec<f64> = track
                    .t
                    .iter()
                    .zip(&track.pos)
                    .map(|(t, p)| {
                        tr.at(*t)
                            .map(|(pt, _)| (p - pt).xy().norm())
                            .unwrap_or(f64::NAN)
                    })
                    .collect();
                (m.clone(), track.t.clone(), e)
            })
            .collect();
        let ts = TimeSeries {
            title: format!("{}: horizontal error against the truth{off_note}", cfg.name),
            x_label: "t (s, reference clock)".into(),
            y_label: "|error xy| (m)".into(),
            series,
            y_from_zero: true,
            colors: Vec::new(),
        };
        figures.push((
            "error_time",
            Box::new(move |p: &Path| nlos_plot::save(p, (1300, 450), &ts)),
        ));
    }
    if let Some((rows, _)) = readings.as_ref().filter(|(r, _)| !r.is_empty()) {
        // mean z² per component with its band, and the expectation
        let bars = Bars {
            title: format!(
                "{}: readings against the truth, mean z² within {READINGS_CUT}σ",
                cfg.name
            ),
            y_label: "mean z² (residual / σ of fuse)²".into(),
            categories: rows
                .iter()
                .map(|r| format!("{} {}", r.stream, r.component))
                .collect(),
            series: vec![(
                "mean z²".into(),
                rows.iter().map(|r| r.stats.mean_z2).collect(),
            )],
            bands: rows.iter().map(|r| r.stats.band).collect(),
            reference: Some(("expected".into(), rows[0].stats.expected)),
        };
        figures.push((
            "readings",
            Box::new(move |p: &Path| nlos_plot::save(p, (1300, 450), &bars)),
        ));
    }
    let mut plot_names = Vec::new();
    for (name, f) in &figures {
        for ext in &a.plots {
            if ext != "png" && ext != "svg" {
                bail!("--plots {ext}: expected png and/or svg");
            }
            f(&out.path(&format!("{name}.{ext}"))?)?;
        }
        plot_names.push(*name);
    }

    // report
    let mut r = String::new();
    writeln!(r, "# Evaluation of campaign `{}`\n", cfg.name).unwrap();
    writeln!(
        r,
        "Route {}{}, {} control-point crossings from `{}`; {} track(s){}.\n",
        cfg.route,
        if cfg.reverse { " (return)" } else { "" },
        crossings.len(),
        events_path.display(),
        loaded.len(),
        if truth.is_some() {
            "; truth available"
        } else {
            "; no truth"
        }
    )
    .unwrap();
    writeln!(
        r,
        "## Mean square deviation at the control points (eq. 7.2)\n"
    )
    .unwrap();
    writeln!(r, "| run | method | points | MQA xy (m) | MQA z (m) | MQA yaw (°) | skipped | APE RMS (m) | APE max (m) |").unwrap();
    writeln!(r, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |").unwrap();
    for s in &summaries {
        writeln!(
            r,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.run,
            s.method,
            s.n_points,
            fmt_opt(s.xy, 3),
            fmt_opt(s.z, 3),
            fmt_opt(s.yaw_deg, 2),
            s.n_skipped,
            fmt_opt(s.ape_rms, 3),
            fmt_opt(s.ape_max, 3)
        )
        .unwrap();
    }
    if let Some((rows, _)) = readings.as_ref().filter(|(r, _)| !r.is_empty()) {
        writeln!(r, "\n## Readings against the truth\n").unwrap();
        writeln!(
            r,
            "Residual of each reading at the true state over the σ `fuse` gives it{}; mean z² of \
             those within {READINGS_CUT}σ against its 95 % band, the rest counted as gross. This \
             is the readings' share of any filter's NIS on them: where they dominate Q_vv, a \
             consistent filter's NIS follows these figures. MILPS: far \
             cycles (|b| < 10 mGs) against the truth's field at the flip, near ones against the \
             slot model at the true state (they carry the field's curvature over the slot).\n",
            a.fuse_config
                .as_ref()
                .map(|p| format!(" (`{}`)", p.display()))
                .unwrap_or_default()
        )
        .unwrap();
        writeln!(
            r,
            "| stream | component | n | mean z² | band | inside | beyond {READINGS_CUT}σ |"
        )
        .unwrap();
        writeln!(r, "| --- | --- | --- | --- | --- | --- | --- |").unwrap();
        for row in rows {
            let st = &row.stats;
            writeln!(
                r,
                "| {} | {} | {} | {:.3} | {:.3}–{:.3} | {} | {} |",
                row.stream,
                row.component,
                st.n,
                st.mean_z2,
                st.band.0,
                st.band.1,
                if st.inside() { "yes" } else { "**no**" },
                st.n_beyond
            )
            .unwrap();
        }
    }
    let problems: Vec<&PointRow> = points.iter().filter(|p| p.status != "ok").collect();
    if !problems.is_empty() || summaries.iter().any(|s| s.nan_rows > 0) {
        writeln!(r, "\n## Not counted\n").unwrap();
        for s in summaries.iter().filter(|s| s.nan_rows > 0) {
            writeln!(r, "- `{}`: {} rows hold NaN", s.run, s.nan_rows).unwrap();
        }
        for p in &problems {
            writeln!(
                r,
                "- `{}`: visit {} (`{}` at t = {:.3} s): {}",
                p.run, p.visit, p.point, p.t, p.status
            )
            .unwrap();
        }
    }
    writeln!(r, "\n## Per crossing (|dxy| / dz in m)\n").unwrap();
    write!(r, "| visit | point | t (s) |").unwrap();
    for s in &summaries {
        write!(r, " {} |", s.method).unwrap();
    }
    writeln!(
        r,
        "\n| --- | --- | --- |{}",
        " --- |".repeat(summaries.len())
    )
    .unwrap();
    for c in &crossings {
        write!(r, "| {} | {} | {:.3} |", c.visit, c.point, c.t).unwrap();
        for s in &summaries {
            let p = points
                .iter()
                .find(|p| p.run == s.run && p.visit == c.visit)
                .unwrap();
            match p.dev {
                Some(d) => write!(r, " {:.3} / {:+.3} |", d.dxy, d.d[2]).unwrap(),
                None => write!(r, " {} |", p.status).unwrap(),
            }
        }
        writeln!(r).unwrap();
    }
    if a.plots.iter().any(|e| e == "png") {
        writeln!(r, "\n## Plots\n").unwrap();
        if !off.is_empty() {
            writeln!(
                r,
                "Left out of the plots{off_note}: an xy MQA above 20 times the median of the runs.\n"
            )
            .unwrap();
        }
        for n in &plot_names {
            writeln!(r, "![{n}]({n}.png)\n").unwrap();
        }
    }
    std::fs::write(out.path("report.md")?, r).context("report.md")?;
    Ok((summaries, outs))
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("evaluate");
    if a.campaigns.len() > 1 && (!a.track.is_empty() || a.out.is_some()) {
        bail!("--track and --out need exactly one campaign (with several, each uses its fuse/*.parquet and eval/)");
    }
    if !a.method.is_empty() && a.method.len() != a.track.len() {
        bail!(
            "--method given {} times for {} --track",
            a.method.len(),
            a.track.len()
        );
    }
    if let Some(s) = &a.summary {
        nlos_io::table::Format::of(s)?;
    }
    if let Some(f) = a
        .plots
        .iter()
        .find(|f| !["png", "svg"].contains(&f.as_str()))
    {
        bail!("--plots {f}: expected png, svg or both (png,svg)");
    }
    let mut outs = Outputs::new("evaluate");
    for d in &a.campaigns {
        nlos_tools::campaign_inputs(&mut outs, d, &["raw", "synced", "truth", "fuse", "milps"])?;
    }
    let summary_tmp = a.summary.as_ref().map(|p| outs.file(p)).transpose()?;
    // the σ of the readings check, read once for every campaign
    let fuse: FuseConfig = match &a.fuse_config {
        Some(p) => {
            let f: FuseConfig = nlos_io::config::load_toml(p)?;
            f.validate()
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            f
        }
        None => FuseConfig::default(),
    };
    let pb = progress(a.campaigns.len() as u64, "evaluate", a.quiet);
    let results: Vec<anyhow::Result<(Vec<Summary>, Outputs)>> = a
        .campaigns
        .par_iter()
        .map(|d| {
            let r = evaluate_campaign(d, &a, &fuse).with_context(|| d.display().to_string());
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    let mut all = Vec::new();
    for r in results {
        let (summaries, staged) = r?;
        all.extend(summaries);
        outs.merge(staged);
    }
    for s in &all {
        eprintln!(
            "evaluate: {} {} ({}): {} points, MQA xy {} m, z {} m, yaw {} deg, {} skipped",
            s.campaign,
            s.run,
            s.method,
            s.n_points,
            fmt_opt(s.xy, 3),
            fmt_opt(s.z, 3),
            fmt_opt(s.yaw_deg, 2),
            s.n_skipped
        );
    }
    if let Some(path) = &summary_tmp {
        let inputs = a
            .campaigns
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        summary_table(&all).write(path, &provenance("evaluate", inputs))?;
    }
    outs.commit()?;
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("evaluate", run)
}
