//! Pipeline specifications (`pipelines/*.yaml`): parsing, `${NAME}`
//! substitution, `--set` overrides, sweeps, and validation against the
//! catalogue. The result is a [`Plan`]: every stage instance with its
//! resolved, canonical parameters and the instances its inputs come from.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use serde::Deserialize;
use serde_json::Value as Json;

use super::catalogue::{check_value, default_value, yaml_to_json, Catalogue};
use super::params::{Params, SweptKeys};

/// A spec error, with the file and (where known) line and column.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    pub file: String,
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub stage: Option<String>,
    pub key: Option<String>,
    pub message: String,
}

impl std::fmt::Display for SpecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
            if let Some(c) = self.column {
                write!(f, ":{c}")?;
            }
        }
        write!(f, ": ")?;
        match (&self.stage, &self.key) {
            (Some(s), Some(k)) => write!(f, "stage `{s}`, `{k}`: ")?,
            (Some(s), None) => write!(f, "stage `{s}`: ")?,
            (None, Some(k)) => write!(f, "`{k}`: ")?,
            (None, None) => {}
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for SpecError {}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPipeline {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    doc: Option<String>,
    #[serde(default)]
    params: serde_yaml_ng::Mapping,
    /// Pipeline-local stage types (external commands), same schema as
    /// `stages/*.yaml` plus `command:`.
    #[serde(default)]
    stage_types: serde_yaml_ng::Mapping,
    stages: serde_yaml_ng::Mapping,
    /// Named results: path template -> `STAGE.OUTPUT` (see [`Publish`]).
    #[serde(default)]
    publish: serde_yaml_ng::Mapping,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStage {
    uses: String,
    #[serde(default)]
    with: serde_yaml_ng::Mapping,
    #[serde(default)]
    inputs: serde_yaml_ng::Mapping,
    /// Parameter -> list of values. Grid (cartesian product) by default.
    #[serde(default)]
    sweep: serde_yaml_ng::Mapping,
    /// `grid` (default) or `zip` (lists of equal length, taken together).
    #[serde(default)]
    sweep_mode: Option<String>,
    #[serde(default)]
    doc: Option<String>,
    /// Executor settings for this stage (e.g. SLURM resources).
    #[serde(default)]
    executor: serde_yaml_ng::Mapping,
}

/// Where an input comes from: every instance of `stage`, output `output`
/// (None: the stage's only/first output set, i.e. the whole instance).
#[derive(Debug, Clone, PartialEq)]
pub struct InputSource {
    pub stage: String,
    pub output: Option<String>,
}

/// A declared stage of the pipeline (before fan-out into instances).
#[derive(Debug, Clone)]
pub struct StageSpec {
    pub name: String,
    pub uses: String,
    pub doc: Option<String>,
    pub executor: Json,
}

/// One stage instance of the plan.
#[derive(Debug, Clone)]
pub struct Instance {
    /// `name` or `name[k]` for a sweep/fan-out member.
    pub id: String,
    /// Index of the declared stage in [`Plan::stages`].
    pub stage: usize,
    pub uses: String,
    /// Resolved parameters, canonical, defaults filled in (a sweep's
    /// members share what they have in common).
    pub params: Params,
    /// Input name -> (instance index, output name or None) in order.
    pub inputs: BTreeMap<String, Vec<(usize, Option<String>)>>,
}

/// One `publish:` entry: after a run, every instance of `stage` that has
/// output `output` is copied to `template` (relative to the pipeline file's
/// directory) with `{instance}`, `{stage}`, `{index}` and `{key}` filled in.
#[derive(Debug, Clone, PartialEq)]
pub struct Publish {
    pub template: String,
    pub stage: String,
    pub output: String,
}

/// Placeholders a `publish:` path may use.
pub const PUBLISH_PLACEHOLDERS: [&str; 4] = ["instance", "stage", "index", "key"];

impl Publish {
    /// The path for one instance: `index` is its position among the stage's
    /// instances, `key` its key (the first 12 digits are used).
    pub fn path(&self, instance: &str, index: usize, key: &str) -> String {
        self.template
            .replace("{instance}", instance)
            .replace("{stage}", &self.stage)
            .replace("{index}", &index.to_string())
            .replace("{key}", &key[..key.len().min(12)])
    }
}

/// Line and column of the `publish:` entry `template` (best effort).
fn locate_publish(text: &str, template: &str) -> (Option<usize>, Option<usize>) {
    let mut inside = false;
    for (n, l) in text.lines().enumerate() {
        let t = l.trim_start();
        if l.len() == t.len() && !t.is_empty() && !t.starts_with('#') {
            inside = t.starts_with("publish:");
            if inside {
                if let Some(p) = l.find(template) {
                    return (Some(n + 1), Some(p + 1));
                }
                continue;
            }
        }
        if inside {
            if let Some(p) = l.find(template) {
                return (Some(n + 1), Some(p + 1));
            }
        }
    }
    (None, None)
}

/// Check the `publish:` mapping against the declared stages.
#[allow(clippy::result_large_err)] // parsed once per command; the error carries its location
fn parse_publish(
    file: &str,
    text: &str,
    raw: &serde_yaml_ng::Mapping,
    stages: &[StageSpec],
    catalogue: &Catalogue,
    instances_of: impl Fn(usize) -> usize,
) -> Result<Vec<Publish>, SpecError> {
    let mut out = Vec::new();
    for (k, v) in raw {
        let err = |template: &str, message: String| {
            let (line, column) = locate_publish(text, template);
            SpecError {
                file: file.to_string(),
                line,
                column,
                stage: None,
                key: Some(format!("publish: {template}")),
                message,
            }
        };
        let Some(template) = k.as_str() else {
            return Err(err(
                "",
                "keys must be path templates (strings), e.g. \"results/{instance}/series.parquet\""
                    .into(),
            ));
        };
        let Some(target) = v.as_str() else {
            return Err(err(
                template,
                "expected STAGE.OUTPUT (a string), e.g. compression.series".into(),
            ));
        };
        let Some((stage, output)) = target.split_once('.') else {
            return Err(err(
                template,
                format!("`{target}`: expected STAGE.OUTPUT, e.g. compression.series"),
            ));
        };
        let Some(si) = stages.iter().position(|s| s.name == stage) else {
            let names: Vec<&str> = stages.iter().map(|s| s.name.as_str()).collect();
            return Err(err(
                template,
                format!(
                    "`{target}`: no stage named `{stage}` (stages: {})",
                    names.join(", ")
                ),
            ));
        };
        let decl = catalogue
            .get(&stages[si].uses)
            .expect("stage types checked");
        if decl.output(output).is_none() {
            let outs: Vec<&str> = decl.outputs.iter().map(|(n, _)| n.as_str()).collect();
            return Err(err(
                template,
                format!(
                    "`{target}`: stage type `{}` has no output `{output}` (outputs: {})",
                    decl.name,
                    outs.join(", ")
                ),
            ));
        }
        if template.is_empty()
            || template.starts_with('/')
            || template.contains('\0')
            || template.split('/').any(|c| c == ".." || c.is_empty())
        {
            return Err(err(
                template,
                "expected a relative path below the pipeline's directory (no leading `/`, no `..`, no empty component)".into(),
            ));
        }
        let mut rest = template;
        while let Some(open) = rest.find('{') {
            let close = rest[open..].find('}').map(|c| open + c).ok_or_else(|| {
                err(
                    template,
                    "unclosed `{` (placeholders: {instance}, {stage}, {index}, {key})".into(),
                )
            })?;
            let name = &rest[open + 1..close];
            if !PUBLISH_PLACEHOLDERS.contains(&name) {
                return Err(err(
                    template,
                    format!("unknown placeholder `{{{name}}}` (placeholders: {{instance}}, {{stage}}, {{index}}, {{key}})"),
                ));
            }
            rest = &rest[close + 1..];
        }
        let distinct = ["{instance}", "{index}", "{key}"]
            .iter()
            .any(|p| template.contains(p));
        let n = instances_of(si);
        if n > 1 && !distinct {
            return Err(err(
                template,
                format!("stage `{stage}` has {n} instances: the path needs {{instance}}, {{index}} or {{key}} so they do not overwrite each other"),
            ));
        }
        out.push(Publish {
            template: template.to_string(),
            stage: stage.to_string(),
            output: output.to_string(),
        });
    }
    Ok(out)
}

#[derive(Debug, Clone)]
pub struct Plan {
    /// The embedded catalogue plus the pipeline's own `stage_types:`.
    pub catalogue: Catalogue,
    pub file: String,
    pub name: String,
    pub doc: Option<String>,
    pub stages: Vec<StageSpec>,
    pub instances: Vec<Instance>,
    /// The `publish:` entries, checked against the stages and their outputs.
    pub publish: Vec<Publish>,
    /// The `--set` overrides the plan was made with, as given (the report
    /// says whether an override produced its numbers).
    pub overrides: Vec<(String, Json)>,
}

impl Plan {
    pub fn instances_of(&self, stage_name: &str) -> Vec<usize> {
        self.instances
            .iter()
            .enumerate()
            .filter(|(_, i)| self.stages[i.stage].name == stage_name)
            .map(|(k, _)| k)
            .collect()
    }
}

/// Best-effort position of `stages.<stage>.<key>` (or of the stage itself)
/// in the YAML text, for error messages. serde gives positions only for
/// syntax errors, so semantic errors are located by indentation.
pub fn locate(
    text: &str,
    stage: Option<&str>,
    key: Option<&str>,
) -> (Option<usize>, Option<usize>) {
    let lines: Vec<&str> = text.lines().collect();
    let indent = |l: &str| l.len() - l.trim_start().len();
    let is_key = |l: &str, k: &str| {
        let t = l.trim_start();
        t.starts_with(k) && t[k.len()..].trim_start().starts_with(':')
    };
    let Some(stage) = stage else {
        if let Some(k) = key.filter(|k| !k.is_empty()) {
            for (n, l) in lines.iter().enumerate() {
                if let Some(p) = l.find(&format!("{k}:")) {
                    return (Some(n + 1), Some(p + 1));
                }
            }
        }
        return (None, None);
    };
    let mut start = None;
    let mut in_stages = None;
    for (n, l) in lines.iter().enumerate() {
        if l.trim().is_empty() || l.trim_start().starts_with('#') {
            continue;
        }
        match in_stages {
            None if is_key(l, "stages") && indent(l) == 0 => in_stages = Some(n),
            Some(_) if indent(l) > 0 && is_key(l, stage) => {
                start = Some((n, indent(l)));
                break;
            }
            _ => {}
        }
    }
    let Some((s, ind)) = start else {
        return (None, None);
    };
    // An empty key matches everywhere and finds nothing: the stage itself.
    let Some(key) = key.filter(|k| !k.is_empty()) else {
        return (Some(s + 1), Some(ind + 1));
    };
    for (n, l) in lines.iter().enumerate().skip(s + 1) {
        if !l.trim().is_empty() && !l.trim_start().starts_with('#') && indent(l) <= ind {
            break;
        }
        let mut from = 0;
        while let Some(p) = l[from..].find(key) {
            let at = from + p;
            let before_ok = at == 0
                || !l.as_bytes()[at - 1].is_ascii_alphanumeric() && l.as_bytes()[at - 1] != b'_';
            let rest = &l[at + key.len()..];
            if before_ok && rest.trim_start().starts_with(':') {
                return (Some(n + 1), Some(at + 1));
            }
            from = at + key.len();
        }
    }
    (Some(s + 1), Some(ind + 1))
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, stage: Option<&str>, key: Option<&str>, message: impl Into<String>) -> SpecError {
        let (line, column) = locate(self.text, stage, key);
        SpecError {
            file: self.file.to_string(),
            line,
            column,
            stage: stage.map(str::to_string),
            key: key.map(str::to_string),
            message: message.into(),
        }
    }
}

/// Substitute `${NAME}` references. A string that is exactly `${NAME}` takes
/// the shared value itself (typed); inside a longer string it is
/// interpolated as text.
fn substitute(v: &Json, shared: &serde_json::Map<String, Json>) -> Result<Json, String> {
    match v {
        Json::String(s) => {
            if let Some(name) = s.strip_prefix("${").and_then(|r| r.strip_suffix('}')) {
                if !name.contains("${") {
                    return shared
                        .get(name)
                        .cloned()
                        .ok_or_else(|| unknown_ref(name, shared));
                }
            }
            let mut out = String::new();
            let mut rest = s.as_str();
            while let Some(p) = rest.find("${") {
                out.push_str(&rest[..p]);
                let end = rest[p..]
                    .find('}')
                    .ok_or_else(|| format!("unterminated reference in {s:?}"))?;
                let name = &rest[p + 2..p + end];
                let val = shared.get(name).ok_or_else(|| unknown_ref(name, shared))?;
                match val {
                    Json::String(t) => out.push_str(t),
                    other => out.push_str(&other.to_string()),
                }
                rest = &rest[p + end + 1..];
            }
            out.push_str(rest);
            Ok(Json::String(out))
        }
        Json::Array(a) => Ok(Json::Array(
            a.iter()
                .map(|e| substitute(e, shared))
                .collect::<Result<_, _>>()?,
        )),
        other => Ok(other.clone()),
    }
}

fn unknown_ref(name: &str, shared: &serde_json::Map<String, Json>) -> String {
    let known: Vec<&str> = shared.keys().map(String::as_str).collect();
    format!(
        "`${{{name}}}` is not declared under `params:` (declared: {})",
        known.join(", ")
    )
}

/// Parse a `--set` value: YAML scalar syntax (`3e10`, `true`, `hex`, `[1, 2]`).
pub fn parse_override(s: &str) -> Json {
    match serde_yaml_ng::from_str::<serde_yaml_ng::Value>(s) {
        Ok(v) => yaml_to_json(&v),
        Err(_) => Json::String(s.to_string()),
    }
}

/// Memory per plan instance, engine state included: an upper bound (a
/// 10⁵-instance no-op rerun measured 8.4 KiB per instance, and 5.9 KiB
/// since the `last/` index decodes its lines only when looked up).
const PLAN_BYTES_PER_INSTANCE: f64 = 8.6e3;

/// Refuse a plan that would not fit in memory, before its sweep is expanded.
fn check_plan_size(stage: &str, instances: f64) -> Result<(), String> {
    super::limits::check_memory(
        &format!("a plan of {instances:.0} instances (up to and including the sweep of `{stage}`)"),
        instances,
        PLAN_BYTES_PER_INSTANCE,
    )
}

/// A stage or shared-parameter name: non-empty, no white space, none of
/// `forbidden` (characters that `--set STAGE.PARAM`, `${NAME}` substitution,
/// instance names `NAME[k]` or paths give a meaning), not starting with `-`.
fn check_name(what: &str, name: &str, forbidden: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err(format!(
            "empty {what} name (expected a name such as `pack`)"
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || forbidden.contains(*c))
    {
        return Err(format!(
            "{what} name {name:?}: {c:?} is not allowed in a name (letters, digits, `_` and `-`)"
        ));
    }
    if name.starts_with('-') {
        return Err(format!("{what} name {name:?} may not start with `-`"));
    }
    Ok(())
}

/// Parse and validate a pipeline. `overrides` are `stage.param` (or a shared
/// `param` declared under `params:`) -> value.
#[allow(clippy::result_large_err)] // parsed once per command; the error carries its location
pub fn parse(
    file: &str,
    text: &str,
    base: &Catalogue,
    overrides: &[(String, Json)],
) -> Result<Plan, SpecError> {
    let cx = Ctx { file, text };
    let raw = read_raw(&cx)?;
    let catalogue = &local_stage_types(&cx, &raw, base)?;
    let (shared, stage_over) = shared_params(&cx, &raw, overrides)?;
    let (stages, raws) = declared_stages(&cx, &raw, catalogue, &stage_over)?;
    let by_name = StageIndex {
        catalogue,
        stages: &stages,
        index: stages
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.as_str(), i))
            .collect(),
    };
    let edges = input_edges(&cx, &by_name, &raws)?;
    let order = topo_order(&stages, &edges).map_err(|cycle| {
        cx.err(
            Some(&cycle[0]),
            Some("inputs"),
            format!("the inputs form a cycle: {}", cycle.join(" -> ")),
        )
    })?;
    let declared = Declared {
        by_name: &by_name,
        raws: &raws,
        edges: &edges,
        shared: &shared,
        stage_over: &stage_over,
    };
    let instances = expand_instances(&cx, &declared, &order)?;
    let publish = parse_publish(file, text, &raw.publish, &stages, catalogue, |si| {
        instances.iter().filter(|i| i.stage == si).count()
    })?;
    Ok(Plan {
        publish,
        catalogue: catalogue.clone(),
        file: file.to_string(),
        name: raw.name.unwrap_or_else(|| {
            std::path::Path::new(file)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        }),
        doc: raw.doc,
        stages,
        instances,
        overrides: overrides.to_vec(),
    })
}

/// `--set` overrides of stage parameters: (stage, parameter) -> value.
type StageOverrides = HashMap<(String, String), Json>;

/// Per declared stage, its inputs with their sources, in declaration order.
type Edges = Vec<Vec<(String, Vec<InputSource>)>>;

/// The (instance index, output) pairs an input reads.
type Sources = Vec<(usize, Option<String>)>;

/// Per input, the sources it reads.
type InputMap = BTreeMap<String, Sources>;

/// The declared stages by name, with the catalogue that types them.
struct StageIndex<'a> {
    catalogue: &'a Catalogue,
    stages: &'a [StageSpec],
    index: HashMap<&'a str, usize>,
}

/// What expanding the declared stages into instances reads.
struct Declared<'a> {
    by_name: &'a StageIndex<'a>,
    raws: &'a [RawStage],
    edges: &'a Edges,
    shared: &'a serde_json::Map<String, Json>,
    stage_over: &'a StageOverrides,
}

/// The YAML document, with its location on a syntax or schema error.
#[allow(clippy::result_large_err)]
fn read_raw(cx: &Ctx) -> Result<RawPipeline, SpecError> {
    serde_yaml_ng::from_str(cx.text).map_err(|e| {
        let loc = e.location();
        SpecError {
            file: cx.file.to_string(),
            line: loc.as_ref().map(|l| l.line()),
            column: loc.as_ref().map(|l| l.column()),
            stage: None,
            key: None,
            message: e.to_string(),
        }
    })
}

/// The catalogue extended by the pipeline-local stage types.
#[allow(clippy::result_large_err)]
fn local_stage_types(
    cx: &Ctx,
    raw: &RawPipeline,
    base: &Catalogue,
) -> Result<Catalogue, SpecError> {
    let mut catalogue = base.clone();
    for (k, v) in &raw.stage_types {
        let name = k.as_str().unwrap_or_default().to_string();
        let mut decl = v.clone();
        if let serde_yaml_ng::Value::Mapping(m) = &mut decl {
            m.entry("name".into())
                .or_insert_with(|| name.clone().into());
            m.entry("version".into()).or_insert_with(|| 1.into());
            m.entry("doc".into())
                .or_insert_with(|| "external command".into());
        }
        let text = serde_yaml_ng::to_string(&decl).unwrap_or_default();
        let parsed =
            Catalogue::parse(&[(cx.file, &text)]).map_err(|m| cx.err(None, Some(&name), m))?;
        let st = parsed.stages.into_iter().next().unwrap();
        if st.command.is_none() {
            return Err(cx.err(
                None,
                Some(&name),
                "a pipeline-local stage type needs `command:` (an argv list)",
            ));
        }
        if catalogue.get(&name).is_some() {
            return Err(cx.err(
                None,
                Some(&name),
                format!("stage type `{name}` already exists"),
            ));
        }
        catalogue.stages.push(st);
    }
    Ok(catalogue)
}

/// Shared params with the overrides of shared params applied, and the
/// overrides of stage parameters.
#[allow(clippy::result_large_err)]
fn shared_params(
    cx: &Ctx,
    raw: &RawPipeline,
    overrides: &[(String, Json)],
) -> Result<(serde_json::Map<String, Json>, StageOverrides), SpecError> {
    let mut shared = serde_json::Map::new();
    for (k, v) in &raw.params {
        let k = k
            .as_str()
            .ok_or_else(|| cx.err(None, None, "`params` keys must be strings"))?;
        if let Err(m) = check_name("shared parameter", k, ".${}") {
            return Err(cx.err(None, None, m));
        }
        shared.insert(k.to_string(), yaml_to_json(v));
    }
    let mut stage_over: StageOverrides = HashMap::new();
    for (k, v) in overrides {
        match k.split_once('.') {
            Some((s, p)) if s.is_empty() || p.is_empty() => {
                return Err(cx.err(
                    None,
                    None,
                    format!("--set {k}=...: empty stage or parameter name (expected STAGE.PARAM=VALUE)"),
                ))
            }
            Some((s, p)) => {
                stage_over.insert((s.to_string(), p.to_string()), v.clone());
            }
            None if shared.contains_key(k) => {
                shared.insert(k.clone(), v.clone());
            }
            None => {
                return Err(cx.err(
                    None,
                    None,
                    format!("--set {k}=...: expected STAGE.PARAM or a shared parameter declared under `params:`"),
                ))
            }
        }
    }
    Ok((shared, stage_over))
}

/// The declared stages (names, types and executor settings checked), and
/// every `--set STAGE.PARAM` naming one of them.
#[allow(clippy::result_large_err)]
fn declared_stages(
    cx: &Ctx,
    raw: &RawPipeline,
    catalogue: &Catalogue,
    stage_over: &StageOverrides,
) -> Result<(Vec<StageSpec>, Vec<RawStage>), SpecError> {
    let mut stages = Vec::new();
    let mut raws = Vec::new();
    let mut seen = HashMap::new();
    for (k, v) in &raw.stages {
        let name = k
            .as_str()
            .ok_or_else(|| cx.err(None, None, "stage names must be strings"))?
            .to_string();
        if let Err(m) = check_name("stage", &name, ".[]{}$/") {
            return Err(cx.err(None, None, m));
        }
        if seen.insert(name.clone(), ()).is_some() {
            return Err(cx.err(Some(&name), None, format!("duplicate stage name `{name}`")));
        }
        let rs: RawStage = serde_yaml_ng::from_value(v.clone())
            .map_err(|e| cx.err(Some(&name), None, e.to_string()))?;
        if catalogue.get(&rs.uses).is_none() {
            return Err(cx.err(
                Some(&name),
                Some("uses"),
                format!(
                    "unknown stage type `{}` (known: {})",
                    rs.uses,
                    catalogue.names().join(", ")
                ),
            ));
        }
        let executor = yaml_to_json(&serde_yaml_ng::Value::Mapping(rs.executor.clone()));
        if let Err(m) = super::slurm::check_overrides(&executor) {
            return Err(cx.err(Some(&name), Some("executor"), m));
        }
        stages.push(StageSpec {
            name: name.clone(),
            uses: rs.uses.clone(),
            doc: rs.doc.clone(),
            executor,
        });
        raws.push(rs);
    }
    for (s, p) in stage_over.keys() {
        if !seen.contains_key(s) {
            return Err(cx.err(
                None,
                None,
                format!("--set {s}.{p}=...: no stage named `{s}` in this pipeline"),
            ));
        }
    }
    Ok((stages, raws))
}

/// Every declared stage's input edges, validated against the stage types.
#[allow(clippy::result_large_err)]
fn input_edges(cx: &Ctx, by_name: &StageIndex, raws: &[RawStage]) -> Result<Edges, SpecError> {
    let mut edges: Edges = Vec::new();
    for (si, rs) in raws.iter().enumerate() {
        let name = &by_name.stages[si].name;
        let decl = by_name.catalogue.get(&rs.uses).unwrap();
        let mut ins = Vec::new();
        for (k, v) in &rs.inputs {
            let iname = k.as_str().unwrap_or_default().to_string();
            let Some(idecl) = decl.input(&iname) else {
                let known: Vec<&str> = decl.inputs.iter().map(|(n, _)| n.as_str()).collect();
                return Err(cx.err(
                    Some(name),
                    Some(&iname),
                    format!(
                        "stage type `{}` has no input `{iname}` (inputs: {})",
                        rs.uses,
                        known.join(", ")
                    ),
                ));
            };
            let refs = input_refs(cx, name, &iname, v, idecl)?;
            let mut srcs = Vec::new();
            for r in refs {
                srcs.push(input_source(cx, by_name, name, &iname, idecl, r)?);
            }
            ins.push((iname, srcs));
        }
        for (iname, idecl) in &decl.inputs {
            if !idecl.optional && !ins.iter().any(|(n, _)| n == iname) {
                return Err(cx.err(
                    Some(name),
                    Some("inputs"),
                    format!(
                        "missing input `{iname}` ({}: {})",
                        idecl.stage.join(" | "),
                        idecl.doc
                    ),
                ));
            }
        }
        edges.push(ins);
    }
    Ok(edges)
}

/// The references an input gives (`STAGE`, `STAGE.OUTPUT` or a list), a
/// list only for an input that takes many.
#[allow(clippy::result_large_err)]
fn input_refs(
    cx: &Ctx,
    name: &str,
    iname: &str,
    v: &serde_yaml_ng::Value,
    idecl: &super::catalogue::InputDecl,
) -> Result<Vec<String>, SpecError> {
    let refs: Vec<String> = match v {
        serde_yaml_ng::Value::String(s) => vec![s.clone()],
        serde_yaml_ng::Value::Sequence(seq) => seq
            .iter()
            .filter_map(|e| e.as_str().map(str::to_string))
            .collect(),
        _ => {
            return Err(cx.err(
                Some(name),
                Some(iname),
                "expected STAGE, STAGE.OUTPUT or a list of them",
            ))
        }
    };
    if refs.len() > 1 && !idecl.many {
        return Err(cx.err(
            Some(name),
            Some(iname),
            "this input takes one stage, a list was given",
        ));
    }
    Ok(refs)
}

/// One reference of input `iname` of stage `name`, checked: the stage
/// exists, has a type the input takes, and produces the output named.
#[allow(clippy::result_large_err)]
fn input_source(
    cx: &Ctx,
    by_name: &StageIndex,
    name: &str,
    iname: &str,
    idecl: &super::catalogue::InputDecl,
    r: String,
) -> Result<InputSource, SpecError> {
    let (s, o) = match r.split_once('.') {
        Some((s, o)) => (s.to_string(), Some(o.to_string())),
        None => (r.clone(), None),
    };
    let Some(&up) = by_name.index.get(s.as_str()) else {
        return Err(cx.err(
            Some(name),
            Some(iname),
            format!("input refers to `{r}`, but no stage is named `{s}`"),
        ));
    };
    let up_decl = by_name.catalogue.get(&by_name.stages[up].uses).unwrap();
    if !idecl.stage.iter().any(|t| t == &up_decl.name) {
        return Err(cx.err(
            Some(name),
            Some(iname),
            format!(
                "input `{iname}` takes a {} stage, `{s}` is a {}",
                idecl.stage.join(" or "),
                up_decl.name
            ),
        ));
    }
    if let Some(o) = &o {
        if up_decl.output(o).is_none() {
            let outs: Vec<&str> = up_decl.outputs.iter().map(|(n, _)| n.as_str()).collect();
            return Err(cx.err(
                Some(name),
                Some(iname),
                format!(
                    "stage `{s}` ({}) produces no output `{o}` (outputs: {})",
                    up_decl.name,
                    outs.join(", ")
                ),
            ));
        }
    }
    Ok(InputSource {
        stage: s,
        output: o,
    })
}

/// The plan's instances, in topological order of their declared stage.
#[allow(clippy::result_large_err)]
fn expand_instances(cx: &Ctx, d: &Declared, order: &[usize]) -> Result<Vec<Instance>, SpecError> {
    let mut instances: Vec<Instance> = Vec::new();
    let mut of_stage: Vec<Vec<usize>> = vec![Vec::new(); d.by_name.stages.len()];
    for &si in order {
        expand_stage(cx, d, si, &mut instances, &mut of_stage)?;
    }
    Ok(instances)
}

/// The swept parameters of a stage and the value combinations its
/// instances take (one empty combination without a sweep).
struct Sweep {
    keys: Vec<String>,
    combos: Vec<Vec<Json>>,
}

/// The inputs of a stage's instances: at most one input fanning out over
/// a multi-instance upstream stage (one instance per member), the rest fixed.
struct FanOut {
    fan: Option<(String, Sources)>,
    fixed: InputMap,
}

/// Append the instances of declared stage `si`: every sweep combination for
/// every fan-out member.
#[allow(clippy::result_large_err)]
fn expand_stage(
    cx: &Ctx,
    d: &Declared,
    si: usize,
    instances: &mut Vec<Instance>,
    of_stage: &mut [Vec<usize>],
) -> Result<(), SpecError> {
    let rs = &d.raws[si];
    let name = d.by_name.stages[si].name.clone();
    let decl = d.by_name.catalogue.get(&rs.uses).unwrap();
    let given = given_params(d, rs, &name);
    let sweep = sweep(cx, d, rs, &name, &given, instances.len())?;
    let FanOut { fan, fixed } = fan_out(cx, d, si, &name, decl, of_stage)?;
    let combos = &sweep.combos;
    let fan_members: Vec<Option<&(usize, Option<String>)>> = match &fan {
        Some((_, m)) => m.iter().map(Some).collect(),
        None => vec![None],
    };
    let total = combos.len() * fan_members.len();
    check_plan_size(
        &name,
        instances.len() as f64 + combos.len() as f64 * fan_members.len() as f64,
    )
    .map_err(|m| cx.err(Some(&name), Some("sweep"), m))?;
    // What every instance shares is resolved once; each instance then
    // checks only its own swept values.
    let mut fixed_given = given;
    for key in &sweep.keys {
        fixed_given.remove(key);
    }
    let base = Arc::new(resolve_params(
        cx,
        &name,
        decl,
        fixed_given,
        d.shared,
        &sweep.keys,
    )?);
    let swept = SweptKeys::new(&sweep.keys);
    // Instance k is member k / |combos| with combination k % |combos|; each
    // is built on its own (in parallel: a sweep may have 10⁶ members), then
    // appended in order, and the first failing one in that order is named.
    // A member holds the shared base and its own swept values only.
    let build = |k: usize| -> Result<Instance, SpecError> {
        let (member, combo) = (fan_members[k / combos.len()], &combos[k % combos.len()]);
        let params = if sweep.keys.is_empty() {
            Params::shared(base.clone())
        } else {
            let values = sweep
                .keys
                .iter()
                .zip(combo)
                .map(|(key, val)| resolve_param(cx, &name, decl, key, val, d.shared))
                .collect::<Result<Vec<Json>, SpecError>>()?;
            Params::swept(base.clone(), &swept, swept.sorted_values(values))
        };
        let mut inputs = fixed.clone();
        if let (Some((iname, _)), Some((m, out))) = (&fan, member) {
            inputs.insert(iname.clone(), vec![(*m, out.clone())]);
        }
        let id = if total == 1 {
            name.clone()
        } else {
            format!("{name}[{k}]")
        };
        Ok(Instance {
            id,
            stage: si,
            uses: rs.uses.clone(),
            params,
            inputs,
        })
    };
    use rayon::prelude::*;
    let built: Vec<Result<Instance, SpecError>> = (0..total).into_par_iter().map(build).collect();
    instances.reserve(total);
    of_stage[si].reserve(total);
    for inst in built {
        of_stage[si].push(instances.len());
        instances.push(inst?);
    }
    Ok(())
}

/// The parameters a stage sets under `with:`, with its `--set` overrides.
fn given_params(d: &Declared, rs: &RawStage, name: &str) -> serde_json::Map<String, Json> {
    let mut given = serde_json::Map::new();
    for (k, v) in &rs.with {
        let k = k.as_str().unwrap_or_default().to_string();
        given.insert(k, yaml_to_json(v));
    }
    for ((s, p), v) in d.stage_over {
        if s == name {
            given.insert(p.clone(), v.clone());
        }
    }
    given
}

/// The stage's sweep: its lists checked (a `--set` of a swept parameter
/// replaces the sweep), combined by `sweep_mode`; `planned` instances
/// precede it.
#[allow(clippy::result_large_err)]
fn sweep(
    cx: &Ctx,
    d: &Declared,
    rs: &RawStage,
    name: &str,
    given: &serde_json::Map<String, Json>,
    planned: usize,
) -> Result<Sweep, SpecError> {
    let mut sweep_keys = Vec::new();
    let mut sweep_lists = Vec::new();
    for (k, v) in &rs.sweep {
        let k = k.as_str().unwrap_or_default().to_string();
        let list = match yaml_to_json(v) {
            Json::Array(a) if !a.is_empty() => a,
            _ => {
                return Err(cx.err(
                    Some(name),
                    Some(&k),
                    "a sweep takes a non-empty list of values",
                ))
            }
        };
        if d.stage_over.contains_key(&(name.to_string(), k.clone())) {
            // `--set` of a swept parameter replaces the sweep.
            continue;
        }
        if given.contains_key(&k) {
            return Err(cx.err(
                Some(name),
                Some(&k),
                "parameter is both set under `with:` and swept",
            ));
        }
        sweep_keys.push(k);
        sweep_lists.push(list);
    }
    let combos = match rs.sweep_mode.as_deref().unwrap_or("grid") {
        "grid" => {
            let n: f64 = sweep_lists.iter().map(|l| l.len() as f64).product();
            check_plan_size(name, planned as f64 + n)
                .map_err(|m| cx.err(Some(name), Some("sweep"), m))?;
            grid(&sweep_lists)
        }
        "zip" => {
            let n = sweep_lists.first().map_or(1, Vec::len);
            if sweep_lists.iter().any(|l| l.len() != n) {
                return Err(cx.err(
                    Some(name),
                    Some("sweep"),
                    "sweep_mode zip needs lists of equal length",
                ));
            }
            (0..n)
                .map(|i| sweep_lists.iter().map(|l| l[i].clone()).collect())
                .collect()
        }
        other => {
            return Err(cx.err(
                Some(name),
                Some("sweep_mode"),
                format!("expected grid | zip, found {other:?}"),
            ))
        }
    };
    Ok(Sweep {
        keys: sweep_keys,
        combos,
    })
}

/// Fan-out: a single (non-many) input referring to a multi-instance stage.
#[allow(clippy::result_large_err)]
fn fan_out(
    cx: &Ctx,
    d: &Declared,
    si: usize,
    name: &str,
    decl: &super::catalogue::StageDecl,
    of_stage: &[Vec<usize>],
) -> Result<FanOut, SpecError> {
    let mut fan: Option<(String, Vec<_>)> = None;
    let mut fixed: InputMap = BTreeMap::new();
    for (iname, srcs) in &d.edges[si] {
        let idecl = decl.input(iname).unwrap();
        let mut all = Vec::new();
        for src in srcs {
            let up = d.by_name.index[src.stage.as_str()];
            for &inst in &of_stage[up] {
                all.push((inst, src.output.clone()));
            }
        }
        if !idecl.many && all.len() > 1 {
            if fan.is_some() {
                return Err(cx.err(
                    Some(name),
                    Some(iname),
                    "only one input may fan out over a sweep",
                ));
            }
            // Each member gets its own source below: cloning the
            // whole list per member would make a fan-out quadratic.
            fan = Some((iname.clone(), all));
        } else {
            fixed.insert(iname.clone(), all);
        }
    }
    Ok(FanOut { fan, fixed })
}

fn grid(lists: &[Vec<Json>]) -> Vec<Vec<Json>> {
    let mut out: Vec<Vec<Json>> = vec![Vec::new()];
    for l in lists {
        let mut next = Vec::with_capacity(out.len() * l.len());
        for prefix in &out {
            for v in l {
                let mut p = prefix.clone();
                p.push(v.clone());
                next.push(p);
            }
        }
        out = next;
    }
    out
}

/// `given` checked against the stage type and completed with defaults;
/// parameters in `later` are left out (each instance sets them itself,
/// through [`resolve_param`]).
#[allow(clippy::result_large_err)]
fn resolve_params(
    cx: &Ctx,
    stage: &str,
    decl: &super::catalogue::StageDecl,
    given: serde_json::Map<String, Json>,
    shared: &serde_json::Map<String, Json>,
    later: &[String],
) -> Result<serde_json::Map<String, Json>, SpecError> {
    let mut out = serde_json::Map::new();
    for (k, v) in &given {
        let v = resolve_param(cx, stage, decl, k, v, shared)?;
        out.insert(k.clone(), v);
    }
    for (k, pd) in &decl.params {
        if out.contains_key(k) || later.contains(k) {
            continue;
        }
        match default_value(pd) {
            Some(d) => {
                out.insert(k.clone(), check_value(pd, &d).unwrap_or(d));
            }
            None => {
                return Err(cx.err(
                    Some(stage),
                    Some("with"),
                    format!("missing required parameter `{k}`: {}", pd.doc),
                ))
            }
        }
    }
    Ok(out)
}

/// One given parameter, checked against its declaration (shared values
/// substituted, numbers normalised).
#[allow(clippy::result_large_err)]
fn resolve_param(
    cx: &Ctx,
    stage: &str,
    decl: &super::catalogue::StageDecl,
    k: &str,
    v: &Json,
    shared: &serde_json::Map<String, Json>,
) -> Result<Json, SpecError> {
    if k.is_empty() {
        return Err(cx.err(
            Some(stage),
            Some("with"),
            "empty parameter name under `with:` (expected a parameter of the stage type)",
        ));
    }
    let Some(pd) = decl.param(k) else {
        let known: Vec<&str> = decl.params.iter().map(|(n, _)| n.as_str()).collect();
        return Err(cx.err(
            Some(stage),
            Some(k),
            format!(
                "unknown parameter `{k}` for stage type `{}` (parameters: {})",
                decl.name,
                known.join(", ")
            ),
        ));
    };
    let v = substitute(v, shared).map_err(|m| cx.err(Some(stage), Some(k), m))?;
    check_value(pd, &v).map_err(|m| {
        let unit = pd
            .unit
            .as_deref()
            .map(|u| format!(" [{u}]"))
            .unwrap_or_default();
        cx.err(Some(stage), Some(k), format!("{m}{unit}"))
    })
}

/// Kahn's algorithm over declared stages; on a cycle, returns its stages in
/// order.
fn topo_order(
    stages: &[StageSpec],
    edges: &[Vec<(String, Vec<InputSource>)>],
) -> Result<Vec<usize>, Vec<String>> {
    use petgraph::graph::DiGraph;
    let mut g = DiGraph::<usize, ()>::new();
    let nodes: Vec<_> = (0..stages.len()).map(|i| g.add_node(i)).collect();
    let index: HashMap<&str, usize> = stages
        .iter()
        .enumerate()
        .map(|(i, s)| (s.name.as_str(), i))
        .collect();
    for (si, ins) in edges.iter().enumerate() {
        for (_, srcs) in ins {
            for s in srcs {
                g.update_edge(nodes[index[s.stage.as_str()]], nodes[si], ());
            }
        }
    }
    match petgraph::algo::toposort(&g, None) {
        Ok(order) => {
            // Stable: declaration order where the DAG allows it.
            let mut indeg: Vec<usize> = vec![0; stages.len()];
            for e in g.edge_indices() {
                let (_, b) = g.edge_endpoints(e).unwrap();
                indeg[g[b]] += 1;
            }
            let _ = order;
            let mut done = vec![false; stages.len()];
            let mut out = Vec::with_capacity(stages.len());
            while out.len() < stages.len() {
                let next = (0..stages.len())
                    .find(|&i| !done[i] && indeg[i] == 0)
                    .unwrap();
                done[next] = true;
                out.push(next);
                for nb in g.neighbors(nodes[next]) {
                    indeg[g[nb]] -= 1;
                }
            }
            Ok(out)
        }
        Err(c) => {
            let first = g[c.node_id()];
            // Walk the cycle through the strongly connected component,
            // starting from its first declared stage.
            let sccs = petgraph::algo::tarjan_scc(&g);
            let comp = sccs
                .into_iter()
                .find(|c| c.iter().any(|n| g[*n] == first))
                .unwrap_or_default();
            let start = comp.iter().map(|n| g[*n]).min().unwrap_or(first);
            let in_comp = |i: usize| comp.iter().any(|n| g[*n] == i);
            let mut cycle = vec![stages[start].name.clone()];
            let mut cur = start;
            loop {
                let next = g
                    .neighbors(nodes[cur])
                    .map(|n| g[n])
                    .filter(|&i| in_comp(i))
                    .min()
                    .unwrap();
                if next == start {
                    cycle.push(stages[start].name.clone());
                    break;
                }
                cycle.push(stages[next].name.clone());
                cur = next;
                if cycle.len() > stages.len() + 1 {
                    break;
                }
            }
            Err(cycle)
        }
    }
}
