"""The loops of the kick-drift-kick integrator (scenes only), as loop IR printed by cprint.

The step's criteria (a min over the particles, with the particle that set it), the
kick and the drift are per-particle loops whose bodies depend on the model: its
axes and evolved fields, its walls mask, its periodic axes, whether h is adaptive.
They are built here; templates/integrator.c.j2 holds their signatures and the step
loop that calls them.  Each loop runs on one thread: the step's argmin is the first
particle of a tie, as it always was, and the trajectories are those of the earlier
template, bit for bit (benchmarks/compare_emitted.py, case ``advance``).
"""

from __future__ import annotations

from dataclasses import dataclass

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    CONTINUE,
    Accumulate,
    Accumulators,
    If,
    Node,
    ParticleLoop,
    Particles,
    Pointer,
    Reduction,
    Statement,
    Stmt,
    Store,
)


@dataclass(frozen=True)
class Integrator:
    """What the integrator's loops need of a scene's model."""

    axes: tuple[str, ...]
    periodic: tuple[bool, ...]
    box_lower: tuple[str, ...]  # C literals
    box_size: tuple[str, ...]
    adaptive: bool
    walls: bool  # p->fixed: frozen particles neither kick nor drift nor set the step
    dissipation: bool  # the signal speed includes the viscosity's vsig_max
    evolved: tuple[tuple[str, str], ...]  # (field, its rate) kicked with the velocities


def _serial(body: list[Statement], reductions: tuple[Reduction, ...] = ()) -> list[Node]:
    """for i over every particle, on one thread (no candidate loops: no geometry)."""
    loop = ParticleLoop(Particles(), (), tuple(body), reductions, schedule="serial")
    return cprint.particle_loop(loop, None)


def _frozen(it: Integrator) -> list[Statement]:
    return [If("p->fixed[i] != 0.0", (CONTINUE,))] if it.walls else []


def time_step(it: Integrator) -> list[str]:
    """The body of NAME_time_step: the smallest of the Courant and force criteria over
    the particles (HUGE_VAL where neither binds), and in *argmin the first particle
    that sets it."""
    vsig = "fmax(p->vsig_max[i], p->sound_speed[i])" if it.dissipation else "p->sound_speed[i]"
    a2 = " + ".join(f"p->a{a}[i] * p->a{a}[i]" for a in it.axes)
    dt = Reduction("dt", "min", "HUGE_VAL")
    body: list[Statement] = [
        *_frozen(it),
        Stmt(f"const double vsig = {vsig};"),
        Stmt("double dt_i = vsig > 0.0 ? courant * p->h[i] / vsig : HUGE_VAL;"),
        Stmt(f"const double a2 = {a2};"),
        Stmt("if (a2 > 0.0) dt_i = fmin(dt_i, force_factor * sqrt(p->h[i] / sqrt(a2)));"),
        Accumulate("dt", "dt_i", "min", argument="*argmin"),
    ]
    nodes: list[Node] = [
        Stmt("const double courant = clock->courant > 0.0 ? clock->courant : 0.3;"),
        Stmt("const double force_factor = clock->force_factor > 0.0 ? clock->force_factor : 0.25;"),
        *cprint.statements([Accumulators((dt,))], None),
        *_serial(body, (dt,)),
        Stmt("return dt;"),
    ]
    return cprint.lines(nodes, 1)


def kick(it: Integrator) -> list[str]:
    """The body of NAME_kick: v += dt a, and each evolved field by its rate."""
    updated = [(f"v{a}", f"a{a}") for a in it.axes] + list(it.evolved)
    body = [Store(f, "i", f"dt * p->{rate}[i]", op="+=") for f, rate in updated]
    pointers = [cprint.pointer(Pointer(f, f"p->{f}", stored=True)) for f, _ in updated]
    return cprint.lines([*pointers, *_serial([*_frozen(it), *body])], 1)


def drift(it: Integrator) -> list[str]:
    """The body of NAME_drift: x += dt v (into the box on a periodic axis), and with
    adaptive h the start of the next h solve moved along with the density."""
    body: list[Statement] = []
    if it.adaptive:
        d = len(it.axes)
        body += [
            Stmt(
                f"/* the h solve's start: h ~ rho^(-1/{d}), so dh/dt = -h drho/dt / ({d} rho).  Only\n"
                " * the start moves (the solve converges to the same h), but from one step closer\n"
                " * the Newton iteration needs fewer density sweeps. */"
            ),
            Stmt(f"const double grow = 1.0 - dt * p->drho_dt[i] / ({d}.0 * p->rho[i]);"),
            If(
                "grow > 0.5 && grow < 2.0",
                (cprint.store(Store("p->h", "i", "grow", op="*=")),),  # (a C If: its body lowered)
                comment="(false for NaN: h is kept)",
            ),
        ]
    body += _frozen(it)
    for a, periodic, lower, size in zip(it.axes, it.periodic, it.box_lower, it.box_size, strict=True):
        body.append(Store(a, "i", f"dt * p->v{a}[i]", op="+="))
        if periodic:
            body.append(Store(a, "i", f"{size} * floor(({a}[i] - {lower}) / {size})", op="-="))
    pointers = [cprint.pointer(Pointer(a, f"p->{a}", stored=True)) for a in it.axes]
    return cprint.lines([*pointers, *_serial(body)], 1)


def functions(it: Integrator) -> dict[str, str]:
    """{loop: the C of its function's body} for the template."""
    return {make.__name__: "\n".join(make(it)) for make in (time_step, kick, drift)}
