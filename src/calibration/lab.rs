//! Numerics of the calibration to a lab sheet (docs/method.md, section 4.5):
//! the 2D model's in-plane targets from a lab's E and ν, ensemble
//! statistics, and the strength problem's split into a ratio and a scale.
//!
//! Strengths: with the friction angle and the stiffnesses fixed, the
//! quasi-static bonded-particle model is homogeneous of degree one in the
//! bond strengths (σ_b, c): scaling both by λ scales every force at every
//! break, hence UCS and σ_t, by λ. So UCS/σ_t depends only on
//! ρ = c/σ_b, and the level on σ_b: the 2-D problem is a 1-D root find on ρ
//! for the ratio, then a scale for σ_t, then a fixed-point correction of the
//! scale (the platen speed and the contacts break homogeneity slightly).

/// How a lab's (3D) E and ν map onto the 2D model's in-plane constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    /// In-plane E/(1 − ν²) and ν/(1 − ν).
    Strain,
    /// In-plane E and ν.
    Stress,
}

impl Plane {
    /// The in-plane Young's modulus (Pa) of a material of (3D) `e`, `nu`.
    pub fn modulus(self, e: f64, nu: f64) -> f64 {
        match self {
            Plane::Strain => e / (1.0 - nu * nu),
            Plane::Stress => e,
        }
    }

    /// The in-plane Poisson's ratio of a material of (3D) `nu`.
    pub fn poisson(self, nu: f64) -> f64 {
        match self {
            Plane::Strain => nu / (1.0 - nu),
            Plane::Stress => nu,
        }
    }
}

/// Mean and (sample) standard deviation of an ensemble's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    pub mean: f64,
    pub std: f64,
    pub n: usize,
}

impl Stat {
    pub fn of(v: &[f64]) -> Stat {
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n.max(1) as f64;
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Stat {
            mean,
            std: var.sqrt(),
            n,
        }
    }

    /// The standard error of the mean.
    pub fn sem(&self) -> f64 {
        self.std / (self.n.max(1) as f64).sqrt()
    }

    /// Relative error of the mean against `target`.
    pub fn error(&self, target: f64) -> f64 {
        self.mean / target - 1.0
    }
}

/// The standard deviation of a calibrated parameter p from the standard
/// error `sem` of the measured property it was fitted to and the local
/// slope d(property)/dp (linearised: σ_p = sem / |slope|).
pub fn parameter_std(sem: f64, slope: f64) -> f64 {
    if slope == 0.0 || !slope.is_finite() {
        f64::INFINITY
    } else {
        sem / slope.abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_strain_targets_are_the_plane_strain_constants() {
        assert!((Plane::Strain.modulus(50e9, 0.25) - 50e9 / 0.9375).abs() < 1.0);
        assert!((Plane::Strain.poisson(0.25) - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(Plane::Stress.poisson(0.25), 0.25);
    }

    #[test]
    fn ensemble_statistics_are_the_sample_ones() {
        let s = Stat::of(&[1.0, 2.0, 3.0]);
        assert_eq!((s.mean, s.std, s.n), (2.0, 1.0, 3));
        assert!((s.sem() - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert!((s.error(2.5) + 0.2).abs() < 1e-15);
        assert_eq!(parameter_std(0.1, -0.5), 0.2);
    }
}
