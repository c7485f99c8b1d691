"""Schedules: activities with UTC times, their metrics, and the schedule.json/.csv files.

A schedule file is self-contained: it embeds the validated scenario it was planned with, so
the validator and the exports need nothing else.

Activity kinds: ``scan`` (pointing at the source in one roll state), ``link`` (one optical
station carries the real-time downlink), ``handover`` (re-acquisition between two stations,
no data), ``slew`` (a roll change), ``desaturation`` and ``blackout``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vlbisched.ephemeris import Horizon, parse_iso_utc
from vlbisched.io import write_csv, write_json
from vlbisched.planner import PlanResult
from vlbisched.problem import PlanProblem, PlanState, runs, score
from vlbisched.scenario import Scenario, ScenarioError, scenario_from_dict

__all__ = ["Activity", "Schedule", "from_plan", "load_joint", "load_plan", "load_schedule"]

FORMAT = "vlbisched-schedule/1"
KINDS = ("scan", "link", "handover", "slew", "desaturation", "blackout")
ACTIVITY_COLUMNS = (
    "kind",
    "start_utc",
    "end_utc",
    "duration_s",
    "roll_deg",
    "station",
    "source",
    "from_station",
    "from_roll_deg",
    "label",
)


@dataclass(frozen=True)
class Activity:
    kind: str
    start_s: float  # seconds since the horizon start
    end_s: float
    roll_deg: float | None = None
    station: str | None = None
    source: str | None = None
    from_station: str | None = None
    from_roll_deg: float | None = None
    label: str | None = None

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass
class Schedule:
    scenario: Scenario
    spacecraft: str
    source: str
    start_utc: str
    days: float
    resolution_s: float
    activities: list[Activity]
    solver: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    state_in: PlanState = field(default_factory=PlanState)
    state_out: PlanState = field(default_factory=PlanState)
    explanation: list[str] = field(default_factory=list)
    planner: str = "cp-sat"
    #: battery charge over the horizon: (seconds since the start, Wh), when power is modelled
    soc: tuple[np.ndarray, np.ndarray] | None = None
    #: after a replan with a new orbit: activities before this time were planned on the old
    #: orbit and are not re-checked against the new one
    geometry_valid_from_s: float = 0.0

    def of_kind(self, kind: str) -> list[Activity]:
        return [a for a in self.activities if a.kind == kind]

    def horizon(self) -> Horizon:
        return Horizon(parse_iso_utc(self.start_utc), self.days * 86400.0)

    def taking_data(self, t: np.ndarray) -> np.ndarray:
        """At times ``t`` (s since the start): whether a link session carries data."""
        mask = np.zeros(np.shape(t), bool)
        for a in self.of_kind("link"):
            mask |= (t >= a.start_s) & (t < a.end_s)
        return mask

    # --- files ---------------------------------------------------------------------------
    def activity_table(self) -> pd.DataFrame:
        h = self.horizon()
        rows = []
        for a in self.activities:
            soc: dict[str, float] = {}
            if self.soc is not None:
                t, wh = self.soc
                soc = {
                    "soc_start_wh": round(float(np.interp(a.start_s, t, wh)), 2),
                    "soc_end_wh": round(float(np.interp(a.end_s, t, wh)), 2),
                }
            rows.append(
                {
                    "kind": a.kind,
                    "start_utc": h.iso_ms(a.start_s),
                    "end_utc": h.iso_ms(a.end_s),
                    "duration_s": round(a.duration_s, 3),
                    "roll_deg": a.roll_deg,
                    "station": a.station,
                    "source": a.source,
                    "from_station": a.from_station,
                    "from_roll_deg": a.from_roll_deg,
                    "label": a.label,
                    **soc,
                }
            )
        columns = list(ACTIVITY_COLUMNS)
        if self.soc is not None:
            columns += ["soc_start_wh", "soc_end_wh"]
        return pd.DataFrame(rows, columns=columns)

    def to_dict(self) -> dict[str, Any]:
        table = self.activity_table()
        activities = []
        for rec in table.to_dict(orient="records"):
            activities.append({k: v for k, v in rec.items() if v is not None and v == v})
        return {
            "format": FORMAT,
            "planner": self.planner,
            "scenario_name": self.scenario.name,
            "spacecraft": self.spacecraft,
            "source": self.source,
            "start_utc": self.start_utc,
            "end_utc": self.horizon().iso(self.days * 86400.0),
            "days": self.days,
            "resolution_s": self.resolution_s,
            "solver": self.solver,
            "metrics": self.metrics,
            "explanation": self.explanation,
            "state_in": asdict(self.state_in),
            "state_out": asdict(self.state_out),
            "activities": activities,
            "state_of_charge": self._soc_dict(),
            "geometry_valid_from_utc": self.horizon().iso_ms(self.geometry_valid_from_s),
            "scenario": self.scenario.model_dump(mode="json"),
        }

    def _soc_dict(self) -> dict[str, Any] | None:
        if self.soc is None:
            return None
        h = self.horizon()
        t, wh = self.soc
        step = max(1, round(self.resolution_s / max(t[1] - t[0], 1e-9))) if t.size > 1 else 1
        idx = np.unique(np.append(np.arange(0, t.size, step), t.size - 1))
        return {
            "times_utc": [h.iso(float(x)) for x in t[idx]],
            "wh": [round(float(x), 2) for x in wh[idx]],
            "min_wh": round(float(wh.min()), 2),
            "floor_wh": round(self._floor_wh(), 2),
        }

    def _floor_wh(self) -> float:
        craft = self.scenario.craft(self.spacecraft)
        assert craft.power is not None
        return craft.power.battery.min_soc * craft.power.battery.capacity_wh

    def write(self, out_dir: str | Path) -> list[Path]:
        out = Path(out_dir)
        return [
            write_json(out / "schedule.json", self.to_dict()),
            write_csv(out / "schedule.csv", self.activity_table()),
        ]


def load_schedule(path: str | Path) -> Schedule:
    p = Path(path)
    if p.is_dir():
        p = p / "schedule.json"
    if not p.is_file():
        raise ScenarioError(f"{p}: no such schedule file")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{p}: not valid JSON: {exc}") from None
    if data.get("format") != FORMAT:
        raise ScenarioError(f"{p}: not a vlbisched schedule (format {data.get('format')!r})")
    required = ("scenario", "spacecraft", "source", "start_utc", "days", "resolution_s")
    missing = [k for k in required if k not in data]
    if missing:
        raise ScenarioError(f"{p}: missing {', '.join(missing)}; write it with vlbisched plan")
    scenario = scenario_from_dict(data["scenario"], f"{p} (embedded scenario)")
    try:
        scenario.craft(data["spacecraft"])
        scenario.source(data["source"])
    except ScenarioError as exc:
        raise ScenarioError(f"{p}: {exc} (its embedded scenario)") from None
    sched = Schedule(
        scenario=scenario,
        spacecraft=data["spacecraft"],
        source=data["source"],
        start_utc=data["start_utc"],
        days=float(data["days"]),
        resolution_s=float(data["resolution_s"]),
        activities=[],
        solver=data.get("solver", {}),
        metrics=data.get("metrics", {}),
        state_in=PlanState(**data.get("state_in", {})),
        state_out=PlanState(**data.get("state_out", {})),
        explanation=data.get("explanation", []),
        planner=data.get("planner", "cp-sat"),
        geometry_valid_from_s=0.0,
    )
    h = sched.horizon()
    if data.get("geometry_valid_from_utc"):
        sched.geometry_valid_from_s = round(
            h.seconds_since_start(parse_iso_utc(data["geometry_valid_from_utc"])), 3
        )
    curve = data.get("state_of_charge")
    if curve:
        times = np.array([h.seconds_since_start(parse_iso_utc(x)) for x in curve["times_utc"]])
        sched.soc = (times, np.array(curve["wh"], dtype=np.float64))
    for i, rec in enumerate(data.get("activities", [])):
        where = f"{p}: activities[{i}]"
        kind = rec.get("kind")
        if kind not in KINDS:
            raise ScenarioError(f"{where}.kind = {kind!r}: expected one of {', '.join(KINDS)}")
        try:
            start = h.seconds_since_start(parse_iso_utc(rec["start_utc"]))
            end = h.seconds_since_start(parse_iso_utc(rec["end_utc"]))
        except (KeyError, ValueError) as exc:
            raise ScenarioError(f"{where}: bad or missing start_utc/end_utc ({exc})") from None
        sched.activities.append(
            Activity(
                kind=kind,
                start_s=round(start, 3),
                end_s=round(end, 3),
                roll_deg=rec.get("roll_deg"),
                station=rec.get("station"),
                source=rec.get("source"),
                from_station=rec.get("from_station"),
                from_roll_deg=rec.get("from_roll_deg"),
                label=rec.get("label"),
            )
        )
    return sched


def load_joint(folder: str | Path) -> tuple[dict[str, Any], list[Schedule]]:
    """A joint plan's folder: joint.json and each spacecraft's schedule, checked to share
    one scenario, source and horizon."""
    p = Path(folder)
    f = p / "joint.json"
    try:
        meta = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"{f}: not a readable joint plan ({exc})") from None
    names = meta.get("spacecraft")
    if not isinstance(names, list) or not names:
        raise ScenarioError(f"{f}: 'spacecraft' must list the spacecraft's folder names")
    plans = [load_schedule(p / str(name)) for name in names]
    first = plans[0]
    for s in plans[1:]:
        if (s.source, s.start_utc, s.days, s.resolution_s) != (
            first.source,
            first.start_utc,
            first.days,
            first.resolution_s,
        ):
            raise ScenarioError(
                f"{p / s.spacecraft}: source, start, days or resolution differ from "
                f"{first.spacecraft}'s; a joint plan's schedules share one horizon"
            )
    return meta, plans


def load_plan(path: str | Path) -> list[Schedule]:
    """The schedules of a plan: one, or every spacecraft's of a joint plan folder."""
    p = Path(path)
    if p.is_dir() and (p / "joint.json").is_file():
        return load_joint(p)[1]
    return [load_schedule(p)]


def from_plan(problem: PlanProblem, result: PlanResult, planner: str = "cp-sat") -> Schedule:
    """Turn per-bin decisions into activities."""
    tl = problem.timeline
    if tl is None:
        raise ValueError("a schedule needs a problem built from a timeline")
    res = problem.resolution_s
    acts: list[Activity] = []
    rolls = problem.roll_states
    for a, b in runs(result.scan):
        r = rolls[int(result.roll[a])]
        acts.append(Activity("scan", a * res, b * res, roll_deg=r, source=tl.source.name))
        prev_station: int | None = None
        prev_end = a
        for s, e in _stationruns(result.station[a:b]):
            st = int(result.station[a + s])
            if prev_station is not None and st != prev_station:
                acts.append(
                    Activity(
                        "handover",
                        prev_end * res,
                        (a + s) * res,
                        roll_deg=r,
                        station=problem.stations[st],
                        from_station=problem.stations[prev_station],
                    )
                )
            acts.append(
                Activity(
                    "link",
                    (a + s) * res,
                    (a + e) * res,
                    roll_deg=r,
                    station=problem.stations[st],
                    source=tl.source.name,
                )
            )
            prev_station, prev_end = st, a + e
    for a, b in runs(result.slew):
        for k in range(a, b, problem.slew_bins):
            before = int(result.roll[k - 1]) if k > 0 and result.roll[k - 1] >= 0 else None
            after_bin = min(k + problem.slew_bins, problem.n_bins - 1)
            after = int(result.roll[after_bin]) if result.roll[after_bin] >= 0 else None
            acts.append(
                Activity(
                    "slew",
                    k * res,
                    min(k + problem.slew_bins, b) * res,
                    roll_deg=rolls[after] if after is not None else None,
                    from_roll_deg=rolls[before] if before is not None else None,
                )
            )
    for a, b in runs(result.desat):
        for k in range(a, b, problem.desat_bins):
            acts.append(Activity("desaturation", k * res, min(k + problem.desat_bins, b) * res))
    for b_start, b_end in problem.blackouts:
        acts.append(Activity("blackout", b_start, b_end, label="blackout"))
    acts.sort(key=lambda x: (x.start_s, KINDS.index(x.kind)))

    soc = None
    craft = tl.spacecraft
    if craft.power is not None:
        from vlbisched.power import soc_curve

        soc = soc_curve(
            tl.geometry,
            acts,
            craft.power,
            craft.solar_panel,
            tl.horizon.duration_s,
            step_s=10.0,
            start_roll=problem.state.roll_deg,
            initial_wh=problem.soc0_wh,
            roll_states=problem.roll_states,
        )

    metrics = score(problem, result.station >= 0)
    if soc is not None:
        metrics["min_soc_wh"] = round(float(soc[1].min()), 2)
    metrics["scan_hours"] = float(result.scan.sum() * res / 3600)
    metrics["data_hours"] = float((result.station >= 0).sum() * res / 3600)
    metrics["scans"] = sum(1 for x in acts if x.kind == "scan")
    metrics["handovers"] = sum(1 for x in acts if x.kind == "handover")
    metrics["slews"] = sum(1 for x in acts if x.kind == "slew")
    metrics["desaturations"] = sum(1 for x in acts if x.kind == "desaturation")

    settings = tl.scenario.planner
    solver = {
        "status": result.status,
        "objective": result.objective,
        "bound": result.bound,
        "gap": round(result.gap, 6),
        "solve_time_s": round(result.solve_time_s, 3),
        "seed": settings.seed,
        "workers": settings.workers,
        "objective_kind": settings.objective,
        "phases": result.phases,
    }
    return Schedule(
        scenario=tl.scenario,
        spacecraft=tl.spacecraft.name,
        source=tl.source.name,
        start_utc=tl.horizon.iso(0.0),
        days=tl.horizon.duration_s / 86400.0,
        resolution_s=res,
        activities=acts,
        solver=solver,
        metrics=metrics,
        state_in=problem.state,
        state_out=_state_out(problem, result, soc),
        explanation=result.explanation,
        planner=planner,
        soc=soc,
    )


def _stationruns(stations: np.ndarray) -> list[tuple[int, int]]:
    """Runs of equal non-negative station index."""
    out = []
    i = 0
    n = stations.size
    while i < n:
        if stations[i] < 0:
            i += 1
            continue
        j = i
        while j < n and stations[j] == stations[i]:
            j += 1
        out.append((i, j))
        i = j
    return out


def _state_out(
    problem: PlanProblem, result: PlanResult, soc: tuple[np.ndarray, np.ndarray] | None
) -> PlanState:
    res = problem.resolution_s
    last_roll = next((int(r) for r in result.roll[::-1] if r >= 0), None)
    desat_starts = [k for a, b in runs(result.desat) for k in range(a, b, problem.desat_bins)]
    end = problem.n_bins * res
    if desat_starts:
        since = end - desat_starts[-1] * res
    else:
        since = problem.state.since_desat_s + end
    link = None
    if problem.n_bins and result.station[-1] >= 0:
        link = problem.stations[int(result.station[-1])]
    return PlanState(
        roll_deg=problem.roll_states[last_roll] if last_roll is not None else None,
        since_desat_s=float(since),
        link_station=link,
        soc_wh=round(float(soc[1][-1]), 3) if soc is not None else None,
    )
