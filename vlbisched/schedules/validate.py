"""The independent validator: re-checks a schedule from geometry, second by second.

It shares no margin or constraint code with the planner: the geometry comes from
:mod:`vlbisched.schedules.independent` (Skyfield's ephemeris and Earth rotation at every
epoch, its own TRIAD), not from the planner's windows, bins or constraint functions; the
battery is stepped again second by second from the array's output on that sky, not from the
planner's power model; and every operations rule is written again here from the scenario's
numbers. What steers a check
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
import re
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, date, datetime, time, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from vlbisched.core.intervals import IntervalSet
from vlbisched.errors import OrbitDataError, ScenarioError
from vlbisched.schedules.files import OutageRecord, PlanManifest, Verdict, scenario_sha256
from vlbisched.schedules.independent import (
    SkyGrid,
    array_power_w,
    attitude,
    check_times,
    link_angles,
    sky_grid,
)
from vlbisched.schedules.independent import spacecraft_rules as window_rules
from vlbisched.schedules.schedule import Activity, Schedule, load_plan

__all__ = [
    "RULES",
    "Violation",
    "schedule_sky",
    "validate",
    "validate_path",
    "validate_plan",
    "verdict",
]

STEP_S = 1.0
EPS_S = 1e-3  # tolerance on activity boundaries (schedule times are stored to the ms)
ROLL_TOLERANCE_DEG = 1e-6
#: the Earth's exit from the antenna's cone, planner and validator each find to under 1 s
THERMAL_EDGE_S = 1.0
SOC_TOLERANCE_WH = 0.01
DATA_TOLERANCE_H = 1e-6
#: a plan.json event line of a new orbit (the replan's log, or the event itself)
NEW_ORBIT = re.compile(r"\bnew (\S+ )?orbit\b")
#: the opening line of a replan's log in plan.json's events
REPLANNED = re.compile(r"now \S+, frozen until ")

#: every rule family a violation can name
RULES = {
    "spacecraft": "the schedule's spacecraft is in its embedded scenario",
    "steering": "resolution_s, geometry_valid_from_utc and state_in agree with the scenario",
    "horizon": "every activity lies inside the horizon, its end after its start",
    "source": "every scan, link, slew and charge names one of the schedule's sources",
    "roll": "scans, links and slews use the scenario's roll states only",
    "geometry": "every spacecraft rule holds every second of every scan, at its roll",
    "link": "data needs a link: links inside scans, one at a time, stations that see it",
    "handover": "a change of station waits handover_gap_s, inside the scan",
    "ground": "data only where mission.min_ground_telescopes available telescopes see the source",
    "record_blocks": "data in blocks of at most record_block_min, calibration_gap_min apart",
    "overlap": "no two of scan, slew and desaturation at once, nor a scan or slew in a charge",
    "blackout": "nothing but the bus inside the embedded scenario's blackouts",
    "slew": "roll changes by a slew between two different states, long enough",
    "charge": "a charge (array to the Sun) is framed by slews from a state and back to it or "
    "to another roll of its source, each as long as the turn to the Sun needs (and the slew on)",
    "thermal": "no scan within thermal_recovery_min of the Earth leaving the antenna cone",
    "desat": "a desaturation of desat_duration_min at least every desat_max_interval_h",
    "scan_length": "scans last between min_scan_min and max_scan_min",
    "budget": "at most daily_budget_h of scans per UTC calendar day",
    "power": "the battery stays at or above min_soc",
    "sources": "each source's min_hours_per_day (as far as its legal scans reach) and "
    "max_hours_per_day; calibrators and fringe finders as the roles ask",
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


#: array power at 1 s per attitude state, by the sky grid it was computed on (the last few)
_GENERATION: OrderedDict[tuple[Any, ...], tuple[SkyGrid, dict[tuple[str, float], np.ndarray]]] = (
    OrderedDict()
)


def _soc(
    schedule: Schedule,
    grid: SkyGrid,
    start: tuple[str, float] | None,
    states: list[tuple[str, float]],
) -> tuple[np.ndarray, np.ndarray]:
    """The battery over the schedule, stepped second by second from the activities: the
    array's output in the attitude held (pointed at a source at a roll, or facing the Sun in
    a charge; while slewing, the least of the attitude states), less the loads of the modes
    under way, into the battery through its efficiencies and charge limit, spilling when
    full. Times (s) and charge (Wh) at each step's start, and at the end."""
    sc = schedule.scenario
    craft = sc.craft(schedule.spacecraft)
    assert craft.power is not None
    h = schedule.horizon()
    t = np.arange(0.0, h.duration_s, STEP_S)
    sky = grid.at(t)
    # The grid itself is kept with its figures, so its id cannot name another meanwhile; the
    # rest is what the output depends on beyond the sky (designs of one orbit share a grid).
    key = (
        id(grid),
        craft.solar_panel.model_dump_json(),
        craft.attitude.reference_axis,
        sc.mission.earth.model_dump_json(),
        tuple(sc.source(n).model_dump_json() for n in schedule.sources),
        h.duration_s,
    )
    cached = _GENERATION.get(key)
    if cached is None or cached[0] is not grid or not set(states) <= set(cached[1]):
        cached = (grid, {(n, r): array_power_w(sc, craft.name, n, sky, r) for n, r in states})
        _GENERATION[key] = cached
        while len(_GENERATION) > 2:
            _GENERATION.popitem(last=False)
    gens = cached[1]
    gen = np.min([gens[k] for k in states], axis=0)  # slewing, or a roll of no state
    # The attitude held from each edge on: a scan's from its start, a slew's target from
    # its end (None while slewing).
    moves = sorted(
        (a for a in schedule.activities if a.kind in ("scan", "slew")), key=lambda a: a.start_s
    )
    current: tuple[str, float | None] = start if start is not None else (schedule.sources[0], None)
    if current[1] is None and moves:
        # A free roll at the start: the attitude the first move leaves (a slew's origin,
        # named in the schedule when a roll was held before it), else the one it takes.
        a = moves[0]
        if a.kind == "slew" and a.from_roll_deg is not None:
            current = (a.from_source or current[0], a.from_roll_deg)
        else:
            current = (a.source or current[0], a.roll_deg)
    edges: list[float] = [0.0]
    held: list[tuple[str, float | None] | None] = [current]
    for a in moves:
        current = (a.source or current[0], a.roll_deg)
        if a.kind == "slew":
            edges += [a.start_s, a.end_s]
            held += [None, current]
        else:
            edges.append(a.start_s)
            held.append(current)
    index = np.searchsorted(np.asarray(edges), t, side="right") - 1
    for k, state in enumerate(held):
        if state is None or state[1] is None:
            continue
        match = [x for x in states if x[0] == state[0] and _same_roll(x[1], state[1])]
        if match:
            at = index == k
            gen[at] = gens[match[0]][at]
    sun_facing = [(c.start_s, c.end_s) for c in schedule.of_kind("charge")]
    if schedule.state_in.charging:
        # A charge carried in: facing the Sun from the start up to the first move.
        sun_facing.append((0.0, moves[0].start_s if moves else h.duration_s))
    for lo, hi in sun_facing:
        at = (t >= lo) & (t < hi)
        if at.any():
            gen[at] = array_power_w(sc, craft.name, None, grid.at(t[at]))
    loads = craft.power.loads
    extra = {
        "scan": loads.observing_w,
        "link": loads.link_w,
        "slew": loads.slew_w,
        "desaturation": loads.desat_w,
    }
    use = np.full(t.shape, loads.bus_w)
    for a in schedule.activities:
        if extra.get(a.kind):
            use[(t >= a.start_s) & (t < a.end_s)] += extra[a.kind]
    bat = craft.power.battery
    level = (
        bat.capacity_wh * bat.initial_soc
        if schedule.state_in.soc_wh is None
        else schedule.state_in.soc_wh
    )
    return np.append(t, h.duration_s), battery_levels(gen - use, level, bat, STEP_S)


def battery_levels(net_w: np.ndarray, level_wh: float, bat: Any, step_s: float) -> np.ndarray:
    """Charge (Wh) at each step's start and at the end, from ``level_wh``, through steps of
    ``step_s`` with net supply ``net_w``: a surplus enters through the charge limit and
    efficiency and fills the battery at most to its capacity (the rest spills), a deficit
    is drawn through the discharge efficiency. The step ``x -> min(cap_k, x + g_k)``
    (``cap_k`` infinite on a deficit) unrolls to ``S_k + min(x_0, min_{j <= k} (cap_j -
    S_j))`` with ``S`` the running sum of the ``g``: one pass of sums, not a loop."""
    hours = step_s / 3600.0
    net = np.asarray(net_w, dtype=np.float64)
    charging = net >= 0.0
    gain = np.where(
        charging,
        np.minimum(net, bat.max_charge_w) * bat.charge_efficiency * hours,
        net / bat.discharge_efficiency * hours,
    )
    total = np.cumsum(gain)
    room = np.minimum.accumulate(np.where(charging, bat.capacity_wh - total, np.inf))
    return np.concatenate(([level_wh], total + np.minimum(level_wh, room)))


def validate(
    schedule: Schedule, sky: SkyGrid | None = None, *, outages: bool = False
) -> list[Violation]:
    """Every violation of ``schedule``, earliest first; ``[]`` when it obeys every rule.

    ``sky``: the attitude-free geometry to check against (:func:`schedule_sky` by default).
    ``outages``: the schedule was planned with station or telescope outages (events that
    its embedded scenario does not hold, so the legal scan time they leave is unknown
    here): the sources' minimum hours per day are then not checked.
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
    every_slew = sorted(schedule.of_kind("slew"), key=lambda a: a.start_s)
    # Slews to and from the charge attitude go out and back: checked with the charges.
    turns = [a for a in every_slew if a.label in ("to sun-pointing", "from sun-pointing")]
    slews = [a for a in every_slew if a not in turns]
    charges = sorted(schedule.of_kind("charge"), key=lambda a: a.start_s)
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
    since_cal = state.since_calibrator_s
    if since_cal is not None and not (math.isfinite(since_cal) and since_cal >= 0.0):
        report(
            "steering",
            0.0,
            f"state_in.since_calibrator_s = {since_cal:g} is not a number of seconds >= 0",
        )
        since_cal = None  # no calibrator carried in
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
    for a in [*scans, *links, *charges]:
        if a.source not in sources:
            report(
                "source",
                a.start_s,
                f"{a.kind} observes {a.source!r}, the schedule observes {schedule.source!r}",
            )
    for a in every_slew:
        for name in ("source", "from_source"):
            value = getattr(a, name)
            if value is not None and value not in sources:
                report("source", a.start_s, f"slew {name} = {value!r} is not a schedule source")
    for a in [*scans, *every_slew]:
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
        # Lengths are rules of their own, whatever the geometry (and however short).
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
    if isinstance(claimed, int | float) and not abs(float(claimed) - carried) <= DATA_TOLERANCE_H:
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
                f"{lk.station} cannot carry the link for {bad_t.size} s: "
                + _why_no_link(schedule, grid, host, lk.station, float(bad_t[0])),
            )

    # --- a scan is data taking: it opens and closes with data, and between its links only
    # a handover gap (its re-acquisition time, in whole bins as planned) or, with recording
    # blocks, a calibration gap (the pauses then checked with the blocks) -----------------
    blocks = ops.record_block_min is not None and ops.calibration_gap_min is not None
    longest_gap = longest_handover(schedule)
    for s in scans:
        spans = _merged(  # the scan's link time
            (lk.start_s, lk.end_s)
            for lk in links
            if hosts[id(lk)] is s and lk.end_s - lk.start_s > EPS_S
        )
        if not spans:
            if s.duration_s > EPS_S:
                report(
                    "link",
                    s.start_s,
                    f"scan of {s.duration_s / 60:.1f} min with no link: a scan takes data "
                    "through the real-time downlink",
                )
            continue
        if spans[0][0] > s.start_s + EPS_S:
            report(
                "link",
                s.start_s,
                f"scan opens with {spans[0][0] - s.start_s:.0f} s without data: a scan starts "
                "with data",
            )
        if spans[-1][1] < s.end_s - EPS_S:
            report(
                "link",
                spans[-1][1],
                f"scan closes with {s.end_s - spans[-1][1]:.0f} s without data: a scan ends "
                "with data",
            )
        for (_, a1), (b0, _) in itertools.pairwise(spans if not blocks else []):
            if b0 - a1 > longest_gap + EPS_S:
                report(
                    "link",
                    a1,
                    f"{b0 - a1:.0f} s without data inside a scan: longer than a handover gap "
                    f"({longest_gap:.0f} s: handover_gap_s = {ops.handover_gap_s:g} in "
                    f"whole bins of {res:g} s)",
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

    # --- the ground array: enough telescopes see the source at every data bin's middle ---
    if sc.mission.min_ground_telescopes > 0 and links and grid is not None:
        _check_ground(schedule, links, since, grid, report)

    # --- recording blocks and the calibration gaps between them -------------------------
    if ops.record_block_min is not None and ops.calibration_gap_min is not None:
        _check_blocks(schedule, scans, links, report)

    # --- blackouts: the embedded scenario's, whatever the activities say ---------------
    merged = _merged((lo, hi) for lo, hi, _ in scenario_blackouts)  # as disjoint spans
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
    busy += [("slew", a.start_s, a.end_s) for a in turns]
    busy += [("charge", a.start_s, a.end_s) for a in charges]
    busy.sort(key=lambda x: x[1])
    for i, (k1, _s1, e1) in enumerate(busy):
        for k2, s2, e2 in busy[i + 1 :]:
            if s2 >= e1 - EPS_S:
                break
            if k1 == k2 == "scan" or {k1, k2} == {"charge", "desaturation"}:
                continue  # reported above; the wheels may be unloaded while charging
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

    # A slew joins two states a scan uses: after the first, each waits for a scan or a
    # charge since the one before (turns to and from the Sun included), so none is back to
    # back. A blackout between them counts (a safe mode may stop the scan the first was
    # for), and so does a replan instant: the rest of a replan is a horizon of its own, its
    # first slew may follow one flown before (towards a scan the events took away).
    instants = [*schedule.solver.earlier_replans_utc, *([replanned] if replanned else [])]
    t_rests = [horizon.seconds_since_start(t) for t in instants]
    between = [
        *scans,
        *charges,
        *(Activity("blackout", lo, hi) for lo, hi, _ in scenario_blackouts),
    ]
    for x, y in itertools.pairwise(every_slew):
        if any(x.end_s <= t + EPS_S and y.start_s >= t - EPS_S for t in t_rests):
            continue
        if not any(a.start_s < y.start_s - EPS_S and a.end_s > x.end_s + EPS_S for a in between):
            report(
                "slew",
                y.start_s,
                "slew with no scan since the slew before "
                + (
                    "(back to back)"
                    if y.start_s <= x.end_s + EPS_S
                    else f"at {horizon.iso(x.start_s)}"
                )
                + ": a slew joins two states a scan uses",
            )
    every = [(n, r) for n, rolls in rolls_of.items() for r in rolls]
    worst = max((angle(x, y) for x, y in itertools.combinations(every, 2)), default=0.0)
    ends_at: list[tuple[str, float] | None] = []  # the state each slew ends at, if known
    for i, sl in enumerate(slews):
        t0, t1 = sl.start_s, sl.end_s
        before = [x for x in scans if x.end_s <= t0 + EPS_S]
        after = [x for x in scans if x.start_s >= t1 - EPS_S]
        held = as_state(before[-1].source, before[-1].roll_deg) if before else start_state
        if i and (not before or slews[i - 1].end_s >= before[-1].end_s - EPS_S):
            held = ends_at[-1]  # the previous slew came after the last scan
        ahead = as_state(after[0].source, after[0].roll_deg) if after else None
        if i + 1 < len(slews) and (not after or slews[i + 1].start_s <= after[0].start_s + EPS_S):
            ahead = None  # another slew comes before the next scan
        says_from = as_state(sl.from_source or (held[0] if held else None), sl.from_roll_deg)
        says_to = as_state(sl.source or (ahead[0] if ahead else None), sl.roll_deg)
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
    # Charges: out of a state to the Sun and back to it, each turn as long as it needs.
    # A charge carried in (``state_in.charging``) is under way at the start: the schedule
    # opens in it (no turn out) or with the turn back; one that reaches the horizon end
    # needs no turn back (the next horizon carries it on).
    panel = craft.solar_panel
    carried_in = schedule.state_in.charging
    frames: list[tuple[tuple[str, float], list[tuple[Activity, tuple[str, float] | None]]]] = []
    if carried_in:
        opening = [c for c in charges if c.start_s <= EPS_S] + [
            x for x in turns if x.label == "from sun-pointing" and x.start_s <= EPS_S
        ]
        if not opening or start_state is None:
            report(
                "charge",
                0.0,
                "the state carried in is a charge, but the schedule does not open in one "
                "or with the turn back from it",
            )
        else:
            a = opening[0]
            opens = as_state(a.source, a.roll_deg)
            if a.kind == "slew":
                opens = as_state(a.from_source, a.from_roll_deg)
            if opens is None or not same(opens, start_state):
                report(
                    "charge",
                    0.0,
                    f"the charge carried in turned from {named(start_state)}, but the "
                    "schedule opens in another",
                )
            elif a.kind == "slew":
                frames.append((start_state, [(a, as_state(a.source, a.roll_deg))]))
    for c in charges:
        home = as_state(c.source, c.roll_deg)
        out_ = [
            x for x in turns if x.label == "to sun-pointing" and abs(x.end_s - c.start_s) <= EPS_S
        ]
        back = [
            x for x in turns if x.label == "from sun-pointing" and abs(x.start_s - c.end_s) <= EPS_S
        ]
        no_out = carried_in and c.start_s <= EPS_S and not out_
        no_back = c.end_s >= horizon.duration_s - EPS_S and not back
        if home is None or len(out_) != 1 - no_out or len(back) != 1 - no_back:
            report(
                "charge",
                c.start_s,
                "a charge needs a slew to the Sun before it and one back after it",
            )
            continue
        framing = [(x, as_state(x.from_source, x.from_roll_deg)) for x in out_]
        framing += [(x, as_state(x.source, x.roll_deg)) for x in back]
        frames.append((home, framing))
    for home, framing in frames:
        for x, state_at in framing:
            # A turn back may end at another roll of the source: as long as the turn home
            # and the slew on from there (no rotation between the two attitudes is longer).
            on_to = (
                state_at is not None
                and x.label == "from sun-pointing"
                and state_at[0] == home[0]
                and not same(state_at, home)
            )
            if state_at is None or not (same(state_at, home) or on_to):
                report(
                    "charge",
                    x.start_s,
                    f"a turn {x.label} of a charge from {named(home)} names another attitude",
                )
                continue
            assert state_at is not None
            onward = angle(home, state_at) / ops.slew_rate_deg_s if on_to else 0.0
            ts = _seconds(x)
            if grid is None or not ts.size:
                continue
            home_src = sources[home[0]]
            a_mat = attitude(home_src.ra_deg, home_src.dec_deg, np.full(ts.shape, home[1]), axis)
            sun = grid.at(ts).sun_seen_km
            sun = sun / np.linalg.norm(sun, axis=0)
            if panel.steerable_axis is None:
                n = np.einsum(
                    "nij,i->jn",
                    a_mat,
                    np.asarray(panel.normal, float) / np.linalg.norm(panel.normal),
                )
                turn_deg = np.degrees(np.arccos(np.clip((n * sun).sum(axis=0), -1.0, 1.0)))
            else:
                ax = np.asarray(panel.steerable_axis, float) / np.linalg.norm(panel.steerable_axis)
                n = np.einsum("nij,i->jn", a_mat, ax)
                turn_deg = np.degrees(np.arcsin(np.clip(np.abs((n * sun).sum(axis=0)), 0.0, 1.0)))
            need = float(turn_deg.max()) / ops.slew_rate_deg_s + ops.slew_settle_s + onward
            if x.duration_s < need - EPS_S:
                report(
                    "charge",
                    x.start_s,
                    f"turn {x.label} of {x.duration_s:.0f} s where {need:.0f} s is needed: "
                    f"{turn_deg.max():.1f} deg"
                    + (f" and {angle(home, state_at):.1f} deg on" if on_to else "")
                    + f" at slew_rate_deg_s = {ops.slew_rate_deg_s:g} plus "
                    f"slew_settle_s = {ops.slew_settle_s:g}",
                )
    # A turn to the Sun leaves the state the spacecraft holds: the last scan's, or the state
    # the last slew reached where one came after that scan.
    for x in turns:
        frm = as_state(x.from_source, x.from_roll_deg)
        if x.label != "to sun-pointing" or frm is None:
            continue
        scanned = [a for a in scans if a.end_s <= x.start_s + EPS_S]
        moved = [y for y in every_slew if y.end_s <= x.start_s + EPS_S and y is not x]
        held = start_state
        if moved and (not scanned or moved[-1].end_s >= scanned[-1].end_s - EPS_S):
            held = as_state(moved[-1].source, moved[-1].roll_deg)
        elif scanned:
            held = as_state(scanned[-1].source, scanned[-1].roll_deg)
        if held is not None and not same(frm, held):
            report(
                "charge",
                x.start_s,
                f"a turn to the Sun from {named(frm)} but the spacecraft holds {named(held)}",
            )
    for x in turns:
        opens_in = carried_in and x.label == "from sun-pointing" and x.start_s <= EPS_S
        if not opens_in and not any(
            abs(x.end_s - c.start_s) <= EPS_S or abs(x.start_s - c.end_s) <= EPS_S for c in charges
        ):
            report("charge", x.start_s, f"a slew {x.label} with no charge next to it")
    for a, b in itertools.pairwise(scans):
        sa, sb = as_state(a.source, a.roll_deg), as_state(b.source, b.roll_deg)
        if sa is None or sb is None or same(sa, sb):
            continue
        between = [
            x for x in every_slew if x.start_s >= a.end_s - EPS_S and x.end_s <= b.start_s + EPS_S
        ]
        if not [x for x in between if x not in turns] and not (
            between
            and between[-1].label == "from sun-pointing"
            and (reached := as_state(between[-1].source, between[-1].roll_deg)) is not None
            and same(reached, sb)
        ):
            # The change is a slew's, or a turn back from the Sun's that ends at the scan.
            report(
                "slew",
                b.start_s,
                f"attitude changes {named(sa)} -> {named(sb)} between scans without a slew",
            )
    if scans and start_state is not None:
        first = as_state(scans[0].source, scans[0].roll_deg)
        if first is not None and not same(first, start_state):
            # A slew, or a turn back from the Sun (which may end at another roll).
            if not [x for x in every_slew if x.end_s <= scans[0].start_s + EPS_S]:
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
            # Reported where it fell due, not where the late one comes.
            if previous >= 0:
                since_last = horizon.iso(previous)
            else:
                since_last = f"{-previous:.0f} s before the start"
            report(
                "desat",
                max(previous + gap, 0.0),
                f"no desaturation from {since_last} for {(start - previous) / 3600:.2f} h "
                f"(the next at {horizon.iso(start)}); desat_max_interval_h = "
                f"{ops.desat_max_interval_h:g}",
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

    # --- sources: hours per UTC day, and the roles (only with a calibrator or fringe finder
    # among the schedule's sources) ------------------------------------------------------
    for name, source in sources.items():
        if source.max_hours_per_day is None:
            continue
        used_h: dict[int, float] = {}
        for x in scans:
            if src_of(x) != name:
                continue
            t = np.arange(x.start_s, x.end_s, STEP_S)
            for day, n in zip(*np.unique(horizon.utc_day(t), return_counts=True), strict=True):
                used_h[int(day)] = used_h.get(int(day), 0.0) + n * STEP_S / 3600
        for day, h_used in sorted(used_h.items()):
            if h_used > source.max_hours_per_day + STEP_S / 3600:
                report(
                    "sources",
                    0.0,
                    f"{h_used:.2f} h of {name} scans on UTC day {day}; its max_hours_per_day = "
                    f"{source.max_hours_per_day:g}",
                )
    if not outages and grid is not None and any(x.min_hours_per_day for x in sources.values()):
        _check_minimum(schedule, scans, since, grid, holds, report)
    roles = {n: x.role for n, x in sources.items()}
    every_h = sc.planner.calibrator_every_h
    if every_h is not None and "calibrator" in roles.values():
        cal_ends = sorted(x.end_s for x in scans if roles[src_of(x)] == "calibrator")
        cal_starts = sorted(x.start_s for x in scans if roles[src_of(x)] == "calibrator")
        if since_cal is not None:  # the calibrator scan carried in ended before the start
            cal_starts, cal_ends = [-math.inf, *cal_starts], [-since_cal, *cal_ends]
        for lk in links:
            if roles[src_of(lk)] != "target":
                continue
            # The last calibrator scan that began before this data ends: data must end
            # within calibrator_every_h of that scan's end.
            ended = [e for s0, e in zip(cal_starts, cal_ends, strict=True) if s0 < lk.end_s]
            late = lk.end_s - (max(ended) if ended else -math.inf)
            if late > every_h * 3600 + EPS_S:
                report(
                    "sources",
                    lk.start_s,
                    f"target data via {lk.station} until {horizon.iso(lk.end_s)}, "
                    f"{late / 3600:.2f} h after the last calibrator scan; "
                    f"planner.calibrator_every_h = {every_h:g}",
                )
    if sc.planner.fringe_finder_first and "fringe_finder" in roles.values():
        first_of_day: dict[int, Activity] = {}
        for x in scans:
            for day in np.unique(horizon.utc_day(np.array([x.start_s, x.end_s - EPS_S]))):
                first_of_day.setdefault(int(day), x)
        for day, x in sorted(first_of_day.items()):
            if roles[src_of(x)] != "fringe_finder":
                report(
                    "sources",
                    x.start_s,
                    f"the first scan of UTC day {day} observes {src_of(x)}, not a fringe finder "
                    "(planner.fringe_finder_first)",
                )

    # --- the battery, integrated again at 1 s ---------------------------------------------
    if craft.power is not None:
        floor = craft.power.battery.min_soc * craft.power.battery.capacity_wh
        every = [(n, r) for n, rolls in rolls_of.items() for r in rolls]
        t, soc = _soc(
            schedule, grid if grid is not None else schedule_sky(schedule), start_state, every
        )
        low = np.flatnonzero(soc < floor - SOC_TOLERANCE_WH)
        if low.size:
            worst = int(np.argmin(soc))
            report(
                "power",
                float(t[low[0]]),
                f"battery below the minimum {floor:.1f} Wh (min_soc = "
                f"{craft.power.battery.min_soc:g}) from here, for {low.size * STEP_S:.0f} s in "
                f"all; lowest {soc[worst]:.1f} Wh at {horizon.iso(float(t[worst]))}",
            )

    out.sort(key=lambda v: v.t_s)
    return out


def _why_no_link(
    schedule: Schedule, grid: SkyGrid | None, scan: Activity, station: str, t: float
) -> str:
    """Which of the downlink's limits fails at ``t``: the station's mask, the gimbal."""
    sc = schedule.scenario
    craft = sc.craft(schedule.spacecraft)
    assert grid is not None and craft.terminal is not None and scan.roll_deg is not None
    ts = np.array([t])
    source = scan.source if scan.source in schedule.sources else schedule.sources[0]
    el, off = link_angles(sc, craft.name, source, ts, scan.roll_deg, grid.at(ts), station)
    mask = sc.station(station).min_elevation_deg
    parts = []
    if el[0] < mask:
        parts.append(f"elevation {el[0]:.1f} deg, below its mask of {mask:g}")
    if off[0] > craft.terminal.gimbal_deg:
        parts.append(
            f"{off[0]:.1f} deg off the terminal's axis, beyond gimbal_deg = "
            f"{craft.terminal.gimbal_deg:g}"
        )
    return "; ".join(parts) or "out of range"


def _check_ground(
    schedule: Schedule,
    links: list[Activity],
    since: float,
    grid: SkyGrid,
    report: Any,
) -> None:
    """At the middle of each planning bin of each link (where the planner counts baselines),
    at least ``min_ground_telescopes`` telescopes of the array above their masks, inside
    their availability, with the source clear of the Earth. The detection model's SNR cut,
    when on, makes the planner stricter than this check, never looser."""
    sc = schedule.scenario
    need = sc.mission.min_ground_telescopes
    res = sc.planner.resolution_s
    horizon = schedule.horizon()
    mids = (np.arange(math.floor(horizon.duration_s / res + 1e-9)) + 0.5) * res
    tels = sc.array
    spans = {}
    for tel in tels:
        if tel.available is not None:
            spans[tel.name] = [
                (horizon.seconds_since_start(x.start_utc), horizon.seconds_since_start(x.end_utc))
                for x in tel.available
            ]
    for lk in links:
        if lk.start_s < since - EPS_S:
            continue
        t = mids[(mids >= lk.start_s) & (mids < lk.end_s)]
        if not t.size:
            t = np.array([lk.start_s])
        source = lk.source if lk.source in schedule.sources else schedule.sources[0]
        rules = check_times(
            sc, schedule.spacecraft, source, horizon.start_utc, t, 0.0, sky=grid.at(t)
        )
        seen = np.zeros(t.shape, dtype=np.int64)
        for tel in tels:
            ok = rules[f"ground:{tel.name}"] & rules["occultation"]
            if tel.name in spans:
                ok = ok & np.logical_or.reduce(
                    [(t >= a) & (t < b) for a, b in spans[tel.name]], axis=0
                )
            seen += ok
        short = np.flatnonzero(seen < need)
        if short.size:
            report(
                "ground",
                float(t[short[0]]),
                f"link via {lk.station}: {int(seen[short[0]])} ground telescopes see the source "
                f"at {horizon.iso(float(t[short[0]]))} ({short.size} bins short); "
                f"mission.min_ground_telescopes = {need}",
            )


#: seconds either side of a planning bin that must be legal too, for the bin to count as
#: one a scan could legally take (the planner's windows and these differ by under 1 s)
REACH_EDGE_S = 2.0


def _check_minimum(
    schedule: Schedule,
    scans: list[Activity],
    since: float,
    grid: SkyGrid,
    holds: Any,
    report: Any,
) -> None:
    """Each source's ``min_hours_per_day`` on each UTC day wholly inside the horizon, as
    far as the day's budget and the source's legal scan time reach: planning bins in which
    every second (and :data:`REACH_EDGE_S` either side) holds the combined window at one
    of its rolls, one downlink station, no thermal guard, no blackout and (at the bin's
    middle) enough ground telescopes, after the slew from the attitude carried in, in runs
    of at least ``min_scan_min``.

    Only what the embedded scenario says is known here. Days before ``since`` (geometry of
    an old orbit) and, in a replanned schedule, days not wholly before the replan instant
    (events such as station outages are not in the scenario) are left out; so is every
    day when the detection model decides which telescopes count."""
    sc = schedule.scenario
    craft = sc.craft(schedule.spacecraft)
    ops = craft.operations
    horizon = schedule.horizon()
    res = sc.planner.resolution_s
    need_tel = sc.mission.min_ground_telescopes
    if need_tel > 0 and sc.mission.detection.enabled:
        return
    n_bins = math.floor(horizon.duration_s / res + 1e-9)
    until = n_bins * res
    if schedule.solver.replanned_from_utc is not None:
        until = min(until, horizon.seconds_since_start(schedule.solver.replanned_from_utc))
    budget_bins = math.floor(ops.daily_budget_h * 3600 / res + 1e-9)
    min_scan_bins = max(1, math.ceil(ops.min_scan_min * 60 / res - 1e-9))
    if budget_bins < min_scan_bins:
        return  # no scan fits a day
    midnight = datetime.combine(horizon.start_utc.date(), time(), tzinfo=UTC)
    days: list[tuple[int, int, int]] = []  # (day, first bin, end bin) of each checked day
    for k in range(math.ceil(horizon.duration_s / 86400) + 1):
        d0 = (midnight + timedelta(days=k) - horizon.start_utc).total_seconds()
        d1 = d0 + 86400.0
        if d0 >= max(since, 0.0) - EPS_S and d1 <= until + EPS_S:
            b0, b1 = math.ceil(d0 / res - 1e-9), math.floor(d1 / res + 1e-9)
            if b1 > b0:
                days.append((k, b0, b1))
    if schedule.state_in.charging:
        # The turn back from a charge carried in lasts what the Sun's place makes it: the
        # first day's reach is not known here.
        days = [d for d in days if d[1] > 0]
    if not days:
        return
    # One stretch of bins from the first checked day to the last (runs do not cross out).
    lo_bin, hi_bin = days[0][1], days[-1][2]
    edges = np.arange(lo_bin, hi_bin + 1) * res
    nb = hi_bin - lo_bin
    t_lo = max(edges[0] - REACH_EDGE_S, grid.lo_s)
    t_hi = min(edges[-1] + REACH_EDGE_S, grid.hi_s)
    t = np.arange(math.ceil(t_lo), math.floor(t_hi) + 1, STEP_S)
    a = np.searchsorted(t, edges[:-1] - REACH_EDGE_S)
    b = np.searchsorted(t, edges[1:] + REACH_EDGE_S, side="right")

    def whole_bins(ok: np.ndarray) -> np.ndarray:
        """Bins whose seconds (and the edges') all hold ``ok``."""
        bad = np.concatenate(([0], np.cumsum(~ok)))
        return np.asarray((bad[b] - bad[a] == 0) & (b > a))

    free = np.ones(nb, bool)
    for bo in ops.blackouts:
        x0, x1 = horizon.seconds_since_start(bo.start_utc), horizon.seconds_since_start(bo.end_utc)
        free &= ~((edges[:-1] < x1) & (edges[1:] > x0))
    if ops.record_block_min is not None and ops.calibration_gap_min is not None:
        # Each horizon opens with a calibration gap.
        free &= edges[:-1] >= math.ceil(ops.calibration_gap_min * 60 / res - 1e-9) * res
    guarded = np.zeros(t.shape, bool)
    if ops.thermal_recovery_min > 0 and craft.antenna.earth is not None:
        guard = ops.thermal_recovery_min * 60 + THERMAL_EDGE_S
        g0 = max(t[0] - guard, grid.lo_s)
        tg = np.arange(math.ceil(g0), t[-1] + STEP_S / 2, STEP_S)
        earth_in = ~holds(tg, 0.0, schedule.sources[0])["antenna_earth"]
        seen = np.concatenate(([0], np.cumsum(earth_in)))
        # Guarded: the Earth in the cone at some second of [t - guard, t].
        i0 = np.searchsorted(tg, t - guard)
        i1 = np.searchsorted(tg, t, side="right")
        guarded = seen[i1] - seen[i0] > 0
        held = schedule.state_in.since_earth_exit_s
        if held is not None:  # an exit carried in
            guarded |= t < guard - held
    stations = [o.name for o in sc.optical_stations]
    mids = edges[:-1] + 0.5 * res
    spans: dict[str, list[tuple[float, float]]] = {}
    for tel in sc.array:
        if tel.available is not None:
            spans[tel.name] = [
                (horizon.seconds_since_start(x.start_utc), horizon.seconds_since_start(x.end_utc))
                for x in tel.available
            ]
    rules = window_rules(sc, craft.name)
    st_in = schedule.state_in
    carried = (
        None if st_in.roll_deg is None else (st_in.source or schedule.sources[0], st_in.roll_deg)
    )
    counted: dict[int, float] = {}  # scan seconds of the source per day
    for name in schedule.sources:
        source = sc.source(name)
        lo_h = source.min_hours_per_day
        if not lo_h:
            continue
        ground = free.copy()
        if need_tel > 0:
            at = np.sort(np.concatenate([mids - REACH_EDGE_S, mids, mids + REACH_EDGE_S]))
            seen_by = check_times(sc, craft.name, name, horizon.start_utc, at, 0.0, sky=grid.at(at))
            n_seen = np.zeros(at.shape, np.int64)
            for tel in sc.array:
                ok = seen_by[f"ground:{tel.name}"] & seen_by["occultation"]
                if tel.name in spans:
                    ok = ok & np.logical_or.reduce(
                        [(at >= x0) & (at < x1) for x0, x1 in spans[tel.name]], axis=0
                    )
                n_seen += ok
            ground &= (n_seen >= need_tel).reshape(nb, 3).all(axis=1)
        reach = np.zeros(nb, bool)
        for roll in craft.attitude_for(source).roll_states_deg:
            ok = holds(t, float(roll), name)
            window = np.logical_and.reduce([ok[r] for r in rules]) & ~guarded
            linkable = np.zeros(nb, bool)
            for st in stations:
                linkable |= whole_bins(window & ok[f"downlink:{st}"])
            linkable &= ground
            if carried is not None and not (carried[0] == name and _same_roll(carried[1], roll)):
                # Held from the start in the attitude carried in: this one only after the
                # slew to it (the shortest way: rotation angles obey the triangle inequality).
                turn = _eigen_angle_deg(
                    sc.source(carried[0]),
                    carried[1],
                    source,
                    float(roll),
                    craft.attitude.reference_axis,
                )
                linkable &= edges[:-1] >= turn / ops.slew_rate_deg_s + ops.slew_settle_s - EPS_S
            for r0, r1 in _runs(linkable):
                if r1 - r0 >= min_scan_bins:
                    reach[r0:r1] = True
        counted.clear()
        for x in scans:
            if (x.source if x.source in schedule.sources else schedule.sources[0]) != name:
                continue
            ts = np.arange(x.start_s, x.end_s, STEP_S)
            for day, n in zip(*np.unique(horizon.utc_day(ts), return_counts=True), strict=True):
                counted[int(day)] = counted.get(int(day), 0.0) + n * STEP_S
        for day, b0, b1 in days:
            reach_s = float(reach[b0 - lo_bin : b1 - lo_bin].sum() * res)
            need = min(lo_h * 3600, budget_bins * res, reach_s)
            got = counted.get(day, 0.0)
            if got < need - STEP_S:
                report(
                    "sources",
                    float(edges[b0 - lo_bin]),
                    f"{got / 3600:.2f} h of {name} scans on UTC day "
                    f"{date.fromordinal(horizon.start_utc.date().toordinal() + day)}; its "
                    f"min_hours_per_day = {lo_h:g} (of which the day's legal scans reach "
                    f"{reach_s / 3600:.2f} h, daily_budget_h = {ops.daily_budget_h:g})",
                )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs [start, end) of True in a 1-d mask (sample indices as times)."""
    runs = IntervalSet.from_mask(np.arange(mask.size + 1), np.append(mask, False))
    return [(int(a), int(b)) for a, b in runs]


def _merged(pairs: Iterable[tuple[float, float]]) -> list[list[float]]:
    """The union of (start, end) spans as disjoint [start, end] ones, in time order (spans
    that touch, to within ``EPS_S``, join)."""
    out: list[list[float]] = []
    for lo, hi in sorted(pairs):
        if out and lo <= out[-1][1] + EPS_S:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return out


def longest_handover(schedule: Schedule) -> float:
    """The longest pause in a scan's data a handover explains (s): ``handover_gap_s`` in the
    whole bins the planner gives it."""
    ops = schedule.scenario.craft(schedule.spacecraft).operations
    res = schedule.scenario.planner.resolution_s
    return max(ops.handover_gap_s, math.ceil(ops.handover_gap_s / res - 1e-9) * res)


def _check_blocks(
    schedule: Schedule, scans: list[Activity], links: list[Activity], report: Any
) -> None:
    """Data in blocks: spans of link time whose pauses are all shorter than
    calibration_gap_min, each at most record_block_min from its first data to its last,
    across scans too. Inside a scan, a pause is a handover gap (at most handover_gap_s) or
    a calibration gap. Calibration activities lie in a scan, with no link."""
    ops = schedule.scenario.craft(schedule.spacecraft).operations
    assert ops.record_block_min is not None and ops.calibration_gap_min is not None
    block_s, gap_s = ops.record_block_min * 60, ops.calibration_gap_min * 60
    spans = _merged((lk.start_s, lk.end_s) for lk in links)  # link time
    first = spans[0][0] if spans else 0.0
    for (_, a1), (b0, _) in itertools.pairwise([*spans, [math.inf, math.inf]]):
        pause = b0 - a1
        if pause >= gap_s - EPS_S:
            if a1 - first > block_s + EPS_S:
                report(
                    "record_blocks",
                    first,
                    f"recording block of {(a1 - first) / 60:.1f} min without a calibration "
                    f"gap; record_block_min = {ops.record_block_min:g}",
                )
            first = b0
            continue
        same_scan = any(s.start_s - EPS_S <= a1 and b0 <= s.end_s + EPS_S for s in scans)
        if same_scan and pause > longest_handover(schedule) + EPS_S:
            report(
                "record_blocks",
                a1,
                f"{pause:.0f} s without recording inside the scan: longer than a handover gap "
                f"({longest_handover(schedule):.0f} s: handover_gap_s = {ops.handover_gap_s:g} "
                f"in whole bins) and shorter than calibration_gap_min = "
                f"{ops.calibration_gap_min:g}",
            )
    for c in schedule.of_kind("calibration"):
        if not any(s.start_s - EPS_S <= c.start_s and c.end_s <= s.end_s + EPS_S for s in scans):
            report("record_blocks", c.start_s, "calibration gap outside any scan")
        if any(lk.start_s < c.end_s - EPS_S and lk.end_s > c.start_s + EPS_S for lk in links):
            report("record_blocks", c.start_s, "a link carries data during a calibration gap")
        if c.duration_s < gap_s - EPS_S:
            report(
                "record_blocks",
                c.start_s,
                f"calibration gap of {c.duration_s / 60:.1f} min is shorter than "
                f"calibration_gap_min = {ops.calibration_gap_min:g}",
            )


def verdict(violations: list[tuple[str, Violation]], plans: list[Schedule]) -> Verdict:
    """The verdict a manifest records: valid or not, how many violations, the first."""
    first = None
    if violations:
        who, v = violations[0]
        first = f"{who}: {v.rule} at {plans[0].horizon().iso(v.t_s)}: {v.message}"
    return Verdict(valid=not violations, violations=len(violations), first=first)


def _links_in_outages(schedule: Schedule, outages: list[OutageRecord]) -> list[Violation]:
    """Links through a station while plan.json records it out."""
    h = schedule.horizon()
    out = []
    for o in outages:
        lo, hi = h.seconds_since_start(o.start_utc), h.seconds_since_start(o.end_utc)
        for lk in schedule.of_kind("link"):
            if lk.station == o.station and lk.start_s < hi - EPS_S and lk.end_s > lo + EPS_S:
                t = max(lo, lk.start_s)
                out.append(
                    Violation(
                        "link",
                        t,
                        f"link through {o.station} from {h.iso(t)} during its outage "
                        f"{h.iso(lo)} to {h.iso(hi)} (plan.json's outages)",
                    )
                )
    return out


def validate_plan(
    manifest: PlanManifest | None, plans: list[Schedule]
) -> list[tuple[str, Violation]]:
    """A plan of N >= 1 spacecraft: each schedule, and the manifest's space-space figures
    recounted from the schedules' own link sessions (both must take data at once)."""
    # Outages (the manifest records them, and its event lines name them) are not in the
    # embedded scenario.
    outages = manifest is not None and (
        bool(manifest.outages) or any(" outage " in line for line in manifest.events)
    )
    out = [(p.spacecraft, v) for p in plans for v in validate(p, outages=outages)]
    if manifest is None:
        return out
    # What a schedule file says of itself, against what its plan recorded when it was made:
    # the outages, the scenario it embeds (its rules), its replans and a new orbit (which
    # moves the geometry's start).
    made_with = manifest.provenance.scenario_sha256 if manifest.provenance else None
    for p in plans:
        out += [(p.spacecraft, v) for v in _links_in_outages(p, manifest.outages)]
        steering: list[str] = []
        digest = scenario_sha256(p.scenario.model_dump(mode="json"))
        if made_with is not None and digest != made_with:
            steering.append(
                f"the schedule's embedded scenario hashes to {digest[:12]}..., "
                f"plan.json's provenance to {made_with[:12]}...: the rules it would "
                "be checked against are not those it was planned with; plan again"
            )
        replans = len(p.solver.earlier_replans_utc) + (p.solver.replanned_from_utc is not None)
        if replans > sum(bool(REPLANNED.match(line)) for line in manifest.events):
            steering.append(
                f"solver records {replans} replan(s), but plan.json's events hold "
                "fewer: only vlbisched replan sets them"
            )
        if p.geometry_valid_from_s > EPS_S and not any(
            NEW_ORBIT.search(line) for line in manifest.events
        ):
            steering.append(
                f"geometry_valid_from_utc is {p.horizon().iso_ms(p.geometry_valid_from_s)}"
                ", but plan.json's events hold no new orbit: only a replan after one "
                "moves it"
            )
        out += [(p.spacecraft, Violation("steering", 0.0, text)) for text in steering]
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
    """Load a plan folder or schedule file and validate it; a ``schedule.csv`` beside a
    ``schedule.json`` must be the table that file gives (people read the CSV, the checks
    read the JSON)."""
    manifest, plans = load_plan(path)
    out = validate_plan(manifest, plans)
    p = Path(path)
    if p.is_file():
        p = p.parent
    folders = [p / s.spacecraft for s in plans] if manifest is not None else [p]
    for s, folder in zip(plans, folders, strict=True):
        table = folder / "schedule.csv"
        if not table.is_file():
            continue
        written = table.read_text(encoding="utf-8", errors="replace").splitlines()
        given = s.activity_table().to_csv(index=False).splitlines()
        if written != given:
            row = next(
                (i for i, (a, b) in enumerate(zip(written, given, strict=False)) if a != b),
                min(len(written), len(given)),
            )
            out.append(
                (
                    s.spacecraft,
                    Violation(
                        "plan",
                        0.0,
                        f"{table} differs from its schedule.json at line {row + 1}: the CSV "
                        "was edited, or is stale (the checks read schedule.json, from which "
                        "vlbisched writes the CSV)",
                    ),
                )
            )
    return plans, out
