"""Compliance suite of wetclutch.fmu: validate, drive the FMI 2.0 CS state machine by hand,
compare with the core, replay saved states, run it from a C host.

The FMU is built once per session into a temporary folder (``build_fmu.build_all``,
the ``cosim_dist`` fixture of tests/conftest.py).
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmu_src"))

from wetclutch_fmu_slave import default_parameters  # noqa: E402

import build_fmu  # noqa: E402
from wetclutch_core.interface import ShaftMode  # noqa: E402
from wetclutch_core.metrics import first_crossing_below  # noqa: E402
from wetclutch_core.parameters import FRICTION_LAWS, fields_info  # noqa: E402
from wetclutch_core.scenarios import nominal_scenario  # noqa: E402
from wetclutch_core.solver import simulate  # noqa: E402

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy_host import logged_slave  # noqa: E402

WARNING, DISCARD, ERROR, FATAL = 1, 2, 3, 4
LAST_SUCCESSFUL_TIME, TERMINATED = 2, 3  # fmi2StatusKind fmi2LastSuccessfulTime, fmi2Terminated


@pytest.fixture(scope="session")
def fmu_path(cosim_dist) -> Path:
    """The clutch FMU of the session's build of every artefact (tests/conftest.py: built and
    validated once, not once per file)."""
    return cosim_dist["wetclutch.fmu"]


@pytest.fixture(scope="session")
def unzipped(fmu_path, tmp_path_factory) -> Path:
    return Path(extract(str(fmu_path), str(tmp_path_factory.mktemp("unzipped"))))


@pytest.fixture(scope="session")
def md(fmu_path):
    return read_model_description(str(fmu_path))


def call_status(function, *args) -> int:
    """The FMI status of a raw fmpy call (fmpy raises for discard, error and fatal)."""
    try:
        return function(*args)
    except FMICallException as exc:
        return exc.status


class Instance:
    """An fmpy FMU2Slave whose log messages are collected in ``messages`` (status, text)."""

    def __init__(self, md, unzipped: Path, name: str = "clutch", logging_on: bool = True) -> None:
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu, self.messages = logged_slave(md, unzipped, name, logging_on)
        self.t = 0.0

    def initialize(self, **reals) -> Instance:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in reals.items():
            self.set(name, value)
        self.fmu.exitInitializationMode()
        return self

    def set(self, name: str, value: float) -> None:
        self.fmu.setReal([self.vr[name]], [value])

    def set_status(self, name: str, value: float) -> int:
        """fmi2SetReal of one value; the FMI status it returned."""
        return call_status(self.fmu.fmi2SetReal, self.fmu.component,
                           (ctypes.c_uint * 1)(self.vr[name]), 1, (ctypes.c_double * 1)(value))

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def step(self, h: float) -> int:
        """doStep from the instance's time; returns the FMI status (0 ok, 2 discard, ...)."""
        status = call_status(self.fmu.fmi2DoStep, self.fmu.component, self.t, h, 1)
        if status == 0:
            self.t += h
        return status

    def run(self, t_end: float, h: float, names: tuple[str, ...]) -> np.ndarray:
        n = int(round((t_end - self.t) / h))
        rows = []
        for _ in range(n):
            assert self.step(h) == 0, self.messages[-3:]
            rows.append(self.get(*names))
        return np.array(rows)

    def statuses(self) -> set[int]:
        return {s for s, _ in self.messages}

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_fmu_passes_fmpy_validation_and_the_fmi2_schema(fmu_path):
    assert fmpy.validation.validate_fmu(str(fmu_path)) == []
    assert build_fmu.validate_xsd(fmu_path) == []


def test_model_description_is_complete(md):
    cs = md.coSimulation
    assert cs.modelIdentifier == "wetclutch"
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate
    assert (md.defaultExperiment.startTime, md.defaultExperiment.stopTime,
            md.defaultExperiment.stepSize) == ("0.0", "4.0", "0.001")
    assert "wetclutch" in md.generationTool and "PythonFMU" in md.generationTool
    assert {"logStatusError", "logStatusDiscard", "logEvents"} <= {c.name for c in md.logCategories}
    units = {u.name: [d.name for d in u.displayUnits] for u in md.unitDefinitions}
    assert {"rpm", "degC", "MPa", "mm"} <= {d for ds in units.values() for d in ds}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
    by_name = {v.name: v for v in md.modelVariables}
    defaults = default_parameters()
    for f in fields_info():
        v = by_name[f.name]
        assert v.causality == "parameter"
        assert v.variability == ("tunable" if f.metadata.get("tunable", True) else "fixed")
        expected = getattr(defaults, f.name)
        if f.name == "friction_law":
            # an Integer code (libcosim and ecos cannot set an FMI Enumeration)
            assert v.type == "Integer" and int(v.start) == FRICTION_LAWS[expected]
            assert (int(v.min), int(v.max)) == (min(FRICTION_LAWS.values()),
                                                max(FRICTION_LAWS.values()))
            assert all(f"{name} = {code}" in v.description
                       for name, code in FRICTION_LAWS.items())
        else:
            assert float(v.start) == float(expected), f.name  # exact round trip
    n = defaults.n_pairs
    for name in ["torque", "torque_friction", "torque_viscous", "omega_out", "slip", "U_gd",
                 "clamp_force", "power_loss", "energy_dissipated", "engaged"] + \
            [f"gap[{i}]" for i in range(n + 1)] + [f"x[{i}]" for i in range(n + 1)]:
        assert by_name[name].causality == "output", name
    assert by_name["p_control"].displayUnit == "MPa" and by_name["omega_in"].displayUnit == "rpm"
    assert by_name["T_oil"].displayUnit == "degC" and by_name["gap[0]"].displayUnit == "mm"
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert [u.variable for u in md.initialUnknowns] == outputs


def test_paper_input_file_is_the_paper_pressure_profile():
    data = np.genfromtxt(ROOT / "ssp" / "inputs" / "paper_scenario.csv", delimiter=",",
                         names=True)
    scenario = nominal_scenario(default_parameters())
    probe = np.linspace(0.0, scenario.t_end, 4001)
    np.testing.assert_allclose(np.interp(probe, data["time"], data["p_control"]),
                               scenario.pressure(probe), rtol=0, atol=1e-6)
    assert np.all(data["omega_in"] == scenario.omega_in) and np.all(data["T_oil"] == scenario.T_oil)


def test_paper_scenario_through_fmpy_matches_the_core(fmu_path):
    inputs = np.genfromtxt(ROOT / "ssp" / "inputs" / "paper_scenario.csv", delimiter=",",
                           names=True)
    res = simulate_fmu(str(fmu_path), input=inputs, output_interval=1e-3,
                       output=["slip", "U_gd"] + [f"gap[{i}]" for i in range(9)])
    scenario = nominal_scenario(default_parameters())
    core = simulate(default_parameters(), scenario)
    t = res["time"]
    assert len(t) == 4001
    level = 0.01 * scenario.omega_in
    t_e_core = first_crossing_below(core.times, np.abs(core["slip"]), level, scenario.onset_time)
    t_e_fmu = first_crossing_below(t, np.abs(res["slip"]), level, scenario.onset_time)
    assert abs(t_e_fmu - t_e_core) <= 0.005 * t_e_core
    # quasi-static phase (locked): pointwise comparison is meaningful
    engaged = (t >= t_e_core + 0.1) & (t <= scenario.release_time)
    for g in range(9):
        ref = np.interp(t, core.times, core[f"gap_{g}"])
        fmu = res[f"gap[{g}]"]
        np.testing.assert_allclose(fmu[engaged], ref[engaged], rtol=1e-3, atol=1e-9)
        assert abs(fmu[-1] - ref[-1]) <= 0.01 * core.params.h_o  # separated gaps at 4 s
    assert res["U_gd"][-1] == pytest.approx(core["U_gd"][-1], rel=5e-3)


def test_state_machine_by_hand_with_every_variable_type(md, unzipped):
    inst = Instance(md, unzipped)
    fmu, vr = inst.fmu, inst.vr
    assert inst.step(1e-3) == ERROR  # before initialization: refused (FMI 2.0 4.2.4)
    assert "not allowed in instantiated" in inst.messages[-1][1]
    # a doStep that answered fmi2Error puts the FMU into FMI 2.0's error state: every later
    # doStep is refused (naming the first error) until fmi2SetFMUstate or fmi2Reset
    assert inst.step(1e-3) == ERROR and "the error state" in inst.messages[-1][1]
    assert "not allowed in instantiated" in inst.messages[-1][1]
    fmu.reset()  # out of the error state: a fresh instance, instantiated
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setInteger([vr["shaft_mode"]], [int(ShaftMode.OWN)])
    fmu.setInteger([vr["friction_law"]], [FRICTION_LAWS["stribeck"]])
    fmu.setReal([vr["T_r"]], [400.0])
    assert fmu.getInteger([vr["friction_law"], vr["n_pairs"]]) == [1, 8]
    assert fmu.getInteger([vr["shaft_mode"]]) == [0]
    assert fmu.getBoolean([vr["engaged"]]) == [False]
    assert fmu.getReal([vr["T_r"]]) == [400.0]
    fmu.exitInitializationMode()
    for _ in range(50):
        assert inst.step(2e-3) == 0
    torque, = inst.get("torque")
    assert torque > 0.0
    # illegal calls: fmi2Error with a reason logged, nothing changed, never fmi2Fatal
    assert inst.set_status("torque", 1.0) == ERROR
    assert "is an output" in inst.messages[-1][1]
    assert inst.set_status("R_o", 0.2) == ERROR
    assert "fixed parameter" in inst.messages[-1][1] and inst.get("R_o") != [0.2]
    n_pairs = (ctypes.c_uint * 1)(vr["n_pairs"])
    assert call_status(fmu.fmi2SetInteger, fmu.component, n_pairs, 1,
                       (ctypes.c_int * 1)(9)) == ERROR
    assert fmu.getInteger([vr["n_pairs"]]) == [8]
    # each refused doStep below puts the FMU into the error state: the state saved before
    # them is restored after each one, so that each is refused for its own reason
    state = fmu.getFMUstate()
    assert inst.step(0.0) == ERROR and "must be > 0" in inst.messages[-1][1]
    assert inst.step(1e-3) == ERROR and "the error state" in inst.messages[-1][1]
    fmu.setFMUstate(state)
    assert inst.step(-1e-3) == ERROR and "must be > 0" in inst.messages[-1][1]
    fmu.setFMUstate(state)
    assert call_status(fmu.fmi2DoStep, fmu.component, inst.t + 0.5, 1e-3, 1) == ERROR
    assert "does not match" in inst.messages[-1][1]
    fmu.setFMUstate(state)
    fmu.freeFMUstate(state)
    # an invalid input is held with a warning; every doStep is discarded until it is valid
    assert inst.set_status("p_control", math.nan) == WARNING
    assert inst.messages[-1][0] == WARNING and "not a finite number" in inst.messages[-1][1]
    assert inst.step(1e-3) == DISCARD and "control pressure" in inst.messages[-1][1]
    inst.set("p_control", 1.6e6)
    assert inst.set_status("T_oil", -5.0) == WARNING
    assert "outside the envelope" in inst.messages[-1][1]
    assert inst.step(1e-3) == DISCARD and "oil temperature" in inst.messages[-1][1]
    t_status = ctypes.c_double()
    fmu.fmi2GetRealStatus(fmu.component, LAST_SUCCESSFUL_TIME, ctypes.byref(t_status))
    assert t_status.value == pytest.approx(inst.t)
    assert fmu.getBooleanStatus(TERMINATED)  # after a discard: cannot go on by itself
    inst.set("T_oil", 313.15)
    assert inst.step(1e-3) == 0  # valid again
    assert not fmu.getBooleanStatus(TERMINATED)
    fmu.setReal([vr["T_r"]], [300.0])  # tunable: accepted in step mode
    assert inst.get("T_r") == [300.0]
    assert inst.get("torque") != [torque]
    # reset: a fresh instance from the start values, usable again
    fmu.reset()
    inst.t = 0.0
    inst.initialize()
    assert fmu.getInteger([vr["friction_law"]]) == [int(md_start(md, "friction_law"))]
    assert inst.step(1e-3) == 0 and inst.get("x[0]")[0] != 0.0
    fmu.terminate()
    assert inst.step(1e-3) == ERROR  # after terminate
    assert "call fmi2Reset first" in inst.messages[-1][1]  # not "ExitInitializationMode"
    fmu.freeInstance()
    assert FATAL not in inst.statuses()


def test_errors_reach_the_logger_with_debug_logging_off(md, unzipped):
    inst = Instance(md, unzipped, "quiet", logging_on=False).initialize()
    assert inst.step(1e-3) == 0
    assert inst.messages == []  # fmi2OK messages (logEvents) only with debug logging on
    assert inst.set_status("k_s", -1.0) == ERROR
    assert inst.messages[-1] == (ERROR, inst.messages[-1][1]) and "k_s" in inst.messages[-1][1]
    assert inst.set_status("p_control", math.nan) == WARNING
    assert inst.messages[-1][0] == WARNING
    assert inst.step(1e-3) == DISCARD and inst.messages[-1][0] == DISCARD
    inst.fmu.setDebugLogging(True, ["logEvents"])
    inst.set("p_control", 1.0e6)
    assert inst.step(1e-3) == 0
    inst.close()
    assert any(s == 0 and "terminated at t" in m for s, m in inst.messages)  # logEvents on
    with pytest.raises(FMICallException):
        Instance(md, unzipped, "bad_category").fmu.setDebugLogging(True, ["noSuchCategory"])


def md_start(md, name: str) -> str:
    return next(v.start for v in md.modelVariables if v.name == name)


NAMES = ("torque", "omega_out", "gap[0]", "gap[1]", "gap[8]", "x[0]", "energy_dissipated")


@pytest.mark.parametrize("starts", [{}, {"pressure_lag": 0.065}], ids=["default", "lag"])
def test_saved_state_replays_bit_identically(md, unzipped, starts):
    """Also with the actuator lag on (MODEL.md 11b): its memory is part of the state."""
    inst = Instance(md, unzipped).initialize(**starts)
    inst.run(0.25, 1e-3, NAMES)  # mid-engagement: the stiffest phase
    fmu = inst.fmu
    state = fmu.getFMUstate()
    t_saved = inst.t
    reference = inst.run(0.3, 1e-3, NAMES)
    fmu.setFMUstate(state)
    inst.t = t_saved
    assert np.array_equal(inst.run(0.3, 1e-3, NAMES), reference)
    serialized = fmu.serializeFMUstate(state)
    fmu.freeFMUstate(state)
    other = Instance(md, unzipped, "restored").initialize()
    restored = other.fmu.deSerializeFMUstate(serialized)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    other.t = t_saved
    assert np.array_equal(other.run(0.3, 1e-3, NAMES), reference)
    for i in (inst, other):
        assert FATAL not in i.statuses()
        i.close()


def test_deserializing_bytes_that_are_no_state_is_an_error_at_once(md, unzipped):
    """fmi2DeSerializeFMUstate validates (FMI 2.0 sec. 2.1.8): bytes that are not a state this
    FMU serialized give fmi2Error with the reason, not a state that fails only at
    fmi2SetFMUstate; a real serialized state still deserializes."""
    inst = Instance(md, unzipped, "garbage").initialize()
    for garbage in (b"not a state", b'{"format": "another-fmu-state"}', b"\xff\xfe", b""):
        assert call_status(inst.fmu.deSerializeFMUstate, garbage) == ERROR, garbage
        assert "not a serialized state of this FMU" in inst.messages[-1][1], garbage
    state = inst.fmu.getFMUstate()
    restored = inst.fmu.deSerializeFMUstate(inst.fmu.serializeFMUstate(state))
    inst.fmu.setFMUstate(restored)
    for handle in (state, restored):
        inst.fmu.freeFMUstate(handle)
    assert FATAL not in inst.statuses()
    inst.close()


def test_ten_instances_in_one_process_are_independent(md, unzipped):
    pressures = np.linspace(0.8e6, 1.7e6, 10)
    instances = [Instance(md, unzipped, f"clutch{k}").initialize(p_control=float(p))
                 for k, p in enumerate(pressures)]
    rows = {k: [] for k in range(10)}
    for _ in range(100):  # interleaved stepping
        for k, inst in enumerate(instances):
            assert inst.step(2e-3) == 0
            rows[k].append(inst.get(*NAMES))
    for inst in instances:
        inst.close()
    alone = Instance(md, unzipped, "alone").initialize(p_control=float(pressures[3]))
    assert np.array_equal(alone.run(0.2, 2e-3, NAMES), np.array(rows[3]))
    alone.close()
    assert rows[0][-1][3] != rows[9][-1][3]  # different pressures, different gaps


def test_communication_step_sizes_from_1e5_to_half_a_second_agree(md, unzipped):
    def at(t_end: float, h: float) -> np.ndarray:
        inst = Instance(md, unzipped, f"h{h:g}").initialize()
        last = inst.run(t_end, h, NAMES)[-1]
        inst.close()
        return last

    scale = np.array([500.0, 250.0, 5e-4, 5e-4, 5e-4, 5e-4, 1e4])  # magnitude of each output
    reference = at(0.5, 1e-3)
    for h in (0.5, 0.05, 1e-4):
        np.testing.assert_allclose(at(0.5, h) / scale, reference / scale, atol=2e-3, err_msg=h)
    short = at(0.03, 1e-3)
    np.testing.assert_allclose(at(0.03, 1e-5) / scale, short / scale, atol=2e-3)


def test_imposed_shaft_speed_follows_omega_out_ext(md, unzipped):
    inst = Instance(md, unzipped)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.setInteger([inst.vr["shaft_mode"]], [int(ShaftMode.IMPOSED_SPEED)])
    inst.set("omega_out_ext", 100.0)
    inst.fmu.exitInitializationMode()
    out = inst.run(0.05, 1e-3, ("omega_out", "slip", "omega_in"))
    assert np.all(out[:, 0] == 100.0)
    np.testing.assert_allclose(out[:, 1], out[:, 2] - 100.0)
    inst.close()


def test_nan_in_an_unused_input_neither_warns_nor_blocks_a_step(md, unzipped):
    """omega_out_ext is used only with shaft_mode = imposed_speed, T_load only with
    shaft_mode = load_torque: with the own shaft a NaN in either is ignored, the steps are
    taken and give the same trajectory as finite values."""
    clean = Instance(md, unzipped, "finite").initialize()
    expected = clean.run(0.05, 1e-3, ("torque", "omega_out", "gap[1]"))
    clean.close()
    inst = Instance(md, unzipped, "nan_unused").initialize()
    for name in ("omega_out_ext", "T_load"):
        assert inst.set_status(name, math.nan) == 0
    assert inst.run(0.05, 1e-3, ("torque", "omega_out", "gap[1]")).tolist() == expected.tolist()
    assert not inst.statuses() & {WARNING, DISCARD, ERROR}
    inst.close()
    used = Instance(md, unzipped, "nan_used")
    used.fmu.setupExperiment(startTime=0.0)
    used.fmu.enterInitializationMode()
    used.fmu.setInteger([used.vr["shaft_mode"]], [int(ShaftMode.IMPOSED_SPEED)])
    used.fmu.exitInitializationMode()
    assert used.set_status("omega_out_ext", math.nan) == WARNING
    assert used.step(1e-3) == DISCARD and "omega_out_ext" in used.messages[-1][1]
    used.close()


def test_shaft_mode_is_one_integer_switch_and_other_codes_are_refused(md, unzipped):
    """One Integer parameter coded like friction_law (min/max and the codes in its
    description); the two Booleans that could contradict each other are gone."""
    variables = {v.name: v for v in md.modelVariables}
    assert "external_output_shaft" not in variables and "load_torque_input" not in variables
    var = variables["shaft_mode"]
    assert (var.type, var.causality, var.variability) == ("Integer", "parameter", "fixed")
    assert (int(var.min), int(var.max), int(var.start)) == (0, 2, int(ShaftMode.OWN))
    assert "own = 0, imposed_speed = 1, load_torque = 2" in var.description
    inst = Instance(md, unzipped)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    assert call_status(inst.fmu.setInteger, [inst.vr["shaft_mode"]], [3]) == ERROR
    assert "shaft_mode = 3: must be one of 0 (own), 1 (imposed_speed), 2 (load_torque)" in \
        inst.messages[-1][1]
    assert inst.fmu.getInteger([inst.vr["shaft_mode"]]) == [0]  # refused: unchanged
    inst.close()


def test_the_project_binary_needs_no_exit_guard(md, unzipped):
    """pythonfmu 0.7's binary resets a freed shared_ptr at exit (use-after-free in
    finalizePythonInterpreter); the slave then registers an atexit reset for it
    (pythonfmu_exit_guard.py).  The project's binary never finalises Python and has no such
    function, so nothing is registered for it."""
    inst = Instance(md, unzipped, "exit_guard")
    inst.fmu.freeInstance()
    guard = sys.modules["pythonfmu_exit_guard"]
    binary = (unzipped / "binaries" / "linux64" / "wetclutch.so").resolve()
    assert str(binary) not in guard._GUARDED


def test_fmi_call_exception_is_what_fmpy_raises_for_discard(md, unzipped):
    inst = Instance(md, unzipped).initialize()
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=-1.0)
    inst.close()


def test_fmu_falls_back_to_its_bundled_core_and_caches_it(fmu_path, tmp_path):
    """Forced to the bundled copy, the FMU copies it once to a per-user cache folder (where
    numba's cache persists) and simulates with it."""
    script = ("import sys, fmpy; r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.01); "
              "import wetclutch_core; print(wetclutch_core.__file__); print(r['torque'][-1])")
    env = dict(os.environ, WETCLUTCH_FMU_CORE="bundled", XDG_CACHE_HOME=str(tmp_path))
    done = subprocess.run([sys.executable, "-c", script, str(fmu_path)], env=env,
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    core_file, torque = done.stdout.split()[-2:]
    assert Path(core_file).is_relative_to(tmp_path / "wetclutch-fmu")
    assert math.isfinite(float(torque)) and float(torque) > 0.0
    assert list((tmp_path / "wetclutch-fmu").glob("core-*/wetclutch_core/__pycache__/*.nbi"))


def test_the_fmu_carries_numbas_compiled_cache_of_its_bundled_core(fmu_path, tmp_path):
    """First start with an empty per-user cache: the kernels come from the cache build_fmu.py
    compiled into the FMU (numba loads them, saves nothing: nothing was compiled)."""
    with zipfile.ZipFile(fmu_path) as zf:
        assert sum(n.endswith(".nbi") for n in zf.namelist()) > 10
    script = ("import sys, fmpy; r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.01); "
              "print(r['torque'][-1])")
    env = dict(os.environ, WETCLUTCH_FMU_CORE="bundled", XDG_CACHE_HOME=str(tmp_path),
               NUMBA_DEBUG_CACHE="1")
    done = subprocess.run([sys.executable, "-c", script, str(fmu_path)], env=env,
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    ours = [line for line in done.stdout.splitlines() if "wetclutch-fmu" in line]
    assert any("data loaded from" in line for line in ours)
    assert not [line for line in ours if "saved to" in line], ours[:5]


# ---------------------------------------------------------------------------------------------
# As strict as docs/FMU.md says (issue 29 items 14-18)
# ---------------------------------------------------------------------------------------------
def _set_reals_status(inst: Instance, vrs: list[int], values: list[float]) -> int:
    n = len(vrs)
    return call_status(inst.fmu.fmi2SetReal, inst.fmu.component, (ctypes.c_uint * n)(*vrs), n,
                       (ctypes.c_double * n)(*values))


def test_a_set_call_with_one_refused_value_applies_none(md, unzipped):
    """fmi2Error means no effect: the valid values of the call are not applied either."""
    inst = Instance(md, unzipped, "atomic").initialize()
    vr = inst.vr
    assert inst.step(1e-3) == 0
    before = inst.get("p_control", "omega_in", "T_r")
    for refused, value in ((999_999, 1.0), (vr["k_s"], -1.0), (vr["torque"], 1.0)):
        assert _set_reals_status(inst, [vr["p_control"], refused, vr["omega_in"]],
                                 [1.0e6, value, 100.0]) == ERROR
        assert "none of the 3 values applied" in inst.messages[-1][1]
        assert inst.get("p_control", "omega_in", "T_r") == before
    # a refused value after valid ones (a tunable parameter the core rejects): also undone
    assert _set_reals_status(inst, [vr["T_r"], vr["p_control"], vr["R_i"]],
                             [400.0, 1.0e6, 0.5]) == ERROR
    assert inst.get("p_control", "omega_in", "T_r") == before
    # Integer: a valid and a refused code in initialization mode
    fresh = Instance(md, unzipped, "atomic_int")
    fresh.fmu.setupExperiment(startTime=0.0)
    fresh.fmu.enterInitializationMode()
    codes = fresh.fmu.getInteger([vr["shaft_mode"], vr["friction_law"]])
    two = (ctypes.c_uint * 2)(vr["shaft_mode"], vr["friction_law"])
    assert call_status(fresh.fmu.fmi2SetInteger, fresh.fmu.component, two, 2,
                       (ctypes.c_int * 2)(int(ShaftMode.LOAD_TORQUE), 9)) == ERROR
    assert fresh.fmu.getInteger([vr["shaft_mode"], vr["friction_law"]]) == codes
    assert inst.step(1e-3) == 0  # usable as before
    for i in (inst, fresh):
        assert FATAL not in i.statuses()
    inst.close()
    fresh.fmu.freeInstance()


def test_get_is_refused_in_the_instantiated_state(md, unzipped):
    """FMI 2.0 sec. 4.2.4: fmi2Get* from initializationMode on, not in instantiated (the C
    binary serves values from memory: it must refuse too)."""
    inst = Instance(md, unzipped, "early_get")
    fmu, vr = inst.fmu, inst.vr
    real = (ctypes.c_uint * 2)(vr["p_control"], vr["torque"])
    assert call_status(fmu.fmi2GetReal, fmu.component, real, 2, (ctypes.c_double * 2)()) == ERROR
    assert "not allowed in instantiated" in inst.messages[-1][1]
    one = (ctypes.c_uint * 1)(vr["shaft_mode"])
    assert call_status(fmu.fmi2GetInteger, fmu.component, one, 1, (ctypes.c_int * 1)()) == ERROR
    one = (ctypes.c_uint * 1)(vr["engaged"])
    assert call_status(fmu.fmi2GetBoolean, fmu.component, one, 1, (ctypes.c_int * 1)()) == ERROR
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    assert fmu.getReal([vr["p_control"]]) == [float(md_start(md, "p_control"))]
    fmu.exitInitializationMode()
    fmu.reset()  # instantiated again
    assert call_status(fmu.fmi2GetReal, fmu.component, real, 2, (ctypes.c_double * 2)()) == ERROR
    fmu.freeInstance()


def test_tolerances_outside_the_command_lines_bounds_are_refused_and_nothing_sticks(md,
                                                                                   unzipped):
    from wetclutch_core.solver import MAX_RTOL

    inst = Instance(md, unzipped, "tolerance")
    fmu, vr = inst.fmu, inst.vr
    for tolerance in (5e-324, 0.5, math.nan):
        assert call_status(fmu.fmi2SetupExperiment, fmu.component, 1, tolerance, 0.0, 0,
                           0.0) == ERROR
        assert "tolerance" in inst.messages[-1][1] and "nothing changed" in inst.messages[-1][1]
    assert inst.set_status("solver_rtol", 0.5) == ERROR
    assert f"{MAX_RTOL:g}" in inst.messages[-1][1]
    assert inst.set_status("solver_rtol", 5e-324) == ERROR
    assert inst.set_status("solver_rtol", MAX_RTOL) == 0
    # not stuck: a valid setup, initialization and steps follow
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert inst.step(1e-3) == 0
    assert fmu.getReal([vr["solver_rtol"]]) == [MAX_RTOL]
    inst.close()


def test_one_dostep_has_a_work_budget_that_ends_in_a_discard_with_a_message(md, unzipped):
    import time

    import wetclutch_fmu_slave as slave_module

    inst = Instance(md, unzipped, "budget").initialize()
    started = time.perf_counter()
    assert inst.step(1e5) == DISCARD  # 5e6 solver steps at least (h_max): over the budget
    elapsed = time.perf_counter() - started
    message = inst.messages[-1][1]
    assert f"{slave_module.STEP_BUDGET} solver steps" in message, message
    assert "smaller communication step" in message and "looser tolerance" in message
    assert elapsed < 20.0, elapsed  # before: ~50 s
    t_status = ctypes.c_double()
    inst.fmu.fmi2GetRealStatus(inst.fmu.component, LAST_SUCCESSFUL_TIME, ctypes.byref(t_status))
    assert t_status.value == 0.0
    assert inst.step(1e-3) == 0  # the state is the step's start: usable
    inst.close()
    tight = Instance(md, unzipped, "tight")
    tight.fmu.setupExperiment(tolerance=1e-12, startTime=0.0)
    tight.fmu.enterInitializationMode()
    tight.fmu.exitInitializationMode()
    started = time.perf_counter()
    assert tight.step(0.5) == DISCARD  # the budget, or the solver's h_min first: either ends it
    assert time.perf_counter() - started < 20.0
    message = tight.messages[-1][1]
    assert "work budget" in message or "h_min" in message, message
    assert "last successful time 0.0 s" in message
    tight.close()


def test_a_dostep_that_cannot_advance_the_time_is_refused(md, unzipped):
    """A step below the time's resolution (t + h == t) answers fmi2Error, not fmi2OK with the
    time standing still: at t = 1e17 s any step the solver could take (1 ms: ulp 16 s); at
    t = 1e10 s (ulp 1.9e-6 s) a step of 5e-7 s after compiled steps of 1 ms, so that the C
    binary must not hand it to its compiled step either."""
    far = Instance(md, unzipped, "far")
    far.fmu.setupExperiment(startTime=1e17)
    far.fmu.enterInitializationMode()
    far.fmu.exitInitializationMode()
    far.t = 1e17
    assert far.step(1e-3) == ERROR
    assert "does not advance the time" in far.messages[-1][1]
    far.close()
    inst = Instance(md, unzipped, "late")
    inst.fmu.setupExperiment(startTime=1e10)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    inst.t = 1e10
    for _ in range(3):  # the first in Python, then the compiled step's
        assert inst.step(1e-3) == 0
    saved = inst.fmu.getFMUstate()
    assert inst.step(5e-7) == ERROR
    assert "does not advance the time" in inst.messages[-1][1]
    inst.fmu.setFMUstate(saved)  # out of FMI 2.0's error state
    assert inst.step(1e-3) == 0
    inst.fmu.freeFMUstate(saved)
    inst.close()


def _tampered(serialized: bytes, change) -> bytes:
    import json

    doc = json.loads(bytes(serialized))
    change(doc)
    return json.dumps(doc).encode()


def test_deserializing_a_state_that_is_not_valid_is_an_error_with_the_reason(md, unzipped):
    """Issue 29 item 15: states this FMU cannot be in are refused at deserialization."""
    inst = Instance(md, unzipped, "tampered").initialize()
    assert inst.step(1e-3) == 0
    state = inst.fmu.getFMUstate()
    good = bytes(inst.fmu.serializeFMUstate(state))
    nan = float("nan").hex()

    def at(*path_value):
        *path, value = path_value

        def change(doc):
            for key in path[:-1]:
                doc = doc[key]
            doc[path[-1]] = value
        return change

    cases = {  # the change -> what the message names
        "mode 'bogus'": at("mode", "bogus"),
        "shaft_mode = 7": at("values", "shaft_mode", 7),
        "p_control = nan": at("values", "p_control", {"hex": nan}),
        "start_time nan": at("start_time", nan),
        "version '2'": at("version", "2"),
        "k_s = 'stiff'": at("values", "k_s", "stiff"),
        "solver state": at("stepper", "t", nan),
    }
    for named, change in cases.items():
        assert call_status(inst.fmu.deSerializeFMUstate, _tampered(good, change)) == ERROR, named
        message = inst.messages[-1][1]
        assert "not a serialized state of this FMU" in message and named in message, message
    restored = inst.fmu.deSerializeFMUstate(good)  # the untouched bytes still deserialize
    inst.fmu.setFMUstate(restored)
    for handle in (state, restored):
        inst.fmu.freeFMUstate(handle)
    assert inst.step(1e-3) == 0
    inst.close()
