//! cycles.parquet (one row per coil slot, with the level-platform geometry (3.7)–(3.9)) and
//! kappa.csv.

use nalgebra::Vector3;
use nlos_core::coil::{distance_from_field, elevation_abs_from_angle, field_angle};
use nlos_core::milps::Cycle;
use nlos_io::{Column, Table};

use super::reference::KappaRow;

/// The orientation-free geometry of a cycle for a level platform (θ from the body-frame z).
struct LevelGeometry {
    theta: f64,
    elevation_abs: f64,
    distance_m: f64,
}

fn level_geometry(c: &Cycle, kappa: f64) -> LevelGeometry {
    let b = Vector3::from(c.b);
    let theta = field_angle(&b);
    let elev = elevation_abs_from_angle(theta);
    LevelGeometry {
        theta,
        elevation_abs: elev,
        distance_m: distance_from_field(b.norm(), elev, kappa),
    }
}

/// The cycles table; `coil_ids` in schedule order, `kappa_of` each coil's κ (estimated at the
/// reference point, else nominal).
pub fn cycles_table(
    cycles: &[Cycle],
    coil_ids: &[String],
    kappa_of: impl Fn(usize) -> f64,
) -> Table {
    let geo: Vec<LevelGeometry> = cycles
        .iter()
        .map(|c| level_geometry(c, kappa_of(c.coil)))
        .collect();
    let num = |f: &dyn Fn(&Cycle) -> f64| Column::F64(cycles.iter().map(f).collect());
    let count =
        |f: &dyn Fn(&Cycle) -> usize| Column::I64(cycles.iter().map(|c| f(c) as i64).collect());
    let level = |f: &dyn Fn(&LevelGeometry) -> f64| Column::F64(geo.iter().map(f).collect());
    Table::new()
        .with("t", num(&|c| c.t))
        .with(
            "coil",
            Column::Str(cycles.iter().map(|c| coil_ids[c.coil].clone()).collect()),
        )
        .with("bx", num(&|c| c.b[0]))
        .with("by", num(&|c| c.b[1]))
        .with("bz", num(&|c| c.b[2]))
        .with("var_bx", num(&|c| c.var[0]))
        .with("var_by", num(&|c| c.var[1]))
        .with("var_bz", num(&|c| c.var[2]))
        .with("b_norm", num(&|c| Vector3::from(c.b).norm()))
        .with("n_pos", count(&|c| c.n.0))
        .with("n_neg", count(&|c| c.n.1))
        .with("slope_x", num(&|c| c.slope[0]))
        .with("slope_y", num(&|c| c.slope[1]))
        .with("slope_z", num(&|c| c.slope[2]))
        .with("theta_level", level(&|g| g.theta))
        .with("elevation_abs_level", level(&|g| g.elevation_abs))
        .with("distance_level_m", level(&|g| g.distance_m))
}

/// kappa.csv: each coil's κ at the reference point.
pub fn kappa_table(rows: &[KappaRow]) -> Table {
    Table::new()
        .with(
            "coil",
            Column::Str(rows.iter().map(|r| r.coil.clone()).collect()),
        )
        .with(
            "kappa_mgs_m3",
            Column::F64(rows.iter().map(|r| r.kappa).collect()),
        )
        .with(
            "sd_mgs_m3",
            Column::OptF64(
                rows.iter()
                    .map(|r| r.sd.is_finite().then_some(r.sd))
                    .collect(),
            ),
        )
        .with(
            "nominal_mgs_m3",
            Column::F64(rows.iter().map(|r| r.nominal).collect()),
        )
        .with(
            "n_cycles",
            Column::I64(rows.iter().map(|r| r.n as i64).collect()),
        )
}
