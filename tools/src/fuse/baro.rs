//! The barometric height's inputs (seed 5.3.2.4): the reference IMU's pressure, read a row group
//! at a time as the mobile IMU's times reach it; for
//! the whole-recording dead reckoning (--signals, --plot) the mobile IMU's columns whole
//! ([`load_baro`]), otherwise the heights made as the mobile IMU is read, a row group at a time,
//! and kept only once per interval (`obs.baro_interval_s`, for dr `dr.baro.interval_s`) as
//! events ([`BaroFeed`]).

use anyhow::bail;
use nlos_core::dr::BaroPicker;
use nlos_core::fusion::Event;
use nlos_core::inertial::BaroHeights;
use nlos_io::row_groups::{Cells, RowGroups};
use std::borrow::Cow;
use std::path::PathBuf;

use super::imu::Imu;
use super::kept_baro::BaroKey;
use super::Request;

/// The reference sensor's pressure file and where it stands.
pub struct BaroRef {
    /// the reference IMU's file
    pub path: PathBuf,
    /// the reference sensor's height (m)
    pub z_ref: f64,
    /// the campaign's temperature (°C), where the mobile IMU logs none
    temp_c: f64,
}

/// The reference file's columns.
const REF_COLUMNS: [&str; 2] = ["t", "pressure"];

impl BaroRef {
    /// --ref, else the campaign's synced/imu_ref.parquet (its columns there, and rows).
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
        let r = Self {
            path,
            z_ref: campaign.testfield.reference_position()?[2],
            temp_c: campaign.config.environment.temperature_c,
        };
        r.pressure()?;
        Ok(r)
    }

    /// What the heights of the mobile IMU at `imu` with `cfg`, one kept every `interval` s,
    /// depend on ([`KeptBaro`](super::kept_baro::KeptBaro)).
    pub fn key<'a>(
        &'a self,
        imu: &'a std::path::Path,
        cfg: &nlos_core::dr::BaroConfig,
        interval: f64,
    ) -> BaroKey<'a> {
        BaroKey {
            imu,
            reference: &self.path,
            settings: format!("{cfg:?}|{interval:?}|{:?}|{:?}", self.z_ref, self.temp_c),
        }
    }

    /// A cursor over the reference pressure, read a row group at a time.
    fn pressure(&self) -> anyhow::Result<RefPressure> {
        let groups = RowGroups::open(&self.path, &REF_COLUMNS, &[Cells::Finite; 2])?;
        if groups.rows() == 0 {
            bail!("{}: no rows (the reference pressure)", self.path.display());
        }
        Ok(RefPressure {
            path: self.path.clone(),
            groups,
            order: crate::Increasing::default(),
            t: Vec::new(),
            p: Vec::new(),
            base: 0,
            j: 0,
            ended: false,
            first: None,
        })
    }
}

/// How many samples before the cursor may stay before they are dropped.
const SLACK: usize = 1 << 16;

/// The reference pressure at increasing times: what linear interpolation over the whole file
/// gives (held at its ends), with the samples from the cursor on in memory.
struct RefPressure {
    path: PathBuf,
    groups: RowGroups,
    order: crate::Increasing,
    /// samples base.. of the file
    t: Vec<f64>,
    p: Vec<f64>,
    base: usize,
    /// the interpolation's lower sample (from the file's start); it only moves forwards
    j: usize,
    ended: bool,
    /// the first sample
    first: Option<(f64, f64)>,
}

impl RefPressure {
    /// The reference pressure at `x` (the times asked for do not decrease).
    fn at(&mut self, x: f64) -> anyhow::Result<f64> {
        // a sample after x, or the end
        while !self.ended && self.t.last().is_none_or(|&l| l <= x) {
            self.read_batch()?;
        }
        let (t0, v0) = self.first.expect("the file has rows");
        if x <= t0 {
            return Ok(v0);
        }
        let last = self.t.len() - 1;
        if self.ended && x >= self.t[last] {
            return Ok(self.p[last]);
        }
        let b = self.base;
        while self.t[self.j + 1 - b] < x {
            self.j += 1;
        }
        let (k, t, v) = (self.j - b, &self.t, &self.p);
        let f = (x - t[k]) / (t[k + 1] - t[k]);
        let out = v[k] + f * (v[k + 1] - v[k]);
        if k > SLACK {
            self.t.drain(..k);
            self.p.drain(..k);
            self.base += k;
        }
        Ok(out)
    }

    fn read_batch(&mut self) -> anyhow::Result<()> {
        match self.groups.next() {
            None => self.ended = true,
            Some(b) => {
                let b = b?;
                let [t, p]: [Vec<f64>; 2] = b.columns.try_into().expect("two columns");
                self.order.batch(&self.path, b.row0, &t)?;
                self.first = self
                    .first
                    .or(t.first().zip(p.first()).map(|(a, b)| (*a, *b)));
                self.t.extend(t);
                self.p.extend(p);
            }
        }
        Ok(())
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
    let mut cursor = r.pressure()?;
    let p_ref = imu
        .t
        .iter()
        .map(|&x| cursor.at(x))
        .collect::<anyhow::Result<_>>()?;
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
pub struct BaroFeed {
    /// the campaign's temperature (where the mobile IMU logs none)
    temp_c: f64,
    pressure: RefPressure,
    heights: BaroHeights,
    /// which heights are kept
    pick: BaroPicker,
    /// the times of the samples whose height is still to come
    waiting: std::collections::VecDeque<f64>,
    z: Vec<f64>,
    /// the kept heights
    pub events: Vec<Event>,
}

impl BaroFeed {
    /// The heights with `cfg`'s LMS filter, one kept every `interval` s.
    pub fn new(
        r: &BaroRef,
        cfg: &nlos_core::dr::BaroConfig,
        interval: f64,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            temp_c: r.temp_c,
            pressure: r.pressure()?,
            heights: BaroHeights::new(cfg.window, cfg.nu, cfg.p0_mbar, r.z_ref),
            pick: BaroPicker::new(interval),
            waiting: Default::default(),
            z: Vec::new(),
            events: Vec::new(),
        })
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
            let temp = temperature.map_or(self.temp_c, |c| c[k]);
            let p_ref = self.pressure.at(tk)?;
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
