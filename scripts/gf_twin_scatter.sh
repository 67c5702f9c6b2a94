#!/usr/bin/env bash
# The scatter of a G_f twin over the "experiment's" packing: the default
# pipeline's G_f calibration (notched direct tension, softening bond law,
# ensemble of 3 model packings, seeds 7/1007/2007) against synthetic
# experiments made by the same model at G_f* = 20 J/m² on other packings of
# the same grading (seeds given as arguments; default 99 98 97 96 95).
# Prints one line per experiment seed: G_f ± σ, the error in σ, and the
# fraction of seeds within 1σ and 2σ. One store for all, so the model's
# ensemble runs that coincide are computed once.
#
#   bash scripts/gf_twin_scatter.sh [SEED ...]      (BPMCAL, BPMCAL_STORE honoured)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BPMCAL:-target/release/bpmcal}
store=${BPMCAL_STORE:-.bpmcal}
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(99 98 97 96 95)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/data"
printf 'seed,gf,gf_std,evaluations\n' > "$tmp/rows.csv"
for seed in "${seeds[@]}"; do
  # the experiment: the default pipeline's model on packing `seed`
  sed '/^  gf:$/,$d' pipelines/default.yaml > "$tmp/truth.yaml"
  cat >> "$tmp/truth.yaml" <<YAML
  xpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.05, height: 0.05, seed: $seed}
  truth:
    uses: tension_test
    inputs: {packing: xpack, alpha_fit: alpha}
    with: {E: "\${E}", nu: "\${nu}", bond_law: softening, fracture_energy: 20.0, platen_velocity: 0.01, notch_depth: 0.01, stop_drop: 1.0e-6, max_strain: 6.0e-4}
YAML
  series=$("$bin" run "$tmp/truth.yaml" --target truth --json --store "$store" |
    python3 -c 'import json,sys; d=json.load(sys.stdin); print([s for s in d["stages"] if s["instance"]=="truth"][0]["outputs"]["series"])')
  { echo "strain,stress"; "$bin" export "$series" --columns axial_strain,axial_stress | grep -v '^#' | tail -n +2; } > "$tmp/data/experiment_curve.csv"
  # the calibration: the default pipeline with this curve
  sed "s#curve: ../data/experiment_curve.csv#curve: $tmp/data/experiment_curve.csv#" pipelines/default.yaml > "$tmp/gf.yaml"
  "$bin" run "$tmp/gf.yaml" --target gf --json --store "$store" |
    python3 -c "import json,sys; d=json.load(sys.stdin); g=[s for s in d['stages'] if s['instance']=='gf'][0]['summary']; print('$seed,%r,%r,%d' % (g['gf'], g['gf_std'], g['evaluations']))" >> "$tmp/rows.csv"
  tail -1 "$tmp/rows.csv"
done
python3 - "$tmp/rows.csv" <<'PY'
import csv, sys, statistics as st
rows = list(csv.DictReader(open(sys.argv[1])))
star = 20.0
z = [abs(float(r["gf"]) - star) / float(r["gf_std"]) for r in rows]
for r, zz in zip(rows, z):
    print(f"seed {r['seed']}: G_f {float(r['gf']):.2f} ± {float(r['gf_std']):.2f} J/m² "
          f"({100 * float(r['gf_std']) / float(r['gf']):.0f} %), off by {zz:.2f} σ, {r['evaluations']} evaluations")
g = [float(r["gf"]) for r in rows]
print(f"{len(rows)} experiments: mean G_f {st.mean(g):.2f}, spread {st.stdev(g) if len(g) > 1 else 0:.2f} J/m², "
      f"mean reported σ {st.mean(float(r['gf_std']) for r in rows):.2f}; within 1σ {sum(x <= 1 for x in z)}/{len(z)}, "
      f"within 2σ {sum(x <= 2 for x in z)}/{len(z)}")
PY
