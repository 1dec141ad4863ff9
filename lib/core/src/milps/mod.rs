//! MILPS signal extraction (seed 3.2.2, eq. 3.10): the coil field from a magnetometer stream by
//! cluster differencing, with the seed's trend removal for a moving sensor.
//!
//! The coil current flips every Δt_u; each coil is active for 2·Δt_u (one *slot*: a positive and a
//! negative half, or the reverse). One half's samples form a *cluster*. For a sensor at rest the
//! field of the active coil at positive polarity is `b = (mean₊ − mean₋)/2`; the earth field and
//! every other constant cancel. While the sensor moves, both clusters carry a trend: the seed fits
//! a least-squares line to each cluster separately (slopes s_A, s_B, so that the jump at the flip
//! does not bias the fit), removes one line of slope s = (s_A + s_B)/2 from the whole window and
//! then differences (`Method::Trend`). `Method::Plain` differences the raw cluster means.
//!
//! Guard samples around every switching instant (the coil's L/R rise) are left out. The variance
//! of `b` per axis is `(σ²₊/n₊ + σ²₋/n₋)/4` for `Plain` (σ² the variance of each cluster), and for
//! `Trend` `(σ²₊/n₊ + σ²₋/n₋ + (t̄₊ − t̄₋)²·var(s))/4` with σ² the residuals about each cluster's own
//! line and var(s) = (σ²₊/S₊ + σ²₋/S₋)/4 the variance of the mean slope (S = Σ(t − t̄)²). The
//! slope term dominates at 200 Hz: trend removal costs precision at rest and pays only while the
//! field really drifts.
//!
//! σ² above is the white-noise one only when the residuals are uncorrelated. A periodic
//! disturbance (the 50 Hz mains) averages out of a cluster's mean over whole periods but still
//! adds a²/2 to the residuals' scatter, so that σ² overstates the mean's variance. With a block
//! length (`var_block_s`, one or more whole periods) σ² is instead the batch-means estimate
//! `B · Σ r̄_k² / (K − d)`: the residuals r are averaged over K consecutive full blocks of B samples
//! each, d = 2 for a line (1 for a mean). For white noise it has the same expectation as the sample
//! scatter; what cancels within a block (the mains, over whole periods) no longer counts.
//!
//! One concern per file: `extract` (the cycles), `weights` (the extraction as a functional of
//! the field along the slot), `quadrature` (that functional in a few points), `noise` (the
//! derotation's variance, a rate stream's white noise),
//! `derotate` (rotation compensation), `hard_iron` (the offset's sphere fit), `grid` (switching
//! edges and their grid), `edge_stream` (the edges and their threshold a batch at a time).

mod derotate;
mod edge_stream;
mod extract;
mod grid;
mod hard_iron;
mod noise;
mod quadrature;
mod weights;

pub use derotate::{derotate, Derotation};
pub use edge_stream::{EdgeStream, ThresholdStream};
pub use extract::{extract, Cycle, Method, Schedule, SkipReason, Skipped};
pub use grid::{detect_edges, detect_grid, edge_threshold, Grid};
pub use hard_iron::{hard_iron_fit, HardIron};
pub use noise::{
    add_derotation_noise, derotation_noise_factor, derotation_noise_var, white_noise_sigma,
    WhiteNoise,
};
pub use quadrature::compress as compress_slot;
pub use weights::slot_weights;

#[cfg(test)]
mod tests;
