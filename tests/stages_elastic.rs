//! Elastic run and α fit through the real CLI: the hexagonal
//! lattice closed form E* (docs/method.md, section 1), α of a hexagonal lattice against
//! the FEM roller reference, static vs dynamic relaxation, an α fit over
//! random packings checked against its own `packings` table and an
//! independent log-space fit, and bad input → exit 2.

mod common;
use common::*;

use std::path::Path;

const SQRT3: f64 = 1.732_050_807_568_877_2;

/// `bpmcal export` as a header and rows of strings.
fn export(dir: &Path, file: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let o = bpmcal(dir, &["export", file]);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    let text = stdout(&o);
    let mut lines = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty());
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

fn col(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column `{name}` in {h:?}"))
}

/// Infinite hexagonal lattice, per unit thickness t (docs/method.md, section 1).
fn e_star(kn: f64, ks: f64, t: f64) -> f64 {
    2.0 * SQRT3 * kn * (kn + ks) / ((3.0 * kn + ks) * t)
}

fn hex_height(r: f64, ny: usize) -> f64 {
    2.0 * r + (ny as f64 - 1.0) * SQRT3 * r
}

#[test]
fn hex_lattice_modulus_converges_to_the_closed_form() {
    let dir = tempfile::tempdir().unwrap();
    let (r, ny, kn, sigma) = (1.0e-3, 31usize, 1.0e9, 1.0e6);
    let ratios = [0.0, 0.25, 0.384615, 1.0];
    let sizes = [60usize, 120];
    let mut y = String::from("stages:\n");
    for nx in sizes {
        y += &format!("  h{nx}:\n    uses: packing\n    with: {{method: lattice, lattice: hex, nx: {nx}, ny: {ny}, radius: {r:e}, tol: 1.0e-6}}\n");
        for (k, g) in ratios.iter().enumerate() {
            y += &format!(
                "  e{nx}_{k}:\n    uses: elastic_run\n    inputs: {{packing: h{nx}}}\n    with: {{stiffness: explicit, kn: {kn:e}, ks: {:e}, section: slab, bottom: roller, pressure: {sigma:e}}}\n",
                g * kn
            );
        }
    }
    write(dir.path(), "p.yaml", &y);
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let h = hex_height(r, ny);
    for (k, g) in ratios.iter().enumerate() {
        let es = e_star(kn, g * kn, 1.0);
        let mut centre = Vec::new();
        for nx in sizes {
            let s = stage(&doc, &format!("e{nx}_{k}"));
            let w = 2.0 * r * nx as f64;
            let d = num(s, "top_displacement");
            // effective_modulus is σ H / δ_top as declared.
            assert!(rel(num(s, "effective_modulus"), sigma * h / d) < 1e-9);
            // Clapeyron: on a full lattice row the top forces are equal, so
            // L = ½ f·u = ½ σ W δ̄ (per unit thickness, t = 1).
            assert!(
                rel(num(s, "strain_energy"), 0.5 * sigma * w * d) < 1e-9,
                "Clapeyron {} vs {}",
                num(s, "strain_energy"),
                0.5 * sigma * w * d
            );
            // The strain between the bottom and top rows of centres.
            centre.push(sigma * (h - 2.0 * r) / d);
        }
        let (e60, e120) = (centre[0], centre[1]);
        // Finite-width softening ~ 1/nx: halves (roughly) when nx doubles.
        let q = (es - e60) / (es - e120);
        assert!(e60 < e120 && e120 < es, "ks/kn {g}: {e60} {e120} {es}");
        assert!((1.5..3.0).contains(&q), "ks/kn {g}: softening ratio {q}");
        assert!(
            rel(e120, es) < 0.0125,
            "ks/kn {g}: nx 120 {}",
            rel(e120, es)
        );
        // Richardson in 1/nx: within 0.5 % of E*.
        let extrapolated = 2.0 * e120 - e60;
        eprintln!(
            "ks/kn {g}: E* {es:.6e}, nx 60 {:+.3} %, nx 120 {:+.3} %, extrapolated {:+.3} %",
            100.0 * (e60 / es - 1.0),
            100.0 * (e120 / es - 1.0),
            100.0 * (extrapolated / es - 1.0)
        );
        assert!(
            rel(extrapolated, es) < 5e-3,
            "ks/kn {g}: extrapolated {extrapolated} vs E* {es} ({})",
            rel(extrapolated, es)
        );
    }
}

#[test]
fn hex_alpha_against_the_fem_roller_reference() {
    let dir = tempfile::tempdir().unwrap();
    let (r, nx, ny) = (1.0e-3, 50usize, 57usize);
    let (w, h) = (2.0 * r * nx as f64, hex_height(r, ny));
    write(
        dir.path(),
        "p.yaml",
        &format!(
            "stages:\n  hex:\n    uses: packing\n    with: {{method: lattice, lattice: hex, nx: {nx}, ny: {ny}, radius: {r:e}, tol: 1.0e-6}}\n  el:\n    uses: elastic_run\n    inputs: {{packing: hex}}\n    with: {{stiffness: eq6, section: paper, bottom: roller, E: 30.0e9, nu: 0.3}}\n  fem:\n    uses: fem_reference\n    with: {{width: {w:e}, height: {h:e}, bottom: roller, cells: 20, E: 30.0e9, nu: 0.3}}\n  fem01:\n    uses: fem_reference\n    with: {{bottom: roller, cells: 20}}\n"
        ),
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let el = stage(&doc, "el");
    let fem = stage(&doc, "fem");
    let (e, nu) = (30.0e9, 0.3);
    // The FEM roller reference is the uniform solution σ²(1−ν²)A/(2E).
    assert!(
        rel(
            num(fem, "energy_sample"),
            1.0e12 * (1.0 - nu * nu) * w * h / (2.0 * e)
        ) < 1e-9
    );
    assert!(
        rel(
            num(stage(&doc, "fem01"), "energy_sample"),
            0.151_666_666_666_666_7
        ) < 1e-9
    );
    // Infinite-lattice α: eq 1 stiffness, paper section (t = 2r):
    // E*/E = √3 π/2 (1 + g)/(3 + g), g = G/E; α = E / (E* (1 − ν²)).
    let g = 1.0 / (2.0 * (1.0 + nu));
    let e_ratio = SQRT3 * std::f64::consts::PI / 2.0 * (1.0 + g) / (3.0 + g);
    let alpha_inf = 1.0 / (e_ratio * (1.0 - nu * nu));
    assert!((alpha_inf - 0.987).abs() < 5e-4, "{alpha_inf}");
    let alpha = num(el, "strain_energy") / num(fem, "energy_sample");
    eprintln!(
        "hex α {alpha} (infinite lattice {alpha_inf}); L_p / 0.151667 = {}",
        num(el, "strain_energy") / 0.151_666_666_666_666_7
    );
    assert!(
        (alpha - alpha_inf).abs() < 5e-3,
        "α = {alpha} vs the infinite lattice {alpha_inf}"
    );
    // Against the 10 × 10 cm value 0.151667 directly the ratio is lower by H/0.1.
    let raw = num(el, "strain_energy") / 0.151_666_666_666_666_7;
    assert!(rel(raw, alpha * h / 0.1) < 1e-9);
    assert!(rel(num(el, "effective_modulus"), e_ratio * e) < 0.01);
    assert!(num(el, "coordination_number") > 5.8 && num(el, "coordination_number") < 6.0);
}

#[test]
fn relaxation_agrees_with_static() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  hex:\n    uses: packing\n    with: {method: lattice, lattice: hex, nx: 20, ny: 23, radius: 1.0e-3, tol: 1.0e-6}\n  rnd:\n    uses: packing\n    with: {method: random, count: 600, packing_fraction: 1.0, width: 0.05, height: 0.05, seed: 5}\n  hs:\n    uses: elastic_run\n    inputs: {packing: hex}\n    with: {solver: static}\n  hr:\n    uses: elastic_run\n    inputs: {packing: hex}\n    with: {solver: relaxation}\n  rs:\n    uses: elastic_run\n    inputs: {packing: rnd}\n    with: {solver: static}\n  rr:\n    uses: elastic_run\n    inputs: {packing: rnd}\n    with: {solver: relaxation}\n",
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    for (s, r) in [("hs", "hr"), ("rs", "rr")] {
        let (a, b) = (stage(&doc, s), stage(&doc, r));
        let (ea, eb) = (num(a, "strain_energy"), num(b, "strain_energy"));
        eprintln!("{s} {ea} vs {r} {eb}: {:.2e}", rel(eb, ea));
        assert!(rel(eb, ea) < 1e-4, "{s} {ea} vs {r} {eb}: {}", rel(eb, ea));
        assert!(rel(num(b, "effective_modulus"), num(a, "effective_modulus")) < 1e-4);
        for key in ["strain_energy", "coordination_number", "effective_modulus"] {
            assert!(a["summary"][key].is_number(), "`{key}` missing");
        }
    }
}

#[test]
fn alpha_fit_summary_is_consistent_with_its_packings_table() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "p.yaml",
        "stages:\n  pack:\n    uses: packing\n    with: {method: random, distribution: constant, count: 2000, width: 0.1, height: 0.1}\n    sweep: {packing_fraction: [0.92, 1.0, 1.08, 1.16]}\n  fem:\n    uses: fem_reference\n    with: {bottom: roller, cells: 10}\n  el:\n    uses: elastic_run\n    inputs: {packing: pack}\n    with: {bottom: roller}\n  fit:\n    uses: alpha_fit\n    inputs: {elastic: el, fem: fem}\n",
    );
    let doc = run_json(dir.path(), "p.yaml", &[]);
    let fit = stage(&doc, "fit");
    for key in [
        "a",
        "b",
        "r",
        "nc_at_alpha_1",
        "worst_calibrated_deviation",
        "worst_calibrated_deviation_subset",
        "worst_deviation_best",
    ] {
        assert!(
            fit["summary"][key].is_number(),
            "`{key}` missing: {}",
            fit["summary"]
        );
    }
    let best = fit["summary"]["best_predictor"]
        .as_str()
        .expect("best_predictor is a name");
    let le = num(stage(&doc, "fem"), "energy_sample");
    let (h, rows) = export(dir.path(), fit["outputs"]["packings"].as_str().unwrap());
    assert_eq!(rows.len(), 4);
    let f = |row: &Vec<String>, c: &str| row[col(&h, c)].parse::<f64>().unwrap();
    // The table agrees with the elastic runs it came from.
    let mut from_runs: Vec<f64> = (0..4)
        .map(|k| num(stage(&doc, &format!("el[{k}]")), "strain_energy"))
        .collect();
    let mut from_table: Vec<f64> = rows.iter().map(|r| f(r, "strain_energy")).collect();
    from_runs.sort_by(f64::total_cmp);
    from_table.sort_by(f64::total_cmp);
    assert_eq!(from_runs, from_table);
    // α_i = L_p / L_e.
    for r in &rows {
        assert!(rel(f(r, "alpha_exact"), f(r, "strain_energy") / le) < 1e-9);
    }
    // Worst deviations are the maxima of the table's columns.
    let worst = rows
        .iter()
        .map(|r| (f(r, "calibrated_ratio_paper") - 1.0).abs())
        .fold(0.0, f64::max);
    assert!((num(fit, "worst_calibrated_deviation") - worst).abs() < 1e-12);
    let subset = rows
        .iter()
        .filter(|r| r[col(&h, "in_subset")] == "true")
        .map(|r| (f(r, "calibrated_ratio_paper") - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(rows.iter().any(|r| r[col(&h, "in_subset")] == "true"));
    assert!((num(fit, "worst_calibrated_deviation_subset") - subset).abs() < 1e-12);
    let loo = rows
        .iter()
        .map(|r| f(r, "loo_deviation_best").abs())
        .fold(0.0, f64::max);
    assert!((num(fit, "worst_deviation_best") - loo).abs() < 1e-12);
    // The best predictor is the candidate with the smallest worst deviation.
    let (ch, crow) = export(dir.path(), fit["outputs"]["candidates"].as_str().unwrap());
    let cw = |r: &Vec<String>| r[col(&ch, "worst")].parse::<f64>().unwrap();
    let min = crow.iter().min_by(|a, b| cw(a).total_cmp(&cw(b))).unwrap();
    assert_eq!(min[col(&ch, "law")], best);
    assert!((cw(min) - num(fit, "worst_deviation_best")).abs() < 1e-12);
    // An independent log-space least-squares fit L_p = a N_c^-b.
    let x: Vec<f64> = rows
        .iter()
        .map(|r| f(r, "coordination_number").ln())
        .collect();
    let y: Vec<f64> = rows.iter().map(|r| f(r, "strain_energy").ln()).collect();
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    let b = -sxy / sxx;
    let a = (my + b * mx).exp();
    let r = (sxy / (sxx * syy).sqrt()).abs();
    assert!(rel(num(fit, "b"), b) < 1e-6, "b {} vs {b}", num(fit, "b"));
    assert!(rel(num(fit, "a"), a) < 1e-6, "a {} vs {a}", num(fit, "a"));
    assert!(
        (num(fit, "r") - r).abs() < 1e-6,
        "r {} vs {r}",
        num(fit, "r")
    );
    let nc1 = (a / le).powf(1.0 / b);
    assert!(rel(num(fit, "nc_at_alpha_1"), nc1) < 1e-6);
    eprintln!(
        "alpha_fit a {a} b {b} r {r} nc_at_alpha_1 {nc1}, worst {} subset {} best {best} {}",
        num(fit, "worst_calibrated_deviation"),
        num(fit, "worst_calibrated_deviation_subset"),
        num(fit, "worst_deviation_best")
    );
    // A φ sweep spans N_c widely enough for a clear power law.
    assert!(r > 0.9, "R = {r}");
}

fn bad(pre: &str, with: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "low.csv", &{
        // Three hexagonal rows of 1 mm disks at the bottom of a 2 cm tall box.
        let r = 1.0e-3;
        let mut s = String::from("x,y,r\n");
        for j in 0..3 {
            let (n, x0) = if j % 2 == 0 { (5, r) } else { (4, 2.0 * r) };
            for i in 0..n {
                s += &format!(
                    "{},{},{}\n",
                    x0 + 2.0 * r * i as f64,
                    r + j as f64 * SQRT3 * r,
                    r
                );
            }
        }
        s
    });
    write(
        dir.path(),
        "p.yaml",
        &format!("stages:\n{pre}  a:\n    uses: elastic_run\n    inputs: {{packing: p}}\n    with: {with}\n"),
    );
    expect_exit_2(dir.path(), with, needles);
}

#[test]
fn bad_inputs_exit_2_naming_the_parameter() {
    let lat = "  p:\n    uses: packing\n    with: {method: lattice, nx: 5, ny: 5, radius: 1.0e-3, tol: 1.0e-6}\n";
    bad(lat, "{E: 0.0}", &["`E`"]);
    bad(lat, "{E: -3.0e9}", &["`E`"]);
    bad(lat, "{nu: 0.6}", &["`nu`"]);
    bad(lat, "{alpha: 0.0}", &["`alpha`"]);
    bad(lat, "{E: .nan}", &["`E`", "NaN"]);
    bad(lat, "{alpha: .nan}", &["`alpha`", "NaN"]);
    // No particle within reach of the top edge of a 2 cm tall specimen.
    let low = "  p:\n    uses: packing\n    with: {method: file, file: low.csv, width: 0.01, height: 0.02, tol: 1.0e-6}\n";
    bad(low, "{}", &["top edge"]);
}
