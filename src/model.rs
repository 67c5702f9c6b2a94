//! Plain data shared by the physics modules: the disk specimen, the section
//! model (how a 2D disk network gets a thickness) and the contact-stiffness
//! formulas of the paper (docs/method.md, section 1). No I/O here.

use std::f64::consts::PI;

/// How a bond failed: the one failure-mode type of the DEM, the fracture
/// statistics and the figures, and its spelling in the `mode` column of a
/// `breaks` table ([`BreakMode::name`], [`BreakMode::from_name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BreakMode {
    /// The normal force exceeded σ_t a_c (tension cut-off).
    Tension,
    /// |τ| > c + σ_n tan φ (Mohr–Coulomb, σ_n compressive positive).
    Shear,
}

impl BreakMode {
    /// The column spelling: `tension` or `shear`.
    pub fn name(self) -> &'static str {
        match self {
            BreakMode::Tension => "tension",
            BreakMode::Shear => "shear",
        }
    }

    /// The mode a column spelling names; `None` for anything else.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "tension" => Some(BreakMode::Tension),
            "shear" => Some(BreakMode::Shear),
            _ => None,
        }
    }
}

/// The displacement condition on the specimen's bottom edge, shared by the
/// FEM reference (its bottom nodes, or the bottom plate's) and the spring
/// network (the particles flagged `bottom`; their rotations stay free).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bottom {
    /// u_x = u_y = 0 along the whole bottom edge.
    Fixed,
    /// u_y = 0 along the bottom edge and u_x = 0 at its leftmost point only
    /// (removes the rigid translation; the sides stay free).
    Roller,
}

/// A rectangular specimen `[0, width] × [0, height]` filled with disks, as a
/// structure of arrays indexed by particle id, plus its bond list.
#[derive(Debug, Clone, PartialEq)]
pub struct Specimen {
    /// Specimen width W (m).
    pub width: f64,
    /// Specimen height H (m).
    pub height: f64,
    /// Centre x (m).
    pub x: Vec<f64>,
    /// Centre y (m).
    pub y: Vec<f64>,
    /// Radius (m).
    pub r: Vec<f64>,
    /// Particle–particle bonds `[i, j]` with `i < j`, sorted lexicographically.
    pub bonds: Vec<[u32; 2]>,
    /// Particle touches the bottom edge (y − r ≤ edge tolerance).
    pub bottom: Vec<bool>,
    /// Particle touches the top edge (y + r ≥ H − edge tolerance).
    pub top: Vec<bool>,
}

impl Specimen {
    pub fn len(&self) -> usize {
        self.r.len()
    }
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
    /// Mean radius r̄ (m).
    pub fn mean_radius(&self) -> f64 {
        if self.r.is_empty() {
            return 0.0;
        }
        self.r.iter().sum::<f64>() / self.r.len() as f64
    }
    /// Mean neighbour number N_c = 2 × bonds / particles.
    pub fn coordination_number(&self) -> f64 {
        if self.r.is_empty() {
            return 0.0;
        }
        2.0 * self.bonds.len() as f64 / self.r.len() as f64
    }
}

/// How the 2D model gets a thickness (docs/method.md, section 1, "thickness
/// convention"). The same contact area a_c is used for stiffness, fracture
/// energy and fracture degree; the two modes are never mixed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Section {
    /// Eqs 1/6 literally: a_c = π r_s²; the layer is a sphere monolayer of
    /// thickness t = 2 r̄.
    Paper,
    /// True 2D bonds of thickness `thickness` (m): a_c = 2 r_s t.
    Slab { thickness: f64 },
}

impl Section {
    /// Contact area a_c (m²) of a bond whose smaller radius is `rs`.
    pub fn contact_area(&self, rs: f64) -> f64 {
        match *self {
            Section::Paper => PI * rs * rs,
            Section::Slab { thickness } => 2.0 * rs * thickness,
        }
    }
    /// Section thickness t (m): 2 r̄ for `Paper`, the slab thickness otherwise.
    pub fn thickness(&self, mean_radius: f64) -> f64 {
        match *self {
            Section::Paper => 2.0 * mean_radius,
            Section::Slab { thickness } => thickness,
        }
    }
}

/// Contact stiffness formula (docs/method.md, section 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stiffness {
    /// Eq 1, uniform spheres: K = α E a_c(r) / (2r) with r the pair's mean radius.
    Eq1,
    /// Eq 5 as printed: K = α E a_c(rs + rl) / (2 (rs + rl)).
    Eq5,
    /// Eq 6 (the paper's polydisperse proposal): K = α E a_c(rs) / (rs + rl).
    Eq6,
    /// Explicit kn, ks (N/m), for tests; α still multiplies them.
    Explicit { kn: f64, ks: f64 },
}

impl Stiffness {
    /// Normal and shear stiffness (kn, ks) in N/m of the bond between disks
    /// of radii `ri`, `rj`, for Young's modulus `e` and shear modulus `g`
    /// (Pa), energy-correction factor `alpha` (eqs 1, 4, 5, 6).
    pub fn bond(
        &self,
        section: Section,
        e: f64,
        g: f64,
        alpha: f64,
        ri: f64,
        rj: f64,
    ) -> (f64, f64) {
        let (rs, rl) = if ri <= rj { (ri, rj) } else { (rj, ri) };
        let geom = match *self {
            // eq 1: π E r² / (2r)
            Stiffness::Eq1 => {
                let r = 0.5 * (rs + rl);
                section.contact_area(r) / (2.0 * r)
            }
            // eq 5 (printed): π E (rs+rl)² / (2 (rs+rl))
            Stiffness::Eq5 => section.contact_area(rs + rl) / (2.0 * (rs + rl)),
            // eq 6: π E rs² / (rs + rl)
            Stiffness::Eq6 => section.contact_area(rs) / (rs + rl),
            Stiffness::Explicit { kn, ks } => return (alpha * kn, alpha * ks),
        };
        (alpha * e * geom, alpha * g * geom)
    }
}

/// Shear modulus G = E / (2 (1 + ν)).
pub fn shear_modulus(e: f64, nu: f64) -> f64 {
    e / (2.0 * (1.0 + nu))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq6_equals_eq1_for_equal_radii() {
        let (e, g) = (30e9, shear_modulus(30e9, 0.3));
        let r = 0.7e-3;
        let a = Stiffness::Eq1.bond(Section::Paper, e, g, 1.0, r, r);
        let b = Stiffness::Eq6.bond(Section::Paper, e, g, 1.0, r, r);
        assert!((a.0 - b.0).abs() < 1e-9 * a.0 && (a.1 - b.1).abs() < 1e-9 * a.1);
        // eq 1: Kn = π E r / 2
        assert!((a.0 - PI * e * r / 2.0).abs() < 1e-6 * a.0);
    }
}
