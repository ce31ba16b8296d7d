"""Time stepping of the discrete problem, in layers: options (:mod:`.options`), BDF
(:mod:`.bdf`), constraints (:mod:`.constraints`), the system of one time level
(:mod:`.system`), Newton (:mod:`.newton`), step-size policies (:mod:`.stepping`), the time
loop (:mod:`.loop`), checkpoints (:mod:`.checkpoint`, :mod:`.autosave`) and the solver
that wires them (:mod:`.runner`)."""

from ..errors import DataError, NewtonError
from .autosave import checkpointing
from .bdf import BDF, History, TimeLevel, bdf2_variable
from .checkpoint import CHECKPOINT_VERSION
from .newton import Newton
from .options import STEP_TOL, SolverOptions, Stats, steps_of
from .runner import Solver
from .system import LevelSystem

__all__ = ["BDF", "CHECKPOINT_VERSION", "STEP_TOL", "DataError", "History", "LevelSystem",
           "Newton", "NewtonError", "Solver", "SolverOptions", "Stats", "TimeLevel",
           "bdf2_variable", "checkpointing", "steps_of"]
