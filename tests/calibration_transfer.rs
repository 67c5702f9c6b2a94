//! Calibration that transfers: α fitted on 10 × 10 cm packings, applied to
//! specimens the fit never saw (another size, grading, packing fraction and
//! seed; E and ν chosen here, not the defaults), must make the model behave
//! like the material: the specimen's own continuum energy is reproduced, the
//! static modulus is E/(1−ν²) (plane strain), and the dynamic compression
//! test measures that modulus (docs/method.md, sections 1.4 and 4.2).

mod common;
use common::*;

use serde_json::Value;
use std::sync::OnceLock;

const E: f64 = 50.0e9;
const NU: f64 = 0.25;

/// The α fit shared by the tests: four single-size φ = 1 packings of the
/// 10 × 10 cm sample at the pipeline's E and ν, their FEM reference and
/// elastic runs.
macro_rules! fit_stages {
    () => {
        r#"  fitpack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.1, height: 0.1}
    sweep: {count: [1500, 2000, 2500, 3000]}
  fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", bottom: roller, triangles: 2000, error_estimate: false}
  el:
    uses: elastic_run
    inputs: {packing: fitpack}
    with: {E: "${E}", nu: "${nu}", bottom: roller}
  alpha:
    uses: alpha_fit
    inputs: {elastic: el, fem: fem}
    with: {verify: false}
"#
    };
}

/// Fit on four single-size φ = 1 packings of the 10 × 10 cm sample; five
/// unseen specimens (zip sweep); a static and two dynamic elastic
/// measurements of the first one.
const PIPELINE: &str = concat!(
    r#"
name: transfer
params: {E: 50.0e9, nu: 0.25}
stages:
"#,
    fit_stages!(),
    r#"  spec:
    uses: packing
    with: {method: random, distribution: uniform}
    sweep_mode: zip
    sweep:
      width: [0.04, 0.05, 0.06, 0.03, 0.05]
      height: [0.08, 0.10, 0.06, 0.06, 0.05]
      r_min: [0.5e-3, 0.6e-3, 0.4e-3, 0.3e-3, 0.7e-3]
      r_max: [0.9e-3, 1.1e-3, 1.0e-3, 0.6e-3, 0.9e-3]
      packing_fraction: [0.90, 0.895, 0.93, 0.88, 1.0]
      seed: [21, 22, 23, 24, 25]
  # The first specimen again, by itself, with its own continuum (same W,
  # H, E, ν, bottom).
  first:
    uses: packing
    with: {method: random, distribution: uniform, width: 0.04, height: 0.08, r_min: 0.5e-3, r_max: 0.9e-3, packing_fraction: 0.90, seed: 21}
  spec_fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", width: 0.04, height: 0.08, bottom: roller, triangles: 2000, error_estimate: false}
  spec_el:
    uses: elastic_run
    inputs: {packing: first, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", bottom: roller}
  spec_static:
    uses: elastic_run
    inputs: {packing: first, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", bottom: roller, load: platen}
  ub:
    uses: compression_test
    inputs: {packing: first, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", unbreakable: true, max_strain: 1.0e-4, output_interval: 20}
    sweep: {platen_velocity: [0.005, 0.00125]}
  comp:
    uses: compression_test
    inputs: {packing: spec, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", tensile_strength: 8.0e6, cohesion: 20.0e6}
"#
);

fn doc() -> &'static (tempfile::TempDir, Value) {
    static DOC: OnceLock<(tempfile::TempDir, Value)> = OnceLock::new();
    DOC.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "p.yaml", PIPELINE);
        let d = run_json(dir.path(), "p.yaml", &[]);
        (dir, d)
    })
}

#[test]
fn exact_alpha_of_another_size_and_nu_reproduces_its_own_continuum_energy() {
    let (_, d) = doc();
    let el = stage(d, "spec_el");
    assert_eq!(el["summary"]["alpha_source"], "exact_specimen");
    let lp = num(el, "strain_energy");
    let le = num(stage(d, "spec_fem"), "energy_sample");
    eprintln!(
        "specimen L_p {lp:.9e} vs its own L_e {le:.9e}: {:.2e}",
        rel(lp, le)
    );
    assert!(rel(lp, le) < 1e-6, "L_p {lp} vs L_e {le}");
    // Dividing by the fit's 10 × 10 cm energy instead would be off by the
    // area ratio (0.1·0.1)/(0.04·0.08) = 3.1.
    let le_fit = num(stage(d, "fem"), "energy_sample");
    assert!(le_fit / le > 3.0);
}

#[test]
fn calibrated_static_modulus_is_the_plane_strain_modulus() {
    let (_, d) = doc();
    let s = stage(d, "spec_static");
    let target = E / (1.0 - NU * NU);
    let es = num(s, "effective_modulus");
    eprintln!(
        "static modulus {es:.6e} vs E/(1−ν²) {target:.6e}: {:+.3e}",
        es / target - 1.0
    );
    assert!(rel(es, target) < 1e-6);
}

#[test]
fn unbreakable_compression_modulus_equals_the_static_modulus_default_and_slowed() {
    let (_, d) = doc();
    let es = num(stage(d, "spec_static"), "effective_modulus");
    for inst in ["ub[0]", "ub[1]"] {
        let u = stage(d, inst);
        let em = num(u, "youngs_modulus");
        eprintln!(
            "{inst}: compression modulus {em:.6e} vs static {es:.6e}: {:+.3} %, modulus_error {:+.3} %",
            100.0 * (em / es - 1.0),
            100.0 * num(u, "modulus_error")
        );
        assert!(rel(em, es) < 0.01, "{inst}: {em} vs static {es}");
        assert!(u["summary"].get("warning").is_none(), "{}", u["summary"]);
    }
}

#[test]
fn unseen_specimens_measure_the_target_modulus_within_two_percent() {
    let (_, d) = doc();
    let target = E / (1.0 - NU * NU);
    let mut worst: f64 = 0.0;
    for k in 0..5 {
        let c = stage(d, &format!("comp[{k}]"));
        let err = num(c, "modulus_error");
        assert!(rel(num(c, "target_modulus"), target) < 1e-12);
        eprintln!(
            "comp[{k}]: {} particles, α {:.4} ({}), E {:.4e}, modulus_error {:+.3} %, ν_model {:.3}, peak {:.3e}",
            num(c, "particles"),
            num(c, "alpha"),
            c["summary"]["alpha_source"],
            num(c, "youngs_modulus"),
            100.0 * err,
            num(c, "poisson_ratio"),
            num(c, "peak_stress")
        );
        worst = worst.max(err.abs());
    }
    eprintln!(
        "worst |modulus_error| over 5 unseen specimens: {:.3} %",
        100.0 * worst
    );
    assert!(worst < 0.02, "worst modulus error {worst}");
}

fn mismatch(with: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let text = PIPELINE.replace(
        "    with: {E: \"${E}\", nu: \"${nu}\", tensile_strength: 8.0e6, cohesion: 20.0e6}",
        &format!("    with: {with}"),
    );
    assert_ne!(text, PIPELINE);
    write(dir.path(), "p.yaml", &text);
    expect_exit_2(dir.path(), with, needles);
    assert!(
        !dir.path().join(".bpmcal/objects").exists()
            || std::fs::read_dir(dir.path().join(".bpmcal/objects"))
                .unwrap()
                .next()
                .is_none(),
        "{with}: something ran before the refusal"
    );
}

#[test]
fn alpha_fit_with_another_nu_or_e_than_the_test_is_exit_2_before_anything_runs() {
    mismatch(
        "{E: \"${E}\", nu: 0.22}",
        &["`nu`", "0.22", "0.25", "`comp`", "`alpha`"],
    );
    mismatch(
        "{E: 30.0e9, nu: \"${nu}\"}",
        &["`E`", "30000000000", "50000000000"],
    );
    mismatch(
        "{E: \"${E}\", nu: \"${nu}\", section: slab}",
        &["`section`", "slab", "paper"],
    );
}

/// The paper's compression specimen (5 × 10 cm, r uniform 0.228–0.422 mm,
/// φ 0.895, ≈ 13 100 disks) with α from a fit on 10 × 10 cm packings at its
/// own E and ν: the static modulus under the test's platen is E/(1−ν²).
/// Dividing its strain energy by the fit's 10 × 10 cm continuum energy
/// instead halved α and gave ≈ 17.8 GPa for 31.5 GPa.
#[test]
fn paper_specimen_static_modulus_is_e_over_one_minus_nu_squared() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        concat!(
            r#"
params: {E: 30.0e9, nu: 0.22}
stages:
"#,
            fit_stages!(),
            r#"  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.228e-3, r_max: 0.422e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 5}
  static:
    uses: elastic_run
    inputs: {packing: cpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", bottom: roller, load: platen}
"#
        ),
    );
    let d = run_json(dir.path(), "p.yaml", &[]);
    let s = stage(&d, "static");
    let target = 30.0e9 / (1.0 - 0.22 * 0.22);
    let es = num(s, "effective_modulus");
    eprintln!(
        "paper specimen: {} particles, α {:.4} ({}), static modulus {es:.6e} vs {target:.6e}: {:+.2e}",
        num(stage(&d, "cpack"), "particles"),
        num(s, "alpha"),
        s["summary"]["alpha_source"],
        es / target - 1.0
    );
    assert!(num(stage(&d, "cpack"), "particles") > 13_000.0);
    assert!(rel(es, target) < 0.02, "static modulus {es} vs {target}");
}

/// The compression test's Poisson's ratio against a second method, the
/// static solve of the same bond network under the same platen (roller
/// bottom), specimen by specimen. Seeds 4 and 9 of the model calibration
/// twin's 690-disk lab rectangles: loose disks at the sides (an unbonded
/// one in seed 4's top right corner, squeezed out sideways by the platen)
/// had put the dynamic ν at 0.262 and 0.259 against 0.214 and 0.222; the
/// side sets now count only disks held by two bonds or more, measured from
/// those disks' edges.
#[test]
fn a_loose_side_disk_does_not_set_the_compression_tests_poisson_ratio() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "nu.yaml",
        r#"stages:
  rect:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.015, height: 0.03}
    sweep: {seed: [1, 4, 9]}
  dyn:
    uses: compression_test
    inputs: {packing: rect}
    with: {alpha: 1.0, nu: 0.2, platen_velocity: 0.01, unbreakable: true, max_strain: 5.0e-4}
  static:
    uses: elastic_run
    inputs: {packing: rect}
    with: {alpha: 1.0, nu: 0.2, load: platen, bottom: roller}
"#,
    );
    let doc = run_json(d, "nu.yaml", &[]);
    for k in 0..3 {
        let dy = stage(&doc, &format!("dyn[{k}]"));
        let st = stage(&doc, &format!("static[{k}]"));
        let (nu_d, nu_s) = (num(dy, "poisson_ratio"), num(st, "poisson_ratio"));
        let (e_d, e_s) = (num(dy, "youngs_modulus"), num(st, "effective_modulus"));
        eprintln!("rect[{k}]: ν dynamic {nu_d:.5}, static {nu_s:.5}; E {e_d:.5e} vs {e_s:.5e}");
        // Measured: |Δν| ≤ 0.0011 and ΔE ≤ 0.14 % over 24 such specimens.
        assert!((nu_d - nu_s).abs() < 0.002, "rect[{k}]: ν {nu_d} vs {nu_s}");
        assert!(rel(e_d, e_s) < 0.003, "rect[{k}]: E {e_d} vs {e_s}");
    }
}
