//! The readings against the truth ([`nlos_core::readings`]): each UWB reading and MILPS cycle as
//! z = its residual at the true state over the σ `fuse` gives it (eval/readings.csv).

use anyhow::bail;
use nalgebra::{Matrix3, Vector3};
use nlos_core::campaign::CampaignConfig;
use nlos_core::track_cursor::{PoseAt, Sampled};

use super::track::FileSource;
use nlos_core::fusion::{milps_field_var, slot_field, CoilGeom, FuseConfig};
use nlos_core::obs::Sensor;
use nlos_core::readings::{uwb_z, z_stats, ZStats};
use nlos_core::rotation::rot_matrix;
use nlos_core::testfield::TestField;
use nlos_io::{Column, Table};
use std::collections::HashMap;
use std::path::Path;

/// One row of eval/readings.csv.
pub struct ReadingRow {
    /// `uwb` or `milps`
    pub stream: &'static str,
    /// the component (azimuth, far_bx, …)
    pub component: &'static str,
    /// the mean z² within the cut and its band
    pub stats: ZStats,
}

/// The rows and the files they were read from.
pub struct Readings {
    /// one row per stream and component
    pub rows: Vec<ReadingRow>,
    /// the files read
    pub inputs: Vec<String>,
}

/// Residuals beyond this many σ are gross readings, counted apart.
pub const READINGS_CUT: f64 = 4.0;

/// What the check compares against.
pub struct Against<'a> {
    /// the campaign configuration
    pub cfg: &'a CampaignConfig,
    /// its test field
    pub tf: &'a TestField,
    /// the true trajectory's file (read at the readings' times, [`truth_at`])
    pub truth: &'a Path,
    /// the σ of the readings
    pub fuse: &'a FuseConfig,
}

/// The truth at `times`, in one pass of a cursor over its file.
fn truth_at(path: &Path, times: Vec<f64>) -> anyhow::Result<Sampled> {
    let mut c = FileSource::cursor(path)?;
    let s = Sampled::read(times, &mut c);
    c.into_source().finish()?;
    Ok(s)
}

fn rows_of(stream: &'static str, parts: Vec<(&'static str, Vec<f64>)>) -> Vec<ReadingRow> {
    parts
        .into_iter()
        .map(|(component, z)| ReadingRow {
            stream,
            component,
            stats: z_stats(z, READINGS_CUT),
        })
        .collect()
}

/// Both streams, where their files exist: UWB readings of synced/uwb.csv at the true tag
/// position; MILPS cycles of milps/cycles.parquet against truth/milps.parquet (see
/// [`milps_readings`]).
pub fn readings_check(dir: &Path, at: &Against) -> anyhow::Result<Readings> {
    let mut out = Readings {
        rows: Vec::new(),
        inputs: Vec::new(),
    };
    let uwb_path = dir.join("synced/uwb.csv");
    if uwb_path.exists() {
        out.rows.extend(uwb_readings(&uwb_path, at)?);
        out.inputs.push(uwb_path.display().to_string());
    }
    let (cyc_path, tm_path) = (
        dir.join("milps/cycles.parquet"),
        dir.join("truth/milps.parquet"),
    );
    if cyc_path.exists() && tm_path.exists() {
        out.rows.extend(milps_readings(&cyc_path, &tm_path, at)?);
        out.inputs.push(cyc_path.display().to_string());
        out.inputs.push(tm_path.display().to_string());
    }
    Ok(out)
}

/// UWB readings at the true tag position: azimuth, elevation (2.1)–(2.2), TDoA (2.3).
fn uwb_readings(path: &Path, at: &Against) -> anyhow::Result<Vec<ReadingRow>> {
    let sensors: Vec<Sensor> = at.tf.uwb_sensors.iter().map(Into::into).collect();
    let levers = crate::uwb::tag_levers(at.cfg);
    let rs = crate::uwb::read_campaign_uwb(path, at.cfg, at.tf)?;
    let sa = at.fuse.obs.sigma_aoa_deg.to_radians();
    let truth = truth_at(at.truth, rs.iter().map(|r| r.t).collect())?;
    let (mut za, mut ze, mut zt) = (Vec::new(), Vec::new(), Vec::new());
    for r in &rs {
        let Ok((p, q)) = truth.pose_at(r.t) else {
            continue;
        };
        let p = p + q.map_or(Matrix3::identity(), |q| rot_matrix(&q)) * levers[r.tag];
        let reading = (r.az, r.el, r.tdoa);
        let (a, e, d) = uwb_z(
            &p,
            &sensors,
            r.sensor,
            reading,
            sa,
            at.fuse.obs.sigma_tdoa_m,
        );
        za.push(a);
        ze.push(e);
        zt.extend(d);
    }
    let all: Vec<f64> = za.iter().chain(&ze).chain(&zt).copied().collect();
    Ok(rows_of(
        "uwb",
        vec![
            ("azimuth", za),
            ("elevation", ze),
            ("tdoa", zt),
            ("all", all),
        ],
    ))
}

/// The truth's cycles of each coil, in time order: (flip time, row).
fn truth_cycles(t: &[f64], coil: &[String]) -> HashMap<String, Vec<(f64, usize)>> {
    let mut by_coil: HashMap<String, Vec<(f64, usize)>> = HashMap::new();
    for i in 0..t.len() {
        by_coil.entry(coil[i].clone()).or_default().push((t[i], i));
    }
    for v in by_coil.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    by_coil
}

/// The truth's row of the same flip (within 1 ms), if there is one.
fn same_flip(list: &[(f64, usize)], t: f64) -> Option<usize> {
    let k = list.partition_point(|e| e.0 < t);
    [k.checked_sub(1), (k < list.len()).then_some(k)]
        .into_iter()
        .flatten()
        .min_by(|&a, &b| (list[a].0 - t).abs().total_cmp(&(list[b].0 - t).abs()))
        .filter(|&j| (list[j].0 - t).abs() < 1e-3)
        .map(|j| list[j].1)
}

/// The slot model at the true state: the extraction's weights over the slot, applied to the
/// coil's field along the true path, in the body frame at the flip (`None` where the truth does
/// not cover the slot).
fn slot_model_at_truth(
    truth: &dyn PoseAt,
    t: f64,
    dt: f64,
    geom: &CoilGeom,
    w: &[(f64, f64)],
) -> Option<Vector3<f64>> {
    let h = 0.5 * dt;
    let (Ok((p0, Some(q))), Ok((pa, _)), Ok((pb, _))) =
        (truth.pose_at(t), truth.pose_at(t - h), truth.pose_at(t + h))
    else {
        return None;
    };
    let v = (pb - pa) / (2.0 * h);
    let room = slot_field(&p0, &v, geom, w);
    Some(rot_matrix(&q).transpose() * room)
}

/// MILPS cycles: the far ones (|b| < 10 mGs) against truth/milps.parquet's field at the flip, the
/// near ones against the slot model (`obs.milps_slot_model`) at the true state — the
/// extraction's weights applied to the coil's field along the slot at the true velocity through
/// the true position at the flip, with the nominal κ — since they also carry the field's
/// curvature over the slot (without the cycles' n_pos/n_neg the near ones are left out; with
/// `milps_slot_model` off, the filter's model is the field at the flip and they are compared
/// with that, as `near_flip_all`).
fn milps_readings(
    cyc_path: &Path,
    tm_path: &Path,
    at: &Against,
) -> anyhow::Result<Vec<ReadingRow>> {
    let ct = Table::read(cyc_path)?;
    let tt = Table::read(tm_path)?;
    let (t, coil) = (ct.f64s("t")?, ct.strs("coil")?);
    let b = [ct.f64s("bx")?, ct.f64s("by")?, ct.f64s("bz")?];
    let vb = [ct.f64s("var_bx")?, ct.f64s("var_by")?, ct.f64s("var_bz")?];
    let bt = [tt.f64s("bx")?, tt.f64s("by")?, tt.f64s("bz")?];
    let by_coil = truth_cycles(&tt.f64s("t")?, &tt.strs("coil")?);
    let dt = 1.0 / at.cfg.imu.rate_hz;
    let weights = crate::cycles::slot_weights_per_row(&ct, dt, &at.cfg.milps, 0);
    let obs = &at.fuse.obs;
    // the truth where the cycles read it: at the flip and half a sample either side
    let h = 0.5 * dt;
    let times = t.iter().flat_map(|&x| [x, x - h, x + h]).collect();
    let truth = truth_at(at.truth, times)?;
    let mut far: [Vec<f64>; 3] = Default::default();
    let mut near = Vec::new();
    for i in 0..t.len() {
        let Some(list) = by_coil.get(&coil[i]) else {
            bail!(
                "{}: row {}, column `coil`: `{}` is not in {}",
                cyc_path.display(),
                i + 1,
                coil[i],
                tm_path.display()
            );
        };
        // the truth is written at the same flips; a cycle without one is not compared
        let Some(j) = same_flip(list, t[i]) else {
            continue;
        };
        let bi = Vector3::new(b[0][i], b[1][i], b[2][i]);
        let btj = Vector3::new(bt[0][j], bt[1][j], bt[2][j]);
        let vi = Vector3::new(vb[0][i], vb[1][i], vb[2][i]);
        let tc = at.tf.coils.iter().find(|c| c.id == coil[i]);
        let at_flip = truth.pose_at(t[i]).ok();
        let d = tc
            .zip(at_flip)
            .map_or(f64::NAN, |(c, (p, _))| (p - c.pos()).norm());
        let var = milps_field_var(obs, &bi, &vi, d);
        let z = |model: &Vector3<f64>| -> [f64; 3] {
            std::array::from_fn(|k| (bi[k] - model[k]) / var[k].sqrt())
        };
        if btj.norm() < 10.0 {
            for (k, zk) in z(&btj).into_iter().enumerate() {
                far[k].push(zk);
            }
        } else if !obs.milps_slot_model {
            // the filter's model is then the field at the flip
            near.extend(z(&btj));
        } else if let (Some(w), Some(c)) = (weights.as_ref().map(|w| &w[i]), tc) {
            let geom = CoilGeom {
                pos: c.pos(),
                kappa: c.kappa(),
            };
            if let Some(model) = slot_model_at_truth(&truth, t[i], dt, &geom, w) {
                near.extend(z(&model));
            }
        }
    }
    let all: Vec<f64> = far.iter().flatten().copied().collect();
    let [fx, fy, fz] = far;
    let near_name = if obs.milps_slot_model {
        "near_slot_all"
    } else {
        "near_flip_all"
    };
    Ok(rows_of(
        "milps",
        vec![
            ("far_bx", fx),
            ("far_by", fy),
            ("far_bz", fz),
            ("far_all", all),
            (near_name, near),
        ],
    ))
}

/// eval/readings.csv.
pub fn readings_table(campaign: &str, rows: &[ReadingRow]) -> Table {
    let f = |g: &dyn Fn(&ZStats) -> f64| Column::F64(rows.iter().map(|r| g(&r.stats)).collect());
    let count = |g: &dyn Fn(&ZStats) -> usize| {
        Column::I64(rows.iter().map(|r| g(&r.stats) as i64).collect())
    };
    Table::new()
        .with(
            "campaign",
            Column::Str(vec![campaign.to_string(); rows.len()]),
        )
        .with(
            "stream",
            Column::Str(rows.iter().map(|r| r.stream.to_string()).collect()),
        )
        .with(
            "component",
            Column::Str(rows.iter().map(|r| r.component.to_string()).collect()),
        )
        .with("n", count(&|s| s.n))
        .with("n_beyond", count(&|s| s.n_beyond))
        .with("mean_z2", f(&|s| s.mean_z2))
        .with("expected", f(&|s| s.expected))
        .with("band_lo", f(&|s| s.band.0))
        .with("band_hi", f(&|s| s.band.1))
        .with(
            "inside",
            Column::Bool(rows.iter().map(|r| r.stats.inside()).collect()),
        )
}
