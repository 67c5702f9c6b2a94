//! Dense random packings at a prescribed packing fraction φ (issue 3).
//!
//! # Method
//! 1. Radii: stratified sample of the distribution, shuffled, scaled to the
//!    exact φ when φ is prescribed ([`super::radius`]). φ is therefore fixed
//!    before any motion: the relaxation moves centres only.
//! 2. Area-stratified random placement: the box is cut into b_x × b_y blocks
//!    of equal area holding ≈ 4 disks each, visited in serpentine order; the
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
//!    stiffness and mass, on a Verlet list (skin 0.3 r̄) built on a cell grid
//!    and rebuilt when a disk has moved more than half the skin. At force
//!    balance the overlaps δ_ij = f_ij / k are as uniform as the contact
//!    forces of a compressed random packing; the rough initial overlaps are
//!    gone. Above jamming (φ_J ≈ 0.84 for equal disks, a little more for
//!    polydisperse) the energy minimum is a connected compressed network;
//!    below it the disks separate, which is reported as
//!    [`PackingError::Unjammed`] rather than handing on a cloud of rattlers.
//!
//! Cost: O(N) per iteration; the iteration count is set by the force
//! tolerance and grows slowly with N (FIRE is inertial: long-wavelength
//! modes relax in ∝ L/r iterations, and the stratified start leaves little
//! to do at long wavelengths). Everything runs sequentially in id order
//! (the bond search is parallel but order-preserving), so results are
//! bit-identical on any thread count.
//!
//! Why not an advancing-front (Feng–Han–Owen) packing: it is O(N) but makes
//! non-overlapping packings below jamming (φ ≈ 0.82–0.86), needs a radius
//! scaling plus exactly this relaxation to reach the paper's φ = 1 anyway,
//! and its front closure at the box walls leaves density defects.

use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};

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
    /// Convergence: max_i |F_i| ≤ force_tol · k · r̄ (k = 1), i.e. the
    /// largest unbalanced overlap is `force_tol` mean radii.
    pub force_tol: f64,
}

impl Default for RelaxParams {
    fn default() -> Self {
        RelaxParams {
            max_iterations: 20_000,
            force_tol: 1e-4,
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
    /// Final max_i |F_i| / r̄ (largest unbalanced overlap in mean radii).
    pub max_force: f64,
    /// `max_force ≤ force_tol` was reached.
    pub converged: bool,
    /// Verlet-list rebuilds.
    pub rebuilds: usize,
    /// Share of particles with fewer than 3 load-bearing contacts
    /// (particle or wall, overlap > 10 · force_tol · r̄).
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
    let (x, y) = place(&r, p.width, p.height, &mut rng);
    let mut sys = System::new(x, y, r, p.width, p.height);
    let report = sys.relax(&p.relax);
    let phi = sys.packing_fraction();
    if report.rattler_share > 0.5 {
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
        x.push((col as f64 + rng.random::<f64>()) * sx);
        y.push((row as f64 + rng.random::<f64>()) * sy);
    }
    (x, y)
}

/// Mean disks per placement block.
const PER_BLOCK: f64 = 1.0;
/// Particles per independent FIRE block.
const FIRE_BLOCK: usize = 256;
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

/// FIRE state of one block.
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
    /// Verlet list: pairs (pi[k], pj[k]), pi < pj.
    pi: Vec<u32>,
    pj: Vec<u32>,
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
            skin: SKIN * r_mean,
            r_mean,
        }
    }

    fn packing_fraction(&self) -> f64 {
        self.r
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / (self.width * self.height)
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
        for i in 0..self.r.len() {
            let (cx, cy) = grid.cell_xy(self.x[i], self.y[i], self.width, self.height);
            let (xi, yi, ri) = (self.x[i], self.y[i], self.r[i]);
            let (x, y, r, skin) = (&self.x, &self.y, &self.r, self.skin);
            let (pi, pj) = (&mut self.pi, &mut self.pj);
            grid.for_each_near(cx, cy, |j| {
                let ju = j as usize;
                if ju > i {
                    let reach = ri + r[ju] + skin;
                    let (dx, dy) = (x[ju] - xi, y[ju] - yi);
                    if dx * dx + dy * dy < reach * reach {
                        pi.push(i as u32);
                        pj.push(j);
                    }
                }
            });
        }
        self.x_ref.copy_from_slice(&self.x);
        self.y_ref.copy_from_slice(&self.y);
    }

    /// Rebuilds the list when some disk moved more than skin/2 since the last build.
    fn maybe_rebuild(&mut self) -> bool {
        let lim = 0.25 * self.skin * self.skin;
        let moved = (0..self.r.len()).any(|k| {
            let (dx, dy) = (self.x[k] - self.x_ref[k], self.y[k] - self.y_ref[k]);
            dx * dx + dy * dy > lim
        });
        if moved {
            self.build_list();
        }
        moved
    }

    /// Harmonic overlap forces (k = 1), pairs then walls.
    fn forces(&mut self) {
        self.fx.iter_mut().for_each(|f| *f = 0.0);
        self.fy.iter_mut().for_each(|f| *f = 0.0);
        for k in 0..self.pi.len() {
            let (i, j) = (self.pi[k] as usize, self.pj[k] as usize);
            let (dx, dy) = (self.x[j] - self.x[i], self.y[j] - self.y[i]);
            let reach = self.r[i] + self.r[j];
            let d2 = dx * dx + dy * dy;
            if d2 >= reach * reach {
                continue;
            }
            let (nx, ny, d) = normal(dx, dy, d2, i, j);
            let delta = reach - d;
            self.fx[i] -= delta * nx;
            self.fy[i] -= delta * ny;
            self.fx[j] += delta * nx;
            self.fy[j] += delta * ny;
        }
        for k in 0..self.r.len() {
            let (x, y, r) = (self.x[k], self.y[k], self.r[k]);
            self.fx[k] += (r - x).max(0.0) - (x + r - self.width).max(0.0);
            self.fy[k] += (r - y).max(0.0) - (y + r - self.height).max(0.0);
        }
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

    /// FIRE 2.0 with semi-implicit Euler (module docs, step 3), run
    /// independently on blocks of `FIRE_BLOCK` consecutive ids (spatially
    /// compact: ids follow the placement path), so that a rearrangement in
    /// one place does not reset the inertia of the whole specimen.
    fn relax(&mut self, params: &RelaxParams) -> RelaxReport {
        self.build_list();
        self.forces();
        let tol = params.force_tol * self.r_mean;
        let n = self.r.len();
        let mut fire = vec![Fire::default(); n.div_ceil(FIRE_BLOCK)];
        let (mut it, mut rebuilds) = (0usize, 0usize);
        let mut fmax = self.max_force();
        while it < params.max_iterations && fmax > tol {
            for (b, state) in fire.iter_mut().enumerate() {
                let range = b * FIRE_BLOCK..((b + 1) * FIRE_BLOCK).min(n);
                self.fire_block(range, state);
            }
            rebuilds += usize::from(self.maybe_rebuild());
            self.forces();
            fmax = self.max_force();
            it += 1;
            if std::env::var("PACK_DEBUG").is_ok() && it % 100 == 0 {
                let (rs, mo) = self.contact_census(0.0);
                let rms = (dot(&self.fx, &self.fx) + dot(&self.fy, &self.fy)).sqrt()
                    / (self.r.len() as f64).sqrt();
                let nc = self.contact_nc();
                eprintln!("it {it} fmax {:.3e} rms {:.3e} rebuilds {rebuilds} rs {rs:.4} mo {mo:.4} nc {nc:.4}", fmax / self.r_mean, rms / self.r_mean);
            }
        }
        let (rattler_share, mean_overlap) = self.contact_census(10.0 * tol);
        RelaxReport {
            iterations: it,
            max_force: fmax / self.r_mean,
            converged: fmax <= tol,
            rebuilds,
            rattler_share,
            mean_overlap,
        }
    }

    /// One FIRE 2.0 step of the ids in `range`: power test P = F·v, then
    /// v += dt F; v ← (1 − α) v + α |v| F/|F|; x += dt v (centres kept inside
    /// the box).
    fn fire_block(&mut self, range: std::ops::Range<usize>, s: &mut Fire) {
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

    fn contact_nc(&self) -> f64 {
        let mut c = 0usize;
        for k in 0..self.pi.len() {
            let (i, j) = (self.pi[k] as usize, self.pj[k] as usize);
            let d = (self.x[j] - self.x[i]).hypot(self.y[j] - self.y[i]);
            if self.r[i] + self.r[j] >= d {
                c += 1;
            }
        }
        2.0 * c as f64 / self.r.len() as f64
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
