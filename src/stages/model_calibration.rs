//! `model_calibration` stage: the bond model's micro-parameters from a lab
//! sheet (docs/method.md, section 4.5). Each evaluation runs one cached
//! dynamic instance per packing of the ensemble (a static `elastic_run` in
//! the elastic phases, a DEM test in the others); the numerics
//! (statistics, in-plane targets, root refinement) are in
//! [`crate::calibration`].
//!
//! Phases, each skipped when its targets are absent:
//! 1. ν of the stiffness formula for the Poisson's ratio (static solves
//!    under a rigid platen on `elastic_packings` specimens; the model's ν
//!    depends on ks/kn only, not on α);
//! 2. α for the modulus (linear in α: a ratio step, then a check);
//! 3. the bond strengths: c/σ_b for UCS/σ_t (Illinois on a bracket whose
//!    ends are evaluated first: a ratio outside them is a conflict), then
//!    the scale of (σ_b, c) for σ_t, to a fixed point;
//! 4. with a `fracture_curve`: G_f of the softening bond law by a dynamic
//!    `gf_calibration` of a direct tension test with those strengths, then
//!    the strengths again with that softening bond, in rounds until the
//!    strengths need no change or G_f moves by less than half its σ.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{Column, Table};
use crate::calibration::lab::{parameter_std, Plane, Stat};
use crate::calibration::root::{self, Bracket, Method, Tolerance};
use crate::pipeline::stage::{typed_params, InputRef, Stage, StageContext, StageError};

use super::choices::{PlaneKind, SectionKind, TensileTest};
use super::summaries::{GfSummary, PackingSummary};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct ModelCalibrationParams {
    /// Pa
    pub target_youngs_modulus: Option<f64>,
    pub target_poisson_ratio: Option<f64>,
    /// Pa
    pub target_ucs: Option<f64>,
    /// Pa
    pub target_tensile_strength: Option<f64>,
    pub tensile_test: TensileTest,
    pub plane: PlaneKind,
    pub youngs_modulus_tolerance: f64,
    pub poisson_ratio_tolerance: f64,
    pub ucs_tolerance: f64,
    pub tensile_strength_tolerance: f64,
    pub packings: usize,
    /// Ensemble of the elastic phases (static solves); `None`: `packings`.
    pub elastic_packings: Option<usize>,
    /// Pa
    pub E: Option<f64>,
    pub alpha_start: f64,
    pub nu_start: f64,
    pub nu_min: f64,
    pub nu_max: f64,
    /// Pa
    pub tensile_strength_start: Option<f64>,
    pub cohesion_ratio_start: f64,
    pub cohesion_ratio_min: f64,
    pub cohesion_ratio_max: f64,
    pub ratio_samples: usize,
    pub max_evaluations: usize,
    /// kg/m³
    pub density: f64,
    /// degrees
    pub friction_angle: f64,
    pub section: SectionKind,
    /// m
    pub slab_thickness: f64,
    /// m/s
    pub platen_velocity: f64,
    /// degrees
    pub loading_arc: f64,
    pub fracture_curve: Option<String>,
    /// Column numbering the lab's replicate specimens in `fracture_curve`.
    pub fracture_specimen_column: Option<String>,
    pub fracture_final_strain: Option<f64>,
    /// J/m²
    pub gf_low: f64,
    /// J/m²
    pub gf_high: f64,
    pub gf_samples: usize,
    /// m
    pub fracture_notch_depth: f64,
    /// m/s
    pub fracture_platen_velocity: f64,
    pub fracture_packings: usize,
    pub fracture_rounds: usize,
    pub restarts: bool,
}

/// The targets in the model's (in-plane) terms, with their tolerances.
#[derive(Debug, Clone, Copy, Default)]
struct Targets {
    youngs_modulus: Option<(f64, f64)>,
    poisson_ratio: Option<(f64, f64)>,
    ucs: Option<(f64, f64)>,
    tensile_strength: Option<(f64, f64)>,
}

impl ModelCalibrationParams {
    fn targets(&self) -> Targets {
        let plane: Plane = self.plane.into();
        // The in-plane modulus needs ν; without a ν target plane strain
        // uses the stiffness formula's start ν.
        let nu3 = self.target_poisson_ratio.unwrap_or(self.nu_start);
        Targets {
            youngs_modulus: self
                .target_youngs_modulus
                .map(|e| (plane.modulus(e, nu3), self.youngs_modulus_tolerance)),
            poisson_ratio: self
                .target_poisson_ratio
                .map(|nu| (plane.poisson(nu), self.poisson_ratio_tolerance)),
            ucs: self.target_ucs.map(|u| (u, self.ucs_tolerance)),
            tensile_strength: self
                .target_tensile_strength
                .map(|t| (t, self.tensile_strength_tolerance)),
        }
    }

    fn formula_e(&self) -> f64 {
        self.E.or(self.target_youngs_modulus).unwrap_or(30e9)
    }
}

/// The micro-parameters being calibrated.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Micro {
    alpha: f64,
    nu: f64,
    tensile_strength: f64,
    cohesion: f64,
    /// J/m²: the softening bond's G_f; `None`: the brittle bond.
    fracture_energy: Option<f64>,
}

/// What one evaluation measured (ensemble statistics; `None`: not run).
#[derive(Debug, Clone, Copy, Default)]
struct Measured {
    youngs_modulus: Option<Stat>,
    poisson_ratio: Option<Stat>,
    ucs: Option<Stat>,
    tensile_strength: Option<Stat>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    PoissonRatio,
    YoungsModulus,
    Strengths,
    FractureEnergy,
}

impl Phase {
    /// The elastic phases, whose evaluations are static solves.
    fn is_elastic(self) -> bool {
        matches!(self, Phase::PoissonRatio | Phase::YoungsModulus)
    }

    fn name(self) -> &'static str {
        match self {
            Phase::PoissonRatio => "poisson_ratio",
            Phase::YoungsModulus => "youngs_modulus",
            Phase::Strengths => "strengths",
            Phase::FractureEnergy => "fracture_energy",
        }
    }
}

/// One row of the history.
#[derive(Debug, Clone, Copy)]
struct Evaluation {
    phase: Phase,
    micro: Micro,
    measured: Measured,
    runs: usize,
    ran: usize,
    /// DEM steps its runs (and new checkpoints) took, and the steps its
    /// runs would take from step 0.
    steps: u64,
    full: u64,
}

/// The runs of one evaluation: how many, how many ran (not cached), the
/// steps they and their new checkpoints took past the checkpoints they
/// started from, and the steps they would take from step 0.
#[derive(Debug, Clone, Copy, Default)]
struct RunCount {
    runs: usize,
    ran: usize,
    steps: u64,
    full: u64,
}

/// A strength run's checkpoint: the test, packing and parameters but the
/// strengths and G_f (`family`), the strengths (Pa), the step it holds.
#[derive(Debug, Clone)]
struct Taken {
    family: String,
    tensile_strength: f64,
    cohesion: f64,
    step: u64,
    input: InputRef,
}

/// The calibration's state: the ensemble, the evaluations so far.
struct Calibrator<'a> {
    ctx: &'a StageContext<'a>,
    p: &'a ModelCalibrationParams,
    targets: Targets,
    compression: Vec<InputRef>,
    /// The elastic phases' ensemble: the first `elastic_packings` of the
    /// `compression` input.
    elastic: Vec<InputRef>,
    brazilian: Vec<InputRef>,
    /// The G_f tension specimen (empty without a fracture curve).
    fracture: Vec<InputRef>,
    history: Vec<Evaluation>,
    /// The last round's G_f calibration and the rounds run.
    gf: Option<GfOutcome>,
    gf_rounds: usize,
    /// The final verification is not capped.
    capped: bool,
    /// The phases that reached `max_evaluations` (each once, in order).
    caps_hit: Vec<Phase>,
    /// The sampled UCS/σ_t range, its noise, whether the range exceeds
    /// the noise, and how many brackets held the target.
    reachable_ratio: Option<[f64; 2]>,
    ratio_noise: Option<f64>,
    ratio_identifiable: Option<bool>,
    ratio_brackets: usize,
    /// The strength runs' checkpoints so far, in the order taken.
    checkpoints: std::cell::RefCell<Vec<Taken>>,
}

/// The sampled UCS/σ_t must change by this many of its standard errors
/// over [cohesion_ratio_min, cohesion_ratio_max] for c/σ_b to be identified.
const IDENTIFIABILITY_FACTOR: f64 = 3.0;

/// The error that ends a phase at its evaluation cap (not a failure: the
/// best evaluation so far is kept and `converged` says false).
enum Stop {
    Cap,
    Failed(StageError),
}

impl From<StageError> for Stop {
    fn from(e: StageError) -> Self {
        Stop::Failed(e)
    }
}

impl<'a> Calibrator<'a> {
    /// The parameters every test run shares.
    fn test_params(&self, m: &Micro) -> Map<String, Json> {
        let p = self.p;
        let mut t = Map::new();
        t.insert("density".into(), json!(p.density));
        t.insert("E".into(), json!(p.formula_e()));
        t.insert("nu".into(), json!(m.nu));
        t.insert("alpha".into(), json!(m.alpha));
        t.insert("stiffness".into(), json!("eq6"));
        t.insert("section".into(), json!(p.section.name()));
        t.insert("slab_thickness".into(), json!(p.slab_thickness));
        t.insert("tensile_strength".into(), json!(m.tensile_strength));
        t.insert("cohesion".into(), json!(m.cohesion));
        t.insert("friction_angle".into(), json!(p.friction_angle));
        t.insert("platen_velocity".into(), json!(p.platen_velocity));
        if let Some(g) = m.fracture_energy {
            t.insert("bond_law".into(), json!("softening"));
            t.insert("fracture_energy".into(), json!(g));
        }
        t
    }

    /// One dynamic run of `stage` on `packing`.
    fn run(
        &self,
        stage: &str,
        params: Map<String, Json>,
        packing: &InputRef,
    ) -> Result<(InputRef, bool), StageError> {
        let mut inputs = BTreeMap::new();
        inputs.insert("packing".to_string(), vec![packing.clone()]);
        self.ctx.run_dynamic(stage, params, inputs)
    }

    /// One run of `stage` on `packing`, counted in `count`. With
    /// `restarts`, a compression, tension or Brazilian run resumes from a checkpoint of
    /// the same test at its own strengths (taken once, then reused by any
    /// evaluation at them), and that checkpoint itself starts from the
    /// latest checkpoint already taken with weaker bonds (σ_t and c both at
    /// most these) and otherwise the same parameters: no bond reached the
    /// weaker envelope before it, so every run equals the one from step 0,
    /// and the calibration runs the steps before the first onset of its
    /// weakest evaluation once.
    fn run_test(
        &self,
        stage: &str,
        params: &Map<String, Json>,
        packing: &InputRef,
        count: &mut RunCount,
    ) -> Result<(InputRef, bool), StageError> {
        count.runs += 1;
        let resumable = matches!(
            stage,
            "compression_test" | "tension_test" | "brazilian_test"
        );
        if !(self.p.restarts && resumable) {
            let (r, ran) = self.run(stage, params.clone(), packing)?;
            count.ran += usize::from(ran);
            count.steps += r.summary_count("steps");
            count.full += r.summary_count("steps");
            return Ok((r, ran));
        }
        let ck = self.checkpoint(stage, params, packing, count)?;
        let mut inputs = BTreeMap::new();
        inputs.insert("packing".to_string(), vec![packing.clone()]);
        inputs.insert("checkpoint".to_string(), vec![ck]);
        let (r, ran) = self.ctx.run_dynamic(stage, params.clone(), inputs)?;
        count.ran += usize::from(ran);
        let total = r.summary_count("steps");
        count.steps += total - r.summary_count("resumed_from_step").min(total);
        count.full += total;
        Ok((r, ran))
    }

    /// The checkpoint of `stage` on `packing` at the strengths of `params`,
    /// taken from the strongest weaker one when there is one; its own steps
    /// are counted the first time.
    fn checkpoint(
        &self,
        stage: &str,
        params: &Map<String, Json>,
        packing: &InputRef,
        count: &mut RunCount,
    ) -> Result<InputRef, StageError> {
        let strength = |k: &str| params.get(k).and_then(Json::as_f64).unwrap_or(f64::NAN);
        let (st, c) = (strength("tensile_strength"), strength("cohesion"));
        let mut rest = params.clone();
        for k in [
            "tensile_strength",
            "cohesion",
            "fracture_energy",
            "checkpoint",
        ] {
            rest.remove(k);
        }
        let family = format!("{stage} {} {}", packing.key, Json::Object(rest));
        let taken = self.checkpoints.borrow();
        let same = taken.iter().filter(|t| t.family == family);
        if let Some(t) = same
            .clone()
            .find(|t| t.tensile_strength == st && t.cohesion == c)
        {
            return Ok(t.input.clone());
        }
        let base = same
            .filter(|t| t.tensile_strength <= st && t.cohesion <= c)
            .max_by_key(|t| t.step)
            .map(|t| t.input.clone());
        drop(taken);
        let mut ck = params.clone();
        if ck.contains_key("fracture_energy") {
            ck.insert("fracture_energy".into(), json!(1.0));
        }
        ck.insert("checkpoint".into(), json!(true));
        let mut inputs = BTreeMap::new();
        inputs.insert("packing".to_string(), vec![packing.clone()]);
        if let Some(b) = base {
            inputs.insert("checkpoint".to_string(), vec![b]);
        }
        let (ck, _) = self.ctx.run_dynamic(stage, ck, inputs)?;
        let total = ck.summary_count("steps");
        count.steps += total - ck.summary_count("resumed_from_step").min(total);
        self.checkpoints.borrow_mut().push(Taken {
            family,
            tensile_strength: st,
            cohesion: c,
            step: ck.summary_count("checkpoint_step"),
            input: ck.clone(),
        });
        Ok(ck)
    }

    /// Ensemble statistics of `key` over runs of `stage` on `packings`.
    fn ensemble(
        &self,
        stage: &str,
        params: &Map<String, Json>,
        packings: &[InputRef],
        key: &str,
        count: &mut RunCount,
    ) -> Result<Stat, StageError> {
        let [s] = self.ensembles(stage, params, packings, [key], count)?;
        Ok(s)
    }

    /// Ensemble statistics of each of `keys` over the same runs of `stage`
    /// on `packings` (each run counted once).
    fn ensembles<const K: usize>(
        &self,
        stage: &str,
        params: &Map<String, Json>,
        packings: &[InputRef],
        keys: [&str; K],
        count: &mut RunCount,
    ) -> Result<[Stat; K], StageError> {
        let mut v: [Vec<f64>; K] = std::array::from_fn(|_| Vec::with_capacity(packings.len()));
        for pk in packings {
            let (r, _) = self.run_test(stage, params, pk, count)?;
            for (key, values) in keys.iter().zip(v.iter_mut()) {
                values.push(r.summary_f64(key).ok_or_else(|| {
                    StageError::failed(format!("dynamic {stage} on {} wrote no `{key}`", pk.id))
                })?);
            }
        }
        Ok(std::array::from_fn(|k| Stat::of(&v[k])))
    }

    /// Evaluate `m` in `phase`: elastic runs, or strength runs.
    fn evaluate(&mut self, phase: Phase, m: Micro) -> Result<Measured, Stop> {
        let phase_evals = self.history.iter().filter(|e| e.phase == phase).count();
        if self.capped && phase_evals >= self.p.max_evaluations {
            if !self.caps_hit.contains(&phase) {
                self.caps_hit.push(phase);
            }
            return Err(Stop::Cap);
        }
        let mut count = RunCount::default();
        let mut out = Measured::default();
        let base = self.test_params(&m);
        if phase == Phase::Strengths {
            // Only the tests a target needs run.
            if self.targets.ucs.is_some() {
                out.ucs = Some(self.ensemble(
                    "compression_test",
                    &base,
                    &self.compression,
                    "peak_stress",
                    &mut count,
                )?);
            }
            if self.targets.tensile_strength.is_some() {
                out.tensile_strength = Some(match self.p.tensile_test {
                    TensileTest::Brazilian => {
                        let mut b = base.clone();
                        b.insert("loading_arc".into(), json!(self.p.loading_arc));
                        self.ensemble(
                            "brazilian_test",
                            &b,
                            &self.brazilian,
                            "tensile_strength_measured",
                            &mut count,
                        )?
                    }
                    TensileTest::Direct => self.ensemble(
                        "tension_test",
                        &base,
                        &self.compression,
                        "peak_stress",
                        &mut count,
                    )?,
                });
            }
        } else {
            // The elastic constants of the compression specimen under a
            // rigid frictionless platen (roller bottom), from the static
            // solve of its bond network: the strengths do not enter, and
            // the quasi-static test's loading modulus and ν are the same
            // linear response (docs/method.md, section 4.5).
            let mut e = Map::new();
            for k in ["E", "nu", "alpha", "stiffness", "section", "slab_thickness"] {
                e.insert(k.into(), base[k].clone());
            }
            e.insert("load".into(), json!("platen"));
            e.insert("bottom".into(), json!("roller"));
            let [e_stat, nu_stat] = self.ensembles(
                "elastic_run",
                &e,
                &self.elastic,
                ["effective_modulus", "poisson_ratio"],
                &mut count,
            )?;
            out.youngs_modulus = Some(e_stat);
            out.poisson_ratio = Some(nu_stat);
        }
        self.history.push(Evaluation {
            phase,
            micro: m,
            measured: out,
            runs: count.runs,
            ran: count.ran,
            steps: count.steps,
            full: count.full,
        });
        let done = self.history.len() as u64;
        self.ctx.progress(
            done,
            done + 1,
            &format!("{} evaluation {}", phase.name(), phase_evals + 1),
        );
        Ok(out)
    }
}

/// How a phase ended.
#[derive(Debug, Clone, Default)]
struct PhaseOutcome {
    /// The targets cannot be met together: why, closest values, remedy.
    conflict: Option<String>,
    /// Standard deviations of the calibrated parameters, by name.
    stds: Vec<(&'static str, f64)>,
}

/// Phase 1: the stiffness formula's ν for the in-plane Poisson's ratio.
fn calibrate_poisson(c: &mut Calibrator, m: &mut Micro) -> Result<PhaseOutcome, StageError> {
    let Some((target, tol)) = c.targets.poisson_ratio else {
        return Ok(PhaseOutcome::default());
    };
    let at = |c: &mut Calibrator, nu: f64| -> Result<Stat, Stop> {
        let ev = Micro { nu, ..*m };
        Ok(c.evaluate(Phase::PoissonRatio, ev)?.poisson_ratio.unwrap())
    };
    let ends =
        (|| -> Result<(Stat, Stat), Stop> { Ok((at(c, c.p.nu_min)?, at(c, c.p.nu_max)?)) })();
    let (lo, hi) = match ends {
        Ok(e) => e,
        Err(Stop::Failed(e)) => return Err(e),
        Err(Stop::Cap) => return Err(StageError::bad("`max_evaluations` must be at least 2")),
    };
    let (pmin, pmax) = (lo.mean.min(hi.mean), lo.mean.max(hi.mean));
    if !(pmin..=pmax).contains(&target) {
        let (nu, reach) = if (target - lo.mean).abs() < (target - hi.mean).abs() {
            (c.p.nu_min, lo.mean)
        } else {
            (c.p.nu_max, hi.mean)
        };
        m.nu = nu;
        return Ok(PhaseOutcome {
            conflict: Some(format!(
                "Poisson's ratio {target:.4} (in-plane) is outside the [{pmin:.4}, {pmax:.4}] this bond model reaches with the stiffness formula's ν in [{}, {}] (ks/kn = 1/(2(1+ν))); closest reachable: {reach:.4} at ν = {nu}; a larger in-plane ν needs ks/kn below 1/3 (an explicit stiffness) or a model with rotational resistance, a smaller one ks/kn above 5",
                c.p.nu_min, c.p.nu_max
            )),
            stds: vec![],
        });
    }
    let bracket = Bracket {
        lo: c.p.nu_min,
        f_lo: lo.mean - target,
        hi: c.p.nu_max,
        f_hi: hi.mean - target,
    };
    let tolerance = Tolerance {
        rel_width: 1e-3,
        abs_f: tol * target.abs(),
    };
    let mut f = |nu: f64| at(c, nu).map(|s| s.mean - target);
    let b = match root::refine(Method::Illinois, bracket, tolerance, &mut f) {
        Ok(b) => b,
        Err(Stop::Failed(e)) => return Err(e),
        Err(Stop::Cap) => best_bracket(
            c,
            Phase::PoissonRatio,
            |e| e.micro.nu,
            target,
            |ms| ms.poisson_ratio,
        ),
    };
    m.nu = if b.f_lo.abs() <= b.f_hi.abs() {
        b.lo
    } else {
        b.hi
    };
    let slope = (b.f_hi - b.f_lo) / (b.hi - b.lo);
    let sem = last_stat(c, Phase::PoissonRatio, |ms| ms.poisson_ratio).map_or(0.0, |s| s.sem());
    Ok(PhaseOutcome {
        conflict: None,
        stds: vec![("nu_std", parameter_std(sem, slope))],
    })
}

/// The bracket around the evaluation of `phase` closest to `target`, from
/// the history (used when the cap ends a refinement).
fn best_bracket(
    c: &Calibrator,
    phase: Phase,
    x: impl Fn(&Evaluation) -> f64,
    target: f64,
    stat: impl Fn(&Measured) -> Option<Stat>,
) -> Bracket {
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for e in c.history.iter().filter(|e| e.phase == phase) {
        if let Some(s) = stat(&e.measured) {
            let f = s.mean - target;
            if f.abs() < best.0.abs() {
                best = (f, x(e), f);
            }
        }
    }
    Bracket {
        lo: best.1,
        f_lo: best.2,
        hi: best.1,
        f_hi: best.2,
    }
}

/// The statistic of the last evaluation of `phase` that measured it.
fn last_stat(
    c: &Calibrator,
    phase: Phase,
    stat: impl Fn(&Measured) -> Option<Stat>,
) -> Option<Stat> {
    c.history
        .iter()
        .rev()
        .filter(|e| e.phase == phase)
        .find_map(|e| stat(&e.measured))
}

/// Phase 2: α for the in-plane modulus (the modulus is linear in α).
fn calibrate_modulus(c: &mut Calibrator, m: &mut Micro) -> Result<PhaseOutcome, StageError> {
    let Some((target, tol)) = c.targets.youngs_modulus else {
        return Ok(PhaseOutcome::default());
    };
    // The Poisson phase's evaluation at this ν measured the modulus.
    let mut e = c
        .lookup(Phase::YoungsModulus, *m)
        .and_then(|ms| ms.youngs_modulus);
    loop {
        let s = match e {
            Some(s) => s,
            None => match c.evaluate(Phase::YoungsModulus, *m) {
                Ok(ms) => ms.youngs_modulus.unwrap(),
                Err(Stop::Cap) => break,
                Err(Stop::Failed(err)) => return Err(err),
            },
        };
        let err = s.error(target);
        if err.abs() <= tol {
            return Ok(PhaseOutcome {
                conflict: None,
                // E = α E₁: σ_α/α = sem(E)/E.
                stds: vec![("alpha_std", m.alpha * s.sem() / s.mean)],
            });
        }
        m.alpha *= target / s.mean;
        e = None;
    }
    Ok(PhaseOutcome::default())
}

/// Which statistic of an evaluation a step reads.
type Pick = fn(&Measured) -> Option<Stat>;

/// Phase 3: the bond strengths for UCS and σ_t.
fn calibrate_strengths(c: &mut Calibrator, m: &mut Micro) -> Result<PhaseOutcome, StageError> {
    let (ucs, ts) = (c.targets.ucs, c.targets.tensile_strength);
    if ucs.is_none() && ts.is_none() {
        return Ok(PhaseOutcome::default());
    }
    let mut outcome = PhaseOutcome::default();
    let mut ratio_passes = 0;
    if let (Some((u, _)), Some((t, ttol))) = (ucs, ts) {
        ratio_passes += 1;
        match strength_ratio(c, m, u / t, ttol)? {
            Ok(std) => outcome.stds.push(("cohesion_ratio_std", std)),
            Err(conflict) => outcome.conflict = Some(conflict),
        }
    }
    // The scale: σ_t (or UCS alone) ∝ λ, to a fixed point.
    let (target, tol, pick): (f64, f64, Pick) = match (ts, ucs) {
        (Some((t, tol)), _) => (t, tol, |ms| ms.tensile_strength),
        (None, Some((u, tol))) => (u, tol, |ms| ms.ucs),
        (None, None) => unreachable!(),
    };
    loop {
        let ms = match c.lookup(Phase::Strengths, *m) {
            Some(ms) => ms,
            None => match c.evaluate(Phase::Strengths, *m) {
                Ok(ms) => ms,
                Err(Stop::Cap) => break,
                Err(Stop::Failed(e)) => return Err(e),
            },
        };
        let st = pick(&ms).expect("a strength evaluation measures both");
        let err = st.error(target);
        let ratio_ok = match (ucs, ts, &outcome.conflict) {
            _ if ratio_passes >= 2 || c.ratio_identifiable == Some(false) => true,
            (Some((u, utol)), Some(_), None) => ms.ucs.is_some_and(|us| us.error(u).abs() <= utol),
            _ => true,
        };
        if err.abs() <= tol && ratio_ok {
            let rel = st.sem() / st.mean;
            outcome
                .stds
                .push(("tensile_strength_std", m.tensile_strength * rel));
            break;
        }
        if err.abs() <= tol {
            // The scale is right and the ratio is not (the homogeneity is
            // not exact): the ratio again, at this scale.
            if let (Some((u, _)), Some((t, ttol))) = (ucs, ts) {
                ratio_passes += 1;
                if let Err(conflict) = strength_ratio(c, m, u / t, ttol)? {
                    outcome.conflict = Some(conflict);
                }
            }
            continue;
        }
        let lambda = target / st.mean;
        m.tensile_strength *= lambda;
        m.cohesion *= lambda;
    }
    Ok(outcome)
}

/// One strength sample: c/σ_b, and UCS/σ_t with the two statistics.
type RatioSample = (f64, (f64, Stat, Stat));

/// UCS/σ_t at c/σ_b = `rho`, at the scale σ_b of `m`.
fn ratio_at(c: &mut Calibrator, m: &Micro, rho: f64) -> Result<(f64, Stat, Stat), Stop> {
    let ms = c.evaluate(
        Phase::Strengths,
        Micro {
            cohesion: rho * m.tensile_strength,
            ..*m
        },
    )?;
    let (u, t) = (ms.ucs.unwrap(), ms.tensile_strength.unwrap());
    Ok((u.mean / t.mean, u, t))
}

/// UCS/σ_t at `ratio_samples` geometric points of [cohesion_ratio_min,
/// cohesion_ratio_max]. It need not be monotone in c/σ_b (measured: it
/// dips, then rises and flattens), so the samples give the reachable range
/// and every bracket of the target.
fn sample_ratios(c: &mut Calibrator, m: &Micro) -> Result<Vec<RatioSample>, StageError> {
    let (rlo, rhi) = (c.p.cohesion_ratio_min, c.p.cohesion_ratio_max);
    let rhos = crate::stages::gf_calibration::sample_points(rlo, rhi, c.p.ratio_samples);
    let mut samples = Vec::with_capacity(rhos.len());
    for &rho in &rhos {
        match ratio_at(c, m, rho) {
            Ok(q) => samples.push((rho, q)),
            Err(Stop::Failed(e)) => return Err(e),
            Err(Stop::Cap) => {
                return Err(StageError::bad(
                    "`max_evaluations` must exceed `ratio_samples` (the strengths' samples)",
                ))
            }
        }
    }
    Ok(samples)
}

/// The root find of c/σ_b for UCS/σ_t = `target` at the current scale:
/// `Ok(Ok(std))` found (σ of c/σ_b), `Ok(Err(why))` a conflict.
fn strength_ratio(
    c: &mut Calibrator,
    m: &mut Micro,
    target: f64,
    tol: f64,
) -> Result<Result<f64, String>, StageError> {
    let sb = m.tensile_strength;
    let (rlo, rhi) = (c.p.cohesion_ratio_min, c.p.cohesion_ratio_max);
    let samples = sample_ratios(c, m)?;
    let (qmin, qmax) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, s| {
            (a.0.min(s.1 .0), a.1.max(s.1 .0))
        });
    c.reachable_ratio = Some([qmin, qmax]);
    // The ratio's realisation noise: the mean standard error of the
    // samples' UCS/σ_t (UCS and σ_t independent).
    let noise = samples
        .iter()
        .map(|(_, (q, u, t))| q * ((u.sem() / u.mean).powi(2) + (t.sem() / t.mean).powi(2)).sqrt())
        .sum::<f64>()
        / samples.len() as f64;
    c.ratio_noise = Some(noise);
    let closest = |target: f64| {
        *samples
            .iter()
            .min_by(|a, b| (a.1 .0 - target).abs().total_cmp(&(b.1 .0 - target).abs()))
            .expect("at least two samples")
    };
    let (lo_ok, hi_ok) = (qmin - 2.0 * noise, qmax + 2.0 * noise);
    if (lo_ok..=hi_ok).contains(&target)
        && (!(qmin..=qmax).contains(&target) || qmax - qmin <= IDENTIFIABILITY_FACTOR * noise)
    {
        // Within the noise of the reachable range, or the range itself
        // within the noise: c/σ_b is not identified by UCS/σ_t; the
        // closest sample is kept and said so.
        c.ratio_identifiable = Some(qmax - qmin > IDENTIFIABILITY_FACTOR * noise);
        m.cohesion = closest(target).0 * sb;
        return Ok(Ok(f64::INFINITY));
    }
    c.ratio_identifiable = Some(true);
    if !(qmin..=qmax).contains(&target) {
        let (rho, (q, u, t)) = closest(target);
        m.cohesion = rho * sb;
        return Ok(Err(format!(
            "UCS/σ_t = {target:.2} is outside the [{qmin:.2}, {qmax:.2}] this bond model reaches with c/σ_b in [{rlo}, {rhi}] at friction angle {}° (sampled at {} points): the targets UCS and tensile strength conflict; closest reachable ratio {q:.2} at c/σ_b = {rho:.3} (there UCS {:.4e} Pa, σ_t {:.4e} Pa before scaling to the tensile target); a force-only bond model's UCS/σ_t is bounded: a higher friction angle, a bond model with rotational resistance (parallel bonds) or clumped/irregular grains would raise it",
            c.p.friction_angle,
            samples.len(),
            u.mean,
            t.mean
        )));
    }
    // The first bracket (smallest c/σ_b); a second one is reported.
    let brackets: Vec<Bracket> = samples
        .windows(2)
        .filter(|w| (w[0].1 .0 - target) * (w[1].1 .0 - target) <= 0.0)
        .map(|w| Bracket {
            lo: w[0].0,
            f_lo: w[0].1 .0 - target,
            hi: w[1].0,
            f_hi: w[1].1 .0 - target,
        })
        .collect();
    c.ratio_brackets = brackets.len();
    refine_ratio(c, m, brackets[0], target, tol).map(Ok)
}

/// Illinois inside `bracket` to half the tolerance (the scale step that
/// follows adds its own error); sets c of `m` and returns σ of c/σ_b.
fn refine_ratio(
    c: &mut Calibrator,
    m: &mut Micro,
    bracket: Bracket,
    target: f64,
    tol: f64,
) -> Result<f64, StageError> {
    let sb = m.tensile_strength;
    // Half the tolerance: the scale step that follows adds its own error.
    let tolerance = Tolerance {
        rel_width: 1e-3,
        abs_f: 0.5 * tol * target,
    };
    let scale = *m;
    let mut f = |rho: f64| ratio_at(c, &scale, rho).map(|(q, _, _)| q - target);
    let b = match root::refine(Method::Illinois, bracket, tolerance, &mut f) {
        Ok(b) => b,
        Err(Stop::Failed(e)) => return Err(e),
        Err(Stop::Cap) => best_bracket(
            c,
            Phase::Strengths,
            |e| e.micro.cohesion / e.micro.tensile_strength,
            target,
            |ms| {
                Some(Stat {
                    mean: ms.ucs?.mean / ms.tensile_strength?.mean,
                    std: 0.0,
                    n: 1,
                })
            },
        ),
    };
    let rho = if b.f_lo.abs() <= b.f_hi.abs() {
        b.lo
    } else {
        b.hi
    };
    m.cohesion = rho * sb;
    let slope = (b.f_hi - b.f_lo) / (b.hi - b.lo);
    // The ratio's standard error from those of UCS and σ_t (independent).
    let sem = last_stat(c, Phase::Strengths, |ms| {
        let (u, t) = (ms.ucs?, ms.tensile_strength?);
        let q = u.mean / t.mean;
        Some(Stat {
            mean: q,
            std: q * ((u.std / u.mean).powi(2) + (t.std / t.mean).powi(2)).sqrt(),
            n: u.n,
        })
    })
    .map_or(0.0, |s| s.sem());
    Ok(parameter_std(sem, slope))
}

/// The G_f of one round: gf_calibration's estimate and where it is.
#[derive(Debug, Clone)]
struct GfOutcome {
    /// J/m²
    gf: f64,
    /// J/m²
    std: f64,
    trend_over_noise: Option<f64>,
    /// J/m³ per J/m²: dA_f/dG_f at the root.
    slope: Option<f64>,
    /// Key of the dynamic gf_calibration instance.
    key: String,
}

/// Phase 4: rounds of G_f (with the current strengths) and then the
/// strengths with the softening bond at that G_f. A round ends the loop
/// when the strengths needed no change (G_f was calibrated with exactly
/// them) or when G_f moved by less than half its σ (the strengths were
/// calibrated with a G_f within the noise of the final one); else at
/// `fracture_rounds`. Returns the last strengths outcome.
fn calibrate_with_fracture_energy(
    c: &mut Calibrator,
    m: &mut Micro,
    mut strengths: PhaseOutcome,
) -> Result<PhaseOutcome, StageError> {
    let strengths_targeted = c.targets.ucs.is_some() || c.targets.tensile_strength.is_some();
    for _ in 0..c.p.fracture_rounds {
        c.gf_rounds += 1;
        let g = calibrate_fracture_energy(c, m)?;
        let previous = m.fracture_energy.replace(g.gf);
        let settled = previous.is_some_and(|p| (g.gf - p).abs() <= 0.5 * g.std);
        c.gf = Some(g);
        if !strengths_targeted || settled {
            break;
        }
        let before = *m;
        strengths = calibrate_strengths(c, m)?;
        let unchanged =
            (m.tensile_strength, m.cohesion) == (before.tensile_strength, before.cohesion);
        if unchanged {
            break;
        }
    }
    Ok(strengths)
}

/// G_f of the softening bond for the lab's tension curve at the current
/// micro-parameters: a dynamic `tension_test` template on the `fracture`
/// packing (a few steps: gf_calibration reads its parameters and packing)
/// and a dynamic `gf_calibration` of it, which samples A_f over [gf_low,
/// gf_high] on its ensemble, refuses when the trend does not exceed the
/// noise, and finds the root.
fn calibrate_fracture_energy(c: &mut Calibrator, m: &Micro) -> Result<GfOutcome, StageError> {
    let p = c.p;
    let (Some(curve), Some(final_strain)) = (&p.fracture_curve, p.fracture_final_strain) else {
        unreachable!("validate requires fracture_final_strain with fracture_curve")
    };
    let mut t = c.test_params(&Micro {
        fracture_energy: Some(p.gf_low),
        ..*m
    });
    t.insert("notch_depth".into(), json!(p.fracture_notch_depth));
    t.insert("platen_velocity".into(), json!(p.fracture_platen_velocity));
    t.insert("max_strain".into(), json!(1.0e-7));
    let (template, template_ran) = c.run("tension_test", t, &c.fracture[0])?;
    let mut g = Map::new();
    g.insert("curve".into(), json!(curve));
    if let Some(column) = &p.fracture_specimen_column {
        g.insert("specimen_column".into(), json!(column));
    }
    g.insert("x_unit".into(), json!("1"));
    g.insert("y_unit".into(), json!("Pa"));
    g.insert("final_strain".into(), json!(final_strain));
    g.insert("gf_low".into(), json!(p.gf_low));
    g.insert("gf_high".into(), json!(p.gf_high));
    g.insert("samples".into(), json!(p.gf_samples));
    g.insert("packings".into(), json!(p.fracture_packings));
    g.insert("restarts".into(), json!(p.restarts));
    let mut inputs = BTreeMap::new();
    inputs.insert("template".to_string(), vec![template]);
    let what = |e: StageError| {
        let msg = format!("G_f against `fracture_curve` {curve} (a dynamic gf_calibration): {e}");
        match e {
            StageError::BadInput(_) => StageError::bad(msg),
            StageError::Failed(_) => StageError::failed(msg),
        }
    };
    let (r, gf_ran) = c
        .ctx
        .run_dynamic("gf_calibration", g, inputs)
        .map_err(what)?;
    let s: GfSummary = r.summary_as()?;
    let (gf, std) = (s.gf, s.gf_std);
    let runs = s.dem_runs as usize;
    c.history.push(Evaluation {
        phase: Phase::FractureEnergy,
        micro: Micro {
            fracture_energy: Some(gf),
            ..*m
        },
        measured: Measured::default(),
        runs: runs + 1,
        // A G_f calibration that ran ran its DEM runs: each round has other
        // strengths than the last, so its runs were never cached before.
        ran: if gf_ran { runs } else { 0 } + usize::from(template_ran),
        steps: r.summary_count("dem_steps"),
        full: r.summary_count("dem_steps") + r.summary_count("restart_steps_saved"),
    });
    Ok(GfOutcome {
        gf,
        std,
        trend_over_noise: s.trend_over_noise,
        slope: s.slope,
        key: r.key.clone(),
    })
}

pub struct ModelCalibrationStage;

impl Stage for ModelCalibrationStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p: ModelCalibrationParams = typed_params("model_calibration", params)?;
        let none = p.target_youngs_modulus.is_none()
            && p.target_poisson_ratio.is_none()
            && p.target_ucs.is_none()
            && p.target_tensile_strength.is_none();
        if none {
            return Err(StageError::bad(
                "model_calibration: no target: give at least one of target_youngs_modulus, target_poisson_ratio, target_ucs, target_tensile_strength",
            ));
        }
        if p.nu_min >= p.nu_max {
            return Err(StageError::bad(format!(
                "`nu_min` = {} must be below `nu_max` = {}",
                p.nu_min, p.nu_max
            )));
        }
        if p.fracture_curve.is_some() && p.fracture_final_strain.is_none() {
            return Err(StageError::bad(
                "parameter `fracture_final_strain` is required with `fracture_curve` (the strain to which A_1 and A_f are integrated, past the peak)",
            ));
        }
        if p.gf_low >= p.gf_high {
            return Err(StageError::bad(format!(
                "`gf_low` = {} must be below `gf_high` = {}",
                p.gf_low, p.gf_high
            )));
        }
        if p.cohesion_ratio_min >= p.cohesion_ratio_max {
            return Err(StageError::bad(format!(
                "`cohesion_ratio_min` = {} must be below `cohesion_ratio_max` = {}",
                p.cohesion_ratio_min, p.cohesion_ratio_max
            )));
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let start = Instant::now();
        let p: ModelCalibrationParams = ctx.typed()?;
        let mut c = Calibrator {
            ctx,
            p: &p,
            targets: p.targets(),
            compression: ensemble_inputs(ctx, "compression", p.packings, true, "`packings`")?,
            elastic: ensemble_inputs(
                ctx,
                "compression",
                p.elastic_packings.unwrap_or(p.packings),
                true,
                "`elastic_packings`",
            )?,
            brazilian: ensemble_inputs(
                ctx,
                "brazilian",
                p.packings,
                p.tensile_test == TensileTest::Brazilian && p.target_tensile_strength.is_some(),
                "`packings`",
            )?,
            fracture: ensemble_inputs(
                ctx,
                "fracture",
                1,
                p.fracture_curve.is_some(),
                "`fracture_curve` (the G_f tension specimen)",
            )?,
            history: Vec::new(),
            gf: None,
            gf_rounds: 0,
            capped: true,
            caps_hit: Vec::new(),
            reachable_ratio: None,
            ratio_noise: None,
            ratio_identifiable: None,
            ratio_brackets: 0,
            checkpoints: Default::default(),
        };
        let mut m = Micro {
            alpha: p.alpha_start,
            nu: p.nu_start,
            tensile_strength: p
                .tensile_strength_start
                .or(p.target_tensile_strength.map(|t| 3.0 * t))
                .or(p.target_ucs.map(|u| 0.3 * u))
                .unwrap_or(3e6),
            cohesion: 0.0,
            fracture_energy: None,
        };
        m.cohesion = p.cohesion_ratio_start * m.tensile_strength;
        let mut outcomes = vec![calibrate_poisson(&mut c, &mut m)?];
        outcomes.push(calibrate_modulus(&mut c, &mut m)?);
        outcomes.push(calibrate_strengths(&mut c, &mut m)?);
        if p.fracture_curve.is_some() {
            let strengths = outcomes.pop().expect("the strengths' outcome");
            outcomes.push(calibrate_with_fracture_energy(&mut c, &mut m, strengths)?);
        }
        let achieved = verify(&mut c, m)?;
        let summary = summarise(&c, &m, &achieved, &outcomes, start.elapsed().as_secs_f64());
        let converged = summary["converged"].as_bool().unwrap_or(false);
        write_material(ctx, &p, &m, converged)?;
        write_history(ctx, &c)?;
        Ok(summary)
    }
}

/// The first `n` instances of input `name`; refused when fewer and
/// `required`, or when a packing has the wrong shape.
fn ensemble_inputs(
    ctx: &StageContext,
    name: &str,
    n: usize,
    required: bool,
    asked_by: &str,
) -> Result<Vec<InputRef>, StageError> {
    let all = ctx.inputs_all(name);
    if !required {
        return Ok(all.iter().take(n).cloned().collect());
    }
    if all.len() < n {
        let sweep = if n > 1 {
            " (a sweep of the packing gives the ensemble)"
        } else {
            ""
        };
        return Err(StageError::bad(format!(
            "input `{name}` has {} packing(s), {asked_by} asks for {n}{sweep}",
            all.len()
        )));
    }
    let shape = if name == "brazilian" {
        "disc"
    } else {
        "rectangle"
    };
    for pk in all.iter().take(n) {
        let got = pk.summary_as::<PackingSummary>()?.shape.name();
        if got != shape {
            return Err(StageError::bad(format!(
                "input `{name}`: packing `{}` has shape {got}, a {shape} is expected",
                pk.id
            )));
        }
    }
    Ok(all.iter().take(n).cloned().collect())
}

/// The calibrated model measured on every target (an evaluation at
/// exactly these parameters is reused).
fn verify(c: &mut Calibrator, m: Micro) -> Result<Measured, StageError> {
    c.capped = false;
    let mut out = Measured::default();
    let t = c.targets;
    let at = |c: &mut Calibrator, phase| match c.lookup(phase, m) {
        Some(ms) => Ok(ms),
        None => match c.evaluate(phase, m) {
            Ok(ms) => Ok(ms),
            Err(Stop::Failed(e)) => Err(e),
            Err(Stop::Cap) => unreachable!("the verification is not capped"),
        },
    };
    if t.youngs_modulus.is_some() || t.poisson_ratio.is_some() {
        let e = at(c, Phase::YoungsModulus)?;
        out.youngs_modulus = e.youngs_modulus;
        out.poisson_ratio = e.poisson_ratio;
    }
    if t.ucs.is_some() || t.tensile_strength.is_some() {
        let s = at(c, Phase::Strengths)?;
        out.ucs = s.ucs;
        out.tensile_strength = s.tensile_strength;
    }
    Ok(out)
}

impl Calibrator<'_> {
    /// What an earlier evaluation at exactly `m` measured: an elastic one
    /// for the elastic phases (both measure E and ν), a strength one for
    /// the strengths.
    fn lookup(&self, phase: Phase, m: Micro) -> Option<Measured> {
        let strength = phase == Phase::Strengths;
        // An elastic evaluation depends on α and ν only.
        let same = |e: &Evaluation| {
            if strength {
                e.micro == m
            } else {
                (e.micro.alpha, e.micro.nu) == (m.alpha, m.nu)
            }
        };
        self.history
            .iter()
            .rev()
            .find(|e| {
                let elastic = e.phase.is_elastic();
                same(e)
                    && if strength {
                        e.phase == Phase::Strengths
                    } else {
                        elastic
                    }
            })
            .map(|e| e.measured)
    }
}

/// `unmet` (a calibration that did not converge): the targets outside
/// their tolerance, `misses`, and the phases that stopped at their cap.
fn insert_unmet(s: &mut Map<String, Json>, c: &Calibrator, mut misses: Vec<String>) {
    for phase in &c.caps_hit {
        misses.push(format!(
            "the {} phase stopped at max_evaluations = {} (raise it, or widen the tolerances)",
            phase.name(),
            c.p.max_evaluations
        ));
    }
    if !misses.is_empty() {
        s.insert("unmet".into(), json!(misses.join("; ")));
    }
}

/// `dem_runs`, `static_solves` and how many of each ran: the elastic
/// phases solve statically, the others run the DEM.
fn insert_run_counts(s: &mut Map<String, Json>, c: &Calibrator) {
    let (elastic, dynamic): (Vec<&Evaluation>, Vec<&Evaluation>) =
        c.history.iter().partition(|e| e.phase.is_elastic());
    s.insert(
        "dem_runs".into(),
        json!(dynamic.iter().map(|e| e.runs).sum::<usize>()),
    );
    s.insert(
        "dem_runs_ran".into(),
        json!(dynamic.iter().map(|e| e.ran).sum::<usize>()),
    );
    s.insert(
        "dem_steps".into(),
        json!(dynamic.iter().map(|e| e.steps).sum::<u64>()),
    );
    let full: u64 = dynamic.iter().map(|e| e.full).sum();
    let steps: u64 = dynamic.iter().map(|e| e.steps).sum();
    s.insert(
        "restart_steps_saved".into(),
        json!(full.saturating_sub(steps)),
    );
    s.insert(
        "restart_checkpoints".into(),
        json!(c.checkpoints.borrow().len()),
    );
    s.insert(
        "static_solves".into(),
        json!(elastic.iter().map(|e| e.runs).sum::<usize>()),
    );
    s.insert(
        "static_solves_ran".into(),
        json!(elastic.iter().map(|e| e.ran).sum::<usize>()),
    );
}

/// The summary: per target, target / achieved ± std / error; per unknown,
/// value (± std); conflicts; DEM runs and wall time.
fn summarise(
    c: &Calibrator,
    m: &Micro,
    achieved: &Measured,
    outcomes: &[PhaseOutcome],
    wall_s: f64,
) -> Map<String, Json> {
    let mut s = Map::new();
    let mut converged = true;
    // targets outside their tolerance, for `unmet`
    let mut misses: Vec<String> = Vec::new();
    let t = c.targets;
    for (name, target, stat) in [
        ("youngs_modulus", t.youngs_modulus, achieved.youngs_modulus),
        ("poisson_ratio", t.poisson_ratio, achieved.poisson_ratio),
        ("ucs", t.ucs, achieved.ucs),
        (
            "tensile_strength",
            t.tensile_strength,
            achieved.tensile_strength,
        ),
    ] {
        if let (Some((target, tol)), Some(st)) = (target, stat) {
            let err = st.error(target);
            converged &= err.abs() <= tol;
            if err.abs() > tol {
                misses.push(format!(
                    "{name}: relative error {err:+.3e} against a tolerance of {tol:e}"
                ));
            }
            s.insert(format!("{name}_target"), json!(target));
            s.insert(format!("{name}_achieved"), json!(st.mean));
            s.insert(format!("{name}_achieved_std"), json!(st.std));
            s.insert(format!("{name}_error"), json!(err));
        }
    }
    let conflicts: Vec<&str> = outcomes
        .iter()
        .filter_map(|o| o.conflict.as_deref())
        .collect();
    if !conflicts.is_empty() {
        converged = false;
        s.insert("conflict".into(), json!(conflicts.join("; ")));
    }
    if !converged {
        insert_unmet(&mut s, c, misses);
    }
    s.insert("converged".into(), json!(converged));
    s.insert("alpha".into(), json!(m.alpha));
    s.insert("nu".into(), json!(m.nu));
    s.insert("E".into(), json!(c.p.formula_e()));
    if t.ucs.is_some() || t.tensile_strength.is_some() {
        s.insert("tensile_strength".into(), json!(m.tensile_strength));
        s.insert("cohesion".into(), json!(m.cohesion));
        s.insert(
            "cohesion_ratio".into(),
            json!(m.cohesion / m.tensile_strength),
        );
    }
    for o in outcomes {
        for &(k, v) in &o.stds {
            if v.is_finite() {
                match k {
                    "cohesion_ratio_std" => {
                        s.insert("cohesion_std".into(), json!(v * m.tensile_strength));
                    }
                    _ => {
                        s.insert(k.into(), json!(v));
                    }
                }
            }
        }
    }
    if let Some(r) = c.reachable_ratio {
        s.insert("strength_ratio_reachable".into(), json!(r));
    }
    if let Some(n) = c.ratio_noise {
        s.insert("strength_ratio_noise".into(), json!(n));
    }
    if let Some(i) = c.ratio_identifiable {
        s.insert("cohesion_ratio_identifiable".into(), json!(i));
    }
    if c.ratio_brackets > 1 {
        s.insert("strength_ratio_brackets".into(), json!(c.ratio_brackets));
    }
    insert_run_counts(&mut s, c);
    s.insert("evaluations".into(), json!(c.history.len()));
    s.insert(
        "bond_law".into(),
        json!(if m.fracture_energy.is_some() {
            "softening"
        } else {
            "brittle"
        }),
    );
    if let Some(g) = &c.gf {
        s.insert("fracture_energy".into(), json!(g.gf));
        s.insert("fracture_energy_std".into(), json!(g.std));
        if let Some(t) = g.trend_over_noise {
            s.insert("fracture_energy_trend_over_noise".into(), json!(t));
        }
        if let Some(k) = g.slope {
            s.insert("fracture_energy_slope".into(), json!(k));
        }
        s.insert("fracture_rounds".into(), json!(c.gf_rounds));
        s.insert("fracture_calibration".into(), json!(g.key));
    }
    s.insert("packings".into(), json!(c.compression.len()));
    s.insert("wall_s".into(), json!(wall_s));
    s
}

/// The `material` output: one row of micro-parameters.
fn write_material(
    ctx: &StageContext,
    p: &ModelCalibrationParams,
    m: &Micro,
    converged: bool,
) -> Result<(), StageError> {
    let one = |v: f64| Column::F64(vec![v]);
    ctx.write_table(
        "material",
        &Table::new()
            .with("E", one(p.formula_e()))
            .with("nu", one(m.nu))
            .with("alpha", one(m.alpha))
            .with("tensile_strength", one(m.tensile_strength))
            .with("cohesion", one(m.cohesion))
            .with("friction_angle", one(p.friction_angle))
            .with("density", one(p.density))
            .with("section", Column::Str(vec![p.section.name().to_string()]))
            .with("slab_thickness", one(p.slab_thickness))
            .with(
                "bond_law",
                Column::Str(vec![if m.fracture_energy.is_some() {
                    "softening".into()
                } else {
                    "brittle".into()
                }]),
            )
            .with(
                "fracture_energy",
                one(m.fracture_energy.unwrap_or(f64::NAN)),
            )
            .with("converged", Column::Bool(vec![converged])),
    )
}

/// The `history` output: one row per evaluation.
fn write_history(ctx: &StageContext, c: &Calibrator) -> Result<(), StageError> {
    let h = &c.history;
    let col = |f: &dyn Fn(&Evaluation) -> f64| Column::F64(h.iter().map(f).collect());
    let mean = |s: Option<Stat>| s.map_or(f64::NAN, |s| s.mean);
    let err = |s: Option<Stat>, t: Option<(f64, f64)>| match (s, t) {
        (Some(s), Some((t, _))) => s.error(t),
        _ => f64::NAN,
    };
    let t = c.targets;
    ctx.write_table(
        "history",
        &Table::new()
            .with("evaluation", Column::U32((0..h.len() as u32).collect()))
            .with(
                "phase",
                Column::Str(h.iter().map(|e| e.phase.name().to_string()).collect()),
            )
            .with("alpha", col(&|e| e.micro.alpha))
            .with("nu", col(&|e| e.micro.nu))
            .with("tensile_strength", col(&|e| e.micro.tensile_strength))
            .with("cohesion", col(&|e| e.micro.cohesion))
            .with(
                "fracture_energy",
                col(&|e| e.micro.fracture_energy.unwrap_or(f64::NAN)),
            )
            .with("youngs_modulus", col(&|e| mean(e.measured.youngs_modulus)))
            .with("poisson_ratio", col(&|e| mean(e.measured.poisson_ratio)))
            .with("ucs", col(&|e| mean(e.measured.ucs)))
            .with(
                "tensile_strength_measured",
                col(&|e| mean(e.measured.tensile_strength)),
            )
            .with(
                "youngs_modulus_error",
                col(&|e| err(e.measured.youngs_modulus, t.youngs_modulus)),
            )
            .with(
                "poisson_ratio_error",
                col(&|e| err(e.measured.poisson_ratio, t.poisson_ratio)),
            )
            .with("ucs_error", col(&|e| err(e.measured.ucs, t.ucs)))
            .with(
                "tensile_strength_error",
                col(&|e| err(e.measured.tensile_strength, t.tensile_strength)),
            )
            .with(
                "runs",
                Column::U32(h.iter().map(|e| e.runs as u32).collect()),
            )
            .with("ran", Column::U32(h.iter().map(|e| e.ran as u32).collect())),
    )
}
