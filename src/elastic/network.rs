//! Bond kinematics and the linear spring network (docs/method.md, section 1).
//!
//! For a bond i→j with n = (xj − xi)/|xj − xi| and t = (−ny, nx):
//!
//! ```text
//! un = n·(uj − ui)                      = bn · q
//! us = t·(uj − ui) − ℓi θi − ℓj θj      = bs · q
//! q  = [uxi, uyi, θi, uxj, uyj, θj]
//! bn = [−nx, −ny, 0,   nx,  ny, 0  ]
//! bs = [ ny, −nx, −ℓi, −ny, nx, −ℓj]
//! ```
//!
//! The lever arms are the distances from the centres to the contact point,
//! ℓi = d ri/(ri + rj), ℓj = d rj/(ri + rj) with d = |xj − xi|: equal to ri, rj
//! for touching disks (docs/method.md, section 1 literally) and, for overlapping or
//! gapped bonds, the only choice with ℓi + ℓj = d, which makes a rigid
//! rotation (ux = −ω y, uy = ω x, θ = ω) strain-free (objectivity). With the
//! radii themselves a rigid rotation would shear every bond by
//! ω (d − ri − rj).
//!
//! Energy ½ kn un² + ½ ks us² (eq 2); the 6×6 bond stiffness is
//! kn bn bnᵀ + ks bs bsᵀ and the bond's internal force on q is
//! bnᵀ kn un + bsᵀ ks us.

use super::ElasticError;
use crate::model::Specimen;

/// Degree-of-freedom map: `map[i] = [ux, uy, θ]` indices into the unknown
/// vector, [`FIXED`] for constrained ones. Several particles may share one
/// index (a rigid platen).
pub type Dofs = crate::sparse::Dofs<3>;
pub use crate::sparse::FIXED;

/// One linear bond: geometry and stiffness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bond {
    pub i: u32,
    pub j: u32,
    /// Unit normal from i to j.
    pub nx: f64,
    pub ny: f64,
    /// Lever arms ℓi, ℓj (m) from the centres to the contact point.
    pub li: f64,
    pub lj: f64,
    /// Normal and shear stiffness (N/m).
    pub kn: f64,
    pub ks: f64,
}

impl Bond {
    /// The six global indices of the bond's DOFs (ux_i, uy_i, θ_i, ux_j,
    /// uy_j, θ_j).
    #[inline]
    pub fn dofs(&self, dofs: &Dofs) -> [u32; 6] {
        let di = dofs.map[self.i as usize];
        let dj = dofs.map[self.j as usize];
        [di[0], di[1], di[2], dj[0], dj[1], dj[2]]
    }

    /// Rows bn, bs of the strain operator (module docs).
    #[inline]
    pub fn b_rows(&self) -> ([f64; 6], [f64; 6]) {
        let (nx, ny) = (self.nx, self.ny);
        (
            [-nx, -ny, 0.0, nx, ny, 0.0],
            [ny, -nx, -self.li, -ny, nx, -self.lj],
        )
    }

    /// (un, us) for the local displacement vector q.
    #[inline]
    pub fn strains_local(&self, q: &[f64; 6]) -> (f64, f64) {
        let (bn, bs) = self.b_rows();
        let mut un = 0.0;
        let mut us = 0.0;
        for k in 0..6 {
            un += bn[k] * q[k];
            us += bs[k] * q[k];
        }
        (un, us)
    }

    /// (un, us) from per-particle displacement and rotation arrays.
    #[inline]
    pub fn strains(&self, ux: &[f64], uy: &[f64], theta: &[f64]) -> (f64, f64) {
        let (i, j) = (self.i as usize, self.j as usize);
        self.strains_local(&[ux[i], uy[i], theta[i], ux[j], uy[j], theta[j]])
    }

    /// ½ kn un² + ½ ks us² (eq 2), J (not yet divided by t).
    #[inline]
    pub fn energy(&self, un: f64, us: f64) -> f64 {
        0.5 * (self.kn * un * un + self.ks * us * us)
    }

    /// 6×6 bond stiffness kn bn bnᵀ + ks bs bsᵀ, row-major.
    #[inline]
    pub fn stiffness(&self) -> [[f64; 6]; 6] {
        let (bn, bs) = self.b_rows();
        let mut k = [[0.0; 6]; 6];
        for a in 0..6 {
            for b in 0..6 {
                k[a][b] = self.kn * bn[a] * bn[b] + self.ks * bs[a] * bs[b];
            }
        }
        k
    }
}

/// The surviving bonds of a specimen with their stiffnesses.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Number of particles (all, pruned included).
    pub n: usize,
    /// Particle centres (m), for the fill-reducing ordering.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub bonds: Vec<Bond>,
    /// Index of each bond in `Specimen::bonds`.
    pub bond_id: Vec<usize>,
}

impl Network {
    /// Builds the bonds flagged in `keep`; `stiffness(ri, rj)` gives (kn, ks).
    pub fn build(
        s: &Specimen,
        keep: &[bool],
        stiffness: impl Fn(f64, f64) -> (f64, f64),
    ) -> Result<Self, ElasticError> {
        let mut bonds = Vec::new();
        let mut bond_id = Vec::new();
        for (id, &[i, j]) in s.bonds.iter().enumerate() {
            if !keep[id] {
                continue;
            }
            let (iu, ju) = (i as usize, j as usize);
            let dx = s.x[ju] - s.x[iu];
            let dy = s.y[ju] - s.y[iu];
            let d = dx.hypot(dy);
            if d.is_nan() || d <= 0.0 {
                return Err(ElasticError::BadSpecimen(format!(
                    "bond {id}: particles {i} and {j} coincide"
                )));
            }
            let (kn, ks) = stiffness(s.r[iu], s.r[ju]);
            if !(kn.is_finite() && kn > 0.0 && ks.is_finite() && ks >= 0.0) {
                return Err(ElasticError::BadSpecimen(format!(
                    "bond {id}: stiffness kn = {kn}, ks = {ks}"
                )));
            }
            let (ri, rj) = (s.r[iu], s.r[ju]);
            let (li, lj) = (d * ri / (ri + rj), d * rj / (ri + rj));
            bonds.push(Bond {
                i,
                j,
                nx: dx / d,
                ny: dy / d,
                li,
                lj,
                kn,
                ks,
            });
            bond_id.push(id);
        }
        Ok(Self {
            n: s.len(),
            x: s.x.clone(),
            y: s.y.clone(),
            bonds,
            bond_id,
        })
    }

    /// Strain energy Σ ½ kn un² + ½ ks us² (J) of a per-particle field.
    pub fn energy(&self, ux: &[f64], uy: &[f64], theta: &[f64]) -> f64 {
        self.bonds
            .iter()
            .map(|b| {
                let (un, us) = b.strains(ux, uy, theta);
                b.energy(un, us)
            })
            .sum()
    }

    /// Internal force K u (gradient of the strain energy) on the unknowns,
    /// computed bond by bond (independent of the assembled matrix).
    pub fn internal_force(&self, dofs: &Dofs, u: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for b in &self.bonds {
            let g = b.dofs(dofs);
            let mut q = [0.0; 6];
            for k in 0..6 {
                if g[k] != FIXED {
                    q[k] = u[g[k] as usize];
                }
            }
            let (un, us) = b.strains_local(&q);
            let (bn, bs) = b.b_rows();
            let (fnn, fs) = (b.kn * un, b.ks * us);
            for k in 0..6 {
                if g[k] != FIXED {
                    out[g[k] as usize] += bn[k] * fnn + bs[k] * fs;
                }
            }
        }
    }

    /// Diagonal of K and the absolute row sums Σ_bonds Σ_b |K_ab| (an upper
    /// bound of the Gershgorin radius plus diagonal).
    pub fn diagonal_and_abs_rows(&self, dofs: &Dofs) -> (Vec<f64>, Vec<f64>) {
        let mut diag = vec![0.0; dofs.free];
        let mut rows = vec![0.0; dofs.free];
        for b in &self.bonds {
            let g = b.dofs(dofs);
            let k = b.stiffness();
            for a in 0..6 {
                if g[a] == FIXED {
                    continue;
                }
                for c in 0..6 {
                    if g[c] == FIXED {
                        continue;
                    }
                    rows[g[a] as usize] += k[a][c].abs();
                    if g[c] == g[a] {
                        diag[g[a] as usize] += k[a][c];
                    }
                }
            }
        }
        (diag, rows)
    }
}

/// Σ a_i b_i (sequential: deterministic).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Euclidean norm.
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}
