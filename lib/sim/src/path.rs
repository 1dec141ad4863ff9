//! The driven path: corridor centre lines as a graph, the route's control points merged into it,
//! shortest paths between consecutive points, and a smooth drivable curve through every vertex.
//!
//! The curve passes *exactly* through every control point (so that the camera's crossing times and
//! the surveyed coordinates agree, as on the real test field): straight legs end at a vertex, the
//! turn towards the next vertex starts there (an arc of the corner radius, then the tangent line to
//! the next vertex). At dead ends the platform turns in a keyhole (right 60°, left 300°, right 60°)
//! that brings it back through the same vertex heading the other way.

use nlos_core::geometry::P2;
use nlos_core::rotation::wrap_pi;
use nlos_core::testfield::FloorPlan;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A path primitive in the horizontal plane.
#[derive(Debug, Clone, PartialEq)]
pub enum Segment {
    /// straight line
    Line {
        /// start point
        start: P2,
        /// heading, rad
        heading: f64,
        /// length, m
        len: f64,
    },
    /// circular arc
    Arc {
        /// centre
        centre: P2,
        /// radius, m
        radius: f64,
        /// polar angle of the start point about the centre, rad
        phi0: f64,
        /// signed swept angle (positive: counter-clockwise = left turn), rad
        sweep: f64,
    },
}

impl Segment {
    /// Length, m.
    pub fn len(&self) -> f64 {
        match self {
            Segment::Line { len, .. } => *len,
            Segment::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }
    /// Whether the segment has zero length.
    pub fn is_empty(&self) -> bool {
        self.len() == 0.0
    }
    /// Position, heading and curvature (signed, 1/m) at distance `u` from the start.
    pub fn at(&self, u: f64) -> (P2, f64, f64) {
        match self {
            Segment::Line { start, heading, .. } => {
                let (s, c) = heading.sin_cos();
                ([start[0] + u * c, start[1] + u * s], *heading, 0.0)
            }
            Segment::Arc {
                centre,
                radius,
                phi0,
                sweep,
            } => {
                let dir = sweep.signum();
                let phi = phi0 + dir * u / radius;
                let p = [
                    centre[0] + radius * phi.cos(),
                    centre[1] + radius * phi.sin(),
                ];
                (p, phi + dir * PI / 2.0, dir / radius)
            }
        }
    }
}

/// The segment a reader of [`Path::at_hinted`] found last (only where a search starts: any
/// value gives the same positions).
#[derive(Debug, Default)]
pub struct SegmentHint(AtomicUsize);

impl Clone for SegmentHint {
    fn clone(&self) -> Self {
        SegmentHint(AtomicUsize::new(self.0.load(Ordering::Relaxed)))
    }
}

/// A planar path: segments joined end to end, with marked vertices.
#[derive(Debug, Clone, Default)]
pub struct Path {
    /// the segments in driving order
    pub segments: Vec<Segment>,
    /// cumulative start distance of each segment
    pub starts: Vec<f64>,
    /// distance along the path of each route vertex visit: (control point id or "", s)
    pub marks: Vec<(String, f64)>,
}

impl Path {
    /// Total length, m.
    pub fn len(&self) -> f64 {
        self.starts.last().copied().unwrap_or(0.0)
            + self.segments.last().map(|s| s.len()).unwrap_or(0.0)
    }
    /// Whether the path is empty.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }
    fn push(&mut self, s: Segment) {
        if s.len() > 1e-12 {
            self.starts.push(self.len());
            self.segments.push(s);
        }
    }
    /// Position, heading, curvature at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> (P2, f64, f64) {
        let s = s.clamp(0.0, self.len());
        let i = self.starts.partition_point(|&x| x <= s).saturating_sub(1);
        self.segments[i].at(s - self.starts[i])
    }

    /// [`Path::at`], starting the segment search at `hint`'s segment and its successor (a
    /// reader going forward along the path finds its segment there); the same result.
    pub fn at_hinted(&self, s: f64, hint: &SegmentHint) -> (P2, f64, f64) {
        let s = s.clamp(0.0, self.len());
        let holds = |i: usize| {
            i < self.starts.len()
                && self.starts[i] <= s
                && self.starts.get(i + 1).is_none_or(|&next| next > s)
        };
        let h = hint.0.load(Ordering::Relaxed);
        let i = if holds(h) {
            h
        } else if holds(h + 1) {
            h + 1
        } else {
            self.starts.partition_point(|&x| x <= s).saturating_sub(1)
        };
        hint.0.store(i, Ordering::Relaxed);
        self.segments[i].at(s - self.starts[i])
    }
    /// End point and heading.
    fn end(&self) -> Option<(P2, f64)> {
        self.segments.last().map(|seg| {
            let (p, h, _) = seg.at(seg.len());
            (p, h)
        })
    }
}

/// Error building a path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// Two route points are not connected by the centre lines.
    #[error("no corridor connects `{0}` and `{1}`")]
    Disconnected(String, String),
    /// A route point lies too far from every centre line.
    #[error("control point `{0}` lies {1:.2} m from the nearest corridor centre line")]
    OffTheCorridors(String, f64),
}

/// The centre-line graph with the route's points merged in.
#[derive(Debug, Clone)]
pub struct Graph {
    /// node positions
    pub nodes: Vec<P2>,
    /// node labels (control point id, or empty)
    pub labels: Vec<String>,
    /// undirected edges
    pub edges: Vec<(usize, usize)>,
}

fn dist(a: P2, b: P2) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn seg_intersection(a: P2, b: P2, c: P2, d: P2) -> Option<P2> {
    nlos_core::geometry::segment_crossing(a, b, c, d)
        .map(|t| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
}

impl Graph {
    /// Build the graph of the centre lines, then merge each named point into it: into a node within
    /// `merge_radius` (the node moves onto the point), else onto the nearest edge (split there).
    pub fn build(
        plan: &FloorPlan,
        points: &[(String, P2)],
        merge_radius: f64,
    ) -> Result<Self, PathError> {
        // raw segments
        let mut segs: Vec<(P2, P2)> = Vec::new();
        for cl in &plan.centre_lines {
            for w in cl.points.windows(2) {
                segs.push((w[0], w[1]));
            }
        }
        // split points per segment: own ends plus every crossing with another segment
        let mut nodes: Vec<P2> = Vec::new();
        let find_or_add = |nodes: &mut Vec<P2>, p: P2| -> usize {
            if let Some(i) = nodes.iter().position(|q| dist(*q, p) < 1e-6) {
                i
            } else {
                nodes.push(p);
                nodes.len() - 1
            }
        };
        let mut edges = Vec::new();
        for (i, &(a, b)) in segs.iter().enumerate() {
            let mut cuts = vec![a, b];
            for (j, &(c, d)) in segs.iter().enumerate() {
                if i != j {
                    if let Some(p) = seg_intersection(a, b, c, d) {
                        cuts.push(p);
                    }
                }
            }
            let len = dist(a, b);
            cuts.sort_by(|p, q| {
                (dist(a, *p) / len)
                    .partial_cmp(&(dist(a, *q) / len))
                    .unwrap()
            });
            let ids: Vec<usize> = cuts.iter().map(|p| find_or_add(&mut nodes, *p)).collect();
            for w in ids.windows(2) {
                if w[0] != w[1] && !edges.contains(&(w[0], w[1])) && !edges.contains(&(w[1], w[0]))
                {
                    edges.push((w[0], w[1]));
                }
            }
        }
        let mut labels = vec![String::new(); nodes.len()];
        // merge points into near nodes first (closest pairs first), then project the rest onto edges
        let mut pending: Vec<(String, P2)> = Vec::new();
        let mut cands: Vec<(f64, usize, usize)> = Vec::new();
        for (k, (_, p)) in points.iter().enumerate() {
            for (i, n) in nodes.iter().enumerate() {
                let d = dist(*p, *n);
                if d <= merge_radius {
                    cands.push((d, k, i));
                }
            }
        }
        cands.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let mut point_done = vec![false; points.len()];
        for (_, k, i) in cands {
            if point_done[k] || !labels[i].is_empty() {
                continue;
            }
            nodes[i] = points[k].1;
            labels[i] = points[k].0.clone();
            point_done[k] = true;
        }
        for (k, p) in points.iter().enumerate() {
            if !point_done[k] {
                pending.push(p.clone());
            }
        }
        for (id, p) in pending {
            // nearest edge
            let mut best: Option<(f64, usize, f64)> = None;
            for (e, &(i, j)) in edges.iter().enumerate() {
                let (a, b) = (nodes[i], nodes[j]);
                let ab = [b[0] - a[0], b[1] - a[1]];
                let l2 = ab[0] * ab[0] + ab[1] * ab[1];
                let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0);
                let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
                let d = dist(p, q);
                if best.map(|b| d < b.0).unwrap_or(true) {
                    best = Some((d, e, t));
                }
            }
            let (d, e, _) =
                best.ok_or_else(|| PathError::OffTheCorridors(id.clone(), f64::INFINITY))?;
            if d > 2.0 * merge_radius {
                return Err(PathError::OffTheCorridors(id, d));
            }
            let (i, j) = edges.remove(e);
            nodes.push(p);
            labels.push(id);
            let n = nodes.len() - 1;
            edges.push((i, n));
            edges.push((n, j));
        }
        Ok(Graph {
            nodes,
            labels,
            edges,
        })
    }

    fn node_of(&self, id: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == id)
    }

    /// Shortest node sequence between two labelled nodes (Dijkstra).
    pub fn shortest(&self, from: &str, to: &str) -> Result<Vec<usize>, PathError> {
        let err = || PathError::Disconnected(from.into(), to.into());
        let a = self.node_of(from).ok_or_else(err)?;
        let b = self.node_of(to).ok_or_else(err)?;
        let n = self.nodes.len();
        let mut d = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        let mut done = vec![false; n];
        d[a] = 0.0;
        loop {
            let mut u = usize::MAX;
            for i in 0..n {
                if !done[i] && d[i].is_finite() && (u == usize::MAX || d[i] < d[u]) {
                    u = i;
                }
            }
            if u == usize::MAX || u == b {
                break;
            }
            done[u] = true;
            for &(i, j) in &self.edges {
                let v = if i == u {
                    j
                } else if j == u {
                    i
                } else {
                    continue;
                };
                let nd = d[u] + dist(self.nodes[u], self.nodes[v]);
                if nd < d[v] {
                    d[v] = nd;
                    prev[v] = u;
                }
            }
        }
        if !d[b].is_finite() {
            return Err(err());
        }
        let mut seq = vec![b];
        while *seq.last().unwrap() != a {
            seq.push(prev[*seq.last().unwrap()]);
        }
        seq.reverse();
        Ok(seq)
    }
}

/// Parameters of the curve construction.
#[derive(Debug, Clone, Copy)]
pub struct CurveParams {
    /// corner radius, m
    pub corner_radius: f64,
    /// keyhole radius at dead ends, m
    pub uturn_radius: f64,
    /// the platform's start off the first vertex (east, north, m) …
    pub start_offset: P2,
    /// … and off the direction to the second, rad
    pub start_yaw: f64,
}

/// From `p` with `heading`, turn towards `next` on an arc of radius ≤ `radius` and drive the tangent
/// line to it (straight on if already aimed at it).
fn pursue(path: &mut Path, p: P2, heading: f64, next: P2, radius: f64) {
    let want = (next[1] - p[1]).atan2(next[0] - p[0]);
    let turn = wrap_pi(want - heading);
    if turn.abs() <= 1e-9 {
        path.push(Segment::Line {
            start: p,
            heading,
            len: dist(p, next),
        });
        return;
    }
    let d = dist(p, next);
    let r = radius.min(0.4 * d);
    let dir = turn.signum();
    let n = [-(heading.sin()) * dir, heading.cos() * dir];
    let c = [p[0] + r * n[0], p[1] + r * n[1]];
    // tangent point T on the circle with (T − c) ⊥ (next − T), moving in direction `dir`
    let dc = dist(c, next);
    let beta = (next[1] - c[1]).atan2(next[0] - c[0]);
    let gamma = (r / dc).clamp(-1.0, 1.0).acos();
    let phi_t = beta - dir * gamma;
    let phi0 = (p[1] - c[1]).atan2(p[0] - c[0]);
    let mut sweep = wrap_pi(phi_t - phi0);
    if sweep * dir < 0.0 {
        sweep += dir * 2.0 * PI;
    }
    let arc = Segment::Arc {
        centre: c,
        radius: r,
        phi0,
        sweep,
    };
    let (t, th, _) = arc.at(arc.len());
    path.push(arc);
    path.push(Segment::Line {
        start: t,
        heading: th,
        len: dist(t, next),
    });
}

/// Build the drivable path through the vertex sequence `(label, point)`; consecutive duplicates
/// are dropped. The route's control-point visits are recorded in `Path::marks`.
pub fn build_path(vertices: &[(String, P2)], params: CurveParams) -> Path {
    let mut v: Vec<(String, P2)> = Vec::new();
    for (l, p) in vertices {
        if let Some(last) = v.last_mut() {
            if dist(last.1, *p) < 1e-9 {
                if last.0.is_empty() {
                    last.0 = l.clone();
                }
                continue;
            }
        }
        v.push((l.clone(), *p));
    }
    let mut path = Path::default();
    if v.len() < 2 {
        return path;
    }
    path.marks.push((v[0].0.clone(), 0.0));
    let h0 = (v[1].1[1] - v[0].1[1]).atan2(v[1].1[0] - v[0].1[0]);
    if params.start_offset == [0.0, 0.0] && params.start_yaw == 0.0 {
        path.push(Segment::Line {
            start: v[0].1,
            heading: h0,
            len: dist(v[0].1, v[1].1),
        });
    } else {
        // placed off the point: steer from where it stands onto the line to the second vertex
        let o = params.start_offset;
        let p0 = [v[0].1[0] + o[0], v[0].1[1] + o[1]];
        pursue(
            &mut path,
            p0,
            h0 + params.start_yaw,
            v[1].1,
            params.corner_radius,
        );
    }
    for k in 1..v.len() - 1 {
        path.marks.push((v[k].0.clone(), path.len()));
        let (p, heading) = path.end().unwrap();
        let next = v[k + 1].1;
        let want = (next[1] - p[1]).atan2(next[0] - p[0]);
        let turn = wrap_pi(want - heading);
        if turn.abs() > 150f64.to_radians() {
            // keyhole: right 60°, left 300°, right 60° (mirrored for a right-hand loop)
            let r = params.uturn_radius;
            let side = if turn >= 0.0 { 1.0 } else { -1.0 };
            let mut pos = p;
            let mut h = heading;
            for (sweep, dir) in [(PI / 3.0, -side), (5.0 * PI / 3.0, side), (PI / 3.0, -side)] {
                let n = [-(h.sin()) * dir, h.cos() * dir]; // towards the centre
                let centre = [pos[0] + r * n[0], pos[1] + r * n[1]];
                let phi0 = (pos[1] - centre[1]).atan2(pos[0] - centre[0]);
                let arc = Segment::Arc {
                    centre,
                    radius: r,
                    phi0,
                    sweep: dir * sweep,
                };
                let (e, eh, _) = arc.at(arc.len());
                path.push(arc);
                pos = e;
                h = eh;
            }
            // the keyhole returns along the incoming line; steer onto the next vertex from there
            pursue(&mut path, pos, h, next, params.corner_radius);
        } else {
            pursue(&mut path, p, heading, next, params.corner_radius);
        }
    }
    path.marks.push((v.last().unwrap().0.clone(), path.len()));
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_continuous(path: &Path) {
        for w in 0..path.segments.len().saturating_sub(1) {
            let a = &path.segments[w];
            let b = &path.segments[w + 1];
            let (pa, ha, _) = a.at(a.len());
            let (pb, hb, _) = b.at(0.0);
            assert!(dist(pa, pb) < 1e-9, "gap at segment {w}: {pa:?} {pb:?}");
            assert!(
                wrap_pi(ha - hb).abs() < 1e-9,
                "kink at segment {w}: {ha} {hb}"
            );
        }
    }

    #[test]
    fn corner_passes_through_every_vertex_with_continuous_heading() {
        let v = vec![
            ("a".to_string(), [0.0, 0.0]),
            ("b".into(), [5.0, 0.0]),
            ("c".into(), [5.0, 4.0]),
            ("d".into(), [0.0, 4.5]),
        ];
        let p = build_path(
            &v,
            CurveParams {
                corner_radius: 0.6,
                uturn_radius: 0.45,
                start_offset: [0.0, 0.0],
                start_yaw: 0.0,
            },
        );
        check_continuous(&p);
        for (id, s) in &p.marks {
            let (pos, _, _) = p.at(*s);
            let want = v.iter().find(|x| &x.0 == id).unwrap().1;
            assert!(dist(pos, want) < 1e-9, "{id}");
        }
        let (end, _, _) = p.at(p.len());
        assert!(dist(end, [0.0, 4.5]) < 1e-9);
    }

    #[test]
    fn a_hinted_reading_is_the_plain_reading_forwards_backwards_and_at_segment_starts() {
        let v = vec![
            ("a".to_string(), [0.0, 0.0]),
            ("b".into(), [5.0, 0.0]),
            ("c".into(), [5.0, 4.0]),
            ("a2".into(), [0.0, 0.0]),
        ];
        let params = CurveParams {
            corner_radius: 0.6,
            uturn_radius: 0.45,
            start_offset: [0.0, 0.0],
            start_yaw: 0.0,
        };
        let p = build_path(&v, params);
        assert!(p.segments.len() > 4);
        let hint = SegmentHint::default();
        let forward = (0..=4000).map(|k| -0.5 + (p.len() + 1.0) * k as f64 / 4000.0);
        let starts = p.starts.clone().into_iter();
        let jumps = (0..500).map(|k| ((k * 37) % 101) as f64 / 100.0 * p.len());
        for s in forward
            .chain(starts)
            .chain(jumps)
            .chain([p.len(), f64::MAX])
        {
            assert_eq!(p.at_hinted(s, &hint), p.at(s), "s = {s}");
        }
    }

    #[test]
    fn keyhole_returns_through_the_dead_end_heading_back() {
        let v = vec![
            ("a".to_string(), [0.0, 0.0]),
            ("b".into(), [5.0, 0.0]),
            ("a2".into(), [0.0, 0.0]),
        ];
        let r = 0.45;
        let p = build_path(
            &v,
            CurveParams {
                corner_radius: 0.6,
                uturn_radius: r,
                start_offset: [0.0, 0.0],
                start_yaw: 0.0,
            },
        );
        check_continuous(&p);
        // the keyhole reaches (1 + √3)·r beyond the vertex and ±r aside
        let mut max_x: f64 = 0.0;
        let mut max_y: f64 = 0.0;
        let n = 5000;
        for i in 0..=n {
            let (q, _, _) = p.at(p.len() * i as f64 / n as f64);
            max_x = max_x.max(q[0]);
            max_y = max_y.max(q[1].abs());
        }
        assert!(
            (max_x - 5.0 - (1.0 + 3f64.sqrt()) * r).abs() < 1e-3,
            "{max_x}"
        );
        assert!((max_y - r).abs() < 1e-3, "{max_y}");
        let (e, h, _) = p.at(p.len());
        assert!(dist(e, [0.0, 0.0]) < 1e-9 && wrap_pi(h - PI).abs() < 1e-9);
    }

    #[test]
    fn a_start_off_the_point_steers_onto_the_line_to_the_next_vertex() {
        let v = vec![
            ("a".to_string(), [0.0, 0.0]),
            ("b".into(), [5.0, 0.0]),
            ("c".into(), [5.0, 4.0]),
        ];
        let p = build_path(
            &v,
            CurveParams {
                corner_radius: 0.6,
                uturn_radius: 0.45,
                start_offset: [0.05, -0.1],
                start_yaw: 10f64.to_radians(),
            },
        );
        check_continuous(&p);
        let (q0, h0, _) = p.at(0.0);
        assert!(dist(q0, [0.05, -0.1]) < 1e-12 && (h0 - 10f64.to_radians()).abs() < 1e-12);
        // it still passes through b and c
        for (id, s) in p.marks.iter().skip(1) {
            let want = v.iter().find(|x| &x.0 == id).unwrap().1;
            assert!(dist(p.at(*s).0, want) < 1e-9, "{id}");
        }
        // having turned right from its 10° onto a line to b (b lies 1.2° left of +x from q0)
        let (_, hb, _) = p.at(p.marks[1].1);
        assert!(
            hb.to_degrees() > 0.0 && hb.to_degrees() < 2.0,
            "{}",
            hb.to_degrees()
        );
    }
}
