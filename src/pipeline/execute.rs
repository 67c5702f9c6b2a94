//! Running one instance whose inputs are known: its stage in its own rayon
//! pool with panics contained, its outputs published into the store, its
//! manifest written; and the job spec that does the same in a SLURM worker
//! (`bpmcal exec-instance`).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

use serde_json::Value as Json;

use super::catalogue::StageDecl;
use super::params::Params;
use super::runner::Runner;
use super::stage::{InputRef, StageContext, StageError};
use super::store::{now_utc, Manifest, OutputRecord};

/// Everything needed to run one keyed instance.
pub struct Job<'j> {
    pub id: &'j str,
    pub uses: &'j str,
    pub params: &'j super::params::Params,
    /// Input name -> upstream instances as the stage sees them.
    pub inputs: BTreeMap<String, Vec<InputRef>>,
    /// Input name -> content hashes (what the key is made of).
    pub hashes: BTreeMap<String, Vec<String>>,
    /// Input name -> upstream keys (provenance).
    pub input_keys: BTreeMap<String, Vec<String>>,
    pub key: String,
    /// Size of the stage's rayon pool.
    pub threads: usize,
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

/// Where this process runs (the manifest's `ran_on`; never part of a key).
fn ran_on(threads: usize) -> serde_json::Map<String, Json> {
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
    ran_on
}

fn into_inner<T>(m: Mutex<T>) -> T {
    m.into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Runner<'_> {
    /// Run one instance whose inputs are available. Returns its manifest.
    pub fn execute(&self, mut job: Job<'_>) -> Result<Manifest, StageError> {
        let decl = self
            .catalogue
            .get(job.uses)
            .ok_or_else(|| StageError::bad(format!("unknown stage type `{}`", job.uses)))?;
        let scratch = self
            .store
            .scratch(&job.key)
            .map_err(|e| StageError::failed(e.to_string()))?;
        let started = now_utc();
        let t0 = Instant::now();
        let inputs = std::mem::take(&mut job.inputs);
        let ran = self.run_stage(decl, &job, inputs, &scratch);
        let wall_s = t0.elapsed().as_secs_f64();
        let published = ran.and_then(|(summary, children, telemetry)| {
            let outputs = self.publish_outputs(decl, job.id, &scratch)?;
            Ok((summary, children, telemetry, outputs))
        });
        let _ = std::fs::remove_dir_all(&scratch);
        let (summary, children, telemetry, outputs) = published?;
        let m = Manifest {
            key: job.key,
            stage: job.uses.to_string(),
            version: decl.version,
            instance: job.id.to_string(),
            pipeline: self.pipeline.clone(),
            params: job.params.to_map(),
            inputs: job.hashes,
            input_keys: job.input_keys,
            outputs,
            summary,
            children,
            bpmcal_version: env!("CARGO_PKG_VERSION").to_string(),
            started,
            finished: now_utc(),
            wall_s,
            ran_on: ran_on(job.threads),
            telemetry,
            manifest_hash: String::new(),
        };
        self.store
            .write_manifest(&m)
            .map_err(|e| StageError::failed(e.to_string()))?;
        Ok(m)
    }

    /// The stage's own computation in a pool of `job.threads` threads, a
    /// panic turned into the instance's failure. Returns its summary, the
    /// keys of its dynamic instances and its telemetry.
    #[allow(clippy::type_complexity)]
    fn run_stage(
        &self,
        decl: &StageDecl,
        job: &Job<'_>,
        inputs: BTreeMap<String, Vec<InputRef>>,
        scratch: &Path,
    ) -> Result<
        (
            serde_json::Map<String, Json>,
            Vec<String>,
            serde_json::Map<String, Json>,
        ),
        StageError,
    > {
        let (id, uses) = (job.id, job.uses);
        let imp = self
            .catalogue
            .implementation(decl)
            .ok_or_else(|| StageError::bad(format!("stage type `{uses}` has no implementation")))?;
        let bar = self.ui.stage_bar(id);
        let progress =
            move |done: u64, total: u64, msg: &str, pace| bar.update(done, total, msg, pace);
        let ctx = StageContext {
            instance: id.to_string(),
            stage: uses.to_string(),
            version: decl.version,
            key: job.key.clone(),
            params: job.params.map(),
            inputs,
            input_hashes: &job.hashes,
            out_dir: scratch.to_path_buf(),
            progress: &progress,
            runner: self,
            base_dir: &self.base_dir,
            children: Mutex::new(Vec::new()),
            threads: job.threads,
            telemetry: Mutex::new(serde_json::Map::new()),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(job.threads.max(1))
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
        self.ui.finish_stage(id);
        let summary = result?;
        Ok((summary, into_inner(ctx.children), into_inner(ctx.telemetry)))
    }

    /// Move the stage's outputs from its scratch directory into `objects/`.
    fn publish_outputs(
        &self,
        decl: &StageDecl,
        id: &str,
        scratch: &Path,
    ) -> Result<BTreeMap<String, OutputRecord>, StageError> {
        let mut outputs = BTreeMap::new();
        for (name, od) in &decl.outputs {
            let f = scratch.join(format!("{name}.{}", od.format));
            if !f.exists() {
                if od.optional {
                    continue;
                }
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
        Ok(outputs)
    }

    /// The job spec of an instance (for a worker process).
    pub fn job_spec(&self, job: &Job<'_>) -> JobSpec {
        let decl = self.catalogue.get(job.uses).expect("declared stage type");
        let embedded = super::catalogue::EMBEDDED
            .iter()
            .any(|(f, _)| *f == decl.file);
        let inputs = job
            .inputs
            .iter()
            .map(|(k, v)| {
                let refs = v
                    .iter()
                    .map(|r| {
                        (
                            r.key.clone(),
                            r.id.clone(),
                            r.outputs.keys().cloned().collect(),
                        )
                    })
                    .collect();
                (k.clone(), refs)
            })
            .collect();
        JobSpec {
            key: job.key.clone(),
            id: job.id.to_string(),
            uses: job.uses.to_string(),
            pipeline: self.pipeline.clone(),
            params: job.params.to_map(),
            inputs,
            hashes: job.hashes.clone(),
            input_keys: job.input_keys.clone(),
            local_stage: (!embedded).then(|| decl.source.clone()),
            threads: job.threads,
            base_dir: std::fs::canonicalize(&self.base_dir)
                .unwrap_or_else(|_| self.base_dir.clone())
                .display()
                .to_string(),
        }
    }

    /// Run a job spec in this process (the worker side of `exec-instance`).
    pub fn execute_job(&self, spec: &JobSpec) -> Result<Manifest, StageError> {
        use super::stage::DynamicRunner;
        if let Ok(Some(m)) = self.cached(&spec.key) {
            return Ok(m);
        }
        let mut inputs = BTreeMap::new();
        for (name, list) in &spec.inputs {
            let mut refs = Vec::new();
            for (key, id, outs) in list {
                let mut r = self.instance(key)?;
                r.id = id.clone();
                r.outputs.retain(|o, _| outs.contains(o));
                refs.push(r);
            }
            inputs.insert(name.clone(), refs);
        }
        self.execute(Job {
            id: &spec.id,
            uses: &spec.uses,
            params: &Params::whole(spec.params.clone()),
            inputs,
            hashes: spec.hashes.clone(),
            input_keys: spec.input_keys.clone(),
            key: spec.key.clone(),
            threads: spec.threads,
        })
    }
}
