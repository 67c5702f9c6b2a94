//! Cache keys.
//!
//! ```text
//! key = blake3( "bpmcal-instance-key/1\n" ++ canonical_json({
//!         "stage":   stage type name,
//!         "version": stage version (catalogue),
//!         "params":  resolved parameters (defaults filled, floats as f64),
//!         "inputs":  { input name: [blake3 of each input artifact, in order] }
//!       }) )
//! ```
//! canonical_json = serde_json with object keys sorted (serde_json's
//! default map is ordered) and numbers in their shortest round-trip form, so
//! YAML key order and number spelling (`3e10`, `30.0e9`) never change a key.
//! File times, host names and paths never enter it.

use std::collections::BTreeMap;

use serde_json::{json, Value as Json};

pub const KEY_DOMAIN: &str = "bpmcal-instance-key/1\n";

/// Canonical JSON text of a value (sorted keys, compact).
pub fn canonical(v: &Json) -> String {
    // serde_json::Map is a BTreeMap (no `preserve_order` feature), so keys
    // serialise sorted at every depth.
    serde_json::to_string(v).expect("JSON values serialise")
}

pub fn instance_key(
    stage: &str,
    version: u32,
    params: &serde_json::Map<String, Json>,
    inputs: &BTreeMap<String, Vec<String>>,
) -> String {
    let doc = json!({ "stage": stage, "version": version, "params": params, "inputs": inputs });
    let mut h = blake3::Hasher::new();
    h.update(KEY_DOMAIN.as_bytes());
    h.update(canonical(&doc).as_bytes());
    h.finalize().to_hex().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_ignores_map_order_and_changes_with_values() {
        let mut a = serde_json::Map::new();
        a.insert("x".into(), json!(1.0));
        a.insert("b".into(), json!("hex"));
        let mut b = serde_json::Map::new();
        b.insert("b".into(), json!("hex"));
        b.insert("x".into(), json!(1.0));
        let ins = BTreeMap::new();
        assert_eq!(
            instance_key("packing", 1, &a, &ins),
            instance_key("packing", 1, &b, &ins)
        );
        b.insert("x".into(), json!(2.0));
        assert_ne!(
            instance_key("packing", 1, &a, &ins),
            instance_key("packing", 1, &b, &ins)
        );
        assert_ne!(
            instance_key("packing", 1, &a, &ins),
            instance_key("packing", 2, &a, &ins)
        );
    }
}
