# G_f from a compression template (docs/method.md, section 3): the
# compression twin of tests/stages_gf.rs as a pipeline. The model: uniaxial
# compression of a 5 × 5 cm specimen of fine grains (≈ 3 800 disks, seed 7)
# with the softening bond law, A_f to ε = 1e-3 (past every candidate's peak),
# the mean over an ensemble of ten packings (compression scatters more than
# notched tension and its scatter grows with G_f; six gave σ 8.1–10.4 %, ten
# 6.7–8.9 % over three sets, README "Fracture energy"). The "experiment":
# data/experiment_curve_compression.csv, the same model at G_f* = 20 J/m² on
# five other packings (seeds 99–95), one curve per specimen; regenerate it
# with
#   BPMCAL_PIPELINE=pipelines/gf_compression.yaml OUT=data/experiment_curve_compression.csv bash data/make_experiment_curve.sh
# and measure its scatter over other experiments with
#   BPMCAL_PIPELINE=pipelines/gf_compression.yaml bash scripts/gf_twin_scatter.sh 99,98,97,96,95:8 94,93,92,91,90:9 89,88,87,86,85:10
name: gf_compression
stages:
  tpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.05, height: 0.05, seed: 7}
  gf_model:
    uses: compression_test
    inputs: {packing: tpack}
    with: {alpha: 1.6, nu: 0.22, bond_law: softening, fracture_energy: 1.0, platen_velocity: 0.02}
  gf:
    uses: gf_calibration
    inputs: {template: gf_model}
    with: {curve: ../data/experiment_curve_compression.csv, specimen_column: specimen, x_unit: "1", y_unit: Pa, final_strain: 1.0e-3, gf_low: 5.0, gf_high: 40.0, samples: 5, packings: 10}
