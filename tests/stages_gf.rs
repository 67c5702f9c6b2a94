//! G_f calibration stage through the real CLI (issue 7): the twin experiment
//! (a curve made by a compression run at a known G_f* is inverted back), a
//! rerun with only the tolerance tightened running only new evaluations, and
//! bad input → exit 2.
//!
//! G_f* = 1.5 J/m², not 0.5: on this 1916-disk specimen (α = 1.2, paper
//! section) A_f(G_f) to strain 5e-4 is flat within its noise for G_f ≲ 0.7
//! (measured 1492, 1497, 1478, 1439, 1471, 1450, 1452, 1487 J/m³ for G_f =
//! 0.05 … 0.7) and rises clearly above it (1552, 1760, 1971 at 1.0, 1.5, 2.0).

mod common;
use common::*;

use serde_json::Value;
use std::path::Path;
use std::sync::OnceLock;

const G_STAR: f64 = 1.5;

const PACK: &str = "  cpack:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}\n";

/// `bpmcal export` without the `#` provenance lines.
fn export(dir: &Path, file: &str, cols: Option<&str>) -> String {
    let mut args = vec!["export", file];
    if let Some(c) = cols {
        args.extend(["--columns", c]);
    }
    let o = bpmcal(dir, &args);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    stdout(&o)
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| format!("{l}\n"))
        .collect()
}

/// History rows: (gf, a_model, f, cached, role). Whether an evaluation was
/// found cached is a run fact: the instance's telemetry, one entry per row.
fn history(text: &str, doc: &Value) -> Vec<(f64, f64, f64, bool, String)> {
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "iteration,gf,a_model,f,role");
    let cached = stage(doc, "gf")["telemetry"]["evaluation_cached"]
        .as_array()
        .expect("telemetry lists evaluation_cached")
        .clone();
    let rows: Vec<_> = lines
        .enumerate()
        .map(|(k, l)| {
            let c: Vec<&str> = l.split(',').collect();
            (
                c[1].parse().unwrap(),
                c[2].parse().unwrap(),
                c[3].parse().unwrap(),
                cached[k].as_bool().unwrap(),
                c[4].to_string(),
            )
        })
        .collect();
    assert_eq!(rows.len(), cached.len(), "one telemetry entry per row");
    rows
}

struct Twin {
    first: Value,
    second: Value,
    history_first: String,
    history_second: String,
}

fn twin() -> &'static Twin {
    static TWIN: OnceLock<Twin> = OnceLock::new();
    TWIN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        // The "experiment": the model itself at G_f*, a bit past the peak
        // (peak near strain 2e-4).
        write(
            d,
            "truth.yaml",
            &format!("stages:\n{PACK}  truth:\n    uses: compression_test\n    inputs: {{packing: cpack}}\n    with: {{alpha: 1.2, nu: 0.22, fracture_energy: {G_STAR}, stop_drop: 1.0e-6, max_strain: 5.2e-4}}\n"),
        );
        let t = run_json(d, "truth.yaml", &[]);
        let series = stage(&t, "truth")["outputs"]["series"]
            .as_str()
            .unwrap()
            .to_string();
        let csv = export(d, &series, Some("axial_strain,axial_stress"));
        let csv = csv.replacen("axial_strain,axial_stress", "strain,stress", 1);
        write(d, "curve.csv", &csv);
        // The template has no fracture_energy; the range does not put G_f* on
        // a bisection node.
        write(
            d,
            "gf.yaml",
            &format!("stages:\n{PACK}  tmpl:\n    uses: compression_test\n    inputs: {{packing: cpack}}\n    with: {{alpha: 1.2, nu: 0.22, max_strain: 1.0e-4}}\n  gf:\n    uses: gf_calibration\n    inputs: {{template: tmpl}}\n    with: {{curve: curve.csv, x_unit: \"1\", y_unit: Pa, final_strain: 5.0e-4, gf_low: 0.4, gf_high: 2.4, gf_tolerance: 0.05, f_tolerance: 1.0e-9}}\n"),
        );
        let first = run_json(d, "gf.yaml", &[]);
        let second = run_json(d, "gf.yaml", &["--set", "gf.gf_tolerance=0.01"]);
        let h = |doc: &Value| {
            export(
                d,
                stage(doc, "gf")["outputs"]["history"].as_str().unwrap(),
                None,
            )
        };
        Twin {
            history_first: h(&first),
            history_second: h(&second),
            first,
            second,
        }
    })
}

#[test]
fn twin_experiment_recovers_the_fracture_energy() {
    let t = twin();
    for (doc, hist) in [(&t.first, &t.history_first), (&t.second, &t.history_second)] {
        let g = stage(doc, "gf");
        for key in [
            "gf",
            "evaluations",
            "f_at_root",
            "bracket_low",
            "bracket_high",
        ] {
            assert!(
                g["summary"][key].is_number(),
                "`{key}` missing: {}",
                g["summary"]
            );
        }
        let gf = num(g, "gf");
        let f_noise = num(g, "f_noise");
        assert!(num(g, "bracket_low") <= gf && gf <= num(g, "bracket_high"));
        let fb = g["summary"]["final_bracket"].as_array().unwrap();
        assert!(fb[0].as_f64().unwrap() <= gf && gf <= fb[1].as_f64().unwrap());
        // The root's residual is below the measured noise of f.
        assert!(
            num(g, "f_at_root").abs() <= f_noise,
            "f {} vs noise {f_noise}",
            num(g, "f_at_root")
        );
        // G_f* within 2 %, or within the noise of f mapped to G_f through
        // the mean slope of A_f over the bracket.
        let h = history(hist, doc);
        let b: Vec<_> = h.iter().filter(|r| r.4 == "bracket").collect();
        let slope = (b[1].1 - b[0].1) / (b[1].0 - b[0].0);
        assert!(slope > 0.0, "A_f rises with G_f over the bracket");
        let err = (gf - G_STAR).abs();
        let noise_gf = f_noise / slope;
        eprintln!(
            "gf {gf} (error {:.2} %), f_noise {f_noise} J/m³ → ±{noise_gf:.3} J/m², evaluations {}",
            100.0 * err / G_STAR,
            num(g, "evaluations")
        );
        assert!(
            err <= 0.02 * G_STAR || err <= noise_gf,
            "G_f {gf} vs G_f* {G_STAR}: error {err}, noise ±{noise_gf}"
        );
    }
}

#[test]
fn tighter_tolerance_runs_only_new_evaluations() {
    let t = twin();
    let (a, b) = (stage(&t.first, "gf"), stage(&t.second, "gf"));
    let (n1, n2) = (num(a, "evaluations"), num(b, "evaluations"));
    assert_eq!(num(a, "evaluations_run"), n1, "a cold run runs everything");
    assert!(
        n2 > n1,
        "the tighter tolerance needs more evaluations ({n1} → {n2})"
    );
    assert_eq!(num(b, "evaluations_cached"), n1);
    assert_eq!(num(b, "evaluations_run"), n2 - n1);
    let (h1, h2) = (
        history(&t.history_first, &t.first),
        history(&t.history_second, &t.second),
    );
    let n1 = n1 as usize;
    for (x, y) in h1[..n1].iter().zip(&h2[..n1]) {
        assert_eq!((x.0, x.1, x.2), (y.0, y.1, y.2), "same path, same values");
        assert!(y.3, "G_f = {} was rerun", y.0);
    }
    assert!(h2[n1..n2 as usize].iter().all(|r| !r.3));
}

#[test]
fn bracket_keys_are_the_final_bracket_as_declared() {
    // stages/gf_calibration.yaml: bracket_low / bracket_high are "G_f of the
    // final bracket's lower / upper end".
    let g = stage(&twin().first, "gf");
    let fb = g["summary"]["final_bracket"].as_array().unwrap();
    assert_eq!(
        (num(g, "bracket_low"), num(g, "bracket_high")),
        (fb[0].as_f64().unwrap(), fb[1].as_f64().unwrap()),
        "bracket_low/high are the initial (expanded) range, not the final bracket"
    );
}

fn bad(csv: &str, with: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "c.csv", csv);
    write(
        dir.path(),
        "p.yaml",
        &format!("stages:\n  p:\n    uses: packing\n    with: {{method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}}\n  tmpl:\n    uses: compression_test\n    inputs: {{packing: p}}\n    with: {{alpha: 1.0, max_strain: 1.0e-5}}\n  gf:\n    uses: gf_calibration\n    inputs: {{template: tmpl}}\n    with: {with}\n"),
    );
    expect_exit_2(dir.path(), with, needles);
}

#[test]
fn bad_inputs_exit_2_naming_the_problem() {
    let ok = "strain,stress\n0,0\n1e-4,1e6\n2e-4,1e6\n";
    let w = |extra: &str| {
        format!("{{curve: c.csv, x_unit: \"1\", y_unit: Pa, final_strain: 1.0e-4{extra}}}")
    };
    bad(
        "strain,stress\n0,0\n1e-4,1e6\n0.5e-4,2e6\n2e-4,1e6\n",
        &w(""),
        &["`strain`", "monotone"],
    );
    bad("strain,stress\n0,0\n", &w(""), &["at least two points"]);
    bad(
        ok,
        "{curve: c.csv, x_unit: \"1\", y_unit: Pa, final_strain: 3.0e-4}",
        &["`final_strain`", "beyond"],
    );
    bad(
        ok,
        &w(", gf_low: 2.0, gf_high: 1.0"),
        &["gf_low", "gf_high"],
    );
    bad(
        "strain,sigma\n0,0\n1e-4,1e6\n2e-4,1e6\n",
        &w(""),
        &["column `stress`"],
    );
    bad(
        ok,
        "{curve: c.csv, y_unit: Pa, final_strain: 1.0e-4}",
        &["`x_unit`"],
    );
}
