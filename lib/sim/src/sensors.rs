//! The sensor models and the top-level [`simulate`].

use crate::path::{build_path, CurveParams, Graph, PathError};
use crate::terrain::Terrain;
use crate::vehicle::{Kinematics, Motion};
use nalgebra::Vector3;
use nlos_core::campaign::{CampaignConfig, ClockModel, PositiveHalf};
use nlos_core::coil::coil_field;
use nlos_core::obs::{aoa_azimuth, aoa_elevation, range};
use nlos_core::rng::Rng;
use nlos_core::rotation::{rot_matrix, wrap_pi, Quat};
use nlos_core::testfield::TestField;

/// An IMU stream (columns of CONTRACT.md's `raw/imu_mobile`; the reference IMU uses t, mag,
/// pressure and temperature only). Times on the sensor's own clock.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImuStream {
    /// sample times, s (sensor clock)
    pub t: Vec<f64>,
    /// specific force, body frame, m/s²
    pub acc: [Vec<f64>; 3],
    /// angular rate, body frame, rad/s
    pub gyr: [Vec<f64>; 3],
    /// magnetic flux density, body frame, mGs
    pub mag: [Vec<f64>; 3],
    /// pressure, mbar
    pub pressure: Vec<f64>,
    /// temperature, °C
    pub temperature: Vec<f64>,
}

impl ImuStream {
    /// The samples of `part` appended (the part after these).
    pub fn append(&mut self, part: ImuStream) {
        self.t.extend(part.t);
        for i in 0..3 {
            self.acc[i].extend(&part.acc[i]);
            self.gyr[i].extend(&part.gyr[i]);
            self.mag[i].extend(&part.mag[i]);
        }
        self.pressure.extend(part.pressure);
        self.temperature.extend(part.temperature);
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether it holds no sample.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// One UWB reading: one tag seen by one sensor in one slot (CONTRACT.md `raw/uwb.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct UwbRow {
    /// Ubisense slot number (27 ms each, UWB clock)
    pub slot: i64,
    /// tag id
    pub tag: String,
    /// sensor id
    pub sensor: String,
    /// AoA azimuth relative to the boresight (2.1), rad
    pub azimuth: f64,
    /// AoA elevation relative to the boresight (2.2), rad
    pub elevation: f64,
    /// the TDoA reference sensor (None on the reference sensor's own row)
    pub tdoa_ref: Option<String>,
    /// |p − s_sensor| − |p − s_tdoa_ref|, m
    pub tdoa: Option<f64>,
}

/// A camera event (CONTRACT.md `raw/camera_events.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraEvent {
    /// frame number
    pub frame: i64,
    /// frame time, s (camera = reference clock)
    pub t: f64,
    /// uwb_screen, motion_start, motion_stop, control_point
    pub kind: String,
    /// slot number shown on the screen, or the control point id
    pub value: String,
}

/// A truth sample (reference clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// reference time, s
    pub t: f64,
    /// IMU position, m
    pub pos: Vector3<f64>,
    /// velocity, m/s
    pub vel: Vector3<f64>,
    /// orientation
    pub q: Quat,
}

/// The noise-free field of one coil at one switching cycle (`truth/milps.parquet`).
#[derive(Debug, Clone, PartialEq)]
pub struct MilpsTruth {
    /// centre of the cycle (the polarity flip), reference clock, s
    pub t: f64,
    /// coil id
    pub coil: String,
    /// field at positive polarity, body frame, mGs
    pub b: [f64; 3],
}

/// A control-point crossing (truth).
#[derive(Debug, Clone, PartialEq)]
pub struct Crossing {
    /// reference time, s
    pub t: f64,
    /// control point id
    pub point: String,
    /// lap number (1-based)
    pub lap: usize,
    /// running index of the visit in the route
    pub visit: usize,
}

/// A whole simulated campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// mobile IMU (sensor clock)
    pub imu_mobile: ImuStream,
    /// reference IMU (sensor clock; acc and gyr empty)
    pub imu_ref: ImuStream,
    /// UWB readings
    pub uwb: Vec<UwbRow>,
    /// camera events
    pub camera: Vec<CameraEvent>,
    /// truth trajectory at the IMU rate, reference clock
    pub truth: Vec<TruthSample>,
    /// noise-free coil fields per cycle
    pub milps: Vec<MilpsTruth>,
    /// control-point crossings
    pub crossings: Vec<Crossing>,
    /// clock models (name, model), CONTRACT.md names
    pub clocks: Vec<(String, ClockModel)>,
    /// length of the recording on the reference clock, s
    pub duration_s: f64,
    /// length of the driven path, m
    pub path_length_m: f64,
}

/// Simulation errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// Invalid configuration.
    #[error(transparent)]
    Config(#[from] nlos_core::campaign::ConfigError),
    /// The route cannot be driven on the floor plan.
    #[error("route: {0}")]
    Path(#[from] PathError),
    /// The speed profile stalled.
    #[error(transparent)]
    Stalled(#[from] crate::vehicle::Stalled),
}

/// Merge radius of control points into centre-line junctions, m.
const MERGE_RADIUS: f64 = 1.1;

/// The coil currents (−1 … 1 of the nominal) at reference time `t`, per coil of `coil_order`.
pub fn coil_currents(cfg: &CampaignConfig, t: f64) -> Vec<f64> {
    let m = &cfg.milps;
    let n = m.coil_order.len();
    let h = m.half_period_s;
    let cmd = |j: i64, coil: usize| -> f64 {
        if j < 0 {
            return 0.0;
        }
        let slot = (j / 2) as usize;
        if slot % n != coil {
            return 0.0;
        }
        let first = j % 2 == 0;
        match (m.positive_half, first) {
            (PositiveHalf::First, true) | (PositiveHalf::Second, false) => 1.0,
            _ => -1.0,
        }
    };
    let x = (t - m.first_slot_start_s) / h;
    let j = x.floor() as i64;
    let since = (x - j as f64) * h;
    (0..n)
        .map(|c| {
            let now = cmd(j, c);
            let before = cmd(j - 1, c);
            if m.rise_time_s > 0.0 && now != before {
                now + (before - now) * (-since / m.rise_time_s).exp()
            } else {
                now
            }
        })
        .collect()
}

/// The driven motion of a campaign and its route visits.
#[derive(Debug, Clone)]
pub struct Plan {
    /// path, ramps and speed profile
    pub motion: Motion,
    /// the route's visits in order: (control point, lap)
    pub visits: Vec<(String, usize)>,
    /// arc length of each visit along the path
    pub marks: Vec<f64>,
}

/// Plan the driven motion of a campaign (path, ramps, speed profile) and its visits.
pub fn plan(cfg: &CampaignConfig, tf: &TestField) -> Result<Plan, SimError> {
    cfg.validate(tf)?;
    let route = tf
        .route(&cfg.route)
        .map_err(|e| nlos_core::campaign::ConfigError {
            key: "route".into(),
            message: e.to_string(),
        })?;
    let two_d = route.two_d;
    let mut lap: Vec<String> = route.lap_points.clone();
    if cfg.reverse {
        lap.reverse();
    }
    // the visit sequence over all laps (lap k ends where lap k + 1 starts)
    let mut seq: Vec<(String, usize)> = vec![(lap[0].clone(), 1)];
    for l in 1..=cfg.laps {
        for id in &lap[1..] {
            seq.push((id.clone(), l));
        }
    }
    let xy = |id: &str| -> [f64; 2] {
        let p = tf.point(id, two_d).expect("validated");
        [p.x, p.y]
    };
    let mut unique: Vec<(String, [f64; 2])> = Vec::new();
    for (id, _) in &seq {
        if !unique.iter().any(|u| &u.0 == id) {
            unique.push((id.clone(), xy(id)));
        }
    }
    let graph = Graph::build(&tf.floor_plan, &unique, MERGE_RADIUS)?;
    let mut vertices: Vec<(String, [f64; 2])> = vec![(seq[0].0.clone(), xy(&seq[0].0))];
    for w in seq.windows(2) {
        let nodes = graph.shortest(&w[0].0, &w[1].0)?;
        for (i, &n) in nodes.iter().enumerate().skip(1) {
            let label = if i == nodes.len() - 1 {
                w[1].0.clone()
            } else {
                String::new()
            };
            vertices.push((label, graph.nodes[n]));
        }
    }
    let path = build_path(
        &vertices,
        CurveParams {
            corner_radius: cfg.motion.corner_radius_m,
            uturn_radius: cfg.motion.uturn_radius_m,
            start_offset: cfg.motion.start_offset_m,
            start_yaw: cfg.motion.start_yaw_deg.to_radians(),
        },
    );
    let marks: Vec<f64> = path
        .marks
        .iter()
        .filter(|(l, _)| !l.is_empty())
        .map(|(_, s)| *s)
        .collect();
    assert_eq!(marks.len(), seq.len(), "every route visit is a path vertex");
    let lap_ends: Vec<f64> = if cfg.motion.stop_after_lap_s > 0.0 {
        seq.iter()
            .zip(&marks)
            .enumerate()
            .filter(|(i, ((_, l), _))| *i + 1 < seq.len() && seq[i + 1].1 != *l)
            .map(|(_, (_, s))| *s)
            .collect()
    } else {
        Vec::new()
    };
    let terrain = Terrain::new(tf, two_d, cfg.vehicle.wheelbase_m);
    let motion = Motion::simulate(cfg, path, terrain, &lap_ends)?;
    Ok(Plan {
        motion,
        visits: seq,
        marks,
    })
}

/// The driven motion of a campaign alone.
pub fn motion_of(cfg: &CampaignConfig, tf: &TestField) -> Result<Motion, SimError> {
    plan(cfg, tf).map(|p| p.motion)
}

/// The control-point crossings: each visit's time at its mark on the path, refined to the
/// moment the crossing lever passes the point.
fn crossings(cfg: &CampaignConfig, tf: &TestField, plan: &Plan) -> Vec<Crossing> {
    let motion = &plan.motion;
    plan.visits
        .iter()
        .zip(&plan.marks)
        .enumerate()
        .map(|(i, ((id, l), s))| {
            let t_imu = motion.time_at(*s);
            let p = tf.point(id, two_d_route(cfg, tf)).expect("validated");
            Crossing {
                t: crossing_time(motion, t_imu, [p.x, p.y], &cfg.platform.crossing_lever_m),
                point: id.clone(),
                lap: *l,
                visit: i + 1,
            }
        })
        .collect()
}

/// The truth at the IMU rate on the reference clock.
fn truth(cfg: &CampaignConfig, motion: &Motion) -> Vec<TruthSample> {
    let g = Truth::new(cfg, motion);
    g.part(0..g.len())
}

/// The truth trajectory at the IMU rate on the reference clock, a part at a time.
pub struct Truth<'a> {
    motion: &'a Motion,
    rate: f64,
    n: usize,
}

impl<'a> Truth<'a> {
    /// The truth of campaign `cfg` along `motion`.
    pub fn new(cfg: &CampaignConfig, motion: &'a Motion) -> Self {
        let rate = cfg.imu.rate_hz;
        Truth {
            motion,
            rate,
            n: (motion.t_end * rate).floor() as usize + 1,
        }
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether it has no sample.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Samples `r`.
    pub fn part(&self, r: std::ops::Range<usize>) -> Vec<TruthSample> {
        r.map(|k| {
            let t = k as f64 / self.rate;
            let kin = self.motion.at(t);
            TruthSample {
                t,
                pos: kin.pos,
                vel: kin.vel,
                q: kin.q,
            }
        })
        .collect()
    }
}

/// The truth's coil fields per cycle (positive polarity, body frame, at the cycle centre).
fn milps_truth(
    cfg: &CampaignConfig,
    motion: &Motion,
    coils: &[(Vector3<f64>, f64)],
) -> Vec<MilpsTruth> {
    let h = cfg.milps.half_period_s;
    let mut milps = Vec::new();
    for k in 0usize.. {
        let start = cfg.milps.first_slot_start_s + k as f64 * 2.0 * h;
        if start + 2.0 * h > motion.t_end {
            break;
        }
        if start >= 0.0 {
            let tcen = start + h;
            let kin = motion.at(tcen);
            let ci = k % coils.len();
            let b =
                rot_matrix(&kin.q).transpose() * coil_field(&kin.pos, &coils[ci].0, coils[ci].1);
            milps.push(MilpsTruth {
                t: tcen,
                coil: cfg.milps.coil_order[ci].clone(),
                b: [b[0], b[1], b[2]],
            });
        }
    }
    milps
}

/// Simulate a campaign. `progress(stage, fraction)` is called along the way.
pub fn simulate(
    cfg: &CampaignConfig,
    tf: &TestField,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<Campaign, SimError> {
    let plan = plan(cfg, tf)?;
    let motion = &plan.motion;
    progress("motion", 0.0);
    let truth = truth(cfg, motion);
    progress("truth", 0.1);
    let env = crate::imu::Environment::new(cfg, tf, seed, motion.t_end);
    let imu_mobile = crate::imu::mobile_imu(cfg, motion, &env, seed, progress);
    let imu_ref = crate::imu::reference_imu(cfg, tf, &env, seed, motion.t_end)?;
    progress("imu_ref", 0.8);
    let c = readings(cfg, tf, &plan, &env, seed);
    progress("done", 1.0);
    Ok(Campaign {
        imu_mobile,
        imu_ref,
        truth,
        ..c
    })
}

/// The campaign but its two IMU streams and its truth trajectory (those are made a part at a
/// time by [`crate::imu::MobileImu`], [`crate::imu::ReferenceImu`] and [`Truth`]): UWB, camera,
/// coil fields, crossings, clocks.
pub fn readings(
    cfg: &CampaignConfig,
    tf: &TestField,
    plan: &Plan,
    env: &crate::imu::Environment,
    seed: u64,
) -> Campaign {
    let motion = &plan.motion;
    let (path_length_m, t_end) = (motion.path().len(), motion.t_end);
    let crossings = crossings(cfg, tf, plan);
    let uwb = simulate_uwb(cfg, tf, motion, seed, t_end);
    let camera = simulate_camera(cfg, motion, &crossings, t_end);
    let milps = milps_truth(cfg, motion, &env.coils);
    let still = ClockModel {
        offset_s: 0.0,
        drift_ppm: 0.0,
    };
    let clocks = vec![
        ("imu_mobile".to_string(), cfg.clocks.imu_mobile),
        ("imu_ref".to_string(), cfg.clocks.imu_ref),
        ("uwb".to_string(), cfg.clocks.uwb),
        ("camera".to_string(), still),
    ];
    Campaign {
        imu_mobile: ImuStream::default(),
        imu_ref: ImuStream::default(),
        uwb,
        camera,
        truth: Vec::new(),
        milps,
        crossings,
        clocks,
        duration_s: t_end,
        path_length_m,
    }
}

fn two_d_route(cfg: &CampaignConfig, tf: &TestField) -> bool {
    tf.route(&cfg.route).map(|r| r.two_d).unwrap_or(false)
}

/// When the platform point at `lever` (body frame) passes closest to `target` (horizontal), near
/// the IMU's own crossing at `t_imu`; the IMU's time itself for a zero lever arm.
pub fn crossing_time(motion: &Motion, t_imu: f64, target: [f64; 2], lever: &[f64; 3]) -> f64 {
    if lever.iter().all(|&v| v == 0.0) {
        return t_imu;
    }
    let dist = |t: f64| {
        let p = tag_position(&motion.at(t), lever);
        (p[0] - target[0]).hypot(p[1] - target[1])
    };
    let (lo, hi) = ((t_imu - 5.0).max(0.0), (t_imu + 5.0).min(motion.t_end));
    let mut best = (t_imu, dist(t_imu));
    let mut t = lo;
    while t <= hi {
        let d = dist(t);
        if d < best.1 - 1e-9 {
            best = (t, d);
        }
        t += 1e-3;
    }
    best.0
}

/// Position of a tag at a kinematic state.
pub fn tag_position(kin: &Kinematics, lever: &[f64; 3]) -> Vector3<f64> {
    kin.pos + rot_matrix(&kin.q) * Vector3::from(*lever)
}

fn simulate_uwb(
    cfg: &CampaignConfig,
    tf: &TestField,
    motion: &Motion,
    seed: u64,
    t_end: f64,
) -> Vec<UwbRow> {
    let u = &cfg.uwb;
    let clock = &cfg.clocks.uwb;
    let mut rng = Rng::stream(seed, "uwb");
    let sig_a = u.sigma_aoa_deg.to_radians();
    let n0 = (clock.from_ref(0.0) / u.slot_s).ceil() as i64;
    let mut rows = Vec::new();
    let mut k: i64 = 0;
    loop {
        let base = n0 + k * u.slots_per_update as i64;
        if clock.to_ref(base as f64 * u.slot_s) > t_end {
            break;
        }
        for (j, tag) in cfg.platform.tags.iter().enumerate() {
            let slot = base + j as i64;
            let tr = clock.to_ref((slot as f64 + u.read_phase) * u.slot_s);
            if tr > t_end {
                break;
            }
            let p = tag_position(&motion.at(tr), &tag.lever_m);
            // sensors that see the tag
            let mut seen: Vec<(usize, f64, f64, f64)> = Vec::new();
            for (i, s) in tf.uwb_sensors.iter().enumerate() {
                let sp = s.pos();
                let az = aoa_azimuth(&p, &sp, s.yaw());
                let el = aoa_elevation(&p, &sp, s.pitch());
                let d = range(&p, &sp);
                let visible =
                    s.in_fov(az, el) && d <= u.max_range_m && tf.floor_plan.line_of_sight(&p, &sp);
                // draw the detection for every sensor, so the stream does not depend on geometry order
                let detected = rng.chance(u.detection_prob);
                if visible && detected {
                    seen.push((i, az, el, d));
                }
            }
            if seen.is_empty() {
                continue;
            }
            let r = seen
                .iter()
                .min_by(|a, b| a.3.partial_cmp(&b.3).unwrap())
                .unwrap();
            let (ref_i, ref_d) = (r.0, r.3);
            for &(i, az, el, d) in &seen {
                let gross = |rng: &mut Rng, lo: f64, hi: f64| -> f64 {
                    if rng.chance(u.gross_error_rate) {
                        let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
                        sign * rng.range(lo, hi)
                    } else {
                        0.0
                    }
                };
                let ga = gross(&mut rng, u.gross_aoa_deg[0], u.gross_aoa_deg[1]).to_radians();
                let ge = gross(&mut rng, u.gross_aoa_deg[0], u.gross_aoa_deg[1]).to_radians();
                let azimuth = wrap_pi(az + rng.gauss(sig_a) + ga);
                let elevation = el + rng.gauss(sig_a) + ge;
                let (tdoa_ref, tdoa) = if i == ref_i {
                    (None, None)
                } else {
                    let gt = gross(&mut rng, u.gross_tdoa_m[0], u.gross_tdoa_m[1]).abs();
                    (
                        Some(tf.uwb_sensors[ref_i].id.clone()),
                        Some(d - ref_d + rng.gauss(u.sigma_tdoa_m) + gt),
                    )
                };
                rows.push(UwbRow {
                    slot,
                    tag: tag.id.clone(),
                    sensor: tf.uwb_sensors[i].id.clone(),
                    azimuth,
                    elevation,
                    tdoa_ref,
                    tdoa,
                });
            }
        }
        k += 1;
    }
    rows
}

fn simulate_camera(
    cfg: &CampaignConfig,
    motion: &Motion,
    crossings: &[Crossing],
    t_end: f64,
) -> Vec<CameraEvent> {
    let fps = cfg.camera.fps;
    let frame_t = |f: i64| f as f64 / fps;
    let mut ev = Vec::new();
    let screen = |t: f64, ev: &mut Vec<CameraEvent>| {
        let f0 = (t * fps).round() as i64;
        for f in f0..f0 + cfg.camera.screen_frames as i64 {
            let tf = frame_t(f);
            if tf < 0.0 || tf > t_end {
                continue;
            }
            let slot = (cfg.clocks.uwb.from_ref(tf) / cfg.uwb.slot_s).floor() as i64;
            ev.push(CameraEvent {
                frame: f,
                t: tf,
                kind: "uwb_screen".into(),
                value: slot.to_string(),
            });
        }
    };
    for &t in &cfg.camera.screen_before_s {
        screen(t, &mut ev);
    }
    let last_stop = motion.stops.last().copied().unwrap_or(t_end);
    for &t in &cfg.camera.screen_after_s {
        screen(last_stop + t, &mut ev);
    }
    for (kind, times) in [
        ("motion_start", &motion.starts),
        ("motion_stop", &motion.stops),
    ] {
        for &t in times {
            let f = (t * fps - 1e-9).ceil() as i64;
            ev.push(CameraEvent {
                frame: f,
                t: frame_t(f),
                kind: kind.into(),
                value: String::new(),
            });
        }
    }
    for c in crossings {
        let f = (c.t * fps).round() as i64;
        ev.push(CameraEvent {
            frame: f,
            t: frame_t(f),
            kind: "control_point".into(),
            value: c.point.clone(),
        });
    }
    ev.sort_by_key(|e| e.frame);
    ev
}
