#!/usr/bin/env bash
# Regenerates data/experiment_curve.csv, the synthetic "experimental" curve
# of the default pipeline's G_f calibration: a twin experiment, i.e. the
# default pipeline's own G_f model `gf_model` (packing `cpack`, calibrated α)
# run at a known G_f* = 0.5 J/m² to axial strain 4e-4 without stopping at the
# peak. The G_f stage must find G_f* again (within the measured noise).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BPMCAL:-target/release/bpmcal}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# The default pipeline plus a `truth` stage (the same model at G_f*).
sed '/^  gf:$/,$d' pipelines/default.yaml > "$tmp/truth.yaml"
cat >> "$tmp/truth.yaml" <<'YAML'
  truth:
    uses: compression_test
    inputs: {packing: cpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", platen_velocity: 0.05, ramp_time: 0.0, fracture_energy: 0.5, stop_drop: 1.0e-6, max_strain: 4.0e-4}
YAML
series=$("$bin" run "$tmp/truth.yaml" --target truth --json --store "${BPMCAL_STORE:-.bpmcal}" |
  python3 -c 'import json,sys; d=json.load(sys.stdin); print([s for s in d["stages"] if s["instance"]=="truth"][0]["outputs"]["series"])')
{
  echo "# SYNTHETIC experimental curve (not lab data): bpmcal's default compression model"
  echo "# run at G_f = 0.5 J/m^2 (twin experiment), made by data/make_experiment_curve.sh."
  echo "# strain: axial strain (dimensionless, compression positive); stress: axial stress in Pa."
  "$bin" export "$series" --columns axial_strain,axial_stress | grep -v '^#' | sed '1s/.*/strain,stress/'
} > data/experiment_curve.csv
echo "wrote data/experiment_curve.csv ($(wc -l < data/experiment_curve.csv) lines)"
