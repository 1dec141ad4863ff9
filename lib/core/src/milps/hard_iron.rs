//! The magnetometer's hard-iron offset from its own samples (a sphere fit).

/// A magnetometer's hard-iron offset, fitted from its own samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardIron {
    /// offset in the body frame, mGs; z is 0, not fitted
    pub offset: [f64; 3],
    /// standard deviation of the x and y offsets from the fit, mGs
    pub sd: [f64; 2],
    /// radius of the fitted sphere, mGs
    pub radius: f64,
    /// rms of the radial residuals of the samples used, mGs
    pub rms: f64,
    /// samples used (finite, within 3 robust σ of the sphere)
    pub used: usize,
}

/// Hard-iron offset h = (h_x, h_y, 0) by a sphere fit: a magnetometer that turns in a constant
/// field reads m = Rᵀ B + h, so |m − h|² = |B|², i.e. 2 m_x h_x + 2 m_y h_y + (|B|² − h_x² − h_y²)
/// = |m|², linear in the three unknowns. h_z is not fitted: a platform that turns about its z
/// axis reads B_z + h_z throughout, and the sphere cannot tell the two apart (a free h_z came out
/// at −7 to −420 mGs on the simulated campaigns, whose offset is 1.5 mGs). Least squares over
/// the finite samples, then twice again without those whose radial residual exceeds 3 × 1.4826
/// × its median absolute deviation (the alternating fields next to a coil). `None` with fewer
/// than 10 samples or a singular fit. [`derotate`] of m − h then keeps the ambient field
/// constant across a curve's entry and exit, where a rotated h is not linear in time.
pub fn hard_iron_fit(mag: [&[f64]; 3]) -> Option<HardIron> {
    use nalgebra::{Matrix3, Vector3};
    let n = mag[0].len();
    let finite = |j: usize| (0..3).all(|a| mag[a][j].is_finite());
    let mut use_: Vec<bool> = (0..n).map(finite).collect();
    let mut last = None;
    for _ in 0..3 {
        let (mut ata, mut atb, mut k) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros(), 0usize);
        for j in (0..n).filter(|&j| use_[j]) {
            let r = Vector3::new(2.0 * mag[0][j], 2.0 * mag[1][j], 1.0);
            let y = mag[0][j].powi(2) + mag[1][j].powi(2) + mag[2][j].powi(2);
            ata += r * r.transpose();
            atb += r * y;
            k += 1;
        }
        if k < 10 {
            return None;
        }
        let inv = ata.try_inverse()?;
        let p = inv * atb;
        let h = [p[0], p[1], 0.0];
        let r2 = p[2] + h[0] * h[0] + h[1] * h[1];
        if r2.is_nan() || r2 <= 0.0 {
            return None;
        }
        let radius = r2.sqrt();
        let res: Vec<(usize, f64)> = (0..n)
            .filter(|&j| finite(j))
            .map(|j| {
                let d = (0..3)
                    .map(|a| (mag[a][j] - h[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                (j, d - radius)
            })
            .collect();
        let used: Vec<f64> = res
            .iter()
            .filter(|(j, _)| use_[*j])
            .map(|(_, r)| *r)
            .collect();
        let mut absr: Vec<f64> = used.iter().map(|r| r.abs()).collect();
        absr.sort_by(|a, b| a.total_cmp(b));
        let mad = absr[absr.len() / 2];
        let rms = (used.iter().map(|r| r * r).sum::<f64>() / used.len() as f64).sqrt();
        // σ of the algebraic residual |m|² − rᵀp ≈ 2·radius·(radial residual)
        let s2 = (2.0 * radius * rms).powi(2);
        last = Some(HardIron {
            offset: h,
            sd: [(inv[(0, 0)] * s2).sqrt(), (inv[(1, 1)] * s2).sqrt()],
            radius,
            rms,
            used: k,
        });
        let cut = 3.0 * 1.4826 * mad;
        for (j, r) in &res {
            use_[*j] = r.abs() <= cut;
        }
    }
    last
}
