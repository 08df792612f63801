"""Just-in-time compilation of generated C into importable cffi modules.

The design follows FFCx's JIT: every input that can change the binary is
hashed into the module name, so a cache hit is just "the file exists".
Builds happen in a private temporary directory and the finished extension is
moved into place with ``os.replace``; because that rename is atomic, readers
never see a half-written module and the file lock below only saves duplicate
work, it is not needed for correctness.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import functools
import hashlib
import importlib.util
import json
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
from typing import Any

import cffi

from . import __version__
from .errors import CompileError

_PREFIX = "_l2c_"
_EXT_SUFFIX = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
_ERROR_LINES = 20

# Modules already imported in this process, by module name.
_loaded: dict[str, CompiledLibrary] = {}
# cffi chdirs during a build and we redirect fds 1/2: both are process-wide,
# so builds inside one process must not overlap.
_build_lock = threading.RLock()


def cache_dir() -> pathlib.Path:
    """Where compiled modules live; not created here (see ``build``)."""
    env = os.environ.get("LAGRANGE2C_CACHE_DIR")
    if env:
        return pathlib.Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = pathlib.Path(xdg).expanduser() if xdg else pathlib.Path.home() / ".cache"
    return base / "lagrange2c"


def _compiler() -> list[str]:
    # distutils lets $CC override the interpreter's configured compiler.
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    return shlex.split(cc)


@functools.cache
def _compiler_version(cc: tuple[str, ...]) -> str:
    try:
        out = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=30)
        return (out.stdout.splitlines() or ["unknown"])[0]
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@functools.cache
def _openmp_supported(cc: tuple[str, ...]) -> bool:
    """Compile and link a tiny OpenMP program once per process and compiler."""
    src = "#include <omp.h>\nint main(void) { return omp_get_max_threads() > 0 ? 0 : 1; }\n"
    with tempfile.TemporaryDirectory(prefix="l2c-omp-") as tmp:
        c_file = pathlib.Path(tmp, "probe.c")
        c_file.write_text(src)
        try:
            out = subprocess.run([*cc, "-fopenmp", str(c_file), "-o", str(c_file.with_suffix(""))],
                                 capture_output=True, timeout=60)
        except (OSError, subprocess.SubprocessError):
            return False
        return out.returncode == 0


@dataclasses.dataclass(frozen=True)
class BuildOptions:
    opt_flags: tuple[str, ...] = ("-O3",)
    march_native: bool = False  # off by default: binaries stay portable across the cache's users
    openmp: bool = True  # used only if the compiler accepts -fopenmp
    extra_flags: tuple[str, ...] = ()

    def _use_openmp(self) -> bool:
        return self.openmp and _openmp_supported(tuple(_compiler()))

    def compile_args(self) -> list[str]:
        args = ["-std=c99", *self.opt_flags]
        if self.march_native:
            args.append("-march=native")
        if self._use_openmp():
            args.append("-fopenmp")
        return args + list(self.extra_flags)

    def link_args(self) -> list[str]:
        return ["-fopenmp"] if self._use_openmp() else []


@dataclasses.dataclass(frozen=True)
class CompiledLibrary:
    ffi: Any
    lib: Any
    module_name: str
    path: pathlib.Path
    was_cached: bool  # True when this call compiled nothing


def _module_name(name, sources, cdef, options, main) -> str:
    cc = _compiler()
    key = {
        "sources": list(sources.items()),  # order matters: headers are included in it
        "main": main,
        "cdef": cdef,
        "cc": [cc, _compiler_version(tuple(cc))],
        "compile_args": options.compile_args(),
        "link_args": options.link_args(),
        "libraries": ["m"],
        "lagrange2c": __version__,
        "cffi": cffi.__version__,
        "cache_tag": sys.implementation.cache_tag,
        "platform": sysconfig.get_platform(),
    }
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    return f"{_PREFIX}{name}_{digest[:16]}"


def _load(module_name: str, path: pathlib.Path, was_cached: bool) -> CompiledLibrary:
    if module_name in _loaded:
        # An extension cannot be imported twice; reuse it (it is the same code).
        return dataclasses.replace(_loaded[module_name], path=path, was_cached=was_cached)
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    lib = CompiledLibrary(module.ffi, module.lib, module_name, path, was_cached)
    _loaded[module_name] = lib
    return lib


@contextlib.contextmanager
def _captured_fds(sink: list[str]):
    """Send fds 1 and 2 (where gcc, a child process, writes) to a file."""
    with tempfile.TemporaryFile() as f:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(f.fileno(), 1)
            os.dup2(f.fileno(), 2)
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            for fd, old in zip((1, 2), saved):
                os.dup2(old, fd)
                os.close(old)
            f.seek(0)
            sink.append(f.read().decode(errors="replace"))


def _error_excerpt(output: str) -> str:
    lines = output.splitlines()
    first = next((i for i, line in enumerate(lines) if "error" in line.lower()), 0)
    return "\n".join(lines[first:first + _ERROR_LINES])


def _compile(module_name, sources, cdef, options, main, root: pathlib.Path) -> None:
    """Compile into a fresh temp dir, then move sources and module into the cache."""
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".tmp-{module_name}-", dir=root))
    try:
        src = tmp / "src"
        src.mkdir()
        for fname, text in sources.items():
            (src / fname).write_text(text, encoding="utf-8")
        ffi = cffi.FFI()
        try:
            ffi.cdef(cdef)
        except cffi.CDefError as exc:
            raise CompileError(f"cffi cannot parse the cdef of {module_name}: {exc}") from exc
        headers = "".join(f'#include "{f}"\n' for f in sources if f.endswith(".h"))
        ffi.set_source(module_name, headers, sources=[str(src / main)], include_dirs=[str(src)],
                       extra_compile_args=options.compile_args(),
                       extra_link_args=options.link_args(), libraries=["m"])
        output: list[str] = []
        try:
            with _captured_fds(output):
                built = ffi.compile(tmpdir=str(tmp / "build"), verbose=False)
        except Exception as exc:
            summary = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise CompileError(f"compiling {main} for module {module_name} failed: {summary}\n"
                               # paths into the temp dir (removed below) are noise: show bare file names
                               + _error_excerpt("".join(output).replace(f"{src}{os.sep}", ""))) from exc
        # Sources first, then the module: an existing module means a complete entry.
        shutil.rmtree(root / module_name, ignore_errors=True)
        os.replace(src, root / module_name)
        os.replace(built, root / (module_name + _EXT_SUFFIX))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def build(name: str, sources: dict[str, str], cdef: str,
          options: BuildOptions = BuildOptions(), *, main: str) -> CompiledLibrary:
    """Compile ``sources`` (file name -> text) into a cffi module, or load it from the cache."""
    if not re.fullmatch(r"[A-Za-z0-9_]+", name):
        raise ValueError(f"module name {name!r} must be letters, digits and '_'")
    if main not in sources or not main.endswith(".c"):
        raise ValueError(f"main {main!r} must be one of the .c files in sources")
    if any(os.path.basename(f) != f or f in ("", ".", "..") for f in sources):
        raise ValueError("source names must be plain file names")
    module_name = _module_name(name, sources, cdef, options, main)
    root = cache_dir()
    path = root / (module_name + _EXT_SUFFIX)
    if path.exists():  # atomic replace: an existing file is complete
        return _load(module_name, path, was_cached=True)

    (root / "locks").mkdir(parents=True, exist_ok=True)
    lock_path = root / "locks" / f"{module_name}.lock"
    with _build_lock, open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():  # another process built it while we waited
            return _load(module_name, path, was_cached=True)
        try:
            _compile(module_name, sources, cdef, options, main, root)
        except BaseException:
            # Leave nothing behind for a failed module. Unlinking a lock file
            # others may hold can at worst cause a duplicate (still safe) build.
            lock_path.unlink(missing_ok=True)
            raise
    return _load(module_name, path, was_cached=False)


def _module_of(entry: str) -> str | None:
    """The module name a cache entry (module, sources, temp dir, lock) belongs to."""
    m = re.fullmatch(r"\.?(?:tmp-)?(_l2c_\w+?_[0-9a-f]{16})(?:-.*|\.lock|" + re.escape(_EXT_SUFFIX) + ")?",
                     entry)
    return m.group(1) if m else None


def cache_entries() -> list[dict]:
    """The compiled modules in the cache: module, path, size (bytes), mtime."""
    root = cache_dir()
    if not root.is_dir():
        return []
    entries = []
    for p in sorted(root.glob(f"{_PREFIX}*{_EXT_SUFFIX}")):
        st = p.stat()
        entries.append({"module": p.name[:-len(_EXT_SUFFIX)], "path": p,
                        "size": st.st_size, "mtime": st.st_mtime})
    return entries


def clear_cache() -> int:
    """Remove all modules, their sources and stale temp/lock files; return the module count.

    Entries whose build lock is held by a running build are left alone.
    """
    root = cache_dir()
    if not root.is_dir():
        return 0
    locks = root / "locks"
    paths = [*root.iterdir(), *(locks.iterdir() if locks.is_dir() else ())]
    by_module: dict[str, list[pathlib.Path]] = {}
    for p in paths:
        module = _module_of(p.name)
        if module:
            by_module.setdefault(module, []).append(p)
    removed = 0
    for module, items in by_module.items():
        lock_path = locks / f"{module}.lock"
        with contextlib.ExitStack() as stack:
            if lock_path.exists():
                lock = stack.enter_context(open(lock_path, "a"))
                try:
                    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    continue  # being built right now
            for p in items:
                if p.name == module + _EXT_SUFFIX:
                    removed += 1
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
    return removed
