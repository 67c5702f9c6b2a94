//! Dense random packings at a prescribed packing fraction φ (issue 3).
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
//!    stiffness and mass, on a Verlet list (skin 0.5 r̄) built on a cell grid
//!    and rebuilt when a disk has moved more than half the skin. At force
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
//! tolerance and grows slowly with N (measured, equal disks at φ = 1:
//! τ = 1e-3: 490 iterations for 6 000 disks, 920 for 50 000; τ = 1e-2: 160
//! for 50 000 and 1 000 000; τ = 1e-4: 1 250 and 3 350).
//! The FIRE update and force sums run sequentially in id order; the bond
//! search and Verlet-list build are parallel over fixed id blocks whose
//! results are concatenated in order, so results are bit-identical on any
//! thread count.
//!
//! Why not an advancing-front (Feng–Han–Owen) packing: it is O(N) but makes
//! non-overlapping packings below jamming (φ ≈ 0.82–0.86), needs a radius
//! scaling plus exactly this relaxation to reach the paper's φ = 1 anyway,
//! and its front closure at the box walls leaves density defects.

use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};
use rayon::prelude::*;

use crate::model::Specimen;

use super::bonds::build_specimen;
use super::grid::CellGrid;
use super::radius::{sample_radii, RadiusDistribution, Size};
use super::{check_positive, check_tol, PackingError};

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
    /// (50 000 equal disks at φ = 1: 5.745 against 5.776 at 1e-4).
    fn default() -> Self {
        RelaxParams {
            max_iterations: 20_000,
            force_tol: 1e-3,
        }
    }
}

impl RelaxParams {
    /// force_tol = 1e-2: ≈ 6× fewer iterations than the default; the network
    /// is not yet settled (50 000 equal disks at φ = 1: N_c 5.52, 4 % below
    /// the converged value; mean overlap 0.116 r̄ against 0.105). For speed
    /// runs and previews, not for the α calibration.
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
    let System { x, y, r, .. } = sys;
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
/// Particles per parallel Verlet-list block.
const LIST_BLOCK: usize = 8192;
/// Verlet skin in mean radii.
const SKIN: f64 = 0.5;

/// FIRE 2.0 constants (Guénolé et al. 2020, table 1), time in units √(m/k).
const DT_START: f64 = 0.1;
const DT_MAX: f64 = 0.6;
const DT_MIN: f64 = 0.002;
const N_DELAY: usize = 5;
const F_INC: f64 = 1.1;
const F_DEC: f64 = 0.5;
const ALPHA_START: f64 = 0.1;
const F_ALPHA: f64 = 0.99;

/// FIRE state: time step, mixing factor, downhill steps in a row.
#[derive(Debug, Clone, Copy)]
struct Fire {
    dt: f64,
    alpha: f64,
    n_pos: usize,
}

impl Default for Fire {
    fn default() -> Self {
        Fire {
            dt: DT_START,
            alpha: ALPHA_START,
            n_pos: 0,
        }
    }
}

/// Disk system under harmonic overlap forces, state in plain arrays.
struct System {
    width: f64,
    height: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    r: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    /// Verlet list: pairs (pi[k], pj[k]), pi < pj, in id order.
    pi: Vec<u32>,
    pj: Vec<u32>,
    /// Row starts of the list: pairs of i are `start[i]..start[i + 1]`.
    start: Vec<u32>,
    /// Packed (x, y, r) and force scratch for the pair loop (cache locality).
    q: Vec<[f64; 3]>,
    f: Vec<[f64; 2]>,
    /// Positions at the last list build.
    x_ref: Vec<f64>,
    y_ref: Vec<f64>,
    skin: f64,
    r_mean: f64,
}

impl System {
    fn new(x: Vec<f64>, y: Vec<f64>, r: Vec<f64>, width: f64, height: f64) -> Self {
        let n = r.len();
        let r_mean = r.iter().sum::<f64>() / n as f64;
        System {
            width,
            height,
            x_ref: x.clone(),
            y_ref: y.clone(),
            x,
            y,
            r,
            vx: vec![0.0; n],
            vy: vec![0.0; n],
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            pi: Vec::new(),
            pj: Vec::new(),
            start: vec![0; n + 1],
            q: vec![[0.0; 3]; n],
            f: vec![[0.0; 2]; n],
            skin: SKIN * r_mean,
            r_mean,
        }
    }

    /// Verlet list of pairs with d < r_i + r_j + skin (cell grid, O(N)).
    fn build_list(&mut self) {
        let r_max = self.r.iter().fold(0.0f64, |a, &b| a.max(b));
        let grid = CellGrid::new(
            &self.x,
            &self.y,
            self.width,
            self.height,
            2.0 * r_max + self.skin,
        );
        self.pi.clear();
        self.pj.clear();
        for (k, q) in self.q.iter_mut().enumerate() {
            *q = [self.x[k], self.y[k], self.r[k]];
        }
        let n = self.r.len();
        let (q, skin, w, h) = (&self.q, self.skin, self.width, self.height);
        let blocks: Vec<Vec<[u32; 2]>> = (0..n.div_ceil(LIST_BLOCK))
            .into_par_iter()
            .map(|b| {
                let range = b * LIST_BLOCK..((b + 1) * LIST_BLOCK).min(n);
                list_block(&grid, q, skin, w, h, range)
            })
            .collect();
        for [i, j] in blocks.into_iter().flatten() {
            self.pi.push(i);
            self.pj.push(j);
        }
        self.start.iter_mut().for_each(|s| *s = 0);
        for &i in &self.pi {
            self.start[i as usize + 1] += 1;
        }
        for i in 0..self.r.len() {
            self.start[i + 1] += self.start[i];
        }
        self.x_ref.copy_from_slice(&self.x);
        self.y_ref.copy_from_slice(&self.y);
    }

    /// Rebuilds the list when the two largest displacements since the last
    /// build sum to more than the skin (only then can a pair outside the list
    /// have come into contact).
    fn maybe_rebuild(&mut self) -> bool {
        let (mut m1, mut m2) = (0.0f64, 0.0f64);
        for k in 0..self.r.len() {
            let (dx, dy) = (self.x[k] - self.x_ref[k], self.y[k] - self.y_ref[k]);
            let d2 = dx * dx + dy * dy;
            if d2 > m2 {
                (m1, m2) = if d2 > m1 { (d2, m1) } else { (m1, d2) };
            }
        }
        let moved = m1.sqrt() + m2.sqrt() > self.skin;
        if moved {
            self.build_list();
        }
        moved
    }

    /// Harmonic overlap forces (k = 1): for each i in id order its pairs
    /// (i, j > i) in list order, then its walls.
    fn forces(&mut self) {
        for (k, q) in self.q.iter_mut().enumerate() {
            *q = [self.x[k], self.y[k], self.r[k]];
        }
        self.f.iter_mut().for_each(|f| *f = [0.0; 2]);
        let (q, f) = (&self.q, &mut self.f);
        for i in 0..q.len() {
            let [xi, yi, ri] = q[i];
            let (mut fxi, mut fyi) = (0.0, 0.0);
            let row = self.start[i] as usize..self.start[i + 1] as usize;
            for &j in &self.pj[row] {
                let j = j as usize;
                let [xj, yj, rj] = q[j];
                let (dx, dy) = (xj - xi, yj - yi);
                let reach = ri + rj;
                let d2 = dx * dx + dy * dy;
                if d2 >= reach * reach {
                    continue;
                }
                let (nx, ny, d) = normal(dx, dy, d2, i, j);
                let delta = reach - d;
                fxi -= delta * nx;
                fyi -= delta * ny;
                f[j][0] += delta * nx;
                f[j][1] += delta * ny;
            }
            fxi += (ri - xi).max(0.0) - (xi + ri - self.width).max(0.0);
            fyi += (ri - yi).max(0.0) - (yi + ri - self.height).max(0.0);
            f[i][0] += fxi;
            f[i][1] += fyi;
        }
        for (k, fk) in self.f.iter().enumerate() {
            self.fx[k] = fk[0];
            self.fy[k] = fk[1];
        }
    }

    /// (Σ |F_i|² / N)^½.
    fn rms_force(&self) -> f64 {
        ((dot(&self.fx, &self.fx) + dot(&self.fy, &self.fy)) / self.r.len() as f64).sqrt()
    }

    /// max_i |F_i|.
    fn max_force(&self) -> f64 {
        let m2 = self
            .fx
            .iter()
            .zip(&self.fy)
            .fold(0.0f64, |a, (fx, fy)| a.max(fx * fx + fy * fy));
        m2.sqrt()
    }

    /// FIRE 2.0 with semi-implicit Euler (module docs, step 3) until the
    /// RMS force is ≤ force_tol · r̄. When the mean overlap is then within
    /// 10 × the tolerance (a packing at or below jamming, where "balanced"
    /// and "barely touching" cannot be told apart), relaxation continues to a
    /// 100 × tighter tolerance before the contact census.
    fn relax(&mut self, params: &RelaxParams) -> RelaxReport {
        self.build_list();
        self.forces();
        let mut fire = Fire::default();
        let (mut it, mut rebuilds) = (0usize, 0usize);
        let mut tol = params.force_tol * self.r_mean;
        let mut rms = self.run_fire(
            &mut fire,
            tol,
            params.max_iterations,
            &mut it,
            &mut rebuilds,
        );
        let (mut rattler_share, mut mean_overlap) = self.contact_census(tol);
        if mean_overlap < 10.0 * params.force_tol {
            tol *= 0.01;
            rms = self.run_fire(
                &mut fire,
                tol,
                params.max_iterations,
                &mut it,
                &mut rebuilds,
            );
            (rattler_share, mean_overlap) = self.contact_census(tol);
        }
        RelaxReport {
            iterations: it,
            rms_force: rms / self.r_mean,
            max_force: self.max_force() / self.r_mean,
            converged: rms <= tol,
            rebuilds,
            rattler_share,
            mean_overlap,
        }
    }

    /// FIRE iterations until RMS force ≤ `tol` or `*it` reaches `max_it`.
    fn run_fire(
        &mut self,
        fire: &mut Fire,
        tol: f64,
        max_it: usize,
        it: &mut usize,
        rebuilds: &mut usize,
    ) -> f64 {
        let mut rms = self.rms_force();
        while *it < max_it && rms > tol {
            self.fire_step(fire);
            *rebuilds += usize::from(self.maybe_rebuild());
            self.forces();
            rms = self.rms_force();
            *it += 1;
        }
        rms
    }

    /// One FIRE 2.0 step: power test P = F·v (P ≤ 0: half step back, v = 0,
    /// dt ← dt/2, α ← α_0; else after N_delay downhill steps dt ← 1.1 dt,
    /// α ← 0.99 α), then
    /// v += dt F; v ← (1 − α) v + α |v| F/|F|; x += dt v (centres kept inside
    /// the box).
    fn fire_step(&mut self, s: &mut Fire) {
        let range = 0..self.r.len();
        let (vx, vy) = (&mut self.vx[range.clone()], &mut self.vy[range.clone()]);
        let (fx, fy) = (&self.fx[range.clone()], &self.fy[range.clone()]);
        let (x, y) = (&mut self.x[range.clone()], &mut self.y[range]);
        if dot(fx, vx) + dot(fy, vy) > 0.0 {
            s.n_pos += 1;
            if s.n_pos > N_DELAY {
                s.dt = (s.dt * F_INC).min(DT_MAX);
                s.alpha *= F_ALPHA;
            }
        } else {
            s.n_pos = 0;
            s.dt = (s.dt * F_DEC).max(DT_MIN);
            s.alpha = ALPHA_START;
            axpy(x, -0.5 * s.dt, vx);
            axpy(y, -0.5 * s.dt, vy);
            vx.iter_mut().for_each(|v| *v = 0.0);
            vy.iter_mut().for_each(|v| *v = 0.0);
        }
        let (dt, alpha) = (s.dt, s.alpha);
        axpy(vx, dt, fx);
        axpy(vy, dt, fy);
        let v_norm = (dot(vx, vx) + dot(vy, vy)).sqrt();
        let f_norm = (dot(fx, fx) + dot(fy, fy)).sqrt();
        let c = if f_norm > 0.0 {
            alpha * v_norm / f_norm
        } else {
            0.0
        };
        for k in 0..vx.len() {
            vx[k] = (1.0 - alpha) * vx[k] + c * fx[k];
            vy[k] = (1.0 - alpha) * vy[k] + c * fy[k];
            x[k] = (x[k] + dt * vx[k]).clamp(0.0, self.width);
            y[k] = (y[k] + dt * vy[k]).clamp(0.0, self.height);
        }
    }

    /// (share of particles with < 3 contacts of overlap > `min_overlap`
    /// (walls included), mean overlap / r̄ of those particle contacts).
    fn contact_census(&self, min_overlap: f64) -> (f64, f64) {
        let n = self.r.len();
        let mut count = vec![0u32; n];
        let (mut sum, mut contacts) = (0.0, 0usize);
        for k in 0..self.pi.len() {
            let (i, j) = (self.pi[k] as usize, self.pj[k] as usize);
            let d = (self.x[j] - self.x[i]).hypot(self.y[j] - self.y[i]);
            let delta = self.r[i] + self.r[j] - d;
            if delta > min_overlap {
                count[i] += 1;
                count[j] += 1;
                sum += delta;
                contacts += 1;
            }
        }
        for (k, c) in count.iter_mut().enumerate() {
            let (x, y, r) = (self.x[k], self.y[k], self.r[k]);
            let gaps = [x, self.width - x, y, self.height - y];
            *c += gaps.iter().filter(|&&g| r - g > min_overlap).count() as u32;
        }
        let rattlers = count.iter().filter(|&&c| c < 3).count();
        let mean = if contacts > 0 {
            sum / contacts as f64 / self.r_mean
        } else {
            0.0
        };
        (rattlers as f64 / n as f64, mean)
    }
}

/// Verlet pairs (i, j > i) with d < r_i + r_j + skin for the ids in
/// `range`, in id order (blocks are concatenated in order: thread-count
/// independent).
fn list_block(
    grid: &CellGrid,
    q: &[[f64; 3]],
    skin: f64,
    width: f64,
    height: f64,
    range: std::ops::Range<usize>,
) -> Vec<[u32; 2]> {
    let mut out = Vec::with_capacity(4 * range.len());
    for i in range {
        let [xi, yi, ri] = q[i];
        let (cx, cy) = grid.cell_xy(xi, yi, width, height);
        grid.for_each_near(cx, cy, |j| {
            if j as usize > i {
                let [xj, yj, rj] = q[j as usize];
                let reach = ri + rj + skin;
                let (dx, dy) = (xj - xi, yj - yi);
                if dx * dx + dy * dy < reach * reach {
                    out.push([i as u32, j]);
                }
            }
        });
    }
    out
}

/// Unit normal i → j and distance; coincident centres get a fixed
/// pseudo-random direction from the pair ids (deterministic).
#[inline]
fn normal(dx: f64, dy: f64, d2: f64, i: usize, j: usize) -> (f64, f64, f64) {
    if d2 > 0.0 {
        let d = d2.sqrt();
        return (dx / d, dy / d, d);
    }
    let phase = ((i as f64) * 0.618_033_988_749_895 + (j as f64) * 0.414_213_562_373_095).fract();
    let a = std::f64::consts::TAU * phase;
    (a.cos(), a.sin(), 0.0)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// y += a x.
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    y.iter_mut().zip(x).for_each(|(yi, xi)| *yi += a * xi);
}
