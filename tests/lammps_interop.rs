//! The bench's LAMMPS peer runs bpmcal's model, not another one: LAMMPS BPM
//! (`bond_style bpm/rotational`) given the files `bench::lammps_peer` writes
//! for a small bonded specimen reaches the same platen stress as bpmcal
//! after the same steps. Without LAMMPS (scripts/install-lammps.sh, which
//! scripts/test.sh runs) the test says why it did not run.

use bpmcal::bench::compression::{params, specimen};
use bpmcal::bench::lammps_peer::{find_lmp, lammps_model, run_lammps};
use bpmcal::dem::{run_compression, Engine};

#[test]
fn lammps_bpm_reaches_bpmcals_platen_stress_on_the_exported_model() {
    let Some(lmp) = find_lmp() else {
        eprintln!("lammps_interop: LAMMPS with BPM not found; not run (scripts/install-lammps.sh)");
        return;
    };
    // about 500 disks of the paper's compression distribution
    let s = specimen(0.01, 0.02).unwrap();
    let mut p = params(0.5, 1.0);
    p.engine.material.tensile_strength = f64::INFINITY;
    p.engine.material.cohesion = f64::INFINITY;
    p.ramp_time = Some(0.0);
    p.output_interval = 100;
    let dir = tempfile::tempdir().unwrap();
    for steps in [600u64, 1500] {
        // bpmcal's row `step` k holds the forces of k steps done (row 0:
        // the unloaded state), LAMMPS's `run k` the forces after k steps
        p.max_steps = steps + 1;
        let r = run_compression(&s, &p, &mut |_| {}).unwrap();
        let last = r.series.iter().find(|row| row.step == steps).unwrap();
        let dt = Engine::new(&s, &p.engine).unwrap().dt;
        let model = lammps_model(&s, &p, dt, steps);
        model.write(dir.path()).unwrap();
        let (_, sig) = run_lammps(&lmp, dir.path(), 1, &model.vars).unwrap();
        let rel = sig / last.axial_stress - 1.0;
        eprintln!(
            "{} disks, {} bonds, {steps} steps: σ_top LAMMPS {:.4} MPa, bpmcal {:.4} MPa ({rel:+.2e})",
            s.len(),
            s.bonds.len(),
            sig / 1e6,
            last.axial_stress / 1e6
        );
        assert!(
            last.axial_stress > 1e5,
            "the platen has loaded the specimen"
        );
        assert!(
            rel.abs() < 0.03,
            "LAMMPS {sig} Pa against bpmcal {} Pa",
            last.axial_stress
        );
    }
}
