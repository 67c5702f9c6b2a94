//! Execution of a plan: each instance is keyed from its parameters and its
//! inputs' content hashes, taken from the store when an intact result is
//! there, else run (in parallel up to `jobs`, locally or as SLURM jobs) and
//! published atomically.
//!
//! One run is a `RunState`: the dependency-counting [`JobQueue`] that
//! says which instance may start next, one `Slot` per instance holding
//! what its readers need, and the reports. A worker takes a ready
//! instance, turns it into an [`Outcome`] one step at a time
//! (`Runner::process`) and settles it; a drop guard settles it even if
//! something panics, so no worker waits for ever.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde_json::Value as Json;

use super::catalogue::Catalogue;
use super::execute::Job;
pub use super::executor::{Executor, Local};
use super::key::instance_key;
use super::last_index::LastIndex;
use super::outcome::{DirtyReason, Failure, Outcome, SkipReason, Unusable};
use super::params::Params;
use super::progress::{heartbeat_interval, ProgressMode, ProgressUi};
use super::queue::{JobQueue, SharedQueue};
use super::record::Record;
use super::spec::Plan;
use super::stage::{InputRef, StageError};
use super::store::{Manifest, Store, StoreError};

pub use super::execute::{panic_message, JobSpec, INJECT_PANIC_ENV};
pub use super::outcome::{InstanceReport, OutputPaths, RunReport, Status};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{0}")]
    BadInput(String),
}

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub jobs: usize,
    pub targets: Vec<String>,
    pub dry_run: bool,
    pub show_progress: bool,
    /// Wait for the store lock instead of refusing.
    pub wait_lock: bool,
    /// Where stage instances run.
    pub executor: Arc<dyn Executor>,
    /// Stages (or instance ids) to rerun even when cached.
    pub force: Vec<String>,
    /// After a failure, go on starting instances that do not depend on it
    /// (true), or start nothing new (false).
    pub keep_going: bool,
    /// Report every cached instance's summary (true), or (false) report a
    /// cached instance whose files are unchanged by key and outputs alone,
    /// never reading its manifest: what makes a no-op rerun cheap.
    pub summaries: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            jobs: default_jobs(),
            targets: vec![],
            dry_run: false,
            show_progress: false,
            wait_lock: true,
            executor: Arc::new(Local),
            force: vec![],
            keep_going: true,
            summaries: true,
        }
    }
}

/// Threads for stage work: `RAYON_NUM_THREADS` if set, else the core count.
pub fn default_threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n: &usize| n > 0)
        .unwrap_or_else(default_jobs)
}

pub fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// What a settled instance leaves for the instances that read it.
enum Slot {
    Pending,
    /// Its record, kept only while `readers` instances have yet to read it.
    Done {
        record: Option<Record>,
        readers: u32,
    },
    /// Not computed and not failed (dry run, not needed, not started):
    /// downstream keys are unknown.
    Unknown,
    Failed,
}

/// Everything the workers of one run share.
struct RunState<'r> {
    plan: &'r Plan,
    opts: &'r RunOptions,
    needed: Vec<bool>,
    forced: Vec<bool>,
    queue: SharedQueue,
    /// How many instances read each instance.
    readers: Vec<u32>,
    slots: Vec<Mutex<Slot>>,
    /// Each instance's report, by plan index: one vector under one lock
    /// (a settle holds it to move one report in), so that the run's
    /// reports are this vector itself, collected in place, not a copy.
    reports: Mutex<Vec<Option<InstanceReport>>>,
    /// The first instance that failed (`--keep-going=false` starts nothing
    /// after it).
    first_failure: Mutex<Option<String>>,
    /// The pipeline's `last/` index: each id's last key, and the
    /// fingerprints of what was checked.
    last: LastIndex,
}

impl<'r> RunState<'r> {
    fn new(
        plan: &'r Plan,
        opts: &'r RunOptions,
        sets: (Vec<bool>, Vec<bool>),
        last: LastIndex,
    ) -> Self {
        let (needed, forced) = sets;
        let n = plan.instances.len();
        let queue = JobQueue::for_plan(plan);
        let readers = (0..n).map(|i| queue.dependent_count(i) as u32).collect();
        RunState {
            plan,
            opts,
            needed,
            forced,
            queue: SharedQueue::new(queue),
            readers,
            slots: (0..n).map(|_| Mutex::new(Slot::Pending)).collect(),
            reports: Mutex::new((0..n).map(|_| None).collect()),
            first_failure: Mutex::new(None),
            last,
        }
    }

    /// The instance whose failure stops new work, if any.
    fn stopped(&self) -> Option<String> {
        if self.opts.keep_going {
            return None;
        }
        relock(&self.first_failure).clone()
    }

    /// The reports in plan order. The rest of the state (the `last/`
    /// index, the queue, the slots: millions of small allocations in a
    /// 10⁵-instance run) is freed on a thread of its own, off the run's
    /// critical path; a process that exits right after never waits for it.
    fn into_reports(self) -> Vec<InstanceReport> {
        let RunState {
            reports,
            queue,
            readers,
            slots,
            last,
            needed,
            forced,
            ..
        } = self;
        drop_in_background((queue, readers, slots, last, needed, forced));
        let reports = reports
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        // in place: `Option<InstanceReport>` is as large as the report
        const _: () = assert!(
            std::mem::size_of::<Option<InstanceReport>>() == std::mem::size_of::<InstanceReport>()
        );
        reports
            .into_iter()
            .map(|r| r.expect("every instance reported"))
            .collect()
    }
}

/// Drop `value` on a detached thread (inline when no thread can be started:
/// the refused closure, and `value` with it, is dropped here).
fn drop_in_background<T: Send + 'static>(value: T) {
    let _ = std::thread::Builder::new()
        .name("bpmcal-drop".into())
        .spawn(move || drop(value));
}

/// The settled upstream records of an instance, per input name in the
/// plan's order: (upstream index, selected output, record).
type Sources = BTreeMap<String, Vec<(usize, Option<String>, Record)>>;

pub struct Runner<'a> {
    pub catalogue: &'a Catalogue,
    pub store: &'a Store,
    pub pipeline: String,
    /// Relative `path` parameters are resolved against this directory (the
    /// pipeline file's); the key holds the path as written plus the file's
    /// content hash, so it does not depend on where the checkout lives.
    pub base_dir: std::path::PathBuf,
    pub(super) ui: ProgressUi,
    threads_total: usize,
    /// Move untrusted manifests aside (only while holding the store lock).
    repair: std::sync::atomic::AtomicBool,
}

impl<'a> Runner<'a> {
    pub fn new(
        catalogue: &'a Catalogue,
        store: &'a Store,
        pipeline: &str,
        show_progress: bool,
    ) -> Self {
        Runner {
            catalogue,
            store,
            pipeline: pipeline.to_string(),
            base_dir: std::path::PathBuf::from("."),
            ui: ProgressUi::new(show_progress),
            threads_total: default_threads(),
            repair: std::sync::atomic::AtomicBool::new(true),
        }
    }

    /// Threads for stage work in total (shared by the instances running at
    /// once); recorded in each manifest's `ran_on`, never part of a key.
    pub fn set_threads(&mut self, threads: usize) {
        self.threads_total = threads.max(1);
    }

    /// How progress is shown (bars, lines, nothing): see `progress.rs`.
    pub fn set_progress(&mut self, mode: ProgressMode) {
        self.ui = ProgressUi::with_mode(mode);
    }

    /// Execute a plan.
    pub fn run(&self, plan: &Plan, opts: &RunOptions) -> Result<RunReport, RunError> {
        let t0 = Instant::now();
        let (_lock, last) = self.validate_and_load(plan, opts)?;
        let needed = needed_set(plan, &opts.targets).map_err(RunError::BadInput)?;
        let forced = named_set(plan, &opts.force, "--force").map_err(RunError::BadInput)?;
        self.repair.store(!opts.dry_run, Ordering::Relaxed);
        let run = RunState::new(plan, opts, (needed, forced), last);
        self.ui.overall(plan.instances.len() as u64);
        self.drive(&run);
        self.ui.clear();
        if !opts.dry_run {
            if let Err(e) = run.last.flush(self.store) {
                eprintln!("bpmcal: warning: the run's last/ index was not written: {e}");
            }
        }
        let stages = run.into_reports();
        Ok(RunReport {
            pipeline: plan.name.clone(),
            stages,
            wall_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// The plan validated, the store locked (not in a dry run) and the
    /// pipeline's last index read. When the lock is free at once, the index
    /// (10⁵ lines to check and split) is read beside the validation; when it
    /// is not, the plan is validated first, so a bad plan is reported
    /// without waiting for another run. The index is read only under the
    /// lock (or in a dry run, which never writes it back).
    fn validate_and_load(
        &self,
        plan: &Plan,
        opts: &RunOptions,
    ) -> Result<(Option<std::fs::File>, LastIndex), RunError> {
        let at_once = if opts.dry_run {
            Some(None)
        } else {
            self.store.lock(false).ok().map(Some)
        };
        let load = || LastIndex::load(self.store, &self.pipeline);
        match at_once {
            Some(lock) => {
                let (valid, last) = rayon::join(|| self.validate(plan), load);
                valid?;
                Ok((lock, last))
            }
            None => {
                self.validate(plan)?;
                let lock = self.lock(opts.wait_lock)?;
                Ok((Some(lock), load()))
            }
        }
    }

    /// Every instance's parameters through its stage's own checks, then the
    /// checks against its planned upstream instances; the first failing
    /// instance in plan order is named. Instances are checked in parallel
    /// (each check is pure).
    fn validate(&self, plan: &Plan) -> Result<(), RunError> {
        use rayon::prelude::*;
        let bad = |inst: &super::spec::Instance, e: StageError| {
            RunError::BadInput(format!(
                "{}: stage `{}`: {e}",
                plan.file, plan.stages[inst.stage].name
            ))
        };
        let first_error = |check: &(dyn Fn(usize) -> Result<(), RunError> + Sync)| match (0..plan
            .instances
            .len())
            .into_par_iter()
            .map(check)
            .find_first(Result::is_err)
        {
            Some(Err(e)) => Err(e),
            _ => Ok(()),
        };
        let decl = |k: usize| {
            let inst = &plan.instances[k];
            let decl = self
                .catalogue
                .get(&inst.uses)
                .expect("spec checked stage types");
            (inst, decl)
        };
        first_error(&|k| {
            let (inst, decl) = decl(k);
            let imp = self.catalogue.implementation(decl).ok_or_else(|| {
                RunError::BadInput(format!("stage type `{}` has no implementation", inst.uses))
            })?;
            imp.validate(&inst.params).map_err(|e| bad(inst, e))
        })?;
        first_error(&|k| {
            let (inst, decl) = decl(k);
            match self.catalogue.implementation(decl) {
                Some(imp) => imp.validate_plan(plan, k).map_err(|e| bad(inst, e)),
                None => Ok(()),
            }
        })
    }

    /// Run the workers (and, in line mode, the heartbeat) until every
    /// instance is settled.
    fn drive(&self, run: &RunState) {
        // never more workers than instances that may run
        let needed = run.needed.iter().filter(|&&n| n).count();
        let jobs = run.opts.jobs.clamp(1, needed.max(1));
        let (stop, stopped) = std::sync::mpsc::channel::<()>();
        std::thread::scope(|s| {
            let workers: Vec<_> = (0..jobs).map(|_| s.spawn(|| self.work(run))).collect();
            if self.ui.mode() == ProgressMode::Lines {
                let every = heartbeat_interval();
                s.spawn(move || {
                    while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) =
                        stopped.recv_timeout(every)
                    {
                        self.ui.heartbeat();
                    }
                });
            }
            let panics: Vec<_> = workers.into_iter().filter_map(|w| w.join().err()).collect();
            drop(stop);
            if let Some(p) = panics.into_iter().next() {
                std::panic::resume_unwind(p);
            }
        });
    }

    /// One worker: take ready instances until every instance is settled.
    fn work(&self, run: &RunState) {
        while let Some((i, running)) = run.queue.next() {
            let id = &run.plan.instances[i].id;
            let panicked = |message: Option<String>| Outcome::Failed {
                key: None,
                failure: Failure::Panicked {
                    instance: id.clone(),
                    message,
                },
            };
            // Whatever happens below, the instance settles: a panic is
            // caught and reported as its failure, and the guard settles it
            // even if something escapes, so no worker waits for ever.
            let fail = |i: usize| self.settle(run, i, panicked(None));
            let guard = Settle {
                i,
                armed: true,
                fail: &fail,
            };
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                self.process(run, i, running)
            }))
            .unwrap_or_else(|payload| panicked(Some(panic_message(payload.as_ref()))));
            self.settle(run, i, outcome);
            guard.disarm();
        }
    }

    /// Record an instance's outcome (its report, what its readers need)
    /// and let the instances waiting on it go.
    fn settle(&self, run: &RunState, i: usize, outcome: Outcome) {
        let inst = &run.plan.instances[i];
        if outcome.is_own_failure() {
            relock(&run.first_failure).get_or_insert_with(|| inst.id.clone());
        }
        let (report, slot) = self.report(run.plan, i, outcome, run.readers[i]);
        if self.ui.mode() != ProgressMode::Off {
            let decl = self.catalogue.get(&inst.uses);
            let key_value = decl
                .and_then(|d| d.summary.first())
                .and_then(|(k, _)| report.summary.get_key_value(k))
                .or_else(|| report.summary.iter().next())
                .map(|(k, v)| (k.as_str(), v));
            self.ui.settled(&report, key_value);
        }
        *relock(&run.slots[i]) = slot;
        relock(&run.reports)[i] = Some(report);
        run.queue.settle(i);
    }

    /// An instance's report, and the slot its readers will see.
    fn report(
        &self,
        plan: &Plan,
        i: usize,
        outcome: Outcome,
        readers: u32,
    ) -> (InstanceReport, Slot) {
        let inst = &plan.instances[i];
        let mut r = InstanceReport {
            name: plan.stages[inst.stage].name.clone(),
            uses: inst.uses.clone(),
            instance: inst.id.clone(),
            key: outcome.key().map(str::to_string),
            status: outcome.status(),
            wall_s: 0.0,
            summary: serde_json::Map::new(),
            outputs: OutputPaths::default(),
            reason: outcome.reason(),
            failure: outcome.failure_kind(),
            dynamic: Vec::new(),
            telemetry: serde_json::Map::new(),
            script: None,
        };
        let slot = match outcome {
            Outcome::Cached {
                record: record @ Record::Unchanged { .. },
                ..
            } => {
                r.outputs = self.output_paths(record.outputs());
                Slot::Done {
                    record: (readers > 0).then_some(record),
                    readers,
                }
            }
            Outcome::Cached {
                record: Record::Full(manifest),
                ..
            }
            | Outcome::Ran { manifest, .. } => {
                if r.status == Status::Ran {
                    r.wall_s = manifest.wall_s;
                }
                r.outputs = self.output_paths(&manifest.outputs);
                let kept = (readers > 0).then(|| Record::Full(manifest.clone()));
                match Arc::try_unwrap(manifest) {
                    Ok(m) => {
                        r.summary = m.summary;
                        r.dynamic = m.children;
                        r.telemetry = m.telemetry;
                    }
                    Err(m) => {
                        r.summary = m.summary.clone();
                        r.dynamic = m.children.clone();
                        r.telemetry = m.telemetry.clone();
                    }
                }
                Slot::Done {
                    record: kept,
                    readers,
                }
            }
            Outcome::WouldRun { script, .. } => {
                r.script = script;
                Slot::Unknown
            }
            Outcome::Failed { .. } | Outcome::Skipped(SkipReason::UpstreamFailed { .. }) => {
                Slot::Failed
            }
            Outcome::AwaitsUpstream { .. } | Outcome::Skipped(_) => Slot::Unknown,
        };
        (r, slot)
    }

    /// Everything that happens to a ready instance, one step at a time:
    /// needed? inputs settled? key, cache, then run (or, in a dry run, say
    /// why it would).
    fn process(&self, run: &RunState, i: usize, running: usize) -> Outcome {
        if !run.needed[i] {
            return Outcome::Skipped(SkipReason::NotNeeded);
        }
        let inst = &run.plan.instances[i];
        let sources = match self.sources(run, i) {
            Ok(s) => s,
            Err(blocked) => return blocked,
        };
        let decl = self.catalogue.get(&inst.uses).expect("declared stage type");
        let (mut hashes, input_keys) = input_hashes(&sources);
        if let Err(e) = add_source_files(&self.base_dir, decl, &inst.params, &mut hashes) {
            return Outcome::Failed {
                key: None,
                failure: Failure::BadInput(e),
            };
        }
        let key = instance_key(&inst.uses, decl.version, &inst.params, &hashes);
        if let Some(record) = self.unchanged(run, i, &key) {
            return Outcome::Cached { key, record };
        }
        let reason = match self.dirty(run, i, &key, &hashes, decl.version) {
            Ok(manifest) => {
                run.last.record_checked(self.store, &inst.id, &manifest);
                return Outcome::Cached {
                    key,
                    record: Record::Full(Arc::new(manifest)),
                };
            }
            Err(reason) => reason,
        };
        let inputs = match self.input_refs(run.plan, &sources) {
            Ok(inputs) => inputs,
            Err(e) => {
                return Outcome::Failed {
                    key: Some(key),
                    failure: Failure::Failed(format!("reading an input's manifest: {e}")),
                }
            }
        };
        let jobs = run.opts.jobs.max(1);
        let job = Job {
            id: &inst.id,
            uses: &inst.uses,
            params: &inst.params,
            inputs,
            hashes,
            input_keys,
            key,
            threads: (self.threads_total / running.min(jobs).max(1)).max(1),
        };
        drop(sources);
        if run.opts.dry_run {
            return self.would_run(run, i, job, reason);
        }
        if let Some(failed) = run.stopped() {
            return Outcome::Skipped(SkipReason::Stopped { failed });
        }
        self.ui.started(&inst.id);
        self.dispatch(run, i, job, reason)
    }

    /// The settled manifests an instance reads, or the outcome that an
    /// upstream instance failed (or has no result) leaves it with.
    fn sources(&self, run: &RunState, i: usize) -> Result<Sources, Outcome> {
        let inst = &run.plan.instances[i];
        let ups = || inst.inputs.values().flatten().map(|(u, _)| *u);
        let state = |u: usize| match &*relock(&run.slots[u]) {
            Slot::Failed => 2,
            Slot::Unknown | Slot::Pending => 1,
            Slot::Done { .. } => 0,
        };
        if let Some(u) = ups().find(|&u| state(u) == 2) {
            let upstream = run.plan.instances[u].id.clone();
            return Err(Outcome::Skipped(SkipReason::UpstreamFailed { upstream }));
        }
        if let Some(u) = ups().find(|&u| state(u) == 1) {
            let upstream = run.plan.instances[u].id.clone();
            return Err(match run.stopped() {
                Some(failed) if !run.opts.dry_run => {
                    Outcome::Skipped(SkipReason::Stopped { failed })
                }
                _ => Outcome::AwaitsUpstream { upstream },
            });
        }
        // Each upstream once, however often this instance reads it.
        let mut got: HashMap<usize, Record> = HashMap::new();
        for u in ups() {
            got.entry(u).or_insert_with(|| take_reader(&run.slots[u]));
        }
        let mut sources = Sources::new();
        for (name, srcs) in &inst.inputs {
            let list = srcs
                .iter()
                .map(|(u, out)| (*u, out.clone(), got[u].clone()))
                .collect();
            sources.insert(name.clone(), list);
        }
        Ok(sources)
    }

    /// A cached instance's record straight from the `last/` index, when
    /// its manifest and objects are unchanged since a run checked them
    /// (the manifest read as well when the report wants summaries).
    fn unchanged(&self, run: &RunState, i: usize, key: &str) -> Option<Record> {
        if run.forced[i] {
            return None;
        }
        let id = &run.plan.instances[i].id;
        if run.opts.summaries {
            let m = run.last.unchanged_manifest(self.store, id, key)?;
            return Some(Record::Full(Arc::new(m)));
        }
        let outputs = run.last.unchanged(self.store, id, key)?;
        Some(Record::Unchanged {
            key: key.to_string(),
            outputs,
        })
    }

    /// Why the instance must run, or its intact cached manifest.
    fn dirty(
        &self,
        run: &RunState,
        i: usize,
        key: &str,
        hashes: &BTreeMap<String, Vec<String>>,
        version: u32,
    ) -> Result<Manifest, DirtyReason> {
        if run.forced[i] {
            return Err(DirtyReason::Forced);
        }
        let inst = &run.plan.instances[i];
        match self.cached(key) {
            Ok(Some(m)) => Ok(m),
            Ok(None) => Err(self.stale_reason(&run.last, &inst.id, &inst.params, hashes, version)),
            Err(u) => Err(DirtyReason::Unusable(u)),
        }
    }

    /// Dry run: what would run, and the sbatch script it would submit.
    fn would_run(&self, run: &RunState, i: usize, job: Job<'_>, reason: DirtyReason) -> Outcome {
        let settings = &run.plan.stages[run.plan.instances[i].stage].executor;
        let script = run.opts.executor.script(self, &job, settings);
        Outcome::WouldRun {
            key: job.key,
            reason,
            script,
        }
    }

    /// Run the instance on its executor.
    fn dispatch(&self, run: &RunState, i: usize, job: Job<'_>, reason: DirtyReason) -> Outcome {
        let inst = &run.plan.instances[i];
        let key = job.key.clone();
        let settings = &run.plan.stages[inst.stage].executor;
        let result = run.opts.executor.run(self, job, settings);
        match result {
            Ok(m) => {
                run.last.record_checked(self.store, &inst.id, &m);
                if let Err(e) = run.last.flush_every(self.store, INDEX_FLUSH_EVERY) {
                    eprintln!("bpmcal: warning: the run's last/ index was not written: {e}");
                }
                Outcome::Ran {
                    key,
                    manifest: Arc::new(m),
                    reason,
                }
            }
            Err(e) => Outcome::Failed {
                key: Some(key),
                failure: match e {
                    StageError::BadInput(m) => Failure::BadInput(m),
                    StageError::Failed(m) => Failure::Failed(m),
                },
            },
        }
    }

    /// The inputs as the stage sees them (reading any upstream manifest
    /// not yet in hand).
    fn input_refs(
        &self,
        plan: &Plan,
        sources: &Sources,
    ) -> Result<BTreeMap<String, Vec<InputRef>>, StoreError> {
        let mut out = BTreeMap::new();
        for (name, list) in sources {
            let mut refs = Vec::with_capacity(list.len());
            for (u, only, record) in list {
                let m = record.manifest(self.store)?;
                refs.push(self.input_ref(&plan.instances[*u].id, &m, only.as_deref()));
            }
            out.insert(name.clone(), refs);
        }
        Ok(out)
    }

    /// Output name -> object path, for the report. The path's own buffer
    /// becomes the string (what `display()` gives, without formatting it
    /// into a growing one: a report is built for every instance of a run).
    fn output_paths(&self, outputs: &BTreeMap<String, super::store::OutputRecord>) -> OutputPaths {
        outputs
            .iter()
            .map(|(k, o)| {
                let path = self.store.object_path(&o.hash, &o.format);
                let path = path
                    .into_os_string()
                    .into_string()
                    .unwrap_or_else(|p| p.to_string_lossy().into_owned());
                (k.clone(), path)
            })
            .collect()
    }

    pub(super) fn input_ref(&self, id: &str, m: &Manifest, only: Option<&str>) -> InputRef {
        let outputs = m
            .outputs
            .iter()
            .filter(|(n, _)| only.is_none_or(|o| o == n.as_str()))
            .map(|(n, o)| (n.clone(), self.store.object_path(&o.hash, &o.format)))
            .collect();
        InputRef {
            id: id.to_string(),
            stage: m.stage.clone(),
            key: m.key.clone(),
            outputs,
            params: m.params.clone(),
            summary: m.summary.clone(),
            input_keys: m.input_keys.clone(),
        }
    }

    /// A cached manifest whose outputs are intact, or why it is unusable.
    pub(super) fn cached(&self, key: &str) -> Result<Option<Manifest>, Unusable> {
        match self.store.read_manifest(key) {
            Ok(Some(m)) => {
                let bad = self.store.outputs_intact(&m);
                if bad.is_empty() {
                    Ok(Some(m))
                } else {
                    Err(Unusable::Outputs(bad))
                }
            }
            Ok(None) => Ok(None),
            Err(StoreError::Manifest { message, .. }) => {
                // Never trusted, never left in the way: moved aside and the
                // instance recomputed.
                let moved = self
                    .repair
                    .load(Ordering::Relaxed)
                    .then(|| self.store.quarantine(key).map_err(|e| e.to_string()));
                Err(Unusable::Untrusted { message, moved })
            }
            Err(e) => Err(Unusable::Store(e.to_string())),
        }
    }

    /// Why the instance with id `id` and a new key is stale.
    fn stale_reason(
        &self,
        last: &LastIndex,
        id: &str,
        params: &Params,
        hashes: &BTreeMap<String, Vec<String>>,
        version: u32,
    ) -> DirtyReason {
        let Some(old_key) = last.key(id) else {
            return DirtyReason::NeverRun;
        };
        let Ok(Some(old)) = self.store.read_manifest(&old_key) else {
            return DirtyReason::LastRecordGone;
        };
        let changes = changes(&old, params, hashes, version);
        if changes.is_empty() {
            DirtyReason::ResultGone
        } else {
            DirtyReason::Changed(changes)
        }
    }

    fn lock(&self, wait: bool) -> Result<std::fs::File, StoreError> {
        match self.store.lock(false) {
            Ok(f) => Ok(f),
            Err(StoreError::Locked { .. }) if wait => {
                eprintln!(
                    "bpmcal: waiting for the store lock ({} is used by another run)",
                    self.store.root.display()
                );
                self.store.lock(true)
            }
            Err(e) => Err(e),
        }
    }
}

/// What differs between an instance's last manifest and its recipe now.
fn changes(
    old: &Manifest,
    params: &Params,
    hashes: &BTreeMap<String, Vec<String>>,
    version: u32,
) -> Vec<super::outcome::Change> {
    use super::outcome::Change;
    let mut why = Vec::new();
    if old.version != version {
        why.push(Change::Version {
            from: old.version,
            to: version,
        });
    }
    for (k, v) in params.iter() {
        match old.params.get(k) {
            Some(o) if o == v => {}
            Some(o) => why.push(Change::Param {
                name: k.clone(),
                from: o.clone(),
                to: v.clone(),
            }),
            None => why.push(Change::ParamNew {
                name: k.clone(),
                value: v.clone(),
            }),
        }
    }
    for k in old.params.keys() {
        if !params.contains_key(k) {
            why.push(Change::ParamRemoved { name: k.clone() });
        }
    }
    for (k, v) in hashes {
        if old.inputs.get(k) != Some(v) {
            why.push(Change::Input { name: k.clone() });
        }
    }
    why
}

/// Content hashes (what the key is made of) and keys (provenance) of an
/// instance's inputs, per input name.
#[allow(clippy::type_complexity)]
fn input_hashes(
    sources: &Sources,
) -> (BTreeMap<String, Vec<String>>, BTreeMap<String, Vec<String>>) {
    let mut hashes = BTreeMap::new();
    let mut keys = BTreeMap::new();
    for (name, list) in sources {
        let mut hv = Vec::new();
        for (_, only, m) in list {
            let selected = m
                .outputs()
                .iter()
                .filter(|(n, _)| only.as_deref().is_none_or(|o| o == n.as_str()));
            hv.extend(selected.map(|(_, o)| o.content.clone()));
        }
        hashes.insert(name.clone(), hv);
        keys.insert(
            name.clone(),
            list.iter().map(|(_, _, m)| m.key().to_string()).collect(),
        );
    }
    (hashes, keys)
}

/// A settled instance's manifest for one of its readers; the slot lets go
/// of it once the last reader has it.
fn take_reader(slot: &Mutex<Slot>) -> Record {
    let mut s = relock(slot);
    let Slot::Done { record, readers } = &mut *s else {
        unreachable!("inputs are read only from settled instances");
    };
    let m = record.clone().expect("kept while it has readers");
    *readers = readers.saturating_sub(1);
    if *readers == 0 {
        *record = None;
    }
    m
}

/// How often a run rewrites its `last/` index while instances finish (a
/// killed run loses at most this much of its record; the end of the run
/// always writes it).
const INDEX_FLUSH_EVERY: std::time::Duration = std::time::Duration::from_secs(5);

/// A mutex's guard even when a panicking thread poisoned it (the engine's
/// state stays consistent: every update is a single assignment).
pub(super) fn relock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Settles instance `i` as failed if dropped while armed (a panic that
/// escaped the worker), so no other worker waits for it for ever.
struct Settle<'s> {
    i: usize,
    armed: bool,
    fail: &'s (dyn Fn(usize) + Sync),
}

impl Settle<'_> {
    fn disarm(mut self) {
        self.armed = false;
    }
}

impl Drop for Settle<'_> {
    fn drop(&mut self) {
        if self.armed {
            (self.fail)(self.i);
        }
    }
}

/// Instances named by `names` (a stage name or an instance id each), for
/// `flag`; an unknown name is an error naming the stages.
fn named_set(plan: &Plan, names: &[String], flag: &str) -> Result<Vec<bool>, String> {
    let mut set = vec![false; plan.instances.len()];
    for i in named(plan, names, flag)? {
        set[i] = true;
    }
    Ok(set)
}

fn named(plan: &Plan, names: &[String], flag: &str) -> Result<Vec<usize>, String> {
    let mut out = Vec::new();
    for t in names {
        let before = out.len();
        out.extend(
            plan.instances
                .iter()
                .enumerate()
                .filter(|(_, i)| &plan.stages[i.stage].name == t || &i.id == t)
                .map(|(k, _)| k),
        );
        if out.len() == before {
            let names: Vec<&str> = plan.stages.iter().map(|s| s.name.as_str()).collect();
            return Err(format!(
                "{flag} {t}: no stage named `{t}` (stages: {})",
                names.join(", ")
            ));
        }
    }
    Ok(out)
}

/// Source files named by `path` parameters enter the key (and the
/// artifacts' provenance) by content: input `file:PARAM` -> [blake3].
pub(super) fn add_source_files(
    base: &std::path::Path,
    decl: &super::catalogue::StageDecl,
    params: &(impl super::stage::ParamSet + ?Sized),
    hashes: &mut BTreeMap<String, Vec<String>>,
) -> Result<(), String> {
    for (name, pd) in &decl.params {
        if pd.ty != super::catalogue::ParamType::Path {
            continue;
        }
        if let Some(Json::String(p)) = params.get(name) {
            let full = base.join(p);
            // Only a regular file of bounded size: a device (/dev/zero), a
            // FIFO or a directory would hang or fail the hash and the read.
            let md = std::fs::metadata(&full).map_err(|e| {
                format!(
                    "parameter `{name}`: cannot read {p} (resolved to {}): {e}",
                    full.display()
                )
            })?;
            if !md.is_file() {
                return Err(format!(
                    "parameter `{name}`: {p} (resolved to {}) is not a regular file",
                    full.display()
                ));
            }
            let cap = super::limits::input_bytes_limit()?;
            if md.len() > cap {
                return Err(format!(
                    "parameter `{name}`: {p} is {} bytes, more than the {cap} an input file may have (set {} to raise it)",
                    md.len(),
                    super::limits::INPUT_BYTES_ENV
                ));
            }
            let h = super::store::hash_file(&full).map_err(|e| {
                format!(
                    "parameter `{name}`: cannot read {p} (resolved to {}): {e}",
                    full.display()
                )
            })?;
            hashes.insert(format!("file:{name}"), vec![h]);
        }
    }
    Ok(())
}

/// Instances the targets depend on (all when no target is given).
pub fn needed_set(plan: &Plan, targets: &[String]) -> Result<Vec<bool>, String> {
    let n = plan.instances.len();
    if targets.is_empty() {
        return Ok(vec![true; n]);
    }
    let mut needed = vec![false; n];
    let mut stack = named(plan, targets, "--target")?;
    while let Some(i) = stack.pop() {
        if needed[i] {
            continue;
        }
        needed[i] = true;
        for (u, _) in plan.instances[i].inputs.values().flatten() {
            stack.push(*u);
        }
    }
    Ok(needed)
}

/// Map of artifact hash -> manifest key that produced it (for lineage).
pub fn producers(store: &Store) -> Result<HashMap<String, Manifest>, StoreError> {
    let mut out = HashMap::new();
    for m in store.manifests()? {
        for o in m.outputs.values() {
            out.insert(o.hash.clone(), m.clone());
            out.insert(o.content.clone(), m.clone());
        }
    }
    Ok(out)
}
