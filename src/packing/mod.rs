//! Packing stage numerics: disk packings of
//! a rectangular specimen `[0, W] × [0, H]`, their bond network and the
//! statistics the α calibration needs (mean neighbour number N_c).
//!
//! * [`radius`]: radius distributions and sizing by count or packing fraction
//!   φ = Σ π r² / (W H).
//! * [`random`](mod@random): dense, homogeneous, isotropic random packings at a given φ
//!   (area-stratified random placement, then FIRE relaxation of the harmonic
//!   overlap energy on a cell grid).
//! * [`lattice`]: hexagonal and square lattices of equal disks.
//! * [`disc`]: disc specimens carved from a larger packing (the Brazilian
//!   test).
//! * [`points`]: validation of imported packings (`from_points`).
//! * [`grid`]: the uniform cell grid used for every neighbour search (O(N)).
//! * [`bonds`]: bond detection d ≤ (r_i + r_j)(1 + tol), edge flags and
//!   per-bond geometry (docs/method.md, section 5).
//! * [`stats`]: N_c, rattlers, φ per quarter, fabric anisotropy, overlaps.
//!
//! Everything is pure and deterministic: the same parameters and seed give
//! bit-identical arrays on any machine and thread count (ChaCha8 stream,
//! fixed floating-point summation order).

pub mod bonds;
pub mod disc;
pub mod grid;
pub mod lattice;
pub mod points;
pub mod radius;
pub mod random;
pub mod stats;

pub use bonds::{
    bond_geometry, build_specimen, edge_flags, find_bonds, find_bonds_brute_force, BondGeometry,
};
pub use lattice::{hexagonal, square, LatticeKind};
pub use points::{from_points, shift_to_bounds};
pub use radius::{RadiusDistribution, Size};
pub use random::{random, random_with_report, RandomParams, RelaxParams, RelaxReport};
pub use stats::{fabric_anisotropy, statistics, PackingStats};

/// Invalid packing input or an impossible packing; every variant names the
/// offending parameter with the name the stage configuration uses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PackingError {
    /// A length parameter (`radius`, `r_min`, `mean`, `width`, ...) is ≤ 0.
    #[error("{param} must be > 0 (got {value})")]
    NonPositive { param: &'static str, value: f64 },
    /// A parameter is NaN or infinite.
    #[error("{param} must be finite (got {value})")]
    NotFinite { param: &'static str, value: f64 },
    /// Uniform distribution with r_min > r_max.
    #[error("r_min ({r_min}) must not exceed r_max ({r_max})")]
    MinAboveMax { r_min: f64, r_max: f64 },
    /// Uniform(mean, std) whose half-width √3·std reaches r ≤ 0.
    #[error("r_std {std} makes radii ≤ 0 for r_mean {mean}: the uniform half-width √3·r_std must be < r_mean (r_std < {limit})")]
    StdTooLarge { mean: f64, std: f64, limit: f64 },
    /// A negative standard deviation.
    #[error("r_std must be ≥ 0 (got {0})")]
    NegativeStd(f64),
    /// packing_fraction outside (0, 1.2].
    #[error("packing_fraction must be in (0, 1.2] (got {0})")]
    FractionOutOfRange(f64),
    /// Bond tolerance outside [0, 1).
    #[error("tol must be in [0, 1) (got {0})")]
    TolOutOfRange(f64),
    /// count = 0, or a lattice dimension nx/ny of 0 (or too small).
    #[error("{param} must be ≥ {min} (got {value})")]
    CountTooSmall {
        param: &'static str,
        value: usize,
        min: usize,
    },
    /// The specimen cannot hold one disk of the largest radius.
    #[error("specimen width × height = {width} × {height} is too small for one particle of radius {radius}")]
    SpecimenTooSmall {
        width: f64,
        height: f64,
        radius: f64,
    },
    /// Sizing by packing_fraction gives fewer than one particle.
    #[error("packing_fraction {fraction} gives no particle in a {width} × {height} specimen")]
    NoParticle {
        fraction: f64,
        width: f64,
        height: f64,
    },
    /// A random packing below jamming: after relaxation the disks do not form
    /// a connected contact network (most are rattlers).
    #[error(
        "packing_fraction {fraction:.4} is at or below jamming: after relaxation {rattler_share:.1}% of the \
         particles have fewer than 3 contacts and the mean overlap is {mean_overlap:.2e}·r; raise \
         packing_fraction (jamming is near 0.84 for equal disks) or the count"
    )]
    Unjammed {
        fraction: f64,
        rattler_share: f64,
        mean_overlap: f64,
    },
    /// Imported arrays of different lengths.
    #[error("x, y and r must have the same length (got {x}, {y}, {r})")]
    LengthMismatch { x: usize, y: usize, r: usize },
    /// An imported particle has a non-finite coordinate or radius.
    #[error("particle {index}: {param} is not finite ({value})")]
    PointNotFinite {
        index: usize,
        param: &'static str,
        value: f64,
    },
    /// An imported particle has r ≤ 0.
    #[error("particle {index}: r must be > 0 (got {value})")]
    PointRadius { index: usize, value: f64 },
    /// An imported centre lies outside the specimen box.
    #[error(
        "particle {index}: centre ({x}, {y}) is outside the specimen [0, {width}] × [0, {height}]"
    )]
    PointOutside {
        index: usize,
        x: f64,
        y: f64,
        width: f64,
        height: f64,
    },
    /// Two imported centres coincide.
    #[error("particles {i} and {j} have coincident centres ({x}, {y})")]
    Coincident { i: usize, j: usize, x: f64, y: f64 },
}

/// Checks `value` is finite and > 0.
pub(crate) fn check_positive(param: &'static str, value: f64) -> Result<(), PackingError> {
    if !value.is_finite() {
        return Err(PackingError::NotFinite { param, value });
    }
    if value <= 0.0 {
        return Err(PackingError::NonPositive { param, value });
    }
    Ok(())
}

/// Checks the bond tolerance: finite and in [0, 1).
pub(crate) fn check_tol(tol: f64) -> Result<(), PackingError> {
    if !tol.is_finite() {
        return Err(PackingError::NotFinite {
            param: "tol",
            value: tol,
        });
    }
    if !(0.0..1.0).contains(&tol) {
        return Err(PackingError::TolOutOfRange(tol));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
