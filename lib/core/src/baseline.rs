//! Orientation from the baseline rectangle of four UWB tags (seed 4.3, 7.4; SPEC §8): per epoch a
//! Gauss–Markov adjustment of the 12 corner coordinates with constraints (4.32)–(4.42), then the
//! direction of the long axis r (4.43) with its covariance Σ_rr (4.44)–(4.46).
//!
//! The bordered normal equations (4.39) are symmetric but indefinite (the zero block of the
//! Lagrange multipliers), so they are factorised with faer's LBLᵀ (Bunch–Kaufman pivoting): it is
//! the symmetric indefinite factorisation, half the work of an LU and stable without the
//! positive-definiteness a Cholesky needs; its inverse gives Q_xx (4.40).

use crate::obs::{gradient, value, Kind, Sensor};
use crate::rotation::wrap_pi;
use crate::stats::chi2_quantile;
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// One observation of tag `tag` (0..4, the cyclic corner order of (4.37)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obs {
    /// corner index
    pub tag: usize,
    /// observed quantity
    pub kind: Kind,
    /// value (rad or m)
    pub value: f64,
    /// standard deviation a priori (Table 7.5: 0.8° AoA, 0.05 m TDoA)
    pub sigma: f64,
    /// known shift of the tag between its own slot and the epoch time (from a track), added to
    /// the corner before the model is evaluated; zero without a track
    pub shift: Vector3<f64>,
}

/// The constraint set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Constraints {
    /// the right angles of (4.37): three of them and the coplanarity of the corners (in 2D three
    /// angles), see [`constraints`]
    RightAngles,
    /// the right angles and the known side lengths |P2 − P1| = long, |P3 − P2| = short
    RightAnglesAndSides {
        /// long side (P1P2, along the body x-axis), m
        long: f64,
        /// short side (P2P3), m
        short: f64,
    },
}

/// Options of the adjustment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// constraint set
    pub constraints: Constraints,
    /// 2D variant (seed 7.4.2): the tag heights are held at the approximate values
    pub two_d: bool,
    /// iteration cap
    pub max_iter: usize,
    /// convergence: largest coordinate correction below this, m
    pub tol_m: f64,
    /// significance level of the global χ² test
    pub alpha: f64,
    /// Newton on the Lagrangian (Σ k_j ∇²g_j added to the normal matrix): quadratic convergence;
    /// false: plain Gauss–Newton on (4.39) as the seed, linear convergence
    pub lagrange_newton: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            constraints: Constraints::RightAngles,
            two_d: false,
            max_iter: 50,
            tol_m: 1e-8,
            alpha: 0.01,
            lagrange_newton: true,
        }
    }
}

/// Why an epoch has no valid baseline, or that it has one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// adjusted, χ² test passed
    Ok,
    /// adjusted, but the global χ² test rejects it (a gross error)
    Rejected,
    /// a corner has no observation
    MissingTag,
    /// fewer observations than the unknowns less the constraints (no redundancy)
    TooFew,
    /// the bordered normal matrix is singular (geometry)
    Singular,
    /// Gauss–Newton did not converge within the iteration cap
    NotConverged,
}

impl Status {
    /// The name written into the output table.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Rejected => "rejected",
            Status::MissingTag => "missing_tag",
            Status::TooFew => "too_few",
            Status::Singular => "singular",
            Status::NotConverged => "not_converged",
        }
    }
}

/// The adjusted baseline of one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// outcome
    pub status: Status,
    /// adjusted corners P1..P4 (the approximate values where not adjusted)
    pub corners: [Vector3<f64>; 4],
    /// direction r (4.43)
    pub r: Vector3<f64>,
    /// Σ_rr (4.44)–(4.46)
    pub sigma_rr: Matrix3<f64>,
    /// σ̂0² (4.41)
    pub sigma0_sq: f64,
    /// vᵀ Q_ll⁻¹ v
    pub omega: f64,
    /// redundancy n − u + rank G
    pub dof: usize,
    /// observations used
    pub n_obs: usize,
    /// Gauss–Newton iterations
    pub iterations: usize,
    /// largest |g| after the adjustment
    pub g_max: f64,
}

/// The residual l − f(x) of an observation, angles wrapped to (−π, π].
fn misclosure(o: &Obs, p: &Vector3<f64>, sensors: &[Sensor]) -> f64 {
    let d = o.value - value(&o.kind, &(p + o.shift), sensors);
    match o.kind {
        Kind::Azimuth(_) => wrap_pi(d),
        _ => d,
    }
}

/// Constraint values g(x) (4.37) and their Jacobian G (rows: constraints, columns: 12 coordinates):
/// three right angles, the coplanarity (3D only), and the two side lengths if asked for.
pub fn constraints(
    corners: &[Vector3<f64>; 4],
    c: &Constraints,
    two_d: bool,
) -> (Vec<f64>, Vec<[f64; 12]>) {
    let mut g = Vec::new();
    let mut jac = Vec::new();
    // right angle at corner j: a = P_{j−1} − P_j, b = P_{j+1} − P_j, g = a·b (the seed writes
    // (P_{j−1} − P_j)·(P_j − P_{j+1}), the same zero set). Only three of the four angles of
    // (4.37) are used: in 3D the fourth holds at a rectangle only to second order in the
    // non-planarity (a skew quadrilateral's angles sum to less than 360°), so its gradient is
    // dependent there, the bordered matrix turns singular at the solution and Gauss–Newton slows
    // to halving steps. The coplanarity of the corners takes its place (same zero set, independent
    // gradient); in 2D the heights are fixed and three angles are the whole set.
    for j in 0..3 {
        let (jm, jp) = ((j + 3) % 4, (j + 1) % 4);
        let a = corners[jm] - corners[j];
        let b = corners[jp] - corners[j];
        let mut row = [0.0; 12];
        for k in 0..3 {
            row[3 * jm + k] += b[k];
            row[3 * jp + k] += a[k];
            row[3 * j + k] -= a[k] + b[k];
        }
        g.push(a.dot(&b));
        jac.push(row);
    }
    if !two_d {
        // coplanarity: T = ((P2 − P1) × (P4 − P1)) · (P3 − P1) = 0
        let a = corners[1] - corners[0];
        let b = corners[3] - corners[0];
        let c = corners[2] - corners[0];
        let (d2, d4, d3) = (b.cross(&c), c.cross(&a), a.cross(&b));
        let mut row = [0.0; 12];
        for k in 0..3 {
            row[3 + k] = d2[k];
            row[9 + k] = d4[k];
            row[6 + k] = d3[k];
            row[k] = -(d2[k] + d3[k] + d4[k]);
        }
        g.push(a.cross(&b).dot(&c));
        jac.push(row);
    }
    if let Constraints::RightAnglesAndSides { long, short } = *c {
        for (i, j, len) in [(0usize, 1usize, long), (1, 2, short)] {
            let d = corners[j] - corners[i];
            let mut row = [0.0; 12];
            for k in 0..3 {
                row[3 * j + k] = 2.0 * d[k];
                row[3 * i + k] = -2.0 * d[k];
            }
            g.push(d.norm_squared() - len * len);
            jac.push(row);
        }
    }
    (g, jac)
}

/// Eq. (4.43): r = (P2 − P1)/|P2 − P1|, and its Jacobian with respect to (P1, P2) (3 × 6).
pub fn direction(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
) -> (Vector3<f64>, nalgebra::SMatrix<f64, 3, 6>) {
    let d = p2 - p1;
    let n = d.norm();
    let r = d / n;
    let m = (Matrix3::identity() - r * r.transpose()) / n;
    let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-m));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&m);
    (r, j)
}

/// Σ_j k_j ∇²g_j (12 × 12) of the constraints, by central differences of their analytic
/// Jacobian: the angle and side constraints are quadratic and the coplanarity cubic in the
/// coordinates, so their gradients are at most quadratic and the central difference is exact
/// up to rounding.
fn lagrangian_hessian(
    x: &[Vector3<f64>; 4],
    c: &Constraints,
    two_d: bool,
    k: &[f64],
) -> DMatrix<f64> {
    let h = 1e-3;
    let mut out = DMatrix::<f64>::zeros(12, 12);
    for col in 0..12 {
        let mut a = *x;
        let mut b = *x;
        a[col / 3][col % 3] += h;
        b[col / 3][col % 3] -= h;
        let (_, ja) = constraints(&a, c, two_d);
        let (_, jb) = constraints(&b, c, two_d);
        for (j, kj) in k.iter().enumerate() {
            for r in 0..12 {
                out[(r, col)] += kj * (ja[j][r] - jb[j][r]) / (2.0 * h);
            }
        }
    }
    (out.clone() + out.transpose()) * 0.5
}

/// Numerical rank of a matrix given as rows (SVD, relative tolerance 1e-9).
fn rank(rows: &[[f64; 12]], cols: &[usize]) -> usize {
    if rows.is_empty() {
        return 0;
    }
    let m = DMatrix::from_fn(rows.len(), cols.len(), |i, j| rows[i][cols[j]]);
    let sv = m.svd(false, false).singular_values;
    let mx = sv.iter().cloned().fold(0.0, f64::max);
    sv.iter().filter(|&&s| s > 1e-9 * mx.max(1e-300)).count()
}

/// The constrained Gauss–Markov adjustment of one epoch (4.32)–(4.46): Gauss–Newton on the
/// bordered normal equations (4.39), solved by LBLᵀ, from the approximate corners `x0`. Newton on
/// the Lagrangian first; where that does not converge (large multipliers, usually an epoch with a
/// gross reading) plain Gauss–Newton with a 1 µm tolerance takes over.
pub fn adjust(obs: &[Obs], sensors: &[Sensor], x0: &[Vector3<f64>; 4], opt: &Options) -> Solution {
    let sol = adjust_once(obs, sensors, x0, opt);
    if sol.status != Status::NotConverged || !opt.lagrange_newton {
        return sol;
    }
    let plain = Options {
        lagrange_newton: false,
        tol_m: opt.tol_m.max(1e-6),
        max_iter: opt.max_iter.max(100),
        ..*opt
    };
    let mut s2 = adjust_once(obs, sensors, x0, &plain);
    s2.iterations += sol.iterations;
    s2
}

/// The design matrix H (n × u, the unknowns `cols`) and the misclosures Δl at the corners `x`.
fn design(
    obs: &[Obs],
    sensors: &[Sensor],
    x: &[Vector3<f64>; 4],
    cols: &[usize],
) -> (DMatrix<f64>, DVector<f64>) {
    let n = obs.len();
    let mut h = DMatrix::<f64>::zeros(n, cols.len());
    let mut dl = DVector::<f64>::zeros(n);
    for (i, o) in obs.iter().enumerate() {
        let p = x[o.tag] + o.shift;
        let gr = gradient(&o.kind, &p, sensors);
        for k in 0..3 {
            if let Some(c) = cols.iter().position(|&c| c == 3 * o.tag + k) {
                h[(i, c)] = gr[k];
            }
        }
        dl[i] = misclosure(o, &x[o.tag], sensors);
    }
    (h, dl)
}

/// The bordered normal equations of one iteration (4.38)–(4.39): K (with the Lagrangian's
/// Hessian `hl` where given), the plain K of (4.40) for the covariance, and the right-hand side.
struct Bordered {
    k: Mat<f64>,
    plain: Mat<f64>,
    rhs: Mat<f64>,
}

fn bordered(
    h: &DMatrix<f64>,
    w: &[f64],
    dl: &DVector<f64>,
    g: &[f64],
    jac: &[[f64; 12]],
    cols: &[usize],
    hl: Option<&DMatrix<f64>>,
) -> Bordered {
    let (n, u, m) = (h.nrows(), cols.len(), g.len());
    let dim = u + m;
    let mut k = Mat::<f64>::zeros(dim, dim);
    let mut rhs = Mat::<f64>::zeros(dim, 1);
    for a in 0..u {
        for b in 0..=a {
            let s: f64 = (0..n).map(|i| h[(i, a)] * w[i] * h[(i, b)]).sum();
            k[(a, b)] = s;
            k[(b, a)] = s;
        }
        rhs[(a, 0)] = (0..n).map(|i| h[(i, a)] * w[i] * dl[i]).sum();
    }
    let mut plain = Mat::<f64>::zeros(dim, dim);
    for a in 0..u {
        for b in 0..u {
            plain[(a, b)] = k[(a, b)];
        }
    }
    if let Some(hl) = hl {
        for (a, &ca) in cols.iter().enumerate() {
            for (b, &cb) in cols.iter().enumerate() {
                k[(a, b)] += hl[(ca, cb)];
            }
        }
    }
    for (r, row) in jac.iter().enumerate() {
        for (a, &c) in cols.iter().enumerate() {
            k[(u + r, a)] = row[c];
            k[(a, u + r)] = row[c];
            plain[(u + r, a)] = row[c];
            plain[(a, u + r)] = row[c];
        }
        rhs[(u + r, 0)] = -g[r];
    }
    Bordered { k, plain, rhs }
}

/// Solve K s = rhs by faer's LBLᵀ; `None` when the solution is not finite or its backward error
/// exceeds 1e-8 relative to ‖K‖·‖s‖ + ‖rhs‖ (a singular matrix gives garbage, not always NaN; not
/// relative to ‖rhs‖ alone, which vanishes as the iteration converges). With rank G < m
/// (dependent constraints) the bordered matrix is singular.
fn solve_checked(k: &Mat<f64>, rhs: &Mat<f64>) -> Option<Mat<f64>> {
    let dim = k.nrows();
    let s = k.as_ref().lblt(Side::Lower).solve(rhs.as_ref());
    let ok = (0..dim).all(|i| s[(i, 0)].is_finite());
    let ks = k * &s;
    let res = (0..dim)
        .map(|i| (ks[(i, 0)] - rhs[(i, 0)]).abs())
        .fold(0.0, f64::max);
    let kmax = (0..dim)
        .flat_map(|i| (0..dim).map(move |j| (i, j)))
        .map(|(i, j)| k[(i, j)].abs())
        .fold(0.0, f64::max);
    let smax = (0..dim).map(|i| s[(i, 0)].abs()).fold(0.0, f64::max);
    let rmax = (0..dim).map(|i| rhs[(i, 0)].abs()).fold(0.0, f64::max);
    (ok && res <= 1e-8 * (kmax * smax + rmax)).then_some(s)
}

fn adjust_once(obs: &[Obs], sensors: &[Sensor], x0: &[Vector3<f64>; 4], opt: &Options) -> Solution {
    let mut sol = Solution {
        status: Status::Ok,
        corners: *x0,
        r: direction(&x0[0], &x0[1]).0,
        sigma_rr: Matrix3::zeros(),
        sigma0_sq: f64::NAN,
        omega: f64::NAN,
        dof: 0,
        n_obs: obs.len(),
        iterations: 0,
        g_max: f64::NAN,
    };
    if (0..4).any(|j| !obs.iter().any(|o| o.tag == j)) {
        sol.status = Status::MissingTag;
        return sol;
    }
    // unknowns: all 12 coordinates, or x and y of each corner in 2D
    let cols: Vec<usize> = (0..12).filter(|c| !(opt.two_d && c % 3 == 2)).collect();
    let (u, n) = (cols.len(), obs.len());
    let (_, jac0) = constraints(x0, &opt.constraints, opt.two_d);
    let rg = rank(&jac0, &cols);
    if n + rg <= u {
        sol.status = Status::TooFew;
        return sol;
    }
    sol.dof = n + rg - u;
    let w: Vec<f64> = obs.iter().map(|o| 1.0 / (o.sigma * o.sigma)).collect();
    let mut x = *x0;
    let mut inv: Option<Mat<f64>> = None;
    let mut converged = false;
    // Lagrange multipliers of the previous step: Newton on the Lagrangian adds Σ k_j ∇²g_j to the
    // normal matrix, which turns the linear convergence of plain Gauss–Newton with curved
    // constraints into quadratic convergence (the covariance still comes from (4.40) as printed)
    let mut mult: Vec<f64> = Vec::new();
    for it in 0..opt.max_iter {
        sol.iterations = it + 1;
        let (h, dl) = design(obs, sensors, &x, &cols);
        let (g, jac) = constraints(&x, &opt.constraints, opt.two_d);
        let hl = (opt.lagrange_newton && !mult.is_empty())
            .then(|| lagrangian_hessian(&x, &opt.constraints, opt.two_d, &mult));
        let b = bordered(&h, &w, &dl, &g, &jac, &cols, hl.as_ref());
        let Some(s) = solve_checked(&b.k, &b.rhs) else {
            sol.status = Status::Singular;
            sol.corners = x;
            return sol;
        };
        let mut step = 0.0f64;
        for (a, &c) in cols.iter().enumerate() {
            x[c / 3][c % 3] += s[(a, 0)];
            step = step.max(s[(a, 0)].abs());
        }
        mult = (0..g.len()).map(|r| s[(u + r, 0)]).collect();
        if step < opt.tol_m || it + 1 == opt.max_iter {
            converged = step < opt.tol_m;
            // (4.40): Q_xx from the inverse of the bordered normal matrix as the seed prints it
            inv = Some(b.plain.as_ref().lblt(Side::Lower).inverse());
            break;
        }
    }
    let fit = Converged {
        x,
        w: &w,
        cols: &cols,
        q: inv.expect("the loop ran at least once"),
        converged,
    };
    finish(sol, obs, sensors, &fit, opt)
}

/// Where the iteration ended: the corners, the weights, the unknowns' columns, Q_xx (4.40)
/// and whether the steps fell below the tolerance.
struct Converged<'a> {
    x: [Vector3<f64>; 4],
    w: &'a [f64],
    cols: &'a [usize],
    q: Mat<f64>,
    converged: bool,
}

/// The solution at the converged corners: Ω and σ̂0² from the residuals v = f(x̂) − l (4.42),
/// Σ_rr = J Σ_{P1P2} Jᵀ (4.44)–(4.46) with Σ_xx = σ̂0² · Q_xx (4.40), and the χ² test.
fn finish(
    mut sol: Solution,
    obs: &[Obs],
    sensors: &[Sensor],
    fit: &Converged,
    opt: &Options,
) -> Solution {
    let Converged {
        x,
        w,
        cols,
        q,
        converged,
    } = fit;
    let (x, converged) = (*x, *converged);
    sol.corners = x;
    let omega: f64 = obs
        .iter()
        .zip(w.iter())
        .map(|(o, wi)| {
            let v = misclosure(o, &x[o.tag], sensors);
            v * v * wi
        })
        .sum();
    sol.omega = omega;
    sol.sigma0_sq = omega / sol.dof as f64;
    let (g, _) = constraints(&x, &opt.constraints, opt.two_d);
    sol.g_max = g.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let (r, jr) = direction(&x[0], &x[1]);
    sol.r = r;
    // Q_xx's block of P1 and P2, the u × u block of the inverse
    let mut q12 = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    for a in 0..6 {
        for b in 0..6 {
            let (ca, cb) = (
                cols.iter().position(|&c| c == a),
                cols.iter().position(|&c| c == b),
            );
            if let (Some(ia), Some(ib)) = (ca, cb) {
                q12[(a, b)] = q[(ia, ib)];
            }
        }
    }
    sol.sigma_rr = jr * (q12 * sol.sigma0_sq) * jr.transpose();
    let finite = sol.r.iter().all(|v| v.is_finite())
        && sol.sigma_rr.iter().all(|v| v.is_finite())
        && omega.is_finite();
    sol.status = if !finite {
        // e.g. corners collapsed onto one point: no direction
        Status::Singular
    } else if !converged {
        Status::NotConverged
    } else if omega > chi2_quantile(1.0 - opt.alpha, sol.dof as f64) {
        Status::Rejected
    } else {
        Status::Ok
    };
    sol
}

/// Approximate position of one tag from its AoA readings alone: the point closest (least
/// squares) to the rays from the sensors. `None` if fewer than two rays or they are parallel.
pub fn single_point(obs: &[Obs], tag: usize, sensors: &[Sensor]) -> Option<Vector3<f64>> {
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    let mut n = 0;
    for s in 0..sensors.len() {
        let az = obs
            .iter()
            .find(|o| o.tag == tag && o.kind == Kind::Azimuth(s));
        let el = obs
            .iter()
            .find(|o| o.tag == tag && o.kind == Kind::Elevation(s));
        if let (Some(az), Some(el)) = (az, el) {
            let yaw = az.value + sensors[s].yaw;
            let pitch = el.value + sensors[s].pitch;
            let d = Vector3::new(
                pitch.cos() * yaw.cos(),
                pitch.cos() * yaw.sin(),
                pitch.sin(),
            );
            let m = Matrix3::identity() - d * d.transpose();
            a += m;
            b += m * sensors[s].pos;
            n += 1;
        }
    }
    if n < 2 {
        return None;
    }
    a.try_inverse().map(|ai| ai * b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::rotation::{quat_from_euler, rot_matrix};

    fn sensors() -> Vec<Sensor> {
        [
            (Vector3::new(10.0, 2.0, 3.0), 0.0),
            (Vector3::new(16.0, 2.5, 3.0), std::f64::consts::PI),
            (Vector3::new(13.0, 4.0, 3.0), -1.4),
            (Vector3::new(12.0, 0.5, 2.8), 1.3),
        ]
        .iter()
        .map(|&(pos, yaw)| Sensor {
            pos,
            yaw,
            pitch: -0.785,
        })
        .collect()
    }

    fn corners(c: Vector3<f64>, yaw: f64, pitch: f64) -> [Vector3<f64>; 4] {
        let r = rot_matrix(&quat_from_euler(0.0, pitch, yaw));
        [(-0.15, 0.10), (0.15, 0.10), (0.15, -0.10), (-0.15, -0.10)]
            .map(|(x, y)| c + r * Vector3::new(x, y, 0.1))
    }

    fn observe(p: &[Vector3<f64>; 4], s: &[Sensor], rng: Option<&mut Rng>) -> Vec<Obs> {
        let mut out = Vec::new();
        let noise = |sig: f64, rng: &mut Option<&mut Rng>| match rng {
            Some(r) => r.gauss(sig),
            None => 0.0,
        };
        let mut rng = rng;
        let sa = 0.8f64.to_radians();
        for (j, pj) in p.iter().enumerate() {
            for i in 0..s.len() {
                for kind in [Kind::Azimuth(i), Kind::Elevation(i)] {
                    out.push(Obs {
                        tag: j,
                        kind,
                        value: value(&kind, pj, s) + noise(sa, &mut rng),
                        sigma: sa,
                        shift: Vector3::zeros(),
                    });
                }
                if i > 0 {
                    let kind = Kind::Tdoa(i, 0);
                    out.push(Obs {
                        tag: j,
                        kind,
                        value: value(&kind, pj, s) + noise(0.05, &mut rng),
                        sigma: 0.05,
                        shift: Vector3::zeros(),
                    });
                }
            }
        }
        out
    }

    fn perturb(p: &[Vector3<f64>; 4]) -> [Vector3<f64>; 4] {
        let d = [
            Vector3::new(0.05, -0.03, 0.02),
            Vector3::new(-0.04, 0.02, -0.01),
            Vector3::new(0.03, 0.05, 0.0),
            Vector3::new(-0.02, -0.04, 0.03),
        ];
        [p[0] + d[0], p[1] + d[1], p[2] + d[2], p[3] + d[3]]
    }

    #[test]
    fn zero_noise_gives_the_true_corners_and_direction() {
        let s = sensors();
        let truth = corners(Vector3::new(13.0, 2.2, 0.0), 0.4, 0.0);
        let obs = observe(&truth, &s, None);
        for c in [
            Constraints::RightAngles,
            Constraints::RightAnglesAndSides {
                long: 0.3,
                short: 0.2,
            },
        ] {
            let opt = Options {
                constraints: c,
                tol_m: 1e-12,
                ..Options::default()
            };
            let sol = adjust(&obs, &s, &perturb(&truth), &opt);
            assert_eq!(sol.status, Status::Ok, "{c:?}");
            for j in 0..4 {
                assert!(
                    (sol.corners[j] - truth[j]).norm() < 1e-9,
                    "{c:?} corner {j}"
                );
            }
            let r_true = (truth[1] - truth[0]).normalize();
            assert!((sol.r - r_true).norm() < 1e-9);
            assert!(sol.g_max < 1e-10, "|g| = {}", sol.g_max);
            assert!(sol.omega < 1e-12);
        }
    }

    #[test]
    fn the_2d_variant_holds_the_heights() {
        let s = sensors();
        let truth = corners(Vector3::new(13.0, 2.2, 0.0), -1.0, 0.0);
        let obs = observe(&truth, &s, None);
        let mut x0 = perturb(&truth);
        for j in 0..4 {
            x0[j][2] = truth[j][2];
        }
        let opt = Options {
            two_d: true,
            tol_m: 1e-12,
            ..Options::default()
        };
        let sol = adjust(&obs, &s, &x0, &opt);
        assert_eq!(sol.status, Status::Ok);
        for j in 0..4 {
            assert!((sol.corners[j] - truth[j]).norm() < 1e-9);
        }
        assert_eq!(sol.dof, obs.len() + 3 - 8);
    }

    #[test]
    fn jacobians_pass_finite_differences() {
        let s = sensors();
        let p = Vector3::new(12.3, 2.9, 0.2);
        let h = 1e-6;
        for kind in [Kind::Azimuth(1), Kind::Elevation(2), Kind::Tdoa(3, 0)] {
            let g = gradient(&kind, &p, &s);
            for k in 0..3 {
                let mut a = p;
                let mut b = p;
                a[k] += h;
                b[k] -= h;
                let fd = (value(&kind, &a, &s) - value(&kind, &b, &s)) / (2.0 * h);
                assert!((fd - g[k]).abs() < 1e-7, "{kind:?} {k}: {fd} vs {}", g[k]);
            }
        }
        let x = perturb(&corners(Vector3::new(13.0, 2.2, 0.0), 0.4, 0.1));
        let c = Constraints::RightAnglesAndSides {
            long: 0.3,
            short: 0.2,
        };
        let (_, jac) = constraints(&x, &c, false);
        for col in 0..12 {
            let mut a = x;
            let mut b = x;
            a[col / 3][col % 3] += h;
            b[col / 3][col % 3] -= h;
            let (ga, _) = constraints(&a, &c, false);
            let (gb, _) = constraints(&b, &c, false);
            for r in 0..jac.len() {
                let fd = (ga[r] - gb[r]) / (2.0 * h);
                assert!((fd - jac[r][col]).abs() < 1e-8, "G[{r}][{col}]");
            }
        }
        let (p1, p2) = (Vector3::new(1.0, 2.0, 0.1), Vector3::new(1.25, 2.15, 0.12));
        let (_, j) = direction(&p1, &p2);
        for col in 0..6 {
            let (mut a1, mut a2, mut b1, mut b2) = (p1, p2, p1, p2);
            if col < 3 {
                a1[col] += h;
                b1[col] -= h;
            } else {
                a2[col - 3] += h;
                b2[col - 3] -= h;
            }
            let fd = (direction(&a1, &a2).0 - direction(&b1, &b2).0) / (2.0 * h);
            for r in 0..3 {
                assert!((fd[r] - j[(r, col)]).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn sigma_rr_matches_the_monte_carlo_scatter() {
        let s = sensors();
        let truth = corners(Vector3::new(13.0, 2.2, 0.0), 0.4, 0.0);
        let mut rng = Rng::new(11);
        let mut rs = Vec::new();
        let mut cov = Matrix3::zeros();
        let mut s0 = 0.0;
        let n = 400;
        let mut rejected = 0;
        for _ in 0..n {
            let obs = observe(&truth, &s, Some(&mut rng));
            let sol = adjust(&obs, &s, &perturb(&truth), &Options::default());
            assert!(
                matches!(sol.status, Status::Ok | Status::Rejected),
                "{:?} after {} iterations, omega {}",
                sol.status,
                sol.iterations,
                sol.omega
            );
            if sol.status == Status::Rejected {
                rejected += 1;
            }
            rs.push(sol.r);
            // the a-priori covariance: Σ_rr / σ̂0²
            cov += sol.sigma_rr / sol.sigma0_sq;
            s0 += sol.sigma0_sq;
        }
        cov /= n as f64;
        let mean: Vector3<f64> = rs.iter().sum::<Vector3<f64>>() / n as f64;
        let mut scat = Matrix3::zeros();
        for r in &rs {
            scat += (r - mean) * (r - mean).transpose();
        }
        scat /= (n - 1) as f64;
        // compare the variances of the two horizontal components (r is a unit vector: its
        // covariance is rank 2); sampling error of a variance from 400 draws ≈ 7 %
        for k in 0..2 {
            let ratio = scat[(k, k)] / cov[(k, k)];
            assert!(
                (ratio - 1.0).abs() < 0.2,
                "component {k}: scatter/Σ_rr = {ratio}"
            );
        }
        let s0 = s0 / n as f64;
        assert!((s0 - 1.0).abs() < 0.1, "mean σ̂0² = {s0}");
        // α = 1 %: about 4 of 400 rejected
        assert!(rejected <= 12, "{rejected} rejected");
    }

    #[test]
    fn a_gross_error_is_rejected_and_bad_epochs_get_a_status() {
        let s = sensors();
        let truth = corners(Vector3::new(13.0, 2.2, 0.0), 0.4, 0.0);
        let mut obs = observe(&truth, &s, Some(&mut Rng::new(3)));
        obs[5].value += 15f64.to_radians();
        let sol = adjust(&obs, &s, &perturb(&truth), &Options::default());
        assert_eq!(sol.status, Status::Rejected);
        // a tag without readings
        let missing: Vec<Obs> = obs.iter().filter(|o| o.tag != 2).cloned().collect();
        assert_eq!(
            adjust(&missing, &s, &truth, &Options::default()).status,
            Status::MissingTag
        );
        // one azimuth per tag: 4 readings for 12 − 4 = 8 degrees of freedom
        let few: Vec<Obs> = obs
            .iter()
            .filter(|o| o.kind == Kind::Azimuth(0))
            .cloned()
            .collect();
        assert_eq!(few.len(), 4);
        assert_eq!(
            adjust(&few, &s, &truth, &Options::default()).status,
            Status::TooFew
        );
        // all corners at one point: the constraint Jacobian vanishes, the matrix is singular
        let p = Vector3::new(13.0, 2.2, 0.1);
        let sol = adjust(&obs, &s, &[p, p, p, p], &Options::default());
        assert!(
            matches!(
                sol.status,
                Status::Singular | Status::TooFew | Status::NotConverged
            ),
            "{:?}",
            sol.status
        );
    }

    #[test]
    fn single_point_intersects_the_rays() {
        let s = sensors();
        let truth = corners(Vector3::new(13.0, 2.2, 0.0), 0.4, 0.0);
        let obs = observe(&truth, &s, None);
        for j in 0..4 {
            let p = single_point(&obs, j, &s).unwrap();
            assert!((p - truth[j]).norm() < 1e-9, "{j}");
        }
    }
}
