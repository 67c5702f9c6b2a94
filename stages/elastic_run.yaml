name: elastic_run
version: 4
doc: >-
  Bonded spring network of a packing under the FEM reference's load (docs/method.md
  section 1): 3 DOF per disk, eq 1/5/6 stiffness times α, floppy parts
  pruned, static sparse solve (or dynamic relaxation); particle strain
  energy L_p (eq 2).
params:
  E: {type: float, unit: Pa, default: 30.0e9, min: 0, exclusive_min: true, max: 1.0e15, doc: Young's modulus of the material}
  nu: {type: float, default: 0.3, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, doc: "Poisson's ratio (dimensionless); gives G = E/(2(1+ν)) for Ks"}
  pressure: {type: float, unit: Pa, default: 1.0e6, doc: "top pressure σ, compressive positive (total force σ W t)"}
  stiffness: {type: enum, values: [eq1, eq5, eq6, explicit], default: eq6, doc: "contact stiffness formula: eq 1 (uniform), eq 5 (as printed), eq 6 (polydisperse), or explicit kn/ks"}
  kn: {type: float, unit: N/m, min: 0, exclusive_min: true, max: 1.0e20, optional: true, doc: normal stiffness (stiffness explicit)}
  ks: {type: float, unit: N/m, min: 0, max: 1.0e20, optional: true, doc: shear stiffness (stiffness explicit)}
  section: {type: enum, values: [paper, slab], default: paper, doc: "paper: a_c = π r_s², t = 2 r̄; slab: a_c = 2 r_s t"}
  slab_thickness: {type: float, unit: m, default: 1.0, min: 0, exclusive_min: true, doc: slab thickness t (section slab)}
  alpha: {type: float, min: 0, exclusive_min: true, optional: true, doc: "energy correction α (dimensionless, eq 4); null: from the alpha_fit input at this packing, else 1"}
  alpha_law: {type: enum, values: [best, paper, exact], default: best, doc: "which law of the alpha_fit input gives α: the best leave-one-out law, the paper's power law in N_c, or the packing's own exact α_i when it was in the fit"}
  load: {type: enum, values: [traction, platen], default: traction, doc: "equal-per-width forces on the top particles, or a rigid platen"}
  bottom: {type: enum, values: [fixed, roller], default: roller, doc: "bottom particles ux = uy = 0, or uy = 0 with the leftmost ux = 0"}
  solver: {type: enum, values: [static, relaxation], default: static, doc: "direct sparse Cholesky, or explicit damped dynamic relaxation"}
  relax_tolerance: {type: float, min: 0, exclusive_min: true, default: 1.0e-9, doc: "relaxation stops at ‖Ku − f‖/‖f‖ below this (dimensionless)"}
  relax_max_steps: {type: int, min: 1, default: 2000000, doc: relaxation step cap}
  remove_mechanisms: {type: bool, default: true, doc: "remove the particles of a loaded mechanism found by the static solve (counted in the summary) instead of failing"}
inputs:
  packing: {stage: [packing], doc: the specimen}
  alpha_fit: {stage: [alpha_fit], optional: true, doc: "a calibration whose α law gives α at this packing"}
outputs:
  displacements:
    doc: one row per particle
    columns: {id: "u32", ux: "f64, m", uy: "f64, m", theta: "f64, rad", kept: "bool: survived pruning"}
  bond_forces:
    doc: one row per bond
    columns: {i: u32, j: u32, kn: "f64, N/m", ks: "f64, N/m", un: "f64, m", us: "f64, m", fn: "f64, N", fs: "f64, N", energy: "f64, J (not per metre)", kept: bool}
summary:
  strain_energy: {unit: "J/m", doc: "L_p: particle–particle bonds (eq 2)"}
  external_work: {unit: "J/m", doc: "½ f·u of the applied load"}
  clapeyron_error: {doc: "|strain_energy − external_work| / external_work"}
  effective_modulus: {unit: "Pa", doc: "σ H / δ_top"}
  top_displacement: {unit: "m", doc: "mean displacement δ_top of the top particles"}
  poisson_ratio: {doc: "the network's in-plane Poisson's ratio: the change of the distance between the surviving side sets of compression_test (disks held by two bonds or more within one mean radius of the held disks' extreme left and right edges; each side's u_x a 10 % trimmed mean) over its initial value, divided by δ_top / H; expansion under the compressive load positive (docs/method.md, 4.2)"}
  coordination_number: {doc: "the packing's N_c"}
  coordination_number_solved: {doc: "N_c of the network solved (after pruning)"}
  residual: {doc: "‖Ku − f‖/‖f‖"}
  solver: {doc: "static | relaxation"}
  steps: {doc: "relaxation steps (1 for the static solve)"}
  thickness: {unit: "m", doc: "section thickness t"}
  alpha: {doc: "α used"}
  alpha_source: {doc: "parameter | default | law | exact_fit | exact_specimen (alpha_detail says which law or instances)"}
  alpha_detail: {doc: "which law, parameter or instances gave α"}
  calibration_plane: {doc: "plane strain | plane stress: the convention α is calibrated under"}
  bottom: {doc: "bottom boundary condition (the parameter)"}
  load: {doc: "traction | displacement (the parameter)"}
  pruned_dangling: {doc: "bonds removed as dangling (floppy) parts"}
  pruned_detached_particles: {doc: "particles removed as detached from the loaded network"}
  pruned_hanging_particles: {doc: "particles removed as hanging from one bond"}
  pruned_rattlers: {doc: "rattlers removed"}
  zero_modes: {doc: "unloaded zero-energy modes pinned by the static solver"}
  packing_instance: {doc: "the packing as `packing@KEY12` (never a pipeline's instance name)"}
  packing_key: {doc: "the packing instance's key"}
  packing_method: {doc: "the packing's method"}
  particles: {doc: "the packing's N"}
  packing_fraction: {doc: "the packing's φ"}
  coordination_number_bulk: {doc: "the packing's bulk N_c"}
  coordination_number_no_rattlers: {doc: "the packing's N_c without rattlers"}
  polydispersity: {doc: "the packing's r_std / r_mean"}
  boundary_fraction: {doc: "the packing's share of disks touching a wall"}
  r_mean: {unit: "m", doc: "the packing's mean radius"}
