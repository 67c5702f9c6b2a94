# The embedded default pipeline: every stage that exists, small enough to
# finish in about a minute on 2 cores. `bpmcal run` runs it.
name: default
params:
  E: 30.0e9
  nu: 0.3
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
  # φ = 0.895, radii uniform), loaded to post-peak with calibrated stiffness.
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}
  compression:
    uses: compression_test
    inputs: {packing: cpack, alpha_fit: alpha}
    with: {E: "${E}", nu: 0.22, platen_velocity: 0.05, snapshot_strains: [0.0002]}
  fracture:
    uses: fracture_statistics
    inputs: {compression: compression}
    with: {state: end}
  # G_f by inverse analysis against data/experiment_curve.csv, a synthetic
  # "experiment" made by this very model at G_f = 0.5 J/m² (a twin
  # experiment; data/make_experiment_curve.sh regenerates it).
  gf:
    uses: gf_calibration
    inputs: {template: compression}
    with: {curve: ../data/experiment_curve.csv, x_unit: "1", y_unit: Pa, final_strain: 3.9e-4, gf_low: 0.1, gf_high: 2.0}
