//! The mobile IMU stream and the barometric inputs, read and checked.

use anyhow::bail;
use nlos_core::dr::{self, ImuSlices};
use nlos_io::Table;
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
    /// Free everything but the times (the filter reads nothing else once the signals and the
    /// barometric heights are made).
    pub fn keep_times(&mut self) {
        self.acc = Default::default();
        self.gyr = Default::default();
        self.pressure = None;
        self.temperature = None;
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

/// Read and check the mobile IMU (with `baro` its pressure and temperature too): every cell
/// finite, times strictly increasing, no gap longer than `max_gap`, no saturated sample.
pub fn read_imu(path: &Path, cfg: &dr::DrConfig, baro: bool) -> anyhow::Result<(Imu, usize)> {
    if !path.exists() {
        bail!(
            "{}: no such file (run `sync` first, or give --imu)",
            path.display()
        );
    }
    let wanted: Vec<&str> = match baro {
        true => IMU_COLUMNS.iter().chain(&BARO_COLUMNS).copied().collect(),
        false => IMU_COLUMNS.to_vec(),
    };
    // each column moved out of the table: memory holds the stream once
    let mut tab = Table::read_columns(path, &wanted)?;
    let t = tab.take_f64s("t")?;
    if t.len() < cfg.window.max(3) {
        bail!(
            "{}: {} rows, fewer than the window of {} samples",
            path.display(),
            t.len(),
            cfg.window
        );
    }
    crate::check_increasing(path, &t)?;
    let acc = [
        tab.take_f64s("acc_x")?,
        tab.take_f64s("acc_y")?,
        tab.take_f64s("acc_z")?,
    ];
    let gyr = [
        tab.take_f64s("gyr_x")?,
        tab.take_f64s("gyr_y")?,
        tab.take_f64s("gyr_z")?,
    ];
    let dt0 = dr::median_dt(&t);
    let mut bridged = 0;
    for i in 1..t.len() {
        let d = t[i] - t[i - 1];
        if d > cfg.max_gap_s {
            bail!(
                "{}: row {}: a gap of {:.3} s in the IMU stream after t = {:.3} s (longer than dr.max_gap_s = {} s)",
                path.display(),
                i + 1,
                d,
                t[i - 1],
                cfg.max_gap_s
            );
        }
        if d > 1.5 * dt0 {
            bridged += 1;
        }
    }
    let sat = |v: &[f64], range: f64, name: &str| -> anyhow::Result<()> {
        if let Some(i) = v.iter().position(|x| x.abs() >= 0.999 * range) {
            bail!(
                "{}: row {}, column `{name}`: {} is at the sensor's range ±{} (saturated) at t = {:.3} s",
                path.display(),
                i + 1,
                v[i],
                range,
                t[i]
            );
        }
        Ok(())
    };
    for (i, n) in ["acc_x", "acc_y", "acc_z"].iter().enumerate() {
        sat(&acc[i], cfg.acc_range_mps2, n)?;
    }
    for (i, n) in ["gyr_x", "gyr_y", "gyr_z"].iter().enumerate() {
        sat(&gyr[i], cfg.gyr_range_dps.to_radians(), n)?;
    }
    let pressure = match tab.has("pressure") {
        true => Some(tab.take_f64s("pressure")?),
        false => None,
    };
    let temperature = match tab.has("temperature") {
        true => Some(tab.take_f64s("temperature")?),
        false => None,
    };
    Ok((
        Imu {
            t,
            acc,
            gyr,
            pressure,
            temperature,
        },
        bridged,
    ))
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

/// What the barometric height (5.47) needs.
pub struct BaroData {
    /// the mobile IMU's pressure (mbar)
    pub p_mobile: Vec<f64>,
    /// the reference pressure at the mobile times (mbar)
    pub p_ref: Vec<f64>,
    /// temperature (°C)
    pub temp_c: Vec<f64>,
    /// the reference sensor's height (m)
    pub z_ref: f64,
}

/// The reference IMU's pressure (--ref, else synced/imu_ref.parquet) and the mobile one's.
pub fn load_baro(ctx: &Ctx, imu: &Imu, inputs: &mut Vec<String>) -> anyhow::Result<BaroData> {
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
    let rt = Table::read_columns(&ref_path, &["t", "pressure"])?;
    let t_ref = rt.f64s("t")?;
    crate::check_increasing(&ref_path, &t_ref)?;
    let p_ref = rt.f64s("pressure")?;
    let p_mobile = imu.pressure.clone().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no column `pressure` (needed by --baro)",
            imu_path.display()
        )
    })?;
    let temp = imu
        .temperature
        .clone()
        .unwrap_or_else(|| vec![campaign.config.environment.temperature_c; imu.t.len()]);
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
