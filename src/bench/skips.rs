//! The time each skip saves.

use std::path::Path;

use super::{note, timed, Row};
use crate::dem::{run_compression, ContactSearch, Material};
use crate::elastic::{ElasticParams, Solver};

const PIPELINE: &str = r#"name: skips
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.05, height: 0.05, count: 1500}
  fem:
    uses: fem_reference
    with: {bottom: roller, triangles: 5000}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {bottom: roller}
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.03, height: 0.06, seed: 3}
  compression:
    uses: compression_test
    inputs: {packing: cpack}
    with: {platen_velocity: 0.05}
"#;

fn bpmcal(dir: &Path, args: &[&str]) -> Result<f64, String> {
    super::run_cli(dir, "p.yaml", args).map(|(_, wall)| wall)
}

fn row(case: &str, resolution: &str, time_s: f64, reference: &str, extra: String) -> Row {
    Row {
        stage: "skips".into(),
        case: case.into(),
        resolution: resolution.into(),
        time_s,
        error: None,
        reference: reference.into(),
        note: note(&extra, f64::NAN),
    }
}

pub fn run(_quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let pipe = "5 stages (2 packings, FEM, elastic, compression)";
    // --target: only what `fem` needs, against everything, both cold
    let dir = super::engine::tempfile_dir()?;
    std::fs::write(dir.join("p.yaml"), PIPELINE).map_err(|e| e.to_string())?;
    let target = bpmcal(&dir, &["--target", "elastic"])?;
    std::fs::remove_dir_all(dir.join("store")).map_err(|e| e.to_string())?;
    let cold = bpmcal(&dir, &[])?;
    let cached = bpmcal(&dir, &[])?;
    let _ = std::fs::remove_dir_all(&dir);
    rows.push(row(
        "cached rerun (every instance cached)",
        pipe,
        cached,
        "cold run of the same pipeline (process wall time)",
        format!(
            "cold {cold:.2} s → saves {:.2} s ({:.0}×)",
            cold - cached,
            cold / cached
        ),
    ));
    rows.push(row(
        "`--target elastic`, cold (skips FEM, compression packing and compression)",
        pipe,
        target,
        "cold run of the whole pipeline",
        format!("whole {cold:.2} s → saves {:.2} s", cold - target),
    ));

    // contact search skipped for an unbreakable scene
    let s = super::compression::specimen(0.02, 0.04)?;
    let res = format!("{} particles, {} bonds", s.len(), s.bonds.len());
    let mut times = Vec::new();
    for search in [ContactSearch::Auto, ContactSearch::Always] {
        let mut p = super::compression::params(0.5, 1.0);
        p.engine.material = Material {
            tensile_strength: f64::INFINITY,
            cohesion: f64::INFINITY,
            ..Material::default()
        };
        p.engine.contact.search = search;
        p.max_strain = 3e-4;
        let (r, wall, _) = timed(|| run_compression(&s, &p, &mut |_| {}));
        let r = r.map_err(|e| e.to_string())?;
        times.push((
            wall,
            r.summary.contact_search_ran,
            r.summary.contact_rebuilds,
            r.summary.steps,
            r.summary.youngs_modulus,
        ));
    }
    let (a, b) = (times[0], times[1]);
    rows.push(row(
        "unbreakable compression to strain 3e-4, `ContactSearch::Auto` (search skipped)",
        &res,
        a.0,
        "same run with `ContactSearch::Always`",
        format!(
            "Always {:.2} s ({} rebuilds, search ran: {}) vs Auto (search ran: {}) → saves {:.2} s ({:.2}×); {} steps each; E {:.4} vs {:.4} GPa",
            b.0, b.2, b.1, a.1, b.0 - a.0, b.0 / a.0, a.3, a.4 / 1e9, b.4 / 1e9
        ),
    ));

    // static solve instead of time stepping for a linear scene
    let s = super::elastic::paper_packing(6_000, 2)?;
    let res = format!("{} particles, {} bonds", s.len(), s.bonds.len());
    let (st, t_static, _) = timed(|| crate::elastic::run(&s, &ElasticParams::paper()));
    let st = st.map_err(|e| e.to_string())?;
    let relax = ElasticParams {
        solver: Solver::Relaxation {
            force_tolerance: 1e-6,
            max_steps: 2_000_000,
        },
        ..ElasticParams::paper()
    };
    let (dr, t_relax, _) = timed(|| crate::elastic::run(&s, &relax));
    let extra = match dr {
        Ok(d) => format!(
            "relaxation to force residual 1e-6: {t_relax:.2} s, {} steps, L_p differs by {:.1e} → static saves {:.2} s ({:.0}×)",
            d.steps,
            (d.strain_energy - st.strain_energy).abs() / st.strain_energy,
            t_relax - t_static,
            t_relax / t_static
        ),
        Err(e) => format!("relaxation failed: {e} after {t_relax:.2} s"),
    };
    rows.push(row(
        "linear scene: static solve instead of dynamic relaxation",
        &res,
        t_static,
        "`elastic::run` with `Solver::Relaxation` (force_tolerance 1e-6)",
        extra,
    ));
    Ok(())
}
