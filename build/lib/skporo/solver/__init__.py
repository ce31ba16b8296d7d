"""Time stepping of the discrete problem, in layers: options (:mod:`.options`), BDF
(:mod:`.bdf`), constraints (:mod:`.constraints`), Newton (:mod:`.newton`), checkpoints
(:mod:`.checkpoint`) and the run loop that wires them (:mod:`.runner`)."""

from ..errors import DataError, NewtonError
from .bdf import BDF, History, TimeLevel, bdf2_variable
from .checkpoint import CHECKPOINT_VERSION, checkpointing
from .newton import Newton
from .options import STEP_TOL, SolverOptions, Stats, steps_of
from .runner import LevelSystem, Solver

__all__ = ["BDF", "CHECKPOINT_VERSION", "STEP_TOL", "DataError", "History", "LevelSystem",
           "Newton", "NewtonError", "Solver", "SolverOptions", "Stats", "TimeLevel",
           "bdf2_variable", "checkpointing", "steps_of"]
