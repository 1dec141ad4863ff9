//! The test field: control points, UWB sensors, coils, the reference IMU, the floor plan and the
//! routes (seed ch. 7, Tables 7.1–7.3, 7.14, A.1; SPEC §13). Loaded from `configs/testfield.toml` by
//! the I/O crate; this module only holds the types and their queries.

use crate::coil::kappa_mgs_m3;
use crate::geometry::{segment_inside_union, Polygon, P2};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A surveyed point of the test field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlPoint {
    /// id, e.g. `p1`
    pub id: String,
    /// local x, m
    pub x: f64,
    /// local y, m
    pub y: f64,
    /// local z (floor height at the marker), m
    pub z: f64,
}

impl ControlPoint {
    /// Position as a vector.
    pub fn pos(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.z)
    }
}

fn default_fov_az() -> f64 {
    60.0
}
fn default_fov_el() -> f64 {
    90.0
}

/// A Ubisense sensor (antenna array under the ceiling).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UwbSensor {
    /// id, e.g. `u1`
    pub id: String,
    /// local x, m
    pub x: f64,
    /// local y, m
    pub y: f64,
    /// local z, m
    pub z: f64,
    /// boresight azimuth, degrees (Table A.1)
    pub yaw_deg: f64,
    /// boresight elevation above the horizontal, degrees (−45 = looking 45° down)
    pub pitch_deg: f64,
    /// roll, degrees (0: horizontal mounting)
    #[serde(default)]
    pub roll_deg: f64,
    /// full azimuth opening of the field of view, degrees (seed 3.1.2: 60°)
    #[serde(default = "default_fov_az")]
    pub fov_azimuth_deg: f64,
    /// full elevation opening, degrees (seed 3.1.2: 90°)
    #[serde(default = "default_fov_el")]
    pub fov_elevation_deg: f64,
}

impl UwbSensor {
    /// Position as a vector.
    pub fn pos(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.z)
    }
    /// Boresight yaw in radians.
    pub fn yaw(&self) -> f64 {
        self.yaw_deg.to_radians()
    }
    /// Boresight pitch in radians.
    pub fn pitch(&self) -> f64 {
        self.pitch_deg.to_radians()
    }
    /// Whether AoA angles (2.1)/(2.2) relative to the boresight lie inside the field of view.
    pub fn in_fov(&self, azimuth: f64, elevation: f64) -> bool {
        azimuth.abs() <= (self.fov_azimuth_deg / 2.0).to_radians()
            && elevation.abs() <= (self.fov_elevation_deg / 2.0).to_radians()
    }
}

/// A MILPS coil (horizontal, on a tripod).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coil {
    /// id, e.g. `s1`
    pub id: String,
    /// local x of the coil centre, m
    pub x: f64,
    /// local y, m
    pub y: f64,
    /// local z, m
    pub z: f64,
    /// number of turns N
    pub turns: f64,
    /// area A, m²
    pub area_m2: f64,
    /// current I, A
    pub current_a: f64,
}

impl Coil {
    /// Position as a vector.
    pub fn pos(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.z)
    }
    /// Coil constant κ (3.6) in mGs·m³.
    pub fn kappa(&self) -> f64 {
        kappa_mgs_m3(self.turns, self.current_a, self.area_m2)
    }
}

/// The static reference IMU (seed 7.1: at p14).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceImu {
    /// control point it stands on
    pub point: String,
    /// heading of its x-axis, degrees (it stands level)
    #[serde(default)]
    pub yaw_deg: f64,
}

/// A walkable region (corridor) of the floor plan; everything outside all corridors is wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Corridor {
    /// name, e.g. `south`
    pub name: String,
    /// polygon vertices `[x, y]`, m
    pub polygon: Vec<P2>,
}

/// A corridor centre line (a polyline) along which the platform drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CentreLine {
    /// name
    pub name: String,
    /// vertices `[x, y]`, m
    pub points: Vec<P2>,
}

/// A ramp (a hump about 7 m long and 1 m high, seed 7.1) centred on a control point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    /// the control point on top of the hump; its z is the hump's height
    pub point: String,
    /// direction of the hump's axis (driving direction), degrees from local x
    pub axis_deg: f64,
    /// total length, m
    pub length_m: f64,
    /// length of the flat top, m
    pub plateau_m: f64,
    /// half width across the axis, m
    pub half_width_m: f64,
}

/// The floor plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorPlan {
    /// walkable corridors
    pub corridors: Vec<Corridor>,
    /// driving centre lines
    pub centre_lines: Vec<CentreLine>,
    /// ramps (removed in the 2D scenario)
    #[serde(default)]
    pub ramps: Vec<Ramp>,
}

impl FloorPlan {
    /// The corridor polygons.
    pub fn regions(&self) -> Vec<Polygon> {
        self.corridors
            .iter()
            .map(|c| Polygon(c.polygon.clone()))
            .collect()
    }
    /// Whether a point lies in a corridor.
    pub fn walkable(&self, p: P2) -> bool {
        self.corridors
            .iter()
            .any(|c| Polygon(c.polygon.clone()).contains(p))
    }
    /// Line of sight: the horizontal projection of `a→b` stays inside the corridors (walls are
    /// floor-to-ceiling concrete, SPEC §13).
    pub fn line_of_sight(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        segment_inside_union([a[0], a[1]], [b[0], b[1]], &self.regions())
    }
}

/// A reference route: control points in driving order for one lap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Route {
    /// id (`1`, `2`, `3`)
    pub id: String,
    /// control points of one lap in driving order, starting and ending at the same point
    pub lap_points: Vec<String>,
    /// the 2D scenario (seed 7.4): replacement coordinates of `control_points_2d`, no ramps
    #[serde(default)]
    pub two_d: bool,
    /// free text
    #[serde(default)]
    pub note: String,
}

/// The whole test field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestField {
    /// name
    pub name: String,
    /// control points (Table 7.1)
    pub control_points: Vec<ControlPoint>,
    /// replacement coordinates for the 2D scenario (Table 7.14)
    #[serde(default)]
    pub control_points_2d: Vec<ControlPoint>,
    /// UWB sensors (Table 7.2, A.1)
    pub uwb_sensors: Vec<UwbSensor>,
    /// coils (Table 7.3)
    pub coils: Vec<Coil>,
    /// the static reference IMU
    pub reference_imu: ReferenceImu,
    /// floor plan
    pub floor_plan: FloorPlan,
    /// routes (seed 7.3.1, 7.4.1)
    pub routes: Vec<Route>,
}

/// A test-field consistency error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TestFieldError {
    /// A reference to a control point that does not exist.
    #[error("{context}: unknown control point `{id}`")]
    UnknownPoint {
        /// where the reference stands
        context: String,
        /// the unknown id
        id: String,
    },
    /// A route that does not exist.
    #[error("unknown route `{0}` (the test field has {1})")]
    UnknownRoute(String, String),
    /// Anything else.
    #[error("{0}")]
    Invalid(String),
}

impl TestField {
    /// A control point by id; with `two_d`, the 2D replacement coordinates take precedence.
    pub fn point(&self, id: &str, two_d: bool) -> Option<&ControlPoint> {
        if two_d {
            if let Some(p) = self.control_points_2d.iter().find(|p| p.id == id) {
                return Some(p);
            }
        }
        self.control_points.iter().find(|p| p.id == id)
    }

    /// A route by id.
    pub fn route(&self, id: &str) -> Result<&Route, TestFieldError> {
        self.routes.iter().find(|r| r.id == id).ok_or_else(|| {
            TestFieldError::UnknownRoute(
                id.to_string(),
                self.routes
                    .iter()
                    .map(|r| r.id.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            )
        })
    }

    /// Position of the reference IMU.
    pub fn reference_position(&self) -> Result<Vector3<f64>, TestFieldError> {
        self.point(&self.reference_imu.point, false)
            .map(|p| p.pos())
            .ok_or_else(|| TestFieldError::UnknownPoint {
                context: "reference_imu.point".into(),
                id: self.reference_imu.point.clone(),
            })
    }

    /// Check every cross reference and basic sanity (unique ids, polygons with ≥ 3 vertices,
    /// positive coil constants, every sensor inside a corridor).
    pub fn validate(&self) -> Result<(), TestFieldError> {
        let mut ids = std::collections::HashSet::new();
        for p in &self.control_points {
            if !ids.insert(p.id.as_str()) {
                return Err(TestFieldError::Invalid(format!(
                    "control_points: duplicate id `{}`",
                    p.id
                )));
            }
        }
        for p in &self.control_points_2d {
            if !ids.contains(p.id.as_str()) {
                return Err(TestFieldError::UnknownPoint {
                    context: "control_points_2d".into(),
                    id: p.id.clone(),
                });
            }
        }
        self.reference_position()?;
        for r in &self.routes {
            if r.lap_points.len() < 2 {
                return Err(TestFieldError::Invalid(format!(
                    "routes: route `{}` needs at least two lap points",
                    r.id
                )));
            }
            for id in &r.lap_points {
                if self.point(id, r.two_d).is_none() {
                    return Err(TestFieldError::UnknownPoint {
                        context: format!("routes: route `{}`", r.id),
                        id: id.clone(),
                    });
                }
            }
        }
        for rp in &self.floor_plan.ramps {
            if self.point(&rp.point, false).is_none() {
                return Err(TestFieldError::UnknownPoint {
                    context: "floor_plan.ramps".into(),
                    id: rp.point.clone(),
                });
            }
            if !(rp.length_m > rp.plateau_m && rp.plateau_m >= 0.0 && rp.half_width_m > 0.0) {
                return Err(TestFieldError::Invalid(format!("floor_plan.ramps: ramp at `{}` needs length_m > plateau_m >= 0 and half_width_m > 0", rp.point)));
            }
        }
        for c in &self.floor_plan.corridors {
            if c.polygon.len() < 3 {
                return Err(TestFieldError::Invalid(format!(
                    "floor_plan.corridors: `{}` needs at least 3 vertices",
                    c.name
                )));
            }
        }
        for c in &self.floor_plan.centre_lines {
            if c.points.len() < 2 {
                return Err(TestFieldError::Invalid(format!(
                    "floor_plan.centre_lines: `{}` needs at least 2 points",
                    c.name
                )));
            }
        }
        for c in &self.coils {
            if c.kappa().is_nan() || c.kappa() <= 0.0 {
                return Err(TestFieldError::Invalid(format!(
                    "coils: `{}` needs turns, area_m2 and current_a > 0",
                    c.id
                )));
            }
        }
        for s in &self.uwb_sensors {
            if !self.floor_plan.walkable([s.x, s.y]) {
                return Err(TestFieldError::Invalid(format!(
                    "uwb_sensors: `{}` at ({}, {}) lies outside every corridor",
                    s.id, s.x, s.y
                )));
            }
        }
        Ok(())
    }
}
