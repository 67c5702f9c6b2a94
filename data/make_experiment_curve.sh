#!/usr/bin/env bash
# Regenerates data/experiment_curve.csv, the synthetic "experimental" curve
# of the default pipeline's G_f calibration: a twin experiment, i.e. the
# default pipeline's own G_f model (`gf_model`: direct tension, softening
# bond law, calibrated α) run on ANOTHER packing of the same grading (seed 99
# instead of 7) at a known G_f* = 20 J/m², without stopping at the peak. The
# G_f stage must find G_f* again within its reported uncertainty.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BPMCAL:-target/release/bpmcal}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# The default pipeline plus a `truth` stage (the same model at G_f*).
sed '/^  gf:$/,$d' pipelines/default.yaml > "$tmp/truth.yaml"
cat >> "$tmp/truth.yaml" <<'YAML'
  xpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.05, height: 0.05, seed: 99}
  truth:
    uses: tension_test
    inputs: {packing: xpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", bond_law: softening, fracture_energy: 20.0, platen_velocity: 0.01, notch_depth: 0.01, stop_drop: 1.0e-6, max_strain: 6.0e-4}
YAML
series=$("$bin" run "$tmp/truth.yaml" --target truth --json --store "${BPMCAL_STORE:-.bpmcal}" |
  python3 -c 'import json,sys; d=json.load(sys.stdin); print([s for s in d["stages"] if s["instance"]=="truth"][0]["outputs"]["series"])')
{
  echo "# SYNTHETIC experimental curve (not lab data): bpmcal's default G_f model (direct tension,"
  echo "# softening bond law) on packing seed 99 at G_f = 20 J/m^2 (twin experiment),"
  echo "# made by data/make_experiment_curve.sh."
  echo "# strain: axial strain (dimensionless, tension positive); stress: axial stress in Pa."
  "$bin" export "$series" --columns axial_strain,axial_stress | grep -v '^#' | sed '1s/.*/strain,stress/'
} > data/experiment_curve.csv
echo "wrote data/experiment_curve.csv ($(wc -l < data/experiment_curve.csv) lines)"
