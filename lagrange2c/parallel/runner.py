"""A scene on P ranks: rank 0 runs the serial driver (initial conditions, restarts,
snapshots, the progress bar, summary.json) with a distributed integrator in place of
the serial one; the other ranks follow its calls.

Rank 0 broadcasts each call (advance, state, stats) and every rank then makes it
together, so whatever rank 0 decides alone (an output time reached, a snapshot that
could not be written) cannot leave the others waiting in a collective.  The model is
derived once, on rank 0; the others emit its C from the broadcast equations and
load the module rank 0 compiled (the cache's hash check included).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from lagrange2c.emit.codegen import emit
from lagrange2c.errors import EvaluationError, Lagrange2cError, NotSupportedError
from lagrange2c.fileio import write_atomically
from lagrange2c.parallel.integrator import DistributedIntegrator
from lagrange2c.run.jit import BuildOptions, build
from lagrange2c.run.modelcache import ModelInterface
from lagrange2c.run.runtime import CompiledModel
from lagrange2c.simulate.driver import run_scene


class RootIntegrator:
    """Rank 0's side: the ``Integrator`` interface run_scene uses, each call broadcast."""

    def __init__(self, dist: DistributedIntegrator):
        self.dist = dist
        self.clock = dist.clock

    @property
    def t(self):
        return self.clock.t

    @property
    def steps(self):
        return self.clock.steps

    def advance(self, t_stop, max_steps=2**62):
        self.dist.comm.bcast(("advance", (float(t_stop), int(max_steps), dataclasses.asdict(self.clock))))
        self.dist.advance(t_stop, max_steps)

    def state(self):
        self.dist.comm.bcast(("state", None))
        return self.dist.state()

    def stats(self):
        self.dist.comm.bcast(("stats", None))
        return self.dist.stats()


def compiled_from(eqs, source, build_options, emitted=None) -> CompiledModel:
    """The compiled model of broadcast equations: emitted here (unless ``emitted``, the
    EmittedSource, is given), loaded from the cache."""
    src = emitted or emit(eqs)
    lib = build(eqs.name, src.files(), src.cdef, build_options, main=f"{eqs.name}.c")
    return CompiledModel(eqs, lib, source=source)


def _follow(comm):
    """The other ranks: make rank 0's calls until it closes; its result or error."""
    dist: DistributedIntegrator | None = None
    while True:
        what, payload = comm.bcast(None)
        if what == "setup":
            eqs, source, options, kwargs = payload
            dist = DistributedIntegrator(comm, compiled_from(eqs, source, options), None, **kwargs)
        elif what == "close":
            if dist is not None:
                dist.close()
            return payload
        elif dist is None:  # (rank 0 sends no other call before the setup)
            raise Lagrange2cError(f"rank {comm.rank}: {what} before the setup")
        elif what == "advance":
            t_stop, max_steps, clock = payload
            for k, v in clock.items():
                setattr(dist.clock, k, v)
            try:
                dist.advance(t_stop, max_steps)
            except EvaluationError:
                pass  # (rank 0 raised the same one, and decides what follows)
        elif what == "state":
            dist.state()
        elif what == "stats":
            dist.stats()


def run_scene_distributed(comm, scene, **kwargs):
    """``run_scene`` on every rank of ``comm`` (collective); returns rank 0's summary,
    with ``ranks`` and ``decomposition`` added (also in summary.json)."""
    if comm.rank != 0:
        kind, result = _follow(comm)
        if kind == "error":
            raise Lagrange2cError(result)
        return result
    options = kwargs.get("build_options") or BuildOptions()
    made = []

    def integrator(compiled, cols, **kw):
        comm.bcast(("setup", (_full_equations(compiled.equations), compiled.source, options, kw)))
        made.append(RootIntegrator(DistributedIntegrator(comm, compiled, cols, **kw)))
        return made[0]

    closing: tuple[str, Any] = ("error", "rank 0 stopped before the run began")
    try:
        if kwargs.get("device", "cpu") != "cpu":
            raise NotSupportedError("--device cuda runs on one process; a distributed run "
                                    "(several MPI ranks) uses the CPU path")
        summary = run_scene(scene, integrator=integrator, **kwargs)
        if made:
            extra = made[0].stats()
            summary.update(extra)
            if kwargs.get("write_files", True):
                _add_to_summary_file(Path(summary["_out"]) / "summary.json", extra)
        closing = ("ok", {k: v for k, v in summary.items() if not k.startswith("_")})
        return summary
    except Lagrange2cError as exc:
        closing = ("error", str(exc))
        raise
    finally:
        comm.bcast(("close", closing))
        if made:
            made[0].dist.close()  # (with the other ranks': their "close")


def _full_equations(eqs):
    """Equations that can travel: a model-cache interface holds its derivation as a
    closure, which pickle cannot send; its full equations (derived now, on a warm
    cache) can, and the other ranks emit the same C from them."""
    return eqs.full() if isinstance(eqs, ModelInterface) and eqs.full is not None else eqs


def _add_to_summary_file(path: Path, extra: dict):
    """summary.json with the decomposition added, replaced atomically."""
    data = json.loads(path.read_text())
    data.update(extra)
    text = json.dumps(data, indent=2, default=float) + "\n"
    write_atomically(path, lambda fh: fh.write(text.encode()))
