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
    /// The extent of the disks' edges: [x_min, x_max, y_min, y_max] (m).
    pub fn disk_extent(&self) -> [f64; 4] {
        let mut e = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in 0..self.len() {
            let (x, y, r) = (self.x[p], self.y[p], self.r[p]);
            e = [
                e[0].min(x - r),
                e[1].max(x + r),
                e[2].min(y - r),
                e[3].max(y + r),
            ];
        }
        e
    }
    /// The left and right side particles, whose mean x displacements give
    /// a test's lateral strain: the disks held by at least two bonds within
    /// one mean radius of the held disks' extreme left (right) edges. A
    /// particle with fewer is free to move (a rattler squeezed out by the
    /// platen moved 17 times the lateral displacement of its neighbours and
    /// put one specimen's ν 22 % high).
    pub fn side_sets(&self) -> (Vec<usize>, Vec<usize>) {
        let rbar = self.mean_radius();
        let mut bonds = vec![0u32; self.len()];
        for &[i, j] in &self.bonds {
            bonds[i as usize] += 1;
            bonds[j as usize] += 1;
        }
        let held = |p: usize| bonds[p] >= 2;
        // The edges of the held disks (a loose disk may stick out).
        let (xmin, xmax) = (0..self.len())
            .filter(|&p| held(p))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(self.x[p] - self.r[p]), hi.max(self.x[p] + self.r[p]))
            });
        let left = (0..self.len())
            .filter(|&p| held(p) && self.x[p] - self.r[p] <= xmin + rbar)
            .collect();
        let right = (0..self.len())
            .filter(|&p| held(p) && self.x[p] + self.r[p] >= xmax - rbar)
            .collect();
        (left, right)
    }
    /// Mean neighbour number N_c = 2 × bonds / particles.
    pub fn coordination_number(&self) -> f64 {
        if self.r.is_empty() {
            return 0.0;
        }
        2.0 * self.bonds.len() as f64 / self.r.len() as f64
    }
}

/// The mean of `values` without its ⌊n/10⌋ smallest and ⌊n/10⌋ largest
/// (a 10 % trimmed mean; NaN when empty): the side sets' displacement. A
/// grain-sized appendage on a side, nearly a mechanism, can move hundreds
/// of times as far as the side (one of 320 specimens: ν = −1.6 from the
/// plain mean); trimming takes it out and costs nothing in scatter (ν's
/// specimen-to-specimen spread 0.0087 against 0.0150 for the median).
pub fn trimmed_mean(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let cut = values.len() / 10;
    let kept = &values[cut..values.len() - cut];
    kept.iter().sum::<f64>() / kept.len() as f64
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

    /// Seed 4 of the twin's lab rectangles: an unbonded disk in the top
    /// right corner, squeezed out sideways by the platen, put the
    /// compression test's ν at 0.262 against the static solve's 0.214.
    #[test]
    fn a_side_particle_held_by_fewer_than_two_bonds_is_not_in_the_side_sets() {
        // A 3 × 2 square lattice of unit disks, bonded along rows and
        // columns, plus a loose disk at the right edge and one hanging
        // from a single bond at the left.
        let mut x = vec![];
        let mut y = vec![];
        for row in 0..2 {
            for col in 0..3 {
                x.push(1.0 + 2.0 * col as f64);
                y.push(1.0 + 2.0 * row as f64);
            }
        }
        x.extend([7.0, -1.0]);
        y.extend([3.5, 1.0]);
        let bonds = vec![
            [0, 1],
            [0, 3],
            [0, 7],
            [1, 2],
            [1, 4],
            [2, 5],
            [3, 4],
            [4, 5],
        ];
        let n = x.len();
        let spec = Specimen {
            width: 8.0,
            height: 4.5,
            x,
            y,
            r: vec![1.0; n],
            bonds,
            bottom: vec![false; n],
            top: vec![false; n],
        };
        let (left, right) = spec.side_sets();
        // The hanging disk 7 sticks out on the left and the loose disk 6
        // on the right: neither counts, nor moves the edges the side sets
        // are measured from (x = 0 and 6).
        assert_eq!(left, vec![0, 3]);
        assert_eq!(right, vec![2, 5]);
    }

    #[test]
    fn a_trimmed_mean_drops_a_tenth_at_each_end() {
        // 19 values 1..=19 and one appendage at 1000: ⌊20/10⌋ = 2 dropped
        // at each end leaves 3..=18, mean 10.5 (the plain mean is 59.5).
        let mut v: Vec<f64> = (1..=19).map(f64::from).collect();
        v.push(1000.0);
        assert_eq!(trimmed_mean(v), 10.5);
        // Fewer than ten values: nothing is dropped.
        assert_eq!(trimmed_mean(vec![1.0, 2.0, 6.0]), 3.0);
        assert!(trimmed_mean(vec![]).is_nan());
    }
}
