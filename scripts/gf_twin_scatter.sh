#!/usr/bin/env bash
# The scatter of a G_f twin over the "experiment": the default pipeline's G_f
# calibration (notched direct tension, softening bond law, ensemble of 6
# model packings) against synthetic experiments made by the same model at
# G_f* = 20 J/m² on other packings of the same grading
# (data/make_experiment_curve.sh). Each argument is one experiment: a
# comma-separated set of packing seeds, one specimen each (a single seed is a
# one-specimen experiment). `SEEDS:M` also moves the model's template
# packing to seed M, so its ensemble (M, M+1000, ...) is another draw too:
# experiments that share one ensemble share its error, and only independent
# ensembles measure the calibration's scatter. The default: four sets of five
# specimens, each against its own ensemble (template seeds 7, 8, 9, 10).
# Prints one line per experiment (G_f ± σ, the error in σ, the specimens'
# spread and the model's σ_A) and the fraction within 1σ and 2σ and with
# σ ≤ 10 %. One store for all, so runs that coincide are computed once.
#
#   bash scripts/gf_twin_scatter.sh [SEED[,SEED...][:MODEL_SEED] ...]
#   (BPMCAL, BPMCAL_STORE, BPMCAL_PIPELINE honoured)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BPMCAL:-target/release/bpmcal}
export BPMCAL=$bin BPMCAL_STORE=${BPMCAL_STORE:-.bpmcal}
pipeline=${BPMCAL_PIPELINE:-pipelines/default.yaml}
export BPMCAL_PIPELINE=$pipeline
sets=("$@")
[ ${#sets[@]} -gt 0 ] || sets=(99,98,97,96,95:7 94,93,92,91,90:8 89,88,87,86,85:9 84,83,82,81,80:10)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf 'seeds,gf,gf_std,evaluations,a_1_spread,a_noise,slope\n' > "$tmp/rows.csv"
for arg in "${sets[@]}"; do
  set=${arg%%:*}
  model=""
  [ "$set" = "$arg" ] || model=${arg#*:}
  # the experiment: the pipeline's model on the packings of `set`
  OUT="$tmp/experiment_curve.csv" bash data/make_experiment_curve.sh ${set//,/ } > /dev/null
  # the calibration: the pipeline with these curves (and its template
  # packing at seed `model`, when given)
  sed "s#curve: [^,]*,#curve: $tmp/experiment_curve.csv,#" "$pipeline" > "$tmp/gf.yaml"
  if [ -n "$model" ]; then
    python3 - "$tmp/gf.yaml" "$model" <<'PY'
import re, sys
p, seed = sys.argv[1], sys.argv[2]
text = open(p).read()
head, sep, rest = text.partition("  tpack:")
body, n = re.subn(r"seed: \d+", f"seed: {seed}", rest, count=1)
assert sep and n == 1, "the pipeline has no `tpack` stage with a seed"
open(p, "w").write(head + sep + body)
PY
    set="$set (model seed $model)"
  fi
  "$bin" run "$tmp/gf.yaml" --target gf --json --store "$BPMCAL_STORE" |
    python3 -c "import json,sys; d=json.load(sys.stdin); g=[s for s in d['stages'] if s['instance']=='gf'][0]['summary']; print('${set//,/ },%r,%r,%d,%r,%r,%r' % (g['gf'], g['gf_std'], g['evaluations'], g.get('a_1_spread', float('nan')), g['a_noise'], g['slope']))" >> "$tmp/rows.csv"
  tail -1 "$tmp/rows.csv"
done
python3 - "$tmp/rows.csv" <<'PY'
import csv, sys, statistics as st
rows = list(csv.DictReader(open(sys.argv[1])))
star = 20.0
z = [abs(float(r["gf"]) - star) / float(r["gf_std"]) for r in rows]
for r, zz in zip(rows, z):
    print(f"seeds {r['seeds']}: G_f {float(r['gf']):.2f} ± {float(r['gf_std']):.2f} J/m² "
          f"({100 * float(r['gf_std']) / float(r['gf']):.1f} %), off by {zz:.2f} σ, {r['evaluations']} evaluations; "
          f"the specimens' spread {float(r['a_1_spread']):.1f}, the model's σ_A {float(r['a_noise']):.1f} J/m³, slope {float(r['slope']):.2f} J/m³ per J/m²")
g = [float(r["gf"]) for r in rows]
print(f"{len(rows)} experiments: mean G_f {st.mean(g):.2f}, spread {st.stdev(g) if len(g) > 1 else 0:.2f} J/m², "
      f"RMS error {(sum((x - star) ** 2 for x in g) / len(g)) ** 0.5:.2f} J/m², σ ≤ 10 % in {sum(float(r['gf_std']) <= 0.1 * float(r['gf']) for r in rows)}/{len(rows)}, "
      f"mean reported σ {st.mean(float(r['gf_std']) for r in rows):.2f}; within 1σ {sum(x <= 1 for x in z)}/{len(z)}, "
      f"within 2σ {sum(x <= 2 for x in z)}/{len(z)}")
PY
