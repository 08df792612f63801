#!/usr/bin/env bash
# The CUDA target on a GPU machine, in one call of a few minutes (docs/cuda.md):
#   1. the extra: cuda-python's bindings and NVRTC (already there on an image that has them;
#      else `pip install '.[cuda]'`, or offline from a wheelhouse: L2C_WHEELS, default
#      benchmarks/gpu/wheels, filled beforehand with `pip download -d benchmarks/gpu/wheels
#      cffi pycparser 'cuda-python>=12.6,<13' nvidia-cuda-nvrtc-cu12 --python-version 3.12
#      --only-binary=:all:` and carried along);
#   2. the gpu tests (tests/test_cuda_gpu.py: the device's results against the C target's);
#   3. benchmarks/gpu/bench.py: N = 1e5, 1e6, 4e6 in 3D, fixed and adaptive h, against the C
#      on this machine's cores.
# Output: benchmarks/results/gpu_<device>.txt (and a copy in $OUT when that is set).
# Usage: bash benchmarks/gpu/run.sh [bench.py arguments, e.g. --sizes 1e5 1e6]
set -uo pipefail
cd "$(dirname "$0")/../.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
PY="${PYTHON:-python3}"
wheels="${L2C_WHEELS:-benchmarks/gpu/wheels}"

have() { "$PY" -c "$1" >/dev/null 2>&1; }
install() {  # from the index, else from the wheelhouse; say so either way
    "$PY" -m pip install -q "$@" 2>/dev/null && return 0
    [ -d "$wheels" ] && "$PY" -m pip install -q --no-index --find-links "$wheels" "$@" && return 0
    echo "run.sh: cannot install $* (no index, no wheelhouse at $wheels)" >&2
    return 1
}
have "import cffi" || install cffi pycparser
have "from cuda.bindings import driver; from lagrange2c.run.cuda import nvrtc_version; assert nvrtc_version()" \
    || install 'cuda-python>=12.6,<13' nvidia-cuda-nvrtc-cu12

device=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1 | tr -c 'A-Za-z0-9\n' '_')
device="${device:-unknown}"
mkdir -p benchmarks/results
out="benchmarks/results/gpu_${device}.txt"
{
    echo "# benchmarks/gpu/run.sh, $(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
    nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv 2>/dev/null
    "$PY" -c "import sys, numpy; from lagrange2c.run.cuda import nvrtc_version; print('python', sys.version.split()[0], 'numpy', numpy.__version__, 'nvrtc', nvrtc_version())"
    echo "## the gpu tests"
    "$PY" -m pytest -q -m gpu tests/test_cuda_gpu.py -p no:cacheprovider -rs 2>&1 | tail -15
    echo "## the benchmark"
    "$PY" benchmarks/gpu/bench.py "$@"
} 2>&1 | tee "$out"
[ -n "${OUT:-}" ] && cp "$out" "$OUT/"
echo "run.sh: wrote $out"
