//! The table of `make generalize` (pipelines/generalize.sh): over varied campaigns, per route and
//! run, the median, p90 and max of the xy MQA and the yaw MQA at the crossings, and of every
//! clock's mapping error against the truth; the adaptive filters' xy against the IKF's on the
//! same campaign; and which runs produced no track.
//!
//! Usage: generalize_table DIR CAMPAIGN... > table.md   (each DIR/CAMPAIGN/eval/ from evaluate)

use nlos_io::Table;
use std::collections::BTreeMap;
use std::path::Path;

/// Median, p90 (nearest rank) and max of the finite values, and how many there are.
struct Stats {
    n: usize,
    median: f64,
    p90: f64,
    max: f64,
}

fn stats(v: &[f64]) -> Stats {
    let mut x: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    x.sort_by(f64::total_cmp);
    let rank = |p: f64| x[((p * x.len() as f64).ceil() as usize).clamp(1, x.len()) - 1];
    if x.is_empty() {
        return Stats {
            n: 0,
            median: f64::NAN,
            p90: f64::NAN,
            max: f64::NAN,
        };
    }
    Stats {
        n: x.len(),
        median: rank(0.5),
        p90: rank(0.9),
        max: x[x.len() - 1],
    }
}

fn route_of(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("campaign.toml")).unwrap_or_default();
    text.lines()
        .find_map(|l| {
            l.strip_prefix("route = ")
                .map(|r| r.trim_matches('"').to_string())
        })
        .unwrap_or_else(|| "?".into())
}

/// A clock's campaigns with a bound stated by sync, those whose error lies within it, and the
/// largest bound (ms).
#[derive(Default)]
struct Bounded {
    campaigns: usize,
    within: usize,
    largest_ms: f64,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((dir, campaigns)) = args.split_first() else {
        eprintln!("usage: generalize_table DIR CAMPAIGN...");
        std::process::exit(2);
    };
    // (route, run) → xy and yaw per campaign; clock → mapping errors
    let mut xy: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let mut yaw: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let mut clocks: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut bounded: BTreeMap<String, Bounded> = BTreeMap::new();
    // AKF run → (campaign, its xy over the IKF's, `milps`)
    let mut akf: BTreeMap<String, Vec<(String, f64)>> = BTreeMap::new();
    let mut per_route: BTreeMap<String, usize> = BTreeMap::new();
    let mut no_eval = Vec::new();
    for c in campaigns {
        let d = Path::new(dir).join(c);
        let route = route_of(&d);
        *per_route.entry(route.clone()).or_default() += 1;
        let Ok(s) = Table::read(&d.join("eval/summary.csv")) else {
            no_eval.push(c.clone());
            continue;
        };
        let (runs, x, y) = (
            s.strs("run").unwrap(),
            s.opt_f64s("mqa_xy_m").unwrap(),
            s.opt_f64s("mqa_yaw_deg").unwrap(),
        );
        let ikf = runs.iter().position(|r| r == "milps").and_then(|i| x[i]);
        for i in 0..runs.len() {
            if let (true, Some(a), Some(b)) = (runs[i].starts_with("milps-akf"), x[i], ikf) {
                akf.entry(runs[i].clone())
                    .or_default()
                    .push((c.clone(), a / b));
            }
            let key = (route.clone(), runs[i].clone());
            xy.entry(key.clone())
                .or_default()
                .push(x[i].unwrap_or(f64::NAN));
            yaw.entry(key).or_default().push(y[i].unwrap_or(f64::NAN));
        }
        if let Ok(t) = Table::read(&d.join("eval/clocks.csv")) {
            let (n, e) = (t.strs("clock").unwrap(), t.f64s("max_error_ms").unwrap());
            let b = t
                .f64s_with_nan("bound_ms")
                .unwrap_or_else(|_| vec![f64::NAN; n.len()]);
            for i in 0..n.len() {
                clocks.entry(n[i].clone()).or_default().push(e[i]);
                if b[i].is_finite() {
                    let w = bounded.entry(n[i].clone()).or_default();
                    w.campaigns += 1;
                    w.within += usize::from(e[i] <= b[i]);
                    w.largest_ms = w.largest_ms.max(b[i]);
                }
            }
        }
    }
    println!("| route | run | tracks | xy median (m) | xy p90 (m) | xy max (m) | yaw median (°) | yaw p90 (°) | yaw max (°) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for ((route, run), v) in &xy {
        let (a, b) = (stats(v), stats(&yaw[&(route.clone(), run.clone())]));
        let of = per_route[route];
        println!(
            "| {route} | {run} | {}/{of} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} |",
            a.n, a.median, a.p90, a.max, b.median, b.p90, b.max
        );
    }
    // every route pooled, per run
    let mut pooled: BTreeMap<String, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for ((route, run), v) in &xy {
        let e = pooled.entry(run.clone()).or_default();
        e.0.extend(v);
        e.1.extend(&yaw[&(route.clone(), run.clone())]);
    }
    let total: usize = per_route.values().sum();
    println!("\nAll routes pooled:\n");
    println!("| run | tracks | xy median (m) | xy p90 (m) | xy max (m) | yaw median (°) | yaw p90 (°) | yaw max (°) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for (run, (x, y)) in &pooled {
        let (a, b) = (stats(x), stats(y));
        println!(
            "| {run} | {}/{total} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} |",
            a.n, a.median, a.p90, a.max, b.median, b.p90, b.max
        );
    }
    println!("\n| clock | campaigns | mapping error median (ms) | p90 (ms) | max (ms) | within sync's bound | largest bound (ms) |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (c, v) in &clocks {
        let s = stats(v);
        let (within, largest) = match bounded.get(c) {
            Some(w) => (
                format!("{}/{}", w.within, w.campaigns),
                format!("{:.2}", w.largest_ms),
            ),
            None => ("–".into(), "–".into()),
        };
        println!(
            "| {c} | {} | {:.2} | {:.2} | {:.2} | {within} | {largest} |",
            s.n, s.median, s.p90, s.max
        );
    }
    println!(
        "\nThe adaptive filters against the IKF (`milps`) on the same campaign, xy MQA ratio:\n"
    );
    println!("| run | campaigns | median | max | worst campaign | above 2 |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for (run, v) in &akf {
        let ratios: Vec<f64> = v.iter().map(|(_, r)| *r).collect();
        let s = stats(&ratios);
        let worst = v
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|w| w.0.as_str());
        let above = ratios.iter().filter(|r| **r > 2.0).count();
        println!(
            "| {run} | {} | {:.2} | {:.2} | {} | {above} |",
            s.n,
            s.median,
            s.max,
            worst.unwrap_or("-")
        );
    }
    if !no_eval.is_empty() {
        println!(
            "\nNo evaluation (the chain stopped): {}",
            no_eval.join(", ")
        );
    }
}
