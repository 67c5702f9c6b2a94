//! Richardson extrapolation of a mesh sequence, for the a-posteriori error
//! estimate: assume v(h) = v* + C h^p.
//!
//! Two meshes need an assumed order p. Three meshes give the observed order
//! from (v₁ − v₂)/(v₂ − v₃) = (h₁^p − h₂^p)/(h₂^p − h₃^p), solved by
//! bisection (the right side increases with p for h₁ > h₂ > h₃).

use super::error::FemError;

/// Extrapolated value and error estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extrapolation {
    /// v*, the extrapolated value.
    pub value: f64,
    /// Convergence order p in h (observed with three meshes, assumed with two).
    pub order: f64,
    /// Estimated error of the finest mesh, |v_finest − v*|.
    pub error: f64,
}

/// Extrapolates values `v` on meshes of size `h` (coarse to fine, strictly
/// decreasing h, e.g. h = 1/√triangles). With two meshes `order` is
/// required; with three it is ignored and the observed order is used.
pub fn richardson(h: &[f64], v: &[f64], order: Option<f64>) -> Result<Extrapolation, FemError> {
    if h.len() != v.len() || !(2..=3).contains(&h.len()) {
        return Err(FemError::Richardson("need 2 or 3 (h, value) pairs"));
    }
    if h.iter().chain(v).any(|x| !x.is_finite()) || h.iter().any(|&x| x <= 0.0) {
        return Err(FemError::Richardson(
            "sizes must be positive and values finite",
        ));
    }
    if h.windows(2).any(|w| w[1] >= w[0]) {
        return Err(FemError::Richardson("mesh sizes must strictly decrease"));
    }
    let p = match (h.len(), order) {
        (3, _) => observed_order(h, v)?,
        (_, Some(p)) if p > 0.0 => p,
        _ => {
            return Err(FemError::Richardson(
                "two meshes need a positive assumed order",
            ))
        }
    };
    let n = h.len();
    let (h1, h2, v1, v2) = (h[n - 2], h[n - 1], v[n - 2], v[n - 1]);
    let c = (v1 - v2) / (h1.powf(p) - h2.powf(p));
    let value = v2 - c * h2.powf(p);
    Ok(Extrapolation {
        value,
        order: p,
        error: (v2 - value).abs(),
    })
}

/// Observed order p of three values (bisection on p ∈ [1e-3, 20]).
fn observed_order(h: &[f64], v: &[f64]) -> Result<f64, FemError> {
    let (d1, d2) = (v[0] - v[1], v[1] - v[2]);
    if d2 == 0.0 || d1 / d2 <= 0.0 {
        return Err(FemError::Richardson("values do not converge monotonically"));
    }
    let target = d1 / d2;
    let ratio = |p: f64| (h[0].powf(p) - h[1].powf(p)) / (h[1].powf(p) - h[2].powf(p));
    let (mut lo, mut hi) = (1e-3, 20.0);
    if ratio(lo) > target || ratio(hi) < target {
        return Err(FemError::Richardson("observed order outside (0.001, 20)"));
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ratio(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// A-posteriori error estimate of a run: Richardson extrapolation of the
/// energies of three meshes (the run's and two coarser ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorEstimate {
    /// Divisions of the three meshes, coarse to fine.
    pub cells: [usize; 3],
    /// Extrapolation of `energy_sample`.
    pub sample: Extrapolation,
    /// Extrapolation of `energy_total`.
    pub total: Extrapolation,
}

/// Re-runs `p` at about 1/2 and 1/4 of `fine.cells` (cost ≈ 30 % of the
/// fine run for T3) and extrapolates with h = max(W, H)/cells. Fails when a
/// coarse mesh cannot represent the plates or the values do not converge
/// monotonically.
pub fn estimate_error(
    p: &super::FemParams,
    fine: &super::FemResult,
) -> Result<ErrorEstimate, FemError> {
    let n = fine.cells;
    if n < 8 {
        return Err(FemError::Richardson(
            "need at least 8 cells for the estimate",
        ));
    }
    let cells = [n / 4, n / 2, n];
    let mut es = [0.0; 3];
    let mut et = [0.0; 3];
    for (i, &c) in cells[..2].iter().enumerate() {
        let q = super::FemParams {
            mesh: super::MeshSize::Cells(c),
            ..p.clone()
        };
        let r = super::run(&q)?;
        (es[i], et[i]) = (r.energy_sample, r.energy_total);
    }
    (es[2], et[2]) = (fine.energy_sample, fine.energy_total);
    let h = cells.map(|c| 1.0 / c as f64);
    Ok(ErrorEstimate {
        cells,
        sample: richardson(&h, &es, None)?,
        total: richardson(&h, &et, None)?,
    })
}
