//! Numeric columns read a batch of rows at a time, as an iterator: each Parquet row group in turn
//! (its columns decoded in parallel), or a CSV table as one batch. A reader that walks two files
//! side by side (a track and its truth) pulls the next batch of each when it needs it.

use crate::columns::{checked_metadata, checked_pieces, nan_filled, read_slice, slices, Slice};
use crate::table::{Format, Table};
use crate::Result;
use polars::prelude as pl;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// What a column's cells may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cells {
    /// finite numbers only: an empty or non-finite cell is an error naming its row
    Finite,
    /// numbers, NaN and empty cells (read as NaN); text is still an error
    NanAllowed,
}

/// One batch: rows `row0..row0 + len` (0-based, from the file's start), one vector per column.
#[derive(Debug, Clone, Default)]
pub struct RowBatch {
    /// the first row
    pub row0: usize,
    /// the columns, in the order asked for
    pub columns: Vec<Vec<f64>>,
}

/// The batches of one file; see the module doc.
pub struct RowGroups {
    path: PathBuf,
    names: Vec<String>,
    cells: Vec<Cells>,
    source: Source,
    /// the file's key-value metadata (Parquet), or the table's (CSV)
    metadata: Vec<(String, String)>,
}

enum Source {
    Parquet {
        meta: pl::FileMetadataRef,
        slices: VecDeque<Slice>,
    },
    /// the CSV table's one batch, until it is taken
    Csv(Option<RowBatch>),
}

impl RowGroups {
    /// Open `path` for the columns `names`, whose cells may hold what `cells` says (one each).
    /// A missing column is an error here; a bad cell when its batch is read.
    pub fn open(path: &Path, names: &[&str], cells: &[Cells]) -> Result<Self> {
        assert_eq!(names.len(), cells.len(), "one Cells per column");
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let (source, metadata) = match Format::of(path)? {
            Format::Parquet => {
                let meta = checked_metadata(path, &names)?;
                let kv = meta.key_value_metadata().clone().unwrap_or_default();
                let kv = kv.into_iter().map(|k| (k.key, k.value.unwrap_or_default()));
                let slices = slices(&meta, usize::MAX).into();
                (Source::Parquet { meta, slices }, kv.collect())
            }
            _ => {
                let (batch, metadata) = csv_batch(path, &names, cells)?;
                (Source::Csv(Some(batch)), metadata)
            }
        };
        Ok(RowGroups {
            path: path.to_path_buf(),
            names,
            cells: cells.to_vec(),
            source,
            metadata,
        })
    }

    /// The file's key-value metadata (Parquet), or what the CSV table carries.
    pub fn metadata(&self) -> &[(String, String)] {
        &self.metadata
    }

    /// The file's rows, where its metadata says (Parquet), else those of the CSV table.
    pub fn rows(&self) -> usize {
        match &self.source {
            Source::Parquet { meta, .. } => meta.num_rows,
            Source::Csv(b) => b
                .as_ref()
                .map_or(0, |b| b.columns.first().map_or(0, Vec::len)),
        }
    }

    /// One Parquet slice, its columns decoded in parallel.
    fn parquet_batch(&self, meta: &pl::FileMetadataRef, sl: Slice) -> Result<RowBatch> {
        use rayon::prelude::*;
        let cols: Vec<Result<Vec<f64>>> = self
            .names
            .par_iter()
            .zip(&self.cells)
            .map(|(n, &c)| {
                let ca = read_slice(&self.path, meta, n, sl)?;
                match c {
                    Cells::NanAllowed => Ok(nan_filled(&ca)),
                    Cells::Finite => {
                        let mut out = Vec::with_capacity(sl.len);
                        checked_pieces(&self.path, n, sl.row0, &ca, |_, v| {
                            out.extend_from_slice(v);
                            Ok(())
                        })?;
                        Ok(out)
                    }
                }
            })
            .collect();
        Ok(RowBatch {
            row0: sl.row0,
            columns: cols.into_iter().collect::<Result<_>>()?,
        })
    }
}

impl Iterator for RowGroups {
    type Item = Result<RowBatch>;

    fn next(&mut self) -> Option<Result<RowBatch>> {
        match &mut self.source {
            Source::Csv(b) => b.take().map(Ok),
            Source::Parquet { meta, slices } => {
                let sl = slices.pop_front()?;
                let meta = meta.clone();
                Some(self.parquet_batch(&meta, sl))
            }
        }
    }
}

/// A CSV table's columns as one batch (cells named by row and line where they are bad).
fn csv_batch(
    path: &Path,
    names: &[String],
    cells: &[Cells],
) -> Result<(RowBatch, Vec<(String, String)>)> {
    let want: Vec<&str> = names.iter().map(String::as_str).collect();
    let mut t = Table::read_columns(path, &want)?;
    let mut columns = Vec::with_capacity(names.len());
    for (n, c) in names.iter().zip(cells) {
        columns.push(match c {
            Cells::Finite => t.take_f64s(n)?,
            Cells::NanAllowed => t.take_f64s_with_nan(n)?,
        });
    }
    Ok((RowBatch { row0: 0, columns }, t.metadata))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::provenance::Provenance;
    use crate::Column;

    fn table(n: usize) -> Table {
        let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let mut x: Vec<Option<f64>> = t.iter().map(|&v| Some(2.0 * v)).collect();
        x[7] = None;
        x[9] = Some(f64::NAN);
        Table::new()
            .with("t", Column::F64(t))
            .with("x", Column::OptF64(x))
    }

    #[test]
    fn batches_come_in_order_with_nan_where_allowed_and_errors_where_not() {
        let d = tempfile::tempdir().unwrap();
        let n = 600_000; // more than two row groups
        for name in ["a.parquet", "a.csv"] {
            let p = d.path().join(name);
            table(n)
                .write(&p, &Provenance::now("test", "0", vec![]))
                .unwrap();
            let r = RowGroups::open(&p, &["t", "x"], &[Cells::Finite, Cells::NanAllowed]).unwrap();
            assert_eq!(r.rows(), n);
            let (mut t, mut x) = (Vec::new(), Vec::new());
            for b in r {
                let b = b.unwrap();
                assert_eq!(b.row0, t.len());
                t.extend(b.columns[0].iter().copied());
                x.extend(b.columns[1].iter().copied());
            }
            assert_eq!(t.len(), n, "{name}");
            assert!(x[7].is_nan() && x[9].is_nan() && x[8] == 16.0, "{name}");
            let mut others = (x.iter().enumerate()).filter(|&(i, _)| i != 7 && i != 9);
            assert!(others.all(|(i, &v)| v == 2.0 * i as f64), "{name}");
            assert_eq!(t[n - 1], (n - 1) as f64);
            let strict = RowGroups::open(&p, &["x"], &[Cells::Finite]);
            let e = match strict.and_then(|r| r.collect::<Result<Vec<_>>>()) {
                Ok(_) => panic!("{name}: a NaN cell passed as finite"),
                Err(e) => e.to_string(),
            };
            // Parquet names the first bad row; CSV's table check names a bad row of the column
            let row = if name.ends_with(".parquet") {
                "row 8"
            } else {
                "row "
            };
            assert!(e.contains(row) && e.contains("`x`"), "{name}: {e}");
            let missing = RowGroups::open(&p, &["t", "y"], &[Cells::Finite, Cells::Finite]);
            assert!(missing.is_err(), "{name}: a missing column opened");
        }
    }
}
