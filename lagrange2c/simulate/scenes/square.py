"""Hydrostatic square (Saitoh & Makino 2013; Hopkins 2015): a dense square in
pressure equilibrium. Tests the spurious surface tension of standard SPH at a
contact discontinuity; exact: nothing moves. Taken at rest (v = 0) rather than
advected, so any motion is error, not transport."""

from __future__ import annotations

import dataclasses

import numpy as np

from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene
from lagrange2c.simulate.scenes.gresho import ETA, KERNEL, MODEL  # the same 2D entropy-gas model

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


def _dense(snap):
    """The particles that started in the square (their entropy A is the inner one)."""
    return np.asarray(snap["A"]) < 0.5 * (P / RHO_OUT**GAMMA + P / RHO_IN**GAMMA)


def squareness(snap0, snap, n):
    """How far the dense particles (those that started in the square, by their initial
    A) have left the square shape (0 at t = 0):

    * ``misplaced``: fraction of the dense particles outside the initial square, plus
      light ones inside it, over the number of dense ones (what rounding-off moves);
    * ``corner_shift``: mean over the four corners of the growth of the distance from
      the square's corner to its nearest dense particle, in units of the inner spacing
      dx/2 (rounded corners recede);
    * ``displacement``: mean |x(t) - x(0)| over all particles, in units of dx (exact: 0).
    """
    n = 4 * max(1, -(-n // 4))
    dx = 1.0 / n
    # by their initial entropy: conductivity moves A across the contact, and the
    # particles keep their order in the snapshots
    dense = _dense(snap0)
    x, x0 = np.asarray(snap["x"]), np.asarray(snap0["x"])
    inside = _inside(x)
    misplaced = float(((dense & ~inside).sum() + (~dense & inside).sum()) / dense.sum())
    shift = []
    for cx in (0.25, 0.75):
        for cy in (0.25, 0.75):
            d0 = np.hypot(x0[dense, 0] - cx, x0[dense, 1] - cy).min()
            d1 = np.hypot(x[dense, 0] - cx, x[dense, 1] - cy).min()
            shift.append(d1 - d0)
    sep = x - x0
    sep -= np.round(sep)  # periodic unit box
    return {"misplaced": misplaced, "corner_shift": float(np.mean(shift) / (dx / 2)),
            "displacement": float(np.mean(np.sqrt((sep**2).sum(axis=1))) / dx)}


def diagnostics(snaps):
    p = np.asarray(snaps[-1]["pressure"])
    n = int(round(np.sqrt((~_dense(snaps[0])).sum() * 4 / 3)))  # outer lattice per side
    A0, A = np.asarray(snaps[0]["A"]), np.asarray(snaps[-1]["A"])
    out = {"pressure_scatter": float(np.std(p) / np.mean(p)),
           # dissipation heats A (exact: unchanged); conductivity also moves it across the edge
           "entropy_change": float(np.mean(np.abs(A / A0 - 1)))}
    out.update(squareness(snaps[0], snaps[-1], n))
    return out


def plot(snap, path, valid=True):
    U.plot_2d("square", snap, path, color="rho")


# Pressure-entropy SPH (Saitoh & Makino 2013; Hopkins 2013) as a Lagrangian: the
# interpolant is y_i = sum_j m_j A_j^(1/gamma) W_ij (= P_i^(1/gamma), smooth across
# the contact where the mass density jumps), u_i = A_i^(1/gamma) y_i^(gamma-1)/(gamma-1);
# the equations of motion are derived from it like any model's.
PE_MODEL = dataclasses.replace(MODEL, name="pressure_entropy_gas_2d", weight="A**(1/gamma)",
                               definitions={"u": "A**(1/gamma)*rho**(gamma - 1)/(gamma - 1)"})


SCENES = [Scene(name="square", description="hydrostatic square, rho 4 | 1, P = 2.5, at rest",
                model=MODEL, t_end=1.0, initial=initial, default_n=32, dimension=2,
                exact=exact, plot=plot, diagnostics=diagnostics, min_particles=5,
                particles="particles per side outside the square, rounded up to a multiple "
                          "of 4 (7 n^2/4 in all: the square holds 4 times the density at half "
                          "the spacing)")]
SCENES.append(dataclasses.replace(
    SCENES[0], name="square_pressure_entropy", model=PE_MODEL,
    description="hydrostatic square with pressure-entropy SPH (derived from its Lagrangian), "
                "viscosity alpha = 1",
    # without dissipation the lattice-interface noise grows (rms v 0.18 at t = 1, n = 32)
    # and the phases interpenetrate; constant alpha = 1 damps it (docs/scenes.md). The heat
    # goes into A at dA/dt = m q / (dE/dA), neighbours' weighted densities included.
    # No conductivity: it evens out P but moves entropy across the contact.
    dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0}},
    # the output 'rho' is the weighted sum y = P^(1/gamma), not the mass density
    exact=lambda snap: {"pressure": np.full(len(snap["m"]), P)}))
