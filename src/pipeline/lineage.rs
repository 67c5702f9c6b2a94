//! Provenance queries: the lineage of an artifact, and the DAG as text.

use std::path::Path;

use serde_json::{json, Value as Json};

use super::engine::producers;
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
