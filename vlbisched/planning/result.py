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
    score,
)

__all__ = ["Decisions", "PairFigures", "PlanResult", "evaluate", "power_ok"]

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
    if settings.objective == "cells":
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
