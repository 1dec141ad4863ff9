//! The tables fuse writes: the track, the extracted signals, the diagnostics per update.

use nlos_core::dr::{DrTrack, Flags, Signals};
use nlos_core::fusion::Diag;
use nlos_core::motion::State;
use nlos_core::rotation::yaw_of;
use nlos_io::provenance::Provenance;
use nlos_io::table::write_in_parts;
use nlos_io::{Column, Table};
use std::path::Path;

use super::imu::Imu;
/// A track's rows as the filter or the dead reckoning left them (borrowed, not copied).
pub struct TrackRows<'a> {
    /// time, s
    pub t: &'a [f64],
    /// states
    pub x: &'a [State],
    /// σ of x, y, z, m
    pub sd: &'a [[f64; 3]],
    /// the `zupt` column
    pub zupt: Zupt<'a>,
}

/// Whether the track has a `zupt` column, and from what.
pub enum Zupt<'a> {
    /// no column (strapdown)
    Absent,
    /// the dead reckoning's flags
    Flags(&'a [Flags]),
    /// all false (the Kalman methods, whose velocity is never zeroed by a ZUPT flag)
    Never,
}

impl<'a> TrackRows<'a> {
    /// The dead reckoning's track (with its ZUPT flags, or without the column).
    pub fn of_dr(tr: &'a DrTrack, zupt: bool) -> Self {
        Self {
            t: &tr.t,
            x: &tr.x,
            sd: &tr.sd,
            zupt: match zupt {
                true => Zupt::Flags(&tr.flags),
                false => Zupt::Absent,
            },
        }
    }
}

/// Write the track (every `every`-th sample): t, position, velocity, orientation, σ, yaw and the
/// ZUPT flag, a row group at a time.
pub fn write_track(
    tr: &TrackRows,
    every: usize,
    path: &Path,
    prov: &Provenance,
) -> nlos_io::Result<()> {
    let every = every.max(1);
    let nrows = tr.t.len().div_ceil(every);
    write_in_parts(path, prov, nrows, |r| {
        let idx: Vec<usize> = r.map(|i| i * every).collect();
        track_part(tr, &idx)
    })
}

/// The track table's rows at samples `idx`.
fn track_part(tr: &TrackRows, idx: &[usize]) -> Table {
    let col = |f: &dyn Fn(usize) -> f64| Column::F64(idx.iter().map(|&i| f(i)).collect());
    let mut t = Table::new().with("t", col(&|i| tr.t[i]));
    for (j, n) in ["x", "y", "z", "vx", "vy", "vz", "q0", "q1", "q2", "q3"]
        .iter()
        .enumerate()
    {
        t.push(n, col(&|i| tr.x[i][j]));
    }
    for (j, n) in ["sd_x", "sd_y", "sd_z"].iter().enumerate() {
        t.push(n, col(&|i| tr.sd[i][j]));
    }
    t.push("yaw", col(&|i| yaw_of(&nlos_core::motion::quat(&tr.x[i]))));
    let zupt = match tr.zupt {
        Zupt::Absent => return t,
        Zupt::Flags(f) => idx.iter().map(|&i| f[i].zupt).collect(),
        Zupt::Never => vec![false; idx.len()],
    };
    t.push("zupt", Column::Bool(zupt));
    t
}

/// The extracted signals (--signals).
pub fn signals_table(imu: &Imu, sig: &Signals, tr: &DrTrack) -> Table {
    let f = |v: &[f64]| Column::F64(v.to_vec());
    let mut t = Table::new().with("t", f(&imu.t));
    let ax = ["x", "y", "z"];
    for i in 0..3 {
        t.push(&format!("gyr_{}_smooth", ax[i]), f(&sig.gyr[i].smooth));
        t.push(&format!("gyr_{}", ax[i]), f(&sig.gyr[i].extracted));
        t.push(&format!("var_gyr_{}", ax[i]), f(&sig.gyr[i].var));
    }
    for i in 0..3 {
        t.push(&format!("acc_{}_dyn", ax[i]), f(&sig.gravity.dynamic[i]));
        t.push(&format!("acc_{}_smooth", ax[i]), f(&sig.acc[i].smooth));
        t.push(&format!("acc_{}", ax[i]), f(&sig.acc[i].extracted));
        t.push(&format!("var_acc_{}", ax[i]), f(&sig.acc_raw_var[i]));
    }
    t.push("tilt_roll", f(&sig.gravity.roll));
    t.push("tilt_pitch", f(&sig.gravity.pitch));
    t.push("level", Column::Bool(sig.gravity.level.clone()));
    t.push(
        "zupt",
        Column::Bool(tr.flags.iter().map(|f| f.zupt).collect()),
    );
    t.push(
        "curve",
        Column::Bool(tr.flags.iter().map(|f| f.curve).collect()),
    );
    t.push(
        "slope",
        Column::Bool(tr.flags.iter().map(|f| f.slope).collect()),
    );
    t.push("z_baro", f(&tr.z_baro));
    t
}

/// The diagnostics per update (the `-diag.csv` beside the track).
pub fn diag_table(dg: &[Diag]) -> Table {
    let num = |f: &dyn Fn(&Diag) -> f64| Column::F64(dg.iter().map(f).collect());
    let count = |f: &dyn Fn(&Diag) -> usize| Column::I64(dg.iter().map(|d| f(d) as i64).collect());
    Table::new()
        .with("t", num(&|d| d.t))
        .with(
            "kind",
            Column::Str(dg.iter().map(|d| d.kind.to_string()).collect()),
        )
        .with("n_obs", count(&|d| d.n_obs))
        .with("n_innov_rejected", count(&|d| d.n_innov_rejected))
        .with("n_chi2_rejected", count(&|d| d.n_chi2_rejected))
        .with(
            "rejected",
            Column::Bool(dg.iter().map(|d| d.rejected).collect()),
        )
        .with("nis", num(&|d| d.nis))
        .with("dof", count(&|d| d.dof))
        .with("obs_share", num(&|d| d.obs_share))
        .with("p_failure", num(&|d| d.p_failure))
        .with("iterations", count(&|d| d.iterations))
        .with("max_innovation", num(&|d| d.max_innov))
        .with("t_scale", num(&|d| d.t_scale))
        .with(
            "lock",
            Column::Str(dg.iter().map(|d| d.lock.name().to_string()).collect()),
        )
}
