"""Joint planning of several spacecraft on one source: space-space baselines count only
where both spacecraft take data at once.

One CP-SAT model holds each spacecraft's rules (one :class:`~vlbisched.planner._Model` each,
on the same bins) and, per pair, a literal per bin that is true only when both carry data;
a space-space (u,v) cell counts if one of its bins has that literal. The objective adds the
space-ground cells of every spacecraft and the space-space cells (weight
``SPACE_SPACE_WEIGHT``), then, as for one spacecraft, the weighted long-baseline time.

Over more than a day one search over the whole horizon stalls far from its bound; both
phases then re-optimise day-long windows in turn, from the greedy plans, with every other
decision fixed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import datetime
from itertools import combinations
from typing import Any

import numpy as np
import numpy.typing as npt
from ortools.sat.python import cp_model

from vlbisched.ephemeris import Horizon, SolarSystem
from vlbisched.greedy import greedy_plan
from vlbisched.planner import (
    TIDY_SCALE,
    PlanResult,
    Solution,
    _as_arrays,
    _extract,
    _hint,
    _Model,
    _solver,
    cell_upper_bound,
    hint_values,
    longer_than_a_day,
    power_ok,
    window_search,
)
from vlbisched.problem import WEIGHT_SCALE, PlanProblem, PlanState, build_problem, score, uv_cells
from vlbisched.scenario import Scenario, ScenarioError, Source
from vlbisched.timeline import compute_timeline
from vlbisched.uv import space_space_uv

__all__ = ["JointResult", "joint_problems", "solve_joint", "space_space_cells"]

SPACE_SPACE_WEIGHT = 100  # hundredths, like a telescope of weight 1


@dataclass
class JointResult:
    results: list[PlanResult]
    status: str
    objective: float
    bound: float
    solve_time_s: float
    pairs: dict[str, dict[str, Any]]
    #: the day-window search, when it ran: windows solved and what they added
    search: dict[str, float] = field(default_factory=dict)

    @property
    def gap(self) -> float:
        return abs(self.bound - self.objective) / max(abs(self.bound), 1e-9)

    def summary(self, spacecraft: list[str]) -> dict[str, Any]:
        """joint.json: the solver's figures, each pair's space-space figures, and the
        spacecraft whose schedules lie in the folders of those names."""
        return {
            "status": self.status,
            "objective": self.objective,
            "bound": self.bound,
            "gap": round(self.gap, 6),
            "solve_time_s": round(self.solve_time_s, 3),
            **self.search,
            "pairs": self.pairs,
            "spacecraft": spacecraft,
        }


def space_space_cells(pa: PlanProblem, pb: PlanProblem) -> tuple[npt.NDArray[np.int64], Any]:
    """Space-space (u,v) cell per bin (-1 inside the long-baseline threshold) and (u, v)."""
    assert pa.timeline is not None and pb.timeline is not None
    if pa.n_bins != pb.n_bins or pa.resolution_s != pb.resolution_s:
        raise ValueError("joint planning needs both spacecraft on the same bins")
    sc = pa.timeline.scenario
    mids = pa.bin_start_s + 0.5 * pa.resolution_s
    u, v = space_space_uv(pa.timeline.geometry, pb.timeline.geometry, mids, sc.mission.wavelength_m)
    cells = uv_cells(
        u,
        v,
        sc.mission.long_baseline_glambda,
        sc.planner.cell_radial_glambda,
        sc.planner.cell_angle_deg,
    )
    return cells, (u, v)


def joint_problems(
    scenario: Scenario,
    source: Source,
    start: datetime,
    days: float,
    states: dict[str, PlanState] | None = None,
    extra_blackouts: list[tuple[datetime, datetime]] | None = None,
    solar_system: SolarSystem | None = None,
) -> list[PlanProblem]:
    """Every spacecraft's problem on one horizon and one Sun and Moon, each from its state."""
    system = solar_system or SolarSystem(Horizon(start, days * 86400.0))
    return [
        build_problem(
            compute_timeline(scenario, source, start, days, spacecraft=c, solar_system=system),
            state=(states or {}).get(c.name, PlanState()),
            extra_blackouts=extra_blackouts,
        )
        for c in scenario.spacecraft
    ]


def solve_joint(problems: list[PlanProblem], time_limit_s: float | None = None) -> JointResult:
    t0 = time.perf_counter()
    settings = problems[0].settings
    limit = time_limit_s if time_limit_s is not None else settings.time_limit_s
    m = cp_model.CpModel()
    models = [_Model(p, model=m) for p in problems]
    for mod in models:
        mod.build()
    ground = []
    cap = 0
    for mod, p in zip(models, problems, strict=True):
        terms = [w * y for w, y in mod.cell_terms()]
        # Each spacecraft's reachable cells at their best weights: a bound the relaxation
        # can miss (as for one spacecraft).
        cap_p = cell_upper_bound(p)
        m.add(sum(terms) <= cap_p)
        ground += terms
        cap += cap_p
    pair_terms: dict[tuple[int, int], tuple[list[Any], list[Any], npt.NDArray[np.int64]]] = {}
    for i, j in combinations(range(len(models)), 2):
        cells, _ = space_space_cells(problems[i], problems[j])
        both: dict[int, Any] = {}
        for b in range(problems[i].n_bins):
            da, db = models[i].data_lits[b], models[j].data_lits[b]
            if cells[b] < 0 or not da or not db:
                continue
            z = m.new_bool_var(f"both_s{i}_s{j}_b{b}")
            m.add(z <= sum(da))
            m.add(z <= sum(db))
            both[b] = z
        ys = []
        for c in np.unique(cells[cells >= 0]).tolist():
            lits = [both[b] for b in np.flatnonzero(cells == c).tolist() if b in both]
            if lits:
                y = m.new_bool_var(f"ss_cell_s{i}_s{j}_c{c}")
                m.add_bool_or(lits).only_enforce_if(y)
                ys.append(y)
        pair_terms[(i, j)] = (ys, list(both.values()), cells)
    ss = [SPACE_SPACE_WEIGHT * y for ys, _, _ in pair_terms.values() for y in ys]
    cap += len(ss) * SPACE_SPACE_WEIGHT
    cells_expr = sum(ground) + sum(ss)
    ss_time = sum(SPACE_SPACE_WEIGHT * z for _, zs, _ in pair_terms.values() for z in zs)
    time_expr = sum(mod.time_expr() for mod in models) + ss_time
    tidy = sum(mod.tidy_expr() for mod in models)
    greedy = [greedy_plan(p) for p in problems]
    for mod, g in zip(models, greedy, strict=True):
        _hint(mod, g)

    time_obj = TIDY_SCALE * time_expr - tidy
    search: dict[str, float] = {}
    if longer_than_a_day(problems[0]) and all(map(power_ok, problems, greedy)):
        # Longer than a day, one search over the whole horizon makes slow progress: both
        # phases re-optimise day-long windows in turn from the greedy plans instead.
        best = [_as_arrays(g) for g in greedy]
        values = hint_values(m)
        start_value = value = _achieved(problems, best, pair_terms)[0]
        value, values, passes = window_search(m, models, values, cells_expr, value, limit * 2 / 3)
        m.add(cells_expr >= round(value))
        _, values, _ = window_search(m, models, values, time_obj, None, limit / 3)
        found = Solution(values)
        best = [_extract(mod, found) for mod in models]
        bound = float(cap)
        statuses = ["FEASIBLE", "FEASIBLE"]
        search = {"window_passes": passes, "window_gain": value - start_value}
    else:
        m.maximize(cells_expr)
        solver = _solver(problems[0], limit * 2 / 3)
        first = solver.status_name(solver.solve(m))
        if first in ("OPTIMAL", "FEASIBLE"):
            best = [_extract(mod, solver) for mod in models]
            value, bound = solver.objective_value, float(min(solver.best_objective_bound, cap))
        elif first == "UNKNOWN" and all(map(power_ok, problems, greedy)):
            # No solution within the limit: the greedy plans obey every rule and stand.
            best = [_as_arrays(g) for g in greedy]
            value, bound = _achieved(problems, best, pair_terms)[0], float(cap)
        else:
            raise ScenarioError(
                f"joint planning found no plan ({first}); each spacecraft planned alone "
                "(plan --spacecraft NAME) explains which rule binds; or raise --time-limit"
            )
        # Then the time, the cells kept.
        m.add(cells_expr >= round(value))
        m.clear_hints()
        for mod, arrays in zip(models, best, strict=True):
            _hint(mod, _as_result(arrays))
        m.maximize(time_obj)
        solver = _solver(problems[0], limit / 3)
        second = solver.status_name(solver.solve(m))
        if second in ("OPTIMAL", "FEASIBLE"):
            best = [_extract(mod, solver) for mod in models]
        statuses = [first, second]
    status = "OPTIMAL" if statuses == ["OPTIMAL", "OPTIMAL"] else "FEASIBLE"
    achieved, pairs = _achieved(problems, best, pair_terms)
    value = max(value, achieved)
    elapsed = time.perf_counter() - t0
    results = [
        PlanResult(
            status=status,
            objective=value,
            bound=bound,
            solve_time_s=elapsed,
            phases=[{"objective": "joint", "status": s} for s in statuses],
            **b,
        )
        for b in best
    ]
    return JointResult(results, status, value, bound, elapsed, pairs, search)


def _achieved(
    problems: list[PlanProblem], plans: list[dict[str, Any]], pair_terms: dict[Any, Any]
) -> tuple[float, dict[str, dict[str, Any]]]:
    """The plans' own count of cells, and each pair's space-space figures.

    A search stopped early can leave cells its data fills unclaimed; this counts them all.
    """
    pairs: dict[str, dict[str, Any]] = {}
    names = [p.timeline.spacecraft.name if p.timeline else str(k) for k, p in enumerate(problems)]
    for (i, j), (_, _, cells) in pair_terms.items():
        jointly = (plans[i]["station"] >= 0) & (plans[j]["station"] >= 0)
        used = cells[jointly & (cells >= 0)]
        minutes = problems[i].resolution_s / 60
        pairs[f"{names[i]}-{names[j]}"] = {
            "space_space_cells": int(np.unique(used).size),
            "space_space_long_minutes": float((jointly & (cells >= 0)).sum() * minutes),
            "both_observing_minutes": float(jointly.sum() * minutes),
        }
    ground = sum(
        score(p, b["station"] >= 0)["weighted_cells"] for p, b in zip(problems, plans, strict=True)
    )
    ss = sum(f["space_space_cells"] for f in pairs.values())
    return float(round(WEIGHT_SCALE * ground + SPACE_SPACE_WEIGHT * ss)), pairs


def _as_result(arrays: dict[str, Any]) -> PlanResult:
    return PlanResult(
        status="FEASIBLE", objective=0.0, bound=0.0, solve_time_s=0.0, phases=[], **arrays
    )
