//! Floor height: the two ramps of the test field (seed 7.1: humps about 7 m long and 1 m high),
//! as trapezoids smoothed over the wheelbase so that pitch and pitch rate stay finite.

use nlos_core::geometry::P2;
use nlos_core::testfield::{Ramp, TestField};

/// One hump, resolved against its control point.
#[derive(Debug, Clone)]
pub struct Hump {
    centre: P2,
    axis: [f64; 2],
    height: f64,
    plateau: f64,
    ramp_len: f64,
    half_width: f64,
    smoothing: f64,
}

/// The floor: sum of humps (empty in the 2D scenario).
#[derive(Debug, Clone, Default)]
pub struct Terrain {
    /// the humps
    pub humps: Vec<Hump>,
}

impl Hump {
    /// A hump from the floor plan's ramp and its control point's height.
    pub fn new(r: &Ramp, centre: P2, height: f64, smoothing: f64) -> Self {
        let a = r.axis_deg.to_radians();
        Self {
            centre,
            axis: [a.cos(), a.sin()],
            height,
            plateau: r.plateau_m,
            ramp_len: (r.length_m - r.plateau_m) / 2.0,
            half_width: r.half_width_m,
            smoothing,
        }
    }
    /// Unsmoothed profile shape g(u) ∈ [0, 1].
    fn g(&self, u: f64) -> f64 {
        ((self.plateau / 2.0 + self.ramp_len - u.abs()) / self.ramp_len).clamp(0.0, 1.0)
    }
    /// g'(u)
    fn dg(&self, u: f64) -> f64 {
        let a = u.abs();
        if a > self.plateau / 2.0 && a < self.plateau / 2.0 + self.ramp_len {
            -u.signum() / self.ramp_len
        } else {
            0.0
        }
    }
    /// Antiderivative G(u) of g (odd).
    fn big_g(&self, u: f64) -> f64 {
        let x = u.abs();
        let p2 = self.plateau / 2.0;
        let l = p2 + self.ramp_len;
        let v = if x <= p2 {
            x
        } else if x <= l {
            p2 + (l * (x - p2) - (x * x - p2 * p2) / 2.0) / self.ramp_len
        } else {
            p2 + self.ramp_len / 2.0
        };
        v * u.signum()
    }
    /// Along-axis and across-axis coordinates of a point.
    fn local(&self, p: P2) -> (f64, f64) {
        let d = [p[0] - self.centre[0], p[1] - self.centre[1]];
        (
            d[0] * self.axis[0] + d[1] * self.axis[1],
            -d[0] * self.axis[1] + d[1] * self.axis[0],
        )
    }
    /// Height and its derivatives along the axis: (z, dz/du, d²z/du²), and the axis.
    fn eval(&self, p: P2) -> Option<(f64, f64, f64)> {
        let (u, w) = self.local(p);
        if w.abs() > self.half_width {
            return None;
        }
        let b = self.smoothing / 2.0;
        let k = self.height / self.smoothing;
        Some((
            k * (self.big_g(u + b) - self.big_g(u - b)),
            k * (self.g(u + b) - self.g(u - b)),
            k * (self.dg(u + b) - self.dg(u - b)),
        ))
    }
    /// Along-axis positions of the four edges (the shocks happen there).
    pub fn edges(&self) -> [f64; 4] {
        let p2 = self.plateau / 2.0;
        [-p2 - self.ramp_len, -p2, p2, p2 + self.ramp_len]
    }
    /// Along-axis coordinate of a point if it lies within the hump's band.
    pub fn along(&self, p: P2) -> Option<f64> {
        let (u, w) = self.local(p);
        (w.abs() <= self.half_width).then_some(u)
    }
}

impl Terrain {
    /// The floor of a test field; `two_d` removes the ramps (seed 7.4).
    pub fn new(tf: &TestField, two_d: bool, smoothing: f64) -> Self {
        if two_d {
            return Self::default();
        }
        let humps = tf
            .floor_plan
            .ramps
            .iter()
            .filter_map(|r| {
                tf.point(&r.point, false)
                    .map(|p| Hump::new(r, [p.x, p.y], p.z, smoothing))
            })
            .collect();
        Self { humps }
    }

    /// Floor height at `p` and its first and second derivative along the direction `heading`
    /// for a path of curvature `kappa`: (z, dz/ds, d²z/ds²).
    pub fn along_path(&self, p: P2, heading: f64, kappa: f64) -> (f64, f64, f64) {
        let t = [heading.cos(), heading.sin()];
        let n = [-t[1], t[0]];
        let mut out = (0.0, 0.0, 0.0);
        for h in &self.humps {
            if let Some((z, dz, ddz)) = h.eval(p) {
                let ta = t[0] * h.axis[0] + t[1] * h.axis[1];
                let na = n[0] * h.axis[0] + n[1] * h.axis[1];
                out.0 += z;
                out.1 += dz * ta;
                out.2 += ddz * ta * ta + dz * kappa * na;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hump() -> Hump {
        let r = Ramp {
            point: "p2".into(),
            axis_deg: 0.0,
            length_m: 7.0,
            plateau_m: 1.0,
            half_width_m: 1.5,
        };
        Hump::new(&r, [15.54, 2.02], 1.02, 0.3)
    }

    #[test]
    fn height_at_top_and_outside_and_derivatives_by_finite_differences() {
        let h = hump();
        let t = Terrain { humps: vec![h] };
        assert!((t.along_path([15.54, 2.02], 0.0, 0.0).0 - 1.02).abs() < 1e-12);
        assert_eq!(t.along_path([10.0, 2.0], 0.0, 0.0).0, 0.0);
        assert_eq!(t.along_path([15.54, 5.0], 0.0, 0.0).0, 0.0);
        let eps = 1e-5;
        for x in [12.2, 12.5, 13.0, 14.0, 14.9, 15.2, 16.1, 18.0, 18.9] {
            let (z0, d, dd) = t.along_path([x, 2.0], 0.0, 0.0);
            let zp = t.along_path([x + eps, 2.0], 0.0, 0.0);
            let zm = t.along_path([x - eps, 2.0], 0.0, 0.0);
            assert!(((zp.0 - zm.0) / (2.0 * eps) - d).abs() < 1e-6, "dz at {x}");
            assert!(
                ((zp.1 - zm.1) / (2.0 * eps) - dd).abs() < 1e-4,
                "ddz at {x}"
            );
            assert!((0.0..=1.02 + 1e-12).contains(&z0));
        }
        // slope on the ramp: 1.02 m over 3 m
        let (_, d, _) = t.along_path([13.5, 2.0], 0.0, 0.0);
        assert!((d - 1.02 / 3.0).abs() < 1e-12);
        // driving the other way flips the slope
        let (_, d2, _) = t.along_path([13.5, 2.0], std::f64::consts::PI, 0.0);
        assert!((d2 + d).abs() < 1e-12);
    }
}
