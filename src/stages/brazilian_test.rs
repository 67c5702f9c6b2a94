//! `brazilian_test` stage: adapts [`crate::dem::brazilian`] (the ISRM
//! indirect tensile test of a disc specimen) to artifacts. Its parameters
//! are the compression test's, without the notch, plus the jaws' loading
//! arc; its outputs are the compression test's (docs/method.md, section
//! 4.4).

use serde_json::{json, Map, Value as Json};

use crate::dem::{self, BrazilianParams, LoadDirection};
use crate::pipeline::spec::Plan;
use crate::pipeline::stage::{typed_params, Stage, StageContext, StageError};

use super::alpha_source::{self, AlphaRequest, PLATEN_ROLLER};
use super::choices::SpecimenShape;
use super::compression_test::{
    apply_material, check_test_params, insert_break_modes, insert_material, progress_reporter,
    run_or_resume, summary, write_test_outputs, CompressionStageParams,
};
use super::packing::load_specimen;
use super::summaries::PackingSummary;

/// The stage's parameters: the loading arc 2α (degrees) and the rest, which
/// are the compression test's (`notch_depth` excepted: a disc has none).
#[derive(Debug, Clone)]
pub struct BrazilianStageParams {
    pub test: CompressionStageParams,
    /// degrees, the full arc 2α
    pub loading_arc: f64,
}

impl BrazilianStageParams {
    /// Parse the stage's parameter map; an unknown key is refused by the
    /// compression test's parameter struct.
    pub fn parse(params: &Map<String, Json>) -> Result<Self, StageError> {
        let mut rest = params.clone();
        let arc = rest.remove("loading_arc").ok_or_else(|| {
            StageError::bad("stage type `brazilian_test`: parameter `loading_arc` is missing")
        })?;
        let loading_arc = arc.as_f64().ok_or_else(|| {
            StageError::bad(format!(
                "stage type `brazilian_test`: parameter `loading_arc` = {arc}: a number of degrees is expected"
            ))
        })?;
        if rest.contains_key("notch_depth") {
            return Err(StageError::bad(
                "stage type `brazilian_test`: parameters: unknown field `notch_depth` (a disc has no notch)",
            ));
        }
        rest.insert("notch_depth".into(), json!(0.0));
        rest.entry("checkpoint").or_insert(json!(false));
        Ok(BrazilianStageParams {
            test: typed_params("brazilian_test", &rest)?,
            loading_arc,
        })
    }
}

pub struct BrazilianTestStage;

impl Stage for BrazilianTestStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p = BrazilianStageParams::parse(params.map())?;
        check_test_params(&p.test)?;
        if !(p.loading_arc > 0.0 && p.loading_arc <= 90.0) {
            return Err(StageError::bad(format!(
                "parameter `loading_arc` = {}: expected an arc in (0, 90] degrees",
                p.loading_arc
            )));
        }
        Ok(())
    }

    fn validate_plan(&self, plan: &Plan, inst: usize) -> Result<(), StageError> {
        alpha_source::check_plan(plan, inst)
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let mut p = BrazilianStageParams::parse(ctx.params)?;
        let material = apply_material(ctx, &mut p.test)?;
        let pin = ctx.input("packing")?;
        if pin.summary_as::<PackingSummary>()?.shape != SpecimenShape::Disc {
            return Err(StageError::bad(
                "input `packing` is not a disc: give the packing stage `shape: disc` and a `diameter`",
            ));
        }
        let spec = load_specimen(pin)?;
        let req = AlphaRequest {
            alpha: p.test.material.alpha,
            law: p.test.material.alpha_law,
            params: ctx.params,
            boundary: PLATEN_ROLLER,
        };
        let a = alpha_source::resolve(ctx, &req, ctx.input_opt("alpha_fit"), pin)?;
        let bp = BrazilianParams {
            test: p.test.to_test_params(a.value, LoadDirection::Compression)?,
            loading_arc_deg: p.loading_arc,
        };
        let mut progress = progress_reporter(ctx);
        let (r, restart) = run_or_resume(ctx, p.test.checkpoint, |start| {
            dem::run_brazilian_from(&spec, &bp, start, &mut progress)
        })?;
        write_test_outputs(ctx, &spec, &r.test)?;
        let mut m = summary(&p.test, &a, &spec, &r.test.summary);
        // A disc's stress/strain slope is a structural stiffness, not a
        // modulus: the uniaxial elastic keys are replaced by it.
        for k in [
            "youngs_modulus",
            "target_modulus",
            "modulus_error",
            "poisson_ratio",
            "target_poisson_ratio",
            "secant_modulus",
            "tangent_modulus",
            "notched_bonds",
        ] {
            m.remove(k);
        }
        m.insert(
            "diametral_stiffness".into(),
            json!(r.test.summary.youngs_modulus),
        );
        insert_break_modes(&mut m, &r.test.breaks);
        insert_brazilian(&mut m, &r);
        insert_material(&mut m, &material);
        m.extend(restart);
        Ok(m)
    }
}

/// The Brazilian test's own summary keys: σ_t, the jaws, the first breaks
/// and where the crack runs.
fn insert_brazilian(m: &mut Map<String, Json>, r: &dem::BrazilianResult) {
    let b = &r.brazilian;
    m.insert(
        "tensile_strength_measured".into(),
        json!(b.tensile_strength),
    );
    m.insert("peak_load".into(), json!(b.peak_load));
    m.insert("diameter".into(), json!(b.diameter));
    m.insert("thickness".into(), json!(b.thickness));
    m.insert("loading_arc".into(), json!(b.loading_arc_deg));
    m.insert("jaw_disks_top".into(), json!(b.jaw_disks[0]));
    m.insert("jaw_disks_bottom".into(), json!(b.jaw_disks[1]));
    m.insert("centre_factor".into(), json!(b.centre_factor));
    for (prefix, fb) in [
        ("first_break", b.first_break),
        ("first_central_break", b.first_central_break),
    ] {
        if let Some(f) = fb {
            m.insert(format!("{prefix}_load"), json!(f.load));
            m.insert(format!("{prefix}_radius_ratio"), json!(f.radius_ratio));
            m.insert(format!("{prefix}_centre_stress"), json!(f.centre_stress));
        }
    }
    let mut breaks = crate::fracture::Breaks::default();
    for e in &r.test.breaks {
        breaks.push(
            e.point[0],
            e.point[1],
            e.contact_area,
            e.mode,
            e.axial_strain,
        );
    }
    if let Ok(Some(o)) = crate::fracture::crack_orientation(&breaks) {
        m.insert("crack_angle_deg".into(), json!(o.angle_deg));
        m.insert("crack_anisotropy".into(), json!(o.anisotropy));
    }
}
