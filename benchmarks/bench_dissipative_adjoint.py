#!/usr/bin/env python
"""Cost of the tangent-linear and adjoint runs with adaptive h and dissipation
(differentiate.trajectory.StateLeapfrog) against the forward run, on a Sod tube with
the Sod scene's scheme (limited viscosity, conductivity, Morris-Monaghan switch).

    python benchmarks/bench_dissipative_adjoint.py [--n 64] [--steps 40] [--repeat 5]

The forward run stores every point (the checkpoints); the tangent-linear sweep and the
adjoint sweep (with one parameter, gamma) each run after it and are timed alone, in
alternating rounds in one process, one thread.  The issue's target for the adjoint is
<= 4 forward runs.  Also the dot-product test of the two sweeps over the same run.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
from dataclasses import replace  # noqa: E402

import common  # noqa: E402,F401  (puts the checkout first on sys.path)
import numpy as np  # noqa: E402
from bench_eval import timeit_rounds  # noqa: E402

from lagrange2c import api  # noqa: E402
from lagrange2c.differentiate.trajectory import StateLeapfrog  # noqa: E402
from lagrange2c.ir.model import Simulation  # noqa: E402
from lagrange2c.simulate.scene_inputs import dissipation_from  # noqa: E402
from lagrange2c.simulate.scenes import sod  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=64, help="particles on the dense side (2.25 n in all)")
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    spec = sod.MODEL.spec()
    spec = replace(spec, name="bench_sod_run", simulation=Simulation(dissipation_from(sod.SCHEME[2]),
                                                                     heat_field="A"))
    plain = api.Model(spec)
    sensitive = api.Model(replace(spec, sensitivities=("gamma",)))
    st = sod.initial(args.n)
    dt = 0.2 * float(np.min(st["h"])) / 1.2
    run = StateLeapfrog(plain, api.tangent(plain), api.adjoint(plain), st["m"], st["h"], dt,
                        sensitive=sensitive, evolved=("A", "alpha"))
    rng = np.random.default_rng(0)
    x = st["x"]
    y = run.initial(st["v"], {"A": st["A"] * (1 + 0.01 * rng.normal(size=len(x))),
                              "alpha": np.full(len(x), 0.5)})
    _, _, points = run.run(x, y, args.steps)
    w = (rng.normal(size=x.shape), rng.normal(size=y.shape))
    d = (rng.normal(size=x.shape), rng.normal(size=y.shape))
    stats = timeit_rounds({"forward run": lambda: run.run(x, y, args.steps),
                           "tangent-linear sweep": lambda: run.tangent_linear(points, *d, {"gamma": 1.0}),
                           "adjoint sweep": lambda: run.adjoint_run(points, *w)}, args.repeat)
    print(f"Sod tube, {len(x)} particles, {args.steps} steps, one thread")
    print(f"{'':22s} {'median ms':>10s} {'/ forward':>10s}")
    for name, s in stats.items():
        print(f"{name:22s} {1e3 * s['median']:10.2f} {s['ratio']:10.2f}")
    tx, ty = run.tangent_linear(points, *d, {"gamma": 0.3})
    gx, gy, theta = run.adjoint_run(points, *w)
    lhs = float(np.sum(w[0] * tx) + np.sum(w[1] * ty))
    rhs = float(np.sum(gx * d[0]) + np.sum(gy * d[1]) + 0.3 * theta["gamma"])
    print(f"dot-product test: |<w, T d> - <A w, d>| / |<w, T d>| = {abs(lhs - rhs) / abs(lhs):.1e}")


if __name__ == "__main__":
    main()
