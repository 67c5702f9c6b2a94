//! Brazilian (ISRM indirect tensile) test of a disc specimen
//! (docs/method.md, section 4.4).
//!
//! The disc (diameter D, section thickness t) is squeezed between two jaws:
//! the rim disks within the loading arc 2α about the top and the bottom of
//! the disc. The bottom jaw holds its disks vertically, the top jaw drives
//! its disks down at the platen velocity; x and θ stay free (frictionless
//! jaws). This is the uniaxial driver of [`super::compression`] with the
//! jaws as its platen rows, so ramp, quasi-static checks, ledger, breaks and
//! snapshots are the same. The diametral strain is the jaw displacement / D.
//!
//! Tensile strength (ISRM): σ_t = 2 P_max / (π D t), with P the jaws'
//! vertical force for the section thickness t (2 r̄ for the paper section,
//! the slab thickness for a slab). A 2D disc between glued jaws keeps
//! carrying load once it has split (a crack along the load does not cut the
//! load path; the halves stay pressed between the jaws), so the run ends at
//! the split, when a crack spans the central half of the loaded diameter
//! ([`split_band`]), or at the compression test's post-peak drop, whichever
//! comes first; P_max is the largest load up to there.
//!
//! The closed form the test is checked against is Hondros's elastic solution
//! for a uniform radial pressure on the two arcs: at the disc's centre,
//! σ_xx = (2P/πDt)·(sin 2α − α)/sin α (tension) and
//! σ_yy = −(2P/πDt)·(sin 2α + α)/sin α, P the vertical resultant; both tend
//! to Hertz's point-load values 2P/πDt and −6P/πDt as α → 0.

use super::compression::{CompressionParams, CompressionResult, CrackBand, RunProgress};
use super::restart::{run_from, Checkpoint, Start};
use super::{DemError, LoadDirection};
use crate::model::Specimen;
use std::f64::consts::PI;

/// Default loading arc 2α (degrees): ISRM's curved jaws touch the disc
/// over about 10–15° at failure.
pub const DEFAULT_LOADING_ARC_DEG: f64 = 15.0;

/// The Brazilian test's parameters: the uniaxial driver's (its direction and
/// notch are ignored: the jaws compress, a disc has no notch) and the jaws'
/// loading arc.
#[derive(Debug, Clone, PartialEq)]
pub struct BrazilianParams {
    pub test: CompressionParams,
    /// The loading arc 2α (degrees, in (0, 90]).
    pub loading_arc_deg: f64,
}

/// The disks each jaw holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Jaws {
    pub top: Vec<bool>,
    pub bottom: Vec<bool>,
}

/// The jaws of a disc specimen (centre (D/2, D/2), D = `spec.width`): the
/// rim disks (|x − c| + r ≥ D/2 − 2r: the outer layer) whose centre lies
/// within α = arc/2 of the vertical through the centre, above (top) or
/// below (bottom).
pub fn jaws(spec: &Specimen, loading_arc_deg: f64) -> Result<Jaws, DemError> {
    let a = loading_arc_deg;
    if !(a > 0.0 && a <= 90.0) {
        return Err(DemError::InvalidParameter {
            name: "loading_arc",
            value: a,
            reason: "must lie in (0, 90] degrees",
        });
    }
    let half = 0.5 * a.to_radians();
    let (radius, c) = (0.5 * spec.width, [0.5 * spec.width, 0.5 * spec.height]);
    let mut jaws = Jaws {
        top: vec![false; spec.len()],
        bottom: vec![false; spec.len()],
    };
    for k in 0..spec.len() {
        let (dx, dy) = (spec.x[k] - c[0], spec.y[k] - c[1]);
        let rho = dx.hypot(dy);
        let on_rim = rho + spec.r[k] >= radius - 2.0 * spec.r[k];
        // angle from the vertical: |dx| ≤ ρ sin α and the right half-plane
        let in_arc = rho > 0.0 && dx.abs() <= rho * half.sin();
        if on_rim && in_arc {
            if dy > 0.0 {
                jaws.top[k] = true;
            } else {
                jaws.bottom[k] = true;
            }
        }
    }
    for (set, name) in [(&jaws.top, "top"), (&jaws.bottom, "bottom")] {
        if !set.iter().any(|&b| b) {
            return Err(DemError::InvalidSpecimen(format!(
                "no rim disk within the {a}° loading arc at the {name} of the disc: widen loading_arc or use smaller disks"
            )));
        }
    }
    Ok(jaws)
}

/// Hondros's factors at the disc's centre for a loading arc 2α (radians
/// α): (σ_xx, σ_yy) / (2P/πDt) = ((sin 2α − α)/sin α, −(sin 2α + α)/sin α).
pub fn centre_stress_factors(alpha: f64) -> (f64, f64) {
    if alpha <= 0.0 {
        return (1.0, -3.0);
    }
    let s = alpha.sin();
    (
        ((2.0 * alpha).sin() - alpha) / s,
        -((2.0 * alpha).sin() + alpha) / s,
    )
}

/// ISRM tensile strength 2P/(π D t) of a load P (N) on a disc of diameter
/// D and thickness t (m).
pub fn isrm_tensile_stress(load: f64, diameter: f64, thickness: f64) -> f64 {
    2.0 * load / (PI * diameter * thickness)
}

/// The first break, as the test's closed form reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstBreak {
    /// Index into the result's breaks.
    pub index: usize,
    /// Jaw load when it broke (N, interpolated on the series in strain).
    pub load: f64,
    /// Distance of its contact point from the disc's centre / (D/2).
    pub radius_ratio: f64,
    /// Hondros's σ_xx at the centre under that load (Pa).
    pub centre_stress: f64,
}

/// What the Brazilian test adds to the uniaxial driver's summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrazilianSummary {
    /// σ_t = 2 P_max / (π D t) (Pa).
    pub tensile_strength: f64,
    /// P_max (N, for the section thickness t).
    pub peak_load: f64,
    pub diameter: f64,
    pub thickness: f64,
    pub loading_arc_deg: f64,
    /// Disks of the top and the bottom jaw.
    pub jaw_disks: [usize; 2],
    /// Hondros's σ_xx(centre) / (2P/πDt) for the loading arc.
    pub centre_factor: f64,
    /// The first break anywhere, and the first within D/4 of the centre.
    pub first_break: Option<FirstBreak>,
    pub first_central_break: Option<FirstBreak>,
}

/// Everything the Brazilian test produces.
#[derive(Debug, Clone, PartialEq)]
pub struct BrazilianResult {
    pub test: CompressionResult,
    pub brazilian: BrazilianSummary,
}

/// Run the Brazilian test on a disc specimen (see the module doc).
pub fn run_brazilian(
    spec: &Specimen,
    params: &BrazilianParams,
    progress: &mut dyn FnMut(&RunProgress),
) -> Result<BrazilianResult, DemError> {
    Ok(run_brazilian_from(spec, params, Start::Zero, progress)?.0)
}

/// The Brazilian test from `start` (a restart, [`super::restart`]), and the
/// checkpoint of a checkpoint run.
pub fn run_brazilian_from(
    spec: &Specimen,
    params: &BrazilianParams,
    start: Start,
    progress: &mut dyn FnMut(&RunProgress),
) -> Result<(BrazilianResult, Option<Checkpoint>), DemError> {
    let j = jaws(spec, params.loading_arc_deg)?;
    let mut loaded = spec.clone();
    loaded.top.clone_from(&j.top);
    loaded.bottom.clone_from(&j.bottom);
    let d = spec.width;
    let test = CompressionParams {
        direction: LoadDirection::Compression,
        notch_depth: 0.0,
        crack_band: Some(split_band(spec)),
        ..params.test.clone()
    };
    let (r, checkpoint) = run_from(&loaded, &test, start, progress)?;
    let t = test.engine.material.section.thickness(spec.mean_radius());
    // The driver's stress is F / (D t).
    let load_at = |strain: f64| interpolate_load(&r, strain) * d * t;
    let alpha = 0.5 * params.loading_arc_deg.to_radians();
    let (fx, _) = centre_stress_factors(alpha);
    let centre = [0.5 * d, 0.5 * spec.height];
    let first = |within: f64| {
        r.breaks.iter().enumerate().find_map(|(k, e)| {
            let rho = (e.point[0] - centre[0]).hypot(e.point[1] - centre[1]) / (0.5 * d);
            (rho <= within).then(|| {
                let load = load_at(e.axial_strain);
                FirstBreak {
                    index: k,
                    load,
                    radius_ratio: rho,
                    centre_stress: fx * isrm_tensile_stress(load, d, t),
                }
            })
        })
    };
    let peak_load = r.summary.peak_stress * d * t;
    let brazilian = BrazilianSummary {
        tensile_strength: isrm_tensile_stress(peak_load, d, t),
        peak_load,
        diameter: d,
        thickness: t,
        loading_arc_deg: params.loading_arc_deg,
        jaw_disks: [
            j.top.iter().filter(|&&b| b).count(),
            j.bottom.iter().filter(|&&b| b).count(),
        ],
        centre_factor: fx,
        first_break: first(f64::INFINITY),
        first_central_break: first(0.5),
    };
    Ok((BrazilianResult { test: r, brazilian }, checkpoint))
}

/// The band whose spanning crack is the disc's split: within D/8 of the
/// loaded diameter, over its central half (|y − D/2| ≤ D/4), in bins of
/// 4 r̄ (two grains).
pub fn split_band(spec: &Specimen) -> CrackBand {
    let d = spec.width;
    CrackBand {
        x_centre: 0.5 * d,
        half_width: 0.125 * d,
        y_from: 0.25 * d,
        y_to: 0.75 * d,
        bin_height: 4.0 * spec.mean_radius(),
    }
}

/// The driver's stress (F / (D t)) at `strain`, linear between the series
/// rows (the platen moves monotonically, so strain orders the rows).
fn interpolate_load(r: &CompressionResult, strain: f64) -> f64 {
    let s = &r.series;
    let k = s.partition_point(|row| row.axial_strain < strain);
    match (k.checked_sub(1).map(|k| &s[k]), s.get(k)) {
        (Some(a), Some(b)) if b.axial_strain > a.axial_strain => {
            let w = (strain - a.axial_strain) / (b.axial_strain - a.axial_strain);
            a.axial_stress + w * (b.axial_stress - a.axial_stress)
        }
        (_, Some(b)) => b.axial_stress,
        (Some(a), None) => a.axial_stress,
        (None, None) => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hondros_centre_factors_tend_to_hertz_and_match_the_series() {
        let (x, y) = centre_stress_factors(1e-6);
        assert!((x - 1.0).abs() < 1e-9 && (y + 3.0).abs() < 1e-9);
        // α = 7.5°: sin 15° = 0.258819, sin 7.5° = 0.130526, α = 0.130900
        let (x, y) = centre_stress_factors(7.5f64.to_radians());
        assert!((x - (0.258819 - 0.130900) / 0.130526).abs() < 1e-5, "{x}");
        assert!((y + (0.258819 + 0.130900) / 0.130526).abs() < 1e-5, "{y}");
    }

    #[test]
    fn jaws_take_the_rim_disks_of_the_arc_and_refuse_an_empty_arc() {
        let src = crate::packing::hexagonal(44, 50, 1e-3, 0.0).unwrap();
        let c = crate::packing::disc::nearest_particle(&src, [0.5 * src.width, 0.5 * src.height])
            .unwrap();
        let disc = crate::packing::disc::carve_disc(&src, [src.x[c], src.y[c]], 0.08).unwrap();
        let j = jaws(&disc, 15.0).unwrap();
        for k in 0..disc.len() {
            if j.top[k] || j.bottom[k] {
                let (dx, dy) = (disc.x[k] - 0.04, disc.y[k] - 0.04);
                assert!(dx.abs() <= dx.hypot(dy) * 7.5f64.to_radians().sin() + 1e-15);
                assert!(dx.hypot(dy) >= 0.04 - 3e-3 - 1e-12);
                assert_eq!(j.top[k], dy > 0.0);
            }
        }
        let (nt, nb) = (
            j.top.iter().filter(|&&b| b).count(),
            j.bottom.iter().filter(|&&b| b).count(),
        );
        // a 15° arc of a 40-radius rim holds ~5 disks per layer
        assert!(
            (3..=12).contains(&nt) && (3..=12).contains(&nb),
            "{nt} {nb}"
        );
        assert!(jaws(&disc, 0.0).is_err());
        assert!(jaws(&disc, 120.0).is_err());
    }
}
