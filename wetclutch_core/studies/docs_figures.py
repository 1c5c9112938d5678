"""Figures in README.md and docs/*.md rendered from the project's result files.

A figure in the prose is written as ``<!-- fig KEY -->TEXT<!-- /fig -->`` (the comments do not
show on GitHub); :data:`FIGURES` says, for every KEY, which result file it comes from and how
TEXT is made from it.  ``python -m wetclutch_core.commands.docs_figures`` rewrites every such
TEXT from its source; ``--check`` changes nothing and exits 1 naming every figure that differs
from its source (tests/test_docs_figures.py checks the same).  docs/VALIDATION.md and
docs/COSIMULATION.md are rendered whole by their own commands (``wetclutch reproduce
--report``, ``wetclutch cosim --study``) and are not scanned here.

The sources:

- ``docs/figures/results.csv``: the reproduction run (``wetclutch reproduce --out docs/figures``;
  its rows are the paper's conditions);
- ``docs/discrimination/leave_one_out_<variant>.json``: the leave-one-out fits of the default
  set's variant (``wetclutch discriminate --leave-one-out``);
- the default parameter set (``parameters``): its values and its ``[meta]``;
- ``docs/cosim_study.json``: the co-simulation study (``wetclutch cosim --study docs``);
- the clutch FMU's variable catalogue (``fmu_src/wetclutch_fmu_slave.py``);
- ``docs/optimize/*.json``: the reports of the documented ``wetclutch optimize`` runs
  (``python -m wetclutch_core.commands.docs_figures optimize-runs DIST`` makes them;
  :mod:`wetclutch_core.studies.optimize.docs_figures`);
- ``docs/measurements.json``: what ``python -m wetclutch_core.commands.docs_figures measure-wheel
  WHEEL`` measured in a built wheel (the numba cache it ships) and what ``python
  bench/bench_core.py --json docs/measurements.json`` measured (the solver's speed).

After the physics changes: ``wetclutch reproduce --out docs/figures --report
docs/VALIDATION.md`` then ``python -m wetclutch_core.commands.docs_figures``.
"""

from __future__ import annotations

import csv
import json
import math
import re
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the pages scanned (relative to the checkout); the generated pages are left out
PAGES = ("README.md", "docs/DESIGN.md", "docs/FMU.md", "docs/SWEEPS.md", "docs/MODEL.md",
         "docs/HISTORY.md", "docs/OPTIMIZE.md")
RESULTS_CSV = Path("docs/figures/results.csv")
MEASUREMENTS = Path("docs/measurements.json")
FIGURE = re.compile(r"<!-- fig ([A-Za-z0-9_.-]+) -->(.*?)<!-- /fig -->", re.DOTALL)


class FigureError(ValueError):
    """A figure whose source is missing or does not hold what the figure needs."""


# ---------------------------------------------------------------------------------------------
# the sources
# ---------------------------------------------------------------------------------------------
def _results(root: Path) -> list[dict[str, str]]:
    path = root / RESULTS_CSV
    if not path.is_file():
        raise FigureError(f"{RESULTS_CSV} is missing (wetclutch reproduce --out docs/figures)")
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _rows(root: Path, sweep: str, column: str) -> dict[float, dict[str, str]]:
    """The rows of one sweep of results.csv by the value of its swept column."""
    rows = {float(r[column]): r for r in _results(root) if r["sweep"] == sweep}
    if not rows:
        raise FigureError(f"{RESULTS_CSV} has no {sweep} rows")
    return rows


def _meta() -> dict:
    from wetclutch_core.parameters import default_parameter_set_name, parameter_set_meta

    return parameter_set_meta(default_parameter_set_name())


def _u_gd_column() -> str:
    """The U_gd column the default set was fitted to (its [meta] u_gd_variant)."""
    return ("gap_deviation_coefficient_pairs" if _meta().get("u_gd_variant") == "pairs"
            else "gap_deviation_coefficient")


def _measurement(root: Path, key: str) -> dict:
    path = root / MEASUREMENTS
    data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    if key not in data:
        raise FigureError(f"{MEASUREMENTS} has no {key!r} (python -m "
                          "wetclutch_core.commands.docs_figures measure-wheel WHEEL)")
    return data[key]


def _leave_one_out(root: Path) -> list[dict]:
    variant = _meta().get("variant")
    path = root / "docs" / "discrimination" / f"leave_one_out_{variant}.json"
    if not path.is_file():
        raise FigureError(f"{path.relative_to(root)} is missing (wetclutch discriminate "
                          "--leave-one-out)")
    return sorted(json.loads(path.read_text(encoding="utf-8"))["folds"],
                  key=lambda f: f["left_out_rpm"])


# ---------------------------------------------------------------------------------------------
# the figures
# ---------------------------------------------------------------------------------------------
def _pct(x: float) -> str:
    return f"{100.0 * x:+.1f}"


def _u_gd_excess(root: Path) -> str:
    """How far U_gd after separation lies above the paper's at the Table 2 speeds."""
    column = _u_gd_column()
    excess = [float(r[column]) - float(r["paper_gap_deviation_coefficient"])
              for r in _rows(root, "rotation_speed", "rotation_speed_rpm").values()]
    low, high = min(excess), max(excess)
    return f"{low:.2f}-{high:.2f}" if f"{low:.2f}" != f"{high:.2f}" else f"{low:.2f}"


def _late_at(root: Path, pressure: float) -> str:
    row = _rows(root, "oil_pressure", "oil_pressure_MPa")[pressure]
    return f"{100.0 * float(row['rel_error_engagement_time']):.0f}"


def _td_by_temperature(root: Path) -> str:
    rows = _rows(root, "oil_temperature", "oil_temperature_C")
    return " / ".join(f"{float(rows[t]['disengagement_time_s']):.2f}" for t in sorted(rows))


def _temperatures(root: Path) -> str:
    return " / ".join(f"{t:g}" for t in sorted(_rows(root, "oil_temperature",
                                                      "oil_temperature_C")))


def _u_gd_pressure_rise(column: str) -> Callable[[Path], str]:
    """How much U_gd rises from the lowest to the highest pressure of the sweep [%]."""
    def figure(root: Path) -> str:
        rows = _rows(root, "oil_pressure", "oil_pressure_MPa")
        low, high = rows[min(rows)], rows[max(rows)]
        col = _u_gd_column() if column == "model" else column
        rise = float(high[col]) / float(low[col]) - 1.0
        return f"{100.0 * rise:+.1f}" if column != "model" else f"{100.0 * rise:.1f}"
    return figure


def _loo(root: Path, metric: str) -> str:
    return " / ".join(_pct(f["errors"][metric]) for f in _leave_one_out(root))


def _tolerance(index: int) -> Callable[[Path], str]:
    def figure(_root: Path) -> str:
        from wetclutch_core.studies.paper_targets import CALIBRATION_TOLERANCE

        return f"{100.0 * CALIBRATION_TOLERANCE[index]:g}"
    return figure


def _u_gd_tolerance(_root: Path) -> str:
    from wetclutch_core.studies.paper_targets import CALIBRATION_TOLERANCE

    return f"{CALIBRATION_TOLERANCE[2]:g}"


def _default_oil_temperature(_root: Path) -> str:
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.units import kelvin_to_celsius

    return f"{kelvin_to_celsius(load_parameters().T_oil_nominal):g}"


def _default_set(_root: Path) -> str:
    from wetclutch_core.parameters import default_parameter_set_name

    return default_parameter_set_name()


def _real_outputs(_root: Path) -> str:
    sys.path.insert(0, str(ROOT / "fmu_src"))
    import wetclutch_fmu_slave as slave

    params = slave.default_parameters()
    return str(sum(1 for v in slave.build_catalogue(params, sources={})
                   if v.causality == "output" and v.kind == "Real"))


def _slave_constant(name: str, form: str) -> Callable[[Path], str]:
    """A constant of the clutch FMU's slave module (its work budget, its tolerance bounds)."""
    def figure(_root: Path) -> str:
        sys.path.insert(0, str(ROOT / "fmu_src"))
        import wetclutch_fmu_slave as slave

        return format(getattr(slave, name), form).replace(",", " ")
    return figure


def _nominal(name: str) -> Callable[[Path], str]:
    """The default set's nominal operating point in display units (rpm, MPa, degC)."""
    def figure(_root: Path) -> str:
        from wetclutch_core.interface import nominal_inputs
        from wetclutch_core.parameters import load_parameters
        from wetclutch_core.units import kelvin_to_celsius

        value = nominal_inputs(load_parameters())[name]
        shown = {"omega_in": lambda w: w * 60.0 / (2.0 * math.pi), "p_control": lambda p: p / 1e6,
                 "T_oil": kelvin_to_celsius}[name](value)
        return f"{shown:.6g}"
    return figure


def _driveline(name: str) -> Callable[[Path], str]:
    """A start value of the shipped driveline (``cosim.driveline.drivetrain_declarations``)."""
    def figure(_root: Path) -> str:
        from wetclutch_core.cosim.driveline import drivetrain_declarations
        from wetclutch_core.parameters import load_parameters

        return f"{drivetrain_declarations(load_parameters())[name]['start']:g}"
    return figure


def _coupling_step_limit(scale: float, form: str) -> Callable[[Path], str]:
    """The largest step of the coupled system (``cosim.stability.default_step_limits``, the
    limit both FMUs of the .ssp enforce), in s (scale 1) or ms (scale 1e3)."""
    def figure(_root: Path) -> str:
        from wetclutch_core.cosim.stability import default_step_limits

        return format(scale * default_step_limits()["max_step_hub_model"], form)
    return figure


def _max_rtol(_root: Path) -> str:
    """The loosest relative tolerance the command line and the FMU accept."""
    from wetclutch_core.solver import MAX_RTOL

    return f"{MAX_RTOL:g}"


def _wheel_cache(root: Path) -> str:
    m = _measurement(root, "wheel_numba_cache")
    return f"{m['files']} files, {m['bytes'] / 1e6:.1f} MB"


def _bench(root: Path) -> dict:
    return _measurement(root, "bench_core")


def _bench_table(root: Path) -> str:
    """docs/DESIGN.md's speed table (``bench/bench_core.py --json docs/measurements.json``)."""
    rows = ["", "| n | wall time for 4 s simulated | x real time | steps (rejected) | us/step |",
            "| --- | --- | --- | --- | --- |"]
    rows += [f"| {r['n']} | {r['wall_s']:.4f} s | {r['x_real_time']:.0f} | {r['steps']} "
             f"({r['rejected']}) | {r['us_per_step']:.1f} |" for r in _bench(root)["rows"]]
    return "\n".join(rows) + "\n"


def _bench_value(key: str, form: str) -> Callable[[Path], str]:
    return lambda root: format(_bench(root)[key], form)


def _bench_row_8(root: Path) -> dict:
    return next(r for r in _bench(root)["rows"] if r["n"] == 8)


def _bench_real_time_8(root: Path) -> str:
    return f"{_bench_row_8(root)['x_real_time']:.0f}"


#: the speed target of the default set (bench/bench_core.py's docstring): x real time at n = 8
SPEED_TARGET = 100.0


def _bench_verdict(root: Path) -> str:
    """Whether the measured speed meets :data:`SPEED_TARGET` (stated with the figure)."""
    met = _bench_row_8(root)["x_real_time"] >= SPEED_TARGET
    return (f"Meets the {SPEED_TARGET:g}x target." if met
            else f"**Below the {SPEED_TARGET:g}x target.**")


def _cosim_speed(root: Path) -> dict:
    path = root / "docs" / "cosim_study.json"
    if not path.is_file():
        raise FigureError("docs/cosim_study.json is missing (wetclutch cosim --study docs)")
    return json.loads(path.read_text(encoding="utf-8"))["speed"]


def _cosim_rounds(root: Path) -> str:
    ratios = [r["ratio"] for r in _cosim_speed(root)["rounds"]]
    return f"{len(ratios)} rounds, {min(ratios):.1f}-{max(ratios):.1f}"


#: key -> the function that makes the figure's text from its source (the checkout's root)
FIGURES: dict[str, Callable[[Path], str]] = {
    "u_gd_excess": _u_gd_excess,
    "u_gd_tolerance": _u_gd_tolerance,
    "t_e_tolerance_pct": _tolerance(0),
    "t_d_tolerance_pct": _tolerance(1),
    "late_at_1.3_pct": lambda root: _late_at(root, 1.3),
    "t_d_by_oil_temperature": _td_by_temperature,
    "oil_temperatures_c": _temperatures,
    "u_gd_pressure_rise_pct": _u_gd_pressure_rise("model"),
    "paper_u_gd_pressure_rise_pct": _u_gd_pressure_rise("paper_gap_deviation_coefficient"),
    "loo_t_e_pct": lambda root: _loo(root, "t_e"),
    "loo_t_d_pct": lambda root: _loo(root, "t_d"),
    "default_oil_temperature_c": _default_oil_temperature,
    "default_set": _default_set,
    "fmu_real_outputs": _real_outputs,
    "wheel_numba_cache": _wheel_cache,
    "fmu_step_budget": _slave_constant("STEP_BUDGET", ","),
    "fmu_min_rtol": _slave_constant("MIN_RTOL", "g"),
    "max_rtol": _max_rtol,
    "nominal_rpm": _nominal("omega_in"),
    "nominal_mpa": _nominal("p_control"),
    "nominal_oil_c": _nominal("T_oil"),
    "driveline_k": _driveline("k_shaft"),
    "driveline_c": _driveline("c_shaft"),
    "coupling_step_limit_ms": _coupling_step_limit(1e3, ".3g"),
    "coupling_step_limit_s": _coupling_step_limit(1.0, ".3g"),
    "bench_core_table": _bench_table,
    "bench_core_date": _bench_value("date", ""),
    "bench_core_load": _bench_value("load_average", ".1f"),
    "bench_core_set": _bench_value("parameter_set", ""),
    "bench_core_oil_c": _bench_value("oil_temperature_c", "g"),
    "bench_core_ratio": _bench_value("ratio_32_8", ".1f"),
    "bench_core_ratio_unscaled": _bench_value("ratio_32_unscaled_8", ".1f"),
    "bench_core_cold_s": _bench_value("cold_process_s", ".2f"),
    "bench_core_real_time_8": _bench_real_time_8,
    "bench_core_steps_8": lambda root: str(_bench_row_8(root)["steps"]),
    "bench_core_us_8": lambda root: f"{_bench_row_8(root)['us_per_step']:.0f}",
    "bench_core_target_verdict": _bench_verdict,
    "cosim_ratio": lambda root: f"{_cosim_speed(root)['ratio']:.2f}",
    "cosim_rounds": _cosim_rounds,
}


# the optimize figures (docs/OPTIMIZE.md, README.md): from the reports in docs/optimize/
from wetclutch_core.studies.optimize.docs_figures import FIGURES as _OPTIMIZE  # noqa: E402

FIGURES.update(_OPTIMIZE)


# ---------------------------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------------------------
def render(text: str, root: Path = ROOT, cache: dict[str, str] | None = None
           ) -> tuple[str, list[str]]:
    """(``text`` with every figure re-rendered, the keys of the figures that changed).
    Raises :class:`FigureError` for an unknown key or a missing source."""
    cache = {} if cache is None else cache
    changed: list[str] = []

    def replace(match: re.Match) -> str:
        key, old = match.group(1), match.group(2)
        if key not in FIGURES:
            raise FigureError(f"unknown figure {key!r}: known are {', '.join(FIGURES)}")
        if key not in cache:
            cache[key] = FIGURES[key](root)
        if cache[key] != old:
            changed.append(f"{key}: {old!r} -> {cache[key]!r}")
        return f"<!-- fig {key} -->{cache[key]}<!-- /fig -->"

    return FIGURE.sub(replace, text), changed


def render_pages(root: Path = ROOT, check: bool = False) -> dict[str, list[str]]:
    """Re-render every page of :data:`PAGES` (``check``: write nothing); page -> changes."""
    from wetclutch_core.io import write_text_atomic

    cache: dict[str, str] = {}
    report: dict[str, list[str]] = {}
    for page in PAGES:
        path = root / page
        if not path.is_file():
            continue
        text = path.read_text(encoding="utf-8")
        new, changed = render(text, root, cache)
        if changed:
            report[page] = changed
            if not check:
                write_text_atomic(path, new)
    return report


def measure_wheel(wheel: Path, root: Path = ROOT) -> dict:
    """Count the numba cache files a wheel ships (its ``__pycache__/*.nbi, *.nbc``) into
    docs/measurements.json."""
    from wetclutch_core.io import write_text_atomic

    with zipfile.ZipFile(wheel) as archive:
        cache = [i for i in archive.infolist() if i.filename.endswith((".nbi", ".nbc"))]
    entry = {"files": len(cache), "bytes": sum(i.file_size for i in cache),
             "wheel": Path(wheel).name}
    path = root / MEASUREMENTS
    data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    data["wheel_numba_cache"] = entry
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=True) + "\n")
    return entry
