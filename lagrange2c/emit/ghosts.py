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
from lagrange2c.ir.equations import Assignment, Equations, Pass


@dataclass(frozen=True)
class GhostFields:
    density: tuple[str, ...]  # arrays the density stage reads of a neighbour j
    forces: tuple[str, ...]  # arrays the force stage reads of a ghost (after the exchange)
    inputs: tuple[str, ...]  # what a ghost carries into the density stage (input and in/out)
    density_outputs: tuple[str, ...]  # the density stage's results, exchanged before the forces
    # force-stage neighbour sums that a later pass reads at j (a gradient): the ghosts
    # within kernel reach of the domain compute them again from a deeper halo
    recomputed: tuple[str, ...] = ()
    layers: int = 1  # the halo's depth in kernel reaches: 1 + the chain of such sums


def _assignments(ps: Pass) -> tuple[Assignment, ...]:
    body = ps.before + ps.pair + ps.sums + ps.sums_self + ps.maxima + ps.after
    return body + (ps.iterate.inside if ps.iterate else ())


def _suffixed(ps: Pass, suffix: str, assignments: tuple[Assignment, ...] | None = None) -> set[str]:
    names: set[str] = set()
    for a in _assignments(ps) if assignments is None else assignments:
        names |= {s.name[:-2] for s in a.expr.free_symbols if s.name.endswith(suffix)}
    return names


def _targets(ps: Pass, assignments: tuple[Assignment, ...] | None = None) -> set[str]:
    return {
        a.target.name[:-2]
        for a in (_assignments(ps) if assignments is None else assignments)
        if a.target.name.endswith("_i")
    }


def ghost_fields(eqs: Equations) -> GhostFields:
    """The fields each stage reads of its neighbours j, by data flow over the passes.

    A force-stage pass without neighbours (pressure, the per-particle pair factors)
    runs for every particle the host gives, ghosts included, so what it reads of i
    is what the ghosts need.  A force-stage neighbour sum that a later pass reads of
    j (the gradient of a reconstructed viscosity) exists on a ghost only if the ghost
    computes it: the ghosts within one kernel reach of the domain then get complete
    neighbour lists, which a halo one reach deeper makes possible (``layers``).
    This costs the gradient pass over those ghosts instead of a third exchange: the
    C keeps such sums in its workspace, where a host cannot write a ghost's value."""
    names = {a.name for a in eqs.arrays if a.role != "work"}  # (work arrays live inside one call)
    every = {a.name for a in eqs.arrays}
    positions = set(S.axes(eqs.dimension))
    first, *later = eqs.passes
    for ps in eqs.passes:
        if ps.neighbours in ("all", "radius"):
            raise NotSupportedError(
                f"model {eqs.name}: pass {ps.name} sums over "
                f"{'every particle' if ps.neighbours == 'all' else 'a fixed radius'}; "
                "distributed runs support kernel-range neighbour passes only"
            )
    density = (_suffixed(first, "_j") | positions) & names
    # what the force stage reads of j, with per-particle results traced to their inputs
    made_per_particle: dict[str, set[str]] = {}
    level: dict[str, int] = {}  # a force-stage neighbour sum: the ghost layers it needs beyond itself
    forces: set[str] = set()
    recomputed: set[str] = set()
    layers = 1

    def traced(reads: set[str]) -> set[str]:
        return set().union(*(made_per_particle.get(r, {r}) for r in reads)) if reads else set()

    for ps in later:
        reads_j, reads_i = _suffixed(ps, "_j") & every, _suffixed(ps, "_i") - _targets(ps)
        sums_j = reads_j & set(level)
        depth = max([level[n] + 1 for n in sums_j] + [level[n] for n in reads_i & set(level)] + [0])
        recomputed |= sums_j
        layers = max(layers, 1 + depth)
        forces |= traced(reads_j - sums_j)
        if ps.neighbours is None:
            if reads_i & set(level):  # (a per-particle function of a neighbour sum is one too)
                level.update(dict.fromkeys(_targets(ps), depth))
                continue
            for target in _targets(ps):
                made_per_particle[target] = traced(reads_i)
        else:  # (what its `before` sets of i is per-particle; the rest is made of its sums)
            before = _targets(ps, ps.before)
            for target in before:
                made_per_particle[target] = traced(_suffixed(ps, "_i", ps.before) - before)
            level.update(dict.fromkeys(_targets(ps) - before, depth))
            if depth:  # (its pass runs on the ghosts of the inner layers: what it reads of i)
                forces |= traced(reads_i - set(level))
    if layers > 2:
        raise NotSupportedError(
            f"model {eqs.name}: a force-stage neighbour sum read at j is made of "
            "another such sum read at j; distributed runs support one such level"
        )
    # (the sums a later pass reads at j: their own inputs, traced, were read of j above)
    forces = (forces | positions) & names
    inputs = tuple(a.name for a in eqs.arrays if a.role in ("input", "inout"))
    density_outputs = tuple(
        sorted((_targets(first) & names) | {a.name for a in eqs.arrays if a.role == "inout"})
    )
    return GhostFields(
        tuple(sorted(density)),
        tuple(sorted(forces)),
        inputs,
        density_outputs,
        tuple(sorted(recomputed)),
        layers,
    )


def header_lists(eqs: Equations) -> dict[str, object]:
    """The same lists for ``NAME.h``: each a tuple of array names, and the halo's
    depth (``layers``; 0 with ``refused``, the reason, where a halo cannot serve)."""
    try:
        f = ghost_fields(eqs)
    except NotSupportedError as exc:
        return {"layers": 0, "refused": str(exc), "lists": {}}
    return {
        "layers": f.layers,
        "refused": "",
        "lists": {
            "INPUTS": f.inputs,
            "DENSITY_READS": f.density,
            "DENSITY_OUTPUTS": f.density_outputs,
            "FORCE_READS": f.forces,
            "RECOMPUTED": f.recomputed,
        },
    }
