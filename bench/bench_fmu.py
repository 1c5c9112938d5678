"""Benchmark wetclutch.fmu against the core on the paper scenario (prints figures, asserts none).

    python bench/bench_fmu.py [--fmu dist/wetclutch.fmu] [--repeat 5]

Figures (medians over --repeat runs, the machine is shared: compare ratios, not seconds):
- core ``simulate`` (adaptive steps, every step recorded) and the core ``Stepper`` advanced
  in 1 ms steps with the pressure held per step (what the FMU does inside);
- the FMU through ``fmpy.simulate_fmu`` at 1 ms (4000 doSteps, all outputs recorded), and a
  hand-written fmpy loop of doStep + getReal (no fmpy recording overhead);
- where the time goes per doStep: the slave's Python ``do_step``, the FMU binary (fmu_src/c) +
  ctypes round trip, ``getReal`` of every output, fmpy's own loop;
- the lean host loop (setReal + doStep + getReal of 3 outputs at 1 ms) in the C host of
  tests/c_host and in a Python host, against ``Stepper.advance`` at the same steps;
- per call, for the clutch, drivetrain and pressure-profile FMUs (``--calls-only``: just this):
  setReal of every Real input, doStep and getReal of every Real output, from the C host and
  from fmpy, and (setReal + getReal) / doStep (target <= 0.5; docs/FMU.md, "Value access");
- instantiate time: warm (in-process, core already imported), and cold in a fresh process
  with the installed core, with the bundled core and an empty cache (numba compiles), and with
  the bundled core once cached.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmu_src"))

STEP = 1e-3


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def core_figures(repeat: int) -> tuple[float, float, float]:
    from wetclutch_fmu_slave import default_parameters

    from wetclutch_core.scenarios import paper_scenario
    from wetclutch_core.solver import Stepper, simulate

    params, scenario = default_parameters(), paper_scenario()
    simulate(params, scenario)  # warm-up (numba cache load)
    n = int(round(scenario.t_end / STEP))
    pressures = [float(scenario.pressure(k * STEP)) for k in range(n)]

    def stepper_run(with_outputs: bool):
        stepper = Stepper(params)
        for k in range(n):
            stepper.set_inputs(pressures[k], scenario.omega_in, scenario.T_oil)
            stepper.advance((k + 1) * STEP)
            if with_outputs:
                stepper.output_vector()

    return (median_time(lambda: simulate(params, scenario), repeat),
            median_time(lambda: stepper_run(True), repeat),
            median_time(lambda: stepper_run(False), repeat))


def fmu_figures(fmu: Path, repeat: int) -> dict[str, float]:
    from fmpy import extract, read_model_description, simulate_fmu
    from fmpy.fmi2 import FMU2Slave

    from wetclutch_core.scenarios import paper_scenario

    md = read_model_description(str(fmu))
    unzipped = extract(str(fmu))
    inputs = np.genfromtxt(ROOT / "ssp" / "inputs" / "paper_scenario.csv", delimiter=",",
                           names=True)
    scenario = paper_scenario()
    n = int(round(scenario.t_end / STEP))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"
               and v.type == "Real"]
    pressures = [float(scenario.pressure(k * STEP)) for k in range(n)]
    fig = {}
    fig["fmpy_simulate"] = median_time(
        lambda: simulate_fmu(unzipped, model_description=md, input=inputs,
                             output_interval=STEP), repeat)

    def instance():
        fmu_ = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="wetclutch",
                         instanceName="bench")
        fmu_.instantiate()
        fmu_.setupExperiment(startTime=0.0)
        fmu_.enterInitializationMode()
        fmu_.exitInitializationMode()
        return fmu_

    def loop(get_outputs: bool):
        fmu_ = instance()
        do_step, set_real, get_real, c = (fmu_.fmi2DoStep, fmu_.setReal, fmu_.getReal,
                                          fmu_.component)
        p_vr = [vr["p_control"]]
        t0 = time.perf_counter()
        for k in range(n):
            set_real(p_vr, [pressures[k]])
            do_step(c, k * STEP, STEP, 1)
            if get_outputs:
                get_real(outputs)
        elapsed = time.perf_counter() - t0
        fmu_.terminate()
        fmu_.freeInstance()
        return elapsed

    fig["loop_with_outputs"] = statistics.median(loop(True) for _ in range(repeat))
    fig["loop_without_outputs"] = statistics.median(loop(False) for _ in range(repeat))

    # the slave class in-process: Python do_step without the C wrapper and ctypes
    import wetclutch_fmu_slave as slave_module

    def slave_loop():
        slave = slave_module.WetClutchSlave(instance_name="bench")
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        p = vr["p_control"]
        t0 = time.perf_counter()
        for k in range(n):
            slave.set_real([p], [pressures[k]])
            slave.do_step(k * STEP, STEP)
        return time.perf_counter() - t0

    fig["slave_python_only"] = statistics.median(slave_loop() for _ in range(repeat))

    fmu_ = instance()
    probe = [vr["torque"]]
    t0 = time.perf_counter()
    for _ in range(n):
        fmu_.getReal(probe)
    fig["getReal_one_value"] = (time.perf_counter() - t0) / n
    fmu_.terminate()
    fmu_.freeInstance()

    def instantiate_free():
        fmu_ = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="wetclutch",
                         instanceName="warm")
        fmu_.instantiate()
        fmu_.freeInstance()

    fig["instantiate_warm"] = median_time(instantiate_free, repeat)
    return fig


LEAN_OUTPUTS = ("torque", "omega_out", "gap[1]")


def lean_loop_figures(fmu: Path, repeat: int) -> dict[str, float]:
    """Per-doStep cost of a lean host loop at 1 ms over the paper scenario: setReal of
    p_control (the input table at the step's start), doStep, getReal of 3 outputs; in the
    C host of tests/c_host (compiled here; first step, which loads the compiled model, not
    timed) and in a Python host (fmpy's FMU2Slave over ctypes)."""
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = Path(extract(str(fmu)))
    table = ROOT / "ssp" / "inputs" / "paper_scenario.csv"
    n = int(round(4.0 / STEP))
    fig: dict[str, float] = {}
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler and sys.platform.startswith("linux"):
        import fmpy

        with tempfile.TemporaryDirectory() as tmp:
            host = Path(tmp) / "fmi2_cs_host"
            subprocess.run([compiler, "-std=c99", "-O2", f"-I{Path(fmpy.__file__).parent}/c-code",
                            "-o", str(host), str(ROOT / "tests" / "c_host" / "fmi2_cs_host.c"),
                            "-ldl", "-lm"], check=True)
            command = [str(host), "-b", "-n", str(n), "-i", f"{table}:1:{vr['p_control']}"]
            for name in LEAN_OUTPUTS:
                command += ["-o", str(vr[name])]
            command += [str(unzipped / "binaries" / "linux64" / "wetclutch.so"),
                        (unzipped / "resources").as_uri(), md.guid]
            per_step = []
            for _ in range(repeat):
                out = subprocess.run(command, capture_output=True, text=True, check=True).stdout
                line = next(s for s in out.splitlines() if s.startswith("BENCH"))
                per_step.append(float(line.split("us_per_step=")[1].split()[0]) * 1e-6)
            fig["c_host"] = statistics.median(per_step)
    inputs = np.genfromtxt(table, delimiter=",", names=True)
    pressures = [float(np.interp(k * STEP, inputs["time"], inputs["p_control"]))
                 for k in range(n)]
    outputs, p_vr = [vr[name] for name in LEAN_OUTPUTS], [vr["p_control"]]

    def python_host_loop() -> float:
        fmu_ = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped),
                         modelIdentifier="wetclutch", instanceName="lean")
        fmu_.instantiate()
        fmu_.setupExperiment(startTime=0.0)
        fmu_.enterInitializationMode()
        fmu_.exitInitializationMode()
        do_step, set_real, get_real, c = (fmu_.fmi2DoStep, fmu_.setReal, fmu_.getReal,
                                          fmu_.component)
        set_real(p_vr, [pressures[0]])
        do_step(c, 0.0, STEP, 1)  # loads the compiled model: not timed
        t0 = time.perf_counter()
        for k in range(1, n):
            set_real(p_vr, [pressures[k]])
            do_step(c, k * STEP, STEP, 1)
            get_real(outputs)
        elapsed = time.perf_counter() - t0
        fmu_.terminate()
        fmu_.freeInstance()
        return elapsed / (n - 1)

    fig["python_host"] = statistics.median(python_host_loop() for _ in range(repeat))
    return fig


COLD_SCRIPT = """
import sys, time
t0 = time.perf_counter()
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
d = extract(sys.argv[1])
t1 = time.perf_counter()
fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="wetclutch", instanceName="c")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
print(time.perf_counter() - t1)
"""


def cold_instantiate(fmu: Path, core: str, cache_dir: str | None) -> float:
    """Seconds from loading the binary to the end of the first doStep, in a fresh process."""
    env = dict(os.environ, WETCLUTCH_FMU_CORE=core)
    if cache_dir:
        env["XDG_CACHE_HOME"] = cache_dir
    done = subprocess.run([sys.executable, "-c", COLD_SCRIPT, str(fmu)], env=env,
                          capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1])


def _call_plan(fmu: Path):
    """(model description, unzipped folder, [(input vr, value)], [output vrs]) of an FMU:
    every Real input at its start value, every Real output."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu))
    inputs = [(v.valueReference, float(v.start or 0.0)) for v in md.modelVariables
              if v.causality == "input" and v.type == "Real"]
    outputs = [v.valueReference for v in md.modelVariables
               if v.causality == "output" and v.type == "Real"]
    return md, Path(extract(str(fmu))), inputs, outputs


def per_call_figures(fmu: Path, n: int, repeat: int) -> dict[str, dict[str, float]]:
    """Mean time of setReal(every Real input, a new value each step), doStep (1 ms) and
    getReal(every Real output), per call, from the C host of tests/c_host and from fmpy's
    FMU2Slave; medians over ``repeat`` runs of ``n`` steps [s]."""
    import shutil

    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md, unzipped, inputs, outputs = _call_plan(fmu)
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    out: dict[str, dict[str, float]] = {}
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler and sys.platform.startswith("linux"):
        with tempfile.TemporaryDirectory() as tmp:
            host = Path(tmp) / "fmi2_cs_host"
            subprocess.run([compiler, "-std=c99", "-O2",
                            f"-I{Path(fmpy.__file__).parent}/c-code", "-o", str(host),
                            str(ROOT / "tests" / "c_host" / "fmi2_cs_host.c"), "-ldl", "-lm"],
                           check=True)
            command = [str(host), "-b", "-n", str(n)]
            for vr, value in inputs:
                command += ["-c", f"{vr}={value!r}"]
            for vr in outputs:
                command += ["-g", str(vr)]
            command += [str(binary), (unzipped / "resources").as_uri(), md.guid]
            runs = []
            for _ in range(repeat):
                text = subprocess.run(command, capture_output=True, text=True,
                                      check=True).stdout
                line = next(x for x in text.splitlines() if x.startswith("BENCH_CALLS"))
                runs.append({k: float(v) * 1e-6 for k, v in
                             (f.split("=") for f in line.split()[1:]) if k.endswith("_us")})
            out["c_host"] = {k[:-3]: statistics.median(r[k] for r in runs) for k in runs[0]}
    runs = []
    in_vrs = [vr for vr, _ in inputs]
    for _ in range(repeat):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(0.0, STEP)  # loads the compiled model
        t_set = t_step = t_get = 0.0
        for k in range(1, n):
            values = [value * (1.0 + 1e-9 * k) for _, value in inputs]
            a = time.perf_counter()
            if in_vrs:
                slave.setReal(in_vrs, values)
            b = time.perf_counter()
            slave.doStep(k * STEP, STEP)
            c = time.perf_counter()
            slave.getReal(outputs)
            d = time.perf_counter()
            t_set, t_step, t_get = t_set + b - a, t_step + c - b, t_get + d - c
        slave.terminate()
        slave.freeInstance()
        runs.append({"set": t_set / (n - 1), "do_step": t_step / (n - 1),
                     "get": t_get / (n - 1)})
    out["fmpy"] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    return out


def print_per_call(fmus: list[Path], n: int, repeat: int) -> list[dict]:
    """The per-call table and the ratio (setReal + getReal) / doStep (target <= 0.5); returns
    its rows (seconds per call)."""
    rows = []
    print(f"per call at 1 ms, {n} steps, medians of {repeat} (microseconds): setReal(every Real "
          "input), doStep, getReal(every Real output)")
    print(f"  {'FMU':22s} {'host':7s} {'n_in':>4s} {'n_out':>5s} {'setReal':>8s} "
          f"{'doStep':>8s} {'getReal':>8s} {'(set+get)/doStep':>17s}")
    for fmu in fmus:
        if not fmu.is_file():
            continue
        _, _, inputs, outputs = _call_plan(fmu)
        for host, f in per_call_figures(fmu, n, repeat).items():
            print(f"  {fmu.name:22s} {host:7s} {len(inputs):4d} {len(outputs):5d} "
                  f"{f['set'] * 1e6:8.2f} {f['do_step'] * 1e6:8.1f} {f['get'] * 1e6:8.2f} "
                  f"{(f['set'] + f['get']) / f['do_step']:17.3f}")
            rows.append({"fmu": fmu.name, "host": host, "inputs": len(inputs),
                         "outputs": len(outputs), "set_s": f["set"], "do_step_s": f["do_step"],
                         "get_s": f["get"]})
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu", type=Path, default=ROOT / "dist" / "wetclutch.fmu")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--calls-only", action="store_true",
                        help="only the per-call figures of the three FMUs in --fmu's folder")
    parser.add_argument("--json", metavar="FILE",
                        help="also the figures into FILE's bench_fmu_calls entry (and, "
                             "without --calls-only, its bench_fmu entry): docs/FMU.md's tables "
                             "are rendered from docs/measurements.json")
    args = parser.parse_args()
    if not args.fmu.is_file():
        print(f"{args.fmu} not found: run `python build_fmu.py` first", file=sys.stderr)
        return 2
    folder = args.fmu.parent
    fmus = [args.fmu, folder / "drivetrain_inertia.fmu", folder / "pressure_profile.fmu"]
    rows = print_per_call(fmus, 2000, args.repeat)
    if args.json:
        sys.path.insert(0, str(ROOT))
        from wetclutch_core.studies.docs_figures import record_measurement

        with zipfile.ZipFile(args.fmu) as archive:
            kind = ("self-contained" if "resources/python_environment.txt" in archive.namelist()
                    and b"runtime=bundled" in archive.read("resources/python_environment.txt")
                    else "environment-bound")
        path = record_measurement("bench_fmu_calls", {
            "steps": 2000, "repeat": args.repeat, "fmu_kind": kind, "rows": rows}, args.json)
        print(f"figures -> {path}")
    if args.calls_only:
        return 0
    n = int(round(4.0 / STEP))
    core_simulate, core_stepper, core_advance = core_figures(args.repeat)
    fig = fmu_figures(args.fmu, args.repeat)
    lean = lean_loop_figures(args.fmu, args.repeat)
    core_advance_again = core_figures(args.repeat)[2]  # the machine is shared: bracket it
    with tempfile.TemporaryDirectory() as cache:
        cold_installed = cold_instantiate(args.fmu, "installed", None)
        cold_bundled_empty = cold_instantiate(args.fmu, "bundled", cache)
        cold_bundled_cached = cold_instantiate(args.fmu, "bundled", cache)

    us = 1e6 / n
    print(f"paper scenario, 4 s, communication step {STEP:g} s ({n} doSteps); "
          f"medians of {args.repeat}")
    print(f"  core simulate (adaptive, all steps recorded)   {core_simulate:8.3f} s")
    print(f"  core Stepper, 1 ms advance + outputs           {core_stepper:8.3f} s")
    print(f"  core Stepper, 1 ms advance only                {core_advance:8.3f} s")
    print(f"  FMU via fmpy.simulate_fmu (all outputs)        {fig['fmpy_simulate']:8.3f} s")
    print(f"  FMU, own loop: setReal+doStep+getReal(all)     {fig['loop_with_outputs']:8.3f} s")
    print(f"  FMU, own loop: setReal+doStep                  {fig['loop_without_outputs']:8.3f} s")
    print(f"  slave in-process (no C wrapper): set+do_step   {fig['slave_python_only']:8.3f} s")
    print("ratios")
    print(f"  fmpy.simulate_fmu / core simulate              "
          f"{fig['fmpy_simulate'] / core_simulate:8.2f}  (target <= 2)")
    print(f"  fmpy.simulate_fmu / core Stepper at 1 ms       "
          f"{fig['fmpy_simulate'] / core_stepper:8.2f}")
    print(f"  own FMU loop with outputs / core Stepper 1 ms  "
          f"{fig['loop_with_outputs'] / core_stepper:8.2f}")
    print("per doStep (microseconds)")
    print(f"  core Stepper advance (1 ms)                    {core_advance * us:8.1f}")
    print(f"  core output vector                             "
          f"{(core_stepper - core_advance) * us:8.1f}")
    print(f"  overhead of the slave's Python (set+do_step)   "
          f"{(fig['slave_python_only'] - core_advance) * us:8.1f}")
    print(f"  overhead of the FMU binary + fmpy ctypes       "
          f"{(fig['loop_without_outputs'] - fig['slave_python_only']) * us:8.1f}")
    print(f"  getReal of all {len_outputs(args.fmu)} Real outputs (incl. outputs) "
          f"{(fig['loop_with_outputs'] - fig['loop_without_outputs']) * us:8.1f}")
    print(f"  fmpy.simulate_fmu's own loop and recording     "
          f"{(fig['fmpy_simulate'] - fig['loop_with_outputs']) * us:8.1f}")
    print(f"  total FMU overhead over the core Stepper       "
          f"{(fig['fmpy_simulate'] - core_stepper) * us:8.1f}")
    print(f"  (one getReal of a single value: {fig['getReal_one_value'] * 1e6:.1f} us)")
    stepper_us = 0.5 * (core_advance + core_advance_again) * us
    print("lean host loop at 1 ms, paper scenario (setReal p_control + doStep + getReal of "
          f"{len(LEAN_OUTPUTS)} outputs), per doStep")
    print(f"  core Stepper: set_inputs + advance             {stepper_us:8.1f} us")
    for key, label in (("c_host", "FMU in the C host (tests/c_host)        "),
                       ("python_host", "FMU in a Python host (fmpy, ctypes)     ")):
        if key in lean:
            print(f"  {label}       {lean[key] * 1e6:8.1f} us   ratio "
                  f"{lean[key] * 1e6 / stepper_us:5.2f}  (target <= 1.5)")
    print("instantiate (load binary .. first doStep)")
    print(f"  warm, in-process (core imported)               {fig['instantiate_warm']:8.3f} s")
    print(f"  cold process, installed core (numba cache)     {cold_installed:8.3f} s")
    print(f"  cold process, bundled core, empty cache        {cold_bundled_empty:8.3f} s")
    print(f"  cold process, bundled core, cached copy        {cold_bundled_cached:8.3f} s")
    if args.json:
        from wetclutch_core.studies.docs_figures import record_measurement

        path = record_measurement("bench_fmu", {
            "repeat": args.repeat, "steps": n, "real_outputs": len_outputs(args.fmu),
            "core_simulate_s": core_simulate, "core_stepper_s": core_stepper,
            "core_advance_s": core_advance, "fmu": fig, "lean_per_step_s": lean,
            "stepper_per_step_s": stepper_us * 1e-6,
            "cold_s": {"installed": cold_installed, "bundled_empty": cold_bundled_empty,
                       "bundled_cached": cold_bundled_cached}}, args.json)
        print(f"figures -> {path}")
    return 0


def len_outputs(fmu: Path) -> int:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    return sum(v.causality == "output" and v.type == "Real" for v in md.modelVariables)


if __name__ == "__main__":
    sys.exit(main())
