//! Cluster differencing (3.10): one field per coil slot, with the seed's trend removal.

/// The switching schedule, on the clock of the stream it is applied to.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// number of coils, switched in order 0, 1, …, n − 1, 0, …
    pub n_coils: usize,
    /// start of slot 0 (coil 0 switches on)
    pub first_slot_start: f64,
    /// Δt_u, s
    pub half_period: f64,
    /// the first half of each slot carries positive current
    pub positive_first: bool,
}

impl Schedule {
    /// Slot k: (coil index, start, flip, end).
    pub fn slot(&self, k: i64) -> (usize, f64, f64, f64) {
        let s = self.first_slot_start + k as f64 * 2.0 * self.half_period;
        (
            (k.rem_euclid(self.n_coils as i64)) as usize,
            s,
            s + self.half_period,
            s + 2.0 * self.half_period,
        )
    }
}

/// Extraction method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// difference of the raw cluster means
    Plain,
    /// the seed's trend removal: mean slope of the two clusters removed first
    Trend,
}

/// One extracted switching cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// slot index
    pub slot: i64,
    /// coil index
    pub coil: usize,
    /// the flip between the two halves (the cycle's centre), s
    pub t: f64,
    /// field at positive polarity, per axis
    pub b: [f64; 3],
    /// its variance, per axis
    pub var: [f64; 3],
    /// the removed trend, per axis, unit/s (0 for `Plain`)
    pub slope: [f64; 3],
    /// samples in the positive and the negative cluster
    pub n: (usize, usize),
}

/// Why a slot was not extracted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SkipReason {
    /// a step longer than 1.5 × the median step inside the slot
    Gap {
        /// the step, s
        step_s: f64,
        /// where it starts, s
        at_s: f64,
    },
    /// a NaN sample inside the slot
    NaN {
        /// its time, s
        at_s: f64,
    },
    /// a cluster with fewer than `min_samples` samples
    TooFew {
        /// samples of the first half
        first: usize,
        /// samples of the second half
        second: usize,
        /// samples needed per half
        need: usize,
    },
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            SkipReason::Gap { step_s, at_s } => {
                write!(f, "gap of {step_s:.3} s at t = {at_s:.3} s")
            }
            SkipReason::NaN { at_s } => write!(f, "NaN sample at t = {at_s:.3} s"),
            SkipReason::TooFew {
                first,
                second,
                need,
            } => {
                write!(
                    f,
                    "too few samples ({first} and {second}, need {need} per half)"
                )
            }
        }
    }
}

/// A slot that was not extracted, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// slot index
    pub slot: i64,
    /// the slot's flip time
    pub t: f64,
    /// reason
    pub reason: SkipReason,
}

/// The per-sample variance of residuals `r` about a fit with `d` parameters: the sample scatter
/// Σr²/(n − d) for `block` ≤ 1, else the batch-means estimate B·Σr̄²/(K − d) over the K full blocks
/// of B = `block` consecutive samples (the trailing partial block is left out). With fewer than
/// d + 2 full blocks the sample scatter is used.
pub(super) fn scatter(r: &[f64], d: usize, block: usize) -> f64 {
    let n = r.len();
    let k = if block > 1 { n / block } else { 0 };
    if k >= d + 2 {
        let s: f64 = r
            .chunks_exact(block)
            .map(|c| (c.iter().sum::<f64>() / block as f64).powi(2))
            .sum();
        block as f64 * s / (k - d) as f64
    } else if n > d {
        r.iter().map(|v| v * v).sum::<f64>() / (n - d) as f64
    } else {
        f64::NAN
    }
}

/// A least-squares line through (x, y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct LineFit {
    /// mean of y
    pub mean_y: f64,
    /// slope
    pub slope: f64,
    /// x̄
    pub mean_x: f64,
    /// residual variance per sample ([`scatter`] with d = 2)
    pub var: f64,
    /// Σ(x − x̄)²
    pub sxx: f64,
}

/// Least-squares line through (x, y).
pub(super) fn line_fit(x: &[f64], y: &[f64], block: usize) -> LineFit {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let res: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| b - my - slope * (a - mx))
        .collect();
    LineFit {
        mean_y: my,
        slope,
        mean_x: mx,
        var: scatter(&res, 2, block),
        sxx,
    }
}

/// Extract every slot (from slot 0 on, the first switch-on) that lies inside the stream. `t` must increase strictly; samples within
/// `guard` of a switching instant are left out; a cluster needs `min_samples`; a slot containing a
/// gap (a step over 1.5 × the median step) or a NaN is skipped with the reason. `var_block_s` > 0
/// takes σ² from the means of blocks of that length (rounded to whole samples of the median step;
/// see the module's doc), 0 from the samples' scatter.
pub fn extract(
    t: &[f64],
    mag: [&[f64]; 3],
    sched: &Schedule,
    guard: f64,
    min_samples: usize,
    method: Method,
    var_block_s: f64,
) -> (Vec<Cycle>, Vec<Skipped>) {
    let mut cycles = Vec::new();
    let mut skipped = Vec::new();
    if t.len() < 2 {
        return (cycles, skipped);
    }
    let med = crate::dr::median_dt(t);
    let block = if var_block_s > 0.0 && med > 0.0 {
        (var_block_s / med).round() as usize
    } else {
        1
    };
    let h2 = 2.0 * sched.half_period;
    // slot 0 is the first: the coils are off before it
    let k0 = (((t[0] - sched.first_slot_start) / h2).ceil() as i64).max(0);
    let k1 = ((t[t.len() - 1] - sched.first_slot_start) / h2).floor() as i64 - 1;
    for k in k0..=k1 {
        let (coil, s, f, e) = sched.slot(k);
        let i0 = t.partition_point(|&x| x < s);
        let i1 = t.partition_point(|&x| x < e);
        let win = i0..i1;
        let skip = |why: SkipReason, skipped: &mut Vec<Skipped>| {
            skipped.push(Skipped {
                slot: k,
                t: f,
                reason: why,
            })
        };
        // every step that ends inside the window, including the one that enters it
        if let Some(j) = (i0.max(1)..i1).find(|&j| t[j] - t[j - 1] > 1.5 * med) {
            let why = SkipReason::Gap {
                step_s: t[j] - t[j - 1],
                at_s: t[j - 1],
            };
            skip(why, &mut skipped);
            continue;
        }
        if let Some(j) = win.clone().find(|&j| mag.iter().any(|m| !m[j].is_finite())) {
            skip(SkipReason::NaN { at_s: t[j] }, &mut skipped);
            continue;
        }
        let a: Vec<usize> = win
            .clone()
            .filter(|&j| t[j] >= s + guard && t[j] < f - guard)
            .collect();
        let b: Vec<usize> = win
            .clone()
            .filter(|&j| t[j] >= f + guard && t[j] < e - guard)
            .collect();
        if a.len() < min_samples || b.len() < min_samples {
            let why = SkipReason::TooFew {
                first: a.len(),
                second: b.len(),
                need: min_samples,
            };
            skip(why, &mut skipped);
            continue;
        }
        let (pos, neg) = if sched.positive_first {
            (&a, &b)
        } else {
            (&b, &a)
        };
        let mut out = Cycle {
            slot: k,
            coil,
            t: f,
            b: [0.0; 3],
            var: [0.0; 3],
            slope: [0.0; 3],
            n: (pos.len(), neg.len()),
        };
        for ax in 0..3 {
            let xp: Vec<f64> = pos.iter().map(|&j| t[j] - f).collect();
            let yp: Vec<f64> = pos.iter().map(|&j| mag[ax][j]).collect();
            let xn: Vec<f64> = neg.iter().map(|&j| t[j] - f).collect();
            let yn: Vec<f64> = neg.iter().map(|&j| mag[ax][j]).collect();
            let p = line_fit(&xp, &yp, block);
            let n = line_fit(&xn, &yn, block);
            let (mp, sp, cp, vp, sxp) = (p.mean_y, p.slope, p.mean_x, p.var, p.sxx);
            let (mn, sn, cn, vn, sxn) = (n.mean_y, n.slope, n.mean_x, n.var, n.sxx);
            match method {
                Method::Trend => {
                    let sl = (sp + sn) / 2.0;
                    // cluster means after removing sl·(t − t_flip) from every sample
                    let dp = mp - sl * cp;
                    let dn = mn - sl * cn;
                    out.b[ax] = (dp - dn) / 2.0;
                    out.slope[ax] = sl;
                    // the cluster means and the two slopes are uncorrelated (centred fits); the
                    // removed line moves the difference by sl·(cp − cn)
                    let var_sl = (vp / sxp + vn / sxn) / 4.0;
                    out.var[ax] =
                        (vp / xp.len() as f64 + vn / xn.len() as f64 + (cp - cn).powi(2) * var_sl)
                            / 4.0;
                }
                Method::Plain => {
                    out.b[ax] = (mp - mn) / 2.0;
                    let var = |y: &[f64], m: f64| {
                        scatter(&y.iter().map(|v| v - m).collect::<Vec<_>>(), 1, block)
                    };
                    out.var[ax] =
                        (var(&yp, mp) / yp.len() as f64 + var(&yn, mn) / yn.len() as f64) / 4.0;
                }
            }
        }
        cycles.push(out);
    }
    (cycles, skipped)
}
