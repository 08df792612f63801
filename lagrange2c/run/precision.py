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
the window (docs/precision.md).  No SymPy here: a warm run imports none.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from lagrange2c.errors import StateError

#: the window of magnitudes a float32 build accepts (2^-40 .. 2^40: about 9e-13 .. 1.1e12)
SAFE_MIN, SAFE_MAX = 2.0**-40, 2.0**40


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
