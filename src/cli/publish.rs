//! Named results: `bpmcal run --out DIR` and the pipeline's `publish:`
//! mapping copy artifacts out of the store after a run.
//!
//! Files are copied, not hard-linked: a hard link shares the store's inode,
//! so editing or truncating the published file in place would corrupt the
//! stored object (which `verify` would then report and `run` recompute),
//! and a link cannot cross file systems. Each copy is written to a fresh
//! temporary file (created exclusively under a random name) in the
//! destination's directory, synced and renamed over the destination, so a
//! reader sees the old file or the new one, never half of one.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{bad, failed, Exit};
use crate::pipeline::runner::{RunReport, Status};
use crate::pipeline::spec::Plan;

/// Copy `src` to `dst` atomically (temporary file in `dst`'s directory,
/// fsync, rename). Creates `dst`'s directory.
pub fn copy_atomic(src: &Path, dst: &Path) -> Result<(), Exit> {
    let tmp = crate::pipeline::store::temp_beside(dst).map_err(|e| failed(e.to_string()))?;
    let result = (|| -> std::io::Result<()> {
        let mut from = std::fs::File::open(src)?;
        let mut to = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        std::io::copy(&mut from, &mut to)?;
        to.flush()?;
        to.sync_all()?;
        std::fs::rename(&tmp, dst)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        failed(format!("{} -> {}: {e}", src.display(), dst.display()))
    })
}

/// An instance id as one path component (`pack[0]` stays `pack[0]`; a `/`
/// or a leading `.` never makes it another directory).
fn component(id: &str) -> String {
    let t = id.replace(['/', '\\', '\0'], "_");
    if t.is_empty() || t.starts_with('.') {
        format!("_{t}")
    } else {
        t
    }
}

/// File extension of a store object path (`parquet`, `vtk`, …).
fn extension(p: &str) -> String {
    Path::new(p)
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_else(|| "bin".into())
}

/// One planned copy.
pub struct Copy {
    pub from: PathBuf,
    pub to: PathBuf,
    /// `instance.output`.
    pub what: String,
}

/// `DIR/{instance}/{output}.{format}` for every output of every instance
/// that ran or was cached in this run.
pub fn out_copies(report: &RunReport, dir: &Path) -> Vec<Copy> {
    let mut v = Vec::new();
    for s in &report.stages {
        if !matches!(s.status, Status::Ran | Status::Cached) {
            continue;
        }
        for (name, path) in &s.outputs {
            v.push(Copy {
                from: PathBuf::from(path),
                to: dir
                    .join(component(&s.instance))
                    .join(format!("{name}.{}", extension(path))),
                what: format!("{}.{name}", s.instance),
            });
        }
    }
    v
}

/// The copies the plan's `publish:` entries ask for, relative to `base`
/// (the pipeline file's directory). Two entries naming the same file are
/// refused (exit 2) before anything is written.
pub fn publish_copies(plan: &Plan, report: &RunReport, base: &Path) -> Result<Vec<Copy>, Exit> {
    let mut v: Vec<Copy> = Vec::new();
    for p in &plan.publish {
        for (index, k) in plan.instances_of(&p.stage).into_iter().enumerate() {
            let id = &plan.instances[k].id;
            let Some(s) = report
                .stages
                .iter()
                .find(|s| &s.instance == id && matches!(s.status, Status::Ran | Status::Cached))
            else {
                continue;
            };
            let Some(from) = s.outputs.get(&p.output) else {
                continue;
            };
            let key = s.key.as_deref().unwrap_or_default();
            let rel = p.path(&component(id), index, key);
            let to = if base == Path::new(".") {
                PathBuf::from(rel)
            } else {
                base.join(rel)
            };
            if let Some(c) = v.iter().find(|c| c.to == to) {
                return Err(bad(format!(
                    "{}: publish: {} and {}.{} both go to {}",
                    plan.file,
                    c.what,
                    id,
                    p.output,
                    to.display()
                )));
            }
            v.push(Copy {
                from: PathBuf::from(from),
                to,
                what: format!("{id}.{}", p.output),
            });
        }
    }
    Ok(v)
}

/// Perform the copies; a line per copy (`published PATH <- instance.output`).
pub fn perform(copies: &[Copy], json: bool) -> Result<(), Exit> {
    for c in copies {
        copy_atomic(&c.from, &c.to)?;
        let line = format!("published {} <- {}", c.to.display(), c.what);
        if json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    }
    Ok(())
}
