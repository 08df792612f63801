"""``lagrange2c demo``: the whole pipeline on a built-in 2D scene, end to end.

Derives and emits a periodic 2D polytrope, compiles it, cross-checks the C
against SymPy, evaluates a perturbed lattice at several sizes and writes
everything a newcomer wants to look at into one directory.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np

from lagrange2c.api import loads
from lagrange2c.fileio import save_npz, write_files_atomically
from lagrange2c.verify.check import run_check

DEFAULT_SPEC = """\
# Built-in demo: polytropic gas, periodic unit square, cubic spline kernel.
name = "demo_polytrope_2d"
dimension = 2

[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"

[parameters]
K = 1.0
gamma = 1.4

[kernel]
name = "cubic_spline"

[smoothing]
mode = "fixed"

[box]
size = [1.0, 1.0]
periodic = true
"""


def lattice_state(side, amplitude=0.05, eta=1.2):
    """side x side lattice in the unit square, density perturbed by a sine in x."""
    dx = 1.0 / side
    g = (np.arange(side) + 0.5) * dx
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    # x -> x + A cos(2 pi x)/(2 pi) stretches by 1 - A sin: rho = 1 + A sin(2 pi x) + O(A^2)
    x[:, 0] += amplitude / (2 * np.pi) * np.cos(2 * np.pi * x[:, 0])
    n = len(x)
    v = np.zeros((n, 2))
    m = np.full(n, dx * dx)
    h = np.full(n, eta * dx)
    return x, v, m, h


def run_demo(out="lagrange2c-demo"):
    out = Path(out)
    model = loads(DEFAULT_SPEC, source="<built-in demo>")
    t0 = time.perf_counter()
    files = dict(model.source.files())
    derive_emit = time.perf_counter() - t0
    t0 = time.perf_counter()
    compiled = model.compiled
    compile_time = time.perf_counter() - t0
    print(f"derived + emitted {model.name} in {derive_emit:.2f} s; "
          f"compiled in {compile_time:.2f} s ({'cache' if compiled.library.was_cached else 'new'})")
    report = run_check(model, particles=30, explicit_particles=4)
    worst = max(report.values())
    print(f"cross-check against SymPy: largest relative difference {worst:.1e}")
    timings = []
    for side in (32, 64, 128, 256):
        x, v, m, h = lattice_state(side)
        model.evaluate(x, v, m, h)  # warm-up
        times = []
        for _ in range(5):
            t = time.perf_counter()
            result = model.evaluate(x, v, m, h, threads=1)
            times.append(time.perf_counter() - t)
        med = statistics.median(times)
        timings.append({"n": len(m), "seconds_per_eval": med,
                        "microseconds_per_particle": 1e6 * med / len(m)})
        print(f"  N = {len(m):6d}: {1e3 * med:8.2f} ms per evaluation "
              f"({1e6 * med / len(m):.2f} us per particle, 1 thread)")
    x, v, m, h = lattice_state(64)
    result = model.evaluate(x, v, m, h)
    exact_rho = 1 + 0.05 * np.sin(2 * np.pi * x[:, 0])
    rho_err = float(np.mean(np.abs(result["rho"] - exact_rho)))
    momentum = np.abs((m[:, None] * result["a"]).sum(axis=0)).max()
    summary = {"model": model.name, "n": len(m), "check_max_relative_difference": worst,
               "rho_l1_error_vs_linear_theory": rho_err,
               "total_force_abs": float(momentum), "timings": timings}
    files["derivation.md"] = model.derivation_markdown()
    files["summary.json"] = json.dumps(summary, indent=2) + "\n"
    files["spec.toml"] = DEFAULT_SPEC
    write_files_atomically(out, files)
    save_npz(out / "state.npz", dict(x=x, v=v, m=m, h=h))
    save_npz(out / "result.npz", result)
    print(f"density vs linear theory (N = {len(m)}): mean |error| {rho_err:.2e}; "
          f"|sum m a| = {momentum:.1e}")
    print(f"results in {out}/: derivation.md, {model.name}.c/.h, state.npz, result.npz, "
          "summary.json")
    return 0 if worst <= 1e-12 else 1
