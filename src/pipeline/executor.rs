//! Where a stage instance runs, behind one small trait: in this process
//! ([`Local`], the default) or as a SLURM batch job
//! ([`super::slurm::Slurm`]). The runner decides *what* runs (keys, cache,
//! order); an executor only turns a ready [`Job`] into its published
//! manifest, so a new place to run (another batch system, a test double)
//! is one more implementation, not a new branch in the scheduler.

use std::fmt;

use serde_json::Value as Json;

use super::execute::Job;
use super::runner::Runner;
use super::stage::StageError;
use super::store::Manifest;

/// Runs ready instances. `settings` is the stage's own `executor:` mapping
/// from the pipeline (checked when the pipeline was parsed).
pub trait Executor: fmt::Debug + Send + Sync {
    /// Instances in flight at once when `--jobs` is not given.
    fn default_jobs(&self) -> usize;
    /// What a dry run shows for `job`: the script this executor would
    /// submit, if it submits one.
    fn script(&self, runner: &Runner<'_>, job: &Job<'_>, settings: &Json) -> Option<String>;
    /// Run `job`; its manifest once its outputs are published in the store.
    fn run(
        &self,
        runner: &Runner<'_>,
        job: Job<'_>,
        settings: &Json,
    ) -> Result<Manifest, StageError>;
}

/// In this process, in the stage's own rayon pool (see `execute.rs`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Local;

impl Executor for Local {
    fn default_jobs(&self) -> usize {
        super::runner::default_jobs()
    }

    fn script(&self, _: &Runner<'_>, _: &Job<'_>, _: &Json) -> Option<String> {
        None
    }

    fn run(&self, runner: &Runner<'_>, job: Job<'_>, _: &Json) -> Result<Manifest, StageError> {
        runner.execute(job)
    }
}
