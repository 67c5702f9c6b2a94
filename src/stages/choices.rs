//! The enum-valued stage parameters as types. Each parameter declared
//! `type: enum` in `stages/*.yaml` deserialises into one of these, so a
//! value outside its list is a parse error naming the parameter, never a
//! silent default; each maps onto the numerics' own type where there is one.
//! The spelling of every variant is the one the declarations list (and the
//! one manifests and summaries carry): `name()` gives it back.

use serde::{Deserialize, Serialize};

/// Declares a `Copy` enum deserialised from (and serialised to) its
/// declared spellings, with `name()` returning the spelling.
macro_rules! choice {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
        pub enum $name {
            $($(#[$vm])* #[serde(rename = $text)] $variant),+
        }
        impl $name {
            /// The declared spelling.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }
            /// The variant spelled `text` (as an artifact column carries it).
            pub fn from_name(text: &str) -> Option<Self> {
                match text {
                    $($text => Some($name::$variant),)+
                    _ => None,
                }
            }
        }
    };
}

choice! {
    /// Where an imported packing's box comes from (`method: file`).
    PackingBox {
        /// `width` × `height` as given, coordinates as in the file.
        Given = "given",
        /// The disks' bounding box: coordinates shifted so that
        /// min(x − r) = min(y − r) = 0, W and H its extent.
        Bounds = "bounds",
    }
}

choice! {
    /// The contact stiffness formula (method section 1.1).
    StiffnessFormula {
        /// Uniform disks, eq 1.
        Eq1 = "eq1",
        /// Eq 5 as printed.
        Eq5 = "eq5",
        /// Polydisperse, eq 6.
        Eq6 = "eq6",
        /// `kn` and `ks` given.
        Explicit = "explicit",
    }
}

choice! {
    /// The bond force law of the DEM tests (method sections 2.2 and 2.4).
    BondLawParam {
        /// The paper's linear brittle bond, with the kinetic correction
        /// when `fracture_energy` is given.
        Brittle = "brittle",
        /// Linear to the strength envelope, then softening so that the bond
        /// dissipates a_c·G_f.
        Softening = "softening",
    }
}

choice! {
    /// The section convention (method section 1.3).
    SectionKind {
        /// a_c = π r_s², t = 2 r̄.
        Paper = "paper",
        /// a_c = 2 r_s t.
        Slab = "slab",
    }
}

choice! {
    /// Which law of an `alpha_fit` input gives α (method section 1.4).
    AlphaLaw {
        /// The best leave-one-out law.
        Best = "best",
        /// The paper's power law in N_c.
        Paper = "paper",
        /// The packing's own exact α_i.
        Exact = "exact",
    }
}

choice! {
    /// How an elastic run loads the top of the specimen.
    LoadKind {
        /// Equal-per-width forces on the top particles.
        Traction = "traction",
        /// A rigid platen.
        Platen = "platen",
    }
}

choice! {
    /// The bottom boundary of an elastic run or an FEM reference.
    BottomKind {
        /// ux = uy = 0.
        Fixed = "fixed",
        /// uy = 0, one point pinned horizontally.
        Roller = "roller",
    }
}

choice! {
    /// The elastic solver.
    SolverKind {
        /// Direct sparse Cholesky.
        Static = "static",
        /// Explicit damped dynamic relaxation.
        Relaxation = "relaxation",
    }
}

choice! {
    /// Which tensile test a model calibration measures σ_t with.
    TensileTest {
        /// `brazilian_test` on disc packings.
        Brazilian = "brazilian",
        /// `tension_test` on the rectangular packings.
        Direct = "direct",
    }
}

choice! {
    /// The FEM reference's plane condition.
    PlaneKind {
        Strain = "strain",
        Stress = "stress",
    }
}

choice! {
    /// The FEM reference's triangles.
    ElementsKind {
        /// T3, constant strain.
        Linear = "linear",
        /// T6.
        Quadratic = "quadratic",
    }
}

choice! {
    /// How the FEM reference splits a grid cell into triangles.
    PatternKind {
        Alternating = "alternating",
        Uniform = "uniform",
        CrissCross = "crisscross",
    }
}

choice! {
    /// Which state of a compression run the fracture statistics describe.
    FractureState {
        /// The end of the run.
        End = "end",
        /// An axial strain (`strain`).
        Strain = "strain",
        /// A post-peak axial microstrain (`microstrain`).
        PostPeak = "post_peak",
    }
}

choice! {
    /// How a packing is made.
    PackingMethod {
        Random = "random",
        Lattice = "lattice",
        File = "file",
    }
}

choice! {
    /// The specimen's outline (method section 4.4).
    SpecimenShape {
        /// W × H, for compression, tension and the elastic runs.
        Rectangle = "rectangle",
        /// A disc of diameter D, for the Brazilian test.
        Disc = "disc",
    }
}

choice! {
    /// The lattice of `method: lattice`.
    LatticeKind {
        Hex = "hex",
        Square = "square",
    }
}

choice! {
    /// The radius distribution of `method: random`.
    DistributionKind {
        Constant = "constant",
        Uniform = "uniform",
        UniformMeanStd = "uniform_mean_std",
    }
}

choice! {
    /// The FEM energy an α fit divides by.
    FemEnergy {
        /// The specimen alone.
        Sample = "sample",
        /// Specimen plus plates.
        Total = "total",
    }
}

choice! {
    /// What a G_f calibration curve's two columns hold.
    CurveKind {
        StressStrain = "stress_strain",
        ForceDisplacement = "force_displacement",
    }
}

impl From<LoadKind> for crate::elastic::Load {
    fn from(k: LoadKind) -> Self {
        match k {
            LoadKind::Traction => crate::elastic::Load::Traction,
            LoadKind::Platen => crate::elastic::Load::Platen,
        }
    }
}

impl From<BottomKind> for crate::model::Bottom {
    fn from(k: BottomKind) -> Self {
        match k {
            BottomKind::Fixed => crate::model::Bottom::Fixed,
            BottomKind::Roller => crate::model::Bottom::Roller,
        }
    }
}

impl From<PlaneKind> for crate::fem::Plane {
    fn from(k: PlaneKind) -> Self {
        match k {
            PlaneKind::Strain => crate::fem::Plane::Strain,
            PlaneKind::Stress => crate::fem::Plane::Stress,
        }
    }
}

impl From<PlaneKind> for crate::calibration::lab::Plane {
    fn from(k: PlaneKind) -> Self {
        match k {
            PlaneKind::Strain => crate::calibration::lab::Plane::Strain,
            PlaneKind::Stress => crate::calibration::lab::Plane::Stress,
        }
    }
}

impl From<ElementsKind> for crate::fem::ElementKind {
    fn from(k: ElementsKind) -> Self {
        match k {
            ElementsKind::Linear => crate::fem::ElementKind::Linear,
            ElementsKind::Quadratic => crate::fem::ElementKind::Quadratic,
        }
    }
}

impl From<PatternKind> for crate::fem::Pattern {
    fn from(k: PatternKind) -> Self {
        match k {
            PatternKind::Alternating => crate::fem::Pattern::Alternating,
            PatternKind::Uniform => crate::fem::Pattern::Uniform,
            PatternKind::CrissCross => crate::fem::Pattern::CrissCross,
        }
    }
}

impl SectionKind {
    /// The section with the slab thickness `t` (m) it needs.
    pub fn section(self, t: f64) -> crate::model::Section {
        match self {
            SectionKind::Paper => crate::model::Section::Paper,
            SectionKind::Slab => crate::model::Section::Slab { thickness: t },
        }
    }
}

impl StiffnessFormula {
    /// The stiffness, with `kn`/`ks` (N/m) required by `explicit` only.
    pub fn stiffness(
        self,
        kn: Option<f64>,
        ks: Option<f64>,
    ) -> Result<crate::model::Stiffness, crate::pipeline::stage::StageError> {
        use crate::model::Stiffness;
        use crate::pipeline::stage::StageError;
        Ok(match self {
            StiffnessFormula::Eq1 => Stiffness::Eq1,
            StiffnessFormula::Eq5 => Stiffness::Eq5,
            StiffnessFormula::Eq6 => Stiffness::Eq6,
            StiffnessFormula::Explicit => Stiffness::Explicit {
                kn: kn.ok_or_else(|| {
                    StageError::bad("parameter `kn` is required with stiffness explicit")
                })?,
                ks: ks.ok_or_else(|| {
                    StageError::bad("parameter `ks` is required with stiffness explicit")
                })?,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every declared `type: enum` parameter of the built-in stage types
    /// has exactly the spellings of its Rust type, so neither can drift.
    #[test]
    fn declared_enum_values_are_the_types_spellings() {
        fn names<T: serde::de::DeserializeOwned + Copy>(
            values: &[&str],
            name: fn(T) -> &'static str,
        ) -> Vec<String> {
            values
                .iter()
                .map(|v| {
                    let t: T = serde_json::from_value(serde_json::json!(v))
                        .unwrap_or_else(|e| panic!("`{v}` does not parse: {e}"));
                    name(t).to_string()
                })
                .collect()
        }
        let cat = crate::pipeline::catalogue::Catalogue::embedded();
        let check = |stage: &str, param: &str, parsed: &dyn Fn(&[&str]) -> Vec<String>| {
            let decl = cat.get(stage).unwrap_or_else(|| panic!("no stage {stage}"));
            let p = decl
                .param(param)
                .unwrap_or_else(|| panic!("{stage}.{param} not declared"));
            let values: Vec<&str> = p.values.iter().map(String::as_str).collect();
            assert!(!values.is_empty(), "{stage}.{param} is not an enum");
            assert_eq!(parsed(&values), values, "{stage}.{param}");
        };
        for s in ["elastic_run", "compression_test", "tension_test"] {
            check(s, "stiffness", &|v| names(v, StiffnessFormula::name));
            check(s, "section", &|v| names(v, SectionKind::name));
            check(s, "alpha_law", &|v| names(v, AlphaLaw::name));
        }
        check("elastic_run", "load", &|v| names(v, LoadKind::name));
        check("elastic_run", "bottom", &|v| names(v, BottomKind::name));
        check("elastic_run", "solver", &|v| names(v, SolverKind::name));
        check("fem_reference", "bottom", &|v| names(v, BottomKind::name));
        check("fem_reference", "plane", &|v| names(v, PlaneKind::name));
        check("fem_reference", "elements", &|v| {
            names(v, ElementsKind::name)
        });
        check("fem_reference", "pattern", &|v| names(v, PatternKind::name));
        check("fracture_statistics", "state", &|v| {
            names(v, FractureState::name)
        });
        check("packing", "method", &|v| names(v, PackingMethod::name));
        check("packing", "lattice", &|v| names(v, LatticeKind::name));
        check("packing", "shape", &|v| names(v, SpecimenShape::name));
        check("packing", "box", &|v| names(v, PackingBox::name));
        check("model_calibration", "tensile_test", &|v| {
            names(v, TensileTest::name)
        });
        check("model_calibration", "plane", &|v| names(v, PlaneKind::name));
        for s in ["compression_test", "tension_test", "brazilian_test"] {
            check(s, "bond_law", &|v| names(v, BondLawParam::name));
        }
        check("packing", "distribution", &|v| {
            names(v, DistributionKind::name)
        });
        check("alpha_fit", "fem_energy", &|v| names(v, FemEnergy::name));
        check("gf_calibration", "curve_kind", &|v| {
            names(v, CurveKind::name)
        });
        // and a value outside the list is an error, not a default
        assert!(serde_json::from_value::<StiffnessFormula>(serde_json::json!("eq7")).is_err());
        assert!(serde_json::from_value::<SectionKind>(serde_json::json!("Slab")).is_err());
    }

    /// A material artifact's `section` and `bond_law` columns were once
    /// matched by hand, and an unknown `bond_law` silently kept the stage's
    /// own law: `from_name` is `name`'s inverse and rejects the rest.
    #[test]
    fn from_name_inverts_name_and_rejects_other_spellings() {
        for v in [SectionKind::Paper, SectionKind::Slab] {
            assert_eq!(SectionKind::from_name(v.name()), Some(v));
        }
        for v in [BondLawParam::Brittle, BondLawParam::Softening] {
            assert_eq!(BondLawParam::from_name(v.name()), Some(v));
        }
        assert_eq!(SectionKind::from_name("Slab"), None);
        assert_eq!(BondLawParam::from_name("soft"), None);
    }
}
