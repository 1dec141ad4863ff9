//! `evaluate`: the accuracy of tracks at the control-point crossings (MQA, eq. 7.2) and against
//! the truth (APE, NEES), the readings against the truth, tables, a report and plots.

mod clocks;
mod crossings;
mod pass;
mod plot_series;
mod plots;
mod readings;
mod report;
mod summary;
mod track;
mod tum;

pub use summary::{log_line, summary_table, Summary};

use anyhow::{bail, Context};
use nlos_core::campaign::CampaignConfig;
use nlos_core::fusion::FuseConfig;
use nlos_core::testfield::TestField;
use nlos_io::outputs::{OutputDir, Outputs};
use std::path::{Path, PathBuf};

use crate::provenance;
use crossings::{Crossings, PointCheck, PointRow};
use nlos_core::eval::Track;
use nlos_core::track_cursor::{InPlace, TrackCursor};
use readings::{readings_check, readings_table, Against, Readings};
use summary::Scoring;
use track::{FileSource, TrackReader, TruthCursor};
use tum::TumFiles;

/// A plot format of `--plots`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlotFormat {
    /// PNG (linked from report.md)
    Png,
    /// SVG
    Svg,
}

impl PlotFormat {
    /// The file extension.
    pub fn ext(self) -> &'static str {
        match self {
            PlotFormat::Png => "png",
            PlotFormat::Svg => "svg",
        }
    }
}

/// What to evaluate in each campaign and where to write it.
pub struct Request {
    /// track files (one campaign only; empty: `<campaign>/fuse/*.parquet`)
    pub tracks: Vec<PathBuf>,
    /// method names of the tracks, in order (empty: metadata, else file name)
    pub methods: Vec<String>,
    /// output folder (one campaign only; default `<campaign>/eval`)
    pub out: Option<PathBuf>,
    /// reference yaw from this track instead of the truth
    pub yaw_ref: Option<PathBuf>,
    /// folder for TUM files
    pub tum: Option<PathBuf>,
    /// the fuse configuration whose σ the readings are checked against
    pub fuse_config: Option<PathBuf>,
    /// plot formats
    pub plots: Vec<PlotFormat>,
}

/// A track scored, with its run and method names and what its plots draw (the track itself is
/// dropped once scored and exported: a 10-hour track is 0.6 GB).
pub struct LoadedTrack {
    /// file stem
    pub run: String,
    /// method name
    pub method: String,
    /// the track's share of the plots
    pub plot: plot_series::TrackPlot,
}

/// What the report and plots keep of the truth (which is read a row group at a time, by each
/// step that needs it, unless it is short enough to keep).
pub struct TruthInfo {
    /// truth/trajectory.parquet
    pub path: PathBuf,
    /// the floor plan's share: every 20th position (more apart on a long truth)
    pub floor_xy: Vec<(f64, f64)>,
    /// its last time, s
    pub t_last: f64,
    /// the whole truth, when it has at most [`KEPT_TRUTH_ROWS`] rows (each track's pass reads
    /// it here instead of from the file)
    kept: Option<Track>,
}

/// The longest truth kept in memory: 87 minutes at 200 Hz, 64 MiB (a 10-hour truth is read
/// from its file by each pass).
const KEPT_TRUTH_ROWS: usize = 1 << 20;

impl TruthInfo {
    /// One pass over the truth at `path`.
    fn read(path: &Path) -> anyhow::Result<Self> {
        let mut r = TrackReader::open(path)?;
        let step = plot_series::floor_step(r.rows(), 20);
        let mut kept = (r.rows() <= KEPT_TRUTH_ROWS).then(Track::default);
        let (mut floor_xy, mut t_last) = (Vec::new(), f64::NAN);
        while let Some(p) = r.next_piece()? {
            let first = p.row0.next_multiple_of(step) - p.row0;
            floor_xy.extend(
                p.track
                    .pos
                    .iter()
                    .skip(first)
                    .step_by(step)
                    .map(|v| (v[0], v[1])),
            );
            t_last = p.track.t.last().copied().unwrap_or(t_last);
            if let Some(k) = &mut kept {
                k.append(p.track);
            }
        }
        Ok(TruthInfo {
            path: path.to_path_buf(),
            floor_xy,
            t_last,
            kept,
        })
    }

    /// A cursor over the truth, at its start.
    pub fn cursor(&self) -> anyhow::Result<TruthCursor<'_>> {
        Ok(match &self.kept {
            Some(k) => TruthCursor::Kept(InPlace::new(k)),
            None => TruthCursor::File(Box::new(TrackCursor::new(FileSource::open(&self.path)?))),
        })
    }
}

/// Everything evaluated for one campaign, before it is written.
pub struct Evaluated<'a> {
    /// the campaign configuration
    pub cfg: &'a CampaignConfig,
    /// its test field
    pub tf: &'a TestField,
    /// whether the route is evaluated in the plane
    pub two_d: bool,
    /// the camera's crossings
    pub crossings: Crossings,
    /// one row per track
    pub summaries: Vec<Summary>,
    /// one row per track and crossing
    pub points: Vec<PointRow>,
    /// the tracks
    pub tracks: Vec<LoadedTrack>,
    /// the truth, when the campaign has one
    pub truth: Option<TruthInfo>,
    /// the readings check (with a truth, and only when it has rows)
    pub readings: Option<Readings>,
    /// the clocks sync recovered against the truth's (with truth/clocks.csv)
    pub clocks: Option<Vec<clocks::ClockError>>,
}

/// The fuse configuration of the readings check, read once for every campaign.
pub fn fuse_config(path: Option<&Path>) -> anyhow::Result<FuseConfig> {
    let Some(p) = path else {
        return Ok(FuseConfig::default());
    };
    let f: FuseConfig = nlos_io::config::load_toml(p)?;
    f.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    Ok(f)
}

/// The tracks to evaluate: the request's, else the campaign's fuse/*.parquet.
fn track_paths(dir: &Path, req: &Request) -> anyhow::Result<Vec<PathBuf>> {
    if !req.tracks.is_empty() {
        return Ok(req.tracks.clone());
    }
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
    Ok(v)
}

/// The campaign's outputs, declared before anything is read: the eval folder and the TUM files.
fn declare_outputs(
    dir: &Path,
    name: &str,
    req: &Request,
    tracks: &[PathBuf],
) -> anyhow::Result<(Outputs, OutputDir, Vec<TumFiles>)> {
    let mut outs = Outputs::new("evaluate");
    let target = req.out.clone().unwrap_or_else(|| dir.join("eval"));
    let reads = ["raw", "synced", "truth", "fuse", "milps", "baselines"];
    crate::campaign_inputs(&mut outs, dir, &reads)?;
    for p in tracks.iter().chain(&req.yaw_ref).chain(&req.fuse_config) {
        outs.input(p)?;
    }
    let out = outs.dir(&target)?;
    let mut tum_files = Vec::new();
    if let Some(tum) = &req.tum {
        let has_truth = dir.join("truth/trajectory.parquet").exists();
        for path in tracks {
            let run = path.file_stem().unwrap_or_default().to_string_lossy();
            let track = outs.file(&tum.join(format!("{name}_{run}.tum")))?;
            let truth = match has_truth {
                true => Some(outs.file(&tum.join(format!("{name}_{run}.truth.tum")))?),
                false => None,
            };
            tum_files.push(TumFiles { track, truth });
        }
    }
    Ok((outs, out, tum_files))
}

/// Score every track at the crossings, write its TUM files where asked, and keep what its plots
/// need. The yaw is judged against `yaw_ref`, else the truth.
fn score_tracks(
    ev: &mut Evaluated,
    paths: &[PathBuf],
    req: &Request,
    tum_files: &[TumFiles],
) -> anyhow::Result<()> {
    let yaw_path = req
        .yaw_ref
        .clone()
        .or(ev.truth.as_ref().map(|t| t.path.clone()));
    let yaws = match &yaw_path {
        Some(p) => crossings::reference_yaws(p, &ev.crossings.list)?,
        None => vec![None; ev.crossings.list.len()],
    };
    let checks: Vec<PointCheck> = ev
        .crossings
        .list
        .iter()
        .zip(yaws)
        .map(|(c, yaw_ref)| PointCheck {
            point: ev.tf.point(&c.point, ev.two_d).map(|p| p.pos()),
            lever: &ev.cfg.platform.crossing_lever_m,
            imu_height: ev.cfg.platform.imu_height_m,
            yaw_ref,
        })
        .collect();
    let times: Vec<Option<f64>> = ev
        .crossings
        .list
        .iter()
        .zip(&checks)
        .map(|(c, chk)| chk.point.map(|_| c.t))
        .collect();
    let scoring = Scoring {
        campaign: &ev.cfg.name,
        crossings: &ev.crossings.list,
        checks: &checks,
    };
    for (k, path) in paths.iter().enumerate() {
        let scored = pass::score(path, ev.truth.as_ref(), tum_files.get(k), &times)?;
        let run = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let from_meta = scored
            .metadata
            .iter()
            .find(|(k, _)| k == "nlos.method")
            .map(|(_, v)| v.clone());
        let method = req
            .methods
            .get(k)
            .cloned()
            .or(from_meta)
            .unwrap_or_else(|| run.clone());
        let (summary, points) = summary::score_track(&scoring, &scored, &run, &method);
        ev.summaries.push(summary);
        ev.points.extend(points);
        ev.tracks.push(LoadedTrack {
            run,
            method,
            plot: scored.plot,
        });
    }
    Ok(())
}

/// Evaluate one campaign; `fuse` gives the σ the readings are checked against. Returns the
/// summaries and the campaign's outputs, staged (the caller commits them).
pub fn evaluate_campaign(
    dir: &Path,
    req: &Request,
    fuse: &FuseConfig,
) -> anyhow::Result<(Vec<Summary>, Outputs)> {
    let campaign = nlos_io::config::load_campaign(&dir.join("campaign.toml"))?;
    let (cfg, tf) = (&campaign.config, &campaign.testfield);
    let two_d = tf.route(&cfg.route).map(|r| r.two_d).unwrap_or(false);
    let crossings = crossings::read_crossings(dir, |p| tf.point(p, two_d).is_some())?;
    let paths = track_paths(dir, req)?;
    let (outs, out, tum_files) = declare_outputs(dir, &cfg.name, req, &paths)?;
    let truth_path = dir.join("truth/trajectory.parquet");
    let truth = match truth_path.exists() {
        true => Some(TruthInfo::read(&truth_path)?),
        false => None,
    };
    let mut ev = Evaluated {
        cfg,
        tf,
        two_d,
        crossings,
        summaries: Vec::new(),
        points: Vec::new(),
        tracks: Vec::new(),
        truth,
        readings: None,
        clocks: None,
    };
    score_tracks(&mut ev, &paths, req, &tum_files)?;
    if let Some(tr) = &ev.truth {
        let at = Against {
            cfg,
            tf,
            truth: &tr.path,
            fuse,
        };
        ev.readings = Some(readings_check(dir, &at)?).filter(|r| !r.rows.is_empty());
        ev.clocks = clocks::clock_errors(dir, tr.t_last)?;
    }
    write_campaign(&ev, &out, &paths, &truth_path, req)?;
    Ok((ev.summaries, outs))
}

/// The eval folder's tables, plots and report.
fn write_campaign(
    ev: &Evaluated,
    out: &OutputDir,
    paths: &[PathBuf],
    truth_path: &Path,
    req: &Request,
) -> anyhow::Result<()> {
    let inputs: Vec<String> = std::iter::once(ev.crossings.path.display().to_string())
        .chain(paths.iter().map(|p| p.display().to_string()))
        .collect();
    let prov = provenance("evaluate", inputs);
    summary_table(&ev.summaries).write(&out.path("summary.csv")?, &prov)?;
    crossings::deviations_table(&ev.cfg.name, &ev.points)
        .write(&out.path("deviations.csv")?, &prov)?;
    if let Some(r) = &ev.readings {
        let mut inputs = r.inputs.clone();
        inputs.push(truth_path.display().to_string());
        readings_table(&ev.cfg.name, &r.rows)
            .write(&out.path("readings.csv")?, &provenance("evaluate", inputs))?;
    }
    if let Some(c) = &ev.clocks {
        let inputs = vec![truth_path.display().to_string()];
        clocks::clocks_table(&ev.cfg.name, c)
            .write(&out.path("clocks.csv")?, &provenance("evaluate", inputs))?;
    }
    let off = plots::off_scale(ev);
    let figures = plots::figures(ev, &off);
    for fig in &figures {
        for fmt in &req.plots {
            (fig.save)(&out.path(&format!("{}.{}", fig.name, fmt.ext()))?)?;
        }
    }
    let png: Vec<&'static str> = match req.plots.contains(&PlotFormat::Png) {
        true => figures.iter().map(|f| f.name).collect(),
        false => Vec::new(),
    };
    let ctx = report::ReportContext {
        off: &off,
        png: &png,
        fuse_config: req.fuse_config.as_deref(),
    };
    std::fs::write(out.path("report.md")?, report::report(ev, &ctx)).context("report.md")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlos_io::{Column, Table};

    #[test]
    fn a_kept_truth_answers_every_time_as_the_truth_read_from_its_file() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("trajectory.parquet");
        let n = 600_000; // three row groups
        let col = |f: &dyn Fn(f64) -> f64| Column::F64((0..n).map(|i| f(i as f64)).collect());
        let mut t = Table::new().with("t", col(&|i| i * 0.005));
        t.push("x", col(&|i| (i * 1e-4).sin()));
        t.push("y", col(&|i| (i * 3e-5).cos()));
        t.push("z", col(&|i| 0.1 + i * 1e-7));
        let h = |i: f64| 0.5 * i * 1e-5;
        t.push("q0", col(&|i| h(i).cos()));
        t.push("q1", col(&|_| 0.0));
        t.push("q2", col(&|_| 0.0));
        t.push("q3", col(&|i| h(i).sin()));
        t.write(
            &path,
            &nlos_io::provenance::Provenance::now("test", "0", vec![]),
        )
        .unwrap();
        let kept = TruthInfo::read(&path).unwrap();
        assert_eq!(
            kept.kept.as_ref().map(|k| (k.t.len(), k.q.is_some())),
            Some((n, true))
        );
        let from_file = TruthInfo {
            kept: None,
            ..TruthInfo::read(&path).unwrap()
        };
        let (mut a, mut b) = (kept.cursor().unwrap(), from_file.cursor().unwrap());
        let mut k = 0;
        // every 37th sample's time, between samples, and past both ends
        for i in (0..n + 40).step_by(37) {
            for tq in [
                i as f64 * 0.005 - 0.1,
                i as f64 * 0.005,
                i as f64 * 0.005 + 0.0013,
            ] {
                if tq < 0.0 {
                    continue;
                }
                assert_eq!(
                    format!("{:?}", a.at(tq)),
                    format!("{:?}", b.at(tq)),
                    "t = {tq}"
                );
                k += 1;
            }
        }
        assert!(k > 40_000);
        a.finish().unwrap();
        b.finish().unwrap();
    }
}
