//! One pass over a track file, a row group at a time, with the truth read beside it by a
//! cursor: the APE and NEES sums, the rows holding NaN, the TUM lines, the plots' series and the
//! track's poses at the crossings (a cursor fed the same row groups). [`crossing_poses`] reads
//! another file's poses at given times (the reference yaws).

use nalgebra::Vector3;
use nlos_core::eval::{no_rotation, tum_line, Ape, ApeSum, NeesSum, Pose};
use nlos_core::rotation::Quat;
use nlos_core::track_cursor::Fed;
use std::io::Write;
use std::path::Path;

use super::plot_series::{PlotBuilder, TrackPlot};
use super::track::{FileSource, TrackReader};
use super::tum::TumFiles;
use super::TruthInfo;

/// What one pass over a track gives.
pub struct Scored {
    /// the APE against the truth, with one
    pub ape: Option<Ape>,
    /// the mean NEES (xy, z, samples), with a truth and the track's σ
    pub nees: Option<(f64, f64, usize)>,
    /// rows whose time, position or orientation is not finite
    pub nan_rows: usize,
    /// the plots' share
    pub plot: TrackPlot,
    /// the file's key-value metadata
    pub metadata: Vec<(String, String)>,
    /// the track's pose at each of the times asked for (`None` where not asked)
    pub poses: Vec<Option<Pose>>,
}

/// Score the track at `path` against `truth` (where there is one), writing its TUM files where
/// asked, and read its poses at `times` (non-decreasing; `None` entries are skipped).
pub fn score(
    path: &Path,
    truth: Option<&TruthInfo>,
    tum: Option<&TumFiles>,
    times: &[Option<f64>],
) -> anyhow::Result<Scored> {
    let mut reader = TrackReader::open(path)?;
    let mut truth = truth.map(TruthInfo::cursor).transpose()?;
    let (mut ape, mut nees, mut nan_rows) = (ApeSum::default(), NeesSum::default(), 0);
    let mut plot = PlotBuilder::new(reader.rows(), truth.is_some());
    let mut tum = tum.map(TumWriter::create).transpose()?;
    let mut at_times = Fed::new(times);
    while let Some(piece) = reader.next_piece()? {
        let tr = &piece.track;
        for i in 0..tr.t.len() {
            let (t, p) = (tr.t[i], tr.pos[i]);
            let q = tr.q.as_ref().map(|q| q[i]);
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            if !(t.is_finite() && finite(p.as_slice()) && q.is_none_or(|q| finite(q.as_slice()))) {
                nan_rows += 1;
            }
            let at: Option<Pose> = truth.as_mut().map(|c| c.at(t));
            let at_pos = at.as_ref().map(|a| a.map(|(pt, _)| pt));
            if let Some(a) = at_pos {
                ape.add(&p, a);
                if let Some(sd) = &piece.sd {
                    nees.add(&p, &sd[i], a);
                }
            }
            plot.add(piece.row0 + i, t, &p, at_pos.and_then(Result::ok));
            if let Some(w) = &mut tum {
                w.add(t, &p, q, at.as_ref())?;
            }
        }
        at_times.feed(tr);
    }
    let has_truth = truth.is_some();
    if let Some(c) = truth {
        c.finish()?;
    }
    if let Some(w) = tum {
        w.finish()?;
    }
    Ok(Scored {
        ape: has_truth.then(|| ape.finish()),
        nees: (has_truth && reader.has_sd())
            .then(|| nees.finish())
            .flatten(),
        nan_rows,
        plot: plot.finish(),
        metadata: reader.metadata().to_vec(),
        poses: at_times.finish(),
    })
}

/// The pose of the track or truth at `path` at each of `times` (non-decreasing; `None` entries
/// are skipped), by a cursor over its file.
pub fn crossing_poses(path: &Path, times: &[Option<f64>]) -> anyhow::Result<Vec<Option<Pose>>> {
    let mut c = FileSource::cursor(path)?;
    let out = times.iter().map(|t| t.map(|t| c.at(t))).collect();
    c.into_source().finish()?;
    Ok(out)
}

/// A track's TUM file and the truth's at its times, written as the samples come (rows the truth
/// does not cover, and rows holding NaN, are left out of both).
struct TumWriter {
    track: (std::io::BufWriter<std::fs::File>, std::path::PathBuf),
    truth: Option<(std::io::BufWriter<std::fs::File>, std::path::PathBuf)>,
}

impl TumWriter {
    fn create(f: &TumFiles) -> anyhow::Result<Self> {
        let open = |p: &Path| -> anyhow::Result<_> {
            let file =
                std::fs::File::create(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            Ok((std::io::BufWriter::new(file), p.to_path_buf()))
        };
        Ok(TumWriter {
            track: open(&f.track)?,
            truth: f.truth.as_deref().map(open).transpose()?,
        })
    }

    /// One sample of the track and the truth's pose at its time (with a truth).
    fn add(
        &mut self,
        t: f64,
        p: &Vector3<f64>,
        q: Option<Quat>,
        truth: Option<&Pose>,
    ) -> anyhow::Result<()> {
        if p.iter().any(|v| !v.is_finite()) {
            return Ok(());
        }
        let io = |e: std::io::Error, p: &Path| anyhow::anyhow!("{}: {e}", p.display());
        if let Some(at) = truth {
            let Ok((pt, qt)) = at else {
                return Ok(());
            };
            if let Some((w, path)) = &mut self.truth {
                let line = tum_line(t, pt, &qt.unwrap_or_else(no_rotation));
                writeln!(w, "{line}").map_err(|e| io(e, path))?;
            }
        }
        let (w, path) = &mut self.track;
        writeln!(w, "{}", tum_line(t, p, &q.unwrap_or_else(no_rotation))).map_err(|e| io(e, path))
    }

    fn finish(self) -> anyhow::Result<()> {
        for (mut w, p) in std::iter::once(self.track).chain(self.truth) {
            w.flush()
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        }
        Ok(())
    }
}
