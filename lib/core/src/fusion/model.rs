//! The observation models of an update, with analytic Jacobians: UWB azimuth, elevation and
//! TDoA (2.1)–(2.3) at the tag, a MILPS cycle's field (3.3)–(3.5) in the body frame (7.1) (at
//! the flip, or as the extraction's weighted sum over its slot), the orientation-free distance
//! and elevation (3.7)–(3.9), the baseline direction (4.48)–(4.50), the height and the body
//! velocity of the non-holonomic constraint.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector4};

use super::events::{CoilGeom, Geometry};
use crate::kalman::Model;
use crate::motion::d_rot_times;
use crate::rotation::{baseline_direction, rot_matrix, wrap_pi};

/// One scalar observation row of an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Row {
    /// azimuth of tag (lever) at sensor
    Azimuth(usize, usize),
    /// elevation of tag at sensor
    Elevation(usize, usize),
    /// TDoA of tag: (tag, sensor, reference)
    Tdoa(usize, usize, usize),
    /// a body-frame component of coil c's field at the IMU: (coil, axis)
    Field(usize, usize),
    /// distance to coil c (3.9)
    CoilDistance(usize),
    /// |elevation| of the IMU seen from coil c (3.8)
    CoilElevation(usize),
    /// a component of the baseline direction (4.48)–(4.50)
    Direction(usize),
    /// the height z
    Height,
    /// a component of the velocity in the body frame, (R(q)ᵀ·v)_axis
    BodyVel(usize),
}

/// The observation model of an update: rows evaluated on the 10-state vector.
pub struct Obs<'a> {
    /// rows
    pub rows: Vec<Row>,
    /// geometry
    pub geo: &'a Geometry,
    /// how far the state's time is past the observation's, s: the update runs at the first IMU
    /// sample at or after the event, and the position the observation saw is p − v·lag
    pub lag: f64,
    /// the MILPS slot's (τ, weight): a `Field` row is then Σ w · c(p + v τ) with p the position
    /// at the flip, instead of c(p) ([`ObsConfig::milps_slot_model`])
    pub slot: Option<&'a [(f64, f64)]>,
}

/// The orientation quaternion of the state vector (states 6–9).
pub(super) fn quat_of(x: &DVector<f64>) -> Vector4<f64> {
    Vector4::new(x[6], x[7], x[8], x[9])
}

/// The platform's position at the observation's time, p − v·lag.
pub(super) fn pos_at(x: &DVector<f64>, lag: f64) -> Vector3<f64> {
    Vector3::new(x[0] - x[3] * lag, x[1] - x[4] * lag, x[2] - x[5] * lag)
}

pub(super) fn tag_pos(
    x: &DVector<f64>,
    lever: &Vector3<f64>,
    lag: f64,
) -> (Vector3<f64>, Vector4<f64>) {
    let q = quat_of(x);
    (pos_at(x, lag) + rot_matrix(&q) * lever, q)
}

/// ∂(R(q)ᵀ·b)/∂q for a fixed vector b (3 × 4): Rᵀ(q) = R(q*) with q* = (q0, −q1, −q2, −q3), so the
/// derivative is ∂(R(p)·b)/∂p at p = q*, times diag(1, −1, −1, −1).
fn d_rot_t_times(q: &Vector4<f64>, b: &Vector3<f64>) -> nalgebra::Matrix3x4<f64> {
    let qc = Vector4::new(q[0], -q[1], -q[2], -q[3]);
    let mut dq = d_rot_times(&qc, b);
    for col in 1..4 {
        for r in 0..3 {
            dq[(r, col)] = -dq[(r, col)];
        }
    }
    dq
}

/// The dipole field (3.3)–(3.5) of a coil at `p` and the terms its Jacobian reuses.
struct Dipole {
    /// offset from the coil
    d: Vector3<f64>,
    /// |d|², |d|⁵
    r2: f64,
    r5: f64,
    /// 3 d_z d − r² e_z
    num: Vector3<f64>,
    /// the field
    b: Vector3<f64>,
}

impl Dipole {
    fn at(p: &Vector3<f64>, c: &CoilGeom) -> Self {
        let d = p - c.pos;
        let r2 = d.norm_squared();
        let r = r2.sqrt();
        let r5 = r2 * r2 * r;
        let num = d * (3.0 * d[2]) - Vector3::z() * r2;
        let b = num * (c.kappa / r5);
        Dipole { d, r2, r5, num, b }
    }
}

/// The dipole field (3.3)–(3.5) of a coil at `p` and its Jacobian ∂b/∂p:
/// `b = κ (3 d_z d − r² e_z) / r⁵`.
pub fn coil_field_jac(p: &Vector3<f64>, c: &CoilGeom) -> (Vector3<f64>, Matrix3<f64>) {
    let Dipole { d, r2, r5, num, b } = Dipole::at(p, c);
    let ez = Vector3::z();
    // ∂num/∂d = 3 d_z I + 3 d e_zᵀ − 2 e_z dᵀ; ∂(1/r⁵)/∂d = −5 dᵀ / r⁷
    let dnum =
        Matrix3::identity() * (3.0 * d[2]) + d * ez.transpose() * 3.0 - ez * d.transpose() * 2.0;
    let j = (dnum / r5 - num * d.transpose() * (5.0 / (r5 * r2))) * c.kappa;
    (b, j)
}

/// The field a cycle's extraction reports for a platform at `p` at the flip moving at `v`:
/// b = Σ_j w_j c(p + v τ_j) over the slot's (τ_j, w_j), with ∂b/∂p = Σ w_j J_j and
/// ∂b/∂v = Σ w_j τ_j J_j (J the dipole's Jacobian (3.3)–(3.5) at each sample's position).
pub fn slot_field_jac(
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    c: &CoilGeom,
    slot: &[(f64, f64)],
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (mut b, mut jp, mut jv) = (Vector3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    for &(tau, w) in slot {
        let (bj, jj) = coil_field_jac(&(p + v * tau), c);
        b += bj * w;
        jp += jj * w;
        jv += jj * (w * tau);
    }
    (b, jp, jv)
}

/// The field of [`slot_field_jac`] alone (the same sum, without the Jacobians).
pub fn slot_field(
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    c: &CoilGeom,
    slot: &[(f64, f64)],
) -> Vector3<f64> {
    let mut b = Vector3::zeros();
    for &(tau, w) in slot {
        b += Dipole::at(&(p + v * tau), c).b * w;
    }
    b
}

impl Obs<'_> {
    /// A `Field` row's coil field at the IMU in the room frame (the first of [`Obs::field`]).
    fn field_value(&self, x: &DVector<f64>, c: usize) -> Vector3<f64> {
        let p = pos_at(x, self.lag);
        let coil = &self.geo.coils[c];
        match self.slot {
            Some(slot) => slot_field(&p, &Vector3::new(x[3], x[4], x[5]), coil, slot),
            None => Dipole::at(&p, coil).b,
        }
    }

    /// A `Field` row's coil field at the IMU in the room frame and its derivatives by the
    /// state's position and velocity (the lag included), with the slot model or at the flip.
    fn field(&self, x: &DVector<f64>, c: usize) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let p = pos_at(x, self.lag);
        let coil = &self.geo.coils[c];
        let (b, jp, jv) = match self.slot {
            Some(slot) => slot_field_jac(&p, &Vector3::new(x[3], x[4], x[5]), coil, slot),
            None => {
                let (b, j) = coil_field_jac(&p, coil);
                (b, j, Matrix3::zeros())
            }
        };
        // the position at the flip is x_pos − v·lag
        (b, jp, jv - jp * self.lag)
    }
}

impl Model for Obs<'_> {
    fn value(&self, x: &DVector<f64>) -> DVector<f64> {
        let g = self.geo;
        // the three rows of a cycle share one field (a slot's sum is worth computing once)
        let mut field: Option<(usize, Vector3<f64>)> = None;
        DVector::from_iterator(
            self.rows.len(),
            self.rows.iter().map(|row| match *row {
                Row::Azimuth(t, s) => {
                    let (p, _) = tag_pos(x, &g.levers[t], self.lag);
                    crate::obs::aoa_azimuth(&p, &g.sensors[s].pos, g.sensors[s].yaw)
                }
                Row::Elevation(t, s) => {
                    let (p, _) = tag_pos(x, &g.levers[t], self.lag);
                    crate::obs::aoa_elevation(&p, &g.sensors[s].pos, g.sensors[s].pitch)
                }
                Row::Tdoa(t, s, r) => {
                    let (p, _) = tag_pos(x, &g.levers[t], self.lag);
                    (p - g.sensors[s].pos).norm() - (p - g.sensors[r].pos).norm()
                }
                Row::Field(c, axis) => {
                    let b = match field {
                        Some((fc, b)) if fc == c => b,
                        _ => {
                            let b = self.field_value(x, c);
                            field = Some((c, b));
                            b
                        }
                    };
                    let q = quat_of(x);
                    (rot_matrix(&q).transpose() * b)[axis]
                }
                Row::CoilDistance(c) => (pos_at(x, self.lag) - g.coils[c].pos).norm(),
                Row::CoilElevation(c) => {
                    let d = pos_at(x, self.lag) - g.coils[c].pos;
                    (d[2].abs() / d.norm()).asin()
                }
                Row::Direction(axis) => baseline_direction(&quat_of(x))[axis],
                Row::Height => x[2] - x[5] * self.lag,
                Row::BodyVel(axis) => {
                    let q = quat_of(x);
                    (rot_matrix(&q).transpose() * Vector3::new(x[3], x[4], x[5]))[axis]
                }
            }),
        )
    }

    fn jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let g = self.geo;
        // as wide as the state (a bias state after the ten has no observation column)
        let mut h = DMatrix::<f64>::zeros(self.rows.len(), x.len());
        type Field = (Vector3<f64>, Matrix3<f64>, Matrix3<f64>);
        let mut field: Option<(usize, Field)> = None;
        for (i, row) in self.rows.iter().enumerate() {
            // gradient with respect to a point p_tag = p + R(q)·lever: ∂/∂p = gr, ∂/∂q = grᵀ·∂(R lever)/∂q
            // a gradient gr with respect to the position at the observation's time, p − v·lag
            let lag = self.lag;
            let put_pos = |gr: &Vector3<f64>, h: &mut DMatrix<f64>| {
                for k in 0..3 {
                    h[(i, k)] = gr[k];
                    h[(i, 3 + k)] = -lag * gr[k];
                }
            };
            let put_point = |gr: Vector3<f64>, lever: &Vector3<f64>, h: &mut DMatrix<f64>| {
                let q = quat_of(x);
                put_pos(&gr, h);
                let dq = gr.transpose() * d_rot_times(&q, lever);
                for k in 0..4 {
                    h[(i, 6 + k)] = dq[k];
                }
            };
            match *row {
                Row::Azimuth(t, s) => {
                    let (p, _) = tag_pos(x, &g.levers[t], self.lag);
                    let gr = crate::obs::gradient(&crate::obs::Kind::Azimuth(s), &p, &g.sensors);
                    put_point(gr, &g.levers[t], &mut h);
                }
                Row::Elevation(t, s) => {
                    let (p, _) = tag_pos(x, &g.levers[t], self.lag);
                    let gr = crate::obs::gradient(&crate::obs::Kind::Elevation(s), &p, &g.sensors);
                    put_point(gr, &g.levers[t], &mut h);
                }
                Row::Tdoa(t, s, r) => {
                    let (p, _) = tag_pos(x, &g.levers[t], self.lag);
                    let gr = crate::obs::gradient(&crate::obs::Kind::Tdoa(s, r), &p, &g.sensors);
                    put_point(gr, &g.levers[t], &mut h);
                }
                Row::Field(c, axis) => {
                    let (b, jp, jv) = match field {
                        Some((fc, f)) if fc == c => f,
                        _ => {
                            let f = self.field(x, c);
                            field = Some((c, f));
                            f
                        }
                    };
                    let q = quat_of(x);
                    let rt = rot_matrix(&q).transpose();
                    let (dp, dv) = (rt * jp, rt * jv);
                    let dq = d_rot_t_times(&q, &b);
                    for k in 0..3 {
                        h[(i, k)] = dp[(axis, k)];
                        h[(i, 3 + k)] = dv[(axis, k)];
                    }
                    for k in 0..4 {
                        h[(i, 6 + k)] = dq[(axis, k)];
                    }
                }
                Row::CoilDistance(c) => {
                    let d = pos_at(x, lag) - g.coils[c].pos;
                    put_pos(&(d / d.norm()), &mut h);
                }
                Row::CoilElevation(c) => {
                    // φ = asin(|dz|/r): ∂φ/∂d = (sgn(dz) e_z r² − |dz| d) / (r² ρ), ρ = horizontal distance
                    let d = pos_at(x, lag) - g.coils[c].pos;
                    let r2 = d.norm_squared();
                    let rho = (d[0] * d[0] + d[1] * d[1]).sqrt();
                    let sz = d[2].signum();
                    let gr = (Vector3::z() * (sz * r2) - d * d[2].abs()) / (r2 * rho);
                    put_pos(&gr, &mut h);
                }
                Row::Direction(axis) => {
                    let q = quat_of(x);
                    let dq = d_rot_times(&q, &Vector3::x());
                    for k in 0..4 {
                        h[(i, 6 + k)] = dq[(axis, k)];
                    }
                }
                Row::Height => put_pos(&Vector3::z(), &mut h),
                Row::BodyVel(axis) => {
                    let q = quat_of(x);
                    let v = Vector3::new(x[3], x[4], x[5]);
                    let rt = rot_matrix(&q).transpose();
                    let dq = d_rot_t_times(&q, &v);
                    for k in 0..3 {
                        h[(i, 3 + k)] = rt[(axis, k)];
                    }
                    for k in 0..4 {
                        h[(i, 6 + k)] = dq[(axis, k)];
                    }
                }
            }
        }
        h
    }

    fn residual(&self, l: &DVector<f64>, x: &DVector<f64>) -> DVector<f64> {
        let mut v = l - self.value(x);
        for (i, row) in self.rows.iter().enumerate() {
            if matches!(row, Row::Azimuth(..)) {
                v[i] = wrap_pi(v[i]);
            }
        }
        v
    }
}
