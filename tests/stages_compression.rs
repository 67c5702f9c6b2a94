//! Compression test stage through the real CLI: a ~1900-disk
//! specimen to post-peak, its summary keys checked against the exported
//! series / breaks / bonds, thread-count determinism, the measured modulus
//! against the static elastic solve, the unbreakable shortcut and bad input →
//! exit 2.

mod common;
use common::*;

use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

const PIPELINE: &str = r#"
stages:
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}
  comp:
    uses: compression_test
    inputs: {packing: cpack}
    with: {alpha: 1.2, nu: 0.22, platen_velocity: 0.05, ramp_time: 0.0}
  el:
    uses: elastic_run
    inputs: {packing: cpack}
    with: {alpha: 1.2, nu: 0.22, bottom: roller, load: platen}
  qs:
    uses: compression_test
    inputs: {packing: cpack}
    with: {alpha: 1.2, nu: 0.22, max_strain: 1.0e-4}
  ub:
    uses: compression_test
    inputs: {packing: cpack}
    with: {alpha: 1.2, nu: 0.22, unbreakable: true, max_strain: 1.0e-4}
"#;

struct Runs {
    one: Value,
    two: Value,
    /// (series, breaks) bytes with 1 and with 2 threads.
    bytes_one: (Vec<u8>, Vec<u8>),
    bytes_two: (Vec<u8>, Vec<u8>),
    series: Vec<Vec<f64>>,
    breaks_area: Vec<f64>,
    bonds_area: Vec<f64>,
}

fn run_threads(dir: &Path, threads: &str, store: &str, extra: &[&str]) -> Value {
    let mut args = vec!["run", "p.yaml", "--json", "--store", store];
    args.extend_from_slice(extra);
    let o = Command::new(bin())
        .args(&args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "run failed: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn export(dir: &Path, file: &str, cols: &str) -> Vec<Vec<f64>> {
    let o = bpmcal(dir, &["export", file, "--columns", cols]);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    stdout(&o)
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

fn runs() -> &'static Runs {
    static RUNS: OnceLock<Runs> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        write(d, "p.yaml", PIPELINE);
        let one = run_threads(d, "1", "s1", &[]);
        let two = run_threads(d, "2", "s2", &["--target", "comp"]);
        let bytes = |doc: &Value| {
            let c = stage(doc, "comp");
            let read = |k: &str| std::fs::read(d.join(c["outputs"][k].as_str().unwrap())).unwrap();
            (read("series"), read("breaks"))
        };
        let c = stage(&one, "comp");
        let out = |s: &Value, k: &str| s["outputs"][k].as_str().unwrap().to_string();
        let series = export(d, &out(c, "series"), "axial_strain,axial_stress");
        let breaks_area = export(d, &out(c, "breaks"), "area")
            .into_iter()
            .map(|r| r[0])
            .collect();
        let bonds_area = export(d, &out(stage(&one, "cpack"), "bonds"), "area_paper")
            .into_iter()
            .map(|r| r[0])
            .collect();
        Runs {
            bytes_one: bytes(&one),
            bytes_two: bytes(&two),
            one,
            two,
            series,
            breaks_area,
            bonds_area,
        }
    })
}

#[test]
fn runs_to_post_peak_with_a_closed_ledger() {
    let r = runs();
    let c = stage(&r.one, "comp");
    for key in [
        "youngs_modulus",
        "peak_stress",
        "peak_strain",
        "fracture_degree",
        "ledger_closure",
        "steps",
        "bond_steps_per_s",
    ] {
        assert!(
            c["summary"][key].is_number(),
            "`{key}` missing: {}",
            c["summary"]
        );
    }
    assert!(
        num(c, "ledger_closure").abs() < 0.01,
        "ledger {}",
        num(c, "ledger_closure")
    );
    assert!(num(c, "steps") > 0.0 && num(c, "bond_steps_per_s") > 0.0);
    // Break counts by mode add up to the breaks table.
    assert_eq!(
        num(c, "breaks_tension") + num(c, "breaks_shear"),
        r.breaks_area.len() as f64
    );
    eprintln!(
        "peak {} Pa at {}, D {}, ledger {}, steps {}, bond-steps/s {}",
        num(c, "peak_stress"),
        num(c, "peak_strain"),
        num(c, "fracture_degree"),
        num(c, "ledger_closure"),
        num(c, "steps"),
        num(c, "bond_steps_per_s")
    );
    // Peak from the series, and the run went past it to the 70 % drop.
    let (peak_i, peak) = r
        .series
        .iter()
        .enumerate()
        .map(|(i, v)| (i, v[1]))
        .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
    // The peak is tracked every step, the series every output interval.
    let ps = num(c, "peak_stress");
    assert!(ps >= peak && ps < 1.05 * peak, "peak {ps} vs series {peak}");
    // Rows are equally spaced in steps; in strain they are closer during
    // the platen's ramp, so take the widest spacing.
    let interval = r
        .series
        .windows(2)
        .map(|w| w[1][0] - w[0][0])
        .fold(0.0f64, f64::max);
    assert!(
        (num(c, "peak_strain") - r.series[peak_i][0]).abs() <= 2.0 * interval,
        "peak strain {} vs series {}",
        num(c, "peak_strain"),
        r.series[peak_i][0]
    );
    let last = r.series.last().unwrap();
    assert!(last[0] > num(c, "peak_strain"), "did not pass the peak");
    assert!(
        last[1] <= 0.7 * ps * (1.0 + 1e-9),
        "final stress {} vs peak {ps}",
        last[1]
    );
    // D = Σ_broken a_c / A_t (paper section: a_c = π r_s²).
    let at: f64 = r.bonds_area.iter().sum();
    let broken: f64 = r.breaks_area.iter().sum();
    let d = num(c, "fracture_degree");
    assert!(d > 0.0 && d < 1.0);
    assert!(
        (d / (broken / at) - 1.0).abs() < 1e-9,
        "D {d} vs {}",
        broken / at
    );
    // Secant modulus at 50 % of the peak, from the series (interpolated).
    let half = 0.5 * peak;
    let k = r.series.iter().position(|v| v[1] >= half).unwrap();
    let (a, b) = (&r.series[k - 1], &r.series[k]);
    let e_half = a[0] + (b[0] - a[0]) * (half - a[1]) / (b[1] - a[1]);
    let secant = half / e_half;
    assert!(
        (num(c, "secant_modulus") / secant - 1.0).abs() < 0.02,
        "secant_modulus {} vs series secant {secant}",
        num(c, "secant_modulus")
    );
}

#[test]
fn one_and_two_threads_give_identical_artifacts() {
    let r = runs();
    assert_eq!(stage(&r.one, "comp")["key"], stage(&r.two, "comp")["key"]);
    assert!(
        r.bytes_one.0 == r.bytes_two.0,
        "series differs between 1 and 2 threads"
    );
    assert!(
        r.bytes_one.1 == r.bytes_two.1,
        "breaks differ between 1 and 2 threads"
    );
    assert!(!r.bytes_one.1.is_empty() && !r.breaks_area.is_empty());
}

#[test]
fn measured_modulus_matches_the_static_elastic_solve() {
    let r = runs();
    // The default loading is quasi-static: the loading modulus of a
    // breakable specimen is the static one within 1 %.
    let c = stage(&r.one, "qs");
    let el = stage(&r.one, "el");
    let (em, es) = (num(c, "youngs_modulus"), num(el, "effective_modulus"));
    assert_eq!(num(c, "alpha"), num(el, "alpha"));
    eprintln!(
        "compression E {em:.6e} vs static {es:.6e}: {:+.2} %",
        100.0 * (em / es - 1.0)
    );
    assert!(
        (em / es - 1.0).abs() < 0.01,
        "compression {em} vs static {es}"
    );
    assert!(c["summary"].get("warning").is_none(), "{}", c["summary"]);
    // The fast platen (0.05 m/s from rest, as the G_f twin's model) is flagged.
    let fast = stage(&r.one, "comp");
    let w = fast["summary"]["warning"].as_str().unwrap_or("");
    assert!(w.starts_with("not quasi-static"), "{}", fast["summary"]);
}

#[test]
fn unbreakable_skips_contact_search() {
    let r = runs();
    let u = stage(&r.one, "ub");
    let cs = u["summary"]["contact_search"].as_str().unwrap_or("");
    assert!(cs.starts_with("skipped"), "contact_search = {cs}");
    assert_eq!(num(u, "fracture_degree"), 0.0);
    assert!(num(u, "ledger_closure").abs() < 1e-6);
}

fn bad(with: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &format!("stages:\n  p:\n    uses: packing\n    with: {{method: lattice, nx: 5, ny: 5, radius: 1.0e-3, tol: 1.0e-6}}\n  a:\n    uses: compression_test\n    inputs: {{packing: p}}\n    with: {with}\n"),
    );
    expect_exit_2(dir.path(), with, needles);
}

#[test]
fn bad_inputs_exit_2_naming_the_parameter() {
    bad("{platen_velocity: 0.0}", &["`platen_velocity`"]);
    bad("{platen_velocity: -0.05}", &["`platen_velocity`"]);
    bad("{safety: 1.0}", &["`safety`"]);
    bad("{friction_angle: 95.0}", &["`friction_angle`"]);
    bad("{tensile_strength: 0.0}", &["`tensile_strength`"]);
    bad("{E: .nan}", &["`E`", "NaN"]);
    bad("{fracture_energy: .nan}", &["`fracture_energy`", "NaN"]);
    // A time step above the specimen's critical step: bad input naming
    // `dt`, not a failed run.
    bad("{alpha: 1.0, dt: 1.0}", &["`dt`", "critical time step"]);
    bad("{ks_kn: 0.0}", &["`ks_kn`"]);
}

/// `ks_kn` and `dt` as a YADE user gives them: the summary reports the
/// ratio and the step as given, and a ratio below what ν < 0.5 can reach
/// makes the specimen softer in shear, so its measured modulus drops.
#[test]
fn given_ks_kn_and_dt_are_used_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let pack = "stages:\n  p:\n    uses: packing\n    with: {method: random, count: 300, packing_fraction: 0.95, width: 0.02, height: 0.04, seed: 5}\n";
    let run =
        "alpha: 1.0, unbreakable: true, max_strain: 2.0e-4, platen_velocity: 0.05, ramp_time: 0.0";
    let g = format!(
        "{pack}  g:\n    uses: compression_test\n    inputs: {{packing: p}}\n    with: {{{run}}}\n"
    );
    write(dir.path(), "p.yaml", &g);
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let g = stage(&doc, "g").clone();
    assert!(
        rel(num(&g, "ks_kn"), 1.0 / (2.0 * 1.22)) < 1e-12,
        "{}",
        g["summary"]
    );
    assert!(num(&g, "dt") < num(&g, "dt_critical"));
    // A step below this specimen's critical step with the softer shear
    // spring (which only raises the critical step).
    let dt = 0.4 * num(&g, "dt_critical");
    let y = format!("{pack}  y:\n    uses: compression_test\n    inputs: {{packing: p}}\n    with: {{{run}, ks_kn: 0.1, dt: {dt:e}}}\n");
    write(dir.path(), "y.yaml", &y);
    let doc = run_json(dir.path(), "y.yaml", &[]);
    let y = stage(&doc, "y");
    assert_eq!(num(y, "ks_kn"), 0.1);
    assert_eq!(num(y, "dt"), dt);
    assert!(num(y, "dt_critical") > num(&g, "dt_critical"));
    let (eg, ey) = (num(&g, "youngs_modulus"), num(y, "youngs_modulus"));
    assert!(ey < 0.97 * eg, "E with ks/kn 0.1: {ey}, with G/E: {eg}");
}

/// `ks_kn` beside an α fitted with ks/kn = G/E is refused before anything
/// runs, naming both.
#[test]
fn ks_kn_with_alpha_from_an_alpha_fit_is_refused_at_plan_time() {
    let dir = tempfile::tempdir().unwrap();
    let o = bpmcal(
        dir.path(),
        &["run", "--set", "compression.ks_kn=0.3", "--dry-run"],
    );
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("`ks_kn`") && e.contains("alpha_fit"), "{e}");
    let instances = dir.path().join(".bpmcal/instances");
    let ran = std::fs::read_dir(&instances).map_or(0, |d| d.count());
    assert_eq!(ran, 0, "nothing ran");
}

/// `ks_kn` against the hexagonal-lattice closed form (docs/method.md, 1.4):
/// E* ∝ (k_n + k_s)/(3 k_n + k_s) and ν* = (k_n − k_s)/(3 k_n + k_s). The
/// platens' end effects shift both by a few per cent on a finite lattice,
/// so the test compares the change from ks/kn = G/E to ks/kn = 0.1, in
/// which they cancel: measured 0.841 (closed form 0.858) for E and 1.685
/// (1.677) for ν.
#[test]
fn ks_kn_moves_modulus_and_poisson_ratio_as_the_hex_lattice_closed_form() {
    let dir = tempfile::tempdir().unwrap();
    let run = "alpha: 1.0, stiffness: eq1, unbreakable: true, max_strain: 2.0e-4, platen_velocity: 0.05, ramp_time: 0.0";
    write(
        dir.path(),
        "p.yaml",
        &format!("stages:\n  hex:\n    uses: packing\n    with: {{method: lattice, lattice: hex, nx: 30, ny: 34, radius: 1.0e-3, tol: 1.0e-6}}\n  g:\n    uses: compression_test\n    inputs: {{packing: hex}}\n    with: {{{run}}}\n  y:\n    uses: compression_test\n    inputs: {{packing: hex}}\n    with: {{{run}, ks_kn: 0.1}}\n"),
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let (g, y) = (stage(&doc, "g"), stage(&doc, "y"));
    let e_star = |s: f64| (1.0 + s) / (3.0 + s);
    let nu_star = |s: f64| (1.0 - s) / (3.0 + s);
    let (sg, sy) = (num(g, "ks_kn"), num(y, "ks_kn"));
    assert!(rel(sg, 1.0 / 2.44) < 1e-12 && sy == 0.1);
    let e_ratio = num(y, "youngs_modulus") / num(g, "youngs_modulus");
    let nu_ratio = num(y, "poisson_ratio") / num(g, "poisson_ratio");
    eprintln!(
        "E ratio {e_ratio} (closed form {}), ν ratio {nu_ratio} (closed form {})",
        e_star(sy) / e_star(sg),
        nu_star(sy) / nu_star(sg)
    );
    assert!(
        rel(e_ratio, e_star(sy) / e_star(sg)) < 0.03,
        "E ratio {e_ratio}"
    );
    assert!(
        rel(nu_ratio, nu_star(sy) / nu_star(sg)) < 0.015,
        "ν ratio {nu_ratio}"
    );
}
