//! Pipeline engine: spec validation, keys, incremental reruns, crash safety,
//! concurrency, corruption, early cutoff and reverts.

mod common;
use common::*;

const TWO_PACKINGS: &str = r#"
params:
  r: 1.0e-3
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 20, ny: 21, radius: "${r}", tol: 1.0e-6}
  sq:
    uses: packing
    with: {method: lattice, lattice: square, nx: 10, ny: 10, radius: "${r}"}
"#;

fn spec_error(yaml: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", yaml);
    let o = bpmcal(dir.path(), &["run", "p.yaml"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected exit 2, got {:?}: {}",
        o.status.code(),
        stderr(&o)
    );
    assert!(
        !dir.path().join(".bpmcal/instances").exists()
            || std::fs::read_dir(dir.path().join(".bpmcal/instances"))
                .unwrap()
                .count()
                == 0
    );
    stderr(&o)
}

#[test]
fn unknown_stage_type_is_named_with_line() {
    let e = spec_error("stages:\n  a:\n    uses: packer\n");
    assert!(e.contains("p.yaml:3:"), "{e}");
    assert!(e.contains("unknown stage type `packer`"), "{e}");
}

#[test]
fn unknown_parameter_is_named_with_line_and_column() {
    let e = spec_error(
        "stages:\n  a:\n    uses: packing\n    with:\n      method: lattice\n      radiuss: 1.0\n",
    );
    assert!(e.contains("p.yaml:6:7"), "{e}");
    assert!(e.contains("stage `a`, `radiuss`: unknown parameter"), "{e}");
}

#[test]
fn mistyped_and_out_of_range_parameters() {
    let e = spec_error("stages:\n  a:\n    uses: packing\n    with: {method: lattice, nx: ten}\n");
    assert!(e.contains("`nx`: expected an integer"), "{e}");
    assert!(e.contains("p.yaml:4:"), "{e}");
    let e = spec_error("stages:\n  a:\n    uses: packing\n    with: {method: random, count: 10, packing_fraction: 1.5}\n");
    assert!(
        e.contains("`packing_fraction`: 1.5 is out of range: expected ≤ 1.2"),
        "{e}"
    );
    let e = spec_error(
        "stages:\n  a:\n    uses: packing\n    with: {method: lattice, lattice: hexagon}\n",
    );
    assert!(e.contains("expected one of hex | square"), "{e}");
    let e = spec_error(
        "stages:\n  a:\n    uses: packing\n    with: {method: random, count: 10, radius: .nan}\n",
    );
    assert!(e.contains("NaN is not allowed"), "{e}");
}

#[test]
fn duplicate_names_and_yaml_syntax() {
    let e = spec_error("stages:\n  a:\n    uses: packing\n  a:\n    uses: packing\n");
    assert!(e.contains("duplicate"), "{e}");
    let e = spec_error("stages:\n  a:\n    uses: packing\n    with: {method: lattice\n");
    assert!(e.contains("p.yaml:"), "{e}");
}

#[test]
fn unknown_shared_reference_and_bad_override() {
    let e = spec_error("stages:\n  a:\n    uses: packing\n    with: {radius: \"${R}\"}\n");
    assert!(e.contains("`${R}` is not declared under `params:`"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", TWO_PACKINGS);
    let o = bpmcal(dir.path(), &["run", "p.yaml", "--set", "nosuch.radius=1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("no stage named `nosuch`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn keys_are_stable_under_reordering_and_number_spelling() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "a.yaml", TWO_PACKINGS);
    let reordered = r#"
stages:
  sq:
    with: {radius: "${r}", ny: 10, nx: 10, lattice: square, method: lattice}
    uses: packing
  hex:
    uses: packing
    with: {tol: 0.000001, radius: "${r}", ny: 21, nx: 20, lattice: hex, method: lattice}
params:
  r: 0.001
"#;
    write(dir.path(), "b.yaml", reordered);
    let a = run_json(dir.path(), "a.yaml", &[]);
    let b = run_json(dir.path(), "b.yaml", &[]);
    let mut ka: Vec<_> = statuses(&a).into_iter().map(|s| (s.0, s.2)).collect();
    let mut kb: Vec<_> = statuses(&b).into_iter().map(|s| (s.0, s.2)).collect();
    ka.sort();
    kb.sort();
    assert_eq!(ka, kb);
    assert_eq!(count(&a, "ran"), 2);
    assert_eq!(
        count(&b, "cached"),
        2,
        "the reordered spec reuses both instances"
    );
}

/// A sweep's members share the stage's resolved parameters and hold only
/// their swept values; a member must still be keyed, run and recorded
/// exactly as the same parameters written out in full (swept keys that sort
/// before, between and after the fixed ones, a shared `${r}` among them).
#[test]
fn a_sweep_member_is_the_instance_its_parameters_written_out_would_be() {
    let dir = tempfile::tempdir().unwrap();
    let swept = r#"
params:
  r: 1.0e-3
stages:
  p:
    uses: packing
    with: {method: lattice, lattice: square, ny: 2}
    sweep: {tol: [1.0e-6, 2.0e-6], nx: [2, 3], radius: ["${r}", 2.0e-3]}
"#;
    write(dir.path(), "swept.yaml", swept);
    let all = run_json(dir.path(), "swept.yaml", &[]);
    assert_eq!(count(&all, "ran"), 8);
    let member_keys: Vec<String> = statuses(&all).into_iter().map(|s| s.2).collect();
    let mut seen = std::collections::BTreeSet::new();
    for tol in ["1.0e-6", "2.0e-6"] {
        for nx in ["2", "3"] {
            for radius in ["\"${r}\"", "2.0e-3"] {
                let fixed = format!(
                    "params:\n  r: 1.0e-3\nstages:\n  p:\n    uses: packing\n    with: {{radius: {radius}, nx: {nx}, method: lattice, tol: {tol}, lattice: square, ny: 2}}\n"
                );
                write(dir.path(), "fixed.yaml", &fixed);
                let one = run_json(dir.path(), "fixed.yaml", &[]);
                let s = statuses(&one);
                assert_eq!(s.len(), 1);
                assert_eq!(s[0].1, "cached", "{fixed}: a sweep member already ran it");
                assert!(member_keys.contains(&s[0].2), "{fixed}: key {}", s[0].2);
                seen.insert(s[0].2.clone());
            }
        }
    }
    assert_eq!(seen.len(), 8, "eight distinct members");
}

#[test]
fn incremental_rerun_override_revert_and_early_cutoff() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", TWO_PACKINGS);
    let first = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&first, "ran"), 2);
    // A no-op rerun runs nothing.
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&again, "cached"), 2);
    // One changed parameter reruns exactly that instance.
    let changed = run_json(dir.path(), "p.yaml", &["--set", "hex.nx=21"]);
    let st = statuses(&changed);
    assert_eq!(
        st.iter()
            .filter(|s| s.1 == "ran")
            .map(|s| s.0.as_str())
            .collect::<Vec<_>>(),
        vec!["hex"]
    );
    // The dry run explains why an instance is stale.
    let o = bpmcal(
        dir.path(),
        &["run", "p.yaml", "--dry-run", "--set", "hex.nx=22"],
    );
    assert!(o.status.success());
    assert!(
        stdout(&o).contains("parameter `nx` 21 -> 22"),
        "{}",
        stdout(&o)
    );
    // Reverting finds the earlier instance: nothing runs.
    let back = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&back, "ran"), 0);
    assert_eq!(
        statuses(&back),
        statuses(&first)
            .into_iter()
            .map(|(a, _, k)| (a, "cached".to_string(), k))
            .collect::<Vec<_>>()
    );
    // A shared parameter override changes both.
    let r2 = run_json(dir.path(), "p.yaml", &["--set", "r=2.0e-3"]);
    assert_eq!(count(&r2, "ran"), 2);
}

#[test]
fn targets_skip_what_is_not_needed() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", TWO_PACKINGS);
    let d = run_json(dir.path(), "p.yaml", &["--target", "sq"]);
    let st = statuses(&d);
    assert!(
        st.contains(&("hex".into(), "skipped".into(), "".into())),
        "{st:?}"
    );
    assert_eq!(count(&d, "ran"), 1);
    let o = bpmcal(dir.path(), &["run", "p.yaml", "--target", "nope"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn corruption_is_detected_and_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", TWO_PACKINGS);
    let first = run_json(dir.path(), "p.yaml", &[]);
    let path = first["stages"][0]["outputs"]["bonds"]
        .as_str()
        .unwrap()
        .to_string();
    let full = dir.path().join(&path);
    let mut bytes = std::fs::read(&full).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x55;
    std::fs::write(&full, &bytes).unwrap();
    let v = bpmcal(dir.path(), &["verify"]);
    assert_eq!(v.status.code(), Some(1));
    assert!(
        stdout(&v).contains("CORRUPT hex (packing) output `bonds`"),
        "{}",
        stdout(&v)
    );
    let rerun = run_json(dir.path(), "p.yaml", &[]);
    let st = statuses(&rerun);
    assert_eq!(
        st[0].1, "ran",
        "the corrupted instance is recomputed: {st:?}"
    );
    assert_eq!(st[1].1, "cached");
    assert!(bpmcal(dir.path(), &["verify"]).status.success());
    assert_eq!(std::fs::read(&full).unwrap().len(), bytes.len());
}

#[test]
fn kill_9_mid_stage_leaves_nothing_accepted_and_rerun_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = r#"
stages:
  small:
    uses: packing
    with: {method: lattice, nx: 10, ny: 11, radius: 1.0e-3}
  big:
    uses: packing
    with: {method: random, count: 400000, packing_fraction: 1.0, width: 1.0, height: 1.0}
"#;
    write(dir.path(), "p.yaml", yaml);
    let mut child = std::process::Command::new(bin())
        .args(["run", "p.yaml", "--jobs", "1"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the small stage has been published, then kill mid-`big`.
    let inst = dir.path().join(".bpmcal/instances");
    let t0 = std::time::Instant::now();
    while std::fs::read_dir(&inst).map(|d| d.count()).unwrap_or(0) < 1
        && t0.elapsed().as_secs() < 30
    {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(std::time::Duration::from_millis(150));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert_eq!(
        std::fs::read_dir(&inst).unwrap().count(),
        1,
        "only the finished stage has a manifest"
    );
    assert!(bpmcal(dir.path(), &["verify"]).status.success());
    let o = bpmcal(
        dir.path(),
        &[
            "run",
            "p.yaml",
            "--json",
            "--set",
            "big.count=2000",
            "--set",
            "big.width=0.1",
            "--set",
            "big.height=0.1",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        statuses(&doc)[0].1,
        "cached",
        "the finished stage is reused after the crash"
    );
    assert!(bpmcal(dir.path(), &["verify"]).status.success());
}

#[test]
fn concurrent_runs_share_the_store_safely() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = "stages:\n  p:\n    uses: packing\n    with: {method: random, count: 20000, packing_fraction: 1.0, width: 0.2, height: 0.2}\n";
    write(dir.path(), "p.yaml", yaml);
    let spawn = || {
        std::process::Command::new(bin())
            .args(["run", "p.yaml", "--json"])
            .current_dir(dir.path())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let a = spawn();
    let b = spawn();
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success() && b.status.success());
    let da: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    let db: serde_json::Value = serde_json::from_slice(&b.stdout).unwrap();
    assert_eq!(
        count(&da, "ran") + count(&db, "ran"),
        1,
        "one run computes, the other waits and reuses"
    );
    assert_eq!(statuses(&da)[0].2, statuses(&db)[0].2);
    let o = bpmcal(dir.path(), &["run", "p.yaml", "--no-wait"]);
    assert!(o.status.success());
    assert!(bpmcal(dir.path(), &["verify"]).status.success());
}

#[test]
fn artifacts_carry_provenance_and_lineage_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", TWO_PACKINGS);
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let path = dir
        .path()
        .join(doc["stages"][0]["outputs"]["particles"].as_str().unwrap());
    // A copy outside the store still names its producer.
    let copy = dir.path().join("copy.parquet");
    std::fs::copy(&path, &copy).unwrap();
    let md = bpmcal::artifact::read_parquet_metadata(&copy).unwrap();
    let get = |k: &str| {
        md.iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.clone())
            .unwrap()
    };
    assert_eq!(get("bpmcal.stage"), "packing");
    assert_eq!(get("bpmcal.key"), doc["stages"][0]["key"].as_str().unwrap());
    assert!(get("bpmcal.params").contains("\"nx\":20"));
    let o = bpmcal(dir.path(), &["lineage", "copy.parquet", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let tree: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(tree["produced_by"]["instance"], "hex");
}

#[test]
fn same_inputs_give_byte_identical_artifacts_across_thread_counts() {
    let yaml = "stages:\n  p:\n    uses: packing\n    with: {method: random, count: 3000, packing_fraction: 1.0, seed: 7}\n";
    let run = |threads: &str| {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "p.yaml", yaml);
        let o = std::process::Command::new(bin())
            .args(["run", "p.yaml", "--json"])
            .env("RAYON_NUM_THREADS", threads)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(o.status.success());
        let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let mut files = Vec::new();
        for k in ["particles", "bonds"] {
            files.push(
                std::fs::read(
                    dir.path()
                        .join(doc["stages"][0]["outputs"][k].as_str().unwrap()),
                )
                .unwrap(),
            );
        }
        files
    };
    assert_eq!(run("1"), run("2"));
}

const SCRIPT: &str = r#"
import json, os, sys
particles, out = sys.argv[1], sys.argv[2]
size = os.path.getsize(particles)
with open(os.path.join(out, "report.csv"), "w") as f:
    f.write("bytes\n%d\n" % size)
with open(os.path.join(out, "summary.json"), "w") as f:
    json.dump({"input_bytes": size, "scale": json.loads(os.environ["BPMCAL_PARAMS"])["scale"]}, f)
"#;

fn command_pipeline(extra_stage: &str) -> String {
    format!(
        r#"
stage_types:
  measure:
    version: 1
    doc: size of the packing's particle table (an external script)
    command: ["python3", "{{params.script}}", "{{inputs.packing.particles}}", "{{out}}"]
    params:
      script: {{type: path, doc: the script}}
      scale: {{type: float, default: 1.0, doc: a parameter passed through}}
    inputs:
      packing: {{stage: [packing], doc: a packing}}
    outputs:
      report: {{format: csv, doc: one row}}
stages:
  pack:
    uses: packing
    with: {{method: lattice, nx: 10, ny: 11, radius: 1.0e-3, seed: 1}}
  m:
    uses: measure
    inputs: {{packing: pack}}
    with: {{script: measure.py}}
{extra_stage}"#
    )
}

#[test]
fn external_command_stage_is_cached_like_a_builtin() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "measure.py", SCRIPT);
    write(dir.path(), "p.yaml", &command_pipeline(""));
    let a = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&a, "ran"), 2);
    assert!(a["stages"][1]["summary"]["input_bytes"].as_u64().unwrap() > 100);
    let b = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&b, "cached"), 2);
    // Editing the script (a `path` parameter) changes its key.
    write(dir.path(), "measure.py", &format!("{SCRIPT}\n# edited\n"));
    let c = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(
        statuses(&c)
            .iter()
            .map(|s| s.1.as_str())
            .collect::<Vec<_>>(),
        vec!["cached", "ran"]
    );
}

#[test]
fn early_cutoff_stops_the_cascade_when_output_is_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "measure.py", SCRIPT);
    write(dir.path(), "p.yaml", &command_pipeline(""));
    let a = run_json(dir.path(), "p.yaml", &[]);
    // `seed` does not affect a lattice: the packing reruns (its key changed),
    // its data comes back identical, so the consumer's key is unchanged.
    let b = run_json(dir.path(), "p.yaml", &["--set", "pack.seed=2"]);
    let (sa, sb) = (statuses(&a), statuses(&b));
    assert_eq!(sb[0].1, "ran");
    assert_ne!(sa[0].2, sb[0].2);
    assert_eq!(sb[1].1, "cached", "downstream did not rerun");
    assert_eq!(sa[1].2, sb[1].2, "downstream key unchanged");
    // A real change cascades: exactly the downstream keys change.
    let c = run_json(dir.path(), "p.yaml", &["--set", "pack.nx=11"]);
    assert_eq!(count(&c, "ran"), 2);
}

#[test]
fn input_errors_missing_unknown_output_and_cycles() {
    let base = command_pipeline("");
    let e = spec_error(&base.replace("    inputs: {packing: pack}\n", ""));
    assert!(e.contains("missing input `packing`"), "{e}");
    let e = spec_error(&base.replace("{packing: pack}", "{packing: pack.nosuch}"));
    assert!(e.contains("produces no output `nosuch`"), "{e}");
    let e = spec_error(&base.replace("{packing: pack}", "{packing: ghost}"));
    assert!(e.contains("no stage is named `ghost`"), "{e}");
    let cyc = r#"
stage_types:
  relay:
    command: ["true"]
    inputs:
      x: {stage: [relay], doc: another relay}
    outputs:
      o: {format: csv, doc: nothing}
stages:
  a:
    uses: relay
    inputs: {x: c}
  b:
    uses: relay
    inputs: {x: a}
  c:
    uses: relay
    inputs: {x: b}
"#;
    let e = spec_error(cyc);
    assert!(
        e.contains("the inputs form a cycle: a -> b -> c -> a"),
        "{e}"
    );
}

#[test]
fn dag_and_status_commands() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "measure.py", SCRIPT);
    write(dir.path(), "p.yaml", &command_pipeline(""));
    let o = bpmcal(dir.path(), &["dag", "p.yaml", "--format", "mermaid"]);
    assert!(stdout(&o).contains("pack --> m"), "{}", stdout(&o));
    let o = bpmcal(dir.path(), &["status", "p.yaml"]);
    assert!(stdout(&o).contains("missing  pack"), "{}", stdout(&o));
    run_json(dir.path(), "p.yaml", &[]);
    let o = bpmcal(dir.path(), &["status", "p.yaml", "--set", "pack.nx=12"]);
    let s = stdout(&o);
    assert!(
        s.contains("stale    pack") && s.contains("parameter `nx` 10 -> 12"),
        "{s}"
    );
    let o = bpmcal(dir.path(), &["show", "p.yaml", "m", "--json"]);
    assert!(stdout(&o).contains("input_bytes"), "{}", stdout(&o));
}

/// `run --threads N` sets the stage threads: recorded in the manifest's
/// `ran_on`, never in a key; the artifacts are the same bytes.
#[test]
fn threads_flag_is_recorded_in_the_manifest_never_in_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: random, count: 600, width: 0.03, height: 0.03, packing_fraction: 1.0}\n  c:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, unbreakable: true, max_strain: 2.0e-5}\n",
    );
    let mut seen = Vec::new();
    for n in ["1", "2"] {
        let store = format!("s{n}");
        let doc = run_json(d, "p.yaml", &["--threads", n, "--store", &store]);
        let c = stage(&doc, "c");
        let key = c["key"].as_str().unwrap().to_string();
        let m: serde_json::Value = serde_json::from_slice(
            &std::fs::read(d.join(&store).join("instances").join(format!("{key}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(
            m["ran_on"]["threads"],
            n.parse::<u64>().unwrap(),
            "{}",
            m["ran_on"]
        );
        let series = std::fs::read(d.join(c["outputs"]["series"].as_str().unwrap())).unwrap();
        seen.push((key, series));
    }
    assert_eq!(seen[0].0, seen[1].0, "the thread count changed the key");
    assert!(seen[0].1 == seen[1].1, "the thread count changed the bytes");
    let o = bpmcal(d, &["run", "p.yaml", "--threads", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
}
