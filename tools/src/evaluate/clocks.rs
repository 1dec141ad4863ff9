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
}

impl ClockError {
    /// The largest over the campaign (the models are linear: at one of the ends), s.
    pub fn max(&self) -> f64 {
        self.at_start.abs().max(self.at_end.abs())
    }
}

/// (offset_s, drift_ppm) by clock name.
fn models(path: &Path) -> anyhow::Result<Vec<(String, f64, f64)>> {
    let t = Table::read(path)?;
    let (c, o, d) = (t.strs("clock")?, t.f64s("offset_s")?, t.f64s("drift_ppm")?);
    Ok((0..c.len()).map(|i| (c[i].clone(), o[i], d[i])).collect())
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
    for (clock, o, d) in models(&est)? {
        let Some((_, to, td)) = truth.iter().find(|(c, _, _)| *c == clock) else {
            continue;
        };
        // the sensor times of reference 0 and t_end under the true model
        let to_clock = |r: f64| (r - to) / (1.0 + td * 1e-6);
        let err = |r: f64| {
            let tc = to_clock(r);
            (o + (1.0 + d * 1e-6) * tc) - r
        };
        out.push(ClockError {
            clock,
            at_start: err(0.0),
            at_end: err(t_end),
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
}
