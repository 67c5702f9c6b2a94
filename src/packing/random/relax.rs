//! FIRE 2.0 relaxation of the harmonic overlap energy (module docs of
//! [`super`], step 3).
//!
//! State lives in plain arrays indexed by particle id; the work is cut into
//! fixed blocks of [`WORK_BLOCK`] ids, each owning its half Verlet list and
//! a private force accumulator. Per iteration:
//!
//! 1. pair forces g_ij of every block ([`super::pair_kernel`]), then each
//!    block's scatter of ±g_ij and wall forces into its accumulator;
//! 2. F_k = Σ_blocks accumulator_b\[k\], in block order, with the block sums
//!    P = F·v, |v|², |F|²;
//! 3. one fused FIRE update pass that also finds the largest displacement
//!    since the last list build (and, only when twice that exceeds the skin,
//!    a pass for the two largest, the exact rebuild test).
//!
//! Blocks, not threads, fix every summation order, so the result is
//! bit-identical on any thread count.

use rayon::prelude::*;

use super::super::grid::CellGrid;
use super::pair_kernel::pair_forces;
use super::{RelaxParams, RelaxReport};

/// Particles per work block: the unit of parallel work in the list build,
/// the force pass and the update. A constant, never derived from the thread
/// count, so every sum is taken in the same order on any number of threads.
const WORK_BLOCK: usize = 4096;
/// Verlet skin in mean radii. At φ ≈ 1 the second neighbour shell lies
/// beyond 3.2 r̄, so a skin of 1 r̄ lists only ≈ 10 % more pairs than there
/// are contacts while rebuilds are 2.5× rarer than at 0.5 r̄ (measured,
/// 50 000 equal disks: 160 k pairs, one rebuild per ≈ 6 iterations).
const SKIN: f64 = 1.0;
/// Largest displacement of one particle in one step, in mean radii: the
/// velocity of a particle that would move farther is scaled down (the
/// `dmax` of line-search minimisers). The global velocity mixing of FIRE
/// launches a few dozen of the 50 000 disks at ≈ 0.1 r̄ per step while the
/// median moves < 0.005 r̄; those few set the Verlet rebuild rate. Measured
/// (50 000 equal disks at φ = 1, 6 seeds): 0.07 r̄ halves the rebuilds
/// (≈ 90 → 50) with the same iteration count and N_c (5.736 ± 0.008 both).
const MAX_STEP: f64 = 0.07;

/// FIRE 2.0 constants (Guénolé et al. 2020, table 1), time in units √(m/k):
/// N_delay = 20, α_start = 0.25, f_α = 0.99, f_inc = 1.1, f_dec = 0.5.
/// Δt_max = 0.6 keeps ω_max Δt below the semi-implicit Euler limit 2 for
/// up to ≈ 10 contacts per disk.
const DT_START: f64 = 0.1;
const DT_MAX: f64 = 0.6;
const DT_MIN: f64 = 0.002;
const N_DELAY: usize = 20;
const F_INC: f64 = 1.1;
const F_DEC: f64 = 0.5;
const ALPHA_START: f64 = 0.25;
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

/// One work block: particles `lo..hi`, their half Verlet list, per-pair
/// force scratch and a private force accumulator.
#[derive(Debug, Default)]
struct Block {
    lo: usize,
    hi: usize,
    /// Pairs of particle i are k in `start[i − lo]..start[i − lo + 1]`:
    /// (owner\[k\] = i, nbr\[k\]). Each pair of the system is listed once, in
    /// exactly one block.
    start: Vec<u32>,
    owner: Vec<u32>,
    nbr: Vec<u32>,
    /// Pairs in use: `owner[..pairs]`, `nbr[..pairs]` (the vectors keep
    /// their largest length so a rebuild writes no filler).
    pairs: usize,
    /// g_ij of each listed pair (force on nbr\[k\]).
    gx: Vec<f64>,
    gy: Vec<f64>,
    /// Force contributions of this block to particles
    /// `acc_lo..acc_lo + acc.len()` (the smallest and largest ids its pairs
    /// touch).
    acc_lo: usize,
    acc: Vec<[f64; 2]>,
}

/// Sums needed by one FIRE step: P = F·v, |v|², |F|².
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    power: f64,
    vv: f64,
    ff: f64,
}

/// Disk system under harmonic overlap forces (unit stiffness and mass),
/// state in plain arrays.
pub(super) struct System {
    width: f64,
    height: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    r: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    /// Centres at the last list build.
    x_ref: Vec<f64>,
    y_ref: Vec<f64>,
    blocks: Vec<Block>,
    grid: CellGrid,
    /// x, y, r in the grid's cell order (`sorted[s]` is particle
    /// `grid.items[s]`): the list build scans candidates contiguously.
    sorted: Vec<[f64; 3]>,
    skin: f64,
    r_mean: f64,
    r_max: f64,
}

impl System {
    pub(super) fn new(x: Vec<f64>, y: Vec<f64>, r: Vec<f64>, width: f64, height: f64) -> Self {
        let n = r.len();
        let r_mean = r.iter().sum::<f64>() / n as f64;
        let r_max = r.iter().fold(0.0f64, |a, &b| a.max(b));
        let blocks: Vec<Block> = (0..n.div_ceil(WORK_BLOCK))
            .map(|b| Block {
                lo: b * WORK_BLOCK,
                hi: ((b + 1) * WORK_BLOCK).min(n),
                ..Block::default()
            })
            .collect();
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
            blocks,
            grid: CellGrid::empty(),
            sorted: Vec::new(),
            skin: SKIN * r_mean,
            r_mean,
            r_max,
        }
    }

    fn len(&self) -> usize {
        self.r.len()
    }

    /// Centres and radii.
    pub(super) fn into_xyr(self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        (self.x, self.y, self.r)
    }

    /// Verlet list of pairs with d < r_i + r_j + skin (cell grid, O(N)),
    /// built block by block in parallel.
    fn build_list(&mut self) {
        let (x, y) = (&self.x, &self.y);
        self.grid.refill(
            x.len(),
            |k| (x[k], y[k]),
            self.width,
            self.height,
            0.5 * (2.0 * self.r_max + self.skin),
        );
        let (grid, r) = (&self.grid, &self.r);
        self.sorted.clear();
        self.sorted.extend(
            grid.items
                .iter()
                .map(|&k| [x[k as usize], y[k as usize], r[k as usize]]),
        );
        let (sorted, skin, w, h) = (&self.sorted, self.skin, self.width, self.height);
        self.blocks
            .par_iter_mut()
            .for_each(|b| list_block(grid, sorted, skin, w, h, b));
        self.x_ref.copy_from_slice(&self.x);
        self.y_ref.copy_from_slice(&self.y);
    }

    /// Harmonic overlap forces (k = 1) into (fx, fy), and the FIRE sums.
    ///
    /// Each block adds its pairs (i in id order, then its list order) and
    /// i's walls into its accumulator; particle k's force is then the sum of
    /// the accumulators covering k in block order. Both orders are fixed, so
    /// F is bit-identical on any thread count.
    fn forces(&mut self) -> Sums {
        let (x, y, r, w, h) = (&self.x, &self.y, &self.r, self.width, self.height);
        self.blocks
            .par_iter_mut()
            .for_each(|b| block_forces(x, y, r, w, h, b));
        let (blocks, vx, vy) = (&self.blocks, &self.vx, &self.vy);
        let parts: Vec<Sums> = self
            .fx
            .par_chunks_mut(WORK_BLOCK)
            .zip(self.fy.par_chunks_mut(WORK_BLOCK))
            .enumerate()
            .map(|(t, (fx, fy))| {
                let lo = t * WORK_BLOCK;
                let hi = lo + fx.len();
                fx.fill(0.0);
                fy.fill(0.0);
                for b in blocks {
                    let (from, end) = (lo.max(b.acc_lo), hi.min(b.acc_lo + b.acc.len()));
                    for k in from..end {
                        let a = b.acc[k - b.acc_lo];
                        fx[k - lo] += a[0];
                        fy[k - lo] += a[1];
                    }
                }
                let mut s = Sums::default();
                for k in 0..fx.len() {
                    let (f0, f1, v0, v1) = (fx[k], fy[k], vx[lo + k], vy[lo + k]);
                    s.power += f0 * v0 + f1 * v1;
                    s.vv += v0 * v0 + v1 * v1;
                    s.ff += f0 * f0 + f1 * f1;
                }
                s
            })
            .collect();
        parts.iter().fold(Sums::default(), |a, p| Sums {
            power: a.power + p.power,
            vv: a.vv + p.vv,
            ff: a.ff + p.ff,
        })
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

    /// FIRE 2.0 with semi-implicit Euler until the RMS force is
    /// ≤ force_tol · r̄. When the mean overlap is then within 10 × the
    /// tolerance (a packing at or below jamming, where "balanced" and
    /// "barely touching" cannot be told apart), relaxation continues to a
    /// 100 × tighter tolerance before the contact census.
    pub(super) fn relax(&mut self, params: &RelaxParams) -> RelaxReport {
        self.build_list();
        let mut sums = self.forces();
        let mut fire = Fire::default();
        let (mut it, mut rebuilds) = (0usize, 0usize);
        let mut tol = params.force_tol * self.r_mean;
        let mut rms = self.run_fire(
            &mut fire,
            &mut sums,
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
                &mut sums,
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
        sums: &mut Sums,
        tol: f64,
        max_it: usize,
        it: &mut usize,
        rebuilds: &mut usize,
    ) -> f64 {
        let n = self.len() as f64;
        let mut rms = (sums.ff / n).sqrt();
        while *it < max_it && rms > tol {
            if self.fire_step(fire, sums) {
                self.build_list();
                *rebuilds += 1;
            }
            *sums = self.forces();
            rms = (sums.ff / n).sqrt();
            *it += 1;
        }
        rms
    }

    /// One FIRE 2.0 step from the current forces and their sums: power test
    /// P = F·v (P ≤ 0: dt ← dt/2, α ← α_0, half step back, v = 0; else after
    /// N_delay downhill steps dt ← 1.1 dt, α ← 0.99 α), then
    /// v' = v + dt F; v ← (1 − α) v' + α |v'| F/|F|, scaled down where
    /// |dt v| > [`MAX_STEP`] r̄; x += dt v (centres kept inside the box).
    /// |v'|² = |v|² + 2 dt P + dt² |F|² comes from the sums,
    /// so the step is one pass. Returns whether the Verlet list must be
    /// rebuilt: the two largest displacements since the last build sum to
    /// more than the skin (only then can a pair outside the list touch).
    fn fire_step(&mut self, s: &mut Fire, sums: &Sums) -> bool {
        let restart = sums.power <= 0.0;
        if restart {
            s.n_pos = 0;
            s.dt = (s.dt * F_DEC).max(DT_MIN);
            s.alpha = ALPHA_START;
        } else {
            s.n_pos += 1;
            if s.n_pos > N_DELAY {
                s.dt = (s.dt * F_INC).min(DT_MAX);
                s.alpha *= F_ALPHA;
            }
        }
        let (dt, alpha) = (s.dt, s.alpha);
        let v2 = if restart {
            dt * dt * sums.ff
        } else {
            sums.vv + 2.0 * dt * sums.power + dt * dt * sums.ff
        };
        let f_norm = sums.ff.sqrt();
        let c = if f_norm > 0.0 {
            alpha * v2.max(0.0).sqrt() / f_norm
        } else {
            0.0
        };
        let (w, h) = (self.width, self.height);
        let chunk_max: Vec<f64> = (
            self.x.par_chunks_mut(WORK_BLOCK),
            self.y.par_chunks_mut(WORK_BLOCK),
            self.vx.par_chunks_mut(WORK_BLOCK),
            self.vy.par_chunks_mut(WORK_BLOCK),
            self.fx.par_chunks(WORK_BLOCK),
            self.fy.par_chunks(WORK_BLOCK),
            self.x_ref.par_chunks(WORK_BLOCK),
            self.y_ref.par_chunks(WORK_BLOCK),
        )
            .into_par_iter()
            .map(|(x, y, vx, vy, fx, fy, x_ref, y_ref)| {
                fire_update(
                    FireUpdate {
                        dt,
                        alpha,
                        c,
                        restart,
                        width: w,
                        height: h,
                        max_step2: (MAX_STEP * self.r_mean).powi(2),
                    },
                    x,
                    y,
                    vx,
                    vy,
                    fx,
                    fy,
                    x_ref,
                    y_ref,
                )
            })
            .collect();
        // max over chunks: order-free, hence thread-count independent
        let max2 = chunk_max.iter().fold(0.0f64, |a, &b| a.max(b));
        if 2.0 * max2.sqrt() <= self.skin {
            return false;
        }
        // the cheap bound 2 max |Δx| says "maybe": decide on the two largest
        let mut top = [0.0f64; 2];
        for k in 0..self.len() {
            let (dx, dy) = (self.x[k] - self.x_ref[k], self.y[k] - self.y_ref[k]);
            push_top(&mut top, dx * dx + dy * dy);
        }
        top[0].sqrt() + top[1].sqrt() > self.skin
    }

    /// (share of particles with < 3 contacts of overlap > `min_overlap`
    /// (walls included), mean overlap / r̄ of those particle contacts).
    fn contact_census(&self, min_overlap: f64) -> (f64, f64) {
        let n = self.len();
        let (x, y, r) = (&self.x, &self.y, &self.r);
        let mut count = vec![0u32; n];
        let (mut sum, mut contacts) = (0.0, 0usize);
        for b in &self.blocks {
            for (&i, &j) in b.owner[..b.pairs].iter().zip(&b.nbr[..b.pairs]) {
                let (i, j) = (i as usize, j as usize);
                let d = (x[j] - x[i]).hypot(y[j] - y[i]);
                let delta = r[i] + r[j] - d;
                if delta > min_overlap {
                    count[i] += 1;
                    count[j] += 1;
                    sum += delta;
                    contacts += 1;
                }
            }
        }
        for (k, c) in count.iter_mut().enumerate() {
            let gaps = [x[k], self.width - x[k], y[k], self.height - y[k]];
            *c += gaps.iter().filter(|&&g| r[k] - g > min_overlap).count() as u32;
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

/// Coefficients of one FIRE update pass.
#[derive(Debug, Clone, Copy)]
struct FireUpdate {
    dt: f64,
    alpha: f64,
    c: f64,
    restart: bool,
    width: f64,
    height: f64,
    /// (largest displacement per step)².
    max_step2: f64,
}

/// The FIRE update of one chunk (see [`System::fire_step`]); returns the
/// largest squared displacement since the last list build.
#[allow(clippy::too_many_arguments)]
fn fire_update(
    p: FireUpdate,
    x: &mut [f64],
    y: &mut [f64],
    vx: &mut [f64],
    vy: &mut [f64],
    fx: &[f64],
    fy: &[f64],
    x_ref: &[f64],
    y_ref: &[f64],
) -> f64 {
    let n = x.len();
    let (y, vx, vy, fx, fy, x_ref, y_ref) = (
        &mut y[..n],
        &mut vx[..n],
        &mut vy[..n],
        &fx[..n],
        &fy[..n],
        &x_ref[..n],
        &y_ref[..n],
    );
    let FireUpdate {
        dt,
        alpha,
        c,
        width,
        height,
        ..
    } = p;
    if p.restart {
        for k in 0..n {
            x[k] -= 0.5 * dt * vx[k];
            y[k] -= 0.5 * dt * vy[k];
        }
        vx.fill(0.0);
        vy.fill(0.0);
    }
    let mut max2 = 0.0f64;
    for k in 0..n {
        vx[k] = (1.0 - alpha) * (vx[k] + dt * fx[k]) + c * fx[k];
        vy[k] = (1.0 - alpha) * (vy[k] + dt * fy[k]) + c * fy[k];
        let step2 = dt * dt * (vx[k] * vx[k] + vy[k] * vy[k]);
        if step2 > p.max_step2 {
            let sc = (p.max_step2 / step2).sqrt();
            vx[k] *= sc;
            vy[k] *= sc;
        }
        x[k] = (x[k] + dt * vx[k]).clamp(0.0, width);
        y[k] = (y[k] + dt * vy[k]).clamp(0.0, height);
        let (dx, dy) = (x[k] - x_ref[k], y[k] - y_ref[k]);
        max2 = max2.max(dx * dx + dy * dy);
    }
    max2
}

/// Keeps the two largest values seen: `top[0] ≥ top[1]`.
#[inline]
fn push_top(top: &mut [f64; 2], d2: f64) {
    if d2 > top[1] {
        *top = if d2 > top[0] {
            [d2, top[0]]
        } else {
            [top[0], d2]
        };
    }
}

/// Verlet pairs with d < r_i + r_j + skin listed under the block's ids, into
/// the block's reused buffers. Half stencil on the cell grid: i pairs with
/// the particles after it in its own cell, with the whole next cell of its
/// row and with the three cells above, so every pair is listed exactly once
/// (j may be smaller than i) and no id test is needed. Both candidate ranges
/// are contiguous in cell order, read from `sorted`; candidates are written
/// unconditionally and kept by advancing the length (no branch on the
/// distance test).
fn list_block(
    grid: &CellGrid,
    sorted: &[[f64; 3]],
    skin: f64,
    width: f64,
    height: f64,
    b: &mut Block,
) {
    b.start.clear();
    b.start.push(0);
    let mut len = 0usize;
    let (nx, ny) = (grid.nx, grid.ny);
    for i in b.lo..b.hi {
        let at = grid.slot[i] as usize;
        let [xi, yi, ri] = sorted[at];
        let (cx, cy) = grid.cell_xy(xi, yi, width, height);
        let c = cy * nx + cx;
        // own cell after i, then the next two cells of the row, then five
        // cells in each of the two rows above (each range contiguous)
        let same_row = at + 1..grid.start[c + 1 + (nx - 1 - cx).min(2)] as usize;
        let row_range = |gy: usize| {
            if gy < ny {
                let row = gy * nx;
                grid.start[row + cx.saturating_sub(2)] as usize
                    ..grid.start[row + (cx + 2).min(nx - 1) + 1] as usize
            } else {
                0..0
            }
        };
        let (above, above2) = (row_range(cy + 1), row_range(cy + 2));
        let need = len + same_row.len() + above.len() + above2.len();
        if b.nbr.len() < need {
            let grown = need.max(2 * b.nbr.len()).max(16 * (b.hi - b.lo));
            b.nbr.resize(grown, 0);
            b.owner.resize(grown, 0);
        }
        for range in [same_row, above, above2] {
            let m = range.len();
            let (cand, ids) = (&sorted[range.clone()], &grid.items[range]);
            let nbr = &mut b.nbr[len..len + m];
            let mut kept = 0usize;
            for (q, &j) in cand.iter().zip(ids) {
                let reach = ri + q[2] + skin;
                let (dx, dy) = (q[0] - xi, q[1] - yi);
                nbr[kept] = j;
                kept += usize::from(dx * dx + dy * dy < reach * reach);
            }
            len += kept;
        }
        let row_start = *b.start.last().expect("starts at 0") as usize;
        b.owner[row_start..len].fill(i as u32);
        b.start.push(len as u32);
    }
    // `nbr` and `owner` keep their high-water length (no refill of zeros on
    // the next build); `pairs` is the used part
    b.pairs = len;
    b.gx.resize(len, 0.0);
    b.gy.resize(len, 0.0);
    let (lo, hi) = b.nbr[..len].iter().fold((b.lo, b.hi - 1), |(lo, hi), &j| {
        (lo.min(j as usize), hi.max(j as usize))
    });
    b.acc_lo = lo;
    b.acc.clear();
    b.acc.resize(hi + 1 - lo, [0.0; 2]);
}

/// The block's pair and wall forces into its accumulator (see
/// [`System::forces`]).
fn block_forces(x: &[f64], y: &[f64], r: &[f64], width: f64, height: f64, b: &mut Block) {
    let m = b.pairs;
    // SAFETY: owners are the block's ids and neighbours come from the cell
    // grid's `items`, all < x.len() (list_block).
    unsafe { pair_forces(x, y, r, &b.owner[..m], &b.nbr[..m], &mut b.gx, &mut b.gy) };
    b.acc.fill([0.0; 2]);
    let base = b.acc_lo;
    for i in b.lo..b.hi {
        let (xi, yi, ri) = (x[i], y[i], r[i]);
        let (mut fxi, mut fyi) = (0.0, 0.0);
        for k in b.start[i - b.lo] as usize..b.start[i - b.lo + 1] as usize {
            let j = b.nbr[k] as usize;
            let (mut gx, mut gy) = (b.gx[k], b.gy[k]);
            if gx.is_nan() {
                // coincident centres: push apart along a fixed direction
                let (nx, ny) = coincident_normal(i, j);
                (gx, gy) = ((ri + r[j]) * nx, (ri + r[j]) * ny);
            }
            fxi -= gx;
            fyi -= gy;
            let a = &mut b.acc[j - base];
            a[0] += gx;
            a[1] += gy;
        }
        fxi += (ri - xi).max(0.0) - (xi + ri - width).max(0.0);
        fyi += (ri - yi).max(0.0) - (yi + ri - height).max(0.0);
        let a = &mut b.acc[i - base];
        a[0] += fxi;
        a[1] += fyi;
    }
}

/// A fixed pseudo-random unit direction from the pair ids, for coincident
/// centres (deterministic).
fn coincident_normal(i: usize, j: usize) -> (f64, f64) {
    let phase = ((i as f64) * 0.618_033_988_749_895 + (j as f64) * 0.414_213_562_373_095).fract();
    let a = std::f64::consts::TAU * phase;
    (a.cos(), a.sin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};
    use std::collections::BTreeSet;

    /// A crowded random system over several work blocks: polydisperse,
    /// centres up to the walls, one coincident pair.
    fn crowded(n: usize, seed: u64) -> System {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // φ ≈ 1.3, in any n
        let scale = (n as f64 / 10_000.0).sqrt();
        let (w, h) = (0.07 * scale, 0.045 * scale);
        let mut x: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * w).collect();
        let mut y: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * h).collect();
        let r: Vec<f64> = (0..n).map(|_| 2e-4 + 3e-4 * rng.random::<f64>()).collect();
        (x[11], y[11]) = (x[5], y[5]);
        (x[12], y[12]) = (0.0, h);
        System::new(x, y, r, w, h)
    }

    fn listed_pairs(s: &System) -> Vec<(u32, u32)> {
        s.blocks
            .iter()
            .flat_map(|b| (0..b.pairs).map(|k| (b.owner[k], b.nbr[k])))
            .collect()
    }

    /// regression guard for the half-stencil list build: every pair within
    /// r_i + r_j + skin is listed, exactly once, and nothing else is.
    #[test]
    fn verlet_list_matches_brute_force() {
        let mut s = crowded(10_000, 1);
        s.build_list();
        assert!(s.blocks.len() >= 3, "several work blocks");
        let listed = listed_pairs(&s);
        let set: BTreeSet<(u32, u32)> = listed.iter().map(|&(i, j)| (i.min(j), i.max(j))).collect();
        assert_eq!(set.len(), listed.len(), "a pair is listed twice");
        let mut brute = BTreeSet::new();
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                let reach = s.r[i] + s.r[j] + s.skin;
                let (dx, dy) = (s.x[j] - s.x[i], s.y[j] - s.y[i]);
                if dx * dx + dy * dy < reach * reach {
                    brute.insert((i as u32, j as u32));
                }
            }
        }
        assert!(
            brute.len() > 20_000,
            "crowded enough ({} pairs)",
            brute.len()
        );
        assert_eq!(set, brute);
    }

    /// The blocked force pass equals a direct double loop over the pairs
    /// (to rounding), walls included, and pushes coincident centres apart.
    #[test]
    fn forces_match_direct_sum() {
        let mut s = crowded(10_000, 2);
        s.build_list();
        let sums = s.forces();
        let n = s.len();
        let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
        for (i, j) in listed_pairs(&s) {
            let (i, j) = (i as usize, j as usize);
            let (dx, dy) = (s.x[j] - s.x[i], s.y[j] - s.y[i]);
            let d = dx.hypot(dy);
            let delta = s.r[i] + s.r[j] - d;
            if delta <= 0.0 || d == 0.0 {
                continue;
            }
            let (gx, gy) = (delta * dx / d, delta * dy / d);
            fx[j] += gx;
            fy[j] += gy;
            fx[i] -= gx;
            fy[i] -= gy;
        }
        for k in 0..n {
            let (x, y, r) = (s.x[k], s.y[k], s.r[k]);
            fx[k] += (r - x).max(0.0) - (x + r - s.width).max(0.0);
            fy[k] += (r - y).max(0.0) - (y + r - s.height).max(0.0);
        }
        let scale = s.r_mean;
        for k in (0..n).filter(|&k| k != 5 && k != 11) {
            assert!(
                (s.fx[k] - fx[k]).abs() < 1e-12 * scale && (s.fy[k] - fy[k]).abs() < 1e-12 * scale,
                "particle {k}: ({}, {}) vs ({}, {})",
                s.fx[k],
                s.fy[k],
                fx[k],
                fy[k]
            );
        }
        // coincident pair 5, 11: equal and opposite extra push of r5 + r11
        let push = (s.fx[11] - fx[11]).hypot(s.fy[11] - fy[11]);
        assert!(
            (push - (s.r[5] + s.r[11])).abs() < 1e-12 * scale,
            "push {push}"
        );
        assert!((s.fx[5] - fx[5] + s.fx[11] - fx[11]).abs() < 1e-12 * scale);
        let ff: f64 = s.fx.iter().chain(&s.fy).map(|f| f * f).sum();
        assert!((sums.ff - ff).abs() <= 1e-12 * ff);
    }

    /// Same relaxation, bit for bit, on 1, 2 and 3 threads with many work
    /// blocks (a packing smaller than one block would not test this).
    #[test]
    fn relaxation_is_thread_count_independent() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut s = crowded(13_000, 3);
                let rep = s.relax(&RelaxParams::default());
                let (x, y, _) = s.into_xyr();
                let bits: Vec<u64> = x.iter().chain(&y).map(|v| v.to_bits()).collect();
                (bits, rep.iterations, rep.rebuilds)
            })
        };
        let one = run(1);
        assert!(
            one.1 > 50 && one.2 > 0,
            "a real relaxation ({} it, {} rebuilds)",
            one.1,
            one.2
        );
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }
}
