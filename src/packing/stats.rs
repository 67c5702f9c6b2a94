//! Packing statistics. All sums run in id / bond order, so
//! the numbers are bit-reproducible.

use std::f64::consts::PI;

use crate::model::Specimen;

/// Summary of a packing and its bond network.
#[derive(Debug, Clone, PartialEq)]
pub struct PackingStats {
    /// Number of particles N.
    pub particles: usize,
    /// Number of particle–particle bonds N_b.
    pub bonds: usize,
    /// Mean neighbour number N_c = 2 N_b / N.
    pub coordination_number: f64,
    /// Particles with fewer than 2 bonds.
    pub rattlers: usize,
    /// N_c of the network without rattlers and their bonds:
    /// 2 · (bonds between non-rattlers) / (non-rattlers); 0 if none remain.
    pub coordination_number_no_rattlers: f64,
    /// Particles farther than 4 r̄ from every wall (centre distance).
    pub bulk_particles: usize,
    /// Mean bond count of the bulk particles (all their bonds); 0 if none.
    pub coordination_number_bulk: f64,
    /// φ = Σ π r² / (W H).
    pub packing_fraction: f64,
    /// φ of each quarter, each disk's area split at the quarter lines
    /// (the quarters sum to 4 φ):
    /// [bottom-left, bottom-right, top-left, top-right].
    pub quarter_fraction: [f64; 4],
    /// max_q |φ_q / φ − 1|.
    pub quarter_deviation: f64,
    pub r_min: f64,
    pub r_max: f64,
    pub r_mean: f64,
    /// Population standard deviation of r.
    pub r_std: f64,
    /// std / mean of r.
    pub polydispersity: f64,
    /// Mean over bonds of max(δ, 0) / r̄_ij, δ = r_i + r_j − d, r̄_ij = (r_i + r_j)/2.
    pub overlap_mean: f64,
    /// Max over bonds of δ / r̄_ij (0 if no bond overlaps).
    pub overlap_max: f64,
    /// Fabric anisotropy a = 2 (λ1 − λ2)/(λ1 + λ2) of F = ⟨n ⊗ n⟩ (see [`fabric_anisotropy`]).
    pub fabric_anisotropy: f64,
    /// Major fabric direction, degrees in [0, 180).
    pub fabric_angle_deg: f64,
    /// Share of particles touching any wall (edge tolerance 1e-9·L + tol·r).
    pub boundary_fraction: f64,
}

/// Fabric anisotropy of the bond normals and its major direction (degrees).
///
/// F = (1/N_b) Σ n ⊗ n (trace 1), eigenvalues λ1 ≥ λ2; a = 2(λ1 − λ2)/(λ1 + λ2)
/// with λ1 − λ2 = √((F_xx − F_yy)² + 4 F_xy²). This is Rothenburg's a in the
/// normal density E(θ) = (1 + a cos 2(θ − θ_a)) / 2π: 0 for an isotropic
/// network (and for hexagonal and square lattices), 2 when all normals are
/// parallel. For N_b independent isotropic normals its expected value is
/// ≈ √(π / (2 N_b)).
pub fn fabric_anisotropy(s: &Specimen) -> (f64, f64) {
    let (mut fxx, mut fyy, mut fxy) = (0.0, 0.0, 0.0);
    for &[i, j] in &s.bonds {
        let (i, j) = (i as usize, j as usize);
        let (dx, dy) = (s.x[j] - s.x[i], s.y[j] - s.y[i]);
        let d2 = dx * dx + dy * dy;
        if d2 > 0.0 {
            fxx += dx * dx / d2;
            fyy += dy * dy / d2;
            fxy += dx * dy / d2;
        }
    }
    let tr = fxx + fyy;
    if tr <= 0.0 {
        return (0.0, 0.0);
    }
    let dev = (fxx - fyy).hypot(2.0 * fxy);
    let mut angle = 0.5 * (2.0 * fxy).atan2(fxx - fyy).to_degrees();
    if angle < 0.0 {
        angle += 180.0;
    }
    (2.0 * dev / tr, angle)
}

/// Number of bonds of every particle.
pub fn degrees(s: &Specimen) -> Vec<u32> {
    let mut deg = vec![0u32; s.len()];
    for &[i, j] in &s.bonds {
        deg[i as usize] += 1;
        deg[j as usize] += 1;
    }
    deg
}

/// φ = Σ π r² / (W H).
pub fn packing_fraction(s: &Specimen) -> f64 {
    s.r.iter().map(|r| PI * r * r).sum::<f64>() / (s.width * s.height)
}

fn quarter_fractions(s: &Specimen) -> [f64; 4] {
    let mut area = [0.0; 4];
    let (hw, hh) = (0.5 * s.width, 0.5 * s.height);
    for k in 0..s.len() {
        let parts = disk_quarters(s.x[k] - hw, s.y[k] - hh, s.r[k]);
        for q in 0..4 {
            area[q] += parts[q];
        }
    }
    area.map(|a| a / (hw * hh))
}

/// Area of a disk of radius r centred at (cx, cy) relative to the quarter
/// lines' crossing, split into the quarters [x < 0 ∧ y < 0, x ≥ 0 ∧ y < 0,
/// x < 0 ∧ y ≥ 0, x ≥ 0 ∧ y ≥ 0]; the parts sum to π r². A disk that a line
/// cuts is shared by area, not given whole to the quarter of its centre
/// (with 50 disks per quarter one disk is 2 % of φ_q).
pub(crate) fn disk_quarters(cx: f64, cy: f64, r: f64) -> [f64; 4] {
    let full = PI * r * r;
    // area with y < v (centre frame): r² (π − acos(v/r)) + v √(r² − v²)
    let below = |v: f64| {
        if v <= -r {
            0.0
        } else if v >= r {
            full
        } else {
            r * r * (PI - (v / r).acos()) + v * (r * r - v * v).sqrt()
        }
    };
    let (u, v) = (-cx, -cy);
    let left = below(u);
    let low = below(v);
    let q00 = if u <= -r || v <= -r {
        0.0
    } else if u >= r {
        low
    } else if v >= r {
        left
    } else {
        // ∫_{−r}^{u} max(0, min(v, h) + h) dx, h = √(r² − x²), with
        // x = −r cos θ; midpoint rule (error ≈ 1e-6 of π r²)
        let (n, end) = (512, (-u / r).acos());
        let dt = end / n as f64;
        (0..n)
            .map(|k| {
                let th = (k as f64 + 0.5) * dt;
                let h = r * th.sin();
                (v.min(h) + h).max(0.0) * h
            })
            .sum::<f64>()
            * dt
    };
    let q10 = low - q00;
    let q01 = left - q00;
    [q00, q10, q01, full - q00 - q10 - q01]
}

/// (min, max, mean, population std) of r.
fn radius_stats(r: &[f64]) -> (f64, f64, f64, f64) {
    let n = r.len().max(1) as f64;
    let mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|ri| (ri - mean) * (ri - mean)).sum::<f64>() / n;
    let min = r.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let max = r.iter().fold(0.0f64, |a, &b| a.max(b));
    (min, max, mean, var.sqrt())
}

/// (mean of max(δ,0)/r̄_ij, max δ/r̄_ij) over bonds.
fn overlap_stats(s: &Specimen) -> (f64, f64) {
    let (mut sum, mut max) = (0.0f64, 0.0f64);
    for &[i, j] in &s.bonds {
        let (i, j) = (i as usize, j as usize);
        let d = (s.x[j] - s.x[i]).hypot(s.y[j] - s.y[i]);
        let rel = (s.r[i] + s.r[j] - d) / (0.5 * (s.r[i] + s.r[j]));
        sum += rel.max(0.0);
        max = max.max(rel);
    }
    (sum / s.bonds.len().max(1) as f64, max)
}

/// (rattlers, N_c without rattlers).
fn rattler_stats(s: &Specimen, deg: &[u32]) -> (usize, f64) {
    let rattlers = deg.iter().filter(|&&d| d < 2).count();
    let kept = s.len() - rattlers;
    let kept_bonds = s
        .bonds
        .iter()
        .filter(|b| deg[b[0] as usize] >= 2 && deg[b[1] as usize] >= 2)
        .count();
    let nc = if kept > 0 {
        2.0 * kept_bonds as f64 / kept as f64
    } else {
        0.0
    };
    (rattlers, nc)
}

/// (bulk particles, their mean bond count): centres more than 4 r̄ from every wall.
fn bulk_stats(s: &Specimen, deg: &[u32], r_mean: f64) -> (usize, f64) {
    let m = 4.0 * r_mean;
    let (mut count, mut sum) = (0usize, 0u64);
    for ((&x, &y), &d) in s.x.iter().zip(&s.y).zip(deg) {
        if x > m && x < s.width - m && y > m && y < s.height - m {
            count += 1;
            sum += u64::from(d);
        }
    }
    (
        count,
        if count > 0 {
            sum as f64 / count as f64
        } else {
            0.0
        },
    )
}

fn boundary_fraction(s: &Specimen, tol: f64) -> f64 {
    let eps = |ri: f64| 1e-9 * s.width + tol * ri;
    let touching = (0..s.len())
        .filter(|&k| {
            let (x, r) = (s.x[k], s.r[k]);
            s.bottom[k] || s.top[k] || x - r <= eps(r) || x + r >= s.width - eps(r)
        })
        .count();
    touching as f64 / s.len().max(1) as f64
}

/// All statistics of `s`; `tol` is the bond tolerance (for the side-wall test
/// of `boundary_fraction`, consistent with the bottom/top flags).
pub fn statistics(s: &Specimen, tol: f64) -> PackingStats {
    let deg = degrees(s);
    let (r_min, r_max, r_mean, r_std) = radius_stats(&s.r);
    let (rattlers, nc_kept) = rattler_stats(s, &deg);
    let (bulk_particles, nc_bulk) = bulk_stats(s, &deg, r_mean);
    let (overlap_mean, overlap_max) = overlap_stats(s);
    let (fabric, angle) = fabric_anisotropy(s);
    let phi = packing_fraction(s);
    let quarters = quarter_fractions(s);
    let quarter_deviation = quarters
        .iter()
        .fold(0.0f64, |a, q| a.max((q / phi - 1.0).abs()));
    PackingStats {
        particles: s.len(),
        bonds: s.bonds.len(),
        coordination_number: s.coordination_number(),
        rattlers,
        coordination_number_no_rattlers: nc_kept,
        bulk_particles,
        coordination_number_bulk: nc_bulk,
        packing_fraction: phi,
        quarter_fraction: quarters,
        quarter_deviation,
        r_min,
        r_max,
        r_mean,
        r_std,
        polydispersity: if r_mean > 0.0 { r_std / r_mean } else { 0.0 },
        overlap_mean,
        overlap_max,
        fabric_anisotropy: fabric,
        fabric_angle_deg: angle,
        boundary_fraction: boundary_fraction(s, tol),
    }
}
