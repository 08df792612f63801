"""Calibration by the adjoint (issue 18, item 5): fit run-time
parameters of the model and the amplitudes of an initial velocity perturbation so
that a fixed-step leapfrog run ends at a target state.

The unknowns are p = (theta_1..theta_n, c_1..c_k); the run starts at
(x0, v_base + sum c_j mode_j) with the parameters ``name`` = theta, and the misfit is
J(p) = 1/2 |x_end - x*|^2 + 1/2 |v_end - v*|^2 (+ 1/2 |rho_end - rho*|^2 with "rho" in
``fields``; positions by the nearest periodic image).  Its gradient comes from
``Leapfrog.adjoint_run``: dJ/dc_j = <dJ/dv0, mode_j>, dJ/dtheta from the sensitivity
model, the density's share through one more adjoint evaluation at the end state.  Each
parameter must be both a run-time parameter ([codegen] runtime_parameters, so that
changing it recompiles nothing) and a sensitivity ([outputs] sensitivities) of every
model the ``Leapfrog`` holds (``lagrange2c fit`` makes it both: studies/fit.py).

``ProfileCalibration`` does the same for a ``StateLeapfrog`` run (adaptive h and a
scene's dissipation), fitting run-time parameters such as gamma and the viscosity's alpha
to a density and velocity profile at the end of the run.

``Calibration`` counts whole forward runs and adjoint runs, so that the adjoint-driven
fit can be compared with a gradient-free one and with central finite differences.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lagrange2c.differentiate.sensitivities import SensitivityError, derivatives
from lagrange2c.differentiate.trajectory import Leapfrog, StateLeapfrog

FIELDS = ("x", "v", "rho")  # what a misfit may compare at the end time


@dataclass
class Calibration:
    """The misfit J(p) of p = (theta_1..theta_n, c_1..c_k): a run from
    (x0, v_base + sum c_j mode_j) with the parameters ``name`` (one name or a tuple)
    set to theta, against the target's ``fields`` at the end.  ``period``: the box
    side of each axis where it is periodic, else 0 (positions compared by the nearest
    image); ``checkpoint``: a ``checkpoint.Checkpointing`` of ``run`` (None: every
    step stored)."""

    run: Leapfrog
    name: str | tuple[str, ...]
    x0: np.ndarray
    v_base: np.ndarray
    modes: np.ndarray  # (k, N, d): the velocity perturbation's shapes
    steps: int
    target_x: np.ndarray
    target_v: np.ndarray
    fields: tuple[str, ...] = ("x", "v")
    target_rho: np.ndarray | None = None
    period: np.ndarray | None = None
    checkpoint: Any = None
    forward_runs: int = 0
    adjoint_runs: int = 0
    history: list = field(default_factory=list)  # (forward runs so far, misfit) per evaluation

    def __post_init__(self):
        for name in self.names:
            if name not in self.run.parameters:
                raise SensitivityError(f"{name!r} is not a sensitivity of the model "
                                       f"(sensitivities: {', '.join(self.run.parameters) or 'none'})")
        bad = [f for f in self.fields if f not in FIELDS] or (not self.fields and ["(none)"])
        if bad:
            raise SensitivityError(f"misfit field {bad[0]!r}: one of {', '.join(FIELDS)}")
        if "rho" in self.fields and self.target_rho is None:
            raise SensitivityError("a misfit of rho needs target_rho")

    @property
    def names(self) -> tuple[str, ...]:
        return (self.name,) if isinstance(self.name, str) else tuple(self.name)

    def _start(self, p):
        p = np.asarray(p, dtype=float)
        n = len(self.names)
        values = {name: float(v) for name, v in zip(self.names, p[:n])}
        for model in (self.run.plain, self.run.tangent, self.run.adjoint, self.run.sensitive):
            if model is not None:  # (the tangent-linear model is optional here)
                model.set_parameters(**values)
        return self.v_base + np.tensordot(p[n:], self.modes, axes=1)

    def _nearest(self, dx):
        if self.period is None:
            return dx
        side = np.where(self.period > 0, self.period, np.inf)
        return dx - side * np.round(dx / side)  # (inf: round(0) * inf would be nan)

    def _density(self, x, v):
        return self.run._eval(self.run.plain, x, v)["rho"]

    def _forward(self, p):
        v0 = self._start(p)
        runner = self.checkpoint or self.run
        xe, ve, points = runner.run(self.x0, v0, self.steps)
        self.forward_runs += 1
        dx, dv = self._nearest(xe - self.target_x), ve - self.target_v
        misses = {"x": dx, "v": dv}
        if "rho" in self.fields:
            misses["rho"] = self._density(xe, ve) - self.target_rho
        value = 0.5 * sum(float(np.sum(misses[f] ** 2)) for f in self.fields)
        self.history.append((self.forward_runs, value))
        return value, misses, (xe, ve), points

    def misfit(self, p):
        return self._forward(p)[0]

    def _end_cotangents(self, misses, end):
        """(xbar, vbar, {theta: d/dtheta}) of J at the end state, before the run's adjoint."""
        xbar = misses["x"] if "x" in self.fields else np.zeros_like(self.x0)
        vbar = misses["v"] if "v" in self.fields else np.zeros_like(self.x0)
        theta = dict.fromkeys(self.names, 0.0)
        if "rho" in self.fields:  # rho(x_end): its adjoint onto x_end (and v_end)
            x, v = end
            zero, axes = np.zeros(len(x)), "xyz"[:x.shape[1]]
            out = self.run._eval(self.run.adjoint, x, v, {
                "rho_bar": misses["rho"], "drho_dt_bar": zero, **{f"a{a}_bar": zero for a in axes}})
            xbar = xbar + np.stack([out[f"{a}_bar"] for a in axes], 1)
            vbar = vbar + np.stack([out[f"v{a}_bar"] for a in axes], 1)
            out = self.run._eval(self.run.sensitive, x, v)
            for name in self.names:
                drho = derivatives(out, name, x.shape[1]).get("rho")
                if drho is not None:
                    theta[name] += float(np.sum(misses["rho"] * drho))
        return xbar, vbar, theta

    def value_and_gradient(self, p):
        """J(p) and its adjoint gradient: one forward run and one adjoint run."""
        value, misses, end, points = self._forward(p)
        xbar, vbar, theta = self._end_cotangents(misses, end)
        _, gv, through = self.run.adjoint_run(points, xbar, vbar)
        self.adjoint_runs += 1
        grad = [theta[n] + through[n] for n in self.names]
        return value, np.concatenate([grad, np.tensordot(self.modes, gv, axes=([1, 2], [0, 1]))])

    def value_and_fd_gradient(self, p, eps=1e-6):
        """J(p) and its gradient by central differences: 1 + 2 len(p) forward runs."""
        p = np.asarray(p, dtype=float)
        value = self.misfit(p)
        grad = np.empty_like(p)
        for j in range(len(p)):
            step = eps * max(1.0, abs(p[j]))
            up, down = p.copy(), p.copy()
            up[j] += step
            down[j] -= step
            grad[j] = (self.misfit(up) - self.misfit(down)) / (2 * step)
        return value, grad

    def reset(self):
        self.forward_runs = self.adjoint_runs = 0
        self.history = []


METHODS = ("adjoint L-BFGS-B", "finite-difference L-BFGS-B", "Nelder-Mead")
# the fit file's spelling (`lagrange2c fit`) of each method
METHOD_KEYS = {"lbfgsb-adjoint": METHODS[0], "lbfgsb-fd": METHODS[1], "nelder-mead": METHODS[2]}


def fit(problem: Calibration, p0, method, bounds=None, maxiter=200, tol=1e-14):
    """Minimise ``problem``'s misfit from ``p0`` by one of METHODS (or its METHOD_KEYS
    spelling; Nelder-Mead ignores ``bounds``); returns a dict with the solution, the
    misfit, the forward and adjoint runs, the wall time, SciPy's verdict and the
    history (forward runs, misfit).
    Needs SciPy (the optional [mpi] extra brings it)."""
    from scipy.optimize import minimize

    method = METHOD_KEYS.get(method, method)
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}: one of {', '.join(METHODS)}")
    problem.reset()
    start = time.perf_counter()
    if method == "Nelder-Mead":  # unbounded: SciPy's bounded variant collapsed onto a bound here
        res = minimize(problem.misfit, p0, method="Nelder-Mead",
                       options={"maxfev": maxiter * 5, "xatol": 1e-8, "fatol": tol})
    else:
        fun = problem.value_and_gradient if method.startswith("adjoint") else problem.value_and_fd_gradient
        res = minimize(fun, p0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": maxiter, "ftol": tol, "gtol": 1e-12})
    return {"method": method, "p": np.asarray(res.x), "misfit": float(res.fun),
            "forward_runs": problem.forward_runs, "adjoint_runs": problem.adjoint_runs,
            "wall_s": time.perf_counter() - start, "success": bool(res.success),
            "message": str(res.message), "history": list(problem.history)}


@dataclass
class ProfileCalibration:
    """Fit run-time parameters of a ``StateLeapfrog`` run (adaptive h, dissipation: e.g.
    gamma and the viscosity's alpha of a shock tube) to a target density and velocity
    profile at its end: J(p) = 1/2 |rho_end - rho*|^2 + 1/2 |v_end - v*|^2.

    ``names``: the parameters p, each a run-time parameter and a sensitivity of every
    model the run holds.  ``start(p)`` gives the initial y0 = (v0, q0) and dy0/dp (one
    (N, k) array per name), for an initial state that depends on p (the entropy
    A0 = P0 / rho0^gamma of given pressures and densities depends on gamma).  The
    gradient: the adjoint of the final density (the adjoint model at the end), then the
    run's adjoint, then dJ/dp_j = theta_j + <ybar_0, dy0/dp_j> + <rho - rho*, drho/dp_j>.
    The counters and ``history`` are those of :class:`Calibration`, so :func:`fit` runs it.
    """

    run: StateLeapfrog
    names: tuple[str, ...]
    x0: np.ndarray
    start: Callable[[np.ndarray], tuple[np.ndarray, list]]
    steps: int
    target_rho: np.ndarray
    target_v: np.ndarray
    forward_runs: int = 0
    adjoint_runs: int = 0
    history: list = field(default_factory=list)

    def __post_init__(self):
        missing = [n for n in self.names if n not in self.run.parameters]
        if missing:
            raise SensitivityError(f"{missing[0]!r} is not a sensitivity of the model "
                                   f"(sensitivities: {', '.join(self.run.parameters) or 'none'})")

    def _set(self, p):
        values = {n: float(v) for n, v in zip(self.names, p)}
        for model in (self.run.plain, self.run.tangent, self.run.adjoint, self.run.sensitive):
            if model is not None:
                model.set_parameters(**values)

    def profile(self, p):
        """(rho, v) at the end of the run from p, the end point (x, y, h) and the points."""
        p = np.asarray(p, dtype=float)
        self._set(p)
        y0, _ = self.start(p)
        xe, ye, points = self.run.run(self.x0, y0, self.steps)
        out = self.run._eval(self.run.plain, xe, ye, points[-1][2])
        self.forward_runs += 1
        return out["rho"], ye[:, :self.run.d], (xe, ye, out.get("h", points[-1][2])), points

    def _forward(self, p):
        rho, v, end, points = self.profile(p)
        drho, dv = rho - self.target_rho, v - self.target_v
        value = 0.5 * float(np.sum(drho * drho) + np.sum(dv * dv))
        self.history.append((self.forward_runs, value))
        return value, drho, dv, end, points

    def misfit(self, p):
        return self._forward(p)[0]

    def value_and_gradient(self, p):
        """J(p) and its adjoint gradient: one forward run and one adjoint run."""
        p = np.asarray(p, dtype=float)
        value, drho, dv, end, points = self._forward(p)
        xbar, ybar = self.run.vjp(end, np.zeros((len(drho), len(self.run._rates()))), {"rho": drho})
        ybar[:, :self.run.d] += dv
        _, gy0, theta = self.run.adjoint_run(points, xbar, ybar)
        self.adjoint_runs += 1
        _, dy0 = self.start(p)
        direct = self.run._eval(self.run.sensitive, *end)  # rho's own dependence on p
        grad = np.array([theta[n] + float(np.sum(gy0 * dy0[j]))
                         + float(np.sum(drho * direct.get(f"drho_d{n}", 0.0)))
                         for j, n in enumerate(self.names)])
        return value, grad

    def value_and_fd_gradient(self, p, eps=1e-6):
        """J(p) and its gradient by central differences: 1 + 2 len(p) forward runs."""
        return Calibration.value_and_fd_gradient(self, p, eps)  # type: ignore[arg-type]

    def reset(self):
        self.forward_runs = self.adjoint_runs = 0
        self.history = []
