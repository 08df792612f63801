"""Reading user files and writing outputs.

Inputs (spec, scene, state and snapshot files) are trusted for nothing: each is
opened once and must be a regular file (a FIFO blocks on open, ``/dev/zero``
never ends, a directory is not data) of bounded size where it is read whole.
Outputs go to a temporary file beside the target and are renamed into place,
so a failure (a full disk, ``ulimit -f``) leaves nothing half-written; every
OSError of an output becomes one :class:`OutputError` line naming the path.
"""

from __future__ import annotations

import importlib.resources
import os
import secrets
import stat
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from lagrange2c.errors import OutputError, as_missing_file

if TYPE_CHECKING:
    from _typeshed import StrPath
    from numpy.typing import ArrayLike

#: builds the exception an input check raises, from the problem's one-line description
Fail = Callable[[str], Exception]
#: fills an output, given its temporary file opened for binary writing
Writer = Callable[[BinaryIO], object]

TEXT_LIMIT = 1 << 20  # spec and scene files: 1 MiB, ~1000x the largest example


def package_data(folder: str, name: str) -> Path:
    """A file the package ships from a top-level folder of the checkout (``templates/``,
    ``examples/``): installed, it is the package ``lagrange2c.<folder>``; in a
    checkout that package does not exist and the folder beside the package is used."""
    try:
        candidate = importlib.resources.files(f"lagrange2c.{folder}").joinpath(name)
        if candidate.is_file():
            return Path(str(candidate))
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parent.parent / folder / name


def _file_kind(mode: int) -> str:
    for test, word in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return word
    return "a special file"


def open_input(path: StrPath, what: str, fail: Fail, limit: int | None = None) -> BinaryIO:
    """``path`` opened for binary reading once it is known to be a regular file of at
    most ``limit`` bytes; ``fail(problem)`` builds the exception raised otherwise."""
    try:  # O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise as_missing_file(fail(f"cannot read {what}: no such file")) from None
    except (OSError, ValueError) as exc:
        raise fail(f"cannot read {what}: {getattr(exc, 'strerror', None) or exc}") from None
    info = os.fstat(fd)  # of what was opened: no race with a swapped symlink
    problem = None
    if not stat.S_ISREG(info.st_mode):
        problem = f"cannot read {what}: it is {_file_kind(info.st_mode)}, not a regular file"
    elif limit is not None and info.st_size > limit:
        problem = f"cannot read {what}: {info.st_size} bytes, more than the limit of {limit}"
    if problem:
        os.close(fd)
        raise fail(problem)
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def read_input(path: StrPath, what: str, fail: Fail, limit: int = TEXT_LIMIT) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`open_input`)."""
    with open_input(path, what, fail, limit) as fh:
        data = fh.read(limit + 1)  # the file may grow after the check
    if len(data) > limit:
        raise fail(f"cannot read {what}: more than the limit of {limit} bytes")
    return data


def check_input(path: StrPath, what: str, fail: Fail, limit: int = TEXT_LIMIT) -> None:
    """Raise unless ``path`` is a regular file of at most ``limit`` bytes, for a reader
    that opens the file itself (the spec loader)."""
    open_input(path, what, fail, limit).close()


def memory_budget() -> int:
    """Bytes an input may make us allocate: half the machine's memory."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError):
        return 8 << 30


def _cannot_write(path: StrPath, exc: OSError) -> OutputError:
    return OutputError(f"{path}: cannot write: {getattr(exc, 'strerror', None) or exc}")


def output_directory(directory: StrPath) -> Path:
    """``directory`` created if needed; OutputError if it cannot be."""
    directory = Path(directory)
    check_output_path(directory, directory=True)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _cannot_write(directory, exc) from None
    return directory


def _refuse_replacing(final: Path) -> None:
    if final.is_dir() or (final.exists() and not final.is_file()):
        what = "a directory" if final.is_dir() else "not a regular file"
        raise OutputError(f"{final}: exists and is {what}; refusing to replace it")


def check_output_path(path: StrPath, directory: bool = False) -> None:
    """Refuse, before any work is done, an output path that can never be written: an
    existing directory (or, for a ``directory``, an existing file), or a path under
    a regular file or a directory we may not write."""
    path = Path(path)
    if directory and path.exists() and not path.is_dir():
        raise OutputError(f"{path}: exists and is not a directory")
    if not directory:
        _refuse_replacing(path)
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{path}: {parent} is not a directory")
    try:  # a probe, since root passes os.access even where nothing can be created (/proc)
        tempfile.TemporaryFile(dir=parent).close()
    except OSError as exc:
        raise OutputError(f"{path}: cannot write in {parent}: "
                          f"{exc.strerror or exc}") from None


def _create_temporary(directory: Path, name: str) -> tuple[int, str]:
    """(fd, path) of a new file beside ``name``, mode 0666 less the umask like any file
    the user creates (mkstemp's 0600 made emitted headers and snapshots unreadable
    to others whatever the umask); O_EXCL: never one that already exists."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        path = directory / f".{name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(path, flags, 0o666), str(path)
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {name}")


def _stage(directory: Path, name: str, write: Writer) -> tuple[str, Path]:
    """A temporary file in ``directory`` that ``write(binary file)`` has filled."""
    final = directory / name
    _refuse_replacing(final)
    try:
        fd, tmp = _create_temporary(directory, name)
    except OSError as exc:
        raise _cannot_write(final, exc) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
    except BaseException as exc:
        os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _cannot_write(final, exc) from None
        raise
    return tmp, final


def write_atomically(path: StrPath, write: Writer) -> Path:
    """Fill ``path`` by ``write(binary file)`` through a temporary renamed into place."""
    path = Path(path)
    tmp, final = _stage(output_directory(path.parent), path.name, write)
    _rename([(tmp, final)])
    return final


def write_text(path: StrPath, text: str) -> Path:
    """``text`` (UTF-8) at ``path``, written atomically: the one way the package
    writes a text output (reports, docs, golden files, cache records)."""
    data = text.encode("utf-8")
    return write_atomically(path, lambda fh: fh.write(data))


def _rename(staged: Sequence[tuple[str, Path]]) -> None:
    try:
        for tmp, final in staged:
            os.replace(tmp, final)
    except OSError as exc:
        for tmp, _ in staged:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise _cannot_write(final, exc) from None


def write_files_atomically(directory: StrPath, files: Mapping[str, str | bytes]) -> list[Path]:
    """Write every file or none: all go to temporaries first, then are renamed."""
    directory = output_directory(directory)
    staged = []
    try:
        for name, content in files.items():
            data = content.encode() if isinstance(content, str) else content
            # (_stage calls the writer at once: no late binding of data)
            staged.append(_stage(directory, name, lambda fh: fh.write(data)))
    except BaseException:
        for tmp, _ in staged:
            os.unlink(tmp)
        raise
    _rename(staged)
    return [final for _, final in staged]


def save_npz(path: StrPath, arrays: Mapping[str, ArrayLike]) -> Path:
    """``arrays`` as an uncompressed .npz at ``path``, written atomically."""
    import numpy as np

    # (numpy's stub types **kwds as if one could be allow_pickle)
    return write_atomically(path, lambda fh: np.savez(fh, **arrays))  # type: ignore[arg-type]
