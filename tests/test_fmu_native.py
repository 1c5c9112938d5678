"""Compiled steps (docs/FMU.md, "Compiled steps"): the FMU binary takes ordinary doSteps
without Python (the clutch: wetclutch_core.fmu_step; the pressure profile: built into the
binary), and they are the Python steps' numbers to the last bit.

Each FMU is run twice in this process through fmpy and the project's binary: as built, and with
WETCLUTCH_FMU_PYTHON_STEP=1 at instantiation (every step in Python).  The step counts come from
the FMU's own terminate message ("steps taken: N by the compiled step, M in Python").
"""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy_host import logged_slave  # noqa: E402

PYTHON_STEP = "WETCLUTCH_FMU_PYTHON_STEP"
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


@pytest.fixture(scope="module")
def unzipped(cosim_dist, tmp_path_factory) -> dict[str, tuple[Path, object]]:
    out = {}
    for name in ("wetclutch", "pressure_profile"):
        fmu = cosim_dist[f"{name}.fmu"]
        out[name] = (Path(extract(str(fmu), str(tmp_path_factory.mktemp(name)))),
                     read_model_description(str(fmu)))
    return out


class Run:
    """One FMU instance through fmpy with its log collected."""

    def __init__(self, unzipped, name: str, instance: str) -> None:
        folder, md = unzipped[name]
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.outputs = [v.valueReference for v in md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.fmu, self.messages = logged_slave(md, folder, instance)
        self.fmu.setDebugLogging(True, ["logEvents", "logStatusWarning", "logStatusError",
                                        "logStatusDiscard"])
        self.t = 0.0

    def initialize(self, integers: dict[str, int] | None = None) -> Run:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (integers or {}).items():
            self.fmu.setInteger([self.vr[name]], [value])
        self.fmu.exitInitializationMode()
        return self

    def set(self, **reals: float) -> None:
        self.fmu.setReal([self.vr[n] for n in reals], list(reals.values()))

    def get_all(self) -> np.ndarray:
        return np.array(self.fmu.getReal(self.outputs))

    def step(self, h: float = 1e-3, t: float | None = None) -> int:
        try:
            status = self.fmu.fmi2DoStep(self.fmu.component, self.t if t is None else t, h, 1)
        except FMICallException as exc:
            status = exc.status
        if status == OK and t is None:
            self.t += h
        return status

    def close(self) -> tuple[int, int]:
        """Terminate; (steps by the compiled step, steps in Python) from its message."""
        self.fmu.terminate()
        self.fmu.freeInstance()
        found = [re.search(r"steps taken: (\d+) by the compiled step, (\d+) in Python", m)
                 for _, m in self.messages]
        counts = [(int(f[1]), int(f[2])) for f in found if f]
        assert counts, self.messages[-5:]
        return counts[-1]


def clutch_inputs(k: int) -> dict[str, float]:
    """A rising and falling pressure, a load torque and an imposed output speed that change
    every step (each shaft mode uses one of the last two and ignores the other)."""
    p = 1.6e6 * min(1.0, k / 60.0) if k < 200 else 0.0
    return {"p_control": p, "T_load": 40.0 + 5.0 * np.sin(k / 7.0),
            "omega_out_ext": min(250.0, 0.5 * k)}


def run_clutch(unzipped, monkeypatch, python_only: bool, steps: int, shaft_mode: int,
               inputs=clutch_inputs) -> tuple[np.ndarray, tuple[int, int]]:
    if python_only:
        monkeypatch.setenv(PYTHON_STEP, "1")
    else:
        monkeypatch.delenv(PYTHON_STEP, raising=False)
    run = Run(unzipped, "wetclutch", f"clutch_{int(python_only)}").initialize(
        {"shaft_mode": shaft_mode})
    rows = []
    for k in range(steps):
        run.set(**inputs(k))
        if k % 3 == 0:  # a get between the set and the step: the outputs are refreshed
            rows.append(run.get_all())
        assert run.step() == OK, run.messages[-3:]
        rows.append(run.get_all())
    return np.array(rows), run.close()


@pytest.mark.parametrize("shaft_mode", [0, 1, 2], ids=["own_shaft", "imposed_speed",
                                                       "load_torque"])
def test_the_compiled_clutch_step_is_the_python_step_to_the_bit(unzipped, monkeypatch,
                                                               shaft_mode):
    steps = 300
    compiled, (native, python) = run_clutch(unzipped, monkeypatch, False, steps, shaft_mode)
    reference, (native_ref, python_ref) = run_clutch(unzipped, monkeypatch, True, steps,
                                                     shaft_mode)
    assert (native, python) == (steps - 1, 1)  # only the first step before it is armed
    assert (native_ref, python_ref) == (0, steps)
    assert np.all(np.isfinite(compiled))
    assert np.array_equal(compiled, reference)  # every output, after every set and step


def test_the_metric_outputs_through_a_lockup_are_the_same_on_both_paths(unzipped, monkeypatch):
    """lockup_time, lockup_energy, peak_torque and lockup_overshoot (folded in at the
    solver's accepted steps, wetclutch_core.fmu_metrics) through an engagement and the start
    of its release at 10 ms steps: the compiled step's values are the Python step's to the
    last bit, the clutch locks within the run and the overshoot is set at the release."""
    rows = {}
    for python_only in (False, True):
        if python_only:
            monkeypatch.setenv(PYTHON_STEP, "1")
        else:
            monkeypatch.delenv(PYTHON_STEP, raising=False)
        run = Run(unzipped, "wetclutch", f"lockup_{int(python_only)}").initialize()
        metrics = [run.vr[n] for n in ("lockup_time", "lockup_energy", "peak_torque",
                                       "lockup_overshoot")]
        got = []
        for k in range(140):  # the pressure steps up at 0.2 s and falls from 1.3 s on
            run.set(p_control=1.6e6 * (1.0 if k < 130 else (139 - k) / 10.0) if k >= 20
                    else 0.0)
            assert run.step(h=1e-2) == OK, run.messages[-3:]
            run.t = (k + 1) * 1e-2
            got.append(run.get_all().tolist() + run.fmu.getReal(metrics))
        rows[python_only] = np.array(got)
        native, python = run.close()
        assert (native, python) == ((0, 140) if python_only else (139, 1))
    assert np.array_equal(rows[False], rows[True])
    lockup, overshoot = rows[False][:, -4], rows[False][:, -1]
    assert lockup[0] == -1.0 and 0.2 < lockup[-1] < 1.3  # locked before the release
    assert np.all(overshoot[:130] == -1.0) and overshoot[-1] > 0.0  # set at the release


def test_an_input_to_warn_about_is_stepped_in_python_and_compiled_again(unzipped,
                                                                      monkeypatch):
    """omega_in above its warning threshold (interface envelope): those steps go through the
    Python step, the ones after it compiled again, with the same numbers as Python alone."""
    def inputs(k):
        return dict(clutch_inputs(k), omega_in=400.0 if 100 <= k < 110 else 250.0)

    compiled, (native, python) = run_clutch(unzipped, monkeypatch, False, 200, 2, inputs)
    reference, _ = run_clutch(unzipped, monkeypatch, True, 200, 2, inputs)
    assert python >= 11 and native >= 200 - python - 1 and native + python == 200
    assert np.array_equal(compiled, reference)


def _stepped(unzipped, monkeypatch, instance: str, steps: int) -> Run:
    """A clutch instance in load-torque mode after ``steps`` ordinary (compiled) steps."""
    monkeypatch.delenv(PYTHON_STEP, raising=False)
    run = Run(unzipped, "wetclutch", instance).initialize({"shaft_mode": 2})
    for k in range(steps):
        run.set(**clutch_inputs(k))
        assert run.step() == OK
    return run


def test_after_compiled_steps_the_fmi_checks_still_answer(unzipped, monkeypatch):
    run = _stepped(unzipped, monkeypatch, "checks", 20)
    # a doStep that answers fmi2Error puts the FMU into FMI 2.0's error state (every later
    # doStep refused until fmi2SetFMUstate or fmi2Reset): the state saved here, after the
    # compiled steps, is restored after each refusal, so that each is refused for its reason
    state = run.fmu.getFMUState()
    assert run.step(t=run.t + 0.5) == ERROR and "does not match" in run.messages[-1][1]
    assert run.step() == ERROR and "the error state" in run.messages[-1][1]
    run.fmu.setFMUState(state)
    assert run.step(h=0.0) == ERROR and "must be > 0" in run.messages[-1][1]
    run.fmu.setFMUState(state)
    run.fmu.freeFMUState(state)
    run.set(p_control=float("nan"))
    assert run.step() == DISCARD and "control pressure" in run.messages[-1][1]
    run.set(p_control=1.0e6)
    assert run.step() == OK
    native, python = run.close()
    assert native >= 19 and python >= 2


def test_a_state_saved_after_compiled_steps_replays_to_the_bit(unzipped, monkeypatch):
    run = _stepped(unzipped, monkeypatch, "replay", 200)
    state = run.fmu.getFMUState()
    t_saved = run.t

    def rest() -> np.ndarray:
        rows = []
        for k in range(200, 300):
            run.set(**clutch_inputs(k))
            assert run.step() == OK
            rows.append(run.get_all())
        return np.array(rows)

    first = rest()
    run.fmu.setFMUState(state)
    run.t = t_saved
    second = rest()
    run.fmu.freeFMUState(state)
    native, _ = run.close()
    assert native >= 290
    assert np.array_equal(first, second)


def run_profile(unzipped, monkeypatch, python_only: bool) -> tuple[np.ndarray, tuple]:
    if python_only:
        monkeypatch.setenv(PYTHON_STEP, "1")
    else:
        monkeypatch.delenv(PYTHON_STEP, raising=False)
    run = Run(unzipped, "pressure_profile", f"profile_{int(python_only)}").initialize()
    rows = []
    for _ in range(4200):
        assert run.step() == OK
        rows.append(run.get_all())
    return np.array(rows), run.close()


def test_the_built_in_pressure_profile_step_is_the_python_one(unzipped, monkeypatch):
    compiled, counts = run_profile(unzipped, monkeypatch, False)
    reference, counts_ref = run_profile(unzipped, monkeypatch, True)
    assert counts == (4199, 1) and counts_ref == (0, 4200)
    assert compiled.max() > 1e6 and compiled[-1, 0] == 0.0  # the whole trapezoid
    assert np.array_equal(compiled, reference)


def test_the_compiled_step_is_not_used_where_the_variable_says_python(unzipped, monkeypatch):
    """The diagnostic switch is read per instance: set to 1, the compiled step is not
    attached (and the binary says so in its log)."""
    monkeypatch.setenv(PYTHON_STEP, "1")
    run = Run(unzipped, "wetclutch", "switch").initialize()
    assert run.step() == OK
    messages = " ".join(m for _, m in run.messages)
    assert f"{PYTHON_STEP}=1" in messages
    assert run.close() == (0, 1)


# -- the compiled clutch step without an FMU around it ------------------------------------------
def _compiled(params, stepper):
    """A CompiledStep on a 16-slot buffer: inputs 0..4, torque and omega_out at 5 and 6,
    power loss and engaged at 7 and 8, the hub values (damping, inertia, time, load torque
    held, kinetic energy: fmu_step.N_HUB) at 9..13."""
    from wetclutch_core.fmu_step import CompiledStep
    from wetclutch_core.model import output_names

    names = output_names(params.n_pairs)
    step = CompiledStep(stepper.state.y.size, stepper._P.size, range(5), [5, 6],
                        [names.index("torque"), names.index("omega_out")], 7, 8,
                        [9, 10, 11, 12, 13], params.n_pairs, 16, 1e-9)
    call = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_double, ctypes.c_double, ctypes.c_void_p,
                            ctypes.c_void_p, ctypes.c_void_p)(step.address)
    return step, call


def test_the_compiled_step_alone_advances_like_the_stepper(params):
    from wetclutch_core.native_abi import CONTROL_NATIVE_STEPS, CONTROL_PENDING, TAKEN
    from wetclutch_core.solver import Stepper

    stepper = Stepper(params)
    stepper.set_inputs(0.0, 250.0, 313.15, T_load=0.0, shaft_mode=2)
    reference = Stepper(params)
    reference.set_inputs(0.0, 250.0, 313.15, T_load=0.0, shaft_mode=2)
    step, call = _compiled(params, stepper)
    step.arm(stepper, {"p_control": 0.0, "omega_in": 250.0, "T_oil": 313.15,
                       "omega_out_ext": 0.0, "T_load": 0.0}, 0.01)
    values = np.zeros(16)
    control = np.zeros(8, dtype=np.int64)
    for k in range(300):
        p, load = 1.6e6 * min(1.0, k / 100.0), 20.0 + k / 10.0
        values[:5] = (p, 250.0, 313.15, 0.0, load)
        control[CONTROL_PENDING] = 1
        assert call(k * 1e-3, 1e-3, step.context_address, values.ctypes.data,
                    control.ctypes.data) == TAKEN
        reference.set_inputs(p, 250.0, 313.15, T_load=load, shaft_mode=2)
        reference.state.t = k * 1e-3  # the communication point, as the FMU absorbs it
        reference.advance(k * 1e-3 + 1e-3)
        assert np.array_equal(step.y, reference.state.y)
    assert control[CONTROL_NATIVE_STEPS] == 300 and control[CONTROL_PENDING] == 0
    assert values[5] == reference.outputs()["torque"]
    w = reference.state.y[reference.layout.omega_out]  # hub_kinetic_energy: I_f w^2 / 2
    assert values[13] == 0.5 * params.I_f * w * w and values[13] > 0.0
    # out of the envelope's quiet band (omega_in): not taken, nothing changed
    before = step.y.copy()
    values[1] = 400.0
    control[CONTROL_PENDING] = 1
    assert call(0.3, 1e-3, step.context_address, values.ctypes.data,
                control.ctypes.data) != TAKEN
    assert np.array_equal(step.y, before) and control[CONTROL_PENDING] == 1
    # the hand-back gives the stepper the compiled state and the inputs it applied
    applied = step.pull(stepper, control)
    assert np.array_equal(stepper.state.y, reference.state.y)
    assert stepper.state.t == reference.state.t and applied["T_load"] == 20.0 + 29.9
    assert np.array_equal(stepper.inputs, reference.inputs)


def test_a_compiled_call_that_ended_in_an_exception_is_rolled_back(params):
    """numba returns 0 from a cfunc whose kernel raised, leaving BUSY set: the hand-back
    restores the snapshot of that call's start."""
    from wetclutch_core.native_abi import CONTROL_NATIVE_BUSY, TAKEN
    from wetclutch_core.solver import Stepper

    stepper = Stepper(params)
    step, _ = _compiled(params, stepper)
    step.arm(stepper, {"p_control": 0.0, "omega_in": 250.0, "T_oil": 313.15,
                       "omega_out_ext": 0.0, "T_load": 0.0}, 0.01)
    assert TAKEN != 0
    start = step.y.copy()
    step.snap_y[:] = start
    step.y[:] = np.nan  # as if a kernel had raised halfway through
    tracked = step.track.copy()  # the metric trackers (fmu_metrics) are rolled back too
    step.snap_track[:] = tracked
    step.track[:] = np.nan
    control = np.zeros(8, dtype=np.int64)
    control[CONTROL_NATIVE_BUSY] = 1
    step.pull(stepper, control)
    assert np.array_equal(stepper.state.y, start) and control[CONTROL_NATIVE_BUSY] == 0
    assert np.array_equal(step.track, tracked)


def test_the_study_names_the_fmus_switch():
    import sys

    from wetclutch_core.cosim import study

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fmu_src"))
    import wetclutch_fmu_common

    assert study.PYTHON_STEP_VARIABLE == wetclutch_fmu_common.PYTHON_STEP_VARIABLE == PYTHON_STEP


def test_both_compiled_steps_share_one_step_check_and_one_commit():
    """native_abi holds the part of the step protocol the clutch's and the drivetrain's
    compiled steps share (issue 29 item 26): which doStep may be taken without Python, and
    the commit that marks the buffer valid, the inputs applied and counts the call."""
    import inspect
    import math

    from wetclutch_core import fmu_step, shaft_kernel
    from wetclutch_core.native_abi import (
        CONTROL_NATIVE_STEPS,
        CONTROL_PENDING,
        CONTROL_REFRESHES,
        CONTROL_VALID,
        N_CONTROL,
        TAKEN,
        commit_step,
        steppable,
    )

    assert steppable(1.0, 1e-3, 1.0, 1e-9) and steppable(1e6 + 1e-4, 1e-3, 1e6, 1e-9)
    for t, h in ((1.0, 0.0), (1.0, -1e-3), (1.0, math.inf), (1.0, math.nan), (math.nan, 1e-3),
                 (1.0 + 1e-6, 1e-3)):
        assert not steppable(t, h, 1.0, 1e-9), (t, h)
    control = np.zeros(N_CONTROL + 1, dtype=np.int64)
    control[CONTROL_PENDING] = 1
    assert commit_step(control, True) == TAKEN and commit_step(control, False) == TAKEN
    assert commit_step(control, False) == TAKEN
    assert control[CONTROL_REFRESHES] == 1 and control[CONTROL_NATIVE_STEPS] == 2
    assert control[CONTROL_VALID] == 1 and control[CONTROL_PENDING] == 0
    for module in (fmu_step, shaft_kernel):
        source = inspect.getsource(module)
        assert "commit_step(control, refresh)" in source and "steppable(t, h" in source
        assert "control[CONTROL_NATIVE_STEPS]" not in source, module.__name__


def test_the_stepper_and_the_compiled_step_hold_inputs_by_one_rule():
    """packing.store_inputs is the one rule for the held input array (issue 29 item 26):
    make_inputs runs it as Python, the clutch's compiled step compiled; an input the shaft
    mode does not use is stored as 0, whatever was in the array before."""
    import inspect

    from wetclutch_core import fmu_step
    from wetclutch_core.interface import ShaftMode
    from wetclutch_core.packing import N_INPUTS, make_inputs, store_inputs

    for mode in ShaftMode:
        expected = make_inputs(1.2e6, 250.0, 313.15, 40.0, p_slope=3e6, t_ref=0.5, T_load=80.0,
                               shaft_mode=mode, p_lag0=2e5, t_lag=0.25)
        for run in (store_inputs, store_inputs.py_func):
            U = np.full(N_INPUTS, 7.0)
            run(U, 1.2e6, 250.0, 313.15, 40.0, 80.0, int(mode), 3e6, 0.5, 2e5, 0.25)
            assert np.array_equal(U, expected), (mode, run)
        assert (expected == 40.0).any() == (mode == ShaftMode.IMPOSED_SPEED)
        assert (expected == 80.0).any() == (mode == ShaftMode.LOAD_TORQUE)
    assert "store_inputs(U2, given[0]" in inspect.getsource(fmu_step)
