//! `bpmcal audit`: a one-page Markdown provenance statement of an artifact,
//! rendered from the lineage tree ([`super::lineage::lineage`]) alone.
//!
//! [`statement`] is a pure function of the tree and the catalogue (for the
//! declared defaults and the current stage versions): no I/O, so it is
//! tested on hand-written trees. It says what the artifact traces back to
//! (lab curves and lab sheets, with their content hashes), which packings
//! (method, seed, count, N_c), which α (law, validated range, source),
//! which bond law, which code (bpmcal and stage versions) and the key of
//! every instance.

use std::fmt::Write as _;

use serde_json::Value as Json;

use super::catalogue::Catalogue;

/// One instance of the lineage, met once.
struct Node<'a> {
    v: &'a Json,
    /// `None`: declared in a pipeline; `Some(parent)`: a dynamic instance
    /// the parent instance asked for.
    parent: Option<String>,
}

impl Node<'_> {
    fn s(&self, k: &str) -> &str {
        self.v[k].as_str().unwrap_or("?")
    }
    fn stage(&self) -> &str {
        self.s("stage")
    }
    fn instance(&self) -> &str {
        self.s("instance")
    }
    fn key(&self) -> &str {
        self.v["key"].as_str().unwrap_or("")
    }
    fn kp(&self) -> String {
        format!("`{}`", prefix(self.key()))
    }
    fn param(&self, k: &str) -> &Json {
        &self.v["params"][k]
    }
    fn summary(&self, k: &str) -> &Json {
        &self.v["summary"][k]
    }
    /// The instance's name with its key prefix, as in every table.
    fn name(&self) -> String {
        format!("`{}` {}", self.instance(), self.kp())
    }
}

/// The first 12 hex digits of a key or hash.
fn prefix(k: &str) -> &str {
    &k[..12.min(k.len())]
}

/// A value for a table cell: numbers in five significant digits, strings
/// as they are, null `–`, escaped for a Markdown table.
fn val(v: &Json) -> String {
    match v {
        Json::Null => "–".into(),
        other => super::lineage::short_digits(other, 4, 5),
    }
    .replace('|', "\\|")
    .replace('\n', " ")
}

/// A parameter's value, or its declared default when the manifest has none.
fn param_or_default(n: &Node, k: &str, catalogue: &Catalogue) -> Json {
    match n.param(k) {
        Json::Null => catalogue
            .get(n.stage())
            .and_then(|d| d.param(k))
            .and_then(super::catalogue::default_value)
            .unwrap_or(Json::Null),
        v => v.clone(),
    }
}

fn table(out: &mut String, head: &[&str], rows: &[Vec<String>]) {
    let _ = writeln!(out, "| {} |", head.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(head.len()));
    for r in rows {
        let _ = writeln!(out, "| {} |", r.join(" | "));
    }
    out.push('\n');
}

/// Every instance of the tree once, depth first (inputs before dynamic
/// children), and the keys the store does not hold.
fn collect<'a>(
    v: &'a Json,
    parent: Option<String>,
    seen: &mut std::collections::HashSet<String>,
    nodes: &mut Vec<Node<'a>>,
    missing: &mut Vec<String>,
) {
    let key = v["key"].as_str().unwrap_or("").to_string();
    if v["params"].is_null() {
        if v["note"].as_str() == Some("instance not in this store") && !missing.contains(&key) {
            missing.push(key);
        }
        return;
    }
    if !seen.insert(key) {
        return;
    }
    nodes.push(Node {
        v,
        parent: parent.clone(),
    });
    let me = v["instance"].as_str().unwrap_or("?").to_string();
    for list in v["inputs"].as_object().into_iter().flatten().map(|x| x.1) {
        for e in list.as_array().into_iter().flatten() {
            if e["from"].is_object() {
                collect(&e["from"], parent.clone(), seen, nodes, missing);
            }
        }
    }
    for c in v["dynamic"].as_array().into_iter().flatten() {
        collect(c, Some(me.clone()), seen, nodes, missing);
    }
}

/// The provenance statement of the artifact whose lineage is `tree`.
pub fn statement(tree: &Json, catalogue: &Catalogue) -> String {
    let mut nodes = Vec::new();
    let mut missing = Vec::new();
    let mut seen = std::collections::HashSet::new();
    collect(
        &tree["produced_by"],
        None,
        &mut seen,
        &mut nodes,
        &mut missing,
    );
    let mut s = String::new();
    let file = tree["file"].as_str().unwrap_or("?");
    let name = std::path::Path::new(file)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| file.to_string());
    let _ = writeln!(s, "# Provenance of `{name}`\n");
    let blake = tree["blake3"].as_str().unwrap_or("");
    let dynamic = nodes.iter().filter(|n| n.parent.is_some()).count();
    let _ = write!(
        s,
        "Output `{}` of a `{}` stage, file `{file}` (blake3 of its bytes `{blake}`)",
        tree["output"].as_str().unwrap_or("?"),
        tree["stage"].as_str().unwrap_or("?"),
    );
    match nodes.first() {
        Some(top) => {
            let _ = writeln!(
                s,
                ", produced by instance `{}` of pipeline `{}` with key `{}`. Its lineage holds {} instances, this one included ({} of them dynamic, run by a stage for itself), every one identified by its key: the hash of its stage type, stage version, parameters and the content hashes of its inputs, so the same key means the same result.\n",
                top.instance(),
                top.s("pipeline"),
                top.key(),
                nodes.len(),
                dynamic
            );
        }
        None => {
            let _ = writeln!(
                s,
                ". Its producing instance `{}` is not in this store: nothing more can be said.\n",
                tree["produced_by"]["key"].as_str().unwrap_or("?")
            );
        }
    }
    lab_data(&nodes, &mut s);
    packings(&nodes, catalogue, &mut s);
    alpha(&nodes, &mut s);
    bond_law(&nodes, catalogue, &mut s);
    code(&nodes, catalogue, &mut s);
    instances(&nodes, &missing, &mut s);
    s
}

/// "Lab data": the files the lineage reads (a G_f calibration's experiment
/// curve, an imported packing) with their content hashes, and the targets
/// of every model calibration.
fn lab_data(nodes: &[Node], s: &mut String) {
    s.push_str("## Lab data\n\n");
    let mut any = false;
    for n in nodes {
        for (input, list) in n.v["inputs"].as_object().into_iter().flatten() {
            let Some(param) = input.strip_prefix("file:") else {
                continue;
            };
            for e in list.as_array().into_iter().flatten() {
                any = true;
                let what = match (n.stage(), param) {
                    ("gf_calibration", "curve") => "the experiment curve",
                    ("packing", "file") => "an imported packing",
                    _ => "a file",
                };
                let mut line = format!(
                    "- {what} of {} `{}`: `{}` (`{param}`), blake3 `{}`",
                    n.stage(),
                    n.instance(),
                    val(n.param(param)),
                    e["blake3"].as_str().unwrap_or("?")
                );
                if n.stage() == "gf_calibration" {
                    let _ = write!(
                        line,
                        "; {}, x `{}` in {}, y `{}` in {}, integrated to ε = {}",
                        val(n.param("curve_kind")),
                        val(n.param("x_column")),
                        val(n.param("x_unit")),
                        val(n.param("y_column")),
                        val(n.param("y_unit")),
                        val(n.param("final_strain"))
                    );
                    if let Some(g) = n.summary("gf").as_f64() {
                        let _ = write!(
                            line,
                            " → G_f = {} ± {} J/m²",
                            val(&Json::from(g)),
                            val(n.summary("gf_std"))
                        );
                    }
                }
                let _ = writeln!(s, "{line}");
            }
        }
        if n.stage() == "model_calibration" {
            any = true;
            let targets: Vec<String> = n.v["params"]
                .as_object()
                .into_iter()
                .flatten()
                .filter(|(k, v)| k.starts_with("target_") && !v.is_null())
                .map(|(k, v)| {
                    let t = k.trim_start_matches("target_");
                    match n.param(&format!("{t}_tolerance")) {
                        Json::Null => format!("{t} = {}", val(v)),
                        tol => format!("{t} = {} (tolerance {})", val(v), val(tol)),
                    }
                })
                .collect();
            let _ = writeln!(
                s,
                "- the lab sheet of model_calibration `{}` {}: {}; converged {}{}{}",
                n.instance(),
                n.kp(),
                if targets.is_empty() {
                    "no targets".to_string()
                } else {
                    targets.join(", ")
                },
                val(n.summary("converged")),
                match n.summary("conflict") {
                    Json::String(c) => format!("; conflict: {}", val(&Json::from(c.as_str()))),
                    _ => String::new(),
                },
                match n.summary("unmet") {
                    Json::String(u) => format!("; not met: {}", val(&Json::from(u.as_str()))),
                    _ => String::new(),
                }
            );
        }
    }
    if !any {
        s.push_str("None: this artifact traces back to no lab curve, lab sheet or imported file; every input is generated from the parameters below.\n");
    }
    s.push('\n');
}

/// "Packings": method, seed, count and the measured N, N_c, φ of each.
fn packings(nodes: &[Node], catalogue: &Catalogue, s: &mut String) {
    s.push_str("## Packings\n\n");
    let rows: Vec<Vec<String>> = nodes
        .iter()
        .filter(|n| n.stage() == "packing")
        .map(|n| {
            let p = |k: &str| val(&param_or_default(n, k, catalogue));
            let method = param_or_default(n, "method", catalogue);
            let method = match method.as_str() {
                Some("random") => format!("random, {}", p("distribution")),
                Some("lattice") => format!("lattice, {}", p("lattice")),
                _ => val(&method),
            };
            vec![
                n.name(),
                match &n.parent {
                    Some(up) => format!("dynamic (of `{up}`)"),
                    None => "declared".into(),
                },
                method,
                p("shape"),
                p("seed"),
                p("count"),
                val(n.summary("particles")),
                val(n.summary("coordination_number")),
                val(n.summary("packing_fraction")),
                p("tol"),
            ]
        })
        .collect();
    if rows.is_empty() {
        s.push_str("None in this lineage.\n\n");
        return;
    }
    table(
        s,
        &[
            "packing (key)",
            "role",
            "method",
            "shape",
            "seed",
            "count",
            "N",
            "N_c",
            "φ",
            "bond tol",
        ],
        &rows,
    );
}

/// "α": the fits (law, R, α = 1, validated range) and where each test and
/// elastic run took its α from.
fn alpha(nodes: &[Node], s: &mut String) {
    s.push_str("## Stiffness correction α\n\n");
    let mut any = false;
    for n in nodes.iter().filter(|n| n.stage() == "alpha_fit") {
        any = true;
        let r = &n.v["summary"]["validated_range"];
        let range = |k: &str| match r[k].as_array() {
            Some(a) if a.len() == 2 => format!("[{}, {}]", val(&a[0]), val(&a[1])),
            _ => "–".into(),
        };
        let _ = writeln!(
            s,
            "- α fit {}: L_p = a·N_c^−b with a = {}, b = {}, R = {}; α = {}·N_c^−b, α = 1 at N_c = {}; {} packings; validated range N_c {}, polydispersity {}; best law by leave-one-out `{}` (worst held-out deviation {}); worst |L_p/L_e − 1| after calibration {}.",
            n.name(),
            val(n.summary("a")),
            val(n.summary("b")),
            val(n.summary("r")),
            val(n.summary("alpha_c")),
            val(n.summary("nc_at_alpha_1")),
            val(n.summary("packings")),
            range("coordination_number"),
            range("polydispersity"),
            val(n.summary("best_predictor")),
            val(n.summary("worst_deviation_best")),
            val(n.summary("worst_calibrated_deviation")),
        );
    }
    if any {
        s.push('\n');
    }
    let rows: Vec<Vec<String>> = nodes
        .iter()
        .filter(|n| !n.summary("alpha_source").is_null() || !n.summary("alpha").is_null())
        .filter(|n| n.stage() != "alpha_fit")
        .map(|n| {
            vec![
                n.name(),
                n.stage().to_string(),
                val(n.summary("alpha")),
                val(n.summary("alpha_source")),
                val(n.summary("alpha_detail")),
            ]
        })
        .collect();
    if !rows.is_empty() {
        any = true;
        table(
            s,
            &["instance (key)", "stage", "α", "source", "detail"],
            &rows,
        );
    }
    if !any {
        s.push_str("None in this lineage.\n\n");
    }
}

/// "Bond law": the bond model of every DEM test of the lineage.
fn bond_law(nodes: &[Node], catalogue: &Catalogue, s: &mut String) {
    s.push_str("## Bond law\n\n");
    let dem = ["compression_test", "tension_test", "brazilian_test"];
    let rows: Vec<Vec<String>> = nodes
        .iter()
        .filter(|n| dem.contains(&n.stage()))
        .map(|n| {
            let p = |k: &str| val(&param_or_default(n, k, catalogue));
            vec![
                n.name(),
                n.stage().to_string(),
                p("bond_law"),
                p("fracture_energy"),
                p("tensile_strength"),
                p("cohesion"),
                p("friction_angle"),
                p("E"),
                p("nu"),
                val(n.summary("ks_kn")),
                val(n.summary("material_source")),
            ]
        })
        .collect();
    if rows.is_empty() {
        s.push_str("No DEM test in this lineage.\n\n");
        return;
    }
    table(
        s,
        &[
            "test (key)",
            "stage",
            "bond_law",
            "G_f (J/m²)",
            "σ_b (Pa)",
            "c (Pa)",
            "φ_f (°)",
            "E (Pa)",
            "ν",
            "ks/kn",
            "material from",
        ],
        &rows,
    );
    s.push_str("`brittle` is the paper's linear bond deleted at the strength envelope (with a G_f, the kinetic correction of eqs 9–11); `softening` puts G_f in the force law (docs/method.md, sections 2.2 and 2.4).\n\n");
}

/// "Code": the bpmcal versions the manifests record and each stage type's
/// version, against the version this bpmcal declares.
fn code(nodes: &[Node], catalogue: &Catalogue, s: &mut String) {
    s.push_str("## Code\n\n");
    let mut versions: Vec<String> = nodes
        .iter()
        .map(|n| {
            n.v["bpmcal_version"]
                .as_str()
                .unwrap_or("unrecorded")
                .to_string()
        })
        .collect();
    versions.sort();
    versions.dedup();
    let _ = writeln!(
        s,
        "bpmcal {} (the crate version each manifest records); the git commit is not recorded in the manifests. An instance's key holds its stage version, not the bpmcal version.\n",
        versions.join(", ")
    );
    let mut stages: Vec<(String, String)> = nodes
        .iter()
        .map(|n| (n.stage().to_string(), val(&n.v["version"])))
        .collect();
    stages.sort();
    stages.dedup();
    let rows: Vec<Vec<String>> = stages
        .into_iter()
        .map(|(st, v)| {
            let now = catalogue
                .get(&st)
                .map(|d| d.version.to_string())
                .unwrap_or_else(|| "not in the catalogue".into());
            let same = if now == v { "yes" } else { "no: stale" };
            vec![format!("`{st}`"), v, now, same.to_string()]
        })
        .collect();
    table(
        s,
        &[
            "stage type",
            "version recorded",
            "version of this bpmcal",
            "current",
        ],
        &rows,
    );
}

/// "Instances": every instance with its full key.
fn instances(nodes: &[Node], missing: &[String], s: &mut String) {
    s.push_str("## Instances\n\n");
    let rows: Vec<Vec<String>> = nodes
        .iter()
        .map(|n| {
            vec![
                format!("`{}`", n.instance()),
                n.stage().to_string(),
                match &n.parent {
                    Some(up) => format!("dynamic (of `{up}`)"),
                    None => format!("pipeline `{}`", n.s("pipeline")),
                },
                format!("`{}`", n.key()),
                n.s("finished").to_string(),
            ]
        })
        .collect();
    table(s, &["instance", "stage", "from", "key", "finished"], &rows);
    for k in missing {
        let _ = writeln!(s, "- key `{k}`: not in this store (its manifest is gone)");
    }
    if !missing.is_empty() {
        s.push('\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn node(stage: &str, inst: &str, key: &str, params: Json, summary: Json, inputs: Json) -> Json {
        json!({"key": key, "stage": stage, "version": 3, "instance": inst, "pipeline": "p",
               "bpmcal_version": "0.1.0", "params": params, "summary": summary,
               "finished": "2026-01-01T00:00:00Z", "ran_on": {}, "inputs": inputs, "dynamic": []})
    }

    /// A G_f calibration whose template is a softening tension test on a
    /// random packing: the curve's hash, the packing's seed, the bond law,
    /// the versions and the keys are all in the statement.
    #[test]
    fn statement_names_the_curve_packings_bond_law_versions_and_keys() {
        let pack = node(
            "packing",
            "gp",
            &"a1".repeat(32),
            json!({"method": "random", "distribution": "uniform", "seed": 5, "count": null, "tol": 0.0}),
            json!({"particles": 812, "coordination_number": 4.2, "packing_fraction": 0.9}),
            json!({}),
        );
        let mut tmpl = node(
            "tension_test",
            "tmpl",
            &"b2".repeat(32),
            json!({"bond_law": "softening", "fracture_energy": 1.0, "alpha": 1.2}),
            json!({"alpha": 1.2, "alpha_source": "parameter", "alpha_detail": "alpha = 1.2"}),
            json!({"packing": [{"blake3": "c".repeat(64), "from": pack}]}),
        );
        tmpl["version"] = json!(999);
        let gf = node(
            "gf_calibration",
            "gf",
            &"d3".repeat(32),
            json!({"curve": "curve.csv", "curve_kind": "stress_strain", "x_column": "strain", "x_unit": "1", "y_column": "stress", "y_unit": "Pa", "final_strain": 3.0e-4}),
            json!({"gf": 7.9, "gf_std": 0.6}),
            json!({"template": [{"blake3": "e".repeat(64), "from": tmpl}],
                   "file:curve": [{"blake3": "f".repeat(64), "from": "a source file"}]}),
        );
        let tree = json!({"file": "/s/objects/ab/abcd.parquet", "blake3": "9".repeat(64),
                          "stage": "gf_calibration", "output": "history", "produced_by": gf});
        let md = statement(&tree, &Catalogue::embedded());
        println!("{md}");
        assert!(md.starts_with("# Provenance of `abcd.parquet`"), "{md}");
        assert!(
            md.contains(&format!(
                "`curve.csv` (`curve`), blake3 `{}`",
                "f".repeat(64)
            )),
            "{md}"
        );
        assert!(md.contains("→ G_f = 7.9 ± 0.6 J/m²"), "{md}");
        // The packing row: its key prefix, random uniform, seed 5, N, N_c.
        let row = md
            .lines()
            .find(|l| l.starts_with("| `gp` "))
            .unwrap_or_else(|| panic!("no packing row:\n{md}"));
        assert!(row.contains(&format!("`{}`", "a1".repeat(6))), "{row}");
        assert!(
            row.contains("| random, uniform | rectangle | 5 | – | 812 | 4.2 | 0.9 | 0 |"),
            "{row}"
        );
        let row = md
            .lines()
            .find(|l| l.starts_with("| `tmpl` ") && l.contains("softening"))
            .unwrap_or_else(|| panic!("no bond-law row:\n{md}"));
        assert!(row.contains("| tension_test | softening | 1 |"), "{row}");
        assert!(
            md.contains("| `tmpl` `b2b2b2b2b2b2` | tension_test | 1.2 | parameter |"),
            "{md}"
        );
        // The template's version 999 is not the catalogue's: stale.
        assert!(md.contains("| `tension_test` | 999 |"), "{md}");
        assert!(md.contains("| no: stale |"), "{md}");
        assert!(md.contains("bpmcal 0.1.0"), "{md}");
        for k in ["a1", "b2", "d3"] {
            assert!(md.contains(&format!("| `{}` |", k.repeat(32))), "{k}: {md}");
        }
    }

    #[test]
    fn statement_lists_lab_targets_alpha_laws_and_missing_instances() {
        let fit = node(
            "alpha_fit",
            "alpha",
            &"11".repeat(32),
            json!({}),
            json!({"a": 7.68, "b": 2.21, "r": 0.86, "alpha_c": 50.6, "nc_at_alpha_1": 5.88, "packings": 36,
                   "validated_range": {"coordination_number": [5.12, 5.86], "polydispersity": [0.0, 0.29]},
                   "best_predictor": "bulk_nc", "worst_deviation_best": 0.038, "worst_calibrated_deviation": 0.16}),
            json!({"elastic": [{"blake3": "2".repeat(64), "from": {"key": "3".repeat(64), "note": "instance not in this store"}}]}),
        );
        let cal = node(
            "model_calibration",
            "cal",
            &"44".repeat(32),
            json!({"target_youngs_modulus": 2.0e10, "youngs_modulus_tolerance": 0.02, "target_ucs": null}),
            json!({"converged": true}),
            json!({}),
        );
        let comp = node(
            "compression_test",
            "comp",
            &"55".repeat(32),
            json!({"E": 3.0e10, "nu": 0.22}),
            json!({"alpha": 1.3, "alpha_source": "law", "alpha_detail": "best law"}),
            json!({"alpha_fit": [{"blake3": "6".repeat(64), "from": fit}],
                   "material": [{"blake3": "7".repeat(64), "from": cal}]}),
        );
        let tree = json!({"file": "x.parquet", "blake3": "8".repeat(64),
                          "stage": "compression_test", "output": "series", "produced_by": comp});
        let md = statement(&tree, &Catalogue::embedded());
        println!("{md}");
        assert!(
            md.contains("youngs_modulus = 2e10 (tolerance 0.02)") && !md.contains("ucs ="),
            "{md}"
        );
        assert!(md.contains("α = 1 at N_c = 5.88"), "{md}");
        assert!(
            md.contains("validated range N_c [5.12, 5.86], polydispersity [0, 0.29]"),
            "{md}"
        );
        // Not given, so the declared default: brittle.
        assert!(md.contains("| compression_test | brittle |"), "{md}");
        assert!(
            md.contains(&format!("key `{}`: not in this store", "3".repeat(64))),
            "{md}"
        );
        assert!(
            !md.contains("None: this artifact traces back to no lab"),
            "{md}"
        );
    }
}
