//! `allan`: Allan-type deviations of IMU signals with confidence intervals, noise coefficients
//! and a log-log plot (seed 3.3.3, eqs. 3.12–3.15).

mod input;
mod kalibr;
mod plot;
mod report;
mod tables;

pub use kalibr::yaml_float;
pub use report::coefficient_report;

use nlos_core::allan::{coefficients, deviations, Coefficients, Kind, Point, PrefixBuilder, Taus};
use nlos_io::columns::{for_each_f64_column_batches, ColumnSink};
use nlos_io::outputs::Outputs;
use nlos_io::table::Format;
use std::path::PathBuf;

use crate::{progress, provenance};
use input::{check_magnitude, RowRange};

/// One run, as the command line gives it.
pub struct Request {
    /// the input table
    pub input: PathBuf,
    /// the columns to analyse
    pub columns: Vec<String>,
    /// the deviations table
    pub out: PathBuf,
    /// the sample rate, Hz (else from t)
    pub rate: Option<f64>,
    /// the estimator
    pub kind: Kind,
    /// the τ values, and the flag's text (written into the provenance)
    pub taus: (Taus, String),
    /// plot files
    pub plot: Vec<PathBuf>,
    /// the coefficient table
    pub coeffs: Option<PathBuf>,
    /// probability of the confidence interval
    pub conf: f64,
    /// the signals' unit: one for all (`deg/s`) or per column prefix (`acc=g,gyr=deg/s`); else
    /// by column name
    pub unit: Option<String>,
    /// Kalibr's imu.yaml
    pub kalibr: Option<PathBuf>,
    /// the rostopic written into it
    pub rostopic: String,
    /// the rows with T0 ≤ t ≤ T1
    pub window: Option<(f64, f64)>,
    /// print the time spent reading and computing
    pub timing: bool,
    /// no progress bar
    pub quiet: bool,
}

/// One analysed channel.
pub struct Channel {
    /// the column
    pub name: String,
    /// its unit
    pub unit: String,
    /// the deviations per τ
    pub points: Vec<Point>,
    /// N, B, K
    pub coeffs: Coefficients,
}

/// The staged outputs and the channels (the binary prints their coefficients).
pub struct Finished {
    /// commit() moves them into place
    pub outs: Outputs,
    /// the analysed channels
    pub channels: Vec<Channel>,
}

fn default_unit(col: &str) -> &'static str {
    if col.starts_with("acc") {
        "m/s^2"
    } else if col.starts_with("gyr") {
        "rad/s"
    } else if col.starts_with("mag") {
        "mGs"
    } else {
        "1"
    }
}

/// The unit of column `col`: `--unit` for all, or its `prefix=unit` entry whose prefix the column
/// starts with, else by the column's name.
fn unit_of(unit: &Option<String>, col: &str) -> String {
    match unit {
        Some(u) if u.contains('=') => u
            .split(',')
            .filter_map(|e| e.split_once('='))
            .find(|(p, _)| col.starts_with(p.trim()))
            .map(|(_, v)| v.trim().to_string())
            .unwrap_or_else(|| default_unit(col).to_string()),
        Some(u) => u.clone(),
        None => default_unit(col).to_string(),
    }
}

impl Request {
    /// The settings that mean nothing, refused before anything is read.
    pub fn check(&self) -> anyhow::Result<()> {
        if !(self.conf > 0.0 && self.conf < 1.0) {
            anyhow::bail!("--conf {} must lie in (0, 1)", self.conf);
        }
        if let Some(r) = self.rate {
            if !(r.is_finite() && r > 0.0) {
                anyhow::bail!("--rate {r} must be a positive number of Hz");
            }
        }
        Format::of(&self.out)?;
        if let Some(c) = &self.coeffs {
            Format::of(c)?;
        }
        for p in &self.plot {
            nlos_plot::check_type(p)?;
        }
        if let Some(k) = &self.kalibr {
            let ext = k.extension().and_then(|e| e.to_str()).unwrap_or("");
            if !matches!(ext, "yaml" | "yml") {
                anyhow::bail!("--kalibr {}: expected a .yaml file", k.display());
            }
        }
        Ok(())
    }
}

/// `--window T0,T1` with T0 < T1 (a clap value parser).
pub fn parse_window(w: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = w
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("--window {w}: expected T0,T1 in seconds"))?;
    if v.len() != 2 || !v.iter().all(|x| x.is_finite()) || v[0] >= v[1] {
        return Err(format!("--window {w}: expected T0,T1 with T0 < T1"));
    }
    Ok((v[0], v[1]))
}

/// The cluster sizes of one channel of `n` samples, or why there are none that fit.
fn cluster_sizes(req: &Request, name: &str, n: usize, tau0: f64) -> Result<Vec<usize>, String> {
    let kind = req.kind;
    let max_m = kind.max_m(n);
    let ms = req.taus.0.cluster_sizes(max_m, tau0);
    if let Taus::List(list) = &req.taus.0 {
        let need = list
            .iter()
            .map(|t| (t / tau0).round() as usize)
            .max()
            .unwrap_or(1);
        if need > max_m {
            return Err(format!("column `{name}`: {} samples are too few for τ = {} s ({} samples per cluster; at most {max_m} fit)", n, need as f64 * tau0, need));
        }
    }
    if ms.is_empty() {
        let least = if kind == Kind::Adev || kind == Kind::Oadev {
            2
        } else {
            3
        };
        return Err(format!(
            "column `{name}`: {n} samples are too few for any τ of {} (needs at least {least})",
            kind.name()
        ));
    }
    Ok(ms)
}

/// The column being read: its name, the samples analysed, their cluster sizes, the sums so far.
struct Reading {
    name: String,
    n: usize,
    ms: Vec<usize>,
    prefix: PrefixBuilder,
}

/// Each channel's deviations and coefficients: the prefix sums built from the batches as they
/// are read (only the window's rows), the deviations once the column is complete.
struct Analysis<'a> {
    req: &'a Request,
    tau0: f64,
    rows: Option<RowRange>,
    pb: indicatif::ProgressBar,
    /// the column being read
    current: Option<Reading>,
    channels: Vec<Channel>,
    t_compute: std::time::Duration,
    /// the last column's prefix sums' memory, for the next column (its pages already touched)
    spare: Vec<f64>,
}

impl ColumnSink for Analysis<'_> {
    fn begin(&mut self, column: usize, rows: usize) -> nlos_io::Result<()> {
        let name = self.req.columns[column].clone();
        let n = match self.rows {
            Some(r) => r.i1.min(rows).saturating_sub(r.i0),
            None => rows,
        };
        let ms = cluster_sizes(self.req, &name, n, self.tau0)
            .map_err(|e| nlos_io::IoError::content(&self.req.input, e))?;
        self.pb.inc_length(ms.len() as u64);
        self.pb.set_message(name.clone());
        self.current = Some(Reading {
            name,
            n,
            ms,
            prefix: PrefixBuilder::reusing(n, std::mem::take(&mut self.spare)),
        });
        Ok(())
    }

    fn batch(&mut self, row0: usize, values: &[f64]) -> nlos_io::Result<()> {
        let (i0, i1) = self.rows.map_or((0, usize::MAX), |r| (r.i0, r.i1));
        let (a, b) = (i0.max(row0), i1.min(row0 + values.len()));
        if a >= b {
            return Ok(());
        }
        let cur = self.current.as_mut().expect("begin before batch");
        let piece = &values[a - row0..b - row0];
        check_magnitude(&self.req.input, &cur.name, cur.n, a, piece)?;
        let t = std::time::Instant::now();
        cur.prefix.push(piece);
        self.t_compute += t.elapsed();
        Ok(())
    }

    fn end(&mut self) -> nlos_io::Result<()> {
        let Reading {
            name, ms, prefix, ..
        } = self.current.take().expect("begin before end");
        let req = self.req;
        let t = std::time::Instant::now();
        let prefix = prefix.finish();
        let pb = &self.pb;
        let points = deviations(&prefix, req.kind, &ms, self.tau0, req.conf, &|k| {
            pb.inc(k as u64)
        });
        self.spare = prefix.into_buffer();
        self.t_compute += t.elapsed();
        let coeffs = coefficients(&points);
        self.channels.push(Channel {
            unit: unit_of(&req.unit, &name),
            name,
            points,
            coeffs,
        });
        Ok(())
    }
}

/// Every channel's deviations and coefficients, each column streamed batch by batch.
fn analyse(req: &Request, tau0: f64, rows: Option<RowRange>) -> anyhow::Result<Vec<Channel>> {
    let t_start = std::time::Instant::now();
    let mut a = Analysis {
        req,
        tau0,
        rows,
        pb: progress(0, "allan", req.quiet),
        current: None,
        channels: Vec::new(),
        t_compute: std::time::Duration::ZERO,
        spare: Vec::new(),
    };
    for_each_f64_column_batches(&req.input, &req.columns, &mut a)?;
    a.pb.finish_and_clear();
    if req.timing {
        let total = t_start.elapsed();
        eprintln!(
            "allan: timing: reading {:.3} s, prefix sums and deviations {:.3} s ({} channels)",
            (total - a.t_compute).as_secs_f64(),
            a.t_compute.as_secs_f64(),
            req.columns.len()
        );
    }
    Ok(a.channels)
}

/// Run one request: read, compute, write the staged outputs (the caller commits them).
pub fn run(req: &Request) -> anyhow::Result<Finished> {
    let mut outs = Outputs::new("allan");
    outs.input(&req.input)?;
    let out_tmp = outs.file(&req.out)?;
    let coeffs_tmp = req.coeffs.as_ref().map(|p| outs.file(p)).transpose()?;
    let kalibr_tmp = req.kalibr.as_ref().map(|p| outs.file(p)).transpose()?;
    let plot_tmps: Vec<PathBuf> = req
        .plot
        .iter()
        .map(|p| outs.file(p))
        .collect::<Result<_, _>>()?;
    let sampling = input::sampling(&req.input, req.rate, req.window)?;
    let rate = sampling.rate;
    let channels = analyse(req, 1.0 / rate, sampling.rows)?;
    let kind = req.kind.name();
    let inputs = vec![
        req.input.display().to_string(),
        format!(
            "kind={kind} taus={} rate={rate} conf={}",
            req.taus.1, req.conf
        ),
    ];
    let prov = provenance("allan", inputs);
    tables::deviations_table(&channels, req.kind).write(&out_tmp, &prov)?;
    if let Some(path) = &coeffs_tmp {
        tables::coefficient_table(&tables::coefficient_rows(&channels)).write(path, &prov)?;
    }
    if let Some(path) = &kalibr_tmp {
        let source = format!(
            "{} ({kind}, τ {}, {rate} Hz)",
            req.input.display(),
            req.taus.1
        );
        let text = kalibr::kalibr_yaml(&channels, rate, &req.rostopic, &source)?;
        std::fs::write(path, text).map_err(|e| nlos_io::IoError::os(path, e))?;
    }
    if !plot_tmps.is_empty() {
        let name = req
            .input
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let fig = plot::figure(&channels, req.kind, &name);
        for p in &plot_tmps {
            nlos_plot::save(p, (1100, 800), &fig)?;
        }
    }
    Ok(Finished { outs, channels })
}
