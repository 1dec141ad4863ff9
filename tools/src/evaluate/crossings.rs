//! The camera's control-point crossings, and each track's deviation at each of them.

use anyhow::bail;
use nlos_core::eval::{deviation_from, AtError, Deviation, Pose};
use nlos_core::rotation::yaw_of;
use nlos_io::{Column, Table};
use std::path::{Path, PathBuf};

use crate::camera::EventKind;

/// One crossing of a control point, as the camera timed it.
pub struct Crossing {
    /// 1-based number of the crossing in the campaign
    pub visit: usize,
    /// the control point's id
    pub point: String,
    /// reference-clock time (s)
    pub t: f64,
}

/// The camera's crossings and the file they came from (synced/ if present, else raw/).
pub struct Crossings {
    /// the events file read
    pub path: PathBuf,
    /// in time order
    pub list: Vec<Crossing>,
}

/// Read the crossings; refused when there are none, or when none names a point of the test field.
pub fn read_crossings(dir: &Path, known: impl Fn(&str) -> bool) -> anyhow::Result<Crossings> {
    let path = match dir.join("synced/camera_events.csv") {
        p if p.exists() => p,
        _ => dir.join("raw/camera_events.csv"),
    };
    let ev = Table::read(&path)?;
    let (kinds, times, values) = (ev.strs("kind")?, ev.f64s("t")?, ev.opt_strs("value")?);
    crate::camera::check_order(&path, &times)?;
    let kinds = crate::camera::check_events(&path, &kinds)?;
    let list: Vec<Crossing> = (0..kinds.len())
        .filter(|&i| kinds[i] == EventKind::ControlPoint)
        .enumerate()
        .map(|(k, i)| Crossing {
            visit: k + 1,
            point: values[i].clone().unwrap_or_default(),
            t: times[i],
        })
        .collect();
    if list.is_empty() {
        bail!("{}: no control_point events", path.display());
    }
    if !list.iter().any(|c| known(&c.point)) {
        bail!(
            "{}: none of the {} control_point events names a point of the test field (the first: `{}`)",
            path.display(),
            list.len(),
            crate::clip(&list[0].point, 24)
        );
    }
    Ok(Crossings { path, list })
}

/// Why a crossing was or was not counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointStatus {
    /// counted
    Ok,
    /// the camera names a point the test field does not have
    UnknownPoint,
    /// the track does not cover the crossing's time
    OutsideTrack,
    /// the track holds NaN at this row next to the crossing
    NanTrack {
        /// 0-based row of the track
        row: usize,
    },
}

impl std::fmt::Display for PointStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PointStatus::Ok => write!(f, "ok"),
            PointStatus::UnknownPoint => write!(f, "unknown_point"),
            PointStatus::OutsideTrack => write!(f, "outside_track"),
            PointStatus::NanTrack { row } => write!(f, "nan_track (row {row})"),
        }
    }
}

/// One track's deviation at one crossing (a row of deviations.csv).
pub struct PointRow {
    /// the track's run name (file stem)
    pub run: String,
    /// the track's method
    pub method: String,
    /// the crossing's number
    pub visit: usize,
    /// the control point's id
    pub point: String,
    /// the crossing's time (s)
    pub t: f64,
    /// counted or why not
    pub status: PointStatus,
    /// the deviation, when counted
    pub dev: Option<Deviation>,
}

/// What a deviation at a control point needs besides the track: the point's position, the
/// platform's crossing lever and IMU height, and the reference yaw at the crossing.
pub struct PointCheck<'a> {
    /// the control point's position, `None` when the test field does not know it
    pub point: Option<nalgebra::Vector3<f64>>,
    /// platform.crossing_lever_m
    pub lever: &'a [f64; 3],
    /// platform.imu_height_m
    pub imu_height: f64,
    /// the reference yaw there (truth or --yaw-ref), rad, where it has one
    pub yaw_ref: Option<f64>,
}

/// The deviation of a track whose pose at the crossing is `pose` (`None` for an unknown
/// point, which is not looked up), or why it cannot be counted.
pub fn deviation(pose: Option<&Pose>, chk: &PointCheck) -> (PointStatus, Option<Deviation>) {
    let (Some(cp), Some(pose)) = (chk.point, pose) else {
        return (PointStatus::UnknownPoint, None);
    };
    match pose {
        Ok((p, q)) => {
            let d = deviation_from(p, q.as_ref(), &cp, chk.lever, chk.imu_height, chk.yaw_ref);
            (PointStatus::Ok, Some(d))
        }
        Err(AtError::Outside { .. }) => (PointStatus::OutsideTrack, None),
        Err(AtError::NaN { row, .. }) => (PointStatus::NanTrack { row: *row }, None),
    }
}

/// The reference yaw at each crossing (rad), from the track or truth at `path` (`None` where
/// it has no orientation there).
pub fn reference_yaws(path: &Path, crossings: &[Crossing]) -> anyhow::Result<Vec<Option<f64>>> {
    let times: Vec<Option<f64>> = crossings.iter().map(|c| Some(c.t)).collect();
    let poses = super::pass::crossing_poses(path, &times)?;
    Ok(poses
        .into_iter()
        .map(|p| {
            p.and_then(Result::ok)
                .and_then(|(_, q)| q.map(|q| yaw_of(&q)))
        })
        .collect())
}

/// deviations.csv: one row per track and crossing.
pub fn deviations_table(campaign: &str, points: &[PointRow]) -> Table {
    let opt = |f: &dyn Fn(&Deviation) -> Option<f64>| {
        Column::OptF64(points.iter().map(|p| p.dev.and_then(|d| f(&d))).collect())
    };
    Table::new()
        .with(
            "campaign",
            Column::Str(vec![campaign.to_string(); points.len()]),
        )
        .with(
            "run",
            Column::Str(points.iter().map(|p| p.run.clone()).collect()),
        )
        .with(
            "method",
            Column::Str(points.iter().map(|p| p.method.clone()).collect()),
        )
        .with(
            "visit",
            Column::I64(points.iter().map(|p| p.visit as i64).collect()),
        )
        .with(
            "point",
            Column::Str(points.iter().map(|p| p.point.clone()).collect()),
        )
        .with("t", Column::F64(points.iter().map(|p| p.t).collect()))
        .with("dx_m", opt(&|d| Some(d.d[0])))
        .with("dy_m", opt(&|d| Some(d.d[1])))
        .with("dz_m", opt(&|d| Some(d.d[2])))
        .with("dxy_m", opt(&|d| Some(d.dxy)))
        .with("dyaw_deg", opt(&|d| d.dyaw.map(|y| y.to_degrees())))
        .with(
            "status",
            Column::Str(points.iter().map(|p| p.status.to_string()).collect()),
        )
}
