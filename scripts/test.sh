#!/usr/bin/env bash
# The test suite, runnable as it stands on a fresh clone (the README's test
# command; .ci/run calls exactly this). It installs what the tests need:
# pyarrow (tests/parquet_interop.rs opens every artifact kind with an
# independent reader), meshio (tests/vtk_interop.rs opens every VTK
# snapshot with an independent VTK reader) and a one-node SLURM on localhost (tests/slurm.rs;
# needs root for the Debian packages), then runs `cargo test --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -c 'import pyarrow' 2>/dev/null ||
  python3 -m pip install --quiet --disable-pip-version-check pyarrow
python3 -c 'import meshio' 2>/dev/null ||
  python3 -m pip install --quiet --disable-pip-version-check meshio
bash scripts/slurm/start.sh
cargo test --release "$@"
