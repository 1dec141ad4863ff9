//! # nlos-core: the math core
//!
//! Everything the toolkit computes that is not I/O lives here: rotations (seed ch. 4),
//! the observation models of UWB and MILPS (seed ch. 2 and 3.2), the barometric height (5.47), the
//! test-field description (control points, sensors, coils, floor plan) and a deterministic random
//! number generator for the simulator.
//!
//! **Architecture invariant:** this crate never touches files, the clock or the terminal. It takes
//! slices and values and returns values plus diagnostics. Every function that implements an equation
//! of the seed (`../shared/seed/`, restated in `../shared/SPEC.md`) cites the equation number in its
//! doc comment, so a reader can check it against the original.
//!
//! Conventions (SPEC §1, CONTRACT.md):
//! - local frame: right-handed building axes, z up; body frame: IMU axes, x along the vehicle;
//! - quaternions are `[q0, q1, q2, q3]` with q0 the scalar part, Hamilton product (4.12);
//! - `R(q)` (4.18) maps body-frame vectors into the local frame: `v_local = R(q) · v_body`;
//! - angles in radians, distances in metres, magnetic flux density in mGs, pressure in mbar.
//!
//! Which frame a vector is in is said by its name and doc comment (`_body`, `room`, "body frame"),
//! not by its type: the states are nalgebra vectors, and R(q)ᵀ is applied where a room-frame
//! field or velocity meets a body-frame reading (`fusion::model`, `evaluate`'s readings check).
#![deny(missing_docs)]

pub mod allan;
pub mod baro;
pub mod baseline;
pub mod campaign;
pub mod clock_window;
pub mod coil;
pub mod dr;
pub mod eval;
pub mod fusion;
pub mod geometry;
pub mod inertial;
pub mod kalman;
pub mod milps;
pub mod motion;
pub mod obs;
pub mod readings;
pub mod rng;
pub mod rotation;
pub mod select;
pub mod solve;
pub mod start;
pub mod stats;
pub mod store;
pub mod sync;
pub mod testfield;
pub mod track_cursor;

/// Standard gravity used throughout the seed (5.16), m/s².
pub const G0: f64 = 9.81;
