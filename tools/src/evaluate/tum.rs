//! TUM trajectory files for evo: each track, and the truth at the track's times.

use anyhow::Context;
use nlos_core::eval::{no_rotation, tum_line, Track};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Where one track's TUM files go (staged paths).
pub struct TumFiles {
    /// the track's file
    pub track: PathBuf,
    /// the truth's file at the track's times, when the campaign has a truth
    pub truth: Option<PathBuf>,
}

/// Write a track's TUM file and, with a truth, the truth at the same times (rows the truth
/// does not cover, and rows holding NaN, are left out of both).
pub fn write_tum(track: &Track, truth: Option<&Track>, files: &TumFiles) -> anyhow::Result<()> {
    let mut s = String::new();
    let mut s_truth = String::new();
    for i in 0..track.t.len() {
        let q = track.q.as_ref().map(|q| q[i]).unwrap_or_else(no_rotation);
        if track.pos[i].iter().any(|v| !v.is_finite()) {
            continue;
        }
        if let Some(tr) = truth {
            let Ok((p, qt)) = tr.at(track.t[i]) else {
                continue;
            };
            let qt = qt.unwrap_or_else(no_rotation);
            writeln!(s_truth, "{}", tum_line(track.t[i], &p, &qt)).unwrap();
        }
        writeln!(s, "{}", tum_line(track.t[i], &track.pos[i], &q)).unwrap();
    }
    std::fs::write(&files.track, &s).with_context(|| files.track.display().to_string())?;
    if let Some(p) = &files.truth {
        std::fs::write(p, &s_truth).with_context(|| p.display().to_string())?;
    }
    Ok(())
}
