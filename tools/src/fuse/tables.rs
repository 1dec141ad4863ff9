//! The tables fuse writes: the track, the extracted signals, the diagnostics per update.

use nlos_core::dr::{DrTrack, Signals};
use nlos_core::fusion::Diag;
use nlos_core::rotation::yaw_of;
use nlos_io::{Column, Table};

use super::imu::Imu;
/// The track: t, position, velocity, orientation, σ, yaw and (with `zupt`) the ZUPT flag.
pub fn track_table(tr: &DrTrack, every: usize, zupt: bool) -> Table {
    let idx: Vec<usize> = (0..tr.t.len()).step_by(every.max(1)).collect();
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
    if zupt {
        t.push(
            "zupt",
            Column::Bool(idx.iter().map(|&i| tr.flags[i].zupt).collect()),
        );
    }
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
