//! The summaries one stage reads of another, as types: the inter-stage
//! protocol. A consumer deserialises its input's summary into the struct of
//! the producing stage type
//! ([`InputRef::summary_as`](crate::pipeline::stage::InputRef::summary_as)); a key the struct
//! needs and the summary lacks is an error naming the input, its stage type
//! and the key, never a silent NaN. A key that is present but `null` (a NaN
//! the producer wrote) reads as NaN where the field is a number.
//!
//! Each struct holds only what consumers read, so a producer may add keys
//! freely; the unit test checks every field against the producer's declared
//! summary keys in `stages/*.yaml`.

use super::choices::SpecimenShape;
use crate::elastic::alpha::{Candidate, Descriptors, FittedLaw, CANDIDATES};
use serde::{Deserialize, Deserializer};
use serde_json::{Map, Value as Json};
use std::collections::BTreeMap;

/// A number, with `null` (how a NaN is written) read as NaN; the key must
/// be present.
fn number<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A value that may be `null`, but whose key must be present.
fn nullable<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    Option::<T>::deserialize(d)
}

/// The α-law descriptors (N_c whole and away from the walls, r_std/r_mean,
/// the fraction of particles next to a wall) as fields of a summary struct.
macro_rules! descriptor_fields {
    ($(#[$m:meta])* pub struct $name:ident { $($body:tt)* }) => {
        $(#[$m])*
        pub struct $name {
            $($body)*
            #[serde(deserialize_with = "number")]
            pub coordination_number: f64,
            #[serde(deserialize_with = "number")]
            pub coordination_number_bulk: f64,
            #[serde(deserialize_with = "number")]
            pub polydispersity: f64,
            #[serde(deserialize_with = "number")]
            pub boundary_fraction: f64,
        }
        impl $name {
            /// The α law's descriptors of this specimen.
            pub fn descriptors(&self) -> Descriptors {
                Descriptors {
                    nc: self.coordination_number,
                    bulk_nc: self.coordination_number_bulk,
                    polydispersity: self.polydispersity,
                    boundary_fraction: self.boundary_fraction,
                }
            }
        }
    };
}

descriptor_fields! {
/// `packing` (stages/packing.yaml).
#[derive(Debug, Clone, Deserialize)]
pub struct PackingSummary {
    /// The specimen's box (m); a disc's is its diameter square.
    #[serde(deserialize_with = "number")]
    pub width: f64,
    #[serde(deserialize_with = "number")]
    pub height: f64,
    pub shape: SpecimenShape,
}
}

descriptor_fields! {
/// `elastic_run` (stages/elastic_run.yaml).
#[derive(Debug, Clone, Deserialize)]
pub struct ElasticRunSummary {
    /// L_p (J/m, eq 2).
    #[serde(deserialize_with = "number")]
    pub strain_energy: f64,
    /// The α the run used (1 for an uncorrected run).
    #[serde(deserialize_with = "number")]
    pub alpha: f64,
    /// Disks and packing fraction of its packing.
    #[serde(deserialize_with = "number")]
    pub particles: f64,
    #[serde(deserialize_with = "number")]
    pub packing_fraction: f64,
    /// The packing's `method` (random, lattice, file).
    #[serde(deserialize_with = "nullable")]
    pub packing_method: Option<String>,
    /// The bottom's boundary condition (fixed, roller).
    pub bottom: String,
}
}

/// `fem_reference` (stages/fem_reference.yaml).
#[derive(Debug, Clone, Deserialize)]
pub struct FemSummary {
    /// L_e of the sample alone and of sample plus plates (J/m).
    #[serde(deserialize_with = "number")]
    pub energy_sample: f64,
    #[serde(deserialize_with = "number")]
    pub energy_total: f64,
    pub bottom: String,
}

/// A fitted α law as the α fit writes it: `{law, coefficients}`.
#[derive(Debug, Clone, Deserialize)]
pub struct LawEntry {
    pub law: String,
    pub coefficients: Vec<Option<f64>>,
}

impl LawEntry {
    /// The law, or `None` for a name no candidate has.
    pub fn fitted(&self) -> Option<FittedLaw> {
        let candidate: Candidate = CANDIDATES.iter().copied().find(|c| c.name() == self.law)?;
        Some(FittedLaw {
            candidate,
            coef: self
                .coefficients
                .iter()
                .map(|c| c.unwrap_or(f64::NAN))
                .collect(),
        })
    }
}

/// The descriptor ranges an α law was fitted over: `[min, max]`.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct ValidatedRange {
    pub coordination_number: [Option<f64>; 2],
    pub polydispersity: [Option<f64>; 2],
}

/// `alpha_fit` (stages/alpha_fit.yaml), what the α users read.
#[derive(Debug, Clone, Deserialize)]
pub struct AlphaFitSummary {
    /// The paper's power law and the leave-one-out winner.
    pub paper_law: LawEntry,
    pub best_law: LawEntry,
    pub validated_range: ValidatedRange,
    /// Exact α_i = L_p/L_e of every fitted packing, by packing key.
    pub exact_alpha: BTreeMap<String, Option<f64>>,
    /// The resolved parameters of the fitted elastic runs (a parameter map
    /// by design: compared key by key with a user's own).
    pub elastic_params: Map<String, Json>,
}

/// Why a DEM test stopped (`stop_reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum StopReason {
    PostPeakDrop,
    CrackSpan,
    StrainLimit,
    StepLimit,
    /// A `checkpoint: true` run, stopped at the first bond's envelope.
    FirstOnset,
}

/// `compression_test`, `tension_test`, `brazilian_test`: what fracture
/// statistics and the G_f calibration read.
#[derive(Debug, Clone, Deserialize)]
pub struct DemTestSummary {
    /// The specimen's box (m).
    #[serde(deserialize_with = "number")]
    pub width: f64,
    #[serde(deserialize_with = "number")]
    pub height: f64,
    /// A_t = Σ a_c of the bonds at the start (m²).
    #[serde(deserialize_with = "number")]
    pub reference_area: f64,
    /// The section model, as the test wrote it.
    pub section: Json,
    pub stop_reason: StopReason,
    /// Strain at the peak and the peak stress (Pa).
    #[serde(deserialize_with = "number")]
    pub peak_strain: f64,
    #[serde(deserialize_with = "number")]
    pub peak_stress: f64,
}

/// `gf_calibration` (stages/gf_calibration.yaml), what the model
/// calibration reads.
#[derive(Debug, Clone, Deserialize)]
pub struct GfSummary {
    /// G_f and its standard deviation over the packings (J/m²); `null`
    /// (no G_f found) is an error here, not a NaN.
    pub gf: f64,
    pub gf_std: f64,
    /// DEM runs the calibration asked for.
    pub dem_runs: f64,
    /// The A_f(G_f) trend over the packing noise, and its slope.
    #[serde(deserialize_with = "nullable")]
    pub trend_over_noise: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub slope: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::stage::{InputRef, StageError};
    use serde::de::{self, DeserializeOwned, Visitor};

    /// A deserializer that only records the field names a struct asks for.
    struct FieldNames<'a>(&'a mut Vec<&'static str>);

    impl<'de> Deserializer<'de> for FieldNames<'_> {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            self.0.extend_from_slice(fields);
            Err(de::Error::custom("fields recorded"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
            bytes byte_buf option unit unit_struct newtype_struct seq tuple
            tuple_struct map enum identifier ignored_any
        }
    }

    fn fields<T: DeserializeOwned>() -> Vec<&'static str> {
        let mut v = Vec::new();
        let _ = T::deserialize(FieldNames(&mut v));
        v
    }

    /// (struct, its fields (flattened ones included), producing stage types)
    fn protocol() -> Vec<(&'static str, Vec<&'static str>, &'static [&'static str])> {
        vec![
            ("PackingSummary", fields::<PackingSummary>(), &["packing"]),
            (
                "ElasticRunSummary",
                fields::<ElasticRunSummary>(),
                &["elastic_run"],
            ),
            ("FemSummary", fields::<FemSummary>(), &["fem_reference"]),
            (
                "AlphaFitSummary",
                fields::<AlphaFitSummary>(),
                &["alpha_fit"],
            ),
            (
                "DemTestSummary",
                fields::<DemTestSummary>(),
                &["compression_test", "tension_test", "brazilian_test"],
            ),
            ("GfSummary", fields::<GfSummary>(), &["gf_calibration"]),
        ]
    }

    #[test]
    fn every_field_a_consumer_reads_is_a_declared_summary_key_of_its_producer() {
        let cat = crate::pipeline::catalogue::Catalogue::embedded();
        let mut checked = 0;
        for (name, fields, producers) in protocol() {
            assert!(fields.len() >= 2, "{name}: introspection found {fields:?}");
            for stage in producers {
                let decl = cat.get(stage).expect("declared stage type");
                for f in &fields {
                    let key = decl.summary_key(f);
                    assert!(
                        key.is_some(),
                        "{name}.{f}: `{stage}` declares no summary key `{f}`"
                    );
                    assert!(
                        !key.unwrap().optional,
                        "{name}.{f}: `{stage}` declares `{f}` optional; the field must be Option and not required"
                    );
                    checked += 1;
                }
            }
        }
        // every field of every struct was seen (a `#[serde(flatten)]` would
        // hide a struct's own fields from the introspection)
        assert_eq!(checked, 7 + 10 + 3 + 5 + 3 * 7 + 5, "{checked}");
    }

    #[test]
    fn a_missing_key_is_a_named_error_and_null_reads_as_nan() {
        let input = |summary: Json| InputRef {
            id: "pack".into(),
            stage: "packing".into(),
            summary: summary.as_object().unwrap().clone(),
            ..InputRef::default()
        };
        let full = serde_json::json!({
            "width": 0.05, "height": null, "shape": "disc",
            "coordination_number": 4.1, "coordination_number_bulk": 4.3,
            "polydispersity": 0.0, "boundary_fraction": 0.1
        });
        let s: PackingSummary = input(full.clone()).summary_as().unwrap();
        assert_eq!((s.width, s.shape), (0.05, SpecimenShape::Disc));
        assert!(s.height.is_nan());
        assert_eq!(s.descriptors().bulk_nc, 4.3);
        let mut lacking = full;
        lacking.as_object_mut().unwrap().remove("height");
        let e = input(lacking).summary_as::<PackingSummary>().unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("`pack` (packing)") && msg.contains("missing field `height`"),
            "{msg}"
        );
        assert!(matches!(e, StageError::BadInput(_)));
    }
}
