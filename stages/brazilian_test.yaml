name: brazilian_test
version: 3
doc: >-
  Brazilian (ISRM indirect tensile) test of a bonded-particle disc
  (docs/method.md, section 4.4): the disc of a `shape: disc` packing is
  squeezed between two frictionless curved jaws (its rim disks within the
  loading arc at the top and the bottom) to post-peak, with the compression
  test's model, parameters and outputs; the tensile strength is
  σ_t = 2 P_max / (π D t), t the section thickness (2 r̄ for the paper
  section, the slab thickness for a slab). Strain is the jaw displacement / D.
params:
  loading_arc: {type: float, unit: deg, default: 15.0, min: 0, exclusive_min: true, max: 90, doc: "the jaws' loading arc 2α: each jaw holds the rim disks whose centre lies within α of the vertical through the disc's centre (ISRM curved jaws touch about 10–15° at failure)"}
  density: {type: float, unit: kg/m³, default: 2500.0, min: 0, exclusive_min: true, doc: "particle density ρ: a disk carries the mass of its slice, m = ρ π r² t and I = ½ m r², with t the section thickness (2 r̄ for section paper, slab_thickness for slab); to match a code with spheres of the same density give ρ·(4r/3t) of a typical disk, or match the total mass"}
  E: {type: float, unit: Pa, default: 30.0e9, min: 0, exclusive_min: true, max: 1.0e15, doc: Young's modulus of the material}
  nu: {type: float, default: 0.22, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, doc: "Poisson's ratio of the material (dimensionless; the paper's compression test uses 0.22): the α calibration's continuum ν, and the bonds' ks/kn = G/E = 1/(2(1+ν)) unless ks_kn is given"}
  ks_kn: {type: float, min: 0, exclusive_min: true, max: 100, optional: true, doc: "shear-to-normal stiffness ratio ks/kn of every bond instead of 1/(2(1+ν)) (dimensionless; for eqs 1, 5 and 6; YADE JCFpm's and CohFrict's `poisson`, e.g. 0.3, which ν < 0.5 cannot reach); refused with α from an alpha_fit input (its elastic runs used G/E; give alpha) or with a material input"}
  stiffness: {type: enum, values: [eq1, eq5, eq6, explicit], default: eq6, doc: contact stiffness formula}
  kn: {type: float, unit: N/m, min: 0, exclusive_min: true, max: 1.0e20, optional: true, doc: "normal stiffness of every bond (stiffness explicit); α still multiplies it (give alpha: 1 to use it as given)"}
  ks: {type: float, unit: N/m, min: 0, max: 1.0e20, optional: true, doc: "shear stiffness of every bond (stiffness explicit); α still multiplies it"}
  section: {type: enum, values: [paper, slab], default: paper, doc: "paper: a_c = π r_s², t = 2 r̄; slab: a_c = 2 r_s t"}
  slab_thickness: {type: float, unit: m, default: 1.0, min: 0, exclusive_min: true, doc: slab thickness t (section slab)}
  alpha: {type: float, min: 0, exclusive_min: true, optional: true, doc: "energy correction α (dimensionless); null: from the alpha_fit input at this packing, else 1"}
  alpha_law: {type: enum, values: [best, paper, exact], default: best, doc: which law of the alpha_fit input gives α}
  tensile_strength: {type: float, unit: Pa, default: 3.0e6, min: 0, exclusive_min: true, doc: "bond tensile strength σ_t (normal force / a_c)"}
  cohesion: {type: float, unit: Pa, default: 3.0e6, min: 0, exclusive_min: true, doc: "bond cohesion c of the Mohr–Coulomb criterion |τ| > c + σ_n tan φ"}
  friction_angle: {type: float, unit: deg, default: 30.0, min: 0, max: 90, exclusive_max: true, doc: "friction angle φ (Mohr–Coulomb, and Coulomb friction μ = tan φ after breakage)"}
  fracture_energy: {type: float, unit: J/m², min: 0, optional: true, doc: "G_f (J/m²): of the kinetic correction (eqs 9–11) with bond_law brittle (null = the plain linear brittle model), of the force law with bond_law softening (required)"}
  bond_law: {type: enum, values: [brittle, softening], default: brittle, doc: "brittle: the paper's linear bond, deleted at the strength envelope (with fracture_energy: the kinetic correction of eqs 9–11); softening: linear to the envelope, then softening to zero force so that each bond dissipates a_c·G_f (fracture_energy required; docs/method.md section 2.4)"}
  unbreakable: {type: bool, default: false, doc: "bonds never break (elastic scene: contact search is skipped)"}
  local_damping: {type: float, default: 0.7, min: 0, max: 1, exclusive_max: true, doc: "PFC-style local non-viscous damping coefficient (dimensionless)"}
  viscous_damping: {type: float, default: 0.0, min: 0, unit: 1/s, doc: "mass-proportional viscous damping rate β (force −β m v on every particle, 1/s; 0 = none)"}
  safety: {type: float, default: 0.5, min: 0, exclusive_min: true, max: 1, exclusive_max: true, doc: "time step = safety × critical step (dimensionless; the critical step is 2/√λ_max of the bond stiffness-to-mass matrix, Gershgorin bound, reported as dt_critical); not used when dt is given"}
  dt: {type: float, unit: s, min: 0, exclusive_min: true, optional: true, doc: "explicit time step instead of safety × the critical step (e.g. YADE's 0.5 × PWaveTimeStep()); refused, naming both, above the specimen's critical step"}
  mass_scaling: {type: float, default: 1.0, min: 1, max: 1.0e12, doc: "mass and inertia scaling factor (dimensionless, 1 = none); reported"}
  platen_velocity: {type: float, unit: m/s, default: 0.0025, min: 0, exclusive_min: true, max: 10.0, doc: "downward velocity of the top platen; the default is quasi-static: halving it changes the loading modulus by < 0.05 % and the peak stress by 1.5 % (1 916 disks) and 0.4 % (13 097 disks) (docs/method.md section 4.2)"}
  ramp_time: {type: float, unit: s, min: 0, optional: true, doc: "the platen accelerates linearly to its velocity over this time; null = 10 P-wave transit times H/√(E/ρ_eff); 0 = sudden start (an impact)"}
  stop_drop: {type: float, default: 0.7, min: 0, exclusive_min: true, max: 1, exclusive_max: true, doc: "stop when the stress has fallen to this fraction of the peak (dimensionless)"}
  max_strain: {type: float, default: 0.01, min: 0, exclusive_min: true, doc: axial strain limit (dimensionless)}
  max_steps: {type: int, min: 1, default: 10000000, doc: time-step limit}
  output_interval: {type: int, min: 1, default: 100, doc: "steps between time-series rows (and ledger checks)"}
  snapshot_strains: {type: float_list, default: [], min: 0, doc: "axial strains at which particle snapshots (Parquet and VTK) are taken (at most 4 VTK files)"}
  debt_interval: {type: int, min: 1, default: 10, doc: "energy debts of the fracture-energy correction (docs/method.md, section 2) are paid from the group's kinetic energy every this many steps; paying every step acts as strong local damping at cracks (peak 32.7 vs 15.2 MPa on a small test)"}
  checkpoint: {type: bool, default: false, doc: "a restart point instead of a whole run: stop at the first step in which a bond reaches its strength envelope and write the state at the last series row before it (outputs checkpoint_*), the series and breaks up to that step, stop_reason FirstOnset. Nothing before that step reads G_f, so runs that differ only in fracture_energy, or in a later max_strain, max_steps or stop_drop, resume from it (input checkpoint) with artifacts byte-identical to a run from the start (docs/method.md, section 4.6); refused with snapshot_strains"}
inputs:
  packing: {stage: [packing], doc: "the disc specimen (packing with shape disc)"}
  alpha_fit: {stage: [alpha_fit], optional: true, doc: "a calibration whose α law gives α at this packing"}
  material: {stage: [model_calibration], optional: true, doc: "a model calibration's micro-parameters: they replace E, nu, alpha, tensile_strength, cohesion, friction_angle, density, section and slab_thickness (stiffness eq6), so the lineage reaches the lab sheet"}
  checkpoint: {stage: [brazilian_test], optional: true, doc: "a `checkpoint: true` run of the same packing, inputs and parameters but fracture_energy, max_strain, max_steps and stop_drop (the checkpoint must lie before this run's strain and step limits): this run resumes from its state instead of step 0, byte-identical to running from the start; a checkpoint that does not fit is refused, naming the parameter"}
outputs:
  series:
    doc: one row per output interval
    columns: {step: i64, time: "f64, s", axial_strain: f64, axial_stress: "f64, Pa (compressive positive)", fracture_degree: f64, fracture_degree_tension: f64, fracture_degree_shear: f64, lateral_strain: "f64 (side particles, expansion positive)", platen_displacement: "f64, m", boundary_force: "f64, N", external_work: "f64, J/m", elastic: "f64, J/m", kinetic: "f64, J/m", damping: "f64, J/m", fracture: "f64, J/m", friction: "f64, J/m", unpaid_debt: "f64, J/m", closure: "f64: ledger closure error (relative)"}
  breaks:
    doc: one row per broken bond
    columns: {bond: u32, i: u32, j: u32, step: i64, time: "f64, s", axial_strain: f64, mode: "string: tension | shear", xc: "f64, m", yc: "f64, m", nx: f64, ny: f64, area: "f64, m²", sigma: "f64, Pa", tau: "f64, Pa", energy_released: "f64, J"}
  snapshots:
    optional: true
    doc: particle states at the requested strains
    columns: {snapshot: u32, requested_strain: f64, axial_strain: f64, id: u32, x: "f64, m", y: "f64, m", ux: "f64, m", uy: "f64, m", vx: "f64, m/s", vy: "f64, m/s", theta: "f64, rad"}
  snapshot_0: {format: vtk, optional: true, doc: "first snapshot as a legacy VTK unstructured grid (particles as vertex cells with radius, displacement and velocity; bonds as line cells with a broken flag)"}
  snapshot_1: {format: vtk, optional: true, doc: second snapshot (VTK)}
  snapshot_2: {format: vtk, optional: true, doc: third snapshot (VTK)}
  snapshot_3: {format: vtk, optional: true, doc: fourth snapshot (VTK)}
  checkpoint_state:
    optional: true
    doc: "checkpoint runs: per particle, the displacements and half-step velocities at the checkpoint"
    columns: {ux: "f64, m", uy: "f64, m", theta: "f64, rad", vx: "f64, m/s", vy: "f64, m/s", omega: "f64, rad/s"}
  checkpoint_contacts:
    optional: true
    doc: "checkpoint runs: the contact list in its order, with the shear springs' forces"
    columns: {i: u32, j: u32, d_ref: "f64, m", kn: "f64, N/m", ks: "f64, N/m", fs: "f64, N"}
  checkpoint_scalars:
    optional: true
    doc: "checkpoint runs: the step, time (s), contact-search bound (m), the ledger's accumulators (J, whole thickness) and last ledger (ledger_*, J/m), the platen displacement (m), peak so far, time step (s) and, when a bond reached its envelope, onset_step"
    columns: {name: string, value: f64}
  checkpoint_series:
    optional: true
    doc: "checkpoint runs: the series rows before the checkpoint with every ledger term apart (ledger_*, J/m)"
    columns: {step: i64, time: "f64, s", axial_strain: f64, axial_stress: "f64, Pa", d_total: f64, d_tension: f64, d_shear: f64, lateral_strain: f64, platen_displacement: "f64, m", boundary_force: "f64, N/m", ledger_initial: f64, ledger_external_work: f64, ledger_elastic_bonds: f64, ledger_elastic_contacts: f64, ledger_kinetic: f64, ledger_kinetic_mid: f64, ledger_damping: f64, ledger_fracture_released: f64, ledger_fracture_correction: f64, ledger_fracture_softening: f64, ledger_friction: f64, ledger_unpaid_debt: f64, ledger_closure: f64}
summary:
  diametral_stiffness: {unit: "Pa", doc: "P / (t δ) over the elastic window, δ the jaw displacement: the disc's structural stiffness (not a Young's modulus; a compression test measures that)"}
  elastic_window: {doc: "[from, to] axial strain of the elastic window"}
  elastic_window_rows: {doc: "series rows in the elastic window"}
  peak_stress: {unit: "Pa", doc: "largest jaw force / (D t) (σ_t = 2/π of it)"}
  peak_strain: {doc: "axial strain at the peak"}
  fracture_degree: {doc: "D at the end of the run"}
  fracture_degree_tension: {doc: "D of tensile breaks"}
  fracture_degree_shear: {doc: "D of shear breaks"}
  ledger_closure: {doc: "(W_ext − (elastic + kinetic + damping + fracture + friction)) / W_ext at the end; fracture includes the kinetic energy the correction removed, the unpaid debt is reported apart and is not part of the balance"}
  ledger_closure_max: {doc: "largest |ledger_closure| during the run"}
  unpaid_debt: {unit: "J/m", doc: "energy debt of the fracture-energy correction left unpaid at the end"}
  steps: {doc: "time steps run"}
  dt_critical: {unit: "s", doc: "critical time step (Gershgorin bound)"}
  dt: {unit: "s", doc: "time step used"}
  ks_kn: {doc: "ks/kn of the bonds: the explicit pair's, the ks_kn parameter, or 1/(2(1+ν))"}
  mass_scaling: {doc: "mass scaling factor"}
  loading_time: {unit: "s", doc: "time to reach the end of the run"}
  wave_transit_time: {unit: "s", doc: "P-wave transit time over the specimen height"}
  loading_over_transit: {doc: "loading_time / wave_transit_time"}
  ramp_time: {unit: "s", doc: "time over which the platen velocity ramps up"}
  dynamic_overstress: {doc: "ρ c v · min(1, T/t_ramp) / peak_stress: inertial overstress estimate (quasi-static below 0.01)"}
  kinetic_energy_ratio: {doc: "largest kinetic / external energy in the elastic window"}
  warning: {optional: true, doc: "present when the run was not quasi-static: what to change"}
  bond_steps_per_s: {unit: "1/s", doc: "bond updates per second of the time-stepping loop (a run fact)"}
  loop_wall_s: {unit: "s", doc: "wall time of the time-stepping loop (a run fact)"}
  contact_search: {doc: "ran | skipped: nothing can break"}
  contact_rebuilds: {doc: "contact list rebuilds"}
  softening_bonds: {doc: "bonds that entered softening (bond_law softening)"}
  snap_back_bonds: {doc: "bonds whose G_f is below their elastic energy at the envelope (snap-back), broken brittle instead"}
  breaks: {doc: "bonds broken"}
  breaks_tension: {doc: "bonds broken in tension"}
  breaks_shear: {doc: "bonds broken in shear (Mohr–Coulomb)"}
  stop_reason: {doc: "why the run stopped: PostPeakDrop | CrackSpan | StrainLimit | StepLimit | FirstOnset (a checkpoint run)"}
  alpha: {doc: "α used"}
  alpha_source: {doc: "parameter | default | law | exact_fit | exact_specimen (alpha_detail says which law or instances)"}
  alpha_detail: {doc: "which law, parameter or instances gave α"}
  calibration_plane: {doc: "plane strain | plane stress: the convention α is calibrated under"}
  reference_area: {unit: "m²", doc: "A_t, the bonded area D is measured against"}
  section: {doc: "paper | slab (the parameter)"}
  width: {unit: "m", doc: "specimen width"}
  height: {unit: "m", doc: "specimen height"}
  particles: {doc: "disks"}
  bonds: {doc: "bonds at the start"}
  material_source: {optional: true, doc: "the model calibration whose material input set the micro-parameters"}
  tensile_strength_measured: {unit: "Pa", doc: "σ_t = 2 P_max / (π D t) (ISRM)"}
  peak_load: {unit: "N", doc: "P_max, the largest jaw force for the section thickness t"}
  diameter: {unit: "m", doc: "disc diameter D"}
  thickness: {unit: "m", doc: "section thickness t of σ_t"}
  loading_arc: {unit: "deg", doc: "the loading arc 2α (the parameter)"}
  jaw_disks_top: {doc: "disks the top jaw holds"}
  jaw_disks_bottom: {doc: "disks the bottom jaw holds"}
  centre_factor: {doc: "Hondros's σ_xx at the centre / (2P/πDt) for the loading arc: (sin 2α − α)/sin α"}
  first_break_load: {unit: "N", optional: true, doc: "jaw force when the first bond broke"}
  first_break_radius_ratio: {optional: true, doc: "distance of the first break from the centre / (D/2)"}
  first_break_centre_stress: {unit: "Pa", optional: true, doc: "Hondros's σ_xx at the centre under first_break_load"}
  first_central_break_load: {unit: "N", optional: true, doc: "jaw force when the first bond within D/4 of the centre broke"}
  first_central_break_radius_ratio: {optional: true, doc: "its distance from the centre / (D/2)"}
  first_central_break_centre_stress: {unit: "Pa", optional: true, doc: "Hondros's σ_xx at the centre under first_central_break_load: the centre's tensile stress when it cracked"}
  crack_angle_deg: {unit: "deg", optional: true, doc: "orientation of the broken contact points' area-weighted covariance from +x (90 = along the loaded diameter)"}
  crack_anisotropy: {optional: true, doc: "(λ1 − λ2)/(λ1 + λ2) of that covariance (1 = a straight crack)"}
  checkpoint_step: {optional: true, doc: "checkpoint runs: the step the checkpoint holds the state at (the top of; a multiple of output_interval)"}
  checkpoint_end: {optional: true, doc: "checkpoint runs: \"first onset in step N\" or \"stopped before any onset\""}
  resumed_from_step: {optional: true, doc: "runs with a checkpoint input: the step they resumed at (the steps before it were not run again)"}
