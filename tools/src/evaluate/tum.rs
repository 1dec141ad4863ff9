//! TUM trajectory files for evo: each track, and the truth at the track's times (written by the
//! track's pass, [`super::pass`]).

use std::path::PathBuf;

/// Where one track's TUM files go (staged paths).
pub struct TumFiles {
    /// the track's file
    pub track: PathBuf,
    /// the truth's file at the track's times, when the campaign has a truth
    pub truth: Option<PathBuf>,
}
