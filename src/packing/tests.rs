//! Tests of the packing numerics.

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
    // walls carry the packing: disks touch the bottom and top edges
    assert!(s.bottom.iter().filter(|&&b| b).count() as f64 > 0.5 * s.width / (2.0 * st.r_max));
    assert!(s.top.iter().filter(|&&t| t).count() as f64 > 0.5 * s.width / (2.0 * st.r_max));
    assert!(
        rep.converged && st.overlap_max < 0.6,
        "overlap max {}",
        st.overlap_max
    );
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
fn random_polydisperse_case5() {
    // case 5: mean 0.7 mm, std 0.2 mm (r in 0.354 … 1.046 mm), φ = 1
    let dist = RadiusDistribution::UniformMeanStd {
        mean: 0.7e-3,
        std: 0.2e-3,
    };
    let p = params(0.1, 0.1, dist, Size::Fraction(1.0), 5);
    let st = check_random(&p, 1.0);
    assert!(
        (st.polydispersity - 0.2 / 0.7).abs() < 0.01,
        "{}",
        st.polydispersity
    );
    assert!(
        st.r_min >= 0.7e-3 - 3f64.sqrt() * 0.2e-3 - 1e-9
            && st.r_max <= 0.7e-3 + 3f64.sqrt() * 0.2e-3 + 1e-9
    );
    assert!(st.coordination_number > 4.5);
}

#[test]
fn random_compression_specimen() {
    // docs/method.md, section 4: 13 097 disks, r uniform 0.228 … 0.422 mm, 5 × 10 cm, φ = 0.895
    let dist = RadiusDistribution::Uniform {
        r_min: 0.228e-3,
        r_max: 0.422e-3,
    };
    let p = params(0.05, 0.1, dist, Size::Count(13_097), 11);
    let st = check_random(&p, 0.895);
    assert_eq!(st.particles, 13_097);
    assert!(st.rattlers < 13_097 / 20, "rattlers {}", st.rattlers);
    assert!(st.coordination_number > 3.5);
}

#[test]
fn random_is_deterministic() {
    let dist = RadiusDistribution::Uniform {
        r_min: 0.5e-3,
        r_max: 0.8e-3,
    };
    let p = params(0.03, 0.02, dist, Size::Fraction(0.95), 42);
    let a = random(&p).unwrap();
    let b = random(&p).unwrap();
    let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.x), bits(&b.x));
    assert_eq!(bits(&a.y), bits(&b.y));
    assert_eq!(bits(&a.r), bits(&b.r));
    assert_eq!(a.bonds, b.bonds);
    // same arrays when rayon runs on one thread
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let c = pool.install(|| random(&p).unwrap());
    assert_eq!(a, c);
    let d = random(&RandomParams { seed: 43, ..p }).unwrap();
    assert_ne!(bits(&a.x), bits(&d.x));
}

#[test]
fn below_jamming_is_an_error() {
    // case 2 low end: r = 0.728 mm at φ = 0.8325 (5000 disks per 10 × 10 cm)
    let p = params(
        0.05,
        0.05,
        RadiusDistribution::Constant(0.728e-3),
        Size::Count(1250),
        2,
    );
    match random_with_report(&p) {
        Err(PackingError::Unjammed { rattler_share, .. }) => assert!(rattler_share > 20.0),
        Err(e) => panic!("expected Unjammed, got {e}"),
        Ok((s, rep)) => panic!("expected Unjammed, got {rep:?} {:?}", statistics(&s, 0.0)),
    }
}

#[test]
fn sizing_by_fraction_is_exact() {
    let dist = RadiusDistribution::Constant(1e-3);
    let mut rng = <rand::rngs::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let r = radius::sample_radii(
        &dist,
        Size::CountAndFraction {
            count: 200,
            fraction: 1.0,
        },
        0.1,
        0.1,
        &mut rng,
    )
    .unwrap();
    let phi: f64 = r.iter().map(|r| std::f64::consts::PI * r * r).sum::<f64>() / 0.01;
    assert_eq!(r.len(), 200);
    assert!((phi - 1.0).abs() < 1e-12);
    // case 1: r = √(A / (N π))
    assert!((r[0] - (0.01 / (200.0 * std::f64::consts::PI)).sqrt()).abs() < 1e-15);
}

#[test]
fn error_cases_name_the_parameter() {
    use PackingError as E;
    let ok = RadiusDistribution::Constant(1e-3);
    let run = |radii, size| random(&params(0.02, 0.02, radii, size, 0)).unwrap_err();
    assert!(matches!(
        run(RadiusDistribution::Constant(0.0), Size::Count(10)),
        E::NonPositive {
            param: "radius",
            ..
        }
    ));
    assert!(matches!(
        run(RadiusDistribution::Constant(-1.0), Size::Count(10)),
        E::NonPositive {
            param: "radius",
            ..
        }
    ));
    assert!(matches!(
        run(
            RadiusDistribution::Uniform {
                r_min: 2e-3,
                r_max: 1e-3
            },
            Size::Count(10)
        ),
        E::MinAboveMax { .. }
    ));
    assert!(matches!(
        run(
            RadiusDistribution::UniformMeanStd {
                mean: 0.7e-3,
                std: 0.41e-3
            },
            Size::Count(10)
        ),
        E::StdTooLarge { .. }
    ));
    assert!(matches!(
        run(ok, Size::Fraction(0.0)),
        E::FractionOutOfRange(_)
    ));
    assert!(matches!(
        run(ok, Size::Fraction(1.3)),
        E::FractionOutOfRange(_)
    ));
    assert!(matches!(
        run(ok, Size::Fraction(f64::NAN)),
        E::NotFinite {
            param: "packing_fraction",
            ..
        }
    ));
    assert!(matches!(
        run(RadiusDistribution::Constant(f64::NAN), Size::Count(3)),
        E::NotFinite {
            param: "radius",
            ..
        }
    ));
    assert!(matches!(
        run(ok, Size::Count(0)),
        E::CountTooSmall { param: "count", .. }
    ));
    // 600 disks of r = 1 mm in 2 × 2 cm: φ = 4.7 from the count
    assert!(matches!(
        run(ok, Size::Count(600)),
        E::FractionOutOfRange(_)
    ));
    assert!(matches!(
        run(RadiusDistribution::Constant(0.011), Size::Count(1)),
        E::SpecimenTooSmall { .. }
    ));
    let bad_w = random(&RandomParams {
        width: f64::NAN,
        ..params(0.02, 0.02, ok, Size::Count(3), 0)
    })
    .unwrap_err();
    assert!(matches!(bad_w, E::NotFinite { param: "width", .. }));
    assert!(matches!(
        hexagonal(3, 3, 0.0, TOL),
        Err(E::NonPositive {
            param: "radius",
            ..
        })
    ));
    assert!(matches!(
        square(0, 3, 1.0, TOL),
        Err(E::CountTooSmall { param: "nx", .. })
    ));
    assert!(matches!(
        hexagonal(3, 3, 1.0, -0.1),
        Err(E::TolOutOfRange(_))
    ));
    // messages name the parameter
    assert!(run(ok, Size::Fraction(1.3))
        .to_string()
        .contains("packing_fraction"));
    assert!(run(RadiusDistribution::Constant(0.0), Size::Count(1))
        .to_string()
        .contains("radius"));
}

#[test]
fn from_points_validation() {
    use PackingError as E;
    let v = |a: &[f64]| a.to_vec();
    let ok = from_points(
        v(&[0.5, 1.5]),
        v(&[0.5, 0.5]),
        v(&[0.5, 0.5]),
        2.0,
        1.0,
        0.0,
    )
    .unwrap();
    assert_eq!(ok.bonds, vec![[0, 1]]);
    assert_eq!(
        (ok.bottom.clone(), ok.top.clone()),
        (vec![true, true], vec![true, true])
    );
    let err =
        |x: &[f64], y: &[f64], r: &[f64]| from_points(v(x), v(y), v(r), 2.0, 1.0, 0.0).unwrap_err();
    assert!(matches!(
        err(&[0.5], &[0.5, 0.6], &[0.1]),
        E::LengthMismatch { .. }
    ));
    assert!(matches!(err(&[], &[], &[]), E::CountTooSmall { .. }));
    assert!(matches!(
        err(&[0.5, f64::NAN], &[0.5, 0.5], &[0.1, 0.1]),
        E::PointNotFinite {
            index: 1,
            param: "x",
            ..
        }
    ));
    assert!(matches!(
        err(&[0.5], &[0.5], &[0.0]),
        E::PointRadius { index: 0, .. }
    ));
    assert!(matches!(
        err(&[2.5], &[0.5], &[0.1]),
        E::PointOutside { index: 0, .. }
    ));
    assert!(matches!(
        err(&[0.5, 0.7, 0.5], &[0.5, 0.5, 0.5], &[0.1, 0.1, 0.2]),
        E::Coincident { i: 0, j: 2, .. }
    ));
}

/// Quarter φ shares a cut disk by area: a disk on the crossing gives a
/// quarter to each quarter, one on a line halves, and the parts always sum
/// to π r² (the disk–half-plane formula checked against symmetry).
#[test]
fn disk_quarters_split_by_area() {
    use super::stats::disk_quarters;
    let r = 2.0;
    let full = std::f64::consts::PI * r * r;
    let c = disk_quarters(0.0, 0.0, r);
    for q in c {
        assert!((q / full - 0.25).abs() < 1e-6, "{c:?}");
    }
    let h = disk_quarters(0.7, 5.0, r);
    assert!(h[0] == 0.0 && h[1] == 0.0);
    assert!(h[2] > 0.0 && h[3] > h[2]);
    assert!(((h[2] + h[3]) / full - 1.0).abs() < 1e-12);
    let sym = disk_quarters(0.0, -5.0, r);
    assert!((sym[0] / full - 0.5).abs() < 1e-12 && (sym[1] / full - 0.5).abs() < 1e-12);
    // off-centre on both lines: parts positive, sum exact, mirror symmetric
    let a = disk_quarters(0.5, -0.8, r);
    let b = disk_quarters(-0.5, -0.8, r);
    assert!(a.iter().all(|&q| q > 0.0));
    assert!((a.iter().sum::<f64>() / full - 1.0).abs() < 1e-12);
    assert!((a[0] - b[1]).abs() < 1e-5 * full && (a[2] - b[3]).abs() < 1e-5 * full);
    // far inside one quarter: whole disk there
    assert_eq!(disk_quarters(3.0, 3.0, r), [0.0, 0.0, 0.0, full]);
}
