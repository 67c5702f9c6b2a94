#!/usr/bin/env bash
# Regenerates data/experiment_curve.csv, the synthetic "experimental" curves
# of the default pipeline's G_f calibration: a twin experiment, i.e. the
# default pipeline's own G_f model (`gf_model`: notched direct tension,
# softening bond law, calibrated α) run at a known G_f* = 20 J/m² without
# stopping at the peak on OTHER packings of the same grading than the model
# uses (the model: seed 7 and its ensemble 1007, …, 5007). Like a lab's set of
# replicate specimens, the file holds one curve per packing (seeds given as
# arguments; default 99 98 97 96 95), numbered by its `specimen` column. The
# G_f stage must find G_f* again within its reported uncertainty.
#
#   bash data/make_experiment_curve.sh [SEED ...]   (BPMCAL, BPMCAL_STORE,
#   BPMCAL_PIPELINE, OUT honoured)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BPMCAL:-target/release/bpmcal}
pipeline=${BPMCAL_PIPELINE:-pipelines/default.yaml}
out=${OUT:-data/experiment_curve.csv}
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(99 98 97 96 95)
# The experiment's specimen and test: the pipeline's own (`tpack`,
# `gf_model`), on another packing seed, at G_f* and without stopping at the peak.
# Past the G_f stage's final strain: max(6e-4, 1.05 final_strain).
key_of() { sed -n "/^  $1:\$/,/^    $2:/p" "$pipeline" | sed -n "s/^    $2: //p"; }
with_of() { key_of "$1" with; }
xpack_of() { with_of tpack | sed "s/seed: [0-9]*/seed: $1/"; }
final=$(with_of gf | sed -n 's/.*final_strain: \([0-9.e+-]*\).*/\1/p')
max_strain=$(python3 -c "print(repr(max(6.0e-4, 1.05 * float('$final'))))")
truth_uses=$(key_of gf_model uses)
truth_with=$(with_of gf_model | sed "s/fracture_energy: [0-9.e+-]*/fracture_energy: 20.0/; s/}\$/, stop_drop: 1.0e-6, max_strain: $max_strain}/")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# The pipeline up to the G_f stage plus one `truth` stage per seed.
sed '/^  gf:$/,$d' "$pipeline" > "$tmp/truth.yaml"
for seed in "${seeds[@]}"; do
  cat >> "$tmp/truth.yaml" <<YAML
  xpack$seed:
    uses: packing
    with: $(xpack_of "$seed")
  truth$seed:
    uses: $truth_uses
    inputs: $(key_of gf_model inputs | sed "s/packing: tpack/packing: xpack$seed/")
    with: $truth_with
YAML
done
"$bin" run "$tmp/truth.yaml" --json --store "${BPMCAL_STORE:-.bpmcal}" > "$tmp/run.json"
{
  echo "# SYNTHETIC experimental curves (not lab data): the G_f model (\`gf_model\`, $truth_uses) of $pipeline"
  echo "# at G_f = 20 J/m^2 (twin experiment) on packing seeds ${seeds[*]},"
  echo "# one specimen each, numbered 0.. by the specimen column; made by data/make_experiment_curve.sh."
  echo "# strain: axial strain (dimensionless); stress: axial stress in Pa."
  echo "specimen,strain,stress"
  k=0
  for seed in "${seeds[@]}"; do
    series=$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print([s for s in d["stages"] if s["instance"]==sys.argv[2]][0]["outputs"]["series"])' "$tmp/run.json" "truth$seed")
    "$bin" export "$series" --columns axial_strain,axial_stress | grep -v '^#' | tail -n +2 | sed "s/^/$k,/"
    k=$((k + 1))
  done
} > "$out.tmp"
mv "$out.tmp" "$out"
echo "wrote $out ($(wc -l < "$out") lines, ${#seeds[@]} specimens)"
