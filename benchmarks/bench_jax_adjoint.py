#!/usr/bin/env python
"""The adjoint gradient of a whole run: lagrange2c's emitted C against JAX (issue 18).

The problem is the sound-wave calibration of examples/calibrate_sound_wave.py (1D,
periodic, cubic spline, fixed h, KDK leapfrog, J = 1/2 |x - x*|^2 + 1/2 |v - v*|^2 of
p = (K, a_sin, a_cos)) at several N, the same steps.  lagrange2c: a forward run is
``Leapfrog.run`` (one C evaluation per step, one thread), the gradient one forward and
one adjoint run (``Calibration.value_and_gradient``).  JAX: benchmarks/jax_sound_wave.py,
the same Lagrangian written by hand, the gradient by jax.grad of a jax.lax.scan, run in
its own environment (--jax-python, default /work/wt/venv-jax/bin/python) with one
XLA thread.  Both at the same p, N and steps; the gradients are compared component by
component.  Setup times apart: lagrange2c's derivation + C compilation (a fresh cache
directory, --cold) and JAX's tracing + XLA compilation (first call minus the median).

    python benchmarks/bench_jax_adjoint.py [--n 64 1024 16384] [--steps 40] [--cold]

writes benchmarks/results/jax_adjoint.json and .md.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import common  # noqa: E402
import numpy as np  # noqa: E402

JAX_PYTHON = "/work/wt/venv-jax/bin/python"


def median_time(f, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def lagrange2c_side(n, steps, repeat, cold):
    from examples.calibrate_sound_wave import START, sound_wave_problem

    t0 = time.perf_counter()
    if cold:  # the derivation and the compilation of the three models, from nothing
        os.environ["LAGRANGE2C_CACHE_DIR"] = tempfile.mkdtemp(prefix="l2c-cold-")
    problem = sound_wave_problem(n, steps)
    problem.misfit(START)
    problem.value_and_gradient(START)
    setup = time.perf_counter() - t0
    v0 = problem._start(START)
    forward = median_time(lambda: problem.run.run(problem.x0, v0, steps), repeat)
    gradient = median_time(lambda: problem.value_and_gradient(START), repeat)
    value, grad = problem.value_and_gradient(START)
    x_end, _, _ = problem.run.run(problem.x0, v0, steps)
    rho0 = problem.run.plain.evaluate(problem.x0, v0, problem.run.m, problem.run.h, threads=1)["rho"]
    return problem, {"setup_s": setup, "setup_is_cold": cold, "forward_s": forward,
                     "gradient_s": gradient, "misfit": value, "grad": grad.tolist()}, x_end, rho0


def jax_side(problem, x_end, rho0, steps, repeat, python):
    from examples.calibrate_sound_wave import START

    with tempfile.TemporaryDirectory() as tmp:
        inp, out = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.json")
        np.savez(inp, x0=problem.x0, m=problem.run.m, h=problem.run.h, steps=steps, dt=problem.run.dt,
                 gamma=1.4, target_x=problem.target_x, target_v=problem.target_v, p=START,
                 x_end=x_end, rho0=rho0)
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
        proc = subprocess.run([python, str(common.HERE / "jax_sound_wave.py"), inp, out,
                               "--repeat", str(repeat)], capture_output=True, text=True, env=env)
        if proc.returncode:
            raise SystemExit(f"the JAX side failed:\n{proc.stderr[-2000:]}")
        with open(out) as fh:
            return json.load(fh)


def table(rows):
    lines = ["| N | steps | lagrange2c forward | lagrange2c gradient | ratio | JAX forward | "
             "JAX gradient | ratio | gradient: JAX / lagrange2c time | gradients: max rel. diff per "
             "component | max \\|Δg\\| / \\|g\\| | setup: lagrange2c | JAX compile (fwd + grad) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a, j = r["lagrange2c"], r["jax"]
        g, gj = np.array(a["grad"]), np.array(j["grad"])
        lines.append(
            f"| {r['n']} | {r['steps']} | {a['forward_s'] * 1e3:.1f} ms | {a['gradient_s'] * 1e3:.1f} ms | "
            f"{a['gradient_s'] / a['forward_s']:.2f} | {j['forward']['median_s'] * 1e3:.1f} ms | "
            f"{j['gradient']['median_s'] * 1e3:.1f} ms | "
            f"{j['gradient']['median_s'] / j['forward']['median_s']:.2f} | "
            f"{j['gradient']['median_s'] / a['gradient_s']:.2f} | {r['grad_max_rel_diff']:.1e} | "
            f"{np.abs(gj - g).max() / np.linalg.norm(g):.1e} | "
            f"{a['setup_s']:.1f} s{' (cold)' if a['setup_is_cold'] else ''} | "
            f"{j['forward']['compile_s']:.1f} + {j['gradient']['compile_s']:.1f} s |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--n", type=int, nargs="+", default=[64, 1024, 16384])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cold", action="store_true", help="compile the C models in a fresh cache (first N)")
    ap.add_argument("--jax-python", default=JAX_PYTHON)
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "jax_adjoint"))
    ap.add_argument("--render", action="store_true", help="only rewrite OUT.md from OUT.json")
    args = ap.parse_args(argv)
    if args.render:
        with open(args.out + ".json") as fh:
            info = json.load(fh)
        write_markdown(args.out, info["command"], info["load"], info["repeat"], info["rows"])
        return 0
    rows = []
    for k, n in enumerate(args.n):
        problem, ours, x_end, rho0 = lagrange2c_side(n, args.steps, args.repeat, args.cold and k == 0)
        theirs = jax_side(problem, x_end, rho0, args.steps, args.repeat, args.jax_python)
        g, gj = np.array(ours["grad"]), np.array(theirs["grad"])
        row = {"n": len(problem.x0), "steps": args.steps, "lagrange2c": ours, "jax": theirs,
               "grad_max_rel_diff": float(np.max(np.abs(gj - g) / np.abs(g)))}
        rows.append(row)
        print(table([row]).splitlines()[-1], flush=True)
    command = " ".join(argv or sys.argv[1:])
    info = {"machine": common.machine_info(), "command": command, "repeat": args.repeat,
            "load": os.getloadavg(), "rows": rows}
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out + ".json", "w") as fh:
        json.dump(info, fh, indent=1)
    write_markdown(args.out, command, info["load"], args.repeat, rows)
    print(table(rows))
    return 0


def write_markdown(out, command, load, repeat, rows):
    with open(out + ".md", "w") as fh:
        fh.write(f"`python benchmarks/bench_jax_adjoint.py {command}`, load {load[0]:.1f}; times are "
                 f"medians of {repeat}, one thread each.\n\n")
        fh.write(table(rows))


if __name__ == "__main__":
    sys.exit(main())
