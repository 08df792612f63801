"""The Python API: load a spec, derive, emit, compile, evaluate.

    >>> import lagrange2c
    >>> model = lagrange2c.load("examples/polytrope_2d.toml")
    >>> out = model.evaluate(x, v, m, h)          # compiles once, cached on disk
    >>> out["rho"], out["a"]

Compiling needs the derivation only once per spec: the emitted C and the arrays
the runtime needs are cached by the spec's hash beside the compiled module
(:mod:`lagrange2c.run.modelcache`), so a warm ``compiled`` neither derives nor
emits; the derivation stages are imported when one is needed.
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

from lagrange2c.errors import ParameterError
from lagrange2c.front.spec import load_spec, loads_spec
from lagrange2c.run import modelcache
from lagrange2c.run.jit import BuildOptions, build
from lagrange2c.run.runtime import DEFAULT_THREADS, CompiledModel

if TYPE_CHECKING:
    from lagrange2c.derive.variation import Derivation
    from lagrange2c.emit.codegen import EmittedSource

# The derivation stages, imported on first use (a warm compile needs none of them) as
# attributes of this module, ``lagrange2c.api.derive`` etc., so that a caller (a test)
# can replace one; the model cache is used only while each is the original.
_STAGES = {"derive": "lagrange2c.derive.variation", "optimise": "lagrange2c.optimise.passes",
           "emit": "lagrange2c.emit.codegen"}
_ORIGINAL: dict = {}


def __getattr__(name):
    if name not in _STAGES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = _ORIGINAL[name] = globals()[name] = getattr(importlib.import_module(_STAGES[name]), name)
    return value


def _stage(name):
    return globals()[name] if name in globals() else __getattr__(name)


def _stages_are_original():
    return all(name not in globals() or globals()[name] is _ORIGINAL.get(name) for name in _STAGES)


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
        return _stage("derive")(self.spec)

    @cached_property
    def equations(self):
        """The optimised loop passes (after CSE and hoisting)."""
        if self.spec.sensitivities:  # [outputs] sensitivities: derived with the parameters kept
            from lagrange2c.differentiate.sensitivities import with_sensitivities

            return _stage("optimise")(with_sensitivities(self.spec))
        return _stage("optimise")(self.derivation.equations)

    @cached_property
    def source(self) -> EmittedSource:
        return _stage("emit")(self.equations)

    def write_c(self, directory):
        """Write NAME.h and NAME.c into ``directory``; returns their paths."""
        from lagrange2c.fileio import write_files_atomically

        return write_files_atomically(Path(directory), self.source.files())

    def derivation_markdown(self):
        from lagrange2c.emit.derivation_doc import markdown

        return markdown(self)

    @cached_property
    def emitted(self) -> modelcache.EmittedModel:
        """The emitted C and the runtime's view of the equations: from the model cache
        when this spec was derived before (same spec, lagrange2c and SymPy), else
        derived now and stored there.  A subclass or a replaced stage function that
        changes a stage is not cached."""
        cacheable = _stages_are_original() and all(
            getattr(type(self), stage) is getattr(Model, stage)
            for stage in ("derivation", "equations", "source"))
        key = modelcache.key_of(self.spec) if cacheable else None
        full = lambda: self.equations  # noqa: E731  (what the interface does not hold)
        if key is not None:
            hit = modelcache.load(key, self.name, self.spec.simulation, full)
            if hit is not None:
                return hit
        src = self.source
        model = modelcache.EmittedModel(
            src.files(), src.cdef, f"{self.name}.c",
            modelcache.interface_of(self.equations, self.spec.simulation, full))
        if key is not None:
            modelcache.store(key, model)
        return model

    @property
    def interface(self) -> modelcache.ModelInterface:
        """What running the model needs of its equations (arrays, roles, box), without
        the derivation on a warm cache; other attributes derive the full equations."""
        return self.emitted.interface

    @cached_property
    def compiled(self) -> CompiledModel:
        em = self.emitted
        lib = build(self.name, em.files, em.cdef, self.build_options, main=em.main)
        return CompiledModel(em.interface, lib, source=self.spec.source)

    def compile(self):
        return self.compiled

    @property
    def parameters(self):
        """{name: value} of the compiled model's run-time parameters ([codegen]
        runtime_parameters; the others are folded into the C)."""
        return self.compiled.parameters

    def set_parameters(self, **values):
        """Set run-time parameters by name; the compiled library is reused (no
        recompilation).  ParameterError for a name that is not a run-time parameter
        (a folded one says so) or a value that is not a finite number; none is set then."""
        folded = [n for n in values if n in dict(self.spec.parameters)
                  and n not in self.spec.runtime_parameters]
        if folded:
            raise ParameterError(f"{self.spec.source}: parameter {folded[0]!r} of model {self.name} is "
                                 "folded into the C: list it in [codegen] runtime_parameters to set it")
        self.compiled.set_parameters(**values)

    def get_parameter(self, name):
        return self.compiled.get_parameter(name)

    def evaluate(self, x, v, m, h, fields=None, threads=DEFAULT_THREADS, h_tolerance=None):
        """rho, drho_dt, a, h (+ pressure, du_dt, energy...) for one particle state.

        ``m`` and ``h`` may be scalars (the same for every particle).  ``threads``:
        0 (the default, as in the CLI) is one per core; idle OpenMP threads sleep
        (OMP_WAIT_POLICY=passive unless set, see run/runtime.py).  With adaptive
        smoothing, ``h`` is the initial guess and the result's ``h`` the converged
        one; ``h_tolerance`` overrides the spec's tolerance.
        """
        return self.compiled.evaluate(x, v, m, h, fields=fields, threads=threads,
                                      h_tolerance=h_tolerance)

    def evaluate_subset(self, x, v, m, h, active, previous, fields=None, threads=DEFAULT_THREADS,
                        h_tolerance=None):
        """``evaluate`` for the ``active`` particles alone (increasing indices, or a
        boolean mask), the others' results taken from ``previous`` (an ``evaluate``
        result of every particle: their densities are read, not recomputed).  The
        active particles' results equal a full evaluation's bit for bit; a bad active
        list raises StateError.  Adaptive h: pass ``previous["h"]`` as ``h``."""
        return self.compiled.evaluate_subset(x, v, m, h, active, previous, fields=fields,
                                             threads=threads, h_tolerance=h_tolerance)


class DerivedModel(Model):
    """A model whose equations are ``transform(spec)`` (lagrange2c.differentiate: the
    tangent or the adjoint model), named NAME_<suffix> so that it links beside NAME."""

    def __init__(self, spec, transform, suffix, build_options=BuildOptions()):
        from dataclasses import replace

        super().__init__(replace(spec, name=f"{spec.name}_{suffix}"), build_options)
        self.transform = transform

    @cached_property
    def equations(self):
        return _stage("optimise")(self.transform(self.spec))


def tangent(model: Model) -> DerivedModel:
    """The tangent model of ``model``: its outputs and their tangents (``ax_dot``...) for
    the tangents ``x_dot``, ``vx_dot``, ``<field>_dot`` of the positions, velocities and
    fields, passed as fields: the Jacobian's action on a vector (docs/sensitivities.md)."""
    from lagrange2c.differentiate.sensitivities import tangent_model

    return DerivedModel(model.spec, tangent_model, "tangent", model.build_options)


def adjoint(model: Model) -> DerivedModel:
    """The adjoint model of ``model``: its outputs and the adjoints ``x_bar``, ``vx_bar``,
    ``<field>_bar`` of the inputs for the cotangents ``rho_bar``, ``drho_dt_bar``,
    ``ax_bar`` (and ``h_bar``, adaptive h) passed as fields: the product w^T J."""
    from lagrange2c.differentiate.sensitivities import adjoint_model

    return DerivedModel(model.spec, adjoint_model, "adjoint", model.build_options)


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
