//! One sample of the processed signals as the prediction reads it ([`crate::dr::Predictor`]),
//! and where such rows come from: the whole recording's [`Signals`] in memory, or a store that
//! keeps them on disk ([`SignalRows`]).

use super::signals::Signals;
use crate::store::Record;

/// What the prediction reads of one sample's signals (seed 5.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalRow {
    /// Δt to the sample before, s
    pub dt: f64,
    /// extracted rates x, y, z, rad/s
    pub w: [f64; 3],
    /// their windowed variances
    pub var_w: [f64; 3],
    /// the smoothed z-rate, rad/s
    pub wz_smooth: f64,
    /// extracted dynamic accelerations x, y, z, m/s²
    pub u: [f64; 3],
    /// their windowed variances
    pub var_u: [f64; 3],
    /// the smoothed dynamic accelerations x and y, m/s²
    pub axy_smooth: [f64; 2],
    /// tilt pitch, rad
    pub pitch: f64,
    /// the tilt was reset to level here
    pub level: bool,
    /// windowed variances of the raw accelerations (the rest test)
    pub acc_raw_var: [f64; 3],
}

impl Signals {
    /// Sample `k` as the prediction reads it.
    pub fn row(&self, k: usize) -> SignalRow {
        let (g, a) = (&self.gyr, &self.acc);
        SignalRow {
            dt: self.dt[k],
            w: [0, 1, 2].map(|i| g[i].extracted[k]),
            var_w: [0, 1, 2].map(|i| g[i].var[k]),
            wz_smooth: g[2].smooth[k],
            u: [0, 1, 2].map(|i| a[i].extracted[k]),
            var_u: [0, 1, 2].map(|i| a[i].var[k]),
            axy_smooth: [a[0].smooth[k], a[1].smooth[k]],
            pitch: self.gravity.pitch[k],
            level: self.gravity.level[k],
            acc_raw_var: [0, 1, 2].map(|i| self.acc_raw_var[i][k]),
        }
    }
}

/// The signal rows of a recording, read by sample index (forwards, and back to a checkpoint
/// after a lost lock).
pub trait SignalRows {
    /// The number of samples.
    fn len(&self) -> usize;
    /// True without samples.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Sample `k` (< len).
    fn row(&mut self, k: usize) -> SignalRow;
    /// The rows before `k` will not be read again: a store may let them go (whole signals
    /// keep them).
    fn forget_before(&mut self, _k: usize) {}
}

impl SignalRows for &Signals {
    fn len(&self) -> usize {
        self.dt.len()
    }
    fn row(&mut self, k: usize) -> SignalRow {
        Signals::row(self, k)
    }
}

impl Record for SignalRow {
    const LEN: usize = 21;

    fn write(&self, out: &mut [f64]) {
        out[0] = self.dt;
        out[1..4].copy_from_slice(&self.w);
        out[4..7].copy_from_slice(&self.var_w);
        out[7] = self.wz_smooth;
        out[8..11].copy_from_slice(&self.u);
        out[11..14].copy_from_slice(&self.var_u);
        out[14..16].copy_from_slice(&self.axy_smooth);
        out[16] = self.pitch;
        out[17] = f64::from(u8::from(self.level));
        out[18..21].copy_from_slice(&self.acc_raw_var);
    }

    fn read(v: &[f64]) -> Self {
        let three = |a: usize| [v[a], v[a + 1], v[a + 2]];
        SignalRow {
            dt: v[0],
            w: three(1),
            var_w: three(4),
            wz_smooth: v[7],
            u: three(8),
            var_u: three(11),
            axy_smooth: [v[14], v[15]],
            pitch: v[16],
            level: v[17] != 0.0,
            acc_raw_var: three(18),
        }
    }
}
