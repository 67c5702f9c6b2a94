//! `gf_calibration` stage: G_f as the root of f(G_f) = A_1 − A_f (paper
//! section 4, NOTES section 3), every evaluation a cached dynamic
//! `compression_test` instance.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{read_parquet, Column, Table};
use crate::pipeline::stage::{typed_params, InputRef, Stage, StageContext, StageError};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GfParams {
    pub curve: String,
    pub curve_kind: String,
    pub x_column: String,
    pub y_column: String,
    pub x_unit: String,
    pub y_unit: String,
    /// m
    pub curve_thickness: Option<f64>,
    pub final_strain: f64,
    /// J/m²
    pub gf_low: f64,
    /// J/m²
    pub gf_high: f64,
    pub expand: usize,
    /// Interior points tried when the range's ends do not bracket a root.
    pub scan: usize,
    pub method: String,
    pub gf_tolerance: f64,
    pub f_tolerance: f64,
    pub max_evaluations: usize,
    pub noise_seed_offset: u64,
    pub noise_repeats: usize,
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

/// Read and validate the experimental curve; returns (strain, stress in Pa).
pub fn read_curve(
    p: &GfParams,
    path: &std::path::Path,
    width: f64,
    height: f64,
) -> Result<(Vec<f64>, Vec<f64>), StageError> {
    let path = &path.display().to_string();
    let table = if path.ends_with(".parquet") {
        read_parquet(std::path::Path::new(path))
            .map_err(|e| StageError::bad(format!("parameter `curve`: {e}")))?
            .0
    } else {
        super::packing::read_csv(path)?
    };
    let col = |n: &str, key: &str| {
        table
            .f64s(path, n)
            .map_err(|e| StageError::bad(format!("parameter `{key}`: {e}")))
    };
    let x = col(&p.x_column, "x_column")?;
    let y = col(&p.y_column, "y_column")?;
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
                k + 2,
                p.x_column,
                x[k],
                x[k - 1]
            )));
        }
    }
    let (strain, stress): (Vec<f64>, Vec<f64>) = match p.curve_kind.as_str() {
        "force_displacement" => {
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
        _ => {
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
    if p.final_strain > end + 1e-15 {
        return Err(StageError::bad(format!(
            "parameter `final_strain` = {} lies beyond the curve's end (strain {end})",
            p.final_strain
        )));
    }
    Ok((strain, stress))
}

struct Eval {
    gf: f64,
    a_model: f64,
    f: f64,
    wall_s: f64,
    cached: bool,
    role: &'static str,
    curve: (Vec<f64>, Vec<f64>),
}

pub struct GfCalibrationStage;

impl GfCalibrationStage {
    #[allow(clippy::too_many_arguments)]
    fn evaluate(
        &self,
        ctx: &StageContext,
        template: &InputRef,
        inputs: &BTreeMap<String, Vec<InputRef>>,
        gf: f64,
        final_strain: f64,
        a1: f64,
        role: &'static str,
    ) -> Result<Eval, StageError> {
        let mut params = template.params.clone();
        params.insert("fracture_energy".into(), json!(gf));
        params.insert("stop_drop".into(), json!(1e-6));
        params.insert("max_strain".into(), json!(final_strain));
        params.insert("unbreakable".into(), json!(false));
        let t0 = std::time::Instant::now();
        let (r, ran) = ctx.run_dynamic("compression_test", params, inputs.clone())?;
        let series = r.table("series")?;
        let e: Vec<f64> = series
            .f64s("series", "axial_strain")?
            .into_iter()
            .map(f64::abs)
            .collect();
        let s: Vec<f64> = series.f64s("series", "axial_stress")?;
        let reached = e.last().copied().unwrap_or(0.0);
        if reached + 1e-12 < final_strain * (1.0 - 1e-6) {
            return Err(StageError::failed(format!(
                "the model run at G_f = {gf} stopped at strain {reached} before final_strain {final_strain}"
            )));
        }
        let a_model = work_to(&e, &s, final_strain);
        Ok(Eval {
            gf,
            a_model,
            f: a1 - a_model,
            wall_s: t0.elapsed().as_secs_f64(),
            cached: !ran,
            role,
            curve: (e, s),
        })
    }
}

impl Stage for GfCalibrationStage {
    fn validate(&self, params: &Map<String, Json>) -> Result<(), StageError> {
        let p: GfParams = typed_params("gf_calibration", params)?;
        if p.gf_low >= p.gf_high {
            return Err(StageError::bad(format!(
                "the G_f range is empty or inverted: gf_low = {} must be below gf_high = {}",
                p.gf_low, p.gf_high
            )));
        }
        // Every evaluation is a compression run in the store: the scan can
        // never need more runs than max_evaluations allows.
        if p.scan + 2 > p.max_evaluations {
            return Err(StageError::bad(format!(
                "parameter `scan` = {} needs {} evaluations (two ends and the interior points), more than `max_evaluations` = {}",
                p.scan,
                p.scan + 2,
                p.max_evaluations
            )));
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: GfParams = ctx.typed()?;
        let template = ctx.input("template")?;
        let width = template.summary_f64("width").unwrap_or(f64::NAN);
        let height = template.summary_f64("height").unwrap_or(f64::NAN);
        let (xs, ys) = read_curve(&p, &ctx.path(&p.curve), width, height)?;
        let a1 = work_to(&xs, &ys, p.final_strain);
        // The template's own inputs (packing, α fit), by key.
        let mut inputs = BTreeMap::new();
        for (name, keys) in &template.input_keys {
            let refs = keys
                .iter()
                .map(|k| ctx.instance(k))
                .collect::<Result<Vec<_>, _>>()?;
            inputs.insert(name.clone(), refs);
        }
        let mut evals: Vec<Eval> = Vec::new();
        let run = |gf: f64, role: &'static str, evals: &mut Vec<Eval>| -> Result<f64, StageError> {
            if evals.len() >= p.max_evaluations {
                return Err(StageError::failed(format!(
                    "no convergence within max_evaluations = {}",
                    p.max_evaluations
                )));
            }
            ctx.progress(
                evals.len() as u64,
                p.max_evaluations as u64,
                &format!("G_f = {gf:.4}"),
            );
            let e = self.evaluate(ctx, template, &inputs, gf, p.final_strain, a1, role)?;
            let f = e.f;
            evals.push(e);
            Ok(f)
        };
        // Bracket a sign change: the ends, then `scan` interior points
        // (geometric spacing: G_f > 0; linear from a zero lower end), then
        // doubling the range outward. A_f(G_f) is noisy where breakage is
        // chaotic, so f can dip across zero between two ends of one sign.
        let same_sign = |a: f64, b: f64| a.signum() == b.signum() && a != 0.0 && b != 0.0;
        let (mut lo, mut hi) = (p.gf_low, p.gf_high);
        let mut flo = run(lo, "bracket", &mut evals)?;
        let mut fhi = run(hi, "bracket", &mut evals)?;
        if same_sign(flo, fhi) && p.scan > 0 {
            let mut prev = (lo, flo);
            for k in 1..=p.scan {
                let t = k as f64 / (p.scan + 1) as f64;
                let g = if lo > 0.0 {
                    lo * (hi / lo).powf(t)
                } else {
                    lo + (hi - lo) * t
                };
                let fg = run(g, "scan", &mut evals)?;
                if !same_sign(prev.1, fg) {
                    (lo, flo, hi, fhi) = (prev.0, prev.1, g, fg);
                    break;
                }
                prev = (g, fg);
            }
        }
        let mut k = 0;
        while same_sign(flo, fhi) {
            if k >= p.expand {
                let seen: Vec<String> = evals
                    .iter()
                    .map(|e| format!("f({:.4}) = {:.6e}", e.gf, e.f))
                    .collect();
                return Err(StageError::failed(format!(
                    "no sign change of f = A_1 − A_f in G_f ∈ [{lo}, {hi}] after {} interior points and {} expansions (A_1 = {a1:.6e} J/m³); values seen: {}; widen gf_low/gf_high, raise `scan`, or check that the model can reach the experiment's work",
                    p.scan,
                    p.expand,
                    seen.join(", ")
                )));
            }
            // Double the range outward (geometrically: G_f > 0).
            lo *= 0.5;
            hi *= 2.0;
            flo = run(lo, "bracket", &mut evals)?;
            fhi = run(hi, "bracket", &mut evals)?;
            k += 1;
        }
        let initial_bracket = (lo, hi);
        // Safeguarded root finding.
        let mut side = 0i32;
        let mut root = if flo.abs() < fhi.abs() {
            (lo, flo)
        } else {
            (hi, fhi)
        };
        loop {
            if (hi - lo) <= p.gf_tolerance * root.0.abs().max(1e-12)
                || root.1.abs() <= p.f_tolerance * a1.abs()
            {
                break;
            }
            let mid = if p.method == "illinois" {
                let m = (lo * fhi - hi * flo) / (fhi - flo);
                if m.is_finite() && m > lo && m < hi {
                    m
                } else {
                    0.5 * (lo + hi)
                }
            } else {
                0.5 * (lo + hi)
            };
            let fm = run(mid, "iterate", &mut evals)?;
            root = (mid, fm);
            if fm == 0.0 {
                lo = mid;
                hi = mid;
                break;
            }
            if fm.signum() == flo.signum() {
                lo = mid;
                flo = fm;
                if side == -1 && p.method == "illinois" {
                    fhi *= 0.5;
                }
                side = -1;
            } else {
                hi = mid;
                fhi = fm;
                if side == 1 && p.method == "illinois" {
                    flo *= 0.5;
                }
                side = 1;
            }
        }
        let iterations = evals.len();
        // The root: of the final bracket's ends (both evaluated), the one
        // with the smaller |f| (Illinois' halved f values are not used here).
        if let Some(e) = evals
            .iter()
            .filter(|e| e.gf == lo || e.gf == hi)
            .min_by(|a, b| a.f.abs().total_cmp(&b.f.abs()))
        {
            root = (e.gf, e.f);
        }
        // Monotonicity of A_f over the evaluated G_f.
        let mut pts: Vec<(f64, f64)> = evals.iter().map(|e| (e.gf, e.a_model)).collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let inc = pts.windows(2).all(|w| w[1].1 >= w[0].1);
        let dec = pts.windows(2).all(|w| w[1].1 <= w[0].1);
        let monotone = if inc {
            "increasing"
        } else if dec {
            "decreasing"
        } else {
            "not monotone"
        };
        // Noise of f: one more run at the root on the packing with another seed.
        // Noise of f: repeats at the root on packings with shifted seeds;
        // f_noise is the standard deviation of f over the root run and the
        // repeats (one sample per packing).
        let mut f_noise = Json::Null;
        if p.noise_seed_offset > 0 && p.noise_repeats > 0 {
            if let Some(pk) = inputs.get("packing").and_then(|v| v.first()).cloned() {
                let mut fs = vec![root.1];
                for k in 1..=p.noise_repeats as u64 {
                    let mut pp = pk.params.clone();
                    let seed = pp.get("seed").and_then(Json::as_u64).unwrap_or(1)
                        + k * p.noise_seed_offset;
                    pp.insert("seed".into(), json!(seed));
                    let (pk2, _) = ctx.run_dynamic("packing", pp, BTreeMap::new())?;
                    let mut in2 = inputs.clone();
                    in2.insert("packing".into(), vec![pk2]);
                    let e =
                        self.evaluate(ctx, template, &in2, root.0, p.final_strain, a1, "noise")?;
                    fs.push(e.f);
                    evals.push(e);
                }
                let mean = fs.iter().sum::<f64>() / fs.len() as f64;
                let var =
                    fs.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / (fs.len() - 1) as f64;
                f_noise = json!(var.sqrt());
            }
        }
        let best = evals[..iterations].iter().find(|e| e.gf == root.0).unwrap();
        // Times and cache hits depend on the run and the store's history,
        // not on the key: the manifest's telemetry, one entry per history row.
        ctx.record_telemetry(
            "evaluation_wall_s",
            json!(evals.iter().map(|e| e.wall_s).collect::<Vec<_>>()),
        );
        ctx.record_telemetry(
            "evaluation_cached",
            json!(evals.iter().map(|e| e.cached).collect::<Vec<_>>()),
        );
        ctx.write_table(
            "history",
            &Table::new()
                .with("iteration", Column::U32((0..evals.len() as u32).collect()))
                .with("gf", Column::F64(evals.iter().map(|e| e.gf).collect()))
                .with(
                    "a_model",
                    Column::F64(evals.iter().map(|e| e.a_model).collect()),
                )
                .with("f", Column::F64(evals.iter().map(|e| e.f).collect()))
                .with(
                    "role",
                    Column::Str(evals.iter().map(|e| e.role.to_string()).collect()),
                ),
        )?;
        ctx.write_table(
            "model_curve",
            &Table::new()
                .with("axial_strain", Column::F64(best.curve.0.clone()))
                .with("axial_stress", Column::F64(best.curve.1.clone())),
        )?;
        ctx.write_table(
            "experiment_curve",
            &Table::new()
                .with("axial_strain", Column::F64(xs.clone()))
                .with("axial_stress", Column::F64(ys.clone())),
        )?;
        let mut m = Map::new();
        m.insert("gf".into(), json!(root.0));
        m.insert("evaluations".into(), json!(iterations));
        m.insert(
            "evaluations_run".into(),
            json!(evals[..iterations].iter().filter(|e| !e.cached).count()),
        );
        m.insert(
            "evaluations_cached".into(),
            json!(evals[..iterations].iter().filter(|e| e.cached).count()),
        );
        m.insert("f_at_root".into(), json!(root.1));
        m.insert("f_at_root_relative".into(), json!(root.1 / a1));
        m.insert("bracket_low".into(), json!(lo));
        m.insert("bracket_high".into(), json!(hi));
        m.insert(
            "initial_bracket".into(),
            json!([initial_bracket.0, initial_bracket.1]),
        );
        m.insert("final_bracket".into(), json!([lo, hi]));
        m.insert("a_1".into(), json!(a1));
        m.insert("a_model_at_root".into(), json!(best.a_model));
        m.insert("method".into(), json!(p.method));
        m.insert("monotonicity".into(), json!(monotone));
        m.insert("f_noise".into(), f_noise);
        m.insert("integration".into(), json!("trapezoid rule on the recorded series, linear interpolation at final_strain; work per unit volume ∫σ dε"));
        Ok(m)
    }
}
