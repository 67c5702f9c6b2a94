//! Shared-prefix restarts through the real CLI (docs/method.md, section
//! 4.6): a run resumed from another G_f's checkpoint writes the same tables
//! as the uninterrupted run (the same content hashes, so everything
//! downstream keys the same), on a random packing whose checkpoint carries
//! contacts; a G_f calibration gives the same G_f and history with and
//! without restarts, in fewer steps; a checkpoint of weaker bonds serves a
//! run of stronger ones; a checkpoint that does not fit is refused, naming
//! the parameter.

mod common;
use common::*;

use serde_json::Value;
use std::path::Path;

/// A 5 × 5 cm specimen of coarse grains (≈ 950 disks).
fn pack(name: &str, seed: u64) -> String {
    format!("  {name}:\n    uses: packing\n    with: {{method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.05, seed: {seed}}}\n")
}

/// The content hash of each table output of `instance`, from its manifest.
fn contents(store: &Path, doc: &Value, instance: &str) -> Vec<(String, String)> {
    let key = stage(doc, instance)["key"].as_str().unwrap();
    let m: Value = serde_json::from_slice(
        &std::fs::read(store.join("instances").join(format!("{key}.json"))).unwrap(),
    )
    .unwrap();
    m["outputs"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v["content"].as_str().unwrap().to_string()))
        .collect()
}

/// The summary less what depends on the clock or on the restart itself.
fn summary_less_times(doc: &Value, instance: &str) -> Value {
    let mut s = stage(doc, instance)["summary"].clone();
    let m = s.as_object_mut().unwrap();
    for k in ["loop_wall_s", "bond_steps_per_s", "resumed_from_step"] {
        m.remove(k);
    }
    s
}

const TEST: &str = "alpha: 1.6, nu: 0.22, platen_velocity: 0.01";

#[test]
fn a_run_resumed_from_another_gfs_or_weaker_bonds_checkpoint_writes_the_uninterrupted_runs_tables()
{
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = [
        // softening law in tension, the checkpoint at another G_f and an earlier strain limit
        (
            "tension_test",
            "bond_law: softening",
            "fracture_energy: 20.0, stop_drop: 1.0e-6, max_strain: 3.0e-4",
            "fracture_energy: 1.0, max_strain: 2.0e-4",
        ),
        // brittle law with the kinetic correction in compression
        (
            "compression_test",
            "bond_law: brittle",
            "fracture_energy: 5.0",
            "fracture_energy: 0.5, stop_drop: 0.9",
        ),
        // a checkpoint of weaker bonds (lower σ_t and c) serves stronger ones
        (
            "compression_test",
            "bond_law: brittle",
            "tensile_strength: 3.5e6, cohesion: 4.0e6",
            "tensile_strength: 3.0e6, cohesion: 2.5e6",
        ),
    ];
    let mut yaml = String::from("stages:\n") + &pack("pk", 3);
    for (k, (test, law, run, ck)) in cases.iter().enumerate() {
        yaml += &format!(
            "  whole{k}:\n    uses: {test}\n    inputs: {{packing: pk}}\n    with: {{{TEST}, {law}, {run}}}\n  ck{k}:\n    uses: {test}\n    inputs: {{packing: pk}}\n    with: {{{TEST}, {law}, {ck}, checkpoint: true}}\n  resumed{k}:\n    uses: {test}\n    inputs: {{packing: pk, checkpoint: ck{k}}}\n    with: {{{TEST}, {law}, {run}}}\n"
        );
    }
    write(d, "p.yaml", &yaml);
    let store = d.join("S");
    let doc = run_json(d, "p.yaml", &["--store", store.to_str().unwrap()]);
    for (k, (test, ..)) in cases.iter().enumerate() {
        let (whole, ck, resumed) = (format!("whole{k}"), format!("ck{k}"), format!("resumed{k}"));
        let at = num(stage(&doc, &ck), "checkpoint_step");
        let steps = num(stage(&doc, &whole), "steps");
        assert_eq!(stage(&doc, &ck)["summary"]["stop_reason"], "FirstOnset");
        assert_eq!(num(stage(&doc, &resumed), "resumed_from_step"), at);
        // a random packing has unbonded neighbours in contact range: the
        // checkpoint carries contacts, so their springs are restored too
        let contacts = stage(&doc, &ck)["outputs"]["checkpoint_contacts"]
            .as_str()
            .unwrap()
            .to_string();
        let o = bpmcal(d, &["export", &contacts]);
        let rows = stdout(&o).lines().filter(|l| !l.starts_with('#')).count() - 1;
        eprintln!("{test}: checkpoint at step {at} of {steps}, {rows} contacts");
        assert!(rows > 0, "{test}: no contacts in the checkpoint");
        assert!(at > 0.0 && at < steps);
        assert!(num(stage(&doc, &whole), "breaks") > 10.0);
        assert_eq!(
            contents(&store, &doc, &whole),
            contents(&store, &doc, &resumed),
            "{test}: the resumed run's tables differ from the uninterrupted run's"
        );
        assert_eq!(
            summary_less_times(&doc, &whole),
            summary_less_times(&doc, &resumed),
            "{test}"
        );
    }
}

#[test]
fn a_gf_calibration_gives_the_same_gf_and_history_with_and_without_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let law = "bond_law: softening, stop_drop: 1.0e-6";
    // the "experiment": G_f = 20 on another packing than the model's
    let truth = format!(
        "stages:\n{}  truth:\n    uses: tension_test\n    inputs: {{packing: tpack}}\n    with: {{{TEST}, {law}, fracture_energy: 20.0, max_strain: 3.0e-4}}\n",
        pack("tpack", 99)
    );
    write(d, "truth.yaml", &truth);
    let t = run_json(d, "truth.yaml", &[]);
    let series = stage(&t, "truth")["outputs"]["series"]
        .as_str()
        .unwrap()
        .to_string();
    let o = bpmcal(
        d,
        &["export", &series, "--columns", "axial_strain,axial_stress"],
    );
    let csv: String = stdout(&o)
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    write(d, "curve.csv", &csv);
    let gf = |restarts: bool| {
        format!(
            "stages:\n{}  tmpl:\n    uses: tension_test\n    inputs: {{packing: mpack}}\n    with: {{{TEST}, {law}, fracture_energy: 1.0}}\n  gf:\n    uses: gf_calibration\n    inputs: {{template: tmpl}}\n    with: {{curve: curve.csv, x_column: axial_strain, y_column: axial_stress, x_unit: \"1\", y_unit: Pa, final_strain: 2.5e-4, gf_low: 5.0, gf_high: 60.0, samples: 3, packings: 2, gf_tolerance: 0.05, restarts: {restarts}}}\n",
            pack("mpack", 7)
        )
    };
    write(d, "on.yaml", &gf(true));
    write(d, "off.yaml", &gf(false));
    let (on, off) = (run_json(d, "on.yaml", &[]), run_json(d, "off.yaml", &[]));
    // One coarse specimen a side: the G_f found is not the point here
    // (tests/stages_gf.rs judges the calibration), only that restarts
    // leave it, and every A_f behind it, unchanged.
    let (a, b) = (stage(&on, "gf"), stage(&off, "gf"));
    eprintln!(
        "G_f {} with restarts ({} steps, {} saved, {} checkpoints), {} without ({} steps)",
        num(a, "gf"),
        num(a, "dem_steps"),
        num(a, "restart_steps_saved"),
        num(a, "restart_checkpoints"),
        num(b, "gf"),
        num(b, "dem_steps")
    );
    assert_eq!(num(a, "gf").to_bits(), num(b, "gf").to_bits());
    assert_eq!(num(a, "restart_checkpoints"), 2.0);
    assert_eq!(num(b, "restart_checkpoints"), 0.0);
    assert_eq!(num(b, "restart_steps_saved"), 0.0);
    // the steps saved are the ones not run: the totals differ by them
    let saved = num(a, "restart_steps_saved");
    assert!(saved > 0.0);
    assert_eq!(num(b, "dem_steps") - num(a, "dem_steps"), saved);
    let hist = |doc: &Value| {
        let f = stage(doc, "gf")["outputs"]["history"]
            .as_str()
            .unwrap()
            .to_string();
        stdout(&bpmcal(d, &["export", &f]))
            .lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(hist(&on), hist(&off));
}

#[test]
fn a_checkpoint_of_a_stronger_bond_or_another_friction_angle_is_refused_naming_the_parameter() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (change, needles) in [
        (
            "tensile_strength: 2.0e6",
            ["`tensile_strength` = 2e6", "at most its own"],
        ),
        (
            "friction_angle: 35.0",
            ["`friction_angle` = 35", "only fracture_energy"],
        ),
    ] {
        let yaml = format!(
            "stages:\n{}  ck:\n    uses: tension_test\n    inputs: {{packing: pk}}\n    with: {{{TEST}, bond_law: softening, fracture_energy: 1.0, max_strain: 2.0e-4, checkpoint: true}}\n  resumed:\n    uses: tension_test\n    inputs: {{packing: pk, checkpoint: ck}}\n    with: {{{TEST}, bond_law: softening, fracture_energy: 20.0, max_strain: 3.0e-4, {change}}}\n",
            pack("pk", 3)
        );
        write(d, "p.yaml", &yaml);
        let o = bpmcal(d, &["run", "p.yaml"]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{change}");
        assert!(needles.iter().all(|n| e.contains(n)), "{change}: {e}");
    }
}

#[test]
fn a_model_calibration_finds_the_same_material_with_and_without_restarts_in_fewer_steps() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grains = "method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895";
    let cal = |restarts: bool| {
        format!(
            "stages:\n  rect:\n    uses: packing\n    with: {{{grains}, width: 0.015, height: 0.03}}\n    sweep: {{seed: [5001, 5002]}}\n  cal:\n    uses: model_calibration\n    inputs: {{compression: rect}}\n    with: {{target_ucs: 9.0e6, target_tensile_strength: 2.1e6, tensile_test: direct, E: 30.0e9, packings: 2, platen_velocity: 0.01, restarts: {restarts}}}\n"
        )
    };
    write(d, "on.yaml", &cal(true));
    write(d, "off.yaml", &cal(false));
    let (on, off) = (run_json(d, "on.yaml", &[]), run_json(d, "off.yaml", &[]));
    let (a, b) = (stage(&on, "cal"), stage(&off, "cal"));
    eprintln!(
        "model calibration: {} DEM runs, {} steps with restarts ({} saved, {} checkpoints), {} without",
        num(a, "dem_runs"),
        num(a, "dem_steps"),
        num(a, "restart_steps_saved"),
        num(a, "restart_checkpoints"),
        num(b, "dem_steps")
    );
    for k in ["alpha", "nu", "tensile_strength", "cohesion"] {
        assert_eq!(num(a, k).to_bits(), num(b, k).to_bits(), "{k}");
    }
    let saved = num(a, "restart_steps_saved");
    assert!(saved > 0.0);
    assert_eq!(num(b, "dem_steps") - num(a, "dem_steps"), saved);
    assert_eq!(num(b, "restart_steps_saved"), 0.0);
}

#[test]
fn a_brazilian_run_resumed_from_a_weaker_discs_checkpoint_writes_the_uninterrupted_runs_tables() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let disc = "{shape: disc, diameter: 0.02, method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, seed: 4}";
    let yaml = format!(
        "stages:\n  disc:\n    uses: packing\n    with: {disc}\n  whole:\n    uses: brazilian_test\n    inputs: {{packing: disc}}\n    with: {{{TEST}}}\n  ck:\n    uses: brazilian_test\n    inputs: {{packing: disc}}\n    with: {{{TEST}, tensile_strength: 2.0e6, checkpoint: true}}\n  resumed:\n    uses: brazilian_test\n    inputs: {{packing: disc, checkpoint: ck}}\n    with: {{{TEST}}}\n"
    );
    write(d, "p.yaml", &yaml);
    let store = d.join("S");
    let doc = run_json(d, "p.yaml", &["--store", store.to_str().unwrap()]);
    let (at, steps) = (
        num(stage(&doc, "ck"), "checkpoint_step"),
        num(stage(&doc, "whole"), "steps"),
    );
    eprintln!("brazilian_test: checkpoint at step {at} of {steps}");
    assert!(at > 0.0 && at < steps);
    assert_eq!(num(stage(&doc, "resumed"), "resumed_from_step"), at);
    assert_eq!(
        contents(&store, &doc, "whole"),
        contents(&store, &doc, "resumed")
    );
    assert_eq!(
        summary_less_times(&doc, "whole"),
        summary_less_times(&doc, "resumed")
    );
}
