//! Plane geometry for the floor plan: polygons, point-in-polygon, and the line-of-sight test of a
//! segment through a union of walkable polygons (corridors).

/// A point in the horizontal plane, metres.
pub type P2 = [f64; 2];

/// A simple polygon (vertices in order, closed implicitly).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Polygon(pub Vec<P2>);

impl Polygon {
    /// Axis-aligned rectangle.
    pub fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Polygon(vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    }

    /// Even-odd point-in-polygon test.
    pub fn contains(&self, p: P2) -> bool {
        let v = &self.0;
        let n = v.len();
        let mut inside = false;
        let mut j = n - 1;
        for i in 0..n {
            let (xi, yi) = (v[i][0], v[i][1]);
            let (xj, yj) = (v[j][0], v[j][1]);
            if (yi > p[1]) != (yj > p[1]) && p[0] < (xj - xi) * (p[1] - yi) / (yj - yi) + xi {
                inside = !inside;
            }
            j = i;
        }
        inside
    }

    /// Edges as pairs of points.
    pub fn edges(&self) -> impl Iterator<Item = (P2, P2)> + '_ {
        let n = self.0.len();
        (0..n).map(move |i| (self.0[i], self.0[(i + 1) % n]))
    }

    /// Signed area (positive for counter-clockwise vertices).
    pub fn area(&self) -> f64 {
        self.edges()
            .map(|(a, b)| a[0] * b[1] - b[0] * a[1])
            .sum::<f64>()
            / 2.0
    }
}

/// Parameter `t ∈ [0, 1]` along `a→b` where it crosses segment `c→d`, if it does.
pub fn segment_crossing(a: P2, b: P2, c: P2, d: P2) -> Option<f64> {
    let r = [b[0] - a[0], b[1] - a[1]];
    let s = [d[0] - c[0], d[1] - c[1]];
    let den = r[0] * s[1] - r[1] * s[0];
    if den.abs() < 1e-15 {
        return None;
    }
    let q = [c[0] - a[0], c[1] - a[1]];
    let t = (q[0] * s[1] - q[1] * s[0]) / den;
    let u = (q[0] * r[1] - q[1] * r[0]) / den;
    if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
        Some(t)
    } else {
        None
    }
}

/// Whether the segment `a→b` lies entirely inside the union of `regions` (exactly: the segment is
/// cut at every crossing with a region boundary and the midpoint of every piece is tested).
pub fn segment_inside_union(a: P2, b: P2, regions: &[Polygon]) -> bool {
    let inside_any = |p: P2| regions.iter().any(|r| r.contains(p));
    let mut ts = vec![0.0, 1.0];
    for r in regions {
        for (c, d) in r.edges() {
            if let Some(t) = segment_crossing(a, b, c, d) {
                ts.push(t);
            }
        }
    }
    ts.sort_by(|x, y| x.partial_cmp(y).unwrap());
    ts.windows(2).all(|w| {
        let t = 0.5 * (w[0] + w[1]);
        inside_any([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
    }) && inside_any(a)
        && inside_any(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn l_shaped_union() {
        let regions = vec![
            Polygon::rect(0.0, 0.0, 10.0, 2.0),
            Polygon::rect(0.0, 0.0, 2.0, 10.0),
        ];
        assert!(segment_inside_union([0.5, 1.0], [9.5, 1.0], &regions));
        assert!(segment_inside_union([1.0, 9.0], [1.0, 0.5], &regions));
        // around the inner corner (2, 2): blocked
        assert!(!segment_inside_union([1.0, 9.0], [9.0, 1.0], &regions));
        // across the corner square but inside: fine
        assert!(segment_inside_union([0.5, 5.0], [1.5, 0.5], &regions));
        assert!(!segment_inside_union([5.0, 5.0], [1.0, 1.0], &regions));
        assert!((Polygon::rect(0.0, 0.0, 2.0, 3.0).area() - 6.0).abs() < 1e-12);
    }
}
