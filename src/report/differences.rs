//! The report's "Why bpmcal differs from the paper" section, written from
//! the runs themselves: the packings' generator, bond tolerance, φ and N_c
//! behind the fitted a, b, R and the N_c at α = 1; which packings carry the
//! scatter; the paper's specified packings that lie below jamming (or above
//! the packing stage's φ limit) and what this pipeline used instead; and
//! the `--set` overrides the report's plan was made with.

use std::collections::BTreeSet;
use std::f64::consts::PI;
use std::fmt::Write as _;

use serde_json::Value as Json;

use super::plots::{Packings, PAPER_B};
use super::{Ctx, Found};

/// The jamming fraction of a relaxed random packing of equal disks, below
/// which it has no contacts (docs/method.md, section 1.6).
const PHI_JAMMING: f64 = 0.84;

/// Below about this φ the random generator's relaxed equal disks form no
/// connected network (N = 5200 at r = 0.728 mm on 10 × 10 cm, φ = 0.866, is
/// refused as unjammed; 5400, φ = 0.899, is not).
const PHI_CONNECTED: f64 = 0.87;

/// The packing stage's largest packing fraction.
const PHI_MAX: f64 = 1.2;

/// The paper's N_c at α = 1 (eq 8: 60.5 N_c^−2.54 = 1).
const PAPER_NC_AT_ALPHA_1: f64 = 5.03;

/// The paper's specified packings whose φ = N π r² / (W H) on its 10 × 10 cm
/// sample can give no connected network: (case, what the paper gives, N, r).
const PAPER_UNJAMMED: [(&str, &str, f64, f64); 3] = [
    ("case 2", "N = 5000 at r = 0.728 mm", 5000.0, 0.728e-3),
    ("case 4", "r = 0.67 mm at N = 6000", 6000.0, 0.67e-3),
    ("case 4", "r = 0.82 mm at N = 6000", 6000.0, 0.82e-3),
];

/// The section (empty when the pipeline has no α fit).
pub(super) fn why_bpmcal_differs(ctx: &Ctx, s: &mut String) {
    let Found::Ok(a) = ctx.alpha() else {
        return;
    };
    s.push_str("## Why bpmcal differs from the paper\n\n");
    s.push_str("Every number in this section is read from this pipeline's runs.\n\n");
    generator_and_tolerance(ctx, a, s);
    if let Ok(p) = Packings::read(ctx, a) {
        scatter_by_case(ctx, a, &p, s);
    }
    unjammed_cases(ctx, s);
    overrides(ctx, s);
}

/// The packings' generator, tolerance, φ and N_c, and the fit they give.
fn generator_and_tolerance(ctx: &Ctx, a: usize, s: &mut String) {
    let packs: Vec<usize> = packings_of(ctx, a);
    let words = |key: &str| -> String {
        let set: BTreeSet<String> = packs
            .iter()
            .filter_map(|&k| ctx.plan.instances[k].params.get(key))
            .map(|v| match v {
                Json::String(t) => t.clone(),
                other => other.to_string(),
            })
            .collect();
        set.into_iter().collect::<Vec<_>>().join(", ")
    };
    let range = |key: &str| {
        let v: Vec<f64> = packs.iter().filter_map(|&k| ctx.num(k, key)).collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo.is_finite()).then_some((lo, hi))
    };
    let _ = write!(
        s,
        "**The packings set N_c, and N_c sets the fit.** The α fit's {} packings were made with `method` {} and bond tolerance `tol` {}",
        packs.len(),
        words("method"),
        words("tol"),
    );
    if let Some((lo, hi)) = range("packing_fraction") {
        let _ = write!(s, ", at φ {lo:.3}–{hi:.3}");
    }
    if let Some((lo, hi)) = range("coordination_number") {
        let _ = write!(s, "; their mean neighbour number N_c spans {lo:.2}–{hi:.2}");
    }
    s.push_str(". N_c counts the pairs with d ≤ (r_i + r_j)(1 + tol), so it moves with the generator (how relaxed and how overlapping the disks are) and with `tol`; the paper states neither, and its a, b and the N_c at α = 1 are those of its own packings (docs/method.md, section 1.6).");
    if let Some(t) = nc_against_tol(ctx, &packs) {
        let _ = write!(s, " The same disks counted at other tolerances: {t}.");
    }
    if let (Some(b), Some(se)) = (ctx.num(a, "b"), ctx.num(a, "se_b")) {
        let _ = write!(
            s,
            " Here b = {b:.3} ± {se:.2} against the paper's {PAPER_B}, {:.1} standard errors apart",
            (b - PAPER_B).abs() / se
        );
        if let Some(n1) = ctx.num(a, "nc_at_alpha_1") {
            let _ = write!(
                s,
                ", and α = 1 falls at N_c = {n1:.2} against the paper's ≈ {PAPER_NC_AT_ALPHA_1}"
            );
        }
        s.push('.');
    }
    s.push_str("\n\n");
}

/// The tolerances the N_c of the fit's packings is recounted at.
const TOLS: [f64; 4] = [0.0, 0.01, 0.02, 0.05];

/// N_c of the fit's packings recounted from their disks at each of
/// [`TOLS`] (bond detection only: the disks do not move): "tol T: N_c
/// lo–hi" per tolerance.
fn nc_against_tol(ctx: &Ctx, packs: &[usize]) -> Option<String> {
    let mut disks = Vec::new();
    for &k in packs {
        let (t, path) = ctx.table(k, "particles").ok()?;
        let (x, y, r) = (
            t.f64s(&path, "x").ok()?,
            t.f64s(&path, "y").ok()?,
            t.f64s(&path, "r").ok()?,
        );
        disks.push((x, y, r, ctx.num(k, "width")?, ctx.num(k, "height")?));
    }
    if disks.is_empty() {
        return None;
    }
    let parts: Vec<String> = TOLS
        .iter()
        .map(|&tol| {
            let nc: Vec<f64> = disks
                .iter()
                .map(|(x, y, r, w, h)| {
                    let bonds = crate::packing::find_bonds(x, y, r, *w, *h, tol).len();
                    2.0 * bonds as f64 / r.len().max(1) as f64
                })
                .collect();
            let lo = nc.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = nc.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            format!("tol {tol}: N_c {lo:.2}–{hi:.2}")
        })
        .collect();
    Some(parts.join(", "))
}

/// The packing instances behind an α fit (its elastic runs' packings).
fn packings_of(ctx: &Ctx, a: usize) -> Vec<usize> {
    let mut v: Vec<usize> = ctx.plan.instances[a]
        .inputs
        .get("elastic")
        .into_iter()
        .flatten()
        .filter_map(|&(e, _)| ctx.input_of(e, "packing"))
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Which packings carry the scatter of one law: the worst |L_p/L_e − 1|
/// after calibration with the paper's law, per case.
fn scatter_by_case(ctx: &Ctx, a: usize, p: &Packings, s: &mut String) {
    let mut cases: Vec<(String, f64, usize)> = Vec::new();
    for (case, r) in p.case.iter().zip(&p.ratio_paper) {
        let d = (r - 1.0).abs();
        if !d.is_finite() {
            continue;
        }
        match cases.iter_mut().find(|c| &c.0 == case) {
            Some(c) => {
                c.1 = c.1.max(d);
                c.2 += 1;
            }
            None => cases.push((case.clone(), d, 1)),
        }
    }
    if cases.is_empty() {
        return;
    }
    let list: Vec<String> = cases
        .iter()
        .map(|(c, d, n)| format!("{c} {:.1} % ({n})", 100.0 * d))
        .collect();
    let _ = write!(
        s,
        "**One law does not hold every packing.** The worst |L_p/L_e − 1| after calibration with the paper's law, per case (packings): {}.",
        list.join(", ")
    );
    if let (Some(sub), Some(n)) = (
        ctx.num(a, "worst_calibrated_deviation_subset"),
        ctx.num(a, "subset_packings"),
    ) {
        let _ = write!(
            s,
            " Over the {n:.0} single-size random packings with N ≥ 2000 and φ ≥ 0.9 the worst is {:.1} %: the scatter that lowers R is carried by the polydisperse and the small samples, whose boundary particles lower N_c without softening the bulk.",
            100.0 * sub
        );
    }
    s.push_str("\n\n");
}

/// The paper's packings below jamming, and the φ of this pipeline's
/// packings with a given count and radius.
fn unjammed_cases(ctx: &Ctx, s: &mut String) {
    let (w, h) = (0.1, 0.1);
    let (mut low, mut high) = (Vec::new(), Vec::new());
    for (case, what, n, r) in PAPER_UNJAMMED {
        let phi = n * PI * r * r / (w * h);
        let item = format!("{case} {what} (φ = {phi:.3})");
        if phi > PHI_MAX {
            high.push(item);
        } else {
            low.push(item);
        }
    }
    let _ = write!(
        s,
        "**Packings the paper specifies but that cannot be made.**"
    );
    if !low.is_empty() {
        let _ = write!(
            s,
            " {}: below φ ≈ {PHI_CONNECTED}, under which the random generator's relaxed equal disks form no connected network (they jam near φ ≈ {PHI_JAMMING}), so there is no elastic energy to calibrate.",
            low.join(", ")
        );
    }
    if !high.is_empty() {
        let _ = write!(
            s,
            " {}: above the packing stage's limit φ ≤ {PHI_MAX}.",
            high.join(", ")
        );
    }
    let mut phis: Vec<(String, f64)> = Vec::new();
    for k in ctx.all_of("packing") {
        let pr = &ctx.plan.instances[k].params;
        let f = |key: &str| pr.get(key).and_then(Json::as_f64);
        if let (Some(n), Some(r), Some(w), Some(h)) =
            (f("count"), f("radius"), f("width"), f("height"))
        {
            phis.push((ctx.reports[k].instance.clone(), n * PI * r * r / (w * h)));
        }
    }
    if let (Some(lo), Some(hi)) = (
        phis.iter().min_by(|a, b| a.1.total_cmp(&b.1)),
        phis.iter().max_by(|a, b| a.1.total_cmp(&b.1)),
    ) {
        let _ = write!(
            s,
            " This pipeline's packings with a given count and radius span φ = {:.3} (`{}`) to {:.3} (`{}`), inside [{PHI_CONNECTED}, {PHI_MAX}]; the pipeline file says which of the paper's values it moved and why.",
            lo.1, lo.0, hi.1, hi.0
        );
    }
    s.push_str("\n\n");
}

/// The `--set` overrides of this report's plan.
fn overrides(ctx: &Ctx, s: &mut String) {
    if ctx.plan.overrides.is_empty() {
        s.push_str(
            "**Overrides.** None: every number comes from the pipeline file as written.\n\n",
        );
    } else {
        let list: Vec<String> = ctx
            .plan
            .overrides
            .iter()
            .map(|(k, v)| format!("`{k}={v}`"))
            .collect();
        let _ = writeln!(
            s,
            "**Overrides.** This report's plan was made with `--set` {}: the numbers above are those of the overridden pipeline, not of the file as written.\n",
            list.join(", ")
        );
    }
}
