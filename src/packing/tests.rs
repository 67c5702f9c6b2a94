//! Tests of the packing numerics (issue 3 "must show").

use super::*;
use crate::model::Section;

const TOL: f64 = 1e-6;

fn hex_counts(nx: usize, ny: usize) -> (usize, usize) {
    let s = hexagonal(nx, ny, 1e-3, TOL).unwrap();
    (s.len(), s.bonds.len())
}

#[test]
fn hexagonal_exact_counts() {
    assert_eq!(hex_counts(3, 3), (8, 13));
    assert_eq!(hex_counts(4, 5), (18, 37));
    assert_eq!(hex_counts(10, 11), (105, 274));
}

#[test]
fn hexagonal_geometry_and_flags() {
    let r = 0.5e-3;
    let s = hexagonal(4, 5, r, TOL).unwrap();
    assert!((s.width - 8.0 * r).abs() < 1e-15);
    assert!((s.height - (2.0 * r + 4.0 * 3f64.sqrt() * r)).abs() < 1e-15);
    // rows of 4, 3, 4, 3, 4: bottom row 0..4, top row 14..18
    assert_eq!(s.bottom.iter().filter(|&&b| b).count(), 4);
    assert_eq!(s.top.iter().filter(|&&t| t).count(), 4);
    assert!(s.bottom[..4].iter().all(|&b| b) && s.top[14..].iter().all(|&t| t));
    assert!((s.x[4] - 2.0 * r).abs() < 1e-15 && (s.y[4] - (r + 3f64.sqrt() * r)).abs() < 1e-15);
    let st = statistics(&s, TOL);
    assert!(
        st.fabric_anisotropy < 0.12,
        "hex fabric {}",
        st.fabric_anisotropy
    );
}

#[test]
fn square_exact_counts() {
    // nx (ny − 1) + ny (nx − 1) bonds
    let s = square(4, 5, 1e-3, TOL).unwrap();
    assert_eq!((s.len(), s.bonds.len()), (20, 31));
    let s = square(10, 10, 1e-3, TOL).unwrap();
    assert_eq!((s.len(), s.bonds.len()), (100, 180));
    assert!((s.coordination_number() - 3.6).abs() < 1e-12);
    let st = statistics(&s, TOL);
    assert!(st.fabric_anisotropy < 1e-12);
    assert_eq!(st.rattlers, 0);
    assert!((st.packing_fraction - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
}

#[test]
fn grid_bonds_match_brute_force() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(7);
    for case in 0..6 {
        let n = 300 + 200 * case;
        let (w, h) = (0.05, 0.03 + 0.01 * case as f64);
        let x: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * w).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * h).collect();
        let r: Vec<f64> = (0..n).map(|_| 4e-4 + 8e-4 * rng.random::<f64>()).collect();
        let tol = 0.05 * case as f64;
        let grid = find_bonds(&x, &y, &r, w, h, tol);
        let brute = find_bonds_brute_force(&x, &y, &r, tol);
        assert!(!brute.is_empty());
        assert_eq!(grid, brute, "case {case}");
    }
}

#[test]
fn bond_geometry_contact_point() {
    let s = from_points(
        vec![0.0, 3.0],
        vec![1.0, 1.0],
        vec![1.0, 2.5],
        4.0,
        2.0,
        0.0,
    )
    .unwrap();
    assert_eq!(s.bonds, vec![[0, 1]]);
    let g = BondGeometry::of(&s, [0, 1], Section::Paper);
    // d = 3, overlap 0.5, x_c = 0 + (1 + (3 − 3.5)/2) = 0.75
    assert_eq!((g.r_s, g.r_l, g.d, g.n), (1.0, 2.5, 3.0, [1.0, 0.0]));
    assert!((g.xc[0] - 0.75).abs() < 1e-15 && g.xc[1] == 1.0);
    assert!((g.area - std::f64::consts::PI).abs() < 1e-15);
    let g = BondGeometry::of(&s, [0, 1], Section::Slab { thickness: 0.1 });
    assert!((g.area - 0.2).abs() < 1e-15);
    assert!((g.overlap - 0.5).abs() < 1e-15);
}

fn params(w: f64, h: f64, radii: RadiusDistribution, size: Size, seed: u64) -> RandomParams {
    RandomParams {
        width: w,
        height: h,
        radii,
        size,
        seed,
        tol: 0.0,
        relax: RelaxParams::default(),
    }
}

fn check_random(p: &RandomParams, phi: f64) -> PackingStats {
    let (s, rep) = random_with_report(p).unwrap();
    let st = statistics(&s, p.tol);
    eprintln!("{:?}\n{:?}", rep, st);
    assert!(
        (st.packing_fraction / phi - 1.0).abs() < 1e-3,
        "phi {}",
        st.packing_fraction
    );
    assert!(
        st.quarter_deviation < 0.02,
        "quarters {:?}",
        st.quarter_fraction
    );
    assert!(
        st.fabric_anisotropy < 0.05,
        "fabric {}",
        st.fabric_anisotropy
    );
    assert!(s.x.iter().all(|&x| (0.0..=s.width).contains(&x)));
    assert!(s.y.iter().all(|&y| (0.0..=s.height).contains(&y)));
    st
}

#[test]
fn random_equal_disks_phi_one() {
    // case 2 centre: 6000 disks r = 0.728 mm in 10 × 10 cm, φ = 0.99906
    let p = params(
        0.1,
        0.1,
        RadiusDistribution::Constant(0.728e-3),
        Size::Count(6000),
        1,
    );
    let phi = 6000.0 * std::f64::consts::PI * 0.728e-3f64.powi(2) / 0.01;
    let st = check_random(&p, phi);
    assert!(st.coordination_number > 4.5 && st.coordination_number < 6.5);
}

#[test]
#[ignore]
fn bench_random() {
    let n: usize = std::env::var("PACK_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50_000);
    let r = (0.01 / (n as f64 * std::f64::consts::PI)).sqrt();
    let p = params(0.1, 0.1, RadiusDistribution::Constant(r), Size::Count(n), 3);
    let t = std::time::Instant::now();
    let (s, rep) = random_with_report(&p).unwrap();
    let el = t.elapsed();
    let st = statistics(&s, 0.0);
    eprintln!("N={n} time {:.3}s\n{:?}\n{:?}", el.as_secs_f64(), rep, st);
}
