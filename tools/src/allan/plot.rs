//! The log-log plot: each channel's deviations with their confidence band, the fitted
//! slope −1/2 and +1/2 lines and B·0.664 at its τ.

use nlos_core::allan::Kind;
use nlos_plot::{LogLog, Series, Style};

use super::report::fmt;
use super::Channel;

/// The fitted lines and the bias-instability marker of one channel.
fn fits(c: &Channel, color: usize) -> Vec<Series> {
    let k = &c.coeffs;
    let mut series = Vec::new();
    let line = |range: (f64, f64), f: &dyn Fn(f64) -> f64| {
        let xs = vec![range.0 / 2.0, range.1 * 2.0];
        Series {
            name: String::new(),
            y: xs.iter().map(|&t| f(t)).collect(),
            x: xs,
            band: None,
            style: Style::Thin,
            color,
        }
    };
    if let Some(n) = k.random_walk.value {
        series.push(line(k.random_walk.range, &|t| n / t.sqrt()));
    }
    if let Some(kk) = k.rate_random_walk.value {
        series.push(line(k.rate_random_walk.range, &|t| kk * (t / 3.0).sqrt()));
    }
    if let Some(b) = k.bias_instability.value {
        series.push(Series {
            name: String::new(),
            x: vec![k.bias_instability.tau],
            y: vec![b * 0.664],
            band: None,
            style: Style::Markers,
            color,
        });
    }
    series
}

/// The figure of every channel; `input` names the file in the title.
pub fn figure(channels: &[Channel], kind: Kind, input: &str) -> LogLog {
    let mut series = Vec::new();
    let mut notes = Vec::new();
    for (i, c) in channels.iter().enumerate() {
        series.push(Series {
            name: c.name.clone(),
            x: c.points.iter().map(|p| p.tau).collect(),
            y: c.points.iter().map(|p| p.dev).collect(),
            band: Some((
                c.points.iter().map(|p| p.ci_low).collect(),
                c.points.iter().map(|p| p.ci_high).collect(),
            )),
            style: Style::LineMarkers,
            color: i,
        });
        series.extend(fits(c, i));
        let k = &c.coeffs;
        notes.push(format!(
            "{}: N = {} {u}*sqrt(s), B = {} {u}, K = {} {u}/sqrt(s)   (thin lines: slope -1/2 and +1/2 fits; triangle: B·0.664 at its tau)",
            c.name,
            fmt(k.random_walk.value),
            fmt(k.bias_instability.value),
            fmt(k.rate_random_walk.value),
            u = c.unit
        ));
    }
    LogLog {
        title: format!("{} of {input}", kind.name()),
        x_label: "tau (s)".into(),
        y_label: format!("{} [signal unit]", kind.name()),
        series,
        notes,
    }
}
