#!/usr/bin/env bash
# The test suite, runnable as it stands on a fresh clone (the README's test
# command; .ci/run calls exactly this). It installs what the tests need:
# pyarrow (tests/parquet_interop.rs opens every artifact kind with an
# independent reader), meshio (tests/vtk_interop.rs opens every VTK
# snapshot with an independent VTK reader), YADE when apt can install it
# (tests/yade_interop.rs, tests/post_peak_peer.rs), LAMMPS with BPM from PyPI when pip can install it
# (tests/lammps_interop.rs) and a one-node SLURM on localhost (tests/slurm.rs;
# needs root for the Debian packages), then runs `cargo test --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -c 'import pyarrow' 2>/dev/null ||
  python3 -m pip install --quiet --disable-pip-version-check pyarrow
python3 -c 'import meshio' 2>/dev/null ||
  python3 -m pip install --quiet --disable-pip-version-check meshio
bash scripts/slurm/start.sh
# YADE (tests/yade_interop.rs loads an exported packing in it;
# tests/post_peak_peer.rs runs the bench's post-peak YADE peer): best effort,
# about 260 MB; without it those tests print why they did not run.
if ! command -v yade >/dev/null; then
  sudo_=""; [ "$(id -u)" = 0 ] || sudo_="sudo"
  $sudo_ timeout 900 apt-get install -y -q yade >/dev/null ||
    { $sudo_ timeout 300 apt-get update -q >/dev/null &&
      $sudo_ timeout 900 apt-get install -y -q yade >/dev/null; } ||
    echo "scripts/test.sh: yade not installed; tests/yade_interop.rs and the YADE run of tests/post_peak_peer.rs will not run"
fi
# LAMMPS with BPM (tests/lammps_interop.rs runs the bench's LAMMPS peer
# model): best effort, about 90 MB from PyPI; without it that test prints
# why it did not run.
timeout 900 bash scripts/install-lammps.sh >/dev/null ||
  echo "scripts/test.sh: LAMMPS not installed; tests/lammps_interop.rs will not run"
cargo test --release "$@"
