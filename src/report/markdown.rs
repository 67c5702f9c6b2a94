//! `REPORT.md`: provenance, the paper-versus-bpmcal table (every number
//! linked to the artifact and key that produced it), the candidate laws, the
//! per-case L_p/L_e table and the figures.

use std::fmt::Write as _;
use std::path::Path;

use super::plots::{Fig, Packings, PAPER_A, PAPER_ALPHA_C, PAPER_B};
use super::{group_by, Ctx, Found};

const NOT_IN: &str = "not in this pipeline";

/// `v` with `sig` significant digits (scientific outside [1e-3, 1e6)).
pub(crate) fn num(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{:.*e}", sig.saturating_sub(1), v);
    }
    let digits = sig as i32 - 1 - a.log10().floor() as i32;
    format!("{:.*}", digits.max(0) as usize, v)
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{} %", num(100.0 * v, 3))
    } else {
        "–".into()
    }
}

/// Escape a cell for a Markdown table.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

struct Row {
    quantity: String,
    paper: String,
    value: String,
    source: String,
}

/// The link text and target naming instance, stage, key and summary key.
fn src_summary(ctx: &Ctx, i: usize, keys: &[&str]) -> String {
    let r = &ctx.reports[i];
    let kp = r
        .key
        .as_deref()
        .map(|k| &k[..12.min(k.len())])
        .unwrap_or("-");
    let ks: Vec<String> = keys.iter().map(|k| format!("`{k}`")).collect();
    let target = ctx
        .manifest_path(i)
        .map(|p| ctx.link(&p))
        .unwrap_or_default();
    format!(
        "[`{}` · {} · key `{kp}` · summary {}]({})",
        r.instance,
        r.uses,
        ks.join(", "),
        target
    )
}

fn src_output(ctx: &Ctx, i: usize, output: &str, columns: &str) -> String {
    let r = &ctx.reports[i];
    let kp = r
        .key
        .as_deref()
        .map(|k| &k[..12.min(k.len())])
        .unwrap_or("-");
    let target = r
        .outputs
        .get(output)
        .map(|p| ctx.link(Path::new(p)))
        .unwrap_or_default();
    format!(
        "[`{}` · {} · key `{kp}` · output `{output}` {columns}]({})",
        r.instance, r.uses, target
    )
}

/// A row from one instance's summary; `value` formats what it found.
fn summary_row(
    ctx: &Ctx,
    found: &Found,
    stage: &str,
    quantity: &str,
    paper: &str,
    keys: &[&str],
    value: impl Fn(usize) -> Option<String>,
) -> Row {
    let (value, source) = match found {
        Found::Absent => (format!("{NOT_IN} (no `{stage}` stage)"), String::new()),
        Found::Failed(m) => (format!("failed: {m}"), String::new()),
        Found::Ok(i) => match value(*i) {
            Some(v) => (v, src_summary(ctx, *i, keys)),
            None => (
                format!("not in the summary of `{}`", ctx.reports[*i].instance),
                src_summary(ctx, *i, keys),
            ),
        },
    };
    Row {
        quantity: quantity.into(),
        paper: paper.into(),
        value,
        source,
    }
}

fn table(out: &mut String, head: &[&str], rows: &[Vec<String>]) {
    let head: Vec<String> = head.iter().map(|h| cell(h)).collect();
    let _ = writeln!(out, "| {} |", head.join(" | "));
    let _ = writeln!(out, "|{}", head.iter().map(|_| "---|").collect::<String>());
    for r in rows {
        let cells: Vec<String> = r.iter().map(|c| cell(c)).collect();
        let _ = writeln!(out, "| {} |", cells.join(" | "));
    }
    out.push('\n');
}

/// Where a row of the paper-versus-bpmcal table reads its value.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    /// Every FEM reference, the α fit's own first; `describe`: the quantity
    /// names the instance, its plane and bottom.
    EachFem {
        describe: bool,
    },
    AlphaFit,
    GfCalibration,
    /// The compression test behind the fracture statistics (else the first).
    Compression,
    FractureStatistics,
}

impl Source {
    /// The stage type (named when the pipeline has none).
    fn stage(self) -> &'static str {
        match self {
            Source::EachFem { .. } => "fem_reference",
            Source::AlphaFit => "alpha_fit",
            Source::GfCalibration => "gf_calibration",
            Source::Compression => "compression_test",
            Source::FractureStatistics => "fracture_statistics",
        }
    }

    /// The instance a single-instance source reads.
    fn found(self, ctx: &Ctx) -> Found {
        match self {
            Source::EachFem { .. } => ctx.fem(),
            Source::AlphaFit => ctx.alpha(),
            Source::GfCalibration => ctx.gf(),
            Source::Compression => ctx.compression(),
            Source::FractureStatistics => ctx.fracture(),
        }
    }
}

/// What the paper reports for a quantity.
#[derive(Debug, Clone, Copy)]
enum Paper {
    /// As stated.
    Text(&'static str),
    /// A published constant followed by its unit (`""`: none).
    Value(f64, &'static str),
    /// α at N_c = 5 by the published law.
    AlphaAtNc5,
    /// A value and, for the α fit's own FEM reference only, the mesh.
    WithMesh(&'static str, &'static str),
}

impl Paper {
    /// The table cell; `first`: the row of the α fit's FEM reference.
    fn cell(self, first: bool) -> String {
        match self {
            Paper::Text(t) => t.to_string(),
            Paper::Value(v, unit) => format!("{v}{unit}"),
            Paper::AlphaAtNc5 => format!("≈ 1.0 ({})", num(PAPER_ALPHA_C * 5f64.powf(-PAPER_B), 3)),
            Paper::WithMesh(v, mesh) if first => format!("{v} ({mesh})"),
            Paper::WithMesh(v, _) => v.to_string(),
        }
    }
}

/// How bpmcal's value is shown.
#[derive(Clone, Copy)]
enum Shown {
    /// The first key's number with this many significant digits.
    Num(usize),
    /// The first key's number as a percentage.
    Pct,
    /// Formatted from the instance's summary (None: the value is missing).
    With(fn(&Ctx, usize) -> Option<String>),
}

/// One row of the paper-versus-bpmcal table.
struct Comparison {
    source: Source,
    quantity: &'static str,
    paper: Paper,
    /// The summary keys the source link names (the first is the value's).
    keys: &'static [&'static str],
    shown: Shown,
}

/// The paper-versus-bpmcal table, in order: the quantities, the paper's
/// values (section 2 for the FEM energy and α, section 4 for G_f, sections 5
/// and 6 for the compression test and the fracture statistics) and where
/// bpmcal's values come from.
const COMPARISONS: [Comparison; 18] = [
    Comparison {
        source: Source::EachFem { describe: true },
        quantity: "FEM energy L_e, specimen",
        paper: Paper::WithMesh("0.151 N·m", "91 612 triangles"),
        keys: &["energy_sample", "energy_sample_extrapolated", "triangles"],
        shown: Shown::With(fem_energy),
    },
    Comparison {
        source: Source::EachFem { describe: false },
        quantity: "FEM energy, specimen + plates",
        paper: Paper::Text("–"),
        keys: &["energy_total"],
        shown: Shown::With(fem_energy_total),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "fit L_p = a·N_c^−b: a",
        paper: Paper::Value(PAPER_A, " N·m"),
        keys: &["a", "se_a"],
        shown: Shown::With(fit_a),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "fit exponent b",
        paper: Paper::Value(PAPER_B, ""),
        keys: &["b", "se_b"],
        shown: Shown::With(fit_b),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "fit correlation R",
        paper: Paper::Text("0.967"),
        keys: &["r"],
        shown: Shown::Num(4),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "α(N_c) = c·N_c^−b: coefficient c",
        paper: Paper::Value(PAPER_ALPHA_C, ""),
        keys: &["alpha_c"],
        shown: Shown::Num(4),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "N_c at α = 1",
        paper: Paper::Text("≈ 5.03 (paper: 5)"),
        keys: &["nc_at_alpha_1"],
        shown: Shown::Num(4),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "α(5)",
        paper: Paper::AlphaAtNc5,
        keys: &["alpha_at_nc_5"],
        shown: Shown::Num(4),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "worst |L_p/L_e − 1| after calibration, paper's law, all packings",
        paper: Paper::Text("within 5 % (one law for every case)"),
        keys: &["worst_calibrated_deviation"],
        shown: Shown::Pct,
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "the same, single-size random packings N ≥ 2000, φ ≥ 0.9",
        paper: Paper::Text("–"),
        keys: &["worst_calibrated_deviation_subset", "subset_packings"],
        shown: Shown::With(subset_deviation),
    },
    Comparison {
        source: Source::AlphaFit,
        quantity: "best predictor (leave-one-out) and its worst deviation",
        paper: Paper::Text("power law in N_c"),
        keys: &["best_predictor", "worst_deviation_best"],
        shown: Shown::With(best_predictor),
    },
    Comparison {
        source: Source::GfCalibration,
        quantity: "fracture energy G_f (root of f = A_1 − A_f)",
        paper: Paper::Text("– (method only)"),
        keys: &[
            "gf",
            "gf_std",
            "f_noise",
            "bracket_low",
            "bracket_high",
            "evaluations",
        ],
        shown: Shown::With(fracture_energy),
    },
    Comparison {
        source: Source::Compression,
        quantity: "peak axial stress (strain at the peak)",
        paper: Paper::Text("fig. 5 (not stated)"),
        keys: &["peak_stress", "peak_strain"],
        shown: Shown::With(peak_stress),
    },
    Comparison {
        source: Source::FractureStatistics,
        quantity: "state of the fracture statistics (axial strain)",
        paper: Paper::Text("258 µε post-peak (P1)"),
        keys: &["state_strain"],
        shown: Shown::With(state_strain),
    },
    Comparison {
        source: Source::FractureStatistics,
        quantity: "fracture degree D (tension, shear)",
        paper: Paper::Text("4.2 %"),
        keys: &[
            "fracture_degree",
            "fracture_degree_tension",
            "fracture_degree_shear",
        ],
        shown: Shown::With(fracture_degree),
    },
    Comparison {
        source: Source::FractureStatistics,
        quantity: "fracture gradient DD = (DD_x, DD_y), eq 15",
        paper: Paper::Text("(7.53, 7.69) 1/m²"),
        keys: &["dd_x", "dd_y"],
        shown: Shown::With(fracture_gradient),
    },
    Comparison {
        source: Source::FractureStatistics,
        quantity: "fracture direction nDD = (nDD_x, nDD_y), eq 16 (its angle)",
        paper: Paper::Text("(0.44, 0.90) (63.9°)"),
        keys: &["ndd_x", "ndd_y"],
        shown: Shown::With(fracture_direction),
    },
    Comparison {
        source: Source::FractureStatistics,
        quantity: "crack angle to the x axis (covariance of broken contacts; anisotropy)",
        paper: Paper::Text("64° or 116° (from nDD)"),
        keys: &["crack_angle_deg", "anisotropy"],
        shown: Shown::With(crack_angle),
    },
];

/// The paper-versus-bpmcal rows: the FEM rows for every FEM reference, then
/// the others, as [`COMPARISONS`] lists them.
fn comparison_rows(ctx: &Ctx) -> Vec<Row> {
    let each_fem = |c: &&Comparison| matches!(c.source, Source::EachFem { .. });
    let mut rows = Vec::new();
    for (k, f) in fem_instances(ctx).iter().enumerate() {
        for c in COMPARISONS.iter().filter(each_fem) {
            rows.push(comparison_row(ctx, c, f, k == 0));
        }
    }
    for c in COMPARISONS.iter().filter(|c| !each_fem(c)) {
        rows.push(comparison_row(ctx, c, &c.source.found(ctx), false));
    }
    rows
}

/// The FEM references: the α fit's first, then any other FEM instance.
fn fem_instances(ctx: &Ctx) -> Vec<Found> {
    let fem = ctx.fem();
    let mut fems = vec![fem.clone()];
    for k in ctx.all_of("fem_reference") {
        if !matches!(fem, Found::Ok(f) if f == k) {
            fems.push(ctx.classify(k));
        }
    }
    fems
}

/// One row of the table from `found`; `first`: the α fit's FEM reference.
fn comparison_row(ctx: &Ctx, c: &Comparison, found: &Found, first: bool) -> Row {
    let quantity = match (c.source, found) {
        (Source::EachFem { describe: true }, Found::Ok(i)) => {
            let p = &ctx.plan.instances[*i].params;
            let s = |k: &str| p.get(k).and_then(|v| v.as_str()).unwrap_or("?").to_string();
            format!(
                "{} (`{}`: plane {}, bottom {})",
                c.quantity,
                ctx.reports[*i].instance,
                s("plane"),
                s("bottom")
            )
        }
        _ => c.quantity.to_string(),
    };
    let key = c.keys[0];
    summary_row(
        ctx,
        found,
        c.source.stage(),
        &quantity,
        &c.paper.cell(first),
        c.keys,
        |i| match c.shown {
            Shown::Num(sig) => ctx.num(i, key).map(|v| num(v, sig)),
            Shown::Pct => ctx.num(i, key).map(pct),
            Shown::With(f) => f(ctx, i),
        },
    )
}

/// FEM energy of the specimen, extrapolated value and mesh size.
fn fem_energy(ctx: &Ctx, i: usize) -> Option<String> {
    let e = ctx.num(i, "energy_sample")?;
    let mut s = format!("{} N·m", num(e, 5));
    if let Some(x) = ctx.num(i, "energy_sample_extrapolated") {
        let _ = write!(s, " (extrapolated {})", num(x, 5));
    }
    if let Some(t) = ctx.num(i, "triangles") {
        let _ = write!(s, ", {t:.0} triangles");
    }
    Some(s)
}

/// FEM energy of the specimen and the plates.
fn fem_energy_total(ctx: &Ctx, i: usize) -> Option<String> {
    ctx.num(i, "energy_total")
        .map(|e| format!("{} N·m", num(e, 5)))
}

/// The fit's coefficient a with its standard error.
fn fit_a(ctx: &Ctx, i: usize) -> Option<String> {
    let a = ctx.num(i, "a")?;
    Some(match ctx.num(i, "se_a") {
        Some(s) => format!("{} N·m (± {})", num(a, 4), num(s, 2)),
        None => format!("{} N·m", num(a, 4)),
    })
}

/// The fit's exponent b with its standard error.
fn fit_b(ctx: &Ctx, i: usize) -> Option<String> {
    let b = ctx.num(i, "b")?;
    Some(match ctx.num(i, "se_b") {
        Some(s) => format!("{} (± {})", num(b, 4), num(s, 2)),
        None => num(b, 4),
    })
}

/// The worst calibrated deviation over the validated subset and its size.
fn subset_deviation(ctx: &Ctx, i: usize) -> Option<String> {
    let v = ctx.num(i, "worst_calibrated_deviation_subset")?;
    Some(match ctx.num(i, "subset_packings") {
        Some(k) => format!("{} ({k:.0} packings)", pct(v)),
        None => pct(v),
    })
}

/// The best leave-one-out predictor and its worst deviation.
fn best_predictor(ctx: &Ctx, i: usize) -> Option<String> {
    let name = ctx.text(i, "best_predictor")?;
    Some(format!(
        "{name}: {}",
        pct(ctx.num(i, "worst_deviation_best").unwrap_or(f64::NAN))
    ))
}

/// G_f with its uncertainty, runs, noise, bracket and evaluations.
fn fracture_energy(ctx: &Ctx, i: usize) -> Option<String> {
    let n = |k: &str| ctx.num(i, k);
    let g = n("gf")?;
    let mut s = format!("{} J/m²", num(g, 4));
    if let Some(sd) = n("gf_std") {
        let _ = write!(s, " ± {} (1σ)", num(sd, 2));
    }
    if let Some(runs) = n("dem_runs") {
        let _ = write!(s, ", {runs:.0} DEM runs");
    }
    if let Some(z) = n("f_noise") {
        let _ = write!(s, ", noise of f {} J/m³", num(z, 3));
        if let Some(a1) = n("a_1") {
            let _ = write!(s, " ({} of A_1)", pct(z / a1));
        }
    }
    if let (Some(a), Some(b)) = (n("bracket_low"), n("bracket_high")) {
        let _ = write!(s, "; bracket [{}, {}]", num(a, 3), num(b, 3));
    }
    if let Some(e) = n("evaluations") {
        let _ = write!(s, "; {e:.0} evaluations");
    }
    Some(s)
}

/// Peak axial stress in MPa and the strain at the peak in µε.
fn peak_stress(ctx: &Ctx, i: usize) -> Option<String> {
    let s = ctx.num(i, "peak_stress")?;
    let e = ctx.num(i, "peak_strain").unwrap_or(f64::NAN);
    Some(format!(
        "{} MPa (at {} µε)",
        num(s * 1e-6, 4),
        num(e * 1e6, 4)
    ))
}

/// The axial strain of the fracture statistics' state in µε.
fn state_strain(ctx: &Ctx, i: usize) -> Option<String> {
    ctx.num(i, "state_strain")
        .map(|s| format!("{} µε", num(s * 1e6, 4)))
}

/// Fracture degree D with its tension and shear parts.
fn fracture_degree(ctx: &Ctx, i: usize) -> Option<String> {
    let d = ctx.num(i, "fracture_degree")?;
    Some(format!(
        "{} ({}, {})",
        pct(d),
        pct(ctx.num(i, "fracture_degree_tension").unwrap_or(f64::NAN)),
        pct(ctx.num(i, "fracture_degree_shear").unwrap_or(f64::NAN))
    ))
}

/// The fracture gradient DD (eq 15).
fn fracture_gradient(ctx: &Ctx, i: usize) -> Option<String> {
    Some(format!(
        "({}, {}) 1/m²",
        num(ctx.num(i, "dd_x")?, 4),
        num(ctx.num(i, "dd_y")?, 4)
    ))
}

/// The fracture direction nDD (eq 16) and its angle.
fn fracture_direction(ctx: &Ctx, i: usize) -> Option<String> {
    let (x, y) = (ctx.num(i, "ndd_x")?, ctx.num(i, "ndd_y")?);
    Some(format!(
        "({}, {}) ({}°)",
        num(x, 4),
        num(y, 4),
        num(y.atan2(x).to_degrees(), 3)
    ))
}

/// The crack angle to the x axis with the anisotropy.
fn crack_angle(ctx: &Ctx, i: usize) -> Option<String> {
    let a = ctx.num(i, "crack_angle_deg")?;
    Some(match ctx.num(i, "anisotropy") {
        Some(s) => format!("{}° (anisotropy {})", num(a, 4), num(s, 3)),
        None => format!("{}°", num(a, 4)),
    })
}

/// Per-case L_p/L_e rows from the α fit's `packings`.
fn per_case(p: &Packings) -> Vec<Vec<String>> {
    let ratio = p.ratio_paper_or_predicted();
    let worst = |rows: &[usize], v: &[f64]| {
        rows.iter()
            .map(|&r| v[r])
            .filter(|x| x.is_finite())
            .map(|x| (x - 1.0).abs())
            .fold(f64::NAN, f64::max)
    };
    let span = |rows: &[usize], v: &[f64], f: &dyn Fn(f64) -> String| {
        let it = rows.iter().map(|&r| v[r]).filter(|x| x.is_finite());
        let lo = it.clone().fold(f64::INFINITY, f64::min);
        let hi = it.fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            "–".into()
        } else if f(lo) == f(hi) {
            f(lo)
        } else {
            format!("{} … {}", f(lo), f(hi))
        }
    };
    let range = |rows: &[usize], v: &[f64]| span(rows, v, &|x| num(x, 4));
    group_by(&p.case)
        .into_iter()
        .map(|(case, rows)| {
            vec![
                format!("`{case}`"),
                rows.len().to_string(),
                span(&rows, &p.particles, &|x| format!("{x:.0}")),
                range(&rows, &p.nc),
                range(&rows, &p.alpha_exact),
                range(&rows, &ratio),
                pct(worst(&rows, &ratio)),
                pct(worst(&rows, &p.ratio_best)),
                rows.iter().filter(|&&r| p.in_subset[r]).count().to_string(),
            ]
        })
        .collect()
}

fn per_packing(p: &Packings) -> Vec<Vec<String>> {
    (0..p.instance.len())
        .map(|r| {
            vec![
                format!("`{}`", p.instance[r]),
                format!("`{}`", p.case[r]),
                format!("{:.0}", p.particles[r]),
                num(p.nc[r], 4),
                num(p.lp[r], 4),
                num(p.alpha_exact[r], 4),
                num(p.ratio_paper[r], 4),
                num(p.ratio_best[r], 4),
                if p.in_subset[r] { "yes" } else { "no" }.into(),
            ]
        })
        .collect()
}

/// "Does the calibration calibrate": for every compression instance, the
/// modulus the calibrated model measures against the target of its
/// calibration, and the model's Poisson's ratio beside ν's in-plane value.
fn calibration_check(ctx: &Ctx, s: &mut String) {
    s.push_str("## Calibration check\n\n");
    let all = ctx.all_of("compression_test");
    if all.is_empty() {
        let _ = writeln!(s, "{NOT_IN} (no `compression_test` stage).\n");
        return;
    }
    let gpa = |v: Option<f64>| v.map(|x| num(x * 1e-9, 4)).unwrap_or_else(|| "–".into());
    let rows: Vec<Vec<String>> = all
        .iter()
        .map(|&i| {
            let r = &ctx.reports[i];
            if !matches!(ctx.classify(i), Found::Ok(_)) {
                return vec![
                    format!("`{}`", r.instance),
                    format!("no result: {}", r.reason.as_deref().unwrap_or("not run")),
                ];
            }
            let n = |k: &str| ctx.num(i, k);
            vec![
                format!("`{}`", r.instance),
                format!(
                    "{} ({})",
                    n("alpha").map(|a| num(a, 4)).unwrap_or_else(|| "–".into()),
                    ctx.text(i, "alpha_source").unwrap_or_default()
                ),
                ctx.text(i, "calibration_plane").unwrap_or_default(),
                gpa(n("target_modulus")),
                gpa(n("youngs_modulus")),
                n("modulus_error").map(pct).unwrap_or_else(|| "–".into()),
                n("target_poisson_ratio")
                    .map(|v| num(v, 3))
                    .unwrap_or_else(|| "–".into()),
                n("poisson_ratio")
                    .map(|v| num(v, 3))
                    .unwrap_or_else(|| "–".into()),
                match ctx.text(i, "warning") {
                    Some(w) => w,
                    None => format!(
                        "yes (overstress {}, K/W {})",
                        n("dynamic_overstress")
                            .map(pct)
                            .unwrap_or_else(|| "–".into()),
                        n("kinetic_energy_ratio")
                            .map(pct)
                            .unwrap_or_else(|| "–".into())
                    ),
                },
                src_summary(
                    ctx,
                    i,
                    &["youngs_modulus", "target_modulus", "modulus_error"],
                ),
            ]
        })
        .collect();
    table(
        s,
        &[
            "compression instance",
            "α (source)",
            "calibration",
            "target E (GPa)",
            "model E (GPa)",
            "modulus error",
            "target in-plane ν",
            "model ν",
            "quasi-static",
            "source",
        ],
        &rows,
    );
    s.push_str("The target modulus is what the α calibration makes the specimen's strain energy equal to: E/(1−ν²) for a plane-strain calibration (a laterally free specimen under uniaxial in-plane stress), E for plane stress. The model's E is the slope of axial stress against axial strain over the elastic window of the compression test (after the platen ramp, up to half the peak stress). Energy equivalence calibrates E only: the model's in-plane Poisson's ratio is measured from the side particles and reported beside ν/(1−ν), not fitted (docs/method.md, sections 1.4 and 4.2).\n\n");
}

/// REPORT.md, its sections in order.
pub(crate) fn report(ctx: &Ctx, figs: &[Fig]) -> String {
    let mut s = String::new();
    header(ctx, &mut s);
    calibration_check(ctx, &mut s);
    paper_versus_bpmcal(ctx, &mut s);
    super::differences::why_bpmcal_differs(ctx, &mut s);
    lab_calibration(ctx, &mut s);
    candidate_laws(ctx, &mut s);
    lp_le_per_case(ctx, &mut s);
    figures(figs, &mut s);
    instances(ctx, &mut s);
    s
}

/// The title, the pipeline's doc and where the report comes from.
fn header(ctx: &Ctx, s: &mut String) {
    let plan = ctx.plan;
    let _ = writeln!(s, "# bpmcal report: pipeline `{}`\n", plan.name);
    if let Some(d) = &plan.doc {
        let _ = writeln!(s, "{}\n", d.trim());
    }
    let _ = writeln!(
        s,
        "Regenerated by `bpmcal report` (bpmcal {}) from the pipeline file `{}` and the store `{}`. Every bpmcal number below links to the artifact that produced it: the instance id, its stage type, the first 12 hex digits of its key and the summary key (the link opens the instance manifest) or the output and columns (the link opens the Parquet object). The paper is Li, Feng & Duan, \"Calibration method and thoughts on particle-model parameters in the failure evolution of brittle materials\".\n",
        env!("CARGO_PKG_VERSION"),
        plan.file,
        ctx.store.root.display()
    );
}

/// The "Paper versus bpmcal" section.
fn paper_versus_bpmcal(ctx: &Ctx, s: &mut String) {
    s.push_str("## Paper versus bpmcal\n\n");
    let rows: Vec<Vec<String>> = comparison_rows(ctx)
        .into_iter()
        .map(|r| vec![r.quantity, r.paper, r.value, r.source])
        .collect();
    table(s, &["quantity", "paper", "bpmcal", "source"], &rows);
    s.push_str("The literal DD and nDD (eqs 13–16) measure where the broken bonds lie, not how the cracks run (docs/method.md, section 5); the crack angle is the major axis of the area-weighted covariance of the broken contact points.\n\n");
}

/// The "Calibration to a lab sheet" section, when the pipeline has a
/// model calibration: per target, per unknown, the conflict and the cost.
fn lab_calibration(ctx: &Ctx, s: &mut String) {
    let i = match ctx.model_calibration() {
        Found::Absent => return,
        Found::Failed(m) => {
            let _ = writeln!(s, "## Calibration to a lab sheet\n\n{m}\n");
            return;
        }
        Found::Ok(i) => i,
    };
    s.push_str("## Calibration to a lab sheet\n\n");
    let n = |k: &str| ctx.num(i, k);
    let rows: Vec<Vec<String>> = [
        ("Young's modulus (in-plane)", "youngs_modulus", "Pa"),
        ("Poisson's ratio (in-plane)", "poisson_ratio", ""),
        ("UCS", "ucs", "Pa"),
        ("tensile strength", "tensile_strength", "Pa"),
    ]
    .iter()
    .filter_map(|&(what, key, unit)| {
        let target = n(&format!("{key}_target"))?;
        let achieved = n(&format!("{key}_achieved"))?;
        let std = n(&format!("{key}_achieved_std")).unwrap_or(f64::NAN);
        let error = n(&format!("{key}_error"))?;
        Some(vec![
            what.to_string(),
            format!("{} {unit}", num(target, 4)),
            format!("{} ± {} {unit}", num(achieved, 4), num(std, 2)),
            pct(error),
            src_summary(
                ctx,
                i,
                &[&format!("{key}_achieved"), &format!("{key}_error")],
            ),
        ])
    })
    .collect();
    table(
        s,
        &[
            "target",
            "value",
            "achieved (ensemble mean ± std)",
            "error",
            "source",
        ],
        &rows,
    );
    let unknowns: Vec<Vec<String>> = [
        ("α", "alpha", "alpha_std"),
        ("stiffness formula's ν", "nu", "nu_std"),
        (
            "bond tensile strength σ_b (Pa)",
            "tensile_strength",
            "tensile_strength_std",
        ),
        ("bond cohesion c (Pa)", "cohesion", "cohesion_std"),
        (
            "G_f of the softening bond (J/m²)",
            "fracture_energy",
            "fracture_energy_std",
        ),
    ]
    .iter()
    .filter_map(|&(what, key, std)| {
        let v = n(key)?;
        let sd = n(std).map_or("–".to_string(), |x| num(x, 2));
        Some(vec![
            what.to_string(),
            num(v, 4),
            sd,
            src_summary(ctx, i, &[key]),
        ])
    })
    .collect();
    table(
        s,
        &["micro-parameter", "calibrated", "std", "source"],
        &unknowns,
    );
    let converged = ctx.summary(i).get("converged").and_then(|v| v.as_bool());
    let _ = writeln!(
        s,
        "Converged: {}; {} evaluations, {} DEM runs ({} ran this time), {} static solves ({} ran), {} s.\n",
        converged.map_or("–".into(), |c| c.to_string()),
        n("evaluations").map_or("–".into(), |x| format!("{x:.0}")),
        n("dem_runs").map_or("–".into(), |x| format!("{x:.0}")),
        n("dem_runs_ran").map_or("–".into(), |x| format!("{x:.0}")),
        n("static_solves").map_or("–".into(), |x| format!("{x:.0}")),
        n("static_solves_ran").map_or("–".into(), |x| format!("{x:.0}")),
        n("wall_s").map_or("–".into(), |x| format!("{x:.1}")),
    );
    if let Some(c) = ctx.text(i, "conflict") {
        let _ = writeln!(s, "**Conflict:** {c}\n");
    }
    if let Some(u) = ctx.text(i, "unmet") {
        let _ = writeln!(s, "**Not met:** {u}\n");
    }
    if ctx
        .summary(i)
        .get("cohesion_ratio_identifiable")
        .and_then(|v| v.as_bool())
        == Some(false)
    {
        s.push_str("UCS/σ_t did not identify c/σ_b (its sampled range is within three of its standard errors): the closest sample was kept (docs/method.md, section 4.5).\n\n");
    }
}

/// The line saying why the α fit has nothing to show (absent or failed).
fn no_alpha_fit(found: &Found, s: &mut String) {
    match found {
        Found::Absent => {
            let _ = writeln!(s, "{NOT_IN} (no `alpha_fit` stage).\n");
        }
        Found::Failed(m) => {
            let _ = writeln!(s, "failed: {m}\n");
        }
        Found::Ok(_) => {}
    }
}

/// The "Candidate laws for α" section, from the α fit's `candidates`.
fn candidate_laws(ctx: &Ctx, s: &mut String) {
    s.push_str("## Candidate laws for α (leave-one-out)\n\n");
    let i = match ctx.alpha() {
        Found::Ok(i) => i,
        other => return no_alpha_fit(&other, s),
    };
    match ctx.table(i, "candidates") {
        Ok((t, path)) => {
            let got = (|| -> Result<Vec<Vec<String>>, String> {
                let e = |e: crate::artifact::TableError| e.to_string();
                let law = t.strs(&path, "law").map_err(e)?;
                let w = t.f64s(&path, "worst").map_err(e)?;
                let m = t.f64s(&path, "median").map_err(e)?;
                let c = t.strs(&path, "coefficients").unwrap_or_default();
                Ok((0..law.len())
                    .map(|k| {
                        vec![
                            format!("`{}`", law[k]),
                            pct(w[k]),
                            pct(m[k]),
                            c.get(k).cloned().unwrap_or_default(),
                        ]
                    })
                    .collect())
            })();
            match got {
                Ok(rows) => {
                    table(
                        s,
                        &[
                            "law",
                            "worst held-out |L_p/L_e − 1|",
                            "median",
                            "coefficients",
                        ],
                        &rows,
                    );
                    let _ = writeln!(
                        s,
                        "Source: {}.\n",
                        src_output(ctx, i, "candidates", "(law, worst, median)")
                    );
                }
                Err(e) => {
                    let _ = writeln!(s, "Unreadable: {e}\n");
                }
            }
        }
        Err(e) => {
            let _ = writeln!(s, "Unreadable: {e}\n");
        }
    }
}

/// The "L_p/L_e per case" section and every packing, from the α fit's
/// `packings`.
fn lp_le_per_case(ctx: &Ctx, s: &mut String) {
    s.push_str("## L_p/L_e per case\n\n");
    let i = match ctx.alpha() {
        Found::Ok(i) => i,
        other => return no_alpha_fit(&other, s),
    };
    let p = match Packings::read(ctx, i) {
        Ok(p) => p,
        Err(e) => {
            let _ = writeln!(s, "Unreadable: {e}\n");
            return;
        }
    };
    let after = if p.verified() {
        "rerun with the paper's law"
    } else {
        "paper's law, predicted (no reruns)"
    };
    table(
        s,
        &[
            "case",
            "packings",
            "particles",
            "N_c",
            "L_p/L_e at α = 1",
            &format!("L_p/L_e {after}"),
            "worst |dev|, paper's law",
            "worst |dev|, best law",
            "in validated subset",
        ],
        &per_case(&p),
    );
    let _ = writeln!(
        s,
        "Source: {}.\n",
        src_output(
            ctx,
            i,
            "packings",
            "(case, coordination_number, alpha_exact, calibrated_ratio_paper, calibrated_ratio_best)"
        )
    );
    s.push_str("<details><summary>Every packing</summary>\n\n");
    table(
        s,
        &[
            "packing",
            "case",
            "N",
            "N_c",
            "L_p (J/m)",
            "α = L_p/L_e",
            "L_p/L_e, paper's law",
            "L_p/L_e, best law",
            "subset",
        ],
        &per_packing(&p),
    );
    s.push_str("</details>\n\n");
}

/// The "Figures" section: each figure's PNG, caption and SVG link, or why
/// it is missing.
fn figures(figs: &[Fig], s: &mut String) {
    s.push_str("## Figures\n\n");
    for f in figs {
        let _ = writeln!(s, "### {}\n", f.title);
        match &f.result {
            Ok((png, svg)) => {
                let name = |p: &Path| {
                    p.file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                };
                let _ = writeln!(
                    s,
                    "![{}]({})\n\n{} ([SVG]({}))\n",
                    f.stem,
                    name(png),
                    f.caption,
                    name(svg)
                );
            }
            Err(e) => {
                let _ = writeln!(s, "{e}.\n");
            }
        }
    }
}

/// The "Instances" section: every instance not skipped, with its key.
fn instances(ctx: &Ctx, s: &mut String) {
    s.push_str("## Instances\n\n");
    let inst: Vec<Vec<String>> = ctx
        .reports
        .iter()
        .filter(|r| r.status != crate::pipeline::runner::Status::Skipped)
        .map(|r| {
            let target = r
                .key
                .as_deref()
                .map(|k| ctx.link(&ctx.store.manifest_path(k)))
                .unwrap_or_default();
            vec![
                format!("`{}`", r.instance),
                r.uses.clone(),
                match &r.key {
                    Some(k) => format!("[`{}`]({target})", &k[..12.min(k.len())]),
                    None => "–".into(),
                },
            ]
        })
        .collect();
    table(s, &["instance", "stage", "key"], &inst);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits() {
        assert_eq!(num(0.151667, 4), "0.1517");
        assert_eq!(num(9.13, 3), "9.13");
        assert_eq!(num(60.5, 4), "60.50");
        assert_eq!(num(12345.0, 3), "12345");
        assert_eq!(num(2.5e-5, 3), "2.50e-5");
        assert_eq!(num(f64::NAN, 3), "–");
        assert_eq!(pct(0.042), "4.20 %");
        assert_eq!(cell("a|b\nc"), "a\\|b c");
    }
}
