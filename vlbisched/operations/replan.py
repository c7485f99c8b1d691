"""Replanning: react to events without touching what is executed or committed.

``replan(schedule, events, now, freeze_s)`` keeps every activity that starts before
``now + freeze``, and every later one that ends before the first event that matters. From the
end of what is kept it rebuilds the timeline with the events applied (outages, safe mode,
blackouts, a forced desaturation, a new orbit, new weights), carries the state there
(battery, roll, desaturation clock, link, the day's budget already used) and replans the rest.
Without events that matter after the freeze point nothing changes. The result comes with a
diff (added, removed, moved, each with the events behind it) and an event log.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from datetime import date, timedelta
from typing import Any

import numpy as np

from vlbisched.core.ephemeris import parse_iso_utc
from vlbisched.core.timeline import compute_timeline
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.errors import ScenarioError, UsageError
from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.planning.events import (
    apply_events,
    describe,
    event_end,
    event_time,
    with_events,
)
from vlbisched.planning.problem import PlanState, build_problem
from vlbisched.planning.result import Decisions
from vlbisched.schedules.schedule import KINDS, Activity, Schedule, plan_metrics

__all__ = ["Change", "parse_duration", "replan"]

TOP = ("scan", "slew", "desaturation")


def parse_duration(text: str) -> float:
    """``2h``, ``90m``, ``1h30m``, ``45s`` or plain seconds, in seconds."""
    t = text.strip().lower()
    if re.fullmatch(r"\d+(\.\d+)?", t):
        return float(t)
    parts = re.fullmatch(r"(?:(\d+(?:\.\d+)?)h)?(?:(\d+(?:\.\d+)?)m)?(?:(\d+(?:\.\d+)?)s)?", t)
    if not t or parts is None:
        raise UsageError(f"--freeze {text!r}: expected a duration such as 2h, 90m or 1h30m")
    h, m, s = (float(x) if x else 0.0 for x in parts.groups())
    return h * 3600 + m * 60 + s


@dataclass(frozen=True)
class Change:
    change: str  # added, removed or moved
    kind: str
    station: str | None
    old: tuple[float, float] | None
    new: tuple[float, float] | None
    reason: str


def _key(a: Activity) -> tuple[str, str | None, float | None, str | None]:
    return (a.kind, a.station, a.roll_deg, a.source)


def _state_at(schedule: Schedule, kept: list[Activity], t: float) -> PlanState:
    roll, source = schedule.state_in.roll_deg, schedule.state_in.source
    for a in sorted(kept, key=lambda x: x.start_s):
        if a.kind == "scan" or (a.kind == "slew" and a.roll_deg is not None):
            roll, source = a.roll_deg, a.source or source
    desats = [a.start_s for a in kept if a.kind == "desaturation"]
    since = t - max(desats) if desats else schedule.state_in.since_desat_s + t
    link = next((a.station for a in kept if a.kind == "link" and abs(a.end_s - t) < 1e-3), None)
    soc = None
    if schedule.soc is not None:
        soc = float(np.interp(t, *schedule.soc))
    # The attitude is a (source, roll) pair only in a plan of several sources.
    held = source if len(schedule.sources) > 1 else None
    return PlanState(roll_deg=roll, source=held, since_desat_s=since, link_station=link, soc_wh=soc)


def replan(
    schedule: Schedule,
    events: list[Any],
    now: TimeLike,
    freeze_s: float = 0.0,
    time_limit_s: float | None = None,
) -> tuple[Schedule, list[Change], list[str]]:
    """Replan ``schedule`` from ``now`` (anything :func:`~vlbisched.core.times.utc_datetime`
    takes) plus ``freeze_s``, for ``events``; returns the new schedule, its changes and log."""
    now = utc_datetime(now, "now")
    h = schedule.horizon()
    res = schedule.resolution_s
    t_now = h.seconds_since_start(now)
    if not 0 <= t_now < h.duration_s:
        raise ScenarioError(
            f"--now {now:%Y-%m-%dT%H:%M} is outside the schedule's horizon "
            f"({h.iso(0.0)} to {h.iso(h.duration_s)})"
        )
    t_freeze = min(h.duration_s, math.ceil((t_now + freeze_s) / res - 1e-9) * res)
    log = [f"now {h.iso(t_now)}, frozen until {h.iso(t_freeze)}"]
    relevant = [e for e in events if h.seconds_since_start(event_end(e)) >= t_freeze]
    for e in events:
        if e not in relevant:
            log.append(f"{describe(e)}: before the freeze point, nothing to do")
    if not relevant:
        log.append("no event matters after the freeze point: the schedule is unchanged")
        return schedule, [], log
    first = max(
        t_freeze, math.floor(h.seconds_since_start(event_time(relevant[0])) / res + 1e-6) * res
    )

    kept = []
    scans_kept = []
    for a in schedule.activities:
        if a.kind in TOP and (a.start_s < t_freeze or a.end_s <= first):
            kept.append(a)
            if a.kind == "scan":
                scans_kept.append(a)
    for a in schedule.activities:
        if a.kind in ("link", "handover") and any(
            s.start_s - 1e-3 <= a.start_s and a.end_s <= s.end_s + 1e-3 for s in scans_kept
        ):
            kept.append(a)
    # Replan from the end of what is kept: the time between it and the first event is free
    # to use again, for activities the events displaced.
    t_replan = max([t_freeze, *(a.end_s for a in kept)])
    t_replan = math.ceil(t_replan / res - 1e-9) * res
    if t_replan >= h.duration_s - res:
        log.append("the kept activities reach the end of the horizon: nothing to replan")
        return schedule, [], log

    scenario = with_events(schedule.scenario, relevant)
    state = _state_at(schedule, kept, t_replan)
    start = h.start_utc + timedelta(seconds=t_replan)
    request = PlanRequest(
        scenario=schedule.scenario,
        source=schedule.source,
        start_utc=start,
        days=(h.duration_s - t_replan) / 86400.0,
        spacecraft=(schedule.spacecraft,),
        states={schedule.spacecraft: state},
        events=tuple(relevant),
        time_limit_s=time_limit_s,
        used_scan_s={schedule.spacecraft: _scan_seconds_by_date(kept, h)},
        validate=False,
        power_cost=False,
    )
    planned = plan_horizon(request)
    log += planned.event_log
    part = planned.schedules[0]
    result = planned.result
    log.append(
        f"replanned {h.iso(t_replan)} to {h.iso(h.duration_s)}: {result.status}, "
        f"objective {result.objective:g} {result.objective_unit} (bound {result.bound:g})"
    )

    shifted = [
        replace(a, start_s=a.start_s + t_replan, end_s=a.end_s + t_replan)
        for a in part.activities
        if a.kind != "blackout"
    ]
    merged = kept + shifted + _blackouts(schedule, scenario, h)
    merged.sort(key=lambda a: (a.start_s, KINDS.index(a.kind)))
    new = Schedule(
        scenario=scenario,
        spacecraft=schedule.spacecraft,
        source=schedule.source,
        start_utc=schedule.start_utc,
        days=schedule.days,
        resolution_s=res,
        activities=merged,
        solver=part.solver.model_copy(update={"replanned_from_utc": start}),
        metrics={},
        state_in=schedule.state_in,
        state_out=part.state_out,
        explanation=part.explanation,
        geometry_valid_from_s=t_replan
        if any(e.kind == "new_orbit" for e in relevant)
        else (schedule.geometry_valid_from_s),
    )
    _finish(new, relevant)
    return new, diff(schedule, new, relevant, t_freeze), log


def _scan_seconds_by_date(kept: list[Activity], h: Any) -> dict[date, float]:
    """Scan seconds the kept activities use on each UTC date (at 1 s)."""
    used: dict[date, float] = {}
    for a in kept:
        if a.kind != "scan":
            continue
        t = np.arange(a.start_s, a.end_s, 1.0)
        days = h.utc_day(t)
        for day in np.unique(days).tolist():
            when = date.fromordinal(h.start_utc.date().toordinal() + day)
            used[when] = used.get(when, 0.0) + float((days == day).sum())
    return used


def _blackouts(schedule: Schedule, scenario: Any, h: Any) -> list[Activity]:
    """The blackout activities of the scenario's blackouts (the events' are in it)."""
    craft = scenario.craft(schedule.spacecraft)
    spans = [(b.start_utc, b.end_utc, b.label) for b in craft.operations.blackouts]
    out = []
    for a, b, label in spans:
        lo, hi = max(0.0, h.seconds_since_start(a)), min(h.duration_s, h.seconds_since_start(b))
        if hi > lo:
            out.append(Activity("blackout", lo, hi, label=label))
    return out


def _finish(new: Schedule, events: list[Any]) -> None:
    """Metrics and the battery curve of the merged schedule, over its whole horizon."""
    start = parse_iso_utc(new.start_utc)
    craft = new.scenario.craft(new.spacecraft)
    tls = [
        compute_timeline(new.scenario, new.scenario.source(n), start, new.days, spacecraft=craft)
        for n in new.sources
    ]
    tl = tls[0]
    p, _ = apply_events(build_problem(tls, state=new.state_in), events)
    t = p.bin_start_s + 0.5 * p.resolution_s
    data = np.zeros(p.n_bins, bool)
    scan = np.zeros(p.n_bins, bool)
    idle = Decisions.idle(p.n_bins)
    roll = idle.roll.copy()
    for a in new.activities:
        sel = (t >= a.start_s) & (t < a.end_s)
        if a.kind == "link":
            data |= sel
        elif a.kind == "scan":
            scan |= sel
            if p.several_sources and a.roll_deg is not None:
                # Several sources: the state says which source's baselines a bin gives.
                roll[sel] = p.roll_index(a.roll_deg, a.source)
    decisions = Decisions(roll, scan, np.where(data, 0, -1), idle.desat, idle.slew)
    if craft.power is not None:
        from vlbisched.core.power import soc_curve

        new.soc = soc_curve(
            tl.geometry,
            new.activities,
            craft.power,
            craft.solar_panel,
            tl.horizon.duration_s,
            10.0,
            start_roll=new.state_in.roll_deg,
            initial_wh=p.soc0_wh,
            roll_states=list(p.roll_states),
            sources={x.source.name: x.geometry for x in tls} if p.several_sources else None,
            states=[(p.sources[p.state_source[i]], r) for i, r in enumerate(p.roll_states)]
            if p.several_sources
            else None,
            start_source=new.state_in.source,
        )
    new.metrics = plan_metrics(
        p, decisions, new.activities, new.soc, fov_uas=new.scenario.mission.field_of_view_uas
    )


def diff(old: Schedule, new: Schedule, events: list[Any], t_freeze: float) -> list[Change]:
    """What changed at or after the freeze point, and which events explain it."""

    def later(s: Schedule) -> list[Activity]:
        return [a for a in s.activities if a.kind != "blackout" and a.start_s >= t_freeze]

    olds, news = later(old), later(new)

    def ident(a: Activity) -> tuple[Any, ...]:
        return (*_key(a), a.start_s, a.end_s)  # a change of source is a change

    same = {ident(a) for a in olds} & {ident(a) for a in news}

    gone = [a for a in olds if ident(a) not in same]
    fresh = [a for a in news if ident(a) not in same]
    h = old.horizon()

    def reason(a: Activity) -> str:
        hits = [
            describe(e)
            for e in events
            if h.seconds_since_start(event_time(e)) < a.end_s
            and h.seconds_since_start(event_end(e)) >= a.start_s
        ]
        return "; ".join(hits) or "replanned around the events"

    changes = []
    used: set[int] = set()
    for a in gone:
        match = next(
            (
                i
                for i, b in enumerate(fresh)
                if i not in used
                and _key(b) == _key(a)
                and b.start_s < a.end_s
                and a.start_s < b.end_s
            ),
            None,
        )
        if match is not None:
            used.add(match)
            b = fresh[match]
            changes.append(
                Change(
                    "moved",
                    a.kind,
                    a.station,
                    (a.start_s, a.end_s),
                    (b.start_s, b.end_s),
                    reason(a),
                )
            )
        else:
            changes.append(
                Change("removed", a.kind, a.station, (a.start_s, a.end_s), None, reason(a))
            )
    for i, b in enumerate(fresh):
        if i not in used:
            changes.append(
                Change("added", b.kind, b.station, None, (b.start_s, b.end_s), reason(b))
            )
    return sorted(changes, key=lambda c: (c.old or c.new or (0.0, 0.0))[0])
