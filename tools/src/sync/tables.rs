//! What sync writes: the streams with t on the reference clock, clock_models.csv, ties.csv.

use nlos_core::sync::{ClockFit, Tie};
use nlos_io::{Column, Table};

use super::clocks::Clock;

/// A stream's t column mapped onto the reference clock, in place (one row group of it at a time,
/// [`nlos_io::table::rewrite_parquet`]).
pub fn map_t(t: &mut Table, fit: ClockFit) -> nlos_io::Result<()> {
    let v = t.f64s("t")?.iter().map(|&x| fit.to_ref(x)).collect();
    let i = t
        .names
        .iter()
        .position(|n| n == "t")
        .expect("f64s found it");
    t.columns[i] = Column::F64(v);
    Ok(())
}

/// synced/uwb.csv: raw/uwb.csv without the rows left out (`kept`), and a t column first (the
/// slot's start on the reference clock).
pub fn synced_uwb(kept: Table, fit: ClockFit, slot_s: f64) -> anyhow::Result<Table> {
    let mut uwb = kept;
    let slots = uwb.i64s("slot")?;
    uwb.names.insert(0, "t".into());
    let t = slots
        .iter()
        .map(|&s| fit.to_ref(s as f64 * slot_s))
        .collect();
    uwb.columns.insert(0, Column::F64(t));
    Ok(uwb)
}

/// The UWB stream's span on its own clock: the first slot's start to the last slot's end, s.
pub fn slot_span(raw: &Table, slot_s: f64) -> anyhow::Result<(f64, f64)> {
    let slots = raw.i64s("slot")?;
    let (lo, hi) = (slots.iter().min(), slots.iter().max());
    Ok(match (lo, hi) {
        (Some(&lo), Some(&hi)) => (lo as f64 * slot_s, (hi + 1) as f64 * slot_s),
        _ => (f64::NAN, f64::NAN),
    })
}

/// clock_models.csv: one row per clock (CONTRACT.md's columns, then `bound_s`: NaN where the
/// ties are not quantized).
pub fn clock_models(clocks: &[Clock]) -> Table {
    let num =
        |f: &dyn Fn(&ClockFit) -> f64| Column::F64(clocks.iter().map(|c| f(&c.fit)).collect());
    Table::new()
        .with(
            "clock",
            Column::Str(clocks.iter().map(|c| c.name.name().to_string()).collect()),
        )
        .with("offset_s", num(&|f| f.offset_s))
        .with("drift_ppm", num(&|f| f.drift_ppm))
        .with(
            "n_ties",
            Column::I64(clocks.iter().map(|c| c.fit.n_ties as i64).collect()),
        )
        .with("rms_residual_s", num(&|f| f.rms_residual_s))
        .with(
            "bound_s",
            Column::F64(
                clocks
                    .iter()
                    .map(|c| c.bound_s.unwrap_or(f64::NAN))
                    .collect(),
            ),
        )
}

/// ties.csv: every tie of every clock.
pub fn ties_table(clocks: &[Clock]) -> Table {
    let all: Vec<(&str, &Tie)> = clocks
        .iter()
        .flat_map(|c| c.ties.iter().map(move |t| (c.name.name(), t)))
        .collect();
    let num = |f: &dyn Fn(&Tie) -> f64| Column::F64(all.iter().map(|(_, t)| f(t)).collect());
    Table::new()
        .with(
            "clock",
            Column::Str(all.iter().map(|(n, _)| n.to_string()).collect()),
        )
        .with(
            "kind",
            Column::Str(all.iter().map(|(_, t)| t.kind.name().to_string()).collect()),
        )
        .with("t_clock", num(&|t| t.t_clock))
        .with("t_ref", num(&|t| t.t_ref))
        .with("residual_s", num(&|t| t.residual))
        .with(
            "flagged",
            Column::Bool(all.iter().map(|(_, t)| t.flagged).collect()),
        )
}
