//! The rows, readings and variances Q_ll of one event at the prior state, with Table 7.5's σ.

use nalgebra::Vector3;

use super::config::{FuseConfig, ObsConfig};
use super::events::{Event, Geometry};
use super::model::Row;
use crate::motion::{self, State};

/// The variance the filter gives a MILPS cycle's field components, mGs²: with
/// `milps_sigma_from_extraction` the extraction's own variance `vb` plus the floor² and
/// (`milps_sigma_rel`·|b|)²; else Table 7.5's σ_b = ∛d · `sigma_b_mgs` at the coil distance `d`, m.
pub fn milps_field_var(obs: &ObsConfig, b: &Vector3<f64>, vb: &Vector3<f64>, d: f64) -> [f64; 3] {
    if obs.milps_sigma_from_extraction {
        let add = obs.milps_sigma_floor_mgs.powi(2) + (obs.milps_sigma_rel * b.norm()).powi(2);
        [vb[0] + add, vb[1] + add, vb[2] + add]
    } else {
        [(d.cbrt() * obs.sigma_b_mgs).powi(2); 3]
    }
}

/// An event's observation rows, their readings l and variances.
pub(super) struct EventRows {
    /// the rows
    pub rows: Vec<Row>,
    /// the readings
    pub l: Vec<f64>,
    /// their variances (Q_ll's diagonal)
    pub var: Vec<f64>,
}

/// Build the rows, observations and Q_ll of an event at the prior state `x`.
pub(super) fn rows_of(ev: &Event, x: &State, cfg: &FuseConfig, geo: &Geometry) -> EventRows {
    let (mut rows, mut l, mut var) = (Vec::new(), Vec::new(), Vec::new());
    let sa2 = cfg.obs.sigma_aoa_deg.to_radians().powi(2);
    match ev {
        Event::Uwb { tag, readings, .. } => {
            for r in readings {
                if cfg.obs.use_aoa {
                    rows.push(Row::Azimuth(*tag, r.sensor));
                    l.push(r.azimuth);
                    var.push(sa2);
                    rows.push(Row::Elevation(*tag, r.sensor));
                    l.push(r.elevation);
                    var.push(sa2);
                }
                if cfg.obs.use_tdoa {
                    if let Some((rf, v)) = r.tdoa {
                        rows.push(Row::Tdoa(*tag, r.sensor, rf));
                        l.push(v);
                        var.push(cfg.obs.sigma_tdoa_m.powi(2));
                    }
                }
            }
        }
        Event::Milps {
            coil, b, var: vb, ..
        } => {
            let c = &geo.coils[*coil];
            let d = (motion::pos(x) - c.pos).norm();
            // Table 7.5: σ_b = cbrt(d [m]) · 1 mGs
            let sb = d.cbrt() * cfg.obs.sigma_b_mgs;
            if cfg.obs.milps_orientation_free {
                // (3.7)–(3.9) from the measured field, with the sensor taken as level; the
                // variances by propagating σ_b through the inversion
                let inv = |b: &Vector3<f64>| {
                    let th = crate::coil::field_angle(b);
                    let phi = crate::coil::elevation_abs_from_angle(th);
                    let dist = crate::coil::distance_from_field(b.norm(), phi, c.kappa);
                    (dist, phi)
                };
                let (dist, phi) = inv(b);
                let (mut vd, mut vp) = (0.0, 0.0);
                for k in 0..3 {
                    let mut bb = *b;
                    let h = 1e-4 * b.norm().max(1e-3);
                    bb[k] += h;
                    let (d2, p2) = inv(&bb);
                    vd += ((d2 - dist) / h * sb).powi(2);
                    vp += ((p2 - phi) / h * sb).powi(2);
                }
                if dist.is_finite() && phi.is_finite() {
                    rows.push(Row::CoilDistance(*coil));
                    l.push(dist);
                    var.push(vd);
                    rows.push(Row::CoilElevation(*coil));
                    l.push(phi);
                    var.push(vp);
                }
            } else {
                let v = milps_field_var(&cfg.obs, b, vb, d);
                for k in 0..3 {
                    rows.push(Row::Field(*coil, k));
                    l.push(b[k]);
                    var.push(v[k]);
                }
            }
        }
        Event::Baseline { r, cov, .. } => {
            for k in 0..3 {
                rows.push(Row::Direction(k));
                l.push(r[k]);
                var.push(cov[(k, k)] + cfg.obs.baseline_floor);
            }
        }
        Event::Baro { z, .. } => {
            rows.push(Row::Height);
            l.push(*z);
            var.push(cfg.obs.sigma_baro_m.powi(2));
        }
        Event::Nhc { .. } => {
            for axis in [1, 2] {
                rows.push(Row::BodyVel(axis));
                l.push(0.0);
                var.push(cfg.obs.sigma_nhc_mps.powi(2));
            }
        }
    }
    EventRows { rows, l, var }
}
