//! Switching edges and the switching grid they lie on.

use super::edge_stream::{EdgeStream, ThresholdStream};
use super::extract::line_fit;

/// Detected switching grid: switching instants (every Δt_u) at `phase + k·half_period`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// one switching instant, s
    pub phase: f64,
    /// Δt_u, s
    pub half_period: f64,
    /// number of edges used
    pub edges: usize,
    /// rms of the edges about the grid, s
    pub rms: f64,
}

/// The step threshold for [`detect_edges`] and [`detect_grid`] with windows of `w` samples: 8 × the
/// standard deviation of the difference of two window means, σ·sqrt(2/w), with the sample noise σ
/// estimated from the median |Δ| of consecutive samples of one axis (0.954σ for white noise; NaN
/// differences are ignored).
pub fn edge_threshold(axis: &[f64], w: usize) -> f64 {
    let mut s = ThresholdStream::default();
    s.push(axis);
    s.finish(w)
}

/// The switching edges of a magnetometer: instants where the field steps. Means of `w` samples
/// before and after each sample are compared (`threshold` in signal units on the norm of the three
/// differences); each step above it gives one edge, midway between the two samples around the
/// largest difference (refined to a fraction of a sample by a parabola through the neighbouring
/// scores), and edges are at least `min_sep` apart. A batch at a time: [`EdgeStream`].
pub fn detect_edges(
    t: &[f64],
    mag: [&[f64]; 3],
    w: usize,
    threshold: f64,
    min_sep: f64,
) -> Vec<f64> {
    // pushed in chunks: the stream then holds a few windows, not a copy of the recording
    let mut s = EdgeStream::new(w, threshold, min_sep);
    for a in (0..t.len()).step_by(1 << 16) {
        let b = (a + (1 << 16)).min(t.len());
        s.push(&t[a..b], mag.map(|m| &m[a..b]));
    }
    s.finish()
}

/// Detect the switching grid of a static magnetometer (e.g. the reference IMU): its edges
/// ([`detect_edges`], at least half a period apart), then the least-squares line through the edge
/// times against their integer indices, with `approx_half_period` only used to number the edges.
pub fn detect_grid(
    t: &[f64],
    mag: [&[f64]; 3],
    w: usize,
    threshold: f64,
    approx_half_period: f64,
) -> Option<Grid> {
    let edges = detect_edges(t, mag, w, threshold, 0.5 * approx_half_period);
    if edges.len() < 3 {
        return None;
    }
    let k: Vec<f64> = edges
        .iter()
        .map(|&e| ((e - edges[0]) / approx_half_period).round())
        .collect();
    let fit = line_fit(&k, &edges, 1);
    let (mean_e, slope, mean_k, var) = (fit.mean_y, fit.slope, fit.mean_x, fit.var);
    let phase = mean_e - slope * mean_k;
    Some(Grid {
        phase,
        half_period: slope,
        edges: edges.len(),
        rms: var.max(0.0).sqrt(),
    })
}
