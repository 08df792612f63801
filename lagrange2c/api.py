"""The Python API: load a spec, derive, emit, compile, evaluate.

    >>> import lagrange2c
    >>> model = lagrange2c.load("examples/polytrope_2d.toml")
    >>> out = model.evaluate(x, v, m, h)          # compiles once, cached on disk
    >>> out["rho"], out["a"]
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path

from lagrange2c.derive.variation import Derivation, derive
from lagrange2c.emit.codegen import EmittedSource, emit
from lagrange2c.front.spec import load_spec, loads_spec
from lagrange2c.optimise.passes import optimise
from lagrange2c.run.jit import BuildOptions, build
from lagrange2c.run.runtime import CompiledModel


class Model:
    """One model spec and everything derived from it (each stage computed once)."""

    def __init__(self, spec, build_options=BuildOptions()):
        self.spec = spec
        self.build_options = build_options

    @property
    def name(self):
        return self.spec.name

    @property
    def dimension(self):
        return self.spec.dimension

    @cached_property
    def derivation(self) -> Derivation:
        return derive(self.spec)

    @cached_property
    def equations(self):
        """The optimised loop passes (after CSE and hoisting)."""
        return optimise(self.derivation.equations)

    @cached_property
    def source(self) -> EmittedSource:
        return emit(self.equations)

    def write_c(self, directory):
        """Write NAME.h and NAME.c into ``directory``; returns their paths."""
        from lagrange2c.fileio import write_files_atomically

        return write_files_atomically(Path(directory), self.source.files())

    def derivation_markdown(self):
        from lagrange2c.emit.derivation_doc import markdown

        return markdown(self)

    @cached_property
    def compiled(self) -> CompiledModel:
        src = self.source
        lib = build(self.name, src.files(), src.cdef, self.build_options, main=f"{self.name}.c")
        return CompiledModel(self.equations, lib, source=self.spec.source)

    def compile(self):
        return self.compiled

    def evaluate(self, x, v, m, h, fields=None, threads=1, h_tolerance=None):
        """rho, drho_dt, a, h (+ pressure, du_dt, energy...) for one particle state.

        With adaptive smoothing, ``h`` is the initial guess and the result's ``h``
        the converged one; ``h_tolerance`` overrides the spec's tolerance.
        """
        return self.compiled.evaluate(x, v, m, h, fields=fields, threads=threads,
                                      h_tolerance=h_tolerance)


def check_spec_path(path):
    """SpecError unless ``path`` is a regular file of a spec's size: a FIFO or a link
    to /dev/zero would block the reader forever."""
    from lagrange2c.errors import SpecError
    from lagrange2c.fileio import check_input

    source = os.fspath(path) if isinstance(path, os.PathLike) else str(path)
    check_input(path, "spec", lambda problem: SpecError(problem, file=source))


def load(path, build_options=BuildOptions()) -> Model:
    """Load a model spec file (TOML) as a :class:`Model`."""
    check_spec_path(path)
    return Model(load_spec(path), build_options)


def loads(text, source="<string>", build_options=BuildOptions()) -> Model:
    """Load a model spec from TOML text."""
    return Model(loads_spec(text, source=source), build_options)


def derive_fields(path):
    """Load a spec with a [continuum] section and derive the variation of each field and
    of a particle position (a ``continuum_doc.ContinuumDerivation``; SpecError if bad)."""
    from lagrange2c.continuum.doc import derive_continuum
    from lagrange2c.continuum.spec import load_continuum_spec

    check_spec_path(path)
    return derive_continuum(load_continuum_spec(path))
