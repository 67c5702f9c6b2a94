//! The cost of a model calibration (docs/method.md, section 4.5): the twin
//! of `tests/stages_model_calibration.rs` through the real CLI, cold, then
//! a rerun, then one changed target; DEM runs and wall time per row, the
//! largest target error on the calibration's own packings as the error.
//! Then (not with `--quick`) the direct-tension twin of
//! `scripts/model_twin.py`, embedded and run with python3: its cold
//! calibration's wall time, runs and largest micro-parameter error.

use super::Row;

/// The twin's chosen micro-parameters: α, the stiffness formula's ν, σ_b
/// (Pa), c (Pa).
pub const TWIN_MICRO: (f64, f64, f64, f64) = (1.0, 0.2, 5.0e6, 10.0e6);

/// The lab's packings and the model's (seeds).
pub const LAB_SEEDS: &str = "1, 2, 3, 4, 5, 6";
pub const MODEL_SEEDS: &str = "11, 12, 13, 14, 15, 16";

/// Six 1.5 × 3 cm rectangles (≈ 690 disks) and six 2 cm discs (≈ 445 disks)
/// from `seeds`, named `{prefix}rect` and `{prefix}disc`.
pub fn specimens(seeds: &str, prefix: &str) -> String {
    format!(
        "  {prefix}rect:\n    uses: packing\n    with: {{method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.015, height: 0.03}}\n    sweep: {{seed: [{seeds}]}}\n  {prefix}disc:\n    uses: packing\n    with: {{shape: disc, diameter: 0.02, method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895}}\n    sweep: {{seed: [{seeds}]}}\n"
    )
}

/// A compression test `ucs` on `rect` and a Brazilian test `brazil` on
/// `disc` at 0.01 m/s, with extra `inputs` and `with` entries.
pub fn tests(inputs: &str, with: &str) -> String {
    format!(
        "  ucs:\n    uses: compression_test\n    inputs: {{packing: rect{inputs}}}\n    with: {{platen_velocity: 0.01{with}}}\n  brazil:\n    uses: brazilian_test\n    inputs: {{packing: disc{inputs}}}\n    with: {{platen_velocity: 0.01{with}}}\n"
    )
}

/// The lab pipeline: the chosen micro-parameters on the lab's packings.
pub fn lab_pipeline() -> String {
    let (a, nu, sb, c) = TWIN_MICRO;
    format!(
        "stages:\n{}{}",
        specimens(LAB_SEEDS, ""),
        tests(
            "",
            &format!(", alpha: {a}, nu: {nu}, tensile_strength: {sb:e}, cohesion: {c:e}")
        )
    )
}

/// The calibration on the model's packings to `targets` (E, ν, UCS, σ_t),
/// and its material run on the lab's packings.
pub fn calibration_pipeline(targets: [f64; 4]) -> String {
    let [e, nu, ucs, st] = targets;
    format!(
        "stages:\n{}{}  cal:\n    uses: model_calibration\n    inputs: {{compression: mrect, brazilian: mdisc}}\n    with: {{target_youngs_modulus: {e:e}, target_poisson_ratio: {nu}, target_ucs: {ucs:e}, target_tensile_strength: {st:e}, ucs_tolerance: 0.05, E: 30.0e9, packings: 6, platen_velocity: 0.01}}\n{}",
        specimens(LAB_SEEDS, ""),
        specimens(MODEL_SEEDS, "m"),
        tests(", material: cal", "")
    )
}

/// The ensemble mean of summary `key` over the instances of `stage`.
fn mean(doc: &serde_json::Value, stage: &str, key: &str) -> f64 {
    let v: Vec<f64> = doc["stages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|s| {
            s["instance"]
                .as_str()
                .is_some_and(|i| i.starts_with(&format!("{stage}[")))
        })
        .filter_map(|s| s["summary"][key].as_f64())
        .collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The summary of instance `id`.
fn summary<'a>(doc: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    doc["stages"]
        .as_array()
        .and_then(|a| a.iter().find(|s| s["instance"] == id))
        .map_or(&serde_json::Value::Null, |s| &s["summary"])
}

/// The twin script of README's "Calibrating to a lab sheet" (one
/// definition: the test and this bench run the same file).
const MODEL_TWIN: &str = include_str!("../../scripts/model_twin.py");

fn row(case: &str, time_s: f64, error: Option<f64>, note: String) -> Row {
    Row {
        stage: "calibration".into(),
        case: case.into(),
        resolution: "6 + 6 packings (690-disk rectangles, 445-disk discs)".into(),
        time_s,
        error,
        reference: "the lab ensemble's E, ν, UCS, σ_t (largest relative error, own packings)"
            .into(),
        note,
    }
}

pub fn run_group(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let dir = super::engine::tempfile_dir()?;
    let w = |f: &str, t: &str| std::fs::write(dir.join(f), t).map_err(|e| e.to_string());
    w("lab.yaml", &lab_pipeline())?;
    let (lab, _) = super::run_cli(&dir, "lab.yaml", &[])?;
    let targets = [
        mean(&lab, "ucs", "youngs_modulus"),
        mean(&lab, "ucs", "poisson_ratio"),
        mean(&lab, "ucs", "peak_stress"),
        mean(&lab, "brazil", "tensile_strength_measured"),
    ];
    w("cal.yaml", &calibration_pipeline(targets))?;
    let (doc, cold) = super::run_cli(&dir, "cal.yaml", &["--target", "cal"])?;
    let s = summary(&doc, "cal");
    let worst = ["youngs_modulus", "poisson_ratio", "ucs", "tensile_strength"]
        .iter()
        .filter_map(|k| s[format!("{k}_error")].as_f64())
        .fold(0.0f64, |a, e| a.max(e.abs()));
    let f = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    rows.push(row(
        "twin calibration, cold",
        cold,
        Some(worst),
        format!(
            "converged {}, {} evaluations, {} DEM runs ({} ran), {} static solves; α {:.3}, ν {:.3}, σ_b {:.3} MPa, c {:.2} MPa (chosen 1, 0.2, 5, 10); restarts: {} DEM steps, {} shared through {} checkpoints",
            s["converged"],
            s["evaluations"],
            s["dem_runs"],
            s["dem_runs_ran"],
            s["static_solves"],
            f("alpha"),
            f("nu"),
            f("tensile_strength") / 1e6,
            f("cohesion") / 1e6,
            s["dem_steps"],
            s["restart_steps_saved"],
            s["restart_checkpoints"]
        ),
    ));
    rows.push(without_restarts(&dir, s, cold)?);
    let (_, warm) = super::run_cli(&dir, "cal.yaml", &["--target", "cal"])?;
    rows.push(row(
        "twin calibration, rerun",
        warm,
        None,
        "every instance cached: no DEM run".into(),
    ));
    let set = format!("cal.target_ucs={:e}", 1.02 * targets[2]);
    let (doc, changed) = super::run_cli(&dir, "cal.yaml", &["--target", "cal", "--set", &set])?;
    let s = summary(&doc, "cal");
    rows.push(row(
        "twin calibration, UCS target +2 %",
        changed,
        None,
        format!(
            "{} of {} DEM runs and {} of {} static solves ran (the elastic solves and the strength samples are cached)",
            s["dem_runs_ran"], s["dem_runs"], s["static_solves_ran"], s["static_solves"]
        ),
    ));
    if !quick {
        rows.push(direct_twin(&dir)?);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The same calibration with `restarts: false` (its DEM runs cold: their
/// keys have no checkpoint input), which must find the same material bit
/// for bit in more steps.
fn without_restarts(
    dir: &std::path::Path,
    with: &serde_json::Value,
    with_s: f64,
) -> Result<Row, String> {
    let (doc, cold) = super::run_cli(
        dir,
        "cal.yaml",
        &["--target", "cal", "--set", "cal.restarts=false"],
    )?;
    let s = summary(&doc, "cal");
    for k in ["alpha", "nu", "tensile_strength", "cohesion"] {
        if s[k] != with[k] {
            return Err(format!(
                "restarts changed the calibrated {k}: {} with, {} without",
                with[k], s[k]
            ));
        }
    }
    let steps = |v: &serde_json::Value| v["dem_steps"].as_f64().unwrap_or(f64::NAN);
    Ok(row(
        "twin calibration, cold, restarts: false",
        cold,
        None,
        format!(
            "the same α, ν, σ_b, c bit for bit; {} DEM steps against {} with restarts (restarts run {:.1} % fewer), wall {:.2}× the time with restarts",
            s["dem_steps"],
            with["dem_steps"],
            100.0 * (1.0 - steps(with) / steps(s)),
            cold / with_s
        ),
    ))
}

/// The direct-tension twin (one set of `scripts/model_twin.py`, cold).
fn direct_twin(dir: &std::path::Path) -> Result<Row, String> {
    let script = dir.join("model_twin.py");
    let out = dir.join("twin.json");
    std::fs::write(&script, MODEL_TWIN).map_err(|e| e.to_string())?;
    let o = std::process::Command::new("python3")
        .arg(&script)
        .args(["--sets", "1", "--json"])
        .arg(&out)
        .env("BPMCAL", super::exe()?)
        .env("BPMCAL_STORE", dir.join("twin-store"))
        .output()
        .map_err(|e| format!("python3 {}: {e}", script.display()))?;
    if !o.status.success() {
        return Err(format!(
            "model_twin.py: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    let text = std::fs::read_to_string(&out).map_err(|e| e.to_string())?;
    let doc: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let set = &doc[0];
    let c = &set["calibration"];
    let errors: Vec<(String, f64)> = set["errors"]
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
        .collect();
    let worst = errors.iter().fold(0.0f64, |a, (_, e)| a.max(e.abs()));
    Ok(Row {
        stage: "calibration".into(),
        case: "direct-tension twin, cold (scripts/model_twin.py --sets 1)".into(),
        resolution: "24 strength + 320 elastic packings a side".into(),
        time_s: set["wall_s"]["calibration"].as_f64().unwrap_or(f64::NAN),
        error: Some(worst),
        reference: "the chosen α, ν, σ_b, c (largest relative error)".into(),
        note: format!(
            "converged {}, {} DEM runs, {} static solves; errors {}; the lab's own runs {:.0} s more",
            c["converged"],
            c["dem_runs"],
            c["static_solves"],
            errors
                .iter()
                .map(|(k, e)| format!("{k} {:+.1} %", 100.0 * e))
                .collect::<Vec<_>>()
                .join(", "),
            set["wall_s"]["lab"].as_f64().unwrap_or(f64::NAN)
        ),
    })
}
