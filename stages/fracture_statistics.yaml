name: fracture_statistics
version: 2
doc: >-
  Fracture degree D (eq 12; total, tension, shear), the fracture field fD on
  a grid with its gradients, the literal fracture gradient DD and direction
  nDD (eqs 13–16, closed forms of docs/method.md, section 5), and the crack orientation
  from the area-weighted covariance of broken contact points, at a chosen
  state of a compression test; plus D(ε) along the whole test.
params:
  state: {type: enum, values: [end, strain, post_peak], default: post_peak, doc: "the state: the end of the run, an axial strain, or a post-peak axial microstrain (the paper's P1 at 258)"}
  strain: {type: float, min: 0, optional: true, doc: "axial strain of the state (state strain; dimensionless)"}
  microstrain: {type: float, unit: µε, min: 0, default: 258.0, doc: "axial microstrain of the post-peak state (state post_peak); must lie after the peak and before the run's end"}
  grid_nx: {type: int, min: 1, default: 50, doc: cells of the fD grid along x}
  grid_ny: {type: int, min: 1, default: 100, doc: cells of the fD grid along y}
  series_points: {type: int, min: 2, default: 200, doc: "strains at which D(ε) is tabulated"}
inputs:
  compression: {stage: [compression_test, tension_test, brazilian_test], doc: "the compression, tension or Brazilian test whose break events are analysed"}
outputs:
  field:
    doc: the fracture field fD on the grid nodes
    columns: {x: "f64, m", y: "f64, m", fd: "f64", grad_x: "f64, 1/m", grad_y: "f64, 1/m"}
  degree_series:
    doc: D(ε) along the whole test
    columns: {axial_strain: f64, fracture_degree: f64, fracture_degree_tension: f64, fracture_degree_shear: f64}
  broken:
    doc: the bonds broken at the state (for the fracture-field figure)
    columns: {xc: "f64, m", yc: "f64, m", nx: f64, ny: f64, area: "f64, m²", mode: "string: tension | shear", axial_strain: f64}
summary:
  fracture_degree: {doc: "D = Σ_broken a_c / A_t at the state (eq 12)"}
  fracture_degree_tension: {doc: "D of tensile breaks"}
  fracture_degree_shear: {doc: "D of shear breaks"}
  dd_x: {unit: "1/m²", doc: "DD_x, literal eq 15 closed form"}
  dd_y: {unit: "1/m²", doc: "DD_y"}
  ndd_x: {doc: "nDD_x, normalised (eq 16)"}
  ndd_y: {doc: "nDD_y"}
  crack_angle_deg: {unit: "deg", doc: "major axis of the area-weighted covariance of broken contact points, in [0, 180)"}
  anisotropy: {doc: "(λ1 − λ2)/(λ1 + λ2) of that covariance"}
  broken: {doc: "bonds broken at the state"}
  state_strain: {doc: "axial strain of the state analysed"}
  max_strain: {doc: "axial strain at the end of the test"}
  reference_area: {unit: "m²", doc: "A_t"}
  section: {doc: "the test's section"}
