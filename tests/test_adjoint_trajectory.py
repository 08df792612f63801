"""Derivatives through time (issue 18, item 4): the tangent-linear and adjoint models of
a fixed-step leapfrog run (fixed h, no dissipation), driven in Python around the emitted
tangent and adjoint models.  The dot-product test over 60 steps, and the gradient of an
L2 misfit of the final state with respect to the initial velocities and to K against
central differences of whole runs of the compiled model."""

from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from lagrange2c import api
from lagrange2c.differentiate.trajectory import Leapfrog
from lagrange2c.verify.check import random_state

SPEC = """
name = "traj_{d}d"
dimension = {d}
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"
[parameters]
K = 1.3
gamma = 1.6
[kernel]
name = "cubic_spline"
"""
STEPS = 60


def setup(d, n=24, seed=3, K=None):
    plain = api.loads(SPEC.format(d=d))
    if K is not None:
        params = tuple((k, sp.Rational(K) if k == "K" else v) for k, v in plain.spec.parameters)
        plain = api.Model(replace(plain.spec, parameters=params))
    st = random_state(plain.spec, n, seed=seed, spread=0.3)
    st["v"] = 0.3 * st["v"]
    sensitive = api.Model(replace(plain.spec, sensitivities=("K",)))
    run = Leapfrog(plain, api.tangent(plain), api.adjoint(plain), st["m"], st["h"],
                   dt=0.05 * float(np.min(st["h"])), sensitive=sensitive)
    return run, st


@pytest.mark.slow
def test_the_adjoint_of_60_leapfrog_steps_is_the_transpose_of_their_tangent_linear_model():
    run, st = setup(1)
    rng = np.random.default_rng(0)
    x, v = st["x"], st["v"]
    _, _, points = run.run(x, v, STEPS)
    dx, dv = rng.normal(size=x.shape), rng.normal(size=x.shape)
    wx, wv = rng.normal(size=x.shape), rng.normal(size=x.shape)
    tx, tv = run.tangent_linear(points, dx, dv, {"K": 0.7})
    gx, gv, gtheta = run.adjoint_run(points, wx, wv)
    lhs = float(np.sum(wx * tx) + np.sum(wv * tv))
    rhs = float(np.sum(gx * dx) + np.sum(gv * dv) + gtheta["K"] * 0.7)
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs), (lhs, rhs)
    # a real map: the steps moved the particles and the derivative is not the identity's
    assert np.abs(points[-1][0] - x).max() > 1e-3 * float(np.min(st["h"]))
    assert abs(lhs - float(np.sum(wx * dx) + np.sum(wv * dv))) > 1e-3 * abs(lhs)


def misfit(run, x, v, target_x, target_v):
    xe, ve, points = run.run(x, v, STEPS)
    return 0.5 * float(np.sum((xe - target_x) ** 2) + np.sum((ve - target_v) ** 2)), xe, ve, points


@pytest.mark.slow
@pytest.mark.parametrize("d", [1, 2])
def test_the_adjoint_gradient_of_an_l2_misfit_matches_central_differences_of_whole_runs(d):
    run, st = setup(d)
    rng = np.random.default_rng(d)
    x, v = st["x"], st["v"]
    tx, tv = x + 0.01 * rng.normal(size=x.shape), v + 0.1 * rng.normal(size=x.shape)
    _, xe, ve, points = misfit(run, x, v, tx, tv)
    gx, gv, gtheta = run.adjoint_run(points, xe - tx, ve - tv)
    # d/dv0 along a random direction, by central differences of runs of the compiled model
    direction = rng.normal(size=x.shape)
    eps = 1e-6
    fd = (misfit(run, x, v + eps * direction, tx, tv)[0]
          - misfit(run, x, v - eps * direction, tx, tv)[0]) / (2 * eps)
    assert float(np.sum(gv * direction)) == pytest.approx(fd, rel=1e-6)
    # d/dK: runs with K +- eps (each its own compiled model)
    eps = 1e-5
    up = misfit(setup(d, K=1.3 + eps)[0], x, v, tx, tv)[0]
    down = misfit(setup(d, K=1.3 - eps)[0], x, v, tx, tv)[0]
    assert gtheta["K"] == pytest.approx((up - down) / (2 * eps), rel=1e-6)
    assert abs(gtheta["K"]) > 1e-6
