//! Barometric height (seed 5.3.2.4, SPEC §2).

/// Universal gas constant R, J/(K·mol).
pub const R_GAS: f64 = 8.314;
/// Molar mass of dry air, kg/mol.
pub const M_AIR: f64 = 0.02896;

/// Eq. (5.47): height from the pressure ratio,
/// `z = ln(ρ_mobile/ρ_ref) · T · R / (−m_mol · g0) + z_ref`, T in kelvin, pressures in any one unit.
pub fn height_from_pressure(p_mobile: f64, p_ref: f64, temp_k: f64, z_ref: f64) -> f64 {
    (p_mobile / p_ref).ln() * temp_k * R_GAS / (-M_AIR * crate::G0) + z_ref
}

/// The inverse of (5.47): pressure at height `z` given the pressure `p_ref` at `z_ref`.
pub fn pressure_at_height(z: f64, p_ref: f64, temp_k: f64, z_ref: f64) -> f64 {
    p_ref * (-(z - z_ref) * M_AIR * crate::G0 / (temp_k * R_GAS)).exp()
}

/// Celsius to kelvin.
pub fn kelvin(celsius: f64) -> f64 {
    celsius + 273.15
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn about_an_eighth_mbar_per_metre_and_round_trip() {
        let t = kelvin(20.0);
        let p1 = pressure_at_height(1.0, 1000.0, t, 0.0);
        // seed: ~0.125 mbar per metre (Kahmen 1993)
        assert!((1000.0 - p1 - 0.1166).abs() < 0.002, "{}", 1000.0 - p1);
        for z in [-3.0, 0.0, 0.82, 1.02, 10.0] {
            let p = pressure_at_height(z, 1001.3, t, 1.2);
            assert!((height_from_pressure(p, 1001.3, t, 1.2) - z).abs() < 1e-10);
        }
    }
}
