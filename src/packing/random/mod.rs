//! Dense random packings at a prescribed packing fraction φ.
//!
//! # Method
//! 1. Radii: stratified sample of the distribution, shuffled, scaled to the
//!    exact φ when φ is prescribed ([`super::radius`]). φ is therefore fixed
//!    before any motion: the relaxation moves centres only.
//! 2. Area-stratified random placement: the box is cut into b_x × b_y blocks
//!    of equal area holding ≈ 1 disk each, visited in serpentine order; the
//!    shuffled disks are dealt along that path by cumulative disk area (disk k
//!    goes to block ⌊(A_<k + a_k/2) / A · n_blocks⌋) and placed uniformly at
//!    random inside its block. Every union of blocks then holds its share of
//!    Σ π r² to within a few disk areas: no density fluctuation at scales
//!    above the block size, which an unstratified (Poisson) start would leave
//!    and which gradient relaxation removes only over ∝ L² iterations.
//! 3. Relaxation: FIRE 2.0 (Bitzek et al. 2006; Guénolé et al. 2020)
//!    minimisation of the harmonic overlap energy
//!    U = Σ_pairs ½ max(0, r_i + r_j − d_ij)² + Σ_walls ½ max(0, r_i − g_iw)²
//!    (g_iw = centre-to-wall distance; walls at x = 0, W and y = 0, H), unit
//!    stiffness and mass, FIRE 2.0's parameters (N_delay 20, α_start 0.25),
//!    a per-step displacement cap of 0.07 r̄, on a Verlet list (skin 1 r̄)
//!    built on a cell grid and rebuilt when the two largest displacements
//!    since the last build exceed the skin (`relax`). At force
//!    balance the overlaps δ_ij = f_ij / k are as uniform as the contact
//!    forces of a compressed random packing; the rough initial overlaps are
//!    gone. Above jamming (φ_J ≈ 0.84 for equal disks, a little more for
//!    polydisperse) the energy minimum is a connected compressed network;
//!    below it the disks separate, which is reported as
//!    [`PackingError::Unjammed`] rather than handing on a cloud of rattlers.
//!    Test: converge to RMS force ≤ τ r̄ (τ = `force_tol`); if the mean
//!    overlap is then < 10 τ r̄, converge further to τ' = τ/100; the packing
//!    is unjammed when more than 20 % of the disks have fewer than 3 contacts
//!    (walls included) with overlap > τ' r̄, or the mean contact overlap is
//!    < τ r̄ (= 1e-3 r̄ by default). Measured: equal disks at φ = 0.84 and
//!    0.85 are refused (25–29 % such disks, mean overlap 1–2e-4 r̄: a
//!    marginal network), 0.86 passes (9 %, 0.011 r̄); the compression
//!    specimen's distribution passes from 0.84 (4 %, 0.002 r̄).
//!
//! Cost: O(N) per iteration; the iteration count is set by the force
//! tolerance and grows slowly with N (measured, equal disks at φ = 1, seeds
//! 1–3: τ = 1e-3: 300–420 iterations for 6 000 disks, 420–550 for 50 000
//! (6 seeds); τ = 1e-2: 125–135 for 50 000; τ = 1e-4: 1 700–1 900).
//! One iteration is the pair-force loop (`pair_kernel`, vectorised with
//! AVX2 where the CPU has it, bit-identical to the scalar build), the
//! blocked scatter, one fused FIRE pass, and a list rebuild every ≈ 9
//! iterations; its measured cost is in the packing bench report
//! (`bpmcal bench --only packing`, bench/REPORT-packing.md).
//! Work is split into fixed id blocks, never by thread, so results are
//! bit-identical on any thread count.
//!
//! Why not an advancing-front (Feng–Han–Owen) packing: it is O(N) but makes
//! non-overlapping packings below jamming (φ ≈ 0.82–0.86), needs a radius
//! scaling plus exactly this relaxation to reach the paper's φ = 1 anyway,
//! and its front closure at the box walls leaves density defects.

mod pair_kernel;
mod relax;

use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};

use crate::model::Specimen;

use super::bonds::build_specimen;
use super::radius::{sample_radii, RadiusDistribution, Size};
use super::{check_positive, check_tol, PackingError};
use relax::System;

/// Relaxation controls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxParams {
    /// Iteration cap.
    pub max_iterations: usize,
    /// Convergence: RMS force (Σ |F_i|² / N)^½ ≤ force_tol · k · r̄ (k = 1),
    /// i.e. the RMS unbalanced overlap is `force_tol` mean radii (at φ = 1 the
    /// mean overlap is ≈ 0.1 r̄, so 1e-3 leaves ≈ 1 % force imbalance).
    pub force_tol: f64,
}

impl Default for RelaxParams {
    /// force_tol = 1e-3: N_c ≈ 0.5 % below its long-relaxation limit
    /// (50 000 equal disks at φ = 1, seeds 1–3: 5.727–5.748 against
    /// 5.757–5.776 at 1e-4, which takes 3.5× longer).
    fn default() -> Self {
        RelaxParams {
            max_iterations: 20_000,
            force_tol: 1e-3,
        }
    }
}

impl RelaxParams {
    /// force_tol = 1e-2: ≈ 4× fewer iterations than the default; the network
    /// is not yet settled (50 000 equal disks at φ = 1, seeds 1–3: N_c
    /// 5.59–5.61, 3 % below the default's). For speed runs and previews, not
    /// for the α calibration.
    pub fn fast() -> Self {
        RelaxParams {
            max_iterations: 20_000,
            force_tol: 1e-2,
        }
    }
}

/// Parameters of the `random` method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomParams {
    /// Specimen width W (m).
    pub width: f64,
    /// Specimen height H (m).
    pub height: f64,
    /// Radius distribution.
    pub radii: RadiusDistribution,
    /// Particle count and/or packing fraction.
    pub size: Size,
    /// ChaCha8 seed.
    pub seed: u64,
    /// Bond tolerance: bond when d ≤ (r_i + r_j)(1 + tol).
    pub tol: f64,
    /// Relaxation controls.
    pub relax: RelaxParams,
}

/// What the relaxation did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxReport {
    /// FIRE iterations run.
    pub iterations: usize,
    /// Final RMS force / r̄ (RMS unbalanced overlap in mean radii).
    pub rms_force: f64,
    /// Final max_i |F_i| / r̄ (largest unbalanced overlap in mean radii).
    pub max_force: f64,
    /// `rms_force ≤ force_tol` was reached.
    pub converged: bool,
    /// Verlet-list rebuilds.
    pub rebuilds: usize,
    /// Share of particles with fewer than 3 load-bearing contacts
    /// (particle or wall, overlap > force_tol · r̄).
    pub rattler_share: f64,
    /// Mean overlap / r̄ over load-bearing particle contacts.
    pub mean_overlap: f64,
}

/// Random packing; see the module docs.
pub fn random(p: &RandomParams) -> Result<Specimen, PackingError> {
    random_with_report(p).map(|(s, _)| s)
}

/// Random packing and its relaxation report.
pub fn random_with_report(p: &RandomParams) -> Result<(Specimen, RelaxReport), PackingError> {
    check_positive("width", p.width)?;
    check_positive("height", p.height)?;
    check_tol(p.tol)?;
    check_positive("force_tol", p.relax.force_tol)?;
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let r = sample_radii(&p.radii, p.size, p.width, p.height, &mut rng)?;
    let r_max = r.iter().fold(0.0f64, |a, &b| a.max(b));
    if 2.0 * r_max > p.width.min(p.height) {
        return Err(PackingError::SpecimenTooSmall {
            width: p.width,
            height: p.height,
            radius: r_max,
        });
    }
    let phi = r
        .iter()
        .map(|ri| std::f64::consts::PI * ri * ri)
        .sum::<f64>()
        / (p.width * p.height);
    if phi > 1.2 {
        return Err(PackingError::FractionOutOfRange(phi));
    }
    let (x, y) = place(&r, p.width, p.height, &mut rng);
    let mut sys = System::new(x, y, r, p.width, p.height);
    let report = sys.relax(&p.relax);
    // module docs, step 3: unjammed test
    if report.rattler_share > 0.2 || report.mean_overlap < p.relax.force_tol {
        return Err(PackingError::Unjammed {
            fraction: phi,
            rattler_share: 100.0 * report.rattler_share,
            mean_overlap: report.mean_overlap,
        });
    }
    let (x, y, r) = sys.into_xyr();
    Ok((build_specimen(p.width, p.height, x, y, r, p.tol), report))
}

/// Area-stratified random placement (module docs, step 2).
fn place<R: Rng>(r: &[f64], width: f64, height: f64, rng: &mut R) -> (Vec<f64>, Vec<f64>) {
    let n = r.len();
    let side = (PER_BLOCK * width * height / n as f64).sqrt();
    let bx = ((width / side).round() as usize).max(1);
    let by = ((height / side).round() as usize).max(1);
    let blocks = bx * by;
    let (sx, sy) = (width / bx as f64, height / by as f64);
    let total: f64 = r.iter().map(|ri| ri * ri).sum();
    let (mut x, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut cum = 0.0;
    for &ri in r {
        let mid = cum + 0.5 * ri * ri;
        cum += ri * ri;
        let b = ((mid / total * blocks as f64) as usize).min(blocks - 1);
        let (row, k) = (b / bx, b % bx);
        let col = if row % 2 == 0 { k } else { bx - 1 - k };
        x.push((col as f64 + 0.5 + JITTER * (rng.random::<f64>() - 0.5)) * sx);
        y.push((row as f64 + 0.5 + JITTER * (rng.random::<f64>() - 0.5)) * sy);
    }
    (x, y)
}

/// Mean disks per placement block.
const PER_BLOCK: f64 = 1.0;
/// Jitter amplitude inside a block (1 = uniform over the block).
const JITTER: f64 = 1.0;
