//! The mobile IMU stream and the barometric inputs, read and checked.

use anyhow::bail;
use nlos_core::dr::{self, ImuSlices};
use std::path::Path;

/// The mobile IMU's samples (reference clock, SI units).
pub struct Imu {
    /// times (s)
    pub t: Vec<f64>,
    /// their median interval ([`dr::median_dt`]), s: selected once for every step that counts in it
    pub dt0: f64,
    /// specific force (m/s²)
    pub acc: [Vec<f64>; 3],
    /// rates (rad/s)
    pub gyr: [Vec<f64>; 3],
    /// pressure (mbar), where logged
    pub pressure: Option<Vec<f64>>,
    /// temperature (°C), where logged
    pub temperature: Option<Vec<f64>>,
}

impl Imu {
    /// Free the accelerations and rates (the prediction reads nothing of them once the signals
    /// are made; the barometer's columns stay for its heights).
    pub fn drop_motion(&mut self) {
        self.acc = Default::default();
        self.gyr = Default::default();
    }

    /// The samples as the dead reckoning takes them.
    pub fn slices(&self) -> ImuSlices<'_> {
        ImuSlices {
            t: &self.t,
            acc: [&self.acc[0], &self.acc[1], &self.acc[2]],
            gyr: [&self.gyr[0], &self.gyr[1], &self.gyr[2]],
        }
    }
}

/// The mobile IMU's columns dead reckoning reads (the magnetometer's stay on disk).
const IMU_COLUMNS: [&str; 7] = ["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"];
/// … and the barometer's, read with `baro` only.
pub(super) const BARO_COLUMNS: [&str; 2] = ["pressure", "temperature"];

/// The checks of the mobile IMU's rows, carried from batch to batch.
struct Checks<'a> {
    path: &'a Path,
    cfg: &'a dr::DrConfig,
    last_t: Option<f64>,
}

impl Checks<'_> {
    /// Times strictly increasing, no gap longer than `max_gap`, no saturated sample, in rows
    /// `row0..` (`imu`'s slices).
    fn batch(&mut self, row0: usize, imu: &ImuSlices) -> anyhow::Result<()> {
        let (path, cfg) = (self.path, self.cfg);
        for (i, &t) in imu.t.iter().enumerate() {
            if let Some(t0) = self.last_t {
                if t <= t0 {
                    return Err(crate::not_after(path, row0 + i, t, t0));
                }
                let d = t - t0;
                if d > cfg.max_gap_s {
                    bail!(
                        "{}: row {}: a gap of {:.3} s in the IMU stream after t = {:.3} s (longer than dr.max_gap_s = {} s)",
                        path.display(),
                        row0 + i + 1,
                        d,
                        t0,
                        cfg.max_gap_s
                    );
                }
            }
            self.last_t = Some(t);
        }
        let sat = |v: &[f64], range: f64, name: &str| -> anyhow::Result<()> {
            if let Some(i) = v.iter().position(|x| x.abs() >= 0.999 * range) {
                bail!(
                    "{}: row {}, column `{name}`: {} is at the sensor's range ±{} (saturated) at t = {:.3} s",
                    path.display(),
                    row0 + i + 1,
                    v[i],
                    range,
                    imu.t[i]
                );
            }
            Ok(())
        };
        for (i, n) in ["acc_x", "acc_y", "acc_z"].iter().enumerate() {
            sat(imu.acc[i], cfg.acc_range_mps2, n)?;
        }
        for (i, n) in ["gyr_x", "gyr_y", "gyr_z"].iter().enumerate() {
            sat(imu.gyr[i], cfg.gyr_range_dps.to_radians(), n)?;
        }
        Ok(())
    }
}

/// What a scan of the mobile IMU keeps whole: the times, and how many gaps were bridged.
pub struct Scanned {
    /// times (s)
    pub t: Vec<f64>,
    /// their median interval ([`dr::median_dt`]), s
    pub dt0: f64,
    /// intervals longer than 1.5 median intervals
    pub bridged: usize,
}

/// One row group of the mobile IMU.
pub struct ImuBatch<'a> {
    /// the samples
    pub imu: ImuSlices<'a>,
    /// pressure (mbar), where logged and asked for
    pub pressure: Option<&'a [f64]>,
    /// temperature (°C), where logged and asked for
    pub temperature: Option<&'a [f64]>,
}

/// Read and check the mobile IMU a row group at a time (with `baro` its pressure and temperature
/// too, where logged): every cell finite, times strictly increasing, no gap longer than
/// `max_gap`, no saturated sample, at least a window of rows. `each` gets every row group.
pub fn scan_imu(
    path: &Path,
    cfg: &dr::DrConfig,
    baro: bool,
    mut each: impl FnMut(&ImuBatch) -> anyhow::Result<()>,
) -> anyhow::Result<Scanned> {
    // the times are reserved once (not doubled past their length)
    let rows = match path.exists() {
        true => nlos_io::columns::row_count(path)?.unwrap_or(0),
        false => 0,
    };
    let mut out = Scanned {
        t: Vec::with_capacity(rows),
        dt0: 0.0,
        bridged: 0,
    };
    let mut checks = Checks {
        path,
        cfg,
        last_t: None,
    };
    read_batches(path, baro, |batch| {
        checks.batch(out.t.len(), &batch.imu)?;
        each(batch)?;
        out.t.extend_from_slice(batch.imu.t);
        Ok(())
    })?;
    if out.t.len() < cfg.window.max(3) {
        bail!(
            "{}: {} rows, fewer than the window of {} samples",
            path.display(),
            out.t.len(),
            cfg.window
        );
    }
    out.dt0 = dr::median_dt(&out.t);
    let dt0 = out.dt0;
    out.bridged = out.t.windows(2).filter(|w| w[1] - w[0] > 1.5 * dt0).count();
    Ok(out)
}

/// The mobile IMU's file must exist: where it does not, `sync` has not run.
pub fn require(path: &Path) -> anyhow::Result<()> {
    if !path.exists() {
        bail!(
            "{}: no such file (run `sync` first, or give --imu)",
            path.display()
        );
    }
    Ok(())
}

/// The mobile IMU's row groups as they are (every cell finite, nothing else checked: a file
/// [`scan_imu`] passed is read again with this).
pub fn read_batches(
    path: &Path,
    baro: bool,
    mut each: impl FnMut(&ImuBatch) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    require(path)?;
    let have = nlos_io::columns::column_names(path)?;
    let mut names: Vec<String> = IMU_COLUMNS.iter().map(|s| s.to_string()).collect();
    let mut extra = [None, None];
    for (i, c) in BARO_COLUMNS.iter().enumerate() {
        if baro && have.iter().any(|h| h == c) {
            extra[i] = Some(names.len());
            names.push(c.to_string());
        }
    }
    crate::for_each_row_batch(path, &names, |_, c| {
        each(&ImuBatch {
            imu: ImuSlices {
                t: &c[0],
                acc: [&c[1], &c[2], &c[3]],
                gyr: [&c[4], &c[5], &c[6]],
            },
            pressure: extra[0].map(|i| &c[i][..]),
            temperature: extra[1].map(|i| &c[i][..]),
        })
    })
}

/// Read and check the mobile IMU whole ([`scan_imu`]'s checks).
pub fn read_imu(path: &Path, cfg: &dr::DrConfig, baro: bool) -> anyhow::Result<(Imu, usize)> {
    let (mut acc, mut gyr): ([Vec<f64>; 3], [Vec<f64>; 3]) = Default::default();
    let (mut pressure, mut temperature) = (None::<Vec<f64>>, None::<Vec<f64>>);
    let s = scan_imu(path, cfg, baro, |b| {
        for i in 0..3 {
            acc[i].extend_from_slice(b.imu.acc[i]);
            gyr[i].extend_from_slice(b.imu.gyr[i]);
        }
        for (whole, part) in [
            (&mut pressure, b.pressure),
            (&mut temperature, b.temperature),
        ] {
            if let Some(p) = part {
                whole.get_or_insert_with(Vec::new).extend_from_slice(p);
            }
        }
        Ok(())
    })?;
    let imu = Imu {
        t: s.t,
        dt0: s.dt0,
        acc,
        gyr,
        pressure,
        temperature,
    };
    Ok((imu, s.bridged))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch<'a>(t: &'a [f64], z: &'a [f64]) -> ImuSlices<'a> {
        ImuSlices {
            t,
            acc: [z, z, z],
            gyr: [z, z, z],
        }
    }

    fn fresh(cfg: &dr::DrConfig) -> Checks<'_> {
        Checks {
            path: Path::new("imu.parquet"),
            cfg,
            last_t: None,
        }
    }

    #[test]
    fn the_checks_carry_from_one_row_group_to_the_next() {
        let cfg = dr::DrConfig::default();
        let z = [0.0; 3];
        let mut c = fresh(&cfg);
        c.batch(0, &batch(&[0.0, 0.005, 0.010], &z)).unwrap();
        // the next group starts at or before the last time: its first row is named
        let e = c.batch(3, &batch(&[0.010, 0.015, 0.020], &z)).unwrap_err();
        assert!(e.to_string().contains("row 4, column `t`"), "{e}");
        let mut c = fresh(&cfg);
        c.batch(0, &batch(&[0.0, 0.005, 0.010], &z)).unwrap();
        let e = c.batch(3, &batch(&[9.0, 9.005, 9.010], &z)).unwrap_err();
        assert!(e.to_string().contains("row 4: a gap of 8.990 s"), "{e}");
        // a saturated sample in the second group is named by its row in the file
        let mut c = fresh(&cfg);
        c.batch(0, &batch(&[0.0, 0.005, 0.010], &z)).unwrap();
        let big = [0.0, 1e6, 0.0];
        let e = c
            .batch(3, &batch(&[0.015, 0.020, 0.025], &big))
            .unwrap_err();
        assert!(e.to_string().contains("row 5, column `acc_x`"), "{e}");
    }
}
