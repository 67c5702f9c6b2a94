//! The runner hands every instance it decides to run to the executor of the
//! run's options, and only those: a test double behind the `Executor` trait
//! sees exactly the instances that run, none on a cached rerun, and its
//! failure becomes the instance's failure with its message.

use std::sync::{Arc, Mutex};

use bpmcal::pipeline::execute::Job;
use bpmcal::pipeline::runner::{Executor, Local, RunOptions, Runner, Status};
use bpmcal::pipeline::spec;
use bpmcal::pipeline::stage::StageError;
use bpmcal::pipeline::store::{Manifest, Store};
use serde_json::Value as Json;

const PIPELINE: &str = r#"
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, ny: 6, radius: 1.0e-3}
    sweep: {nx: [4, 6]}
  square:
    uses: packing
    with: {method: lattice, lattice: square, nx: 5, ny: 5, radius: 1.0e-3}
"#;

/// Runs locally and records the ids it was given; refuses `refuse`.
#[derive(Debug, Default)]
struct Recording {
    ran: Mutex<Vec<String>>,
    refuse: Option<&'static str>,
}

impl Executor for Recording {
    fn default_jobs(&self) -> usize {
        1
    }
    fn script(&self, _: &Runner<'_>, job: &Job<'_>, _: &Json) -> Option<String> {
        Some(format!("would run {}", job.id))
    }
    fn run(&self, runner: &Runner<'_>, job: Job<'_>, s: &Json) -> Result<Manifest, StageError> {
        self.ran.lock().unwrap().push(job.id.to_string());
        if self.refuse == Some(job.id) {
            return Err(StageError::failed(format!("{}: no node free", job.id)));
        }
        Local.run(runner, job, s)
    }
}

fn run(
    store: &Store,
    exec: Arc<Recording>,
    dry_run: bool,
) -> Vec<(String, Status, Option<String>)> {
    let catalogue = bpmcal::stages::catalogue();
    let plan = spec::parse("executor.yaml", PIPELINE, &catalogue, &[]).unwrap();
    let runner = Runner::new(&plan.catalogue, store, &plan.name, false);
    let opts = RunOptions {
        jobs: 1,
        dry_run,
        executor: exec,
        ..RunOptions::default()
    };
    let report = runner.run(&plan, &opts).unwrap();
    let mut v: Vec<_> = report
        .stages
        .iter()
        .map(|r| {
            (
                r.instance.clone(),
                r.status,
                r.script.clone().or(r.reason.clone()),
            )
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// The key `square` is run under (from a dry run).
fn square_key(store: &Store) -> String {
    let catalogue = bpmcal::stages::catalogue();
    let plan = spec::parse("executor.yaml", PIPELINE, &catalogue, &[]).unwrap();
    let runner = Runner::new(&plan.catalogue, store, &plan.name, false);
    let opts = RunOptions {
        dry_run: true,
        ..RunOptions::default()
    };
    let report = runner.run(&plan, &opts).unwrap();
    let r = report
        .stages
        .iter()
        .find(|r| r.instance == "square")
        .unwrap();
    assert_eq!(r.status, Status::WouldRun);
    r.key.clone().unwrap()
}

fn ids(e: &Recording) -> Vec<String> {
    let mut v = e.ran.lock().unwrap().clone();
    v.sort();
    v
}

#[test]
fn the_runner_runs_exactly_the_dirty_instances_on_the_given_executor() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("store")).unwrap();
    let first = Arc::new(Recording::default());
    let r = run(&store, first.clone(), false);
    assert_eq!(ids(&first).len(), 3, "{r:?}");
    assert!(r.iter().all(|(_, s, _)| *s == Status::Ran), "{r:?}");

    let again = Arc::new(Recording::default());
    let r = run(&store, again.clone(), false);
    assert!(
        ids(&again).is_empty(),
        "a cached rerun gave the executor {:?}",
        ids(&again)
    );
    assert!(r.iter().all(|(_, s, _)| *s == Status::Cached), "{r:?}");
}

#[test]
fn a_dry_run_asks_the_executor_for_its_script_and_runs_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("store")).unwrap();
    let e = Arc::new(Recording::default());
    let r = run(&store, e.clone(), true);
    assert!(ids(&e).is_empty());
    assert_eq!(r.len(), 3);
    for (id, status, script) in &r {
        assert_eq!(*status, Status::WouldRun, "{id}");
        assert_eq!(script.as_deref(), Some(format!("would run {id}").as_str()));
    }
}

#[test]
fn an_executor_failure_is_the_instance_failure_and_the_others_still_run() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("store")).unwrap();
    let e = Arc::new(Recording {
        refuse: Some("square"),
        ..Recording::default()
    });
    let r = run(&store, e.clone(), false);
    let square = r.iter().find(|(id, _, _)| id == "square").unwrap();
    assert_eq!(square.1, Status::Failed);
    assert!(
        square
            .2
            .as_deref()
            .unwrap()
            .contains("square: no node free"),
        "{r:?}"
    );
    assert_eq!(
        r.iter().filter(|(_, s, _)| *s == Status::Ran).count(),
        2,
        "{r:?}"
    );
    let key = square_key(&store);
    assert!(
        store.read_manifest(&key).unwrap().is_none(),
        "a failed job left a manifest"
    );
}
