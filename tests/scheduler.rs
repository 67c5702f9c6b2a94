//! The scheduler seen from the command line: `run --force`, `--keep-going`,
//! and the progress lines written when stdout is not a terminal.

mod common;
use common::*;

use std::process::{Command, Output};

/// Cheap external-command stage types: `relay` writes its parameter,
/// `fail` exits non-zero, `slow` sleeps first.
const TYPES: &str = r#"
stage_types:
  relay:
    command: ["sh", "-c", "echo {params.i} > {out}/o.csv"]
    params:
      i: {type: int, default: 0, doc: an index}
    inputs:
      x: {stage: [relay, fail, slow], many: true, optional: true, doc: upstream}
    outputs:
      o: {format: csv, doc: one number}
  fail:
    command: ["sh", "-c", "echo broken >&2; exit 3"]
    outputs:
      o: {format: csv, doc: never written}
  slow:
    command: ["sh", "-c", "sleep {params.s}; echo slept > {out}/o.csv"]
    params:
      s: {type: float, default: 1.0, doc: seconds}
    outputs:
      o: {format: csv, doc: one word}
"#;

fn pipeline(stages: &str) -> String {
    format!("{TYPES}stages:\n{stages}")
}

const CHAIN: &str = r#"  src:
    uses: relay
    with: {i: 1}
  dn:
    uses: relay
    with: {i: 2}
    inputs: {x: src}
"#;

/// A failing instance first, an independent one after it (with `--jobs 1`
/// they start in this order), and one downstream of the failure.
const FAILING: &str = r#"  a:
    uses: fail
  b:
    uses: relay
    with: {i: 5}
  c:
    uses: relay
    inputs: {x: a}
"#;

fn run_env(dir: &std::path::Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(bin());
    c.args(args).current_dir(dir).env_remove("BPMCAL_STORE");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("bpmcal runs")
}

/// Progress lines (`bpmcal: DONE/TOTAL ...`), not the final error line.
fn progress_lines(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter(|l| {
            l.strip_prefix("bpmcal: ")
                .and_then(|r| r.split(' ').next())
                .is_some_and(|w| w.contains('/'))
        })
        .collect()
}

fn json_of(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).expect("stdout is one JSON document")
}

#[test]
fn force_reruns_the_named_stage_says_forced_and_early_cutoff_keeps_downstream_cached() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &pipeline(CHAIN));
    let a = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&a, "ran"), 2);

    let b = run_json(dir.path(), "p.yaml", &["--force", "src"]);
    assert_eq!(stage(&b, "src")["status"], "ran");
    assert_eq!(stage(&b, "src")["reason"], "forced");
    assert_eq!(stage(&b, "src")["key"], stage(&a, "src")["key"]);
    assert_eq!(
        stage(&b, "dn")["status"],
        "cached",
        "same output, same downstream key: no rerun"
    );
    assert_eq!(stage(&b, "dn")["key"], stage(&a, "dn")["key"]);

    // Forcing the downstream stage (by instance id) reruns only it.
    let c = run_json(dir.path(), "p.yaml", &["--force", "dn"]);
    assert_eq!(stage(&c, "src")["status"], "cached");
    assert_eq!(stage(&c, "dn")["status"], "ran");
    assert_eq!(stage(&c, "dn")["reason"], "forced");

    // A dry run says what forcing would do and runs nothing.
    let d = run_json(dir.path(), "p.yaml", &["--force", "src", "--dry-run"]);
    assert_eq!(stage(&d, "src")["status"], "would_run");
    assert_eq!(stage(&d, "src")["reason"], "forced");
    assert_eq!(stage(&d, "dn")["status"], "would_run");

    // Without --force everything is cached again.
    let e = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&e, "cached"), 2);
}

#[test]
fn force_of_an_unknown_stage_is_exit_2_naming_the_stages() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &pipeline(CHAIN));
    let o = bpmcal(dir.path(), &["run", "p.yaml", "--force", "nope"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("--force nope: no stage named `nope`") && e.contains("src, dn"),
        "{e}"
    );
}

#[test]
fn keep_going_is_the_default_and_false_starts_nothing_after_the_first_failure() {
    for (flag, b_status) in [
        (None, "ran"),
        (Some("--keep-going"), "ran"),
        (Some("--keep-going=true"), "ran"),
        (Some("--keep-going=false"), "skipped"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "p.yaml", &pipeline(FAILING));
        let mut args = vec!["run", "--jobs", "1", "--json"];
        args.extend(flag);
        // The pipeline after the bare flag: `--keep-going` takes no value
        // unless given with `=`.
        args.push("p.yaml");
        let o = bpmcal(dir.path(), &args);
        assert_eq!(o.status.code(), Some(1), "{flag:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("stage `a` (fail) failed"),
            "{flag:?}: {}",
            stderr(&o)
        );
        let doc = json_of(&o);
        assert_eq!(stage(&doc, "a")["status"], "failed", "{flag:?}");
        assert_eq!(stage(&doc, "b")["status"], b_status, "{flag:?}");
        if b_status == "skipped" {
            assert_eq!(
                stage(&doc, "b")["reason"],
                "not started: `a` failed and --keep-going=false"
            );
        }
        assert_eq!(stage(&doc, "c")["status"], "failed", "{flag:?}");
        assert_eq!(stage(&doc, "c")["reason"], "upstream `a` failed");
    }
}

#[test]
fn keep_going_false_still_takes_cached_instances_from_the_store() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &pipeline(FAILING));
    // b is computed once while a fails.
    let first = bpmcal(dir.path(), &["run", "p.yaml", "--json", "--jobs", "1"]);
    assert_eq!(stage(&json_of(&first), "b")["status"], "ran");
    let o = bpmcal(
        dir.path(),
        &[
            "run",
            "p.yaml",
            "--json",
            "--jobs",
            "1",
            "--keep-going=false",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        stage(&json_of(&o), "b")["status"],
        "cached",
        "stopping means starting no stage, not hiding stored results"
    );
}

#[test]
fn piped_stdout_gets_one_line_per_instance_as_it_settles_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "{}  hex:\n    uses: packing\n    with: {{method: lattice, lattice: hex, nx: 6, ny: 7, radius: 1.0e-3, tol: 1.0e-6}}\n",
        pipeline(CHAIN)
    );
    write(dir.path(), "p.yaml", &text);
    // `output()` pipes stdout: not a terminal.
    let o = bpmcal(dir.path(), &["run", "p.yaml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    let lines = progress_lines(&e);
    assert_eq!(lines.len(), 3, "one line per instance that ran: {e}");
    for id in ["src", "dn", "hex"] {
        assert!(
            lines
                .iter()
                .any(|l| l.contains(&format!(" ran {id} in ")) && l.contains(" s")),
            "a line names {id}, its status and wall time: {e}"
        );
    }
    assert!(lines.iter().all(|l| l.contains("/3 ran ")), "{e}");
    let hex = lines.iter().find(|l| l.contains(" ran hex ")).unwrap();
    assert!(
        hex.contains("(particles = "),
        "the packing's first summary value: {hex}"
    );
    // The result on stdout keeps its format.
    let out = stdout(&o);
    assert!(out.contains("done: 3 ran, 0 cached"), "{out}");
    assert!(!out.contains("bpmcal: "), "{out}");

    // A no-op rerun lists nothing (cached instances are only counted).
    let o = bpmcal(dir.path(), &["run", "p.yaml"]);
    assert!(o.status.success());
    assert!(progress_lines(&stderr(&o)).is_empty(), "{}", stderr(&o));
}

#[test]
fn a_failure_gets_its_line_and_json_mode_writes_nothing_but_the_document() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &pipeline(FAILING));
    let o = bpmcal(dir.path(), &["run", "p.yaml", "--jobs", "1"]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.lines()
            .any(|l| l.starts_with("bpmcal: 1/3 FAILED a in ") && l.contains("exited with")),
        "{e}"
    );
    assert!(
        e.lines()
            .any(|l| l.contains("FAILED c: upstream `a` failed")),
        "{e}"
    );
    assert!(e.lines().any(|l| l.contains(" ran b in ")), "{e}");

    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &pipeline(FAILING));
    let o = run_env(
        dir.path(),
        &["run", "p.yaml", "--jobs", "1", "--json"],
        &[("BPMCAL_HEARTBEAT_S", "0.01")],
    );
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        progress_lines(&e).is_empty() && e.contains("bpmcal: error: stage `a`"),
        "no progress lines with --json, only the error: {e}"
    );
    json_of(&o);
}

#[test]
fn heartbeat_names_the_running_instance_and_for_how_long() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &pipeline("  nap:\n    uses: slow\n    with: {s: 2.0}\n"),
    );
    let o = run_env(
        dir.path(),
        &["run", "p.yaml"],
        &[("BPMCAL_HEARTBEAT_S", "0.5")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    let beats: Vec<&str> = e
        .lines()
        .filter(|l| l.starts_with("bpmcal: 0/1 settled (0 cached) after "))
        .collect();
    assert!(
        beats.len() >= 2,
        "a heartbeat every 0.5 s of a 2 s stage: {e}"
    );
    assert!(
        beats.iter().all(|l| l.contains("; running: nap for ")),
        "{e}"
    );
    assert!(
        e.lines().any(|l| l.starts_with("bpmcal: 1/1 ran nap in ")),
        "{e}"
    );
}
