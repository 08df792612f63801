"""Shared helpers for the built-in scenes: lattices, masses, glasses, plots.

Why masses are corrected: on a lattice the SPH sum sum_j m W_ij differs from
m/dx^d by a kernel-dependent factor S (up to ~1e-3 for Wendland kernels with
h = 1.2-1.3 dx); that bias would swamp a 1e-4 sound wave, or a Tait pressure
(dP = c0^2 drho).  Scaling every mass by 1/S makes the summed density the
intended one on a lattice, with fixed or adaptive h alike.
"""

from __future__ import annotations

import functools
import math

import numpy as np

GAMMA_53 = 5.0 / 3.0


# ------------------------------------------------------------------------ kernels
@functools.lru_cache(maxsize=None)
def kernel(name, d):
    """(f(q) vectorised, support, sigma_d) of a built-in kernel, derived from
    lagrange2c.front.kernels (W = sigma f(r/h)/h^d), so no kernel formula is typed twice."""
    import sympy as sp

    from lagrange2c.front.kernels import make_kernel
    from lagrange2c.ir.symbols import Q

    k = make_kernel(d, name=name)
    f = sp.lambdify(Q, k.f, "numpy")
    supp = float(k.support)

    def fv(q):
        q = np.asarray(q, dtype=float)
        out = np.zeros_like(q)
        inside = q < supp
        out[inside] = np.broadcast_to(f(q[inside]), q[inside].shape)
        return out
    return fv, supp, float(k.sigma)


def lattice_sum(name, d, q):
    """S(q) = dx^d sum_k W(|k| dx, q dx) over a square/cubic lattice (self included)."""
    f, supp, sigma = kernel(name, d)
    K = int(math.ceil(supp * q)) + 1
    k = np.arange(-K, K + 1, dtype=float)
    r = np.sqrt(sum(g**2 for g in np.meshgrid(*([k] * d), indexing="ij")))
    return float(sigma * f(r / q).sum() / q**d)


def lattice_q(name, d, *, q=None, eta=None):
    """h/dx: q itself (fixed h), or the self-consistent solution of
    q = eta S(q)^(-1/d) that adaptive smoothing converges to."""
    if q is not None:
        return q
    q = eta
    for _ in range(50):
        q = eta * lattice_sum(name, d, q) ** (-1.0 / d)
    return q


@functools.lru_cache(maxsize=None)
def lattice_numbers(name, d, *, q=None, eta=None):
    """(h/dx, S) of ``lattice_q`` and ``lattice_sum``, kept in the model cache: they
    need the kernel's formula, which SymPy gives (its import and the lambdify cost
    ~0.5 s of a warm run); the key names the kernel, d, q or eta and the versions
    (the code digest covers front/kernels.py)."""
    from lagrange2c.errors import Lagrange2cError
    from lagrange2c.run import modelcache

    inputs = {"kernel": str(name), "dimension": int(d),
              "q": None if q is None else float(q), "eta": None if eta is None else float(eta)}
    key = modelcache.value_key("lattice q and sum", inputs)
    try:
        value = modelcache.load_value(key) if key else None
    except (OSError, Lagrange2cError):  # (an unusable cache: it only saves time)
        key = value = None
    if (isinstance(value, list) and len(value) == 2
            and all(type(v) is float and math.isfinite(v) and v > 0 for v in value)):
        return value[0], value[1]
    qq = lattice_q(name, d, q=q, eta=eta)
    s = lattice_sum(name, d, qq)
    if key:
        try:
            modelcache.store_value(key, [float(qq), float(s)])
        except (OSError, Lagrange2cError):
            pass
    return qq, s


def mass_and_h(rho, dx, d, kname, *, q=None, eta=None):
    """Per-particle masses giving summed density rho on a lattice of spacing dx,
    and h (= eta (m/rho)^(1/d) in the adaptive case)."""
    q, s = lattice_numbers(kname, d, q=q, eta=eta)
    rho = np.asarray(rho, dtype=float)
    return rho * dx**d / s, np.full(rho.shape, q * dx)


@functools.lru_cache(maxsize=8)
def _glass(n, d, kname, eta, lower, iterations, jitter, seed):
    from lagrange2c.api import Model  # (scenes import the package lazily: no import cycle)
    from lagrange2c.front.builder import SpecBuilder

    gas = SpecBuilder(f"glass_{d}d_{kname}", d, "rho*v2/2 - rho*u", {"u": "rho"}, {}, kname,
                      smoothing="adaptive", eta=eta, box=(lower, [1.0] * d, True))
    compiled = Model(gas.spec(source="<glass relaxation>")).compiled
    dx = 1.0 / n
    rng = np.random.default_rng(seed)
    x = grid([n] * d, lower, [lo + 1.0 for lo in lower])
    x += rng.uniform(-0.5, 0.5, x.shape) * jitter * dx
    lo = np.asarray(lower, dtype=float)
    m = np.full(len(x), dx**d)
    h = np.full(len(x), lattice_q(kname, d, eta=eta) * dx)
    zero = np.zeros_like(x)
    for _ in range(iterations):
        out = compiled.evaluate(x, zero, m, h)
        h = out["h"]
        # P = rho^2, c^2 = 2 rho: a step of 0.1 h^2 a / c^2 is stable (0.4 is not),
        # capped at 0.2 dx for the first steps of a jittered set
        step = 0.1 * h[:, None] ** 2 * out["a"] / (2 * out["rho"][:, None])
        norm = np.sqrt((step**2).sum(axis=1))[:, None]
        step *= np.minimum(1.0, 0.2 * dx / np.maximum(norm, 1e-300))
        x = lo + np.mod(x + step - lo, 1.0)
    out = compiled.evaluate(x, zero, m, h)
    return x, out["h"], out["rho"]


def glass(n, d, kname, eta, *, lower=None, iterations=200, jitter=1.0, seed=0, tile=None):
    """A glass-like set of n^d equal-mass particles filling the periodic unit box
    [lower, lower + 1)^d: a lattice jittered by up to jitter/2 dx per axis, then
    relaxed by steepest descent of the SPH energy of a gas with P = rho^2 (the
    same derived equations as any model, compiled through lagrange2c; no damping
    constants to tune): particles move along the pressure force until the summed
    density is uniform (to ~2e-3 after 200 steps in 2D). Returns (x, h, rho) for
    masses dx^d; kept in memory (lru_cache), nothing is written to disk.
    ``tile`` (a divisor of n): relax a periodic glass of tile^d particles and repeat
    it (n/tile)^d times; the relaxation is scale-free, and a 3D glass of 24^3 takes
    ~2 min to relax whole against ~3 s for 8^3 tiles. The tile must hold the kernel
    reach (about 2.4 dx at eta 1.2) within half its side.
    Why: lattice rows through a point explosion channel it into jets along the
    lattice axes (Sedov on a square lattice); a glass has no preferred direction."""
    lower = np.asarray(lower if lower is not None else [0.0] * d, dtype=float)
    tile = int(tile or n)
    if n % tile:
        raise ValueError(f"tile {tile} does not divide n = {n}")
    x, h, rho = _glass(tile, int(d), kname, float(eta), (0.0,) * d, int(iterations),
                       float(jitter), int(seed))
    k = n // tile
    if k > 1:
        shifts = np.stack([g.ravel() for g in np.meshgrid(*([np.arange(k)] * d),
                                                          indexing="ij")], axis=1)
        x = ((x[None, :, :] + shifts[:, None, :]) / k).reshape(-1, d)
        h = np.tile(h / k, len(shifts))
        rho = np.tile(rho, len(shifts))  # masses dx^d shrink with the volume: rho unchanged
    return lower + x, h.copy(), rho.copy()


def grid(counts, lower, upper):
    """Cell-centred lattice points, (N, d) float64, x varying slowest."""
    axes = [lo + (np.arange(c) + 0.5) * (hi - lo) / c for c, lo, hi in zip(counts, lower, upper)]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)


def state(x, v, m, h, **fields):
    out = {"x": np.ascontiguousarray(x, dtype=np.float64),
           "v": np.ascontiguousarray(v, dtype=np.float64),
           "m": np.ascontiguousarray(m, dtype=np.float64),
           "h": np.ascontiguousarray(h, dtype=np.float64)}
    for k, a in fields.items():
        out[k] = np.ascontiguousarray(a, dtype=bool if k == "fixed" else np.float64)
    return out


def speed(v):
    return np.sqrt((np.asarray(v) ** 2).sum(axis=1))


def radial_bins(r, values, rmax, nbins=50):
    """Mean of values in radial bins (centres, means; NaN for empty bins)."""
    edges = np.linspace(0.0, rmax, nbins + 1)
    idx = np.digitize(r, edges) - 1
    ok = (idx >= 0) & (idx < nbins)
    cnt = np.bincount(idx[ok], minlength=nbins)
    tot = np.bincount(idx[ok], weights=values[ok], minlength=nbins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 0.5 * (edges[1:] + edges[:-1]), np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


# -------------------------------------------------------------------------- plots
def _figure(rows, cols, figsize, **kw):
    """(figure, axes) drawn by Agg, without pyplot: its import (backends, the figure
    manager) was a third of the plotting time of a warm run, and a figure that is not
    registered with pyplot needs no close()."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(rows, cols, **kw)


def title(scene, snap):
    return f"{scene}  N = {len(snap['m'])}  t = {float(snap['t']):.4g}"


def plot_1d(name, snap, path, exact=None, keys=("rho", "vx", "pressure")):
    """rho, v, P vs x, with the exact solution as a line."""
    x = np.asarray(snap["x"])[:, 0]
    vals = {"rho": snap["rho"], "vx": np.asarray(snap["v"])[:, 0], "pressure": snap["pressure"]}
    order = np.argsort(x)
    fig, axs = _figure(len(keys), 1, (7, 2.4 * len(keys)), sharex=True)
    for ax, k in zip(axs, keys):
        ax.plot(x[order], np.asarray(vals[k])[order], ".", ms=3, label="SPH")
        if exact is not None and k in exact:
            ax.plot(x[order], np.asarray(exact[k])[order], "k-", lw=1, label="exact")
        ax.set_ylabel(k)
    axs[0].legend(loc="best", fontsize=8)
    axs[-1].set_xlabel("x")
    fig.suptitle(title(name, snap))
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def plot_2d(name, snap, path, color="rho", profile=None, lims=None, xlabel="r"):
    """Scatter coloured by density (or |v|), optionally a radial profile panel:
    profile = (r, sph values, r_line, exact line or None, ylabel)."""
    x = np.asarray(snap["x"])
    c = speed(snap["v"]) if color == "speed" else np.asarray(snap[color])
    ncol = 2 if profile is not None else 1
    fig, axs = _figure(1, ncol, (6 * ncol, 5), squeeze=False)
    ax = axs[0, 0]
    fixed = np.asarray(snap.get("fixed", np.zeros(len(x), bool)), dtype=bool)
    sc = ax.scatter(x[~fixed, 0], x[~fixed, 1], c=c[~fixed], s=max(0.5, 4000 / len(x)),
                    cmap="viridis", linewidths=0)
    if fixed.any():
        ax.scatter(x[fixed, 0], x[fixed, 1], c="0.6", s=max(0.5, 4000 / len(x)), linewidths=0)
    fig.colorbar(sc, ax=ax, label="|v|" if color == "speed" else color)
    ax.set_aspect("equal")
    if lims:
        ax.set_xlim(lims[0]), ax.set_ylim(lims[1])
    ax.set_xlabel("x"), ax.set_ylabel("y")
    if profile is not None:
        r, vals, rl, line, ylabel = profile
        ax2 = axs[0, 1]
        ax2.plot(r, vals, ".", ms=2, label="SPH")
        if line is not None:  # (None: no exact solution applies)
            ax2.plot(rl, line, "k-", lw=1.2, label="exact")
        ax2.set_xlabel(xlabel), ax2.set_ylabel(ylabel), ax2.legend(fontsize=8)
    fig.suptitle(title(name, snap))
    fig.tight_layout()
    fig.savefig(path, dpi=100)


_REFERENCES = ("exact", "linear", "ritter", "reference")  # drawn beside the quantity they name


def plot_series(name, series, path):
    """The diagnostics against t, one panel per quantity, those named alike together
    (``front`` with ``front_ritter``); a log axis where a quantity spans decades.
    Returns False (and writes nothing) when there is no series to plot."""
    t = np.asarray(series["t"], dtype=float)
    keys = [k for k, v in series.items() if k != "t" and not k.startswith("t_")
            and isinstance(v, list) and len(v) == len(t)
            and np.isfinite(np.asarray(v, dtype=float)).any()]
    panels: dict[str, list[str]] = {}
    for k in keys:
        base, _, suffix = k.rpartition("_")
        panels.setdefault(base if suffix in _REFERENCES and base in panels else k, []).append(k)
    if not panels:
        return False
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axs = _figure(rows, cols, (4.5 * cols, 3 * rows), squeeze=False)
    for ax, (base, names) in zip(axs.flat, panels.items()):
        for k in names:
            v = np.asarray(series[k], dtype=float)
            ax.plot(t, v, ".-" if k == base else "k--", ms=3, lw=1, label=k)
        vals = np.concatenate([np.asarray(series[k], dtype=float) for k in names])
        pos = vals[np.isfinite(vals) & (vals > 0)]
        if len(pos) == np.isfinite(vals).sum() and len(pos) and pos.max() > 100 * pos.min():
            ax.set_yscale("log")
        ax.set_xlabel("t"), ax.set_title(base, fontsize=9)
        if len(names) > 1:
            ax.legend(fontsize=7)
    for ax in list(axs.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(f"{name}: diagnostics")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return True
