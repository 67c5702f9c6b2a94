//! Compression test: time-step safety factor and mass scaling → error in
//! Young's modulus and peak stress against the finest run, wall time and
//! bond-steps/s.

use super::{note, skipped, timed, Row};
use crate::dem::{run_compression, CompressionParams, EngineParams, TimeStep};
use crate::model::Specimen;
use crate::packing::{random, RadiusDistribution, RandomParams, RelaxParams, Size};

/// The paper's compression specimen distribution (r uniform 0.228–0.422 mm,
/// φ = 0.895) in a `width` × `height` box (5 × 10 cm: 13 097 disks).
pub fn specimen(width: f64, height: f64) -> Result<Specimen, String> {
    random(&RandomParams {
        width,
        height,
        radii: RadiusDistribution::Uniform {
            r_min: 0.228e-3,
            r_max: 0.422e-3,
        },
        size: Size::Fraction(0.895),
        seed: 3,
        tol: 0.0,
        relax: RelaxParams::default(),
    })
    .map_err(|e| e.to_string())
}

pub fn params(safety: f64, mass_scaling: f64) -> CompressionParams {
    CompressionParams {
        engine: EngineParams {
            time_step: TimeStep {
                safety,
                mass_scaling,
                ..TimeStep::default()
            },
            ..EngineParams::default()
        },
        platen_velocity: 0.05,
        max_strain: 5e-3,
        max_steps: 2_000_000,
        output_interval: 50,
        ..CompressionParams::default()
    }
}

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let (w, h) = if quick { (0.02, 0.04) } else { (0.05, 0.1) };
    let s = specimen(w, h)?;
    let res = format!(
        "{} particles, {} bonds, {:.0} × {:.0} mm",
        s.len(),
        s.bonds.len(),
        w * 1e3,
        h * 1e3
    );
    // finest first: it is the reference
    let cases = [
        (0.2, 1.0),
        (0.5, 1.0),
        (0.9, 1.0),
        (0.5, 10.0),
        (0.5, 100.0),
    ];
    let mut reference: Option<(f64, f64)> = None;
    for (safety, ms) in cases {
        let p = params(safety, ms);
        let (r, wall, cpu) = timed(|| run_compression(&s, &p, &mut |_| {}));
        let r = r.map_err(|e| format!("compression safety {safety} mass {ms}: {e}"))?;
        let m = r.summary;
        let (e_ref, s_ref) = *reference.get_or_insert((m.youngs_modulus, m.peak_stress));
        let de = (m.youngs_modulus - e_ref).abs() / e_ref;
        let ds = (m.peak_stress - s_ref).abs() / s_ref;
        rows.push(Row {
            stage: "compression".into(),
            case: format!("safety {safety}, mass scaling {ms}"),
            resolution: res.clone(),
            time_s: wall,
            error: Some(de.max(ds)),
            reference: "finest run (safety 0.2, mass scaling 1): max of E and peak-stress errors".into(),
            note: note(
                &format!(
                    "E {:.3} GPa (err {de:.1e}), peak {:.2} MPa (err {ds:.1e}); {} steps, dt {:.2e} s = {:.2}·dt_crit; {:.1} M bond-steps/s; stop {:?}, {} breaks, ledger closure {:.1e}, loading/transit {:.0}",
                    m.youngs_modulus / 1e9,
                    m.peak_stress / 1e6,
                    m.steps,
                    m.dt,
                    m.dt / m.dt_critical,
                    m.bond_steps_per_s / 1e6,
                    m.stop_reason,
                    m.breaks,
                    m.ledger_closure,
                    m.loading_over_transit
                ),
                cpu,
            ),
        });
    }
    // one thread against two
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| e.to_string())?;
    let p = params(0.5, 1.0);
    let (r, wall, cpu) = pool.install(|| timed(|| run_compression(&s, &p, &mut |_| {})));
    let m = r.map_err(|e| e.to_string())?.summary;
    rows.push(Row {
        stage: "compression".into(),
        case: "safety 0.5, mass scaling 1, ONE thread".into(),
        resolution: res.clone(),
        time_s: wall,
        error: None,
        reference: "throughput row (same run as above, 1 rayon thread)".into(),
        note: format!(
            "{:.1} M bond-steps/s on 1 thread ({} threads in summary); {} steps; CPU {cpu:.2} s; load {}",
            m.bond_steps_per_s / 1e6,
            m.threads,
            m.steps,
            super::loadavg()
        ),
    });
    let yade = std::process::Command::new("yade")
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if yade {
        rows.push(skipped(
            "compression",
            "peer: YADE JCFpm bonded compression",
            "yade is installed but the peer script is not written yet",
        ));
    } else {
        rows.push(skipped(
            "compression",
            "peer: YADE JCFpm bonded compression",
            "yade not installed",
        ));
    }
    Ok(())
}
