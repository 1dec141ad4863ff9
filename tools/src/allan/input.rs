//! The input's rate and rows: the t column (uniform, strictly increasing), the --window, and the
//! magnitude check of the sums of squares. The t column is streamed (one batch in memory).

use anyhow::{bail, Context};
use nlos_io::columns::{column_names, for_each_f64_column_batches, row_label, ColumnSink};
use nlos_io::table::Format;
use nlos_io::IoError;
use std::path::{Path, PathBuf};

/// Rows [i0, i1) of the input that are analysed.
#[derive(Debug, Clone, Copy)]
pub struct RowRange {
    /// first row
    pub i0: usize,
    /// one past the last row
    pub i1: usize,
}

/// The sample rate and, with a window, the rows it holds.
pub struct Sampling {
    /// Hz
    pub rate: f64,
    /// the analysed rows (`None`: all)
    pub rows: Option<RowRange>,
}

/// Steps whose median is the reference every step is held to (all of them in shorter windows).
const REFERENCE_STEPS: usize = 1 << 16;

/// One step of the t column: the row (0-based) of its later sample, and its length.
#[derive(Debug, Clone, Copy)]
struct Step {
    row: usize,
    dt: f64,
}

/// The t column read batch by batch: strictly increasing over the whole file; inside the window,
/// every step within 1 % of the median of the window's first [`REFERENCE_STEPS`] steps.
struct TScan {
    path: PathBuf,
    format: Format,
    window: (f64, f64),
    prev: Option<f64>,
    /// first row inside the window, and one past the last
    i0: Option<usize>,
    i1: Option<usize>,
    first: f64,
    last: f64,
    /// the first steps, until the reference is known
    head: Vec<Step>,
    reference: Option<f64>,
}

impl TScan {
    fn new(path: &Path, window: Option<(f64, f64)>) -> nlos_io::Result<Self> {
        Ok(Self {
            path: path.to_path_buf(),
            format: Format::of(path)?,
            window: window.unwrap_or((f64::NEG_INFINITY, f64::INFINITY)),
            prev: None,
            i0: None,
            i1: None,
            first: f64::NAN,
            last: f64::NAN,
            head: Vec::new(),
            reference: None,
        })
    }

    /// A step inside the window: held to the reference, or kept until it is known.
    fn step(&mut self, s: Step) -> nlos_io::Result<()> {
        match self.reference {
            Some(med) => self.check(s, med),
            None => {
                self.head.push(s);
                if self.head.len() == REFERENCE_STEPS {
                    self.settle()?;
                }
                Ok(())
            }
        }
    }

    /// The reference from the steps kept, and those steps checked against it.
    fn settle(&mut self) -> nlos_io::Result<()> {
        let mut dts: Vec<f64> = self.head.iter().map(|s| s.dt).collect();
        dts.sort_by(|a, b| a.total_cmp(b));
        let med = dts[dts.len() / 2];
        self.reference = Some(med);
        for s in std::mem::take(&mut self.head) {
            self.check(s, med)?;
        }
        Ok(())
    }

    fn check(&self, s: Step, med: f64) -> nlos_io::Result<()> {
        if (s.dt - med).abs() > 0.01 * med {
            return Err(IoError::content(&self.path, format!("{}, column `t`: step {:.6} s differs from the median step {:.6} s (a gap or jitter; Allan deviations need uniform sampling)", row_label(self.format, s.row), s.dt, med)));
        }
        Ok(())
    }
}

impl TScan {
    fn unsorted(&self, row: usize, t: f64, before: f64) -> IoError {
        IoError::content(&self.path, format!("{}, column `t`: {} is not after {} (times must increase strictly: a duplicated or unsorted row)", row_label(self.format, row), crate::num(t), crate::num(before)))
    }

    /// The steps into `xs` (rows from `row0`) from `before`, the row ahead of them: kept one by
    /// one until the reference is known, then checked in one tight pass.
    fn steps(&mut self, row0: usize, before: f64, xs: &[f64]) -> nlos_io::Result<()> {
        let mut prev = before;
        let mut k = 0;
        while k < xs.len() && self.reference.is_none() {
            self.step(Step {
                row: row0 + k,
                dt: xs[k] - prev,
            })?;
            prev = xs[k];
            k += 1;
        }
        let (Some(med), true) = (self.reference, k < xs.len()) else {
            return Ok(());
        };
        self.check(
            Step {
                row: row0 + k,
                dt: xs[k] - prev,
            },
            med,
        )?;
        let off = |w: &[f64]| ((w[1] - w[0]) - med).abs() > 0.01 * med;
        match xs[k..].windows(2).position(off) {
            Some(j) => self.check(
                Step {
                    row: row0 + k + j + 1,
                    dt: xs[k + j + 1] - xs[k + j],
                },
                med,
            ),
            None => Ok(()),
        }
    }
}

impl ColumnSink for TScan {
    fn begin(&mut self, _column: usize, _rows: usize) -> nlos_io::Result<()> {
        Ok(())
    }

    fn batch(&mut self, row0: usize, values: &[f64]) -> nlos_io::Result<()> {
        let Some(&v0) = values.first() else {
            return Ok(());
        };
        if let Some(p) = self.prev.filter(|&p| v0 <= p) {
            return Err(self.unsorted(row0, v0, p));
        }
        if let Some(k) = values.windows(2).position(|w| w[1] <= w[0]) {
            return Err(self.unsorted(row0 + k + 1, values[k + 1], values[k]));
        }
        self.prev = values.last().copied();
        // sorted: the window's rows of this batch are one run
        let (t0, t1) = self.window;
        let a = values.partition_point(|&x| x < t0);
        let b = values.partition_point(|&x| x <= t1);
        if a >= b {
            return Ok(());
        }
        let inside = &values[a..b];
        match self.i0 {
            None => {
                self.i0 = Some(row0 + a);
                self.first = inside[0];
                self.steps(row0 + a + 1, inside[0], &inside[1..])?;
            }
            Some(_) => self.steps(row0 + a, self.last, inside)?,
        }
        self.last = inside[inside.len() - 1];
        self.i1 = Some(row0 + b);
        Ok(())
    }

    fn end(&mut self) -> nlos_io::Result<()> {
        if self.reference.is_none() && !self.head.is_empty() {
            self.settle()?;
        }
        Ok(())
    }
}

/// The rate from the t column (checked against --rate) or from --rate alone, and the rows of
/// the window.
pub fn sampling(
    input: &Path,
    rate: Option<f64>,
    window: Option<(f64, f64)>,
) -> anyhow::Result<Sampling> {
    if !column_names(input)?.iter().any(|n| n == "t") {
        if window.is_some() {
            bail!("{}: --window needs a t column", input.display());
        }
        let rate = rate.with_context(|| {
            format!(
                "{}: no t column; give the sample rate with --rate",
                input.display()
            )
        })?;
        return Ok(Sampling { rate, rows: None });
    }
    let mut scan = TScan::new(input, window)?;
    for_each_f64_column_batches(input, &["t".to_string()], &mut scan)?;
    let (i0, i1) = (scan.i0.unwrap_or(0), scan.i1.unwrap_or(0));
    if i1 < i0 + 2 {
        match window {
            Some((t0, t1)) => bail!(
                "{}: --window {t0},{t1} holds {} rows of the t column",
                input.display(),
                i1.saturating_sub(i0)
            ),
            None => bail!("{}: the t column needs at least two rows", input.display()),
        }
    }
    let rt = (i1 - i0 - 1) as f64 / (scan.last - scan.first);
    if let Some(r) = rate {
        if ((r - rt) / rt).abs() > 1e-3 {
            bail!(
                "{}: --rate {r} Hz contradicts the t column ({rt:.6} Hz over {} rows)",
                input.display(),
                i1 - i0
            );
        }
    }
    Ok(Sampling {
        rate: rate.unwrap_or(rt),
        rows: window.map(|_| RowRange { i0, i1 }),
    })
}

/// The largest magnitude a sample of a signal of `n` samples may have: the prefix sums of squares
/// would overflow above it (1e150 over the square of the sample count; the deviations would come
/// out as 0 or NaN).
pub fn magnitude_limit(n: usize) -> f64 {
    1e150 / (n.max(1) as f64).powi(2)
}

/// Refuse a sample above [`magnitude_limit`] in `values` (rows from `row0`, 0-based).
pub fn check_magnitude(
    path: &Path,
    column: &str,
    n: usize,
    row0: usize,
    values: &[f64],
) -> nlos_io::Result<()> {
    let limit = magnitude_limit(n);
    match values.iter().position(|x| x.abs() > limit) {
        Some(i) => Err(IoError::content(
            path,
            format!(
                "{}, column `{column}`: {} is too large for the sums of squares over {n} samples (|x| must stay below {}); rescale the column",
                row_label(Format::of(path)?, row0 + i),
                crate::num(values[i]),
                crate::num(limit)
            ),
        )),
        None => Ok(()),
    }
}
