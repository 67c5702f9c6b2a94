name: gf_calibration
version: 3
doc: >-
  Fracture energy G_f by inverse analysis (paper section 4, NOTES section 3):
  f(G_f) = A_1 − A_f, the work of the experiment's boundary force minus the
  model's, both integrated (trapezoid rule) to the same final strain; a sign
  change is bracketed (the range's ends, then interior points, then widening
  the range), then bisection or the
  Illinois method. Every evaluation is a dynamic compression_test instance
  (the template's parameters with fracture_energy = G_f), cached by its key.
params:
  curve: {type: path, example: data/experiment_curve.csv, doc: "the experimental curve, CSV (header row) or Parquet; imported by content hash"}
  curve_kind: {type: enum, values: [stress_strain, force_displacement], default: stress_strain, doc: "what the curve's two columns hold"}
  x_column: {type: string, default: strain, doc: "column of the strain (or displacement)"}
  y_column: {type: string, default: stress, doc: "column of the stress (or force)"}
  x_unit: {type: enum, values: ["1", percent, microstrain, m, mm, um], example: "1", doc: "unit of the x column: 1 (strain), percent, microstrain, or m, mm, um for displacements"}
  y_unit: {type: enum, values: [Pa, kPa, MPa, N, kN], example: Pa, doc: "unit of the y column: Pa, kPa, MPa (stress) or N, kN (force)"}
  curve_thickness: {type: float, unit: m, min: 0, exclusive_min: true, optional: true, doc: "out-of-plane thickness of the experiment (force_displacement: σ = F / (W t))"}
  final_strain: {type: float, min: 0, exclusive_min: true, doc: "both works are integrated to this axial strain (dimensionless); must not exceed the curve's end", example: 0.0001}
  gf_low: {type: float, unit: J/m², min: 0, default: 10.0, doc: lower end of the initial G_f range}
  gf_high: {type: float, unit: J/m², min: 0, exclusive_min: true, default: 200.0, doc: upper end of the initial G_f range}
  scan: {type: int, min: 0, max: 1000, default: 6, doc: "interior points (geometrically spaced) tried when f has the same sign at gf_low and gf_high, before the range is widened: A_f(G_f) is noisy where breakage is chaotic"}
  expand: {type: int, min: 0, max: 60, default: 2, doc: "times the range may be doubled outward to find a sign change"}
  method: {type: enum, values: [bisection, illinois], default: bisection, doc: "bisection (the paper's), or the Illinois variant of regula falsi (fewer runs)"}
  gf_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.01, doc: "stop when the bracket is narrower than this fraction of G_f (dimensionless)"}
  f_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.001, doc: "…or when |f| < this fraction of A_1 (dimensionless)"}
  max_evaluations: {type: int, min: 2, max: 10000, default: 20, doc: cap on fracture runs}
  noise_seed_offset: {type: int, min: 0, default: 1, doc: "the noise of f is measured by repeat runs at the root on the packing with its seed shifted by k × this (0: skip)"}
  noise_repeats: {type: int, min: 0, max: 1000, default: 2, doc: "repeat runs for the noise of f; f_noise is the standard deviation of f over the root run and the repeats"}
inputs:
  template: {stage: [compression_test], doc: "the model: its packing, α fit and parameters are reused with fracture_energy = G_f, run to final_strain"}
outputs:
  history:
    doc: "one row per evaluation, in order (each evaluation's wall time and whether it was found cached are run facts, not data: the manifest's telemetry `evaluation_wall_s` / `evaluation_cached`, one entry per row)"
    columns: {iteration: u32, gf: "f64, J/m²", a_model: "f64, J/m³ (work density)", f: "f64, J/m³", role: "string: bracket | iterate | noise"}
  model_curve:
    doc: the model's stress–strain curve at the root
    columns: {axial_strain: f64, axial_stress: "f64, Pa"}
  experiment_curve:
    doc: the imported experimental curve, converted to strain and stress
    columns: {axial_strain: f64, axial_stress: "f64, Pa"}
summary:
  gf: "the root G_f, J/m²"
  evaluations: fracture runs used (cached ones included)
  f_at_root: "f(G_f) at the root, J/m³"
  bracket_low: "G_f of the final bracket's lower end, J/m²"
  bracket_high: "G_f of the final bracket's upper end, J/m²"
