//! Distributions needed by the tests of the toolkit: the chi-square distribution (regularised
//! incomplete gamma function, after Numerical Recipes §6.2, and its inverse by bisection).

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, n = 9; |error| < 1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // reflection
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma P(a, x).
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        // series
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum * (-x + a * x.ln() - gln).exp()).clamp(0.0, 1.0)
    } else {
        // continued fraction (Lentz) for Q
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (-x + a * x.ln() - gln).exp() * h).clamp(0.0, 1.0)
    }
}

/// Chi-square cumulative distribution with `k` degrees of freedom (k may be fractional).
pub fn chi2_cdf(x: f64, k: f64) -> f64 {
    gamma_p(k / 2.0, x / 2.0)
}

thread_local! {
    /// The quantiles computed on this thread, by (p, k) bits: the filters ask for the same few
    /// (α and a handful of degrees of freedom) at every update, and each costs a bisection.
    static QUANTILES: std::cell::RefCell<std::collections::HashMap<(u64, u64), f64>> =
        Default::default();
}

/// Chi-square quantile: the x with `chi2_cdf(x, k) = p`, by bisection to 1e-12 relative
/// (remembered per thread: the same arguments give the same bits).
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    let key = (p.to_bits(), k.to_bits());
    if let Some(x) = QUANTILES.with(|q| q.borrow().get(&key).copied()) {
        return x;
    }
    let x = chi2_quantile_bisect(p, k);
    QUANTILES.with(|q| {
        let mut q = q.borrow_mut();
        if q.len() >= 4096 {
            q.clear();
        }
        q.insert(key, x);
    });
    x
}

fn chi2_quantile_bisect(p: f64, k: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, k.max(1.0));
    while chi2_cdf(hi, k) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, k) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_remembered_quantile_is_the_bisection_s_bits() {
        for (p, k) in [(0.99, 1.0), (0.99, 3.0), (0.995, 7.5), (0.01, 2.0)] {
            let first = chi2_quantile(p, k);
            assert_eq!(first.to_bits(), chi2_quantile_bisect(p, k).to_bits());
            assert_eq!(first.to_bits(), chi2_quantile(p, k).to_bits());
        }
    }

    #[test]
    fn reference_values() {
        // Γ(5) = 24, Γ(0.5) = √π
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
        // chi-square table values (Abramowitz & Stegun Table 26.8)
        assert!((chi2_quantile(0.95, 1.0) - 3.841_458_820_694_124).abs() < 1e-9);
        assert!((chi2_quantile(0.05, 10.0) - 3.940_299_136_119_835).abs() < 1e-9);
        assert!((chi2_quantile(0.99, 30.0) - 50.892_181_311_517_75).abs() < 1e-8);
        // k = 2: cdf = 1 − exp(−x/2)
        for x in [0.1, 1.0, 3.0, 10.0] {
            assert!((chi2_cdf(x, 2.0) - (1.0 - (-x / 2.0f64).exp())).abs() < 1e-14);
        }
        // large k: the median is close to k(1 − 2/(9k))³
        let k = 5000.0;
        assert!((chi2_quantile(0.5, k) / (k * (1.0 - 2.0 / (9.0 * k)).powi(3)) - 1.0).abs() < 1e-5);
    }
}
