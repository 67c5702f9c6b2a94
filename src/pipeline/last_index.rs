//! The last run's record of a pipeline's instances, one file per pipeline:
//! for each instance id the key it last had (for "why stale") and, once a
//! run has checked that key's manifest and output objects, their file
//! fingerprints. A rerun trusts an unchanged result after one `stat` per
//! file instead of re-reading the manifest and re-hashing every object, so
//! a no-op rerun costs a few microseconds per instance.
//!
//! ```text
//! last/<pipeline>/INDEX
//!   bpmcal-last-index/1 <blake3 of everything after this line>
//!   <id>\t<key>\t<manifest fp>[\t<output>\t<hash>\t<content>\t<format>\t<bytes>\t<object fp>]...
//! ```
//!
//! A fingerprint is `dev.ino.size.mtime_s.mtime_ns.ctime_s.ctime_ns`, or
//! `-` when none is recorded. Every write through the file system moves
//! mtime or ctime (ctime cannot be set back), and a rename or copy changes
//! the inode or ctime, so a file that still has its recorded fingerprint
//! still has the bytes that were checked. Two things it cannot see:
//! a change within the file system's timestamp tick of the check (so a
//! fingerprint younger than [`RACY_S`] when the index is written is not
//! recorded, as git does for its index), and bit rot below the file system
//! (what `bpmcal verify`, which re-hashes everything, is for).
//!
//! The index is a cache: a missing, unreadable or edited one (its checksum
//! no longer matches) is ignored and rewritten, and every result is then
//! checked in full. A loaded index keeps its text: a line is decoded only
//! when its id is looked up, and written back as it was read unless this
//! run recorded the id anew (a 10⁵-instance index is about 56 MB, and
//! decoding it whole cost more than the run's `stat`s). Ids without an
//! entry fall back to the per-id `last/<pipeline>/<id>.json` records
//! older versions wrote.

use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::runner::relock;
use super::store::{is_hex_hash, Manifest, OutputRecord, Store, StoreError};

const HEADER: &str = "bpmcal-last-index/1";

/// A fingerprint whose ctime is less than this many seconds older than the
/// index being written is not recorded: a write in the same timestamp tick
/// as the check would not have changed it.
pub const RACY_S: i64 = 2;

/// Largest index read (a 10⁶-instance pipeline's is about 400 MB).
const INDEX_MAX_BYTES: u64 = 4 << 30;

/// What `stat` says about a regular file, enough to tell it was not
/// rewritten, replaced or renamed over since it was fingerprinted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fingerprint {
    dev: u64,
    ino: u64,
    size: u64,
    mtime: (i64, i64),
    ctime: (i64, i64),
}

impl Fingerprint {
    /// The fingerprint of a regular file (never through a symlink), or
    /// None when it is missing or not a regular file.
    pub fn of(path: &Path) -> Option<Fingerprint> {
        Fingerprint::of_stat(&rustix::fs::lstat(path).ok()?)
    }

    /// The fingerprint `st` describes, if it is a regular file's. Every
    /// fingerprint is taken through this one function, so a recorded and a
    /// fresh one compare field by field whichever `stat` call made them.
    // the `stat` field types differ between targets and back ends
    #[allow(clippy::unnecessary_cast)]
    pub fn of_stat(st: &rustix::fs::Stat) -> Option<Fingerprint> {
        let regular = rustix::fs::FileType::from_raw_mode(st.st_mode as _)
            == rustix::fs::FileType::RegularFile;
        regular.then_some(Fingerprint {
            dev: st.st_dev as u64,
            ino: st.st_ino as u64,
            size: st.st_size as u64,
            mtime: (st.st_mtime as i64, st.st_mtime_nsec as i64),
            ctime: (st.st_ctime as i64, st.st_ctime_nsec as i64),
        })
    }

    fn encode(&self, out: &mut String) {
        use std::fmt::Write;
        let _ = write!(
            out,
            "{}.{}.{}.{}.{}.{}.{}",
            self.dev, self.ino, self.size, self.mtime.0, self.mtime.1, self.ctime.0, self.ctime.1
        );
    }

    fn decode(s: &str) -> Result<Option<Fingerprint>, ()> {
        if s == "-" {
            return Ok(None);
        }
        let mut it = s.split('.');
        let mut u = || it.next().ok_or(())?.parse::<u64>().map_err(|_| ());
        let (dev, ino, size) = (u()?, u()?, u()?);
        let mut i = || -> Result<i64, ()> { u().map(|v| v as i64) };
        let fp = Fingerprint {
            dev,
            ino,
            size,
            mtime: (i()?, i()?),
            ctime: (i()?, i()?),
        };
        Ok(Some(fp))
    }

    /// Too young to be trusted at `now` (nanoseconds since the epoch).
    fn racy(&self, now: i128) -> bool {
        let ctime = self.ctime.0 as i128 * 1_000_000_000 + self.ctime.1 as i128;
        ctime >= now - RACY_S as i128 * 1_000_000_000
    }
}

/// One instance id's record.
#[derive(Debug, Clone, PartialEq)]
struct Entry {
    key: String,
    /// The manifest's fingerprint when it was checked (None: not checked,
    /// or too young when written).
    manifest: Option<Fingerprint>,
    /// The outputs by name, shared with the records a run hands out.
    outputs: Arc<BTreeMap<String, OutputRecord>>,
    /// Each output object's fingerprint, in `outputs`' order.
    objects: Vec<Option<Fingerprint>>,
}

impl Entry {
    fn new(
        key: String,
        manifest: Option<Fingerprint>,
        mut outputs: Vec<(String, OutputRecord, Option<Fingerprint>)>,
    ) -> Entry {
        outputs.sort_by(|a, b| a.0.cmp(&b.0));
        outputs.dedup_by(|a, b| a.0 == b.0);
        let objects = outputs.iter().map(|o| o.2).collect();
        Entry {
            key,
            manifest,
            outputs: Arc::new(outputs.into_iter().map(|(n, o, _)| (n, o)).collect()),
            objects,
        }
    }
}

/// One id's record: its line in the loaded index (a byte range of
/// [`LastIndex::text`], decoded when looked up), or what this run recorded.
#[derive(Debug, Clone)]
enum Stored {
    Line(std::ops::Range<usize>),
    Entry(Arc<Entry>),
}

/// The index of one pipeline, loaded once per run and written back (when
/// it changed) by [`LastIndex::flush`].
pub struct LastIndex {
    path: PathBuf,
    legacy_dir: PathBuf,
    /// The loaded index file's text (empty when there was none).
    text: String,
    entries: Mutex<HashMap<String, Stored>>,
    dirty: AtomicBool,
    /// When the index was last written, and how long that took.
    flushed: Mutex<(Instant, Duration)>,
}

impl LastIndex {
    /// The index of `pipeline` in `store` (empty when there is none or it
    /// cannot be trusted).
    pub fn load(store: &Store, pipeline: &str) -> LastIndex {
        let dir = store.last_dir(pipeline);
        let path = dir.join("INDEX");
        let (text, entries) = read_index(&path).unwrap_or_default();
        LastIndex {
            path,
            legacy_dir: dir,
            text,
            entries: Mutex::new(entries),
            dirty: AtomicBool::new(false),
            flushed: Mutex::new((Instant::now(), Duration::ZERO)),
        }
    }

    /// `id`'s entry, decoded from its line when it was read from the file
    /// (the lock is held only to find it). A line that does not decode
    /// (the checksum held, so only a bug writes one) counts as no entry.
    fn entry(&self, id: &str) -> Option<Arc<Entry>> {
        let stored = relock(&self.entries).get(id).cloned()?;
        match stored {
            Stored::Entry(e) => Some(e),
            Stored::Line(r) => decode_entry(&self.text[r]).ok().map(Arc::new),
        }
    }

    /// The key last recorded for instance `id`.
    pub fn key(&self, id: &str) -> Option<String> {
        if let Some(e) = self.entry(id) {
            return Some(e.key.clone());
        }
        super::store::read_last_record(&self.legacy_dir, id)
    }

    /// The outputs of `key`, if the index recorded `key` for `id` after
    /// checking it and its manifest and every output object still have the
    /// fingerprints recorded then.
    pub fn unchanged(
        &self,
        store: &Store,
        id: &str,
        key: &str,
    ) -> Option<Arc<BTreeMap<String, OutputRecord>>> {
        let e = self.unchanged_objects(store, id, key)?;
        if manifest_fingerprint(store, key) != e.manifest {
            return None;
        }
        Some(e.outputs.clone())
    }

    /// As [`LastIndex::unchanged`], with the manifest itself: read from the
    /// file whose open handle still has the recorded fingerprint (so it is
    /// the file that was checked, whatever was renamed over its path since
    /// the `stat`), and parsed without checking it again.
    pub fn unchanged_manifest(&self, store: &Store, id: &str, key: &str) -> Option<Manifest> {
        use std::io::Read;
        let e = self.unchanged_objects(store, id, key)?;
        let mut f = fs::File::open(store.manifest_path(key)).ok()?;
        if Fingerprint::of_stat(&rustix::fs::fstat(&f).ok()?) != e.manifest {
            return None;
        }
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).ok()?;
        let m: Manifest = serde_json::from_slice(&bytes).ok()?;
        (m.key == key).then_some(m)
    }

    /// `id`'s entry if it records `key`, a checked manifest, and objects
    /// that all still have their recorded fingerprints.
    fn unchanged_objects(&self, store: &Store, id: &str, key: &str) -> Option<Arc<Entry>> {
        let e = self
            .entry(id)
            .filter(|e| e.key == key && e.manifest.is_some())?;
        for (o, fp) in e.outputs.values().zip(&e.objects) {
            if fp.is_none() || object_fingerprint(store, o) != *fp {
                return None;
            }
        }
        Some(e)
    }

    /// Record `m` for `id`, with the fingerprints its manifest and objects
    /// have now: call it only right after they were checked (or written).
    pub fn record_checked(&self, store: &Store, id: &str, m: &Manifest) {
        let entry = Entry {
            key: m.key.clone(),
            manifest: manifest_fingerprint(store, &m.key),
            outputs: Arc::new(m.outputs.clone()),
            objects: m
                .outputs
                .values()
                .map(|o| object_fingerprint(store, o))
                .collect(),
        };
        if self.entry(id).as_deref() != Some(&entry) {
            relock(&self.entries).insert(id.to_string(), Stored::Entry(Arc::new(entry)));
            self.dirty.store(true, Ordering::Relaxed);
        }
    }

    /// Write the index if it changed (atomically, through the store's
    /// `tmp/`). Only a run holding the store lock may call it.
    pub fn flush(&self, store: &Store) -> Result<(), StoreError> {
        if !self.dirty.swap(false, Ordering::Relaxed) {
            return Ok(());
        }
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        let t0 = Instant::now();
        // a snapshot (ids and `Arc`s) under the lock, the encoding outside
        // it, so workers recording results are not held up by the encoding
        let snapshot = relock(&self.entries).clone();
        let text = encode(&snapshot, &self.text, now);
        drop(snapshot);
        let written = store.write_atomic(&self.path, text.as_bytes());
        *relock(&self.flushed) = (Instant::now(), t0.elapsed());
        written.inspect_err(|_| {
            self.dirty.store(true, Ordering::Relaxed);
        })
    }

    /// [`LastIndex::flush`] if the last write is more than `every` ago (so
    /// a killed run loses at most that much of its record), and more than
    /// 20 times as long ago as that write took (so a huge index costs at
    /// most 5 % of the run).
    pub fn flush_every(&self, store: &Store, every: Duration) -> Result<(), StoreError> {
        let (at, took) = *relock(&self.flushed);
        if at.elapsed() < every.max(took * 20) {
            return Ok(());
        }
        self.flush(store)
    }
}

/// The fingerprint of `key`'s manifest file.
fn manifest_fingerprint(store: &Store, key: &str) -> Option<Fingerprint> {
    Fingerprint::of_stat(&store.stat_manifest(key)?)
}

/// The fingerprint of an output's object file.
fn object_fingerprint(store: &Store, o: &OutputRecord) -> Option<Fingerprint> {
    Fingerprint::of_stat(&store.stat_object(&o.hash, &o.format)?)
}

/// `\`, tab, newline and carriage return escaped, so an id is one field.
fn escape(s: &str, out: &mut String) {
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\t' => out.push_str("\\t"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            c => out.push(c),
        }
    }
}

fn unescape(s: &str) -> Result<String, ()> {
    if !s.contains('\\') {
        return Ok(s.to_string());
    }
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars();
    while let Some(c) = it.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        out.push(match it.next().ok_or(())? {
            '\\' => '\\',
            't' => '\t',
            'n' => '\n',
            'r' => '\r',
            _ => return Err(()),
        });
    }
    Ok(out)
}

/// The index text: entries sorted by id, fingerprints younger than
/// [`RACY_S`] at `now` left out.
fn encode(map: &HashMap<String, Stored>, loaded: &str, now: i128) -> String {
    let mut ids: Vec<&String> = map.keys().collect();
    ids.sort();
    let fp = |f: &Option<Fingerprint>, out: &mut String| match f {
        Some(f) if !f.racy(now) => f.encode(out),
        _ => out.push('-'),
    };
    let mut body = String::with_capacity(map.len() * 320);
    for id in ids {
        let e = match &map[id] {
            // as read: its fingerprints were older than the racy window
            // when that index was written, so they still are
            Stored::Line(r) => {
                body.push_str(&loaded[r.clone()]);
                body.push('\n');
                continue;
            }
            Stored::Entry(e) => e,
        };
        escape(id, &mut body);
        body.push('\t');
        body.push_str(&e.key);
        body.push('\t');
        fp(&e.manifest, &mut body);
        for ((name, o), f) in e.outputs.iter().zip(&e.objects) {
            body.push('\t');
            escape(name, &mut body);
            body.push('\t');
            body.push_str(&o.hash);
            body.push('\t');
            body.push_str(&o.content);
            body.push('\t');
            body.push_str(&o.format);
            body.push('\t');
            body.push_str(&o.bytes.to_string());
            body.push('\t');
            fp(f, &mut body);
        }
        body.push('\n');
    }
    let sum = blake3::hash(body.as_bytes()).to_hex();
    format!("{HEADER} {sum}\n{body}")
}

/// An index file's text and its ids (each with its line's byte range in
/// that text), or None when there is none or it cannot be trusted (wrong
/// header or checksum, a line without a well-formed id, key and field
/// count). The lines themselves are decoded when looked up.
fn read_index(path: &Path) -> Option<(String, HashMap<String, Stored>)> {
    let md = fs::symlink_metadata(path).ok()?;
    if !md.file_type().is_file() || md.len() > INDEX_MAX_BYTES {
        return None;
    }
    let text = String::from_utf8(fs::read(path).ok()?).ok()?;
    let (head, body) = text.split_once('\n')?;
    let sum = head.strip_prefix(HEADER)?.strip_prefix(' ')?;
    if blake3::hash(body.as_bytes()).to_hex().as_str() != sum {
        return None;
    }
    // Lines are split and their ids read in parallel (a 10⁵-instance index
    // is about 56 MB); each keeps its range in `text`.
    use rayon::prelude::*;
    let start = text.as_ptr() as usize;
    let ids: Option<Vec<(String, Stored)>> = body
        .par_lines()
        .map(|l| {
            let at = l.as_ptr() as usize - start;
            let mut f = l.splitn(4, '\t');
            let (id, key, _manifest) = (f.next()?, f.next()?, f.next()?);
            let fields = 3 + f.next().map_or(0, |rest| rest.split('\t').count());
            let ok = is_hex_hash(key) && (fields - 3).is_multiple_of(6);
            ok.then_some(())?;
            Some((unescape(id).ok()?, Stored::Line(at..at + l.len())))
        })
        .collect();
    let map = ids?.into_iter().collect();
    Some((text, map))
}

/// An index line's entry, its id field left undecoded (a lookup knows it):
/// `<id> <key> <manifest fp>` and six fields per output.
fn decode_entry(line: &str) -> Result<Entry, ()> {
    let mut f = line.split('\t');
    let _id = f.next().ok_or(())?;
    let key = f.next().ok_or(())?;
    let manifest = Fingerprint::decode(f.next().ok_or(())?)?;
    if !is_hex_hash(key) {
        return Err(());
    }
    let mut outputs = Vec::with_capacity(2);
    while let Some(name) = f.next() {
        let mut field = || f.next().ok_or(());
        let (hash, content, format, bytes, fp) = (field()?, field()?, field()?, field()?, field()?);
        let ok = is_hex_hash(hash)
            && is_hex_hash(content)
            && !format.is_empty()
            && format.bytes().all(|b| b.is_ascii_alphanumeric());
        if !ok {
            return Err(());
        }
        let rec = OutputRecord {
            hash: hash.to_string(),
            content: content.to_string(),
            format: format.to_string(),
            bytes: bytes.parse().map_err(|_| ())?,
        };
        outputs.push((unescape(name)?, rec, Fingerprint::decode(fp)?));
    }
    Ok(Entry::new(key.to_string(), manifest, outputs))
}

#[cfg(test)]
mod tests {
    use super::*;

    const NS: i128 = 1_000_000_000;

    /// Entries as this run would record them.
    fn stored(map: &HashMap<String, Arc<Entry>>) -> HashMap<String, Stored> {
        map.iter()
            .map(|(id, e)| (id.clone(), Stored::Entry(e.clone())))
            .collect()
    }

    /// An index file's entries, every line decoded.
    fn read_decoded(p: &Path) -> Option<HashMap<String, Arc<Entry>>> {
        let (text, map) = read_index(p)?;
        let decode = |s: Stored| match s {
            Stored::Entry(e) => e,
            Stored::Line(r) => Arc::new(decode_entry(&text[r]).unwrap()),
        };
        Some(map.into_iter().map(|(id, s)| (id, decode(s))).collect())
    }

    fn record(c: char) -> OutputRecord {
        OutputRecord {
            hash: c.to_string().repeat(64),
            content: "c".repeat(64),
            format: "parquet".into(),
            bytes: 123,
        }
    }

    fn fp(ctime: i64) -> Option<Fingerprint> {
        Some(Fingerprint {
            dev: 2049,
            ino: 77,
            size: 123,
            mtime: (ctime, 5),
            ctime: (ctime, 999_999_999),
        })
    }

    #[test]
    fn an_index_reads_back_what_was_written_ids_escaped() {
        let mut map = HashMap::new();
        for id in ["p[0]", "tab\there", "back\\slash\nnewline", "ünï"] {
            let outputs = vec![
                ("particles".into(), record('b'), fp(1_000)),
                ("we\tird".into(), record('d'), None),
            ];
            let e = Entry::new("a".repeat(64), fp(1_000), outputs);
            map.insert(id.to_string(), Arc::new(e));
        }
        let text = encode(&stored(&map), "", 10_000 * NS);
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("INDEX");
        fs::write(&p, &text).unwrap();
        assert_eq!(read_decoded(&p).unwrap(), map);
        // Deterministic: the same entries give the same bytes.
        assert_eq!(encode(&stored(&map.clone()), "", 10_000 * NS), text);
    }

    #[test]
    fn a_fingerprint_younger_than_the_racy_window_is_not_recorded() {
        let mut map = HashMap::new();
        let e = Entry::new(
            "a".repeat(64),
            fp(1_000),
            vec![("o".into(), record('b'), fp(999))],
        );
        map.insert("x".to_string(), Arc::new(e));
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("INDEX");
        fs::write(&p, encode(&stored(&map), "", (1_000 + RACY_S as i128) * NS)).unwrap();
        let back = &read_decoded(&p).unwrap()["x"];
        assert_eq!(back.manifest, None, "ctime 1000.999999999 is racy at 1002");
        assert_eq!(back.objects[0], fp(999), "ctime 999.999999999 is not");
        fs::write(&p, encode(&stored(&map), "", (1_001 + RACY_S as i128) * NS)).unwrap();
        assert_eq!(read_decoded(&p).unwrap()["x"], map["x"]);
    }

    #[test]
    fn a_line_read_and_not_recorded_again_is_written_back_as_it_was_read() {
        let mut map = HashMap::new();
        for (id, c) in [("a[0]", 'b'), ("a[1]", 'd'), ("we\tird", 'e')] {
            let outputs = vec![("o".into(), record(c), fp(1_000))];
            map.insert(
                id.to_string(),
                Arc::new(Entry::new("a".repeat(64), fp(1_000), outputs)),
            );
        }
        let text = encode(&stored(&map), "", 10_000 * NS);
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("INDEX");
        fs::write(&p, &text).unwrap();
        let (loaded, mut lines) = read_index(&p).unwrap();
        assert!(lines.values().all(|s| matches!(s, Stored::Line(_))));
        // later, every line kept as read: the same bytes
        assert_eq!(encode(&lines, &loaded, 20_000 * NS), text);
        // one id recorded anew: its line changes, the others stay
        let e = Entry::new(
            "f".repeat(64),
            fp(1_000),
            vec![("o".into(), record('d'), fp(1_000))],
        );
        lines.insert("a[1]".into(), Stored::Entry(Arc::new(e.clone())));
        map.insert("a[1]".into(), Arc::new(e));
        assert_eq!(
            encode(&lines, &loaded, 20_000 * NS),
            encode(&stored(&map), "", 20_000 * NS)
        );
        // a line whose id field is malformed (checksum recomputed as a bug
        // would write it): the whole index is refused
        let body = text
            .split_once('\n')
            .unwrap()
            .1
            .replacen(&"a".repeat(64), "nothex", 1);
        let sum = blake3::hash(body.as_bytes()).to_hex();
        fs::write(&p, format!("{HEADER} {sum}\n{body}")).unwrap();
        assert!(read_index(&p).is_none());
    }

    #[test]
    fn an_edited_index_is_ignored_whole() {
        let mut map = HashMap::new();
        let e = Entry::new(
            "a".repeat(64),
            fp(1),
            vec![("o".into(), record('b'), fp(1))],
        );
        map.insert("x".to_string(), Arc::new(e));
        let text = encode(&stored(&map), "", 100 * NS);
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("INDEX");
        // Point the output at another object: the checksum no longer holds.
        fs::write(&p, text.replace(&"b".repeat(64), &"e".repeat(64))).unwrap();
        assert!(read_index(&p).is_none());
        fs::write(&p, &text[..text.len() - 3]).unwrap();
        assert!(read_index(&p).is_none());
        fs::write(&p, b"\xff\xfe garbage").unwrap();
        assert!(read_index(&p).is_none());
    }

    #[test]
    fn a_rewritten_file_changes_its_fingerprint_even_with_its_times_restored() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("f");
        fs::write(&p, b"abc").unwrap();
        let before = Fingerprint::of(&p).unwrap();
        let mtime = fs::metadata(&p).unwrap().modified().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        fs::write(&p, b"abd").unwrap();
        // Put mtime back as `touch -d` would: ctime still moves.
        fs::File::options()
            .write(true)
            .open(&p)
            .unwrap()
            .set_modified(mtime)
            .unwrap();
        let after = Fingerprint::of(&p).unwrap();
        assert_eq!(after.mtime, before.mtime);
        assert_ne!(after, before);
        assert_eq!(Fingerprint::of(&d.path().join("missing")), None);
        assert_eq!(Fingerprint::of(d.path()), None, "a directory has none");
    }
}
