//! `bpmcal stages`: every stage type with its parameters (type, unit,
//! default, range, allowed values), inputs (optional ones marked), outputs
//! and summary keys (unit, optional), as text or JSON.

use serde_json::{json, Value as Json};

use crate::pipeline::catalogue::{yaml_to_json, Catalogue, ParamDecl, StageDecl};

/// `[min, max]`, `(min, …)` and the like; empty when no bound is declared.
pub fn range_text(p: &ParamDecl) -> String {
    if p.min.is_none() && p.max.is_none() {
        return String::new();
    }
    let lo = p.min.map_or("−∞".to_string(), |x| format!("{x}"));
    let hi = p.max.map_or("∞".to_string(), |x| format!("{x}"));
    let open = if p.exclusive_min || p.min.is_none() {
        '('
    } else {
        '['
    };
    let close = if p.exclusive_max || p.max.is_none() {
        ')'
    } else {
        ']'
    };
    format!("{open}{lo}, {hi}{close}")
}

pub fn stage_json(s: &StageDecl) -> Json {
    json!({
        "name": s.name, "version": s.version, "doc": s.doc,
        "params": s.params.iter().map(|(n, p)| json!({
            "name": n,
            "type": format!("{:?}", p.ty).to_lowercase(),
            "unit": p.unit,
            "default": p.default.as_ref().map(yaml_to_json),
            "required": p.default.is_none() && !p.optional,
            "optional": p.optional,
            "min": p.min,
            "max": p.max,
            "exclusive_min": p.exclusive_min,
            "exclusive_max": p.exclusive_max,
            "values": p.values,
            "doc": p.doc,
        })).collect::<Vec<_>>(),
        "inputs": s.inputs.iter().map(|(n, i)| json!({
            "name": n, "stage": i.stage, "many": i.many, "optional": i.optional, "doc": i.doc,
        })).collect::<Vec<_>>(),
        "outputs": s.outputs.iter().map(|(n, o)| json!({
            "name": n, "format": o.format, "optional": o.optional, "doc": o.doc,
        })).collect::<Vec<_>>(),
        "summary": s.summary.iter().map(|(n, d)| json!({
            "name": n, "unit": d.unit, "optional": d.optional, "doc": d.doc,
        })).collect::<Vec<_>>(),
    })
}

pub fn to_json(c: &Catalogue) -> Json {
    Json::Array(c.stages.iter().map(stage_json).collect())
}

pub fn to_text(c: &Catalogue) -> String {
    let mut out = String::new();
    for s in &c.stages {
        out.push_str(&format!("{} (version {}): {}\n", s.name, s.version, s.doc));
        for (n, p) in &s.params {
            let unit = p
                .unit
                .as_deref()
                .map(|u| format!(" [{u}]"))
                .unwrap_or_default();
            let def = match &p.default {
                Some(d) => format!(" = {}", yaml_to_json(d)),
                None if p.optional => " (optional)".into(),
                None => " (required)".into(),
            };
            let vals = if p.values.is_empty() {
                String::new()
            } else {
                format!(" {{{}}}", p.values.join("|"))
            };
            let range = match range_text(p) {
                r if r.is_empty() => r,
                r => format!(" in {r}"),
            };
            out.push_str(&format!(
                "  {n}: {:?}{vals}{unit}{def}{range} — {}\n",
                p.ty, p.doc
            ));
        }
        for (n, i) in &s.inputs {
            out.push_str(&format!(
                "  input {n} <- {}{}{}\n",
                i.stage.join("|"),
                if i.many { " (all instances)" } else { "" },
                if i.optional { " (optional)" } else { "" }
            ));
        }
        for (n, o) in &s.outputs {
            out.push_str(&format!(
                "  output {n}.{}{}: {}\n",
                o.format,
                if o.optional { " (optional)" } else { "" },
                o.doc
            ));
        }
        for (n, d) in &s.summary {
            let unit = d
                .unit
                .as_deref()
                .map(|u| format!(" [{u}]"))
                .unwrap_or_default();
            out.push_str(&format!(
                "  summary {n}{unit}{}: {}\n",
                if d.optional { " (optional)" } else { "" },
                d.doc
            ));
        }
        out.push('\n');
    }
    out
}
