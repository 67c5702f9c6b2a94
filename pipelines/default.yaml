# The embedded default pipeline: every stage that exists, small enough to
# finish in about a minute on 2 cores. `bpmcal run` runs it.
name: default
params:
  E: 30.0e9
  nu: 0.3
stages:
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 50, ny: 57, radius: 1.0e-3, tol: 1.0e-6}
  pack:
    uses: packing
    with: {method: random, distribution: constant, count: 2000, packing_fraction: 1.0, width: 0.1, height: 0.1}
