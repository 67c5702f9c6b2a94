//! Every Parquet artifact of the default pipeline opens in pyarrow, an
//! independent reader, with its provenance metadata intact.

mod common;
use common::*;

#[test]
fn pyarrow_reads_every_artifact_and_its_provenance() {
    require_python_module("pyarrow");
    let dir = tempfile::tempdir().unwrap();
    let o = bpmcal(dir.path(), &["run", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mut files = Vec::new();
    for s in doc["stages"].as_array().unwrap() {
        for (_, p) in s["outputs"].as_object().unwrap() {
            let p = p.as_str().unwrap();
            if p.ends_with(".parquet") {
                files.push((dir.path().join(p), s["uses"].as_str().unwrap().to_string()));
            }
        }
    }
    assert!(files.len() >= 2);
    let script = r#"
import sys, pyarrow.parquet as pq
for path, stage in zip(sys.argv[1::2], sys.argv[2::2]):
    t = pq.read_table(path)
    md = t.schema.metadata
    assert md[b"bpmcal.stage"].decode() == stage, (path, md)
    assert len(md[b"bpmcal.key"]) == 64
    print(t.num_rows)
"#;
    let mut cmd = std::process::Command::new("python3");
    cmd.args(["-c", script]);
    for (p, s) in &files {
        cmd.arg(p).arg(s);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "pyarrow failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<usize> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    assert_eq!(rows.len(), files.len());
    assert!(rows.iter().all(|&r| r > 0));
}
