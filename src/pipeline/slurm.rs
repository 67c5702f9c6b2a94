//! The SLURM executor: each ready stage instance becomes one batch job that
//! runs `bpmcal exec-instance --store DIR KEY` on the shared store.
//!
//! The engine writes the instance's [`JobSpec`] to `store/jobs/KEY.json`,
//! submits an sbatch script with `sbatch --parsable`, and polls
//! `squeue`/`sacct` until the job leaves the queue (`sbatch --wait` polls
//! too slowly). The worker publishes with the same atomic rename as a local
//! run, so a job killed by the scheduler leaves nothing a later run accepts;
//! the next run resubmits it. Where it ran (job id, node) goes into the
//! manifest only: the artifacts are byte-identical to a local run.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::Value as Json;

use super::engine::JobSpec;
use super::stage::StageError;
use super::store::{write_atomic, Store};

/// sbatch resources and polling. Per-stage overrides come from a stage's
/// `executor:` mapping in the pipeline (`partition`, `time`, `cpus_per_task`,
/// `mem`, `extra`).
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// Time limit, sbatch syntax (`10`, `1:00:00`).
    pub time: Option<String>,
    pub cpus_per_task: Option<usize>,
    pub mem: Option<String>,
    /// Extra sbatch arguments, verbatim.
    pub extra: Vec<String>,
    /// The bpmcal binary the nodes run (default: this executable).
    pub exe: PathBuf,
    /// Polling interval of squeue/sacct.
    pub poll: Duration,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        SlurmOptions {
            partition: None,
            time: None,
            cpus_per_task: None,
            mem: None,
            extra: vec![],
            exe: std::env::current_exe().unwrap_or_else(|_| PathBuf::from("bpmcal")),
            poll: Duration::from_millis(250),
        }
    }
}

impl SlurmOptions {
    /// Apply a stage's `executor:` settings.
    pub fn with_overrides(&self, v: &Json) -> SlurmOptions {
        let mut o = self.clone();
        let s = |k: &str| v.get(k).and_then(|x| match x {
            Json::String(s) => Some(s.clone()),
            Json::Number(n) => Some(n.to_string()),
            _ => None,
        });
        if let Some(p) = s("partition") {
            o.partition = Some(p);
        }
        if let Some(t) = s("time") {
            o.time = Some(t);
        }
        if let Some(c) = v.get("cpus_per_task").and_then(Json::as_u64) {
            o.cpus_per_task = Some(c as usize);
        }
        if let Some(m) = s("mem") {
            o.mem = Some(m);
        }
        if let Some(Json::Array(a)) = v.get("extra") {
            o.extra.extend(a.iter().filter_map(|x| x.as_str().map(str::to_string)));
        }
        o
    }
}

fn abs(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or_else(|_| p.to_path_buf()))
}

/// Log file of a job.
pub fn log_path(store_root: &Path, key: &str) -> PathBuf {
    abs(store_root).join("jobs").join(format!("{key}.log"))
}

/// The batch script for one instance.
pub fn sbatch_script(store_root: &Path, key: &str, id: &str, o: &SlurmOptions) -> String {
    let root = abs(store_root);
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!("#SBATCH --job-name=bpmcal-{}\n", id.replace(['[', ']', ' '], "_")));
    s.push_str(&format!("#SBATCH --output={}\n", log_path(store_root, key).display()));
    s.push_str("#SBATCH --ntasks=1\n");
    if let Some(p) = &o.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &o.time {
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    if let Some(c) = o.cpus_per_task {
        s.push_str(&format!("#SBATCH --cpus-per-task={c}\n"));
    }
    if let Some(m) = &o.mem {
        s.push_str(&format!("#SBATCH --mem={m}\n"));
    }
    for e in &o.extra {
        s.push_str(&format!("#SBATCH {e}\n"));
    }
    let threads = o.cpus_per_task.map(|c| format!("export RAYON_NUM_THREADS={c}\n")).unwrap_or_default();
    s.push_str(&format!(
        "{threads}exec {} exec-instance --store {} {key}\n",
        shell_quote(&o.exe.display().to_string()),
        shell_quote(&root.display().to_string())
    ));
    s
}

fn shell_quote(s: &str) -> String {
    if s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-+=:".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

fn run(cmd: &str, args: &[&str]) -> Result<String, String> {
    let o = std::process::Command::new(cmd).args(args).output().map_err(|e| format!("cannot run `{cmd}`: {e} (is SLURM installed and on PATH?)"))?;
    if !o.status.success() {
        return Err(format!("`{cmd} {}` failed: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim()));
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// The job's final state from `sacct` (jobcomp/filetxt or accounting), or
/// from `scontrol show job` while it is remembered.
fn final_state(job: &str) -> Option<(String, String)> {
    if let Ok(out) = run("sacct", &["-c", "-j", job, "-P", "-n", "-o", "JobID,State,ExitCode"]) {
        for l in out.lines() {
            let f: Vec<&str> = l.split('|').collect();
            if f.len() >= 3 && f[0] == job {
                return Some((f[1].split_whitespace().next().unwrap_or("").to_string(), f[2].to_string()));
            }
        }
    }
    if let Ok(out) = run("scontrol", &["show", "job", job]) {
        let get = |k: &str| out.split_whitespace().find_map(|w| w.strip_prefix(k)).map(str::to_string);
        if let Some(st) = get("JobState=") {
            return Some((st, get("ExitCode=").unwrap_or_default()));
        }
    }
    None
}

fn in_queue(job: &str) -> Result<bool, String> {
    let out = run("squeue", &["-h", "-j", job, "-o", "%i %T"])?;
    Ok(out.lines().any(|l| l.split_whitespace().next() == Some(job)))
}

fn log_tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Submit one instance and wait for its job to end. Ok(()) when the job
/// completed and published its manifest.
pub fn run_job(store: &Store, job: &JobSpec, o: &SlurmOptions) -> Result<(), StageError> {
    let jobs = store.root.join("jobs");
    std::fs::create_dir_all(&jobs).map_err(|e| StageError::failed(format!("{}: {e}", jobs.display())))?;
    let spec_path = jobs.join(format!("{}.json", job.key));
    write_atomic(&spec_path, &serde_json::to_vec_pretty(job).expect("job spec serialises")).map_err(|e| StageError::failed(e.to_string()))?;
    let script = sbatch_script(&store.root, &job.key, &job.id, o);
    let script_path = jobs.join(format!("{}.sbatch", job.key));
    write_atomic(&script_path, script.as_bytes()).map_err(|e| StageError::failed(e.to_string()))?;
    let log = log_path(&store.root, &job.key);
    let _ = std::fs::remove_file(&log);
    let out = run("sbatch", &["--parsable", &script_path.display().to_string()]).map_err(StageError::failed)?;
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() {
        return Err(StageError::failed(format!("sbatch printed no job id for `{}`", job.id)));
    }
    let t0 = Instant::now();
    loop {
        std::thread::sleep(o.poll);
        match in_queue(&id) {
            Ok(true) => continue,
            Ok(false) => break,
            Err(e) if t0.elapsed() > Duration::from_secs(5) => return Err(StageError::failed(e)),
            Err(_) => continue,
        }
    }
    // The job left the queue: did it publish?
    if store.read_manifest(&job.key).ok().flatten().is_some() {
        return Ok(());
    }
    // Give sacct a moment to record the final state.
    let mut state = None;
    for _ in 0..20 {
        state = final_state(&id);
        if state.as_ref().is_some_and(|(s, _)| !matches!(s.as_str(), "PENDING" | "RUNNING" | "COMPLETING" | "")) {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let (st, code) = state.unwrap_or_else(|| ("UNKNOWN".into(), String::new()));
    Err(StageError::failed(format!(
        "SLURM job {id} for instance `{}` ended {st} (exit code {code}); log {}:\n{}",
        job.id,
        log.display(),
        log_tail(&log, 15)
    )))
}
