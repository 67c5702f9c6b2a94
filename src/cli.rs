//! The command line: a thin layer over [`crate::pipeline`].

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Parser, Subcommand, ValueEnum};
use serde_json::{json, Value as Json};

use crate::pipeline::catalogue::Catalogue;
use crate::pipeline::runner::{RunOptions, RunReport, Runner, Status};
use crate::pipeline::spec::{self, Plan};
use crate::pipeline::store::Store;

mod diff;
mod gc;
mod publish;
mod stages;
mod table;

pub use crate::pipeline::source::{base_dir, DEFAULT_PIPELINE};

#[derive(Parser, Debug)]
#[command(
    name = "bpmcal",
    version,
    about = "Calibrate bonded-particle models of brittle material (Li, Feng & Duan) as a cached pipeline"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DagFormat {
    Dot,
    Mermaid,
}

/// What `bpmcal export` writes.
#[derive(Debug, Clone, Copy, Default, ValueEnum)]
pub enum ExportFormat {
    /// Plain CSV with a header row.
    #[default]
    Csv,
    /// YADE's sphere text (`#format x_y_z_r`, z = 0), for `ymport.text`;
    /// needs columns x, y, r (a packing's `particles`).
    Yade,
    /// A YADE Python script: the disks of FILE (a packing's `particles`) as
    /// spheres and the bonds of `--stiffness` (an elastic run's
    /// `bond_forces`: i, j, kn, ks) as cohesive interactions with those
    /// stiffnesses.
    YadeScript,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a pipeline (the embedded default when PIPELINE is omitted).
    #[command(
        after_help = "Environment: BPMCAL_STORE (the store, default .bpmcal), BPMCAL_MEMORY_LIMIT (memory a run may plan for, e.g. 512G; default the physical memory), BPMCAL_MAX_INPUT_BYTES (largest file a path parameter may name, default 4G), RAYON_NUM_THREADS (threads)."
    )]
    Run(RunArgs),
    /// Worker side of the SLURM executor: run one instance by key.
    ExecInstance {
        /// The instance key (its job spec is STORE/jobs/KEY.json).
        key: String,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
    },
    /// List the stage types with their parameters and units.
    Stages {
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Show the summary of a stage's instances (from the store).
    Show {
        /// The pipeline file.
        pipeline: PathBuf,
        /// A stage name (all its instances) or an instance name.
        stage: String,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// Override a parameter, as for `run` (repeatable).
        #[arg(long = "set", value_name = "K=V")]
        set: Vec<String>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// One row per instance of a stage: varied parameters and inputs, and
    /// every scalar summary value (instances not run are listed as `not run`).
    Table {
        /// The pipeline file.
        pipeline: PathBuf,
        /// A stage name of the pipeline.
        stage: String,
        /// Output format (parquet needs --output).
        #[arg(long, value_enum, default_value = "csv")]
        format: table::TableFormat,
        /// Write to FILE (temporary file, then rename) instead of stdout.
        #[arg(long, value_name = "FILE")]
        output: Option<PathBuf>,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// Override a parameter, as for `run` (repeatable).
        #[arg(long = "set", value_name = "K=V")]
        set: Vec<String>,
    },
    /// Two instances side by side: parameters, inputs and summaries, the
    /// fields that differ marked with `*`.
    Diff {
        /// The pipeline file.
        pipeline: PathBuf,
        /// An instance name as in the plan (e.g. `pack[0]`).
        a: String,
        /// Another instance name.
        b: String,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// Override a parameter, as for `run` (repeatable).
        #[arg(long = "set", value_name = "K=V")]
        set: Vec<String>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Fresh / stale / missing state of every instance, with reasons.
    Status {
        /// The pipeline file (default: the embedded pipelines/default.yaml).
        pipeline: Option<PathBuf>,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// Override a parameter, as for `run` (repeatable).
        #[arg(long = "set", value_name = "K=V")]
        set: Vec<String>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// The provenance tree of an artifact back to its sources.
    Lineage {
        /// A Parquet artifact (in the store or a copy outside it).
        file: PathBuf,
        /// Every instance with all its parameters and inputs, dynamic
        /// instances in full (the default is a compact tree).
        #[arg(long)]
        full: bool,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// A one-page Markdown provenance statement of an artifact (lab data,
    /// packings, α, bond law, code and stage versions, every instance's key),
    /// to attach to a paper.
    Audit {
        /// A Parquet artifact (in the store or a copy outside it), as for
        /// `lineage`.
        artifact: PathBuf,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// Write to FILE (temporary file, then rename) instead of stdout.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// The pipeline's DAG as Graphviz dot or Mermaid.
    Dag {
        /// The pipeline file (default: the embedded pipelines/default.yaml).
        pipeline: Option<PathBuf>,
        /// Graphviz dot or Mermaid.
        #[arg(long, value_enum, default_value = "dot")]
        format: DagFormat,
    },
    /// Re-hash every stored artifact and name any that are corrupt.
    Verify {
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Run time against error for every stage and the engine's overhead;
    /// writes bench/REPORT.md (or --out).
    Bench {
        /// A few minutes instead of the full suite.
        #[arg(long)]
        quick: bool,
        /// Only these groups (repeatable).
        #[arg(long)]
        only: Vec<String>,
        /// The report file (plots go next to it).
        #[arg(long, default_value = "bench/REPORT.md")]
        out: PathBuf,
    },
    /// Regenerate the paper's figures (PNG and SVG) and REPORT.md from the
    /// pipeline's artifacts, running only what is not cached.
    Report {
        /// The pipeline file (default: the embedded pipelines/default.yaml).
        pipeline: Option<PathBuf>,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
        /// Output directory (default: report/ in the working directory).
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// Override a parameter, as for `run` (repeatable).
        #[arg(long = "set", value_name = "K=V")]
        set: Vec<String>,
    },
    /// Print a Parquet artifact as plain CSV (a header line, then the rows:
    /// what pandas' and polars' default readers expect).
    Export {
        /// A Parquet artifact.
        file: PathBuf,
        /// Only these columns, comma-separated.
        #[arg(long)]
        columns: Option<String>,
        /// Print the artifact's provenance first, as `# key = value` lines.
        #[arg(long)]
        provenance: bool,
        /// csv (default), yade (a sphere file for YADE's ymport.text) or
        /// yade-script (a YADE script of the bonded packing).
        #[arg(long, value_enum, default_value_t)]
        format: ExportFormat,
        /// With --format yade-script: the bond table with the stiffnesses
        /// (columns i, j, kn, ks in N/m; an elastic run's `bond_forces`).
        #[arg(long, value_name = "FILE")]
        stiffness: Option<PathBuf>,
    },
    /// Remove scratch directories and artifacts no instance refers to; with
    /// --keep, also every instance the named pipelines' current plans do not
    /// reference.
    Gc {
        /// Keep only what these pipelines' current plans reference (their
        /// instances, dynamic children and the children's inputs); remove
        /// every other manifest and then the unreferenced artifacts.
        #[arg(long, value_name = "PIPELINE", num_args = 1..)]
        keep: Vec<PathBuf>,
        /// List what would be removed and how many bytes; remove nothing.
        #[arg(long)]
        dry_run: bool,
        /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
        #[arg(long)]
        store: Option<PathBuf>,
    },
}

// The flags of `bpmcal run` (a plain comment: a doc comment here would
// replace the subcommand's help text).
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The pipeline file (default: the embedded pipelines/default.yaml).
    pub pipeline: Option<PathBuf>,
    /// Override a parameter: STAGE.PARAM=VALUE or SHARED=VALUE (repeatable).
    #[arg(long = "set", value_name = "K=V")]
    pub set: Vec<String>,
    /// Run only what these stages need (repeatable).
    #[arg(long = "target")]
    pub target: Vec<String>,
    /// Store directory (default: $BPMCAL_STORE, else .bpmcal).
    #[arg(long)]
    pub store: Option<PathBuf>,
    /// Independent instances run at once, 1 to 4096 (default: the core
    /// count; never more workers than instances to run).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=4096))]
    pub jobs: Option<u16>,
    /// Threads for stage work in total (default: $RAYON_NUM_THREADS, else
    /// the core count); recorded in each manifest, never in a key.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the plan (what would run, what is cached, and why) and run nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// One JSON document on stdout, no progress bars.
    #[arg(long)]
    pub json: bool,
    /// Refuse instead of waiting when another run holds the store.
    #[arg(long)]
    pub no_wait: bool,
    /// Rerun this stage's instances (a stage name or an instance id;
    /// repeatable) even when cached: the reason says "forced". Downstream
    /// instances rerun only if its output changed (early cutoff).
    #[arg(long = "force", value_name = "STAGE")]
    pub force: Vec<String>,
    /// After an instance fails, go on starting the instances that do not
    /// depend on it (the default). `--keep-going=false` starts nothing new
    /// after the first failure: running instances finish, the rest are
    /// reported `skipped` ("not started"). Instances downstream of a
    /// failure never run. The exit code is 1 (2 for bad input) either way.
    #[arg(long, value_name = "BOOL", num_args = 0..=1, require_equals = true, default_value_t = true, default_missing_value = "true", action = clap::ArgAction::Set)]
    pub keep_going: bool,
    /// Where instances run: local (default) or slurm (one sbatch job each).
    #[arg(long, default_value = "local")]
    pub executor: String,
    /// SLURM partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// SLURM time limit per job (sbatch syntax).
    #[arg(long)]
    pub time: Option<String>,
    /// SLURM CPUs per task (also the job's thread count).
    #[arg(long)]
    pub cpus_per_task: Option<usize>,
    /// After the run, copy every output of every instance that ran or was
    /// cached to DIR/INSTANCE/OUTPUT.FORMAT (temporary file, then rename).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// An error with its exit code.
pub struct Exit {
    pub code: i32,
    pub message: String,
}

fn bad(message: impl Into<String>) -> Exit {
    Exit {
        code: 2,
        message: message.into(),
    }
}

fn failed(message: impl Into<String>) -> Exit {
    Exit {
        code: 1,
        message: message.into(),
    }
}

/// Load a pipeline (or the embedded default) with overrides.
pub fn load_plan(path: Option<&Path>, set: &[String], catalogue: &Catalogue) -> Result<Plan, Exit> {
    let (file, text) = match path {
        Some(p) => {
            let text = crate::pipeline::limits::read_input_text(p).map_err(bad)?;
            (p.display().to_string(), text)
        }
        None => (
            DEFAULT_PIPELINE.0.to_string(),
            DEFAULT_PIPELINE.1.to_string(),
        ),
    };
    let mut overrides = Vec::new();
    for s in set {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| bad(format!("--set {s}: expected STAGE.PARAM=VALUE")))?;
        overrides.push((k.trim().to_string(), spec::parse_override(v.trim())));
    }
    spec::parse(&file, &text, catalogue, &overrides).map_err(|e| bad(e.to_string()))
}

fn open_store(flag: Option<&Path>) -> Result<Store, Exit> {
    let root = Store::default_root(flag).map_err(|e| bad(e.to_string()))?;
    Store::open(&root).map_err(|e| bad(format!("store {}: {e}", root.display())))
}

pub fn report_json(r: &RunReport) -> Json {
    json!({ "pipeline": r.pipeline, "wall_s": r.wall_s, "stages": r.stages })
}

fn print_run(r: &RunReport, dry: bool) {
    // One buffered writer: stdout is line-buffered, and a 10⁵-instance
    // report would otherwise be 10⁵ write calls.
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut k = 0;
    while k < r.stages.len() {
        let s = &r.stages[k];
        // Skipped instances of one declared stage collapse into one line.
        if s.status == Status::Skipped {
            let n = r.stages[k..]
                .iter()
                .take_while(|t| t.status == Status::Skipped && t.name == s.name)
                .count();
            let label = if n > 1 {
                format!("{} ×{n}", s.name)
            } else {
                s.instance.clone()
            };
            let _ = writeln!(
                out,
                "{:<10} {:<28} -  ({})",
                "skipped",
                label,
                s.reason.as_deref().unwrap_or("")
            );
            k += n;
            continue;
        }
        let status = match s.status {
            Status::Ran => "ran",
            Status::Cached => "cached",
            Status::Skipped => "skipped",
            Status::WouldRun => "would run",
            Status::Failed => "FAILED",
        };
        let key = s.key.as_deref().map(|k| &k[..12]).unwrap_or("-");
        let why = s
            .reason
            .as_deref()
            .map(|r| format!("  ({r})"))
            .unwrap_or_default();
        let wall = if s.status == Status::Ran {
            format!(" {:>8.2}s", s.wall_s)
        } else {
            String::new()
        };
        let _ = writeln!(out, "{:<10} {:<28} {key}{wall}{why}", status, s.instance);
        k += 1;
    }
    let verb = if dry { "plan" } else { "done" };
    let _ = writeln!(
        out,
        "{verb}: {} ran, {} cached, {} skipped, {} would run, {} failed in {:.3} s",
        r.count(Status::Ran),
        r.count(Status::Cached),
        r.count(Status::Skipped),
        r.count(Status::WouldRun),
        r.count(Status::Failed),
        r.wall_s
    );
}

/// After a run: `--out DIR` and the plan's `publish:` entries (both only
/// for instances that ran or were cached).
fn publish_results(
    plan: &Plan,
    report: &RunReport,
    pipeline: Option<&Path>,
    out: Option<&Path>,
    json: bool,
) -> Result<(), Exit> {
    let mut copies = publish::publish_copies(plan, report, &base_dir(pipeline))?;
    if let Some(dir) = out {
        copies.extend(publish::out_copies(report, dir));
    }
    publish::perform(&copies, json)
}

pub fn main_with(cli: Cli) -> Result<(), Exit> {
    let catalogue = crate::stages::catalogue();
    match cli.command {
        Command::Run(args) => cmd_run(args, &catalogue),
        Command::ExecInstance { key, store } => {
            cmd_exec_instance(&key, store.as_deref(), &catalogue)
        }
        Command::Stages { json } => {
            cmd_stages(json, &catalogue);
            Ok(())
        }
        Command::Show {
            pipeline,
            stage,
            store,
            set,
            json,
        } => cmd_show(&pipeline, &stage, store.as_deref(), &set, json, &catalogue),
        Command::Table {
            pipeline,
            stage,
            format,
            output,
            store,
            set,
        } => cmd_table(
            &pipeline,
            &stage,
            format,
            output.as_deref(),
            store.as_deref(),
            &set,
            &catalogue,
        ),
        Command::Diff {
            pipeline,
            a,
            b,
            store,
            set,
            json,
        } => cmd_diff(
            &pipeline,
            (&a, &b),
            store.as_deref(),
            &set,
            json,
            &catalogue,
        ),
        Command::Status {
            pipeline,
            store,
            set,
            json,
        } => cmd_status(
            pipeline.as_deref(),
            store.as_deref(),
            &set,
            json,
            &catalogue,
        ),
        Command::Lineage {
            file,
            store,
            json,
            full,
        } => cmd_lineage(&file, store.as_deref(), json, full, &catalogue),
        Command::Audit {
            artifact,
            store,
            out,
        } => cmd_audit(&artifact, store.as_deref(), out.as_deref(), &catalogue),
        Command::Dag { pipeline, format } => cmd_dag(pipeline.as_deref(), format, &catalogue),
        Command::Verify { store, json } => cmd_verify(store.as_deref(), json),
        Command::Bench { quick, only, out } => cmd_bench(quick, &only, &out),
        Command::Report {
            pipeline,
            store,
            out,
            set,
        } => cmd_report(
            pipeline.as_deref(),
            store.as_deref(),
            &out,
            &set,
            &catalogue,
        ),
        Command::Export {
            file,
            columns,
            provenance,
            format,
            stiffness,
        } => cmd_export(&ExportArgs {
            file: &file,
            columns: columns.as_deref(),
            provenance,
            format,
            stiffness: stiffness.as_deref(),
        }),
        Command::Gc {
            store,
            keep,
            dry_run,
        } => cmd_gc(store.as_deref(), &keep, dry_run, &catalogue),
    }
}

/// `bpmcal run`: plan, run, print, publish, and exit by the first failure.
fn cmd_run(a: RunArgs, catalogue: &Catalogue) -> Result<(), Exit> {
    let executor = run_executor(&a)?;
    let plan = load_plan(a.pipeline.as_deref(), &a.set, catalogue)?;
    let store = open_store(a.store.as_deref())?;
    let show_progress = !a.json && std::io::stdout().is_terminal();
    let mut engine = Runner::new(&plan.catalogue, &store, &plan.name, show_progress);
    engine.base_dir = base_dir(a.pipeline.as_deref());
    if !a.json && !show_progress {
        engine.set_progress(crate::pipeline::progress::ProgressMode::Lines);
    }
    if let Some(n) = a.threads {
        if n == 0 {
            return Err(bad("--threads 0: expected at least 1".to_string()));
        }
        engine.set_threads(n);
    }
    let opts = run_options(&a, executor, show_progress);
    let report = engine.run(&plan, &opts).map_err(|e| match e {
        crate::pipeline::runner::RunError::BadInput(m) => bad(m),
        other => failed(other.to_string()),
    })?;
    print_run_report(&report, a.json, a.dry_run);
    if !a.dry_run {
        publish_results(
            &plan,
            &report,
            a.pipeline.as_deref(),
            a.out.as_deref(),
            a.json,
        )?;
    }
    let exit = first_failure_exit(&report);
    // The plan and the report of a 10⁵-instance run are millions of small
    // allocations, and the process is about to exit: the OS takes them back
    // faster than freeing them one by one.
    drop(engine);
    std::mem::forget(report);
    std::mem::forget(plan);
    exit
}

/// The executor `--executor` names, with the SLURM flags.
fn run_executor(a: &RunArgs) -> Result<Arc<dyn crate::pipeline::runner::Executor>, Exit> {
    match a.executor.as_str() {
        "local" => Ok(Arc::new(crate::pipeline::runner::Local)),
        "slurm" => Ok(Arc::new(crate::pipeline::slurm::Slurm(
            crate::pipeline::slurm::SlurmOptions {
                partition: a.partition.clone(),
                time: a.time.clone(),
                cpus_per_task: a.cpus_per_task,
                ..Default::default()
            },
        ))),
        other => Err(bad(format!("--executor {other}: expected local or slurm"))),
    }
}

/// The engine's options from the flags (`--jobs` defaults to the
/// executor's own: the core count here, 64 SLURM jobs).
fn run_options(
    a: &RunArgs,
    executor: Arc<dyn crate::pipeline::runner::Executor>,
    show_progress: bool,
) -> RunOptions {
    RunOptions {
        jobs: a.jobs.map_or_else(|| executor.default_jobs(), usize::from),
        targets: a.target.clone(),
        dry_run: a.dry_run,
        show_progress,
        wait_lock: !a.no_wait,
        executor,
        force: a.force.clone(),
        keep_going: a.keep_going,
        // Text output shows no summaries: cached instances are then
        // reported from the `last/` index, their manifests unread.
        summaries: a.json,
    }
}

/// The run's report on stdout: one JSON document, or the lines and any
/// sbatch scripts.
fn print_run_report(report: &RunReport, json: bool, dry_run: bool) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report_json(report)).unwrap()
        );
    } else {
        print_run(report, dry_run);
        for s in &report.stages {
            if let Some(script) = &s.script {
                println!("\n# sbatch script for {}:\n{script}", s.instance);
            }
        }
    }
}

/// Exit 2 when the first failed instance had bad input, 1 for another
/// failure, 0 when nothing failed.
fn first_failure_exit(report: &RunReport) -> Result<(), Exit> {
    if let Some(f) = report.first_failure() {
        let reason = f.reason.clone().unwrap_or_default();
        return Err(Exit {
            code: f.failure.map_or(1, |k| k.exit_code()),
            message: format!("stage `{}` ({}) failed: {reason}", f.instance, f.uses),
        });
    }
    Ok(())
}

/// `bpmcal exec-instance`: run one instance from its job spec in the store.
fn cmd_exec_instance(key: &str, store: Option<&Path>, catalogue: &Catalogue) -> Result<(), Exit> {
    let store = open_store(store)?;
    let p = store.root.join("jobs").join(format!("{key}.json"));
    let bytes = std::fs::read(&p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
    let job: crate::pipeline::runner::JobSpec =
        serde_json::from_slice(&bytes).map_err(|e| bad(format!("{}: {e}", p.display())))?;
    let mut cat = catalogue.clone();
    if let Some(src) = &job.local_stage {
        let local = Catalogue::parse(&[("job spec", src.as_str())]).map_err(bad)?;
        cat.stages.extend(local.stages);
    }
    let mut engine = Runner::new(&cat, &store, &job.pipeline, false);
    engine.base_dir = PathBuf::from(&job.base_dir);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(job.threads.max(1))
        .build()
        .map_err(|e| failed(e.to_string()))?;
    let m = pool
        .install(|| engine.execute_job(&job))
        .map_err(|e| match e {
            crate::pipeline::stage::StageError::BadInput(m) => bad(m),
            crate::pipeline::stage::StageError::Failed(m) => failed(m),
        })?;
    println!(
        "{} {} published {} outputs",
        m.instance,
        m.key,
        m.outputs.len()
    );
    Ok(())
}

/// `bpmcal stages`: the catalogue as text or JSON.
fn cmd_stages(json: bool, catalogue: &Catalogue) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&stages::to_json(catalogue)).unwrap()
        );
    } else {
        print!("{}", stages::to_text(catalogue));
    }
}

/// `bpmcal show`: the stored summaries and outputs of a stage's instances.
fn cmd_show(
    pipeline: &Path,
    stage: &str,
    store: Option<&Path>,
    set: &[String],
    json: bool,
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let plan = load_plan(Some(pipeline), set, catalogue)?;
    let store = open_store(store)?;
    let mut engine = Runner::new(&plan.catalogue, &store, &plan.name, false);
    engine.base_dir = base_dir(Some(pipeline));
    let opts = RunOptions {
        dry_run: true,
        targets: vec![stage.to_string()],
        ..RunOptions::default()
    };
    let r = engine.run(&plan, &opts).map_err(|e| bad(e.to_string()))?;
    let rows: Vec<_> = r
        .stages
        .iter()
        .filter(|s| s.name == stage || s.instance == stage)
        .collect();
    if rows.iter().any(|s| s.status != Status::Cached) {
        let missing: Vec<&str> = rows
            .iter()
            .filter(|s| s.status != Status::Cached)
            .map(|s| s.instance.as_str())
            .collect();
        return Err(failed(format!(
            "no stored result for {} (run `bpmcal run {}` first)",
            missing.join(", "),
            pipeline.display()
        )));
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&json!(rows)).unwrap());
    } else {
        for s in rows {
            println!(
                "{} ({}) key {}",
                s.instance,
                s.uses,
                s.key.as_deref().unwrap_or("-")
            );
            for (k, v) in &s.summary {
                println!("  {k}: {v}");
            }
            for (k, v) in &s.outputs {
                println!("  output {k}: {v}");
            }
        }
    }
    Ok(())
}

/// `bpmcal table`: one row per instance of a stage, and a note on stderr
/// about the instances not run.
fn cmd_table(
    pipeline: &Path,
    stage: &str,
    format: table::TableFormat,
    output: Option<&Path>,
    store: Option<&Path>,
    set: &[String],
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let state = table::PlanState::load(pipeline, set, store, vec![stage.to_string()], catalogue)?;
    let grid = table::build(&state, stage)?;
    let not_run = grid
        .rows
        .iter()
        .filter(|r| r[1] == Json::String("not run".into()))
        .count();
    let provenance = vec![
        ("bpmcal.table.pipeline".to_string(), state.plan.file.clone()),
        ("bpmcal.table.stage".to_string(), stage.to_string()),
    ];
    table::emit(&grid, format, output, &provenance)?;
    if not_run > 0 {
        eprintln!(
            "bpmcal: {not_run} of {} instances of `{stage}` not run (`bpmcal run {}` computes them)",
            grid.rows.len(),
            pipeline.display()
        );
    }
    Ok(())
}

/// `bpmcal diff`: two instances side by side.
fn cmd_diff(
    pipeline: &Path,
    (a, b): (&str, &str),
    store: Option<&Path>,
    set: &[String],
    json: bool,
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let state = table::PlanState::load(pipeline, set, store, vec![], catalogue)?;
    let rows = diff::compare(&state, a, b)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&diff::to_json(a, b, &rows)).unwrap()
        );
    } else {
        print!("{}", diff::to_text(a, b, &rows));
    }
    Ok(())
}

/// `bpmcal status`: fresh / stale / missing for every instance.
fn cmd_status(
    pipeline: Option<&Path>,
    store: Option<&Path>,
    set: &[String],
    json: bool,
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let plan = load_plan(pipeline, set, catalogue)?;
    let store = open_store(store)?;
    let mut engine = Runner::new(&plan.catalogue, &store, &plan.name, false);
    engine.base_dir = base_dir(pipeline);
    let opts = RunOptions {
        dry_run: true,
        ..RunOptions::default()
    };
    let r = engine.run(&plan, &opts).map_err(|e| bad(e.to_string()))?;
    let last = crate::pipeline::last_index::LastIndex::load(&store, &plan.name);
    let rows: Vec<Json> = r
        .stages
        .iter()
        .map(|s| {
            let state = match (s.status, last.key(&s.instance)) {
                (Status::Cached, _) => "fresh",
                (_, Some(_)) => "stale",
                _ => "missing",
            };
            json!({"instance": s.instance, "uses": s.uses, "state": state, "key": s.key, "reason": s.reason})
        })
        .collect();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"pipeline": plan.name, "stages": rows})).unwrap()
        );
    } else {
        for row in rows {
            println!(
                "{:<8} {:<28} {}",
                row["state"].as_str().unwrap(),
                row["instance"].as_str().unwrap(),
                row["reason"].as_str().unwrap_or("")
            );
        }
    }
    Ok(())
}

/// `bpmcal lineage`: an artifact's provenance tree.
fn cmd_lineage(
    file: &Path,
    store: Option<&Path>,
    json: bool,
    full: bool,
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let store = open_store(store)?;
    let tree = crate::pipeline::lineage::lineage(&store, file).map_err(bad)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&tree).unwrap());
    } else if full {
        crate::pipeline::lineage::print_tree(&tree, 0);
    } else {
        print!(
            "{}",
            crate::pipeline::lineage::compact_tree(&tree, catalogue)
        );
    }
    Ok(())
}

/// `bpmcal audit`: the artifact's lineage as a Markdown provenance
/// statement, on stdout or written atomically to `out`.
fn cmd_audit(
    artifact: &Path,
    store: Option<&Path>,
    out: Option<&Path>,
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let store = open_store(store)?;
    let tree = crate::pipeline::lineage::lineage(&store, artifact).map_err(bad)?;
    let text = crate::pipeline::audit::statement(&tree, catalogue);
    match out {
        Some(path) => crate::pipeline::store::write_atomic(path, text.as_bytes())
            .map_err(|e| bad(format!("--out {}: {e}", path.display())))?,
        None => print!("{text}"),
    }
    Ok(())
}

/// `bpmcal dag`: the pipeline's DAG as dot or Mermaid.
fn cmd_dag(pipeline: Option<&Path>, format: DagFormat, catalogue: &Catalogue) -> Result<(), Exit> {
    let plan = load_plan(pipeline, &[], catalogue)?;
    print!(
        "{}",
        crate::pipeline::lineage::dag_text(&plan, matches!(format, DagFormat::Mermaid))
    );
    Ok(())
}

/// `bpmcal verify`: re-hash every stored artifact; exit 1 naming the
/// corrupt ones.
fn cmd_verify(store: Option<&Path>, json: bool) -> Result<(), Exit> {
    let store = open_store(store)?;
    let (ms, untrusted) = store.scan_manifests().map_err(|e| failed(e.to_string()))?;
    let mut bad_rows = Vec::new();
    let mut n = 0;
    for m in &ms {
        for (name, why) in store.outputs_intact(m) {
            bad_rows.push(json!({"instance": m.instance, "stage": m.stage, "key": m.key, "output": name, "problem": why}));
        }
        n += m.outputs.len();
    }
    let bad_manifests: Vec<Json> = untrusted
        .iter()
        .map(|b| json!({"manifest": b.path.display().to_string(), "problem": b.problem}))
        .collect();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"artifacts": n, "manifests": ms.len(), "corrupt": bad_rows, "corrupt_manifests": bad_manifests}))
                .unwrap()
        );
    } else {
        print_verify(&bad_manifests, &bad_rows, ms.len(), n);
    }
    if bad_rows.is_empty() && bad_manifests.is_empty() {
        Ok(())
    } else {
        Err(failed(format!(
            "{} corrupt manifest(s), {} corrupt artifact(s); `bpmcal run` recomputes them",
            bad_manifests.len(),
            bad_rows.len()
        )))
    }
}

/// `bpmcal verify`'s text: one line per corrupt manifest and artifact, then
/// the counts.
fn print_verify(bad_manifests: &[Json], bad_rows: &[Json], manifests: usize, artifacts: usize) {
    for b in bad_manifests {
        println!(
            "CORRUPT MANIFEST {}: {}",
            b["manifest"].as_str().unwrap(),
            b["problem"].as_str().unwrap()
        );
    }
    for b in bad_rows {
        println!(
            "CORRUPT {} ({}) output `{}`: {}",
            b["instance"].as_str().unwrap(),
            b["stage"].as_str().unwrap(),
            b["output"].as_str().unwrap(),
            b["problem"].as_str().unwrap()
        );
    }
    println!(
        "verified {} manifests and {artifacts} artifacts of {manifests} instances: {} corrupt manifests, {} corrupt artifacts",
        manifests + bad_manifests.len(),
        bad_manifests.len(),
        bad_rows.len()
    );
}

/// `bpmcal bench`: run the benchmarks and write their report.
fn cmd_bench(quick: bool, only: &[String], out: &Path) -> Result<(), Exit> {
    crate::bench::check_groups(only).map_err(bad)?;
    let dir = out
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&dir).map_err(|e| failed(format!("{}: {e}", dir.display())))?;
    let report = crate::bench::run_with_plots(quick, only, Some(&dir)).map_err(failed)?;
    if let Some(d) = out.parent() {
        std::fs::create_dir_all(d).map_err(|e| failed(format!("{}: {e}", d.display())))?;
    }
    crate::pipeline::store::write_atomic(out, report.as_bytes())
        .map_err(|e| failed(e.to_string()))?;
    print!("{report}");
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// `bpmcal report`: the paper's figures and REPORT.md under `out`.
fn cmd_report(
    pipeline: Option<&Path>,
    store: Option<&Path>,
    out: &Path,
    set: &[String],
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let plan = load_plan(pipeline, set, catalogue)?;
    let store = open_store(store)?;
    let show = std::io::stdout().is_terminal();
    let r = crate::report::run_with_base(
        &plan,
        &plan.catalogue,
        &store,
        out,
        &base_dir(pipeline),
        show,
    )
    .map_err(failed)?;
    println!(
        "report: {} instances ran, {} cached; wrote {} files under {}",
        r.ran,
        r.cached,
        r.files.len(),
        out.display()
    );
    for f in &r.files {
        println!("  {}", f.display());
    }
    Ok(())
}

/// What `bpmcal export` was asked for.
struct ExportArgs<'a> {
    file: &'a Path,
    columns: Option<&'a str>,
    provenance: bool,
    format: ExportFormat,
    stiffness: Option<&'a Path>,
}

/// `bpmcal export`: an artifact as CSV, or a packing for YADE.
fn cmd_export(a: &ExportArgs) -> Result<(), Exit> {
    let (t, md) = crate::artifact::read_parquet(a.file).map_err(|e| bad(e.to_string()))?;
    let name = a.file.display().to_string();
    let fmt = match a.format {
        ExportFormat::Csv => "csv",
        ExportFormat::Yade => "yade",
        ExportFormat::YadeScript => "yade-script",
    };
    if a.columns.is_some() && !matches!(a.format, ExportFormat::Csv) {
        return Err(bad(format!(
            "--columns does not apply to --format {fmt} (x, y, r are written)"
        )));
    }
    if a.stiffness.is_some() && !matches!(a.format, ExportFormat::YadeScript) {
        return Err(bad(format!(
            "--stiffness applies to --format yade-script only, not {fmt}"
        )));
    }
    match a.format {
        ExportFormat::Csv => export_csv(&t, &md, a),
        ExportFormat::Yade => {
            let (x, y, r) = disks(&t, &name, fmt)?;
            print!(
                "{}",
                crate::stages::point_file::yade_sphere_text(&x, &y, &r, artifact_key(&md))
            );
            Ok(())
        }
        ExportFormat::YadeScript => export_yade_script(&t, &md, &name, a.stiffness),
    }
}

/// The `bpmcal.key` of an artifact's metadata.
fn artifact_key(md: &[(String, String)]) -> Option<&str> {
    md.iter()
        .find(|(k, _)| k == "bpmcal.key")
        .map(|(_, v)| v.as_str())
}

/// Columns x, y, r (m) of a table of disks.
type Disks = (Vec<f64>, Vec<f64>, Vec<f64>);

fn disks(t: &crate::artifact::Table, name: &str, fmt: &str) -> Result<Disks, Exit> {
    let col = |c: &str| {
        t.f64s(name, c).map_err(|e| {
            bad(format!(
                "--format {fmt}: {e} (a table of disks with x, y, r in metres is required, as a packing's `particles`)"
            ))
        })
    };
    Ok((col("x")?, col("y")?, col("r")?))
}

/// `--format yade-script`: the disks of `t` and the bonds of `stiffness`.
fn export_yade_script(
    t: &crate::artifact::Table,
    md: &[(String, String)],
    name: &str,
    stiffness: Option<&Path>,
) -> Result<(), Exit> {
    use crate::stages::yade_script::{yade_script, ScriptProvenance, YadeBond};
    let (x, y, r) = disks(t, name, "yade-script")?;
    let sp = stiffness.ok_or_else(|| {
        bad("--format yade-script needs --stiffness FILE: the bonds with kn, ks (an elastic run's `bond_forces`)")
    })?;
    let (bt, bmd) = crate::artifact::read_parquet(sp).map_err(|e| bad(e.to_string()))?;
    let bname = sp.display().to_string();
    let need = |e: crate::artifact::TableError| {
        bad(format!(
            "--stiffness: {e} (columns i, j, kn, ks in N/m are required, as an elastic run's `bond_forces`)"
        ))
    };
    let (i, j) = (
        bt.u32s(&bname, "i").map_err(need)?,
        bt.u32s(&bname, "j").map_err(need)?,
    );
    let (kn, ks) = (
        bt.f64s(&bname, "kn").map_err(need)?,
        bt.f64s(&bname, "ks").map_err(need)?,
    );
    let bonds: Vec<YadeBond> = (0..i.len())
        .map(|k| YadeBond {
            i: i[k],
            j: j[k],
            kn: kn[k],
            ks: ks[k],
        })
        .collect();
    let prov = ScriptProvenance {
        packing_key: artifact_key(md),
        stiffness_key: artifact_key(&bmd),
    };
    let script = yade_script(&x, &y, &r, &bonds, prov).map_err(|e| bad(format!("{bname}: {e}")))?;
    print!("{script}");
    Ok(())
}

/// Plain CSV: a header row, then one row per table row.
fn export_csv(
    t: &crate::artifact::Table,
    md: &[(String, String)],
    a: &ExportArgs,
) -> Result<(), Exit> {
    let want: Vec<String> = match a.columns {
        Some(c) => c.split(',').map(|s| s.trim().to_string()).collect(),
        None => t.columns.iter().map(|(n, _)| n.clone()).collect(),
    };
    if a.provenance {
        for (k, v) in md {
            println!("# {k} = {v}");
        }
    }
    let cols: Vec<&crate::artifact::Column> = want
        .iter()
        .map(|n| {
            t.column(n)
                .ok_or_else(|| bad(format!("{}: no column `{n}`", a.file.display())))
        })
        .collect::<Result<_, _>>()?;
    println!("{}", want.join(","));
    use crate::artifact::Column as C;
    for r in 0..t.rows() {
        let row: Vec<String> = cols
            .iter()
            .map(|c| match c {
                C::F64(v) => format!("{:?}", v[r]),
                C::I64(v) => v[r].to_string(),
                C::U32(v) => v[r].to_string(),
                C::Bool(v) => v[r].to_string(),
                C::Str(v) => v[r].clone(),
            })
            .collect();
        println!("{}", row.join(","));
    }
    Ok(())
}

/// `bpmcal gc`: remove unreferenced artifacts, scratch directories and (with
/// `--keep`) the manifests the kept pipelines do not reference.
fn cmd_gc(
    store: Option<&Path>,
    keep: &[PathBuf],
    dry_run: bool,
    catalogue: &Catalogue,
) -> Result<(), Exit> {
    let root = Store::default_root(store).map_err(|e| bad(e.to_string()))?;
    // Never creates a store, and checks the layout before taking the
    // lock (which creates LOCK).
    let store = Store::open_existing(&root).map_err(|e| bad(e.to_string()))?;
    store.check_layout().map_err(|e| bad(e.to_string()))?;
    let keep_set = if keep.is_empty() {
        None
    } else {
        Some(gc::keep_set(&store, keep, catalogue)?)
    };
    let _lock = if dry_run {
        None
    } else {
        Some(store.lock(false).map_err(|e| failed(e.to_string()))?)
    };
    let r = store
        .gc_with(keep_set.as_ref(), dry_run)
        .map_err(|e| match e {
            crate::pipeline::store::StoreError::Layout { .. } => bad(e.to_string()),
            other => failed(other.to_string()),
        })?;
    for b in &r.untrusted {
        eprintln!(
            "bpmcal: warning: {}: {} (kept every object it mentions)",
            b.path.display(),
            b.problem
        );
    }
    if dry_run {
        print_gc_plan(&store, &r);
    } else {
        print_gc_done(&r, keep_set.is_some());
    }
    Ok(())
}

/// `bpmcal gc --dry-run`'s lines: what would be removed, then the counts.
fn print_gc_plan(store: &Store, r: &crate::pipeline::store::GcReport) {
    let rel = |p: &Path| {
        p.strip_prefix(&store.root)
            .unwrap_or(p)
            .display()
            .to_string()
    };
    for m in &r.removed_manifests {
        println!(
            "would remove {} {} ({} bytes)",
            rel(&m.path),
            m.what,
            m.bytes
        );
    }
    for o in &r.removed_objects {
        println!("would remove {} ({} bytes)", rel(&o.path), o.bytes);
    }
    println!(
        "would remove {} manifests, {} artifacts ({} bytes) and {} scratch directories",
        r.manifests, r.objects, r.bytes, r.scratch
    );
}

/// `bpmcal gc`'s lines: what was removed (the manifests only with `--keep`).
fn print_gc_done(r: &crate::pipeline::store::GcReport, kept: bool) {
    let sum = |v: &[crate::pipeline::store::GcItem]| -> u64 { v.iter().map(|i| i.bytes).sum() };
    if kept {
        println!(
            "removed {} manifests ({} bytes) the kept pipelines do not reference",
            r.manifests,
            sum(&r.removed_manifests)
        );
    }
    println!(
        "removed {} unreferenced artifacts ({} bytes) and {} scratch directories",
        r.objects,
        sum(&r.removed_objects),
        r.scratch
    );
}

pub fn main() -> i32 {
    let cli = Cli::parse();
    match main_with(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("bpmcal: error: {}", e.message);
            e.code
        }
    }
}
