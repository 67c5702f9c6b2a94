//! `bpmcal report PIPELINE`: the paper's figures and the paper-versus-bpmcal
//! table, regenerated from cached artifacts.

use std::path::{Path, PathBuf};

use crate::pipeline::catalogue::Catalogue;
use crate::pipeline::spec::Plan;
use crate::pipeline::store::Store;

/// What `report` wrote.
#[derive(Debug, Clone, Default)]
pub struct ReportOutcome {
    pub files: Vec<PathBuf>,
    pub ran: usize,
    pub cached: usize,
}

/// Run what the figures need (cached instances are reused), then write the
/// figures and `REPORT.md` under `out_dir`.
pub fn run(
    plan: &Plan,
    catalogue: &Catalogue,
    store: &Store,
    out_dir: &Path,
    show_progress: bool,
) -> Result<ReportOutcome, String> {
    let _ = (plan, catalogue, store, out_dir, show_progress);
    Err("report is not implemented yet".into())
}
