//! `baseline-lsq`: the platform's heading from four UWB tags by a constrained Gauss–Markov
//! adjustment per epoch (seed 4.3, 7.4; nlos_core::baseline).

mod epochs;
mod table;

use anyhow::{bail, Context};
use nalgebra::{Vector3, Vector4};
use nlos_core::baseline::{Constraints, Options};
use nlos_core::eval::Track;
use nlos_core::obs::Sensor;
use nlos_io::config::load_campaign;
use nlos_io::outputs::Outputs;
use nlos_io::Table;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

use crate::uwb::{read_campaign_uwb, tag_levers};
use crate::{progress, provenance};
use epochs::EpochSetup;
use table::StatusCounts;

/// `--constraints`: the rectangle's condition equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ConstraintSet {
    /// right angles (4.37)
    Angles,
    /// right angles and the two known side lengths
    Sides,
}

impl ConstraintSet {
    fn name(self) -> &'static str {
        match self {
            ConstraintSet::Angles => "angles",
            ConstraintSet::Sides => "sides",
        }
    }
}

/// One run, as the command line gives it.
pub struct Request {
    /// the campaign folder
    pub campaign: PathBuf,
    /// the UWB readings (default <campaign>/synced/uwb.csv)
    pub uwb: Option<PathBuf>,
    /// approximate values and the tags' motion from this track
    pub track: Option<PathBuf>,
    /// the output table (default <campaign>/baselines/baselines.parquet)
    pub out: Option<PathBuf>,
    /// hold the tag heights (the seed's 2D run)
    pub two_d: bool,
    /// the constraint set
    pub constraints: ConstraintSet,
    /// significance level of the global χ² test
    pub alpha: f64,
    /// σ of AoA, degrees (default: the campaign's)
    pub sigma_aoa_deg: Option<f64>,
    /// σ of TDoA, m (default: the campaign's)
    pub sigma_tdoa_m: Option<f64>,
    /// slots per epoch (default: the campaign's)
    pub epoch_slots: Option<i64>,
    /// Gauss–Newton iteration cap
    pub max_iter: usize,
    /// no progress bar
    pub quiet: bool,
}

/// The staged outputs and the log line.
pub struct Finished {
    /// commit() moves them into place
    pub outs: Outputs,
    /// the one-line summary
    pub log: String,
}

impl Request {
    /// The settings that mean nothing, refused before anything is read.
    pub fn check(&self) -> anyhow::Result<()> {
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            bail!("--alpha {}: must lie in (0, 1)", self.alpha);
        }
        if self.max_iter == 0 {
            bail!("--max-iter 0: the adjustment needs at least one iteration");
        }
        for (flag, v) in [
            ("--sigma-aoa-deg", self.sigma_aoa_deg),
            ("--sigma-tdoa-m", self.sigma_tdoa_m),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
                bail!("{flag} {}: must be a positive number", crate::num(v));
            }
        }
        Ok(())
    }
}

/// A track with its orientation: t, x, y, z, q0..q3.
fn read_track(path: &Path) -> anyhow::Result<Track> {
    let t = Table::read(path)?;
    let time = t.f64s("t")?;
    crate::check_increasing(path, &time)?;
    if time.is_empty() {
        bail!("{}: the track has no rows", path.display());
    }
    let c: Vec<Vec<f64>> = ["x", "y", "z", "q0", "q1", "q2", "q3"]
        .iter()
        .map(|c| t.f64s(c))
        .collect::<Result<_, _>>()?;
    let n = time.len();
    Ok(Track {
        pos: (0..n)
            .map(|i| Vector3::new(c[0][i], c[1][i], c[2][i]))
            .collect(),
        q: Some(
            (0..n)
                .map(|i| Vector4::new(c[3][i], c[4][i], c[5][i], c[6][i]))
                .collect(),
        ),
        t: time,
    })
}

/// Run one request: read, adjust every epoch, write the staged table (the caller commits it).
pub fn run(req: &Request) -> anyhow::Result<Finished> {
    let dir = &req.campaign;
    let out = req
        .out
        .clone()
        .unwrap_or_else(|| dir.join("baselines/baselines.parquet"));
    let uwb_path = req
        .uwb
        .clone()
        .unwrap_or_else(|| dir.join("synced/uwb.csv"));
    let mut outs = Outputs::new("baseline-lsq");
    crate::campaign_inputs(&mut outs, dir, &["raw", "synced", "truth", "fuse", "milps"])?;
    outs.input(&uwb_path)?;
    if let Some(p) = &req.track {
        outs.input(p)?;
    }
    let out_tmp = outs.file(&out)?;
    let camp = load_campaign(&dir.join("campaign.toml"))
        .with_context(|| format!("campaign {}", dir.display()))?;
    let (cfg, tf) = (&camp.config, &camp.testfield);
    if cfg.platform.tags.len() != 4 {
        bail!(
            "{}: [platform] has {} tag(s); a baseline rectangle needs four (cyclic order P1..P4)",
            dir.join("campaign.toml").display(),
            cfg.platform.tags.len()
        );
    }
    let levers = tag_levers(cfg);
    let sensors: Vec<Sensor> = tf.uwb_sensors.iter().map(Sensor::from).collect();
    let sa = req
        .sigma_aoa_deg
        .unwrap_or(cfg.uwb.sigma_aoa_deg)
        .to_radians();
    let st = req.sigma_tdoa_m.unwrap_or(cfg.uwb.sigma_tdoa_m);
    if !(sa > 0.0 && st > 0.0) {
        bail!("--sigma-aoa-deg and --sigma-tdoa-m must be positive");
    }
    let spu = req.epoch_slots.unwrap_or(cfg.uwb.slots_per_update as i64);
    if spu < 4 {
        bail!("--epoch-slots {spu}: an epoch must hold the four tags' slots");
    }
    let readings = read_campaign_uwb(&uwb_path, cfg, tf)?;
    if readings.is_empty() {
        bail!("{}: no UWB readings", uwb_path.display());
    }
    let track = req.track.as_ref().map(|p| read_track(p)).transpose()?;
    let (long, short) = (
        (levers[1] - levers[0]).norm(),
        (levers[2] - levers[1]).norm(),
    );
    let opt = Options {
        constraints: match req.constraints {
            ConstraintSet::Sides => Constraints::RightAnglesAndSides { long, short },
            ConstraintSet::Angles => Constraints::RightAngles,
        },
        two_d: req.two_d,
        max_iter: req.max_iter,
        alpha: req.alpha,
        ..Options::default()
    };
    let setup = EpochSetup {
        sensors: &sensors,
        levers: &levers,
        sigma_aoa: sa,
        sigma_tdoa: st,
        track: track.as_ref(),
        imu_height: cfg.platform.imu_height_m,
        opt: &opt,
    };
    let groups = epochs::group(&readings, spu);
    let pb = progress(groups.len() as u64, "baselines", req.quiet);
    let epochs: Vec<epochs::Epoch> = groups
        .par_iter()
        .map(|rs| {
            pb.inc(1);
            setup.epoch(rs)
        })
        .collect();
    pb.finish_and_clear();
    let n = StatusCounts::of(&epochs);
    if n.ok == 0 {
        bail!(
            "{}: none of the {} epochs gives an accepted baseline ({} rejected by χ², {} missing a tag, {} too few readings, {} singular, {} not converged)",
            uwb_path.display(),
            epochs.len(),
            n.rejected,
            n.missing_tag,
            n.too_few,
            n.singular,
            n.not_converged
        );
    }
    let mut inputs = vec![uwb_path.display().to_string()];
    inputs.extend(req.track.iter().map(|p| p.display().to_string()));
    let prov = provenance("baseline-lsq", inputs)
        .with("nlos.constraints", req.constraints.name())
        .with("nlos.two_d", &req.two_d.to_string())
        .with("nlos.alpha", &req.alpha.to_string());
    table::baselines_table(&epochs).write(&out_tmp, &prov)?;
    let log = format!(
        "baseline-lsq: {} epochs: {} accepted, {} rejected by χ² (α = {}; {:.1} % of the adjusted), {} missing a tag, {} too few readings, {} singular, {} not converged; wrote {}",
        epochs.len(),
        n.ok,
        n.rejected,
        req.alpha,
        100.0 * n.rejected as f64 / (n.ok + n.rejected).max(1) as f64,
        n.missing_tag,
        n.too_few,
        n.singular,
        n.not_converged,
        out.display()
    );
    Ok(Finished { outs, log })
}
