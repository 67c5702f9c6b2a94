//! The explicit integrator: bond pass (parallel, per-bond forces into a bond
//! array, break detection; with the softening law also the per-bond damage
//! state, updated in place, and its dissipation), break handling (sequential, bond order), contact
//! pass (sequential), particle pass (`particle_pass.rs`: parallel gather over a CSR adjacency in
//! fixed order, damping, leapfrog kick + drift), fracture-energy correction
//! and energy ledger. Results are bit-identical for any thread count: every
//! sum is a fixed-chunk partial reduced in chunk order.

use super::bond_kernel::{bond_forces, BondArrays, BondChunk, BondOut};
use super::bond_rows::BondRows;
use super::contact::{contact_energy, contact_forces, grid_pairs, Contact, ContactSums};
use super::correction::rescale_group;
use super::particle_pass::{ChunkState, PCtx, PStat, Sums};
use super::{BondLaw, ContactSearch, DemError, EngineParams};
use crate::model::Specimen;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::time::Instant;

/// DOF flags of [`Engine::fixed`]: x, y, θ prescribed.
pub const FIX_X: u8 = 1;
pub const FIX_Y: u8 = 2;
pub const FIX_T: u8 = 4;

const BOND_CHUNK: usize = 1024;
const PART_CHUNK: usize = 512;
/// Candidate pairs per block of the parallel contact-list rebuild.
const CONTACT_BLOCK: usize = 4096;

/// The [`ContactPass`] view of an engine, as a macro so that it borrows
/// only the fields it names (the contact list and `ext` stay free to borrow
/// mutably beside it).
macro_rules! contact_pass {
    ($e:expr) => {
        ContactPass {
            dt: $e.dt,
            mu: $e.tan_phi,
            x0: &$e.x0,
            y0: &$e.y0,
            u: &$e.u,
            r: &$e.r,
            v: &$e.v,
        }
    };
}

/// Hot per-bond data (reference geometry, stiffness, strength as forces).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondRt {
    pub i: u32,
    pub j: u32,
    /// Reference unit normal i→j.
    pub nx: f64,
    pub ny: f64,
    /// Normal and shear stiffness (N/m); 0 once broken.
    pub kn: f64,
    pub ks: f64,
    /// Tensile limit σ_t a_c (N); ∞ once broken.
    pub fn_max: f64,
    /// Cohesion c a_c (N); ∞ once broken.
    pub coh: f64,
}

pub use crate::model::BreakMode;

/// One bond break.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakEvent {
    pub bond: u32,
    pub i: u32,
    pub j: u32,
    pub step: u64,
    /// Time (s).
    pub time: f64,
    /// Axial strain tag set by the driver ([`Engine::strain_tag`]).
    pub axial_strain: f64,
    pub mode: BreakMode,
    /// Contact point x_c = x_i + (r_i + (d − r_i − r_j)/2) n (m, current configuration).
    pub point: [f64; 2],
    /// Unit normal i→j (current configuration).
    pub normal: [f64; 2],
    /// Contact area a_c (m²).
    pub contact_area: f64,
    /// Normal stress Fn / a_c at break (Pa, tension positive).
    pub sigma: f64,
    /// Shear stress |Fs| / a_c at break (Pa).
    pub tau: f64,
    /// Spring energy ½ kn un² + ½ ks us² (J/m, eq 10 with the shear term); for a
    /// fully softened bond only its undamaged compressive part ½ kn ⟨un⟩₋²
    /// (σ is from that part, τ = 0, `mode` is the mode at onset).
    pub e_spring: f64,
    /// Energy actually deleted (J/m): e_spring minus what the new compressive
    /// contact keeps (equal to e_spring for a tensile break).
    pub e_released: f64,
    /// Residual L_r = a_c G_f − e_released (J/m) when the correction is on
    /// (brittle law with a fracture energy; `None` with the softening law).
    pub residual: Option<f64>,
}

/// Per-bond state of the softening bond law (method section 2.4).
///
/// With undamaged trial forces f_n = kn un, f_s = ks us (un tension positive)
/// the damageable deformation has the energy norm
/// `e² = kn ⟨un⟩₊² + ks us²`; compressive normal deformation is never damaged.
/// Onset is the brittle strength check (tension f_n > σ_t a_c, else
/// Mohr–Coulomb |f_s| > c a_c − f_n tan φ); there `e0 = e`,
/// `E_el = ½ e0²` and `κ_f = a_c G_f / E_el` are frozen. κ_f ≤ 1 (the bond
/// holds more than a_c G_f at the envelope: snap-back) breaks brittle. After
/// onset `κ = max e/e0` over the history and the secant factor is
///
/// ```text
/// 1 − D = (κ_f − κ) / ((κ_f − 1) κ)      (κ < κ_f),
/// f_n = (1 − D) kn un  (un > 0),   f_n = kn un  (un ≤ 0),   f_s = (1 − D) ks us;
/// ```
///
/// unloading and reloading follow the damaged secant (D only grows); at κ = κ_f
/// the bond is fully softened and becomes a contact. Along a proportional path
/// the force falls linearly with the opening from the peak to zero at
/// `κ_f e0`, the work to full softening is `κ_f E_el = a_c G_f`, and in pure
/// tension the opening at zero force is `u_f = 2 G_f / σ_t`.
///
/// Dissipation: the energy balance reads `dW = dU + ½ e² dD`, and D grows only
/// while e is at its historical maximum `κ e0`, so the dissipation to full
/// softening is `∫ ½ κ² e0² dD(κ) = κ_f E_el = a_c G_f` on any path, mode
/// changes included. A step books `½ (D_new − D_old) B(ε_old, ε_new)`,
/// `B = kn ⟨un⟩₊,old ⟨un⟩₊,new + ks us,old us,new`: the work − ΔU of the
/// trapezoid rule that the leapfrog ledger integrates, which telescopes to
/// a_c G_f exactly on a proportional path whatever the increment (½ ΔD e²
/// at the current deformation, its limit, overestimates it by O(Δκ)).
///
/// Non-proportional loading: D is driven by the energy norm alone with e0 and
/// κ_f frozen at onset, so G_f does not depend on the mode mix and the
/// strength envelope is not checked again after onset. A bond that reaches
/// the envelope in one mode and is then loaded in another still dissipates
/// a_c G_f, but its peak force and its opening at zero force in the new mode
/// are set by the onset energy, not by σ_t or c of that mode: the
/// traction–separation curve is the calibrated one only while the mode mix
/// stays as at onset. Mohr–Coulomb friction at a compressive onset enters e0
/// (and so E_el) and is softened with the cohesion.
///
/// Friction on the softening contact: the damaged fraction D of the bond
/// carries a Coulomb slider (stiffness D ks, force F, |F| ≤ tan φ · D ·
/// ⟨−kn un⟩₊), so the shear force is `f_s = (1 − D) ks us + F`. Damage turns
/// cohesion into friction on the same area: with D → 1 the residual shear
/// force under compression is the Coulomb force tan φ |f_n| of the contact the
/// bond becomes, and that contact inherits F (no jump in force or energy). In
/// tension the slider carries nothing. The slider's stored energy is
/// `F² / (2 D ks)`; its dissipation (slip, and the relaxation of F when D
/// grows at fixed F) is booked as friction, each step as the trapezoid work
/// of F minus the change of that energy, so the damage line stays exactly
/// a_c G_f and the ledger closes. New damage joins the slider at zero force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftState {
    /// a_c G_f (J, whole thickness).
    pub ac_gf: f64,
    /// Energy norm e at onset (√J); 0 before onset.
    pub e0: f64,
    /// κ = max e/e0 (≥ 1 while softening; 0 before onset and once broken).
    pub kappa: f64,
    /// κ_f = a_c G_f / E_el, frozen at onset.
    pub kappa_f: f64,
    /// Secant factor 1 − D.
    pub secant: f64,
    /// ⟨un⟩₊ and us at the last evaluation (for the step's dissipation).
    pub un_last: f64,
    pub us_last: f64,
    /// Force of the damaged fraction's Coulomb slider (N), sign of ks·us.
    pub friction_force: f64,
    /// Mode at onset.
    pub mode: BreakMode,
}

impl SoftState {
    pub(crate) fn new(ac_gf: f64) -> SoftState {
        SoftState {
            ac_gf,
            e0: 0.0,
            kappa: 0.0,
            kappa_f: 0.0,
            secant: 1.0,
            un_last: 0.0,
            us_last: 0.0,
            friction_force: 0.0,
            mode: BreakMode::Tension,
        }
    }

    /// Stored energy of the damaged fraction's slider, F² / (2 D ks) (J).
    pub(crate) fn slider_energy(&self, ks: f64) -> f64 {
        let damage = 1.0 - self.secant;
        if damage > 0.0 && ks > 0.0 {
            self.friction_force * self.friction_force / (2.0 * damage * ks)
        } else {
            0.0
        }
    }
}

/// The result of one evaluation of [`softening_force`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SoftForce {
    /// Normal force (N), tension positive.
    pub f_n: f64,
    /// Shear force (N): the damaged secant's plus the slider's.
    pub f_s: f64,
    /// Damage dissipation since the last evaluation (J, fracture ledger).
    pub dissipated: f64,
    /// Slider dissipation since the last evaluation (J, friction ledger).
    pub friction: f64,
    pub event: SoftEvent,
}

/// What one evaluation of the softening law did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SoftEvent {
    /// Elastic before onset, or softening / unloading / reloading after it.
    None,
    /// The envelope was reached and the bond started to soften.
    Onset,
    /// The envelope was reached with κ_f ≤ 1: break brittle.
    SnapBack,
    /// κ reached κ_f: fully softened, break.
    Softened,
}

/// The softening bond law ([`SoftState`], method section 2.4) for one bond at
/// the deformation (un, us): updates the state and returns the forces (zero
/// on a break, where the slider force stays in the state for the contact),
/// the energy dissipated since the last evaluation and what happened.
#[inline(always)]
pub(crate) fn softening_force(
    b: &BondRt,
    s: &mut SoftState,
    un: f64,
    us: f64,
    tan_phi: f64,
) -> SoftForce {
    let up = un.max(0.0);
    let intact = |f_n, f_s, event| SoftForce {
        f_n,
        f_s,
        dissipated: 0.0,
        friction: 0.0,
        event,
    };
    if s.kappa == 0.0 {
        let f_n = b.kn * un;
        let f_s = b.ks * us;
        // the brittle envelope (a tensile f_n above σ_t a_c fails the first
        // test, so capping it at σ_t a_c in the second would change nothing)
        if f_n > b.fn_max || f_s.abs() > b.coh - f_n * tan_phi {
            let e2 = b.kn * up * up + b.ks * us * us;
            let kappa_f = s.ac_gf / (0.5 * e2);
            if kappa_f <= 1.0 {
                return intact(0.0, 0.0, SoftEvent::SnapBack);
            }
            s.e0 = e2.sqrt();
            s.kappa = 1.0;
            s.kappa_f = kappa_f;
            s.secant = 1.0;
            s.un_last = up;
            s.us_last = us;
            s.friction_force = 0.0;
            s.mode = if f_n > b.fn_max {
                BreakMode::Tension
            } else {
                BreakMode::Shear
            };
            return intact(f_n, f_s, SoftEvent::Onset);
        }
        return intact(f_n, f_s, SoftEvent::None);
    }
    let (secant_old, us_old, slider_old) = (s.secant, s.us_last, s.slider_energy(b.ks));
    let e2 = b.kn * up * up + b.ks * us * us;
    let reach = s.kappa * s.e0;
    let mut dissipated = 0.0;
    let mut event = SoftEvent::None;
    if e2 > reach * reach {
        let kappa = e2.sqrt() / s.e0;
        let kf = s.kappa_f;
        let secant = if kappa < kf {
            (kf - kappa) / ((kf - 1.0) * kappa)
        } else {
            0.0
        };
        dissipated = 0.5 * (secant_old - secant) * (b.kn * s.un_last * up + b.ks * us_old * us);
        s.kappa = kappa;
        s.secant = secant;
        if kappa >= kf {
            event = SoftEvent::Softened;
        }
    }
    // the damaged fraction's Coulomb slider
    let damage = 1.0 - s.secant;
    let f_old = s.friction_force;
    let cap = tan_phi * damage * (-b.kn * un).max(0.0);
    let trial = f_old + damage * b.ks * (us - us_old);
    let f_new = trial.clamp(-cap, cap);
    s.friction_force = f_new;
    let friction = 0.5 * (f_old + f_new) * (us - us_old) - (s.slider_energy(b.ks) - slider_old);
    s.un_last = up;
    s.us_last = us;
    if event == SoftEvent::Softened {
        return SoftForce {
            f_n: 0.0,
            f_s: 0.0,
            dissipated,
            friction,
            event,
        };
    }
    let f_n = if un > 0.0 {
        s.secant * b.kn * un
    } else {
        b.kn * un
    };
    SoftForce {
        f_n,
        f_s: s.secant * b.ks * us + f_new,
        dissipated,
        friction,
        event,
    }
}

/// Energy ledger (J per metre of thickness, cumulative from step 0).
/// Balance: initial + external_work = elastic + kinetic + damping + fracture + friction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ledger {
    /// U + K at the first step.
    pub initial: f64,
    /// Work of the reactions on prescribed DOFs.
    pub external_work: f64,
    pub elastic_bonds: f64,
    pub elastic_contacts: f64,
    /// Leapfrog kinetic energy of the free DOFs, K̃_n = ½ Σ m v_{n−½}·v_{n+½}:
    /// with it the balance of a linear undamped network is exact (to round-off).
    pub kinetic: f64,
    /// Velocity-Verlet full-step kinetic energy ½ Σ m v_n², v_n = (v_{n−½} + v_{n+½})/2
    /// (differs from `kinetic` by O(dt²); not part of the balance).
    pub kinetic_mid: f64,
    pub damping: f64,
    /// Σ e_released of broken bonds.
    pub fracture_released: f64,
    /// Net kinetic energy removed by the correction (incl. paid debt).
    pub fracture_correction: f64,
    /// Energy dissipated by softening bonds (softening law, method section 2.4).
    pub fracture_softening: f64,
    pub friction: f64,
    /// Correction energy still owed (not part of the balance).
    pub unpaid_debt: f64,
    /// (initial + W − Σ terms) / max(|initial + W|, ε).
    pub closure: f64,
}

impl Ledger {
    pub fn fracture(&self) -> f64 {
        self.fracture_released + self.fracture_correction + self.fracture_softening
    }
    pub fn elastic(&self) -> f64 {
        self.elastic_bonds + self.elastic_contacts
    }
}

/// The passes' per-chunk results, kept between steps (reduced in chunk
/// order, so the sums do not depend on the thread count).
#[derive(Debug, Clone, Default)]
struct ChunkScratch {
    soft: Vec<SoftChunk>,
    broken: Vec<Vec<u32>>,
    sums: Vec<Sums>,
}

#[derive(Debug, Clone)]
struct Debt {
    group: Vec<u32>,
    remaining: f64,
}

/// The engine: static model, state arrays (indexed by particle / bond handle)
/// and scratch buffers.
#[derive(Debug, Clone)]
pub struct Engine {
    // ---- static model ----
    pub n: usize,
    /// Reference positions (m).
    pub x0: Vec<f64>,
    pub y0: Vec<f64>,
    pub r: Vec<f64>,
    /// Mass (kg, including mass scaling) and moment of inertia (kg m²).
    pub mass: Vec<f64>,
    pub inertia: Vec<f64>,
    /// Packed per-particle constants for the particle pass.
    pstat: Vec<PStat>,
    /// Store accelerations and damping forces (needed by the correction).
    keep_history: bool,
    /// Prescribed DOF flags (FIX_X | FIX_Y | FIX_T).
    pub fixed: Vec<u8>,
    /// Prescribed velocities [vx, vy, ω] for the flagged DOFs.
    pub prescribed: Vec<[f64; 3]>,
    /// Force-sum group 0..3 (the driver uses 1 = bottom, 2 = top).
    pub group: Vec<u8>,
    /// The bonds as the engine built them; read them with [`Engine::bonds`],
    /// change a stiffness with [`Engine::set_bond_stiffness`] (the bond pass
    /// reads its own copy, `bond_arrays`, which must change with them).
    pub(super) bonds: Vec<BondRt>,
    /// The brittle law's copy of the bonds' constants, one array per field.
    bond_arrays: BondArrays,
    pub bond_area: Vec<f64>,
    pub bond_d0: Vec<f64>,
    bond_k0: Vec<[f64; 2]>,
    pub bond_broken: Vec<bool>,
    /// Softening-law state per bond (empty with the brittle law).
    pub soft: Vec<SoftState>,
    /// Which bonds act on each particle (CSR and padded rows).
    rows: BondRows,
    /// Section thickness t (m).
    pub thickness: f64,
    pub tan_phi: f64,
    pub params: EngineParams,
    pub dt_crit: f64,
    pub dt: f64,
    // ---- state ----
    /// Displacements [ux, uy, θ] (m, m, rad).
    pub u: Vec<[f64; 3]>,
    /// Half-step velocities [vx, vy, ω] (v_{n+1/2} after a step).
    pub v: Vec<[f64; 3]>,
    pub step: u64,
    pub time: f64,
    pub contacts: Vec<Contact>,
    pub breaks: Vec<BreakEvent>,
    /// Written into break events (axial strain of the driver).
    pub strain_tag: f64,
    pub contact_search: bool,
    pub rebuilds: usize,
    /// Softening law: bonds that reached the envelope with a_c G_f ≤ E_el
    /// (snap-back) and broke brittle.
    pub snap_back_bonds: usize,
    /// Softening law: bonds that entered softening.
    pub softening_bonds: usize,
    /// Σ over steps of intact bonds (for bond-steps/s).
    pub bond_steps: u64,
    pub intact: usize,
    /// Wall time (s) spent in the bond pass (with the contacts that existed
    /// before the step's breaks, alongside), breaks + the contacts they add,
    /// particle pass and corrections/ledger (profiling aid).
    pub pass_time: [f64; 4],
    /// Last step's force sums Σ Fy over particles of group g (N).
    pub group_fy: [f64; 3],
    // ---- scratch ----
    /// Bond forces (Fx, Fy, Fs) per bond, then the absent bond's two −0
    /// slots that the padded rows point to ([`BondRows::force_slots`]).
    bf: Vec<[f64; 3]>,
    acc: Vec<[f64; 3]>,
    fdamp: Vec<[f64; 3]>,
    /// The contact forces per particle; [`ExtForces`] knows whether they
    /// are all +0, so that a step whose listed contacts are all apart
    /// neither clears nor reads them.
    ext: ExtForces,
    disp_bound: f64,
    skin: f64,
    /// max(0, d0 − ri − rj) over the bonds: grid reach beyond the skin.
    max_excess: f64,
    debts: Vec<Debt>,
    #[allow(clippy::type_complexity)]
    corr_scratch: (Vec<f64>, Vec<f64>, Vec<[f64; 3]>, Vec<[f64; 3]>),
    /// Per-chunk partial sums and break lists of the passes.
    chunk_scratch: ChunkScratch,
    /// This step's bonds that reached their strength (bond order).
    broken: Vec<u32>,
    /// This step's breaks that the kinetic correction must pay: (bond, e_r).
    to_correct: Vec<(u32, f64)>,
    // ledger accumulators (J, whole thickness)
    initial: Option<f64>,
    pending: [f64; 2],
    wext: f64,
    damp: f64,
    friction: f64,
    frac_rel: f64,
    frac_corr: f64,
    frac_soft: f64,
    ledger: Ledger,
}

/// What an engine carries from one step to the next before any bond has
/// reached its strength envelope ([`Engine::prefix_state`]): displacements,
/// velocities, the contact list with its shear springs, the clock, the
/// contact search's displacement bound and the ledger's accumulators (J,
/// whole thickness). The static model (masses, bonds, G_f) is not part of
/// it: it is rebuilt from the specimen and the parameters, which is what
/// lets runs that differ only in G_f share the state.
#[derive(Debug, Clone, PartialEq)]
pub struct PrefixState {
    /// [ux, uy, θ] (m, m, rad) and half-step velocities [vx, vy, ω].
    pub u: Vec<[f64; 3]>,
    pub v: Vec<[f64; 3]>,
    pub contacts: Vec<Contact>,
    pub step: u64,
    /// s
    pub time: f64,
    pub rebuilds: usize,
    pub bond_steps: u64,
    /// Bound on the displacement since the last contact rebuild (m).
    pub disp_bound: f64,
    /// U + K at the first step (J); `None` before it.
    pub initial: Option<f64>,
    /// Damping and external work of the last step's second half, booked next step (J).
    pub pending: [f64; 2],
    pub external_work: f64,
    pub damping: f64,
    pub friction: f64,
    /// Σ Fy per force-sum group at the last step (N).
    pub group_fy: [f64; 3],
    pub ledger: Ledger,
}

/// Mass and rotational inertia of every disk: the mass of its slice of the
/// section, m = ρ π r² t (mass-scaled), I = ½ m r² (docs/method.md, 1.3).
fn particle_masses(
    spec: &Specimen,
    params: &EngineParams,
    t: f64,
) -> Result<(Vec<f64>, Vec<f64>), DemError> {
    let mat = &params.material;
    let ms = params.time_step.mass_scaling;
    let n = spec.len();
    let mut mass = Vec::with_capacity(n);
    let mut inertia = Vec::with_capacity(n);
    for (k, &r) in spec.r.iter().enumerate() {
        if !(r > 0.0 && r.is_finite() && spec.x[k].is_finite() && spec.y[k].is_finite()) {
            return Err(DemError::InvalidSpecimen(format!(
                "particle {k} has a bad radius or position"
            )));
        }
        let m = ms * mat.density * PI * r * r * t;
        mass.push(m);
        inertia.push(0.5 * m * r * r);
    }
    Ok((mass, inertia))
}

/// The bonds as the engine runs them, with their contact areas, initial
/// lengths and initial stiffnesses.
struct RuntimeBonds {
    bonds: Vec<BondRt>,
    bond_area: Vec<f64>,
    bond_d0: Vec<f64>,
    bond_k0: Vec<[f64; 2]>,
}

/// Every bond's normal, stiffnesses (the stiffness formula, eqs 1, 5, 6,
/// times α) and strengths (σ_b a_c, c a_c); bad endpoints are refused.
fn runtime_bonds(spec: &Specimen, params: &EngineParams) -> Result<RuntimeBonds, DemError> {
    let mat = &params.material;
    let n = spec.len();
    let g = mat.shear_modulus();
    let mut bonds = Vec::with_capacity(spec.bonds.len());
    let mut bond_area = Vec::with_capacity(spec.bonds.len());
    let mut bond_d0 = Vec::with_capacity(spec.bonds.len());
    let mut bond_k0 = Vec::with_capacity(spec.bonds.len());
    for (b, &[i, j]) in spec.bonds.iter().enumerate() {
        let (iu, ju) = (i as usize, j as usize);
        if iu >= n || ju >= n || iu == ju {
            return Err(DemError::InvalidSpecimen(format!(
                "bond {b} has bad endpoints"
            )));
        }
        let (dx, dy) = (spec.x[ju] - spec.x[iu], spec.y[ju] - spec.y[iu]);
        let d = (dx * dx + dy * dy).sqrt();
        if d <= 0.0 {
            return Err(DemError::InvalidSpecimen(format!(
                "bond {b} joins coincident particles"
            )));
        }
        let (ri, rj) = (spec.r[iu], spec.r[ju]);
        let (kn, ks) = mat
            .stiffness
            .bond(mat.section, mat.youngs_modulus, g, mat.alpha, ri, rj);
        let ac = mat.section.contact_area(ri.min(rj));
        bonds.push(BondRt {
            i,
            j,
            nx: dx / d,
            ny: dy / d,
            kn,
            ks,
            fn_max: mat.tensile_strength * ac,
            coh: mat.cohesion * ac,
        });
        bond_area.push(ac);
        bond_d0.push(d);
        bond_k0.push([kn, ks]);
    }
    Ok(RuntimeBonds {
        bonds,
        bond_area,
        bond_d0,
        bond_k0,
    })
}

/// The critical time step 2/√λ_max, λ_max bounded by Gershgorin's theorem
/// on M^{-1/2} K M^{-1/2} of the bonds (∞ without bonds).
fn critical_time_step(bonds: &[BondRt], mass: &[f64], inertia: &[f64], r: &[f64]) -> f64 {
    let n = mass.len();
    // critical step: Gershgorin bound of M^{-1/2} K M^{-1/2}
    let mut rows = vec![[0.0f64; 3]; n];
    for b in bonds {
        let (i, j) = (b.i as usize, b.j as usize);
        let bn = [-b.nx, -b.ny, 0.0, b.nx, b.ny, 0.0];
        let bs = [b.ny, -b.nx, -r[i], -b.ny, b.nx, -r[j]];
        let dm = [mass[i], mass[i], inertia[i], mass[j], mass[j], inertia[j]];
        for a in 0..6 {
            let mut s = 0.0;
            for c in 0..6 {
                let kac = b.kn * bn[a] * bn[c] + b.ks * bs[a] * bs[c];
                s += kac.abs() / (dm[a] * dm[c]).sqrt();
            }
            if a < 3 {
                rows[i][a] += s;
            } else {
                rows[j][a - 3] += s;
            }
        }
    }
    let lmax = rows
        .iter()
        .flat_map(|r| r.iter())
        .cloned()
        .fold(0.0, f64::max);
    if lmax > 0.0 {
        2.0 / lmax.sqrt()
    } else {
        f64::INFINITY
    }
}

/// The time step: `dt` as given or `safety` × the critical step, refused
/// above the critical step (unless `allow_unstable`).
fn time_step(params: &EngineParams, dt_crit: f64) -> Result<f64, DemError> {
    let ts = &params.time_step;
    let dt = match ts.dt {
        Some(dt) => dt,
        None => ts.safety * dt_crit,
    };
    if !dt.is_finite() {
        return Err(DemError::InvalidSpecimen(
            "no bonds: the critical time step is undefined; give an explicit dt".into(),
        ));
    }
    if dt > dt_crit && !ts.allow_unstable {
        return Err(DemError::UnstableTimeStep { dt, dt_crit });
    }
    Ok(dt)
}

impl Engine {
    /// Build the engine; all DOFs free, velocities zero.
    pub fn new(spec: &Specimen, params: &EngineParams) -> Result<Engine, DemError> {
        params.validate()?;
        let n = spec.len();
        if n == 0 {
            return Err(DemError::InvalidSpecimen("no particles".into()));
        }
        if spec.x.len() != n || spec.y.len() != n {
            return Err(DemError::InvalidSpecimen("x, y, r lengths differ".into()));
        }
        let mat = &params.material;
        let rbar = spec.mean_radius();
        let t = mat.section.thickness(rbar);
        let (mass, inertia) = particle_masses(spec, params, t)?;
        let tan_phi = mat.friction_angle_deg.to_radians().tan();
        let RuntimeBonds {
            bonds,
            bond_area,
            bond_d0,
            bond_k0,
        } = runtime_bonds(spec, params)?;
        let rows = BondRows::new(n, bonds.iter().map(|b| (b.i, b.j)));
        let dt_crit = critical_time_step(&bonds, &mass, &inertia, &spec.r);
        let dt = time_step(params, dt_crit)?;
        let contact_search = match params.contact.search {
            ContactSearch::Always => true,
            ContactSearch::Never => false,
            ContactSearch::Auto => mat.breakable(),
        };
        let nb = bonds.len();
        let max_excess = bonds
            .iter()
            .zip(&bond_d0)
            .map(|(b, &d0)| d0 - spec.r[b.i as usize] - spec.r[b.j as usize])
            .fold(0.0, f64::max);
        let pstat = (0..n)
            .map(|p| PStat {
                m: [mass[p], mass[p], inertia[p]],
                inv: [1.0 / mass[p], 1.0 / mass[p], 1.0 / inertia[p]],
                r: spec.r[p],
            })
            .collect();
        // the softening law applies no kinetic correction
        let softening = mat.bond_law == BondLaw::Softening;
        let keep_history = mat.fracture_energy.is_some() && !softening;
        let soft = if softening {
            let gf = mat.fracture_energy.unwrap_or(0.0);
            bond_area
                .iter()
                .map(|&ac| SoftState::new(ac * gf))
                .collect()
        } else {
            Vec::new()
        };
        Ok(Engine {
            n,
            x0: spec.x.clone(),
            y0: spec.y.clone(),
            r: spec.r.clone(),
            mass,
            inertia,
            pstat,
            keep_history,
            fixed: vec![0; n],
            prescribed: vec![[0.0; 3]; n],
            group: vec![0; n],
            bond_arrays: BondArrays::new(&bonds, &spec.r),
            bonds,
            bond_area,
            bond_d0,
            bond_k0,
            bond_broken: vec![false; nb],
            soft,
            thickness: t,
            tan_phi,
            params: *params,
            dt_crit,
            dt,
            u: vec![[0.0; 3]; n],
            v: vec![[0.0; 3]; n],
            step: 0,
            time: 0.0,
            contacts: Vec::new(),
            breaks: Vec::new(),
            strain_tag: 0.0,
            contact_search,
            rebuilds: 0,
            snap_back_bonds: 0,
            softening_bonds: 0,
            bond_steps: 0,
            intact: nb,
            group_fy: [0.0; 3],
            pass_time: [0.0; 4],
            bf: rows.force_slots(),
            rows,
            acc: vec![[0.0; 3]; n],
            fdamp: vec![[0.0; 3]; n],
            ext: ExtForces::new(n),
            disp_bound: f64::INFINITY,
            skin: params.contact.skin_factor * rbar,
            max_excess,
            debts: Vec::new(),
            corr_scratch: Default::default(),
            chunk_scratch: ChunkScratch::default(),
            broken: Vec::new(),
            to_correct: Vec::new(),
            initial: None,
            pending: [0.0; 2],
            wext: 0.0,
            damp: 0.0,
            friction: 0.0,
            frac_rel: 0.0,
            frac_corr: 0.0,
            frac_soft: 0.0,
            ledger: Ledger::default(),
        })
    }

    /// Whether no bond has reached its strength envelope yet: nothing has
    /// broken, started to soften or been corrected, so nothing that depends
    /// on G_f has acted.
    pub fn untouched(&self) -> bool {
        self.breaks.is_empty()
            && self.softening_bonds == 0
            && self.snap_back_bonds == 0
            && self.debts.is_empty()
            && self.frac_rel == 0.0
            && self.frac_corr == 0.0
            && self.frac_soft == 0.0
    }

    /// The evolving state between steps, while [`Engine::untouched`]; `None`
    /// once a bond has reached its envelope.
    pub fn prefix_state(&self) -> Option<PrefixState> {
        self.untouched().then(|| PrefixState {
            u: self.u.clone(),
            v: self.v.clone(),
            contacts: self.contacts.clone(),
            step: self.step,
            time: self.time,
            rebuilds: self.rebuilds,
            bond_steps: self.bond_steps,
            disp_bound: self.disp_bound,
            initial: self.initial,
            pending: self.pending,
            external_work: self.wext,
            damping: self.damp,
            friction: self.friction,
            group_fy: self.group_fy,
            ledger: self.ledger,
        })
    }

    /// Continue from `s` in an engine built from the same specimen and
    /// parameters (G_f aside) that has not stepped yet: the following steps
    /// are then bit for bit those of the run `s` was taken from.
    pub fn restore_prefix(&mut self, s: &PrefixState) -> Result<(), DemError> {
        if self.step != 0 || !self.untouched() {
            return Err(DemError::Checkpoint(
                "a prefix state restores into an engine that has not stepped".into(),
            ));
        }
        if s.u.len() != self.n || s.v.len() != self.n {
            return Err(DemError::Checkpoint(format!(
                "the prefix state holds {} particles, the specimen {}",
                s.u.len(),
                self.n
            )));
        }
        if s.contacts
            .iter()
            .any(|c| c.i as usize >= self.n || c.j as usize >= self.n)
        {
            return Err(DemError::Checkpoint(
                "the prefix state names a contact particle the specimen lacks".into(),
            ));
        }
        self.u.clone_from(&s.u);
        self.v.clone_from(&s.v);
        self.contacts.clone_from(&s.contacts);
        self.step = s.step;
        self.time = s.time;
        self.rebuilds = s.rebuilds;
        self.bond_steps = s.bond_steps;
        self.disp_bound = s.disp_bound;
        self.initial = s.initial;
        self.pending = s.pending;
        self.wext = s.external_work;
        self.damp = s.damping;
        self.friction = s.friction;
        self.group_fy = s.group_fy;
        self.ledger = s.ledger;
        Ok(())
    }

    /// Prescribe DOFs `mask` of particle p with velocities `vel` ([vx, vy, ω]).
    pub fn prescribe(&mut self, p: usize, mask: u8, vel: [f64; 3]) {
        self.fixed[p] |= mask;
        self.prescribed[p] = vel;
    }

    /// Current position of particle p.
    pub fn position(&self, p: usize) -> [f64; 2] {
        [self.x0[p] + self.u[p][0], self.y0[p] + self.u[p][1]]
    }

    /// Ledger at the last measured step.
    pub fn ledger(&self) -> Ledger {
        self.ledger
    }

    /// Intact-bond strain energy at the current displacement (J, whole thickness).
    pub fn bond_energy(&self) -> f64 {
        let u = &self.u;
        self.bonds
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let (un, us) = bond_strain(b, u, &self.r);
                match self.soft.get(k) {
                    Some(s) if s.kappa > 0.0 => {
                        let (up, uc) = (un.max(0.0), un.min(0.0));
                        0.5 * (s.secant * (b.kn * up * up + b.ks * us * us) + b.kn * uc * uc)
                            + s.slider_energy(b.ks)
                    }
                    _ => 0.5 * b.kn * un * un + 0.5 * b.ks * us * us,
                }
            })
            .sum()
    }

    fn rebuild_contacts(&mut self) {
        let n = self.n;
        let mut xs = Vec::with_capacity(n);
        let mut ys = Vec::with_capacity(n);
        for p in 0..n {
            let q = self.position(p);
            xs.push(q[0]);
            ys.push(q[1]);
        }
        // reach: generous enough for broken bonds whose d0 > ri + rj
        let pairs = grid_pairs(&xs, &ys, &self.r, self.skin + self.max_excess);
        let mut old = std::mem::take(&mut self.contacts);
        old.sort_by_key(|c| (c.i, c.j));
        // fixed blocks of the sorted pairs, joined in order: the list is the
        // sequential one whatever the thread count
        let blocks: Vec<Vec<Contact>> = pairs
            .par_chunks(CONTACT_BLOCK)
            .map(|block| self.contacts_of(block, &xs, &ys, &old))
            .collect();
        // room for the contacts breaks add before the next rebuild, as before
        let listed = blocks.iter().map(Vec::len).sum::<usize>();
        let mut new = Vec::with_capacity(listed.max(pairs.len() / 2));
        for b in &blocks {
            new.extend_from_slice(b);
        }
        self.contacts = new;
        self.rebuilds += 1;
        self.disp_bound = 0.0;
    }

    /// The contacts of candidate pairs `pairs` (sorted): each unbonded pair or
    /// broken bond within the skin of its reference distance, its shear
    /// spring carried over from `old` (sorted by pair) when it was listed.
    fn contacts_of(
        &self,
        pairs: &[(u32, u32)],
        xs: &[f64],
        ys: &[f64],
        old: &[Contact],
    ) -> Vec<Contact> {
        let mat = self.params.material;
        let g = mat.shear_modulus();
        let mut new = Vec::with_capacity(pairs.len() / 2);
        for &(i, j) in pairs {
            let (iu, ju) = (i as usize, j as usize);
            // bonded?
            let mut bonded = None;
            for &e in self.rows.row(iu) {
                let b = (e >> 1) as usize;
                let other = if e & 1 == 0 {
                    self.bonds[b].j
                } else {
                    self.bonds[b].i
                };
                if other == j {
                    bonded = Some(b);
                    break;
                }
            }
            let (d_ref, kn, ks) = match bonded {
                Some(b) if !self.bond_broken[b] => continue,
                Some(b) => (self.bond_d0[b], self.bond_k0[b][0], self.bond_k0[b][1]),
                None => {
                    let (ri, rj) = (self.r[iu], self.r[ju]);
                    let (kn, ks) =
                        mat.stiffness
                            .bond(mat.section, mat.youngs_modulus, g, mat.alpha, ri, rj);
                    (ri + rj, kn, ks)
                }
            };
            let (dx, dy) = (xs[ju] - xs[iu], ys[ju] - ys[iu]);
            if (dx * dx + dy * dy).sqrt() - d_ref >= self.skin {
                continue;
            }
            // the first listed contact of this pair, as a merge would find it
            let k = old.partition_point(|c| (c.i, c.j) < (i, j));
            let fs = match old.get(k) {
                Some(c) if (c.i, c.j) == (i, j) => c.fs,
                _ => 0.0,
            };
            new.push(Contact {
                i,
                j,
                d_ref,
                kn,
                ks,
                fs,
            });
        }
        new
    }

    /// Particles of the correction group of a broken pair: i, j and their
    /// (original) bonded neighbours, without particles with prescribed DOFs.
    pub fn correction_group(&self, i: usize, j: usize) -> Vec<u32> {
        let mut g: Vec<u32> = Vec::with_capacity(16);
        let push = |p: u32, g: &mut Vec<u32>| {
            if self.fixed[p as usize] == 0 && !g.contains(&p) {
                g.push(p);
            }
        };
        push(i as u32, &mut g);
        push(j as u32, &mut g);
        for p in [i, j] {
            for &e in self.rows.row(p) {
                let b = &self.bonds[(e >> 1) as usize];
                let other = if e & 1 == 0 { b.j } else { b.i };
                push(other, &mut g);
            }
        }
        g
    }

    /// Apply a rescaling to the full-step velocities of `group`; returns (removed, debt).
    fn apply_correction(
        &mut self,
        group: &[u32],
        l_r: f64,
        pair: Option<(u32, u32)>,
    ) -> (f64, f64) {
        let half = 0.5 * self.dt;
        // scratch buffers reused across calls (debts are paid repeatedly)
        let (mut m, mut inn, mut vf, mut old) = std::mem::take(&mut self.corr_scratch);
        m.clear();
        inn.clear();
        vf.clear();
        old.clear();
        for &p in group {
            let p = p as usize;
            m.push(self.mass[p]);
            inn.push(self.inertia[p]);
            let (v, a) = (self.v[p], self.acc[p]);
            vf.push([v[0] - half * a[0], v[1] - half * a[1], v[2] - half * a[2]]);
        }
        old.extend_from_slice(&vf);
        let pl = pair.and_then(|(i, j)| {
            let a = group.iter().position(|&p| p == i)?;
            let b = group.iter().position(|&p| p == j)?;
            let (pi, pj) = (self.position(i as usize), self.position(j as usize));
            let (dx, dy) = (pj[0] - pi[0], pj[1] - pi[1]);
            let d = (dx * dx + dy * dy).sqrt();
            Some((a, b, [dx / d, dy / d]))
        });
        let out = rescale_group(&m, &inn, &mut vf, l_r, pl);
        // The change dv of the full-step velocity is carried by v_{n+1/2} (and
        // the drift); the energy it adds to K̃ + U is exactly ΔK(v_n) once the
        // pending second half of the damping work is taken with the new v_{n+1/2}.
        for (k, &p) in group.iter().enumerate() {
            let p = p as usize;
            for c in 0..3 {
                let dv = vf[k][c] - old[k][c];
                self.v[p][c] += dv;
                self.u[p][c] += self.dt * dv;
                self.pending[0] -= 0.5 * self.dt * self.fdamp[p][c] * dv;
            }
        }
        self.corr_scratch = (m, inn, vf, old);
        (out.removed, out.debt)
    }

    /// One time step. With `measure`, the ledger is evaluated at this step.
    pub fn step(&mut self, measure: bool) -> Result<(), DemError> {
        let measure = measure || self.initial.is_none();
        if self.contact_search && self.disp_bound > 0.5 * self.skin {
            self.rebuild_contacts();
        }
        let dt = self.dt;
        let t0 = Instant::now();
        let (e_bonds, old_contacts) = self.bond_and_contact_pass(measure);
        self.bond_steps += self.intact as u64;
        let t1 = Instant::now();
        // ---- breaks (sequential, bond order) ----
        let broken = std::mem::take(&mut self.broken);
        let mut to_correct = std::mem::take(&mut self.to_correct);
        to_correct.clear();
        for &b in &broken {
            if let Some(l_r) = self.break_bond(b as usize) {
                to_correct.push((b, l_r));
            }
        }
        self.broken = broken;
        let (has_ext, e_contacts) = self.new_contact_pass(old_contacts);
        let t2 = Instant::now();
        let tot = self.particle_pass(measure, has_ext);
        let t3 = Instant::now();
        if tot.bad {
            return Err(self.find_non_finite());
        }
        self.group_fy = tot.fy;
        // the first halves of step 0 belong to the interval before the ledger starts
        let first = if self.initial.is_none() { 0.0 } else { 1.0 };
        self.damp += self.pending[0] + first * tot.damp[0];
        self.wext += self.pending[1] + first * tot.wext[0];
        self.pending = [tot.damp[1], tot.wext[1]];
        let (ke, ke_mid) = self.corrections(&to_correct, tot.ke, tot.ke_mid);
        self.to_correct = to_correct;
        if self.contact_search {
            self.disp_bound += tot.vmax2.sqrt() * dt;
        }
        if measure {
            self.record_ledger(e_bonds, e_contacts, ke, ke_mid);
        }
        let t4 = Instant::now();
        for (k, (a, b)) in [(t0, t1), (t1, t2), (t2, t3), (t3, t4)]
            .into_iter()
            .enumerate()
        {
            self.pass_time[k] += (b - a).as_secs_f64();
        }
        self.step += 1;
        self.time += dt;
        Ok(())
    }

    /// The bond pass (parallel, fixed chunks): every intact bond's forces
    /// into `bf`; its elastic energy (with `measure`); the bonds that
    /// reached their strength into `broken`, in bond order. The per-chunk
    /// sums and lists live in scratch buffers that keep their capacity, so a
    /// step allocates nothing once the lists have grown.
    ///
    /// Alongside it (`rayon::join`: this thread takes the contacts while the
    /// pool starts on the bond chunks; in turn on one thread) the contacts that
    /// existed before this step's breaks: they read only positions and
    /// velocities, which no pass of this step has changed yet. Their sums
    /// ([`OldContacts`], continued by [`Engine::new_contact_pass`] over the
    /// contacts the breaks add) are booked after the bond pass's, as when
    /// the passes ran one after the other.
    fn bond_and_contact_pass(&mut self, measure: bool) -> (f64, OldContacts) {
        let n_old = self.contacts.len();
        let old = contact_pass!(self);
        let (contacts, ext) = (&mut self.contacts, &mut self.ext);
        let bonds = BondPass {
            tan_phi: self.tan_phi,
            u: &self.u,
            r: &self.r,
            bonds: &self.bonds,
            arrays: &self.bond_arrays,
            bf: &mut self.bf[..self.bonds.len()],
            soft: &mut self.soft,
            scratch: &mut self.chunk_scratch,
        };
        let (sums, ()) = rayon::join(
            || {
                if n_old == 0 {
                    return ContactSums::default();
                }
                let sums = old.run(contacts, ext.cleared(), ContactSums::default());
                ext.wrote(sums.active);
                sums
            },
            || bonds.run(measure),
        );
        (self.reduce_bond_pass(), OldContacts { n: n_old, sums })
    }

    /// The bond pass's chunk sums and break lists, in chunk order.
    fn reduce_bond_pass(&mut self) -> f64 {
        let scratch = &self.chunk_scratch;
        let mut e_bonds = 0.0;
        if self.soft.is_empty() {
            for p in &scratch.soft {
                e_bonds += p.energy;
            }
        } else {
            for p in &scratch.soft {
                e_bonds += p.energy;
                self.frac_soft += p.dissipated;
                self.friction += p.friction;
                self.softening_bonds += p.onsets;
            }
        }
        self.broken.clear();
        for b in &scratch.broken {
            self.broken.extend_from_slice(b);
        }
        e_bonds
    }

    /// The frictional contacts the breaks of this step added (sequential,
    /// after those of [`Engine::bond_and_contact_pass`], `sums` continued):
    /// whether there are any contacts, and their elastic energy.
    fn new_contact_pass(&mut self, old: OldContacts) -> (bool, f64) {
        let OldContacts { n: n_old, sums } = old;
        if self.contacts.is_empty() {
            return (false, 0.0);
        }
        let s = if self.contacts.len() > n_old {
            let ext = if n_old == 0 {
                self.ext.cleared()
            } else {
                self.ext.forces_mut()
            };
            let pass = contact_pass!(self);
            let s = pass.run(&mut self.contacts[n_old..], ext, sums);
            self.ext.wrote(s.active - sums.active);
            s
        } else {
            sums
        };
        self.friction += s.friction;
        (!self.ext.is_clear(), s.energy)
    }
}

/// The contact forces on the particles, [Fx, Fy, Mz] per particle, and
/// whether every one is +0: a pass whose contacts are all apart (nearly
/// every step before the peak) writes nothing, so the next step need not
/// clear them and the particle pass need not add them. Adding +0 to a
/// resultant changes no bit of it (a sum that starts at +0 is never −0), so
/// the step is the same either way.
#[derive(Debug, Clone)]
struct ExtForces {
    forces: Vec<[f64; 3]>,
    clear: bool,
}

impl ExtForces {
    /// n particles' forces, all +0.
    fn new(n: usize) -> ExtForces {
        ExtForces {
            forces: vec![[0.0; 3]; n],
            clear: true,
        }
    }

    /// The forces set to +0, for a pass to add into.
    fn cleared(&mut self) -> &mut [[f64; 3]] {
        if !self.clear {
            self.forces.iter_mut().for_each(|e| *e = [0.0; 3]);
            self.clear = true;
        }
        &mut self.forces
    }

    /// The forces as they are, for a pass to continue adding into.
    fn forces_mut(&mut self) -> &mut [[f64; 3]] {
        &mut self.forces
    }

    /// A pass added `active` compressed contacts' forces (an apart one adds
    /// nothing).
    fn wrote(&mut self, active: usize) {
        self.clear &= active == 0;
    }

    fn is_clear(&self) -> bool {
        self.clear
    }

    fn forces(&self) -> &[[f64; 3]] {
        &self.forces
    }
}

/// The contacts a step's bond pass ran beside: how many (the list's first
/// `n`, those that existed before the step's breaks) and their sums so far.
struct OldContacts {
    n: usize,
    sums: ContactSums,
}

/// The bond pass's inputs and outputs, borrowed apart from the contacts so
/// that the two passes can run side by side.
struct BondPass<'a> {
    tan_phi: f64,
    u: &'a [[f64; 3]],
    /// Radii (m): the shear strain's lever arms.
    r: &'a [f64],
    bonds: &'a [BondRt],
    /// The same bonds, one array per field (the brittle law's loop).
    arrays: &'a BondArrays,
    bf: &'a mut [[f64; 3]],
    soft: &'a mut [SoftState],
    scratch: &'a mut ChunkScratch,
}

impl BondPass<'_> {
    /// Every intact bond's forces into `bf`, per chunk its energy (and with
    /// the softening law its dissipation) and the bonds that reached their
    /// strength, into the chunk scratch.
    fn run(self, measure: bool) {
        let BondPass {
            tan_phi,
            u,
            r,
            bonds,
            arrays,
            bf,
            soft,
            scratch,
        } = self;
        let chunks = bonds.len().div_ceil(BOND_CHUNK);
        if scratch.broken.len() != chunks {
            scratch.broken.resize_with(chunks, Vec::new);
            scratch.soft.resize(chunks, SoftChunk::default());
        }
        if soft.is_empty() {
            bf.par_chunks_mut(BOND_CHUNK)
                .zip(scratch.soft.par_iter_mut())
                .zip(scratch.broken.par_iter_mut())
                .enumerate()
                .for_each(|(c, ((out, sums), broken))| {
                    broken.clear();
                    let base = c * BOND_CHUNK;
                    let bonds = arrays.chunk(base, BOND_CHUNK);
                    sums.energy = if measure {
                        bond_chunk::<true>(bonds, out, u, tan_phi, base, broken)
                    } else {
                        bond_chunk::<false>(bonds, out, u, tan_phi, base, broken)
                    };
                });
        } else {
            bf.par_chunks_mut(BOND_CHUNK)
                .zip(bonds.par_chunks(BOND_CHUNK))
                .zip(soft.par_chunks_mut(BOND_CHUNK))
                .zip(scratch.soft.par_iter_mut())
                .zip(scratch.broken.par_iter_mut())
                .enumerate()
                .for_each(|(c, ((((out, bonds), soft), sums), broken))| {
                    broken.clear();
                    let base = c * BOND_CHUNK;
                    *sums = if measure {
                        soft_chunk::<true>(bonds, soft, out, (u, r), tan_phi, base, broken)
                    } else {
                        soft_chunk::<false>(bonds, soft, out, (u, r), tan_phi, base, broken)
                    };
                });
        }
    }
}

/// What the contact law reads of the particles (positions x0 + u, radii,
/// half-step velocities) and its constants.
struct ContactPass<'a> {
    dt: f64,
    mu: f64,
    x0: &'a [f64],
    y0: &'a [f64],
    u: &'a [[f64; 3]],
    r: &'a [f64],
    v: &'a [[f64; 3]],
}

impl ContactPass<'_> {
    /// `contacts`' forces added into `ext` in list order, `sums` continued.
    fn run(
        &self,
        contacts: &mut [Contact],
        ext: &mut [[f64; 3]],
        sums: ContactSums,
    ) -> ContactSums {
        // cut to the particle count, so one check of an index covers all three
        let n = self.r.len();
        let (x0, y0, u) = (&self.x0[..n], &self.y0[..n], &self.u[..n]);
        contact_forces(
            contacts,
            |p| [x0[p] + u[p][0], y0[p] + u[p][1]],
            self.r,
            self.v,
            (self.dt, self.mu),
            ext,
            sums,
        )
    }
}

impl Engine {
    /// The particle pass (parallel gather, kick, drift) and its sums,
    /// reduced in chunk order.
    fn particle_pass(&mut self, measure: bool, has_ext: bool) -> Sums {
        let dt = self.dt;
        let alpha = self.params.damping.local;
        let beta = self.params.damping.viscous;
        let (bf, rows) = (&self.bf, &self.rows);
        let pstat = &self.pstat;
        let hist = self.keep_history;
        let (fixed, pres, group, ext) = (
            &self.fixed,
            &self.prescribed,
            &self.group,
            self.ext.forces(),
        );
        let ctx = PCtx {
            alpha,
            beta,
            dt,
            has_ext,
            hist,
            measure,
            bf,
            rows,
            pstat,
            fixed,
            pres,
            group,
            ext,
        };
        let sums = &mut self.chunk_scratch.sums;
        sums.resize(self.u.len().div_ceil(PART_CHUNK), Sums::default());
        self.u
            .par_chunks_mut(PART_CHUNK)
            .zip(self.v.par_chunks_mut(PART_CHUNK))
            .zip(self.acc.par_chunks_mut(PART_CHUNK))
            .zip(self.fdamp.par_chunks_mut(PART_CHUNK))
            .zip(sums.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((((uc, vc), ac), dc), out))| {
                let state = ChunkState {
                    u: uc,
                    v: vc,
                    acc: ac,
                    fdamp: dc,
                };
                *out = ctx.chunk(c * PART_CHUNK, state)
            });
        let mut tot = Sums::default();
        for s in sums.iter() {
            for h in 0..2 {
                tot.damp[h] += s.damp[h];
                tot.wext[h] += s.wext[h];
            }
            tot.ke += s.ke;
            tot.ke_mid += s.ke_mid;
            for g in 0..3 {
                tot.fy[g] += s.fy[g];
            }
            tot.vmax2 = tot.vmax2.max(s.vmax2);
            tot.bad |= s.bad;
        }
        tot
    }

    /// The fracture-energy correction of this step's breaks (bond order),
    /// then the debts every `debt_interval` steps (eqs 10–11); returns the
    /// kinetic energies after them.
    fn corrections(&mut self, to_correct: &[(u32, f64)], ke: f64, ke_mid: f64) -> (f64, f64) {
        let (mut ke, mut ke_mid) = (ke, ke_mid);
        for &(b, l_r) in to_correct {
            let (i, j) = (self.bonds[b as usize].i, self.bonds[b as usize].j);
            let group = self.correction_group(i as usize, j as usize);
            let (removed, debt) = self.apply_correction(&group, l_r, Some((i, j)));
            self.frac_corr += removed;
            ke -= removed;
            ke_mid -= removed;
            if debt > 0.0 {
                self.debts.push(Debt {
                    group,
                    remaining: debt,
                });
            }
        }
        let every = self.params.debt_interval.max(1) as u64;
        if !self.debts.is_empty() && self.step.is_multiple_of(every) {
            let mut debts = std::mem::take(&mut self.debts);
            for d in debts.iter_mut() {
                let (removed, debt) = self.apply_correction(&d.group, d.remaining, None);
                self.frac_corr += removed;
                ke -= removed;
                ke_mid -= removed;
                d.remaining = debt;
            }
            debts.retain(|d| d.remaining > 0.0);
            self.debts = debts;
        }
        (ke, ke_mid)
    }

    /// The energy ledger at this step (per thickness, J/m) and its closure.
    fn record_ledger(&mut self, e_bonds: f64, e_contacts: f64, ke: f64, ke_mid: f64) {
        let it = 1.0 / self.thickness;
        let u_el = e_bonds + e_contacts;
        if self.initial.is_none() {
            self.initial = Some(u_el + ke);
        }
        let init = self.initial.unwrap_or(0.0);
        let mut l = Ledger {
            initial: init * it,
            external_work: self.wext * it,
            elastic_bonds: e_bonds * it,
            elastic_contacts: e_contacts * it,
            kinetic: ke * it,
            kinetic_mid: ke_mid * it,
            damping: self.damp * it,
            fracture_released: self.frac_rel * it,
            fracture_correction: self.frac_corr * it,
            fracture_softening: self.frac_soft * it,
            friction: self.friction * it,
            unpaid_debt: self.debts.iter().map(|d| d.remaining).sum::<f64>() * it,
            closure: 0.0,
        };
        let input = l.initial + l.external_work;
        let stored = l.elastic() + l.kinetic + l.damping + l.fracture() + l.friction;
        let scale = input.abs().max(stored.abs());
        l.closure = if scale > 0.0 {
            (input - stored) / scale
        } else {
            0.0
        };
        self.ledger = l;
    }

    /// Break bond b now; returns L_r when the correction is on. With the
    /// softening law a fully softened bond keeps only its compressive normal
    /// spring and its slider (mode from onset, σ from that spring, τ from the
    /// slider), both handed on to the contact; a bond that never softened is
    /// a snap-back; neither gets the kinetic correction.
    fn break_bond(&mut self, b: usize) -> Option<f64> {
        let bd = self.bonds[b];
        let (un, us) = bond_strain(&bd, &self.u, &self.r);
        // (slider force, its stored energy), handed on to the contact
        let (mut slider, mut e_slider) = (0.0, 0.0);
        let softened = match self.soft.get_mut(b) {
            Some(s) if s.kappa > 0.0 => {
                let mode = s.mode;
                s.kappa = 0.0;
                e_slider = s.slider_energy(bd.ks);
                slider = std::mem::take(&mut s.friction_force);
                Some(mode)
            }
            Some(_) => {
                self.snap_back_bonds += 1;
                None
            }
            None => None,
        };
        let (f_n, f_s, mode, e_spring) = match softened {
            Some(mode) => {
                let uc = un.min(0.0);
                (bd.kn * uc, slider, mode, 0.5 * bd.kn * uc * uc + e_slider)
            }
            None => {
                let (f_n, f_s) = (bd.kn * un, bd.ks * us);
                let mode = if f_n > bd.fn_max {
                    BreakMode::Tension
                } else {
                    BreakMode::Shear
                };
                (
                    f_n,
                    f_s,
                    mode,
                    0.5 * bd.kn * un * un + 0.5 * bd.ks * us * us,
                )
            }
        };
        let (i, j) = (bd.i as usize, bd.j as usize);
        let (pi, pj) = (self.position(i), self.position(j));
        let (dx, dy) = (pj[0] - pi[0], pj[1] - pi[1]);
        let d = (dx * dx + dy * dy).sqrt();
        let nrm = [dx / d, dy / d];
        let mut contact = self.broken_bond_contact(b);
        contact.fs = slider;
        let kept = contact_energy(&contact, d);
        self.contacts.push(contact);
        let e_rel = e_spring - kept;
        self.frac_rel += e_rel;
        let ac = self.bond_area[b];
        let residual = if self.soft.is_empty() {
            self.params
                .material
                .fracture_energy
                .map(|gf| ac * gf - e_rel)
        } else {
            None
        };
        let it = 1.0 / self.thickness;
        let (ri, rj) = (self.r[i], self.r[j]);
        let off = ri + 0.5 * (d - ri - rj);
        self.breaks.push(BreakEvent {
            bond: b as u32,
            i: bd.i,
            j: bd.j,
            step: self.step,
            time: self.time,
            axial_strain: self.strain_tag,
            mode,
            point: [pi[0] + off * nrm[0], pi[1] + off * nrm[1]],
            normal: nrm,
            contact_area: ac,
            sigma: f_n / ac,
            tau: f_s.abs() / ac,
            e_spring: e_spring * it,
            e_released: e_rel * it,
            residual: residual.map(|x| x * it),
        });
        self.remove_spring(b);
        residual
    }

    /// The compression-only frictional contact a broken bond becomes: its
    /// own stiffness (α included), active below its initial length.
    fn broken_bond_contact(&self, b: usize) -> Contact {
        let bd = &self.bonds[b];
        Contact {
            i: bd.i,
            j: bd.j,
            d_ref: self.bond_d0[b],
            kn: self.bond_k0[b][0],
            ks: self.bond_k0[b][1],
            fs: 0.0,
        }
    }

    /// The bonds (endpoints, normals, stiffness and strengths; a removed
    /// spring's stiffness is 0 and its strengths ∞).
    pub fn bonds(&self) -> &[BondRt] {
        &self.bonds
    }

    /// Bond b's normal and shear stiffness (N/m) set to `kn`, `ks`, in the
    /// bond list, in the bond pass's arrays, and as the stiffness its contact
    /// takes over if it breaks. The time step is not recomputed: a caller
    /// that stiffens bonds past the critical step gets the blow-up it asked
    /// for (reported as [`DemError::NonFinite`]).
    pub fn set_bond_stiffness(&mut self, b: usize, kn: f64, ks: f64) {
        let k = &mut self.bonds[b];
        k.kn = kn;
        k.ks = ks;
        self.bond_k0[b] = [kn, ks];
        self.bond_arrays.set(b, &self.bonds[b]);
    }

    /// Take bond b's spring out of the network.
    fn remove_spring(&mut self, b: usize) {
        let k = &mut self.bonds[b];
        k.kn = 0.0;
        k.ks = 0.0;
        k.fn_max = f64::INFINITY;
        k.coh = f64::INFINITY;
        self.bond_arrays.set(b, &self.bonds[b]);
        self.bf[b] = [0.0; 3];
        self.bond_broken[b] = true;
        self.intact -= 1;
    }

    /// Remove bond b before the run (a notch): no break event, no fracture
    /// energy; the pair keeps the compression-only frictional contact of a
    /// broken bond so that it cannot interpenetrate.
    pub fn cut_bond(&mut self, b: usize) {
        if self.bond_broken[b] {
            return;
        }
        let contact = self.broken_bond_contact(b);
        self.contacts.push(contact);
        self.remove_spring(b);
    }

    fn find_non_finite(&self) -> DemError {
        const NAMES: [[&str; 3]; 3] = [
            ["vx", "vy", "omega"],
            ["ux", "uy", "theta"],
            ["ax", "ay", "alpha"],
        ];
        for p in 0..self.n {
            for (q, arr) in [&self.v[p], &self.u[p], &self.acc[p]].iter().enumerate() {
                for k in 0..3 {
                    if !arr[k].is_finite() {
                        return DemError::NonFinite {
                            step: self.step,
                            particle: p,
                            quantity: NAMES[q][k],
                        };
                    }
                }
            }
        }
        DemError::NonFinite {
            step: self.step,
            particle: 0,
            quantity: "force",
        }
    }
}

#[inline(always)]
fn bond_strain(b: &BondRt, u: &[[f64; 3]], r: &[f64]) -> (f64, f64) {
    let (ui, uj) = (u[b.i as usize], u[b.j as usize]);
    let (dx, dy) = (uj[0] - ui[0], uj[1] - ui[1]);
    // docs/method.md, section 1: un = n·Δu, us = t·Δu − ri θi − rj θj, t = (−ny, nx)
    let un = b.nx * dx + b.ny * dy;
    let (ri, rj) = (r[b.i as usize], r[b.j as usize]);
    let us = -b.ny * dx + b.nx * dy - ri * ui[2] - rj * uj[2];
    (un, us)
}

/// Per-bond forces of one chunk: out\[b\] = [Fx, Fy, Fs] with (Fx, Fy) the force
/// on particle i (j gets the opposite) and Fs the shear force (moment Fs·r on
/// both), by [`bond_forces`]; its breaks (tension first, then Mohr–Coulomb)
/// into `broken` in bond order, and with `E` the intact bonds' energy summed
/// in bond order.
#[inline(never)]
fn bond_chunk<const E: bool>(
    bonds: BondChunk<'_>,
    out: &mut [[f64; 3]],
    u: &[[f64; 3]],
    tan_phi: f64,
    base: usize,
    broken: &mut Vec<u32>,
) -> f64 {
    let m = bonds.len();
    let mut broke = [0u8; BOND_CHUNK];
    let broke = &mut broke[..m];
    let mut energy = 0.0;
    let any = if E {
        let mut e = [0.0f64; BOND_CHUNK];
        let e = &mut e[..m];
        let force = &mut *out;
        let any = bond_forces::<true>(
            bonds,
            u,
            tan_phi,
            BondOut {
                force,
                energy: e,
                broke,
            },
        );
        for (ek, &bk) in e.iter().zip(broke.iter()) {
            if bk == 0 {
                energy += *ek;
            }
        }
        any
    } else {
        let force = &mut *out;
        bond_forces::<false>(
            bonds,
            u,
            tan_phi,
            BondOut {
                force,
                energy: &mut [],
                broke,
            },
        )
    };
    if any {
        for (k, &bk) in broke.iter().enumerate() {
            if bk != 0 {
                broken.push((base + k) as u32);
            }
        }
    }
    energy
}

/// Partial sums of one chunk of the softening-law bond pass.
#[derive(Debug, Clone, Copy, Default)]
struct SoftChunk {
    energy: f64,
    dissipated: f64,
    friction: f64,
    onsets: usize,
}

/// [`bond_chunk`] with the softening law ([`softening_force`]): the bond
/// states of the chunk are updated in place (each bond is independent);
/// snap-back and fully softened bonds are pushed to `broken` in bond order.
#[inline(never)]
fn soft_chunk<const E: bool>(
    bonds: &[BondRt],
    soft: &mut [SoftState],
    out: &mut [[f64; 3]],
    (u, r): (&[[f64; 3]], &[f64]),
    tan_phi: f64,
    base: usize,
    broken: &mut Vec<u32>,
) -> SoftChunk {
    let mut energy = 0.0;
    let mut dissipated = 0.0;
    let mut friction = 0.0;
    let mut onsets = 0;
    for (k, ((b, s), o)) in bonds
        .iter()
        .zip(soft.iter_mut())
        .zip(out.iter_mut())
        .enumerate()
    {
        let (un, us) = bond_strain(b, u, r);
        let SoftForce {
            f_n,
            f_s,
            dissipated: diss,
            friction: fric,
            event: ev,
        } = softening_force(b, s, un, us, tan_phi);
        dissipated += diss;
        friction += fric;
        match ev {
            SoftEvent::SnapBack | SoftEvent::Softened => {
                broken.push((base + k) as u32);
                *o = [0.0; 3];
                continue;
            }
            SoftEvent::Onset => onsets += 1,
            SoftEvent::None => {}
        }
        if E {
            // the damaged secant's energy plus the slider's
            energy += 0.5 * (f_n * un + (f_s - s.friction_force) * us) + s.slider_energy(b.ks);
        }
        *o = [f_n * b.nx - f_s * b.ny, f_n * b.ny + f_s * b.nx, f_s];
    }
    SoftChunk {
        energy,
        dissipated,
        friction,
        onsets,
    }
}
