"""The derived, emitted model of a spec, cached on disk beside its compiled module.

Deriving a model (the variation, CSE, emission) costs about 1.5 s for Sod, and the
same spec gives the same C every time, so it is kept: ``models/KEY.json`` in the
JIT cache holds the emitted sources, the cffi declarations and what the runtime
needs of the equations (the arrays and their roles, dimension, box), and
``KEY.json.sha256`` its SHA-256 like a compiled module's sidecar.  A warm run reads
that file and hands the sources to :func:`lagrange2c.run.jit.build`, whose own
cache then gives the module: no derivation and no emission.

KEY is the SHA-256 of the whole spec (every field, SymPy expressions by ``srepr``,
the integrator and dissipation included), this format's number, the lagrange2c and
SymPy versions, and a digest of lagrange2c's own source files and templates (a
checkout's version number stays put while its emitter changes).

Beside the models, ``KEY.value.json`` holds small values that would otherwise need
SymPy on every run (:func:`value_key`, :func:`store_value`, :func:`load_value`): a
built-in scene's model by the text it is made of, so that a warm ``lagrange2c run``
neither parses its spec nor imports SymPy, and a kernel's lattice sums.

The file is data and is read as untrusted input: JSON (never pickle), its SHA-256
checked against the sidecar, its key and versions against the ones asked for, every
field against the type it must have.  Anything else (missing, truncated, edited,
another format) is a miss: the model is derived again and the entry rewritten.  The
directory is the JIT cache, refused when others can write it (see jit.py), since
the C it holds is compiled and loaded.  Two processes deriving the same model at
once write the same bytes, each atomically: no lock is needed.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import pathlib
import re
import sys
from collections.abc import Callable
from typing import Any, get_args

from lagrange2c import __version__
from lagrange2c.fileio import write_atomically
from lagrange2c.ir.kinds import PAIR_LOOPS, PRECISIONS, ArrayRole
from lagrange2c.run import jit

FORMAT = 2
_DIR = "models"
_MAX_BYTES = 64 << 20  # an entry is the C of one model: a few hundred kB
_ROLES = get_args(ArrayRole)
_C_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.]*\Z")


@dataclasses.dataclass(frozen=True)
class CachedArray:
    """A per-particle array as the runtime sees it (ir.equations.Array without SymPy)."""

    name: str
    role: ArrayRole
    description: str


@dataclasses.dataclass(frozen=True)
class ModelInterface:
    """What calling a compiled model needs of its equations (``CompiledModel.equations``).

    Any other attribute (``passes``, ``kernel_pieces``...) is the full
    :class:`~lagrange2c.ir.equations.Equations`, derived on first use by ``full``:
    code written against the equations keeps working, and pays for the derivation
    only when it needs it.
    """

    name: str
    dimension: int
    arrays: tuple[CachedArray, ...]
    adaptive: bool
    pair_loop: str
    periodic: tuple[bool, ...]
    box_lower: tuple[float, ...]
    box_size: tuple[float, ...]
    simulation: Any = None  # the spec's ir.model.Simulation (it is part of the key)
    precision: str = "double"  # [codegen] precision (run/precision.py checks a float32 build's state)
    full: Callable[[], Any] | None = dataclasses.field(default=None, compare=False, repr=False)

    def arrays_with_role(self, role: str) -> tuple[CachedArray, ...]:
        return tuple(a for a in self.arrays if a.role == role)

    def array(self, name: str) -> CachedArray:
        for a in self.arrays:
            if a.name == name:
                return a
        raise KeyError(name)

    def __reduce_ex__(self, protocol):
        # Another process (an MPI rank emitting its own C) needs the equations, not a
        # view holding a closure: an interface that can derive them pickles as them.
        full = self.__dict__.get("full")
        if full is None:
            return super().__reduce_ex__(protocol)
        return _same, (full(),)

    def __getattr__(self, attr: str) -> Any:
        # (called only for attributes the dataclass does not have)
        full = self.__dict__.get("full")
        if attr.startswith("_") or full is None:
            raise AttributeError(attr)
        return getattr(full(), attr)


def _same(value):
    return value


@dataclasses.dataclass(frozen=True)
class EmittedModel:
    """A model ready for :func:`jit.build`: its C files, declarations and interface."""

    files: dict[str, str]
    cdef: str
    main: str
    interface: ModelInterface


def interface_of(eqs, simulation=None, full=None) -> ModelInterface:
    """The interface of derived equations (``ir.equations.Equations``)."""
    return ModelInterface(
        name=eqs.name, dimension=int(eqs.dimension),
        arrays=tuple(CachedArray(a.name, a.role, a.description) for a in eqs.arrays),
        adaptive=bool(eqs.adaptive), pair_loop=str(eqs.pair_loop),
        periodic=tuple(bool(p) for p in eqs.periodic),
        box_lower=tuple(float(x) for x in eqs.box_lower),
        box_size=tuple(float(x) for x in eqs.box_size), simulation=simulation,
        precision=str(getattr(eqs, "precision", "double")), full=full)


# ------------------------------------------------------------------------ the key
def _canonical(obj: Any) -> Any:
    """A JSON value that determines ``obj`` (a spec: dataclasses, tuples, numbers,
    strings, SymPy objects); TypeError for anything else."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"@": type(obj).__qualname__,
                **{f.name: _canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)}}
    if isinstance(obj, (tuple, list)):
        return [_canonical(x) for x in obj]
    if isinstance(obj, dict):  # (a scene's dissipation table; keys are TOML's strings)
        if not all(isinstance(k, str) for k in obj):
            raise TypeError("a dict with a key that is no string has no canonical form")
        return {"@dict": [[k, _canonical(obj[k])] for k in sorted(obj)]}
    if obj is None or isinstance(obj, (str, bool, int)):
        return obj
    if isinstance(obj, float):
        return {"float": repr(obj)}  # (JSON has no nan or -0.0)
    if type(obj).__module__.split(".")[0] == "sympy":  # then SymPy is imported already
        return {"sympy": sys.modules["sympy"].srepr(obj)}
    raise TypeError(f"{type(obj).__name__} in a spec has no canonical form")


def _installed_version(name: str) -> str:
    module = sys.modules.get(name)
    if module is not None and hasattr(module, "__version__"):
        return str(module.__version__)
    return _version_without_import(name)


@functools.cache
def _version_without_import(name: str) -> str:
    """The version of a package that is not imported: SymPy's from the release.py its
    ``__version__`` comes from (importlib.metadata costs a warm run ~0.05-0.1 s),
    else, and for any other package, from its installed metadata."""
    import importlib.util

    spec = importlib.util.find_spec(name)
    if name == "sympy" and spec is not None and spec.origin:
        release = pathlib.Path(spec.origin).with_name("release.py")
        try:
            found = re.search(r"^__version__ = [\"']([^\"'\n]+)[\"']\s*$", release.read_text(), re.M)
        except OSError:
            found = None
        if found:
            return found.group(1)
    import importlib.metadata

    return importlib.metadata.version(name)


@functools.cache
def code_digest() -> str:
    """SHA-256 of the package's own .py files and templates (by path and content)."""
    package = pathlib.Path(__file__).resolve().parent.parent
    from lagrange2c.fileio import package_data

    templates = package_data("templates", "model.c.j2").parent
    h = hashlib.sha256()
    for root, pattern in ((package, "*.py"), (templates, "*.j2")):
        for p in sorted(root.rglob(pattern)):
            h.update(f"{p.relative_to(root)}\0".encode() + p.read_bytes() + b"\0")
    return h.hexdigest()


def versions() -> dict[str, str]:
    return {"lagrange2c": __version__, "sympy": _installed_version("sympy"), "code": code_digest()}


def key_of(spec: Any) -> str | None:
    """The cache key of a model spec, or None if it has no canonical form."""
    try:
        payload = {"format": FORMAT, "spec": _canonical(spec), **versions()}
    except TypeError:
        return None
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def value_key(kind: str, inputs: Any) -> str | None:
    """The key of a value computed from ``inputs`` (plain data: what a scene's model is
    made of, a kernel's lattice sum...) by this lagrange2c, or None if they have no
    canonical form.  Any input, this format or a version that changes gives another key."""
    try:
        payload = {"format": FORMAT, "value of": kind, "inputs": _canonical(inputs), **versions()}
    except TypeError:
        return None
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------ on disk
def _paths(key: str, suffix: str = "") -> tuple[pathlib.Path, pathlib.Path]:
    root = jit.cache_dir()
    jit.prepare(root)  # refuses a cache others can write: its C is compiled and loaded
    entry = root / _DIR / f"{key}{suffix}.json"
    return entry, entry.with_name(entry.name + ".sha256")


def _write(entry: pathlib.Path, sidecar: pathlib.Path, data: bytes) -> bool:
    try:
        entry.parent.mkdir(mode=0o700, exist_ok=True)
        for path in (entry, sidecar):
            if path.is_dir() or path.is_symlink():
                jit.remove(path)
        write_atomically(entry, lambda fh: fh.write(data))
        jit.write_sidecar(sidecar, data, entry.name)
    except OSError:  # (OutputError is one)
        return False
    return True


def _read(entry: pathlib.Path, sidecar: pathlib.Path) -> Any:
    """The JSON of an intact entry (its SHA-256 the sidecar's); None otherwise."""
    if not jit.verified(entry, sidecar):
        return None
    data = jit.read_regular(entry, _MAX_BYTES + 1)
    if data is None or len(data) > _MAX_BYTES:
        return None
    try:
        return json.loads(data)
    except ValueError:  # (json's errors are ValueErrors)
        return None


def store_value(key: str, value: Any) -> bool:
    """Keep a JSON value under ``key`` (from :func:`value_key`); False if it cannot be
    written (the value only saves time)."""
    record = {"format": FORMAT, "key": key, **versions(), "value": value}
    return _write(*_paths(key, ".value"), json.dumps(record, sort_keys=True).encode())


def load_value(key: str, default: Any = None) -> Any:
    """The value stored under ``key`` if it is there and intact, else ``default``.  It
    is JSON read from disk: the caller checks its shape before trusting it."""
    record = _read(*_paths(key, ".value"))
    expected = {"format": FORMAT, "key": key, **versions()}
    if not isinstance(record, dict) or "value" not in record or any(
            record.get(k) != v for k, v in expected.items()):
        return default
    return record["value"]


def store(key: str, model: EmittedModel) -> bool:
    """Write the entry for ``key`` (the JSON, then its sidecar), replacing whatever is
    there (a corrupt entry, a directory in its place); False if it cannot be written:
    the cache only saves time, so a full disk costs the next run a derivation."""
    iface = model.interface
    record = {
        "format": FORMAT, "key": key, **versions(), "name": iface.name, "main": model.main,
        "cdef": model.cdef, "files": [[k, v] for k, v in model.files.items()],  # (in order:
        # headers are included in it, and it is part of the module's hash)
        "interface": {"dimension": iface.dimension, "adaptive": iface.adaptive,
                      "pair_loop": iface.pair_loop, "periodic": list(iface.periodic),
                      "precision": iface.precision,
                      "box_lower": list(iface.box_lower), "box_size": list(iface.box_size),
                      "arrays": [[a.name, a.role, a.description] for a in iface.arrays]}}
    return _write(*_paths(key), json.dumps(record, sort_keys=True).encode())


def load(key: str, name: str, simulation: Any = None,
         full: Callable[[], Any] | None = None) -> EmittedModel | None:
    """The entry for ``key`` if it is there, intact and of model ``name``; else None."""
    record = _read(*_paths(key))
    try:
        return _parse(record, key, name, simulation, full)
    except (ValueError, TypeError, KeyError, AttributeError):
        return None  # (a wrong shape is one of these)


def _strings(value: Any) -> bool:
    return isinstance(value, str)


def _parse(record: dict, key: str, name: str, simulation: Any, full) -> EmittedModel | None:
    expected = {"format": FORMAT, "key": key, "name": name, **versions()}
    if any(record[k] != v for k, v in expected.items()):
        return None
    files, cdef, main, iface = record["files"], record["cdef"], record["main"], record["interface"]
    if not (isinstance(files, list) and all(isinstance(f, list) and len(f) == 2 for f in files)):
        return None
    files = dict(files)
    if not (all(_strings(k) and _FILE_NAME.match(k) and _strings(v) for k, v in files.items())
            and _strings(cdef) and _strings(main) and main in files and main.endswith(".c")):
        return None
    d = iface["dimension"]
    arrays = iface["arrays"]
    if not (type(d) is int and 1 <= d <= 3 and isinstance(arrays, list)
            and all(isinstance(a, list) and len(a) == 3 and all(map(_strings, a))
                    and _C_NAME.match(a[0]) and a[1] in _ROLES for a in arrays)
            and type(iface["adaptive"]) is bool and iface["pair_loop"] in PAIR_LOOPS
            and iface["precision"] in PRECISIONS):
        return None
    periodic = iface["periodic"]
    bounds = iface["box_lower"], iface["box_size"]
    if not (isinstance(periodic, list) and len(periodic) == d
            and all(type(p) is bool for p in periodic)
            and all(isinstance(b, list) and len(b) in (0, d)
                    and all(type(x) in (int, float) for x in b) for b in bounds)):
        return None
    interface = ModelInterface(
        name=name, dimension=d, arrays=tuple(CachedArray(*a) for a in arrays),
        adaptive=iface["adaptive"], pair_loop=iface["pair_loop"], periodic=tuple(periodic),
        box_lower=tuple(map(float, bounds[0])), box_size=tuple(map(float, bounds[1])),
        simulation=simulation, precision=iface["precision"], full=full)
    return EmittedModel(dict(files), cdef, main, interface)


def clear() -> int:
    """Remove every cached model; returns how many there were."""
    folder = jit.cache_dir() / _DIR
    if not folder.is_dir() or folder.is_symlink():
        return 0
    count = 0
    for p in folder.iterdir():
        count += p.name.endswith(".json") and not p.name.endswith(".value.json")
        jit.remove(p)
    folder.rmdir()
    return count
