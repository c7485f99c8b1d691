"""The independent validator: re-checks a schedule from geometry, second by second.

It shares no margin or constraint code with the planner: the geometry comes from
:mod:`vlbisched.schedules.independent` (Skyfield's own Sun, Moon and station objects, its
own TRIAD), not from the planner's windows, bins or constraint functions, and every
operations rule is written again here from the scenario's numbers. What steers a check
(the roll states, the blackouts, the resolution, the state carried in) is read from the
schedule's embedded scenario and checked against it, never trusted from a field that could
switch the check off.

Each violation names its rule family (:data:`RULES`). The attitude-free geometry of a
(scenario, horizon) is computed once at 1 s (:func:`schedule_sky`) and reused by every
check of every schedule that shares it; pass ``sky=`` to reuse one explicitly.
"""

from __future__ import annotations

import itertools
import math
from collections import OrderedDict
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

from vlbisched.core.geometry import Geometry
from vlbisched.errors import OrbitDataError, ScenarioError
from vlbisched.schedules.files import PlanManifest
from vlbisched.schedules.independent import SkyGrid, attitude, check_times, sky_grid
from vlbisched.schedules.independent import spacecraft_rules as window_rules
from vlbisched.schedules.schedule import Activity, Schedule, load_plan

__all__ = ["RULES", "Violation", "schedule_sky", "validate", "validate_path", "validate_plan"]

STEP_S = 1.0
EPS_S = 1e-3  # tolerance on activity boundaries (schedule times are stored to the ms)
ROLL_TOLERANCE_DEG = 1e-6
#: the Earth's exit from the antenna's cone, planner and validator each find to under 1 s
THERMAL_EDGE_S = 1.0
SOC_TOLERANCE_WH = 0.01
DATA_TOLERANCE_H = 1e-6

#: every rule family a violation can name
RULES = {
    "spacecraft": "the schedule's spacecraft is in its embedded scenario",
    "steering": "resolution_s, geometry_valid_from_utc and state_in agree with the scenario",
    "horizon": "every activity lies inside the horizon, its end after its start",
    "source": "every scan, link and slew names one of the schedule's sources",
    "roll": "scans, links and slews use the scenario's roll states only",
    "geometry": "every spacecraft rule holds every second of every scan, at its roll",
    "link": "data needs a link: links inside scans, one at a time, stations that see it",
    "handover": "a change of station waits handover_gap_s, inside the scan",
    "overlap": "no two of scan, slew and desaturation at once",
    "blackout": "nothing but the bus inside the embedded scenario's blackouts",
    "slew": "roll changes by a slew between two different states, long enough",
    "thermal": "no scan within thermal_recovery_min of the Earth leaving the antenna cone",
    "desat": "a desaturation of desat_duration_min at least every desat_max_interval_h",
    "scan_length": "scans last between min_scan_min and max_scan_min",
    "budget": "at most daily_budget_h of scans per UTC calendar day",
    "power": "the battery stays at or above min_soc",
    "plan": "the plan folder lists the spacecraft it holds",
    "space_space": "the manifest's space-space figures match the schedules",
}


@dataclass(frozen=True)
class Violation:
    rule: str
    t_s: float
    message: str


def _seconds(a: Activity) -> np.ndarray:
    """Sample times of an activity at 1 s: its start, every second, and its last instant."""
    t = np.arange(a.start_s, a.end_s, STEP_S)
    if a.end_s - a.start_s > EPS_S:
        t = np.append(t, a.end_s - EPS_S)
    return t


def _lookback_s(schedule: Schedule) -> float:
    craft = schedule.scenario.craft(schedule.spacecraft)
    return craft.operations.thermal_recovery_min * 60.0


def schedule_sky(schedule: Schedule) -> SkyGrid:
    """The schedule's attitude-free geometry at 1 s, from the thermal guard time before its
    start (the Earth exits carried in) to its end; cached (see :func:`sky_grid`)."""
    sc = schedule.scenario
    h = schedule.horizon()
    lo = -math.ceil(_lookback_s(schedule) / STEP_S) * STEP_S
    try:
        return sky_grid(sc, schedule.spacecraft, h.start_utc, lo, h.duration_s, STEP_S)
    except OrbitDataError:
        # An orbit table that starts with the horizon: no history before it.
        return sky_grid(sc, schedule.spacecraft, h.start_utc, 0.0, h.duration_s, STEP_S)


def _in_states(roll: float, states: list[float]) -> bool:
    return any(abs((roll - r + 180.0) % 360.0 - 180.0) <= ROLL_TOLERANCE_DEG for r in states)


def _same_roll(a: float, b: float) -> bool:
    return abs((a - b + 180.0) % 360.0 - 180.0) <= ROLL_TOLERANCE_DEG


def _eigen_angle_deg(frm: Any, a: float, to: Any, b: float, axis: Any) -> float:
    """The single-axis rotation angle between pointing at source ``frm`` at roll ``a`` and
    at source ``to`` at roll ``b``."""
    m0 = attitude(frm.ra_deg, frm.dec_deg, [a], axis)[0]
    m1 = attitude(to.ra_deg, to.dec_deg, [b], axis)[0]
    rel = m1 @ m0.T
    return float(np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))))


#: array power at 1 s per roll state, by what it depends on (the last few)
_GENERATION: OrderedDict[tuple[Any, ...], dict[tuple[str, float], np.ndarray]] = OrderedDict()


def _soc(
    schedule: Schedule, start: tuple[str, float] | None, states: list[tuple[str, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """The battery over the schedule, integrated at 1 s from the activities; the array's
    output per roll state is kept for the next schedule of the same orbit, panel and
    horizon."""
    from vlbisched.core.power import generation_w, integrate_soc, load_w, roll_at, source_at

    sc = schedule.scenario
    craft = sc.craft(schedule.spacecraft)
    assert craft.power is not None
    h = schedule.horizon()
    t = np.arange(0.0, h.duration_s, STEP_S)
    key = (
        craft.orbit.model_dump_json(),
        craft.solar_panel.model_dump_json(),
        craft.attitude.reference_axis,
        sc.mission.earth.model_dump_json(),
        schedule.source,
        h.start_utc,
        h.duration_s,
    )
    gens = _GENERATION.get(key)
    if gens is None or not set(states) <= set(gens):
        snaps = {n: Geometry(sc, sc.source(n), h, craft).at(t) for n in schedule.sources}
        gens = {(n, r): generation_w(snaps[n], r, craft.solar_panel) for n, r in states}
        _GENERATION[key] = gens
        while len(_GENERATION) > 2:
            _GENERATION.popitem(last=False)
    roll = roll_at(t, schedule.activities, start[1] if start else None)
    on = source_at(t, schedule.activities, start[0] if start else schedule.sources[0])
    gen = np.full(t.shape, np.inf)
    for n, r in states:
        held = np.isclose(roll, r) & (on == n)
        gen[held] = gens[(n, r)][held]
    slewing = ~np.isfinite(gen)
    if slewing.any():  # while slewing (or at a roll of no state), the worse of the states
        gen[slewing] = np.min([gens[r][slewing] for r in states], axis=0)
    use = load_w(craft.power.loads, t, schedule.activities)
    soc = integrate_soc(gen, use, STEP_S, craft.power.battery, schedule.state_in.soc_wh)
    return np.append(t, h.duration_s), soc


def validate(schedule: Schedule, sky: SkyGrid | None = None) -> list[Violation]:
    """Every violation of ``schedule``, earliest first; ``[]`` when it obeys every rule.

    ``sky``: the attitude-free geometry to check against (:func:`schedule_sky` by default).
    """
    sc = schedule.scenario
    craft = next((c for c in sc.spacecraft if c.name == schedule.spacecraft), None)
    if craft is None:
        return [Violation("spacecraft", 0.0, f"unknown spacecraft {schedule.spacecraft!r}")]
    if not (math.isfinite(schedule.days) and schedule.days > 0):
        return [Violation("horizon", 0.0, f"days = {schedule.days!r}: not a positive number")]
    ops = craft.operations
    horizon = schedule.horizon()
    duration = horizon.duration_s
    try:
        sources = {n: sc.source(n) for n in schedule.sources}
    except ScenarioError as exc:
        return [Violation("source", 0.0, f"{exc} (the schedule's source field)")]
    primary = schedule.sources[0]
    rolls_of = {
        n: [float(r) for r in craft.attitude_for(x).roll_states_deg] for n, x in sources.items()
    }

    def src_of(a: Activity | None, name: str | None = None) -> str:
        """The source an activity points at (a known one: the rest is reported)."""
        key = name if a is None else a.source
        return key if key in sources else primary

    rules = window_rules(sc, craft.name)
    # Only scans (and the links and guard times they bring) are checked against geometry: a
    # schedule without scans needs no sky.
    needs_sky = bool(schedule.of_kind("scan"))
    grid = sky if sky is not None or not needs_sky else schedule_sky(schedule)
    if grid is not None and not grid.covers(0.0, duration):
        raise ValueError("sky does not cover the schedule's horizon; use schedule_sky(schedule)")
    epoch = horizon.start_utc

    def rules_at(t: np.ndarray, roll: float, src: str) -> dict[str, np.ndarray]:
        assert grid is not None
        return check_times(sc, craft.name, src, epoch, t, roll, sky=grid.at(t), ground=False)

    def holds(t: np.ndarray, roll: float, src: str) -> dict[str, np.ndarray]:
        """Every rule at ``t``: the grid's epochs and the others apart (no copies)."""
        assert grid is not None
        on = grid.on_grid(t)
        if on.all() or not on.any():
            return rules_at(t, roll, src)
        a, b = rules_at(t[on], roll, src), rules_at(t[~on], roll, src)
        out = {}
        for name, held in a.items():
            both = np.empty(t.shape, dtype=bool)
            both[on], both[~on] = held, b[name]
            out[name] = both
        return out

    out: list[Violation] = []

    def report(rule: str, t: float, message: str) -> None:
        out.append(Violation(rule, t, message))

    scans = sorted(schedule.of_kind("scan"), key=lambda a: a.start_s)
    links = sorted(schedule.of_kind("link"), key=lambda a: a.start_s)
    slews = sorted(schedule.of_kind("slew"), key=lambda a: a.start_s)
    desats = schedule.of_kind("desaturation")
    handovers = schedule.of_kind("handover")
    scenario_blackouts = [
        (horizon.seconds_since_start(b.start_utc), horizon.seconds_since_start(b.end_utc), b.label)
        for b in ops.blackouts
    ]

    # --- fields that steer checks, against the scenario and their ranges ----------------
    res = sc.planner.resolution_s
    if not abs(schedule.resolution_s - res) <= 1e-9:
        report(
            "steering",
            0.0,
            f"resolution_s = {schedule.resolution_s:g} but the scenario plans at "
            f"planner.resolution_s = {res:g}",
        )
    since = schedule.geometry_valid_from_s
    replanned = schedule.solver.replanned_from_utc
    if replanned is None:
        if abs(since) > EPS_S:
            report(
                "steering",
                0.0,
                f"geometry_valid_from_utc is {horizon.iso_ms(since)}, not the start; only a "
                "replan with a new orbit may move it (to the replan instant)",
            )
            since = 0.0
    else:
        t_replan = horizon.seconds_since_start(replanned)
        if not -EPS_S <= t_replan <= duration + EPS_S:
            report("steering", 0.0, "solver.replanned_from_utc lies outside the horizon")
            since = 0.0
        elif not -EPS_S <= since <= t_replan + EPS_S:
            report(
                "steering",
                0.0,
                f"geometry_valid_from_utc {horizon.iso_ms(since)} is not between the start and "
                f"the replan instant {horizon.iso_ms(t_replan)}",
            )
            since = 0.0
    gap = ops.desat_max_interval_h * 3600
    state = schedule.state_in
    since_desat = state.since_desat_s
    if not (math.isfinite(since_desat) and 0.0 <= since_desat <= gap + EPS_S):
        report(
            "steering",
            0.0,
            f"state_in.since_desat_s = {since_desat:g} is outside [0, {gap:g}] s "
            f"(desat_max_interval_h = {ops.desat_max_interval_h:g})",
        )
        since_desat = gap  # the worst the scenario allows
    start_roll = state.roll_deg
    start_src = src_of(None, state.source)
    if state.source is not None and state.source not in sources:
        report("steering", 0.0, f"state_in.source = {state.source!r} is not a schedule source")
    if start_roll is not None and not _in_states(start_roll, rolls_of[start_src]):
        report(
            "steering",
            0.0,
            f"state_in.roll_deg = {start_roll:g} is not one of the scenario's roll states "
            f"{rolls_of[start_src]}",
        )
        start_roll = None
    start_state = (start_src, start_roll) if start_roll is not None else None
    optical = {o.name for o in sc.optical_stations}
    if state.link_station is not None and state.link_station not in optical:
        report(
            "steering",
            0.0,
            f"state_in.link_station = {state.link_station!r} is not an optical station of the "
            "scenario",
        )
    if craft.power is not None and state.soc_wh is not None:
        bat = craft.power.battery
        if not (
            math.isfinite(state.soc_wh)
            and bat.min_soc * bat.capacity_wh - SOC_TOLERANCE_WH
            <= state.soc_wh
            <= bat.capacity_wh + SOC_TOLERANCE_WH
        ):
            report(
                "steering",
                0.0,
                f"state_in.soc_wh = {state.soc_wh:g} is outside the battery's "
                f"[{bat.min_soc * bat.capacity_wh:g}, {bat.capacity_wh:g}] Wh",
            )

    # --- horizon, source, roll ------------------------------------------------------------
    for a in schedule.activities:
        if not (
            math.isfinite(a.start_s)
            and math.isfinite(a.end_s)
            and -EPS_S <= a.start_s <= a.end_s <= duration + EPS_S
        ):
            report("horizon", a.start_s, f"{a.kind} lies outside the schedule's horizon")
    several = len(sources) > 1
    for a in [*scans, *links]:
        if a.source not in sources:
            report(
                "source",
                a.start_s,
                f"{a.kind} observes {a.source!r}, the schedule observes {schedule.source!r}",
            )
    for a in slews:
        for name in ("source", "from_source"):
            value = getattr(a, name)
            if (value is not None or several) and value not in sources:
                report("source", a.start_s, f"slew {name} = {value!r} is not a schedule source")
    for a in [*scans, *slews]:
        for name, src in (("roll_deg", a.source), ("from_roll_deg", a.from_source)):
            value = getattr(a, name)
            allowed = rolls_of[src_of(None, src)]
            if value is not None and not _in_states(value, allowed):
                report(
                    "roll",
                    a.start_s,
                    f"{a.kind} {name} = {value:g} is not one of the scenario's roll states "
                    f"{allowed}",
                )

    # --- every scan second against every spacecraft rule, at the scan's roll, and every
    # link second against its station, evaluated once per scan ---------------------------
    def host_of(lk: Activity) -> Activity | None:
        return next(
            (s for s in scans if s.start_s - EPS_S <= lk.start_s and lk.end_s <= s.end_s + EPS_S),
            None,
        )

    hosts = {id(lk): host_of(lk) for lk in links}
    ends = [a.end_s - EPS_S for a in [*scans, *links] if a.end_s - a.start_s > EPS_S]
    if ends and grid is not None:
        grid.prefetch(ends)
    link_ok: dict[int, np.ndarray] = {}
    for s in scans:
        if s.roll_deg is None:
            report("roll", s.start_s, "scan without a roll_deg")
            continue
        t = _seconds(s)
        if t.size == 0 or s.start_s < since - EPS_S:
            continue
        hosted = [
            lk
            for lk in links
            if hosts[id(lk)] is s and lk.station in optical and lk.start_s >= since - EPS_S
        ]
        samples = {id(lk): _seconds(lk) for lk in hosted}
        t_all = np.unique(np.concatenate([t, *samples.values()]))
        ok = holds(t_all, float(s.roll_deg), src_of(s))
        mine = np.searchsorted(t_all, t)
        for name in rules:
            bad = np.flatnonzero(~ok[name][mine])
            if bad.size:
                report(
                    "geometry",
                    float(t[bad[0]]),
                    f"{name} fails for {bad.size} s of the scan at roll {s.roll_deg:g} deg",
                )
        for lk in hosted:
            at = np.searchsorted(t_all, samples[id(lk)])
            link_ok[id(lk)] = samples[id(lk)][~ok[f"downlink:{lk.station}"][at]]
        length = s.duration_s
        if length < ops.min_scan_min * 60 - EPS_S:
            report(
                "scan_length",
                s.start_s,
                f"scan of {length / 60:.1f} min is shorter than "
                f"min_scan_min = {ops.min_scan_min:g}",
            )
        if length > ops.max_scan_min * 60 + EPS_S:
            report(
                "scan_length",
                s.start_s,
                f"scan of {length / 60:.1f} min is longer than max_scan_min = {ops.max_scan_min:g}",
            )
    for a, b in itertools.pairwise(scans):
        if b.start_s < a.end_s - EPS_S:
            report("overlap", b.start_s, "two scans at once")
        elif b.start_s <= a.end_s + EPS_S and a.duration_s + b.duration_s > (
            ops.max_scan_min * 60 + EPS_S
        ):
            report(
                "scan_length",
                b.start_s,
                f"back-to-back scans make one of {(a.duration_s + b.duration_s) / 60:.1f} min; "
                f"max_scan_min = {ops.max_scan_min:g}",
            )

    # --- thermal recovery: the Earth out of the antenna's cone for the guard time before,
    # before the horizon too (recomputed here, not carried in a state field) --------------
    if ops.thermal_recovery_min > 0 and craft.antenna.earth is not None:
        guard = ops.thermal_recovery_min * 60
        for s in scans:
            if s.start_s < since - EPS_S:
                continue
            lo = s.start_s - guard + THERMAL_EDGE_S
            tg = np.arange(math.ceil(lo / STEP_S) * STEP_S, s.start_s, STEP_S)
            # An orbit table that starts with the horizon carries no history (the planner
            # has none either): the guard is checked from the start.
            tg = tg[tg >= (grid.lo_s if grid is not None else 0.0) - EPS_S]
            if not tg.size:
                continue
            earth_in = ~holds(tg, 0.0, src_of(s))["antenna_earth"]
            if earth_in.any():
                last = float(tg[np.flatnonzero(earth_in)[-1]])
                where = " (before the horizon)" if last < 0 else ""
                report(
                    "thermal",
                    s.start_s,
                    f"the Earth was in the antenna's cone {s.start_s - last:.0f} s before the "
                    f"scan{where}; thermal_recovery_min = {ops.thermal_recovery_min:g}",
                )

    # --- links: data needs one; inside a scan, at its roll, one at a time ---------------
    if scans and not links:
        report(
            "link",
            scans[0].start_s,
            f"{len(scans)} scans and no link: data needs the real-time downlink",
        )
    claimed = schedule.metrics.get("data_hours")
    carried = sum(lk.duration_s for lk in links) / 3600
    if isinstance(claimed, int | float) and abs(float(claimed) - carried) > DATA_TOLERANCE_H:
        report(
            "link",
            0.0,
            f"metrics count {float(claimed):.4f} h of data, the links carry {carried:.4f} h",
        )
    for la, lb in itertools.pairwise(links):
        if lb.start_s < la.end_s - EPS_S:
            what = "duplicates" if la.start_s == lb.start_s and la.end_s == lb.end_s else "overlaps"
            report(
                "link",
                lb.start_s,
                f"link via {lb.station} {what} the link via {la.station} "
                f"by {min(la.end_s, lb.end_s) - lb.start_s:.0f} s",
            )
    for lk in links:
        host = hosts[id(lk)]
        if host is None:
            report("link", lk.start_s, f"link via {lk.station} outside any scan")
            continue
        if lk.roll_deg is not None and (
            host.roll_deg is None or not _same_roll(lk.roll_deg, host.roll_deg)
        ):
            report(
                "roll",
                lk.start_s,
                f"link at roll {lk.roll_deg:g} deg inside a scan at roll {host.roll_deg}",
            )
        if lk.station is None or lk.station not in optical:
            report("link", lk.start_s, f"unknown optical station {lk.station!r}")
            continue
        bad_t = link_ok.get(id(lk))
        if bad_t is not None and bad_t.size:
            report(
                "link",
                float(bad_t[0]),
                f"{lk.station} cannot carry the link for {bad_t.size} s (elevation or gimbal)",
            )

    # --- handovers: a change of station waits the re-acquisition time, inside the scan ---
    previous_link: tuple[str | None, float] = (state.link_station, 0.0)
    for lk in links:
        station, end = previous_link
        if station is not None and lk.station != station:
            if lk.start_s - end < ops.handover_gap_s - EPS_S:
                report(
                    "handover",
                    lk.start_s,
                    f"switch {station} -> {lk.station} after {lk.start_s - end:.0f} s; "
                    f"handover_gap_s = {ops.handover_gap_s:g}",
                )
        previous_link = (lk.station, lk.end_s)
    for h in handovers:
        if h.duration_s < ops.handover_gap_s - EPS_S:
            report(
                "handover",
                h.start_s,
                f"handover of {h.duration_s:.0f} s is shorter than "
                f"handover_gap_s = {ops.handover_gap_s:g}",
            )
        if h.station is not None and h.station == h.from_station:
            report("handover", h.start_s, f"handover from {h.station} to itself")
        if not any(s.start_s - EPS_S <= h.start_s and h.end_s <= s.end_s + EPS_S for s in scans):
            report("handover", h.start_s, "handover outside any scan")
        if any(lk.start_s < h.end_s - EPS_S and lk.end_s > h.start_s + EPS_S for lk in links):
            report("handover", h.start_s, "a link carries data during a handover")

    # --- blackouts: the embedded scenario's, whatever the activities say ---------------
    merged: list[list[float]] = []  # the scenario's blackouts as disjoint spans
    for lo, hi, _ in sorted(scenario_blackouts):
        if merged and lo <= merged[-1][1] + EPS_S:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    for b in schedule.of_kind("blackout"):
        if not any(lo - EPS_S <= b.start_s and b.end_s <= hi + EPS_S for lo, hi in merged):
            report(
                "blackout",
                b.start_s,
                "blackout activity not among the embedded scenario's "
                "spacecraft.operations.blackouts",
            )
    busy = [("scan", a.start_s, a.end_s) for a in scans]
    busy += [("slew", a.start_s, a.end_s) for a in slews]
    busy += [("desaturation", a.start_s, a.end_s) for a in desats]
    for kind, a0, a1 in busy:
        for lo, hi, label in scenario_blackouts:
            if a0 < hi - EPS_S and a1 > lo + EPS_S:
                report(
                    "blackout",
                    max(a0, lo),
                    f"{kind} inside the {label!r} blackout "
                    f"{horizon.iso(lo)} to {horizon.iso(hi)} for {min(a1, hi) - max(a0, lo):.0f} s",
                )
    busy.sort(key=lambda x: x[1])
    for i, (k1, _s1, e1) in enumerate(busy):
        for k2, s2, e2 in busy[i + 1 :]:
            if s2 >= e1 - EPS_S:
                break
            if k1 == k2 == "scan":
                continue  # reported above
            report("overlap", s2, f"{k2} overlaps {k1} by {min(e1, e2) - s2:.0f} s")

    # --- slews: between two different attitude states (source, roll), long enough -------
    def as_state(src: str | None, roll: float | None) -> tuple[str, float] | None:
        return None if roll is None else (src_of(None, src), roll)

    def same(x: tuple[str, float], y: tuple[str, float]) -> bool:
        return x[0] == y[0] and _same_roll(x[1], y[1])

    def named(x: tuple[str, float]) -> str:
        return f"{x[0]} roll {x[1]:g}" if several else f"roll {x[1]:g}"

    axis = craft.attitude.reference_axis

    def angle(x: tuple[str, float], y: tuple[str, float]) -> float:
        return _eigen_angle_deg(sources[x[0]], x[1], sources[y[0]], y[1], axis)

    manoeuvres: list[list[Activity]] = []
    for sl in slews:
        if manoeuvres and sl.start_s <= manoeuvres[-1][-1].end_s + EPS_S:
            manoeuvres[-1].append(sl)
        else:
            manoeuvres.append([sl])
    every = [(n, r) for n, rolls in rolls_of.items() for r in rolls]
    worst = max((angle(x, y) for x, y in itertools.combinations(every, 2)), default=0.0)
    ends_at: list[tuple[str, float] | None] = []  # the state each manoeuvre ends at, if known
    for i, m in enumerate(manoeuvres):
        t0, t1 = m[0].start_s, m[-1].end_s
        before = [x for x in scans if x.end_s <= t0 + EPS_S]
        after = [x for x in scans if x.start_s >= t1 - EPS_S]
        held = as_state(before[-1].source, before[-1].roll_deg) if before else start_state
        if i and (not before or manoeuvres[i - 1][-1].end_s >= before[-1].end_s - EPS_S):
            held = ends_at[-1]  # the previous manoeuvre came after the last scan
        ahead = as_state(after[0].source, after[0].roll_deg) if after else None
        if i + 1 < len(manoeuvres) and (
            not after or manoeuvres[i + 1][0].start_s <= after[0].start_s + EPS_S
        ):
            ahead = None  # another manoeuvre comes before the next scan
        says_from = as_state(m[0].from_source or (held[0] if held else None), m[0].from_roll_deg)
        says_to = as_state(m[-1].source or (ahead[0] if ahead else None), m[-1].roll_deg)
        frm = says_from if says_from is not None else held
        to = says_to if says_to is not None else ahead
        ends_at.append(to)
        if says_from is not None and held is not None and not same(says_from, held):
            report(
                "slew", t0, f"slew from {named(says_from)} but the spacecraft holds {named(held)}"
            )
        if says_to is not None and ahead is not None and not same(says_to, ahead):
            report("slew", t0, f"slew to {named(says_to)} but the next scan is at {named(ahead)}")
        if frm is not None and to is not None:
            if same(frm, to):
                report("slew", t0, f"slew from {named(frm)} to the same state")
                continue
            turn = angle(frm, to)
        else:
            turn = worst
        need = turn / ops.slew_rate_deg_s + ops.slew_settle_s
        if t1 - t0 < need - EPS_S:
            report(
                "slew",
                t0,
                f"slew of {t1 - t0:.0f} s where {need:.0f} s is needed: {turn:.1f} deg at "
                f"slew_rate_deg_s = {ops.slew_rate_deg_s:g} plus slew_settle_s = "
                f"{ops.slew_settle_s:g}",
            )
    for a, b in itertools.pairwise(scans):
        sa, sb = as_state(a.source, a.roll_deg), as_state(b.source, b.roll_deg)
        if sa is None or sb is None or same(sa, sb):
            continue
        if not [x for x in slews if x.start_s >= a.end_s - EPS_S and x.end_s <= b.start_s + EPS_S]:
            report(
                "slew",
                b.start_s,
                f"attitude changes {named(sa)} -> {named(sb)} between scans without a slew",
            )
    if scans and start_state is not None:
        first = as_state(scans[0].source, scans[0].roll_deg)
        if first is not None and not same(first, start_state):
            if not [x for x in slews if x.end_s <= scans[0].start_s + EPS_S]:
                report(
                    "slew",
                    scans[0].start_s,
                    "first scan's attitude differs from the one carried in, with no slew before it",
                )

    # --- desaturations: spacing from start to start, the state carried in included -------
    starts = sorted(d.start_s for d in desats)
    previous = -since_desat
    for start in starts:
        if start - previous > gap + EPS_S:
            report(
                "desat",
                start,
                f"{(start - previous) / 3600:.2f} h since the previous "
                f"desaturation; desat_max_interval_h = {ops.desat_max_interval_h:g}",
            )
        previous = start
    # The planner's last bin edge may fall short of a horizon that is not a whole number of
    # bins: the remainder is the next horizon's.
    tail = duration - math.floor(duration / res + 1e-9) * res
    if duration - previous > gap + tail + EPS_S:
        report(
            "desat",
            duration,
            "no desaturation for longer than "
            f"desat_max_interval_h = {ops.desat_max_interval_h:g} at the end of the plan",
        )
    for d in desats:
        if d.duration_s < ops.desat_duration_min * 60 - EPS_S:
            report(
                "desat",
                d.start_s,
                f"desaturation of {d.duration_s / 60:.1f} min is "
                f"shorter than desat_duration_min = {ops.desat_duration_min:g}",
            )

    # --- observing budget per UTC calendar day (the planner's day, Horizon.utc_day) -------
    budget = ops.daily_budget_h * 3600
    used: dict[int, float] = {}
    first_at: dict[int, float] = {}
    for sc_ in scans:
        t = np.arange(sc_.start_s, sc_.end_s, STEP_S)
        days = horizon.utc_day(t)
        for day in np.unique(days).tolist():
            on_day = t[days == day]
            used[day] = used.get(day, 0.0) + on_day.size * STEP_S
            first_at.setdefault(day, float(on_day[0]))
    for day, seconds in sorted(used.items()):
        if seconds > budget + STEP_S:
            report(
                "budget",
                first_at[day],
                f"{seconds / 3600:.2f} h of scans on UTC day "
                f"{date.fromordinal(horizon.start_utc.date().toordinal() + day)}; "
                f"daily_budget_h = {ops.daily_budget_h:g}",
            )

    # --- the battery, integrated again at 1 s ---------------------------------------------
    if craft.power is not None:
        floor = craft.power.battery.min_soc * craft.power.battery.capacity_wh
        every = [(n, r) for n, rolls in rolls_of.items() for r in rolls]
        t, soc = _soc(schedule, start_state, every)
        low = np.flatnonzero(soc < floor - SOC_TOLERANCE_WH)
        if low.size:
            report(
                "power",
                float(t[low[0]]),
                f"battery at {soc[low[0]]:.1f} Wh, below the "
                f"minimum {floor:.1f} Wh (min_soc = {craft.power.battery.min_soc:g})",
            )

    out.sort(key=lambda v: v.t_s)
    return out


def validate_plan(
    manifest: PlanManifest | None, plans: list[Schedule]
) -> list[tuple[str, Violation]]:
    """A plan of N >= 1 spacecraft: each schedule, and the manifest's space-space figures
    recounted from the schedules' own link sessions (both must take data at once)."""
    out = [(p.spacecraft, v) for p in plans for v in validate(p)]
    if manifest is None:
        return out
    names = [p.spacecraft for p in plans]
    if manifest.spacecraft != names:
        out.append(
            (
                "plan",
                Violation(
                    "plan", 0.0, f"plan.json lists {manifest.spacecraft}, the folders hold {names}"
                ),
            )
        )
    # The scenario's resolution: the schedule's own field is checked, not trusted.
    res = plans[0].scenario.planner.resolution_s
    t = np.arange(0.0, plans[0].days * 86400.0, res) + 0.5 * res
    taking = {p.spacecraft: p.taking_data(t) for p in plans}
    for pair in manifest.pairs:
        if pair.a not in taking or pair.b not in taking:
            out.append(
                (
                    "plan",
                    Violation(
                        "space_space",
                        0.0,
                        f"pair {pair.a}-{pair.b} names a spacecraft the plan does not hold",
                    ),
                )
            )
            continue
        both = float((taking[pair.a] & taking[pair.b]).sum() * res / 60)
        claimed = pair.both_observing_minutes
        if abs(claimed - both) > 1e-6 or pair.space_space_long_minutes > both + 1e-6:
            out.append(
                (
                    f"{pair.a}-{pair.b}",
                    Violation(
                        "space_space",
                        0.0,
                        f"plan.json counts {claimed:g} min with both observing; the "
                        f"schedules give {both:g}",
                    ),
                )
            )
    return out


def validate_path(path: str | Path) -> tuple[list[Schedule], list[tuple[str, Violation]]]:
    """Load a plan folder or schedule file and validate it."""
    manifest, plans = load_plan(path)
    return plans, validate_plan(manifest, plans)
