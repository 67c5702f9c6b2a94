//! Run time against error: a convergence table over mesh sizes.
//!
//! References (plane strain, 10 × 10 cm, E 30 GPa, ν 0.3, 1 MPa): graded
//! (β = 3) quadratic meshes at cells 128, 192, 256 give 0.1480238621,
//! 0.1480238628, 0.1480238629 (fixed bottom), so [`REF_FIXED`] is good to
//! about 1e-9 relative; with 1 cm plates (E 200 GPa, ν 0.3) 0.1457744577,
//! 0.1457744944, 0.1457745032 (sample) and 0.1513320464, 0.1513320882,
//! 0.1513320980 (total), good to about 1e-7 relative.

use super::error::FemError;
use super::params::{FemParams, MeshSize};
use super::run;

/// Extrapolated energy, fixed bottom, no plates (J/m).
pub const REF_FIXED: f64 = 0.148023863;
/// Extrapolated specimen energy with 1 cm steel plates (J/m).
pub const REF_PLATES_SAMPLE: f64 = 0.14577451;
/// Extrapolated specimen-plus-plates energy with 1 cm steel plates (J/m).
pub const REF_PLATES_TOTAL: f64 = 0.15133210;

/// One row of [`error_table`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableRow {
    /// Divisions along the longer specimen side.
    pub cells: usize,
    /// Triangles.
    pub triangles: usize,
    /// Free DOFs.
    pub dofs: usize,
    /// Specimen energy (J per thickness).
    pub energy_sample: f64,
    /// |energy_sample − reference| / reference.
    pub rel_error: f64,
    /// End-to-end wall time of [`run`] (s).
    pub total_s: f64,
}

/// Runs `base` at each `cells` value and compares the specimen energy with
/// `reference`.
pub fn error_table(
    base: &FemParams,
    cells: &[usize],
    reference: f64,
) -> Result<Vec<TableRow>, FemError> {
    cells
        .iter()
        .map(|&n| {
            let p = FemParams {
                mesh: MeshSize::Cells(n),
                ..base.clone()
            };
            let r = run(&p)?;
            Ok(TableRow {
                cells: r.cells,
                triangles: r.triangles,
                dofs: r.dofs,
                energy_sample: r.energy_sample,
                rel_error: (r.energy_sample - reference).abs() / reference,
                total_s: r.timings.total_s,
            })
        })
        .collect()
}
