//! Bounded random-mutation fuzzing of pipeline YAML, `--set` overrides and
//! imported packing files through the real CLI: every input either runs
//! (exit 0) or is refused with exit 2 and a message; never a panic, an
//! abort or a hang. Deterministic (fixed seed); `BPMCAL_FUZZ_CASES` scales
//! the number of inputs (default 400 YAML, 100 `--set`, 150 packing files).

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};

const SEEDS: &[&str] = &[
    r#"
params:
  r: 1.0e-3
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 10, ny: 11, radius: "${r}", tol: 1.0e-6}
  sq:
    uses: packing
    with: {method: lattice, lattice: square, nx: 8, ny: 8, radius: "${r}"}
"#,
    r#"
name: fuzz
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, count: 400, width: 0.04, height: 0.04}
    sweep: {packing_fraction: [0.92, 1.0, 1.08]}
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
"#,
    r#"
stages:
  cp:
    uses: packing
    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}
  comp:
    uses: compression_test
    inputs: {packing: cp}
    with: {alpha: 1.1, max_strain: 3.0e-4, snapshot_strains: [0.0001]}
  frac:
    uses: fracture_statistics
    inputs: {compression: comp}
    with: {state: end, grid_nx: 10, grid_ny: 20}
  gf:
    uses: gf_calibration
    inputs: {template: comp}
    with: {curve: c.csv, x_unit: "1", y_unit: Pa, final_strain: 1.0e-4, gf_low: 0.1, gf_high: 2.0}
"#,
    r#"
params:
  counts: [100, 200]
stages:
  p:
    uses: packing
    with: {method: random, width: 0.03, height: 0.03, packing_fraction: 1.0}
    sweep: {count: "${counts}", seed: [1, 2]}
    mode: zip
  e:
    uses: elastic_run
    inputs: {packing: p}
"#,
];

const TOKENS: &[&str] = &[
    ":",
    "{",
    "}",
    "[",
    "]",
    ",",
    "\"",
    "'",
    "-",
    "\n",
    "  ",
    "$",
    "${r}",
    "${",
    "${nope}",
    "1e308",
    "-1",
    "0",
    "1.0e9",
    "1e18",
    ".nan",
    ".inf",
    "-.inf",
    "~",
    "&a ",
    "*a",
    "!!str ",
    "#",
    "\t",
    "é",
    "..",
    "/",
    "[0]",
    "sweep: {count: [1, 2]}",
    "uses: packing",
    "with: {}",
    "inputs: {}",
    "{\"\": 1}",
    "999999999999999999999",
    "5e-324",
    "mode: grid",
    "name: ..",
    "stage_types: {}",
    "true",
    "null",
    "[]",
    "\"\"",
    "? ",
    "|",
    ">",
    "%",
    "@",
    "`",
];

const EXTREMES: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "5e-324",
    "1e9",
    "1e18",
    "4294967296",
    ".nan",
    ".inf",
    "1.5",
    "\"x\"",
    "[]",
    "{}",
    "null",
    "999999999999999999999999",
];

fn within(dir: &Path, args: &[&str], secs: u64) -> Output {
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("hang: bpmcal {args:?} still running after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.wait_with_output().unwrap()
}

fn char_boundary(s: &str, mut k: usize) -> usize {
    k = k.min(s.len());
    while !s.is_char_boundary(k) {
        k -= 1;
    }
    k
}

fn mutate(rng: &mut rand::rngs::ChaCha8Rng, text: &str) -> String {
    let mut s = text.to_string();
    let n = 1 + rng.random::<u32>() as usize % 2;
    for _ in 0..n {
        let pos = char_boundary(&s, rng.random::<u64>() as usize % (s.len() + 1));
        match rng.random::<u32>() % 6 {
            0 => {
                let end = char_boundary(&s, pos + 1 + rng.random::<u32>() as usize % 6);
                s.replace_range(pos..end, "");
            }
            1 | 2 => {
                let t = TOKENS[rng.random::<u32>() as usize % TOKENS.len()];
                s.insert_str(pos, t);
            }
            3 => {
                // Replace the number nearest `pos` with an extreme value.
                let bytes = s.as_bytes();
                if let Some(a) = (pos..s.len()).find(|&k| bytes[k].is_ascii_digit()) {
                    let b = (a..s.len())
                        .find(|&k| {
                            !(bytes[k].is_ascii_alphanumeric()
                                || matches!(bytes[k], b'.' | b'-' | b'+'))
                        })
                        .unwrap_or(s.len());
                    let e = EXTREMES[rng.random::<u32>() as usize % EXTREMES.len()];
                    s.replace_range(a..b, e);
                }
            }
            4 => {
                let lines: Vec<&str> = s.lines().collect();
                if !lines.is_empty() {
                    let k = rng.random::<u32>() as usize % lines.len();
                    let mut v: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
                    v.insert(k, lines[k].to_string());
                    s = v.join("\n");
                }
            }
            _ => {
                let mut v: Vec<String> = s.lines().map(str::to_string).collect();
                if v.len() > 1 {
                    let a = rng.random::<u32>() as usize % v.len();
                    let b = rng.random::<u32>() as usize % v.len();
                    v.swap(a, b);
                    s = v.join("\n");
                }
            }
        }
    }
    s
}

fn cases(default: usize) -> usize {
    std::env::var("BPMCAL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Exit 0 or 2 with a message; never a panic or a signal.
fn judge(o: &Output, what: &str) {
    let e = stderr(o);
    assert!(!e.contains("panicked"), "panic on {what}:\n{e}");
    match o.status.code() {
        Some(0) => {}
        Some(2) => assert!(e.contains("error"), "exit 2 without a message on {what}"),
        other => panic!("exit {other:?} on {what}:\n{e}"),
    }
}

#[test]
fn mutated_pipelines_are_run_or_refused_with_exit_2_never_a_panic_or_hang() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "c.csv",
        "strain,stress\n0,0\n0.0001,1e6\n0.0002,5e5\n",
    );
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(17);
    let n = cases(400);
    let t0 = Instant::now();
    let (mut ok, mut refused) = (0, 0);
    for k in 0..n {
        let seed = SEEDS[k % SEEDS.len()];
        let text = mutate(&mut rng, seed);
        write(dir.path(), "p.yaml", &text);
        let o = within(dir.path(), &["run", "p.yaml", "--dry-run"], 30);
        judge(&o, &format!("case {k}:\n{text}"));
        if o.status.success() {
            ok += 1;
        } else {
            refused += 1;
        }
    }
    eprintln!(
        "fuzz: {n} mutated pipelines in {:.1} s: {ok} valid, {refused} refused with exit 2",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        refused > n / 10 && ok > 0,
        "the mutations exercise both outcomes"
    );
}

#[test]
fn random_set_overrides_are_applied_or_refused_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SEEDS[0]);
    let keys = [
        "hex.nx",
        "hex.ny",
        "hex.radius",
        "hex.tol",
        "sq.nx",
        "r",
        "hex.",
        ".nx",
        "",
        "hex.nope",
        "nope.nx",
        "hex.method",
        "hex.lattice",
        "a.b.c",
        "hex.count",
    ];
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(18);
    let n = cases(400) / 4;
    let t0 = Instant::now();
    for _ in 0..n {
        let k = keys[rng.random::<u32>() as usize % keys.len()];
        let v = EXTREMES[rng.random::<u32>() as usize % EXTREMES.len()];
        let set = format!("{k}={v}");
        let o = within(
            dir.path(),
            &["run", "p.yaml", "--dry-run", "--set", &set],
            30,
        );
        judge(&o, &format!("--set {set}"));
    }
    eprintln!(
        "fuzz: {n} random --set overrides in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

#[test]
fn mutated_packing_files_are_imported_or_refused_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: file, file: d.csv, width: 0.01, height: 0.01, tol: 1.0e-6}\n",
    );
    let seed = "x,y,r\n0.001,0.001,0.001\n0.003,0.001,0.001\n0.002,0.0027,0.001\n0.005,0.005,0.0012\n0.008,0.008,0.0009\n";
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(19);
    let n = cases(400) * 3 / 8;
    let t0 = Instant::now();
    for k in 0..n {
        let text = mutate(&mut rng, seed);
        write(dir.path(), "d.csv", &text);
        let o = within(dir.path(), &["run", "p.yaml"], 30);
        judge(&o, &format!("packing file {k}:\n{text}"));
    }
    eprintln!(
        "fuzz: {n} mutated packing files in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}
