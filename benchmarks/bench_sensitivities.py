#!/usr/bin/env python
"""Cost of derivatives in the emitted C: one evaluation with k parameter sensitivities,
the tangent model (J v) and the adjoint model (w^T J) against the plain evaluation.

    python benchmarks/bench_sensitivities.py            # N ~ 2e4 (2D), 1e4 (3D)
    python benchmarks/bench_sensitivities.py --n 4000   # quicker

Each model is an example spec (polytrope_2d, polytrope_3d, pressure_entropy_2d: fixed h;
adaptive_polytrope_3d) with ``[outputs] sensitivities`` = [] (plain), ["gamma"] (k = 1)
and ["gamma", "K"] (k = 2, where the spec has K); the tangent model has one direction; the issue's target is time(k) <= (1 + 0.6 k) time(plain).  All
are timed in alternating rounds in one process, one thread (the C call alone, inputs
validated once), and each ratio is the median over rounds of time / time(plain).
Last, 20 steps of a fixed-step leapfrog run (polytrope_2d, N/4) against the same run
followed by its tangent-linear and by its adjoint sweep (differentiate.trajectory):
the issue's target for the adjoint is <= 4 forward runs.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402

import common  # noqa: E402
import numpy as np  # noqa: E402
from bench_eval import timeit_rounds  # noqa: E402

from lagrange2c import api  # noqa: E402
from lagrange2c.run.runtime import particle_state  # noqa: E402

ADAPTIVE_3D = common.ROOT / "examples/adaptive_polytrope_3d.toml"
# rho_i = sum_j m_j A_j^(1/gamma) W_ij: gamma is in the density pass too
ENTROPY_2D = common.ROOT / "examples/pressure_entropy_2d.toml"


def caller(model, x, v, m, h, fields=None):
    compiled = model.compiled
    cols = particle_state(compiled.equations, x, v, m, h, fields)
    return lambda: compiled.evaluate_columns(cols, threads=1)


def variants(path, dim, n, seed=0):
    base = api.load(path)
    x, v, m, h = common.make_state(dim, n, seed=seed)
    fields = {f: np.ones(len(m)) for f in base.spec.fields}
    if base.spec.smoothing.mode == "adaptive":
        h = h * 1.6  # an initial guess near eta (m/rho)^(1/d) for the cubic spline
    rng = np.random.default_rng(seed)
    axes = "xyz"[:dim]
    n = len(m)
    dots = {f"{a}_dot": rng.normal(size=n) for a in axes} | {f"v{a}_dot": rng.normal(size=n) for a in axes}
    dots |= {f"{f}_dot": np.zeros(n) for f in base.spec.fields}  # (the tangent model takes them too)
    solved = ("h",) if base.spec.smoothing.mode == "adaptive" else ()
    bars = {f"{k}_bar": rng.normal(size=n) for k in ("rho", "drho_dt") + tuple("a" + a for a in axes) + solved}
    calls = {"plain": caller(base, x, v, m, h, fields)}
    names = [p for p in ("gamma", "K") if p in dict(base.spec.parameters)]
    for k in range(1, len(names) + 1):
        model = api.Model(dataclasses.replace(base.spec, sensitivities=tuple(names[:k])))
        calls[f"k={k}"] = caller(model, x, v, m, h, fields)
    calls["tangent J v"] = caller(api.tangent(base), x, v, m, h, fields | dots)
    calls["adjoint w^T J"] = caller(api.adjoint(base), x, v, m, h, fields | bars)
    return n, calls


def trajectory_costs(n, steps, repeat):
    """A fixed-step leapfrog run of polytrope_2d against its adjoint run (the forward run
    with its checkpoints, then the steps backwards) and its tangent-linear run."""
    from lagrange2c.differentiate.trajectory import Leapfrog

    base = api.load(common.SPECS[2])
    x, v, m, h = common.make_state(2, n)
    run = Leapfrog(base, api.tangent(base), api.adjoint(base), m, h, dt=0.05 * float(h[0]))
    rng = np.random.default_rng(1)
    w = rng.normal(size=x.shape)

    def adjoint():
        *_, points = run.run(x, v, steps)
        run.adjoint_run(points, w, w)

    def tangent():
        *_, points = run.run(x, v, steps)
        run.tangent_linear(points, w, w)

    return len(m), timeit_rounds({"forward run": lambda: run.run(x, v, steps),
                                  "tangent-linear run": tangent, "adjoint run": adjoint}, repeat)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="particles in 2D (3D: half)")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    print("model                  N      variant          median [ms]  ratio  target")
    for label, path, dim, n in (("polytrope_2d", common.SPECS[2], 2, args.n),
                                ("polytrope_3d", common.SPECS[3], 3, args.n // 2),
                                ("adaptive_polytrope_3d", ADAPTIVE_3D, 3, args.n // 2),
                                ("pressure_entropy_2d", ENTROPY_2D, 2, args.n)):
        count, calls = variants(path, dim, n)
        stats = timeit_rounds(calls, args.repeat)
        for name, s in stats.items():
            k = int(name[2]) if name.startswith("k=") else None
            target = f"<= {1 + 0.6 * k:.1f}" if k else ""
            print(f"{label:22s} {count:6d} {name:16s} {1e3 * s['median']:11.2f}  {s['ratio']:5.2f}  {target}")
    steps = 20
    count, stats = trajectory_costs(args.n // 4, steps, max(3, args.repeat // 3))
    for name, s in stats.items():
        target = "<= 4" if name == "adjoint run" else ""
        print(f"{'leapfrog 2D x' + str(steps):22s} {count:6d} {name:18s} {1e3 * s['median']:9.2f}  "
              f"{s['ratio']:5.2f}  {target}")


if __name__ == "__main__":
    main()
