//! Store integrity and hostile input: `gc` never deletes outside the store,
//! manifests are checked before they are trusted, panics are contained per
//! instance, bad parameter names and sizes are exit 2, never a hang.

mod common;
use common::*;

use std::os::unix::fs::symlink;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const SMALL: &str = r#"
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 10, ny: 11, radius: 1.0e-3, tol: 1.0e-6}
  sq:
    uses: packing
    with: {method: lattice, lattice: square, nx: 8, ny: 8, radius: 1.0e-3}
"#;

/// bpmcal with a deadline: a hang is a test failure, not a stuck suite.
fn bpmcal_within(dir: &Path, args: &[&str], env: &[(&str, &str)], secs: u64) -> Output {
    let mut c = Command::new(bin());
    c.args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    let mut child = c.spawn().expect("bpmcal starts");
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "bpmcal {args:?} still running after {secs} s (hang)\nstderr: {}",
                stderr(&o)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A directory outside the store with files a careless gc would delete.
fn bystander(root: &Path) -> PathBuf {
    let d = root.join("precious");
    std::fs::create_dir_all(d.join("sub")).unwrap();
    std::fs::write(d.join("thesis.tex"), "do not delete").unwrap();
    std::fs::write(d.join("sub/data.csv"), "1,2,3").unwrap();
    d
}

fn bystander_intact(d: &Path) {
    assert_eq!(
        std::fs::read_to_string(d.join("thesis.tex")).unwrap(),
        "do not delete"
    );
    assert_eq!(
        std::fs::read_to_string(d.join("sub/data.csv")).unwrap(),
        "1,2,3"
    );
}

fn small_store() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SMALL);
    run_json(dir.path(), "p.yaml", &[]);
    dir
}

fn manifests(store: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(store.join("instances"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

#[test]
fn gc_never_follows_a_symlinked_tmp_out_of_the_store() {
    let dir = small_store();
    let outside = bystander(dir.path());
    let tmp = dir.path().join(".bpmcal/tmp");
    std::fs::remove_dir_all(&tmp).unwrap();
    symlink(&outside, &tmp).unwrap();
    let o = bpmcal_within(dir.path(), &["gc"], &[], 60);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`tmp` is a symlink"), "{}", stderr(&o));
    bystander_intact(&outside);
}

#[test]
fn gc_never_follows_a_symlinked_objects_subdirectory() {
    let dir = small_store();
    let outside = bystander(dir.path());
    // A file named like an unreferenced object in the user's directory.
    let fake = format!("{}.parquet", "ab".repeat(32));
    std::fs::write(outside.join(&fake), "mine").unwrap();
    let objs = dir.path().join(".bpmcal/objects");
    let link = objs.join("ab");
    let _ = std::fs::remove_dir_all(&link);
    symlink(&outside, &link).unwrap();
    let before = std::fs::read_dir(&objs).unwrap().count();
    let o = bpmcal_within(dir.path(), &["gc"], &[], 60);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`objects/ab` is a symlink"),
        "{}",
        stderr(&o)
    );
    bystander_intact(&outside);
    assert_eq!(
        std::fs::read_to_string(outside.join(&fake)).unwrap(),
        "mine"
    );
    let after = std::fs::read_dir(&objs).unwrap().count();
    assert_eq!(before, after);
}

#[test]
fn gc_refuses_symlinked_object_files_and_unlinks_symlinks_in_tmp_without_following() {
    let dir = small_store();
    let outside = bystander(dir.path());
    let store = dir.path().join(".bpmcal");
    // A symlink in tmp/ is removed as a link; its target stays.
    symlink(&outside, store.join("tmp/planted")).unwrap();
    let o = bpmcal_within(dir.path(), &["gc"], &[], 60);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(store.join("tmp/planted")).is_err());
    bystander_intact(&outside);
    // An object file that is a symlink is not a layout gc knows: refused.
    let sub = store.join("objects/cd");
    std::fs::create_dir_all(&sub).unwrap();
    let obj = sub.join(format!("{}.parquet", "cd".repeat(32)));
    symlink(outside.join("thesis.tex"), &obj).unwrap();
    let o = bpmcal_within(dir.path(), &["gc"], &[], 60);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("is not a regular file"),
        "{}",
        stderr(&o)
    );
    bystander_intact(&outside);
    // Every instance is still served from the store.
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&again, "cached"), 2);
}

#[test]
fn gc_refuses_a_directory_that_is_not_a_store() {
    let dir = tempfile::tempdir().unwrap();
    let home = bystander(dir.path());
    std::fs::create_dir_all(home.join("tmp/keep")).unwrap();
    std::fs::create_dir_all(home.join("instances")).unwrap();
    let o = bpmcal_within(
        dir.path(),
        &["gc", "--store", home.to_str().unwrap()],
        &[],
        60,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("unexpected entry"), "{}", stderr(&o));
    assert!(
        home.join("tmp/keep").is_dir(),
        "gc removed a user directory"
    );
    assert!(!home.join("LOCK").exists(), "gc wrote into a non-store");
    bystander_intact(&home);
    // A directory without instances/ is no store at all; nothing is created.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = bpmcal_within(
        dir.path(),
        &["gc", "--store", empty.to_str().unwrap()],
        &[],
        60,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&empty).unwrap().count(), 0);
}

#[test]
fn gc_still_removes_unreferenced_objects_and_scratch() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    let sub = store.join("objects/ee");
    std::fs::create_dir_all(&sub).unwrap();
    let dead = sub.join(format!("{}.parquet", "ee".repeat(32)));
    std::fs::write(&dead, "unreferenced").unwrap();
    std::fs::create_dir_all(store.join("tmp/leftover/inner")).unwrap();
    let o = bpmcal_within(dir.path(), &["gc"], &[], 60);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dead.exists());
    assert!(!store.join("tmp/leftover").exists());
    assert!(
        stdout(&o).contains("removed 1 unreferenced artifacts"),
        "{}",
        stdout(&o)
    );
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&again, "cached"), 2);
}

#[test]
fn edited_manifest_summary_is_named_by_verify_and_recomputed_by_run() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    let first = run_json(dir.path(), "p.yaml", &[]);
    let key = stage(&first, "hex")["key"].as_str().unwrap().to_string();
    let p = store.join(format!("instances/{key}.json"));
    let text = std::fs::read_to_string(&p).unwrap();
    let particles = stage(&first, "hex")["summary"]["particles"]
        .as_u64()
        .unwrap();
    let edited = text.replacen(
        &format!("\"particles\": {particles}"),
        &format!("\"particles\": {}", particles + 1),
        1,
    );
    assert_ne!(edited, text, "the summary holds `particles`");
    std::fs::write(&p, edited).unwrap();
    let v = bpmcal_within(dir.path(), &["verify"], &[], 60);
    assert_eq!(v.status.code(), Some(1));
    assert!(
        stdout(&v).contains(&format!("CORRUPT MANIFEST {}", p.display()))
            || stdout(&v).contains(&format!("{key}.json")),
        "{}",
        stdout(&v)
    );
    assert!(
        stdout(&v).contains("do not match its recorded hash"),
        "{}",
        stdout(&v)
    );
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(stage(&again, "hex")["status"], "ran");
    assert_eq!(
        stage(&again, "hex")["summary"]["particles"].as_u64(),
        Some(particles),
        "the edited value is never served"
    );
    assert!(
        stage(&again, "hex")["reason"]
            .as_str()
            .unwrap()
            .contains("quarantine"),
        "{}",
        stage(&again, "hex")["reason"]
    );
    assert_eq!(
        std::fs::read_dir(store.join("quarantine")).unwrap().count(),
        1
    );
    assert!(bpmcal_within(dir.path(), &["verify"], &[], 60)
        .status
        .success());
}

#[test]
fn manifest_copied_over_another_keys_file_is_not_accepted() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    let first = run_json(dir.path(), "p.yaml", &[]);
    let hex = stage(&first, "hex")["key"].as_str().unwrap().to_string();
    let sq = stage(&first, "sq")["key"].as_str().unwrap().to_string();
    std::fs::copy(
        store.join(format!("instances/{sq}.json")),
        store.join(format!("instances/{hex}.json")),
    )
    .unwrap();
    let v = bpmcal_within(dir.path(), &["verify"], &[], 60);
    assert_eq!(v.status.code(), Some(1));
    assert!(stdout(&v).contains("stored under key"), "{}", stdout(&v));
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(stage(&again, "hex")["status"], "ran");
    assert_eq!(stage(&again, "sq")["status"], "cached");
    // The hex packing's own outputs again, not the square one's.
    assert_ne!(
        stage(&again, "hex")["outputs"]["particles"],
        stage(&again, "sq")["outputs"]["particles"]
    );
}

#[test]
fn stray_or_corrupt_instance_files_do_not_make_verify_or_gc_fail_outright() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    let ms = manifests(&store);
    assert_eq!(ms.len(), 2);
    // One stray file, one truncated manifest, one directory named like one.
    std::fs::write(store.join("instances/notes.json"), "{ not json").unwrap();
    let truncated = std::fs::read(&ms[0]).unwrap();
    std::fs::write(&ms[0], &truncated[..truncated.len() / 2]).unwrap();
    std::fs::create_dir_all(store.join(format!("instances/{}.json", "0".repeat(64)))).unwrap();
    let v = bpmcal_within(dir.path(), &["verify"], &[], 60);
    assert_eq!(v.status.code(), Some(1), "{}", stderr(&v));
    let out = stdout(&v);
    assert_eq!(out.matches("CORRUPT MANIFEST").count(), 3, "{out}");
    assert!(out.contains("notes.json"), "{out}");
    assert!(
        out.contains("1 corrupt manifests") || out.contains("3 corrupt manifests"),
        "{out}"
    );
    // gc goes on and keeps the objects the truncated manifest names.
    let objects_before = count_objects(&store);
    let g = bpmcal_within(dir.path(), &["gc"], &[], 60);
    assert!(g.status.success(), "{}", stderr(&g));
    assert!(
        stderr(&g).contains("kept every object it mentions"),
        "{}",
        stderr(&g)
    );
    assert_eq!(count_objects(&store), objects_before);
    // run repairs the corrupt one.
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&again, "ran") + count(&again, "cached"), 2);
    assert_eq!(count(&again, "ran"), 1);
}

fn count_objects(store: &Path) -> usize {
    std::fs::read_dir(store.join("objects"))
        .unwrap()
        .map(|d| std::fs::read_dir(d.unwrap().path()).unwrap().count())
        .sum()
}

const PANICKY: &str = r#"
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 10, ny: 11, radius: 1.0e-3, tol: 1.0e-6}
  fem:
    uses: fem_reference
    with: {bottom: roller, cells: 4}
  sq:
    uses: packing
    with: {method: lattice, lattice: square, nx: 8, ny: 8, radius: 1.0e-3}
"#;

#[test]
fn panicking_stage_fails_its_instance_exits_1_and_releases_the_lock() {
    for jobs in ["1", "2"] {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "p.yaml", PANICKY);
        let o = bpmcal_within(
            dir.path(),
            &["run", "p.yaml", "--json", "--jobs", jobs],
            &[("BPMCAL_INJECT_PANIC", "fem_reference")],
            120,
        );
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "--jobs {jobs}: {e}");
        assert!(
            e.contains("stage `fem` (fem_reference) failed") && e.contains("panicked"),
            "--jobs {jobs}: the failure names the instance: {e}"
        );
        let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(stage(&doc, "fem")["status"], "failed");
        assert_eq!(stage(&doc, "hex")["status"], "ran", "others still run");
        assert_eq!(stage(&doc, "sq")["status"], "ran");
        // The lock is free: a run that refuses to wait gets it.
        let o = bpmcal_within(dir.path(), &["run", "p.yaml", "--no-wait"], &[], 120);
        assert!(o.status.success(), "--jobs {jobs}: {}", stderr(&o));
        // Nothing half-written from the panicked instance is left behind.
        assert_eq!(
            std::fs::read_dir(dir.path().join(".bpmcal/tmp"))
                .unwrap()
                .count(),
            0
        );
    }
}

#[test]
fn empty_parameter_name_is_exit_2_not_an_infinite_loop() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SMALL);
    for set in ["hex.=5", ".nx=5", "="] {
        let o = bpmcal_within(dir.path(), &["run", "p.yaml", "--set", set], &[], 30);
        assert_eq!(o.status.code(), Some(2), "--set {set}: {}", stderr(&o));
        assert!(stderr(&o).contains("p.yaml"), "{}", stderr(&o));
    }
    write(
        dir.path(),
        "q.yaml",
        "stages:\n  hex:\n    uses: packing\n    with: {\"\": 1, method: lattice, nx: 4, ny: 4, radius: 1.0e-3}\n",
    );
    let o = bpmcal_within(dir.path(), &["run", "q.yaml"], &[], 30);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("empty parameter name"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("q.yaml:4"), "{}", stderr(&o));
}

#[test]
fn empty_bpmcal_store_is_refused_not_the_working_directory() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", SMALL);
    for args in [&["run", "p.yaml"][..], &["gc"][..], &["verify"][..]] {
        let o = bpmcal_within(dir.path(), args, &[("BPMCAL_STORE", "")], 30);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("BPMCAL_STORE"), "{}", stderr(&o));
    }
    let entries: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(entries, vec![std::ffi::OsString::from("p.yaml")]);
}

#[test]
fn a_pipeline_named_dotdot_stays_inside_last() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", &format!("name: \"..\"\n{SMALL}"));
    run_json(dir.path(), "p.yaml", &[]);
    let store = dir.path().join(".bpmcal");
    assert!(
        !store.join("hex.json").exists(),
        "last/.. escaped into the store root"
    );
    assert!(!dir.path().join("hex.json").exists());
    let last: Vec<_> = std::fs::read_dir(store.join("last"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(last.len(), 1);
    assert!(!last[0].starts_with('.'), "{last:?}");
    // gc accepts the store it made.
    assert!(bpmcal_within(dir.path(), &["gc"], &[], 30).status.success());
}

#[test]
fn lock_message_names_only_flags_that_exist() {
    let dir = small_store();
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .open(dir.path().join(".bpmcal/LOCK"))
        .unwrap();
    lock.lock().unwrap();
    let o = bpmcal_within(dir.path(), &["run", "p.yaml", "--no-wait"], &[], 30);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("locked by another bpmcal run"), "{e}");
    assert!(!e.contains("--wait)") && !e.contains("with --wait"), "{e}");
    // Every `--flag` the message names is one `run` accepts.
    let help = stdout(&bpmcal(dir.path(), &["run", "--help"]));
    for w in e.split(|c: char| c.is_whitespace() || c == '(' || c == ')' || c == ',') {
        if let Some(flag) = w.strip_prefix("--") {
            assert!(
                help.contains(&format!("--{flag}")),
                "--{flag} is not a flag: {e}"
            );
        }
    }
    drop(lock);
}

#[test]
fn a_compression_test_at_an_absurd_platen_speed_never_panics_or_hangs() {
    // This input used to index the contact grid out of range (a panic that
    // hung the run). Whatever the driver makes of it, it is no panic.
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}\n  c:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, max_strain: 1.0e-3, platen_velocity: 1.0e50}\n",
    );
    for jobs in ["1", "2"] {
        let o = bpmcal_within(dir.path(), &["run", "p.yaml", "--jobs", jobs], &[], 120);
        let e = stderr(&o);
        assert!(!e.contains("panicked"), "--jobs {jobs}: {e}");
        // The platen speed has a declared maximum (10 m/s): refused before
        // anything runs, naming the parameter.
        assert_eq!(o.status.code(), Some(2), "--jobs {jobs}: {e}");
        assert!(e.contains("`platen_velocity`"), "--jobs {jobs}: {e}");
    }
}

#[test]
fn a_store_whose_tmp_is_on_another_file_system_runs_and_verifies() {
    use std::os::unix::fs::MetadataExt;
    let dir = tempfile::tempdir().unwrap();
    let Ok(scratch) = tempfile::tempdir_in("/dev/shm") else {
        eprintln!("skipped: no /dev/shm");
        return;
    };
    let dev = |p: &Path| std::fs::metadata(p).unwrap().dev();
    if dev(dir.path()) == dev(scratch.path()) {
        eprintln!("skipped: /dev/shm is on the test directory's file system");
        return;
    }
    let store = dir.path().join(".bpmcal");
    std::fs::create_dir_all(&store).unwrap();
    symlink(scratch.path(), store.join("tmp")).unwrap();
    write(dir.path(), "p.yaml", SMALL);
    let first = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&first, "ran"), 2);
    assert!(bpmcal_within(dir.path(), &["verify"], &[], 60)
        .status
        .success());
    let again = run_json(dir.path(), "p.yaml", &[]);
    assert_eq!(count(&again, "cached"), 2);
    // Nothing left behind in the scratch file system.
    assert_eq!(std::fs::read_dir(scratch.path()).unwrap().count(), 0);
}

#[test]
fn an_object_path_replaced_by_a_directory_is_quarantined_and_the_object_rewritten() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    let first = run_json(dir.path(), "p.yaml", &[]);
    let obj = dir.path().join(
        stage(&first, "hex")["outputs"]["particles"]
            .as_str()
            .unwrap(),
    );
    let bytes = std::fs::read(&obj).unwrap();
    std::fs::remove_file(&obj).unwrap();
    std::fs::create_dir(&obj).unwrap();
    std::fs::write(obj.join("inside"), "kept").unwrap();
    let v = bpmcal_within(dir.path(), &["verify"], &[], 60);
    assert_eq!(v.status.code(), Some(1), "verify names it: {}", stdout(&v));
    let o = bpmcal_within(dir.path(), &["run", "p.yaml"], &[], 120);
    assert!(o.status.success(), "run repairs it: {}", stderr(&o));
    assert_eq!(std::fs::read(&obj).unwrap(), bytes, "the same bytes again");
    let kept: Vec<_> = std::fs::read_dir(store.join("quarantine"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().join("inside").exists())
        .collect();
    assert_eq!(kept.len(), 1, "the directory is kept in quarantine/");
    let v = bpmcal_within(dir.path(), &["verify"], &[], 60);
    assert_eq!(v.status.code(), Some(0), "{}", stdout(&v));
}

/// Rewrite `p` with `bytes` (same length) and put its mtime back, as a
/// careful hand edit or `touch -d` would: only ctime and the content move.
fn rewrite_keeping_mtime(p: &Path, bytes: &[u8]) {
    let mtime = std::fs::metadata(p).unwrap().modified().unwrap();
    std::fs::write(p, bytes).unwrap();
    std::fs::File::options()
        .write(true)
        .open(p)
        .unwrap()
        .set_modified(mtime)
        .unwrap();
    assert_eq!(std::fs::metadata(p).unwrap().modified().unwrap(), mtime);
}

/// A rerun trusts an instance whose manifest and objects have the
/// fingerprints its `last/` index recorded, without re-hashing them (text
/// mode does not even read the manifest; `--json` reads it for the summary
/// without checking it again): an object or a manifest rewritten in place
/// with its size and mtime kept must still be caught (ctime moves),
/// recomputed, and never served, in both modes.
#[test]
fn a_file_rewritten_in_place_with_its_mtime_kept_is_not_trusted_by_the_fingerprint_fast_path() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    for json in [false, true] {
        // Fingerprints younger than the racy window are not recorded: age
        // the files, then let a rerun record them.
        std::thread::sleep(Duration::from_millis(2_300));
        let out = bpmcal(dir.path(), &["run", "p.yaml"]);
        assert!(stdout(&out).contains("0 ran, 2 cached"), "{}", stdout(&out));
        let index = std::fs::read_to_string(store.join("last/p/INDEX")).unwrap();
        assert_eq!(
            index.lines().count(),
            3,
            "header and two instances:\n{index}"
        );
        assert!(
            index
                .lines()
                .skip(1)
                .all(|l| !l.split('\t').any(|f| f == "-")),
            "every fingerprint recorded:\n{index}"
        );
        let first = run_json(dir.path(), "p.yaml", &[]);
        assert_eq!(count(&first, "cached"), 2);
        // A flipped byte in hex's particles object.
        let obj = dir.path().join(
            stage(&first, "hex")["outputs"]["particles"]
                .as_str()
                .unwrap(),
        );
        let mut bytes = std::fs::read(&obj).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x20;
        rewrite_keeping_mtime(&obj, &bytes);
        // A changed digit in sq's manifest summary.
        let key = stage(&first, "sq")["key"].as_str().unwrap().to_string();
        let mp = store.join(format!("instances/{key}.json"));
        let text = std::fs::read_to_string(&mp).unwrap();
        let n = stage(&first, "sq")["summary"]["particles"]
            .as_u64()
            .unwrap();
        let edited = text.replacen(
            &format!("\"particles\": {n}"),
            &format!("\"particles\": {}", (n + 1) % 10 + n / 10 * 10),
            1,
        );
        assert_ne!(edited, text);
        assert_eq!(edited.len(), text.len());
        rewrite_keeping_mtime(&mp, edited.as_bytes());
        if json {
            let again = run_json(dir.path(), "p.yaml", &[]);
            assert_eq!(
                stage(&again, "hex")["status"],
                "ran",
                "the rewritten object"
            );
            assert_eq!(
                stage(&again, "sq")["status"],
                "ran",
                "the rewritten manifest"
            );
        } else {
            let out = bpmcal(dir.path(), &["run", "p.yaml"]);
            let s = stdout(&out);
            assert!(out.status.success(), "{s}\n{}", stderr(&out));
            for id in ["hex", "sq"] {
                assert!(
                    s.lines()
                        .any(|l| l.starts_with("ran") && l.split_whitespace().nth(1) == Some(id)),
                    "{id} must be recomputed:\n{s}"
                );
            }
        }
        let again = run_json(dir.path(), "p.yaml", &[]);
        assert_eq!(count(&again, "cached"), 2);
        assert_eq!(
            stage(&again, "sq")["summary"]["particles"].as_u64(),
            Some(n)
        );
        assert!(bpmcal_within(dir.path(), &["verify"], &[], 60)
            .status
            .success());
    }
}

/// An index edited by hand (its checksum no longer holds) or replaced by
/// garbage is ignored and rewritten; every result is then checked in full.
#[test]
fn an_edited_or_garbage_last_index_is_ignored_and_rewritten() {
    let dir = small_store();
    let store = dir.path().join(".bpmcal");
    let idx = store.join("last/p/INDEX");
    for garbage in [
        b"bpmcal-last-index/1 00\nhex\tzz\n".as_slice(),
        &[0xff, 0x00, 0x13],
    ] {
        std::fs::write(&idx, garbage).unwrap();
        let out = bpmcal(dir.path(), &["run", "p.yaml"]);
        assert!(stdout(&out).contains("0 ran, 2 cached"), "{}", stdout(&out));
        let text = std::fs::read_to_string(&idx).unwrap();
        assert!(text.starts_with("bpmcal-last-index/1 "), "{text}");
        assert_eq!(text.lines().count(), 3, "{text}");
    }
}
