name: model_calibration
version: 5
doc: >-
  Calibrates the bond model's micro-parameters to a rock's lab sheet
  (docs/method.md, section 4.5): the stiffness formula's ν to the Poisson's
  ratio and α to the Young's modulus (static solves of the compression
  specimens' bond networks under a rigid platen), then the bond tensile strength and cohesion jointly to the
  uniaxial compressive strength and the tensile strength (a root find on
  c/σ_b for the ratio UCS/σ_t, then the scale of both for σ_t, corrected to
  a fixed point). Every evaluation is an ensemble of cached dynamic
  compression_test and brazilian_test (or tension_test) runs, one per
  packing. When a target pair cannot be met with this bond model, the stage
  says which targets conflict, the closest reachable values and what would
  change it (converged = false) instead of compromising silently. With a
  `fracture_curve`, G_f of the softening bond law is calibrated to it by a
  dynamic gf_calibration of a direct tension test of the `fracture` packing
  with the calibrated strengths, and the strengths are then recalibrated
  with that softening bond, to a fixed point (docs/method.md, section 4.5).
  Writes the micro-parameters as a `material` artifact the tests accept as
  an input.
params:
  target_youngs_modulus: {type: float, unit: Pa, min: 0, exclusive_min: true, optional: true, example: 20.0e9, doc: "the lab's Young's modulus E (3D; mapped to the model's in-plane modulus by `plane`)"}
  target_poisson_ratio: {type: float, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, optional: true, doc: "the lab's Poisson's ratio ν (3D, dimensionless; mapped by `plane`)"}
  target_ucs: {type: float, unit: Pa, min: 0, exclusive_min: true, optional: true, doc: "uniaxial compressive strength (the compression test's peak stress)"}
  target_tensile_strength: {type: float, unit: Pa, min: 0, exclusive_min: true, optional: true, doc: "tensile strength, Brazilian or direct by `tensile_test`"}
  tensile_test: {type: enum, values: [brazilian, direct], default: brazilian, doc: "brazilian: σ_t from brazilian_test on the `brazilian` disc packings; direct: from tension_test on the `compression` packings. With UCS, direct identifies c/σ_b (UCS/σ_t changes by 0.5–0.6 per e-fold of c/σ_b over [0.75, 2]) and brazilian hardly (≤ 0.28): docs/method.md, 4.5"}
  plane: {type: enum, values: [strain, stress], default: stress, doc: "how the lab's E and ν map onto the 2D model: stress: in-plane E and ν; strain: E/(1−ν²) and ν/(1−ν)"}
  youngs_modulus_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.02, doc: "relative tolerance of the ensemble-mean modulus (dimensionless)"}
  poisson_ratio_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.02, doc: "relative tolerance of the ensemble-mean Poisson's ratio (dimensionless)"}
  ucs_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.02, doc: "relative tolerance of the ensemble-mean UCS (dimensionless)"}
  tensile_strength_tolerance: {type: float, min: 0, exclusive_min: true, default: 0.02, doc: "relative tolerance of the ensemble-mean tensile strength (dimensionless)"}
  packings: {type: int, min: 1, max: 64, default: 3, doc: "ensemble size: the first `packings` instances of each of the `compression` and `brazilian` inputs (a sweep's instances)"}
  elastic_packings: {type: int, min: 1, max: 4096, optional: true, doc: "ensemble size of the elastic phases (ν and α): the first `elastic_packings` instances of the `compression` input, each a static solve of its bond network (milliseconds), so it can be far larger than `packings`: the in-plane ν moves by only ≈ 0.12 per unit of the stiffness formula's ν, and a 690-disk specimen's ν scatters by ≈ 0.008, so recovering the formula's ν to 10 % takes about a hundred specimens a side (docs/method.md, 4.5); null: `packings`"}
  E: {type: float, unit: Pa, min: 0, exclusive_min: true, max: 1.0e15, optional: true, doc: "the stiffness formula's E (kn = α E a_c/(r_s + r_l)); null: target_youngs_modulus, else 30 GPa; α carries the calibration"}
  alpha_start: {type: float, min: 0, exclusive_min: true, default: 1.0, doc: "α of the first evaluation (dimensionless)"}
  nu_start: {type: float, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, default: 0.2, doc: "the stiffness formula's ν (ks/kn = 1/(2(1+ν))) when no Poisson's ratio is targeted, and the start otherwise"}
  nu_min: {type: float, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, default: -0.9, doc: "lower end of the stiffness formula's ν searched (ks/kn = 5)"}
  nu_max: {type: float, min: -1, exclusive_min: true, max: 0.5, exclusive_max: true, default: 0.49, doc: "upper end of the stiffness formula's ν searched (ks/kn = 0.336)"}
  tensile_strength_start: {type: float, unit: Pa, min: 0, exclusive_min: true, optional: true, doc: "bond tensile strength σ_b of the first evaluation; null: 3 × target_tensile_strength (else 3 × target_ucs / 10)"}
  cohesion_ratio_start: {type: float, min: 0, exclusive_min: true, default: 1.0, doc: "c/σ_b when only one strength is targeted (dimensionless)"}
  cohesion_ratio_min: {type: float, min: 0, exclusive_min: true, default: 0.25, doc: "lower end of c/σ_b searched (dimensionless)"}
  cohesion_ratio_max: {type: float, min: 0, exclusive_min: true, default: 8.0, doc: "upper end of c/σ_b searched (dimensionless)"}
  ratio_samples: {type: int, min: 2, max: 20, default: 5, doc: "c/σ_b points (geometric, both ends) at which UCS/σ_t is sampled before the root find: it is not monotone, so the samples give the reachable range and the brackets"}
  max_evaluations: {type: int, min: 2, max: 100, default: 16, doc: "cap on the evaluations of each phase (Poisson's ratio, modulus, strengths); each is one run per packing and test"}
  density: {type: float, unit: kg/m³, default: 2500.0, min: 0, exclusive_min: true, doc: particle density ρ}
  friction_angle: {type: float, unit: deg, default: 30.0, min: 0, max: 90, exclusive_max: true, doc: "friction angle φ of the bonds' Mohr–Coulomb criterion and of the contacts (fixed: the strengths' ratio is searched at this φ)"}
  section: {type: enum, values: [paper, slab], default: paper, doc: "paper: a_c = π r_s², t = 2 r̄; slab: a_c = 2 r_s t"}
  slab_thickness: {type: float, unit: m, default: 1.0, min: 0, exclusive_min: true, doc: slab thickness t (section slab)}
  platen_velocity: {type: float, unit: m/s, default: 0.0025, min: 0, exclusive_min: true, max: 10.0, doc: "platen (and jaw) speed of every test"}
  loading_arc: {type: float, unit: deg, default: 15.0, min: 0, exclusive_min: true, max: 90, doc: "the Brazilian jaws' loading arc 2α"}
  fracture_curve: {type: path, optional: true, doc: "the lab's direct tension curve for G_f: CSV (header row) or Parquet with columns strain (dimensionless, tension positive) and stress (Pa), imported by content hash; needs the `fracture` input and fracture_final_strain; null: no G_f, the bonds stay brittle"}
  fracture_specimen_column: {type: string, optional: true, doc: "column that numbers the lab's replicate specimens when fracture_curve holds several (gf_calibration's specimen_column): A_1 is their mean and their scatter enters G_f's σ over √m"}
  fracture_final_strain: {type: float, min: 0, exclusive_min: true, optional: true, doc: "A_1 and A_f are integrated to this axial strain (dimensionless), past the peak of every G_f candidate (gf_calibration's final_strain)"}
  gf_low: {type: float, unit: J/m², min: 0, exclusive_min: true, default: 5.0, doc: "lower end of the G_f range sampled"}
  gf_high: {type: float, unit: J/m², min: 0, exclusive_min: true, default: 80.0, doc: "upper end of the G_f range sampled"}
  gf_samples: {type: int, min: 2, max: 50, default: 4, doc: "G_f points sampled over the range before the root find"}
  fracture_notch_depth: {type: float, unit: m, default: 0.0, min: 0, doc: "double-edge notch of the G_f tension specimen (tension_test's notch_depth): a notch makes one crack carry the work"}
  fracture_platen_velocity: {type: float, unit: m/s, default: 0.01, min: 0, exclusive_min: true, max: 10.0, doc: "platen speed of the G_f tension runs"}
  fracture_packings: {type: int, min: 2, max: 64, default: 6, doc: "ensemble size of the G_f calibration: the `fracture` packing and fracture_packings − 1 re-seeded ones. The experiment's realisation noise that dominates G_f's σ is measured from their spread: with 3 the reported σ was half the scatter over five lab specimens, with 6 it was 0.8 of it (docs/method.md, 4.5)"}
  fracture_rounds: {type: int, min: 1, max: 10, default: 3, doc: "cap on the rounds G_f, then the strengths with the softening bond at that G_f; the rounds stop earlier when the strengths need no change or G_f moves by less than half its σ"}
  restarts: {type: bool, default: true, doc: "shared-prefix restarts: each compression, tension or Brazilian strength run resumes from a checkpoint of the same test at its strengths, and that checkpoint starts from the latest one taken with weaker bonds (σ_t and c at most these; no bond reaches the weaker envelope before it), so the steps before the weakest evaluation's first onset run once per specimen; the runs equal runs from step 0 bit for bit. The G_f calibration shares one checkpoint per specimen among its candidates (docs/method.md, section 4.6)"}
inputs:
  compression: {stage: [packing], many: true, doc: "rectangular specimen packings (a sweep is the ensemble): the compression (and, with tensile_test direct, tension) specimens"}
  brazilian: {stage: [packing], many: true, optional: true, doc: "disc packings (shape disc), required with tensile_test brazilian and a tensile-strength target"}
  fracture: {stage: [packing], optional: true, doc: "one random rectangular packing: the G_f tension specimen (it and its re-seeded copies are the G_f ensemble of `fracture_packings`); required with fracture_curve"}
outputs:
  material:
    doc: "one row: the calibrated micro-parameters, accepted by compression_test, tension_test and brazilian_test as their `material` input"
    columns: {E: "f64, Pa: the stiffness formula's E", nu: "f64: the stiffness formula's ν", alpha: "f64", tensile_strength: "f64, Pa: bond σ_b", cohesion: "f64, Pa: bond c", friction_angle: "f64, deg", density: "f64, kg/m³", section: "string: paper | slab", slab_thickness: "f64, m", bond_law: "string: brittle | softening (softening when G_f was calibrated)", fracture_energy: "f64, J/m²: the softening bond's G_f (NaN for brittle)", converged: "bool: every target met"}
  history:
    doc: one row per evaluation, in order
    columns: {evaluation: u32, phase: "string: poisson_ratio | youngs_modulus | strengths | fracture_energy", alpha: f64, nu: f64, tensile_strength: "f64, Pa", cohesion: "f64, Pa", fracture_energy: "f64, J/m²: the softening bond's G_f of the evaluation (NaN: brittle); in a fracture_energy row the calibrated G_f", youngs_modulus: "f64, Pa (ensemble mean, NaN when not measured)", poisson_ratio: "f64", ucs: "f64, Pa", tensile_strength_measured: "f64, Pa", youngs_modulus_error: "f64 (relative, NaN without that target)", poisson_ratio_error: f64, ucs_error: f64, tensile_strength_error: f64, runs: "u32: test runs of the evaluation (static solves in the elastic phases, DEM runs otherwise)", ran: "u32: of which not cached"}
summary:
  converged: {doc: "true when every given target is within its tolerance"}
  conflict: {optional: true, doc: "the targets that cannot be met together with this bond model, the closest reachable values and what would change it"}
  unmet: {optional: true, doc: "when converged is false: each target outside its tolerance (its relative error and the tolerance) and each phase that stopped at max_evaluations"}
  dem_runs: {doc: "DEM runs of every evaluation (cached ones included)"}
  dem_runs_ran: {doc: "of which ran in this calibration (not cached)"}
  dem_steps: {doc: "DEM time steps of the strength evaluations from an empty store: each checkpoint's and each run's steps past the checkpoint it started from, and the G_f calibrations' dem_steps (their templates aside)"}
  restart_steps_saved: {doc: "steps the strength and G_f runs would take from step 0 less dem_steps (0 with restarts: false)"}
  restart_checkpoints: {doc: "checkpoint runs of the strength evaluations"}
  static_solves: {doc: "static elastic solves of the elastic phases (cached ones included)"}
  static_solves_ran: {doc: "of which ran in this calibration (not cached)"}
  evaluations: {doc: "ensemble evaluations"}
  packings: {doc: "ensemble size"}
  wall_s: {unit: "s", doc: "wall time of the calibration (a run fact)"}
  bond_law: {doc: "brittle | softening: the material's bond law (softening when G_f was calibrated)"}
  fracture_energy: {unit: "J/m²", optional: true, doc: "calibrated G_f of the softening bond law (the last round's gf_calibration)"}
  fracture_energy_std: {unit: "J/m²", optional: true, doc: "its one standard deviation (gf_calibration's gf_std: the experiment's realisation scatter included)"}
  fracture_energy_trend_over_noise: {optional: true, doc: "gf_calibration's trend of A_f over the G_f range over its realisation noise (it refuses below its identifiability factor)"}
  fracture_energy_slope: {unit: "J/m³ per J/m²", optional: true, doc: "dA_f/dG_f at the root (gf_calibration's slope): a G_f error δ changes the work of a specimen by about slope × δ"}
  fracture_rounds: {optional: true, doc: "rounds of G_f and then the strengths with the softening bond"}
  fracture_calibration: {optional: true, doc: "key of the last round's dynamic gf_calibration instance (its history and curves are in the store)"}
  alpha: {doc: "calibrated α"}
  alpha_std: {optional: true, doc: "its standard deviation from the ensemble's standard error of the modulus"}
  nu: {doc: "calibrated stiffness-formula ν (ks/kn = 1/(2(1+ν)))"}
  nu_std: {optional: true, doc: "its standard deviation from the ensemble's standard error of the Poisson's ratio and the local slope"}
  E: {unit: "Pa", doc: "the stiffness formula's E"}
  tensile_strength: {unit: "Pa", optional: true, doc: "calibrated bond tensile strength σ_b"}
  tensile_strength_std: {unit: "Pa", optional: true, doc: "its standard deviation (from the standard error of σ_t)"}
  cohesion: {unit: "Pa", optional: true, doc: "calibrated bond cohesion c"}
  cohesion_std: {unit: "Pa", optional: true, doc: "its standard deviation (from the standard errors of σ_t and UCS/σ_t)"}
  cohesion_ratio: {optional: true, doc: "c/σ_b"}
  strength_ratio_reachable: {optional: true, doc: "[low, high] UCS/σ_t of this bond model sampled over [cohesion_ratio_min, cohesion_ratio_max] at the friction angle"}
  strength_ratio_noise: {optional: true, doc: "mean standard error of the sampled UCS/σ_t (the ensemble's realisation noise)"}
  cohesion_ratio_identifiable: {optional: true, doc: "false when the sampled UCS/σ_t changes by less than 3 of its standard errors over the c/σ_b range: UCS/σ_t then does not identify c/σ_b, and the closest sample is kept"}
  strength_ratio_brackets: {optional: true, doc: "present when more than one c/σ_b interval brackets the target ratio (the smallest c/σ_b is taken): the strengths are not unique"}
  youngs_modulus_target: {unit: "Pa", optional: true, doc: "the in-plane modulus aimed at"}
  youngs_modulus_achieved: {unit: "Pa", optional: true, doc: "ensemble-mean modulus of the calibrated model"}
  youngs_modulus_achieved_std: {unit: "Pa", optional: true, doc: "its ensemble standard deviation"}
  youngs_modulus_error: {optional: true, doc: "achieved / target − 1"}
  poisson_ratio_target: {optional: true, doc: "the in-plane Poisson's ratio aimed at"}
  poisson_ratio_achieved: {optional: true, doc: "ensemble-mean Poisson's ratio of the calibrated model"}
  poisson_ratio_achieved_std: {optional: true, doc: "its ensemble standard deviation"}
  poisson_ratio_error: {optional: true, doc: "achieved / target − 1"}
  ucs_target: {unit: "Pa", optional: true, doc: "the UCS aimed at"}
  ucs_achieved: {unit: "Pa", optional: true, doc: "ensemble-mean UCS of the calibrated model"}
  ucs_achieved_std: {unit: "Pa", optional: true, doc: "its ensemble standard deviation"}
  ucs_error: {optional: true, doc: "achieved / target − 1"}
  tensile_strength_target: {unit: "Pa", optional: true, doc: "the tensile strength aimed at"}
  tensile_strength_achieved: {unit: "Pa", optional: true, doc: "ensemble-mean tensile strength of the calibrated model"}
  tensile_strength_achieved_std: {unit: "Pa", optional: true, doc: "its ensemble standard deviation"}
  tensile_strength_error: {optional: true, doc: "achieved / target − 1"}
