//! `gf_calibration` stage: G_f as the root of f(G_f) = A_1 − A_f (paper
//! section 4; docs/method.md, section 3), every A_f the mean over an ensemble
//! of re-seeded packings, every run a cached dynamic `compression_test` or
//! `tension_test` instance. Before any root is sought, A_f is sampled over
//! the range and the stage refuses (exit 1) when its trend does not exceed
//! the realisation noise: a root of a flat, noisy A_f is a noise crossing,
//! not a fracture energy.

use super::choices::CurveKind;
use super::summaries::{DemTestSummary, StopReason};
use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{read_parquet, Column, Table};
use crate::calibration::root::{self, Bracket, Tolerance};
use crate::pipeline::stage::{typed_params, InputRef, Stage, StageContext, StageError};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GfParams {
    pub curve: String,
    pub curve_kind: CurveKind,
    pub x_column: String,
    pub y_column: String,
    pub x_unit: String,
    pub y_unit: String,
    /// m
    pub curve_thickness: Option<f64>,
    /// Column numbering the specimens when the curve file holds several
    /// (replicate lab specimens, one block of rows each).
    pub specimen_column: Option<String>,
    pub final_strain: f64,
    /// J/m²
    pub gf_low: f64,
    /// J/m²
    pub gf_high: f64,
    /// G_f points sampled over [gf_low, gf_high] before root finding.
    pub samples: usize,
    /// Ensemble size: the template's packing and `packings − 1` re-seeded ones.
    pub packings: usize,
    /// Seed shift between ensemble members.
    pub seed_offset: u64,
    /// The trend of A_f over the range must exceed this many noise levels.
    pub identifiability_factor: f64,
    pub method: Method,
    pub gf_tolerance: f64,
    pub f_tolerance: f64,
    pub max_evaluations: usize,
    pub restarts: bool,
}

/// Root-finding method inside the bracket.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Bisection,
    Illinois,
}

impl Method {
    fn name(self) -> &'static str {
        match self {
            Method::Bisection => "bisection",
            Method::Illinois => "illinois",
        }
    }
}

/// Work density ∫σ dε (J/m³) of a curve up to `end` by the trapezoid rule,
/// interpolating linearly at `end`.
pub fn work_to(strain: &[f64], stress: &[f64], end: f64) -> f64 {
    let mut w = 0.0;
    for k in 1..strain.len() {
        let (e0, e1) = (strain[k - 1], strain[k]);
        if e0 >= end {
            break;
        }
        let (s0, mut s1, mut e1c) = (stress[k - 1], stress[k], e1);
        if e1 > end {
            s1 = s0 + (s1 - s0) * (end - e0) / (e1 - e0);
            e1c = end;
        }
        w += 0.5 * (s0 + s1) * (e1c - e0);
    }
    w
}

fn x_scale(u: &str) -> f64 {
    match u {
        "percent" => 1e-2,
        "microstrain" | "um" => 1e-6,
        "mm" => 1e-3,
        _ => 1.0,
    }
}

fn y_scale(u: &str) -> f64 {
    match u {
        "kPa" | "kN" => 1e3,
        "MPa" => 1e6,
        _ => 1.0,
    }
}

/// One experimental curve: strain and stress (Pa).
pub type Curve = (Vec<f64>, Vec<f64>);

/// Read and validate the experimental curve of a one-specimen file.
pub fn read_curve(
    p: &GfParams,
    path: &std::path::Path,
    width: f64,
    height: f64,
) -> Result<Curve, StageError> {
    let mut curves = read_curves(p, path, width, height)?;
    Ok(curves.swap_remove(0))
}

/// Read and validate the experimental curves: one, or one per specimen when
/// `specimen_column` numbers them (each specimen a block of consecutive
/// rows); every curve is converted to strain and stress in Pa.
pub fn read_curves(
    p: &GfParams,
    path: &std::path::Path,
    width: f64,
    height: f64,
) -> Result<Vec<Curve>, StageError> {
    let path = &path.display().to_string();
    let table = if path.ends_with(".parquet") {
        read_parquet(std::path::Path::new(path))
            .map_err(|e| StageError::bad(format!("parameter `curve`: {e}")))?
            .0
    } else {
        super::point_file::read_csv(path)?
    };
    let col = |n: &str, key: &str| {
        table
            .f64s(path, n)
            .map_err(|e| StageError::bad(format!("parameter `{key}`: {e}")))
    };
    let x = col(&p.x_column, "x_column")?;
    let y = col(&p.y_column, "y_column")?;
    let blocks = match &p.specimen_column {
        None => std::iter::once(0..x.len()).collect(),
        Some(c) => specimen_blocks(path, c, &col(c, "specimen_column")?)?,
    };
    blocks
        .into_iter()
        .map(|rows| {
            convert_curve(
                p,
                path,
                &x[rows.clone()],
                &y[rows.clone()],
                rows.start,
                width,
                height,
            )
        })
        .collect()
}

/// The row ranges of the specimens: blocks of consecutive equal ids; an id
/// that comes back after another block is refused.
fn specimen_blocks(
    path: &str,
    column: &str,
    ids: &[f64],
) -> Result<Vec<std::ops::Range<usize>>, StageError> {
    let mut blocks: Vec<std::ops::Range<usize>> = Vec::new();
    for (k, id) in ids.iter().enumerate() {
        match blocks.last_mut() {
            Some(b) if ids[b.start].to_bits() == id.to_bits() => b.end = k + 1,
            _ => {
                if blocks
                    .iter()
                    .any(|b| ids[b.start].to_bits() == id.to_bits())
                {
                    return Err(StageError::bad(format!(
                        "{path}: row {}: specimen `{column}` = {id} comes back after another specimen: each specimen's rows must be one block",
                        k + 2
                    )));
                }
                blocks.push(k..k + 1);
            }
        }
    }
    if blocks.is_empty() {
        blocks.push(0..0);
    }
    Ok(blocks)
}

/// Validate one curve (rows `first`.. of the file) and convert it to strain
/// and stress in Pa.
fn convert_curve(
    p: &GfParams,
    path: &str,
    x: &[f64],
    y: &[f64],
    first: usize,
    width: f64,
    height: f64,
) -> Result<Curve, StageError> {
    if x.len() < 2 {
        return Err(StageError::bad(format!(
            "{path}: the curve needs at least two points, it has {}",
            x.len()
        )));
    }
    for k in 1..x.len() {
        if x[k].is_nan() || x[k] <= x[k - 1] {
            return Err(StageError::bad(format!(
                "{path}: row {}: `{}` = {} does not increase (previous {}): the displacement must be monotone",
                first + k + 2,
                p.x_column,
                x[k],
                x[k - 1]
            )));
        }
    }
    let (strain, stress): (Vec<f64>, Vec<f64>) = match p.curve_kind {
        CurveKind::ForceDisplacement => {
            if !matches!(p.x_unit.as_str(), "m" | "mm" | "um")
                || !matches!(p.y_unit.as_str(), "N" | "kN")
            {
                return Err(StageError::bad(
                    "curve_kind force_displacement needs x_unit m | mm | um and y_unit N | kN",
                ));
            }
            let t = p.curve_thickness.ok_or_else(|| {
                StageError::bad("curve_kind force_displacement needs `curve_thickness` (m)")
            })?;
            (
                x.iter().map(|v| v * x_scale(&p.x_unit) / height).collect(),
                y.iter()
                    .map(|v| v * y_scale(&p.y_unit) / (width * t))
                    .collect(),
            )
        }
        CurveKind::StressStrain => {
            if !matches!(p.x_unit.as_str(), "1" | "percent" | "microstrain")
                || !matches!(p.y_unit.as_str(), "Pa" | "kPa" | "MPa")
            {
                return Err(StageError::bad("curve_kind stress_strain needs x_unit 1 | percent | microstrain and y_unit Pa | kPa | MPa"));
            }
            (
                x.iter().map(|v| v * x_scale(&p.x_unit)).collect(),
                y.iter().map(|v| v * y_scale(&p.y_unit)).collect(),
            )
        }
    };
    let end = *strain.last().unwrap();
    let (mut strain, mut stress) = (strain, stress);
    if p.final_strain > end + 1e-15 {
        // A specimen that separated carries no stress past the curve's end:
        // the same rule as a model run that stops fully broken.
        let peak = stress.iter().fold(0.0f64, |a, s| a.max(s.abs()));
        let last = stress.last().map_or(f64::NAN, |s| s.abs());
        if !(peak > 0.0 && last <= SEPARATED * peak) {
            return Err(StageError::bad(format!(
                "parameter `final_strain` = {} lies beyond the curve's end (strain {end}, where the stress is {last:e} Pa, not below {SEPARATED:e} of the peak {peak:e} Pa: the specimen has not separated, so the work beyond is unknown)",
                p.final_strain
            )));
        }
        strain.push(p.final_strain);
        stress.push(0.0);
    }
    Ok((strain, stress))
}

/// A curve whose last stress is below this fraction of its peak ended with
/// the specimen separated: its stress past the end is taken as zero (a
/// lab curve's residual below 0.1 % of the peak is its noise; a twin's
/// curve that stopped at stop_drop 1e-6 ends a few rows early, at a few
/// 1e-6 of the peak). A compression curve's frictional tail is far above.
const SEPARATED: f64 = 1e-3;

/// One G_f evaluation: A_f over the ensemble.
struct Eval {
    gf: f64,
    /// A_f per ensemble member (J/m³).
    a: Vec<f64>,
    role: &'static str,
    /// The first member's curve (the template's own packing).
    curve: (Vec<f64>, Vec<f64>),
    /// Steps the members' runs took from their checkpoints on, and the
    /// steps before those (not run again: shared through the checkpoint).
    steps: u64,
    steps_shared: u64,
    /// Run facts, for the manifest's telemetry only (never an artifact).
    wall_s: f64,
    cached: bool,
}

impl Eval {
    fn mean(&self) -> f64 {
        self.a.iter().sum::<f64>() / self.a.len() as f64
    }
    /// Sample variance over the ensemble (0 for one member).
    fn var(&self) -> f64 {
        let n = self.a.len();
        if n < 2 {
            return 0.0;
        }
        let m = self.mean();
        self.a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64
    }
}

/// `n` points from `lo` to `hi` inclusive, geometric when `lo > 0`.
pub fn sample_points(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            if lo > 0.0 {
                lo * (hi / lo).powf(t)
            } else {
                lo + (hi - lo) * t
            }
        })
        .collect()
}

/// Identifiability of G_f from the sampled A_f: the trend across the range
/// (A_f at the upper end minus the lower end, ensemble means) against the
/// realisation noise (the pooled standard deviation of one packing's A_f).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identifiability {
    pub trend: f64,
    pub noise: f64,
    pub ratio: f64,
    pub identifiable: bool,
}

pub fn identifiability(means: &[f64], variances: &[f64], factor: f64) -> Identifiability {
    let trend = means.last().copied().unwrap_or(0.0) - means.first().copied().unwrap_or(0.0);
    let noise = (variances.iter().sum::<f64>() / variances.len().max(1) as f64).sqrt();
    let ratio = trend.abs() / noise.max(f64::MIN_POSITIVE);
    Identifiability {
        trend,
        noise,
        ratio,
        identifiable: ratio >= factor,
    }
}

/// The realisation noise near the root: the standard deviation of one
/// packing's A_f pooled over the evaluations with G_f in `[lo, hi]`.
fn local_noise(evals: &[Eval], lo: f64, hi: f64) -> f64 {
    let (a, b) = (lo.min(hi), lo.max(hi));
    let vars: Vec<f64> = evals
        .iter()
        .filter(|e| e.gf >= a && e.gf <= b)
        .map(Eval::var)
        .collect();
    (vars.iter().sum::<f64>() / vars.len().max(1) as f64).sqrt()
}

/// The first pair of adjacent samples between which f = A_1 − A_f changes
/// sign (or is zero).
pub fn bracket(gf: &[f64], f: &[f64]) -> Option<(usize, usize)> {
    (1..gf.len())
        .find_map(|k| (f[k - 1] == 0.0 || f[k - 1].signum() != f[k].signum()).then_some((k - 1, k)))
}

pub struct GfCalibrationStage;

/// What stays fixed while G_f varies.
struct Problem<'a> {
    ctx: &'a StageContext<'a>,
    template: &'a InputRef,
    /// Inputs of each ensemble member (the template's, packing replaced).
    members: Vec<BTreeMap<String, Vec<InputRef>>>,
    /// Each member's checkpoint (with `restarts`): the state before the
    /// first bond reaches its envelope, which every candidate G_f shares.
    checkpoints: Vec<Option<InputRef>>,
    final_strain: f64,
    a1: f64,
}

impl Problem<'_> {
    /// A_f at `gf` over the ensemble: one cached dynamic run per member.
    fn evaluate(&self, gf: f64, role: &'static str) -> Result<Eval, StageError> {
        let params = candidate_params(self.template, gf, self.final_strain);
        let mut a = Vec::with_capacity(self.members.len());
        let mut curve = (Vec::new(), Vec::new());
        let t0 = std::time::Instant::now();
        let mut cached = true;
        let (mut steps, mut steps_shared) = (0, 0);
        for (k, inputs) in self.members.iter().enumerate() {
            let mut inputs = inputs.clone();
            if let Some(ck) = &self.checkpoints[k] {
                inputs.insert("checkpoint".into(), vec![ck.clone()]);
            }
            let (r, ran) = self
                .ctx
                .run_dynamic(&self.template.stage, params.clone(), inputs)?;
            cached &= !ran;
            let shared = r.summary_count("resumed_from_step");
            let total = r.summary_count("steps");
            steps += total - shared.min(total);
            steps_shared += shared;
            let series = r.table("series")?;
            let e: Vec<f64> = series
                .f64s("series", "axial_strain")?
                .into_iter()
                .map(f64::abs)
                .collect();
            let s: Vec<f64> = series.f64s("series", "axial_stress")?;
            let reached = e.last().copied().unwrap_or(0.0);
            // A run may stop early only when the specimen is fully broken
            // (stress below 10⁻⁶ of the peak): the work beyond is zero.
            let t: DemTestSummary = r.summary_as()?;
            let separated = t.stop_reason == StopReason::PostPeakDrop;
            if !separated && reached + 1e-12 < self.final_strain * (1.0 - 1e-6) {
                return Err(StageError::failed(format!(
                    "the model run at G_f = {gf} stopped at strain {reached} before final_strain {}",
                    self.final_strain
                )));
            }
            // A_f must be integrated past the model's peak.
            let peak = t.peak_strain;
            let last_stress = s.last().copied().unwrap_or(0.0);
            let peak_stress = t.peak_stress;
            if !(separated || (peak < self.final_strain && last_stress < 0.98 * peak_stress)) {
                return Err(StageError::bad(format!(
                    "parameter `final_strain` = {} does not lie past the model's peak at G_f = {gf} \
                     (peak {peak_stress:.4e} Pa at strain {peak:.4e}, stress at final_strain {last_stress:.4e} Pa): \
                     A_1 and A_f must include the post-peak work of every candidate; raise final_strain \
                     (and extend the experimental curve) or lower gf_high",
                    self.final_strain
                )));
            }
            a.push(work_to(&e, &s, self.final_strain));
            if k == 0 {
                curve = (e, s);
            }
        }
        Ok(Eval {
            gf,
            a,
            role,
            curve,
            steps,
            steps_shared,
            wall_s: t0.elapsed().as_secs_f64(),
            cached,
        })
    }

    /// The members' checkpoints: one `checkpoint: true` run of the template
    /// per member at a fixed placeholder G_f (G_f is not read before the
    /// first bond reaches its envelope, so the checkpoint is every
    /// candidate's); none when the template takes snapshots.
    fn take_checkpoints(&mut self, restarts: bool) -> Result<u64, StageError> {
        let snapshots = self
            .template
            .params
            .get("snapshot_strains")
            .and_then(Json::as_array)
            .is_some_and(|a| !a.is_empty());
        if !restarts || snapshots {
            self.checkpoints = vec![None; self.members.len()];
            return Ok(0);
        }
        let mut params = candidate_params(self.template, CHECKPOINT_GF, self.final_strain);
        params.insert("checkpoint".into(), json!(true));
        let mut steps = 0;
        self.checkpoints.clear();
        for inputs in &self.members {
            let (ck, _) =
                self.ctx
                    .run_dynamic(&self.template.stage, params.clone(), inputs.clone())?;
            steps += ck.summary_count("steps");
            self.checkpoints.push(Some(ck));
        }
        Ok(steps)
    }
}

/// The G_f a checkpoint run is made at (J/m²): any value gives the same
/// state, this one fixes its key.
const CHECKPOINT_GF: f64 = 1.0;

/// A candidate run's parameters: the template's at `gf`, run past the peak
/// to `final_strain` (or full separation).
fn candidate_params(template: &InputRef, gf: f64, final_strain: f64) -> Map<String, Json> {
    let mut params = template.params.clone();
    params.insert("fracture_energy".into(), json!(gf));
    params.insert("stop_drop".into(), json!(1e-6));
    params.insert("max_strain".into(), json!(final_strain));
    params.insert("unbreakable".into(), json!(false));
    params.insert("checkpoint".into(), json!(false));
    params
}

/// The ensemble: the template's packing and `n − 1` re-seeded copies.
fn ensemble(
    ctx: &StageContext,
    template_inputs: &BTreeMap<String, Vec<InputRef>>,
    n: usize,
    seed_offset: u64,
) -> Result<Vec<BTreeMap<String, Vec<InputRef>>>, StageError> {
    let pk = template_inputs
        .get("packing")
        .and_then(|v| v.first())
        .cloned()
        .ok_or_else(|| StageError::failed("the template has no packing input"))?;
    let mut out = vec![template_inputs.clone()];
    for k in 1..n as u64 {
        let mut pp = pk.params.clone();
        if pp.get("method").and_then(Json::as_str) != Some("random") {
            return Err(StageError::bad(format!(
                "parameter `packings` = {n}: the ensemble re-seeds the template's packing, but `{}` is not a random packing",
                pk.id
            )));
        }
        let seed = pp.get("seed").and_then(Json::as_u64).unwrap_or(1) + k * seed_offset;
        pp.insert("seed".into(), json!(seed));
        let (pk2, _) = ctx.run_dynamic("packing", pp, BTreeMap::new())?;
        let mut m = template_inputs.clone();
        m.insert("packing".into(), vec![pk2]);
        out.push(m);
    }
    Ok(out)
}

impl Stage for GfCalibrationStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p: GfParams = typed_params("gf_calibration", params)?;
        if p.gf_low >= p.gf_high {
            return Err(StageError::bad(format!(
                "the G_f range is empty or inverted: gf_low = {} must be below gf_high = {}",
                p.gf_low, p.gf_high
            )));
        }
        if p.samples > p.max_evaluations {
            return Err(StageError::bad(format!(
                "`samples` = {} exceeds `max_evaluations` = {}",
                p.samples, p.max_evaluations
            )));
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: GfParams = ctx.typed()?;
        let template = ctx.input("template")?;
        let DemTestSummary { width, height, .. } = template.summary_as()?;
        let curves = read_curves(&p, &ctx.path(&p.curve), width, height)?;
        let experiment = Experiment::new(&curves, p.final_strain);
        let a1 = experiment.a1;
        let inputs = template_inputs(ctx, template)?;
        let mut problem = Problem {
            ctx,
            template,
            members: ensemble(ctx, &inputs, p.packings, p.seed_offset)?,
            checkpoints: Vec::new(),
            final_strain: p.final_strain,
            a1,
        };
        let checkpoint_steps = problem.take_checkpoints(p.restarts)?;
        let mut ev = Evaluator {
            problem: &problem,
            max_evaluations: p.max_evaluations,
            expected: p.samples,
            evals: Vec::new(),
        };
        let samples = sample(&mut ev, &p)?;
        let root = find_root(&mut ev, &p, &samples)?;
        let evals = ev.evals;
        let noise = uncertainty(&evals, &p, &samples, &root, &experiment);
        let nearest = evals
            .iter()
            .min_by(|a, b| (a.gf - root.gf).abs().total_cmp(&(b.gf - root.gf).abs()))
            .expect("at least the samples");
        write_tables(ctx, &evals, a1, p.packings, nearest, &curves)?;
        ctx.record_telemetry(
            "evaluation_wall_s",
            json!(evals.iter().map(|e| e.wall_s).collect::<Vec<_>>()),
        );
        ctx.record_telemetry(
            "evaluation_cached",
            json!(evals.iter().map(|e| e.cached).collect::<Vec<_>>()),
        );
        Ok(summary(
            &p,
            template,
            &Calibration {
                experiment,
                samples,
                root,
                noise,
                evaluations: evals.len(),
                a_model_at_root: nearest.mean(),
                steps: Steps {
                    checkpoint_runs: problem.checkpoints.iter().flatten().count(),
                    checkpoints: checkpoint_steps,
                    resumed: evals.iter().map(|e| e.steps).sum(),
                    shared: evals.iter().map(|e| e.steps_shared).sum(),
                },
            },
        ))
    }
}

/// The template's own inputs (packing, α fit), by key.
fn template_inputs(
    ctx: &StageContext,
    template: &InputRef,
) -> Result<BTreeMap<String, Vec<InputRef>>, StageError> {
    let mut inputs = BTreeMap::new();
    for (name, keys) in &template.input_keys {
        if name == "checkpoint" {
            continue;
        }
        let refs = keys
            .iter()
            .map(|k| ctx.instance(k))
            .collect::<Result<Vec<_>, _>>()?;
        inputs.insert(name.clone(), refs);
    }
    Ok(inputs)
}

/// The evaluations of f(G_f) = A_1 − A_f so far, at most `max_evaluations`.
struct Evaluator<'a> {
    problem: &'a Problem<'a>,
    max_evaluations: usize,
    /// The evaluations the calibration will take at most, as far as it can
    /// tell now (the progress total): the samples plus the bisection bound
    /// of the widest sample interval, then of the bracket once it is known.
    expected: usize,
    evals: Vec<Eval>,
}

impl Evaluator<'_> {
    /// f at `gf` and the variance of one packing's A_f there.
    fn run(&mut self, gf: f64, role: &'static str) -> Result<(f64, f64), StageError> {
        if self.evals.len() >= self.max_evaluations {
            return Err(StageError::failed(format!(
                "no convergence within max_evaluations = {}",
                self.max_evaluations
            )));
        }
        let at_most = self
            .expected
            .clamp(self.evals.len() + 1, self.max_evaluations);
        self.problem.ctx.progress(
            self.evals.len() as u64,
            at_most as u64,
            &format!(
                "G_f = {gf:.4} ({role}), evaluation {} of at most {at_most}",
                self.evals.len() + 1
            ),
        );
        let e = self.problem.evaluate(gf, role)?;
        let out = (self.problem.a1 - e.mean(), e.var());
        self.evals.push(e);
        Ok(out)
    }
}

/// A_f sampled over [gf_low, gf_high]: the points, f at each, the ensemble
/// means and the trend against the noise.
struct Samples {
    grid: Vec<f64>,
    fs: Vec<f64>,
    means: Vec<f64>,
    id: Identifiability,
}

/// Step 1: sample A_f over the range; exit 1 when it does not identify G_f.
fn sample(ev: &mut Evaluator, p: &GfParams) -> Result<Samples, StageError> {
    let a1 = ev.problem.a1;
    let grid = sample_points(p.gf_low, p.gf_high, p.samples);
    // at most: the samples, then bisecting the widest sample interval
    let widest = grid
        .windows(2)
        .map(|w| root::bisection_bound(w[0], w[1], p.gf_tolerance))
        .max()
        .unwrap_or(0);
    ev.expected = p.samples + widest;
    let mut fs = Vec::new();
    let mut vars = Vec::new();
    for &g in &grid {
        let (f, v) = ev.run(g, "sample")?;
        fs.push(f);
        vars.push(v);
    }
    let means: Vec<f64> = fs.iter().map(|f| a1 - f).collect();
    let id = identifiability(&means, &vars, p.identifiability_factor);
    if !id.identifiable {
        let seen: Vec<String> = grid
            .iter()
            .zip(&means)
            .map(|(g, a)| format!("A_f({g:.4}) = {a:.5e}"))
            .collect();
        return Err(StageError::failed(format!(
            "G_f is not identifiable from this test: A_f changes by {:.4e} J/m³ over G_f ∈ [{}, {}] \
             but one packing's A_f scatters by {:.4e} J/m³ (ratio {:.2} < identifiability_factor {}; \
             ensemble of {} packings; {}). Change what conditions the inversion: a tension_test \
             template (one crack carries the work), bond_law softening (G_f in the force law), a \
             larger final_strain past the peak, a larger specimen or more packings, or another G_f range",
            id.trend,
            p.gf_low,
            p.gf_high,
            id.noise,
            id.ratio,
            p.identifiability_factor,
            p.packings,
            seen.join(", ")
        )));
    }
    Ok(Samples {
        grid,
        fs,
        means,
        id,
    })
}

/// The root: the bracketing samples `ka`, `kb` and the slope of A_f between
/// them, the final bracket and G_f in it.
struct Root {
    ka: usize,
    kb: usize,
    sample_slope: f64,
    lo: f64,
    hi: f64,
    gf: f64,
}

/// Steps 2 and 3: bracket the root between samples, then refine it.
fn find_root(ev: &mut Evaluator, p: &GfParams, s: &Samples) -> Result<Root, StageError> {
    // 2. Bracket between adjacent samples; 3. safeguarded root finding on
    // the ensemble mean, the root the linear interpolation of f between the
    // final bracket's ends.
    let a1 = ev.problem.a1;
    let (grid, fs, means) = (&s.grid, &s.fs, &s.means);
    let (ka, kb) = bracket(grid, fs).ok_or_else(|| {
        let lo = means.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        StageError::failed(format!(
            "the experiment's work A_1 = {a1:.5e} J/m³ lies outside the model's A_f range [{lo:.5e}, {hi:.5e}] J/m³ \
             over G_f ∈ [{}, {}]: widen gf_low/gf_high, or check the curve's units and final_strain",
            p.gf_low, p.gf_high
        ))
    })?;
    let sample_slope = (means[kb] - means[ka]) / (grid[kb] - grid[ka]);
    let start = Bracket {
        lo: grid[ka],
        f_lo: fs[ka],
        hi: grid[kb],
        f_hi: fs[kb],
    };
    let tol = Tolerance {
        rel_width: p.gf_tolerance,
        abs_f: p.f_tolerance * a1.abs(),
    };
    let method = match p.method {
        Method::Bisection => root::Method::Bisection,
        Method::Illinois => root::Method::Illinois,
    };
    ev.expected = ev.evals.len() + root::bisection_bound(start.lo, start.hi, tol.rel_width);
    let fin = root::refine::<StageError>(method, start, tol, &mut |g| Ok(ev.run(g, "iterate")?.0))?;
    Ok(Root {
        ka,
        kb,
        sample_slope,
        lo: fin.lo,
        hi: fin.hi,
        gf: root::interpolate(&fin),
    })
}

/// The experiment: its specimens' works A_1 (J/m³) to the final strain and
/// their mean.
struct Experiment {
    works: Vec<f64>,
    a1: f64,
}

impl Experiment {
    fn new(curves: &[Curve], final_strain: f64) -> Experiment {
        let works: Vec<f64> = curves
            .iter()
            .map(|(e, s)| work_to(e, s, final_strain))
            .collect();
        let a1 = works.iter().sum::<f64>() / works.len() as f64;
        Experiment { works, a1 }
    }

    /// The specimens' spread (sample standard deviation), with two or more.
    fn spread(&self) -> Option<f64> {
        let m = self.works.len();
        (m >= 2).then(|| {
            let ss: f64 = self.works.iter().map(|w| (w - self.a1).powi(2)).sum();
            (ss / (m - 1) as f64).sqrt()
        })
    }
}

/// The root's uncertainty: the noise of one packing's A_f near the root,
/// of f, and G_f's standard deviation.
struct Uncertainty {
    local: f64,
    /// The realisation scatter of one experimental specimen used.
    experiment: f64,
    f_noise: f64,
    gf_std: f64,
}

/// Step 4: the uncertainty of the root.
fn uncertainty(evals: &[Eval], p: &GfParams, s: &Samples, r: &Root, x: &Experiment) -> Uncertainty {
    // One experimental specimen carries its own realisation scatter (σ, the
    // spread of one packing's A_f) in full; the ensemble mean adds σ/√n.
    // The scatter grows with G_f (the post-peak branch scatters more than
    // the pre-peak one), so σ is the one at the root: pooled over the
    // evaluations inside the bracketing samples (both samples and every
    // iterate). With m specimens the experiment's part is σ_x/√m, σ_x the
    // larger of their own spread and σ (a few specimens underestimate a
    // spread).
    let local = local_noise(evals, s.grid[r.ka], s.grid[r.kb]);
    let (experiment, f_noise) = f_noise(local, p.packings, x);
    let gf_std = f_noise / r.sample_slope.abs();
    Uncertainty {
        local,
        experiment,
        f_noise,
        gf_std,
    }
}

/// The experiment's realisation scatter σ_x and the noise of f,
/// √(σ_x²/m + σ²/n) (method section 3.2, steps 6–7), from one packing's scatter
/// σ = `local`, the ensemble size n and the m specimens; σ_x = σ with one
/// specimen, else the larger of their spread and σ.
fn f_noise(local: f64, packings: usize, x: &Experiment) -> (f64, f64) {
    let n = packings as f64;
    match x.spread() {
        None => (local, local * (1.0 + 1.0 / n).sqrt()),
        Some(spread) => {
            let sx = spread.max(local);
            let m = x.works.len() as f64;
            (sx, (sx * sx / m + local * local / n).sqrt())
        }
    }
}

/// Monotonicity of the sampled A_f (ensemble means).
fn monotonicity(means: &[f64]) -> &'static str {
    let inc = means.windows(2).all(|w| w[1] >= w[0]);
    let dec = means.windows(2).all(|w| w[1] <= w[0]);
    if inc {
        "increasing"
    } else if dec {
        "decreasing"
    } else {
        "not monotone"
    }
}

/// What the summary reports of a finished calibration.
struct Calibration {
    experiment: Experiment,
    samples: Samples,
    root: Root,
    noise: Uncertainty,
    evaluations: usize,
    /// A_f of the evaluation nearest the root.
    a_model_at_root: f64,
    steps: Steps,
}

/// The DEM steps of a calibration run from an empty store.
struct Steps {
    checkpoint_runs: usize,
    /// Of the checkpoint runs.
    checkpoints: u64,
    /// Of the candidate runs, from their checkpoints on.
    resumed: u64,
    /// Before the checkpoints, which the candidates did not run again.
    shared: u64,
}

/// The stage's summary.
fn summary(p: &GfParams, template: &InputRef, c: &Calibration) -> Map<String, Json> {
    let (s, r, u, a1) = (&c.samples, &c.root, &c.noise, c.experiment.a1);
    let (lo, hi) = (r.lo, r.hi);
    let dem_runs = c.evaluations * p.packings;
    let mut m = Map::new();
    m.insert("gf".into(), json!(r.gf));
    m.insert("gf_std".into(), json!(u.gf_std));
    m.insert("identifiable".into(), json!(true));
    m.insert("evaluations".into(), json!(c.evaluations));
    m.insert("dem_runs".into(), json!(dem_runs));
    let st = &c.steps;
    m.insert("dem_steps".into(), json!(st.checkpoints + st.resumed));
    // what the candidates would run from step 0 less what the checkpoints ran
    m.insert(
        "restart_steps_saved".into(),
        json!(st.shared.saturating_sub(st.checkpoints)),
    );
    m.insert("restart_checkpoints".into(), json!(st.checkpoint_runs));
    m.insert("packings".into(), json!(p.packings));
    m.insert("f_noise".into(), json!(u.f_noise));
    m.insert("a_noise".into(), json!(u.local));
    m.insert("a_noise_range".into(), json!(s.id.noise));
    m.insert("a_trend".into(), json!(s.id.trend));
    m.insert("trend_over_noise".into(), json!(s.id.ratio));
    m.insert("slope".into(), json!(r.sample_slope));
    m.insert("bracket_low".into(), json!(lo));
    m.insert("bracket_high".into(), json!(hi));
    m.insert("final_bracket".into(), json!([lo, hi]));
    m.insert("sample_bracket".into(), json!([s.grid[r.ka], s.grid[r.kb]]));
    m.insert("f_at_root".into(), json!(a1 - c.a_model_at_root));
    m.insert("a_1".into(), json!(a1));
    m.insert(
        "experiment_specimens".into(),
        json!(c.experiment.works.len()),
    );
    m.insert("a_1_spread".into(), json!(c.experiment.spread()));
    m.insert("a_noise_experiment".into(), json!(u.experiment));
    m.insert("a_model_at_root".into(), json!(c.a_model_at_root));
    m.insert("method".into(), json!(p.method.name()));
    m.insert("monotonicity".into(), json!(monotonicity(&s.means)));
    m.insert("template_stage".into(), json!(template.stage));
    m.insert("integration".into(), json!("trapezoid rule on the recorded series, linear interpolation at final_strain; work per unit volume ∫σ dε; A_f = mean over the ensemble"));
    m
}

fn write_tables(
    ctx: &StageContext,
    evals: &[Eval],
    a1: f64,
    packings: usize,
    root: &Eval,
    curves: &[Curve],
) -> Result<(), StageError> {
    ctx.write_table(
        "history",
        &Table::new()
            .with("iteration", Column::U32((0..evals.len() as u32).collect()))
            .with("gf", Column::F64(evals.iter().map(|e| e.gf).collect()))
            .with(
                "a_model",
                Column::F64(evals.iter().map(Eval::mean).collect()),
            )
            .with(
                "a_std",
                Column::F64(evals.iter().map(|e| e.var().sqrt()).collect()),
            )
            .with(
                "f",
                Column::F64(evals.iter().map(|e| a1 - e.mean()).collect()),
            )
            .with(
                "role",
                Column::Str(evals.iter().map(|e| e.role.to_string()).collect()),
            ),
    )?;
    let rows = evals.len() * packings;
    let mut gf = Vec::with_capacity(rows);
    let mut member = Vec::with_capacity(rows);
    let mut a = Vec::with_capacity(rows);
    for e in evals {
        for (k, v) in e.a.iter().enumerate() {
            gf.push(e.gf);
            member.push(k as u32);
            a.push(*v);
        }
    }
    ctx.write_table(
        "ensemble",
        &Table::new()
            .with("gf", Column::F64(gf))
            .with("packing", Column::U32(member))
            .with("a_model", Column::F64(a)),
    )?;
    ctx.write_table(
        "model_curve",
        &Table::new()
            .with("axial_strain", Column::F64(root.curve.0.clone()))
            .with("axial_stress", Column::F64(root.curve.1.clone())),
    )?;
    let mut experiment = Table::new()
        .with(
            "axial_strain",
            Column::F64(curves.iter().flat_map(|c| c.0.iter().copied()).collect()),
        )
        .with(
            "axial_stress",
            Column::F64(curves.iter().flat_map(|c| c.1.iter().copied()).collect()),
        );
    if curves.len() > 1 {
        let specimen = curves
            .iter()
            .enumerate()
            .flat_map(|(k, c)| std::iter::repeat_n(k as u32, c.0.len()))
            .collect();
        experiment = experiment.with("specimen", Column::U32(specimen));
    }
    ctx.write_table("experiment_curve", &experiment)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_geometric_and_include_both_ends() {
        let g = sample_points(1.0, 100.0, 5);
        assert_eq!(g.len(), 5);
        assert!((g[0] - 1.0).abs() < 1e-12 && (g[4] - 100.0).abs() < 1e-9);
        assert!((g[2] - 10.0).abs() < 1e-9);
        let z = sample_points(0.0, 4.0, 3);
        assert_eq!(z, vec![0.0, 2.0, 4.0]);
    }

    #[test]
    fn a_flat_noisy_curve_is_not_identifiable() {
        // The brittle law's saturated range: 1319 ± 7 at both ends.
        let flat = identifiability(&[1319.0, 1322.0, 1318.0], &[49.0, 49.0, 49.0], 3.0);
        assert!(!flat.identifiable);
        assert!((flat.noise - 7.0).abs() < 1e-12);
        let rising = identifiability(&[1986.0, 3000.0, 4631.0], &[300.0f64.powi(2); 3], 3.0);
        assert!(rising.identifiable, "{rising:?}");
        assert!((rising.ratio - 2645.0 / 300.0).abs() < 1e-9);
    }

    fn curve_params(final_strain: f64) -> GfParams {
        typed_params(
            "gf_calibration",
            &serde_json::from_value::<Map<String, Json>>(json!({
                "curve": "c.csv", "curve_kind": "stress_strain", "x_column": "strain",
                "y_column": "stress", "x_unit": "1", "y_unit": "Pa", "curve_thickness": null,
                "final_strain": final_strain, "gf_low": 5.0, "gf_high": 80.0, "samples": 4,
                "packings": 3, "seed_offset": 1000, "identifiability_factor": 3.0,
                "method": "illinois", "gf_tolerance": 0.02, "f_tolerance": 0.002,
                "max_evaluations": 16, "specimen_column": null, "restarts": true
            }))
            .unwrap(),
        )
        .unwrap()
    }

    /// A twin's "experiment" that separated before final_strain (its run
    /// stopped fully broken) was refused as "beyond the curve's end",
    /// although its stress past the end is zero.
    #[test]
    fn a_curve_that_ends_separated_is_zero_past_its_end_and_one_that_does_not_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.csv");
        std::fs::write(&f, "strain,stress\n0,0\n1e-4,2e6\n3e-4,1e5\n5e-4,1.0\n").unwrap();
        let (e, s) = read_curve(&curve_params(8e-4), &f, 0.05, 0.05).unwrap();
        assert_eq!(e.last(), Some(&8e-4));
        assert_eq!(s.last(), Some(&0.0));
        assert_eq!(
            work_to(&e, &s, 8e-4),
            work_to(&e, &s, 5e-4) + 0.5 * 1.0 * 3e-4
        );
        std::fs::write(&f, "strain,stress\n0,0\n1e-4,2e6\n3e-4,1e5\n5e-4,1e4\n").unwrap();
        let err = read_curve(&curve_params(8e-4), &f, 0.05, 0.05)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`final_strain`") && err.contains("not separated"),
            "{err}"
        );
    }

    #[test]
    fn a_file_of_several_specimens_reads_one_curve_each_and_refuses_a_returning_id() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.csv");
        std::fs::write(
            &f,
            "specimen,strain,stress\n7,0,0\n7,1e-4,2e6\n7,2e-4,0\n3,0,0\n3,1e-4,4e6\n3,2e-4,0\n",
        )
        .unwrap();
        let mut p = curve_params(2e-4);
        p.specimen_column = Some("specimen".into());
        let curves = read_curves(&p, &f, 0.05, 0.05).unwrap();
        assert_eq!(curves.len(), 2);
        assert_eq!(curves[1], (vec![0.0, 1e-4, 2e-4], vec![0.0, 4e6, 0.0]));
        let x = Experiment::new(&curves, 2e-4);
        // triangles: ½ · 2e-4 · 2e6 = 200 and 400 J/m³
        assert!((x.works[0] - 200.0).abs() < 1e-9 && (x.works[1] - 400.0).abs() < 1e-9);
        assert!((x.a1 - 300.0).abs() < 1e-9);
        assert!((x.spread().unwrap() - 200f64.sqrt() * 10.0).abs() < 1e-9);
        std::fs::write(
            &f,
            "specimen,strain,stress\n7,0,0\n7,1e-4,2e6\n3,0,0\n3,1e-4,4e6\n7,2e-4,0\n",
        )
        .unwrap();
        let err = read_curves(&p, &f, 0.05, 0.05).unwrap_err().to_string();
        assert!(
            err.contains("row 6") && err.contains("`specimen`") && err.contains("one block"),
            "{err}"
        );
        // without specimen_column the file is one curve, and its strain
        // going back is the error
        p.specimen_column = None;
        let err = read_curves(&p, &f, 0.05, 0.05).unwrap_err().to_string();
        assert!(
            err.contains("row 4") && err.contains("does not increase"),
            "{err}"
        );
    }

    #[test]
    fn several_specimens_divide_the_experiments_scatter_by_root_m() {
        let one = Experiment {
            works: vec![100.0],
            a1: 100.0,
        };
        let (sx, f) = f_noise(10.0, 3, &one);
        assert_eq!(sx, 10.0);
        assert!((f - 10.0 * (4.0f64 / 3.0).sqrt()).abs() < 1e-12);
        // three specimens that scatter by 20: √(20²/3 + 10²/3)
        let wide = Experiment {
            works: vec![100.0, 120.0, 140.0],
            a1: 120.0,
        };
        let (sx, f) = f_noise(10.0, 3, &wide);
        assert!((sx - 20.0).abs() < 1e-12);
        assert!((f - (500.0f64 / 3.0).sqrt()).abs() < 1e-12);
        // three that agree too well: the model's scatter is the floor
        let close = Experiment {
            works: vec![100.0, 101.0, 102.0],
            a1: 101.0,
        };
        let (sx, f) = f_noise(10.0, 6, &close);
        assert_eq!(sx, 10.0);
        assert!((f - (100.0f64 / 3.0 + 100.0 / 6.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn bracket_finds_the_first_sign_change() {
        assert_eq!(
            bracket(&[1.0, 2.0, 3.0, 4.0], &[3.0, 1.0, -1.0, -2.0]),
            Some((1, 2))
        );
        assert_eq!(bracket(&[1.0, 2.0], &[1.0, 2.0]), None);
        assert_eq!(bracket(&[1.0, 2.0], &[0.0, 2.0]), Some((0, 1)));
    }
}
