"""The JAX side of benchmarks/bench_jax_adjoint.py: run inside its own environment
(/work/wt/venv-jax: `pip install jax jaxlib`), never imported by lagrange2c.

The same model as examples/fit_sound_wave/fit_sound_wave_model.toml, written by hand in JAX: 1D,
periodic box [0, 1), the M4 cubic spline (sigma = 2/3, support 2h), fixed equal h,
L = sum_i m_i (v_i^2/2 - u(rho_i)), u = K rho^(gamma-1)/(gamma-1),
rho_i = sum_j m_j W(x_i - x_j, h).  The force is jax.grad of the potential
sum_i m_i u(rho_i), so it is the Euler-Lagrange equation of the same Lagrangian.  Pairs:
each particle and its neighbours i +- 1..S along the (nearly) lattice ordering, S large
enough that every pair within 2h is in (checked), as a fixed neighbour list would be.
The run is the same kick-drift-kick with a carried, and the misfit
J = 1/2 |x_end - x*|^2 + 1/2 |v_end - v*|^2 of p = (K, a_sin, a_cos), v0 = a_sin sin(2 pi x0) +
a_cos cos(2 pi x0); its gradient is jax.grad through a jax.lax.scan over the steps.

    python benchmarks/jax_sound_wave.py IN.npz OUT.json [--repeat R]
"""

import argparse
import json
import os
import statistics
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)


def model(x0, m, h, dt, steps, gamma, reach):
    offsets = [k for k in range(-reach, reach + 1) if k != 0]

    def kernel(r):
        q = jnp.abs(r) / h
        f = jnp.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, jnp.where(q < 2, 0.25 * (2 - q) ** 3, 0.0))
        return (2.0 / 3.0) * f / h

    def density(x):
        dx = x[:, None] - jnp.stack([jnp.roll(x, -k) for k in offsets], axis=1)  # x_i - x_(i+k)
        dx = dx - jnp.round(dx)  # nearest image in the unit box
        return m * kernel(0.0) + jnp.sum(m * kernel(dx), axis=1)  # (equal masses)

    def potential(x, K):
        rho = density(x)
        return jnp.sum(m * K * rho ** (gamma - 1) / (gamma - 1))

    force = jax.grad(potential)

    def accel(x, K):
        return -force(x, K) / m

    def run(K, v0):
        a0 = accel(x0, K)

        def step(carry, _):
            x, v, a = carry
            half = v + 0.5 * dt * a
            x = x + dt * half
            a = accel(x, K)
            return (x, half + 0.5 * dt * a, a), None

        (x, v, _), _ = jax.lax.scan(step, (x0, v0, a0), None, length=steps)
        return x, v

    return run, density


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    d = np.load(args.input)
    x0, m, h = d["x0"][:, 0], float(d["m"][0]), float(d["h"][0])
    steps, dt, gamma = int(d["steps"]), float(d["dt"]), float(d["gamma"])
    spacing = 1.0 / len(x0)
    reach = int(np.ceil(2 * h / spacing)) + 2  # 2h plus room for the particles' motion
    run, density = model(jnp.asarray(x0), m, h, dt, steps, gamma, reach)
    sin, cos = jnp.sin(2 * jnp.pi * x0), jnp.cos(2 * jnp.pi * x0)
    tx, tv = jnp.asarray(d["target_x"][:, 0]), jnp.asarray(d["target_v"][:, 0])

    def forward(p):
        return run(p[0], p[1] * sin + p[2] * cos)

    def misfit(p):
        x, v = forward(p)
        return 0.5 * jnp.sum((x - tx) ** 2) + 0.5 * jnp.sum((v - tv) ** 2)

    p = jnp.asarray(d["p"])
    out = {"n": len(x0), "steps": steps, "reach": reach, "jax": jax.__version__,
           "xla_flags": os.environ["XLA_FLAGS"]}
    for name, f in (("forward", jax.jit(misfit)), ("gradient", jax.jit(jax.value_and_grad(misfit)))):
        t0 = time.perf_counter()
        value = jax.block_until_ready(f(p))
        first = time.perf_counter() - t0
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            jax.block_until_ready(f(p))
            times.append(time.perf_counter() - t0)
        out[name] = {"first_call_s": first, "median_s": statistics.median(times),
                     "compile_s": first - statistics.median(times)}
        if name == "gradient":
            out["misfit"], out["grad"] = float(value[0]), [float(g) for g in value[1]]
        else:
            out["misfit_forward"] = float(value)
    # every pair within 2h is among the offsets: no particle moved past the reach
    x_end, _ = jax.jit(forward)(p)
    gaps = np.abs(np.diff(np.sort(np.asarray(x_end) % 1.0)))
    out["smallest_gap_over_spacing"] = float(gaps.min() / spacing)
    out["x_end_max_abs_diff"] = float(np.abs(np.asarray(x_end) - d["x_end"][:, 0]).max())
    out["rho0_max_rel_diff"] = float(np.abs(np.asarray(density(jnp.asarray(x0))) / d["rho0"] - 1).max())
    with open(args.output, "w") as fh:
        json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
