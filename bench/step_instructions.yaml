# Instructions per DEM step, a count this virtual machine's slow phases do
# not move (valgrind's callgrind counts instructions, not seconds): the bench
# specimen of `bpmcal bench --only compression` (13 097 disks, 30 901 bonds,
# seed 3), 300 steps of the compression test on one thread, only inside
# Engine::step:
#   RAYON_NUM_THREADS=1 valgrind --tool=callgrind --toggle-collect='*Engine*step*' \
#     --callgrind-out-file=cg.out bpmcal run bench/step_instructions.yaml --store /tmp/cg
#   callgrind_annotate cg.out | head -30
# Start from a fresh store: a cached run executes nothing.
stages:
  bpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.228e-3, r_max: 0.422e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}
  compression:
    uses: compression_test
    inputs: {packing: bpack}
    with: {alpha: 0.88, nu: 0.22, platen_velocity: 0.05, ramp_time: 0.0, max_steps: 300}
