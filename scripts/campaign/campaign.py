#!/usr/bin/env python3
"""The bpmcal reliability campaign: reruns every case category against a
given binary and prints the counts table.

    nice -n 19 python3 scripts/campaign/campaign.py --bin target/release/bpmcal \\
        --work /tmp/bpmcal-campaign [--areas abcdefgh] [--kills 24] [--seed 4242] \\
        [--json results.json]

Areas: (a) bad inputs, (b) kill -9 during run, (c) SIGINT/SIGTERM/SIGHUP,
(d) disk full (needs root for a tmpfs; skipped with the reason otherwise),
(e) store corruptions, (f) concurrent runs, (g) symlinks, (h) a 2 000-instance
sweep. Every store and scratch file lives under --work, which is wiped
first. Exit status: 0 when every case survived, 1 otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bad_inputs  # noqa: E402
import faults  # noqa: E402
import harness as H  # noqa: E402
import store_cases  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", required=True, help="the bpmcal binary under test")
    ap.add_argument("--work", required=True, help="scratch directory (wiped)")
    ap.add_argument("--areas", default="abcdefgh")
    ap.add_argument("--only", default="", help="area (a): only cases whose name contains this")
    ap.add_argument("--kills", type=int, default=24)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--json", help="write every case's result here")
    a = ap.parse_args()
    bin_ = str(Path(a.bin).resolve())
    work = Path(a.work).resolve()
    if work == Path("/") or work == Path.home():
        sys.exit("--work must be a scratch directory")
    H.fresh_dir(work)
    version = subprocess.run([bin_, "--version"], capture_output=True, text=True).stdout.strip()
    print(f"bpmcal campaign: {version} ({bin_}), work {work}, load {os.getloadavg()[0]:.2f}, "
          f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}", flush=True)
    results: list[H.Result] = []
    runners = {
        "a": lambda: bad_inputs.run_all(bin_, work, a.only, log),
        "b": lambda: faults.kills(bin_, work, a.kills, a.seed, log),
        "c": lambda: faults.signals(bin_, work, log),
        "d": lambda: faults.disk_full(bin_, work, log),
        "e": lambda: store_cases.corruptions(bin_, work, log),
        "f": lambda: faults.concurrent(bin_, work, log),
        "g": lambda: store_cases.symlinks(bin_, work, log),
        "h": lambda: faults.sweep(bin_, work, log),
    }
    timings = {}
    for key in a.areas:
        t0 = time.monotonic()
        print(f"area ({key}) (load {os.getloadavg()[0]:.2f})", flush=True)
        results += runners[key]()
        timings[key] = time.monotonic() - t0
        print(f"area ({key}) done in {timings[key]:.0f} s", flush=True)
    print()
    print(H.table(results))
    print()
    f = H.failures(results)
    if f:
        print("Failures and skips:\n" + f)
    for key, secs in timings.items():
        print(f"area ({key}): {secs:.0f} s")
    print(f"load at the end: {os.getloadavg()}")
    if a.json:
        Path(a.json).write_text(json.dumps({
            "version": version, "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "timings_s": timings, "load_end": os.getloadavg(),
            "results": [dataclasses.asdict(r) for r in results],
            "measurements": faults.MEASUREMENTS,
        }, indent=1))
    return 0 if all(r.survived for r in results) else 1


def log(s: str) -> None:
    print(s, flush=True)


if __name__ == "__main__":
    sys.exit(main())
