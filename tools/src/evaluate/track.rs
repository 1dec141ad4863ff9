//! Reading a track file: t, x, y, z, optionally the orientation and the σ per axis.

use anyhow::bail;
use nalgebra::{Vector3, Vector4};
use nlos_core::eval::Track;
use nlos_io::Table;
use std::path::Path;

/// A track with what its file says about it.
pub struct TrackFile {
    /// times, positions and (if the file has q0..q3) orientations
    pub track: Track,
    /// the Parquet key-value metadata (`nlos.method` names the method)
    pub metadata: Vec<(String, String)>,
    /// σ of x, y, z per sample (sd_x, sd_y, sd_z), where the track carries them
    pub sd: Option<Vec<[f64; 3]>>,
}

/// Read a track table: t, x, y, z and optionally q0..q3 and sd_x, sd_y, sd_z. NaN and empty
/// cells are kept as NaN (counted, and reported per crossing); text is an error.
pub fn read_track(path: &Path) -> anyhow::Result<TrackFile> {
    let mut t = Table::read_columns(
        path,
        &[
            "t", "x", "y", "z", "q0", "q1", "q2", "q3", "sd_x", "sd_y", "sd_z",
        ],
    )?;
    let time = t.f64s("t")?;
    crate::check_increasing(path, &time)?;
    if time.is_empty() {
        bail!("{}: the track has no rows", path.display());
    }
    // each group of columns taken out of the table and dropped once joined (10-hour tracks)
    let pos = take_joined(&mut t, ["x", "y", "z"], Need::Required)?
        .map(|c| {
            (0..time.len())
                .map(|i| Vector3::new(c[0][i], c[1][i], c[2][i]))
                .collect()
        })
        .expect("x, y and z are read");
    let q = take_joined(&mut t, ["q0", "q1", "q2", "q3"], Need::Optional)?.map(|c| {
        (0..time.len())
            .map(|i| Vector4::new(c[0][i], c[1][i], c[2][i], c[3][i]))
            .collect()
    });
    let sd = take_joined(&mut t, ["sd_x", "sd_y", "sd_z"], Need::Optional)?.map(|c| {
        (0..time.len())
            .map(|i| [c[0][i], c[1][i], c[2][i]])
            .collect()
    });
    Ok(TrackFile {
        track: Track { t: time, pos, q },
        metadata: t.metadata.clone(),
        sd,
    })
}

/// Whether a track must have a group of columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Need {
    /// a missing one is an error
    Required,
    /// a missing one leaves the group out
    Optional,
}

/// The columns `names` taken out of the table (NaN and empty cells as NaN); `None` when an
/// optional group lacks one of them.
fn take_joined<const N: usize>(
    t: &mut Table,
    names: [&str; N],
    need: Need,
) -> anyhow::Result<Option<[Vec<f64>; N]>> {
    if need == Need::Optional && !names.iter().all(|c| t.has(c)) {
        return Ok(None);
    }
    let mut cols: [Vec<f64>; N] = std::array::from_fn(|_| Vec::new());
    for (c, name) in cols.iter_mut().zip(names) {
        *c = t.take_f64s_with_nan(name)?;
    }
    Ok(Some(cols))
}
