//! The linear Kalman filter and RTS smoother of nlos-core (`kalman::kf_rts`) on a constant-velocity
//! model, for the cross-check against filterpy (`pipelines/crosscheck-filterpy.sh`).
//!
//! usage: kf_linear IN.csv OUT.csv DT Q R
//!   IN.csv: one column `z` (position measurements, one per step); prior x0 = (z0, 0), P0 = diag(R, 1)
//!   OUT.csv: x_f, v_f, x_s, v_s per step (filtered and smoothed); the time of the filter and
//!   smoother is printed on stdout in seconds.

use nalgebra::{DMatrix, DVector};
use nlos_core::kalman::{kf_rts, Linear};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() != 6 {
        eprintln!("usage: kf_linear IN.csv OUT.csv DT Q R");
        std::process::exit(2);
    }
    let (dt, q, r): (f64, f64, f64) = (
        a[3].parse().unwrap(),
        a[4].parse().unwrap(),
        a[5].parse().unwrap(),
    );
    let text = std::fs::read_to_string(&a[1]).expect("read IN.csv");
    let z: Vec<DVector<f64>> = text
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| DVector::from_vec(vec![l.trim().parse::<f64>().expect("a number")]))
        .collect();
    let m = Linear {
        f: DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]),
        q: DMatrix::from_row_slice(2, 2, &[dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt]) * q,
        h: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        r: DMatrix::from_row_slice(1, 1, &[r]),
    };
    let x0 = DVector::from_vec(vec![z[0][0], 0.0]);
    let p0 = DMatrix::from_diagonal(&DVector::from_vec(vec![r, 1.0]));
    let t0 = std::time::Instant::now();
    let run = kf_rts(&m, &x0, &p0, &z);
    let secs = t0.elapsed().as_secs_f64();
    let mut out = String::from("x_f,v_f,x_s,v_s\n");
    for k in 0..z.len() {
        out.push_str(&format!(
            "{:.17e},{:.17e},{:.17e},{:.17e}\n",
            run.xf[k][0], run.xf[k][1], run.xs[k][0], run.xs[k][1]
        ));
    }
    std::fs::write(&a[2], out).expect("write OUT.csv");
    println!("{secs}");
}
