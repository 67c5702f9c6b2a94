//! Execution: schedules a [`Plan`]'s instances in topological order, keys
//! each one from its parameters and its inputs' content hashes, reuses
//! intact cached instances, runs the rest (in parallel up to `jobs`), and
//! publishes their outputs atomically.

use std::collections::{BTreeMap, HashMap};

use std::sync::{Condvar, Mutex};
use std::time::Instant;

use serde::Serialize;
use serde_json::Value as Json;

use super::catalogue::{check_value, default_value, Catalogue};
use super::key::instance_key;
use super::progress::ProgressUi;
use super::spec::Plan;
use super::stage::{DynamicRunner, InputRef, StageContext, StageError};
use super::store::{now_utc, Manifest, Store, StoreError};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Computed in this run.
    Ran,
    /// Found intact in the store.
    Cached,
    /// Not needed by the requested targets.
    Skipped,
    /// Would run (dry run).
    WouldRun,
    /// Failed, or not run because an upstream instance failed.
    Failed,
}

#[derive(Debug, Clone, Serialize)]
pub struct InstanceReport {
    pub name: String,
    pub uses: String,
    pub instance: String,
    pub key: Option<String>,
    pub status: Status,
    pub wall_s: f64,
    pub summary: serde_json::Map<String, Json>,
    pub outputs: BTreeMap<String, String>,
    /// Why the instance ran, would run, was skipped or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dynamic: Vec<String>,
    /// The manifest's telemetry (run facts such as times; never data).
    #[serde(skip_serializing_if = "serde_json::Map::is_empty")]
    pub telemetry: serde_json::Map<String, Json>,
    /// The sbatch script a SLURM run would submit (dry run only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub script: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub pipeline: String,
    pub stages: Vec<InstanceReport>,
    pub wall_s: f64,
}

impl RunReport {
    pub fn count(&self, s: Status) -> usize {
        self.stages.iter().filter(|r| r.status == s).count()
    }
    /// The instance of this run's plan with `key`: how a report names an
    /// artifact's rows (which record keys, never the stage names of
    /// whichever pipeline first produced them) in the current pipeline.
    pub fn instance_with_key(&self, key: &str) -> Option<&InstanceReport> {
        self.stages.iter().find(|r| r.key.as_deref() == Some(key))
    }
    pub fn first_failure(&self) -> Option<&InstanceReport> {
        self.stages.iter().find(|r| {
            r.status == Status::Failed
                && r.reason
                    .as_deref()
                    .is_some_and(|m| !m.starts_with("upstream"))
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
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
    pub executor: Executor,
}

/// Where stage instances run.
#[derive(Debug, Clone, Default)]
pub enum Executor {
    /// In this process (the default).
    #[default]
    Local,
    /// As SLURM jobs running `bpmcal exec-instance` on the shared store.
    Slurm(super::slurm::SlurmOptions),
}

/// Everything a worker needs to run one instance by key
/// (`store/jobs/KEY.json`, read by `bpmcal exec-instance`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct JobSpec {
    pub key: String,
    pub id: String,
    pub uses: String,
    pub pipeline: String,
    pub params: serde_json::Map<String, Json>,
    /// Input name -> [(upstream key, upstream id, selected outputs)].
    pub inputs: BTreeMap<String, Vec<(String, String, Vec<String>)>>,
    pub hashes: BTreeMap<String, Vec<String>>,
    pub input_keys: BTreeMap<String, Vec<String>>,
    /// YAML of a pipeline-local stage type (None: built-in).
    pub local_stage: Option<String>,
    pub threads: usize,
    /// The directory relative `path` parameters are resolved against.
    #[serde(default)]
    pub base_dir: String,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            jobs: default_jobs(),
            targets: vec![],
            dry_run: false,
            show_progress: false,
            wait_lock: true,
            executor: Executor::Local,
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

/// What is known about an instance while the plan executes.
#[derive(Clone)]
enum Slot {
    Pending,
    Running,
    Done(Box<Manifest>),
    /// Dry run: would run, so downstream keys are unknown.
    Unknown,
    Failed,
}

pub struct Engine<'a> {
    pub catalogue: &'a Catalogue,
    pub store: &'a Store,
    pub pipeline: String,
    /// Relative `path` parameters are resolved against this directory (the
    /// pipeline file's); the key holds the path as written plus the file's
    /// content hash, so it does not depend on where the checkout lives.
    pub base_dir: std::path::PathBuf,
    ui: ProgressUi,
    threads_total: usize,
    /// Move untrusted manifests aside (only while holding the store lock).
    repair: std::sync::atomic::AtomicBool,
}

impl<'a> Engine<'a> {
    pub fn new(
        catalogue: &'a Catalogue,
        store: &'a Store,
        pipeline: &str,
        show_progress: bool,
    ) -> Self {
        Engine {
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

    /// Input refs, input content hashes and input keys of an instance from
    /// its upstream manifests (None while an upstream is unsettled).
    #[allow(clippy::type_complexity)]
    fn gather_inputs(
        &self,
        plan: &Plan,
        inst: usize,
        slots: &[Slot],
    ) -> Option<(
        BTreeMap<String, Vec<InputRef>>,
        BTreeMap<String, Vec<String>>,
        BTreeMap<String, Vec<String>>,
    )> {
        let mut refs = BTreeMap::new();
        let mut hashes = BTreeMap::new();
        let mut keys = BTreeMap::new();
        for (name, srcs) in &plan.instances[inst].inputs {
            let mut rv = Vec::new();
            let mut hv = Vec::new();
            let mut kv = Vec::new();
            for (up, out) in srcs {
                let Slot::Done(m) = &slots[*up] else {
                    return None;
                };
                let r = self.input_ref(&plan.instances[*up].id, m, out.as_deref());
                for o in r.outputs.keys() {
                    hv.push(m.outputs[o].content.clone());
                }
                kv.push(m.key.clone());
                rv.push(r);
            }
            refs.insert(name.clone(), rv);
            hashes.insert(name.clone(), hv);
            keys.insert(name.clone(), kv);
        }
        Some((refs, hashes, keys))
    }

    fn input_ref(&self, id: &str, m: &Manifest, only: Option<&str>) -> InputRef {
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

    /// A cached manifest whose outputs are intact, or the reason it is unusable.
    fn cached(&self, key: &str) -> Result<Option<Manifest>, String> {
        match self.store.read_manifest(key) {
            Ok(Some(m)) => {
                let bad = self.store.outputs_intact(&m);
                if bad.is_empty() {
                    Ok(Some(m))
                } else {
                    Err(bad
                        .into_iter()
                        .map(|(n, why)| format!("output `{n}`: {why}"))
                        .collect::<Vec<_>>()
                        .join("; "))
                }
            }
            Ok(None) => Ok(None),
            Err(StoreError::Manifest { message, .. }) => {
                // Never trusted, never left in the way: moved aside and the
                // instance recomputed.
                if !self.repair.load(std::sync::atomic::Ordering::Relaxed) {
                    return Err(format!("its manifest cannot be trusted: {message}"));
                }
                let moved = match self.store.quarantine(key) {
                    Ok(q) => format!("moved to {}", q.display()),
                    Err(e) => format!("could not be moved aside: {e}"),
                };
                Err(format!(
                    "its manifest cannot be trusted: {message} ({moved})"
                ))
            }
            Err(e) => Err(e.to_string()),
        }
    }

    /// Why the instance with id `id` and new key is stale.
    fn stale_reason(
        &self,
        id: &str,
        params: &serde_json::Map<String, Json>,
        hashes: &BTreeMap<String, Vec<String>>,
        version: u32,
    ) -> String {
        let Some(old_key) = self.store.last_key(&self.pipeline, id) else {
            return "never run".into();
        };
        let Ok(Some(old)) = self.store.read_manifest(&old_key) else {
            return "never run (its last recorded instance is gone from the store)".into();
        };
        let mut why = Vec::new();
        if old.version != version {
            why.push(format!("stage version {} -> {version}", old.version));
        }
        for (k, v) in params {
            match old.params.get(k) {
                Some(o) if o == v => {}
                Some(o) => why.push(format!("parameter `{k}` {o} -> {v}")),
                None => why.push(format!("parameter `{k}` new ({v})")),
            }
        }
        for k in old.params.keys() {
            if !params.contains_key(k) {
                why.push(format!("parameter `{k}` removed"));
            }
        }
        for (k, v) in hashes {
            if old.inputs.get(k) != Some(v) {
                why.push(format!("input `{k}` changed"));
            }
        }
        if why.is_empty() {
            "its earlier result is no longer in the store".into()
        } else {
            why.join(", ")
        }
    }

    /// Run one instance whose inputs are available. Returns its manifest.
    #[allow(clippy::too_many_arguments)]
    fn execute(
        &self,
        id: &str,
        uses: &str,
        params: &serde_json::Map<String, Json>,
        inputs: BTreeMap<String, Vec<InputRef>>,
        hashes: &BTreeMap<String, Vec<String>>,
        input_keys: BTreeMap<String, Vec<String>>,
        key: &str,
        threads: usize,
    ) -> Result<Manifest, StageError> {
        let decl = self
            .catalogue
            .get(uses)
            .ok_or_else(|| StageError::bad(format!("unknown stage type `{uses}`")))?;
        let imp = crate::stages::implementation(decl)
            .ok_or_else(|| StageError::bad(format!("stage type `{uses}` has no implementation")))?;
        let scratch = self
            .store
            .scratch(key)
            .map_err(|e| StageError::failed(e.to_string()))?;
        let bar = self.ui.stage_bar(id);
        let progress = move |done: u64, total: u64, msg: &str| bar.update(done, total, msg);
        let ctx = StageContext {
            instance: id.to_string(),
            stage: uses.to_string(),
            version: decl.version,
            key: key.to_string(),
            params,
            inputs,
            input_hashes: hashes,
            out_dir: scratch.clone(),
            progress: &progress,
            runner: self,
            base_dir: &self.base_dir,
            children: Mutex::new(Vec::new()),
            threads,
            telemetry: Mutex::new(serde_json::Map::new()),
        };
        let started = now_utc();
        let t0 = Instant::now();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()
            .map_err(|e| StageError::failed(format!("thread pool: {e}")))?;
        // A panicking stage is that instance's failure, never the run's.
        let result = pool
            .install(|| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    inject_panic(uses);
                    imp.run(&ctx)
                }))
            })
            .unwrap_or_else(|payload| {
                Err(StageError::failed(format!(
                    "stage `{id}` ({uses}) panicked: {}",
                    panic_message(payload.as_ref())
                )))
            });
        let wall_s = t0.elapsed().as_secs_f64();
        self.ui.finish_stage(id);
        let summary = match result {
            Ok(s) => s,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&scratch);
                return Err(e);
            }
        };
        // Publish outputs.
        let mut outputs = BTreeMap::new();
        for (name, od) in &decl.outputs {
            let f = scratch.join(format!("{name}.{}", od.format));
            if !f.exists() {
                if od.optional {
                    continue;
                }
                let _ = std::fs::remove_dir_all(&scratch);
                return Err(StageError::failed(format!(
                    "stage `{id}` did not write its output `{name}`"
                )));
            }
            let rec = self
                .store
                .publish_object(&f, &od.format)
                .map_err(|e| StageError::failed(e.to_string()))?;
            outputs.insert(name.clone(), rec);
        }
        let _ = std::fs::remove_dir_all(&scratch);
        let mut ran_on = serde_json::Map::new();
        ran_on.insert("executor".into(), Json::from("local"));
        ran_on.insert("threads".into(), Json::from(threads));
        if let Ok(h) = std::fs::read_to_string("/etc/hostname") {
            ran_on.insert("host".into(), Json::from(h.trim()));
        }
        if let Ok(j) = std::env::var("SLURM_JOB_ID") {
            ran_on.insert("executor".into(), Json::from("slurm"));
            ran_on.insert("slurm_job_id".into(), Json::from(j));
            if let Ok(n) = std::env::var("SLURMD_NODENAME") {
                ran_on.insert("slurm_node".into(), Json::from(n));
            }
            if let Ok(t) = std::env::var("SLURM_ARRAY_TASK_ID") {
                ran_on.insert("slurm_array_task".into(), Json::from(t));
            }
        }
        let m = Manifest {
            key: key.to_string(),
            stage: uses.to_string(),
            version: decl.version,
            instance: id.to_string(),
            pipeline: self.pipeline.clone(),
            params: params.clone(),
            inputs: hashes.clone(),
            input_keys,
            outputs,
            summary,
            children: ctx
                .children
                .into_inner()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
            bpmcal_version: env!("CARGO_PKG_VERSION").to_string(),
            started,
            finished: now_utc(),
            wall_s,
            ran_on,
            telemetry: ctx
                .telemetry
                .into_inner()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
            manifest_hash: String::new(),
        };
        self.store
            .write_manifest(&m)
            .map_err(|e| StageError::failed(e.to_string()))?;
        Ok(m)
    }

    /// Execute a plan.
    pub fn run(&self, plan: &Plan, opts: &RunOptions) -> Result<RunReport, EngineError> {
        let t0 = Instant::now();
        let n = plan.instances.len();
        // Validate every instance's parameters with the stage's own checks.
        for inst in &plan.instances {
            let decl = self
                .catalogue
                .get(&inst.uses)
                .expect("spec checked stage types");
            let imp = crate::stages::implementation(decl).ok_or_else(|| {
                EngineError::BadInput(format!("stage type `{}` has no implementation", inst.uses))
            })?;
            imp.validate(&inst.params).map_err(|e| {
                EngineError::BadInput(format!(
                    "{}: stage `{}`: {e}",
                    plan.file, plan.stages[inst.stage].name
                ))
            })?;
        }
        // Checks against the planned upstream instances.
        for (k, inst) in plan.instances.iter().enumerate() {
            let decl = self
                .catalogue
                .get(&inst.uses)
                .expect("spec checked stage types");
            if let Some(imp) = crate::stages::implementation(decl) {
                imp.validate_plan(plan, k).map_err(|e| {
                    EngineError::BadInput(format!(
                        "{}: stage `{}`: {e}",
                        plan.file, plan.stages[inst.stage].name
                    ))
                })?;
            }
        }
        // Which instances the targets need.
        let needed = needed_set(plan, &opts.targets).map_err(EngineError::BadInput)?;
        self.repair
            .store(!opts.dry_run, std::sync::atomic::Ordering::Relaxed);
        let _lock = if opts.dry_run {
            None
        } else {
            Some(self.lock(opts.wait_lock)?)
        };
        let reports: Vec<Mutex<Option<InstanceReport>>> =
            (0..n).map(|_| Mutex::new(None)).collect();
        let state = Mutex::new((vec![Slot::Pending; n], 0usize));
        let cv = Condvar::new();
        let jobs = opts.jobs.max(1);
        self.ui.overall(n as u64);
        let mk = |i: usize,
                  status: Status,
                  key: Option<String>,
                  reason: Option<String>,
                  m: Option<&Manifest>| {
            let inst = &plan.instances[i];
            InstanceReport {
                name: plan.stages[inst.stage].name.clone(),
                uses: inst.uses.clone(),
                instance: inst.id.clone(),
                key,
                status,
                wall_s: m.map_or(0.0, |m| if status == Status::Ran { m.wall_s } else { 0.0 }),
                summary: m.map(|m| m.summary.clone()).unwrap_or_default(),
                outputs: m
                    .map(|m| {
                        m.outputs
                            .iter()
                            .map(|(k, o)| {
                                (
                                    k.clone(),
                                    self.store
                                        .object_path(&o.hash, &o.format)
                                        .display()
                                        .to_string(),
                                )
                            })
                            .collect()
                    })
                    .unwrap_or_default(),
                reason,
                dynamic: m.map(|m| m.children.clone()).unwrap_or_default(),
                telemetry: m.map(|m| m.telemetry.clone()).unwrap_or_default(),
                script: None,
            }
        };

        // Record an instance's outcome and wake the other workers.
        let settle = |i: usize, slot: Slot, report: InstanceReport| {
            *relock(&reports[i]) = Some(report);
            let mut st = relock(&state);
            st.0[i] = slot;
            st.1 -= 1;
            self.ui.tick();
            cv.notify_all();
        };
        let fail = |i: usize| {
            settle(
                i,
                Slot::Failed,
                mk(
                    i,
                    Status::Failed,
                    None,
                    Some(format!(
                        "failed: instance `{}` panicked",
                        plan.instances[i].id
                    )),
                    None,
                ),
            )
        };
        let worker = || loop {
            // Pick the first pending instance whose inputs are settled.
            let (i, inputs, hashes, keys, running) = {
                let mut st = relock(&state);
                loop {
                    if st
                        .0
                        .iter()
                        .all(|s| !matches!(s, Slot::Pending | Slot::Running))
                    {
                        cv.notify_all();
                        return;
                    }
                    let mut pick = None;
                    for i in 0..n {
                        if !matches!(st.0[i], Slot::Pending) {
                            continue;
                        }
                        let ups: Vec<usize> = plan.instances[i]
                            .inputs
                            .values()
                            .flatten()
                            .map(|(u, _)| *u)
                            .collect();
                        if ups
                            .iter()
                            .any(|&u| matches!(st.0[u], Slot::Pending | Slot::Running))
                        {
                            continue;
                        }
                        pick = Some(i);
                        break;
                    }
                    let Some(i) = pick else {
                        st = cv
                            .wait(st)
                            .unwrap_or_else(std::sync::PoisonError::into_inner);
                        continue;
                    };
                    let ups: Vec<usize> = plan.instances[i]
                        .inputs
                        .values()
                        .flatten()
                        .map(|(u, _)| *u)
                        .collect();
                    if !needed[i] {
                        st.0[i] = Slot::Unknown;
                        *relock(&reports[i]) = Some(mk(
                            i,
                            Status::Skipped,
                            None,
                            Some("not needed by the requested targets".into()),
                            None,
                        ));
                        self.ui.tick();
                        continue;
                    }
                    if let Some(&u) = ups.iter().find(|&&u| matches!(st.0[u], Slot::Failed)) {
                        st.0[i] = Slot::Failed;
                        *relock(&reports[i]) = Some(mk(
                            i,
                            Status::Failed,
                            None,
                            Some(format!("upstream `{}` failed", plan.instances[u].id)),
                            None,
                        ));
                        self.ui.tick();
                        continue;
                    }
                    if ups.iter().any(|&u| matches!(st.0[u], Slot::Unknown)) {
                        st.0[i] = Slot::Unknown;
                        let u = ups
                            .iter()
                            .find(|&&u| matches!(st.0[u], Slot::Unknown))
                            .unwrap();
                        *relock(&reports[i]) = Some(mk(
                            i,
                            Status::WouldRun,
                            None,
                            Some(format!(
                                "pending upstream `{}` (its key depends on upstream output)",
                                plan.instances[*u].id
                            )),
                            None,
                        ));
                        self.ui.tick();
                        continue;
                    }
                    let (inputs, hashes, keys) =
                        self.gather_inputs(plan, i, &st.0).expect("inputs settled");
                    st.0[i] = Slot::Running;
                    st.1 += 1;
                    let running = st.1;
                    break (i, inputs, hashes, keys, running);
                }
            };
            // Whatever happens below, the instance settles: a panic is
            // caught and reported as its failure, and the guard settles it
            // even if something escapes, so no worker waits for ever.
            let guard = Settle {
                i,
                armed: true,
                fail: &fail,
            };
            let process = || {
                let inst = &plan.instances[i];
                let decl = self.catalogue.get(&inst.uses).unwrap();
                let mut hashes = hashes;
                if let Err(e) = add_source_files(&self.base_dir, decl, &inst.params, &mut hashes) {
                    return (
                        Slot::Failed,
                        mk(
                            i,
                            Status::Failed,
                            None,
                            Some(format!("bad input: {e}")),
                            None,
                        ),
                    );
                }
                let key = instance_key(&inst.uses, decl.version, &inst.params, &hashes);
                match self.cached(&key) {
                    Ok(Some(m)) => {
                        let _ = self.store.set_last_key(&self.pipeline, &inst.id, &key);
                        let r = mk(i, Status::Cached, Some(key.clone()), None, Some(&m));
                        (Slot::Done(Box::new(m)), r)
                    }
                    cached => {
                        let reason = match cached {
                            Err(why) => format!("cached result unusable: {why}"),
                            _ => self.stale_reason(&inst.id, &inst.params, &hashes, decl.version),
                        };
                        let threads = (self.threads_total / running.min(jobs).max(1)).max(1);
                        let stage_exec = &plan.stages[inst.stage].executor;
                        if opts.dry_run {
                            let mut r =
                                mk(i, Status::WouldRun, Some(key.clone()), Some(reason), None);
                            if let Executor::Slurm(so) = &opts.executor {
                                let so = so.with_overrides(stage_exec);
                                r.script = Some(super::slurm::sbatch_script(
                                    &self.store.root,
                                    &key,
                                    &inst.id,
                                    &so,
                                ));
                            }
                            (Slot::Unknown, r)
                        } else {
                            let result = match &opts.executor {
                                Executor::Local => self.execute(
                                    &inst.id,
                                    &inst.uses,
                                    &inst.params,
                                    inputs,
                                    &hashes,
                                    keys,
                                    &key,
                                    threads,
                                ),
                                Executor::Slurm(so) => {
                                    let job = self.job_spec(
                                        &inst.id,
                                        &inst.uses,
                                        &inst.params,
                                        &inputs,
                                        &hashes,
                                        &keys,
                                        &key,
                                        threads,
                                    );
                                    let so = so.with_overrides(stage_exec);
                                    super::slurm::run_job(self.store, &job, &so).and_then(|()| {
                                        self.store
                                            .read_manifest(&key)
                                            .map_err(|e| StageError::failed(e.to_string()))?
                                            .ok_or_else(|| StageError::failed(format!("SLURM job for `{}` finished without publishing its manifest", inst.id)))
                                    })
                                }
                            };
                            match result {
                                Ok(m) => {
                                    let _ = self.store.set_last_key(&self.pipeline, &inst.id, &key);
                                    let r = mk(
                                        i,
                                        Status::Ran,
                                        Some(key.clone()),
                                        Some(reason),
                                        Some(&m),
                                    );
                                    (Slot::Done(Box::new(m)), r)
                                }
                                Err(e) => {
                                    let kind = if matches!(e, StageError::BadInput(_)) {
                                        "bad input"
                                    } else {
                                        "failed"
                                    };
                                    (
                                        Slot::Failed,
                                        mk(
                                            i,
                                            Status::Failed,
                                            Some(key.clone()),
                                            Some(format!("{kind}: {e}")),
                                            None,
                                        ),
                                    )
                                }
                            }
                        }
                    }
                }
            };
            let (slot, report) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(process))
                .unwrap_or_else(|payload| {
                    (
                        Slot::Failed,
                        mk(
                            i,
                            Status::Failed,
                            None,
                            Some(format!(
                                "failed: instance `{}` panicked: {}",
                                plan.instances[i].id,
                                panic_message(payload.as_ref())
                            )),
                            None,
                        ),
                    )
                });
            let mut guard = guard;
            guard.armed = false;
            settle(i, slot, report);
        };
        std::thread::scope(|s| {
            for _ in 0..jobs {
                s.spawn(worker);
            }
        });
        self.ui.clear();
        let stages = reports
            .into_iter()
            .map(|r| {
                r.into_inner()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .expect("every instance reported")
            })
            .collect();
        Ok(RunReport {
            pipeline: plan.name.clone(),
            stages,
            wall_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// The job spec of an instance (for a worker process).
    #[allow(clippy::too_many_arguments)]
    pub fn job_spec(
        &self,
        id: &str,
        uses: &str,
        params: &serde_json::Map<String, Json>,
        inputs: &BTreeMap<String, Vec<InputRef>>,
        hashes: &BTreeMap<String, Vec<String>>,
        input_keys: &BTreeMap<String, Vec<String>>,
        key: &str,
        threads: usize,
    ) -> JobSpec {
        let decl = self.catalogue.get(uses).expect("declared stage type");
        let embedded = super::catalogue::EMBEDDED
            .iter()
            .any(|(f, _)| *f == decl.file);
        JobSpec {
            key: key.to_string(),
            id: id.to_string(),
            uses: uses.to_string(),
            pipeline: self.pipeline.clone(),
            params: params.clone(),
            inputs: inputs
                .iter()
                .map(|(k, v)| {
                    (
                        k.clone(),
                        v.iter()
                            .map(|r| {
                                (
                                    r.key.clone(),
                                    r.id.clone(),
                                    r.outputs.keys().cloned().collect(),
                                )
                            })
                            .collect(),
                    )
                })
                .collect(),
            hashes: hashes.clone(),
            input_keys: input_keys.clone(),
            local_stage: if embedded {
                None
            } else {
                Some(decl.source.clone())
            },
            threads,
            base_dir: std::fs::canonicalize(&self.base_dir)
                .unwrap_or_else(|_| self.base_dir.clone())
                .display()
                .to_string(),
        }
    }

    /// Run a job spec in this process (the worker side of `exec-instance`).
    pub fn execute_job(&self, job: &JobSpec) -> Result<Manifest, StageError> {
        if let Ok(Some(m)) = self.cached(&job.key) {
            return Ok(m);
        }
        let mut inputs = BTreeMap::new();
        for (name, list) in &job.inputs {
            let mut refs = Vec::new();
            for (key, id, outs) in list {
                let mut r = self.instance(key)?;
                r.id = id.clone();
                r.outputs.retain(|o, _| outs.contains(o));
                refs.push(r);
            }
            inputs.insert(name.clone(), refs);
        }
        self.execute(
            &job.id,
            &job.uses,
            &job.params,
            inputs,
            &job.hashes,
            job.input_keys.clone(),
            &job.key,
            job.threads,
        )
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

impl DynamicRunner for Engine<'_> {
    fn instance(&self, key: &str) -> Result<InputRef, StageError> {
        match self.cached(key) {
            Ok(Some(m)) => Ok(self.input_ref(&m.instance, &m, None)),
            Ok(None) => Err(StageError::failed(format!(
                "instance {key} is not in the store"
            ))),
            Err(why) => Err(StageError::failed(format!("instance {key}: {why}"))),
        }
    }

    fn run_dynamic(
        &self,
        uses: &str,
        given: serde_json::Map<String, Json>,
        inputs: BTreeMap<String, Vec<InputRef>>,
    ) -> Result<(InputRef, bool), StageError> {
        let decl = self
            .catalogue
            .get(uses)
            .ok_or_else(|| StageError::bad(format!("unknown stage type `{uses}`")))?;
        // Same parameter resolution as a declared instance.
        let mut params = serde_json::Map::new();
        for (k, v) in &given {
            let pd = decl.param(k).ok_or_else(|| {
                StageError::bad(format!("dynamic {uses}: unknown parameter `{k}`"))
            })?;
            params.insert(
                k.clone(),
                check_value(pd, v)
                    .map_err(|m| StageError::bad(format!("dynamic {uses}: `{k}`: {m}")))?,
            );
        }
        for (k, pd) in &decl.params {
            if !params.contains_key(k) {
                let d = default_value(pd)
                    .ok_or_else(|| StageError::bad(format!("dynamic {uses}: missing `{k}`")))?;
                params.insert(k.clone(), d);
            }
        }
        let imp = crate::stages::implementation(decl)
            .ok_or_else(|| StageError::bad(format!("no stage `{uses}`")))?;
        imp.validate(&params)?;
        let mut hashes = BTreeMap::new();
        let mut keys = BTreeMap::new();
        for (name, refs) in &inputs {
            let mut hv = Vec::new();
            for r in refs {
                for p in r.outputs.values() {
                    hv.push(
                        super::store::hash_file(p)
                            .map_err(|e| StageError::failed(e.to_string()))?,
                    );
                }
            }
            hashes.insert(name.clone(), hv);
            keys.insert(name.clone(), refs.iter().map(|r| r.key.clone()).collect());
        }
        add_source_files(&self.base_dir, decl, &params, &mut hashes).map_err(StageError::bad)?;
        let key = instance_key(uses, decl.version, &params, &hashes);
        if let Ok(Some(m)) = self.cached(&key) {
            return Ok((self.input_ref("dynamic", &m, None), false));
        }
        let threads = rayon::current_num_threads();
        let id = format!("{uses}@{}", &key[..12]);
        let m = self.execute(&id, uses, &params, inputs, &hashes, keys, &key, threads)?;
        Ok((self.input_ref("dynamic", &m, None), true))
    }
}

/// A mutex's guard even when a panicking thread poisoned it (the engine's
/// state stays consistent: every update is a single assignment).
fn relock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Settles instance `i` as failed if dropped while armed (a panic that
/// escaped the worker), so no other worker waits for it for ever.
struct Settle<'s> {
    i: usize,
    armed: bool,
    fail: &'s (dyn Fn(usize) + Sync),
}

impl Drop for Settle<'_> {
    fn drop(&mut self) {
        if self.armed {
            (self.fail)(self.i);
        }
    }
}

/// Fault injection for the tests of panic containment: with
/// `BPMCAL_INJECT_PANIC=STAGE_TYPE`, every instance of that stage type
/// panics where its stage would run.
pub const INJECT_PANIC_ENV: &str = "BPMCAL_INJECT_PANIC";

fn inject_panic(uses: &str) {
    if std::env::var_os(INJECT_PANIC_ENV).is_some_and(|v| v == uses) {
        panic!("{INJECT_PANIC_ENV}={uses}: injected panic");
    }
}

/// The text of a panic's payload.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".into()
    }
}

/// Source files named by `path` parameters enter the key (and the
/// artifacts' provenance) by content: input `file:PARAM` -> [blake3].
fn add_source_files(
    base: &std::path::Path,
    decl: &super::catalogue::Stage,
    params: &serde_json::Map<String, Json>,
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
    let mut stack = Vec::new();
    for t in targets {
        let hits: Vec<usize> = plan
            .instances
            .iter()
            .enumerate()
            .filter(|(_, i)| &plan.stages[i.stage].name == t || &i.id == t)
            .map(|(k, _)| k)
            .collect();
        if hits.is_empty() {
            let names: Vec<&str> = plan.stages.iter().map(|s| s.name.as_str()).collect();
            return Err(format!(
                "--target {t}: no stage named `{t}` (stages: {})",
                names.join(", ")
            ));
        }
        stack.extend(hits);
    }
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
