//! Kalman updates (seed ch. 6, SPEC §7): the iterated filter IKF (6.2)–(6.9) with the EKF as its
//! one-iteration case, the unscented update (A.1)–(A.15), the Joseph-form covariance, the global
//! χ² test with data snooping (6.14)–(6.21), and a linear Kalman filter with the
//! Rauch–Tung–Striebel smoother for the linear-Gaussian checks.
//!
//! Dimensions are dynamic (nalgebra `DMatrix`): an update epoch holds as many observations as were
//! made (tight coupling, no minimum number).

use nalgebra::allocator::Allocator;
use nalgebra::{DMatrix, DVector, DefaultAllocator, Dim, DimMin, OMatrix, OVector};

use crate::solve::{cholesky_inverse, cholesky_solve_transposed};
use crate::store::Store;

/// A measurement model: value f(x) and Jacobian H(x) (rows: observations), and the residual
/// l − f(x) (angles wrapped by the model).
pub trait Model {
    /// f(x)
    fn value(&self, x: &DVector<f64>) -> DVector<f64>;
    /// H = ∂f/∂x at x
    fn jacobian(&self, x: &DVector<f64>) -> DMatrix<f64>;
    /// l − f(x), with whatever wrapping the observation needs
    fn residual(&self, l: &DVector<f64>, x: &DVector<f64>) -> DVector<f64> {
        l - self.value(x)
    }
}

/// Result of an update.
#[derive(Debug, Clone)]
pub struct Update {
    /// posterior state
    pub x: DVector<f64>,
    /// posterior covariance (Joseph form, symmetrised)
    pub p: DMatrix<f64>,
    /// innovations v = l − f(x⁻) (prior residuals)
    pub innov: DVector<f64>,
    /// innovation covariance Q_vv = H Q⁻ Hᵀ + Q_ll at the prior
    pub s: DMatrix<f64>,
    /// iterations done
    pub iterations: usize,
}

/// Joseph form `(I − KH) P (I − KH)ᵀ + K R Kᵀ`: symmetric and positive semi-definite for any gain.
pub fn joseph(
    p: &DMatrix<f64>,
    k: &DMatrix<f64>,
    h: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = p.nrows();
    let a = DMatrix::<f64>::identity(n, n) - k * h;
    let out = &a * p * a.transpose() + k * r * k.transpose();
    (&out + out.transpose()) * 0.5
}

/// How the IKF iterates: at most `max_iter` times (1: the EKF), until a step is shorter than
/// `eps_x`, with `damped` step halving (see [`ikf_update`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkfOptions {
    /// iteration cap
    pub max_iter: usize,
    /// convergence threshold on |x_{j+1} − x_j|
    pub eps_x: f64,
    /// halve a step until the MAP cost decreases
    pub damped: bool,
}

/// Iterated Kalman filter update (6.2)–(6.9): `H_j = ∂f/∂x(x_j)`, `x_0 = x⁻`,
/// `K_j = Q⁻ H_jᵀ (Q_ll + H_j Q⁻ H_jᵀ)⁻¹`, `x_{j+1} = x⁻ + K_j (l − f(x_j) − H_j (x⁻ − x_j))` until
/// `|x_{j+1} − x_j| < eps_x` or `max_iter`; `Q⁺ = (I − K H) Q⁻` in Joseph form. `max_iter = 1` is
/// the EKF. Beyond the seed, with `damped` each step x_j → x_{j+1} is halved until the MAP cost
/// `(x − x⁻)ᵀQ⁻⁻¹(x − x⁻) + (l − f(x))ᵀQ_ll⁻¹(l − f(x))` decreases (the iterations are Gauss–Newton on
/// that cost, which overshoots where f is far from linear; not for the EKF). `None` if the
/// innovation covariance is singular.
pub fn ikf_update(
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    l: &DVector<f64>,
    r: &DMatrix<f64>,
    model: &dyn Model,
    opt: &IkfOptions,
) -> Option<Update> {
    let IkfOptions {
        max_iter,
        eps_x,
        damped,
    } = *opt;
    // the first iteration linearises at x⁻: its H, Q_vv and residual are the prior's
    let mut h = model.jacobian(x);
    let s0 = &h * p * h.transpose() + r;
    let innov = model.residual(l, x);
    let mut xj = x.clone();
    let mut k = DMatrix::<f64>::zeros(x.len(), l.len());
    let mut it = 0;
    // the MAP cost the iterations minimise, for the step control (not for the EKF case)
    let inv = |m: &DMatrix<f64>| m.clone().cholesky().map(|c| cholesky_inverse(&c));
    let weights = if damped && max_iter > 1 {
        inv(p).zip(inv(r))
    } else {
        None
    };
    let cost = |xx: &DVector<f64>| {
        weights.as_ref().map(|(pi, ri)| {
            let dx = xx - x;
            let v = model.residual(l, xx);
            dx.dot(&(pi * &dx)) + v.dot(&(ri * &v))
        })
    };
    // the cost at x_j, carried from the step that reached it
    let mut c_xj = cost(x);
    for j in 0..max_iter.max(1) {
        it = j + 1;
        let (s, res) = match j {
            0 => (s0.clone(), innov.clone()),
            _ => {
                h = model.jacobian(&xj);
                (&h * p * h.transpose() + r, model.residual(l, &xj))
            }
        };
        let si = cholesky_inverse(&s.cholesky()?);
        k = p * h.transpose() * si;
        let v = res - &h * (x - &xj);
        let mut xn = x + &k * v;
        // step control: the Gauss–Newton step may overshoot where f is far from linear (a coil's
        // 1/r³ field); halve it until the MAP cost (x − x⁻)ᵀQ⁻⁻¹(x − x⁻) + vᵀQ_ll⁻¹v decreases
        if let (Some(c0), Some(mut c1)) = (c_xj, cost(&xn)) {
            let dir = &xn - &xj;
            let mut a = 1.0;
            while c1 > c0 && a > 1e-3 {
                a *= 0.5;
                xn = &xj + &dir * a;
                c1 = cost(&xn).unwrap_or(f64::INFINITY);
            }
            c_xj = Some(c1);
        }
        let step = (&xn - &xj).amax();
        xj = xn;
        if step < eps_x {
            break;
        }
    }
    Some(Update {
        p: joseph(p, &k, &h, r),
        x: xj,
        innov,
        s: s0,
        iterations: it,
    })
}

/// The EKF written out on its own (one linearisation at x⁻): a reference for the IKF test.
pub fn ekf_update(
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    l: &DVector<f64>,
    r: &DMatrix<f64>,
    model: &dyn Model,
) -> Option<Update> {
    let h = model.jacobian(x);
    let s = &h * p * h.transpose() + r;
    let k = p * h.transpose() * s.clone().cholesky()?.inverse();
    let v = model.residual(l, x);
    Some(Update {
        x: x + &k * &v,
        p: joseph(p, &k, &h, r),
        innov: v,
        s,
        iterations: 1,
    })
}

/// Unscented update (A.1)–(A.15): 2u + 1 sigma points `x⁻ ± sqrt(u + ζ)·L_i` from the Cholesky
/// factor L of Q⁻, weights `ω_0 = ζ/(u + ζ)`, `ω_i = 1/(2(u + ζ))`; the observation is predicted
/// through f, cross- and innovation covariances from the points. (The seed prints "2−u" for 2u
/// in (A.12).) `None` if Q⁻ or the innovation covariance is not positive definite.
pub fn ukf_update(
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    l: &DVector<f64>,
    r: &DMatrix<f64>,
    model: &dyn Model,
    zeta: f64,
) -> Option<Update> {
    let u = x.len();
    let m = l.len();
    let c = (u as f64 + zeta).sqrt();
    // a tiny jitter keeps the factorisation alive where Q⁻ is only semi-definite
    let lc = (p + DMatrix::<f64>::identity(u, u) * 1e-15).cholesky()?.l();
    let mut pts = vec![x.clone()];
    for i in 0..u {
        let col = lc.column(i) * c;
        pts.push(x + &col);
        pts.push(x - &col);
    }
    let w0 = zeta / (u as f64 + zeta);
    let wi = 1.0 / (2.0 * (u as f64 + zeta));
    let w = |i: usize| if i == 0 { w0 } else { wi };
    // predicted observations as offsets from f(x⁻): (l − f(x⁻)) − (l − f(pt)) = f(pt) − f(x⁻),
    // wrapped by the model's residual, so that angles near ±π average correctly
    let r0 = model.residual(l, x);
    let ys: Vec<DVector<f64>> = pts.iter().map(|pt| &r0 - model.residual(l, pt)).collect();
    let ybar: DVector<f64> = ys
        .iter()
        .enumerate()
        .fold(DVector::zeros(m), |a, (i, y)| a + y * w(i));
    let mut s = r.clone();
    let mut pxy = DMatrix::<f64>::zeros(u, m);
    for (i, (pt, y)) in pts.iter().zip(&ys).enumerate() {
        let dy = y - &ybar;
        s += &dy * dy.transpose() * w(i);
        pxy += (pt - x) * dy.transpose() * w(i);
    }
    let k = &pxy * s.clone().cholesky()?.inverse();
    let innov = &r0 - &ybar;
    let xn = x + &k * &innov;
    let pn = p - &k * &s * k.transpose();
    Some(Update {
        x: xn,
        p: (&pn + pn.transpose()) * 0.5,
        innov: r0,
        s,
        iterations: 1,
    })
}

/// Global test (6.14)–(6.20) with data snooping (6.21): `Ω = vᵀ Q_vv⁻¹ v` against `χ²_{f,1−α}`
/// (f = number of observations); while rejected, drop the observation with the largest
/// normalised innovation |v_i|/sqrt(Q_vv,ii) and test again. Returns the indices kept (in order)
/// and those dropped.
pub fn chi2_snooping(v: &DVector<f64>, s: &DMatrix<f64>, alpha: f64) -> (Vec<usize>, Vec<usize>) {
    let mut keep: Vec<usize> = (0..v.len()).collect();
    let mut dropped = Vec::new();
    while !keep.is_empty() {
        let vk = DVector::from_iterator(keep.len(), keep.iter().map(|&i| v[i]));
        let sk = DMatrix::from_fn(keep.len(), keep.len(), |a, b| s[(keep[a], keep[b])]);
        let Some(ch) = sk.clone().cholesky() else {
            break;
        };
        let omega = vk.dot(&ch.solve(&vk));
        if omega <= crate::stats::chi2_quantile(1.0 - alpha, keep.len() as f64) {
            break;
        }
        let worst = (0..keep.len())
            .max_by(|&a, &b| {
                let na = vk[a].abs() / sk[(a, a)].sqrt();
                let nb = vk[b].abs() / sk[(b, b)].sqrt();
                na.total_cmp(&nb)
            })
            .unwrap();
        dropped.push(keep.remove(worst));
    }
    (keep, dropped)
}

/// A linear-Gaussian model for the checks: `x_{k+1} = F x_k + w`, `w ~ N(0, Q)`;
/// `z_k = H x_k + e`, `e ~ N(0, R)`.
#[derive(Debug, Clone)]
pub struct Linear {
    /// transition
    pub f: DMatrix<f64>,
    /// process noise covariance
    pub q: DMatrix<f64>,
    /// observation matrix
    pub h: DMatrix<f64>,
    /// observation noise covariance
    pub r: DMatrix<f64>,
}

/// Filtered and smoothed estimates of a linear model.
#[derive(Debug, Clone)]
pub struct LinearRun {
    /// filtered means
    pub xf: Vec<DVector<f64>>,
    /// filtered covariances
    pub pf: Vec<DMatrix<f64>>,
    /// RTS-smoothed means
    pub xs: Vec<DVector<f64>>,
    /// RTS-smoothed covariances
    pub ps: Vec<DMatrix<f64>>,
}

/// One node of the fixed-interval smoother: the filtered estimate at the node, and the
/// prediction of the next node from it with the transition between them.
#[derive(Debug, Clone)]
pub struct RtsNode<D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// filtered mean x_k
    pub xf: OVector<f64, D>,
    /// filtered covariance P_k
    pub pf: OMatrix<f64, D, D>,
    /// predicted mean of this node, x⁻_k (from the node before)
    pub xp: OVector<f64, D>,
    /// predicted covariance of this node, P⁻_k
    pub pp: OMatrix<f64, D, D>,
    /// the transition from the node before to this one, F_{k−1→k}
    pub f: OMatrix<f64, D, D>,
}

/// The smoothed means and covariances, and how many nodes could not be smoothed.
#[derive(Debug, Clone)]
pub struct RtsRun<D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// smoothed means
    pub xs: Vec<OVector<f64, D>>,
    /// smoothed covariances
    pub ps: Vec<OMatrix<f64, D, D>>,
    /// nodes whose predicted covariance P⁻_{k+1} could not be solved with (neither Cholesky nor
    /// LU): they keep their filtered estimate
    pub failed: Vec<usize>,
}

/// The Rauch–Tung–Striebel backward pass over filtered nodes: `C_k = P_k F ᵀ (P⁻_{k+1})⁻¹` (by a
/// solve, P⁻ Cᵀ = F P_k, with 10⁻¹² on P⁻'s diagonal), `x^s_k = x_k + C_k (x^s_{k+1} − x⁻_{k+1})`,
/// `P^s_k = P_k + C_k (P^s_{k+1} − P⁻_{k+1}) C_kᵀ` (symmetrised). `fix` is applied to each
/// smoothed mean (the quaternion's renormalisation). A node whose solve fails keeps its
/// filtered estimate and is listed in `failed`.
pub fn rts<D: Dim + DimMin<D, Output = D>>(
    nodes: &[RtsNode<D>],
    fix: impl FnMut(&mut OVector<f64, D>),
) -> RtsRun<D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D> + Allocator<nalgebra::U1, D>,
{
    let mut ps: Vec<OMatrix<f64, D, D>> = Vec::with_capacity(nodes.len());
    let (xs, failed) = rts_each(nodes, fix, |_, p| ps.push(p.clone()));
    ps.reverse();
    RtsRun { xs, ps, failed }
}

/// [`rts`] without keeping the smoothed covariances: `each(k, P^s_k)` sees them from the last
/// node back to the first, and only the one the next step needs is held (a 10-hour run's 737 041
/// nodes would hold 590 MB of them). Returns the smoothed means and the failed nodes; the
/// arithmetic is [`rts`]'s, bit for bit.
pub fn rts_each<D: Dim + DimMin<D, Output = D>>(
    nodes: &[RtsNode<D>],
    fix: impl FnMut(&mut OVector<f64, D>),
    each: impl FnMut(usize, &OMatrix<f64, D, D>),
) -> (Vec<OVector<f64, D>>, Vec<usize>)
where
    DefaultAllocator: Allocator<D> + Allocator<D, D> + Allocator<nalgebra::U1, D>,
{
    rts_pop(&mut nodes.to_vec(), fix, each)
}

/// [`rts_each`] over the nodes of a [`Store`], taken from it back to front (it is empty after):
/// the nodes need not be in memory together. A store that cannot give back all its nodes ends
/// the pass early, with the means of its last nodes only; the caller asks the store why.
pub fn rts_pop<D: Dim + DimMin<D, Output = D>>(
    store: &mut impl Store<RtsNode<D>>,
    mut fix: impl FnMut(&mut OVector<f64, D>),
    mut each: impl FnMut(usize, &OMatrix<f64, D, D>),
) -> (Vec<OVector<f64, D>>, Vec<usize>)
where
    DefaultAllocator: Allocator<D> + Allocator<D, D> + Allocator<nalgebra::U1, D>,
{
    let n = store.len();
    // the smoothed means back to front, reversed at the end
    let mut xs: Vec<OVector<f64, D>> = Vec::with_capacity(n);
    let mut failed = Vec::new();
    let Some(mut next) = store.pop() else {
        return (xs, failed);
    };
    let mut p_next = next.pf.clone();
    each(n - 1, &p_next);
    xs.push(next.xf.clone());
    for i in (0..n - 1).rev() {
        let Some(node) = store.pop() else {
            break;
        };
        let (r, c) = next.pp.shape_generic();
        let ppj = &next.pp + OMatrix::<f64, D, D>::identity_generic(r, c) * 1e-12;
        let rhs = &next.f * &node.pf;
        // C = (P⁻_{k+1}⁻¹ F P_k)ᵀ, the Cholesky solve's columns as lanes (the same bits)
        let solved = match ppj.clone().cholesky() {
            Some(ch) => Some(cholesky_solve_transposed(&ch, &rhs)),
            None => ppj.lu().solve(&rhs).map(|ct| ct.transpose()),
        };
        let Some(c) = solved else {
            failed.push(i);
            p_next = node.pf.clone();
            each(i, &p_next);
            xs.push(node.xf.clone());
            next = node;
            continue;
        };
        let dx = xs.last().expect("the last node's mean") - &next.xp;
        let mut xi = &node.xf + &c * dx;
        let pn = &node.pf + &c * (&p_next - &next.pp) * c.transpose();
        p_next = (&pn + pn.transpose()) * 0.5;
        fix(&mut xi);
        each(i, &p_next);
        xs.push(xi);
        next = node;
    }
    xs.reverse();
    failed.reverse();
    (xs, failed)
}

/// Kalman filter and fixed-interval Rauch–Tung–Striebel smoother ([`rts`]) over `z` (one
/// observation per step, the first at step 0 after the prior `x0`, `p0`).
pub fn kf_rts(m: &Linear, x0: &DVector<f64>, p0: &DMatrix<f64>, z: &[DVector<f64>]) -> LinearRun {
    let mut nodes: Vec<RtsNode<nalgebra::Dyn>> = Vec::new();
    let (mut x, mut p) = (x0.clone(), p0.clone());
    for (k, zk) in z.iter().enumerate() {
        if k > 0 {
            x = &m.f * &x;
            p = &m.f * &p * m.f.transpose() + &m.q;
        }
        let (xp, pp) = (x.clone(), p.clone());
        let s = &m.h * &p * m.h.transpose() + &m.r;
        let kg = &p * m.h.transpose() * s.try_inverse().expect("S invertible");
        x = &x + &kg * (zk - &m.h * &x);
        p = joseph(&p, &kg, &m.h, &m.r);
        let f = m.f.clone();
        nodes.push(RtsNode {
            xf: x.clone(),
            pf: p.clone(),
            xp,
            pp,
            f,
        });
    }
    let run = rts(&nodes, |_| {});
    LinearRun {
        xf: nodes.iter().map(|nd| nd.xf.clone()).collect(),
        pf: nodes.iter().map(|nd| nd.pf.clone()).collect(),
        xs: run.xs,
        ps: run.ps,
    }
}

/// Batch weighted least squares of the same linear problem (all states at once, prior, process and
/// observation equations as pseudo-observations): the reference the RTS smoother must match.
pub fn batch_ls(
    m: &Linear,
    x0: &DVector<f64>,
    p0: &DMatrix<f64>,
    z: &[DVector<f64>],
) -> Vec<DVector<f64>> {
    let nx = x0.len();
    let nz = m.h.nrows();
    let n = z.len();
    let dim = n * nx;
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    let mut b = DVector::<f64>::zeros(dim);
    let mut add = |rows: &DMatrix<f64>, cols: &[usize], w: &DMatrix<f64>, rhs: &DVector<f64>| {
        // rows: blocks acting on the state blocks in `cols` (each nx wide)
        let at = rows.transpose() * w;
        let ata = &at * rows;
        let atb = &at * rhs;
        for (i, &ci) in cols.iter().enumerate() {
            for (j, &cj) in cols.iter().enumerate() {
                let blk = ata.view((i * nx, j * nx), (nx, nx));
                let mut dst = a.view_mut((ci * nx, cj * nx), (nx, nx));
                dst += blk;
            }
            let mut db = b.rows_mut(ci * nx, nx);
            db += atb.rows(i * nx, nx);
        }
    };
    let eye = DMatrix::<f64>::identity(nx, nx);
    add(&eye, &[0], &p0.clone().try_inverse().unwrap(), x0);
    let qi = m.q.clone().try_inverse().unwrap();
    for k in 1..n {
        // x_k − F x_{k−1} = 0 with weight Q⁻¹
        let mut row = DMatrix::<f64>::zeros(nx, 2 * nx);
        row.view_mut((0, 0), (nx, nx)).copy_from(&(-&m.f));
        row.view_mut((0, nx), (nx, nx)).copy_from(&eye);
        add(&row, &[k - 1, k], &qi, &DVector::zeros(nx));
    }
    let ri = m.r.clone().try_inverse().unwrap();
    for (k, zk) in z.iter().enumerate() {
        let _ = nz;
        add(&m.h, &[k], &ri, zk);
    }
    let sol = a.cholesky().expect("normal matrix").solve(&b);
    (0..n).map(|k| sol.rows(k * nx, nx).into_owned()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A dipole-like observation f(x) = 1/x³ of a scalar.
    struct InvCube;
    impl Model for InvCube {
        fn value(&self, x: &DVector<f64>) -> DVector<f64> {
            DVector::from_vec(vec![x[0].powi(-3)])
        }
        fn jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
            DMatrix::from_element(1, 1, -3.0 * x[0].powi(-4))
        }
    }

    #[test]
    fn the_iterated_update_finds_the_map_of_a_strongly_nonlinear_observation() {
        // prior 2.5 ± 1, reading 1/x³ = 1 (x = 1) to 1 %: far out the field is flat, the
        // undamped Gauss–Newton steps overshoot to where it is steep and oscillate (they end at
        // x ≈ 2.47); the damped ones reach the MAP
        let x = DVector::from_vec(vec![2.5]);
        let p = DMatrix::from_element(1, 1, 1.0);
        let l = DVector::from_vec(vec![1.0]);
        let r = DMatrix::from_element(1, 1, (0.01f64).powi(2));
        let u = ikf_update(
            &x,
            &p,
            &l,
            &r,
            &InvCube,
            &IkfOptions {
                max_iter: 50,
                eps_x: 1e-12,
                damped: true,
            },
        )
        .unwrap();
        let cost = |v: f64| (v - 2.5).powi(2) + ((1.0 - v.powi(-3)) / 0.01).powi(2);
        // the MAP by brute force on a fine grid
        let best = (1..300_000)
            .map(|i| 0.5 + i as f64 * 2e-5)
            .min_by(|a, b| cost(*a).total_cmp(&cost(*b)))
            .unwrap();
        assert!((u.x[0] - best).abs() < 1e-4, "ikf {} vs MAP {best}", u.x[0]);
        assert!(cost(u.x[0]) <= cost(2.5));
        let plain = ikf_update(
            &x,
            &p,
            &l,
            &r,
            &InvCube,
            &IkfOptions {
                max_iter: 50,
                eps_x: 1e-12,
                damped: false,
            },
        )
        .unwrap();
        assert!((plain.x[0] - best).abs() > 0.5, "undamped {}", plain.x[0]);
        // the EKF (one iteration) is left undamped: it equals the textbook step
        let e = ikf_update(
            &x,
            &p,
            &l,
            &r,
            &InvCube,
            &IkfOptions {
                max_iter: 1,
                eps_x: 1e-12,
                damped: true,
            },
        )
        .unwrap();
        let ekf = ekf_update(&x, &p, &l, &r, &InvCube).unwrap();
        assert!((e.x[0] - ekf.x[0]).abs() < 1e-12);
    }

    /// A nonlinear range-bearing model of a 2D point.
    struct RangeBearing {
        s: [f64; 2],
    }
    impl Model for RangeBearing {
        fn value(&self, x: &DVector<f64>) -> DVector<f64> {
            let (dx, dy) = (x[0] - self.s[0], x[1] - self.s[1]);
            DVector::from_vec(vec![dx.hypot(dy), dy.atan2(dx)])
        }
        fn jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
            let (dx, dy) = (x[0] - self.s[0], x[1] - self.s[1]);
            let r2 = dx * dx + dy * dy;
            let r = r2.sqrt();
            DMatrix::from_row_slice(2, 2, &[dx / r, dy / r, -dy / r2, dx / r2])
        }
        fn residual(&self, l: &DVector<f64>, x: &DVector<f64>) -> DVector<f64> {
            let mut v = l - self.value(x);
            v[1] = crate::rotation::wrap_pi(v[1]);
            v
        }
    }

    /// A linear observation of the first two states.
    struct Lin;
    impl Model for Lin {
        fn value(&self, x: &DVector<f64>) -> DVector<f64> {
            DVector::from_vec(vec![x[0] + 2.0 * x[1], x[1] - x[2]])
        }
        fn jacobian(&self, _: &DVector<f64>) -> DMatrix<f64> {
            DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 0.0, 0.0, 1.0, -1.0])
        }
    }

    #[test]
    fn ikf_with_one_iteration_is_the_ekf_and_iterating_helps_a_nonlinear_update() {
        let x = DVector::from_vec(vec![3.0, 1.0]);
        let p = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0]));
        let m = RangeBearing { s: [0.0, 0.0] };
        let truth = DVector::from_vec(vec![3.6, 1.5]);
        let l = m.value(&truth);
        let r = DMatrix::from_diagonal(&DVector::from_vec(vec![1e-4, 1e-6]));
        let a = ikf_update(
            &x,
            &p,
            &l,
            &r,
            &m,
            &IkfOptions {
                max_iter: 1,
                eps_x: 0.0,
                damped: true,
            },
        )
        .unwrap();
        let b = ekf_update(&x, &p, &l, &r, &m).unwrap();
        assert!((&a.x - &b.x).amax() < 1e-14 && (&a.p - &b.p).amax() < 1e-14);
        let c = ikf_update(
            &x,
            &p,
            &l,
            &r,
            &m,
            &IkfOptions {
                max_iter: 20,
                eps_x: 1e-12,
                damped: true,
            },
        )
        .unwrap();
        assert!((&c.x - &truth).norm() < (&a.x - &truth).norm());
        assert!((&c.x - &truth).norm() < 0.01, "{}", c.x);
        assert!(c.iterations > 1);
    }

    #[test]
    fn ukf_equals_the_kalman_update_on_a_linear_model() {
        let x = DVector::from_vec(vec![1.0, -0.5, 2.0]);
        let p = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.0, -0.2, 0.1, -0.2, 0.5]);
        let l = DVector::from_vec(vec![0.7, -2.1]);
        let r = DMatrix::from_diagonal(&DVector::from_vec(vec![0.1, 0.2]));
        let a = ikf_update(
            &x,
            &p,
            &l,
            &r,
            &Lin,
            &IkfOptions {
                max_iter: 10,
                eps_x: 1e-12,
                damped: true,
            },
        )
        .unwrap();
        for zeta in [0.5, 1.0, 3.0] {
            let b = ukf_update(&x, &p, &l, &r, &Lin, zeta).unwrap();
            assert!((&a.x - &b.x).amax() < 1e-10, "ζ = {zeta}");
            assert!((&a.p - &b.p).amax() < 1e-10, "ζ = {zeta}");
        }
    }

    #[test]
    fn joseph_form_stays_symmetric_positive_definite() {
        let p = DMatrix::from_row_slice(2, 2, &[1e6, 0.5, 0.5, 1e-6]);
        let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let r = DMatrix::from_row_slice(1, 1, &[1e-9]);
        let k = &p * h.transpose() / (p[(0, 0)] + r[(0, 0)]);
        let j = joseph(&p, &k, &h, &r);
        assert_eq!(j, j.transpose());
        assert!(j.clone().cholesky().is_some());
    }

    #[test]
    fn data_snooping_drops_the_gross_observation() {
        let mut v = DVector::from_vec(vec![0.1, -0.2, 0.05, 0.15, -0.1]);
        let s = DMatrix::<f64>::identity(5, 5) * 0.04;
        let (keep, dropped) = chi2_snooping(&v, &s, 0.01);
        assert!(dropped.is_empty() && keep.len() == 5);
        v[3] = 2.0;
        let (keep, dropped) = chi2_snooping(&v, &s, 0.01);
        assert_eq!(dropped, vec![3]);
        assert_eq!(keep, vec![0, 1, 2, 4]);
    }

    fn cv_model() -> Linear {
        let dt = 0.5;
        Linear {
            f: DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]),
            q: DMatrix::from_row_slice(2, 2, &[dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt])
                * 0.05,
            h: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            r: DMatrix::from_row_slice(1, 1, &[0.25]),
        }
    }

    fn cv_data(m: &Linear, n: usize, seed: u64) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
        let mut rng = Rng::new(seed);
        let lq = m.q.clone().cholesky().unwrap().l();
        let mut x = DVector::from_vec(vec![0.0, 1.0]);
        let (mut xs, mut zs) = (Vec::new(), Vec::new());
        for k in 0..n {
            if k > 0 {
                let w = &lq * DVector::from_vec(vec![rng.normal(), rng.normal()]);
                x = &m.f * &x + w;
            }
            xs.push(x.clone());
            zs.push(&m.h * &x + DVector::from_vec(vec![0.5 * rng.normal()]));
        }
        (xs, zs)
    }

    #[test]
    fn rts_matches_batch_least_squares_and_is_never_worse_than_the_filter() {
        let m = cv_model();
        let x0 = DVector::from_vec(vec![0.0, 1.0]);
        let p0 = DMatrix::<f64>::identity(2, 2);
        let (truth, z) = cv_data(&m, 60, 5);
        let run = kf_rts(&m, &x0, &p0, &z);
        let batch = batch_ls(&m, &x0, &p0, &z);
        for k in 0..z.len() {
            assert!((&run.xs[k] - &batch[k]).amax() < 1e-8, "step {k}");
            // smoothed variance never above the filtered one
            for i in 0..2 {
                assert!(run.ps[k][(i, i)] <= run.pf[k][(i, i)] + 1e-12);
            }
        }
        // over many runs the smoothed error is smaller than the filtered one
        let (mut ef, mut es) = (0.0, 0.0);
        for seed in 0..30 {
            let (truth, z) = cv_data(&m, 60, 100 + seed);
            let run = kf_rts(&m, &x0, &p0, &z);
            for k in 0..z.len() {
                ef += (run.xf[k][0] - truth[k][0]).powi(2);
                es += (run.xs[k][0] - truth[k][0]).powi(2);
            }
        }
        assert!(es < 0.8 * ef, "smoothed {es} vs filtered {ef}");
        let _ = truth;
    }
}
