//! The MILPS coil field (seed 3.2.1, SPEC §2): a horizontal coil is a vertical magnetic dipole.
//!
//! Units: κ in mGs·m³ (so that fields come out in mGs); 1 T = 10⁴ Gs = 10⁷ mGs.

use nalgebra::Vector3;

/// Eq. (3.2): vacuum permeability μ0 = 4π·10⁻⁷ N/A².
pub const MU0: f64 = 4.0e-7 * std::f64::consts::PI;
/// Milligauss per tesla.
pub const MGS_PER_T: f64 = 1.0e7;

/// Eq. (3.6): coil constant κ = μ0·N·I·A/(4π), returned in mGs·m³.
pub fn kappa_mgs_m3(turns: f64, current_a: f64, area_m2: f64) -> f64 {
    MU0 * turns * current_a * area_m2 / (4.0 * std::f64::consts::PI) * MGS_PER_T
}

/// Eqs. (3.3)–(3.5): field of a coil at `s` (positive polarity, constant `kappa`) at point `p`, local
/// frame: `b_x = 3κ dx dz/r⁵`, `b_y = 3κ dy dz/r⁵`, `b_z = κ (2dz² − dx² − dy²)/r⁵`.
pub fn coil_field(p: &Vector3<f64>, s: &Vector3<f64>, kappa: f64) -> Vector3<f64> {
    let d = p - s;
    let r2 = d.norm_squared();
    let r5 = r2 * r2 * r2.sqrt();
    Vector3::new(
        3.0 * kappa * d[0] * d[2] / r5,
        3.0 * kappa * d[1] * d[2] / r5,
        kappa * (2.0 * d[2] * d[2] - d[0] * d[0] - d[1] * d[1]) / r5,
    )
}

/// Eq. (3.7): the orientation-free field angle θ = asin(b_z / |b|). Needs b_z in the local frame,
/// i.e. only the tilt of the sensor, not its heading.
pub fn field_angle(b: &Vector3<f64>) -> f64 {
    (b[2] / b.norm()).clamp(-1.0, 1.0).asin()
}

/// Eq. (3.8), sign re-derived: |tan φ| = (3/4)·tanθ + sqrt(((3/4)·tanθ)² + 1/2).
///
/// From (3.3)–(3.5) with dz = r sinφ and horizontal distance r cosφ: tanθ = (2u² − 1)/(3u) with
/// u = |tan φ|, so 2u² − 3u·tanθ − 1 = 0. The product of the roots is −1/2, so exactly one root is
/// positive and it takes the plus sign in front of the square root; the seed prints a leading minus
/// (SPEC §2, docs/seed-slips.md). The sign of φ itself (sensor above or below the coil) is not
/// observable from θ and |b|; this returns |φ| ∈ [0, π/2).
pub fn elevation_abs_from_angle(theta: f64) -> f64 {
    let a = 0.75 * theta.tan();
    (a + (a * a + 0.5).sqrt()).atan()
}

/// Eq. (3.9): distance `d = cbrt((κ/|b|) · sqrt(1 + 3 sin²φ))` from the field magnitude and elevation.
pub fn distance_from_field(b_norm: f64, elevation: f64, kappa: f64) -> f64 {
    ((kappa / b_norm) * (1.0 + 3.0 * elevation.sin().powi(2)).sqrt()).cbrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappa_of_the_seed_coils() {
        // N = 140, I = 15 A, A = 0.2 m²: κ = 1e-7·140·15·0.2 T·m³ = 4.2e-5 T·m³ = 420 mGs·m³
        assert!((kappa_mgs_m3(140.0, 15.0, 0.2) - 420.0).abs() < 1e-9);
    }

    #[test]
    fn field_is_a_dipole_on_and_beside_the_axis() {
        let s = Vector3::new(1.0, 2.0, 1.0);
        let k = 420.0;
        // on the axis, r above: b = (0, 0, 2κ/r³)
        let b = coil_field(&(s + Vector3::new(0.0, 0.0, 2.0)), &s, k);
        assert!((b - Vector3::new(0.0, 0.0, 2.0 * k / 8.0)).norm() < 1e-12);
        // in the coil plane, r aside: b = (0, 0, −κ/r³)
        let b = coil_field(&(s + Vector3::new(0.0, 3.0, 0.0)), &s, k);
        assert!((b - Vector3::new(0.0, 0.0, -k / 27.0)).norm() < 1e-12);
    }

    #[test]
    fn field_is_the_gradient_of_the_dipole_potential() {
        // b = −∇ψ with the scalar potential ψ = κ·dz/r³ of a vertical dipole: finite differences
        let s = Vector3::new(0.0, 0.0, 0.0);
        let k = 420.0;
        let pot = |p: &Vector3<f64>| -> f64 { k * p[2] / p.norm().powi(3) };
        let p = Vector3::new(2.3, -1.7, -0.8);
        let h = 1e-5;
        let mut g = Vector3::zeros();
        for i in 0..3 {
            let mut a = p;
            let mut b = p;
            a[i] += h;
            b[i] -= h;
            g[i] = (pot(&a) - pot(&b)) / (2.0 * h);
        }
        let b = coil_field(&p, &s, k);
        assert!((b + g).norm() < 1e-6 * b.norm(), "{b} vs {}", -g);
    }

    #[test]
    fn magnitude_matches_eq_3_9() {
        let s = Vector3::new(7.98, 4.13, 1.0);
        let k = 420.0;
        for p in [
            Vector3::new(9.0, 2.0, 0.0),
            Vector3::new(15.54, 2.02, 1.02),
            Vector3::new(7.5, 6.0, 0.0),
            Vector3::new(2.0, 6.0, 2.5),
        ] {
            let b = coil_field(&p, &s, k);
            let d = p - s;
            let phi = d[2].atan2((d[0] * d[0] + d[1] * d[1]).sqrt());
            let expect = k / d.norm().powi(3) * (1.0 + 3.0 * phi.sin().powi(2)).sqrt();
            assert!((b.norm() - expect).abs() < 1e-12 * expect);
        }
    }

    #[test]
    fn field_to_distance_and_elevation_round_trip() {
        // (3.3)–(3.5) forward, then (3.7)–(3.9) back: recovers |φ| and d
        let s = Vector3::new(21.45, 10.08, 1.0);
        let k = 420.0;
        let mut n = 0;
        for dx in [-6.0, -2.0, -0.3, 0.7, 4.0] {
            for dy in [-3.0, 0.2, 1.5] {
                for dz in [-1.0, -0.4, 0.0, 0.3, 1.2] {
                    let p = s + Vector3::new(dx, dy, dz);
                    let b = coil_field(&p, &s, k);
                    let theta = field_angle(&b);
                    let phi_abs = elevation_abs_from_angle(theta);
                    let d = p - s;
                    let phi_true = d[2].atan2((d[0] * d[0] + d[1] * d[1]).sqrt());
                    assert!(
                        (phi_abs - phi_true.abs()).abs() < 1e-9,
                        "{dx} {dy} {dz}: {phi_abs} vs {phi_true}"
                    );
                    let dist = distance_from_field(b.norm(), phi_abs, k);
                    assert!((dist - d.norm()).abs() < 1e-9 * d.norm());
                    n += 1;
                }
            }
        }
        assert_eq!(n, 75);
    }

    #[test]
    fn round_trip_property_over_random_positions_around_a_coil() {
        // field → (θ, |φ|, d) → field magnitude and geometry, for 10 000 random positions within 15 m
        let mut r = crate::rng::Rng::new(77);
        let s = Vector3::new(7.98, 4.13, 1.0);
        let k = 420.0;
        for _ in 0..10_000 {
            let d = Vector3::new(
                r.range(-15.0, 15.0),
                r.range(-15.0, 15.0),
                r.range(-2.0, 2.0),
            );
            if d.norm() < 0.05 {
                continue;
            }
            let b = coil_field(&(s + d), &s, k);
            let phi = elevation_abs_from_angle(field_angle(&b));
            let want = d[2].abs().atan2((d[0] * d[0] + d[1] * d[1]).sqrt());
            assert!((phi - want).abs() < 1e-8, "{d:?}");
            let dist = distance_from_field(b.norm(), phi, k);
            assert!((dist / d.norm() - 1.0).abs() < 1e-10, "{d:?}");
            // and back: the magnitude of (3.3)–(3.5) at that distance and elevation
            assert!(
                (k / dist.powi(3) * (1.0 + 3.0 * phi.sin().powi(2)).sqrt() / b.norm() - 1.0).abs()
                    < 1e-10
            );
        }
    }

    #[test]
    fn the_seeds_printed_sign_fails_the_round_trip() {
        // With the leading minus printed in (3.8), the positive root is not recovered off the plane.
        let s = Vector3::new(0.0, 0.0, 0.0);
        let p = Vector3::new(2.0, 0.0, -1.0);
        let b = coil_field(&p, &s, 420.0);
        let a = 0.75 * field_angle(&b).tan();
        let seed = (-a + (a * a + 0.5).sqrt()).atan();
        let truth = (1.0f64 / 2.0).atan();
        assert!((seed - truth).abs() > 0.1);
        assert!((elevation_abs_from_angle(field_angle(&b)) - truth).abs() < 1e-12);
    }
}
