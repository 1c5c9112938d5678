"""Control-profile design: the pressure profile that minimises a metric within bounds on others,
over one or several operating points (the command: commands/optimize.py).

The optimiser is scipy's :func:`scipy.optimize.differential_evolution` followed by COBYLA
(:func:`scipy.optimize.minimize`), both already dependencies and well kept, neither needing
gradients (each candidate is a stiff simulation whose metrics are piecewise smooth:
engagement is a crossing time, the overshoot a maximum).  A single-objective run has two
phases (:func:`_de_runs`): a global differential evolution (``1 - LOCAL_SHARE`` of the
budget) over the fill pulse of a parametric profile (:data:`GLOBAL_PARAMETERS`, the rest at
the paper's values) on the objective plus a penalty on the constraint violations, its start
population a Latin hypercube with the paper's profile as first member, evaluated a whole
generation at once (``vectorized``), which is what lets the candidates run in parallel through
the sweep engine; then COBYLA from its best feasible candidate with every parameter free and
the constraints as constraints, which walks along the boundary where the optimum of a
"sooner within a bound" problem sits.  docs/OPTIMIZE.md gives the measurements behind each
choice.  With a fixed seed the run is deterministic, so ``--resume`` replays an interrupted
run from its journal: the optimiser asks for the same candidates, the ones already computed
are read back, the rest are computed.

A Pareto front of two metrics is traced by the epsilon-constraint method: a sequence of runs,
each minimising the first metric with the second bounded by a level between the fastest
design's and the baseline's, each warm-started from the best candidates so far; the front is the
non-dominated set of every feasible candidate evaluated.

Evaluations: each candidate profile at each operating point is one sweep point (the engine's
``profile.*`` axes, studies/sweep/engine.py): local processes by default, Dask with a
scheduler, one row per point journaled as it finishes (``evaluations.jsonl`` in the output
folder).  Ctrl-C keeps every finished row; the same call with ``resume=True`` continues.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wetclutch_core.profiles import (
    DEFAULT_PRESSURE_LIMIT,
    Profile,
    ProfileError,
    bounds_problems,
    default_bounds,
    family,
    make_profile,
    paper_values,
    profile_axes,
)
from wetclutch_core.studies.optimize.objectives import (
    DEFAULT_CONSTRAINTS,
    DEFAULT_OBJECTIVE,
    METRIC_UNITS,
    Constraint,
    metric_problems,
    parse_constraint,
)

AGGREGATES = ("worst", "mean")
#: the journal of every evaluation in the output folder (one JSON line per simulation)
JOURNAL = "evaluations.jsonl"
#: a violated or unreachable constraint counts this much (relative units) when not measurable
UNMEASURED_VIOLATION = 10.0
#: epsilon levels of a Pareto run (at most; each needs MIN_BUDGET candidates)
PARETO_LEVELS = 12
#: members of a generation per free parameter (small: more generations in a small budget)
POPULATION_PER_PARAMETER = 2
#: the solver's step budget of one candidate run: about 30x the paper scenario's steps (the
#: ratio is rendered in OPTIMIZE.md; a run that needs more is chattering; it fails, is
#: recorded, and counts as infeasible) -- a
#: handful of such candidates would otherwise take minutes each at the default 5e6 steps
CANDIDATE_MAX_STEPS = 100_000
#: the smallest budget: differential evolution's smallest population
MIN_BUDGET = 5
#: the method's version: a journal of another version is refused by --resume (its candidates
#: were asked for by another sequence); 2: the two-phase method below (1: one DE run)
METHOD_VERSION = 2
#: share of a single-objective budget given to the local phase (COBYLA from the best candidate)
LOCAL_SHARE = 0.3
#: a budget below this runs the global phase only (a local phase needs a few steps per parameter)
MIN_TWO_PHASE_BUDGET = 20
#: the global phase's weight of the summed relative constraint violations added to the
#: objective (relative to the baseline's); a violation of 1 % of a bound costs 50 % of the
#: baseline's objective, so a feasible candidate nearly always wins, yet the population can
#: stand just outside the thin feasible set and move along it
PENALTY = 50.0
#: the parameters the global phase searches for the parametric kind (the fill pulse added to the
#: paper's ramp-hold-release; the others stay at the paper's values); the local phase frees all
GLOBAL_PARAMETERS = ("fill_pressure", "fill_duration")
#: the global phase's mutation strategy (two difference vectors: more spread around the best
#: in a population of 5; best1bin collapsed onto the first feasible point, section "The
#: optimiser" of docs/OPTIMIZE.md)
STRATEGY = "best2bin"
#: COBYLA's first step, as a share of every free parameter's range
LOCAL_STEP = 0.05
#: a non-finite objective (no engagement) counts as this multiple of the baseline's
UNMEASURED_OBJECTIVE = 10.0


@dataclass(frozen=True)
class DesignProblem:
    """What to design: objectives, constraints, operating points, the profile's bounds.

    ``objectives``: one metric to minimise, or two for a Pareto front (the first minimised
    under an epsilon bound on the second).  ``points``: operating points, dicts of ``rpm``,
    ``oil_temp_c`` (display units) and optionally parameter overrides (``I_f``); the profile
    must meet every constraint at every point, the objective is the ``aggregate`` over the
    points (``worst``: the largest; ``mean``: weighted by ``weights``).  ``bounds``: (lower,
    upper) [SI] of every parameter of the ``kind`` (lower == upper: fixed).  ``pressure_mpa``:
    the held pressure of the baseline, the paper's scenario, at every point.  ``budget``:
    candidate profiles evaluated (each at every point).
    """

    objectives: tuple[str, ...] = (DEFAULT_OBJECTIVE,)
    constraints: tuple[Constraint, ...] = ()
    points: tuple[dict, ...] = ({},)
    bounds: dict = field(default_factory=dict)
    kind: str = "parametric"
    knots: int = 4
    aggregate: str = "worst"
    weights: tuple[float, ...] | None = None
    pressure_mpa: float = 1.6
    pressure_limit: float = DEFAULT_PRESSURE_LIMIT
    budget: int = 200
    seed: int = 0

    @property
    def names(self) -> list[str]:
        return [p.name for p in family(self.kind, self.knots)]

    @property
    def free(self) -> list[str]:
        return [n for n in self.names if self.bounds[n][0] < self.bounds[n][1]]

    @property
    def fixed(self) -> dict[str, float]:
        return {n: float(self.bounds[n][0]) for n in self.names
                if self.bounds[n][0] == self.bounds[n][1]}

    def baseline_values(self) -> dict[str, float]:
        return paper_values(self.pressure_mpa * 1e6, self.kind, self.knots)

    def baseline_outside(self) -> list[str]:
        """The paper's parameter values outside the bounds (empty: the paper's profile is a
        candidate of the box, the start population's first member, so the optimum is never
        worse than it when it is feasible).  Outside, the start population has its nearest
        point of the box instead, which need not meet the bounds the paper's profile meets."""
        return [f"{n} = {v:g} outside {self.bounds[n][0]:g}..{self.bounds[n][1]:g}"
                for n, v in self.baseline_values().items()
                if n in self.bounds and not self.bounds[n][0] <= v <= self.bounds[n][1]]

    def problems(self) -> list[str]:
        """Every problem of the definition (empty: it can run)."""
        out = []
        if not 1 <= len(self.objectives) <= 2:
            out.append(f"objectives {list(self.objectives)}: give one metric to minimise, or "
                       "two for a Pareto front")
        for name in self.objectives:
            out += metric_problems(name, "objective")
        if len(set(self.objectives)) != len(self.objectives):
            out.append("the two objectives of a Pareto run must differ")
        least = MIN_BUDGET * (3 if len(self.objectives) == 2 else 1)
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) \
                or self.budget < least:
            out.append(f"budget {self.budget!r}: must be a whole number >= {least} (candidate "
                       "profiles to evaluate; differential evolution's smallest population is "
                       f"{MIN_BUDGET}" + (", a Pareto run needs 3 of them" if least > MIN_BUDGET
                                          else "") + ")")
        if self.aggregate not in AGGREGATES:
            out.append(f"aggregate {self.aggregate!r}: use {' or '.join(AGGREGATES)}")
        if not self.points:
            out.append("no operating point")
        if self.weights is not None:
            if len(self.weights) != len(self.points):
                out.append(f"{len(self.weights)} weight(s) for {len(self.points)} operating "
                           "point(s): give one per point")
            elif any(not (math.isfinite(w) and w >= 0) for w in self.weights) \
                    or sum(self.weights) <= 0:
                out.append("weights must be finite, >= 0 and not all 0")
            if self.aggregate != "mean":
                out.append("weights apply to aggregate = mean only")
        try:
            out += bounds_problems(self.bounds, self.kind, self.knots, self.pressure_limit)
            if not out:
                missing = [n for n in self.names if n not in self.bounds]
                if missing:
                    out.append(f"no bounds for {', '.join(missing)}")
        except ProfileError as exc:
            out += exc.problems
        if not (math.isfinite(self.pressure_mpa) and 0 < self.pressure_mpa * 1e6
                <= self.pressure_limit):
            out.append(f"pressure_mpa {self.pressure_mpa!r}: the baseline's held pressure must "
                       f"be > 0 and <= the pressure limit {self.pressure_limit / 1e6:g} MPa")
        return out

    def to_dict(self) -> dict:
        return {"objectives": list(self.objectives),
                "constraints": [c.text() for c in self.constraints],
                "points": [dict(p) for p in self.points], "bounds": {
                    n: list(map(float, b)) for n, b in self.bounds.items()},
                "kind": self.kind, "knots": self.knots, "aggregate": self.aggregate,
                "weights": list(self.weights) if self.weights else None,
                "pressure_mpa": self.pressure_mpa, "pressure_limit_Pa": self.pressure_limit,
                "budget": self.budget, "seed": self.seed,
                "baseline_outside_bounds": self.baseline_outside()}


def make_problem(objectives: Sequence[str] = (DEFAULT_OBJECTIVE,),
                 constraints: Sequence[str] = DEFAULT_CONSTRAINTS,
                 points: Sequence[dict] = ({},), bounds: dict | None = None,
                 kind: str = "parametric", knots: int = 4, aggregate: str = "worst",
                 weights: Sequence[float] | None = None, pressure_mpa: float = 1.6,
                 pressure_limit: float = DEFAULT_PRESSURE_LIMIT, budget: int = 200,
                 seed: int = 0) -> tuple[DesignProblem | None, list[str]]:
    """A DesignProblem from plain values (``constraints`` as text, ``bounds`` only those
    that differ from the defaults), and its problems (None when there are any)."""
    problems = []
    parsed = []
    for text in constraints:
        c, bad = parse_constraint(text)
        problems += bad
        if c is not None:
            parsed.append(c)
    try:
        full = default_bounds(kind, knots, pressure_mpa * 1e6)
    except ProfileError as exc:
        return None, problems + exc.problems
    if bounds is not None:
        if not bounds:
            return None, problems + ["the bounds are empty: give at least one parameter a "
                                     "range lower < upper"]
        unknown = [n for n in bounds if n not in full]
        if unknown:
            problems.append(f"bound of unknown parameter(s) {', '.join(unknown)} (the {kind} "
                            f"profile has {', '.join(full)})")
        full.update({n: tuple(float(x) for x in b) for n, b in bounds.items() if n in full})
    problem = DesignProblem(tuple(objectives), tuple(parsed), tuple(dict(p) for p in points),
                            full, kind, knots, aggregate,
                            tuple(weights) if weights is not None else None, pressure_mpa,
                            pressure_limit, budget, seed)
    problems += problem.problems()
    return (None, problems) if problems else (problem, [])


# ---------------------------------------------------------------------------------------
@dataclass
class Candidate:
    """One profile evaluated at every point: its rows and what the optimiser sees."""

    index: int
    values: dict[str, float]
    rows: list[dict]
    objective: float = math.nan
    objective2: float = math.nan
    #: per constraint (and "engaged" first): worst relative violation over the points (> 0)
    violations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: per constraint: worst margin over the points [the metric's unit] (>= 0: met)
    margins: dict[str, float] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.violations <= 0.0))

    def profile(self, kind: str) -> Profile:
        return make_profile(self.values, kind)


class OptimizeInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run, after every finished evaluation was journaled."""

    def __init__(self, kept: int, journal: Path | None) -> None:
        super().__init__(f"{kept} evaluation(s) kept")
        self.kept, self.journal = kept, journal


def config_id(problem: DesignProblem, params, t_end: float, options) -> str:
    """Fingerprint of what fixes a run's evaluations: the problem, the parameters, t_end, the
    solver options and the model's compiled sources (--resume refuses other runs' rows)."""
    from wetclutch_core._jit import kernel_sources_hash

    fixed = {"problem": problem.to_dict(), "parameters": params.to_dict(), "t_end_s": t_end,
             "solver": dataclasses.asdict(options), "kernels": kernel_sources_hash(),
             "method": METHOD_VERSION}
    text = json.dumps(fixed, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _key(values: dict[str, float], names: Sequence[str]) -> tuple:
    return tuple(float(values[n]).hex() for n in names)


class Evaluator:
    """Candidates through the sweep engine, each row journaled; cached by exact values."""

    def __init__(self, problem: DesignProblem, params, backend, t_end: float, options,
                 journal: Path | None, cid: str, resume: bool, progress) -> None:
        from wetclutch_core.studies.sweep.store import read_journal

        self.problem, self.params, self.backend = problem, params, backend
        self.t_end, self.options, self.cid = t_end, options, cid
        self.names = problem.names
        self.cache: dict[tuple, dict[int, dict]] = {}
        self.candidates: list[Candidate] = []
        self.by_key: dict[tuple, Candidate] = {}
        self.baseline: list[dict] | None = None
        self.computed = 0  # simulations run now (not read back)
        self.reused = 0
        self.progress = progress
        self.journal_path = journal
        self._journal = None
        if journal is not None:
            kept = read_journal(journal) if resume else []
            foreign = [r for r in kept if r.get("config_id") != cid]
            if foreign:
                raise ValueError(f"--resume: {len(foreign)} evaluation(s) in {str(journal)!r} "
                                 "are of another run (problem, parameters, t_end, solver, "
                                 "model version or optimiser version "
                                 f"{METHOD_VERSION}); use another --out, or that run's "
                                 "arguments")
            for row in kept:
                if row.get("status") is not None:
                    self.cache.setdefault(tuple(row["key"]), {})[row["point_index"]] = row
            self._journal = open(journal, "w", encoding="utf-8")
            for rows in self.cache.values():
                for row in rows.values():
                    self._journal.write(json.dumps(row) + "\n")
            self._journal.flush()

    def close(self) -> None:
        if self._journal is not None:
            self._journal.close()
            self._journal = None

    def values_of(self, x: np.ndarray) -> dict[str, float]:
        values = dict(self.problem.fixed)
        values.update({n: float(v) for n, v in zip(self.problem.free, x, strict=True)})
        return {n: values[n] for n in self.names}

    def _tasks(self, batch: list[tuple[tuple, dict]]) -> list:
        from wetclutch_core.studies.sweep.engine import PROFILE_PREFIX, PointTask

        tasks = []
        for key, values in batch:
            have = self.cache.get(key, {})
            axes = {PROFILE_PREFIX + k: v for k, v in profile_axes(
                make_profile(values, self.problem.kind)).items()}
            for i, point in enumerate(self.problem.points):
                if i in have:
                    continue
                given = {k: v for k, v in point.items()}
                nominal = tuple(n for n in ("rpm", "pressure_mpa", "oil_temp_c")
                                if n not in given)
                task = PointTask(len(tasks), {**given, **axes}, self.params, self.t_end,
                                 self.options, nominal)
                tasks.append((key, i, task))
        return tasks

    def run_rows(self, batch: list[tuple[tuple, dict]], role: str) -> None:
        """Compute every missing (candidate, point) row of ``batch``, journaling each."""
        pending = self._tasks(batch)
        if not pending:
            return
        by_index = {task.index: (key, i) for key, i, task in pending}
        for row in self.backend.run([task for _, _, task in pending]):
            key, i = by_index[row["point"]]
            row = {k: v for k, v in row.items() if not k.startswith("profile.")}
            row.update(key=list(key), point_index=i, role=role, config_id=self.cid)
            self.cache.setdefault(key, {})[i] = row
            self.computed += 1
            if self._journal is not None:
                self._journal.write(json.dumps(row) + "\n")
                self._journal.flush()
            if self.progress is not None:
                self.progress.update(1)

    def evaluate_baseline(self) -> list[dict]:
        values = self.problem.baseline_values()
        key = _key(values, self.names)
        self.run_rows([(key, values)], "baseline")
        self.baseline = [self.cache[key][i] for i in range(len(self.problem.points))]
        return self.baseline

    def evaluate(self, X: np.ndarray, role: str = "candidate") -> list[Candidate]:
        """The candidates of the rows of ``X`` (free parameters in ``problem.free`` order)."""
        batch, seen = [], set()
        for x in np.atleast_2d(X):
            values = self.values_of(x)
            key = _key(values, self.names)
            if key not in self.by_key and key not in seen:
                seen.add(key)
                batch.append((key, values))
        n_new = sum(1 for key, _ in batch if len(self.cache.get(key, {}))
                    < len(self.problem.points))
        self.reused += len(batch) - n_new
        self.run_rows(batch, role)
        for key, values in batch:
            rows = [self.cache[key][i] for i in range(len(self.problem.points))]
            cand = self._score(Candidate(len(self.candidates), values, rows))
            self.candidates.append(cand)
            self.by_key[key] = cand
        self._show_best()
        return [self.by_key[_key(self.values_of(x), self.names)] for x in np.atleast_2d(X)]

    def _aggregate(self, values: list[float]) -> float:
        v = np.asarray(values, float)
        if not np.all(np.isfinite(v)):
            return math.nan
        if self.problem.aggregate == "worst":
            return float(v.max())
        w = np.asarray(self.problem.weights or [1.0] * len(v), float)
        return float(np.sum(w * v) / np.sum(w))

    def _score(self, cand: Candidate) -> Candidate:
        p = self.problem
        base = self.baseline or cand.rows
        cand.objective = self._aggregate([r.get(p.objectives[0], math.nan) for r in cand.rows])
        if len(p.objectives) > 1:
            cand.objective2 = self._aggregate([r.get(p.objectives[1], math.nan)
                                               for r in cand.rows])
        release = cand.values.get("release_start", math.inf)
        engaged = all(r["status"] == "ok" and math.isfinite(r["engagement_time_s"])
                      and r["engagement_time_s"] < release for r in cand.rows)
        violations = [0.0 if engaged else UNMEASURED_VIOLATION]
        for c in p.constraints:
            margins, worst = [], 0.0
            for row, b in zip(cand.rows, base, strict=True):
                margin, bound = c.margin(row, b), c.bound(b)
                margins.append(margin)
                scale = abs(bound) if math.isfinite(bound) and bound != 0 else 1.0
                worst = max(worst, -margin / scale if math.isfinite(margin)
                            else UNMEASURED_VIOLATION)
            cand.margins[c.text()] = min(margins) if all(map(math.isfinite, margins)) \
                else math.nan
            violations.append(worst)
        cand.violations = np.asarray(violations, float)
        return cand

    def best(self, epsilon: float | None = None) -> Candidate | None:
        """The feasible candidate with the smallest objective (and objective2 <= epsilon)."""
        ok = [c for c in self.candidates if c.feasible and math.isfinite(c.objective)
              and (epsilon is None or c.objective2 <= epsilon)]
        return min(ok, key=lambda c: (c.objective, c.index)) if ok else None

    def _show_best(self) -> None:
        if self.progress is None:
            return
        best = self.best()
        self.progress.set_postfix(candidates=len(self.candidates),
                                  best=f"{best.objective:.4g}" if best else "none feasible",
                                  refresh=False)


# ---------------------------------------------------------------------------------------
@dataclass
class OptimizeResult:
    problem: DesignProblem
    baseline: list[dict]
    best: Candidate | None
    candidates: list[Candidate]
    pareto: list[Candidate]
    simulations_computed: int
    simulations_reused: int
    wall_time_s: float
    startup_time_s: float
    backend: str
    workers: int
    config_id: str
    t_end: float
    generations: int = 0

    @property
    def evaluations(self) -> int:
        return len(self.candidates)


def _population_size(n_free: int, budget: int) -> int:
    """Members of a generation: POPULATION_PER_PARAMETER per free parameter, at least 5 and at
    most a fifth of the budget (so that at least 4 generations follow the first)."""
    return int(max(MIN_BUDGET, min(POPULATION_PER_PARAMETER * n_free, budget // 5, 64)))


def run_optimize(problem: DesignProblem, params, *, out: str | Path | None = None,
                 resume: bool = False, workers: int | None = None, scheduler: Any = None,
                 progress: bool = True, options=None, t_end: float | None = None
                 ) -> OptimizeResult:
    """Design the profile of ``problem`` (module doc); the journal goes to ``out``/JOURNAL.

    Raises ValueError for a problem with problems (``problem.problems()``), and
    :class:`OptimizeInterrupted` on Ctrl-C after the journal is complete.
    """
    from scipy.optimize import NonlinearConstraint, differential_evolution

    from wetclutch_core.solver import SolverOptions
    from wetclutch_core.studies.sweep.engine import make_backend

    found = problem.problems()
    if found:
        raise ValueError("; ".join(found))
    options = options or SolverOptions(max_steps=CANDIDATE_MAX_STEPS)
    if t_end is None:
        t_end = default_t_end(problem)
    cid = config_id(problem, params, t_end, options)
    journal = Path(out) / JOURNAL if out is not None else None
    total = (problem.budget + 1) * len(problem.points)
    backend = make_backend(workers, scheduler, points=max(2, len(problem.points) * 8))
    bar = None
    t0 = time.perf_counter()
    interrupted = False
    # the journal is read (and a foreign one refused) before any worker starts
    evaluator = Evaluator(problem, params, backend, t_end, options, journal, cid, resume, None)
    try:
        backend.start()
        startup = time.perf_counter() - t0
        if progress:
            from wetclutch_core.progress import progress_bar

            bar = progress_bar(total, f"optimize ({backend.name}, {backend.workers} worker"
                               f"{'s' if backend.workers != 1 else ''})", "sim",
                               file=sys.stderr, dynamic_ncols=True)
            evaluator.progress = bar
        evaluator.evaluate_baseline()
        rng = np.random.default_rng(problem.seed)
        baseline_x = np.array([problem.baseline_values()[n] for n in problem.free])
        generations = 0
        if len(problem.objectives) == 1:
            generations = _de_runs(evaluator, [(None, problem.budget)], baseline_x, rng,
                                   differential_evolution, NonlinearConstraint)
        else:
            generations = _pareto(evaluator, baseline_x, rng, differential_evolution,
                                  NonlinearConstraint)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        backend.close(abort=interrupted or sys.exc_info()[0] is not None)
        evaluator.close()
    if interrupted:
        kept = sum(len(v) for v in evaluator.cache.values())
        raise OptimizeInterrupted(kept, journal)
    pareto = non_dominated([c for c in evaluator.candidates if c.feasible
                            and math.isfinite(c.objective) and math.isfinite(c.objective2)]) \
        if len(problem.objectives) == 2 else []
    return OptimizeResult(problem, evaluator.baseline, evaluator.best(), evaluator.candidates,
                          pareto, evaluator.computed, evaluator.reused,
                          time.perf_counter() - t0, startup, backend.name, backend.workers,
                          cid, t_end, generations)


def default_t_end(problem: DesignProblem) -> float:
    """The paper's 4 s, or longer when the release can end later than 2.3 s (the plates then
    get the same 1.7 s to settle)."""
    from wetclutch_core.scenarios import PAPER_T_END

    if problem.kind == "parametric" or "release_start" in problem.bounds:
        end = problem.bounds["release_start"][1] + problem.bounds["release_duration"][1]
    else:
        end = 2.3
    return max(PAPER_T_END, end + 1.7)


def _de_runs(evaluator: Evaluator, levels: list[tuple[float | None, int]],
             baseline_x: np.ndarray, rng: np.random.Generator, de, NonlinearConstraint) -> int:
    """One search per (epsilon bound on objective2 or None, budget); returns the generations.

    Without an epsilon bound and with a budget of at least MIN_TWO_PHASE_BUDGET, two phases:
    a global differential evolution on the penalised objective (``1 - LOCAL_SHARE`` of the
    budget, over GLOBAL_PARAMETERS of a parametric profile), then COBYLA on the constraints
    themselves from the best candidate, every free parameter free (the rest).  Otherwise (an
    epsilon level of a Pareto run, a small budget) one differential evolution with the
    constraints by feasibility rules.  Every candidate of either phase is in the evaluator, so
    the result, its best feasible candidate, is never worse than the baseline (the first
    candidate) when that is feasible.
    """
    problem = evaluator.problem
    lo = np.array([problem.bounds[n][0] for n in problem.free], float)
    hi = np.array([problem.bounds[n][1] for n in problem.free], float)
    generations = 0
    for epsilon, budget in levels:
        if budget < 1:
            continue
        if epsilon is None and budget >= MIN_TWO_PHASE_BUDGET:
            first = int(round(budget * (1 - LOCAL_SHARE)))
            glo, ghi = global_box(problem, baseline_x)
            before = len(evaluator.candidates)
            generations += _de_box(evaluator, glo, ghi, None, first, [baseline_x], rng, de,
                                   NonlinearConstraint, penalty=PENALTY)
            used = len(evaluator.candidates) - before
            _local(evaluator, lo, hi, budget - used)
            continue
        generations += _de_box(evaluator, lo, hi, epsilon, budget, [baseline_x], rng, de,
                               NonlinearConstraint)
    return generations


def global_box(problem: DesignProblem, baseline_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the global phase over ``problem.free``: for a parametric profile
    whose GLOBAL_PARAMETERS are free, those keep their bounds and every other free parameter
    is held at the paper's value (clipped into its bounds); otherwise the whole box.

    Why: the engagement is shortened by a fill pulse on top of the paper's ramp, and the
    bounds that bind (the lock-up spike, the heat) leave a thin feasible set in the 5-D box
    (a pulse pressure within a few % of the one whose slipping torque reaches the bound, a
    duration ending just before lock-up); in the 2-D plane of the pulse it is found in ~140
    candidates, and the local phase then reshapes the ramp and the hold around it."""
    lo = np.array([problem.bounds[n][0] for n in problem.free], float)
    hi = np.array([problem.bounds[n][1] for n in problem.free], float)
    names = [n for n in GLOBAL_PARAMETERS if n in problem.free]
    if problem.kind != "parametric" or not names:
        return lo, hi
    held = np.clip(baseline_x, lo, hi)
    keep = np.array([n in names for n in problem.free])
    return np.where(keep, lo, held), np.where(keep, hi, held)


def _relative(evaluator: Evaluator) -> float:
    """The scale of the objective: the baseline's aggregate (1 if it is 0 or not finite)."""
    base = evaluator._aggregate([r.get(evaluator.problem.objectives[0], math.nan)
                                 for r in evaluator.baseline])
    return abs(base) if math.isfinite(base) and base != 0 else 1.0


def penalised(cand: Candidate, scale: float, weight: float) -> float:
    """The global phase's merit of a candidate: objective / scale + weight x the sum of its
    relative violations (0 for a feasible candidate: then the merit is the scaled objective)."""
    obj = cand.objective / scale if math.isfinite(cand.objective) else UNMEASURED_OBJECTIVE
    return obj + weight * float(np.sum(np.maximum(cand.violations, 0.0)))


def _local(evaluator: Evaluator, lo: np.ndarray, hi: np.ndarray, budget: int) -> None:
    """COBYLA from the best feasible candidate (or, with none, the best penalised one) in the
    box normalised to 0..1, minimising the scaled objective subject to every violation <= 0,
    until ``budget`` new candidates were evaluated or it converges.

    COBYLA because the optimum sits on the boundary of the constraints (a stronger pulse
    engages sooner until the spike or the heat bound binds) and COBYLA walks along that
    boundary with linear models of the objective and of every constraint, without
    gradients; one candidate at a time (deterministic, so a resumed run asks for the same)."""
    from scipy.optimize import minimize

    if budget < 1 or not np.any(hi > lo):
        return
    problem = evaluator.problem
    scale = _relative(evaluator)
    start = evaluator.best()
    if start is None:
        start = min(evaluator.candidates, key=lambda c: (penalised(c, scale, PENALTY), c.index))
    span = np.where(hi > lo, hi - lo, 1.0)
    u0 = (np.array([start.values[n] for n in problem.free]) - lo) / span
    first = len(evaluator.candidates)

    class Spent(Exception):
        pass

    def candidate(u: np.ndarray) -> Candidate:
        x = lo + np.clip(u, 0.0, 1.0) * span
        return evaluator.evaluate(np.minimum(x, hi)[None, :])[0]

    def objective(u: np.ndarray) -> float:
        if len(evaluator.candidates) - first >= budget:
            raise Spent
        c = candidate(u)
        return c.objective / scale if math.isfinite(c.objective) else UNMEASURED_OBJECTIVE

    constraints = [{"type": "ineq", "fun": lambda u: -candidate(u).violations},
                   {"type": "ineq", "fun": lambda u: u}, {"type": "ineq", "fun": lambda u: 1 - u}]
    try:
        minimize(objective, u0, method="COBYLA", constraints=constraints,
                 options={"rhobeg": LOCAL_STEP, "maxiter": 10 * budget, "tol": 1e-6})
    except Spent:
        pass


def _de_box(evaluator: Evaluator, lo: np.ndarray, hi: np.ndarray, epsilon: float | None,
            budget: int, seeds: list, rng: np.random.Generator, de, NonlinearConstraint,
            penalty: float = 0.0) -> int:
    """One differential evolution over the box lo..hi (parameters with lo == hi held) with
    ``budget`` candidates; its start population is a Latin hypercube whose first members are
    ``seeds`` (the baseline) and the best feasible candidates so far.  ``penalty`` > 0: on
    :func:`penalised` (no epsilon); 0: the constraints by feasibility rules."""
    from scipy.stats import qmc

    problem = evaluator.problem
    free = hi > lo
    held = lo.copy()
    lo, hi = lo[free], hi[free]

    def full(xT) -> np.ndarray:
        xT = np.asarray(xT).reshape(len(lo), -1)
        X = np.repeat(held[None, :], xT.shape[1], axis=0)
        X[:, free] = xT.T
        return X

    size = _population_size(int(free.sum()), budget)
    maxiter = max(0, budget // size - 1)
    warm = sorted((c for c in evaluator.candidates if c.feasible
                   and (epsilon is None or c.objective2 <= epsilon)),
                  key=lambda c: c.objective)[: size // 3]
    seeds = list(seeds) + [np.array([c.values[n] for n in problem.free]) for c in warm]
    init = lo + qmc.LatinHypercube(d=len(lo), seed=rng).random(size) * (hi - lo)
    for k, s in enumerate(seeds[:size]):
        init[k] = np.clip(np.asarray(s)[free], lo, hi)
    scale = _relative(evaluator)

    def energies(xT):
        cands = evaluator.evaluate(full(xT))
        if penalty > 0:
            return np.array([penalised(c, scale, penalty) for c in cands])
        return np.array([c.objective if math.isfinite(c.objective) else 1e12
                         for c in cands])

    def violations(xT):
        cands = evaluator.evaluate(full(xT))
        v = np.array([c.violations for c in cands], float)
        if epsilon is not None:
            eps = np.array([(c.objective2 - epsilon) / max(abs(epsilon), 1e-12)
                            if math.isfinite(c.objective2) else UNMEASURED_VIOLATION
                            for c in cands])
            v = np.column_stack([v, eps])
        return v.T

    m = len(problem.constraints) + 1 + (epsilon is not None)
    constraints = () if penalty > 0 else NonlinearConstraint(violations, -np.inf, np.zeros(m))
    seed = int(rng.integers(0, 2**32 - 1))
    result = de(energies, list(zip(lo, hi, strict=True)), init=init, maxiter=maxiter,
                tol=0.0, atol=0.0, polish=False, vectorized=True, updating="deferred",
                constraints=constraints, rng=seed,
                strategy=STRATEGY if penalty > 0 else "best1bin")
    return int(result.nit)


def _pareto(evaluator: Evaluator, baseline_x: np.ndarray, rng: np.random.Generator, de,
            NonlinearConstraint) -> int:
    """Epsilon-constraint sweep: first the unbounded minimum of objective 1 (a third of the
    budget), then PARETO_LEVELS levels of objective 2 from the smallest feasible value seen to
    that minimum's value, sharing the rest of the budget."""
    problem = evaluator.problem
    first = max(1, problem.budget // 3)
    generations = _de_runs(evaluator, [(None, first)], baseline_x, rng, de, NonlinearConstraint)
    feasible = [c for c in evaluator.candidates if c.feasible and math.isfinite(c.objective2)]
    if not feasible:
        return generations
    top = evaluator.best().objective2
    low = min(c.objective2 for c in feasible)
    if not top > low:
        return generations
    rest = problem.budget - first
    count = max(1, min(PARETO_LEVELS, rest // MIN_BUDGET))
    levels = list(np.linspace(low, top, count + 1)[:-1])
    share = [rest // len(levels) + (k < rest % len(levels)) for k in range(len(levels))]
    return generations + _de_runs(evaluator, list(zip(levels, share, strict=True)), baseline_x,
                                  rng, de, NonlinearConstraint)


def non_dominated(cands: Sequence[Candidate]) -> list[Candidate]:
    """The candidates no other beats in both objectives (sorted by objective 1)."""
    ordered = sorted(cands, key=lambda c: (c.objective, c.objective2))
    front, best2 = [], math.inf
    for c in ordered:
        if c.objective2 < best2:
            front.append(c)
            best2 = c.objective2
    return front


def metric_names() -> list[str]:
    return list(METRIC_UNITS)
