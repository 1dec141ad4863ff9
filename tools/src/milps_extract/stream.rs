//! A magnetometer stream read onto the reference clock: the reference IMU's whole; the mobile
//! IMU's a row group at a time through the hard-iron offset, the gyro's white noise and the
//! derotation, so that memory holds the times and the derotated field, never the rates.

use anyhow::{bail, Context};
use nlos_core::milps::{Derotation, Schedule, WhiteNoise};
use nlos_io::row_groups::{Cells, RowBatch, RowGroups};
use std::path::Path;

use super::options::{ClockMap, GyroNoise, HardIron};

/// The samples of one IMU's magnetometer (mGs): times on the reference clock and the three
/// axes (for the mobile IMU with --method derotate: derotated).
pub struct MagStream {
    /// reference-clock times, s
    pub t: Vec<f64>,
    /// the three magnetometer axes
    pub mag: [Vec<f64>; 3],
}

const MAG: [&str; 3] = ["mag_x", "mag_y", "mag_z"];
const GYR: [&str; 3] = ["gyr_x", "gyr_y", "gyr_z"];

/// Read t (mapped onto the reference clock) and the magnetometer whole; t must increase
/// strictly. NaN samples are allowed: the slots that hold them are skipped and reported.
pub fn read_mag(path: &Path, clk: ClockMap) -> anyhow::Result<MagStream> {
    let t = read_times(path, clk)?;
    Ok(MagStream {
        mag: read_axes(path, t.len())?,
        t,
    })
}

/// The magnetometer's three columns of a stream of `rows` rows, a row group at a time.
fn read_axes(path: &Path, rows: usize) -> anyhow::Result<[Vec<f64>; 3]> {
    let mut mag: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(rows));
    for b in RowGroups::open(path, &MAG, &[Cells::NanAllowed; 3])? {
        for (all, part) in mag.iter_mut().zip(b?.columns) {
            all.extend(part);
        }
    }
    Ok(mag)
}

/// The times, checked (finite, strictly increasing, at least two) and mapped.
fn read_times(path: &Path, clk: ClockMap) -> anyhow::Result<Vec<f64>> {
    let mut t = Vec::new();
    let mut order = crate::Increasing::default();
    for b in RowGroups::open(path, &["t"], &[Cells::Finite])? {
        let b = b?;
        order.batch(path, b.row0, &b.columns[0])?;
        t.extend(b.columns[0].iter().map(|&x| clk.apply(x)));
    }
    if t.len() < 2 {
        bail!("{}: fewer than two rows", path.display());
    }
    Ok(t)
}

/// How the mobile stream is prepared before its cycles are extracted.
pub struct Prepare<'a> {
    /// the schedule to derotate with (`None`: --method trend, no rotation compensation)
    pub derotate: Option<&'a Schedule>,
    /// --hard-iron
    pub hard_iron: HardIron,
    /// --gyro-noise
    pub gyro_noise: GyroNoise,
}

/// The mobile stream, prepared, and the derotation's rate noise (rad/s per sample and axis;
/// `None` without derotation or when left out).
pub struct Prepared {
    /// times and (derotated) field
    pub stream: MagStream,
    /// the rate noise the derotation's variance is added with
    pub sigma: Option<[f64; 3]>,
}

/// The mobile IMU's stream: the hard-iron offset removed (given, or x and y from a sphere fit
/// in a pass of its own), the rates' white noise estimated and the field derotated as the row
/// groups are read.
pub fn read_prepared(
    path: &Path,
    clk: ClockMap,
    p: &Prepare,
    log: &mut Vec<String>,
) -> anyhow::Result<Prepared> {
    let t = read_times(path, clk)?;
    let Some(sched) = p.derotate else {
        if p.hard_iron != HardIron::None {
            bail!("--hard-iron {}: needs --method derotate (without rotation compensation a constant offset cancels in the cycles)", p.hard_iron);
        }
        let mag = read_axes(path, t.len())?;
        return Ok(Prepared {
            stream: MagStream { t, mag },
            sigma: None,
        });
    };
    let have = nlos_io::columns::column_names(path)?;
    if let Some(g) = GYR.iter().find(|g| !have.iter().any(|h| h == *g)) {
        // a bad field cell is named first, as when the columns are read together
        read_axes(path, 0)?;
        bail!("{}: no column `{g}`: --method derotate needs the stream's gyro; --method trend does without", path.display());
    }
    let offset = hard_iron_offset(path, p.hard_iron, log)?;
    // windows of 1 s for the white noise
    let dt = nlos_core::dr::median_dt(&t);
    let w = (1.0 / dt.max(1e-6)).round() as usize;
    let mut noise = [0, 1, 2].map(|_| WhiteNoise::new(w));
    let mut rot = Derotation::new(sched);
    let mut mag: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(t.len()));
    let names: Vec<&str> = MAG.iter().chain(&GYR).copied().collect();
    let mut row = 0;
    for b in RowGroups::open(path, &names, &[Cells::NanAllowed; 6])? {
        let RowBatch { columns: mut c, .. } = b?;
        let n = c[0].len();
        for (ax, h) in offset.iter().enumerate() {
            c[ax].iter_mut().for_each(|m| *m -= h);
        }
        for ax in 0..3 {
            noise[ax].push(&c[3 + ax]);
        }
        rot.push(
            &t[row..row + n],
            [&c[3], &c[4], &c[5]],
            [&c[0], &c[1], &c[2]],
        );
        rot.drain_into(&mut mag);
        row += n;
    }
    rot.finish();
    rot.drain_into(&mut mag);
    let sigma = gyro_sigma(noise, p.gyro_noise, log);
    Ok(Prepared {
        stream: MagStream { t, mag },
        sigma,
    })
}

/// The hard-iron offset to subtract: none, given, or x and y from a sphere fit over the whole
/// field (z, which a platform turning about z cannot show, stays 0).
fn hard_iron_offset(path: &Path, h: HardIron, log: &mut Vec<String>) -> anyhow::Result<[f64; 3]> {
    match h {
        HardIron::None => Ok([0.0; 3]),
        HardIron::Fixed(v) => Ok(v),
        HardIron::Auto => {
            let mag = read_axes(path, 0)?;
            let f = nlos_core::milps::hard_iron_fit([&mag[0], &mag[1], &mag[2]]).with_context(|| {
                format!("{}: --hard-iron auto: the sphere fit failed (too few finite samples, or the platform did not turn)", path.display())
            })?;
            log.push(format!(
                "milps-extract: hard-iron offset x {:.2} ± {:.2}, y {:.2} ± {:.2} mGs (z not fitted), sphere radius {:.1} mGs, rms {:.2} mGs from {} samples",
                f.offset[0], f.sd[0], f.offset[1], f.sd[1], f.radius, f.rms, f.used
            ));
            Ok(f.offset)
        }
    }
}

/// The derotation's rate noise from the rates' white noise (or given, or left out).
fn gyro_sigma(est: [WhiteNoise; 3], noise: GyroNoise, log: &mut Vec<String>) -> Option<[f64; 3]> {
    match noise {
        GyroNoise::None => None,
        GyroNoise::Fixed(v) => Some(v),
        GyroNoise::Auto => {
            let est = est.map(WhiteNoise::finish);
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
