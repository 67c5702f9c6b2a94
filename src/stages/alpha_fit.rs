//! `alpha_fit` stage: the α(N_c) calibration (paper section 2, eq 8) and its
//! verification, adapting [`crate::elastic::alpha`] to artifacts.

use super::choices::{AlphaLaw, FemEnergy};
use super::summaries::{AlphaFitSummary, ElasticRunSummary, FemSummary, PackingSummary};
use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{Column, Table};
use crate::elastic::alpha::{self, Candidate, Descriptors, FittedLaw, CANDIDATES};
use crate::pipeline::stage::{typed_params, InputRef, Stage, StageContext, StageError};

use super::alpha_source::AlphaKind;

/// The paper's published values (section 2).
pub const PAPER_A: f64 = 9.13;
pub const PAPER_B: f64 = 2.54;
pub const PAPER_R: f64 = 0.967;
pub const PAPER_ALPHA_C: f64 = 60.5;
pub const PAPER_FEM: f64 = 0.151;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlphaFitParams {
    pub fem_energy: FemEnergy,
    pub verify: bool,
    pub subset_min_particles: usize,
    pub subset_min_fraction: f64,
}

pub struct AlphaFitStage;

/// The elastic runs' summaries, typed (a missing key is a named error).
fn elastic_summaries(runs: &[InputRef]) -> Result<Vec<ElasticRunSummary>, StageError> {
    runs.iter().map(InputRef::summary_as).collect()
}

fn law_json(l: &FittedLaw) -> Json {
    json!({"law": l.candidate.name(), "coefficients": l.coef})
}

/// The key of the packing behind an elastic run (its own key when it has
/// no packing input).
fn packing_key(r: &InputRef) -> String {
    r.input_keys
        .get("packing")
        .and_then(|v| v.first())
        .cloned()
        .unwrap_or_else(|| r.key.clone())
}

/// A label of a packing derived from its content (method and radius
/// distribution or lattice): the stage names of the pipeline that produced
/// it are not part of the key, so they must not be part of the bytes. The
/// report regroups rows by the current pipeline's stage names.
fn content_case(r: &ElasticRunSummary) -> String {
    r.packing_method.as_deref().unwrap_or("packing").to_string()
}

/// α for a packing from a finished α fit, when the fit itself answers: the
/// chosen law at the packing's descriptors inside the law's validated range,
/// or the packing's own exact α_i when it was part of the fit and the using
/// stage loads it as the fit did (`same_boundary`). `None`: the specimen's
/// own exact α must be computed (see [`super::alpha_source`]).
pub fn alpha_from_law(
    fit: &InputRef,
    law: AlphaLaw,
    packing: &InputRef,
    same_boundary: bool,
) -> Result<Option<(f64, AlphaKind, String)>, StageError> {
    let s: AlphaFitSummary = fit.summary_as()?;
    let d = packing.summary_as::<PackingSummary>()?.descriptors();
    let exact = s
        .exact_alpha
        .get(&packing.key)
        .copied()
        .flatten()
        .filter(|_| same_boundary);
    let inside = |r: [Option<f64>; 2], x: f64| {
        let lo = r[0].unwrap_or(f64::INFINITY);
        let hi = r[1].unwrap_or(f64::NEG_INFINITY);
        let tol = 1e-6 + 1e-9 * hi.abs();
        x >= lo - tol && x <= hi + tol
    };
    let from_fit = |a: f64, why: &str| {
        Some((
            a,
            AlphaKind::ExactFromFit,
            format!("exact α_i of this packing from the α fit ({why})"),
        ))
    };
    if law == AlphaLaw::Exact {
        return Ok(exact.and_then(|a| from_fit(a, "alpha_law exact")));
    }
    let range = s.validated_range;
    let in_range =
        inside(range.coordination_number, d.nc) && inside(range.polydispersity, d.polydispersity);
    if !in_range {
        return Ok(exact.and_then(|a| from_fit(a, "outside the law's validated range")));
    }
    let (key, entry) = if law == AlphaLaw::Paper {
        ("paper_law", &s.paper_law)
    } else {
        ("best_law", &s.best_law)
    };
    let l = entry.fitted().ok_or_else(|| {
        StageError::failed(format!(
            "α fit `{}`: `{key}` names no known law (`{}`)",
            fit.id, entry.law
        ))
    })?;
    Ok(Some((
        l.alpha(&d),
        AlphaKind::Law,
        format!(
            "{} law of the α fit at N_c {:.3} (validated N_c range {})",
            l.candidate.name(),
            d.nc,
            serde_json::to_string(&range.coordination_number).unwrap_or_default()
        ),
    )))
}

impl Stage for AlphaFitStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let _: AlphaFitParams = typed_params("alpha_fit", params)?;
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: AlphaFitParams = ctx.typed()?;
        let fem = ctx.input("fem")?;
        let fem_summary: FemSummary = fem.summary_as()?;
        let le = if p.fem_energy == FemEnergy::Total {
            fem_summary.energy_total
        } else {
            fem_summary.energy_sample
        };
        let runs = ctx.inputs_all("elastic");
        let views = elastic_summaries(runs)?;
        check_runs(runs, &views, fem)?;
        let fit = Fit::new(&views, le)?;
        let verification = if p.verify {
            verify(ctx, runs, &fit)?
        } else {
            Verification::none(runs.len())
        };
        let in_subset = in_subset(&views, &p);
        write_packings(ctx, runs, &views, &fit, &verification, &in_subset)?;
        write_candidates(ctx, &fit)?;
        let m = summary(&p, runs, &fit, &verification, &in_subset);
        ctx.progress(1, 1, "done");
        Ok(m)
    }
}

/// The elastic runs can be fitted together: at least 3, uncorrected (α = 1),
/// under the FEM reference's boundary conditions, one material and one load.
fn check_runs(
    runs: &[InputRef],
    views: &[ElasticRunSummary],
    fem: &InputRef,
) -> Result<(), StageError> {
    let fem_bottom = fem.summary_as::<FemSummary>()?.bottom;
    if runs.len() < 3 {
        return Err(StageError::bad(format!(
            "input `elastic`: the fit needs at least 3 elastic runs, {} given",
            runs.len()
        )));
    }
    for (r, v) in runs.iter().zip(views) {
        if (v.alpha - 1.0).abs() > 1e-12 {
            return Err(StageError::bad(format!(
                "input `elastic`: run `{}` used α ≠ 1; the fit takes uncorrected runs",
                r.id
            )));
        }
        if v.bottom != fem_bottom {
            return Err(StageError::bad(format!(
                "elastic run `{}` has bottom \"{}\" but the FEM reference has bottom \"{fem_bottom}\": compare L_p only with an FEM reference under the same boundary conditions",
                r.id, v.bottom
            )));
        }
    }
    // One fit, one material: every run shares E, ν, stiffness formula,
    // section and boundary conditions with the first.
    for r in &runs[1..] {
        super::alpha_source::check_material(
            &runs[0].params,
            &r.params,
            "`elastic`",
            "another elastic run",
        )?;
        for k in ["load", "bottom", "pressure"] {
            if r.params.get(k) != runs[0].params.get(k) {
                return Err(StageError::bad(format!(
                    "input `elastic`: `{k}` differs between the elastic runs ({} and {}): one α fit takes runs under one load",
                    runs[0].params.get(k).map(Json::to_string).unwrap_or_default(),
                    r.params.get(k).map(Json::to_string).unwrap_or_default()
                )));
            }
        }
    }
    Ok(())
}

/// The α fit of the elastic runs against the FEM energy L_e: the power law
/// of eq 8, the paper's law and the best leave-one-out candidate.
struct Fit {
    le: f64,
    rows: Vec<Descriptors>,
    lp: Vec<f64>,
    nc: Vec<f64>,
    alpha_exact: Vec<f64>,
    fit_log: alpha::PowerLawFit,
    fit_nl: Option<alpha::PowerLawFit>,
    law: alpha::AlphaLaw,
    paper_law: FittedLaw,
    reports: Vec<alpha::LooReport>,
    best: alpha::LooReport,
    best_law: FittedLaw,
}

impl Fit {
    /// Fit every law to the runs' descriptors and exact α_i = L_p/L_e.
    fn new(runs: &[ElasticRunSummary], le: f64) -> Result<Self, StageError> {
        let rows: Vec<Descriptors> = runs.iter().map(|r| r.descriptors()).collect();
        let lp: Vec<f64> = runs.iter().map(|r| r.strain_energy).collect();
        let nc: Vec<f64> = rows.iter().map(|d| d.nc).collect();
        let alpha_exact: Vec<f64> = lp.iter().map(|l| l / le).collect();
        let fit_log = alpha::fit_log(&nc, &lp)
            .map_err(|e| StageError::failed(format!("power-law fit: {e}")))?;
        let fit_nl = alpha::fit_nonlinear(&nc, &lp).ok();
        let law = alpha::AlphaLaw::from_fit(&fit_log, le);
        let paper_law = alpha::fit_law(Candidate::PaperNc, &rows, &alpha_exact)
            .map_err(|e| StageError::failed(e.to_string()))?;
        let reports = alpha::compare(&CANDIDATES, &rows, &alpha_exact);
        let best = alpha::best(&reports)
            .ok_or_else(|| StageError::failed("no candidate law could be fitted"))?
            .clone();
        let best_law = alpha::fit_law(best.candidate, &rows, &alpha_exact)
            .map_err(|e| StageError::failed(e.to_string()))?;
        Ok(Fit {
            le,
            rows,
            lp,
            nc,
            alpha_exact,
            fit_log,
            fit_nl,
            law,
            paper_law,
            reports,
            best,
            best_law,
        })
    }

    /// The best law's held-out energy deviations.
    fn loo_best(&self) -> Vec<f64> {
        self.best
            .deviations
            .iter()
            .map(|&d| energy_dev(d))
            .collect()
    }
}

/// Energy deviation of a held-out prediction: L_p/L_e − 1 = α_i/α̂_i − 1.
fn energy_dev(d: f64) -> f64 {
    1.0 / (1.0 + d) - 1.0
}

/// L_p/L_e of every packing rerun with the calibrated α (NaN: not rerun).
struct Verification {
    ratio_paper: Vec<f64>,
    ratio_best: Vec<f64>,
    /// Dynamic instances that ran (the others were cached).
    dynamic_ran: usize,
}

impl Verification {
    /// No reruns (`verify: false`).
    fn none(n: usize) -> Self {
        Verification {
            ratio_paper: vec![f64::NAN; n],
            ratio_best: vec![f64::NAN; n],
            dynamic_ran: 0,
        }
    }
}

/// Verification: rerun every packing with the paper's and the best law's α.
fn verify(ctx: &StageContext, runs: &[InputRef], fit: &Fit) -> Result<Verification, StageError> {
    let mut v = Verification::none(runs.len());
    for (k, r) in runs.iter().enumerate() {
        ctx.progress(
            k as u64,
            runs.len() as u64,
            "verifying calibrated stiffness",
        );
        let pkey = r
            .input_keys
            .get("packing")
            .and_then(|v| v.first())
            .ok_or_else(|| StageError::failed("elastic run without a packing"))?;
        let packing = ctx.instance(pkey)?;
        for (lawx, out) in [
            (&fit.paper_law, &mut v.ratio_paper),
            (&fit.best_law, &mut v.ratio_best),
        ] {
            let mut params = r.params.clone();
            params.insert("alpha".into(), json!(lawx.alpha(&fit.rows[k])));
            let mut inputs = BTreeMap::new();
            inputs.insert("packing".to_string(), vec![packing.clone()]);
            let (res, ran) = ctx.run_dynamic("elastic_run", params, inputs)?;
            v.dynamic_ran += usize::from(ran);
            out[k] = res.summary_as::<ElasticRunSummary>()?.strain_energy / fit.le;
        }
    }
    Ok(v)
}

/// Which runs are single-size random packings with at least
/// `subset_min_particles` particles and `subset_min_fraction` packing fraction.
fn in_subset(runs: &[ElasticRunSummary], p: &AlphaFitParams) -> Vec<bool> {
    runs.iter()
        .map(|r| {
            r.packing_method.as_deref() == Some("random")
                && r.polydispersity < 1e-9
                && r.particles >= p.subset_min_particles as f64
                && r.packing_fraction >= p.subset_min_fraction
        })
        .collect()
}

/// The largest |x − 1| over the finite entries `mask` selects.
fn worst(v: &[f64], mask: &dyn Fn(usize) -> bool) -> f64 {
    v.iter()
        .enumerate()
        .filter(|(i, x)| mask(*i) && x.is_finite())
        .map(|(_, x)| (x - 1.0).abs())
        .fold(0.0f64, f64::max)
}

/// `[min, max]` of the values.
fn min_max(v: &[f64]) -> Json {
    json!([
        v.iter().cloned().fold(f64::INFINITY, f64::min),
        v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
    ])
}

/// The `packings` output: one row per elastic run.
fn write_packings(
    ctx: &StageContext,
    runs: &[InputRef],
    views: &[ElasticRunSummary],
    fit: &Fit,
    v: &Verification,
    in_subset: &[bool],
) -> Result<(), StageError> {
    let rows = &fit.rows;
    ctx.write_table(
        "packings",
        &Table::new()
            .with(
                "instance",
                Column::Str(
                    runs.iter()
                        .map(|r| format!("packing@{}", &packing_key(r)[..12]))
                        .collect(),
                ),
            )
            .with(
                "case",
                Column::Str(views.iter().map(content_case).collect()),
            )
            .with(
                "packing_key",
                Column::Str(runs.iter().map(packing_key).collect()),
            )
            .with(
                "particles",
                Column::U32(views.iter().map(|r| r.particles as u32).collect()),
            )
            .with(
                "packing_fraction",
                Column::F64(views.iter().map(|r| r.packing_fraction).collect()),
            )
            .with("coordination_number", Column::F64(fit.nc.clone()))
            .with(
                "coordination_number_bulk",
                Column::F64(rows.iter().map(|d| d.bulk_nc).collect()),
            )
            .with(
                "polydispersity",
                Column::F64(rows.iter().map(|d| d.polydispersity).collect()),
            )
            .with(
                "boundary_fraction",
                Column::F64(rows.iter().map(|d| d.boundary_fraction).collect()),
            )
            .with("strain_energy", Column::F64(fit.lp.clone()))
            .with("alpha_exact", Column::F64(fit.alpha_exact.clone()))
            .with(
                "alpha_paper_law",
                Column::F64(rows.iter().map(|d| fit.paper_law.alpha(d)).collect()),
            )
            .with(
                "alpha_best_law",
                Column::F64(rows.iter().map(|d| fit.best_law.alpha(d)).collect()),
            )
            .with("calibrated_ratio_paper", Column::F64(v.ratio_paper.clone()))
            .with("calibrated_ratio_best", Column::F64(v.ratio_best.clone()))
            .with("loo_deviation_best", Column::F64(fit.loo_best()))
            .with("in_subset", Column::Bool(in_subset.to_vec())),
    )
}

/// The `candidates` output: every candidate law's held-out worst and median
/// energy deviation and its coefficients.
fn write_candidates(ctx: &StageContext, fit: &Fit) -> Result<(), StageError> {
    let cand_rows: Vec<(String, f64, f64, String)> = fit
        .reports
        .iter()
        .map(|rep| {
            let coef = alpha::fit_law(rep.candidate, &fit.rows, &fit.alpha_exact)
                .map(|l| format!("{:?}", l.coef))
                .unwrap_or_default();
            let w = rep
                .deviations
                .iter()
                .map(|&d| energy_dev(d).abs())
                .fold(0.0f64, f64::max);
            let mut abs: Vec<f64> = rep
                .deviations
                .iter()
                .map(|&d| energy_dev(d).abs())
                .collect();
            abs.sort_by(f64::total_cmp);
            (
                rep.candidate.name().to_string(),
                w,
                abs[abs.len() / 2],
                coef,
            )
        })
        .collect();
    ctx.write_table(
        "candidates",
        &Table::new()
            .with(
                "law",
                Column::Str(cand_rows.iter().map(|c| c.0.clone()).collect()),
            )
            .with(
                "worst",
                Column::F64(cand_rows.iter().map(|c| c.1).collect()),
            )
            .with(
                "median",
                Column::F64(cand_rows.iter().map(|c| c.2).collect()),
            )
            .with(
                "coefficients",
                Column::Str(cand_rows.iter().map(|c| c.3.clone()).collect()),
            ),
    )
}

/// The stage's summary: the fit, the verification, the laws, the validated
/// range and the paper's values.
fn summary(
    p: &AlphaFitParams,
    runs: &[InputRef],
    fit: &Fit,
    v: &Verification,
    in_subset: &[bool],
) -> Map<String, Json> {
    let (fit_log, law, nc) = (&fit.fit_log, &fit.law, &fit.nc);
    let mut exact_map = Map::new();
    for (r, a) in runs.iter().zip(&fit.alpha_exact) {
        if let Some(k) = r.input_keys.get("packing").and_then(|v| v.first()) {
            exact_map.insert(k.clone(), json!(a));
        }
    }
    let mut m = Map::new();
    m.insert("a".into(), json!(fit_log.a));
    m.insert("b".into(), json!(fit_log.b));
    m.insert("r".into(), json!(fit_log.r));
    m.insert("se_a".into(), json!(fit_log.se_a));
    m.insert("se_b".into(), json!(fit_log.se_b));
    if let Some(nl) = &fit.fit_nl {
        m.insert("a_nonlinear".into(), json!(nl.a));
        m.insert("b_nonlinear".into(), json!(nl.b));
        m.insert("r_nonlinear".into(), json!(nl.r));
    }
    m.insert("energy_fem".into(), json!(fit.le));
    m.insert("alpha_c".into(), json!(law.c));
    m.insert(
        "nc_at_alpha_1".into(),
        law.nc_at_alpha_1().map(Json::from).unwrap_or(Json::Null),
    );
    m.insert("alpha_at_nc_5".into(), json!(law.alpha(5.0)));
    m.insert("packings".into(), json!(runs.len()));
    m.insert(
        "nc_min".into(),
        json!(nc.iter().cloned().fold(f64::INFINITY, f64::min)),
    );
    m.insert(
        "nc_max".into(),
        json!(nc.iter().cloned().fold(f64::NEG_INFINITY, f64::max)),
    );
    if p.verify {
        m.insert(
            "worst_calibrated_deviation".into(),
            json!(worst(&v.ratio_paper, &|_| true)),
        );
        m.insert(
            "worst_calibrated_deviation_subset".into(),
            json!(worst(&v.ratio_paper, &|i| in_subset[i])),
        );
        m.insert(
            "worst_calibrated_deviation_best_law".into(),
            json!(worst(&v.ratio_best, &|_| true)),
        );
        m.insert("verification_runs".into(), json!(v.dynamic_ran));
    }
    m.insert(
        "subset_packings".into(),
        json!(in_subset.iter().filter(|&&b| b).count()),
    );
    m.insert("best_predictor".into(), json!(fit.best.candidate.name()));
    m.insert(
        "worst_deviation_best".into(),
        json!(fit
            .loo_best()
            .iter()
            .map(|d| d.abs())
            .fold(0.0f64, f64::max)),
    );
    m.insert("paper_law".into(), law_json(&fit.paper_law));
    m.insert("best_law".into(), law_json(&fit.best_law));
    m.insert(
        "validated_range".into(),
        json!({
            "coordination_number": min_max(nc),
            "polydispersity": min_max(&fit.rows.iter().map(|d| d.polydispersity).collect::<Vec<_>>()),
        }),
    );
    m.insert("exact_alpha".into(), Json::Object(exact_map));
    m.insert(
        "elastic_params".into(),
        Json::Object(runs[0].params.clone()),
    );
    m.insert(
        "paper".into(),
        json!({"a": PAPER_A, "b": PAPER_B, "r": PAPER_R, "alpha_c": PAPER_ALPHA_C, "alpha_at_nc_5": PAPER_ALPHA_C * 5f64.powf(-PAPER_B), "energy_fem": PAPER_FEM}),
    );
    m
}
