//! FEM reference stage through the real CLI: the exact uniform
//! case, the independent FEM reference table (docs/method.md, section 1.5) (fixed bottom, with and without 1 cm
//! steel plates), the summary keys external scripts rely on, and bad input →
//! exit 2 naming the parameter.

mod common;
use common::*;

use serde_json::Value;

fn run_stages(stages: &[(&str, &str)]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let mut yaml = String::from("stages:\n");
    for (name, with) in stages {
        yaml += &format!("  {name}:\n    uses: fem_reference\n    with: {with}\n");
    }
    write(dir.path(), "p.yaml", &yaml);
    run_json(dir.path(), "p.yaml", &[])
}

#[test]
fn uniform_case_is_exact_on_linear_and_quadratic() {
    // σ = 1 MPa, E = 30 GPa, ν = 0.3, A = 0.01 m².
    let (s, e, nu, a) = (1.0e6f64, 30.0e9f64, 0.3f64, 0.01f64);
    let strain = s * s * (1.0 - nu * nu) * a / (2.0 * e);
    let stress = s * s * a / (2.0 * e);
    assert!((strain - 0.151667).abs() < 1e-6 && (stress - 0.166667).abs() < 1e-6);
    let doc = run_stages(&[
        ("ls", "{bottom: roller, cells: 20, plane: strain}"),
        ("lp", "{bottom: roller, cells: 13, plane: stress}"),
        (
            "qs",
            "{bottom: roller, cells: 8, plane: strain, elements: quadratic}",
        ),
        (
            "qp",
            "{bottom: roller, cells: 11, plane: stress, elements: quadratic}",
        ),
    ]);
    for (name, exact, n, quad) in [
        ("ls", strain, 20usize, false),
        ("lp", stress, 13, false),
        ("qs", strain, 8, true),
        ("qp", stress, 11, true),
    ] {
        let st = stage(&doc, name);
        for key in [
            "energy_sample",
            "energy_total",
            "triangles",
            "dofs",
            "solve_s",
        ] {
            assert!(st["summary"][key].is_number(), "{name}: `{key}` missing");
        }
        assert!(
            rel(num(st, "energy_sample"), exact) < 1e-9,
            "{name}: {}",
            num(st, "energy_sample")
        );
        assert!(rel(num(st, "energy_total"), exact) < 1e-9, "{name}");
        assert_eq!(
            num(st, "triangles") as usize,
            2 * n * n,
            "{name}: triangles"
        );
        // Roller: uy = 0 on the bottom row, one node pinned horizontally.
        let side = if quad { 2 * n + 1 } else { n + 1 };
        assert_eq!(
            num(st, "dofs") as usize,
            2 * side * side - side - 1,
            "{name}: dofs"
        );
        assert!(num(st, "solve_s") >= 0.0);
    }
}

#[test]
fn fixed_bottom_matches_the_notes_table() {
    let doc = run_stages(&[
        ("c25", "{bottom: fixed, cells: 25}"),
        ("c50", "{bottom: fixed, cells: 50}"),
        ("c100", "{bottom: fixed, cells: 100}"),
    ]);
    let c25 = stage(&doc, "c25");
    let c50 = stage(&doc, "c50");
    let c100 = stage(&doc, "c100");
    assert_eq!(num(c25, "triangles"), 1250.0);
    assert_eq!(num(c100, "triangles"), 20000.0);
    // Fixed bottom: both dofs of the bottom row removed.
    assert_eq!(num(c25, "dofs") as usize, 2 * 26 * 26 - 2 * 26);
    assert!(
        rel(num(c25, "energy_sample"), 0.1478491) < 2e-5,
        "{}",
        num(c25, "energy_sample")
    );
    assert!(
        rel(num(c100, "energy_sample"), 0.1480025) < 2e-5,
        "{}",
        num(c100, "energy_sample")
    );
    // Converging from below towards the extrapolated 0.14802.
    let (e25, e50, e100) = (
        num(c25, "energy_sample"),
        num(c50, "energy_sample"),
        num(c100, "energy_sample"),
    );
    eprintln!("fixed bottom: 25 {e25}, 50 {e50}, 100 {e100}");
    assert!(e25 < e50 && e50 < e100 && e100 < 0.14802 + 1e-6);
    assert!(
        rel(num(c100, "energy_total"), e100) < 1e-9,
        "no plates: total = sample"
    );
}

#[test]
fn plates_approach_the_notes_values() {
    let doc = run_stages(&[
        ("l50", "{bottom: fixed, cells: 50, plate_thickness: 0.01}"),
        ("l100", "{bottom: fixed, cells: 100, plate_thickness: 0.01}"),
        (
            "q50",
            "{bottom: fixed, cells: 50, plate_thickness: 0.01, elements: quadratic, grading: 2.5}",
        ),
    ]);
    let (sample, total) = (0.14577, 0.15133);
    let err = |n: &str, k: &str, r: f64| rel(num(stage(&doc, n), k), r);
    for n in ["l50", "l100", "q50"] {
        eprintln!(
            "{n}: sample {} ({:.1e}), total {} ({:.1e})",
            num(stage(&doc, n), "energy_sample"),
            err(n, "energy_sample", sample),
            num(stage(&doc, n), "energy_total"),
            err(n, "energy_total", total)
        );
    }
    // Linear triangles converge visibly: the error halves or better from 50 to 100 cells.
    assert!(err("l100", "energy_sample", sample) < err("l50", "energy_sample", sample));
    assert!(err("l100", "energy_total", total) < err("l50", "energy_total", total));
    assert!(err("l100", "energy_sample", sample) < 5e-4);
    assert!(err("l100", "energy_total", total) < 5e-4);
    // Graded quadratic elements: within the 5-digit rounding of the references.
    assert!(
        err("q50", "energy_sample", sample) < 5e-5,
        "{}",
        num(stage(&doc, "q50"), "energy_sample")
    );
    assert!(
        err("q50", "energy_total", total) < 5e-5,
        "{}",
        num(stage(&doc, "q50"), "energy_total")
    );
    // The plates store energy of their own.
    let q = stage(&doc, "q50");
    assert!(num(q, "energy_total") > num(q, "energy_sample"));
}

fn bad(with: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &format!("stages:\n  a:\n    uses: fem_reference\n    with: {with}\n"),
    );
    expect_exit_2(dir.path(), with, needles);
}

#[test]
fn bad_inputs_exit_2_naming_the_parameter() {
    bad("{E: 0.0}", &["`E`"]);
    bad("{E: -1.0}", &["`E`"]);
    bad("{nu: 0.5}", &["`nu`"]);
    bad("{width: 0.0}", &["`width`"]);
    bad("{E: .nan}", &["`E`", "NaN"]);
    bad("{plate_nu: .nan}", &["`plate_nu`", "NaN"]);
}

#[test]
fn plate_thinner_than_the_mesh_is_bad_input() {
    // 1 mm plates on a 1 cm mesh (cells: 10): the plate cannot be represented.
    bad(
        "{plate_thickness: 0.001, cells: 10}",
        &["`plate_thickness`"],
    );
}
