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
//!
//! Lifetime: the command dies with the bpmcal process that started it
//! (`PR_SET_PDEATHSIG`), and every process it starts carries
//! `BPMCAL_INSTANCE_MARK` (the store and the instance key) in its
//! environment, so a rerun first kills whatever an earlier, killed run of
//! the same instance left behind before starting its own copy (`leftovers`).

use serde_json::{Map, Value as Json};

use crate::artifact::read_parquet;
use crate::pipeline::catalogue::StageDecl as Decl;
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
    fn validate(&self, _params: &crate::pipeline::params::Params) -> Result<(), StageError> {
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
        let mark = instance_mark(ctx);
        let killed = leftovers::kill(&mark);
        if killed > 0 {
            eprintln!(
                "bpmcal: {}: killed {killed} leftover process(es) of an earlier run of this instance",
                ctx.instance
            );
        }
        let mut cmd = std::process::Command::new(&argv[0]);
        leftovers::die_with_parent(&mut cmd);
        let out = cmd
            .args(&argv[1..])
            .env(leftovers::MARK_ENV, &mark)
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

/// The mark of this instance's processes: the store's scratch directory and
/// the key (two stores may run the same key at once; one store cannot, its
/// lock forbids it).
fn instance_mark(ctx: &StageContext) -> String {
    let tmp = ctx.out_dir.parent().unwrap_or(&ctx.out_dir);
    let tmp = tmp.canonicalize().unwrap_or_else(|_| tmp.to_path_buf());
    format!("{}:{}", tmp.display(), ctx.key)
}

/// Processes of a command stage that outlive the bpmcal that started them.
pub(crate) mod leftovers {
    use std::os::unix::process::CommandExt;

    /// The environment variable every process of a command stage's run
    /// inherits (see [`super::instance_mark`]).
    pub const MARK_ENV: &str = "BPMCAL_INSTANCE_MARK";

    /// Make `cmd`'s process receive SIGKILL when the bpmcal process dies
    /// (kill -9 included, which bpmcal cannot catch). Its own children are
    /// not covered; [`kill`] finds those on the rerun.
    pub fn die_with_parent(cmd: &mut std::process::Command) {
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: the closure runs in the forked child before exec and calls
        // only async-signal-safe functions (prctl, getppid, _exit).
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // the parent may have died before prctl took effect
                if libc::getppid() != parent {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
    }

    /// SIGKILL every process of this user whose environment carries
    /// `MARK_ENV=mark`, except this process and its ancestors; returns how
    /// many were signalled. Reads `/proc/PID/environ`, which the kernel lets
    /// only the process's owner read; elsewhere than Linux it finds nothing.
    pub fn kill(mark: &str) -> usize {
        let needle = format!("{MARK_ENV}={mark}");
        let spare = ancestors();
        let Ok(dir) = std::fs::read_dir("/proc") else {
            return 0;
        };
        let mut killed = 0;
        for e in dir.flatten() {
            let Some(pid) = e
                .file_name()
                .to_str()
                .and_then(|n| n.parse::<libc::pid_t>().ok())
            else {
                continue;
            };
            if spare.contains(&pid) {
                continue;
            }
            let Ok(env) = std::fs::read(e.path().join("environ")) else {
                continue;
            };
            if env.split(|&b| b == 0).any(|v| v == needle.as_bytes()) {
                // SAFETY: kill(2) on a pid; no memory is shared.
                if unsafe { libc::kill(pid, libc::SIGKILL) } == 0 {
                    killed += 1;
                }
            }
        }
        killed
    }

    /// This process and its ancestors (a bpmcal run from inside a command
    /// stage inherits the mark of the outer instance).
    fn ancestors() -> Vec<libc::pid_t> {
        let mut out = vec![std::process::id() as libc::pid_t];
        let mut pid = out[0];
        while pid > 1 && out.len() < 256 {
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                break;
            };
            // pid (comm) state ppid ...: comm may hold spaces and parentheses
            let Some(ppid) = stat
                .rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().nth(1))
                .and_then(|p| p.parse::<libc::pid_t>().ok())
            else {
                break;
            };
            out.push(ppid);
            pid = ppid;
        }
        out
    }
}
