"""A scene's model, from the model cache without SymPy on a warm run.

A built-in scene's model is made of plain data: the spec text its builder renders,
the scene's dissipation table and whether it has walls.  ``value_key`` of those
(with lagrange2c's code digest and the SymPy version, see run/modelcache.py) names a
small cache entry that holds the key of the derived, emitted model and what running
it needs of the parsed spec (:class:`RunFacts`: the snapshot layout, the heat field,
the switch's alpha_max, what the Lagrangian depends on).  A warm run reads both
entries and compiles from the cached sources: no parse, no derivation, no SymPy
(which costs ~0.5 s to import).  Any other attribute (``spec``, ``equations``...)
parses and derives as before, on first use.

A scene file's own model (a parsed ``ModelSpec``) takes the ordinary path, keyed by
the parsed spec.  Entries are untrusted JSON: every field is checked, and anything
else is a miss (the model is parsed and the entry rewritten).
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from functools import cached_property
from typing import Any

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.run import modelcache
from lagrange2c.simulate.snapshot_layout import Layout, layout_of

_KEY = re.compile(r"[0-9a-f]{64}\Z")
_AXES = ("x", "y", "z")


@dataclasses.dataclass(frozen=True)
class RunFacts:
    """What a run needs of a model's parsed spec.  Also the cached interface's
    ``simulation`` (the integrators read ``heat_field`` from it)."""

    name: str
    heat_field: str | None  # the field dissipated heat goes into
    walls: bool
    dissipative: bool
    switch_alpha_max: float | None
    external: tuple[str, ...]  # the axes the Lagrangian density depends on
    layout: Layout

    def to_json(self) -> dict:
        hydro = [[name, "bytes", value.decode()] if isinstance(value, bytes)
                 else [name, str(value.dtype), value.tolist()] for name, value in self.layout.hydro]
        lay = self.layout
        return {"name": self.name, "heat_field": self.heat_field, "walls": self.walls,
                "dissipative": self.dissipative, "switch_alpha_max": self.switch_alpha_max,
                "external": list(self.external),
                "layout": {"dimension": lay.dimension, "hydro": hydro,
                           **{k: None if getattr(lay, k) is None else list(getattr(lay, k))
                              for k in ("lower", "size", "periodic")}}}


def heat_field_of(spec, diss):
    """The per-particle field that absorbs dissipated heat: the one field u depends
    on (e.g. the entropy A), or None (then u is a function of rho alone)."""
    if diss is None or not spec.fields:
        return None
    import sympy as sp

    u = spec.definition("u")
    heat_fields = [f for f in spec.fields if u is not None and u.has(sp.Symbol(f, real=True))]
    return heat_fields[0] if len(heat_fields) == 1 else None


def facts_of(spec) -> RunFacts:
    """The facts of a parsed spec with its ``simulation`` (SymPy is imported by then)."""
    from lagrange2c.ir.symbols import coordinate

    sim = spec.simulation
    diss = sim.dissipation if sim else None
    density = spec.expanded_density()
    alpha_max = None if diss is None or diss.switch_alpha_max is None else float(diss.switch_alpha_max)
    return RunFacts(name=spec.name, heat_field=sim.heat_field if sim else None,
                    walls=bool(sim and sim.walls), dissipative=diss is not None,
                    switch_alpha_max=alpha_max,
                    external=tuple(a for a in _AXES[:spec.dimension] if density.has(coordinate(a))),
                    layout=layout_of(spec, diss))


def _floats(value, d, kind=float):
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == d):
        raise ValueError("not a list of one value per axis")
    if kind is bool:
        if not all(type(x) is bool for x in value):
            raise ValueError("not booleans")
        return tuple(value)
    if not all(type(x) in (int, float) and math.isfinite(x) for x in value):
        raise ValueError("not finite numbers")
    return tuple(float(x) for x in value)


def _hydro(entries):
    out = []
    for name, kind, value in entries:
        if not isinstance(name, str):
            raise ValueError("a HydroScheme name that is no string")
        if kind == "bytes" and isinstance(value, str):
            out.append((name, np.bytes_(value.encode())))
        elif kind in ("int32", "float64") and isinstance(value, list) and all(
                type(x) in (int, float) for x in value):
            out.append((name, np.array(value, dtype=kind)))
        else:
            raise ValueError(f"HydroScheme {name!r}: no value of kind {kind!r}")
    return tuple(out)


def facts_from_json(record: Any) -> RunFacts | None:
    """The facts of a cache entry, or None unless every field has its type."""
    try:
        lay = record["layout"]
        d = lay["dimension"]
        if type(d) is not int or not 1 <= d <= 3:
            return None
        layout = Layout(d, _floats(lay["lower"], d), _floats(lay["size"], d),
                        _floats(lay["periodic"], d, bool), _hydro(lay["hydro"]))
        heat, alpha, external = record["heat_field"], record["switch_alpha_max"], record["external"]
        flags = record["walls"], record["dissipative"]
        if not (isinstance(record["name"], str) and (heat is None or isinstance(heat, str))
                and all(type(f) is bool for f in flags)
                and (alpha is None or (type(alpha) in (int, float) and math.isfinite(alpha)))
                and isinstance(external, list) and set(external) <= set(_AXES[:d])):
            return None
        return RunFacts(record["name"], heat, flags[0], flags[1],
                        None if alpha is None else float(alpha), tuple(external), layout)
    except (TypeError, KeyError, ValueError, AttributeError):
        return None


def scene_key(scene, walls: bool) -> str | None:
    """The cache key of a built-in scene's model: its builder (every field), the spec
    text it renders and names as its source, the dissipation table and the walls
    (with the versions, in value_key).  None for a parsed spec (a scene file's model)
    or while a test has replaced a derivation stage of the API."""
    if not isinstance(scene.model, SpecBuilder):
        return None
    api = sys.modules.get("lagrange2c.api")
    if api is not None and not api._stages_are_original():
        return None
    return modelcache.value_key("scene model", {
        "builder": scene.model, "spec": scene.model.toml(), "source": scene.model_source,
        "dissipation": scene.dissipation, "walls": bool(walls)})


class SceneModel:
    """A scene's model with its integrator, dissipation and walls: ``name``,
    ``interface``, ``facts`` and ``compiled`` from the cache when warm; every other
    attribute of :class:`lagrange2c.api.Model` (``spec``, ``equations``...) by parsing."""

    def __init__(self, scene, walls: bool, build_options):
        self.scene, self.walls, self.build_options = scene, bool(walls), build_options
        self.name = scene.model.name

    @cached_property
    def model(self):
        """The :class:`~lagrange2c.api.Model` of the parsed spec (imports SymPy)."""
        from lagrange2c.api import Model
        from lagrange2c.ir.model import Simulation
        from lagrange2c.simulate.scene_inputs import dissipation_from

        spec = self.scene.model_spec()
        diss = dissipation_from(self.scene.dissipation)
        sim = Simulation(dissipation=diss, walls=self.walls, heat_field=heat_field_of(spec, diss))
        return Model(dataclasses.replace(spec, simulation=sim), self.build_options)

    def __getattr__(self, attr):  # (only for what this class does not have itself)
        if attr.startswith("_") or attr in ("scene", "model"):
            raise AttributeError(attr)
        return getattr(self.model, attr)

    @cached_property
    def key(self) -> str | None:
        return scene_key(self.scene, self.walls)

    @cached_property
    def _warm(self):
        """(EmittedModel, RunFacts) from the cache, or None."""
        value = modelcache.load_value(self.key) if self.key else None
        if not isinstance(value, dict) or not _KEY.match(str(value.get("model key"))):
            return None
        facts = facts_from_json(value.get("facts"))
        if facts is None or facts.name != self.name or facts.walls != self.walls:
            return None
        emitted = modelcache.load(value["model key"], self.name, simulation=facts,
                                  full=lambda: self.model.equations)
        return None if emitted is None else (emitted, facts)

    @cached_property
    def emitted(self) -> modelcache.EmittedModel:
        if self._warm:
            return self._warm[0]
        emitted = self.model.emitted
        model_key = modelcache.key_of(self.model.spec)
        if self.key and model_key:
            modelcache.store_value(self.key, {"model key": model_key,
                                              "facts": facts_of(self.model.spec).to_json()})
        return emitted

    @property
    def interface(self) -> modelcache.ModelInterface:
        return self.emitted.interface

    @cached_property
    def facts(self) -> RunFacts:
        return self._warm[1] if self._warm else facts_of(self.model.spec)

    @cached_property
    def compiled(self):
        if not self._warm:
            return self.model.compiled
        from lagrange2c.run.jit import build
        from lagrange2c.run.runtime import CompiledModel

        em = self.emitted
        lib = build(self.name, em.files, em.cdef, self.build_options, main=em.main)
        return CompiledModel(em.interface, lib, source=self.scene.model_source)
