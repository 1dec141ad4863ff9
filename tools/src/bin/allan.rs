//! `allan`: Allan-type deviations of IMU signals with confidence intervals, noise coefficients and
//! a log-log plot (seed 3.3.3, eqs. 3.12–3.15).

use anyhow::{bail, Context};
use clap::Parser;
use nlos_core::allan::{coefficients, deviations, Coefficients, Kind, Point, Prefix, Taus};
use nlos_io::columns::{column_names, for_each_f64_column, for_each_f64_column_pieces};
use nlos_io::outputs::Outputs;
use nlos_io::table::Format;
use nlos_io::{Column, Table};
use nlos_plot::{LogLog, Series, Style};
use nlos_tools::{main_with, progress, provenance};
use std::path::{Path, PathBuf};

const EXAMPLE: &str = "\
Example:
  allan static.parquet --columns gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z --out adev.csv --plot adev.png
      non-overlapping ADEV (the seed's estimator) at octave τ for six channels, the rate taken
      from the t column; prints N (random walk), B (bias instability) and K (rate random walk)
      per channel and draws all curves with their fitted lines.
  allan imu1.csv.gz --columns gyr_x --rate 100 --unit deg/s --kind oadev --taus log:10 --out o.csv

Output columns: channel, tau_s, n_clusters, dev, ci_low, ci_high (68.3 % by default, from
equivalent degrees of freedom and the chi-square distribution; docs/allan.md), edf, m, kind.";

/// Allan deviation (adev, oadev, mdev, hdev, ohdev) of rate signals, exact in O(N) per τ.
#[derive(Parser, Debug)]
#[command(name = "allan", version, after_help = EXAMPLE)]
struct Args {
    /// input table (.parquet, .csv or .csv.gz)
    input: PathBuf,
    /// columns to analyse, comma-separated
    #[arg(long, value_delimiter = ',', required = true)]
    columns: Vec<String>,
    /// output table (.csv or .parquet)
    #[arg(long)]
    out: PathBuf,
    /// sample rate in Hz (default: from the t column; both given must agree)
    #[arg(long, allow_negative_numbers = true)]
    rate: Option<f64>,
    /// estimator: adev (non-overlapping, the seed's), oadev, mdev, hdev, ohdev
    #[arg(long, default_value = "adev")]
    kind: String,
    /// τ values: octave, decade, log:N (N per decade), all (every m, O(N²)), or τ1,τ2,… in seconds
    #[arg(long, default_value = "octave")]
    taus: String,
    /// plot file (.png or .svg); may be given more than once
    #[arg(long)]
    plot: Vec<PathBuf>,
    /// write the noise coefficients to this table (.csv or .parquet)
    #[arg(long)]
    coeffs: Option<PathBuf>,
    /// probability of the confidence interval
    #[arg(long, default_value_t = 0.683, allow_negative_numbers = true)]
    conf: f64,
    /// unit of the input signals, for the coefficients (default by column name: acc_* m/s², gyr_* rad/s, mag_* mGs)
    #[arg(long)]
    unit: Option<String>,
    /// analyse only the rows with T0 ≤ t ≤ T1 (seconds of the t column), e.g. a campaign's rest
    #[arg(long, value_name = "T0,T1", allow_hyphen_values = true)]
    window: Option<String>,
    /// print the time spent reading and computing to stderr
    #[arg(long)]
    timing: bool,
    /// no progress bar
    #[arg(long, short)]
    quiet: bool,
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

/// Rate from a t column: strictly increasing, uniform to 1 %, no gaps.
fn rate_from_t(path: &std::path::Path, t: &[f64]) -> anyhow::Result<f64> {
    if t.len() < 2 {
        bail!("{}: the t column needs at least two rows", path.display());
    }
    nlos_tools::check_increasing(path, t)?;
    let mut dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = dts.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = sorted[sorted.len() / 2];
    for (i, dt) in dts.iter_mut().enumerate() {
        if (*dt - med).abs() > 0.01 * med {
            bail!("{}: row {}, column `t`: step {:.6} s differs from the median step {:.6} s (a gap or jitter; Allan deviations need uniform sampling)", path.display(), i + 2, dt, med);
        }
    }
    Ok((t.len() - 1) as f64 / (t[t.len() - 1] - t[0]))
}

/// One row of the coefficient table.
struct CoeffRow {
    channel: String,
    name: &'static str,
    value: Option<f64>,
    unit: String,
    tau: f64,
    range: (f64, f64),
}

struct Channel {
    name: String,
    unit: String,
    points: Vec<Point>,
    coeffs: Coefficients,
}

/// Rows [i0, i1) of a signal held in consecutive pieces, as pieces (no copy).
fn rows_of<'a>(pieces: &[&'a [f64]], i0: usize, i1: usize) -> Vec<&'a [f64]> {
    let mut out = Vec::new();
    let mut start = 0usize;
    for p in pieces {
        let (a, b) = (i0.max(start), i1.min(start + p.len()));
        if a < b {
            out.push(&p[a - start..b - start]);
        }
        start += p.len();
    }
    out
}

fn run() -> anyhow::Result<()> {
    let a = nlos_tools::parse_args::<Args>("allan");
    let kind = Kind::parse(&a.kind).with_context(|| {
        format!(
            "--kind {}: expected adev, oadev, mdev, hdev or ohdev",
            a.kind
        )
    })?;
    let taus = Taus::parse(&a.taus).map_err(|e| anyhow::anyhow!("--taus {e}"))?;
    if !(a.conf > 0.0 && a.conf < 1.0) {
        bail!("--conf {} must lie in (0, 1)", a.conf);
    }
    if let Some(r) = a.rate {
        if !(r.is_finite() && r > 0.0) {
            bail!("--rate {r} must be a positive number of Hz");
        }
    }
    Format::of(&a.out)?;
    if let Some(c) = &a.coeffs {
        Format::of(c)?;
    }
    for p in &a.plot {
        nlos_plot::check_type(p)?;
    }
    let win: Option<(f64, f64)> = match &a.window {
        None => None,
        Some(w) => {
            let v: Vec<f64> = w
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--window {w}: expected T0,T1 in seconds"))?;
            if v.len() != 2 || !v.iter().all(|x| x.is_finite()) || v[0] >= v[1] {
                bail!("--window {w}: expected T0,T1 with T0 < T1");
            }
            Some((v[0], v[1]))
        }
    };
    let mut outs = Outputs::new("allan");
    outs.input(&a.input)?;
    let out_tmp = outs.file(&a.out)?;
    let coeffs_tmp = a.coeffs.as_ref().map(|p| outs.file(p)).transpose()?;
    let plot_tmps: Vec<PathBuf> = a
        .plot
        .iter()
        .map(|p| outs.file(p))
        .collect::<Result<_, _>>()?;
    let names = column_names(&a.input)?;
    let mut rows: Option<(usize, usize)> = None;
    let rate = if names.iter().any(|n| n == "t") {
        let mut t = Vec::new();
        for_each_f64_column(&a.input, &["t".to_string()], |_, c| {
            t = c;
            Ok(())
        })?;
        if let Some((t0, t1)) = win {
            let i0 = t.partition_point(|&x| x < t0);
            let i1 = t.partition_point(|&x| x <= t1);
            if i1 < i0 + 2 {
                bail!(
                    "{}: --window {t0},{t1} holds {} rows of the t column",
                    a.input.display(),
                    i1.saturating_sub(i0)
                );
            }
            t = t[i0..i1].to_vec();
            rows = Some((i0, i1));
        }
        let rt = rate_from_t(&a.input, &t)?;
        if let Some(r) = a.rate {
            if ((r - rt) / rt).abs() > 1e-3 {
                bail!(
                    "{}: --rate {r} Hz contradicts the t column ({rt:.6} Hz over {} rows)",
                    a.input.display(),
                    t.len()
                );
            }
        }
        a.rate.unwrap_or(rt)
    } else {
        if win.is_some() {
            bail!("{}: --window needs a t column", a.input.display());
        }
        a.rate.with_context(|| {
            format!(
                "{}: no t column; give the sample rate with --rate",
                a.input.display()
            )
        })?
    };
    let tau0 = 1.0 / rate;
    let mut channels: Vec<Channel> = Vec::new();
    let pb = progress(0, "allan", a.quiet);
    let t_start = std::time::Instant::now();
    let mut t_compute = std::time::Duration::ZERO;
    for_each_f64_column_pieces(&a.input, &a.columns, |i, pieces| {
        let pieces = match rows {
            Some((i0, i1)) => rows_of(pieces, i0, i1),
            None => pieces.to_vec(),
        };
        let n: usize = pieces.iter().map(|p| p.len()).sum();
        let t_channel = std::time::Instant::now();
        let name = a.columns[i].clone();
        let max_m = kind.max_m(n);
        let ms = taus.cluster_sizes(max_m, tau0);
        if let Taus::List(list) = &taus {
            let need = list
                .iter()
                .map(|t| (t / tau0).round() as usize)
                .max()
                .unwrap_or(1);
            if need > max_m {
                return Err(nlos_io::IoError::content(&a.input, format!("column `{name}`: {} samples are too few for τ = {} s ({} samples per cluster; at most {max_m} fit)", n, need as f64 * tau0, need)));
            }
        }
        if ms.is_empty() {
            return Err(nlos_io::IoError::content(
                &a.input,
                format!(
                    "column `{name}`: {} samples are too few for any τ of {} (needs at least {})",
                    n,
                    kind.name(),
                    if kind == Kind::Adev || kind == Kind::Oadev {
                        2
                    } else {
                        3
                    }
                ),
            ));
        }
        check_magnitude(&a.input, &name, &pieces)?;
        pb.inc_length(ms.len() as u64);
        pb.set_message(name.clone());
        let prefix = Prefix::from_chunks(&pieces);
        let points: Vec<Point> =
            deviations(&prefix, kind, &ms, tau0, a.conf, &|k| pb.inc(k as u64));
        drop(prefix);
        t_compute += t_channel.elapsed();
        let coeffs = coefficients(&points);
        let unit = a
            .unit
            .clone()
            .unwrap_or_else(|| default_unit(&name).to_string());
        channels.push(Channel {
            name,
            unit,
            points,
            coeffs,
        });
        Ok(())
    })?;
    pb.finish_and_clear();
    if a.timing {
        let total = t_start.elapsed();
        eprintln!(
            "allan: timing: reading {:.3} s, prefix sums and deviations {:.3} s ({} channels)",
            (total - t_compute).as_secs_f64(),
            t_compute.as_secs_f64(),
            a.columns.len()
        );
    }

    // the deviations
    let rows: Vec<(&Channel, &Point)> = channels
        .iter()
        .flat_map(|c| c.points.iter().map(move |p| (c, p)))
        .collect();
    let table = Table::new()
        .with(
            "channel",
            Column::Str(rows.iter().map(|(c, _)| c.name.clone()).collect()),
        )
        .with(
            "tau_s",
            Column::F64(rows.iter().map(|(_, p)| p.tau).collect()),
        )
        .with(
            "n_clusters",
            Column::I64(rows.iter().map(|(_, p)| p.n_clusters as i64).collect()),
        )
        .with(
            "dev",
            Column::F64(rows.iter().map(|(_, p)| p.dev).collect()),
        )
        .with(
            "ci_low",
            Column::F64(rows.iter().map(|(_, p)| p.ci_low).collect()),
        )
        .with(
            "ci_high",
            Column::F64(rows.iter().map(|(_, p)| p.ci_high).collect()),
        )
        .with(
            "edf",
            Column::F64(rows.iter().map(|(_, p)| p.edf).collect()),
        )
        .with(
            "m",
            Column::I64(rows.iter().map(|(_, p)| p.m as i64).collect()),
        )
        .with(
            "kind",
            Column::Str(rows.iter().map(|_| kind.name().to_string()).collect()),
        );
    let inputs = vec![
        a.input.display().to_string(),
        format!(
            "kind={} taus={} rate={rate} conf={}",
            kind.name(),
            a.taus,
            a.conf
        ),
    ];
    let prov = provenance("allan", inputs);
    table.write(&out_tmp, &prov)?;

    // the coefficients
    let mut cr: Vec<CoeffRow> = Vec::new();
    for c in &channels {
        let u = &c.unit;
        let k = &c.coeffs;
        let row = |name: &'static str, co: &nlos_core::allan::Coefficient, unit: String| CoeffRow {
            channel: c.name.clone(),
            name,
            value: co.value,
            unit,
            tau: co.tau,
            range: co.range,
        };
        cr.push(row("random_walk_N", &k.random_walk, format!("{u}*sqrt(s)")));
        cr.push(row("bias_instability_B", &k.bias_instability, u.clone()));
        cr.push(row(
            "rate_random_walk_K",
            &k.rate_random_walk,
            format!("{u}/sqrt(s)"),
        ));
        // Kalibr's noise model: continuous white-noise density = N, random walk = K
        cr.push(row(
            "kalibr_noise_density",
            &k.random_walk,
            format!("{u}/sqrt(Hz)"),
        ));
        cr.push(row(
            "kalibr_random_walk",
            &k.rate_random_walk,
            format!("{u}*sqrt(Hz)/s"),
        ));
    }
    if let Some(path) = &coeffs_tmp {
        let t = Table::new()
            .with(
                "channel",
                Column::Str(cr.iter().map(|r| r.channel.clone()).collect()),
            )
            .with(
                "coefficient",
                Column::Str(cr.iter().map(|r| r.name.to_string()).collect()),
            )
            .with(
                "value",
                Column::OptF64(cr.iter().map(|r| r.value).collect()),
            )
            .with(
                "unit",
                Column::Str(cr.iter().map(|r| r.unit.clone()).collect()),
            )
            .with(
                "tau_s",
                Column::OptF64(cr.iter().map(|r| r.value.map(|_| r.tau)).collect()),
            )
            .with(
                "from_tau_s",
                Column::OptF64(cr.iter().map(|r| r.value.map(|_| r.range.0)).collect()),
            )
            .with(
                "to_tau_s",
                Column::OptF64(cr.iter().map(|r| r.value.map(|_| r.range.1)).collect()),
            )
            .with(
                "identifiable",
                Column::Bool(cr.iter().map(|r| r.value.is_some()).collect()),
            );
        t.write(path, &prov)?;
    }
    // the plot
    if !a.plot.is_empty() {
        let mut series = Vec::new();
        let mut notes = Vec::new();
        for (i, c) in channels.iter().enumerate() {
            let x: Vec<f64> = c.points.iter().map(|p| p.tau).collect();
            series.push(Series {
                name: c.name.clone(),
                x: x.clone(),
                y: c.points.iter().map(|p| p.dev).collect(),
                band: Some((
                    c.points.iter().map(|p| p.ci_low).collect(),
                    c.points.iter().map(|p| p.ci_high).collect(),
                )),
                style: Style::LineMarkers,
                color: i,
            });
            let k = &c.coeffs;
            if let Some(n) = k.random_walk.value {
                let (a0, b0) = k.random_walk.range;
                let xs = vec![a0 / 2.0, b0 * 2.0];
                series.push(Series {
                    name: String::new(),
                    y: xs.iter().map(|t| n / t.sqrt()).collect(),
                    x: xs,
                    band: None,
                    style: Style::Thin,
                    color: i,
                });
            }
            if let Some(kk) = k.rate_random_walk.value {
                let (a0, b0) = k.rate_random_walk.range;
                let xs = vec![a0 / 2.0, b0 * 2.0];
                series.push(Series {
                    name: String::new(),
                    y: xs.iter().map(|t| kk * (t / 3.0).sqrt()).collect(),
                    x: xs,
                    band: None,
                    style: Style::Thin,
                    color: i,
                });
            }
            if let Some(b) = k.bias_instability.value {
                series.push(Series {
                    name: String::new(),
                    x: vec![k.bias_instability.tau],
                    y: vec![b * 0.664],
                    band: None,
                    style: Style::Markers,
                    color: i,
                });
            }
            notes.push(format!(
                "{}: N = {} {u}*sqrt(s), B = {} {u}, K = {} {u}/sqrt(s)   (thin lines: slope -1/2 and +1/2 fits; triangle: B·0.664 at its tau)",
                c.name,
                fmt(k.random_walk.value),
                fmt(k.bias_instability.value),
                fmt(k.rate_random_walk.value),
                u = c.unit
            ));
        }
        let fig = LogLog {
            title: format!(
                "{} of {}",
                kind.name(),
                a.input
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ),
            x_label: "tau (s)".into(),
            y_label: format!("{} [signal unit]", kind.name()),
            series,
            notes,
        };
        for p in &plot_tmps {
            nlos_plot::save(p, (1100, 800), &fig)?;
        }
    }
    outs.commit()?;
    print!("{}", coefficient_report(&channels));
    Ok(())
}

/// A coefficient as printed, or "not identifiable".
fn fmt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4e}"))
        .unwrap_or_else(|| "not identifiable".into())
}

/// The noise coefficients as the table printed on stdout.
fn coefficient_report(channels: &[Channel]) -> String {
    use std::fmt::Write as _;
    let mut report = String::new();
    writeln!(
        report,
        "{:<10} {:>24} {:>34} {:>24}",
        "channel", "N (unit*sqrt(s))", "B (unit) at tau", "K (unit/sqrt(s))"
    )
    .unwrap();
    for c in channels {
        let b = match c.coeffs.bias_instability.value {
            Some(v) => format!("{v:.4e} at {:.3e} s", c.coeffs.bias_instability.tau),
            None => "not identifiable".into(),
        };
        writeln!(
            report,
            "{:<10} {:>24} {:>34} {:>24}   [{}]",
            c.name,
            fmt(c.coeffs.random_walk.value),
            b,
            fmt(c.coeffs.rate_random_walk.value),
            c.unit
        )
        .unwrap();
    }
    report
}

/// Refuse samples so large that the prefix sums of squares would overflow (1e150 over the
/// square of the sample count): the deviations would come out as 0 or NaN.
fn check_magnitude(path: &Path, column: &str, pieces: &[&[f64]]) -> nlos_io::Result<()> {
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
                    nlos_tools::num(p[i]),
                    nlos_tools::num(limit)
                ),
            ));
        }
        row += p.len();
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    main_with("allan", run)
}
