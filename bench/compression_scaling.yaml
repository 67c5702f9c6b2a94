# The paper's compression specimen (section 5) for the thread-scaling measurement:
#   RAYON_NUM_THREADS=1 bpmcal run bench/compression_scaling.yaml --store /tmp/s1
#   RAYON_NUM_THREADS=2 bpmcal run bench/compression_scaling.yaml --store /tmp/s2
# then compare `bond_steps_per_s` (bpmcal show ... compression). α = 0.88 is the
# exact α of this packing from pipelines/paper.yaml's α fit.
stages:
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.228e-3, r_max: 0.422e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 5}
  compression:
    uses: compression_test
    inputs: {packing: cpack}
    with: {alpha: 0.88, nu: 0.22, platen_velocity: 0.05}
