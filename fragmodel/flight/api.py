"""Former home of the flight API, now a re-export for the importers not yet moved (it goes).

Import from :mod:`fragmodel.flight` (or the modules: ``body``, ``config``, ``results``, ``batch``,
``pool``, ``marshal``; the analytic aerodynamic models from :mod:`fragmodel.aero.analytic`).
"""

from fragmodel.aero.analytic import ConstantDrag, LinearCoefficients, NoAero
from fragmodel.flight.batch import KERNELS, PARALLEL, fly, fly_batch
from fragmodel.flight.body import Body
from fragmodel.flight.config import (
           EnvironmentConfig,
           FlightConfig,
           IntegratorConfig,
           StepControl,
           StopConditions,
)
from fragmodel.flight.pool import pool_start_method, progress_bar, shutdown_pool
from fragmodel.flight.results import HISTORY_COLUMNS, BatchResult, FlightResult
from fragmodel.flight.state import STATE_GROUPS

__all__ = ["Body", "ConstantDrag", "NoAero", "LinearCoefficients", "EnvironmentConfig", "IntegratorConfig",
           "StepControl", "StopConditions", "FlightConfig", "FlightResult", "BatchResult", "fly", "fly_batch",
           "STATE_GROUPS", "HISTORY_COLUMNS", "shutdown_pool", "pool_start_method", "progress_bar", "KERNELS",
           "PARALLEL"]
