//! Throughput of `baseline-lsq`'s adjustment (epochs per second): the epochs of the simulated
//! route-3 campaign t3 (four tags, every sensor that sees them), approximate values from the truth.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::Vector3;
use nlos_core::baseline::{adjust, Obs, Options};
use nlos_core::obs::{Kind, Sensor};
use nlos_core::rotation::rot_matrix;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let camp = nlos_io::config::load_campaign(&root.join("configs/campaigns/t3.toml")).unwrap();
    let cfg = &camp.config;
    let sim = nlos_sim::simulate(cfg, &camp.testfield, cfg.seed, &mut |_, _| {}).unwrap();
    let sensors: Vec<Sensor> = camp
        .testfield
        .uwb_sensors
        .iter()
        .map(Sensor::from)
        .collect();
    let ix = |id: &str| {
        camp.testfield
            .uwb_sensors
            .iter()
            .position(|s| s.id == id)
            .unwrap()
    };
    let tag_ix = |id: &str| cfg.platform.tags.iter().position(|t| t.id == id).unwrap();
    let spu = cfg.uwb.slots_per_update as i64;
    let anchor = sim
        .uwb
        .iter()
        .map(|r| r.slot - tag_ix(&r.tag) as i64)
        .min()
        .unwrap();
    let sa = cfg.uwb.sigma_aoa_deg.to_radians();
    // group the readings into epochs; approximate corners from the truth at the epoch's slot
    let mut epochs: Vec<(Vec<Obs>, [Vector3<f64>; 4])> = Vec::new();
    let mut last = i64::MIN;
    for r in &sim.uwb {
        let e = (r.slot - anchor).div_euclid(spu);
        if e != last {
            let base = anchor + e * spu;
            let t = cfg.clocks.uwb.to_ref(base as f64 * cfg.uwb.slot_s);
            let k = ((t / 0.005).round() as usize).min(sim.truth.len() - 1);
            let s = &sim.truth[k];
            let x0 = [0, 1, 2, 3]
                .map(|j| s.pos + rot_matrix(&s.q) * Vector3::from(cfg.platform.tags[j].lever_m));
            epochs.push((Vec::new(), x0));
            last = e;
        }
        let obs = &mut epochs.last_mut().unwrap().0;
        let (tag, s) = (tag_ix(&r.tag), ix(&r.sensor));
        let o = |kind, value, sigma| Obs {
            tag,
            kind,
            value,
            sigma,
            shift: Vector3::zeros(),
        };
        obs.push(o(Kind::Azimuth(s), r.azimuth, sa));
        obs.push(o(Kind::Elevation(s), r.elevation, sa));
        if let (Some(rf), Some(v)) = (&r.tdoa_ref, r.tdoa) {
            obs.push(o(Kind::Tdoa(s, ix(rf)), v, cfg.uwb.sigma_tdoa_m));
        }
    }
    let opt = Options::default();
    let mut g = c.benchmark_group("baseline_lsq_t3");
    g.throughput(Throughput::Elements(epochs.len() as u64));
    g.sample_size(10);
    g.bench_function("adjust every epoch", |b| {
        b.iter(|| {
            epochs
                .iter()
                .map(|(obs, x0)| adjust(obs, &sensors, x0, &opt).iterations)
                .sum::<usize>()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
