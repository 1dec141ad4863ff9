//! The deviations table and the noise-coefficient table (with Kalibr's two densities).

use nlos_core::allan::{Coefficient, Kind, Point};
use nlos_io::{Column, Table};

use super::Channel;

/// One row of the coefficient table.
pub struct CoeffRow {
    /// the channel
    pub channel: String,
    /// the coefficient's name
    pub name: &'static str,
    /// its value, `None` where not identifiable
    pub value: Option<f64>,
    /// its unit
    pub unit: String,
    /// the τ it was read at
    pub tau: f64,
    /// the τ range of its fit
    pub range: (f64, f64),
}

/// The deviations: one row per channel and τ.
pub fn deviations_table(channels: &[Channel], kind: Kind) -> Table {
    let rows: Vec<(&Channel, &Point)> = channels
        .iter()
        .flat_map(|c| c.points.iter().map(move |p| (c, p)))
        .collect();
    let num = |f: &dyn Fn(&Point) -> f64| Column::F64(rows.iter().map(|(_, p)| f(p)).collect());
    let count =
        |f: &dyn Fn(&Point) -> usize| Column::I64(rows.iter().map(|(_, p)| f(p) as i64).collect());
    Table::new()
        .with(
            "channel",
            Column::Str(rows.iter().map(|(c, _)| c.name.clone()).collect()),
        )
        .with("tau_s", num(&|p| p.tau))
        .with("n_clusters", count(&|p| p.n_clusters))
        .with("dev", num(&|p| p.dev))
        .with("ci_low", num(&|p| p.ci_low))
        .with("ci_high", num(&|p| p.ci_high))
        .with("edf", num(&|p| p.edf))
        .with("m", count(&|p| p.m))
        .with(
            "kind",
            Column::Str(vec![kind.name().to_string(); rows.len()]),
        )
}

/// N, B, K per channel, and Kalibr's noise model: continuous white-noise density = N, random
/// walk = K.
pub fn coefficient_rows(channels: &[Channel]) -> Vec<CoeffRow> {
    let mut cr = Vec::new();
    for c in channels {
        let (u, k) = (&c.unit, &c.coeffs);
        let row = |name: &'static str, co: &Coefficient, unit: String| CoeffRow {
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
    cr
}

/// The coefficient table (--coeffs).
pub fn coefficient_table(cr: &[CoeffRow]) -> Table {
    let when = |f: &dyn Fn(&CoeffRow) -> f64| {
        Column::OptF64(cr.iter().map(|r| r.value.map(|_| f(r))).collect())
    };
    Table::new()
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
        .with("tau_s", when(&|r| r.tau))
        .with("from_tau_s", when(&|r| r.range.0))
        .with("to_tau_s", when(&|r| r.range.1))
        .with(
            "identifiable",
            Column::Bool(cr.iter().map(|r| r.value.is_some()).collect()),
        )
}
