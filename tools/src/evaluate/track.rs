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
    let t = Table::read_columns(
        path,
        &[
            "t", "x", "y", "z", "q0", "q1", "q2", "q3", "sd_x", "sd_y", "sd_z",
        ],
    )?;
    let num = |c: &str| -> anyhow::Result<Vec<f64>> { Ok(t.f64s_with_nan(c)?) };
    let time = t.f64s("t")?;
    crate::check_increasing(path, &time)?;
    if time.is_empty() {
        bail!("{}: the track has no rows", path.display());
    }
    let (x, y, z) = (num("x")?, num("y")?, num("z")?);
    let pos = (0..time.len())
        .map(|i| Vector3::new(x[i], y[i], z[i]))
        .collect();
    let q = if ["q0", "q1", "q2", "q3"].iter().all(|c| t.has(c)) {
        let q: Vec<Vec<f64>> = ["q0", "q1", "q2", "q3"]
            .iter()
            .map(|c| num(c))
            .collect::<anyhow::Result<_>>()?;
        Some(
            (0..time.len())
                .map(|i| Vector4::new(q[0][i], q[1][i], q[2][i], q[3][i]))
                .collect(),
        )
    } else {
        None
    };
    let sd = if ["sd_x", "sd_y", "sd_z"].iter().all(|c| t.has(c)) {
        let s = [num("sd_x")?, num("sd_y")?, num("sd_z")?];
        Some(
            (0..time.len())
                .map(|i| [s[0][i], s[1][i], s[2][i]])
                .collect(),
        )
    } else {
        None
    };
    Ok(TrackFile {
        track: Track { t: time, pos, q },
        metadata: t.metadata.clone(),
        sd,
    })
}
