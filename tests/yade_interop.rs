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

#[test]
fn yade_loads_the_exported_packing_and_finds_bpmcals_bonds() {
    let found = std::process::Command::new("yade").arg("--version").output();
    if !found.map(|o| o.status.success()).unwrap_or(false) {
        eprintln!("SKIPPED: yade is not installed (Debian package `yade`); the YADE cross-check did not run");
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
