//! Rotations: quaternions, rotation matrices and Euler angles (seed ch. 4, SPEC §1).
//!
//! A quaternion is `[q0, q1, q2, q3]`, q0 scalar. The orientation quaternion rotates the body x-axis
//! onto the vehicle's direction vector r; `rot_matrix(q)` maps body vectors into the local frame.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

/// Quaternion `[q0, q1, q2, q3]`, q0 the scalar part.
pub type Quat = Vector4<f64>;

/// The identity rotation.
pub fn quat_identity() -> Quat {
    Vector4::new(1.0, 0.0, 0.0, 0.0)
}

/// Eq. (4.12): Hamilton product `a ∘ b`.
pub fn quat_mul(a: &Quat, b: &Quat) -> Quat {
    Vector4::new(
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )
}

/// Conjugate (inverse for unit quaternions).
pub fn quat_conj(q: &Quat) -> Quat {
    Vector4::new(q[0], -q[1], -q[2], -q[3])
}

/// Normalise to unit length; renormalising after each propagation step is not in the seed but
/// needed in practice (SPEC §1).
pub fn quat_normalize(q: &Quat) -> Quat {
    q / q.norm()
}

/// Eq. (4.18): rotation matrix of a (not necessarily unit) quaternion, divided by |q|².
pub fn rot_matrix(q: &Quat) -> Matrix3<f64> {
    let (q0, q1, q2, q3) = (q[0], q[1], q[2], q[3]);
    let n = q.norm_squared();
    Matrix3::new(
        q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3,
        2.0 * (q1 * q2 - q0 * q3),
        2.0 * (q1 * q3 + q0 * q2),
        2.0 * (q2 * q1 + q0 * q3),
        q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
        2.0 * (q2 * q3 - q0 * q1),
        2.0 * (q3 * q1 - q0 * q2),
        2.0 * (q3 * q2 + q0 * q1),
        q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
    ) / n
}

/// Elementary rotation about x (point rotated about the fixed axis).
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Elementary rotation about y.
pub fn rot_y(b: f64) -> Matrix3<f64> {
    let (s, c) = b.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Elementary rotation about z.
pub fn rot_z(g: f64) -> Matrix3<f64> {
    let (s, c) = g.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Eq. (4.9): `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn rot_from_euler(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    rot_z(yaw) * rot_y(pitch) * rot_x(roll)
}

/// Eq. (4.19): quaternion of the Euler angles of (4.9).
pub fn quat_from_euler(roll: f64, pitch: f64, yaw: f64) -> Quat {
    let (sa, ca) = (roll / 2.0).sin_cos();
    let (sb, cb) = (pitch / 2.0).sin_cos();
    let (sg, cg) = (yaw / 2.0).sin_cos();
    Vector4::new(
        ca * cb * cg + sa * sb * sg,
        sa * cb * cg - ca * sb * sg,
        ca * sb * cg + sa * cb * sg,
        ca * cb * sg - sa * sb * cg,
    )
}

/// Error of an Euler-angle extraction.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EulerError {
    /// |pitch| = π/2: roll and yaw are not separable (gimbal lock, seed 4.1).
    #[error(
        "gimbal lock: |pitch| is within {margin:e} rad of pi/2, roll and yaw are not separable"
    )]
    GimbalLock {
        /// how close |sin(pitch)| came to 1
        margin: f64,
    },
}

/// Euler angles `(roll, pitch, yaw)` of a rotation matrix of the form (4.9).
/// Fails at gimbal lock (|pitch| = π/2).
pub fn euler_from_rot(r: &Matrix3<f64>) -> Result<(f64, f64, f64), EulerError> {
    let sp = -r[(2, 0)];
    let margin = 1.0 - sp.abs();
    if margin < 1e-12 {
        return Err(EulerError::GimbalLock { margin });
    }
    let pitch = sp.clamp(-1.0, 1.0).asin();
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    Ok((roll, pitch, yaw))
}

/// Euler angles `(roll, pitch, yaw)` of a quaternion.
pub fn euler_from_quat(q: &Quat) -> Result<(f64, f64, f64), EulerError> {
    euler_from_rot(&rot_matrix(q))
}

/// Yaw (heading) of a quaternion: the azimuth of the body x-axis in the local frame, from
/// (4.48)–(4.49). Defined even at gimbal lock of the other angles as long as r is not vertical.
pub fn yaw_of(q: &Quat) -> f64 {
    let r = baseline_direction(q);
    r[1].atan2(r[0])
}

/// Eq. (4.28): small-rotation quaternion `Δq ≈ (1, Δα/2, Δβ/2, Δγ/2)` for body-axis angle increments;
/// valid for |angle| < 0.1 rad. Not normalised (as in the seed).
pub fn small_rotation_quat(d: &Vector3<f64>) -> Quat {
    Vector4::new(1.0, d[0] / 2.0, d[1] / 2.0, d[2] / 2.0)
}

/// Exact rotation quaternion for a rotation vector (axis · angle), as a reference for (4.28).
pub fn quat_from_rotvec(d: &Vector3<f64>) -> Quat {
    let a = d.norm();
    if a < 1e-300 {
        return quat_identity();
    }
    let (s, c) = (a / 2.0).sin_cos();
    let u = d / a;
    Vector4::new(c, s * u[0], s * u[1], s * u[2])
}

/// Eq. (4.29)/(5.32): the matrix `M_Δq` with `q ∘ Δq = M_Δq · q` for the small rotation
/// `Δq = (1, w·Δt/2)` of body rates `w` over `Δt`.
pub fn m_delta_q(w: &Vector3<f64>, dt: f64) -> Matrix4<f64> {
    let h = dt / 2.0;
    let (x, y, z) = (w[0] * h, w[1] * h, w[2] * h);
    Matrix4::new(
        1.0, -x, -y, -z, //
        x, 1.0, z, -y, //
        y, -z, 1.0, x, //
        z, y, -x, 1.0,
    )
}

/// Eq. (4.48)–(4.50): the direction r of the body x-axis in the local frame (first column of R(q)).
pub fn baseline_direction(q: &Quat) -> Vector3<f64> {
    let (q0, q1, q2, q3) = (q[0], q[1], q[2], q[3]);
    let n = q.norm_squared();
    Vector3::new(
        (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) / n,
        2.0 * (q0 * q3 + q1 * q2) / n,
        2.0 * (q1 * q3 - q0 * q2) / n,
    )
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn angles() -> Vec<(f64, f64, f64)> {
        let mut v = Vec::new();
        for &a in &[-2.9, -1.0, -0.1, 0.0, 0.3, 1.2, 3.0] {
            for &b in &[-1.4, -0.5, 0.0, 0.2, 1.1] {
                for &g in &[-3.1, -1.7, 0.0, 0.4, 2.5] {
                    v.push((a, b, g));
                }
            }
        }
        v
    }

    #[test]
    fn euler_quat_matrix_round_trip() {
        for (a, b, g) in angles() {
            let q = quat_from_euler(a, b, g);
            assert!((q.norm() - 1.0).abs() < 1e-14);
            let r1 = rot_matrix(&q);
            let r2 = rot_from_euler(a, b, g);
            assert!((r1 - r2).abs().max() < 1e-14, "{a} {b} {g}");
            let (a2, b2, g2) = euler_from_quat(&q).unwrap();
            assert!(
                wrap_pi(a2 - a).abs() < 1e-12
                    && (b2 - b).abs() < 1e-12
                    && wrap_pi(g2 - g).abs() < 1e-12
            );
        }
    }

    #[test]
    fn matches_nalgebra_as_independent_oracle() {
        for (a, b, g) in angles() {
            let q = quat_from_euler(a, b, g);
            let n = UnitQuaternion::from_euler_angles(a, b, g);
            let nq = n.quaternion();
            // same rotation (q and -q are the same rotation)
            let same = (q[0] - nq.w).abs()
                + (q[1] - nq.i).abs()
                + (q[2] - nq.j).abs()
                + (q[3] - nq.k).abs();
            let opp = (q[0] + nq.w).abs()
                + (q[1] + nq.i).abs()
                + (q[2] + nq.j).abs()
                + (q[3] + nq.k).abs();
            assert!(same.min(opp) < 1e-12);
            let m = n.to_rotation_matrix();
            assert!((rot_matrix(&q) - m.matrix()).abs().max() < 1e-13);
        }
        // Hamilton product against nalgebra
        let a = quat_from_euler(0.3, -0.2, 1.0);
        let b = quat_from_euler(-1.1, 0.4, 2.0);
        let ab = quat_mul(&a, &b);
        let na = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let nb = UnitQuaternion::from_euler_angles(-1.1, 0.4, 2.0);
        let nab = (na * nb).to_rotation_matrix();
        assert!((rot_matrix(&ab) - nab.matrix()).abs().max() < 1e-13);
    }

    #[test]
    fn gimbal_lock_is_reported() {
        let r = rot_from_euler(0.3, std::f64::consts::FRAC_PI_2, 0.2);
        assert!(matches!(
            euler_from_rot(&r),
            Err(EulerError::GimbalLock { .. })
        ));
    }

    #[test]
    fn body_rotation_composes_on_the_right_and_m_delta_q_matches() {
        // (4.24): rotating about carried axes composes on the right; (4.29): q∘Δq = M_Δq q.
        let q = quat_from_euler(0.2, -0.3, 1.3);
        let w = Vector3::new(0.4, -0.7, 1.1);
        let dt = 0.005;
        let dq = small_rotation_quat(&(w * dt));
        let lhs = quat_mul(&q, &dq);
        let rhs = m_delta_q(&w, dt) * q;
        assert!((lhs - rhs).abs().max() < 1e-15);
        // the body-frame rotation: R(q∘Δq) = R(q) R(Δq)
        let exact = quat_from_rotvec(&(w * dt));
        let r_lhs = rot_matrix(&quat_mul(&q, &exact));
        let r_rhs = rot_matrix(&q) * rot_matrix(&exact);
        assert!((r_lhs - r_rhs).abs().max() < 1e-14);
        // (4.28) is a first-order approximation: error O(angle²)
        let approx = rot_matrix(&dq);
        let err = (approx - rot_matrix(&exact)).abs().max();
        assert!(err < (w * dt).norm_squared(), "err {err}");
    }

    #[test]
    fn rotation_about_each_axis_integrates_to_the_right_quaternion() {
        for axis in 0..3 {
            let mut w = Vector3::zeros();
            w[axis] = 0.5; // rad/s
            let dt = 0.005;
            let mut q = quat_identity();
            for _ in 0..400 {
                q = quat_normalize(&(m_delta_q(&w, dt) * q));
            }
            let expect = quat_from_rotvec(&(w * 2.0));
            assert!(
                (rot_matrix(&q) - rot_matrix(&expect)).abs().max() < 1e-5,
                "axis {axis}"
            );
        }
    }

    #[test]
    fn baseline_direction_is_first_column_and_yaw() {
        for (a, b, g) in angles() {
            let q = quat_from_euler(a, b, g);
            let r = baseline_direction(&q);
            let col = rot_matrix(&q).column(0).into_owned();
            assert!((r - col).norm() < 1e-14);
            if b.abs() < 1.5 {
                assert!(wrap_pi(yaw_of(&q) - g).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn wrap_pi_range() {
        for k in -20..20 {
            let a = 0.37 * k as f64;
            let w = wrap_pi(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs()
                    < 1e-12
            );
        }
        assert_eq!(wrap_pi(-std::f64::consts::PI), std::f64::consts::PI);
    }
}
