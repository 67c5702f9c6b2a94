//! Elastic run: static sparse solve against dynamic relaxation (time to reach
//! energy errors 1e-2, 1e-4, 1e-6) on random packings.

use std::time::Instant;

use super::{note, timed, Row};
use crate::elastic::network::{dot, Dofs, Network, FIXED};
use crate::elastic::{prune, relaxation, static_solve, ElasticParams};
use crate::model::{shear_modulus, Section, Specimen, Stiffness};
use crate::packing::{random, RadiusDistribution, RandomParams, RelaxParams, Size};

/// The paper's case-1 packing: equal disks at φ = 1 in 10 × 10 cm.
pub fn paper_packing(count: usize, seed: u64) -> Result<Specimen, String> {
    random(&RandomParams {
        width: 0.1,
        height: 0.1,
        radii: RadiusDistribution::Constant(1.0),
        size: Size::CountAndFraction {
            count,
            fraction: 1.0,
        },
        seed,
        tol: 0.0,
        relax: RelaxParams::default(),
    })
    .map_err(|e| e.to_string())
}

/// A pruned network with roller bottom and traction top (the elastic stage's
/// default boundary conditions), its DOF map and load vector.
pub struct Problem {
    pub net: Network,
    pub dofs: Dofs,
    pub f: Vec<f64>,
    /// Section thickness t (m): energies are ½ f·u / t (J/m).
    pub t: f64,
}

/// Builds [`Problem`] for `s` with stiffness `stiff` (σ = 1 MPa, E = 30 GPa,
/// ν = 0.3, paper section), pruning floppy parts first.
pub fn problem(s: &Specimen, stiff: Stiffness) -> Result<Problem, String> {
    let n = s.len();
    let pr = prune::prune(n, &s.bonds, &s.bottom);
    let (e, nu, sigma) = (30e9, 0.3, 1e6);
    let g = shear_modulus(e, nu);
    let net = Network::build(s, &pr.bond_kept, |ri, rj| {
        stiff.bond(Section::Paper, e, g, 1.0, ri, rj)
    })
    .map_err(|e| e.to_string())?;
    let kept = &pr.kept;
    let leftmost = (0..n)
        .filter(|&i| kept[i] && s.bottom[i])
        .min_by(|&a, &b| s.x[a].total_cmp(&s.x[b]));
    let mut dof = vec![[FIXED; 3]; n];
    let mut nd = 0u32;
    let mut next = || {
        nd += 1;
        nd - 1
    };
    for i in 0..n {
        if !kept[i] {
            continue;
        }
        if !(s.bottom[i] && Some(i) == leftmost) {
            dof[i][0] = next();
        }
        if !s.bottom[i] {
            dof[i][1] = next();
        }
        dof[i][2] = next();
    }
    let dofs = Dofs {
        map: dof,
        free: nd as usize,
    };
    let t = Section::Paper.thickness(s.mean_radius());
    let top: Vec<usize> = (0..n).filter(|&i| kept[i] && s.top[i]).collect();
    if top.is_empty() {
        return Err("no top particle after pruning".into());
    }
    let sum_d: f64 = top.iter().map(|&i| 2.0 * s.r[i]).sum();
    let mut f = vec![0.0; dofs.free];
    for &i in &top {
        let d = dofs.map[i][1];
        if d != FIXED {
            f[d as usize] -= sigma * s.width * t * 2.0 * s.r[i] / sum_d;
        }
    }
    Ok(Problem { net, dofs, f, t })
}

/// Strain energy of a DOF vector (J/m): Σ bonds ½ kn un² + ½ ks us², / t.
pub fn strain_energy(p: &Problem, u: &[f64]) -> f64 {
    let n = p.net.n;
    let (mut ux, mut uy, mut th) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        let d = p.dofs.map[i];
        let get = |k: usize| if d[k] == FIXED { 0.0 } else { u[d[k] as usize] };
        ux[i] = get(0);
        uy[i] = get(1);
        th[i] = get(2);
    }
    p.net.energy(&ux, &uy, &th) / p.t
}

const TOLS: [f64; 3] = [1e-2, 1e-4, 1e-6];

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    for &(n, max_steps) in &[
        (6_000usize, 200_000usize),
        (50_000, if quick { 60_000 } else { 400_000 }),
    ] {
        let s = paper_packing(n, 1)?;
        let res = format!(
            "{} particles, {} bonds (N_c {:.2})",
            s.len(),
            s.bonds.len(),
            s.coordination_number()
        );
        // the stage's own end-to-end static solve
        let (r, wall, cpu) = timed(|| crate::elastic::run(&s, &ElasticParams::paper()));
        let r = r.map_err(|e| e.to_string())?;
        rows.push(Row {
            stage: "elastic".into(),
            case:
                "static sparse Cholesky, `elastic::run` end to end (prune, assemble, factor, solve)"
                    .into(),
            resolution: res.clone(),
            time_s: wall,
            error: Some((r.strain_energy - r.external_work).abs() / r.strain_energy),
            reference: "Clapeyron: |L_p − ½ f·u| / L_p".into(),
            note: note(
                &format!(
                    "L_p {:.6} J/m, force residual ‖Ku−f‖/‖f‖ {:.1e}",
                    r.strain_energy, r.residual
                ),
                cpu,
            ),
        });
        let p = problem(&s, Stiffness::Eq6)?;
        let (st, wall, cpu) = timed(|| static_solve::solve(&p.net, &p.dofs, &p.f));
        let st = st.map_err(|e| e.to_string())?;
        let l_ref = 0.5 * dot(&p.f, &st.u) / p.t;
        rows.push(Row {
            stage: "elastic".into(),
            case: "static solve alone (`static_solve::solve`)".into(),
            resolution: res.clone(),
            time_s: wall,
            error: Some((strain_energy(&p, &st.u) - l_ref).abs() / l_ref),
            reference: "Clapeyron: |U(u) − ½ f·u| / ½ f·u".into(),
            note: note(
                &format!("residual {:.1e}, {} solves", st.residual, st.solves),
                cpu,
            ),
        });
        // dynamic relaxation: ½ f·u along the path against the static L_p;
        // the time to an error is the time after the last step above it
        let nz: Vec<usize> = (0..p.f.len()).filter(|&g| p.f[g] != 0.0).collect();
        let mut last_above = [0usize; 3];
        let mut times: Vec<f64> = Vec::with_capacity(max_steps);
        let t0 = Instant::now();
        let c0 = super::cpu_seconds();
        let out = relaxation::relax(&p.net, &p.dofs, &p.f, 1e-7, max_steps, |step, u| {
            let w = 0.5 * nz.iter().map(|&g| p.f[g] * u[g]).sum::<f64>() / p.t;
            let err = (w - l_ref).abs() / l_ref;
            for (k, &tol) in TOLS.iter().enumerate() {
                if err > tol {
                    last_above[k] = step;
                }
            }
            times.push(t0.elapsed().as_secs_f64());
        });
        let cpu = super::cpu_seconds() - c0;
        let steps = times.len();
        let (final_res, status) = match &out {
            Ok(o) => (
                o.residual,
                format!(
                    "converged to force residual {:.0e} in {} steps",
                    1e-7, o.steps
                ),
            ),
            Err(e) => (f64::NAN, format!("{e}")),
        };
        for (k, &tol) in TOLS.iter().enumerate() {
            let reached = last_above[k] < steps;
            let at = last_above[k]; // 1-based step of the last violation; the next step is below
            rows.push(Row {
                stage: "elastic".into(),
                case: format!("dynamic relaxation (kinetic damping) to energy error {tol:.0e}"),
                resolution: res.clone(),
                time_s: if reached { times[at.min(steps - 1)] } else { times[steps - 1] },
                error: Some(tol),
                reference: "static-solve L_p (½ f·u along the relaxation path)".into(),
                note: note(
                    &if reached {
                        format!("{} steps; relaxation/static time {:.0}×; run: {status}", at + 1, times[at.min(steps - 1)] / wall)
                    } else {
                        format!("NOT reached within {steps} steps (final residual {final_res:.1e}); run: {status}")
                    },
                    cpu * if reached { times[at.min(steps - 1)] / times[steps - 1] } else { 1.0 },
                ),
            });
        }
    }
    Ok(())
}
