//! `baseline-lsq`: the platform's heading from four UWB tags by a constrained Gauss–Markov
//! adjustment per epoch (seed 4.3, 7.4; lib/core/src/baseline.rs).

use anyhow::{bail, Context};
use clap::Parser;
use nalgebra::{Vector3, Vector4};
use nlos_core::baseline::{
    adjust, single_point, Constraints, Kind, Obs, Options, Sensor, Solution, Status,
};
use nlos_core::eval::Track;
use nlos_core::rotation::rot_matrix;
use nlos_io::config::load_campaign;
use nlos_io::outputs::Outputs;
use nlos_io::{Column, Table};
use nlos_tools::uwb::{read_campaign_uwb, tag_levers, Reading};
use nlos_tools::{main_with, progress, provenance};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const EXAMPLE: &str = "\
Example:
  baseline-lsq out/t3
      one adjustment per UWB epoch of out/t3/synced/uwb.csv: the 12 corner coordinates of the
      four tags (campaign.toml [platform] tags, cyclic order, P2 − P1 along the body x-axis)
      under the rectangle constraints, approximate values from each tag's own AoA rays; writes
      out/t3/baselines/baselines.parquet (t, rx, ry, rz, c_xx … c_zz, sigma0_sq, accepted,
      status, …) with the direction r (4.43), Σ_rr (4.44)–(4.46) and the χ² test (α = 1 %).
  baseline-lsq out/t3 --track out/t3/fuse/dr.parquet --2d --constraints sides
      approximate values and the tags' slot-to-epoch motion from a track; tag heights held
      (seed 7.4.2); the known side lengths as extra constraints.";

/// Heading observations from a rectangle of four UWB tags (constrained least squares).
#[derive(Parser, Debug)]
#[command(name = "baseline-lsq", version, after_help = EXAMPLE)]
struct Args {
    /// campaign folder (reads synced/uwb.csv and campaign.toml)
    campaign: PathBuf,
    /// the UWB readings on the reference clock (default <campaign>/synced/uwb.csv)
    #[arg(long)]
    uwb: Option<PathBuf>,
    /// approximate values (and the motion between the tags' slots) from this track
    /// (t, x, y, z, q0..q3; e.g. fuse's dead reckoning)
    #[arg(long)]
    track: Option<PathBuf>,
    /// output table (default <campaign>/baselines/baselines.parquet)
    #[arg(long)]
    out: Option<PathBuf>,
    /// hold the tag heights at their approximate values (the seed's 2D run, 7.4.2)
    #[arg(long = "2d")]
    two_d: bool,
    /// constraint set: angles (right angles, 4.37) or sides (also the two known side lengths)
    #[arg(long, default_value = "angles")]
    constraints: String,
    /// significance level of the global χ² test
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    alpha: f64,
    /// σ of AoA azimuth and elevation, degrees (default: the campaign's uwb.sigma_aoa_deg)
    #[arg(long, allow_negative_numbers = true)]
    sigma_aoa_deg: Option<f64>,
    /// σ of TDoA, m (default: the campaign's uwb.sigma_tdoa_m)
    #[arg(long, allow_negative_numbers = true)]
    sigma_tdoa_m: Option<f64>,
    /// slots per epoch (default: the campaign's uwb.slots_per_update)
    #[arg(long, allow_negative_numbers = true)]
    epoch_slots: Option<i64>,
    /// Gauss–Newton iteration cap
    #[arg(long, default_value_t = 50)]
    max_iter: usize,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
}

fn read_track(path: &Path) -> anyhow::Result<Track> {
    let t = Table::read(path)?;
    let time = t.f64s("t")?;
    nlos_tools::check_increasing(path, &time)?;
    if time.is_empty() {
        bail!("{}: the track has no rows", path.display());
    }
    let c: Vec<Vec<f64>> = ["x", "y", "z", "q0", "q1", "q2", "q3"]
        .iter()
        .map(|c| t.f64s(c))
        .collect::<Result<_, _>>()?;
    Ok(Track {
        pos: (0..time.len())
            .map(|i| Vector3::new(c[0][i], c[1][i], c[2][i]))
            .collect(),
        q: Some(
            (0..time.len())
                .map(|i| Vector4::new(c[3][i], c[4][i], c[5][i], c[6][i]))
                .collect(),
        ),
        t: time,
    })
}

struct Epoch {
    t: f64,
    sol: Option<Solution>,
    status: Status,
}

fn s(e: &Epoch) -> &Solution {
    e.sol.as_ref().expect("an adjusted epoch")
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("baseline-lsq");
    let constraints_kind = match a.constraints.as_str() {
        "angles" | "sides" => a.constraints.clone(),
        c => bail!("--constraints {c}: expected angles or sides"),
    };
    if !(a.alpha > 0.0 && a.alpha < 1.0) {
        bail!("--alpha {}: must lie in (0, 1)", a.alpha);
    }
    if a.max_iter == 0 {
        bail!("--max-iter 0: the adjustment needs at least one iteration");
    }
    for (flag, v) in [
        ("--sigma-aoa-deg", a.sigma_aoa_deg),
        ("--sigma-tdoa-m", a.sigma_tdoa_m),
    ] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
            bail!("{flag} {}: must be a positive number", nlos_tools::num(v));
        }
    }
    let dir = &a.campaign;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| dir.join("baselines/baselines.parquet"));
    let uwb_path = a.uwb.clone().unwrap_or_else(|| dir.join("synced/uwb.csv"));
    let mut outs = Outputs::new("baseline-lsq");
    nlos_tools::campaign_inputs(&mut outs, dir, &["raw", "synced", "truth", "fuse", "milps"])?;
    outs.input(&uwb_path)?;
    if let Some(p) = &a.track {
        outs.input(p)?;
    }
    let out_tmp = outs.file(&out)?;
    let camp = load_campaign(&dir.join("campaign.toml"))
        .with_context(|| format!("campaign {}", dir.display()))?;
    let cfg = &camp.config;
    let tf = &camp.testfield;
    if cfg.platform.tags.len() != 4 {
        bail!(
            "{}: [platform] has {} tag(s); a baseline rectangle needs four (cyclic order P1..P4)",
            dir.join("campaign.toml").display(),
            cfg.platform.tags.len()
        );
    }
    let levers = tag_levers(cfg);
    let sensors: Vec<Sensor> = tf.uwb_sensors.iter().map(Sensor::from).collect();
    let sa = a
        .sigma_aoa_deg
        .unwrap_or(cfg.uwb.sigma_aoa_deg)
        .to_radians();
    let st = a.sigma_tdoa_m.unwrap_or(cfg.uwb.sigma_tdoa_m);
    if !(sa > 0.0 && st > 0.0) {
        bail!("--sigma-aoa-deg and --sigma-tdoa-m must be positive");
    }
    let spu = a.epoch_slots.unwrap_or(cfg.uwb.slots_per_update as i64);
    if spu < 4 {
        bail!("--epoch-slots {spu}: an epoch must hold the four tags' slots");
    }
    let readings = read_campaign_uwb(&uwb_path, cfg, tf)?;
    if readings.is_empty() {
        bail!("{}: no UWB readings", uwb_path.display());
    }
    let track = a.track.as_ref().map(|p| read_track(p)).transpose()?;
    // epochs: `spu` consecutive slots, anchored so that tag j's slot is base + j
    let anchor = readings
        .iter()
        .map(|r| r.slot - r.tag as i64)
        .min()
        .unwrap();
    let mut groups: BTreeMap<i64, Vec<&Reading>> = BTreeMap::new();
    for r in &readings {
        groups
            .entry((r.slot - anchor).div_euclid(spu))
            .or_default()
            .push(r);
    }
    let (long, short) = (
        (levers[1] - levers[0]).norm(),
        (levers[2] - levers[1]).norm(),
    );
    let opt = Options {
        constraints: if constraints_kind == "sides" {
            Constraints::RightAnglesAndSides { long, short }
        } else {
            Constraints::RightAngles
        },
        two_d: a.two_d,
        max_iter: a.max_iter,
        alpha: a.alpha,
        ..Options::default()
    };
    let tag_height = |j: usize| cfg.platform.imu_height_m + levers[j][2];
    let groups: Vec<(i64, Vec<&Reading>)> = groups.into_iter().collect();
    let pb = progress(groups.len() as u64, "baselines", a.quiet);
    let epochs: Vec<Epoch> = groups
        .par_iter()
        .map(|(_, rs)| {
            pb.inc(1);
            // the epoch time: the mean of the tags' slot times
            let mut times: Vec<(usize, f64)> = Vec::new();
            for r in rs {
                if !times.iter().any(|(j, _)| *j == r.tag) {
                    times.push((r.tag, r.t));
                }
            }
            let t = times.iter().map(|x| x.1).sum::<f64>() / times.len() as f64;
            let pose = |at: f64| {
                track.as_ref().and_then(|tr| {
                    tr.at(at)
                        .ok()
                        .and_then(|(p, q)| q.map(|q| (p, rot_matrix(&(q / q.norm())))))
                })
            };
            let corner_at = |j: usize, at: f64| pose(at).map(|(p, r)| p + r * levers[j]);
            let mut obs = Vec::new();
            for r in rs {
                let shift = match (corner_at(r.tag, r.t), corner_at(r.tag, t)) {
                    (Some(a), Some(b)) => a - b,
                    _ => Vector3::zeros(),
                };
                let o = |kind, value, sigma| Obs {
                    tag: r.tag,
                    kind,
                    value,
                    sigma,
                    shift,
                };
                obs.push(o(Kind::Azimuth(r.sensor), r.az, sa));
                obs.push(o(Kind::Elevation(r.sensor), r.el, sa));
                if let Some((rf, v)) = r.tdoa {
                    obs.push(o(Kind::Tdoa(r.sensor, rf), v, st));
                }
            }
            // approximate values: the track, else each tag's own AoA rays
            let x0: Option<[Vector3<f64>; 4]> = if track.is_some() {
                let c: Vec<Option<Vector3<f64>>> = (0..4).map(|j| corner_at(j, t)).collect();
                c.iter()
                    .all(|c| c.is_some())
                    .then(|| [0, 1, 2, 3].map(|j| c[j].unwrap()))
            } else {
                let c: Vec<Option<Vector3<f64>>> = (0..4)
                    .map(|j| {
                        single_point(&obs, j, &sensors).map(|mut p| {
                            if a.two_d {
                                p[2] = tag_height(j);
                            }
                            p
                        })
                    })
                    .collect();
                c.iter()
                    .all(|c| c.is_some())
                    .then(|| [0, 1, 2, 3].map(|j| c[j].unwrap()))
            };
            match x0 {
                None => Epoch {
                    t,
                    sol: None,
                    status: if (0..4).any(|j| !rs.iter().any(|r| r.tag == j)) {
                        Status::MissingTag
                    } else {
                        Status::TooFew
                    },
                },
                Some(x0) => {
                    let sol = adjust(&obs, &sensors, &x0, &opt);
                    Epoch {
                        t,
                        status: sol.status,
                        sol: Some(sol),
                    }
                }
            }
        })
        .collect();
    pb.finish_and_clear();

    // output: r and Σ_rr only where the adjustment ran; NaN (and accepted = false) otherwise
    let valid = |e: &Epoch| matches!(e.status, Status::Ok | Status::Rejected);
    let f = |g: &dyn Fn(&Epoch) -> f64| -> Column {
        Column::F64(
            epochs
                .iter()
                .map(|e| if valid(e) { g(e) } else { f64::NAN })
                .collect(),
        )
    };
    let mut tab = Table::new().with("t", Column::F64(epochs.iter().map(|e| e.t).collect()));
    tab.push("rx", f(&|e| s(e).r[0]));
    tab.push("ry", f(&|e| s(e).r[1]));
    tab.push("rz", f(&|e| s(e).r[2]));
    for (n, (i, j)) in [
        ("c_xx", (0, 0)),
        ("c_xy", (0, 1)),
        ("c_xz", (0, 2)),
        ("c_yy", (1, 1)),
        ("c_yz", (1, 2)),
        ("c_zz", (2, 2)),
    ] {
        tab.push(n, f(&|e| s(e).sigma_rr[(i, j)]));
    }
    tab.push("sigma0_sq", f(&|e| s(e).sigma0_sq));
    tab.push(
        "accepted",
        Column::Bool(epochs.iter().map(|e| e.status == Status::Ok).collect()),
    );
    tab.push(
        "status",
        Column::Str(epochs.iter().map(|e| e.status.name().to_string()).collect()),
    );
    tab.push("yaw", f(&|e| s(e).r[1].atan2(s(e).r[0])));
    tab.push("omega", f(&|e| s(e).omega));
    tab.push(
        "dof",
        Column::I64(
            epochs
                .iter()
                .map(|e| e.sol.as_ref().map_or(0, |s| s.dof as i64))
                .collect(),
        ),
    );
    tab.push(
        "n_obs",
        Column::I64(
            epochs
                .iter()
                .map(|e| e.sol.as_ref().map_or(0, |s| s.n_obs as i64))
                .collect(),
        ),
    );
    tab.push(
        "iterations",
        Column::I64(
            epochs
                .iter()
                .map(|e| e.sol.as_ref().map_or(0, |s| s.iterations as i64))
                .collect(),
        ),
    );
    if !epochs.iter().any(|e| e.status == Status::Ok) {
        let count = |st: Status| epochs.iter().filter(|e| e.status == st).count();
        bail!(
            "{}: none of the {} epochs gives an accepted baseline ({} rejected by χ², {} missing a tag, {} too few readings, {} singular, {} not converged)",
            uwb_path.display(),
            epochs.len(),
            count(Status::Rejected),
            count(Status::MissingTag),
            count(Status::TooFew),
            count(Status::Singular),
            count(Status::NotConverged)
        );
    }
    let mut inputs = vec![uwb_path.display().to_string()];
    if let Some(p) = &a.track {
        inputs.push(p.display().to_string());
    }
    let prov = provenance("baseline-lsq", inputs)
        .with("nlos.constraints", &constraints_kind)
        .with("nlos.two_d", &a.two_d.to_string())
        .with("nlos.alpha", &a.alpha.to_string());
    tab.write(&out_tmp, &prov)?;
    outs.commit()?;
    if !a.quiet {
        let count = |st: Status| epochs.iter().filter(|e| e.status == st).count();
        let adjusted = count(Status::Ok) + count(Status::Rejected);
        eprintln!(
            "baseline-lsq: {} epochs: {} accepted, {} rejected by χ² (α = {}; {:.1} % of the adjusted), {} missing a tag, {} too few readings, {} singular, {} not converged; wrote {}",
            epochs.len(),
            count(Status::Ok),
            count(Status::Rejected),
            a.alpha,
            100.0 * count(Status::Rejected) as f64 / adjusted.max(1) as f64,
            count(Status::MissingTag),
            count(Status::TooFew),
            count(Status::Singular),
            count(Status::NotConverged),
            out.display()
        );
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("baseline-lsq", run)
}
