"""Schedules: activities with UTC times, their metrics, and the plan folder's files.

A schedule file is self-contained: it embeds the validated scenario it was planned with, so
the validator and the exports need nothing else. A plan folder holds ``plan.json`` (the
manifest, :class:`~vlbisched.schedules.files.PlanManifest`) and a folder per spacecraft with its
``schedule.json`` and ``schedule.csv``, whatever the number of spacecraft.

Activity kinds: ``scan`` (pointing at the source in one roll state), ``link`` (one optical
station carries the real-time downlink), ``handover`` (re-acquisition between two stations,
no data), ``calibration`` (a gap between recording blocks for the ground array's
calibration, still pointed, no data), ``slew`` (a change of roll or source, or to and from
the charge attitude: its label says so), ``desaturation``, ``blackout`` and ``charge`` (the
array turned to the Sun from the attitude it names, the battery's way out when pointing at
the sources cannot keep it charged).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC
from pathlib import Path
from typing import Any, get_args

import numpy as np
import pandas as pd

from vlbisched.core.ephemeris import Horizon, parse_iso_utc
from vlbisched.core.intervals import IntervalSet
from vlbisched.core.uv import field_metrics
from vlbisched.errors import ScenarioError, ScheduleFileError, VlbischedError
from vlbisched.io import write_csv, write_json
from vlbisched.planning.problem import (
    PlanProblem,
    PlanState,
    blackout_spans,
    calibration_mask,
    runs,
    score,
)
from vlbisched.planning.result import Decisions, PlanResult
from vlbisched.scenario import Scenario, scenario_from_dict
from vlbisched.schedules.files import (
    TIME_TOLERANCE_S,
    ActivityRecord,
    PlanManifest,
    ScheduleFile,
    SocRecord,
    SolverRecord,
    StateRecord,
    read_model,
)

__all__ = [
    "Activity",
    "Schedule",
    "blackout_activities",
    "from_plan",
    "load_plan",
    "load_schedule",
    "solver_record",
    "write_plan",
]

KINDS: tuple[str, ...] = get_args(ActivityRecord.model_fields["kind"].annotation)
# schedule.csv's columns: an activity record's, the battery's only when it is modelled.
ACTIVITY_COLUMNS = tuple(k for k in ActivityRecord.model_fields if not k.startswith("soc_"))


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
    #: a slew between two sources: the one it leaves (``source`` is the one it reaches)
    from_source: str | None = None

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
    solver: SolverRecord
    metrics: dict[str, Any] = field(default_factory=dict)
    state_in: PlanState = field(default_factory=PlanState)
    state_out: PlanState = field(default_factory=PlanState)
    explanation: list[str] = field(default_factory=list)
    #: battery charge over the horizon: (seconds since the start, Wh), when power is modelled
    soc: tuple[np.ndarray, np.ndarray] | None = None
    #: after a replan with a new orbit: activities before this time were planned on the old
    #: orbit and are not re-checked against the new one
    geometry_valid_from_s: float = 0.0

    @property
    def sources(self) -> list[str]:
        """The plan's sources (``source`` names them, comma-separated, when several)."""
        return self.source.split(",")

    def of_kind(self, kind: str) -> list[Activity]:
        return [a for a in self.activities if a.kind == kind]

    def scan_hours_by_source(self) -> dict[str, float]:
        """Hours of scans on each of the plan's sources, in their order (0 for one the plan
        leaves out); a scan naming no source is of the first."""
        hours = dict.fromkeys(self.sources, 0.0)
        for a in self.of_kind("scan"):
            key = a.source or self.sources[0]
            hours[key] = hours.get(key, 0.0) + a.duration_s / 3600
        return {k: round(v, 4) for k, v in hours.items()}

    def horizon(self) -> Horizon:
        return Horizon(parse_iso_utc(self.start_utc), self.days * 86400.0)

    def taking_data(self, t: np.ndarray, source: str | None = None) -> np.ndarray:
        """At times ``t`` (s since the start): whether a link session carries data (of
        ``source`` alone, when given; a link naming none is of the first source)."""
        mask = np.zeros(np.shape(t), bool)
        for a in self.of_kind("link"):
            if source is None or (a.source or self.sources[0]) == source:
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
                    "from_source": a.from_source,
                    **soc,
                }
            )
        columns = list(ACTIVITY_COLUMNS if self.soc is None else ActivityRecord.model_fields)
        return pd.DataFrame(rows, columns=columns)

    @property
    def planner(self) -> str:
        return self.solver.planner

    def to_file(self) -> ScheduleFile:
        table = self.activity_table()
        activities = [
            ActivityRecord.model_validate(
                {str(k): v for k, v in rec.items() if v is not None and v == v}
            )
            for rec in table.to_dict(orient="records")
        ]
        h = self.horizon()
        return ScheduleFile(
            scenario_name=self.scenario.name,
            spacecraft=self.spacecraft,
            source=self.source,
            start_utc=h.start_utc,
            end_utc=parse_iso_utc(h.iso(self.days * 86400.0)),
            days=self.days,
            resolution_s=self.resolution_s,
            solver=self.solver,
            metrics=self.metrics,
            explanation=self.explanation,
            state_in=StateRecord(**asdict(self.state_in)),
            state_out=StateRecord(**asdict(self.state_out)),
            activities=activities,
            state_of_charge=self._soc_record(),
            geometry_valid_from_utc=parse_iso_utc(h.iso_ms(self.geometry_valid_from_s)),
            scenario=self.scenario.model_dump(mode="json"),
        )

    def to_dict(self) -> dict[str, Any]:
        return self.to_file().model_dump(mode="json")

    def _soc_record(self) -> SocRecord | None:
        if self.soc is None:
            return None
        h = self.horizon()
        t, wh = self.soc
        step = max(1, round(self.resolution_s / max(t[1] - t[0], 1e-9))) if t.size > 1 else 1
        idx = np.unique(np.append(np.arange(0, t.size, step), t.size - 1))
        return SocRecord(
            times_utc=[
                d.replace(tzinfo=UTC) for d in h.utc(t[idx]).astype("datetime64[s]").tolist()
            ],
            wh=[round(float(x), 2) for x in wh[idx]],
            min_wh=round(float(wh.min()), 2),
            floor_wh=round(self._floor_wh(), 2),
        )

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


def schedule_from_file(f: ScheduleFile, origin: str) -> Schedule:
    """The in-memory schedule of a validated file, checked against its embedded scenario."""
    scenario = scenario_from_dict(f.scenario, f"{origin} (embedded scenario)")
    try:
        scenario.craft(f.spacecraft)
        for name in f.source.split(","):
            scenario.source(name)
    except ScenarioError as exc:
        raise ScheduleFileError(f"{origin}: {exc} (its embedded scenario)") from None
    try:
        Horizon(f.start_utc, f.days * 86400.0)
    except VlbischedError as exc:
        raise ScheduleFileError(f"{origin}: start_utc and days: {exc}") from None
    span = (f.end_utc - f.start_utc).total_seconds()
    if abs(span - f.days * 86400.0) > TIME_TOLERANCE_S:
        raise ScheduleFileError(
            f"{origin}: end_utc is {span / 86400.0:g} days after start_utc, but days = "
            f"{f.days:g}; give the horizon's own end"
        )
    sched = Schedule(
        scenario=scenario,
        spacecraft=f.spacecraft,
        source=f.source,
        start_utc=Horizon(f.start_utc, 1.0).iso(0.0),
        days=f.days,
        resolution_s=f.resolution_s,
        activities=[],
        solver=f.solver,
        metrics=dict(f.metrics),
        state_in=PlanState(**f.state_in.model_dump()),
        state_out=PlanState(**f.state_out.model_dump()),
        explanation=list(f.explanation),
    )
    h = sched.horizon()
    sched.geometry_valid_from_s = round(h.seconds_since_start(f.geometry_valid_from_utc), 3)
    if f.state_of_charge is not None:
        times = np.array([h.seconds_since_start(x) for x in f.state_of_charge.times_utc])
        sched.soc = (times, np.array(f.state_of_charge.wh, dtype=np.float64))
    for rec in f.activities:
        sched.activities.append(
            Activity(
                kind=rec.kind,
                start_s=round(h.seconds_since_start(rec.start_utc), 3),
                end_s=round(h.seconds_since_start(rec.end_utc), 3),
                roll_deg=rec.roll_deg,
                station=rec.station,
                source=rec.source,
                from_station=rec.from_station,
                from_roll_deg=rec.from_roll_deg,
                label=rec.label,
                from_source=rec.from_source,
            )
        )
    return sched


def load_plan(path: str | Path) -> tuple[PlanManifest | None, list[Schedule]]:
    """A plan: a plan folder (or its plan.json) with every spacecraft's schedule, or one
    schedule.json on its own (no manifest)."""
    p = Path(path)
    if p.is_dir() and (p / "plan.json").is_file():
        p = p / "plan.json"
    elif p.is_dir():
        p = p / "schedule.json"
    if not p.is_file():
        raise ScheduleFileError(
            f"{p}: no such file; give a plan folder (with plan.json) or a schedule.json"
        )
    if p.name == "plan.json":
        manifest = read_model(p, PlanManifest)
        plans = [_read_schedule(p.parent / name / "schedule.json") for name in manifest.spacecraft]
        for s in plans:
            if (s.source, s.start_utc, s.days, s.resolution_s) != (
                plans[0].source,
                plans[0].start_utc,
                plans[0].days,
                plans[0].resolution_s,
            ):
                raise ScheduleFileError(
                    f"{p.parent / s.spacecraft}: source, start, days or resolution differ "
                    f"from {plans[0].spacecraft}'s; a plan's schedules share one horizon"
                )
        return manifest, plans
    return None, [_read_schedule(p)]


def _read_schedule(path: Path) -> Schedule:
    return schedule_from_file(read_model(path, ScheduleFile), str(path))


def load_schedule(path: str | Path) -> Schedule:
    """One spacecraft's schedule: a schedule.json, or a plan folder of one spacecraft."""
    _, plans = load_plan(path)
    if len(plans) > 1:
        names = ", ".join(s.spacecraft for s in plans)
        raise ScheduleFileError(
            f"{path} is a plan of {len(plans)} spacecraft ({names}); give one of its folders"
        )
    return plans[0]


def write_plan(
    out_dir: str | Path, manifest: PlanManifest, schedules: list[Schedule]
) -> list[Path]:
    """A plan folder: each spacecraft's schedule, then the manifest (last: a folder with its
    plan.json is complete)."""
    out = Path(out_dir)
    written: list[Path] = []
    for s in schedules:
        written += s.write(out / s.spacecraft)
    written.append(write_json(out / "plan.json", manifest.model_dump(mode="json")))
    return written


def solver_record(result: PlanResult, problem: PlanProblem) -> SolverRecord:
    bound = result.bound if np.isfinite(result.bound) else None
    return SolverRecord(
        planner="greedy" if result.planner == "greedy" else "cp-sat",
        status=result.status,
        objective=result.objective,
        objective_unit=result.objective_unit,
        bound=bound,
        gap=round(result.gap, 6),
        solve_time_s=round(result.solve_time_s, 3),
        seed=problem.settings.seed,
        workers=problem.settings.workers,
        objective_kind=problem.settings.objective,
        phases=result.phases,
        wall_clock_stop=result.wall_clock_stop,
    )


def blackout_activities(
    blackouts: Sequence[Any], h: Horizon, spans: IntervalSet | None = None
) -> list[Activity]:
    """The blackout activities of ``spans`` (default: the scenario entries ``blackouts``,
    merged, over the horizon ``h``), each with the label of the entries it is made of
    where they share one (two overlapping safe modes are one safe mode)."""
    spans = blackout_spans(blackouts, h) if spans is None else spans
    entries = [
        (h.seconds_since_start(x.start_utc), h.seconds_since_start(x.end_utc), x.label)
        for x in blackouts
    ]
    out = []
    for lo, hi in spans:
        labels = {label for a, b, label in entries if a < hi and lo < b}
        out.append(
            Activity("blackout", lo, hi, label=labels.pop() if len(labels) == 1 else "blackout")
        )
    return out


def from_plan(
    problem: PlanProblem,
    timeline: Any,
    plan: Decisions,
    solver: SolverRecord,
    explanation: list[str],
    timelines: Sequence[Any] | None = None,
) -> Schedule:
    """Turn one spacecraft's per-bin decisions into activities (``timelines``: one per
    source of a plan of several, ``timeline`` their first)."""
    tl = timeline
    tls = list(timelines) if timelines is not None else [tl]
    res = problem.resolution_s
    acts: list[Activity] = []
    rolls = problem.roll_states
    calibration = calibration_mask(problem, plan.scan, plan.data)

    def source_of(state: int) -> str:
        return problem.sources[problem.state_source[state]]

    def home(state: int | None) -> int | None:
        return (
            problem.charge_home[state] if state is not None and problem.is_charge(state) else state
        )

    for a, b in runs(plan.scan):
        r = rolls[int(plan.roll[a])]
        src = source_of(int(plan.roll[a]))
        acts.append(Activity("scan", a * res, b * res, roll_deg=r, source=src))
        for lo, hi in runs(calibration[a:b]):
            acts.append(
                Activity("calibration", (a + lo) * res, (a + hi) * res, roll_deg=r, source=src)
            )
        prev_station: int | None = None
        prev_end = a
        for s, e in _stationruns(plan.station[a:b]):
            st = int(plan.station[a + s])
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
                    source=src,
                )
            )
            prev_station, prev_end = st, a + e
    start_state = problem.initial_state()
    # A timed slew is one run; uniform slews may be written back to back (older plans).
    length = problem.slew_bins if problem.uniform_slews else problem.n_bins
    for a, b in runs(plan.slew):
        for k in range(a, b, length):
            end = min(k + length, b)
            before = int(plan.roll[k - 1]) if k > 0 and plan.roll[k - 1] >= 0 else start_state
            after = int(plan.roll[end]) if end < problem.n_bins and plan.roll[end] >= 0 else None
            several = problem.several_sources
            label = None
            if before is not None and problem.is_charge(before):
                label = "from sun-pointing"
            elif after is not None and problem.is_charge(after):
                label = "to sun-pointing"
            named = several or label is not None
            acts.append(
                Activity(
                    "slew",
                    k * res,
                    end * res,
                    roll_deg=rolls[after] if after is not None else None,
                    from_roll_deg=rolls[before] if before is not None else None,
                    source=source_of(after) if named and after is not None else None,
                    from_source=source_of(before) if named and before is not None else None,
                    label=label,
                )
            )
    if problem.charge_home:
        charging = np.array([r >= 0 and problem.is_charge(int(r)) for r in plan.roll], bool)
        for a, b in runs(charging):
            h = home(int(plan.roll[a]))
            assert h is not None
            acts.append(
                Activity(
                    "charge",
                    a * res,
                    b * res,
                    roll_deg=rolls[h],
                    source=source_of(h),
                    label="sun-pointing",
                )
            )
    for a, b in runs(plan.desat):
        for k in range(a, b, problem.desat_bins):
            acts.append(Activity("desaturation", k * res, min(k + problem.desat_bins, b) * res))
    acts += blackout_activities(tl.spacecraft.operations.blackouts, tl.horizon, problem.blackouts)
    acts.sort(key=lambda x: (x.start_s, KINDS.index(x.kind)))

    soc = None
    craft = tl.spacecraft
    if craft.power is not None:
        from vlbisched.core.power import soc_curve

        several = problem.several_sources
        soc = soc_curve(
            tl.geometry,
            acts,
            craft.power,
            craft.solar_panel,
            tl.horizon.duration_s,
            step_s=10.0,
            start_roll=problem.state.roll_deg,
            initial_wh=problem.soc0_wh,
            roll_states=list(problem.roll_states),
            sources={t.source.name: t.geometry for t in tls} if several else None,
            states=[(source_of(i), r) for i, r in enumerate(rolls)] if several else None,
            start_source=problem.state.source,
        )
    return Schedule(
        scenario=tl.scenario,
        spacecraft=tl.spacecraft.name,
        source=",".join(problem.sources),
        start_utc=tl.horizon.iso(0.0),
        days=tl.horizon.duration_s / 86400.0,
        resolution_s=res,
        activities=acts,
        solver=solver,
        metrics=plan_metrics(
            problem, plan, acts, soc, fov_uas=tl.scenario.mission.field_of_view_uas
        ),
        state_in=problem.state,
        state_out=_state_out(problem, plan, soc),
        explanation=explanation,
        soc=soc,
    )


def plan_metrics(
    problem: PlanProblem,
    plan: Decisions,
    acts: list[Activity],
    soc: tuple[np.ndarray, np.ndarray] | None,
    *,
    fov_uas: float,
) -> dict[str, Any]:
    """A schedule's figures: coverage by the problem's own scoring, the field's (u,v)
    metrics of the space-ground points it takes (mid-bin samples; image field of view
    ``fov_uas`` for the filling fraction), and activity counts.

    Several sources are several images: their field metrics go under ``by_source``, one
    entry per source from its own rows, and none are pooled at the top level."""
    res = problem.resolution_s
    metrics: dict[str, Any] = score(problem, plan)
    if problem.u_glambda is not None and problem.v_glambda is not None:
        by_source = source_field_metrics(problem, plan, fov_uas)
        if problem.several_sources:
            metrics["by_source"] = by_source
        else:
            metrics.update(by_source[problem.sources[0]])
    if soc is not None:
        metrics["min_soc_wh"] = round(float(soc[1].min()), 2)
    metrics["scan_hours"] = float(plan.scan.sum() * res / 3600)
    metrics["data_hours"] = float(plan.data.sum() * res / 3600)
    for kind, name in (
        ("scan", "scans"),
        ("handover", "handovers"),
        ("slew", "slews"),
        ("desaturation", "desaturations"),
    ):
        metrics[name] = sum(1 for x in acts if x.kind == kind)
    if problem.record_block_bins:  # only with blocks, so that other plans' figures stay
        metrics["calibrations"] = sum(1 for x in acts if x.kind == "calibration")
    return metrics


def source_field_metrics(
    problem: PlanProblem, plan: Decisions, fov_uas: float
) -> dict[str, dict[str, float | None]]:
    """Per source, in the plan's order: the field's (u,v) metrics of the space-ground points
    the plan takes on that source's telescope rows alone."""
    assert problem.u_glambda is not None and problem.v_glambda is not None
    assert problem.row_source is not None
    taken = problem.taken(plan)
    w = problem.noise_weight
    weights = None if w is None else np.broadcast_to(np.asarray(w)[:, None], taken.shape)
    out = {}
    for k, name in enumerate(problem.sources):
        on = taken & (problem.row_source == k)[:, None]
        mine = None if weights is None else weights[on]
        out[name] = field_metrics(problem.u_glambda[on], problem.v_glambda[on], fov_uas, mine)
    return out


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
    problem: PlanProblem, result: Decisions, soc: tuple[np.ndarray, np.ndarray] | None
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
    exit_s = problem.last_earth_exit_s
    held = problem.sources[problem.state_source[last_roll]] if last_roll is not None else None
    # The calibrator clock: from the end of the last calibrator scan bin, or the one
    # carried in, aged by the horizon.
    of_roll = np.asarray(problem.state_source)[np.maximum(result.roll, 0)]
    calibrating = [
        b
        for b in np.flatnonzero(result.scan & (result.roll >= 0)).tolist()
        if problem.role(int(of_roll[b])) == "calibrator"
    ]
    since_cal = problem.state.since_calibrator_s
    if calibrating:
        since_cal = end - (calibrating[-1] + 1) * res
    elif since_cal is not None:
        since_cal = since_cal + end
    return PlanState(
        roll_deg=problem.roll_states[last_roll] if last_roll is not None else None,
        source=held if problem.several_sources else None,
        since_desat_s=float(since),
        link_station=link,
        soc_wh=round(float(soc[1][-1]), 3) if soc is not None else None,
        since_earth_exit_s=float(end - exit_s) if exit_s is not None else None,
        since_calibrator_s=float(since_cal) if since_cal is not None else None,
        charging=last_roll is not None and problem.is_charge(last_roll),
    )
