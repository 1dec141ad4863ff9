//! Clock models from quantized ties (the UWB slot read off a filmed screen, seed 7.2.2).
//!
//! A frame showing slot k says only that the frame's time lay inside the slot: the tie at the
//! slot's middle is off by at most half a slot, uniformly, not normally. The models consistent
//! with every tie form a convex polygon in (offset, drift); the one that minimises the worst-case
//! mapping error over the ties' span passes through the middle of the polygon's range at each end
//! of the span, and half that range is a bound the true clock cannot exceed (given the ties).
//! Least squares through the slot middles can be off by up to a whole half slot when the readings
//! fall at the same phase of the slot (frames whole seconds apart: 1 s = 37.04 slots).

use crate::sync::{ClockFit, Tie};

/// The model in the middle of the window, and how far the true clock can be from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockWindow {
    /// the model minimising the worst-case mapping error over the span
    pub fit: ClockFit,
    /// the largest mapping error any model consistent with the ties has against `fit`, s
    pub bound_s: f64,
}

/// A tie's constraint in centred coordinates: |r − a − β·u| ≤ h.
#[derive(Debug, Clone, Copy)]
struct Band {
    u: f64,
    r: f64,
}

/// A feasible (a, β): a corner of the polygon.
#[derive(Debug, Clone, Copy)]
struct Corner {
    a: f64,
    beta: f64,
}

/// The window of the unflagged ties of half-width `half_s`, its bound taken over the ties' span
/// and `over` (sensor clock, s: the stream the model maps); drift only if the ties span at least
/// `min_span_s`. `None` when no model meets every tie (a misread or a late frame): the caller
/// keeps least squares.
pub fn quantized_window(
    ties: &[Tie],
    half_s: f64,
    min_span_s: f64,
    over: (f64, f64),
) -> Option<ClockWindow> {
    let used: Vec<&Tie> = ties.iter().filter(|t| !t.flagged).collect();
    if used.is_empty() {
        return None;
    }
    let n = used.len() as f64;
    let c = used.iter().map(|t| t.t_clock).sum::<f64>() / n;
    let ybar = used.iter().map(|t| t.t_ref).sum::<f64>() / n;
    // r = y − ȳ − u keeps the unknowns small: a ≈ offset residue, β = drift
    let bands: Vec<Band> = used
        .iter()
        .map(|t| Band {
            u: t.t_clock - c,
            r: t.t_ref - ybar - (t.t_clock - c),
        })
        .collect();
    let (lo, hi) = bands
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |s, b| {
            (s.0.min(b.u), s.1.max(b.u))
        });
    let with_drift = hi - lo >= min_span_s && bands.len() >= 3;
    let corners = if with_drift {
        corners(&bands, half_s)
    } else {
        offset_range(&bands, half_s)
    };
    if corners.is_empty() {
        return None;
    }
    let range = |u: f64| {
        corners
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |s, k| {
                let v = k.a + k.beta * u;
                (s.0.min(v), s.1.max(v))
            })
    };
    // the error is linear in u: largest at the ends of what must be covered
    let (lo, hi) = (lo.min(over.0 - c), hi.max(over.1 - c));
    let (r_lo, r_hi) = (range(lo), range(hi));
    let (m_lo, m_hi) = (0.5 * (r_lo.0 + r_lo.1), 0.5 * (r_hi.0 + r_hi.1));
    let beta = if with_drift {
        (m_hi - m_lo) / (hi - lo)
    } else {
        0.0
    };
    let a = m_lo - beta * lo;
    let b = 1.0 + beta;
    let offset = ybar + a - b * c;
    let fit = fitted(&used, offset, b, with_drift);
    let bound_s = 0.5 * (r_lo.1 - r_lo.0).max(r_hi.1 - r_hi.0);
    Some(ClockWindow { fit, bound_s })
}

/// The model's summary over the ties it was drawn from.
fn fitted(used: &[&Tie], offset: f64, b: f64, with_drift: bool) -> ClockFit {
    let rms = (used
        .iter()
        .map(|t| (t.t_ref - (offset + b * t.t_clock)).powi(2))
        .sum::<f64>()
        / used.len() as f64)
        .sqrt();
    ClockFit {
        offset_s: offset,
        drift_ppm: (b - 1.0) * 1e6,
        n_ties: used.len(),
        rms_residual_s: rms,
        with_drift,
    }
}

/// Offset only: the interval every tie allows, as two corners with β = 0.
fn offset_range(bands: &[Band], h: f64) -> Vec<Corner> {
    let lo = bands
        .iter()
        .map(|b| b.r - h)
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = bands.iter().map(|b| b.r + h).fold(f64::INFINITY, f64::min);
    if lo > hi {
        return Vec::new();
    }
    vec![Corner { a: lo, beta: 0.0 }, Corner { a: hi, beta: 0.0 }]
}

/// Every corner of the polygon |r_i − a − β·u_i| ≤ h: the feasible crossings of two edges.
fn corners(bands: &[Band], h: f64) -> Vec<Corner> {
    let edges: Vec<(f64, f64)> = bands
        .iter()
        .flat_map(|b| [(b.u, b.r - h), (b.u, b.r + h)])
        .collect();
    let tol = 1e-9 * h.max(1e-3);
    let feasible = |k: &Corner| {
        bands
            .iter()
            .all(|b| (b.r - k.a - k.beta * b.u).abs() <= h + tol)
    };
    let mut out = Vec::new();
    for (i, p) in edges.iter().enumerate() {
        for q in &edges[i + 1..] {
            if (p.0 - q.0).abs() < 1e-9 {
                continue;
            }
            let beta = (p.1 - q.1) / (p.0 - q.0);
            let k = Corner {
                a: p.1 - beta * p.0,
                beta,
            };
            if feasible(&k) {
                out.push(k);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::sync::TieKind;

    const SLOT: f64 = 0.027;

    /// Frames at camera times `t` of a clock t_ref = off + (1 + d·10⁻⁶)·t_clock, tied at the
    /// middle of the slot each frame shows.
    fn screen(t: &[f64], off: f64, d: f64) -> Vec<Tie> {
        t.iter()
            .map(|&tr| {
                let slot = ((tr - off) / (1.0 + d * 1e-6) / SLOT).floor();
                Tie::new(
                    TieKind::UwbScreen,
                    (slot + 0.5) * SLOT,
                    tr,
                    SLOT / 12f64.sqrt(),
                )
            })
            .collect()
    }

    fn err_at(fit: &ClockFit, off: f64, d: f64, t_clock: f64) -> f64 {
        fit.to_ref(t_clock) - (off + (1.0 + d * 1e-6) * t_clock)
    }

    #[test]
    fn the_true_clock_lies_within_the_bound_and_random_phases_narrow_it() {
        let mut rng = Rng::new(7);
        let mut worst_ratio: f64 = 0.0;
        let mut bounds = Vec::new();
        for _ in 0..200 {
            let off = -33_000.0 + rng.uniform() * 10.0;
            let d = (rng.uniform() - 0.5) * 100.0;
            // two readings before, two after, at random frames of a 30 fps camera
            let frame = |rng: &mut Rng, base: f64| base + (rng.uniform() * 90.0).floor() / 30.0;
            let t: Vec<f64> = vec![
                frame(&mut rng, -5.0),
                frame(&mut rng, -5.0),
                frame(&mut rng, 400.0),
                frame(&mut rng, 400.0),
            ];
            let ties = screen(&t, off, d);
            // the stream starts before the first reading and ends after the last
            let over = (ties[0].t_clock - 2.0, ties[3].t_clock + 3.0);
            let w = quantized_window(&ties, 0.5 * SLOT, 60.0, over)
                .expect("the true clock is feasible");
            for t in [over.0, over.1, ties[0].t_clock, ties[3].t_clock] {
                let e = err_at(&w.fit, off, d, t).abs();
                worst_ratio = worst_ratio.max(e / w.bound_s);
            }
            bounds.push(w.bound_s);
        }
        assert!(
            worst_ratio <= 1.0 + 1e-6,
            "an error beyond the bound: {worst_ratio}"
        );
        bounds.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let median = bounds[bounds.len() / 2];
        assert!(
            median < 0.45 * SLOT && median > 0.1 * SLOT,
            "median bound {median}"
        );
    }

    #[test]
    fn frames_a_whole_second_apart_leave_almost_half_a_slot() {
        // 1 s = 37.04 slots: the second frame shows the same phase, so it adds 1 ms at most
        let ties = screen(&[-4.0, -3.0, 395.0, 396.0], -33_000.0, 20.0);
        let over = (ties[0].t_clock, ties[0].t_clock);
        let w = quantized_window(&ties, 0.5 * SLOT, 60.0, over).unwrap();
        assert!(
            w.bound_s > 0.45 * SLOT && w.bound_s <= 0.5 * SLOT,
            "{}",
            w.bound_s
        );
    }

    #[test]
    fn contradicting_ties_have_no_window_and_offset_only_is_an_interval() {
        let mut ties = screen(&[-4.0, -3.7, 395.0, 396.3], -33_000.0, 20.0);
        ties[1].t_ref += 0.05;
        let over = (ties[0].t_clock, ties[0].t_clock);
        assert!(quantized_window(&ties, 0.5 * SLOT, 60.0, over).is_none());
        let short = screen(&[-4.0, -3.9, -3.3], -33_000.0, 0.0);
        let over = (short[0].t_clock, short[0].t_clock);
        let w = quantized_window(&short, 0.5 * SLOT, 60.0, over).unwrap();
        assert!(!w.fit.with_drift && w.fit.drift_ppm == 0.0);
        assert!(err_at(&w.fit, -33_000.0, 0.0, short[0].t_clock).abs() <= w.bound_s);
    }
}
