"""The timeline engine: every constraint's windows, per roll state, and their intersection.

``compute_timeline(scenario, source, start_utc, days)`` samples every constraint of the
spacecraft on one grid, refines each window edge (:mod:`vlbisched.core.search`) and intersects
the ``spacecraft`` constraints into the combined observing window, for each roll state the
planner may choose and for the scenario's roll plan as flown. It also returns the loss of
(u,v) points to each constraint (:mod:`vlbisched.core.uv`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from vlbisched.core.attitude import RollPlan
from vlbisched.core.constraints import NEVER, Constraint, build_constraints
from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.geometry import Geometry, Snapshot
from vlbisched.core.intervals import IntervalSet
from vlbisched.core.search import find_windows, sample_times
from vlbisched.core.times import TimeLike, utc_datetime

if TYPE_CHECKING:
    from vlbisched.scenario import Scenario, Source, Spacecraft

__all__ = ["PLAN", "Timeline", "available_spans", "compute_timeline", "roll_label"]

FloatArray = npt.NDArray[np.float64]
PLAN = "plan"
RollKey = float | str  # a roll angle in degrees, or PLAN for the scenario's roll plan


def roll_label(key: RollKey | None) -> str:
    if key is None:
        return "any"
    if key == PLAN:
        return PLAN
    return f"{float(key):g}"


@dataclass
class Timeline:
    """Windows of one spacecraft observing one source over a horizon."""

    scenario: Scenario
    source: Source
    spacecraft: Spacecraft
    horizon: Horizon
    geometry: Geometry
    constraints: list[Constraint]
    roll_states: list[float]
    roll_plan: RollPlan
    grid: FloatArray
    grid_snapshot: Snapshot = field(repr=False)
    #: (constraint name, roll key or None when roll-independent) -> windows
    windows: dict[tuple[str, RollKey | None], IntervalSet]
    #: margins on the grid, per constraint name and roll key
    grid_margins: dict[tuple[str, RollKey | None], FloatArray] = field(repr=False)

    @property
    def span(self) -> tuple[float, float]:
        return 0.0, self.horizon.duration_s

    def constraint(self, name: str) -> Constraint:
        for c in self.constraints:
            if c.name == name:
                return c
        known = ", ".join(c.name for c in self.constraints)
        raise KeyError(f"unknown constraint {name!r}; known: {known}")

    def window(self, name: str, roll: RollKey = PLAN) -> IntervalSet:
        """Windows of one constraint at a roll state (or the plan); roll ignored if fixed."""
        c = self.constraint(name)
        return self.windows[(name, roll if c.roll_dependent else None)]

    def spacecraft_constraints(self) -> list[Constraint]:
        return [c for c in self.constraints if c.role == "spacecraft"]

    def combined(self, roll: RollKey = PLAN) -> IntervalSet:
        """Where every ``spacecraft`` constraint holds at once."""
        sets = [self.window(c.name, roll) for c in self.spacecraft_constraints()]
        if not sets:
            return IntervalSet.span(*self.span)
        return IntervalSet.intersect_all(sets)

    def grid_margin(self, name: str, roll: RollKey = PLAN) -> FloatArray:
        c = self.constraint(name)
        return self.grid_margins[(name, roll if c.roll_dependent else None)]

    @property
    def roll_keys(self) -> list[RollKey]:
        return [*self.roll_states, PLAN]

    # --- edges: what opened and closed a combined window ---------------------------------
    def edge_causes(
        self, windows: IntervalSet, roll: RollKey, names: list[str] | None = None
    ) -> tuple[list[str], list[str]]:
        names = names if names is not None else [c.name for c in self.spacecraft_constraints()]
        switch = set(self.roll_plan.switch_times_s.tolist()) if roll == PLAN else set()
        t0, t1 = self.span

        def cause(t: float, starts: bool) -> str:
            if starts and t == t0:
                return "horizon start"
            if not starts and t == t1:
                return "horizon end"
            hits = []
            for n in names:
                w = self.window(n, roll)
                edges = w.starts if starts else w.ends
                if edges.size and np.any(edges == t):
                    hits.append(n)
            if hits:
                return "+".join(hits)
            return "roll" if t in switch else "?"

        return (
            [cause(s, True) for s in windows.starts.tolist()],
            [cause(e, False) for e in windows.ends.tolist()],
        )

    def table(self) -> pd.DataFrame:
        """One row per window: constraint, station, roll state, times and edge causes."""
        frames = []
        for c in self.constraints:
            keys: list[RollKey | None] = list(self.roll_keys) if c.roll_dependent else [None]
            for key in keys:
                w = self.windows[(c.name, key)]
                opened, closed = self.edge_causes(w, key if key is not None else 0.0, [c.name])
                frames.append(
                    _rows(w, self.horizon, c.name, c.family, c.role, c.station, key, opened, closed)
                )
        for key in self.roll_keys:
            w = self.combined(key)
            opened, closed = self.edge_causes(w, key)
            frames.append(
                _rows(
                    w, self.horizon, "combined", "combined", "spacecraft", None, key, opened, closed
                )
            )
        return pd.concat(frames, ignore_index=True)


def _rows(
    w: IntervalSet,
    horizon: Horizon,
    name: str,
    family: str,
    role: str,
    station: str | None,
    key: RollKey | None,
    opened: list[str],
    closed: list[str],
) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "constraint": name,
            "family": family,
            "role": role,
            "station": station or "",
            "roll_state": roll_label(key),
            "start_utc": pd.to_datetime(horizon.utc(w.starts), utc=True),
            "end_utc": pd.to_datetime(horizon.utc(w.ends), utc=True),
            "duration_s": w.durations,
            "opened_by": opened,
            "closed_by": closed,
        }
    )


def available_spans(tel: Any, horizon: Horizon) -> IntervalSet | None:
    """A telescope's availability in seconds of the horizon; None when always available."""
    if tel.available is None:
        return None
    starts = [horizon.seconds_since_start(span.start_utc) for span in tel.available]
    ends = [horizon.seconds_since_start(span.end_utc) for span in tel.available]
    return IntervalSet(starts, ends).clip(0.0, horizon.duration_s)


def _apply_availability(
    scenario: Scenario,
    horizon: Horizon,
    grid: FloatArray,
    windows: dict[tuple[str, RollKey | None], IntervalSet],
    margins: dict[tuple[str, RollKey | None], FloatArray],
) -> None:
    """Outside its availability a telescope forms no baseline: its ground window is cut to
    the spans, so planning, scoring and the losses all see it absent."""
    for tel in scenario.array:
        spans = available_spans(tel, horizon)
        key = (f"ground:{tel.name}", None)
        if spans is None or key not in windows:
            continue
        windows[key] = windows[key] & spans
        margins[key] = np.where(spans.contains(grid), margins[key], NEVER)


def compute_timeline(
    scenario: Scenario,
    source: Source,
    start_utc: TimeLike,
    days: float,
    step_s: float | None = None,
    tolerance_s: float | None = None,
    spacecraft: Spacecraft | None = None,
    solar_system: SolarSystem | None = None,
) -> Timeline:
    """Compute all windows for ``days`` from ``start_utc`` (an aware datetime, an ISO string,
    a numpy datetime64, an astropy or Skyfield Time: see :mod:`vlbisched.core.times`)."""
    craft = spacecraft or scenario.spacecraft[0]
    step = step_s if step_s is not None else scenario.timeline.step_s
    tol = tolerance_s if tolerance_s is not None else scenario.timeline.edge_tolerance_s
    horizon = Horizon(utc_datetime(start_utc, "start_utc"), days * 86400.0)
    geom = Geometry(scenario, source, horizon, craft, solar_system=solar_system)
    plan = geom.roll_plan()
    constraints = build_constraints(scenario, craft)
    roll_states = [float(r) % 360.0 for r in craft.attitude_for(source).roll_states_deg]
    roll_values = list(dict.fromkeys([*roll_states, *(float(r) % 360 for r in plan.roll_deg)]))
    t0, t1 = 0.0, horizon.duration_s
    grid = sample_times(t0, t1, step)
    grid_snap = geom.at(grid)

    windows: dict[tuple[str, RollKey | None], IntervalSet] = {}
    margins: dict[tuple[str, RollKey | None], FloatArray] = {}

    def run(group: list[Constraint], roll: float, key: RollKey | None) -> None:
        if not group:
            return

        def evaluate(t: FloatArray) -> FloatArray:
            snap = grid_snap if t is grid else geom.at(t)
            return np.array([c.margin(snap, roll) for c in group])

        grid_m = evaluate(grid)
        found = find_windows(evaluate, t0, t1, step, tol, grid=grid, grid_margins=grid_m)
        for c, w, m in zip(group, found, grid_m, strict=True):
            windows[(c.name, key)] = w
            margins[(c.name, key)] = m

    fixed = [c for c in constraints if not c.roll_dependent]
    rolling = [c for c in constraints if c.roll_dependent]
    run(fixed, 0.0, None)
    _apply_availability(scenario, horizon, grid, windows, margins)
    for r in roll_values:
        run(rolling, r, r)

    # The plan as flown: each segment takes the windows of its roll state, so edges at roll
    # switches are exact.
    seg_starts = np.clip(plan.starts_s, t0, t1)
    seg_ends = np.append(seg_starts[1:], t1)
    plan_roll = plan.roll_at(grid) % 360.0
    seg_roll = plan.roll_deg % 360.0
    held = {r: IntervalSet(seg_starts[seg_roll == r], seg_ends[seg_roll == r]) for r in roll_values}
    for c in rolling:
        parts = [windows[(c.name, r)] & held[r] for r in roll_values]
        windows[(c.name, PLAN)] = IntervalSet.union_all(parts)
        m = np.empty(grid.size)
        for r in roll_values:
            sel = plan_roll == r
            m[sel] = margins[(c.name, r)][sel]
        margins[(c.name, PLAN)] = m
    for r in roll_values:
        if r not in roll_states:
            for c in rolling:
                del windows[(c.name, r)]
                del margins[(c.name, r)]

    return Timeline(
        scenario=scenario,
        source=source,
        spacecraft=craft,
        horizon=horizon,
        geometry=geom,
        constraints=constraints,
        roll_states=roll_states,
        roll_plan=plan,
        grid=grid,
        grid_snapshot=grid_snap,
        windows=windows,
        grid_margins=margins,
    )
