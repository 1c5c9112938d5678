"""One FMU instance for the project's master: an fmpy FMU2Slave with typed SSP start values,
log capture, and errors raised as :class:`~wetclutch_core.cosim.system.CosimError`.

fmpy raises ``FMICallException`` for a call that returns fmi2Error (the project's FMUs do for a
parameter value they refuse, ``k_s = -1``): it is turned into a CosimError naming the
component, the variable, the value and the FMU's own message; an instance that fails while it
is being set up is freed before the error is raised.
"""

from __future__ import annotations

from pathlib import Path

from wetclutch_core.cosim.system import CosimError, ParameterValue

#: Log messages kept per instance (the newest; enough to name the cause of a failure).
KEPT_MESSAGES = 50


class FmuInstance:
    """An fmpy FMU2Slave with typed start values, log capture and FMU-state helpers."""

    def __init__(self, name: str, fmu: Path, workdir: Path,
                 start_values: dict[str, ParameterValue], start_time: float = 0.0) -> None:
        import fmpy
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.name = name
        self.md = read_model_description(str(fmu), validate=False)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(_env, _instance, status, _category, message):
            self.messages.append((int(status), message.decode("utf-8", "replace")))
            del self.messages[:-KEPT_MESSAGES]

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        unzip = Path(workdir) / f"{name}_unzipped"
        if not unzip.is_dir():
            extract(str(fmu), str(unzip))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self._alive = True
        self._initialized = False
        try:
            self._set_up(start_values, start_time)
        except BaseException:
            self.close()
            raise

    def _set_up(self, start_values: dict[str, ParameterValue], start_time: float) -> None:
        """Experiment, start values, initialization mode (FMI 2.0 sec. 4.2.4)."""
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.setupExperiment(startTime=start_time)
        except FMICallException as exc:
            raise CosimError(f"{self.name}: fmi2SetupExperiment(startTime = {start_time!r}) "
                             f"failed (status {exc.status}): {self._last_message()}") from None
        for var_name, value in start_values.items():
            self.set_value(var_name, value)
        self._check_errors("applying the start values")
        try:
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
        except FMICallException as exc:
            raise CosimError(f"{self.name}: initialization failed (status {exc.status}): "
                             f"{self._last_message()}") from None
        self._initialized = True

    def _last_message(self) -> str:
        """The FMU's newest message of status warning or worse (else its newest message)."""
        bad = [m for s, m in self.messages if s >= 1]
        return (bad or [m for _, m in self.messages] or ["no message"])[-1]

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise CosimError(f"{self.name}: no variable {name!r}") from None

    def set_value(self, name: str, value: ParameterValue) -> None:
        """Apply one SSP parameter value (typed; units must be the FMU's, no conversion);
        CosimError when the FMU refuses it."""
        from fmpy.fmi1 import FMICallException

        var = self.variables.get(name)
        if var is None:
            raise CosimError(f"{self.name}: parameter {name!r} is not a variable of the FMU")
        try:
            self._set_typed(var, name, value)
        except FMICallException as exc:
            unit = f" {value.unit}" if value.unit else ""
            raise CosimError(f"{self.name}: the FMU refused the parameter {name} = "
                             f"{value.value}{unit} (status {exc.status}): "
                             f"{self._last_message()}") from None

    def _set_typed(self, var, name: str, value: ParameterValue) -> None:
        vr = [var.valueReference]
        if value.type == "Real":
            if value.unit and var.unit and value.unit != var.unit:
                raise CosimError(f"{self.name}.{name}: value in {value.unit}, the FMU wants "
                                 f"{var.unit} (no unit conversion)")
            self.fmu.setReal(vr, [float(value.value)])
        elif value.type == "Integer":
            self.fmu.setInteger(vr, [int(value.value)])
        elif value.type == "Boolean":
            text = str(value.value).strip().lower()
            if text not in ("true", "false", "1", "0"):
                raise CosimError(f"{self.name}.{name}: Boolean value {value.value!r}")
            self.fmu.setBoolean(vr, [text in ("true", "1")])
        elif value.type == "Enumeration":
            items = {i.name: int(i.value) for i in var.declaredType.items} \
                if var.declaredType is not None else {}
            if value.value not in items:
                raise CosimError(f"{self.name}.{name}: {value.value!r} is not an item of "
                                 f"{sorted(items)}")
            self.fmu.setInteger(vr, [items[value.value]])
        else:
            raise CosimError(f"{self.name}.{name}: parameter type {value.type} not supported")

    def _check_errors(self, what: str) -> None:
        bad = [m for s, m in self.messages if s >= 3]
        if bad:
            raise CosimError(f"{self.name}: {what} was rejected: {bad[-1]}")

    def do_step(self, t: float, h: float) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as exc:
            reason = self.messages[-1][1] if self.messages else "no message"
            raise CosimError(f"{self.name}: doStep at t = {t:.6g} s, h = {h:g} s failed "
                             f"(status {exc.status}): {reason}") from None

    def close(self) -> None:
        """Terminate (once initialized) and free the instance; idempotent."""
        if self._alive:
            self._alive = False
            try:
                if self._initialized:
                    self.fmu.terminate()
            finally:
                self.fmu.freeInstance()
