//! Engine overhead: the no-op rerun of fully cached pipelines.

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
