//! Runner overhead: the no-op rerun of fully cached pipelines, and how the
//! no-op rerun and the dry run grow with the instance count (10³ … 10⁵).

use std::path::Path;
use std::time::Instant;

use super::{median, Row};

/// A 61-instance pipeline: a 50-way sweep into a reduce, plus a 10-stage
/// chain; or (`sweep_only`) an n-way sweep.
pub fn pipeline_text(n_sweep: usize, chain: usize, reduce: bool) -> String {
    let list: Vec<String> = (0..n_sweep).map(|i| i.to_string()).collect();
    let mut s = String::from(
        r#"stage_types:
  relay:
    command: ["sh", "-c", "echo {params.i} > {out}/o.csv"]
    params:
      i: {type: int, default: 0, doc: an index}
    inputs:
      x: {stage: [relay], many: true, optional: true, doc: upstream relays}
    outputs:
      o: {format: csv, doc: one number}
stages:
"#,
    );
    s.push_str(&format!(
        "  src:\n    uses: relay\n    sweep: {{i: [{}]}}\n",
        list.join(", ")
    ));
    let mut prev = "src".to_string();
    if reduce {
        s.push_str("  reduce:\n    uses: relay\n    inputs: {x: src}\n");
        prev = "reduce".into();
    }
    for c in 0..chain {
        s.push_str(&format!(
            "  c{c}:\n    uses: relay\n    with: {{i: {c}}}\n    inputs: {{x: {prev}}}\n"
        ));
        prev = format!("c{c}");
    }
    s
}

fn time_process(dir: &Path, exe: &Path, reps: usize) -> Vec<f64> {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            let o = std::process::Command::new(exe)
                .args(["run", "p.yaml", "--json"])
                .current_dir(dir)
                .output()
                .expect("bpmcal runs");
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            t.elapsed().as_secs_f64()
        })
        .collect()
}

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let exe = super::exe()?;
    let cases: &[(usize, usize, bool, &str)] = if quick {
        &[(50, 10, true, "50-way sweep → reduce + 10-stage chain")]
    } else {
        &[
            (50, 10, true, "50-way sweep → reduce + 10-stage chain"),
            (250, 0, false, "250-way sweep"),
            (500, 0, false, "500-way sweep"),
        ]
    };
    for &(n, chain, reduce, what) in cases {
        let dir = tempfile_dir()?;
        std::fs::write(dir.join("p.yaml"), pipeline_text(n, chain, reduce))
            .map_err(|e| e.to_string())?;
        let instances = n + chain + usize::from(reduce);
        let t = Instant::now();
        let cold = time_process(&dir, &exe, 1)[0];
        let _ = t;
        let reps = if quick { 5 } else { 11 };
        let noop = time_process(&dir, &exe, reps);
        rows.push(Row {
            stage: "engine".into(),
            case: format!("{what} ({instances} instances), no-op rerun"),
            resolution: format!("{instances} instances"),
            time_s: median(&noop),
            error: None,
            reference: "all cached; wall time of `bpmcal run --json` as a process, median of runs"
                .into(),
            note: super::note(
                &format!("cold run {cold:.2} s (each instance spawns `sh`)"),
                f64::NAN,
            ),
        });
        let _ = std::fs::remove_dir_all(&dir);
        rows.push(snakemake_peer(n, chain, reduce, what, median(&noop), quick));
    }
    scale(quick, &exe, rows)?;
    if !quick {
        rows.push(million_dry_run(&exe)?);
    }
    Ok(())
}

/// A `side` × `side` grid sweep of the same one-disk packing (seed and
/// radius), `side`² instances.
pub fn grid_text(side: usize) -> String {
    let seeds: Vec<String> = (0..side).map(|i| i.to_string()).collect();
    let radii: Vec<String> = (0..side)
        .map(|i| format!("{:.6e}", 1.0e-3 + i as f64 * 1.0e-7))
        .collect();
    format!(
        "stages:\n  p:\n    uses: packing\n    with: {{method: lattice, lattice: square, nx: 1, ny: 1}}\n    sweep: {{seed: [{}], radius: [{}]}}\n",
        seeds.join(", "),
        radii.join(", ")
    )
}

/// The dry run of a 10⁶-instance grid sweep on an empty store: planning,
/// validating and keying every instance, and saying why each would run.
fn million_dry_run(exe: &Path) -> Result<Row, String> {
    let side = 1000;
    let n = side * side;
    let dir = tempfile_dir()?;
    std::fs::write(dir.join("p.yaml"), grid_text(side)).map_err(|e| e.to_string())?;
    let runs: Vec<(f64, u64)> = (0..3)
        .map(|_| timed_run(&dir, exe, &["--dry-run"], true))
        .collect::<Result<_, _>>()?;
    let out = std::fs::read_to_string(dir.join("stdout.txt")).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    if !out.contains(&format!("{n} would run")) {
        return Err(format!(
            "{n}-instance dry run: {}",
            out.lines().last().unwrap_or("")
        ));
    }
    let walls: Vec<f64> = runs.iter().map(|r| r.0).collect();
    let rss = runs.iter().map(|r| r.1).max().unwrap_or(0);
    let t = median(&walls);
    Ok(Row {
        stage: "engine".into(),
        case: format!("{n}-instance grid sweep ({side} seeds × {side} radii), dry run"),
        resolution: format!("{n} instances"),
        time_s: t,
        error: None,
        reference: "`bpmcal run --dry-run` on an empty store (every instance would run), median of 3 runs".into(),
        note: super::note(
            &format!(
                "{:.1} µs per instance; runs {}; peak RSS {:.0} MiB ({:.2} KiB per instance); goal under 10 s",
                t / n as f64 * 1e6,
                walls
                    .iter()
                    .map(|w| format!("{w:.2} s"))
                    .collect::<Vec<_>>()
                    .join(", "),
                rss as f64 / (1 << 20) as f64,
                rss as f64 / n as f64 / 1024.0
            ),
            f64::NAN,
        ),
    })
}

/// An n-way sweep of the cheapest built-in instance: a one-disk lattice
/// packing per seed (the seed does not change a lattice, so every instance
/// computes the same few bytes, under its own key).
pub fn sweep_text(n: usize) -> String {
    let seeds: Vec<String> = (0..n).map(|i| i.to_string()).collect();
    format!(
        "stages:\n  p:\n    uses: packing\n    with: {{method: lattice, lattice: square, nx: 1, ny: 1, radius: 1.0e-3}}\n    sweep: {{seed: [{}]}}\n",
        seeds.join(", ")
    )
}

/// `bpmcal run p.yaml ARGS` in `dir` (stdout and stderr to files there, as
/// from a batch job): its wall time, and its peak RSS in bytes when
/// `sample_rss` (VmHWM from /proc, sampled every 2 ms until it exits).
fn timed_run(
    dir: &Path,
    exe: &Path,
    args: &[&str],
    sample_rss: bool,
) -> Result<(f64, u64), String> {
    let file = |n: &str| std::fs::File::create(dir.join(n)).map_err(|e| e.to_string());
    let t = Instant::now();
    let mut child = std::process::Command::new(exe)
        .arg("run")
        .arg("p.yaml")
        .args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .stdout(file("stdout.txt")?)
        .stderr(file("stderr.txt")?)
        .spawn()
        .map_err(|e| e.to_string())?;
    let status_path = format!("/proc/{}/status", child.id());
    let mut hwm = 0u64;
    let status = if sample_rss {
        loop {
            if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
                break s;
            }
            if let Some(kb) = std::fs::read_to_string(&status_path).ok().and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("VmHWM:"))
                    .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            }) {
                hwm = hwm.max(kb * 1024);
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
    } else {
        child.wait().map_err(|e| e.to_string())?
    };
    let wall = t.elapsed().as_secs_f64();
    if !status.success() {
        let err = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
        return Err(format!("bpmcal run {}: {status}: {err}", args.join(" ")));
    }
    Ok((wall, hwm))
}

/// No-op rerun and dry run of 10³, 10⁴ (and, in the full bench, 10⁵)
/// instance sweeps: time, time per instance, growth over the size ten times
/// smaller, peak RSS and memory per instance.
fn scale(quick: bool, exe: &Path, rows: &mut Vec<Row>) -> Result<(), String> {
    let sizes: &[usize] = if quick {
        &[1_000, 10_000]
    } else {
        &[1_000, 10_000, 100_000]
    };
    let mut prev: Option<(usize, f64, f64, u64)> = None;
    for &n in sizes {
        let dir = tempfile_dir()?;
        std::fs::write(dir.join("p.yaml"), sweep_text(n)).map_err(|e| e.to_string())?;
        let (cold, _) = timed_run(&dir, exe, &[], false)?;
        // A rerun trusts files by the fingerprints the last run recorded,
        // and files younger than the racy window get none: wait it out, let
        // one rerun check every file in full and record them (timed on its
        // own), then time the no-op reruns a user sees.
        std::thread::sleep(std::time::Duration::from_secs_f64(
            crate::pipeline::last_index::RACY_S as f64 + 0.2,
        ));
        let (first, _) = timed_run(&dir, exe, &[], false)?;
        let reps = if n >= 100_000 { 3 } else { 5 };
        let noop: Vec<f64> = (0..reps)
            .map(|_| timed_run(&dir, exe, &[], false).map(|r| r.0))
            .collect::<Result<_, _>>()?;
        let dry: Vec<f64> = (0..reps)
            .map(|_| timed_run(&dir, exe, &["--dry-run"], false).map(|r| r.0))
            .collect::<Result<_, _>>()?;
        let (_, rss) = timed_run(&dir, exe, &[], true)?;
        let done = std::fs::read_to_string(dir.join("stdout.txt")).unwrap_or_default();
        let _ = std::fs::remove_dir_all(&dir);
        if !done.contains(&format!("0 ran, {n} cached")) {
            return Err(format!(
                "{n}-instance no-op rerun was not all cached: {}",
                done.lines().last().unwrap_or("")
            ));
        }
        let (t_noop, t_dry) = (median(&noop), median(&dry));
        let growth = |now: f64, before: Option<f64>| {
            before.map_or(String::new(), |b| {
                format!("{:.1}× the time of 10× fewer instances; ", now / b)
            })
        };
        let per_instance = match prev {
            Some((m, _, _, r)) if rss > r => format!(
                "; {:.1} KiB per instance (peak RSS difference to {m} instances)",
                (rss - r) as f64 / (n - m) as f64 / 1024.0
            ),
            _ => String::new(),
        };
        rows.push(Row {
            stage: "engine".into(),
            case: format!("{n}-instance sweep, no-op rerun"),
            resolution: format!("{n} instances"),
            time_s: t_noop,
            error: None,
            reference: "all cached, fingerprints recorded; wall time of `bpmcal run` as a process (stdout to a file), median of runs".into(),
            note: super::note(
                &format!(
                    "{:.1} µs per instance; {}peak RSS {:.0} MiB{per_instance}; cold run {cold:.1} s; first rerun (checks in full what the cold run left unfingerprinted, its files younger than 2 s) {first:.2} s",
                    t_noop / n as f64 * 1e6,
                    growth(t_noop, prev.map(|p| p.1)),
                    rss as f64 / (1 << 20) as f64
                ),
                f64::NAN,
            ),
        });
        rows.push(Row {
            stage: "engine".into(),
            case: format!("{n}-instance sweep, dry run"),
            resolution: format!("{n} instances"),
            time_s: t_dry,
            error: None,
            reference: "`bpmcal run --dry-run` on the cached store, median of runs".into(),
            note: super::note(
                format!(
                    "{:.1} µs per instance; {}",
                    t_dry / n as f64 * 1e6,
                    growth(t_dry, prev.map(|p| p.2))
                )
                .trim_end_matches("; "),
                f64::NAN,
            ),
        });
        prev = Some((n, t_noop, t_dry, rss));
    }
    Ok(())
}

/// The same DAG as a Snakefile (one rule per stage, the sweep as a wildcard).
pub fn snakefile_text(n_sweep: usize, chain: usize, reduce: bool) -> String {
    let mut s = format!("N = range({n_sweep})\n\nrule all:\n    input: ");
    let last = if chain > 0 {
        format!("\"c{}.csv\"", chain - 1)
    } else if reduce {
        "\"reduce.csv\"".into()
    } else {
        "expand(\"src_{i}.csv\", i=N)".into()
    };
    s.push_str(&last);
    s.push_str("\n\nrule src:\n    output: \"src_{i}.csv\"\n    shell: \"echo {wildcards.i} > {output}\"\n");
    let mut prev = "expand(\"src_{i}.csv\", i=N)".to_string();
    if reduce {
        s.push_str(&format!("\nrule reduce:\n    input: {prev}\n    output: \"reduce.csv\"\n    shell: \"cat {{input}} > {{output}}\"\n"));
        prev = "\"reduce.csv\"".into();
    }
    for c in 0..chain {
        s.push_str(&format!("\nrule c{c}:\n    input: {prev}\n    output: \"c{c}.csv\"\n    shell: \"echo {c} > {{output}}\"\n"));
        prev = format!("\"c{c}.csv\"");
    }
    s
}

/// Snakemake's no-op rerun of the same DAG, when `snakemake` is on PATH.
fn snakemake_peer(n: usize, chain: usize, reduce: bool, what: &str, ours: f64, quick: bool) -> Row {
    let case = format!("peer: Snakemake, {what}, no-op rerun");
    let ok = std::process::Command::new("snakemake")
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        return super::skipped(
            "engine",
            &case,
            "snakemake not installed (`python3 -m pip install snakemake` enables it)",
        );
    }
    let run = |dir: &Path| {
        let t = Instant::now();
        let o = std::process::Command::new("snakemake")
            .args(["-j", "1", "--quiet", "all"])
            .current_dir(dir)
            .output();
        (
            t.elapsed().as_secs_f64(),
            o.map(|o| o.status.success()).unwrap_or(false),
        )
    };
    let Ok(dir) = tempfile_dir() else {
        return super::skipped("engine", &case, "no temp dir");
    };
    let _ = std::fs::write(dir.join("Snakefile"), snakefile_text(n, chain, reduce));
    let (cold, ok) = run(&dir);
    if !ok {
        let _ = std::fs::remove_dir_all(&dir);
        return super::skipped(
            "engine",
            &case,
            "snakemake failed on the generated Snakefile",
        );
    }
    let reps = if quick { 3 } else { 5 };
    let t: Vec<f64> = (0..reps).map(|_| run(&dir).0).collect();
    let _ = std::fs::remove_dir_all(&dir);
    let theirs = median(&t);
    Row {
        stage: "engine".into(),
        case,
        resolution: format!("{} jobs", n + chain + usize::from(reduce)),
        time_s: theirs,
        error: None,
        reference: "all up to date; wall time of `snakemake -j 1 --quiet`, median of runs".into(),
        note: super::note(
            &format!("cold {cold:.2} s; bpmcal is {:.0}× faster", theirs / ours),
            f64::NAN,
        ),
    }
}

pub fn tempfile_dir() -> Result<std::path::PathBuf, String> {
    let d = std::env::temp_dir().join(format!(
        "bpmcal-bench-{}-{}",
        std::process::id(),
        super::unique()
    ));
    std::fs::create_dir_all(&d).map_err(|e| e.to_string())?;
    Ok(d)
}
