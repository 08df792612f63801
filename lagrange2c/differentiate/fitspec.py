"""The fit file of ``lagrange2c fit`` (docs/sensitivities.md, "Fit files"), read and
checked before anything is compiled or run.

Every problem is one ``FitError`` line naming the file and the key.  Nothing in the
file is evaluated: names are matched against fixed vocabularies and the model's
[parameters] (by the runner, lagrange2c.studies.fit), numbers are TOML numbers.

    [model]     spec = "model.toml" | scene = "sound_wave_1d"; particles (a scene's n)
    [initial]   file = "start.npz" | "snapshot_0000.hdf5"   (optional with a scene)
    [run]       steps; dt | t_end (neither: the target snapshot's time); checkpoint,
                snapshots, interval
    [[unknown]] parameter = "K" | velocity = "sin" | "cos" (component, along,
                wavelength); start; bounds = [low, high]; name (a label)
    [target]    file = "end.npz" | "snapshot_0001.hdf5"; fields = ["x", "v", "rho"]
    [method]    name = "lbfgsb-adjoint" | "lbfgsb-fd" | "nelder-mead"; max_iterations;
                plot
"""

from __future__ import annotations

import difflib
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from lagrange2c.differentiate.calibrate import FIELDS, METHOD_KEYS
from lagrange2c.differentiate.checkpoint import SCHEDULES
from lagrange2c.errors import SpecError
from lagrange2c.fileio import read_input

KEYS = {
    None: ("model", "initial", "run", "unknown", "target", "method"),
    "model": ("spec", "scene", "particles"),
    "initial": ("file",),
    "run": ("steps", "dt", "t_end", "checkpoint", "snapshots", "interval"),
    "unknown": ("parameter", "velocity", "component", "along", "wavelength", "start", "bounds", "name"),
    "target": ("file", "fields"),
    "method": ("name", "max_iterations", "plot"),
}
SHAPES = ("sin", "cos")
AXES = ("x", "y", "z")
MAX_STEPS = 1_000_000
MAX_UNKNOWNS = 64
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}\Z")


class FitError(SpecError):
    """A fit file that cannot be run: the file, the key and the problem on one line."""


@dataclass(frozen=True)
class Unknown:
    label: str
    start: float
    bounds: tuple[float, float]
    parameter: str | None = None  # a model parameter, made a run-time parameter and a sensitivity
    velocity: str | None = None  # or a velocity mode: c * shape(2 pi x_along / wavelength)
    component: int = 0
    along: int = 0
    wavelength: float | None = None  # None: the box side along `along`


@dataclass(frozen=True)
class FitSpec:
    source: str
    spec: Path | None
    scene: str | None
    particles: int | None
    initial: Path | None
    steps: int
    dt: float | None
    t_end: float | None
    checkpoint: str
    snapshots: int
    interval: int
    unknowns: tuple[Unknown, ...]
    target: Path
    fields: tuple[str, ...]
    method: str
    max_iterations: int
    plot: bool

    @property
    def parameters(self) -> tuple[str, ...]:
        return tuple(u.parameter for u in self.unknowns if u.parameter is not None)


def _kind(value):
    for cls, word in ((bool, "a boolean"), (int, "an integer"), (float, "a float"), (str, "a string"),
                      (list, "an array"), (dict, "a table")):
        if isinstance(value, cls):
            return word
    return type(value).__name__


def _show(value):
    return repr(value)[:60]


class _Reader:
    def __init__(self, source: str, base: Path):
        self.source, self.base = source, base

    def error(self, message, key=None):
        return FitError(message, file=self.source, key=key)

    def table(self, doc, name, required=False):
        if name not in doc:
            if required:
                raise self.error(f"missing table [{name}]")
            return {}
        t = doc[name]
        if not isinstance(t, dict):
            raise self.error(f"must be a table, got {_kind(t)}", key=f"[{name}]")
        self.keys(t, name, f"[{name}]")
        return t

    def keys(self, t, name, where):
        for k in t:
            if k not in KEYS[name]:
                close = difflib.get_close_matches(k, KEYS[name], n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise self.error(f"unknown key {_show(k)} in {where}{hint}")

    def number(self, value, key, positive=False):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"must be a number, got {_kind(value)}", key=key)
        if not math.isfinite(value) or abs(value) > 1e300:
            raise self.error(f"must be a finite number, got {_show(value)}", key=key)
        if positive and not value > 0:
            raise self.error(f"must be above 0, got {_show(value)}", key=key)
        return float(value)

    def count(self, value, key, low, high):
        if type(value) is not int or not low <= value <= high:
            raise self.error(f"must be an integer from {low} to {high}, got {_show(value)}", key=key)
        return value

    def choice(self, value, key, choices):
        if not isinstance(value, str) or value not in choices:
            raise self.error(f"must be one of {', '.join(choices)}, got {_show(value)}", key=key)
        return value

    def path(self, value, key, must_exist=True):
        """A file named relative to the fit file; it must exist now (before any work)."""
        if not isinstance(value, str) or not value or "\x00" in value or len(value) > 4096:
            raise self.error(f"must be a file name, got {_show(value)}", key=key)
        path = self.base / value
        if must_exist and not path.is_file():
            raise self.error(f"{_show(value)}: no such file" if not path.exists()
                             else f"{_show(value)}: not a regular file", key=key)
        return path


def _unknown(rd: _Reader, t, k):
    where = f"[[unknown]] {k + 1}"
    if not isinstance(t, dict):
        raise rd.error(f"must be a table, got {_kind(t)}", key=where)
    rd.keys(t, "unknown", where)
    if ("parameter" in t) == ("velocity" in t):
        raise rd.error("give one of parameter = NAME or velocity = \"sin\"|\"cos\"", key=where)
    for key in ("start", "bounds"):
        if key not in t:
            raise rd.error(f"missing {key}", key=where)
    start = rd.number(t["start"], f"{where} start")
    bounds = t["bounds"]
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise rd.error(f"must be [low, high], got {_show(bounds)}", key=f"{where} bounds")
    low, high = (rd.number(b, f"{where} bounds") for b in bounds)
    if not low < high:
        raise rd.error(f"low must be below high, got [{low:g}, {high:g}]", key=f"{where} bounds")
    if not low <= start <= high:
        raise rd.error(f"start {start:g} is outside bounds [{low:g}, {high:g}]", key=f"{where} start")
    if "parameter" in t:
        for key in ("component", "along", "wavelength"):
            if key in t:
                raise rd.error(f"{key} is for a velocity mode, not a parameter", key=where)
        name = t["parameter"]
        if not isinstance(name, str) or not _NAME.match(name):
            raise rd.error(f"must be a parameter name, got {_show(name)}", key=f"{where} parameter")
        return Unknown(t.get("name", name), start, (low, high), parameter=name)
    shape = rd.choice(t["velocity"], f"{where} velocity", SHAPES)
    component = AXES.index(rd.choice(t.get("component", "x"), f"{where} component", AXES))
    along = AXES.index(rd.choice(t.get("along", "x"), f"{where} along", AXES))
    wavelength = (rd.number(t["wavelength"], f"{where} wavelength", positive=True)
                  if "wavelength" in t else None)
    label = t.get("name", f"v{AXES[component]}_{shape}_{AXES[along]}")
    return Unknown(label, start, (low, high), velocity=shape, component=component, along=along,
                   wavelength=wavelength)


def _unknowns(rd: _Reader, doc):
    items = doc.get("unknown")
    if items is None:
        raise rd.error("no [[unknown]]: name at least one parameter or velocity mode to fit")
    if not isinstance(items, list) or not items:
        raise rd.error(f"must be an array of tables ([[unknown]]), got {_kind(items)}", key="unknown")
    if len(items) > MAX_UNKNOWNS:
        raise rd.error(f"{len(items)} unknowns, more than {MAX_UNKNOWNS}", key="unknown")
    unknowns = [_unknown(rd, t, k) for k, t in enumerate(items)]
    seen: set = set()
    for k, u in enumerate(unknowns):
        if not isinstance(u.label, str) or not _NAME.match(u.label):
            raise rd.error(f"must be a name (letters, digits, '_'), got {_show(u.label)}",
                           key=f"[[unknown]] {k + 1} name")
        what = u.parameter or (u.velocity, u.component, u.along, u.wavelength)
        if u.label in seen or what in seen:
            raise rd.error(f"{u.label!r} is fitted twice", key=f"[[unknown]] {k + 1}")
        seen |= {u.label, what}
    return tuple(unknowns)


def _parse(doc, source: str, base: Path) -> FitSpec:
    rd = _Reader(source, base)
    rd.keys(doc, None, "the fit file")
    model, run, target = (rd.table(doc, n, required=True) for n in ("model", "run", "target"))
    initial, method = rd.table(doc, "initial"), rd.table(doc, "method")
    if ("spec" in model) == ("scene" in model):
        raise rd.error("give one of spec = \"MODEL.toml\" or scene = \"NAME\"", key="[model]")
    spec = rd.path(model["spec"], "[model] spec") if "spec" in model else None
    scene = model.get("scene")
    if scene is not None and (not isinstance(scene, str) or not _NAME.match(scene)):
        raise rd.error(f"must be a scene name, got {_show(scene)}", key="[model] scene")
    particles = rd.count(model["particles"], "[model] particles", 1, 10**7) if "particles" in model else None
    if particles is not None and scene is None:
        raise rd.error("particles is a scene's resolution; a spec's state is [initial] file",
                       key="[model] particles")
    start = rd.path(initial["file"], "[initial] file") if "file" in initial else None
    if start is None and scene is None:
        raise rd.error("a model spec needs [initial] file (x, v, m, h of the run's start)")
    if "steps" not in run:
        raise rd.error("missing", key="[run] steps")
    steps = rd.count(run["steps"], "[run] steps", 1, MAX_STEPS)
    if "dt" in run and "t_end" in run:
        raise rd.error("give dt or t_end, not both", key="[run]")
    dt = rd.number(run["dt"], "[run] dt", positive=True) if "dt" in run else None
    t_end = rd.number(run["t_end"], "[run] t_end", positive=True) if "t_end" in run else None
    checkpoint = rd.choice(run.get("checkpoint", "all"), "[run] checkpoint", SCHEDULES)
    snapshots = rd.count(run.get("snapshots", 8), "[run] snapshots", 1, MAX_STEPS + 1)
    interval = rd.count(run.get("interval", 10), "[run] interval", 1, MAX_STEPS)
    if "file" not in target:
        raise rd.error("missing", key="[target] file")
    fields = target.get("fields", ["x", "v"])
    if not isinstance(fields, list) or not fields:
        raise rd.error(f"must be a non-empty array of {', '.join(FIELDS)}", key="[target] fields")
    fields = tuple(rd.choice(f, "[target] fields", FIELDS) for f in fields)
    if len(set(fields)) != len(fields):
        raise rd.error("a field is listed twice", key="[target] fields")
    plot = method.get("plot", False)
    if not isinstance(plot, bool):
        raise rd.error(f"must be true or false, got {_kind(plot)}", key="[method] plot")
    return FitSpec(
        source=source, spec=spec, scene=scene, particles=particles, initial=start, steps=steps,
        dt=dt, t_end=t_end, checkpoint=checkpoint, snapshots=snapshots, interval=interval,
        unknowns=_unknowns(rd, doc), target=rd.path(target["file"], "[target] file"), fields=fields,
        method=rd.choice(method.get("name", "lbfgsb-adjoint"), "[method] name", tuple(METHOD_KEYS)),
        max_iterations=rd.count(method.get("max_iterations", 200), "[method] max_iterations", 1, 100_000),
        plot=plot)


def loads_fit(text: str, source: str = "<string>", base: str | os.PathLike = ".") -> FitSpec:
    """A fit file's text checked (files named in it are relative to ``base``)."""
    try:
        doc = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as exc:
        raise FitError(f"invalid TOML: {exc}", file=source) from None
    return _parse(doc, source, Path(base))


def load_fit(path: str | os.PathLike) -> FitSpec:
    """The fit file at ``path`` checked; FitError (one line) if it cannot be run."""
    source = os.fspath(path)
    data = read_input(path, "fit file", lambda problem: FitError(problem, file=source))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FitError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", file=source) from None
    return loads_fit(text, source, Path(path).parent)
