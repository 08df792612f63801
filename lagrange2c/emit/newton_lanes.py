"""Several particles' adaptive-h solves in one loop of iterations (the scalar lowering's
option, emit/scalar_newton.LANES; off by default).

The loop over particles takes ``lanes`` particles at a time; each (a lane) declares its
own variables, its names suffixed _l0, _l1, ... (its index, loads, unknown, bracket,
flag, sums, state and kept candidates), and one loop of iterations runs, in turn, the
next iteration of each lane not yet converged, until all are.  A lane's iteration is
the one-particle iteration printed with its names (cprint.newton_step without the
``break``), so each particle takes the same steps on the same values in the same
order as alone, over its own candidates, for its own number of iterations: every
result is the same bit for bit.  A lane past the end of the trip repeats the first
particle and is converged from the start (nothing solved, nothing stored).

Why: an iteration ends in a chain of divisions that the next one waits on; the other
lanes' iterations are independent of it.  Measured on the 2 cores of session 16 (AMD
EPYC, Zen 3), 1D, the step no faster with 2 or 4 lanes (docs/vectorisation.md,
"Session 16: the 1D h solve"): an iteration there is bound by its instruction count
(~350 in ~65 cycles), not by the chain's latency.  Kept, off, for a machine where the
chain is what it waits on.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import replace

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    Block,
    For,
    Geometry,
    If,
    Load,
    NewtonIteration,
    Node,
    ParticleLoop,
    Particles,
    Statement,
    Stmt,
)

#: the first trip index of the loop's lanes (i is the index of the group of lanes)
FIRST = "lanes_first"


def all_converged(flags: Sequence[str]) -> str:
    """When the shared loop stops: every lane's flag set (the others still iterate)."""
    return " && ".join(flags)


def _exits(nodes: Sequence[Node]) -> bool:
    """Whether a statement among ``nodes`` (outside their own loops) can leave the
    enclosing loop or function: what a lane, one block of the shared loop, cannot hold."""
    for n in nodes:
        if isinstance(n, Stmt) and re.search(r"\b(continue|break|return|goto)\b", n.text):
            return True
        if isinstance(n, If) and _exits(n.body + n.orelse) or isinstance(n, Block) and _exits(n.body):
            return True
    return False


def _lane(nodes: Sequence[Node], names: Sequence[str], lane: int) -> Stmt | None:
    """``nodes`` printed with each of ``names`` (a particle's own locals) suffixed _l<lane>
    (not a member after . or ->), or None where a suffixed name is already in the text."""
    text = "\n".join(cprint.lines(nodes))
    if any(re.search(rf"\b{re.escape(n)}_l{lane}\b", text) for n in names):
        return None
    word = re.compile(r"(?<![\w.])(?<!->)\b(" + "|".join(map(re.escape, names)) + r")\b")
    return Stmt(word.sub(lambda m: f"{m.group(1)}_l{lane}", text))


def interleaved(loop: ParticleLoop, g: Geometry, lanes: int, prelude: Sequence[str]) -> ParticleLoop | None:
    """The loop over particles with ``lanes`` particles' h solves in one loop of
    iterations, or None where that does not apply: the body is not the particle's loads,
    one Newton iteration first and lines after it that stay in their block.
    ``prelude``: the names the iteration's prelude declares."""
    if lanes < 2 or not loop.body or not isinstance(loop.body[0], NewtonIteration):
        return None
    it, rest = loop.body[0], loop.body[1:]
    step = cprint.newton_step(it, g, breaks=False)
    after = [*cprint.newton_after(it, g), *cprint.statements(rest, g)]
    if any(isinstance(n, NewtonIteration) for n in rest) or _exits(step) or _exits(after):
        return None
    if not all(isinstance(n, Load) for n in loop.loads):
        return None
    trip = loop.trip
    before: list[Node] = [
        Stmt(
            f"const size_t i = {trip.active} ? {trip.active}[k] : k;"
            if trip.active
            else "const size_t i = k;"
        )
    ]
    if loop.output_index:
        before.append(Stmt("const size_t oi = ctx->out_order ? ctx->out_order[i] : i;"))
    before += [cprint.load(n) for n in loop.loads] + cprint.newton_declarations(it, g)
    names = ["k", "i", "oi", *(n.target for n in loop.loads), it.unknown, "lo", "hi", "converged"]
    names += [r.name for r in it.reductions] + list(it.state) + (list(prelude) if it.prelude else [])
    parts = [[_lane(nodes, names, lane) for nodes in (before, step, after)] for lane in range(lanes)]
    head: list[Statement] = [
        Stmt(f"const size_t {FIRST} = {lanes} * i; /* i: the particles {FIRST} .. + {lanes - 1} */")
    ]
    iterations: list[Node] = []
    ends: list[Statement] = []
    for lane, (b, s, a) in enumerate(parts):
        if b is None or s is None or a is None:
            return None
        live = f"{FIRST} + {lane} < {trip.count}"
        head += [
            Stmt(f"const size_t k_l{lane} = {f'{live} ? {FIRST} + {lane} : {FIRST}' if lane else FIRST};"),
            b,
        ]
        if lane:  # (past the end of the trip: the first particle again, not solved)
            head.append(Stmt(f"converged_l{lane} = !({live}); /* no particle: nothing to solve */"))
        iterations.append(If(f"!converged_l{lane}", (s,)))
        ends.append(Block((a,)) if lane == 0 else If(live, (a,)))
    done = all_converged([f"converged_l{lane}" for lane in range(lanes)])
    shared = For(
        "int iteration = 0",
        f"iteration < {it.max_iterations} && !({done})",
        "++iteration",
        tuple(iterations),
        "each particle's next iteration, until all have converged",
    )
    groups = Particles(f"({trip.count} + {lanes - 1}) / {lanes}")
    return replace(loop, trip=groups, loads=(), body=(*head, shared, *ends), output_index=False)
