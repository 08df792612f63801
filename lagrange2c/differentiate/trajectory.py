"""The tangent-linear and adjoint models of a leapfrog run (fixed h, fixed dt, no
dissipation), in Python around the emitted tangent and adjoint models.

One step is the integrator's kick-drift-kick (templates/integrator.c.j2):

    v' = v + dt/2 a,   x1 = x + dt v',   a1 = a(x1, v'),   v1 = v' + dt/2 a1

with a carried from the step before (a0 = a(x0, v0)).  The tangent-linear model pushes
(dx, dv, da) through the same lines, da1 = J(x1, v') (dx1, dv') + sum_k da/dtheta_k
dtheta_k; the adjoint runs them backwards, each a(x1, v') by the adjoint model
(w^T J) at the point the forward run stored (every step is a checkpoint: the memory
is steps x N x 2d numbers).  Nothing here imports the compiled models: it takes any
objects with their ``evaluate(x, v, m, h, fields=...)``, so that this stage stays
before the code generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lagrange2c.differentiate.sensitivities import derivatives


@dataclass
class Leapfrog:
    """A fixed-step KDK run of one model and its derivatives.

    ``plain``: the model; ``tangent``/``adjoint``: ``api.tangent(model)`` and
    ``api.adjoint(model)``; ``sensitive``: the model with ``[outputs] sensitivities``
    (None: no parameter derivatives).  ``m``, ``h`` and ``fields`` stay fixed."""

    plain: Any
    tangent: Any
    adjoint: Any
    m: np.ndarray
    h: np.ndarray
    dt: float
    sensitive: Any = None
    fields: dict = field(default_factory=dict)

    @property
    def parameters(self) -> tuple[str, ...]:
        return () if self.sensitive is None else self.sensitive.spec.sensitivities

    def _eval(self, model, x, v, extra=None):
        return model.evaluate(x, v, self.m, self.h, fields={**self.fields, **(extra or {})}, threads=1)

    def accel(self, x, v):
        return self._eval(self.plain, x, v)["a"]

    @staticmethod
    def _columns(prefix, values, suffix):
        return {f"{prefix}{a}{suffix}": values[:, k] for k, a in enumerate("xyz"[:values.shape[1]])}

    def jvp(self, x, v, dx, dv):
        fixed = {f"{f}_dot": np.zeros(len(x)) for f in self.fields}  # the fields do not move
        out = self._eval(self.tangent, x, v, {**self._columns("", dx, "_dot"),
                                              **self._columns("v", dv, "_dot"), **fixed})
        return derivatives(out, "dot", x.shape[1], parameter=False)["a"]

    def vjp(self, x, v, abar):
        zero = np.zeros(len(x))
        out = self._eval(self.adjoint, x, v, {"rho_bar": zero, "drho_dt_bar": zero,
                                              **self._columns("a", abar, "_bar")})
        axes = "xyz"[:x.shape[1]]
        return (np.stack([out[f"{a}_bar"] for a in axes], 1),
                np.stack([out[f"v{a}_bar"] for a in axes], 1))

    def da_dparameters(self, x, v):
        if self.sensitive is None:
            return {}
        out = self._eval(self.sensitive, x, v)
        return {p: derivatives(out, p, x.shape[1])["a"] for p in self.parameters}

    def step(self, x, v, a):
        """One KDK step from (x, v) with a carried: (x1, v1, a1, the point (x1, v'))
        (one evaluation; checkpoint.py recomputes steps through it)."""
        half = v + 0.5 * self.dt * a
        x = x + self.dt * half
        a = self.accel(x, half)
        return x, half + 0.5 * self.dt * a, a, (x, half)

    def run(self, x, v, steps):
        """(x, v) after ``steps`` steps and the points (x1, v') where a was evaluated."""
        x, v = np.array(x, dtype=float), np.array(v, dtype=float)
        points = [(x, v)]
        a = self.accel(x, v)
        for _ in range(steps):
            x, v, a, point = self.step(x, v, a)
            points.append(point)
        return x, v, points

    def tangent_linear(self, points, dx, dv, dtheta=None):
        """(dx, dv) at the end of the run through ``points`` for initial (dx, dv) and
        parameter changes ``dtheta`` ({name: value})."""
        def da(point, dx, dv):
            x, v = point
            total = self.jvp(x, v, dx, dv)
            for p, d in self.da_dparameters(x, v).items():
                total = total + (dtheta or {}).get(p, 0.0) * d
            return total

        a = da(points[0], dx, dv)
        for point in points[1:]:
            half = dv + 0.5 * self.dt * a
            dx = dx + self.dt * half
            a = da(point, dx, half)
            dv = half + 0.5 * self.dt * a
        return dx, dv

    def adjoint_run(self, points, xbar, vbar):
        """The gradient (d/dx0, d/dv0, {parameter: d/dtheta}) of <xbar, x_end> + <vbar, v_end>,
        the steps backwards: at the start of step k, ``abar`` holds what the next step's
        half = v_k + dt/2 a_k gave a_k, and ``vbar`` the adjoint of v_k."""
        xbar, vbar = np.array(xbar, dtype=float), np.array(vbar, dtype=float)
        theta = dict.fromkeys(self.parameters, 0.0)
        abar = np.zeros_like(xbar)

        def through_a(k, abar):  # a_k = a(points[k]): its adjoint onto x_k, v' and theta
            x, v = points[k]
            gx, gv = self.vjp(x, v, abar)
            for p, d in self.da_dparameters(x, v).items():
                theta[p] += float(np.sum(abar * d))
            return gx, gv

        for k in range(len(points) - 1, 0, -1):
            abar = abar + 0.5 * self.dt * vbar  # v_k = half + dt/2 a_k
            gx, gv = through_a(k, abar)
            xbar = xbar + gx
            half = vbar + gv + self.dt * xbar  # x_k = x_(k-1) + dt half
            vbar, abar = half, 0.5 * self.dt * half  # half = v_(k-1) + dt/2 a_(k-1)
        gx, gv = through_a(0, abar)
        return xbar + gx, vbar + gv, theta
