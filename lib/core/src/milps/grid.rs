//! Switching edges and the switching grid they lie on.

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
    let mut d: Vec<f64> = axis
        .windows(2)
        .map(|p| (p[1] - p[0]).abs())
        .filter(|v| v.is_finite())
        .collect();
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let sigma = d[d.len() / 2] / 0.954;
    8.0 * sigma * (2.0 / w as f64).sqrt()
}

/// The switching edges of a magnetometer: instants where the field steps. Means of `w` samples
/// before and after each sample are compared (`threshold` in signal units on the norm of the three
/// differences); each step above it gives one edge, midway between the two samples around the
/// largest difference (refined to a fraction of a sample by a parabola through the neighbouring
/// scores), and edges are at least `min_sep` apart.
pub fn detect_edges(
    t: &[f64],
    mag: [&[f64]; 3],
    w: usize,
    threshold: f64,
    min_sep: f64,
) -> Vec<f64> {
    let n = t.len();
    let mut edges: Vec<f64> = Vec::new();
    if n < 2 * w + 2 || w == 0 {
        return edges;
    }
    let mut pre = [vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; n + 1]];
    for ax in 0..3 {
        for i in 0..n {
            pre[ax][i + 1] = pre[ax][i] + mag[ax][i];
        }
    }
    let step = |i: usize| -> f64 {
        (0..3)
            .map(|ax| ((pre[ax][i + w] - pre[ax][i]) - (pre[ax][i] - pre[ax][i - w])).powi(2))
            .sum::<f64>()
            .sqrt()
            / w as f64
    };
    let mut i = w;
    while i + w < n {
        let s = step(i);
        if s > threshold && s.is_finite() {
            let mut best = (i, s);
            let mut j = i + 1;
            while j + w < n && t[j] - t[i] < min_sep {
                let sj = step(j);
                if sj > best.1 {
                    best = (j, sj);
                }
                j += 1;
            }
            // sub-sample position: the vertex of the parabola through the scores around the
            // maximum (a sample caught mid-switch shifts it continuously)
            let k = best.0;
            let (sm, s0, sp) = (
                if k > w { step(k - 1) } else { best.1 },
                best.1,
                if k + 1 + w < n { step(k + 1) } else { best.1 },
            );
            let den = sm - 2.0 * s0 + sp;
            let delta = if den < 0.0 {
                (0.5 * (sm - sp) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            let mid = 0.5 * (t[k - 1] + t[k]);
            let dt = if delta >= 0.0 {
                t[(k + 1).min(n - 1)] - t[k]
            } else {
                t[k] - t[k - 1]
            };
            edges.push(mid + delta * dt);
            i = j;
        } else {
            i += 1;
        }
    }
    edges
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
