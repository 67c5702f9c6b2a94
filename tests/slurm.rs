//! The SLURM executor against a real one-node SLURM on this machine
//!. `bash scripts/slurm/start.sh` starts it (CI's `.ci/run` does);
//! without it these tests fail and say so.

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Panics with what to do unless `sinfo` answers and shows a usable node.
fn cluster() {
    static UP: OnceLock<Result<(), String>> = OnceLock::new();
    let r = UP.get_or_init(|| {
        let o = Command::new("sinfo")
            .args(["-h", "-o", "%t"])
            .output()
            .map_err(|e| format!("`sinfo` cannot run ({e}): SLURM is not installed"))?;
        let states = String::from_utf8_lossy(&o.stdout).to_string();
        if !o.status.success() {
            return Err(format!(
                "`sinfo` failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
        if !states
            .lines()
            .any(|s| matches!(s.trim().trim_end_matches('*'), "idle" | "mix" | "alloc"))
        {
            return Err(format!("no usable SLURM node (sinfo states: {states:?})"));
        }
        Ok(())
    });
    if let Err(e) = r {
        panic!("{e}\nThese tests need the local SLURM cluster: run `bash scripts/slurm/start.sh` (as root) first; CI's .ci/run starts it.");
    }
}

fn slurm(args: &[&str]) -> String {
    let o = Command::new(args[0]).args(&args[1..]).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Wait until a job named `name` runs; its id.
fn running_job(name: &str, within: Duration) -> String {
    let t0 = Instant::now();
    loop {
        let out = slurm(&["squeue", "-h", "-n", name, "-o", "%i|%T"]);
        if let Some(id) = out.lines().find_map(|l| {
            let (id, st) = l.split_once('|')?;
            (st == "RUNNING").then(|| id.to_string())
        }) {
            return id;
        }
        assert!(
            t0.elapsed() < within,
            "no running job named {name} after {within:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn spawn_run(dir: &Path, args: &[&str]) -> std::process::Child {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn json_of(o: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}): {}\nstderr: {}",
            stdout(o),
            stderr(o)
        )
    })
}

fn instance<'a>(doc: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    doc["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["instance"] == id)
        .unwrap_or_else(|| panic!("no instance {id} in {doc}"))
}

fn manifest(store: &Path, key: &str) -> serde_json::Value {
    let p = store.join("instances").join(format!("{key}.json"));
    serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap()
}

const SWEEP: &str = r#"
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.02, height: 0.02, seed: 3}
    sweep: {count: [200, 300, 400]}
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 12, ny: 13, radius: 1.0e-3}
    executor: {time: 5, cpus_per_task: 2}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {E: 30.0e9, nu: 0.3, pressure: 1.0e6, bottom: roller}
"#;

#[test]
fn sweep_on_slurm_is_byte_identical_to_a_local_run() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let t0 = Instant::now();
    let local = run_json(dir.path(), "p.yaml", &["--store", "local"]);
    let remote = run_json(
        dir.path(),
        "p.yaml",
        &["--store", "remote", "--executor", "slurm", "--time", "5"],
    );
    eprintln!(
        "slurm run of 7 instances: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(count(&remote, "ran"), 7, "{remote}");
    let (ls, rs) = (statuses(&local), statuses(&remote));
    assert_eq!(ls.len(), rs.len());
    let mut jobs = std::collections::BTreeSet::new();
    for (l, r) in ls.iter().zip(&rs) {
        assert_eq!(l.0, r.0);
        assert_eq!(l.2, r.2, "{}: same key on both executors", l.0);
        let (ml, mr) = (
            manifest(&dir.path().join("local"), &l.2),
            manifest(&dir.path().join("remote"), &r.2),
        );
        assert_eq!(ml["outputs"], mr["outputs"], "{}: same objects", l.0);
        assert_eq!(ml["summary"], mr["summary"], "{}: same summary", l.0);
        for (name, o) in mr["outputs"].as_object().unwrap() {
            let h = o["hash"].as_str().unwrap();
            let f = format!("objects/{}/{h}.{}", &h[..2], o["format"].as_str().unwrap());
            let (a, b) = (
                std::fs::read(dir.path().join("local").join(&f)).unwrap(),
                std::fs::read(dir.path().join("remote").join(&f)).unwrap(),
            );
            assert!(a == b, "{} output {name}: bytes differ", l.0);
        }
        // Provenance: where it ran, in the manifest only.
        assert_eq!(ml["ran_on"]["executor"], "local");
        assert_eq!(mr["ran_on"]["executor"], "slurm", "{}", mr["ran_on"]);
        let job = mr["ran_on"]["slurm_job_id"].as_str().unwrap().to_string();
        assert!(job.parse::<u64>().is_ok(), "{job}");
        assert!(mr["ran_on"]["slurm_node"]
            .as_str()
            .is_some_and(|n| !n.is_empty()));
        assert!(jobs.insert(job), "one job per instance");
    }
    // The stage's `executor:` mapping reached its job; the worker used its CPUs.
    let hex = rs.iter().find(|s| s.0 == "hex").unwrap();
    let script = std::fs::read_to_string(
        dir.path()
            .join("remote/jobs")
            .join(format!("{}.sbatch", hex.2)),
    )
    .unwrap();
    assert!(script.contains("#SBATCH --time=5\n"), "{script}");
    assert!(script.contains("#SBATCH --cpus-per-task=2\n"), "{script}");
    let mh = manifest(&dir.path().join("remote"), &hex.2);
    assert_eq!(mh["ran_on"]["threads"], 2);
    // Rerun: everything cached, nothing submitted.
    let again = run_json(
        dir.path(),
        "p.yaml",
        &["--store", "remote", "--executor", "slurm"],
    );
    assert_eq!(count(&again, "cached"), 7);
    let o = bpmcal(dir.path(), &["verify", "--store", "remote"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A stage that blocks until a gate file exists (the gate path is a plain
/// string, so creating the file does not change the key).
const GATED: &str = r#"
stage_types:
  gated:
    version: 1
    doc: waits for a file, then writes one row
    command: ["sh", "-c", "while [ ! -e \"$0\" ]; do sleep 0.1; done; echo 'x' > \"$1/row.csv\"; echo 'x' >> \"$1/row.csv\"", "{params.gate}", "{out}"]
    params:
      gate: {type: string, doc: the file to wait for}
    outputs:
      row: {format: csv, doc: a row}
stages:
  quick:
    uses: packing
    with: {method: lattice, lattice: square, nx: 8, ny: 8, radius: 1.0e-3}
  NAME:
    uses: gated
    with: {gate: GATE}
"#;

#[test]
fn cancelled_job_is_reported_leaves_nothing_and_the_next_run_recovers() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let gate = dir.path().join("gate");
    write(
        dir.path(),
        "p.yaml",
        &GATED
            .replace("NAME", "slow_to_cancel")
            .replace("GATE", &gate.display().to_string()),
    );
    let t0 = Instant::now();
    let child = spawn_run(
        dir.path(),
        &["run", "p.yaml", "--executor", "slurm", "--json"],
    );
    let job = running_job("bpmcal-slow_to_cancel", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(700)); // mid-stage
    slurm(&["scancel", &job]);
    let o = child.wait_with_output().unwrap();
    eprintln!("cancelled run: {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let doc = json_of(&o);
    let s = instance(&doc, "slow_to_cancel");
    assert_eq!(s["status"], "failed");
    let reason = s["reason"].as_str().unwrap();
    assert!(reason.contains(&format!("SLURM job {job}")), "{reason}");
    assert!(reason.contains("CANCELLED"), "{reason}");
    assert!(reason.contains("`slow_to_cancel`"), "{reason}");
    assert!(
        stderr(&o).contains("stage `slow_to_cancel`"),
        "{}",
        stderr(&o)
    );
    assert_eq!(instance(&doc, "quick")["status"], "ran");
    // Nothing accepted for the cancelled instance.
    let key = s["key"].as_str().unwrap();
    assert!(!dir
        .path()
        .join(format!(".bpmcal/instances/{key}.json"))
        .exists());
    let v = bpmcal(dir.path(), &["verify"]);
    assert!(v.status.success(), "{}", stderr(&v));
    // The next run resubmits it and succeeds; the rest is cached.
    std::fs::write(&gate, "").unwrap();
    let again = run_json(dir.path(), "p.yaml", &["--executor", "slurm"]);
    assert_eq!(instance(&again, "slow_to_cancel")["status"], "ran");
    assert_eq!(instance(&again, "slow_to_cancel")["key"], key);
    assert_eq!(instance(&again, "quick")["status"], "cached");
    let m = manifest(&dir.path().join(".bpmcal"), key);
    assert_ne!(m["ran_on"]["slurm_job_id"], job.as_str());
}

#[test]
fn a_run_killed_while_its_job_runs_is_resumed_by_adopting_the_job() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let gate = dir.path().join("gate");
    write(
        dir.path(),
        "p.yaml",
        &GATED
            .replace("NAME", "adopt_me")
            .replace("GATE", &gate.display().to_string()),
    );
    let mut first = spawn_run(
        dir.path(),
        &["run", "p.yaml", "--executor", "slurm", "--json"],
    );
    let job = running_job("bpmcal-adopt_me", Duration::from_secs(60));
    first.kill().unwrap(); // SIGKILL: the job outlives the run that submitted it
    first.wait().unwrap();
    let second = spawn_run(
        dir.path(),
        &["run", "p.yaml", "--executor", "slurm", "--json"],
    );
    // The second run waits for the running job instead of submitting another.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(1500) {
        let ids = slurm(&["squeue", "-h", "-n", "bpmcal-adopt_me", "-o", "%i"]);
        assert_eq!(
            ids.split_whitespace().collect::<Vec<_>>(),
            vec![job.as_str()]
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::fs::write(&gate, "").unwrap();
    let o = second.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let doc = json_of(&o);
    let s = instance(&doc, "adopt_me");
    assert_eq!(s["status"], "ran");
    let m = manifest(&dir.path().join(".bpmcal"), s["key"].as_str().unwrap());
    assert_eq!(
        m["ran_on"]["slurm_job_id"],
        job.as_str(),
        "the adopted job published"
    );
}

#[test]
fn job_over_its_time_limit_is_reported_as_timeout() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    // The gate never opens: the job runs until SLURM kills it (1 minute,
    // checked about every 30 s).
    write(
        dir.path(),
        "p.yaml",
        &GATED
            .replace("NAME", "never_done")
            .replace("GATE", &dir.path().join("never").display().to_string()),
    );
    let t0 = Instant::now();
    let o = bpmcal(
        dir.path(),
        &[
            "run",
            "p.yaml",
            "--executor",
            "slurm",
            "--time",
            "1",
            "--json",
        ],
    );
    let took = t0.elapsed();
    eprintln!("time-limit run: {:.1} s", took.as_secs_f64());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let doc = json_of(&o);
    let s = instance(&doc, "never_done");
    assert_eq!(s["status"], "failed");
    let reason = s["reason"].as_str().unwrap();
    assert!(reason.contains("TIMEOUT"), "{reason}");
    assert!(reason.contains("`never_done`"), "{reason}");
    assert!(reason.contains("time limit (--time=1)"), "{reason}");
    assert!(
        reason.contains("DUE TO TIME LIMIT"),
        "log tail in the report: {reason}"
    );
    assert!(took >= Duration::from_secs(55), "{took:?}");
    assert_eq!(instance(&doc, "quick")["status"], "ran");
    let key = s["key"].as_str().unwrap();
    assert!(!dir
        .path()
        .join(format!(".bpmcal/instances/{key}.json"))
        .exists());
}

const ONE_FAILS: &str = r#"
stage_types:
  sleepy:
    version: 1
    doc: sleeps, then writes one row
    command: ["sh", "-c", "sleep 3; echo 'x' > \"$1/row.csv\"; echo 'x' >> \"$1/row.csv\"", "{params.tag}", "{out}"]
    params:
      tag: {type: string, doc: a tag}
    outputs:
      row: {format: csv, doc: a row}
  broken:
    version: 1
    doc: fails
    command: ["sh", "-c", "echo 'boom: no such material' >&2; exit 3"]
    outputs:
      row: {format: csv, doc: a row}
  relay:
    version: 1
    doc: copies its input
    command: ["cp", "{inputs.x.row}", "{out}/row.csv"]
    inputs:
      x: {stage: [broken], doc: the input}
    outputs:
      row: {format: csv, doc: a row}
stages:
  bad:
    uses: broken
  after_bad:
    uses: relay
    inputs: {x: bad}
  good:
    uses: sleepy
    sweep: {tag: [a, b]}
"#;

#[test]
fn independent_instances_keep_running_when_one_fails() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", ONE_FAILS);
    let t0 = Instant::now();
    let o = bpmcal(
        dir.path(),
        &["run", "p.yaml", "--executor", "slurm", "--json"],
    );
    eprintln!(
        "run with a failing job: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let doc = json_of(&o);
    let bad = instance(&doc, "bad");
    let reason = bad["reason"].as_str().unwrap();
    assert_eq!(bad["status"], "failed");
    assert!(reason.contains("FAILED"), "{reason}");
    assert!(reason.contains("exit code 1"), "{reason}");
    assert!(
        reason.contains("boom: no such material"),
        "log tail: {reason}"
    );
    assert_eq!(
        instance(&doc, "after_bad")["reason"],
        "upstream `bad` failed"
    );
    for g in ["good[0]", "good[1]"] {
        assert_eq!(instance(&doc, g)["status"], "ran", "{doc}");
    }
    // The good jobs (3 s each) published after the failing job had ended:
    // its failure did not stop them.
    let mtime = |p: std::path::PathBuf| std::fs::metadata(&p).unwrap().modified().unwrap();
    let store = dir.path().join(".bpmcal");
    let bad_ended = mtime(
        store
            .join("jobs")
            .join(format!("{}.log", bad["key"].as_str().unwrap())),
    );
    for g in ["good[0]", "good[1]"] {
        let k = instance(&doc, g)["key"].as_str().unwrap();
        let published = mtime(store.join("instances").join(format!("{k}.json")));
        assert!(published > bad_ended, "{g} published after `bad` failed");
    }
    assert!(
        stderr(&o).contains("stage `bad` (broken) failed"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn dry_run_shows_the_sbatch_scripts_and_submits_nothing() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let doc = run_json(
        dir.path(),
        "p.yaml",
        &[
            "--executor",
            "slurm",
            "--dry-run",
            "--partition",
            "debug",
            "--time",
            "7",
        ],
    );
    let store = std::fs::canonicalize(dir.path()).unwrap().join(".bpmcal");
    let mut scripts = 0;
    for s in doc["stages"].as_array().unwrap() {
        assert_eq!(s["status"], "would_run");
        let Some(script) = s["script"].as_str() else {
            // Downstream keys depend on upstream outputs: no script yet.
            assert!(s["key"].is_null(), "{s}");
            continue;
        };
        scripts += 1;
        let key = s["key"].as_str().unwrap();
        assert!(script.starts_with("#!/bin/bash\n"), "{script}");
        assert!(script.contains("#SBATCH --partition=debug\n"), "{script}");
        let time = if s["instance"] == "hex" { "5" } else { "7" };
        assert!(
            script.contains(&format!("#SBATCH --time={time}\n")),
            "{script}"
        );
        assert!(
            script.contains(&format!(
                "{} exec-instance --store {} {key}\n",
                bin().display(),
                store.display()
            )),
            "{script}"
        );
    }
    assert_eq!(scripts, 4, "pack ×3 and hex");
    assert!(!dir.path().join(".bpmcal/jobs").exists(), "nothing written");
}

#[test]
fn dry_run_text_output_prints_the_sbatch_scripts() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    let o = bpmcal(
        dir.path(),
        &["run", "p.yaml", "--executor", "slurm", "--dry-run"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert_eq!(
        out.matches("#!/bin/bash").count(),
        4,
        "the text plan prints each would-run instance's sbatch script (src/cli.rs print_run \
         prints InstanceReport::script): {out}"
    );
    assert!(out.contains("#SBATCH --job-name=bpmcal-pack_0_"), "{out}");
    assert!(out.contains("exec-instance --store"), "{out}");
}

#[test]
fn rejected_submission_and_missing_sbatch_are_clear_errors() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SWEEP);
    // More CPUs than the node has: sbatch refuses (EnforcePartLimits=ALL).
    let o = bpmcal(
        dir.path(),
        &[
            "run",
            "p.yaml",
            "--executor",
            "slurm",
            "--cpus-per-task",
            "999",
            "--target",
            "pack",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("sbatch rejected the job"), "{e}");
    assert!(e.contains("pack["), "{e}");
    // No SLURM client on PATH.
    let o = Command::new(bin())
        .args(["run", "p.yaml", "--executor", "slurm", "--target", "hex"])
        .current_dir(dir.path())
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("`sbatch` is not on PATH"), "{e}");
    assert!(e.contains("scripts/slurm/start.sh"), "{e}");
}
