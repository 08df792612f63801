"""Folded against run-time parameters: the cost of reading K and gamma from
NAME_parameters instead of compiling them in, on one evaluation, 1D and 3D.

    python benchmarks/bench_params.py             # N = 1e5 (1D), 3e4 (3D)
    python benchmarks/bench_params.py --quick     # N = 2e4, 5e3, fewer repeats

Both builds of each example spec (polytrope_1d, polytrope_3d, adaptive_polytrope_3d)
are compiled, evaluated alternately on the same state with one thread (so that the
machine's load drifts equally on both), and the medians and their ratio printed
(run-time / folded: above 1 is the price of the run-time parameters).  Writes
results/params.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # (numpy's BLAS threads would spin)

import argparse
import dataclasses
import json
import platform
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from common import make_state  # noqa: E402

from lagrange2c.api import Model, load  # noqa: E402

CASES = (("polytrope_1d", 1), ("polytrope_3d", 3), ("adaptive_polytrope_3d", 3))


def timings(models, state, repeats):
    """{label: [seconds per evaluation]}: the models evaluated in turn, ``repeats`` rounds."""
    x, v, m, h = state
    times: dict[str, list[float]] = {label: [] for label in models}
    for label, model in models.items():  # warm up: workspace, pages, the library loaded
        model.evaluate(x, v, m, h, threads=1)
    for _ in range(repeats):
        for label, model in models.items():
            t0 = time.perf_counter()
            model.evaluate(x, v, m, h, threads=1)
            times[label].append(time.perf_counter() - t0)
    return times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    n = {1: 20_000, 3: 5_000} if args.quick else {1: 100_000, 3: 30_000}
    repeats = 7 if args.quick else 21
    rows = []
    print(f"{'model':<24s} {'N':>7s} {'folded ms':>10s} {'run-time ms':>12s} {'ratio':>7s}")
    for example, d in CASES:
        folded = load(HERE.parent / "examples" / f"{example}.toml")
        names = tuple(k for k, _ in folded.spec.parameters)
        runtime = Model(dataclasses.replace(folded.spec, runtime_parameters=names))
        state = make_state(d, n[d], seed=1)
        got = timings({"folded": folded, "runtime": runtime}, state, repeats)
        med = {k: statistics.median(v) for k, v in got.items()}
        ratio = med["runtime"] / med["folded"]
        rows.append(dict(model=example, n=len(state[2]), runtime_parameters=names, repeats=repeats,
                         folded_s=med["folded"], runtime_s=med["runtime"], ratio=ratio))
        print(f"{example:<24s} {len(state[2]):>7d} {1e3 * med['folded']:>10.2f} "
              f"{1e3 * med['runtime']:>12.2f} {ratio:>7.3f}")
    out = HERE / "results" / "params.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(dict(machine=platform.processor() or platform.machine(),
                                   load=os.getloadavg()[0], rows=rows), indent=2) + "\n")
    print(f"wrote {out.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
