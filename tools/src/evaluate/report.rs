//! eval/report.md: the MQA table, the readings check, what was not counted, each crossing, plots.

use std::fmt::Write as _;

use super::crossings::PointStatus;
use super::plots::OffScale;
use super::readings::READINGS_CUT;
use super::summary::fmt_opt;
use super::Evaluated;

/// What the report says besides the evaluation itself.
pub struct ReportContext<'a> {
    /// the runs left out of the plots
    pub off: &'a OffScale,
    /// the figures written as PNG (linked from the report), empty without PNG
    pub png: &'a [&'static str],
    /// --fuse-config, named in the readings section
    pub fuse_config: Option<&'a std::path::Path>,
}

/// The whole report.
pub fn report(ev: &Evaluated, ctx: &ReportContext) -> String {
    let mut r = String::new();
    header(&mut r, ev);
    if let Some(c) = &ev.clocks {
        writeln!(r, "\n## Clocks against the truth\n").unwrap();
        writeln!(
            r,
            "| clock | error at start (ms) | at end (ms) |\n| --- | --- | --- |"
        )
        .unwrap();
        for e in c {
            writeln!(
                r,
                "| {} | {:+.2} | {:+.2} |",
                e.clock,
                e.at_start * 1e3,
                e.at_end * 1e3
            )
            .unwrap();
        }
    }
    if let Some(readings) = &ev.readings {
        readings_section(&mut r, &readings.rows, ctx.fuse_config);
    }
    not_counted(&mut r, ev);
    per_crossing(&mut r, ev);
    if !ctx.png.is_empty() {
        writeln!(r, "\n## Plots\n").unwrap();
        if !ctx.off.runs.is_empty() {
            writeln!(
                r,
                "Left out of the plots{}: an xy MQA above 20 times the median of the runs.\n",
                ctx.off.note
            )
            .unwrap();
        }
        for n in ctx.png {
            writeln!(r, "![{n}]({n}.png)\n").unwrap();
        }
    }
    r
}

fn header(r: &mut String, ev: &Evaluated) {
    let cfg = ev.cfg;
    writeln!(r, "# Evaluation of campaign `{}`\n", cfg.name).unwrap();
    writeln!(
        r,
        "Route {}{}, {} control-point crossings from `{}`; {} track(s){}.\n",
        cfg.route,
        if cfg.reverse { " (return)" } else { "" },
        ev.crossings.list.len(),
        ev.crossings.path.display(),
        ev.tracks.len(),
        if ev.truth.is_some() {
            "; truth available"
        } else {
            "; no truth"
        }
    )
    .unwrap();
    writeln!(
        r,
        "## Mean square deviation at the control points (eq. 7.2)\n"
    )
    .unwrap();
    writeln!(r, "| run | method | points | MQA xy (m) | MQA z (m) | MQA yaw (°) | skipped | APE RMS (m) | APE max (m) |").unwrap();
    writeln!(r, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |").unwrap();
    for s in &ev.summaries {
        writeln!(
            r,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.run,
            s.method,
            s.n_points,
            fmt_opt(s.xy, 3),
            fmt_opt(s.z, 3),
            fmt_opt(s.yaw_deg, 2),
            s.n_skipped,
            fmt_opt(s.ape_rms, 3),
            fmt_opt(s.ape_max, 3)
        )
        .unwrap();
    }
}

fn readings_section(
    r: &mut String,
    rows: &[super::readings::ReadingRow],
    fuse_config: Option<&std::path::Path>,
) {
    writeln!(r, "\n## Readings against the truth\n").unwrap();
    writeln!(
        r,
        "Residual of each reading at the true state over the σ `fuse` gives it{}; mean z² of \
         those within {READINGS_CUT}σ against its 95 % band, the rest counted as gross. This \
         is the readings' share of any filter's NIS on them: where they dominate Q_vv, a \
         consistent filter's NIS follows these figures. MILPS: far \
         cycles (|b| < 10 mGs) against the truth's field at the flip, near ones against the \
         slot model at the true state (they carry the field's curvature over the slot).\n",
        fuse_config
            .map(|p| format!(" (`{}`)", p.display()))
            .unwrap_or_default()
    )
    .unwrap();
    writeln!(
        r,
        "| stream | component | n | mean z² | band | inside | beyond {READINGS_CUT}σ |"
    )
    .unwrap();
    writeln!(r, "| --- | --- | --- | --- | --- | --- | --- |").unwrap();
    for row in rows {
        let st = &row.stats;
        writeln!(
            r,
            "| {} | {} | {} | {:.3} | {:.3}–{:.3} | {} | {} |",
            row.stream,
            row.component,
            st.n,
            st.mean_z2,
            st.band.0,
            st.band.1,
            if st.inside() { "yes" } else { "**no**" },
            st.n_beyond
        )
        .unwrap();
    }
}

fn not_counted(r: &mut String, ev: &Evaluated) {
    let problems: Vec<_> = ev
        .points
        .iter()
        .filter(|p| p.status != PointStatus::Ok)
        .collect();
    if problems.is_empty() && ev.summaries.iter().all(|s| s.nan_rows == 0) {
        return;
    }
    writeln!(r, "\n## Not counted\n").unwrap();
    for s in ev.summaries.iter().filter(|s| s.nan_rows > 0) {
        writeln!(r, "- `{}`: {} rows hold NaN", s.run, s.nan_rows).unwrap();
    }
    for p in &problems {
        writeln!(
            r,
            "- `{}`: visit {} (`{}` at t = {:.3} s): {}",
            p.run, p.visit, p.point, p.t, p.status
        )
        .unwrap();
    }
}

fn per_crossing(r: &mut String, ev: &Evaluated) {
    writeln!(r, "\n## Per crossing (|dxy| / dz in m)\n").unwrap();
    write!(r, "| visit | point | t (s) |").unwrap();
    for s in &ev.summaries {
        write!(r, " {} |", s.method).unwrap();
    }
    writeln!(
        r,
        "\n| --- | --- | --- |{}",
        " --- |".repeat(ev.summaries.len())
    )
    .unwrap();
    for c in &ev.crossings.list {
        write!(r, "| {} | {} | {:.3} |", c.visit, c.point, c.t).unwrap();
        for s in &ev.summaries {
            let p = ev
                .points
                .iter()
                .find(|p| p.run == s.run && p.visit == c.visit)
                .unwrap();
            match p.dev {
                Some(d) => write!(r, " {:.3} / {:+.3} |", d.dxy, d.d[2]).unwrap(),
                None => write!(r, " {} |", p.status).unwrap(),
            }
        }
        writeln!(r).unwrap();
    }
}
