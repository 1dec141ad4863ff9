//! The barometric height's inputs (seed 5.3.2.4): the reference IMU's pressure, read once; for
//! the whole-recording dead reckoning (--signals, --plot) the mobile IMU's columns whole
//! ([`load_baro`]), otherwise the heights made as the mobile IMU is read, a row group at a time,
//! and kept only once per interval (`obs.baro_interval_s`, for dr `dr.baro.interval_s`) as
//! events ([`BaroFeed`]).

use anyhow::bail;
use nlos_core::dr::BaroPicker;
use nlos_core::fusion::Event;
use nlos_core::inertial::BaroHeights;
use nlos_io::Table;
use std::borrow::Cow;
use std::path::PathBuf;

use super::imu::Imu;
use super::Request;

/// The reference sensor's pressure and where it stands.
pub struct BaroRef {
    /// the reference IMU's file
    pub path: PathBuf,
    /// its times (s, reference clock) and pressure (mbar)
    t: Vec<f64>,
    p: Vec<f64>,
    /// the reference sensor's height (m)
    pub z_ref: f64,
    /// the campaign's temperature (°C), where the mobile IMU logs none
    temp_c: f64,
}

impl BaroRef {
    /// --ref, else the campaign's synced/imu_ref.parquet.
    pub fn load(req: &Request, campaign: &nlos_io::config::Campaign) -> anyhow::Result<Self> {
        let path = req
            .reference
            .clone()
            .unwrap_or_else(|| req.campaign.join("synced/imu_ref.parquet"));
        if !path.exists() {
            bail!(
                "--baro needs the reference IMU's pressure: {}: no such file",
                path.display()
            );
        }
        let mut rt = Table::read_columns(&path, &["t", "pressure"])?;
        let t = rt.take_f64s("t")?;
        crate::check_increasing(&path, &t)?;
        let p = rt.take_f64s("pressure")?;
        Ok(Self {
            path,
            t,
            p,
            z_ref: campaign.testfield.reference_position()?[2],
            temp_c: campaign.config.environment.temperature_c,
        })
    }

    /// The reference pressure at `x`, interpolated linearly (held at the ends); `j` is a
    /// cursor that only moves forwards (the times asked for increase).
    fn at(&self, x: f64, j: &mut usize) -> f64 {
        let (t, v) = (&self.t, &self.p);
        if x <= t[0] {
            return v[0];
        }
        if x >= t[t.len() - 1] {
            return v[v.len() - 1];
        }
        while t[*j + 1] < x {
            *j += 1;
        }
        let f = (x - t[*j]) / (t[*j + 1] - t[*j]);
        v[*j] + f * (v[*j + 1] - v[*j])
    }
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

/// The mobile IMU's pressure (whole) and the reference's at its times.
pub fn load_baro<'a>(
    r: &BaroRef,
    imu: &'a Imu,
    imu_path: &std::path::Path,
) -> anyhow::Result<BaroData<'a>> {
    let p_mobile = imu
        .pressure
        .as_deref()
        .ok_or_else(|| no_pressure(imu_path))?;
    let temp = match &imu.temperature {
        Some(t) => Cow::Borrowed(&t[..]),
        None => Cow::Owned(vec![r.temp_c; imu.t.len()]),
    };
    let mut j = 0;
    let p_ref = imu.t.iter().map(|&x| r.at(x, &mut j)).collect();
    Ok(BaroData {
        p_mobile,
        p_ref,
        temp_c: temp,
        z_ref: r.z_ref,
    })
}

fn no_pressure(imu_path: &std::path::Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: no column `pressure` (needed by --baro)",
        imu_path.display()
    )
}

/// The barometric heights as events, made a row group at a time: one every `interval` s.
pub struct BaroFeed<'a> {
    r: &'a BaroRef,
    heights: BaroHeights,
    /// which heights are kept
    pick: BaroPicker,
    /// the reference's interpolation cursor
    j: usize,
    /// the times of the samples whose height is still to come
    waiting: std::collections::VecDeque<f64>,
    z: Vec<f64>,
    /// the kept heights
    pub events: Vec<Event>,
}

impl<'a> BaroFeed<'a> {
    /// The heights with `cfg`'s LMS filter, one kept every `interval` s.
    pub fn new(r: &'a BaroRef, cfg: &nlos_core::dr::BaroConfig, interval: f64) -> Self {
        Self {
            r,
            heights: BaroHeights::new(cfg.window, cfg.nu, cfg.p0_mbar, r.z_ref),
            pick: BaroPicker::new(interval),
            j: 0,
            waiting: Default::default(),
            z: Vec::new(),
            events: Vec::new(),
        }
    }

    /// The next samples: times, pressures, temperatures (None: the campaign's).
    pub fn batch(
        &mut self,
        t: &[f64],
        pressure: Option<&[f64]>,
        temperature: Option<&[f64]>,
        imu_path: &std::path::Path,
    ) -> anyhow::Result<()> {
        let p = pressure.ok_or_else(|| no_pressure(imu_path))?;
        for (k, &tk) in t.iter().enumerate() {
            let temp = temperature.map_or(self.r.temp_c, |c| c[k]);
            let p_ref = self.r.at(tk, &mut self.j);
            self.heights.push(p[k], p_ref, temp, &mut self.z);
            self.waiting.push_back(tk);
            self.keep();
        }
        Ok(())
    }

    /// The events, once every sample is in.
    pub fn finish(mut self) -> Vec<Event> {
        self.heights.finish(&mut self.z);
        self.keep();
        self.events
    }

    /// Heights given out: kept where one is due ([`BaroPicker`], as the dead reckoning keeps them).
    fn keep(&mut self) {
        for z in self.z.drain(..) {
            let tk = self.waiting.pop_front().expect("a time per height");
            if self.pick.take(tk, z) {
                self.events.push(Event::Baro { t: tk, z });
            }
        }
    }
}
