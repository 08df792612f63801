"""The run-time side of ``[codegen] precision`` (docs/precision.md): a float32 build
refuses a state it cannot evaluate within its documented bound.

The C narrows to float32 every value a pair reads (the separation and the i-j
differences of fields are formed in double first).  float32 keeps its 24 bits between
2^-126 and 2^128; the terms of a pair multiply up to three values that carry units
(m_j, a velocity difference, a field; the rest, q, dx/r, is of order one), so every
non-zero value of every input but the positions must lie within [SAFE_MIN, SAFE_MAX]
= 2^-40 .. 2^40, and a product of three within float32's normal range.  Outside, a
term may underflow into float32's subnormals (digits lost, silently) or overflow
(infinity: the C then returns ERR_NONFINITE_RESULT).  Not checked: a per-particle
factor the C derives (dL/drho / h^4, ...) that underflows although the inputs are in
the window (docs/precision.md).

A 3D float32 build's scan of the candidates (emit/precision.py, relative_copies)
decides which are within reach on float32 copies of the positions relative to their
cell: a particle's offset from its cell's corner, at most a few cell widths W, is held
to 2^-24 W.  It refuses (scan_problem) a state where that is more than SCAN_TOL of the
smallest particle's reach: h varying by more than ~4000, or far-flung particles, whose
sparse cells are much wider than the reach.  No SymPy here: a warm run imports none.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from lagrange2c.errors import StateError
from lagrange2c.ir.layout import CELL_BUDGET, CELL_SHAPE

#: the window of magnitudes a float32 build accepts (2^-40 .. 2^40: about 9e-13 .. 1.1e12)
SAFE_MIN, SAFE_MAX = 2.0**-40, 2.0**40

#: a float32 build's documented bound: every output within it of double's, norm-wise
FLOAT32_BOUND = 1e-5


def check_tolerance(precision: str) -> float:
    """The default tolerance of ``lagrange2c check`` against SymPy: double's round-off,
    or a float32 build's documented bound (docs/precision.md)."""
    return 1e-12 if precision == "double" else FLOAT32_BOUND


class PrecisionError(StateError):
    """A state that a float32 build ([codegen] precision = "mixed" or "single") cannot
    evaluate within its documented bound: rescale the units, or build in double."""


def state_problem(arrays: Mapping[str, np.ndarray]) -> str | None:
    """Why a float32 evaluation of these arrays would not hold its bound (None: it holds)."""
    for name, values in arrays.items():
        v = np.abs(np.asarray(values, dtype=float))
        nonzero = v[v > 0.0]
        if not nonzero.size:
            continue
        lo, hi = float(nonzero.min()), float(nonzero.max())
        if lo < SAFE_MIN or hi > SAFE_MAX:
            return (f"{name} has a value of magnitude {lo if lo < SAFE_MIN else hi:.3g}, outside "
                    f"[{SAFE_MIN:.3g}, {SAFE_MAX:.3g}], where a float32 build holds its bound "
                    '(docs/precision.md): rescale the units, or build with precision = "double"')
    return None


def check_state(precision: str, cols: Mapping[str, np.ndarray], names: Iterable[str],
                source: str = "") -> None:
    """PrecisionError if a ``precision`` build cannot evaluate ``cols[names]``."""
    if precision == "double":
        return
    why = state_problem({n: cols[n] for n in names if n in cols})
    if why:
        raise PrecisionError(f"{source}: {why}" if source else why)


#: the largest relative error of a distance that the float32 scan may make at the
#: smallest particle's reach (a pair that near the support's edge adds a kernel value
#: of order SCAN_TOL^3 of its peak, or less, for the library's kernels)
SCAN_TOL = 1e-3


def scan_cells(pos: Sequence[np.ndarray], reach: float) -> tuple[list[float], list[float]]:
    """The C's cell widths and extents per axis (l2c_cells_build, open axes)."""
    n = len(pos[0])
    max_cells = float(CELL_BUDGET[0] * n + CELL_BUDGET[1])
    extent = [float(np.max(p) - np.min(p)) for p in pos]
    split, x_split = CELL_SHAPE[3]  # (the 3D vector cells of a fixed-h build)
    wanted = [reach / (split * (x_split if a == 0 else 1)) for a in range(len(pos))]
    cells = []
    for e, w in zip(extent, wanted):
        c = math.floor(e / w) + 1.0 if w > 0.0 and math.isfinite(e / w) else max_cells
        cells.append(min(max(c, 1.0), max_cells))
    while math.prod(cells) > max_cells:
        cells = [math.floor(c / 2.0) if c > 1.0 else 1.0 for c in cells]
    return [max(w, e / c) for w, e, c in zip(wanted, extent, cells)], extent


def scan_problem(pos: Sequence[np.ndarray], h: np.ndarray, support: float) -> str | None:
    """Why the float32 scan of a 3D build would not decide within SCAN_TOL which
    candidates are within reach (None: it would).  Its error on a distance: x is k g
    plus the rest (g a power of two, at most the cell's width; k g exact while k <
    2^24), y and z are relative to their cell's corner, particle i's to the row's:
    about 2^-24 (2 reach + 2 W + 3 g), W the widest cell across x."""
    h = np.asarray(h, dtype=float)
    if not len(h):
        return None
    reach, smallest = support * float(np.max(h)), support * float(np.min(h))
    width, extent = scan_cells(pos, reach)
    grid = 2.0 ** (math.frexp(width[0])[1] - 1)
    loss = 2.0**-24 * (2.0 * reach + 2.0 * max(width[1:]) + 3.0 * grid) / smallest
    if loss > SCAN_TOL or extent[0] / grid >= 2.0**24:
        return (f"the float32 scan would place candidates to {loss:.1e} of the smallest reach (tolerance "
                f"{SCAN_TOL:g}; the cells are {max(width):.3g} wide for a reach of {smallest:.3g}: "
                "h varies too much, or particles are far-flung; docs/precision.md): "
                'build with precision = "double"')
    return None


def check_scan(cols: Mapping[str, np.ndarray], support: float, source: str = "") -> None:
    """PrecisionError if a 3D float32 build's scan cannot place ``cols``' particles."""
    why = scan_problem([cols[a] for a in ("x", "y", "z")], cols["h"], support)
    if why:
        raise PrecisionError(f"{source}: {why}" if source else why)
