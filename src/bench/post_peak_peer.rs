//! The peers to post-peak: the whole compression test, from the first step
//! to the stress's fall to half its peak, in bpmcal, YADE 2023.02a (JCFpm)
//! and LAMMPS BPM on the same packing and bonds, with the parameters
//! matched as far as the three models allow ([`yade_matched`]). Where the
//! 2 000-step rows compare the cost of a step with no bond breaking, these
//! compare the time to a result: breaks, new contacts and the step counts
//! each code needs are in them.
//!
//! YADE stops by bpmcal's rule (a bond has broken, the strain is past the
//! strain at peak, the top stress is below 0.5 × peak), checked every 100
//! steps; its platens are bpmcal's platen disks. The peaks agree to a few
//! per cent; the rows quote them beside the times.
//!
//! LAMMPS is not run to post-peak: its contacts have no reference distance,
//! so a broken bond's pair pushes with kn × its overlap at bonding, while
//! bpmcal's and JCFpm's broken pairs push from their bonding distance. The
//! paper's φ = 0.895 packings overlap by several per cent of a radius, so in
//! LAMMPS the first broken bond kicks its neighbours with tens of times a
//! bond's strength and the run diverges (tried: σ_top 171 MPa by step 400
//! where bpmcal has 2.5 MPa). The LAMMPS row says so with the packing's
//! numbers ([`bonded_overlaps`]).

use super::compression::{params, peer_failed, peer_run, PeerRun};
use super::{skipped, Row};
use crate::dem::CompressionParams;
use crate::model::{Section, Specimen, Stiffness};

/// Platen speed of the post-peak rows (m/s): the rate of the YADE study
/// these rows repeat; at 0.05 m/s a one-thread YADE run takes about ten
/// minutes. The loading is then not quasi-static (the peak comes after
/// about nine wave transits), the same in all three codes.
pub const POST_PEAK_VELOCITY: f64 = 0.25;

/// YADE's JCFpm constants of the peer (`yade_peer.py`): E (Pa), ρ (kg/m³),
/// ks/kn (JCFpm's `poisson`).
const YADE_E: f64 = 30e9;
const YADE_DENSITY: f64 = 2500.0;
const YADE_KS_KN: f64 = 0.3;

/// bpmcal's compression parameters for the model YADE's JCFpm builds on `s`:
/// - kn: YADE's is 2E r_i r_j/(r_i + r_j) per bond, eq 1's α E π (r_i + r_j)/4;
///   α makes their means over the bonds equal (the per-bond spread stays);
///   ks/kn = 0.3 as JCFpm's `poisson`;
/// - mass: YADE's spheres weigh ρ (4/3) π r³, bpmcal's disks ρ' π r² t with
///   t = 2 r̄; ρ' makes the total masses equal;
/// - dt: YADE's 0.5 × PWaveTimeStep = 0.5 r_min / √(E/ρ), given explicitly;
/// - strengths σ_t = c = 3 MPa on a_c = π r_min² (JCFpm's cross-section),
///   friction 30°, local damping 0.7, the platen at [`POST_PEAK_VELOCITY`]
///   from step 0, stop at 0.5 × peak.
pub fn yade_matched(s: &Specimen) -> CompressionParams {
    let mut p = params(0.5, 1.0);
    let mat = &mut p.engine.material;
    mat.youngs_modulus = YADE_E;
    mat.stiffness = Stiffness::Eq1;
    mat.section = Section::Paper;
    mat.ks_kn = Some(YADE_KS_KN);
    mat.tensile_strength = 3e6;
    mat.cohesion = 3e6;
    mat.friction_angle_deg = 30.0;
    let (mut kn_yade, mut kn_eq1) = (0.0, 0.0);
    for &[i, j] in &s.bonds {
        let (ri, rj) = (s.r[i as usize], s.r[j as usize]);
        kn_yade += 2.0 * YADE_E * ri * rj / (ri + rj);
        kn_eq1 += YADE_E * std::f64::consts::PI * (ri + rj) / 4.0; // eq 1, α = 1
    }
    mat.alpha = kn_yade / kn_eq1;
    let t = mat.section.thickness(s.mean_radius());
    let (r2, r3) =
        s.r.iter()
            .fold((0.0, 0.0), |(a, b), &r| (a + r * r, b + r * r * r));
    mat.density = YADE_DENSITY * (4.0 / 3.0) * r3 / (r2 * t);
    let r_min = s.r.iter().copied().fold(f64::INFINITY, f64::min);
    p.engine.time_step.dt = Some(0.5 * r_min / (YADE_E / YADE_DENSITY).sqrt());
    p.platen_velocity = POST_PEAK_VELOCITY;
    p.ramp_time = Some(0.0);
    p.stop_drop = 0.5;
    p.max_strain = 0.01;
    p.max_steps = 200_000;
    p.output_interval = 100;
    p
}

/// The group `post-peak` on the compression group's specimen: bpmcal's two
/// threads against one beside the machine's ceiling, then YADE on one and
/// two threads, each beside bpmcal on as many threads, back to back (7–12
/// minutes as fast as YADE runs; one with `quick`), and why LAMMPS is not.
pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    let (s, res) = super::compression::bench_specimen(quick)?;
    let p = yade_matched(&s);
    let case = format!(
        "two cores to post-peak ({POST_PEAK_VELOCITY} m/s, the peers' model): 2 threads against 1, and the machine's ceiling"
    );
    rows.push(super::compression::two_core_ceiling(
        &s,
        &p,
        &case,
        &res,
        super::compression::PEER_REPEATS,
    )?);
    yade_rows(&s, &p, &res, rows);
    rows.push(lammps_row(&s, &p));
    Ok(())
}

fn yade_case(threads: usize) -> String {
    format!("peer to post-peak: YADE JCFpm, {POST_PEAK_VELOCITY} m/s, {threads} thread(s)")
}

/// YADE's run to post-peak in `dir` (made by `yade_dir`).
fn yade_run(
    dir: &std::path::Path,
    s: &Specimen,
    p: &CompressionParams,
    threads: usize,
) -> Result<serde_json::Value, String> {
    let t = p.engine.material.section.thickness(s.mean_radius());
    let o = super::compression::yade_command(threads)
        .arg(p.max_steps.to_string())
        .arg(p.platen_velocity.to_string())
        .arg("topeak")
        .args([s.width, t, s.height].map(|v| format!("{v:.15e}")))
        .current_dir(dir)
        .output()
        .map_err(|e| e.to_string())?;
    super::compression::yade_result(o)
}

/// One YADE run of `p` on `s` to post-peak on `threads` threads in a
/// fresh directory: its RESULT document; `Err` when yade is missing or
/// fails.
pub fn yade_topeak(
    s: &Specimen,
    p: &CompressionParams,
    threads: usize,
) -> Result<serde_json::Value, String> {
    let dir = super::compression::yade_dir(s)?;
    let r = yade_run(&dir, s, p, threads);
    let _ = std::fs::remove_dir_all(&dir);
    r
}

fn yade_rows(s: &Specimen, p: &CompressionParams, res: &str, rows: &mut Vec<Row>) {
    let dir = match super::compression::yade_dir(s) {
        Ok(dir) => dir,
        Err(e) => return rows.push(skipped("compression", &yade_case(1), &e)),
    };
    for threads in [1usize, 2] {
        let steal = super::StealMeter::start();
        let ours = peer_run(s, p, threads);
        let theirs = yade_run(&dir, s, p, threads);
        match (ours, theirs) {
            (Ok(b), Ok(y)) => rows.push(yade_row(&b, &y, threads, res, &steal)),
            (b, y) => rows.push(peer_failed(&yade_case(threads), b.err(), "yade", y.err())),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn yade_row(
    b: &PeerRun,
    y: &serde_json::Value,
    threads: usize,
    res: &str,
    steal: &super::StealMeter,
) -> Row {
    let f = |k: &str| y[k].as_f64().unwrap_or(f64::NAN);
    let m = &b.summary;
    let (yw, ysteps) = (f("wall_s"), f("steps"));
    Row {
        stage: "compression".into(),
        case: yade_case(threads),
        resolution: res.to_string(),
        time_s: yw,
        error: None,
        reference: "the same packing, bonds and platen disks in YADE 2023.02a (JCFpm), mean kn, total mass, dt, strengths, friction and damping matched, each to 0.5 × peak; YADE's loop time".into(),
        note: format!(
            "bpmcal {} for {} steps, YADE {yw:.1} s for {ysteps} steps (stop rule met: {}): bpmcal {:.1}× sooner to the result, {:.1}× per step; peak YADE {:.3} MPa at strain {:.2e}, bpmcal {:.3} MPa at {:.2e} (bpmcal/YADE − 1 = {:+.1} %); breaks at the stop YADE {} tensile + {} shear, bpmcal {} ({:?}); dt {:.3e} s both; {threads} thread(s), steal {:.0} %, load {}",
            b.loop_text(),
            m.steps,
            y["stopped"],
            yw / b.loop_s,
            (yw / ysteps) / (b.loop_s / m.steps as f64),
            f("peak_stress") / 1e6,
            f("peak_strain"),
            m.peak_stress / 1e6,
            m.peak_strain,
            100.0 * (m.peak_stress / f("peak_stress") - 1.0),
            y["tensile_breaks"],
            y["shear_breaks"],
            m.breaks,
            m.stop_reason,
            m.dt,
            100.0 * steal.share(),
            super::loadavg()
        ),
    }
}

/// The LAMMPS rows' case; `steps` 0 before bpmcal's run has counted them.
/// The LAMMPS row: not run, and why, with this packing's numbers (see the
/// module's header).
fn lammps_row(s: &Specimen, p: &CompressionParams) -> Row {
    let (overlap, kick) = bonded_overlaps(s, p);
    let median = overlap.get(overlap.len() / 2).copied().unwrap_or(0.0);
    skipped(
        "compression",
        &format!("peer to post-peak: LAMMPS BPM, {POST_PEAK_VELOCITY} m/s"),
        &format!(
            "not the same model on this packing: its bonded pairs overlap by {:.1} % of their mean radius (median; largest {:.1} %), and a LAMMPS contact has no reference distance, so a broken bond's pair pushes with kn × overlap, median {kick:.0}× the bond's tensile strength (bpmcal and JCFpm push from the bonding distance)",
            100.0 * median,
            100.0 * overlap.last().copied().unwrap_or(0.0)
        ),
    )
}

/// The bonded pairs' overlaps (r_i + r_j − d)/((r_i + r_j)/2), sorted, and
/// the median of the force kn·(r_i + r_j − d) a LAMMPS contact would push
/// with once the bond breaks over the bond's tensile strength σ_t·a_c.
pub fn bonded_overlaps(s: &Specimen, p: &CompressionParams) -> (Vec<f64>, f64) {
    let mat = &p.engine.material;
    let g = mat.shear_modulus();
    let mut overlap = Vec::with_capacity(s.bonds.len());
    let mut kick = Vec::with_capacity(s.bonds.len());
    for &[i, j] in &s.bonds {
        let (i, j) = (i as usize, j as usize);
        let (ri, rj) = (s.r[i], s.r[j]);
        let d = (s.x[j] - s.x[i]).hypot(s.y[j] - s.y[i]);
        let (kn, _) = mat
            .stiffness
            .bond(mat.section, mat.youngs_modulus, g, mat.alpha, ri, rj);
        let strength = mat.tensile_strength * mat.section.contact_area(ri.min(rj));
        overlap.push((ri + rj - d) / (0.5 * (ri + rj)));
        kick.push(kn * (ri + rj - d).max(0.0) / strength);
    }
    overlap.sort_by(f64::total_cmp);
    (overlap, super::median(&kick))
}
