//! Elastic run of a bonded disk network (paper section 2, docs/method.md, section 1).
//!
//! Each disk has three degrees of freedom (ux, uy, θ). A bond i→j with unit
//! normal n = (xj − xi)/|xj − xi| and tangent t = (−ny, nx) stretches by
//! un = n·(uj − ui) and shears by us = t·(uj − ui) − ri θi − rj θj; it stores
//! ½ kn un² + ½ ks us² (eq 2). The network is linear, so the static
//! equilibrium K u = f is solved directly (sparse Cholesky, [`static_solve`]);
//! damped dynamic relaxation ([`relaxation`]) is the explicit alternative.
//! Floppy parts are pruned first ([`prune`], docs/method.md, section 1.7); loaded
//! mechanisms that survive the pruning are errors, never numbers.
//!
//! Energies are reported per metre of model thickness: the bond energies and
//! the external work are divided by the section thickness t
//! ([`Section::thickness`] of the mean radius), the docs/method.md "paper" convention.
//!
//! The α power-law fits and the leave-one-out evaluation live in [`alpha`].

pub mod alpha;
pub mod network;
pub mod phase;
pub mod prune;
pub mod relaxation;
pub mod static_solve;

#[cfg(test)]
mod tests;

use crate::model::{shear_modulus, trimmed_mean, Section, Specimen, Stiffness};
use network::{Dofs, Network, FIXED};
use prune::PruneCounts;

/// How the top load is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Load {
    /// Force σ t w_i downward on every (surviving) top particle, w_i = 2 r_i
    /// scaled so that Σ w_i = W: the total is exactly σ W t.
    Traction,
    /// A rigid plate: the top particles share one vertical DOF (their ux and
    /// θ stay free); the plate carries the total force σ W t.
    Platen,
}

pub use crate::model::Bottom;

/// Equilibrium solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solver {
    /// Direct sparse Cholesky of the reduced stiffness matrix.
    Static,
    /// Explicit damped dynamic relaxation until ‖K u − f‖ / ‖f‖ ≤
    /// `force_tolerance`, at most `max_steps` steps.
    Relaxation {
        force_tolerance: f64,
        max_steps: usize,
    },
}

impl Solver {
    /// Name used in summaries: `static` or `relaxation`.
    pub fn name(&self) -> &'static str {
        match self {
            Solver::Static => "static",
            Solver::Relaxation { .. } => "relaxation",
        }
    }
}

/// Parameters of one elastic run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticParams {
    /// Young's modulus E (Pa), > 0.
    pub e: f64,
    /// Poisson's ratio ν, in (−1, 0.5).
    pub nu: f64,
    /// Top pressure σ (Pa), compressive positive, finite and non-zero.
    pub pressure: f64,
    /// Contact-stiffness formula (eqs 1, 5, 6 or explicit).
    pub stiffness: Stiffness,
    /// Section model (thickness convention).
    pub section: Section,
    /// Energy-correction factor α (eq 4), > 0; multiplies kn and ks.
    pub alpha: f64,
    pub load: Load,
    pub bottom: Bottom,
    pub solver: Solver,
    /// After the topological pruning, remove loaded mechanisms found by the
    /// static solve (the particle with the largest out-of-balance force, then
    /// prune again and re-solve, at most [`MAX_MECHANISM_ROUNDS`] times)
    /// instead of failing with [`ElasticError::Singular`].
    pub remove_mechanisms: bool,
}

/// Rounds of loaded-mechanism removal before giving up.
pub const MAX_MECHANISM_ROUNDS: usize = 200;

impl ElasticParams {
    /// The paper's calibration set-up: E = 30 GPa, ν = 0.3, σ = 1 MPa, eq 6,
    /// `paper` section, α = 1, traction top, roller bottom, static solve.
    pub fn paper() -> Self {
        Self {
            e: 30e9,
            nu: 0.3,
            pressure: 1e6,
            stiffness: Stiffness::Eq6,
            section: Section::Paper,
            alpha: 1.0,
            load: Load::Traction,
            bottom: Bottom::Roller,
            solver: Solver::Static,
            remove_mechanisms: true,
        }
    }

    /// Checks every parameter; the error names the offending one.
    pub fn validate(&self) -> Result<(), ElasticError> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(ElasticError::BadParameter {
                name,
                value,
                reason,
            })
        };
        if !(self.e.is_finite() && self.e > 0.0) {
            return bad("E", self.e, "must be finite and > 0");
        }
        if !(self.nu > -1.0 && self.nu < 0.5) {
            return bad("nu", self.nu, "must lie in (-1, 0.5)");
        }
        if !(self.pressure.is_finite() && self.pressure != 0.0) {
            return bad("pressure", self.pressure, "must be finite and non-zero");
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return bad("alpha", self.alpha, "must be finite and > 0");
        }
        if let Section::Slab { thickness } = self.section {
            if !(thickness.is_finite() && thickness > 0.0) {
                return bad("section.thickness", thickness, "must be finite and > 0");
            }
        }
        if let Stiffness::Explicit { kn, ks } = self.stiffness {
            if !(kn.is_finite() && kn > 0.0) {
                return bad("kn", kn, "must be finite and > 0");
            }
            if !(ks.is_finite() && ks >= 0.0) {
                return bad("ks", ks, "must be finite and >= 0");
            }
        }
        if let Solver::Relaxation {
            force_tolerance,
            max_steps,
        } = self.solver
        {
            if !(force_tolerance.is_finite() && force_tolerance > 0.0) {
                return bad("force_tolerance", force_tolerance, "must be finite and > 0");
            }
            if max_steps == 0 {
                return bad("max_steps", 0.0, "must be >= 1");
            }
        }
        Ok(())
    }
}

/// Errors of an elastic run. No number is ever returned from a singular
/// system.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ElasticError {
    #[error("parameter `{name}` = {value}: {reason}")]
    BadParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("bad specimen: {0}")]
    BadSpecimen(String),
    #[error("no particle on the top edge (before or after pruning)")]
    NoTopParticles,
    #[error("no particle on the bottom edge (before or after pruning)")]
    NoBottomParticles,
    /// A loaded mechanism survived the pruning; `index` is the particle with
    /// the largest out-of-balance force.
    #[error("singular stiffness matrix: loaded mechanism at particle {index}")]
    Singular { index: usize },
    #[error("dynamic relaxation did not converge: residual {residual:e} after {steps} steps")]
    NotConverged { steps: usize, residual: f64 },
    #[error("sparse factorisation failed: {0}")]
    Factorisation(String),
}

/// Result of an elastic run. Per-particle and per-bond arrays are indexed
/// like the specimen; pruned entries are zero and flagged in `kept` /
/// `bond_kept`.
#[derive(Debug, Clone, PartialEq)]
pub struct ElasticResult {
    /// L_p = Σ ½ kn un² + ½ ks us² over the surviving particle–particle
    /// bonds, divided by t (J/m, eq 2).
    pub strain_energy: f64,
    /// External work ½ f·u / t (J/m); equals `strain_energy` (Clapeyron).
    pub external_work: f64,
    /// Section thickness t (m) used for the loads and the energy division.
    pub thickness: f64,
    /// Displacement x (m).
    pub ux: Vec<f64>,
    /// Displacement y (m).
    pub uy: Vec<f64>,
    /// Rotation (rad).
    pub theta: Vec<f64>,
    /// Particle survived the pruning.
    pub kept: Vec<bool>,
    /// Bond survived the pruning.
    pub bond_kept: Vec<bool>,
    /// Normal stiffness kn (N/m) per bond (α included).
    pub bond_kn: Vec<f64>,
    /// Shear stiffness ks (N/m) per bond (α included).
    pub bond_ks: Vec<f64>,
    /// Normal relative displacement un (m), extension positive.
    pub bond_un: Vec<f64>,
    /// Shear relative displacement us (m).
    pub bond_us: Vec<f64>,
    /// Normal force kn un (N), tension positive.
    pub bond_fn: Vec<f64>,
    /// Shear force ks us (N).
    pub bond_fs: Vec<f64>,
    /// Bond energy (½ kn un² + ½ ks us²) / t (J/m).
    pub bond_energy: Vec<f64>,
    /// Mean downward displacement δ of the surviving top particles (m).
    pub top_displacement: f64,
    /// E_eff = σ H / δ (Pa).
    pub effective_modulus: f64,
    /// In-plane Poisson's ratio ν = ε_lateral / (δ / H): the lateral strain
    /// is the change of the distance between the surviving left and right
    /// side particles ([`Specimen::side_sets`]) over its initial value, as
    /// the compression test measures it (expansion under the compressive
    /// load positive). NaN when a side has no surviving particle.
    pub poisson_ratio: f64,
    /// N_c = 2 × bonds / particles after pruning.
    pub coordination_number: f64,
    /// What the pruning removed, and the zero modes found by the solver.
    pub pruning: PruneCounts,
    /// ‖K u − f‖ / ‖f‖ over the free DOFs (K u from the bond forces).
    pub residual: f64,
    /// `static` or `relaxation`.
    pub solver: &'static str,
    /// Triangular solves (static: 1, or 2 with refinement) or time steps
    /// (relaxation).
    pub steps: usize,
    /// Plate displacement (m) under `Load::Platen`.
    pub plate_uy: Option<f64>,
}

/// ν = (trimmed mean u_x of the right side − of the left side) / gauge
/// width, over the axial strain δ / H (surviving side particles only).
fn poisson_ratio(specimen: &Specimen, res: &ElasticResult) -> f64 {
    let (left, right) = specimen.side_sets();
    let kept =
        |set: &[usize]| -> Vec<usize> { set.iter().copied().filter(|&p| res.kept[p]).collect() };
    let (left, right) = (kept(&left), kept(&right));
    let mean_x = |set: &[usize]| set.iter().map(|&p| specimen.x[p]).sum::<f64>() / set.len() as f64;
    let side_ux = |set: &[usize]| trimmed_mean(set.iter().map(|&p| res.ux[p]).collect());
    let gauge = mean_x(&right) - mean_x(&left);
    let lateral = (side_ux(&right) - side_ux(&left)) / gauge;
    lateral / (res.top_displacement / specimen.height)
}

fn check_specimen(s: &Specimen) -> Result<(), ElasticError> {
    let n = s.len();
    let bad = |m: String| Err(ElasticError::BadSpecimen(m));
    if s.x.len() != n || s.y.len() != n || s.bottom.len() != n || s.top.len() != n {
        return bad("particle arrays differ in length".into());
    }
    if !(s.width.is_finite() && s.width > 0.0) {
        return Err(ElasticError::BadParameter {
            name: "width",
            value: s.width,
            reason: "must be finite and > 0",
        });
    }
    if !(s.height.is_finite() && s.height > 0.0) {
        return Err(ElasticError::BadParameter {
            name: "height",
            value: s.height,
            reason: "must be finite and > 0",
        });
    }
    for i in 0..n {
        if !(s.x[i].is_finite() && s.y[i].is_finite() && s.r[i].is_finite() && s.r[i] > 0.0) {
            return bad(format!("particle {i}: non-finite position or radius <= 0"));
        }
    }
    for (b, &[i, j]) in s.bonds.iter().enumerate() {
        if i as usize >= n || j as usize >= n || i == j {
            return bad(format!("bond {b}: invalid particle indices [{i}, {j}]"));
        }
    }
    if !s.top.iter().any(|&t| t) {
        return Err(ElasticError::NoTopParticles);
    }
    if !s.bottom.iter().any(|&t| t) {
        return Err(ElasticError::NoBottomParticles);
    }
    Ok(())
}

/// Runs the elastic test on `specimen`: prune, assemble, solve, post-process.
///
/// With `remove_mechanisms` (static solver), a loaded mechanism that survives
/// the topological pruning costs its most out-of-balance particle; the
/// network is pruned again and re-solved. The particles removed this way are
/// counted in [`PruneCounts::mechanism_particles`].
pub fn run(specimen: &Specimen, params: &ElasticParams) -> Result<ElasticResult, ElasticError> {
    run_observed(specimen, params, &mut |_| {})
}

/// As [`run`], telling `observe` each [`phase::Phase`] as it starts (and
/// every 100 dynamic-relaxation steps).
pub fn run_observed(
    specimen: &Specimen,
    params: &ElasticParams,
    observe: &mut dyn FnMut(phase::Phase),
) -> Result<ElasticResult, ElasticError> {
    params.validate()?;
    check_specimen(specimen)?;
    let mut active = vec![true; specimen.bonds.len()];
    let mut removed = 0;
    loop {
        observe(phase::Phase::Pruning { round: removed });
        match solve_once(specimen, params, &active, observe) {
            Err(ElasticError::Singular { index })
                if params.remove_mechanisms
                    && params.solver == Solver::Static
                    && removed < MAX_MECHANISM_ROUNDS =>
            {
                let idx = index as u32;
                let mut changed = false;
                for (b, bond) in specimen.bonds.iter().enumerate() {
                    if active[b] && (bond[0] == idx || bond[1] == idx) {
                        active[b] = false;
                        changed = true;
                    }
                }
                if !changed {
                    return Err(ElasticError::Singular { index });
                }
                removed += 1;
            }
            Ok(mut res) => {
                // the removed particles were left without bonds: rattlers
                res.pruning.rattlers -= removed.min(res.pruning.rattlers);
                res.pruning.mechanism_particles = removed;
                return Ok(res);
            }
            Err(e) => return Err(e),
        }
    }
}

/// One prune–solve pass over the bonds flagged in `active`.
fn solve_once(
    specimen: &Specimen,
    params: &ElasticParams,
    active: &[bool],
    observe: &mut dyn FnMut(phase::Phase),
) -> Result<ElasticResult, ElasticError> {
    use phase::Phase;
    let n = specimen.len();

    // docs/method.md, section 1.7: floppy parts go before the solve.
    let pruned = prune_active(specimen, active);
    let kept = pruned.kept;
    let bond_kept = pruned.bond_kept;
    let mut counts = pruned.counts;
    if !(0..n).any(|i| kept[i] && specimen.bottom[i]) {
        return Err(ElasticError::NoBottomParticles);
    }
    let top: Vec<usize> = (0..n).filter(|&i| kept[i] && specimen.top[i]).collect();
    if top.is_empty() {
        return Err(ElasticError::NoTopParticles);
    }

    observe(Phase::Assembling);
    let t = params.section.thickness(specimen.mean_radius());
    let g = shear_modulus(params.e, params.nu);
    let net = Network::build(specimen, &bond_kept, |ri, rj| {
        params
            .stiffness
            .bond(params.section, params.e, g, params.alpha, ri, rj)
    })?;

    let (dofs, plate) = number_dofs(specimen, params, &kept);
    let f = loads(specimen, params.pressure, &dofs, plate, &top, t);

    let (u, residual, steps, zero_modes) = match params.solver {
        Solver::Static => {
            observe(Phase::Factorising);
            let s = static_solve::solve(&net, &dofs, &f)?;
            (s.u, s.residual, s.solves, s.zero_modes)
        }
        Solver::Relaxation {
            force_tolerance,
            max_steps,
        } => {
            let every = |step: usize, _: &[f64]| {
                if step.is_multiple_of(100) {
                    observe(Phase::Relaxing { step, max_steps });
                }
            };
            let s = relaxation::relax(&net, &dofs, &f, force_tolerance, max_steps, every)?;
            (s.u, s.residual, s.steps, s.zero_modes)
        }
    };
    counts.zero_modes = zero_modes;
    observe(Phase::PostProcessing);
    let mut ux = vec![0.0; n];
    let mut uy = vec![0.0; n];
    let mut theta = vec![0.0; n];
    for i in 0..n {
        let d = dofs.map[i];
        let get = |k: usize| if d[k] == FIXED { 0.0 } else { u[d[k] as usize] };
        ux[i] = get(0);
        uy[i] = get(1);
        theta[i] = get(2);
    }
    let nb = specimen.bonds.len();
    let mut res = ElasticResult {
        strain_energy: 0.0,
        external_work: 0.5 * network::dot(&f, &u) / t,
        thickness: t,
        ux,
        uy,
        theta,
        kept,
        bond_kept,
        bond_kn: vec![0.0; nb],
        bond_ks: vec![0.0; nb],
        bond_un: vec![0.0; nb],
        bond_us: vec![0.0; nb],
        bond_fn: vec![0.0; nb],
        bond_fs: vec![0.0; nb],
        bond_energy: vec![0.0; nb],
        top_displacement: 0.0,
        effective_modulus: 0.0,
        poisson_ratio: f64::NAN,
        coordination_number: 0.0,
        pruning: counts,
        residual,
        solver: params.solver.name(),
        steps,
        plate_uy: plate.map(|p| u[p]),
    };
    let mut energy = 0.0;
    for (k, b) in net.bonds.iter().enumerate() {
        let id = net.bond_id[k];
        let (un, us) = b.strains(&res.ux, &res.uy, &res.theta);
        let e = b.energy(un, us) / t;
        res.bond_kn[id] = b.kn;
        res.bond_ks[id] = b.ks;
        res.bond_un[id] = un;
        res.bond_us[id] = us;
        res.bond_fn[id] = b.kn * un;
        res.bond_fs[id] = b.ks * us;
        res.bond_energy[id] = e;
        energy += e;
    }
    res.strain_energy = energy;
    res.top_displacement = -top.iter().map(|&i| res.uy[i]).sum::<f64>() / top.len() as f64;
    res.effective_modulus = params.pressure * specimen.height / res.top_displacement;
    res.poisson_ratio = poisson_ratio(specimen, &res);
    let kept_particles = res.kept.iter().filter(|&&k| k).count();
    res.coordination_number = 2.0 * net.bonds.len() as f64 / kept_particles as f64;
    Ok(res)
}

/// Prune the bonds flagged in `active`; the survivors' bond flags indexed
/// as the specimen's bonds.
fn prune_active(specimen: &Specimen, active: &[bool]) -> prune::Pruned {
    let n = specimen.len();
    let ids: Vec<usize> = (0..specimen.bonds.len()).filter(|&b| active[b]).collect();
    let sub: Vec<[u32; 2]> = ids.iter().map(|&b| specimen.bonds[b]).collect();
    let mut pruned = prune::prune(n, &sub, &specimen.bottom);
    let mut full = vec![false; specimen.bonds.len()];
    for (k, &b) in ids.iter().enumerate() {
        full[b] = pruned.bond_kept[k];
    }
    pruned.counts.removed_bonds = full.iter().filter(|&&k| !k).count();
    pruned.bond_kept = full;
    pruned
}

/// Number the DOFs of the `kept` particles; also the shared plate DOF, if any.
fn number_dofs(
    specimen: &Specimen,
    params: &ElasticParams,
    kept: &[bool],
) -> (Dofs, Option<usize>) {
    let n = specimen.len();
    // DOF numbering: 3 per surviving particle, constrained ones FIXED,
    // platen-tied uy mapped to one shared plate DOF.
    let mut dof = vec![[FIXED; 3]; n];
    let mut ndof = 0u32;
    let leftmost = (0..n)
        .filter(|&i| kept[i] && specimen.bottom[i])
        .min_by(|&a, &b| specimen.x[a].total_cmp(&specimen.x[b]).then(a.cmp(&b)));
    let tie_to_plate = params.load == Load::Platen;
    let mut tied = vec![false; n];
    for i in 0..n {
        if !kept[i] {
            continue;
        }
        let (fix_x, fix_y) = if specimen.bottom[i] {
            match params.bottom {
                Bottom::Fixed => (true, true),
                Bottom::Roller => (Some(i) == leftmost, true),
            }
        } else {
            (false, false)
        };
        if !fix_x {
            dof[i][0] = ndof;
            ndof += 1;
        }
        if !fix_y {
            if tie_to_plate && specimen.top[i] {
                tied[i] = true;
            } else {
                dof[i][1] = ndof;
                ndof += 1;
            }
        }
        dof[i][2] = ndof;
        ndof += 1;
    }
    let plate = if tie_to_plate && tied.iter().any(|&b| b) {
        let p = ndof;
        ndof += 1;
        for i in 0..n {
            if tied[i] {
                dof[i][1] = p;
            }
        }
        Some(p as usize)
    } else {
        None
    };
    let dofs = Dofs {
        map: dof,
        free: ndof as usize,
    };
    (dofs, plate)
}

/// The load vector: σ W t in total, downward.
fn loads(
    specimen: &Specimen,
    pressure: f64,
    dofs: &Dofs,
    plate: Option<usize>,
    top: &[usize],
    t: f64,
) -> Vec<f64> {
    let mut f = vec![0.0; dofs.free];
    let total = pressure * specimen.width * t;
    match plate {
        Some(p) => f[p] = -total,
        None => {
            let sum_d: f64 = top.iter().map(|&i| 2.0 * specimen.r[i]).sum();
            for &i in top {
                let d = dofs.map[i][1];
                if d != FIXED {
                    f[d as usize] -= total * 2.0 * specimen.r[i] / sum_d;
                }
            }
        }
    }
    f
}
