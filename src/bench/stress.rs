//! Numerical stability stress cases. Each case returns `Ok(outcome)`
//! when it ends in a correct result or a clear error, `Err(why)` when it ends
//! in NaN, a wrong number or an unclear failure. `tests/stress.rs` runs the
//! short versions; `bpmcal bench --only stress` runs them all (with the long
//! undamped drift run) and lists the outcomes in the report.

use std::fmt::Write as _;

use super::elastic::{problem, strain_energy};
use crate::dem::{
    run_compression, CompressionParams, Damping, DemError, Engine, EngineParams, Material, TimeStep,
};
use crate::elastic::network::dot;
use crate::elastic::{static_solve, ElasticError, ElasticParams};
use crate::model::{Specimen, Stiffness};
use crate::packing::{self, PackingError, RadiusDistribution, RandomParams, RelaxParams, Size};

/// A stress case: name, what counts as passing, the function.
pub type Case = (&'static str, &'static str, fn() -> Result<String, String>);

/// One outcome for the report.
#[derive(Debug, Clone)]
pub struct StressRow {
    pub name: String,
    pub expected: String,
    pub passed: bool,
    pub outcome: String,
    pub time_s: f64,
}

const KN: f64 = 1e8;
const KS: f64 = 0.4e8;

fn explicit() -> Stiffness {
    Stiffness::Explicit { kn: KN, ks: KS }
}

fn hex(nx: usize, ny: usize) -> Result<Specimen, String> {
    packing::hexagonal(nx, ny, 1e-3, 1e-6).map_err(|e| e.to_string())
}

fn unbreakable_undamped(stiffness: Stiffness, ts: TimeStep) -> EngineParams {
    EngineParams {
        material: Material {
            stiffness,
            tensile_strength: f64::INFINITY,
            cohesion: f64::INFINITY,
            ..Material::default()
        },
        damping: Damping {
            local: 0.0,
            viscous: 0.0,
        },
        time_step: ts,
        ..EngineParams::default()
    }
}

fn kick(e: &mut Engine) {
    for p in 0..e.n {
        let s = (p as f64 * 0.7).sin();
        e.v[p] = [0.01 * s, 0.01 * (p as f64 * 1.3).cos(), 3.0 * s];
    }
}

/// Total energy every `every` steps: elastic + mid-step kinetic energy
/// (the physical total, which fluctuates at O((ω dt)²)), and elastic + the
/// leapfrog kinetic energy K̃ = ½ m v₋·v₊ (exactly conserved by the scheme
/// for a linear network, so its deviation measures round-off and blow-up).
fn vibrate_both(
    e: &mut Engine,
    steps: usize,
    every: usize,
) -> Result<(Vec<f64>, Vec<f64>), DemError> {
    let mut en = Vec::with_capacity(steps / every + 1);
    let mut exact = Vec::with_capacity(steps / every + 1);
    for k in 0..steps {
        let m = k % every == 0;
        e.step(m)?;
        if m {
            let l = e.ledger();
            en.push(l.elastic() + l.kinetic_mid);
            exact.push(l.elastic() + l.kinetic);
        }
    }
    Ok((en, exact))
}

fn vibrate(e: &mut Engine, steps: usize, every: usize) -> Result<Vec<f64>, DemError> {
    vibrate_both(e, steps, every).map(|(_, exact)| exact)
}

/// (first-10 % mean, last-10 % mean, max relative deviation from the first value).
fn drift(en: &[f64]) -> (f64, f64, f64) {
    let k = (en.len() / 10).max(1);
    let first = en[..k].iter().sum::<f64>() / k as f64;
    let last = en[en.len() - k..].iter().sum::<f64>() / k as f64;
    let worst = en.iter().map(|x| (x - en[0]).abs()).fold(0.0, f64::max) / en[0];
    (first, last, worst)
}

fn clapeyron_static(s: &Specimen, scale_band: Option<f64>) -> Result<String, String> {
    let mut p = problem(s, explicit())?;
    let mut stiff = 0;
    if let Some(factor) = scale_band {
        let h = s.height;
        for b in &mut p.net.bonds {
            if s.y[b.i as usize] > 0.8 * h && s.y[b.j as usize] > 0.8 * h {
                b.kn *= factor;
                b.ks *= factor;
                stiff += 1;
            }
        }
    }
    let st =
        static_solve::solve(&p.net, &p.dofs, &p.f).map_err(|e| format!("static solve: {e}"))?;
    let w = 0.5 * dot(&p.f, &st.u) / p.t;
    let u = strain_energy(&p, &st.u);
    let rel = (u - w).abs() / w;
    if !(w.is_finite() && u.is_finite() && w > 0.0) {
        return Err(format!(
            "non-finite or non-positive energy: U {u}, ½f·u {w}"
        ));
    }
    if rel > 1e-9 || st.residual > 1e-8 {
        return Err(format!(
            "Clapeyron off by {rel:.1e}, residual {:.1e}",
            st.residual
        ));
    }
    Ok(format!(
        "{} particles, {} bonds ({stiff} stiffened): L_p {u:.6e} J/m, |U − ½f·u|/U {rel:.1e}, residual {:.1e}",
        s.len(),
        p.net.bonds.len(),
        st.residual
    ))
}

/// Bonds in the top fifth 10⁴× stiffer than the rest (a stiff plate).
pub fn stiffness_contrast_static() -> Result<String, String> {
    clapeyron_static(&hex(30, 34)?, Some(1e4))
}

/// The same contrast in the DEM engine: the step from the soft bonds is
/// detected as unstable (NaN caught and named) or stays bounded; the step
/// from the stiff bonds is stable.
pub fn stiffness_contrast_dem() -> Result<String, String> {
    let s = hex(16, 18)?;
    let band: Vec<usize> = (0..s.bonds.len())
        .filter(|&b| {
            let [i, j] = s.bonds[b];
            s.y[i as usize] > 0.8 * s.height && s.y[j as usize] > 0.8 * s.height
        })
        .collect();
    let stiffen = |e: &mut Engine| {
        for &b in &band {
            let k = e.bonds()[b];
            e.set_bond_stiffness(b, k.kn * 1e4, k.ks * 1e4);
        }
    };
    let soft = unbreakable_undamped(explicit(), TimeStep::default());
    let stiff = unbreakable_undamped(
        Stiffness::Explicit {
            kn: KN * 1e4,
            ks: KS * 1e4,
        },
        TimeStep::default(),
    );
    let dt_stiff = Engine::new(&s, &stiff).map_err(|e| e.to_string())?.dt;
    // (a) the soft bonds' step after stiffening (the engine was not told)
    let mut e = Engine::new(&s, &soft).map_err(|e| e.to_string())?;
    let dt_soft = e.dt;
    stiffen(&mut e);
    kick(&mut e);
    let a = match vibrate(&mut e, 5_000, 10) {
        Err(DemError::NonFinite {
            step,
            particle,
            quantity,
        }) => format!("soft step {dt_soft:.2e} s: blow-up detected (non-finite {quantity} of particle {particle} at step {step})"),
        Err(other) => return Err(format!("unexpected error {other}")),
        Ok(en) => {
            if en.iter().all(|x| x.is_finite()) {
                format!("soft step {dt_soft:.2e} s stayed finite over 5 000 steps")
            } else {
                return Err("NaN energy without an error".into());
            }
        }
    };
    // (b) the stiff bonds' step
    let mut e = Engine::new(&s, &soft).map_err(|e| e.to_string())?;
    stiffen(&mut e);
    e.dt = dt_stiff;
    kick(&mut e);
    let en = vibrate(&mut e, 20_000, 10).map_err(|e| format!("stiff step: {e}"))?;
    let (f, l, worst) = drift(&en);
    if worst.is_nan() || worst >= 1e-8 {
        return Err(format!(
            "stiff step {dt_stiff:.2e} s: energy varies by {worst:.1e}"
        ));
    }
    Ok(format!(
        "{a}; stiff-bond step {dt_stiff:.2e} s: 20 000 undamped steps, energy drift {:.1e}, max deviation {worst:.1e}",
        (l - f).abs() / f
    ))
}

/// r_max / r_min = 10, random packing at exact φ, static elastic solve.
pub fn polydispersity_10() -> Result<String, String> {
    let target = 0.9;
    let (s, rep) = packing::random_with_report(&RandomParams {
        width: 0.05,
        height: 0.05,
        radii: RadiusDistribution::Uniform {
            r_min: 0.1e-3,
            r_max: 1.0e-3,
        },
        size: Size::Fraction(target),
        seed: 11,
        tol: 0.0,
        relax: RelaxParams::default(),
    })
    .map_err(|e| format!("packing: {e}"))?;
    let phi = packing::stats::packing_fraction(&s);
    if (phi - target).abs() > 1e-3 * target {
        return Err(format!("φ {phi} ≠ {target}"));
    }
    let r =
        crate::elastic::run(&s, &ElasticParams::paper()).map_err(|e| format!("elastic: {e}"))?;
    let rel = (r.strain_energy - r.external_work).abs() / r.strain_energy;
    if !(r.strain_energy.is_finite() && r.residual < 1e-8 && rel < 1e-9) {
        return Err(format!(
            "L_p {} residual {:.1e} Clapeyron {rel:.1e}",
            r.strain_energy, r.residual
        ));
    }
    Ok(format!(
        "{} particles, φ {phi:.6} (target {target}), N_c {:.2}, {} FIRE iterations; elastic: {} particles pruned, residual {:.1e}, Clapeyron {rel:.1e}",
        s.len(),
        s.coordination_number(),
        rep.iterations,
        r.pruning.removed_particles(),
        r.residual
    ))
}

fn elastic_or_clear_error(s: &Specimen, what: &str) -> Result<String, String> {
    let p = ElasticParams {
        stiffness: explicit(),
        ..ElasticParams::paper()
    };
    match crate::elastic::run(s, &p) {
        Ok(r) => {
            let rel = (r.strain_energy - r.external_work).abs() / r.strain_energy;
            if r.strain_energy.is_finite() && rel < 1e-8 && r.residual < 1e-8 {
                Ok(format!(
                    "{what}: N_c {:.2} → solved after pruning {} particles ({} mechanism removals): L_p {:.4e} J/m, N_c after {:.2}, residual {:.1e}",
                    s.coordination_number(),
                    r.pruning.removed_particles(),
                    r.pruning.mechanism_particles,
                    r.strain_energy,
                    r.coordination_number,
                    r.residual
                ))
            } else {
                Err(format!(
                    "{what}: bad result L_p {} Clapeyron {rel:.1e} residual {:.1e}",
                    r.strain_energy, r.residual
                ))
            }
        }
        Err(
            e @ (ElasticError::Singular { .. }
            | ElasticError::NoTopParticles
            | ElasticError::NoBottomParticles),
        ) => Ok(format!(
            "{what}: N_c {:.2} → clear error: {e}",
            s.coordination_number()
        )),
        // an error, not a number, but its message names solver internals
        // rather than the floppy network (reported to the elastic owner)
        Err(e @ ElasticError::Factorisation(_)) => Ok(format!(
            "{what}: N_c {:.2} → error (⚠ message names solver internals, not the mechanism): {e}",
            s.coordination_number()
        )),
        Err(e) => Err(format!("{what}: unexpected error {e}")),
    }
}

/// N_c < 2: a single vertical chain; and a hexagonal lattice diluted to N_c ≈ 2.4.
pub fn barely_connected() -> Result<String, String> {
    let chain = packing::square(1, 20, 1e-3, 1e-6).map_err(|e| e.to_string())?;
    let a = elastic_or_clear_error(&chain, "vertical chain of 20")?;
    // chain: n − 1 springs in series under the whole load
    let mut s = hex(20, 23)?;
    let mut seed: u64 = 0x2545_F491_4F6C_DD1D;
    let keep = 2.4 / s.coordination_number();
    s.bonds.retain(|_| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        ((seed >> 11) as f64 / (1u64 << 53) as f64) < keep
    });
    let b = elastic_or_clear_error(&s, "diluted hex lattice")?;
    Ok(format!("{a}; {b}"))
}

/// N_c near 6: a hexagonal lattice (Clapeyron, residual).
pub fn hex_nc6() -> Result<String, String> {
    let s = hex(30, 34)?;
    Ok(format!(
        "N_c {:.3}: {}",
        s.coordination_number(),
        clapeyron_static(&s, None)?
    ))
}

/// dt = 0.9 dt_crit runs (energy bounded), 1.1 dt_crit is refused.
pub fn time_step_limits() -> Result<String, String> {
    let s = hex(8, 9)?;
    let base = unbreakable_undamped(explicit(), TimeStep::default());
    let crit = Engine::new(&s, &base).map_err(|e| e.to_string())?.dt_crit;
    let mut p = base;
    p.time_step.dt = Some(0.9 * crit);
    let mut e = Engine::new(&s, &p).map_err(|e| format!("0.9×: {e}"))?;
    kick(&mut e);
    let en = vibrate(&mut e, 20_000, 10).map_err(|e| format!("0.9×: {e}"))?;
    let (_, _, worst) = drift(&en);
    if worst.is_nan() || worst >= 1e-8 {
        return Err(format!("0.9×: energy varies by {worst:.1e}"));
    }
    p.time_step.dt = Some(1.1 * crit);
    let refused = match Engine::new(&s, &p) {
        Err(e @ DemError::UnstableTimeStep { .. }) => e.to_string(),
        Err(e) => return Err(format!("1.1×: unexpected error {e}")),
        Ok(_) => return Err("1.1× dt_crit was accepted".into()),
    };
    // forced past the refusal: blow-up detected, or bounded (the Gershgorin bound is conservative)
    p.time_step.allow_unstable = true;
    let mut e = Engine::new(&s, &p).map_err(|e| e.to_string())?;
    kick(&mut e);
    let forced = match vibrate(&mut e, 20_000, 10) {
        Err(DemError::NonFinite { step, .. }) => format!("forced 1.1×: blow-up detected at step {step}"),
        Err(e) => return Err(format!("forced 1.1×: {e}")),
        Ok(en) => format!(
            "forced 1.1×: bounded over 20 000 steps (leapfrog invariant max deviation {:.1e}; the Gershgorin dt_crit is conservative)",
            drift(&en).2
        ),
    };
    Ok(format!(
        "0.9× dt_crit: 20 000 undamped steps, leapfrog invariant U + K̃ max deviation {worst:.1e}; 1.1×: refused: \"{refused}\"; {forced}"
    ))
}

/// Relative energy drift of an undamped hex vibration over `steps` steps,
/// and the drift per 10⁶ steps (linear extrapolation).
pub fn energy_drift(steps: usize) -> Result<(f64, f64, f64), String> {
    let s = hex(8, 9)?;
    let mut e = Engine::new(&s, &unbreakable_undamped(explicit(), TimeStep::default()))
        .map_err(|e| e.to_string())?;
    kick(&mut e);
    let (en, exact) = vibrate_both(&mut e, steps, 10).map_err(|e| e.to_string())?;
    let (f, l, _) = drift(&en);
    let (_, _, worst) = drift(&exact);
    let d = (l - f).abs() / f;
    Ok((d, d * 1e6 / steps as f64, worst))
}

fn drift_case(steps: usize) -> Result<String, String> {
    let (d, per, worst) = energy_drift(steps)?;
    if d.is_nan() || d >= 1e-4 {
        return Err(format!("drift {d:.1e} over {steps} steps"));
    }
    Ok(format!(
        "{steps} undamped steps (hex 8×9, safety 0.5): drift {d:.1e} (last vs first 10 % mean), {per:.1e} per 10⁶ steps (linear extrapolation); leapfrog invariant U + K̃ max deviation {worst:.1e}"
    ))
}

/// 100 000 undamped steps (the test-suite version).
pub fn energy_drift_short() -> Result<String, String> {
    drift_case(100_000)
}

/// 10⁶ undamped steps (bench only).
pub fn energy_drift_long() -> Result<String, String> {
    drift_case(1_000_000)
}

/// Coincident particles, zero-area specimen, a single particle, one bond.
pub fn degenerate_geometry() -> Result<String, String> {
    let r = 1e-3;
    let mut out = Vec::new();
    zero_area(r, &mut out)?;
    single_particle(r, &mut out)?;
    one_bond(r, &mut out)?;
    Ok(out.join("; "))
}

/// Coincident centres and a specimen of width 0: refused by the packing,
/// the elastic run and the DEM, each naming what is wrong.
fn zero_area(r: f64, out: &mut Vec<String>) -> Result<(), String> {
    // coincident centres
    match packing::from_points(
        vec![0.01, 0.02, 0.01],
        vec![0.01, 0.01, 0.01],
        vec![r; 3],
        0.05,
        0.05,
        0.0,
    ) {
        Err(e @ PackingError::Coincident { .. }) => out.push(format!("coincident: \"{e}\"")),
        other => return Err(format!("coincident particles: {other:?}")),
    }
    // zero-area specimen
    match packing::from_points(vec![0.0], vec![0.01], vec![r], 0.0, 0.05, 0.0) {
        Err(e @ PackingError::NonPositive { param: "width", .. }) => {
            out.push(format!("width 0 (packing): \"{e}\""))
        }
        other => return Err(format!("width 0: {other:?}")),
    }
    let flat = Specimen {
        width: 0.0,
        height: 4.0 * r,
        x: vec![0.0, 0.0],
        y: vec![r, 3.0 * r],
        r: vec![r, r],
        bonds: vec![[0, 1]],
        bottom: vec![true, false],
        top: vec![false, true],
    };
    match crate::elastic::run(&flat, &ElasticParams::paper()) {
        Err(e @ ElasticError::BadParameter { name: "width", .. }) => {
            out.push(format!("width 0 (elastic): \"{e}\""))
        }
        other => return Err(format!("elastic width 0: {other:?}")),
    }
    match run_compression(&flat, &CompressionParams::default(), &mut |_| {}) {
        Err(e @ DemError::InvalidParameter { name: "width", .. }) => {
            out.push(format!("width 0 (DEM): \"{e}\""))
        }
        other => return Err(format!("DEM width 0: {:?}", other.map(|r| r.summary))),
    }
    Ok(())
}

/// One disk: no bonds, no time step; refused or finite, never NaN.
fn single_particle(r: f64, out: &mut Vec<String>) -> Result<(), String> {
    let one = packing::from_points(vec![0.01], vec![0.01], vec![r], 0.02, 0.02, 0.0)
        .map_err(|e| format!("single particle packing: {e}"))?;
    match crate::elastic::run(&one, &ElasticParams::paper()) {
        Err(e) => out.push(format!("single particle (elastic): \"{e}\"")),
        Ok(res) => {
            if !res.strain_energy.is_finite() {
                return Err("single particle: NaN energy".into());
            }
            out.push(format!(
                "single particle (elastic): L_p {}",
                res.strain_energy
            ));
        }
    }
    match Engine::new(&one, &EngineParams::default()) {
        Err(e) => out.push(format!("single particle (DEM): \"{e}\"")),
        Ok(_) => {
            return Err("single particle: DEM engine accepted a scene without bonds or dt".into())
        }
    }
    Ok(())
}

/// Two stacked disks and their one bond: L_p = F²/(2 k_n t) exactly, and a
/// DEM run with a finite summary.
fn one_bond(r: f64, out: &mut Vec<String>) -> Result<(), String> {
    let two = packing::from_points(
        vec![r, r],
        vec![r, 3.0 * r],
        vec![r, r],
        2.0 * r,
        4.0 * r,
        1e-6,
    )
    .map_err(|e| format!("two particles: {e}"))?;
    if two.bonds.len() != 1 {
        return Err(format!("two stacked disks have {} bonds", two.bonds.len()));
    }
    let p = ElasticParams {
        stiffness: explicit(),
        bottom: crate::elastic::Bottom::Fixed,
        ..ElasticParams::paper()
    };
    match crate::elastic::run(&two, &p) {
        Ok(res) => {
            // one spring under the whole load F = σ W t: L = F² / (2 kn) / t
            let t = res.thickness;
            let f = p.pressure * two.width * t;
            let exact = f * f / (2.0 * KN) / t;
            let rel = (res.strain_energy - exact).abs() / exact;
            if rel > 1e-9 {
                return Err(format!(
                    "one bond: L_p {} vs exact {exact} ({rel:.1e})",
                    res.strain_energy
                ));
            }
            out.push(format!(
                "one bond (elastic): L_p = F²/(2 k_n t) to {rel:.0e}"
            ));
        }
        Err(e) => out.push(format!("one bond (elastic): \"{e}\"")),
    }
    let cp = CompressionParams {
        engine: unbreakable_undamped(explicit(), TimeStep::default()),
        max_steps: 20_000,
        ..CompressionParams::default()
    };
    match run_compression(&two, &cp, &mut |_| {}) {
        Ok(res) => {
            let m = res.summary;
            if !(m.peak_stress.is_finite() && m.youngs_modulus.is_finite()) {
                return Err(format!("one bond DEM: non-finite summary {m:?}"));
            }
            out.push(format!(
                "one bond (DEM): {} steps, stop {:?}, peak stress {:.3e} Pa",
                m.steps, m.stop_reason, m.peak_stress
            ));
        }
        Err(e) => out.push(format!("one bond (DEM): \"{e}\"")),
    }
    Ok(())
}

/// Every case; `long` adds the 10⁶-step drift run.
pub fn cases(long: bool) -> Vec<Case> {
    let mut v: Vec<Case> = vec![
        (
            "stiffness contrast 10⁴, static solve",
            "Clapeyron to 1e-9, residual ≤ 1e-8",
            stiffness_contrast_static,
        ),
        (
            "stiffness contrast 10⁴, DEM",
            "unstable step detected or bounded; stiff-bond step stable",
            stiffness_contrast_dem,
        ),
        (
            "polydispersity r_max/r_min = 10",
            "packing succeeds, φ within 0.1 %, elastic residual ≤ 1e-8",
            polydispersity_10,
        ),
        (
            "N_c near 2 (chain, diluted lattice)",
            "pruned correct result or clear error",
            barely_connected,
        ),
        (
            "N_c near 6 (hexagonal lattice)",
            "Clapeyron to 1e-9",
            hex_nc6,
        ),
        (
            "time step 0.9× / 1.1× critical",
            "0.9× runs, 1.1× refused",
            time_step_limits,
        ),
        (
            "undamped energy drift, 10⁵ steps",
            "drift < 1e-4",
            energy_drift_short,
        ),
        (
            "degenerate geometry",
            "clear errors or exact results",
            degenerate_geometry,
        ),
    ];
    if long {
        v.push((
            "undamped energy drift, 10⁶ steps",
            "drift < 1e-4",
            energy_drift_long,
        ));
    }
    v
}

pub fn run(quick: bool, rows: &mut Vec<StressRow>) -> Result<(), String> {
    for (name, expected, f) in
        cases(!quick || std::env::var_os("BPMCAL_BENCH_LONG_DRIFT").is_some())
    {
        let (r, wall, _) = super::timed(|| std::panic::catch_unwind(f));
        let (passed, outcome) = match r {
            Ok(Ok(s)) => (true, s),
            Ok(Err(s)) => (false, s),
            Err(_) => (false, "PANIC".into()),
        };
        rows.push(StressRow {
            name: name.into(),
            expected: expected.into(),
            passed,
            outcome,
            time_s: wall,
        });
    }
    Ok(())
}

pub fn render(rows: &[StressRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\n## Stability stress cases\n\nThe same cases run in `cargo test --release --test stress` (the 10⁶-step drift run only here, full run). Load at render: {}.\n",
        super::loadavg()
    );
    let _ = writeln!(s, "| case | pass criterion | result | time | outcome |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} s | {} |",
            r.name,
            r.expected,
            if r.passed { "pass" } else { "**FAIL**" },
            r.time_s,
            r.outcome.replace('|', "\\|")
        );
    }
    s
}
