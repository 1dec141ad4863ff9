//! What the filter returns: the filtered track at every IMU sample, the smoothed one at the
//! nodes, and the diagnostics of every update.

use super::events::EventKind;
use super::integrity::{LockState, LostLock};
use crate::motion::State;
use crate::store::{Record, Store};

/// Diagnostics of one update epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct Diag {
    /// time, s
    pub t: f64,
    /// the event's kind
    pub kind: EventKind,
    /// observations offered
    pub n_obs: usize,
    /// rejected by the AoA metric / innovation tests
    pub n_innov_rejected: usize,
    /// dropped by χ² data snooping
    pub n_chi2_rejected: usize,
    /// the whole update rejected (MILPS plausibility |x⁺ − x⁻| ≥ 3 m, or a failed solve)
    pub rejected: bool,
    /// normalised innovation squared of the observations used, vᵀ Q_vv⁻¹ v
    pub nis: f64,
    /// observations used
    pub dof: usize,
    /// the observations' own share of their innovation covariance, tr(Q_vv⁻¹ Q_ll)/dof with
    /// Q_vv = H Q⁻ Hᵀ + Q_ll: 1 where the prior adds nothing, towards 0 where the prior's
    /// uncertainty dominates (a low NIS there says the prior is pessimistic, near 1 that the
    /// observations' σ is)
    pub obs_share: f64,
    /// with `filter.failure_prob`: the failure hypothesis' posterior weight (NaN without)
    pub p_failure: f64,
    /// with `filter.student_nu`: the factor on the position and velocity covariance (NaN without)
    pub t_scale: f64,
    /// filter iterations
    pub iterations: usize,
    /// largest |innovation| used (rad or m or mGs)
    pub max_innov: f64,
    /// `Relock`: an update of the re-run after a lost lock of its kind
    pub lock: LockState,
}

impl Diag {
    /// An update of `n_obs` observations before anything is known of it.
    pub fn empty(t: f64, kind: EventKind, n_obs: usize) -> Self {
        Diag {
            t,
            kind,
            n_obs,
            n_innov_rejected: 0,
            n_chi2_rejected: 0,
            rejected: false,
            nis: f64::NAN,
            dof: 0,
            obs_share: f64::NAN,
            p_failure: f64::NAN,
            t_scale: f64::NAN,
            iterations: 0,
            max_innov: f64::NAN,
            lock: LockState::Held,
        }
    }
}

/// One filtered sample of the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackRow {
    /// time, s
    pub t: f64,
    /// the filtered state
    pub x: State,
    /// σ of x, y, z, m
    pub sd: [f64; 3],
}

impl Record for TrackRow {
    const LEN: usize = 14;

    fn write(&self, out: &mut [f64]) {
        out[0] = self.t;
        out[1..11].copy_from_slice(self.x.as_slice());
        out[11..14].copy_from_slice(&self.sd);
    }

    fn read(v: &[f64]) -> Self {
        TrackRow {
            t: v[0],
            x: State::from_column_slice(&v[1..11]),
            sd: [v[11], v[12], v[13]],
        }
    }
}

/// The fused track: filtered at every IMU sample (in a [`Store`] `R`, in memory by default),
/// smoothed at the nodes.
#[derive(Debug, Clone, Default)]
pub struct FusedTrack<R = Vec<TrackRow>> {
    /// filtered: time, state, σ of x, y, z at every sample
    pub rows: R,
    /// smoothed (if asked): node times, states, σ
    pub smooth_t: Vec<f64>,
    /// smoothed states
    pub smooth_x: Vec<State>,
    /// smoothed σ
    pub smooth_sd: Vec<[f64; 3]>,
    /// per update
    pub diag: Vec<Diag>,
    /// with `filter.gyro_z_bias`: the bias estimate and its σ at the end, rad/s
    pub gyro_z_bias: Option<(f64, f64)>,
    /// smoother nodes whose backward step could not be solved (they keep the filtered estimate)
    pub smoother_failures: usize,
    /// the lost locks found, in time order, and where the filter went back to
    pub lost_locks: Vec<LostLock>,
}

impl<R: Store<TrackRow>> FusedTrack<R> {
    /// An empty track whose filtered rows go to `rows` (emptied).
    pub fn with_rows(mut rows: R) -> Self {
        rows.truncate(0);
        FusedTrack {
            rows,
            smooth_t: Vec::new(),
            smooth_x: Vec::new(),
            smooth_sd: Vec::new(),
            diag: Vec::new(),
            gyro_z_bias: None,
            smoother_failures: 0,
            lost_locks: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_row_reads_back_to_the_bit() {
        let r = TrackRow {
            t: 12.005,
            x: State::from_fn(|i, _| (i as f64 + 0.5).ln()),
            sd: [0.1, -0.0, f64::MIN_POSITIVE],
        };
        let mut v = [0.0; TrackRow::LEN];
        r.write(&mut v);
        let b = TrackRow::read(&v);
        assert_eq!(b, r);
        assert_eq!(b.sd[1].to_bits(), (-0.0f64).to_bits());
    }
}
