//! `fem_reference` stage: adapts [`crate::fem`] to artifacts.

use super::choices::{BottomKind, ElementsKind, PatternKind, PlaneKind};
use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{Column, Table};
use crate::fem::{self, FemParams, MeshSize};
use crate::pipeline::stage::{typed_params, Stage, StageContext, StageError};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct FemStageParams {
    /// m
    pub width: f64,
    /// m
    pub height: f64,
    /// Pa
    pub E: f64,
    pub nu: f64,
    pub plane: PlaneKind,
    pub bottom: BottomKind,
    /// Pa, compressive positive
    pub pressure: f64,
    /// m
    pub plate_thickness: f64,
    /// Pa
    pub plate_E: f64,
    pub plate_nu: f64,
    pub elements: ElementsKind,
    pub cells: Option<usize>,
    pub triangles: usize,
    pub pattern: PatternKind,
    /// m
    pub thickness: f64,
    pub grading: f64,
    pub error_estimate: bool,
}

impl FemStageParams {
    pub fn to_fem(&self) -> FemParams {
        FemParams {
            width: self.width,
            height: self.height,
            e: self.E,
            nu: self.nu,
            plane: self.plane.into(),
            bottom: self.bottom.into(),
            pressure: self.pressure,
            plate_thickness: self.plate_thickness,
            plate_e: self.plate_E,
            plate_nu: self.plate_nu,
            elements: self.elements.into(),
            mesh: match self.cells {
                Some(c) => MeshSize::Cells(c),
                None => MeshSize::Triangles(self.triangles),
            },
            pattern: self.pattern.into(),
            thickness: self.thickness,
            grading: self.grading,
            ..FemParams::default()
        }
    }
}

pub struct FemReferenceStage;

/// Memory per triangle of the solve (mesh, sparse stiffness, nested-
/// dissection Cholesky factor, the Richardson meshes): measured ≈ 1.3 KB
/// (T3) and ≈ 6.2 KB (T6) at 4·10⁵ triangles; the factor's fill grows like
/// n log n, hence the log factor beyond that size.
fn check_mesh_memory(p: &FemStageParams) -> Result<(), StageError> {
    let per_cell = if p.pattern == PatternKind::CrissCross {
        4.0
    } else {
        2.0
    };
    let (what, n) = match p.cells {
        Some(c) => {
            let c = c as f64;
            let (long, short) = (p.width.max(p.height), p.width.min(p.height));
            let other = (c * short / long).ceil().max(1.0);
            (
                format!("`cells` = {c} ({} triangles)", per_cell * c * other),
                per_cell * c * other,
            )
        }
        None => (format!("`triangles` = {}", p.triangles), p.triangles as f64),
    };
    let base = if p.elements == ElementsKind::Quadratic {
        7000.0
    } else {
        1500.0
    };
    let fill = (n.max(2.0).log2() / 4e5f64.log2()).max(1.0);
    crate::pipeline::limits::check_memory(&what, n, base * fill).map_err(StageError::bad)
}

fn region_name(r: fem::Region) -> String {
    match r {
        fem::Region::Sample => "sample",
        fem::Region::BottomPlate => "bottom_plate",
        fem::Region::TopPlate => "top_plate",
    }
    .to_string()
}

impl Stage for FemReferenceStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p: FemStageParams = typed_params("fem_reference", params)?;
        p.to_fem()
            .validate()
            .map_err(|e| StageError::bad(e.to_string()))?;
        check_mesh_memory(&p)
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: FemStageParams = ctx.typed()?;
        let fp = p.to_fem();
        ctx.progress(0, 3, "fine mesh");
        // Errors that name a parameter (a plate thinner than one element, a mesh
        // too large) are the user's input: exit 2.
        let r = fem::run(&fp).map_err(|e| match e.parameter() {
            Some(_) => StageError::bad(e.to_string()),
            None => StageError::failed(e.to_string()),
        })?;
        ctx.write_table(
            "nodes",
            &Table::new()
                .with("x", Column::F64(r.nodes.x.clone()))
                .with("y", Column::F64(r.nodes.y.clone()))
                .with("ux", Column::F64(r.nodes.ux.clone()))
                .with("uy", Column::F64(r.nodes.uy.clone())),
        )?;
        ctx.write_table(
            "elements",
            &Table::new()
                .with("cx", Column::F64(r.elements.cx.clone()))
                .with("cy", Column::F64(r.elements.cy.clone()))
                .with("sxx", Column::F64(r.elements.sxx.clone()))
                .with("syy", Column::F64(r.elements.syy.clone()))
                .with("sxy", Column::F64(r.elements.sxy.clone()))
                .with(
                    "region",
                    Column::Str(r.elements.region.iter().map(|&g| region_name(g)).collect()),
                ),
        )?;
        let mut m = Map::new();
        m.insert("energy_sample".into(), json!(r.energy_sample));
        m.insert("energy_total".into(), json!(r.energy_total));
        m.insert("triangles".into(), json!(r.triangles));
        m.insert("dofs".into(), json!(r.dofs));
        m.insert("cells".into(), json!(r.cells));
        m.insert("h".into(), json!(r.h));
        // Mesh + assembly + ordering + factorisation + solve + energies.
        m.insert("solve_s".into(), json!(r.timings.total_s));
        m.insert("factor_s".into(), json!(r.timings.factor_s));
        m.insert("residual".into(), json!(r.residual));
        m.insert("solver".into(), json!(r.solver));
        m.insert("factor_entries".into(), json!(r.factor_entries));
        m.insert("plane".into(), json!(p.plane.name()));
        m.insert("bottom".into(), json!(p.bottom.name()));
        m.insert("plate_thickness".into(), json!(p.plate_thickness));
        m.insert("pressure".into(), json!(p.pressure));
        m.insert("width".into(), json!(p.width));
        m.insert("height".into(), json!(p.height));
        if p.error_estimate && r.cells >= 8 {
            ctx.progress(1, 3, "coarser meshes for the error estimate");
            match fem::richardson::estimate_error(&fp, &r) {
                Ok(x) => {
                    m.insert("energy_sample_extrapolated".into(), json!(x.sample.value));
                    m.insert("energy_total_extrapolated".into(), json!(x.total.value));
                    m.insert("observed_order".into(), json!(x.sample.order));
                    m.insert(
                        "error_estimate".into(),
                        json!(x.sample.error / x.sample.value.abs()),
                    );
                    m.insert("error_estimate_meshes".into(), json!(x.cells));
                }
                Err(e) => {
                    // The patch-test case is exact on every mesh: nothing to extrapolate.
                    let mut q = fp.clone();
                    q.mesh = MeshSize::Cells(r.cells / 2);
                    let exact = fem::run(&q)
                        .map(|c| {
                            ((c.energy_sample - r.energy_sample) / r.energy_sample).abs() < 1e-10
                        })
                        .unwrap_or(false);
                    if exact {
                        m.insert("energy_sample_extrapolated".into(), json!(r.energy_sample));
                        m.insert("energy_total_extrapolated".into(), json!(r.energy_total));
                        m.insert("error_estimate".into(), json!(0.0));
                        m.insert(
                            "error_estimate_note".into(),
                            json!("mesh-independent (uniform stress): exact"),
                        );
                    } else {
                        m.insert(
                            "error_estimate_note".into(),
                            json!(format!("no estimate: {e}")),
                        );
                    }
                }
            }
        }
        ctx.progress(3, 3, "done");
        Ok(m)
    }
}
