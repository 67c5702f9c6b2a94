//! The Brazilian test (docs/method.md, section 4.4) against closed forms:
//! an elastic-brittle hexagonal-lattice disc cracks at its centre when
//! Hondros's centre stress reaches the lattice's bond-level strength, and
//! the ISRM σ_t agrees with it; a random disc through the real CLI cracks
//! along the loaded diameter (the fracture statistics' crack orientation).

mod common;
use common::*;

use bpmcal::dem::{self, BrazilianParams, CompressionParams, EngineParams, Material};
use bpmcal::model::{Section, Stiffness};
use std::f64::consts::PI;

/// A hexagonal lattice of equal disks (radius r, bonds of length d = 2r)
/// under a uniform strain ε with kn = ks = k deforms affinely without
/// rotation, so a bond of direction n carries f = k d ε n and the Love
/// stress over the cell area 2√3 r² per disk is σ = (√3 k / t) ε: the
/// lattice is isotropic with E' = √3 k / t and ν' = 0. At the centre of a
/// Brazilian disc σ_xx = s, so the horizontal bond carries
/// f_n = k d s t / (√3 k) = 2 r t s / √3 and breaks when f_n = σ_b a_c. With
/// the paper section (a_c = π r², t = 2r): s* = (√3 π / 4) σ_b.
#[test]
fn elastic_brittle_lattice_disc_cracks_at_the_centre_at_the_closed_form_stress() {
    let r = 0.5e-3;
    let diameter = 80.0 * r;
    let src = bpmcal::packing::hexagonal(46, 52, r, 0.0).unwrap();
    let c =
        bpmcal::packing::disc::nearest_particle(&src, [0.5 * src.width, 0.5 * src.height]).unwrap();
    let disc = bpmcal::packing::disc::carve_disc(&src, [src.x[c], src.y[c]], diameter).unwrap();
    let t = 2.0 * r;
    let k = 1.7e7; // N/m: E' = √3 k / t ≈ 29 GPa
    let sigma_b = 3.0e6;
    let material = Material {
        youngs_modulus: 3f64.sqrt() * k / t,
        poisson_ratio: 0.0,
        alpha: 1.0,
        stiffness: Stiffness::Explicit { kn: k, ks: k },
        section: Section::Paper,
        tensile_strength: sigma_b,
        // shear never decides: the closed form is the tensile one
        cohesion: 1e3 * sigma_b,
        fracture_energy: None,
        ..Material::default()
    };
    let params = BrazilianParams {
        test: CompressionParams {
            engine: EngineParams {
                material,
                ..EngineParams::default()
            },
            output_interval: 10,
            max_strain: 2e-3,
            ..CompressionParams::default()
        },
        loading_arc_deg: 15.0,
    };
    let out = dem::run_brazilian(&disc, &params, &mut |_| {}).unwrap();
    assert_eq!(out.test.summary.stop_reason, dem::StopReason::CrackSpan);
    let b = out.brazilian;
    let s_star = 3f64.sqrt() * PI / 4.0 * sigma_b;
    let fb = b.first_central_break.expect("the centre cracked");
    let centre = fb.centre_stress / s_star - 1.0;
    let strength = b.tensile_strength * b.centre_factor / s_star - 1.0;
    eprintln!(
        "disks {}, jaws {:?}, first break at ρ/R = {:.3} (load {:.4e} N), first central break at ρ/R = {:.3}: centre stress {:.4e} Pa vs closed form {:.4e} Pa ({:+.2} %); σ_t·h(α) {:.4e} Pa ({:+.2} %); breaks {}",
        disc.len(),
        b.jaw_disks,
        b.first_break.unwrap().radius_ratio,
        b.first_break.unwrap().load,
        fb.radius_ratio,
        fb.centre_stress,
        s_star,
        100.0 * centre,
        b.tensile_strength * b.centre_factor,
        100.0 * strength,
        out.test.breaks.len()
    );
    // The centre's stress when it cracked: the lattice's discreteness and
    // the jaws' rigid (not uniform-pressure) load allow 5 %.
    assert!(
        centre.abs() < 0.05,
        "centre stress off by {:.2} %",
        100.0 * centre
    );
    // The ISRM strength: elastic-brittle, so the crack runs at once and the
    // peak is the centre's cracking load, within 5 %.
    assert!(
        strength.abs() < 0.05,
        "σ_t off by {:.2} %",
        100.0 * strength
    );
    // The crack runs along the loaded diameter.
    let mut breaks = bpmcal::fracture::Breaks::default();
    for e in &out.test.breaks {
        breaks.push(
            e.point[0],
            e.point[1],
            e.contact_area,
            bpmcal::fracture::BreakMode::Tension,
            e.axial_strain,
        );
    }
    let o = bpmcal::fracture::crack_orientation(&breaks)
        .unwrap()
        .unwrap();
    assert!(
        (o.angle_deg - 90.0).abs() < 10.0,
        "crack at {:.1}°",
        o.angle_deg
    );
}

/// A random polydisperse disc through the CLI: packing (shape disc) →
/// brazilian_test → fracture_statistics; the crack runs along the loaded
/// diameter (orientation within 10° of vertical), σ_t is the ISRM formula
/// of the peak load, and a rerun runs nothing.
#[test]
fn random_disc_cracks_along_the_loaded_diameter_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        "stages:\n  disc:\n    uses: packing\n    with: {shape: disc, diameter: 0.04, method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, seed: 3}\n  brazil:\n    uses: brazilian_test\n    inputs: {packing: disc}\n    with: {alpha: 1.0, tensile_strength: 3.0e6, cohesion: 9.0e6}\n  cracks:\n    uses: fracture_statistics\n    inputs: {compression: brazil}\n    with: {state: end}\n",
    );
    let doc = run_json(d, "p.yaml", &[]);
    let sd = &stage(&doc, "disc")["summary"];
    assert_eq!(sd["shape"], "disc");
    let n = sd["particles"].as_u64().unwrap();
    assert!((1200..2200).contains(&n), "{n} disks");
    let phi = sd["packing_fraction"].as_f64().unwrap();
    // Disks lie wholly inside the circle: the rim's gaps cost about
    // 2 r̄/D × 2 of the area (4 % for a 47-grain disc).
    assert!((0.84..0.895).contains(&phi), "disc φ = {phi}");
    let b = stage(&doc, "brazil");
    let f = |k: &str| num(b, k);
    let isrm = 2.0 * f("peak_load") / (PI * 0.04 * f("thickness"));
    assert!((f("tensile_strength_measured") / isrm - 1.0).abs() < 1e-12);
    assert!(f("tensile_strength_measured") > 0.0);
    let angle = num(stage(&doc, "cracks"), "crack_angle_deg");
    eprintln!(
        "{n} disks, φ {phi:.4}, σ_t {:.3} MPa, breaks {} (tension {}), crack at {angle:.1}° (stage: {:.1}°)",
        f("tensile_strength_measured") / 1e6,
        b["summary"]["breaks"],
        b["summary"]["breaks_tension"],
        f("crack_angle_deg")
    );
    assert!((angle - 90.0).abs() < 10.0, "crack at {angle:.1}°");
    assert_eq!(
        count(&run_json(d, "p.yaml", &[]), "ran"),
        0,
        "a rerun ran something"
    );
}

/// A compression-only parameter and a rectangular packing are refused with
/// the key named.
#[test]
fn brazilian_test_refuses_a_notch_and_a_rectangle() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "notch.yaml",
        "stages:\n  disc:\n    uses: packing\n    with: {shape: disc, diameter: 0.02, method: lattice, radius: 0.5e-3}\n  brazil:\n    uses: brazilian_test\n    inputs: {packing: disc}\n    with: {notch_depth: 0.001}\n",
    );
    let o = bpmcal(d, &["run", "notch.yaml"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("notch_depth"), "{}", stderr(&o));
    write(
        d,
        "rect.yaml",
        "stages:\n  box:\n    uses: packing\n    with: {method: lattice, nx: 20, ny: 20, radius: 0.5e-3}\n  brazil:\n    uses: brazilian_test\n    inputs: {packing: box}\n    with: {alpha: 1.0}\n",
    );
    let o = bpmcal(d, &["run", "rect.yaml"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("shape: disc"), "{}", stderr(&o));
}

/// A disc given to a test that loads a rectangle's rows is refused with the
/// right stage named, not a run that fails on missing platens.
#[test]
fn a_disc_is_refused_by_the_compression_test() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "p.yaml",
        "stages:\n  disc:\n    uses: packing\n    with: {shape: disc, diameter: 0.02, method: lattice, radius: 0.5e-3}\n  comp:\n    uses: compression_test\n    inputs: {packing: disc}\n    with: {alpha: 1.0}\n",
    );
    let o = bpmcal(d, &["run", "p.yaml"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("is a disc"), "{}", stderr(&o));
    assert!(stderr(&o).contains("brazilian_test"), "{}", stderr(&o));
}
