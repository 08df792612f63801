"""What each stage of the two-stage C API reads of a ghost particle (from the passes).

A halo-exchanging host sends a ghost's ``inputs`` before the density stage and its
``density_outputs`` (the owner's converged results) before the force stage; the
lists below say which of those each stage actually reads of a neighbour j, so a host
can send less.  (The C still checks every input of every particle it is given for
finiteness and sign, so a host sends all inputs, or fills the unread ones with valid
values.)
"""

from __future__ import annotations

from dataclasses import dataclass

from lagrange2c.errors import NotSupportedError
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Equations, Pass


@dataclass(frozen=True)
class GhostFields:
    density: tuple[str, ...]  # arrays the density stage reads of a neighbour j
    forces: tuple[str, ...]  # arrays the force stage reads of a neighbour j (after the exchange)
    inputs: tuple[str, ...]  # what a ghost carries into the density stage (input and in/out)
    density_outputs: tuple[str, ...]  # the density stage's results, exchanged before the forces


def _assignments(ps: Pass):
    body = ps.before + ps.pair + ps.sums + ps.sums_self + ps.maxima + ps.after
    return body + (ps.iterate.inside if ps.iterate else ())


def _suffixed(ps: Pass, suffix: str) -> set[str]:
    names = set()
    for a in _assignments(ps):
        names |= {s.name[:-2] for s in a.expr.free_symbols if s.name.endswith(suffix)}
    return names


def _targets(ps: Pass) -> set[str]:
    return {a.target.name[:-2] for a in _assignments(ps) if a.target.name.endswith("_i")}


def ghost_fields(eqs: Equations) -> GhostFields:
    """The fields each stage reads of its neighbours j, by data flow over the passes.

    A force-stage pass without neighbours (pressure, the per-particle pair factors)
    runs for every particle the host gives, ghosts included, so what it reads of i
    is what the ghosts need; a force-stage neighbour sum that another force-stage
    pass reads of j would need a third exchange, and is refused."""
    names = {a.name for a in eqs.arrays if a.role != "work"}  # (work arrays live inside one call)
    positions = set(S.axes(eqs.dimension))
    first, *later = eqs.passes
    for ps in eqs.passes:
        if ps.neighbours in ("all", "radius"):
            raise NotSupportedError(f"model {eqs.name}: pass {ps.name} sums over "
                                    f"{'every particle' if ps.neighbours == 'all' else 'a fixed radius'}; "
                                    "distributed runs support kernel-range neighbour passes only")
    density = (_suffixed(first, "_j") | positions) & names
    # what the force stage reads of j, with per-particle results traced to their inputs
    made_per_particle: dict[str, set[str]] = {}
    made_by_sums: set[str] = set()
    forces: set[str] = set()
    for ps in later:
        for name in _suffixed(ps, "_j"):
            if name in made_by_sums:
                raise NotSupportedError(f"model {eqs.name}: pass {ps.name} reads {name} of its "
                                        "neighbours, a neighbour sum of the force stage itself; "
                                        "distributed runs need it from the density stage")
            forces |= made_per_particle.get(name, {name})
        if ps.neighbours is None:
            reads = _suffixed(ps, "_i") - _targets(ps)
            if reads & made_by_sums:  # (a per-particle function of a neighbour sum is one too)
                made_by_sums |= _targets(ps)
                continue
            sources = set().union(*(made_per_particle.get(r, {r}) for r in reads)) if reads else set()
            for target in _targets(ps):
                made_per_particle[target] = sources
        else:
            made_by_sums |= _targets(ps)
    forces = (forces | positions) & names
    inputs = tuple(a.name for a in eqs.arrays if a.role in ("input", "inout"))
    density_outputs = tuple(sorted((_targets(first) & names) | {a.name for a in eqs.arrays
                                                                 if a.role == "inout"}))
    return GhostFields(tuple(sorted(density)), tuple(sorted(forces)), inputs, density_outputs)
