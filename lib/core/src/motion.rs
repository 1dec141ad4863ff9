//! The 10-state motion model (seed 5.3, SPEC §6): prediction (5.22) with Φ (5.30)–(5.33), B (5.34),
//! C (5.29), and the covariance propagation (5.52) with A (5.56)–(5.62).
//!
//! State (5.21): `x = (x, y, z, ẋ, ẏ, ż, q0, q1, q2, q3)`, position and velocity in the local
//! frame, q the orientation (body → local).

use crate::inertial::delta_r;
use crate::rotation::{m_delta_q, rot_matrix};
use nalgebra::allocator::Allocator;
use nalgebra::{
    DefaultAllocator, Dim, Matrix, Matrix3, MatrixView, OMatrix, SMatrix, SVector, Storage,
    Vector3, Vector4, U1, U10, U3, U4,
};

/// The state vector (5.21).
pub type State = SVector<f64, 10>;
/// A 10-vector in the state's space (a column of a Jacobian, a cross-covariance).
pub type StateVec = SVector<f64, 10>;
/// A 10 × 10 covariance (cofactor) matrix.
pub type Cov = SMatrix<f64, 10, 10>;
/// A 10 × 3 input Jacobian.
pub type Mat10x3 = SMatrix<f64, 10, 3>;

/// Position of the state.
pub fn pos(x: &State) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}
/// Velocity of the state.
pub fn vel(x: &State) -> Vector3<f64> {
    Vector3::new(x[3], x[4], x[5])
}
/// Quaternion of the state.
pub fn quat(x: &State) -> Vector4<f64> {
    Vector4::new(x[6], x[7], x[8], x[9])
}

/// Eq. (5.29): `C = R(q) · ΔR(φ̇) · R(q)ᵀ`, the rotation of the velocity direction by the gyro,
/// from R(q) and ΔR(φ̇Δt) ([`delta_r`]).
pub fn c_matrix(r: &Matrix3<f64>, dr: &Matrix3<f64>) -> Matrix3<f64> {
    r * dr * r.transpose()
}

/// Eq. (5.22): `x_{k+1} = Φ(φ̇_{k+1}) · x_k + B · R(q_k) · u_{k+1}` for extracted body rates `w`
/// and dynamic body accelerations `u` over `dt`. The quaternion is not renormalised here.
pub fn predict(x: &State, w: &Vector3<f64>, u: &Vector3<f64>, dt: f64) -> State {
    let q = quat(x);
    let r = rot_matrix(&q);
    let au = r * u;
    let v = vel(x);
    let p = pos(x) + v * dt + au * (0.5 * dt * dt);
    let vn = r * (delta_r(w, dt) * (r.transpose() * v)) + au * dt;
    let qn = m_delta_q(w, dt) * q;
    State::from_column_slice(&[
        p[0], p[1], p[2], vn[0], vn[1], vn[2], qn[0], qn[1], qn[2], qn[3],
    ])
}

/// Eqs. (5.30)–(5.33): the seed's transition matrix `Φ = diag(Φ11, Φ22)`, `Φ11 = [[I, Δt·I], [0, C]]`,
/// `Φ22 = M_Δq` (5.32). It ignores how C and R(q)·u depend on q; see [`jacobian_state`].
pub fn phi(q: &Vector4<f64>, w: &Vector3<f64>, dt: f64) -> Cov {
    phi_of(&rot_matrix(q), &delta_r(w, dt), w, dt)
}

/// [`phi`] from R(q) and ΔR(φ̇Δt), which the full Jacobian needs too.
fn phi_of(r: &Matrix3<f64>, dr: &Matrix3<f64>, w: &Vector3<f64>, dt: f64) -> Cov {
    let mut f = Cov::identity();
    let c = c_matrix(r, dr);
    for i in 0..3 {
        f[(i, 3 + i)] = dt;
    }
    f.fixed_view_mut::<3, 3>(3, 3).copy_from(&c);
    f.fixed_view_mut::<4, 4>(6, 6).copy_from(&m_delta_q(w, dt));
    f
}

/// Eq. (5.34): the control matrix B (rows 1–3 ½Δt²·I, rows 4–6 Δt·I, rows 7–10 zero).
pub fn b_matrix(dt: f64) -> Mat10x3 {
    let mut b = Mat10x3::zeros();
    for i in 0..3 {
        b[(i, i)] = 0.5 * dt * dt;
        b[(3 + i, i)] = dt;
    }
    b
}

/// ∂(R(q)·a)/∂q for R of (4.18) including its 1/|q|² factor (3 × 4).
pub fn d_rot_times(q: &Vector4<f64>, a: &Vector3<f64>) -> SMatrix<f64, 3, 4> {
    let n = q.norm_squared();
    let (q0, qv) = (q[0], Vector3::new(q[1], q[2], q[3]));
    // unnormalised R̃(q)·a = (q0² − |qv|²) a + 2 (qv·a) qv + 2 q0 (qv × a)
    let d0 = 2.0 * (q0 * a + qv.cross(a));
    let dv = Matrix3::identity() * (2.0 * qv.dot(a)) + 2.0 * qv * a.transpose()
        - 2.0 * a * qv.transpose()
        - 2.0 * q0 * skew(a);
    let ra = rot_matrix(q) * a; // = R̃a / n
    let mut j = SMatrix::<f64, 3, 4>::zeros();
    j.fixed_view_mut::<3, 1>(0, 0).copy_from(&d0);
    j.fixed_view_mut::<3, 3>(0, 1).copy_from(&dv);
    j / n - ra * (q.transpose() * (2.0 / n))
}

/// The cross-product matrix `[a]×` with `[a]× b = a × b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0)
}

/// The full Jacobian ∂f/∂x of (5.22): the seed's Φ (5.30) plus the dependence of C (5.29) and
/// of R(q)·u on q (SPEC §6 allows it as an improvement). Checked by finite differences.
pub fn jacobian_state(x: &State, w: &Vector3<f64>, u: &Vector3<f64>, dt: f64) -> Cov {
    let q = quat(x);
    let v = vel(x);
    let r = rot_matrix(&q);
    let dr = delta_r(w, dt);
    let mut f = phi_of(&r, &dr, w, dt);
    let dcv = rotated_velocity_jacobian(&q, &r, &dr, &v);
    // R(q)·u's dependence on q: none without an acceleration (outside its peaks, most samples)
    let (fp, fv) = if *u == Vector3::zeros() {
        (SMatrix::<f64, 3, 4>::zeros(), dcv)
    } else {
        let dru = d_rot_times(&q, u);
        (dru * (0.5 * dt * dt), dcv + dru * dt)
    };
    f.fixed_view_mut::<3, 4>(0, 6).copy_from(&fp);
    f.fixed_view_mut::<3, 4>(3, 6).copy_from(&fv);
    f
}

/// ∂(C v)/∂q for C = R ΔR Rᵀ: dR(b)/dq |_{b = ΔR Rᵀ v} + R ΔR · d(Rᵀ v)/dq, Rᵀ = R(q*). Zero at
/// rest (v = 0, as the ZUPT leaves it): every term is a product with v.
fn rotated_velocity_jacobian(
    q: &Vector4<f64>,
    r: &Matrix3<f64>,
    dr: &Matrix3<f64>,
    v: &Vector3<f64>,
) -> SMatrix<f64, 3, 4> {
    if *v == Vector3::zeros() {
        return SMatrix::zeros();
    }
    let b = dr * (r.transpose() * v);
    let qc = Vector4::new(q[0], -q[1], -q[2], -q[3]);
    let mut drt = d_rot_times(&qc, v);
    for c in 1..4 {
        for i in 0..3 {
            drt[(i, c)] = -drt[(i, c)];
        }
    }
    d_rot_times(q, &b) + r * dr * drt
}

/// Eq. (5.62): `A = ∂f/∂φ̇` (10 × 3): zero for the position, ∂f_ṗ/∂φ̇ (5.58)–(5.61) for the
/// velocity, ∂f_q/∂φ̇ (5.56) for the quaternion. With ΔR = I + [φ̇Δt]× the velocity block is
/// `−Δt · R [Rᵀ ṗ]×` (the seed writes it element by element in (5.59)–(5.61)).
pub fn a_matrix(x: &State, dt: f64) -> Mat10x3 {
    let q = quat(x);
    let r = rot_matrix(&q);
    let wv = r.transpose() * vel(x);
    let dv = -(r * skew(&wv)) * dt;
    let (q0, q1, q2, q3) = (q[0], q[1], q[2], q[3]);
    let h = dt / 2.0;
    let dq = SMatrix::<f64, 4, 3>::new(
        -q1, -q2, -q3, //
        q0, -q3, q2, //
        q3, q0, -q1, //
        -q2, q1, q0,
    ) * h;
    let mut a = Mat10x3::zeros();
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&dv);
    a.fixed_view_mut::<4, 3>(6, 0).copy_from(&dq);
    a
}

/// The transition matrix of one step: the full Jacobian ([`jacobian_state`]) or, with `full`
/// false, the seed's Φ (5.30).
pub fn transition(x: &State, w: &Vector3<f64>, u: &Vector3<f64>, dt: f64, full: bool) -> Cov {
    if full {
        jacobian_state(x, w, u, dt)
    } else {
        phi(&quat(x), w, dt)
    }
}

/// Eq. (5.52): `Q_{k+1} = F Q_k Fᵀ + (B R(q_k)) Q_uu (B R(q_k))ᵀ + A Q_φφ Aᵀ` with diagonal Q_uu
/// (5.53) and Q_φφ (5.63) given as variances `var_u`, `var_w`, and the transition `f` (the seed's
/// Φ (5.30) or the full Jacobian, [`transition`]).
pub fn propagate_cov_with(
    qxx: &Cov,
    f: &Cov,
    x: &State,
    dt: f64,
    var_u: &Vector3<f64>,
    var_w: &Vector3<f64>,
) -> Cov {
    let mut q = f_q_ft(f, qxx);
    add_input_noise(&mut q, &InputNoise::new(x, dt, var_u, var_w));
    q
}

/// The input noise factors of (5.52): `G_u = B R(q) σ_u` without its zero quaternion rows (rows
/// 0..6) and `G_φ = A σ_φ` without its zero position rows (rows 3..10).
struct InputNoise {
    gu: SMatrix<f64, 6, 3>,
    gw: SMatrix<f64, 7, 3>,
}

impl InputNoise {
    fn new(x: &State, dt: f64, var_u: &Vector3<f64>, var_w: &Vector3<f64>) -> Self {
        let r = rot_matrix(&quat(x));
        let a = a_matrix(x, dt);
        let (su, sw) = (var_u.map(f64::sqrt), var_w.map(f64::sqrt));
        // B's rows are ½Δt²·I and Δt·I (5.34): B R is R scaled, in the products' order
        let h = 0.5 * dt * dt;
        let gu = SMatrix::<f64, 6, 3>::from_fn(|i, k| {
            let b = if i < 3 { h } else { dt };
            (b * r[(i % 3, k)]) * su[k]
        });
        let gw = SMatrix::<f64, 7, 3>::from_fn(|i, k| a[(3 + i, k)] * sw[k]);
        Self { gu, gw }
    }

    /// Input k's term of rows i and j (of ten) in G_u G_uᵀ (i, j < 6).
    fn u(&self, i: usize, j: usize, k: usize) -> f64 {
        self.gu[(i, k)] * self.gu[(j, k)]
    }

    /// Input k's term of rows i and j (of ten) in G_φ G_φᵀ (i, j ≥ 3).
    fn w(&self, i: usize, j: usize, k: usize) -> f64 {
        self.gw[(i - 3, k)] * self.gw[(j - 3, k)]
    }
}

/// `q += G_u G_uᵀ + G_φ G_φᵀ`, once per pair (i ≤ j) and mirrored: the products are symmetric, so
/// is q. Each pair sums its inputs in order; a factor's zero rows are left out, and the position
/// rows with the quaternion rows get no noise (+0).
fn add_input_noise(q: &mut Cov, g: &InputNoise) {
    let mut add = |i: usize, j: usize, v: f64| {
        q[(i, j)] += v;
        q[(j, i)] = q[(i, j)];
    };
    for i in 0..3 {
        for j in i..6 {
            add(i, j, (g.u(i, j, 0) + g.u(i, j, 1)) + g.u(i, j, 2));
        }
        for j in 6..10 {
            add(i, j, 0.0);
        }
    }
    for i in 3..6 {
        for j in i..6 {
            let t = |k| g.u(i, j, k) + g.w(i, j, k);
            add(i, j, (t(0) + t(1)) + t(2));
        }
    }
    for i in 3..10 {
        for j in i.max(6)..10 {
            add(i, j, (g.w(i, j, 0) + g.w(i, j, 1)) + g.w(i, j, 2));
        }
    }
}

/// Whether `f` has the block pattern of every transition of (5.22) ([`phi`], [`jacobian_state`]):
/// velocity and quaternion do not depend on the position, the quaternion not on the velocity.
fn motion_pattern(f: &Cov) -> bool {
    let no_pos = (3..10).all(|i| (0..3).all(|j| f[(i, j)] == 0.0));
    no_pos && (6..10).all(|i| (3..6).all(|j| f[(i, j)] == 0.0))
}

/// `F Q Fᵀ`, exactly symmetric, for a symmetric `q`. With the block pattern of
/// [`motion_pattern`] (rows p, v, q of F nonzero over columns 0..10, 3..10 and 6..10) it takes
/// about 1 050 products instead of 2 000; any other F the full product.
pub fn f_q_ft(f: &Cov, q: &Cov) -> Cov {
    if !motion_pattern(f) {
        let r = f * q * f.transpose();
        return (r + r.transpose()) * 0.5;
    }
    let fp = f.fixed_rows::<3>(0);
    let fv = f.fixed_view::<3, 7>(3, 3);
    let fq = f.fixed_view::<4, 4>(6, 6);
    // T = F Q by row blocks, each over the columns R = T Fᵀ reads of it (the upper blocks),
    // then R_ab = T_a F_bᵀ over the columns where F_b is not zero
    let dt = position_rows_dt(f);
    let xp = f.fixed_view::<3, 4>(0, 6);
    let tp = match dt {
        Some(dt) => position_rows_times(dt, &xp, q),
        None => fp * q,
    };
    let tv = fv * q.fixed_view::<7, 7>(3, 3);
    // without a rate the quaternion rows are the identity's: its products are what they
    // multiply (their unit terms exact, their zero ones adding nothing)
    let still = is_identity(&fq);
    let tq = match still {
        true => q.fixed_view::<4, 4>(6, 6).into_owned(),
        false => fq * q.fixed_view::<4, 4>(6, 6),
    };
    let mut r = Cov::zeros();
    // R_pp = T_p F_pᵀ = (F_p T_pᵀ)ᵀ, each entry summed in the same order
    let rpp = match dt {
        Some(dt) => position_rows_times(dt, &xp, &tp.transpose()).transpose(),
        None => tp * fp.transpose(),
    };
    r.fixed_view_mut::<3, 3>(0, 0).copy_from(&rpp);
    r.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(tp.fixed_columns::<7>(3) * fv.transpose()));
    r.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(tv * fv.transpose()));
    if still {
        r.fixed_view_mut::<3, 4>(0, 6)
            .copy_from(&tp.fixed_columns::<4>(6));
        r.fixed_view_mut::<3, 4>(3, 6)
            .copy_from(&tv.fixed_columns::<4>(3));
        r.fixed_view_mut::<4, 4>(6, 6).copy_from(&tq);
    } else {
        r.fixed_view_mut::<3, 4>(0, 6)
            .copy_from(&(tp.fixed_columns::<4>(6) * fq.transpose()));
        r.fixed_view_mut::<3, 4>(3, 6)
            .copy_from(&(tv.fixed_columns::<4>(3) * fq.transpose()));
        r.fixed_view_mut::<4, 4>(6, 6)
            .copy_from(&(tq * fq.transpose()));
    }
    // the lower blocks mirror the upper ones; the diagonal blocks made symmetric
    for i in 0..10 {
        for j in 0..i {
            let same_block = block_of(i) == block_of(j);
            r[(i, j)] = if same_block {
                let m = 0.5 * (r[(i, j)] + r[(j, i)]);
                r[(j, i)] = m;
                m
            } else {
                r[(j, i)]
            };
        }
    }
    r
}

/// Whether a block is exactly the identity (the quaternion rows of a step without rate).
fn is_identity<S: Storage<f64, U4, U4>>(b: &Matrix<f64, U4, U4, S>) -> bool {
    (0..4).all(|i| (0..4).all(|j| b[(i, j)] == if i == j { 1.0 } else { 0.0 }))
}

/// Δt where F's position rows are `[I, Δt·I, X]` (every transition of (5.22): ṗ = v, the
/// quaternion columns X free), else `None`.
fn position_rows_dt(f: &Cov) -> Option<f64> {
    let dt = f[(0, 3)];
    let pattern = (0..3).all(|i| {
        (0..6).all(|j| {
            let want = match j {
                _ if j == i => 1.0,
                _ if j == i + 3 => dt,
                _ => 0.0,
            };
            f[(i, j)] == want
        })
    });
    pattern.then_some(dt)
}

/// `[I, Δt·I, X] A` for the position rows of [`position_rows_dt`], each entry summed in the
/// order of the full product (its zero terms add nothing, its unit ones are exact): the same bits.
fn position_rows_times<C: Dim, S: Storage<f64, U10, C>>(
    dt: f64,
    x: &MatrixView<f64, U3, U4, U1, U10>,
    a: &Matrix<f64, U10, C, S>,
) -> OMatrix<f64, U3, C>
where
    DefaultAllocator: Allocator<U3, C>,
{
    let (_, c) = a.shape_generic();
    OMatrix::<f64, U3, C>::from_fn_generic(U3, c, |i, j| {
        let mut s = a[(i, j)] + dt * a[(3 + i, j)];
        for k in 0..4 {
            s += x[(i, k)] * a[(6 + k, j)];
        }
        s
    })
}

/// `F A` for any `a`: with the block pattern of [`motion_pattern`] about 670 products instead of
/// 1 000, 360 when `a` has the pattern too (the smoother's transition over a span is the product
/// of its samples' F, which keeps it); the position rows without their zero and unit terms.
pub fn f_times(f: &Cov, a: &Cov) -> Cov {
    if !motion_pattern(f) {
        return f * a;
    }
    let mut r = Cov::zeros();
    let tp = match position_rows_dt(f) {
        Some(dt) => position_rows_times(dt, &f.fixed_view::<3, 4>(0, 6), a),
        None => f.fixed_rows::<3>(0) * a,
    };
    r.fixed_rows_mut::<3>(0).copy_from(&tp);
    let (fv, fq) = (f.fixed_view::<3, 7>(3, 3), f.fixed_view::<4, 4>(6, 6));
    if motion_pattern(a) {
        // the velocity and quaternion rows of `a` are zero left of their own block
        r.fixed_view_mut::<3, 7>(3, 3)
            .copy_from(&(fv * a.fixed_view::<7, 7>(3, 3)));
        r.fixed_view_mut::<4, 4>(6, 6)
            .copy_from(&(fq * a.fixed_view::<4, 4>(6, 6)));
    } else {
        r.fixed_rows_mut::<3>(3)
            .copy_from(&(fv * a.fixed_rows::<7>(3)));
        r.fixed_rows_mut::<4>(6)
            .copy_from(&(fq * a.fixed_rows::<4>(6)));
    }
    r
}

/// The state block of index i: position 0, velocity 1, quaternion 2.
fn block_of(i: usize) -> usize {
    match i {
        0..3 => 0,
        3..6 => 1,
        _ => 2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{quat_from_euler, quat_from_rotvec, quat_mul, quat_normalize};

    fn state(q: Vector4<f64>) -> State {
        State::from_column_slice(&[1.0, -2.0, 0.5, 0.4, -0.2, 0.05, q[0], q[1], q[2], q[3]])
    }

    fn fd_state(x: &State, w: &Vector3<f64>, u: &Vector3<f64>, dt: f64) -> Cov {
        let mut j = Cov::zeros();
        let h = 1e-6;
        for c in 0..10 {
            let mut a = *x;
            let mut b = *x;
            a[c] += h;
            b[c] -= h;
            let d = (predict(&a, w, u, dt) - predict(&b, w, u, dt)) / (2.0 * h);
            j.set_column(c, &d);
        }
        j
    }

    #[test]
    fn state_jacobian_passes_finite_differences() {
        let q = quat_from_euler(0.2, -0.3, 1.1);
        let x = state(q);
        let w = Vector3::new(0.3, -0.5, 0.9);
        let u = Vector3::new(0.8, -0.4, 0.2);
        let dt = 0.005;
        let f = jacobian_state(&x, &w, &u, dt);
        let fd = fd_state(&x, &w, &u, dt);
        let err = (f - fd).abs().max();
        assert!(err < 1e-8, "max |F − FD| = {err}");
        // without an acceleration (the branch that skips ∂(R u)/∂q), and without any input
        for w0 in [w, Vector3::zeros()] {
            let z = Vector3::zeros();
            let err0 = (jacobian_state(&x, &w0, &z, dt) - fd_state(&x, &w0, &z, dt))
                .abs()
                .max();
            assert!(err0 < 1e-8, "u = 0, w = {w0:?}: max |F − FD| = {err0}");
        }
        // at rest (the branch that skips ∂(C v)/∂q, a product with v)
        let mut rest = x;
        rest.fixed_rows_mut::<3>(3).fill(0.0);
        for (w0, u0) in [(w, u), (Vector3::zeros(), Vector3::zeros())] {
            let err0 = (jacobian_state(&rest, &w0, &u0, dt) - fd_state(&rest, &w0, &u0, dt))
                .abs()
                .max();
            assert!(err0 < 1e-8, "v = 0, w = {w0:?}: max |F − FD| = {err0}");
        }
        // the seed's Φ is F without the q-columns of rows 1–6
        let p = phi(&q, &w, dt);
        for r in 0..10 {
            for c in 0..10 {
                if r < 6 && c >= 6 {
                    continue;
                }
                assert!((p[(r, c)] - f[(r, c)]).abs() < 1e-12, "({r},{c})");
            }
        }
    }

    #[test]
    fn rate_jacobian_passes_finite_differences() {
        let q = quat_from_euler(-0.1, 0.25, -2.0);
        let x = state(q);
        let w = Vector3::new(0.1, 0.2, -0.7);
        let u = Vector3::new(0.1, 0.0, -0.3);
        let dt = 0.005;
        let a = a_matrix(&x, dt);
        let h = 1e-6;
        for c in 0..3 {
            let mut wp = w;
            let mut wm = w;
            wp[c] += h;
            wm[c] -= h;
            let d = (predict(&x, &wp, &u, dt) - predict(&x, &wm, &u, dt)) / (2.0 * h);
            for r in 0..10 {
                assert!(
                    (a[(r, c)] - d[r]).abs() < 1e-9,
                    "({r},{c}) {} vs {}",
                    a[(r, c)],
                    d[r]
                );
            }
        }
    }

    #[test]
    fn a_rotation_about_each_axis_integrates_to_the_right_quaternion() {
        let dt = 0.005;
        for axis in 0..3 {
            let mut w = Vector3::zeros();
            w[axis] = 0.5; // rad/s, 2 s → 1 rad about the carried axis
            let q0 = quat_from_euler(0.1, -0.2, 0.7);
            let mut x = state(q0);
            for _ in 0..400 {
                x = predict(&x, &w, &Vector3::zeros(), dt);
                let qn = quat_normalize(&quat(&x));
                x.fixed_rows_mut::<4>(6).copy_from(&qn);
            }
            let expect = quat_mul(&q0, &quat_from_rotvec(&(w * 2.0)));
            let got = quat(&x);
            let d = (got - expect).norm().min((got + expect).norm());
            assert!(d < 1e-4, "axis {axis}: {d}");
        }
    }

    #[test]
    fn velocity_turns_with_the_heading_and_keeps_its_speed() {
        // level platform driving along its x-axis, turning at 0.5 rad/s for π s: heading +π/2
        let dt = 0.005;
        let mut x = State::from_column_slice(&[0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        let w = Vector3::new(0.0, 0.0, 0.5);
        let n = (std::f64::consts::PI / dt).round() as usize;
        for _ in 0..n {
            x = predict(&x, &w, &Vector3::zeros(), dt);
            let qn = quat_normalize(&quat(&x));
            x.fixed_rows_mut::<4>(6).copy_from(&qn);
        }
        let v = vel(&x);
        assert!(v[0].abs() < 2e-3 && (v[1] - 0.5).abs() < 2e-3, "{v}");
        // a circle of radius 1 m: after a quarter turn the platform is at (1, 1)
        assert!(
            (x[0] - 1.0).abs() < 5e-3 && (x[1] - 1.0).abs() < 5e-3,
            "{} {}",
            x[0],
            x[1]
        );
    }

    #[test]
    fn the_block_product_is_the_full_product_for_both_transitions_and_any_other_f() {
        let x = state(quat_normalize(&Vector4::new(0.9, 0.1, -0.2, 0.3)));
        let (w, u) = (
            Vector3::new(0.05, -0.02, 0.4),
            Vector3::new(0.3, 0.1, -0.05),
        );
        // a full symmetric positive definite Q with every correlation
        let m = Cov::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.01 - 0.04);
        let q = m * m.transpose() + Cov::identity() * 1e-3;
        let mut dense = transition(&x, &w, &u, 0.005, true);
        dense[(4, 1)] = 0.25; // velocity on position: not the pattern
        for f in [
            transition(&x, &w, &u, 0.005, true),
            transition(&x, &w, &u, 0.005, false),
            dense,
        ] {
            let want = f * q * f.transpose();
            let got = f_q_ft(&f, &q);
            assert_eq!(got, got.transpose());
            let err = (got - want).abs().max() / want.abs().max();
            assert!(err < 1e-14, "{err}");
        }
        for f in [transition(&x, &w, &u, 0.005, true), dense] {
            let err = (f_times(&f, &m) - f * m).abs().max() / (f * m).abs().max();
            assert!(err < 1e-14, "{err}");
        }
        // a product of transitions keeps the pattern: its F A is F A to the bit
        let a = transition(&x, &w, &u, 0.005, false) * transition(&x, &u, &w, 0.005, true);
        assert!(motion_pattern(&a));
        let f = transition(&x, &w, &u, 0.005, true);
        let bits = |c: &Cov| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&f_times(&f, &a)), bits(&(f * a)));
        assert!(motion_pattern(&transition(&x, &w, &u, 0.005, true)));
        assert!(!motion_pattern(&dense));
    }

    /// The block product sums each entry as the full product does, without its zero terms.
    #[test]
    fn the_block_product_gives_the_full_products_bits_on_its_upper_blocks() {
        let x = state(quat_normalize(&Vector4::new(0.9, 0.1, -0.2, 0.3)));
        let m = Cov::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.01 - 0.04);
        let q = m * m.transpose() + Cov::identity() * 1e-3;
        for (i, full) in [true, false].into_iter().enumerate() {
            let w = Vector3::new(0.05, -0.02, 0.4 + i as f64);
            let f = transition(&x, &w, &Vector3::new(0.3, 0.1, -0.05), 0.005, full);
            assert_eq!(position_rows_dt(&f), Some(0.005));
            let (got, want) = (f_q_ft(&f, &q), f * q * f.transpose());
            for a in 0..10 {
                for b in a..10 {
                    // the diagonal blocks are averaged with their mirror: compare the others
                    if block_of(a) != block_of(b) {
                        assert_eq!(got[(a, b)].to_bits(), want[(a, b)].to_bits(), "({a}, {b})");
                    }
                }
            }
        }
        let mut other = transition(&x, &Vector3::zeros(), &Vector3::zeros(), 0.005, true);
        other[(1, 4)] = 0.01;
        assert_eq!(position_rows_dt(&other), None);
    }

    /// Without a rate the quaternion rows are the identity's, and the product skips them: the
    /// full product's bits all the same (moving, accelerating, and at rest).
    #[test]
    fn a_step_without_rate_gives_the_full_products_bits() {
        let m = Cov::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.01 - 0.04);
        let q = m * m.transpose() + Cov::identity() * 1e-3;
        let moving = state(quat_normalize(&Vector4::new(0.9, 0.1, -0.2, 0.3)));
        let mut at_rest = moving;
        at_rest.fixed_rows_mut::<3>(3).fill(0.0);
        let (zero, u) = (Vector3::zeros(), Vector3::new(0.3, 0.1, -0.05));
        for (x, acc) in [(moving, u), (moving, zero), (at_rest, zero)] {
            for full in [true, false] {
                let f = transition(&x, &zero, &acc, 0.005, full);
                assert!(is_identity(&f.fixed_view::<4, 4>(6, 6)) && motion_pattern(&f));
                let (got, want) = (f_q_ft(&f, &q), f * q * f.transpose());
                assert_eq!(got, got.transpose());
                for a in 0..10 {
                    for b in a..10 {
                        let (g, w) = (got[(a, b)], want[(a, b)]);
                        if block_of(a) != block_of(b) {
                            assert_eq!(g.to_bits(), w.to_bits(), "({a}, {b})");
                        } else {
                            // the diagonal blocks are averaged with their mirror
                            let m = 0.5 * (w + want[(b, a)]);
                            assert!((g - m).abs() <= 1e-15 * m.abs(), "({a}, {b})");
                        }
                    }
                }
            }
        }
        let turning = transition(&moving, &Vector3::new(0.0, 0.0, 0.4), &u, 0.005, true);
        assert!(!is_identity(&turning.fixed_view::<4, 4>(6, 6)));
    }

    /// (5.52)'s noise as (5.34) and (5.62) write its factors, every pair summed over all ten rows.
    fn dense_noise(x: &State, dt: f64, var_u: &Vector3<f64>, var_w: &Vector3<f64>) -> [Mat10x3; 2] {
        let su = Matrix3::from_diagonal(&var_u.map(f64::sqrt));
        let sw = Matrix3::from_diagonal(&var_w.map(f64::sqrt));
        [
            b_matrix(dt) * rot_matrix(&quat(x)) * su,
            a_matrix(x, dt) * sw,
        ]
    }

    #[test]
    fn the_input_noise_is_the_dense_sum_of_5_52_to_the_bit() {
        // the block sums must give the old per-pair sums' bits, and the dense product within
        // rounding; states and variances varied so that both inputs weigh in the velocity block
        let c = |i: usize, k: f64| (i as f64 * k).sin();
        for i in 0..64 {
            let mut x = state(quat_normalize(&Vector4::new(
                1.0,
                c(i, 0.7),
                c(i, 1.3),
                c(i, 2.1),
            )));
            x.fixed_rows_mut::<3>(3).copy_from(&Vector3::new(
                c(i, 0.9),
                c(i, 1.7),
                0.1 * c(i, 0.3),
            ));
            let dt = 0.005;
            let var_u = Vector3::new(0.02, 0.03, 0.05) * (1.0 + c(i, 0.5).abs());
            let var_w = Vector3::new(0.3, 0.5, 0.8) * (1.0 + c(i, 1.1).abs());
            let q0 = Cov::from_fn(|a, b| 1e-3 * (1.0 + (a * b) as f64) / (1.0 + (a + b) as f64));
            let (w, u) = (
                Vector3::new(0.01, -0.02, c(i, 0.2)),
                Vector3::new(0.2, 0.05, -0.1),
            );
            let f = transition(&x, &w, &u, dt, true);
            let [gu, gw] = dense_noise(&x, dt, &var_u, &var_w);
            let mut want = f_q_ft(&f, &q0);
            for a in 0..10 {
                for b in a..10 {
                    let mut g = 0.0;
                    for k in 0..3 {
                        g += gu[(a, k)] * gu[(b, k)] + gw[(a, k)] * gw[(b, k)];
                    }
                    want[(a, b)] += g;
                    want[(b, a)] = want[(a, b)];
                }
            }
            let got = propagate_cov_with(&q0, &f, &x, dt, &var_u, &var_w);
            let bits = |m: &Cov| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "case {i}");
            let dense = f * q0 * f.transpose() + gu * gu.transpose() + gw * gw.transpose();
            assert!(
                (got - dense).abs().max() < 1e-15 * dense.abs().max(),
                "case {i}"
            );
        }
    }

    #[test]
    fn covariance_stays_symmetric_and_grows_with_input_noise() {
        let q = quat_from_euler(0.0, 0.0, 0.3);
        let x = state(q);
        let mut c = Cov::identity() * 1e-4;
        for _ in 0..200 {
            let (w, u) = (Vector3::new(0.0, 0.0, 0.2), Vector3::new(0.1, 0.0, 0.0));
            let f = transition(&x, &w, &u, 0.005, true);
            c = propagate_cov_with(
                &c,
                &f,
                &x,
                0.005,
                &Vector3::repeat(0.01),
                &Vector3::repeat(1e-4),
            );
        }
        assert_eq!(c, c.transpose());
        assert!(c[(3, 3)] > 1e-4 && c[(0, 0)] > 1e-4);
        assert!(c.cholesky().is_some());
    }
}
