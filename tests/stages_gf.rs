//! G_f calibration through the real CLI (docs/method.md, section 3): twin
//! experiments whose "experiment" comes from another packing than the model,
//! with the softening bond law, for a tension and a compression template;
//! the refusal of the brittle law's saturated range; a final strain before the
//! peak refused; a rerun that runs nothing; bad input → exit 2.

mod common;
use common::*;

use serde_json::Value;
use std::path::Path;
use std::sync::OnceLock;

const G_STAR: f64 = 20.0;

/// A 5 × 5 cm specimen of coarse grains (≈ 950 disks); `seed` picks the
/// packing.
fn pack(name: &str, seed: u64) -> String {
    format!("  {name}:\n    uses: packing\n    with: {{method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.05, seed: {seed}}}\n")
}

/// The same specimen of fine grains (≈ 3 800 disks): one specimen's A_f
/// scatters by less than 10 % of G_f (coarse grains: 25–45 %).
fn fine_pack(name: &str, seed: u64) -> String {
    pack(name, seed).replace(
        "r_min: 0.6e-3, r_max: 1.1e-3",
        "r_min: 0.3e-3, r_max: 0.55e-3",
    )
}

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

struct Twin {
    doc: Value,
    rerun: Value,
    history: String,
}

/// The lab's replicate specimens of the "experiment": five packings, none of
/// them the model's.
const SPECIMENS: [u64; 5] = [99, 98, 97, 96, 95];

/// The "experiment": `test` (tension_test or compression_test) at G_f* with
/// the softening law on the packings of `SPECIMENS`, one curve each in one
/// file; the model: the same test on seed 7, calibrated on an ensemble of
/// `packings` packings (seeds 7, 1007, 2007, …).
fn twin(test: &str, load: &str, final_strain: f64, range: (f64, f64), packings: usize) -> Twin {
    let (lo, hi) = range;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut truth = String::from("stages:\n");
    for seed in SPECIMENS {
        truth += &fine_pack(&format!("tpack{seed}"), seed);
        truth += &format!(
            "  truth{seed}:\n    uses: {test}\n    inputs: {{packing: tpack{seed}}}\n    with: {{alpha: 1.6, nu: 0.22, bond_law: softening, fracture_energy: {G_STAR}, {load}, stop_drop: 1.0e-6, max_strain: {}}}\n",
            final_strain * 1.05
        );
    }
    write(d, "truth.yaml", &truth);
    let t = run_json(d, "truth.yaml", &[]);
    let mut curves = String::from("specimen,strain,stress\n");
    // A fully broken specimen stops early: integrate to the curves' end at
    // most.
    let mut end = f64::INFINITY;
    for (k, seed) in SPECIMENS.iter().enumerate() {
        let series = stage(&t, &format!("truth{seed}"))["outputs"]["series"]
            .as_str()
            .unwrap()
            .to_string();
        let csv = export(d, &series, Some("axial_strain,axial_stress"));
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        end = end.min(
            rows.last()
                .and_then(|l| l.split(',').next())
                .and_then(|x| x.parse().ok())
                .unwrap(),
        );
        for r in rows {
            curves += &format!("{k},{r}\n");
        }
    }
    let final_strain = final_strain.min(end);
    write(d, "curve.csv", &curves);
    write(
        d,
        "gf.yaml",
        &format!(
            "stages:\n{}  tmpl:\n    uses: {test}\n    inputs: {{packing: mpack}}\n    with: {{alpha: 1.6, nu: 0.22, bond_law: softening, fracture_energy: 1.0, {load}}}\n  gf:\n    uses: gf_calibration\n    inputs: {{template: tmpl}}\n    with: {{curve: curve.csv, specimen_column: specimen, x_unit: \"1\", y_unit: Pa, final_strain: {final_strain}, gf_low: {lo}, gf_high: {hi}, samples: 5, packings: {packings}}}\n",
            fine_pack("mpack", 7)
        ),
    );
    let doc = run_json(d, "gf.yaml", &[]);
    let rerun = run_json(d, "gf.yaml", &[]);
    let history = export(
        d,
        stage(&doc, "gf")["outputs"]["history"].as_str().unwrap(),
        None,
    );
    Twin {
        doc,
        rerun,
        history,
    }
}

fn tension() -> &'static Twin {
    static T: OnceLock<Twin> = OnceLock::new();
    T.get_or_init(|| {
        twin(
            "tension_test",
            "platen_velocity: 0.01, notch_depth: 0.01",
            5.5e-4,
            (2.0, 100.0),
            3,
        )
    })
}

fn compression() -> &'static Twin {
    static T: OnceLock<Twin> = OnceLock::new();
    T.get_or_init(|| {
        twin(
            "compression_test",
            "platen_velocity: 0.02",
            1.0e-3,
            (5.0, 40.0),
            6,
        )
    })
}

/// `max_sigmas`: how many reported σ the estimate may lie from G_f*;
/// `max_rel_sigma`: the largest σ/G_f accepted.
fn check_twin(label: &str, t: &Twin, max_sigmas: f64, max_rel_sigma: f64) {
    let g = stage(&t.doc, "gf");
    let (gf, sd) = (num(g, "gf"), num(g, "gf_std"));
    eprintln!(
        "{label} twin: G_f {gf:.3} ± {sd:.3} J/m² (G_f* {G_STAR}; error {:+.2} %, {:.2} σ), {} evaluations, {} DEM runs, trend/noise {:.1}, f_noise {:.3e} J/m³, A_1 {:.4e} J/m³ (specimens' spread {:.3e}), a_noise {:.3e} J/m³",
        100.0 * (gf / G_STAR - 1.0),
        (gf - G_STAR).abs() / sd,
        num(g, "evaluations"),
        num(g, "dem_runs"),
        num(g, "trend_over_noise"),
        num(g, "f_noise"),
        num(g, "a_1"),
        num(g, "a_1_spread"),
        num(g, "a_noise")
    );
    assert_eq!(g["summary"]["identifiable"], true);
    assert!(
        (gf - G_STAR).abs() <= max_sigmas * sd,
        "{label}: G_f {gf} vs G_f* {G_STAR} beyond {max_sigmas}σ = {}",
        max_sigmas * sd
    );
    assert!(
        sd <= max_rel_sigma * gf,
        "{label}: σ {sd} above {} % of G_f {gf}",
        100.0 * max_rel_sigma
    );
    assert!(sd > 0.0, "{label}: σ must be measured, not zero");
    assert!(num(g, "bracket_low") <= gf && gf <= num(g, "bracket_high"));
    assert_eq!(
        num(g, "dem_runs"),
        num(g, "packings") * num(g, "evaluations")
    );
    assert_eq!(num(g, "experiment_specimens"), SPECIMENS.len() as f64);
}

#[test]
fn tension_twin_from_another_packing_recovers_gf_within_two_sigma() {
    // Five replicate specimens, none of them the model's packings, an
    // ensemble of three. Measured: 20.16 ± 1.61 J/m² (8.0 %, 0.10σ). One
    // specimen alone scatters by ≈ 16 % of G_f on this specimen size; over
    // five the experiment's part of σ falls by √5. The default pipeline's
    // twin (six packings) over four sets of five, each against its own
    // ensemble, reports 6.3–12.8 %, 4/4 within 2σ (scripts/gf_twin_scatter.sh;
    // README, "G_f twins").
    check_twin("tension", tension(), 2.0, 0.10);
}

#[test]
fn compression_twin_from_another_packing_recovers_gf_within_two_sigma() {
    // Five replicate specimens, an ensemble of six, A_f to ε = 1e-3, past
    // every candidate's peak. Measured: 18.85 ± 1.68 J/m² (8.9 %, 0.68σ).
    // Against these six model packings the next two sets of five (seeds
    // 94–90, 89–85) give 17.23 ± 1.97 (11.4 %) and 16.56 ± 2.15 (13.0 %),
    // both within 2σ and all three low: the six packings are one draw
    // 1.8σ high in A_f, shared by the sets. With their own ensembles
    // (template seeds 8, 9, 10) the three sets give 21.48 ± 1.74, 19.09 ±
    // 1.98 and 20.00 ± 1.82 (8.1–10.4 %, all within 1σ; README, "G_f
    // twins"). In compression damping,
    // friction and stored energy carry most of the work and the scatter
    // grows with G_f: with three packings and A_f to 1.5e-3 this twin gave
    // 15.0 ± 5.1 J/m² (34 %).
    check_twin("compression", compression(), 2.0, 0.10);
}

#[test]
fn softening_af_is_monotone_in_gf_from_2_to_100_ensemble_averaged() {
    let t = tension();
    let mut rows: Vec<(f64, f64, String)> = t
        .history
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (
                c[1].parse().unwrap(),
                c[2].parse().unwrap(),
                c[5].to_string(),
            )
        })
        .filter(|r| r.2 == "sample")
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(rows.len(), 5);
    assert_eq!((rows[0].0, rows[4].0), (2.0, 100.0));
    for w in rows.windows(2) {
        assert!(
            w[1].1 > w[0].1,
            "A_f({}) = {} not above A_f({}) = {}",
            w[1].0,
            w[1].1,
            w[0].0,
            w[0].1
        );
    }
}

#[test]
fn a_rerun_runs_nothing() {
    let t = tension();
    assert_eq!(count(&t.rerun, "ran"), 0, "{}", t.rerun);
    assert_eq!(stage(&t.rerun, "gf")["key"], stage(&t.doc, "gf")["key"]);
}

#[test]
fn brittle_law_in_its_saturated_range_is_refused_as_not_identifiable() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Any curve: the refusal comes before A_1 is compared.
    write(
        d,
        "c.csv",
        "strain,stress\n0,0\n2e-4,3e6\n4e-4,1e6\n6e-4,0\n",
    );
    write(
        d,
        "p.yaml",
        &format!(
            "stages:\n{}  tmpl:\n    uses: tension_test\n    inputs: {{packing: mpack}}\n    with: {{alpha: 1.6, nu: 0.22, platen_velocity: 0.01}}\n  gf:\n    uses: gf_calibration\n    inputs: {{template: tmpl}}\n    with: {{curve: c.csv, x_unit: \"1\", y_unit: Pa, final_strain: 3.0e-4, gf_low: 10.0, gf_high: 100.0, samples: 2, packings: 2}}\n",
            pack("mpack", 7)
        ),
    );
    let o = bpmcal(d, &["run", "p.yaml"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    for needle in ["not identifiable", "identifiability_factor", "softening"] {
        assert!(e.contains(needle), "stderr lacks `{needle}`: {e}");
    }
}

#[test]
fn final_strain_before_the_models_peak_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "c.csv", "strain,stress\n0,0\n1e-5,3e5\n2e-5,6e5\n");
    write(
        d,
        "p.yaml",
        &format!(
            "stages:\n{}  tmpl:\n    uses: tension_test\n    inputs: {{packing: mpack}}\n    with: {{alpha: 1.6, nu: 0.22, bond_law: softening, fracture_energy: 1.0, platen_velocity: 0.01}}\n  gf:\n    uses: gf_calibration\n    inputs: {{template: tmpl}}\n    with: {{curve: c.csv, x_unit: \"1\", y_unit: Pa, final_strain: 2.0e-5, gf_low: 10.0, gf_high: 20.0, samples: 2, packings: 2}}\n",
            pack("mpack", 7)
        ),
    );
    expect_exit_2(
        d,
        "final strain before the peak",
        &["`final_strain`", "peak"],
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
    bad(ok, &w(", packings: 0"), &["`packings`"]);
    bad(ok, &w(", samples: 30, max_evaluations: 10"), &["`samples`"]);
    // The ensemble re-seeds the template's packing: a lattice cannot be.
    bad(
        ok,
        &w(", packings: 2"),
        &["`packings`", "not a random packing"],
    );
}
