"""One FMU instance for the project's master: an fmpy FMU2Slave with typed SSP start values,
log capture, and errors raised as :class:`~wetclutch_core.cosim.system.CosimError`."""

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
        self.fmu.setupExperiment(startTime=start_time)
        for var_name, value in start_values.items():
            self.set_value(var_name, value)
        self._check_errors("applying the start values")
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise CosimError(f"{self.name}: no variable {name!r}") from None

    def set_value(self, name: str, value: ParameterValue) -> None:
        """Apply one SSP parameter value (typed; units must be the FMU's, no conversion)."""
        var = self.variables.get(name)
        if var is None:
            raise CosimError(f"{self.name}: parameter {name!r} is not a variable of the FMU")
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
        if self._alive:
            self._alive = False
            try:
                self.fmu.terminate()
            finally:
                self.fmu.freeInstance()
