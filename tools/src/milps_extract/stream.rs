//! A magnetometer stream (and its gyro), read onto the reference clock; the hard-iron offset
//! and the gyro's white noise that the derotation needs.

use anyhow::{bail, Context};
use nlos_io::Table;
use std::path::Path;

use super::options::{ClockMap, GyroNoise, HardIron};

/// The samples of one IMU's magnetometer (mGs) and, where asked for, its gyro (rad/s).
pub struct MagStream {
    /// reference-clock times, s
    pub t: Vec<f64>,
    /// the three magnetometer axes
    pub mag: [Vec<f64>; 3],
    /// the rates on the same rows
    pub gyr: Option<[Vec<f64>; 3]>,
}

/// Read t (mapped onto the reference clock), the magnetometer and, with `gyro`, the rates; t
/// must increase strictly. NaN samples are allowed: the slots that hold them are skipped and
/// reported.
pub fn read_mag(path: &Path, clk: ClockMap, gyro: bool) -> anyhow::Result<MagStream> {
    let mut t = Table::read_columns(
        path,
        &["t", "mag_x", "mag_y", "mag_z", "gyr_x", "gyr_y", "gyr_z"],
    )?;
    let time = t.f64s("t")?;
    if time.len() < 2 {
        bail!("{}: fewer than two rows", path.display());
    }
    crate::check_increasing(path, &time)?;
    // each column taken out of the table, not copied (10-hour recordings)
    let mag = [
        t.take_f64s_with_nan("mag_x")?,
        t.take_f64s_with_nan("mag_y")?,
        t.take_f64s_with_nan("mag_z")?,
    ];
    let gyr = if gyro {
        let mut col = |c: &str| {
            t.take_f64s_with_nan(c)
                .context("--method derotate needs the stream's gyro; --method trend does without")
        };
        Some([col("gyr_x")?, col("gyr_y")?, col("gyr_z")?])
    } else {
        None
    };
    let t = time.iter().map(|&x| clk.apply(x)).collect();
    Ok(MagStream { t, mag, gyr })
}

/// Subtract the hard-iron offset (given, or x and y from a sphere fit; z, which a platform
/// turning about z cannot show, stays 0). Needs the derotation: without rotation compensation a
/// constant offset cancels in the cycles.
pub fn remove_hard_iron(
    s: &mut MagStream,
    h: HardIron,
    path: &Path,
    log: &mut Vec<String>,
) -> anyhow::Result<()> {
    if h == HardIron::None {
        return Ok(());
    }
    if s.gyr.is_none() {
        bail!("--hard-iron {h}: needs --method derotate (without rotation compensation a constant offset cancels in the cycles)");
    }
    let offset = match h {
        HardIron::Fixed(v) => v,
        _ => {
            let f = nlos_core::milps::hard_iron_fit([&s.mag[0], &s.mag[1], &s.mag[2]]).with_context(|| {
                format!("{}: --hard-iron auto: the sphere fit failed (too few finite samples, or the platform did not turn)", path.display())
            })?;
            log.push(format!(
                "milps-extract: hard-iron offset x {:.2} ± {:.2}, y {:.2} ± {:.2} mGs (z not fitted), sphere radius {:.1} mGs, rms {:.2} mGs from {} samples",
                f.offset[0], f.sd[0], f.offset[1], f.sd[1], f.radius, f.rms, f.used
            ));
            f.offset
        }
    };
    for (ax, h) in offset.iter().enumerate() {
        for m in s.mag[ax].iter_mut() {
            *m -= h;
        }
    }
    Ok(())
}

/// The derotation's rate noise, rad/s per sample and axis (`None` without gyro or when left out).
pub fn gyro_sigma(s: &MagStream, noise: GyroNoise, log: &mut Vec<String>) -> Option<[f64; 3]> {
    let g = s.gyr.as_ref()?;
    match noise {
        GyroNoise::None => None,
        GyroNoise::Fixed(v) => Some(v),
        GyroNoise::Auto => {
            // windows of 1 s
            let dt = nlos_core::dr::median_dt(&s.t);
            let w = (1.0 / dt.max(1e-6)).round() as usize;
            let est = [0, 1, 2].map(|ax| nlos_core::milps::white_noise_sigma(&g[ax], w));
            if est.iter().any(|e| e.is_none()) {
                log.push("milps-extract: warning: --gyro-noise auto needs a second of gyro samples without a NaN; the derotation's noise is left out where it cannot be estimated".into());
            }
            let est = est.map(|e| e.unwrap_or(0.0));
            log.push(format!(
                "milps-extract: gyro white noise (auto) x {:.3}, y {:.3}, z {:.3} °/s per sample",
                est[0].to_degrees(),
                est[1].to_degrees(),
                est[2].to_degrees()
            ));
            Some(est)
        }
    }
}
