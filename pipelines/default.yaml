# The embedded default pipeline: every stage type but tension alone (tension
# is the G_f calibration's model), small enough to finish in about three
# minutes on 2 cores (most of it the G_f twin). `bpmcal run` runs it.
name: default
params:
  E: 30.0e9
  # The calibration's ν is the ν of the tests that use its α: α is an energy
  # ratio for one material (a test with another E, ν, stiffness formula or
  # section than its fit is refused).
  nu: 0.22
  pressure: 1.0e6
stages:
  # Random single-size packings at φ = 1 in the paper's 10 × 10 cm sample,
  # count varied (a small version of the paper's case 1).
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.1, height: 0.1}
    sweep: {count: [2000, 3000, 4000, 6000]}
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 50, ny: 57, radius: 1.0e-3, tol: 1.0e-6}
  fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller, triangles: 20000}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}
  alpha:
    uses: alpha_fit
    inputs: {elastic: elastic, fem: fem}
  # The calibrated stiffness applied to a packing outside the sweep.
  hex_calibrated:
    uses: elastic_run
    inputs: {packing: hex, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller, alpha_law: paper}
  # A small version of the paper's compression specimen (5 × 10 cm,
  # φ = 0.895, radii uniform), loaded quasi-statically to post-peak with
  # calibrated stiffness. Its grading (polydispersity) and N_c lie outside
  # the α law's validated range, so its α is its own exact L_p/L_e under the
  # test's platen (cached dynamic elastic_run and fem_reference instances of
  # this specimen; docs/method.md, section 1.4).
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}
  compression:
    uses: compression_test
    inputs: {packing: cpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", snapshot_strains: [0.0002]}
  fracture:
    uses: fracture_statistics
    inputs: {compression: compression}
    with: {state: end}
  # G_f by inverse analysis (docs/method.md, section 3): direct tension of a
  # notched 5 × 5 cm specimen of fine grains (≈ 3 800 disks) with the
  # softening bond law (G_f in the force law), A_f the mean over six
  # packings (this one and five re-seeded), against data/experiment_curve.csv:
  # synthetic "experiments" made by the same model at G_f* = 20 J/m² on five
  # other packings (seeds 99–95), one curve per specimen as a lab's replicate
  # set (a twin experiment; data/make_experiment_curve.sh regenerates it).
  # One specimen's realisation scatter alone would hold G_f to ≈ 16 %; over
  # five specimens and six packings σ ≈ 10 % is what to expect (README,
  # "Fracture energy").
  tpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.05, height: 0.05, seed: 7}
  gf_model:
    uses: tension_test
    inputs: {packing: tpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", bond_law: softening, fracture_energy: 20.0, platen_velocity: 0.01, notch_depth: 0.01}
  gf:
    uses: gf_calibration
    inputs: {template: gf_model}
    with: {curve: ../data/experiment_curve.csv, specimen_column: specimen, x_unit: "1", y_unit: Pa, final_strain: 5.5e-4, gf_low: 5.0, gf_high: 80.0, samples: 4, packings: 6}
