//! Tests of the elastic module: closed forms, energy identities, pruning,
//! singular systems and the α fits.

use super::alpha::*;
use super::*;
use crate::model::{Section, Specimen, Stiffness};

const R: f64 = 1e-3;

/// Hexagonal lattice (docs/method.md, section 1): row j at y = r + j√3 r; even rows nx
/// disks at x = r + 2ri, odd rows nx − 1 at x = 2r + 2ri; bonds between
/// touching disks; W = 2 r nx, H = 2r + (ny − 1)√3 r.
fn hex(nx: usize, ny: usize, r: f64) -> Specimen {
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut row = Vec::new();
    for j in 0..ny {
        let yy = r + j as f64 * 3f64.sqrt() * r;
        let (cnt, x0) = if j % 2 == 0 {
            (nx, r)
        } else {
            (nx - 1, 2.0 * r)
        };
        for i in 0..cnt {
            x.push(x0 + 2.0 * r * i as f64);
            y.push(yy);
            row.push(j);
        }
    }
    let n = x.len();
    let rr = vec![r; n];
    let bonds = touching(&x, &y, &rr, 1e-9);
    Specimen {
        width: 2.0 * r * nx as f64,
        height: 2.0 * r + (ny - 1) as f64 * 3f64.sqrt() * r,
        bottom: row.iter().map(|&j| j == 0).collect(),
        top: row.iter().map(|&j| j == ny - 1).collect(),
        x,
        y,
        r: rr,
        bonds,
    }
}

/// Square lattice nx × ny of equal disks.
fn square(nx: usize, ny: usize, r: f64) -> Specimen {
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut row = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            x.push(r + 2.0 * r * i as f64);
            y.push(r + 2.0 * r * j as f64);
            row.push(j);
        }
    }
    let n = x.len();
    let rr = vec![r; n];
    let bonds = touching(&x, &y, &rr, 1e-9);
    Specimen {
        width: 2.0 * r * nx as f64,
        height: 2.0 * r * ny as f64,
        bottom: row.iter().map(|&j| j == 0).collect(),
        top: row.iter().map(|&j| j == ny - 1).collect(),
        x,
        y,
        r: rr,
        bonds,
    }
}

/// Bonds between disks whose gap is ≤ tol × (ri + rj) (cell list).
fn touching(x: &[f64], y: &[f64], r: &[f64], tol: f64) -> Vec<[u32; 2]> {
    let n = x.len();
    let rmax = r.iter().cloned().fold(0.0, f64::max);
    let h = 2.0 * rmax * (1.0 + tol) * 1.0001;
    let key = |i: usize| ((x[i] / h).floor() as i64, (y[i] / h).floor() as i64);
    let mut cells: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for i in 0..n {
        cells.entry(key(i)).or_default().push(i);
    }
    let mut bonds = Vec::new();
    for i in 0..n {
        let (cx, cy) = key(i);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(v) = cells.get(&(cx + dx, cy + dy)) {
                    for &j in v {
                        if j > i {
                            let d = (x[j] - x[i]).hypot(y[j] - y[i]);
                            if d <= (r[i] + r[j]) * (1.0 + tol) {
                                bonds.push([i as u32, j as u32]);
                            }
                        }
                    }
                }
            }
        }
    }
    bonds.sort();
    bonds
}

/// Small deterministic generator (xorshift64*), uniform in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A hexagonal lattice with jittered positions and radii (keeps the hex
/// topology): a generic polydisperse network with bonds at all angles.
fn jittered(nx: usize, ny: usize, seed: u64) -> Specimen {
    let mut s = hex(nx, ny, R);
    let mut g = Rng(seed);
    for i in 0..s.len() {
        s.x[i] += 0.15 * R * (g.next() - 0.5);
        if !s.bottom[i] && !s.top[i] {
            s.y[i] += 0.15 * R * (g.next() - 0.5);
        }
        s.r[i] *= 0.8 + 0.4 * g.next();
    }
    s
}

fn explicit(kn: f64, ks: f64) -> ElasticParams {
    ElasticParams {
        stiffness: Stiffness::Explicit { kn, ks },
        section: Section::Slab { thickness: 1.0 },
        ..ElasticParams::paper()
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// (E, ν) of an nx × ny hexagonal lattice (roller bottom, traction top):
/// E = σ h / δ from the mean top displacement δ, the gauge h running from the
/// bottom to the top row centres; ν = −ε_xx/ε_yy with ε_xx from the lateral
/// displacement of the two side particles of the middle row.
fn hex_moduli(kn: f64, ks: f64, nx: usize, ny: usize) -> (f64, f64) {
    let s = hex(nx, ny, R);
    let p = explicit(kn, ks);
    let res = run(&s, &p).unwrap();
    let gauge = (ny - 1) as f64 * 3f64.sqrt() * R;
    let e = p.pressure * gauge / res.top_displacement;
    let mid = (ny / 2) & !1;
    let ymid = R + mid as f64 * 3f64.sqrt() * R;
    let row: Vec<usize> = (0..s.len())
        .filter(|&i| (s.y[i] - ymid).abs() < 1e-9)
        .collect();
    let (l, r) = (row[0], row[row.len() - 1]);
    let exx = (res.ux[r] - res.ux[l]) / (s.x[r] - s.x[l]);
    let eyy = -res.top_displacement / gauge;
    (e, -exx / eyy)
}

/// Closed form (docs/method.md, section 1), per unit thickness t = 1.
fn hex_closed_form(kn: f64, ks: f64) -> (f64, f64) {
    (
        2.0 * 3f64.sqrt() * kn * (kn + ks) / (3.0 * kn + ks),
        (kn - ks) / (3.0 * kn + ks),
    )
}

/// The free sides soften a finite lattice by O(1/nx) (≈ −1.9 % at nx = 60,
/// −0.9 % at 120): the infinite-lattice values are the Richardson
/// extrapolation 2 X(2n) − X(n) of the two lattices.
#[test]
fn hexagonal_lattice_closed_form() {
    let kn = 1e7;
    for ratio in [0.0, 0.25, 0.384615, 1.0] {
        let (e_star, nu_star) = hex_closed_form(kn, ratio * kn);
        let (e1, nu1) = hex_moduli(kn, ratio * kn, 50, 51);
        let (e2, nu2) = hex_moduli(kn, ratio * kn, 100, 101);
        let (e, nu) = (2.0 * e2 - e1, 2.0 * nu2 - nu1);
        assert!(
            rel(e2, e_star) < 1.2e-2,
            "ks/kn = {ratio}: E(100) = {e2}, E* = {e_star}"
        );
        assert!(
            rel(e, e_star) < 5e-3,
            "ks/kn = {ratio}: E = {e}, E* = {e_star}"
        );
        assert!(
            (nu - nu_star).abs() < 5e-3 * nu_star.abs().max(1.0),
            "ks/kn = {ratio}: ν = {nu}, ν* = {nu_star}"
        );
    }
}

fn paper_params() -> ElasticParams {
    ElasticParams::paper()
}

#[test]
fn clapeyron_and_residual() {
    let s = jittered(20, 21, 7);
    for (load, bottom) in [
        (Load::Traction, Bottom::Roller),
        (Load::Traction, Bottom::Fixed),
        (Load::Platen, Bottom::Roller),
        (Load::Platen, Bottom::Fixed),
    ] {
        let p = ElasticParams {
            load,
            bottom,
            ..paper_params()
        };
        let res = run(&s, &p).unwrap();
        assert!(res.strain_energy > 0.0);
        assert!(
            rel(res.external_work, res.strain_energy) < 1e-9,
            "{load:?}/{bottom:?}: L = {}, ½f·u = {}",
            res.strain_energy,
            res.external_work
        );
        assert!(res.residual < 1e-12, "residual {}", res.residual);
        let sum: f64 = res.bond_energy.iter().sum();
        assert!(rel(sum, res.strain_energy) < 1e-12);
    }
}

#[test]
fn rigid_motion_stores_no_energy() {
    let s = jittered(12, 13, 3);
    let g = crate::model::shear_modulus(30e9, 0.3);
    let keep = vec![true; s.bonds.len()];
    let net = network::Network::build(&s, &keep, |a, b| {
        Stiffness::Eq6.bond(Section::Paper, 30e9, g, 1.0, a, b)
    })
    .unwrap();
    let n = s.len();
    let (x0, y0) = (s.width / 2.0, s.height / 2.0);
    let amp = 1e-6;
    // reference: a non-rigid field of the same amplitude
    let mut rng = Rng(11);
    let ux: Vec<f64> = (0..n).map(|_| amp * (rng.next() - 0.5)).collect();
    let uy: Vec<f64> = (0..n).map(|_| amp * (rng.next() - 0.5)).collect();
    let th = vec![0.0; n];
    let e_ref = net.energy(&ux, &uy, &th);
    // translation
    let e_t = net.energy(&vec![amp; n], &vec![-0.7 * amp; n], &th);
    // infinitesimal rotation ω about (x0, y0), θ = ω
    let w = amp / s.width;
    let rx: Vec<f64> = (0..n).map(|i| -w * (s.y[i] - y0)).collect();
    let ry: Vec<f64> = (0..n).map(|i| w * (s.x[i] - x0)).collect();
    let e_r = net.energy(&rx, &ry, &vec![w; n]);
    assert!(e_t <= 1e-24 * e_ref, "translation {e_t} vs {e_ref}");
    assert!(e_r <= 1e-24 * e_ref, "rotation {e_r} vs {e_ref}");
    // with rotations locked the same rigid rotation is not free (docs/method.md 1)
    let e_locked = net.energy(&rx, &ry, &th);
    assert!(e_locked > 1e-6 * e_ref, "locked {e_locked}");
}

#[test]
fn static_and_relaxation_agree() {
    let s = jittered(12, 13, 5);
    let st = run(&s, &paper_params()).unwrap();
    let p = ElasticParams {
        solver: Solver::Relaxation {
            force_tolerance: 1e-9,
            max_steps: 200_000,
        },
        ..paper_params()
    };
    let dr = run(&s, &p).unwrap();
    assert_eq!(dr.solver, "relaxation");
    assert!(dr.residual <= 1e-9 && dr.steps > 10);
    let d = rel(dr.strain_energy, st.strain_energy);
    assert!(
        d < 1e-4,
        "static {} vs relaxation {} ({d:e})",
        st.strain_energy,
        dr.strain_energy
    );
    assert!(rel(dr.external_work, dr.strain_energy) < 1e-6);
}

#[test]
fn energy_scales_as_one_over_alpha() {
    let s = jittered(15, 15, 9);
    let a = run(&s, &paper_params()).unwrap();
    let b = run(
        &s,
        &ElasticParams {
            alpha: 2.5,
            ..paper_params()
        },
    )
    .unwrap();
    assert!(rel(a.strain_energy / b.strain_energy, 2.5) < 1e-12);
    assert!(rel(b.effective_modulus / a.effective_modulus, 2.5) < 1e-12);
}

#[test]
fn hexagonal_alpha_and_coordination() {
    // paper convention, eq 6 = eq 1 for equal disks: E_eff vs E and N_c
    let s = hex(30, 31, R);
    let res = run(&s, &paper_params()).unwrap();
    assert_eq!(res.pruning.removed_particles(), 0);
    assert!(rel(res.coordination_number, s.coordination_number()) < 1e-15);
    assert!(res.coordination_number > 5.7 && res.coordination_number < 6.0);
    assert!(res.effective_modulus > 0.0);
}

/// Appends particles (radius R) and bonds to a specimen.
fn add(s: &mut Specimen, pts: &[(f64, f64)], bonds: &[[u32; 2]]) -> Vec<u32> {
    let first = s.len() as u32;
    for &(x, y) in pts {
        s.x.push(x);
        s.y.push(y);
        s.r.push(R);
        s.bottom.push(false);
        s.top.push(false);
    }
    for &[i, j] in bonds {
        s.bonds.push([i.min(j), i.max(j)]);
    }
    s.bonds.sort();
    (first..first + pts.len() as u32).collect()
}

#[test]
fn pruning_removes_floppy_parts_and_counts_them() {
    let base = hex(10, 11, R);
    let mut s = base.clone();
    let h3 = 3f64.sqrt() * R;
    let w = s.width;
    // last particle of even row 4 and of even row 6 (right side)
    let right = |s: &Specimen, row: usize| -> u32 {
        let y = R + row as f64 * h3;
        (0..s.len())
            .filter(|&i| (s.y[i] - y).abs() < 1e-12)
            .max_by(|&a, &b| s.x[a].total_cmp(&s.x[b]))
            .unwrap() as u32
    };
    let (a4, a6) = (right(&s, 4), right(&s, 6));
    let n0 = s.len() as u32;
    // dangling particle on row 4
    add(&mut s, &[(w + R, R + 4.0 * h3)], &[[a4, n0]]);
    // triangle hanging by one bond from row 6
    let y6 = R + 6.0 * h3;
    add(
        &mut s,
        &[(w + R, y6), (w + 3.0 * R, y6), (w + 2.0 * R, y6 + h3)],
        &[
            [a6, n0 + 1],
            [n0 + 1, n0 + 2],
            [n0 + 2, n0 + 3],
            [n0 + 1, n0 + 3],
        ],
    );
    // a rattler and a detached pair
    add(&mut s, &[(w + 10.0 * R, R)], &[]);
    add(
        &mut s,
        &[(w + 10.0 * R, 5.0 * R), (w + 12.0 * R, 5.0 * R)],
        &[[n0 + 5, n0 + 6]],
    );
    let res = run(&s, &paper_params()).unwrap();
    let c = res.pruning;
    assert_eq!(c.rattlers, 1);
    assert_eq!((c.detached_clusters, c.detached_particles), (1, 2));
    assert_eq!(c.dangling, 1);
    assert_eq!((c.hanging_clusters, c.hanging_particles), (1, 3));
    assert_eq!(c.removed_particles(), 7);
    assert_eq!(c.removed_bonds, 6);
    assert_eq!(res.kept.iter().filter(|&&k| !k).count(), 7);
    assert!(res.kept[..base.len()].iter().all(|&k| k));
    // the survivors are exactly the lattice: same energy
    let plain = run(&base, &paper_params()).unwrap();
    assert!(rel(res.strain_energy, plain.strain_energy) < 1e-12);
    assert!(rel(res.coordination_number, base.coordination_number()) < 1e-15);
}

/// Two bottom disks b1, b2 (fixed) and two top disks p1, p2, bonds b1–p1,
/// p1–p2, p2–b2: a four-bar linkage (positions in units of R).
fn four_bar(p2: (f64, f64)) -> Specimen {
    let pts = [(0.0, 0.0), (4.0, 0.0), (0.0, 2.0), p2];
    Specimen {
        width: 5.0 * R,
        height: 4.0 * R,
        x: pts.iter().map(|p| p.0 * R).collect(),
        y: pts.iter().map(|p| p.1 * R + R).collect(),
        r: vec![R; 4],
        bonds: vec![[0, 2], [1, 3], [2, 3]],
        bottom: vec![true, true, false, false],
        top: vec![false, false, true, true],
    }
}

#[test]
fn loaded_mechanism_is_an_error_unloaded_is_reported() {
    let fixed = ElasticParams {
        bottom: Bottom::Fixed,
        remove_mechanisms: false,
        ..paper_params()
    };
    // inclined coupler: the linkage's motion has a vertical component at p2
    let err = run(&four_bar((3.0, 3.0)), &fixed).unwrap_err();
    assert!(matches!(err, ElasticError::Singular { .. }), "{err:?}");
    // removing the mechanism leaves nothing standing
    let removal = ElasticParams {
        remove_mechanisms: true,
        ..fixed
    };
    let err = run(&four_bar((3.0, 3.0)), &removal).unwrap_err();
    assert!(
        matches!(
            err,
            ElasticError::NoTopParticles | ElasticError::NoBottomParticles
        ),
        "{err:?}"
    );
    let err = run(
        &four_bar((3.0, 3.0)),
        &ElasticParams {
            solver: Solver::Relaxation {
                force_tolerance: 1e-9,
                max_steps: 20_000,
            },
            ..fixed
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            ElasticError::NotConverged { .. } | ElasticError::Singular { .. }
        ),
        "{err:?}"
    );
    // rectangle: the sway mode is horizontal, unloaded by the vertical load
    let ok = run(&four_bar((4.0, 2.0)), &fixed).unwrap();
    assert!(ok.pruning.zero_modes >= 1);
    assert!(rel(ok.external_work, ok.strain_energy) < 1e-9);
    // square lattice: counter-rotating gear mode, harmless
    let sq = run(&square(20, 20, R), &paper_params()).unwrap();
    assert!(sq.pruning.zero_modes >= 1);
    assert!(sq.residual < 1e-12);
    assert!(rel(sq.external_work, sq.strain_energy) < 1e-9);
}

#[test]
fn zero_shear_stiffness_pins_every_rotation() {
    let s = hex(10, 11, R);
    let res = run(&s, &explicit(1e7, 0.0)).unwrap();
    assert_eq!(res.pruning.zero_modes, s.len());
    assert!(rel(res.external_work, res.strain_energy) < 1e-9);
}

#[test]
fn bad_input_names_the_parameter() {
    let s = hex(6, 7, R);
    let name = |p: ElasticParams| match run(&s, &p) {
        Err(ElasticError::BadParameter { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        name(ElasticParams {
            e: 0.0,
            ..paper_params()
        }),
        "E"
    );
    assert_eq!(
        name(ElasticParams {
            e: f64::NAN,
            ..paper_params()
        }),
        "E"
    );
    assert_eq!(
        name(ElasticParams {
            nu: 0.5,
            ..paper_params()
        }),
        "nu"
    );
    assert_eq!(
        name(ElasticParams {
            nu: -1.0,
            ..paper_params()
        }),
        "nu"
    );
    assert_eq!(
        name(ElasticParams {
            alpha: 0.0,
            ..paper_params()
        }),
        "alpha"
    );
    assert_eq!(
        name(ElasticParams {
            pressure: f64::NAN,
            ..paper_params()
        }),
        "pressure"
    );
    let mut no_top = s.clone();
    no_top.top.iter_mut().for_each(|t| *t = false);
    assert_eq!(
        run(&no_top, &paper_params()),
        Err(ElasticError::NoTopParticles)
    );
    let mut no_bottom = s.clone();
    no_bottom.bottom.iter_mut().for_each(|t| *t = false);
    assert_eq!(
        run(&no_bottom, &paper_params()),
        Err(ElasticError::NoBottomParticles)
    );
}

#[test]
fn constraints_order_the_energies() {
    // load control: more constraint, less energy (minimum potential energy)
    let s = jittered(16, 17, 21);
    let e = |load, bottom| {
        run(
            &s,
            &ElasticParams {
                load,
                bottom,
                ..paper_params()
            },
        )
        .unwrap()
    };
    let tr = e(Load::Traction, Bottom::Roller);
    let tf = e(Load::Traction, Bottom::Fixed);
    let pr = e(Load::Platen, Bottom::Roller);
    assert!(tf.strain_energy < tr.strain_energy);
    assert!(pr.strain_energy < tr.strain_energy);
    // the platen moves the top as one
    let top: Vec<usize> = (0..s.len()).filter(|&i| s.top[i]).collect();
    let u0 = pr.uy[top[0]];
    assert!(top.iter().all(|&i| pr.uy[i] == u0));
    assert_eq!(pr.plate_uy, Some(u0));
    // traction: total applied force σ W t, so ½ f·u = ½ σ W t δ̄_w
    assert!(tr.top_displacement > 0.0);
}

#[test]
fn bit_identical_for_any_thread_count() {
    let s = jittered(30, 31, 13);
    let go = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&s, &paper_params()).unwrap())
    };
    let (a, b) = (go(1), go(2));
    assert_eq!(a.strain_energy.to_bits(), b.strain_energy.to_bits());
    assert!(a
        .ux
        .iter()
        .zip(&b.ux)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn power_law_fit_recovers_exact_data() {
    let nc: Vec<f64> = (0..12).map(|k| 3.9 + 0.2 * k as f64).collect();
    let lp: Vec<f64> = nc.iter().map(|n| 9.13 * n.powf(-2.54)).collect();
    for fit in [fit_log(&nc, &lp).unwrap(), fit_nonlinear(&nc, &lp).unwrap()] {
        assert!(rel(fit.a, 9.13) < 1e-10, "{fit:?}");
        assert!(rel(fit.b, 2.54) < 1e-10, "{fit:?}");
        assert!((fit.r - 1.0).abs() < 1e-12, "{fit:?}");
        assert!(fit.se_a < 1e-8 && fit.se_b < 1e-8);
    }
    let law = AlphaLaw::from_fit(&fit_log(&nc, &lp).unwrap(), 0.151);
    assert!(rel(law.c, 9.13 / 0.151) < 1e-10);
    let n1 = law.nc_at_alpha_1().unwrap();
    assert!(rel(law.alpha(n1), 1.0) < 1e-12);
    assert!((n1 - 5.03).abs() < 0.01, "N_c(α = 1) = {n1}"); // paper: ≈ 5
}

#[test]
fn power_law_fit_with_scatter() {
    let mut g = Rng(5);
    let nc: Vec<f64> = (0..30).map(|k| 4.0 + 0.07 * k as f64).collect();
    let lp: Vec<f64> = nc
        .iter()
        .map(|n| 9.13 * n.powf(-2.54) * (1.0 + 0.05 * (g.next() - 0.5)))
        .collect();
    let l = fit_log(&nc, &lp).unwrap();
    let nl = fit_nonlinear(&nc, &lp).unwrap();
    for f in [l, nl] {
        assert!(f.r < 1.0 && f.r > 0.9, "{f:?}");
        assert!(
            f.se_b > 0.0 && (f.b - 2.54).abs() < 5.0 * f.se_b + 0.05,
            "{f:?}"
        );
    }
    // the direct fit minimises the linear-space residual
    let ssr = |a: f64, b: f64| -> f64 {
        nc.iter()
            .zip(&lp)
            .map(|(n, y)| (y - a * n.powf(-b)).powi(2))
            .sum()
    };
    assert!(ssr(nl.a, nl.b) <= ssr(l.a, l.b));
    assert!(matches!(
        fit_log(&[1.0, 2.0], &[1.0, 2.0]),
        Err(FitError::TooFewPoints { .. })
    ));
    assert!(matches!(
        fit_log(&[1.0, 2.0, -3.0], &[1.0, 2.0, 3.0]),
        Err(FitError::NonPositive { index: 2 })
    ));
}

#[test]
fn leave_one_out_ranks_the_laws() {
    // exact α = 60 N_c^(−2.5) exp(0.4 p): only a law using polydispersity holds
    let mut g = Rng(17);
    let rows: Vec<Descriptors> = (0..20)
        .map(|_| {
            let nc = 4.5 + 1.5 * g.next();
            Descriptors {
                nc,
                bulk_nc: nc * (1.02 + 0.03 * g.next()),
                polydispersity: 0.5 * g.next(),
                boundary_fraction: 0.2 * g.next(),
            }
        })
        .collect();
    let alpha: Vec<f64> = rows
        .iter()
        .map(|d| 60.0 * d.nc.powf(-2.5) * (0.4 * d.polydispersity).exp())
        .collect();
    let table = compare(&CANDIDATES, &rows, &alpha);
    assert_eq!(table.len(), CANDIDATES.len());
    let by = |c: Candidate| table.iter().find(|r| r.candidate == c).unwrap();
    let poly = by(Candidate::LogLinear(Second::Polydispersity));
    assert!(poly.worst < 1e-10, "{poly:?}");
    let paper = by(Candidate::PaperNc);
    assert!(paper.worst > 1e-2 && paper.median > 1e-3, "{paper:?}");
    assert!(paper.median <= paper.worst);
    assert_eq!(
        best(&table).unwrap().candidate,
        Candidate::LogLinear(Second::Polydispersity)
    );
    // the fitted law reproduces the generating coefficients
    let law = fit_law(Candidate::LogLinear(Second::Polydispersity), &rows, &alpha).unwrap();
    assert!(
        (law.coef[0] - 60f64.ln()).abs() < 1e-9
            && (law.coef[1] + 2.5).abs() < 1e-9
            && (law.coef[2] - 0.4).abs() < 1e-9
    );
}

#[test]
fn boundary_semantics_and_load_total() {
    let s = jittered(14, 15, 31);
    let bottom: Vec<usize> = (0..s.len()).filter(|&i| s.bottom[i]).collect();
    let left = *bottom
        .iter()
        .min_by(|&&a, &&b| s.x[a].total_cmp(&s.x[b]))
        .unwrap();
    let roller = run(&s, &paper_params()).unwrap();
    assert!(bottom.iter().all(|&i| roller.uy[i] == 0.0));
    assert_eq!(roller.ux[left], 0.0);
    assert!(bottom
        .iter()
        .filter(|&&i| i != left)
        .all(|&i| roller.ux[i] != 0.0));
    assert!(bottom.iter().all(|&i| roller.theta[i] != 0.0));
    let fixed = run(
        &s,
        &ElasticParams {
            bottom: Bottom::Fixed,
            ..paper_params()
        },
    )
    .unwrap();
    assert!(bottom
        .iter()
        .all(|&i| fixed.ux[i] == 0.0 && fixed.uy[i] == 0.0 && fixed.theta[i] != 0.0));
    // vertical equilibrium: the bottom reactions balance σ W t exactly
    let p = paper_params();
    let total = p.pressure * s.width * roller.thickness;
    let mut reaction = 0.0;
    for (b, &[i, j]) in s.bonds.iter().enumerate() {
        let (i, j) = (i as usize, j as usize);
        let d = ((s.x[j] - s.x[i]), (s.y[j] - s.y[i]));
        let l = d.0.hypot(d.1);
        let (nx, ny) = (d.0 / l, d.1 / l);
        // bond force on the uy DOF of i and j (gradient of eq 2): ∓(fn ny + fs nx)
        let fy = roller.bond_fn[b] * ny + roller.bond_fs[b] * nx;
        if s.bottom[i] {
            reaction -= fy;
        }
        if s.bottom[j] {
            reaction += fy;
        }
    }
    // Σ over the bottom of (K u)_uy = the support reactions = σ W t
    assert!(
        rel(reaction, total) < 1e-10,
        "reaction {reaction} vs σWt {total}"
    );
}

#[test]
fn section_and_stiffness_conventions() {
    let s = hex(12, 13, R);
    let lp = |stiffness, section| {
        run(
            &s,
            &ElasticParams {
                stiffness,
                section,
                ..paper_params()
            },
        )
        .unwrap()
        .strain_energy
    };
    // slab: K ∝ t and load ∝ t, so the per-metre energy is independent of t
    let (s1, s2) = (
        lp(Stiffness::Eq6, Section::Slab { thickness: 1.0 }),
        lp(Stiffness::Eq6, Section::Slab { thickness: 0.25 }),
    );
    assert!(rel(s1, s2) < 1e-12);
    // equal disks: paper kn/t = π E / 4, slab kn/t = E → L_paper = (4/π) L_slab
    let pp = lp(Stiffness::Eq6, Section::Paper);
    assert!(rel(pp / s1, 4.0 / std::f64::consts::PI) < 1e-12);
    // eq 1 = eq 6 for equal disks; eq 5 as printed is twice as stiff
    assert!(rel(lp(Stiffness::Eq1, Section::Paper), pp) < 1e-12);
    assert!(rel(lp(Stiffness::Eq5, Section::Paper), pp / 2.0) < 1e-12);
}

/// Bond-diluted networks: loaded mechanisms beyond the topological pruning
/// are removed (or reported as singular with `remove_mechanisms: false`).
#[test]
fn diluted_networks_lose_their_mechanisms() {
    let (mut singular, mut removed) = (0, 0);
    for seed in 1..9u64 {
        let mut s = jittered(20, 21, seed);
        let mut g = Rng(seed * 7 + 1);
        s.bonds.retain(|_| g.next() > 0.35);
        let strict = ElasticParams {
            remove_mechanisms: false,
            ..paper_params()
        };
        match run(&s, &strict) {
            Ok(r) => assert!(r.residual < 1e-8),
            Err(ElasticError::Singular { .. }) => singular += 1,
            Err(e) => panic!("{e}"),
        }
        match run(&s, &paper_params()) {
            Ok(r) => {
                assert!(r.residual < 1e-8 && rel(r.external_work, r.strain_energy) < 1e-9);
                removed += r.pruning.mechanism_particles;
                let kept = r.kept.iter().filter(|&&k| k).count();
                assert_eq!(kept + r.pruning.removed_particles(), s.len());
            }
            Err(ElasticError::NoTopParticles) => {}
            Err(e) => panic!("{e}"),
        }
    }
    assert!(
        singular > 0 && removed > 0,
        "singular {singular}, removed {removed}"
    );
}

/// The elastic solve used to sit at 0 % until done: it now tells its
/// phases in order, the relaxation its steps as they grow, and observing
/// changes nothing in the result.
#[test]
fn run_observed_tells_the_phases_in_order_and_changes_nothing() {
    use super::phase::Phase;
    let s = jittered(12, 13, 5);
    let mut seen = Vec::new();
    let st = run_observed(&s, &paper_params(), &mut |p| seen.push(p)).unwrap();
    assert_eq!(
        seen,
        [
            Phase::Pruning { round: 0 },
            Phase::Assembling,
            Phase::Factorising,
            Phase::PostProcessing
        ]
    );
    assert_eq!(
        st.strain_energy,
        run(&s, &paper_params()).unwrap().strain_energy
    );
    let p = ElasticParams {
        solver: Solver::Relaxation {
            force_tolerance: 1e-9,
            max_steps: 200_000,
        },
        ..paper_params()
    };
    let mut seen = Vec::new();
    let dr = run_observed(&s, &p, &mut |p| seen.push(p)).unwrap();
    let steps: Vec<usize> = seen
        .iter()
        .filter_map(|p| match p {
            Phase::Relaxing { step, .. } => Some(*step),
            _ => None,
        })
        .collect();
    // every 100th step, none missing, up to the last
    assert!(
        steps.len() >= dr.steps / 100,
        "{steps:?}, {} steps",
        dr.steps
    );
    assert!(steps.iter().all(|k| k % 100 == 0 && *k <= dr.steps));
    assert!(steps.windows(2).all(|w| w[1] == w[0] + 100));
    assert!(
        steps.last().unwrap() + 100 > dr.steps,
        "{steps:?}, {} steps",
        dr.steps
    );
    assert_eq!(seen.last(), Some(&Phase::PostProcessing));
    assert!(seen
        .iter()
        .map(|p| p.ordinal())
        .collect::<Vec<_>>()
        .windows(2)
        .all(|w| w[0] <= w[1]));
    assert_eq!(dr.strain_energy, run(&s, &p).unwrap().strain_energy);
}
