//! Smooth random scalar fields: a few plane waves with random directions, wavelengths and
//! phases. Bounded by construction (the absolute weights sum to the amplitude).

use crate::geom::Vec2;
use rand::Rng;

/// `f(p) = Σ wᵢ cos(kᵢ·p + φᵢ)` with `Σ |wᵢ| = amplitude`.
#[derive(Clone, Debug)]
pub struct SmoothField {
    waves: Vec<(Vec2, f64, f64)>,
}

impl SmoothField {
    pub fn zero() -> Self {
        SmoothField { waves: Vec::new() }
    }

    /// `count` waves with wavelengths between `min_wavelength` and twice that, travelling
    /// within `max_tilt_rad` of the y axis.
    pub fn random(
        rng: &mut impl Rng,
        amplitude: f64,
        min_wavelength: f64,
        count: usize,
        max_tilt_rad: f64,
    ) -> Self {
        if amplitude == 0.0 || count == 0 {
            return SmoothField::zero();
        }
        let mut waves = Vec::with_capacity(count);
        let mut weights = Vec::with_capacity(count);
        for _ in 0..count {
            let dir = std::f64::consts::FRAC_PI_2 + rng.random_range(-max_tilt_rad..=max_tilt_rad);
            let lambda = min_wavelength * rng.random_range(1.0..2.0);
            let k = Vec2::from_angle(dir) * (std::f64::consts::TAU / lambda);
            let phase = rng.random_range(0.0..std::f64::consts::TAU);
            let w: f64 = rng.random_range(0.3..1.0);
            waves.push((k, phase, w));
            weights.push(w);
        }
        let total: f64 = weights.iter().sum();
        for wave in &mut waves {
            wave.2 *= amplitude / total;
        }
        SmoothField { waves }
    }

    /// Values on the grid `xs × ys` (`[y][x]`), using `cos(a + b) = cos a cos b − sin a sin b`
    /// so that only `(|xs| + |ys|)` cosines per wave are needed.
    pub fn grid(&self, xs: &[f64], ys: &[f64]) -> Vec<Vec<f64>> {
        let mut out = vec![vec![0.0; xs.len()]; ys.len()];
        for (k, phase, w) in &self.waves {
            let ax: Vec<(f64, f64)> = xs.iter().map(|x| (k.x * x).sin_cos()).collect();
            for (row, y) in out.iter_mut().zip(ys) {
                let (sb, cb) = (k.y * y + phase).sin_cos();
                for (v, (sa, ca)) in row.iter_mut().zip(&ax) {
                    *v += w * (ca * cb - sa * sb);
                }
            }
        }
        out
    }

    /// The field at one point (the reference the grid evaluation is tested against).
    #[cfg(test)]
    pub fn at(&self, p: Vec2) -> f64 {
        self.waves
            .iter()
            .map(|(k, phase, w)| w * (k.dot(p) + phase).cos())
            .sum()
    }
}

/// A standard normal sample (Box–Muller), so the generator needs no extra crate.
pub fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn grid_evaluation_equals_pointwise_and_stays_bounded() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let f = SmoothField::random(&mut rng, 0.1, 300.0, 6, 0.7);
        let xs: Vec<f64> = (0..50).map(|i| i as f64 * 13.0 - 100.0).collect();
        let ys: Vec<f64> = (0..40).map(|j| j as f64 * 17.0 - 50.0).collect();
        let g = f.grid(&xs, &ys);
        for (j, y) in ys.iter().enumerate() {
            for (i, x) in xs.iter().enumerate() {
                let v = f.at(Vec2::new(*x, *y));
                assert!((g[j][i] - v).abs() < 1e-12);
                assert!(v.abs() <= 0.1 + 1e-12);
            }
        }
    }
}
