//! The interface between the engine and a stage implementation.
//!
//! A stage reads typed parameters and input artifacts from a
//! [`StageContext`], calls the pure physics modules, and writes its outputs
//! through the context (which stamps provenance into every file). It never
//! sees store paths other than its inputs and its scratch directory.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::pipeline::params::Params;
use serde::de::DeserializeOwned;
use serde_json::Value as Json;

use crate::artifact::{read_parquet, write_parquet, Table};

/// Why a stage failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum StageError {
    /// The user's input is wrong (exit code 2): names the parameter, input
    /// or file and what was expected.
    #[error("{0}")]
    BadInput(String),
    /// The computation failed (exit code 1).
    #[error("{0}")]
    Failed(String),
}

impl StageError {
    pub fn bad(msg: impl Into<String>) -> Self {
        StageError::BadInput(msg.into())
    }
    pub fn failed(msg: impl Into<String>) -> Self {
        StageError::Failed(msg.into())
    }
}

impl From<crate::artifact::TableError> for StageError {
    fn from(e: crate::artifact::TableError) -> Self {
        StageError::Failed(e.to_string())
    }
}

/// One upstream instance as seen by a consumer.
#[derive(Debug, Clone, Default)]
pub struct InputRef {
    /// Instance id in the pipeline (`pack[3]`), or `dynamic` for dynamic instances.
    pub id: String,
    pub stage: String,
    pub key: String,
    /// Output name -> file in the store (only the selected output when the
    /// spec named one).
    pub outputs: BTreeMap<String, PathBuf>,
    pub params: serde_json::Map<String, Json>,
    pub summary: serde_json::Map<String, Json>,
    /// Input name -> keys of the instances this one consumed.
    pub input_keys: BTreeMap<String, Vec<String>>,
}

impl InputRef {
    pub fn output(&self, name: &str) -> Result<&Path, StageError> {
        self.outputs.get(name).map(PathBuf::as_path).ok_or_else(|| {
            StageError::bad(format!(
                "input `{}` ({}) has no output `{name}` selected (available: {})",
                self.id,
                self.stage,
                self.outputs.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })
    }
    pub fn table(&self, name: &str) -> Result<Table, StageError> {
        Ok(read_parquet(self.output(name)?)?.0)
    }
    /// This input's summary as the typed struct a consumer reads (the
    /// structs are in `crate::stages::summaries`): a missing or mistyped key
    /// is a bad-input error naming the input, its stage type and the key.
    pub fn summary_as<T: serde::de::DeserializeOwned>(&self) -> Result<T, StageError> {
        T::deserialize(Json::Object(self.summary.clone())).map_err(|e| {
            StageError::bad(format!(
                "input `{}` ({}): its summary is not what this stage reads: {e}",
                self.id, self.stage
            ))
        })
    }
    pub fn summary_f64(&self, key: &str) -> Option<f64> {
        self.summary.get(key).and_then(Json::as_f64)
    }
    /// A count in this input's summary (steps, runs); 0 when absent.
    pub fn summary_count(&self, key: &str) -> u64 {
        self.summary.get(key).and_then(Json::as_u64).unwrap_or(0)
    }
}

/// Runs another stage type's instance on behalf of a stage (the G_f root
/// finder asks for one fracture run per candidate). Cached and recorded like
/// any declared instance.
pub trait DynamicRunner: Sync {
    fn run_dynamic(
        &self,
        uses: &str,
        params: serde_json::Map<String, Json>,
        inputs: BTreeMap<String, Vec<InputRef>>,
    ) -> Result<(InputRef, bool), StageError>;
    /// A finished instance by key (e.g. an input's own input).
    fn instance(&self, key: &str) -> Result<InputRef, StageError>;
}

/// What a progress position measures, which decides what a bar may promise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// Steps of uneven cost (phases, calibration evaluations): the bar
    /// shows the count and the time elapsed, no estimate of the time left.
    Steps,
    /// A quantity that grows at a steady rate (strain towards its limit at
    /// a constant platen speed): the bar also estimates the time left.
    Steady,
}

/// Progress sink: (done, total, message, pace).
pub type Progress<'a> = &'a (dyn Fn(u64, u64, &str, Pace) + Sync);

pub struct StageContext<'a> {
    pub instance: String,
    pub stage: String,
    pub version: u32,
    pub key: String,
    pub params: &'a serde_json::Map<String, Json>,
    pub inputs: BTreeMap<String, Vec<InputRef>>,
    pub input_hashes: &'a BTreeMap<String, Vec<String>>,
    pub out_dir: PathBuf,
    pub progress: Progress<'a>,
    pub runner: &'a dyn DynamicRunner,
    /// Relative `path` parameters are resolved against this directory.
    pub base_dir: &'a Path,
    /// Keys of dynamic instances run so far.
    pub children: std::sync::Mutex<Vec<String>>,
    /// Threads the stage may use (its rayon pool's size).
    pub threads: usize,
    /// What the stage measured about this run (times, cache hits of its
    /// dynamic instances): recorded in the manifest only, never in an
    /// artifact or the summary, which must be a pure function of the key.
    pub telemetry: std::sync::Mutex<serde_json::Map<String, Json>>,
}

impl StageContext<'_> {
    /// The typed parameters (unknown keys were rejected by the spec check;
    /// this also rejects them for dynamic instances).
    pub fn typed<T: DeserializeOwned>(&self) -> Result<T, StageError> {
        typed_params(&self.stage, self.params)
    }

    /// A `path` parameter's file, resolved against the pipeline's directory.
    pub fn path(&self, p: &str) -> PathBuf {
        self.base_dir.join(p)
    }

    pub fn input(&self, name: &str) -> Result<&InputRef, StageError> {
        self.inputs
            .get(name)
            .and_then(|v| v.first())
            .ok_or_else(|| {
                StageError::bad(format!("stage `{}` needs input `{name}`", self.instance))
            })
    }

    pub fn input_opt(&self, name: &str) -> Option<&InputRef> {
        self.inputs.get(name).and_then(|v| v.first())
    }

    pub fn inputs_all(&self, name: &str) -> &[InputRef] {
        self.inputs.get(name).map(Vec::as_slice).unwrap_or(&[])
    }

    /// Provenance stamped into every artifact: only what determines content.
    pub fn provenance(&self, output: &str) -> Vec<(String, String)> {
        vec![
            ("bpmcal.stage".into(), self.stage.clone()),
            ("bpmcal.stage_version".into(), self.version.to_string()),
            ("bpmcal.key".into(), self.key.clone()),
            ("bpmcal.output".into(), output.to_string()),
            (
                "bpmcal.params".into(),
                crate::pipeline::key::canonical(&Json::Object(self.params.clone())),
            ),
            (
                "bpmcal.inputs".into(),
                serde_json::to_string(self.input_hashes).expect("input hashes serialise"),
            ),
        ]
    }

    /// Write output `name` as Parquet into the scratch directory.
    pub fn write_table(&self, name: &str, table: &Table) -> Result<(), StageError> {
        let p = self.out_dir.join(format!("{name}.parquet"));
        write_parquet(&p, table, &self.provenance(name))?;
        // The data's own hash, for downstream keys (early cutoff).
        let c = self.out_dir.join(format!("{name}.parquet.content"));
        std::fs::write(&c, table.content_hash())
            .map_err(|e| StageError::failed(format!("{}: {e}", c.display())))
    }

    /// The content hash of this instance's own inputs (data hashes).
    pub fn input_hashes(&self) -> &BTreeMap<String, Vec<String>> {
        self.input_hashes
    }

    /// Write a non-Parquet output (VTK, PNG, SVG, Markdown) into scratch.
    pub fn write_bytes(&self, name: &str, format: &str, bytes: &[u8]) -> Result<(), StageError> {
        let p = self.out_dir.join(format!("{name}.{format}"));
        std::fs::write(&p, bytes).map_err(|e| StageError::failed(format!("{}: {e}", p.display())))
    }

    /// Path where a renderer may write output `name` (e.g. a figure).
    pub fn output_path(&self, name: &str, format: &str) -> PathBuf {
        self.out_dir.join(format!("{name}.{format}"))
    }

    /// Record run-dependent information (see [`StageContext::telemetry`]).
    pub fn record_telemetry(&self, key: &str, value: Json) {
        self.telemetry
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(key.to_string(), value);
    }

    /// Progress in steps of uneven cost (see [`Pace::Steps`]).
    pub fn progress(&self, done: u64, total: u64, msg: &str) {
        (self.progress)(done, total, msg, Pace::Steps)
    }

    /// Progress in a quantity that grows at a steady rate (see
    /// [`Pace::Steady`]).
    pub fn progress_steady(&self, done: u64, total: u64, msg: &str) {
        (self.progress)(done, total, msg, Pace::Steady)
    }

    /// A finished instance by key, e.g. the packing behind an elastic input.
    pub fn instance(&self, key: &str) -> Result<InputRef, StageError> {
        self.runner.instance(key)
    }

    pub fn run_dynamic(
        &self,
        uses: &str,
        params: serde_json::Map<String, Json>,
        inputs: BTreeMap<String, Vec<InputRef>>,
    ) -> Result<(InputRef, bool), StageError> {
        let (r, ran) = self.runner.run_dynamic(uses, params, inputs)?;
        self.children.lock().unwrap().push(r.key.clone());
        Ok((r, ran))
    }
}

/// Resolved parameters as a whole map ([`serde_json::Map`], what a running
/// stage sees) or as a plan's shared view ([`Params`], what validation sees).
pub trait ParamSet {
    /// The parameters deserialised into `T`.
    fn typed<T: DeserializeOwned>(&self) -> Result<T, serde_json::Error>;
    /// The value of parameter `key`.
    fn get(&self, key: &str) -> Option<&Json>;
}

impl ParamSet for serde_json::Map<String, Json> {
    fn typed<T: DeserializeOwned>(&self) -> Result<T, serde_json::Error> {
        T::deserialize(self)
    }
    fn get(&self, key: &str) -> Option<&Json> {
        serde_json::Map::get(self, key)
    }
}

impl ParamSet for Params {
    fn typed<T: DeserializeOwned>(&self) -> Result<T, serde_json::Error> {
        T::deserialize(self.deserializer())
    }
    fn get(&self, key: &str) -> Option<&Json> {
        Params::get(self, key)
    }
}

/// Deserialize resolved parameters into a stage's typed struct
/// (`#[serde(deny_unknown_fields)]`).
pub fn typed_params<T: DeserializeOwned>(
    stage: &str,
    params: &(impl ParamSet + ?Sized),
) -> Result<T, StageError> {
    // deserialised from the borrowed map or the shared view: no copy of the
    // parameters (every instance of a 10⁶-member sweep is validated)
    params
        .typed()
        .map_err(|e| StageError::bad(format!("stage type `{stage}`: parameters: {e}")))
}

/// A stage implementation.
pub trait Stage: Sync {
    /// Cross-parameter checks run before anything executes (exit 2).
    fn validate(&self, params: &Params) -> Result<(), StageError>;
    /// Checks against the planned upstream instances (e.g. that an α fit
    /// was made with this stage's material), run before anything executes.
    fn validate_plan(
        &self,
        _plan: &crate::pipeline::spec::Plan,
        _inst: usize,
    ) -> Result<(), StageError> {
        Ok(())
    }
    /// Compute the outputs and return the summary.
    fn run(&self, ctx: &StageContext) -> Result<serde_json::Map<String, Json>, StageError>;
}
