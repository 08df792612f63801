"""Whether this process is one of several MPI ranks, and the scene runner for it.

The launcher's environment says so before MPI is touched (importing mpi4py starts
MPI, which a serial run should not pay for or depend on): MPICH's and Intel MPI's
Hydra set PMI_SIZE, Open MPI sets OMPI_COMM_WORLD_SIZE.
"""

from __future__ import annotations

import functools
import os
import sys
import traceback

from lagrange2c.errors import NotSupportedError

SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE")


def launched_size() -> int:
    """The number of ranks the MPI launcher started (1 outside one)."""
    for var in SIZE_VARIABLES:
        value = os.environ.get(var, "")
        if value.isdigit():
            return int(value)
    return 1


def scene_runner(serial):
    """``serial`` (run_scene) in a serial process; on P > 1 ranks the distributed
    runner.  The ranks other than 0 then print nothing (their stdout and stderr go
    to the null device): every rank reaches the same result, rank 0 reports it.  An
    unexpected exception on any rank aborts them all rather than leave the others
    waiting in a collective."""
    if launched_size() <= 1:
        return serial
    try:
        from mpi4py import MPI
    except ImportError:
        if os.environ.get("PMI_RANK", os.environ.get("OMPI_COMM_WORLD_RANK", "0")) != "0":
            sys.stderr = open(os.devnull, "w")  # (one rank says it)
        raise NotSupportedError("this process is one of several MPI ranks, but mpi4py is not "
                                "installed: pip install 'lagrange2c[mpi]'") from None
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        return serial
    if comm.rank > 0:
        sys.stdout = sys.stderr = open(os.devnull, "w")

    def abort_all(kind, value, trace):  # (a bug's traceback, on the real stderr of any rank)
        traceback.print_exception(kind, value, trace, file=sys.__stderr__)
        comm.Abort(1)

    sys.excepthook = abort_all
    from lagrange2c.parallel.runner import run_scene_distributed

    return functools.partial(run_scene_distributed, comm)
