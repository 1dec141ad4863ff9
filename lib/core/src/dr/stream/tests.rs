//! The stream gives the batch processing's numbers bit for bit, whatever the chunk size.

use super::process_chunked;
use crate::dr::{process, DrConfig, ImuSlices, Signals};
use crate::rng::Rng;
use crate::G0;

/// A drive of rests, gentle and firm starts and stops, curves and ramps, with sensor noise;
/// `seed` draws the sequence. Not physical: it exercises every stage's runs and windows.
fn drive(seed: u64, m: usize) -> (Vec<f64>, [Vec<f64>; 3], [Vec<f64>; 3]) {
    let mut rng = Rng::new(seed);
    let t: Vec<f64> = (0..m).map(|k| k as f64 * 0.005).collect();
    let mut acc = [vec![0.0; m], vec![0.0; m], vec![G0; m]];
    let mut gyr = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
    let mut k = 0;
    while k < m {
        let len = 200 + (rng.uniform() * 1600.0) as usize;
        let e = (k + len).min(m);
        let kind = (rng.uniform() * 6.0) as usize;
        let amp = 0.1 + rng.uniform() * 1.5;
        for j in k..e {
            let s = ((j - k) as f64 / len as f64 * std::f64::consts::PI).sin();
            match kind {
                0 => {}                          // rest
                1 => acc[0][j] += amp * 0.4 * s, // a gentle start or stop
                2 => acc[0][j] -= amp * s,
                3 => {
                    gyr[2][j] = amp * 0.5 * s;
                    acc[1][j] = amp * 0.8 * s;
                }
                4 => {
                    gyr[1][j] = 0.15 * amp * s;
                    acc[0][j] += G0 * 0.05 * amp * s;
                }
                _ => gyr[0][j] = -0.15 * amp * s,
            }
        }
        let moving = kind != 0;
        for j in k..e {
            let (sa, sg) = if moving {
                (0.05, 0.004)
            } else {
                (0.004, 0.0005)
            };
            for i in 0..3 {
                acc[i][j] += rng.gauss(sa);
                gyr[i][j] += rng.gauss(sg);
            }
        }
        k = e;
    }
    (t, acc, gyr)
}

fn assert_same(a: &Signals, b: &Signals, what: &str) {
    let (ca, cb) = (a.f64_columns(), b.f64_columns());
    assert_eq!(ca.len(), cb.len());
    for (i, (x, y)) in ca.iter().zip(&cb).enumerate() {
        assert_eq!(x.len(), y.len(), "{what}: column {i} length");
        for (k, (u, v)) in x.iter().zip(y.iter()).enumerate() {
            assert_eq!(
                u.to_bits(),
                v.to_bits(),
                "{what}: column {i}, sample {k}: {u} vs {v}"
            );
        }
    }
    assert_eq!(a.gravity.level, b.gravity.level, "{what}: level");
}

fn configs() -> Vec<(&'static str, DrConfig)> {
    let seedlike = DrConfig {
        tilt_smoothed_rates: false,
        start_acc_eps_mps2: 0.0,
        ..Default::default()
    };
    let corrupted = DrConfig {
        gyro_z_corruption_dps: 0.3,
        ..Default::default()
    };
    let wide = DrConfig {
        flank: 0.0,
        window: 11,
        start_window_s: 1.0,
        ..Default::default()
    };
    vec![
        ("default", DrConfig::default()),
        ("seed-like", seedlike),
        ("corrupted", corrupted),
        ("no flank", wide),
    ]
}

#[test]
fn chunked_processing_is_the_batch_processing_bit_for_bit() {
    for seed in [1, 2, 3] {
        let m = 24_000 + seed as usize * 777;
        let (t, acc, gyr) = drive(seed, m);
        let imu = ImuSlices {
            t: &t,
            acc: [&acc[0], &acc[1], &acc[2]],
            gyr: [&gyr[0], &gyr[1], &gyr[2]],
        };
        for (name, cfg) in configs() {
            let whole = process(&imu, &cfg);
            // the drive has what the stream must wait for: extracted peaks, gentle starts,
            // level runs and tilts
            let nonzero = |v: &[f64]| v.iter().filter(|x| **x != 0.0).count();
            assert!(nonzero(&whole.acc[0].extracted) > 100, "{name}: no peaks");
            assert!(whole.gravity.level.iter().any(|l| *l));
            let g = &whole.gravity;
            let tilt = g
                .pitch
                .iter()
                .chain(&g.roll)
                .fold(0.0f64, |a, p| a.max(p.abs()));
            assert!(tilt > 1e-3, "{name}: max tilt {tilt}");
            for chunk in [1, 5, 200, 4096, m] {
                let streamed = process_chunked(&imu, &cfg, chunk);
                assert_same(
                    &whole,
                    &streamed,
                    &format!("seed {seed}, {name}, chunk {chunk}"),
                );
            }
        }
    }
}

#[test]
fn the_gentle_starts_reach_into_the_stream_as_in_the_batch() {
    // with the extension off the forward extraction differs: the drive has gentle starts
    let (t, acc, gyr) = drive(7, 30_000);
    let imu = ImuSlices {
        t: &t,
        acc: [&acc[0], &acc[1], &acc[2]],
        gyr: [&gyr[0], &gyr[1], &gyr[2]],
    };
    let cfg = DrConfig::default();
    let mut off = cfg.clone();
    off.start_acc_eps_mps2 = 0.0;
    let (on_b, off_b) = (process(&imu, &cfg), process(&imu, &off));
    assert_ne!(on_b.acc[0].extracted, off_b.acc[0].extracted);
    assert_same(&on_b, &process_chunked(&imu, &cfg, 333), "gentle on");
}

#[test]
fn a_stream_holds_its_windows_not_the_recording() {
    let (t, acc, gyr) = drive(4, 40_000);
    let cfg = DrConfig::default();
    let mut s = super::SignalStream::new(&cfg, 0.005);
    let mut max_pending = 0;
    for a in (0..t.len()).step_by(500) {
        let b = (a + 500).min(t.len());
        s.push(&ImuSlices {
            t: &t[a..b],
            acc: [&acc[0][a..b], &acc[1][a..b], &acc[2][a..b]],
            gyr: [&gyr[0][a..b], &gyr[1][a..b], &gyr[2][a..b]],
        });
        let ready = s.take().dt.len();
        max_pending = max_pending.max(b - s.taken);
        assert!(ready <= b);
    }
    // the longest wait is a rest run, a start window and a smoothing window, far below 40 000
    assert!(max_pending < 8_000, "{max_pending} samples pending");
}

#[test]
fn a_gentle_stop_whose_flank_reaches_back_beyond_its_window_is_kept_whole() {
    // rest, 10 s of a slow deceleration of about 0.1 m/s² (below the gentle ε, above its
    // flank), a firmer 0.3 m/s² before the stop, rest: the kept stop's flank reaches back
    // beyond its 4 s window, over samples the stream may not give out before it sees the stop
    let m = 6_000;
    let t: Vec<f64> = (0..m).map(|k| k as f64 * 0.005).collect();
    let mut rng = Rng::new(11);
    let mut acc = [vec![0.0; m], vec![0.0; m], vec![G0; m]];
    let gyr = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
    for k in 0..m {
        let ts = t[k];
        let (a, noise) = match ts {
            x if x < 5.0 => (0.0, 0.002),
            x if x < 15.0 => (-0.1, 0.02),
            x if x < 16.0 => (-0.3, 0.02),
            _ => (0.0, 0.002),
        };
        acc[0][k] = a + rng.gauss(noise);
        acc[1][k] = rng.gauss(noise);
        acc[2][k] += rng.gauss(noise);
    }
    let imu = ImuSlices {
        t: &t,
        acc: [&acc[0], &acc[1], &acc[2]],
        gyr: [&gyr[0], &gyr[1], &gyr[2]],
    };
    let cfg = DrConfig::default();
    let whole = process(&imu, &cfg);
    let kept = whole.acc[0].extracted.iter().filter(|v| **v < 0.0).count();
    assert!(kept > 4 * 200, "the stop's flank covers {kept} samples");
    for chunk in [1, 50, 700] {
        assert_same(
            &whole,
            &process_chunked(&imu, &cfg, chunk),
            &format!("chunk {chunk}"),
        );
    }
}
