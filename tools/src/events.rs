//! A campaign's products as the filter's observation events (`fuse`): UWB slots from
//! `synced/uwb.csv`, MILPS cycles from `milps/cycles.parquet` (κ from `milps/kappa.csv`), accepted
//! baselines from `baselines/baselines.parquet`.

use crate::cycles::Slot;
use anyhow::bail;
use nalgebra::Vector3;
use nlos_core::campaign::Milps;
use nlos_core::fusion::{CoilGeom, Event, FuseConfig, Geometry, UwbReading};
use nlos_io::config::Campaign;
use nlos_io::{Column, Table};
use std::path::Path;

/// Events read from files, with what was read.
#[derive(Debug, Default)]
pub struct Loaded {
    /// the events, in time order within each source
    pub events: Vec<Event>,
    /// one phrase per source (`"1234 UWB slots"`)
    pub sources: Vec<String>,
    /// the files read
    pub inputs: Vec<String>,
}

impl Loaded {
    fn add(&mut self, events: Vec<Event>, what: &str, path: &Path) {
        self.sources.push(format!("{} {what}", events.len()));
        self.events.extend(events);
        self.inputs.push(path.display().to_string());
    }
}

/// The test field's sensors, the tags' lever arms and the coils with their nominal κ.
pub fn geometry(campaign: &Campaign) -> Geometry {
    let tf = &campaign.testfield;
    Geometry {
        sensors: tf.uwb_sensors.iter().map(Into::into).collect(),
        levers: crate::uwb::tag_levers(&campaign.config),
        coils: tf
            .coils
            .iter()
            .map(|c| CoilGeom {
                pos: c.pos(),
                kappa: c.kappa(),
            })
            .collect(),
    }
}

/// One event per UWB slot and tag.
pub fn uwb(path: &Path, campaign: &Campaign, into: &mut Loaded) -> anyhow::Result<()> {
    let rs = crate::uwb::read_campaign_uwb(path, &campaign.config, &campaign.testfield)?;
    let mut events = Vec::new();
    let mut i = 0;
    while i < rs.len() {
        let (slot, tag, t0) = (rs[i].slot, rs[i].tag, rs[i].t);
        let mut readings = Vec::new();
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
    into.add(events, "UWB slots", path);
    Ok(())
}

/// κ per coil from the reference IMU (`kappa.csv` beside the cycles) where milps-extract
/// estimated it.
fn kappa(
    cycles: &Path,
    campaign: &Campaign,
    geo: &mut Geometry,
    into: &mut Loaded,
) -> anyhow::Result<()> {
    let kpath = cycles.with_file_name("kappa.csv");
    if !kpath.exists() {
        return Ok(());
    }
    let kt = Table::read(&kpath)?;
    let (ids, kap) = (kt.strs("coil")?, kt.f64s("kappa_mgs_m3")?);
    for (id, k) in ids.iter().zip(kap) {
        if let Some(j) = campaign.testfield.coils.iter().position(|c| &c.id == id) {
            geo.coils[j].kappa = k;
        }
    }
    into.inputs.push(kpath.display().to_string());
    Ok(())
}

/// The slot model of every cycle (`obs.milps_slot_model`): the extraction's weights per cluster
/// size, each sum taken in `nodes` Gauss points per part (`obs.milps_slot_nodes`). The sizes
/// come from the cycles' n_pos and n_neg; where a table lacks them, from the half period less
/// milps-extract's default guard of 0.02 s at each end (said on stderr).
fn slot_models(ct: &Table, path: &Path, dt: f64, m: &Milps, nodes: usize) -> Vec<Slot> {
    crate::cycles::slot_weights_per_row(ct, dt, m, nodes).unwrap_or_else(|| {
        let n = ((m.half_period_s - 0.04) / dt).round().max(1.0) as usize;
        eprintln!(
            "fuse: {}: no n_pos/n_neg columns; the slot model takes {n} samples per half",
            path.display()
        );
        crate::cycles::slot_weights_for(ct, vec![(n, n); ct.nrows()], dt, m, nodes)
    })
}

/// One event per MILPS cycle; `dt` is the IMU's sample step (for the slot model).
pub fn milps(
    path: &Path,
    cfg: &FuseConfig,
    campaign: &Campaign,
    dt: f64,
    geo: &mut Geometry,
    into: &mut Loaded,
) -> anyhow::Result<()> {
    kappa(path, campaign, geo, into)?;
    let tf = &campaign.testfield;
    let ct = Table::read(path)?;
    let (t, coil) = (ct.f64s("t")?, ct.strs("coil")?);
    let b = [ct.f64s("bx")?, ct.f64s("by")?, ct.f64s("bz")?];
    let vb = [ct.f64s("var_bx")?, ct.f64s("var_by")?, ct.f64s("var_bz")?];
    let slots = cfg.obs.milps_slot_model.then(|| {
        slot_models(
            &ct,
            path,
            dt,
            &campaign.config.milps,
            cfg.obs.milps_slot_nodes,
        )
    });
    let mut events = Vec::with_capacity(t.len());
    for i in 0..t.len() {
        let Some(c) = tf.coils.iter().position(|c| c.id == coil[i]) else {
            bail!(
                "{}: row {}, column `coil`: unknown coil `{}`",
                path.display(),
                i + 1,
                crate::clip(&coil[i], 24)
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
    into.add(events, "MILPS cycles", path);
    Ok(())
}

/// One event per accepted baseline.
pub fn baselines(path: &Path, into: &mut Loaded) -> anyhow::Result<()> {
    let bt = Table::read(path)?;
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
    let mut events = Vec::new();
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
    into.add(events, "accepted baselines", path);
    Ok(())
}
