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

use serde_json::Value as Json;

pub const KEY_DOMAIN: &str = "bpmcal-instance-key/1\n";

/// Canonical JSON text of a value (sorted keys, compact).
pub fn canonical(v: &Json) -> String {
    // serde_json::Map is a BTreeMap (no `preserve_order` feature), so keys
    // serialise sorted at every depth.
    serde_json::to_string(v).expect("JSON values serialise")
}

/// The key document, its fields in sorted order: serialised straight into
/// the hasher it gives the same bytes as `canonical` of the equivalent
/// JSON object, without copying the parameters into a temporary value
/// (every instance of every run is keyed, and every manifest read re-keys).
#[derive(serde::Serialize)]
struct KeyDoc<'a, P: serde::Serialize + ?Sized> {
    inputs: &'a BTreeMap<String, Vec<String>>,
    params: &'a P,
    stage: &'a str,
    version: u32,
}

/// `params` is the resolved parameter map, or a view that serialises as
/// one ([`super::params::Params`]).
pub fn instance_key<P: serde::Serialize + ?Sized>(
    stage: &str,
    version: u32,
    params: &P,
    inputs: &BTreeMap<String, Vec<String>>,
) -> String {
    let doc = KeyDoc {
        inputs,
        params,
        stage,
        version,
    };
    // Serialised into one buffer and hashed in one call: the serialiser's
    // many small writes straight into the hasher cost more than the copy.
    // The buffer is the thread's own and keeps its capacity: a fresh 2 KiB
    // allocation per key cost as much as the serialisation.
    thread_local! {
        static BUF: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    BUF.with_borrow_mut(|buf| {
        buf.clear();
        buf.extend_from_slice(KEY_DOMAIN.as_bytes());
        serde_json::to_writer(&mut *buf, &doc).expect("JSON values serialise");
        blake3::hash(buf).to_hex().to_string()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// The recipe as documented: canonical JSON of one object.
    fn reference_key(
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

    #[test]
    fn streamed_key_equals_the_canonical_json_recipe() {
        let params: serde_json::Map<String, Json> = serde_json::from_value(json!({
            "z": 3.0e10, "a": "hex \"quoted\" ünïcode", "m": [1, 2.5, -0.0, true, null],
            "nested": {"b": 1, "a": {"y": 1e-300, "x": 123456789012345u64}},
            "": 0, "seed": 7
        }))
        .unwrap();
        let mut inputs = BTreeMap::new();
        inputs.insert(
            "packing".to_string(),
            vec!["ab".repeat(32), "cd".repeat(32)],
        );
        inputs.insert("file:path".to_string(), vec!["ef".repeat(32)]);
        for (stage, version) in [("packing", 4), ("gf_calibration", 0), ("x\ny", u32::MAX)] {
            for ins in [BTreeMap::new(), inputs.clone()] {
                assert_eq!(
                    instance_key(stage, version, &params, &ins),
                    reference_key(stage, version, &params, &ins)
                );
            }
        }
        let empty = serde_json::Map::new();
        assert_eq!(
            instance_key("relay", 1, &empty, &BTreeMap::new()),
            reference_key("relay", 1, &empty, &BTreeMap::new())
        );
    }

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
