//! The content-addressed store (`.bpmcal/` by default).
//!
//! ```text
//! .bpmcal/
//!   LOCK                      advisory lock (flock), held by a running `run`
//!   objects/ab/<hash>.<ext>   artifacts, named by the blake3 hash of their bytes
//!   instances/<key>.json      one manifest per finished stage instance
//!   last/<pipeline>/INDEX     each instance id's last key and checked fingerprints (last_index.rs)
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
    #[error("the store {path} is locked by another bpmcal run; wait for it to finish (bpmcal waits for the lock unless --no-wait is given)")]
    Locked { path: String },
    #[error("{path}: not a bpmcal store layout this version recognises, so nothing was removed:\n  {}", problems.join("\n  "))]
    Layout { path: String, problems: Vec<String> },
    #[error("{0}")]
    Config(String),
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
    /// What a stage measured about its own run (times, how many dynamic
    /// instances were found cached): depends on the run, never on the key,
    /// so it lives here and never in an artifact or the summary.
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub telemetry: serde_json::Map<String, Json>,
    /// blake3 of this manifest's canonical JSON with this field empty:
    /// a manifest whose contents do not match it is never trusted.
    #[serde(default)]
    pub manifest_hash: String,
}

const MANIFEST_DOMAIN: &str = "bpmcal-manifest/1\n";

/// Largest manifest (or `last/` record) read; anything bigger is corrupt.
const MANIFEST_MAX_BYTES: u64 = 64 << 20;

impl Manifest {
    /// The hash `manifest_hash` must hold.
    pub fn digest(&self) -> String {
        let mut v = serde_json::to_value(self).expect("manifest serialises");
        v["manifest_hash"] = Json::String(String::new());
        let mut h = blake3::Hasher::new();
        h.update(MANIFEST_DOMAIN.as_bytes());
        h.update(super::key::canonical(&v).as_bytes());
        h.finalize().to_hex().to_string()
    }

    /// Everything that must hold for a manifest read from `instances/KEY.json`
    /// to be trusted: its own hash, its key, the key its recipe gives, and
    /// object names that stay inside `objects/`.
    fn check(&self, key: &str) -> Result<(), String> {
        if self.manifest_hash.is_empty() {
            return Err(
                "it records no manifest hash (written by an older bpmcal, or edited)".into(),
            );
        }
        let d = self.digest();
        if d != self.manifest_hash {
            return Err(format!(
                "its contents do not match its recorded hash {} (edited or corrupt; they hash to {d})",
                self.manifest_hash
            ));
        }
        if self.key != key {
            return Err(format!(
                "it records key {} but is stored under key {key} (copied over another instance's manifest?)",
                self.key
            ));
        }
        let recipe =
            super::key::instance_key(&self.stage, self.version, &self.params, &self.inputs);
        if recipe != self.key {
            return Err(format!(
                "its stage, version, parameters and inputs give key {recipe}, not its recorded key {}",
                self.key
            ));
        }
        for (name, o) in &self.outputs {
            if !is_hex_hash(&o.hash) || !is_hex_hash(&o.content) {
                return Err(format!("output `{name}`: malformed hash"));
            }
            if o.format.is_empty() || !o.format.bytes().all(|b| b.is_ascii_alphanumeric()) {
                return Err(format!("output `{name}`: malformed format {:?}", o.format));
            }
        }
        Ok(())
    }
}

/// A 64-digit lowercase hex string (a blake3 hash, a key).
pub fn is_hex_hash(s: &str) -> bool {
    s.len() == 64
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

pub struct Store {
    pub root: PathBuf,
    /// Handles on `objects/00` … `objects/ff` and `instances/`, opened on
    /// first use, for `stat` relative to them ([`Store::stat_object`]).
    dirs: DirHandles,
}

/// Lazily opened directory handles: 256 object subdirectories, then
/// `instances/`. A directory that cannot be opened yet (an object
/// subdirectory is created with its first object) is tried again next time.
struct DirHandles(Box<[std::sync::OnceLock<rustix::fd::OwnedFd>]>);

impl DirHandles {
    const INSTANCES: usize = 256;

    fn new() -> DirHandles {
        DirHandles((0..=Self::INSTANCES).map(|_| Default::default()).collect())
    }

    /// Handle `k`, opening `dir` for it if it is not open yet.
    fn get(&self, k: usize, dir: impl FnOnce() -> PathBuf) -> Option<&rustix::fd::OwnedFd> {
        use rustix::fs::{Mode, OFlags};
        let cell = &self.0[k];
        if let Some(fd) = cell.get() {
            return Some(fd);
        }
        let flags = OFlags::DIRECTORY | OFlags::RDONLY | OFlags::CLOEXEC;
        let fd = rustix::fs::open(dir(), flags, Mode::empty()).ok()?;
        // a racing thread may have set it first: either handle will do
        let _ = cell.set(fd);
        cell.get()
    }
}

/// blake3 of a file's bytes, hex.
pub fn hash_file(path: &Path) -> Result<String, StoreError> {
    let f = fs::File::open(path).map_err(io(path))?;
    let mut h = blake3::Hasher::new();
    h.update_reader(f).map_err(io(path))?;
    Ok(h.finalize().to_hex().to_string())
}

/// The bytes of a regular file no bigger than `max` (never through a
/// symlink, never from a device or a FIFO, which could block for ever).
fn read_small(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let md = fs::symlink_metadata(path)?;
    if !md.file_type().is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "not a regular file",
        ));
    }
    if md.len() > max {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "{} bytes, more than the {max} a store record may have",
                md.len()
            ),
        ));
    }
    fs::read(path)
}

/// A name nobody can predict: 128 bits from the OS (mixed with the pid,
/// the time and a counter, so it stays unique even without /dev/urandom).
pub fn random_name() -> String {
    use std::io::Read;
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let mut seed = [0u8; 32];
    if let Ok(mut f) = fs::File::open("/dev/urandom") {
        let _ = f.read_exact(&mut seed);
    }
    let mut h = blake3::Hasher::new();
    h.update(&seed);
    h.update(&std::process::id().to_le_bytes());
    h.update(&N.fetch_add(1, Ordering::Relaxed).to_le_bytes());
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    h.update(&t.to_le_bytes());
    h.finalize().to_hex()[..32].to_string()
}

/// Create a file that did not exist (`O_EXCL`: never opens an existing file
/// or follows a planted symlink) under a random name in `dir`, write
/// `bytes`, fsync. Returns its path.
fn write_exclusive(dir: &Path, prefix: &str, bytes: &[u8]) -> Result<PathBuf, StoreError> {
    write_exclusive_named(
        dir,
        std::iter::repeat_with(|| format!(".{prefix}.tmp-{}", random_name())),
        bytes,
    )
}

/// [`write_exclusive`] with the candidate names given (the first 8 tried).
fn write_exclusive_named(
    dir: &Path,
    names: impl Iterator<Item = String>,
    bytes: &[u8],
) -> Result<PathBuf, StoreError> {
    let mut last = None;
    for name in names.take(8) {
        let tmp = dir.join(name);
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(mut f) => {
                let r = f.write_all(bytes).and_then(|()| f.sync_all());
                if let Err(e) = r {
                    let _ = fs::remove_file(&tmp);
                    return Err(io(&tmp)(e));
                }
                return Ok(tmp);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => return Err(io(&tmp)(e)),
        }
    }
    Err(io(dir)(last.unwrap_or_else(|| {
        std::io::Error::other("no fresh temporary name")
    })))
}

fn file_label(path: &Path) -> String {
    path.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The directory `path` is in (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// A fresh random temporary name beside `path` (its directory created):
/// where an atomic write of `path` goes before the rename over it.
pub fn temp_beside(path: &Path) -> Result<PathBuf, StoreError> {
    let dir = parent_dir(path);
    fs::create_dir_all(dir).map_err(io(dir))?;
    Ok(dir.join(format!(".{}.tmp-{}", file_label(path), random_name())))
}

/// Write `bytes` to `path` atomically: a temporary file created exclusively
/// under a random name in the same directory, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let dir = parent_dir(path);
    fs::create_dir_all(dir).map_err(io(dir))?;
    let tmp = write_exclusive(dir, &file_label(path), bytes)?;
    fs::rename(&tmp, path).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        io(path)(e)
    })
}

/// Top-level entries of a store.
const LAYOUT: [&str; 7] = [
    "LOCK",
    "objects",
    "instances",
    "tmp",
    "last",
    "jobs",
    "quarantine",
];

/// A manifest that could not be trusted (verify and gc name it and go on).
#[derive(Debug, Clone)]
pub struct BadManifest {
    pub path: PathBuf,
    pub problem: String,
}

impl Store {
    /// Open (creating) the store at `root`.
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        for sub in ["objects", "instances", "tmp", "last"] {
            let d = root.join(sub);
            fs::create_dir_all(&d).map_err(io(&d))?;
        }
        Ok(Store::at(root))
    }

    /// Open an existing store without creating anything (for `gc`).
    pub fn open_existing(root: &Path) -> Result<Self, StoreError> {
        let md = fs::metadata(root).map_err(io(root))?;
        let inst = root.join("instances");
        if !md.is_dir() || !inst.is_dir() {
            return Err(StoreError::Layout {
                path: root.display().to_string(),
                problems: vec!["it has no `instances/` directory: not a bpmcal store".into()],
            });
        }
        Ok(Store::at(root))
    }

    /// The store directory: `--store`, else `$BPMCAL_STORE`, else `.bpmcal`.
    /// An empty `BPMCAL_STORE` is refused (it would make the working
    /// directory the store).
    pub fn default_root(flag: Option<&Path>) -> Result<PathBuf, StoreError> {
        if let Some(p) = flag {
            if p.as_os_str().is_empty() {
                return Err(StoreError::Config(
                    "--store: empty path (give the store directory)".into(),
                ));
            }
            return Ok(p.to_path_buf());
        }
        if let Some(p) = std::env::var_os(STORE_ENV) {
            if p.is_empty() {
                return Err(StoreError::Config(format!(
                    "{STORE_ENV} is set but empty; set it to the store directory or unset it (default .bpmcal)"
                )));
            }
            return Ok(PathBuf::from(p));
        }
        Ok(PathBuf::from(".bpmcal"))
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

    fn at(root: &Path) -> Store {
        Store {
            root: root.to_path_buf(),
            dirs: DirHandles::new(),
        }
    }

    /// `stat` (not following a symlink) of object `hash.format`, relative to
    /// the handle on its subdirectory: the kernel then looks up one name
    /// instead of walking the whole path (a no-op rerun stats every object).
    pub fn stat_object(&self, hash: &str, format: &str) -> Option<rustix::fs::Stat> {
        let sub = hash.get(..2).and_then(|d| u8::from_str_radix(d, 16).ok());
        let plain = is_hex_hash(hash) && format.bytes().all(|b| b.is_ascii_alphanumeric());
        let dir = match sub {
            Some(k) if plain => self
                .dirs
                .get(k as usize, || self.root.join("objects").join(&hash[..2])),
            _ => None,
        };
        match dir {
            Some(dir) => {
                let name = format!("{hash}.{format}");
                rustix::fs::statat(dir, name.as_str(), rustix::fs::AtFlags::SYMLINK_NOFOLLOW).ok()
            }
            // no handle (not a hash, no such directory yet, or no file
            // descriptor left): the whole path
            None => rustix::fs::lstat(self.object_path(hash, format)).ok(),
        }
    }

    /// `stat` (not following a symlink) of `key`'s manifest, relative to the
    /// handle on `instances/` (the whole path when there is none).
    pub fn stat_manifest(&self, key: &str) -> Option<rustix::fs::Stat> {
        let dir = if is_hex_hash(key) {
            self.dirs
                .get(DirHandles::INSTANCES, || self.root.join("instances"))
        } else {
            None
        };
        match dir {
            Some(dir) => {
                let name = format!("{key}.json");
                rustix::fs::statat(dir, name.as_str(), rustix::fs::AtFlags::SYMLINK_NOFOLLOW).ok()
            }
            None => rustix::fs::lstat(self.manifest_path(key)).ok(),
        }
    }

    /// `objects/<first two digits>/<hash>.<format>`.
    pub fn object_path(&self, hash: &str, format: &str) -> PathBuf {
        let sub = hash.get(..2).unwrap_or("__");
        self.under_root(&["objects/", sub, "/", hash, ".", format])
    }

    pub fn manifest_path(&self, key: &str) -> PathBuf {
        self.under_root(&["instances/", key, ".json"])
    }

    /// The root joined with the concatenation of `parts`, built in one
    /// buffer (every cached instance's manifest and outputs are located on
    /// every run); the same path `root.join(..)` gives.
    fn under_root(&self, parts: &[&str]) -> PathBuf {
        let root = self.root.as_os_str();
        let len = root.len() + 1 + parts.iter().map(|p| p.len()).sum::<usize>();
        let mut p = std::ffi::OsString::with_capacity(len);
        p.push(root);
        if !root.is_empty() && !root.as_encoded_bytes().ends_with(b"/") {
            p.push("/");
        }
        for part in parts {
            p.push(part);
        }
        PathBuf::from(p)
    }

    /// Write `bytes` to `path` (inside the store) atomically, through a
    /// temporary file created exclusively in the store's own `tmp/`. When
    /// `tmp/` is on another file system, the temporary goes next to `path`.
    pub fn write_atomic(&self, path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
        let dir = path.parent().unwrap_or(&self.root);
        fs::create_dir_all(dir).map_err(io(dir))?;
        let tmpdir = self.root.join("tmp");
        fs::create_dir_all(&tmpdir).map_err(io(&tmpdir))?;
        let tmp = write_exclusive(&tmpdir, &file_label(path), bytes)?;
        match fs::rename(&tmp, path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::CrossesDevices => {
                let _ = fs::remove_file(&tmp);
                write_atomic(path, bytes)
            }
            Err(e) => {
                let _ = fs::remove_file(&tmp);
                Err(io(path)(e))
            }
        }
    }

    /// A fresh scratch directory, created exclusively under a random name.
    pub fn scratch(&self, key: &str) -> Result<PathBuf, StoreError> {
        let t = self.root.join("tmp");
        fs::create_dir_all(&t).map_err(io(&t))?;
        let prefix = key.get(..16).unwrap_or("instance");
        let mut last = None;
        for _ in 0..8 {
            let d = t.join(format!("{prefix}-{}", random_name()));
            match fs::create_dir(&d) {
                Ok(()) => return Ok(d),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
                Err(e) => return Err(io(&d)(e)),
            }
        }
        Err(io(&t)(last.unwrap_or_else(|| {
            std::io::Error::other("no fresh scratch name")
        })))
    }

    /// Move a finished file into `objects/` under its hash.
    pub fn publish_object(&self, file: &Path, format: &str) -> Result<OutputRecord, StoreError> {
        let hash = hash_file(file)?;
        let side = PathBuf::from(format!("{}.content", file.display()));
        let content = match read_small(&side, 1024) {
            Ok(c) => String::from_utf8_lossy(&c).trim().to_string(),
            Err(_) => hash.clone(),
        };
        let bytes = fs::metadata(file).map_err(io(file))?.len();
        let dest = self.object_path(&hash, format);
        let dir = dest.parent().unwrap();
        fs::create_dir_all(dir).map_err(io(dir))?;
        let existing = fs::symlink_metadata(&dest).ok();
        let ok = existing.as_ref().is_some_and(|m| m.file_type().is_file())
            && hash_file(&dest).map(|h| h == hash).unwrap_or(false);
        if let Some(m) = existing.filter(|m| !m.file_type().is_file()) {
            // Something else (a directory, a symlink) sits at the object's
            // path: corruption. Keep it for inspection in quarantine/ (never
            // followed, never deleted) and put the object in its place.
            let q = self.root.join("quarantine");
            fs::create_dir_all(&q).map_err(io(&q))?;
            let aside = q.join(format!(
                "{}.{}.{}",
                dest.file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or("object"),
                if m.is_dir() { "dir" } else { "other" },
                random_name()
            ));
            fs::rename(&dest, &aside).map_err(io(&dest))?;
        }
        if ok {
            fs::remove_file(file).map_err(io(file))?;
        } else {
            match fs::rename(file, &dest) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::CrossesDevices => {
                    // Scratch on another file system: copy next to the
                    // object, then rename.
                    let data = fs::read(file).map_err(io(file))?;
                    write_atomic(&dest, &data)?;
                    let _ = fs::remove_file(file);
                }
                Err(e) => return Err(io(&dest)(e)),
            }
        }
        Ok(OutputRecord {
            hash,
            content,
            format: format.to_string(),
            bytes,
        })
    }

    /// The manifest of `key`, checked: `Ok(None)` when there is none, an
    /// error naming what is wrong when it cannot be trusted.
    pub fn read_manifest(&self, key: &str) -> Result<Option<Manifest>, StoreError> {
        let p = self.manifest_path(key);
        let bad = |message: String| StoreError::Manifest {
            path: p.display().to_string(),
            message,
        };
        if !is_hex_hash(key) {
            return Err(bad(format!("{key:?} is not an instance key")));
        }
        let b = match read_small(&p, MANIFEST_MAX_BYTES) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                return Err(bad(e.to_string()))
            }
            Err(e) => return Err(io(&p)(e)),
        };
        let m: Manifest = serde_json::from_slice(&b).map_err(|e| bad(e.to_string()))?;
        m.check(key).map_err(bad)?;
        Ok(Some(m))
    }

    /// Move an untrusted manifest out of `instances/` into `quarantine/`
    /// (kept for inspection; the instance is recomputed). Returns where.
    pub fn quarantine(&self, key: &str) -> Result<PathBuf, StoreError> {
        let q = self.root.join("quarantine");
        fs::create_dir_all(&q).map_err(io(&q))?;
        let from = self.manifest_path(key);
        let to = q.join(format!("{key}.json.{}", random_name()));
        fs::rename(&from, &to).map_err(io(&from))?;
        Ok(to)
    }

    pub fn write_manifest(&self, m: &Manifest) -> Result<(), StoreError> {
        let mut m = m.clone();
        m.manifest_hash = m.digest();
        let bytes = serde_json::to_vec_pretty(&m).expect("manifest serialises");
        self.write_atomic(&self.manifest_path(&m.key), &bytes)
    }

    /// Do all outputs of `m` exist with the recorded bytes?
    pub fn outputs_intact(&self, m: &Manifest) -> Vec<(String, String)> {
        let mut bad = Vec::new();
        for (name, o) in &m.outputs {
            let p = self.object_path(&o.hash, &o.format);
            let regular = fs::symlink_metadata(&p).map(|md| md.file_type().is_file());
            match regular {
                Ok(false) => {
                    bad.push((
                        name.clone(),
                        format!("{} is not a regular file", p.display()),
                    ));
                    continue;
                }
                Err(_) => {
                    bad.push((name.clone(), format!("{} is missing", p.display())));
                    continue;
                }
                Ok(true) => {}
            }
            match hash_file(&p) {
                Ok(h) if h == o.hash => {}
                Ok(_) => bad.push((
                    name.clone(),
                    format!(
                        "{} is corrupt (its bytes no longer match its hash)",
                        p.display()
                    ),
                )),
                Err(_) => bad.push((name.clone(), format!("{} is unreadable", p.display()))),
            }
        }
        bad
    }

    /// Every trusted manifest, and every entry of `instances/` that is not
    /// one (stray files, corrupt or edited manifests), named with its
    /// problem. Only an unreadable `instances/` directory is an error.
    pub fn scan_manifests(&self) -> Result<(Vec<Manifest>, Vec<BadManifest>), StoreError> {
        let d = self.root.join("instances");
        let mut out = Vec::new();
        let mut bad = Vec::new();
        let mut entries: Vec<_> = fs::read_dir(&d)
            .map_err(io(&d))?
            .filter_map(|e| e.ok())
            .collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            let Some(key) = name.strip_suffix(".json").filter(|k| is_hex_hash(k)) else {
                bad.push(BadManifest {
                    path,
                    problem: "stray entry (manifests are named KEY.json)".into(),
                });
                continue;
            };
            match self.read_manifest(key) {
                Ok(Some(m)) => out.push(m),
                Ok(None) => {}
                Err(err) => bad.push(BadManifest {
                    path,
                    problem: match err {
                        StoreError::Manifest { message, .. } => message,
                        other => other.to_string(),
                    },
                }),
            }
        }
        Ok((out, bad))
    }

    /// Every trusted manifest (untrusted entries are left out).
    pub fn manifests(&self) -> Result<Vec<Manifest>, StoreError> {
        Ok(self.scan_manifests()?.0)
    }

    /// The directory of a pipeline's `last/` records (one path component
    /// under `last/`, never `.` or `..`).
    pub fn last_dir(&self, pipeline: &str) -> PathBuf {
        self.root.join("last").join(safe_component(pipeline))
    }

    /// Everything `gc` would touch, checked before anything is removed: the
    /// store's own directories are real directories (not symlinks), every
    /// top-level entry is one the store makes, `objects/` holds only
    /// two-hex-digit directories of regular files named by their hash.
    pub fn check_layout(&self) -> Result<(), StoreError> {
        let mut problems = Vec::new();
        let kind = |p: &Path| fs::symlink_metadata(p).map(|m| m.file_type());
        match fs::read_dir(&self.root) {
            Ok(rd) => {
                for e in rd.flatten() {
                    let name = e.file_name().to_string_lossy().into_owned();
                    if !LAYOUT.contains(&name.as_str()) {
                        problems.push(format!("unexpected entry `{name}` at the top level"));
                    }
                }
            }
            Err(e) => problems.push(format!("cannot list the store: {e}")),
        }
        for sub in ["objects", "instances", "tmp", "last", "jobs", "quarantine"] {
            let p = self.root.join(sub);
            match kind(&p) {
                Ok(t) if t.is_dir() => {}
                Ok(t) if t.is_symlink() => problems.push(format!(
                    "`{sub}` is a symlink (gc never follows a symlink out of the store)"
                )),
                Ok(_) => problems.push(format!("`{sub}` is not a directory")),
                Err(_) if matches!(sub, "jobs" | "quarantine" | "tmp" | "last") => {}
                Err(e) => problems.push(format!("`{sub}`: {e}")),
            }
        }
        if let Ok(t) = kind(&self.root.join("LOCK")) {
            if !t.is_file() {
                problems.push("`LOCK` is not a regular file".into());
            }
        }
        let objs = self.root.join("objects");
        if kind(&objs).is_ok_and(|t| t.is_dir()) {
            match fs::read_dir(&objs) {
                Ok(rd) => {
                    for sub in rd.flatten() {
                        let name = sub.file_name().to_string_lossy().into_owned();
                        let t = sub.file_type();
                        let hex2 = name.len() == 2
                            && name
                                .bytes()
                                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
                        match t {
                            Ok(t) if t.is_symlink() => {
                                problems.push(format!("`objects/{name}` is a symlink"));
                                continue;
                            }
                            Ok(t) if t.is_dir() && hex2 => {}
                            _ => {
                                problems.push(format!(
                                    "`objects/{name}` is not a two-hex-digit directory"
                                ));
                                continue;
                            }
                        }
                        match fs::read_dir(sub.path()) {
                            Ok(files) => {
                                for f in files.flatten() {
                                    let fname = f.file_name().to_string_lossy().into_owned();
                                    let regular = f.file_type().is_ok_and(|t| t.is_file());
                                    let named = fname.split_once('.').is_some_and(|(h, _)| {
                                        is_hex_hash(h) && h.starts_with(&name)
                                    });
                                    if !regular {
                                        problems.push(format!(
                                            "`objects/{name}/{fname}` is not a regular file"
                                        ));
                                    } else if !named {
                                        problems.push(format!(
                                            "`objects/{name}/{fname}` is not named HASH.FORMAT"
                                        ));
                                    }
                                }
                            }
                            Err(e) => problems.push(format!("`objects/{name}`: {e}")),
                        }
                    }
                }
                Err(e) => problems.push(format!("`objects`: {e}")),
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(StoreError::Layout {
                path: self.root.display().to_string(),
                problems,
            })
        }
    }

    /// Remove scratch directories and objects no manifest refers to.
    /// Refuses (removing nothing) a store whose layout it does not
    /// recognise; never follows a symlink; keeps every object an untrusted
    /// manifest mentions. Returns (objects removed, bytes freed, scratch
    /// entries removed, untrusted manifests).
    pub fn gc(&self) -> Result<GcReport, StoreError> {
        self.gc_with(None, false)
    }

    /// [`Store::gc`], and with `keep` also every trusted manifest whose key
    /// is not in `keep` (and then the objects only those manifests
    /// referred to). Untrusted manifests are never removed and their
    /// objects are kept. With `dry_run` nothing is removed: the report
    /// lists what would go.
    pub fn gc_with(
        &self,
        keep: Option<&std::collections::HashSet<String>>,
        dry_run: bool,
    ) -> Result<GcReport, StoreError> {
        self.check_layout()?;
        let (good, bad) = self.scan_manifests()?;
        let mut r = GcReport::default();
        let mut live = std::collections::HashSet::new();
        for m in &good {
            if keep.is_some_and(|k| !k.contains(&m.key)) {
                let p = self.manifest_path(&m.key);
                // scan_manifests read it as a regular file under
                // instances/ named KEY.json; a symlink is never removed
                // (nor followed).
                let Ok(md) = fs::symlink_metadata(&p) else {
                    continue;
                };
                if !md.file_type().is_file() {
                    continue;
                }
                if !dry_run {
                    fs::remove_file(&p).map_err(io(&p))?;
                }
                r.manifests += 1;
                r.bytes += md.len();
                r.removed_manifests.push(GcItem {
                    path: p,
                    bytes: md.len(),
                    what: format!("{} ({})", m.instance, m.stage),
                });
                continue;
            }
            for o in m.outputs.values() {
                live.insert(o.hash.clone());
            }
        }
        // Objects named in a manifest that cannot be trusted are kept (the
        // manifest may be repaired or inspected).
        let mentioned: Vec<String> = bad
            .iter()
            .filter_map(|b| read_small(&b.path, MANIFEST_MAX_BYTES).ok())
            .map(|b| String::from_utf8_lossy(&b).into_owned())
            .collect();
        r.untrusted = bad;
        let objs = self.root.join("objects");
        let real_dir = |p: &Path| fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_dir());
        let mut subs: Vec<_> = fs::read_dir(&objs).map_err(io(&objs))?.flatten().collect();
        subs.sort_by_key(|e| e.file_name());
        for sub in subs {
            let sp = sub.path();
            if !real_dir(&sp) {
                continue;
            }
            let mut files: Vec<_> = fs::read_dir(&sp).map_err(io(&sp))?.flatten().collect();
            files.sort_by_key(|e| e.file_name());
            for f in files {
                let fp = f.path();
                let Ok(md) = fs::symlink_metadata(&fp) else {
                    continue;
                };
                if !md.file_type().is_file() {
                    continue;
                }
                let name = f.file_name().to_string_lossy().into_owned();
                let hash = name.split('.').next().unwrap_or_default().to_string();
                if live.contains(&hash) || mentioned.iter().any(|t| t.contains(&hash)) {
                    continue;
                }
                if !dry_run {
                    fs::remove_file(&fp).map_err(io(&fp))?;
                }
                r.objects += 1;
                r.bytes += md.len();
                r.removed_objects.push(GcItem {
                    path: fp,
                    bytes: md.len(),
                    what: String::new(),
                });
            }
        }
        let t = self.root.join("tmp");
        if real_dir(&t) {
            for d in fs::read_dir(&t).map_err(io(&t))?.flatten() {
                let p = d.path();
                let Ok(md) = fs::symlink_metadata(&p) else {
                    continue;
                };
                if dry_run {
                    r.scratch += 1;
                    continue;
                }
                // remove_dir_all does not follow symlinks inside the tree;
                // a symlink itself is unlinked, never followed.
                let res = if md.file_type().is_dir() {
                    fs::remove_dir_all(&p)
                } else {
                    fs::remove_file(&p)
                };
                if res.is_ok() {
                    r.scratch += 1;
                }
            }
        }
        Ok(r)
    }
}

/// One file `gc` removed (or would remove).
#[derive(Debug, Clone)]
pub struct GcItem {
    pub path: PathBuf,
    pub bytes: u64,
    /// For a manifest: its instance and stage.
    pub what: String,
}

/// What `gc` did (or, dry, would do).
#[derive(Debug, Default)]
pub struct GcReport {
    /// Objects removed.
    pub objects: usize,
    /// Manifests removed (`gc --keep` only).
    pub manifests: usize,
    /// Bytes of the objects and manifests removed.
    pub bytes: u64,
    pub removed_objects: Vec<GcItem>,
    pub removed_manifests: Vec<GcItem>,
    pub scratch: usize,
    pub untrusted: Vec<BadManifest>,
}

/// RFC 3339 UTC time stamp (manifests only; never in artifacts).
/// `s` as one path component: separators replaced, never `.` or `..`.
fn safe_component(s: &str) -> String {
    let t = s.replace(['/', '\\', '[', ']', '\0'], "_");
    if t.is_empty() || t.starts_with('.') {
        format!("_{t}")
    } else {
        t
    }
}

/// The key an older bpmcal recorded for instance `id` in the per-id
/// record `DIR/<id>.json` (see `last_index.rs` for today's index).
pub fn read_last_record(dir: &Path, id: &str) -> Option<String> {
    let p = dir.join(format!("{}.json", safe_component(id)));
    read_small(&p, 4096)
        .ok()
        .map(|b| String::from_utf8_lossy(&b).trim().to_string())
        .filter(|k| is_hex_hash(k))
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_files_never_follow_a_planted_symlink() {
        let d = tempfile::tempdir().unwrap();
        let victim = d.path().join("victim");
        fs::write(&victim, "someone else's file").unwrap();
        let dir = d.path().join("store-tmp");
        fs::create_dir(&dir).unwrap();
        std::os::unix::fs::symlink(&victim, dir.join("planted")).unwrap();
        let names = ["planted".to_string(), "fresh".to_string()].into_iter();
        let p = write_exclusive_named(&dir, names, b"ours").unwrap();
        assert_eq!(p, dir.join("fresh"));
        assert_eq!(fs::read(&p).unwrap(), b"ours");
        assert_eq!(fs::read_to_string(&victim).unwrap(), "someone else's file");
        // Only planted names: refused, nothing written through them.
        let e = write_exclusive_named(&dir, std::iter::repeat("planted".to_string()), b"x");
        assert!(e.is_err());
        assert_eq!(fs::read_to_string(&victim).unwrap(), "someone else's file");
    }

    #[test]
    fn temp_names_are_unpredictable_and_unique() {
        let names: std::collections::HashSet<String> = (0..1000).map(|_| random_name()).collect();
        assert_eq!(names.len(), 1000);
        assert!(names
            .iter()
            .all(|n| n.len() == 32 && n.bytes().all(|b| b.is_ascii_hexdigit())));
        assert!(!names.contains(&std::process::id().to_string()));
    }

    #[test]
    fn store_writes_go_through_its_own_tmp_and_leave_nothing_behind() {
        let d = tempfile::tempdir().unwrap();
        let s = Store::open(d.path()).unwrap();
        let target = d.path().join("last/p/x.json");
        s.write_atomic(&target, b"k1").unwrap();
        s.write_atomic(&target, b"k2").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"k2");
        assert_eq!(fs::read_dir(d.path().join("tmp")).unwrap().count(), 0);
        assert_eq!(fs::read_dir(d.path().join("last/p")).unwrap().count(), 1);
        // A scratch directory is new, never an existing one.
        let a = s.scratch(&"a".repeat(64)).unwrap();
        let b = s.scratch(&"a".repeat(64)).unwrap();
        assert_ne!(a, b);
    }

    #[test]
    fn a_manifest_is_trusted_only_when_its_hash_key_and_recipe_agree() {
        let d = tempfile::tempdir().unwrap();
        let s = Store::open(d.path()).unwrap();
        let params = serde_json::Map::new();
        let inputs = std::collections::BTreeMap::new();
        let key = super::super::key::instance_key("packing", 1, &params, &inputs);
        let m = Manifest {
            key: key.clone(),
            stage: "packing".into(),
            version: 1,
            instance: "p".into(),
            pipeline: "t".into(),
            params,
            inputs,
            input_keys: Default::default(),
            outputs: Default::default(),
            summary: Default::default(),
            children: vec![],
            bpmcal_version: "0".into(),
            started: now_utc(),
            finished: now_utc(),
            wall_s: 0.5,
            ran_on: Default::default(),
            telemetry: Default::default(),
            manifest_hash: String::new(),
        };
        s.write_manifest(&m).unwrap();
        assert!(s.read_manifest(&key).unwrap().is_some());
        // Another version under the same key: the recipe disagrees.
        let mut other = m.clone();
        other.version = 2;
        other.manifest_hash = other.digest();
        fs::write(s.manifest_path(&key), serde_json::to_vec(&other).unwrap()).unwrap();
        let e = s.read_manifest(&key).unwrap_err().to_string();
        assert!(e.contains("give key"), "{e}");
        // A path that is not a key is never read.
        assert!(s.read_manifest("../../etc/passwd").is_err());
    }

    #[test]
    fn object_and_manifest_paths_are_the_joined_paths_whatever_the_root_spelling() {
        for root in ["", "rel", "/abs/store", "/abs/store/"] {
            let st = Store::at(Path::new(root));
            let h = "ab".to_string() + &"c".repeat(62);
            let want = PathBuf::from(root)
                .join("objects")
                .join("ab")
                .join(format!("{h}.parquet"));
            assert_eq!(st.object_path(&h, "parquet").as_os_str(), want.as_os_str());
            let want = PathBuf::from(root)
                .join("instances")
                .join(format!("{h}.json"));
            assert_eq!(st.manifest_path(&h).as_os_str(), want.as_os_str());
        }
    }

    #[test]
    #[allow(clippy::unnecessary_cast)] // `stat` field types differ between targets
    fn a_directory_missing_at_the_first_stat_is_opened_once_it_exists() {
        use std::os::unix::fs::MetadataExt;
        let d = tempfile::tempdir().unwrap();
        let st = Store::open(d.path()).unwrap();
        let h = "ab".to_string() + &"c".repeat(62);
        assert!(st.stat_object(&h, "parquet").is_none(), "missing");
        assert!(st.stat_manifest(&h).is_none(), "missing");
        let obj = st.object_path(&h, "parquet");
        fs::create_dir_all(obj.parent().unwrap()).unwrap();
        fs::write(&obj, b"12345").unwrap();
        fs::write(st.manifest_path(&h), b"{}").unwrap();
        for (got, path) in [
            (st.stat_object(&h, "parquet").unwrap(), obj.clone()),
            (st.stat_manifest(&h).unwrap(), st.manifest_path(&h)),
        ] {
            let md = fs::symlink_metadata(&path).unwrap();
            assert_eq!(
                (
                    got.st_ino as u64,
                    got.st_size as u64,
                    got.st_ctime_nsec as i64
                ),
                (md.ino(), md.size(), md.ctime_nsec())
            );
        }
        // replaced under the same name after the handle was opened: the
        // handle looks the name up afresh
        let before = st.stat_object(&h, "parquet").unwrap().st_ino;
        let other = d.path().join("other");
        fs::write(&other, b"123456").unwrap();
        fs::rename(&other, &obj).unwrap();
        let after = st.stat_object(&h, "parquet").unwrap();
        assert_ne!(after.st_ino, before);
        assert_eq!(after.st_size, 6);
        // a name that is not a hash takes the path, and still answers
        assert!(st.stat_object("../../x", "parquet").is_none());
    }
}
