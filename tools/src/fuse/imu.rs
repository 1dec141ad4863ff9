//! The mobile IMU stream and the barometric inputs, read and checked.

use anyhow::bail;
use nlos_core::dr::{self, ImuSlices};
use nlos_io::Table;
use std::borrow::Cow;
use std::path::Path;

use super::Ctx;
/// The mobile IMU's samples (reference clock, SI units).
pub struct Imu {
    /// times (s)
    pub t: Vec<f64>,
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
const BARO_COLUMNS: [&str; 2] = ["pressure", "temperature"];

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

/// What a scan of the mobile IMU keeps whole: the times, the barometer's columns (with `baro`),
/// and how many gaps were bridged.
pub struct Scanned {
    /// times (s)
    pub t: Vec<f64>,
    /// pressure (mbar), where logged and asked for
    pub pressure: Option<Vec<f64>>,
    /// temperature (°C), where logged and asked for
    pub temperature: Option<Vec<f64>>,
    /// intervals longer than 1.5 median intervals
    pub bridged: usize,
}

/// Read and check the mobile IMU a row group at a time (with `baro` its pressure and temperature
/// too, kept whole): every cell finite, times strictly increasing, no gap longer than
/// `max_gap`, no saturated sample, at least a window of rows. `each` gets every batch's samples.
pub fn scan_imu(
    path: &Path,
    cfg: &dr::DrConfig,
    baro: bool,
    mut each: impl FnMut(&ImuSlices),
) -> anyhow::Result<Scanned> {
    if !path.exists() {
        bail!(
            "{}: no such file (run `sync` first, or give --imu)",
            path.display()
        );
    }
    let have = nlos_io::columns::column_names(path)?;
    let mut names: Vec<String> = IMU_COLUMNS.iter().map(|s| s.to_string()).collect();
    if baro {
        names.extend(
            BARO_COLUMNS
                .iter()
                .filter(|c| have.iter().any(|h| h == *c))
                .map(|c| c.to_string()),
        );
    }
    let (has_p, has_temp) = (
        names.iter().any(|n| n == "pressure"),
        names.iter().any(|n| n == "temperature"),
    );
    // the whole columns kept are reserved once (not doubled past their length)
    let rows = nlos_io::columns::row_count(path)?.unwrap_or(0);
    let col = || Vec::with_capacity(rows);
    let mut out = Scanned {
        t: col(),
        pressure: has_p.then(col),
        temperature: has_temp.then(col),
        bridged: 0,
    };
    let mut checks = Checks {
        path,
        cfg,
        last_t: None,
    };
    // a failed check stops the reading; its error is the one reported
    let mut failed = None;
    let read = nlos_io::columns::for_each_row_batch(path, &names, |row0, c| {
        let imu = ImuSlices {
            t: &c[0],
            acc: [&c[1], &c[2], &c[3]],
            gyr: [&c[4], &c[5], &c[6]],
        };
        if let Err(e) = checks.batch(row0, &imu) {
            failed = Some(e);
            return Err(nlos_io::IoError::content(path, "stopped"));
        }
        out.t.extend_from_slice(&c[0]);
        let mut extra = c[7..].iter();
        for col in [&mut out.pressure, &mut out.temperature]
            .into_iter()
            .flatten()
        {
            col.extend_from_slice(extra.next().expect("asked for"));
        }
        each(&imu);
        Ok(())
    });
    if let Some(e) = failed {
        return Err(e);
    }
    read?;
    if out.t.len() < cfg.window.max(3) {
        bail!(
            "{}: {} rows, fewer than the window of {} samples",
            path.display(),
            out.t.len(),
            cfg.window
        );
    }
    let dt0 = dr::median_dt(&out.t);
    out.bridged = out.t.windows(2).filter(|w| w[1] - w[0] > 1.5 * dt0).count();
    Ok(out)
}

/// Read and check the mobile IMU whole ([`scan_imu`]'s checks).
pub fn read_imu(path: &Path, cfg: &dr::DrConfig, baro: bool) -> anyhow::Result<(Imu, usize)> {
    let (mut acc, mut gyr): ([Vec<f64>; 3], [Vec<f64>; 3]) = Default::default();
    let s = scan_imu(path, cfg, baro, |b| {
        for i in 0..3 {
            acc[i].extend_from_slice(b.acc[i]);
            gyr[i].extend_from_slice(b.gyr[i]);
        }
    })?;
    let imu = Imu {
        t: s.t,
        acc,
        gyr,
        pressure: s.pressure,
        temperature: s.temperature,
    };
    Ok((imu, s.bridged))
}

/// Linear interpolation of (t, v) at `at` (held at the ends).
fn interp(t: &[f64], v: &[f64], at: &[f64]) -> Vec<f64> {
    let mut j = 0;
    at.iter()
        .map(|&x| {
            if x <= t[0] {
                return v[0];
            }
            if x >= t[t.len() - 1] {
                return v[v.len() - 1];
            }
            while t[j + 1] < x {
                j += 1;
            }
            let f = (x - t[j]) / (t[j + 1] - t[j]);
            v[j] + f * (v[j + 1] - v[j])
        })
        .collect()
}

/// What the barometric height (5.47) needs (the mobile IMU's columns borrowed, not copied).
pub struct BaroData<'a> {
    /// the mobile IMU's pressure (mbar)
    pub p_mobile: &'a [f64],
    /// the reference pressure at the mobile times (mbar)
    pub p_ref: Vec<f64>,
    /// temperature (°C): the IMU's, else the campaign's
    pub temp_c: Cow<'a, [f64]>,
    /// the reference sensor's height (m)
    pub z_ref: f64,
}

/// The reference IMU's pressure (--ref, else synced/imu_ref.parquet) and the mobile one's.
pub fn load_baro<'a>(
    ctx: &Ctx,
    imu: &'a Imu,
    inputs: &mut Vec<String>,
) -> anyhow::Result<BaroData<'a>> {
    let (a, dir, imu_path, campaign) = (ctx.req, ctx.dir, ctx.imu_path, ctx.campaign);
    let ref_path = a
        .reference
        .clone()
        .unwrap_or_else(|| dir.join("synced/imu_ref.parquet"));
    if !ref_path.exists() {
        bail!(
            "--baro needs the reference IMU's pressure: {}: no such file",
            ref_path.display()
        );
    }
    let mut rt = Table::read_columns(&ref_path, &["t", "pressure"])?;
    let t_ref = rt.take_f64s("t")?;
    crate::check_increasing(&ref_path, &t_ref)?;
    let p_ref = rt.take_f64s("pressure")?;
    drop(rt);
    let p_mobile = imu.pressure.as_deref().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no column `pressure` (needed by --baro)",
            imu_path.display()
        )
    })?;
    let temp = match &imu.temperature {
        Some(t) => Cow::Borrowed(&t[..]),
        None => Cow::Owned(vec![campaign.config.environment.temperature_c; imu.t.len()]),
    };
    let z_ref = campaign.testfield.reference_position()?[2];
    inputs.push(ref_path.display().to_string());
    let p_ref = interp(&t_ref, &p_ref, &imu.t);
    Ok(BaroData {
        p_mobile,
        p_ref,
        temp_c: temp,
        z_ref,
    })
}
