#!/usr/bin/env python3
"""Twin experiments of model_calibration (docs/method.md, section 4.5).

A "lab" made by bpmcal itself: chosen micro-parameters (alpha, the stiffness
formula's nu, bond tensile strength sigma_b, cohesion c) measured on one set
of packings (E and nu by static solves of the compression specimens, UCS by
compression_test, the tensile strength by tension_test or brazilian_test).
Those numbers are the targets of a calibration on other packings. The
calibrated material is then run on the lab's own packings (the tests it was
fitted to, and the tensile test it was not) and on a larger specimen next
to the chosen micro-parameters. Each set uses its own seeds; the last table
is the scatter of the recovered micro-parameters over the sets.

    python3 scripts/model_twin.py [--sets 3] [--packings 24]
        [--elastic-packings 320] [--tensile-test direct|brazilian]
        [--sigma-b 5e6] [--cohesion 7.5e6] [--nu 0.2] [--alpha 1.0]
        [--restarts true|false] [--json FILE]

--json writes every set's numbers (lab values, the calibration's summary,
the micro-parameters' relative errors, the transfer checks) for a test.

BPMCAL (binary, default target/release/bpmcal) and BPMCAL_STORE (default
.bpmcal) are honoured. Python standard library only.
"""

import argparse
import json
import math
import os
import statistics as st
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.abspath(os.environ.get("BPMCAL", os.path.join(ROOT, "target/release/bpmcal")))
STORE = os.path.abspath(os.environ.get("BPMCAL_STORE", os.path.join(ROOT, ".bpmcal")))

GRAINS = "method: random, distribution: uniform, r_min: 0.3e-3, r_max: 0.55e-3, packing_fraction: 0.895"
RECT = f"{{{GRAINS}, width: 0.015, height: 0.03}}"
DISC = f"{{shape: disc, diameter: 0.02, {GRAINS}}}"
LARGE = f"{{{GRAINS}, width: 0.03, height: 0.06}}"


def packing(name, shape, seeds):
    s = ", ".join(str(k) for k in seeds)
    return f"  {name}:\n    uses: packing\n    with: {shape}\n    sweep: {{seed: [{s}]}}\n"


def stage(name, uses, inputs, with_):
    return f"  {name}:\n    uses: {uses}\n    inputs: {{{inputs}}}\n    with: {{{with_}}}\n"


def run(yaml_text, path):
    with open(path, "w") as f:
        f.write("stages:\n" + yaml_text)
    t = time.time()
    p = subprocess.run([BIN, "run", path, "--store", STORE, "--json"], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{path}: bpmcal run failed:\n{p.stderr[-3000:]}")
    d = json.loads(p.stdout)
    return {s["instance"]: s for s in d["stages"]}, time.time() - t


def mean_of(stages, name, key):
    v = [s["summary"][key] for k, s in stages.items() if k == name or k.startswith(name + "[")]
    return st.mean(v), (st.stdev(v) / math.sqrt(len(v)) if len(v) > 1 else 0.0)


def one_set(k, a, tmp):
    n, ne = a.packings, a.elastic_packings
    lab_seeds = [10000 * k + i for i in range(1, ne + 1)]
    model_seeds = [10000 * k + 5000 + i for i in range(1, ne + 1)]
    large_seeds = [10000 * k + 9000 + i for i in range(1, a.large + 1)]
    elastic = f"E: 30.0e9, alpha: {a.alpha}, nu: {a.nu}"
    chosen = f"{elastic}, tensile_strength: {a.sigma_b:e}, cohesion: {a.cohesion:e}"
    v = f"platen_velocity: {a.platen_velocity}"
    lab = (
        packing("lrect", RECT, lab_seeds)
        + packing("lrects", RECT, lab_seeds[:n])
        + packing("ldisc", DISC, lab_seeds[:n])
        + stage("lel", "elastic_run", "packing: lrect", f"{elastic}, load: platen, bottom: roller")
        + stage("lucs", "compression_test", "packing: lrects", f"{chosen}, {v}")
        + stage("ldt", "tension_test", "packing: lrects", f"{chosen}, {v}")
        + stage("lbra", "brazilian_test", "packing: ldisc", f"{chosen}, {v}")
    )
    labs, lab_s = run(lab, os.path.join(tmp, f"lab{k}.yaml"))
    lab_values = {
        "youngs_modulus": mean_of(labs, "lel", "effective_modulus"),
        "poisson_ratio": mean_of(labs, "lel", "poisson_ratio"),
        "ucs": mean_of(labs, "lucs", "peak_stress"),
        "direct": mean_of(labs, "ldt", "peak_stress"),
        "brazilian": mean_of(labs, "lbra", "tensile_strength_measured"),
    }
    tensile = lab_values[a.tensile_test][0]
    cal_stage = stage(
            "cal",
            "model_calibration",
            "compression: mrect, brazilian: mdisc",
            f"target_youngs_modulus: {lab_values['youngs_modulus'][0]:e}, "
            f"target_poisson_ratio: {lab_values['poisson_ratio'][0]!r}, "
            f"target_ucs: {lab_values['ucs'][0]:e}, target_tensile_strength: {tensile:e}, "
            f"tensile_test: {a.tensile_test}, poisson_ratio_tolerance: {a.poisson_ratio_tolerance}, "
            f"E: 30.0e9, packings: {n}, elastic_packings: {ne}, restarts: {a.restarts}, {v}",
        )
    models = packing("mrect", RECT, model_seeds) + packing("mdisc", DISC, model_seeds[:n])
    cals, cal_s = run(models + cal_stage, os.path.join(tmp, f"cal{k}.yaml"))
    c = cals["cal"]["summary"]
    # The calibrated material end to end: on the lab's packings, and on a
    # larger specimen next to the chosen micro-parameters.
    check = (
        models
        + cal_stage
        + packing("lrects", RECT, lab_seeds[:n])
        + packing("ldisc", DISC, lab_seeds[:n])
        + packing("big", LARGE, large_seeds)
        + stage("tucs", "compression_test", "packing: lrects, material: cal", v)
        + stage("tdt", "tension_test", "packing: lrects, material: cal", v)
        + stage("tbra", "brazilian_test", "packing: ldisc, material: cal", v)
        + stage("bigtrue", "compression_test", "packing: big", f"{chosen}, {v}")
        + stage("bigcal", "compression_test", "packing: big, material: cal", v)
        + stage("bigtruedt", "tension_test", "packing: big", f"{chosen}, {v}")
        + stage("bigcaldt", "tension_test", "packing: big, material: cal", v)
    )
    checks, check_s = run(check, os.path.join(tmp, f"check{k}.yaml"))
    return lab_values, c, checks, (lab_s, cal_s, check_s)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", type=int, default=3)
    ap.add_argument("--packings", type=int, default=24)
    ap.add_argument("--elastic-packings", type=int, default=320)
    ap.add_argument("--large", type=int, default=4, help="larger (3 x 6 cm) specimens of the size check")
    ap.add_argument("--tensile-test", choices=["direct", "brazilian"], default="direct")
    ap.add_argument("--sigma-b", type=float, default=5e6)
    ap.add_argument("--cohesion", type=float, default=7.5e6)
    ap.add_argument("--nu", type=float, default=0.2)
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--poisson-ratio-tolerance", type=float, default=0.005)
    ap.add_argument("--platen-velocity", type=float, default=0.01)
    ap.add_argument(
        "--restarts",
        choices=["true", "false"],
        default="true",
        help="model_calibration's shared-prefix restarts (same results, fewer steps)",
    )
    ap.add_argument("--json", help="also write the numbers as JSON to this file")
    a = ap.parse_args()
    report = []
    chosen = {"alpha": a.alpha, "nu": a.nu, "tensile_strength": a.sigma_b, "cohesion": a.cohesion}
    errors = {k: [] for k in chosen}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(a.sets):
            lab, c, chk, secs = one_set(k, a, tmp)
            entry = {"lab": {key: v[0] for key, v in lab.items()}, "calibration": c, "errors": {}, "transfer": {}, "large": {},
                     "wall_s": dict(zip(["lab", "calibration", "checks"], secs))}
            report.append(entry)
            print(f"\n## set {k + 1} (lab seeds {10000 * k + 1}…, model seeds {10000 * k + 5001}…)\n")
            print(
                f"converged {c['converged']}; {c['dem_runs']} DEM runs, {c['static_solves']} static solves; "
                f"wall: lab {secs[0]:.0f} s, calibration {secs[1]:.0f} s, checks {secs[2]:.0f} s"
                + (f"; unmet: {c['unmet']}" if "unmet" in c else "")
            )
            print("\n| | lab (mean ± s.e.) | calibrated, own packings | calibrated material on the lab's packings |")
            print("|---|---|---|---|")
            rows = [
                ("in-plane E (GPa)", "youngs_modulus", 1e9, "youngs_modulus_achieved", ("tucs", "youngs_modulus")),
                ("in-plane ν", "poisson_ratio", 1, "poisson_ratio_achieved", ("tucs", "poisson_ratio")),
                ("UCS (MPa)", "ucs", 1e6, "ucs_achieved", ("tucs", "peak_stress")),
                ("direct σ_t (MPa)", "direct", 1e6, "tensile_strength_achieved" if a.tensile_test == "direct" else None, ("tdt", "peak_stress")),
                ("Brazilian σ_t (MPa)", "brazilian", 1e6, "tensile_strength_achieved" if a.tensile_test == "brazilian" else None, ("tbra", "tensile_strength_measured")),
            ]
            for label, key, unit, achieved, (tn, tk) in rows:
                m, se = lab[key]
                own = f"{c[achieved] / unit:.4g} ({c[achieved] / m - 1:+.1%})" if achieved else "not fitted"
                t, _ = mean_of(chk, tn, tk)
                entry["transfer"][key] = t / m - 1
                print(f"| {label} | {m / unit:.4g} ± {se / unit:.2g} | {own} | {t / unit:.4g} ({t / m - 1:+.1%}) |")
            print("\n| micro-parameter | chosen | calibrated ± σ | error |")
            print("|---|---|---|---|")
            for name, std in [("alpha", "alpha_std"), ("nu", "nu_std"), ("tensile_strength", "tensile_strength_std"), ("cohesion", "cohesion_std")]:
                e = c[name] / chosen[name] - 1
                errors[name].append(e)
                entry["errors"][name] = e
                s = c.get(std)
                s = f" ± {s:.3g}" if isinstance(s, (int, float)) and math.isfinite(s) else ""
                print(f"| {name} | {chosen[name]:.4g} | {c[name]:.4g}{s} | {e:+.1%} |")
            print("\n| larger specimen (3 × 6 cm) | chosen micro-parameters | calibrated material | difference |")
            print("|---|---|---|---|")
            for label, key, unit, tn, cn in [
                ("UCS (MPa)", "peak_stress", 1e6, "bigtrue", "bigcal"),
                ("E (GPa)", "youngs_modulus", 1e9, "bigtrue", "bigcal"),
                ("ν", "poisson_ratio", 1, "bigtrue", "bigcal"),
                ("direct σ_t (MPa)", "peak_stress", 1e6, "bigtruedt", "bigcaldt"),
            ]:
                t, ts = mean_of(chk, tn, key)
                m, ms = mean_of(chk, cn, key)
                entry["large"][f"{tn}:{key}"] = m / t - 1
                print(f"| {label} | {t / unit:.4g} ± {ts / unit:.2g} | {m / unit:.4g} ± {ms / unit:.2g} | {m / t - 1:+.1%} |")
            sys.stdout.flush()
    print(f"\n## scatter over {a.sets} sets\n")
    print("| micro-parameter | mean error | RMS error | worst | within 10 % |")
    print("|---|---|---|---|---|")
    for name, es in errors.items():
        rms = math.sqrt(sum(e * e for e in es) / len(es))
        worst = max(es, key=abs)
        print(f"| {name} | {st.mean(es):+.1%} | {rms:.1%} | {worst:+.1%} | {sum(abs(e) <= 0.1 for e in es)}/{len(es)} |")

    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
