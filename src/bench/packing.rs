//! Packing: particle count → wall time, peak memory and the error of N_c
//! against a long relaxation of the same packing, for the fast, default and
//! tight relaxation tolerances.

use super::{note, peak_rss_mb, reset_peak_rss, timed, Row};
use crate::packing::{random_with_report, RadiusDistribution, RandomParams, RelaxParams, Size};

/// The reference relaxation: force_tol 1e-4 (3–4× the default's time).
fn tight() -> RelaxParams {
    RelaxParams {
        force_tol: 1e-4,
        ..RelaxParams::default()
    }
}

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let mut ns = vec![2_000usize, 6_000, 13_097, 50_000];
    if !quick {
        ns.push(200_000);
        ns.push(1_000_000);
    }
    for &n in &ns {
        // equal disks at φ = 1 (paper case 1); the box grows with N at
        // the paper's disk size (50 000 in 10 × 10 cm)
        let side = 0.1 * (n as f64 / 50_000.0).sqrt();
        let params = |relax| RandomParams {
            width: side,
            height: side,
            radii: RadiusDistribution::Constant(1.0),
            size: Size::CountAndFraction {
                count: n,
                fraction: 1.0,
            },
            seed: 7,
            tol: 0.0,
            relax,
        };
        // the reference costs ≈ 4 min at 10⁶ disks: measured up to 2·10⁵
        let with_reference = n <= 200_000;
        let mut variants = vec![
            ("fast (force_tol 1e-2)", RelaxParams::fast()),
            ("default (force_tol 1e-3)", RelaxParams::default()),
        ];
        if with_reference {
            variants.push(("tight (force_tol 1e-4, the reference)", tight()));
        }
        let mut measured = Vec::new();
        for (name, relax) in variants {
            let p = params(relax);
            let reset = reset_peak_rss();
            let before = super::rss_mb();
            let (r, wall, cpu) = timed(|| random_with_report(&p));
            let (s, rep) = r.map_err(|e| e.to_string())?;
            let peak = peak_rss_mb();
            let mem = match (peak, reset) {
                (Some(m), true) => format!(
                    "peak RSS {m:.0} MB (VmHWM reset before the run; {:.0} MB already resident)",
                    before.unwrap_or(f64::NAN)
                ),
                (Some(m), false) => format!(
                    "process peak RSS {m:.0} MB (VmHWM could not be reset; {:.0} MB before)",
                    before.unwrap_or(f64::NAN)
                ),
                _ => "peak RSS unavailable".into(),
            };
            let phi = crate::packing::stats::packing_fraction(&s);
            let text = format!(
                "N_c {:.4}, |φ − 1| {:.1e}, {} FIRE iterations, {} list rebuilds{}, {mem}",
                s.coordination_number(),
                (phi - 1.0).abs(),
                rep.iterations,
                rep.rebuilds,
                if rep.converged {
                    ""
                } else {
                    " (NOT converged)"
                }
            );
            measured.push((
                name,
                format!("{} particles, {} bonds", s.len(), s.bonds.len()),
                s.coordination_number(),
                wall,
                cpu,
                text,
            ));
        }
        let reference = with_reference
            .then(|| measured.last().map(|m| m.2))
            .flatten();
        for (name, resolution, nc, wall, cpu, text) in measured {
            rows.push(Row {
                stage: "packing".into(),
                case: format!("random, equal disks φ = 1, {name}"),
                resolution,
                time_s: wall,
                // the reference row itself has no error to plot
                error: reference
                    .filter(|_| !name.starts_with("tight"))
                    .map(|nc_ref| (nc - nc_ref).abs() / nc_ref),
                reference: if reference.is_some() {
                    "|N_c − N_c(tight)| / N_c(tight), same seed; φ is exact by construction".into()
                } else {
                    "none: the tight reference is not run at this size (time in note)".into()
                },
                note: note(&text, cpu),
            });
        }
    }
    Ok(())
}
