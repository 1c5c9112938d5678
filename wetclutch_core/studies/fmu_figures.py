"""The figures of docs/FMU.md that come from the code and from ``bench/bench_fmu_metrics.py``
(``wetclutch_core.studies.docs_figures`` merges :data:`FIGURES`; the page's other figures,
the sizes, the per-call and speed tables, are there).

- from the code, so that they cannot go stale: the clutch FMU's DefaultExperiment (the slaves'
  ``ProjectSlave._open_instance``) and the step fmpy records it at without
  ``--output-interval``, the inputs' hard limits (``wetclutch_core.interface``), the pressure
  profile's table size (``pressure_profile_slave.MAX_TABLE_KNOTS``), the metric trackers'
  recording buffer and release rule (``wetclutch_core.fmu_metrics``), the schedule of the
  metric outputs' measurement (``studies.fmu_metric_outputs``);
- from docs/measurements.json's ``bench_fmu_metrics`` (``python bench/bench_fmu_metrics.py
  --json docs/measurements.json``): the metric outputs at 1, 10 and 25 ms master steps against
  ``simulate``, and what tracking costs the core;
- from its ``bench_fmu`` (``python bench/bench_fmu.py --json docs/measurements.json``): whether
  the lean host loop meets :data:`LEAN_TARGET`;
- from its ``bench_startup`` (``python bench/bench_startup.py --json docs/measurements.json``):
  the first start with the shipped numba cache and compiling, against the targets.
"""

from __future__ import annotations

import inspect
import math
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: docs/FMU.md's target for the lean host loop: the FMU's doStep in the C host within this
#: many times ``Stepper`` (set_inputs + advance) at the same steps
LEAN_TARGET = 1.5
#: the most samples ``fmpy simulate`` records without ``--output-interval``: it doubles the
#: DefaultExperiment's step until the run fits (``fmpy.simulation.simulate_fmu``, fmpy 0.3)
FMPY_MAX_SAMPLES = 1000


def _fmu_src_module(name: str):
    if str(ROOT / "fmu_src") not in sys.path:
        sys.path.insert(0, str(ROOT / "fmu_src"))
    import importlib

    return importlib.import_module(name)


def _default_experiment() -> dict[str, float]:
    """The DefaultExperiment every project FMU declares (``_open_instance``'s defaults; the
    slaves pass none of their own)."""
    common = _fmu_src_module("wetclutch_fmu_common")
    parameters = inspect.signature(common.ProjectSlave._open_instance).parameters
    return {name: float(parameters[name].default) for name in ("stop_time", "step_size")}


def _fmpy_default_interval(_root: Path) -> str:
    """The output interval of ``fmpy simulate`` without ``--output-interval`` [ms]: the
    DefaultExperiment's step, doubled while the run would exceed 1000 samples (fmpy's rule,
    ``fmpy.simulation.simulate_fmu``)."""
    experiment = _default_experiment()
    interval = experiment["step_size"]
    while experiment["stop_time"] / interval > FMPY_MAX_SAMPLES:
        interval *= 2
    return f"{1e3 * interval:g}"


def _input_limit(name: str, side: str, scale: float = 1.0) -> Callable[[Path], str]:
    """A hard limit of an input's envelope (``interface.input_variable(name).envelope``),
    ``side`` lower or upper, in SI times ``scale``."""
    def figure(_root: Path) -> str:
        from wetclutch_core.interface import input_variable

        limit = getattr(input_variable(name).envelope, side)
        return f"{scale * limit.value:g}"
    return figure


def _c_define(file: str, name: str) -> int:
    """The value of ``#define NAME <integer>`` in ``fmu_src/c/FILE`` (the FMU binary)."""
    import re

    source = (ROOT / "fmu_src" / "c" / file).read_text(encoding="utf-8")
    match = re.search(rf"^#define {name} (\d+)$", source, re.M)
    if match is None:
        from wetclutch_core.studies.docs_figures import FigureError

        raise FigureError(f"fmu_src/c/{file} defines no {name}")
    return int(match.group(1))


def _resources_path_max(_root: Path) -> str:
    """The longest resources path the FMU binary takes [bytes]: its buffer ``PATH_SIZE``
    (``fmu_src/c/fmi2_cosim.c``) less the terminating NUL."""
    return str(_c_define("fmi2_cosim.c", "PATH_SIZE") - 1)


def _profile_knots(_root: Path) -> str:
    return str(_fmu_src_module("pressure_profile_slave").MAX_TABLE_KNOTS)


def _fmu_metrics_constant(name: str, scale: float = 1.0) -> Callable[[Path], str]:
    def figure(_root: Path) -> str:
        from wetclutch_core import fmu_metrics

        return f"{scale * getattr(fmu_metrics, name):g}"
    return figure


def _shaft_kernel_constant(name: str) -> int:
    """A constant of the drivetrain's kernels (``wetclutch_core.shaft_kernel``)."""
    from wetclutch_core import shaft_kernel

    return getattr(shaft_kernel, name)


def _bench(root: Path) -> dict:
    from wetclutch_core.studies.docs_figures import _measurement

    return _measurement(root, "bench_fmu_metrics")


def _reference(root: Path) -> str:
    """``simulate``'s metrics on the schedule (the table's reference)."""
    r = _bench(root)["reference"]
    return (f"t_e {r['lockup_time']:.5f} s, peak {r['peak_torque']:.2f} N m, "
            f"E {r['lockup_energy']:.0f} J, overshoot {r['lockup_overshoot']:.2f} N m")


def _relative(value: float, reference: float) -> str:
    """``value`` against ``reference`` in % (a change that rounds to zero shows as +0.00)."""
    change = round(100.0 * (value / reference - 1.0), 2) + 0.0
    return f"{change if change else 0.0:+.2f} %"


def _difference(value: float, reference: float, digits: int) -> str:
    """``value - reference`` [s] in ms to ``digits`` decimals (zero shows as +0)."""
    change = round(1e3 * (value - reference), digits) + 0.0
    return f"{change if change else 0.0:+.{digits}f}"


def _metrics_table(root: Path) -> str:
    """docs/FMU.md's table: per master step, the FMU's metric outputs and what a master reads
    from the communication points, each against ``simulate``'s metric."""
    bench = _bench(root)
    ref = bench["reference"]
    rows = ["", "| master step | `lockup_time` | `peak_torque` | `lockup_energy` | "
                "`lockup_overshoot` | first sampled lock-up | largest sampled torque |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in bench["rows"]:
        t_e, sampled_t = r["lockup_time"], r["sampled_lockup_time"]
        rows.append(
            f"| {1e3 * r['master_step_s']:g} ms "
            f"| {t_e:.5f} s ({_difference(t_e, ref['lockup_time'], 2)} ms) "
            f"| {r['peak_torque']:.2f} N m ({_relative(r['peak_torque'], ref['peak_torque'])}) "
            f"| {r['lockup_energy']:.0f} J "
            f"({_relative(r['lockup_energy'], ref['lockup_energy'])}) "
            f"| {r['lockup_overshoot']:.2f} N m "
            f"({_relative(r['lockup_overshoot'], ref['lockup_overshoot'])}) "
            f"| {sampled_t:.3f} s ({_difference(sampled_t, ref['lockup_time'], 1)} ms) "
            f"| {r['sampled_peak_torque']:.1f} N m "
            f"({_relative(r['sampled_peak_torque'], ref['peak_torque'])}) |")
    return "\n".join(rows) + "\n"


def _cost(what: str) -> Callable[[Path], str]:
    def figure(root: Path) -> str:
        cost = _bench(root)["cost"]
        if what == "accepted":
            return f"{cost['accepted_per_step']:.2f}"
        if what == "runs":
            return f"{cost['steps']} steps, medians of {cost['repeat']}"
        return f"{1e6 * cost[what]:.1f}"
    return figure


def _fmu_bench(root: Path) -> dict:
    from wetclutch_core.studies.docs_figures import _fmu_bench as bench

    return bench(root)


def _lean_verdict(root: Path) -> str:
    """Whether the FMU's doStep in the C host is within :data:`LEAN_TARGET` x ``Stepper``."""
    bench = _fmu_bench(root)
    c_host = bench["lean_per_step_s"].get("c_host")
    if c_host is None or not math.isfinite(c_host):
        return f"target <= {LEAN_TARGET:g}x: not measured (no C host)"
    met = c_host / bench["stepper_per_step_s"] <= LEAN_TARGET
    return f"target <= {LEAN_TARGET:g}x in the C host: {'met' if met else '**not met**'}"


#: the first-start targets (wall time with the shipped cache, docs/FMU.md "First start"): the
#: first ``wetclutch simulate`` after ``pip install .``, the FMU's first ``fmi2Instantiate`` [s]
CLI_START_TARGET = 5.0
FMU_INSTANTIATE_TARGET = 3.0


def _startup(root: Path) -> dict:
    from wetclutch_core.studies.docs_figures import FigureError, _measurement

    entry = _measurement(root, "bench_startup")
    missing = [part for part in ("cli", "fmu") if part not in entry]
    if missing:
        raise FigureError(f"docs/measurements.json's bench_startup has no {' or '.join(missing)} "
                          "part (python bench/bench_startup.py --json docs/measurements.json, "
                          "without --skip-cli / --skip-fmu)")
    return entry


def _run(r: dict) -> str:
    return f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU (load {r['load_average']:.1f})"


def _startup_table(root: Path) -> str:
    """docs/FMU.md's first-start table (``bench/bench_startup.py --json``): each start with
    the shipped numba cache and with its cache files deleted (so that it compiles)."""
    cli, fmu = _startup(root)["cli"], _startup(root)["fmu"]
    cached, compiled = fmu["fmpy_cached"], fmu["fmpy_compiled"]
    rows = ["", "| first start (empty per-user cache) | shipped cache | cache files deleted "
                "(compiles) |", "|---|---|---|",
            f"| `wetclutch simulate` after `pip install .` | {_run(cli['cached'])} | "
            f"{_run(cli['compiled'])} |",
            f"| clutch FMU ({fmu['kind']}) in fmpy, bundled core: `fmi2Instantiate` | "
            f"{cached['instantiate_s']:.2f} s | {compiled['instantiate_s']:.2f} s |",
            f"| the same: first `fmi2DoStep` | {cached['first_step_s']:.3f} s | "
            f"{compiled['first_step_s']:.3f} s |",
            f"| the same: the whole process (import fmpy, extract, instantiate, one step) | "
            f"{_run(cached)} | {_run(compiled)} |",
            f"| clutch FMU in the C host: load, instantiate, one step, exit | "
            f"{_run(fmu['c_host'])} | |"]
    return "\n".join(rows) + "\n"


def _startup_verdict(root: Path) -> str:
    """Whether the cached starts meet :data:`CLI_START_TARGET` and
    :data:`FMU_INSTANTIATE_TARGET` (wall time, which the machine's load lengthens)."""
    entry = _startup(root)
    checks = [("the first `wetclutch simulate`", entry["cli"]["cached"]["wall_s"],
               CLI_START_TARGET),
              ("the FMU's first instantiation", entry["fmu"]["fmpy_cached"]["instantiate_s"],
               FMU_INSTANTIATE_TARGET)]
    return "; ".join(f"{what} within {target:g} s: "
                     f"{'met' if seconds <= target else '**not met**'}"
                     for what, seconds, target in checks)


def _schedule(index: int) -> Callable[[Path], str]:
    def figure(_root: Path) -> str:
        from wetclutch_core.studies import fmu_metric_outputs as m

        return f"{(m.ONSET, m.RELEASE, m.T_END)[index]:g}"
    return figure


#: key -> the function that makes the figure's text (the checkout's root)
FIGURES: dict[str, Callable[[Path], str]] = {
    "fmu_default_stop_s": lambda _root: f"{_default_experiment()['stop_time']:g}",
    "fmu_default_step_ms": lambda _root: f"{1e3 * _default_experiment()['step_size']:g}",
    "fmpy_default_interval_ms": _fmpy_default_interval,
    "fmpy_max_samples": lambda _root: str(FMPY_MAX_SAMPLES),
    "fmu_resources_path_max": _resources_path_max,
    "fmu_reserved_tls_keys": lambda _root: str(_c_define("python_runtime.c", "RESERVED_KEYS")),
    "fmu_t_oil_lower_k": _input_limit("T_oil", "lower"),
    "fmu_speed_upper_rad_s": _input_limit("omega_in", "upper"),
    "fmu_p_control_upper_mpa": _input_limit("p_control", "upper", 1e-6),
    "fmu_profile_max_knots": _profile_knots,
    "fmu_metrics_chunk": _fmu_metrics_constant("CHUNK"),
    "fmu_release_fall_ppm": _fmu_metrics_constant("RELEASE_FALL", 1e6),
    "fmu_metrics_release_s": _schedule(1),
    "fmu_metrics_end_s": _schedule(2),
    "fmu_metrics_reference": _reference,
    "fmu_metrics_table": _metrics_table,
    "fmu_metrics_date": lambda root: _bench(root)["date"],
    "fmu_metrics_load": lambda root: f"{_bench(root)['load_average']:.1f}",
    "fmu_metrics_set": lambda root: _bench(root)["parameter_set"],
    "fmu_metrics_slip_pct": lambda root: f"{100.0 * _bench(root)['slip_fraction']:g}",
    "fmu_metrics_accepted_per_step": _cost("accepted"),
    "fmu_metrics_plain_us": _cost("plain_per_step_s"),
    "fmu_metrics_tracked_us": _cost("tracked_per_step_s"),
    "fmu_metrics_cost_runs": _cost("runs"),
    "bench_fmu_lean_verdict": _lean_verdict,
    "bench_startup_table": _startup_table,
    "bench_startup_verdict": _startup_verdict,
    "bench_startup_date": lambda root: _startup(root)["date"],
    "bench_startup_compile_ratio": lambda root: format(
        _startup(root)["cli"]["compiled"]["wall_s"] / _startup(root)["cli"]["cached"]["wall_s"],
        ".0f"),
    "bench_fmu_lean_target": lambda _root: f"{LEAN_TARGET:g}",
    "bench_fmu_steps": lambda root: str(_fmu_bench(root)["steps"]),
    "fmu_exp_substeps": lambda _root: str(_shaft_kernel_constant("MAX_EXP_SUBSTEPS")),
}
