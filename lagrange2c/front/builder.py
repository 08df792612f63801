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

from lagrange2c.front.spec import loads_spec


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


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
        """The spec text this builder stands for."""
        lines = [f'name = "{self.name}"', f"dimension = {self.dimension}", "", "[lagrangian]",
                 f'density = "{self.density}"']
        if self.weight is not None:
            lines.append(f'weight = "{self.weight}"')
        lines += ["[lagrangian.definitions]"] + [f'{k} = "{v}"' for k, v in self.definitions]
        lines += ["", "[parameters]"] + [f"{k} = {_toml_value(float(v))}"
                                         for k, v in self.parameters]
        if self.fields:
            lines += ["", "[particles]", f"fields = {_toml_value(list(self.fields))}"]
        lines += ["", "[kernel]", f'name = "{self.kernel}"', "", "[smoothing]",
                  f'mode = "{self.smoothing}"']
        if self.smoothing == "adaptive":
            lines.append(f"eta = {self.eta!r}")
        if self.box is not None:
            lower, size, periodic = self.box
            lines += ["", "[box]", f"lower = {_toml_value(lower)}", f"size = {_toml_value(size)}",
                      f"periodic = {_toml_value(periodic)}"]
        codegen = ([f'pair_loop = "{self.pair_loop}"'] if self.pair_loop is not None else []) + (
            [] if self.energy_output else ["energy = false"])
        if codegen:
            lines += ["", "[codegen]"] + codegen
        return "\n".join(lines) + "\n"

    def spec(self, source="<string>"):
        """The validated :class:`ir.model.ModelSpec` (parsed once per builder and source)."""
        return _spec(self, source)


@functools.lru_cache(maxsize=256)
def _spec(builder, source):
    return loads_spec(builder.toml(), source=source)
