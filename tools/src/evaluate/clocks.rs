//! The clocks `sync` recovered against the truth's (eval/clocks.csv): the mapping error of each
//! sensor clock over the campaign, |t_ref(model) − t_ref(truth)| at the same sensor time.

use nlos_io::{Column, Table};
use std::path::Path;

/// One clock's mapping error over the campaign.
pub struct ClockError {
    /// the clock (uwb, imu_mobile, imu_ref)
    pub clock: String,
    /// at the campaign's start, s
    pub at_start: f64,
    /// at its end, s
    pub at_end: f64,
    /// the bound sync stated for the model (NaN where it states none), s
    pub bound: f64,
}

impl ClockError {
    /// The largest over the campaign (the models are linear: at one of the ends), s.
    pub fn max(&self) -> f64 {
        self.at_start.abs().max(self.at_end.abs())
    }
}

/// A clock model as a file states it.
struct Model {
    clock: String,
    offset_s: f64,
    drift_ppm: f64,
    /// `bound_s` where the file has it, else NaN
    bound_s: f64,
}

/// The models of a clock_models.csv or truth/clocks.csv.
fn models(path: &Path) -> anyhow::Result<Vec<Model>> {
    let t = Table::read(path)?;
    let (c, o, d) = (t.strs("clock")?, t.f64s("offset_s")?, t.f64s("drift_ppm")?);
    let b = if t.has("bound_s") {
        t.f64s_with_nan("bound_s")?
    } else {
        vec![f64::NAN; c.len()]
    };
    Ok((0..c.len())
        .map(|i| Model {
            clock: c[i].clone(),
            offset_s: o[i],
            drift_ppm: d[i],
            bound_s: b[i],
        })
        .collect())
}

/// Every clock of synced/clock_models.csv against truth/clocks.csv over reference times
/// [0, `t_end`]; `None` when either file is missing.
pub fn clock_errors(dir: &Path, t_end: f64) -> anyhow::Result<Option<Vec<ClockError>>> {
    let (est, truth) = (
        dir.join("synced/clock_models.csv"),
        dir.join("truth/clocks.csv"),
    );
    if !est.exists() || !truth.exists() {
        return Ok(None);
    }
    let truth = models(&truth)?;
    let mut out = Vec::new();
    for m in models(&est)? {
        let Some(tm) = truth.iter().find(|t| t.clock == m.clock) else {
            continue;
        };
        let (o, d, to, td) = (m.offset_s, m.drift_ppm, tm.offset_s, tm.drift_ppm);
        // the sensor times of reference 0 and t_end under the true model
        let to_clock = |r: f64| (r - to) / (1.0 + td * 1e-6);
        let err = |r: f64| {
            let tc = to_clock(r);
            (o + (1.0 + d * 1e-6) * tc) - r
        };
        out.push(ClockError {
            clock: m.clock,
            at_start: err(0.0),
            at_end: err(t_end),
            bound: m.bound_s,
        });
    }
    Ok(Some(out))
}

/// eval/clocks.csv.
pub fn clocks_table(campaign: &str, rows: &[ClockError]) -> Table {
    let ms =
        |f: &dyn Fn(&ClockError) -> f64| Column::F64(rows.iter().map(|r| f(r) * 1e3).collect());
    Table::new()
        .with(
            "campaign",
            Column::Str(vec![campaign.to_string(); rows.len()]),
        )
        .with(
            "clock",
            Column::Str(rows.iter().map(|r| r.clock.clone()).collect()),
        )
        .with("error_start_ms", ms(&|r| r.at_start))
        .with("error_end_ms", ms(&|r| r.at_end))
        .with("max_error_ms", ms(&|r| r.max()))
        .with("bound_ms", ms(&|r| r.bound))
}
