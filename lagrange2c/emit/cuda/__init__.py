"""The CUDA target: the derived model as ``NAME.cu`` and ``NAME_cuda.h``.

    >>> from lagrange2c.emit.cuda import emit_cuda
    >>> src = emit_cuda(model, "out/")      # a Model (or its Equations); writes the files
    >>> src.files()                           # {"NAME.cu": ..., "NAME_cuda.h": ...}

The kernels compile with NVRTC to PTX (:mod:`lagrange2c.run.cuda`) and also as host
C99 (``emulation_files``), which is how their numerics are tested without a GPU.
See docs/cuda.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from os import PathLike
from typing import Protocol

from lagrange2c import __version__
from lagrange2c.emit import codegen
from lagrange2c.emit.cuda.printer import PARTIAL_WIDTH, STATUS_BITS, THREADS_PER_BLOCK, Kernel, context
from lagrange2c.ir.equations import Equations

EMULATION_HEADER = "l2c_host_emulation.h"

__all__ = [
    "CudaSource",
    "Kernel",
    "STATUS_BITS",
    "THREADS_PER_BLOCK",
    "PARTIAL_WIDTH",
    "emit_cuda",
    "cuda_source",
    "EMULATION_HEADER",
]


class _Derived(Protocol):
    """What emit_cuda reads of an ``api.Model`` (a later stage: not imported here)."""

    @property
    def equations(self) -> Equations: ...


@dataclass(frozen=True)
class CudaSource:
    name: str
    cu: str  # NAME.cu
    header: str  # NAME_cuda.h
    structs: str  # the structs of NAME_cuda.h alone (a cffi cdef)
    emulation: str  # NAME_emulation.c: each kernel as a host function
    kernels: tuple[Kernel, ...]
    evaluation: tuple[str, ...]  # the kernels of one evaluation, in launch order
    fused: tuple[str, ...]  # the passes run inside the pass before them (their flags set)
    sorted_arrays: tuple[str, ...]  # the arrays the passes read in cell order (d->sorted)

    def files(self) -> dict[str, str]:
        return {f"{self.name}.cu": self.cu, f"{self.name}_cuda.h": self.header}

    def emulation_files(self) -> dict[str, str]:
        """The sources of the host build: the .cu itself, included by the emulation."""
        return {
            **self.files(),
            EMULATION_HEADER: emulation_header(),
            f"{self.name}_emulation.c": self.emulation,
        }

    def emulation_cdef(self) -> str:
        return self.structs + "".join(
            f"void {self.name}_host_{k.name}(const {self.name}_device *d, size_t threads);\n"
            for k in self.kernels
        )


@lru_cache(maxsize=1)
def emulation_header() -> str:
    return codegen.environment().get_template("cuda/host_emulation.h.j2").render(version=__version__)


def cuda_source(eqs: Equations) -> CudaSource:
    codegen.emit(eqs)  # (the C target's checks of names and fields, and its printing, once)
    env = codegen.environment()
    ctx = context(eqs)
    structs = env.get_template("cuda/structs.h.j2").render(ctx)
    ctx["structs"] = structs
    return CudaSource(
        name=eqs.name,
        cu=env.get_template("cuda/model.cu.j2").render(ctx),
        header=env.get_template("cuda/model_cuda.h.j2").render(ctx),
        structs=structs,
        emulation=env.get_template("cuda/emulation.c.j2").render(ctx),
        kernels=ctx["kernels"],
        evaluation=ctx["evaluation"],
        fused=tuple(ctx["fused"]),
        sorted_arrays=tuple(ctx["sorted_arrays"]),
    )


def emit_cuda(model: Equations | _Derived, outdir: str | PathLike[str] | None = None) -> CudaSource:
    """The CUDA source of ``model`` (an ``api.Model`` or its ``Equations``); with
    ``outdir``, NAME.cu and NAME_cuda.h are also written there (atomically)."""
    eqs = model if isinstance(model, Equations) else model.equations
    src = cuda_source(eqs)
    if outdir is not None:
        from pathlib import Path

        from lagrange2c.fileio import write_files_atomically

        write_files_atomically(Path(outdir), src.files())
    return src
