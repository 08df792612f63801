"""The closed sets of names the IR uses, each defined once as a ``Literal`` type.

mypy then catches a misspelt kind where it is written, and the spec validation reads
the allowed values from here (the tuples below), so a new kind is added in one place.
"""

from typing import Literal, get_args

#: The neighbour loop of a pass (``None`` in ``Pass.neighbours``: no pair loop).
Neighbours = Literal["gather", "symmetric", "radius", "all"]

#: What a per-particle array is to the caller: given, returned, both, or scratch.
ArrayRole = Literal["input", "output", "inout", "work"]

#: How h is obtained: given with the state, or solved with rho.
SmoothingMode = Literal["fixed", "adaptive"]

#: How a symmetric pair pass visits pairs: from each particle, or each pair once.
PairLoop = Literal["gather", "once"]

#: The particle a per-particle symbol ``<name>_i`` / ``<name>_j`` belongs to.
Side = Literal["i", "j"]

SMOOTHING_MODES: tuple[SmoothingMode, ...] = get_args(SmoothingMode)
PAIR_LOOPS: tuple[PairLoop, ...] = get_args(PairLoop)
