//! Regular lattices of equal disks (the paper's case 3 and the elastic
//! solver's exact references, NOTES section 1).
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

/// Hexagonal lattice of `ny` rows (NOTES section 1 geometry), bonds with
/// tolerance `tol` (use a small positive tol, e.g. 1e-6: the lattice
/// distances are 2r only to rounding). Needs nx ≥ 2 when ny ≥ 2 (odd rows
/// hold nx − 1 disks).
pub fn hexagonal(nx: usize, ny: usize, radius: f64, tol: f64) -> Result<Specimen, PackingError> {
    check_positive("radius", radius)?;
    check_tol(tol)?;
    check_dims(nx, ny, if ny > 1 { 2 } else { 1 })?;
    let dy = 3f64.sqrt() * radius;
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for j in 0..ny {
        let yj = radius + j as f64 * dy;
        let (count, x0) = if j % 2 == 0 {
            (nx, radius)
        } else {
            (nx - 1, 2.0 * radius)
        };
        for i in 0..count {
            x.push(x0 + 2.0 * radius * i as f64);
            y.push(yj);
        }
    }
    let r = vec![radius; x.len()];
    let width = 2.0 * radius * nx as f64;
    let height = 2.0 * radius + (ny - 1) as f64 * dy;
    Ok(build_specimen(width, height, x, y, r, tol))
}

/// Square lattice nx × ny at (r + 2ri, r + 2rj), W = 2 r nx, H = 2 r ny.
pub fn square(nx: usize, ny: usize, radius: f64, tol: f64) -> Result<Specimen, PackingError> {
    check_positive("radius", radius)?;
    check_tol(tol)?;
    check_dims(nx, ny, 1)?;
    let (mut x, mut y) = (Vec::with_capacity(nx * ny), Vec::with_capacity(nx * ny));
    for j in 0..ny {
        for i in 0..nx {
            x.push(radius + 2.0 * radius * i as f64);
            y.push(radius + 2.0 * radius * j as f64);
        }
    }
    let r = vec![radius; x.len()];
    Ok(build_specimen(
        2.0 * radius * nx as f64,
        2.0 * radius * ny as f64,
        x,
        y,
        r,
        tol,
    ))
}
