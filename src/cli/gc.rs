//! `bpmcal gc --keep PIPELINE...`: the instances the pipelines' current
//! plans reference, closed over their dynamic children and those children's
//! inputs, are what the store keeps.

use std::collections::HashSet;
use std::path::PathBuf;

use super::table::PlanState;
use super::{bad, Exit};
use crate::pipeline::catalogue::Catalogue;
use crate::pipeline::store::Store;

/// Keys of every stored instance the plans of `pipelines` reference: each
/// plan instance whose current key has a trusted manifest, and recursively
/// the dynamic instances it ran (`children`) and their inputs.
pub fn keep_set(
    store: &Store,
    pipelines: &[PathBuf],
    catalogue: &Catalogue,
) -> Result<HashSet<String>, Exit> {
    let mut keep = HashSet::new();
    let mut todo: Vec<String> = Vec::new();
    for p in pipelines {
        let state = PlanState::load(p, &[], Some(&store.root), vec![], catalogue)?;
        for k in 0..state.plan.instances.len() {
            if let Some(r) = state.done(k) {
                todo.extend(r.key.clone());
            }
        }
    }
    while let Some(key) = todo.pop() {
        if !keep.insert(key.clone()) {
            continue;
        }
        // An untrusted manifest is left alone by gc anyway.
        if let Ok(Some(m)) = store.read_manifest(&key) {
            todo.extend(m.children.iter().cloned());
            todo.extend(m.input_keys.values().flatten().cloned());
        }
    }
    if keep.is_empty() {
        return Err(bad(format!(
            "gc --keep: no instance of {} has a stored result; refusing to remove every manifest (run them first, or use plain `bpmcal gc`)",
            pipelines
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(keep)
}
