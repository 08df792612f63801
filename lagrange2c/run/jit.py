"""Just-in-time compilation of generated C into importable cffi modules.

The design follows FFCx's JIT: every input that can change the binary is
hashed into the module name, so a cache hit is just "the file exists".
Builds happen in a private temporary directory and the finished extension is
moved into place with ``os.replace``; because that rename is atomic, readers
never see a half-written module and the file lock below (``filelock``: fcntl on
POSIX, msvcrt on Windows) only saves duplicate work, it is not needed for
correctness.

Who may write the cache: only the user who loads from it.  Loading a module
runs its code (constructors run at dlopen), so anyone who can write the cache
can run code as its reader.  ``build`` therefore refuses a cache directory that
is owned by another user or writable by group/others, or that sits under a
directory others can write without the sticky bit (they could rename it away
and put their own in its place); see docs/security.md.  Inside a trusted cache
each module has a sidecar ``MODULE.sha256`` written at build time; a module is
loaded only if its SHA-256 matches, anything else (missing sidecar, truncated or
foreign file, a directory in its place) is rebuilt, never loaded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.util
import json
import os
import pathlib
import re
import shlex
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
import threading
from typing import Any

import cffi
import filelock

from lagrange2c import __version__
from lagrange2c.errors import CompileError, Lagrange2cError
from lagrange2c.fileio import write_atomically

_PREFIX = "_l2c_"
_EXT_SUFFIX = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
_SIDECAR = ".sha256"
_LOG = ".log"
_MAX_SIDECAR = 4096  # bytes; a sidecar is one "digest  file" line


class CacheError(Lagrange2cError, OSError):
    """The cache directory cannot be used safely (others may write it) or at all."""


# Modules already imported in this process, by module name.
_loaded: dict[str, CompiledLibrary] = {}
# cffi chdirs during a build and we redirect fds 1/2: both are process-wide,
# so builds inside one process must not overlap.
_build_lock = threading.RLock()


def cache_dir() -> pathlib.Path:
    """Where compiled modules live; not created here (see ``build``).

    ``LAGRANGE2C_CACHE_DIR`` if set, else the platform's user cache directory
    (``platformdirs``: ``$XDG_CACHE_HOME/lagrange2c`` or ``~/.cache/lagrange2c`` on
    Linux, ``~/Library/Caches/lagrange2c`` on macOS, ``%LOCALAPPDATA%\\lagrange2c\\Cache``
    on Windows)."""
    env = os.environ.get("LAGRANGE2C_CACHE_DIR")
    if env:
        return pathlib.Path(env).expanduser()
    import platformdirs

    return pathlib.Path(platformdirs.user_cache_dir("lagrange2c", appauthor=False))


def lock(path: pathlib.Path) -> filelock.BaseFileLock:
    """An exclusive lock on ``path`` between processes (mode 0600: the cache is private)."""
    return filelock.FileLock(path, mode=0o600)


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
    """Whether ``cc -fopenmp`` compiles and links: probed once per compiler (its
    command and version) and kept in the cache, since the probe (a compile and a
    link, 0.2-0.3 s) was a large part of a warm run's start-up."""
    name = hashlib.sha256(json.dumps([cc, _compiler_version(cc)]).encode()).hexdigest()[:16]
    root = cache_dir()
    try:
        prepare(root)  # (a cache others can write is not read: the answer decides flags)
    except CacheError:
        return _probe_openmp(cc)
    record = root / "probes" / f"openmp-{name}"
    known = read_regular(record, 16)
    if known in (b"yes\n", b"no\n"):
        return known == b"yes\n"
    supported = _probe_openmp(cc)
    answer = b"yes\n" if supported else b"no\n"
    try:
        record.parent.mkdir(mode=0o700, exist_ok=True)
        write_atomically(record, lambda fh: fh.write(answer))
    except (Lagrange2cError, OSError):
        pass  # (not kept: probed again next time)
    return supported


def _probe_openmp(cc: tuple[str, ...]) -> bool:
    """Compile and link a tiny OpenMP program."""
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


#: value-safe flags the vectorised pair loops need (see BuildOptions.compile_args)
VECTOR_FLAGS = ("-fno-math-errno", "-fno-trapping-math")


@dataclasses.dataclass(frozen=True)
class BuildOptions:
    opt_flags: tuple[str, ...] = ("-O3",)
    march_native: bool = False  # off by default: binaries stay portable across the cache's users
    openmp: bool = True  # used only if the compiler accepts -fopenmp
    extra_flags: tuple[str, ...] = ()
    vector_flags: bool = True  # VECTOR_FLAGS (off: the flags of before, for comparison)

    def _use_openmp(self) -> bool:
        return self.openmp and _openmp_supported(tuple(_compiler()))

    def compile_args(self) -> list[str]:
        # -fno-math-errno: sqrt has no side effect (errno); -fno-trapping-math: gcc
        # if-converts the comparisons of the pair loops (the cutoff, the kernel's
        # pieces).  Neither changes a value: without them gcc leaves the loops scalar.
        # Without OpenMP, -fopenmp-simd still honours their `omp simd` (docs/vectorisation.md).
        # -fno-wrapv: cffi puts Python's own CFLAGS first, -fwrapv among them; defined signed
        # overflow made the C driver's mixed build 1.049x slower at N = 1e4, double 1.025x
        # (docs/vectorisation.md, session 18); the emitted C never relies on it (UBSan-clean).
        args = ["-std=c99", *self.opt_flags, *(VECTOR_FLAGS if self.vector_flags else ()), "-fno-wrapv"]
        if self.march_native:
            args.append("-march=native")
        args += ["-fopenmp"] if self._use_openmp() else ["-fopenmp-simd", "-DL2C_OPENMP_SIMD"]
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


def _refuse_foreign_writers(root: pathlib.Path) -> None:
    """Raise CacheError unless only this user (and root) can change what ``root`` holds.

    The cache itself must be ours and not group/world-writable: sticky or not,
    others could create the next module under its predictable name.  Each
    directory above it may be writable by others only with the sticky bit (like
    /tmp), else they could rename the cache away and put their own in its place.
    """
    uid = os.geteuid()
    real = root.resolve()
    for d in (real, *real.parents):
        st = d.stat()
        others_write = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
        if d == real:
            problem = (f"is owned by uid {st.st_uid}, not by you (uid {uid})" if st.st_uid != uid
                       else "is writable by group or others" if others_write else None)
        else:
            problem = (f"lies in {d}, owned by uid {st.st_uid}" if st.st_uid not in (0, uid)
                       else f"lies in {d}, writable by others without the sticky bit"
                       if others_write and not st.st_mode & stat.S_ISVTX else None)
        if problem:
            raise CacheError(f"refusing the cache directory {root}: it {problem}, so another user "
                             "could plant code that lagrange2c would load; use a directory only "
                             "you can write (chmod go-w, or set LAGRANGE2C_CACHE_DIR)")


def prepare(root: pathlib.Path) -> None:
    """Create the cache private to its user, or check the one there; nothing is written
    into a cache that fails the check."""
    try:
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
        _refuse_foreign_writers(root)
        (root / "locks").mkdir(mode=0o700, exist_ok=True)
        (root / "logs").mkdir(mode=0o700, exist_ok=True)
    except CacheError:
        raise  # (an OSError too: not to be rewrapped below)
    except OSError as exc:
        raise CacheError(f"cannot create the cache directory {root}: "
                         f"{exc.strerror or exc}") from None


def read_regular(path: pathlib.Path, limit: int | None = None) -> bytes | None:
    """The bytes of ``path`` if it is a regular file (no symlink, FIFO, directory), else None."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW)
    except OSError:
        return None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None
    with os.fdopen(fd, "rb") as f:
        return f.read(limit) if limit else f.read()


def _sidecar_line(data: bytes, filename: str) -> str:
    """``sha256sum`` format, so ``sha256sum -c MODULE.sha256`` checks it by hand too."""
    return f"{hashlib.sha256(data).hexdigest()}  {filename}\n"


def write_sidecar(sidecar: pathlib.Path, data: bytes, filename: str) -> None:
    """The SHA-256 sidecar of ``data`` (the bytes of ``filename``), written atomically."""
    line = _sidecar_line(data, filename).encode()
    write_atomically(sidecar, lambda fh: fh.write(line))


def verified(path: pathlib.Path, sidecar: pathlib.Path) -> bool:
    """True if ``path`` is a regular file whose SHA-256 is the one its sidecar records."""
    recorded = read_regular(sidecar, _MAX_SIDECAR)
    data = read_regular(path) if recorded else None
    return data is not None and recorded.decode(errors="replace") == _sidecar_line(data, path.name)


def remove(path: pathlib.Path) -> None:
    """Make room for a file (a directory there would make os.replace fail)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _first_line(exc: BaseException) -> str:
    """An exception's first line, for a one-line error (its type when it has no text)."""
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _load(module_name: str, path: pathlib.Path, was_cached: bool) -> CompiledLibrary:
    if module_name in _loaded:
        # An extension cannot be imported twice; reuse it (it is the same code).
        return dataclasses.replace(_loaded[module_name], path=path, was_cached=was_cached)
    try:
        spec = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError as exc:
        # A verified module is our own build, so rebuilding gives the same failure:
        # remove it (the next run retries) and say so in one line.  No retry in this
        # process: the dynamic loader would hand back the first file by its path.
        for p in (path, path.with_name(module_name + _SIDECAR)):
            p.unlink(missing_ok=True)
        raise CompileError(f"module {module_name} was built but cannot be loaded "
                           f"({_first_line(exc)}); "
                           "removed it from the cache") from None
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


def _first_error(log: str) -> str:
    """The compiler's first error line, cut short: the exception message stays one line."""
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    line = next((x for x in lines if "error" in x.lower()), lines[0] if lines else "")
    return line[:200]


def _compile(module_name, sources, cdef, options, main, root: pathlib.Path) -> None:
    """Compile into a fresh temp dir, then move sources, sidecar and module into the cache."""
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
            raise CompileError(f"cffi cannot parse the cdef of {module_name}: "
                               f"{_first_line(exc)}") from None
        headers = "".join(f'#include "{f}"\n' for f in sources if f.endswith(".h"))
        ffi.set_source(module_name, headers, sources=[str(src / main)], include_dirs=[str(src)],
                       extra_compile_args=options.compile_args(),
                       extra_link_args=options.link_args(), libraries=["m"])
        output: list[str] = []
        try:
            with _captured_fds(output):
                built = ffi.compile(tmpdir=str(tmp / "build"), verbose=False)
        except Exception as exc:
            # paths into the temp dir (removed below) are noise: show bare file names
            log = "".join(output).replace(f"{src}{os.sep}", "") + f"\n{type(exc).__name__}: {exc}\n"
            log_path = root / "logs" / (module_name + _LOG)
            write_atomically(log_path, lambda fh: fh.write(log.encode("utf-8", "replace")))
            raise CompileError(f"compiling {main} for module {module_name} failed: "
                               f"{_first_error(log)} (full compiler log: {log_path})") from None
        so_path = root / (module_name + _EXT_SUFFIX)
        # Sources, then the sidecar, then the module: a reader that sees the new
        # module also sees its sidecar (one that sees the old module with the new
        # sidecar finds a mismatch and waits on the lock).
        remove(root / module_name)
        os.replace(src, root / module_name)
        for final in (root / (module_name + _SIDECAR), so_path):
            if final.is_dir():  # a corrupt entry: os.replace cannot overwrite a directory
                remove(final)
        write_sidecar(root / (module_name + _SIDECAR), pathlib.Path(built).read_bytes(), so_path.name)
        os.replace(built, so_path)  # (a move of cffi's output, not a write: no copy)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def build(name: str, sources: dict[str, str], cdef: str,
          options: BuildOptions = BuildOptions(), *, main: str) -> CompiledLibrary:
    """Compile ``sources`` (file name -> text) into a cffi module, or load it from the cache.

    A cached module is loaded only after its hash matches its sidecar; a corrupt,
    foreign or planted entry is rebuilt in place.
    """
    if not re.fullmatch(r"[A-Za-z0-9_]+", name):
        raise ValueError(f"module name {name!r} must be letters, digits and '_'")
    if main not in sources or not main.endswith(".c"):
        raise ValueError(f"main {main!r} must be one of the .c files in sources")
    if any(os.path.basename(f) != f or f in ("", ".", "..") for f in sources):
        raise ValueError("source names must be plain file names")
    module_name = _module_name(name, sources, cdef, options, main)
    root = cache_dir()
    prepare(root)
    path = root / (module_name + _EXT_SUFFIX)
    sidecar = root / (module_name + _SIDECAR)
    if verified(path, sidecar):
        return _load(module_name, path, was_cached=True)

    lock_path = root / "locks" / f"{module_name}.lock"
    with _build_lock, lock(lock_path):
        if verified(path, sidecar):  # another process built it while we waited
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
    """The module name a cache entry (module, sidecar, sources, temp dir, lock, log) belongs to."""
    m = re.fullmatch(r"\.?(?:tmp-)?(_l2c_\w+?_[0-9a-f]{16})(?:-.*|\.lock|\.log|\.sha256|"
                 + re.escape(_EXT_SUFFIX) + ")?", entry)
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
    """Remove all modules, their sources, stale temp/lock files, the cached derived
    models (run/modelcache.py) and compiler probes; return the module count.

    Entries whose build lock is held by a running build are left alone.
    """
    root = cache_dir()
    if not root.is_dir():
        return 0
    remove(root / "models")
    remove(root / "probes")
    locks, logs = root / "locks", root / "logs"
    paths = [*root.iterdir(), *(p for d in (locks, logs) if d.is_dir() for p in d.iterdir())]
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
                try:
                    stack.enter_context(lock(lock_path).acquire(timeout=0))
                except filelock.Timeout:
                    continue  # being built right now
            for p in items:
                if p.name == module + _EXT_SUFFIX:
                    removed += 1
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
    return removed
