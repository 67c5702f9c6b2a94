//! Numerical stability stress tests: every case ends in a correct
//! result or a clear error, never NaN, a hang or a panic. The cases live in
//! `bpmcal::bench::stress` so that `bpmcal bench` lists the same outcomes in
//! bench/REPORT.md (plus the 10⁶-step drift run, too slow for a test).

use bpmcal::bench::stress;

fn check(name: &str, f: fn() -> Result<String, String>) {
    match f() {
        Ok(outcome) => eprintln!("{name}: {outcome}"),
        Err(why) => panic!("{name}: {why}"),
    }
}

#[test]
fn stiffness_contrast_static_matches_clapeyron() {
    check(
        "stiffness contrast (static)",
        stress::stiffness_contrast_static,
    );
}

#[test]
fn stiffness_contrast_dem_detected_or_stable() {
    check("stiffness contrast (DEM)", stress::stiffness_contrast_dem);
}

#[test]
fn polydispersity_ten() {
    check("polydispersity 10", stress::polydispersity_10);
}

#[test]
fn barely_connected_pruned_or_error() {
    check("N_c near 2", stress::barely_connected);
}

#[test]
fn hexagonal_nc_near_six() {
    check("N_c near 6", stress::hex_nc6);
}

#[test]
fn time_step_09_runs_11_refused() {
    check("time step limits", stress::time_step_limits);
}

#[test]
fn undamped_energy_drift_short() {
    check("energy drift 1e5 steps", stress::energy_drift_short);
}

#[test]
fn degenerate_geometry_clear_errors() {
    check("degenerate geometry", stress::degenerate_geometry);
}

/// The bench and the tests share one case list: every listed case is tested.
#[test]
fn case_list_is_covered() {
    assert_eq!(stress::cases(false).len(), 8);
    assert_eq!(stress::cases(true).len(), 9);
}
