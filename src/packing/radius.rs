//! Radius distributions and specimen sizing (docs/method.md, section 1, cases 1–5).
//!
//! Radii are drawn by stratified (Latin-hypercube) sampling of the quantile
//! function, r_k = F⁻¹((k + U_k) / N), then shuffled: the sample mean of r²
//! (hence φ = Σ π r² / (W H)) has error O(N^-3/2) instead of O(N^-1/2), so a
//! count-sized specimen hits its nominal φ and a φ-sized one needs only a
//! negligible rescaling.

use rand::{Rng, RngExt};

use super::{check_positive, PackingError};

/// Disk radius distribution (radii in m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RadiusDistribution {
    /// All radii equal to `r`.
    Constant(f64),
    /// Uniform on `[r_min, r_max]`.
    Uniform { r_min: f64, r_max: f64 },
    /// Uniform with the given mean and standard deviation: half-width
    /// h = √3·std, support `[mean − h, mean + h]` (the paper's case 5).
    UniformMeanStd { mean: f64, std: f64 },
}

/// How many particles: by count, by packing fraction, or both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Size {
    /// Exactly `count` particles with radii from the distribution; φ follows.
    Count(usize),
    /// N = round(φ W H / (π E\[r²\])) particles, radii then scaled by the common
    /// factor √(φ W H / Σ π r²) (≈ 1 ± 1/N) so that φ is exact.
    Fraction(f64),
    /// `count` particles and exact φ: the distribution gives only the shape,
    /// all radii are scaled by one common factor (the paper's case 1).
    CountAndFraction { count: usize, fraction: f64 },
}

impl RadiusDistribution {
    /// Validates the parameters (names as in the stage configuration).
    pub fn validate(&self) -> Result<(), PackingError> {
        match *self {
            RadiusDistribution::Constant(r) => check_positive("radius", r),
            RadiusDistribution::Uniform { r_min, r_max } => {
                check_positive("r_min", r_min)?;
                check_positive("r_max", r_max)?;
                if r_min > r_max {
                    return Err(PackingError::MinAboveMax { r_min, r_max });
                }
                Ok(())
            }
            RadiusDistribution::UniformMeanStd { mean, std } => {
                check_positive("mean", mean)?;
                if !std.is_finite() {
                    return Err(PackingError::NotFinite {
                        param: "std",
                        value: std,
                    });
                }
                if std < 0.0 {
                    return Err(PackingError::NegativeStd(std));
                }
                let limit = mean / 3f64.sqrt();
                if std >= limit {
                    return Err(PackingError::StdTooLarge { mean, std, limit });
                }
                Ok(())
            }
        }
    }

    /// Support `[r_min, r_max]`.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            RadiusDistribution::Constant(r) => (r, r),
            RadiusDistribution::Uniform { r_min, r_max } => (r_min, r_max),
            RadiusDistribution::UniformMeanStd { mean, std } => {
                let h = 3f64.sqrt() * std;
                (mean - h, mean + h)
            }
        }
    }

    /// E\[r²\] = mean² + variance; for a uniform on [a, b]: (a² + ab + b²)/3.
    pub fn mean_square(&self) -> f64 {
        let (a, b) = self.bounds();
        (a * a + a * b + b * b) / 3.0
    }

    /// Quantile function F⁻¹(u), u ∈ [0, 1].
    pub fn quantile(&self, u: f64) -> f64 {
        let (a, b) = self.bounds();
        a + (b - a) * u
    }
}

/// Checks a packing fraction: finite and in (0, 1.2].
pub(crate) fn fraction_check(fraction: f64) -> Result<(), PackingError> {
    if !fraction.is_finite() {
        return Err(PackingError::NotFinite {
            param: "packing_fraction",
            value: fraction,
        });
    }
    if fraction <= 0.0 || fraction > 1.2 {
        return Err(PackingError::FractionOutOfRange(fraction));
    }
    Ok(())
}

/// Number of particles for a size specification (validated).
pub fn particle_count(
    dist: &RadiusDistribution,
    size: Size,
    width: f64,
    height: f64,
) -> Result<usize, PackingError> {
    let count = match size {
        Size::Count(n) | Size::CountAndFraction { count: n, .. } => n,
        Size::Fraction(phi) => {
            fraction_check(phi)?;
            let n = (phi * width * height / (std::f64::consts::PI * dist.mean_square())).round();
            if n < 1.0 {
                return Err(PackingError::NoParticle {
                    fraction: phi,
                    width,
                    height,
                });
            }
            n as usize
        }
    };
    if let Size::CountAndFraction { fraction, .. } = size {
        fraction_check(fraction)?;
    }
    if count == 0 {
        return Err(PackingError::CountTooSmall {
            param: "count",
            value: 0,
            min: 1,
        });
    }
    Ok(count)
}

/// Draws the radii for `size` (stratified sample, shuffled, then φ-scaled
/// when φ is prescribed). Consumes the generator in a fixed order.
pub fn sample_radii<R: Rng>(
    dist: &RadiusDistribution,
    size: Size,
    width: f64,
    height: f64,
    rng: &mut R,
) -> Result<Vec<f64>, PackingError> {
    dist.validate()?;
    let n = particle_count(dist, size, width, height)?;
    let mut r: Vec<f64> = (0..n)
        .map(|k| dist.quantile((k as f64 + rng.random::<f64>()) / n as f64))
        .collect();
    shuffle(&mut r, rng);
    let target = match size {
        Size::Count(_) => None,
        Size::Fraction(phi) | Size::CountAndFraction { fraction: phi, .. } => Some(phi),
    };
    if let Some(phi) = target {
        let area: f64 = r.iter().map(|ri| std::f64::consts::PI * ri * ri).sum();
        let s = (phi * width * height / area).sqrt();
        r.iter_mut().for_each(|ri| *ri *= s);
    }
    Ok(r)
}

/// Fisher–Yates shuffle drawing u64 (portable: no usize-width dependence).
pub fn shuffle<T, R: Rng>(v: &mut [T], rng: &mut R) {
    for k in (1..v.len()).rev() {
        let j = rng.random_range(0..=k as u64) as usize;
        v.swap(k, j);
    }
}
