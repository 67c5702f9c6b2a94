//! `bpmcal audit`: the provenance statement of a compression series from a
//! small pipeline (a 300-disk packing, a softening compression test: a few
//! seconds), checked against the run's own keys, parameters and the
//! catalogue's stage versions.

mod common;
use common::*;

const PIPELINE: &str = "stages:\n  rpack:\n    uses: packing\n    with: {method: random, count: 300, packing_fraction: 0.95, width: 0.02, height: 0.02, seed: 4242}\n  comp:\n    uses: compression_test\n    inputs: {packing: rpack}\n    with: {E: 30.0e9, nu: 0.22, alpha: 1.2, bond_law: softening, fracture_energy: 5.0}\n";

/// The version `bpmcal stages --json` declares for a stage type.
fn declared_version(dir: &std::path::Path, stage: &str) -> u64 {
    let v: serde_json::Value =
        serde_json::from_str(&ok(&bpmcal(dir, &["stages", "--json"]))).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == stage)
        .and_then(|s| s["version"].as_u64())
        .unwrap_or_else(|| panic!("no version of `{stage}`"))
}

#[test]
fn audit_of_a_compression_series_names_seed_versions_bond_law_and_keys() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "p.yaml", PIPELINE);
    let doc = run_json(d, "p.yaml", &[]);
    let series = stage(&doc, "comp")["outputs"]["series"]
        .as_str()
        .unwrap()
        .to_string();
    let key = |id: &str| stage(&doc, id)["key"].as_str().unwrap().to_string();
    let md = ok(&bpmcal(d, &["audit", &series]));
    println!("{md}");
    assert!(md.starts_with("# Provenance of `"), "{md}");
    assert!(
        md.contains(&format!(
            "produced by instance `comp` of pipeline `p` with key `{}`",
            key("comp")
        )),
        "{md}"
    );
    // The packing: its key prefix, method, seed, count and measured N_c.
    let row = md
        .lines()
        .find(|l| l.starts_with("| `rpack` "))
        .unwrap_or_else(|| panic!("no packing row:\n{md}"));
    assert!(row.contains(&format!("`{}`", &key("rpack")[..12])), "{row}");
    let cells: Vec<&str> = row.split(" | ").map(str::trim).collect();
    assert_eq!(
        &cells[2..6],
        ["random, constant", "rectangle", "4242", "300"],
        "{row}"
    );
    let nc = num(stage(&doc, "rpack"), "coordination_number");
    let shown: f64 = cells[7].parse().unwrap();
    assert!(
        (shown / nc - 1.0).abs() < 1e-4,
        "N_c {shown} vs {nc}: {row}"
    );
    // The bond law and its G_f, and where α came from.
    let row = md
        .lines()
        .find(|l| l.starts_with("| `comp` ") && l.contains("compression_test | softening"))
        .unwrap_or_else(|| panic!("no bond-law row:\n{md}"));
    assert!(row.contains("| softening | 5 |"), "{row}");
    // ks/kn of the bonds: G/E = 1/(2(1 + 0.22)) as the summary reports it.
    let ks_kn = num(stage(&doc, "comp"), "ks_kn");
    assert!((ks_kn - 1.0 / 2.44).abs() < 1e-12, "{ks_kn}");
    assert!(row.contains("| 0.40984 |"), "{row}");
    assert!(
        md.contains(&format!(
            "| `comp` `{}` | compression_test | 1.2 | parameter |",
            &key("comp")[..12]
        )),
        "{md}"
    );
    // Stage versions: recorded, and this bpmcal's, for both stage types.
    for st in ["packing", "compression_test"] {
        let v = declared_version(d, st);
        assert!(
            md.contains(&format!("| `{st}` | {v} | {v} | yes |")),
            "{st} v{v}:\n{md}"
        );
    }
    assert!(
        md.contains(&format!("bpmcal {}", env!("CARGO_PKG_VERSION"))),
        "{md}"
    );
    // Every instance's full key.
    for id in ["rpack", "comp"] {
        assert!(md.contains(&format!("| `{}` |", key(id))), "{id}:\n{md}");
    }
    assert!(
        md.contains("None: this artifact traces back to no lab curve"),
        "{md}"
    );

    // --out writes the same text (temporary file, then rename).
    let o = bpmcal(d, &["audit", &series, "--out", "audit/comp.md"]);
    assert!(ok(&o).is_empty(), "nothing on stdout with --out");
    assert_eq!(
        std::fs::read_to_string(d.join("audit/comp.md")).unwrap(),
        md
    );
    assert!(
        std::fs::read_dir(d.join("audit")).unwrap().count() == 1,
        "no temporary file left beside it"
    );

    // A file without bpmcal provenance: exit 2, named.
    write(d, "plain.txt", "not parquet");
    let o = bpmcal(d, &["audit", "plain.txt"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("plain.txt"), "{}", stderr(&o));
}
