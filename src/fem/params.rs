//! Parameters of the FEM reference problem and their validation.

use super::error::FemError;

/// 2D idealisation of the out-of-plane direction (selects the D matrix, eq D1/D2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    /// ε_zz = 0 (the paper's set-up, docs/method.md, section 1).
    Strain,
    /// σ_zz = 0.
    Stress,
}

pub use crate::model::Bottom;

/// Element type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementKind {
    /// 3-node constant-strain triangle (T3/CST).
    Linear,
    /// 6-node straight-sided quadratic triangle (T6/LST).
    Quadratic,
}

/// How every square cell of the structured grid is cut into triangles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    /// Two triangles per cell, the same diagonal (bottom-left to top-right)
    /// everywhere.
    Uniform,
    /// Two triangles per cell, the diagonal direction alternating like a
    /// checkerboard ("union jack"): bottom-left to top-right where i + j is
    /// even. Reproduces the independent FEM reference table (docs/method.md, section 1.5) exactly (the default).
    Alternating,
    /// Four triangles per cell around a centre node (criss-cross).
    CrissCross,
}

impl Pattern {
    /// Triangles per grid cell.
    pub fn triangles_per_cell(self) -> usize {
        match self {
            Pattern::Uniform | Pattern::Alternating => 2,
            Pattern::CrissCross => 4,
        }
    }
}

/// Mesh resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeshSize {
    /// Number of divisions along the longer side of the specimen; the cell
    /// size is h = max(width, height) / cells (m) and the other side gets
    /// round(side / h) divisions.
    Cells(usize),
    /// Target triangle count (specimen plus plates); the `cells` value whose
    /// mesh is closest to it is used.
    Triangles(usize),
}

/// Fill-reducing ordering for the sparse Cholesky factorisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ordering {
    /// faer's approximate minimum degree.
    Amd,
    /// Geometric nested dissection of the structured grid (no graph search).
    NestedDissection,
}

/// The FEM reference problem (docs/method.md, section 1.5).
/// SI units throughout.
#[derive(Debug, Clone, PartialEq)]
pub struct FemParams {
    /// Specimen width W (m).
    pub width: f64,
    /// Specimen height H (m).
    pub height: f64,
    /// Specimen Young's modulus E (Pa).
    pub e: f64,
    /// Specimen Poisson's ratio ν (−), in (−1, 0.5).
    pub nu: f64,
    /// Plane strain or plane stress.
    pub plane: Plane,
    /// Bottom boundary condition.
    pub bottom: Bottom,
    /// Uniform pressure on the top face p (Pa), compressive positive: the
    /// traction is (0, −p). Applied to the top plate when plates exist.
    pub pressure: f64,
    /// Thickness of each steel plate, top and bottom (m); 0 = no plates.
    /// Plates span the specimen width and are bonded to it.
    pub plate_thickness: f64,
    /// Plate Young's modulus (Pa).
    pub plate_e: f64,
    /// Plate Poisson's ratio (−), in (−1, 0.5).
    pub plate_nu: f64,
    /// Linear (T3) or quadratic (T6) triangles.
    pub elements: ElementKind,
    /// Mesh resolution.
    pub mesh: MeshSize,
    /// Triangulation pattern of the grid cells.
    pub pattern: Pattern,
    /// Out-of-plane thickness t (m); 1 gives energies in J/m.
    pub thickness: f64,
    /// Mesh grading exponent β ≥ 1 (−); 1 = uniform cells (reproduces the
    /// the independent FEM reference table (docs/method.md, section 1.5)). For β > 1 the grid lines follow a power law
    /// s ↦ s^β towards the singular corners: both sides in x; in y towards
    /// both faces of every layer with plates, towards the bottom without.
    pub grading: f64,
    /// Fill-reducing ordering of the direct solver.
    pub ordering: Ordering,
    /// Use rayon threads in the numeric factorisation (faer `Par::rayon`).
    /// Assembly is always parallel and bit-identical for any thread count;
    /// the factorisation is bit-identical only when this is false (the
    /// default): with it the last bits of u change (measured at 214² cells),
    /// and on this shared 2-core machine it was not faster.
    pub parallel_factor: bool,
}

impl Default for FemParams {
    /// The paper's calibration model (fig. 1) without plates, on the paper's
    /// 91 612-triangle mesh size.
    fn default() -> Self {
        FemParams {
            width: 0.1,
            height: 0.1,
            e: 30e9,
            nu: 0.3,
            plane: Plane::Strain,
            bottom: Bottom::Fixed,
            pressure: 1e6,
            plate_thickness: 0.0,
            plate_e: 200e9,
            plate_nu: 0.3,
            elements: ElementKind::Linear,
            mesh: MeshSize::Triangles(91_612),
            pattern: Pattern::Alternating,
            thickness: 1.0,
            grading: 1.0,
            ordering: Ordering::NestedDissection,
            parallel_factor: false,
        }
    }
}

fn finite(name: &'static str, v: f64) -> Result<f64, FemError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(FemError::NotFinite { name })
    }
}

fn positive(name: &'static str, v: f64) -> Result<(), FemError> {
    if finite(name, v)? > 0.0 {
        Ok(())
    } else {
        Err(FemError::NonPositive { name, value: v })
    }
}

/// Specimen and plate dimensions are metres of a laboratory specimen: 1 nm
/// to 1 km (the packing stage's range), so that the mesh's areas, stiffness
/// entries and energies stay normal floats.
fn length(name: &'static str, v: f64) -> Result<(), FemError> {
    if (1e-9..=1e3).contains(&v) {
        Ok(())
    } else {
        Err(FemError::OutOfRange {
            name,
            value: v,
            expected: "a length between 1e-9 m and 1e3 m",
        })
    }
}

fn poisson(name: &'static str, v: f64) -> Result<(), FemError> {
    if finite(name, v)? > -1.0 && v < 0.5 {
        Ok(())
    } else {
        Err(FemError::PoissonRatio { name, value: v })
    }
}

impl FemParams {
    /// Whether the model has steel plates.
    pub fn has_plates(&self) -> bool {
        self.plate_thickness > 0.0
    }

    /// Checks every parameter; the error names the first offending one.
    pub fn validate(&self) -> Result<(), FemError> {
        positive("width", self.width)?;
        positive("height", self.height)?;
        length("width", self.width)?;
        length("height", self.height)?;
        positive("E", self.e)?;
        poisson("nu", self.nu)?;
        if finite("pressure", self.pressure)? == 0.0 {
            // L_e = 0 would make every α = L_p/L_e infinite.
            return Err(FemError::OutOfRange {
                name: "pressure",
                value: self.pressure,
                expected: "non-zero (a zero load has zero strain energy)",
            });
        }
        positive("thickness", self.thickness)?;
        if finite("grading", self.grading)? < 1.0 {
            return Err(FemError::OutOfRange {
                name: "grading",
                value: self.grading,
                expected: ">= 1",
            });
        }
        if finite("plate_thickness", self.plate_thickness)? < 0.0 {
            return Err(FemError::Negative {
                name: "plate_thickness",
                value: self.plate_thickness,
            });
        }
        if self.has_plates() {
            length("plate_thickness", self.plate_thickness)?;
            positive("plate_E", self.plate_e)?;
            poisson("plate_nu", self.plate_nu)?;
        }
        match self.mesh {
            MeshSize::Cells(0) => Err(FemError::NonPositive {
                name: "cells",
                value: 0.0,
            }),
            MeshSize::Triangles(0) => Err(FemError::NonPositive {
                name: "triangles",
                value: 0.0,
            }),
            _ => Ok(()),
        }
    }
}
