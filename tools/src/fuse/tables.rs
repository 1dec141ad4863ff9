//! The tables fuse writes: the track, the extracted signals, the diagnostics per update.

use nlos_core::dr::{DrRow, DrTrack, Signals};
use nlos_core::fusion::Diag;
use nlos_core::motion::State;
use nlos_core::rotation::yaw_of;
use nlos_core::store::Record;
use nlos_io::parts::write_in_parts;
use nlos_io::provenance::Provenance;
use nlos_io::spill::Spill;
use nlos_io::{Column, Table};
use std::path::Path;

use super::imu::Imu;

/// The track table's rows at some samples, as its columns: t, the ten states, σ of x, y, z, the
/// yaw and, where the track has the column, the ZUPT flags. Rows are pushed straight into the
/// columns (no other copy of a row group is made).
pub struct TrackPart {
    /// time, s
    t: Vec<f64>,
    /// x, y, z, vx, vy, vz, q0..q3
    x: [Vec<f64>; 10],
    /// σ of x, y, z, m
    sd: [Vec<f64>; 3],
    /// yaw of the orientation, rad
    yaw: Vec<f64>,
    /// the `zupt` column (none for strapdown)
    zupt: Option<Vec<bool>>,
}

/// The state columns' names, in the state's order.
const STATE_COLUMNS: [&str; 10] = ["x", "y", "z", "vx", "vy", "vz", "q0", "q1", "q2", "q3"];

impl TrackPart {
    /// An empty part with room for `n` rows, with the `zupt` column or without it.
    pub fn with_capacity(n: usize, zupt: bool) -> Self {
        let col = || Vec::with_capacity(n);
        TrackPart {
            t: col(),
            x: std::array::from_fn(|_| col()),
            sd: std::array::from_fn(|_| col()),
            yaw: col(),
            zupt: zupt.then(|| Vec::with_capacity(n)),
        }
    }

    /// One row (its ZUPT flag is dropped where the part has no `zupt` column).
    pub fn push(&mut self, t: f64, x: &State, sd: &[f64; 3], zupt: bool) {
        self.t.push(t);
        for (c, v) in self.x.iter_mut().zip(x.iter()) {
            c.push(*v);
        }
        for (c, v) in self.sd.iter_mut().zip(sd) {
            c.push(*v);
        }
        self.yaw.push(yaw_of(&nlos_core::motion::quat(x)));
        if let Some(z) = &mut self.zupt {
            z.push(zupt);
        }
    }

    /// Samples `idx` of the dead reckoning's track (with its ZUPT flags, or without the column).
    pub fn of_dr(tr: &DrTrack, idx: &[usize], zupt: bool) -> Self {
        let mut p = Self::with_capacity(idx.len(), zupt);
        for &i in idx {
            p.push(tr.t[i], &tr.x[i], &tr.sd[i], tr.flags[i].zupt);
        }
        p
    }

    /// Samples `idx` of the dead reckoning's rows in its store (with their ZUPT flags).
    pub fn of_dr_rows(rows: &mut Spill<DrRow>, idx: &[usize]) -> Result<Self, String> {
        let mut p = Self::with_capacity(idx.len(), true);
        each_stored_row(rows, idx, |r| p.push(r.t, &r.x, &r.sd, r.flags.zupt))?;
        Ok(p)
    }

    /// Samples `idx` of a Kalman track given as slices (its `zupt` column all false: no ZUPT
    /// flag ever zeroes the filter's velocity).
    pub fn of_slices(t: &[f64], x: &[State], sd: &[[f64; 3]], idx: &[usize]) -> Self {
        let mut p = Self::with_capacity(idx.len(), true);
        for &i in idx {
            p.push(t[i], &x[i], &sd[i], false);
        }
        p
    }

    /// Rows in the part.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// The rows as the track's table (the columns moved into it).
    pub fn into_table(self) -> Table {
        let mut t = Table::new().with("t", Column::F64(self.t));
        for (n, c) in STATE_COLUMNS.iter().zip(self.x) {
            t.push(n, Column::F64(c));
        }
        for (n, c) in ["sd_x", "sd_y", "sd_z"].iter().zip(self.sd) {
            t.push(n, Column::F64(c));
        }
        t.push("yaw", Column::F64(self.yaw));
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

/// Each row at samples `idx` (ascending) of a store, in order: where it lies when the stretch is
/// in memory, else read a stretch of at most 65 536 samples at a time into one buffer (so that
/// `--every` does not read the whole track at once).
pub fn each_stored_row<T: Record + Copy>(
    rows: &mut Spill<T>,
    idx: &[usize],
    mut each: impl FnMut(&T),
) -> Result<(), String> {
    let mut stretch = Vec::new();
    let mut rest = idx;
    while let Some(&a) = rest.first() {
        let n = rest.partition_point(|&i| i < a + 65_536);
        let b = rest[n - 1] + 1;
        let held = match rows.in_memory(a..b) {
            Some(rows) => rows,
            None => {
                rows.read_range_into(a..b, &mut stretch)?;
                &stretch[..]
            }
        };
        rest[..n].iter().for_each(|&i| each(&held[i - a]));
        rest = &rest[n..];
    }
    Ok(())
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
