//! The report's figures, each rendered from one instance's artifacts.

use std::path::PathBuf;

use crate::figures::{
    fracture_field, line_chart, root_finding, sample_curve, scatter_with_fit, BreakMark, Draw,
    LogAxes, Rgb, RootSearch, SecondaryAxis, Series, Style, MARKERS, PALETTE,
};
use crate::fracture::BreakMode;

use super::{group_by, Ctx, Found};

/// The paper's power law L_p = 9.13 N_c^−2.54, α = 60.5 N_c^−2.54.
pub(crate) const PAPER_A: f64 = 9.13;
pub(crate) const PAPER_B: f64 = 2.54;
pub(crate) const PAPER_ALPHA_C: f64 = 60.5;

/// One figure of the report.
pub(crate) struct Fig {
    /// File stem under the output directory.
    pub stem: &'static str,
    pub title: &'static str,
    /// What it shows and which artifact it comes from.
    pub caption: String,
    /// The PNG and SVG written, or why not.
    pub result: Result<(PathBuf, PathBuf), String>,
}

const NOT_IN: &str = "not in this pipeline";

fn why(f: &Found, stage: &str) -> String {
    match f {
        Found::Absent => format!("{NOT_IN} (no `{stage}` stage)"),
        Found::Failed(m) => m.clone(),
        Found::Ok(_) => String::new(),
    }
}

/// A thin reference line (α = 1, the ±5 % band).
fn thin(color: Rgb, draw: Draw) -> Style {
    Style {
        color,
        draw,
        width: 1,
    }
}

fn case_style(k: usize) -> Style {
    // the cross is kept for the best law of fig. 3
    Style::points(PALETTE[k % 7], MARKERS[k % (MARKERS.len() - 1)])
}

/// Render every figure the pipeline has the stages for.
pub(crate) fn render_all(ctx: &Ctx, files: &mut Vec<PathBuf>) -> Vec<Fig> {
    let mut figs = Vec::new();
    let mut push = |stem: &'static str,
                    title: &'static str,
                    found: Found,
                    stage: &str,
                    f: &dyn Fn(usize) -> Result<String, String>| {
        let (caption, result) = match found {
            Found::Ok(i) => match f(i) {
                Ok(caption) => {
                    let base = ctx.out_dir.join(stem);
                    let png = base.with_extension("png");
                    let svg = base.with_extension("svg");
                    files.push(png.clone());
                    files.push(svg.clone());
                    (caption, Ok((png, svg)))
                }
                Err(e) => (String::new(), Err(format!("not rendered: {e}"))),
            },
            other => (String::new(), Err(why(&other, stage))),
        };
        figs.push(Fig {
            stem,
            title,
            caption,
            result,
        });
    };
    push(
        "calibration_check",
        "Calibration check: the elastic part of the stress–strain curve against the target modulus",
        ctx.compression(),
        "compression_test",
        &|i| calibration_fig(ctx, i),
    );
    push(
        "fig2_strain_energy",
        "Fig. 2: particle strain energy against mean neighbour number",
        ctx.alpha(),
        "alpha_fit",
        &|i| fig2(ctx, i),
    );
    push(
        "fig3_calibration",
        "Fig. 3: calibration check, L_p/L_e after calibration",
        ctx.alpha(),
        "alpha_fit",
        &|i| fig3(ctx, i),
    );
    push(
        "fig4_alpha",
        "Fig. 4: correction factor α against mean neighbour number",
        ctx.alpha(),
        "alpha_fit",
        &|i| fig4(ctx, i),
    );
    push(
        "fig5_stress_strain",
        "Fig. 5: axial stress and fracture degree against axial strain",
        ctx.compression(),
        "compression_test",
        &|i| fig5(ctx, i),
    );
    push(
        "fig6_fracture_field",
        "Fig. 6: fracture field",
        ctx.fracture(),
        "fracture_statistics",
        &|i| fig6(ctx, i),
    );
    push(
        "gf_root_search",
        "G_f calibration: root search of f(G_f) = A_1 − A_f",
        ctx.gf(),
        "gf_calibration",
        &|i| gf_root(ctx, i),
    );
    push(
        "gf_af_curve",
        "G_f calibration: A_f against G_f with the realisation noise",
        ctx.gf(),
        "gf_calibration",
        &|i| gf_af_curve(ctx, i),
    );
    push(
        "gf_curves",
        "G_f calibration: model at the root against the experiment",
        ctx.gf(),
        "gf_calibration",
        &|i| gf_curves(ctx, i),
    );
    if let Found::Ok(_) = ctx.model_calibration() {
        push(
            "model_calibration",
            "Calibration to a lab sheet: each target's error over the evaluations",
            ctx.model_calibration(),
            "model_calibration",
            &|i| model_calibration_fig(ctx, i),
        );
    }
    figs
}

/// Each target's relative error (%) against the evaluation number, from a
/// model calibration's `history`.
fn model_calibration_fig(ctx: &Ctx, i: usize) -> Result<String, String> {
    let (t, path) = ctx.table(i, "history")?;
    let e = |e: crate::artifact::TableError| e.to_string();
    let mut series = Vec::new();
    for (k, (col, name)) in [
        ("youngs_modulus_error", "Young's modulus"),
        ("poisson_ratio_error", "Poisson's ratio"),
        ("ucs_error", "UCS"),
        ("tensile_strength_error", "tensile strength"),
    ]
    .iter()
    .enumerate()
    {
        let v = t.f64s(&path, col).map_err(e)?;
        let points: Vec<(f64, f64)> = v
            .iter()
            .enumerate()
            .filter(|(_, x)| x.is_finite())
            .map(|(n, x)| (n as f64, 100.0 * x))
            .collect();
        if !points.is_empty() {
            series.push(Series {
                name: name.to_string(),
                points,
                style: Style::line_points(PALETTE[k % PALETTE.len()], MARKERS[k % MARKERS.len()]),
            });
        }
    }
    if series.is_empty() {
        return Err("the history has no target error".into());
    }
    line_chart(
        &ctx.out_dir.join("model_calibration"),
        "Calibration to a lab sheet: error of each target",
        "evaluation",
        "ensemble mean / target − 1 (%)",
        &series,
        None,
    )
    .map_err(fe)?;
    Ok(format!(
        "The relative error of each target's ensemble mean at every evaluation (the elastic phases measure E and ν, the strength phase UCS and σ_t). Data: `history` of `{}`.",
        ctx.reports[i].instance
    ))
}

/// Columns of the α fit's `packings` output.
pub(crate) struct Packings {
    pub instance: Vec<String>,
    pub case: Vec<String>,
    pub particles: Vec<f64>,
    pub nc: Vec<f64>,
    pub lp: Vec<f64>,
    pub alpha_exact: Vec<f64>,
    pub alpha_paper: Vec<f64>,
    pub ratio_paper: Vec<f64>,
    pub ratio_best: Vec<f64>,
    pub in_subset: Vec<bool>,
}

impl Packings {
    pub fn read(ctx: &Ctx, i: usize) -> Result<Packings, String> {
        let (t, path) = ctx.table(i, "packings")?;
        let e = |e: crate::artifact::TableError| e.to_string();
        // The artifact names packings by content; the current pipeline's
        // instance and stage names are found by key.
        let mut instance = t.strs(&path, "instance").map_err(e)?;
        let mut case = t.strs(&path, "case").map_err(e)?;
        if let Ok(keys) = t.strs(&path, "packing_key") {
            for (k, key) in keys.iter().enumerate() {
                if let Some(r) = ctx.reports.iter().find(|r| r.key.as_deref() == Some(key)) {
                    instance[k] = r.instance.clone();
                    case[k] = r.name.clone();
                }
            }
        }
        Ok(Packings {
            instance,
            case,
            particles: t.f64s(&path, "particles").map_err(e)?,
            nc: t.f64s(&path, "coordination_number").map_err(e)?,
            lp: t.f64s(&path, "strain_energy").map_err(e)?,
            alpha_exact: t.f64s(&path, "alpha_exact").map_err(e)?,
            alpha_paper: t.f64s(&path, "alpha_paper_law").map_err(e)?,
            ratio_paper: t.f64s(&path, "calibrated_ratio_paper").map_err(e)?,
            ratio_best: t.f64s(&path, "calibrated_ratio_best").map_err(e)?,
            in_subset: t.bools(&path, "in_subset").map_err(e)?,
        })
    }

    /// Whether the packings were rerun with the calibrated stiffness.
    pub fn verified(&self) -> bool {
        self.ratio_paper.iter().any(|v| v.is_finite())
    }

    /// L_p/L_e after calibration with the paper's law: the rerun when there
    /// is one, else the load-control prediction α_exact / α_law.
    pub fn ratio_paper_or_predicted(&self) -> Vec<f64> {
        if self.verified() {
            self.ratio_paper.clone()
        } else {
            self.alpha_exact
                .iter()
                .zip(&self.alpha_paper)
                .map(|(a, b)| a / b)
                .collect()
        }
    }

    /// The plotted N_c range: the packings' own, widened by 3 % each side.
    fn nc_range(&self) -> (f64, f64) {
        match self.nc_data_range() {
            Some((lo, hi)) => (lo * 0.97, hi * 1.03),
            None => (4.0, 6.0),
        }
    }

    /// The smallest and largest N_c of the packings (the fit's support).
    fn nc_data_range(&self) -> Option<(f64, f64)> {
        let fin = self
            .nc
            .iter()
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0);
        let lo = fin.clone().fold(f64::INFINITY, f64::min);
        let hi = fin.fold(f64::NEG_INFINITY, f64::max);
        (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
    }

    /// One point series per case from column `y`.
    fn by_case(&self, y: &[f64]) -> Vec<Series> {
        group_by(&self.case)
            .into_iter()
            .enumerate()
            .map(|(k, (case, rows))| {
                Series::new(
                    format!("{case} ({} packings)", rows.len()),
                    rows.iter().map(|&r| (self.nc[r], y[r])).collect(),
                    case_style(k),
                )
            })
            .collect()
    }
}

fn f(ctx: &Ctx, i: usize, key: &str) -> Result<f64, String> {
    ctx.num(i, key).ok_or_else(|| {
        format!(
            "`{}` summary has no number `{key}`",
            ctx.reports[i].instance
        )
    })
}

fn fe(e: crate::figures::FigureError) -> String {
    e.to_string()
}

fn fig2(ctx: &Ctx, i: usize) -> Result<String, String> {
    let p = Packings::read(ctx, i)?;
    let (a, b) = (f(ctx, i, "a")?, f(ctx, i, "b")?);
    let r = ctx.num(i, "r").unwrap_or(f64::NAN);
    let (lo, hi) = p.nc_range();
    let fits = [
        Series::new(
            format!("bpmcal fit L_p = {a:.3}·N_c^−{b:.2} (R = {r:.3})"),
            sample_curve(|x| a * x.powf(-b), lo, hi, 120, true),
            Style::line(Rgb::BLACK),
        ),
        Series::new(
            format!("paper L_p = {PAPER_A}·N_c^−{PAPER_B} (R = 0.967)"),
            sample_curve(|x| PAPER_A * x.powf(-PAPER_B), lo, hi, 120, true),
            Style::dashed(Rgb::GREY),
        ),
    ];
    scatter_with_fit(
        &ctx.out_dir.join("fig2_strain_energy"),
        "Particle strain energy L_p against mean neighbour number N_c (α = 1)",
        "mean neighbour number N_c (–)",
        "particle strain energy L_p (J/m)",
        &p.by_case(&p.lp),
        &fits,
        LogAxes { x: true, y: true },
    )
    .map_err(fe)?;
    Ok(format!(
        "L_p of every packing (uncorrected stiffness, α = 1), grouped by case, with the log-space power-law fit a·N_c^−b (summary `a`, `b`, `r`) and the paper's 9.13·N_c^−2.54 (dashed); log–log axes. Data: `packings` of `{}`.",
        ctx.reports[i].instance
    ))
}

fn fig3(ctx: &Ctx, i: usize) -> Result<String, String> {
    let p = Packings::read(ctx, i)?;
    let verified = p.verified();
    let ratio = p.ratio_paper_or_predicted();
    let mut groups = p.by_case(&ratio);
    for g in &mut groups {
        g.name = format!("{}, paper law", g.name);
    }
    if p.ratio_best.iter().any(|v| v.is_finite()) {
        let best = ctx
            .text(i, "best_predictor")
            .unwrap_or_else(|| "best".into());
        groups.push(Series::new(
            format!("all packings, best law ({best})"),
            p.nc.iter()
                .copied()
                .zip(p.ratio_best.iter().copied())
                .collect(),
            Style::points(Rgb::BLACK, crate::figures::Marker::Cross),
        ));
    }
    let (lo, hi) = p.nc_range();
    let band = |y: f64| vec![(lo, y), (hi, y)];
    let fits = [
        Series::new("L_p = L_e", band(1.0), thin(Rgb::GREY, Draw::Line)),
        Series::new("±5 % band", band(1.05), thin(Rgb::RED, Draw::Dashed)),
        Series::new("", band(0.95), thin(Rgb::RED, Draw::Dashed)),
    ];
    scatter_with_fit(
        &ctx.out_dir.join("fig3_calibration"),
        if verified {
            "Calibration check: L_p/L_e rerun with the calibrated stiffness"
        } else {
            "Calibration check: L_p/L_e predicted (no verification reruns)"
        },
        "mean neighbour number N_c (–)",
        "L_p/L_e after calibration (–)",
        &groups,
        &fits,
        LogAxes::default(),
    )
    .map_err(fe)?;
    Ok(format!(
        "L_p/L_e of every packing after calibration ({}), with the paper's α law (per case) and the best leave-one-out law (crosses), against the ±5 % band. This figure replaces the paper's fig. 3 (the same power-law fit as fig. 2): it is what a researcher checking the calibration needs, i.e. whether one law brings every packing's energy within 5 % of the continuum. Data: columns `calibrated_ratio_paper`, `calibrated_ratio_best` of `packings` of `{}`.",
        if verified {
            "each packing rerun with the calibrated α"
        } else {
            "no reruns: the load-control prediction α_exact/α_law"
        },
        ctx.reports[i].instance
    ))
}

fn fig4(ctx: &Ctx, i: usize) -> Result<String, String> {
    let p = Packings::read(ctx, i)?;
    let (c, b) = (f(ctx, i, "alpha_c")?, f(ctx, i, "b")?);
    let (lo, hi) = p.nc_range();
    let (d_lo, d_hi) = p.nc_data_range().unwrap_or((lo, hi));
    let law = |x: f64| c * x.powf(-b);
    // the fit where the packings are, thin and dashed where it extrapolates
    let mut fits = vec![
        Series::new(
            format!("bpmcal α = {c:.3}·N_c^−{b:.2} (fitted range)"),
            sample_curve(law, d_lo, d_hi, 120, false),
            Style::line(Rgb::BLACK),
        ),
        Series::new(
            "bpmcal law extrapolated beyond the packings",
            sample_curve(law, lo, d_lo, 20, false),
            thin(Rgb::BLACK, Draw::Dashed),
        ),
        Series::new(
            "",
            sample_curve(law, d_hi, hi, 20, false),
            thin(Rgb::BLACK, Draw::Dashed),
        ),
        Series::new(
            format!("paper α = {PAPER_ALPHA_C}·N_c^−{PAPER_B}"),
            sample_curve(|x| PAPER_ALPHA_C * x.powf(-PAPER_B), lo, hi, 120, false),
            Style::dashed(Rgb::GREY),
        ),
        Series::new(
            "α = 1",
            vec![(lo, 1.0), (hi, 1.0)],
            thin(Rgb::RED, Draw::Line),
        ),
    ];
    if let Some(n1) = ctx
        .num(i, "nc_at_alpha_1")
        .filter(|n| (lo..=hi).contains(n))
    {
        fits.push(Series::new(
            format!("α = 1 at N_c = {n1:.2}"),
            vec![(n1, 1.0)],
            Style::points(Rgb::RED, crate::figures::Marker::Cross),
        ));
    }
    scatter_with_fit(
        &ctx.out_dir.join("fig4_alpha"),
        "Correction factor α = L_p/L_e against mean neighbour number N_c",
        "mean neighbour number N_c (–)",
        "correction factor α = L_p/L_e (–)",
        &p.by_case(&p.alpha_exact),
        &fits,
        LogAxes::default(),
    )
    .map_err(fe)?;
    Ok(format!(
        "α of every packing (`alpha_exact`), the fitted α(N_c) = alpha_c·N_c^−b (solid over the packings' N_c range {d_lo:.2}–{d_hi:.2}, thin dashed where it extrapolates), the paper's 60.5·N_c^−2.54 (dashed grey) and α = 1. Data: `packings` and summary of `{}`.",
        ctx.reports[i].instance
    ))
}

/// The `bond_law` parameter of a DEM test instance.
fn bond_law_of<'a>(ctx: &'a Ctx, i: usize) -> &'a str {
    ctx.plan.instances[i]
        .params
        .get("bond_law")
        .and_then(|v| v.as_str())
        .unwrap_or("brittle")
}

/// Which bond law a DEM test instance ran with, for figure captions.
fn bond_law_phrase(ctx: &Ctx, i: usize) -> String {
    let gf = ctx.param_f64(i, "fracture_energy");
    match (bond_law_of(ctx, i), gf) {
        ("softening", Some(g)) => format!("bond law softening (G_f = {g} J/m² in the force law)"),
        (_, Some(g)) => format!("bond law brittle with the kinetic correction at G_f = {g} J/m²"),
        _ => "bond law brittle (the paper's, no fracture-energy correction)".to_string(),
    }
}

/// The G_f calibration's template: its stage type and bond law.
fn template_phrase(ctx: &Ctx, i: usize) -> String {
    match ctx.input_of(i, "template") {
        Some(t) => format!(
            "`{}` ({}, bond law {})",
            ctx.reports[t].instance,
            ctx.reports[t].uses,
            bond_law_of(ctx, t)
        ),
        None => "the template".to_string(),
    }
}

/// The elastic part of the loading curve (to twice the elastic window's
/// end) with the target line σ = E_target ε and the measured slope.
fn calibration_fig(ctx: &Ctx, i: usize) -> Result<String, String> {
    let (t, path) = ctx.table(i, "series")?;
    let e = |e: crate::artifact::TableError| e.to_string();
    let eps = t.f64s(&path, "axial_strain").map_err(e)?;
    let sig = t.f64s(&path, "axial_stress").map_err(e)?;
    let target = f(ctx, i, "target_modulus")?;
    let model = f(ctx, i, "youngs_modulus")?;
    let window = ctx
        .summary(i)
        .get("elastic_window")
        .and_then(|w| w.as_array())
        .and_then(|w| Some((w.first()?.as_f64()?, w.get(1)?.as_f64()?)))
        .ok_or_else(|| "no elastic_window in the summary".to_string())?;
    let end = 2.0 * window.1;
    let curve: Vec<(f64, f64)> = (0..eps.len())
        .filter(|&k| eps[k] <= end)
        .map(|k| (eps[k] * 1e6, sig[k] * 1e-6))
        .collect();
    let line = |m: f64| vec![(0.0, 0.0), (end * 1e6, m * end * 1e-6)];
    let series = vec![
        Series::new("model: axial stress σ", curve, Style::line(PALETTE[0])),
        Series::new(
            format!("target E = {:.2} GPa", target * 1e-9),
            line(target),
            thin(Rgb::BLACK, Draw::Dashed),
        ),
        Series::new(
            format!(
                "measured slope {:.2} GPa ({:+.2} %)",
                model * 1e-9,
                100.0 * (model / target - 1.0)
            ),
            line(model),
            thin(Rgb::RED, Draw::Dashed),
        ),
        Series::new(
            "elastic window",
            vec![
                (window.0 * 1e6, window.0 * model * 1e-6),
                (window.1 * 1e6, window.1 * model * 1e-6),
            ],
            Style::points(PALETTE[2], crate::figures::Marker::Diamond),
        ),
    ];
    line_chart(
        &ctx.out_dir.join("calibration_check"),
        "Calibrated model against the target modulus",
        "axial strain ε (µε)",
        "axial stress σ (MPa, compression positive)",
        &series,
        None,
    )
    .map_err(fe)?;
    Ok(format!(
        "The calibrated model's loading curve up to twice the end of its elastic window, the target slope E/(1−ν²) of the calibration and the measured slope (the elastic window's ends marked). Data: `series` of `{}` ({path}).",
        ctx.reports[i].instance
    ))
}

fn fig5(ctx: &Ctx, i: usize) -> Result<String, String> {
    let (t, path) = ctx.table(i, "series")?;
    let e = |e: crate::artifact::TableError| e.to_string();
    let eps = t.f64s(&path, "axial_strain").map_err(e)?;
    let sig = t.f64s(&path, "axial_stress").map_err(e)?;
    let col = |n: &str| t.f64s(&path, n).map_err(e);
    let (d, dt, ds) = (
        col("fracture_degree")?,
        col("fracture_degree_tension")?,
        col("fracture_degree_shear")?,
    );
    let us = |k: usize| eps[k] * 1e6;
    let curve = |v: &[f64], scale: f64| -> Vec<(f64, f64)> {
        (0..eps.len()).map(|k| (us(k), v[k] * scale)).collect()
    };
    let mut primary = vec![Series::new(
        "axial stress σ",
        curve(&sig, 1e-6),
        Style::line(PALETTE[0]),
    )];
    if let (Some(ps), Some(pe)) = (ctx.num(i, "peak_stress"), ctx.num(i, "peak_strain")) {
        primary.push(Series::new(
            format!("peak {:.2} MPa at {:.0} µε", ps * 1e-6, pe * 1e6),
            vec![(pe * 1e6, ps * 1e-6)],
            Style::points(PALETTE[0], crate::figures::Marker::Diamond),
        ));
    }
    // The state of fig. 6 (the fracture statistics of this test).
    if let Found::Ok(fi) = ctx.fracture() {
        if ctx.input_of(fi, "compression") == Some(i) {
            if let Some(s) = ctx.num(fi, "state_strain") {
                let top = sig.iter().copied().fold(0.0f64, f64::max) * 1e-6;
                primary.push(Series::new(
                    format!("fig. 6 state ({:.0} µε)", s * 1e6),
                    vec![(s * 1e6, 0.0), (s * 1e6, top)],
                    thin(Rgb::GREY, Draw::Dashed),
                ));
            }
        }
    }
    let secondary = SecondaryAxis {
        label: "fracture degree D (%)".into(),
        series: vec![
            Series::new("D total", curve(&d, 100.0), Style::line(PALETTE[2])),
            Series::new("D tension", curve(&dt, 100.0), Style::dashed(Rgb::RED)),
            Series::new("D shear", curve(&ds, 100.0), Style::dashed(Rgb::BLACK)),
        ],
    };
    line_chart(
        &ctx.out_dir.join("fig5_stress_strain"),
        "Axial stress and fracture degree against axial strain",
        "axial strain ε (µε)",
        "axial stress σ (MPa, compression positive)",
        &primary,
        Some(&secondary),
    )
    .map_err(fe)?;
    Ok(format!(
        "Axial stress (left axis) and fracture degree D, total, tension and shear (right axis), against axial strain; {}. Data: `series` of `{}` ({path}).",
        bond_law_phrase(ctx, i),
        ctx.reports[i].instance
    ))
}

/// Mean particle diameter of the compression specimen (segment length of
/// the fracture field): from its packing's N, φ, W, H.
fn mean_diameter(ctx: &Ctx, c: usize, width: f64, height: f64) -> f64 {
    let from = |k: usize| -> Option<f64> {
        let n = ctx.num(k, "particles")?;
        let phi = ctx.num(k, "packing_fraction").unwrap_or(0.9);
        (n > 0.0).then(|| 2.0 * (phi * width * height / (std::f64::consts::PI * n)).sqrt())
    };
    ctx.input_of(c, "packing")
        .and_then(from)
        .or_else(|| from(c))
        .unwrap_or(0.01 * width.min(height))
}

fn fig6(ctx: &Ctx, i: usize) -> Result<String, String> {
    let (t, path) = ctx.table(i, "broken")?;
    let e = |e: crate::artifact::TableError| e.to_string();
    let (x, y) = (
        t.f64s(&path, "xc").map_err(e)?,
        t.f64s(&path, "yc").map_err(e)?,
    );
    let (nx, ny) = (
        t.f64s(&path, "nx").map_err(e)?,
        t.f64s(&path, "ny").map_err(e)?,
    );
    let mode = t.strs(&path, "mode").map_err(e)?;
    let marks: Vec<BreakMark> = (0..x.len())
        .map(|k| {
            Ok(BreakMark {
                x: x[k],
                y: y[k],
                normal: (nx[k].is_finite() && ny[k].is_finite()).then_some([nx[k], ny[k]]),
                mode: BreakMode::from_name(&mode[k]).ok_or_else(|| {
                    format!(
                        "{path}: column `mode` holds \"{}\"; expected tension or shear",
                        mode[k]
                    )
                })?,
            })
        })
        .collect::<Result<_, String>>()?;
    let c = ctx
        .input_of(i, "compression")
        .ok_or("the fracture statistics have no compression input")?;
    let width = f(ctx, c, "width")?;
    let height = f(ctx, c, "height")?;
    let seg = mean_diameter(ctx, c, width, height);
    let state = ctx.num(i, "state_strain");
    let title = match state {
        Some(s) => format!("Fracture field at axial strain {:.0} µε", s * 1e6),
        None => "Fracture field".to_string(),
    };
    fracture_field(
        &ctx.out_dir.join("fig6_fracture_field"),
        &title,
        width,
        height,
        &marks,
        seg,
    )
    .map_err(fe)?;
    Ok(format!(
        "Bonds broken up to the fracture-statistics state, drawn at their contact points as segments of one mean particle diameter ({:.2} mm) across the bond normal: shear black, tension red; the outline is the {:.0} × {:.0} mm specimen. Data: `broken` of `{}`.",
        seg * 1e3,
        width * 1e3,
        height * 1e3,
        ctx.reports[i].instance
    ))
}

fn gf_root(ctx: &Ctx, i: usize) -> Result<String, String> {
    let (t, path) = ctx.table(i, "history")?;
    let e = |e: crate::artifact::TableError| e.to_string();
    let gf = t.f64s(&path, "gf").map_err(e)?;
    let fv = t.f64s(&path, "f").map_err(e)?;
    let role = t.strs(&path, "role").map_err(e)?;
    let mut samples: Vec<(f64, f64)> = (0..gf.len())
        .filter(|&k| role[k] != "noise")
        .map(|k| (gf[k], fv[k]))
        .collect();
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let iterates: Vec<(f64, f64)> = (0..gf.len())
        .filter(|&k| role[k] == "iterate")
        .map(|k| (gf[k], fv[k]))
        .collect();
    // The bracket the search started from (after expansion); the summary's
    // bracket_low/bracket_high are the final, narrow bracket.
    let initial = ctx.reports[i]
        .summary
        .get("sample_bracket")
        .or_else(|| ctx.reports[i].summary.get("initial_bracket"))
        .and_then(|v| v.as_array())
        .and_then(|a| Some((a.first()?.as_f64()?, a.get(1)?.as_f64()?)));
    let bracket = initial.or(
        match (ctx.num(i, "bracket_low"), ctx.num(i, "bracket_high")) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        },
    );
    let search = RootSearch {
        samples,
        bracket,
        iterates,
        root: ctx.num(i, "gf"),
    };
    root_finding(
        &ctx.out_dir.join("gf_root_search"),
        "G_f by inverse analysis: f(G_f) = A_1 − A_f(G_f)",
        "fracture energy G_f (J/m²)",
        "f = A_1 − A_f (J/m³)",
        &search,
    )
    .map_err(fe)?;
    Ok(format!(
        "Every evaluation of f(G_f) (work density of the experiment minus the model's, both to the same final strain), the sign-change bracket, the numbered iterates and the root; the model: {}. Data: `history` of `{}`.",
        template_phrase(ctx, i),
        ctx.reports[i].instance
    ))
}

/// A_f (ensemble mean) against G_f, its band ± one packing's standard
/// deviation, every ensemble member, the experiment's A_1 and the root.
fn gf_af_curve(ctx: &Ctx, i: usize) -> Result<String, String> {
    let (t, path) = ctx.table(i, "history")?;
    let e = |e: crate::artifact::TableError| e.to_string();
    let gf = t.f64s(&path, "gf").map_err(e)?;
    let a = t.f64s(&path, "a_model").map_err(e)?;
    let mut k: Vec<usize> = (0..gf.len()).collect();
    k.sort_by(|&x, &y| gf[x].total_cmp(&gf[y]));
    let noise = ctx.num(i, "a_noise").unwrap_or(0.0);
    let pts =
        |off: f64| -> Vec<(f64, f64)> { k.iter().map(|&j| (gf[j], a[j] + off * noise)).collect() };
    let mut series = vec![
        Series::new("A_f, ensemble mean", pts(0.0), Style::line(PALETTE[0])),
        Series::new(
            "± one packing's σ_A",
            pts(1.0),
            thin(PALETTE[0], Draw::Dashed),
        ),
        Series::new("", pts(-1.0), thin(PALETTE[0], Draw::Dashed)),
    ];
    if let Ok((m, mpath)) = ctx.table(i, "ensemble") {
        let g = m.f64s(&mpath, "gf").map_err(e)?;
        let am = m.f64s(&mpath, "a_model").map_err(e)?;
        series.push(Series::new(
            "single packings",
            g.iter().copied().zip(am.iter().copied()).collect(),
            Style::points(PALETTE[1], crate::figures::Marker::Circle),
        ));
    }
    let (lo, hi) = (
        gf.iter().copied().fold(f64::INFINITY, f64::min),
        gf.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    if let Some(a1) = ctx.num(i, "a_1") {
        series.push(Series::new(
            format!("experiment A_1 = {a1:.4e} J/m³"),
            vec![(lo, a1), (hi, a1)],
            thin(Rgb::BLACK, Draw::Dashed),
        ));
        if let (Some(g), Some(s)) = (ctx.num(i, "gf"), ctx.num(i, "gf_std")) {
            series.push(Series::new(
                format!("G_f = {g:.3} ± {s:.2} J/m² (1σ)"),
                vec![(g - s, a1), (g, a1), (g + s, a1)],
                Style::points(Rgb::RED, crate::figures::Marker::Diamond),
            ));
        }
    }
    line_chart(
        &ctx.out_dir.join("gf_af_curve"),
        "Model work A_f against G_f",
        "fracture energy G_f (J/m²)",
        "boundary work density A_f (J/m³)",
        &series,
        None,
    )
    .map_err(fe)?;
    Ok(format!(
        "The model's boundary work to final_strain, mean over the ensemble of packings, with ± one packing's standard deviation (the realisation noise that decides identifiability), every member, the experiment's A_1 and the root with its 1σ. Data: `history` and `ensemble` of `{}`.",
        ctx.reports[i].instance
    ))
}

fn gf_curves(ctx: &Ctx, i: usize) -> Result<String, String> {
    let e = |e: crate::artifact::TableError| e.to_string();
    // points in µε and MPa, and the specimen of each (0 unless several)
    type Curve = (Vec<(f64, f64)>, Vec<u32>);
    let read = |name: &str| -> Result<Curve, String> {
        let (t, path) = ctx.table(i, name)?;
        let x = t.f64s(&path, "axial_strain").map_err(e)?;
        let y = t.f64s(&path, "axial_stress").map_err(e)?;
        let specimen = match t.column("specimen") {
            Some(_) => t.u32s(&path, "specimen").map_err(e)?,
            None => vec![0; x.len()],
        };
        let points = x.iter().zip(&y).map(|(a, b)| (a * 1e6, b * 1e-6)).collect();
        Ok((points, specimen))
    };
    let (exp, specimen) = read("experiment_curve")?;
    let (model, _) = read("model_curve")?;
    let root = ctx.num(i, "gf").unwrap_or(f64::NAN);
    // Several specimens: one line each (their rows follow one another).
    let mut series: Vec<Series> = Vec::new();
    let mut start = 0;
    while start < exp.len() {
        let end = (start..exp.len())
            .find(|&k| specimen[k] != specimen[start])
            .unwrap_or(exp.len());
        let label = match (start, specimen.last()) {
            (0, Some(&last)) if last > 0 => format!("experiment ({} specimens)", last + 1),
            (0, _) => "experiment".to_string(),
            _ => String::new(),
        };
        series.push(Series::new(
            label,
            exp[start..end].to_vec(),
            Style::line(Rgb::BLACK),
        ));
        start = end;
    }
    series.push(Series::new(
        format!("model at G_f = {root:.4} J/m²"),
        model,
        Style::dashed(PALETTE[0]),
    ));
    if let Some(fs) = ctx.param_f64(i, "final_strain") {
        let top = exp.iter().map(|p| p.1).fold(0.0f64, f64::max);
        series.push(Series::new(
            format!("work integrated to {:.0} µε", fs * 1e6),
            vec![(fs * 1e6, 0.0), (fs * 1e6, top)],
            thin(Rgb::GREY, Draw::Dashed),
        ));
    }
    // the template's sign convention: a tension test's stress is tension positive
    let y_label = match ctx.text(i, "template_stage").as_deref() {
        Some("tension_test") => "axial stress σ (MPa, tension positive)",
        _ => "axial stress σ (MPa, compression positive)",
    };
    line_chart(
        &ctx.out_dir.join("gf_curves"),
        "Stress–strain: model at the calibrated G_f against the experiment",
        "axial strain ε (µε)",
        y_label,
        &series,
        None,
    )
    .map_err(fe)?;
    Ok(format!(
        "The experimental stress–strain curve and the model's at the root G_f. Data: `experiment_curve` and `model_curve` of `{}`.",
        ctx.reports[i].instance
    ))
}
