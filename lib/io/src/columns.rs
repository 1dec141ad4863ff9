//! Fast reading of numeric columns from long recordings (10⁷–10⁸ rows): Parquet with column
//! projection (one column at a time, so memory holds one column), CSV and CSV.gz streamed without
//! holding text. Every cell is checked: an empty cell, NaN, infinity or text is an error that names
//! the file, the row and the column.

use crate::mapped::MapWindow;
use crate::table::{csv_reader, csv_record_error, Format};
use crate::{IoError, Result};
use polars::io::mmap::MmapBytesReader;
use polars::prelude as pl;
use polars::prelude::SerReader;
use std::path::Path;

/// The column names of a table file.
pub fn column_names(path: &Path) -> Result<Vec<String>> {
    let fmt = Format::of(path)?;
    if !path.exists() {
        return Err(IoError::content(path, "no such file"));
    }
    match fmt {
        Format::Parquet => crate::guard::no_panic(path, || {
            let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
            let mut r = pl::ParquetReader::new(file);
            let schema = r
                .schema()
                .map_err(|e| IoError::content(path, format!("not a readable Parquet file: {e}")))?;
            Ok(schema.iter_names().map(|n| n.to_string()).collect())
        }),
        _ => {
            let mut r = csv_reader(path, fmt)?;
            let h = r
                .headers()
                .map_err(|e| IoError::content(path, e.to_string()))?;
            let names: Vec<String> = h.iter().map(|s| s.trim().to_string()).collect();
            if names.is_empty() || (names.len() == 1 && names[0].is_empty()) {
                return Err(IoError::content(path, "empty file (no header line)"));
            }
            Ok(names)
        }
    }
}

fn check_names(path: &Path, have: &[String], want: &[String]) -> Result<()> {
    for w in want {
        if !have.iter().any(|h| h == w) {
            return Err(IoError::content(
                path,
                format!("missing column `{w}` (columns: {})", have.join(", ")),
            ));
        }
    }
    Ok(())
}

/// How an error names row `row` (0-based) of a table: `row 5`, and for CSV also its line
/// (`row 5 (line 6)`, after the header).
pub fn row_label(fmt: Format, row: usize) -> String {
    match fmt {
        Format::Parquet => format!("row {}", row + 1),
        _ => format!("row {} (line {})", row + 1, row + 2),
    }
}

fn bad(path: &Path, fmt: Format, row: usize, col: &str, what: String) -> IoError {
    let r = row_label(fmt, row);
    IoError::content(path, format!("{r}, column `{col}`: {what}"))
}

/// The first non-finite value of a signal held in pieces, as (index, value); checked in parallel.
fn first_non_finite(pieces: &[&[f64]]) -> Option<(usize, f64)> {
    use rayon::prelude::*;
    let mut start = 0usize;
    for p in pieces {
        // blocks of 4096 checked without early exit (vectorised), the first bad block searched
        let bad = p
            .par_chunks(4096)
            .position_first(|b| !b.iter().fold(true, |ok, x| ok & x.is_finite()));
        if let Some(k) = bad {
            let i = p[k * 4096..].iter().position(|x| !x.is_finite()).unwrap() + k * 4096;
            return Some((start + i, p[i]));
        }
        start += p.len();
    }
    None
}

/// One numeric column of a Parquet file (projection: only that column is read), handed to `each`
/// as the pieces polars decoded it into (the row groups; no copy).
fn with_parquet_column<T>(
    path: &Path,
    name: &str,
    each: impl FnOnce(&[&[f64]]) -> Result<T>,
) -> Result<T> {
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    // row groups decoded in parallel, kept as chunks
    let df = crate::guard::no_panic(path, || {
        pl::ParquetReader::new(file)
            .with_columns(Some(vec![name.to_string()]))
            .read_parallel(pl::ParallelStrategy::RowGroups)
            .set_rechunk(false)
            .finish()
            .map_err(|e| IoError::content(path, format!("not a readable Parquet file: {e}")))
    })?;
    let ca = f64_values(path, name, &df)?;
    if ca.null_count() > 0 {
        let mut row = 0usize;
        for arr in ca.downcast_iter() {
            for v in arr.iter() {
                if v.is_none() {
                    return Err(bad(path, Format::Parquet, row, name, "empty cell".into()));
                }
                row += 1;
            }
        }
    }
    let pieces: Vec<&[f64]> = ca
        .downcast_iter()
        .map(|arr| arr.values().as_slice())
        .collect();
    if let Some((i, x)) = first_non_finite(&pieces) {
        return Err(bad(
            path,
            Format::Parquet,
            i,
            name,
            format!("{x} is not a finite number"),
        ));
    }
    each(&pieces)
}

/// Where the batches of [`for_each_f64_column_batches`] go: `begin` once per column with its row
/// count, `batch` for each consecutive run of its rows, `end` after its last row.
pub trait ColumnSink {
    /// Column `column` (an index into the names) starts; it has `rows` rows.
    fn begin(&mut self, column: usize, rows: usize) -> Result<()>;
    /// Rows `row0 ..` of the column (0-based, in order, each row once).
    fn batch(&mut self, row0: usize, values: &[f64]) -> Result<()>;
    /// The column's rows are all handed over.
    fn end(&mut self) -> Result<()>;
}

/// Most rows a Parquet batch holds (16 MB of f64): a row group larger than this is read in slices
/// (polars decodes a whole row group to slice it, so slices cost more; most files have smaller
/// groups). Half of 2²² rows: `allan`'s 72-hour file of 2²²-row groups peaked 40 MB lower and
/// ran as fast (docs/benchmarks.md, "allan").
pub const BATCH_ROWS: usize = 1 << 21;

/// Read numeric columns one after the other, each in consecutive batches. For Parquet the batches
/// are its row groups (sliced to at most [`BATCH_ROWS`] rows), decoded a few at a time (one per
/// thread), so memory holds those batches, never a whole column; for CSV every column is read in one pass and handed over as
/// one batch. Every cell is checked as in [`for_each_f64_column`], rows named from the file's start.
pub fn for_each_f64_column_batches(
    path: &Path,
    names: &[String],
    sink: &mut impl ColumnSink,
) -> Result<()> {
    match Format::of(path)? {
        Format::Parquet => {
            let meta = checked_metadata(path, names)?;
            for (i, n) in names.iter().enumerate() {
                sink.begin(i, meta.num_rows)?;
                parquet_batches(path, &meta, n, BATCH_ROWS, sink)?;
                sink.end()?;
            }
            Ok(())
        }
        _ => for_each_f64_column(path, names, |i, c| {
            sink.begin(i, c.len())?;
            sink.batch(0, &c)?;
            sink.end()
        }),
    }
}

/// The number of rows of a Parquet file (from its metadata); `None` for CSV (known only once read).
pub fn row_count(path: &Path) -> Result<Option<usize>> {
    match Format::of(path)? {
        Format::Parquet => Ok(Some(parquet_metadata(path)?.num_rows)),
        _ => Ok(None),
    }
}

/// Read numeric columns together, a batch of rows at a time: for Parquet each row group (its
/// columns decoded in parallel), so memory holds one row group of them, never a column; for CSV
/// all rows as one batch. `each` gets the batch's first row (0-based) and its columns in the
/// order of `names`. Every cell is checked as in [`for_each_f64_column`], rows named from the
/// file's start.
pub fn for_each_row_batch(
    path: &Path,
    names: &[String],
    mut each: impl FnMut(usize, &[Vec<f64>]) -> Result<()>,
) -> Result<()> {
    use rayon::prelude::*;
    match Format::of(path)? {
        Format::Parquet => {
            let meta = checked_metadata(path, names)?;
            // whole row groups: polars decodes a whole group to slice it
            for sl in slices(&meta, usize::MAX) {
                let cols: Vec<Result<Vec<f64>>> = names
                    .par_iter()
                    .map(|n| {
                        let ca = read_slice(path, &meta, n, sl)?;
                        let mut out = Vec::with_capacity(sl.len);
                        checked_pieces(path, n, sl.row0, &ca, |_, v| {
                            out.extend_from_slice(v);
                            Ok(())
                        })?;
                        Ok(out)
                    })
                    .collect();
                let cols = cols.into_iter().collect::<Result<Vec<_>>>()?;
                each(sl.row0, &cols)?;
            }
            Ok(())
        }
        _ => {
            let mut cols = Vec::with_capacity(names.len());
            for_each_f64_column(path, names, |_, c| {
                cols.push(c);
                Ok(())
            })?;
            each(0, &cols)
        }
    }
}

/// A Parquet file's metadata, once the columns `names` are known to be in it.
pub(crate) fn checked_metadata(path: &Path, names: &[String]) -> Result<pl::FileMetadataRef> {
    let have = column_names(path)?;
    check_names(path, &have, names)?;
    parquet_metadata(path)
}

/// The pieces of column `name` decoded from row `row0` on, each handed to `each` with its first
/// row once no cell of it is empty or non-finite.
pub(crate) fn checked_pieces(
    path: &Path,
    name: &str,
    row0: usize,
    ca: &pl::Float64Chunked,
    mut each: impl FnMut(usize, &[f64]) -> Result<()>,
) -> Result<()> {
    let mut row = row0;
    for arr in ca.downcast_iter() {
        let values = arr.values().as_slice();
        if let Some(valid) = arr.validity() {
            if let Some(i) = (0..values.len()).find(|&i| !valid.get_bit(i)) {
                return Err(bad(
                    path,
                    Format::Parquet,
                    row + i,
                    name,
                    "empty cell".into(),
                ));
            }
        }
        check_finite(path, name, row, values)?;
        each(row, values)?;
        row += values.len();
    }
    Ok(())
}

/// A column's values with its empty cells as NaN: each array's values copied whole, then the
/// empty ones overwritten (an `Option` per cell costs several times the copy).
pub(crate) fn nan_filled(ca: &pl::Float64Chunked) -> Vec<f64> {
    let mut out = Vec::with_capacity(ca.len());
    for arr in ca.downcast_iter() {
        let start = out.len();
        out.extend_from_slice(arr.values().as_slice());
        if let Some(valid) = arr.validity().filter(|v| v.unset_bits() > 0) {
            for (x, ok) in out[start..].iter_mut().zip(valid.iter()) {
                if !ok {
                    *x = f64::NAN;
                }
            }
        }
    }
    out
}

/// A Parquet file's metadata (row groups and their sizes), read once.
pub(crate) fn parquet_metadata(path: &Path) -> Result<pl::FileMetadataRef> {
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    crate::guard::no_panic(path, || {
        pl::ParquetReader::new(file)
            .get_metadata()
            .cloned()
            .map_err(|e| IoError::content(path, format!("not a readable Parquet file: {e}")))
    })
}

/// Rows [row0, row0 + len) of a Parquet file: one row group, or a slice of a large one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slice {
    pub(crate) row0: usize,
    pub(crate) len: usize,
    /// the row group it lies in
    pub(crate) group: usize,
}

/// The bytes of the file column `name` of slice `sl` lies in: polars reads its whole column
/// chunk in the slice's row group.
pub(crate) fn slice_bytes(meta: &pl::FileMetadataRef, name: &str, sl: Slice) -> u64 {
    let rg = &meta.row_groups[sl.group];
    let chunks = rg.columns_under_root_iter(name).into_iter().flatten();
    chunks.map(|c| c.compressed_size().max(0) as u64).sum()
}

/// The row groups of a file, those above `max_rows` cut into slices of at most that many rows.
pub(crate) fn slices(meta: &pl::FileMetadataRef, max_rows: usize) -> Vec<Slice> {
    let mut out = Vec::new();
    let mut row0 = 0usize;
    for (group, rg) in meta.row_groups.iter().enumerate() {
        let rows = rg.num_rows();
        let mut off = 0usize;
        while off < rows {
            let len = (rows - off).min(max_rows);
            out.push(Slice {
                row0: row0 + off,
                len,
                group,
            });
            off += len;
        }
        row0 += rows;
    }
    out
}

/// Column `name` of a Parquet file handed to `sink` batch by batch, in row order: as many slices
/// as there are threads decoded at once (projection and slice), checked, handed over, dropped.
fn parquet_batches(
    path: &Path,
    meta: &pl::FileMetadataRef,
    name: &str,
    max_rows: usize,
    sink: &mut impl ColumnSink,
) -> Result<()> {
    use rayon::prelude::*;
    let all = slices(meta, max_rows);
    let mut window = MapWindow::open(path)?;
    for group in all.chunks(rayon::current_num_threads().max(1)) {
        let bytes = group.iter().map(|sl| slice_bytes(meta, name, *sl)).sum();
        let map = &window.next(bytes)?;
        let decoded: Vec<Result<pl::Float64Chunked>> = group
            .par_iter()
            .map(|sl| decode_slice(path, map.reader(), meta, name, *sl))
            .collect();
        for (sl, ca) in group.iter().zip(decoded) {
            checked_pieces(path, name, sl.row0, &ca?, |row, v| sink.batch(row, v))?;
        }
    }
    Ok(())
}

/// One slice of column `name`, decoded alone, as f64 (polars maps the file for it, and unmaps it
/// once decoded: a column read slice after slice goes through [`MapWindow`] instead).
pub(crate) fn read_slice(
    path: &Path,
    meta: &pl::FileMetadataRef,
    name: &str,
    sl: Slice,
) -> Result<pl::Float64Chunked> {
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    decode_slice(path, pl::ParquetReader::new(file), meta, name, sl)
}

/// One slice of column `name` of the file at `path`, decoded alone by `r`, as f64.
pub(crate) fn decode_slice<R: MmapBytesReader>(
    path: &Path,
    mut r: pl::ParquetReader<R>,
    meta: &pl::FileMetadataRef,
    name: &str,
    sl: Slice,
) -> Result<pl::Float64Chunked> {
    let df = crate::guard::no_panic(path, || {
        r.set_metadata(meta.clone());
        r.with_columns(Some(vec![name.to_string()]))
            .with_slice(Some((sl.row0, sl.len)))
            .read_parallel(pl::ParallelStrategy::None)
            .finish()
            .map_err(|e| IoError::content(path, format!("not a readable Parquet file: {e}")))
    })?;
    f64_values(path, name, &df)
}

/// The one column of `df` as f64 (integers are widened), or why it is not numeric.
fn f64_values(path: &Path, name: &str, df: &pl::DataFrame) -> Result<pl::Float64Chunked> {
    let col = &df.columns()[0];
    let s = col.cast(&pl::DataType::Float64).map_err(|_| {
        IoError::content(
            path,
            format!("column `{name}` is not numeric ({})", col.dtype()),
        )
    })?;
    s.f64()
        .cloned()
        .map_err(|e| IoError::content(path, e.to_string()))
}

/// A non-finite value in one decoded piece starting at `row0`, named by row.
fn check_finite(path: &Path, name: &str, row0: usize, values: &[f64]) -> Result<()> {
    match first_non_finite(&[values]) {
        Some((i, x)) => Err(bad(
            path,
            Format::Parquet,
            row0 + i,
            name,
            format!("{x} is not a finite number"),
        )),
        None => Ok(()),
    }
}

/// Read numeric columns. For Parquet, `each` is called with each column as soon as it is read (so
/// a caller that processes and drops it holds one column at a time); for CSV all columns are read in
/// one pass and then handed over in order.
pub fn for_each_f64_column(
    path: &Path,
    names: &[String],
    mut each: impl FnMut(usize, Vec<f64>) -> Result<()>,
) -> Result<()> {
    let fmt = Format::of(path)?;
    let have = column_names(path)?;
    check_names(path, &have, names)?;
    match fmt {
        Format::Parquet => {
            for (i, n) in names.iter().enumerate() {
                let col = with_parquet_column(path, n, |pieces| {
                    // one spare slot: a caller may append to the column without reallocating
                    let mut out =
                        Vec::with_capacity(pieces.iter().map(|p| p.len()).sum::<usize>() + 1);
                    for p in pieces {
                        out.extend_from_slice(p);
                    }
                    Ok(out)
                })?;
                each(i, col)?;
            }
            Ok(())
        }
        _ => {
            let idx: Vec<usize> = names
                .iter()
                .map(|n| have.iter().position(|h| h == n).unwrap())
                .collect();
            let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
            let mut rdr = csv_reader(path, fmt)?;
            let mut rec = csv::ByteRecord::new();
            let mut row = 0usize;
            loop {
                match rdr.read_byte_record(&mut rec) {
                    Ok(false) => break,
                    Ok(true) => {}
                    Err(e) => return Err(csv_record_error(path, row, &e)),
                }
                for (c, &k) in idx.iter().enumerate() {
                    let f = std::str::from_utf8(&rec[k]).unwrap_or("").trim();
                    if f.is_empty() {
                        return Err(bad(path, fmt, row, &names[c], "empty cell".into()));
                    }
                    match f.parse::<f64>() {
                        Ok(x) if x.is_finite() => cols[c].push(x),
                        Ok(x) => {
                            return Err(bad(
                                path,
                                fmt,
                                row,
                                &names[c],
                                format!("{x} is not a finite number"),
                            ))
                        }
                        Err(_) => {
                            return Err(bad(
                                path,
                                fmt,
                                row,
                                &names[c],
                                format!("`{f}` is not a number"),
                            ))
                        }
                    }
                }
                row += 1;
            }
            for (i, c) in cols.into_iter().enumerate() {
                each(i, c)?;
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::provenance::Provenance;
    use crate::{Column, Table};
    use std::io::Write;

    #[test]
    fn parquet_csv_and_gzip_give_the_same_columns_and_bad_cells_are_named() {
        let d = tempfile::tempdir().unwrap();
        let t = Table::new()
            .with("a", Column::F64(vec![1.0, 2.5, -3.0]))
            .with("b", Column::F64(vec![0.1, 0.2, 0.3]));
        let prov = Provenance::now("t", "0", vec![]);
        t.write(&d.path().join("x.parquet"), &prov).unwrap();
        t.write(&d.path().join("x.csv"), &prov).unwrap();
        let text = std::fs::read(d.path().join("x.csv")).unwrap();
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        gz.write_all(&text).unwrap();
        std::fs::write(d.path().join("x.csv.gz"), gz.finish().unwrap()).unwrap();
        for f in ["x.parquet", "x.csv", "x.csv.gz"] {
            let mut got = Vec::new();
            for_each_f64_column(&d.path().join(f), &["b".into(), "a".into()], |_, c| {
                got.push(c);
                Ok(())
            })
            .unwrap();
            assert_eq!(got, vec![vec![0.1, 0.2, 0.3], vec![1.0, 2.5, -3.0]], "{f}");
        }
        let e = for_each_f64_column(&d.path().join("x.csv"), &["c".into()], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing column `c`") && e.contains("a, b"),
            "{e}"
        );
        std::fs::write(d.path().join("y.csv"), "a,b\n1,2\n3,x\n").unwrap();
        let e = for_each_f64_column(&d.path().join("y.csv"), &["b".into()], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("row 2 (line 3), column `b`: `x` is not a number"),
            "{e}"
        );
        std::fs::write(d.path().join("z.csv"), "a,b\n1,2\nnan,3\n").unwrap();
        let e = for_each_f64_column(&d.path().join("z.csv"), &["a".into()], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("row 2 (line 3), column `a`") && e.contains("NaN"),
            "{e}"
        );
        let t = Table::new().with("a", Column::OptF64(vec![Some(1.0), None]));
        t.write(&d.path().join("n.parquet"), &prov).unwrap();
        let e = for_each_f64_column(&d.path().join("n.parquet"), &["a".into()], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2, column `a`: empty cell"), "{e}");
        // a NaN deep in a Parquet column, through the pieces reader: row named
        let mut v: Vec<f64> = (0..20_000).map(|i| i as f64).collect();
        v[12_345] = f64::NAN;
        let t = Table::new().with("a", Column::F64(v.clone()));
        t.write(&d.path().join("deep.parquet"), &prov).unwrap();
        let e = for_each_f64_column_batches(
            &d.path().join("deep.parquet"),
            &["a".into()],
            &mut Collect::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("row 12346, column `a`") && e.contains("NaN"),
            "{e}"
        );
        // the clean column comes back whole, in order, in pieces that join to it
        v[12_345] = 0.5;
        let t = Table::new().with("a", Column::F64(v.clone()));
        t.write(&d.path().join("clean.parquet"), &prov).unwrap();
        let mut got = Collect::default();
        for_each_f64_column_batches(&d.path().join("clean.parquet"), &["a".into()], &mut got)
            .unwrap();
        assert_eq!(got.columns, vec![v]);
    }

    /// The columns a sink was handed, joined, with a check that rows came in order.
    #[derive(Default)]
    struct Collect {
        columns: Vec<Vec<f64>>,
        rows: Vec<usize>,
        batches: usize,
    }

    impl ColumnSink for Collect {
        fn begin(&mut self, column: usize, rows: usize) -> Result<()> {
            assert_eq!(column, self.columns.len());
            self.columns.push(Vec::new());
            self.rows.push(rows);
            Ok(())
        }
        fn batch(&mut self, row0: usize, values: &[f64]) -> Result<()> {
            let c = self.columns.last_mut().unwrap();
            assert_eq!(row0, c.len(), "batches in order, each row once");
            c.extend_from_slice(values);
            self.batches += 1;
            Ok(())
        }
        fn end(&mut self) -> Result<()> {
            assert_eq!(
                self.columns.last().unwrap().len(),
                *self.rows.last().unwrap()
            );
            Ok(())
        }
    }

    #[test]
    fn row_groups_and_their_slices_come_back_in_order_and_bad_rows_are_named_from_the_start() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("t", "0", vec![]);
        // 600 000 rows: three row groups as written (262 144 rows each at most)
        let n = 600_000;
        let a: Vec<f64> = (0..n).map(|i| i as f64 * 0.5).collect();
        let b: Vec<f64> = (0..n).map(|i| (i % 7) as f64).collect();
        let p = d.path().join("long.parquet");
        Table::new()
            .with("a", Column::F64(a.clone()))
            .with("b", Column::F64(b.clone()))
            .write(&p, &prov)
            .unwrap();
        let meta = parquet_metadata(&p).unwrap();
        assert!(
            meta.row_groups.len() >= 3,
            "{} row groups",
            meta.row_groups.len()
        );
        let mut got = Collect::default();
        for_each_f64_column_batches(&p, &["b".into(), "a".into()], &mut got).unwrap();
        assert_eq!(got.columns, vec![b.clone(), a.clone()]);
        // slices of 100 000 rows inside the row groups
        let mut sliced = Collect::default();
        sliced.begin(0, n).unwrap();
        parquet_batches(&p, &meta, "a", 100_000, &mut sliced).unwrap();
        sliced.end().unwrap();
        assert_eq!(sliced.columns, vec![a.clone()]);
        assert_eq!(
            sliced.batches,
            3 + 3 + 1,
            "262 144, 262 144 and 75 712 rows in slices of 100 000"
        );
        // a NaN in the third row group, found in a slice: named by its row in the file
        let mut bad_a = a;
        bad_a[555_555] = f64::NAN;
        Table::new()
            .with("a", Column::F64(bad_a))
            .write(&p, &prov)
            .unwrap();
        let meta = parquet_metadata(&p).unwrap();
        let mut sink = Collect::default();
        sink.begin(0, n).unwrap();
        let e = parquet_batches(&p, &meta, "a", 100_000, &mut sink)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("row 555556, column `a`") && e.contains("NaN"),
            "{e}"
        );
        // an empty cell deep in the file
        let mut opt: Vec<Option<f64>> = (0..n).map(|i| Some(i as f64)).collect();
        opt[300_001] = None;
        Table::new()
            .with("a", Column::OptF64(opt))
            .write(&p, &prov)
            .unwrap();
        let e = for_each_f64_column_batches(&p, &["a".into()], &mut Collect::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 300002, column `a`: empty cell"), "{e}");
    }

    #[test]
    fn rows_of_several_columns_come_back_a_row_group_at_a_time_and_bad_cells_are_named() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("t", "0", vec![]);
        let n = 600_000;
        let a: Vec<f64> = (0..n).map(|i| i as f64 * 0.25).collect();
        let b: Vec<f64> = (0..n).map(|i| (i % 11) as f64).collect();
        let p = d.path().join("rows.parquet");
        let write = |a: &[f64], b: &[f64]| {
            Table::new()
                .with("a", Column::F64(a.to_vec()))
                .with("b", Column::F64(b.to_vec()))
                .write(&p, &prov)
                .unwrap()
        };
        write(&a, &b);
        assert_eq!(row_count(&p).unwrap(), Some(n));
        let (mut got_a, mut got_b, mut starts) = (Vec::new(), Vec::new(), Vec::new());
        for_each_row_batch(&p, &["b".into(), "a".into()], |row0, c| {
            assert_eq!(c[0].len(), c[1].len());
            starts.push(row0);
            got_b.extend_from_slice(&c[0]);
            got_a.extend_from_slice(&c[1]);
            Ok(())
        })
        .unwrap();
        assert_eq!((got_a, got_b), (a.clone(), b.clone()));
        assert_eq!(starts, vec![0, 262_144, 524_288], "one batch per row group");
        // a bad cell of the second column in the last row group: named by its row in the file
        let mut bad_b = b;
        bad_b[590_001] = f64::INFINITY;
        write(&a, &bad_b);
        let e = for_each_row_batch(&p, &["a".into(), "b".into()], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("row 590002, column `b`") && e.contains("inf"),
            "{e}"
        );
        let e = for_each_row_batch(&p, &["a".into(), "c".into()], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing column `c`"), "{e}");
    }

    #[test]
    fn the_first_non_finite_value_is_found_across_pieces() {
        let a: Vec<f64> = vec![1.0; 5000];
        let mut b: Vec<f64> = vec![2.0; 9000];
        assert_eq!(first_non_finite(&[&a, &b]), None);
        b[8191] = f64::INFINITY;
        b[8500] = f64::NAN;
        assert_eq!(
            first_non_finite(&[&a, &[], &b]),
            Some((5000 + 8191, f64::INFINITY))
        );
        assert_eq!(first_non_finite(&[&b[8300..]]).map(|(i, _)| i), Some(200));
    }
}
