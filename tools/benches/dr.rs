//! Throughput of the dead reckoning (issue: "IMU samples per second for the full prediction with
//! covariance"): the seed's processing (5.2) and the prediction with covariance (5.22)/(5.52) on
//! the simulated trajectory 2 (661 s, 132 000 samples at 200 Hz). `make bench` runs it.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use nalgebra::Vector3;
use nlos_core::dr::{self, DrConfig, ImuSlices, Start};
use std::path::Path;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let camp = nlos_io::config::load_campaign(&root.join("configs/campaigns/t2.toml")).unwrap();
    let sim = nlos_sim::simulate(
        &camp.config,
        &camp.testfield,
        camp.config.seed,
        &mut |_, _| {},
    )
    .unwrap();
    let imu = &sim.imu_mobile;
    let slices = ImuSlices {
        t: &imu.t,
        acc: [&imu.acc[0], &imu.acc[1], &imu.acc[2]],
        gyr: [&imu.gyr[0], &imu.gyr[1], &imu.gyr[2]],
    };
    let cfg = DrConfig::default();
    let start = Start::at_rest(Vector3::new(9.0, 2.0, 0.1), 0.0);
    let n = imu.t.len() as u64;
    let mut g = c.benchmark_group("dead_reckoning_t2");
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    g.bench_function("process (5.2)", |b| b.iter(|| dr::process(&slices, &cfg)));
    // the same numbers a chunk of 65 536 samples at a time, as fuse's Kalman methods make them
    g.bench_function("process (5.2), streamed", |b| {
        b.iter(|| dr::process_chunked(&slices, &cfg, 1 << 16))
    });
    let sig = dr::process(&slices, &cfg);
    g.bench_function("predict+covariance (5.22, 5.52)", |b| {
        b.iter_batched(
            || (),
            |_| dr::run(&sig, &imu.t, &start, &cfg, None, |_| {}),
            BatchSize::LargeInput,
        )
    });
    let seed = DrConfig {
        full_jacobian: false,
        ..DrConfig::default()
    };
    g.bench_function("predict+covariance, seed's Phi (5.30)", |b| {
        b.iter(|| dr::run(&sig, &imu.t, &start, &seed, None, |_| {}))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
