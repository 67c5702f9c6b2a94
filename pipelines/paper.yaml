# The paper's calibration (section 2, docs/method.md, section 1) and fracture study
# (sections 3-5): the five packing cases, 36 packings, the FEM reference, the
# elastic runs, the α fit with its verification.
#
# Deviations from the paper, each because the paper's value cannot give a
# connected network (docs/method.md, section 1.7: below the jamming fraction φ ≈ 0.84 a
# relaxed random packing of equal disks has no contacts):
# - case 2 counts start at 5400 (φ = 0.899) instead of 5000 (φ = 0.833;
#   5200, φ = 0.866, is still refused as unjammed);
# - case 4 radii span 0.69 … 0.79 mm (φ = 0.897 … 1.176) instead of
#   0.67 … 0.82 mm (φ = 0.846 … 1.267: below jamming, and above the packing
#   stage's φ ≤ 1.2 limit).
name: paper
params:
  E: 30.0e9
  nu: 0.3
  pressure: 1.0e6
  W: 0.1
  H: 0.1
  tol: 0.0
stages:
  # Case 1: total particle area = sample area (φ = 1), radius and count varied.
  case1:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: "${W}", height: "${H}", tol: "${tol}"}
    sweep: {count: [200, 500, 1000, 2000, 3000, 4000, 6000, 8000, 10000, 20000, 30000, 50000]}
  # Case 2: radius fixed 0.728 mm, count varied.
  case2:
    uses: packing
    with: {method: random, distribution: constant, radius: 0.728e-3, width: "${W}", height: "${H}", tol: "${tol}"}
    sweep: {count: [5400, 5700, 6000, 6300, 6600, 7000]}
  # Case 3: radius 0.728 mm and count 6000, arrangement varied.
  case3:
    uses: packing
    with: {method: random, distribution: constant, radius: 0.728e-3, count: 6000, width: "${W}", height: "${H}", tol: "${tol}"}
    sweep: {seed: [11, 12, 13, 14, 15, 16]}
  # Case 4: count 6000, radius varied.
  case4:
    uses: packing
    with: {method: random, distribution: constant, count: 6000, width: "${W}", height: "${H}", tol: "${tol}"}
    sweep: {radius: [0.69e-3, 0.71e-3, 0.73e-3, 0.75e-3, 0.77e-3, 0.79e-3]}
  # Case 5: radius uniform with mean 0.7 mm, standard deviation 0 … 0.35 mm, φ = 1.
  case5:
    uses: packing
    with: {method: random, distribution: uniform_mean_std, r_mean: 0.7e-3, packing_fraction: 1.0, width: "${W}", height: "${H}", tol: "${tol}"}
    sweep: {r_std: [0.0, 0.07e-3, 0.14e-3, 0.21e-3, 0.28e-3, 0.35e-3]}
  # The continuum reference under the same boundary conditions as the
  # elastic runs (roller bottom, uniform pressure): exactly σ²(1−ν²)A/(2E).
  fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", width: "${W}", height: "${H}", bottom: roller, triangles: 91612}
  # The paper's own set-up, fixed bottom (docs/method.md: 0.14802 extrapolated), for the report.
  fem_fixed:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", width: "${W}", height: "${H}", bottom: fixed, triangles: 91612}
  el1: {uses: elastic_run, inputs: {packing: case1}, with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}}
  el2: {uses: elastic_run, inputs: {packing: case2}, with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}}
  el3: {uses: elastic_run, inputs: {packing: case3}, with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}}
  el4: {uses: elastic_run, inputs: {packing: case4}, with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}}
  el5: {uses: elastic_run, inputs: {packing: case5}, with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}}
  alpha:
    uses: alpha_fit
    inputs: {elastic: [el1, el2, el3, el4, el5], fem: fem}
  # The calibration for the compression test. The paper calibrates at
  # ν = 0.3 (section 2) but tests at ν = 0.22 (section 5); α is an energy
  # ratio for one material (eq 6's Ks depends on ν, L_e on 1 − ν²), so the
  # test takes α from a fit at its own ν: case 3's six arrangements again,
  # with their FEM reference, at ν = 0.22.
  fem_c:
    uses: fem_reference
    with: {E: "${E}", nu: 0.22, pressure: "${pressure}", width: "${W}", height: "${H}", bottom: roller, triangles: 91612}
  el3_c: {uses: elastic_run, inputs: {packing: case3}, with: {E: "${E}", nu: 0.22, pressure: "${pressure}", bottom: roller}}
  alpha_c:
    uses: alpha_fit
    inputs: {elastic: el3_c, fem: fem_c}
    with: {verify: false}
  # Section 5: the uniaxial compression test. 10 cm × 5 cm, r uniform
  # 0.228–0.422 mm at φ = 0.895 (≈ 13 100 particles), ρ 2500, E 30 GPa,
  # ν 0.22, σ_t = c = 3 MPa, φ = 30°, calibrated stiffness (the specimen's
  # grading and φ lie outside alpha_c's validated range, so its α is its own
  # exact L_p/L_e under the test's platen load), quasi-static loading (the
  # default platen speed and ramp; the paper's loading rate is not given).
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.228e-3, r_max: 0.422e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 5}
  compression:
    uses: compression_test
    inputs: {packing: cpack, alpha_fit: alpha_c}
    with: {E: "${E}", nu: 0.22, density: 2500.0, tensile_strength: 3.0e6, cohesion: 3.0e6, friction_angle: 30.0, stop_drop: 0.7}
  # The fracture field after the peak. The paper's P1 is at 258 µε past a
  # peak near 200 µε; under quasi-static loading this model peaks earlier
  # (≈ 115 µε at 3.6 MPa), so the state is the end of the run (stress
  # dropped to 70 % of the peak).
  fracture:
    uses: fracture_statistics
    inputs: {compression: compression}
    with: {state: end}
