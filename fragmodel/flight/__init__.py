"""6DOF flight of a tumbling fragment (report sections 2.2 and 3.3) and the 1DOF model (Appendix C).

Public API: :class:`Body`, the aerodynamic models (a :class:`fragmodel.aero.table.CoefficientTable`,
:class:`ConstantDrag`, :class:`NoAero`), :class:`FlightConfig` with its parts, :class:`InitialState`,
:func:`fly` and :func:`fly_batch`.

Modules: ``body`` (Body), ``config`` (FlightConfig and its parts), ``results`` (FlightResult,
BatchResult), ``batch`` (fly, fly_batch), ``pool`` (worker pools, progress bar), ``marshal``
(kernel inputs, chunk runners), ``kernels`` and ``lanes`` (compiled), ``state`` (state layout),
``toml`` (the TOML sections), ``onedof`` (Appendix C), ``reference`` (pure-Python cross-check).
The analytic models live in :mod:`fragmodel.aero.analytic`.
"""

from fragmodel.aero.analytic import ConstantDrag, LinearCoefficients, NoAero
from fragmodel.flight.batch import fly, fly_batch
from fragmodel.flight.body import Body
from fragmodel.flight.config import (
    EnvironmentConfig,
    FlightConfig,
    IntegratorConfig,
    StepControl,
    StopConditions,
)
from fragmodel.flight.results import HISTORY_COLUMNS, BatchResult, FlightResult
from fragmodel.flight.state import STATE_GROUPS, STATE_SIZE, STOP_REASONS, InitialState

__all__ = [
    "Body",
    "ConstantDrag",
    "NoAero",
    "LinearCoefficients",
    "EnvironmentConfig",
    "IntegratorConfig",
    "StepControl",
    "StopConditions",
    "FlightConfig",
    "FlightResult",
    "BatchResult",
    "InitialState",
    "fly",
    "fly_batch",
    "STATE_SIZE",
    "STOP_REASONS",
    "STATE_GROUPS",
    "HISTORY_COLUMNS",
]
