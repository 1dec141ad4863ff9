//! The input's rate and rows: the t column (uniform, strictly increasing), the --window, and the
//! magnitude check of the sums of squares.

use anyhow::{bail, Context};
use nlos_io::columns::{column_names, for_each_f64_column};
use std::path::Path;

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

/// Rate from a t column: strictly increasing, uniform to 1 %, no gaps.
pub fn rate_from_t(path: &Path, t: &[f64]) -> anyhow::Result<f64> {
    if t.len() < 2 {
        bail!("{}: the t column needs at least two rows", path.display());
    }
    crate::check_increasing(path, t)?;
    let dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = dts.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = sorted[sorted.len() / 2];
    if let Some((i, dt)) = dts
        .iter()
        .enumerate()
        .find(|(_, dt)| (*dt - med).abs() > 0.01 * med)
    {
        bail!("{}: row {}, column `t`: step {:.6} s differs from the median step {:.6} s (a gap or jitter; Allan deviations need uniform sampling)", path.display(), i + 2, dt, med);
    }
    Ok((t.len() - 1) as f64 / (t[t.len() - 1] - t[0]))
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
    let mut t = Vec::new();
    for_each_f64_column(input, &["t".to_string()], |_, c| {
        t = c;
        Ok(())
    })?;
    let mut rows = None;
    if let Some((t0, t1)) = window {
        let i0 = t.partition_point(|&x| x < t0);
        let i1 = t.partition_point(|&x| x <= t1);
        if i1 < i0 + 2 {
            bail!(
                "{}: --window {t0},{t1} holds {} rows of the t column",
                input.display(),
                i1.saturating_sub(i0)
            );
        }
        t = t[i0..i1].to_vec();
        rows = Some(RowRange { i0, i1 });
    }
    let rt = rate_from_t(input, &t)?;
    if let Some(r) = rate {
        if ((r - rt) / rt).abs() > 1e-3 {
            bail!(
                "{}: --rate {r} Hz contradicts the t column ({rt:.6} Hz over {} rows)",
                input.display(),
                t.len()
            );
        }
    }
    Ok(Sampling {
        rate: rate.unwrap_or(rt),
        rows,
    })
}

/// Rows [i0, i1) of a signal held in consecutive pieces, as pieces (no copy).
pub fn rows_of<'a>(pieces: &[&'a [f64]], r: RowRange) -> Vec<&'a [f64]> {
    let mut out = Vec::new();
    let mut start = 0usize;
    for p in pieces {
        let (a, b) = (r.i0.max(start), r.i1.min(start + p.len()));
        if a < b {
            out.push(&p[a - start..b - start]);
        }
        start += p.len();
    }
    out
}

/// Refuse samples so large that the prefix sums of squares would overflow (1e150 over the
/// square of the sample count): the deviations would come out as 0 or NaN.
pub fn check_magnitude(path: &Path, column: &str, pieces: &[&[f64]]) -> nlos_io::Result<()> {
    let n: usize = pieces.iter().map(|p| p.len()).sum();
    let limit = 1e150 / (n.max(1) as f64).powi(2);
    let mut row = 0;
    for p in pieces {
        if let Some(i) = p.iter().position(|x| x.abs() > limit) {
            return Err(nlos_io::IoError::content(
                path,
                format!(
                    "row {}, column `{column}`: {} is too large for the sums of squares over {n} samples (|x| must stay below {}); rescale the column",
                    row + i + 1,
                    crate::num(p[i]),
                    crate::num(limit)
                ),
            ));
        }
        row += p.len();
    }
    Ok(())
}
