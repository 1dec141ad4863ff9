//! The filter's variants beside the plain IKF: the gyro z bias state, the adaptive factor of
//! (6.10)–(6.13), and the Student-t scale.

use nalgebra::{DMatrix, DVector};
use std::collections::VecDeque;

use super::config::FilterConfig;
use crate::motion::{self, Cov, State};

/// The gyro z bias state (`filter.gyro_z_bias`): its estimate, variance and cross-covariance
/// with the ten states, carried beside them and joined to them for an update.
#[derive(Debug, Clone)]
pub struct BiasState {
    /// estimate, rad/s
    pub bz: f64,
    /// variance, (rad/s)²
    pub pbb: f64,
    /// covariance with the ten states
    pub cxb: motion::StateVec,
    /// random-walk variance per second
    q_b: f64,
}

impl BiasState {
    /// The prior of `filter.sigma_gyro_z_bias_dps` and `gyro_z_bias_rw_dps`.
    pub fn new(cfg: &FilterConfig) -> Self {
        BiasState {
            bz: 0.0,
            pbb: cfg.sigma_gyro_z_bias_dps.to_radians().powi(2),
            cxb: motion::StateVec::zeros(),
            q_b: cfg.gyro_z_bias_rw_dps.to_radians().powi(2),
        }
    }

    /// One prediction step: x_k = f(x_{k−1}, φ̇ − b), so δx_k = F δx_{k−1} + g δb, P += F C gᵀ +
    /// g Cᵀ Fᵀ + g σ_b² gᵀ and C ← F C + g σ_b² (a ZUPT's velocity knows nothing of either).
    pub fn propagate(&mut self, p: &mut Cov, f: &Cov, zupt: bool, g: &motion::StateVec, dt: f64) {
        let mut fz = *f;
        if zupt {
            fz.fixed_rows_mut::<3>(3).fill(0.0);
        }
        let fc = fz * self.cxb;
        let add = fc * g.transpose() + g * fc.transpose() + g * g.transpose() * self.pbb;
        *p += (add + add.transpose()) * 0.5;
        self.cxb = fc + g * self.pbb;
        self.pbb += self.q_b * dt;
    }

    /// The eleven-state mean and covariance of an update.
    pub fn join(&self, x: &State, p: &Cov) -> (DVector<f64>, DMatrix<f64>) {
        let mut xa = DVector::zeros(11);
        xa.rows_mut(0, 10).copy_from(&dv(x));
        xa[10] = self.bz;
        let mut pa = DMatrix::zeros(11, 11);
        pa.view_mut((0, 0), (10, 10)).copy_from(&dm(p));
        pa.view_mut((0, 10), (10, 1)).copy_from(&self.cxb);
        pa.view_mut((10, 0), (1, 10))
            .copy_from(&self.cxb.transpose());
        pa[(10, 10)] = self.pbb;
        (xa, pa)
    }

    /// Take the bias back out of an updated eleven-state mean and covariance.
    pub fn split(&mut self, xu: &DVector<f64>, pu: &DMatrix<f64>) -> (State, Cov) {
        self.bz = xu[10];
        self.cxb = motion::StateVec::from_iterator((0..10).map(|i| pu[(i, 10)]));
        self.pbb = pu[(10, 10)];
        (
            to_state(&xu.rows(0, 10).into_owned()),
            to_cov(&pu.view((0, 0), (10, 10)).into_owned()),
        )
    }
}

/// The ten states as a dynamic vector (the updates' type).
pub fn dv(x: &State) -> DVector<f64> {
    DVector::from_column_slice(x.as_slice())
}
/// The covariance as a dynamic matrix.
pub fn dm(p: &Cov) -> DMatrix<f64> {
    DMatrix::from_column_slice(10, 10, p.as_slice())
}
/// Back to the fixed-size state.
pub fn to_state(x: &DVector<f64>) -> State {
    State::from_column_slice(x.as_slice())
}
/// Back to the fixed-size covariance.
pub fn to_cov(p: &DMatrix<f64>) -> Cov {
    Cov::from_column_slice(p.as_slice())
}

/// The adaptive filters' factor λ (6.10)–(6.11): tr(Q̂_vv) / tr(Q_vv) over the last m MILPS
/// innovations, on Q⁻ (`akf-xx`, (6.12)) or on Q_ll (`akf-ll`, (6.13)); λ = 1 until m
/// innovations are in the window (Q̂_vv of (6.10) needs m).
#[derive(Debug, Clone)]
pub struct AkfWindow {
    /// the last m innovations and the model's own Q_vv
    hist: VecDeque<(DVector<f64>, DMatrix<f64>)>,
    /// the current factor
    pub lambda: f64,
}

impl AkfWindow {
    /// λ = 1, nothing seen.
    pub fn new() -> Self {
        AkfWindow {
            hist: VecDeque::new(),
            lambda: 1.0,
        }
    }

    /// Take one MILPS update: its innovations and the model's own Q_vv (H Q⁻ Hᵀ + Q_ll before
    /// any scaling: a ratio against the scaled one would undo λ at every step).
    pub fn observe(&mut self, cfg: &FilterConfig, innov: &DVector<f64>, q_vv_model: &DMatrix<f64>) {
        let (innov, s_model) = (innov.clone(), q_vv_model.clone());
        self.hist.push_back((innov, s_model));
        if self.hist.len() > cfg.akf_m {
            self.hist.pop_front();
        }
        let n = self.hist[0].0.len();
        if self.hist.len() == cfg.akf_m && self.hist.iter().all(|(v, _)| v.len() == n) {
            let len = self.hist.len() as f64;
            let est: f64 = self.hist.iter().map(|(v, _)| v.norm_squared()).sum::<f64>() / len;
            let th: f64 = self.hist.iter().map(|(_, s)| s.trace()).sum::<f64>() / len;
            self.lambda = (est / th).max(cfg.akf_min_lambda).max(1e-3);
        }
    }
}

impl Default for AkfWindow {
    fn default() -> Self {
        Self::new()
    }
}

/// The Student-t scale of `filter.student_nu` on a posterior covariance: f = (ν + nis)/(ν + dof)
/// (the scale of a Student-t density with ν degrees of freedom conditioned on dof observations
/// with Mahalanobis distance² nis, Roth et al.), applied as D·P·D with D = √f on the position
/// and velocity (states 0–5) and 1 on the rest: their block takes f, their cross terms with the
/// quaternion √f, the quaternion block stays (scaling it too let the smoother's gain through its
/// near-singular covariance blow up). Congruent, so P stays symmetric positive semi-definite.
/// `cross`, the states' covariance with an extra state (the gyro z bias), takes √f on 0–5 as
/// well. Returns f.
pub fn student_scale(
    p: &mut Cov,
    cross: Option<&mut motion::StateVec>,
    nu: f64,
    nis: f64,
    dof: usize,
) -> f64 {
    let f = (nu + nis) / (nu + dof as f64);
    let r = f.sqrt();
    for i in 0..10 {
        for j in 0..10 {
            let a = if i < 6 { r } else { 1.0 };
            let b = if j < 6 { r } else { 1.0 };
            p[(i, j)] *= a * b;
        }
    }
    if let Some(c) = cross {
        for i in 0..6 {
            c[i] *= r;
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    /// λ (6.11) stays 1 until m innovations are in, then is the traces' ratio, held ≥ the floor.
    #[test]
    fn the_akf_factor_waits_for_a_full_window_and_is_the_traces_ratio() {
        let cfg = FilterConfig {
            akf_m: 3,
            akf_min_lambda: 0.0,
            ..FilterConfig::default()
        };
        let s = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 2.0, 3.0]));
        let mut w = AkfWindow::new();
        let v = |a: f64| DVector::from_vec(vec![a, 0.0, 0.0]);
        w.observe(&cfg, &v(6.0), &s);
        w.observe(&cfg, &v(6.0), &s);
        assert_eq!(w.lambda, 1.0, "two of three innovations");
        w.observe(&cfg, &v(0.0), &s);
        // Σ|v|²/m = 24, tr(Q_vv) = 6
        assert!((w.lambda - 4.0).abs() < 1e-12, "{}", w.lambda);
        // the oldest leaves the window: (36 + 0 + 0)/3 / 6 = 2
        w.observe(&cfg, &v(0.0), &s);
        assert!((w.lambda - 2.0).abs() < 1e-12, "{}", w.lambda);
        let floored = FilterConfig {
            akf_min_lambda: 1.0,
            ..cfg
        };
        for _ in 0..3 {
            w.observe(&floored, &v(0.0), &s);
        }
        assert_eq!(w.lambda, 1.0);
    }
}
