"""Time stepping of the discrete problem: the run loop (:mod:`.runner`)."""

from .runner import (
                     BDF,
                     CHECKPOINT_VERSION,
                     STEP_TOL,
                     DataError,
                     NewtonError,
                     Solver,
                     SolverOptions,
                     Stats,
                     bdf2_variable,
                     checkpointing,
                     steps_of,
)

__all__ = ["BDF", "CHECKPOINT_VERSION", "STEP_TOL", "DataError", "NewtonError", "Solver",
           "SolverOptions", "Stats", "bdf2_variable", "checkpointing", "steps_of"]
