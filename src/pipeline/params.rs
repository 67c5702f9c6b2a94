//! An instance's resolved parameters, shared between the members of a sweep.
//!
//! Every member of a sweep has the same resolved parameters except the swept
//! ones, so a member holds the stage's resolved map once ([`Arc`]) and its
//! own values on top:
//!
//! ```text
//! params(member) = base ∪ { swept key_i ↦ value_i }      (keys disjoint)
//! ```
//!
//! Planning a 10⁶-member sweep then copies one small value list per member
//! instead of a 23-entry map, and a no-op rerun or a dry run keys and
//! validates the members through the merged view ([`Params::iter`],
//! [`Params::get`], the `Serialize` impl) without ever building it. The
//! merged map is built on first use of [`Params::map`] (an instance that
//! runs), once.
//!
//! Invariants, kept by the only constructors: the swept keys are sorted,
//! unique, and none of them is a key of the base; so the merged view
//! iterates in the same (sorted) order as the equivalent map and serialises
//! to the same bytes.

use std::sync::{Arc, OnceLock};

use serde_json::{Map, Value as Json};

/// Resolved parameters: a shared base and this instance's swept values.
#[derive(Clone, Debug)]
pub struct Params {
    base: Arc<Map<String, Json>>,
    /// Swept keys, sorted, none in `base` (shared by a sweep's members).
    keys: Arc<[String]>,
    /// This instance's value for each of `keys`.
    values: Box<[Json]>,
    merged: OnceLock<Map<String, Json>>,
}

impl Params {
    /// Parameters that are all in one map (no sweep).
    pub fn whole(map: Map<String, Json>) -> Self {
        Params::shared(Arc::new(map))
    }

    /// Parameters that are all in a shared map (the members of a fan-out
    /// without a sweep).
    pub fn shared(base: Arc<Map<String, Json>>) -> Self {
        Params {
            base,
            keys: Arc::from(Vec::new()),
            values: Box::default(),
            merged: OnceLock::new(),
        }
    }

    /// `base` with `keys[i] ↦ values[i]` on top. `keys` must be sorted,
    /// unique and absent from `base` (see [`SweptKeys::new`]).
    pub fn swept(base: Arc<Map<String, Json>>, keys: &SweptKeys, values: Vec<Json>) -> Self {
        assert_eq!(keys.0.len(), values.len(), "one value per swept key");
        debug_assert!(keys.0.iter().all(|k| !base.contains_key(k)));
        Params {
            base,
            keys: keys.0.clone(),
            values: values.into_boxed_slice(),
            merged: OnceLock::new(),
        }
    }

    /// The value of parameter `key`.
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self.keys.binary_search_by(|k| k.as_str().cmp(key)) {
            Ok(i) => Some(&self.values[i]),
            Err(_) => self.base.get(key),
        }
    }

    /// Whether parameter `key` is set.
    pub fn contains_key(&self, key: &str) -> bool {
        self.get(key).is_some()
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.base.len() + self.keys.len()
    }

    /// Whether there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The parameters in sorted key order (the merged map's order).
    pub fn iter(&self) -> Merged<'_> {
        Merged {
            base: self.base.iter().peekable(),
            keys: &self.keys,
            values: &self.values,
            next: 0,
        }
    }

    /// The names of the parameters, sorted.
    pub fn keys(&self) -> impl Iterator<Item = &String> {
        self.iter().map(|(k, _)| k)
    }

    /// The merged map (built on the first call, then kept).
    pub fn map(&self) -> &Map<String, Json> {
        if self.keys.is_empty() {
            return &self.base;
        }
        self.merged.get_or_init(|| {
            let mut m = (*self.base).clone();
            for (k, v) in self.keys.iter().zip(self.values.iter()) {
                m.insert(k.clone(), v.clone());
            }
            m
        })
    }

    /// The merged map, owned.
    pub fn to_map(&self) -> Map<String, Json> {
        self.map().clone()
    }

    /// A deserializer over the merged view (no map is built): a stage's
    /// typed parameter struct reads straight from it.
    pub fn deserializer(
        &self,
    ) -> serde::de::value::MapDeserializer<'_, impl Iterator<Item = (&str, &Json)>, serde_json::Error>
    {
        serde::de::value::MapDeserializer::new(self.iter().map(|(k, v)| (k.as_str(), v)))
    }
}

impl From<Map<String, Json>> for Params {
    fn from(map: Map<String, Json>) -> Self {
        Params::whole(map)
    }
}

impl PartialEq for Params {
    fn eq(&self, other: &Self) -> bool {
        self.len() == other.len() && self.iter().eq(other.iter())
    }
}

/// The swept keys of a stage, sorted and unique, with the permutation that
/// puts a combination's values (given in declaration order) in their order.
#[derive(Clone, Debug)]
pub struct SweptKeys(Arc<[String]>, Vec<usize>);

impl SweptKeys {
    /// `declared` in declaration order (unique).
    pub fn new(declared: &[String]) -> Self {
        let mut order: Vec<usize> = (0..declared.len()).collect();
        order.sort_by(|&a, &b| declared[a].cmp(&declared[b]));
        let keys: Vec<String> = order.iter().map(|&i| declared[i].clone()).collect();
        debug_assert!(keys.windows(2).all(|w| w[0] < w[1]), "unique swept keys");
        SweptKeys(Arc::from(keys), order)
    }

    /// Values given in declaration order, put in sorted-key order.
    pub fn sorted_values(&self, mut declared: Vec<Json>) -> Vec<Json> {
        self.1
            .iter()
            .map(|&i| std::mem::take(&mut declared[i]))
            .collect()
    }
}

/// The merged view's iterator: the base's entries and the swept entries,
/// merged by key.
pub struct Merged<'a> {
    base: std::iter::Peekable<serde_json::map::Iter<'a>>,
    keys: &'a [String],
    values: &'a [Json],
    next: usize,
}

impl<'a> Iterator for Merged<'a> {
    type Item = (&'a String, &'a Json);

    fn next(&mut self) -> Option<Self::Item> {
        let swept = self.keys.get(self.next);
        let take_swept = match (self.base.peek(), swept) {
            (_, None) => false,
            (None, Some(_)) => true,
            (Some((b, _)), Some(s)) => s < *b,
        };
        if take_swept {
            let i = self.next;
            self.next += 1;
            Some((&self.keys[i], &self.values[i]))
        } else {
            self.base.next()
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.base.len() + self.keys.len() - self.next;
        (n, Some(n))
    }
}

impl serde::Serialize for Params {
    /// The same bytes as serialising the merged map (sorted keys).
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use serde_json::json;

    fn map(v: Json) -> Map<String, Json> {
        serde_json::from_value(v).unwrap()
    }

    fn member(base: &Arc<Map<String, Json>>, keys: &[&str], values: Vec<Json>) -> Params {
        let declared: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
        let swept = SweptKeys::new(&declared);
        Params::swept(base.clone(), &swept, swept.sorted_values(values))
    }

    /// What a member must equal: the base map with the swept values inserted.
    fn reference(base: &Map<String, Json>, keys: &[&str], values: &[Json]) -> Map<String, Json> {
        let mut m = base.clone();
        for (k, v) in keys.iter().zip(values) {
            m.insert(k.to_string(), v.clone());
        }
        m
    }

    #[test]
    fn the_merged_view_serialises_to_the_merged_maps_bytes() {
        let base = Arc::new(map(json!({
            "b": 1.5, "d": "x", "f": [1, 2], "h": {"z": 1, "a": null}, "m": true
        })));
        // swept keys before, between and after the base's, in declared
        // (unsorted) order
        let keys = ["z", "a", "e", "c", "g"];
        let values = vec![
            json!(9),
            json!("first"),
            json!(2.5e-7),
            json!(null),
            json!([3]),
        ];
        let p = member(&base, &keys, values.clone());
        let want = reference(&base, &keys, &values);
        assert_eq!(
            serde_json::to_string(&p).unwrap(),
            serde_json::to_string(&want).unwrap()
        );
        assert_eq!(p.map(), &want);
        assert_eq!(p.len(), want.len());
        let got: Vec<&String> = p.keys().collect();
        let expected: Vec<&String> = want.keys().collect();
        assert_eq!(got, expected);
        for k in ["a", "b", "c", "e", "z", "h", "nope", ""] {
            assert_eq!(p.get(k), want.get(k), "{k}");
        }
        let whole = Params::whole(want.clone());
        assert_eq!(whole, p);
        assert_eq!(
            serde_json::to_string(&whole).unwrap(),
            serde_json::to_string(&want).unwrap()
        );
    }

    #[test]
    fn a_typed_struct_reads_the_same_from_the_view_as_from_the_map() {
        #[derive(Deserialize, Debug, PartialEq)]
        #[serde(deny_unknown_fields)]
        struct P {
            seed: u64,
            radius: f64,
            method: String,
            #[serde(default)]
            alpha: Option<f64>,
        }
        let base = Arc::new(map(json!({"radius": 1e-3, "method": "lattice"})));
        let p = member(&base, &["seed"], vec![json!(7)]);
        let from_view = P::deserialize(p.deserializer()).unwrap();
        let from_map = P::deserialize(p.map()).unwrap();
        assert_eq!(from_view, from_map);
        assert_eq!(from_view.seed, 7);
        // an unknown key is rejected, naming it, through either path
        let bad = member(&base, &["seed", "sead"], vec![json!(7), json!(8)]);
        let e_view = P::deserialize(bad.deserializer()).unwrap_err().to_string();
        let e_map = P::deserialize(bad.map()).unwrap_err().to_string();
        assert!(e_view.contains("unknown field `sead`"), "{e_view}");
        assert_eq!(e_view, e_map);
        // a wrongly typed swept value is rejected the same way
        let wrong = member(&base, &["seed"], vec![json!("seven")]);
        let e_view = P::deserialize(wrong.deserializer())
            .unwrap_err()
            .to_string();
        let e_map = P::deserialize(wrong.map()).unwrap_err().to_string();
        assert_eq!(e_view, e_map);
    }
}
