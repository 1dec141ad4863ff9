//! baselines.parquet: r (4.43) and Σ_rr (4.44)–(4.46) where the adjustment ran, NaN (and
//! accepted = false) otherwise.

use nlos_core::baseline::{Solution, Status};
use nlos_io::{Column, Table};

use super::epochs::Epoch;

fn s(e: &Epoch) -> &Solution {
    e.sol.as_ref().expect("an adjusted epoch")
}

/// The table of every epoch.
pub fn baselines_table(epochs: &[Epoch]) -> Table {
    let valid = |e: &Epoch| matches!(e.status, Status::Ok | Status::Rejected);
    let f = |g: &dyn Fn(&Epoch) -> f64| -> Column {
        Column::F64(
            epochs
                .iter()
                .map(|e| if valid(e) { g(e) } else { f64::NAN })
                .collect(),
        )
    };
    let count = |g: &dyn Fn(&Solution) -> usize| {
        Column::I64(
            epochs
                .iter()
                .map(|e| e.sol.as_ref().map_or(0, |s| g(s) as i64))
                .collect(),
        )
    };
    let mut tab = Table::new().with("t", Column::F64(epochs.iter().map(|e| e.t).collect()));
    tab.push("rx", f(&|e| s(e).r[0]));
    tab.push("ry", f(&|e| s(e).r[1]));
    tab.push("rz", f(&|e| s(e).r[2]));
    let cov = [
        ("c_xx", (0, 0)),
        ("c_xy", (0, 1)),
        ("c_xz", (0, 2)),
        ("c_yy", (1, 1)),
        ("c_yz", (1, 2)),
        ("c_zz", (2, 2)),
    ];
    for (n, (i, j)) in cov {
        tab.push(n, f(&|e| s(e).sigma_rr[(i, j)]));
    }
    tab.push("sigma0_sq", f(&|e| s(e).sigma0_sq));
    tab.push(
        "accepted",
        Column::Bool(epochs.iter().map(|e| e.status == Status::Ok).collect()),
    );
    tab.push(
        "status",
        Column::Str(epochs.iter().map(|e| e.status.name().to_string()).collect()),
    );
    tab.push("yaw", f(&|e| s(e).r[1].atan2(s(e).r[0])));
    tab.push("omega", f(&|e| s(e).omega));
    tab.push("dof", count(&|s| s.dof));
    tab.push("n_obs", count(&|s| s.n_obs));
    tab.push("iterations", count(&|s| s.iterations));
    tab
}

/// How many epochs ended with each status.
pub struct StatusCounts {
    /// accepted
    pub ok: usize,
    /// rejected by χ²
    pub rejected: usize,
    /// a tag without readings
    pub missing_tag: usize,
    /// too few readings
    pub too_few: usize,
    /// singular normal equations
    pub singular: usize,
    /// not converged
    pub not_converged: usize,
}

impl StatusCounts {
    /// Count the epochs.
    pub fn of(epochs: &[Epoch]) -> Self {
        let count = |st: Status| epochs.iter().filter(|e| e.status == st).count();
        StatusCounts {
            ok: count(Status::Ok),
            rejected: count(Status::Rejected),
            missing_tag: count(Status::MissingTag),
            too_few: count(Status::TooFew),
            singular: count(Status::Singular),
            not_converged: count(Status::NotConverged),
        }
    }
}
