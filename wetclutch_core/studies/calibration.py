"""``wetclutch calibrate``: fit the [assumed] parameters to the paper's Table 2 (MODEL.md 10).

Free parameters (at most four: few free parameters, MODEL.md 10), each inside physically
plausible bounds:

* ``friction_scale`` [0.5, 1.5]: level of the paper-fit friction law (MODEL.md 5).  The reading of
  the garbled Eq. 16 fixes its shape, not its level to better than a factor ~2; the bounds keep
  f_c inside 0.01..0.3 everywhere (0.035 * 0.5 .. 0.11 * 1.5).
* ``A_p`` [0.010, 0.035] m^2: effective piston area (MODEL.md 2: the paper gives none).  Lower
  bound ~0.6 x the friction annulus, upper bound a piston annulus reaching r = 0.11 m, about the
  largest that fits behind plates of R_o = 0.094 m.
* ``k_s`` [1e5, 3e6] N/m (log scale): wave-spring stiffness (paper Eq. 3 with the spring of
  parameter_sets/paper_table1.toml and a thickness delta of 0.9..2.5 mm).

Objective (least squares over the three Table 2 speeds, each residual divided by its acceptance
tolerance): engagement time (relative, 10 %), disengagement time (relative, 5 %), U_gd after
separation (absolute, 0.05).  A point that never engages gets a fixed large residual, and so
does a point whose plates still move at the end of the run (behaviour 5 of MODEL.md 8: U_gd
falls to a constant after separation).  One physical constraint is added as a residual: the
engaged clutch must *hold* the resistance torque
at the lowest control pressure of the paper's study (1.3 MPa) with a margin (default 10 %): the
paper's clutch engages at every pressure it reports, and behaviour 2 of MODEL.md 8 requires the
output shaft to reach the input speed.  The constraint uses no published number of Table 3.

The optimiser is scipy's differential evolution with a small budget (the objective is noisy at
the scale of the adaptive solver's tolerance and has a cliff where the clutch stops locking, so
a gradient method stalls); the best member is written as the parameter set ``paper_calibrated``
with the residuals and the date in its header.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wetclutch_core.parameters import ClutchParameters
from wetclutch_core.studies.paper_targets import (  # noqa: F401 (PointResult: re-exported)
    CALIBRATION_TOLERANCE,
    TABLE2,
    PaperPoint,
    PointResult,
    evaluate_point,
    simulate_point,
)

CALIBRATED_SET_NAME = "paper_calibrated"
BASE_SET_NAME = "paper_table1"
#: the lowest control pressure of the paper's study; the clutch must hold T_r there [Pa]
LOWEST_STUDY_PRESSURE = 1.3e6
#: residual of a point that never engages (the clutch does not lock within the run)
NOT_ENGAGED_RESIDUAL = 20.0
#: weight of the holding-margin constraint residual per unit of missing margin
HOLDING_WEIGHT = 50.0
#: residual of a point whose plates are still moving at the end of the run (behaviour 5 of
#: MODEL.md 8: U_gd falls to a constant once the plates have separated)
NOT_SETTLED_RESIDUAL = 5.0
U_GD_VARIANTS = ("printed", "pairs")


@dataclass(frozen=True)
class FreeParameter:
    """One calibrated parameter: name, plausible bounds (SI), log-scaled search, reason."""

    name: str
    lower: float
    upper: float
    log_scale: bool
    reason: str

    def to_unit(self, value: float) -> float:
        """Map a value to [0, 1] of the search box."""
        if self.log_scale:
            return (math.log(value) - math.log(self.lower)) / (
                math.log(self.upper) - math.log(self.lower))
        return (value - self.lower) / (self.upper - self.lower)

    def from_unit(self, u: float) -> float:
        """Inverse of :meth:`to_unit`."""
        u = min(max(u, 0.0), 1.0)
        if self.log_scale:
            return math.exp(math.log(self.lower) + u * (math.log(self.upper)
                                                         - math.log(self.lower)))
        return self.lower + u * (self.upper - self.lower)


FREE_PARAMETERS: tuple[FreeParameter, ...] = (
    FreeParameter("friction_scale", 0.5, 1.5, False,
                  "level of the paper-fit friction law: sets the slipping torque above T_r"),
    FreeParameter("A_p", 0.010, 0.035, False,
                  "effective piston area (not in the paper): sets the clamp force"),
    FreeParameter("k_s", 1.0e5, 3.0e6, True,
                  "wave-spring stiffness (Eq. 3 inputs not in the paper): sets how fast the "
                  "pack separates"),
)


@dataclass
class Evaluation:
    """Residual vector of one parameter vector, and what it was made of."""

    values: dict[str, float]
    residuals: np.ndarray
    points: list[PointResult]
    holding_ratio: float

    @property
    def cost(self) -> float:
        return float(0.5 * np.sum(self.residuals**2))


@dataclass
class CalibrationSettings:
    """Knobs of the fit (defaults: the documented calibration)."""

    u_gd_variant: str = "printed"
    u_gd_weight: float = 0.2
    holding_margin: float = 1.10
    maxiter: int = 15
    popsize: int = 6
    seed: int = 20240902
    free: tuple[FreeParameter, ...] = field(default=FREE_PARAMETERS)
    points: tuple[PaperPoint, ...] = field(default=TABLE2)


def holding_capacity_ratio(params: ClutchParameters, engaged_result,
                           pressure: float = LOWEST_STUDY_PRESSURE) -> float:
    """Static torque capacity at control pressure ``pressure`` over T_r (MODEL.md 4-5, 11c).

    From the engaged state of ``engaged_result`` (at 1.9 s, before the release), the clamp
    force the end plate takes is scaled to ``pressure`` by the piston area:
    F = F_end - (p_max - p) A_p.  With all of it carried by the asperities, P = F / A_n and
    the capacity is n (2 pi/3)(R_o^3 - R_i^3) f_c(T, v=0, P) P.
    """
    from wetclutch_core.model import Slot, pack_parameters
    from wetclutch_core.physics.friction import friction_coefficient
    from wetclutch_core.physics.friction_shape import pressure_factor

    t = engaged_result.times
    k = int(np.searchsorted(t, 1.9))
    k = min(k, t.size - 1)
    p_max = float(engaged_result["p_control"][k])
    clamp = float(engaged_result["clamp_force"][k]) - (p_max - pressure) * params.A_p
    if clamp <= 0.0:
        return 0.0
    P_asp = clamp / params.friction_area
    packed = pack_parameters(params)
    f0 = friction_coefficient(packed[Slot.friction_coefficients:],
                              float(engaged_result.scenario.T_oil), 0.0, P_asp)
    # MODEL.md 11c: the pressure factor of the friction coefficient (1 when off)
    f0 *= pressure_factor(P_asp, params.friction_pressure_exponent,
                          params.friction_pressure_reference,
                          params.friction_pressure_sharpness)[0]
    moment = 2.0 * math.pi / 3.0 * (params.R_o**3 - params.R_i**3)
    return params.n_pairs * moment * f0 * P_asp / params.T_r if params.T_r > 0 else math.inf


def point_residuals(pr: PointResult, u_gd_variant: str, u_gd_weight: float = 1.0) -> list[float]:
    """(t_e, t_d, U_gd) residuals of one point, each over its acceptance tolerance.

    The U_gd residual is multiplied by ``u_gd_weight``.
    """
    tol_e, tol_d, tol_u = CALIBRATION_TOLERANCE
    p = pr.point
    u_model = (pr.gap_deviation_coefficient if u_gd_variant == "printed"
               else pr.gap_deviation_coefficient_pairs)
    out = []
    for model, paper, tol, relative, weight in (
            (pr.engagement_time_s, p.engagement_time_s, tol_e, True, 1.0),
            (pr.disengagement_time_s, p.disengagement_time_s, tol_d, True, 1.0),
            (u_model, p.gap_deviation_coefficient, tol_u, False, u_gd_weight)):
        if paper is None:
            continue
        if not math.isfinite(model):
            out.append(NOT_ENGAGED_RESIDUAL * weight)
            continue
        err = (model - paper) / paper if relative else model - paper
        out.append(weight * err / tol)
    return out


def evaluate(base: ClutchParameters, values: dict[str, float],
             settings: CalibrationSettings) -> Evaluation:
    """Residuals of the parameter values ``values`` (SI) on ``settings.points``."""
    params = base.replace(**values)
    residuals: list[float] = []
    points = []
    holding = math.nan
    for point in settings.points:
        pr, result = evaluate_point(params, point)
        points.append(pr)
        residuals += point_residuals(pr, settings.u_gd_variant, settings.u_gd_weight)
        residuals.append(0.0 if pr.settled else NOT_SETTLED_RESIDUAL)
        if result is not None and math.isnan(holding):
            holding = holding_capacity_ratio(params, result)
    if math.isnan(holding):
        holding = 0.0
    residuals.append(HOLDING_WEIGHT * max(0.0, settings.holding_margin - holding))
    return Evaluation(dict(values), np.asarray(residuals, float), points, holding)


def calibrate(base: ClutchParameters, settings: CalibrationSettings,
              progress: Callable[[Evaluation], None] | None = None) -> Evaluation:
    """Differential evolution over the unit box of ``settings.free``: the best evaluation
    whose holding ratio meets ``settings.holding_margin``, else the best one (check
    ``holding_ratio`` of the result)."""
    from scipy.optimize import differential_evolution

    free = settings.free
    best: list[Evaluation] = []
    feasible: list[Evaluation] = []  # best that meets the holding margin (a hard constraint)

    def values_of(u: Sequence[float]) -> dict[str, float]:
        return {fp.name: fp.from_unit(float(x)) for fp, x in zip(free, u, strict=True)}

    def objective(u: np.ndarray) -> float:
        ev = evaluate(base, values_of(u), settings)
        if not best or ev.cost < best[0].cost:
            best[:] = [ev]
        if ev.holding_ratio >= settings.holding_margin and (
                not feasible or ev.cost < feasible[0].cost):
            feasible[:] = [ev]
        if progress is not None:
            progress(ev)
        return ev.cost

    x0 = np.array([fp.to_unit(getattr(base, fp.name)) for fp in free])
    x0 = np.clip(x0, 0.0, 1.0)
    differential_evolution(objective, [(0.0, 1.0)] * len(free), maxiter=settings.maxiter,
                           popsize=settings.popsize, seed=settings.seed, polish=False,
                           init="latinhypercube", x0=x0, tol=1e-3, updating="immediate")
    # the holding margin is a requirement, not a preference: the best evaluation that meets
    # it, if any did; else the best of all, which the caller reports as failing it
    return (feasible or best)[0]


def expected_evaluations(settings: CalibrationSettings) -> int:
    """Upper bound of objective evaluations of :func:`calibrate` (for the progress bar)."""
    members = settings.popsize * len(settings.free)
    return members * (settings.maxiter + 1)


def residual_table(ev: Evaluation, u_gd_variant: str) -> list[str]:
    """Human-readable lines: paper vs model per point, and the holding ratio."""
    lines = []
    for pr in ev.points:
        p = pr.point
        u = (pr.gap_deviation_coefficient if u_gd_variant == "printed"
             else pr.gap_deviation_coefficient_pairs)
        lines.append(
            f"{p.rotation_speed_rpm:g} rpm {p.oil_pressure_MPa:g} MPa: "
            f"t_e {_f(pr.engagement_time_s)} s (paper {p.engagement_time_s}), "
            f"t_d {_f(pr.disengagement_time_s)} s (paper {p.disengagement_time_s}), "
            f"U_gd[{u_gd_variant}] {_f(u)} (paper {p.gap_deviation_coefficient})")
    lines.append(f"holding capacity at 1.3 MPa / T_r = {ev.holding_ratio:.3f}; settled: "
                 + ", ".join("yes" if pr.settled else "no" for pr in ev.points))
    lines.append(f"cost 0.5*sum(r^2) = {ev.cost:.4g}, residuals = "
                 + ", ".join(f"{r:+.3f}" for r in ev.residuals))
    return lines


def _f(x: float) -> str:
    return f"{x:.4f}" if math.isfinite(x) else "nan"


def write_calibrated_set(params: ClutchParameters, ev: Evaluation, settings: CalibrationSettings,
                         path: Path, base: ClutchParameters, base_name: str) -> None:
    """Write the calibrated set as TOML with the fit's residuals and date in the header."""
    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.parameters import to_toml

    today = _dt.date.today().isoformat()
    header_lines = [
        f'Parameter set "{CALIBRATED_SET_NAME}": written by `wetclutch calibrate` on {today}.',
        f"Base set: {base_name}; free parameters fitted to the paper's Table 2 (rotation-speed",
        "sweep at 1.6 MPa) by differential evolution "
        f"(maxiter {settings.maxiter}, popsize {settings.popsize}, seed {settings.seed}).",
        f"U_gd variant fitted: {settings.u_gd_variant} (weight {settings.u_gd_weight:g}); "
        "holding margin at 1.3 MPa: "
        f"{settings.holding_margin:g} x T_r.",
        "",
        "Calibrated values (bounds) vs the assumed defaults of the base set:",
    ]
    for fp in settings.free:
        header_lines.append(f"  {fp.name} = {ev.values[fp.name]:.6g}  [{fp.lower:g}, {fp.upper:g}]"
                            f"  (was {getattr(base, fp.name):.6g}): {fp.reason}")
    header_lines += ["", "Fit residuals (paper vs model):"]
    header_lines += [f"  {line}" for line in residual_table(ev, settings.u_gd_variant)]
    if ev.holding_ratio < settings.holding_margin:
        header_lines += ["", f"WARNING: the holding constraint is not met ({ev.holding_ratio:.3f} "
                         f"< {settings.holding_margin:g} x T_r at 1.3 MPa)."]
    header_lines += ["", "See docs/VALIDATION.md for what the fit reaches and what it cannot."]
    meta = {
        "name": CALIBRATED_SET_NAME,
        "source": f"{base_name} + `wetclutch calibrate` against the paper's Table 2",
        "date": today,
        "free_parameters": [fp.name for fp in settings.free],
        "bounds_lower": [fp.lower for fp in settings.free],
        "bounds_upper": [fp.upper for fp in settings.free],
        "u_gd_variant": settings.u_gd_variant,
        "u_gd_weight": settings.u_gd_weight,
        "holding_margin": settings.holding_margin,
        "cost": ev.cost,
        "residuals": [float(r) for r in ev.residuals],
        "holding_ratio_1p3MPa": ev.holding_ratio,
        "holding_constraint_met": bool(ev.holding_ratio >= settings.holding_margin),
    }
    write_text_atomic(path, to_toml(params, meta, "\n".join(header_lines)))


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch calibrate``."""
    from wetclutch_core.commands.args import count_type, nonnegative_float, seed_type

    parser.add_argument("--base", metavar="NAME_OR_FILE", default=BASE_SET_NAME,
                        help=f"parameter set to start from (default: {BASE_SET_NAME}; never the "
                             "calibrated set itself)")
    parser.add_argument("--out", metavar="FILE.toml", default=f"{CALIBRATED_SET_NAME}.toml",
                        help="where to write the calibrated set (default: %(default)s in the "
                             "working directory; use it with --params FILE in any command)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    parser.add_argument("--maxiter", type=count_type(1), default=CalibrationSettings.maxiter,
                        help="differential-evolution generations (default %(default)s)")
    parser.add_argument("--popsize", type=count_type(1), default=CalibrationSettings.popsize,
                        help="population per free parameter (default %(default)s)")
    parser.add_argument("--seed", type=seed_type, default=CalibrationSettings.seed,
                        help="random seed (default %(default)s)")
    parser.add_argument("--u-gd-variant", choices=U_GD_VARIANTS, default="printed",
                        help="U_gd fitted: printed Eq. 18 (gaps 0..n over n) or the n pairs")
    parser.add_argument("--u-gd-weight", type=nonnegative_float, default=0.2,
                        help="weight of the U_gd residuals (default %(default)s: the separated "
                             "gap pattern is not reachable, see docs/VALIDATION.md, and a full "
                             "weight would let it dictate the times)")
    parser.add_argument("--holding-margin", type=nonnegative_float, default=1.10,
                        help="required static torque capacity at 1.3 MPa over T_r "
                             "(default %(default)s)")
    parser.add_argument("--dry-run", action="store_true",
                        help="evaluate the base set's residuals only, write nothing")


def run(args: argparse.Namespace) -> int:
    """``wetclutch calibrate``: fit friction_scale, A_p and k_s to Table 2 (MODEL.md 10).

    Writes the calibrated set (TOML with the residuals and date in its header) to --out,
    paper_calibrated.toml in the working directory by default; use it with --params FILE.
    Exit status 1 when no evaluation met the holding margin (the set is still written, and
    its header says so).
    """
    from wetclutch_core.commands.progress import progress_bar

    base, path = validate(args)
    settings = CalibrationSettings(u_gd_variant=args.u_gd_variant, u_gd_weight=args.u_gd_weight,
                                   holding_margin=args.holding_margin, maxiter=args.maxiter,
                                   popsize=args.popsize, seed=args.seed)
    start = {fp.name: getattr(base, fp.name) for fp in settings.free}
    for fp in settings.free:
        if not fp.lower <= start[fp.name] <= fp.upper:
            start[fp.name] = min(max(start[fp.name], fp.lower), fp.upper)
    print(f"wetclutch calibrate: base set {args.base}; free: "
          + ", ".join(f"{fp.name} in [{fp.lower:g}, {fp.upper:g}]" for fp in settings.free))
    initial = evaluate(base, start, settings)
    print("  base set:")
    for line in residual_table(initial, settings.u_gd_variant):
        print(f"    {line}")
    if args.dry_run:
        return 0
    bar = progress_bar(expected_evaluations(settings), "calibrate", "eval")
    best_cost = [initial.cost]

    def progress(ev: Evaluation) -> None:
        best_cost[0] = min(best_cost[0], ev.cost)
        bar.update(1)
        bar.set_postfix(best=f"{best_cost[0]:.3g}")

    try:
        best = calibrate(base, settings, progress)
    finally:
        bar.close()
    if initial.cost < best.cost:
        best = initial
    params = base.replace(**best.values)
    met = best.holding_ratio >= settings.holding_margin
    write_calibrated_set(params, best, settings, path, base, args.base)
    print("  calibrated:")
    for fp in settings.free:
        print(f"    {fp.name:16s} = {best.values[fp.name]:.6g}  (was {start[fp.name]:.6g})")
    for line in residual_table(best, settings.u_gd_variant):
        print(f"    {line}")
    print(f"  parameter set -> {path}  (use it: wetclutch simulate --params {path})")
    if not met:
        print(f"wetclutch calibrate: the holding constraint is NOT met: capacity at 1.3 MPa is "
              f"{best.holding_ratio:.3f} x T_r, the margin asks for "
              f"{settings.holding_margin:g} (no evaluation met it; try more --maxiter or "
              "--popsize, or a lower --holding-margin)", file=sys.stderr)
        return 1
    return 0


#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True


def validate(args: argparse.Namespace) -> tuple[ClutchParameters, Path]:
    """(base set, output path) after checking every argument (CliError naming every one)."""
    from wetclutch_core.commands.args import (
        argument_problems,
        output_file_problems,
        raise_problems,
    )
    from wetclutch_core.parameters import ParameterError, load_parameters

    problems = argument_problems(args)
    base = None
    try:
        base = load_parameters(args.base)
    except ParameterError as exc:
        problems += [f"--base {p}" for p in exc.problems]
    if not args.dry_run:
        problems += output_file_problems(args.out, "--out", ["toml"])
        if args.out.strip() and Path(args.out).is_file() and not args.force:
            problems.append(f"--out {args.out!r} exists; add --force to overwrite it or "
                            "choose another file")
    raise_problems(problems, "wetclutch calibrate")
    return base, Path(args.out)
