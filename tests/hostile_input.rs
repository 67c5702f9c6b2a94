//! Hostile input: sizes that would not fit in memory, geometry outside the
//! floating-point range, devices as input files, and file contents in
//! error messages — all exit 2 before anything is allocated or run.

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// `bpmcal run p.yaml` with a deadline and extra environment.
fn run_within(dir: &Path, env: &[(&str, &str)], secs: u64) -> Output {
    let mut c = Command::new(bin());
    c.args(["run", "p.yaml", "--dry-run"])
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .env_remove("BPMCAL_MEMORY_LIMIT")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    let mut child = c.spawn().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("bpmcal still running after {secs} s (hang)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn one_stage(uses: &str, with: &str) -> String {
    format!("stages:\n  s:\n    uses: {uses}\n    with: {with}\n")
}

fn refused(yaml: &str, env: &[(&str, &str)], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.yaml", yaml);
    let o = run_within(dir.path(), env, 30);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{yaml}: {e}");
    for n in needles {
        assert!(e.contains(n), "{yaml}: stderr does not name {n}: {e}");
    }
}

#[test]
fn sizes_beyond_memory_are_exit_2_with_the_estimate_and_the_limit() {
    let cases = [
        (
            "packing",
            "{method: random, count: 1.0e9, packing_fraction: 1.0}",
            "`count` = 1000000000 disks",
        ),
        (
            "packing",
            "{method: lattice, nx: 20000, ny: 20000, radius: 1.0e-3}",
            "`nx` × `ny`",
        ),
        ("fem_reference", "{triangles: 50000000000}", "`triangles`"),
        ("fem_reference", "{cells: 10000000}", "`cells`"),
    ];
    for (uses, with, what) in cases {
        refused(
            &one_stage(uses, with),
            &[],
            &[
                what,
                "needs about",
                "more than the memory limit",
                "BPMCAL_MEMORY_LIMIT",
            ],
        );
    }
    // A small explicit limit refuses what the machine could hold.
    refused(
        &one_stage(
            "packing",
            "{method: random, count: 20000, packing_fraction: 1.0}",
        ),
        &[("BPMCAL_MEMORY_LIMIT", "1M")],
        &["BPMCAL_MEMORY_LIMIT=1M"],
    );
    refused(
        &one_stage(
            "packing",
            "{method: random, count: 20000, packing_fraction: 1.0}",
        ),
        &[("BPMCAL_MEMORY_LIMIT", "lots")],
        &["BPMCAL_MEMORY_LIMIT", "expected a byte count"],
    );
}

#[test]
fn the_memory_limit_can_be_raised_for_big_machines() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &one_stage(
            "packing",
            "{method: random, count: 1.0e9, packing_fraction: 1.0}",
        ),
    );
    let o = run_within(dir.path(), &[("BPMCAL_MEMORY_LIMIT", "4T")], 30);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("would run"), "{}", stdout(&o));
}

#[test]
fn a_box_that_derives_more_disks_than_ids_is_refused() {
    refused(
        &one_stage(
            "packing",
            "{method: random, radius: 1.0e-9, packing_fraction: 1.0, width: 1.0, height: 1.0}",
        ),
        &[],
        &["derives", "particle ids"],
    );
}

#[test]
fn fracture_grid_and_series_sizes_are_bounded() {
    let pre = "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}\n  c:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, max_strain: 1.0e-5}\n  f:\n    uses: fracture_statistics\n    inputs: {compression: c}\n";
    refused(
        &format!("{pre}    with: {{grid_nx: 1000000000, grid_ny: 1000000000}}\n"),
        &[],
        &["`grid_nx` × `grid_ny`", "needs about"],
    );
    refused(
        &format!("{pre}    with: {{series_points: 100000000000000}}\n"),
        &[],
        &["`series_points`", "needs about"],
    );
}

#[test]
fn gf_sample_ensemble_and_evaluation_counts_are_bounded() {
    let pre = "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}\n  t:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, max_strain: 1.0e-5}\n  g:\n    uses: gf_calibration\n    inputs: {template: t}\n";
    let base = "curve: c.csv, x_unit: \"1\", y_unit: Pa, final_strain: 1.0e-4";
    refused(
        &format!("{pre}    with: {{{base}, samples: 1000000000}}\n"),
        &[],
        &["`samples`"],
    );
    refused(
        &format!("{pre}    with: {{{base}, packings: 1000000000}}\n"),
        &[],
        &["`packings`"],
    );
    refused(
        &format!("{pre}    with: {{{base}, samples: 40, max_evaluations: 20}}\n"),
        &[],
        &["`samples` = 40", "`max_evaluations` = 20"],
    );
    refused(
        &format!("{pre}    with: {{{base}, max_evaluations: 1000000000}}\n"),
        &[],
        &["`max_evaluations`"],
    );
}

#[test]
fn geometry_outside_the_float_range_is_exit_2() {
    for (with, needle) in [
        (
            "{method: random, radius: 1.0e308, packing_fraction: 1.0}",
            "`radius` = 1e308",
        ),
        (
            "{method: random, radius: 5.0e-324, packing_fraction: 1.0}",
            "`radius` = 5e-324",
        ),
        (
            "{method: random, count: 100, width: 1.0e300, height: 0.1}",
            "`width`",
        ),
        (
            "{method: lattice, nx: 4, ny: 4, radius: 1.0e-320}",
            "`radius`",
        ),
    ] {
        refused(
            &one_stage("packing", with),
            &[],
            &[needle, "expected a length"],
        );
    }
    let lat = "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 4, ny: 4, radius: 1.0e-3}\n  e:\n    uses: elastic_run\n    inputs: {packing: p}\n";
    refused(
        &format!("{lat}    with: {{stiffness: explicit, kn: 1.0e308, ks: 1.0}}\n"),
        &[],
        &["`kn`"],
    );
}

/// Run (not a dry run) a packing of an imported file.
fn import(csv: &str) -> Output {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "d.csv", csv);
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: file, file: d.csv, width: 0.01, height: 0.01, tol: 1.0e-6}\n",
    );
    bpmcal(dir.path(), &["run", "p.yaml"])
}

#[test]
fn an_imported_packing_with_impossible_geometry_is_exit_2() {
    // φ ≈ 20: radii in the wrong units.
    let mut csv = String::from("x,y,r\n");
    for k in 0..25 {
        csv += &format!(
            "{},{},0.005\n",
            0.001 + 0.002 * (k % 5) as f64,
            0.001 + 0.002 * (k / 5) as f64
        );
    }
    let o = import(&csv);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("φ = Σπr²/(W·H) = 19.6350"),
        "{}",
        stderr(&o)
    );
    // A subnormal radius.
    let o = import("x,y,r\n0.005,0.005,1e-310\n0.002,0.002,0.001\n");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("particle 0: r = 1e-310"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_device_as_a_packing_file_is_exit_2_not_a_hang() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: file, file: /dev/zero, width: 0.01, height: 0.01}\n",
    );
    let mut c = Command::new(bin());
    c.args(["run", "p.yaml"])
        .current_dir(dir.path())
        .env_remove("BPMCAL_STORE");
    let mut child = c
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("reading /dev/zero hangs");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("/dev/zero") && stderr(&o).contains("not a regular file"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn csv_errors_never_quote_file_contents() {
    let secret = "root:$6$hunter2$abcdefghijklmnop:19000:0:99999:7:::";
    // As a field.
    let o = import(&format!("x,y,r\n0.005,0.005,0.001\n0.002,{secret},0.001\n"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("hunter2"), "{}", stderr(&o));
    assert!(stderr(&o).contains("row 3"), "{}", stderr(&o));
    // As the header (a file that is not a packing at all).
    let o = import(&format!("{secret}\n1\n"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("hunter2"), "{}", stderr(&o));
}

#[test]
fn touching_lattice_disks_bond_at_tol_0_whatever_the_rounding() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  h:\n    uses: packing\n    with: {method: lattice, lattice: hex, nx: 10, ny: 11, radius: 1.0e-3}\n  big:\n    uses: packing\n    with: {method: lattice, lattice: hex, nx: 50, ny: 57, radius: 1.0e-3}\n  odd:\n    uses: packing\n    with: {method: lattice, lattice: hex, nx: 13, ny: 17, radius: 0.37e-3}\n  sq:\n    uses: packing\n    with: {method: lattice, lattice: square, nx: 10, ny: 11, radius: 0.7e-3}\n",
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    // Hexagonal: rows of nx and nx − 1 disks; each row has its in-row pairs
    // and 2(nx − 1) pairs with the row above.
    let hex_bonds = |nx: u64, ny: u64| {
        let (even, odd) = (ny.div_ceil(2), ny / 2);
        even * (nx - 1) + odd * (nx - 2) + (ny - 1) * 2 * (nx - 1)
    };
    assert_eq!(hex_bonds(10, 11), 274);
    for (id, nx, ny) in [("h", 10, 11), ("big", 50, 57), ("odd", 13, 17)] {
        let s = stage(&doc, id);
        assert_eq!(
            s["summary"]["bonds"].as_u64(),
            Some(hex_bonds(nx, ny)),
            "{id}: {}",
            s["summary"]
        );
    }
    assert_eq!(
        stage(&doc, "sq")["summary"]["bonds"].as_u64(),
        Some(10 * 10 + 11 * 9)
    );
    // The lattice loads: its top row is the top edge.
    write(
        dir.path(),
        "e.yaml",
        "stages:\n  big:\n    uses: packing\n    with: {method: lattice, lattice: hex, nx: 50, ny: 57, radius: 1.0e-3}\n  e:\n    uses: elastic_run\n    inputs: {packing: big}\n",
    );
    run_json(dir.path(), "e.yaml", &[]);
}

#[test]
fn fem_reference_zero_pressure_and_sub_nanometre_or_huge_sizes_are_exit_2() {
    for (with, needle) in [
        // L_e = 0 would make α = L_p/L_e infinite downstream.
        ("{pressure: 0, triangles: 200}", "`pressure` = 0"),
        // Used to end in exit 1 "stiffness matrix is singular".
        ("{width: 1.0e-300, triangles: 200}", "`width` = 1e-300"),
        ("{height: 1.0e300, triangles: 200}", "`height`"),
        // Used to blame `triangles`.
        (
            "{plate_thickness: 1.0e308, triangles: 200}",
            "`plate_thickness`",
        ),
    ] {
        refused(&one_stage("fem_reference", with), &[], &[needle]);
    }
    refused(
        &one_stage("fem_reference", "{width: 1.0e-300, triangles: 200}"),
        &[],
        &["a length between 1e-9 m and 1e3 m"],
    );
}

#[test]
fn a_mass_scaling_that_underflows_the_time_step_is_refused_naming_it() {
    // Used to fail at run time with "no bonds: the critical time step is
    // undefined" on a packing that has bonds.
    let pre = "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}\n";
    for uses in ["compression_test", "tension_test"] {
        refused(
            &format!("{pre}  c:\n    uses: {uses}\n    inputs: {{packing: p}}\n    with: {{alpha: 1.0, max_steps: 1000, mass_scaling: 1.0e308}}\n"),
            &[],
            &["`mass_scaling`"],
        );
    }
}

#[test]
fn notches_that_meet_in_the_middle_are_exit_2_naming_notch_depth() {
    // Two notches of 1.2 cm on a 2 cm wide lattice cut it in two; this used
    // to run to exit 0 on two loose halves.
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}\n  c:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, max_steps: 1000, notch_depth: 0.012}\n",
    );
    let o = bpmcal(dir.path(), &["run", "p.yaml"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`notch_depth`"), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("half the specimen's width"),
        "{}",
        stderr(&o)
    );
    // A notch of a quarter of the width still runs.
    write(
        dir.path(),
        "q.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}\n  c:\n    uses: compression_test\n    inputs: {packing: p}\n    with: {alpha: 1.0, max_steps: 1000, notch_depth: 0.005}\n",
    );
    let o = bpmcal(dir.path(), &["run", "q.yaml"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// `bpmcal ARGS` in `dir` with a deadline.
fn cli_within(dir: &Path, args: &[&str], secs: u64) -> Output {
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env_remove("BPMCAL_STORE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("bpmcal {args:?} still running after {secs} s (hang)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn a_fifo_or_a_device_as_the_pipeline_file_is_exit_2_not_a_hang_or_4_gb_read() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("p.yaml");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo(3) on a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    for file in [fifo.to_str().unwrap(), "/dev/zero", "/dev/urandom"] {
        let o = cli_within(dir.path(), &["run", file, "--dry-run"], 10);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{file}: {e}");
        assert!(e.contains("not a regular file"), "{file}: {e}");
    }
}

#[test]
fn empty_or_ill_formed_stage_and_shared_parameter_names_are_exit_2() {
    let good = "method: lattice, nx: 5, ny: 5, radius: 1.0e-3";
    for (yaml, needle) in [
        (
            format!("stages:\n  \"\":\n    uses: packing\n    with: {{{good}}}\n"),
            "empty stage name",
        ),
        (
            format!("stages:\n  \"a.b\":\n    uses: packing\n    with: {{{good}}}\n"),
            "is not allowed in a name",
        ),
        (
            format!("stages:\n  \"p[0]\":\n    uses: packing\n    with: {{{good}}}\n"),
            "is not allowed in a name",
        ),
        (
            format!("params:\n  \"\": 1\nstages:\n  p:\n    uses: packing\n    with: {{{good}}}\n"),
            "empty shared parameter name",
        ),
        (
            format!(
                "params:\n  \"a.b\": 1\nstages:\n  p:\n    uses: packing\n    with: {{{good}}}\n"
            ),
            "is not allowed in a name",
        ),
    ] {
        refused(&yaml, &[], &[needle]);
    }
}

#[test]
fn an_unknown_bench_group_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let o = cli_within(
        dir.path(),
        &["bench", "--only", "nosuch", "--out", "b/R.md"],
        10,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("unknown bench group"));
    assert!(!dir.path().join("b").exists(), "nothing written");
}

#[test]
fn jobs_outside_1_to_4096_is_exit_2_and_4096_jobs_on_one_instance_start_one_worker() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &one_stage("packing", "{method: lattice, nx: 5, ny: 5, radius: 1.0e-3}"),
    );
    for j in ["0", "1000000", "4097"] {
        let o = cli_within(dir.path(), &["run", "p.yaml", "--jobs", j], 10);
        assert_eq!(o.status.code(), Some(2), "--jobs {j}: {}", stderr(&o));
        assert!(stderr(&o).contains("--jobs"), "--jobs {j}: {}", stderr(&o));
    }
    let t = Instant::now();
    let o = cli_within(dir.path(), &["run", "p.yaml", "--jobs", "4096"], 30);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
}

#[test]
fn a_sweep_of_a_billion_instances_is_exit_2_before_it_is_expanded() {
    let list = |n: usize| {
        let v: Vec<String> = (1..=n).map(|k| k.to_string()).collect();
        format!("[{}]", v.join(", "))
    };
    let yaml = format!(
        "stages:\n  p:\n    uses: packing\n    with: {{method: lattice, radius: 1.0e-3}}\n    sweep: {{nx: {}, ny: {}, seed: {}}}\n",
        list(1000),
        list(1000),
        list(1000)
    );
    refused(&yaml, &[], &["a plan of 1000000000 instances", "`p`"]);
}
