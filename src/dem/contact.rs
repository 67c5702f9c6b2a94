//! Post-breakage contacts: compression-only normal spring with Coulomb
//! friction (incremental shear spring capped at μ|Fn|, docs/method.md, section 4), and
//! the cell-grid Verlet list that finds them.

use rayon::prelude::*;

/// A candidate contact pair (i < j) from the Verlet list or a broken bond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub i: u32,
    pub j: u32,
    /// Reference distance (m): the bond length d0 for a broken bond, ri + rj otherwise.
    /// The contact is active (compressed) while |xj − xi| < d_ref.
    pub d_ref: f64,
    /// Normal stiffness (N/m).
    pub kn: f64,
    /// Shear stiffness (N/m).
    pub ks: f64,
    /// Shear spring force (N), sign convention of the bond shear force ks·us.
    pub fs: f64,
}

/// Candidate pairs (i < j, sorted) whose surface gap `d − (ri + rj)` is below
/// `reach`, found on a uniform cell grid of cell size `2 r_max + reach`
/// (the grid built in turn, the neighbours searched in parallel blocks).
pub fn grid_pairs(x: &[f64], y: &[f64], r: &[f64], reach: f64) -> Vec<(u32, u32)> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let rmax = r.iter().cloned().fold(0.0, f64::max);
    let cell = 2.0 * rmax + reach;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for k in 0..n {
        x0 = x0.min(x[k]);
        y0 = y0.min(y[k]);
        x1 = x1.max(x[k]);
        y1 = y1.max(y[k]);
    }
    // Cells along a side, at least 1 and at most 2^15, whatever the state:
    // a diverged run (coordinates astronomically far apart, infinite or NaN)
    // must give a degenerate grid, never an out-of-range index; the engine
    // reports the non-finite state itself.
    let cells = |span: f64| -> usize {
        let c = span / cell;
        if c.is_finite() && c >= 0.0 {
            (c as usize).saturating_add(1).min(1 << 15)
        } else {
            1
        }
    };
    let (nx, ny) = (cells(x1 - x0), cells(y1 - y0));
    let index = |v: f64, n: usize| -> usize {
        let c = v / cell;
        if c.is_finite() && c >= 0.0 {
            (c as usize).min(n - 1)
        } else if c > 0.0 {
            n - 1
        } else {
            0
        }
    };
    let cell_of = |k: usize| -> (usize, usize) { (index(x[k] - x0, nx), index(y[k] - y0, ny)) };
    // counting sort of particles into cells
    let mut start = vec![0u32; nx * ny + 1];
    for k in 0..n {
        let (cx, cy) = cell_of(k);
        start[cy * nx + cx + 1] += 1;
    }
    for c in 0..nx * ny {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut items = vec![0u32; n];
    for k in 0..n {
        let (cx, cy) = cell_of(k);
        let c = cy * nx + cx;
        items[fill[c] as usize] = k as u32;
        fill[c] += 1;
    }
    // The pairs of particles `block`, in particle order: the blocks are
    // fixed (never per thread) and joined in order, so the list is the
    // sequential one whatever the thread count.
    let search = |block: std::ops::Range<usize>| -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        let mut row: Vec<u32> = Vec::new();
        for i in block {
            let (cx, cy) = cell_of(i);
            row.clear();
            for gy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                for gx in cx.saturating_sub(1)..=(cx + 1).min(nx - 1) {
                    let c = gy * nx + gx;
                    for &j in &items[start[c] as usize..start[c + 1] as usize] {
                        let ju = j as usize;
                        if ju <= i {
                            continue;
                        }
                        let (dx, dy) = (x[ju] - x[i], y[ju] - y[i]);
                        let d = (dx * dx + dy * dy).sqrt();
                        if d - r[i] - r[ju] < reach {
                            row.push(j);
                        }
                    }
                }
            }
            row.sort_unstable();
            pairs.extend(row.iter().map(|&j| (i as u32, j)));
        }
        pairs
    };
    let blocks: Vec<Vec<(u32, u32)>> = (0..n.div_ceil(SEARCH_BLOCK))
        .into_par_iter()
        .map(|b| search(b * SEARCH_BLOCK..((b + 1) * SEARCH_BLOCK).min(n)))
        .collect();
    blocks.concat()
}

/// Particles per block of the parallel pair search.
const SEARCH_BLOCK: usize = 2048;

/// Per-step contact force result (sums over all contacts).
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactSums {
    /// Stored elastic energy ½ kn un² + fs²/(2 ks) (J), at the current step.
    pub energy: f64,
    /// Friction dissipation of this step (J).
    pub friction: f64,
    /// Number of compressed contacts.
    pub active: usize,
}

/// Contact forces, scattered sequentially (fixed order → deterministic) into
/// `ext[p] = [fx, fy, mz]` (zeroed by the caller). `pos[p] = x0 + u`, `v` the
/// half-step velocities (their product with dt is the last displacement
/// increment), `(dt, mu)` the time step and friction coefficient. The sums
/// continue `sums`, so that a list done in two parts sums as one. Inlined,
/// so that the caller's `pos` is seen with its arrays' lengths.
#[inline]
pub fn contact_forces(
    contacts: &mut [Contact],
    pos: impl Fn(usize) -> [f64; 2],
    r: &[f64],
    v: &[[f64; 3]],
    (dt, mu): (f64, f64),
    ext: &mut [[f64; 3]],
    mut sums: ContactSums,
) -> ContactSums {
    for c in contacts.iter_mut() {
        let (i, j) = (c.i as usize, c.j as usize);
        let (pi, pj) = (pos(i), pos(j));
        let (dx, dy) = (pj[0] - pi[0], pj[1] - pi[1]);
        let d2 = dx * dx + dy * dy;
        // Nearly every listed pair is apart; d² ≥ d_ref² (1 + 2⁻⁴⁰) proves
        // √(d²) ≥ d_ref after rounding (see `SEPARATED`), so the square root
        // is taken only where the test below could go either way.
        if d2 >= c.d_ref * c.d_ref * SEPARATED {
            separate(c, &mut sums);
            continue;
        }
        let d = d2.sqrt();
        if d >= c.d_ref || d <= 0.0 {
            separate(c, &mut sums);
            continue;
        }
        sums.active += 1;
        let (nx, ny) = (dx / d, dy / d);
        let (tx, ty) = (-ny, nx);
        let un = d - c.d_ref; // < 0
        let f_n = c.kn * un;
        // incremental shear displacement at the contact point
        let vt =
            tx * (v[j][0] - v[i][0]) + ty * (v[j][1] - v[i][1]) - r[i] * v[i][2] - r[j] * v[j][2];
        let dus = vt * dt;
        let trial = c.fs + c.ks * dus;
        let cap = mu * f_n.abs();
        let fs = if trial.abs() > cap {
            let fs = cap * trial.signum();
            if c.ks > 0.0 {
                // dissipation consistent with the trapezoidal work of the
                // shear force: ½(fs_old + fs_new)·Δus − Δ(fs²/2ks)
                sums.friction += 0.5 * (c.fs + fs) * dus - (fs * fs - c.fs * c.fs) / (2.0 * c.ks);
            }
            fs
        } else {
            trial
        };
        c.fs = fs;
        sums.energy += 0.5 * c.kn * un * un
            + if c.ks > 0.0 {
                fs * fs / (2.0 * c.ks)
            } else {
                0.0
            };
        let (fx, fy) = (f_n * nx + fs * tx, f_n * ny + fs * ty);
        ext[i][0] += fx;
        ext[i][1] += fy;
        ext[i][2] += fs * r[i];
        ext[j][0] -= fx;
        ext[j][1] -= fy;
        ext[j][2] += fs * r[j];
    }
    sums
}

/// 1 + 2⁻⁴⁰: with s ≥ fl(fl(d_ref²) · SEPARATED), s ≥ d_ref² (1 + 2⁻⁴¹),
/// so √s ≥ d_ref (1 + 2⁻⁴²) and its correctly rounded value (relative error
/// below 2⁻⁵³) is still ≥ d_ref: the contact is apart, as `d ≥ d_ref` says.
const SEPARATED: f64 = 1.0 + 1.0 / (1u64 << 40) as f64;

/// A pair apart: the shear spring's energy is lost (booked as friction).
/// A spring already at +0 is left as it is, not written again: most listed
/// pairs stay apart step after step, and rewriting their +0 would dirty the
/// whole list's cache lines every step.
#[inline(always)]
fn separate(c: &mut Contact, sums: &mut ContactSums) {
    if c.fs.to_bits() != 0 {
        if c.fs != 0.0 && c.ks > 0.0 {
            sums.friction += c.fs * c.fs / (2.0 * c.ks);
        }
        c.fs = 0.0;
    }
}

/// Energy of a contact at a configuration without changing its state (J).
pub fn contact_energy(c: &Contact, d: f64) -> f64 {
    if d >= c.d_ref {
        return 0.0;
    }
    let un = d - c.d_ref;
    0.5 * c.kn * un * un
        + if c.ks > 0.0 {
            c.fs * c.fs / (2.0 * c.ks)
        } else {
            0.0
        }
}

#[cfg(test)]
mod grid_tests {
    use super::grid_pairs;

    #[test]
    fn grid_pairs_never_indexes_out_of_range_on_a_diverged_state() {
        let r = vec![1e-3; 4];
        for (x, y) in [
            (vec![0.0, f64::INFINITY, 1e-3, 2e-3], vec![0.0; 4]),
            (
                vec![0.0, f64::NAN, 1e-3, 2e-3],
                vec![0.0, 1.0, f64::NAN, 0.0],
            ),
            (
                vec![-1e308, 1e308, 0.0, 1e-3],
                vec![1e308, -1e308, 0.0, 0.0],
            ),
            (
                vec![f64::NEG_INFINITY, f64::INFINITY, 0.0, 1e-3],
                vec![0.0; 4],
            ),
        ] {
            let pairs = grid_pairs(&x, &y, &r, 1e-4);
            assert!(pairs.iter().all(|&(i, j)| i < j && (j as usize) < x.len()));
        }
        // A sane state still finds its touching pair.
        let pairs = grid_pairs(&[0.0, 2e-3], &[0.0, 0.0], &[1e-3, 1e-3], 1e-4);
        assert_eq!(pairs, vec![(0, 1)]);
    }

    /// The parallel search over fixed blocks of particles lists exactly the
    /// pairs a check of every pair finds, in the same sorted order, on one
    /// thread and on two.
    #[test]
    fn the_blocked_search_finds_every_pair_a_brute_force_check_finds() {
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 5000; // more than two search blocks
        let r: Vec<f64> = (0..n).map(|_| rng.random_range(0.5e-3..1.5e-3)).collect();
        let x: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..0.1)).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..0.1)).collect();
        let reach = 2e-4;
        let mut brute = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let d = ((x[j] - x[i]).powi(2) + (y[j] - y[i]).powi(2)).sqrt();
                if d - r[i] - r[j] < reach {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        assert!(brute.len() > 1000, "{} pairs: too few to test", brute.len());
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let pairs = pool.install(|| grid_pairs(&x, &y, &r, reach));
            assert_eq!(pairs, brute, "{threads} thread(s)");
        }
    }
}

#[cfg(test)]
mod separation_tests {
    use super::SEPARATED;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};

    /// How often `d² ≥ fl(d_ref² · factor)` holds where `√(d²) < d_ref`,
    /// over random reference distances and the 64 representable d² on
    /// either side of the threshold.
    fn misjudged(factor: f64) -> usize {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let step = |x: f64, k: i64| f64::from_bits((x.to_bits() as i64 + k) as u64);
        let mut wrong = 0;
        for _ in 0..20_000 {
            let d_ref = 1e-4 * (0.5 + rng.random::<f64>());
            let t = d_ref * d_ref * factor;
            for k in -64..=64 {
                let d2 = step(t, k);
                wrong += (d2 >= t && d2.sqrt() < d_ref) as usize;
            }
        }
        wrong
    }

    /// The square-root-free test never calls a pair apart that `√(d²) ≥
    /// d_ref` calls pressed; a factor just below one (1 − 2⁻⁴⁰) would, for
    /// many pairs, so the sample can tell.
    #[test]
    fn the_squared_distance_test_agrees_with_the_square_root() {
        assert_eq!(misjudged(SEPARATED), 0);
        assert!(misjudged(1.0 - 1.0 / (1u64 << 40) as f64) > 10_000);
    }
}
