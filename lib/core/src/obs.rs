//! UWB observation models (seed ch. 2, SPEC §2): AoA azimuth and elevation, TDoA, range.

use crate::rotation::wrap_pi;
use nalgebra::Vector3;

/// Eq. (2.1): AoA azimuth of point `p` seen from a station at `s` whose boresight has yaw `yaw`:
/// `γ = atan2(y − y_i, x − x_i) − yaw_i`, wrapped to (−π, π].
pub fn aoa_azimuth(p: &Vector3<f64>, s: &Vector3<f64>, yaw: f64) -> f64 {
    wrap_pi((p[1] - s[1]).atan2(p[0] - s[0]) - yaw)
}

/// Eq. (2.2): AoA elevation `φ = atan((z − z_i) / sqrt((x − x_i)² + (y − y_i)²)) − pitch_i`.
/// A sensor looking 45° down has pitch −45° (testfield/uwb_sensors.csv).
pub fn aoa_elevation(p: &Vector3<f64>, s: &Vector3<f64>, pitch: f64) -> f64 {
    let dh = ((p[0] - s[0]).powi(2) + (p[1] - s[1]).powi(2)).sqrt();
    (p[2] - s[2]).atan2(dh) - pitch
}

/// Eq. (2.4): range `d_i = |p − s_i|`.
pub fn range(p: &Vector3<f64>, s: &Vector3<f64>) -> f64 {
    (p - s).norm()
}

/// Eq. (2.3): TDoA as a range difference `Δd_ij = |p − s_i| − |p − s_j|`.
pub fn tdoa(p: &Vector3<f64>, si: &Vector3<f64>, sj: &Vector3<f64>) -> f64 {
    range(p, si) - range(p, sj)
}

/// A UWB sensor's geometry: position, yaw and pitch of its boresight (testfield/uwb_sensors.csv).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// position, local frame, m
    pub pos: Vector3<f64>,
    /// boresight yaw, rad
    pub yaw: f64,
    /// boresight pitch, rad (a sensor looking down: negative)
    pub pitch: f64,
}

impl From<&crate::testfield::UwbSensor> for Sensor {
    fn from(s: &crate::testfield::UwbSensor) -> Self {
        Self {
            pos: s.pos(),
            yaw: s.yaw(),
            pitch: s.pitch(),
        }
    }
}

/// What a UWB reading observes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// AoA azimuth (2.1) at sensor `s`, rad
    Azimuth(usize),
    /// AoA elevation (2.2) at sensor `s`, rad
    Elevation(usize),
    /// TDoA (2.3) as a range difference |p − s| − |p − s_ref|, m: (sensor, reference)
    Tdoa(usize, usize),
}

/// The value (2.1)–(2.3) of a UWB observation of a tag at `p`.
pub fn value(kind: &Kind, p: &Vector3<f64>, sensors: &[Sensor]) -> f64 {
    match *kind {
        Kind::Azimuth(s) => aoa_azimuth(p, &sensors[s].pos, sensors[s].yaw),
        Kind::Elevation(s) => aoa_elevation(p, &sensors[s].pos, sensors[s].pitch),
        Kind::Tdoa(s, r) => range(p, &sensors[s].pos) - range(p, &sensors[r].pos),
    }
}

/// The gradient of [`value`] with respect to the tag position `p` (a row of H).
pub fn gradient(kind: &Kind, p: &Vector3<f64>, sensors: &[Sensor]) -> Vector3<f64> {
    match *kind {
        Kind::Azimuth(s) => {
            let d = p - sensors[s].pos;
            let rho2 = d[0] * d[0] + d[1] * d[1];
            Vector3::new(-d[1] / rho2, d[0] / rho2, 0.0)
        }
        Kind::Elevation(s) => {
            let d = p - sensors[s].pos;
            let rho2 = d[0] * d[0] + d[1] * d[1];
            let rho = rho2.sqrt();
            let n2 = rho2 + d[2] * d[2];
            Vector3::new(
                -d[2] * d[0] / (rho * n2),
                -d[2] * d[1] / (rho * n2),
                rho / n2,
            )
        }
        Kind::Tdoa(s, r) => {
            let a = p - sensors[s].pos;
            let b = p - sensors[r].pos;
            a / a.norm() - b / b.norm()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn aoa_of_a_point_on_the_boresight_is_zero() {
        let s = Vector3::new(8.72, 1.97, 3.0);
        let yaw = 0.7_f64.to_radians();
        // a point 2 m ahead along the boresight, 2 m below: 45° down
        let p = s + Vector3::new(2.0 * yaw.cos(), 2.0 * yaw.sin(), -2.0);
        assert!(aoa_azimuth(&p, &s, yaw).abs() < 1e-12);
        assert!(aoa_elevation(&p, &s, -FRAC_PI_4).abs() < 1e-12);
    }

    #[test]
    fn tdoa_is_antisymmetric_and_matches_ranges() {
        let p = Vector3::new(10.0, 2.0, 0.1);
        let a = Vector3::new(8.72, 1.97, 3.0);
        let b = Vector3::new(21.51, 1.97, 3.03);
        assert!((tdoa(&p, &a, &b) + tdoa(&p, &b, &a)).abs() < 1e-15);
        assert!((tdoa(&p, &a, &b) - (range(&p, &a) - range(&p, &b))).abs() < 1e-15);
    }
}
