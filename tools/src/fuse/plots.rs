//! Plots of the extracted signals (--plot).

use nlos_core::dr::{DrTrack, Signals};
use nlos_plot::TimeSeries;
use std::path::{Path, PathBuf};

use super::imu::Imu;
/// `FILE.png` → `FILE-suffix.png`.
pub fn sibling(p: &Path, suffix: &str) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = p
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "png".into());
    p.with_file_name(format!("{stem}-{suffix}.{ext}"))
}

/// The rates, accelerations and heights of a dead-reckoning run.
pub fn plots(paths: &[PathBuf; 3], imu: &Imu, sig: &Signals, tr: &DrTrack) -> anyhow::Result<()> {
    let t = &imu.t;
    let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<f64>>();
    let rates = TimeSeries {
        title: "z-rate: raw, moving average (5.3) and extracted peaks (5.2.1)".into(),
        x_label: "t (s, reference clock)".into(),
        y_label: "°/s".into(),
        series: vec![
            ("raw".into(), t.clone(), deg(&imu.gyr[2])),
            ("moving average".into(), t.clone(), deg(&sig.gyr[2].smooth)),
            ("extracted".into(), t.clone(), deg(&sig.gyr[2].extracted)),
        ],
        y_from_zero: false,
        colors: vec![7, 0, 1],
    };
    nlos_plot::save(&paths[0], (1400, 500), &rates)?;
    let acc = TimeSeries {
        title: "x-acceleration minus g_body (5.13), moving average and extracted peaks".into(),
        x_label: "t (s, reference clock)".into(),
        y_label: "m/s²".into(),
        series: vec![
            (
                "dynamic, raw".into(),
                t.clone(),
                sig.gravity.dynamic[0].clone(),
            ),
            (
                "moving average".into(),
                t.clone(),
                sig.acc[0].smooth.clone(),
            ),
            ("extracted".into(), t.clone(), sig.acc[0].extracted.clone()),
        ],
        y_from_zero: false,
        colors: vec![7, 0, 1],
    };
    nlos_plot::save(&paths[1], (1400, 500), &acc)?;
    let mut series = vec![(
        "dead reckoning".to_string(),
        tr.t.clone(),
        tr.x.iter().map(|x| x[2]).collect::<Vec<f64>>(),
    )];
    if tr.z_baro.iter().any(|v| v.is_finite()) {
        series.push(("barometric (5.47)".into(), tr.t.clone(), tr.z_baro.clone()));
    }
    let n = series.len();
    let height = TimeSeries {
        title: "height".into(),
        x_label: "t (s, reference clock)".into(),
        y_label: "z (m)".into(),
        series,
        y_from_zero: false,
        colors: (0..n).collect(),
    };
    nlos_plot::save(&paths[2], (1400, 500), &height)?;
    Ok(())
}
