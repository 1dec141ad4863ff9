//! The speed profile along the path (seed 5.3.2.3: (5.44) downhill, (5.46) uphill) as a
//! resumable integrator, kept in bounded memory: the integrator's state every [`BLOCK`] steps,
//! each block integrated again when it is read (a few blocks kept), so a 10-hour drive holds
//! 1.5 bytes per step instead of 24. Integrating a block again runs the same steps from the same
//! state: the values are the first pass's to the bit.

use crate::path::{Path, SegmentHint};
use crate::terrain::Terrain;
use nlos_core::campaign::{CampaignConfig, Downhill};
use nlos_core::G0;
use std::sync::Mutex;

/// Internal integration step, s.
pub const STEP: f64 = 1e-3;

/// Steps per kept integrator state.
const BLOCK: usize = 32;

/// Blocks kept integrated: 131 s of the drive (3 MB).
const KEPT_BLOCKS: usize = 4096;

/// The slowest the platform crawls up a ramp, m/s.
const MIN_UPHILL_MPS: f64 = 0.05;

/// The speed profile never reached the end of the path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the drive stalled at {s:.1} m of the path after {t:.0} s (the speed profile never reached the end)")]
pub struct Stalled {
    /// arc length reached, m
    pub s: f64,
    /// time, s
    pub t: f64,
}

/// One step of the profile: arc length and its first two time derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// arc length, m
    pub s: f64,
    /// ṡ, m/s
    pub sd: f64,
    /// s̈, m/s²
    pub sdd: f64,
}

impl Step {
    fn at_rest(s: f64) -> Self {
        Step {
            s,
            sd: 0.0,
            sdd: 0.0,
        }
    }
}

/// One leg of the drive: to a stop at `s_stop`, held for `hold` steps.
#[derive(Debug, Clone, Copy)]
struct Leg {
    s_stop: f64,
    hold: u32,
}

/// The drive's settings: the vehicle physics and the legs.
#[derive(Debug, Clone)]
struct Physics {
    m: nlos_core::campaign::Motion,
    mu: f64,
    alpha_max: f64,
    c: f64,
    len: f64,
    t_limit: f64,
    legs: Vec<Leg>,
}

impl Physics {
    fn new(cfg: &CampaignConfig, len: f64, stops_s: &[f64]) -> Self {
        let m = &cfg.motion;
        let veh = &cfg.vehicle;
        // a drive that takes twenty times its length at the slowest crawl has stalled
        let holds = m.rest_before_s + m.rest_after_s + m.stop_after_lap_s * stops_s.len() as f64;
        let t_limit = holds + 20.0 * len / MIN_UPHILL_MPS.min(m.speed_mps) + 600.0;
        let mut legs: Vec<Leg> = stops_s
            .iter()
            .map(|&s| Leg {
                s_stop: s,
                hold: hold_steps(m.stop_after_lap_s),
            })
            .collect();
        legs.push(Leg {
            s_stop: len,
            hold: hold_steps(m.rest_after_s),
        });
        Physics {
            m: m.clone(),
            mu: veh.alpha_max_deg.to_radians().tan(),
            alpha_max: veh.alpha_max_deg.to_radians(),
            c: veh.c_mps(),
            len,
            t_limit,
            legs,
        }
    }

    /// (5.46) uphill; a slow platform on a steep ramp still crawls up (the model, fitted at the
    /// seed's speed, would ask for a negative speed and the run would never end)
    fn slope_target(&self, pitch: f64) -> f64 {
        if pitch < 0.0 {
            (self.m.speed_mps + self.c * (-pitch).sin()).max(MIN_UPHILL_MPS)
        } else {
            self.m.speed_mps
        }
    }
}

fn hold_steps(seconds: f64) -> u32 {
    (seconds / STEP).round() as u32
}

/// Where the integrator is: holding still (then on to leg `next`), or driving leg `leg`.
#[derive(Debug, Clone, Copy)]
enum Phase {
    Hold { left: u32, next: u32 },
    Drive { leg: u32 },
}

/// The integrator's whole state between two steps.
#[derive(Debug, Clone, Copy)]
struct Drive {
    s: f64,
    w: f64,
    a: f64,
    t: f64,
    phase: Phase,
}

/// What the integrator drives on: the path (with where it was last found) and the floor.
struct Ground<'a> {
    path: &'a Path,
    terrain: &'a Terrain,
    here: &'a SegmentHint,
    ahead: &'a SegmentHint,
}

/// What a step began or ended besides its sample.
#[derive(Debug, Clone, Copy, Default)]
struct Edges {
    start: Option<f64>,
    stop: Option<f64>,
}

impl Drive {
    fn new(rest_steps: u32) -> Self {
        Drive {
            s: 0.0,
            w: 0.0,
            a: 0.0,
            t: 0.0,
            phase: Phase::Hold {
                left: rest_steps,
                next: 0,
            },
        }
    }

    /// The next step (`None` after the last leg's hold).
    fn next(&mut self, ph: &Physics, on: &Ground) -> Result<Option<(Step, Edges)>, Stalled> {
        let mut edges = Edges::default();
        if let Phase::Hold { left, next } = self.phase {
            if left > 0 {
                self.phase = Phase::Hold {
                    left: left - 1,
                    next,
                };
                let step = Step::at_rest(self.s);
                self.t += STEP;
                return Ok(Some((step, edges)));
            }
            if next as usize >= ph.legs.len() {
                return Ok(None);
            }
            edges.start = Some(self.t);
            self.phase = Phase::Drive { leg: next };
        }
        let Phase::Drive { leg } = self.phase else {
            unreachable!("a hold has returned above")
        };
        let (step, arrived) = self.drive(ph, on, ph.legs[leg as usize].s_stop)?;
        if arrived {
            edges.stop = Some(self.t);
            self.phase = Phase::Hold {
                left: ph.legs[leg as usize].hold,
                next: leg + 1,
            };
        }
        Ok(Some((step, edges)))
    }

    /// One step of driving towards `s_stop`, and whether it arrived (then the platform stands
    /// at it, at rest).
    fn drive(&mut self, ph: &Physics, on: &Ground, s_stop: f64) -> Result<(Step, bool), Stalled> {
        let (m, path, terrain) = (&ph.m, on.path, on.terrain);
        let omega = m.speed_response_rad_s;
        let (p, h, k) = path.at_hinted(self.s, on.here);
        let (_, z1, z2) = terrain.along_path(p, h, k);
        let sec = (1.0 + z1 * z1).sqrt();
        let pitch = -z1.atan();
        // a driver who slows for the ramp ahead (none: the ramp under the platform only)
        let mut target = ph.slope_target(pitch);
        if m.ramp_lookahead_m > 0.0 {
            let (pa, ha, ka) = path.at_hinted((self.s + m.ramp_lookahead_m).min(ph.len), on.ahead);
            target = target.min(ph.slope_target(-terrain.along_path(pa, ha, ka).1.atan()));
        }
        let brake_limit = (2.0 * m.brake_mps2 * (s_stop - self.s).max(0.0)).sqrt();
        let braking = brake_limit < target;
        target = target.min(brake_limit);
        let rolls = m.downhill == Downhill::Roll;
        if rolls && pitch > ph.alpha_max && !braking && self.w > 0.0 {
            // (5.44): downhill beyond α_max the slope force wins over static friction
            self.a = G0 * (pitch.sin() - ph.mu * pitch.cos());
        } else {
            let jerk = omega * omega * (target - self.w) - 2.0 * omega * self.a;
            self.a = (self.a + jerk * STEP).clamp(-4.0 * m.brake_mps2, m.max_accel_mps2);
        }
        self.w = (self.w + self.a * STEP).max(0.0);
        let sd = self.w / sec;
        let sdd = (self.a - sd * sd * z1 * z2 / sec) / sec;
        self.s += sd * STEP;
        self.t += STEP;
        if self.t > ph.t_limit {
            return Err(Stalled {
                s: self.s,
                t: self.t,
            });
        }
        if self.s >= s_stop - 1e-6 || (self.w < 1e-3 && s_stop - self.s < 2e-3) {
            self.s = s_stop;
            self.w = 0.0;
            self.a = 0.0;
            return Ok((Step::at_rest(self.s), true));
        }
        let step = Step { s: self.s, sd, sdd };
        Ok((step, false))
    }
}

/// The speed profile of a whole drive: every [`STEP`] from t = 0, read by step index.
#[derive(Debug)]
pub struct Profile {
    physics: Physics,
    path: Path,
    terrain: Terrain,
    /// the integrator's state before each block's first step
    states: Vec<Drive>,
    /// each block's first arc length (a search by arc length finds its block)
    first_s: Vec<f64>,
    n: usize,
    kept: Mutex<Kept>,
    hints: Hints,
}

/// Where the path was last read: by the integrator, its look-ahead, and a reader of positions.
#[derive(Debug, Clone, Default)]
struct Hints {
    here: SegmentHint,
    ahead: SegmentHint,
    reader: SegmentHint,
}

/// The drive's stops and starts and its end, as the integration found them.
#[derive(Debug, Clone, Default)]
pub struct Timeline {
    /// reference times at which motion starts
    pub starts: Vec<f64>,
    /// reference times at which the platform comes to rest
    pub stops: Vec<f64>,
    /// end of the recording (reference time)
    pub t_end: f64,
}

impl Profile {
    /// Integrate the speed profile along `path` with stops at `stops_s` (arc lengths, each held
    /// for `stop_after_lap_s`) and a final stop at the end (held for `rest_after_s`).
    pub fn integrate(
        cfg: &CampaignConfig,
        path: Path,
        terrain: Terrain,
        stops_s: &[f64],
    ) -> Result<(Self, Timeline), Stalled> {
        let physics = Physics::new(cfg, path.len(), stops_s);
        let mut d = Drive::new(hold_steps(cfg.motion.rest_before_s));
        let (mut states, mut first_s) = (Vec::new(), Vec::new());
        let mut tl = Timeline::default();
        let mut n = 0usize;
        let hints = Hints::default();
        let on = Ground {
            path: &path,
            terrain: &terrain,
            here: &hints.here,
            ahead: &hints.ahead,
        };
        loop {
            let before = d;
            let Some((step, edges)) = d.next(&physics, &on)? else {
                break;
            };
            if n.is_multiple_of(BLOCK) {
                states.push(before);
                first_s.push(step.s);
            }
            tl.starts.extend(edges.start);
            tl.stops.extend(edges.stop);
            n += 1;
        }
        tl.t_end = d.t;
        let profile = Profile {
            physics,
            path,
            terrain,
            states,
            first_s,
            n,
            kept: Mutex::new(Kept::default()),
            hints,
        };
        Ok((profile, tl))
    }

    /// The path driven.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The floor.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// [`Path::at`] for a reader going forward (the same result, found faster).
    pub fn path_at(&self, s: f64) -> (nlos_core::geometry::P2, f64, f64) {
        self.path.at_hinted(s, &self.hints.reader)
    }

    /// The number of steps.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the drive has no step.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Steps `i` and `i + 1` (`i + 1 < len`).
    pub fn pair(&self, i: usize) -> (Step, Step) {
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        let a = kept.step(self, i);
        let b = kept.step(self, i + 1);
        (a, b)
    }

    /// The first step index whose arc length is not below `s` (`len` when none), as
    /// `partition_point(|x| x < s)` over every step.
    pub fn first_reaching(&self, s: f64) -> usize {
        let b = self.first_s.partition_point(|&x| x < s);
        if b == 0 {
            return 0;
        }
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        let block = kept.block(self, b - 1);
        (b - 1) * BLOCK + block.partition_point(|x| x.s < s)
    }

    /// Step `i` alone.
    pub fn step(&self, i: usize) -> Step {
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        kept.step(self, i)
    }

    /// Block `b` integrated again from its kept state.
    fn integrate_block(&self, b: usize) -> Vec<Step> {
        let mut d = self.states[b];
        let len = BLOCK.min(self.n - b * BLOCK);
        let on = Ground {
            path: &self.path,
            terrain: &self.terrain,
            here: &self.hints.here,
            ahead: &self.hints.ahead,
        };
        (0..len)
            .map(|_| {
                d.next(&self.physics, &on)
                    .ok()
                    .flatten()
                    .expect("a block integrates as it did the first time")
                    .0
            })
            .collect()
    }
}

impl Clone for Profile {
    fn clone(&self) -> Self {
        Profile {
            physics: self.physics.clone(),
            path: self.path.clone(),
            terrain: self.terrain.clone(),
            states: self.states.clone(),
            first_s: self.first_s.clone(),
            n: self.n,
            kept: Mutex::new(Kept::default()),
            hints: self.hints.clone(),
        }
    }
}

/// The blocks integrated last: block b in slot b mod [`KEPT_BLOCKS`], so readers a few minutes
/// apart (a stream and another on a clock seconds off) share them.
#[derive(Debug, Default)]
struct Kept {
    slots: Vec<Option<KeptBlock>>,
}

#[derive(Debug)]
struct KeptBlock {
    index: usize,
    steps: Vec<Step>,
}

impl Kept {
    fn step(&mut self, p: &Profile, i: usize) -> Step {
        self.block(p, i / BLOCK)[i % BLOCK]
    }

    fn block(&mut self, p: &Profile, b: usize) -> &[Step] {
        if self.slots.is_empty() {
            self.slots.resize_with(KEPT_BLOCKS, || None);
        }
        let slot = &mut self.slots[b % KEPT_BLOCKS];
        if slot.as_ref().is_none_or(|k| k.index != b) {
            *slot = Some(KeptBlock {
                index: b,
                steps: p.integrate_block(b),
            });
        }
        &slot.as_ref().expect("just kept").steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlos_core::testfield::TestField;

    /// Three laps of route 1 with two stops on the way, and every step of its first pass.
    fn drive() -> (Profile, Timeline, Vec<Step>) {
        let tf: TestField =
            toml::from_str(include_str!("../../../configs/testfield.toml")).unwrap();
        let cfg: CampaignConfig = toml::from_str(
            "name = \"x\"\nroute = \"1\"\nlaps = 3\n[motion]\nstop_after_lap_s = 2.5\n",
        )
        .unwrap();
        let m = crate::sensors::motion_of(&cfg, &tf).unwrap();
        let (path, terrain) = (m.path().clone(), m.terrain().clone());
        let stops = [path.len() / 3.0, path.len() * 0.7];
        let (p, tl) = Profile::integrate(&cfg, path, terrain, &stops).unwrap();
        let hints = Hints::default();
        let on = Ground {
            path: &p.path,
            terrain: &p.terrain,
            here: &hints.here,
            ahead: &hints.ahead,
        };
        let mut d = Drive::new(hold_steps(cfg.motion.rest_before_s));
        let mut all = Vec::new();
        while let Some((step, _)) = d.next(&p.physics, &on).unwrap() {
            all.push(step);
        }
        (p, tl, all)
    }

    #[test]
    fn every_step_read_in_any_order_is_the_first_pass_step() {
        let (p, tl, all) = drive();
        assert_eq!(p.len(), all.len());
        assert!(
            p.len() > 2 * KEPT_BLOCKS * BLOCK,
            "the drive outgrows the kept blocks"
        );
        assert_eq!((tl.starts.len(), tl.stops.len()), (3, 3));
        assert!(
            (tl.t_end - p.len() as f64 * STEP).abs() < 1e-6,
            "t_end is the steps' end"
        );
        // a stride that jumps between blocks far apart (slots shared), then backwards
        let n = p.len();
        for k in 0..n {
            let i = (k * 7919) % n;
            assert_eq!(p.step(i), all[i], "step {i}");
        }
        for i in (0..n - 1).rev().step_by(997) {
            assert_eq!(p.pair(i), (all[i], all[i + 1]), "pair {i}");
        }
    }

    #[test]
    fn the_search_by_arc_length_finds_the_step_a_search_over_all_steps_finds() {
        let (p, _, all) = drive();
        let len = p.path.len();
        for k in 0..=2000 {
            // arc lengths on the grid, just below and just above stored ones, and beyond the ends
            let s = -1.0 + (len + 2.0) * k as f64 / 2000.0;
            let stored = all[(k * 131) % all.len()].s;
            for s in [s, stored, stored - 1e-12, stored + 1e-12] {
                assert_eq!(
                    p.first_reaching(s),
                    all.partition_point(|x| x.s < s),
                    "s = {s}"
                );
            }
        }
    }
}
