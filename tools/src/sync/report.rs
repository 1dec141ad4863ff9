//! synced/report.md and the clock table sync prints.

use nlos_core::sync::{Tie, TieKind};
use std::fmt::Write as _;

use super::clocks::Clock;
use crate::uwb::BadRow;

/// The report: the models, the UWB rows left out, each clock's ties and warnings.
pub fn report(name: &str, clocks: &[Clock], skipped_uwb: &[BadRow]) -> String {
    let mut r = String::new();
    writeln!(r, "# Clock models of `{name}`\n\n`t_ref = offset_s + (1 + drift_ppm·10⁻⁶)·t_clock`, reference = camera.\n").unwrap();
    writeln!(r, "| clock | offset (s) | drift (ppm) | ties | flagged | rms residual (ms) | drift fitted | bound (ms) |\n| --- | --- | --- | --- | --- | --- | --- | --- |").unwrap();
    for c in clocks {
        writeln!(
            r,
            "| {} | {:.6} | {:.2} | {} | {} | {:.2} | {} | {} |",
            c.name.name(),
            c.fit.offset_s,
            c.fit.drift_ppm,
            c.fit.n_ties,
            c.ties.iter().filter(|t| t.flagged).count(),
            c.fit.rms_residual_s * 1e3,
            c.fit.with_drift,
            bound_ms(c)
        )
        .unwrap();
    }
    if !skipped_uwb.is_empty() {
        writeln!(
            r,
            "\n## UWB rows left out (--skip-bad-rows): {}\n",
            skipped_uwb.len()
        )
        .unwrap();
        for b in skipped_uwb {
            writeln!(r, "- {}", b.message).unwrap();
        }
    }
    for c in clocks {
        clock_section(&mut r, c);
    }
    if clocks.iter().any(|c| c.bound_s.is_some()) {
        writeln!(r, "\nbound: the largest mapping error over the ties' span of any clock that shows the slots read off the screen; a frame places its slot to half a slot, so readings at the same phase of the slot (frames whole seconds apart) leave nearly 13.5 ms.").unwrap();
    }
    r
}

/// The bound in ms, or a dash.
fn bound_ms(c: &Clock) -> String {
    c.bound_s
        .map_or_else(|| "–".to_string(), |b| format!("{:.2}", b * 1e3))
}

/// One clock's warnings and ties; the unflagged coil flips as one row with their rms.
fn clock_section(r: &mut String, c: &Clock) {
    writeln!(r, "\n## {}\n", c.name.name()).unwrap();
    for w in &c.warnings {
        writeln!(r, "- **warning:** {w}").unwrap();
    }
    writeln!(
        r,
        "\n| kind | t_clock (s) | t_ref (s) | residual (ms) | |\n| --- | --- | --- | --- | --- |"
    )
    .unwrap();
    let flip = |t: &Tie| t.kind == TieKind::CoilFlip;
    for t in c.ties.iter().filter(|t| !flip(t) || t.flagged) {
        let note = if t.flagged {
            "**flagged, left out**"
        } else {
            ""
        };
        writeln!(
            r,
            "| {} | {:.4} | {:.4} | {:+.2} | {note} |",
            t.kind.name(),
            t.t_clock,
            t.t_ref,
            t.residual * 1e3
        )
        .unwrap();
    }
    let flips: Vec<&Tie> = c.ties.iter().filter(|t| flip(t) && !t.flagged).collect();
    if !flips.is_empty() {
        let rms =
            (flips.iter().map(|t| t.residual.powi(2)).sum::<f64>() / flips.len() as f64).sqrt();
        writeln!(
            r,
            "| coil_flip × {} | | | rms {:.2} | |",
            flips.len(),
            rms * 1e3
        )
        .unwrap();
    }
}

/// The table printed on stdout.
pub fn printed(clocks: &[Clock]) -> String {
    let mut s = format!(
        "{:<11} {:>16} {:>12} {:>6} {:>8} {:>10} {:>9}\n",
        "clock", "offset_s", "drift_ppm", "ties", "flagged", "rms_ms", "bound_ms"
    );
    for c in clocks {
        writeln!(
            s,
            "{:<11} {:>16.6} {:>12.3} {:>6} {:>8} {:>10.2} {:>9}",
            c.name.name(),
            c.fit.offset_s,
            c.fit.drift_ppm,
            c.fit.n_ties,
            c.ties.iter().filter(|t| t.flagged).count(),
            c.fit.rms_residual_s * 1e3,
            bound_ms(c)
        )
        .unwrap();
    }
    s
}
