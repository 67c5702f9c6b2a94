//! What an elastic run is doing, for a caller that shows progress: the
//! steps of [`super::run_observed`] in order. Pure data; the stage decides
//! how to show it.

/// One step of an elastic run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Removing floppy parts (docs/method.md, section 1.7); `round` counts
    /// the re-solves after a loaded mechanism was cut (0 first).
    Pruning { round: usize },
    /// Building the spring network and the load vector.
    Assembling,
    /// The static solve: ordering, Cholesky factorisation, solve.
    Factorising,
    /// Dynamic relaxation, `step` of at most `max_steps`.
    Relaxing { step: usize, max_steps: usize },
    /// Bond strains, forces and the strain energy.
    PostProcessing,
}

impl Phase {
    /// A short description for a progress line.
    pub fn describe(self) -> String {
        match self {
            Phase::Pruning { round: 0 } => "pruning floppy parts".into(),
            Phase::Pruning { round } => format!("pruning again after mechanism {round}"),
            Phase::Assembling => "assembling the spring network".into(),
            Phase::Factorising => "ordering, factorising and solving (sparse Cholesky)".into(),
            Phase::Relaxing { step, max_steps } => {
                format!("dynamic relaxation, step {step} of at most {max_steps}")
            }
            Phase::PostProcessing => "bond forces and strain energy".into(),
        }
    }

    /// The position of this step among an elastic run's four (relaxation
    /// spans the third).
    pub fn ordinal(self) -> u64 {
        match self {
            Phase::Pruning { .. } => 0,
            Phase::Assembling => 1,
            Phase::Factorising | Phase::Relaxing { .. } => 2,
            Phase::PostProcessing => 3,
        }
    }
}
