//! Shared-prefix restarts as artifacts: a uniaxial test with
//! `checkpoint: true` runs to the first bond's strength envelope and writes
//! the state at the last series row before it ([`dem::Checkpoint`]) as four
//! tables; a test given that instance as its `checkpoint` input resumes
//! from it. The resumed run's artifacts are byte-identical to an
//! uninterrupted run's (`tests/restarts.rs`).
//!
//! What may differ between the two runs: `fracture_energy` (not read before
//! any bond reaches its envelope), the later stops `max_strain`, `max_steps`
//! and `stop_drop` (the checkpoint must lie before the run's limits), and
//! `tensile_strength` and `cohesion` when they are at least the
//! checkpoint's: no bond reached the checkpoint's envelope before it, so
//! none reached the wider one (the strengths are only compared against,
//! never used in a force). Everything else, the inputs included, must be
//! the same; a checkpoint that does not fit is a bad-input error naming
//! the parameter.

use serde_json::{json, Value as Json};

use crate::artifact::{Column, Table};
use crate::dem::{self, Checkpoint, DriverState, Ledger, PrefixEnd, PrefixState, SeriesRow};
use crate::pipeline::stage::{InputRef, StageContext, StageError};

/// Parameters a resumed run may set apart from its checkpoint's.
const FREE_PARAMS: [&str; 5] = [
    "fracture_energy",
    "checkpoint",
    "max_strain",
    "max_steps",
    "stop_drop",
];

/// Strengths (Pa) a resumed run may raise above its checkpoint's.
const AT_LEAST_PARAMS: [&str; 2] = ["tensile_strength", "cohesion"];

/// The outputs of a checkpoint run beyond the test's own.
pub const OUTPUTS: [&str; 4] = [
    "checkpoint_state",
    "checkpoint_contacts",
    "checkpoint_scalars",
    "checkpoint_series",
];

/// Write `ck` as the four checkpoint tables.
pub fn write(ctx: &StageContext, ck: &Checkpoint) -> Result<(), StageError> {
    let s = &ck.engine;
    let dof = |v: &[[f64; 3]], k: usize| Column::F64(v.iter().map(|x| x[k]).collect());
    ctx.write_table(
        "checkpoint_state",
        &Table::new()
            .with("ux", dof(&s.u, 0))
            .with("uy", dof(&s.u, 1))
            .with("theta", dof(&s.u, 2))
            .with("vx", dof(&s.v, 0))
            .with("vy", dof(&s.v, 1))
            .with("omega", dof(&s.v, 2)),
    )?;
    let c = &s.contacts;
    let cf = |f: &dyn Fn(&dem::Contact) -> f64| Column::F64(c.iter().map(f).collect());
    ctx.write_table(
        "checkpoint_contacts",
        &Table::new()
            .with("i", Column::U32(c.iter().map(|x| x.i).collect()))
            .with("j", Column::U32(c.iter().map(|x| x.j).collect()))
            .with("d_ref", cf(&|x| x.d_ref))
            .with("kn", cf(&|x| x.kn))
            .with("ks", cf(&|x| x.ks))
            .with("fs", cf(&|x| x.fs)),
    )?;
    let (names, values): (Vec<String>, Vec<f64>) = scalars(ck)
        .into_iter()
        .map(|(n, v)| (n.to_string(), v))
        .unzip();
    ctx.write_table(
        "checkpoint_scalars",
        &Table::new()
            .with("name", Column::Str(names))
            .with("value", Column::F64(values)),
    )?;
    write_series(ctx, &ck.series)
}

/// The checkpoint's scalars by name: the engine's clock, contact-search
/// bound and ledger accumulators (J, whole thickness), the last ledger
/// (J/m), the driver's state and the time step.
fn scalars(ck: &Checkpoint) -> Vec<(&'static str, f64)> {
    let (s, d) = (&ck.engine, &ck.driver);
    let mut v = vec![
        ("step", s.step as f64),
        ("time", s.time),
        ("rebuilds", s.rebuilds as f64),
        ("bond_steps", s.bond_steps as f64),
        ("disp_bound", s.disp_bound),
        ("pending_damping", s.pending[0]),
        ("pending_external_work", s.pending[1]),
        ("external_work", s.external_work),
        ("damping", s.damping),
        ("friction", s.friction),
        ("group_fy_0", s.group_fy[0]),
        ("group_fy_1", s.group_fy[1]),
        ("group_fy_2", s.group_fy[2]),
        ("displacement", d.displacement),
        ("peak", d.peak),
        ("peak_strain", d.peak_strain),
        ("peak_time", d.peak_time),
        ("closure_max", d.closure_max),
        ("dt", ck.dt),
    ];
    if let Some(i) = s.initial {
        v.push(("initial", i));
    }
    if let PrefixEnd::Onset { step } = ck.end {
        v.push(("onset_step", step as f64));
    }
    for (n, x) in ledger_fields(&s.ledger) {
        v.push((n, x));
    }
    v
}

/// A ledger's fields by name (`ledger_` + the field).
fn ledger_fields(l: &Ledger) -> [(&'static str, f64); 13] {
    [
        ("ledger_initial", l.initial),
        ("ledger_external_work", l.external_work),
        ("ledger_elastic_bonds", l.elastic_bonds),
        ("ledger_elastic_contacts", l.elastic_contacts),
        ("ledger_kinetic", l.kinetic),
        ("ledger_kinetic_mid", l.kinetic_mid),
        ("ledger_damping", l.damping),
        ("ledger_fracture_released", l.fracture_released),
        ("ledger_fracture_correction", l.fracture_correction),
        ("ledger_fracture_softening", l.fracture_softening),
        ("ledger_friction", l.friction),
        ("ledger_unpaid_debt", l.unpaid_debt),
        ("ledger_closure", l.closure),
    ]
}

/// A ledger from its named fields.
fn ledger_from(get: &dyn Fn(&str) -> Result<f64, StageError>) -> Result<Ledger, StageError> {
    Ok(Ledger {
        initial: get("ledger_initial")?,
        external_work: get("ledger_external_work")?,
        elastic_bonds: get("ledger_elastic_bonds")?,
        elastic_contacts: get("ledger_elastic_contacts")?,
        kinetic: get("ledger_kinetic")?,
        kinetic_mid: get("ledger_kinetic_mid")?,
        damping: get("ledger_damping")?,
        fracture_released: get("ledger_fracture_released")?,
        fracture_correction: get("ledger_fracture_correction")?,
        fracture_softening: get("ledger_fracture_softening")?,
        friction: get("ledger_friction")?,
        unpaid_debt: get("ledger_unpaid_debt")?,
        closure: get("ledger_closure")?,
    })
}

/// The series rows before the checkpoint, every field (the test's own
/// `series` output combines the ledger's).
fn write_series(ctx: &StageContext, rows: &[SeriesRow]) -> Result<(), StageError> {
    let col = |f: &dyn Fn(&SeriesRow) -> f64| Column::F64(rows.iter().map(f).collect());
    let mut t = Table::new()
        .with(
            "step",
            Column::I64(rows.iter().map(|r| r.step as i64).collect()),
        )
        .with("time", col(&|r| r.time))
        .with("axial_strain", col(&|r| r.axial_strain))
        .with("axial_stress", col(&|r| r.axial_stress))
        .with("d_total", col(&|r| r.d_total))
        .with("d_tension", col(&|r| r.d_tension))
        .with("d_shear", col(&|r| r.d_shear))
        .with("lateral_strain", col(&|r| r.lateral_strain))
        .with("platen_displacement", col(&|r| r.platen_displacement))
        .with("boundary_force", col(&|r| r.boundary_force));
    for k in 0..13 {
        let name = ledger_fields(&Ledger::default())[k].0;
        t.push(name, col(&|r| ledger_fields(&r.ledger)[k].1));
    }
    ctx.write_table("checkpoint_series", &t)
}

/// The checkpoint `input` holds, after checking that it fits the run of
/// `ctx` (same parameters but the free ones, same inputs).
pub fn read(ctx: &StageContext, input: &InputRef) -> Result<Checkpoint, StageError> {
    check_params(ctx, input)?;
    check_inputs(ctx, input)?;
    let path = |n: &str| format!("input `checkpoint` ({}), output `{n}`", input.id);
    let st = input.table("checkpoint_state")?;
    let p = path("checkpoint_state");
    let cols: Vec<Vec<f64>> = ["ux", "uy", "theta", "vx", "vy", "omega"]
        .iter()
        .map(|c| st.f64s(&p, c))
        .collect::<Result<_, _>>()?;
    let row3 = |a: usize| -> Vec<[f64; 3]> {
        (0..st.rows())
            .map(|r| [cols[a][r], cols[a + 1][r], cols[a + 2][r]])
            .collect()
    };
    let (u, v) = (row3(0), row3(3));
    let ct = input.table("checkpoint_contacts")?;
    let p = path("checkpoint_contacts");
    let (ci, cj) = (ct.u32s(&p, "i")?, ct.u32s(&p, "j")?);
    let cf: Vec<Vec<f64>> = ["d_ref", "kn", "ks", "fs"]
        .iter()
        .map(|c| ct.f64s(&p, c))
        .collect::<Result<_, _>>()?;
    let contacts = (0..ct.rows())
        .map(|r| dem::Contact {
            i: ci[r],
            j: cj[r],
            d_ref: cf[0][r],
            kn: cf[1][r],
            ks: cf[2][r],
            fs: cf[3][r],
        })
        .collect();
    let sc = input.table("checkpoint_scalars")?;
    let p = path("checkpoint_scalars");
    let named: std::collections::BTreeMap<String, f64> = sc
        .strs(&p, "name")?
        .into_iter()
        .zip(sc.f64s(&p, "value")?)
        .collect();
    let opt = |n: &str| named.get(n).copied();
    let get = |n: &str| opt(n).ok_or_else(|| StageError::bad(format!("{p}: no scalar `{n}`")));
    let engine = PrefixState {
        u,
        v,
        contacts,
        step: get("step")? as u64,
        time: get("time")?,
        rebuilds: get("rebuilds")? as usize,
        bond_steps: get("bond_steps")? as u64,
        disp_bound: get("disp_bound")?,
        initial: opt("initial"),
        pending: [get("pending_damping")?, get("pending_external_work")?],
        external_work: get("external_work")?,
        damping: get("damping")?,
        friction: get("friction")?,
        group_fy: [get("group_fy_0")?, get("group_fy_1")?, get("group_fy_2")?],
        ledger: ledger_from(&get)?,
    };
    let driver = DriverState {
        displacement: get("displacement")?,
        peak: get("peak")?,
        peak_strain: get("peak_strain")?,
        peak_time: get("peak_time")?,
        closure_max: get("closure_max")?,
    };
    Ok(Checkpoint {
        engine,
        driver,
        series: read_series(input)?,
        dt: get("dt")?,
        end: match opt("onset_step") {
            Some(s) => PrefixEnd::Onset { step: s as u64 },
            None => PrefixEnd::Stopped,
        },
    })
}

fn read_series(input: &InputRef) -> Result<Vec<SeriesRow>, StageError> {
    let t = input.table("checkpoint_series")?;
    let p = format!(
        "input `checkpoint` ({}), output `checkpoint_series`",
        input.id
    );
    let c = |n: &str| t.f64s(&p, n);
    let step = c("step")?;
    let f: Vec<Vec<f64>> = [
        "time",
        "axial_strain",
        "axial_stress",
        "d_total",
        "d_tension",
        "d_shear",
        "lateral_strain",
        "platen_displacement",
        "boundary_force",
    ]
    .iter()
    .map(|n| c(n))
    .collect::<Result<_, _>>()?;
    let names = ledger_fields(&Ledger::default()).map(|(n, _)| n);
    let lc: Vec<Vec<f64>> = names.iter().map(|n| c(n)).collect::<Result<_, _>>()?;
    (0..t.rows())
        .map(|r| {
            let get = |n: &str| {
                let k = names.iter().position(|x| *x == n).unwrap_or(0);
                Ok(lc[k][r])
            };
            Ok(SeriesRow {
                step: step[r] as u64,
                time: f[0][r],
                axial_strain: f[1][r],
                axial_stress: f[2][r],
                d_total: f[3][r],
                d_tension: f[4][r],
                d_shear: f[5][r],
                lateral_strain: f[6][r],
                platen_displacement: f[7][r],
                boundary_force: f[8][r],
                ledger: ledger_from(&get)?,
            })
        })
        .collect()
}

/// The checkpoint was taken with this run's parameters but the free ones.
fn check_params(ctx: &StageContext, input: &InputRef) -> Result<(), StageError> {
    if input.stage != ctx.stage {
        return Err(StageError::bad(format!(
            "input `checkpoint` ({}) is a {}, this run a {}: a run resumes from its own stage type's checkpoint",
            input.id, input.stage, ctx.stage
        )));
    }
    if input.params.get("checkpoint") != Some(&json!(true)) {
        return Err(StageError::bad(format!(
            "input `checkpoint` ({}) was not run with `checkpoint: true`",
            input.id
        )));
    }
    let keys = ctx.params.keys().chain(input.params.keys());
    for k in keys.filter(|k| !FREE_PARAMS.contains(&k.as_str())) {
        let (mine, theirs) = (ctx.params.get(k), input.params.get(k));
        if AT_LEAST_PARAMS.contains(&k.as_str()) {
            let (a, b) = (mine.and_then(Json::as_f64), theirs.and_then(Json::as_f64));
            if let (Some(a), Some(b)) = (a, b) {
                if a < b {
                    return Err(StageError::bad(format!(
                        "parameter `{k}` = {a:e}: the checkpoint input ({}) was taken at {b:e}; a run resumes only from a checkpoint of strengths at most its own",
                        input.id
                    )));
                }
                continue;
            }
        }
        if mine != theirs {
            return Err(StageError::bad(format!(
                "parameter `{k}` = {}: the checkpoint input ({}) was taken with {}; only {} may differ (and {} rise)",
                mine.map_or("null".into(), Json::to_string),
                input.id,
                theirs.map_or("null".into(), Json::to_string),
                FREE_PARAMS.join(", "),
                AT_LEAST_PARAMS.join(", ")
            )));
        }
    }
    Ok(())
}

/// The checkpoint consumed the instances this run consumes (its own
/// `checkpoint` input aside).
fn check_inputs(ctx: &StageContext, input: &InputRef) -> Result<(), StageError> {
    let mine: std::collections::BTreeMap<&str, Vec<&str>> = ctx
        .inputs
        .iter()
        .filter(|(n, _)| n.as_str() != "checkpoint")
        .map(|(n, v)| (n.as_str(), v.iter().map(|i| i.key.as_str()).collect()))
        .collect();
    let theirs: std::collections::BTreeMap<&str, Vec<&str>> = input
        .input_keys
        .iter()
        .filter(|(n, _)| n.as_str() != "checkpoint")
        .map(|(n, v)| (n.as_str(), v.iter().map(String::as_str).collect()))
        .collect();
    if mine != theirs {
        return Err(StageError::bad(format!(
            "input `checkpoint` ({}) was taken from other inputs ({theirs:?}) than this run's ({mine:?})",
            input.id
        )));
    }
    Ok(())
}
