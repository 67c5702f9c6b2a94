name: fem_reference
version: 1
doc: >-
  2D linear-elastic strain energy L_e of the specimen (docs/method.md, section 1):
  structured triangle mesh (T3 or T6), optional bonded steel plates, sparse
  Cholesky solve, Richardson error estimate from two coarser meshes.
params:
  width: {type: float, unit: m, default: 0.1, min: 0, exclusive_min: true, doc: specimen width W}
  height: {type: float, unit: m, default: 0.1, min: 0, exclusive_min: true, doc: specimen height H}
  E: {type: float, unit: Pa, default: 30.0e9, min: 0, exclusive_min: true, doc: Young's modulus of the specimen}
  nu: {type: float, default: 0.3, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, doc: "Poisson's ratio of the specimen (dimensionless)"}
  plane: {type: enum, values: [strain, stress], default: strain, doc: "plane strain (the paper's 0.151 N·m) or plane stress"}
  bottom: {type: enum, values: [fixed, roller], default: fixed, doc: "bottom edge ux = uy = 0, or uy = 0 with one corner pinned horizontally"}
  pressure: {type: float, unit: Pa, default: 1.0e6, doc: "uniform pressure on the top face (of the top plate when present), compressive positive"}
  plate_thickness: {type: float, unit: m, default: 0.0, min: 0, doc: "thickness of the bonded steel plates on top and bottom; 0 = no plates"}
  plate_E: {type: float, unit: Pa, default: 200.0e9, min: 0, exclusive_min: true, doc: plate Young's modulus}
  plate_nu: {type: float, default: 0.3, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, doc: "plate Poisson's ratio (dimensionless)"}
  elements: {type: enum, values: [linear, quadratic], default: linear, doc: "T3 (constant strain) or T6 (quadratic) triangles"}
  cells: {type: int, min: 1, optional: true, doc: "divisions along the longer side (takes precedence over triangles)"}
  triangles: {type: int, min: 2, default: 20000, doc: "target triangle count when cells is not given (the paper used 91 612)"}
  pattern: {type: enum, values: [alternating, uniform, crisscross], default: alternating, doc: "cell split: alternating diagonals (reproduces the independent FEM reference table (docs/method.md, section 1.5)), one diagonal, or four triangles per cell"}
  thickness: {type: float, unit: m, default: 1.0, min: 0, exclusive_min: true, doc: "out-of-plane thickness; 1 gives energies in J/m"}
  grading: {type: float, min: 1, default: 1.0, doc: "mesh grading exponent β ≥ 1 towards the singular corners (dimensionless); 1 = uniform cells (reproduces the independent FEM reference table (docs/method.md, section 1.5)); 2.5 with quadratic elements reaches 1e-5 with ~1000 triangles"}
  error_estimate: {type: bool, default: true, doc: "also solve on 1/2 and 1/4 of the cells and report a Richardson extrapolation"}
outputs:
  nodes:
    doc: nodal coordinates and displacements
    columns: {x: "f64, m", y: "f64, m", ux: "f64, m", uy: "f64, m"}
  elements:
    doc: element centroids and stresses
    columns: {cx: "f64, m", cy: "f64, m", sxx: "f64, Pa", syy: "f64, Pa", sxy: "f64, Pa", region: "string: sample | top_plate | bottom_plate"}
summary:
  energy_sample: {unit: "J/m", doc: "strain energy of the specimen alone"}
  energy_total: {unit: "J/m", doc: "strain energy of specimen plus plates (= ½ f·u)"}
  triangles: {doc: "element count"}
  dofs: {doc: "unknowns"}
  cells: {doc: "mesh cells per side"}
  h: {unit: "m", doc: "cell size"}
  solve_s: {unit: "s", doc: "wall time of mesh, assembly, factorisation and solve (a run fact)"}
  factor_s: {unit: "s", doc: "wall time of the factorisation (a run fact)"}
  residual: {doc: "‖Ku − f‖/‖f‖"}
  solver: {doc: "the sparse solver used"}
  factor_entries: {doc: "non-zeros of the Cholesky factor"}
  plane: {doc: "strain | stress (the parameter)"}
  bottom: {doc: "bottom boundary condition (the parameter)"}
  plate_thickness: {unit: "m", doc: "steel plate thickness (the parameter)"}
  pressure: {unit: "Pa", doc: "applied pressure (the parameter)"}
  width: {unit: "m", doc: "specimen width"}
  height: {unit: "m", doc: "specimen height"}
  energy_sample_extrapolated: {unit: "J/m", optional: true, doc: "Richardson extrapolation of energy_sample"}
  energy_total_extrapolated: {unit: "J/m", optional: true, doc: "Richardson extrapolation of energy_total"}
  observed_order: {optional: true, doc: "observed convergence order of the Richardson estimate"}
  error_estimate: {optional: true, doc: "|energy_sample − extrapolated| / extrapolated"}
  error_estimate_meshes: {optional: true, doc: "cells per side of the meshes behind the Richardson estimate"}
  error_estimate_note: {optional: true, doc: "why there is no Richardson estimate, or that it is exact"}
