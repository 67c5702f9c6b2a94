//! The bench's post-peak peers (`bpmcal bench --only post-peak`) compare
//! the same model: bpmcal's parameters matched to YADE's JCFpm formulas,
//! written out here from JCFpm's definitions (Ip2_JCFpmMat_JCFpmMat_JCFpmPhys:
//! kn = 2E r_i r_j/(r_i + r_j), ks = 0.3 kn, F_n,max = σ_t π r_min²; sphere
//! mass ρ (4/3) π r³; dt = 0.5 · PWaveTimeStep = 0.5 r_min/√(E/ρ)), and the
//! numbers that say why LAMMPS is not run to post-peak on these packings.
//! With YADE installed (Debian package `yade`) a small specimen runs to
//! post-peak in both codes.

use bpmcal::bench::compression::specimen;
use bpmcal::bench::post_peak_peer::{bonded_overlaps, yade_matched};
use bpmcal::dem::{run_compression, Engine};
use bpmcal::model::Specimen;

const E: f64 = 30e9;
const RHO: f64 = 2500.0;

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

#[test]
fn the_yade_matched_model_has_jcfpms_mean_kn_total_mass_strength_and_time_step() {
    let s = specimen(0.01, 0.02).unwrap();
    let p = yade_matched(&s);
    let e = Engine::new(&s, &p.engine).unwrap();
    let n = s.bonds.len() as f64;
    let yade_kn: f64 = s
        .bonds
        .iter()
        .map(|&[i, j]| {
            let (ri, rj) = (s.r[i as usize], s.r[j as usize]);
            2.0 * E * ri * rj / (ri + rj)
        })
        .sum::<f64>()
        / n;
    let kn: f64 = e.bonds().iter().map(|b| b.kn).sum::<f64>() / n;
    assert!(rel(kn, yade_kn) < 1e-12, "mean kn {kn} against {yade_kn}");
    for b in e.bonds() {
        assert!(rel(b.ks / b.kn, 0.3) < 1e-12);
        let rmin = s.r[b.i as usize].min(s.r[b.j as usize]);
        assert!(rel(b.fn_max, 3e6 * std::f64::consts::PI * rmin * rmin) < 1e-12);
    }
    let yade_mass: f64 =
        s.r.iter()
            .map(|r| RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .sum();
    let mass: f64 = e.mass.iter().sum();
    assert!(
        rel(mass, yade_mass) < 1e-12,
        "mass {mass} against {yade_mass}"
    );
    let r_min = s.r.iter().copied().fold(f64::INFINITY, f64::min);
    let dt = 0.5 * r_min / (E / RHO).sqrt();
    assert!(rel(e.dt, dt) < 1e-15, "dt {} against {dt}", e.dt);
    assert!(e.dt < e.dt_crit, "YADE's dt is stable in bpmcal");
}

#[test]
fn a_bonded_pair_overlapping_by_a_tenth_of_its_radius_is_reported_with_its_contact_kick() {
    // two unit disks 1.9 apart: overlap 0.1 of the mean radius
    let s = Specimen {
        width: 4.0,
        height: 2.0,
        x: vec![1.0, 2.9],
        y: vec![1.0, 1.0],
        r: vec![1.0, 1.0],
        bonds: vec![[0, 1]],
        bottom: vec![false; 2],
        top: vec![false; 2],
    };
    let p = yade_matched(&s);
    let (overlap, kick) = bonded_overlaps(&s, &p);
    assert_eq!(overlap.len(), 1);
    assert!((overlap[0] - 0.1).abs() < 1e-12);
    // eq 1 at α = mean YADE kn / eq-1 kn: kn = 2E·1·1/2 = E; kick E·0.1/(σ_t π)
    let want = E * 0.1 / (3e6 * std::f64::consts::PI);
    assert!(rel(kick, want) < 1e-12, "kick {kick} against {want}");
}

#[test]
fn yade_jcfpm_reaches_bpmcals_peak_on_the_matched_model() {
    let found = std::process::Command::new("yade")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        eprintln!("post_peak_peer: yade not installed (Debian package `yade`); YADE run not done");
        return;
    }
    let s = specimen(0.01, 0.02).unwrap();
    let p = yade_matched(&s);
    let ours = run_compression(&s, &p, &mut |_| {}).unwrap().summary;
    let y = bpmcal::bench::post_peak_peer::yade_topeak(&s, &p, 1).unwrap();
    let peak = y["peak_stress"].as_f64().unwrap();
    eprintln!(
        "{} disks: peak YADE {:.3} MPa after {} steps, bpmcal {:.3} MPa after {}",
        s.len(),
        peak / 1e6,
        y["steps"],
        ours.peak_stress / 1e6,
        ours.steps
    );
    assert_eq!(y["stopped"], true, "YADE met the stop rule");
    assert!(
        rel(peak, ours.peak_stress) < 0.15,
        "peak YADE {peak} Pa against bpmcal {} Pa",
        ours.peak_stress
    );
}
