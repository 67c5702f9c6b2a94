//! Calibration numerics: pure functions the calibration stages drive with
//! their own (expensive, cached) evaluations. No I/O.
//!
//! - [`root`]: safeguarded refinement of a bracketed sign change (bisection,
//!   Illinois), used by the G_f calibration (docs/method.md, section 3.2)
//!   and the model calibration.
//! - [`lab`]: the calibration to a lab sheet: in-plane targets, ensemble
//!   statistics, the strengths' ratio-and-scale split (docs/method.md,
//!   section 4.5).

pub mod lab;
pub mod root;
