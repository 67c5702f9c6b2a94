//! `bpmcal diff`: two instances of a pipeline's plan side by side:
//! parameters, inputs (upstream instance and its key) and summaries, the
//! rows that differ marked.

use serde_json::{json, Value as Json};

use super::table::{cell, PlanState};
use super::{bad, Exit};

/// One compared field.
pub struct Row {
    pub section: &'static str,
    pub name: String,
    pub a: Json,
    pub b: Json,
}

impl Row {
    pub fn changed(&self) -> bool {
        self.a != self.b
    }
}

/// The input of instance `k` named `name`, as `upstream_id@key` items
/// (`upstream_id@not run` when the upstream instance has no stored result).
fn input_text(state: &PlanState, k: usize, name: &str) -> Json {
    let plan = &state.plan;
    match plan.instances[k].inputs.get(name) {
        None => Json::Null,
        Some(v) => Json::String(
            v.iter()
                .map(|(i, out)| {
                    let id = &plan.instances[*i].id;
                    let id = match out {
                        Some(o) => format!("{id}.{o}"),
                        None => id.clone(),
                    };
                    match state.done(*i).and_then(|r| r.key.as_deref()) {
                        Some(key) => format!("{id}@{}", &key[..12]),
                        None => format!("{id}@not run"),
                    }
                })
                .collect::<Vec<_>>()
                .join(", "),
        ),
    }
}

/// Every field of instances `a` and `b` (names as in the plan).
pub fn compare(state: &PlanState, a: &str, b: &str) -> Result<Vec<Row>, Exit> {
    let find = |id: &str| {
        state.index_of(id).ok_or_else(|| {
            let ids: Vec<&str> = state.plan.instances.iter().map(|i| i.id.as_str()).collect();
            bad(format!(
                "{}: no instance `{id}` in the plan (instances: {})",
                state.plan.file,
                ids.join(", ")
            ))
        })
    };
    let (ka, kb) = (find(a)?, find(b)?);
    let (ia, ib) = (&state.plan.instances[ka], &state.plan.instances[kb]);
    let mut rows = vec![
        Row {
            section: "instance",
            name: "stage".into(),
            a: json!(ia.uses),
            b: json!(ib.uses),
        },
        Row {
            section: "instance",
            name: "status".into(),
            a: json!(if state.done(ka).is_some() {
                "done"
            } else {
                "not run"
            }),
            b: json!(if state.done(kb).is_some() {
                "done"
            } else {
                "not run"
            }),
        },
        Row {
            section: "instance",
            name: "key".into(),
            a: state.key(ka).map_or(Json::Null, |k| json!(k)),
            b: state.key(kb).map_or(Json::Null, |k| json!(k)),
        },
    ];
    let union = |x: Vec<&String>, y: Vec<&String>| {
        let mut out: Vec<String> = x.into_iter().cloned().collect();
        for n in y {
            if !out.contains(n) {
                out.push(n.clone());
            }
        }
        out
    };
    for name in union(ia.params.keys().collect(), ib.params.keys().collect()) {
        rows.push(Row {
            section: "params",
            a: ia.params.get(&name).cloned().unwrap_or(Json::Null),
            b: ib.params.get(&name).cloned().unwrap_or(Json::Null),
            name,
        });
    }
    for name in union(ia.inputs.keys().collect(), ib.inputs.keys().collect()) {
        rows.push(Row {
            section: "inputs",
            a: input_text(state, ka, &name),
            b: input_text(state, kb, &name),
            name,
        });
    }
    let empty = serde_json::Map::new();
    let sa = state.done(ka).map_or(&empty, |r| &r.summary);
    let sb = state.done(kb).map_or(&empty, |r| &r.summary);
    for name in union(sa.keys().collect(), sb.keys().collect()) {
        rows.push(Row {
            section: "summary",
            a: sa.get(&name).cloned().unwrap_or(Json::Null),
            b: sb.get(&name).cloned().unwrap_or(Json::Null),
            name,
        });
    }
    Ok(rows)
}

pub fn to_json(a: &str, b: &str, rows: &[Row]) -> Json {
    let mut doc = serde_json::Map::new();
    doc.insert("a".into(), json!(a));
    doc.insert("b".into(), json!(b));
    for section in ["instance", "params", "inputs", "summary"] {
        let v: Vec<Json> = rows
            .iter()
            .filter(|r| r.section == section)
            .map(|r| json!({"name": r.name, "a": r.a, "b": r.b, "changed": r.changed()}))
            .collect();
        doc.insert(section.into(), Json::Array(v));
    }
    doc.insert(
        "changed".into(),
        json!(rows.iter().filter(|r| r.changed()).count()),
    );
    Json::Object(doc)
}

/// Text: one line per field, `*` in the first column where A and B differ.
pub fn to_text(a: &str, b: &str, rows: &[Row]) -> String {
    let show = |v: &Json| match v {
        Json::Null => "-".to_string(),
        other => cell(other),
    };
    let wn = rows
        .iter()
        .map(|r| r.name.chars().count())
        .max()
        .unwrap_or(0);
    let wa = rows
        .iter()
        .filter(|r| r.section != "instance" || r.name != "key")
        .map(|r| show(&r.a).chars().count())
        .chain([a.chars().count()])
        .max()
        .unwrap_or(0);
    let mut out = format!("  {:<wn$}  {:<wa$}  {b}\n", "", a);
    let mut section = "";
    for r in rows {
        if r.section != section {
            section = r.section;
            out.push_str(&format!("{section}:\n"));
        }
        let mark = if r.changed() { '*' } else { ' ' };
        let (va, vb) = if r.name == "key" && r.section == "instance" {
            // Keys are 64 hex digits; 12 name an instance in practice.
            let short = |v: &Json| show(v).chars().take(12).collect::<String>();
            (short(&r.a), short(&r.b))
        } else {
            (show(&r.a), show(&r.b))
        };
        out.push_str(&format!("{mark} {:<wn$}  {va:<wa$}  {vb}\n", r.name));
    }
    let n = rows.iter().filter(|r| r.changed()).count();
    out.push_str(&format!("{n} field(s) differ\n"));
    out
}
