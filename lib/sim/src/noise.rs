//! Noise processes for the sensor models.

use nlos_core::rng::Rng;

/// First-order Gauss–Markov process (bias instability), started in its stationary distribution.
#[derive(Debug, Clone)]
pub struct GaussMarkov {
    x: f64,
    phi: f64,
    q: f64,
}

impl GaussMarkov {
    /// Process with stationary standard deviation `sigma`, correlation time `tau`, step `dt`.
    pub fn new(sigma: f64, tau: f64, dt: f64, rng: &mut Rng) -> Self {
        let phi = (-dt / tau).exp();
        Self {
            x: rng.gauss(sigma),
            phi,
            q: sigma * (1.0 - phi * phi).sqrt(),
        }
    }
    /// Next value.
    pub fn next(&mut self, rng: &mut Rng) -> f64 {
        self.x = self.phi * self.x + rng.gauss(self.q);
        self.x
    }
}

/// A resonance driven by white noise (AR(2)), scaled to a given stationary rms.
#[derive(Debug, Clone)]
pub struct Resonance {
    a1: f64,
    a2: f64,
    gain: f64,
    x1: f64,
    x2: f64,
}

impl Resonance {
    /// Resonance at `f0` Hz with bandwidth `bw` Hz, sampled at `rate` Hz, unit stationary rms.
    pub fn new(f0: f64, bw: f64, rate: f64) -> Self {
        let rho = (-std::f64::consts::PI * bw / rate).exp();
        let theta = 2.0 * std::f64::consts::PI * f0 / rate;
        let a1 = 2.0 * rho * theta.cos();
        let a2 = -rho * rho;
        // stationary variance of x_k = a1 x_{k-1} + a2 x_{k-2} + e_k with unit-variance e
        let var = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2).powi(2) - a1 * a1));
        Self {
            a1,
            a2,
            gain: 1.0 / var.sqrt(),
            x1: 0.0,
            x2: 0.0,
        }
    }
    /// Next value (unit rms once settled).
    pub fn next(&mut self, rng: &mut Rng) -> f64 {
        let x = self.a1 * self.x1 + self.a2 * self.x2 + rng.normal();
        self.x2 = self.x1;
        self.x1 = x;
        x * self.gain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resonance_has_unit_rms_and_gauss_markov_its_sigma() {
        let mut rng = Rng::new(3);
        let mut r = Resonance::new(18.0, 6.0, 200.0);
        let n = 400_000;
        let xs: Vec<f64> = (0..n).map(|_| r.next(&mut rng)).skip(1000).collect();
        let rms = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((rms - 1.0).abs() < 0.02, "{rms}");
        let mut g = GaussMarkov::new(2.0, 1.0, 0.01, &mut rng);
        let ys: Vec<f64> = (0..n).map(|_| g.next(&mut rng)).collect();
        let sd = (ys.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
        assert!((sd - 2.0).abs() < 0.1, "{sd}");
    }
}
