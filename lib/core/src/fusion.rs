//! Configuration of `fuse` (seed ch. 5–6): the dead reckoning's parameters and, on top of them,
//! the Kalman filter's.

use crate::dr::{DrConfig, DrConfigError};
use serde::{Deserialize, Serialize};

/// Everything `fuse` can be told in its TOML file (`--config`); every key has the seed's value as
/// its default (docs/fuse.md lists them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FuseConfig {
    /// inertial processing and dead reckoning (seed 5.2–5.3)
    pub dr: DrConfig,
}

impl FuseConfig {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), DrConfigError> {
        self.dr.validate()
    }
}
