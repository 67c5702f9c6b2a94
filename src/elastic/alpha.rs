//! The α power law (paper eq 8) and the leave-one-out comparison of laws.
//!
//! Particle strain energy against mean neighbour number, L_p = a N_c^(−b):
//! - [`fit_log`]: ordinary least squares of ln L_p = ln a − b ln N_c; the
//!   standard errors come from the residual variance s² = SSR/(n − 2)
//!   (se(a) = a·se(ln a), delta method); R = |Pearson r| of (ln N_c, ln L_p);
//! - [`fit_nonlinear`]: Levenberg–Marquardt on Σ (L_p − a N_c^(−b))², started
//!   from the log fit; standard errors from s² (JᵀJ)⁻¹; R = √(1 − SSR/SST).
//!
//! With L_e the continuum energy, α(N_c) = (a / L_e) N_c^(−b) ([`AlphaLaw`])
//! and α = 1 at N_c = (a / L_e)^(1/b).
//!
//! Leave-one-out: every candidate law is linear in ln α,
//! ln α = c · φ(descriptors); each packing in turn is left out of the fit and
//! predicted, the deviation being α̂_i / α_i − 1 (the calibrated
//! L_p / L_e − 1 of that packing, since L_p ∝ 1/α under load control).

use nalgebra::{DMatrix, DVector};

/// Errors of the fits.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("need at least {need} points, got {got}")]
    TooFewPoints { need: usize, got: usize },
    #[error("point {index}: values must be finite and > 0")]
    NonPositive { index: usize },
    #[error("input arrays differ in length")]
    Length,
    #[error("degenerate fit (all abscissae equal or singular design)")]
    Degenerate,
}

/// A fitted power law y = a x^(−b).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerLawFit {
    pub a: f64,
    pub b: f64,
    /// Standard errors of a and b.
    pub se_a: f64,
    pub se_b: f64,
    /// Correlation R (see module docs; 1 for exact data).
    pub r: f64,
    /// Number of points.
    pub n: usize,
    /// `log` or `nonlinear`.
    pub method: &'static str,
}

impl PowerLawFit {
    /// a x^(−b).
    pub fn predict(&self, x: f64) -> f64 {
        self.a * x.powf(-self.b)
    }
}

fn check(x: &[f64], y: &[f64]) -> Result<(), FitError> {
    if x.len() != y.len() {
        return Err(FitError::Length);
    }
    if x.len() < 3 {
        return Err(FitError::TooFewPoints {
            need: 3,
            got: x.len(),
        });
    }
    for i in 0..x.len() {
        if !(x[i].is_finite() && x[i] > 0.0 && y[i].is_finite() && y[i] > 0.0) {
            return Err(FitError::NonPositive { index: i });
        }
    }
    Ok(())
}

/// Least squares of ln y = ln a − b ln x.
pub fn fit_log(x: &[f64], y: &[f64]) -> Result<PowerLawFit, FitError> {
    check(x, y)?;
    let n = x.len();
    let lx: Vec<f64> = x.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    let mx = lx.iter().sum::<f64>() / n as f64;
    let my = ly.iter().sum::<f64>() / n as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (dx, dy) = (lx[i] - mx, ly[i] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    if sxx.is_nan() || sxx <= 0.0 {
        return Err(FitError::Degenerate);
    }
    let slope = sxy / sxx;
    let icpt = my - slope * mx;
    let ssr: f64 = (0..n).map(|i| (ly[i] - icpt - slope * lx[i]).powi(2)).sum();
    let s2 = ssr / (n - 2) as f64;
    let se_slope = (s2 / sxx).sqrt();
    let se_icpt = (s2 * (1.0 / n as f64 + mx * mx / sxx)).sqrt();
    let a = icpt.exp();
    let r = if syy > 0.0 {
        (sxy / (sxx * syy).sqrt()).abs()
    } else {
        1.0
    };
    Ok(PowerLawFit {
        a,
        b: -slope,
        se_a: a * se_icpt,
        se_b: se_slope,
        r: r.min(1.0),
        n,
        method: "log",
    })
}

/// Levenberg–Marquardt fit of y = a x^(−b) in linear space.
pub fn fit_nonlinear(x: &[f64], y: &[f64]) -> Result<PowerLawFit, FitError> {
    let start = fit_log(x, y)?;
    let n = x.len();
    let ssr_of =
        |a: f64, b: f64| -> f64 { (0..n).map(|i| (y[i] - a * x[i].powf(-b)).powi(2)).sum() };
    let (mut a, mut b) = (start.a, start.b);
    let mut ssr = ssr_of(a, b);
    let mut lambda = 1e-3;
    for _ in 0..200 {
        // normal equations JᵀJ δ = Jᵀ r, J = ∂model/∂(a, b)
        let (mut jaa, mut jab, mut jbb, mut ga, mut gb) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let p = x[i].powf(-b);
            let da = p;
            let db = -a * p * x[i].ln();
            let r = y[i] - a * p;
            jaa += da * da;
            jab += da * db;
            jbb += db * db;
            ga += da * r;
            gb += db * r;
        }
        let mut improved = false;
        for _ in 0..30 {
            let (maa, mbb) = (jaa * (1.0 + lambda), jbb * (1.0 + lambda));
            let det = maa * mbb - jab * jab;
            if det.is_nan() || det == 0.0 {
                break;
            }
            let sa = (mbb * ga - jab * gb) / det;
            let sb = (maa * gb - jab * ga) / det;
            let (na, nb) = (a + sa, b + sb);
            let nssr = ssr_of(na, nb);
            if nssr.is_finite() && nssr <= ssr {
                let small = sa.abs() <= 1e-15 * a.abs() && sb.abs() <= 1e-15 * b.abs().max(1.0);
                a = na;
                b = nb;
                ssr = nssr;
                lambda = (lambda * 0.3).max(1e-15);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    // standard errors: s² (JᵀJ)⁻¹ at the optimum
    let (mut jaa, mut jab, mut jbb) = (0.0, 0.0, 0.0);
    for &xi in x {
        let p = xi.powf(-b);
        let db = -a * p * xi.ln();
        jaa += p * p;
        jab += p * db;
        jbb += db * db;
    }
    let det = jaa * jbb - jab * jab;
    let s2 = ssr / (n - 2) as f64;
    let (se_a, se_b) = if det > 0.0 {
        ((s2 * jbb / det).sqrt(), (s2 * jaa / det).sqrt())
    } else {
        (f64::NAN, f64::NAN)
    };
    let my = y.iter().sum::<f64>() / n as f64;
    let sst: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    let r = if sst > 0.0 {
        (1.0 - ssr / sst).max(0.0).sqrt()
    } else {
        1.0
    };
    Ok(PowerLawFit {
        a,
        b,
        se_a,
        se_b,
        r,
        n,
        method: "nonlinear",
    })
}

/// α(N_c) = c N_c^(−b) with c = a / L_e (eq 8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaLaw {
    pub c: f64,
    pub b: f64,
}

impl AlphaLaw {
    /// From a fit of L_p and the continuum energy L_e (J/m).
    pub fn from_fit(fit: &PowerLawFit, le: f64) -> Self {
        Self {
            c: fit.a / le,
            b: fit.b,
        }
    }
    /// α at mean neighbour number `nc`.
    pub fn alpha(&self, nc: f64) -> f64 {
        self.c * nc.powf(-self.b)
    }
    /// N_c where α = 1: c^(1/b); `None` if b = 0 or c ≤ 0.
    pub fn nc_at_alpha_1(&self) -> Option<f64> {
        if self.b == 0.0 || self.c.is_nan() || self.c <= 0.0 {
            None
        } else {
            Some(self.c.powf(1.0 / self.b))
        }
    }
}

/// Per-packing descriptors a law may use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Descriptors {
    /// Mean neighbour number N_c (whole specimen).
    pub nc: f64,
    /// N_c counted away from the walls.
    pub bulk_nc: f64,
    /// Radius standard deviation / mean radius.
    pub polydispersity: f64,
    /// Fraction of particles near the walls.
    pub boundary_fraction: f64,
}

/// Second descriptor of the log-linear law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Second {
    Polydispersity,
    BoundaryFraction,
}

/// Candidate laws, all linear in ln α.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Candidate {
    /// The paper's law: ln α = c0 + c1 ln N_c.
    PaperNc,
    /// ln α = c0 + c1 ln N_c,bulk.
    BulkNc,
    /// ln α = c0 + c1 ln N_c + c2 · second.
    LogLinear(Second),
    /// ln α = c0 + c1 ln N_c,bulk + c2 · second.
    BulkLogLinear(Second),
    /// ln α = c0 + c1 ln N_c,bulk + c2 p + c3 p², p = polydispersity: α of
    /// the paper's case 5 is not monotone in p (it peaks near p = 0.3).
    BulkPolydispersityQuadratic,
}

/// Every candidate, in table order.
pub const CANDIDATES: [Candidate; 7] = [
    Candidate::PaperNc,
    Candidate::BulkNc,
    Candidate::LogLinear(Second::Polydispersity),
    Candidate::LogLinear(Second::BoundaryFraction),
    Candidate::BulkLogLinear(Second::Polydispersity),
    Candidate::BulkLogLinear(Second::BoundaryFraction),
    Candidate::BulkPolydispersityQuadratic,
];

impl Candidate {
    /// Stable name used in summaries.
    pub fn name(&self) -> &'static str {
        match self {
            Candidate::PaperNc => "paper_nc",
            Candidate::BulkNc => "bulk_nc",
            Candidate::LogLinear(Second::Polydispersity) => "nc_polydispersity",
            Candidate::LogLinear(Second::BoundaryFraction) => "nc_boundary_fraction",
            Candidate::BulkLogLinear(Second::Polydispersity) => "bulk_nc_polydispersity",
            Candidate::BulkLogLinear(Second::BoundaryFraction) => "bulk_nc_boundary_fraction",
            Candidate::BulkPolydispersityQuadratic => "bulk_nc_polydispersity_quadratic",
        }
    }
    /// Feature vector φ(d) (first entry 1).
    pub fn features(&self, d: &Descriptors) -> Vec<f64> {
        let second = |s: &Second| match s {
            Second::Polydispersity => d.polydispersity,
            Second::BoundaryFraction => d.boundary_fraction,
        };
        match self {
            Candidate::PaperNc => vec![1.0, d.nc.ln()],
            Candidate::BulkNc => vec![1.0, d.bulk_nc.ln()],
            Candidate::LogLinear(s) => vec![1.0, d.nc.ln(), second(s)],
            Candidate::BulkLogLinear(s) => vec![1.0, d.bulk_nc.ln(), second(s)],
            Candidate::BulkPolydispersityQuadratic => {
                vec![
                    1.0,
                    d.bulk_nc.ln(),
                    d.polydispersity,
                    d.polydispersity * d.polydispersity,
                ]
            }
        }
    }
}

/// A fitted law ln α = coef · φ.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedLaw {
    pub candidate: Candidate,
    pub coef: Vec<f64>,
}

impl FittedLaw {
    /// Predicted α.
    pub fn alpha(&self, d: &Descriptors) -> f64 {
        let phi = self.candidate.features(d);
        phi.iter()
            .zip(&self.coef)
            .map(|(p, c)| p * c)
            .sum::<f64>()
            .exp()
    }
}

/// Least-squares fit of `candidate` to exact α values (SVD, rank-checked).
pub fn fit_law(
    candidate: Candidate,
    rows: &[Descriptors],
    alpha: &[f64],
) -> Result<FittedLaw, FitError> {
    if rows.len() != alpha.len() {
        return Err(FitError::Length);
    }
    let Some(first) = rows.first() else {
        return Err(FitError::TooFewPoints { need: 1, got: 0 });
    };
    let p = candidate.features(first).len();
    if rows.len() < p + 1 {
        return Err(FitError::TooFewPoints {
            need: p + 1,
            got: rows.len(),
        });
    }
    let mut a = DMatrix::<f64>::zeros(rows.len(), p);
    let mut y = DVector::<f64>::zeros(rows.len());
    for (i, (d, &al)) in rows.iter().zip(alpha).enumerate() {
        let phi = candidate.features(d);
        if !(al.is_finite() && al > 0.0) || phi.iter().any(|v| !v.is_finite()) {
            return Err(FitError::NonPositive { index: i });
        }
        for (k, v) in phi.iter().enumerate() {
            a[(i, k)] = *v;
        }
        y[i] = al.ln();
    }
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    if svd.rank(1e-10 * smax) < p {
        return Err(FitError::Degenerate);
    }
    let c = svd
        .solve(&y, 1e-12 * smax)
        .map_err(|_| FitError::Degenerate)?;
    Ok(FittedLaw {
        candidate,
        coef: c.iter().cloned().collect(),
    })
}

/// Leave-one-out result of one candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct LooReport {
    pub candidate: Candidate,
    /// α̂_i / α_i − 1 for each held-out packing.
    pub deviations: Vec<f64>,
    /// max |deviation|.
    pub worst: f64,
    /// median |deviation|.
    pub median: f64,
}

/// Fits `candidate` on all rows but i and predicts row i, for every i.
pub fn leave_one_out(
    candidate: Candidate,
    rows: &[Descriptors],
    alpha: &[f64],
) -> Result<LooReport, FitError> {
    if rows.len() != alpha.len() {
        return Err(FitError::Length);
    }
    let mut deviations = Vec::with_capacity(rows.len());
    for i in 0..rows.len() {
        let (r, a): (Vec<Descriptors>, Vec<f64>) = rows
            .iter()
            .zip(alpha)
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(_, (d, a))| (*d, *a))
            .unzip();
        let law = fit_law(candidate, &r, &a)?;
        deviations.push(law.alpha(&rows[i]) / alpha[i] - 1.0);
    }
    let mut abs: Vec<f64> = deviations.iter().map(|d| d.abs()).collect();
    abs.sort_by(|a, b| a.total_cmp(b));
    let worst = abs.last().copied().unwrap_or(0.0);
    let m = abs.len();
    let median = if m == 0 {
        0.0
    } else if m % 2 == 1 {
        abs[m / 2]
    } else {
        0.5 * (abs[m / 2 - 1] + abs[m / 2])
    };
    Ok(LooReport {
        candidate,
        deviations,
        worst,
        median,
    })
}

/// Leave-one-out table of `candidates` (those that can be fitted).
pub fn compare(candidates: &[Candidate], rows: &[Descriptors], alpha: &[f64]) -> Vec<LooReport> {
    candidates
        .iter()
        .filter_map(|&c| leave_one_out(c, rows, alpha).ok())
        .collect()
}

/// The report with the smallest worst deviation (ties: smaller median, then
/// table order).
pub fn best(reports: &[LooReport]) -> Option<&LooReport> {
    reports.iter().min_by(|a, b| {
        a.worst
            .total_cmp(&b.worst)
            .then(a.median.total_cmp(&b.median))
    })
}
