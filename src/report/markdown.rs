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

fn comparison_rows(ctx: &Ctx) -> Vec<Row> {
    let mut rows = Vec::new();
    let alpha = ctx.alpha();
    let fem = ctx.fem();
    let comp = ctx.compression();
    let frac = ctx.fracture();
    let gf = ctx.gf();
    let n = |i: usize, k: &str| ctx.num(i, k);

    // FEM energy: the α fit's reference first, then any other FEM instance.
    let mut fems = vec![fem.clone()];
    for k in ctx.all_of("fem_reference") {
        if !matches!(fem, Found::Ok(f) if f == k) {
            fems.push(ctx.classify(k));
        }
    }
    for (k, f) in fems.iter().enumerate() {
        let label = match f {
            Found::Ok(i) => {
                let p = &ctx.plan.instances[*i].params;
                let s = |k: &str| p.get(k).and_then(|v| v.as_str()).unwrap_or("?").to_string();
                format!(
                    "FEM energy L_e, specimen (`{}`: plane {}, bottom {})",
                    ctx.reports[*i].instance,
                    s("plane"),
                    s("bottom")
                )
            }
            _ => "FEM energy L_e, specimen".to_string(),
        };
        let paper = if k == 0 {
            "0.151 N·m (91 612 triangles)"
        } else {
            "0.151 N·m"
        };
        rows.push(summary_row(
            ctx,
            f,
            "fem_reference",
            &label,
            paper,
            &["energy_sample", "energy_sample_extrapolated", "triangles"],
            |i| {
                let e = n(i, "energy_sample")?;
                let mut s = format!("{} N·m", num(e, 5));
                if let Some(x) = n(i, "energy_sample_extrapolated") {
                    let _ = write!(s, " (extrapolated {})", num(x, 5));
                }
                if let Some(t) = n(i, "triangles") {
                    let _ = write!(s, ", {t:.0} triangles");
                }
                Some(s)
            },
        ));
        rows.push(summary_row(
            ctx,
            f,
            "fem_reference",
            "FEM energy, specimen + plates",
            "–",
            &["energy_total"],
            |i| n(i, "energy_total").map(|e| format!("{} N·m", num(e, 5))),
        ));
    }
    let fit = |q: &str, paper: &str, key: &'static str, sig: usize| {
        summary_row(ctx, &alpha, "alpha_fit", q, paper, &[key], move |i| {
            n(i, key).map(|v| num(v, sig))
        })
    };
    rows.push(summary_row(
        ctx,
        &alpha,
        "alpha_fit",
        "fit L_p = a·N_c^−b: a",
        &format!("{PAPER_A} N·m"),
        &["a", "se_a"],
        |i| {
            let a = n(i, "a")?;
            Some(match n(i, "se_a") {
                Some(s) => format!("{} N·m (± {})", num(a, 4), num(s, 2)),
                None => format!("{} N·m", num(a, 4)),
            })
        },
    ));
    rows.push(summary_row(
        ctx,
        &alpha,
        "alpha_fit",
        "fit exponent b",
        &format!("{PAPER_B}"),
        &["b", "se_b"],
        |i| {
            let b = n(i, "b")?;
            Some(match n(i, "se_b") {
                Some(s) => format!("{} (± {})", num(b, 4), num(s, 2)),
                None => num(b, 4),
            })
        },
    ));
    rows.push(fit("fit correlation R", "0.967", "r", 4));
    rows.push(fit(
        "α(N_c) = c·N_c^−b: coefficient c",
        &format!("{PAPER_ALPHA_C}"),
        "alpha_c",
        4,
    ));
    rows.push(fit("N_c at α = 1", "≈ 5.03 (paper: 5)", "nc_at_alpha_1", 4));
    rows.push(fit(
        "α(5)",
        &format!("≈ 1.0 ({})", num(PAPER_ALPHA_C * 5f64.powf(-PAPER_B), 3)),
        "alpha_at_nc_5",
        4,
    ));
    rows.push(summary_row(
        ctx,
        &alpha,
        "alpha_fit",
        "worst |L_p/L_e − 1| after calibration, paper's law, all packings",
        "within 5 % (one law for every case)",
        &["worst_calibrated_deviation"],
        |i| n(i, "worst_calibrated_deviation").map(pct),
    ));
    rows.push(summary_row(
        ctx,
        &alpha,
        "alpha_fit",
        "the same, single-size random packings N ≥ 2000, φ ≥ 0.9",
        "–",
        &["worst_calibrated_deviation_subset", "subset_packings"],
        |i| {
            let v = n(i, "worst_calibrated_deviation_subset")?;
            Some(match n(i, "subset_packings") {
                Some(k) => format!("{} ({k:.0} packings)", pct(v)),
                None => pct(v),
            })
        },
    ));
    rows.push(summary_row(
        ctx,
        &alpha,
        "alpha_fit",
        "best predictor (leave-one-out) and its worst deviation",
        "power law in N_c",
        &["best_predictor", "worst_deviation_best"],
        |i| {
            let name = ctx.text(i, "best_predictor")?;
            Some(format!(
                "{name}: {}",
                pct(n(i, "worst_deviation_best").unwrap_or(f64::NAN))
            ))
        },
    ));
    rows.push(summary_row(
        ctx,
        &gf,
        "gf_calibration",
        "fracture energy G_f (root of f = A_1 − A_f)",
        "– (method only)",
        &[
            "gf",
            "gf_std",
            "f_noise",
            "bracket_low",
            "bracket_high",
            "evaluations",
        ],
        |i| {
            let g = n(i, "gf")?;
            let mut s = format!("{} J/m²", num(g, 4));
            if let Some(sd) = n(i, "gf_std") {
                let _ = write!(s, " ± {} (1σ)", num(sd, 2));
            }
            if let Some(runs) = n(i, "dem_runs") {
                let _ = write!(s, ", {runs:.0} DEM runs");
            }
            if let Some(z) = n(i, "f_noise") {
                let _ = write!(s, ", noise of f {} J/m³", num(z, 3));
                if let Some(a1) = n(i, "a_1") {
                    let _ = write!(s, " ({} of A_1)", pct(z / a1));
                }
            }
            if let (Some(a), Some(b)) = (n(i, "bracket_low"), n(i, "bracket_high")) {
                let _ = write!(s, "; bracket [{}, {}]", num(a, 3), num(b, 3));
            }
            if let Some(e) = n(i, "evaluations") {
                let _ = write!(s, "; {e:.0} evaluations");
            }
            Some(s)
        },
    ));
    rows.push(summary_row(
        ctx,
        &comp,
        "compression_test",
        "peak axial stress (strain at the peak)",
        "fig. 5 (not stated)",
        &["peak_stress", "peak_strain"],
        |i| {
            let s = n(i, "peak_stress")?;
            let e = n(i, "peak_strain").unwrap_or(f64::NAN);
            Some(format!(
                "{} MPa (at {} µε)",
                num(s * 1e-6, 4),
                num(e * 1e6, 4)
            ))
        },
    ));
    rows.push(summary_row(
        ctx,
        &frac,
        "fracture_statistics",
        "state of the fracture statistics (axial strain)",
        "258 µε post-peak (P1)",
        &["state_strain"],
        |i| n(i, "state_strain").map(|s| format!("{} µε", num(s * 1e6, 4))),
    ));
    rows.push(summary_row(
        ctx,
        &frac,
        "fracture_statistics",
        "fracture degree D (tension, shear)",
        "4.2 %",
        &[
            "fracture_degree",
            "fracture_degree_tension",
            "fracture_degree_shear",
        ],
        |i| {
            let d = n(i, "fracture_degree")?;
            Some(format!(
                "{} ({}, {})",
                pct(d),
                pct(n(i, "fracture_degree_tension").unwrap_or(f64::NAN)),
                pct(n(i, "fracture_degree_shear").unwrap_or(f64::NAN))
            ))
        },
    ));
    rows.push(summary_row(
        ctx,
        &frac,
        "fracture_statistics",
        "fracture gradient DD = (DD_x, DD_y), eq 15",
        "(7.53, 7.69) 1/m²",
        &["dd_x", "dd_y"],
        |i| {
            Some(format!(
                "({}, {}) 1/m²",
                num(n(i, "dd_x")?, 4),
                num(n(i, "dd_y")?, 4)
            ))
        },
    ));
    rows.push(summary_row(
        ctx,
        &frac,
        "fracture_statistics",
        "fracture direction nDD = (nDD_x, nDD_y), eq 16 (its angle)",
        "(0.44, 0.90) (63.9°)",
        &["ndd_x", "ndd_y"],
        |i| {
            let (x, y) = (n(i, "ndd_x")?, n(i, "ndd_y")?);
            Some(format!(
                "({}, {}) ({}°)",
                num(x, 4),
                num(y, 4),
                num(y.atan2(x).to_degrees(), 3)
            ))
        },
    ));
    rows.push(summary_row(
        ctx,
        &frac,
        "fracture_statistics",
        "crack angle to the x axis (covariance of broken contacts; anisotropy)",
        "64° or 116° (from nDD)",
        &["crack_angle_deg", "anisotropy"],
        |i| {
            let a = n(i, "crack_angle_deg")?;
            Some(match n(i, "anisotropy") {
                Some(s) => format!("{}° (anisotropy {})", num(a, 4), num(s, 3)),
                None => format!("{}°", num(a, 4)),
            })
        },
    ));
    rows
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

pub(crate) fn report(ctx: &Ctx, figs: &[Fig]) -> String {
    let mut s = String::new();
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

    calibration_check(ctx, &mut s);

    s.push_str("## Paper versus bpmcal\n\n");
    let rows: Vec<Vec<String>> = comparison_rows(ctx)
        .into_iter()
        .map(|r| vec![r.quantity, r.paper, r.value, r.source])
        .collect();
    table(&mut s, &["quantity", "paper", "bpmcal", "source"], &rows);
    s.push_str("The literal DD and nDD (eqs 13–16) measure where the broken bonds lie, not how the cracks run (docs/method.md, section 5); the crack angle is the major axis of the area-weighted covariance of the broken contact points.\n\n");

    s.push_str("## Candidate laws for α (leave-one-out)\n\n");
    match ctx.alpha() {
        Found::Ok(i) => match ctx.table(i, "candidates") {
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
                            &mut s,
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
        },
        Found::Absent => {
            let _ = writeln!(s, "{NOT_IN} (no `alpha_fit` stage).\n");
        }
        Found::Failed(m) => {
            let _ = writeln!(s, "failed: {m}\n");
        }
    }

    s.push_str("## L_p/L_e per case\n\n");
    match ctx.alpha() {
        Found::Ok(i) => match Packings::read(ctx, i) {
            Ok(p) => {
                let after = if p.verified() {
                    "rerun with the paper's law"
                } else {
                    "paper's law, predicted (no reruns)"
                };
                table(
                    &mut s,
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
                    &mut s,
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
            Err(e) => {
                let _ = writeln!(s, "Unreadable: {e}\n");
            }
        },
        Found::Absent => {
            let _ = writeln!(s, "{NOT_IN} (no `alpha_fit` stage).\n");
        }
        Found::Failed(m) => {
            let _ = writeln!(s, "failed: {m}\n");
        }
    }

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

    s.push_str("## Instances\n\n");
    let inst: Vec<Vec<String>> = ctx
        .reports
        .iter()
        .filter(|r| r.status != crate::pipeline::engine::Status::Skipped)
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
    table(&mut s, &["instance", "stage", "key"], &inst);
    s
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
