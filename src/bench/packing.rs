//! Packing: particle count → wall time and peak memory, default and fast
//! relaxation.

use super::{note, peak_rss_mb, reset_peak_rss, timed, Row};
use crate::packing::{random_with_report, RadiusDistribution, RandomParams, RelaxParams, Size};

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let mut ns = vec![2_000usize, 6_000, 13_097, 50_000];
    if !quick {
        ns.push(200_000);
        ns.push(1_000_000);
    }
    for &n in &ns {
        for (name, relax) in [
            ("default (force_tol 1e-3)", RelaxParams::default()),
            ("fast (force_tol 1e-2)", RelaxParams::fast()),
        ] {
            // equal disks at φ = 1 (paper case 1); the box grows with N at
            // the paper's disk size (50 000 in 10 × 10 cm)
            let side = 0.1 * (n as f64 / 50_000.0).sqrt();
            let p = RandomParams {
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
            rows.push(Row {
                stage: "packing".into(),
                case: format!("random, equal disks φ = 1, {name}"),
                resolution: format!("{} particles, {} bonds", s.len(), s.bonds.len()),
                time_s: wall,
                error: Some((phi - 1.0).abs()),
                reference: "target φ = 1 (|φ − 1|); N_c in note".into(),
                note: note(
                    &format!(
                        "N_c {:.3}, {} FIRE iterations{}, {mem}",
                        s.coordination_number(),
                        rep.iterations,
                        if rep.converged {
                            ""
                        } else {
                            " (NOT converged)"
                        }
                    ),
                    cpu,
                ),
            });
            drop(s);
        }
    }
    Ok(())
}
