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
RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK")


def launched_size() -> int:
    """The number of ranks the MPI launcher started (1 outside one)."""
    for var in SIZE_VARIABLES:
        value = os.environ.get(var, "")
        if value.isdigit():
            return int(value)
    return 1


def launched_rank() -> int:
    """This process's rank as the launcher numbered it (0 outside one)."""
    for var in RANK_VARIABLES:
        value = os.environ.get(var, "")
        if value.isdigit():
            return int(value)
    return 0


def quiet_other_ranks():
    """On every rank but 0 of a launch, stdout and stderr to the null device, before a
    command prints anything: the scene file is read and checked on every rank, and a
    bad one (or a bad value) must be one line, not one a rank."""
    if launched_size() > 1 and launched_rank() > 0:
        sys.stdout = sys.stderr = open(os.devnull, "w")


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
        quiet_other_ranks()  # (one rank says it)
        raise NotSupportedError("this process is one of several MPI ranks, but mpi4py is not "
                                "installed: pip install 'lagrange2c[mpi]'") from None
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        return serial
    if comm.rank > 0 and sys.stdout is sys.__stdout__:  # (a launcher that set no rank variable)
        sys.stdout = sys.stderr = open(os.devnull, "w")

    def abort_all(kind, value, trace):  # (a bug's traceback, on the real stderr of any rank)
        traceback.print_exception(kind, value, trace, file=sys.__stderr__)
        comm.Abort(1)

    sys.excepthook = abort_all
    from lagrange2c.parallel.runner import run_scene_distributed

    return functools.partial(run_scene_distributed, comm)
