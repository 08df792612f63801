"""Checking what a user gives a scene run: a scene file, ``[scene.dissipation]`` (or
``emit --dissipation`` JSON), the resolution, duration and output count.

Every value is type-checked (a TOML boolean is not an integer) and range-checked
before anything is allocated or compiled; numbers become exact SymPy rationals
through the same helper as a spec's [parameters], so no user text ever reaches
``sympify`` (which is ``eval``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from pathlib import Path

from lagrange2c.errors import SpecError
from lagrange2c.fileio import memory_budget, read_input

# (the parser, the derivation's names and ir.model import SymPy: each is imported by
# the function that needs it, so that a warm run of a built-in scene, which checks
# its arguments here, never loads SymPy)

# (default, low, high) of each dissipation coefficient; None: another key's value
_TERMS = {
    "viscosity": {"alpha": (1.0, 0, 100), "beta": (2.0, 0, 100),
                  "reconstruction": ("none", None, None), "shear_limiter": ("none", None, None)},
    "conductivity": {"alpha": (1.0, 0, 100), "signal": ("pressure", None, None),
                     "reconstruction": ("none", None, None)},
    "switch": {"kind": ("morris_monaghan", None, None), "alpha_min": (0.1, 0, 100),
               "alpha_max": (None, 0, 100)},
}
SWITCHES = ("morris_monaghan", "cullen_dehnen")


def _names():
    """The keys whose value is a name, with the names allowed."""
    from lagrange2c.derive.dissipation import CONDUCTIVITY_SIGNALS, RECONSTRUCTIONS, SHEAR_LIMITERS

    return {("switch", "kind"): ("switch", SWITCHES),
            ("conductivity", "signal"): ("conductivity signal", CONDUCTIVITY_SIGNALS),
            ("viscosity", "reconstruction"): ("reconstruction", RECONSTRUCTIONS),
            ("viscosity", "shear_limiter"): ("shear limiter", SHEAR_LIMITERS),
            ("conductivity", "reconstruction"): ("reconstruction", RECONSTRUCTIONS)}


def _kind(value):
    from lagrange2c.front.spec import _kind as kind

    return kind(value)
MAX_OUTPUTS = 100_000
# float64 words per particle a run keeps: x, v, a, m, h, rho, P, u, fields, work arrays
WORDS_PER_PARTICLE_AND_DIMENSION, WORDS_PER_PARTICLE = 4, 24


def show(value, width=40):
    """repr of a user's value, shortened (a 4000-digit integer is one value too)."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond Python's digit limit for str()
        return f"an integer of about {int(value.bit_length() * 0.30103)} digits"
    return text if len(text) <= width else text[:width - 3] + "..."


def number(value, fail, *, low=None, high=None, integer=False, above=False):
    """``value`` if it is a finite int/float in [low, high] (``above``: low excluded);
    ``fail(problem)`` builds the error otherwise.  Booleans are not numbers."""
    want = "an integer" if integer else "a number"
    kind = numbers.Integral if integer else numbers.Real  # numpy's too, from the API
    if isinstance(value, bool) or not isinstance(value, kind):
        raise fail(f"must be {want}, got {_kind(value)} {show(value)}")
    value = int(value) if isinstance(value, numbers.Integral) else float(value)
    if isinstance(value, float) and not math.isfinite(value):  # (an int is finite)
        raise fail(f"must be finite, got {show(value)}")
    if low is not None and (value <= low if above else value < low):
        raise fail(f"must be {'above' if above else 'at least'} {low}, got {show(value)}")
    if high is not None and value > high:
        raise fail(f"must be at most {high}, got {show(value)}")
    return value


def dissipation_from(config, where="[scene.dissipation]"):
    """Dissipation settings from a scene's dict (None if it asks for none).

    A term's table switches it on; the keys it omits take their defaults."""
    from lagrange2c.front.exprparse import exact_number
    from lagrange2c.ir.model import Dissipation

    names = _names()

    def fail_at(key):
        return lambda problem: SpecError(problem, key=f"{where} {key}" if key else where)

    if not isinstance(config, dict):
        raise fail_at("")(f"must be a table like {{viscosity = {{alpha = 1, beta = 2}}}}, "
                          f"got {_kind(config)}")
    runtime = config.get("runtime_parameters", [])
    config = {k: v for k, v in config.items() if k != "runtime_parameters"}
    if not config:
        if runtime:
            raise fail_at("runtime_parameters")("names coefficients of no dissipation term")
        return None
    unknown = sorted(set(config) - set(_TERMS))
    if unknown:
        raise fail_at("")(f"unknown dissipation term(s) {', '.join(unknown)}; "
                          f"use {', '.join(_TERMS)}")
    values = {}
    for term, table in config.items():
        if not isinstance(table, dict):
            raise fail_at(term)(f"must be a table of {', '.join(_TERMS[term])}, "
                                f"got {_kind(table)}")
        bad = sorted(set(table) - set(_TERMS[term]))
        if bad:
            raise fail_at(term)(f"unknown key(s) {', '.join(map(repr, bad))}; "
                                f"use {', '.join(_TERMS[term])}")
        for key, (default, low, high) in _TERMS[term].items():
            value = table.get(key, default)
            if (term, key) in names:
                what, allowed = names[term, key]
                if value not in allowed:
                    raise fail_at(f"{term}.{key}")(f"unknown {what} {show(value)}; "
                                                   f"available: {', '.join(allowed)}")
            elif value is not None:
                value = exact_number(number(value, fail_at(f"{term}.{key}"), low=low, high=high))
            values[term, key] = value
    if "switch" in config:
        if "viscosity" not in config:
            raise fail_at("switch")("a viscosity switch needs a viscosity")
        if values["switch", "alpha_max"] is None:
            values["switch", "alpha_max"] = values["viscosity", "alpha"]
        if values["switch", "alpha_min"] > values["switch", "alpha_max"]:
            raise fail_at("switch")("alpha_min must not exceed alpha_max")
    kw = {"viscosity_alpha": values.get(("viscosity", "alpha")),
          "viscosity_beta": values.get(("viscosity", "beta")),
          "conductivity_alpha": values.get(("conductivity", "alpha")),
          "conductivity_signal": values.get(("conductivity", "signal")),
          "viscosity_reconstruction": values.get(("viscosity", "reconstruction")),
          "viscosity_shear_limiter": values.get(("viscosity", "shear_limiter")),
          "conductivity_reconstruction": values.get(("conductivity", "reconstruction")),
          "switch_alpha_min": values.get(("switch", "alpha_min")),
          "switch_alpha_max": values.get(("switch", "alpha_max")),
          "switch_kind": values.get(("switch", "kind"))}
    return Dissipation(**{k: v for k, v in kw.items() if v is not None},
                       runtime=_runtime_coefficients(runtime, kw, fail_at("runtime_parameters")))


def _runtime_coefficients(value, kw, fail):
    """runtime_parameters of a dissipation table: "all" or a list of the coefficients it
    has (viscosity_alpha, ...), which become fields of NAME_parameters (derive.dissipation)."""
    from lagrange2c.ir.model import DISSIPATION_COEFFICIENTS

    have = [n for n in DISSIPATION_COEFFICIENTS if kw.get(n) is not None
            and not (n == "viscosity_alpha" and kw.get("switch_alpha_min") is not None)]  # (alpha_i then)
    if value == "all":
        return tuple(have)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise fail(f'must be "all" or an array of coefficient names, got {_kind(value)} {show(value)}')
    for v in value:
        if v not in have:
            raise fail(f"{show(v)} is not a coefficient of this dissipation; it has "
                       f"{', '.join(have)}" if have else f"{show(v)}: this dissipation has no coefficient")
    return tuple(n for n in have if n in value)


def check_run(scene, n, t_end, fail, courant=None):
    """(n, t_end) of a run once they, the scene's outputs and its Courant factor (or
    ``courant``) are valid and the run fits in memory."""
    n = number(n, lambda p: fail(f"particles: {p}"), low=1, integer=True)
    if n < scene.min_particles:
        raise fail(f"particles: must be at least {scene.min_particles} for {scene.name} "
                   f"({scene.particles}), got {n}: with fewer, the kernel reach exceeds half "
                   "its periodic box")
    t_end = number(t_end, lambda p: fail(f"t_end: {p}"), low=0, above=True)
    outputs = number(scene.n_outputs, lambda p: fail(f"n_outputs: {p}"), low=1,
                     high=MAX_OUTPUTS, integer=True)
    number(scene.courant if courant is None else courant, lambda p: fail(f"courant: {p}"),
           low=0, high=1, above=True)
    check_memory(n ** scene.dimension if scene.dimension > 1 else n, scene.dimension,
                 outputs, fail)
    return n, t_end


def check_memory(particles, dimension, outputs, fail):
    """Refuse a run whose snapshots (all kept for the summary) would not fit."""
    words = WORDS_PER_PARTICLE + WORDS_PER_PARTICLE_AND_DIMENSION * dimension
    need = 8 * particles * words * (outputs + 2)
    if need > memory_budget():
        raise fail(f"{particles} particles with {outputs} outputs need about "
                   f"{need / 2**30:.3g} GiB, more than the memory budget of "
                   f"{memory_budget() / 2**30:.3g} GiB; lower particles or n_outputs")


SCENE_KEYS = {"base": str, "model": str, "t_end": float, "n_outputs": int, "particles": int,
              "courant": float, "dissipation": dict, "snapshot": str, "description": str}


def _physics(spec):
    """What a model's motion depends on besides its numerics (kernel, h, pair loop)."""
    pots = tuple((p.name, p.potential, p.cutoff) for p in spec.pair_potentials)
    return {"dimension": spec.dimension, "Lagrangian density": spec.expanded_density(),
            "interpolant weight": spec.expanded_weight(), "box": spec.box,
            "particle fields": spec.fields, "pair potentials": pots}


def _model_override(scene, model, model_path):
    """Scene changes for a scene file's own model: the base scene's reference is lost
    where the physics differs (the kernel, h and pair loop are numerics: kept)."""
    base = scene.model_spec()
    mine, theirs = _physics(model), _physics(base)
    differ = [k for k in mine if mine[k] != theirs[k]]
    changes = {}
    if differ:
        changes["exact_invalid"] = (f"the model {model_path} differs from {scene.name}'s in "
                                    f"its {', '.join(differ)}: {scene.name}'s reference "
                                    "does not apply")
    if model.kernel.name != base.kernel.name:
        changes["warnings"] = scene.warnings + (
            f"the initial masses of {scene.name} are tuned to its kernel {base.kernel.name} "
            f"(lattice sums); {model_path} uses {model.kernel.name}, so the summed density "
            "differs from the intended one by up to ~1e-3",)
    return changes


def _written_for(path, model_name):
    """Whether ``path`` is a snapshot this tool wrote for the model ``model_name``."""
    if path.suffix not in (".hdf5", ".h5"):
        return False
    import h5py

    try:
        with h5py.File(path, "r") as f:
            code = f["Code"].attrs.get("Code", b"")
            scheme = f["HydroScheme"].attrs.get("Scheme", b"")
    except (OSError, KeyError):
        return False
    as_text = [v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
               for v in (code, scheme)]
    return as_text[0] == "lagrange2c" and as_text[1].endswith(f"({model_name})")


def load_scene_file(path):
    """A scene TOML file: ``[scene]`` starting from a built-in ``base`` scene and
    overriding its model, duration, outputs, resolution, dissipation or initial
    snapshot.  Returns (Scene, particles or None)."""
    import tomllib

    from lagrange2c.simulate.scenes import get

    path = Path(path)

    def fail_at(key):
        return lambda problem: SpecError(problem, file=str(path),
                                         key=f"[scene] {key}" if key else None)

    data = read_input(path, "scene", fail_at(""))
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, ValueError) as exc:  # ValueError:
        # an integer literal beyond Python's digit limit
        raise fail_at("")(f"invalid TOML: {exc}") from None
    table = doc.get("scene")
    if not isinstance(table, dict) or set(doc) - {"scene"}:
        raise fail_at("")("a scene file has exactly one table, [scene]")
    unknown = set(table) - set(SCENE_KEYS)
    if unknown:
        raise fail_at("")(f"unknown key(s) {', '.join(sorted(unknown))} in [scene]; "
                          f"allowed: {', '.join(sorted(SCENE_KEYS))}")
    for key, kind in SCENE_KEYS.items():
        value = table.get(key)
        if kind in (str, dict) and value is not None and not isinstance(value, kind):
            word = "a string" if kind is str else "a table"
            raise fail_at(key)(f"must be {word}, got {_kind(value)} {show(value)}")
    if "base" not in table:
        raise fail_at("base")("missing (a built-in scene: see `lagrange2c scenes`)")
    try:
        scene = get(table["base"])
    except SpecError as exc:
        raise fail_at("base")(exc.problem) from None
    changes = {}
    if "model" in table:
        model_path = path.parent / table["model"]
        text = read_input(model_path, "model", lambda p: fail_at("model")(f"{model_path}: {p}"))
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise fail_at("model")(f"{model_path}: not UTF-8 text") from None
        from lagrange2c.front.spec import loads_spec

        changes["model"] = model = loads_spec(text, source=str(model_path))  # spec errors now
        changes.update(_model_override(scene, model, model_path))
    if "t_end" in table:
        changes["t_end"] = float(number(table["t_end"], fail_at("t_end"), low=0, above=True))
    if "courant" in table:
        changes["courant"] = float(number(table["courant"], fail_at("courant"), low=0,
                                          high=1, above=True))
    if "n_outputs" in table:
        changes["n_outputs"] = number(table["n_outputs"], fail_at("n_outputs"), low=1,
                                      high=MAX_OUTPUTS, integer=True)
    if "dissipation" in table:
        dissipation_from(table["dissipation"], where=f"{path}: [scene.dissipation]")
        changes["dissipation"] = table["dissipation"]
    if "snapshot" in table:
        from lagrange2c.simulate.snapshots import snapshot_initial

        ic_path = path.parent / table["snapshot"]
        changes["initial"] = snapshot_initial(ic_path, fail_at("snapshot"))
        # the file fixes the particles; `--particles` means nothing then
        changes["particles"], changes["min_particles"] = f"ignored: the particles of {ic_path}", 1
        name = changes["model"].name if "model" in changes else scene.model_spec().name
        if not _written_for(ic_path, name) and "exact_invalid" not in changes:
            changes["exact_invalid"] = (f"the initial conditions are {ic_path}, not a snapshot "
                                        f"of {scene.name}'s: its reference does not apply")
    particles = table.get("particles")
    if particles is not None:
        number(particles, fail_at("particles"), low=1, integer=True)
    return dataclasses.replace(scene, **changes), particles
