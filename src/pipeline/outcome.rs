//! What happened to each instance of a run: the typed [`Outcome`] a worker
//! settles, why an instance was dirty ([`DirtyReason`]), why a cached
//! result could not be used ([`Unusable`]), and the reports the CLI prints
//! (whose `status` and `reason` text are the stable, external form).

use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;

use serde::Serialize;
use serde_json::Value as Json;

use super::record::Record;
use super::store::Manifest;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Computed in this run.
    Ran,
    /// Found intact in the store.
    Cached,
    /// Not needed by the requested targets, or not started after a failure
    /// (`--keep-going=false`).
    Skipped,
    /// Would run (dry run).
    WouldRun,
    /// Failed, or not run because an upstream instance failed.
    Failed,
}

#[derive(Debug, Clone, Serialize)]
pub struct InstanceReport {
    pub name: String,
    pub uses: String,
    pub instance: String,
    pub key: Option<String>,
    pub status: Status,
    pub wall_s: f64,
    pub summary: serde_json::Map<String, Json>,
    /// Each output's object path, by output name.
    pub outputs: OutputPaths,
    /// Why the instance ran, would run, was skipped or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// What kind of failure (status `failed` only): the exit code comes
    /// from this, never from the reason's text.
    #[serde(skip)]
    pub failure: Option<FailureKind>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dynamic: Vec<String>,
    /// The manifest's telemetry (run facts such as times; never data).
    #[serde(skip_serializing_if = "serde_json::Map::is_empty")]
    pub telemetry: serde_json::Map<String, Json>,
    /// The sbatch script a SLURM run would submit (dry run only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub script: Option<String>,
}

/// An instance's output paths by output name, sorted by name: the map a
/// report carries for every instance of a run. Two or three entries in a
/// vector, where a `BTreeMap` allocated a node of eleven slots (about
/// 550 bytes) for each instance of a 10⁶-instance run. Serialises as a map.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OutputPaths(Vec<(String, String)>);

/// The iterator over an [`OutputPaths`]' (name, path) pairs.
pub type OutputPathsIter<'a> = std::iter::Map<
    std::slice::Iter<'a, (String, String)>,
    fn(&'a (String, String)) -> (&'a String, &'a String),
>;

impl OutputPaths {
    /// The path of output `name`.
    pub fn get(&self, name: &str) -> Option<&String> {
        let k = self
            .0
            .binary_search_by(|(n, _)| n.as_str().cmp(name))
            .ok()?;
        Some(&self.0[k].1)
    }

    /// (name, path) pairs in name order.
    pub fn iter(&self) -> OutputPathsIter<'_> {
        self.0.iter().map(|(n, p)| (n, p))
    }

    pub fn keys(&self) -> impl Iterator<Item = &String> {
        self.0.iter().map(|(n, _)| n)
    }

    pub fn values(&self) -> impl Iterator<Item = &String> {
        self.0.iter().map(|(_, p)| p)
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl FromIterator<(String, String)> for OutputPaths {
    /// Sorted by name; of two pairs with one name the first is kept.
    fn from_iter<I: IntoIterator<Item = (String, String)>>(iter: I) -> Self {
        let mut v: Vec<(String, String)> = iter.into_iter().collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v.dedup_by(|later, first| later.0 == first.0);
        v.shrink_to_fit();
        OutputPaths(v)
    }
}

impl<'a> IntoIterator for &'a OutputPaths {
    type Item = (&'a String, &'a String);
    type IntoIter = OutputPathsIter<'a>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl Serialize for OutputPaths {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.iter())
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub pipeline: String,
    pub stages: Vec<InstanceReport>,
    pub wall_s: f64,
}

impl RunReport {
    pub fn count(&self, s: Status) -> usize {
        self.stages.iter().filter(|r| r.status == s).count()
    }
    /// The instance of this run's plan with `key`: how a report names an
    /// artifact's rows (which record keys, never the stage names of
    /// whichever pipeline first produced them) in the current pipeline.
    pub fn instance_with_key(&self, key: &str) -> Option<&InstanceReport> {
        self.stages.iter().find(|r| r.key.as_deref() == Some(key))
    }
    /// The first instance that failed of its own accord (not because an
    /// upstream instance failed).
    pub fn first_failure(&self) -> Option<&InstanceReport> {
        self.stages.iter().find(|r| {
            r.status == Status::Failed
                && r.failure.is_some_and(|k| k != FailureKind::UpstreamFailed)
        })
    }
}

/// The kind of an instance's failure, as the exit code sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// The user's input is wrong.
    BadInput,
    /// The computation failed or panicked.
    Failed,
    /// Not run because an instance it reads failed.
    UpstreamFailed,
}

impl FailureKind {
    /// The process exit code of a run whose first own failure is of this
    /// kind: 2 for bad input, 1 otherwise.
    pub fn exit_code(self) -> i32 {
        match self {
            FailureKind::BadInput => 2,
            FailureKind::Failed | FailureKind::UpstreamFailed => 1,
        }
    }
}

/// One difference between an instance's last recorded manifest and now.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// The stage's code version (`version:` in its declaration).
    Version {
        from: u32,
        to: u32,
    },
    Param {
        name: String,
        from: Json,
        to: Json,
    },
    ParamNew {
        name: String,
        value: Json,
    },
    ParamRemoved {
        name: String,
    },
    /// An input's content hashes (an upstream output, or a `path` file).
    Input {
        name: String,
    },
}

impl fmt::Display for Change {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Change::Version { from, to } => write!(f, "stage version {from} -> {to}"),
            Change::Param { name, from, to } => write!(f, "parameter `{name}` {from} -> {to}"),
            Change::ParamNew { name, value } => write!(f, "parameter `{name}` new ({value})"),
            Change::ParamRemoved { name } => write!(f, "parameter `{name}` removed"),
            Change::Input { name } => write!(f, "input `{name}` changed"),
        }
    }
}

/// Why a stored result under the instance's key cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum Unusable {
    /// Outputs missing, not regular files or corrupt: (output, problem).
    Outputs(Vec<(String, String)>),
    /// The manifest failed its checks. `moved`: where it was quarantined
    /// (`Ok`), why it could not be (`Err`), or `None` when the run does not
    /// repair the store (a dry run).
    Untrusted {
        message: String,
        moved: Option<Result<PathBuf, String>>,
    },
    /// The store could not be read.
    Store(String),
}

impl fmt::Display for Unusable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Unusable::Outputs(bad) => {
                for (k, (n, why)) in bad.iter().enumerate() {
                    if k > 0 {
                        f.write_str("; ")?;
                    }
                    write!(f, "output `{n}`: {why}")?;
                }
                Ok(())
            }
            Unusable::Untrusted { message, moved } => {
                write!(f, "its manifest cannot be trusted: {message}")?;
                match moved {
                    None => Ok(()),
                    Some(Ok(q)) => write!(f, " (moved to {})", q.display()),
                    Some(Err(e)) => write!(f, " (could not be moved aside: {e})"),
                }
            }
            Unusable::Store(e) => f.write_str(e),
        }
    }
}

/// Why an instance runs (or would run) instead of being taken from the store.
#[derive(Debug, Clone, PartialEq)]
pub enum DirtyReason {
    /// No key was ever recorded for this instance id of this pipeline.
    NeverRun,
    /// A key was recorded but its manifest is gone or untrusted.
    LastRecordGone,
    /// What differs from the last recorded manifest.
    Changed(Vec<Change>),
    /// Same recipe as last time, but that result is no longer stored.
    ResultGone,
    /// A manifest under the key exists but cannot be used.
    Unusable(Unusable),
    /// `run --force STAGE` named it.
    Forced,
}

impl fmt::Display for DirtyReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DirtyReason::NeverRun => f.write_str("never run"),
            DirtyReason::LastRecordGone => {
                f.write_str("never run (its last recorded instance is gone from the store)")
            }
            DirtyReason::Changed(changes) => {
                for (k, c) in changes.iter().enumerate() {
                    if k > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{c}")?;
                }
                Ok(())
            }
            DirtyReason::ResultGone => f.write_str("its earlier result is no longer in the store"),
            DirtyReason::Unusable(u) => write!(f, "cached result unusable: {u}"),
            DirtyReason::Forced => f.write_str("forced"),
        }
    }
}

/// Why an instance failed.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// The user's input is wrong (exit 2).
    BadInput(String),
    /// The stage (or its SLURM job) failed (exit 1).
    Failed(String),
    /// Something panicked outside the stage's own containment; `message`
    /// is `None` when only the drop guard saw it.
    Panicked {
        instance: String,
        message: Option<String>,
    },
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::BadInput(e) => write!(f, "bad input: {e}"),
            Failure::Failed(e) => write!(f, "failed: {e}"),
            Failure::Panicked {
                instance,
                message: Some(m),
            } => write!(f, "failed: instance `{instance}` panicked: {m}"),
            Failure::Panicked {
                instance,
                message: None,
            } => write!(f, "failed: instance `{instance}` panicked"),
        }
    }
}

/// Why an instance was not attempted.
#[derive(Debug, Clone, PartialEq)]
pub enum SkipReason {
    /// Not upstream of any `--target`.
    NotNeeded,
    /// An instance it reads failed (reported as a failure, named).
    UpstreamFailed { upstream: String },
    /// `--keep-going=false` and `failed` failed before it could start.
    Stopped { failed: String },
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SkipReason::NotNeeded => f.write_str("not needed by the requested targets"),
            SkipReason::UpstreamFailed { upstream } => write!(f, "upstream `{upstream}` failed"),
            SkipReason::Stopped { failed } => {
                write!(f, "not started: `{failed}` failed and --keep-going=false")
            }
        }
    }
}

/// What happened to one instance.
#[derive(Debug, Clone)]
pub enum Outcome {
    Cached {
        key: String,
        record: Record,
    },
    Ran {
        key: String,
        manifest: Arc<Manifest>,
        reason: DirtyReason,
    },
    /// Dry run: stale, with the sbatch script a SLURM run would submit.
    WouldRun {
        key: String,
        reason: DirtyReason,
        script: Option<String>,
    },
    /// Dry run: an upstream instance would run, so this key is unknown.
    AwaitsUpstream {
        upstream: String,
    },
    Failed {
        key: Option<String>,
        failure: Failure,
    },
    Skipped(SkipReason),
}

impl Outcome {
    pub fn status(&self) -> Status {
        match self {
            Outcome::Cached { .. } => Status::Cached,
            Outcome::Ran { .. } => Status::Ran,
            Outcome::WouldRun { .. } | Outcome::AwaitsUpstream { .. } => Status::WouldRun,
            Outcome::Failed { .. } | Outcome::Skipped(SkipReason::UpstreamFailed { .. }) => {
                Status::Failed
            }
            Outcome::Skipped(_) => Status::Skipped,
        }
    }

    /// The reason text of the report (its stable, printed form).
    pub fn reason(&self) -> Option<String> {
        match self {
            Outcome::Cached { .. } => None,
            Outcome::Ran { reason, .. } | Outcome::WouldRun { reason, .. } => {
                Some(reason.to_string())
            }
            Outcome::AwaitsUpstream { upstream } => Some(format!(
                "pending upstream `{upstream}` (its key depends on upstream output)"
            )),
            Outcome::Failed { failure, .. } => Some(failure.to_string()),
            Outcome::Skipped(s) => Some(s.to_string()),
        }
    }

    pub fn key(&self) -> Option<&str> {
        match self {
            Outcome::Cached { key, .. }
            | Outcome::Ran { key, .. }
            | Outcome::WouldRun { key, .. } => Some(key),
            Outcome::Failed { key, .. } => key.as_deref(),
            Outcome::AwaitsUpstream { .. } | Outcome::Skipped(_) => None,
        }
    }

    /// What a cached or finished instance leaves its readers.
    pub fn record(&self) -> Option<Record> {
        match self {
            Outcome::Cached { record, .. } => Some(record.clone()),
            Outcome::Ran { manifest, .. } => Some(Record::Full(manifest.clone())),
            _ => None,
        }
    }

    /// The kind of failure, for `failed` outcomes.
    pub fn failure_kind(&self) -> Option<FailureKind> {
        match self {
            Outcome::Failed {
                failure: Failure::BadInput(_),
                ..
            } => Some(FailureKind::BadInput),
            Outcome::Failed { .. } => Some(FailureKind::Failed),
            Outcome::Skipped(SkipReason::UpstreamFailed { .. }) => {
                Some(FailureKind::UpstreamFailed)
            }
            _ => None,
        }
    }

    /// A real failure of this instance (not one inherited from upstream).
    pub fn is_own_failure(&self) -> bool {
        matches!(self, Outcome::Failed { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report_of(outcomes: Vec<Outcome>) -> RunReport {
        let stages = outcomes
            .iter()
            .enumerate()
            .map(|(k, o)| InstanceReport {
                name: format!("s{k}"),
                uses: "packing".into(),
                instance: format!("s{k}"),
                key: o.key().map(str::to_string),
                status: o.status(),
                wall_s: 0.0,
                summary: serde_json::Map::new(),
                outputs: OutputPaths::default(),
                reason: o.reason(),
                failure: o.failure_kind(),
                dynamic: Vec::new(),
                telemetry: serde_json::Map::new(),
                script: None,
            })
            .collect();
        RunReport {
            pipeline: "p".into(),
            stages,
            wall_s: 0.0,
        }
    }

    /// The exit code used to be read off the reason's text: a computation
    /// failure whose message happened to begin with "bad input" exited 2,
    /// and an own failure whose message began with "upstream" was skipped.
    #[test]
    fn exit_code_comes_from_the_failure_kind_not_the_message_text() {
        let upstream = Outcome::Skipped(SkipReason::UpstreamFailed {
            upstream: "a".into(),
        });
        let failed = Outcome::Failed {
            key: None,
            failure: Failure::Failed("bad input file reached the solver".into()),
        };
        let r = report_of(vec![upstream.clone(), failed]);
        let f = r.first_failure().expect("an own failure");
        assert_eq!(f.instance, "s1");
        assert_eq!(f.failure.map(|k| k.exit_code()), Some(1));

        let bad = Outcome::Failed {
            key: None,
            failure: Failure::BadInput("upstream parameter `x` is negative".into()),
        };
        let r = report_of(vec![upstream, bad]);
        let f = r.first_failure().expect("an own failure");
        assert_eq!(f.instance, "s1");
        assert_eq!(f.failure.map(|k| k.exit_code()), Some(2));

        let panicked = Outcome::Failed {
            key: None,
            failure: Failure::Panicked {
                instance: "s0".into(),
                message: None,
            },
        };
        assert_eq!(
            report_of(vec![panicked]).first_failure().unwrap().failure,
            Some(FailureKind::Failed)
        );
    }

    #[test]
    fn output_paths_read_and_serialise_as_the_map_they_replace() {
        let pairs = [
            ("particles", "o/p.parquet"),
            ("bonds", "o/b.parquet"),
            ("particles", "o/x.parquet"),
        ];
        let owned = || pairs.iter().map(|(n, p)| (n.to_string(), p.to_string()));
        let paths: OutputPaths = owned().collect();
        // a BTreeMap keeps the last of two equal names; the reports never
        // hold two, and the first is kept here
        let map: std::collections::BTreeMap<String, String> = owned().take(2).collect();
        assert_eq!(
            serde_json::to_value(&paths).unwrap(),
            serde_json::to_value(&map).unwrap()
        );
        assert_eq!(paths.len(), 2);
        assert_eq!(paths.get("bonds").map(String::as_str), Some("o/b.parquet"));
        assert_eq!(
            paths.get("particles").map(String::as_str),
            Some("o/p.parquet")
        );
        assert_eq!(paths.get("contacts"), None);
        let names: Vec<&String> = paths.keys().collect();
        assert_eq!(names, ["bonds", "particles"]);
        let both: Vec<(&String, &String)> = (&paths).into_iter().collect();
        assert_eq!(both, map.iter().collect::<Vec<_>>());
        assert!(OutputPaths::default().is_empty());
    }
}
