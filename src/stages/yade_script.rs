//! A bonded packing as a YADE script (`bpmcal export --format yade-script`):
//! the disks as spheres in the plane z = 0 and every bond as a cohesive
//! interaction carrying bpmcal's own normal and shear stiffness.
//!
//! Units: bpmcal's k_n, k_s (N/m) are the bond's stiffness in the section
//! model (thickness t included), so a bond opened by u carries k_n·u in both
//! codes. YADE's `Ip2_CohFrictMat_CohFrictMat_CohFrictPhys` would compute
//! its own stiffnesses from the material's `young` and `poisson`; the script
//! creates each interaction with `utils.createInteraction` and then sets
//! `phys.kn` to bpmcal's k_n and `phys.ks` to k_s·d/(r_i + r_j), which makes
//! YADE's shear force bpmcal's k_s u_s (see `shear_arm_ratio`; Ip2 does not
//! run again on an existing interaction), and its reference penetration `unp` to the
//! initial one, so that a bond with a gap or an overlap is force-free at its
//! initial length as in bpmcal (YADE's cohesive law otherwise measures from
//! touching). The detection factor is the largest d/(r_i + r_j) of the
//! bonds, so YADE computes the geometry of every bond. The bonds are unbreakable (adhesion 1e300 N):
//! YADE's failure rule is not bpmcal's (docs/method.md, section 2.2), so
//! strengths are left to the user. Numbers are written in Rust's shortest
//! round-trip form, which Python parses to the same doubles.

/// One bond: the two disks (0-based rows of the particle table) and its
/// stiffnesses (N/m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YadeBond {
    pub i: u32,
    pub j: u32,
    pub kn: f64,
    pub ks: f64,
}

/// Where the two tables came from (their `bpmcal.key`s), for the header.
#[derive(Debug, Clone, Copy, Default)]
pub struct ScriptProvenance<'a> {
    pub packing_key: Option<&'a str>,
    pub stiffness_key: Option<&'a str>,
}

/// The script; an error names the first bond that points past the disks or
/// has a stiffness that is not a finite number ≥ 0.
pub fn yade_script(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    bonds: &[YadeBond],
    prov: ScriptProvenance,
) -> Result<String, String> {
    let n = x.len();
    for (k, b) in bonds.iter().enumerate() {
        if b.i as usize >= n || b.j as usize >= n || b.i == b.j {
            return Err(format!(
                "bond row {k}: disks {} and {} (the particle table has {n})",
                b.i, b.j
            ));
        }
        if !(b.kn.is_finite() && b.ks.is_finite() && b.kn >= 0.0 && b.ks >= 0.0) {
            return Err(format!(
                "bond row {k}: kn = {}, ks = {} (finite, ≥ 0 N/m expected)",
                b.kn, b.ks
            ));
        }
    }
    let mut s = String::with_capacity(64 * (n + bonds.len()) + 2048);
    s.push_str(&header(n, bonds.len(), prov));
    s.push_str("DISKS = [  # x, y, r (m)\n");
    for p in 0..n {
        s.push_str(&format!("    ({:?}, {:?}, {:?}),\n", x[p], y[p], r[p]));
    }
    s.push_str("]\nBONDS = [  # i, j (rows of DISKS), kn, ks · d/(r_i + r_j) (N/m)\n");
    for b in bonds {
        s.push_str(&format!(
            "    ({}, {}, {:?}, {:?}),\n",
            b.i,
            b.j,
            b.kn,
            b.ks * shear_arm_ratio(x, y, r, b)
        ));
    }
    s.push_str("]\n");
    // every bond within the detection distance: d ≤ DETECTION·(r_i + r_j)
    let detection = bonds
        .iter()
        .map(|b| shear_arm_ratio(x, y, r, b))
        .fold(1.0f64, f64::max)
        * (1.0 + 1e-9);
    s.push_str(&format!("DETECTION = {detection:?}\n"));
    s.push_str(BODY);
    Ok(s)
}

/// d/(r_i + r_j) of a bond. YADE's sphere–sphere geometry (with its
/// default `avoidGranularRatcheting`) measures the shear displacement as
/// α (v_j − v_i)·t dt − r_i ω_i − r_j ω_j with α = (r_i + r_j)/d, which is α
/// times bpmcal's u_s = t·Δu − ℓ_i θ_i − ℓ_j θ_j (ℓ_i = d r_i/(r_i + r_j),
/// docs/method.md, section 1.1); a YADE shear stiffness of k_s d/(r_i + r_j)
/// therefore gives bpmcal's shear force k_s u_s.
fn shear_arm_ratio(x: &[f64], y: &[f64], r: &[f64], b: &YadeBond) -> f64 {
    let (i, j) = (b.i as usize, b.j as usize);
    (x[j] - x[i]).hypot(y[j] - y[i]) / (r[i] + r[j])
}

fn header(disks: usize, bonds: usize, prov: ScriptProvenance) -> String {
    format!(
        "# A bonded packing written by bpmcal {} for YADE (tested with 2023.02a):\n\
         # {disks} disks as spheres in the plane z = 0, {bonds} bonds as cohesive\n\
         # interactions with bpmcal's kn and ks (N/m, the section's stiffness: a\n\
         # bond opened by u carries kn·u in both codes; ks is scaled by d/(r_i + r_j)\n\
         # because YADE's shear displacement is (r_i + r_j)/d times bpmcal's). The bonds do not break here\n\
         # (adhesion 1e300 N): YADE's failure rule is not bpmcal's, set strengths\n\
         # yourself. Masses are YADE's (4/3 π r³ ρ, ρ = the material's density;\n\
         # bpmcal's DEM uses ρ π r² t); the time step comes from the bond\n\
         # stiffnesses (GlobalStiffnessTimeStepper). Add loading engines, then O.run().\n\
         # packing: bpmcal.key = {}\n\
         # stiffnesses: bpmcal.key = {}\n\
         # run: yade -n -x THIS_FILE\n",
        env!("CARGO_PKG_VERSION"),
        prov.packing_key.unwrap_or("unknown"),
        prov.stiffness_key.unwrap_or("unknown"),
    )
}

const BODY: &str = r#"
from yade import utils

O.materials.append(CohFrictMat(young=1.0, poisson=1.0, frictionAngle=0.0,
                               isCohesive=True, normalCohesion=1e300,
                               shearCohesion=1e300, momentRotationLaw=False,
                               label="bpmcal"))
ids = [O.bodies.append(sphere((x, y, 0.0), r, material="bpmcal")) for x, y, r in DISKS]
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=DETECTION)]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(interactionDetectionFactor=DETECTION)],
                    [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=False)],
                    [Law2_ScGeom6D_CohFrictPhys_CohesionMoment()]),
    GlobalStiffnessTimeStepper(active=True, timeStepUpdateInterval=100,
                               timestepSafetyCoefficient=0.8),
    NewtonIntegrator(damping=0.7),
]
for i, j, kn, ks in BONDS:
    bond = utils.createInteraction(ids[i], ids[j])
    bond.phys.kn = kn
    bond.phys.ks = ks
    bond.phys.cohesionBroken = False
    bond.phys.normalAdhesion = 1e300
    bond.phys.shearAdhesion = 1e300
    # force-free at its initial length, as bpmcal's bonds (a bond with a
    # gap or an overlap is not pulled to touching)
    bond.phys.unp = bond.geom.penetrationDepth
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bond_past_the_disks_or_with_a_nan_stiffness_is_refused_by_row() {
        let (x, y, r) = (vec![0.0, 2e-3], vec![0.0, 0.0], vec![1e-3, 1e-3]);
        let b = |i, j, kn| YadeBond { i, j, kn, ks: 1.0 };
        let p = ScriptProvenance::default();
        let e = yade_script(&x, &y, &r, &[b(0, 1, 1.0), b(0, 2, 1.0)], p).unwrap_err();
        assert!(e.starts_with("bond row 1: disks 0 and 2"), "{e}");
        let e = yade_script(&x, &y, &r, &[b(0, 1, f64::NAN)], p).unwrap_err();
        assert!(e.starts_with("bond row 0: kn = NaN"), "{e}");
        let s = yade_script(&x, &y, &r, &[b(0, 1, 0.1 + 0.2)], p).unwrap();
        // shortest round-trip digits: Python reads the same double
        // (the disks touch: d/(r_i + r_j) = 1 leaves ks as it is)
        assert!(s.contains("(0, 1, 0.30000000000000004, 1.0),"), "{s}");
        assert!(s.contains("(0.002, 0.0, 0.001),"), "{s}");
    }
}
