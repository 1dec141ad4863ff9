//! The tables fuse writes: the track, the extracted signals, the diagnostics per update.

use nlos_core::dr::{DrRow, DrTrack, Signals};
use nlos_core::fusion::{Diag, TrackRow};
use nlos_core::motion::State;
use nlos_core::rotation::yaw_of;
use nlos_core::store::Record;
use nlos_io::parts::write_in_parts;
use nlos_io::provenance::Provenance;
use nlos_io::spill::Spill;
use nlos_io::{Column, Table};
use std::path::Path;

use super::imu::Imu;

/// The track table's rows at some samples: times, states, σ and, where the track has the
/// column, the ZUPT flags.
#[derive(Default)]
pub struct TrackPart {
    /// time, s
    pub t: Vec<f64>,
    /// states
    pub x: Vec<State>,
    /// σ of x, y, z, m
    pub sd: Vec<[f64; 3]>,
    /// the `zupt` column (none for strapdown)
    pub zupt: Option<Vec<bool>>,
}

impl TrackPart {
    /// Samples `idx` of the dead reckoning's track (with its ZUPT flags, or without the column).
    pub fn of_dr(tr: &DrTrack, idx: &[usize], zupt: bool) -> Self {
        TrackPart {
            zupt: zupt.then(|| idx.iter().map(|&i| tr.flags[i].zupt).collect()),
            ..Self::of_slices(&tr.t, &tr.x, &tr.sd, idx)
        }
    }

    /// Rows of the dead reckoning read back from its store (with their ZUPT flags).
    pub fn of_dr_rows(rows: &[DrRow]) -> Self {
        TrackPart {
            t: rows.iter().map(|r| r.t).collect(),
            x: rows.iter().map(|r| r.x).collect(),
            sd: rows.iter().map(|r| r.sd).collect(),
            zupt: Some(rows.iter().map(|r| r.flags.zupt).collect()),
        }
    }

    /// Samples `idx` of a Kalman track given as slices (its `zupt` column all false: no ZUPT
    /// flag ever zeroes the filter's velocity).
    pub fn of_slices(t: &[f64], x: &[State], sd: &[[f64; 3]], idx: &[usize]) -> Self {
        TrackPart {
            t: idx.iter().map(|&i| t[i]).collect(),
            x: idx.iter().map(|&i| x[i]).collect(),
            sd: idx.iter().map(|&i| sd[i]).collect(),
            zupt: Some(vec![false; idx.len()]),
        }
    }

    /// The Kalman filter's rows (its `zupt` column all false).
    pub fn of_rows(rows: impl Iterator<Item = TrackRow>) -> Self {
        let mut p = TrackPart::default();
        for r in rows {
            p.t.push(r.t);
            p.x.push(r.x);
            p.sd.push(r.sd);
        }
        p.zupt = Some(vec![false; p.t.len()]);
        p
    }

    /// The rows as the track's table (the times and flags moved into it).
    fn into_table(self) -> Table {
        let n = self.t.len();
        let col = |f: &dyn Fn(usize) -> f64| Column::F64((0..n).map(f).collect());
        let mut t = Table::new().with("t", Column::F64(self.t));
        for (j, n) in ["x", "y", "z", "vx", "vy", "vz", "q0", "q1", "q2", "q3"]
            .iter()
            .enumerate()
        {
            t.push(n, col(&|i| self.x[i][j]));
        }
        for (j, n) in ["sd_x", "sd_y", "sd_z"].iter().enumerate() {
            t.push(n, col(&|i| self.sd[i][j]));
        }
        t.push(
            "yaw",
            col(&|i| yaw_of(&nlos_core::motion::quat(&self.x[i]))),
        );
        if let Some(z) = self.zupt {
            t.push("zupt", Column::Bool(z));
        }
        t
    }
}

/// Write a track of `samples` samples (every `every`-th): t, position, velocity, orientation,
/// σ, yaw and the ZUPT flag, a row group at a time, each from `part(samples)`.
pub fn write_track(
    samples: usize,
    every: usize,
    path: &Path,
    prov: &Provenance,
    mut part: impl FnMut(&[usize]) -> nlos_io::Result<TrackPart>,
) -> nlos_io::Result<()> {
    let every = every.max(1);
    write_in_parts(path, prov, samples.div_ceil(every), |r| {
        let idx: Vec<usize> = r.map(|i| i * every).collect();
        Ok(part(&idx)?.into_table())
    })
}

/// The rows at samples `idx` (ascending) of a store, read a stretch of at most 65 536 samples at
/// a time (so that `--every` does not read the whole track at once).
pub fn stored_rows<T: Record + Copy>(rows: &mut Spill<T>, idx: &[usize]) -> Result<Vec<T>, String> {
    let mut got = Vec::with_capacity(idx.len());
    let mut rest = idx;
    while let Some(&a) = rest.first() {
        let n = rest.partition_point(|&i| i < a + 65_536);
        let b = rest[n - 1] + 1;
        let stretch = rows.read_range(a..b)?;
        got.extend(rest[..n].iter().map(|&i| stretch[i - a]));
        rest = &rest[n..];
    }
    Ok(got)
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
