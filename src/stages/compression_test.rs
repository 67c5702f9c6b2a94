//! `compression_test` and `tension_test` stages: adapt [`crate::dem`]'s
//! uniaxial driver to artifacts (time series, break events, snapshots, VTK
//! files). The two share their parameters and outputs; they differ in the
//! platen's direction (docs/method.md, section 4).

use super::choices::{BondLawParam, SectionKind, StiffnessFormula};
use super::material::{MaterialParams, NoUnknownKeys};
use std::fmt::Write as _;

use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{Column, Table};
use crate::dem::{
    self, CompressionParams, ContactParams, Damping, EngineParams, LoadDirection, Material,
    TimeStep,
};
use crate::model::Specimen;
use crate::pipeline::params::Params;
use crate::pipeline::spec::Plan;
use crate::pipeline::stage::{typed_params, Stage, StageContext, StageError};

use super::alpha_source::{self, AlphaRequest, PLATEN_ROLLER};
use super::packing::load_specimen;

/// The parameters of the compression and tension tests (units and ranges in
/// `stages/compression_test.yaml`); the Brazilian test's less its notch.
#[derive(Debug, Clone, Deserialize)]
pub struct CompressionStageParams {
    #[serde(flatten)]
    pub material: MaterialParams,
    /// kg/m³
    pub density: f64,
    /// ks/kn of the bonds instead of G/E (dimensionless)
    pub ks_kn: Option<f64>,
    /// Pa
    pub tensile_strength: f64,
    /// Pa
    pub cohesion: f64,
    /// degrees
    pub friction_angle: f64,
    /// J/m²
    pub fracture_energy: Option<f64>,
    pub bond_law: BondLawParam,
    /// m
    pub notch_depth: f64,
    pub unbreakable: bool,
    pub local_damping: f64,
    pub viscous_damping: f64,
    pub safety: f64,
    /// s; `None`: safety × the critical step
    pub dt: Option<f64>,
    pub mass_scaling: f64,
    /// m/s, downward
    pub platen_velocity: f64,
    /// s; `None`: 10 P-wave transit times
    pub ramp_time: Option<f64>,
    pub stop_drop: f64,
    pub max_strain: f64,
    pub max_steps: u64,
    pub output_interval: u64,
    pub snapshot_strains: Vec<f64>,
    pub debt_interval: u32,
    /// Stop at the first bond's strength envelope and write the state there.
    pub checkpoint: bool,
    #[serde(flatten)]
    _unknown: NoUnknownKeys,
}

impl CompressionStageParams {
    pub fn to_params(&self, alpha: f64) -> Result<CompressionParams, StageError> {
        self.to_test_params(alpha, LoadDirection::Compression)
    }

    pub fn to_test_params(
        &self,
        alpha: f64,
        direction: LoadDirection,
    ) -> Result<CompressionParams, StageError> {
        let (st, coh) = if self.unbreakable {
            (f64::INFINITY, f64::INFINITY)
        } else {
            (self.tensile_strength, self.cohesion)
        };
        let material = Material {
            density: self.density,
            youngs_modulus: self.material.E,
            poisson_ratio: self.material.nu,
            ks_kn: self.ks_kn,
            alpha,
            stiffness: self.material.stiffness()?,
            section: self.material.section(),
            tensile_strength: st,
            cohesion: coh,
            friction_angle_deg: self.friction_angle,
            fracture_energy: self.fracture_energy,
            bond_law: match self.bond_law {
                BondLawParam::Brittle => dem::BondLaw::Brittle,
                BondLawParam::Softening => dem::BondLaw::Softening,
            },
        };
        let engine = EngineParams {
            material,
            damping: Damping {
                local: self.local_damping,
                viscous: self.viscous_damping,
            },
            time_step: TimeStep {
                safety: self.safety,
                dt: self.dt,
                mass_scaling: self.mass_scaling,
                ..TimeStep::default()
            },
            contact: ContactParams::default(),
            debt_interval: self.debt_interval,
        };
        Ok(CompressionParams {
            engine,
            direction,
            notch_depth: self.notch_depth,
            platen_velocity: self.platen_velocity,
            ramp_time: self.ramp_time,
            stop_drop: self.stop_drop,
            max_strain: self.max_strain,
            max_steps: self.max_steps,
            output_interval: self.output_interval,
            snapshot_strains: self.snapshot_strains.clone(),
            crack_band: None,
        })
    }
}

pub struct CompressionTestStage;

/// Thresholds of the quasi-static check (docs/method.md, section 4.2).
const MIN_LOADING_OVER_TRANSIT: f64 = 10.0;
const MAX_DYNAMIC_OVERSTRESS: f64 = 0.01;
const MAX_KINETIC_ENERGY_RATIO: f64 = 0.01;

/// Why a run is not quasi-static, if it is not: loaded in fewer than 10
/// wave transit times, an inertial overstress above 1 % of the peak, or more
/// than 1 % of the boundary work in kinetic energy while the elastic
/// constants were measured.
pub fn quasi_static_warning(sm: &dem::CompressionSummary) -> Option<String> {
    let mut why = Vec::new();
    if sm.loading_over_transit < MIN_LOADING_OVER_TRANSIT {
        why.push(format!(
            "loading time is {:.1} wave transit times (< {MIN_LOADING_OVER_TRANSIT})",
            sm.loading_over_transit
        ));
    }
    if sm.dynamic_overstress > MAX_DYNAMIC_OVERSTRESS {
        why.push(format!(
            "inertial overstress {:.1} % of the peak (> {} %)",
            100.0 * sm.dynamic_overstress,
            100.0 * MAX_DYNAMIC_OVERSTRESS
        ));
    }
    if sm.kinetic_energy_ratio > MAX_KINETIC_ENERGY_RATIO {
        why.push(format!(
            "kinetic energy {:.1} % of the boundary work in the elastic window (> {} %)",
            100.0 * sm.kinetic_energy_ratio,
            100.0 * MAX_KINETIC_ENERGY_RATIO
        ));
    }
    (!why.is_empty()).then(|| {
        format!(
            "not quasi-static: {}; lower platen_velocity or lengthen ramp_time{}",
            why.join(", "),
            if sm.mass_scaling > 1.0 {
                " or mass_scaling"
            } else {
                ""
            }
        )
    })
}

pub(super) fn dem_error(e: dem::DemError) -> StageError {
    let msg = e.to_string();
    match e {
        dem::DemError::InvalidParameter { .. } => StageError::bad(msg),
        dem::DemError::UnstableTimeStep { dt, dt_crit } => StageError::bad(format!(
            "parameter `dt` = {dt:e} s: above this specimen's critical time step {dt_crit:e} s \
             (the integration would be unstable; give dt ≤ {dt_crit:e} s, or leave dt out and \
             set `safety` in (0, 1))"
        )),
        _ => StageError::failed(msg),
    }
}

/// Legacy-VTK unstructured grid of a snapshot: particles as vertex cells
/// with radius, displacement and velocity; bonds as line cells with a
/// `broken` flag. An unstructured grid, not polydata, because it is the
/// legacy dataset every reader takes (ParaView and VTK read both; meshio,
/// and what builds on it, reads only this one).
pub fn vtk_snapshot(spec: &Specimen, s: &dem::Snapshot) -> String {
    const VTK_VERTEX: u8 = 1;
    const VTK_LINE: u8 = 3;
    let n = s.x.len();
    let nb = spec.bonds.len();
    let mut t = String::with_capacity(n * 120);
    let _ = writeln!(t, "# vtk DataFile Version 3.0\nbpmcal snapshot at axial strain {:.6e}\nASCII\nDATASET UNSTRUCTURED_GRID", s.axial_strain);
    let _ = writeln!(t, "POINTS {n} double");
    for k in 0..n {
        let _ = writeln!(t, "{:.9e} {:.9e} 0", s.x[k], s.y[k]);
    }
    let _ = writeln!(t, "CELLS {} {}", n + nb, 2 * n + 3 * nb);
    for k in 0..n {
        let _ = writeln!(t, "1 {k}");
    }
    for b in &spec.bonds {
        let _ = writeln!(t, "2 {} {}", b[0], b[1]);
    }
    let _ = writeln!(t, "CELL_TYPES {}", n + nb);
    for _ in 0..n {
        let _ = writeln!(t, "{VTK_VERTEX}");
    }
    for _ in 0..nb {
        let _ = writeln!(t, "{VTK_LINE}");
    }
    let _ = writeln!(
        t,
        "POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default"
    );
    for r in &spec.r {
        let _ = writeln!(t, "{r:.9e}");
    }
    let _ = writeln!(t, "VECTORS displacement double");
    for k in 0..n {
        let _ = writeln!(t, "{:.9e} {:.9e} 0", s.ux[k], s.uy[k]);
    }
    let _ = writeln!(t, "VECTORS velocity double");
    for k in 0..n {
        let _ = writeln!(t, "{:.9e} {:.9e} 0", s.vx[k], s.vy[k]);
    }
    let _ = writeln!(
        t,
        "CELL_DATA {}\nSCALARS vertex_or_broken_bond int 1\nLOOKUP_TABLE default",
        n + nb
    );
    for _ in 0..n {
        t.push_str("0\n");
    }
    for b in &s.bond_broken {
        t.push_str(if *b { "1\n" } else { "0\n" });
    }
    t
}

/// The tension test: the compression test's model pulled apart.
pub struct TensionTestStage;

/// Bytes of one series row (its 19 columns).
const SERIES_ROW_BYTES: f64 = 19.0 * 8.0;

fn validate_test(stage: &str, params: &Params) -> Result<(), StageError> {
    check_test_params(&typed_params(stage, params)?)
}

/// The checks of a test's parameters that need no input.
pub(super) fn check_test_params(p: &CompressionStageParams) -> Result<(), StageError> {
    // The series holds at most max_steps / output_interval rows.
    crate::pipeline::limits::check_memory(
        "series rows (max_steps / output_interval)",
        (p.max_steps / p.output_interval.max(1)) as f64,
        SERIES_ROW_BYTES,
    )
    .map_err(StageError::bad)?;
    p.to_params(p.material.alpha.unwrap_or(1.0))?
        .engine
        .validate()
        .map_err(dem_error)
}

impl Stage for CompressionTestStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        validate_test("compression_test", params)
    }

    fn validate_plan(&self, plan: &Plan, inst: usize) -> Result<(), StageError> {
        alpha_source::check_plan(plan, inst)
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        run_test(ctx, LoadDirection::Compression)
    }
}

impl Stage for TensionTestStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        validate_test("tension_test", params)
    }

    fn validate_plan(&self, plan: &Plan, inst: usize) -> Result<(), StageError> {
        alpha_source::check_plan(plan, inst)
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        run_test(ctx, LoadDirection::Tension)
    }
}

/// Run the uniaxial test in `direction` and write its artifacts.
fn run_test(ctx: &StageContext, direction: LoadDirection) -> Result<Map<String, Json>, StageError> {
    let mut p: CompressionStageParams = ctx.typed()?;
    let material = apply_material(ctx, &mut p)?;
    let pin = ctx.input("packing")?;
    super::packing::require_rectangle(pin, "the compression and tension tests")?;
    let spec = load_specimen(pin)?;
    let req = AlphaRequest {
        alpha: p.material.alpha,
        law: p.material.alpha_law,
        params: ctx.params,
        boundary: PLATEN_ROLLER,
    };
    let a = alpha_source::resolve(ctx, &req, ctx.input_opt("alpha_fit"), pin)?;
    let alpha = a.value;
    let cp = p.to_test_params(alpha, direction)?;
    let mut progress = progress_reporter(ctx);
    let (r, restart) = run_or_resume(ctx, p.checkpoint, |start| {
        dem::run_from(&spec, &cp, start, &mut progress)
    })?;
    write_test_outputs(ctx, &spec, &r)?;
    let mut m = summary(&p, &a, &spec, &r.summary);
    insert_break_modes(&mut m, &r.breaks);
    insert_material(&mut m, &material);
    for (k, v) in restart {
        m.insert(k, v);
    }
    Ok(m)
}

/// The run from the start, from a `checkpoint` input, or (`checkpoint:
/// true`) to the first bond's envelope with the checkpoint written, from
/// step 0 or from a `checkpoint` input of weaker bonds; and the summary
/// keys that say which. `run` is the test's own driver from a start.
pub(super) fn run_or_resume<R>(
    ctx: &StageContext,
    checkpoint: bool,
    run: impl FnOnce(dem::Start) -> Result<(R, Option<dem::Checkpoint>), dem::DemError>,
) -> Result<(R, Map<String, Json>), StageError> {
    let mut keys = Map::new();
    let from = ctx
        .input_opt("checkpoint")
        .map(|input| super::checkpoint::read(ctx, input))
        .transpose()?;
    if let Some(f) = &from {
        keys.insert("resumed_from_step".into(), json!(f.engine.step));
    }
    let start = match (checkpoint, &from) {
        (true, f) => dem::Start::Checkpoint(f.as_ref()),
        (false, Some(f)) => dem::Start::Resume(f),
        (false, None) => dem::Start::Zero,
    };
    let (r, ck) = run(start).map_err(dem_error)?;
    if let Some(ck) = ck {
        super::checkpoint::write(ctx, &ck)?;
        keys.insert("checkpoint_step".into(), json!(ck.engine.step));
        keys.insert(
            "checkpoint_end".into(),
            json!(match ck.end {
                dem::PrefixEnd::Onset { step } => format!("first onset in step {step}"),
                dem::PrefixEnd::Stopped => "stopped before any onset".to_string(),
            }),
        );
    }
    Ok((r, keys))
}

/// A `material` input's micro-parameters (a model calibration's) replace
/// the stage's own E, ν, α, strengths, friction angle, density and section,
/// and, when the calibration found G_f, the bond law (softening) and G_f;
/// returns where they came from and whether that calibration converged.
pub(super) fn apply_material(
    ctx: &StageContext,
    p: &mut CompressionStageParams,
) -> Result<Option<(String, bool)>, StageError> {
    let Some(input) = ctx.input_opt("material") else {
        return Ok(None);
    };
    let path = input.output("material")?;
    let ps = path.display().to_string();
    let t = input.table("material")?;
    let one = |name: &str| -> Result<f64, StageError> {
        t.f64s(&ps, name)?
            .first()
            .copied()
            .ok_or_else(|| StageError::failed(format!("{ps}: `{name}` has no row")))
    };
    p.material.E = one("E")?;
    p.material.nu = one("nu")?;
    p.material.alpha = Some(one("alpha")?);
    p.tensile_strength = one("tensile_strength")?;
    p.cohesion = one("cohesion")?;
    p.friction_angle = one("friction_angle")?;
    p.density = one("density")?;
    p.material.slab_thickness = one("slab_thickness")?;
    p.material.stiffness = StiffnessFormula::Eq6;
    let section = t.strs(&ps, "section")?.first().cloned();
    p.material.section = section
        .as_deref()
        .and_then(SectionKind::from_name)
        .ok_or_else(|| {
            StageError::failed(format!(
                "{ps}: `section` = {section:?}: paper or slab expected"
            ))
        })?;
    // A calibrated G_f makes the bonds softening with it; a brittle
    // material leaves the stage's own bond law and G_f.
    if t.column("bond_law").is_some() {
        let law = t.strs(&ps, "bond_law")?.first().cloned();
        match law.as_deref().and_then(BondLawParam::from_name) {
            Some(BondLawParam::Softening) => {
                p.bond_law = BondLawParam::Softening;
                p.fracture_energy = Some(one("fracture_energy")?);
            }
            Some(BondLawParam::Brittle) => {}
            None => {
                return Err(StageError::failed(format!(
                    "{ps}: `bond_law` = {law:?}: brittle or softening expected"
                )))
            }
        }
    }
    let converged = t.bools(&ps, "converged")?.first().copied().unwrap_or(false);
    Ok(Some((input.id.clone(), converged)))
}

/// The bonds' shear-to-normal stiffness ratio: the explicit pair's, the
/// `ks_kn` parameter, or G/E = 1/(2(1+ν)) of the stiffness formula.
fn bond_ks_kn(p: &CompressionStageParams) -> f64 {
    match (p.material.stiffness, p.material.kn, p.material.ks) {
        (StiffnessFormula::Explicit, Some(kn), Some(ks)) => ks / kn,
        _ => p
            .ks_kn
            .unwrap_or_else(|| 1.0 / (2.0 * (1.0 + p.material.nu))),
    }
}

/// `material_source` and, for a calibration that did not converge, a
/// warning that says so.
pub(super) fn insert_material(m: &mut Map<String, Json>, material: &Option<(String, bool)>) {
    if let Some((id, converged)) = material {
        m.insert("material_source".into(), json!(id));
        if !converged {
            let w = format!("the material of `{id}` did not meet its targets (its `converged` is false; see its `conflict`)");
            let prev = m.get("warning").and_then(Json::as_str).map(str::to_string);
            m.insert(
                "warning".into(),
                json!(prev.map_or(w.clone(), |p| format!("{p}; {w}"))),
            );
        }
    }
}

/// The series, breaks and snapshots of a test run.
pub(super) fn write_test_outputs(
    ctx: &StageContext,
    spec: &Specimen,
    r: &dem::CompressionResult,
) -> Result<(), StageError> {
    write_series(ctx, &r.series)?;
    write_breaks(ctx, &r.breaks)?;
    write_snapshots(ctx, spec, &r.snapshots)
}

/// `breaks_tension` and `breaks_shear`: the breaks by mode.
pub(super) fn insert_break_modes(m: &mut Map<String, Json>, breaks: &[dem::BreakEvent]) {
    let tension = breaks
        .iter()
        .filter(|e| e.mode == dem::BreakMode::Tension)
        .count();
    m.insert("breaks_tension".into(), json!(tension));
    m.insert("breaks_shear".into(), json!(breaks.len() - tension));
}

/// The progress of a test run: the bar follows the criterion that ends the
/// run (the strain limit, past the peak the stress drop) and says which,
/// with ε and σ/σ_peak.
pub(super) fn progress_reporter<'a>(ctx: &'a StageContext) -> impl FnMut(&dem::RunProgress) + 'a {
    let mut last = (u64::MAX, false);
    move |r: &dem::RunProgress| {
        let k = (r.fraction() * 1000.0) as u64;
        if (k, r.past_peak) != last {
            last = (k, r.past_peak);
            let msg = if r.done {
                "done".to_string()
            } else if r.past_peak {
                format!(
                    "ε {:.3e}, past the peak: σ at {:.0} % of peak, stops at {:.0} %",
                    r.strain,
                    100.0 * r.stress / r.peak,
                    100.0 * r.stop_drop
                )
            } else {
                format!(
                    "ε {:.3e} of max {:.1e}, before the peak ({:.3} MPa so far)",
                    r.strain,
                    r.max_strain,
                    r.peak / 1e6
                )
            };
            ctx.progress_steady(k, 1000, &msg);
        }
    }
}

/// The `series` output: one row per output interval.
fn write_series(ctx: &StageContext, s: &[dem::SeriesRow]) -> Result<(), StageError> {
    let col = |f: &dyn Fn(&dem::SeriesRow) -> f64| Column::F64(s.iter().map(f).collect());
    ctx.write_table(
        "series",
        &Table::new()
            .with(
                "step",
                Column::I64(s.iter().map(|x| x.step as i64).collect()),
            )
            .with("time", col(&|x| x.time))
            .with("axial_strain", col(&|x| x.axial_strain))
            .with("axial_stress", col(&|x| x.axial_stress))
            .with("fracture_degree", col(&|x| x.d_total))
            .with("fracture_degree_tension", col(&|x| x.d_tension))
            .with("fracture_degree_shear", col(&|x| x.d_shear))
            .with("lateral_strain", col(&|x| x.lateral_strain))
            .with("platen_displacement", col(&|x| x.platen_displacement))
            .with("boundary_force", col(&|x| x.boundary_force))
            .with("external_work", col(&|x| x.ledger.external_work))
            .with("elastic", col(&|x| x.ledger.elastic()))
            .with("kinetic", col(&|x| x.ledger.kinetic))
            .with("damping", col(&|x| x.ledger.damping))
            .with("fracture", col(&|x| x.ledger.fracture()))
            .with("friction", col(&|x| x.ledger.friction))
            .with("unpaid_debt", col(&|x| x.ledger.unpaid_debt))
            .with("closure", col(&|x| x.ledger.closure)),
    )
}

/// The `breaks` output: one row per broken bond.
fn write_breaks(ctx: &StageContext, b: &[dem::BreakEvent]) -> Result<(), StageError> {
    let bc = |f: &dyn Fn(&dem::BreakEvent) -> f64| Column::F64(b.iter().map(f).collect());
    ctx.write_table(
        "breaks",
        &Table::new()
            .with("bond", Column::U32(b.iter().map(|e| e.bond).collect()))
            .with("i", Column::U32(b.iter().map(|e| e.i).collect()))
            .with("j", Column::U32(b.iter().map(|e| e.j).collect()))
            .with(
                "step",
                Column::I64(b.iter().map(|e| e.step as i64).collect()),
            )
            .with("time", bc(&|e| e.time))
            .with("axial_strain", bc(&|e| e.axial_strain))
            .with(
                "mode",
                Column::Str(b.iter().map(|e| e.mode.name().to_string()).collect()),
            )
            .with("xc", bc(&|e| e.point[0]))
            .with("yc", bc(&|e| e.point[1]))
            .with("nx", bc(&|e| e.normal[0]))
            .with("ny", bc(&|e| e.normal[1]))
            .with("area", bc(&|e| e.contact_area))
            .with("sigma", bc(&|e| e.sigma))
            .with("tau", bc(&|e| e.tau))
            .with("energy_released", bc(&|e| e.e_released)),
    )
}

/// The particle snapshots (Parquet) and up to four VTK files.
fn write_snapshots(
    ctx: &StageContext,
    spec: &Specimen,
    snapshots: &[dem::Snapshot],
) -> Result<(), StageError> {
    if !snapshots.is_empty() {
        let mut t = Table::new();
        let n = spec.len();
        let mut cols: [Vec<f64>; 9] = Default::default();
        let mut snap = Vec::new();
        let mut ids = Vec::new();
        for (k, sn) in snapshots.iter().enumerate() {
            snap.extend(std::iter::repeat_n(k as u32, n));
            ids.extend(0..n as u32);
            cols[0].extend(std::iter::repeat_n(sn.requested_strain, n));
            cols[1].extend(std::iter::repeat_n(sn.axial_strain, n));
            for (c, v) in cols[2..]
                .iter_mut()
                .zip([&sn.x, &sn.y, &sn.ux, &sn.uy, &sn.vx, &sn.vy, &sn.theta])
            {
                c.extend_from_slice(v);
            }
        }
        t.push("snapshot", Column::U32(snap));
        let names = [
            "requested_strain",
            "axial_strain",
            "x",
            "y",
            "ux",
            "uy",
            "vx",
            "vy",
            "theta",
        ];
        for (k, c) in cols.into_iter().enumerate() {
            if k == 2 {
                t.push("id", Column::U32(ids.clone()));
            }
            t.push(names[k], Column::F64(c));
        }
        ctx.write_table("snapshots", &t)?;
        for (k, sn) in snapshots.iter().take(4).enumerate() {
            ctx.write_bytes(
                &format!("snapshot_{k}"),
                "vtk",
                vtk_snapshot(spec, sn).as_bytes(),
            )?;
        }
    }
    Ok(())
}

/// The summary: the model's elastic constants against the calibration's
/// target, strength, fracture degree, ledger, quasi-static check, run facts.
pub(super) fn summary(
    p: &CompressionStageParams,
    a: &alpha_source::Alpha,
    spec: &Specimen,
    sm: &dem::CompressionSummary,
) -> Map<String, Json> {
    let section = p.material.section();
    let reference_area = crate::fracture::reference_area(spec, section);
    let mut m = Map::new();
    // The model's elastic constants, measured as a lab measures them,
    // against what the calibration aims at (docs/method.md, section 4.2).
    let target_modulus = a.plane.uniaxial_modulus(p.material.E, p.material.nu);
    let target_poisson = a.plane.in_plane_poisson(p.material.nu);
    m.insert("youngs_modulus".into(), json!(sm.youngs_modulus));
    m.insert("target_modulus".into(), json!(target_modulus));
    m.insert(
        "modulus_error".into(),
        json!(sm.youngs_modulus / target_modulus - 1.0),
    );
    m.insert("poisson_ratio".into(), json!(sm.poisson_ratio));
    m.insert("target_poisson_ratio".into(), json!(target_poisson));
    m.insert(
        "elastic_window".into(),
        json!([sm.elastic_window.strain_from, sm.elastic_window.strain_to]),
    );
    m.insert("elastic_window_rows".into(), json!(sm.elastic_window.rows));
    m.insert("secant_modulus".into(), json!(sm.secant_modulus));
    m.insert("tangent_modulus".into(), json!(sm.tangent_modulus));
    m.insert("peak_stress".into(), json!(sm.peak_stress));
    m.insert("peak_strain".into(), json!(sm.peak_strain));
    m.insert("fracture_degree".into(), json!(sm.fracture_degree));
    m.insert(
        "fracture_degree_tension".into(),
        json!(sm.fracture_degree_tension),
    );
    m.insert(
        "fracture_degree_shear".into(),
        json!(sm.fracture_degree_shear),
    );
    m.insert("ledger_closure".into(), json!(sm.ledger_closure));
    m.insert("ledger_closure_max".into(), json!(sm.ledger_closure_max));
    m.insert("unpaid_debt".into(), json!(sm.unpaid_debt));
    m.insert("steps".into(), json!(sm.steps));
    m.insert("dt_critical".into(), json!(sm.dt_critical));
    m.insert("dt".into(), json!(sm.dt));
    m.insert("mass_scaling".into(), json!(sm.mass_scaling));
    m.insert("loading_time".into(), json!(sm.loading_time));
    m.insert("wave_transit_time".into(), json!(sm.wave_transit_time));
    m.insert(
        "loading_over_transit".into(),
        json!(sm.loading_over_transit),
    );
    m.insert("ramp_time".into(), json!(sm.ramp_time));
    m.insert("dynamic_overstress".into(), json!(sm.dynamic_overstress));
    m.insert(
        "kinetic_energy_ratio".into(),
        json!(sm.kinetic_energy_ratio),
    );
    if let Some(w) = quasi_static_warning(sm) {
        m.insert("warning".into(), json!(w));
    }
    m.insert("bond_steps_per_s".into(), json!(sm.bond_steps_per_s));
    m.insert("loop_wall_s".into(), json!(sm.wall_time_s));
    m.insert(
        "contact_search".into(),
        json!(if sm.contact_search_ran {
            "ran"
        } else {
            "skipped: nothing can break"
        }),
    );
    m.insert("contact_rebuilds".into(), json!(sm.contact_rebuilds));
    m.insert("notched_bonds".into(), json!(sm.notched_bonds));
    m.insert("softening_bonds".into(), json!(sm.softening_bonds));
    m.insert("snap_back_bonds".into(), json!(sm.snap_back_bonds));
    m.insert("breaks".into(), json!(sm.breaks));
    m.insert("stop_reason".into(), json!(format!("{:?}", sm.stop_reason)));
    a.insert_summary(&mut m);
    m.insert("reference_area".into(), json!(reference_area));
    m.insert("section".into(), json!(p.material.section.name()));
    m.insert("ks_kn".into(), json!(bond_ks_kn(p)));
    m.insert("width".into(), json!(spec.width));
    m.insert("height".into(), json!(spec.height));
    m.insert("particles".into(), json!(spec.len()));
    m.insert("bonds".into(), json!(spec.bonds.len()));
    m
}
