//! Tables written a row group at a time, as they are made: one table ([`write_in_parts`]), or
//! two side by side ([`write_two_in_parts`]: a simulator makes two streams of one drive
//! together). Each file is complete or absent ([`crate::atomic`]); the bytes are those
//! [`Table::write`] writes for the whole table.

use crate::atomic::write_atomic;
use crate::parquet_pages::ParquetFile;
use crate::provenance::Provenance;
use crate::table::{
    csv_writer, frame, frame_owned, no_csv_gz, row_groups, write_csv_rows, Format, Table,
};
use crate::{IoError, Result};
use std::fs::File;
use std::ops::Range;
use std::path::Path;

/// Write a table given in parts, as [`Table::write`] writes the whole: a long table is never
/// held whole (a 10-hour track is 7.2 M rows).
pub fn write_in_parts(
    path: &Path,
    prov: &Provenance,
    nrows: usize,
    mut part: impl FnMut(Range<usize>) -> Result<Table>,
) -> Result<()> {
    write_atomic(path, |tmp| {
        let mut sink = Sink::open(path, tmp, prov)?;
        for r in row_groups(nrows) {
            sink.push_owned(part(r)?)?;
        }
        sink.finish()
    })
}

/// Write the tables `parts` yields at `path`, one after another as they come (for Parquet a
/// row group each): for rows that are made while the file is written. The file is complete or
/// absent: a part's error, or the writing's, removes it.
pub fn write_streamed(
    path: &Path,
    prov: &Provenance,
    parts: impl IntoIterator<Item = Result<Table>>,
) -> Result<()> {
    write_atomic(path, |tmp| {
        let mut sink = Sink::open(path, tmp, prov)?;
        for t in parts {
            sink.push_owned(t?)?;
        }
        sink.finish()
    })
}

/// Rows of each of two tables, or none where that table has no more row groups.
pub type TwoRanges = [Option<Range<usize>>; 2];

/// Write two tables of `nrows` rows at `paths`, their row groups made together: `part(r)` makes
/// rows `r[0]` of the first and `r[1]` of the second (the g-th row group of each, `None` past
/// a table's end), so that the makers of two streams of one drive move along it side by side.
/// Each file is complete or absent; the two are not one transaction (the second is renamed into
/// place just before the first): a run's outputs together are [`crate::outputs`]' work.
pub fn write_two_in_parts(
    paths: [&Path; 2],
    nrows: [usize; 2],
    prov: &Provenance,
    mut part: impl FnMut(TwoRanges) -> Result<[Option<Table>; 2]>,
) -> Result<()> {
    write_atomic(paths[0], |tmp_a| {
        write_atomic(paths[1], |tmp_b| {
            let mut sinks = [
                Sink::open(paths[0], tmp_a, prov)?,
                Sink::open(paths[1], tmp_b, prov)?,
            ];
            let (mut ga, mut gb) = (row_groups(nrows[0]), row_groups(nrows[1]));
            loop {
                let r = [ga.next(), gb.next()];
                if r.iter().all(Option::is_none) {
                    break;
                }
                let tables = part(r.clone())?;
                for ((sink, t), r) in sinks.iter_mut().zip(tables).zip(&r) {
                    match (t, r) {
                        (Some(t), Some(_)) => sink.push_owned(t)?,
                        (None, None) => {}
                        _ => {
                            return Err(IoError::content(
                                sink.tmp,
                                "a part made for no rows or none made for its rows",
                            ))
                        }
                    }
                }
            }
            let [sa, sb] = sinks;
            sa.finish()?;
            sb.finish()
        })
    })
}

/// A table's temporary file being filled a row group at a time (every Parquet file of the
/// crate is written through one: [`Table::write`], [`crate::table::rewrite_parquet`] and the
/// writers above).
pub(crate) struct Sink<'p> {
    tmp: &'p Path,
    prov: &'p Provenance,
    kind: SinkKind,
}

enum SinkKind {
    Csv {
        w: Box<csv::Writer<File>>,
        header: bool,
    },
    /// the writer, made with the first group's schema (boxed: a sink is moved about)
    Parquet(Option<Box<ParquetFile>>),
}

impl<'p> Sink<'p> {
    /// A sink writing `tmp` in the format of `target`'s extension.
    pub(crate) fn open(target: &Path, tmp: &'p Path, prov: &'p Provenance) -> Result<Self> {
        let kind = match Format::of(target)? {
            Format::Csv => SinkKind::Csv {
                w: Box::new(csv_writer(tmp)?),
                header: true,
            },
            Format::CsvGz => return Err(no_csv_gz(target)),
            Format::Parquet => SinkKind::Parquet(None),
        };
        Ok(Sink { tmp, prov, kind })
    }

    /// A sink writing Parquet into `tmp`.
    pub(crate) fn parquet(tmp: &'p Path, prov: &'p Provenance) -> Self {
        Sink {
            tmp,
            prov,
            kind: SinkKind::Parquet(None),
        }
    }

    /// The next rows: all of `t`.
    pub(crate) fn push(&mut self, t: &Table) -> Result<()> {
        self.push_rows(t, 0..t.nrows())
    }

    /// The next rows: all of `t`, its number columns moved into the writer's frame.
    pub(crate) fn push_owned(&mut self, t: Table) -> Result<()> {
        match &mut self.kind {
            SinkKind::Csv { .. } => self.push(&t),
            SinkKind::Parquet(w) => {
                let df = frame_owned(t, self.tmp)?;
                parquet_rows(w, self.tmp, self.prov, &df)
            }
        }
    }

    /// The next rows: rows `r` of `t`.
    pub(crate) fn push_rows(&mut self, t: &Table, r: Range<usize>) -> Result<()> {
        let tmp = self.tmp;
        match &mut self.kind {
            SinkKind::Csv { w, header } => {
                write_csv_rows(w, t, r, *header, tmp)?;
                *header = false;
                Ok(())
            }
            SinkKind::Parquet(w) => {
                let df = frame(t, r, tmp)?;
                parquet_rows(w, tmp, self.prov, &df)
            }
        }
    }

    /// Close the file.
    pub(crate) fn finish(self) -> Result<()> {
        match self.kind {
            SinkKind::Csv { mut w, .. } => w.flush().map_err(|e| IoError::os(self.tmp, e)),
            SinkKind::Parquet(Some(w)) => w.finish(),
            SinkKind::Parquet(None) => Err(IoError::content(self.tmp, "no row group to write")),
        }
    }
}

/// The rows of `df` into the Parquet file at `path`, which the first frame makes (its schema).
fn parquet_rows(
    w: &mut Option<Box<ParquetFile>>,
    path: &Path,
    prov: &Provenance,
    df: &polars::prelude::DataFrame,
) -> Result<()> {
    match w {
        None => *w = Some(Box::new(ParquetFile::create(path, prov, df)?)),
        Some(w) => w.write(df)?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parquet_pages::CODEC;
    use crate::table::Column;

    fn table(n: usize, offset: f64) -> Table {
        Table::new()
            .with(
                "t",
                Column::F64((0..n).map(|i| offset + i as f64 / 7.0).collect()),
            )
            .with("k", Column::I64((0..n).map(|i| i as i64 * 3 - 5).collect()))
    }

    fn rows(t: &Table, r: Range<usize>) -> Table {
        let mut p = Table::new();
        for (name, c) in t.names.iter().zip(&t.columns) {
            let c = match c {
                Column::F64(v) => Column::F64(v[r.clone()].to_vec()),
                Column::I64(v) => Column::I64(v[r.clone()].to_vec()),
                _ => unreachable!("the test tables hold f64 and i64"),
            };
            p.push(name, c);
        }
        p
    }

    #[test]
    fn two_tables_written_together_are_the_bytes_of_each_written_whole() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("test", "0", vec!["x".into()]);
        // the first spans two row groups, the second one
        let (a, b) = (table(270_000, 0.5), table(11, -2.0));
        for ext in ["csv", "parquet"] {
            let whole = [
                d.path().join(format!("a.{ext}")),
                d.path().join(format!("b.{ext}")),
            ];
            a.write(&whole[0], &prov).unwrap();
            b.write(&whole[1], &prov).unwrap();
            let parts = [
                d.path().join(format!("pa.{ext}")),
                d.path().join(format!("pb.{ext}")),
            ];
            let mut calls = 0;
            write_two_in_parts([&parts[0], &parts[1]], [a.nrows(), b.nrows()], &prov, |r| {
                calls += 1;
                Ok([
                    r[0].clone().map(|r| rows(&a, r)),
                    r[1].clone().map(|r| rows(&b, r)),
                ])
            })
            .unwrap();
            assert_eq!(
                calls, 2,
                "{ext}: one call per row group of the longer table"
            );
            for (w, p) in whole.iter().zip(&parts) {
                assert_eq!(
                    std::fs::read(w).unwrap(),
                    std::fs::read(p).unwrap(),
                    "{ext}"
                );
            }
        }
    }

    #[test]
    fn a_table_of_every_kind_written_in_parts_is_the_bytes_of_it_written_whole() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("test", "0", vec!["x".into()]);
        // two row groups; the parts' number columns are moved into the writer, the whole's copied
        let n = 270_000;
        let cols = |r: Range<usize>| {
            let num = |i: usize| i as f64 / 3.0 - 7.0;
            Table::new()
                .with("f", Column::F64(r.clone().map(num).collect()))
                .with(
                    "o",
                    Column::OptF64(r.clone().map(|i| (i % 5 != 0).then(|| num(i))).collect()),
                )
                .with("i", Column::I64(r.clone().map(|i| i as i64 - 9).collect()))
                .with(
                    "s",
                    Column::Str(r.clone().map(|i| format!("s{}", i % 13)).collect()),
                )
                .with(
                    "os",
                    Column::OptStr(
                        r.clone()
                            .map(|i| (i % 3 == 0).then(|| format!("o{i}")))
                            .collect(),
                    ),
                )
                .with("b", Column::Bool(r.map(|i| i % 2 == 0).collect()))
        };
        let (whole, parts) = (d.path().join("w.parquet"), d.path().join("p.parquet"));
        cols(0..n).write(&whole, &prov).unwrap();
        write_in_parts(&parts, &prov, n, |r| Ok(cols(r))).unwrap();
        assert_eq!(
            std::fs::read(&whole).unwrap(),
            std::fs::read(&parts).unwrap()
        );
    }

    #[test]
    fn every_column_chunk_is_written_with_the_codec() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("a.parquet");
        let prov = Provenance::now("test", "0", vec!["x".into()]);
        table(270_000, 0.5).write(&path, &prov).unwrap();
        let meta = crate::columns::parquet_metadata(&path).unwrap();
        let codecs: Vec<String> = (meta.row_groups.iter())
            .flat_map(|rg| rg.parquet_columns().iter())
            .map(|c| format!("{:?}", c.compression()))
            .collect();
        assert_eq!(codecs.len(), 4, "two row groups of two columns");
        assert!(
            codecs.iter().all(|c| *c == format!("{CODEC:?}")),
            "{codecs:?}"
        );
        assert_eq!(format!("{CODEC:?}"), "Snappy");
    }

    #[test]
    fn a_missing_part_fails_and_leaves_neither_file() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("test", "0", vec!["x".into()]);
        let (pa, pb) = (d.path().join("a.parquet"), d.path().join("b.csv"));
        let a = table(5, 0.0);
        let e = write_two_in_parts([&pa, &pb], [5, 3], &prov, |r| {
            Ok([r[0].clone().map(|r| rows(&a, r)), None])
        })
        .unwrap_err();
        assert!(e.to_string().contains("none made for its rows"), "{e}");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }
}
