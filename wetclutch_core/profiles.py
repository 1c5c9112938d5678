"""Control-pressure profiles as data: a parametrised family, its bounds, and its files.

A profile is a piecewise-linear table p_control(t) [Pa] (the one description every consumer
reads: :class:`~wetclutch_core.scenarios.Scenario`, ``wetclutch simulate --profile``, the CSV
input table of an FMU host, the SSP check of ``wetclutch optimize``) and, where it came from
one, the parameters that made it.  Everything is SI (Pa, s); the onset time is the reference
of the engagement time and is fixed (:data:`ONSET_TIME`, the paper's 0.2 s), so profiles are
compared at the same start.

Two parametrised kinds (:data:`KINDS`):

``parametric`` (the transmission engineer's fill-ramp-hold-release)::

    0 until the onset; fill_pressure for fill_duration (a fill pulse, none when either is 0);
    then ramp_start_pressure for ramp_delay; a linear ramp to hold_pressure over
    ramp_duration; hold to release_start; linear to 0 over release_duration.

The paper's scenario (MODEL.md 8: ramp 0.2-0.35 s to p_max, hold to 2.0 s, to 0 at 2.3 s)
is the point fill_pressure = fill_duration = ramp_delay = ramp_start_pressure = 0,
ramp_duration = 0.15 s, hold_pressure = p_max, release_start = 2.0 s, release_duration =
0.3 s (:func:`paper_profile`).

``knots`` (N free knots, ``knots_profile``): from 0 at the onset, linear through the knots
(knotK_dt after the previous knot, at knotK_pressure), the last knot's pressure held to
release_start, linear to 0 over release_duration.

A zero duration is a jump (a repeated time in the table).  Every value of a parameter's
bounds gives a valid profile (durations are added, never compared), except that the hold
must end before the release starts: :func:`bounds_problems` refuses bounds that allow it.

Files (:func:`load_profile`, :func:`write_profile_toml`, :func:`write_profile_csv`):

- TOML: ``kind``, ``onset_time``, ``release_time``, ``[parameters]`` (a parametrised kind) and
  ``[table]`` with ``time`` [s] and ``p_control`` [Pa] lists.  A file with ``[parameters]`` is
  rebuilt from them (its table must agree); one with only ``[table]`` is a table profile.
- SSV (:func:`write_profile_ssv`, written, not read): the SSP 1.0 parameter set that gives the
  .ssp's ``pressure`` component (``pressure_profile.fmu``) the table: ``pressure.profile_n``
  and the knots ``pressure.profile_t_k`` [s], ``pressure.profile_p_k`` [Pa];
- CSV: ``time [s],p_control [Pa]`` rows (a header without units is read too, as
  ``ssp/inputs/paper_scenario.csv`` has; other columns are ignored); the onset is the start of
  the first rise, the release the start of the final fall to 0.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wetclutch_core.io import toml_value

#: the paper's pressure onset [s] (MODEL.md 8): every profile starts its rise here
ONSET_TIME = 0.2
#: the hard envelope of p_control [Pa] (interface.INPUTS: 0 .. 20 MPa)
PRESSURE_ENVELOPE = (0.0, 20e6)
#: a pressure bound's default upper value [Pa]: the friction fit's stated range (MODEL.md 5,
#: interface warn_above 5 MPa), the range where the model's laws hold
DEFAULT_PRESSURE_LIMIT = 5e6
#: knots at most of a ``knots`` profile
MAX_KNOTS = 12
#: knots of the pressure-profile FMU's table (fmu_src/pressure_profile_slave.py,
#: MAX_TABLE_KNOTS): a profile of at most this many rows runs as the .ssp's pressure input
FMU_TABLE_KNOTS = 24
#: the .ssp's component that takes the table (wetclutch_core.cosim.ssp_package.PRESSURE)
SSV_COMPONENT = "pressure"


class ProfileError(ValueError):
    """A profile, a profile file or profile bounds with problems (every one listed)."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("; ".join(problems))
        self.problems = list(problems)


@dataclass(frozen=True)
class ProfileParameter:
    """One parameter of a profile family: SI unit, meaning, the paper's value, default bounds."""

    name: str
    unit: str
    description: str
    paper: float
    lower: float
    upper: float

    @property
    def is_pressure(self) -> bool:
        return self.unit == "Pa"


def _parametric_parameters(p_max: float) -> tuple[ProfileParameter, ...]:
    top = DEFAULT_PRESSURE_LIMIT
    return (
        ProfileParameter("fill_pressure", "Pa", "pressure of the fill pulse from the onset",
                         0.0, 0.0, top),
        ProfileParameter("fill_duration", "s", "duration of the fill pulse", 0.0, 0.0, 0.8),
        ProfileParameter("ramp_start_pressure", "Pa",
                         "pressure after the fill pulse, where the ramp starts", 0.0, 0.0, top),
        ProfileParameter("ramp_delay", "s", "time from the end of the fill pulse to the start "
                         "of the ramp (at ramp_start_pressure); fixed at 0 unless bounded",
                         0.0, 0.0, 0.0),
        ProfileParameter("ramp_duration", "s", "duration of the linear ramp to hold_pressure",
                         0.15, 0.0, 0.5),
        ProfileParameter("hold_pressure", "Pa", "pressure held to the release", p_max, 0.0, top),
        ProfileParameter("release_start", "s", "time the release begins (from t = 0)", 2.0,
                         2.0, 2.0),
        ProfileParameter("release_duration", "s", "duration of the linear release to 0", 0.3,
                         0.3, 0.3),
    )


def _knot_parameters(n: int, p_max: float) -> tuple[ProfileParameter, ...]:
    out = []
    for k in range(1, n + 1):
        out.append(ProfileParameter(f"knot{k}_dt", "s", f"time of knot {k} after the "
                                    f"{'onset' if k == 1 else f'knot {k - 1}'}",
                                    0.15 / n, 0.0, min(0.6, 1.5 / n)))
        out.append(ProfileParameter(f"knot{k}_pressure", "Pa", f"pressure at knot {k}",
                                    p_max * k / n, 0.0, DEFAULT_PRESSURE_LIMIT))
    out.append(ProfileParameter("release_start", "s", "time the release begins", 2.0, 2.0, 2.0))
    out.append(ProfileParameter("release_duration", "s", "duration of the release to 0", 0.3,
                                0.3, 0.3))
    return tuple(out)


KINDS = ("parametric", "knots")


def family(kind: str = "parametric", knots: int = 4,
           p_max: float = 1.6e6) -> tuple[ProfileParameter, ...]:
    """The parameters of a kind with their SI units, the paper's values (``p_max`` [Pa] its
    peak) and default bounds.  ``knots``: the count of a ``knots`` profile (1..MAX_KNOTS)."""
    if kind == "parametric":
        return _parametric_parameters(p_max)
    if kind == "knots":
        if not (isinstance(knots, int) and 1 <= knots <= MAX_KNOTS):
            raise ProfileError([f"knots = {knots!r}: must be a whole number 1..{MAX_KNOTS}"])
        return _knot_parameters(knots, p_max)
    raise ProfileError([f"unknown profile kind {kind!r}: use {' or '.join(KINDS)}"])


@dataclass(frozen=True)
class Profile:
    """A piecewise-linear pressure table, with the parameters that made it (if any).

    ``times`` [s] non-decreasing from 0 (a repeated time is a jump), ``pressures`` [Pa];
    the pressure holds its last value after the last time.  ``onset_time``: the start of the
    rise (the engagement's reference), ``release_time``: the start of the release.
    """

    times: tuple[float, ...]
    pressures: tuple[float, ...]
    onset_time: float
    release_time: float
    kind: str = "table"
    parameters: Mapping[str, float] = field(default_factory=dict)

    def problems(self, envelope: tuple[float, float] = PRESSURE_ENVELOPE) -> list[str]:
        """Why this is not a usable profile (empty if it is): finite, times from 0 and
        non-decreasing, pressures within ``envelope`` [Pa], onset <= release."""
        t, p = np.asarray(self.times, float), np.asarray(self.pressures, float)
        out = []
        if t.ndim != 1 or t.shape != p.shape or t.size < 2:
            return ["the table needs at least 2 rows of time and p_control of equal length"]
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            return ["the table has a non-finite time or pressure"]
        if t[0] != 0.0:
            out.append(f"the table must start at time 0 s (it starts at {t[0]:g} s)")
        if np.any(np.diff(t) < 0):
            k = int(np.argmax(np.diff(t) < 0))
            out.append(f"times must not decrease ({t[k]:g} s then {t[k + 1]:g} s)")
        low, high = envelope
        if np.any(p < low):
            out.append(f"p_control goes negative ({p.min():g} Pa); a gauge pressure is >= "
                       f"{low:g} Pa")
        if np.any(p > high):
            out.append(f"p_control reaches {p.max() / 1e6:g} MPa, above the envelope "
                       f"{high / 1e6:g} MPa")
        for name in ("onset_time", "release_time"):
            value = getattr(self, name)
            never = name == "release_time" and value == math.inf  # a profile never released
            if not (isinstance(value, int | float) and (math.isfinite(value) or never)
                    and value >= 0):
                out.append(f"{name} = {value!r}: must be a time >= 0 s"
                           + (" (inf: never released)" if name == "release_time" else ""))
        if not out and self.release_time < self.onset_time:
            out.append(f"release_time {self.release_time:g} s is before onset_time "
                       f"{self.onset_time:g} s")
        return out

    def validate(self, envelope: tuple[float, float] = PRESSURE_ENVELOPE) -> None:
        found = self.problems(envelope)
        if found:
            raise ProfileError(found)

    @property
    def peak(self) -> float:
        return float(max(self.pressures))

    @property
    def end_time(self) -> float:
        """The last time of the table (the pressure is constant after it)."""
        return float(self.times[-1])

    def pressure(self, t):
        """p_control(t) [Pa] (linear between rows, the last value held)."""
        return np.interp(t, self.times, self.pressures)

    def scenario(self, omega_in: float, T_oil: float, t_end: float, label: str = "",
                 meta: dict | None = None):
        """The :class:`~wetclutch_core.scenarios.Scenario` of this profile (SI inputs)."""
        from wetclutch_core.scenarios import Scenario

        return Scenario(omega_in=omega_in, T_oil=T_oil, t_end=t_end,
                        pressure_times=np.asarray(self.times, float),
                        pressure_values=np.asarray(self.pressures, float),
                        onset_time=float(self.onset_time), release_time=float(self.release_time),
                        label=label, meta=dict(meta or {}))


def _table_of(kind: str, v: Mapping[str, float], onset: float) -> tuple[list, list, float]:
    """(times, pressures, release_time) of a parametrised kind's values ``v`` (SI)."""
    if kind == "parametric":
        t_fill = onset + v["fill_duration"]
        t_ramp = t_fill + v["ramp_delay"]
        t_full = t_ramp + v["ramp_duration"]
        t_rel = v["release_start"]
        times = [0.0, onset]
        pressures = [0.0, 0.0]
        if v["fill_duration"] > 0 and v["fill_pressure"] > 0:
            times += [onset, t_fill]
            pressures += [v["fill_pressure"], v["fill_pressure"]]
        times += [t_fill, t_ramp, t_full, t_rel, t_rel + v["release_duration"]]
        pressures += [v["ramp_start_pressure"], v["ramp_start_pressure"], v["hold_pressure"],
                      v["hold_pressure"], 0.0]
        return times, pressures, t_rel
    n = sum(1 for name in v if name.endswith("_dt"))
    times, pressures, t = [0.0, onset], [0.0, 0.0], onset
    for k in range(1, n + 1):
        t += v[f"knot{k}_dt"]
        times.append(t)
        pressures.append(v[f"knot{k}_pressure"])
    t_rel = v["release_start"]
    times += [t_rel, t_rel + v["release_duration"]]
    pressures += [pressures[-1], 0.0]
    return times, pressures, t_rel


def _compact(times: list, pressures: list) -> tuple[tuple, tuple]:
    """Drop rows that change nothing (a repeated row, the middle of three equal pressures
    at one time)."""
    rows: list[tuple[float, float]] = []
    for t, p in zip(times, pressures, strict=True):
        row = (float(t), float(p))
        if rows and rows[-1] == row:
            continue
        if len(rows) >= 2 and rows[-1][0] == rows[-2][0] == row[0]:
            rows[-1] = row  # three rows at one time: the middle one is never seen
            continue
        rows.append(row)
    return tuple(r[0] for r in rows), tuple(r[1] for r in rows)


def make_profile(values: Mapping[str, float], kind: str = "parametric",
                 onset_time: float = ONSET_TIME) -> Profile:
    """The profile of a parametrised kind from its parameter values (SI; every parameter of
    the kind given, no other).  Raises ProfileError naming every problem: a missing, unknown,
    non-finite or negative value, a ramp that ends after the release starts, a pressure
    outside the envelope."""
    problems = []
    if kind not in KINDS:
        raise ProfileError([f"unknown profile kind {kind!r}: use {' or '.join(KINDS)}"])
    if kind == "knots":
        n = sum(1 for name in values if name.startswith("knot") and name.endswith("_dt"))
        names = [p.name for p in family("knots", max(n, 1))]
    else:
        names = [p.name for p in family(kind)]
    missing = [n for n in names if n not in values]
    unknown = [n for n in values if n not in names]
    if missing:
        problems.append(f"{kind} profile: missing {', '.join(missing)}")
    if unknown:
        problems.append(f"{kind} profile: unknown parameter(s) {', '.join(unknown)} (known: "
                        f"{', '.join(names)})")
    clean = {}
    for name in names:
        if name not in values:
            continue
        value = values[name]
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value) or value < 0:
            problems.append(f"{name} = {value!r}: must be a finite number >= 0")
        else:
            clean[name] = float(value)
    if problems:
        raise ProfileError(problems)
    times, pressures, t_rel = _table_of(kind, clean, onset_time)
    ramp_end = max(times[:-2])  # the rows before the release's two
    if ramp_end > t_rel:
        problems.append(f"the ramp ends at {ramp_end:g} s, after the release starts "
                        f"({t_rel:g} s): shorten the fill, delay or ramp, or release later")
    t_c, p_c = _compact(times, pressures)
    profile = Profile(t_c, p_c, onset_time, t_rel, kind, dict(clean))
    problems += profile.problems()
    if problems:
        raise ProfileError(problems)
    return profile


def paper_values(p_max: float, kind: str = "parametric", knots: int = 4) -> dict[str, float]:
    """The paper scenario's point of a family (``p_max`` [Pa]: its held pressure)."""
    return {p.name: p.paper for p in family(kind, knots, p_max)}


def paper_profile(p_max: float) -> Profile:
    """MODEL.md 8 as a ``parametric`` profile: its table is the paper scenario's."""
    return make_profile(paper_values(p_max))


def bounds_problems(bounds: Mapping[str, tuple[float, float]], kind: str = "parametric",
                    knots: int = 4, pressure_limit: float = DEFAULT_PRESSURE_LIMIT,
                    onset_time: float = ONSET_TIME) -> list[str]:
    """Why ``{name: (lower, upper)}`` (SI) are not usable bounds of the kind: unknown names,
    lower > upper, non-finite or negative values, a pressure above ``pressure_limit`` [Pa],
    no free parameter, or a box that allows a ramp ending after the release starts."""
    names = {p.name: p for p in family(kind, knots)}
    problems = []
    if not bounds:
        return ["the bounds are empty: give at least one parameter a range lower < upper"]
    for name, pair in bounds.items():
        if name not in names:
            problems.append(f"bound of unknown parameter {name!r} (the {kind} profile has "
                            f"{', '.join(names)})")
            continue
        try:
            low, high = (float(x) for x in pair)
        except (TypeError, ValueError):
            problems.append(f"bound of {name} = {pair!r}: must be two numbers lower, upper")
            continue
        unit = names[name].unit
        if not (math.isfinite(low) and math.isfinite(high)) or low < 0:
            problems.append(f"bound of {name} = {low:g}..{high:g} {unit}: must be finite and "
                            ">= 0")
        elif low > high:
            problems.append(f"bound of {name} = {low:g}..{high:g} {unit}: lower > upper")
        elif names[name].is_pressure and high > pressure_limit:
            problems.append(f"bound of {name} = {low:g}..{high:g} Pa: above the pressure "
                            f"limit {pressure_limit / 1e6:g} MPa")
    if problems:
        return problems
    if all(float(lo) == float(hi) for lo, hi in bounds.values()):
        problems.append("no free parameter: every bound has lower = upper; give at least one "
                        "a range")
    # the latest end of the hold's ramp inside the box, against the earliest release
    hi = {n: float(b[1]) for n, b in bounds.items()}
    lo = {n: float(b[0]) for n, b in bounds.items()}
    if kind == "parametric":
        latest = onset_time + hi["fill_duration"] + hi["ramp_delay"] + hi["ramp_duration"]
    else:
        latest = onset_time + sum(v for n, v in hi.items() if n.endswith("_dt"))
    if latest > lo["release_start"]:
        problems.append(f"the bounds let the ramp end at {latest:g} s, after the earliest "
                        f"release_start {lo['release_start']:g} s: lower the upper bounds of "
                        "the durations or raise release_start")
    return problems


def default_bounds(kind: str = "parametric", knots: int = 4,
                   p_max: float = 1.6e6) -> dict[str, tuple[float, float]]:
    """The default bounds of every parameter of a kind."""
    return {p.name: (p.lower, p.upper) for p in family(kind, knots, p_max)}


# ---------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------
def _toml_value(value) -> str:
    """A profile's value in TOML (io.toml_value), its numbers always as floats."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return toml_value(value if isinstance(value, str) else float(value))


def profile_toml(profile: Profile, comment: str = "") -> str:
    """The TOML text of a profile (SI; floats written exactly)."""
    lines = ["# wetclutch control-pressure profile (SI: s, Pa); "
             "`wetclutch simulate --profile FILE`"]
    lines += [f"# {line}" for line in comment.splitlines() if line]
    lines += [f"kind = {_toml_value(profile.kind)}",
              f"onset_time = {_toml_value(profile.onset_time)}",
              f"release_time = {_toml_value(profile.release_time)}", ""]
    if profile.parameters:
        units = {p.name: p.unit for p in family(profile.kind, max(1, sum(
            1 for n in profile.parameters if n.endswith("_dt"))))}
        lines.append("[parameters]")
        lines += [f"{name} = {_toml_value(value)}  # {units.get(name, '')}"
                  for name, value in profile.parameters.items()]
        lines.append("")
    lines += ["[table]  # the piecewise-linear p_control(t) every consumer reads",
              f"time = {_toml_value(profile.times)}  # s",
              f"p_control = {_toml_value(profile.pressures)}  # Pa", ""]
    return "\n".join(lines)


def profile_csv(profile: Profile) -> str:
    """The CSV table: ``time [s],p_control [Pa]``, floats written exactly."""
    rows = ["time [s],p_control [Pa]"]
    rows += [f"{t!r},{p!r}" for t, p in zip(profile.times, profile.pressures, strict=True)]
    return "\n".join(rows) + "\n"


def write_profile_toml(profile: Profile, path: str | Path, comment: str = "") -> None:
    """Write :func:`profile_toml` atomically."""
    from wetclutch_core.io import write_text_atomic

    write_text_atomic(path, profile_toml(profile, comment))


def write_profile_csv(profile: Profile, path: str | Path) -> None:
    """Write :func:`profile_csv` atomically."""
    from wetclutch_core.io import write_text_atomic

    write_text_atomic(path, profile_csv(profile))


def ssv_problems(profile: Profile) -> list[str]:
    """Why the profile's table cannot be the pressure-profile FMU's (empty if it can): more
    rows than the FMU's :data:`FMU_TABLE_KNOTS` knots."""
    if len(profile.times) > FMU_TABLE_KNOTS:
        return [f"the table has {len(profile.times)} rows; the pressure-profile FMU takes at most "
                f"{FMU_TABLE_KNOTS} knots"]
    return []


def profile_ssv_values(profile: Profile, component: str = SSV_COMPONENT
                       ) -> list[tuple[str, str, float | int, str, str]]:
    """(name, SSP type, value, unit, description) of the FMU parameters that make the
    pressure-profile FMU run the profile's table; names prefixed ``component.`` (a system-level
    parameter set, as ``resources/<set>.ssv`` of the .ssp; empty ``component``: unprefixed).
    Raises ProfileError when the table does not fit (:func:`ssv_problems`)."""
    problems = profile.problems() + ssv_problems(profile)
    if problems:
        raise ProfileError(problems)
    prefix = f"{component}." if component else ""
    out: list[tuple[str, str, float | int, str, str]] = [
        (f"{prefix}profile_n", "Integer", len(profile.times), "",
         "number of table knots (0: the FMU's trapezoid)")]
    for k, (t, p) in enumerate(zip(profile.times, profile.pressures, strict=True), start=1):
        out.append((f"{prefix}profile_t_{k}", "Real", float(t), "s", f"time of knot {k}"))
        out.append((f"{prefix}profile_p_{k}", "Real", float(p), "Pa", f"p_control at knot {k}"))
    return out


def profile_ssv(profile: Profile, name: str = "profile", component: str = SSV_COMPONENT,
                comment: str = "") -> str:
    """The SSP 1.0 parameter set (.ssv text) of the profile's table for the .ssp's pressure
    component (:func:`profile_ssv_values`; floats written exactly, ``repr``)."""
    from xml.etree import ElementTree as ET

    ssv = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    ssc = "http://ssp-standard.org/SSP1/SystemStructureCommon"
    ET.register_namespace("ssv", ssv)
    ET.register_namespace("ssc", ssc)
    description = (f"control-pressure profile {profile.kind} (onset {profile.onset_time!r} s, "
                   f"release {profile.release_time!r} s) as the table of the .ssp's "
                   f"{component or 'pressure'} component" + (f"; {comment}" if comment else ""))
    root = ET.Element(f"{{{ssv}}}ParameterSet", {"version": "1.0", "name": name,
                                                 "description": description,
                                                 "generationTool": "wetclutch_core.profiles"})
    parameters = ET.SubElement(root, f"{{{ssv}}}Parameters")
    for pname, kind, value, unit, text in profile_ssv_values(profile, component):
        element = ET.SubElement(parameters, f"{{{ssv}}}Parameter",
                                {"name": pname, "description": text})
        if kind == "Integer":
            ET.SubElement(element, f"{{{ssv}}}Integer", {"value": str(int(value))})
        else:
            ET.SubElement(element, f"{{{ssv}}}Real", {"value": repr(float(value)), "unit": unit})
    units = ET.SubElement(root, f"{{{ssv}}}Units")
    ET.SubElement(ET.SubElement(units, f"{{{ssc}}}Unit", {"name": "Pa"}), f"{{{ssc}}}BaseUnit",
                  {"kg": "1", "m": "-1", "s": "-2"})
    ET.SubElement(ET.SubElement(units, f"{{{ssc}}}Unit", {"name": "s"}), f"{{{ssc}}}BaseUnit",
                  {"s": "1"})
    ET.indent(root, space="  ")
    return "<?xml version='1.0' encoding='UTF-8'?>\n" + ET.tostring(root, encoding="unicode") \
        + "\n"


def write_profile_ssv(profile: Profile, path: str | Path, name: str = "profile",
                      comment: str = "") -> None:
    """Write :func:`profile_ssv` atomically."""
    from wetclutch_core.io import write_text_atomic

    write_text_atomic(path, profile_ssv(profile, name, comment=comment))


def _onset_release(times: list[float], pressures: list[float]) -> tuple[float, float]:
    """A table's onset (start of the first rise) and release (start of the final fall to 0;
    inf when the table does not end at 0)."""
    rise = next((k for k, p in enumerate(pressures) if p > 0), None)
    if rise is None:
        return 0.0, math.inf
    onset = times[rise - 1] if rise > 0 else 0.0
    if pressures[-1] != 0:
        return float(onset), math.inf
    k = len(pressures) - 1
    while k > 0 and pressures[k - 1] == 0:  # trailing zeros
        k -= 1
    while k > 0 and pressures[k - 1] > pressures[k]:  # the final fall
        k -= 1
    return float(onset), float(times[k])


def load_profile(path: str | Path) -> Profile:
    """A profile from a ``.toml`` or ``.csv`` file (module doc).  Raises ProfileError naming
    the file and every problem (unreadable, malformed, negative or above the envelope ...)."""
    path = Path(path)
    where = f"--profile {str(path)!r}"
    if not path.is_file():
        raise ProfileError([f"{where}: no such file"])
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            profile = _profile_from_toml(path)
        elif suffix == ".csv":
            profile = _profile_from_csv(path)
        else:
            raise ProfileError([f"unknown format {suffix or '(none)'!r}: use .toml or .csv"])
        profile.validate()
    except ProfileError as exc:
        raise ProfileError([f"{where}: {p}" for p in exc.problems]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError([f"{where}: cannot read it ({exc})"]) from None
    return profile


def _profile_from_toml(path: Path) -> Profile:
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError([f"not valid TOML ({exc})"]) from None
    known = {"kind", "onset_time", "release_time", "parameters", "table"}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ProfileError([f"unknown key(s) {', '.join(unknown)} (known: "
                            f"{', '.join(sorted(known))})"])
    kind = doc.get("kind", "table")
    table = doc.get("table")
    if "parameters" in doc:
        if kind not in KINDS:
            raise ProfileError([f"kind = {kind!r} with [parameters]: use "
                                f"{' or '.join(KINDS)}"])
        onset = doc.get("onset_time", ONSET_TIME)
        profile = make_profile(doc["parameters"], kind, float(onset))
        if table is not None:
            t, p = _table_lists(table)
            t_c, p_c = _compact(t, p)
            if not (np.allclose(t_c, profile.times, rtol=1e-12, atol=1e-12)
                    and len(t_c) == len(profile.times)
                    and np.allclose(p_c, profile.pressures, rtol=1e-12, atol=1e-6)):
                raise ProfileError(["[table] does not match [parameters]: delete one of them "
                                    "(the table is rebuilt from the parameters)"])
        return profile
    if table is None:
        raise ProfileError(["neither [parameters] nor [table]: give one"])
    times, pressures = _table_lists(table)
    onset, release = _onset_release(times, pressures)
    return Profile(tuple(times), tuple(pressures), float(doc.get("onset_time", onset)),
                   float(doc.get("release_time", release)), "table")


def _table_lists(table) -> tuple[list[float], list[float]]:
    if not isinstance(table, dict) or "time" not in table or "p_control" not in table:
        raise ProfileError(["[table] needs the lists time (s) and p_control (Pa)"])
    try:
        times = [float(x) for x in table["time"]]
        pressures = [float(x) for x in table["p_control"]]
    except (TypeError, ValueError):
        raise ProfileError(["[table] time and p_control must be lists of numbers"]) from None
    if len(times) != len(pressures):
        raise ProfileError([f"[table] has {len(times)} times and {len(pressures)} pressures"])
    return times, pressures


def _profile_from_csv(path: Path) -> Profile:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if not rows:
        raise ProfileError(["empty file: a header time,p_control and rows are needed"])
    header = [c.strip().split(" [")[0] for c in rows[0]]
    if "time" not in header or "p_control" not in header:
        raise ProfileError([f"header {','.join(rows[0])!r}: needs the columns time [s] and "
                            "p_control [Pa]"])
    it, ip = header.index("time"), header.index("p_control")
    times, pressures = [], []
    for n, row in enumerate(rows[1:], start=2):
        try:
            times.append(float(row[it]))
            pressures.append(float(row[ip]))
        except (ValueError, IndexError):
            raise ProfileError([f"line {n}: {','.join(row)!r} is not two numbers"]) from None
    onset, release = _onset_release(times, pressures)
    return Profile(tuple(times), tuple(pressures), onset, release, "table")


# ---------------------------------------------------------------------------------------
# a profile as the axes of a sweep point (studies/sweep/engine.PROFILE_PREFIX)
# ---------------------------------------------------------------------------------------
def profile_axes(profile: Profile) -> dict[str, float | str]:
    """The profile as point values without the prefix: ``kind``, ``onset_time`` and its
    parameters (a parametrised kind), or ``kind = "table"`` with ``t0, p0, t1, p1 ...``."""
    out: dict[str, float | str] = {"kind": profile.kind, "onset_time": profile.onset_time}
    if profile.parameters:
        out.update(profile.parameters)
        return out
    out["release_time"] = profile.release_time
    for k, (t, p) in enumerate(zip(profile.times, profile.pressures, strict=True)):
        out[f"t{k}"], out[f"p{k}"] = t, p
    return out


def profile_from_axes(values: Mapping[str, float | str]) -> Profile:
    """Inverse of :func:`profile_axes` (raises ProfileError for a bad one)."""
    values = dict(values)
    kind = values.pop("kind", "parametric")
    onset = float(values.pop("onset_time", ONSET_TIME))
    if kind != "table":
        return make_profile(values, str(kind), onset)
    release = float(values.pop("release_time"))
    n = len(values) // 2
    profile = Profile(tuple(float(values[f"t{k}"]) for k in range(n)),
                      tuple(float(values[f"p{k}"]) for k in range(n)), onset, release, "table")
    profile.validate()
    return profile
