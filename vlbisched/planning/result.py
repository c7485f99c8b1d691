"""What a planner returns: per-bin decisions of each spacecraft and the figures of the plan.

Plain data, with no solver in it, so schedules, the validator and the exports read plans
without importing OR-Tools. ``objective`` and ``bound`` are always in ``objective_unit``
(weighted long-baseline cells, or weighted data minutes for ``objective = "time"``),
whichever planner produced them, so results compare without conversion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from vlbisched.planning.problem import (
    SPACE_SPACE_WEIGHT,
    WEIGHT_SCALE,
    Coupling,
    PlanProblem,
    legal_scan_bins,
    score,
)

__all__ = [
    "Decisions",
    "PairFigures",
    "PlanResult",
    "as_pinned",
    "evaluate",
    "minimums_met",
    "power_ok",
    "source_rules_ok",
]

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Decisions:
    """One spacecraft's plan, bin by bin."""

    roll: IntArray  # roll-state index, -1 while slewing
    scan: BoolArray  # pointing at the source
    station: IntArray  # optical station carrying data, -1 when none
    desat: BoolArray
    slew: BoolArray

    @property
    def data(self) -> BoolArray:
        return self.station >= 0

    @classmethod
    def idle(cls, n_bins: int) -> Decisions:
        return cls(
            roll=np.full(n_bins, -1, dtype=np.int64),
            scan=np.zeros(n_bins, bool),
            station=np.full(n_bins, -1, dtype=np.int64),
            desat=np.zeros(n_bins, bool),
            slew=np.zeros(n_bins, bool),
        )


def as_pinned(plan: Decisions, pinned: Decisions, fixed: int) -> Decisions:
    """``plan`` with its first ``fixed`` bins those of ``pinned`` (a repair's kept part)."""
    if fixed <= 0:
        return plan
    fields = ("roll", "scan", "station", "desat", "slew")
    return Decisions(
        **{
            f: np.concatenate([getattr(pinned, f)[:fixed], getattr(plan, f)[fixed:]])
            for f in fields
        }
    )


@dataclass(frozen=True)
class PairFigures:
    """Space-space figures of two spacecraft of a plan."""

    a: str
    b: str
    space_space_cells: int
    space_space_long_minutes: float
    both_observing_minutes: float


@dataclass
class PlanResult:
    """Outcome of planning one horizon for N >= 1 spacecraft, always complete."""

    status: str  # OPTIMAL, FEASIBLE, INFEASIBLE, UNKNOWN or MODEL_INVALID
    objective: float  # in objective_unit, counted from the plans themselves
    objective_unit: str
    bound: float  # same unit; nan when the planner proves none (greedy)
    solve_time_s: float
    phases: list[dict[str, Any]]
    plans: list[Decisions]
    pairs: list[PairFigures] = field(default_factory=list)
    #: per spacecraft: why no scan could be planned (empty when scans were planned)
    explanations: list[list[str]] = field(default_factory=list)
    planner: str = "cp-sat"
    #: set when a wall-clock cap, not the deterministic limit, stopped a search
    wall_clock_stop: bool = False

    @property
    def gap(self) -> float:
        if not np.isfinite(self.bound) or self.bound == 0:
            return 0.0
        return abs(self.bound - self.objective) / max(abs(self.bound), 1e-9)

    @property
    def feasible(self) -> bool:
        return self.status in ("OPTIMAL", "FEASIBLE")


def evaluate(
    problems: Sequence[PlanProblem],
    plans: Sequence[Decisions],
    couplings: Sequence[Coupling] = (),
) -> tuple[float, list[PairFigures]]:
    """A plan's objective in its unit, and each pair's space-space figures."""
    settings = problems[0].settings
    pairs = []
    minutes = problems[0].resolution_s / 60
    for c in couplings:
        jointly = plans[c.a].data & plans[c.b].data
        long = jointly & (c.cell >= 0)
        pairs.append(
            PairFigures(
                a=problems[c.a].spacecraft,
                b=problems[c.b].spacecraft,
                space_space_cells=int(np.unique(c.cell[long]).size),
                space_space_long_minutes=float(long.sum() * minutes),
                both_observing_minutes=float(jointly.sum() * minutes),
            )
        )
    figures = [score(p, d) for p, d in zip(problems, plans, strict=True)]
    weight = SPACE_SPACE_WEIGHT / WEIGHT_SCALE
    if settings.counts_cells:
        value = sum(f["weighted_cells"] for f in figures)
        value += weight * sum(f.space_space_cells for f in pairs)
    else:
        value = sum(f["weighted_data_minutes"] for f in figures)
        value += weight * sum(f.space_space_long_minutes for f in pairs)
    return round(float(value), 6), pairs


def power_ok(p: PlanProblem, plan: Decisions) -> bool:
    """Whether a plan keeps the model's battery at or above its minimum."""
    if p.energy is None:
        return True
    soc = p.energy.simulate(plan.roll, plan.scan, plan.data, plan.slew, plan.desat)
    return bool(soc.min() >= p.energy.floor)


def source_rules_ok(p: PlanProblem, plan: Decisions) -> bool:
    """Whether a plan keeps each source's maximum per day and the roles' rules (the
    minimum per day is the planner's aim as far as windows allow, not checked here)."""
    if not p.has_source_rules:
        return True
    src = np.where(plan.roll >= 0, np.asarray(p.state_source)[np.maximum(plan.roll, 0)], -1)
    scan = np.asarray(plan.scan, bool)
    for s in range(len(p.sources)):
        hi = p.max_bins(s)
        if hi >= 0:
            for day in np.unique(p.day).tolist():
                if int((scan & (src == s) & (p.day == day)).sum()) > hi:
                    return False
    role = np.array([p.role(int(x)) if x >= 0 else "" for x in src])
    if p.calibrator_bins > 0:
        cal = np.concatenate(([0], np.cumsum(scan & (role == "calibrator"))))
        # A calibrator scan carried in covers the bins up to calibrator_bins after it.
        carried = p.carried_calibrator_bin
        covered = 0 if carried is None else carried + p.calibrator_bins + 1
        for b in np.flatnonzero(plan.data & (role == "target")).tolist():
            if b >= covered and cal[b] - cal[max(0, b - p.calibrator_bins)] < 1:
                return False
    if p.fringe_first:
        for day in np.unique(p.day).tolist():
            on = np.flatnonzero(scan & (p.day == day))
            if on.size and role[on[0]] != "fringe_finder":
                return False
    return True


def minimums_met(p: PlanProblem, plan: Decisions) -> bool:
    """Whether each source gets its minimum scan bins per UTC day, as far as the bins a
    legal scan can reach and the day's budget allow (what the CP-SAT model demands)."""
    if not any(p.min_bins(s) > 0 for s in range(len(p.sources))):
        return True
    legal = legal_scan_bins(p)
    state_source = np.asarray(p.state_source)
    src = np.where(plan.roll >= 0, state_source[np.maximum(plan.roll, 0)], -1)
    for s in range(len(p.sources)):
        for day in np.unique(p.day).tolist():
            on_day = p.day == day
            reach = int(legal[state_source == s][:, on_day].any(axis=0).sum())
            need = min(p.min_bins(s), reach, p.budget_for(day))
            if int((plan.scan & (src == s) & on_day).sum()) < need:
                return False
    return True
