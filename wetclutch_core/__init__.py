"""wetclutch_core: the wet multi-disc clutch model of Li et al. (Appl. Sci. 2024, 14, 7751).

Quick use::

    from wetclutch_core import load_parameters, paper_scenario, simulate, compute_metrics
    params = load_parameters()                 # default parameter set
    result = simulate(params, paper_scenario(rpm=2488, pressure_mpa=1.6))
    print(compute_metrics(result))
"""

import sys as _sys

from wetclutch_core import _jit

#: set while the package loads for the ``wetclutch`` command (numba takes 0.3-1 s): a Ctrl-C
#: then ends the command as ``cli.main`` does (exit 130, one line), not with a traceback
#: through numba's import.  Only for the console script: a Python session keeps its own
#: KeyboardInterrupt.
_deferred = (_jit.defer_interrupt()
             if (getattr(_sys, "argv", None) or [""])[0].endswith("/wetclutch") else None)

_jit.install()  # before any kernel module is imported: see _jit's docstring

from wetclutch_core.metrics import Metrics, compute_metrics  # noqa: E402
from wetclutch_core.parameters import (  # noqa: E402
    ClutchParameters,
    ParameterError,
    available_parameter_sets,
    load_parameters,
)
from wetclutch_core.scenarios import Scenario, paper_scenario  # noqa: E402
from wetclutch_core.solver import (  # noqa: E402
    SimulationResult,
    SolverError,
    SolverOptions,
    Stepper,
    StepperState,
    simulate,
)

if _deferred is not None:
    _deferred.end()

__version__ = "0.1.0"

__all__ = [
    "ClutchParameters", "Metrics", "ParameterError", "Scenario", "SimulationResult",
    "SolverError", "SolverOptions", "Stepper", "StepperState", "available_parameter_sets",
    "compute_metrics", "load_parameters", "paper_scenario", "simulate", "__version__",
]
