//! The stage catalogue: one YAML declaration per stage type in `stages/`,
//! embedded in the binary at build time. A declaration names the stage's
//! version, its parameters (type, unit, default, range, doc), its inputs and
//! its outputs. The engine validates pipeline parameters against it before
//! anything runs; `tests/catalogue.rs` checks it against the Rust parameter
//! types of each stage.

use serde::Deserialize;
use serde_json::Value as Json;

macro_rules! declaration {
    ($name:literal) => {
        (
            concat!("stages/", $name, ".yaml"),
            include_str!(concat!("../../stages/", $name, ".yaml")),
        )
    };
}

/// Embedded declarations, in DAG order.
pub const EMBEDDED: &[(&str, &str)] = &[
    declaration!("packing"),
    declaration!("fem_reference"),
    declaration!("elastic_run"),
    declaration!("alpha_fit"),
    declaration!("gf_calibration"),
    declaration!("model_calibration"),
    declaration!("compression_test"),
    declaration!("tension_test"),
    declaration!("brazilian_test"),
    declaration!("fracture_statistics"),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamType {
    Float,
    Int,
    Bool,
    String,
    Enum,
    FloatList,
    Path,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamDecl {
    #[serde(rename = "type")]
    pub ty: ParamType,
    #[serde(default)]
    pub unit: Option<String>,
    #[serde(default)]
    pub default: Option<serde_yaml_ng::Value>,
    /// Allowed values of an `enum`.
    #[serde(default)]
    pub values: Vec<String>,
    #[serde(default)]
    pub min: Option<f64>,
    #[serde(default)]
    pub max: Option<f64>,
    /// `min` itself is not allowed.
    #[serde(default)]
    pub exclusive_min: bool,
    /// `max` itself is not allowed.
    #[serde(default)]
    pub exclusive_max: bool,
    /// `null` is allowed (and is the default unless `default` says otherwise).
    #[serde(default)]
    pub optional: bool,
    /// A value used by tests when the parameter has no default.
    #[serde(default)]
    pub example: Option<serde_yaml_ng::Value>,
    pub doc: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputDecl {
    /// Stage types this input accepts.
    pub stage: Vec<String>,
    /// Gathers every instance of the referenced stages (a reduce).
    #[serde(default)]
    pub many: bool,
    #[serde(default)]
    pub optional: bool,
    pub doc: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputDecl {
    /// File format: parquet (default), vtk, png, svg, json, md.
    #[serde(default = "parquet")]
    pub format: String,
    pub doc: String,
    /// Column name -> "type, unit: meaning", for Parquet outputs.
    #[serde(default)]
    pub columns: serde_yaml_ng::Mapping,
    /// Not every run writes it (e.g. snapshots only when requested).
    #[serde(default)]
    pub optional: bool,
}

/// One declared summary key.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SummaryDecl {
    /// Unit of a dimensional value (none: dimensionless, a count or text).
    #[serde(default)]
    pub unit: Option<String>,
    /// Not every run writes it (e.g. `warning` only when there is one).
    #[serde(default)]
    pub optional: bool,
    pub doc: String,
}

/// A summary declaration written as a bare doc string or as a mapping.
#[derive(Deserialize)]
#[serde(untagged)]
enum SummaryForm {
    Doc(String),
    Full(SummaryDecl),
}

fn parquet() -> String {
    "parquet".into()
}

/// A stage declaration file as written (`stages/NAME.yaml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageFile {
    pub name: String,
    pub version: u32,
    pub doc: String,
    #[serde(default)]
    pub params: serde_yaml_ng::Mapping,
    #[serde(default)]
    pub inputs: serde_yaml_ng::Mapping,
    #[serde(default)]
    pub outputs: serde_yaml_ng::Mapping,
    /// Summary keys the stage reports (name -> doc, or name -> {unit,
    /// optional, doc}).
    #[serde(default)]
    pub summary: serde_yaml_ng::Mapping,
    /// External command stages: argv template. `{out}` is the output
    /// directory, `{inputs.NAME.OUTPUT}` an input file, `{params.NAME}` a
    /// parameter value.
    #[serde(default)]
    pub command: Option<Vec<String>>,
}

/// A parsed stage declaration with its ordered parameter, input and output
/// declarations.
#[derive(Debug, Clone)]
pub struct StageDecl {
    /// The declaration's YAML text (pipeline-local stage types travel with
    /// SLURM job specs).
    pub source: String,
    pub file: String,
    pub name: String,
    pub version: u32,
    pub doc: String,
    pub params: Vec<(String, ParamDecl)>,
    pub inputs: Vec<(String, InputDecl)>,
    pub outputs: Vec<(String, OutputDecl)>,
    pub summary: Vec<(String, SummaryDecl)>,
    pub command: Option<Vec<String>>,
}

impl StageDecl {
    pub fn param(&self, name: &str) -> Option<&ParamDecl> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, d)| d)
    }
    pub fn summary_key(&self, name: &str) -> Option<&SummaryDecl> {
        self.summary.iter().find(|(n, _)| n == name).map(|(_, d)| d)
    }
    pub fn input(&self, name: &str) -> Option<&InputDecl> {
        self.inputs.iter().find(|(n, _)| n == name).map(|(_, d)| d)
    }
    pub fn output(&self, name: &str) -> Option<&OutputDecl> {
        self.outputs.iter().find(|(n, _)| n == name).map(|(_, d)| d)
    }
}

/// Where a declared stage type's code comes from. The `stages` layer hands
/// the catalogue this function ([`Catalogue::with_implementations`]), so the
/// pipeline layer never names a concrete stage.
pub type Implementations = for<'a> fn(&'a StageDecl) -> Option<Box<dyn super::stage::Stage + 'a>>;

/// A catalogue without code: declarations only (enough to plan, to check a
/// pipeline, to read provenance; running a stage then reports that it has no
/// implementation).
fn no_implementations(_: &StageDecl) -> Option<Box<dyn super::stage::Stage + '_>> {
    None
}

/// The declared stage types, and the function that finds their code.
#[derive(Debug, Clone)]
pub struct Catalogue {
    pub stages: Vec<StageDecl>,
    implementations: Implementations,
}

impl Default for Catalogue {
    fn default() -> Self {
        Catalogue {
            stages: Vec::new(),
            implementations: no_implementations,
        }
    }
}

fn ordered<T: for<'de> Deserialize<'de>>(
    file: &str,
    m: &serde_yaml_ng::Mapping,
) -> Result<Vec<(String, T)>, String> {
    let mut out = Vec::with_capacity(m.len());
    for (k, v) in m {
        let k = k
            .as_str()
            .ok_or_else(|| format!("{file}: keys must be strings"))?
            .to_string();
        let d: T =
            serde_yaml_ng::from_value(v.clone()).map_err(|e| format!("{file}: `{k}`: {e}"))?;
        out.push((k, d));
    }
    Ok(out)
}

impl Catalogue {
    /// Parse declarations given as (file name, YAML text).
    pub fn parse(sources: &[(&str, &str)]) -> Result<Self, String> {
        let mut stages = Vec::new();
        for (file, text) in sources {
            let d: StageFile = serde_yaml_ng::from_str(text).map_err(|e| format!("{file}: {e}"))?;
            let params: Vec<(String, ParamDecl)> = ordered(file, &d.params)?;
            for (n, p) in &params {
                if p.ty == ParamType::Enum && p.values.is_empty() {
                    return Err(format!("{file}: enum parameter `{n}` lists no values"));
                }
            }
            let summary = ordered::<SummaryForm>(file, &d.summary)?
                .into_iter()
                .map(|(k, f)| {
                    let decl = match f {
                        SummaryForm::Doc(doc) => SummaryDecl {
                            unit: None,
                            optional: false,
                            doc,
                        },
                        SummaryForm::Full(d) => d,
                    };
                    (k, decl)
                })
                .collect();
            stages.push(StageDecl {
                source: text.to_string(),
                file: file.to_string(),
                name: d.name,
                version: d.version,
                doc: d.doc,
                params,
                inputs: ordered(file, &d.inputs)?,
                outputs: ordered(file, &d.outputs)?,
                summary,
                command: d.command,
            });
        }
        Ok(Catalogue {
            stages,
            implementations: no_implementations,
        })
    }

    /// The same declarations, with their code found by `f`.
    pub fn with_implementations(self, f: Implementations) -> Self {
        Catalogue {
            implementations: f,
            ..self
        }
    }

    /// The code of a declared stage type, if the catalogue has it.
    pub fn implementation<'a>(
        &self,
        decl: &'a StageDecl,
    ) -> Option<Box<dyn super::stage::Stage + 'a>> {
        (self.implementations)(decl)
    }

    /// The built-in declarations (`stages/*.yaml`), without code; the
    /// runnable catalogue is `crate::stages::catalogue()`.
    pub fn embedded() -> Self {
        Self::parse(EMBEDDED).expect("embedded stage catalogue is valid (checked by tests)")
    }

    pub fn get(&self, name: &str) -> Option<&StageDecl> {
        self.stages.iter().find(|s| s.name == name)
    }

    pub fn names(&self) -> Vec<&str> {
        self.stages.iter().map(|s| s.name.as_str()).collect()
    }
}

/// Convert a YAML value to JSON (the engine's canonical value form).
pub fn yaml_to_json(v: &serde_yaml_ng::Value) -> Json {
    use serde_yaml_ng::Value as Y;
    match v {
        Y::Null => Json::Null,
        Y::Bool(b) => Json::Bool(*b),
        Y::Number(n) => {
            if let Some(i) = n.as_i64() {
                Json::from(i)
            } else if let Some(u) = n.as_u64() {
                Json::from(u)
            } else {
                let f = n.as_f64().unwrap_or(f64::NAN);
                // NaN/inf are not JSON: keep them as marker strings so that
                // validation can name them.
                serde_json::Number::from_f64(f)
                    .map(Json::Number)
                    .unwrap_or_else(|| Json::String(format!("{f}")))
            }
        }
        Y::String(s) => Json::String(s.clone()),
        Y::Sequence(s) => Json::Array(s.iter().map(yaml_to_json).collect()),
        Y::Mapping(m) => {
            let mut o = serde_json::Map::new();
            for (k, v) in m {
                let key = match k {
                    Y::String(s) => s.clone(),
                    other => serde_yaml_ng::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .to_string(),
                };
                o.insert(key, yaml_to_json(v));
            }
            Json::Object(o)
        }
        Y::Tagged(t) => yaml_to_json(&t.value),
    }
}

/// Check one parameter value against its declaration and return its
/// canonical form (floats as f64, so `3e10`, `30.0e9` and `30000000000`
/// are the same value). The error is a sentence naming what was expected.
pub fn check_value(decl: &ParamDecl, v: &Json) -> Result<Json, String> {
    if v.is_null() {
        return if decl.optional {
            Ok(Json::Null)
        } else {
            Err("a value is required (null given)".into())
        };
    }
    let range = |x: f64| -> Result<(), String> {
        if let Some(lo) = decl.min {
            if x < lo || (decl.exclusive_min && x == lo) {
                let op = if decl.exclusive_min { ">" } else { "≥" };
                return Err(format!(
                    "{x} is out of range: expected {op} {lo}{}",
                    range_tail(decl)
                ));
            }
        }
        if let Some(hi) = decl.max {
            if x > hi || (decl.exclusive_max && x == hi) {
                let op = if decl.exclusive_max { "<" } else { "≤" };
                return Err(format!("{x} is out of range: expected {op} {hi}"));
            }
        }
        Ok(())
    };
    let as_float = |v: &Json| -> Result<f64, String> {
        match v {
            Json::Number(n) => n.as_f64().ok_or_else(|| "not a number".to_string()),
            Json::String(s) if matches!(s.as_str(), "NaN" | "inf" | "-inf") => {
                Err(format!("{s} is not allowed: expected a finite number"))
            }
            other => Err(format!("expected a number, found {}", kind(other))),
        }
    };
    match decl.ty {
        ParamType::Float => {
            let x = as_float(v)?;
            if !x.is_finite() {
                return Err(format!("{x} is not allowed: expected a finite number"));
            }
            range(x)?;
            Ok(serde_json::Number::from_f64(x).map(Json::Number).unwrap())
        }
        ParamType::Int => match v {
            Json::Number(n) if n.is_i64() || n.is_u64() => {
                range(n.as_f64().unwrap())?;
                Ok(v.clone())
            }
            Json::Number(n)
                if n.as_f64()
                    .is_some_and(|f| f.fract() == 0.0 && f.abs() < 9e15) =>
            {
                let f = n.as_f64().unwrap();
                range(f)?;
                Ok(Json::from(f as i64))
            }
            other => Err(format!("expected an integer, found {}", kind(other))),
        },
        ParamType::Bool => match v {
            Json::Bool(_) => Ok(v.clone()),
            other => Err(format!("expected true or false, found {}", kind(other))),
        },
        ParamType::String | ParamType::Path => match v {
            Json::String(_) => Ok(v.clone()),
            other => Err(format!("expected a string, found {}", kind(other))),
        },
        ParamType::Enum => match v {
            Json::String(s) if decl.values.iter().any(|a| a == s) => Ok(v.clone()),
            other => Err(format!(
                "expected one of {}, found {}",
                decl.values.join(" | "),
                show(other)
            )),
        },
        ParamType::FloatList => match v {
            Json::Array(a) => {
                let mut out = Vec::with_capacity(a.len());
                for (i, e) in a.iter().enumerate() {
                    let x = as_float(e).map_err(|m| format!("element {i}: {m}"))?;
                    range(x).map_err(|m| format!("element {i}: {m}"))?;
                    out.push(serde_json::Number::from_f64(x).map(Json::Number).unwrap());
                }
                Ok(Json::Array(out))
            }
            other => Err(format!("expected a list of numbers, found {}", kind(other))),
        },
    }
}

fn range_tail(decl: &ParamDecl) -> String {
    match decl.max {
        Some(hi) => format!(" and {} {hi}", if decl.exclusive_max { "<" } else { "≤" }),
        None => String::new(),
    }
}

fn kind(v: &Json) -> String {
    match v {
        Json::Null => "null".into(),
        Json::Bool(b) => format!("the boolean {b}"),
        Json::Number(n) => format!("the number {n}"),
        Json::String(s) => format!("the string {s:?}"),
        Json::Array(_) => "a list".into(),
        Json::Object(_) => "a mapping".into(),
    }
}

fn show(v: &Json) -> String {
    match v {
        Json::String(s) => format!("{s:?}"),
        other => kind(other),
    }
}

/// The default value of a parameter in canonical form (None: required).
pub fn default_value(decl: &ParamDecl) -> Option<Json> {
    match &decl.default {
        Some(d) => Some(yaml_to_json(d)),
        None if decl.optional => Some(Json::Null),
        None => None,
    }
}
