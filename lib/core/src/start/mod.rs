//! The start heading from the data (beyond the seed, which started from a known pose): a bank of
//! filters, each started at rest on the start point with another heading, run over the first
//! stretch of motion against the observations (UWB slots or MILPS cycles), and scored by the
//! readings' robust misfit; the best heading is refined on a finer grid.

mod bank;

use crate::dr::Signals;
use crate::fusion::{Event, FuseConfig, Geometry};
use bank::{Bank, Bound};
use nalgebra::Vector3;

/// How the heading search runs.
#[derive(Debug, Clone, Copy)]
pub struct SearchConfig {
    /// seconds of data after the first motion that each candidate is scored on
    pub window_s: f64,
    /// the coarse grid's step, rad (candidates all round)
    pub coarse_step: f64,
    /// the fine grid's step, rad, over ± one coarse step about the best coarse heading
    pub fine_step: f64,
    /// a reading costs min(z², cap): a rejected or gross reading costs the cap
    pub cap: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            window_s: 60.0,
            coarse_step: 15f64.to_radians(),
            fine_step: 2.5f64.to_radians(),
            cap: 9.0,
        }
    }
}

/// One candidate heading and its score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// heading, rad
    pub yaw: f64,
    /// summed robust misfit of the readings in the window
    pub cost: f64,
    /// readings offered in the window (up to where its run stopped)
    pub readings: usize,
    /// the run took the whole window; false: it stopped once its misfit passed the best
    /// complete candidate's, and `cost` is a lower bound (it could be neither chosen nor the
    /// runner-up)
    pub complete: bool,
}

/// The search's result.
#[derive(Debug, Clone)]
pub struct HeadingSearch {
    /// the chosen heading, rad
    pub yaw: f64,
    /// its score, and the runner-up's from outside ± 2 coarse steps (how clear the choice is)
    pub cost: f64,
    /// the best cost more than two coarse steps away from the chosen heading
    pub runner_up: f64,
    /// `runner_up` is a lower bound: every heading that far away stopped early (its misfit
    /// was already past the best complete one's)
    pub runner_up_bound: bool,
    /// the window scored, s (reference clock)
    pub window: (f64, f64),
    /// every candidate, coarse then fine
    pub candidates: Vec<Candidate>,
}

/// The grid neighbours of heading `yaw` (a fine step either side) that the parabola reads, run
/// whole where their runs stopped early.
fn finish_neighbours(bank: &Bank, all: &mut [Candidate], yaw: f64, step: f64) {
    for d in [-step, step] {
        let at = all
            .iter()
            .position(|c| (crate::rotation::wrap_pi(c.yaw - yaw) - d).abs() < 1e-9);
        if let Some(i) = at.filter(|&i| !all[i].complete) {
            all[i] = bank.score_whole(all[i].yaw);
        }
    }
}

/// The minimum of the parabola through the best grid heading and its two fine-grid neighbours
/// (a step apart), within half a step of it; the grid heading where a neighbour is missing or
/// the three do not curve upwards.
fn refine(all: &[Candidate], b: Candidate, step: f64) -> Candidate {
    let near = |d: f64| {
        all.iter()
            .find(|c| (crate::rotation::wrap_pi(c.yaw - b.yaw) - d).abs() < 1e-9)
            .map(|c| c.cost)
    };
    let (Some(lo), Some(hi)) = (near(-step), near(step)) else {
        return b;
    };
    let curv = lo - 2.0 * b.cost + hi;
    if curv <= 0.0 {
        return b;
    }
    let off = (0.5 * step * (lo - hi) / curv).clamp(-0.5 * step, 0.5 * step);
    Candidate {
        yaw: crate::rotation::wrap_pi(b.yaw + off),
        ..b
    }
}

/// What the heading search runs on: the processed IMU from the start, the first start of motion
/// and the start position, the filter's configuration and geometry, and the readings.
#[derive(Clone, Copy)]
pub struct HeadingProblem<'a> {
    /// the processed IMU signals
    pub sig: &'a Signals,
    /// their times, s
    pub t: &'a [f64],
    /// the first start of motion, s (reference clock)
    pub motion_start: f64,
    /// the start position, m
    pub pos: &'a Vector3<f64>,
    /// the filter's configuration
    pub cfg: &'a FuseConfig,
    /// sensors, levers, coils
    pub geo: &'a Geometry,
    /// the readings (UWB, MILPS, baselines), in any order
    pub events: &'a [Event],
}

/// The samples a search scores: from the first at or after the motion's start (`i0`) to `k`
/// (exclusive), the `window_s` after it, and the readings up to `t_end`.
struct Window {
    i0: usize,
    k: usize,
    t_end: f64,
}

impl Window {
    fn of(hp: &HeadingProblem, sc: &SearchConfig) -> Self {
        Self::at(hp.t, hp.motion_start, sc)
    }

    fn at(t: &[f64], motion_start: f64, sc: &SearchConfig) -> Self {
        let i0 = t
            .partition_point(|&x| x < motion_start)
            .min(t.len().saturating_sub(1));
        let t_end = t[i0] + sc.window_s;
        let k = t.partition_point(|&x| x <= t_end).max(i0 + 1);
        Self { i0, k, t_end }
    }
}

/// The samples a search from `motion_start` reads of the signals: the first this many (a
/// caller that streams the signals keeps them whole).
pub fn window_samples(t: &[f64], motion_start: f64, sc: &SearchConfig) -> usize {
    Window::at(t, motion_start, sc).k
}

/// A fingerprint of everything [`search_heading`] reads (the window's signals, times and
/// readings, the start point, configuration, geometry and search settings): two problems with
/// the same fingerprint have the same search, so a caller may keep its result (fuse shares one
/// search between a campaign's runs).
pub fn fingerprint(hp: &HeadingProblem, sc: &SearchConfig) -> u64 {
    use std::fmt::Write;
    let w = Window::of(hp, sc);
    let mut h = crate::rng::Fnv1a::new();
    // the window's samples by their bits, the rest by its Debug form (f64 print exactly)
    h.f64s(&hp.t[..w.k]);
    for col in hp.sig.f64_columns() {
        h.f64s(&col[..w.k.min(col.len())]);
    }
    let level = &hp.sig.gravity.level;
    let flags: Vec<u8> = level[..w.k.min(level.len())]
        .iter()
        .map(|&b| b as u8)
        .collect();
    h.bytes(&flags);
    let ev: Vec<&Event> = hp.events.iter().filter(|e| e.t() <= w.t_end).collect();
    let _ = write!(
        h,
        "{:?}|{:?}|{:?}|{:?}|{:?}|{:?}",
        w.i0, hp.pos, hp.cfg, hp.geo, ev, sc
    );
    h.0
}

/// Search the start heading (see the module doc) over the `window_s` after `motion_start` (the
/// first start of motion, reference clock, s: [`crate::sync::motion_events`]); `None` when the
/// window holds no reading.
pub fn search_heading(hp: &HeadingProblem, sc: &SearchConfig) -> Option<HeadingSearch> {
    let HeadingProblem {
        sig,
        t,
        pos,
        cfg,
        geo,
        events,
        ..
    } = *hp;
    let w = Window::of(hp, sc);
    let (i0, k, t_end) = (w.i0, w.k, w.t_end);
    // the window's signals: a caller that kept exactly them lends them
    let sig_k = match sig.dt.len() == k {
        true => std::borrow::Cow::Borrowed(sig),
        false => std::borrow::Cow::Owned(sig.prefix(k)),
    };
    let mut ev: Vec<Event> = events.iter().filter(|e| e.t() <= t_end).cloned().collect();
    // the filter takes its events in time order; a caller's may come a kind at a time
    ev.sort_by(|a, b| a.t().total_cmp(&b.t()));
    if ev
        .iter()
        .all(|e| matches!(e, Event::Baro { .. } | Event::Nhc { .. }))
    {
        return None; // nothing in the window could tell one heading from another
    }
    let mut cfg = cfg.clone();
    cfg.filter.failure_prob = 0.0;
    // a wrong heading's misfit is what tells it apart: no re-run with a widened prior after a
    // lost lock (it let a wrong heading recover and cost each candidate a third more steps)
    cfg.integrity.max_rejected = 0;
    let n_coarse = (std::f64::consts::TAU / sc.coarse_step).round().max(1.0) as usize;
    let coarse_yaws: Vec<f64> = (0..n_coarse)
        .map(|i| crate::rotation::wrap_pi(i as f64 * sc.coarse_step))
        .collect();
    let bank = Bank {
        sig: &sig_k,
        t: &t[..k],
        i0,
        pos: *pos,
        cfg: &cfg,
        geo,
        events: &ev,
        cap: sc.cap,
        dt: crate::dr::median_dt(&t[..k]),
    };
    let coarse = bank.score(&coarse_yaws, Bound::Probed).candidates;
    if coarse.iter().all(|c| c.readings == 0) {
        return None;
    }
    let best = |cs: &[Candidate]| -> Candidate {
        *cs.iter()
            .min_by(|a, b| a.cost.total_cmp(&b.cost))
            .expect("candidates")
    };
    let b0 = best(&coarse);
    let n_fine = (sc.coarse_step / sc.fine_step).round() as i64;
    // the headings the coarse grid scored already (the best, and its neighbours where the fine
    // step divides the coarse one) are not run again
    let scored = |y: f64| {
        coarse
            .iter()
            .any(|c| crate::rotation::wrap_pi(c.yaw - y).abs() < 1e-9)
    };
    let fine_yaws: Vec<f64> = (-n_fine..=n_fine)
        .map(|j| crate::rotation::wrap_pi(b0.yaw + j as f64 * sc.fine_step))
        .filter(|&y| !scored(y))
        .collect();
    let fine = bank.score(&fine_yaws, Bound::Known(b0.cost)).candidates;
    let mut all = coarse;
    all.extend(fine);
    let grid_best = best(&all);
    finish_neighbours(&bank, &mut all, grid_best.yaw, sc.fine_step);
    let chosen = refine(&all, grid_best, sc.fine_step);
    let far =
        |c: &Candidate| crate::rotation::wrap_pi(c.yaw - chosen.yaw).abs() > 2.0 * sc.coarse_step;
    let runner = all
        .iter()
        .filter(|c| far(c))
        .min_by(|a, b| a.cost.total_cmp(&b.cost));
    Some(HeadingSearch {
        yaw: chosen.yaw,
        cost: chosen.cost,
        runner_up: runner.map_or(f64::INFINITY, |c| c.cost),
        runner_up_bound: runner.is_some_and(|c| !c.complete),
        window: (t[i0], t[k - 1]),
        candidates: all,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dr::Start;
    use crate::fusion;

    #[test]
    fn the_parabola_finds_the_minimum_between_grid_points() {
        let step = 0.1;
        let truth = 0.73;
        let c = |yaw: f64| Candidate {
            yaw,
            cost: 5.0 + 40.0 * (yaw - truth).powi(2),
            readings: 10,
            complete: true,
        };
        let all: Vec<Candidate> = (0..20).map(|i| c(i as f64 * step)).collect();
        let b = *all.iter().min_by(|a, b| a.cost.total_cmp(&b.cost)).unwrap();
        assert!((b.yaw - 0.7).abs() < 1e-12);
        let r = refine(&all, b, step);
        assert!((r.yaw - truth).abs() < 1e-9, "{}", r.yaw);
        // at the edge of the grid, no neighbour: the grid point
        let edge = refine(&all[..8], all[7], step);
        assert_eq!(edge.yaw, all[7].yaw);
    }

    /// Signals of a platform at rest and level, `n` samples 5 ms apart.
    fn at_rest(n: usize) -> Signals {
        let zeros = || vec![0.0; n];
        let chan = || crate::inertial::Channel {
            smooth: zeros(),
            var: zeros(),
            extracted: zeros(),
        };
        Signals {
            dt: vec![0.005; n],
            gyr: [chan(), chan(), chan()],
            gravity: crate::inertial::Gravity {
                roll: zeros(),
                pitch: zeros(),
                level: vec![true; n],
                dynamic: [zeros(), zeros(), zeros()],
            },
            acc: [chan(), chan(), chan()],
            acc_raw_var: [zeros(), zeros(), zeros()],
        }
    }

    /// A tag's UWB slot at `t` seen by every sensor of `geo`, the platform at `pos` facing `yaw`.
    fn slot_at(t: f64, geo: &Geometry, pos: &Vector3<f64>, yaw: f64) -> Event {
        let tag =
            pos + nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * geo.levers[0];
        let readings = (geo.sensors.iter().enumerate())
            .map(|(i, s)| crate::fusion::UwbReading {
                sensor: i,
                azimuth: crate::obs::aoa_azimuth(&tag, &s.pos, s.yaw),
                elevation: crate::obs::aoa_elevation(&tag, &s.pos, s.pitch),
                tdoa: None,
            })
            .collect();
        Event::Uwb {
            t,
            tag: 0,
            readings,
        }
    }

    /// A platform at rest facing 40° for 10 s at 200 Hz: its UWB slots seen by two sensors and
    /// its baselines, given a kind at a time (as fuse loads them).
    struct AtRest {
        t: Vec<f64>,
        sig: Signals,
        geo: Geometry,
        pos: Vector3<f64>,
        yaw: f64,
        by_kind: Vec<Event>,
    }

    fn at_rest_problem() -> AtRest {
        let n = 2000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
        let sensor = |x: f64, yaw: f64| crate::obs::Sensor {
            pos: Vector3::new(x, 3.0, 3.0),
            yaw,
            pitch: -0.785,
        };
        let geo = Geometry {
            sensors: vec![sensor(12.0, 2.6), sensor(7.0, 0.4)],
            levers: vec![Vector3::new(0.4, 0.1, 0.2)],
            coils: Vec::new(),
        };
        let (pos, yaw) = (Vector3::new(10.0, 2.0, 0.3), 40f64.to_radians());
        let mut by_kind: Vec<Event> = (1..18)
            .map(|i| slot_at(0.5 * i as f64, &geo, &pos, yaw))
            .collect();
        by_kind.extend((1..9).map(|i| Event::Baseline {
            t: 0.25 + i as f64,
            r: Vector3::new(yaw.cos(), yaw.sin(), 0.0),
            cov: nalgebra::Matrix3::identity() * 1e-3,
        }));
        AtRest {
            t,
            sig: at_rest(n),
            geo,
            pos,
            yaw,
            by_kind,
        }
    }

    #[test]
    fn the_readings_are_taken_in_time_order_whatever_order_they_come_in() {
        let p = at_rest_problem();
        let mut in_order = p.by_kind.clone();
        in_order.sort_by(|a, b| a.t().total_cmp(&b.t()));
        assert_ne!(in_order, p.by_kind);
        let cfg = FuseConfig::default();
        let sc = SearchConfig {
            window_s: 8.0,
            ..Default::default()
        };
        let search = |events: &[Event]| {
            let hp = HeadingProblem {
                sig: &p.sig,
                t: &p.t,
                motion_start: 0.5,
                pos: &p.pos,
                cfg: &cfg,
                geo: &p.geo,
                events,
            };
            search_heading(&hp, &sc).expect("readings in the window")
        };
        let (a, b) = (search(&in_order), search(&p.by_kind));
        assert_eq!(a.candidates, b.candidates);
        assert_eq!(a.yaw.to_bits(), b.yaw.to_bits());
        let off = crate::rotation::wrap_pi(a.yaw - p.yaw).to_degrees();
        assert!(off.abs() < 2.5, "{}", a.yaw.to_degrees());
    }

    #[test]
    fn runs_stopped_at_the_bound_change_no_choice_and_no_thread_count_changes_them() {
        let p = at_rest_problem();
        let mut events = p.by_kind.clone();
        events.sort_by(|a, b| a.t().total_cmp(&b.t()));
        let cfg = FuseConfig::default();
        let bank = Bank {
            sig: &p.sig,
            t: &p.t,
            i0: 100,
            pos: p.pos,
            cfg: &cfg,
            geo: &p.geo,
            events: &events,
            cap: 9.0,
            dt: crate::dr::median_dt(&p.t),
        };
        let yaws: Vec<f64> = (0..24)
            .map(|i| (i as f64 * 15.0 - 165.0).to_radians())
            .collect();
        let whole = bank.score(&yaws, Bound::Known(f64::INFINITY)).candidates;
        let in_pool = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| bank.score(&yaws, Bound::Probed))
        };
        let bounded = in_pool(2);
        assert_eq!(in_pool(1).candidates, bounded.candidates);
        assert!(whole.iter().all(|c| c.complete));
        let best = |cs: &[Candidate]| {
            cs.iter()
                .min_by(|a, b| a.cost.total_cmp(&b.cost))
                .copied()
                .unwrap()
        };
        assert_eq!(best(&bounded.candidates), best(&whole));
        assert_eq!(bounded.bound, best(&whole).cost);
        let stopped = bounded.candidates.iter().filter(|c| !c.complete).count();
        assert!(stopped >= 12, "only {stopped} of 24 runs stopped early");
        // the misfit and readings where a whole run first passes `bound` after `t_from`
        let first_past = |yaw: f64, bound: f64, t_from: f64| {
            let start = Start::at_rest(p.pos, yaw);
            let inputs = fusion::Inputs {
                t: &p.t,
                dt: crate::dr::median_dt(&p.t),
                start: &start,
                cfg: &cfg,
                geo: &p.geo,
                events: &events,
                smooth: false,
            };
            let (mut cost, mut readings) = (0.0, 0);
            for d in fusion::run(&inputs, &p.sig, |_| {}).diag {
                let past = |cost: f64| d.t > t_from && cost > bound;
                if past(cost) {
                    break;
                }
                if let Some((c, n)) = bank::reading_misfit(&d, 9.0) {
                    (cost, readings) = (cost + c, readings + n);
                }
                if past(cost) {
                    break;
                }
            }
            (cost, readings)
        };
        // (the probes run whole whatever their misfit)
        let check = |scored: &bank::Scored, t_from: f64, probed: bool| {
            for (b, w) in scored.candidates.iter().zip(&whole) {
                if b.complete {
                    assert_eq!(b, w);
                    assert!(probed || b.cost <= scored.bound);
                } else {
                    let past = first_past(b.yaw, scored.bound, t_from);
                    assert_eq!((b.cost, b.readings), past, "{w:?}");
                    assert!(b.cost > scored.bound && b.cost <= w.cost);
                }
            }
        };
        // ranked whole to the rank's end, then stopped at the first reading past the bound
        check(&bounded, p.t[bank.rank_end() - 1], true);
        // a known bound: one candidate's whole misfit, which that one reaches and does not pass
        let mut costs: Vec<f64> = whole.iter().map(|c| c.cost).collect();
        costs.sort_by(f64::total_cmp);
        let known = bank.score(&yaws, Bound::Known(costs[12]));
        check(&known, f64::NEG_INFINITY, false);
        assert_eq!(known.candidates.iter().filter(|c| c.complete).count(), 13);
    }

    /// Signals that refuse a row the run said it would not read again.
    struct Forgetful<'a> {
        sig: &'a Signals,
        gone: usize,
    }

    impl crate::dr::SignalRows for Forgetful<'_> {
        fn len(&self) -> usize {
            self.sig.dt.len()
        }
        fn row(&mut self, k: usize) -> crate::dr::SignalRow {
            assert!(
                k >= self.gone,
                "row {k} read after the rows before {} were let go",
                self.gone
            );
            self.sig.row(k)
        }
        fn forget_before(&mut self, k: usize) {
            self.gone = self.gone.max(k);
        }
    }

    #[test]
    fn a_rerun_after_a_lost_lock_reads_no_row_the_run_let_go() {
        // 60 s at rest, a slot every 50 ms (the checkpoints' queue is full by 26 s), and from
        // 40.85 s slots 3 m off: the lock is lost at 41 s, just after the run let rows go (at
        // sample 8192, 40.96 s), and the run goes back to a checkpoint before both
        let p = at_rest_problem();
        let n = 12_000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
        let sig = at_rest(n);
        let off = p.pos + Vector3::new(3.0, 0.0, 0.0);
        let events: Vec<Event> = (1..1200)
            .map(|i| {
                let ti = 0.05 * i as f64;
                slot_at(ti, &p.geo, if ti < 40.84 { &p.pos } else { &off }, p.yaw)
            })
            .collect();
        let start = Start::at_rest(p.pos, p.yaw);
        let inputs = fusion::Inputs {
            t: &t,
            dt: crate::dr::median_dt(&t),
            start: &start,
            cfg: &FuseConfig::default(),
            geo: &p.geo,
            events: &events,
            smooth: true,
        };
        let whole = fusion::run(&inputs, &sig, |_| {});
        let mut forgetful = Forgetful { sig: &sig, gone: 0 };
        let mut nodes = Vec::new();
        let kept = fusion::run_with(&inputs, &mut forgetful, &mut nodes, Vec::new(), |_| {});
        let rerun = whole.lost_locks.first().and_then(|l| l.rerun_from_t);
        assert!(rerun.is_some_and(|r| r < 40.96), "{:?}", whole.lost_locks);
        assert!(
            forgetful.gone > 2000,
            "rows before {} let go",
            forgetful.gone
        );
        assert_eq!(kept.rows, whole.rows);
        assert_eq!(kept.smooth_x, whole.smooth_x);
        assert_eq!(kept.lost_locks, whole.lost_locks);
        // the rows handed to a second thread while the smoother's pass runs are all of them
        let mut forgetful = Forgetful { sig: &sig, gone: 0 };
        let (beside, seen) = fusion::run_with_beside(
            &inputs,
            &mut forgetful,
            &mut Vec::new(),
            Vec::new(),
            |_| {},
            |rows: &mut Vec<_>, diag: &[_]| (rows.clone(), diag.len()),
        );
        assert_eq!(seen, (whole.rows.clone(), whole.diag.len()));
        assert_eq!(beside.rows, whole.rows);
        assert_eq!(beside.smooth_x, whole.smooth_x);
        assert_eq!(beside.smooth_sd, whole.smooth_sd);
    }

    #[test]
    #[should_panic(expected = "not in time order")]
    fn the_filter_refuses_events_out_of_time_order() {
        let n = 400;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
        let sig = at_rest(n);
        let start = Start::at_rest(Vector3::new(1.0, 2.0, 0.3), 0.0);
        let events = [
            Event::Baro { t: 1.0, z: 0.3 },
            Event::Baro { t: 0.5, z: 0.3 },
        ];
        let inputs = fusion::Inputs {
            t: &t,
            dt: crate::dr::median_dt(&t),
            start: &start,
            cfg: &FuseConfig::default(),
            geo: &Geometry::default(),
            events: &events,
            smooth: false,
        };
        fusion::run(&inputs, &sig, |_| {});
    }

    #[test]
    fn the_fingerprint_changes_with_every_sample_inside_the_window_and_no_other() {
        let n = 3000; // 30 s at 100 Hz; the window is the 10 s from 5 s
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let col = |c: f64| (0..n).map(|i| c + i as f64 * 1e-3).collect::<Vec<f64>>();
        let chan = |c: f64| crate::inertial::Channel {
            smooth: col(c),
            var: col(c + 1.0),
            extracted: col(c + 2.0),
        };
        let sig = Signals {
            dt: col(0.0),
            gyr: [chan(1.0), chan(2.0), chan(3.0)],
            gravity: crate::inertial::Gravity {
                roll: col(4.0),
                pitch: col(5.0),
                level: vec![false; n],
                dynamic: [col(6.0), col(7.0), col(8.0)],
            },
            acc: [chan(9.0), chan(10.0), chan(11.0)],
            acc_raw_var: [col(12.0), col(13.0), col(14.0)],
        };
        let (pos, cfg, geo) = (
            Vector3::new(1.0, 2.0, 0.3),
            FuseConfig::default(),
            Geometry::default(),
        );
        let sc = SearchConfig {
            window_s: 10.0,
            ..Default::default()
        };
        let fp = |sig: &Signals, t: &[f64]| {
            let hp = HeadingProblem {
                sig,
                t,
                motion_start: 5.0,
                pos: &pos,
                cfg: &cfg,
                geo: &geo,
                events: &[],
            };
            fingerprint(&hp, &sc)
        };
        let base = fp(&sig, &t);
        assert_eq!(fp(&sig.clone(), &t), base);
        assert_eq!(sig.f64_columns().len(), 27);
        // the first, a middle and the last column, at the window's first and last samples
        let edits: [fn(&mut Signals); 4] = [
            |s| s.dt[0] += 1e-12,
            |s| s.gyr[1].var[1400] += 1e-12,
            |s| s.acc_raw_var[2][1499] += 1e-12,
            |s| s.gravity.level[700] = true,
        ];
        for (k, edit) in edits.iter().enumerate() {
            let mut s2 = sig.clone();
            edit(&mut s2);
            assert_ne!(fp(&s2, &t), base, "edit {k}");
        }
        // after the window's end (15 s, sample 1500) nothing counts
        let mut s2 = sig.clone();
        s2.acc[2].extracted[2000] = 99.0;
        s2.gravity.level[2500] = true;
        let mut t2 = t.clone();
        t2[2999] += 0.001;
        assert_eq!(fp(&s2, &t2), base);
    }
}
