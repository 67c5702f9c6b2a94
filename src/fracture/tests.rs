//! Tests of the fracture statistics: the exact test vectors of docs/method.md, section 5, T1, T2 and synthetic
//! crack bands on a hexagonal lattice.

use super::*;
use std::f64::consts::PI;

const LX: f64 = 0.05;
const LY: f64 = 0.10;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn t1() -> (Breaks, Reference) {
    let mut b = Breaks::default();
    b.push(0.01, 0.02, 1.0, BreakMode::Tension, 1e-4);
    b.push(0.025, 0.05, 2.0, BreakMode::Shear, 2e-4);
    b.push(0.04, 0.09, 1.0, BreakMode::Shear, 3e-4);
    (
        b,
        Reference {
            total_area: 100.0,
            width: LX,
            height: LY,
        },
    )
}

/// 201 equal points, equally spaced on the chord at `deg` through the centre.
fn chord(deg: f64, d: f64) -> (Breaks, Reference) {
    let (c, s) = (deg.to_radians().cos(), deg.to_radians().sin());
    // half-length to the first edge hit
    let tx = if c.abs() > 0.0 {
        0.5 * LX / c.abs()
    } else {
        f64::INFINITY
    };
    let ty = if s.abs() > 0.0 {
        0.5 * LY / s.abs()
    } else {
        f64::INFINITY
    };
    let h = tx.min(ty);
    let n = 201;
    let mut b = Breaks::default();
    for k in 0..n {
        let t = -h + 2.0 * h * k as f64 / (n - 1) as f64;
        b.push(
            0.5 * LX + t * c,
            0.5 * LY + t * s,
            d / n as f64,
            BreakMode::Shear,
            0.0,
        );
    }
    (
        b,
        Reference {
            total_area: 1.0,
            width: LX,
            height: LY,
        },
    )
}

#[test]
fn t1_vector() {
    let (b, r) = t1();
    let s = statistics(&b, &r).unwrap();
    assert!(close(s.fracture_degree, 0.04, 1e-12));
    assert!(close(s.fracture_degree_tension, 0.01, 1e-12));
    assert!(close(s.fracture_degree_shear, 0.03, 1e-12));
    assert!(close(s.dd_x, 7.6, 1e-6), "{}", s.dd_x);
    assert!(close(s.dd_y, 2.0, 1e-6), "{}", s.dd_y);
    assert!(close(s.ndd_x.unwrap(), 0.884918, 1e-6));
    assert!(close(s.ndd_y.unwrap(), 0.465746, 1e-6));
    assert!(
        close(s.crack_angle_deg.unwrap(), 66.9792, 1e-4),
        "{:?}",
        s.crack_angle_deg
    );
    assert_eq!(s.broken, 3);
}

#[test]
fn t2_vector() {
    let (b, r) = chord(64.0, 0.042);
    let s = statistics(&b, &r).unwrap();
    assert!(close(s.fracture_degree, 0.042, 1e-12));
    assert!(close(s.dd_x, 8.4, 1e-6), "{}", s.dd_x);
    assert!(close(s.dd_y, 2.1, 1e-6), "{}", s.dd_y);
    assert!(close(s.ndd_x.unwrap(), 0.894427, 1e-6));
    assert!(close(s.ndd_y.unwrap(), 0.447214, 1e-6));
    assert!(
        close(s.crack_angle_deg.unwrap(), 64.0, 1e-6),
        "{:?}",
        s.crack_angle_deg
    );
    assert!(close(s.anisotropy.unwrap(), 1.0, 1e-9));
}

#[test]
fn state_selection_and_series() {
    let (b, r) = t1();
    let s = b.up_to(2e-4, 5e-4).unwrap();
    assert_eq!(s.len(), 2);
    let d = fracture_degree(&s, &r).unwrap();
    assert!(close(d.total, 0.03, 1e-12));
    let ser = degree_series(&b, &r, &[0.0, 1e-4, 1.5e-4, 3e-4, 5e-4], 5e-4).unwrap();
    let want = [0.0, 0.01, 0.01, 0.04, 0.04];
    for (g, w) in ser.total.iter().zip(want) {
        assert!(close(*g, w, 1e-12), "{g} vs {w}");
    }
    assert!(close(ser.tension[4], 0.01, 1e-12) && close(ser.shear[4], 0.03, 1e-12));
}

#[test]
fn errors() {
    let (b, r) = t1();
    assert!(matches!(
        b.up_to(6e-4, 5e-4),
        Err(FractureError::BeyondRunEnd { .. })
    ));
    assert!(matches!(
        degree_series(&b, &r, &[1e-3], 5e-4),
        Err(FractureError::BeyondRunEnd { .. })
    ));
    assert!(matches!(
        fracture_field(&b, &r, 0, 4),
        Err(FractureError::EmptyGrid { .. })
    ));
    let none = Reference {
        total_area: 0.0,
        ..r
    };
    let e = fracture_degree(&b, &none).unwrap_err();
    assert!(e.to_string().contains("no bonds"), "{e}");
    let mut bad = b.clone();
    bad.y[1] = f64::NAN;
    assert!(matches!(
        fracture_gradient(&bad, &r),
        Err(FractureError::NaN(_))
    ));
    assert!(matches!(b.up_to(f64::NAN, 1.0), Err(FractureError::NaN(_))));
    let nan_at = Reference {
        total_area: f64::NAN,
        ..r
    };
    assert!(matches!(
        statistics(&b, &nan_at),
        Err(FractureError::NaN(_))
    ));
    let mut short = b.clone();
    short.mode.pop();
    assert!(matches!(
        fracture_degree(&short, &r),
        Err(FractureError::LengthMismatch(_))
    ));
    // no broken bonds: valid, D = 0, no direction
    let s = statistics(&Breaks::default(), &r).unwrap();
    assert_eq!(s.fracture_degree, 0.0);
    assert!(s.ndd_x.is_none() && s.crack_angle_deg.is_none());
}

#[test]
fn field_matches_definition_and_closed_forms() {
    let (b, r) = t1();
    let f = fracture_field(&b, &r, 10, 20).unwrap();
    assert_eq!(f.value.len(), 11 * 21);
    // corner = D; direct eq 13 at every node
    assert!(close(f.value[f.index(10, 20)], 0.04, 1e-15));
    for j in 0..=20 {
        for i in 0..=10 {
            let (x0, y0) = (f.x[i], f.y[j]);
            let mut want = 0.0;
            for k in 0..b.len() {
                if b.x[k] <= x0 + 1e-15 && b.y[k] <= y0 + 1e-15 {
                    want += b.area[k];
                }
            }
            assert!(
                close(f.value[f.index(i, j)], want / 100.0, 1e-15),
                "node {i},{j}"
            );
        }
    }
    // eq 15 from the field converges to the closed forms at O(h)
    // (trapezoidal rule across the steps of fD)
    let g = fracture_gradient(&b, &r).unwrap();
    let err = |n: usize| {
        let (gx, gy) = fracture_field(&b, &r, n, 2 * n).unwrap().mean_gradient();
        ((gx - g.dd_x).abs() / g.dd_x).max((gy - g.dd_y).abs() / g.dd_y)
    };
    let (e1, e2) = (err(250), err(1000));
    assert!(e2 < 5e-3 && e2 < 0.5 * e1, "relative errors {e1}, {e2}");
}

/// Contact points of a hexagonal lattice of equal disks (docs/method.md, section 1):
/// row j at y = r + j√3 r; even rows nx disks at x = r + 2ri, odd rows
/// nx − 1 at x = 2r + 2ri; contact points at midpoints of neighbour pairs.
fn hex_contacts(r: f64, nx: usize, ny: usize) -> Vec<[f64; 2]> {
    let mut p = Vec::new();
    let row = |j: usize| -> Vec<[f64; 2]> {
        let y = r + j as f64 * 3f64.sqrt() * r;
        let (n, x0) = if j.is_multiple_of(2) {
            (nx, r)
        } else {
            (nx - 1, 2.0 * r)
        };
        (0..n).map(|i| [x0 + 2.0 * r * i as f64, y]).collect()
    };
    let rows: Vec<_> = (0..ny).map(row).collect();
    let mid = |a: [f64; 2], b: [f64; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    for j in 0..ny {
        for k in 1..rows[j].len() {
            p.push(mid(rows[j][k - 1], rows[j][k]));
        }
        if j + 1 < ny {
            for a in &rows[j] {
                for b in &rows[j + 1] {
                    let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                    if (d - 2.0 * r).abs() < 1e-9 * r {
                        p.push(mid(*a, *b));
                    }
                }
            }
        }
    }
    p
}

#[test]
fn hex_contact_point_formula() {
    let (x, y, n) = contact_point(0.0, 0.0, 1.0, 2.0, 0.0, 1.0);
    assert!(close(x, 1.0, 1e-15) && close(y, 0.0, 1e-15) && n == [1.0, 0.0]);
    // unequal radii with a gap: x_c = x_i + (r_i + g/2) n
    let (x, _, _) = contact_point(0.0, 0.0, 1.0, 3.5, 0.0, 2.0);
    assert!(close(x, 1.25, 1e-15));
}

#[test]
fn crack_bands_on_hex_lattice() {
    let r = 0.4e-3;
    let nx = (LX / (2.0 * r)) as usize; // 62 disks across
    let ny = {
        let n = ((LY - 2.0 * r) / (3f64.sqrt() * r)) as usize + 1;
        if n.is_multiple_of(2) {
            n - 1
        } else {
            n
        }
    };
    let pts = hex_contacts(r, nx, ny);
    assert!(pts.len() > 10_000);
    let a_c = PI * r * r;
    let reference = Reference {
        total_area: a_c * pts.len() as f64,
        width: LX,
        height: LY,
    };
    // bands through the centre and one off-centre, half-width 3r
    for (deg, cx, cy) in [
        (15.0, 0.025, 0.05),
        (45.0, 0.025, 0.05),
        (64.0, 0.025, 0.05),
        (120.0, 0.025, 0.05),
        (170.0, 0.025, 0.05),
        (30.0, 0.02, 0.07),
        (90.0, 0.03, 0.05),
        (0.0, 0.025, 0.03),
    ] {
        let th = f64::to_radians(deg);
        let (c, s) = (th.cos(), th.sin());
        let mut b = Breaks::default();
        for p in &pts {
            // distance to the band's centre line
            let dist = (-(p[0] - cx) * s + (p[1] - cy) * c).abs();
            if dist <= 3.0 * r {
                let mode = if (p[0] * 1e4) as i64 % 2 == 0 {
                    BreakMode::Shear
                } else {
                    BreakMode::Tension
                };
                b.push(p[0], p[1], a_c, mode, 0.0);
            }
        }
        assert!(b.len() > 50, "{deg}: {} points", b.len());
        let st = statistics(&b, &reference).unwrap();
        let got = st.crack_angle_deg.unwrap();
        let mut err = (got - deg).abs();
        err = err.min(180.0 - err);
        println!(
            "band {deg:>5}° at ({cx}, {cy}): {} bonds, D {:.5}, angle {got:.4}°, anisotropy {:.4}, nDD ({:.6}, {:.6})",
            b.len(),
            st.fracture_degree,
            st.anisotropy.unwrap(),
            st.ndd_x.unwrap(),
            st.ndd_y.unwrap()
        );
        assert!(err < 0.5, "band {deg}°: covariance angle {got}");
        assert!(st.anisotropy.unwrap() > 0.9);
        // the paper's nDD–DD relation: normalise(DD_x Lx, DD_y Ly) = nDD
        let (ux, uy) = (st.dd_x * LX, st.dd_y * LY);
        let nrm = ux.hypot(uy);
        assert!(close(ux / nrm, st.ndd_x.unwrap(), 1e-12));
        assert!(close(uy / nrm, st.ndd_y.unwrap(), 1e-12));
        // partition by mode
        assert!(close(
            st.fracture_degree_tension + st.fracture_degree_shear,
            st.fracture_degree,
            1e-14
        ));
    }
}

#[test]
fn centred_sets_give_diagonal_direction() {
    // docs/method.md: any crack set centred in a 5 × 10 cm sample gives nDD at 26.6°
    for deg in [10.0, 64.0, 135.0] {
        let (b, r) = chord(deg, 0.01);
        let g = fracture_gradient(&b, &r).unwrap().ndd.unwrap();
        let ang = g[1].atan2(g[0]).to_degrees();
        assert!(close(ang, 0.5f64.atan().to_degrees(), 1e-9), "{deg}: {ang}");
    }
}

#[test]
fn reference_area_uses_section() {
    let sp = Specimen {
        width: 1.0,
        height: 1.0,
        x: vec![0.0, 1.0, 2.0],
        y: vec![0.0; 3],
        r: vec![0.5, 0.5, 0.25],
        bonds: vec![[0, 1], [1, 2]],
        bottom: vec![true; 3],
        top: vec![false; 3],
    };
    let p = reference_area(&sp, Section::Paper);
    assert!(close(p, PI * (0.25 + 0.0625), 1e-15));
    let s = reference_area(&sp, Section::Slab { thickness: 2.0 });
    assert!(close(s, 2.0 * 0.5 * 2.0 + 2.0 * 0.25 * 2.0, 1e-15));
}

#[test]
fn post_peak_selection() {
    // σ peaks at 200 µε, run ends at 300 µε (compression negative)
    let eps: Vec<f64> = (0..=300).map(|k| k as f64 * 1e-6).collect();
    let sig: Vec<f64> = eps
        .iter()
        .map(|e| -(1.0 - ((e - 200e-6) / 200e-6).powi(2)))
        .collect();
    let p = post_peak_state(&eps, &sig, 258e-6).unwrap();
    assert!(close(p.strain, 200e-6, 1e-12) && close(p.stress, -1.0, 1e-12));
    assert!(close(p.max_strain, 300e-6, 1e-15));
    assert!(matches!(
        post_peak_state(&eps, &sig, 150e-6),
        Err(FractureError::BeforePeak { .. })
    ));
    assert!(matches!(
        post_peak_state(&eps, &sig, 301e-6),
        Err(FractureError::BeyondRunEnd { .. })
    ));
    assert!(matches!(
        post_peak_state(&[], &[], 0.0),
        Err(FractureError::EmptyCurve)
    ));
    let (b, _) = t1();
    assert_eq!(b.up_to(258e-6, p.max_strain).unwrap().len(), 2);
}

/// Regression: the degree-series grid was built as max · k / (n − 1), whose
/// last point can round one ulp above max (seen: 3.8531545216963583e-4 for
/// a run ending at 3.853154521696358e-4), and the stage then refused its
/// own grid as "beyond the run's end".
#[test]
fn strain_grid_ends_exactly_at_the_run_end() {
    let bad = 3.853154521696358e-4;
    let n = 200;
    assert!(
        bad * (n - 1) as f64 / (n - 1) as f64 > bad,
        "the old formula overshoots here"
    );
    for k in 0..2000u32 {
        let max = bad * (1.0 + k as f64 * 1.3e-3);
        for n in [2usize, 3, 7, 22, 50, 101, 200, 400] {
            let g = strain_grid(max, n);
            assert_eq!(g.len(), n);
            assert_eq!(g[0], 0.0);
            assert_eq!(g[n - 1], max);
            assert!(g.windows(2).all(|w| w[0] <= w[1] && w[1] <= max));
        }
    }
    assert_eq!(strain_grid(bad, 1), vec![bad]);
}
