//! Reading `synced/uwb.csv` (CONTRACT.md) with tag and sensor ids resolved against the campaign.

use anyhow::bail;
use nalgebra::Vector3;
use nlos_core::campaign::CampaignConfig;
use nlos_core::testfield::TestField;
use nlos_io::Table;
use std::path::Path;

/// One row of `synced/uwb.csv` with tag and sensor resolved to indices.
pub struct Reading {
    /// time, s (reference clock)
    pub t: f64,
    /// Ubisense slot
    pub slot: i64,
    /// tag index (campaign order)
    pub tag: usize,
    /// sensor index (test-field order)
    pub sensor: usize,
    /// AoA azimuth, rad
    pub az: f64,
    /// AoA elevation, rad
    pub el: f64,
    /// TDoA reference sensor index and range difference, m
    pub tdoa: Option<(usize, f64)>,
}

/// A row of `uwb.csv` that cannot be used, and why (one line naming file, row and column).
#[derive(Debug, Clone)]
pub struct BadRow {
    /// data row, 0-based
    pub row: usize,
    /// the message
    pub message: String,
}

/// Read `uwb.csv` ([`read_uwb_rows`]), refusing the first bad row.
pub fn read_uwb(path: &Path, tags: &[String], sensors: &[String]) -> anyhow::Result<Vec<Reading>> {
    let (rows, bad) = read_uwb_rows(path, tags, sensors, false)?;
    match bad.first() {
        Some(b) => bail!("{}", b.message),
        None => Ok(rows),
    }
}

/// Read `uwb.csv` (synced, with `t`; or raw, without it, where `t` is NaN): every row names a
/// known tag and sensor, a TDoA reference other than its own sensor, an azimuth in [−π, π] and
/// an elevation in [−π/2, π/2]. Rows that break one of these are returned apart (all of them
/// when `keep_going`, else the first); a malformed cell or rows out of slot order are an error.
pub fn read_uwb_rows(
    path: &Path,
    tags: &[String],
    sensors: &[String],
    keep_going: bool,
) -> anyhow::Result<(Vec<Reading>, Vec<BadRow>)> {
    if !path.exists() {
        bail!(
            "{}: no such file (run `sync` first, or give --uwb)",
            path.display()
        );
    }
    check_uwb_rows(path, &Table::read(path)?, tags, sensors, keep_going)
}

/// [`read_uwb_rows`] on a table already read from `path` (named in the messages).
pub fn check_uwb_rows(
    path: &Path,
    tab: &Table,
    tags: &[String],
    sensors: &[String],
    keep_going: bool,
) -> anyhow::Result<(Vec<Reading>, Vec<BadRow>)> {
    let slot = tab.i64s("slot")?;
    let t = match tab.has("t") {
        true => tab.f64s("t")?,
        false => vec![f64::NAN; slot.len()],
    };
    let tag = tab.strs("tag")?;
    let sensor = tab.strs("sensor")?;
    let az = tab.f64s("azimuth")?;
    let el = tab.f64s("elevation")?;
    let tref = tab.opt_strs("tdoa_ref")?;
    let td = tab.opt_f64s("tdoa")?;
    let ids = Ids {
        path,
        tags,
        sensors,
    };
    let mut out = Vec::with_capacity(t.len());
    let mut bad = Vec::new();
    for i in 0..slot.len() {
        if i > 0 && slot[i] < slot[i - 1] {
            bail!(
                "{}: {} is before {} (rows must be in slot order)",
                ids.at(i, "slot"),
                slot[i],
                slot[i - 1]
            );
        }
        let row = RawRow {
            tag: &tag[i],
            sensor: &sensor[i],
            az: az[i],
            el: el[i],
            tdoa_ref: tref[i].as_deref(),
            tdoa: td[i],
        };
        match ids.reading(i, &row) {
            Ok(r) => out.push(Reading {
                t: t[i],
                slot: slot[i],
                ..r
            }),
            Err(message) => {
                bad.push(BadRow { row: i, message });
                if !keep_going {
                    break;
                }
            }
        }
    }
    Ok((out, bad))
}

/// The cells of one row of `uwb.csv` as read.
struct RawRow<'a> {
    tag: &'a str,
    sensor: &'a str,
    az: f64,
    el: f64,
    tdoa_ref: Option<&'a str>,
    tdoa: Option<f64>,
}

/// The ids a campaign knows, for checking the rows of one file.
struct Ids<'a> {
    path: &'a Path,
    tags: &'a [String],
    sensors: &'a [String],
}

impl Ids<'_> {
    fn at(&self, row: usize, col: &str) -> String {
        format!("{}: row {}, column `{col}`", self.path.display(), row + 1)
    }

    fn find(&self, list: &[String], v: &str, row: usize, col: &str) -> Result<usize, String> {
        list.iter().position(|x| x == v).ok_or_else(|| {
            let known = crate::clip(&list.join(", "), 80);
            format!(
                "{}: unknown {col} `{}` (the campaign has {known})",
                self.at(row, col),
                crate::clip(v, 24)
            )
        })
    }

    /// One row checked; `t` and `slot` are left for the caller.
    fn reading(&self, i: usize, r: &RawRow) -> Result<Reading, String> {
        use std::f64::consts::{FRAC_PI_2, PI};
        let tag = self.find(self.tags, r.tag, i, "tag")?;
        let sensor = self.find(self.sensors, r.sensor, i, "sensor")?;
        if !(-PI..=PI).contains(&r.az) {
            return Err(format!(
                "{}: {} rad is outside [−π, π]",
                self.at(i, "azimuth"),
                crate::num(r.az)
            ));
        }
        if !(-FRAC_PI_2..=FRAC_PI_2).contains(&r.el) {
            return Err(format!(
                "{}: {} rad is outside [−π/2, π/2]",
                self.at(i, "elevation"),
                crate::num(r.el)
            ));
        }
        let tdoa = match (r.tdoa_ref.map(str::trim).filter(|s| !s.is_empty()), r.tdoa) {
            (Some(rf), Some(v)) => {
                let k = self.find(self.sensors, rf, i, "tdoa_ref")?;
                if k == sensor {
                    return Err(format!(
                        "{}: `{rf}` is the row's own sensor (a range difference needs two sensors)",
                        self.at(i, "tdoa_ref")
                    ));
                }
                Some((k, v))
            }
            (None, None) => None,
            _ => {
                return Err(format!(
                    "{}: row {}: `tdoa_ref` and `tdoa` must be given together",
                    self.path.display(),
                    i + 1
                ))
            }
        };
        Ok(Reading {
            t: f64::NAN,
            slot: 0,
            tag,
            sensor,
            az: r.az,
            el: r.el,
            tdoa,
        })
    }
}

/// The campaign's tag ids and its test field's sensor ids.
pub fn campaign_ids(cfg: &CampaignConfig, tf: &TestField) -> (Vec<String>, Vec<String>) {
    let tags = cfg.platform.tags.iter().map(|t| t.id.clone()).collect();
    let ids = tf.uwb_sensors.iter().map(|s| s.id.clone()).collect();
    (tags, ids)
}

/// Read `uwb.csv` against the campaign's tags and its test field's sensors ([`read_uwb`]).
pub fn read_campaign_uwb(
    path: &Path,
    cfg: &CampaignConfig,
    tf: &TestField,
) -> anyhow::Result<Vec<Reading>> {
    let (tags, ids) = campaign_ids(cfg, tf);
    read_uwb(path, &tags, &ids)
}

/// The tags' lever arms (body frame, m), in the campaign's tag order.
pub fn tag_levers(cfg: &CampaignConfig) -> Vec<Vector3<f64>> {
    cfg.platform
        .tags
        .iter()
        .map(|t| Vector3::from(t.lever_m))
        .collect()
}
