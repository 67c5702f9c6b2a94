#!/usr/bin/env bash
# The scatter of model_calibration's G_f twin (tests/stages_model_calibration.rs,
# a_twin_with_a_fracture_curve...) over the "lab" specimen: the same softening
# model (σ_b* = 3 MPa, c* = 6 MPa, G_f* = 20 J/m²) gives the lab's direct
# tensile strength (packings 91, 92) and its notched tension curve from packing
# SEED; the calibration runs on packings 7, 8 (strengths) and 17 (G_f). Prints
# one line per seed (G_f ± σ, off by how many σ, σ_b, rounds, DEM runs, wall
# time) and the fraction within 1σ and 2σ. One store for all seeds.
#
#   bash scripts/model_gf_twin_scatter.sh [SEED ...]   (default 99 98 97 96 95; BPMCAL, BPMCAL_STORE honoured;
#   FRACTURE_PACKINGS sets the G_f ensemble, default 6)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${BPMCAL:-target/release/bpmcal}")
store=$(realpath -m "${BPMCAL_STORE:-.bpmcal}")
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(99 98 97 96 95)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fine() { # name seeds
  printf '  %s:\n    uses: packing\n    with: {method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895, width: 0.03, height: 0.03}\n    sweep: {seed: [%s]}\n' "$1" "$2"
}
bond="alpha: 1.0, nu: 0.2, tensile_strength: 3.0e6, cohesion: 6.0e6, bond_law: softening, fracture_energy: 20.0, platen_velocity: 0.01"
notched="notch_depth: 0.006, stop_drop: 1.0e-6, max_strain: 9.0e-4"
printf 'seed,gf,gf_std,tensile_strength,rounds,dem_runs,wall_s\n' > "$tmp/rows.csv"
for seed in "${seeds[@]}"; do
  d="$tmp/$seed"; mkdir -p "$d"
  { echo "stages:"; fine xpack "$seed"; fine labrect "91, 92"
    printf '  truth:\n    uses: tension_test\n    inputs: {packing: xpack}\n    with: {%s, %s}\n' "$bond" "$notched"
    printf '  labpull:\n    uses: tension_test\n    inputs: {packing: labrect}\n    with: {%s}\n' "$bond"; } > "$d/lab.yaml"
  "$bin" run "$d/lab.yaml" --json --store "$store" > "$d/lab.json"
  read -r series target < <(python3 -c '
import json, sys
d = json.load(open(sys.argv[1]))
s = {x["instance"]: x for x in d["stages"]}
pulls = [x["summary"]["peak_stress"] for k, x in s.items() if k.startswith("labpull")]
print(s["truth"]["outputs"]["series"], repr(sum(pulls) / len(pulls)))' "$d/lab.json")
  "$bin" export "$series" --columns axial_strain,axial_stress | sed '1s/.*/strain,stress/' > "$d/curve.csv"
  { echo "stages:"; fine mrect "7, 8"; fine fpack 17
    printf '  cal:\n    uses: model_calibration\n    inputs: {compression: mrect, fracture: fpack}\n    with: {target_tensile_strength: %s, tensile_test: direct, cohesion_ratio_start: 2.0, nu_start: 0.2, packings: 2, platen_velocity: 0.01, fracture_curve: curve.csv, fracture_final_strain: 9.0e-4, fracture_notch_depth: 0.006, gf_low: 5.0, gf_high: 60.0, fracture_packings: %s}\n' "$target" "${FRACTURE_PACKINGS:-6}"; } > "$d/cal.yaml"
  if ! "$bin" run "$d/cal.yaml" --json --store "$store" > "$d/cal.json" 2> "$d/cal.err"; then
    echo "seed $seed: the calibration failed: $(tail -1 "$d/cal.err")"
    continue
  fi
  python3 -c "import json,sys; d=json.load(open('$d/cal.json')); g=[s for s in d['stages'] if s['instance']=='cal'][0]['summary']; print('$seed,%r,%r,%r,%d,%d,%.1f' % (g['fracture_energy'], g['fracture_energy_std'], g['tensile_strength'], g['fracture_rounds'], g['dem_runs'], g['wall_s']))" >> "$tmp/rows.csv"
  tail -1 "$tmp/rows.csv"
done
python3 - "$tmp/rows.csv" <<'PY'
import csv, sys, statistics as st
rows = list(csv.DictReader(open(sys.argv[1])))
z = [abs(float(r["gf"]) - 20.0) / float(r["gf_std"]) for r in rows]
for r, zz in zip(rows, z):
    print(f"seed {r['seed']}: G_f {float(r['gf']):.2f} ± {float(r['gf_std']):.2f} J/m² ({100 * float(r['gf_std']) / float(r['gf']):.1f} %), "
          f"off by {zz:.2f} σ; σ_b {float(r['tensile_strength']) / 1e6:.3f} MPa ({100 * (float(r['tensile_strength']) / 3e6 - 1):+.1f} %); "
          f"{r['rounds']} rounds, {r['dem_runs']} DEM runs, {float(r['wall_s']):.0f} s")
g = [float(r["gf"]) for r in rows]
print(f"{len(rows)} lab specimens: mean G_f {st.mean(g):.2f}, spread {st.stdev(g) if len(g) > 1 else 0:.2f} J/m², "
      f"mean reported σ {st.mean(float(r['gf_std']) for r in rows):.2f}; within 1σ {sum(x <= 1 for x in z)}/{len(z)}, within 2σ {sum(x <= 2 for x in z)}/{len(z)}")
PY
