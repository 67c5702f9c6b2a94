//! Same key, same bytes: two pipelines that share instances under different
//! names, run in both orders on fresh stores, must leave every artifact of
//! every shared key byte-identical (nothing from the other pipeline's names,
//! the store's history, times or cache hits).

mod common;
use common::*;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

use serde_json::Value;

const PIPELINE_A: &str = r#"
name: one
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, count: 400, width: 0.04, height: 0.04, seed: 2}
    sweep: {packing_fraction: [0.92, 1.0, 1.08, 1.16]}
  fem:
    uses: fem_reference
    with: {bottom: roller, cells: 6, width: 0.04, height: 0.04}
  el:
    uses: elastic_run
    inputs: {packing: pack}
    with: {bottom: roller}
  fit:
    uses: alpha_fit
    inputs: {elastic: el, fem: fem}
  cp:
    uses: packing
    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}
  comp:
    uses: compression_test
    inputs: {packing: cp}
    with: {alpha: 1.1, max_strain: 3.0e-4}
  frac:
    uses: fracture_statistics
    inputs: {compression: comp}
    with: {state: end}
  gp:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.8e-3, r_max: 1.2e-3, packing_fraction: 0.9, width: 0.03, height: 0.03, seed: 5}
  tmpl:
    uses: tension_test
    inputs: {packing: gp}
    with: {alpha: 1.2, nu: 0.22, bond_law: softening, fracture_energy: 1.0, platen_velocity: 0.01}
  gf:
    uses: gf_calibration
    inputs: {template: tmpl}
    with: {curve: curve.csv, x_unit: "1", y_unit: Pa, final_strain: 3.0e-4, gf_low: 2.0, gf_high: 20.0, samples: 3, packings: 2, gf_tolerance: 0.2}
"#;

/// The same instances under other names and in another order; its G_f fit
/// is tighter, so it reuses the other pipeline's evaluations when it runs
/// second and computes them itself when it runs first.
const PIPELINE_B: &str = r#"
name: two
stages:
  lattice:
    uses: packing
    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}
  reference:
    uses: fem_reference
    with: {bottom: roller, cells: 6, width: 0.04, height: 0.04}
  dense:
    uses: packing
    with: {method: random, distribution: constant, count: 400, width: 0.04, height: 0.04, seed: 2}
    sweep: {packing_fraction: [0.92, 1.0, 1.08, 1.16]}
  elastic:
    uses: elastic_run
    inputs: {packing: dense}
    with: {bottom: roller}
  alpha:
    uses: alpha_fit
    inputs: {elastic: elastic, fem: reference}
  squeeze:
    uses: compression_test
    inputs: {packing: lattice}
    with: {alpha: 1.1, max_strain: 3.0e-4}
  cracks:
    uses: fracture_statistics
    inputs: {compression: squeeze}
    with: {state: end}
  grains:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.8e-3, r_max: 1.2e-3, packing_fraction: 0.9, width: 0.03, height: 0.03, seed: 5}
  template:
    uses: tension_test
    inputs: {packing: grains}
    with: {alpha: 1.2, nu: 0.22, bond_law: softening, fracture_energy: 1.0, platen_velocity: 0.01}
  energy:
    uses: gf_calibration
    inputs: {template: template}
    with: {curve: curve.csv, x_unit: "1", y_unit: Pa, final_strain: 3.0e-4, gf_low: 2.0, gf_high: 20.0, samples: 3, packings: 2, gf_tolerance: 0.05}
"#;

/// A synthetic experiment: the tension model on another packing at G_f = 8,
/// past the peak.
fn curve() -> String {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "t.yaml",
        "stages:\n  cp:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.8e-3, r_max: 1.2e-3, packing_fraction: 0.9, width: 0.03, height: 0.03, seed: 77}\n  truth:\n    uses: tension_test\n    inputs: {packing: cp}\n    with: {alpha: 1.2, nu: 0.22, bond_law: softening, fracture_energy: 8.0, platen_velocity: 0.01, stop_drop: 1.0e-6, max_strain: 1.0e-3}\n",
    );
    let doc = run_json(dir.path(), "t.yaml", &[]);
    let series = stage(&doc, "truth")["outputs"]["series"].as_str().unwrap();
    let o = bpmcal(
        dir.path(),
        &["export", series, "--columns", "axial_strain,axial_stress"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    stdout(&o)
        .lines()
        .filter(|l| !l.starts_with('#'))
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                "strain,stress\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect()
}

/// key -> (stage, output name -> file-byte hash, summary).
type Contents = BTreeMap<String, (String, BTreeMap<String, String>, Value)>;

fn contents(store: &Path) -> Contents {
    let mut out = Contents::new();
    for e in std::fs::read_dir(store.join("instances")).unwrap() {
        let m: Value = serde_json::from_slice(&std::fs::read(e.unwrap().path()).unwrap()).unwrap();
        let outputs = m["outputs"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, o)| (k.clone(), o["hash"].as_str().unwrap().to_string()))
            .collect();
        out.insert(
            m["key"].as_str().unwrap().to_string(),
            (
                m["stage"].as_str().unwrap().to_string(),
                outputs,
                m["summary"].clone(),
            ),
        );
    }
    out
}

/// The store contents after running A then B, and after B then A.
fn both_orders() -> &'static (Contents, Contents) {
    static BOTH: OnceLock<(Contents, Contents)> = OnceLock::new();
    BOTH.get_or_init(|| {
        let c = curve();
        let run = |first: &str, second: &str| {
            let dir = tempfile::tempdir().unwrap();
            write(dir.path(), "a.yaml", PIPELINE_A);
            write(dir.path(), "b.yaml", PIPELINE_B);
            write(dir.path(), "curve.csv", &c);
            run_json(dir.path(), first, &[]);
            let again = run_json(dir.path(), second, &[]);
            // The second pipeline found the shared instances cached.
            assert!(count(&again, "cached") >= 12, "{:?}", statuses(&again));
            if second == "b.yaml" {
                // The tighter G_f fit reused the first pipeline's runs, so
                // its history would differ if cache hits were data.
                let cached = &stage(&again, "energy")["telemetry"]["evaluation_cached"];
                assert!(
                    cached.as_array().unwrap().iter().any(|c| c == true),
                    "{cached}"
                );
            }
            contents(&dir.path().join(".bpmcal"))
        };
        (run("a.yaml", "b.yaml"), run("b.yaml", "a.yaml"))
    })
}

/// Every difference between the two stores for which `check(stage, what)`.
fn differences(check: &dyn Fn(&str, &str) -> bool) -> Vec<String> {
    let (ab, ba) = both_orders();
    let mut diff = Vec::new();
    for (key, (st, _, _)) in ab.iter().filter(|(k, _)| !ba.contains_key(*k)) {
        diff.push(format!("{st} {}: computed in one order only", &key[..12]));
    }
    for (key, (st, _, _)) in ba.iter().filter(|(k, _)| !ab.contains_key(*k)) {
        diff.push(format!("{st} {}: computed in one order only", &key[..12]));
    }
    for (key, (st, outs, summary)) in ab {
        let Some((_, outs2, summary2)) = ba.get(key) else {
            continue;
        };
        for (name, h) in outs {
            if check(st, name) && outs2.get(name) != Some(h) {
                diff.push(format!("{st} {}: output `{name}` differs", &key[..12]));
            }
        }
        for (k, v) in summary.as_object().unwrap() {
            if check(st, &format!("summary.{k}")) && summary2.get(k) != Some(v) {
                diff.push(format!(
                    "{st} {}: summary `{k}` {v} vs {}",
                    &key[..12],
                    summary2.get(k).unwrap_or(&Value::Null)
                ));
            }
        }
    }
    diff
}

/// Summary keys that are run facts (times, cache hits), not data. They live
/// in the manifest only and never reach an artifact; every artifact and
/// every other summary key is compared.
fn run_fact(stage: &str, what: &str) -> bool {
    let facts: &[&str] = match stage {
        "gf_calibration" => &[],
        "compression_test" | "tension_test" => &["loop_wall_s", "bond_steps_per_s"],
        "fem_reference" => &["solve_s", "factor_s"],
        _ => &[],
    };
    what.strip_prefix("summary.")
        .is_some_and(|k| facts.contains(&k))
}

/// What still carries the producing pipeline's stage names (the α fit's
/// `packings` table and the elastic run's `packing_instance`).
fn names_leak(stage: &str, what: &str) -> bool {
    (stage == "alpha_fit" && what == "packings")
        || (stage == "elastic_run" && what == "summary.packing_instance")
}

#[test]
fn same_key_same_bytes_whichever_pipeline_ran_first() {
    let d = differences(&|st, what| !run_fact(st, what) && !names_leak(st, what));
    assert!(d.is_empty(), "same key, different bytes:\n{}", d.join("\n"));
    // The G_f history is among the compared artifacts, and its second
    // pipeline's fit reused evaluations in one order only.
    let (ab, _) = both_orders();
    assert!(ab
        .values()
        .any(|(st, o, _)| st == "gf_calibration" && o.contains_key("history")));
}

#[test]
fn alpha_fit_and_elastic_bytes_do_not_name_the_producing_pipeline() {
    let d = differences(&|st, what| names_leak(st, what));
    assert!(
        d.is_empty(),
        "stage names leak into keyed content:\n{}",
        d.join("\n")
    );
}
