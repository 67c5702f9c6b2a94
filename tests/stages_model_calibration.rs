//! The model calibration to a lab sheet (docs/method.md, section 4.5),
//! judged by the calibrated model: a twin whose "lab" is another set of
//! packings than the model's, the calibrated material run on the lab's
//! packings, and a granite sheet this bond model cannot meet.

mod common;
use common::*;

use serde_json::Value;

use bpmcal::bench::calibration::{calibration_pipeline, lab_pipeline, specimens, TWIN_MICRO};

/// Mean and standard error of `key` over the instances of `stage`.
fn ensemble(doc: &Value, stage: &str, key: &str) -> (f64, f64) {
    let v: Vec<f64> = doc["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| {
            s["instance"]
                .as_str()
                .unwrap()
                .starts_with(&format!("{stage}["))
        })
        .map(|s| num(s, key))
        .collect();
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

#[test]
fn twin_calibration_meets_its_targets_and_transfers_to_the_lab_packings() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The "lab": the chosen micro-parameters on the lab's packings
    // (the pipelines are the calibration bench's).
    write(d, "lab.yaml", &lab_pipeline());
    let lab = run_json(d, "lab.yaml", &[]);
    let (e, e_sem) = ensemble(&lab, "ucs", "youngs_modulus");
    let (nu, nu_sem) = ensemble(&lab, "ucs", "poisson_ratio");
    let (ucs, ucs_sem) = ensemble(&lab, "ucs", "peak_stress");
    let (st, st_sem) = ensemble(&lab, "brazil", "tensile_strength_measured");
    // Calibrate on the model's packings, then run the calibrated material
    // on the lab's. UCS/σ_t is known to about 4 % on six packings of this
    // size (strength_ratio_noise), so the UCS tolerance is 5 %.
    write(d, "cal.yaml", &calibration_pipeline([e, nu, ucs, st]));
    let doc = run_json(d, "cal.yaml", &[]);
    let c = stage(&doc, "cal");
    let s = &c["summary"];
    eprintln!("calibration: {s}");
    assert_eq!(s["converged"], true, "{s}");
    for (name, tol) in [
        ("youngs_modulus", 0.02),
        ("poisson_ratio", 0.02),
        ("ucs", 0.05),
        ("tensile_strength", 0.02),
    ] {
        let err = num(c, &format!("{name}_error"));
        assert!(
            err.abs() <= tol,
            "{name}: error {err:+.4} on the model's packings"
        );
    }
    // α is identified to a fraction of a per cent by the modulus.
    assert!(
        rel(num(c, "alpha"), TWIN_MICRO.0) < 0.10,
        "α = {}",
        num(c, "alpha")
    );
    // Transfer: the calibrated model on the lab's packings. The two
    // ensembles' standard errors bound what a calibration on six packings
    // can promise; three of them are allowed.
    let mut lines = Vec::new();
    for (stage_name, key, target, sem) in [
        ("ucs", "youngs_modulus", e, e_sem),
        ("ucs", "poisson_ratio", nu, nu_sem),
        ("ucs", "peak_stress", ucs, ucs_sem),
        ("brazil", "tensile_strength_measured", st, st_sem),
    ] {
        let (got, got_sem) = ensemble(&doc, stage_name, key);
        let err = got / target - 1.0;
        let bound = 3.0 * ((sem / target).powi(2) + (got_sem / got).powi(2)).sqrt();
        lines.push(format!(
            "{key}: {got:.4e} vs {target:.4e} ({:+.1} %, bound {:.1} %)",
            100.0 * err,
            100.0 * bound
        ));
        assert!(
            err.abs() <= bound,
            "{key} transfers with {:+.1} % (bound {:.1} %)",
            100.0 * err,
            100.0 * bound
        );
    }
    eprintln!("transfer to the lab's packings:\n{}", lines.join("\n"));
    // Every downstream result names the calibration it came from.
    assert_eq!(stage(&doc, "ucs[0]")["summary"]["material_source"], "cal");
    // A rerun runs nothing.
    assert_eq!(count(&run_json(d, "cal.yaml", &[]), "ran"), 0);
}

/// The twin of README's "Calibrating to a lab sheet" (first set of
/// `scripts/model_twin.py`, which the calibration bench also runs): α = 1,
/// ν = 0.2, σ_b = 5 MPa, c = 7.5 MPa; the lab's E and ν from static solves
/// of 320 rectangles, its UCS and direct tensile strength from 24; the
/// calibration on 320 + 24 others. The direct test fails in tension alone
/// at this c/σ_b, so it fixes σ_b and UCS then fixes c; with the Brazilian
/// instead, UCS/σ_t hardly moves with c/σ_b (docs/method.md, section 4.5).
#[test]
fn a_twin_with_the_direct_tension_test_recovers_every_micro_parameter_within_ten_per_cent() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("twin.json");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/model_twin.py");
    let o = std::process::Command::new("python3")
        .arg(script)
        .args(["--sets", "1", "--json"])
        .arg(&out)
        .env("BPMCAL", bin())
        .env("BPMCAL_STORE", dir.path().join("store"))
        .output()
        .expect("python3 runs");
    eprintln!("{}", stdout(&o));
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let set = &doc[0];
    let c = &set["calibration"];
    assert_eq!(c["converged"], true, "{c}");
    // The bar: every micro-parameter within 10 % of its chosen
    // value (measured on this set: α 0.0 %, ν +1.2 %, σ_b +0.3 %,
    // c +4.2 %; over three sets, README).
    for name in ["alpha", "nu", "tensile_strength", "cohesion"] {
        let e = set["errors"][name].as_f64().unwrap();
        assert!(e.abs() <= 0.10, "{name}: {:+.1} %", 100.0 * e);
    }
    // Every target within 5 % on the lab's own packings, the Brazilian
    // strength (never fitted) included, and UCS and the direct tensile
    // strength of a 3 × 6 cm specimen within 5 % of the chosen model's.
    for (table, key) in [
        ("transfer", "youngs_modulus"),
        ("transfer", "poisson_ratio"),
        ("transfer", "ucs"),
        ("transfer", "direct"),
        ("transfer", "brazilian"),
        ("large", "bigtrue:peak_stress"),
        ("large", "bigtruedt:peak_stress"),
    ] {
        let e = set[table][key].as_f64().unwrap();
        assert!(e.abs() <= 0.05, "{table} {key}: {:+.1} %", 100.0 * e);
    }
}

#[test]
fn a_granite_sheet_is_refused_with_the_conflict_and_the_closest_reachable_values() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "granite.yaml",
        &format!(
            "stages:\n{}  cal:\n    uses: model_calibration\n    inputs: {{compression: mrect, brazilian: mdisc}}\n    with: {{target_youngs_modulus: 50.0e9, target_poisson_ratio: 0.25, target_ucs: 150.0e6, target_tensile_strength: 10.0e6, packings: 3, platen_velocity: 0.01, ratio_samples: 3}}\n  ucs:\n    uses: compression_test\n    inputs: {{packing: mrect, material: cal}}\n    with: {{platen_velocity: 0.01}}\n",
            specimens("11, 12, 13", "m")
        ),
    );
    let doc = run_json(d, "granite.yaml", &[]);
    let c = stage(&doc, "cal");
    let s = &c["summary"];
    eprintln!("granite: {s}");
    assert_eq!(s["converged"], false);
    let why = s["conflict"].as_str().expect("a conflict is named");
    assert!(why.contains("UCS/σ_t = 15.00"), "{why}");
    assert!(why.contains("closest reachable"), "{why}");
    let [lo, hi] = [0, 1].map(|k| s["strength_ratio_reachable"][k].as_f64().unwrap());
    assert!(lo < hi && hi < 10.0, "reachable UCS/σ_t [{lo}, {hi}]");
    // The tensile strength is still met; the UCS is the ratio's casualty.
    assert!(num(c, "tensile_strength_error").abs() <= 0.02);
    assert!(num(c, "ucs_error") < -0.3);
    // The elastic targets are independent of the conflict.
    assert!(num(c, "youngs_modulus_error").abs() <= 0.02);
    // A test on the closest reachable material says it is one.
    let w = stage(&doc, "ucs[0]")["summary"]["warning"]
        .as_str()
        .unwrap_or("");
    assert!(w.contains("did not meet its targets"), "{w}");
    // One changed target reruns only what it must: the elastic runs and
    // the strength samples at the same scale are cached.
    let again = run_json(d, "granite.yaml", &["--set", "cal.target_ucs=140.0e6"]);
    let c2 = stage(&again, "cal");
    let (runs, ran) = (num(c2, "dem_runs"), num(c2, "dem_runs_ran"));
    eprintln!("changed UCS target: {ran} of {runs} DEM runs ran");
    assert!(ran < 0.5 * runs, "{ran} of {runs} runs ran again");
    assert!(num(c2, "ucs_error") < -0.3);
}

/// With `tensile_test: direct` the tensile strength is the tension test's
/// peak stress on the rectangles; a single strength target is met by the
/// scale of σ_b and c at the start ratio, and the material reproduces it.
#[test]
fn a_direct_tensile_target_alone_is_met_by_the_scale_of_the_strengths() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "direct.yaml",
        &format!(
            "stages:\n{}  cal:\n    uses: model_calibration\n    inputs: {{compression: mrect}}\n    with: {{target_tensile_strength: 2.0e6, tensile_test: direct, cohesion_ratio_start: 2.0, packings: 2, platen_velocity: 0.01}}\n  pull:\n    uses: tension_test\n    inputs: {{packing: mrect, material: cal}}\n    with: {{platen_velocity: 0.01}}\n",
            specimens("11, 12", "m")
        ),
    );
    let doc = run_json(d, "direct.yaml", &[]);
    let c = stage(&doc, "cal");
    eprintln!("direct: {}", c["summary"]);
    assert_eq!(c["summary"]["converged"], true);
    assert!(c["summary"].get("unmet").is_none(), "{}", c["summary"]);
    assert!(num(c, "tensile_strength_error").abs() <= 0.02);
    assert!(rel(num(c, "cohesion") / num(c, "tensile_strength"), 2.0) < 1e-12);
    // The material's tension tests are the calibration's own runs.
    let (mean, _) = ensemble(&doc, "pull", "peak_stress");
    assert!(
        rel(mean, num(c, "tensile_strength_achieved")) < 1e-9,
        "{mean}"
    );
}

/// A calibration that missed a target without any conflict used to say only
/// `converged: false` (measured: a twin at c/σ_b = 1 on 24 packings ended
/// with UCS 8 % off and no reason): `unmet` names the missed target with its
/// error and tolerance, and the phase that hit its evaluation cap.
#[test]
fn a_calibration_that_stops_at_its_evaluation_cap_says_which_target_it_missed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "capped.yaml",
        &format!(
            "stages:\n{}  cal:\n    uses: model_calibration\n    inputs: {{compression: mrect}}\n    with: {{target_tensile_strength: 2.0e6, tensile_strength_tolerance: 1.0e-9, tensile_test: direct, cohesion_ratio_start: 2.0, packings: 2, max_evaluations: 2, platen_velocity: 0.01}}\n",
            specimens("11, 12", "m")
        ),
    );
    let doc = run_json(d, "capped.yaml", &[]);
    let c = stage(&doc, "cal");
    let s = &c["summary"];
    eprintln!("capped: {s}");
    assert_eq!(s["converged"], false);
    assert!(s.get("conflict").is_none(), "{s}");
    let unmet = s["unmet"].as_str().unwrap();
    let err = num(c, "tensile_strength_error");
    assert!(err.abs() > 1e-9, "{err}");
    for needle in [
        format!("tensile_strength: relative error {err:+.3e} against a tolerance of 1e-9"),
        "the strengths phase stopped at max_evaluations = 2".to_string(),
    ] {
        assert!(unmet.contains(&needle), "`{needle}` not in `{unmet}`");
    }
    // the two of the strengths phase and the (uncapped) verification
    assert_eq!(num(c, "evaluations"), 3.0);
    // and an audit of the material says it too
    let material = c["outputs"]["material"].as_str().unwrap();
    let audit = ok(&bpmcal(d, &["audit", material]));
    assert!(
        audit.contains(&format!("converged false; not met: {unmet}")),
        "{audit}"
    );
}

/// Packings of the G_f twin: 3 × 3 cm, grains 0.3–0.55 mm (≈ 1 380 disks).
fn fine(name: &str, seed: &str) -> String {
    format!(
        "  {name}:\n    uses: packing\n    with: {{method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.03, height: 0.03}}\n    sweep: {{seed: [{seed}]}}\n"
    )
}

/// The softening bond of the G_f twin's "lab" (σ_b*, c*, G_f*).
const TRUE_BOND: &str = "alpha: 1.0, nu: 0.2, tensile_strength: 3.0e6, cohesion: 6.0e6, bond_law: softening, fracture_energy: 20.0, platen_velocity: 0.01";

/// A twin of the full calibration with G_f: the "lab" is the softening
/// model (σ_b* = 3 MPa, c* = 6 MPa, G_f* = 20 J/m²) on packings the
/// calibration never sees: its direct tensile strength (two packings,
/// seeds 91, 92) and the curve of a notched direct tension test (seed 99).
/// The calibration (its own packings 7, 8 and 17; seeds chosen before the
/// runs) finds σ_b with the brittle bond, G_f with those strengths, the
/// strengths again with the softening bond and G_f again: G_f* within its
/// 2σ, σ ≤ 15 % of G_f, σ_b within 10 % of σ_b*, the tensile target met,
/// and the calibrated material, run on the lab's notched specimen, gives
/// back its curve's peak (10 %) and its work within what G_f's 2σ moves it.
#[test]
fn a_twin_with_a_fracture_curve_recovers_gf_and_the_strengths_and_transfers() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let notched = "notch_depth: 0.006, stop_drop: 1.0e-6, max_strain: 9.0e-4";
    write(
        d,
        "lab.yaml",
        &format!(
            "stages:\n{}{}  truth:\n    uses: tension_test\n    inputs: {{packing: xpack}}\n    with: {{{TRUE_BOND}, {notched}}}\n  labpull:\n    uses: tension_test\n    inputs: {{packing: labrect}}\n    with: {{{TRUE_BOND}}}\n",
            fine("xpack", "99"),
            fine("labrect", "91, 92")
        ),
    );
    let lab = run_json(d, "lab.yaml", &[]);
    let (target, _) = ensemble(&lab, "labpull", "peak_stress");
    let truth = stage(&lab, "truth");
    let o = bpmcal(
        d,
        &[
            "export",
            truth["outputs"]["series"].as_str().unwrap(),
            "--columns",
            "axial_strain,axial_stress",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let curve = stdout(&o).replacen("axial_strain,axial_stress", "strain,stress", 1);
    write(d, "curve.csv", &curve);
    let a1 = work_to(&curve, 9.0e-4);

    write(
        d,
        "cal.yaml",
        &format!(
            "stages:\n{}{}  cal:\n    uses: model_calibration\n    inputs: {{compression: mrect, fracture: fpack}}\n    with: {{target_tensile_strength: {target:e}, tensile_test: direct, cohesion_ratio_start: 2.0, nu_start: 0.2, packings: 2, platen_velocity: 0.01, fracture_curve: curve.csv, fracture_final_strain: 9.0e-4, fracture_notch_depth: 0.006, gf_low: 5.0, gf_high: 60.0}}\n  check:\n    uses: tension_test\n    inputs: {{packing: xpack, material: cal}}\n    with: {{platen_velocity: 0.01, {notched}}}\n",
            fine("mrect", "7, 8"),
            fine("fpack", "17") + &fine("xpack", "99"),
        ),
    );
    let doc = run_json(d, "cal.yaml", &[]);
    let c = stage(&doc, "cal");
    eprintln!("G_f twin: {}", c["summary"]);
    let (gf, std) = (num(c, "fracture_energy"), num(c, "fracture_energy_std"));
    assert_eq!(c["summary"]["bond_law"], "softening");
    assert_eq!(c["summary"]["converged"], true);
    assert!(
        (gf - 20.0).abs() <= 2.0 * std,
        "G_f {gf} ± {std} against 20"
    );
    // σ with the default ensemble of 6: 9–13.5 % of G_f over five lab
    // specimens (scripts/model_gf_twin_scatter.sh), 0.8 of their scatter;
    // the 10 % goal needs a larger specimen.
    assert!(std <= 0.15 * gf, "σ {std} of G_f {gf}");
    assert!(
        rel(num(c, "tensile_strength"), 3.0e6) < 0.10,
        "σ_b {}",
        num(c, "tensile_strength")
    );
    assert!(num(c, "tensile_strength_error").abs() <= 0.02);
    assert!(
        num(c, "fracture_rounds") >= 2.0,
        "the strengths were recalibrated with G_f"
    );
    // The calibrated model on the lab's own notched specimen.
    let check = stage(&doc, "check");
    assert_eq!(check["summary"]["material_source"], "cal");
    let o = bpmcal(
        d,
        &[
            "export",
            check["outputs"]["series"].as_str().unwrap(),
            "--columns",
            "axial_strain,axial_stress",
        ],
    );
    let af = work_to(&stdout(&o), 9.0e-4);
    let (peak, peak_truth) = (num(check, "peak_stress"), num(truth, "peak_stress"));
    eprintln!("transfer: peak {peak} against {peak_truth}, work to 9e-4 {af} against {a1}");
    assert!(
        rel(peak, peak_truth) < 0.10,
        "peak {peak} against {peak_truth}"
    );
    // The lab specimen's work differs from its curve's by what the G_f
    // error does to it (slope × δG_f): within slope × 2σ.
    let slope = num(c, "fracture_energy_slope");
    assert!(
        (af - a1).abs() <= 2.0 * std * slope,
        "A_f {af} against A_1 {a1}: beyond 2σ × slope = {}",
        2.0 * std * slope
    );
}

/// ∫ σ dε of a `strain,stress` CSV (header row) to `end` (trapezoids,
/// the last one cut at `end`).
fn work_to(csv: &str, end: f64) -> f64 {
    let pts: Vec<(f64, f64)> = csv
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| {
            let (e, s) = l.split_once(',').unwrap();
            (e.parse().unwrap(), s.parse().unwrap())
        })
        .collect();
    let mut w = 0.0;
    for p in pts.windows(2) {
        let ((e0, s0), (e1, s1)) = (p[0], p[1]);
        if e0 >= end {
            break;
        }
        let e1c = e1.min(end);
        let s1c = s0 + (s1 - s0) * (e1c - e0) / (e1 - e0);
        w += 0.5 * (s0 + s1c) * (e1c - e0);
    }
    w
}

/// A fracture curve without the `fracture` input is refused before any run,
/// naming the input and the parameter that asks for it (it once named
/// `packings` = 1, which the user had not set).
#[test]
fn a_fracture_curve_without_a_fracture_packing_names_the_input_and_fracture_curve() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "curve.csv",
        "strain,stress\n0.0,0.0\n1.0e-4,2.0e6\n2.0e-4,0.0\n",
    );
    write(
        d,
        "nofrac.yaml",
        &format!(
            "stages:\n{}  cal:\n    uses: model_calibration\n    inputs: {{compression: mrect}}\n    with: {{target_tensile_strength: 2.0e6, tensile_test: direct, packings: 2, fracture_curve: curve.csv, fracture_final_strain: 2.0e-4}}\n",
            specimens("11, 12", "m")
        ),
    );
    let o = bpmcal(d, &["run", "nofrac.yaml"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("input `fracture` has 0 packing(s), `fracture_curve`")
            && !err.contains("`packings` = 1"),
        "{err}"
    );
}
