//! Typed frames (after sguaba): a vector knows whether it is in the local (building) frame, the body
//! (IMU) frame or a sensor frame, so that mixing them is a compile error, not a silent bug.

use crate::rotation::{rot_matrix, Quat};
use nalgebra::Vector3;
use std::marker::PhantomData;
use std::ops::{Add, Neg, Sub};

/// The local building frame: origin and x-axis along the corridor p1 → p3, z up (SPEC §1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Local;
/// The body frame: the IMU's axes, x along the vehicle's long axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body;

/// A 3-vector expressed in frame `F`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vec3<F> {
    /// the components in frame `F`
    pub v: Vector3<f64>,
    _frame: PhantomData<F>,
}

impl<F> Vec3<F> {
    /// A vector from its components in frame `F`.
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self::from(Vector3::new(x, y, z))
    }
    /// Euclidean length.
    pub fn norm(&self) -> f64 {
        self.v.norm()
    }
    /// Scale by a factor.
    pub fn scale(&self, s: f64) -> Self {
        Self::from(self.v * s)
    }
}

impl<F> From<Vector3<f64>> for Vec3<F> {
    fn from(v: Vector3<f64>) -> Self {
        Self {
            v,
            _frame: PhantomData,
        }
    }
}

impl<F> Add for Vec3<F> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::from(self.v + o.v)
    }
}
impl<F> Sub for Vec3<F> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::from(self.v - o.v)
    }
}
impl<F> Neg for Vec3<F> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::from(-self.v)
    }
}

/// Orientation of the body frame in the local frame (the state's quaternion).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude(pub Quat);

impl Attitude {
    /// Body → local, eq. (7.1): `b_local = R(q) · b_body`.
    pub fn to_local(&self, b: &Vec3<Body>) -> Vec3<Local> {
        Vec3::from(rot_matrix(&self.0) * b.v)
    }
    /// Local → body: `b_body = R(q)ᵀ · b_local` (used for gravity in (5.18) and the magnetometer).
    pub fn to_body(&self, l: &Vec3<Local>) -> Vec3<Body> {
        Vec3::from(rot_matrix(&self.0).transpose() * l.v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quat_from_euler;

    #[test]
    fn body_local_round_trip() {
        let att = Attitude(quat_from_euler(0.1, -0.4, 2.2));
        let b: Vec3<Body> = Vec3::new(0.3, -1.2, 4.0);
        let back = att.to_body(&att.to_local(&b));
        assert!((back.v - b.v).norm() < 1e-14);
        // a yaw of +90° maps body x onto local y
        let att = Attitude(quat_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        let l = att.to_local(&Vec3::new(1.0, 0.0, 0.0));
        assert!((l.v - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
    }
}
