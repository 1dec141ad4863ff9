//! The Kalman fusion of `fuse` (seed ch. 6, 7.3, 7.4, A.1; SPEC §7): the dead-reckoning
//! prediction (`dr::Predictor`) between updates with UWB AoA/TDoA (2.1)–(2.3), MILPS field vectors
//! (3.3)–(3.5) through (7.1) or their orientation-free distance and elevation (3.7)–(3.9),
//! baseline directions (4.48)–(4.50) and the barometric height as an observation of z; outlier
//! tests (6.2, 7.3.2), the adaptive variants (6.10)–(6.13), and a fixed-interval RTS smoother.
//!
//! One concern per file: `config` (the TOML keys and their checks), `events` (what the filter
//! takes), `model` (the observation models and their Jacobians), `rows` (an event's rows and
//! Q_ll), `update` (one update of one prior, the two hypotheses), `variants` (the gyro bias
//! state, the AKF factor, the Student-t scale), `integrity` (lost lock: runs of rejections,
//! checkpoints), `engine` (the loop and the smoother), `track` (what it returns).

mod config;
mod engine;
mod events;
mod integrity;
mod model;
mod rows;
mod track;
mod update;
mod variants;

pub use config::{
    FilterConfig, FilterKind, FuseConfig, IntegrityConfig, ObsConfig, OutlierConfig, SmootherConfig,
};
pub use engine::{run, run_with, run_with_beside, Inputs, Run};
pub use events::{CoilGeom, Event, EventKind, Geometry, UwbReading};
pub use integrity::{LockState, LostLock};
pub use model::{coil_field_jac, slot_field, slot_field_jac, Obs, Row};
pub use rows::milps_field_var;
pub use track::{Diag, FusedTrack, TrackRow};
pub use variants::student_scale;

#[cfg(test)]
mod tests;
