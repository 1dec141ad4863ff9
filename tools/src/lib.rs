//! # nlos-tools: the command-line glue
//!
//! One thin binary per tool (`src/bin/*.rs`); this library holds what they share: the exit-code
//! convention, progress bars on stderr, provenance, and the conversion of in-memory results into
//! the tables of CONTRACT.md.
//!
//! **Architecture invariant:** binaries parse flags into a low-level clap struct, convert them to
//! validated domain parameters, call the libraries, and map `run()`'s result to an exit code.
//! Nothing but errors, progress and logs goes to stderr; stdout carries only what a tool is asked
//! to print.
#![deny(missing_docs)]

pub mod allan;
pub mod baseline;
pub mod camera;
pub mod campaign_files;
pub mod cycles;
pub mod evaluate;
pub mod events;
pub mod fuse;
pub mod import;
pub mod milps_extract;
pub mod sync;
pub mod timings;
pub mod uwb;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nlos_io::provenance::Provenance;

/// Version of the toolkit (all tools share it).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Run a tool's body; on error print `tool: error: …` as one line on stderr and exit with 1.
pub fn main_with(tool: &str, run: impl FnOnce() -> anyhow::Result<()>) -> std::process::ExitCode {
    // before any thread starts; where memory comes from changes no result, so whatever glibc
    // takes of it, the run goes on
    nlos_malloc::tune();
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let msg = compact_numbers(&format!("{e:#}").replace('\n', " "));
            eprintln!("{tool}: error: {}", clip(&msg, 400));
            std::process::ExitCode::from(1)
        }
    }
}

/// Parse the command line. `--help` and `--version` print as usual and exit 0; a usage error is
/// reported as one line (`tool: error: …; see tool --help`) with exit code 2.
pub fn parse_args<T: clap::Parser>(tool: &str) -> T {
    match T::try_parse() {
        Ok(a) => a,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit();
            }
            let text = e.render().to_string();
            let mut lines = text.lines().skip_while(|l| l.trim().is_empty());
            let mut first = lines
                .next()
                .unwrap_or("invalid arguments")
                .trim()
                .trim_start_matches("error: ")
                .to_string();
            // "the following required arguments were not provided:" lists them below
            if first.ends_with(':') {
                let listed: Vec<&str> = lines
                    .take_while(|l| l.starts_with(' ') && !l.trim().is_empty())
                    .map(str::trim)
                    .collect();
                first = format!("{} {}", first, listed.join(", "));
            }
            let tip = text
                .lines()
                .find(|l| l.trim_start().starts_with("tip:"))
                .map(|l| format!(" ({})", l.trim()))
                .unwrap_or_default();
            eprintln!("{tool}: error: {first}{tip}; see {tool} --help");
            std::process::exit(2);
        }
    }
}

/// A progress bar on stderr (drawn only when stderr is a terminal, unless `quiet`).
pub fn progress(len: u64, msg: &str, quiet: bool) -> ProgressBar {
    let pb = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr())
    };
    pb.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {percent:>3}% {msg} ({elapsed})")
            .unwrap()
            .progress_chars("=> "),
    );
    pb.set_prefix(msg.to_string());
    pb
}

/// A `t` column must increase strictly: the first duplicated or unsorted row is named.
pub fn check_increasing(path: &std::path::Path, t: &[f64]) -> anyhow::Result<()> {
    Increasing::default().batch(path, 0, t)
}

/// [`check_increasing`] a batch of rows at a time: the last time is carried to the next batch.
#[derive(Debug, Clone, Copy, Default)]
pub struct Increasing {
    last: Option<f64>,
}

impl Increasing {
    /// The times of rows `row0..` (0-based), the batch after the last one checked.
    pub fn batch(&mut self, path: &std::path::Path, row0: usize, t: &[f64]) -> anyhow::Result<()> {
        for (i, &ti) in t.iter().enumerate() {
            match self.last {
                Some(before) if ti <= before => return Err(not_after(path, row0 + i, ti, before)),
                _ => self.last = Some(ti),
            }
        }
        Ok(())
    }
}

/// [`nlos_io::columns::for_each_row_batch`] with a step that may fail: its error stops the
/// reading and is the one returned.
pub fn for_each_row_batch(
    path: &std::path::Path,
    names: &[String],
    mut each: impl FnMut(usize, &[Vec<f64>]) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let mut failed = None;
    let read = nlos_io::columns::for_each_row_batch(path, names, |row0, c| {
        each(row0, c).map_err(|e| {
            failed = Some(e);
            nlos_io::IoError::content(path, "stopped")
        })
    });
    match failed {
        Some(e) => Err(e),
        None => Ok(read?),
    }
}

/// The error of row `i` (0-based) whose time `t` is not after the row before's `before`.
pub fn not_after(path: &std::path::Path, i: usize, t: f64, before: f64) -> anyhow::Error {
    anyhow::anyhow!("{}: row {}, column `t`: {} is not after {} (times must increase strictly: a duplicated or unsorted row)", path.display(), i + 1, num(t), num(before))
}

/// Declare a campaign folder's inputs: the folder is protected (no output may be or contain it),
/// `campaign.toml` and each of the sub-folders `reads` that exists are inputs (no output may lie
/// in them).
pub fn campaign_inputs(
    outs: &mut nlos_io::outputs::Outputs,
    dir: &std::path::Path,
    reads: &[&str],
) -> anyhow::Result<()> {
    outs.protect(dir)?.input(&dir.join("campaign.toml"))?;
    for r in reads {
        let p = dir.join(r);
        if p.exists() {
            outs.input(&p)?;
        }
    }
    Ok(())
}

/// Provenance of an output of `tool` made from `inputs`.
pub fn provenance(tool: &str, inputs: Vec<String>) -> Provenance {
    Provenance::now(tool, VERSION, inputs)
}

/// A number for a message: at most six significant digits, in exponent form outside 1e-4..1e7
/// (a value of 1e308 must not become a line of 300 digits).
pub fn num(x: f64) -> String {
    if !x.is_finite() || x == 0.0 {
        return format!("{x}");
    }
    let e = x.abs().log10().floor() as i32;
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (-4..=6).contains(&e) {
        let dec = (5 - e).max(0) as usize;
        trim(format!("{x:.dec$}"))
    } else {
        let s = format!("{x:.5e}");
        let (m, ex) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{ex}", trim(m.to_string()))
    }
}

/// `s` cut to at most `max` characters (with an ellipsis).
pub fn clip(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        return s.to_string();
    }
    let mut out: String = s.chars().take(max.saturating_sub(1)).collect();
    out.push('…');
    out
}

/// Every number of more than 12 characters in a message written compactly ([`num`]).
pub fn compact_numbers(msg: &str) -> String {
    let is_num_char = |c: char| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '-' | '+');
    let mut out = String::with_capacity(msg.len());
    let mut token = String::new();
    let flush = |token: &mut String, out: &mut String| {
        let long = token.chars().filter(|c| c.is_ascii_digit()).count() > 12;
        match token.parse::<f64>() {
            Ok(v) if long => out.push_str(&num(v)),
            _ => out.push_str(token),
        }
        token.clear();
    };
    for c in msg.chars() {
        if is_num_char(c) && (c.is_ascii_digit() || !token.is_empty() || c == '-' || c == '.') {
            token.push(c);
        } else {
            flush(&mut token, &mut out);
            out.push(c);
        }
    }
    flush(&mut token, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(1e308), "1e308");
        assert_eq!(num(-2.5e-7), "-2.5e-7");
        assert_eq!(num(0.30000000000000004), "0.3");
        assert_eq!(num(123.456789), "123.457");
        assert_eq!(num(-2000007.0), "-2000007");
        let long = format!("x: {} is bad", 1e308f64);
        assert_eq!(compact_numbers(&long), "x: 1e308 is bad");
        assert_eq!(
            compact_numbers("row 12, t1-summary.csv: 0.5"),
            "row 12, t1-summary.csv: 0.5"
        );
        assert_eq!(clip("abcdef", 4), "abc…");
    }
}
