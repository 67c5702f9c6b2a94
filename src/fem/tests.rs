use super::table::{error_table, REF_FIXED, REF_PLATES_SAMPLE, REF_PLATES_TOTAL};
use super::*;

const KINDS: [ElementKind; 2] = [ElementKind::Linear, ElementKind::Quadratic];
const PATTERNS: [Pattern; 3] = [Pattern::Uniform, Pattern::Alternating, Pattern::CrissCross];

fn paper(cells: usize, kind: ElementKind) -> FemParams {
    FemParams {
        mesh: MeshSize::Cells(cells),
        elements: kind,
        ..FemParams::default()
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Uniform compression, roller bottom, free sides: linear exact solution,
/// L_e = σ²(1−ν²)A/(2E) (strain) or σ²A/(2E) (stress), on any mesh.
#[test]
fn patch_test_uniform_compression() {
    for (plane, exact) in [
        (Plane::Strain, 0.91e12 * 0.01 / 6e10),
        (Plane::Stress, 1e12 * 0.01 / 6e10),
    ] {
        for kind in KINDS {
            for pattern in PATTERNS {
                for grading in [1.0, 2.0] {
                    let p = FemParams {
                        plane,
                        bottom: Bottom::Roller,
                        pattern,
                        grading,
                        ..paper(9, kind)
                    };
                    let r = run(&p).unwrap();
                    assert!(
                        rel(r.energy_total, exact) < 1e-9,
                        "{p:?}: {}",
                        r.energy_total
                    );
                    assert!(
                        rel(r.energy_sample, exact) < 1e-9,
                        "{p:?}: {}",
                        r.energy_sample
                    );
                    assert!(r.residual < 1e-12, "{}", r.residual);
                    for (&syy, &sxx) in r.elements.syy.iter().zip(&r.elements.sxx) {
                        assert!(rel(syy, -1e6) < 1e-9 && sxx.abs() < 1e-3, "{syy} {sxx}");
                    }
                }
            }
        }
    }
    // the values quoted in docs/method.md
    assert!((0.91e12 * 0.01 / 6e10 - 0.151667_f64).abs() < 5e-7);
    assert!((1e12 * 0.01 / 6e10 - 0.166667_f64).abs() < 5e-7);
}

/// A non-square specimen and a thickness t ≠ 1 scale as expected.
#[test]
fn patch_test_rectangle_and_thickness() {
    let p = FemParams {
        width: 0.05,
        height: 0.1,
        thickness: 0.02,
        bottom: Bottom::Roller,
        ..paper(10, ElementKind::Quadratic)
    };
    let r = run(&p).unwrap();
    let exact = 0.91e12 * 0.005 / 6e10 * 0.02;
    assert!(rel(r.energy_total, exact) < 1e-9, "{}", r.energy_total);
    assert_eq!(r.triangles, 2 * 5 * 10);
}

/// the independent FEM reference table (docs/method.md, section 1.5) (fixed bottom, plane strain) on n × n squares cut
/// into 2 triangles with alternating (checkerboard) diagonals.
#[test]
fn notes_reference_table_alternating_pattern() {
    for (n, tris, reference) in [
        (25, 1250, 0.1478491),
        (100, 20_000, 0.1480025),
        (214, 91_592, 0.1480164),
    ] {
        let r = run(&paper(n, ElementKind::Linear)).unwrap();
        assert_eq!(r.triangles, tris);
        assert!(
            rel(r.energy_total, reference) < 1e-6,
            "{n}: {}",
            r.energy_total
        );
        assert!(rel(r.energy_sample, r.energy_total) < 1e-9);
        assert!(r.residual < 1e-10);
    }
    // the same diagonal everywhere does not reproduce it
    let p = FemParams {
        pattern: Pattern::Uniform,
        ..paper(25, ElementKind::Linear)
    };
    let r = run(&p).unwrap();
    assert!(rel(r.energy_total, 0.1478491) > 1e-4, "{}", r.energy_total);
}

/// A triangle target selects the closest structured mesh.
#[test]
fn triangle_target_selects_cells() {
    let p = FemParams {
        mesh: MeshSize::Triangles(91_612),
        ..FemParams::default()
    };
    let g = mesh::grid(&p).unwrap();
    assert_eq!(g.cells, 214);
    let p = FemParams {
        mesh: MeshSize::Triangles(1250),
        pattern: Pattern::CrissCross,
        ..FemParams::default()
    };
    assert_eq!(mesh::grid(&p).unwrap().cells, 18); // 4 · 18² = 1296
}

/// Linear elements converge from below; quadratic elements have a far
/// smaller error at the same triangle count, and grading (β = 2.5) removes
/// most of the corner-singularity error.
#[test]
fn quadratic_converges_faster() {
    let cells = [10, 20, 40];
    let lin = error_table(&paper(0, ElementKind::Linear), &cells, REF_FIXED).unwrap();
    let quad = error_table(&paper(0, ElementKind::Quadratic), &cells, REF_FIXED).unwrap();
    let graded = FemParams {
        grading: 2.5,
        ..paper(0, ElementKind::Quadratic)
    };
    let grad = error_table(&graded, &cells, REF_FIXED).unwrap();
    for ((l, q), g) in lin.iter().zip(&quad).zip(&grad) {
        println!(
            "tri {:6}  linear {:.2e}  quadratic {:.2e}  quadratic graded {:.2e}",
            l.triangles, l.rel_error, q.rel_error, g.rel_error
        );
        assert_eq!(l.triangles, q.triangles);
        assert!(l.energy_sample < REF_FIXED && q.energy_sample < REF_FIXED);
        assert!(q.rel_error < l.rel_error / 5.0);
        assert!(g.rel_error < q.rel_error / 5.0);
    }
    for t in [&lin, &quad, &grad] {
        assert!(t.windows(2).all(|w| w[1].rel_error < w[0].rel_error / 2.0));
    }
    // issue target: quadratic 1e-5 relative error, measured 1.5e-6 at 32 cells
    assert!(error_table(&graded, &[32], REF_FIXED).unwrap()[0].rel_error < 1e-5);
}

/// With 1 cm steel plates the energies approach the independent FEM extrapolations (docs/method.md, section 1.5)
/// 0.14577 (sample) and 0.15133 (sample + plates).
#[test]
fn plates_converge_to_notes_values() {
    let mut last = (0.0, 0.0);
    for n in [20, 40, 80] {
        let p = FemParams {
            plate_thickness: 0.01,
            ..paper(n, ElementKind::Linear)
        };
        let r = run(&p).unwrap();
        assert!(r.energy_sample > last.0 && r.energy_total > last.1);
        assert!(r.energy_sample < REF_PLATES_SAMPLE && r.energy_total < REF_PLATES_TOTAL);
        last = (r.energy_sample, r.energy_total);
    }
    // linear T3 at 80 cells: 3.3e-4 (sample) and 2.4e-4 (total) below
    assert!(rel(last.0, REF_PLATES_SAMPLE) < 4e-4 && rel(last.1, REF_PLATES_TOTAL) < 3e-4);
    let p = FemParams {
        plate_thickness: 0.01,
        grading: 2.5,
        ..paper(48, ElementKind::Quadratic)
    };
    let r = run(&p).unwrap();
    println!(
        "plates, graded T6, 48 cells: {:.9} {:.9}",
        r.energy_sample, r.energy_total
    );
    // measured 6.3e-6 and 7.2e-6 (bimaterial corners converge slower)
    assert!(rel(r.energy_sample, REF_PLATES_SAMPLE) < 1e-5);
    assert!(rel(r.energy_total, REF_PLATES_TOTAL) < 1e-5);
    // the reference values are rounded to 5 digits
    assert!((r.energy_sample - 0.14577).abs() < 5e-6);
    assert!((r.energy_total - 0.15133).abs() < 5e-6);
    assert!(r.residual < 1e-10);
}

/// Clapeyron: ½ fᵀu equals the sum of element energies; equilibrium of the
/// linear test field v = (0, y): Σ_e A_e σ_yy = −p W H exactly.
#[test]
fn energy_identity_and_equilibrium() {
    for kind in KINDS {
        let p = FemParams {
            plate_thickness: 0.01,
            ..paper(30, kind)
        };
        let r = run(&p).unwrap();
        let mesh = mesh::build(&p).unwrap();
        let mat = assemble::Materials::new(&p);
        let (_, w) = element_field(&mesh, &mat, &r.nodes);
        assert!(rel(w.iter().sum::<f64>(), r.energy_total) < 1e-10);
        assert!(r.energy_sample < r.energy_total);
        let mut integral = 0.0;
        for e in 0..mesh.triangles() {
            integral += assemble::triangle(&mesh, e).area * r.elements.syy[e];
        }
        assert!(rel(integral, -1e6 * 0.1 * 0.12) < 1e-9, "{integral}");
    }
}

/// Bit-identical results for 1 and 3 rayon threads.
#[test]
fn deterministic_across_thread_counts() {
    let p = FemParams {
        plate_thickness: 0.01,
        ..paper(40, ElementKind::Quadratic)
    };
    let go = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mesh = mesh::build(&p).unwrap();
            let dofs = assemble::dofs(&mesh, p.bottom);
            let inc = assemble::incidence(&mesh);
            let mut k = assemble::pattern(&mesh, &inc, &dofs);
            assemble::values(&mesh, &inc, &dofs, &assemble::Materials::new(&p), &mut k);
            (k, run(&p).unwrap())
        })
    };
    let (k1, r1) = go(1);
    let (k3, r3) = go(3);
    assert_eq!(k1.row_idx, k3.row_idx);
    assert!(k1
        .val
        .iter()
        .zip(&k3.val)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(r1.energy_total.to_bits(), r3.energy_total.to_bits());
    assert_eq!(r1.energy_sample.to_bits(), r3.energy_sample.to_bits());
    assert_eq!(r1.nodes, r3.nodes);
}

/// AMD and nested dissection give the same answer.
#[test]
fn orderings_agree() {
    let p = paper(50, ElementKind::Linear);
    let a = run(&FemParams {
        ordering: Ordering::Amd,
        ..p.clone()
    })
    .unwrap();
    let b = run(&p).unwrap();
    assert!(rel(a.energy_total, b.energy_total) < 1e-12);
    assert!(a.solver.contains("AMD") && b.solver.contains("nested dissection"));
}

#[test]
fn bad_parameters_are_named() {
    let ok = paper(10, ElementKind::Linear);
    let cases: Vec<(FemParams, &str)> = vec![
        (
            FemParams {
                e: 0.0,
                ..ok.clone()
            },
            "E",
        ),
        (
            FemParams {
                e: -1.0,
                ..ok.clone()
            },
            "E",
        ),
        (
            FemParams {
                nu: 0.5,
                ..ok.clone()
            },
            "nu",
        ),
        (
            FemParams {
                nu: -1.0,
                ..ok.clone()
            },
            "nu",
        ),
        (
            FemParams {
                width: 0.0,
                ..ok.clone()
            },
            "width",
        ),
        (
            FemParams {
                height: -0.1,
                ..ok.clone()
            },
            "height",
        ),
        (
            FemParams {
                height: f64::NAN,
                ..ok.clone()
            },
            "height",
        ),
        (
            FemParams {
                pressure: f64::NAN,
                ..ok.clone()
            },
            "pressure",
        ),
        (
            FemParams {
                thickness: 0.0,
                ..ok.clone()
            },
            "thickness",
        ),
        (
            FemParams {
                plate_thickness: -0.01,
                ..ok.clone()
            },
            "plate_thickness",
        ),
        (
            FemParams {
                plate_thickness: f64::INFINITY,
                ..ok.clone()
            },
            "plate_thickness",
        ),
        (
            FemParams {
                plate_thickness: 0.01,
                plate_e: 0.0,
                ..ok.clone()
            },
            "plate_E",
        ),
        (
            FemParams {
                plate_thickness: 0.01,
                plate_nu: 0.7,
                ..ok.clone()
            },
            "plate_nu",
        ),
        (
            FemParams {
                plate_thickness: 0.005,
                ..ok.clone()
            },
            "plate_thickness",
        ),
        (
            FemParams {
                mesh: MeshSize::Cells(0),
                ..ok.clone()
            },
            "cells",
        ),
        (
            FemParams {
                mesh: MeshSize::Triangles(0),
                ..ok.clone()
            },
            "triangles",
        ),
        (
            FemParams {
                grading: 0.5,
                ..ok.clone()
            },
            "grading",
        ),
    ];
    for (p, name) in cases {
        let err = run(&p).unwrap_err();
        assert_eq!(err.parameter(), Some(name), "{err}");
        assert!(err.to_string().contains(name), "{err}");
    }
    // plate exactly one element thick is accepted
    assert!(run(&FemParams {
        plate_thickness: 0.01,
        ..ok
    })
    .is_ok());
}

#[test]
fn indefinite_matrix_is_reported() {
    let k = crate::sparse::LowerCsc {
        n: 2,
        col_ptr: vec![0, 2, 3],
        row_idx: vec![0, 1, 1],
        val: vec![1.0, 2.0, 1.0],
    };
    let sym = crate::sparse::Symbolic::new(
        &k,
        crate::sparse::Ordering::Amd,
        crate::sparse::Supernodal::Auto,
    )
    .unwrap();
    let err: FemError =
        crate::sparse::Factor::new(&sym, &k, false, &mut crate::sparse::Workspace::new())
            .unwrap_err()
            .into();
    assert!(matches!(err, FemError::NotPositiveDefinite { .. }), "{err}");
}

#[test]
fn symbolic_factorisation_is_reusable() {
    let p = paper(20, ElementKind::Quadratic);
    let mesh = mesh::build(&p).unwrap();
    let dofs = assemble::dofs(&mesh, p.bottom);
    let inc = assemble::incidence(&mesh);
    let mut k = assemble::pattern(&mesh, &inc, &dofs);
    let f = assemble::load(&mesh, &dofs, p.pressure, p.thickness);
    let (fwd, inv) =
        crate::sparse::order::dof_permutation(&order::nested_dissection(&mesh), &dofs, None);
    let ordering = crate::sparse::Ordering::Custom {
        forward: &fwd,
        inverse: &inv,
    };
    let sym = crate::sparse::Symbolic::new(&k, ordering, crate::sparse::Supernodal::Auto).unwrap();
    let mut ws = crate::sparse::Workspace::new();
    let mut energies = Vec::new();
    for e in [30e9, 60e9] {
        let q = FemParams { e, ..p.clone() };
        k.val.fill(0.0);
        assemble::values(&mesh, &inc, &dofs, &assemble::Materials::new(&q), &mut k);
        let mut u = f.clone();
        crate::sparse::Factor::new(&sym, &k, false, &mut ws)
            .unwrap()
            .solve_in_place(&mut u, &mut ws);
        energies.push(0.5 * f.iter().zip(&u).map(|(a, b)| a * b).sum::<f64>());
    }
    // load control: energy ∝ 1/E
    assert!(rel(energies[0], 2.0 * energies[1]) < 1e-12);
    assert!(rel(energies[0], run(&p).unwrap().energy_total) < 1e-12);
}

#[test]
fn richardson_recovers_exact_power_law() {
    let v = |h: f64| 1.0 + 2.0 * h.powf(1.5);
    let h = [0.3, 0.2, 0.1];
    let x = richardson(&h, &h.map(v), None).unwrap();
    assert!(
        (x.value - 1.0).abs() < 1e-12 && (x.order - 1.5).abs() < 1e-9,
        "{x:?}"
    );
    assert!(rel(x.error, 2.0 * 0.1_f64.powf(1.5)) < 1e-9);
    let (h2, v2) = ([0.2, 0.1], [v(0.2), v(0.1)]);
    let y = richardson(&h2, &v2, Some(1.5)).unwrap();
    assert!((y.value - 1.0).abs() < 1e-12);
    assert!(richardson(&h2, &v2, None).is_err());
    assert!(richardson(&[0.1, 0.2], &[1.0, 2.0], Some(1.0)).is_err());
    assert!(richardson(&h, &[1.0, 2.0, 1.5], None).is_err());
}

/// The independent FEM reference table (docs/method.md, section 1.5) extrapolates to 0.14802 at order ≈ 1.5, as docs/method.md says;
/// its error estimate (6e-6) brackets the graded-T6 reference only roughly
/// (the true error of the 214² mesh is 7.5e-6).
#[test]
fn richardson_on_notes_table() {
    let h = [1.0 / 25.0, 1.0 / 100.0, 1.0 / 214.0];
    let x = richardson(&h, &[0.1478491, 0.1480025, 0.1480164], None).unwrap();
    assert!((x.value - 0.14802).abs() < 5e-6, "{x:?}");
    assert!((x.order - 1.56).abs() < 0.01, "{x:?}");
    assert!((x.error - 6.1e-6).abs() < 1e-7, "{x:?}");
    assert!((REF_FIXED - 0.1480164 - 7.46e-6).abs() < 1e-8);
}

/// The three-mesh estimate brackets the true error of the paper mesh and of
/// a plates case within a factor 2.
#[test]
fn error_estimate_is_realistic() {
    for (p, reference) in [
        (paper(214, ElementKind::Linear), REF_FIXED),
        (
            FemParams {
                plate_thickness: 0.01,
                ..paper(80, ElementKind::Linear)
            },
            REF_PLATES_SAMPLE,
        ),
    ] {
        let r = run(&p).unwrap();
        let est = estimate_error(&p, &r).unwrap();
        let truth = reference - r.energy_sample;
        println!(
            "{:?}: estimate {:.3e} true {truth:.3e} value {:.9} order {:.3}",
            est.cells, est.sample.error, est.sample.value, est.sample.order
        );
        assert!(est.sample.error > 0.5 * truth && est.sample.error < 2.0 * truth);
        assert!(est.sample.order > 1.0 && est.sample.order < 2.0);
    }
}

/// Time against error (printed with --nocapture; times are not asserted).
#[test]
fn time_against_error_table() {
    let graded = FemParams {
        grading: 2.5,
        ..paper(0, ElementKind::Quadratic)
    };
    for (name, base, cells) in [
        ("linear", paper(0, ElementKind::Linear), &[50, 100, 214][..]),
        (
            "quadratic",
            paper(0, ElementKind::Quadratic),
            &[25, 50, 100][..],
        ),
        ("quadratic graded 2.5", graded, &[16, 24, 32, 48][..]),
    ] {
        for row in error_table(&base, cells, REF_FIXED).unwrap() {
            println!(
                "{name:22} cells {:4} triangles {:6} dofs {:7} energy {:.9} rel.error {:.2e} time {:.4} s",
                row.cells, row.triangles, row.dofs, row.energy_sample, row.rel_error, row.total_s
            );
        }
    }
}
