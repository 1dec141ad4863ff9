//! The static reference IMU: the switching grid it sees, the schedule (checked or detected) and
//! each coil's constant κ at the reference point.

use anyhow::{bail, Context};
use nalgebra::Vector3;
use nlos_core::coil::coil_field;
use nlos_core::milps::{detect_grid, edge_threshold, extract, Cycle, Grid, Method, Schedule};
use nlos_core::rotation::{quat_from_euler, rot_matrix};
use nlos_core::testfield::{Coil, TestField};
use std::path::Path;

use super::stream::MagStream;
use super::Settings;

/// One coil's κ estimated at the reference point (a row of kappa.csv).
pub struct KappaRow {
    /// coil id
    pub coil: String,
    /// κ, mGs·m³ (the mean over the cycles)
    pub kappa: f64,
    /// its standard error (NaN from one cycle)
    pub sd: f64,
    /// the test field's nominal κ
    pub nominal: f64,
    /// cycles used
    pub n: usize,
}

/// What the reference stream and the campaign share for the analysis.
pub struct RefInputs<'a> {
    /// the reference stream on the reference clock
    pub stream: &'a MagStream,
    /// the file it came from (for messages)
    pub path: &'a Path,
    /// the campaign file (for messages)
    pub campaign: &'a Path,
    /// the test field
    pub tf: &'a TestField,
    /// the coils in schedule order
    pub coils: &'a [&'a Coil],
    /// the campaign's first slot start, s
    pub first_slot_start: f64,
}

/// Each coil's field per unit κ at the reference point, in the reference IMU's frame.
fn unit_fields(r: &RefInputs) -> anyhow::Result<Vec<Vector3<f64>>> {
    let rpos =
        r.tf.reference_position()
            .map_err(|e| anyhow::anyhow!("{}: {e}", r.campaign.display()))?;
    let yaw = r.tf.reference_imu.yaw_deg.to_radians();
    let rrot = rot_matrix(&quat_from_euler(0.0, 0.0, yaw)).transpose();
    Ok(r.coils
        .iter()
        .map(|c| rrot * coil_field(&rpos, &c.pos(), 1.0))
        .collect())
}

fn plain_cycles(s: &MagStream, sched: &Schedule, set: &Settings) -> Vec<Cycle> {
    let m = [&s.mag[0][..], &s.mag[1][..], &s.mag[2][..]];
    extract(
        &s.t,
        m,
        sched,
        set.guard,
        set.min_samples,
        Method::Plain,
        set.var_block,
    )
    .0
}

/// Which edge starts coil 0's slot, and which half is positive: the candidate whose extracted
/// fields best match the modelled fields at the reference point. Returns it and its misfit².
fn detect_schedule(
    r: &RefInputs,
    g: &Grid,
    n: usize,
    unit: &[Vector3<f64>],
    set: &Settings,
) -> anyhow::Result<(f64, Schedule)> {
    let mut best: Option<(f64, Schedule)> = None;
    for j in 0..2 * n {
        for positive_first in [true, false] {
            let cand = Schedule {
                n_coils: n,
                first_slot_start: g.phase + j as f64 * g.half_period,
                half_period: g.half_period,
                positive_first,
            };
            let rc = plain_cycles(r.stream, &cand, set);
            let misfit = |c: &Cycle| {
                (Vector3::from(c.b) - unit[c.coil] * r.coils[c.coil].kappa()).norm_squared()
            };
            let score = rc.iter().map(misfit).sum::<f64>() / rc.len().max(1) as f64;
            if !rc.is_empty() && best.as_ref().map(|b| score < b.0).unwrap_or(true) {
                best = Some((score, cand));
            }
        }
    }
    best.context("no candidate schedule gives a cycle on the reference stream")
}

/// The schedule to extract with: the campaign's, checked against the reference IMU's grid, or
/// (with `detect`) the one detected from it; log lines say what was seen.
pub fn schedule(
    r: &RefInputs,
    sched: Schedule,
    detect: bool,
    set: &Settings,
    log: &mut Vec<String>,
) -> anyhow::Result<Schedule> {
    let s = r.stream;
    let m = [&s.mag[0][..], &s.mag[1][..], &s.mag[2][..]];
    let Some(g) = detect_grid(
        &s.t,
        m,
        20,
        edge_threshold(&s.mag[2], 20),
        sched.half_period,
    ) else {
        if detect {
            bail!(
                "{}: no switching edges found, so no schedule can be detected",
                r.path.display()
            );
        }
        log.push(format!(
            "milps-extract: warning: no switching edges found in {}",
            r.path.display()
        ));
        return Ok(sched);
    };
    let off = {
        let x = (g.phase - sched.first_slot_start) / sched.half_period;
        (x - x.round()) * sched.half_period
    };
    let dp = (g.half_period / sched.half_period - 1.0) * 1e6;
    log.push(format!("milps-extract: reference IMU sees {} switching edges: half period {:.6} s ({dp:+.0} ppm from the schedule), phase offset {:+.4} s", g.edges, g.half_period, off));
    if !detect {
        if off.abs() > 0.010 || dp.abs() > 100.0 {
            log.push(format!("milps-extract: warning: the schedule in {} disagrees with the flips the reference IMU sees", r.campaign.display()));
        }
        return Ok(sched);
    }
    let n = sched.n_coils;
    let (score, cand) = detect_schedule(r, &g, n, &unit_fields(r)?, set)?;
    log.push(format!(
        "milps-extract: detected schedule: first slot at {:.4} s (+ k·{:.6} s), {} half positive; rms misfit at the reference point {:.3} mGs",
        cand.first_slot_start,
        2.0 * cand.half_period,
        if cand.positive_first { "first" } else { "second" },
        score.sqrt()
    ));
    let period = 2.0 * n as f64 * cand.half_period;
    let shift = {
        let x = (cand.first_slot_start - r.first_slot_start) / period;
        (x - x.round()) * period
    };
    if shift.abs() > 0.010 || cand.positive_first != sched.positive_first || dp.abs() > 100.0 {
        log.push(format!("milps-extract: warning: the detected schedule differs from {} (shift {shift:+.4} s); using the detected one", r.campaign.display()));
    }
    Ok(cand)
}

/// Each coil's κ: measured = κ · unit field in the reference IMU's frame, least squares per
/// cycle, then the mean and its standard error.
pub fn kappas(
    r: &RefInputs,
    sched: &Schedule,
    set: &Settings,
    log: &mut Vec<String>,
) -> anyhow::Result<Vec<KappaRow>> {
    let unit = unit_fields(r)?;
    let rc = plain_cycles(r.stream, sched, set);
    let mut rows = Vec::new();
    for (ci, coil) in r.coils.iter().enumerate() {
        let u = unit[ci];
        let uu = u.norm_squared();
        let ks: Vec<f64> = rc
            .iter()
            .filter(|c| c.coil == ci)
            .map(|c| Vector3::from(c.b).dot(&u) / uu)
            .collect();
        if ks.is_empty() {
            continue;
        }
        let n = ks.len() as f64;
        let k = ks.iter().sum::<f64>() / n;
        let sd = match ks.len() > 1 {
            true => (ks.iter().map(|x| (x - k).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt(),
            false => f64::NAN,
        };
        log.push(format!("milps-extract: coil {}: kappa {:.2} ± {:.2} mGs·m³ from {} cycles at {} (nominal {:.2})", coil.id, k, sd, ks.len(), r.tf.reference_imu.point, coil.kappa()));
        rows.push(KappaRow {
            coil: coil.id.clone(),
            kappa: k,
            sd,
            nominal: coil.kappa(),
            n: ks.len(),
        });
    }
    Ok(rows)
}
