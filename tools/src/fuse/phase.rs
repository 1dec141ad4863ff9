//! The steps of one `fuse` run, as `--timings` names them.

use std::fmt;

/// A step of a run, in the order a run takes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// the request, the campaign and the plan of the outputs
    Setup,
    /// the IMU read (and, for the Kalman methods and dr, processed up to the start search's window)
    Reading,
    /// the observations loaded
    Events,
    /// the start pose (the heading searched, or a kept search read)
    StartPose,
    /// the filter and the smoother over the whole recording
    Filter,
    /// the dead reckoning or strapdown with its outputs
    DeadReckoning,
    /// the track, diagnostics and smoothed track written (staged)
    Writing,
    /// the staged outputs moved into place
    Commit,
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(match self {
            Phase::Setup => "setup",
            Phase::Reading => "reading",
            Phase::Events => "events",
            Phase::StartPose => "start pose",
            Phase::Filter => "filter",
            Phase::DeadReckoning => "dead reckoning",
            Phase::Writing => "writing",
            Phase::Commit => "commit",
        })
    }
}
