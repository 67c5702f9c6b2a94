//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_bpmcal"))
}

/// Run bpmcal in `dir` with `args`.
pub fn bpmcal(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .output()
        .expect("bpmcal runs")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The stdout of a command that must have succeeded (else a panic with its
/// exit code and both streams).
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}: {}\n{}",
        o.status.code(),
        stderr(o),
        stdout(o)
    );
    stdout(o)
}

/// Panics unless python3 can import `module` (scripts/test.sh installs
/// what the tests need).
pub fn require_python_module(module: &str) {
    let probe = Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output();
    assert!(
        probe.map(|o| o.status.success()).unwrap_or(false),
        "{module} is required for this test: python3 -m pip install {module} (scripts/test.sh installs it)"
    );
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `bpmcal run --json` and the parsed document.
pub fn run_json(dir: &Path, pipeline: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["run", pipeline, "--json"];
    args.extend_from_slice(extra);
    let o = bpmcal(dir, &args);
    assert!(
        o.status.success(),
        "run failed: {}\n{}",
        stderr(&o),
        stdout(&o)
    );
    serde_json::from_slice(&o.stdout).expect("stdout is one JSON document")
}

pub fn statuses(doc: &serde_json::Value) -> Vec<(String, String, String)> {
    doc["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["instance"].as_str().unwrap().to_string(),
                s["status"].as_str().unwrap().to_string(),
                s["key"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect()
}

pub fn count(doc: &serde_json::Value, status: &str) -> usize {
    statuses(doc).iter().filter(|s| s.1 == status).count()
}

pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The report of instance `instance` in a `run --json` document.
pub fn stage<'a>(doc: &'a serde_json::Value, instance: &str) -> &'a serde_json::Value {
    doc["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["instance"] == instance)
        .unwrap_or_else(|| panic!("no instance `{instance}`"))
}

/// A numeric summary key of an instance report.
pub fn num(v: &serde_json::Value, key: &str) -> f64 {
    v["summary"][key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary key `{key}` missing: {}", v["summary"]))
}

/// Relative difference |a/b − 1|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

/// `bpmcal run p.yaml` in `dir` must exit 2 and name every needle on stderr.
pub fn expect_exit_2(dir: &Path, label: &str, needles: &[&str]) {
    let o = bpmcal(dir, &["run", "p.yaml"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{label}: expected exit 2: {e}");
    for n in needles {
        assert!(e.contains(n), "{label}: stderr does not name {n}: {e}");
    }
}
