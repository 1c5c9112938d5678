"""The clutch FMU's metric outputs against ``simulate``'s metrics at several master steps.

docs/FMU.md, "Metric outputs", renders what :func:`measure` finds (``python
bench/bench_fmu_metrics.py --json docs/measurements.json`` records it as the
``bench_fmu_metrics`` entry); tests/test_fmu_metrics.py runs the same schedule.

The schedule (:func:`step_scenario`) is the one a master can give the FMU exactly through held
inputs: the control pressure 0, a step to the set's ``p_max`` at :data:`ONSET` (the actuator
lag, MODEL.md 11b, shapes the piston pressure) and a step back to 0 at :data:`RELEASE`, every
master step used dividing both.  For each master step the FMU runs it through
``fmpy.simulate_fmu``; beside its metric outputs (read at its own solver steps) stand what a
master reads from the communication points (:func:`sampled_metrics`).  :func:`tracking_cost`
times what tracking the metrics costs the core (``fmu_metrics.advance_stepper`` against
``Stepper.advance``).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from wetclutch_core.fmu_metrics import METRIC_OUTPUTS

#: the pressure steps (s): onset, release, end of the run
ONSET, RELEASE, T_END = 0.2, 1.5, 1.6
#: the master steps docs/FMU.md's table shows (s); each divides ONSET and RELEASE
MASTER_STEPS = (1e-3, 1e-2, 2.5e-2)


def slip_fraction() -> float:
    """The engaged band, as a share of omega_in, of MODEL.md 8 (``MetricDefinitions``): the
    FMU's ``engaged_slip_fraction`` start value and the rule a master applies to the sampled
    slip (``cosim.compare.master_metrics``)."""
    from wetclutch_core.metrics import MetricDefinitions

    return float(MetricDefinitions().slip_fraction)


def step_pressure(params: Any, t: float) -> float:
    """The schedule's control pressure at time ``t`` [Pa] (``p_max`` from ONSET to RELEASE)."""
    return float(params.p_max_nominal) if ONSET <= t + 1e-9 < RELEASE else 0.0


def step_scenario(params: Any):
    """The schedule as a core :class:`~wetclutch_core.scenarios.Scenario` (for ``simulate``)."""
    from wetclutch_core.scenarios import Scenario

    p = float(params.p_max_nominal)
    return Scenario(float(params.omega_in_nominal), float(params.T_oil_nominal), T_END,
                    np.array([0.0, ONSET, ONSET, RELEASE, RELEASE]),
                    np.array([0.0, 0.0, p, p, 0.0]), onset_time=ONSET, release_time=RELEASE,
                    label="pressure steps")


def fmpy_simulate(fmu: Path, params: Any, h: float) -> np.ndarray:
    """``fmpy.simulate_fmu`` of the schedule at master step ``h`` [s] (fmpy applies the
    pressure steps exactly: each is a repeated time of the input table, on the step grid);
    the result records torque, slip, omega_in and the metric outputs."""
    from fmpy import simulate_fmu

    p, w1, T = (float(params.p_max_nominal), float(params.omega_in_nominal),
                float(params.T_oil_nominal))
    rows = [(0.0, 0.0), (ONSET, 0.0), (ONSET, p), (RELEASE, p), (RELEASE, 0.0), (T_END, 0.0)]
    signals = np.array([(t, pc, w1, T) for t, pc in rows],
                       dtype=[("time", float), ("p_control", float), ("omega_in", float),
                              ("T_oil", float)])
    return simulate_fmu(str(fmu), stop_time=T_END, output_interval=h, input=signals,
                        output=["torque", "slip", "omega_in", *METRIC_OUTPUTS])


def sampled_metrics(result: np.ndarray) -> tuple[float, float]:
    """What a master reads from the communication points: (the first one after the onset with
    ``|slip| <= slip_fraction() * omega_in`` [s], the largest ``|torque|`` [N m])."""
    w1 = result["omega_in"][-1]
    hits = np.nonzero((result["time"] > ONSET)
                      & (np.abs(result["slip"]) <= slip_fraction() * w1))[0]
    if hits.size == 0:
        raise ValueError("the sampled slip never enters the engaged band: the clutch did not "
                         "lock up in the schedule")
    return float(result["time"][hits[0]]), float(np.max(np.abs(result["torque"])))


def master_step_row(fmu: Path, params: Any, h: float) -> dict[str, float]:
    """One master step's row: the FMU's four metric outputs at the end of the run and the two
    sampled figures (SI units)."""
    result = fmpy_simulate(fmu, params, h)
    row = {"master_step_s": h}
    row.update({name: float(result[name][-1]) for name in METRIC_OUTPUTS})
    row["sampled_lockup_time"], row["sampled_peak_torque"] = sampled_metrics(result)
    return row


def tracking_cost(params: Any, steps: int = 2000, repeat: int = 5,
                  h: float = 1e-3) -> dict[str, float]:
    """What tracking the metrics costs the core in the hard transient (full pressure from
    t = 0, ``steps`` communication steps of ``h``): the medians over ``repeat`` runs of the
    time per communication step of ``Stepper.advance`` and of ``fmu_metrics.advance_stepper``
    [s], and the accepted solver steps per communication step (each costs one output row)."""
    from wetclutch_core.fmu_metrics import advance_stepper, metric_columns, new_tracker
    from wetclutch_core.model import output_names
    from wetclutch_core.solver import Stepper

    columns = metric_columns(output_names(params.n_pairs))
    inputs = (float(params.p_max_nominal), float(params.omega_in_nominal),
              float(params.T_oil_nominal))

    def run(tracked: bool) -> tuple[float, int]:
        stepper, track = Stepper(params), new_tracker()
        stepper.set_inputs(*inputs)
        t0 = time.perf_counter()
        for k in range(1, steps + 1):
            if tracked:
                advance_stepper(stepper, k * h, track, slip_fraction(), columns)
            else:
                stepper.advance(k * h)
        return time.perf_counter() - t0, stepper.counters["accepted_steps"]

    run(True), run(False)  # warm-up: numba's cached code loads at the first call
    times: dict[bool, list[float]] = {True: [], False: []}
    accepted = 0
    for _ in range(repeat):  # alternating, so that the load hits both alike
        for tracked in (False, True):
            seconds, accepted = run(tracked)
            times[tracked].append(seconds)
    return {"plain_per_step_s": statistics.median(times[False]) / steps,
            "tracked_per_step_s": statistics.median(times[True]) / steps,
            "accepted_per_step": accepted / steps, "steps": steps, "repeat": repeat}


def measure(fmu: Path, params: Any = None, master_steps: tuple[float, ...] = MASTER_STEPS,
            repeat: int = 5) -> dict[str, Any]:
    """The ``bench_fmu_metrics`` entry: the reference (``simulate``'s metrics on the
    schedule), a row per master step (:func:`master_step_row`) and :func:`tracking_cost`."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.parameters import default_parameter_set_name, load_parameters
    from wetclutch_core.solver import simulate

    params = load_parameters() if params is None else params
    ref = compute_metrics(simulate(params, step_scenario(params)))
    reference = {"lockup_time": ref.engagement_time_s, "peak_torque": ref.peak_torque_Nm,
                 "lockup_energy": ref.energy_dissipated_J,
                 "lockup_overshoot": ref.lockup_overshoot_Nm}
    return {"fmu": Path(fmu).name, "parameter_set": default_parameter_set_name(),
            "schedule_s": [ONSET, RELEASE, T_END],
            "slip_fraction": slip_fraction(), "reference": reference,
            "rows": [master_step_row(fmu, params, h) for h in master_steps],
            "cost": tracking_cost(params, repeat=repeat)}
