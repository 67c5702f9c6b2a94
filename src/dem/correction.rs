//! Fracture-energy correction (eqs 9–11) as docs/method.md, section 2 decides:
//! momentum-conserving rescaling of a group's velocities about its centre of
//! mass, `v' = v_cm + s (v − v_cm)`, `s² = 1 − L_r / K_rel` (eq 11 with the
//! group's relative kinetic energy in place of ½ m_u v_0²).

/// Below `REST_RATIO × |L_r|` of relative kinetic energy a group counts as at
/// rest: a negative residual is then given to the broken pair as opposite
/// momenta along n instead of by rescaling.
pub const REST_RATIO: f64 = 1e-9;

/// Result of one rescaling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectionOutcome {
    /// Group kinetic energy (translational + rotational) before (J, same units as input).
    pub ke_before: f64,
    /// Group kinetic energy after.
    pub ke_after: f64,
    /// Energy removed from the group: ke_before − ke_after (negative = added).
    pub removed: f64,
    /// Part of L_r that could not be taken (L_r > K_rel): the new debt (≥ 0).
    pub debt: f64,
}

/// Rescale the velocities `v[k] = [vx, vy, ω]` of a group of free particles with
/// masses `m` and moments of inertia `inertia` to remove the residual
/// `l_r = E_f − E_el` (eq 10) from its kinetic energy, conserving linear
/// momentum. `pair = Some((a, b, n))`: local indices of the broken pair and the
/// unit normal a→b, used when `l_r < 0` and the group is at rest (impulse
/// `p = √(2|L_r| m_a m_b / (m_a + m_b))`, a along −n, b along +n). Prescribed
/// particles must not be passed in.
pub fn rescale_group(
    m: &[f64],
    inertia: &[f64],
    v: &mut [[f64; 3]],
    l_r: f64,
    pair: Option<(usize, usize, [f64; 2])>,
) -> CorrectionOutcome {
    let ke = |v: &[[f64; 3]]| -> f64 {
        v.iter()
            .zip(m.iter().zip(inertia))
            .map(|(v, (&m, &i))| 0.5 * m * (v[0] * v[0] + v[1] * v[1]) + 0.5 * i * v[2] * v[2])
            .sum()
    };
    let ke_before = ke(v);
    let mt: f64 = m.iter().sum();
    if mt <= 0.0 || v.is_empty() {
        return CorrectionOutcome {
            ke_before,
            ke_after: ke_before,
            removed: 0.0,
            debt: l_r.max(0.0),
        };
    }
    let (mut px, mut py) = (0.0, 0.0);
    for (v, &m) in v.iter().zip(m) {
        px += m * v[0];
        py += m * v[1];
    }
    let (cx, cy) = (px / mt, py / mt);
    let mut k_rel = 0.0;
    for (k, vk) in v.iter().enumerate() {
        let (dx, dy) = (vk[0] - cx, vk[1] - cy);
        k_rel += 0.5 * m[k] * (dx * dx + dy * dy) + 0.5 * inertia[k] * vk[2] * vk[2];
    }
    let mut debt = 0.0;
    let s = if l_r >= 0.0 {
        if l_r <= k_rel {
            if k_rel > 0.0 {
                (1.0 - l_r / k_rel).max(0.0).sqrt()
            } else {
                1.0
            }
        } else {
            debt = l_r - k_rel;
            0.0
        }
    } else if k_rel > REST_RATIO * l_r.abs() {
        (1.0 - l_r / k_rel).sqrt()
    } else {
        // at rest: opposite momenta along n
        if let Some((a, b, n)) = pair {
            let (ma, mb) = (m[a], m[b]);
            let p = (2.0 * l_r.abs() * ma * mb / (ma + mb)).sqrt();
            v[a][0] -= p / ma * n[0];
            v[a][1] -= p / ma * n[1];
            v[b][0] += p / mb * n[0];
            v[b][1] += p / mb * n[1];
        } else {
            debt = 0.0;
        }
        1.0
    };
    if s != 1.0 {
        for vk in v.iter_mut() {
            vk[0] = cx + s * (vk[0] - cx);
            vk[1] = cy + s * (vk[1] - cy);
            vk[2] *= s;
        }
    }
    let ke_after = ke(v);
    CorrectionOutcome {
        ke_before,
        ke_after,
        removed: ke_before - ke_after,
        debt,
    }
}
