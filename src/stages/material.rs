//! The bond model's elastic material, shared by every stage that builds a
//! spring network from a packing (`elastic_run`, `compression_test`,
//! `tension_test`, `brazilian_test`): Young's modulus and Poisson's ratio of
//! the continuum, the stiffness formula that turns them into kn and ks
//! (docs/method.md, section 1.1, eqs 1, 5, 6), the plane section (section
//! 1.3), and where α comes from (section 1.4).
//!
//! A stage's parameter struct holds one [`MaterialParams`] with
//! `#[serde(flatten)]`, so a pipeline still writes the keys at the stage's top
//! level, and ends with a [`NoUnknownKeys`] (serde's `deny_unknown_fields`
//! does not work together with `flatten`).

use std::fmt;

use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::Deserialize;

use super::choices::{AlphaLaw, SectionKind, StiffnessFormula};
use crate::model::{Section, Stiffness};
use crate::pipeline::stage::StageError;

/// E, ν, the stiffness formula and section, and α: the nine parameters of
/// the spring network's elasticity.
#[derive(Debug, Clone, Deserialize)]
#[allow(non_snake_case)]
pub struct MaterialParams {
    /// Young's modulus of the continuum the network stands for, Pa.
    pub E: f64,
    /// Poisson's ratio of that continuum (dimensionless).
    pub nu: f64,
    /// The formula that gives kn, ks from E, ν and the bond geometry.
    pub stiffness: StiffnessFormula,
    /// N/m, `stiffness: explicit` only.
    pub kn: Option<f64>,
    /// N/m, `stiffness: explicit` only.
    pub ks: Option<f64>,
    /// The plane section: the paper's unit section or a slab.
    pub section: SectionKind,
    /// m, the slab's thickness (`section: slab`).
    pub slab_thickness: f64,
    /// The stiffness scale α (dimensionless); `None`: from the α source.
    pub alpha: Option<f64>,
    /// Which α an `alpha_fit` input gives: its law or the exact α.
    pub alpha_law: AlphaLaw,
}

/// The material parameters an α fit and the stage that uses its α must
/// agree on (α itself and its law excepted).
pub const MATERIAL_KEYS: &[&str] = &[
    "E",
    "nu",
    "stiffness",
    "kn",
    "ks",
    "section",
    "slab_thickness",
];

impl MaterialParams {
    /// The bond stiffness law, with `kn`/`ks` required by `explicit` only.
    pub fn stiffness(&self) -> Result<Stiffness, StageError> {
        self.stiffness.stiffness(self.kn, self.ks)
    }

    /// The plane section.
    pub fn section(&self) -> Section {
        self.section.section(self.slab_thickness)
    }
}

/// The last field of a parameter struct that flattens [`MaterialParams`]:
/// it receives the keys no other field took and refuses the first, as
/// `deny_unknown_fields` would. Place it after every other field (serde
/// hands the flattened fields the leftover keys in declaration order).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoUnknownKeys;

impl<'de> Deserialize<'de> for NoUnknownKeys {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Refuse;
        impl<'de> Visitor<'de> for Refuse {
            type Value = NoUnknownKeys;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("no further parameters")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<NoUnknownKeys, A::Error> {
                match map.next_key::<String>()? {
                    None => Ok(NoUnknownKeys),
                    Some(k) => Err(de::Error::custom(format_args!("unknown field `{k}`"))),
                }
            }
        }
        d.deserialize_map(Refuse)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[derive(Debug, Deserialize)]
    struct Probe {
        pressure: f64,
        #[serde(flatten)]
        material: MaterialParams,
        #[serde(flatten)]
        _rest: NoUnknownKeys,
    }

    fn params() -> serde_json::Value {
        json!({
            "pressure": 1.0e6, "E": 5.0e10, "nu": 0.25, "stiffness": "eq6",
            "kn": null, "ks": null, "section": "paper", "slab_thickness": 1.0,
            "alpha": null, "alpha_law": "best",
        })
    }

    #[test]
    fn flattened_material_reads_its_keys_at_the_top_level() {
        let p: Probe = serde_json::from_value(params()).unwrap();
        assert_eq!(p.pressure, 1.0e6);
        assert_eq!(p.material.E, 5.0e10);
        assert_eq!(p.material.kn, None);
        assert_eq!(p.material.stiffness, StiffnessFormula::Eq6);
    }

    #[test]
    fn a_key_no_field_takes_is_refused_by_name() {
        let mut v = params();
        v["presure"] = json!(2.0);
        let e = serde_json::from_value::<Probe>(v).unwrap_err().to_string();
        assert!(e.contains("unknown field `presure`"), "{e}");
    }

    #[test]
    fn a_missing_material_key_is_named() {
        let mut v = params();
        v.as_object_mut().unwrap().remove("nu");
        let e = serde_json::from_value::<Probe>(v).unwrap_err().to_string();
        assert!(e.contains("missing field `nu`"), "{e}");
    }

    /// Every declared parameter of the stages that flatten the material,
    /// at its default, parses; one more key is refused by name. (The
    /// declarations and the structs are two lists; this ties them.)
    #[test]
    fn material_stages_accept_their_declared_parameters_and_nothing_else() {
        use crate::pipeline::catalogue::{default_value, Catalogue};
        let cat = Catalogue::embedded();
        for stage in [
            "elastic_run",
            "compression_test",
            "tension_test",
            "brazilian_test",
        ] {
            let decl = cat.get(stage).unwrap();
            let mut m = serde_json::Map::new();
            for (name, d) in &decl.params {
                let v = default_value(d).unwrap_or_else(|| match name.as_str() {
                    "loading_arc" => json!(15.0),
                    _ => panic!("{stage}: `{name}` has no default"),
                });
                m.insert(name.clone(), v);
            }
            let parse = |m: &serde_json::Map<String, serde_json::Value>| match stage {
                "elastic_run" => crate::pipeline::stage::typed_params::<
                    super::super::elastic_run::ElasticStageParams,
                >(stage, m)
                .map(|_| ()),
                "brazilian_test" => {
                    super::super::brazilian_test::BrazilianStageParams::parse(m).map(|_| ())
                }
                _ => crate::pipeline::stage::typed_params::<
                    super::super::compression_test::CompressionStageParams,
                >(stage, m)
                .map(|_| ()),
            };
            parse(&m).unwrap_or_else(|e| panic!("{stage}: {e}"));
            m.insert("youngs_modulus".into(), json!(1.0));
            let e = parse(&m).unwrap_err().to_string();
            assert!(e.contains("unknown field `youngs_modulus`"), "{stage}: {e}");
        }
    }
}
