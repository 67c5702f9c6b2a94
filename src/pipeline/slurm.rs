//! The SLURM executor: each ready stage instance becomes one batch job that
//! runs `bpmcal exec-instance --store DIR KEY` on the shared store.
//!
//! The engine writes the instance's [`JobSpec`] to `store/jobs/KEY.json`,
//! submits an sbatch script with `sbatch --parsable`, and polls `squeue`
//! until the job reaches a final state (`sbatch --wait` polls too slowly).
//! All jobs of one `bpmcal run` share one `squeue` call per polling tick,
//! however many are in flight, and the tick slows down as jobs age. The
//! worker publishes with the same atomic rename as a local run, so a job
//! killed by the scheduler leaves nothing a later run accepts; the next run
//! resubmits it. Where it ran (job id, node) goes into the manifest only:
//! the artifacts are byte-identical to a local run.
//!
//! A job that ends without publishing is reported with its id, its final
//! state (CANCELLED, TIMEOUT, OUT_OF_MEMORY, FAILED, NODE_FAIL, ...; from
//! `squeue`, else `scontrol show job`, else `sacct -c`/accounting), what the
//! state means for the user, and the tail of its log.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value as Json;

use super::runner::JobSpec;
use super::stage::StageError;
use super::store::{write_atomic, Store};

/// sbatch resources and polling. Per-stage overrides come from a stage's
/// `executor:` mapping in the pipeline (`partition`, `time`, `cpus_per_task`,
/// `mem`, `extra`).
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// Time limit, sbatch syntax (`10` minutes, `1:00:00`).
    pub time: Option<String>,
    /// CPUs of the job; also the worker's thread count (default 1).
    pub cpus_per_task: Option<usize>,
    pub mem: Option<String>,
    /// Extra sbatch arguments, verbatim (e.g. `--account=abc`).
    pub extra: Vec<String>,
    /// The bpmcal binary the nodes run: `$BPMCAL_SLURM_EXE`, else this
    /// executable. It must exist at this path on every compute node.
    pub exe: PathBuf,
    /// First polling interval of squeue.
    pub poll: Duration,
    /// Longest polling interval (reached by jobs that have run for a while).
    pub max_poll: Duration,
    /// How long squeue may keep failing (controller down or overloaded)
    /// before the run gives up waiting for a job.
    pub unreachable_timeout: Duration,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        let exe = std::env::var_os("BPMCAL_SLURM_EXE")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| std::env::current_exe().ok())
            .unwrap_or_else(|| PathBuf::from("bpmcal"));
        SlurmOptions {
            partition: None,
            time: None,
            cpus_per_task: None,
            mem: None,
            extra: vec![],
            exe,
            poll: Duration::from_millis(250),
            max_poll: Duration::from_secs(5),
            unreachable_timeout: Duration::from_secs(300),
        }
    }
}

/// The keys a stage's `executor:` mapping may have.
pub const OVERRIDE_KEYS: &[&str] = &["partition", "time", "cpus_per_task", "mem", "extra"];

impl SlurmOptions {
    /// Apply a stage's `executor:` settings (see [`check_overrides`]).
    pub fn with_overrides(&self, v: &Json) -> SlurmOptions {
        let mut o = self.clone();
        let s = |k: &str| scalar(v.get(k)?);
        if let Some(p) = s("partition") {
            o.partition = Some(p);
        }
        if let Some(t) = s("time") {
            o.time = Some(t);
        }
        if let Some(c) = s("cpus_per_task").and_then(|c| c.parse::<usize>().ok()) {
            o.cpus_per_task = Some(c);
        }
        if let Some(m) = s("mem") {
            o.mem = Some(m);
        }
        match v.get("extra") {
            Some(Json::Array(a)) => o.extra.extend(a.iter().filter_map(scalar)),
            Some(x) => o.extra.extend(scalar(x)),
            None => {}
        }
        o
    }

    /// Threads the worker uses: the CPUs the job asks for.
    pub fn threads(&self) -> usize {
        self.cpus_per_task.unwrap_or(1).max(1)
    }
}

fn scalar(x: &Json) -> Option<String> {
    match x {
        Json::String(s) => Some(s.clone()),
        Json::Number(n) => Some(n.to_string()),
        _ => None,
    }
}

/// Check a stage's `executor:` mapping: unknown keys and malformed values
/// are errors (a mistyped `cpus: 4` would otherwise be ignored silently).
pub fn check_overrides(v: &Json) -> Result<(), String> {
    let Some(m) = v.as_object() else {
        return if v.is_null() {
            Ok(())
        } else {
            Err("`executor:` must be a mapping".into())
        };
    };
    for (k, x) in m {
        match k.as_str() {
            "partition" | "time" | "mem" if scalar(x).is_none() => {
                return Err(format!("executor `{k}`: expected a string or a number"))
            }
            "cpus_per_task"
                if !scalar(x).is_some_and(|c| c.parse::<usize>().is_ok_and(|n| n > 0)) =>
            {
                return Err(format!(
                    "executor `cpus_per_task`: expected a positive integer, got {x}"
                ))
            }
            "extra"
                if !(scalar(x).is_some()
                    || x.as_array()
                        .is_some_and(|a| a.iter().all(|e| scalar(e).is_some()))) =>
            {
                return Err("executor `extra`: expected a list of sbatch arguments".into())
            }
            k if !OVERRIDE_KEYS.contains(&k) => {
                return Err(format!(
                    "executor `{k}`: unknown setting (expected one of {})",
                    OVERRIDE_KEYS.join(", ")
                ))
            }
            _ => {}
        }
    }
    Ok(())
}

fn abs(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    })
}

/// Log file of a job.
pub fn log_path(store_root: &Path, key: &str) -> PathBuf {
    abs(store_root).join("jobs").join(format!("{key}.log"))
}

/// SLURM expands `%` in `--output` file names: keep a literal `%`.
fn slurm_filename(p: &Path) -> String {
    p.display().to_string().replace('%', "%%")
}

/// The batch script for one instance.
pub fn sbatch_script(store_root: &Path, key: &str, id: &str, o: &SlurmOptions) -> String {
    let root = abs(store_root);
    let name: String = id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!("# bpmcal instance `{id}`, key {key}\n"));
    s.push_str(&format!("#SBATCH --job-name=bpmcal-{name}\n"));
    s.push_str(&format!(
        "#SBATCH --output={}\n",
        slurm_filename(&log_path(store_root, key))
    ));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str("#SBATCH --requeue\n");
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
    s.push_str(&format!("export RAYON_NUM_THREADS={}\n", o.threads()));
    s.push_str(&format!(
        "exec {} exec-instance --store {} {key}\n",
        shell_quote(&o.exe.display().to_string()),
        shell_quote(&root.display().to_string())
    ));
    s
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Run a SLURM client command; a missing command says what is needed.
fn run(cmd: &str, args: &[&str]) -> Result<String, String> {
    let o = std::process::Command::new(cmd)
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                format!(
                    "`{cmd}` is not on PATH: the SLURM executor needs the SLURM client commands \
                     (sbatch, squeue, scontrol, sacct) on the machine that runs `bpmcal run` \
                     (a cluster login node; for a one-machine test cluster run \
                     `bash scripts/slurm/start.sh`)"
                )
            } else {
                format!("cannot run `{cmd}`: {e}")
            }
        })?;
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        let err = err.trim();
        return Err(format!(
            "`{cmd} {}` failed ({}): {}",
            args.join(" "),
            o.status,
            if err.is_empty() { "no message" } else { err }
        ));
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// An sbatch/squeue error that is worth retrying (controller busy or
/// restarting) rather than a rejected request.
fn transient(err: &str) -> bool {
    let e = err.to_ascii_lowercase();
    [
        "timed out",
        "temporarily unavailable",
        "temporarily unable",
        "unable to contact",
        "zero bytes were transmitted",
        "connection refused",
        "try again",
    ]
    .iter()
    .any(|p| e.contains(p))
}

/// Submit a script; returns the job id. Transient errors are retried.
fn submit(script: &Path) -> Result<String, String> {
    let path = script.display().to_string();
    let mut wait = Duration::from_secs(1);
    let mut tries = 0;
    loop {
        tries += 1;
        match run("sbatch", &["--parsable", &path]) {
            Ok(out) => {
                let id = out
                    .lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .unwrap_or("")
                    .trim()
                    .split(';')
                    .next()
                    .unwrap_or("")
                    .to_string();
                if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
                    return Err(format!(
                        "sbatch printed no job id (output: {:?})",
                        out.trim()
                    ));
                }
                return Ok(id);
            }
            Err(e) if tries < 6 && transient(&e) => {
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_secs(30));
            }
            Err(e) if e.contains(" is not on PATH") => return Err(e),
            Err(e) => return Err(format!("sbatch rejected the job: {e}")),
        }
    }
}

/// A job's state as squeue shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QueueEntry {
    pub state: String,
    pub reason: String,
}

/// Parse `squeue -h -o %i|%T|%r` output.
pub fn parse_squeue(out: &str) -> BTreeMap<String, QueueEntry> {
    out.lines()
        .filter_map(|l| {
            let mut f = l.trim().split('|');
            let id = f.next()?.trim();
            let state = f.next()?.trim();
            if id.is_empty() || state.is_empty() {
                return None;
            }
            Some((
                id.to_string(),
                QueueEntry {
                    state: state.to_string(),
                    reason: f.next().unwrap_or("").trim().to_string(),
                },
            ))
        })
        .collect()
}

/// Is this a state a job can still leave (pending, running, requeued...)?
pub fn is_active(state: &str) -> bool {
    matches!(
        state,
        "PENDING"
            | "CONFIGURING"
            | "RUNNING"
            | "COMPLETING"
            | "SUSPENDED"
            | "STOPPED"
            | "REQUEUED"
            | "REQUEUE_FED"
            | "REQUEUE_HOLD"
            | "RESIZING"
            | "RESV_DEL_HOLD"
            | "SIGNALING"
            | "STAGE_OUT"
            | "POWER_UP_NODE"
            | ""
    )
}

/// What a final state means, for the error message.
pub fn explain(state: &str, exit_code: &str, o: &SlurmOptions) -> String {
    let code = exit_code.split(':').next().unwrap_or("");
    let signal = exit_code.split(':').nth(1).unwrap_or("0");
    let or_default = |v: &Option<String>, flag: &str| {
        v.as_deref()
            .map_or("the partition's default".to_string(), |x| {
                format!("--{flag}={x}")
            })
    };
    match state {
        "TIMEOUT" => format!(
            "exceeded its time limit ({}); raise `--time` or the stage's `executor: {{time: ...}}`",
            or_default(&o.time, "time")
        ),
        "OUT_OF_MEMORY" => format!(
            "ran out of memory ({}); raise the stage's `executor: {{mem: ...}}`",
            or_default(&o.mem, "mem")
        ),
        "CANCELLED" => "cancelled (scancel, an administrator, or a dependency)".into(),
        "PREEMPTED" => "preempted by a higher-priority job".into(),
        "NODE_FAIL" => "its node failed".into(),
        "BOOT_FAIL" => "its node failed to boot".into(),
        "DEADLINE" => "missed its deadline".into(),
        "FAILED" if code == "2" => "bad input (exit code 2)".into(),
        "FAILED" if code == "126" || code == "127" => format!(
            "exit code {code}: the node cannot run {} (the bpmcal binary must exist at that \
             path on every compute node; set BPMCAL_SLURM_EXE to where it is)",
            o.exe.display()
        ),
        "FAILED" if !code.is_empty() && signal != "0" => {
            format!("exit code {code}, signal {signal}")
        }
        "FAILED" if !code.is_empty() => format!("exit code {code}"),
        "COMPLETED" => "completed but published no manifest: is the store on a file system \
                        shared with the compute nodes, at the same path?"
            .into(),
        "UNKNOWN" => "left the queue with no final state in squeue, scontrol or sacct".into(),
        _ => "the stage did not finish".into(),
    }
}

/// Final state and exit code from `scontrol show job` (while the
/// controller remembers the job) or `sacct` (jobcomp/filetxt with `-c`,
/// else an accounting database).
fn final_state(job: &str) -> Option<(String, String)> {
    if let Ok(out) = run("scontrol", &["-o", "show", "job", job]) {
        let get = |k: &str| {
            out.split_whitespace()
                .find_map(|w| w.strip_prefix(k))
                .map(str::to_string)
        };
        if let Some(st) = get("JobState=") {
            return Some((st, get("ExitCode=").unwrap_or_default()));
        }
    }
    for args in [
        &["-c", "-j", job, "-P", "-n", "-o", "JobID,State,ExitCode"][..],
        &["-j", job, "-X", "-P", "-n", "-o", "JobID,State,ExitCode"][..],
    ] {
        if let Ok(out) = run("sacct", args) {
            // The last record wins (a requeued job has several).
            let hit = out.lines().rev().find_map(|l| {
                let f: Vec<&str> = l.split('|').collect();
                (f.len() >= 3 && f[0] == job).then(|| {
                    (
                        f[1].split_whitespace().next().unwrap_or("").to_string(),
                        f[2].to_string(),
                    )
                })
            });
            if hit.is_some() {
                return hit;
            }
        }
    }
    None
}

/// Jobs this process waits for, and the outcome of the last squeue call:
/// one call per tick answers every waiting thread.
struct Poller {
    watched: BTreeMap<String, Instant>,
    /// When the last squeue call started, and what it returned.
    last: Option<(Instant, QueueSnapshot)>,
}

type QueueSnapshot = Result<BTreeMap<String, QueueEntry>, String>;

static POLLER: Mutex<Poller> = Mutex::new(Poller {
    watched: BTreeMap::new(),
    last: None,
});

fn poller() -> std::sync::MutexGuard<'static, Poller> {
    POLLER.lock().unwrap_or_else(|e| e.into_inner())
}

/// The job's squeue entry (None: no longer listed), from a squeue call
/// started after the job was watched and at most `max_age` ago.
fn queue_entry(id: &str, max_age: Duration) -> Result<Option<QueueEntry>, String> {
    let mut p = poller();
    let since = *p.watched.entry(id.to_string()).or_insert_with(Instant::now);
    let fresh = matches!(&p.last, Some((t, _)) if *t >= since && t.elapsed() <= max_age);
    if !fresh {
        let ids: Vec<&str> = p.watched.keys().map(String::as_str).collect();
        let list = ids.join(",");
        let started = Instant::now();
        let r = match run(
            "squeue",
            &["-h", "-t", "all", "-j", &list, "-o", "%i|%T|%r"],
        ) {
            Ok(out) => Ok(parse_squeue(&out)),
            // One id that the controller forgot (MinJobAge) is an error, not an empty list.
            Err(e) if e.contains("Invalid job id") => Ok(BTreeMap::new()),
            Err(e) => Err(e),
        };
        p.last = Some((started, r));
    }
    match &p.last.as_ref().expect("just polled").1 {
        Ok(m) => Ok(m.get(id).cloned()),
        Err(e) => Err(e.clone()),
    }
}

/// Is job `id` still pending or running the script at `script`?
fn still_queued(id: &str, script: &Path) -> bool {
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return false;
    }
    run("squeue", &["-h", "-j", id, "-o", "%T|%o"]).is_ok_and(|out| {
        out.lines().any(|l| {
            l.split_once('|').is_some_and(|(st, cmd)| {
                is_active(st) && !st.is_empty() && Path::new(cmd.trim()) == script
            })
        })
    })
}

fn unwatch(id: &str) {
    poller().watched.remove(id);
}

/// Polling interval for a job that has waited `age`: quick for short jobs,
/// up to `max_poll` for long ones.
fn interval(age: Duration, o: &SlurmOptions) -> Duration {
    (age / 10).clamp(o.poll, o.max_poll.max(o.poll))
}

fn log_tail(path: &Path, n: usize) -> String {
    match std::fs::read(path) {
        Ok(b) => {
            let text = String::from_utf8_lossy(&b);
            let lines: Vec<&str> = text.lines().collect();
            lines[lines.len().saturating_sub(n)..].join("\n")
        }
        Err(_) => "(no log: the job did not start, or the store is not shared with the \
                   compute nodes)"
            .into(),
    }
}

/// Scancel a job when the waiting thread unwinds (panic) before it ended.
struct CancelOnDrop<'a>(&'a str, bool);

impl Drop for CancelOnDrop<'_> {
    fn drop(&mut self) {
        unwatch(self.0);
        if self.1 {
            let _ = run("scancel", &[self.0]);
        }
    }
}

/// Submit one instance and wait for its job to end. Ok(()) when the job
/// published its manifest; else an error naming the job id, its state,
/// what that means, and the log's tail.
pub fn run_job(store: &Store, job: &JobSpec, o: &SlurmOptions) -> Result<(), StageError> {
    let jobs = store.root.join("jobs");
    std::fs::create_dir_all(&jobs)
        .map_err(|e| StageError::failed(format!("{}: {e}", jobs.display())))?;
    let script_path = abs(&jobs).join(format!("{}.sbatch", job.key));
    let id_path = jobs.join(format!("{}.jobid", job.key));
    let log = log_path(&store.root, &job.key);
    // A job an interrupted run submitted for this key may still be queued
    // or running: wait for it rather than run the instance twice.
    let adopted = std::fs::read_to_string(&id_path)
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|id| still_queued(id, &script_path));
    let id = match adopted {
        Some(id) => id,
        None => {
            // The worker uses the CPUs the job asked for, not the local share.
            let spec = JobSpec {
                threads: o.threads(),
                ..job.clone()
            };
            let spec_path = jobs.join(format!("{}.json", job.key));
            write_atomic(
                &spec_path,
                &serde_json::to_vec_pretty(&spec).expect("job spec serialises"),
            )
            .map_err(|e| StageError::failed(e.to_string()))?;
            let script = sbatch_script(&store.root, &job.key, &job.id, o);
            write_atomic(&script_path, script.as_bytes())
                .map_err(|e| StageError::failed(e.to_string()))?;
            let _ = std::fs::remove_file(&log);
            let id = submit(&script_path)
                .map_err(|e| StageError::failed(format!("instance `{}`: {e}", job.id)))?;
            let _ = write_atomic(&id_path, format!("{id}\n").as_bytes());
            id
        }
    };
    let mut guard = CancelOnDrop(&id, true);
    let t0 = Instant::now();
    let mut failing_since: Option<Instant> = None;
    let seen = loop {
        // A squeue answer up to half an interval old will do: with many
        // long jobs in flight, one call serves them all.
        let wait = interval(t0.elapsed(), o);
        std::thread::sleep(wait);
        match queue_entry(&id, wait / 2) {
            Ok(Some(e)) if is_active(&e.state) => failing_since = None,
            Ok(Some(e)) => break Some(e),
            Ok(None) => break None,
            Err(e) => {
                let since = *failing_since.get_or_insert_with(Instant::now);
                if since.elapsed() > o.unreachable_timeout {
                    guard.1 = false;
                    return Err(StageError::failed(format!(
                        "instance `{}`: lost track of SLURM job {id} (squeue failing for {} s; \
                         the job may still run and publish): {e}",
                        job.id,
                        since.elapsed().as_secs()
                    )));
                }
            }
        }
    };
    guard.1 = false;
    drop(guard);
    let published = || store.read_manifest(&job.key).ok().flatten().is_some();
    if published() {
        return Ok(());
    }
    let (mut state, mut code) = match &seen {
        Some(e) => (e.state.clone(), String::new()),
        None => (String::new(), String::new()),
    };
    // The exit code (and the state of a job squeue no longer lists) from
    // scontrol/sacct; jobcomp may be written a moment after the job ends.
    for _ in 0..20 {
        if let Some((s, c)) = final_state(&id) {
            if !is_active(&s) {
                if state.is_empty() {
                    state = s;
                }
                code = c;
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    if state.is_empty() {
        state = "UNKNOWN".into();
    }
    if state == "COMPLETED" {
        // A shared file system may show the manifest a little later.
        for _ in 0..40 {
            std::thread::sleep(Duration::from_millis(250));
            if published() {
                return Ok(());
            }
        }
    }
    let mut what = explain(&state, &code, o);
    if state != "FAILED" && !code.is_empty() && code != "0:0" {
        what.push_str(&format!(" (exit code {code})"));
    }
    Err(StageError::failed(format!(
        "SLURM job {id} for instance `{}` ended {state}: {what}; log {}:\n{}",
        job.id,
        log.display(),
        log_tail(&log, 15)
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn script_carries_resources_and_the_worker_command() {
        let o = SlurmOptions {
            partition: Some("debug".into()),
            time: Some("5".into()),
            cpus_per_task: Some(2),
            mem: Some("1G".into()),
            extra: vec!["--account=abc".into()],
            exe: PathBuf::from("/opt/bpm cal/bpmcal"),
            ..Default::default()
        };
        let s = sbatch_script(Path::new("/data/store%x"), "k1", "pack[0]", &o);
        for want in [
            "#SBATCH --job-name=bpmcal-pack_0_\n",
            "#SBATCH --output=/data/store%%x/jobs/k1.log\n",
            "#SBATCH --partition=debug\n",
            "#SBATCH --time=5\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --mem=1G\n",
            "#SBATCH --account=abc\n",
            "export RAYON_NUM_THREADS=2\n",
            "exec '/opt/bpm cal/bpmcal' exec-instance --store '/data/store%x' k1\n",
        ] {
            assert!(s.contains(want), "{want:?} not in\n{s}");
        }
    }

    #[test]
    fn overrides_accept_strings_numbers_and_lists() {
        let base = SlurmOptions::default();
        let o = base.with_overrides(&json!({"time": 10, "cpus_per_task": "4", "mem": "2G",
            "partition": "big", "extra": ["--qos=low"]}));
        assert_eq!(o.time.as_deref(), Some("10"));
        assert_eq!(o.cpus_per_task, Some(4));
        assert_eq!(o.mem.as_deref(), Some("2G"));
        assert_eq!(o.partition.as_deref(), Some("big"));
        assert_eq!(o.extra, vec!["--qos=low".to_string()]);
        assert_eq!(base.with_overrides(&json!({})), base);
        assert!(check_overrides(&json!({"time": "1:00:00", "extra": "--qos=x"})).is_ok());
        assert!(check_overrides(&json!({"cpus": 4}))
            .unwrap_err()
            .contains("unknown setting"));
        assert!(check_overrides(&json!({"cpus_per_task": 0})).is_err());
        assert!(check_overrides(&json!({"extra": [{"a": 1}]})).is_err());
    }

    #[test]
    fn squeue_states_and_explanations() {
        let m = parse_squeue("12|RUNNING|None\n13|TIMEOUT|TimeLimit\n\n");
        assert_eq!(m["12"].state, "RUNNING");
        assert_eq!(m["13"].reason, "TimeLimit");
        assert!(is_active("PENDING") && is_active("COMPLETING") && is_active("REQUEUED"));
        for s in [
            "COMPLETED",
            "FAILED",
            "CANCELLED",
            "TIMEOUT",
            "OUT_OF_MEMORY",
            "NODE_FAIL",
        ] {
            assert!(!is_active(s), "{s}");
        }
        let o = SlurmOptions {
            time: Some("1".into()),
            ..Default::default()
        };
        assert!(explain("TIMEOUT", "0:0", &o).contains("--time=1"));
        assert!(explain("OUT_OF_MEMORY", "0:125", &o).contains("mem"));
        assert!(explain("FAILED", "3:0", &o).contains("exit code 3"));
        assert!(explain("FAILED", "127:0", &o).contains("BPMCAL_SLURM_EXE"));
        assert!(explain("CANCELLED", "0:15", &o).contains("cancelled"));
        assert!(transient(
            "sbatch: error: Batch job submission failed: Socket timed out on send/recv operation"
        ));
        assert!(!transient("sbatch: error: Batch job submission failed: Requested node configuration is not available"));
    }

    #[test]
    fn polling_slows_down_with_age() {
        let o = SlurmOptions::default();
        assert_eq!(interval(Duration::ZERO, &o), o.poll);
        assert_eq!(
            interval(Duration::from_secs(20), &o),
            Duration::from_secs(2)
        );
        assert_eq!(interval(Duration::from_secs(3600), &o), o.max_poll);
    }
}

/// The SLURM executor: each instance one batch job running `bpmcal
/// exec-instance` on the shared store, with these options and the stage's
/// own `executor:` overrides.
#[derive(Debug, Clone, Default)]
pub struct Slurm(pub SlurmOptions);

impl super::executor::Executor for Slurm {
    /// Jobs queue on the cluster, not on this machine's cores.
    fn default_jobs(&self) -> usize {
        64
    }

    fn script(
        &self,
        runner: &super::runner::Runner<'_>,
        job: &super::execute::Job<'_>,
        settings: &serde_json::Value,
    ) -> Option<String> {
        let o = self.0.with_overrides(settings);
        Some(sbatch_script(&runner.store.root, &job.key, job.id, &o))
    }

    fn run(
        &self,
        runner: &super::runner::Runner<'_>,
        job: super::execute::Job<'_>,
        settings: &serde_json::Value,
    ) -> Result<super::store::Manifest, StageError> {
        let spec = runner.job_spec(&job);
        run_job(runner.store, &spec, &self.0.with_overrides(settings))?;
        runner
            .store
            .read_manifest(&job.key)
            .map_err(|e| StageError::failed(e.to_string()))?
            .ok_or_else(|| {
                StageError::failed(format!(
                    "SLURM job for `{}` finished without publishing its manifest",
                    job.id
                ))
            })
    }
}
