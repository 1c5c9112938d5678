"""The drivetrain FMU's compiled step (wetclutch_core/shaft_kernel.py; docs/FMU.md,
"Compiled steps", "Drivetrain"): the FMU binary takes the ordinary steps without Python and
they give the Python steps' numbers bit for bit (WETCLUTCH_FMU_PYTHON_STEP=1 keeps every step
in Python); what the compiled step does not take (a step beyond the coupling's limit, a
non-finite input) comes from Python with its message; restored states replay bit-identically;
the kernels run as plain Python give the same numbers."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wetclutch_core.cosim import coupling
from wetclutch_core.cosim.instance import FmuInstance
from wetclutch_core.cosim.system import read_system

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

import drivetrain_inertia_slave as dt  # noqa: E402

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402

PYTHON_STEP = "WETCLUTCH_FMU_PYTHON_STEP"
H = 1e-3
HUB_INPUTS = ("omega_hub", "hub_torque", "hub_damping", "hub_inertia", "hub_slip", "hub_time",
              "hub_load_torque")
OUTPUTS = dt._K.OUTPUT_ORDER


def _hex(values) -> list[str]:
    return [float(v).hex() for v in values]


def _hub(k: int, held: float) -> list[float]:
    """The hub inputs of step k: a clutch engaging (torque rising, the hub speeding up to the
    input speed 250 rad/s), Jacobi-ordered (the hub's values of the step's start), except
    steps 120..159, Gauss-Seidel-ordered (of the step's end)."""
    t = k * H
    w = 250.0 * min(1.0, t / 0.3)
    hub_time = t + H if 120 <= k < 160 else t
    return [w, 80.0 * min(1.0, t / 0.1), 0.5, 0.05, 250.0 - w, hub_time, held]


class Driver:
    """One drivetrain instance fed with :func:`_hub`, its outputs recorded per step."""

    def __init__(self, fmu: Path, workdir: Path, name: str) -> None:
        self.inst = FmuInstance(name, fmu, workdir, {})
        self.in_vrs = [self.inst.vr(n) for n in HUB_INPUTS]
        self.out_vrs = [self.inst.vr(n) for n in OUTPUTS]
        self.held = 0.0

    def step(self, k: int, h: float = H) -> list[str]:
        """Inputs, doStep, outputs; every 7th step the outputs also after the set (the
        torque depends on omega_hub directly: a refresh)."""
        fmu = self.inst.fmu
        fmu.setReal(self.in_vrs, _hub(k, self.held))
        before = fmu.getReal(self.out_vrs) if k % 7 == 0 else []
        fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=h)
        out = fmu.getReal(self.out_vrs)
        self.held = out[OUTPUTS.index("torque_coupling")]
        return _hex(before) + _hex(out)

    def run(self, k0: int, k1: int) -> list[list[str]]:
        return [self.step(k) for k in range(k0, k1)]

    def refused(self, k: int, h: float) -> tuple[int, str]:
        """A doStep the FMU refuses: (its status, its last message)."""
        fmu = self.inst.fmu
        fmu.setReal(self.in_vrs, _hub(k, self.held))
        with pytest.raises(FMICallException) as caught:
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=h)
        return caught.value.status, self.inst.messages[-1][1]


def _scenario(driver: Driver) -> dict[str, object]:
    """Steps with a refused one (beyond the coupling limit), a discarded one (NaN hub speed)
    and a state restored in between; everything the FMU answered."""
    fmu = driver.inst.fmu
    seen: dict[str, object] = {"a": driver.run(0, 150)}
    before = fmu.getFMUstate()
    seen["too_large"] = driver.refused(150, 0.5)
    # FMI 2.0's error state: the next doStep is refused too, until a state is restored
    seen["error_state"] = driver.refused(150, H)
    fmu.setFMUstate(before)
    fmu.freeFMUstate(before)
    saved = fmu.serializeFMUstate(fmu.getFMUstate())
    held = driver.held
    seen["b"] = driver.run(150, 250)
    fmu.setFMUstate(fmu.deSerializeFMUstate(saved))
    driver.held = held
    seen["b_again"] = driver.run(150, 250)
    fmu.setReal([driver.in_vrs[0]], [math.nan])
    with pytest.raises(FMICallException) as caught:
        fmu.doStep(currentCommunicationPoint=250 * H, communicationStepSize=H)
    seen["nan"] = (caught.value.status, driver.inst.messages[-1][1])
    seen["c"] = driver.run(250, 320)
    fmu.setReal([driver.inst.vr("viscous_damping")], [0.4])  # a tunable parameter, via Python
    seen["d"] = driver.run(320, 400)
    return seen


def test_the_binary_takes_the_ordinary_steps_with_the_python_steps_numbers(cosim_dist, tmp_path,
                                                                          monkeypatch):
    fmu = cosim_dist["drivetrain_inertia.fmu"]
    monkeypatch.delenv(PYTHON_STEP, raising=False)
    compiled = Driver(fmu, tmp_path, "compiled")
    monkeypatch.setenv(PYTHON_STEP, "1")  # read at instantiation
    python = Driver(fmu, tmp_path, "python")
    try:
        got, want = _scenario(compiled), _scenario(python)
    finally:
        compiled.inst.close()
        python.inst.close()
    assert got == want  # every output of every step, bit for bit
    assert got["b_again"] == got["b"]  # the restored state replays
    status, message = got["too_large"]
    limit = dt.coupling_limits()["max_step_hub_model"]
    assert status == 3 and "largest step" in message and f"{limit:g} s" in message
    status, message = got["error_state"]
    assert status == 3 and "error state" in message and f"{limit:g} s" in message
    status, message = got["nan"]
    assert status == 2 and "omega_hub = nan" in message
    # the compiled step took every step but the first of the instance, the first after the
    # state was saved, after it was restored and after the parameter was set (the refused step
    # and the NaN one, not taken, were Python's too)
    def taken(driver) -> tuple[int, int]:
        """(steps by the compiled step, steps in Python) from the FMU's log at fmi2Terminate."""
        done = [m for _, m in driver.inst.messages if m.startswith("steps taken: ")]
        assert len(done) == 1, driver.inst.messages[-5:]
        compiled_steps, python_steps = re.findall(r"(\d+) (?:by|in)", done[0])
        return int(compiled_steps), int(python_steps)

    n_steps = 150 + 2 * 100 + 150
    assert taken(python) == (0, n_steps)
    assert taken(compiled) == (n_steps - 4, 4)


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel", "implicit"])
def test_the_shipped_system_gives_the_same_numbers_with_compiled_and_python_steps(
        cosim_dist, monkeypatch, method):
    # the .ssp (pressure profile, clutch, drivetrain) through the project's master; the
    # implicit method rolls every FMU back (get/set FMU state) in every step
    options = coupling.CouplingOptions(method, 2e-3 if method == "implicit" else 1e-3, 1.5)
    runs = []
    for python_step in ("", "1"):
        monkeypatch.setenv(PYTHON_STEP, python_step)
        with read_system(cosim_dist["WetClutchDrivetrain.ssp"]) as system:
            runs.append(coupling.run_coupled(system, options))
    compiled, python = runs
    assert compiled.series.keys() == python.series.keys()
    assert any(k.startswith("drivetrain.") for k in compiled.series)
    for key, values in compiled.series.items():
        assert np.array_equal(values, python.series[key], equal_nan=True), key
    omega = compiled.series["drivetrain.omega"]
    assert np.all(np.isfinite(omega)) and omega[-1] > 100.0  # the load was spun up


def _plain_python():
    plain = dt._plain_python_kernel()
    assert not plain.HAVE_NUMBA and plain.drivetrain_step is None
    return plain


def test_the_kernels_as_plain_python_give_the_compiled_numbers():
    """Without numba (or when compiling fails) the FMU steps with the same source as plain
    Python: the same numbers as the compiled kernels, through break-away and lock-up."""
    if not dt._K.HAVE_NUMBA:
        pytest.skip("numba not available: the kernels are plain Python already")
    plain, compiled = _plain_python(), dt._K
    # the integrators on the closed-form test's cases, and a violent break-away (ROS2)
    for twist, omega, u, c_v, rtol in [(0.09, 100.0, 101.0, 0.0, 1e-6),
                                       (0.0011, 1.2e-4, 2.4e-4, 0.0, 1e-6),
                                       (0.078, 0.0153, 2.96, 0.0, 1e-6),
                                       (0.0, 0.0, 1e3, 0.0, 1e-12)]:
        m = (u, 0.2, 460.0, 0.01, 5e3, 10.0, c_v)
        s = (1.0, twist, omega, 0.5, 1.0, 2.0, 3.0, 0.0, math.nan, 2e-5)
        for kernel in ("linear_exact", "ros2"):
            a = getattr(compiled, kernel)(s, 1.01, m, rtol)
            b = getattr(plain, kernel)(s, 1.01, m, rtol)
            assert _hex(a[1]) == _hex(b[1]) and a[0] == b[0], (kernel, twist, omega)
    # communication steps of a coupled run
    params = (0.2, 460.0, 0.01, 5e3, 10.0, 0.3, 1e-6)
    limits = (0.1, 1.3e-3, 1e-9)
    shaft = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, 0.0, math.nan,
             *(math.nan,) * 7)
    states = {"compiled": shaft, "plain": shaft}
    for k in range(400):
        for name, kernel in (("compiled", compiled), ("plain", plain)):
            inputs = tuple(_hub(k, states[name][10] if k else 0.0))
            code, states[name], _ = kernel.shaft_step(states[name], inputs, params, limits,
                                                      k * H, H)
            assert code == kernel.OK
        assert _hex(states["compiled"]) == _hex(states["plain"]), k
        assert (_hex(compiled.shaft_outputs(states["compiled"], 3.0, params))
                == _hex(plain.shaft_outputs(states["plain"], 3.0, params)))
    assert states["compiled"][2] > 100.0


def test_a_slave_with_plain_python_kernels_offers_no_compiled_step(monkeypatch):
    monkeypatch.setattr(dt, "_K", _plain_python() if dt._K.HAVE_NUMBA else dt._K)
    slave = dt.DrivetrainInertiaSlave(instance_name="plain", resources=str(ROOT / "fmu_src"),
                                      visible=False)
    assert slave.native_step() == ()
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    vr = {v.name: v.value_reference for v in slave.catalogue}
    slave.set_real([vr["omega_hub"]], [20.0])
    assert slave.do_step(0.0, H) and slave.do_step(H, H)
    assert slave.get_real([vr["omega"]])[0] > 0.0


#: the drivetrain FMU alone in a fresh process, through fmpy only (no wetclutch_core imported
#: by the host): 10 steps, the FMU's messages on stdout (fmpy's default logger)
ALONE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, sys.argv[2]),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="alone")
s.instantiate(loggingOn=True)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
vr = {v.name: v.valueReference for v in md.modelVariables}
for k in range(10):
    s.setReal([vr["omega_hub"]], [5.0 * k])
    s.doStep(k * 1e-3, 1e-3)
print("omega", s.getReal([vr["omega"]])[0])
s.terminate()
s.freeInstance()
"""


def test_the_fmu_alone_steps_compiled_with_the_core_it_bundles(cosim_dist, tmp_path):
    """What a host without the package gets: the core bundled in the FMU, copied to an empty
    per-user cache; its kernels load from the numba cache the FMU ships and the binary takes
    the steps."""
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "WETCLUTCH_FMU_CORE": "bundled"}
    env.pop(PYTHON_STEP, None)
    done = subprocess.run([sys.executable, "-c", ALONE, str(cosim_dist["drivetrain_inertia.fmu"]),
                           str(tmp_path / "unzipped")], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    out = done.stdout
    assert "drivetrain kernels: compiled (numba; wetclutch_core bundled: " in out, out
    assert str(tmp_path / "cache" / "wetclutch-fmu") in out
    assert "steps taken: 9 by the compiled step, 1 in Python" in out, out
    assert float(out.split("omega ")[1].split()[0]) > 0.0


@pytest.mark.parametrize("python_steps", [False, True], ids=["compiled", "python"])
def test_invalid_hub_inputs_are_held_with_a_warning_and_every_step_is_discarded(
        cosim_dist, tmp_path, monkeypatch, python_steps):
    """hub_inertia < 0 or a hub input that is not finite (a NaN hub_torque included): fmi2Warning
    at the set, fmi2Discard from doStep (before: the NaN's warning said so, the step returned
    OK); a negative hub_damping is valid (a friction law falling with slip, docs/FMU.md)."""
    if python_steps:
        monkeypatch.setenv(PYTHON_STEP, "1")
    else:
        monkeypatch.delenv(PYTHON_STEP, raising=False)
    driver = Driver(cosim_dist["drivetrain_inertia.fmu"], tmp_path, "invalid")
    fmu, inst = driver.inst.fmu, driver.inst
    try:
        driver.run(0, 5)
        for name, value in (("hub_inertia", -1.0), ("hub_torque", math.nan),
                            ("hub_damping", math.inf), ("hub_slip", math.nan)):
            good = _hub(5, driver.held)
            good[HUB_INPUTS.index(name)] = value
            fmu.setReal(driver.in_vrs, good)  # fmi2Warning: fmpy does not raise
            assert inst.messages[-1][0] == 1 and name in inst.messages[-1][1], inst.messages[-1]
            with pytest.raises(FMICallException) as caught:
                fmu.doStep(currentCommunicationPoint=5 * H, communicationStepSize=H)
            assert caught.value.status == 2, name
            assert f"{name} = " in inst.messages[-1][1] and "invalid input" in \
                inst.messages[-1][1], inst.messages[-1]
        good = _hub(5, driver.held)
        good[HUB_INPUTS.index("hub_damping")] = -1e308
        fmu.setReal(driver.in_vrs, good)
        fmu.doStep(currentCommunicationPoint=5 * H, communicationStepSize=H)  # OK
        assert all(math.isfinite(v) for v in fmu.getReal(driver.out_vrs))
    finally:
        inst.close()


def test_the_phi_functions_of_real_and_complex_arguments_share_one_formula():
    """shaft_kernel.phi12_from holds the series and closed forms of phi1, phi2 once (issue 29
    item 26); phi12 (complex) and phi12_real only choose the exponential, compiled and as
    plain Python alike.  Checked against the definitions at both sides of |z| = 1e-2."""
    import cmath

    from wetclutch_core.shaft_kernel import phi12, phi12_from, phi12_real

    for z in (-30.0, -1.0, -0.02, 0.0125, -9e-3, 1e-5, 0.0):
        for f in (phi12_real, phi12_real.py_func):
            assert f(z) == phi12_from(z, math.exp(z)), (z, f)
        if abs(z) >= 1e-2:
            e = math.exp(z)
            exact = ((e - 1.0) / z, (e - 1.0 - z) / (z * z))
        else:  # the closed forms cancel here: compare with more series terms
            exact = (sum(z**k / math.factorial(k + 1) for k in range(8)),
                     sum(z**k / math.factorial(k + 2) for k in range(8)))
        assert np.allclose(phi12_real(z), exact, rtol=1e-12, atol=0.0), z
    for z in (complex(-3.0, 40.0), complex(-2e-3, 5e-3), complex(0.0, 0.0)):
        for f in (phi12, phi12.py_func):
            assert f(z) == phi12_from(z, cmath.exp(z)), (z, f)
        if abs(z) >= 1e-2:
            e = cmath.exp(z)
            assert np.allclose(phi12(z), ((e - 1.0) / z, (e - 1.0 - z) / (z * z)),
                               rtol=1e-12, atol=0.0)
        else:
            assert np.allclose(phi12(z), phi12_real(z.real) if z.imag == 0 else
                               (sum(z**k / math.factorial(k + 1) for k in range(8)),
                                sum(z**k / math.factorial(k + 2) for k in range(8))),
                               rtol=1e-12, atol=0.0)
