//! The content-addressed store (`.bpmcal/` by default).
//!
//! ```text
//! .bpmcal/
//!   LOCK                      advisory lock (flock), held by a running `run`
//!   objects/ab/<hash>.<ext>   artifacts, named by the blake3 hash of their bytes
//!   instances/<key>.json      one manifest per finished stage instance
//!   last/<pipeline>/<id>.json the last key recorded for an instance id (for "why stale")
//!   tmp/<unique>/             scratch directories of running stages
//! ```
//! A stage writes into `tmp/`; its outputs are hashed and renamed into
//! `objects/`, then its manifest is written (temp file + rename). The
//! manifest is the commit point: a run killed at any moment leaves either a
//! complete manifest whose objects exist, or none.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

pub const STORE_ENV: &str = "BPMCAL_STORE";

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: corrupt manifest: {message}")]
    Manifest { path: String, message: String },
    #[error("the store {path} is locked by another bpmcal run; wait for it to finish (or rerun with --wait)")]
    Locked { path: String },
}

pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// One output of a finished instance.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct OutputRecord {
    /// blake3 of the file's bytes (integrity; the object's name).
    pub hash: String,
    /// blake3 of the data alone, without provenance metadata (what
    /// downstream keys use, so identical data stops a rerun cascade).
    pub content: String,
    pub format: String,
    pub bytes: u64,
}

/// Everything known about a finished stage instance.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    pub key: String,
    pub stage: String,
    pub version: u32,
    pub instance: String,
    pub pipeline: String,
    pub params: serde_json::Map<String, Json>,
    /// Input name -> content hashes of the input artifacts, in order.
    pub inputs: std::collections::BTreeMap<String, Vec<String>>,
    /// Input name -> keys of the instances that produced them.
    pub input_keys: std::collections::BTreeMap<String, Vec<String>>,
    pub outputs: std::collections::BTreeMap<String, OutputRecord>,
    pub summary: serde_json::Map<String, Json>,
    /// Keys of dynamic instances this instance asked the engine to run.
    #[serde(default)]
    pub children: Vec<String>,
    pub bpmcal_version: String,
    pub started: String,
    pub finished: String,
    pub wall_s: f64,
    /// Where it ran (host, executor, job id): never part of the artifacts.
    #[serde(default)]
    pub ran_on: serde_json::Map<String, Json>,
}

pub struct Store {
    pub root: PathBuf,
}

/// blake3 of a file's bytes, hex.
pub fn hash_file(path: &Path) -> Result<String, StoreError> {
    let f = fs::File::open(path).map_err(io(path))?;
    let mut h = blake3::Hasher::new();
    h.update_reader(f).map_err(io(path))?;
    Ok(h.finalize().to_hex().to_string())
}

/// Write `bytes` to `path` atomically: temporary file in the same
/// directory, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(io(dir))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        path.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    {
        let mut f = fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(io(path))?;
    Ok(())
}

impl Store {
    /// Open (creating) the store at `root`.
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        for sub in ["objects", "instances", "tmp", "last"] {
            let d = root.join(sub);
            fs::create_dir_all(&d).map_err(io(&d))?;
        }
        Ok(Store {
            root: root.to_path_buf(),
        })
    }

    /// The store directory: `--store`, else `$BPMCAL_STORE`, else `.bpmcal`.
    pub fn default_root(flag: Option<&Path>) -> PathBuf {
        if let Some(p) = flag {
            return p.to_path_buf();
        }
        if let Some(p) = std::env::var_os(STORE_ENV) {
            return PathBuf::from(p);
        }
        PathBuf::from(".bpmcal")
    }

    /// Take the store's exclusive lock. The OS releases it when the process
    /// dies, so a crash never needs a manual unlock.
    pub fn lock(&self, wait: bool) -> Result<fs::File, StoreError> {
        let p = self.root.join("LOCK");
        let f = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&p)
            .map_err(io(&p))?;
        if wait {
            f.lock().map_err(io(&p))?;
        } else {
            match f.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    return Err(StoreError::Locked {
                        path: self.root.display().to_string(),
                    })
                }
                Err(fs::TryLockError::Error(e)) => return Err(io(&p)(e)),
            }
        }
        Ok(f)
    }

    pub fn object_path(&self, hash: &str, format: &str) -> PathBuf {
        self.root
            .join("objects")
            .join(&hash[..2])
            .join(format!("{hash}.{format}"))
    }

    pub fn manifest_path(&self, key: &str) -> PathBuf {
        self.root.join("instances").join(format!("{key}.json"))
    }

    /// A fresh scratch directory.
    pub fn scratch(&self, key: &str) -> Result<PathBuf, StoreError> {
        let d = self.root.join("tmp").join(format!(
            "{}-{}-{}",
            &key[..16.min(key.len())],
            std::process::id(),
            unique()
        ));
        fs::create_dir_all(&d).map_err(io(&d))?;
        Ok(d)
    }

    /// Move a finished file into `objects/` under its hash.
    pub fn publish_object(&self, file: &Path, format: &str) -> Result<OutputRecord, StoreError> {
        let hash = hash_file(file)?;
        let side = PathBuf::from(format!("{}.content", file.display()));
        let content = match fs::read_to_string(&side) {
            Ok(c) => c.trim().to_string(),
            Err(_) => hash.clone(),
        };
        let bytes = fs::metadata(file).map_err(io(file))?.len();
        let dest = self.object_path(&hash, format);
        let dir = dest.parent().unwrap();
        fs::create_dir_all(dir).map_err(io(dir))?;
        let ok = dest.exists() && hash_file(&dest).map(|h| h == hash).unwrap_or(false);
        if ok {
            fs::remove_file(file).map_err(io(file))?;
        } else {
            fs::rename(file, &dest).map_err(io(&dest))?;
        }
        Ok(OutputRecord {
            hash,
            content,
            format: format.to_string(),
            bytes,
        })
    }

    pub fn read_manifest(&self, key: &str) -> Result<Option<Manifest>, StoreError> {
        let p = self.manifest_path(key);
        match fs::read(&p) {
            Ok(b) => serde_json::from_slice(&b)
                .map(Some)
                .map_err(|e| StoreError::Manifest {
                    path: p.display().to_string(),
                    message: e.to_string(),
                }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io(&p)(e)),
        }
    }

    pub fn write_manifest(&self, m: &Manifest) -> Result<(), StoreError> {
        let bytes = serde_json::to_vec_pretty(m).expect("manifest serialises");
        write_atomic(&self.manifest_path(&m.key), &bytes)
    }

    /// Do all outputs of `m` exist with the recorded bytes?
    pub fn outputs_intact(&self, m: &Manifest) -> Vec<(String, String)> {
        let mut bad = Vec::new();
        for (name, o) in &m.outputs {
            let p = self.object_path(&o.hash, &o.format);
            match hash_file(&p) {
                Ok(h) if h == o.hash => {}
                Ok(_) => bad.push((
                    name.clone(),
                    format!(
                        "{} is corrupt (its bytes no longer match its hash)",
                        p.display()
                    ),
                )),
                Err(_) => bad.push((name.clone(), format!("{} is missing", p.display()))),
            }
        }
        bad
    }

    pub fn manifests(&self) -> Result<Vec<Manifest>, StoreError> {
        let d = self.root.join("instances");
        let mut out = Vec::new();
        let mut entries: Vec<_> = fs::read_dir(&d)
            .map_err(io(&d))?
            .filter_map(|e| e.ok())
            .collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(key) = name.strip_suffix(".json") {
                if let Some(m) = self.read_manifest(key)? {
                    out.push(m);
                }
            }
        }
        Ok(out)
    }

    fn last_path(&self, pipeline: &str, id: &str) -> PathBuf {
        let safe = |s: &str| s.replace(['/', '\\', '[', ']'], "_");
        self.root
            .join("last")
            .join(safe(pipeline))
            .join(format!("{}.json", safe(id)))
    }

    /// Key last recorded for an instance id of a pipeline.
    pub fn last_key(&self, pipeline: &str, id: &str) -> Option<String> {
        fs::read_to_string(self.last_path(pipeline, id))
            .ok()
            .map(|s| s.trim().to_string())
    }

    pub fn set_last_key(&self, pipeline: &str, id: &str, key: &str) -> Result<(), StoreError> {
        let p = self.last_path(pipeline, id);
        if fs::read_to_string(&p).ok().as_deref().map(str::trim) == Some(key) {
            return Ok(());
        }
        write_atomic(&p, key.as_bytes())
    }

    /// Remove scratch directories and objects no manifest refers to.
    /// Returns (objects removed, bytes freed, scratch dirs removed).
    pub fn gc(&self) -> Result<(usize, u64, usize), StoreError> {
        let mut live = std::collections::HashSet::new();
        for m in self.manifests()? {
            for o in m.outputs.values() {
                live.insert(o.hash.clone());
            }
        }
        let (mut n, mut bytes, mut tmp) = (0, 0, 0);
        let objs = self.root.join("objects");
        for sub in fs::read_dir(&objs).map_err(io(&objs))?.flatten() {
            for f in fs::read_dir(sub.path()).map_err(io(&sub.path()))?.flatten() {
                let name = f.file_name().to_string_lossy().into_owned();
                let hash = name.split('.').next().unwrap_or_default().to_string();
                if !live.contains(&hash) {
                    bytes += f.metadata().map(|m| m.len()).unwrap_or(0);
                    fs::remove_file(f.path()).map_err(io(&f.path()))?;
                    n += 1;
                }
            }
        }
        let t = self.root.join("tmp");
        for d in fs::read_dir(&t).map_err(io(&t))?.flatten() {
            let _ = fs::remove_dir_all(d.path());
            tmp += 1;
        }
        Ok((n, bytes, tmp))
    }
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    t ^ (N.fetch_add(1, Ordering::Relaxed) << 48)
}

/// RFC 3339 UTC time stamp (manifests only; never in artifacts).
pub fn now_utc() -> String {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let secs = d.as_secs() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, dd) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{dd:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        d.subsec_millis()
    )
}

fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}
