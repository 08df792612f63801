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

#: The arithmetic of the pair loops ([codegen] precision, docs/precision.md): all in
#: double; float32 pairs with double sums ("mixed"); float32 pairs and sums ("single").
Precision = Literal["double", "mixed", "single"]

#: The particle a per-particle symbol ``<name>_i`` / ``<name>_j`` belongs to.
Side = Literal["i", "j"]

SMOOTHING_MODES: tuple[SmoothingMode, ...] = get_args(SmoothingMode)
PAIR_LOOPS: tuple[PairLoop, ...] = get_args(PairLoop)
PRECISIONS: tuple[Precision, ...] = get_args(Precision)


def precision_refusal(precision: Precision, adaptive: bool, vector: bool) -> str | None:
    """Why a model cannot be built at ``precision`` (None: it can; docs/precision.md):
    float32 sums cannot drive adaptive h's Newton iteration to its tolerance (1e-10;
    float32 holds 6e-8), and "single" sums in float32 only in the vector loops."""
    if precision != "double" and adaptive:
        return (
            f'"{precision}" is not supported with adaptive h (its h iteration converges to 1e-10 '
            'on sums float32 holds to 6e-8): use "double"'
        )
    if precision == "single" and not vector:
        return (
            '"single" needs [codegen] vector = true (the scalar loops sum in double): set it, or use "mixed"'
        )
    return None
