#!/usr/bin/env bash
# Create benchmarks/.venv-pysph and install PySPH 1.0b2 into it (PyPI only).
#
#   bash benchmarks/pysph/setup_pysph.sh          # then: python benchmarks/bench_eval.py --pysph
#
# PySPH 1.0b2 is an sdist that compiles Cython extensions, so a C compiler is needed.
# We build with --no-build-isolation against the Cython/numpy already installed in the
# venv so the build uses exactly the versions pinned below.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="${PYSPH_VENV:-$HERE/../.venv-pysph}"
PYTHON="${PYTHON:-python3}"

"$PYTHON" -m venv "$VENV"
PIP="$VENV/bin/pip"
"$PIP" install --upgrade pip setuptools wheel
# Build/run dependencies of pysph (see its setup.py / requirements.txt).
"$PIP" install "numpy" "cython>=0.29,<3.1" mako pytools cyarray compyle beaker
"$PIP" install --pre --no-build-isolation "pysph==1.0b2"
"$VENV/bin/python" -c "import pysph, compyle; print('pysph', pysph.__version__, 'compyle', compyle.__version__)"
