"""What a built-in scene is: a model, initial conditions, dissipation, a duration,
and (where one exists) the exact solution its result is measured against."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.ir.model import ModelSpec


@dataclass(frozen=True)
class Scene:
    """A runnable scene.

    ``initial(n)`` returns the particle state at t = 0 for resolution ``n``
    (the number of particles along the scene's main axis, or in total for 1D):
    a dict with ``x`` (N, d), ``v`` (N, d), ``m`` (N,), ``h`` (N,), any model
    fields (N,), and optionally ``fixed`` (N,) bool for frozen wall particles.

    ``exact(snapshot)`` returns reference values at the particles' positions
    for the snapshot's time, e.g. {"rho": ..., "vx": ..., "pressure": ...}; the
    runner reports the mean absolute difference of each as ``<name>_l1``.
    ``plot(snapshot, path)`` writes a PNG of the final state (against the exact
    solution where one exists).

    ``model`` is a :class:`SpecBuilder` (a variant: ``dataclasses.replace`` on it)
    or, from a scene file, the :class:`ModelSpec` loaded from its model file.
    """

    name: str
    description: str
    model: SpecBuilder | ModelSpec  # Lagrangian, EOS, kernel, smoothing, [box]
    t_end: float
    initial: Callable[[int], dict]
    default_n: int
    dimension: int
    dissipation: dict = field(default_factory=dict)  # see lagrange2c.derive.dissipation
    n_outputs: int = 10
    courant: float = 0.3
    exact: Callable[[dict], dict] | None = None
    plot: Callable[[dict, str], None] | None = None
    diagnostics: Callable[[list], dict] | None = None  # all snapshots -> extra summary numbers

    def model_spec(self) -> ModelSpec:
        """The validated model spec (a builder's generated header names the scene)."""
        if isinstance(self.model, ModelSpec):
            return self.model
        return self.model.spec(source=f"<scene {self.name}>")
