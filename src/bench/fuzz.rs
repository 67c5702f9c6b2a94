//! Bounded random-mutation fuzzing of pipeline YAML, `--set` overrides and
//! imported packing files through the real CLI. Every input either runs
//! (exit 0) or is refused with exit 2 and a message; a panic, another exit
//! code, a signal or a hang is a failure, reported with its input.
//!
//! Deterministic: each kind has a fixed seed, and the inputs depend only on
//! the seed and the count. `BPMCAL_FUZZ_CASES` scales the counts (default
//! 400: 400 pipelines, 100 overrides, 150 packing files). Nothing here
//! panics: a process that cannot be spawned is a failure of that input.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};

use super::Row;

/// Pipelines the YAML mutations start from.
pub const SEEDS: &[&str] = &[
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

/// Fragments inserted at random positions.
pub const TOKENS: &[&str] = &[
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

/// Values that replace a number, or follow a `--set` key.
pub const EXTREMES: &[&str] = &[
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

/// `--set` keys: real, misspelt, empty and nested.
pub const SET_KEYS: &[&str] = &[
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

/// The packing file the CSV mutations start from.
pub const PACKING_SEED: &str = "x,y,r\n0.001,0.001,0.001\n0.003,0.001,0.001\n0.002,0.0027,0.001\n0.005,0.005,0.0012\n0.008,0.008,0.0009\n";
const PACKING_PIPELINE: &str = "stages:\n  p:\n    uses: packing\n    with: {method: file, file: d.csv, width: 0.01, height: 0.01, tol: 1.0e-6}\n";
const CURVE: &str = "strain,stress\n0,0\n0.0001,1e6\n0.0002,5e5\n";

/// The three kinds of input, each with its own seed and share of the count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Mutated pipeline YAML, `run --dry-run`.
    Pipelines,
    /// Random `--set KEY=VALUE`, `run --dry-run`.
    Overrides,
    /// Mutated packing CSV files, a real `run`.
    PackingFiles,
}

impl Kind {
    pub const ALL: [Kind; 3] = [Kind::Pipelines, Kind::Overrides, Kind::PackingFiles];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Pipelines => "mutated pipeline YAML (run --dry-run)",
            Kind::Overrides => "random --set overrides (run --dry-run)",
            Kind::PackingFiles => "mutated packing CSV files (run)",
        }
    }

    pub fn seed(self) -> u64 {
        match self {
            Kind::Pipelines => 17,
            Kind::Overrides => 18,
            Kind::PackingFiles => 19,
        }
    }

    /// This kind's number of inputs for a base count (400 by default).
    pub fn count(self, base: usize) -> usize {
        match self {
            Kind::Pipelines => base,
            Kind::Overrides => base / 4,
            Kind::PackingFiles => base * 3 / 8,
        }
    }
}

/// The base count: `BPMCAL_FUZZ_CASES`, else 400.
pub fn base_count() -> usize {
    std::env::var("BPMCAL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(400)
}

/// One input that broke the contract.
#[derive(Debug, Clone)]
pub struct Failure {
    /// The input: the YAML or CSV text, or the `--set` argument.
    pub input: String,
    /// What happened: the exit, the signal or the hang, with stderr.
    pub what: String,
}

#[derive(Debug, Clone)]
pub struct Report {
    pub kind: Kind,
    pub seed: u64,
    pub inputs: usize,
    /// Exit 0.
    pub valid: usize,
    /// Exit 2 with a message.
    pub refused: usize,
    pub failures: Vec<Failure>,
    pub seconds: f64,
}

impl Report {
    /// One line: counts and time.
    pub fn line(&self) -> String {
        format!(
            "fuzz: {}: {} inputs (seed {}) in {:.1} s: {} valid, {} refused with exit 2, {} failures",
            self.kind.name(),
            self.inputs,
            self.seed,
            self.seconds,
            self.valid,
            self.refused,
            self.failures.len()
        )
    }
}

enum Outcome {
    Valid,
    Refused,
}

/// Runs `exe ARGS` in `dir` with a deadline; stdout discarded.
fn within(
    exe: &Path,
    dir: &Path,
    args: &[&str],
    timeout: Duration,
) -> Result<(i32, String), String> {
    let mut child = Command::new(exe)
        .args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .env("RAYON_NUM_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    // Drain stderr on a thread so a chatty child never blocks on a full pipe.
    let mut pipe = child.stderr.take();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(p) = pipe.as_mut() {
            use std::io::Read;
            let mut b = Vec::new();
            let _ = p.read_to_end(&mut b);
            s = String::from_utf8_lossy(&b).into_owned();
        }
        s
    });
    let t0 = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break s,
            Ok(None) if t0.elapsed() > timeout => {
                let _ = child.kill();
                let _ = child.wait();
                let _ = reader.join();
                return Err(format!(
                    "hang: still running after {:.0} s",
                    timeout.as_secs_f64()
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => return Err(format!("waiting: {e}")),
        }
    };
    let err = reader.join().unwrap_or_default();
    match status.code() {
        Some(c) => Ok((c, err)),
        None => {
            use std::os::unix::process::ExitStatusExt;
            Err(format!(
                "killed by signal {}:\n{err}",
                status.signal().unwrap_or(0)
            ))
        }
    }
}

/// Exit 0, or exit 2 with a message; never a panic, a signal or a hang.
fn judge(r: Result<(i32, String), String>) -> Result<Outcome, String> {
    let (code, err) = r?;
    if err.contains("panicked") {
        return Err(format!("panic (exit {code}):\n{err}"));
    }
    match code {
        0 => Ok(Outcome::Valid),
        2 if err.contains("error") => Ok(Outcome::Refused),
        2 => Err("exit 2 without a message".into()),
        c => Err(format!("exit {c}:\n{err}")),
    }
}

fn char_boundary(s: &str, mut k: usize) -> usize {
    k = k.min(s.len());
    while !s.is_char_boundary(k) {
        k -= 1;
    }
    k
}

fn pick<'a>(rng: &mut rand::rngs::ChaCha8Rng, v: &[&'a str]) -> &'a str {
    v[rng.random::<u32>() as usize % v.len()]
}

/// One or two random edits: a deletion, an inserted token, a number replaced
/// by an extreme value, a duplicated line or two swapped lines.
pub fn mutate(rng: &mut rand::rngs::ChaCha8Rng, text: &str) -> String {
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
                let t = pick(rng, TOKENS);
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
                    let e = pick(rng, EXTREMES);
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

/// The `n` inputs of a kind for `seed`, in order (pure; no I/O).
pub fn inputs(kind: Kind, n: usize, seed: u64) -> Vec<String> {
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|k| match kind {
            Kind::Pipelines => mutate(&mut rng, SEEDS[k % SEEDS.len()]),
            Kind::Overrides => {
                let key = pick(&mut rng, SET_KEYS);
                let v = pick(&mut rng, EXTREMES);
                format!("{key}={v}")
            }
            Kind::PackingFiles => mutate(&mut rng, PACKING_SEED),
        })
        .collect()
}

fn scratch() -> Result<PathBuf, String> {
    let d = std::env::temp_dir().join(format!(
        "bpmcal-fuzz-{}-{}",
        std::process::id(),
        super::unique()
    ));
    std::fs::create_dir_all(&d).map_err(|e| format!("{}: {e}", d.display()))?;
    Ok(d)
}

fn put(dir: &Path, name: &str, text: &str) -> Result<(), String> {
    std::fs::write(dir.join(name), text).map_err(|e| format!("{name}: {e}"))
}

/// Runs `n` inputs of `kind` from `seed` through `exe`, each with `timeout`.
/// Never panics: set-up errors and processes that cannot start are counted
/// as failures.
pub fn run_kind(exe: &Path, kind: Kind, n: usize, seed: u64, timeout: Duration) -> Report {
    let t0 = Instant::now();
    let mut r = Report {
        kind,
        seed,
        inputs: n,
        valid: 0,
        refused: 0,
        failures: Vec::new(),
        seconds: 0.0,
    };
    let dir = match scratch() {
        Ok(d) => d,
        Err(e) => {
            r.failures.push(Failure {
                input: String::new(),
                what: format!("no scratch directory: {e}"),
            });
            return r;
        }
    };
    let setup = match kind {
        Kind::Pipelines => put(&dir, "c.csv", CURVE),
        Kind::Overrides => put(&dir, "p.yaml", SEEDS[0]),
        Kind::PackingFiles => put(&dir, "p.yaml", PACKING_PIPELINE),
    };
    if let Err(e) = setup {
        r.failures.push(Failure {
            input: String::new(),
            what: format!("set-up: {e}"),
        });
    } else {
        for input in inputs(kind, n, seed) {
            let outcome = match kind {
                Kind::Pipelines => put(&dir, "p.yaml", &input).and_then(|_| {
                    judge(within(exe, &dir, &["run", "p.yaml", "--dry-run"], timeout))
                }),
                Kind::Overrides => judge(within(
                    exe,
                    &dir,
                    &["run", "p.yaml", "--dry-run", "--set", &input],
                    timeout,
                )),
                Kind::PackingFiles => put(&dir, "d.csv", &input)
                    .and_then(|_| judge(within(exe, &dir, &["run", "p.yaml"], timeout))),
            };
            match outcome {
                Ok(Outcome::Valid) => r.valid += 1,
                Ok(Outcome::Refused) => r.refused += 1,
                Err(what) => r.failures.push(Failure { input, what }),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    r.seconds = t0.elapsed().as_secs_f64();
    r
}

/// Every kind at `base` (see [`Kind::count`]) with its own seed.
pub fn run_all(exe: &Path, base: usize, timeout: Duration) -> Vec<Report> {
    Kind::ALL
        .iter()
        .map(|&k| run_kind(exe, k, k.count(base), k.seed(), timeout))
        .collect()
}

/// The bench group: a row per kind with its input count and time. `--quick`
/// runs a quarter of the inputs.
pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let exe = super::exe()?;
    let base = if quick {
        (base_count() / 4).max(4)
    } else {
        base_count()
    };
    for r in run_all(&exe, base, Duration::from_secs(30)) {
        eprintln!("{}", r.line());
        let mut extra = format!(
            "{} valid, {} refused with exit 2, {} failures",
            r.valid,
            r.refused,
            r.failures.len()
        );
        if let Some(f) = r.failures.first() {
            let clip = |s: &str| s.chars().take(200).collect::<String>();
            extra.push_str(&format!(
                "; first: {} on {:?}",
                clip(&f.what).replace('\n', " "),
                clip(&f.input)
            ));
        }
        rows.push(Row {
            stage: "fuzz".into(),
            case: r.kind.name().into(),
            resolution: format!("{} inputs (seed {})", r.inputs, r.seed),
            time_s: r.seconds,
            error: None,
            reference: "exit 0, or exit 2 with a message; no panic, signal or hang".into(),
            note: super::note(&extra, f64::NAN),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_depend_only_on_kind_count_and_seed() {
        for k in Kind::ALL {
            let a = inputs(k, 20, k.seed());
            assert_eq!(a, inputs(k, 20, k.seed()));
            assert_eq!(a[..10], inputs(k, 10, k.seed())[..]);
            assert_ne!(a, inputs(k, 20, k.seed() + 1));
        }
    }

    #[test]
    fn default_counts_are_400_100_150() {
        let c: Vec<usize> = Kind::ALL.iter().map(|k| k.count(400)).collect();
        assert_eq!(c, [400, 100, 150]);
    }

    #[test]
    fn a_missing_executable_is_a_failure_per_input_not_a_panic() {
        let r = run_kind(
            Path::new("/nonexistent/bpmcal"),
            Kind::Overrides,
            3,
            1,
            Duration::from_secs(5),
        );
        assert_eq!((r.inputs, r.valid, r.refused), (3, 0, 0));
        assert_eq!(r.failures.len(), 3);
        assert!(
            r.failures[0].what.contains("cannot start"),
            "{:?}",
            r.failures
        );
    }
}
