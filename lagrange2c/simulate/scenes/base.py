"""What a built-in scene is: a model, initial conditions, dissipation, a duration,
and (where one exists) the exact solution its result is measured against."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from lagrange2c.front.builder import SpecBuilder

if TYPE_CHECKING:  # (ir.model imports SymPy; a warm run of a built-in scene needs none)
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
    ``plot(snapshot, path, valid=True)`` writes a PNG of the final state (against the
    exact solution where one exists and ``valid``: see ``reference_problem``).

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
    # what n (`--particles`) counts, and the least n whose kernel reach (support * h)
    # fits in half of each periodic box side (fewer: the C refuses the box)
    particles: str = "particles per side"
    min_particles: int = 1
    # the exact solution (and a reference inside the diagnostics) holds until this
    # time, because then `exact_until_why` (None: at every time)
    exact_until: float | None = None
    exact_until_why: str = ""
    reference_in_diagnostics: bool = False  # the diagnostics compare with a reference too
    # set when a scene file's override (another model, other initial conditions)
    # leaves the base scene's reference without meaning: why
    exact_invalid: str | None = None
    warnings: tuple[str, ...] = ()  # a scene file's overrides that may mislead, said at the run

    def reference_problem(self, t_end: float) -> str | None:
        """Why the exact solution (or the diagnostics' reference) does not apply to a
        run to ``t_end``; None when it does."""
        if self.exact is None and not self.reference_in_diagnostics:
            return None
        if self.exact_invalid:
            return self.exact_invalid
        if self.exact_until is not None and t_end > self.exact_until * (1 + 1e-9):
            return (f"t_end = {t_end:.4g} is past t = {self.exact_until:.4g}, when "
                    f"{self.exact_until_why}; the exact solution holds only before")
        return None

    def model_spec(self) -> ModelSpec:
        """The validated model spec (a builder's generated header names the scene)."""
        if not isinstance(self.model, SpecBuilder):
            return self.model
        return self.model.spec(source=self.model_source)

    @property
    def model_source(self) -> str:
        """The source a built-in scene's spec names (in its header and errors)."""
        return f"<scene {self.name}>"
