//! Calibration numerics: pure functions the calibration stages drive with
//! their own (expensive, cached) evaluations. No I/O.
//!
//! - [`root`]: safeguarded refinement of a bracketed sign change (bisection,
//!   Illinois), used by the G_f calibration (docs/method.md, section 3.2).

pub mod root;
