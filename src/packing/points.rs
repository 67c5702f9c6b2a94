//! Validation of imported packings (`file` method: PFC, YADE, lab scans).

use crate::model::Specimen;

use super::{bonds::build_specimen, check_positive, check_tol, grid::CellGrid, PackingError};

/// Builds a specimen from imported centres and radii after validation:
/// equal lengths, at least one particle, finite values, r > 0, centres inside
/// `[0, width] × [0, height]`, no coincident centres (distance ≤ 1e-12·(r_i + r_j),
/// found on a cell grid). Disks may stick out of the box (only centres are
/// checked) and may overlap.
pub fn from_points(
    x: Vec<f64>,
    y: Vec<f64>,
    r: Vec<f64>,
    width: f64,
    height: f64,
    tol: f64,
) -> Result<Specimen, PackingError> {
    check_positive("width", width)?;
    check_positive("height", height)?;
    check_tol(tol)?;
    if x.len() != y.len() || x.len() != r.len() {
        return Err(PackingError::LengthMismatch {
            x: x.len(),
            y: y.len(),
            r: r.len(),
        });
    }
    if r.is_empty() {
        return Err(PackingError::CountTooSmall {
            param: "count",
            value: 0,
            min: 1,
        });
    }
    for k in 0..r.len() {
        check_point(k, x[k], y[k], r[k], width, height)?;
    }
    check_coincident(&x, &y, &r, width, height)?;
    Ok(build_specimen(width, height, x, y, r, tol))
}

/// Shift disks so that their bounding box starts at the origin,
/// min(x − r) = min(y − r) = 0, and return its extent (W, H) =
/// (max(x + r) − min(x − r), max(y + r) − min(y − r)). `None` for no disks
/// or a non-finite extent (the import's own checks then name the point).
pub fn shift_to_bounds(x: &mut [f64], y: &mut [f64], r: &[f64]) -> Option<(f64, f64)> {
    let extent = |c: &[f64]| {
        let lo = c
            .iter()
            .zip(r)
            .map(|(c, r)| c - r)
            .fold(f64::INFINITY, f64::min);
        let hi = c
            .iter()
            .zip(r)
            .map(|(c, r)| c + r)
            .fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let ((x0, x1), (y0, y1)) = (extent(x), extent(y));
    if r.is_empty() || ![x0, x1, y0, y1].iter().all(|v| v.is_finite()) {
        return None;
    }
    x.iter_mut().for_each(|v| *v -= x0);
    y.iter_mut().for_each(|v| *v -= y0);
    Some((x1 - x0, y1 - y0))
}

fn check_point(
    k: usize,
    x: f64,
    y: f64,
    r: f64,
    width: f64,
    height: f64,
) -> Result<(), PackingError> {
    for (param, value) in [("x", x), ("y", y), ("r", r)] {
        if !value.is_finite() {
            return Err(PackingError::PointNotFinite {
                index: k,
                param,
                value,
            });
        }
    }
    if r <= 0.0 {
        return Err(PackingError::PointRadius { index: k, value: r });
    }
    if !(0.0..=width).contains(&x) || !(0.0..=height).contains(&y) {
        return Err(PackingError::PointOutside {
            index: k,
            x,
            y,
            width,
            height,
        });
    }
    Ok(())
}

/// First pair (in id order) whose centres coincide, as an error.
fn check_coincident(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    width: f64,
    height: f64,
) -> Result<(), PackingError> {
    let r_min = r.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let grid = CellGrid::new(x, y, width, height, r_min);
    for i in 0..r.len() {
        let (cx, cy) = grid.cell_xy(x[i], y[i], width, height);
        let mut hit = None;
        grid.for_each_near(cx, cy, |j| {
            let j = j as usize;
            let lim = 1e-12 * (r[i] + r[j]);
            if j > i && hit.is_none_or(|h| j < h) && (x[j] - x[i]).hypot(y[j] - y[i]) <= lim {
                hit = Some(j);
            }
        });
        if let Some(j) = hit {
            return Err(PackingError::Coincident {
                i,
                j,
                x: x[i],
                y: y[i],
            });
        }
    }
    Ok(())
}
