//! Where a stage's α comes from (docs/method.md, section 1.4): an explicit
//! parameter, the law of an `alpha_fit` input inside its validated range, or
//! the exact α of the specimen itself, L_p(α = 1)/L_e, with both energies for
//! *that* specimen (its width and height, the using stage's E, ν, stiffness
//! formula and section, the using test's boundary conditions).
//!
//! α is an energy ratio, so it travels between specimens only as a ratio:
//! the specimen's strain energy is never divided by another specimen's
//! continuum energy. A stage that takes α from a fit made with another E, ν,
//! stiffness formula or section is refused before anything runs.

use super::choices::{AlphaLaw, BottomKind, LoadKind};
use super::summaries::{AlphaFitSummary, ElasticRunSummary, FemSummary, PackingSummary};
use std::collections::BTreeMap;

use serde_json::{json, Map, Value as Json};

use crate::pipeline::spec::Plan;
use crate::pipeline::stage::{InputRef, ParamSet, StageContext, StageError};

use super::alpha_fit::alpha_from_law;

use super::material::MATERIAL_KEYS;

/// How the using stage loads its specimen: the boundary conditions the
/// specimen's exact α is computed under.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TestBoundary {
    /// `elastic_run` load.
    pub load: LoadKind,
    /// `elastic_run` bottom.
    pub bottom: BottomKind,
}

/// The compression, tension and Brazilian tests: rigid platen on top, the
/// bottom held vertically only.
pub const PLATEN_ROLLER: TestBoundary = TestBoundary {
    load: LoadKind::Platen,
    bottom: BottomKind::Roller,
};

/// Which kind of source gave α (summary key `alpha_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlphaKind {
    /// The stage's own `alpha` parameter.
    Parameter,
    /// No `alpha_fit` input and no parameter: α = 1.
    Default,
    /// The fitted law at the packing's descriptors.
    Law,
    /// The packing's own α_i, computed by the fit.
    ExactFromFit,
    /// L_p/L_e of this specimen, from cached dynamic instances.
    ExactSpecimen,
}

impl AlphaKind {
    pub fn token(self) -> &'static str {
        match self {
            AlphaKind::Parameter => "parameter",
            AlphaKind::Default => "default",
            AlphaKind::Law => "law",
            AlphaKind::ExactFromFit => "exact_fit",
            AlphaKind::ExactSpecimen => "exact_specimen",
        }
    }
}

/// Which plane convention the calibration aimed at (what the specimen's
/// measured modulus is to be compared with).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    Strain,
    Stress,
}

impl Plane {
    fn from_fem(params: &Map<String, Json>) -> Plane {
        match params.get("plane").and_then(Json::as_str) {
            Some("stress") => Plane::Stress,
            _ => Plane::Strain,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Plane::Strain => "plane strain",
            Plane::Stress => "plane stress",
        }
    }
    /// The uniaxial in-plane modulus of a laterally free specimen:
    /// E/(1−ν²) in plane strain, E in plane stress.
    pub fn uniaxial_modulus(self, e: f64, nu: f64) -> f64 {
        match self {
            Plane::Strain => e / (1.0 - nu * nu),
            Plane::Stress => e,
        }
    }
    /// The in-plane Poisson's ratio: ν/(1−ν) in plane strain, ν in plane stress.
    pub fn in_plane_poisson(self, nu: f64) -> f64 {
        match self {
            Plane::Strain => nu / (1.0 - nu),
            Plane::Stress => nu,
        }
    }
}

/// α and where it came from.
#[derive(Debug, Clone)]
pub struct Alpha {
    pub value: f64,
    pub kind: AlphaKind,
    /// One line for people: which law, which instances.
    pub detail: String,
    pub plane: Plane,
}

impl Alpha {
    /// The summary entries every α-using stage writes.
    pub fn insert_summary(&self, m: &mut Map<String, Json>) {
        m.insert("alpha".into(), json!(self.value));
        m.insert("alpha_source".into(), json!(self.kind.token()));
        m.insert("alpha_detail".into(), json!(self.detail));
        m.insert("calibration_plane".into(), json!(self.plane.name()));
    }
}

/// What the using stage asks for.
pub struct AlphaRequest<'a> {
    /// The stage's `alpha` parameter.
    pub alpha: Option<f64>,
    pub law: AlphaLaw,
    /// The stage's own resolved parameters (E, nu, stiffness, section, …).
    pub params: &'a Map<String, Json>,
    pub boundary: TestBoundary,
}

/// Refuse a use whose material differs from the fit's: `what` names both
/// sides in the message.
pub fn check_material<F: ParamSet + ?Sized, U: ParamSet + ?Sized>(
    fit_params: &F,
    use_params: &U,
    fit_name: &str,
    use_name: &str,
) -> Result<(), StageError> {
    for k in MATERIAL_KEYS {
        let applies = match *k {
            "slab_thickness" => use_params.get("section").and_then(Json::as_str) == Some("slab"),
            "kn" | "ks" => use_params.get("stiffness").and_then(Json::as_str) == Some("explicit"),
            _ => true,
        };
        if !applies {
            continue;
        }
        let (a, b) = (fit_params.get(k), use_params.get(k));
        let same = match (a.and_then(Json::as_f64), b.and_then(Json::as_f64)) {
            (Some(x), Some(y)) => x == y,
            _ => a == b,
        };
        if !same {
            let show = |v: Option<&Json>| v.map(Json::to_string).unwrap_or_else(|| "unset".into());
            return Err(StageError::bad(format!(
                "`{k}` is {} in {use_name} but {} in the elastic runs of the α fit {fit_name}: \
                 α is an energy ratio for one material, stiffness formula and section; \
                 calibrate at the values the test uses (docs/method.md, section 1.4)",
                show(b),
                show(a)
            )));
        }
    }
    Ok(())
}

/// Plan-time check (before anything runs): every `alpha_fit` input of
/// instance `inst` was fitted with the instance's own material.
pub fn check_plan(plan: &Plan, inst: usize) -> Result<(), StageError> {
    let me = &plan.instances[inst];
    check_ks_kn(&me.params, |name| {
        me.inputs.get(name).is_some_and(|list| !list.is_empty())
    })?;
    if me.params.get("alpha").is_some_and(|a| !a.is_null()) {
        return Ok(());
    }
    for &(fit, _) in me.inputs.get("alpha_fit").into_iter().flatten() {
        let fit_inst = &plan.instances[fit];
        for &(el, _) in fit_inst.inputs.get("elastic").into_iter().flatten() {
            let el_inst = &plan.instances[el];
            check_material(
                &el_inst.params,
                &me.params,
                &format!("`{}` (elastic run `{}`)", fit_inst.id, el_inst.id),
                &format!("`{}`", me.id),
            )?;
        }
    }
    Ok(())
}

/// A bond ratio `ks_kn` is the stage's own choice of ks: an α calibrated
/// with the stiffness formula's ks = kn·G/E (an `alpha_fit` input, unless
/// `alpha` is given) or a model calibration's ν (a `material` input) would
/// not belong to those bonds, so the pair is refused. `has_input` says
/// whether the stage has an input of that name.
pub fn check_ks_kn<P: ParamSet + ?Sized>(
    params: &P,
    has_input: impl Fn(&str) -> bool,
) -> Result<(), StageError> {
    if params.get("ks_kn").is_none_or(Json::is_null) {
        return Ok(());
    }
    if has_input("material") {
        return Err(StageError::bad(
            "parameter `ks_kn` with a `material` input: the model calibration's ν sets ks/kn; \
             leave ks_kn out, or drop the material input",
        ));
    }
    let alpha_given = params.get("alpha").is_some_and(|a| !a.is_null());
    if has_input("alpha_fit") && !alpha_given {
        return Err(StageError::bad(
            "parameter `ks_kn` with α from an `alpha_fit` input: that fit's elastic runs used \
             ks/kn = G/E = 1/(2(1+ν)), not this ratio; give `alpha` explicitly, or leave ks_kn out",
        ));
    }
    Ok(())
}

/// α for a stage: explicit, else from the α fit at this packing, else 1.
pub fn resolve(
    ctx: &StageContext,
    req: &AlphaRequest,
    fit: Option<&InputRef>,
    packing: &InputRef,
) -> Result<Alpha, StageError> {
    if let Some(a) = req.alpha {
        return Ok(Alpha {
            value: a,
            kind: AlphaKind::Parameter,
            detail: "the stage's alpha parameter".into(),
            plane: Plane::Strain,
        });
    }
    check_ks_kn(req.params, |name| match name {
        "alpha_fit" => fit.is_some(),
        other => ctx.input_opt(other).is_some(),
    })?;
    let Some(fit) = fit else {
        return Ok(Alpha {
            value: 1.0,
            kind: AlphaKind::Default,
            detail: "no alpha_fit input: α = 1".into(),
            plane: Plane::Strain,
        });
    };
    // the material parameters of the elastic runs behind the fit
    let fit_params = &fit.summary_as::<AlphaFitSummary>()?.elastic_params;
    check_material(fit_params, req.params, "input", "this stage")?;
    let fem = fit_fem(ctx, fit)?;
    let plane = Plane::from_fem(&fem.params);
    let same_boundary = fit_params.get("load").and_then(Json::as_str)
        == Some(req.boundary.load.name())
        && fit_params.get("bottom").and_then(Json::as_str) == Some(req.boundary.bottom.name());
    let (value, kind, detail) = match alpha_from_law(fit, req.law, packing, same_boundary)? {
        Some(found) => found,
        None => exact_specimen(ctx, req, fit, fit_params, &fem, packing)?,
    };
    Ok(Alpha {
        value,
        kind,
        detail,
        plane,
    })
}

/// The FEM reference instance the fit used.
fn fit_fem(ctx: &StageContext, fit: &InputRef) -> Result<InputRef, StageError> {
    let key = fit
        .input_keys
        .get("fem")
        .and_then(|v| v.first())
        .ok_or_else(|| StageError::failed("the α fit has no fem input"))?;
    ctx.instance(key)
}

/// α = L_p(α = 1)/L_e of this specimen (eq 3), both energies computed as
/// cached dynamic instances: an `elastic_run` of the packing under the using
/// test's boundary conditions and an `fem_reference` of the specimen's own
/// width and height with the same material and bottom condition.
fn exact_specimen(
    ctx: &StageContext,
    req: &AlphaRequest,
    fit: &InputRef,
    fit_params: &Map<String, Json>,
    fem: &InputRef,
    packing: &InputRef,
) -> Result<(f64, AlphaKind, String), StageError> {
    let mut ep = fit_params.clone();
    ep.insert("alpha".into(), json!(1.0));
    ep.insert("load".into(), json!(req.boundary.load.name()));
    ep.insert("bottom".into(), json!(req.boundary.bottom.name()));
    let mut inputs = BTreeMap::new();
    inputs.insert("packing".to_string(), vec![packing.clone()]);
    let (el, _) = ctx.run_dynamic("elastic_run", ep.clone(), inputs)?;

    let pk: PackingSummary = packing.summary_as()?;
    let (w, h) = (pk.width, pk.height);
    let mut fp = fem.params.clone();
    fp.insert("width".into(), json!(w));
    fp.insert("height".into(), json!(h));
    for k in ["E", "nu", "pressure"] {
        if let Some(v) = ep.get(k) {
            fp.insert(k.into(), v.clone());
        }
    }
    fp.insert("bottom".into(), json!(req.boundary.bottom.name()));
    // A platen test has no bonded steel plates: its continuum is the
    // specimen alone.
    let platen_test = req.boundary == PLATEN_ROLLER;
    if platen_test {
        fp.insert("plate_thickness".into(), json!(0.0));
    }
    let (fe, _) = ctx.run_dynamic("fem_reference", fp, BTreeMap::new())?;

    let lp = el.summary_as::<ElasticRunSummary>()?.strain_energy;
    let total =
        !platen_test && fit.params.get("fem_energy").and_then(Json::as_str) == Some("total");
    let fem_summary: FemSummary = fe.summary_as()?;
    let le = if total {
        fem_summary.energy_total
    } else {
        fem_summary.energy_sample
    };
    let nc = pk.coordination_number;
    Ok((
        lp / le,
        AlphaKind::ExactSpecimen,
        format!(
            "exact α = L_p/L_e of this specimen ({w} × {h} m, N_c {nc:.3}, {} load, {} bottom): \
             outside the {} law's validated range; elastic_run {}, fem_reference {}",
            req.boundary.load.name(),
            req.boundary.bottom.name(),
            req.law.name(),
            &el.key[..12.min(el.key.len())],
            &fe.key[..12.min(fe.key.len())]
        ),
    ))
}
