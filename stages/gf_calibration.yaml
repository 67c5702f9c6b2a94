name: gf_calibration
version: 6
doc: >-
  Fracture energy G_f by inverse analysis (paper section 4; docs/method.md,
  section 3): f(G_f) = A_1 − A_f, the work of the experiment's boundary force
  minus the model's, both integrated (trapezoid rule) to the same final
  strain, which must lie past every candidate's peak. A_f is the mean over an
  ensemble of re-seeded packings. A_f is first sampled over the range: when
  its trend does not exceed the realisation noise by identifiability_factor
  the stage refuses (exit 1) and says what to change; otherwise the sign
  change between samples is refined by bisection or the Illinois method and
  G_f is reported with its standard deviation. Every run is a dynamic
  compression_test or tension_test instance (the template's parameters with
  fracture_energy = G_f), cached by its key.
params:
  curve: {type: path, example: data/experiment_curve.csv, doc: "the experimental curve, CSV (header row) or Parquet; imported by content hash"}
  curve_kind: {type: enum, values: [stress_strain, force_displacement], default: stress_strain, doc: "what the curve's two columns hold"}
  x_column: {type: string, default: strain, doc: "column of the strain (or displacement)"}
  y_column: {type: string, default: stress, doc: "column of the stress (or force)"}
  x_unit: {type: enum, values: ["1", percent, microstrain, m, mm, um], example: "1", doc: "unit of the x column: 1 (strain), percent, microstrain, or m, mm, um for displacements"}
  y_unit: {type: enum, values: [Pa, kPa, MPa, N, kN], example: Pa, doc: "unit of the y column: Pa, kPa, MPa (stress) or N, kN (force)"}
  curve_thickness: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "out-of-plane thickness of the experiment (force_displacement: σ = F / (W t))"}
  specimen_column: {type: string, optional: true, doc: "column that numbers the specimens when the curve file holds several (replicate lab specimens, each a block of consecutive rows): A_1 is the mean of their works, and the experiment's scatter enters the uncertainty divided by √m (m specimens), measured from them (at least the model's realisation scatter)"}
  final_strain: {type: float, min: 0, exclusive_min: true, doc: "both works are integrated to this axial strain (dimensionless); must not exceed the curve's end", example: 0.0001}
  gf_low: {type: float, unit: J/m², min: 0, default: 10.0, doc: lower end of the G_f range}
  gf_high: {type: float, unit: J/m², min: 0, exclusive_min: true, default: 200.0, doc: upper end of the G_f range}
  samples: {type: int, min: 2, max: 50, default: 5, doc: "G_f points (geometrically spaced, both ends included) at which A_f is sampled before root finding"}
  packings: {type: int, min: 2, max: 64, default: 3, doc: "ensemble size (at least 2: the realisation noise is measured from the ensemble): A_f is the mean over the template's packing and packings − 1 copies re-seeded by seed_offset"}
  seed_offset: {type: int, min: 1, default: 1000, doc: "seed shift between ensemble members (the template's packing must be random)"}
  identifiability_factor: {type: float, min: 0, exclusive_min: true, default: 3.0, doc: "the change of A_f over the range must exceed this many standard deviations of one packing's A_f, else the stage refuses (dimensionless)"}
  method: {type: enum, values: [bisection, illinois], default: illinois, doc: "refinement inside the bracketing samples: bisection (the paper's) or the Illinois variant of regula falsi (fewer runs)"}
  gf_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.02, doc: "stop when the bracket is narrower than this fraction of G_f (dimensionless)"}
  f_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.002, doc: "…or when |f| < this fraction of A_1 (dimensionless)"}
  max_evaluations: {type: int, min: 2, max: 200, default: 16, doc: "cap on G_f evaluations, samples included (each is `packings` runs)"}
  restarts: {type: bool, default: true, doc: "shared-prefix restarts: each ensemble member first runs the template with checkpoint: true (to the first bond's strength envelope, where the candidates' runs part) and every candidate resumes from that checkpoint; the candidates' artifacts are identical to runs from the start (docs/method.md, section 4.6); false runs every candidate from step 0"}
inputs:
  template: {stage: [compression_test, tension_test], doc: "the model: its packing (re-seeded for the ensemble), α fit and parameters are reused with fracture_energy = G_f, run to final_strain"}
outputs:
  history:
    doc: one row per G_f evaluation, in order
    columns: {iteration: u32, gf: "f64, J/m²", a_model: "f64, J/m³ (work density, ensemble mean)", a_std: "f64, J/m³ (standard deviation over the ensemble)", f: "f64, J/m³", role: "string: sample | iterate"}
  ensemble:
    doc: A_f of every ensemble member at every evaluated G_f
    columns: {gf: "f64, J/m²", packing: "u32 (0 = the template's packing)", a_model: "f64, J/m³"}
  model_curve:
    doc: the model's stress–strain curve (template packing) at the evaluation nearest the root
    columns: {axial_strain: f64, axial_stress: "f64, Pa"}
  experiment_curve:
    doc: the imported experimental curve, converted to strain and stress (several specimens one after the other)
    columns: {axial_strain: f64, axial_stress: "f64, Pa", specimen: "u32, the specimen (0, 1, …); only with several"}
summary:
  gf: {unit: "J/m²", doc: "the root G_f (linear interpolation of f in the final bracket)"}
  gf_std: {unit: "J/m²", doc: "one standard deviation of the estimate: f_noise over the slope of A_f between the bracketing samples"}
  identifiable: {doc: "true (the stage refuses otherwise)"}
  evaluations: {doc: "G_f evaluations (samples included)"}
  dem_runs: {doc: "evaluations × packings"}
  dem_steps: {doc: "DEM time steps a run from an empty store takes: the checkpoint runs' and the candidates' from their checkpoints on"}
  restart_steps_saved: {doc: "steps saved by the restarts: Σ over candidate runs of the step they resumed at, less the checkpoint runs' own steps (dem_steps with restarts: false less dem_steps; 0 with restarts: false)"}
  restart_checkpoints: {doc: "checkpoint runs (one per ensemble member with restarts, else 0)"}
  packings: {doc: "ensemble size"}
  f_noise: {unit: "J/m³", doc: "noise of f: the experiment's realisation scatter (one specimen's in full, or over √m with m specimens) combined with the ensemble mean's standard error"}
  a_noise: {unit: "J/m³", doc: "realisation noise of A_f at the root: one packing's spread pooled over the evaluations between the bracketing samples (the σ of gf_std)"}
  a_noise_range: {unit: "J/m³", doc: "realisation noise of A_f pooled over the sampled range (the identifiability test's noise)"}
  a_trend: {unit: "J/m³", doc: "change of A_f over the sampled range"}
  trend_over_noise: {doc: "change of A_f over the range over the realisation noise"}
  slope: {unit: "J/m³ per J/m²", doc: "slope of A_f between the bracketing samples"}
  bracket_low: {unit: "J/m²", doc: "G_f of the final bracket's lower end"}
  bracket_high: {unit: "J/m²", doc: "G_f of the final bracket's upper end"}
  final_bracket: {unit: "J/m²", doc: "[low, high] of the final bracket"}
  sample_bracket: {unit: "J/m²", doc: "[low, high] of the sampled bracket"}
  f_at_root: {unit: "J/m³", doc: "f at the evaluation nearest the root"}
  a_1: {unit: "J/m³", doc: "A_1, the experiment's work per unit volume up to final_strain (the mean over its specimens)"}
  experiment_specimens: {doc: "specimens in the curve file (1 unless specimen_column numbers several)"}
  a_1_spread: {unit: "J/m³", doc: "standard deviation of the specimens' works (null with one specimen)"}
  a_noise_experiment: {unit: "J/m³", doc: "the realisation scatter of one experimental specimen in the uncertainty: a_noise with one specimen, else the larger of a_1_spread and a_noise"}
  a_model_at_root: {unit: "J/m³", doc: "A_f at the evaluation nearest the root"}
  method: {doc: "the bracket refinement (bisection | illinois)"}
  monotonicity: {doc: "increasing | decreasing | not monotone: A_f over the samples"}
  template_stage: {doc: "compression_test | tension_test"}
  integration: {doc: "how A_1 and A_f are integrated"}
