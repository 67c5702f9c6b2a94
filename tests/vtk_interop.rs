//! Every VTK snapshot of a compression test opens in meshio, an independent
//! VTK reader, with the counts and fields the Parquet artifacts give: one
//! vertex per particle at the snapshot's positions, one line per bond, the
//! radii, the displacements, and a broken flag on exactly the bonds the
//! `breaks` artifact lists up to the snapshot's strain.

mod common;
use common::*;

const PIPELINE: &str = "stages:\n  p:\n    uses: packing\n    with: {method: random, count: 300, packing_fraction: 0.95, width: 0.02, height: 0.04, seed: 5}\n  c:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, platen_velocity: 0.05, ramp_time: 0.0, snapshot_strains: [1.0e-4, 6.0e-4]}\n";

/// Reads each VTK file with meshio and prints one JSON line per file.
const READER: &str = r#"
import sys, json, meshio
for path in sys.argv[1:]:
    m = meshio.read(path, file_format="vtk")
    blocks = {b.type: b.data.tolist() for b in m.cells}
    flags = m.cell_data["vertex_or_broken_bond"]
    kinds = [b.type for b in m.cells]
    print(json.dumps({
        "points": m.points.tolist(),
        "vertex": blocks.get("vertex", []),
        "line": blocks.get("line", []),
        "radius": m.point_data["radius"].ravel().tolist(),
        "displacement": m.point_data["displacement"].tolist(),
        "line_flags": flags[kinds.index("line")].ravel().tolist(),
        "vertex_flags": flags[kinds.index("vertex")].ravel().tolist(),
    }))
"#;

/// `bpmcal export` of a Parquet artifact as rows of numbers.
fn export(dir: &std::path::Path, file: &str, cols: &str) -> Vec<Vec<f64>> {
    let o = bpmcal(dir, &["export", file, "--columns", cols]);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    stdout(&o)
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect()
}

#[test]
fn meshio_reads_every_vtk_snapshot_with_the_parquet_counts_and_fields() {
    require_python_module("meshio");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "p.yaml", PIPELINE);
    let doc = run_json(d, "p.yaml", &[]);
    let c = stage(&doc, "c");
    let out = |k: &str| c["outputs"][k].as_str().map(str::to_string);
    let vtk: Vec<String> = (0..4)
        .filter_map(|k| out(&format!("snapshot_{k}")))
        .collect();
    assert_eq!(
        vtk.len(),
        2,
        "two snapshot strains, two VTK files: {}",
        c["outputs"]
    );
    let radii: Vec<f64> = export(
        d,
        stage(&doc, "p")["outputs"]["particles"].as_str().unwrap(),
        "r",
    )
    .into_iter()
    .map(|r| r[0])
    .collect();
    let bonds = export(
        d,
        stage(&doc, "p")["outputs"]["bonds"].as_str().unwrap(),
        "i,j",
    );
    let snaps = export(
        d,
        &out("snapshots").unwrap(),
        "snapshot,axial_strain,id,x,y,ux,uy",
    );
    let breaks = export(d, &out("breaks").unwrap(), "bond,axial_strain");
    let n = radii.len();
    assert_eq!(n, 300);

    let o = std::process::Command::new("python3")
        .args(["-c", READER])
        .args(vtk.iter().map(|f| d.join(f)))
        .output()
        .unwrap();
    assert!(o.status.success(), "meshio failed: {}", stderr(&o));
    let files: Vec<serde_json::Value> = stdout(&o)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(files.len(), 2);
    let mut broken_counts = Vec::new();
    for (k, f) in files.iter().enumerate() {
        let rows: Vec<&Vec<f64>> = snaps.iter().filter(|r| r[0] == k as f64).collect();
        assert_eq!(rows.len(), n, "snapshot {k}: one Parquet row per particle");
        let pts = f["points"].as_array().unwrap();
        assert_eq!(pts.len(), n, "snapshot {k}: points");
        assert_eq!(
            f["vertex"].as_array().unwrap().len(),
            n,
            "snapshot {k}: vertices"
        );
        let lines = f["line"].as_array().unwrap();
        assert_eq!(lines.len(), bonds.len(), "snapshot {k}: one line per bond");
        for (l, b) in lines.iter().zip(&bonds) {
            assert_eq!(l[0].as_f64().unwrap(), b[0]);
            assert_eq!(l[1].as_f64().unwrap(), b[1]);
        }
        // VTK's 9-digit ASCII against the Parquet f64: 1e-9 relative.
        let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-9 * scale;
        let rmax = radii.iter().cloned().fold(0.0, f64::max);
        for (p, r) in pts.iter().zip(&rows) {
            let id = r[2] as usize;
            assert!(close(pts[id][0].as_f64().unwrap(), r[3], 0.04), "x of {id}");
            assert!(close(pts[id][1].as_f64().unwrap(), r[4], 0.04), "y of {id}");
            assert_eq!(p[2].as_f64().unwrap(), 0.0);
            let u = &f["displacement"][id];
            assert!(close(u[0].as_f64().unwrap(), r[5], rmax), "ux of {id}");
            assert!(close(u[1].as_f64().unwrap(), r[6], rmax), "uy of {id}");
        }
        for (a, b) in f["radius"].as_array().unwrap().iter().zip(&radii) {
            assert!(close(a.as_f64().unwrap(), *b, *b));
        }
        assert!(f["vertex_flags"].as_array().unwrap().iter().all(|v| v == 0));
        // Broken flags: exactly the bonds broken up to the snapshot's strain.
        let strain = rows[0][1];
        let mut flagged: Vec<usize> = f["line_flags"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
            .filter(|(_, v)| v.as_i64() == Some(1))
            .map(|(b, _)| b)
            .collect();
        let mut listed: Vec<usize> = breaks
            .iter()
            .filter(|b| b[1] <= strain)
            .map(|b| b[0] as usize)
            .collect();
        flagged.sort_unstable();
        listed.sort_unstable();
        assert_eq!(
            flagged, listed,
            "snapshot {k} at strain {strain}: broken bonds"
        );
        broken_counts.push(flagged.len());
    }
    eprintln!(
        "broken bonds per snapshot: {broken_counts:?} of {} ({} breaks in all)",
        bonds.len(),
        breaks.len()
    );
    // The first snapshot is before the peak (no breaks yet is allowed), the
    // second past it: the flag must carry information.
    assert!(
        broken_counts[1] > broken_counts[0] && broken_counts[1] > 0,
        "broken bonds per snapshot {broken_counts:?}"
    );
}
