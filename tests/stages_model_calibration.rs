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
    assert!(num(c, "tensile_strength_error").abs() <= 0.02);
    assert!(rel(num(c, "cohesion") / num(c, "tensile_strength"), 2.0) < 1e-12);
    // The material's tension tests are the calibration's own runs.
    let (mean, _) = ensemble(&doc, "pull", "peak_stress");
    assert!(
        rel(mean, num(c, "tensile_strength_achieved")) < 1e-9,
        "{mean}"
    );
}
