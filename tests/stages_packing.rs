//! Packing stage through the real CLI: exact lattice counts, the
//! summary keys external scripts rely on, φ / homogeneity / isotropy of a
//! random packing checked against numbers recomputed from the exported
//! artifacts, the `file` method round trip, and bad input → exit 2.

mod common;
use common::*;

use serde_json::Value;
use std::path::Path;

/// `bpmcal export FILE --columns COLS` parsed into rows of numbers.
fn export(dir: &Path, file: &str, cols: &str) -> Vec<Vec<f64>> {
    let o = bpmcal(dir, &["export", file, "--columns", cols]);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    let text = stdout(&o);
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header = lines.next().expect("a header row");
    assert_eq!(header, cols, "export header");
    lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect()
}

fn output(s: &Value, name: &str) -> String {
    s["outputs"][name].as_str().unwrap().to_string()
}

/// Brute-force O(N²) bond count: d ≤ (r_i + r_j)(1 + tol).
fn brute_force_bonds(p: &[Vec<f64>], tol: f64) -> usize {
    let mut n = 0;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = ((p[i][0] - p[j][0]).powi(2) + (p[i][1] - p[j][1]).powi(2)).sqrt();
            if d <= (p[i][2] + p[j][2]) * (1.0 + tol) {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn hexagonal_lattice_counts_are_exact() {
    let dir = tempfile::tempdir().unwrap();
    let r = 1.0e-3;
    let cases = [(3, 3, 8, 13), (4, 5, 18, 37), (10, 11, 105, 274)];
    let mut yaml = String::from("stages:\n");
    for (k, (nx, ny, _, _)) in cases.iter().enumerate() {
        yaml += &format!(
            "  h{k}:\n    uses: packing\n    with: {{method: lattice, lattice: hex, nx: {nx}, ny: {ny}, radius: {r:e}, tol: 1.0e-6}}\n"
        );
    }
    write(dir.path(), "p.yaml", &yaml);
    let doc = run_json(dir.path(), "p.yaml", &[]);
    for (k, (nx, ny, np, nb)) in cases.iter().enumerate() {
        let s = stage(&doc, &format!("h{k}"));
        for key in [
            "particles",
            "bonds",
            "coordination_number",
            "packing_fraction",
            "rattlers",
        ] {
            assert!(
                s["summary"][key].is_number(),
                "h{k}: summary key `{key}` missing"
            );
        }
        assert_eq!(num(s, "particles") as usize, *np, "{nx}×{ny} particles");
        assert_eq!(num(s, "bonds") as usize, *nb, "{nx}×{ny} bonds");
        let nc = 2.0 * *nb as f64 / *np as f64;
        assert!((num(s, "coordination_number") - nc).abs() < 1e-12);
        // φ = N π r² / (W H), W = 2 r nx, H = 2r + (ny − 1)√3 r.
        let w = 2.0 * r * *nx as f64;
        let h = 2.0 * r + (*ny as f64 - 1.0) * 3f64.sqrt() * r;
        let phi = *np as f64 * std::f64::consts::PI * r * r / (w * h);
        assert!(
            (num(s, "packing_fraction") / phi - 1.0).abs() < 1e-9,
            "φ {} vs {phi}",
            num(s, "packing_fraction")
        );
        // The geometry of docs/method.md, section 1, row by row, and a brute-force bond count.
        let p = export(dir.path(), &output(s, "particles"), "x,y,r");
        assert_eq!(p.len(), *np);
        for q in &p {
            let j = ((q[1] - r) / (3f64.sqrt() * r)).round();
            assert!(
                (q[1] - (r + j * 3f64.sqrt() * r)).abs() < 1e-12,
                "row y {}",
                q[1]
            );
            let x0 = if j as i64 % 2 == 0 { r } else { 2.0 * r };
            let i = ((q[0] - x0) / (2.0 * r)).round();
            assert!((q[0] - (x0 + 2.0 * r * i)).abs() < 1e-12, "x {}", q[0]);
            assert_eq!(q[2], r);
        }
        assert_eq!(brute_force_bonds(&p, 1.0e-6), *nb);
    }
}

#[test]
fn random_packing_hits_phi_and_is_homogeneous_and_isotropic() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  r:\n    uses: packing\n    with: {method: random, distribution: constant, count: 6000, packing_fraction: 1.0, width: 0.1, height: 0.1, seed: 7}\n",
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let s = stage(&doc, "r");
    let (w, h) = (0.1, 0.1);
    let p = export(dir.path(), &output(s, "particles"), "x,y,r");
    assert_eq!(p.len(), 6000);
    assert_eq!(num(s, "particles"), 6000.0);
    // φ from the exported radii.
    let area: f64 = p.iter().map(|q| std::f64::consts::PI * q[2] * q[2]).sum();
    let phi = area / (w * h);
    assert!((phi - 1.0).abs() < 1e-3, "φ = {phi}");
    assert!((num(s, "packing_fraction") - phi).abs() < 1e-9);
    // Quarters: disks assigned by centre.
    let mut q = [0.0f64; 4];
    for d in &p {
        let k = (d[0] >= w / 2.0) as usize + 2 * (d[1] >= h / 2.0) as usize;
        q[k] += std::f64::consts::PI * d[2] * d[2];
    }
    let worst = q
        .iter()
        .map(|a| (a / (w * h / 4.0) / phi - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.02, "quarter deviation by centre {worst}");
    assert!(num(s, "quarter_deviation") < 0.02);
    // Fabric: 2(λ1 − λ2)/(λ1 + λ2) of ⟨n⊗n⟩ from the exported bond normals.
    let b = export(dir.path(), &output(s, "bonds"), "nx,ny");
    assert_eq!(b.len() as f64, num(s, "bonds"));
    let n = b.len() as f64;
    let (mut axx, mut ayy, mut axy) = (0.0, 0.0, 0.0);
    for v in &b {
        axx += v[0] * v[0] / n;
        ayy += v[1] * v[1] / n;
        axy += v[0] * v[1] / n;
    }
    let tr = axx + ayy;
    let dev = ((axx - ayy).powi(2) + 4.0 * axy * axy).sqrt();
    let aniso = 2.0 * dev / tr;
    eprintln!(
        "φ {phi}, quarter deviation {worst} (summary {}), fabric anisotropy {aniso}",
        num(s, "quarter_deviation")
    );
    assert!(aniso < 0.05, "fabric anisotropy {aniso}");
    assert!(
        (num(s, "fabric_anisotropy") - aniso).abs() < 1e-9,
        "summary {} vs recomputed {aniso}",
        num(s, "fabric_anisotropy")
    );
    // N_c = 2 bonds / N, and a plausible φ = 1 value (docs/method.md: 5.1 … 5.9).
    let nc = num(s, "coordination_number");
    assert!((nc - 2.0 * n / 6000.0).abs() < 1e-12);
    assert!((5.0..6.0).contains(&nc), "N_c {nc}");
    assert!(num(s, "rattlers") >= 0.0);
}

#[test]
fn file_method_round_trips_a_csv_and_names_a_missing_column() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  r:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}\n",
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let s = stage(&doc, "r");
    let p = export(dir.path(), &output(s, "particles"), "x,y,r");
    let csv: String = std::iter::once("x,y,r\n".to_string())
        .chain(p.iter().map(|q| format!("{},{},{}\n", q[0], q[1], q[2])))
        .collect();
    write(dir.path(), "pk.csv", &csv);
    write(
        dir.path(),
        "f.yaml",
        "stages:\n  f:\n    uses: packing\n    with: {method: file, file: pk.csv, width: 0.05, height: 0.1}\n",
    );
    let doc2 = run_json(dir.path(), "f.yaml", &[]);
    let f = stage(&doc2, "f");
    for key in [
        "particles",
        "bonds",
        "coordination_number",
        "packing_fraction",
        "rattlers",
    ] {
        assert_eq!(
            s["summary"][key], f["summary"][key],
            "`{key}` differs after the CSV round trip"
        );
    }
    assert_eq!(export(dir.path(), &output(f, "particles"), "x,y,r"), p);
    let bonds = |st: &Value| export(dir.path(), &output(st, "bonds"), "i,j,d");
    assert_eq!(bonds(s), bonds(f));
    assert_eq!(brute_force_bonds(&p, 0.0) as f64, num(f, "bonds"));

    // A CSV without `r`: exit 2 naming the column.
    let xy: String = std::iter::once("x,y\n".to_string())
        .chain(p.iter().map(|q| format!("{},{}\n", q[0], q[1])))
        .collect();
    write(dir.path(), "xy.csv", &xy);
    write(
        dir.path(),
        "g.yaml",
        "stages:\n  g:\n    uses: packing\n    with: {method: file, file: xy.csv, width: 0.05, height: 0.1}\n",
    );
    let o = bpmcal(dir.path(), &["run", "g.yaml"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("column `r`"), "{}", stderr(&o));
}

/// A YADE sphere file (`export.textClumps`: `#format x_y_z_r_clumpId`, one
/// plane z, the packing anywhere in space) imports with `box: bounds` to
/// the same disks and bonds as the packing it was written from; with the
/// box given, the disks lie outside it and the error says what to give.
#[test]
fn yade_sphere_file_with_box_bounds_imports_the_packing_it_came_from() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  r:\n    uses: packing\n    with: {method: random, count: 400, packing_fraction: 0.9, width: 0.02, height: 0.03, seed: 11}\n",
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let s = stage(&doc, "r");
    let p = export(dir.path(), &output(s, "particles"), "x,y,r");
    // The box the disks span (min(x − r) may be above 0 after relaxation).
    let lo = |k: usize| p.iter().map(|q| q[k] - q[2]).fold(f64::INFINITY, f64::min);
    let hi = |k: usize| {
        p.iter()
            .map(|q| q[k] + q[2])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    // YADE's coordinates: shifted, in the plane z = 0.25 m.
    let (sx, sy) = (-0.5, 1.25);
    let text: String = std::iter::once("#format x_y_z_r_clumpId\n".to_string())
        .chain(
            p.iter()
                .map(|q| format!("{:e} {:e} 0.25 {:e} -1\n", q[0] + sx, q[1] + sy, q[2])),
        )
        .collect();
    write(dir.path(), "pack.spheres", &text);
    write(
        dir.path(),
        "y.yaml",
        "stages:\n  y:\n    uses: packing\n    with: {method: file, file: pack.spheres, box: bounds}\n",
    );
    let y = run_json(dir.path(), "y.yaml", &[]);
    let y = stage(&y, "y");
    assert_eq!(num(y, "particles"), p.len() as f64);
    assert_eq!(num(y, "bonds"), num(s, "bonds"), "{}", y["summary"]);
    assert!(
        rel(num(y, "width"), hi(0) - lo(0)) < 1e-9,
        "{}",
        y["summary"]
    );
    assert!(
        rel(num(y, "height"), hi(1) - lo(1)) < 1e-9,
        "{}",
        y["summary"]
    );
    let q = export(dir.path(), &output(y, "particles"), "x,y,r");
    for (a, b) in p.iter().zip(&q) {
        assert!((b[0] - (a[0] - lo(0))).abs() < 1e-12, "{a:?} → {b:?}");
        assert!((b[1] - (a[1] - lo(1))).abs() < 1e-12, "{a:?} → {b:?}");
        assert_eq!(a[2], b[2]);
    }
    assert_eq!(num(y, "coordination_number"), num(s, "coordination_number"));
    // `export --format yade` of the imported packing reads back to the same
    // disks, bit for bit, and the same bonds.
    let o = bpmcal(
        dir.path(),
        &["export", &output(y, "particles"), "--format", "yade"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.starts_with("#format x_y_z_r\n"), "{text}");
    write(dir.path(), "back.txt", &text);
    write(
        dir.path(),
        "b.yaml",
        "stages:\n  b:\n    uses: packing\n    with: {method: file, file: back.txt, box: bounds}\n",
    );
    let b = run_json(dir.path(), "b.yaml", &[]);
    let b = stage(&b, "b");
    // The second `box: bounds` shift is min(x − r) of the first, which is
    // 0 only to rounding: equal to 1e-15 m.
    let back = export(dir.path(), &output(b, "particles"), "x,y,r");
    assert_eq!(back.len(), q.len());
    for (a, b) in q.iter().zip(&back) {
        assert!(
            a.iter().zip(b).all(|(u, v)| (u - v).abs() < 1e-15),
            "{a:?} → {b:?}"
        );
    }
    assert_eq!(num(b, "bonds"), num(y, "bonds"));
    // The same file in the box given by width and height: refused, with
    // the hint.
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  a:\n    uses: packing\n    with: {method: file, file: pack.spheres, width: 0.02, height: 0.03}\n",
    );
    expect_exit_2(dir.path(), "box given", &["pack.spheres", "box: bounds"]);
}

/// Run one packing stage with `with`, expect exit 2 and every needle in stderr.
fn bad(with: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        &format!("stages:\n  a:\n    uses: packing\n    with: {with}\n"),
    );
    expect_exit_2(dir.path(), with, needles);
}

#[test]
fn bad_inputs_exit_2_naming_the_parameter() {
    bad(
        "{method: lattice, nx: 3, ny: 3, radius: 0.0}",
        &["`radius`"],
    );
    bad(
        "{method: random, count: 100, radius: -1.0e-3}",
        &["`radius`"],
    );
    bad(
        "{method: random, distribution: uniform, r_min: 2.0e-3, r_max: 1.0e-3, count: 100}",
        &["r_min", "r_max"],
    );
    bad(
        "{method: random, count: 100, packing_fraction: 1.5}",
        &["`packing_fraction`"],
    );
    bad(
        "{method: random, radius: 0.2, width: 0.1, height: 0.1, count: 1}",
        &["too small", "width", "height"],
    );
    bad(
        "{method: random, count: 100, packing_fraction: .nan}",
        &["`packing_fraction`", "NaN"],
    );
    bad(
        "{method: random, count: 100, width: .nan}",
        &["`width`", "NaN"],
    );
}

#[test]
fn negative_radius_from_r_std_names_r_std() {
    // √3·std ≥ mean makes the smallest radii ≤ 0.
    bad(
        "{method: random, distribution: uniform_mean_std, r_mean: 1.0e-3, r_std: 0.7e-3, count: 100}",
        &["r_std"],
    );
}
