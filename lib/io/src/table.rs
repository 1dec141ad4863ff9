//! Tables: typed columns, read from and written to Parquet or CSV (the extension decides).

use crate::atomic::write_atomic;
use crate::parts::Sink;
use crate::provenance::Provenance;
use crate::{IoError, Result};
use polars::prelude as pl;
use polars::prelude::{NamedFrom, SerReader};
use std::path::Path;

/// A column of a table.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// numbers, none missing
    F64(Vec<f64>),
    /// numbers with empty cells
    OptF64(Vec<Option<f64>>),
    /// integers
    I64(Vec<i64>),
    /// text
    Str(Vec<String>),
    /// text with empty cells
    OptStr(Vec<Option<String>>),
    /// booleans
    Bool(Vec<bool>),
    /// cells as read from a CSV file, not yet typed (empty = absent)
    Raw(Vec<String>),
}

impl Column {
    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::OptF64(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::Str(v) => v.len(),
            Column::OptStr(v) => v.len(),
            Column::Bool(v) => v.len(),
            Column::Raw(v) => v.len(),
        }
    }
    /// Whether the column has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn cell(&self, i: usize) -> String {
        match self {
            Column::F64(v) => v[i].to_string(),
            Column::OptF64(v) => v[i].map(|x| x.to_string()).unwrap_or_default(),
            Column::I64(v) => v[i].to_string(),
            Column::Str(v) => v[i].clone(),
            Column::OptStr(v) => v[i].clone().unwrap_or_default(),
            Column::Bool(v) => v[i].to_string(),
            Column::Raw(v) => v[i].clone(),
        }
    }
}

/// Where a table came from (for error messages).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Apache Parquet
    Parquet,
    /// comma-separated values with a header line
    Csv,
    /// gzip-compressed CSV (`.csv.gz`), read only
    CsvGz,
}

impl Format {
    /// The format of a path, by extension.
    pub fn of(path: &Path) -> Result<Self> {
        if path
            .to_string_lossy()
            .to_ascii_lowercase()
            .ends_with(".csv.gz")
        {
            return Ok(Format::CsvGz);
        }
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("parquet") => Ok(Format::Parquet),
            Some("csv") => Ok(Format::Csv),
            _ => Err(IoError::content(
                path,
                "unsupported file type (the extension must be .parquet or .csv)",
            )),
        }
    }
}

/// A table: named, equally long columns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// column names
    pub names: Vec<String>,
    /// columns
    pub columns: Vec<Column>,
    /// the file it was read from
    pub source: Option<(String, Format)>,
    /// key-value metadata read from a Parquet file
    pub metadata: Vec<(String, String)>,
    /// every column of the file, where only some were read ([`Table::read_columns`])
    pub file_columns: Option<Vec<String>>,
}

impl Table {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a column (builder style).
    pub fn with(mut self, name: &str, col: Column) -> Self {
        self.push(name, col);
        self
    }

    /// Add a column.
    pub fn push(&mut self, name: &str, col: Column) {
        assert!(
            self.columns.is_empty() || self.columns[0].len() == col.len(),
            "column `{name}` has {} rows, the table {}",
            col.len(),
            self.nrows()
        );
        self.names.push(name.to_string());
        self.columns.push(col);
    }

    /// The table without the rows `drop` (0-based, sorted or not).
    pub fn without_rows(&self, drop: &[usize]) -> Table {
        let mut gone = vec![false; self.nrows()];
        for &i in drop {
            if i < gone.len() {
                gone[i] = true;
            }
        }
        fn keep<T: Clone>(v: &[T], gone: &[bool]) -> Vec<T> {
            v.iter()
                .zip(gone)
                .filter(|(_, g)| !**g)
                .map(|(x, _)| x.clone())
                .collect()
        }
        let columns = self
            .columns
            .iter()
            .map(|c| match c {
                Column::F64(v) => Column::F64(keep(v, &gone)),
                Column::OptF64(v) => Column::OptF64(keep(v, &gone)),
                Column::I64(v) => Column::I64(keep(v, &gone)),
                Column::Str(v) => Column::Str(keep(v, &gone)),
                Column::OptStr(v) => Column::OptStr(keep(v, &gone)),
                Column::Bool(v) => Column::Bool(keep(v, &gone)),
                Column::Raw(v) => Column::Raw(keep(v, &gone)),
            })
            .collect();
        Table {
            names: self.names.clone(),
            columns,
            source: self.source.clone(),
            metadata: self.metadata.clone(),
            file_columns: self.file_columns.clone(),
        }
    }

    /// Each column's kind as Parquet stores it, in order (floats with and without empty cells
    /// are one kind, as are texts).
    fn kinds(&self) -> Vec<StoredKind> {
        self.columns
            .iter()
            .map(|c| match c {
                Column::F64(_) | Column::OptF64(_) => StoredKind::Float,
                Column::I64(_) => StoredKind::Int,
                Column::Str(_) | Column::OptStr(_) => StoredKind::Text,
                Column::Bool(_) => StoredKind::Bool,
                Column::Raw(_) => StoredKind::Raw,
            })
            .collect()
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.columns.first().map(|c| c.len()).unwrap_or(0)
    }

    /// Whether a column exists.
    pub fn has(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    /// A column by name.
    pub fn column(&self, name: &str) -> Result<&Column> {
        match self.names.iter().position(|n| n == name) {
            Some(i) => Ok(&self.columns[i]),
            None => Err(self.err(format!(
                "missing column `{name}` (columns: {})",
                self.file_columns.as_ref().unwrap_or(&self.names).join(", ")
            ))),
        }
    }

    fn path_str(&self) -> String {
        self.source
            .as_ref()
            .map(|s| s.0.clone())
            .unwrap_or_else(|| "<table>".into())
    }

    fn err(&self, message: String) -> IoError {
        IoError::Content {
            path: self.path_str(),
            message,
        }
    }

    /// "row N (line L)" for CSV, "row N" for Parquet; N is 1-based over the data rows.
    fn row_ref(&self, i: usize) -> String {
        match self.source {
            Some((_, Format::Csv | Format::CsvGz)) => format!("row {} (line {})", i + 1, i + 2),
            _ => format!("row {}", i + 1),
        }
    }

    fn cell_err(&self, i: usize, name: &str, what: String) -> IoError {
        self.err(format!("{}, column `{name}`: {what}", self.row_ref(i)))
    }

    /// Optional numbers: empty cells are `None`; NaN, infinities and text are errors.
    pub fn opt_f64s(&self, name: &str) -> Result<Vec<Option<f64>>> {
        let check = |i: usize, x: f64| -> Result<f64> {
            if x.is_finite() {
                Ok(x)
            } else {
                Err(self.cell_err(i, name, format!("{x} is not a finite number")))
            }
        };
        match self.column(name)? {
            Column::F64(v) => v
                .iter()
                .enumerate()
                .map(|(i, &x)| check(i, x).map(Some))
                .collect(),
            Column::OptF64(v) => v
                .iter()
                .enumerate()
                .map(|(i, x)| x.map(|x| check(i, x)).transpose())
                .collect(),
            Column::I64(v) => Ok(v.iter().map(|&x| Some(x as f64)).collect()),
            Column::Raw(v) => v
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let s = s.trim();
                    if s.is_empty() {
                        return Ok(None);
                    }
                    match s.parse::<f64>() {
                        Ok(x) => check(i, x).map(Some),
                        Err(_) => Err(self.cell_err(i, name, format!("`{s}` is not a number"))),
                    }
                })
                .collect(),
            _ => Err(self.err(format!("column `{name}` holds text, not numbers"))),
        }
    }

    /// Numbers where NaN and empty cells are allowed (both read as NaN, for the caller to count);
    /// text is still an error.
    pub fn f64s_with_nan(&self, name: &str) -> Result<Vec<f64>> {
        match self.column(name)? {
            Column::F64(v) => Ok(v.clone()),
            Column::OptF64(v) => Ok(v.iter().map(|x| x.unwrap_or(f64::NAN)).collect()),
            Column::I64(v) => Ok(v.iter().map(|&x| x as f64).collect()),
            Column::Raw(v) => v
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let s = s.trim();
                    if s.is_empty() {
                        return Ok(f64::NAN);
                    }
                    s.parse::<f64>()
                        .map_err(|_| self.cell_err(i, name, format!("`{s}` is not a number")))
                })
                .collect(),
            _ => Err(self.err(format!("column `{name}` holds text, not numbers"))),
        }
    }

    /// As [`Table::f64s_with_nan`], the column taken out of the table (no copy of a float
    /// column; asking for it again is a missing column).
    pub fn take_f64s_with_nan(&mut self, name: &str) -> Result<Vec<f64>> {
        let v = match self.column(name)? {
            Column::F64(_) => Vec::new(),
            _ => self.f64s_with_nan(name)?,
        };
        Ok(self.take_converted(name, v))
    }

    /// Remove the column `name` (known to exist): its floats if it holds them, else `converted`.
    fn take_converted(&mut self, name: &str, converted: Vec<f64>) -> Vec<f64> {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .expect("the caller found it");
        self.names.remove(i);
        match self.columns.remove(i) {
            Column::F64(taken) => taken,
            _ => converted,
        }
    }

    /// As [`Table::f64s`], the column taken out of the table: a float column moves, no copy of a
    /// 10-hour stream.
    pub fn take_f64s(&mut self, name: &str) -> Result<Vec<f64>> {
        // checked in place (every cell present and finite), converted only if not floats
        let v = match self.f64s_cow(name)? {
            std::borrow::Cow::Borrowed(_) => Vec::new(),
            std::borrow::Cow::Owned(v) => v,
        };
        Ok(self.take_converted(name, v))
    }

    /// As [`Table::f64s`], borrowed where the column already holds floats (no copy of a 10-hour
    /// stream), else converted.
    pub fn f64s_cow(&self, name: &str) -> Result<std::borrow::Cow<'_, [f64]>> {
        match self.column(name)? {
            Column::F64(v) => match v.iter().position(|x| !x.is_finite()) {
                Some(i) => Err(self.cell_err(i, name, format!("{} is not a finite number", v[i]))),
                None => Ok(std::borrow::Cow::Borrowed(v.as_slice())),
            },
            _ => self.f64s(name).map(std::borrow::Cow::Owned),
        }
    }

    /// Numbers, every cell present and finite.
    pub fn f64s(&self, name: &str) -> Result<Vec<f64>> {
        // a float column straight (one copy; the general path builds the options first)
        if let Ok(Column::F64(_)) = self.column(name) {
            return self.f64s_cow(name).map(|v| v.into_owned());
        }
        let v = self.opt_f64s(name)?;
        v.iter()
            .enumerate()
            .map(|(i, x)| x.ok_or_else(|| self.cell_err(i, name, "empty cell".into())))
            .collect()
    }

    /// Integers, every cell present.
    pub fn i64s(&self, name: &str) -> Result<Vec<i64>> {
        match self.column(name)? {
            Column::I64(v) => Ok(v.clone()),
            Column::Raw(v) => v
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let s = s.trim();
                    if s.is_empty() {
                        return Err(self.cell_err(i, name, "empty cell".into()));
                    }
                    s.parse::<i64>()
                        .map_err(|_| self.cell_err(i, name, format!("`{s}` is not an integer")))
                })
                .collect(),
            Column::F64(v) => v
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    if x.fract() == 0.0 && x.is_finite() {
                        Ok(x as i64)
                    } else {
                        Err(self.cell_err(i, name, format!("{x} is not an integer")))
                    }
                })
                .collect(),
            _ => Err(self.err(format!("column `{name}` does not hold integers"))),
        }
    }

    /// Optional text: empty cells are `None`.
    pub fn opt_strs(&self, name: &str) -> Result<Vec<Option<String>>> {
        Ok(match self.column(name)? {
            Column::Str(v) => v.iter().map(|s| Some(s.clone())).collect(),
            Column::OptStr(v) => v.clone(),
            Column::Raw(v) => v
                .iter()
                .map(|s| if s.is_empty() { None } else { Some(s.clone()) })
                .collect(),
            c => (0..c.len()).map(|i| Some(c.cell(i))).collect(),
        })
    }

    /// Text, every cell present.
    pub fn strs(&self, name: &str) -> Result<Vec<String>> {
        let v = self.opt_strs(name)?;
        v.into_iter()
            .enumerate()
            .map(|(i, x)| x.ok_or_else(|| self.cell_err(i, name, "empty cell".into())))
            .collect()
    }

    /// Read a table; the extension decides the format.
    pub fn read(path: &Path) -> Result<Table> {
        Self::read_projected(path, None)
    }

    /// Read only the columns `wanted` of a table (those it has: asking for an absent one later
    /// gives the usual error). Parquet reads no other column; CSV is parsed whole, then cut.
    pub fn read_columns(path: &Path, wanted: &[&str]) -> Result<Table> {
        Self::read_projected(path, Some(wanted))
    }

    fn read_projected(path: &Path, wanted: Option<&[&str]>) -> Result<Table> {
        let fmt = Format::of(path)?;
        if !path.exists() {
            return Err(IoError::content(path, "no such file"));
        }
        let mut t = match fmt {
            Format::Csv | Format::CsvGz => {
                let all = read_csv(path, fmt)?;
                match wanted {
                    Some(w) => all.keep(w),
                    None => all,
                }
            }
            Format::Parquet => crate::guard::no_panic(path, || read_parquet(path, wanted))?,
        };
        t.source = Some((path.display().to_string(), fmt));
        Ok(t)
    }

    /// The table with only the columns named in `wanted` (in the table's order).
    fn keep(self, wanted: &[&str]) -> Table {
        let mut t = Table::new();
        t.metadata = self.metadata;
        t.file_columns = Some(self.names.clone());
        for (n, c) in self.names.into_iter().zip(self.columns) {
            if wanted.contains(&n.as_str()) {
                t.push(&n, c);
            }
        }
        t
    }

    /// Write the table atomically; the extension decides the format. Parquet files carry the
    /// provenance as key-value metadata.
    pub fn write(&self, path: &Path, prov: &Provenance) -> Result<()> {
        let fmt = Format::of(path)?;
        write_atomic(path, |tmp| match fmt {
            Format::Csv => write_csv(self, tmp),
            Format::CsvGz => Err(no_csv_gz(path)),
            Format::Parquet => write_parquet(self, tmp, prov),
        })
    }
}

pub(crate) fn no_csv_gz(path: &Path) -> IoError {
    IoError::content(
        path,
        "writing .csv.gz is not supported (use .csv or .parquet)",
    )
}

/// The error of a malformed CSV record at data row `row` (0-based), naming row and line.
pub(crate) fn csv_record_error(path: &Path, row: usize, e: &csv::Error) -> IoError {
    let msg = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!(
                "row {} (line {}): {len} fields, but the header has {expected_len}",
                row + 1,
                row + 2
            )
        }
        _ => format!("row {} (line {}): {e}", row + 1, row + 2),
    };
    IoError::content(path, msg)
}

/// A CSV reader over a plain or gzip-compressed file.
pub fn csv_reader(path: &Path, fmt: Format) -> Result<csv::Reader<Box<dyn std::io::Read>>> {
    let f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let r: Box<dyn std::io::Read> = match fmt {
        Format::CsvGz => Box::new(flate2::read::MultiGzDecoder::new(
            std::io::BufReader::with_capacity(1 << 20, f),
        )),
        _ => Box::new(std::io::BufReader::with_capacity(1 << 20, f)),
    };
    Ok(csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .from_reader(r))
}

fn read_csv(path: &Path, fmt: Format) -> Result<Table> {
    let mut rdr = csv_reader(path, fmt)?;
    let headers: Vec<String> = rdr
        .headers()
        .map_err(|e| IoError::content(path, e.to_string()))?
        .iter()
        .map(|s| s.trim().to_string())
        .collect();
    if headers.is_empty() || (headers.len() == 1 && headers[0].is_empty()) {
        return Err(IoError::content(path, "empty file (no header line)"));
    }
    let mut seen = std::collections::HashSet::new();
    for h in &headers {
        if !seen.insert(h) {
            return Err(IoError::content(
                path,
                format!("line 1: column `{h}` appears twice"),
            ));
        }
    }
    let mut cols: Vec<Vec<String>> = vec![Vec::new(); headers.len()];
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| csv_record_error(path, i, &e))?;
        for (c, f) in rec.iter().enumerate() {
            cols[c].push(f.to_string());
        }
    }
    let mut t = Table::new();
    for (h, c) in headers.iter().zip(cols) {
        t.push(h, Column::Raw(c));
    }
    Ok(t)
}

fn write_csv(t: &Table, path: &Path) -> Result<()> {
    let mut w = csv_writer(path)?;
    write_csv_rows(&mut w, t, 0..t.nrows(), true, path)?;
    w.flush().map_err(|e| IoError::os(path, e))?;
    Ok(())
}

pub(crate) fn csv_writer(path: &Path) -> Result<csv::Writer<std::fs::File>> {
    csv::WriterBuilder::new()
        .from_path(path)
        .map_err(|e| IoError::content(path, e.to_string()))
}

/// Rows `rows` of `t` (after its header when `header`).
pub(crate) fn write_csv_rows(
    w: &mut csv::Writer<std::fs::File>,
    t: &Table,
    rows: std::ops::Range<usize>,
    header: bool,
    path: &Path,
) -> Result<()> {
    let bad = |e: csv::Error| IoError::content(path, e.to_string());
    if header {
        w.write_record(&t.names).map_err(bad)?;
    }
    let mut row: Vec<String> = vec![String::new(); t.columns.len()];
    for i in rows {
        for (c, col) in t.columns.iter().enumerate() {
            row[c] = col.cell(i);
        }
        w.write_record(&row).map_err(bad)?;
    }
    Ok(())
}

/// Rows of a Parquet row group (polars' own default): the file is written one row group at a
/// time, so only one group's copy of the columns exists beside the table (a 10-hour track held a
/// second full copy, about 1.5 GB).
pub const ROW_GROUP: usize = 512 * 512;

/// Rows `r` of column `c` as a polars column.
fn to_polars(name: &str, c: &Column, r: std::ops::Range<usize>) -> pl::Column {
    let n: pl::PlSmallStr = name.into();
    let s = match c {
        Column::F64(v) => pl::Series::new(n, &v[r]),
        Column::OptF64(v) => pl::Series::new(n, &v[r]),
        Column::I64(v) => pl::Series::new(n, &v[r]),
        Column::Str(v) => pl::Series::new(n, &v[r]),
        Column::OptStr(v) => pl::Series::new(n, &v[r]),
        Column::Bool(v) => pl::Series::new(n, &v[r]),
        Column::Raw(v) => pl::Series::new(n, &v[r]),
    };
    s.into()
}

/// Column `c` as a polars column, its numbers moved rather than copied.
fn into_polars(name: &str, c: Column) -> pl::Column {
    let n: pl::PlSmallStr = name.into();
    let s = match c {
        Column::F64(v) => pl::Series::from(pl::Float64Chunked::from_vec(n, v)),
        Column::I64(v) => pl::Series::from(pl::Int64Chunked::from_vec(n, v)),
        other => return to_polars(name, &other, 0..other.len()),
    };
    s.into()
}

/// The whole table as a polars frame, its number columns moved into it (no copy of them, no
/// fresh pages for one).
pub(crate) fn frame_owned(t: Table, path: &Path) -> Result<pl::DataFrame> {
    let n = t.nrows();
    let cols: Vec<pl::Column> = t
        .names
        .iter()
        .zip(t.columns)
        .map(|(name, c)| into_polars(name, c))
        .collect();
    pl::DataFrame::new(n, cols).map_err(|e| IoError::content(path, e.to_string()))
}

/// Rows `r` of the table as a polars frame.
pub(crate) fn frame(t: &Table, r: std::ops::Range<usize>, path: &Path) -> Result<pl::DataFrame> {
    let cols: Vec<pl::Column> = t
        .names
        .iter()
        .zip(&t.columns)
        .map(|(n, c)| to_polars(n, c, r.clone()))
        .collect();
    pl::DataFrame::new(r.len(), cols).map_err(|e| IoError::content(path, e.to_string()))
}

fn write_parquet(t: &Table, path: &Path, prov: &Provenance) -> Result<()> {
    let mut sink = Sink::parquet(path, prov);
    for r in row_groups(t.nrows()) {
        sink.push_rows(t, r)?;
    }
    sink.finish()
}

/// The row ranges of a table's row groups (one empty range for an empty table).
pub(crate) fn row_groups(nrows: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..nrows.max(1))
        .step_by(ROW_GROUP)
        .map(move |a| a..(a + ROW_GROUP).min(nrows))
}

/// A Parquet file as a table (with `wanted`, only those of its columns). Each polars column is
/// dropped as soon as it is converted, so memory holds the table about once, not twice.
fn read_parquet(path: &Path, wanted: Option<&[&str]>) -> Result<Table> {
    read_parquet_rows(path, wanted, None)
}

/// As [`read_parquet`], only the rows [start, start + len) with `rows`.
fn read_parquet_rows(
    path: &Path,
    wanted: Option<&[&str]>,
    rows: Option<(usize, usize)>,
) -> Result<Table> {
    let bad =
        |e: pl::PolarsError| IoError::content(path, format!("not a readable Parquet file: {e}"));
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let mut reader = pl::ParquetReader::new(file).with_slice(rows);
    let metadata = reader
        .get_metadata()
        .ok()
        .and_then(|m| m.key_value_metadata().clone())
        .map(|kv| {
            kv.into_iter()
                .map(|k| (k.key, k.value.unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    let mut file_columns = None;
    if let Some(w) = wanted {
        let all: Vec<String> = reader
            .schema()
            .map_err(bad)?
            .iter_names()
            .map(|n| n.to_string())
            .collect();
        let names = all.iter().filter(|n| w.contains(&n.as_str())).cloned();
        reader = reader.with_columns(Some(names.collect()));
        file_columns = Some(all);
    }
    let df = reader.finish().map_err(bad)?;
    let mut t = table_of(df, path)?;
    t.file_columns = file_columns;
    t.metadata = metadata;
    Ok(t)
}

/// The rows of a Parquet file.
fn parquet_rows(path: &Path) -> Result<usize> {
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    pl::ParquetReader::new(file)
        .num_rows()
        .map_err(|e| IoError::content(path, format!("not a readable Parquet file: {e}")))
}

/// Copy a Parquet table to `dst` a row group at a time: each slice of the rows is read as
/// [`Table::read`] reads the file, changed by `each`, written and dropped, so memory holds one row
/// group, never the table. The file written is the one `Table::read(src)`, changed and written,
/// would give (the same row groups), provided `each` keeps the rows and the columns' kinds.
pub fn rewrite_parquet(
    src: &Path,
    dst: &Path,
    prov: &Provenance,
    mut each: impl FnMut(&mut Table) -> Result<()>,
) -> Result<()> {
    let n = crate::guard::no_panic(src, || parquet_rows(src))?;
    let mut slice = |start: usize| -> Result<Table> {
        let rows = Some((start, ROW_GROUP.min(n - start)));
        let mut t = crate::guard::no_panic(src, || read_parquet_rows(src, None, rows))?;
        t.source = Some((src.display().to_string(), Format::Parquet));
        each(&mut t)?;
        Ok(t)
    };
    write_atomic(dst, |tmp| {
        let first = slice(0)?;
        let kinds = first.kinds();
        let mut sink = Sink::open(dst, tmp, prov)?;
        sink.push_owned(first)?;
        for start in (ROW_GROUP..n).step_by(ROW_GROUP) {
            let t = slice(start)?;
            if let Some(c) = (0..kinds.len()).find(|&c| t.kinds()[c] != kinds[c]) {
                return Err(IoError::content(src, format!("column `{}` holds another kind of value from row {} on than before (a null in an integer column?); it cannot be copied a row group at a time", t.names[c], start + 1)));
            }
            sink.push_owned(t)?;
        }
        sink.finish()
    })
}

/// How a column is stored in Parquet: [`rewrite_parquet`] needs the same in every row group.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StoredKind {
    Float,
    Int,
    Text,
    Bool,
    Raw,
}

/// A polars frame as a table, each polars column dropped as soon as it is converted.
fn table_of(df: pl::DataFrame, path: &Path) -> Result<Table> {
    let bad =
        |e: pl::PolarsError| IoError::content(path, format!("not a readable Parquet file: {e}"));
    let mut t = Table::new();
    for col in df.into_columns() {
        let name = col.name().to_string();
        let c = match col.dtype() {
            pl::DataType::Float64 | pl::DataType::Float32 => {
                let s = col.cast(&pl::DataType::Float64).map_err(bad)?;
                let ca = s.f64().map_err(bad)?;
                if ca.null_count() == 0 {
                    Column::F64(ca.into_no_null_iter().collect())
                } else {
                    Column::OptF64(
                        ca.downcast_iter()
                            .flat_map(|a| a.iter().map(|x| x.copied()))
                            .collect(),
                    )
                }
            }
            pl::DataType::Int64
            | pl::DataType::Int32
            | pl::DataType::Int16
            | pl::DataType::Int8
            | pl::DataType::UInt32
            | pl::DataType::UInt16
            | pl::DataType::UInt8 => {
                let s = col.cast(&pl::DataType::Int64).map_err(bad)?;
                let ca = s.i64().map_err(bad)?;
                if ca.null_count() == 0 {
                    Column::I64(ca.into_no_null_iter().collect())
                } else {
                    Column::OptF64(
                        ca.downcast_iter()
                            .flat_map(|a| a.iter().map(|x| x.map(|v| *v as f64)))
                            .collect(),
                    )
                }
            }
            pl::DataType::Boolean => {
                let ca = col.bool().map_err(bad)?;
                Column::Bool(
                    ca.downcast_iter()
                        .flat_map(|a| a.iter().map(|x| x.unwrap_or(false)))
                        .collect(),
                )
            }
            pl::DataType::String => {
                let ca = col.str().map_err(bad)?;
                if ca.null_count() == 0 {
                    Column::Str(
                        ca.downcast_iter()
                            .flat_map(|a| a.iter().map(|x| x.unwrap_or_default().to_string()))
                            .collect(),
                    )
                } else {
                    Column::OptStr(
                        ca.downcast_iter()
                            .flat_map(|a| a.iter().map(|x| x.map(|s| s.to_string())))
                            .collect(),
                    )
                }
            }
            other => {
                return Err(IoError::content(
                    path,
                    format!("column `{name}` has unsupported type {other}"),
                ))
            }
        };
        t.push(&name, c);
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new()
            .with("t", Column::F64(vec![0.0, 0.005, 1.0 / 3.0]))
            .with("slot", Column::I64(vec![1_234_567, 1_234_568, -3]))
            .with(
                "tag",
                Column::Str(vec!["t1".into(), "t2".into(), "t3".into()]),
            )
            .with(
                "tdoa",
                Column::OptF64(vec![None, Some(0.125), Some(-1e-12)]),
            )
            .with(
                "ref",
                Column::OptStr(vec![None, Some("u1".into()), Some("u2".into())]),
            )
    }

    #[test]
    fn a_taken_column_leaves_the_table_and_an_empty_cell_is_named() {
        let mut t = Table::new()
            .with("t", Column::F64(vec![0.0, 0.5, 1.0]))
            .with("p", Column::OptF64(vec![Some(1.0), None, Some(3.0)]))
            .with("n", Column::I64(vec![4, 5, 6]));
        assert_eq!(t.take_f64s("t").unwrap(), vec![0.0, 0.5, 1.0]);
        assert!(!t.has("t") && t.has("p"));
        let e = t.take_f64s("p").unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains("`p`"), "{e}");
        assert!(t.has("p"), "a column that fails stays");
        assert_eq!(t.take_f64s("n").unwrap(), vec![4.0, 5.0, 6.0]);
        assert!(t.take_f64s("n").is_err());
        let mut t = Table::new().with("g", Column::F64(vec![0.1, f64::NAN]));
        let e = t.take_f64s("g").unwrap_err().to_string();
        assert!(e.contains("row 2"), "{e}");
        assert!(e.contains("not a finite number"), "{e}");
    }

    #[test]
    fn round_trip_csv_and_parquet_exactly() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("test", "0", vec!["x".into()]);
        for ext in ["csv", "parquet"] {
            let p = d.path().join(format!("a.{ext}"));
            sample().write(&p, &prov).unwrap();
            let back = Table::read(&p).unwrap();
            assert_eq!(
                back.f64s("t").unwrap(),
                vec![0.0, 0.005, 1.0 / 3.0],
                "{ext}"
            );
            assert_eq!(back.i64s("slot").unwrap(), vec![1_234_567, 1_234_568, -3]);
            assert_eq!(back.strs("tag").unwrap(), vec!["t1", "t2", "t3"]);
            assert_eq!(
                back.opt_f64s("tdoa").unwrap(),
                vec![None, Some(0.125), Some(-1e-12)]
            );
            assert_eq!(
                back.opt_strs("ref").unwrap(),
                vec![None, Some("u1".to_string()), Some("u2".to_string())]
            );
            if ext == "parquet" {
                assert!(back
                    .metadata
                    .iter()
                    .any(|(k, v)| k == "nlos.tool" && v == "test"));
                assert!(back.metadata.iter().any(|(k, _)| k == "nlos.created"));
            }
        }
    }

    #[test]
    fn read_columns_reads_only_those_and_names_every_column_of_the_file() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("test", "0", vec![]);
        for ext in ["csv", "parquet"] {
            let p = d.path().join(format!("a.{ext}"));
            sample().write(&p, &prov).unwrap();
            let all = Table::read(&p).unwrap();
            let some = Table::read_columns(&p, &["tdoa", "t", "absent"]).unwrap();
            assert_eq!(some.names, vec!["t", "tdoa"], "{ext}: in the file's order");
            assert_eq!(some.column("t").unwrap(), all.column("t").unwrap());
            assert_eq!(some.column("tdoa").unwrap(), all.column("tdoa").unwrap());
            let e = some.f64s("slot").unwrap_err().to_string();
            assert!(
                e.contains("missing column `slot` (columns: t, slot, tag, tdoa, ref)"),
                "{ext}: {e}"
            );
            assert!(some.f64s("absent").is_err());
            // a taken column is the column, and gone from the table
            let mut some = some;
            let want = all.f64s_with_nan("tdoa").unwrap();
            let got = some.take_f64s_with_nan("tdoa").unwrap();
            assert_eq!(format!("{got:?}"), format!("{want:?}"), "{ext}");
            assert_eq!(some.names, vec!["t"]);
            assert!(some.take_f64s_with_nan("tdoa").is_err());
            let t = all.f64s("t").unwrap();
            assert_eq!(&*some.f64s_cow("t").unwrap(), t.as_slice());
            assert_eq!(
                matches!(some.f64s_cow("t").unwrap(), std::borrow::Cow::Borrowed(_)),
                ext == "parquet",
                "{ext}: a float column is lent, CSV text is converted"
            );
            assert_eq!(some.take_f64s_with_nan("t").unwrap(), t);
        }
    }

    #[test]
    fn a_table_rewritten_a_row_group_at_a_time_equals_the_one_read_changed_and_written() {
        let d = tempfile::tempdir().unwrap();
        let prov = Provenance::now("test", "0", vec![]);
        let n = 2 * ROW_GROUP + 1234;
        let src = d.path().join("src.parquet");
        let mut pressure: Vec<Option<f64>> = (0..n).map(|i| Some(i as f64 * 0.25)).collect();
        pressure[ROW_GROUP + 7] = None;
        Table::new()
            .with("t", Column::F64((0..n).map(|i| i as f64 / 200.0).collect()))
            .with("pressure", Column::OptF64(pressure))
            .with("slot", Column::I64((0..n as i64).collect()))
            .write(&src, &prov)
            .unwrap();
        let double = |t: &mut Table| -> Result<()> {
            let v = t.f64s("t")?.iter().map(|x| 2.0 * x).collect();
            t.columns[0] = Column::F64(v);
            Ok(())
        };
        let (whole, rows) = (
            d.path().join("whole.parquet"),
            d.path().join("rows.parquet"),
        );
        let mut all = Table::read(&src).unwrap();
        double(&mut all).unwrap();
        all.write(&whole, &prov).unwrap();
        let mut calls = 0;
        rewrite_parquet(&src, &rows, &prov, |t| {
            calls += 1;
            double(t)
        })
        .unwrap();
        assert_eq!(calls, 3, "one call per row group");
        let (a, b) = (Table::read(&whole).unwrap(), Table::read(&rows).unwrap());
        assert_eq!(a.names, b.names);
        assert_eq!(a.f64s("t").unwrap(), b.f64s("t").unwrap());
        assert_eq!(a.i64s("slot").unwrap(), b.i64s("slot").unwrap());
        assert_eq!(
            a.opt_f64s("pressure").unwrap(),
            b.opt_f64s("pressure").unwrap()
        );
        // an integer column with an empty cell in a later row group cannot keep its kind
        let mut slot: Vec<Option<f64>> = (0..n).map(|i| Some(i as f64)).collect();
        slot[ROW_GROUP + 3] = None;
        let ints = d.path().join("ints.parquet");
        let s = pl::Series::new(
            "slot".into(),
            (0..n)
                .map(|i| slot[i].map(|x| x as i64))
                .collect::<Vec<_>>(),
        );
        let mut df = pl::DataFrame::new(n, vec![s.into()]).unwrap();
        pl::ParquetWriter::new(std::fs::File::create(&ints).unwrap())
            .with_row_group_size(Some(ROW_GROUP))
            .finish(&mut df)
            .unwrap();
        let e = rewrite_parquet(&ints, &d.path().join("x.parquet"), &prov, |_| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("column `slot`") && e.contains("row 262145"),
            "{e}"
        );
        assert!(!d.path().join("x.parquet").exists(), "nothing written");
        // a table of one row group: the bytes Table::read, changed and written, give
        let small = d.path().join("small.parquet");
        Table::new()
            .with(
                "t",
                Column::F64((0..1000).map(|i| i as f64 / 200.0).collect()),
            )
            .write(&small, &prov)
            .unwrap();
        let mut all = Table::read(&small).unwrap();
        double(&mut all).unwrap();
        all.write(&whole, &prov).unwrap();
        rewrite_parquet(&small, &rows, &prov, double).unwrap();
        assert_eq!(
            std::fs::read(&whole).unwrap(),
            std::fs::read(&rows).unwrap()
        );
    }

    #[test]
    fn bad_cells_name_file_row_and_column() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("bad.csv");
        std::fs::write(&p, "t,x\n0,1\n0.1,abc\n0.2,NaN\n0.3,\n").unwrap();
        let t = Table::read(&p).unwrap();
        let e = t.f64s("x").unwrap_err().to_string();
        assert!(
            e.contains("bad.csv")
                && e.contains("row 2 (line 3)")
                && e.contains("column `x`")
                && e.contains("abc"),
            "{e}"
        );
        let e = t.f64s("y").unwrap_err().to_string();
        assert!(e.contains("missing column `y`"), "{e}");
        std::fs::write(&p, "t,x\n0,1\n0.2,NaN\n").unwrap();
        let e = Table::read(&p).unwrap().f64s("x").unwrap_err().to_string();
        assert!(e.contains("row 2 (line 3)") && e.contains("NaN"), "{e}");
        std::fs::write(&p, "t,x\n0,1\n0.3,\n").unwrap();
        let e = Table::read(&p).unwrap().f64s("x").unwrap_err().to_string();
        assert!(e.contains("empty cell"), "{e}");
        std::fs::write(&p, "t,x\n0,1\n0.3,2,5\n").unwrap();
        let e = Table::read(&p).unwrap_err().to_string();
        assert!(
            e.contains("row 2 (line 3)") && e.contains("3 fields"),
            "{e}"
        );
        std::fs::write(&p, "").unwrap();
        let e = Table::read(&p).unwrap_err().to_string();
        assert!(e.contains("empty file"), "{e}");
        let e = Table::read(&d.path().join("nope.parquet"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("nope.parquet") && e.contains("no such file"),
            "{e}"
        );
        let e = Table::read(&d.path().join("x.txt"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(".parquet or .csv"), "{e}");
        std::fs::write(d.path().join("junk.parquet"), "not parquet").unwrap();
        let e = Table::read(&d.path().join("junk.parquet"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("junk.parquet"), "{e}");
    }
}
