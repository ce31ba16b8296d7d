"""MPI: detected from the launcher's environment, so that a serial run never imports
mpi4py."""

from __future__ import annotations

import os

#: Environment variables in which launchers give the number of ranks (Open MPI, MPICH
#: and Intel MPI's Hydra, Slurm).
SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS",
                  "SLURM_NTASKS")


def launched_size() -> int:
    """Number of ranks this process was started with (1 outside ``mpirun``)."""
    for var in SIZE_VARIABLES:
        v = os.environ.get(var)
        if v and v.isdigit():
            return int(v)
    return 1


def comm():
    """``MPI.COMM_WORLD`` (mpi4py), with a clear error if it is not installed."""
    try:
        from mpi4py import MPI
    except ImportError as exc:
        raise ImportError("the petsc backend needs mpi4py and petsc4py (see the README, "
                          "'Distributed runs')") from exc
    return MPI.COMM_WORLD


def rank() -> int:
    """This process's rank (0 outside ``mpirun``)."""
    return comm().rank if launched_size() > 1 else 0


def resolve_backend(name: str) -> str:
    """``"serial"`` or ``"petsc"`` for a ``SolverOptions.backend`` value: ``auto`` is
    ``petsc`` under ``mpirun`` with more than one rank, else ``serial``."""
    if name == "auto":
        return "petsc" if launched_size() > 1 else "serial"
    if name not in ("serial", "petsc"):
        raise ValueError(f"SolverOptions.backend = {name!r}: use auto, serial or petsc")
    return name
