#!/usr/bin/env bash
# LAMMPS with its BPM package for the bench's LAMMPS peer (src/bench/
# lammps_peer.rs) and tests/lammps_interop.rs: the PyPI wheel (LAMMPS
# 22 Jul 2025, with BPM, GRANULAR and OPENMP) and the mpich wheel it needs,
# in the virtual environment .venv-lammps of the checkout (about 90 MB).
# Its `lmp` runs without LD_LIBRARY_PATH; `mpirun` beside it runs 2 ranks.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv-lammps/bin/lmp ]; then
  python3 -m venv .venv-lammps
  .venv-lammps/bin/pip install --quiet --disable-pip-version-check 'lammps[mpi]==2025.7.22.4.0'
fi
# (the help text read whole: `grep -q` would close the pipe early, and
# under pipefail lmp's SIGPIPE would fail the check)
help=$(.venv-lammps/bin/lmp -h)
grep -q BPM <<<"$help"
echo "LAMMPS with BPM: $PWD/.venv-lammps/bin/lmp"
