//! Fracture statistics of a bonded-particle run (paper section 5, docs/method.md
//! section 5). Pure numerics, no I/O.
//!
//! Input is the set of broken bonds as plain arrays ([`Breaks`]: contact
//! point x_c, contact area a_c, mode, axial strain at breakage) and the
//! elastic reference ([`Reference`]: A_t = Σ a_c over the bonds of the
//! elastic reference state, specimen width Lx and height Ly, origin at the
//! bottom-left corner).
//!
//! * Fracture degree (eq 12): D = Σ_broken a_c / A_t, split by mode.
//! * Fracture field (eq 13): fD(x0, y0) = (1/A_t) Σ a_c H(x0 − x_c) H(y0 − y_c)
//!   on a grid, and its finite-difference gradients fD_i = ∂fD/∂x_i (eq 14).
//! * Literal fracture gradient and direction (eqs 15–16, closed forms):
//!   DD_x = Σ a_c (Ly − y_c) / (V Lx A_t), DD_y = Σ a_c (Lx − x_c) / (V Ly A_t),
//!   V = Lx Ly, nDD = normalise(V Lx DD_x, V Ly DD_y).
//! * Crack orientation (docs/method.md decision): major eigenvector of the
//!   area-weighted covariance of broken contact points, angle in [0°, 180°),
//!   anisotropy (λ1 − λ2)/(λ1 + λ2).
//!
//! The contact area a_c must come from the same [`crate::model::Section`]
//! as the stiffness (never mixed); [`reference_area`] and [`contact_point`]
//! compute A_t and x_c from a specimen.

use crate::model::{Section, Specimen};

/// Errors of the fracture statistics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FractureError {
    /// A_t ≤ 0: the reference state has no bonds.
    #[error("no bonds: total contact area of the reference state A_t = {0} (must be > 0)")]
    NoBonds(f64),
    /// A field grid with nx = 0 or ny = 0 cells.
    #[error("grid of zero cells: nx = {nx}, ny = {ny} (both must be ≥ 1)")]
    EmptyGrid { nx: usize, ny: usize },
    /// The requested state lies after the last recorded strain of the run.
    #[error("state at axial strain {strain} is beyond the run's end (max strain {max_strain})")]
    BeyondRunEnd { strain: f64, max_strain: f64 },
    /// A NaN in the named input.
    #[error("NaN in {0}")]
    NaN(&'static str),
    /// Non-positive or infinite specimen size.
    #[error("invalid specimen size Lx = {lx}, Ly = {ly} (both must be finite and > 0)")]
    BadGeometry { lx: f64, ly: f64 },
    /// The requested post-peak state lies before the stress peak.
    #[error("state at axial strain {strain} is not post-peak (peak at strain {peak_strain})")]
    BeforePeak { strain: f64, peak_strain: f64 },
    /// A stress–strain curve without points.
    #[error("empty stress–strain curve")]
    EmptyCurve,
    /// The arrays of [`Breaks`] (or of a curve) differ in length.
    #[error("break arrays differ in length: {0}")]
    LengthMismatch(String),
}

pub type Result<T> = std::result::Result<T, FractureError>;

pub use crate::model::BreakMode;

/// Broken bonds as a structure of arrays, one entry per bond.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Breaks {
    /// Contact point x_c (m), origin at the specimen's bottom-left corner.
    pub x: Vec<f64>,
    /// Contact point y_c (m).
    pub y: Vec<f64>,
    /// Contact area a_c (m²), same section model as A_t.
    pub area: Vec<f64>,
    /// Failure mode.
    pub mode: Vec<BreakMode>,
    /// Axial strain at which the bond broke (the loading parameter, increasing
    /// along the run, e.g. |ε_axial|).
    pub strain: Vec<f64>,
}

/// The elastic reference of a run: A_t and the specimen size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// A_t = Σ a_c over the bonds of the elastic reference state (m²).
    pub total_area: f64,
    /// Specimen width Lx (m).
    pub width: f64,
    /// Specimen height Ly (m).
    pub height: f64,
}

impl Reference {
    /// Checks A_t > 0, Lx, Ly > 0 and no NaN.
    pub fn validate(&self) -> Result<()> {
        if self.total_area.is_nan() {
            return Err(FractureError::NaN("A_t"));
        }
        if self.width.is_nan() || self.height.is_nan() {
            return Err(FractureError::NaN("specimen size"));
        }
        if self.total_area.is_infinite() || self.total_area <= 0.0 {
            return Err(FractureError::NoBonds(self.total_area));
        }
        if !(self.width.is_finite()
            && self.height.is_finite()
            && self.width > 0.0
            && self.height > 0.0)
        {
            return Err(FractureError::BadGeometry {
                lx: self.width,
                ly: self.height,
            });
        }
        Ok(())
    }
    /// V = Lx Ly (m², the 2D "volume" of eq 15).
    pub fn volume(&self) -> f64 {
        self.width * self.height
    }
}

impl Breaks {
    /// Number of broken bonds.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Appends one broken bond.
    pub fn push(&mut self, x: f64, y: f64, area: f64, mode: BreakMode, strain: f64) {
        self.x.push(x);
        self.y.push(y);
        self.area.push(area);
        self.mode.push(mode);
        self.strain.push(strain);
    }
    /// Checks equal lengths and no NaN.
    pub fn validate(&self) -> Result<()> {
        let n = self.x.len();
        let lens = [
            self.y.len(),
            self.area.len(),
            self.mode.len(),
            self.strain.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(FractureError::LengthMismatch(format!(
                "x {n}, y {}, area {}, mode {}, strain {}",
                lens[0], lens[1], lens[2], lens[3]
            )));
        }
        for (v, name) in [
            (&self.x, "contact point x_c"),
            (&self.y, "contact point y_c"),
            (&self.area, "contact area a_c"),
            (&self.strain, "break strain"),
        ] {
            if v.iter().any(|a| a.is_nan()) {
                return Err(FractureError::NaN(name));
            }
        }
        Ok(())
    }

    /// The state at axial strain ε: all bonds with break strain ≤ ε.
    /// `max_strain` is the last strain the run reached; ε > max_strain is
    /// [`FractureError::BeyondRunEnd`].
    pub fn up_to(&self, strain: f64, max_strain: f64) -> Result<Breaks> {
        self.validate()?;
        check_state(strain, max_strain)?;
        let mut out = Breaks::default();
        for k in 0..self.len() {
            if self.strain[k] <= strain {
                out.push(
                    self.x[k],
                    self.y[k],
                    self.area[k],
                    self.mode[k],
                    self.strain[k],
                );
            }
        }
        Ok(out)
    }
}

fn check_state(strain: f64, max_strain: f64) -> Result<()> {
    if strain.is_nan() {
        return Err(FractureError::NaN("state strain"));
    }
    if max_strain.is_nan() {
        return Err(FractureError::NaN("run's max strain"));
    }
    if strain > max_strain {
        return Err(FractureError::BeyondRunEnd { strain, max_strain });
    }
    Ok(())
}

fn validate(breaks: &Breaks, reference: &Reference) -> Result<()> {
    reference.validate()?;
    breaks.validate()
}

/// Contact point of the bond i–j (docs/method.md, section 5):
/// x_c = x_i + (r_i + (d − r_i − r_j)/2) n, n = (x_j − x_i)/d, d = |x_j − x_i|.
/// Returns (x_c, y_c, n). Coincident centres give n = (1, 0).
pub fn contact_point(xi: f64, yi: f64, ri: f64, xj: f64, yj: f64, rj: f64) -> (f64, f64, [f64; 2]) {
    let (dx, dy) = (xj - xi, yj - yi);
    let d = dx.hypot(dy);
    let n = if d > 0.0 {
        [dx / d, dy / d]
    } else {
        [1.0, 0.0]
    };
    let s = ri + 0.5 * (d - ri - rj);
    (xi + s * n[0], yi + s * n[1], n)
}

/// A_t = Σ_bonds a_c(r_s) (m²) over the specimen's bond list, a_c from the
/// section model (π r_s² for `Paper`, 2 r_s t for `Slab`).
pub fn reference_area(specimen: &Specimen, section: Section) -> f64 {
    specimen
        .bonds
        .iter()
        .map(|&[i, j]| {
            let rs = specimen.r[i as usize].min(specimen.r[j as usize]);
            section.contact_area(rs)
        })
        .sum()
}

/// Fracture degree (eq 12), total and by mode: D = Σ_broken a_c / A_t.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FractureDegree {
    pub total: f64,
    pub tension: f64,
    pub shear: f64,
}

/// Eq 12 over all bonds in `breaks` (filter first with [`Breaks::up_to`]).
pub fn fracture_degree(breaks: &Breaks, reference: &Reference) -> Result<FractureDegree> {
    validate(breaks, reference)?;
    let (mut t, mut s) = (0.0, 0.0);
    for (a, m) in breaks.area.iter().zip(&breaks.mode) {
        match m {
            BreakMode::Tension => t += a,
            BreakMode::Shear => s += a,
        }
    }
    let at = reference.total_area;
    Ok(FractureDegree {
        total: (t + s) / at,
        tension: t / at,
        shear: s / at,
    })
}

/// D(ε) on a strain grid (eq 12 at each state), as a structure of arrays.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DegreeSeries {
    pub strain: Vec<f64>,
    pub total: Vec<f64>,
    pub tension: Vec<f64>,
    pub shear: Vec<f64>,
}

/// D(ε_k) = Σ_{ε_b ≤ ε_k} a_c / A_t for each grid strain ε_k (any order);
/// every ε_k must be ≤ `max_strain`. O((n + m) log n).
/// `n` strains evenly spaced on [0, max_strain] for [`degree_series`],
/// ending exactly at `max_strain`: ε_k = max_strain · (k / (n − 1)), whose
/// factor is exactly 1 at the end (max_strain · k / (n − 1) can round one
/// ulp past the run's end and be refused). `n` < 2 gives `[max_strain]`.
pub fn strain_grid(max_strain: f64, n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![max_strain];
    }
    (0..n)
        .map(|k| max_strain * (k as f64 / (n - 1) as f64))
        .collect()
}

pub fn degree_series(
    breaks: &Breaks,
    reference: &Reference,
    strains: &[f64],
    max_strain: f64,
) -> Result<DegreeSeries> {
    validate(breaks, reference)?;
    for &e in strains {
        check_state(e, max_strain)?;
    }
    let mut order: Vec<usize> = (0..breaks.len()).collect();
    order.sort_by(|&a, &b| breaks.strain[a].total_cmp(&breaks.strain[b]));
    // cumulative sums after the k-th break in strain order
    let mut cum_t = Vec::with_capacity(order.len() + 1);
    let mut cum_s = Vec::with_capacity(order.len() + 1);
    let (mut t, mut s) = (0.0, 0.0);
    cum_t.push(0.0);
    cum_s.push(0.0);
    for &k in &order {
        match breaks.mode[k] {
            BreakMode::Tension => t += breaks.area[k],
            BreakMode::Shear => s += breaks.area[k],
        }
        cum_t.push(t);
        cum_s.push(s);
    }
    let at = reference.total_area;
    let mut out = DegreeSeries::default();
    for &e in strains {
        let n = order.partition_point(|&k| breaks.strain[k] <= e);
        out.strain.push(e);
        out.tension.push(cum_t[n] / at);
        out.shear.push(cum_s[n] / at);
        out.total.push((cum_t[n] + cum_s[n]) / at);
    }
    Ok(out)
}

/// Fracture field fD (eq 13) at the nodes of an nx × ny cell grid over
/// [0, Lx] × [0, Ly] and its gradients fD_i = ∂fD/∂x_i (eq 14).
///
/// Nodes x_i = i Lx/nx (i = 0..=nx), y_j = j Ly/ny (j = 0..=ny); arrays are
/// row-major with index `j * (nx + 1) + i`. H(0) = 1, so fD(Lx, Ly) = D for
/// points inside the specimen. Gradients are second-order central
/// differences inside and one-sided at the edges (numpy.gradient).
#[derive(Debug, Clone, PartialEq)]
pub struct FractureField {
    /// Number of cells along x.
    pub nx: usize,
    /// Number of cells along y.
    pub ny: usize,
    /// Node x coordinates (m), length nx + 1.
    pub x: Vec<f64>,
    /// Node y coordinates (m), length ny + 1.
    pub y: Vec<f64>,
    /// fD (dimensionless), length (nx + 1)(ny + 1).
    pub value: Vec<f64>,
    /// ∂fD/∂x0 (1/m).
    pub grad_x: Vec<f64>,
    /// ∂fD/∂y0 (1/m).
    pub grad_y: Vec<f64>,
    /// The specimen and A_t the field was computed with.
    pub reference: Reference,
}

impl FractureField {
    /// Index of node (i, j).
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * (self.nx + 1) + i
    }

    /// Numerical DD (eq 15) from the field: DD_i = (1/(V L_i)) ∫_V ∂fD/∂x_i dV,
    /// trapezoidal rule over the nodes. Converges to [`fracture_gradient`]
    /// as the grid is refined (exact along the differentiated direction).
    pub fn mean_gradient(&self) -> (f64, f64) {
        let (nx, ny) = (self.nx, self.ny);
        let (dx, dy) = (
            self.reference.width / nx as f64,
            self.reference.height / ny as f64,
        );
        let w = |i: usize, n: usize| if i == 0 || i == n { 0.5 } else { 1.0 };
        let (mut gx, mut gy) = (0.0, 0.0);
        for j in 0..=ny {
            for i in 0..=nx {
                let wt = w(i, nx) * w(j, ny) * dx * dy;
                let k = self.index(i, j);
                gx += wt * self.grad_x[k];
                gy += wt * self.grad_y[k];
            }
        }
        let v = self.reference.volume();
        (
            gx / (v * self.reference.width),
            gy / (v * self.reference.height),
        )
    }
}

/// Eq 13 on the nodes of an nx × ny grid, with its gradients.
pub fn fracture_field(
    breaks: &Breaks,
    reference: &Reference,
    nx: usize,
    ny: usize,
) -> Result<FractureField> {
    validate(breaks, reference)?;
    if nx == 0 || ny == 0 {
        return Err(FractureError::EmptyGrid { nx, ny });
    }
    let (lx, ly) = (reference.width, reference.height);
    let x: Vec<f64> = (0..=nx).map(|i| i as f64 * lx / nx as f64).collect();
    let y: Vec<f64> = (0..=ny).map(|j| j as f64 * ly / ny as f64).collect();
    let w = nx + 1;
    // first node index with coordinate ≥ c (H(x0 − x_c) = 1 from there on)
    let first = |c: f64, nodes: &[f64]| nodes.partition_point(|&v| v < c);
    let mut value = vec![0.0; w * (ny + 1)];
    for k in 0..breaks.len() {
        let i = first(breaks.x[k], &x);
        let j = first(breaks.y[k], &y);
        if i <= nx && j <= ny {
            value[j * w + i] += breaks.area[k];
        }
    }
    // 2D prefix sum, then / A_t
    for j in 0..=ny {
        for i in 0..=nx {
            let mut v = value[j * w + i];
            if i > 0 {
                v += value[j * w + i - 1];
            }
            if j > 0 {
                v += value[(j - 1) * w + i];
            }
            if i > 0 && j > 0 {
                v -= value[(j - 1) * w + i - 1];
            }
            value[j * w + i] = v;
        }
    }
    let at = reference.total_area;
    value.iter_mut().for_each(|v| *v /= at);
    // eq 14: finite-difference gradients
    let d1 = |f: &dyn Fn(usize) -> f64, i: usize, n: usize, h: f64| -> f64 {
        if n == 0 {
            0.0
        } else if i == 0 {
            (f(1) - f(0)) / h
        } else if i == n {
            (f(n) - f(n - 1)) / h
        } else {
            (f(i + 1) - f(i - 1)) / (2.0 * h)
        }
    };
    let (hx, hy) = (lx / nx as f64, ly / ny as f64);
    let mut grad_x = vec![0.0; value.len()];
    let mut grad_y = vec![0.0; value.len()];
    for j in 0..=ny {
        for i in 0..=nx {
            grad_x[j * w + i] = d1(&|ii| value[j * w + ii], i, nx, hx);
            grad_y[j * w + i] = d1(&|jj| value[jj * w + i], j, ny, hy);
        }
    }
    Ok(FractureField {
        nx,
        ny,
        x,
        y,
        value,
        grad_x,
        grad_y,
        reference: *reference,
    })
}

/// Literal fracture gradient DD and direction nDD (eqs 15–16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FractureGradient {
    /// DD_x = Σ a_c (Ly − y_c) / (V Lx A_t) (1/m²).
    pub dd_x: f64,
    /// DD_y = Σ a_c (Lx − x_c) / (V Ly A_t) (1/m²).
    pub dd_y: f64,
    /// nDD = normalise(V Lx DD_x, V Ly DD_y); `None` when both are zero.
    pub ndd: Option<[f64; 2]>,
}

/// Closed forms of eqs 15–16 (docs/method.md, section 5). These measure where the
/// cracks are, not how they run; see [`crack_orientation`] for that.
pub fn fracture_gradient(breaks: &Breaks, reference: &Reference) -> Result<FractureGradient> {
    validate(breaks, reference)?;
    let (lx, ly, at) = (reference.width, reference.height, reference.total_area);
    let v = reference.volume();
    let (mut sx, mut sy) = (0.0, 0.0);
    for k in 0..breaks.len() {
        sx += breaks.area[k] * (ly - breaks.y[k]);
        sy += breaks.area[k] * (lx - breaks.x[k]);
    }
    let dd_x = sx / (v * lx * at);
    let dd_y = sy / (v * ly * at);
    // nDD_i ∝ V L_i DD_i = Σ a_c (L_j − x_j,c) / A_t
    let (ux, uy) = (sx / at, sy / at);
    let norm = ux.hypot(uy);
    let ndd = (norm > 0.0 && norm.is_finite()).then(|| [ux / norm, uy / norm]);
    Ok(FractureGradient { dd_x, dd_y, ndd })
}

/// Crack orientation from the area-weighted covariance of broken contact
/// points (docs/method.md decision).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrackOrientation {
    /// Angle of the major eigenvector from +x, counter-clockwise, in [0°, 180°).
    pub angle_deg: f64,
    /// (λ1 − λ2)/(λ1 + λ2) ∈ [0, 1]: 0 isotropic, 1 a straight line.
    pub anisotropy: f64,
    /// Major and minor eigenvalue λ1 ≥ λ2 (m²).
    pub eigenvalues: [f64; 2],
    /// Area-weighted centroid (m).
    pub centroid: [f64; 2],
}

/// C = Σ a_c (x_c − x̄)(x_c − x̄)ᵀ / Σ a_c; angle = ½ atan2(2 C_xy, C_xx − C_yy),
/// λ = tr/2 ± √(((C_xx − C_yy)/2)² + C_xy²). `None` when Σ a_c = 0 or all
/// points coincide (λ1 + λ2 = 0): no orientation is defined.
pub fn crack_orientation(breaks: &Breaks) -> Result<Option<CrackOrientation>> {
    breaks.validate()?;
    let wsum: f64 = breaks.area.iter().sum();
    if wsum <= 0.0 || breaks.is_empty() {
        return Ok(None);
    }
    let mut mx = 0.0;
    let mut my = 0.0;
    for k in 0..breaks.len() {
        mx += breaks.area[k] * breaks.x[k];
        my += breaks.area[k] * breaks.y[k];
    }
    mx /= wsum;
    my /= wsum;
    let (mut cxx, mut cyy, mut cxy) = (0.0, 0.0, 0.0);
    for k in 0..breaks.len() {
        let (dx, dy) = (breaks.x[k] - mx, breaks.y[k] - my);
        let a = breaks.area[k];
        cxx += a * dx * dx;
        cyy += a * dy * dy;
        cxy += a * dx * dy;
    }
    cxx /= wsum;
    cyy /= wsum;
    cxy /= wsum;
    let half_tr = 0.5 * (cxx + cyy);
    let r = (0.5 * (cxx - cyy)).hypot(cxy);
    let (l1, l2) = (half_tr + r, (half_tr - r).max(0.0));
    if l1 + l2 <= 0.0 {
        return Ok(None);
    }
    let mut angle = 0.5 * (2.0 * cxy).atan2(cxx - cyy).to_degrees();
    if angle < 0.0 {
        angle += 180.0;
    }
    if angle >= 180.0 {
        angle -= 180.0;
    }
    Ok(Some(CrackOrientation {
        angle_deg: angle,
        anisotropy: (l1 - l2) / (l1 + l2),
        eigenvalues: [l1, l2],
        centroid: [mx, my],
    }))
}

/// Peak of a stress–strain curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Strain at the peak of |σ|.
    pub strain: f64,
    /// σ at the peak (sign kept).
    pub stress: f64,
    /// Largest strain of the run (its end).
    pub max_strain: f64,
}

/// Checks a "post-peak at strain ε" state (the paper's P1 at 258 µε): ε must
/// lie at or after the strain of max |σ| and not beyond the run's end
/// (max strain). Returns the peak; select the bonds with
/// [`Breaks::up_to`]`(ε, peak.max_strain)`.
pub fn post_peak_state(strain: &[f64], stress: &[f64], target: f64) -> Result<Peak> {
    if strain.len() != stress.len() {
        return Err(FractureError::LengthMismatch(format!(
            "curve strain {}, stress {}",
            strain.len(),
            stress.len()
        )));
    }
    if strain.is_empty() {
        return Err(FractureError::EmptyCurve);
    }
    if strain.iter().chain(stress).any(|v| v.is_nan()) {
        return Err(FractureError::NaN("stress–strain curve"));
    }
    let max_strain = strain.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    check_state(target, max_strain)?;
    let k = (0..stress.len())
        .max_by(|&a, &b| stress[a].abs().total_cmp(&stress[b].abs()))
        .unwrap_or(0);
    let peak = Peak {
        strain: strain[k],
        stress: stress[k],
        max_strain,
    };
    if target < peak.strain {
        return Err(FractureError::BeforePeak {
            strain: target,
            peak_strain: peak.strain,
        });
    }
    Ok(peak)
}

/// Everything the `fracture_statistics` stage reports at one state; field
/// names are the summary keys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FractureStatistics {
    pub fracture_degree: f64,
    pub fracture_degree_tension: f64,
    pub fracture_degree_shear: f64,
    pub dd_x: f64,
    pub dd_y: f64,
    /// `None` without broken bonds.
    pub ndd_x: Option<f64>,
    pub ndd_y: Option<f64>,
    /// `None` when no orientation is defined (fewer than two distinct points).
    pub crack_angle_deg: Option<f64>,
    pub anisotropy: Option<f64>,
    /// Number of broken bonds in the state.
    pub broken: usize,
}

/// Eqs 12, 15–16 and the covariance orientation of one state (`breaks`
/// already filtered with [`Breaks::up_to`]).
pub fn statistics(breaks: &Breaks, reference: &Reference) -> Result<FractureStatistics> {
    let d = fracture_degree(breaks, reference)?;
    let g = fracture_gradient(breaks, reference)?;
    let o = crack_orientation(breaks)?;
    Ok(FractureStatistics {
        fracture_degree: d.total,
        fracture_degree_tension: d.tension,
        fracture_degree_shear: d.shear,
        dd_x: g.dd_x,
        dd_y: g.dd_y,
        ndd_x: g.ndd.map(|n| n[0]),
        ndd_y: g.ndd.map(|n| n[1]),
        crack_angle_deg: o.map(|o| o.angle_deg),
        anisotropy: o.map(|o| o.anisotropy),
        broken: breaks.len(),
    })
}

#[cfg(test)]
mod tests;
