//! Explicit bonded-particle DEM with breakage, friction and the paper's
//! fracture-energy correction (paper sections 3 and 5, docs/method.md, sections 2 and 4).
//!
//! Pure numerics, no I/O. Disks carry 3 DOF (ux, uy, θ). Bonds are linear
//! springs in the reference geometry (small strain, small rotation, docs/method.md
//! section 1 kinematics): `un = n·(uj − ui)`, `us = t·(uj − ui) − ri θi − rj θj`,
//! with (kn, ks) from [`Stiffness::bond`](crate::model::Stiffness::bond). The
//! bond potential is exactly quadratic, so the undamped leapfrog /
//! velocity-Verlet integrator conserves energy to O(dt²) without drift.
//!
//! Mass convention (consistent with the stiffness, docs/method.md, section 1): a disk of
//! radius r is a cylinder of the section thickness t, `m = ρ π r² t`,
//! `I = ½ m r²`; t = 2 r̄ for `Section::Paper`, the slab thickness otherwise.
//! Forces are for the whole thickness t (N); stresses are F / (W t) (Pa);
//! every reported energy is divided by t (J per metre of thickness).
//!
//! Energy ledger: with the leapfrog kinetic energy K̃_n = ½ Σ m v_{n−½}·v_{n+½}
//! and the damping / boundary work split at the full step, the balance of a
//! linear network is exact to round-off for any damping; breakage, contacts and
//! friction add O(dt) terms (closure ≈ 1e-4 … 1e-3 through failure).
//!
//! Determinism: per-bond forces are computed in parallel into a bond array and
//! gathered per particle over a CSR adjacency in fixed order; every reduction is
//! a fixed-size-chunk partial summed in chunk order; contacts, breaks and
//! corrections are sequential in list / bond order. Results are bit-identical
//! for any rayon thread count.
//!
//! Bond laws ([`BondLaw`]): `Brittle` (default) deletes a bond the step its
//! strength envelope is reached, optionally followed by the paper's kinetic
//! fracture-energy correction; `Softening` (method section 2.4) lets a bond
//! that reaches the envelope soften under an energy-norm damage law until it
//! has dissipated a_c G_f, then turns it into a contact (no kinetic correction).
//!
//! Modules: [`engine`] (integrator, breakage, ledger), `bond_kernel` (the
//! brittle law's per-bond forces, vectorised), `bond_rows` (the particle →
//! bond adjacency, padded to fixed-width rows), `particle_pass` (gather,
//! damping, kick and drift), [`contact`] (cell grid,
//! Verlet list, frictional contacts), [`correction`] (eqs 9–11 group
//! rescaling), [`compression`] (the uniaxial test driver), [`restart`] (its
//! shared-prefix checkpoints), [`brazilian`] (the
//! Brazilian disc test on that driver).

mod bond_kernel;
mod bond_rows;
pub mod brazilian;
pub mod compression;
pub mod contact;
pub mod correction;
pub mod engine;
mod particle_pass;
pub mod restart;

#[cfg(test)]
mod tests;

pub use brazilian::{
    run_brazilian, run_brazilian_from, BrazilianParams, BrazilianResult, BrazilianSummary,
};
pub use compression::DriverState;
pub use compression::{
    run_compression, CompressionParams, CompressionResult, CompressionSummary, CrackBand,
    LoadDirection, RunProgress, SeriesRow, Snapshot, StopReason,
};
pub use contact::Contact;
pub use correction::{rescale_group, CorrectionOutcome};
pub use engine::{
    BreakEvent, BreakMode, Engine, Ledger, PrefixState, SoftState, FIX_T, FIX_X, FIX_Y,
};
pub use restart::{resume_compression, run_from, run_to_divergence, Checkpoint, PrefixEnd, Start};

use crate::model::{Section, Stiffness};

/// Errors of the DEM engine. Bad input names the parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemError {
    /// A parameter out of range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// The requested (or safety-scaled) step exceeds the critical step.
    #[error(
        "time step {dt:e} s exceeds the critical step {dt_crit:e} s; refusing to run an \
         unstable integration (set `allow_unstable` to force it)"
    )]
    UnstableTimeStep { dt: f64, dt_crit: f64 },
    /// NaN or Inf detected during the run.
    #[error("non-finite {quantity} of particle {particle} at step {step}")]
    NonFinite {
        step: u64,
        particle: usize,
        quantity: &'static str,
    },
    /// The specimen cannot be simulated.
    #[error("invalid specimen: {0}")]
    InvalidSpecimen(String),
    /// A checkpoint that cannot start this run ([`restart`]).
    #[error("checkpoint: {0}")]
    Checkpoint(String),
}

fn check(name: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), DemError> {
    if ok && !value.is_nan() {
        Ok(())
    } else {
        Err(DemError::InvalidParameter {
            name,
            value,
            reason,
        })
    }
}

/// How a bond fails once its strength envelope is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BondLaw {
    /// The bond is deleted the step its strength envelope is exceeded; with a
    /// `fracture_energy` the paper's kinetic correction follows (method section 2.2).
    #[default]
    Brittle,
    /// Energy-norm damage from the envelope until a_c G_f is dissipated, then
    /// the bond becomes a contact (method section 2.4); needs `fracture_energy` > 0.
    Softening,
}

/// Material and bond parameters (paper section 5 defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Density ρ (kg/m³).
    pub density: f64,
    /// Young's modulus E (Pa) fed to the stiffness formula.
    pub youngs_modulus: f64,
    /// Poisson ratio ν (G = E / (2(1+ν))).
    pub poisson_ratio: f64,
    /// Shear-to-normal stiffness ratio ks/kn of the bonds instead of G/E
    /// (`None`: ks/kn = G/E = 1/(2(1+ν)), which is ≥ 1/3 for ν < 0.5).
    pub ks_kn: Option<f64>,
    /// Energy-correction factor α multiplying kn, ks (eq 4).
    pub alpha: f64,
    /// Stiffness formula (eq 6 by default).
    pub stiffness: Stiffness,
    /// Section model (contact area a_c, thickness t).
    pub section: Section,
    /// Bond tensile strength σ_t (Pa); `f64::INFINITY` = unbreakable in tension.
    pub tensile_strength: f64,
    /// Bond cohesion c (Pa); `f64::INFINITY` = unbreakable in shear.
    pub cohesion: f64,
    /// Friction angle φ (degrees, [0, 90)); μ = tan φ for contacts.
    pub friction_angle_deg: f64,
    /// Fracture energy G_f (J/m²). Brittle law: `None` = plain linear brittle
    /// bonds (no correction), `Some` = the kinetic correction; softening law:
    /// the energy a bond dissipates per unit area (required, > 0).
    pub fracture_energy: Option<f64>,
    /// Bond failure law (default brittle).
    pub bond_law: BondLaw,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            density: 2500.0,
            youngs_modulus: 30e9,
            poisson_ratio: 0.22,
            ks_kn: None,
            alpha: 1.0,
            stiffness: Stiffness::Eq6,
            section: Section::Paper,
            tensile_strength: 3e6,
            cohesion: 3e6,
            friction_angle_deg: 30.0,
            fracture_energy: None,
            bond_law: BondLaw::Brittle,
        }
    }
}

impl Material {
    /// The shear modulus the stiffness formula turns into ks: G = E/(2(1+ν)),
    /// or ks_kn·E when the ratio is given (then ks/kn = ks_kn for eqs 1, 5, 6).
    pub fn shear_modulus(&self) -> f64 {
        match self.ks_kn {
            Some(ratio) => ratio * self.youngs_modulus,
            None => crate::model::shear_modulus(self.youngs_modulus, self.poisson_ratio),
        }
    }

    /// Range checks naming the parameter.
    pub fn validate(&self) -> Result<(), DemError> {
        let d = self.density;
        check(
            "density",
            d,
            d > 0.0 && d.is_finite(),
            "must be positive and finite",
        )?;
        let e = self.youngs_modulus;
        check(
            "youngs_modulus",
            e,
            e > 0.0 && e.is_finite(),
            "must be positive and finite",
        )?;
        let nu = self.poisson_ratio;
        check(
            "poisson_ratio",
            nu,
            nu > -1.0 && nu < 0.5,
            "must lie in (-1, 0.5)",
        )?;
        if let Some(r) = self.ks_kn {
            check(
                "ks_kn",
                r,
                r > 0.0 && r.is_finite(),
                "must be positive and finite",
            )?;
        }
        let a = self.alpha;
        check(
            "alpha",
            a,
            a > 0.0 && a.is_finite(),
            "must be positive and finite",
        )?;
        let s = self.tensile_strength;
        check(
            "tensile_strength",
            s,
            s > 0.0,
            "must be positive (INFINITY = unbreakable)",
        )?;
        let c = self.cohesion;
        check(
            "cohesion",
            c,
            c > 0.0,
            "must be positive (INFINITY = unbreakable)",
        )?;
        let p = self.friction_angle_deg;
        check(
            "friction_angle_deg",
            p,
            (0.0..90.0).contains(&p),
            "must lie in [0, 90) degrees",
        )?;
        if let Some(g) = self.fracture_energy {
            check(
                "fracture_energy",
                g,
                g >= 0.0 && g.is_finite(),
                "must be >= 0 and finite",
            )?;
        }
        if self.bond_law == BondLaw::Softening {
            let g = self.fracture_energy.unwrap_or(f64::NAN);
            check(
                "fracture_energy",
                g,
                g > 0.0 && g.is_finite(),
                "the softening bond law needs a fracture energy > 0",
            )?;
        }
        if let Section::Slab { thickness } = self.section {
            check(
                "thickness",
                thickness,
                thickness > 0.0 && thickness.is_finite(),
                "must be positive",
            )?;
        }
        if let Stiffness::Explicit { kn, ks } = self.stiffness {
            check(
                "kn",
                kn,
                kn > 0.0 && kn.is_finite(),
                "must be positive and finite",
            )?;
            check(
                "ks",
                ks,
                ks >= 0.0 && ks.is_finite(),
                "must be >= 0 and finite",
            )?;
        }
        Ok(())
    }
    /// Can any bond break (or a broken contact separate)?
    pub fn breakable(&self) -> bool {
        self.tensile_strength.is_finite() || self.cohesion.is_finite()
    }
}

/// Damping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// Local non-viscous (PFC) coefficient α_d in [0, 1): F_d = −α_d |F| sign(v) per DOF.
    pub local: f64,
    /// Mass-proportional viscous damping β (1/s): F_d = −β m v.
    pub viscous: f64,
}

impl Default for Damping {
    /// Quasi-static default: local 0.7, no viscous damping.
    fn default() -> Self {
        Damping {
            local: 0.7,
            viscous: 0.0,
        }
    }
}

/// Largest mass scaling: beyond it k/(m·scaling) underflows and the critical
/// time step is no longer defined.
pub const MAX_MASS_SCALING: f64 = 1e12;

/// Time-step control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeStep {
    /// Safety factor in (0, 1): dt = safety × dt_crit.
    pub safety: f64,
    /// Explicit dt (s) instead of safety × dt_crit; refused above dt_crit.
    pub dt: Option<f64>,
    /// Mass (and inertia) scaling factor ≥ 1 (1 = none); raises dt_crit by √factor.
    pub mass_scaling: f64,
    /// Test option: accept safety ≥ 1 or dt > dt_crit (NaN detection still active).
    pub allow_unstable: bool,
}

impl Default for TimeStep {
    fn default() -> Self {
        TimeStep {
            safety: 0.5,
            dt: None,
            mass_scaling: 1.0,
            allow_unstable: false,
        }
    }
}

/// Contact search mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactSearch {
    /// Search only if some bond can break (finite strength).
    Auto,
    /// Always search for new contacts.
    Always,
    /// Never search (broken bonds still become contacts).
    Never,
}

/// Contact (post-breakage) parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    pub search: ContactSearch,
    /// Verlet skin as a multiple of the mean radius; the list is rebuilt when a
    /// particle may have moved more than half the skin.
    pub skin_factor: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        ContactParams {
            search: ContactSearch::Auto,
            skin_factor: 0.4,
        }
    }
}

/// Everything the engine needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineParams {
    pub material: Material,
    pub damping: Damping,
    pub time_step: TimeStep,
    pub contact: ContactParams,
    /// Energy debts (docs/method.md, section 2) are paid from their group's relative
    /// kinetic energy every `debt_interval` steps (0 → 1). Default 10: in
    /// quasi-static runs nearly every break leaves a debt, and paying all of
    /// them every step costs more than the time step itself.
    pub debt_interval: u32,
}

impl Default for EngineParams {
    fn default() -> Self {
        EngineParams {
            material: Material::default(),
            damping: Damping::default(),
            time_step: TimeStep::default(),
            contact: ContactParams::default(),
            debt_interval: 10,
        }
    }
}

impl EngineParams {
    pub fn validate(&self) -> Result<(), DemError> {
        self.material.validate()?;
        let l = self.damping.local;
        check(
            "local_damping",
            l,
            (0.0..1.0).contains(&l),
            "must lie in [0, 1)",
        )?;
        let b = self.damping.viscous;
        check(
            "viscous_damping",
            b,
            b >= 0.0 && b.is_finite(),
            "must be >= 0 and finite",
        )?;
        let ts = &self.time_step;
        let s = ts.safety;
        if ts.allow_unstable {
            check("safety", s, s > 0.0 && s.is_finite(), "must be positive")?;
        } else {
            check("safety", s, s > 0.0 && s < 1.0, "must lie in (0, 1)")?;
        }
        if let Some(dt) = ts.dt {
            check(
                "dt",
                dt,
                dt > 0.0 && dt.is_finite(),
                "must be positive and finite",
            )?;
        }
        let m = ts.mass_scaling;
        check(
            "mass_scaling",
            m,
            (1.0..=MAX_MASS_SCALING).contains(&m),
            "must lie in [1, 1e12] (beyond that the stiffness-to-mass bound of the time step underflows)",
        )?;
        let k = self.contact.skin_factor;
        check(
            "skin_factor",
            k,
            k > 0.0 && k.is_finite(),
            "must be positive and finite",
        )?;
        Ok(())
    }
}
