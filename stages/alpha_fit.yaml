name: alpha_fit
version: 2
doc: >-
  α = L_p / L_e against the mean neighbour number N_c over every elastic run
  of a sweep (paper section 2, eq 8): power law L_p = a N_c^-b (log-space and
  non-linear least squares), α(N_c) = (a/L_e) N_c^-b, leave-one-out
  comparison of candidate laws, and verification by rerunning every packing
  with the calibrated stiffness.
params:
  fem_energy: {type: enum, values: [sample, total], default: sample, doc: "L_e = the FEM energy of the specimen alone, or of specimen plus plates"}
  verify: {type: bool, default: true, doc: "rerun every packing with α from the paper's law and from the best law (dynamic elastic_run instances) and report L_p/L_e"}
  subset_min_particles: {type: int, min: 1, default: 2000, doc: "the validated subset: single-size random packings with at least this many particles…"}
  subset_min_fraction: {type: float, min: 0, default: 0.9, doc: "…and at least this packing fraction (dimensionless)"}
inputs:
  elastic: {stage: [elastic_run], many: true, doc: "every elastic run of the sweep (α = 1)"}
  fem: {stage: [fem_reference], doc: "the continuum reference L_e under the same boundary conditions"}
outputs:
  packings:
    doc: one row per packing
    columns: {instance: "string: packing@ and the first 12 hex digits of its key (the report shows the current pipeline's instance name)", case: "string: method/distribution or method/lattice (the report groups by the current pipeline's stage)", packing_key: string, particles: "u32", packing_fraction: f64, coordination_number: f64, coordination_number_bulk: f64, polydispersity: f64, boundary_fraction: f64, strain_energy: "f64, J/m (α = 1)", alpha_exact: "f64: L_p/L_e", alpha_paper_law: f64, alpha_best_law: f64, calibrated_ratio_paper: "f64: L_p/L_e rerun with the paper's law", calibrated_ratio_best: "f64: L_p/L_e rerun with the best law", loo_deviation_best: "f64: held-out L_p/L_e − 1, best law", in_subset: bool}
  candidates:
    doc: leave-one-out comparison of the candidate laws
    columns: {law: string, worst: "f64: max |L_p/L_e − 1| held out", median: f64, coefficients: string}
summary:
  a: "fit L_p = a N_c^-b (log space), J/m"
  b: exponent
  r: correlation R (as the paper reports it)
  nc_at_alpha_1: N_c where α(N_c) = 1
  worst_calibrated_deviation: "max |L_p/L_e − 1| over all packings after calibration with the paper's law (rerun)"
  worst_calibrated_deviation_subset: the same over single-size random packings with N ≥ 2000, φ ≥ 0.9
  best_predictor: name of the law with the smallest worst leave-one-out deviation
  worst_deviation_best: its worst leave-one-out deviation
