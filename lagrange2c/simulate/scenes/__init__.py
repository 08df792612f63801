"""Built-in scenes: a model, initial conditions, dissipation, duration and the
reference each is measured against (docs/scenes.md describes every one).

The registry is built on first use (``SCENES``, ``get``): the scene modules import
SymPy (~1 s), and ``lagrange2c run`` prints its first line before that."""

from __future__ import annotations

import functools
import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lagrange2c.simulate.scenes.base import Scene

_MODULES = ("sound_wave", "sod", "gresho", "sedov", "square", "dam_break", "hydrostatic",
            "kelvin_helmholtz")

#: what `lagrange2c run` runs with no argument: a shock tube against the exact
#: Riemann solution exercises the whole pipeline (adaptive h, entropy field,
#: viscosity, conductivity, the integrator) in a few seconds.
DEFAULT_SCENE = "sod"


@functools.cache
def _registry() -> dict[str, Scene]:
    return {s.name: s for mod in _MODULES
            for s in importlib.import_module(f"lagrange2c.simulate.scenes.{mod}").SCENES}


def __getattr__(name):
    if name == "SCENES":
        return _registry()
    if name == "Scene":
        from lagrange2c.simulate.scenes.base import Scene

        return Scene
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def get(name) -> Scene:
    """The scene called name; SpecError listing the known names otherwise."""
    from lagrange2c.errors import SpecError

    try:
        return _registry()[name]
    except KeyError:
        raise SpecError(f"unknown scene {name!r}; known: {', '.join(_registry())}") from None


__all__ = ["DEFAULT_SCENE", "SCENES", "Scene", "get"]
