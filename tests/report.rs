//! `bpmcal report`: the paper's figures and REPORT.md from a small pipeline,
//! a no-op rerun, and a rerun of only what a parameter change affects
//!.

mod common;
use common::*;

use std::path::Path;
use std::time::Instant;

/// A small version of `pipelines/default.yaml` without the G_f calibration:
/// four random packings of 2000 to 3200 particles, a coarse FEM reference,
/// elastic runs, the α fit, a small compression test and its statistics.
const SMALL: &str = r#"
name: small_report
params:
  E: 30.0e9
  nu: 0.22
  pressure: 1.0e6
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.1, height: 0.1}
    sweep: {count: [2000, 2400, 2800, 3200]}
  fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller, triangles: 2000}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}
  alpha:
    uses: alpha_fit
    inputs: {elastic: elastic, fem: fem}
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}
  compression:
    uses: compression_test
    inputs: {packing: cpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}"}
  fracture:
    uses: fracture_statistics
    inputs: {compression: compression}
    with: {state: end}
"#;

/// (ran, cached) from the CLI's summary line.
fn counts(out: &str) -> (usize, usize) {
    let line = out
        .lines()
        .find(|l| l.starts_with("report:"))
        .unwrap_or_else(|| panic!("no summary line in:\n{out}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    let ran = words[1].parse().expect("ran count");
    let cached = words[4].parse().expect("cached count");
    (ran, cached)
}

fn report(dir: &Path, extra: &[&str]) -> (String, f64) {
    let mut args = vec!["report", "p.yaml", "--out", "out"];
    args.extend_from_slice(extra);
    let t0 = Instant::now();
    let o = bpmcal(dir, &args);
    let wall = t0.elapsed().as_secs_f64();
    assert!(
        o.status.success(),
        "report failed: {}\n{}",
        stderr(&o),
        stdout(&o)
    );
    (stdout(&o), wall)
}

/// The bpmcal cell (third column) of the REPORT.md row starting with `quantity`.
fn row_value(md: &str, quantity: &str) -> String {
    let line = md
        .lines()
        .find(|l| l.starts_with(&format!("| {quantity}")))
        .unwrap_or_else(|| panic!("no row `{quantity}` in REPORT.md:\n{md}"));
    let cells: Vec<&str> = line.split(" | ").collect();
    cells[2].trim().to_string()
}

/// The leading number of a cell (e.g. "0.1517 N·m (…)" → 0.1517).
fn lead_number(cell: &str) -> f64 {
    let s: String = cell
        .trim_start_matches('(')
        .chars()
        .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | '-' | 'e' | '+'))
        .collect();
    s.parse()
        .unwrap_or_else(|_| panic!("`{cell}` does not start with a number"))
}

#[test]
fn report_figures_table_and_incremental_reruns() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "p.yaml", SMALL);

    let (out, wall) = report(d, &[]);
    println!("cold report: {wall:.2} s\n{out}");
    let (ran, _) = counts(&out);
    // 4 packings, fem, 4 elastic runs, alpha, cpack, compression, fracture
    assert_eq!(ran, 13, "{out}");

    // Every figure the pipeline has stages for, as PNG and SVG.
    let figs = [
        ("calibration_check", "target E"),
        ("fig2_strain_energy", "mean neighbour number"),
        ("fig3_calibration", "after calibration"),
        ("fig4_alpha", "correction factor"),
        ("fig5_stress_strain", "axial strain"),
        ("fig6_fracture_field", "x (mm)"),
    ];
    for (stem, label) in figs {
        let png = std::fs::read(d.join("out").join(format!("{stem}.png")))
            .unwrap_or_else(|e| panic!("{stem}.png: {e}"));
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png signature");
        assert!(png.len() > 10_000, "{stem}.png is {} bytes", png.len());
        let svg = std::fs::read_to_string(d.join("out").join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{stem}.svg is not SVG");
        assert!(svg.contains(label), "{stem}.svg lacks the label `{label}`");
    }
    // No G_f stage: no G_f figures.
    assert!(!d.join("out/gf_root_search.png").exists());
    assert!(!d.join("out/gf_curves.png").exists());

    let md = std::fs::read_to_string(d.join("out/REPORT.md")).unwrap();
    println!("{md}");
    assert!(md.contains("pipeline `small_report`"));
    // σ²(1−ν²)A/(2E) at ν = 0.22: 0.158600 J/m.
    let fem = lead_number(&row_value(&md, "FEM energy L_e, specimen"));
    assert!((fem - 0.1586).abs() < 0.0002, "FEM energy {fem}");
    // The calibration check comes first: the compression test's model
    // modulus against E/(1−ν²).
    let check = md.find("## Calibration check").expect("calibration check");
    assert!(check < md.find("## Paper versus bpmcal").unwrap());
    let row = md
        .lines()
        .find(|l| l.starts_with("| `compression` |"))
        .expect("calibration check row");
    let cells: Vec<&str> = row.split(" | ").collect();
    assert!(cells[1].contains("exact_specimen"), "{row}");
    assert_eq!(lead_number(cells[3]), 31.53, "{row}");
    let err = lead_number(cells[5]);
    assert!(err.abs() < 1.0, "modulus error {err} %: {row}");
    assert!(cells[8].starts_with("yes"), "quasi-static: {row}");
    for q in [
        "fit L_p = a·N_c^−b: a",
        "fit exponent b",
        "fit correlation R",
        "α(N_c) = c·N_c^−b: coefficient c",
        "α(5)",
        "worst \\|L_p/L_e − 1\\| after calibration",
        "peak axial stress",
        "fracture degree D",
        "crack angle",
    ] {
        let v = lead_number(&row_value(&md, q));
        assert!(v.is_finite(), "{q}: {v}");
    }
    let dd = row_value(&md, "fracture gradient DD");
    assert!(dd.starts_with('(') && dd.contains("1/m²"), "{dd}");
    assert!(row_value(&md, "fracture energy G_f").contains("not in this pipeline"));
    // Every number row links to a manifest in the store.
    assert!(md.contains("](../.bpmcal/instances/"), "links to manifests");
    assert!(
        md.contains("](../.bpmcal/objects/"),
        "links to Parquet objects"
    );
    for stem in ["fig2_strain_energy", "fig6_fracture_field"] {
        assert!(md.contains(&format!("]({stem}.png)")), "{stem} embedded");
    }
    assert!(md.contains("| `pack` | 4 |"), "per-case table");
    assert!(md.contains("## Candidate laws"));
    // Why bpmcal differs, from the runs: the fit's packings, their tol and
    // N_c range, b against the paper's in standard errors, no overrides.
    let why = &md[md
        .find("## Why bpmcal differs from the paper")
        .expect("why section")..];
    let why = &why[..why[3..].find("\n## ").unwrap() + 3];
    assert!(
        why.contains(
            "The α fit's 4 packings were made with `method` random and bond tolerance `tol` 0.0"
        ),
        "{why}"
    );
    let b = lead_number(&row_value(&md, "fit exponent b"));
    assert!(why.contains(&format!("b = {b:.3} ±")), "b {b}: {why}");
    assert!(
        why.contains("case 2 N = 5000 at r = 0.728 mm (φ = 0.832"),
        "{why}"
    );
    assert!(why.contains("**Overrides.** None"), "{why}");
    // N_c recounted from the disks at tol 0 is the packings' own N_c.
    let spans = why.split("N_c spans ").nth(1).unwrap();
    let spans = &spans[..spans.find(". N_c counts").unwrap()];
    assert!(
        why.contains(&format!("tol 0: N_c {spans}")),
        "{spans}: {why}"
    );

    // A no-op rerun runs nothing.
    let (out2, wall2) = report(d, &[]);
    println!("no-op report: {wall2:.3} s");
    let (ran2, cached2) = counts(&out2);
    assert_eq!(ran2, 0, "{out2}");
    assert_eq!(cached2, ran, "{out2}");
    let md2 = std::fs::read_to_string(d.join("out/REPORT.md")).unwrap();
    assert_eq!(md, md2, "REPORT.md is a function of the artifacts");

    // One packing parameter of the compression specimen: only it and what
    // depends on it (compression, fracture) rerun.
    let (out3, wall3) = report(d, &["--set", "cpack.seed=4"]);
    println!("after --set cpack.seed=4: {wall3:.2} s\n{out3}");
    let (ran3, cached3) = counts(&out3);
    assert_eq!(ran3, 3, "cpack, compression, fracture: {out3}");
    assert_eq!(cached3, ran - 3, "{out3}");
    let md3 = std::fs::read_to_string(d.join("out/REPORT.md")).unwrap();
    assert!(
        md3.contains("**Overrides.** This report's plan was made with `--set` `cpack.seed=4`"),
        "the override is recorded"
    );
}

#[test]
fn report_of_a_pipeline_without_reported_stages() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        r#"
name: packings_only
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 10, ny: 11, radius: 1.0e-3, tol: 1.0e-6}
"#,
    );
    let (out, _) = report(d, &[]);
    assert_eq!(counts(&out).0, 0, "{out}");
    let md = std::fs::read_to_string(d.join("out/REPORT.md")).unwrap();
    assert!(row_value(&md, "fit exponent b").contains("not in this pipeline"));
    assert!(row_value(&md, "crack angle").contains("not in this pipeline"));
    assert!(!d.join("out/fig2_strain_energy.png").exists());
}

/// A model calibration is shown as a table (targets, micro-parameters, the
/// cost) and a figure (each target's error over the evaluations).
#[test]
fn report_shows_a_model_calibration_as_a_table_and_a_figure() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        "name: lab\nstages:\n  rect:\n    uses: packing\n    with: {method: random, count: 300, packing_fraction: 0.95, width: 0.01, height: 0.02}\n    sweep: {seed: [1, 2]}\n  cal:\n    uses: model_calibration\n    inputs: {compression: rect}\n    with: {target_youngs_modulus: 20.0e9, target_poisson_ratio: 0.1, packings: 2}\n",
    );
    report(d, &[]);
    let md = std::fs::read_to_string(d.join("out/REPORT.md")).unwrap();
    assert!(md.contains("## Calibration to a lab sheet"), "{md}");
    let row = md
        .lines()
        .find(|l| l.starts_with("| Young's modulus (in-plane)"))
        .unwrap_or_else(|| panic!("no modulus row:\n{md}"));
    assert!(
        row.contains("2e10") || row.contains("2.000e10") || row.contains("20"),
        "{row}"
    );
    assert!(md.contains("| α |"), "{md}");
    assert!(md.contains("Converged: true"), "{md}");
    assert!(d.join("out/model_calibration.png").exists());
    assert!(d.join("out/model_calibration.svg").exists());
}
