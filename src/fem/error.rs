//! Errors of the FEM reference stage; each names the offending parameter.

use thiserror::Error;

/// Everything that can go wrong in [`super::run`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FemError {
    /// A parameter is NaN or infinite.
    #[error("parameter `{name}` is NaN or infinite")]
    NotFinite { name: &'static str },
    /// A size or modulus is zero or negative.
    #[error("parameter `{name}` must be positive (got {value})")]
    NonPositive { name: &'static str, value: f64 },
    /// A quantity that may be zero is negative.
    #[error("parameter `{name}` must not be negative (got {value})")]
    Negative { name: &'static str, value: f64 },
    /// A parameter outside its documented range.
    #[error("parameter `{name}` = {} must be {expected}", short(.value))]
    OutOfRange {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// Poisson's ratio outside (−1, 0.5).
    #[error("parameter `{name}` = {value}: Poisson's ratio must lie in (-1, 0.5)")]
    PoissonRatio { name: &'static str, value: f64 },
    /// The plate is thinner than one element of the requested mesh.
    #[error(
        "parameter `plate_thickness` = {thickness} m is thinner than one element \
         ({element} m): increase `cells` or `triangles`"
    )]
    PlateTooThin { thickness: f64, element: f64 },
    /// The mesh would be too large to index.
    #[error("parameter `{name}` gives a mesh too large ({value} cells)")]
    MeshTooLarge { name: &'static str, value: usize },
    /// The stiffness matrix has a non-positive pivot (a mechanism).
    #[error("stiffness matrix is singular or not positive definite (pivot {pivot})")]
    NotPositiveDefinite { pivot: usize },
    /// Any other failure of the sparse solver (out of memory, …).
    #[error("sparse solver failed: {0}")]
    Solver(String),
    /// Richardson extrapolation is undefined for the given values.
    #[error("Richardson extrapolation: {0}")]
    Richardson(&'static str),
}

impl FemError {
    /// The parameter this error is about, if any (for exit-code reporting).
    pub fn parameter(&self) -> Option<&'static str> {
        match self {
            FemError::NotFinite { name }
            | FemError::NonPositive { name, .. }
            | FemError::Negative { name, .. }
            | FemError::PoissonRatio { name, .. }
            | FemError::OutOfRange { name, .. }
            | FemError::MeshTooLarge { name, .. } => Some(name),
            FemError::PlateTooThin { .. } => Some("plate_thickness"),
            _ => None,
        }
    }
}

/// A value as written in a pipeline: plain for moderate magnitudes,
/// exponent notation for tiny and huge ones (1e-300, not 300 zeros).
fn short(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-4..1e6).contains(&a) || !a.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

impl From<crate::sparse::CholeskyError> for FemError {
    fn from(e: crate::sparse::CholeskyError) -> Self {
        match e {
            crate::sparse::CholeskyError::NonPositivePivot { index } => {
                FemError::NotPositiveDefinite { pivot: index }
            }
            crate::sparse::CholeskyError::Solver(m) => FemError::Solver(m),
        }
    }
}
