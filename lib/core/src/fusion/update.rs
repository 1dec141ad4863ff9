//! One update of one prior: the innovation tests, χ² with data snooping (6.14)–(6.21), the MILPS
//! rules, the filter's update (IKF/EKF (6.2)–(6.9), UKF (A.1)–(A.15)) and, for the
//! two-hypothesis update, the readings' likelihood; the nominal and failure hypotheses merged.

use nalgebra::{DMatrix, DVector, Vector3};

use super::config::{AkfPosterior, FilterKind, FuseConfig};
use super::events::{EventKind, Geometry};
use super::model::{tag_pos, Obs, Row};
use super::track::Diag;
use crate::kalman::{chi2_snooping, ikf_update, ukf_update, IkfOptions, Model, Update};
use crate::solve::cholesky_inverse;

/// What one update needs besides its prior.
pub(super) struct UpdateCtx<'a> {
    pub(super) cfg: &'a FuseConfig,
    pub(super) geo: &'a Geometry,
    pub(super) rows: &'a [Row],
    pub(super) l: &'a [f64],
    pub(super) var: &'a [f64],
    /// the prior residuals of all rows
    pub(super) v0: &'a DVector<f64>,
    pub(super) kind: EventKind,
    pub(super) lag: f64,
    /// AKF (Q_ll) factor on the variances
    pub(super) scale_ll: f64,
    pub(super) akf_lambda: f64,
    /// the prior position, for the MILPS plausibility test
    pub(super) prior_pos: Vector3<f64>,
    /// compute `Attempt::loglik` (only the two-hypothesis update needs it)
    pub(super) with_loglik: bool,
    /// the MILPS slot model's (τ, weight), see [`Obs::slot`]
    pub(super) slot: Option<&'a [(f64, f64)]>,
}

/// One update of a prior: χ² data snooping on the rows that passed the innovation tests
/// (`keep0`), the MILPS rules, the filter's update.
pub(super) struct Attempt {
    /// the update, `None` when it was rejected whole
    pub(super) u: Option<Update>,
    /// rows used
    pub(super) keep: Vec<usize>,
    pub(super) n_chi2_rejected: usize,
    /// Q_ll of the rows used
    pub(super) rk: DMatrix<f64>,
    /// the model's own Q_vv = H Q⁻ Hᵀ + Q_ll of the rows used, before any AKF scaling (the
    /// adaptive filters' reference, the Q_vv of (6.11); empty unless the filter is adaptive)
    pub(super) q_vv_model: DMatrix<f64>,
    /// ln of the likelihood of `keep0`'s readings under this prior: the rows used by Laplace's
    /// approximation at the solution, each dropped row by ln α − ½ (c + ln Q_vv,ii + ln 2π) with
    /// c = χ²₁,₁₋α — the density at the test's bound, times the test's rate of dropping a good
    /// reading (without the ln α, a wrong prior that drops three of eight readings and fits the
    /// rest outweighs the failure hypothesis that fits all eight)
    pub(super) loglik: f64,
}

pub(super) fn attempt(
    c: &UpdateCtx,
    xd: &DVector<f64>,
    pd: &DMatrix<f64>,
    keep0: &[usize],
) -> Attempt {
    let cfg = c.cfg;
    let obs = |idx: &[usize]| Obs {
        rows: idx.iter().map(|&i| c.rows[i]).collect(),
        geo: c.geo,
        lag: c.lag,
        slot: c.slot,
    };
    let diag_r = |idx: &[usize]| {
        DMatrix::from_diagonal(&DVector::from_iterator(
            idx.len(),
            idx.iter().map(|&i| c.var[i] * c.scale_ll),
        ))
    };
    // the model's own Q_ll: the χ² test judges the readings against it, so that the AKF's λ,
    // which weights them in the update, cannot widen the gate (a drifting filter's large
    // innovations would raise λ and let more of them through: akf-ll broke away so)
    let model_r = |idx: &[usize]| {
        DMatrix::from_diagonal(&DVector::from_iterator(
            idx.len(),
            idx.iter().map(|&i| c.var[i]),
        ))
    };
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    // Q_vv of keep0 under this prior: the χ² test's and the dropped rows' likelihood (neither
    // wanted: not computed)
    let (s0, v) = if keep0.is_empty() || !(cfg.outliers.chi2 || c.with_loglik) {
        (DMatrix::zeros(0, 0), DVector::zeros(0))
    } else {
        let h = obs(keep0).jacobian(xd);
        (
            &h * pd * h.transpose() + model_r(keep0),
            DVector::from_iterator(keep0.len(), keep0.iter().map(|&i| c.v0[i])),
        )
    };
    let mut keep: Vec<usize> = keep0.to_vec();
    let mut n_chi2 = 0;
    if cfg.outliers.chi2 && !keep.is_empty() {
        let (kept, dropped) = chi2_snooping(&v, &s0, cfg.outliers.alpha);
        n_chi2 = dropped.len();
        keep = kept.iter().map(|&j| keep0[j]).collect();
        if c.kind == EventKind::Milps && dropped.len() > cfg.outliers.milps_max_dropped {
            keep.clear();
        }
    }
    let c1 = crate::stats::chi2_quantile(1.0 - cfg.outliers.alpha, 1.0);
    let ln_alpha = cfg.outliers.alpha.ln();
    let dropped_ll = |used: &[usize]| -> f64 {
        keep0
            .iter()
            .enumerate()
            .filter(|(_, i)| !used.contains(i))
            .map(|(j, _)| ln_alpha - 0.5 * (c1 + s0[(j, j)].max(1e-300).ln() + ln2pi))
            .sum()
    };
    let rejected = |n_chi2| Attempt {
        u: None,
        keep: Vec::new(),
        n_chi2_rejected: n_chi2,
        rk: DMatrix::zeros(0, 0),
        q_vv_model: DMatrix::zeros(0, 0),
        loglik: if c.with_loglik {
            dropped_ll(&[])
        } else {
            f64::NAN
        },
    };
    if keep.is_empty() {
        return rejected(n_chi2);
    }
    let sub = obs(&keep);
    let lk = DVector::from_iterator(keep.len(), keep.iter().map(|&i| c.l[i]));
    let rk = diag_r(&keep);
    let adaptive = matches!(cfg.filter.kind, FilterKind::AkfLl | FilterKind::AkfXx);
    let q_vv_model = if adaptive && c.kind == EventKind::Milps {
        let h = sub.jacobian(xd);
        &h * pd * h.transpose() + model_r(&keep)
    } else {
        DMatrix::zeros(0, 0)
    };
    let upd = akf_xx_update(cfg, c, xd, pd, (&lk, &rk, &sub));
    let Some(u) = upd else {
        return rejected(n_chi2);
    };
    let jump = (Vector3::new(u.x[0], u.x[1], u.x[2]) - c.prior_pos).norm();
    if c.kind == EventKind::Milps
        && cfg.outliers.milps_jump_m > 0.0
        && jump >= cfg.outliers.milps_jump_m
    {
        return rejected(n_chi2);
    }
    if !c.with_loglik {
        return Attempt {
            loglik: f64::NAN,
            u: Some(u),
            keep,
            n_chi2_rejected: n_chi2,
            rk,
            q_vv_model,
        };
    }
    let Some(gauss) = laplace_loglik(&sub, &u, xd, &akf_xx_prior(c, pd), &lk, &rk) else {
        return rejected(n_chi2);
    };
    Attempt {
        loglik: gauss + dropped_ll(&keep),
        u: Some(u),
        keep,
        n_chi2_rejected: n_chi2,
        rk,
        q_vv_model,
    }
}

/// The prior the update's gain is computed with: Q⁻ scaled by λ for an `akf-xx` MILPS update
/// ((6.12), the whole Q⁻), else Q⁻.
pub(super) fn akf_xx_prior(c: &UpdateCtx, pd: &DMatrix<f64>) -> DMatrix<f64> {
    if c.cfg.filter.kind == FilterKind::AkfXx && c.kind == EventKind::Milps {
        pd * c.akf_lambda
    } else {
        pd.clone()
    }
}

/// The filter's update; for `akf-xx` on MILPS with λ ≠ 1 the state from the scaled prior (6.12)
/// and, with `filter.akf_xx_posterior` nominal, the covariance of the update on the unscaled
/// prior: carried on, the scaled posterior would be scaled again at the next cycle, λⁿ over a
/// run of cycles with λ > 1, and the track followed every cycle away.
fn akf_xx_update(
    cfg: &FuseConfig,
    c: &UpdateCtx,
    xd: &DVector<f64>,
    pd: &DMatrix<f64>,
    (lk, rk, sub): (&DVector<f64>, &DMatrix<f64>, &Obs),
) -> Option<Update> {
    let scaled = akf_xx_prior(c, pd);
    let mut upd = filter_update(cfg, xd, &scaled, lk, rk, sub)?;
    let adapted = cfg.filter.kind == FilterKind::AkfXx && c.kind == EventKind::Milps;
    if adapted && c.akf_lambda != 1.0 && cfg.filter.akf_xx_posterior == AkfPosterior::Nominal {
        if let Some(nominal) = filter_update(cfg, xd, pd, lk, rk, sub) {
            upd.p = nominal.p;
        }
    }
    Some(upd)
}

/// The innovation tests on the prior (7.3.2): an AoA reading whose angle residual, as a distance
/// at the tag's range, exceeds `outliers.aoa_metric_m`, and a TDoA residual beyond
/// `outliers.tdoa_innovation_m`. Returns the rows kept and how many were rejected.
pub(super) fn innovation_tests(c: &UpdateCtx, xd: &DVector<f64>) -> (Vec<usize>, usize) {
    let (o, geo) = (&c.cfg.outliers, c.geo);
    let mut keep = Vec::new();
    for (i, row) in c.rows.iter().enumerate() {
        let reject = match *row {
            Row::Azimuth(tg, s) | Row::Elevation(tg, s) if o.aoa_metric_m > 0.0 => {
                let (pt, _) = tag_pos(xd, &geo.levers[tg], c.lag);
                c.v0[i].abs().tan() * (pt - geo.sensors[s].pos).norm() > o.aoa_metric_m
            }
            Row::Tdoa(..) if o.tdoa_innovation_m > 0.0 => c.v0[i].abs() > o.tdoa_innovation_m,
            _ => false,
        };
        if !reject {
            keep.push(i);
        }
    }
    let n_rejected = c.rows.len() - keep.len();
    (keep, n_rejected)
}

/// The posterior of an update and the hypothesis the diagnostics follow.
pub(super) struct Merged {
    /// the posterior mean and covariance, `None` when the update was rejected
    pub post: Option<(DVector<f64>, DMatrix<f64>)>,
    /// the attempt the diagnostics report
    pub attempt: Attempt,
    /// the failure hypothesis' weight (NaN without `filter.failure_prob`)
    pub w_failure: f64,
}

/// The update on the prior and (with `filter.failure_prob`, for UWB and MILPS) on the failure
/// hypothesis' wider prior, merged by moment matching with the posterior weight of each.
pub(super) fn hypotheses(
    c: &UpdateCtx,
    xd: &DVector<f64>,
    pd: &DMatrix<f64>,
    keep: &[usize],
) -> Merged {
    let cfg = c.cfg;
    let nominal = attempt(c, xd, pd, keep);
    let pf = cfg.filter.failure_prob;
    let observed = matches!(c.kind, EventKind::Uwb | EventKind::Milps);
    if !(pf > 0.0 && observed && !keep.is_empty()) {
        let post = nominal.u.as_ref().map(|u| (u.x.clone(), u.p.clone()));
        return Merged {
            post,
            attempt: nominal,
            w_failure: f64::NAN,
        };
    }
    let mut pw = pd.clone();
    for (i, var) in cfg.filter.failure_widening() {
        pw[(i, i)] += var;
    }
    let fa = attempt(c, xd, &pw, keep);
    let lr = (pf.ln() + fa.loglik) - ((1.0 - pf).ln() + nominal.loglik);
    let w = 1.0 / (1.0 + (-lr).exp());
    let post = if nominal.u.is_none() && fa.u.is_none() {
        // neither was used: the prior stays, widened by the failure's weight
        (w > 1e-12).then(|| (xd.clone(), pd * (1.0 - w) + &pw * w))
    } else {
        let (xn, pn) = nominal.u.as_ref().map_or((xd, pd), |u| (&u.x, &u.p));
        let (xf, pff) = fa.u.as_ref().map_or((xd, &pw), |u| (&u.x, &u.p));
        let xm = xn * (1.0 - w) + xf * w;
        let (dn, df) = (xn - &xm, xf - &xm);
        let pm = (pn + &dn * dn.transpose()) * (1.0 - w) + (pff + &df * df.transpose()) * w;
        Some((xm, (&pm + pm.transpose()) * 0.5))
    };
    let attempt = if w > 0.5 { fa } else { nominal };
    Merged {
        post,
        attempt,
        w_failure: w,
    }
}

/// The diagnostics of the update an attempt made: NIS, the observations' share of Q_vv, the
/// rows used, iterations and the largest innovation.
pub(super) fn fill_diag(d: &mut Diag, a: &Attempt) {
    let Some(u) = &a.u else {
        d.rejected = true;
        return;
    };
    if let Some(ch) = u.s.clone().cholesky() {
        d.nis = u.innov.dot(&ch.solve(&u.innov));
        let si = cholesky_inverse(&ch);
        let share: f64 = (0..a.keep.len()).map(|i| a.rk[(i, i)] * si[(i, i)]).sum();
        d.obs_share = share / a.keep.len() as f64;
    }
    d.dof = a.keep.len();
    d.iterations = u.iterations;
    d.max_innov = u.innov.amax();
}

/// Laplace's approximation of ln p(l) at the update's solution x̂ (exact for a linear model):
/// −½ [(x̂ − x⁻)ᵀ Q⁻⁻¹ (x̂ − x⁻) + v(x̂)ᵀ Q_ll⁻¹ v(x̂) + ln det(H(x̂) Q⁻ H(x̂)ᵀ + Q_ll) + n ln 2π] —
/// at x⁻ a coil's 1/r³ field hides how well a shifted position would explain the cycle. `None`
/// when a covariance is not positive definite.
fn laplace_loglik(
    sub: &Obs,
    u: &Update,
    xd: &DVector<f64>,
    pd: &DMatrix<f64>,
    lk: &DVector<f64>,
    rk: &DMatrix<f64>,
) -> Option<f64> {
    let cp = pd.clone().cholesky()?;
    let hx = sub.jacobian(&u.x);
    let cs = (&hx * pd * hx.transpose() + rk).cholesky()?;
    let dx = &u.x - xd;
    let vx = sub.residual(lk, &u.x);
    let n = lk.len();
    let cost = dx.dot(&cp.solve(&dx)) + (0..n).map(|i| vx[i] * vx[i] / rk[(i, i)]).sum::<f64>();
    let ln_det: f64 = 2.0 * cs.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    Some(-0.5 * (cost + ln_det + n as f64 * ln2pi))
}

/// The filter's update of one prior: the EKF (one iteration), the UKF, or the IKF with
/// `filter.max_iter`, `eps_x` and `line_search`.
fn filter_update(
    cfg: &FuseConfig,
    xd: &DVector<f64>,
    pd: &DMatrix<f64>,
    lk: &DVector<f64>,
    rk: &DMatrix<f64>,
    sub: &Obs,
) -> Option<Update> {
    match cfg.filter.kind {
        FilterKind::Ekf => {
            let ekf = IkfOptions {
                max_iter: 1,
                eps_x: 0.0,
                damped: false,
            };
            ikf_update(xd, pd, lk, rk, sub, &ekf)
        }
        FilterKind::Ukf => ukf_update(xd, pd, lk, rk, sub, cfg.filter.ukf_zeta),
        _ => {
            let f = &cfg.filter;
            let ikf = IkfOptions {
                max_iter: f.max_iter,
                eps_x: f.eps_x,
                damped: f.line_search,
            };
            ikf_update(xd, pd, lk, rk, sub, &ikf)
        }
    }
}
