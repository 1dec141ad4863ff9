//! A run's name and its outputs, declared before anything is read.

use nlos_core::fusion::{FilterKind, FuseConfig};
use nlos_io::outputs::Outputs;
use std::path::{Path, PathBuf};

use super::method::{Method, Obs};
use super::plots::sibling;
use super::Request;

/// The run's name: the method, `milps-free` for the orientation-free MILPS, `+baro`, and the
/// filter where it is not the IKF (`milps+baro/ukf`).
pub fn run_name(method: &Method, cfg: &FuseConfig, baro: bool) -> String {
    let filter = method.is_filter();
    let mut name = method.name.clone();
    if filter && cfg.obs.milps_orientation_free && method.fuses(Obs::Milps) {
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
pub struct Plan {
    /// the run's name ([`run_name`])
    pub run_name: String,
    /// the outputs, staged
    pub outs: Outputs,
    /// the track
    pub out: PathBuf,
    /// where the track is written
    pub out_tmp: PathBuf,
    /// the smoothed track (final, staged)
    pub smooth: Option<(PathBuf, PathBuf)>,
    /// the diagnostics (final, staged)
    pub diag: Option<(PathBuf, PathBuf)>,
    /// the signals table (staged)
    pub signals: Option<PathBuf>,
    /// the three signal plots (staged)
    pub plots: Option<[PathBuf; 3]>,
}

/// Declare every output of the run.
pub fn plan_outputs(
    a: &Request,
    campaign_file: &Path,
    imu_path: &Path,
    run_name: &str,
) -> anyhow::Result<Plan> {
    let dir = a.campaign.as_path();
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
    let diag = match a.method.is_filter() {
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
        run_name: run_name.to_string(),
        outs,
        out,
        out_tmp,
        smooth,
        diag,
        signals,
        plots,
    })
}
