"""Hydrostatic square (Saitoh & Makino 2013; Hopkins 2015): a dense square in
pressure equilibrium. Tests the spurious surface tension of standard SPH at a
contact discontinuity; exact: nothing moves. Taken at rest (v = 0) rather than
advected, so any motion is error, not transport."""

from __future__ import annotations

import numpy as np

from . import _util as U
from .base import Scene
from .gresho import ETA, KERNEL, MODEL  # the same 2D entropy-gas model

GAMMA = U.GAMMA_53
RHO_IN, RHO_OUT, P = 4.0, 1.0, 2.5


def _inside(x):
    return (np.abs(x[:, 0] - 0.5) < 0.25) & (np.abs(x[:, 1] - 0.5) < 0.25)


def initial(n):
    """n = outside lattice per side (rounded up to a multiple of 4); the square
    holds a lattice of half the spacing, so all masses are equal."""
    n = 4 * max(1, -(-n // 4))
    dx = 1.0 / n
    outer = U.grid([n, n], [0, 0], [1, 1])
    outer = outer[~_inside(outer)]
    inner = U.grid([n, n], [0.25, 0.25], [0.75, 0.75])
    x = np.concatenate([outer, inner])
    m, h = U.mass_and_h(np.full(len(x), RHO_OUT), dx, 2, KERNEL, eta=ETA)
    h = np.where(_inside(x), h / 2, h)
    return U.state(x, np.zeros_like(x), m, h, A=P / np.where(_inside(x), RHO_IN, RHO_OUT) ** GAMMA)


def density(x):
    return np.where(_inside(np.asarray(x)), RHO_IN, RHO_OUT)


def intended(n):
    x = initial(n)["x"]
    return {"rho": density(x), "pressure": np.full(len(x), P)}


def exact(snap):
    x = np.asarray(snap["x"])  # v = 0: the initial field at the current positions
    return {"rho": density(x), "pressure": np.full(len(x), P)}


def diagnostics(snaps):
    p = np.asarray(snaps[-1]["pressure"])
    return {"pressure_scatter": float(np.std(p) / np.mean(p))}


def plot(snap, path):
    U.plot_2d("square", snap, path, color="rho")


SCENES = [Scene(name="square", description="hydrostatic square, rho 4 | 1, P = 2.5, at rest",
                model_toml=MODEL, t_end=1.0, initial=initial, default_n=32, dimension=2,
                exact=exact, plot=plot, diagnostics=diagnostics)]
