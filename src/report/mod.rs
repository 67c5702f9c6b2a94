//! `bpmcal report PIPELINE`: the paper's figures and the paper-versus-bpmcal
//! table, regenerated from cached artifacts.
//!
//! The engine first runs (or finds cached) every instance the report needs:
//! the stages of type `alpha_fit`, `fem_reference`, `compression_test`,
//! `fracture_statistics` and `gf_calibration` and their upstreams; other
//! stages are skipped. Then, for each figure whose stage the pipeline has,
//! the artifacts are read and the figure is rendered (PNG and SVG), and
//! `REPORT.md` is written with every number linked to the instance, stage,
//! key and artifact (manifest or Parquet object) that produced it.
//!
//! Files under `out_dir` (each only when the pipeline has its stage):
//! `fig2_strain_energy`, `fig3_calibration`, `fig4_alpha`,
//! `fig5_stress_strain`, `fig6_fracture_field`, `gf_root_search`,
//! `gf_curves` (`.png` and `.svg` each), and `REPORT.md`.

mod differences;
mod markdown;
mod plots;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value as Json;

use crate::artifact::Table;
use crate::pipeline::catalogue::Catalogue;
use crate::pipeline::runner::{InstanceReport, RunOptions, Runner, Status};
use crate::pipeline::spec::Plan;
use crate::pipeline::store::Store;

/// What `report` wrote.
#[derive(Debug, Clone, Default)]
pub struct ReportOutcome {
    pub files: Vec<PathBuf>,
    pub ran: usize,
    pub cached: usize,
}

/// Stage types the report reads.
const REPORTED: [&str; 6] = [
    "alpha_fit",
    "fem_reference",
    "compression_test",
    "fracture_statistics",
    "gf_calibration",
    "model_calibration",
];

/// Run what the figures need (cached instances are reused), then write the
/// figures and `REPORT.md` under `out_dir`.
pub fn run(
    plan: &Plan,
    catalogue: &Catalogue,
    store: &Store,
    out_dir: &Path,
    show_progress: bool,
) -> Result<ReportOutcome, String> {
    run_with_base(
        plan,
        catalogue,
        store,
        out_dir,
        &plan.base_dir(),
        show_progress,
    )
}

/// [`run`] with an explicit base directory for relative `path` parameters.
pub fn run_with_base(
    plan: &Plan,
    catalogue: &Catalogue,
    store: &Store,
    out_dir: &Path,
    base_dir: &Path,
    show_progress: bool,
) -> Result<ReportOutcome, String> {
    let targets: Vec<String> = plan
        .stages
        .iter()
        .filter(|s| REPORTED.contains(&s.uses.as_str()))
        .map(|s| s.name.clone())
        .collect();
    let reports: Vec<InstanceReport> = if targets.is_empty() {
        Vec::new()
    } else {
        let mut engine = Runner::new(catalogue, store, &plan.name, show_progress);
        engine.base_dir = base_dir.to_path_buf();
        let opts = RunOptions {
            targets,
            show_progress,
            ..RunOptions::default()
        };
        engine.run(plan, &opts).map_err(|e| e.to_string())?.stages
    };
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let ctx = Ctx {
        plan,
        store,
        out_dir,
        reports: &reports,
    };
    let mut files = Vec::new();
    let figs = plots::render_all(&ctx, &mut files);
    let text = markdown::report(&ctx, &figs);
    let md = out_dir.join("REPORT.md");
    crate::pipeline::store::write_atomic(&md, text.as_bytes())
        .map_err(|e| format!("{}: {e}", md.display()))?;
    files.push(md);
    let count = |s: Status| reports.iter().filter(|r| r.status == s).count();
    let failed: Vec<String> = reports
        .iter()
        .filter(|r| r.status == Status::Failed)
        .map(|r| {
            format!(
                "`{}` ({}): {}",
                r.instance,
                r.uses,
                r.reason.as_deref().unwrap_or("failed")
            )
        })
        .collect();
    if !failed.is_empty() {
        return Err(format!(
            "{} instance(s) failed ({}); {} was written with their rows marked",
            failed.len(),
            failed.join("; "),
            out_dir.join("REPORT.md").display()
        ));
    }
    Ok(ReportOutcome {
        files,
        ran: count(Status::Ran),
        cached: count(Status::Cached),
    })
}

/// Where an instance stands for the report.
#[derive(Debug, Clone)]
pub(crate) enum Found {
    /// The pipeline has no stage of this type.
    Absent,
    /// It exists but has no result (failed, or upstream failed).
    Failed(String),
    /// Index into the run report (= plan instance index).
    Ok(usize),
}

pub(crate) struct Ctx<'a> {
    pub plan: &'a Plan,
    pub store: &'a Store,
    pub out_dir: &'a Path,
    pub reports: &'a [InstanceReport],
}

impl Ctx<'_> {
    fn usable(&self, i: usize) -> bool {
        matches!(self.reports[i].status, Status::Ran | Status::Cached)
    }

    pub fn classify(&self, i: usize) -> Found {
        if self.usable(i) {
            Found::Ok(i)
        } else {
            let r = &self.reports[i];
            Found::Failed(format!(
                "`{}` has no result: {}",
                r.instance,
                r.reason.as_deref().unwrap_or("not run")
            ))
        }
    }

    /// All instances of a stage type, in plan order.
    pub fn all_of(&self, uses: &str) -> Vec<usize> {
        (0..self.reports.len())
            .filter(|&i| self.reports[i].uses == uses)
            .collect()
    }

    /// The first usable instance of a stage type (else the first failed one).
    pub fn first_of(&self, uses: &str) -> Found {
        let all = self.all_of(uses);
        match all.iter().find(|&&i| self.usable(i)) {
            Some(&i) => Found::Ok(i),
            None => match all.first() {
                Some(&i) => self.classify(i),
                None => Found::Absent,
            },
        }
    }

    /// The instance feeding input `name` of instance `i` (first one).
    pub fn input_of(&self, i: usize, name: &str) -> Option<usize> {
        self.plan.instances[i]
            .inputs
            .get(name)
            .and_then(|v| v.first())
            .map(|(u, _)| *u)
    }

    /// The α fit of the report: the first usable `alpha_fit`.
    pub fn alpha(&self) -> Found {
        self.first_of("alpha_fit")
    }

    /// The FEM reference: the α fit's `fem` input, else the first one.
    pub fn fem(&self) -> Found {
        if let Found::Ok(a) = self.alpha() {
            if let Some(f) = self.input_of(a, "fem") {
                return self.classify(f);
            }
        }
        self.first_of("fem_reference")
    }

    /// The fracture statistics instance.
    pub fn fracture(&self) -> Found {
        self.first_of("fracture_statistics")
    }

    /// The compression test: the fracture statistics' input, else the first.
    pub fn compression(&self) -> Found {
        if let Found::Ok(f) = self.fracture() {
            if let Some(c) = self.input_of(f, "compression") {
                return self.classify(c);
            }
        }
        self.first_of("compression_test")
    }

    pub fn gf(&self) -> Found {
        self.first_of("gf_calibration")
    }

    pub fn model_calibration(&self) -> Found {
        self.first_of("model_calibration")
    }

    pub fn summary(&self, i: usize) -> &serde_json::Map<String, Json> {
        &self.reports[i].summary
    }

    pub fn num(&self, i: usize, key: &str) -> Option<f64> {
        self.summary(i)
            .get(key)
            .and_then(Json::as_f64)
            .filter(|v| v.is_finite())
    }

    pub fn text(&self, i: usize, key: &str) -> Option<String> {
        self.summary(i).get(key).and_then(|v| match v {
            Json::String(s) => Some(s.clone()),
            Json::Null => None,
            other => Some(other.to_string()),
        })
    }

    pub fn param_f64(&self, i: usize, key: &str) -> Option<f64> {
        self.plan.instances[i]
            .params
            .get(key)
            .and_then(Json::as_f64)
    }

    /// The object path of output `name` of instance `i`.
    pub fn output_path(&self, i: usize, name: &str) -> Result<PathBuf, String> {
        self.reports[i]
            .outputs
            .get(name)
            .map(PathBuf::from)
            .ok_or_else(|| format!("`{}` has no output `{name}`", self.reports[i].instance))
    }

    /// The Parquet output `name` of instance `i`.
    pub fn table(&self, i: usize, name: &str) -> Result<(Table, String), String> {
        let p = self.output_path(i, name)?;
        let (t, _) = crate::artifact::read_parquet(&p).map_err(|e| e.to_string())?;
        Ok((t, p.display().to_string()))
    }

    /// The manifest holding instance `i`'s summary.
    pub fn manifest_path(&self, i: usize) -> Option<PathBuf> {
        self.reports[i]
            .key
            .as_deref()
            .map(|k| self.store.manifest_path(k))
    }

    /// `to` relative to the output directory (for Markdown links).
    pub fn link(&self, to: &Path) -> String {
        relative(self.out_dir, to).display().to_string()
    }
}

/// `to` expressed relative to the directory `from` (both canonicalised);
/// the absolute path when that fails.
fn relative(from: &Path, to: &Path) -> PathBuf {
    let (Ok(f), Ok(t)) = (from.canonicalize(), to.canonicalize()) else {
        return to.to_path_buf();
    };
    let fc: Vec<_> = f.components().collect();
    let tc: Vec<_> = t.components().collect();
    let common = fc.iter().zip(&tc).take_while(|(a, b)| a == b).count();
    if common == 0 {
        return t;
    }
    let mut out = PathBuf::new();
    for _ in common..fc.len() {
        out.push("..");
    }
    for c in &tc[common..] {
        out.push(c);
    }
    out
}

/// Rows of a table grouped by a string column, groups in first-seen order.
pub(crate) fn group_by(keys: &[String]) -> Vec<(String, Vec<usize>)> {
    let mut order: Vec<String> = Vec::new();
    let mut map: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (k, key) in keys.iter().enumerate() {
        if !map.contains_key(key) {
            order.push(key.clone());
        }
        map.entry(key.clone()).or_default().push(k);
    }
    order
        .into_iter()
        .map(|k| {
            let v = map.remove(&k).unwrap_or_default();
            (k, v)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths() {
        let d = std::env::temp_dir().join(format!("bpmcal-rel-{}", std::process::id()));
        std::fs::create_dir_all(d.join("a/b")).unwrap();
        std::fs::create_dir_all(d.join("c")).unwrap();
        std::fs::write(d.join("c/x.json"), "{}").unwrap();
        assert_eq!(
            relative(&d.join("a/b"), &d.join("c/x.json")),
            PathBuf::from("../../c/x.json")
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn groups_keep_first_seen_order() {
        let k: Vec<String> = ["b", "a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let g = group_by(&k);
        assert_eq!(g[0], ("b".to_string(), vec![0, 2]));
        assert_eq!(g[1], ("a".to_string(), vec![1]));
        assert_eq!(g[2], ("c".to_string(), vec![3]));
    }
}
