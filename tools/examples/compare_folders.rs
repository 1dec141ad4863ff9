//! Compare every table of two run folders (a `make demo` before and after a refactoring):
//! numbers to a relative tolerance, text exactly, `summary.csv` files cell by cell as printed.
//! Prints one line per differing file and exits 1 if any differs (pipelines/compare-demo.sh).
//!
//! Usage: compare_folders A B [--rel 1e-9]

use nlos_io::table::{Column, Table};
use std::path::{Path, PathBuf};

/// One cell as the comparison sees it.
enum Cell {
    Num(f64),
    Text(String),
}

fn cells(col: &Column, exact: bool) -> Vec<Cell> {
    let text = |s: &str| match s.trim().parse::<f64>() {
        Ok(v) if !exact => Cell::Num(v),
        _ => Cell::Text(s.to_string()),
    };
    match col {
        Column::F64(v) => v.iter().map(|&x| Cell::Num(x)).collect(),
        Column::OptF64(v) => v.iter().map(|x| Cell::Num(x.unwrap_or(f64::NAN))).collect(),
        Column::I64(v) => v.iter().map(|&x| Cell::Num(x as f64)).collect(),
        Column::Bool(v) => v.iter().map(|x| Cell::Text(x.to_string())).collect(),
        Column::Str(v) | Column::Raw(v) => v.iter().map(|s| text(s)).collect(),
        Column::OptStr(v) => v.iter().map(|s| text(s.as_deref().unwrap_or(""))).collect(),
    }
}

/// The worst relative difference of two cells (0 when equal, infinite when incomparable).
fn cell_diff(a: &Cell, b: &Cell) -> f64 {
    match (a, b) {
        (Cell::Num(x), Cell::Num(y)) if x.is_nan() && y.is_nan() => 0.0,
        (Cell::Num(x), Cell::Num(y)) if x == y => 0.0,
        (Cell::Num(x), Cell::Num(y)) => (x - y).abs() / x.abs().max(y.abs()).max(1e-300),
        (Cell::Text(x), Cell::Text(y)) if x == y => 0.0,
        _ => f64::INFINITY,
    }
}

/// `None` when the tables agree within `rel`, else what differs.
fn table_diff(a: &Table, b: &Table, rel: f64, exact: bool) -> Option<String> {
    if a.names != b.names {
        return Some(format!("columns {:?} vs {:?}", a.names, b.names));
    }
    if a.nrows() != b.nrows() {
        return Some(format!("{} rows vs {}", a.nrows(), b.nrows()));
    }
    let mut worst = (0.0, String::new(), 0);
    for name in &a.names {
        let (ca, cb) = (a.column(name).ok()?, b.column(name).ok()?);
        for (i, (x, y)) in cells(ca, exact)
            .iter()
            .zip(cells(cb, exact).iter())
            .enumerate()
        {
            let d = cell_diff(x, y);
            if d > worst.0 {
                worst = (d, name.clone(), i);
            }
        }
    }
    (worst.0 > rel).then(|| {
        format!(
            "column {} row {}: relative difference {:.3e}",
            worst.1, worst.2, worst.0
        )
    })
}

fn tables_under(root: &Path, dir: &Path, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with('.') {
            continue;
        }
        if p.is_dir() {
            tables_under(root, &p, found);
        } else if name.ends_with(".parquet") || name.ends_with(".csv") {
            found.push(p.strip_prefix(root).unwrap_or(&p).to_path_buf());
        }
    }
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: compare_folders A B [--rel 1e-9]");
        return std::process::ExitCode::from(2);
    }
    let rel = match args.iter().position(|a| a == "--rel") {
        Some(i) => args.get(i + 1).and_then(|s| s.parse().ok()).unwrap_or(1e-9),
        None => 1e-9,
    };
    let (a, b) = (Path::new(&args[0]), Path::new(&args[1]));
    let (mut fa, mut fb) = (Vec::new(), Vec::new());
    tables_under(a, a, &mut fa);
    tables_under(b, b, &mut fb);
    let mut bad = 0;
    for f in fa
        .iter()
        .filter(|f| !fb.contains(f))
        .chain(fb.iter().filter(|f| !fa.contains(f)))
    {
        println!("{}: only in one folder", f.display());
        bad += 1;
    }
    for f in fa.iter().filter(|f| fb.contains(f)) {
        let exact = f.file_name().is_some_and(|n| n == "summary.csv");
        let diff = match (Table::read(&a.join(f)), Table::read(&b.join(f))) {
            (Ok(ta), Ok(tb)) => table_diff(&ta, &tb, rel, exact),
            (Err(e), _) | (_, Err(e)) => Some(e.to_string()),
        };
        if let Some(d) = diff {
            println!("{}: {d}", f.display());
            bad += 1;
        }
    }
    println!(
        "{} tables compared, {bad} differ (relative tolerance {rel:e})",
        fa.len()
    );
    std::process::ExitCode::from(u8::from(bad > 0))
}
