//! `fracture_statistics` stage: adapts [`crate::fracture`] to artifacts.

use super::choices::FractureState;
use super::summaries::DemTestSummary;
use serde::Deserialize;
use serde_json::{json, Map, Value as Json};

use crate::artifact::{Column, Table};
use crate::fracture::{self, BreakMode, Breaks, Reference};
use crate::pipeline::stage::{typed_params, InputRef, Stage, StageContext, StageError};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FractureParams {
    pub state: FractureState,
    pub strain: Option<f64>,
    /// µε
    pub microstrain: f64,
    pub grid_nx: usize,
    pub grid_ny: usize,
    pub series_points: usize,
}

pub struct FractureStatisticsStage;

fn bad(e: fracture::FractureError) -> StageError {
    StageError::bad(e.to_string())
}

impl Stage for FractureStatisticsStage {
    fn validate(&self, params: &crate::pipeline::params::Params) -> Result<(), StageError> {
        let p: FractureParams = typed_params("fracture_statistics", params)?;
        if p.state == FractureState::Strain && p.strain.is_none() {
            return Err(StageError::bad(
                "parameter `strain` is required with state strain",
            ));
        }
        // The fD grid (a few floats per cell, plus the per-bond cell index
        // pass) and the D(ε) table, before either is allocated.
        let cells = p.grid_nx as f64 * p.grid_ny as f64;
        crate::pipeline::limits::check_memory(
            &format!("`grid_nx` × `grid_ny` = {} × {}", p.grid_nx, p.grid_ny),
            cells,
            96.0,
        )
        .map_err(StageError::bad)?;
        crate::pipeline::limits::check_memory(
            &format!("`series_points` = {}", p.series_points),
            p.series_points as f64,
            64.0,
        )
        .map_err(StageError::bad)
    }

    fn run(&self, ctx: &StageContext) -> Result<Map<String, Json>, StageError> {
        let p: FractureParams = ctx.typed()?;
        let c = ctx.input("compression")?;
        let (reference, section) = bonded_reference(c)?;
        let series = c.table("series")?;
        let sp = "series.parquet";
        let strain: Vec<f64> = series
            .f64s(sp, "axial_strain")?
            .into_iter()
            .map(f64::abs)
            .collect();
        let stress: Vec<f64> = series.f64s(sp, "axial_stress")?;
        let recorded = recorded_breaks(c)?;
        let breaks = &recorded.breaks;
        let max_strain = strain.iter().cloned().fold(0.0, f64::max);
        let state = match p.state {
            FractureState::End => max_strain,
            FractureState::Strain => p.strain.unwrap(),
            FractureState::PostPeak => {
                let target = p.microstrain * 1e-6;
                fracture::post_peak_state(&strain, &stress, target).map_err(bad)?;
                target
            }
        };
        let at = breaks.up_to(state, max_strain).map_err(bad)?;
        let st = fracture::statistics(&at, &reference).map_err(bad)?;
        let field = fracture::fracture_field(&at, &reference, p.grid_nx, p.grid_ny).map_err(bad)?;
        let n = p.series_points;
        let grid = fracture::strain_grid(max_strain, n);
        let ds = fracture::degree_series(breaks, &reference, &grid, max_strain).map_err(bad)?;
        write_field(ctx, &field)?;
        ctx.write_table(
            "degree_series",
            &Table::new()
                .with("axial_strain", Column::F64(ds.strain.clone()))
                .with("fracture_degree", Column::F64(ds.total.clone()))
                .with("fracture_degree_tension", Column::F64(ds.tension.clone()))
                .with("fracture_degree_shear", Column::F64(ds.shear.clone())),
        )?;
        write_broken(ctx, &recorded, state)?;
        Ok(summary(&st, state, max_strain, &reference, section))
    }
}

/// The compression test's reference state (A_t, width, height) and its
/// section; exit 2 when it has no bonds.
fn bonded_reference(c: &InputRef) -> Result<(Reference, Json), StageError> {
    let t: DemTestSummary = c.summary_as()?;
    let reference = Reference {
        total_area: t.reference_area,
        width: t.width,
        height: t.height,
    };
    if reference.total_area.is_nan() || reference.total_area <= 0.0 {
        return Err(StageError::bad(format!(
            "compression test `{}` has no bonds (A_t = 0): fracture statistics need a bonded specimen",
            c.id
        )));
    }
    Ok((reference, t.section))
}

/// Every bond break the compression test recorded, with its contact normal
/// and mode name.
struct RecordedBreaks {
    breaks: Breaks,
    normals: (Vec<f64>, Vec<f64>),
    modes: Vec<String>,
}

/// The compression test's `breaks` output.
fn recorded_breaks(c: &InputRef) -> Result<RecordedBreaks, StageError> {
    let bt = c.table("breaks")?;
    let bp = "breaks.parquet";
    let modes = bt.strs(bp, "mode")?;
    let breaks = Breaks {
        x: bt.f64s(bp, "xc")?,
        y: bt.f64s(bp, "yc")?,
        area: bt.f64s(bp, "area")?,
        mode: modes
            .iter()
            .map(|m| {
                BreakMode::from_name(m).ok_or_else(|| {
                    StageError::bad(format!(
                        "input `compression` ({}): `breaks` column `mode` holds \"{m}\"; expected tension or shear",
                        c.id
                    ))
                })
            })
            .collect::<Result<_, _>>()?,
        strain: bt
            .f64s(bp, "axial_strain")?
            .into_iter()
            .map(f64::abs)
            .collect(),
    };
    let normals = (bt.f64s(bp, "nx")?, bt.f64s(bp, "ny")?);
    Ok(RecordedBreaks {
        breaks,
        normals,
        modes,
    })
}

/// The `field` output: fD and its gradient at every grid node.
fn write_field(ctx: &StageContext, field: &fracture::FractureField) -> Result<(), StageError> {
    let (mut fx, mut fy) = (Vec::new(), Vec::new());
    for j in 0..=field.ny {
        for i in 0..=field.nx {
            fx.push(field.x[i]);
            fy.push(field.y[j]);
        }
    }
    ctx.write_table(
        "field",
        &Table::new()
            .with("x", Column::F64(fx))
            .with("y", Column::F64(fy))
            .with("fd", Column::F64(field.value.clone()))
            .with("grad_x", Column::F64(field.grad_x.clone()))
            .with("grad_y", Column::F64(field.grad_y.clone())),
    )
}

/// The `broken` output: the breaks up to the state's strain.
fn write_broken(ctx: &StageContext, r: &RecordedBreaks, state: f64) -> Result<(), StageError> {
    let breaks = &r.breaks;
    let keep: Vec<usize> = (0..breaks.len())
        .filter(|&k| breaks.strain[k] <= state)
        .collect();
    let pick = |v: &[f64]| Column::F64(keep.iter().map(|&k| v[k]).collect());
    ctx.write_table(
        "broken",
        &Table::new()
            .with("xc", pick(&breaks.x))
            .with("yc", pick(&breaks.y))
            .with("nx", pick(&r.normals.0))
            .with("ny", pick(&r.normals.1))
            .with("area", pick(&breaks.area))
            .with(
                "mode",
                Column::Str(keep.iter().map(|&k| r.modes[k].clone()).collect()),
            )
            .with("axial_strain", pick(&breaks.strain)),
    )
}

/// The stage's summary: the statistics at the state's strain.
fn summary(
    st: &fracture::FractureStatistics,
    state: f64,
    max_strain: f64,
    reference: &Reference,
    section: Json,
) -> Map<String, Json> {
    let opt = |v: Option<f64>| v.map(Json::from).unwrap_or(Json::Null);
    let mut m = Map::new();
    m.insert("fracture_degree".into(), json!(st.fracture_degree));
    m.insert(
        "fracture_degree_tension".into(),
        json!(st.fracture_degree_tension),
    );
    m.insert(
        "fracture_degree_shear".into(),
        json!(st.fracture_degree_shear),
    );
    m.insert("dd_x".into(), json!(st.dd_x));
    m.insert("dd_y".into(), json!(st.dd_y));
    m.insert("ndd_x".into(), opt(st.ndd_x));
    m.insert("ndd_y".into(), opt(st.ndd_y));
    m.insert("crack_angle_deg".into(), opt(st.crack_angle_deg));
    m.insert("anisotropy".into(), opt(st.anisotropy));
    m.insert("broken".into(), json!(st.broken));
    m.insert("state_strain".into(), json!(state));
    m.insert("max_strain".into(), json!(max_strain));
    m.insert("reference_area".into(), json!(reference.total_area));
    // the test's section, as the test wrote it
    m.insert("section".into(), section);
    m
}
