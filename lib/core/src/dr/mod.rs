//! Dead reckoning: the prediction half of `fuse` (seed ch. 5, SPEC §5–§6).

//!
//! [`process`] turns raw IMU samples into extracted rates and dynamic accelerations with their
//! variances (seed 5.2); [`run`] integrates them with the motion model (5.22)/(5.52) and the
//! seed's modifications (5.3.2): ZUPT, centripetal speed in curves (5.35), slope physics (5.44)/(5.46)
//! and the barometric height (5.47)/(5.50). [`strapdown`] is the plain integration of the raw
//! signals that shows what the processing buys.
//!
//! One concern per file: `config` (the parameters), `signals` (the processing), `state` (the
//! state and what the modifications do to it), `predictor` (one step, its phases), `row` (one sample as the prediction reads it), `run` (the
//! whole recording, strapdown), `stream` (the processing a chunk at a time), `track_rows` (the dead reckoning a sample at a time,
//! its rows handed out as they are made).

mod config;
mod predictor;
mod row;
mod run;
mod signals;
mod span;
mod state;
mod stream;
mod track_rows;

pub use config::{BaroConfig, ConfigError, CurveSelect, DrConfig};
pub use predictor::{add_heading_variance, Predictor, Stepped};
pub use row::{SignalRow, SignalRows};
pub use run::{nees_diag, run, strapdown};
pub use signals::{median_dt, process, samples_in, ImuSlices, Signals};
pub use state::{initial_cov, BaroInput, DrTrack, Flags, Start};
pub use stream::{process_chunked, SignalStream};
pub use track_rows::{run_rows, BaroFix, BaroPicker, DrRow, DrRun};

#[cfg(test)]
mod tests;
