"""Build files for an emitted model: CMake, a plain Makefile and pkg-config.

    >>> files = build_files("polytrope_2d", kinds=("cmake", "make"))
    >>> sorted(files)
    ['CMakeLists.txt', 'Makefile']

Each file builds ``libNAME.a`` and ``libNAME.so`` from ``NAME.c``/``NAME.h`` placed
beside it (``Model.write_c``).  The templates live in ``templates/`` and are
rendered with the environment of :mod:`lagrange2c.emit.codegen`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

from lagrange2c import __version__
from lagrange2c.emit.codegen import environment

#: The kinds of build file.
BuildKind = Literal["cmake", "make", "pkgconfig"]
#: kind -> (template, output file name; {name} is the model name)
KINDS: dict[str, tuple[str, str]] = {
    "cmake": ("CMakeLists.txt.j2", "CMakeLists.txt"),
    "make": ("Makefile.j2", "Makefile"),
    "pkgconfig": ("pkgconfig.pc.j2", "{name}.pc"),
}


def build_files(
    name: str,
    kinds: str | Sequence[BuildKind] = ("cmake", "make", "pkgconfig"),
    *,
    version: str = __version__,
    prefix: str = "/usr/local",
) -> dict[str, str]:
    """{file name: text} of the build files of model ``name`` for each kind in ``kinds``.

    ``version`` is the library version (CMake package and pkg-config); ``prefix`` the
    install prefix written into ``NAME.pc`` (``make install``/CMake rewrite it).
    """
    names: Sequence[str] = (
        [k.strip() for k in kinds.split(",") if k.strip()] if isinstance(kinds, str) else kinds
    )
    unknown = [k for k in names if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown build file kind(s) {', '.join(unknown)}; choose from {', '.join(KINDS)}")
    if not name.isidentifier():
        raise ValueError(f"model name {name!r} is not a C identifier")
    ctx = dict(name=name, NAME=name.upper(), version=version, prefix=prefix)
    env = environment()
    return {
        out.format(name=name): env.get_template(tpl).render(**ctx)
        for tpl, out in (KINDS[k] for k in dict.fromkeys(names))
    }
