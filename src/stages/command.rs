//! External command stages: a user's own program (an FEM script, a lab-data
//! converter) declared in a pipeline's `stage_types:` with a `command:`
//! argv template, inputs and outputs, and cached exactly like a built-in
//! stage.
//!
//! Template fields: `{out}` (the directory the command writes its outputs
//! to, as `NAME.FORMAT`), `{params.NAME}`, `{inputs.NAME.OUTPUT}` (the file
//! of the first instance of input NAME). The environment also carries
//! `BPMCAL_OUT`, `BPMCAL_PARAMS` (canonical JSON) and `BPMCAL_INPUTS` (JSON:
//! input -> [{output: path}]). If the command writes `{out}/summary.json` (a
//! JSON object), it becomes the instance's summary. Parquet outputs are
//! re-stamped with bpmcal provenance. Declare script files as `path`
//! parameters so their content enters the key.

use serde_json::{Map, Value as Json};

use crate::artifact::read_parquet;
use crate::pipeline::catalogue::Stage as Decl;
use crate::pipeline::stage::{Stage, StageContext, StageError};

pub struct CommandStage<'a> {
    pub decl: &'a Decl,
}

fn render(template: &str, ctx: &StageContext, decl: &Decl) -> Result<String, StageError> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(p) = rest.find('{') {
        out.push_str(&rest[..p]);
        let end = rest[p..].find('}').ok_or_else(|| {
            StageError::bad(format!("command template {template:?}: unclosed `{{`"))
        })?;
        let field = &rest[p + 1..p + end];
        let value = if field == "out" {
            ctx.out_dir.display().to_string()
        } else if let Some(name) = field.strip_prefix("params.") {
            // `path` parameters are resolved against the pipeline's directory.
            let is_path = decl
                .param(name)
                .is_some_and(|d| d.ty == crate::pipeline::catalogue::ParamType::Path);
            match ctx.params.get(name) {
                Some(Json::String(s)) if is_path => ctx.path(s).display().to_string(),
                Some(Json::String(s)) => s.clone(),
                Some(Json::Null) | None => {
                    return Err(StageError::bad(format!(
                        "command template: parameter `{name}` has no value"
                    )))
                }
                Some(v) => v.to_string(),
            }
        } else if let Some(rest) = field.strip_prefix("inputs.") {
            let (input, output) = rest.split_once('.').ok_or_else(|| {
                StageError::bad(format!(
                    "command template: `{{{field}}}`: expected inputs.NAME.OUTPUT"
                ))
            })?;
            ctx.input(input)?.output(output)?.display().to_string()
        } else {
            return Err(StageError::bad(format!("command template: unknown field `{{{field}}}` (out, params.NAME, inputs.NAME.OUTPUT)")));
        };
        out.push_str(&value);
        rest = &rest[p + end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

impl Stage for CommandStage<'_> {
    fn validate(&self, _params: &Map<String, Json>) -> Result<(), StageError> {
        match &self.decl.command {
            Some(c) if !c.is_empty() => Ok(()),
            _ => Err(StageError::bad(format!(
                "stage type `{}`: `command` is empty",
                self.decl.name
            ))),
        }
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let argv: Vec<String> = self
            .decl
            .command
            .as_ref()
            .unwrap()
            .iter()
            .map(|a| render(a, ctx, self.decl))
            .collect::<Result<_, _>>()?;
        let inputs: Map<String, Json> = ctx
            .inputs
            .iter()
            .map(|(k, refs)| {
                let list = refs
                    .iter()
                    .map(|r| {
                        Json::Object(
                            r.outputs
                                .iter()
                                .map(|(o, p)| (o.clone(), Json::from(p.display().to_string())))
                                .collect(),
                        )
                    })
                    .collect();
                (k.clone(), Json::Array(list))
            })
            .collect();
        ctx.progress(0, 1, &argv[0]);
        let out = std::process::Command::new(&argv[0])
            .args(&argv[1..])
            .env("BPMCAL_OUT", &ctx.out_dir)
            .env(
                "BPMCAL_PARAMS",
                crate::pipeline::key::canonical(&Json::Object(ctx.params.clone())),
            )
            .env("BPMCAL_INPUTS", Json::Object(inputs).to_string())
            .output()
            .map_err(|e| StageError::failed(format!("cannot start `{}`: {e}", argv[0])))?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: Vec<&str> = err
                .lines()
                .rev()
                .take(20)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            return Err(StageError::failed(format!(
                "`{}` exited with {}: {}",
                argv.join(" "),
                out.status,
                tail.join("\n")
            )));
        }
        // Re-stamp Parquet outputs with provenance (and a content hash).
        for (name, od) in &self.decl.outputs {
            if od.format == "parquet" {
                let p = ctx.out_dir.join(format!("{name}.parquet"));
                if p.exists() {
                    let (t, _) = read_parquet(&p)?;
                    ctx.write_table(name, &t)?;
                }
            }
        }
        let sp = ctx.out_dir.join("summary.json");
        let summary = match std::fs::read(&sp) {
            Ok(b) => match serde_json::from_slice::<Json>(&b) {
                Ok(Json::Object(m)) => m,
                _ => {
                    return Err(StageError::failed(format!(
                        "{}: expected a JSON object",
                        sp.display()
                    )))
                }
            },
            Err(_) => Map::new(),
        };
        let _ = std::fs::remove_file(&sp);
        ctx.progress(1, 1, "done");
        Ok(summary)
    }
}
