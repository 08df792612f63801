"""The tangent-linear and adjoint models of whole runs with adaptive h and dissipation
(issue 18, items 3-4): ``StateLeapfrog`` over a small periodic Sod tube with the Sod
scene's scheme (limited viscosity, conductivity, the Morris-Monaghan switch), whose
state is (x, v, A, alpha).  The dot-product test over 60 steps, and the adjoint
gradient of an L2 misfit against central differences of whole compiled runs, in the
initial state and in gamma and the viscosity coefficient."""

from dataclasses import replace

import numpy as np
import pytest

from lagrange2c import api
from lagrange2c.differentiate.trajectory import StateLeapfrog
from lagrange2c.ir.model import Simulation
from lagrange2c.simulate.scene_inputs import dissipation_from
from lagrange2c.simulate.scenes import sod

STEPS = 60
SWITCHED = sod.SCHEME[2]
CLASSIC = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 1.0}}


def tube(scheme, name, sensitivities, n=16, runtime=()):
    """The Sod scene's model with ``scheme`` and its run: n particles on the dense side."""
    spec = sod.MODEL.spec()
    diss = dissipation_from(scheme)
    evolved = ("A", "alpha") if diss.switch_alpha_min is not None else ("A",)
    spec = replace(spec, name=name, simulation=Simulation(diss, heat_field="A"),
                   smoothing=replace(spec.smoothing, tolerance=1e-14), runtime_parameters=runtime)
    plain = api.Model(spec)
    sensitive = api.Model(replace(spec, sensitivities=sensitivities))
    st = sod.initial(n)
    run = StateLeapfrog(plain, api.tangent(plain), api.adjoint(plain), st["m"], st["h"],
                        dt=0.002, sensitive=sensitive, evolved=evolved)
    # a little motion and entropy noise: no pair starts at the kink w = 0 of min(w, 0)
    # or at P_i = P_j, where sqrt|P_i - P_j| has an infinite slope (docs/sensitivities.md)
    rng = np.random.default_rng(0)
    q = {"A": st["A"] * (1 + 0.01 * rng.normal(size=len(st["m"]))), "alpha": np.full(len(st["m"]), 0.5)}
    return run, st["x"], run.initial(st["v"] + 0.01 * rng.normal(size=st["v"].shape), q)


@pytest.fixture(scope="module")
def switched():
    return tube(SWITCHED, "sod_run_switch", ("gamma",))


@pytest.mark.slow
def test_the_adjoint_of_60_dissipative_steps_is_the_transpose_of_their_tangent_linear_model(switched):
    run, x, y = switched
    rng = np.random.default_rng(1)
    _, ye, points = run.run(x, y, STEPS)
    dx, dy = rng.normal(size=x.shape), rng.normal(size=y.shape)
    wx, wy = rng.normal(size=x.shape), rng.normal(size=y.shape)
    tx, ty = run.tangent_linear(points, dx, dy, {"gamma": 0.3})
    gx, gy, theta = run.adjoint_run(points, wx, wy)
    lhs = float(np.sum(wx * tx) + np.sum(wy * ty))
    rhs = float(np.sum(gx * dx) + np.sum(gy * dy) + theta["gamma"] * 0.3)
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs), (lhs, rhs)
    # a real run: the shock formed (the switch rose somewhere) and the map is no identity
    assert ye[:, 2].max() > 0.52 and ye[:, 2].min() < 0.48  # the switch rose and decayed
    assert np.abs(points[-1][0] - x).max() > 1e-3
    assert abs(lhs - float(np.sum(wx * dx) + np.sum(wy * dy))) > 1e-3 * abs(lhs)


def set_parameters(run, **values):
    for model in (run.plain, run.tangent, run.adjoint, run.sensitive):
        model.set_parameters(**values)


def misfit(run, x, y, target):
    xe, ye, points = run.run(x, y, STEPS)
    return 0.5 * float(np.sum((xe - target[0]) ** 2) + np.sum((ye - target[1]) ** 2)), xe, ye, points


@pytest.mark.slow
def test_the_adjoint_gradient_of_a_dissipative_run_matches_central_differences_of_whole_runs():
    scheme = {**CLASSIC, "runtime_parameters": ["viscosity_alpha"]}
    run, x, y = tube(scheme, "sod_run_classic", ("gamma", "viscosity_alpha"), runtime=("gamma",))
    rng = np.random.default_rng(2)
    xt, yt, _ = run.run(x, y, STEPS)
    target = (xt + 1e-3 * rng.normal(size=x.shape), yt + 1e-2 * rng.normal(size=y.shape))
    _, xe, ye, points = misfit(run, x, y, target)
    gx, gy, theta = run.adjoint_run(points, xe - target[0], ye - target[1])
    direction = rng.normal(size=y.shape)  # v0 and A0 together
    # (small: a perturbation of 1e-5 moves some pairs across a kink of the limiter or of
    # min(w, 0) during the run, and the difference is then 1e-4 off; at 1e-7 it is 1e-8)
    eps = 1e-7
    fd = (misfit(run, x, y + eps * direction, target)[0]
          - misfit(run, x, y - eps * direction, target)[0]) / (2 * eps)
    assert float(np.sum(gy * direction)) == pytest.approx(fd, rel=1e-6)
    for name, value in (("gamma", 1.4), ("viscosity_alpha", 1.0)):
        step = 1e-6 * value
        values = []
        for e in (step, -step):
            set_parameters(run, **{name: value + e})
            values.append(misfit(run, x, y, target)[0])
        set_parameters(run, **{name: value})
        assert theta[name] == pytest.approx((values[0] - values[1]) / (2 * step), rel=1e-6), name
        assert abs(theta[name]) > 1e-8
