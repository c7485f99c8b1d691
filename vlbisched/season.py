"""Seasons: plan day after day, carrying the spacecraft's state, resumable.

Each day is planned on its own horizon (one CP-SAT model a day, which closes its gap where a
single model of a whole season would not) with the state the previous day left: battery
charge, roll state, time since the last desaturation, the optical station carrying the link.
Every finished day is written at once to ``DIR/days/<date>/`` (schedule, summary row and
(u,v) samples); a rerun reads those back and goes on from the first missing day.

A scenario of several spacecraft is planned jointly each day (each spacecraft's state
carried on its own); the day's folder then holds joint.json and a folder a spacecraft.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vlbisched.ephemeris import Horizon, SolarSystem
from vlbisched.greedy import greedy_plan
from vlbisched.io import write_atomic, write_csv, write_json
from vlbisched.planner import solve
from vlbisched.problem import PlanState, build_problem
from vlbisched.scenario import Scenario, Source, Spacecraft
from vlbisched.schedule import from_plan, load_joint, load_schedule
from vlbisched.timeline import compute_timeline
from vlbisched.uv import joint_uv_layers, loss_percent, uv_points

__all__ = ["Progress", "plan_day", "plan_joint_day", "run_season", "season_days"]

UV_STRIDE = 5  # keep every 5th bin of (u,v) samples for the season plots


def season_days(start: datetime, end: datetime) -> list[datetime]:
    """Days from ``start`` to ``end`` inclusive (UTC midnights)."""
    first = start.replace(hour=0, minute=0, second=0, microsecond=0)
    if end < first:
        raise ValueError(
            f"the season ends ({end:%Y-%m-%d}) before it starts ({first:%Y-%m-%d}); "
            "give --to on or after --from"
        )
    n = (end.replace(hour=0, minute=0, second=0, microsecond=0) - first).days + 1
    return [first + timedelta(days=k) for k in range(n)]


def plan_day(
    scenario: Scenario,
    source: Source,
    day: datetime,
    state: PlanState,
    time_limit_s: float | None,
    solar_system: SolarSystem | None = None,
    events: list[Any] | None = None,
    spacecraft: Spacecraft | None = None,
) -> tuple[Any, dict[str, Any], dict[str, np.ndarray]]:
    """One day of one spacecraft (the first unless named): its schedule, its summary row
    and its (u,v) samples.

    ``events`` (outages, safe modes, blackouts, forced desaturations) are applied to the
    day's plan where they fall in it.
    """
    from vlbisched.events import apply_events, blackout_spans

    tl = compute_timeline(
        scenario, source, day, 1.0, spacecraft=spacecraft, solar_system=solar_system
    )
    todays = [
        e
        for e in events or []
        if e.kind in ("station_outage", "safe_mode", "blackout", "forced_desaturation")
    ]
    blackouts = [(a, b) for a, b, _ in blackout_spans(todays)]
    problem = build_problem(tl, state=state, extra_blackouts=blackouts)
    event_log = apply_events(problem, todays)
    greedy = greedy_plan(problem)
    result = solve(problem, time_limit_s, hint=greedy)
    schedule = from_plan(problem, result)
    loss = loss_percent(uv_points(tl))
    sv, mt = schedule.solver, schedule.metrics
    row: dict[str, Any] = {
        "date": f"{day:%Y-%m-%d}",
        "status": sv["status"],
        "objective": sv["objective"],
        "bound": sv["bound"],
        "gap": sv["gap"],
        "solve_time_s": sv["solve_time_s"],
        "scans": mt["scans"],
        "scan_hours": round(mt["scan_hours"], 4),
        "data_hours": round(mt["data_hours"], 4),
        "long_baseline_cells": mt["long_baseline_cells"],
        "weighted_cells": mt["weighted_cells"],
        "long_baseline_minutes": mt["long_baseline_minutes"],
        "greedy_weighted_cells": greedy.objective,
        "min_soc_wh": mt.get("min_soc_wh"),
        "end_soc_wh": schedule.state_out.soc_wh,
        "events": "; ".join(event_log),
    }
    for name, value in loss.items():
        row[f"loss_{name}_percent"] = round(value, 3)
    data = result.station >= 0
    u, v = problem.u_glambda, problem.v_glambda
    assert u is not None and v is not None
    keep = np.zeros(problem.n_bins, bool)
    keep[::UV_STRIDE] = True
    seen = problem.visible & keep[None, :]
    samples = {
        "u_all": u[seen],
        "v_all": v[seen],
        "u_planned": u[seen & data[None, :]],
        "v_planned": v[seen & data[None, :]],
    }
    return schedule, row, samples


def plan_joint_day(
    scenario: Scenario,
    source: Source,
    day: datetime,
    states: dict[str, PlanState],
    time_limit_s: float | None,
    solar_system: SolarSystem | None = None,
) -> tuple[dict[str, Any], list[Any], dict[str, Any], dict[str, np.ndarray]]:
    """One day of every spacecraft, planned jointly: joint.json's figures, the schedules,
    the summary row (totals, then per spacecraft and per pair) and the (u,v) samples."""
    from vlbisched.joint import joint_problems, solve_joint

    problems = joint_problems(scenario, source, day, 1.0, states, solar_system=solar_system)
    joint = solve_joint(problems, time_limit_s)
    schedules = [from_plan(p, r) for p, r in zip(problems, joint.results, strict=True)]
    meta = joint.summary([s.spacecraft for s in schedules])
    row: dict[str, Any] = {
        "date": f"{day:%Y-%m-%d}",
        "status": joint.status,
        "objective": joint.objective,
        "bound": joint.bound,
        "gap": round(joint.gap, 6),
        "solve_time_s": round(joint.solve_time_s, 3),
        "scans": sum(s.metrics["scans"] for s in schedules),
        "scan_hours": round(sum(s.metrics["scan_hours"] for s in schedules), 4),
        "weighted_cells": sum(s.metrics["weighted_cells"] for s in schedules),
        "space_space_cells": sum(f["space_space_cells"] for f in joint.pairs.values()),
        "greedy_weighted_cells": sum(greedy_plan(p).objective for p in problems),
    }
    for s, p in zip(schedules, problems, strict=True):
        mt = s.metrics
        row[f"{s.spacecraft}_scan_hours"] = round(mt["scan_hours"], 4)
        row[f"{s.spacecraft}_weighted_cells"] = mt["weighted_cells"]
        row[f"{s.spacecraft}_min_soc_wh"] = mt.get("min_soc_wh")
        row[f"{s.spacecraft}_end_soc_wh"] = s.state_out.soc_wh
        assert p.timeline is not None
        loss = loss_percent(uv_points(p.timeline))
        row[f"loss_{s.spacecraft}_combined_percent"] = round(loss["combined"], 3)
    for name, figures in joint.pairs.items():
        for k, v in figures.items():
            row[f"{name}_{k}"] = v
    timelines = [p.timeline for p in problems if p.timeline is not None]
    layers = joint_uv_layers(schedules, timelines)
    planned = [uv for label, uv in layers.items() if label != "not scheduled"]
    samples = {
        "u_all": np.concatenate([u for u, _ in layers.values()])[::UV_STRIDE],
        "v_all": np.concatenate([v for _, v in layers.values()])[::UV_STRIDE],
        "u_planned": np.concatenate([u for u, _ in planned])[::UV_STRIDE],
        "v_planned": np.concatenate([v for _, v in planned])[::UV_STRIDE],
    }
    return meta, schedules, row, samples


class Progress:
    """Days done and time left, on one line of stderr (a line per day when not a tty)."""

    def __init__(self, total: int, label: str = "days") -> None:
        self.total, self.label = total, label
        self.t0 = time.perf_counter()
        self.done = 0
        self.computed = 0
        self.tty = sys.stderr.isatty()

    def step(self, computed: bool, note: str = "") -> None:
        self.done += 1
        self.computed += computed
        elapsed = time.perf_counter() - self.t0
        per = elapsed / max(self.computed, 1)
        left = per * (self.total - self.done) if self.computed else 0.0
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        text = (
            f"[{bar}] {self.done}/{self.total} {self.label}, {_clock(elapsed)} elapsed, "
            f"~{_clock(left)} left {note}"
        )
        if self.tty:
            end = "\n" if self.done == self.total else ""
            print("\r" + text, end=end, file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)


def _clock(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h:d}:{m:02d}:{s:02d}"


def run_season(
    scenario: Scenario,
    source: Source,
    start: datetime,
    end: datetime,
    out_dir: str | Path,
    time_limit_s: float | None = None,
    progress: bool = True,
    state: PlanState | None = None,
    on_day: Callable[[dict[str, Any]], None] | None = None,
    events: list[Any] | None = None,
    spacecraft: Spacecraft | None = None,
) -> pd.DataFrame:
    """Plan every day from ``start`` to ``end``; returns (and writes) the season table.

    One spacecraft (the named one, or the only one) is planned alone; a scenario of several
    with none named is planned jointly, each spacecraft's state carried on its own.
    """
    out = Path(out_dir)
    days = season_days(start, end)
    system = SolarSystem(Horizon(days[0], len(days) * 86400.0))
    bar = Progress(len(days)) if progress else None
    jointly = spacecraft is None and len(scenario.spacecraft) > 1
    if jointly and (events or state is not None):
        raise ValueError(
            "events and an initial state apply to one spacecraft; name it (--spacecraft)"
        )
    current = state or PlanState()
    states: dict[str, PlanState] = {}
    rows: list[dict[str, Any]] = []
    for day in days:
        folder = out / "days" / f"{day:%Y-%m-%d}"
        row_file = folder / "row.json"
        computed = not row_file.is_file()
        if computed and jointly:
            meta, schedules, row, samples = plan_joint_day(
                scenario, source, day, states, time_limit_s, system
            )
            for sched in schedules:
                sched.write(folder / sched.spacecraft)
            write_json(folder / "joint.json", meta)
            row["state_in"] = {name: asdict(st) for name, st in states.items()}
            states = {sched.spacecraft: sched.state_out for sched in schedules}
        elif computed:
            schedule, row, samples = plan_day(
                scenario, source, day, current, time_limit_s, system, events, spacecraft
            )
            schedule.write(folder)
            row["state_in"] = asdict(current)
            current = schedule.state_out
        else:
            row = json.loads(row_file.read_text())
            if jointly:
                states = {sched.spacecraft: sched.state_out for sched in load_joint(folder)[1]}
            else:
                current = load_schedule(folder).state_out
        if computed:
            write_atomic(folder / "uv.npz", _npz_writer(samples))
            write_json(row_file, row)  # last: a day with its row is complete
        rows.append({k: v for k, v in row.items() if k != "state_in"})
        if on_day is not None:
            on_day(row)
        if bar is not None:
            bar.step(computed, f"({row['date']}: {row['weighted_cells']:g} weighted cells)")
    write_csv(out / "season.csv", pd.DataFrame(rows))
    return pd.read_csv(out / "season.csv")  # the table as written, types and all


def _npz_writer(samples: dict[str, np.ndarray]) -> Callable[[Path], None]:
    def write(path: Path) -> None:
        with path.open("wb") as fh:
            np.savez_compressed(fh, allow_pickle=False, **samples)

    return write


def season_uv(out_dir: str | Path) -> dict[str, np.ndarray]:
    """All the season's (u,v) samples, planned and unconstrained."""
    parts: dict[str, list[np.ndarray]] = {
        "u_all": [],
        "v_all": [],
        "u_planned": [],
        "v_planned": [],
    }
    for f in sorted(Path(out_dir).glob("days/*/uv.npz")):
        with np.load(f) as data:
            for k in parts:
                parts[k].append(data[k])
    return {k: np.concatenate(v) if v else np.empty(0) for k, v in parts.items()}
