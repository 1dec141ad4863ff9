//! Fast reading of numeric columns from long recordings (10⁷–10⁸ rows): Parquet with column
//! projection (one column at a time, so memory holds one column), CSV and CSV.gz streamed without
//! holding text. Every cell is checked: an empty cell, NaN, infinity or text is an error that names
//! the file, the row and the column.

use crate::table::{csv_reader, csv_record_error, Format};
use crate::{IoError, Result};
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

fn bad(path: &Path, fmt: Format, row: usize, col: &str, what: String) -> IoError {
    let r = match fmt {
        Format::Parquet => format!("row {}", row + 1),
        _ => format!("row {} (line {})", row + 1, row + 2),
    };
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
    let col = &df.columns()[0];
    let s = col.cast(&pl::DataType::Float64).map_err(|_| {
        IoError::content(
            path,
            format!("column `{name}` is not numeric ({})", col.dtype()),
        )
    })?;
    let ca = s.f64().map_err(|e| IoError::content(path, e.to_string()))?;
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

/// Read numeric columns, each handed to `each` as consecutive pieces (for Parquet the row groups
/// as decoded, without joining them: a caller that can work on pieces saves a copy of the
/// column). Every cell is checked as in [`for_each_f64_column`]; for Parquet, memory holds one
/// column at a time.
pub fn for_each_f64_column_pieces(
    path: &Path,
    names: &[String],
    mut each: impl FnMut(usize, &[&[f64]]) -> Result<()>,
) -> Result<()> {
    match Format::of(path)? {
        Format::Parquet => {
            let have = column_names(path)?;
            check_names(path, &have, names)?;
            for (i, n) in names.iter().enumerate() {
                with_parquet_column(path, n, |pieces| each(i, pieces))?;
            }
            Ok(())
        }
        _ => for_each_f64_column(path, names, |i, c| each(i, &[&c])),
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
        let e = for_each_f64_column_pieces(
            &d.path().join("deep.parquet"),
            &["a".into()],
            |_, _| Ok(()),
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
        let mut joined = Vec::new();
        for_each_f64_column_pieces(&d.path().join("clean.parquet"), &["a".into()], |_, p| {
            joined = p.concat();
            Ok(())
        })
        .unwrap();
        assert_eq!(joined, v);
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
