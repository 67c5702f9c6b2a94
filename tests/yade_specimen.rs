//! YADE's own 13 097-disk compression packing (`data/yade-pack2d-13097.spheres`,
//! the sphere file YADE 2023.02a wrote: `x y z r clumpId` to 6 significant
//! digits, no header, min(x − r) = −3.46e-7 m and min(y − r) = −1.12e-7 m) imported as a YADE user would, then
//! compressed with the parameters of the side-by-side run against YADE and
//! LAMMPS. References: both YADE (interactionDetectionFactor 1.02) and
//! bpmcal at `tol: 0.02` found 27 637 bonds; LAMMPS BPM on the same bonds,
//! kn, ks, masses and dt measured the top-platen stress 0.418 MPa at step
//! 1 000 and 0.415 MPa at step 1 800 (0.05 m/s from step 0).

mod common;
use common::*;

#[test]
fn yade_sphere_file_of_the_paper_specimen_imports_and_compresses_like_lammps() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/yade-pack2d-13097.spheres");
    write(
        d,
        "p.yaml",
        &format!(
            "stages:
  pack:
    uses: packing
    with: {{method: file, file: {}, box: bounds, tol: 0.02}}
  compression:
    uses: compression_test
    inputs: {{packing: pack}}
    with: {{E: 30.0e9, nu: 0.4999, stiffness: eq1, alpha: 0.626813, section: paper, density: 1762.77,
           tensile_strength: 3.0e6, cohesion: 3.0e6, friction_angle: 30.0, local_damping: 0.7,
           viscous_damping: 0.0, dt: 3.2816878e-8, platen_velocity: 0.05, ramp_time: 0.0,
           max_steps: 1801, output_interval: 200}}
",
            file.display()
        ),
    );
    let doc = run_json(d, "p.yaml", &[]);
    let pack = stage(&doc, "pack");
    assert_eq!(num(pack, "particles"), 13_097.0);
    assert_eq!(num(pack, "bonds"), 27_637.0, "YADE's bond count");
    // YADE's box: the disks' extent (W0 × H0 of the YADE run)
    assert!(
        rel(num(pack, "width"), 0.051611528) < 1e-9,
        "{}",
        pack["summary"]
    );
    assert!(
        rel(num(pack, "height"), 0.103222868) < 1e-9,
        "{}",
        pack["summary"]
    );
    // the platen disks of the YADE run: within 1e-9 H + 0.02 r of an edge
    assert_eq!(num(pack, "bottom_particles"), 67.0);
    assert_eq!(num(pack, "top_particles"), 64.0);
    let c = stage(&doc, "compression");
    assert_eq!(num(c, "breaks"), 0.0, "no bond breaks in 1 800 steps");
    let series = c["outputs"]["series"].as_str().unwrap();
    let o = bpmcal(d, &["export", series, "--columns", "step,axial_stress"]);
    let text = ok(&o);
    let at = |step: f64| -> f64 {
        text.lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .map(|v| v.parse::<f64>().unwrap())
                    .collect::<Vec<_>>()
            })
            .find(|v| v[0] == step)
            .unwrap_or_else(|| panic!("no row at step {step}: {text}"))[1]
    };
    for (step, lammps) in [(1000.0, 0.418e6), (1800.0, 0.415e6)] {
        let s = at(step);
        eprintln!(
            "step {step}: bpmcal {:.4} MPa, LAMMPS {:.3} MPa",
            s / 1e6,
            lammps / 1e6
        );
        assert!(
            rel(s, lammps) < 0.015,
            "step {step}: {s} Pa against LAMMPS {lammps} Pa"
        );
    }
}
