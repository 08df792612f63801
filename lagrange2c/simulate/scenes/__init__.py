"""Built-in scenes: a model, initial conditions, dissipation, duration and the
reference each is measured against (docs/scenes.md describes every one)."""

from __future__ import annotations

from lagrange2c.errors import SpecError
from lagrange2c.simulate.scenes import (
    dam_break,
    gresho,
    hydrostatic,
    kelvin_helmholtz,
    sedov,
    sod,
    sound_wave,
    square,
)
from lagrange2c.simulate.scenes.base import Scene

SCENES: dict[str, Scene] = {s.name: s for mod in (sound_wave, sod, gresho, sedov, square,
                                                    dam_break, hydrostatic, kelvin_helmholtz)
                            for s in mod.SCENES}


#: what `lagrange2c run` runs with no argument: a shock tube against the exact
#: Riemann solution exercises the whole pipeline (adaptive h, entropy field,
#: viscosity, conductivity, the integrator) in a few seconds.
DEFAULT_SCENE = "sod"


def get(name) -> Scene:
    """The scene called name; SpecError listing the known names otherwise."""
    try:
        return SCENES[name]
    except KeyError:
        raise SpecError(f"unknown scene {name!r}; known: {', '.join(SCENES)}") from None


__all__ = ["DEFAULT_SCENE", "SCENES", "Scene", "get"]
