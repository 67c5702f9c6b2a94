//! Provenance queries: the lineage of an artifact, and the DAG as text.

use std::path::Path;

use serde_json::{json, Value as Json};

use super::runner::producers;
use super::spec::Plan;
use super::store::{hash_file, Store};

/// The provenance tree of `file` (a Parquet artifact, inside or copied out
/// of the store): its own metadata, then each producing instance's inputs,
/// recursively.
pub fn lineage(store: &Store, file: &Path) -> Result<Json, String> {
    let md = crate::artifact::read_parquet_metadata(file).map_err(|e| e.to_string())?;
    let get = |k: &str| md.iter().find(|(a, _)| a == k).map(|(_, v)| v.clone());
    let key = get("bpmcal.key")
        .ok_or_else(|| format!("{}: no bpmcal provenance in its metadata", file.display()))?;
    let hash = hash_file(file).map_err(|e| e.to_string())?;
    let by_hash = producers(store).map_err(|e| e.to_string())?;
    let mut seen = std::collections::HashSet::new();
    let node = instance_node(store, &key, &by_hash, &mut seen);
    Ok(json!({
        "file": file.display().to_string(),
        "blake3": hash,
        "stage": get("bpmcal.stage"),
        "output": get("bpmcal.output"),
        "params": get("bpmcal.params").and_then(|p| serde_json::from_str::<Json>(&p).ok()),
        "produced_by": node,
    }))
}

fn instance_node(
    store: &Store,
    key: &str,
    by_hash: &std::collections::HashMap<String, super::store::Manifest>,
    seen: &mut std::collections::HashSet<String>,
) -> Json {
    let Ok(Some(m)) = store.read_manifest(key) else {
        return json!({"key": key, "note": "instance not in this store"});
    };
    if !seen.insert(key.to_string()) {
        return json!({"key": key, "stage": m.stage, "instance": m.instance, "note": "shown above"});
    }
    let mut inputs = serde_json::Map::new();
    for (name, hashes) in &m.inputs {
        let mut v = Vec::new();
        for h in hashes {
            match by_hash.get(h) {
                Some(up) => v.push(
                    json!({"blake3": h, "from": instance_node(store, &up.key, by_hash, seen)}),
                ),
                None => v.push(json!({"blake3": h, "from": "a source file"})),
            }
        }
        inputs.insert(name.clone(), Json::Array(v));
    }
    let children: Vec<Json> = m
        .children
        .iter()
        .map(|k| instance_node(store, k, by_hash, seen))
        .collect();
    json!({
        "key": m.key, "stage": m.stage, "version": m.version, "instance": m.instance,
        "pipeline": m.pipeline, "bpmcal_version": m.bpmcal_version,
        "params": m.params, "summary": m.summary, "finished": m.finished, "ran_on": m.ran_on,
        "inputs": inputs, "dynamic": children,
    })
}

pub fn print_tree(v: &Json, depth: usize) {
    let pad = "  ".repeat(depth);
    if depth == 0 {
        println!(
            "{} ({} of {}, blake3 {})",
            v["file"].as_str().unwrap_or(""),
            v["output"].as_str().unwrap_or("?"),
            v["stage"].as_str().unwrap_or("?"),
            &v["blake3"].as_str().unwrap_or("")[..16]
        );
        print_tree(&v["produced_by"], 1);
        return;
    }
    let key = v["key"].as_str().unwrap_or("");
    println!(
        "{pad}<- {} `{}` key {} {}",
        v["stage"].as_str().unwrap_or("?"),
        v["instance"].as_str().unwrap_or("?"),
        &key[..12.min(key.len())],
        v["note"].as_str().unwrap_or("")
    );
    if let Some(p) = v["params"].as_object() {
        let s: Vec<String> = p
            .iter()
            .filter(|(_, x)| !x.is_null())
            .map(|(k, x)| format!("{k}={x}"))
            .collect();
        if !s.is_empty() {
            println!("{pad}   params: {}", s.join(" "));
        }
    }
    if let Some(ins) = v["inputs"].as_object() {
        for (name, list) in ins {
            for e in list.as_array().into_iter().flatten() {
                println!(
                    "{pad}   input {name} (blake3 {})",
                    &e["blake3"].as_str().unwrap_or("")[..16]
                );
                if e["from"].is_object() {
                    print_tree(&e["from"], depth + 2);
                }
            }
        }
    }
    for c in v["dynamic"].as_array().into_iter().flatten() {
        println!("{pad}   dynamic:");
        print_tree(c, depth + 2);
    }
}

/// A number in at most six significant digits (integers as they are).
fn short(v: &Json) -> String {
    short_digits(v, 5, 6)
}

/// A number with `sci` decimals in scientific notation (below 1e-3 or from
/// 1e6) or `fixed` decimals otherwise, trailing zeros trimmed; integers and
/// other values as they are.
pub(super) fn short_digits(v: &Json, sci: usize, fixed: usize) -> String {
    match v {
        Json::Number(n) if n.is_f64() => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) {
                let t = format!("{x:.sci$e}");
                // 1.50000e10 -> 1.5e10
                match t.split_once('e') {
                    Some((m, e)) if m.contains('.') => {
                        format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
                    }
                    _ => t,
                }
            } else {
                let t = format!("{x:.fixed$}");
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            }
        }
        Json::String(t) => t.clone(),
        other => other.to_string(),
    }
}

/// `name=value` for every parameter that differs from its declared default
/// (every non-null parameter of a stage type the catalogue does not know).
fn changed_params(node: &Json, catalogue: &super::catalogue::Catalogue) -> Vec<String> {
    let decl = node["stage"].as_str().and_then(|s| catalogue.get(s));
    let mut out = Vec::new();
    for (k, x) in node["params"].as_object().into_iter().flatten() {
        let default = decl
            .and_then(|d| d.param(k))
            .and_then(super::catalogue::default_value);
        let same = match &default {
            Some(d) => d == x || (d.as_f64().is_some() && d.as_f64() == x.as_f64()),
            None => x.is_null(),
        };
        if !same {
            out.push(format!("{k}={}", short(x)));
        }
    }
    out
}

/// The first four scalar summary values in the stage's declared order (the
/// catalogue lists the main results first), else alphabetically.
fn main_summary(node: &Json, catalogue: &super::catalogue::Catalogue) -> Vec<String> {
    let Some(summary) = node["summary"].as_object() else {
        return Vec::new();
    };
    let scalar = |v: &Json| matches!(v, Json::Number(_) | Json::Bool(_) | Json::String(_));
    let mut names: Vec<&str> = Vec::new();
    if let Some(d) = node["stage"].as_str().and_then(|s| catalogue.get(s)) {
        names.extend(d.summary.iter().map(|(n, _)| n.as_str()));
    } else {
        names.extend(summary.keys().map(String::as_str));
    }
    names
        .into_iter()
        .filter(|n| summary.get(*n).is_some_and(scalar))
        .take(4)
        .map(|n| format!("{n}={}", short(&summary[n])))
        .collect()
}

/// The lineage as a compact tree: each instance once (stage, instance, key
/// prefix, the parameters that differ from their defaults, the main summary
/// values), inputs as branches, an instance met again as one `(above)`
/// line, dynamic instances counted per stage type.
pub fn compact_tree(v: &Json, catalogue: &super::catalogue::Catalogue) -> String {
    let mut out = format!(
        "{} ({} of {}, blake3 {})\n",
        v["file"].as_str().unwrap_or(""),
        v["output"].as_str().unwrap_or("?"),
        v["stage"].as_str().unwrap_or("?"),
        &v["blake3"].as_str().unwrap_or("")[..16]
    );
    let mut seen = std::collections::HashSet::new();
    compact_node(&v["produced_by"], catalogue, "", "", &mut seen, &mut out);
    out
}

fn compact_node(
    v: &Json,
    catalogue: &super::catalogue::Catalogue,
    lead: &str,
    pad: &str,
    seen: &mut std::collections::HashSet<String>,
    out: &mut String,
) {
    let key = v["key"].as_str().unwrap_or("");
    let head = format!(
        "{lead}{} `{}` {}",
        v["stage"].as_str().unwrap_or("?"),
        v["instance"].as_str().unwrap_or("?"),
        &key[..12.min(key.len())]
    );
    if v["params"].is_null() || !seen.insert(key.to_string()) {
        let note = v["note"].as_str().unwrap_or("(above)");
        let note = if note == "shown above" {
            "(above)"
        } else {
            note
        };
        out.push_str(&format!("{head} {note}\n"));
        return;
    }
    let params = changed_params(v, catalogue);
    let summary = main_summary(v, catalogue);
    let mut line = head;
    if !params.is_empty() {
        line.push_str("  ");
        line.push_str(&params.join(" "));
    }
    if !summary.is_empty() {
        line.push_str("  → ");
        line.push_str(&summary.join(" "));
    }
    out.push_str(&line);
    out.push('\n');
    // One branch per upstream instance (an instance feeding several inputs,
    // or several outputs of one instance, is one branch).
    let mut ups: Vec<(String, &Json)> = Vec::new();
    for (name, list) in v["inputs"].as_object().into_iter().flatten() {
        for e in list.as_array().into_iter().flatten() {
            let from = &e["from"];
            let id = from["key"].as_str().unwrap_or("").to_string();
            if !from.is_object() {
                ups.push((format!("{name}: a source file"), from));
            } else if let Some(u) = ups
                .iter_mut()
                .find(|(_, f)| f["key"] == from["key"] && !id.is_empty())
            {
                if !u.0.split(", ").any(|n| n == name) {
                    u.0 = format!("{}, {name}", u.0);
                }
            } else {
                ups.push((name.clone(), from));
            }
        }
    }
    let mut dynamic: Vec<(String, usize)> = Vec::new();
    for c in v["dynamic"].as_array().into_iter().flatten() {
        let st = c["stage"].as_str().unwrap_or("?").to_string();
        match dynamic.iter_mut().find(|(s, _)| *s == st) {
            Some(d) => d.1 += 1,
            None => dynamic.push((st, 1)),
        }
    }
    let n = ups.len() + usize::from(!dynamic.is_empty());
    for (k, (name, from)) in ups.iter().enumerate() {
        let last = k + 1 == n;
        let (branch, next) = if last {
            ("└─ ", "   ")
        } else {
            ("├─ ", "│  ")
        };
        if from.is_object() {
            compact_node(
                from,
                catalogue,
                &format!("{pad}{branch}{name} <- "),
                &format!("{pad}{next}"),
                seen,
                out,
            );
        } else {
            out.push_str(&format!("{pad}{branch}{name}\n"));
        }
    }
    if !dynamic.is_empty() {
        let d: Vec<String> = dynamic.iter().map(|(s, c)| format!("{c} × {s}")).collect();
        out.push_str(&format!(
            "{pad}└─ dynamic: {} (--full lists them)\n",
            d.join(", ")
        ));
    }
}

/// The declared-stage DAG as Graphviz dot or Mermaid text.
pub fn dag_text(plan: &Plan, mermaid: bool) -> String {
    let mut edges = std::collections::BTreeSet::new();
    for inst in &plan.instances {
        for srcs in inst.inputs.values() {
            for (u, out) in srcs {
                let from = plan.stages[plan.instances[*u].stage].name.clone();
                edges.insert((from, plan.stages[inst.stage].name.clone(), out.clone()));
            }
        }
    }
    let count = |s: &str| {
        plan.instances
            .iter()
            .filter(|i| plan.stages[i.stage].name == s)
            .count()
    };
    let mut out = String::new();
    if mermaid {
        out.push_str("graph TD\n");
        for s in &plan.stages {
            out.push_str(&format!(
                "  {}[\"{}: {} ×{}\"]\n",
                s.name,
                s.name,
                s.uses,
                count(&s.name)
            ));
        }
        for (a, b, o) in &edges {
            match o {
                Some(o) => out.push_str(&format!("  {a} -->|{o}| {b}\n")),
                None => out.push_str(&format!("  {a} --> {b}\n")),
            }
        }
    } else {
        out.push_str(&format!("digraph \"{}\" {{\n  rankdir=TB;\n", plan.name));
        for s in &plan.stages {
            out.push_str(&format!(
                "  \"{}\" [label=\"{}\\n{} ×{}\"];\n",
                s.name,
                s.name,
                s.uses,
                count(&s.name)
            ));
        }
        for (a, b, o) in &edges {
            match o {
                Some(o) => out.push_str(&format!("  \"{a}\" -> \"{b}\" [label=\"{o}\"];\n")),
                None => out.push_str(&format!("  \"{a}\" -> \"{b}\";\n")),
            }
        }
        out.push_str("}\n");
    }
    out
}
