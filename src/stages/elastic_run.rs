//! `elastic_run` stage: adapts [`crate::elastic`] to artifacts.

use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{Column, Table};
use crate::elastic::{self, ElasticParams, Solver};
use crate::pipeline::spec::Plan;
use crate::pipeline::stage::{typed_params, Stage, StageContext, StageError};

use super::alpha_source::{self, AlphaRequest, TestBoundary};
use super::choices::{BottomKind, LoadKind, SolverKind};
use super::material::{MaterialParams, NoUnknownKeys};
use super::packing::load_specimen;

/// The stage's parameters (units and ranges in `stages/elastic_run.yaml`).
#[derive(Debug, Clone, Deserialize)]
pub struct ElasticStageParams {
    #[serde(flatten)]
    pub material: MaterialParams,
    /// Pa
    pub pressure: f64,
    pub load: LoadKind,
    pub bottom: BottomKind,
    pub solver: SolverKind,
    pub relax_tolerance: f64,
    pub relax_max_steps: usize,
    pub remove_mechanisms: bool,
    #[serde(flatten)]
    _unknown: NoUnknownKeys,
}

impl ElasticStageParams {
    pub fn to_params(&self, alpha: f64) -> Result<ElasticParams, StageError> {
        Ok(ElasticParams {
            e: self.material.E,
            nu: self.material.nu,
            pressure: self.pressure,
            stiffness: self.material.stiffness()?,
            section: self.material.section(),
            alpha,
            load: self.load.into(),
            bottom: self.bottom.into(),
            solver: match self.solver {
                SolverKind::Relaxation => Solver::Relaxation {
                    force_tolerance: self.relax_tolerance,
                    max_steps: self.relax_max_steps,
                },
                SolverKind::Static => Solver::Static,
            },
            remove_mechanisms: self.remove_mechanisms,
        })
    }
}

/// Descriptors of the packing carried into the elastic summary (the α fit
/// reads them from there).
const PACKING_KEYS: &[&str] = &[
    "particles",
    "packing_fraction",
    "coordination_number",
    "coordination_number_bulk",
    "coordination_number_no_rattlers",
    "polydispersity",
    "boundary_fraction",
    "r_mean",
];

pub struct ElasticRunStage;

impl Stage for ElasticRunStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p: ElasticStageParams = typed_params("elastic_run", params)?;
        p.to_params(p.material.alpha.unwrap_or(1.0))?
            .validate()
            .map_err(|e| StageError::bad(e.to_string()))
    }

    fn validate_plan(&self, plan: &Plan, inst: usize) -> Result<(), StageError> {
        alpha_source::check_plan(plan, inst)
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: ElasticStageParams = ctx.typed()?;
        let pin = ctx.input("packing")?;
        super::packing::require_rectangle(pin, "elastic_run")?;
        let spec = load_specimen(pin)?;
        let req = AlphaRequest {
            alpha: p.material.alpha,
            law: p.material.alpha_law,
            params: ctx.params,
            boundary: TestBoundary {
                load: p.load,
                bottom: p.bottom,
            },
        };
        let a = alpha_source::resolve(ctx, &req, ctx.input_opt("alpha_fit"), pin)?;
        let alpha = a.value;
        let ep = p.to_params(alpha)?;
        let mut show = |ph: elastic::phase::Phase| ctx.progress(ph.ordinal(), 4, &ph.describe());
        let r = elastic::run_observed(&spec, &ep, &mut show).map_err(|e| match e {
            elastic::ElasticError::NoTopParticles | elastic::ElasticError::NoBottomParticles => {
                StageError::bad(format!("packing `{}`: {e}", pin.id))
            }
            other => StageError::failed(format!("packing `{}`: {other}", pin.id)),
        })?;
        ctx.write_table(
            "displacements",
            &Table::new()
                .with("id", Column::U32((0..spec.len() as u32).collect()))
                .with("ux", Column::F64(r.ux.clone()))
                .with("uy", Column::F64(r.uy.clone()))
                .with("theta", Column::F64(r.theta.clone()))
                .with("kept", Column::Bool(r.kept.clone())),
        )?;
        ctx.write_table(
            "bond_forces",
            &Table::new()
                .with("i", Column::U32(spec.bonds.iter().map(|b| b[0]).collect()))
                .with("j", Column::U32(spec.bonds.iter().map(|b| b[1]).collect()))
                .with("kn", Column::F64(r.bond_kn.clone()))
                .with("ks", Column::F64(r.bond_ks.clone()))
                .with("un", Column::F64(r.bond_un.clone()))
                .with("us", Column::F64(r.bond_us.clone()))
                .with("fn", Column::F64(r.bond_fn.clone()))
                .with("fs", Column::F64(r.bond_fs.clone()))
                .with("energy", Column::F64(r.bond_energy.clone()))
                .with("kept", Column::Bool(r.bond_kept.clone())),
        )?;
        ctx.progress(4, 4, "done");
        let mut m = Map::new();
        m.insert("strain_energy".into(), json!(r.strain_energy));
        m.insert("external_work".into(), json!(r.external_work));
        m.insert(
            "clapeyron_error".into(),
            json!(((r.strain_energy - r.external_work) / r.external_work).abs()),
        );
        m.insert("effective_modulus".into(), json!(r.effective_modulus));
        m.insert("top_displacement".into(), json!(r.top_displacement));
        m.insert("poisson_ratio".into(), json!(r.poisson_ratio));
        m.insert(
            "coordination_number_solved".into(),
            json!(r.coordination_number),
        );
        m.insert("residual".into(), json!(r.residual));
        m.insert("solver".into(), json!(r.solver));
        m.insert("steps".into(), json!(r.steps));
        m.insert("thickness".into(), json!(r.thickness));
        a.insert_summary(&mut m);
        m.insert("bottom".into(), json!(p.bottom.name()));
        m.insert("load".into(), json!(p.load.name()));
        let pc = &r.pruning;
        m.insert("pruned_rattlers".into(), json!(pc.rattlers));
        m.insert(
            "pruned_detached_particles".into(),
            json!(pc.detached_particles),
        );
        m.insert("pruned_dangling".into(), json!(pc.dangling));
        m.insert(
            "pruned_hanging_particles".into(),
            json!(pc.hanging_particles),
        );
        m.insert("zero_modes".into(), json!(pc.zero_modes));
        for k in PACKING_KEYS {
            if let Some(v) = pin.summary.get(*k) {
                m.insert((*k).to_string(), v.clone());
            }
        }
        m.insert(
            "packing_method".into(),
            pin.params.get("method").cloned().unwrap_or(Json::Null),
        );
        // Content, not the producing pipeline's instance name: the same key
        // must give the same bytes whichever pipeline ran it first.
        m.insert(
            "packing_instance".into(),
            json!(format!("packing@{}", &pin.key[..12.min(pin.key.len())])),
        );
        m.insert("packing_key".into(), json!(pin.key));
        Ok(m)
    }
}
