//! The extraction plot: the signal in a window, each cluster's trend line at ±b.

use nlos_core::milps::{Cycle, Schedule};
use nlos_plot::TimeSeries;
use std::path::Path;

use super::stream::MagStream;

/// What the plot shows besides the stream.
pub struct PlotSpec<'a> {
    /// the time window, s (reference clock)
    pub window: [f64; 2],
    /// the schedule extracted with
    pub sched: &'a Schedule,
    /// the guard about each switching instant, s
    pub guard: f64,
    /// the method's name (for the title)
    pub method: &'a str,
}

/// The removed trend line through each cluster's level, and ±b around the slot mean, for one
/// axis and one cycle: two segments (t, value).
fn trend_segments(
    s: &MagStream,
    idx: &[usize],
    ax: usize,
    mean: f64,
    c: &Cycle,
    p: &PlotSpec,
) -> [(Vec<f64>, Vec<f64>); 2] {
    let (t, h) = (&s.t, p.sched.half_period);
    let level = c.b[ax];
    let (sa, sb) = if p.sched.positive_first {
        (level, -level)
    } else {
        (-level, level)
    };
    let in_slot: Vec<usize> = idx
        .iter()
        .copied()
        .filter(|&i| (t[i] - c.t).abs() < h)
        .collect();
    let slot_mean =
        in_slot.iter().map(|&i| s.mag[ax][i] - mean).sum::<f64>() / in_slot.len().max(1) as f64;
    let seg = |x0: f64, x1: f64, v: f64| {
        let xs = vec![x0, x1];
        let ys = xs
            .iter()
            .map(|x| slot_mean + v + c.slope[ax] * (x - c.t))
            .collect();
        (xs, ys)
    };
    [
        seg(c.t - h + p.guard, c.t - p.guard, sa),
        seg(c.t + p.guard, c.t + h - p.guard, sb),
    ]
}

/// Plot the (derotated, offset-free) magnetometer in the window with the cycles' trend lines.
pub fn plot(path: &Path, s: &MagStream, cycles: &[Cycle], p: &PlotSpec) -> anyhow::Result<()> {
    let w = p.window;
    let idx: Vec<usize> = (0..s.t.len())
        .filter(|&i| s.t[i] >= w[0] && s.t[i] <= w[1])
        .collect();
    let mut series = Vec::new();
    let mut colors = Vec::new();
    for (ax, name) in ["mag_x", "mag_y", "mag_z"].iter().enumerate() {
        // each axis about its window mean, so that the three share one axis
        let mean = idx.iter().map(|&i| s.mag[ax][i]).sum::<f64>() / idx.len().max(1) as f64;
        series.push((
            format!("{name} (window mean {mean:.1} mGs removed)"),
            idx.iter().map(|&i| s.t[i]).collect(),
            idx.iter().map(|&i| s.mag[ax][i] - mean).collect(),
        ));
        colors.push(ax);
        for c in cycles.iter().filter(|c| c.t > w[0] && c.t < w[1]) {
            for (xs, ys) in trend_segments(s, &idx, ax, mean, c, p) {
                series.push((String::new(), xs, ys));
                colors.push(ax);
            }
        }
    }
    let fig = TimeSeries {
        title: format!(
            "magnetometer, {} .. {} s: clusters with their trend lines at ±b ({} method)",
            w[0], w[1], p.method
        ),
        x_label: "t (s, reference clock)".into(),
        y_label: "field about the window mean (mGs)".into(),
        series,
        y_from_zero: false,
        colors,
    };
    nlos_plot::save(path, (1400, 600), &fig)?;
    Ok(())
}
