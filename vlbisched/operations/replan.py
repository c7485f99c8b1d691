"""Replanning: react to events without touching what is executed or committed.

``replan(schedule, events, now, freeze_s)`` keeps every activity that starts before
``now + freeze``, and every later one that ends before the first event that matters; a safe
mode, blackout or station outage from ``now`` on still stops the kept scan it meets (the
freeze keeps commands, not what an event stops). From the end of what is kept it rebuilds
the timeline with the events applied (outages, safe mode, blackouts, a forced desaturation,
a new orbit, new weights), carries the state there (battery, roll, desaturation clock,
link, the day's budget already used) and replans the rest. Without events that matter
nothing changes. The result comes with a diff (added, removed, moved, each with the events
behind it) and an event log.

The rest is replanned as a repair: the whole horizon is planned again with every decision
before the replan instant pinned to the old plan, and the old plan, cut where the events
break it, is the hint for what follows. Cells already taken before the instant count once,
and every clock (budget, desaturation, thermal recovery, battery) runs on unbroken. Where a
repair cannot hold (a new orbit: the pinned part would be judged on the new geometry; or no
feasible rest within its limit), the rest is planned from scratch on its own horizon with
the state carried, and the result says which was used and why.
"""

from __future__ import annotations

import copy
import itertools
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, replace
from datetime import date, timedelta
from typing import Any, Literal

import numpy as np

from vlbisched.core.ephemeris import parse_iso_utc
from vlbisched.core.timeline import compute_timeline
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.errors import OrbitDataError, ScenarioError, UsageError
from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.planning.events import (
    applies_to,
    apply_events,
    desat_bin,
    describe,
    event_bins,
    event_end,
    event_time,
    with_events,
)
from vlbisched.planning.problem import PlanProblem, PlanState, build_problem, earth_exits, runs
from vlbisched.planning.result import Decisions, as_pinned
from vlbisched.schedules.schedule import (
    KINDS,
    Activity,
    Schedule,
    blackout_activities,
    plan_metrics,
)

__all__ = ["Change", "Replanned", "decisions_of", "parse_duration", "repair_hint", "replan"]

TOP = ("scan", "slew", "desaturation")
#: CP-SAT deterministic seconds a repair searches at most: the cut old plan is a good start
#: (on the reference day an outage, a safe mode and new weights gained nothing from 0.25 to
#: 2 s), and a repair is meant to answer within a second or so
REPAIR_LIMIT_S = 0.25
#: how the rest of a replan was planned (replan.json's ``method``)
Method = Literal["repair", "from scratch", "unchanged"]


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


@dataclass(frozen=True)
class Replanned:
    """A replan: the new schedule, its changes and log, and how the rest was planned
    (``method``: repair, from scratch or unchanged; ``why``: why not a repair; ``events``:
    those it was replanned for: after the freeze point, or stopping what is kept). Unpacks
    as ``schedule, changes, log``."""

    schedule: Schedule
    changes: list[Change]
    log: list[str]
    method: Method
    why: str | None = None
    events: tuple[Any, ...] = ()

    def __iter__(self) -> Iterator[Any]:
        return iter((self.schedule, self.changes, self.log))


def _key(a: Activity) -> tuple[str, str | None, float | None, str | None]:
    return (a.kind, a.station, a.roll_deg, a.source)


def _ident(a: Activity) -> tuple[Any, ...]:
    return (a.kind, a.station, a.roll_deg, a.start_s, a.end_s)


def _since_earth_exit(schedule: Schedule, t: float) -> float | None:
    """Seconds since the Earth last left the antenna's cone at ``t``, on the schedule's own
    (old) geometry, when that is within the thermal guard; None when longer ago."""
    craft = schedule.scenario.craft(schedule.spacecraft)
    guard = craft.operations.thermal_recovery_min * 60.0
    if guard <= 0 or craft.antenna.earth is None:
        return None
    h = schedule.horizon()
    lo = max(0.0, t - guard)
    if t - lo < 1.0:
        # At the horizon start: what the schedule carried in, aged.
        held = schedule.state_in.since_earth_exit_s
        return None if held is None or held + t > guard else held + t
    # Several sources: the latest exit over them, as a plan carries it (the safe side).
    found = []
    for name in schedule.sources:
        try:
            tl = compute_timeline(
                schedule.scenario,
                schedule.scenario.source(name),
                h.start_utc + timedelta(seconds=lo),
                (t - lo) / 86400.0,
                spacecraft=craft,
            )
        except OrbitDataError:
            return None
        found += earth_exits(tl).tolist()
    if found:
        return float(t - lo - max(found))
    held = schedule.state_in.since_earth_exit_s
    if lo == 0.0 and held is not None and held + t <= guard:
        return held + t
    return None


def _state_at(schedule: Schedule, kept: list[Activity], t: float) -> PlanState:
    roll, source = schedule.state_in.roll_deg, schedule.state_in.source
    # At the Sun when the last move kept is a turn out to it (a charge under way at ``t``,
    # or the one carried in when nothing moved since).
    charging = schedule.state_in.charging
    for a in sorted(kept, key=lambda x: x.start_s):
        if a.kind == "scan" or (a.kind == "slew" and a.roll_deg is not None):
            roll, source = a.roll_deg, a.source or source
        if a.kind in ("scan", "slew"):
            charging = a.kind == "slew" and a.label == "to sun-pointing"
    desats = [a.start_s for a in kept if a.kind == "desaturation"]
    since = t - max(desats) if desats else schedule.state_in.since_desat_s + t
    link = next((a.station for a in kept if a.kind == "link" and abs(a.end_s - t) < 1e-3), None)
    soc = None
    if schedule.soc is not None:
        soc = float(np.interp(t, *schedule.soc))
    # The calibrator clock: from the end of the last calibrator scan kept, or the one
    # carried in, aged.
    roles = {n: schedule.scenario.source(n).role for n in schedule.sources}
    cal_ends = [
        a.end_s
        for a in kept
        if a.kind == "scan" and roles.get(a.source or schedule.sources[0]) == "calibrator"
    ]
    since_cal = schedule.state_in.since_calibrator_s
    if cal_ends:
        since_cal = t - max(cal_ends)
    elif since_cal is not None:
        since_cal = since_cal + t
    # The attitude is a (source, roll) pair only in a plan of several sources.
    held = source if len(schedule.sources) > 1 else None
    return PlanState(
        roll_deg=roll,
        source=held,
        since_desat_s=since,
        link_station=link,
        soc_wh=soc,
        since_earth_exit_s=_since_earth_exit(schedule, t),
        since_calibrator_s=since_cal,
        charging=charging and roll is not None,
    )


def replan(
    schedule: Schedule,
    events: list[Any],
    now: TimeLike,
    freeze_s: float = 0.0,
    time_limit_s: float | None = None,
    repair: bool = True,
    repair_limit_s: float = REPAIR_LIMIT_S,
) -> Replanned:
    """Replan ``schedule`` from ``now`` (anything :func:`~vlbisched.core.times.utc_datetime`
    takes) plus ``freeze_s``, for ``events``: as a repair (``repair``, at most
    ``repair_limit_s`` of deterministic search) or else from scratch (``time_limit_s``).
    Returns the new schedule, its changes and log, and the method used."""
    now = utc_datetime(now, "now")
    h = schedule.horizon()
    res = schedule.resolution_s
    t_now = h.seconds_since_start(now)
    if not 0 <= t_now < h.duration_s:
        raise ScenarioError(
            f"--now {now:%Y-%m-%dT%H:%M} is outside the schedule's horizon "
            f"({h.iso(0.0)} to {h.iso(h.duration_s)})"
        )
    if not (math.isfinite(repair_limit_s) and repair_limit_s > 0):
        raise UsageError(f"repair_limit_s = {repair_limit_s!r}: give a positive number of seconds")
    t_freeze = min(h.duration_s, math.ceil((t_now + freeze_s) / res - 1e-9) * res)
    log = [f"now {h.iso(t_now)}, frozen until {h.iso(t_freeze)}"]
    for e in events:
        if not applies_to(e, schedule.spacecraft):
            log.append(f"{describe(e)}: for {e.spacecraft}, not {schedule.spacecraft}")
    events = [e for e in events if applies_to(e, schedule.spacecraft)]

    def until(e: Any) -> float:
        """When an event stops mattering: a forced desaturation at the bin it starts at."""
        if e.kind == "forced_desaturation":
            return desat_bin(h, res, e) * res
        return h.seconds_since_start(event_end(e))

    # New weights and a new orbit hold from their time on: they matter to any rest.
    after = [e for e in events if e.kind in ("weights", "new_orbit") or until(e) >= t_freeze]
    # An event over before the freeze point matters still if it stops what is committed.
    inside = [e for e in events if t_now <= until(e) < t_freeze]
    kept_now = _kept(schedule, t_freeze, t_freeze)
    _, _, stopping, settled = _interrupted(schedule, kept_now, inside, [], t_freeze)
    relevant = sorted([*after, *stopping], key=event_time)
    for e in events:
        if id(e) in settled:
            log.append(settled[id(e)])
        elif e in inside and e not in relevant:
            log.append(f"{describe(e)}: inside the frozen part and stops nothing in it")
        elif e not in relevant:
            log.append(f"{describe(e)}: before the freeze point, nothing to do")
    if not relevant:
        log.append("no event matters after the freeze point: the schedule is unchanged")
        return Replanned(schedule, [], log, "unchanged")
    first = max(
        t_freeze, math.floor(h.seconds_since_start(event_time(relevant[0])) / res + 1e-6) * res
    )
    original = schedule
    kept, schedule, _, settled = _interrupted(
        schedule, _kept(schedule, t_freeze, first), relevant, log, t_freeze
    )
    log += settled.values()
    relevant = [e for e in relevant if id(e) not in settled]
    if not relevant and schedule is original:
        log.append("no event is left to plan for: the schedule is unchanged")
        return Replanned(schedule, [], log, "unchanged")
    # Replan from the end of what is kept: the time between it and the first event is free
    # to use again, for activities the events displaced.
    t_replan = max([t_freeze, *(a.end_s for a in kept)])
    t_replan = math.ceil(t_replan / res - 1e-9) * res
    scenario = with_events(schedule.scenario, relevant)
    if t_replan >= h.duration_s - res:
        log.append("the kept activities reach the end of the horizon: nothing to replan")
        if schedule is original:
            return Replanned(schedule, [], log, "unchanged")
        new = _kept_only(schedule, scenario, kept, relevant, t_replan)
        changes = diff(original, new, relevant)
        only = "the events only cut what is kept, and it reaches the end of the horizon"
        return Replanned(new, changes, log, "unchanged", only, tuple(relevant))

    why: str | None = "not asked for (repair off)"
    if repair:
        why = _no_repair(relevant)
    if repair and why is None:
        repaired, why = _repair(schedule, original, relevant, kept, t_replan, repair_limit_s, log)
        if repaired is not None:
            _log_part(log, h, t_replan, repaired.solver, "repaired", "the day's ")
            repaired.solver = _replanned(repaired.solver, original, t_replan)
            changes = diff(original, repaired, relevant)
            return Replanned(repaired, changes, log, "repair", events=tuple(relevant))
    log.append(f"planned from scratch: {why}")
    new = _from_scratch(schedule, relevant, scenario, kept, t_replan, time_limit_s, log)
    changes = diff(original, new, relevant)
    return Replanned(new, changes, log, "from scratch", why, tuple(relevant))


def _replanned(solver: Any, old: Schedule, t_replan: float) -> Any:
    """``solver`` as a replan of ``old`` from ``t_replan`` records it, with the instants of
    the replans ``old`` went through before."""
    before = list(old.solver.earlier_replans_utc)
    if old.solver.replanned_from_utc is not None:
        before.append(old.solver.replanned_from_utc)
    instant = old.horizon().start_utc + timedelta(seconds=t_replan)
    return solver.model_copy(update={"replanned_from_utc": instant, "earlier_replans_utc": before})


def _kept(schedule: Schedule, t_freeze: float, first: float) -> list[Activity]:
    """What a replan keeps: every scan, slew and desaturation that starts before the freeze
    point or ends before ``first`` (the first event's bin), with the links, handovers and
    calibration gaps of the scans kept."""
    kept = [
        a
        for a in schedule.activities
        if a.kind in TOP and (a.start_s < t_freeze or a.end_s <= first)
    ]
    scans = [a for a in kept if a.kind == "scan"]
    kept += [
        a
        for a in schedule.activities
        if a.kind in ("link", "handover", "calibration")
        and any(s.start_s - 1e-3 <= a.start_s and a.end_s <= s.end_s + 1e-3 for s in scans)
    ]
    return kept


def _kept_only(
    schedule: Schedule, scenario: Any, kept: list[Activity], events: list[Any], t_replan: float
) -> Schedule:
    """The schedule of what is kept alone (the rest of the horizon left empty), with the
    events' blackouts and its own metrics and battery: a replan whose cut reaches the end."""
    h = schedule.horizon()
    end = max(a.end_s for a in kept) if kept else 0.0
    charges = [a for a in schedule.of_kind("charge") if a.start_s < end]
    new = copy.copy(schedule)
    new.scenario = scenario
    new.activities = sorted(
        kept + charges + _blackouts(schedule, scenario, h),
        key=lambda a: (a.start_s, KINDS.index(a.kind)),
    )
    new.solver = _replanned(schedule.solver, schedule, t_replan)
    new.state_out = _state_at(schedule, kept, h.duration_s)
    _finish(new, events)
    return new


def _interrupted(
    schedule: Schedule,
    kept: list[Activity],
    events: list[Any],
    log: list[str],
    t_freeze: float,
) -> tuple[list[Activity], Schedule, list[Any], dict[int, str]]:
    """The kept activities as the events leave them, the schedule with them, the events
    that stopped something, and the forced desaturations settled without planning (done by
    a kept one, or with no room before the horizon ends), by ``id``, each with its log line.

    A freeze keeps commands, not what an event stops: a safe mode or blackout ends the scan
    under way at its start (the bin it starts in), an outage the scan whose data flow
    through that station then. The scan keeps its data up to there, and is dropped when
    that is shorter than the minimum scan; a scan that would begin inside the event is
    dropped. A desaturation forced before ``t_freeze`` or inside a kept scan is kept
    itself, from the next bin (after a kept slew it meets), ending the scan there. A slew
    or desaturation under way cannot be cut (the attitude it would leave is not known), nor
    a scan dropped between two kept slews: that is refused, naming them."""
    h = schedule.horizon()
    res = schedule.resolution_s
    ops = schedule.scenario.craft(schedule.spacecraft).operations
    stops = []  # (from, to, station or None for everything, event)
    forced: list[tuple[Activity, Any]] = []  # desaturations kept, and their events
    settled: dict[int, str] = {}
    d_s = math.ceil(ops.desat_duration_min * 60 / res - 1e-9) * res
    for e in sorted(events, key=event_time):
        if not applies_to(e, schedule.spacecraft):
            continue
        if e.kind == "forced_desaturation":
            lo = desat_bin(h, res, e) * res
            for a in sorted(kept, key=lambda x: x.start_s):
                if a.kind == "slew" and a.start_s < lo + d_s and lo < a.end_s:
                    lo = a.end_s  # the wheels are not desaturated while turning
            done = [
                a
                for a in [*kept, *(f for f, _ in forced)]
                if a.kind == "desaturation" and a.start_s < lo + d_s and lo < a.end_s
            ]
            if done:
                settled[id(e)] = (
                    f"{describe(e)}: done by the desaturation {h.iso(done[0].start_s)} to "
                    f"{h.iso(done[0].end_s)}"
                )
            elif lo + d_s > h.duration_s:
                settled[id(e)] = f"{describe(e)}: not done, it does not fit before the horizon ends"
            elif lo < t_freeze or any(a.kind == "scan" and a.start_s <= lo < a.end_s for a in kept):
                stops.append((lo, lo + d_s, None, e))
                forced.append((Activity("desaturation", lo, lo + d_s), e))
            continue
        if e.kind in ("safe_mode", "blackout"):
            station = None
        elif e.kind == "station_outage":
            station = e.station
        else:
            continue
        lo = event_bins(h, res, e.start_utc, e.end_utc)[0] * res
        stops.append((lo, h.seconds_since_start(e.end_utc), station, e))
    if not stops:
        return kept, schedule, [], settled
    for a in kept:
        for lo, hi, station, e in stops:
            if e.kind == "forced_desaturation":
                continue  # placed off kept slews and desaturations above
            if station is None and a.kind in ("slew", "desaturation") and a.start_s < hi:
                if a.end_s > lo + 1e-3:
                    raise ScenarioError(
                        f"{describe(e)} meets the {a.kind} {h.iso(a.start_s)} to "
                        f"{h.iso(a.end_s)}, which the freeze keeps, and the attitude an "
                        "interrupted one leaves is not known: replan with a freeze point "
                        "before it (a shorter --freeze) if it has not begun, or from the "
                        "end of the event"
                    )
    out = [a for a in kept if a.kind not in ("scan", "link", "handover", "calibration")]
    used: list[Any] = []
    for scan in (a for a in kept if a.kind == "scan"):
        inside = [
            a
            for a in kept
            if a.kind in ("link", "handover", "calibration")
            and scan.start_s - 1e-3 <= a.start_s
            and a.end_s <= scan.end_s + 1e-3
        ]
        cut, why = scan.end_s, None
        for lo, hi, station, e in stops:
            for a in [scan] if station is None else [x for x in inside if x.kind == "link"]:
                if (station is None or a.station == station) and a.start_s < hi and a.end_s > lo:
                    if max(lo, a.start_s) < cut:
                        cut, why = max(lo, a.start_s), e
        if why is None:
            out += [scan, *inside]
            continue
        used += [why] if why not in used else []
        # It closes on its last data before the cut.
        data = [min(a.end_s, cut) for a in inside if a.kind == "link" and a.start_s < cut]
        end = max(data, default=scan.start_s)
        what = f"{describe(why)}: the scan {h.iso(scan.start_s)} to {h.iso(scan.end_s)}"
        if end - scan.start_s < ops.min_scan_min * 60 - 1e-3:
            log.append(f"{what} dropped (its data before the event are shorter than a scan)")
            continue
        log.append(f"{what} ends at {h.iso(end)}")
        out.append(replace(scan, end_s=end))
        out += [replace(a, end_s=min(a.end_s, end)) for a in inside if a.start_s < end - 1e-3]
    for a, e in forced:
        used += [e] if e not in used else []
        out.append(a)
        log.append(f"{describe(e)}: kept, {h.iso(a.start_s)} to {h.iso(a.end_s)}")
    if not used:
        return kept, schedule, [], settled
    out.sort(key=lambda a: (a.start_s, KINDS.index(a.kind)))
    # Between two slews there is a scan, a charge or a blackout (as the model has it).
    between = [a for a in out if a.kind == "scan"] + schedule.of_kind("charge")
    blocked = [
        (lo, hi)
        for lo, hi, station, e in stops
        if station is None and e.kind != "forced_desaturation"
    ]
    blocked += [
        (h.seconds_since_start(b.start_utc), h.seconds_since_start(b.end_utc))
        for b in ops.blackouts
    ]
    turns = [a for a in out if a.kind == "slew"]
    for s1, s2 in itertools.pairwise(turns):
        if not any(s1.end_s - 1e-3 <= a.start_s < s2.start_s for a in between) and not any(
            lo < s2.start_s and s1.end_s < hi for lo, hi in blocked
        ):
            raise ScenarioError(
                f"{', '.join(describe(e) for e in used)} leaves no scan between the kept "
                f"slews {h.iso(s1.start_s)} and {h.iso(s2.start_s)} (the one between is "
                "dropped): replan with a freeze point before the second slew (a shorter "
                "--freeze)"
            )
    ids = {id(a) for a in kept}
    cut_schedule = copy.copy(schedule)
    cut_schedule.activities = sorted(
        [a for a in schedule.activities if id(a) not in ids] + out,
        key=lambda a: (a.start_s, KINDS.index(a.kind)),
    )
    return out, cut_schedule, used, settled


def _log_part(log: list[str], h: Any, t: float, solver: Any, how: str, whose: str = "") -> None:
    # A repair's objective counts the whole day (the pinned part too); from scratch, the rest.
    log.append(
        f"{how} {h.iso(t)} to {h.iso(h.duration_s)}: {solver.status}, {whose}"
        f"objective {solver.objective:g} {solver.objective_unit} (bound {solver.bound:g})"
    )


def _no_repair(events: list[Any]) -> str | None:
    """Why the events rule out a repair, if they do."""
    if any(e.kind == "new_orbit" for e in events):
        return (
            "a new orbit: the pinned part flew the old one, and a whole-horizon model would "
            "judge it on the new geometry"
        )
    return None


def _repair(
    schedule: Schedule,
    original: Schedule,
    events: list[Any],
    kept: list[Activity],
    t_replan: float,
    limit_s: float,
    log: list[str],
) -> tuple[Schedule | None, str | None]:
    """The whole horizon planned again, every decision before ``t_replan`` pinned to the old
    plan, the old plan's rest (cut where the events break it) as the hint. None and the
    reason when no repair holds."""
    h = schedule.horizon()
    name = schedule.spacecraft
    n_fixed = round(t_replan / schedule.resolution_s)

    def hint(p: PlanProblem) -> Decisions:
        # The kept part as the events left it, then the old plan as it was: the rest of a
        # pass an event stopped is still there to take up again.
        old = decisions_of(original, p)
        if schedule is not original:
            old = as_pinned(old, decisions_of(schedule, p), n_fixed)
        return repair_hint(p, old, n_fixed)

    request = PlanRequest(
        scenario=schedule.scenario,
        source=schedule.source,
        start_utc=h.start_utc,
        days=schedule.days,
        spacecraft=(name,),
        states={name: schedule.state_in},
        events=tuple(events),
        time_limit_s=limit_s,
        used_scan_s={},
        validate=False,
        power_cost=False,
        hints={name: hint},
        fixed_s=t_replan,
    )
    planned = plan_horizon(request)
    result = planned.result
    if not result.feasible:
        return None, (
            f"the repair found no plan ({result.status}): the pinned part and the events "
            "leave no feasible rest within its limit"
        )
    new = planned.schedules[0]
    # The pinned bins give the same activities; checked, as the kept part must not move.
    # A charge under way at the replan instant is the old one up to it, and may end
    # elsewhere.
    pinned = [
        a for a in new.activities if a.kind not in ("blackout", "charge") and a.start_s < t_replan
    ]
    if sorted(map(_ident, pinned), key=repr) != sorted(map(_ident, kept), key=repr):
        return None, "the repair changed an activity before the replan instant"

    def charged(s: Schedule) -> list[tuple[Any, ...]]:
        return sorted(
            (a.roll_deg, a.source, a.start_s, min(a.end_s, t_replan))
            for a in s.of_kind("charge")
            if a.start_s < t_replan
        )

    if charged(new) != charged(schedule):
        return None, "the repair changed a charge before the replan instant"
    log += planned.event_log
    rest = [
        a
        for a in new.activities
        if a.kind != "blackout" and (a.start_s >= t_replan or a.kind == "charge")
    ]
    new.activities = sorted(
        kept + rest + [a for a in new.activities if a.kind == "blackout"],
        key=lambda a: (a.start_s, KINDS.index(a.kind)),
    )
    new.state_in = schedule.state_in
    new.geometry_valid_from_s = schedule.geometry_valid_from_s
    return new, None


def _from_scratch(
    schedule: Schedule,
    relevant: list[Any],
    scenario: Any,
    kept: list[Activity],
    t_replan: float,
    time_limit_s: float | None,
    log: list[str],
) -> Schedule:
    """The rest planned on its own horizon from ``t_replan``, the state carried in."""
    h = schedule.horizon()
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
    _log_part(log, h, t_replan, part.solver, "replanned")

    shifted = [
        replace(a, start_s=a.start_s + t_replan, end_s=a.end_s + t_replan)
        for a in part.activities
        if a.kind != "blackout"
    ]
    # A charge under way at the replan instant is carried on: the old one up to it, joined
    # to the rest's opening charge (or ended by the rest's opening turn back).
    if state.charging:
        under_way = [
            a for a in schedule.of_kind("charge") if a.start_s < t_replan - 1e-3 <= a.end_s
        ]
        if under_way:
            old = under_way[0]
            opening = [
                i
                for i, a in enumerate(shifted)
                if a.kind == "charge" and abs(a.start_s - t_replan) < 1e-3
            ]
            if opening:
                shifted[opening[0]] = replace(shifted[opening[0]], start_s=old.start_s)
            else:
                shifted.append(replace(old, end_s=t_replan))
    # Charges flown before it stay, as the turns that frame them do.
    flown = [a for a in schedule.of_kind("charge") if a.end_s < t_replan - 1e-3]
    merged = kept + flown + shifted + _blackouts(schedule, scenario, h)
    merged.sort(key=lambda a: (a.start_s, KINDS.index(a.kind)))
    new = Schedule(
        scenario=scenario,
        spacecraft=schedule.spacecraft,
        source=schedule.source,
        start_utc=schedule.start_utc,
        days=schedule.days,
        resolution_s=schedule.resolution_s,
        activities=merged,
        solver=_replanned(part.solver, schedule, t_replan),
        metrics={},
        state_in=schedule.state_in,
        state_out=part.state_out,
        explanation=part.explanation,
        geometry_valid_from_s=t_replan
        if any(e.kind == "new_orbit" for e in relevant)
        else (schedule.geometry_valid_from_s),
    )
    _finish(new, relevant)
    return new


def decisions_of(schedule: Schedule, p: PlanProblem) -> Decisions:
    """A schedule's activities as per-bin decisions in ``p``'s bins, roll states and
    stations (the inverse of :func:`~vlbisched.schedules.schedule.from_plan`)."""
    nb, res = p.n_bins, p.resolution_s
    scan = np.zeros(nb, bool)
    slew = np.zeros(nb, bool)
    desat = np.zeros(nb, bool)
    station = np.full(nb, -1, dtype=np.int64)
    scan_roll = np.full(nb, -1, dtype=np.int64)
    after_slew: dict[int, int] = {}  # first bin after a slew -> the roll it reaches

    def span(a: Activity) -> slice:
        return slice(max(0, round(a.start_s / res)), min(nb, round(a.end_s / res)))

    # A charge names the attitude it turns from; in a problem with charge states it holds
    # the charge state of that attitude (without them, the attitude itself).
    charge_of = {h: i for i, h in enumerate(p.charge_home) if h >= 0}

    def at_sun(roll_deg: float, source: str | None) -> int:
        home = p.roll_index(roll_deg, source)
        return charge_of.get(home, home)

    charge = np.full(nb, -1, dtype=np.int64)
    first = p.initial_state()  # the attitude state held before anything happens
    for a in sorted(schedule.activities, key=lambda x: x.start_s):
        if a.kind == "scan" and a.roll_deg is not None:
            scan[span(a)] = True
            scan_roll[span(a)] = p.roll_index(a.roll_deg, a.source)
            first = int(scan_roll[span(a)][0]) if first is None else first
        elif a.kind == "link" and a.station is not None:
            station[span(a)] = p.station_index(a.station)
        elif a.kind == "desaturation":
            desat[span(a)] = True
        elif a.kind == "charge" and a.roll_deg is not None:
            charge[span(a)] = at_sun(a.roll_deg, a.source)
        elif a.kind == "slew":
            slew[span(a)] = True
            if a.roll_deg is not None:
                to_sun = a.label == "to sun-pointing"
                reach = at_sun if to_sun else p.roll_index
                after_slew[span(a).stop] = reach(a.roll_deg, a.source)
            if first is None and a.from_roll_deg is not None:
                first = p.roll_index(a.from_roll_deg, a.from_source)
    roll = np.full(nb, -1, dtype=np.int64)
    held = first if first is not None else 0
    for b in range(nb):
        held = after_slew.get(b, held)
        if scan_roll[b] >= 0:
            held = int(scan_roll[b])
        if not slew[b]:
            roll[b] = charge[b] if charge[b] >= 0 else held
    return Decisions(roll=roll, scan=scan, station=station, desat=desat, slew=slew)


def repair_hint(p: PlanProblem, old: Decisions, fixed: int) -> Decisions:
    """The old plan made to fit the events after bin ``fixed``: each scan cut to the runs of
    bins it may still take data in (shorter than the minimum scan: dropped), desaturations
    moved off blocked bins and onto forced ones, charges (with their turns out and back)
    kept where the events leave their turns free, and the slews laid again just before the
    scans that need them (a scan with no room for its slew dropped). What is before
    ``fixed`` is as it was. CP-SAT checks the result; it is a start, not a promise."""
    nb = p.n_bins
    scan, station = old.scan.copy(), old.station.copy()
    desat = old.desat.copy()
    d = p.desat_bins
    periods = _charge_periods(p, old)
    turns = np.zeros(nb, bool)
    for out, a, b, back, *_ in periods:
        turns[out:a] = turns[b:back] = True
    for a, b in runs(old.desat):
        if a < fixed or not p.blocked[a:b].any():
            continue
        # Moved to the latest free slot before (the spacing then holds), else the first after.
        desat[a:b] = False
        taken = scan | desat | p.blocked | turns
        slots = [x for x in range(fixed, nb - d + 1) if not taken[x : x + d].any()]
        early = [x for x in slots if x <= a]
        late = [x for x in slots if x > a]
        if early or late:
            x = early[-1] if early else late[0]
            desat[x : x + d] = True
    for b in p.forced_desat_bins:
        if b >= fixed and not desat[b]:
            desat[b : b + p.desat_bins] = True
    at_sun, charge_slew, returns = _keep_charges(p, periods, desat, fixed)
    reached = dict(returns)  # the bin after each turn back: the attitude it reaches
    charging = (at_sun >= 0) | charge_slew
    rolls = np.where(old.roll >= 0, old.roll, 0)
    ok = np.zeros(nb, bool)
    for b in range(fixed, nb):
        r, s = int(rolls[b]), int(station[b])
        if scan[b] and p.scan_ok[r, b] and not (p.blocked | desat | charging)[b]:
            ok[b] = s < 0 or bool(p.link_ok[r, s, b])
    ok[:fixed] = scan[:fixed]
    keep = np.zeros(nb, bool)
    for a, b in runs(scan):
        if b <= fixed:
            keep[a:b] = True
            continue
        for c, d in runs(ok[a:b]):
            c, d = a + c, a + d
            data = np.flatnonzero(station[c:d] >= 0)
            if not data.size:
                continue
            c, d = c + int(data[0]), c + int(data[-1]) + 1  # a scan starts and ends on data
            if d - c >= p.min_scan_bins or c < fixed:
                keep[c:d] = True
    scan = keep
    station = np.where(scan, station, -1)
    # Slews again from the pinned roll: one ending just before each scan in another roll
    # (the scan starts later where the slew has no room before it).
    slew = old.slew.copy()
    slew[fixed:] = charge_slew[fixed:]
    after = [int(r) for r in old.roll[max(fixed - 1, 0) :] if r >= 0]  # the pinned roll first
    start_roll = after[0] if after else 0
    held = start_roll
    for a, b in runs(scan):
        while returns and returns[0][0] <= a:
            held = returns.pop(0)[1]  # back from a charge
        if b <= fixed or int(rolls[a]) == held:
            held = int(rolls[a]) if b > fixed else held
            continue
        first = next(
            (
                c
                for c in range(a, b - p.min_scan_bins + 1)
                if c - p.slew_bins >= fixed
                and station[c] >= 0
                and not (desat | p.blocked | charging)[c - p.slew_bins : c].any()
                and not scan[c - p.slew_bins : a].any()
            ),
            None,
        )
        if first is None:
            scan[a:b] = False
            station[a:b] = -1
            continue
        scan[a:first] = False
        station[a:first] = -1
        slew[first - p.slew_bins : first] = True
        held = int(rolls[a])
    _extend_scans(p, scan, station, rolls, desat | slew | charging, fixed)
    roll = old.roll.copy()
    held = start_roll
    for b in range(fixed, nb):
        held = reached.get(b, held)
        if slew[b]:
            roll[b] = -1
            continue
        if at_sun[b] >= 0:
            roll[b] = at_sun[b]
            held = p.charge_home[int(at_sun[b])]  # unless a turn back says otherwise
            continue
        if scan[b]:
            held = int(rolls[b])  # after a slew, the roll of the scan it was laid for
        roll[b] = held
    return Decisions(roll=roll, scan=scan, station=station, desat=desat, slew=slew)


def _charge_periods(p: PlanProblem, plan: Decisions) -> list[tuple[int, int, int, int, int, int]]:
    """A plan's charges: (turn out starts, at the Sun from, to, turn back ends, charge
    state, state the turn back reaches) for each run of bins in a charge state, its turns
    the slews on either side."""
    if not p.charge_home:
        return []
    charging = np.array([r >= 0 and p.is_charge(int(r)) for r in plan.roll], bool)
    out = []
    for a, b in runs(charging):
        lo, hi = a, b
        while lo > 0 and plan.slew[lo - 1]:
            lo -= 1
        while hi < p.n_bins and plan.slew[hi]:
            hi += 1
        c = int(plan.roll[a])
        reach = int(plan.roll[hi]) if hi < p.n_bins and plan.roll[hi] >= 0 else p.charge_home[c]
        out.append((lo, a, b, hi, c, reach))
    return out


def _keep_charges(
    p: PlanProblem,
    periods: list[tuple[int, int, int, int, int, int]],
    desat: np.ndarray,
    fixed: int,
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """The old plan's charges after bin ``fixed`` where their turns are still free of
    blackouts and desaturations (a desaturation may go on at the Sun, not while turning).
    A charge that has not begun by ``fixed`` is dropped where a turn is not free; one under
    way turns back at the latest free slot before its old turn back, else the first after.
    Returns the charge state per bin (-1 elsewhere), the turns' bins, and (bin after the
    turn back, attitude reached) per charge."""
    nb = p.n_bins
    at_sun = np.full(nb, -1, dtype=np.int64)
    turns = np.zeros(nb, bool)
    returns: list[tuple[int, int]] = []
    hard = p.blocked | desat

    def free(lo: int, hi: int) -> bool:
        return not hard[max(lo, fixed) : hi].any()

    for out, a, b, back, c, reach in periods:
        if back <= fixed:
            continue
        if free(out, a) and free(b, back):
            turn_back = b
        elif out >= fixed:
            continue  # not begun: the attitude stays home
        else:
            t = back - b
            lo = max(a, fixed)
            slots = [x for x in range(lo, nb - t) if free(x, x + t)]
            early = [x for x in slots if x <= b]
            late = [x for x in slots if x > b]
            if not (early or late):
                turn_back = b  # no room: as it was, for CP-SAT to judge
            else:
                turn_back = early[-1] if early else late[0]
        t = back - b
        turns[out:a] = True
        at_sun[a:turn_back] = c
        turns[turn_back : turn_back + t] = True
        returns.append((turn_back + t, reach))
    return at_sun, turns, sorted(returns)


def _extend_scans(
    p: PlanProblem,
    scan: np.ndarray,
    station: np.ndarray,
    rolls: np.ndarray,
    busy: np.ndarray,
    fixed: int,
) -> None:
    """Lengthen the rest's scans, in place, into the budget the events freed: bin by bin on
    the same station and roll, up to the maximum scan, never into a slew, desaturation or
    blackout, never joining another scan, and backwards only where no slew leads in."""
    nb = p.n_bins
    used = {int(d): int(scan[p.day == d].sum()) for d in np.unique(p.day).tolist()}

    def free(b: int, r: int, s: int) -> bool:
        if not fixed < b < nb or scan[b] or busy[b] or p.blocked[b]:
            return False
        day = int(p.day[b])
        return bool(p.link_ok[r, s, b]) and used[day] < p.budget_for(day)

    for a, b in runs(scan):
        if b <= fixed + 1:
            continue
        r = int(rolls[a])
        while b - a < p.max_scan_bins and free(b, r, int(station[b - 1])):
            if b + 1 < nb and scan[b + 1]:
                break  # one bin apart from the next scan, or the two would be one
            scan[b], station[b], rolls[b] = True, station[b - 1], r
            used[int(p.day[b])] += 1
            b += 1
        while (
            a > fixed + 1
            and b - a < p.max_scan_bins
            and not busy[a - 1]
            and free(a - 1, r, int(station[a]))
            and not scan[a - 2]
        ):
            a -= 1
            scan[a], station[a], rolls[a] = True, station[a + 1], r
            used[int(p.day[a])] += 1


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
    return blackout_activities(scenario.craft(schedule.spacecraft).operations.blackouts, h)


def _timelines(s: Schedule) -> list[Any]:
    """The timeline of each of a schedule's sources over its horizon, on its scenario."""
    start = parse_iso_utc(s.start_utc)
    craft = s.scenario.craft(s.spacecraft)
    return [
        compute_timeline(s.scenario, s.scenario.source(n), start, s.days, spacecraft=craft)
        for n in s.sources
    ]


def _finish(new: Schedule, events: list[Any]) -> None:
    """Metrics and the battery curve of the merged schedule, over its whole horizon."""
    craft = new.scenario.craft(new.spacecraft)
    tls = _timelines(new)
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


def _telescopes_seen(s: Schedule) -> dict[tuple[str, str], np.ndarray] | None:
    """Per (source, telescope observing at the plan's frequency): the bins where the
    telescope sees the source (before any event); None where the plan's geometry can no
    longer be computed (its orbit product gone)."""
    try:
        p = build_problem(_timelines(s), state=s.state_in)
    except OrbitDataError:
        return None
    out: dict[tuple[str, str], np.ndarray] = {}
    for k, name in enumerate(p.telescopes):
        key = (p.sources[int(np.asarray(p.row_source)[k])], name)
        out[key] = out.get(key, np.zeros(p.n_bins, bool)) | p.visible[k]
    return out


def diff(old: Schedule, new: Schedule, events: list[Any]) -> list[Change]:
    """What changed, and which events explain it: after the freeze point, and before it
    what an event stopped (a charge under way at the freeze point may end elsewhere: a
    change too). A change's reasons are the events that met the old plan and overlap the
    activity's old span (its new one, if added)."""

    def acts(s: Schedule) -> list[Activity]:
        return [a for a in s.activities if a.kind != "blackout"]

    olds, news = acts(old), acts(new)

    def ident(a: Activity) -> tuple[Any, ...]:
        return (*_key(a), a.start_s, a.end_s)  # a change of source is a change

    same = {ident(a) for a in olds} & {ident(a) for a in news}

    gone = [a for a in olds if ident(a) not in same]
    fresh = [a for a in news if ident(a) not in same]
    h = old.horizon()

    def span(e: Any) -> tuple[float, float]:
        return h.seconds_since_start(event_time(e)), h.seconds_since_start(event_end(e))

    optical = {st.name for st in old.scenario.optical_stations}
    seen = (
        _telescopes_seen(old)
        if any(e.kind == "station_outage" and e.station not in optical for e in events)
        else {}
    )
    res = old.resolution_s

    def touched(e: Any) -> bool:
        """Whether the event met the old plan: one of its spacecraft's; an outage of a
        downlink station only where the old plan linked through it, of a telescope only
        in a bin the outage masks where the old plan scanned a source the telescope saw
        (any scan, where that geometry cannot be computed again)."""
        if not applies_to(e, old.spacecraft):
            return False
        if e.kind != "station_outage":
            return True
        lo, hi = span(e)
        scans = old.of_kind("scan")
        if e.station in optical:
            links = [a for a in olds if e.station in (a.station, a.from_station)]
            return any(a.start_s < hi and lo < a.end_s for a in links)
        if seen is None:
            return any(a.start_s < hi and lo < a.end_s for a in scans)
        # The bins the outage masks (as apply_events does), within each scan.
        first, last = event_bins(h, res, e.start_utc, e.end_utc)
        for a in scans:
            on = seen.get((a.source or old.sources[0], e.station))
            a0, a1 = max(first, round(a.start_s / res)), min(last, round(a.end_s / res))
            if on is not None and on[a0:a1].any():
                return True
        return False

    causes = [e for e in events if touched(e)]

    def reason(a: Activity) -> str:
        hits = [describe(e) for e in causes if span(e)[0] < a.end_s and span(e)[1] >= a.start_s]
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
