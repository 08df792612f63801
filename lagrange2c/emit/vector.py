"""The vectorisable CPU lowering of the loop IR (``[codegen] vector = true``).

Particles are in cell order when the pair passes run, so the candidates of a row of
cells are one contiguous range of j: the innermost loop over them vectorises once
it is branch-free.  This module lowers each :class:`~lagrange2c.emit.loopir.CandidateLoop`
as :func:`lagrange2c.emit.cprint.candidate_loop` does and then rewrites every
innermost loop over j:

* the cutoff (and ``j == i``) becomes a mask instead of a ``continue``;
* the pair function adds into fresh per-pair locals, and the mask selects what each
  accumulator adds (``acc += in ? acc_of_j : 0.0``): a select, not a product, so a
  non-finite value computed for a pair out of reach never reaches a sum;
* ``NAME_SIMD("omp simd reduction(...)")`` before the loop, its reductions those of
  the IR, lets the compiler reassociate the sums (SIMD lanes), nothing else.

Inside the reach every pair's contribution is the scalar path's, bit for bit; only
the order of the sums' additions differs (round-off, see docs/vectorisation.md).
The pair-once loop (each pair adding to particle j's row of a buffer too) is left
scalar: its stores at j would be a scatter.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence, cast

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    CONTINUE,
    Block,
    CandidateLoop,
    For,
    FusedPass,
    Geometry,
    If,
    NewtonIteration,
    Node,
    PairFunction,
    PairOnce,
    ParticleLoop,
    PassFunction,
    Reduction,
    Statement,
    Stmt,
)

#: what a per-pair local of accumulator NAME is called
SUFFIX = "_of_j"


def simd_macro(g: Geometry) -> str:
    """The model's macro around ``_Pragma`` (defined empty without OpenMP)."""
    return f"{g.name.upper()}_SIMD"


def _clause(reductions: Sequence[Reduction]) -> str:
    ops = {"sum": "+", "max": "max"}
    out = []
    for op in ("sum", "max"):
        names = [r.name for r in reductions if r.op == op]
        if names:
            out.append(f"reduction({ops[op]}:{','.join(names)})")
    return " ".join(out)


def _masked(body: tuple[Node, ...], fn: PairFunction) -> tuple[Node, ...]:
    """The body of an innermost loop over j, its ``if (...) continue;`` folded into a
    mask and its call of the pair function made to add into per-pair locals."""
    call = cprint.pair_call(fn)
    skips = [n.cond for n in body if isinstance(n, If) and n.body == (CONTINUE,) and not n.orelse]
    rest = [n for n in body if not (isinstance(n, If) and n.body == (CONTINUE,) and not n.orelse)]
    if not any(isinstance(n, Stmt) and n.text == call for n in rest):
        raise ValueError(f"no call of {fn.name} in the loop to vectorise")
    mask = " | ".join(f"({c})" for c in skips) or "0"  # (|, not ||: no branch)
    args = [(f"&{p.name}{SUFFIX}" if p.reduction else p.name) for p in fn.params]
    local = [
        Stmt(f"double {r.name}{SUFFIX} = {'0.0' if r.op == 'sum' else '-HUGE_VAL'};") for r in fn.reductions
    ]
    adds: list[Node] = []
    for r in fn.reductions:
        if r.op == "sum":
            adds.append(Stmt(f"{r.name} += pair_out ? 0.0 : {r.name}{SUFFIX};"))
        else:  # (the form gcc and clang recognise as a max reduction)
            adds += [
                Stmt(f"const double {r.name}_in = pair_out ? -HUGE_VAL : {r.name}{SUFFIX};"),
                Stmt(f"{r.name} = {r.name}_in > {r.name} ? {r.name}_in : {r.name};"),
            ]
    new_call = Stmt("\n".join(cprint.wrapped(f"{fn.name}(", args, ");")))
    out: list[Node] = []
    for n in rest:
        if isinstance(n, Stmt) and n.text == call:
            out += [Stmt(f"const int pair_out = {mask}; /* out of reach: adds nothing */"), *local, new_call]
            out += adds
        else:
            out.append(n)
    return tuple(out)


def _rewrite(nodes: Sequence[Node], fn: PairFunction, macro: str) -> list[Node]:
    """``nodes`` with every loop that calls ``fn`` masked and marked ``omp simd``."""
    call = cprint.pair_call(fn)
    out: list[Node] = []
    for n in nodes:
        if isinstance(n, For) and any(isinstance(b, Stmt) and b.text == call for b in n.body):
            out += [
                Stmt(f'{macro}("omp simd {_clause(fn.reductions)}")'),
                replace(n, body=_masked(n.body, fn)),
            ]
        elif isinstance(n, (For, Block)):
            out.append(replace(n, body=tuple(_rewrite(n.body, fn, macro))))
        elif isinstance(n, If):
            body, orelse = _rewrite(n.body, fn, macro), _rewrite(n.orelse, fn, macro)
            out.append(replace(n, body=tuple(body), orelse=tuple(orelse)))
        else:
            out.append(n)
    return out


def vectorisable(loop: CandidateLoop) -> bool:
    """Whether the candidate loop is lowered branch-free: not the pair-once loop (its
    stores at j), and not a pair function that writes anything but its sums."""
    return not loop.pair_once and not any(p.name == "mine" for p in loop.body.function.params)


def candidate_loop(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """The C of a candidate loop, each innermost loop over j branch-free."""
    nodes = cprint.candidate_loop(loop, g)
    return _rewrite(nodes, loop.body.function, simd_macro(g)) if vectorisable(loop) else nodes


def _statements(nodes: Sequence[Statement], g: Geometry) -> tuple[Statement, ...]:
    """The statements with each candidate loop replaced by its vector C nodes (which
    cprint.statements passes through as they are)."""
    out: list[Statement] = []
    for n in nodes:
        if isinstance(n, CandidateLoop):
            out += cast(list[Statement], candidate_loop(n, g))  # (no Directive among them)
        elif isinstance(n, NewtonIteration):
            out.append(replace(n, body=_statements(n.body, g)))
        elif isinstance(n, FusedPass) and n.nodes:
            out.append(replace(n, nodes=_statements(n.nodes, g)))
        else:
            out.append(n)
    return tuple(out)


def _particle_loop(loop: ParticleLoop, g: Geometry) -> ParticleLoop:
    return replace(loop, body=_statements(loop.body, g))


def pass_function(fn: PassFunction, g: Geometry) -> PassFunction:
    """The pass with its candidate loops lowered for the vectoriser (print it with
    cprint.pass_function)."""
    if isinstance(fn.loop, PairOnce):
        loop: ParticleLoop | PairOnce = replace(
            fn.loop, scatter=_particle_loop(fn.loop.scatter, g), combine=_particle_loop(fn.loop.combine, g)
        )
    else:
        loop = _particle_loop(fn.loop, g)
    return replace(fn, loop=loop)
