"""The hand-over between the clutch FMU's Python step and its compiled step
(``wetclutch_core.fmu_step``; docs/FMU.md, "Compiled steps"): a part of ``wetclutch_fmu_slave``,
which imports it after ``wetclutch_core_locator.load_core()``.
"""

from __future__ import annotations

from wetclutch_fmu_common import (
    NATIVE_ADDRESS,
    TIME_MATCH_RTOL,
)

from wetclutch_core.interface import INPUT_NAMES
from wetclutch_core.model import (
    StateLayout,
    pack_parameters,
)

try:  # the compiled doStep (docs/FMU.md, "Compiled steps"): imported here so that the build
    # bundles it and ships its numba cache; without it every step is taken in Python
    from wetclutch_core import fmu_step  # noqa: E402
    FMU_STEP_PROBLEM = ""
except Exception as _exc:  # pragma: no cover - numba without cfunc support, a broken cache
    fmu_step = None
    FMU_STEP_PROBLEM = repr(_exc)



class ClutchCompiledStep:
    """The hand-over to the compiled step (a mixin of ``WetClutchSlave``)."""

    # -- the compiled step (wetclutch_core.fmu_step; docs/FMU.md, "Compiled steps") ----------
    def _compiled_step(self, by_name: dict[str, int]):
        """The compiled doStep's arrays for this instance, or None (every step in Python:
        asked for with WETCLUTCH_FMU_PYTHON_STEP=1, or the compiled step is not available)."""
        if self._python_steps_asked():
            return None
        if fmu_step is None:
            self._event(f"compiled step not available ({FMU_STEP_PROBLEM}): every step in "
                        "Python")
            return None
        try:
            if sorted(self._input_names) != sorted(INPUT_NAMES):
                return None
            return fmu_step.CompiledStep(
                StateLayout(self._params.n_pairs).size, pack_parameters(self._params).size,
                [by_name[n] for n in INPUT_NAMES],
                self._out_vrs, self._out_idx, self._vr_power_loss, self._vr_engaged,
                self._hub_vrs, self._params.n_pairs, len(self._catalogue), TIME_MATCH_RTOL,
                self._coupled_step, self._metric_vrs)
        except Exception as exc:  # the steps stay in Python (correct, slower)
            self._event(f"compiled step not available ({exc!r}): every step in Python")
            return None

    def native_step(self) -> tuple[int, ...]:
        native = self._native
        if native is None:
            return ()
        return (NATIVE_ADDRESS, native.address, native.context_address)

    def _native_take_over(self) -> bool:
        stepper = self._stepper
        if (self._native is None or stepper is None or self._inputs_changed
                or self._applied_to is not stepper):
            return False
        self._native.arm(stepper, {n: self._values[n] for n in INPUT_NAMES},
                         float(self._values["engaged_slip_fraction"]), self._tracker)
        self._native_stepper = stepper
        return True

    def _native_give_back(self) -> None:
        stepper = self._native_stepper
        applied = self._native.pull(stepper, self._buf_control)
        self._tracker[:] = self._native.track  # the metric trackers (fmu_metrics)
        self._values.update(applied)
        self._stepper = stepper
        self._applied_to = stepper
        self._inputs_changed = False
        self._outputs = None
