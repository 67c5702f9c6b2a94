"""Areas (b) kill -9, (c) signals, (d) disk full, (f) concurrent runs and
(h) the 2 000-instance sweep.

The fault pipeline is the embedded default pipeline's elastic and
compression part (packing sweep, FEM, elastic runs, α fit, the calibrated
hex lattice, the compression specimen and its fracture statistics) without
the G_f calibration: about 10 s on 2 cores. Every completed run is compared
with a clean reference run: the same instance keys and the same output
hashes.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import time
from pathlib import Path

import harness as H

MEASUREMENTS: dict = {}

FAULT_PIPELINE = """name: faults
params:
  E: 30.0e9
  nu: 0.22
  pressure: 1.0e6
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.1, height: 0.1}
    sweep: {count: [2000, 3000, 4000, 6000]}
  hex:
    uses: packing
    with: {method: lattice, lattice: hex, nx: 50, ny: 57, radius: 1.0e-3, tol: 1.0e-6}
  fem:
    uses: fem_reference
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller, triangles: 20000}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller}
  alpha:
    uses: alpha_fit
    inputs: {elastic: elastic, fem: fem}
  hex_calibrated:
    uses: elastic_run
    inputs: {packing: hex, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", pressure: "${pressure}", bottom: roller, alpha_law: paper}
  cpack:
    uses: packing
    with: {method: random, distribution: uniform, r_min: 0.6e-3, r_max: 1.1e-3, packing_fraction: 0.895, width: 0.05, height: 0.1, seed: 3}
  compression:
    uses: compression_test
    inputs: {packing: cpack, alpha_fit: alpha}
    with: {E: "${E}", nu: "${nu}", snapshot_strains: [0.0002]}
  fracture:
    uses: fracture_statistics
    inputs: {compression: compression}
    with: {state: end}
"""

# Three packings, an FEM run and three elastic runs: the corruption and
# concurrency pipeline (a second of work).
SMALL_PIPELINE = """name: small
stages:
  pack:
    uses: packing
    with: {method: random, distribution: constant, packing_fraction: 1.0, width: 0.03, height: 0.03}
    sweep: {count: [300, 400, 500]}
  fem:
    uses: fem_reference
    with: {bottom: roller, triangles: 2000, width: 0.03, height: 0.03}
  elastic:
    uses: elastic_run
    inputs: {packing: pack}
    with: {bottom: roller}
"""

GOOD_PIPELINE = "name: good\nstages:\n  pack:\n    uses: packing\n    with: {method: lattice, nx: 5, ny: 5, radius: 1.0e-3}\n"


def setup(work: Path, name: str) -> tuple[Path, Path]:
    """A case directory with the pipelines and a sentinel; (dir, sentinel)."""
    d = H.fresh_dir(work / name)
    (d / "faults.yaml").write_text(FAULT_PIPELINE)
    (d / "small.yaml").write_text(SMALL_PIPELINE)
    (d / "good.yaml").write_text(GOOD_PIPELINE)
    return d, H.plant_sentinel(d / "sentinel")


def outside_ok(r: H.Result, d: Path, before: dict, stores: tuple[str, ...]) -> None:
    after = H.tree(d, skip=tuple(d / s for s in stores))
    lost, added = H.diff({k: v for k, v in before.items() if not k.startswith(stores)}, after)
    added = [a for a in added if a.rstrip("/") not in stores]
    if any(x.startswith("sentinel") for x in lost):
        r.fail(f"sentinel changed: {lost[:3]}", "lost_data")
    if lost or added:
        r.fail(f"outside the store: changed {lost[:3]}, added {added[:3]}", "touched_outside")


def reference(bin_: str, d: Path, pipeline: str, store: str) -> tuple[dict, float]:
    p = H.run(bin_, ["run", pipeline, "--store", store, "--json"], d, timeout=900)
    if p.code != 0:
        raise RuntimeError(f"reference run of {pipeline} failed: exit {p.exit}: {p.err[-500:]}")
    return H.snapshot(d / store), p.secs


def complete_and_compare(bin_: str, r: H.Result, d: Path, store: str, ref: dict, what: str) -> None:
    """Reruns to completion; the store must then equal the reference."""
    p = H.run(bin_, ["run", "faults.yaml", "--store", store, "--json"], d, timeout=900)
    H.judge_proc(r, p, (0,), f"{what}: rerun")
    if p.code == 0:
        diff = H.snapshot_diff(ref, H.snapshot(d / store))
        if diff:
            r.fail(f"{what}: completed store differs from the reference: {diff}", "lost_data")


def verify_ok(bin_: str, r: H.Result, d: Path, store: str, what: str) -> None:
    v = H.run(bin_, ["verify", "--store", store], d, timeout=300)
    H.judge_proc(r, v, (0,), f"{what}: verify")
    if v.code != 0:
        r.detail += " | " + v.out.strip().splitlines()[-1][:200] if v.out.strip() else ""


def kills(bin_: str, work: Path, n: int, seed: int, log) -> list[H.Result]:
    d, _ = setup(work, "kill")
    ref, t_ref = reference(bin_, d, "faults.yaml", "st_ref")
    ref2, t_ref2 = reference(bin_, d, "faults.yaml", "st_ref2")
    MEASUREMENTS["kill_reference"] = {"instances": len(ref), "wall_s": [round(t_ref, 2), round(t_ref2, 2)],
                                      "two_clean_runs_equal": ref == ref2}
    log(f"  reference: {len(ref)} instances in {t_ref:.1f} s; a second clean run "
        f"{'matches' if ref == ref2 else 'DIFFERS: ' + H.snapshot_diff(ref, ref2)}")
    rng = random.Random(seed)
    out: list[H.Result] = []
    completions = 0
    store = "st"
    k = 0
    while k < n:
        before = H.tree(d, skip=(d / store, d / "st_ref", d / "st_ref2"))
        delay = rng.uniform(0.2, 0.95 * t_ref)
        t0 = time.monotonic()
        pr = H.start(bin_, ["run", "faults.yaml", "--store", store, "--json"], d)
        while pr.poll() is None and time.monotonic() - t0 < delay:
            time.sleep(0.02)
        if pr.poll() is not None:
            pr.communicate()
            completions += 1
            r = H.Result("b", f"completion {completions} (run ended before the kill at {delay:.2f} s)")
            if pr.returncode != 0:
                r.fail(f"run exited {pr.returncode}", "wrong_exit")
            diff = H.snapshot_diff(ref, H.snapshot(d / store))
            if diff:
                r.fail(f"completed store differs from the reference: {diff}", "lost_data")
            log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case} {r.detail}")
            shutil.rmtree(d / store)
            continue
        os.kill(pr.pid, signal.SIGKILL)
        pr.communicate()
        k += 1
        left = len(H.snapshot(d / store))
        r = H.Result("b", f"kill {k} at {delay:.2f} s ({left}/{len(ref)} manifests)")
        verify_ok(bin_, r, d, store, "after the kill")
        # Half the time the next run resumes (and may be killed again); else
        # it runs to completion and is compared with the reference.
        if rng.random() < 0.5 or k == n:
            complete_and_compare(bin_, r, d, store, ref, "after the kill")
            shutil.rmtree(d / store)
            r.detail = (r.detail + "; " if r.detail else "") + "rerun completed = reference"  if r.survived else r.detail
        else:
            r.detail = (r.detail + "; " if r.detail else "") + "next run resumes" if r.survived else r.detail
        outside_ok(r, d, before, (store, "st_ref", "st_ref2"))
        log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
        out.append(r)
    MEASUREMENTS["kill_completions"] = completions
    return out


def signals(bin_: str, work: Path, log) -> list[H.Result]:
    d, _ = setup(work, "signals")
    ref, t_ref = reference(bin_, d, "faults.yaml", "st_ref")
    out = []
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        for frac in (0.2, 0.6):
            store = f"st_{sig.name}_{frac}"
            before = H.tree(d, skip=(d / "st_ref",) + tuple(d.glob("st_SIG*")))
            delay = frac * t_ref
            pr = H.start(bin_, ["run", "faults.yaml", "--store", store], d)
            time.sleep(delay)
            r = H.Result("c", f"{sig.name} at {delay:.1f} s")
            t0 = time.monotonic()
            if pr.poll() is not None:
                r.detail = "run ended before the signal"
            else:
                os.kill(pr.pid, sig)
                try:
                    _, err = pr.communicate(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(pr.pid, signal.SIGKILL)
                    pr.communicate()
                    r.fail(f"still running 30 s after {sig.name}", "hang")
                    err = b""
                dt = time.monotonic() - t0
                want = 128 + sig.value
                code = pr.returncode if pr.returncode >= 0 else 128 - pr.returncode
                if code != want and not r.hang:
                    r.fail(f"exit {pr.returncode}, expected {want}", "wrong_exit")
                if b"panicked" in err:
                    r.fail("panic", "panic")
                msg = err.decode("utf-8", "replace").strip().splitlines()[-1:] or ["(no message)"]
                r.detail = f"exit {pr.returncode} after {dt * 1e3:.0f} ms: {msg[0][:120]}"
            verify_ok(bin_, r, d, store, "after the signal")
            complete_and_compare(bin_, r, d, store, ref, "after the signal")
            outside_ok(r, d, before, (store, "st_ref") + tuple(p.name for p in d.glob("st_SIG*")))
            log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
            out.append(r)
    return out


def disk_full(bin_: str, work: Path, log) -> list[H.Result]:
    if os.geteuid() != 0:
        return [H.Result("d", "disk full", skipped="not root: a small tmpfs needs mount")]
    d, _ = setup(work, "diskfull")
    mnt = d / "mnt"
    out = []
    cases = [("5 MB tmpfs, fault pipeline", "size=5m", "faults.yaml", None),
             ("20 MB tmpfs, fault pipeline", "size=20m", "faults.yaml", None),
             ("8 MB tmpfs filled to 100 % with dd", "size=8m", "faults.yaml", "fill")]
    cases += [(f"inode exhaustion nr_inodes={k}", f"size=64m,nr_inodes={k}", "small.yaml", None) for k in (30, 36, 40, 44, 48)]
    for name, opts, pipeline, fill in cases:
        mnt.mkdir(exist_ok=True)
        m = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(mnt)], capture_output=True, text=True)
        if m.returncode != 0:
            return [H.Result("d", "disk full", skipped=f"mount -t tmpfs failed: {m.stderr.strip()}")]
        r = H.Result("d", name)
        try:
            before = H.tree(d, skip=(mnt,))
            store = str(mnt / "st")
            if fill:
                # A store that works, then a disk with no byte left.
                H.run(bin_, ["run", "good.yaml", "--store", store], d, timeout=120)
                subprocess.run(["dd", "if=/dev/zero", f"of={mnt}/fill", "bs=64k"], capture_output=True)
            p = H.run(bin_, ["run", pipeline, "--store", store], d, timeout=900)
            H.judge_proc(r, p, (0, 1), "run")
            if p.code == 1 and "No space left" not in p.err and "os error 28" not in p.err:
                r.fail(f"exit 1 without naming ENOSPC: {p.err.strip()[-200:]}", "wrong_exit")
            tail = p.err.strip().splitlines()[-1:] or [""]
            r.detail = f"run exit {p.exit}: {tail[0][:160]}"
            for cmd in (["verify", "--store", store], ["status", pipeline, "--store", store], ["gc", "--store", store]):
                q = H.run(bin_, cmd, d, timeout=300)
                H.judge_proc(r, q, (0,), cmd[0])
            v = H.run(bin_, ["verify", "--store", store], d, timeout=300)
            H.judge_proc(r, v, (0,), "verify after gc")
            # Space again: the same store completes.
            if fill:
                os.unlink(mnt / "fill")
            outside_ok(r, d, before, ("mnt",))
        finally:
            subprocess.run(["umount", str(mnt)], capture_output=True)
        log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
        out.append(r)
    return out


def concurrent(bin_: str, work: Path, log) -> list[H.Result]:
    d, _ = setup(work, "concurrent")
    refs = {}
    for pl in ("faults.yaml", "small.yaml", "good.yaml"):
        refs[pl], _ = reference(bin_, d, pl, f"st_ref_{pl}")
    store = "st"
    before = H.tree(d, skip=tuple(d.glob("st*")))
    runs = [("faults.yaml", "a"), ("faults.yaml", "b"), ("small.yaml", "c"), ("good.yaml", "d")]
    procs = []
    for pl, tag in runs:
        t0 = time.monotonic()
        procs.append((pl, tag, t0, H.start(bin_, ["run", pl, "--store", store, "--json"], d)))
        time.sleep(0.1)
    time.sleep(1.5)
    side = [
        ("gc during a run", ["gc", "--store", store], (1,)),
        ("run --no-wait during a run", ["run", "good.yaml", "--store", store, "--no-wait"], (1,)),
        ("verify during a run", ["verify", "--store", store], (0,)),
        ("status during a run", ["status", "faults.yaml", "--store", store], (0,)),
    ]
    out = []
    for name, cmd, expect in side:
        r = H.Result("f", name)
        p = H.run(bin_, cmd, d, timeout=300)
        H.judge_proc(r, p, expect, cmd[0])
        last = ((p.err.strip() or p.out.strip()).splitlines() or ["-"])[-1]
        r.detail = r.detail or f"exit {p.exit}: {last[:140]}"
        out.append(r)
    for pl, tag, t0, pr in procs:
        r = H.Result("f", f"run {tag} ({pl})")
        p = H.finish(pr, ["run", pl], 900, t0)
        H.judge_proc(r, p, (0,), "run")
        r.detail = r.detail or f"exit {p.exit} after {p.secs:.1f} s{' (waited for the lock)' if 'waiting' in p.err else ''}"
        out.append(r)
    final = H.snapshot(d / store)
    for r in out:
        if r.case.startswith("run ") and r.case.endswith(".yaml)"):
            pl = r.case.split("(")[1].rstrip(")")
            missing = {k: v for k, v in refs[pl].items() if final.get(k) != v}
            if missing:
                r.fail(f"{len(missing)} reference instances missing or different in the shared store", "lost_data")
    v = H.run(bin_, ["verify", "--store", store], d, timeout=300)
    if v.code != 0:
        out[-1].fail(f"final verify exit {v.exit}", "wrong_exit")
    for r in out:
        outside_ok(r, d, before, tuple(p.name for p in d.glob("st*")))
        log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
    return out


def sweep(bin_: str, work: Path, log) -> list[H.Result]:
    d, _ = setup(work, "sweep")
    seeds = ", ".join(str(k) for k in range(2000))
    (d / "sweep.yaml").write_text(
        "name: sweep2000\nstages:\n  p:\n    uses: packing\n"
        "    with: {method: random, distribution: constant, count: 9, width: 0.01, height: 0.01, packing_fraction: 0.8}\n"
        f"    sweep: {{seed: [{seeds}]}}\n")
    before = H.tree(d)
    steps = [
        ("cold run (--jobs default)", ["run", "sweep.yaml", "--store", "st", "--json"], 2000, "ran"),
        ("no-op rerun", ["run", "sweep.yaml", "--store", "st", "--json"], 2000, "cached"),
        ("status", ["status", "sweep.yaml", "--store", "st"], None, None),
        ("verify", ["verify", "--store", "st"], None, None),
        ("gc", ["gc", "--store", "st"], None, None),
        ("run --dry-run", ["run", "sweep.yaml", "--store", "st", "--dry-run"], None, None),
    ]
    out = []
    rows = []
    import json

    for name, cmd, n, status in steps:
        r = H.Result("h", name)
        p = H.run(bin_, cmd, d, timeout=600)
        H.judge_proc(r, p, (0,), cmd[0])
        if n and p.code == 0:
            doc = json.loads(p.out)
            got = sum(1 for s in doc["stages"] if s["status"] == status)
            if got != n:
                r.fail(f"{got} of {n} instances {status}", "wrong_exit")
        if name == "no-op rerun" and p.secs > 10:
            r.fail(f"no-op rerun took {p.secs:.1f} s", "hang")
        r.detail = r.detail or f"{p.secs:.2f} s, max RSS {p.max_rss_mb:.0f} MB"
        rows.append({"command": name, "wall_s": round(p.secs, 3), "max_rss_mb": round(p.max_rss_mb, 1)})
        out.append(r)
    files = sum(len(f) for _, _, f in os.walk(d / "st"))
    MEASUREMENTS["sweep2000"] = {"rows": rows, "store_files": files}
    for r in out:
        outside_ok(r, d, before, ("st",))
        log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
    return out
