//! The fused overlapping-ADEV pass (`allan::deviations`, octave τ) on N samples of white noise,
//! repeated, timed per term (docs/benchmarks.md, "allan"): shows whether the pass is bound by the
//! arithmetic (the same ns per term for a signal that fits the cache) or by memory.
//!   cargo run --release -p nlos-core --example allan_terms -- [N] [REPEATS]
//! (RAYON_NUM_THREADS=1 for one thread)

use nlos_core::allan::{deviations, Kind, Prefix};
use std::time::Instant;

fn arg(i: usize, default: usize) -> usize {
    std::env::args()
        .nth(i)
        .map(|s| s.parse().expect("a count"))
        .unwrap_or(default)
}

fn main() {
    let (n, reps) = (arg(1, 50_000_000), arg(2, 1));
    let mut s = 12345u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let y: Vec<f64> = (0..n).map(|_| next()).collect();
    let p = Prefix::new(&y);
    let ms: Vec<usize> = std::iter::successors(Some(1usize), |m| Some(m * 2))
        .take_while(|&m| m <= n / 2)
        .collect();
    let t = Instant::now();
    let mut check = 0.0;
    for _ in 0..reps {
        let pts = deviations(&p, Kind::Oadev, &ms, 0.005, 0.683, &|_| ());
        check += pts.iter().map(|p| p.dev).sum::<f64>();
    }
    let secs = t.elapsed().as_secs_f64();
    let terms: f64 = ms.iter().map(|&m| (n + 1 - 2 * m) as f64).sum::<f64>() * reps as f64;
    println!(
        "{n} samples, {} τ, {reps} passes: {secs:.3} s, {:.3} ns per term (Σ dev {check:.6e})",
        ms.len(),
        secs / terms * 1e9
    );
}
