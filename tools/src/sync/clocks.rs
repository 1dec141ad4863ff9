//! Each sensor clock's ties to the camera and its fitted model: UWB through the filmed screen,
//! the mobile IMU through the start and stop of motion and the coil flips at rest, the
//! reference IMU through every coil flip (seed 7.2.2).

use anyhow::bail;
use nlos_core::clock_window::quantized_window;
use nlos_core::sync::{
    fit_clock, flip_ties, pair_motion, tracked_flip_ties, ClockFit, Tie, TieKind,
};
use std::path::Path;

use super::{stream, Camera};

/// A sensor clock of the campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockName {
    /// the UWB system's slot clock
    Uwb,
    /// the mobile IMU
    ImuMobile,
    /// the static reference IMU
    ImuRef,
}

impl ClockName {
    /// The name in clock_models.csv.
    pub fn name(self) -> &'static str {
        match self {
            ClockName::Uwb => "uwb",
            ClockName::ImuMobile => "imu_mobile",
            ClockName::ImuRef => "imu_ref",
        }
    }
}

/// A clock's model, the ties it was fitted to and what the fit warns of.
pub struct Clock {
    /// which clock
    pub name: ClockName,
    /// the model
    pub fit: ClockFit,
    /// its ties (flagged ones left out of the fit)
    pub ties: Vec<Tie>,
    /// warnings for the report and stderr
    pub warnings: Vec<String>,
    /// the largest mapping error a model consistent with quantized ties can have, s (UWB only)
    pub bound_s: Option<f64>,
}

/// How ties are fitted: the outlier limit K·1.4826·MAD.
#[derive(Debug, Clone, Copy)]
pub struct FitRule {
    /// K
    pub k: f64,
}

/// UWB ↔ camera: the slot shown on the filmed screen was running at the frame's time. `span`:
/// the UWB stream's first slot start and last slot end (UWB clock, s), which the bound covers.
pub fn uwb_clock(
    cam: &Camera,
    slot_s: f64,
    span: (f64, f64),
    rule: FitRule,
) -> anyhow::Result<Clock> {
    let mut warnings = Vec::new();
    let mut ties: Vec<Tie> = Vec::new();
    for i in cam.of_kind(crate::camera::EventKind::UwbScreen) {
        let v = cam.values[i].as_deref().unwrap_or("");
        let slot: f64 = v.trim().parse().map_err(|_| {
            anyhow::anyhow!(
                "{}: row {} (line {}), column `value`: `{v}` is not a slot number",
                cam.path.display(),
                i + 1,
                i + 2
            )
        })?;
        ties.push(Tie::new(
            TieKind::UwbScreen,
            (slot + 0.5) * slot_s,
            cam.t[i],
            slot_s / 12f64.sqrt(),
        ));
    }
    if ties.is_empty() {
        bail!(
            "{}: no uwb_screen events: the UWB clock cannot be tied to the camera",
            cam.path.display()
        );
    }
    let lsq = fit_clock(&mut ties, 60.0, rule.k, 0.02)?;
    if !lsq.with_drift {
        warnings.push("the uwb_screen readings span less than 60 s (none after the run?): offset only, drift set to 0".into());
    }
    // a frame places its slot within half a slot: the window's middle beats least squares
    let (fit, bound_s) = match quantized_window(&ties, 0.5 * slot_s, 60.0, span) {
        Some(w) => (w.fit, Some(w.bound_s)),
        None => {
            warnings.push("no clock meets every uwb_screen reading within half a slot (a misread or a late frame?): least squares kept, no bound".into());
            (lsq, None)
        }
    };
    for t in ties.iter_mut() {
        t.residual = t.t_ref - fit.to_ref(t.t_clock);
    }
    Ok(Clock {
        name: ClockName::Uwb,
        fit,
        ties,
        warnings,
        bound_s,
    })
}

/// The switching schedule the coil flips are tied against.
#[derive(Debug, Clone, Copy)]
pub struct Switching {
    /// the first slot's start, s (reference clock)
    pub first: f64,
    /// the half period, s
    pub half_period: f64,
}

/// Mobile IMU ↔ camera: the starts and stops of motion the stream at `path` showed
/// ([`stream::motion_events`]), then the coil flips seen at rest (the stream read a row group at
/// a time, [`stream`]).
pub fn mobile_clock(
    path: &Path,
    motion: stream::Motion,
    cam: &Camera,
    sw: Switching,
    rule: FitRule,
) -> anyhow::Result<Clock> {
    let mut warnings = Vec::new();
    let stream::Motion { starts, stops } = motion;
    use crate::camera::EventKind;
    let at = |k: EventKind| -> Vec<f64> {
        cam.of_kind(k)
            .iter()
            .map(|&i| cam.t[i] - cam.half_frame())
            .collect()
    };
    let (cs, ce) = (at(EventKind::MotionStart), at(EventKind::MotionStop));
    if cs.is_empty() && ce.is_empty() {
        bail!("{}: no motion_start or motion_stop events: the mobile IMU cannot be tied to the camera", cam.path.display());
    }
    let paired = pair_motion((&starts, &stops), (&cs, &ce), cam.frame_sigma(), 500.0, 3.0)
        .map_err(|e| anyhow::anyhow!("{}: mobile IMU clock: {e}", path.display()))?;
    if starts.len() != cs.len() || stops.len() != ce.len() {
        warnings.push(paired.note.clone());
    }
    let mut ties = paired.ties;
    if ties.is_empty() {
        bail!(
            "{}: no start or stop of motion detected in the accelerometer",
            path.display()
        );
    }
    let coarse = fit_clock(&mut ties, 60.0, rule.k, 0.05)?;
    // flips at rest only: before the first start, after the last stop, in long halts
    let rest = paired.rest;
    let e: Vec<f64> = stream::mag_edges(path)?
        .edges
        .into_iter()
        .filter(|&e| rest.iter().any(|r| e > r.0 && e < r.1))
        .collect();
    let h = sw.half_period;
    let flips = flip_ties(&e, &|x| coarse.to_ref(x), sw.first, h, 0.1 * h, 0.002);
    let n_flips = flips.len();
    ties.extend(flips);
    let fit = fit_clock(&mut ties, 60.0, rule.k, 0.02)?;
    if n_flips == 0 {
        warnings.push("no coil flips at rest: motion ties only".into());
    }
    Ok(Clock {
        name: ClockName::ImuMobile,
        fit,
        ties,
        warnings,
        bound_s: None,
    })
}

/// Reference IMU: every coil flip; the first one is the schedule's first switch-on.
pub fn reference_clock(path: &Path, sw: Switching, rule: FitRule) -> anyhow::Result<Clock> {
    let mut warnings = Vec::new();
    let stream::MagEdges { edges: e, first_t } = stream::mag_edges(path)?;
    if e.len() < 3 {
        bail!(
            "{}: no coil flips found: the reference IMU cannot be tied",
            path.display()
        );
    }
    let (first, h) = (sw.first, sw.half_period);
    if e[0] - first_t.unwrap_or(e[0]) < 0.5 * h {
        warnings.push("the coils were already switching when the reference IMU started: its first edge is taken as the first switch-on all the same".into());
    }
    let mut ties = tracked_flip_ties(&e, first, h, 0.25 * h, 0.002, 600.0);
    let fit = fit_clock(&mut ties, 60.0, rule.k, 0.02)?;
    Ok(Clock {
        name: ClockName::ImuRef,
        fit,
        ties,
        warnings,
        bound_s: None,
    })
}
