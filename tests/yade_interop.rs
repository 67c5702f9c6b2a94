//! YADE, an independent DEM code, loads a packing `bpmcal export --format
//! yade` wrote, and finds the same contacts: its sphere–sphere interactions
//! at interactionDetectionFactor f are bpmcal's bonds at `tol: f − 1`,
//! pair for pair. Needs `yade` on the PATH (Debian package `yade`;
//! scripts/test.sh installs it when it can); without it the test prints why
//! it did not run and passes.

mod common;
use common::*;

/// Loads the sphere file with ymport.text, runs one step with the detection
/// factor F on both the bounding boxes and the geometry functor (the law
/// never erases, so a pair with a gap stays), prints the bodies and every
/// real interaction.
const SCRIPT: &str = r#"
import os
from yade import ymport
f = float(os.environ["F"])
O.bodies.append(ymport.text(os.environ["SPHERES"]))
O.engines = [ForceResetter(),
             InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=f)]),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=f)],
                             [Ip2_FrictMat_FrictMat_FrictPhys()],
                             [Law2_ScGeom_FrictPhys_CundallStrack(neverErase=True)]),
             NewtonIntegrator(damping=0.0)]
O.dt = 1e-12
O.step()
print("BODIES", len(O.bodies), repr(sum(b.shape.radius for b in O.bodies)))
for i in O.interactions:
    if i.isReal:
        print("PAIR", min(i.id1, i.id2), max(i.id1, i.id2))
"#;

/// Whether `yade` runs here; if not, says which check did not run.
fn yade_installed(check: &str) -> bool {
    let found = std::process::Command::new("yade").arg("--version").output();
    let ok = found.map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        eprintln!(
            "SKIPPED: yade is not installed (Debian package `yade`); the YADE {check} did not run"
        );
    }
    ok
}

#[test]
fn yade_loads_the_exported_packing_and_finds_bpmcals_bonds() {
    if !yade_installed("cross-check") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.4e-3, r_max: 0.7e-3, count: 500, packing_fraction: 0.9, width: 0.03, height: 0.03, seed: 21}\n",
    );
    let doc = run_json(d, "p.yaml", &[]);
    let particles = stage(&doc, "p")["outputs"]["particles"]
        .as_str()
        .unwrap()
        .to_string();
    let o = bpmcal(d, &["export", &particles, "--format", "yade"]);
    assert!(o.status.success(), "{}", stderr(&o));
    write(d, "pack.spheres", &stdout(&o));
    let mut checked = Vec::new();
    for tol in [0.0, 0.1] {
        write(
            d,
            "q.yaml",
            &format!("stages:\n  q:\n    uses: packing\n    with: {{method: file, file: pack.spheres, box: bounds, tol: {tol}}}\n"),
        );
        let q = run_json(d, "q.yaml", &[]);
        let q = stage(&q, "q");
        let o = bpmcal(
            d,
            &[
                "export",
                q["outputs"]["bonds"].as_str().unwrap(),
                "--columns",
                "i,j",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let mut ours: Vec<(u64, u64)> = stdout(&o)
            .lines()
            .skip(1)
            .filter(|l| !l.is_empty())
            .map(|l| {
                let (i, j) = l.split_once(',').unwrap();
                let (i, j): (u64, u64) = (i.parse().unwrap(), j.parse().unwrap());
                (i.min(j), i.max(j))
            })
            .collect();
        ours.sort_unstable();
        write(d, "load.py", SCRIPT);
        let y = std::process::Command::new("yade")
            .args(["-n", "-x", "load.py"])
            .current_dir(d)
            .env("F", format!("{}", 1.0 + tol))
            .env("SPHERES", "pack.spheres")
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&y.stdout).into_owned();
        assert!(y.status.success(), "yade failed: {}\n{out}", stderr(&y));
        let bodies: Vec<&str> = out
            .lines()
            .find_map(|l| l.strip_prefix("BODIES "))
            .unwrap_or_else(|| panic!("no BODIES line: {out}"))
            .split(' ')
            .collect();
        assert_eq!(bodies[0].parse::<f64>().unwrap(), num(q, "particles"));
        let mut theirs: Vec<(u64, u64)> = out
            .lines()
            .filter_map(|l| l.strip_prefix("PAIR "))
            .map(|l| {
                let (i, j) = l.split_once(' ').unwrap();
                (i.parse().unwrap(), j.parse().unwrap())
            })
            .collect();
        theirs.sort_unstable();
        assert_eq!(ours.len() as f64, num(q, "bonds"));
        assert_eq!(
            theirs, ours,
            "tol {tol}: YADE's interactions against bpmcal's bonds"
        );
        checked.push(ours.len());
    }
    eprintln!("YADE's interactions = bpmcal's bonds at tol 0 / 0.1: {checked:?}");
    assert!(
        checked[1] > checked[0],
        "the tolerance must add pairs: {checked:?}"
    );
}

/// Appended to the exported script: a homogeneous strain ε_xx = ε,
/// ε_yy = −ε/2 and a rotation θ = ε x / (1 mm) of every disk, applied in one
/// step through the velocities (YADE adds that step's shear increment), the velocities then set to
/// zero and one more step that computes the normal forces at the strained
/// positions; prints each bond's normal and shear force.
const STRAIN_PROBE: &str = r#"
import os
eps = float(os.environ["EPS"])
O.engines = [e for e in O.engines if not isinstance(e, GlobalStiffnessTimeStepper)]
for e in O.engines:
    if isinstance(e, NewtonIntegrator):
        e.damping = 0.0
O.dt = 1e-11
O.step()  # the bonds' reference state (no force yet)
for b in O.bodies:
    p = b.state.pos
    b.state.vel = Vector3(eps * p[0], -0.5 * eps * p[1], 0.0) / O.dt
    b.state.angVel = Vector3(0, 0, eps * p[0] / 1e-3) / O.dt
O.step()  # moves every disk by the strain's displacement: the shear increment
for b in O.bodies:
    b.state.vel = Vector3(0, 0, 0)
    b.state.angVel = Vector3(0, 0, 0)
O.step()  # the normal forces of the strained bonds
for i in O.interactions:
    if i.isReal and not i.phys.cohesionBroken:
        print("BOND", i.id1, i.id2, repr(i.phys.normalForce.norm()), repr(i.phys.shearForce.norm()))
"#;

#[test]
fn yade_runs_the_exported_script_with_bpmcals_bond_stiffnesses() {
    if !yade_installed("script check") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        "stages:\n  p:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.4e-3, r_max: 0.7e-3, count: 300, packing_fraction: 0.9, width: 0.025, height: 0.025, seed: 4, tol: 0.05}\n  el:\n    uses: elastic_run\n    inputs: {packing: p}\n    with: {stiffness: eq6, E: 30.0e9, nu: 0.25}\n",
    );
    let doc = run_json(d, "p.yaml", &[]);
    let particles = stage(&doc, "p")["outputs"]["particles"]
        .as_str()
        .unwrap()
        .to_string();
    let bond_forces = stage(&doc, "el")["outputs"]["bond_forces"]
        .as_str()
        .unwrap()
        .to_string();
    let script = ok(&bpmcal(
        d,
        &[
            "export",
            &particles,
            "--format",
            "yade-script",
            "--stiffness",
            &bond_forces,
        ],
    ));
    let key = stage(&doc, "p")["key"].as_str().unwrap().to_string();
    assert!(
        script.contains(&format!("# packing: bpmcal.key = {key}")),
        "{}",
        &script[..600]
    );
    // bpmcal's view: positions and each bond's kn, ks
    let table = |file: &str, cols: &str| -> Vec<Vec<f64>> {
        ok(&bpmcal(d, &["export", file, "--columns", cols]))
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let xyr = table(&particles, "x,y,r");
    let bonds = table(&bond_forces, "i,j,kn,ks");
    let eps = 1e-7;
    write(d, "model.py", &(script + STRAIN_PROBE));
    let y = std::process::Command::new("yade")
        .args(["-n", "-x", "model.py"])
        .current_dir(d)
        .env("EPS", format!("{eps:e}"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&y.stdout).into_owned();
    assert!(y.status.success(), "yade failed: {}\n{out}", stderr(&y));
    let mut theirs = std::collections::BTreeMap::new();
    for l in out.lines().filter_map(|l| l.strip_prefix("BOND ")) {
        let v: Vec<f64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
        let (i, j) = (v[0].min(v[1]) as usize, v[0].max(v[1]) as usize);
        theirs.insert((i, j), (v[2], v[3]));
    }
    assert_eq!(theirs.len(), bonds.len(), "YADE's bonds against bpmcal's");
    // the bond strains of docs/method.md, section 1.1: un = n·Δu,
    // us = t·Δu − ℓ_i θ_i − ℓ_j θ_j with ℓ_i = d r_i/(r_i + r_j)
    let (mut worst_n, mut worst_s) = (0.0f64, 0.0f64);
    for b in &bonds {
        let (i, j) = (b[0] as usize, b[1] as usize);
        let (dx, dy) = (xyr[j][0] - xyr[i][0], xyr[j][1] - xyr[i][1]);
        let l = dx.hypot(dy);
        let (nx, ny) = (dx / l, dy / l);
        let (dux, duy) = (eps * dx, -0.5 * eps * dy);
        let theta = |p: usize| eps * xyr[p][0] / 1e-3;
        let (ri, rj) = (xyr[i][2], xyr[j][2]);
        let (li, lj) = (l * ri / (ri + rj), l * rj / (ri + rj));
        let un = nx * dux + ny * duy;
        let us = -ny * dux + nx * duy - li * theta(i) - lj * theta(j);
        let (fn_y, fs_y) = theirs[&(i.min(j), i.max(j))];
        let (fn_b, fs_b) = (b[2] * un.abs(), b[3] * us.abs());
        let scale = b[2] * eps * l;
        worst_n = worst_n.max((fn_y - fn_b).abs() / scale);
        worst_s = worst_s.max((fs_y - fs_b).abs() / scale);
    }
    eprintln!(
        "{} bonds: YADE's |F_n|, |F_s| against kn·|u_n|, ks·|u_s| under ε = {eps:e}: worst {worst_n:.2e}, {worst_s:.2e} of kn·ε·d",
        bonds.len()
    );
    // the normal force is second order in the strain off (the geometry's
    // own nonlinearity); the shear force is exact to round-off
    assert!(worst_n < 1e-6 && worst_s < 1e-9, "{worst_n:e} {worst_s:e}");
}
