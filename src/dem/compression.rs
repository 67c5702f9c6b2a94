//! Uniaxial compression test (paper section 5, docs/method.md, section 4): bottom
//! particles held vertically (vy = 0; x and θ free), top particles driven
//! down at the platen velocity; axial strain = platen displacement / H, axial
//! stress = Σ Fy(top) / (W t). Stops after a post-peak drop or at a strain limit.

use super::engine::{BreakEvent, BreakMode, Engine, Ledger, PrefixState, FIX_Y};
use super::{check, DemError, EngineParams};
use crate::model::{trimmed_mean, Specimen};
use std::time::Instant;

/// Default platen speed (m/s). With the default ramp and local damping 0.7,
/// halving it (to 0.00125 m/s) changes the loading modulus by < 0.05 % and
/// the peak stress by 1.5 % (default pipeline's 1 916-disk specimen) and
/// 0.4 % (the paper's 13 097-disk specimen); at 0.005 m/s halving still
/// moved the peak by 3.0 % and 4.6 % (docs/method.md, section 4.2).
pub const DEFAULT_PLATEN_VELOCITY: f64 = 0.0025;

/// Default ramp length in P-wave transit times H/√(E/ρ_eff).
pub const DEFAULT_RAMP_TRANSITS: f64 = 10.0;

/// The part of the loading curve the elastic constants are measured on:
/// after the ramp plus two transit times (the start-up transient), up to
/// half the peak stress before the peak (the whole run when nothing broke).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticWindow {
    pub strain_from: f64,
    pub strain_to: f64,
    pub rows: usize,
}

/// Least-squares slope of y against x.
fn slope(p: &[(f64, f64)]) -> f64 {
    if p.len() < 2 {
        return f64::NAN;
    }
    let m = p.len() as f64;
    let (sx, sy) = p.iter().fold((0.0, 0.0), |a, q| (a.0 + q.0, a.1 + q.1));
    let (mx, my) = (sx / m, sy / m);
    let (sxy, sxx) = p.iter().fold((0.0, 0.0), |a, q| {
        (a.0 + (q.0 - mx) * (q.1 - my), a.1 + (q.0 - mx) * (q.0 - mx))
    });
    sxy / sxx
}

/// Remove the bonds of a double-edge notch of `depth` at mid-height.
fn cut_notch(spec: &Specimen, eng: &mut Engine, depth: f64) -> usize {
    if depth <= 0.0 {
        return 0;
    }
    let [xmin, xmax, ymin, ymax] = spec.disk_extent();
    let ymid = 0.5 * (ymin + ymax);
    let mut cut = 0;
    for (b, &[i, j]) in spec.bonds.iter().enumerate() {
        let (i, j) = (i as usize, j as usize);
        let crosses = (spec.y[i] - ymid) * (spec.y[j] - ymid) <= 0.0;
        // contact point on the line of centres, between the disks' surfaces
        let (dx, dy) = (spec.x[j] - spec.x[i], spec.y[j] - spec.y[i]);
        let d = (dx * dx + dy * dy).sqrt();
        let off = spec.r[i] + 0.5 * (d - spec.r[i] - spec.r[j]);
        let xc = spec.x[i] + off * dx / d;
        if crosses && (xc < xmin + depth || xc > xmax - depth) {
            eng.cut_bond(b);
            cut += 1;
        }
    }
    cut
}

/// Which way the top platen moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LoadDirection {
    /// Uniaxial compression: the platen moves down; stress and strain are
    /// compression positive.
    #[default]
    Compression,
    /// Direct tension: the end rows are glued to the platens and the top one
    /// moves up; stress and strain are tension positive.
    Tension,
}

impl LoadDirection {
    /// +1 for compression, −1 for tension: the sign that makes the reported
    /// stress and strain positive in the loading direction.
    fn sign(self) -> f64 {
        match self {
            LoadDirection::Compression => 1.0,
            LoadDirection::Tension => -1.0,
        }
    }
}

/// Compression- (or tension-) test parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct CompressionParams {
    pub engine: EngineParams,
    /// Compression (default) or direct tension.
    pub direction: LoadDirection,
    /// Depth (m) of a double-edge notch at mid-height: bonds crossing the
    /// mid-height line whose contact point lies within this distance of the
    /// left or right edge are removed before the run (0 = none).
    pub notch_depth: f64,
    /// Platen speed v (m/s, > 0, downward).
    pub platen_velocity: f64,
    /// Linear velocity ramp from 0 to v over this time (s); 0 = sudden
    /// start; `None` = [`DEFAULT_RAMP_TRANSITS`] P-wave transit times.
    pub ramp_time: Option<f64>,
    /// Stop when, after a break has occurred, the stress falls below
    /// `stop_drop × peak` past the peak (in (0, 1)).
    pub stop_drop: f64,
    /// Stop at this axial strain (> 0).
    pub max_strain: f64,
    /// Hard step limit.
    pub max_steps: u64,
    /// Steps between series rows (≥ 1).
    pub output_interval: u64,
    /// Axial strains at which snapshots are taken (ascending).
    pub snapshot_strains: Vec<f64>,
    /// Stop when a crack spans this band (the Brazilian disc's split);
    /// `None`: no such stop.
    pub crack_band: Option<CrackBand>,
}

/// A vertical band a crack must span to end the run: the band
/// |x − x_c| ≤ `half_width`, y ∈ [`y_from`, `y_to`] (m, where the broken
/// bonds' contact points were when they broke) is cut into bins of height
/// `bin_height`; the crack spans it when every bin holds a broken bond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrackBand {
    pub x_centre: f64,
    pub half_width: f64,
    pub y_from: f64,
    pub y_to: f64,
    pub bin_height: f64,
}

impl CrackBand {
    fn bins(&self) -> usize {
        // A whole number of bins up to round-off is that number, not one
        // more bin that only the band's edge can fall in.
        let n = (self.y_to - self.y_from) / self.bin_height;
        ((n * (1.0 - 1e-9)).ceil() as usize).max(1)
    }

    /// The bin a break at `point` falls in, if it is in the band.
    fn bin(&self, point: [f64; 2]) -> Option<usize> {
        let inside = (point[0] - self.x_centre).abs() <= self.half_width
            && (self.y_from..=self.y_to).contains(&point[1]);
        inside.then(|| (((point[1] - self.y_from) / self.bin_height) as usize).min(self.bins() - 1))
    }
}

impl Default for CompressionParams {
    fn default() -> Self {
        CompressionParams {
            engine: EngineParams::default(),
            direction: LoadDirection::Compression,
            notch_depth: 0.0,
            platen_velocity: DEFAULT_PLATEN_VELOCITY,
            ramp_time: None,
            stop_drop: 0.7,
            max_strain: 0.01,
            max_steps: 10_000_000,
            output_interval: 100,
            snapshot_strains: Vec::new(),
            crack_band: None,
        }
    }
}

/// One time-series row (energies J/m, forces N/m = per metre of thickness).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesRow {
    pub step: u64,
    pub time: f64,
    pub axial_strain: f64,
    /// Positive in the loading direction (Pa): compressive in compression,
    /// tensile in tension.
    pub axial_stress: f64,
    pub d_total: f64,
    pub d_tension: f64,
    pub d_shear: f64,
    /// Lateral strain (expansion positive): the change of the mean distance
    /// between the left and right side particles over its initial value.
    pub lateral_strain: f64,
    /// Platen displacement (m, downward positive).
    pub platen_displacement: f64,
    /// Σ Fy on the top particles per metre of thickness (N/m).
    pub boundary_force: f64,
    pub ledger: Ledger,
}

/// Particle state at a requested strain.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub requested_strain: f64,
    pub axial_strain: f64,
    pub step: u64,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub ux: Vec<f64>,
    pub uy: Vec<f64>,
    /// Half-step velocities (m/s, rad/s).
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub theta: Vec<f64>,
    pub bond_broken: Vec<bool>,
}

/// Why the run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    PostPeakDrop,
    /// A crack spans the [`CrackBand`].
    CrackSpan,
    StrainLimit,
    StepLimit,
    /// Stopped where the first bond reached its strength envelope (a
    /// checkpoint run, [`super::restart::run_to_divergence`]).
    FirstOnset,
}

/// Summary numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompressionSummary {
    /// Loading modulus (Pa): least-squares slope of axial stress against
    /// axial strain over the elastic window (see [`ElasticWindow`]).
    pub youngs_modulus: f64,
    /// Least-squares slope of lateral against axial strain over the same
    /// window (the model's in-plane Poisson's ratio).
    pub poisson_ratio: f64,
    /// The elastic window the two were measured over.
    pub elastic_window: ElasticWindow,
    /// Secant modulus at 50 % of peak stress (Pa).
    pub secant_modulus: f64,
    /// Least-squares slope of stress vs strain over 20–60 % of peak, pre-peak (Pa).
    pub tangent_modulus: f64,
    pub peak_stress: f64,
    pub peak_strain: f64,
    pub fracture_degree: f64,
    pub fracture_degree_tension: f64,
    pub fracture_degree_shear: f64,
    /// Relative ledger closure at the last row.
    pub ledger_closure: f64,
    /// Largest |closure| over all rows.
    pub ledger_closure_max: f64,
    pub unpaid_debt: f64,
    pub steps: u64,
    pub dt_critical: f64,
    pub dt: f64,
    pub mass_scaling: f64,
    /// The ramp time used (s).
    pub ramp_time: f64,
    /// Inertial overstress estimate relative to the peak stress:
    /// ρ_eff c v · min(1, T/t_ramp) / σ_peak, with c = √(E/ρ_eff) and T the
    /// transit time (the stress needed to accelerate the specimen to the
    /// platen speed over the ramp; ρ c v for a sudden start).
    pub dynamic_overstress: f64,
    /// Largest kinetic over external energy in the elastic window.
    pub kinetic_energy_ratio: f64,
    /// Time to the peak (s) and its ratio to the P-wave transit time H/√(E/ρ_eff).
    pub loading_time: f64,
    pub wave_transit_time: f64,
    pub loading_over_transit: f64,
    /// Intact bonds × steps per second of the time-stepping loop.
    pub bond_steps_per_s: f64,
    pub wall_time_s: f64,
    /// Seconds in the bond pass (old contacts alongside), breaks + new contacts,
    /// particle pass, corrections + ledger.
    pub pass_time: [f64; 4],
    pub contact_search_ran: bool,
    /// Bonds removed by the notch.
    pub notched_bonds: usize,
    /// Bonds that entered softening, and bonds whose G_f was below their
    /// elastic energy at the envelope (broken brittle instead).
    pub softening_bonds: usize,
    pub snap_back_bonds: usize,
    pub contact_rebuilds: usize,
    pub breaks: usize,
    pub threads: usize,
    pub stop_reason: StopReason,
}

/// Everything the compression test produces.
#[derive(Debug, Clone, PartialEq)]
pub struct CompressionResult {
    pub series: Vec<SeriesRow>,
    pub breaks: Vec<BreakEvent>,
    pub snapshots: Vec<Snapshot>,
    pub summary: CompressionSummary,
}

/// Where a running test stands, in the quantities that decide when it ends:
/// the strain limit, and after the peak the stress drop to `stop_drop`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunProgress {
    /// Axial strain now and the strain limit (dimensionless).
    pub strain: f64,
    pub max_strain: f64,
    /// Stress now and the peak so far (Pa).
    pub stress: f64,
    pub peak: f64,
    /// Whether the stress has fallen below the peak after bonds broke.
    pub past_peak: bool,
    /// The stop criterion: stress below `stop_drop × peak` past the peak.
    pub stop_drop: f64,
    /// Run finished.
    pub done: bool,
}

impl RunProgress {
    /// The fraction done by the criterion that will end the run first: the
    /// strain towards its limit, and past the peak the larger of that and
    /// the stress drop towards `stop_drop × peak`.
    pub fn fraction(&self) -> f64 {
        if self.done {
            return 1.0;
        }
        let by_strain = (self.strain / self.max_strain).clamp(0.0, 1.0);
        if !self.past_peak || self.peak <= 0.0 {
            return by_strain;
        }
        let drop =
            ((self.peak - self.stress) / ((1.0 - self.stop_drop) * self.peak)).clamp(0.0, 1.0);
        by_strain.max(drop)
    }
}

/// The driver's own parameter checks (the engine checks its own).
fn check_params(spec: &Specimen, params: &CompressionParams) -> Result<(), DemError> {
    let v = params.platen_velocity;
    check(
        "platen_velocity",
        v,
        v > 0.0 && v.is_finite(),
        "must be positive (downward) and finite",
    )?;
    if let Some(rt) = params.ramp_time {
        check(
            "ramp_time",
            rt,
            rt >= 0.0 && rt.is_finite(),
            "must be >= 0 and finite",
        )?;
    }
    let sd = params.stop_drop;
    check("stop_drop", sd, sd > 0.0 && sd < 1.0, "must lie in (0, 1)")?;
    let ms = params.max_strain;
    check(
        "max_strain",
        ms,
        ms > 0.0 && ms.is_finite(),
        "must be positive and finite",
    )?;
    let oi = params.output_interval as f64;
    check(
        "output_interval",
        oi,
        params.output_interval >= 1,
        "must be >= 1",
    )?;
    let (w, h) = (spec.width, spec.height);
    check("width", w, w > 0.0 && w.is_finite(), "must be positive")?;
    check("height", h, h > 0.0 && h.is_finite(), "must be positive")?;
    Ok(())
}

/// Prescribe the platen rows (bottom: group 1, top: group 2, both held
/// vertically) and check the notch fits.
fn hold_platens(
    spec: &Specimen,
    params: &CompressionParams,
    eng: &mut Engine,
) -> Result<(), DemError> {
    let n = eng.n;
    let (mut nb, mut nt) = (0, 0);
    for p in 0..n {
        if spec.bottom[p] && spec.top[p] {
            return Err(DemError::InvalidSpecimen(format!(
                "particle {p} touches both platens"
            )));
        }
        if spec.bottom[p] {
            eng.prescribe(p, FIX_Y, [0.0; 3]);
            eng.group[p] = 1;
            nb += 1;
        }
        if spec.top[p] {
            eng.prescribe(p, FIX_Y, [0.0; 3]);
            eng.group[p] = 2;
            nt += 1;
        }
    }
    if nb == 0 || nt == 0 {
        return Err(DemError::InvalidSpecimen(
            "no bottom or no top particles".into(),
        ));
    }
    if params.notch_depth > 0.0 {
        let [xmin, xmax, _, _] = spec.disk_extent();
        if 2.0 * params.notch_depth >= xmax - xmin {
            return Err(DemError::InvalidParameter {
                name: "notch_depth",
                value: params.notch_depth,
                reason: "must be less than half the specimen's width (the two notches would cut it in two)",
            });
        }
    }
    Ok(())
}

/// The elastic constants and how they were measured.
struct ElasticConstants {
    youngs: f64,
    poisson: f64,
    window: ElasticWindow,
    kinetic_ratio: f64,
}

/// E and ν over the elastic window: rows from `after_transient` (the ramp
/// plus two transit times; `after_ramp` when that leaves fewer than three
/// rows) up to the peak, below half the peak stress once a bond broke.
fn elastic_constants(
    series: &[SeriesRow],
    broke: bool,
    peak: f64,
    peak_strain: f64,
    after_transient: f64,
    after_ramp: f64,
    sign: f64,
) -> ElasticConstants {
    let window = |t0: f64| -> Vec<&SeriesRow> {
        series
            .iter()
            .filter(|r| {
                r.time >= t0
                    && r.axial_strain <= peak_strain
                    && (!broke || r.axial_stress <= 0.5 * peak)
            })
            .collect()
    };
    let mut win = window(after_transient);
    if win.len() < 3 {
        win = window(after_ramp);
    }
    let youngs = slope(
        &win.iter()
            .map(|r| (r.axial_strain, r.axial_stress))
            .collect::<Vec<_>>(),
    );
    // ν = −ε_lateral/ε_axial with both signed: lateral expansion under
    // compression, contraction under tension.
    let poisson = sign
        * slope(
            &win.iter()
                .map(|r| (r.axial_strain, r.lateral_strain))
                .collect::<Vec<_>>(),
        );
    let elastic_window = ElasticWindow {
        strain_from: win.first().map_or(f64::NAN, |r| r.axial_strain),
        strain_to: win.last().map_or(f64::NAN, |r| r.axial_strain),
        rows: win.len(),
    };
    let kinetic_ratio = win
        .iter()
        .filter(|r| r.ledger.external_work > 0.0)
        .map(|r| r.ledger.kinetic / r.ledger.external_work)
        .fold(0.0f64, f64::max);
    ElasticConstants {
        youngs,
        poisson,
        window: elastic_window,
        kinetic_ratio,
    }
}

/// Secant modulus at half the peak stress and the tangent modulus over
/// 20–60 % of it, before the peak (Pa).
fn secant_tangent(series: &[SeriesRow], peak: f64, peak_strain: f64) -> (f64, f64) {
    let pre: Vec<&SeriesRow> = series
        .iter()
        .filter(|r| r.axial_strain <= peak_strain)
        .collect();
    let secant = pre
        .windows(2)
        .find(|p| p[0].axial_stress < 0.5 * peak && p[1].axial_stress >= 0.5 * peak)
        .map(|p| {
            let (a, b) = (p[0], p[1]);
            let e50 = a.axial_strain
                + (0.5 * peak - a.axial_stress) / (b.axial_stress - a.axial_stress)
                    * (b.axial_strain - a.axial_strain);
            0.5 * peak / e50
        })
        .unwrap_or(f64::NAN);
    let tangent = slope(
        &pre.iter()
            .filter(|r| r.axial_stress >= 0.2 * peak && r.axial_stress <= 0.6 * peak)
            .map(|r| (r.axial_strain, r.axial_stress))
            .collect::<Vec<_>>(),
    );
    (secant, tangent)
}

/// What the loading is, fixed before the first step: the platen's speed and
/// ramp, the specimen's dimensions and the particle sets measured on.
struct Loading {
    /// Platen speed (m/s) and its ramp length (s).
    velocity: f64,
    ramp_time: f64,
    /// +1 in compression, −1 in tension.
    sign: f64,
    /// Specimen width, height and thickness (m).
    width: f64,
    height: f64,
    thickness: f64,
    /// Σ a_c over the intact bonds at the start (m²), the denominator of
    /// the fracture degree.
    bond_area: f64,
    /// √(E/ρ_eff) (m/s) and the P-wave transit time H/√(E/ρ_eff) (s).
    rho_eff: f64,
    wave_speed: f64,
    transit: f64,
    top: Vec<usize>,
    left: Vec<usize>,
    right: Vec<usize>,
    /// Distance between the mean x of the two side sets (m).
    gauge_width: f64,
}

impl Loading {
    fn new(spec: &Specimen, params: &CompressionParams, eng: &Engine) -> Self {
        let mat = params.engine.material;
        let rho_eff = mat.density * params.engine.time_step.mass_scaling;
        let wave_speed = (mat.youngs_modulus / rho_eff).sqrt();
        let transit = spec.height / wave_speed;
        let (left, right) = spec.side_sets();
        let mean_x = |set: &[usize]| set.iter().map(|&p| spec.x[p]).sum::<f64>() / set.len() as f64;
        let gauge_width = mean_x(&right) - mean_x(&left);
        Loading {
            velocity: params.platen_velocity,
            ramp_time: params.ramp_time.unwrap_or(DEFAULT_RAMP_TRANSITS * transit),
            sign: params.direction.sign(),
            width: spec.width,
            height: spec.height,
            thickness: eng.thickness,
            bond_area: eng.bond_area.iter().sum(),
            rho_eff,
            wave_speed,
            transit,
            top: (0..eng.n).filter(|&p| spec.top[p]).collect(),
            left,
            right,
            gauge_width,
        }
    }

    /// The platen speed at time `t` (m/s): a linear ramp to `velocity`.
    fn velocity_at(&self, t: f64) -> f64 {
        let (v, rt) = (self.velocity, self.ramp_time);
        if rt > 0.0 {
            v * (t / rt).min(1.0)
        } else {
            v
        }
    }

    /// Axial stress on the driven platen (Pa, positive in the test's sense).
    fn stress(&self, eng: &Engine) -> f64 {
        self.sign * eng.group_fy[2] / (self.width * self.thickness)
    }

    /// Lateral strain: change of the distance between the side sets over
    /// the gauge width.
    fn lateral_strain(&self, eng: &Engine) -> f64 {
        let side_ux = |set: &[usize]| trimmed_mean(set.iter().map(|&p| eng.u[p][0]).collect());
        (side_ux(&self.right) - side_ux(&self.left)) / self.gauge_width
    }
}

/// What the run has measured so far.
struct Measured {
    series: Vec<SeriesRow>,
    snapshots: Vec<Snapshot>,
    snap_next: usize,
    /// Platen displacement (m).
    displacement: f64,
    peak: f64,
    peak_strain: f64,
    peak_time: f64,
    closure_max: f64,
    stop: StopReason,
    /// The stop was decided: one more measured step, then out.
    finishing: bool,
    /// Σ a_c of the bonds broken in tension and in shear (m²).
    area_tension: f64,
    area_shear: f64,
    breaks_seen: usize,
    band_hit: Option<Vec<bool>>,
}

impl Measured {
    fn new(params: &CompressionParams) -> Self {
        Measured {
            series: Vec::new(),
            snapshots: Vec::new(),
            snap_next: 0,
            displacement: 0.0,
            peak: f64::NEG_INFINITY,
            peak_strain: 0.0,
            peak_time: 0.0,
            closure_max: 0.0,
            stop: StopReason::StepLimit,
            finishing: false,
            area_tension: 0.0,
            area_shear: 0.0,
            breaks_seen: 0,
            band_hit: params.crack_band.map(|b| vec![false; b.bins()]),
        }
    }

    /// Snapshots of every requested strain the run has reached.
    fn take_snapshots(&mut self, eng: &Engine, requested: &[f64], strain: f64) {
        while self.snap_next < requested.len() && strain >= requested[self.snap_next] {
            self.snapshots
                .push(snapshot(eng, requested[self.snap_next], strain));
            self.snap_next += 1;
        }
    }

    /// Add the bonds broken in the last step to the fracture areas and the
    /// crack band.
    fn tally_breaks(&mut self, eng: &Engine, band: Option<&CrackBand>) {
        for e in &eng.breaks[self.breaks_seen..] {
            match e.mode {
                BreakMode::Tension => self.area_tension += e.contact_area,
                BreakMode::Shear => self.area_shear += e.contact_area,
            }
            if let (Some(band), Some(hit)) = (band, self.band_hit.as_mut()) {
                if let Some(k) = band.bin(e.point) {
                    hit[k] = true;
                }
            }
        }
        self.breaks_seen = eng.breaks.len();
    }

    fn track_peak(&mut self, stress: f64, strain: f64, time: f64) {
        if stress > self.peak {
            self.peak = stress;
            self.peak_strain = strain;
            self.peak_time = time;
        }
    }

    fn past_peak(&self, strain: f64, stress: f64, drop: f64) -> bool {
        self.breaks_seen > 0 && strain > self.peak_strain && stress < drop * self.peak
    }

    /// One row of the series, from the step just taken.
    fn record(&mut self, eng: &Engine, lo: &Loading, strain: f64, stress: f64) {
        let l = eng.ledger();
        self.closure_max = self.closure_max.max(l.closure.abs());
        let a = lo.bond_area;
        self.series.push(SeriesRow {
            step: eng.step - 1,
            time: eng.time - eng.dt,
            axial_strain: strain,
            axial_stress: stress,
            d_total: (self.area_tension + self.area_shear) / a,
            d_tension: self.area_tension / a,
            d_shear: self.area_shear / a,
            lateral_strain: lo.lateral_strain(eng),
            platen_displacement: self.displacement,
            boundary_force: lo.sign * eng.group_fy[2] / lo.thickness,
            ledger: l,
        });
    }

    /// Decide whether the run stops after one more step, and why.
    fn check_stop(&mut self, params: &CompressionParams, strain: f64, stress: f64, height: f64) {
        let stop = if self.past_peak(strain, stress, params.stop_drop) {
            Some(StopReason::PostPeakDrop)
        } else if self.band_hit.as_ref().is_some_and(|h| h.iter().all(|&x| x)) {
            Some(StopReason::CrackSpan)
        } else if self.displacement / height >= params.max_strain {
            Some(StopReason::StrainLimit)
        } else {
            None
        };
        if let Some(s) = stop {
            self.stop = s;
            self.finishing = true;
        }
    }
}

/// Run the compression test. `progress` is told where the run stands at
/// every measured row (every `output_interval` steps) and once at the end.
pub fn run_compression(
    spec: &Specimen,
    params: &CompressionParams,
    progress: &mut dyn FnMut(&RunProgress),
) -> Result<CompressionResult, DemError> {
    let mut run = UniaxialRun::new(spec, params)?;
    let start = Instant::now();
    while run.step(progress)? {}
    Ok(run.finish(start.elapsed().as_secs_f64(), progress))
}

/// A uniaxial run between steps: the engine, the loading and what has been
/// measured. [`super::restart`] stops one at the point where runs that
/// differ only in G_f part, and continues one from there.
pub(super) struct UniaxialRun<'a> {
    pub(super) params: &'a CompressionParams,
    pub(super) eng: Engine,
    lo: Loading,
    m: Measured,
    notched: usize,
    /// The engine's bond-step count when this process took over.
    bond_steps0: u64,
}

impl<'a> UniaxialRun<'a> {
    /// The run at step 0: platens held, the notch cut.
    pub(super) fn new(spec: &Specimen, params: &'a CompressionParams) -> Result<Self, DemError> {
        check_params(spec, params)?;
        let mut eng = Engine::new(spec, &params.engine)?;
        hold_platens(spec, params, &mut eng)?;
        let notched = cut_notch(spec, &mut eng, params.notch_depth);
        let lo = Loading::new(spec, params, &eng);
        Ok(UniaxialRun {
            params,
            bond_steps0: eng.bond_steps,
            eng,
            lo,
            m: Measured::new(params),
            notched,
        })
    }

    /// Whether the run goes on after this point (not at the step limit,
    /// no stop decided and measured).
    pub(super) fn going(&self) -> bool {
        self.eng.step < self.params.max_steps
    }

    /// One time step with its measurements; `false` once the run is over.
    pub(super) fn step(
        &mut self,
        progress: &mut dyn FnMut(&RunProgress),
    ) -> Result<bool, DemError> {
        if !self.going() {
            return Ok(false);
        }
        let (params, lo, m, eng) = (self.params, &self.lo, &mut self.m, &mut self.eng);
        let (dt, h) = (eng.dt, lo.height);
        let strain = m.displacement / h;
        eng.strain_tag = strain;
        m.take_snapshots(eng, &params.snapshot_strains, strain);
        // platen velocity for the half step n+1/2
        let vel = lo.velocity_at(eng.time + 0.5 * dt);
        for &p in &lo.top {
            eng.prescribed[p][1] = -lo.sign * vel;
        }
        let measure = m.finishing || eng.step.is_multiple_of(params.output_interval);
        eng.step(measure)?;
        m.tally_breaks(eng, params.crack_band.as_ref());
        let stress = lo.stress(eng);
        m.track_peak(stress, strain, eng.time - dt);
        if measure {
            m.record(eng, lo, strain, stress);
            progress(&RunProgress {
                strain,
                max_strain: params.max_strain,
                stress,
                peak: m.peak,
                past_peak: m.past_peak(strain, stress, 1.0),
                stop_drop: params.stop_drop,
                done: false,
            });
        }
        m.displacement += dt * vel;
        if m.finishing {
            return Ok(false);
        }
        m.check_stop(params, strain, stress, h);
        Ok(true)
    }

    /// The result, after the last step; `wall` is the stepping loop's time (s).
    pub(super) fn finish(
        mut self,
        wall: f64,
        progress: &mut dyn FnMut(&RunProgress),
    ) -> CompressionResult {
        let (params, m) = (self.params, &self.m);
        progress(&RunProgress {
            strain: m.displacement / self.lo.height,
            max_strain: params.max_strain,
            stress: 0.0,
            peak: m.peak,
            past_peak: true,
            stop_drop: params.stop_drop,
            done: true,
        });
        let run = FinishedRun {
            notched: self.notched,
            wall,
            bond_steps: self.eng.bond_steps - self.bond_steps0,
        };
        let summary = summarise(&self.eng, params, &self.lo, m, &run);
        CompressionResult {
            series: std::mem::take(&mut self.m.series),
            breaks: std::mem::take(&mut self.eng.breaks),
            snapshots: std::mem::take(&mut self.m.snapshots),
            summary,
        }
    }

    /// Take over at `s` (a run that has not stepped yet).
    pub(super) fn restore(
        &mut self,
        s: &PrefixState,
        d: &DriverState,
        series: &[SeriesRow],
    ) -> Result<(), DemError> {
        self.eng.restore_prefix(s)?;
        self.bond_steps0 = self.eng.bond_steps;
        let m = &mut self.m;
        m.series = series.to_vec();
        m.displacement = d.displacement;
        m.peak = d.peak;
        m.peak_strain = d.peak_strain;
        m.peak_time = d.peak_time;
        m.closure_max = d.closure_max;
        Ok(())
    }

    /// A point a checkpoint may be taken at: the top of a measured step,
    /// no stop decided, the step limit not reached.
    pub(super) fn at_row_boundary(&self) -> bool {
        self.going()
            && !self.m.finishing
            && self.eng.step.is_multiple_of(self.params.output_interval)
    }

    /// End the run here: a bond has reached its envelope (a checkpoint run).
    pub(super) fn stop_at_onset(&mut self) {
        self.m.stop = StopReason::FirstOnset;
    }

    /// The series rows so far.
    pub(super) fn series(&self) -> &[SeriesRow] {
        &self.m.series
    }

    /// Specimen height (m).
    pub(super) fn height(&self) -> f64 {
        self.lo.height
    }

    /// The driver's side of the state before any bond reached its envelope.
    pub(super) fn driver_state(&self) -> DriverState {
        let m = &self.m;
        DriverState {
            displacement: m.displacement,
            peak: m.peak,
            peak_strain: m.peak_strain,
            peak_time: m.peak_time,
            closure_max: m.closure_max,
        }
    }
}

/// What the uniaxial driver carries between steps before any bond has
/// reached its envelope (besides its series rows).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverState {
    /// Platen displacement (m).
    pub displacement: f64,
    /// Largest axial stress so far (Pa; −∞ before the first step), its strain and time (s).
    pub peak: f64,
    pub peak_strain: f64,
    pub peak_time: f64,
    /// Largest |ledger closure| of the rows so far.
    pub closure_max: f64,
}

/// The counts of a finished run that are not in the series.
struct FinishedRun {
    notched: usize,
    /// Wall time of the stepping loop (s).
    wall: f64,
    bond_steps: u64,
}

/// The summary of a finished run: the elastic constants over their window,
/// the peak, the fracture degrees (eq 12) and the run's own diagnostics.
fn summarise(
    eng: &Engine,
    params: &CompressionParams,
    lo: &Loading,
    m: &Measured,
    run: &FinishedRun,
) -> CompressionSummary {
    let (rt, transit, peak) = (lo.ramp_time, lo.transit, m.peak);
    let el = elastic_constants(
        &m.series,
        !eng.breaks.is_empty(),
        peak,
        m.peak_strain,
        rt + 2.0 * transit,
        rt,
        lo.sign,
    );
    let overstress = lo.rho_eff
        * lo.wave_speed
        * lo.velocity
        * if rt > 0.0 {
            (transit / rt).min(1.0)
        } else {
            1.0
        }
        / peak;
    let (secant, tangent) = secant_tangent(&m.series, peak, m.peak_strain);
    let last = m.series.last().copied();
    let (area_t, area_s, a_total) = (m.area_tension, m.area_shear, lo.bond_area);
    CompressionSummary {
        youngs_modulus: el.youngs,
        poisson_ratio: el.poisson,
        elastic_window: el.window,
        secant_modulus: secant,
        tangent_modulus: tangent,
        peak_stress: peak,
        peak_strain: m.peak_strain,
        fracture_degree: (area_t + area_s) / a_total,
        fracture_degree_tension: area_t / a_total,
        fracture_degree_shear: area_s / a_total,
        ledger_closure: last.map(|r| r.ledger.closure).unwrap_or(0.0),
        ledger_closure_max: m.closure_max,
        unpaid_debt: last.map(|r| r.ledger.unpaid_debt).unwrap_or(0.0),
        steps: eng.step,
        dt_critical: eng.dt_crit,
        dt: eng.dt,
        mass_scaling: params.engine.time_step.mass_scaling,
        ramp_time: rt,
        dynamic_overstress: overstress,
        kinetic_energy_ratio: el.kinetic_ratio,
        loading_time: m.peak_time,
        wave_transit_time: transit,
        loading_over_transit: m.peak_time / transit,
        bond_steps_per_s: run.bond_steps as f64 / run.wall.max(1e-12),
        wall_time_s: run.wall,
        pass_time: eng.pass_time,
        contact_search_ran: eng.rebuilds > 0,
        notched_bonds: run.notched,
        softening_bonds: eng.softening_bonds,
        snap_back_bonds: eng.snap_back_bonds,
        contact_rebuilds: eng.rebuilds,
        breaks: eng.breaks.len(),
        threads: rayon::current_num_threads(),
        stop_reason: m.stop,
    }
}

fn snapshot(eng: &Engine, requested: f64, strain: f64) -> Snapshot {
    let n = eng.n;
    let mut s = Snapshot {
        requested_strain: requested,
        axial_strain: strain,
        step: eng.step,
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        ux: Vec::with_capacity(n),
        uy: Vec::with_capacity(n),
        vx: Vec::with_capacity(n),
        vy: Vec::with_capacity(n),
        theta: Vec::with_capacity(n),
        bond_broken: eng.bond_broken.clone(),
    };
    for p in 0..n {
        let q = eng.position(p);
        s.x.push(q[0]);
        s.y.push(q[1]);
        s.ux.push(eng.u[p][0]);
        s.uy.push(eng.u[p][1]);
        s.vx.push(eng.v[p][0]);
        s.vy.push(eng.v[p][1]);
        s.theta.push(eng.u[p][2]);
    }
    s
}
