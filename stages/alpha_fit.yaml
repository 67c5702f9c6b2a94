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
  a: {unit: "J/m", doc: "fit L_p = a N_c^-b (log space)"}
  b: {doc: "exponent"}
  r: {doc: "correlation R (as the paper reports it)"}
  se_a: {unit: "J/m", doc: "standard error of a"}
  se_b: {doc: "standard error of b"}
  a_nonlinear: {unit: "J/m", optional: true, doc: "a of the least-squares fit in linear space"}
  b_nonlinear: {optional: true, doc: "b of the least-squares fit in linear space"}
  r_nonlinear: {optional: true, doc: "R of the fit in linear space"}
  energy_fem: {unit: "J/m", doc: "L_e of the FEM reference"}
  alpha_c: {doc: "c of the paper's law α = c N_c^-b"}
  nc_at_alpha_1: {doc: "N_c where α(N_c) = 1"}
  alpha_at_nc_5: {doc: "α of the paper's law at N_c = 5"}
  nc_min: {doc: "smallest N_c of the fitted packings"}
  nc_max: {doc: "largest N_c of the fitted packings"}
  packings: {doc: "elastic runs fitted"}
  subset_packings: {doc: "single-size random packings with N ≥ 2000, φ ≥ 0.9"}
  verification_runs: {doc: "elastic reruns with the calibrated stiffness"}
  worst_calibrated_deviation: {doc: "max |L_p/L_e − 1| over all packings after calibration with the paper's law (rerun)"}
  worst_calibrated_deviation_subset: {doc: "the same over single-size random packings with N ≥ 2000, φ ≥ 0.9"}
  worst_calibrated_deviation_best_law: {doc: "the same after calibration with the best law"}
  best_predictor: {doc: "name of the law with the smallest worst leave-one-out deviation"}
  worst_deviation_best: {doc: "its worst leave-one-out deviation"}
  best_law: {doc: "mapping: the best law and its coefficients"}
  paper_law: {doc: "mapping: the paper's law and its coefficients"}
  paper: {doc: "mapping: the paper's published a, b, R, α_c, L_e"}
  elastic_params: {doc: "mapping: the material of the elastic runs (checked against every user of the fit)"}
  exact_alpha: {doc: "mapping: packing key -> its exact α = L_p/L_e"}
  validated_range: {doc: "mapping: N_c and polydispersity ranges inside which the law is used"}
