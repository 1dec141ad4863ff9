//! # nlos-sim: a ground-truth campaign generator for the seed's test field
//!
//! No recorded campaign of the seed exists, so every tool of the toolkit is tested on campaigns
//! from this simulator. It produces, in memory, exactly the streams a real campaign has
//! (CONTRACT.md: mobile IMU, reference IMU, UWB, camera events) plus the truth (trajectory, clocks,
//! noise-free coil fields, control-point crossings). The tools write them to files.
//!
//! The pieces, each with the seed's values as defaults ([`nlos_core::campaign`]):
//! - [`path`]: corridor centre lines as a graph, shortest routes between the control points, a
//!   drivable curve through every control point (corner arcs, keyhole turns at dead ends);
//! - [`terrain`]: the two ramps (7 m × 1 m humps) with pitch;
//! - [`vehicle`]: speed along the path from the seed's slope physics (5.44), (5.46), start from
//!   rest, stops, and the kinematic state (position, velocity, acceleration, attitude, rates);
//! - [`sensors`]: IMU (specific force with gravity, rates, magnetometer with earth field, coils and
//!   mains, barometer, temperature; noise per Table 3.2, biases, vibration, shocks), UWB (AoA and
//!   TDoA, field of view, walls, gross errors), camera events, clocks.
//!
//! **Architecture invariant:** no I/O, no clock, no terminal; progress is reported through a
//! callback. The same configuration and seed give bit-identical output on every machine and thread
//! count (a single deterministic RNG stream per sensor, [`nlos_core::rng`]).
#![deny(missing_docs)]

pub mod imu;
pub mod noise;
pub mod path;
pub mod profile;
pub mod sensors;
pub mod terrain;
pub mod vary;
pub mod vehicle;

pub use nlos_core::campaign::{self as config, CampaignConfig};
pub use sensors::{simulate, Campaign, SimError};
