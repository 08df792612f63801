"""The adaptive-h Newton iteration's candidates, kept from one iteration to the next
(the vector lowering of emit/vector.py; ``[codegen] vector = true``).

Each iteration of particle i's h solve sums its density over the candidates within
the kernel's reach of the current h_i.  The first iteration scans the cells (or host
lists) out to ``scan_radius``, a little more than that reach, into the buffer of
emit/vector.py, and keeps it; a later iteration whose reach is still within
``scan_radius`` runs only the vector pair loop over the kept candidates, each one out
of its reach weighed by 0 (it adds nothing).  The scan, more than half of a 3D
density sweep, then runs once per particle instead of once per iteration (an adaptive
step takes 2-3 iterations: benchmarks/README.md, "Adaptive h, session 12").  A reach
beyond ``scan_radius`` (a bisection, a first step far from the root), or candidates
that overflowed the buffer mid-scan, make the iteration scan again.

The pairs within reach and their order are those of a scan at the current reach, so
each sum adds the same terms; only the lanes they fall in may differ (round-off).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import cast

from lagrange2c.emit import cprint, vector
from lagrange2c.emit.loopir import (
    Block,
    CandidateLoop,
    Geometry,
    If,
    NewtonIteration,
    Node,
    Param,
    ParticleLoop,
    PassFunction,
    Statement,
    Stmt,
)

#: the scan's reach over the iteration's: a Newton step from a drifted h moves it by
#: far less than this; the kept candidates beyond the reach cost masked lanes in every
#: iteration (in 3D 1.02^3: 6 % more)
MARGIN = "1.02"


class _Kept(vector.Buffer):
    """The buffer of emit/vector.py whose pair loop weighs each candidate by whether
    it is within the iteration's reach (``r2 < reach2``, the reach an argument), and which notes a
    flush in mid-scan (the buffer then is not the whole candidate set).  A product,
    not vector.py's select: gcc leaves the select's loop here scalar.  The weight is
    1.0 or 0.0, so a term within reach is added unchanged; a candidate kept is within
    MARGIN reaches, where a pair's terms are finite (were one not, the NaN it leaves
    in the sum fails the evaluation's finite check: never a wrong number)."""

    what = (
        "The kept candidates (held of them), each weighed by whether it is within the\n"
        "iteration's reach (r2 < reach2): the h solve's vector loop, called after a scan,\n"
        "in place of one, and where the scan fills the buffer."
    )
    suffix = "s_kept"

    def __init__(self, loop: CandidateLoop, g: Geometry, r2: str, reach2: str) -> None:
        super().__init__(loop.body.function, g)
        self.r2, self.reach2 = r2, reach2

    def flush(self) -> list[Node]:
        return self.last() + [Stmt("held = 0;"), Stmt("spilled = 1;")]

    def last(self) -> list[Node]:
        """The pair loop over the buffer after the scan, or in place of it: the buffer kept."""
        return [self.call()]

    def extra(self) -> list[tuple[Param, str]]:
        return [(Param("const double", "reach2"), self.reach2)]

    def before(self) -> list[Node]:
        return [Stmt(f"const double keep_k = {self.r2} < reach2 ? 1.0 : 0.0; /* within reach */")]

    def weight(self) -> str | None:
        return "keep_k"


def radius_loop(it: NewtonIteration) -> CandidateLoop | None:
    """The iteration's candidate loop where it has exactly one, with a radius and a
    cutoff of that radius alone (what a scan wider than the reach can keep), else None.
    Shared with emit/scalar_newton.py."""
    loops = [n for n in it.body if isinstance(n, CandidateLoop)]
    if len(loops) != 1:
        return None
    (loop,) = loops
    if loop.radius is None or loop.body.cutoff_lines or loop.body.cutoff2 != f"{loop.radius} * {loop.radius}":
        return None
    return loop


def kept_or_scan(loop: CandidateLoop, kept: tuple[Node, ...], rescan: tuple[Node, ...]) -> If:
    """The kept candidates where the reach is still within the last scan's, else a new
    scan (``kept``: its flag; ``scan_radius``: the reach it scanned to)."""
    return If(
        f"kept && {loop.radius} <= scan_radius",
        kept,
        rescan,
        comment="the candidates of an earlier iteration, or a scan a little wider than the reach",
    )


def lowered(
    fn: PassFunction, g: Geometry, cached: Callable[[NewtonIteration, Geometry], NewtonIteration | None]
) -> PassFunction:
    """The pass with each Newton iteration of its particle loop replaced by
    ``cached(it, g)`` where that applies (not None)."""
    if not isinstance(fn.loop, ParticleLoop):
        return fn
    body = tuple(cached(n, g) or n if isinstance(n, NewtonIteration) else n for n in fn.loop.body)
    return replace(fn, loop=replace(fn.loop, body=body))


def _r2(loop: CandidateLoop, g: Geometry) -> str | None:
    """The squared separation, in the pair loop over the buffer, that decides whether a
    candidate is within the iteration's reach (None where the loop cannot tell: no
    separation it holds)."""
    names = {p.name for p in loop.body.function.params}
    if "r2" not in names and not all(f"d{a}" in names for a in g.axes):
        return None
    return "r2_k" if "r2" in names else " + ".join(f"d{a}_k * d{a}_k" for a in g.axes)


def cached(it: NewtonIteration, g: Geometry) -> NewtonIteration | None:
    """The iteration with its candidate loop kept between iterations, or None where it
    does not apply (not one gather loop with a cutoff of the radius alone, in double)."""
    loop = radius_loop(it)
    if loop is None:
        return None
    fn = loop.body.function
    if (
        not vector.vectorisable(loop)
        or any("float" in p.ctype for p in fn.params)
        or any(r.op != "sum" for r in fn.reductions)
    ):
        return None
    r2 = _r2(loop, g)
    if r2 is None or loop.body.cutoff2 is None:
        return None
    wide = replace(loop, radius="scan_radius", body=replace(loop.body, cutoff2="scan_radius * scan_radius"))
    buffer = _Kept(wide, g, r2, loop.body.cutoff2)
    scan = vector.rewrite(cprint.candidate_loop(wide, g), fn, buffer, vector.simd_macro(g))
    rescan: list[Node] = [
        Stmt(f"scan_radius = {MARGIN} * {loop.radius};"),
        Stmt("held = 0;"),
        Stmt("spilled = 0;"),
        *scan,
        *buffer.last(),
        Stmt("kept = !spilled;"),
    ]
    node = kept_or_scan(loop, tuple(buffer.last()), tuple(rescan))
    prelude: list[Statement] = [
        *cast(list[Statement], buffer.declarations()),  # (Stmt lines)
        Stmt("double scan_radius = 0.0; /* the reach the kept candidates were scanned to */"),
        Stmt("int kept = 0, spilled = 0; /* the buffer holds them all / it overflowed in the scan */"),
    ]
    body: list[Statement] = []
    for n in it.body:
        if n is loop:
            body.append(Block((node,), "the candidates within reach, buffered for the vector loop"))
        else:
            body += vector.vector_statements((n,), g)  # (no Directive among them)
    return replace(it, body=tuple(body), prelude=tuple(prelude))


def pass_function(fn: PassFunction, g: Geometry) -> PassFunction:
    """The pass with its Newton iteration's candidate loop lowered as above, where it
    applies (before vector.pass_function, which lowers the rest and passes these nodes
    through as they are)."""
    return lowered(fn, g, cached)
