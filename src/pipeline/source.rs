//! Where a plan comes from: the embedded default pipeline or a file, and the
//! directory its relative `path` parameters resolve against.

use super::spec::Plan;
use std::path::{Path, PathBuf};

/// The embedded default pipeline (`bpmcal run` without a file): its name as
/// a file in the source checkout, and its text.
pub const DEFAULT_PIPELINE: (&str, &str) = (
    "pipelines/default.yaml",
    include_str!("../../pipelines/default.yaml"),
);

/// The directory relative `path` parameters of a pipeline resolve against:
/// the pipeline file's directory; for the embedded default (`None`), the
/// `pipelines/` directory of the source checkout it was built from (else the
/// working directory).
pub fn base_dir(path: Option<&Path>) -> PathBuf {
    match path {
        Some(p) => p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
        None => {
            // The embedded file's own directory in the checkout it was built
            // from, so `bpmcal run` and `bpmcal run pipelines/default.yaml`
            // resolve `../data/...` alike.
            let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
            if root.join(DEFAULT_PIPELINE.0).exists() {
                root.join("pipelines")
            } else {
                PathBuf::from(".")
            }
        }
    }
}

impl Plan {
    /// The directory this plan's relative `path` parameters resolve
    /// against, as `bpmcal run` resolves them.
    pub fn base_dir(&self) -> PathBuf {
        if self.file == DEFAULT_PIPELINE.0 {
            base_dir(None)
        } else {
            base_dir(Some(Path::new(&self.file)))
        }
    }
}
