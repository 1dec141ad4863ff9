//! The noise coefficients as the table `allan` prints on stdout.

use std::fmt::Write as _;

use super::Channel;

/// A coefficient as printed, or "not identifiable".
pub fn fmt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4e}"))
        .unwrap_or_else(|| "not identifiable".into())
}

/// The table: N, B at its τ, K and the unit per channel.
pub fn coefficient_report(channels: &[Channel]) -> String {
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
