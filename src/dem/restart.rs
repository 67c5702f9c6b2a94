//! Shared-prefix restarts of the uniaxial test.
//!
//! Runs that differ only in G_f (or in a later stop: `max_strain`,
//! `max_steps`, `stop_drop`) take the same steps, bit for bit, until the
//! first bond reaches its strength envelope: before that no bond has broken
//! or softened, and G_f is read only then (the softening law's κ_f, the
//! kinetic correction's residual). [`run_to_divergence`] runs a test to
//! that point and returns a [`Checkpoint`], the state at the top of the last
//! measured step before it; [`resume_compression`] builds the run afresh
//! from the specimen and its own parameters (its own G_f), restores the
//! checkpoint's evolving state, and steps on. Its result equals the
//! uninterrupted run's bit for bit (`src/dem/tests.rs` compares them).

use super::compression::{DriverState, UniaxialRun};
use super::engine::PrefixState;
use super::{CompressionParams, CompressionResult, DemError, RunProgress, SeriesRow};
use crate::model::Specimen;
use std::time::Instant;

/// The state of a uniaxial run at the top of step `engine.step`, a
/// multiple of the output interval, with no bond at its envelope yet.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub engine: PrefixState,
    pub driver: DriverState,
    /// The series rows before the checkpoint (steps 0, k, 2k, … < step).
    pub series: Vec<SeriesRow>,
    /// The time step (s) of the run it was taken from: a resumed run must
    /// have the same.
    pub dt: f64,
    pub end: PrefixEnd,
}

/// How the run that took the checkpoint ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrefixEnd {
    /// The first bond reached its strength envelope in this step.
    Onset { step: u64 },
    /// The run stopped (strain or step limit) before any bond did.
    Stopped,
}

/// Run the test until the first bond reaches its strength envelope and
/// return the state at the last series row before it, with the run as far
/// as it went (stop reason `FirstOnset` when a bond got there); `from`, a
/// checkpoint of the same test with weaker bonds, starts it past step 0.
/// Snapshots are refused: a checkpoint does not carry them.
pub fn run_to_divergence(
    spec: &Specimen,
    params: &CompressionParams,
    from: Option<&Checkpoint>,
    progress: &mut dyn FnMut(&RunProgress),
) -> Result<(Checkpoint, CompressionResult), DemError> {
    no_snapshots(params)?;
    let mut run = UniaxialRun::new(spec, params)?;
    // An earlier checkpoint (of weaker bonds) is a prefix of this one.
    if let Some(ck) = from {
        check_fits(&run, params, ck)?;
        run.restore(&ck.engine, &ck.driver, &ck.series)?;
    }
    let mut saved: Option<(PrefixState, DriverState, usize)> = None;
    let start = Instant::now();
    let end = loop {
        if run.at_row_boundary() {
            let s = run.eng.prefix_state().ok_or_else(untouched_lost)?;
            saved = Some((s, run.driver_state(), run.series().len()));
        }
        let going = run.step(progress)?;
        if !run.eng.untouched() {
            run.stop_at_onset();
            break PrefixEnd::Onset {
                step: run.eng.step - 1,
            };
        }
        if !going {
            break PrefixEnd::Stopped;
        }
    };
    let (engine, driver, rows) =
        saved.ok_or_else(|| DemError::Checkpoint("the run ended before its first step".into()))?;
    let ck = Checkpoint {
        engine,
        driver,
        series: run.series()[..rows].to_vec(),
        dt: run.eng.dt,
        end,
    };
    Ok((ck, run.finish(start.elapsed().as_secs_f64(), progress)))
}

/// Continue the test of `params` from `ck`, taken from a run of the same
/// specimen and parameters but for G_f and the stop criteria.
pub fn resume_compression(
    spec: &Specimen,
    params: &CompressionParams,
    ck: &Checkpoint,
    progress: &mut dyn FnMut(&RunProgress),
) -> Result<CompressionResult, DemError> {
    no_snapshots(params)?;
    let mut run = UniaxialRun::new(spec, params)?;
    check_fits(&run, params, ck)?;
    run.restore(&ck.engine, &ck.driver, &ck.series)?;
    let start = Instant::now();
    while run.step(progress)? {}
    Ok(run.finish(start.elapsed().as_secs_f64(), progress))
}

/// Where a uniaxial run starts, and whether it stops at the first onset.
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// From step 0 to the test's own stop.
    Zero,
    /// From a checkpoint to the test's own stop.
    Resume(&'a Checkpoint),
    /// To the first bond's envelope, from step 0 or from a checkpoint of
    /// weaker bonds: a checkpoint run.
    Checkpoint(Option<&'a Checkpoint>),
}

/// The run `start` asks for, and the checkpoint when it is a checkpoint run.
pub fn run_from(
    spec: &Specimen,
    params: &CompressionParams,
    start: Start,
    progress: &mut dyn FnMut(&RunProgress),
) -> Result<(CompressionResult, Option<Checkpoint>), DemError> {
    Ok(match start {
        Start::Zero => (super::run_compression(spec, params, progress)?, None),
        Start::Resume(ck) => (resume_compression(spec, params, ck, progress)?, None),
        Start::Checkpoint(from) => {
            let (ck, r) = run_to_divergence(spec, params, from, progress)?;
            (r, Some(ck))
        }
    })
}

/// Whether `ck` can start this run: same time step, a step at a series row
/// boundary with its rows, before this run's step and strain limits.
fn check_fits(
    run: &UniaxialRun,
    params: &CompressionParams,
    ck: &Checkpoint,
) -> Result<(), DemError> {
    let refuse = |why: String| Err(DemError::Checkpoint(why));
    let step = ck.engine.step;
    if ck.dt.to_bits() != run.eng.dt.to_bits() {
        return refuse(format!(
            "taken with time step {:e} s, this run's is {:e} s",
            ck.dt, run.eng.dt
        ));
    }
    let k = params.output_interval;
    if !step.is_multiple_of(k) || ck.series.len() as u64 != step / k {
        return refuse(format!(
            "step {step} with {} series rows does not fit output_interval {k}",
            ck.series.len()
        ));
    }
    if step >= params.max_steps {
        return refuse(format!(
            "step {step} is not below max_steps {}",
            params.max_steps
        ));
    }
    let strain = ck.driver.displacement / run.height();
    if strain >= params.max_strain {
        return refuse(format!(
            "axial strain {strain:e} is not below max_strain {:e}",
            params.max_strain
        ));
    }
    Ok(())
}

fn no_snapshots(params: &CompressionParams) -> Result<(), DemError> {
    if params.snapshot_strains.is_empty() {
        Ok(())
    } else {
        Err(DemError::InvalidParameter {
            name: "snapshot_strains",
            value: params.snapshot_strains[0],
            reason: "a checkpointed or resumed run takes no snapshots (a checkpoint does not carry them)",
        })
    }
}

fn untouched_lost() -> DemError {
    DemError::Checkpoint("a bond reached its envelope before the checkpoint".into())
}
