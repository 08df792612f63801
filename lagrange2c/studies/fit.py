"""``lagrange2c fit FIT.toml``: calibrate run-time parameters and initial velocity modes
of a model against a target state by the discrete adjoint (docs/sensitivities.md).

The Python API:

    from lagrange2c.studies.fit import fit_file
    result = fit_file("examples/fit_sound_wave/fit_sound_wave.toml", out="fit-out")   # or out=None

``prepare(load_fit(path))`` gives the ``Calibration`` alone.  Every check that needs
no compilation (the model's parameters, its smoothing, the state and target files,
their particle counts) runs before any model is compiled, and nothing is written
until the fit has finished: a bad input is one ``FitError`` (exit 2 in the CLI).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, replace

import numpy as np

from lagrange2c.differentiate.calibrate import METHOD_KEYS, Calibration, fit
from lagrange2c.differentiate.checkpoint import Checkpointing
from lagrange2c.differentiate.fitspec import AXES, FitError, FitSpec, load_fit
from lagrange2c.differentiate.trajectory import Leapfrog
from lagrange2c.errors import Lagrange2cError, NotSupportedError
from lagrange2c.fileio import check_output_path, open_input, write_files_atomically

_HDF5 = b"\x89HDF\r\n\x1a\n"


@dataclass
class Prepared:
    problem: Calibration
    start: np.ndarray
    bounds: list
    dt: float
    model: str
    unknowns: list  # fitspec.Unknown in the order of p: parameters, then velocity modes


def _error(fs: FitSpec, key: str):
    return lambda problem: FitError(problem, file=fs.source, key=key)


def _read_state(fs: FitSpec, path, key: str) -> dict:
    """A snapshot (HDF5, as `lagrange2c run` writes) or an .npz of arrays."""
    from lagrange2c.run.statefile import read_npz
    from lagrange2c.simulate.snapshots import read_snapshot

    fail = _error(fs, key)
    with open_input(path, os.path.basename(path), fail) as fh:
        if fh.read(len(_HDF5)) == _HDF5:
            hdf5 = True
        else:
            fh.seek(0)
            hdf5, arrays = False, read_npz(fh, fail)
    if hdf5:
        return read_snapshot(path, fail)
    for k in ("x", "v"):  # (N,) in 1D, as `lagrange2c eval` reads them
        if k in arrays and arrays[k].ndim == 1:
            arrays[k] = arrays[k][:, None]
    if "t" in arrays:
        if arrays["t"].shape not in ((), (1,)):
            raise fail(f"array 't' has shape {arrays['t'].shape}, not one number")
        arrays["t"] = float(arrays["t"].ravel()[0])
    return arrays


def _model_spec(fs: FitSpec):
    """(ModelSpec, its scene or None)."""
    if fs.spec is not None:
        from lagrange2c.api import check_spec_path
        from lagrange2c.front.spec import load_spec

        check_spec_path(fs.spec)
        return load_spec(fs.spec), None
    from lagrange2c.simulate.scenes import get

    try:
        scene = get(fs.scene)
    except Lagrange2cError as exc:
        raise FitError(str(exc), file=fs.source, key="[model] scene") from None
    if scene.dissipation:
        raise FitError(f"scene {fs.scene!r} has dissipation ({', '.join(scene.dissipation)}), which "
                       "fit files do not cover yet (they drive the fixed-h leapfrog; use "
                       "calibrate.ProfileCalibration, as examples/calibrate_sod.py does)",
                       file=fs.source, key="[model] scene")
    return scene.model_spec(), scene


def _check_parameters(fs: FitSpec, spec):
    names = [n for n, _ in spec.parameters]
    for k, u in enumerate(fs.unknowns):
        if u.parameter is not None and u.parameter not in names:
            raise FitError(f"{u.parameter!r} is not a parameter of model {spec.name}, so it cannot be "
                           f"a sensitivity (parameters: {', '.join(names) or 'none'})",
                           file=fs.source, key=f"[[unknown]] {k + 1} parameter")
    if spec.smoothing.mode != "fixed":
        raise FitError(f"model {spec.name} has {spec.smoothing.mode} h; the fit's leapfrog run "
                       "has fixed h", file=fs.source, key="[model]")


def _states(fs: FitSpec, spec, scene):
    """(initial state, target state), their sizes and arrays checked."""
    d = spec.dimension
    if fs.initial is not None:
        start = _read_state(fs, fs.initial, "[initial] file")
    else:
        start = scene.initial(fs.particles or scene.default_n)
    target = _read_state(fs, fs.target, "[target] file")
    need = {"[initial] file": (start, ("x", "v", "m", "h") + spec.fields),
            "[target] file": (target, tuple(f for f in fs.fields))}
    for key, (state, names) in need.items():
        missing = [n for n in names if n not in state]
        if missing:
            raise FitError(f"no array {', '.join(missing)}", file=fs.source, key=key)
    n = len(start["m"])
    for key, (state, names) in need.items():
        for name in names:
            a = np.asarray(state[name], dtype=float)
            shape = (n, d) if name in ("x", "v") else (n,)
            if a.shape != shape:
                raise FitError(f"{name} has shape {a.shape}, but the initial state has {n} particles "
                               f"in {d}D: expected {shape}", file=fs.source, key=key)
            if not np.all(np.isfinite(a)):
                raise FitError(f"{name} is not finite everywhere", file=fs.source, key=key)
    return start, target


def _time_step(fs: FitSpec, target) -> float:
    if fs.dt is not None:
        return fs.dt
    t_end = fs.t_end if fs.t_end is not None else target.get("t")
    if not t_end or not np.isfinite(t_end) or t_end <= 0:
        raise FitError("give dt or t_end: the target file has no time after the start",
                       file=fs.source, key="[run]")
    return float(t_end) / fs.steps


def _modes(fs: FitSpec, spec, x0):
    d, modes = spec.dimension, []
    for k, u in enumerate(fs.unknowns):
        if u.velocity is None:
            continue
        key = f"[[unknown]] {k + 1}"
        if max(u.component, u.along) >= d:
            raise FitError(f"a {d}D model has only {', '.join(AXES[:d])}", file=fs.source, key=key)
        wavelength = u.wavelength
        if wavelength is None:
            if spec.box is None:
                raise FitError("give wavelength: the model has no [box]", file=fs.source, key=key)
            wavelength = spec.box.size[u.along]
        shape = np.sin if u.velocity == "sin" else np.cos
        mode = np.zeros_like(x0)
        mode[:, u.component] = shape(2 * np.pi * x0[:, u.along] / wavelength)
        modes.append(mode)
    return np.array(modes).reshape(len(modes), *x0.shape)


def prepare(fs: FitSpec, build_options=None) -> Prepared:
    """The ``Calibration`` of a checked fit file: the model with the fitted parameters
    made run-time parameters and sensitivities, compiled, and the states read."""
    from lagrange2c import api
    from lagrange2c.run.jit import BuildOptions

    spec, scene = _model_spec(fs)
    _check_parameters(fs, spec)
    start, target = _states(fs, spec, scene)
    dt = _time_step(fs, target)
    x0 = np.asarray(start["x"], dtype=float)
    fields = {f: np.asarray(start[f], dtype=float) for f in spec.fields}
    modes = _modes(fs, spec, x0)
    names = fs.parameters
    runtime = tuple(n for n, _ in spec.parameters if n in set(names) | set(spec.runtime_parameters))
    options = build_options or BuildOptions()
    plain = api.Model(replace(spec, runtime_parameters=runtime, sensitivities=()), options)
    sensitive = api.Model(replace(spec, runtime_parameters=runtime, sensitivities=names), options) \
        if names else None
    adjoint = api.adjoint(sensitive or plain)
    for model in (plain, sensitive, adjoint):  # compile now: a parameter the model does not
        if model is not None:                   # depend on is a SensitivityError here
            model.compiled
    run = Leapfrog(plain, None, adjoint, np.asarray(start["m"], dtype=float),
                   np.asarray(start["h"], dtype=float), dt, sensitive=sensitive, fields=fields)
    period = None
    if spec.box is not None:
        period = np.array([s if p else 0.0 for s, p in zip(spec.box.size, spec.box.periodic)])
    checkpoint = None if fs.checkpoint == "all" else Checkpointing(
        run, fs.checkpoint, snapshots=fs.snapshots, interval=fs.interval)
    order = [u for u in fs.unknowns if u.parameter] + [u for u in fs.unknowns if u.velocity]
    problem = Calibration(
        run, names, x0, np.asarray(start["v"], dtype=float), modes, fs.steps,
        np.asarray(target.get("x", x0), dtype=float), np.asarray(target.get("v", x0), dtype=float),
        fields=fs.fields, target_rho=np.asarray(target["rho"], dtype=float) if "rho" in fs.fields else None,
        period=period, checkpoint=checkpoint)
    return Prepared(problem, np.array([u.start for u in order]), [u.bounds for u in order], dt, spec.name,
                    order)


def _plot(result, title) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    runs, values = zip(*result["history"])
    ax.semilogy(runs, np.minimum.accumulate(values), label=f"{result['method']} ({result['wall_s']:.2f} s)")
    ax.set_xlabel("forward runs")
    ax.set_ylabel("best misfit so far")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()


def run_fit(fs: FitSpec, out=None, method=None, plot=None, build_options=None) -> dict:
    """Fit; returns the result dict (also out/fit.json, and out/fit.png with ``plot``).
    ``method``/``plot`` override the fit file's."""
    if out is not None:
        check_output_path(out, directory=True)
    method = method or fs.method
    if method not in METHOD_KEYS:
        raise FitError(f"method must be one of {', '.join(METHOD_KEYS)}, got {method[:60]!r}")
    try:  # (before anything is compiled or written)
        import scipy.optimize  # noqa: F401
    except ImportError:
        raise NotSupportedError("lagrange2c fit needs SciPy's optimisers, which are not installed: "
                                "pip install 'lagrange2c[fit]'") from None
    ready = prepare(fs, build_options)
    order = ready.unknowns
    problem = ready.problem
    misfit_start = problem.misfit(ready.start)
    r = fit(problem, ready.start, method, bounds=ready.bounds, maxiter=fs.max_iterations)
    result = {
        "fit_file": fs.source, "model": ready.model, "method": method,
        "values": {u.label: float(v) for u, v in zip(order, r["p"])},
        "start": {u.label: u.start for u in order}, "bounds": {u.label: list(u.bounds) for u in order},
        "misfit": r["misfit"], "misfit_start": misfit_start, "fields": list(fs.fields),
        "forward_runs": r["forward_runs"], "adjoint_runs": r["adjoint_runs"], "wall_s": r["wall_s"],
        "success": r["success"], "message": r["message"], "particles": len(problem.x0),
        "steps": fs.steps, "dt": ready.dt, "checkpoint": fs.checkpoint,
        "history": [[int(k), float(v)] for k, v in r["history"]]}
    if out is not None:
        files = {"fit.json": json.dumps(result, indent=1) + "\n"}
        if fs.plot if plot is None else plot:
            files["fit.png"] = _plot(result, f"{ready.model}: {', '.join(result['values'])}")
        result["files"] = [str(p) for p in write_files_atomically(out, files)]
    return result


def fit_file(path, out=None, method=None, plot=None, build_options=None) -> dict:
    """Read, check and run the fit file at ``path`` (see :func:`run_fit`)."""
    return run_fit(load_fit(path), out, method=method, plot=plot, build_options=build_options)
