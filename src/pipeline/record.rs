//! A settled instance as its readers and its report see it.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::store::{Manifest, OutputRecord, Store, StoreError};

/// Either the manifest itself, or (for a cached instance whose manifest
/// and objects still have the fingerprints the last run recorded after
/// checking them) just its key and outputs: what downstream keys are made
/// of. The manifest is then read only when something needs more (an
/// instance that runs on it, a report with summaries).
#[derive(Debug, Clone)]
pub enum Record {
    Full(Arc<Manifest>),
    Unchanged {
        key: String,
        outputs: Arc<BTreeMap<String, OutputRecord>>,
    },
}

impl Record {
    pub fn key(&self) -> &str {
        match self {
            Record::Full(m) => &m.key,
            Record::Unchanged { key, .. } => key,
        }
    }

    pub fn outputs(&self) -> &BTreeMap<String, OutputRecord> {
        match self {
            Record::Full(m) => &m.outputs,
            Record::Unchanged { outputs, .. } => outputs,
        }
    }

    /// The manifest, read (and checked) from the store if not yet in hand.
    pub fn manifest(&self, store: &Store) -> Result<Arc<Manifest>, StoreError> {
        match self {
            Record::Full(m) => Ok(m.clone()),
            Record::Unchanged { key, .. } => match store.read_manifest(key)? {
                Some(m) => Ok(Arc::new(m)),
                None => Err(StoreError::Manifest {
                    path: store.manifest_path(key).display().to_string(),
                    message: "removed while the run was using it".into(),
                }),
            },
        }
    }
}
