//! Reading a track file a row group at a time: t, x, y, z, optionally the orientation and the σ
//! per axis. A 10-hour track (or truth) is never whole in memory: its pieces go to the one
//! pass that scores it ([`super::pass`]) or to a cursor ([`FileSource`]).

use anyhow::bail;
use nalgebra::{Vector3, Vector4};
use nlos_core::eval::{Pose, Track};
use nlos_core::track_cursor::{InPlace, TrackCursor, TrackSource};
use nlos_io::row_groups::{Cells, RowBatch, RowGroups};
use std::path::{Path, PathBuf};

use crate::Increasing;

/// Rows of a track file, as read.
pub struct Piece {
    /// times, positions and (if the file has q0..q3) orientations
    pub track: Track,
    /// σ of x, y, z per sample (sd_x, sd_y, sd_z), where the track carries them
    pub sd: Option<Vec<[f64; 3]>>,
    /// the piece's first row (0-based, from the file's start)
    pub row0: usize,
}

/// A track file, opened: t must be finite and increase strictly, NaN and empty cells
/// elsewhere are kept as NaN (counted, and reported per crossing); text is an error.
pub struct TrackReader {
    path: PathBuf,
    groups: RowGroups,
    has_q: bool,
    has_sd: bool,
    order: Increasing,
}

const Q: [&str; 4] = ["q0", "q1", "q2", "q3"];
const SD: [&str; 3] = ["sd_x", "sd_y", "sd_z"];

impl TrackReader {
    /// Open `path`: t, x, y, z are required; q0..q3 and sd_x..sd_z are read where all of a
    /// group are in the file.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let have = nlos_io::columns::column_names(path)?;
        let all = |g: &[&str]| g.iter().all(|c| have.iter().any(|h| h == c));
        let (has_q, has_sd) = (all(&Q), all(&SD));
        let mut names = vec!["t", "x", "y", "z"];
        names.extend(Q.iter().filter(|_| has_q));
        names.extend(SD.iter().filter(|_| has_sd));
        let mut cells = vec![Cells::NanAllowed; names.len()];
        cells[0] = Cells::Finite;
        let groups = RowGroups::open(path, &names, &cells)?;
        if groups.rows() == 0 {
            bail!("{}: the track has no rows", path.display());
        }
        Ok(TrackReader {
            path: path.to_path_buf(),
            groups,
            has_q,
            has_sd,
            order: Increasing::default(),
        })
    }

    /// The file's key-value metadata (`nlos.method` names the method).
    pub fn metadata(&self) -> &[(String, String)] {
        self.groups.metadata()
    }

    /// The file's rows.
    pub fn rows(&self) -> usize {
        self.groups.rows()
    }

    /// Whether the track carries its σ.
    pub fn has_sd(&self) -> bool {
        self.has_sd
    }

    /// The next row group, checked; `None` after the last.
    pub fn next_piece(&mut self) -> anyhow::Result<Option<Piece>> {
        let Some(batch) = self.groups.next() else {
            return Ok(None);
        };
        let RowBatch { row0, columns: c } = batch?;
        self.order.batch(&self.path, row0, &c[0])?;
        let n = c[0].len();
        let pos = (0..n)
            .map(|i| Vector3::new(c[1][i], c[2][i], c[3][i]))
            .collect();
        let q = self.has_q.then(|| {
            (0..n)
                .map(|i| Vector4::new(c[4][i], c[5][i], c[6][i], c[7][i]))
                .collect()
        });
        let s = if self.has_q { 8 } else { 4 };
        let sd = self.has_sd.then(|| {
            (0..n)
                .map(|i| [c[s][i], c[s + 1][i], c[s + 2][i]])
                .collect()
        });
        let mut c = c;
        let t = std::mem::take(&mut c[0]);
        Ok(Some(Piece {
            track: Track { t, pos, q },
            sd,
            row0,
        }))
    }
}

/// A track file as a cursor reads it: its pieces without σ; a read error ends the track early
/// and is kept for [`FileSource::finish`].
pub struct FileSource {
    reader: TrackReader,
    error: Option<anyhow::Error>,
}

impl FileSource {
    /// The track file `path`, at its start.
    pub fn open(path: &Path) -> anyhow::Result<FileSource> {
        Ok(FileSource {
            reader: TrackReader::open(path)?,
            error: None,
        })
    }

    /// A cursor at the start of the track file `path`.
    pub fn cursor(path: &Path) -> anyhow::Result<TrackCursor<FileSource>> {
        Ok(TrackCursor::new(FileSource::open(path)?))
    }

    /// The read error that ended the track early, if one did.
    pub fn finish(self) -> anyhow::Result<()> {
        match self.error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

impl TrackSource for FileSource {
    fn next_batch(&mut self) -> Option<Track> {
        if self.error.is_some() {
            return None;
        }
        match self.reader.next_piece() {
            Ok(p) => p.map(|p| p.track),
            Err(e) => {
                self.error = Some(e);
                None
            }
        }
    }
}

/// A cursor over the truth: over its file a row group at a time, or over the copy kept in
/// memory, read in place (the same answers: a cursor answers as [`Track::at`] does).
pub enum TruthCursor<'a> {
    /// read from the file (boxed: the reader is large beside a kept copy's cursor)
    File(Box<TrackCursor<FileSource>>),
    /// the kept copy
    Kept(InPlace<'a>),
}

impl TruthCursor<'_> {
    /// The truth's pose at `t` (the times asked for must not decrease).
    pub fn at(&mut self, t: f64) -> Pose {
        match self {
            TruthCursor::File(c) => c.at(t),
            TruthCursor::Kept(c) => c.at(t),
        }
    }

    /// The read error that ended the file early, if one did.
    pub fn finish(self) -> anyhow::Result<()> {
        match self {
            TruthCursor::File(c) => c.into_source().finish(),
            TruthCursor::Kept(_) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlos_io::{Column, Table};

    /// A track of `n` rows (several row groups) with q and σ, NaN in row 300 001's y.
    fn write(path: &Path, n: usize, unsorted_at: Option<usize>) {
        let mut t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
        if let Some(k) = unsorted_at {
            t[k] = t[k - 1];
        }
        let col = |f: &dyn Fn(usize) -> f64| Column::F64((0..n).map(f).collect());
        let mut y: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
        y[300_000] = f64::NAN;
        let mut tab = Table::new()
            .with("t", Column::F64(t))
            .with("x", col(&|i| i as f64))
            .with("y", Column::F64(y))
            .with("z", col(&|_| 0.5));
        for (k, q) in Q.iter().enumerate() {
            tab.push(q, col(&|_| if k == 0 { 1.0 } else { 0.0 }));
        }
        for s in SD {
            tab.push(s, col(&|i| 0.01 + i as f64 * 1e-9));
        }
        tab.write(
            path,
            &nlos_io::provenance::Provenance::now("test", "0", vec![]),
        )
        .unwrap();
    }

    #[test]
    fn a_track_of_several_row_groups_comes_back_whole_in_order_and_checked_across_them() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("track.parquet");
        let n = 700_000;
        write(&p, n, None);
        let mut r = TrackReader::open(&p).unwrap();
        assert!(r.has_sd() && r.rows() == n);
        let (mut pieces, mut rows) = (0, 0);
        while let Some(piece) = r.next_piece().unwrap() {
            assert_eq!(piece.row0, rows);
            let k = 300_000usize.wrapping_sub(rows);
            if k < piece.track.t.len() {
                assert!(piece.track.pos[k][1].is_nan());
            }
            assert_eq!(piece.track.q.as_ref().unwrap().len(), piece.track.t.len());
            assert_eq!(piece.sd.as_ref().unwrap()[0][2], 0.01 + rows as f64 * 1e-9);
            rows += piece.track.t.len();
            pieces += 1;
        }
        assert!(pieces >= 3 && rows == n, "{pieces} pieces, {rows} rows");
        // a time not after the one before, in the third row group: named by its row
        write(&p, n, Some(600_000));
        let mut r = TrackReader::open(&p).unwrap();
        let e = loop {
            match r.next_piece() {
                Ok(Some(_)) => continue,
                Ok(None) => panic!("the unsorted row passed"),
                Err(e) => break e.to_string(),
            }
        };
        assert!(e.contains("row 600001") && e.contains("`t`"), "{e}");
    }
}
