//! Which topic holds which stream: `--topics FILE.toml` and the flags that override it.

use super::ros2::MsgKind;
use serde::Deserialize;
use std::path::Path;

/// The mobile IMU's four topics.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MobileTopics {
    /// sensor_msgs/msg/Imu
    pub imu: Option<String>,
    /// sensor_msgs/msg/MagneticField
    pub mag: Option<String>,
    /// sensor_msgs/msg/FluidPressure
    pub pressure: Option<String>,
    /// sensor_msgs/msg/Temperature
    pub temperature: Option<String>,
}

/// The reference IMU's three topics (no Imu message: it logs field, pressure and temperature).
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReferenceTopics {
    /// sensor_msgs/msg/MagneticField
    pub mag: Option<String>,
    /// sensor_msgs/msg/FluidPressure
    pub pressure: Option<String>,
    /// sensor_msgs/msg/Temperature
    pub temperature: Option<String>,
}

/// The mapping file: `[mobile]` and, optionally, `[reference]`.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TopicMap {
    /// the mobile IMU (raw/imu_mobile)
    #[serde(default)]
    pub mobile: MobileTopics,
    /// the static reference IMU (raw/imu_ref)
    #[serde(default)]
    pub reference: ReferenceTopics,
}

/// One stream to read: its topic and message kind.
#[derive(Debug, Clone, PartialEq)]
pub struct Stream {
    /// the MCAP topic
    pub topic: String,
    /// the message type it must carry
    pub kind: MsgKind,
}

/// The streams of one output table, the first being the one whose stamps make its rows.
pub type TableStreams = Vec<Stream>;

impl TopicMap {
    /// The mapping file (TOML).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        Ok(nlos_io::config::load_toml(path)?)
    }

    /// Lay the flags over the file's entries.
    pub fn with_flags(mut self, m: MobileTopics, r: ReferenceTopics) -> Self {
        let over = |a: &mut Option<String>, b: Option<String>| {
            if b.is_some() {
                *a = b;
            }
        };
        over(&mut self.mobile.imu, m.imu);
        over(&mut self.mobile.mag, m.mag);
        over(&mut self.mobile.pressure, m.pressure);
        over(&mut self.mobile.temperature, m.temperature);
        over(&mut self.reference.mag, r.mag);
        over(&mut self.reference.pressure, r.pressure);
        over(&mut self.reference.temperature, r.temperature);
        self
    }

    /// The mobile table's streams (all four are needed: the contract's columns).
    pub fn mobile_streams(&self) -> anyhow::Result<TableStreams> {
        let m = &self.mobile;
        need(
            "the mobile IMU",
            &[
                (&m.imu, MsgKind::Imu, "--imu"),
                (&m.mag, MsgKind::MagneticField, "--mag"),
                (&m.pressure, MsgKind::FluidPressure, "--pressure"),
                (&m.temperature, MsgKind::Temperature, "--temperature"),
            ],
        )
    }

    /// The reference table's streams: none named, no table; some named, all three needed.
    pub fn reference_streams(&self) -> anyhow::Result<Option<TableStreams>> {
        let r = &self.reference;
        if r.mag.is_none() && r.pressure.is_none() && r.temperature.is_none() {
            return Ok(None);
        }
        need(
            "the reference IMU",
            &[
                (&r.mag, MsgKind::MagneticField, "--ref-mag"),
                (&r.pressure, MsgKind::FluidPressure, "--ref-pressure"),
                (&r.temperature, MsgKind::Temperature, "--ref-temperature"),
            ],
        )
        .map(Some)
    }
}

fn need(what: &str, entries: &[(&Option<String>, MsgKind, &str)]) -> anyhow::Result<TableStreams> {
    entries
        .iter()
        .map(|(topic, kind, flag)| match topic {
            Some(t) if !t.trim().is_empty() => Ok(Stream {
                topic: t.clone(),
                kind: *kind,
            }),
            _ => anyhow::bail!(
                "{what}'s {} topic is not named (give {flag} or its key in --topics)",
                kind.type_name()
            ),
        })
        .collect()
}
