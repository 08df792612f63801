"""Running scenes: the model with its integrator, initial conditions, snapshots,
the error against the exact solution, summary.json and a plot.

The step loop is C (``NAME_advance``); Python only runs between chunks of steps,
to write snapshots and draw the progress bar.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import sympy as sp

from .api import Model, loads
from .errors import EvaluationError, SpecError
from .ir import Dissipation, Simulation
from .runtime import Integrator, particle_state

CHUNK_STEPS = 25  # steps per call into C between progress updates


def dissipation_from(config, where="[scene.dissipation]"):
    """Dissipation settings from a scene's dict (None if it asks for none)."""
    if not config:
        return None
    allowed = {"viscosity", "conductivity", "switch"}
    unknown = set(config) - allowed
    if unknown:
        raise SpecError(f"unknown dissipation term(s) {', '.join(sorted(unknown))}; "
                        f"use {', '.join(sorted(allowed))}", key=where)
    num = lambda v: sp.nsimplify(v)  # noqa: E731  (exact, like spec parameters)
    visc = config.get("viscosity")
    cond = config.get("conductivity")
    switch = config.get("switch")
    kw = {}
    if visc:
        kw["viscosity_alpha"] = num(visc.get("alpha", 1.0))
        kw["viscosity_beta"] = num(visc.get("beta", 2.0))
    if cond:
        kw["conductivity_alpha"] = num(cond.get("alpha", 1.0))
    if switch:
        if not visc:
            raise SpecError("a viscosity switch needs a viscosity", key=where)
        if switch.get("kind", "morris_monaghan") != "morris_monaghan":
            raise SpecError(f"unknown switch {switch.get('kind')!r}; available: morris_monaghan",
                            key=where)
        kw["switch_alpha_min"] = num(switch.get("alpha_min", 0.1))
        kw["switch_alpha_max"] = num(switch.get("alpha_max", kw["viscosity_alpha"]))
    return Dissipation(**kw)


def heat_field_of(spec, diss):
    """The per-particle field that absorbs dissipated heat: the one field u depends
    on (e.g. the entropy A), or None (then u is a function of rho alone)."""
    if diss is None or not spec.fields:
        return None
    u = spec.definition("u")
    heat_fields = [f for f in spec.fields if u is not None and u.has(sp.Symbol(f, real=True))]
    return heat_fields[0] if len(heat_fields) == 1 else None


def scene_model(scene, state, build_options=None):
    """The scene's model with what running it needs (integrator, dissipation, walls)."""
    spec = loads(scene.model_toml, source=f"<scene {scene.name}>").spec
    diss = dissipation_from(scene.dissipation)
    sim = Simulation(dissipation=diss, walls="fixed" in state, heat_field=heat_field_of(spec, diss))
    from .jit import BuildOptions

    return Model(dataclasses.replace(spec, simulation=sim), build_options or BuildOptions())


class Progress:
    """A one-line progress bar on a terminal; silent otherwise."""

    def __init__(self, t_end, n, stream=sys.stderr, enabled=None):
        self.t_end, self.n, self.stream = t_end, n, stream
        self.enabled = stream.isatty() if enabled is None else enabled
        self.start = time.perf_counter()

    def update(self, t, steps):
        if not self.enabled:
            return
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        elapsed = time.perf_counter() - self.start
        rate = steps * self.n / elapsed if elapsed > 0 else 0.0
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r[{bar:<30s}] {100 * frac:5.1f}%  step {steps}  t = {t:.4g}"
                          f"  {rate:.3g} particle-steps/s ")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")


def _snapshot(integ):
    snap = integ.state()
    snap["fixed"] = snap.get("fixed", np.zeros(len(snap["m"]))) != 0
    return snap


def _l1(snap, exact):
    """Mean |SPH - exact| of each field the exact solution gives (moving particles only)."""
    errors = {}
    mask = ~snap["fixed"]
    d = snap["x"].shape[1]
    for key, ref in exact.items():
        if key == "mask":
            continue
        if key in snap:
            val = snap[key]
        elif key[0] == "v" and key[1:] in "xyz"[:d]:
            val = snap["v"][:, "xyz".index(key[1:])]
        elif key == "speed":
            val = np.linalg.norm(snap["v"], axis=1)
        else:
            continue
        use = mask & exact.get("mask", np.ones(len(mask), bool))
        errors[f"{key}_l1"] = float(np.mean(np.abs(np.asarray(val)[use] - np.asarray(ref)[use])))
    return errors


def initial_warnings(state):
    """Problems of an initial state that the equations will not fix by themselves."""
    out = []
    x = np.asarray(state["x"])
    _, first, counts = np.unique(x, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        k = int(first[np.argmax(counts > 1)])
        out.append(f"{int((counts > 1).sum())} position(s) hold more than one particle "
                   f"(first: particle {k}): the pair force vanishes at r = 0, so such "
                   "particles never separate")
    return out


def run_scene(scene, n=None, out=None, threads=0, progress=None, courant=None, dt_fixed=0.0,
              t_end=None, write_files=True, build_options=None):
    """Run a scene; returns the summary dict (also written to out/summary.json)."""
    n = n or scene.default_n
    t_end = scene.t_end if t_end is None else t_end
    state = scene.initial(n)
    model = scene_model(scene, state, build_options)
    fields = {k: np.asarray(v, dtype=float) for k, v in state.items() if k not in ("x", "v", "m", "h")}
    compiled = model.compiled
    eqs = model.equations
    if "alpha" in {a.name for a in eqs.arrays} and "alpha" not in fields:
        # the switch starts at alpha_max: the first steps of a scene are often its roughest
        fields["alpha"] = np.full(len(state["m"]), float(model.spec.simulation.dissipation
                                                        .switch_alpha_max))
    cols = particle_state(eqs, state["x"], state["v"], state["m"], state["h"],
                          {k: v for k, v in fields.items() if k in {a.name for a in eqs.arrays}})
    integ = Integrator(compiled, cols, threads=threads, courant=courant or scene.courant,
                       dt_fixed=dt_fixed, dt_min=1e-12 * t_end)
    out = Path(out or f"lagrange2c-run/{scene.name}")
    if write_files:
        out.mkdir(parents=True, exist_ok=True)
    box = model.spec.box.size if model.spec.box else None
    bar = Progress(t_end, len(state["m"]), enabled=progress)
    times = np.linspace(0, t_end, scene.n_outputs + 1)
    wall0 = time.perf_counter()
    try:
        integ.advance(0.0)  # initial accelerations
    except EvaluationError as exc:
        raise EvaluationError(f"scene {scene.name}: the initial state is not valid: {exc}") \
            from None
    snaps = [_snapshot(integ)]
    e0, p0 = float(snaps[0]["total_energy"]), np.array(snaps[0]["total_momentum"])
    failure = None
    extra = tuple(f for f in model.spec.fields) + ("drho_dt",)

    def save(snap, k):
        if write_files:
            from .snapshots import write_snapshot
            write_snapshot(out / f"snapshot_{k:04d}.hdf5", snap, box, extra)

    save(snaps[0], 0)
    try:
        for k, t_out in enumerate(times[1:], start=1):
            while integ.t < t_out:
                integ.advance(t_out, CHUNK_STEPS)
                bar.update(integ.t, integ.steps)
            snaps.append(_snapshot(integ))
            save(snaps[-1], k)
    except EvaluationError as exc:
        failure = str(exc)
    bar.close()
    wall = time.perf_counter() - wall0
    final = snaps[-1]
    summary = {
        "scene": scene.name, "n": int(len(state["m"])), "steps": int(integ.steps),
        "t_end": float(final["t"]), "wall_seconds": wall,
        "errors": _l1(final, scene.exact(final)) if scene.exact else {},
        "energy_rel_error": float(abs(final["total_energy"] - e0) / max(abs(e0), 1e-300)),
        "momentum_abs_error": float(np.abs(np.array(final["total_momentum"]) - p0).max()),
        "particle_steps_per_second": float(integ.steps * len(state["m"]) / wall) if wall else 0.0,
    }
    if scene.diagnostics:
        summary["diagnostics"] = scene.diagnostics(snaps)
    warnings = initial_warnings(state)
    if warnings:
        summary["warnings"] = warnings
    if failure:
        summary["failed"] = failure
        summary["last_good_snapshot"] = f"snapshot_{len(snaps) - 1:04d}.hdf5"
    if write_files:
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
        if scene.plot:
            scene.plot(final, str(out / f"{scene.name}.png"))
    summary["_snapshots"] = snaps
    summary["_out"] = str(out)
    return summary


SCENE_KEYS = {"base", "model", "t_end", "n_outputs", "particles", "courant", "dissipation",
              "snapshot", "description"}


def load_scene_file(path):
    """A scene TOML file: ``[scene]`` starting from a built-in ``base`` scene and
    overriding its model, duration, outputs, resolution, dissipation or initial
    snapshot.  Returns (Scene, particles or None)."""
    import tomllib

    from .scenes import get
    from .snapshots import read_snapshot

    path = Path(path)
    where = dict(file=str(path))
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SpecError("no such scene file", **where) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SpecError(f"invalid TOML: {exc}", **where) from None
    table = doc.get("scene")
    if not isinstance(table, dict) or set(doc) - {"scene"}:
        raise SpecError("a scene file has exactly one table, [scene]", **where)
    unknown = set(table) - SCENE_KEYS
    if unknown:
        raise SpecError(f"unknown key(s) {', '.join(sorted(unknown))}; allowed: "
                        f"{', '.join(sorted(SCENE_KEYS))}", key="[scene]", **where)
    if "base" not in table:
        raise SpecError("missing 'base' (a built-in scene: see `lagrange2c scenes`)",
                        key="[scene] base", **where)
    try:
        scene = get(table["base"])
    except SpecError as exc:
        raise SpecError(exc.problem, key="[scene] base", **where) from None
    changes = {}
    if "model" in table:
        model_path = path.parent / table["model"]
        try:
            changes["model_toml"] = model_path.read_text()
        except OSError as exc:
            raise SpecError(f"cannot read model {model_path}: {exc.strerror}",
                            key="[scene] model", **where) from None
        loads(changes["model_toml"], source=str(model_path))  # report spec errors now
    for key, kind in (("t_end", float), ("n_outputs", int), ("courant", float)):
        if key in table:
            value = table[key]
            if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
                raise SpecError(f"must be a positive number, got {value!r}",
                                key=f"[scene] {key}", **where)
            changes[key] = kind(value)
    if "dissipation" in table:
        if not isinstance(table["dissipation"], dict):
            raise SpecError("must be a table", key="[scene] dissipation", **where)
        dissipation_from(table["dissipation"], where=f"{path}: [scene.dissipation]")
        changes["dissipation"] = table["dissipation"]
    if "snapshot" in table:
        snap_path = path.parent / table["snapshot"]
        if not snap_path.exists():
            raise SpecError(f"no such snapshot {snap_path}", key="[scene] snapshot", **where)

        def initial(n, snap_path=snap_path):
            snap = read_snapshot(snap_path)
            return {k: v for k, v in snap.items() if k not in ("t", "rho", "pressure", "u", "a")}
        changes["initial"] = initial
    particles = table.get("particles")
    if particles is not None and (not isinstance(particles, int) or particles < 1):
        raise SpecError(f"must be a positive integer, got {particles!r}",
                        key="[scene] particles", **where)
    return dataclasses.replace(scene, **changes), particles
