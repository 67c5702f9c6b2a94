use super::*;
use crate::model::{Section, Specimen};

/// Hexagonal lattice (docs/method.md, section 1 geometry), optional deterministic jitter
/// of the centres (fraction of r); bonds where d ≤ (ri + rj)(1 + tol).
pub(crate) fn hex(nx: usize, ny: usize, r: f64, jitter: f64, tol: f64) -> Specimen {
    let s3 = 3f64.sqrt();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for j in 0..ny {
        let (cnt, x0) = if j % 2 == 0 {
            (nx, r)
        } else {
            (nx - 1, 2.0 * r)
        };
        for i in 0..cnt {
            x.push(x0 + 2.0 * r * i as f64 + jitter * r * rnd());
            y.push(r + j as f64 * s3 * r + jitter * r * rnd());
        }
    }
    let n = x.len();
    let rr = vec![r; n];
    let height = 2.0 * r + (ny - 1) as f64 * s3 * r;
    let width = 2.0 * r * nx as f64;
    let mut bonds = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d = ((x[j] - x[i]).powi(2) + (y[j] - y[i]).powi(2)).sqrt();
            if d <= (rr[i] + rr[j]) * (1.0 + tol) {
                bonds.push([i as u32, j as u32]);
            }
        }
    }
    let bottom = (0..n).map(|k| y[k] < 1.5 * r).collect();
    let top = (0..n).map(|k| y[k] > height - 1.5 * r).collect();
    Specimen {
        width,
        height,
        x,
        y,
        r: rr,
        bonds,
        bottom,
        top,
    }
}

fn unbreakable() -> Material {
    Material {
        tensile_strength: f64::INFINITY,
        cohesion: f64::INFINITY,
        ..Material::default()
    }
}

fn undamped(material: Material, safety: f64) -> EngineParams {
    EngineParams {
        material,
        damping: Damping {
            local: 0.0,
            viscous: 0.0,
        },
        time_step: TimeStep {
            safety,
            ..TimeStep::default()
        },
        ..EngineParams::default()
    }
}

#[test]
fn correction_test_vectors() {
    let m = [1.0, 2.0, 1.0];
    let inertia = [0.0; 3];
    let v0 = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];
    let ke = |v: &[[f64; 3]]| -> f64 {
        (0..3)
            .map(|k| 0.5 * m[k] * (v[k][0].powi(2) + v[k][1].powi(2)))
            .sum()
    };
    let mom = |v: &[[f64; 3]]| -> (f64, f64) {
        (0..3).fold((0.0, 0.0), |a, k| {
            (a.0 + m[k] * v[k][0], a.1 + m[k] * v[k][1])
        })
    };
    assert!((ke(&v0) - 2.125).abs() < 1e-15);
    for (l_r, ke_want, debt_want) in [
        (0.1, 2.025, 0.0),
        (-0.1, 2.225, 0.0),
        (10.0, 0.78125, 8.65625),
    ] {
        let mut v = v0;
        let out = rescale_group(&m, &inertia, &mut v, l_r, Some((0, 1, [1.0, 0.0])));
        assert!((ke(&v) - ke_want).abs() < 1e-12, "L_r {l_r}: KE {}", ke(&v));
        assert!((out.ke_after - ke_want).abs() < 1e-12);
        assert!((out.debt - debt_want).abs() < 1e-12, "debt {}", out.debt);
        let p = mom(&v);
        assert!(
            p.0.abs() < 1e-14 && (p.1 - 2.5).abs() < 1e-14,
            "momentum {p:?}"
        );
    }
    // group at rest, L_r < 0: opposite momenta along n
    let mut v = [[0.0; 3]; 3];
    let out = rescale_group(&m, &inertia, &mut v, -0.3, Some((0, 1, [0.6, 0.8])));
    assert!((out.ke_after - 0.3).abs() < 1e-14);
    let p = mom(&v);
    assert!(p.0.abs() < 1e-15 && p.1.abs() < 1e-15);
    let pm = (2.0 * 0.3 * 1.0 * 2.0 / 3.0f64).sqrt();
    assert!((v[0][0] + pm * 0.6).abs() < 1e-15 && (v[1][1] - pm * 0.8 / 2.0).abs() < 1e-15);
}

/// The engine's group excludes the prescribed particle and leaves it untouched.
#[test]
fn correction_in_engine_excludes_prescribed() {
    // chain 3 - 0 - 1 - 2 along x; particle 3 prescribed; masses from radii so
    // that m = [1, 2, 1, 4] × m0
    let r0 = 1e-3;
    let rs = [r0, r0 * 2f64.sqrt(), r0, 2.0 * r0];
    let x = [
        0.0,
        rs[0] + rs[1],
        rs[0] + 2.0 * rs[1] + rs[2],
        -(rs[0] + rs[3]),
    ];
    let spec = Specimen {
        width: 1.0,
        height: 1.0,
        x: x.to_vec(),
        y: vec![0.0; 4],
        r: rs.to_vec(),
        bonds: vec![[0, 1], [0, 3], [1, 2]],
        bottom: vec![false; 4],
        top: vec![false; 4],
    };
    let mat = Material {
        section: Section::Slab { thickness: 1.0 },
        ..unbreakable()
    };
    let mut e = Engine::new(&spec, &undamped(mat, 0.5)).unwrap();
    e.prescribe(3, FIX_X | FIX_Y | FIX_T, [0.0, -1.0, 0.0]);
    let g = e.correction_group(0, 1);
    assert_eq!(g, vec![0, 1, 2]);
    let m0 = e.mass[0];
    assert!((e.mass[1] / m0 - 2.0).abs() < 1e-12 && (e.mass[3] / m0 - 4.0).abs() < 1e-12);
}

#[test]
fn refuses_unstable_step_and_bad_safety() {
    let spec = hex(6, 5, 1e-3, 0.0, 1e-6);
    let p = undamped(unbreakable(), 0.5);
    let e = Engine::new(&spec, &p).unwrap();
    let crit = e.dt_crit;
    let mut q = p;
    q.time_step.dt = Some(1.01 * crit);
    let err = Engine::new(&spec, &q).unwrap_err();
    assert!(matches!(err, DemError::UnstableTimeStep { .. }), "{err}");
    assert!(err.to_string().contains("exceeds the critical step"));
    let mut q = p;
    q.time_step.safety = 1.0;
    match Engine::new(&spec, &q).unwrap_err() {
        DemError::InvalidParameter { name, .. } => assert_eq!(name, "safety"),
        other => panic!("{other}"),
    }
    // other bad inputs name their parameter
    for (m, name) in [
        (
            Material {
                tensile_strength: -1.0,
                ..Material::default()
            },
            "tensile_strength",
        ),
        (
            Material {
                friction_angle_deg: 95.0,
                ..Material::default()
            },
            "friction_angle_deg",
        ),
        (
            Material {
                density: f64::NAN,
                ..Material::default()
            },
            "density",
        ),
    ] {
        match Engine::new(&spec, &EngineParams { material: m, ..p }).unwrap_err() {
            DemError::InvalidParameter { name: got, .. } => assert_eq!(got, name),
            other => panic!("{other}"),
        }
    }
    let cp = CompressionParams {
        platen_velocity: 0.0,
        ..CompressionParams::default()
    };
    match run_compression(&spec, &cp, &mut |_| {}).unwrap_err() {
        DemError::InvalidParameter { name, .. } => assert_eq!(name, "platen_velocity"),
        other => panic!("{other}"),
    }
    // true critical step: 1.0×crit is stable (bound is conservative), 3× blows up and is caught
    let mut q = p;
    q.time_step.dt = Some(3.0 * crit);
    q.time_step.allow_unstable = true;
    let mut e = Engine::new(&spec, &q).unwrap();
    e.v[3] = [1.0, 0.5, 0.0];
    let mut res = Ok(());
    for _ in 0..20_000 {
        res = e.step(false);
        if res.is_err() {
            break;
        }
    }
    match res {
        Err(DemError::NonFinite { step, .. }) => assert!(step > 0),
        other => panic!("blow-up not detected: {other:?}"),
    }
}

#[test]
fn nan_detection_names_step_particle_quantity() {
    let spec = hex(6, 5, 1e-3, 0.0, 1e-6);
    let mut e = Engine::new(&spec, &undamped(unbreakable(), 0.5)).unwrap();
    for _ in 0..10 {
        e.step(false).unwrap();
    }
    e.v[7][0] = f64::NAN;
    let err = e.step(false).unwrap_err();
    assert_eq!(
        err,
        DemError::NonFinite {
            step: 10,
            particle: 7,
            quantity: "vx"
        }
    );
    assert_eq!(err.to_string(), "non-finite vx of particle 7 at step 10");
}

fn vibration(safety: f64, steps: usize) -> (f64, f64, f64) {
    let spec = hex(8, 7, 1e-3, 0.0, 1e-6);
    let mut e = Engine::new(&spec, &undamped(unbreakable(), safety)).unwrap();
    for p in 0..e.n {
        let s = (p as f64 * 0.7).sin();
        e.v[p] = [0.01 * s, 0.01 * (p as f64 * 1.3).cos(), 3.0 * s];
    }
    let mut en = Vec::with_capacity(steps);
    let mut exact = Vec::with_capacity(steps);
    for _ in 0..steps {
        e.step(true).unwrap();
        let l = e.ledger();
        en.push(l.elastic() + l.kinetic_mid);
        exact.push(l.elastic() + l.kinetic);
    }
    let k = steps / 10;
    let first = en[..k].iter().sum::<f64>() / k as f64;
    let last = en[steps - k..].iter().sum::<f64>() / k as f64;
    let mean = en.iter().sum::<f64>() / steps as f64;
    let sd = (en.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / steps as f64).sqrt();
    // the leapfrog energy K̃ + U of a linear network is conserved to round-off
    let e0 = exact[0];
    let worst = exact.iter().map(|e| (e - e0).abs()).fold(0.0, f64::max) / e0;
    assert!(worst < 1e-10, "leapfrog energy varies by {worst}");
    (first, last, sd / mean)
}

#[test]
fn undamped_vibration_no_drift_second_order() {
    let (f1, l1, s1) = vibration(0.5, 100_000);
    let drift = (l1 - f1).abs() / f1;
    eprintln!("drift {drift:.3e} fluct {s1:.3e}");
    assert!(drift < 1e-4, "drift {drift}");
    let (_, _, s2) = vibration(0.25, 200_000);
    let ratio = s1 / s2;
    eprintln!("fluctuation ratio dt/dt/2 = {ratio:.3}");
    assert!((3.5..4.5).contains(&ratio), "ratio {ratio}");
}

fn pair_engine(mat: Material) -> Engine {
    let r = 1e-3;
    let spec = Specimen {
        width: 1.0,
        height: 1.0,
        x: vec![0.0, 2.0 * r],
        y: vec![0.0, 0.0],
        r: vec![r, r],
        bonds: vec![[0, 1]],
        bottom: vec![false; 2],
        top: vec![false; 2],
    };
    let mut e = Engine::new(&spec, &undamped(mat, 0.5)).unwrap();
    e.prescribe(0, FIX_X | FIX_Y | FIX_T, [0.0; 3]);
    e
}

/// A stiffness changed after the engine was built acts in the bond pass:
/// the bench's stiffness-contrast case once scaled `bonds[b].kn` directly,
/// which the bond pass (reading its own per-field copy) never saw.
#[test]
fn a_bond_stiffened_through_the_engine_pulls_harder_in_the_bond_pass() {
    let mat = Material::default();
    let pull = |factor: f64| {
        let mut e = pair_engine(mat);
        let k = e.bonds()[0];
        e.set_bond_stiffness(0, factor * k.kn, factor * k.ks);
        assert_eq!(
            (e.bonds()[0].kn, e.bonds()[0].ks),
            (factor * k.kn, factor * k.ks)
        );
        // a stretch of 1e-3 of the tensile limit: far from breaking
        let un = 1e-3 * mat.tensile_strength * e.bond_area[0] / k.kn;
        e.u[1][0] = un;
        e.step(false).unwrap();
        // undamped, from rest: v = Δt F / m, F = −kn un along the bond
        (e.v[1][0], -e.dt * factor * k.kn * un / e.mass[1])
    };
    let (v1, by_hand1) = pull(1.0);
    let (v3, by_hand3) = pull(3.0);
    assert!(v1 < 0.0, "the stretched bond pulls particle 1 back: {v1}");
    assert!(
        (v3 / v1 - 3.0).abs() < 1e-12,
        "three times stiffer: {}",
        v3 / v1
    );
    for (v, h) in [(v1, by_hand1), (v3, by_hand3)] {
        assert!((v / h - 1.0).abs() < 1e-6, "{v} against {h} by hand");
    }
}

#[test]
fn pair_breaks_at_tensile_limit() {
    let mat = Material::default();
    let mut e = pair_engine(mat);
    let b = e.bonds[0];
    let ac = e.bond_area[0];
    // start just below the limit, then pull slowly
    e.u[1][0] = 0.999 * mat.tensile_strength * ac / b.kn;
    let v = 1e-6;
    e.prescribe(1, FIX_X | FIX_Y | FIX_T, [v, 0.0, 0.0]);
    let dsig = b.kn * v * e.dt / ac;
    while e.breaks.is_empty() {
        e.step(false).unwrap();
        assert!(e.step < 1_000_000);
    }
    let ev = e.breaks[0];
    assert_eq!(ev.mode, BreakMode::Tension);
    assert!(ev.sigma > mat.tensile_strength && ev.sigma - dsig <= mat.tensile_strength);
    let rel = (ev.sigma - mat.tensile_strength) / mat.tensile_strength;
    eprintln!(
        "tension: break at σ/σt − 1 = {rel:.2e} (increment {:.2e})",
        dsig / mat.tensile_strength
    );
    assert!(rel < 1e-5);
    // energy released = ½ kn un² (per metre of thickness)
    let un = ev.sigma * ac / b.kn;
    assert!((ev.e_spring - 0.5 * b.kn * un * un / e.thickness).abs() < 1e-9 * ev.e_spring);
    assert!((ev.e_released - ev.e_spring).abs() < 1e-15);
    // after breaking: no force, the separating pair has no contact force
    e.step(false).unwrap();
    assert_eq!(e.group_fy, [0.0; 3]);
}

#[test]
fn pair_breaks_at_mohr_coulomb_limit() {
    let mat = Material::default();
    let mut e = pair_engine(mat);
    let b = e.bonds[0];
    let ac = e.bond_area[0];
    // compressive normal stress 4 MPa, then shear at constant rate
    let sig_n = 4e6;
    e.u[1][0] = -sig_n * ac / b.kn;
    let limit0 = mat.cohesion + sig_n * e.tan_phi;
    e.u[1][1] = 0.999 * limit0 * ac / b.ks;
    let v = 1e-6;
    e.prescribe(1, FIX_X | FIX_Y | FIX_T, [0.0, v, 0.0]);
    let dtau = b.ks * v * e.dt / ac;
    while e.breaks.is_empty() {
        e.step(false).unwrap();
        assert!(e.step < 1_000_000);
    }
    let ev = e.breaks[0];
    assert_eq!(ev.mode, BreakMode::Shear);
    let limit = mat.cohesion + (-ev.sigma) * e.tan_phi;
    assert!((-ev.sigma - sig_n).abs() < 1e-6 * sig_n);
    assert!(
        ev.tau > limit && ev.tau - dtau <= limit,
        "tau {} limit {limit}",
        ev.tau
    );
    let rel = (ev.tau - limit) / limit;
    eprintln!("shear: break at τ/τ_MC − 1 = {rel:.2e}");
    assert!(rel < 1e-5);
    // the compressive normal spring survives as a contact: only the shear energy is released
    let us = ev.tau * ac / b.ks;
    // (to the contact's geometric nonlinearity, ≈ uy²/(2 d0) in the normal gap)
    assert!((ev.e_released - 0.5 * b.ks * us * us / e.thickness).abs() < 1e-3 * ev.e_released);
    assert_eq!(e.contacts.len(), 1);
    // keep sliding, faster: friction caps the shear force at μ Fn
    e.prescribe(1, FIX_X | FIX_Y | FIX_T, [0.0, 0.01, 0.0]);
    for _ in 0..200 {
        e.step(false).unwrap();
    }
    let c = e.contacts[0];
    let (p0, p1) = (e.position(0), e.position(1));
    let d = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
    let cap = e.tan_phi * c.kn * (c.d_ref - d);
    assert!((cap / (e.tan_phi * sig_n * ac) - 1.0).abs() < 0.01);
    // (fs is from the last step's configuration, cap from the current one)
    assert!(
        (c.fs.abs() - cap).abs() < 1e-4 * cap,
        "fs {} cap {cap}",
        c.fs
    );
}

fn hex_modulus(kn: f64, ks: f64, t: f64) -> f64 {
    2.0 * 3f64.sqrt() * kn * (kn + ks) / ((3.0 * kn + ks) * t)
}

/// Quasi-static compression of an unbreakable hex lattice vs the infinite-lattice
/// closed form (docs/method.md, section 1). Strain is platen displacement / H while the
/// lattice spans the row centres, (ny − 1)√3 r; stress is F / (W t) while the
/// lattice's mean row width is (nx − ½) 2r. With those two geometric factors
/// the remaining error is the free-edge softening, ≈ 0.5/nx (−1.8 % at nx 30,
/// −0.9 % at 60, −0.4 % at 120).
#[test]
fn hex_compression_modulus_matches_closed_form() {
    let (nx, ny, r) = (60, 31, 0.5e-3);
    let spec = hex(nx, ny, r, 0.0, 1e-6);
    let cp = CompressionParams {
        engine: EngineParams {
            material: unbreakable(),
            ..EngineParams::default()
        },
        platen_velocity: 0.005,
        ramp_time: Some(1e-4),
        max_strain: 1e-4,
        output_interval: 20,
        ..CompressionParams::default()
    };
    let res = run_compression(&spec, &cp, &mut |_| {}).unwrap();
    let s = res.summary;
    let e = Engine::new(&spec, &cp.engine).unwrap();
    let (kn, ks) = (e.bonds[0].kn, e.bonds[0].ks);
    let want = hex_modulus(kn, ks, e.thickness);
    let gauge = (ny - 1) as f64 * 3f64.sqrt() * r / spec.height * nx as f64 / (nx as f64 - 0.5);
    let tan = s.tangent_modulus * gauge;
    let sec = s.secant_modulus * gauge;
    let load = s.youngs_modulus * gauge;
    let (et, es, el) = (
        (tan - want) / want,
        (sec - want) / want,
        (load - want) / want,
    );
    // ν* = (kn − ks)/(3kn + ks) of the infinite lattice.
    let nu_want = (kn - ks) / (3.0 * kn + ks);
    let en = s.poisson_ratio / nu_want - 1.0;
    eprintln!(
        "hex modulus: E* {want:.4e}, tangent {tan:.4e} ({et:+.3e}), secant {sec:.4e} ({es:+.3e}), \
         loading {load:.4e} ({el:+.3e}); ν {:.4} vs ν* {nu_want:.4} ({en:+.3e}); \
         steps {}, dt {:.3e} (crit {:.3e}), loading/transit {:.1}, search ran {}",
        s.poisson_ratio, s.steps, s.dt, s.dt_critical, s.loading_over_transit, s.contact_search_ran
    );
    assert!(!s.contact_search_ran && s.contact_rebuilds == 0);
    assert!(et.abs() < 0.015, "tangent error {et}");
    assert!(es.abs() < 0.015, "secant error {es}");
    assert!(el.abs() < 0.015, "loading modulus error {el}");
    assert!(en.abs() < 0.05, "Poisson's ratio error {en}");
    // elastic run: the ledger closes tightly (no breakage)
    assert!(
        s.ledger_closure.abs() < 1e-3,
        "closure {}",
        s.ledger_closure
    );
}

fn small_failure_params(gf: Option<f64>) -> CompressionParams {
    CompressionParams {
        engine: EngineParams {
            material: Material {
                fracture_energy: gf,
                ..Material::default()
            },
            ..EngineParams::default()
        },
        platen_velocity: 0.02,
        max_strain: 5e-3,
        output_interval: 10,
        snapshot_strains: vec![1e-4],
        ..CompressionParams::default()
    }
}

#[test]
fn ledger_closes_through_failure() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    for gf in [None, Some(5.0)] {
        let res = run_compression(&spec, &small_failure_params(gf), &mut |_| {}).unwrap();
        let s = res.summary;
        let l = res.series.last().unwrap().ledger;
        eprintln!(
            "gf {gf:?}: stop {:?} steps {} peak {:.3e} Pa at {:.3e}, D {:.4}, breaks {}, closure last {:.2e} max {:.2e}, \
             W {:.3e} U {:.3e} K {:.3e} damp {:.3e} frac {:.3e} fric {:.3e} debt {:.3e}, rebuilds {}",
            s.stop_reason, s.steps, s.peak_stress, s.peak_strain, s.fracture_degree, s.breaks,
            s.ledger_closure, s.ledger_closure_max, l.external_work, l.elastic(), l.kinetic, l.damping,
            l.fracture(), l.friction, l.unpaid_debt, s.contact_rebuilds
        );
        assert_eq!(s.stop_reason, StopReason::PostPeakDrop);
        assert!(s.breaks > 10 && s.contact_search_ran);
        assert!(
            s.ledger_closure_max < 0.01,
            "closure {}",
            s.ledger_closure_max
        );
        assert_eq!(res.snapshots.len(), 1);
    }
}

#[test]
fn deterministic_across_thread_counts() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    let p = small_failure_params(Some(5.0));
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run_compression(&spec, &p, &mut |_| {}).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.series.len(), b.series.len());
    assert_eq!(a.breaks, b.breaks);
    for (x, y) in a.series.iter().zip(&b.series) {
        assert_eq!(x.axial_stress.to_bits(), y.axial_stress.to_bits());
        assert_eq!(x.ledger.kinetic.to_bits(), y.ledger.kinetic.to_bits());
        assert_eq!(x.ledger.closure.to_bits(), y.ledger.closure.to_bits());
    }
    assert_eq!(a.snapshots, b.snapshots);
}

/// With a linear (unbreakable) network the leapfrog ledger is exact for both
/// damping models: the closure is round-off.
#[test]
fn ledger_exact_for_damped_elastic_network() {
    let spec = hex(8, 7, 1e-3, 0.02, 0.03);
    let mut p = undamped(unbreakable(), 0.5);
    p.damping = Damping {
        local: 0.3,
        viscous: 2e4,
    };
    let mut e = Engine::new(&spec, &p).unwrap();
    for q in 0..e.n {
        e.v[q] = [
            0.01 * (q as f64).sin(),
            0.01 * (q as f64 * 0.3).cos(),
            5.0 * (q as f64 * 0.9).sin(),
        ];
    }
    e.prescribe(0, FIX_X | FIX_Y, [0.0, -0.01, 0.0]);
    let mut worst: f64 = 0.0;
    for k in 0..20_000 {
        e.step(k % 100 == 0).unwrap();
        worst = worst.max(e.ledger().closure.abs());
    }
    let l = e.ledger();
    eprintln!(
        "damped elastic ledger: worst closure {worst:.2e}, damping {:.3e} of input {:.3e}",
        l.damping,
        l.initial + l.external_work
    );
    assert!(l.damping > 0.5 * (l.initial + l.external_work));
    assert!(worst < 1e-9, "closure {worst}");
    // mass scaling raises the critical step by √factor
    let mut q = p;
    q.time_step.mass_scaling = 4.0;
    let e4 = Engine::new(&spec, &q).unwrap();
    assert!((e4.dt_crit / e.dt_crit - 2.0).abs() < 1e-12);
}

// ---- the softening bond law (method section 2.4) ----

use super::engine::{softening_force, BondRt, SoftEvent};

fn softening(gf: f64) -> Material {
    Material {
        fracture_energy: Some(gf),
        bond_law: BondLaw::Softening,
        ..Material::default()
    }
}

/// What driving the pure law along a path gave.
struct Drive {
    /// Trapezoid work Σ ½ (F_k + F_{k+1})·Δu (J).
    work: f64,
    /// Booked damage dissipation (J).
    damage: f64,
    /// Booked slider (friction) dissipation (J).
    friction: f64,
    /// Events other than `None`, in order.
    events: Vec<SoftEvent>,
    /// (un, us, f_n, f_s) along the path, up to and including the break.
    rows: Vec<(f64, f64, f64, f64)>,
    state: SoftState,
}

/// Drive the pure law along `path` (un, us) from a fresh state, up to and
/// including the break (force 0).
fn drive_law(
    b: &BondRt,
    ac_gf: f64,
    tan_phi: f64,
    path: impl Iterator<Item = (f64, f64)>,
) -> Drive {
    let mut s = SoftState::new(ac_gf);
    let (mut work, mut damage, mut friction) = (0.0, 0.0, 0.0);
    let mut events = Vec::new();
    let mut rows: Vec<(f64, f64, f64, f64)> = Vec::new();
    for (un, us) in path {
        let r = softening_force(b, &mut s, un, us, tan_phi);
        if let Some(&(un0, us0, fn0, fs0)) = rows.last() {
            work += 0.5 * (fn0 + r.f_n) * (un - un0) + 0.5 * (fs0 + r.f_s) * (us - us0);
        }
        damage += r.dissipated;
        friction += r.friction;
        rows.push((un, us, r.f_n, r.f_s));
        if r.event != SoftEvent::None {
            events.push(r.event);
        }
        if matches!(r.event, SoftEvent::Softened | SoftEvent::SnapBack) {
            break;
        }
    }
    Drive {
        work,
        damage,
        friction,
        events,
        rows,
        state: s,
    }
}

/// Particle 1 of a pair (particle 0 fixed) moved at constant velocity `vel`
/// from `u_start` with every DOF prescribed until its bond breaks.
fn pull_pair(mat: Material, u_start: [f64; 3], vel: [f64; 3]) -> Engine {
    let mut e = pair_engine(mat);
    e.u[1] = u_start;
    e.prescribe(1, FIX_X | FIX_Y | FIX_T, vel);
    while e.breaks.is_empty() {
        e.step(e.step.is_multiple_of(1000)).unwrap();
        assert!(e.step < 2_000_000, "no break");
    }
    // the ledger at the break step
    e.step(true).unwrap();
    e
}

#[test]
fn softening_bond_dissipates_ac_gf_in_pure_tension() {
    let gf = 5.0;
    let mat = softening(gf);
    let e = pair_engine(mat);
    let (b, ac, tan_phi) = (e.bonds[0], e.bond_area[0], e.tan_phi);
    let ac_gf = ac * gf;
    let u_t = b.fn_max / b.kn;
    let u_f = 2.0 * gf / mat.tensile_strength;
    // the pure law: elastic to just past the envelope, then fine increments
    // with an unload–reload cycle (into compression) halfway
    let du = 1e-4 * u_t;
    let u_on = u_t * (1.0 + 1e-9);
    let mid = 0.5 * (u_on + u_f);
    let mut path = vec![(0.0, 0.0), (0.5 * u_t, 0.0), (u_on, 0.0)];
    let mut x = u_on;
    while x < mid {
        x += du;
        path.push((x, 0.0));
    }
    let turn = x;
    while x > -u_t {
        x -= du;
        path.push((x, 0.0));
    }
    while x < turn {
        x += du;
        path.push((x, 0.0));
    }
    while x < 1.1 * u_f {
        x += du;
        path.push((x, 0.0));
    }
    let Drive {
        work,
        damage: diss,
        events: evs,
        rows,
        state: s,
        friction,
    } = drive_law(&b, ac_gf, tan_phi, path.into_iter());
    assert_eq!(friction, 0.0, "no slider in tension");
    assert_eq!(evs, vec![SoftEvent::Onset, SoftEvent::Softened]);
    assert_eq!(s.mode, BreakMode::Tension);
    let (ew, ed) = (work / ac_gf - 1.0, diss / ac_gf - 1.0);
    // zero-force opening κ_f u0 = 2 a_c G_f / F_peak with F_peak = σ_t a_c (1 + 1e-9)
    let f_peak = b.kn * u_on;
    let u_zero = 2.0 * ac_gf / f_peak;
    let u_break = rows.last().unwrap().0;
    eprintln!(
        "pure law, tension: κ_f {:.3}, work/(a_c G_f) − 1 = {ew:.2e}, dissipation/(a_c G_f) − 1 = {ed:.2e}, \
         zero-force opening/(2 G_f/σ_t) − 1 = {:.2e}, break at {:.2e} u_f past it",
        s.kappa_f,
        u_zero / u_f - 1.0,
        (u_break - u_zero) / u_f
    );
    assert!(s.kappa_f > 2.0, "κ_f {}", s.kappa_f);
    assert!(
        ew.abs() < 1e-6 && ed.abs() < 1e-6,
        "work {ew:e} dissipation {ed:e}"
    );
    assert!((u_zero / u_f - 1.0).abs() < 1e-8);
    assert!(u_break >= u_zero && u_break - u_zero <= du * (1.0 + 1e-9));
    // linear softening on the envelope, the damaged secant on unloading, the
    // undamaged spring in compression; no dissipation off the envelope
    let mut umax = 0.0f64;
    let mut sec = 1.0;
    for &(un, _, f_n, _) in &rows[..rows.len() - 1] {
        if un > umax {
            umax = un;
            if un > u_on {
                let want = f_peak * (u_zero - un) / (u_zero - u_on);
                assert!(
                    (f_n - want).abs() < 1e-9 * f_peak,
                    "un {un:e}: {f_n} vs {want}"
                );
                sec = f_n / (b.kn * un);
            }
        } else if un > 0.0 {
            assert!(
                (f_n - sec * b.kn * un).abs() < 1e-9 * f_peak,
                "unloading {un:e}"
            );
        } else {
            assert_eq!(f_n, b.kn * un);
        }
    }

    // the engine: quasi-static prescribed opening, the ledger's softening term
    let v_dt = (u_f - u_t) / 500_000.0;
    let dt = e.dt;
    let eng = pull_pair(mat, [0.999 * u_t, 0.0, 0.0], [v_dt / dt, 0.0, 0.0]);
    let l = eng.ledger();
    let want = ac_gf / eng.thickness;
    let err = l.fracture_softening / want - 1.0;
    let ev = eng.breaks[0];
    eprintln!(
        "engine, tension: fracture_softening {:.6e} J/m vs a_c G_f/t {want:.6e} ({err:+.2e}), \
         released {:.2e}, closure {:.2e}, opening at break/u_f − 1 = {:.2e}, steps {}",
        l.fracture_softening,
        l.fracture_released,
        l.closure,
        eng.u[1][0] / u_f - 1.0,
        ev.step
    );
    assert!(err.abs() < 1e-6, "dissipation error {err:e}");
    assert!(l.fracture_released.abs() < 1e-12 * want);
    assert!((l.fracture() - l.fracture_softening).abs() < 1e-12 * want);
    assert!(l.closure.abs() < 1e-9, "closure {:e}", l.closure);
    assert_eq!((eng.softening_bonds, eng.snap_back_bonds), (1, 0));
    assert_eq!(eng.breaks.len(), 1);
    assert_eq!(ev.mode, BreakMode::Tension);
    assert_eq!(ev.residual, None);
    assert_eq!((ev.sigma, ev.tau, ev.e_spring), (0.0, 0.0, 0.0));
    assert!(eng.bond_broken[0] && eng.intact == 0);
    assert!((eng.u[1][0] / u_f - 1.0).abs() < 1e-4);
}

#[test]
fn softening_bond_dissipates_ac_gf_in_pure_shear() {
    let gf = 5.0;
    let mat = softening(gf);
    let e = pair_engine(mat);
    let (b, ac, tan_phi) = (e.bonds[0], e.bond_area[0], e.tan_phi);
    let ac_gf = ac * gf;
    let u_c = b.coh / b.ks;
    let u_f = 2.0 * gf / mat.cohesion;
    let du = 1e-4 * u_c;
    // pure shear (un = 0), both signs of us
    for sign in [1.0, -1.0] {
        let u_on = u_c * (1.0 + 1e-9);
        let n = ((1.1 * u_f - u_on) / du) as usize;
        let path = [(0.0, 0.0), (0.0, sign * u_on)]
            .into_iter()
            .chain((1..=n).map(|k| (0.0, sign * (u_on + k as f64 * du))));
        let Drive {
            work,
            damage: diss,
            events: evs,
            rows,
            state: s,
            friction,
        } = drive_law(&b, ac_gf, tan_phi, path);
        assert_eq!(friction, 0.0, "no slider without compression");
        assert_eq!(evs, vec![SoftEvent::Onset, SoftEvent::Softened]);
        assert_eq!(s.mode, BreakMode::Shear);
        assert!(rows.iter().all(|r| r.2 == 0.0));
        let (ew, ed) = (work / ac_gf - 1.0, diss / ac_gf - 1.0);
        let u_zero = 2.0 * ac_gf / (b.ks * u_on);
        eprintln!(
            "pure law, shear {sign:+}: κ_f {:.3}, work/(a_c G_f) − 1 = {ew:.2e}, dissipation/(a_c G_f) − 1 = {ed:.2e}, \
             zero-force slip/(2 G_f/c) − 1 = {:.2e}",
            s.kappa_f,
            u_zero / u_f - 1.0
        );
        assert!(
            ew.abs() < 1e-6 && ed.abs() < 1e-6,
            "work {ew:e} dissipation {ed:e}"
        );
        assert!((u_zero / u_f - 1.0).abs() < 1e-8);
    }
    // shear under a held compression: the normal force stays kn un, friction
    // raises the onset (and E_el), the dissipation is still a_c G_f
    let sig_n = 4e6;
    let un = -sig_n * ac / b.kn;
    let u_mc = (b.coh - b.kn * un * tan_phi) / b.ks;
    let n = (2.0 * ac_gf / (b.ks * u_mc) / du * 1.1) as usize;
    let path =
        std::iter::once((un, 0.0)).chain((0..=n).map(|k| (un, 0.999 * u_mc + k as f64 * du)));
    let Drive {
        damage: diss,
        events: evs,
        rows,
        state: s,
        friction,
        ..
    } = drive_law(&b, ac_gf, tan_phi, path);
    assert!(friction > 0.0, "the slider slips under compression");
    assert_eq!(evs, vec![SoftEvent::Onset, SoftEvent::Softened]);
    assert_eq!(s.mode, BreakMode::Shear);
    assert!(rows[..rows.len() - 1].iter().all(|r| r.2 == b.kn * un));
    let ed = diss / ac_gf - 1.0;
    eprintln!(
        "pure law, shear at σ_n = 4 MPa: κ_f {:.3}, dissipation − 1 = {ed:.2e}",
        s.kappa_f
    );
    assert!(ed.abs() < 1e-6, "dissipation {ed:e}");

    // the engine: quasi-static prescribed slip with rotations held
    let v_dt = (u_f - u_c) / 500_000.0;
    let dt = e.dt;
    let eng = pull_pair(mat, [0.0, 0.999 * u_c, 0.0], [0.0, v_dt / dt, 0.0]);
    let l = eng.ledger();
    let want = ac_gf / eng.thickness;
    let err = l.fracture_softening / want - 1.0;
    let ev = eng.breaks[0];
    eprintln!(
        "engine, shear: fracture_softening {:.6e} J/m vs a_c G_f/t {want:.6e} ({err:+.2e}), \
         closure {:.2e}, slip at break/u_f − 1 = {:.2e}, steps {}",
        l.fracture_softening,
        l.closure,
        eng.u[1][1] / u_f - 1.0,
        ev.step
    );
    assert!(err.abs() < 1e-6, "dissipation error {err:e}");
    assert!(l.closure.abs() < 1e-9, "closure {:e}", l.closure);
    assert_eq!((eng.softening_bonds, eng.snap_back_bonds), (1, 0));
    assert_eq!(ev.mode, BreakMode::Shear);
    assert_eq!(ev.residual, None);
    assert!((eng.u[1][1] / u_f - 1.0).abs() < 1e-4);
}

/// Friction on the softening contact (method section 2.4): a bond sheared
/// under a held compression turns its cohesion into Coulomb friction on the
/// damaged area. The damage line stays a_c G_f, the slider's dissipation is
/// booked as friction, the work balance closes to round-off, and at full
/// softening the shear force is the Coulomb force tan φ |f_n| that the
/// contact inherits.
#[test]
fn softening_bond_under_compression_keeps_coulomb_friction() {
    let gf = 5.0;
    let mat = softening(gf);
    let e = pair_engine(mat);
    let (b, ac, tan_phi) = (e.bonds[0], e.bond_area[0], e.tan_phi);
    let ac_gf = ac * gf;
    let sig_n = 4e6;
    let un = -sig_n * ac / b.kn;
    let f_coulomb = tan_phi * b.kn * un.abs();
    let u_mc = (b.coh - b.kn * un * tan_phi) / b.ks;
    let du = 1e-4 * u_mc;
    let n = (2.0 * ac_gf / (b.ks * u_mc) / du * 1.1) as usize;
    let path: Vec<(f64, f64)> = std::iter::once((un, 0.0))
        .chain((0..=n).map(|k| (un, 0.999 * u_mc + k as f64 * du)))
        .collect();
    let d = drive_law(&b, ac_gf, tan_phi, path.iter().copied());
    assert_eq!(d.events, vec![SoftEvent::Onset, SoftEvent::Softened]);
    let ed = d.damage / ac_gf - 1.0;
    // the last intact evaluation: D close to 1, f_s close to the Coulomb force
    let last = d.rows[d.rows.len() - 2];
    let residual = last.3 / f_coulomb - 1.0;
    eprintln!(
        "shear at σ_n = 4 MPa with friction: damage/(a_c G_f) − 1 = {ed:.2e}, \
         slider dissipation {:.3e} J ({:.3} a_c G_f), last shear force/(tan φ |f_n|) − 1 = {residual:.2e}, \
         slider force handed on {:.4e} N vs tan φ |f_n| {f_coulomb:.4e} N",
        d.friction,
        d.friction / ac_gf,
        d.state.friction_force
    );
    assert!(ed.abs() < 1e-6, "damage dissipation {ed:e}");
    assert!(d.friction > 0.0);
    assert!(residual.abs() < 2e-3, "residual shear force {residual:e}");
    assert!((d.state.friction_force / f_coulomb - 1.0).abs() < 1e-9);
    // the shear force never exceeds the intact envelope (by more than the
    // increment that crossed it at onset)
    let envelope = b.coh - b.kn * un * tan_phi;
    assert!(d.rows.iter().all(|r| r.3 <= envelope + 1.001 * b.ks * du));

    // work balance to round-off on the part of the path before the break:
    // W = damage + friction + U_end − U_start, U = ½ kn un² + ½ (1 − D) ks us² + F²/(2 D ks)
    let cut = path.len() * 2 / 5;
    let h = drive_law(&b, ac_gf, tan_phi, path[..cut].iter().copied());
    let (us_end, s) = (path[cut - 1].1, h.state);
    let u_end =
        0.5 * b.kn * un * un + 0.5 * s.secant * b.ks * us_end * us_end + s.slider_energy(b.ks);
    let u_start = 0.5 * b.kn * un * un;
    let closure = (h.work - h.damage - h.friction - (u_end - u_start)) / ac_gf;
    eprintln!(
        "halfway: D = {:.3}, work {:.4e} J, damage {:.4e} J, friction {:.4e} J, closure {closure:.1e} a_c G_f",
        1.0 - s.secant,
        h.work,
        h.damage,
        h.friction
    );
    assert!(
        s.secant > 0.0 && s.secant < 1.0,
        "secant {} κ {} κ_f {} events {:?}",
        s.secant,
        s.kappa,
        s.kappa_f,
        h.events
    );
    assert!(closure.abs() < 1e-9, "closure {closure:e}");

    // the engine: slip under a held compression; the ledger closes through
    // the transition and the contact starts from the slider's force
    let v_dt = 2.0 * ac_gf / (b.ks * u_mc) / 500_000.0;
    let dt = e.dt;
    let eng = pull_pair(mat, [un, 0.999 * u_mc, 0.0], [0.0, v_dt / dt, 0.0]);
    let l = eng.ledger();
    let want = ac_gf / eng.thickness;
    let err = l.fracture_softening / want - 1.0;
    let fs = eng.contacts.iter().map(|c| c.fs).fold(0.0, f64::max);
    eprintln!(
        "engine, shear under compression: fracture_softening/(a_c G_f) − 1 = {err:+.2e}, friction {:.3e} J/m, \
         contact shear force {fs:.4e} N (tan φ |f_n| {f_coulomb:.4e}), closure {:.2e}",
        l.friction,
        l.closure
    );
    assert!(err.abs() < 1e-6, "dissipation error {err:e}");
    assert!(l.friction > 0.0);
    // a sliding compressed contact closes to ~1e-6, not round-off: its normal
    // force follows the geometric distance, the bond's the linearised strain
    // (a brittle bond on this path: 3.5e-6); the slider adds nothing to it
    assert!(l.closure.abs() < 2e-6, "closure {:e}", l.closure);
    // the same geometry sets the contact's |f_n| 0.3 % below the bond's
    assert!(
        (fs / f_coulomb - 1.0).abs() < 5e-3,
        "contact shear force {fs}"
    );
}

#[test]
fn bond_below_snap_back_falls_back_to_brittle_and_is_counted() {
    let probe = pair_engine(Material::default());
    let (b, ac) = (probe.bonds[0], probe.bond_area[0]);
    let u_t = b.fn_max / b.kn;
    // G_f at which a_c G_f equals E_el at the tensile limit
    let gf_snap = 0.5 * b.fn_max * u_t / ac;
    let v = 1e-6;
    let start = [0.999 * u_t, 0.0, 0.0];
    let brittle = pull_pair(Material::default(), start, [v, 0.0, 0.0]);
    let snap = pull_pair(softening(0.5 * gf_snap), start, [v, 0.0, 0.0]);
    let (eb, es) = (brittle.breaks[0], snap.breaks[0]);
    eprintln!(
        "snap-back: G_f {:.3} J/m² (limit {gf_snap:.3}): break step {} (brittle {}), released {:.4e} J/m",
        0.5 * gf_snap,
        es.step,
        eb.step,
        es.e_released
    );
    assert_eq!((snap.snap_back_bonds, snap.softening_bonds), (1, 0));
    assert_eq!(es, eb);
    assert_eq!(snap.ledger().fracture_softening, 0.0);
    assert_eq!(
        snap.ledger().fracture_released.to_bits(),
        brittle.ledger().fracture_released.to_bits()
    );
    // above the limit the same bond softens instead
    let soft = pull_pair(softening(2.0 * gf_snap), start, [v * 10.0, 0.0, 0.0]);
    assert_eq!((soft.snap_back_bonds, soft.softening_bonds), (0, 1));
    assert!(soft.breaks[0].step > 2 * eb.step);
}

#[test]
fn softening_law_requires_positive_fracture_energy() {
    for gf in [None, Some(0.0), Some(-1.0), Some(f64::INFINITY)] {
        let m = Material {
            fracture_energy: gf,
            bond_law: BondLaw::Softening,
            ..Material::default()
        };
        match m.validate() {
            Err(DemError::InvalidParameter { name, .. }) => assert_eq!(name, "fracture_energy"),
            other => panic!("G_f {gf:?}: {other:?}"),
        }
    }
    assert!(softening(1e-3).validate().is_ok());
    assert_eq!(Material::default().bond_law, BondLaw::Brittle);
}

fn softening_failure_params(gf: f64) -> CompressionParams {
    CompressionParams {
        engine: EngineParams {
            material: softening(gf),
            ..EngineParams::default()
        },
        platen_velocity: 0.01,
        ramp_time: None,
        max_strain: 1e-2,
        output_interval: 10,
        ..CompressionParams::default()
    }
}

#[test]
fn ledger_closes_through_softening_and_failure() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    let res = run_compression(&spec, &softening_failure_params(1.0), &mut |_| {}).unwrap();
    let s = res.summary;
    let l = res.series.last().unwrap().ledger;
    let worst = res
        .series
        .iter()
        .map(|r| r.ledger.closure.abs())
        .fold(0.0, f64::max);
    eprintln!(
        "softening compression: stop {:?} steps {} peak {:.3e} Pa at {:.3e}, breaks {}, closure last {:.2e} max {:.2e}, \
         W {:.3e} U {:.3e} K {:.3e} damp {:.3e} frac {:.3e} (softening {:.3e}, released {:.3e}) fric {:.3e}",
        s.stop_reason, s.steps, s.peak_stress, s.peak_strain, s.breaks, s.ledger_closure, worst,
        l.external_work, l.elastic(), l.kinetic, l.damping, l.fracture(), l.fracture_softening,
        l.fracture_released, l.friction
    );
    assert_eq!(s.stop_reason, StopReason::PostPeakDrop);
    assert!(s.breaks > 10);
    assert!(l.fracture_softening > 0.0 && l.fracture_correction == 0.0);
    assert!(worst < 0.01, "closure {worst}");
}

#[test]
fn softening_is_bit_identical_across_thread_counts() {
    // > BOND_CHUNK bonds and > PART_CHUNK particles: several chunks per pass
    let spec = hex(30, 41, 0.5e-3, 0.05, 0.03);
    assert!(spec.bonds.len() > 3 * 1024 && spec.len() > 2 * 512);
    let mut p = softening_failure_params(1.0);
    p.max_strain = 1.5e-3;
    p.output_interval = 50;
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run_compression(&spec, &p, &mut |_| {}).unwrap())
    };
    let (a, b) = (run(1), run(2));
    let l = a.series.last().unwrap().ledger;
    eprintln!(
        "softening determinism: {} rows, {} breaks, fracture_softening {:.3e}",
        a.series.len(),
        a.breaks.len(),
        l.fracture_softening
    );
    assert!(l.fracture_softening > 0.0);
    assert_eq!(a.series.len(), b.series.len());
    assert_eq!(a.breaks, b.breaks);
    for (x, y) in a.series.iter().zip(&b.series) {
        assert_eq!(x.axial_stress.to_bits(), y.axial_stress.to_bits());
        assert_eq!(x.ledger.kinetic.to_bits(), y.ledger.kinetic.to_bits());
        assert_eq!(
            x.ledger.fracture_softening.to_bits(),
            y.ledger.fracture_softening.to_bits()
        );
        assert_eq!(x.ledger.closure.to_bits(), y.ledger.closure.to_bits());
    }
}

/// Non-proportional loading (method section 2.4): onset in tension, then the
/// opening is held and the bond sheared to full softening. Damage grows only
/// on the energy-norm loading surface, so the dissipation is still a_c G_f;
/// the peak shear force is set by the onset energy, not by c a_c.
#[test]
fn softening_dissipation_is_ac_gf_on_a_mode_changing_path() {
    let gf = 5.0;
    let e = pair_engine(softening(gf));
    let (b, ac, tan_phi) = (e.bonds[0], e.bond_area[0], e.tan_phi);
    let ac_gf = ac * gf;
    let u_t = b.fn_max / b.kn;
    let du = 1e-4 * u_t;
    let u_on = u_t * (1.0 + 1e-9);
    let u_hold = 3.0 * u_t;
    let mut path = vec![(0.0, 0.0), (u_on, 0.0)];
    let mut x = u_on;
    while x < u_hold {
        x += du;
        path.push((x, 0.0));
    }
    // full softening at e = κ_f e0 = 2 a_c G_f / e0
    let e0 = b.kn.sqrt() * u_on;
    let e_f = 2.0 * ac_gf / e0;
    let us_f = ((e_f * e_f - b.kn * x * x) / b.ks).sqrt();
    let n = (1.1 * us_f / du) as usize;
    path.extend((1..=n).map(|k| (x, k as f64 * du)));
    let Drive {
        work,
        damage: diss,
        events: evs,
        rows,
        state: s,
        friction,
    } = drive_law(&b, ac_gf, tan_phi, path.into_iter());
    assert_eq!(friction, 0.0, "no slider in tension");
    assert_eq!(evs, vec![SoftEvent::Onset, SoftEvent::Softened]);
    assert_eq!(s.mode, BreakMode::Tension);
    let fs_peak = rows.iter().map(|r| r.3).fold(0.0, f64::max);
    let (ew, ed) = (work / ac_gf - 1.0, diss / ac_gf - 1.0);
    eprintln!(
        "tension → shear: work/(a_c G_f) − 1 = {ew:.2e}, dissipation/(a_c G_f) − 1 = {ed:.2e}, \
         peak shear force / (c a_c) = {:.3}",
        fs_peak / b.coh
    );
    assert!(
        ew.abs() < 1e-6 && ed.abs() < 1e-6,
        "work {ew:e} dissipation {ed:e}"
    );
    assert!((work - diss).abs() < 1e-9 * ac_gf);
    assert!(fs_peak < 0.9 * b.coh);
}

/// The progress fraction follows the criterion that ends the run: the strain
/// limit before the peak, the stress drop towards `stop_drop × peak` after
/// it (whichever is further), 1 at the end.
#[test]
fn progress_fraction_follows_the_stop_criterion_not_only_the_strain_limit() {
    use super::RunProgress;
    let mut r = RunProgress {
        strain: 2e-4,
        max_strain: 1e-2,
        stress: 10e6,
        peak: 10e6,
        past_peak: false,
        stop_drop: 0.7,
        done: false,
    };
    assert!((r.fraction() - 0.02).abs() < 1e-12);
    // past the peak at 85 % of it: half-way from the peak to the 70 % stop
    r.past_peak = true;
    r.stress = 8.5e6;
    assert!((r.fraction() - 0.5).abs() < 1e-12, "{}", r.fraction());
    // the strain limit wins when it is nearer
    r.strain = 0.9e-2;
    assert!((r.fraction() - 0.9).abs() < 1e-12);
    r.done = true;
    assert_eq!(r.fraction(), 1.0);
}

// ---- shared-prefix restarts (src/dem/restart.rs) ----

/// Every f64 of a result as bits, so that NaN compares and −0 ≠ +0.
fn result_bits(r: &CompressionResult) -> (Vec<u64>, String) {
    let mut bits = Vec::new();
    for x in &r.series {
        bits.push(x.step);
        for v in [
            x.time,
            x.axial_strain,
            x.axial_stress,
            x.d_total,
            x.d_tension,
            x.d_shear,
            x.lateral_strain,
            x.platen_displacement,
            x.boundary_force,
        ] {
            bits.push(v.to_bits());
        }
        let l = x.ledger;
        for v in [
            l.initial,
            l.external_work,
            l.elastic_bonds,
            l.elastic_contacts,
            l.kinetic,
            l.kinetic_mid,
            l.damping,
            l.fracture_released,
            l.fracture_correction,
            l.fracture_softening,
            l.friction,
            l.unpaid_debt,
            l.closure,
        ] {
            bits.push(v.to_bits());
        }
    }
    // the summary less its wall times and rates
    let mut s = r.summary;
    s.wall_time_s = 0.0;
    s.bond_steps_per_s = 0.0;
    s.pass_time = [0.0; 4];
    (bits, format!("{:?} {:?}", r.breaks, s))
}

/// The uninterrupted run at `gf`, and the run resumed at `gf` from a
/// checkpoint taken at another G_f.
fn resumed_and_uninterrupted(
    spec: &Specimen,
    at: &CompressionParams,
    other: &CompressionParams,
) -> (CompressionResult, CompressionResult, super::Checkpoint) {
    let whole = run_compression(spec, at, &mut |_| {}).unwrap();
    let (ck, _) = super::run_to_divergence(spec, other, None, &mut |_| {}).unwrap();
    let resumed = super::resume_compression(spec, at, &ck, &mut |_| {}).unwrap();
    (whole, resumed, ck)
}

#[test]
fn a_run_resumed_from_another_gfs_checkpoint_equals_the_uninterrupted_run_bit_for_bit() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    let cases = [
        (
            "softening",
            softening_failure_params(1.0),
            softening_failure_params(7.0),
        ),
        (
            "brittle + correction",
            no_snapshots(small_failure_params(Some(5.0))),
            no_snapshots(small_failure_params(Some(0.5))),
        ),
    ];
    for (name, at, other) in cases {
        let (whole, resumed, ck) = resumed_and_uninterrupted(&spec, &at, &other);
        let super::PrefixEnd::Onset { step } = ck.end else {
            panic!("{name}: the prefix ended without an onset")
        };
        eprintln!(
            "{name}: checkpoint at step {} of {} (onset in step {step}), {} contacts, {} rows",
            ck.engine.step,
            whole.summary.steps,
            ck.engine.contacts.len(),
            ck.series.len()
        );
        // the checkpoint saves a real share of the run, not step 0
        assert!(
            ck.engine.step > whole.summary.steps / 5,
            "{name}: checkpoint at step {}",
            ck.engine.step
        );
        assert!(step >= ck.engine.step && step < ck.engine.step + at.output_interval);
        assert!(
            whole.summary.breaks > 10,
            "{name}: the run must break bonds"
        );
        assert_eq!(result_bits(&whole), result_bits(&resumed), "{name}");
    }
}

#[test]
fn a_tension_run_resumed_with_a_later_strain_limit_equals_the_uninterrupted_run() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    let mut at = softening_failure_params(2.0);
    at.direction = super::LoadDirection::Tension;
    at.max_strain = 4e-3;
    let mut other = softening_failure_params(0.3);
    other.direction = super::LoadDirection::Tension;
    other.max_strain = 2e-3;
    other.stop_drop = 0.3;
    let (whole, resumed, ck) = resumed_and_uninterrupted(&spec, &at, &other);
    assert!(matches!(ck.end, super::PrefixEnd::Onset { .. }));
    assert_eq!(result_bits(&whole), result_bits(&resumed));
}

#[test]
fn a_run_of_stronger_bonds_resumed_from_a_weaker_runs_checkpoint_equals_the_uninterrupted_run() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    let at = no_snapshots(small_failure_params(Some(5.0)));
    let mut weaker = at.clone();
    weaker.engine.material.tensile_strength *= 0.8;
    weaker.engine.material.cohesion *= 0.6;
    let (whole, resumed, ck) = resumed_and_uninterrupted(&spec, &at, &weaker);
    assert!(ck.engine.step > whole.summary.steps / 5);
    assert_eq!(result_bits(&whole), result_bits(&resumed));
    // a checkpoint of the stronger bonds taken from the weaker one's equals
    // the one taken from step 0
    let (direct, _) = super::run_to_divergence(&spec, &at, None, &mut |_| {}).unwrap();
    let (chained, _) = super::run_to_divergence(&spec, &at, Some(&ck), &mut |_| {}).unwrap();
    assert!(direct.engine.step > ck.engine.step);
    assert_eq!(format!("{direct:?}"), format!("{chained:?}"));
}

#[test]
fn a_checkpoint_is_refused_by_a_run_with_another_time_step_or_an_earlier_strain_limit() {
    let spec = hex(12, 21, 0.5e-3, 0.05, 0.03);
    let p = softening_failure_params(1.0);
    let (ck, _) = super::run_to_divergence(&spec, &p, None, &mut |_| {}).unwrap();
    let mut q = p.clone();
    q.engine.time_step.safety *= 0.9;
    let e = super::resume_compression(&spec, &q, &ck, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("time step"), "{e}");
    let mut q = p.clone();
    q.max_strain = 0.5 * ck.driver.displacement / spec.height;
    let e = super::resume_compression(&spec, &q, &ck, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("max_strain"), "{e}");
    let mut q = p.clone();
    q.output_interval = 7;
    let e = super::resume_compression(&spec, &q, &ck, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("output_interval"), "{e}");
}

fn no_snapshots(mut p: CompressionParams) -> CompressionParams {
    p.snapshot_strains.clear();
    p
}

/// A contact that comes apart leaves no force behind. The engine clears the
/// contact forces only after a step in which some contact pressed (a step
/// whose contacts are all apart neither clears nor adds them), so a pair
/// pushed apart by its contact must move on at exactly the speed it had
/// when it lost touch, and, undamped, with the contact's energy ½ kn δ² as
/// kinetic energy (leapfrog: to a fraction of a per cent).
#[test]
fn a_contact_that_separates_leaves_no_force_behind() {
    let r = 1e-3;
    let delta = 1e-6;
    // 0 and 1 unbonded, overlapping by δ; 2 and 3 a bonded pair far away,
    // which gives the engine a bond to take its time step from
    let spec = Specimen {
        width: 1.0,
        height: 1.0,
        x: vec![0.0, 2.0 * r - delta, 0.5, 0.5 + 2.0 * r],
        y: vec![0.0; 4],
        r: vec![r; 4],
        bonds: vec![[2, 3]],
        bottom: vec![false; 4],
        top: vec![false; 4],
    };
    let mut params = undamped(unbreakable(), 0.2);
    params.contact.search = ContactSearch::Always;
    let mut e = Engine::new(&spec, &params).unwrap();
    e.prescribe(0, FIX_X | FIX_Y | FIX_T, [0.0; 3]);
    let mut apart_at = None;
    for _ in 0..20_000 {
        e.step(false).unwrap();
        let d = e.position(1)[0] - e.position(0)[0];
        if apart_at.is_none() && d > 2.0 * r {
            let contact = e.contacts.iter().find(|c| (c.i, c.j) == (0, 1));
            apart_at = Some((e.step, e.v[1][0], contact.expect("listed").kn));
        }
        if e.step > 2_000 + apart_at.map_or(u64::MAX - 2_000, |a| a.0) {
            break;
        }
    }
    let (step, v_apart, kn) = apart_at.expect("the contact pushes the pair apart");
    assert!(e.step > step + 1_000, "ran on after the separation");
    assert_eq!(
        e.v[1][0].to_bits(),
        v_apart.to_bits(),
        "no force after the separation: {} against {v_apart}",
        e.v[1][0]
    );
    assert_eq!((e.v[1][1], e.v[1][2]), (0.0, 0.0));
    let (kinetic, stored) = (
        0.5 * e.mass[1] * v_apart * v_apart,
        0.5 * kn * delta * delta,
    );
    assert!(
        (kinetic / stored - 1.0).abs() < 5e-3,
        "kinetic {kinetic:e} J against the contact's ½ kn δ² = {stored:e} J"
    );
}
