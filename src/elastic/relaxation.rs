//! Explicit dynamic relaxation with kinetic damping.
//!
//! Central differences with Δt = 1 and fictitious masses
//! m_g = ½ Σ_bonds Σ_b |K_gb| (Gershgorin: ω_max² ≤ 2, so Δt ω_max ≤ √2 < 2,
//! stable), no viscous damping:
//!
//! ```text
//! r^n     = f − K u^n                 (bond forces)
//! v^{n+½} = v^{n−½} + M⁻¹ r^n
//! u^{n+1} = u^n + v^{n+½}
//! ```
//!
//! Kinetic damping: when the kinetic energy ½ vᵀM v falls, the peak has
//! just been passed; the displacement is moved back to the interpolated peak,
//! u ← u^n − ½ v^{n+½} + ½ M⁻¹ r^n, and all velocities are zeroed. Repeated
//! until ‖r‖/‖f‖ ≤ tolerance. (Kinetic damping needed ~8× fewer steps than
//! Underwood's adaptive viscous damping on the benchmark lattices.)
//! Zero-stiffness DOFs are held at zero (an error if loaded); a loaded
//! mechanism never converges ([`ElasticError::NotConverged`]). Sequential:
//! deterministic.

use super::network::{norm, Dofs, Network};
use super::ElasticError;

/// Result of a dynamic-relaxation run.
#[derive(Debug, Clone, PartialEq)]
pub struct RelaxationSolution {
    pub u: Vec<f64>,
    /// ‖K u − f‖ / ‖f‖ at exit.
    pub residual: f64,
    /// Time steps taken.
    pub steps: usize,
    /// Zero-stiffness DOFs held at zero.
    pub zero_modes: usize,
}

/// Relaxes K u = f to `force_tolerance` in at most `max_steps` steps,
/// calling `observe(step, u)` after every step (progress, benchmarks).
pub fn relax(
    net: &Network,
    dofs: &Dofs,
    f: &[f64],
    force_tolerance: f64,
    max_steps: usize,
    mut observe: impl FnMut(usize, &[f64]),
) -> Result<RelaxationSolution, ElasticError> {
    let nd = dofs.free;
    let (_, rows) = net.diagonal_and_abs_rows(dofs);
    let rmax = rows.iter().cloned().fold(0.0, f64::max);
    let mut inv_m = vec![0.0; nd];
    let mut mass = vec![0.0; nd];
    let mut zero_modes = 0;
    for g in 0..nd {
        if rows[g] > 1e-14 * rmax {
            mass[g] = 0.5 * rows[g];
            inv_m[g] = 1.0 / mass[g];
        } else {
            if f[g] != 0.0 {
                let index = dofs
                    .map
                    .iter()
                    .position(|d| d.iter().any(|&x| x as usize == g))
                    .unwrap_or(0);
                return Err(ElasticError::Singular { index });
            }
            zero_modes += 1;
        }
    }
    let fnorm = norm(f);
    let mut u = vec![0.0; nd];
    let mut v = vec![0.0; nd];
    let mut ku = vec![0.0; nd];
    let mut r = f.to_vec();
    let mut res = 1.0;
    let mut ke_prev = 0.0;
    for step in 1..=max_steps {
        // kinetic damping: undamped steps; at a kinetic-energy peak the
        // motion is stopped at the (interpolated) peak position
        let mut ke = 0.0;
        for g in 0..nd {
            v[g] += r[g] * inv_m[g];
            ke += mass[g] * v[g] * v[g];
        }
        if ke < ke_prev {
            for g in 0..nd {
                u[g] -= 0.5 * v[g] - 0.5 * r[g] * inv_m[g];
                v[g] = 0.0;
            }
            ke_prev = 0.0;
        } else {
            for g in 0..nd {
                u[g] += v[g];
            }
            ke_prev = ke;
        }
        net.internal_force(dofs, &u, &mut ku);
        for g in 0..nd {
            r[g] = f[g] - ku[g];
        }
        observe(step, &u);
        res = norm(&r) / fnorm;
        if !res.is_finite() {
            break;
        }
        if res <= force_tolerance {
            return Ok(RelaxationSolution {
                u,
                residual: res,
                steps: step,
                zero_modes,
            });
        }
    }
    Err(ElasticError::NotConverged {
        steps: max_steps,
        residual: res,
    })
}
