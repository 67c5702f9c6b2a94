//! Bounded random-mutation fuzzing of pipeline YAML, `--set` overrides and
//! imported packing files through the real CLI (`bpmcal::bench::fuzz`, also
//! the `fuzz` group of `bpmcal bench`): every input either runs (exit 0) or
//! is refused with exit 2 and a message; never a panic, an abort or a hang.
//! Deterministic (fixed seeds); `BPMCAL_FUZZ_CASES` scales the number of
//! inputs (default 400 YAML, 100 `--set`, 150 packing files).

mod common;
use common::*;

use std::time::Duration;

use bpmcal::bench::fuzz::{base_count, run_kind, Kind, Report};

fn fuzz(kind: Kind) -> Report {
    let r = run_kind(
        &bin(),
        kind,
        kind.count(base_count()),
        kind.seed(),
        Duration::from_secs(30),
    );
    eprintln!("{}", r.line());
    assert_eq!(r.inputs, kind.count(base_count()));
    assert_eq!(r.valid + r.refused + r.failures.len(), r.inputs);
    if let Some(f) = r.failures.first() {
        panic!(
            "{} of {} inputs failed; the first: {}\non input:\n{}",
            r.failures.len(),
            r.inputs,
            f.what,
            f.input
        );
    }
    r
}

#[test]
fn mutated_pipelines_are_run_or_refused_with_exit_2_never_a_panic_or_hang() {
    let r = fuzz(Kind::Pipelines);
    assert!(
        r.refused > r.inputs / 10 && r.valid > 0,
        "the mutations exercise both outcomes: {}",
        r.line()
    );
}

#[test]
fn random_set_overrides_are_applied_or_refused_with_exit_2() {
    let r = fuzz(Kind::Overrides);
    assert!(r.refused > 0 && r.valid > 0, "both outcomes: {}", r.line());
}

#[test]
fn mutated_packing_files_are_imported_or_refused_with_exit_2() {
    let r = fuzz(Kind::PackingFiles);
    assert!(r.refused > 0 && r.valid > 0, "both outcomes: {}", r.line());
}
