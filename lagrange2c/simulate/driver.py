"""Running scenes: the model with its integrator, initial conditions, snapshots,
the error against the exact solution, summary.json and a plot.

The step loop is C (``NAME_advance``); Python only runs between chunks of steps,
to write snapshots and draw the progress bar.  What a run reports knows its own
meaning: an exact solution outside its validity (time, model, initial conditions)
is no comparison, and an energy or momentum that the model does not conserve is
said to be so, with the reason.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from lagrange2c.errors import EvaluationError, OutputError, ParameterError, SpecError
from lagrange2c.fileio import output_directory, write_atomically
from lagrange2c.run.runtime import DEFAULT_THREADS, Integrator, particle_state
from lagrange2c.simulate import rundir
from lagrange2c.simulate.feedback import Feedback
from lagrange2c.simulate.scene_inputs import check_memory, check_run, dissipation_from, load_scene_file  # noqa: F401
from lagrange2c.simulate.scenemodel import SceneModel, facts_of, heat_field_of
from lagrange2c.simulate.snapshot_layout import layout_of

# (no SymPy here: a warm run of a built-in scene takes its model, and what it needs of
# the spec, from the model cache (scenemodel.py); the functions that parse import it)

CHUNK_STEPS = 25  # steps per call into C between progress updates


def with_integrator(model, config=None, where="--dissipation"):
    """The model with the leapfrog integrator and time step for an embedding host
    (`emit --integrator`), its dissipation from a scene-style table of numbers."""
    from lagrange2c.api import Model
    from lagrange2c.ir.model import Simulation

    diss = dissipation_from(config or {}, where=where)
    sim = Simulation(dissipation=diss, heat_field=heat_field_of(model.spec, diss))
    return Model(dataclasses.replace(model.spec, simulation=sim), model.build_options)


def scene_model(scene, state, build_options=None) -> SceneModel:
    """The scene's model with what running it needs (integrator, dissipation, walls):
    a :class:`SceneModel`, which has the attributes of an ``api.Model`` and takes a
    built-in scene's from the model cache on a warm run, without SymPy."""
    from lagrange2c.run.jit import BuildOptions

    # walls only where a particle is fixed: every snapshot has the mask, and a restart of
    # a scene without walls must run the model the interrupted run ran (not recompile)
    walls = bool(np.any(state.get("fixed", False)))
    return SceneModel(scene, walls, build_options or BuildOptions())


def _snapshot(integ):
    snap = integ.state()
    snap["fixed"] = snap.get("fixed", np.zeros(len(snap["m"]))) != 0
    # the clock too: a restart from this snapshot takes the steps this run would take
    snap["steps"], snap["dt_estimate"] = int(integ.steps), float(integ.clock.dt_estimate)
    return snap


def _start(state, eqs, t_end, fail):
    """(t, steps, dt_estimate) a run from ``state`` starts at (those of the snapshot a
    restart reads, else zeros), with the keys that are no input to the model removed
    from ``state``: a snapshot's outputs (rho, pressure, drho_dt...) are recomputed."""
    clock = tuple(state.pop(k, 0) for k in ("t", "steps", "dt_estimate"))
    if not 0 <= float(clock[0]) < t_end:
        raise fail(f"the initial state is at t = {float(clock[0]):.6g}, not in [0, t_end = "
                   f"{t_end:.6g}): raise t_end to continue it")
    derived = {a.name for a in eqs.arrays if a.role not in ("input", "inout")} | {"a"}
    for key in derived & set(state) - {"fixed"}:
        del state[key]
    return float(clock[0]), int(clock[1]), float(clock[2])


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


def conservation(spec, state):
    """{"energy": {...}, "momentum": {...}}: whether the model (a parsed spec with its
    simulation) conserves each (then its change is the scheme's error) and, where
    not, why (then it is physics)."""
    return conservation_of(facts_of(spec), state)


def conservation_of(facts, state):
    """``conservation`` from a model's RunFacts (no SymPy: on a warm run they are cached)."""
    energy = {"conserved": True}
    if facts.dissipative and facts.heat_field is None:
        energy = {"conserved": False,
                  "reason": "the dissipation's heat goes into no particle field (the "
                            "model's u has none): the change is mostly energy dissipated"}
    reasons = []
    if np.asarray(state.get("fixed", False)).any():
        reasons.append("the walls (fixed particles) push on the fluid")
    if facts.external:
        reasons.append(f"the Lagrangian depends on {', '.join(facts.external)} (an external "
                       "potential or frame)")
    momentum = {"conserved": not reasons}
    if reasons:
        momentum["reason"] = "; ".join(reasons)
    return {"energy": energy, "momentum": momentum}


def _check_out(out, scene, overwrite, fail):
    """The previous run's files in ``out`` to replace (refused unless ``overwrite``);
    a file of the user's that this run would replace is refused always."""
    previous = rundir.previous_run(out)
    theirs = rundir.foreign(out, rundir.run_files(scene.name, scene.n_outputs), previous)
    if theirs:
        raise fail(f"{Path(out) / theirs[0]} exists and is not a lagrange2c run's; choose "
                   "another output directory")
    if previous and not overwrite:
        raise fail(f"{out} holds a previous run ({rundir.describe(previous)}); overwrite it "
                   "(--overwrite: removes only those files) or choose another output directory")
    return previous


def _reference(scene, t_end):
    """{"valid": bool, "reason": ...} of the scene's exact solution / reference."""
    if scene.exact is None and not scene.reference_in_diagnostics:
        return {"valid": False, "reason": f"{scene.name} has no exact solution"}
    problem = scene.reference_problem(t_end)
    return {"valid": True} if problem is None else {"valid": False, "reason": problem}


def _diagnostics(scene, snaps, reference, per_snapshot=True):
    """The scene's diagnostics, and (``per_snapshot``, for the plot) the same against t
    where they are numbers of the final state only: up to 50 evaluations on the
    snapshots so far."""
    if scene.diagnostics is None or (scene.reference_in_diagnostics and not reference["valid"]):
        return None, None
    final = scene.diagnostics(snaps)
    if "t" in final or not per_snapshot:  # already a time series, or no plot
        return final, final
    picks = sorted(set(np.linspace(0, len(snaps) - 1, min(len(snaps), 50)).round().astype(int)))
    rows = [scene.diagnostics(snaps[:k + 1]) for k in picks]
    series = {"t": [float(snaps[k]["t"]) for k in picks]}
    for key, value in final.items():
        if isinstance(value, (int, float)):
            series[key] = [float(r.get(key, np.nan)) for r in rows]
    return final, series


def run_scene(scene, n=None, out=None, threads=DEFAULT_THREADS, progress=None, courant=None,
              dt_fixed=0.0, t_end=None, write_files=True, build_options=None, h_tolerance=None,
              feedback=None, overwrite=False, device="cpu", integrator=None, parameters=None,
              block_steps=None, block_sync_outputs=True, block_pair_limiter=None):
    """Run a scene; returns the summary dict (also written to out/summary.json).

    From a snapshot the tool wrote (the scene's ``initial`` returns its t and clock)
    the run is a restart: it takes the steps the interrupted run would have taken,
    the same to round-off where ``h_tolerance`` is tight (1e-14; the default 1e-10
    lets a re-solved h differ by that much).

    ``feedback`` (a :class:`~lagrange2c.simulate.feedback.Feedback`): stage lines and a
    progress bar; None prints nothing (``progress=True``: the bar only).  ``out`` must
    not hold a previous run's files unless ``overwrite`` (then only those are removed,
    once the model has compiled).  ``device="cuda"``: the same run on a GPU
    (run.cuda.on_device, docs/cuda.md), the state kept there between snapshots.
    ``integrator``: a class with Integrator's interface to use instead (the distributed
    one, lagrange2c.parallel).  ``parameters``: {name: value} of run-time parameters
    of the scene's model, set on the compiled model (a ParameterError before anything
    is compiled or written for a name it does not have).  ``block_steps``: individual
    time steps in that many power-of-two bins below the largest (simulate/blocksteps.py;
    None: one global step); each output time a full sync point unless
    ``block_sync_outputs=False``: then the cycles run through the output times (each
    snapshot the state drifted and predicted to its time, SWIFT's; docs/block_steps.md);
    ``block_pair_limiter``: the neighbour limiter over the pairs themselves instead of the
    levels' blocks of cells (None: blocksteps.LIMITER_PAIRS; docs/block_steps.md, session 15)."""
    def fail(problem):
        return SpecError(problem, key=f"scene {scene.name}")

    say = feedback or Feedback(enabled=False)
    n, t_end = check_run(scene, scene.default_n if n is None else n,
                         scene.t_end if t_end is None else t_end, fail, courant)
    if block_steps is not None:  # (the cycles land on t_end, the run's horizon)
        from lagrange2c.simulate.blocksteps import block_integrator

        integrator = block_integrator(block_steps, integrator, device, fail, horizon=t_end,
                                      sync_outputs=block_sync_outputs, limiter_pairs=block_pair_limiter)
    out = Path(out or f"lagrange2c-run/{scene.name}")
    previous = _check_out(out, scene, overwrite, lambda p: OutputError(p)) if write_files else []
    with say.stage("initial conditions"):
        state = scene.initial(n)
    check_memory(len(state["m"]), scene.dimension, scene.n_outputs, fail)  # the actual count
    model = scene_model(scene, state, build_options)
    parameters = check_parameters(model, parameters or {})
    with say.stage(f"deriving the equations of {model.name} (from the model cache if derived before)"):
        eqs = model.interface  # (the cached model: no derivation on a warm run)
    with say.stage("emitting and compiling the C"):
        compiled = model.compiled
    compiled.set_parameters(**parameters)
    t0, steps0, dt0 = _start(state, eqs, t_end, fail)
    fields = {k: np.asarray(v, dtype=float) for k, v in state.items() if k not in ("x", "v", "m", "h")}
    if "alpha" in {a.name for a in eqs.arrays} and "alpha" not in fields:
        # the switch starts at alpha_max: the first steps of a scene are often its roughest
        fields["alpha"] = np.full(len(state["m"]), float(parameters.get("switch_alpha_max",
                                                                        model.facts.switch_alpha_max)))
    cols = particle_state(eqs, state["x"], state["v"], state["m"], state["h"],
                          {k: v for k, v in fields.items() if k in {a.name for a in eqs.arrays}})
    integ = (integrator or Integrator)(compiled, cols, threads=threads, h_tolerance=h_tolerance,
                       courant=courant or scene.courant,
                       dt_fixed=dt_fixed, dt_min=1e-12 * t_end)
    integ.clock.t, integ.clock.steps, integ.clock.dt_estimate = t0, steps0, dt0
    if device == "cuda":
        from lagrange2c.run.cuda import on_device

        integ = on_device(integ)
    elif device != "cpu":
        raise fail(f"device must be 'cpu' or 'cuda', got {str(device)[:40]!r}")
    layout = layout_of(*with_values(model.spec, parameters)) if parameters else model.facts.layout
    # the scene's output times; a restart writes those after its start, numbered as the
    # run it continues numbered them (its first snapshot repeats the one it read)
    grid = np.linspace(0, t_end, scene.n_outputs + 1)
    first = int(np.searchsorted(grid, t0 * (1 + 1e-12), side="right")) - 1
    times = np.concatenate([[t0], grid[first + 1:]])
    say.say(f"  running: N = {len(state['m'])}, t = {t0:.4g} to {t_end:.4g}, "
            f"{len(times) - 1} snapshot interval(s)")
    bar = (say.progress(t0, t_end, len(state["m"]), steps0) if feedback is not None else
           Feedback(enabled=bool(progress), stream=sys.stderr).progress(t0, t_end, len(state["m"]),
                                                                         steps0))
    wall0 = time.perf_counter()
    try:
        integ.advance(t0)  # initial accelerations (no step: t is already t0)
    except EvaluationError as exc:
        raise EvaluationError(f"scene {scene.name}: the initial state is not valid: {exc}") \
            from None
    if write_files:  # (only now: an initial state that fails leaves no run directory)
        rundir.clear(out, previous)
        output_directory(out)
    snaps = [_snapshot(integ)]
    e0, p0 = float(snaps[0]["total_energy"]), np.array(snaps[0]["total_momentum"])
    failure = None
    written = []

    def save(snap, k):
        if write_files:
            from lagrange2c.simulate.snapshots import write_snapshot
            write_snapshot(out / rundir.snapshot_name(k), snap, layout)
            written.append(rundir.snapshot_name(k))

    try:
        save(snaps[0], first)
        for k, t_out in enumerate(times[1:], start=first + 1):
            while integ.t < t_out:
                integ.advance(t_out, CHUNK_STEPS)
                bar.update(integ.t, integ.steps, integ.evaluations if block_steps is not None else None)
            snaps.append(_snapshot(integ))
            save(snaps[-1], k)
    except (EvaluationError, OutputError) as exc:
        failure = exc
    bar.close()
    wall = time.perf_counter() - wall0
    final = snaps[-1]
    reference = _reference(scene, float(final["t"]))
    changed = sorted(set(parameters) & set(dict(model.spec.parameters))) if parameters else []
    if changed and reference["valid"]:
        reference = {"valid": False, "reason": f"--set changed [parameters] {', '.join(changed)}: "
                     "the scene's exact solution is for the spec's values"}
    summary = {
        "scene": scene.name, "n": int(len(state["m"])), "steps": int(integ.steps),
        "t_end": float(final["t"]), "wall_seconds": wall,
        "errors": _l1(final, scene.exact(final)) if scene.exact and reference["valid"] else {},
        "exact": reference,
        "energy_rel_error": float(abs(final["total_energy"] - e0) / max(abs(e0), 1e-300)),
        "momentum_abs_error": float(np.abs(np.array(final["total_momentum"]) - p0).max()),
        "conservation": conservation_of(model.facts, state),
        "particle_steps_per_second": float(integ.steps * len(state["m"]) / wall) if wall else 0.0,
    }
    if compiled.parameters:
        summary["runtime_parameters"] = compiled.parameters
    if block_steps is not None:
        summary["block_steps"] = integ.stats()
    diagnostics, series = _diagnostics(scene, snaps, reference, per_snapshot=write_files)
    if diagnostics is not None:
        summary["diagnostics"] = diagnostics
    elif scene.diagnostics is not None:
        summary["diagnostics_skipped"] = reference["reason"]
    warnings = list(scene.warnings) + initial_warnings(state)
    if warnings:
        summary["warnings"] = warnings
    if failure:
        summary["failed"] = str(failure)
        count = len(snaps) - isinstance(failure, OutputError)  # the last one was not
        summary["last_good_snapshot"] = (rundir.snapshot_name(first + count - 1)
                                         if count else None)
    if write_files:
        _write_outputs(scene, out, summary, final, series, written, failure, reference, say)
    summary["_snapshots"] = snaps
    summary["_out"] = str(out)
    return summary


def check_parameters(model, parameters):
    """``parameters`` ({name: value}) if every name is a run-time parameter of the
    scene's model, else a ParameterError naming the first that is not."""
    if not parameters:  # (a warm run reads no spec: see scenemodel)
        return {}
    names = [n for n, _ in model.spec.runtime_values()]
    for name in parameters:
        if name not in names:
            have = f"its run-time parameters are {', '.join(names)}" if names else \
                "it has none ([codegen] runtime_parameters of its spec, runtime_parameters of " \
                "its dissipation)"
            raise ParameterError(f"--set {str(name)[:60]}: the model {model.name} has no run-time "
                                 f"parameter of that name: {have}")
    return dict(parameters)


def with_values(spec, parameters):
    """(spec, dissipation) with the run-time parameters' values of ``parameters``: what
    the snapshots' metadata reports (the C keeps the spec's values as its defaults)."""
    diss = spec.simulation.dissipation if spec.simulation is not None else None
    values = tuple((n, parameters.get(n, v)) for n, v in spec.parameters)
    if diss is not None:
        diss = dataclasses.replace(diss, **{n: v for n, v in parameters.items() if n in diss.runtime})
    return dataclasses.replace(spec, parameters=values), diss


def _write_outputs(scene, out, summary, final, series, written, failure, reference, say):
    """summary.json (with the list of the run's files, which is how a later run knows
    them) and the plots; an OutputError for a run whose snapshots failed to write."""
    plots = []
    if not isinstance(failure, OutputError):
        with say.stage("plotting"):
            if scene.plot:
                scene.plot(final, str(out / f"{scene.name}.png"), valid=reference["valid"])
                plots.append(f"{scene.name}.png")
            if series and len(series["t"]) > 1:
                from lagrange2c.simulate.scenes._util import plot_series

                if plot_series(scene.name, series, str(out / f"{scene.name}_diagnostics.png")):
                    plots.append(f"{scene.name}_diagnostics.png")
    summary["files"] = written + plots + [rundir.SUMMARY]
    text = json.dumps(summary, indent=2, default=float) + "\n"
    try:
        write_atomically(out / rundir.SUMMARY, lambda fh: fh.write(text.encode()))
    except OutputError as exc:
        if not isinstance(failure, OutputError):
            raise
        raise OutputError(f"{failure} (and no summary.json: {exc})") from None
    if isinstance(failure, OutputError):  # a run without its outputs is not a result
        raise OutputError(f"{failure}; the failure is recorded in {out}/summary.json")
