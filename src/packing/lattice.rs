//! Regular lattices of equal disks (the paper's case 3 and the elastic
//! solver's exact references, docs/method.md, section 1).
//!
//! Hexagonal: row j at y = r + j√3 r; even rows hold nx disks at
//! x = r + 2ri, odd rows nx − 1 disks at x = 2r + 2ri; W = 2 r nx,
//! H = 2r + (ny − 1)√3 r. Each disk touches its 6 neighbours (d = 2r),
//! φ → π/(2√3) = 0.9069 for a large lattice.
//!
//! Square: nx × ny disks at (r + 2ri, r + 2rj); W = 2 r nx, H = 2 r ny;
//! 4 neighbours, φ = π/4.

use crate::model::Specimen;

use super::{bonds::build_specimen, check_positive, check_tol, PackingError};

/// Lattice arrangement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatticeKind {
    Hexagonal,
    Square,
}

fn check_dims(nx: usize, ny: usize, min_nx: usize) -> Result<(), PackingError> {
    if nx < min_nx {
        return Err(PackingError::CountTooSmall {
            param: "nx",
            value: nx,
            min: min_nx,
        });
    }
    if ny < 1 {
        return Err(PackingError::CountTooSmall {
            param: "ny",
            value: ny,
            min: 1,
        });
    }
    Ok(())
}

/// Hexagonal lattice of `ny` rows (docs/method.md, section 1 geometry). Every
/// touching pair is bonded (by construction, not by computed distance), and
/// any further pair within tolerance `tol`. Needs nx ≥ 2 when ny ≥ 2 (odd
/// rows hold nx − 1 disks).
pub fn hexagonal(nx: usize, ny: usize, radius: f64, tol: f64) -> Result<Specimen, PackingError> {
    check_positive("radius", radius)?;
    check_tol(tol)?;
    check_dims(nx, ny, if ny > 1 { 2 } else { 1 })?;
    let dy = 3f64.sqrt() * radius;
    let (mut x, mut y, mut row) = (Vec::new(), Vec::new(), Vec::new());
    // First id of each row.
    let mut start = Vec::with_capacity(ny + 1);
    for j in 0..ny {
        let yj = radius + j as f64 * dy;
        let (count, x0) = if j % 2 == 0 {
            (nx, radius)
        } else {
            (nx - 1, 2.0 * radius)
        };
        start.push(x.len());
        for i in 0..count {
            x.push(x0 + 2.0 * radius * i as f64);
            y.push(yj);
            row.push(j);
        }
    }
    start.push(x.len());
    // The touching pairs by construction: right neighbour in the row, and
    // the two neighbours in the row above (an even row's disk i touches the
    // odd row's i − 1 and i; an odd row's disk i touches the even row's i
    // and i + 1).
    let mut touching = Vec::new();
    for j in 0..ny {
        let (a, b) = (start[j], start[j + 1]);
        for k in a..b {
            let i = k - a;
            if k + 1 < b {
                touching.push([k as u32, (k + 1) as u32]);
            }
            if j + 1 < ny {
                let up = start[j + 1];
                let up_len = start[j + 2] - up;
                let cands: [Option<usize>; 2] = if j % 2 == 0 {
                    [i.checked_sub(1), Some(i)]
                } else {
                    [Some(i), Some(i + 1)]
                };
                for c in cands.into_iter().flatten() {
                    if c < up_len {
                        touching.push([k as u32, (up + c) as u32]);
                    }
                }
            }
        }
    }
    let r = vec![radius; x.len()];
    let width = 2.0 * radius * nx as f64;
    let height = 2.0 * radius + (ny - 1) as f64 * dy;
    let mut s = build_specimen(width, height, x, y, r, tol);
    with_lattice_topology(&mut s, touching, &row, ny);
    Ok(s)
}

/// Touching disks of a lattice bond and its first and last rows are its
/// edges whatever the rounding of their coordinates (at `tol` = 0 a
/// computed distance of 2r(1 + 1e-16) would otherwise lose the bond).
/// Bonds `tol` finds beyond the touching pairs are kept.
fn with_lattice_topology(s: &mut Specimen, touching: Vec<[u32; 2]>, row: &[usize], ny: usize) {
    let mut bonds = std::mem::take(&mut s.bonds);
    bonds.extend(touching);
    bonds.sort_unstable();
    bonds.dedup();
    s.bonds = bonds;
    for (k, &j) in row.iter().enumerate() {
        s.bottom[k] = s.bottom[k] || j == 0;
        s.top[k] = s.top[k] || j + 1 == ny;
    }
}

/// Square lattice nx × ny at (r + 2ri, r + 2rj), W = 2 r nx, H = 2 r ny.
pub fn square(nx: usize, ny: usize, radius: f64, tol: f64) -> Result<Specimen, PackingError> {
    check_positive("radius", radius)?;
    check_tol(tol)?;
    check_dims(nx, ny, 1)?;
    let (mut x, mut y) = (Vec::with_capacity(nx * ny), Vec::with_capacity(nx * ny));
    let mut row = Vec::with_capacity(nx * ny);
    let mut touching = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let k = (j * nx + i) as u32;
            x.push(radius + 2.0 * radius * i as f64);
            y.push(radius + 2.0 * radius * j as f64);
            row.push(j);
            if i + 1 < nx {
                touching.push([k, k + 1]);
            }
            if j + 1 < ny {
                touching.push([k, k + nx as u32]);
            }
        }
    }
    let r = vec![radius; x.len()];
    let mut s = build_specimen(
        2.0 * radius * nx as f64,
        2.0 * radius * ny as f64,
        x,
        y,
        r,
        tol,
    );
    with_lattice_topology(&mut s, touching, &row, ny);
    Ok(s)
}
