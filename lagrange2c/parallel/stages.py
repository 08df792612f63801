"""The C calls of a distributed evaluation: ``NAME_density`` and ``NAME_forces`` with
host neighbour lists over the held particles (locals first, then ghosts), and
``NAME_stable_time_step`` over the locals.  (The runtime's ``evaluate_columns`` runs
one stage or host lists, not both: this is the host side of that ABI.)"""

from __future__ import annotations

import numpy as np

from lagrange2c.errors import EvaluationError
from lagrange2c.run.runtime import NO_PARTICLE, CompiledModel, c_threads


class Stages:
    def __init__(self, compiled: CompiledModel, threads: int, h_tolerance):
        self.compiled, self.eqs = compiled, compiled.equations
        self.ffi, self.lib, self.name = compiled.ffi, compiled.lib, compiled.name
        self.arrays = [a.name for a in self.eqs.arrays if a.role != "work"]
        self.opt = self.ffi.new(f"{self.name}_options *")
        self.opt.num_threads = c_threads(threads)
        self._workspace = compiled.new_workspace()
        self.opt.workspace = self._workspace
        if self.eqs.adaptive:
            self.opt.h_tolerance = float(h_tolerance or 0.0)
        compiled.run_time.pass_in(self.opt)  # (the model's run-time parameters, if it has any)
        self._active: np.ndarray | None = None  # 0, 1, 2, ...: the locals' indices
        self.not_converged = getattr(self.lib, f"{self.name.upper()}_ERR_H_NOT_CONVERGED", None)

    def particles(self, arrays: dict[str, np.ndarray], n: int):
        """A ``NAME_particles`` over the first n entries of ``arrays`` (and what keeps
        its buffers alive)."""
        p = self.ffi.new(f"{self.name}_particles *")
        p.n = n
        keep = [p]
        for name in self.arrays:
            buf = self.ffi.from_buffer("double[]", arrays[name])
            keep.append(buf)
            setattr(p, name, buf)
        return p, keep

    def neighbours(self, offsets: np.ndarray, indices: np.ndarray):
        nb = self.ffi.new(f"{self.name}_neighbours *")
        nb.n = len(offsets) - 1
        nb.reach = 0.0  # (the host checks the reach itself: ghosts' own h is not solved)
        keep = [nb, self.ffi.from_buffer("size_t[]", offsets), self.ffi.from_buffer("size_t[]", indices)]
        nb.offsets, nb.indices = keep[1], keep[2]
        return nb, keep

    def run(self, stage: str, p, nb=None, n_active: int | None = None) -> tuple[int, int]:
        """(return code, offending particle index or -1) of one stage ("density",
        "forces", or "evaluate": both), on host lists ``nb`` or (None) the C's own cell
        list over every particle given; with ``n_active`` of the first n_active
        particles alone (``NAME_STAGE_subset``: the others, the ghosts, are read as
        neighbours and left as they are)."""
        bad = self.ffi.new("size_t *", NO_PARTICLE)
        lists = self.ffi.NULL if nb is None else nb
        if stage == "evaluate":
            code = getattr(self.lib, f"{self.name}_evaluate")(p, self.opt, bad)
        elif n_active is None or n_active == p.n:
            code = getattr(self.lib, f"{self.name}_{stage}")(p, lists, self.opt, bad)
        elif n_active == 0:
            code = 0  # (a rank that holds no particle: nothing to compute)
        else:
            if self._active is None or len(self._active) < n_active:
                self._active = np.arange(n_active, dtype=np.uintp)
            active = self.ffi.from_buffer("size_t[]", self._active)
            code = getattr(self.lib, f"{self.name}_{stage}_subset")(p, lists, active, n_active, self.opt, bad)
        return int(code), (-1 if bad[0] == NO_PARTICLE else int(bad[0]))

    def message(self, code: int, particle, what: str) -> str:
        try:
            self.compiled.raise_for(code, [NO_PARTICLE if particle is None else particle], what)
        except EvaluationError as exc:
            return str(exc)
        return ""

    def stable_time_step(self, p, clock) -> float:
        c = self.ffi.new(f"{self.name}_clock *")
        c.courant, c.force_factor = clock.courant, clock.force_factor
        return float(getattr(self.lib, f"{self.name}_stable_time_step")(p, c))
