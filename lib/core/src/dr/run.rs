//! The dead reckoning over a whole recording, the plain strapdown integration, and the position NEES.

use super::config::DrConfig;
use super::signals::{ImuSlices, Signals};
use super::state::{BaroInput, DrTrack, Flags, Start};
use super::track_rows::{run_rows, BaroFix, BaroPicker, DrRow, DrRun};

use crate::inertial::baro_height;
use crate::motion::{Cov, State};
use crate::rotation::{quat_from_rotvec, quat_mul, quat_normalize, rot_matrix};
use crate::G0;
use nalgebra::Vector3;

/// Run the dead reckoning (5.22) with the covariance (5.52) over the processed signals, with the
/// modifications of 5.3.2 as configured ([`run_rows`] over the whole recording, the heights made
/// from `baro` and fused as [`BaroPicker`] chooses them). `progress` is called with the sample
/// index now and then.
pub fn run(
    sig: &Signals,
    t: &[f64],
    start: &Start,
    cfg: &DrConfig,
    baro: Option<&BaroInput>,
    mut progress: impl FnMut(usize),
) -> DrTrack {
    let m = t.len();
    let mut out = DrTrack {
        t: t.to_vec(),
        x: Vec::with_capacity(m),
        sd: Vec::with_capacity(m),
        flags: Vec::with_capacity(m),
        z_baro: vec![f64::NAN; m],
        cov_end: Cov::zeros(),
    };
    if m == 0 {
        return out;
    }
    let mut fixes = Vec::new();
    if let Some(b) = baro {
        let p = &cfg.baro;
        out.z_baro = baro_height(
            b.p_mobile, b.p_ref, b.temp_c, p.window, p.nu, p.p0_mbar, b.z_ref,
        );
        let mut pick = BaroPicker::new(p.interval_s);
        fixes = t
            .iter()
            .zip(&out.z_baro)
            .filter(|&(&t, &z)| pick.take(t, z))
            .map(|(&t, &z)| BaroFix { t, z })
            .collect();
    }
    let r = DrRun {
        t,
        dt: super::median_dt(t),
        start,
        cfg,
        fixes: &fixes,
    };
    let (mut x, mut sd, mut flags) = (
        Vec::with_capacity(m),
        Vec::with_capacity(m),
        Vec::with_capacity(m),
    );
    let mut keep = |row: &DrRow| {
        x.push(row.x);
        sd.push(row.sd);
        flags.push(row.flags);
    };
    out.cov_end = run_rows(&r, &mut { sig }, &mut keep, &mut progress);
    (out.x, out.sd, out.flags) = (x, sd, flags);
    out
}

/// Plain strapdown integration of the raw signals (no smoothing, no extraction, no
/// modifications): `q ∘ exp(ω Δt)`, `v += (R(q)·a − g_local)·Δt`, `p += v·Δt`. The baseline that
/// shows what the seed's processing buys.
pub fn strapdown(imu: &ImuSlices, start: &Start) -> DrTrack {
    let m = imu.t.len();
    let mut out = DrTrack {
        t: imu.t.to_vec(),
        z_baro: vec![f64::NAN; m],
        ..Default::default()
    };
    let mut p = start.pos;
    let mut v = start.vel;
    let mut q = quat_normalize(&start.q);
    let g = Vector3::new(0.0, 0.0, G0);
    for k in 0..m {
        if k > 0 {
            let dt = imu.t[k] - imu.t[k - 1];
            let w = Vector3::new(imu.gyr[0][k], imu.gyr[1][k], imu.gyr[2][k]);
            let a = Vector3::new(imu.acc[0][k], imu.acc[1][k], imu.acc[2][k]);
            let al = rot_matrix(&q) * a - g;
            p += v * dt + al * (0.5 * dt * dt);
            v += al * dt;
            q = quat_normalize(&quat_mul(&q, &quat_from_rotvec(&(w * dt))));
        }
        let mut x = State::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&p);
        x.fixed_rows_mut::<3>(3).copy_from(&v);
        x.fixed_rows_mut::<4>(6).copy_from(&q);
        out.x.push(x);
        out.sd.push([f64::NAN; 3]);
        out.flags.push(Flags::default());
    }
    out
}

/// Normalised estimation error squared of the position, `(Δp)ᵀ Σ_pp⁻¹ Δp` with the diagonal σ of
/// the track (what the output file carries), per axis set: returns (NEES_xy, NEES_z).
pub fn nees_diag(err: &Vector3<f64>, sd: &[f64; 3]) -> (f64, f64) {
    let xy = (err[0] / sd[0]).powi(2) + (err[1] / sd[1]).powi(2);
    let z = (err[2] / sd[2]).powi(2);
    (xy, z)
}
