//! `bpmcal table`: one row per instance of a stage in a pipeline's current
//! plan, as CSV, Parquet or Markdown.
//!
//! Columns, in order: `instance`, `status` (`done`, or `not run` when the
//! store holds no result for the instance's current key), `key`, then every
//! input whose upstream instances differ across the rows (named after the
//! input, holding the upstream instance ids), every parameter whose value
//! differs across the rows, and every scalar summary value (numbers, bools,
//! strings; declared keys first, in declaration order, then the others
//! alphabetically). A later column whose name is already taken gets a
//! `summary.` or `input.` prefix. Missing values (an instance not run, a
//! key one instance lacks) are empty cells.

use std::collections::BTreeSet;
use std::path::Path;

use serde_json::Value as Json;

use super::{bad, base_dir, load_plan, open_store, Exit};
use crate::artifact::{Column, Table};
use crate::pipeline::catalogue::Catalogue;
use crate::pipeline::runner::{InstanceReport, RunOptions, Runner, Status};
use crate::pipeline::spec::Plan;

/// A pipeline's plan with the state of its instances in the store (a dry
/// run: nothing is computed).
pub struct PlanState {
    pub plan: Plan,
    /// One report per plan instance, in plan order (None: not needed by the
    /// targets asked for).
    pub reports: Vec<Option<InstanceReport>>,
}

impl PlanState {
    pub fn load(
        pipeline: &Path,
        set: &[String],
        store: Option<&Path>,
        targets: Vec<String>,
        catalogue: &Catalogue,
    ) -> Result<Self, Exit> {
        let plan = load_plan(Some(pipeline), set, catalogue)?;
        for t in &targets {
            check_stage(&plan, t)?;
        }
        let store = open_store(store)?;
        let reports = {
            let mut engine = Runner::new(&plan.catalogue, &store, &plan.name, false);
            engine.base_dir = base_dir(Some(pipeline));
            let opts = RunOptions {
                dry_run: true,
                targets,
                ..RunOptions::default()
            };
            let r = engine.run(&plan, &opts).map_err(|e| bad(e.to_string()))?;
            plan.instances
                .iter()
                .map(|i| {
                    r.stages
                        .iter()
                        .find(|s| s.instance == i.id && s.status != Status::Skipped)
                        .cloned()
                })
                .collect()
        };
        Ok(PlanState { plan, reports })
    }

    /// Plan index of an instance id.
    pub fn index_of(&self, id: &str) -> Option<usize> {
        self.plan.instances.iter().position(|i| i.id == id)
    }

    /// The report of plan instance `k` if its result is in the store.
    pub fn done(&self, k: usize) -> Option<&InstanceReport> {
        self.reports[k]
            .as_ref()
            .filter(|r| r.status == Status::Cached)
    }

    /// The key of plan instance `k`, when its inputs are known.
    pub fn key(&self, k: usize) -> Option<&str> {
        self.reports[k].as_ref().and_then(|r| r.key.as_deref())
    }
}

/// `stage` is a declared stage of the plan (else exit 2 naming them).
pub fn check_stage(plan: &Plan, stage: &str) -> Result<(), Exit> {
    if plan.stages.iter().any(|s| s.name == stage) {
        return Ok(());
    }
    let names: Vec<&str> = plan.stages.iter().map(|s| s.name.as_str()).collect();
    Err(bad(format!(
        "{}: no stage named `{stage}` (stages: {})",
        plan.file,
        names.join(", ")
    )))
}

/// The table in memory: headers and rows of JSON scalars (Null: empty).
pub struct Grid {
    pub headers: Vec<String>,
    pub rows: Vec<Vec<Json>>,
}

fn is_scalar(v: &Json) -> bool {
    matches!(v, Json::Number(_) | Json::Bool(_) | Json::String(_))
}

/// Build the table of `stage`'s instances.
pub fn build(state: &PlanState, stage: &str) -> Result<Grid, Exit> {
    check_stage(&state.plan, stage)?;
    let plan = &state.plan;
    let members = plan.instances_of(stage);
    let mut grid = Grid {
        headers: vec!["instance".into(), "status".into(), "key".into()],
        rows: members
            .iter()
            .map(|&k| {
                vec![
                    Json::String(plan.instances[k].id.clone()),
                    Json::String(
                        if state.done(k).is_some() {
                            "done"
                        } else {
                            "not run"
                        }
                        .into(),
                    ),
                    state.key(k).map_or(Json::Null, |s| Json::String(s.into())),
                ]
            })
            .collect(),
    };
    let decl = members
        .first()
        .and_then(|&k| plan.catalogue.get(&plan.instances[k].uses));
    input_columns(&mut grid, plan, &members);
    param_columns(&mut grid, plan, &members, decl);
    summary_columns(&mut grid, state, &members, decl);
    Ok(grid)
}

impl Grid {
    /// Append a column, named `prefix.name` when `name` is taken.
    fn push_column(&mut self, name: &str, prefix: &str, values: Vec<Json>) {
        let mut h = name.to_string();
        if self.headers.contains(&h) {
            h = format!("{prefix}.{name}");
        }
        self.headers.push(h);
        for (row, v) in self.rows.iter_mut().zip(values) {
            row.push(v);
        }
    }
}

/// Names first in the stage type's declared order, then the rest in
/// alphabetical order.
fn declared_first<'a>(
    declared: impl Iterator<Item = &'a String>,
    names: &BTreeSet<&'a String>,
) -> Vec<&'a String> {
    let mut ordered: Vec<&String> = declared.filter(|n| names.contains(n)).collect();
    for n in names {
        if !ordered.contains(n) {
            ordered.push(n);
        }
    }
    ordered
}

/// The inputs whose upstream instances differ across the rows.
fn input_columns(grid: &mut Grid, plan: &Plan, members: &[usize]) {
    let input_names: BTreeSet<&String> = members
        .iter()
        .flat_map(|&k| plan.instances[k].inputs.keys())
        .collect();
    for name in input_names {
        let values: Vec<Json> = members
            .iter()
            .map(|&k| {
                let ids: Vec<&str> = plan.instances[k]
                    .inputs
                    .get(name)
                    .map(|v| {
                        v.iter()
                            .map(|(i, _)| plan.instances[*i].id.as_str())
                            .collect()
                    })
                    .unwrap_or_default();
                Json::String(ids.join(";"))
            })
            .collect();
        if values.windows(2).any(|w| w[0] != w[1]) {
            grid.push_column(name, "input", values);
        }
    }
}

/// The parameters whose values differ across the rows (non-scalars as
/// JSON text).
fn param_columns(
    grid: &mut Grid,
    plan: &Plan,
    members: &[usize],
    decl: Option<&crate::pipeline::catalogue::StageDecl>,
) {
    let param_names: BTreeSet<&String> = members
        .iter()
        .flat_map(|&k| plan.instances[k].params.keys())
        .collect();
    let ordered_params = declared_first(
        decl.into_iter()
            .flat_map(|d| d.params.iter().map(|(n, _)| n)),
        &param_names,
    );
    for name in ordered_params {
        let values: Vec<Json> = members
            .iter()
            .map(|&k| {
                plan.instances[k]
                    .params
                    .get(name)
                    .cloned()
                    .unwrap_or(Json::Null)
            })
            .collect();
        if values.windows(2).any(|w| w[0] != w[1]) {
            let values = values
                .into_iter()
                .map(|v| match v {
                    v if is_scalar(&v) || v.is_null() => v,
                    other => Json::String(other.to_string()),
                })
                .collect();
            grid.push_column(name, "param", values);
        }
    }
}

/// Scalar summary values of the instances done: declared order, then the
/// rest alphabetically.
fn summary_columns(
    grid: &mut Grid,
    state: &PlanState,
    members: &[usize],
    decl: Option<&crate::pipeline::catalogue::StageDecl>,
) {
    let present: BTreeSet<&String> = members
        .iter()
        .filter_map(|&k| state.done(k))
        .flat_map(|r| {
            r.summary
                .iter()
                .filter(|(_, v)| is_scalar(v))
                .map(|(n, _)| n)
        })
        .collect();
    let keys = declared_first(
        decl.into_iter()
            .flat_map(|d| d.summary.iter().map(|(n, _)| n)),
        &present,
    );
    for name in keys {
        let values: Vec<Json> = members
            .iter()
            .map(|&k| {
                state
                    .done(k)
                    .and_then(|r| r.summary.get(name))
                    .filter(|v| is_scalar(v))
                    .cloned()
                    .unwrap_or(Json::Null)
            })
            .collect();
        grid.push_column(name, "summary", values);
    }
}

/// A cell as text (empty for a missing value; numbers in shortest
/// round-trip form).
pub fn cell(v: &Json) -> String {
    match v {
        Json::Null => String::new(),
        Json::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) || s.starts_with(' ') || s.ends_with(' ') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// RFC 4180 CSV: a header line, then one line per row; no comment lines.
pub fn to_csv(g: &Grid) -> String {
    let mut out = String::new();
    let line = |fields: Vec<String>| {
        fields
            .iter()
            .map(|f| csv_field(f))
            .collect::<Vec<_>>()
            .join(",")
    };
    out.push_str(&line(g.headers.clone()));
    out.push('\n');
    for r in &g.rows {
        out.push_str(&line(r.iter().map(cell).collect()));
        out.push('\n');
    }
    out
}

/// A GitHub-flavoured Markdown table.
pub fn to_markdown(g: &Grid) -> String {
    let esc = |s: &str| s.replace('|', "\\|").replace('\n', " ");
    let mut out = String::new();
    let row = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    out.push_str(&row(g.headers.iter().map(|h| esc(h)).collect()));
    out.push_str(&row(g.headers.iter().map(|_| "---".to_string()).collect()));
    for r in &g.rows {
        out.push_str(&row(r.iter().map(|v| esc(&cell(v))).collect()));
    }
    out
}

/// The grid as typed columns: a column of integers is i64, of numbers f64
/// (a missing number is NaN, and an integer column with a missing value
/// becomes f64), of bools bool (string if one is missing), else string
/// (a missing value is "").
pub fn to_table(g: &Grid) -> Table {
    let mut t = Table::new();
    for (c, h) in g.headers.iter().enumerate() {
        let vals: Vec<&Json> = g.rows.iter().map(|r| &r[c]).collect();
        let present: Vec<&&Json> = vals.iter().filter(|v| !v.is_null()).collect();
        let missing = present.len() < vals.len();
        let all = |f: fn(&Json) -> bool| !present.is_empty() && present.iter().all(|v| f(v));
        let col = if all(|v| v.is_i64()) && !missing {
            Column::I64(vals.iter().map(|v| v.as_i64().unwrap()).collect())
        } else if all(|v| v.is_number()) {
            Column::F64(
                vals.iter()
                    .map(|v| v.as_f64().unwrap_or(f64::NAN))
                    .collect(),
            )
        } else if all(|v| v.is_boolean()) && !missing {
            Column::Bool(vals.iter().map(|v| v.as_bool().unwrap()).collect())
        } else {
            Column::Str(vals.iter().map(|v| cell(v)).collect())
        };
        t.push(h, col);
    }
    t
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum TableFormat {
    Csv,
    Parquet,
    Markdown,
}

/// Write the grid to `output` (temporary file, then rename) or stdout.
pub fn emit(
    g: &Grid,
    format: TableFormat,
    output: Option<&Path>,
    provenance: &[(String, String)],
) -> Result<(), Exit> {
    match format {
        TableFormat::Csv | TableFormat::Markdown => {
            let text = match format {
                TableFormat::Csv => to_csv(g),
                _ => to_markdown(g),
            };
            match output {
                Some(p) => crate::pipeline::store::write_atomic(p, text.as_bytes())
                    .map_err(|e| bad(format!("--output {}: {e}", p.display()))),
                None => {
                    print!("{text}");
                    Ok(())
                }
            }
        }
        TableFormat::Parquet => {
            let Some(p) = output else {
                return Err(bad(
                    "--format parquet: a binary format needs --output FILE".to_string()
                ));
            };
            write_parquet_atomic(p, &to_table(g), provenance)
        }
    }
}

/// Write a Parquet file to `path` through a temporary file in the same
/// directory and a rename: `path` is either absent or complete.
pub fn write_parquet_atomic(
    path: &Path,
    t: &Table,
    metadata: &[(String, String)],
) -> Result<(), Exit> {
    let tmp = crate::pipeline::store::temp_beside(path).map_err(|e| bad(e.to_string()))?;
    let r = crate::artifact::write_parquet(&tmp, t, metadata)
        .map_err(|e| bad(e.to_string()))
        .and_then(|()| {
            std::fs::rename(&tmp, path).map_err(|e| bad(format!("{}: {e}", path.display())))
        });
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}
