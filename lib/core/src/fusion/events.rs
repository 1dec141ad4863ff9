//! The observation epochs the filter takes, and the fixed geometry they refer to.

use crate::obs::Sensor;
use nalgebra::{Matrix3, Vector3};
use std::sync::Arc;

/// A coil of the test field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoilGeom {
    /// position, m
    pub pos: Vector3<f64>,
    /// κ, mGs·m³ (3.6)
    pub kappa: f64,
}

/// The fixed geometry the observations refer to.
#[derive(Debug, Clone, Default)]
pub struct Geometry {
    /// UWB sensors
    pub sensors: Vec<Sensor>,
    /// tag lever arms in the body frame (from the IMU), m
    pub levers: Vec<Vector3<f64>>,
    /// coils
    pub coils: Vec<CoilGeom>,
}

/// One UWB reading of a tag at a sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UwbReading {
    /// sensor index
    pub sensor: usize,
    /// AoA azimuth (2.1), rad
    pub azimuth: f64,
    /// AoA elevation (2.2), rad
    pub elevation: f64,
    /// TDoA (2.3): reference sensor index and range difference, m
    pub tdoa: Option<(usize, f64)>,
}

/// An observation epoch.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// one tag's UWB slot
    Uwb {
        /// time, s (reference clock)
        t: f64,
        /// tag index (lever arm)
        tag: usize,
        /// the sensors that saw it
        readings: Vec<UwbReading>,
    },
    /// one MILPS switching cycle (milps/cycles.parquet)
    Milps {
        /// time, s
        t: f64,
        /// coil index
        coil: usize,
        /// field at positive polarity, body frame, mGs
        b: Vector3<f64>,
        /// the extraction's variances of b, mGs²
        var: Vector3<f64>,
        /// the extraction's (τ, weight) over the slot ([`crate::milps::slot_weights`]); with
        /// `obs.milps_slot_model` the field model sums the coil's field over them
        slot: Option<Arc<[(f64, f64)]>>,
    },
    /// an accepted baseline direction (baselines/baselines.parquet)
    Baseline {
        /// time, s
        t: f64,
        /// direction r (4.43)
        r: Vector3<f64>,
        /// Σ_rr
        cov: Matrix3<f64>,
    },
    /// barometric height, m
    Baro {
        /// time, s
        t: f64,
        /// height
        z: f64,
    },
    /// the non-holonomic constraint (lateral and vertical body velocity zero), added by [`run`]
    Nhc {
        /// time, s
        t: f64,
    },
}

impl Event {
    /// Its time.
    pub fn t(&self) -> f64 {
        match self {
            Event::Uwb { t, .. }
            | Event::Milps { t, .. }
            | Event::Baseline { t, .. }
            | Event::Baro { t, .. }
            | Event::Nhc { t } => *t,
        }
    }
    /// Its kind.
    pub fn kind(&self) -> EventKind {
        match self {
            Event::Uwb { .. } => EventKind::Uwb,
            Event::Milps { .. } => EventKind::Milps,
            Event::Baseline { .. } => EventKind::Baseline,
            Event::Baro { .. } => EventKind::Baro,
            Event::Nhc { .. } => EventKind::Nhc,
        }
    }
}

/// The kind of an observation epoch (the diagnostics' `kind` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EventKind {
    /// a tag's UWB slot
    Uwb,
    /// a MILPS switching cycle
    Milps,
    /// a baseline direction
    Baseline,
    /// a barometric height
    Baro,
    /// the non-holonomic constraint
    Nhc,
}

impl EventKind {
    /// Every kind that comes from a stream (not the constraint the filter adds).
    pub const OBSERVED: [EventKind; 4] = [
        EventKind::Uwb,
        EventKind::Milps,
        EventKind::Baseline,
        EventKind::Baro,
    ];

    /// The name in the diagnostics table.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Uwb => "uwb",
            EventKind::Milps => "milps",
            EventKind::Baseline => "baseline",
            EventKind::Baro => "baro",
            EventKind::Nhc => "nhc",
        }
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
