"""A project FMU instantiated through fmpy with its log collected: the host the FMU tests share
(tests/test_fmu_compliance.py, tests/test_fmu_native.py)."""

from __future__ import annotations

from pathlib import Path


def logged_slave(md, folder: Path, instance: str, logging_on: bool = True):
    """(an instantiated fmpy FMU2Slave of the unzipped FMU in ``folder``, the list its log
    messages go to as (status, text)).  The callbacks stay alive with the slave."""
    import fmpy
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    messages: list[tuple[int, str]] = []

    def logger(_env, _instance, status, _category, message):
        messages.append((status, message.decode("utf-8", "replace")))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance)
    fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
    fmu.logged_callbacks = callbacks  # the C side keeps pointers to them
    return fmu, messages
