"""A typed builder for model specs: what scenes and studies vary (kernel, smoothing,
parameters, box...) as fields, so a variant is ``dataclasses.replace(builder, ...)``.

The builder renders the spec layout of examples/*.toml and validates it with the
same loader as a file: a variant is checked like any spec, and the generated header
names the hash of the text the model is (``toml()`` is that text, e.g. to save it).

    >>> gas = SpecBuilder("gas", 1, "rho*v2/2 - rho*u", {"u": "rho"}, {}, "cubic_spline")
    >>> spec = dataclasses.replace(gas, kernel="quintic_spline", eta=1.0).spec()
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass


def _pairs(items):
    return tuple((items.items() if isinstance(items, Mapping) else items))


@dataclass(frozen=True)
class SpecBuilder:
    """A model spec by its fields (dicts are accepted for the pairs, lists for tuples).

    Expressions are spec text (the whitelist parser reads them); parameter values
    are numbers, written as the shortest decimal of their float, which the loader
    reads exactly.  ``box`` = (lower, size, periodic) or None for open boundaries;
    periodic is one bool for all axes or one per axis.
    """

    name: str
    dimension: int
    density: str  # the continuum Lagrangian density
    definitions: tuple[tuple[str, str], ...]  # [lagrangian.definitions], in order
    parameters: tuple[tuple[str, float], ...]
    kernel: str  # a built-in kernel's name (front.kernels)
    smoothing: str = "adaptive"  # "fixed" (h given) or "adaptive" (h solved with rho)
    eta: float = 1.2  # h = eta (m/rho)^(1/d), adaptive smoothing only
    fields: tuple[str, ...] = ()  # [particles] fields
    box: tuple | None = None
    weight: str | None = None  # rho_i = sum_j m_j w_j W_ij (None: w = 1)
    pair_loop: str | None = None  # [codegen] pair_loop (None: the loader's default)
    energy_output: bool = True  # [codegen] energy

    def __post_init__(self):
        fix = functools.partial(object.__setattr__, self)
        fix("definitions", _pairs(self.definitions))
        fix("parameters", _pairs(self.parameters))
        fix("fields", tuple(self.fields))
        if self.box is not None:
            lower, size, periodic = self.box
            fix("box", (tuple(float(x) for x in lower), tuple(float(x) for x in size),
                        periodic if isinstance(periodic, bool) else tuple(periodic)))

    def with_parameters(self, **values):
        """A copy with these parameters set (existing ones keep their place)."""
        old = dict(self.parameters)
        return dataclasses.replace(self, parameters=tuple({**old, **values}.items()))

    def toml(self) -> str:
        """The spec text this builder stands for (written by tomli-w: any string, with
        quotes, backslashes or newlines, is escaped as TOML requires)."""
        import tomli_w

        lagrangian: dict = {"density": self.density}
        if self.weight is not None:
            lagrangian["weight"] = self.weight
        lagrangian["definitions"] = dict(self.definitions)
        doc: dict = {"name": self.name, "dimension": self.dimension, "lagrangian": lagrangian,
                     "parameters": {k: float(v) for k, v in self.parameters}}
        if self.fields:
            doc["particles"] = {"fields": list(self.fields)}
        doc["kernel"] = {"name": self.kernel}
        doc["smoothing"] = {"mode": self.smoothing}
        if self.smoothing == "adaptive":
            doc["smoothing"]["eta"] = float(self.eta)
        if self.box is not None:
            lower, size, periodic = self.box
            doc["box"] = {"lower": list(lower), "size": list(size),
                          "periodic": periodic if isinstance(periodic, bool) else list(periodic)}
        codegen = ({"pair_loop": self.pair_loop} if self.pair_loop is not None else {}) | (
            {} if self.energy_output else {"energy": False})
        if codegen:
            doc["codegen"] = codegen
        return tomli_w.dumps(doc)

    def spec(self, source="<string>"):
        """The validated :class:`ir.model.ModelSpec` (parsed once per builder and source)."""
        return _spec(self, source)


@functools.lru_cache(maxsize=256)
def _spec(builder, source):
    from lagrange2c.front.spec import loads_spec  # (SymPy: only when a spec is parsed)

    return loads_spec(builder.toml(), source=source)
