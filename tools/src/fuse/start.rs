//! The start pose: --start, [platform.start], or the route's first point with the heading found
//! in the data ([`nlos_core::start`]); truth/ is never read.

use nalgebra::Vector3;
use nlos_core::dr::Start;
use nlos_core::fusion::{Event, FilterKind, FuseConfig, Geometry};
use nlos_core::sync::RestSums;

use super::imu::Imu;
use super::{Ctx, Data, Request};
use crate::events::Loaded;

/// The observations the dead reckoning's start heading is found from: the UWB slots where
/// `synced/uwb.csv` exists, else the MILPS cycles, else none (and none when the heading is given).
pub fn search_events(
    req: &Request,
    cfg: &FuseConfig,
    campaign: &nlos_io::config::Campaign,
    imu: &Imu,
    geo: &mut Geometry,
) -> anyhow::Result<Loaded> {
    let mut loaded = Loaded::default();
    let uwb = req.campaign.join("synced/uwb.csv");
    let cycles = super::filter::cycles_path(req);
    let given = campaign.config.platform.start.as_ref();
    if req.start.is_some() || given.is_some_and(|s| s.yaw_deg.is_some()) {
        return Ok(loaded);
    }
    if uwb.exists() {
        crate::events::uwb(&uwb, campaign, &mut loaded)?;
    } else if cycles.exists() {
        crate::events::milps(&cycles, cfg, campaign, imu.dt0, geo, &mut loaded)?;
    }
    Ok(loaded)
}

/// Whether the start heading is searched in the data (neither --start nor [platform.start]
/// yaw_deg gives it).
pub fn searches(req: &Request, campaign: &nlos_io::config::Campaign) -> bool {
    let given = campaign.config.platform.start.as_ref();
    !(req.start.is_some() || given.is_some_and(|g| g.yaw_deg.is_some()))
}

/// The first start of motion (reference clock, s) from the rest detector's running sums of
/// the samples at `t`, `dt0` apart: the detector `sync` ties the clocks with (it sees gentle
/// starts the peak extraction misses); the first sample's time without one.
pub fn motion_start_of(t: &[f64], sums: &RestSums, dt0: f64) -> f64 {
    let (starts, _) = nlos_core::sync::motion_events_of_sums(t, sums, dt0, &Default::default());
    starts.first().copied().unwrap_or(t[0])
}

/// [`motion_start_of`] the whole IMU.
pub fn motion_start(imu: &Imu) -> f64 {
    let mut sums = RestSums::with_capacity(imu.t.len());
    sums.push_batch(&imu.acc[0], imu.slices().gyr);
    motion_start_of(&imu.t, &sums, imu.dt0)
}

/// `--start X,Y,Z,YAW_DEG` (a clap value parser).
pub fn parse_start(s: &str) -> Result<Start, String> {
    let bad = || format!("--start {s}: expected X,Y,Z,YAW_DEG");
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
        return Err(bad());
    }
    Ok(Start::at_rest(
        Vector3::new(v[0], v[1], v[2]),
        v[3].to_radians(),
    ))
}

/// The start position and how it was given; the route's first two points.
struct Place {
    pos: Vector3<f64>,
    at: String,
    first: [String; 2],
    first_pos: [Vector3<f64>; 2],
}

/// [platform.start]'s xyz or point, else the route's first control point (at the IMU's height).
fn start_place(ctx: &Ctx) -> anyhow::Result<Place> {
    let cfg = &ctx.campaign.config;
    let tf = &ctx.campaign.testfield;
    let route = tf.route(&cfg.route)?;
    let mut pts = route.lap_points.clone();
    if cfg.reverse {
        pts.reverse();
    }
    let given = cfg.platform.start.clone().unwrap_or_default();
    let floor = |id: &str| {
        tf.point(id, route.two_d)
            .map(|c| c.pos())
            .ok_or_else(|| anyhow::anyhow!("route {}: unknown point {id}", route.id))
    };
    let up = Vector3::new(0.0, 0.0, cfg.platform.imu_height_m);
    let (pos, at) = match (&given.point, given.xyz) {
        (_, Some(v)) => (Vector3::from(v), format!("({}, {}, {})", v[0], v[1], v[2])),
        (Some(p), None) => (floor(p)? + up, p.clone()),
        (None, None) => (floor(&pts[0])? + up, pts[0].clone()),
    };
    Ok(Place {
        pos,
        at,
        first_pos: [floor(&pts[0])?, floor(&pts[1])?],
        first: [pts[0].clone(), pts[1].clone()],
    })
}

/// The start pose: --start, else campaign.toml's [platform.start], else the route's first control
/// point; a heading not given is searched in the data against `events`. Returns the pose and how
/// it was found (for the log line).
pub fn start_pose(
    ctx: &Ctx,
    data: Data,
    events: &[Event],
    motion_start: Option<f64>,
) -> anyhow::Result<(Start, String)> {
    if let Some(s) = ctx.req.start {
        return Ok((s, "--start".into()));
    }
    let place = start_place(ctx)?;
    let given = ctx.campaign.config.platform.start.as_ref();
    if let Some(y) = given.and_then(|g| g.yaw_deg) {
        let from = format!("[platform.start]: at {}, yaw {y}°", place.at);
        return Ok((Start::at_rest(place.pos, y.to_radians()), from));
    }
    let motion_start = motion_start.expect("a heading to search has its motion start");
    match search(ctx, data, &place.pos, events, motion_start) {
        Some(h) => Ok((
            Start::at_rest(place.pos, h.yaw),
            format!(
                "at {}, heading {:.1}° found from the first {:.0} s of motion (misfit {:.0}, the best other heading's {}{:.0})",
                place.at,
                h.yaw.to_degrees(),
                h.window.1 - h.window.0,
                h.cost,
                if h.runner_up_bound { "over " } else { "" },
                h.runner_up
            ),
        )),
        None => {
            let [p0, p1] = place.first_pos;
            let yaw = (p1[1] - p0[1]).atan2(p1[0] - p0[0]);
            let [a, b] = &place.first;
            eprintln!("fuse: warning: no UWB or MILPS reading in the first minute of motion to find the start heading from: the route's {a} facing {b} is taken (give --start or [platform.start] yaw_deg)");
            Ok((Start::at_rest(place.pos, yaw), format!("at {} facing {b} (guessed)", place.at)))
        }
    }
}

/// A streamed run at its start pose: the times, the stored signal rows, the pose and how it
/// was found, the barometer's heights (the start search's whole signals freed).
pub struct Started {
    /// the IMU's times
    pub imu: Imu,
    /// every sample's signal row
    pub rows: super::signals::SpilledRows,
    /// the start pose
    pub start: Start,
    /// how it was found (for the log line)
    pub from: String,
    /// the barometric heights kept as events (with --baro)
    pub baro_events: Option<Vec<Event>>,
}

/// The start pose of a run over the streamed IMU ([`start_pose`] from its first samples).
pub fn start_streamed(
    ctx: &Ctx,
    s: super::signals::Streamed,
    events: &[Event],
) -> anyhow::Result<Started> {
    let super::signals::Streamed {
        imu,
        processed,
        motion_start,
        baro_events,
        ..
    } = s;
    let data = Data {
        imu: &imu,
        sig: &processed.head,
    };
    let (start, from) = start_pose(ctx, data, events, motion_start)?;
    Ok(Started {
        imu,
        rows: processed.rows,
        start,
        from,
        baro_events,
    })
}

/// The heading search from the first motion, by IKF, against every reading but the barometer
/// (shared with the campaign's other runs that search the same: [`super::start_cache`]).
fn search(
    ctx: &Ctx,
    data: Data,
    pos: &Vector3<f64>,
    events: &[Event],
    motion_start: f64,
) -> Option<nlos_core::start::HeadingSearch> {
    let mut search_cfg = ctx.cfg.clone();
    search_cfg.filter.kind = FilterKind::Ikf;
    let imu = data.imu;
    let readings: Vec<Event> = events
        .iter()
        .filter(|e| !matches!(e, Event::Baro { .. }))
        .cloned()
        .collect();
    let problem = nlos_core::start::HeadingProblem {
        sig: data.sig,
        t: &imu.t,
        motion_start,
        pos,
        cfg: &search_cfg,
        geo: ctx.geo,
        events: &readings,
    };
    super::start_cache::search(ctx.search_dir, &problem, &Default::default())
}
