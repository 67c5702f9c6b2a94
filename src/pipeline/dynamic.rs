//! Dynamic instances: what a stage asks the engine to run on its behalf
//! (`StageContext::run_dynamic`), validated, keyed and cached exactly like a
//! declared instance, and finished instances looked up by key.

use std::collections::BTreeMap;

use serde_json::Value as Json;

use super::catalogue::{check_value, default_value};
use super::execute::Job;
use super::key::instance_key;
use super::params::Params;
use super::runner::Runner;
use super::stage::{DynamicRunner, InputRef, StageError};

impl DynamicRunner for Runner<'_> {
    fn instance(&self, key: &str) -> Result<InputRef, StageError> {
        match self.cached(key) {
            Ok(Some(m)) => Ok(self.input_ref(&m.instance, &m, None)),
            Ok(None) => Err(StageError::failed(format!(
                "instance {key} is not in the store"
            ))),
            Err(why) => Err(StageError::failed(format!("instance {key}: {why}"))),
        }
    }

    fn run_dynamic(
        &self,
        uses: &str,
        given: serde_json::Map<String, Json>,
        inputs: BTreeMap<String, Vec<InputRef>>,
    ) -> Result<(InputRef, bool), StageError> {
        let decl = self
            .catalogue
            .get(uses)
            .ok_or_else(|| StageError::bad(format!("unknown stage type `{uses}`")))?;
        // Same parameter resolution as a declared instance.
        let mut params = serde_json::Map::new();
        for (k, v) in &given {
            let pd = decl.param(k).ok_or_else(|| {
                StageError::bad(format!("dynamic {uses}: unknown parameter `{k}`"))
            })?;
            params.insert(
                k.clone(),
                check_value(pd, v)
                    .map_err(|m| StageError::bad(format!("dynamic {uses}: `{k}`: {m}")))?,
            );
        }
        for (k, pd) in &decl.params {
            if !params.contains_key(k) {
                let d = default_value(pd)
                    .ok_or_else(|| StageError::bad(format!("dynamic {uses}: missing `{k}`")))?;
                params.insert(k.clone(), d);
            }
        }
        let imp = self
            .catalogue
            .implementation(decl)
            .ok_or_else(|| StageError::bad(format!("no stage `{uses}`")))?;
        let params = Params::whole(params);
        imp.validate(&params)?;
        let mut hashes = BTreeMap::new();
        let mut keys = BTreeMap::new();
        for (name, refs) in &inputs {
            let mut hv = Vec::new();
            for r in refs {
                for p in r.outputs.values() {
                    hv.push(
                        super::store::hash_file(p)
                            .map_err(|e| StageError::failed(e.to_string()))?,
                    );
                }
            }
            hashes.insert(name.clone(), hv);
            keys.insert(name.clone(), refs.iter().map(|r| r.key.clone()).collect());
        }
        super::runner::add_source_files(&self.base_dir, decl, &params, &mut hashes)
            .map_err(StageError::bad)?;
        let key = instance_key(uses, decl.version, &params, &hashes);
        if let Ok(Some(m)) = self.cached(&key) {
            return Ok((self.input_ref("dynamic", &m, None), false));
        }
        let threads = rayon::current_num_threads();
        let id = format!("{uses}@{}", &key[..12]);
        let m = self.execute(Job {
            id: &id,
            uses,
            params: &params,
            inputs,
            hashes,
            input_keys: keys,
            key,
            threads,
        })?;
        Ok((self.input_ref("dynamic", &m, None), true))
    }
}
