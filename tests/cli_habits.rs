//! The everyday commands around a run: `table`, `diff`, `stages`,
//! `gc --keep`, `run --out` and `publish:`, `lineage`. Each test runs a
//! small lattice-packing pipeline (milliseconds) and checks the command's
//! output against the manifests in the store.

mod common;
use common::*;

use std::path::Path;

use serde_json::Value;

/// Three hexagonal lattices (nx swept) and one square lattice.
const SWEEP: &str = r#"
stages:
  pack:
    uses: packing
    with: {method: lattice, lattice: hex, ny: 10, radius: 1.0e-3}
    sweep: {nx: [6, 8, 10]}
  square:
    uses: packing
    with: {method: lattice, lattice: square, nx: 5, ny: 5, radius: 1.0e-3}
"#;

fn manifest(dir: &Path, key: &str) -> Value {
    let p = dir.join(".bpmcal/instances").join(format!("{key}.json"));
    serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap()
}

/// Parse plain CSV (no quoted fields in these tables) into header and rows.
fn csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect::<Vec<_>>();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect::<Vec<_>>())
        .collect::<Vec<_>>();
    for r in &rows {
        assert_eq!(r.len(), header.len(), "ragged row {r:?}");
    }
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column `{name}` in {header:?}"))
}

#[test]
fn table_csv_has_one_row_per_instance_with_manifest_values() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    run_json(dir.path(), "p.yaml", &[]);
    let text = ok(&bpmcal(dir.path(), &["table", "p.yaml", "pack"]));
    assert!(!text.lines().any(|l| l.starts_with('#')), "{text}");
    let (h, rows) = csv(&text);
    assert_eq!(&h[..4], ["instance", "status", "key", "nx"]);
    // Only the varied parameter is a column: ny, radius, lattice are not.
    for fixed in ["ny", "radius", "lattice", "method"] {
        assert!(!h.contains(&fixed.to_string()), "{fixed} in {h:?}");
    }
    let ids: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(ids, ["pack[0]", "pack[1]", "pack[2]"]);
    let nx: Vec<&str> = rows.iter().map(|r| r[3].as_str()).collect();
    assert_eq!(nx, ["6", "8", "10"]);
    for r in &rows {
        assert_eq!(r[1], "done");
        let m = manifest(dir.path(), &r[2]);
        assert_eq!(m["instance"], r[0].as_str());
        let s = m["summary"].as_object().unwrap();
        let scalars = s
            .iter()
            .filter(|(_, v)| v.is_number() || v.is_boolean() || v.is_string());
        for (k, v) in scalars {
            let cell = &r[col(&h, k)];
            match v {
                Value::Number(n) if n.is_f64() => {
                    assert_eq!(cell.parse::<f64>().unwrap(), n.as_f64().unwrap(), "{k}")
                }
                Value::String(t) => assert_eq!(cell, t, "{k}"),
                other => assert_eq!(cell, &other.to_string(), "{k}"),
            }
        }
    }
    // The hexagonal lattice has nx disks in every row but alternate rows
    // lose one: 10 rows of nx or nx − 1 disks.
    let particles: Vec<u64> = rows
        .iter()
        .map(|r| r[col(&h, "particles")].parse().unwrap())
        .collect();
    assert_eq!(particles, [55, 75, 95]);
}

#[test]
fn table_lists_instances_not_run_with_empty_summary_cells() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &SWEEP.replace("[6, 8, 10]", "[6, 8]"));
    run_json(dir.path(), "p.yaml", &[]);
    write(dir.path(), "p.yaml", SWEEP);
    let o = bpmcal(dir.path(), &["table", "p.yaml", "pack"]);
    let (h, rows) = csv(&ok(&o));
    assert!(stderr(&o).contains("1 of 3 instances of `pack` not run"));
    let status: Vec<&str> = rows.iter().map(|r| r[1].as_str()).collect();
    assert_eq!(status, ["done", "done", "not run"]);
    let p = col(&h, "particles");
    assert_eq!(rows[1][p], "75");
    assert_eq!(rows[2][p], "", "no value for an instance not run");
    assert_eq!(rows[2][col(&h, "nx")], "10");
    // Its key is known (no inputs) but nothing is stored under it.
    assert_eq!(rows[2][2].len(), 64);
    assert!(!dir
        .path()
        .join(format!(".bpmcal/instances/{}.json", rows[2][2]))
        .exists());
}

#[test]
fn table_parquet_and_markdown_carry_the_same_values() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    run_json(dir.path(), "p.yaml", &[]);
    ok(&bpmcal(
        dir.path(),
        &[
            "table",
            "p.yaml",
            "pack",
            "--format",
            "parquet",
            "--output",
            "out/t.parquet",
        ],
    ));
    let (t, md) = bpmcal::artifact::read_parquet(&dir.path().join("out/t.parquet")).unwrap();
    assert_eq!(t.rows(), 3);
    assert_eq!(
        t.column("particles"),
        Some(&bpmcal::artifact::Column::I64(vec![55, 75, 95]))
    );
    assert_eq!(
        t.strs("t", "status").unwrap(),
        ["done", "done", "done"].map(String::from)
    );
    assert!(md
        .iter()
        .any(|(k, v)| k == "bpmcal.table.stage" && v == "pack"));
    // No temporary file is left next to the output.
    let names: Vec<String> = std::fs::read_dir(dir.path().join("out"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["t.parquet"]);
    let text = ok(&bpmcal(
        dir.path(),
        &["table", "p.yaml", "pack", "--format", "markdown"],
    ));
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5, "{text}");
    assert!(lines[0].starts_with("| instance | status | key | nx |"));
    assert!(lines[3].starts_with("| pack[1] | done |"), "{}", lines[3]);
    assert!(lines[3].contains("| 75 |"), "{}", lines[3]);
}

#[test]
fn table_refuses_unknown_stage_and_parquet_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let o = bpmcal(dir.path(), &["table", "p.yaml", "packs"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("p.yaml: no stage named `packs` (stages: pack, square)"),
        "{}",
        stderr(&o)
    );
    let o = bpmcal(
        dir.path(),
        &["table", "p.yaml", "pack", "--format", "parquet"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("needs --output FILE"), "{}", stderr(&o));
}

#[test]
fn diff_marks_changed_parameters_and_summaries() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let run = run_json(dir.path(), "p.yaml", &[]);
    let o = bpmcal(
        dir.path(),
        &["diff", "p.yaml", "pack[0]", "square", "--json"],
    );
    let d: Value = serde_json::from_str(&ok(&o)).unwrap();
    let field = |section: &str, name: &str| -> Value {
        d[section]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == name)
            .unwrap_or_else(|| panic!("no {section}.{name}"))
            .clone()
    };
    assert_eq!(field("params", "lattice")["a"], "hex");
    assert_eq!(field("params", "lattice")["b"], "square");
    assert_eq!(field("params", "lattice")["changed"], true);
    assert_eq!(field("params", "ny")["a"], 10);
    assert_eq!(field("params", "ny")["b"], 5);
    assert_eq!(field("params", "radius")["changed"], false);
    let a = stage(&run, "pack[0]");
    let b = stage(&run, "square");
    assert_eq!(
        field("summary", "particles")["a"],
        a["summary"]["particles"]
    );
    assert_eq!(
        field("summary", "particles")["b"],
        b["summary"]["particles"]
    );
    assert_eq!(field("summary", "particles")["b"], 25);
    assert_eq!(field("instance", "key")["a"], a["key"]);
    let changed = ["instance", "params", "inputs", "summary"]
        .iter()
        .flat_map(|s| d[*s].as_array().unwrap().iter())
        .filter(|r| r["changed"] == true)
        .count();
    assert_eq!(d["changed"], changed);
    // Text: changed lines start with `*`, unchanged with a space.
    let text = ok(&bpmcal(
        dir.path(),
        &["diff", "p.yaml", "pack[0]", "pack[1]"],
    ));
    let line = |name: &str| {
        text.lines()
            .find(|l| l[2..].starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no line {name} in\n{text}"))
            .to_string()
    };
    assert!(line("nx").starts_with("* nx"), "{text}");
    assert!(line("nx").contains(" 6 ") && line("nx").ends_with(" 8"));
    assert!(line("ny").starts_with("  ny"), "{text}");
    assert!(line("particles").starts_with('*'), "{text}");
    assert!(text.ends_with(" field(s) differ\n"));
}

#[test]
fn diff_names_unknown_instances() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let o = bpmcal(dir.path(), &["diff", "p.yaml", "pack[0]", "pack[7]"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("no instance `pack[7]`"), "{e}");
    assert!(e.contains("pack[0], pack[1], pack[2], square"), "{e}");
}

/// Every built-in stage type, small enough to run in seconds: random
/// packings, FEM, elastic runs, the α fit, a compression test and its
/// fracture statistics, a tension test and a G_f calibration on a curve the
/// tension model made (`curve.csv`, written by [`tension_curve`]).
const EVERY_STAGE: &str = r#"
params: {E: 30.0e9, nu: 0.22, pressure: 1.0e6}
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.03, height: 0.03}
    sweep: {count: [300, 400, 500, 600]}
  lattice:
    uses: packing
    with: {method: lattice, lattice: square, nx: 5, ny: 5, radius: 1.0e-3}
  rpack:
    uses: packing
    with: {method: random, count: 300, packing_fraction: 0.95, width: 0.02, height: 0.02}
  fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller, triangles: 200}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}
  alpha:
    uses: alpha_fit
    inputs: {elastic: elastic, fem: fem}
  comp:
    uses: compression_test
    inputs: {packing: rpack}
    with: {E: "${E}", nu: "${nu}", alpha: 1.2}
  frac:
    uses: fracture_statistics
    inputs: {compression: comp}
    with: {state: end}
  cal:
    uses: model_calibration
    inputs: {compression: rpack}
    with: {target_youngs_modulus: 20.0e9, packings: 1}
  disc:
    uses: packing
    with: {shape: disc, diameter: 0.016, method: random, count: 300, packing_fraction: 0.95}
  brazil:
    uses: brazilian_test
    inputs: {packing: disc}
    with: {E: "${E}", nu: "${nu}", alpha: 1.2, cohesion: 9.0e6}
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

/// A synthetic experiment for the G_f calibration: the tension model on
/// another packing at G_f = 8 J/m², past the peak, as `strain,stress` CSV.
fn tension_curve(dir: &Path) {
    write(
        dir,
        "t.yaml",
        "stages:\n  cp:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.8e-3, r_max: 1.2e-3, packing_fraction: 0.9, width: 0.03, height: 0.03, seed: 77}\n  truth:\n    uses: tension_test\n    inputs: {packing: cp}\n    with: {alpha: 1.2, nu: 0.22, bond_law: softening, fracture_energy: 8.0, platen_velocity: 0.01, stop_drop: 1.0e-6, max_strain: 1.0e-3}\n",
    );
    let doc = run_json(dir, "t.yaml", &[]);
    let series = stage(&doc, "truth")["outputs"]["series"].as_str().unwrap();
    let o = ok(&bpmcal(
        dir,
        &["export", series, "--columns", "axial_strain,axial_stress"],
    ));
    let mut csv = String::from("strain,stress\n");
    for l in o.lines().filter(|l| !l.starts_with('#')).skip(1) {
        csv.push_str(l);
        csv.push('\n');
    }
    write(dir, "curve.csv", &csv);
}

fn stages_json(dir: &Path) -> Vec<Value> {
    let o = ok(&bpmcal(dir, &["stages", "--json"]));
    serde_json::from_str::<Value>(&o)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn every_summary_key_a_stage_writes_is_declared() {
    let dir = tempfile::tempdir().unwrap();
    tension_curve(dir.path());
    write(dir.path(), "all.yaml", EVERY_STAGE);
    let doc = run_json(dir.path(), "all.yaml", &[]);
    let decls = stages_json(dir.path());
    let mut written: std::collections::BTreeMap<String, std::collections::BTreeSet<String>> =
        Default::default();
    for s in doc["stages"].as_array().unwrap() {
        let set = written
            .entry(s["uses"].as_str().unwrap().to_string())
            .or_default();
        set.extend(s["summary"].as_object().unwrap().keys().cloned());
    }
    // Every built-in stage type ran.
    assert_eq!(written.len(), decls.len(), "{:?}", written.keys());
    for d in &decls {
        let name = d["name"].as_str().unwrap();
        let declared: Vec<&Value> = d["summary"].as_array().unwrap().iter().collect();
        let keys = &written[name];
        for k in keys {
            assert!(
                declared.iter().any(|x| x["name"] == k.as_str()),
                "{name} writes summary key `{k}`, which stages/{name}.yaml does not declare"
            );
        }
        for x in &declared {
            if x["optional"] == false {
                let k = x["name"].as_str().unwrap();
                assert!(
                    keys.contains(k),
                    "{name} declares `{k}` (not optional) but did not write it"
                );
            }
        }
    }
}

#[test]
fn stages_lists_units_defaults_ranges_optional_inputs_and_summary_units() {
    let dir = tempfile::tempdir().unwrap();
    let decls = stages_json(dir.path());
    let get = |name: &str| decls.iter().find(|d| d["name"] == name).unwrap().clone();
    let field = |v: &Value, list: &str, name: &str| -> Value {
        v[list]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["name"] == name)
            .unwrap_or_else(|| panic!("no {list} {name}"))
            .clone()
    };
    let packing = get("packing");
    let phi = field(&packing, "params", "packing_fraction");
    assert_eq!(phi["min"], 0.0);
    assert_eq!(phi["exclusive_min"], true);
    assert_eq!(phi["max"], 1.2);
    assert_eq!(phi["optional"], true);
    let width = field(&packing, "params", "width");
    assert_eq!(width["unit"], "m");
    assert_eq!(width["default"], 0.1);
    assert_eq!(field(&packing, "summary", "r_mean")["unit"], "m");
    let elastic = get("elastic_run");
    assert_eq!(field(&elastic, "inputs", "alpha_fit")["optional"], true);
    assert_eq!(field(&elastic, "inputs", "packing")["optional"], false);
    let comp = get("compression_test");
    assert_eq!(field(&comp, "summary", "youngs_modulus")["unit"], "Pa");
    assert_eq!(field(&comp, "summary", "warning")["optional"], true);
    assert_eq!(
        field(&get("gf_calibration"), "summary", "gf")["unit"],
        "J/m²"
    );
    // The text form carries the same facts.
    let text = ok(&bpmcal(dir.path(), &["stages"]));
    assert!(
        text.contains("  packing_fraction: Float (optional) in (0, 1.2] — "),
        "{text}"
    );
    assert!(text.contains("  width: Float [m] = 0.1 in (0, ∞) — "));
    assert!(text.contains("  input alpha_fit <- alpha_fit (optional)\n"));
    assert!(text.contains("  summary youngs_modulus [Pa]: loading modulus"));
    assert!(text.contains("  summary warning (optional): "));
}

#[test]
fn every_flag_and_argument_has_help_text() {
    use clap::CommandFactory;
    let cmd = bpmcal::cli::Cli::command();
    let mut missing = Vec::new();
    for sub in cmd.get_subcommands() {
        assert!(
            sub.get_about().is_some(),
            "`{}` has no about",
            sub.get_name()
        );
        for a in sub.get_arguments() {
            let id = a.get_id().as_str();
            if matches!(id, "help" | "version") {
                continue;
            }
            if a.get_help().is_none() && a.get_long_help().is_none() {
                missing.push(format!("{} {id}", sub.get_name()));
            }
        }
    }
    assert!(missing.is_empty(), "no help text: {missing:?}");
}

fn manifest_count(dir: &Path) -> usize {
    std::fs::read_dir(dir.join(".bpmcal/instances"))
        .unwrap()
        .count()
}

fn object_files(dir: &Path) -> Vec<(std::path::PathBuf, u64)> {
    let mut out = Vec::new();
    for sub in std::fs::read_dir(dir.join(".bpmcal/objects")).unwrap() {
        for f in std::fs::read_dir(sub.unwrap().path()).unwrap() {
            let p = f.unwrap().path();
            let n = std::fs::metadata(&p).unwrap().len();
            out.push((p, n));
        }
    }
    out.sort();
    out
}

#[test]
fn gc_keep_removes_only_what_the_kept_pipelines_do_not_reference() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "sweep.yaml", SWEEP);
    write(
        d,
        "other.yaml",
        "stages:\n  tri:\n    uses: packing\n    with: {method: lattice, lattice: hex, nx: 4, ny: 4, radius: 2.0e-3}\n",
    );
    let sweep = run_json(d, "sweep.yaml", &[]);
    let other = run_json(d, "other.yaml", &[]);
    assert_eq!(manifest_count(d), 5);
    let before = object_files(d);
    // Dry run: lists the other pipeline's manifest and its two objects, with
    // their sizes, and removes nothing.
    let text = ok(&bpmcal(d, &["gc", "--keep", "sweep.yaml", "--dry-run"]));
    let tri_key = stage(&other, "tri")["key"].as_str().unwrap();
    let tri_manifest = d.join(format!(".bpmcal/instances/{tri_key}.json"));
    let mbytes = std::fs::metadata(&tri_manifest).unwrap().len();
    assert!(
        text.contains(&format!(
            "would remove instances/{tri_key}.json tri (packing) ({mbytes} bytes)"
        )),
        "{text}"
    );
    let tri_objects: Vec<&(std::path::PathBuf, u64)> = before
        .iter()
        .filter(|(p, _)| {
            stage(&other, "tri")["outputs"]
                .as_object()
                .unwrap()
                .values()
                .any(|o| Path::new(o.as_str().unwrap()).file_name() == p.file_name())
        })
        .collect();
    assert_eq!(tri_objects.len(), 2);
    let obytes: u64 = tri_objects.iter().map(|(_, n)| n).sum();
    assert!(
        text.ends_with(&format!(
            "would remove 1 manifests, 2 artifacts ({} bytes) and 0 scratch directories\n",
            mbytes + obytes
        )),
        "{text}"
    );
    assert_eq!(object_files(d), before, "a dry run removes nothing");
    assert_eq!(manifest_count(d), 5);
    // The real thing.
    let text = ok(&bpmcal(d, &["gc", "--keep", "sweep.yaml"]));
    assert!(
        text.contains(&format!(
            "removed 1 manifests ({mbytes} bytes) the kept pipelines do not reference"
        )),
        "{text}"
    );
    assert!(text.contains(&format!(
        "removed 2 unreferenced artifacts ({obytes} bytes)"
    )));
    assert!(!tri_manifest.exists());
    assert_eq!(object_files(d).len(), before.len() - 2);
    ok(&bpmcal(d, &["verify"]));
    // The kept pipeline is entirely cached; the other one runs again.
    let again = run_json(d, "sweep.yaml", &[]);
    assert_eq!(count(&again, "cached"), 4);
    assert_eq!(
        statuses(&again),
        statuses(&sweep)
            .into_iter()
            .map(|(i, _, k)| (i, "cached".into(), k))
            .collect::<Vec<_>>()
    );
    assert_eq!(count(&run_json(d, "other.yaml", &[]), "ran"), 1);
}

#[test]
fn gc_keep_keeps_dynamic_children_of_kept_instances() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The α fit reruns every packing with the calibrated stiffness as
    // dynamic instances: they are not in the plan but the fit refers to them.
    let yaml = EVERY_STAGE.split("  rpack:").next().unwrap().to_string()
        + "  fem:\n    uses: fem_reference\n    with: {E: \"${E}\", nu: \"${nu}\", pressure: \"${pressure}\", bottom: roller, triangles: 200}\n  elastic:\n    uses: elastic_run\n    inputs: {packing: pack}\n    with: {E: \"${E}\", nu: \"${nu}\", pressure: \"${pressure}\", bottom: roller}\n  alpha:\n    uses: alpha_fit\n    inputs: {elastic: elastic, fem: fem}\n";
    write(d, "fit.yaml", &yaml);
    let first = run_json(d, "fit.yaml", &[]);
    let children = stage(&first, "alpha")["dynamic"].as_array().unwrap().len();
    assert!(children >= 4, "{}", stage(&first, "alpha"));
    let n = manifest_count(d);
    assert!(n >= first["stages"].as_array().unwrap().len() + children);
    let text = ok(&bpmcal(d, &["gc", "--keep", "fit.yaml"]));
    assert!(text.contains("removed 0 manifests"), "{text}");
    assert_eq!(manifest_count(d), n);
    assert_eq!(count(&run_json(d, "fit.yaml", &[]), "ran"), 0);
}

#[test]
fn gc_keep_never_follows_a_symlink_and_refuses_an_empty_keep_set() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "p.yaml", SWEEP);
    run_json(d, "p.yaml", &[]);
    let outside = tempfile::tempdir().unwrap();
    let precious = write(outside.path(), "precious.json", "{}");
    let link = d.join(format!(".bpmcal/instances/{}.json", "ab".repeat(32)));
    std::os::unix::fs::symlink(&precious, &link).unwrap();
    write(
        d,
        "none.yaml",
        "stages:\n  lone:\n    uses: packing\n    with: {method: lattice, nx: 3, ny: 3, radius: 1.0e-3}\n",
    );
    let o = bpmcal(d, &["gc", "--keep", "none.yaml"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no instance of none.yaml has a stored result"));
    assert_eq!(manifest_count(d), 5, "nothing removed");
    let o = bpmcal(d, &["gc", "--keep", "p.yaml"]);
    ok(&o);
    assert!(precious.exists(), "gc followed a symlink out of the store");
    assert!(
        std::fs::symlink_metadata(&link).is_ok(),
        "untrusted entries stay"
    );
    assert!(
        stderr(&o).contains("kept every object it mentions"),
        "{}",
        stderr(&o)
    );
}

/// Every file under `dir`, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn run_out_copies_every_output_byte_for_byte_per_instance() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "p.yaml", SWEEP);
    let doc = run_json(d, "p.yaml", &["--out", "named"]);
    let mut expected = Vec::new();
    for s in doc["stages"].as_array().unwrap() {
        let id = s["instance"].as_str().unwrap();
        for (name, path) in s["outputs"].as_object().unwrap() {
            let to = format!("{id}/{name}.parquet");
            let a = std::fs::read(d.join(path.as_str().unwrap())).unwrap();
            let b = std::fs::read(d.join("named").join(&to)).unwrap();
            assert!(a == b, "{to} differs from the stored object");
            expected.push(to);
        }
    }
    expected.sort();
    assert_eq!(expected.len(), 8);
    // No temporary files remain, and nothing else was written.
    assert_eq!(tree(&d.join("named")), expected);
    // A cached rerun publishes again (over the old files), and the copies
    // are independent of the store: overwriting one leaves the object intact.
    std::fs::write(d.join("named/square/particles.parquet"), b"edited").unwrap();
    let again = run_json(d, "p.yaml", &["--out", "named"]);
    assert_eq!(count(&again, "cached"), 4);
    let stored = stage(&again, "square")["outputs"]["particles"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(
        std::fs::read(d.join(&stored)).unwrap(),
        std::fs::read(d.join("named/square/particles.parquet")).unwrap()
    );
    ok(&bpmcal(d, &["verify"]));
    // A dry run copies nothing.
    let o = bpmcal(d, &["run", "p.yaml", "--dry-run", "--out", "dry"]);
    ok(&o);
    assert!(!d.join("dry").exists());
}

#[test]
fn publish_mapping_copies_named_outputs_after_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("pipes")).unwrap();
    let yaml = format!(
        "{SWEEP}publish:\n  \"results/{{instance}}/particles.parquet\": pack.particles\n  \"results/square-bonds-{{key}}.parquet\": square.bonds\n"
    );
    write(&d.join("pipes"), "p.yaml", &yaml);
    let o = bpmcal(d, &["run", "pipes/p.yaml"]);
    let text = ok(&o);
    // Paths are relative to the pipeline file's directory.
    let base = d.join("pipes/results");
    let doc = run_json(d, "pipes/p.yaml", &[]);
    let sq_key = stage(&doc, "square")["key"].as_str().unwrap();
    let mut want = vec![
        "pack[0]/particles.parquet".to_string(),
        "pack[1]/particles.parquet".to_string(),
        "pack[2]/particles.parquet".to_string(),
        format!("square-bonds-{}.parquet", &sq_key[..12]),
    ];
    want.sort();
    assert_eq!(tree(&base), want);
    assert!(
        text.contains("published pipes/results/pack[1]/particles.parquet <- pack[1].particles"),
        "{text}"
    );
    for k in 0..3 {
        let id = format!("pack[{k}]");
        let stored = stage(&doc, &id)["outputs"]["particles"].as_str().unwrap();
        assert!(
            std::fs::read(d.join(stored)).unwrap()
                == std::fs::read(base.join(format!("{id}/particles.parquet"))).unwrap()
        );
    }
    let (t, _) = bpmcal::artifact::read_parquet(&base.join("pack[2]/particles.parquet")).unwrap();
    assert_eq!(t.rows(), 95);
}

#[test]
fn publish_mistakes_are_exit_2_with_file_and_line_and_nothing_runs() {
    let cases = [
        (
            "  \"r/x.parquet\": pack.particles\n",
            "p.yaml:11:4: `publish: r/x.parquet`: stage `pack` has 3 instances: the path needs {instance}, {index} or {key}",
        ),
        (
            "  \"r/{inst}.parquet\": pack.particles\n",
            "p.yaml:11:4: `publish: r/{inst}.parquet`: unknown placeholder `{inst}`",
        ),
        (
            "  \"r/{instance}.parquet\": pack.particle\n",
            "p.yaml:11:4: `publish: r/{instance}.parquet`: `pack.particle`: stage type `packing` has no output `particle` (outputs: particles, bonds)",
        ),
        (
            "  \"r/a.parquet\": squares.bonds\n",
            "`squares.bonds`: no stage named `squares` (stages: pack, square)",
        ),
        (
            "  \"../a.parquet\": square.bonds\n",
            "p.yaml:11:4: `publish: ../a.parquet`: expected a relative path below the pipeline's directory",
        ),
        (
            "  \"a.parquet\": {from: square.bonds}\n",
            "`publish: a.parquet`: expected STAGE.OUTPUT (a string)",
        ),
    ];
    for (entry, want) in cases {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "p.yaml", &format!("{SWEEP}publish:\n{entry}"));
        let o = bpmcal(dir.path(), &["run", "p.yaml"]);
        assert_eq!(o.status.code(), Some(2), "{entry}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{entry}: {}", stderr(&o));
        assert!(!dir.path().join(".bpmcal/instances").exists() || manifest_count(dir.path()) == 0);
    }
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &format!("{SWEEP}publsh:\n  a.parquet: square.bonds\n"),
    );
    let o = bpmcal(dir.path(), &["run", "p.yaml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("p.yaml:10:1: unknown field `publsh`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn lineage_prints_each_instance_once_with_changed_parameters_and_main_results() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let yaml = "stages:\n  rpack:\n    uses: packing\n    with: {method: random, count: 300, packing_fraction: 0.95, width: 0.02, height: 0.02}\n  comp:\n    uses: compression_test\n    inputs: {packing: rpack}\n    with: {E: 30.0e9, nu: 0.22, alpha: 1.2}\n  frac:\n    uses: fracture_statistics\n    inputs: {compression: comp}\n    with: {state: end}\n";
    write(d, "p.yaml", yaml);
    let doc = run_json(d, "p.yaml", &[]);
    let field = stage(&doc, "frac")["outputs"]["field"].as_str().unwrap();
    let text = ok(&bpmcal(d, &["lineage", field]));
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    assert!(lines[0].starts_with(field) && lines[0].contains("(field of fracture_statistics"));
    let key = |id: &str| stage(&doc, id)["key"].as_str().unwrap()[..12].to_string();
    assert!(
        lines[1].starts_with(&format!(
            "fracture_statistics `frac` {}  state=end  → fracture_degree=",
            key("frac")
        )),
        "{}",
        lines[1]
    );
    assert!(
        lines[2].starts_with(&format!(
            "└─ compression <- compression_test `comp` {}  ",
            key("comp")
        )),
        "{}",
        lines[2]
    );
    // Only what differs from the declared defaults: E = 30 GPa and
    // nu = 0.22, set in the file, are the defaults and are not shown.
    assert!(lines[2].contains(" alpha=1.2 "), "{}", lines[2]);
    assert!(
        !lines[2].contains(" E=") && !lines[2].contains(" nu="),
        "{}",
        lines[2]
    );
    assert!(!lines[2].contains("platen_velocity"), "{}", lines[2]);
    let e = stage(&doc, "comp")["summary"]["youngs_modulus"]
        .as_f64()
        .unwrap();
    let shown: f64 = lines[2]
        .split("youngs_modulus=")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((shown / e - 1.0).abs() < 1e-5, "{shown} vs {e}");
    // The compression test reads two outputs of the packing: one branch.
    assert!(
        lines[3].starts_with(&format!("   └─ packing <- packing `rpack` {}  count=300 height=0.02 packing_fraction=0.95 width=0.02  → particles=300 ", key("rpack"))),
        "{}",
        lines[3]
    );
    assert_eq!(text.matches("`rpack`").count(), 1);
    // --full keeps the former form: every parameter, every input edge.
    let full = ok(&bpmcal(d, &["lineage", field, "--full"]));
    assert!(full.contains("relax_iterations=20000"), "{full}");
    assert!(full.contains("shown above"), "{full}");
    assert!(full.matches("`rpack`").count() >= 2);
}

/// The code blocks of a Markdown file whose first line is `# file: NAME`.
fn doc_files(md: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut lines = md.lines();
    while let Some(l) = lines.next() {
        if !l.starts_with("```") || l.len() == 3 {
            continue;
        }
        let body: Vec<&str> = lines.by_ref().take_while(|l| *l != "```").collect();
        if let Some(name) = body.first().and_then(|f| f.strip_prefix("# file: ")) {
            out.push((name.trim().to_string(), body[1..].join("\n") + "\n"));
        }
    }
    out
}

#[test]
fn stage_types_doc_example_runs_and_its_numbers_match_the_packings() {
    let py = std::process::Command::new("python3")
        .args(["-c", "import pyarrow"])
        .output();
    assert!(
        py.is_ok_and(|o| o.status.success()),
        "pyarrow is required for this test: python3 -m pip install pyarrow (scripts/test.sh installs it)"
    );
    let md = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/stage-types.md"))
        .unwrap();
    let files = doc_files(&md);
    let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["bond_histogram.py", "example.yaml"]);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (name, text) in &files {
        write(d, name, text);
    }
    let o = bpmcal(d, &["run", "example.yaml"]);
    let text = ok(&o);
    assert!(text.contains("done: 4 ran, 0 cached"), "{text}");
    assert!(text.contains("published results/hist[1]/histogram.parquet <- hist[1].histogram"));
    let doc = run_json(d, "example.yaml", &[]);
    assert_eq!(count(&doc, "cached"), 4);
    for k in 0..2 {
        let pack = stage(&doc, &format!("pack[{k}]"));
        let hist = stage(&doc, &format!("hist[{k}]"));
        assert_eq!(hist["summary"]["particles"], pack["summary"]["particles"]);
        assert_eq!(hist["summary"]["particles"], 500);
        let nc = num(pack, "coordination_number");
        assert!(
            (num(hist, "mean_bonds") - nc).abs() < 1e-12,
            "{} vs {nc}",
            num(hist, "mean_bonds")
        );
        // The histogram, read back from the published copy.
        let path = d.join(format!("results/hist[{k}]/histogram.parquet"));
        let stored = d.join(hist["outputs"]["histogram"].as_str().unwrap());
        assert!(std::fs::read(&path).unwrap() == std::fs::read(&stored).unwrap());
        let (t, md) = bpmcal::artifact::read_parquet(&path).unwrap();
        let counts = t.f64s("h", "particles").unwrap();
        let bonds = t.f64s("h", "bonds").unwrap();
        assert_eq!(counts.iter().sum::<f64>(), 500.0);
        let total: f64 = bonds.iter().zip(&counts).map(|(b, c)| b * c).sum();
        assert_eq!(
            total,
            2.0 * num(pack, "bonds"),
            "Σ bonds per particle = 2 × bonds"
        );
        assert_eq!(*bonds.last().unwrap(), num(hist, "max_bonds"));
        let below: f64 = bonds
            .iter()
            .zip(&counts)
            .filter(|(b, _)| **b < 3.0)
            .map(|(_, c)| c)
            .sum();
        assert!((num(hist, "share_below_min") - below / 500.0).abs() < 1e-15);
        assert!(md
            .iter()
            .any(|(k, v)| k == "bpmcal.stage" && v == "bond_histogram"));
    }
    // The table of the external stage: the fan-out input and the summary.
    let (h, rows) = csv(&ok(&bpmcal(d, &["table", "example.yaml", "hist"])));
    assert_eq!(
        h,
        [
            "instance",
            "status",
            "key",
            "packing",
            "particles",
            "mean_bonds",
            "max_bonds",
            "share_below_min"
        ]
    );
    assert_eq!(rows[1][3], "pack[1]");
    // Editing the script reruns the two histograms only.
    let script = d.join("bond_histogram.py");
    let edited = std::fs::read_to_string(&script).unwrap() + "# edited\n";
    std::fs::write(&script, edited).unwrap();
    let again = run_json(d, "example.yaml", &[]);
    assert_eq!(count(&again, "ran"), 2);
    assert_eq!(stage(&again, "pack[0]")["status"], "cached");
}

#[test]
fn export_is_plain_csv_by_default_and_provenance_on_request() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let file = stage(&doc, "pack[0]")["outputs"]["particles"]
        .as_str()
        .unwrap()
        .to_string();
    let n = num(stage(&doc, "pack[0]"), "particles") as usize;
    let plain = ok(&bpmcal(dir.path(), &["export", &file]));
    let (h, rows) = csv(&plain);
    assert!(
        h.contains(&"x".to_string()) && h.contains(&"r".to_string()),
        "{h:?}"
    );
    assert_eq!(rows.len(), n, "one row per particle, nothing else");
    assert!(!plain.lines().any(|l| l.starts_with('#')), "{plain}");
    let with = ok(&bpmcal(dir.path(), &["export", &file, "--provenance"]));
    let key = stage(&doc, "pack[0]")["key"].as_str().unwrap();
    assert!(
        with.lines()
            .take_while(|l| l.starts_with('#'))
            .any(|l| l.contains(key)),
        "{with}"
    );
    assert!(
        with.ends_with(&plain),
        "the same CSV after the provenance lines"
    );
}

#[test]
fn export_yade_script_without_or_with_a_wrong_stiffness_table_is_exit_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let outputs = &stage(&doc, "pack[0]")["outputs"];
    let (particles, bonds) = (
        outputs["particles"].as_str().unwrap(),
        outputs["bonds"].as_str().unwrap(),
    );
    let cases: [(&[&str], &str); 3] = [
        (
            &["export", particles, "--format", "yade-script"],
            "needs --stiffness FILE",
        ),
        // a packing's bonds table has i, j but no kn, ks
        (
            &[
                "export",
                particles,
                "--format",
                "yade-script",
                "--stiffness",
                bonds,
            ],
            "columns i, j, kn, ks in N/m are required",
        ),
        (
            &["export", particles, "--stiffness", bonds],
            "--stiffness applies to --format yade-script only",
        ),
    ];
    for (args, needle) in cases {
        let o = bpmcal(dir.path(), args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert!(stdout(&o).is_empty(), "nothing half-written on stdout");
    }
}
