"""A seeded-violation corpus: each case breaks one rule of the shipped reference schedule
(or of a short schedule built from it) and the validator must refuse it, naming the rule
family. The untampered schedule, and tampered ones that stay within the rules, pass.

The independent geometry of the reference day is computed once (the validator caches it per
orbit, stations and horizon), so each case costs only its own checks.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from dataclasses import replace
from datetime import timedelta
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlbisched.core.ephemeris import Horizon
from vlbisched.planning.problem import PlanState
from vlbisched.scenario import Blackout, BodyCone, Scenario, UtcSpan
from vlbisched.schedules.files import ScheduleFile
from vlbisched.schedules.independent import check_times
from vlbisched.schedules.schedule import Activity, Schedule, load_plan, schedule_from_file
from vlbisched.schedules.validate import RULES, validate, validate_plan

from .conftest import ROOT, one_second

REFERENCE = ROOT / "schedules" / "bhex" / "M87-2025-01-01"
minute = 60.0 * one_second
hour = 3600.0 * one_second


@pytest.fixture(scope="module")
def plan() -> tuple[Any, Schedule]:
    manifest, plans = load_plan(REFERENCE)
    return manifest, plans[0]


@pytest.fixture(scope="module")
def base(plan: tuple[Any, Schedule]) -> Schedule:
    return plan[1]


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((REFERENCE / "BHEX" / "schedule.json").read_text())
    return data


def families(s: Schedule) -> set[str]:
    found = validate(s)
    assert all(v.rule in RULES for v in found), found
    return {v.rule for v in found}


# --- how the cases tamper ------------------------------------------------------------
def of(s: Schedule, kind: str, i: int = 0) -> Activity:
    return s.of_kind(kind)[i]


def swap(s: Schedule, old: Activity, *new: Activity) -> Schedule:
    acts = [a for a in s.activities if a is not old] + list(new)
    return replace(s, activities=sorted(acts, key=lambda a: a.start_s))


def add(s: Schedule, *new: Activity) -> Schedule:
    return replace(s, activities=sorted([*s.activities, *new], key=lambda a: a.start_s))


def drop(s: Schedule, kind: str) -> Schedule:
    return replace(s, activities=[a for a in s.activities if a.kind != kind])


def with_craft(s: Schedule, **update: Any) -> Schedule:
    craft = s.scenario.craft(s.spacecraft)
    scenario = s.scenario.model_copy(update={"spacecraft": [craft.model_copy(update=update)]})
    return replace(s, scenario=scenario)


def with_ops(s: Schedule, **update: Any) -> Schedule:
    ops = s.scenario.craft(s.spacecraft).operations
    return with_craft(s, operations=ops.model_copy(update=update))


def scan_hours(s: Schedule) -> float:
    return sum(a.end_s - a.start_s for a in s.of_kind("scan")) / 3600.0


def with_roll(s: Schedule, i: int, roll: float) -> Schedule:
    """Scan ``i`` and its links at another roll."""
    scan = of(s, "scan", i)
    out = []
    for a in s.activities:
        inside = a.kind == "link" and scan.start_s <= a.start_s and a.end_s <= scan.end_s
        out.append(replace(a, roll_deg=roll) if a is scan or inside else a)
    return replace(s, activities=out)


def gap_after_first_scan(s: Schedule) -> tuple[float, float]:
    """The longest idle time between two scans with no activity in it."""
    busy = sorted((a.start_s, a.end_s) for a in s.activities if a.kind != "link")
    gaps = [(a[1], b[0]) for a, b in pairwise(busy) if b[0] > a[1]]
    first_scan = of(s, "scan", 0).start_s
    return max((g for g in gaps if g[0] >= first_scan), key=lambda g: g[1] - g[0])


def roll_before(s: Schedule, t: float) -> float:
    """The roll of the last scan that ends by ``t``."""
    return float([a for a in s.of_kind("scan") if a.end_s <= t][-1].roll_deg or 0.0)


def other_roll(s: Schedule, r: float) -> float:
    return next(x for x in s.scenario.craft(s.spacecraft).attitude.roll_states_deg if x != r)


def slew_pair(s: Schedule, first_s: float) -> Schedule:
    """Out of the roll held in the idle gap and back again."""
    t0, t1 = gap_after_first_scan(s)
    r = roll_before(s, t0)
    other = next(x for x in s.scenario.craft(s.spacecraft).attitude.roll_states_deg if x != r)
    a = Activity("slew", t0 + minute, t0 + minute + first_s, roll_deg=other, from_roll_deg=r)
    b0 = a.end_s + 2 * minute
    b = Activity("slew", b0, b0 + 660.0, roll_deg=r, from_roll_deg=other)
    assert b.end_s < t1
    return add(s, a, b)


def from_file(data: dict[str, Any]) -> Schedule:
    return schedule_from_file(ScheduleFile.model_validate(data), "tampered")


def file_edit(raw: dict[str, Any], edit: Callable[[dict[str, Any]], None]) -> Schedule:
    data = copy.deepcopy(raw)
    edit(data)
    return from_file(data)


def scenario_blackout(s: Schedule, lo: float, hi: float) -> Schedule:
    h = s.horizon()
    span = Blackout(
        start_utc=h.start_utc + timedelta(seconds=lo), end_utc=h.start_utc + timedelta(seconds=hi)
    )
    return with_ops(s, blackouts=[span])


def handover_split(s: Schedule, gap_s: float, other: str | None = None) -> Schedule:
    """The first link split in two with a handover of ``gap_s`` between the halves."""
    link = of(s, "link")
    names = [o.name for o in s.scenario.optical_stations]
    to = other or next(n for n in names if n != link.station)
    mid = 0.5 * (link.start_s + link.end_s)
    first = replace(link, end_s=mid)
    ho = Activity(
        "handover", mid, mid + gap_s, roll_deg=link.roll_deg, station=to, from_station=link.station
    )
    second = replace(link, start_s=mid + gap_s, station=to)
    data = {**s.metrics, "data_hours": s.metrics["data_hours"] - gap_s / hour}
    return replace(swap(s, link, first, ho, second), metrics=data)


# --- the corpus -------------------------------------------------------------------------
CASES: dict[str, tuple[str, Callable[[Schedule], Schedule]]] = {
    # several sources: each scan one of them, source changes timed, the roles
    "scan_of_another_source": (
        "source",
        lambda s: swap(
            with_sources(s, "M87,3C279"), of(s, "scan"), replace(of(s, "scan"), source="SgrA")
        ),
    ),
    "source_change_too_fast": ("slew", lambda s: final_source_change(s, 300.0)),
    "source_change_out_and_back_with_no_scan": ("slew", lambda s: source_change(s, 660.0)),
    # the charge attitude: framed by its turns, each long enough
    "charge_turn_too_short": ("charge", lambda s: charge_in_gap(s, 300.0)),
    "charge_without_turns": ("charge", lambda s: charge_in_gap(s, 660.0, framed=False)),
    "roll_slew_right_after_a_turn_back": ("slew", lambda s: _charge_before_a_roll_slew(s)),
    "scan_while_charging": (
        "overlap",
        lambda s: add(
            charge_in_gap(s, 660.0),
            replace(of(s, "scan", -1), start_s=of(s, "scan", -1).end_s + 30 * minute),
        ),
    ),
    "source_over_its_hours": (
        "sources",
        lambda s: with_sources(s, "M87,3C279", M87={"max_hours_per_day": 1.0}),
    ),
    "source_under_its_minimum": (
        "sources",
        lambda s: without_last_scan(with_sources(s, "M87", M87={"min_hours_per_day": 10.0})),
    ),
    "day_not_opened_by_a_fringe_finder": (
        "sources",
        lambda s: with_sources(s, "M87,3C279", **{"3C279": {"role": "fringe_finder"}}),
    ),
    "target_without_a_calibrator": (
        "sources",
        lambda s: with_sources(
            s, "M87,3C279", {"calibrator_every_h": 2.0}, **{"3C279": {"role": "calibrator"}}
        ),
    ),
    # data needs a link
    "no_link_at_all": ("link", lambda s: drop(s, "link")),
    "scan_without_its_link_and_data_claimed_right": ("link", lambda s: without_link(s, 0)),
    "scan_opening_without_data": ("link", lambda s: link_trimmed(s, start_by=20 * minute)),
    "scan_closing_without_data": ("link", lambda s: link_trimmed(s, end_by=20 * minute)),
    "gap_without_data_longer_than_a_handover": ("link", lambda s: link_paused(s, 10 * minute)),
    "duplicate_link": ("link", lambda s: add(s, of(s, "link"))),
    "overlapping_links": (
        "link",
        lambda s: add(s, replace(of(s, "link"), start_s=of(s, "link").end_s - 30 * minute)),
    ),
    "link_outside_scans": (
        "link",
        lambda s: add(s, replace(of(s, "link"), start_s=30000.0, end_s=31000.0)),
    ),
    "link_unknown_station": (
        "link",
        lambda s: swap(s, of(s, "link"), replace(of(s, "link"), station="Nowhere")),
    ),
    "metrics_claim_more_data": (
        "link",
        lambda s: replace(s, metrics={**s.metrics, "data_hours": s.metrics["data_hours"] + 1}),
    ),
    # source and roll
    "scan_source_changed": (
        "source",
        lambda s: swap(s, of(s, "scan"), replace(of(s, "scan"), source="Sgr A*")),
    ),
    "link_source_changed": (
        "source",
        lambda s: swap(s, of(s, "link"), replace(of(s, "link"), source="Sgr A*")),
    ),
    "scan_roll_not_a_state": ("roll", lambda s: with_roll(s, 0, 90.0)),
    "scan_without_roll": (
        "roll",
        lambda s: swap(s, of(s, "scan"), replace(of(s, "scan"), roll_deg=None)),
    ),
    "link_roll_not_its_scan": (
        "roll",
        lambda s: swap(
            s,
            of(s, "link"),
            replace(of(s, "link"), roll_deg=other_roll(s, float(of(s, "link").roll_deg or 0.0))),
        ),
    ),
    "slew_from_a_foreign_roll": ("roll", lambda s: _foreign_slew(s)),
    # slews
    "slew_610_s_where_660_needed": ("slew", lambda s: first_slew_lasting(s, 610.0)),
    "slews_out_and_back_with_no_scan_between": ("slew", lambda s: slew_pair(s, 660.0)),
    "back_to_back_slews": ("slew", lambda s: _back_to_back(s)),
    "roll_change_without_slew": (
        "slew",
        lambda s: with_roll(s, 1, 180.0 - of(s, "scan", 1).roll_deg),
    ),
    "slew_to_the_same_roll": ("slew", lambda s: _same_roll_slew(s)),
    # steering fields
    "resolution_1e7_hides_slews": ("steering", lambda s: replace(s, resolution_s=1e7)),
    "geometry_valid_from_the_end": (
        "steering",
        lambda s: replace(s, geometry_valid_from_s=s.days * 86400.0),
    ),
    "since_desat_negative": (
        "steering",
        lambda s: replace(s, state_in=PlanState(since_desat_s=-1e6)),
    ),
    "since_desat_beyond_interval": (
        "steering",
        lambda s: replace(s, state_in=PlanState(since_desat_s=13 * hour)),
    ),
    "state_roll_not_a_state": ("steering", lambda s: replace(s, state_in=PlanState(roll_deg=90.0))),
    "state_link_unknown_station": (
        "steering",
        lambda s: replace(s, state_in=PlanState(link_station="Nowhere")),
    ),
    "state_battery_overfull": ("steering", lambda s: replace(s, state_in=PlanState(soc_wh=1e6))),
    # blackouts live in the embedded scenario
    "scan_in_scenario_blackout_activity_deleted": (
        "blackout",
        lambda s: scenario_blackout(s, of(s, "scan").start_s + 600, of(s, "scan").start_s + 1200),
    ),
    "blackout_activity_unknown_to_the_scenario": (
        "blackout",
        lambda s: add(s, Activity("blackout", 30000.0, 31000.0, label="blackout")),
    ),
    # geometry and lengths
    "scan_stretched_past_its_window": (
        "geometry",
        lambda s: swap(
            s, of(s, "scan"), replace(of(s, "scan"), end_s=of(s, "scan").end_s + 3 * hour)
        ),
    ),
    "scan_too_short": (
        "scan_length",
        lambda s: swap(
            s, of(s, "scan"), replace(of(s, "scan"), end_s=of(s, "scan").start_s + 10 * minute)
        ),
    ),
    "scan_longer_than_max": ("scan_length", lambda s: with_ops(s, max_scan_min=60.0)),
    "scan_of_no_time": (
        "scan_length",
        lambda s: add(s, Activity("scan", 30000.0, 30000.0, roll_deg=0.0, source="M87")),
    ),
    "budget_exceeded": ("budget", lambda s: with_ops(s, daily_budget_h=1.0)),
    # desaturations
    "desaturations_dropped": ("desat", lambda s: drop(s, "desaturation")),
    "desaturation_too_short": (
        "desat",
        lambda s: swap(
            s,
            of(s, "desaturation"),
            replace(of(s, "desaturation"), end_s=of(s, "desaturation").start_s + 5 * minute),
        ),
    ),
    "desat_clock_carried_in_runs_out": (
        "desat",
        lambda s: replace(s, state_in=PlanState(since_desat_s=11 * hour)),
    ),
    "desaturation_during_a_scan": (
        "overlap",
        lambda s: add(
            s, Activity("desaturation", of(s, "scan").start_s, of(s, "scan").start_s + 900)
        ),
    ),
    # handovers
    "handover_shorter_than_gap": ("handover", lambda s: handover_split(s, 60.0)),
    "handover_to_the_same_station": (
        "handover",
        lambda s: handover_split(s, 180.0, other=of(s, "link").station),
    ),
    # the rest
    "activity_past_the_horizon": (
        "horizon",
        lambda s: add(s, Activity("desaturation", s.days * 86400.0, s.days * 86400.0 + 900)),
    ),
    "unknown_spacecraft": ("spacecraft", lambda s: replace(s, spacecraft="Nobody")),
    "battery_too_small": ("power", lambda s: _small_battery(s)),
    # the ground array as a partner
    "too_few_ground_telescopes": ("ground", lambda s: with_mission(s, min_ground_telescopes=2)),
    "telescopes_off_their_nights": ("ground", lambda s: _nights_only(s, 0.0, 1 * hour)),
    "recording_block_too_long": (
        "record_blocks",
        lambda s: with_ops(s, record_block_min=60.0, calibration_gap_min=5.0),
    ),
    "pause_neither_handover_nor_calibration": ("record_blocks", lambda s: _paused(s, 300.0)),
    "scan_opening_without_data_between_blocks": (
        "link",
        lambda s: link_trimmed(
            with_ops(s, record_block_min=600.0, calibration_gap_min=10.0), start_by=20 * minute
        ),
    ),
    "calibration_gap_with_data": (
        "record_blocks",
        lambda s: add(
            with_ops(s, record_block_min=600.0, calibration_gap_min=5.0),
            Activity("calibration", of(s, "link").start_s, of(s, "link").start_s + 600),
        ),
    ),
}


def with_mission(s: Schedule, **update: Any) -> Schedule:
    mission = s.scenario.mission.model_copy(update=update)
    return replace(s, scenario=s.scenario.model_copy(update={"mission": mission}))


def _nights_only(s: Schedule, lo: float, hi: float) -> Schedule:
    """Every telescope available from ``lo`` to ``hi`` only, one needed per data bin."""
    h = s.horizon()
    start = h.start_utc
    span = {"start_utc": start + timedelta(seconds=lo), "end_utc": start + timedelta(seconds=hi)}
    tels = [
        t.model_copy(update={"available": [UtcSpan.model_validate(span)]})
        for t in s.scenario.radio_telescopes
    ]
    out = replace(s, scenario=s.scenario.model_copy(update={"radio_telescopes": tels}))
    return with_mission(out, min_ground_telescopes=1)


def _paused(s: Schedule, pause_s: float) -> Schedule:
    """The first link with a pause of ``pause_s`` in its middle, same station, blocks on:
    longer than a handover gap, shorter than a calibration gap."""
    return link_paused(with_ops(s, record_block_min=600.0, calibration_gap_min=10.0), pause_s)


def without_link(s: Schedule, i: int) -> Schedule:
    """Scan ``i`` without its links, the data the metrics claim less theirs."""
    scan = of(s, "scan", i)
    inside = [a for a in s.of_kind("link") if scan.start_s <= a.start_s and a.end_s <= scan.end_s]
    data = s.metrics["data_hours"] - sum(a.duration_s for a in inside) / hour
    kept = [a for a in s.activities if a not in inside]
    return replace(s, activities=kept, metrics={**s.metrics, "data_hours": data})


def link_trimmed(s: Schedule, start_by: float = 0.0, end_by: float = 0.0) -> Schedule:
    """The first link shorter at its start or end, the metrics agreeing."""
    link = of(s, "link")
    short = replace(link, start_s=link.start_s + start_by, end_s=link.end_s - end_by)
    data = s.metrics["data_hours"] - (start_by + end_by) / hour
    return replace(swap(s, link, short), metrics={**s.metrics, "data_hours": data})


def link_paused(s: Schedule, pause_s: float) -> Schedule:
    """The first link with a pause of ``pause_s`` in its middle, on the same station."""
    link = of(s, "link")
    mid = 0.5 * (link.start_s + link.end_s)
    data = {**s.metrics, "data_hours": s.metrics["data_hours"] - pause_s / hour}
    out = swap(s, link, replace(link, end_s=mid), replace(link, start_s=mid + pause_s))
    return replace(out, metrics=data)


def first_slew_lasting(s: Schedule, seconds: float) -> Schedule:
    """The first slew started later so that it lasts ``seconds``, ending where it did."""
    slew = of(s, "slew")
    return swap(s, slew, replace(slew, start_s=slew.end_s - seconds))


def _back_to_back(s: Schedule) -> Schedule:
    """The first slew (roll a to b) as three of the full length, a to b, b to a, a to b, one
    after the other: each slew right, none with a scan before it."""
    slew = of(s, "slew")
    a, b = slew.from_roll_deg, slew.roll_deg
    n = slew.duration_s
    one = replace(slew, start_s=slew.start_s - 2 * n, end_s=slew.start_s - n)
    two = replace(slew, start_s=slew.start_s - n, end_s=slew.start_s, roll_deg=a, from_roll_deg=b)
    return add(s, one, two)


def final_source_change(s: Schedule, seconds: float) -> Schedule:
    """After the last scan, one slew of ``seconds`` from M87 to 3C279 at roll 0."""
    last = s.of_kind("scan")[-1]
    t0 = last.end_s + 10 * minute
    go = Activity("slew", t0, t0 + seconds, roll_deg=0.0, from_roll_deg=last.roll_deg)
    go = replace(go, source="3C279", from_source="M87")
    return add(with_sources(s, "M87,3C279"), go)


def _foreign_slew(s: Schedule) -> Schedule:
    paired = slew_pair(s, 660.0)
    first = of(paired, "slew")
    return swap(paired, first, replace(first, from_roll_deg=90.0))


def _same_roll_slew(s: Schedule) -> Schedule:
    t0, _ = gap_after_first_scan(s)
    r = roll_before(s, t0)
    return add(s, Activity("slew", t0 + minute, t0 + minute + 660, roll_deg=r, from_roll_deg=r))


def with_sources(
    s: Schedule, names: str, planner: dict[str, Any] | None = None, **per: Any
) -> Schedule:
    """The schedule as a plan of the sources ``names`` ("M87,3C279"), with fields of each
    (``per[name] = {...}``) and of the planner changed."""
    sources = [x.model_copy(update=per.get(x.name, {})) for x in s.scenario.sources]
    update: dict[str, Any] = {"sources": sources}
    if planner:
        update["planner"] = s.scenario.planner.model_copy(update=planner)
    return replace(s, source=names, scenario=s.scenario.model_copy(update=update))


def without_last_scan(s: Schedule) -> Schedule:
    """The schedule less its last scan and what lies in it (its links and their data)."""
    last = s.of_kind("scan")[-1]
    inside = [a for a in s.activities if last.start_s <= a.start_s and a.end_s <= last.end_s]
    metrics = {k: v for k, v in s.metrics.items() if k != "data_hours"}
    return replace(s, activities=[a for a in s.activities if a not in inside], metrics=metrics)


def source_change(s: Schedule, seconds: float) -> Schedule:
    """A slew in the idle gap from M87 to 3C279 at roll 0 and back, each ``seconds`` long."""
    t0, t1 = gap_after_first_scan(s)
    r = roll_before(s, t0)
    go = Activity("slew", t0 + minute, t0 + minute + seconds, roll_deg=0.0, from_roll_deg=r)
    go = replace(go, source="3C279", from_source="M87")
    b0 = go.end_s + 2 * minute
    back = Activity("slew", b0, b0 + seconds, roll_deg=r, from_roll_deg=0.0)
    back = replace(back, source="M87", from_source="3C279")
    assert back.end_s < t1
    return add(with_sources(s, "M87,3C279"), go, back)


def charge_in_gap(s: Schedule, turn_s: float, framed: bool = True) -> Schedule:
    """The array turned to the Sun after the last scan, where no slew follows: out, an
    hour's charge, back."""
    last = s.of_kind("scan")[-1]
    t0 = last.end_s
    t1 = min(a.start_s for a in s.activities if a.start_s > t0)
    r = roll_before(s, t0)
    out = Activity("slew", t0 + minute, t0 + minute + turn_s, roll_deg=r, from_roll_deg=r)
    out = replace(out, source="M87", from_source="M87", label="to sun-pointing")
    charge = Activity("charge", out.end_s, out.end_s + hour, roll_deg=r, source="M87")
    back = replace(
        out, start_s=charge.end_s, end_s=charge.end_s + turn_s, label="from sun-pointing"
    )
    assert back.end_s < t1
    return add(s, charge, *([out, back] if framed else []))


def _charge_before_a_roll_slew(s: Schedule) -> Schedule:
    """A charge in the gap before the first roll slew, turned back home: the roll slew then
    follows the turn back with no scan between (the turn back should go on to the roll)."""
    slew = of(s, "slew")
    r = slew.from_roll_deg
    out = Activity("slew", slew.start_s - 2 * hour, slew.start_s - 2 * hour + 660, roll_deg=r)
    out = replace(out, from_roll_deg=r, source="M87", from_source="M87", label="to sun-pointing")
    charge = Activity("charge", out.end_s, slew.start_s - 660, roll_deg=r, source="M87")
    back = replace(out, start_s=charge.end_s, end_s=slew.start_s, label="from sun-pointing")
    return add(s, out, charge, back)


def _small_battery(s: Schedule) -> Schedule:
    craft = s.scenario.craft(s.spacecraft)
    assert craft.power is not None
    bat = craft.power.battery.model_copy(update={"capacity_wh": 200.0})
    power = craft.power.model_copy(update={"battery": bat})
    return with_craft(s, power=power)


def test_the_reference_schedule_passes(base: Schedule) -> None:
    assert validate(base) == []


def test_ground_and_block_rules_it_obeys_pass(base: Schedule) -> None:
    """Controls for the ground-array cases: one telescope per data bin, and blocks of 600
    min (longer than any link) 10 min apart, hold on the reference day."""
    assert validate(with_mission(base, min_ground_telescopes=0)) == []
    blocks = with_ops(base, record_block_min=600.0, calibration_gap_min=10.0)
    assert validate(blocks) == []
    # A handover of 90 s takes two 60 s bins as planned: a 120 s pause is one.
    assert validate(link_paused(with_ops(blocks, handover_gap_s=90.0), 2 * minute)) == []
    assert validate(_nights_only(base, 0.0, base.days * 86400.0)) != []  # 69 bins see none


def test_schedules_within_the_rules_pass(base: Schedule) -> None:
    """Controls for the cases below: a slew of its full length, a blackout outside the
    scans, a desaturation clock inside its range, a pause in the data no longer than a
    handover gap. (No second station sees the reference day's links, so a proper handover
    has no control here: the planner's own handovers, in the replan tests, are.)"""
    assert validate(first_slew_lasting(base, 660.0)) == []
    assert validate(link_paused(base, 2 * minute)) == []
    # Another source in the plan, a timed change of source to it, and roles that the
    # schedule obeys (no fringe finder, a calibrator rule without a calibrator).
    assert validate(with_sources(base, "M87,3C279")) == []
    assert validate(final_source_change(base, 660.0)) == []
    assert validate(charge_in_gap(base, 660.0)) == []
    assert validate(with_sources(base, "M87,3C279", {"calibrator_every_h": 2.0})) == []
    # A minimum the plan meets (the legal scans reach 12 h); with the budget at what the plan
    # scans, a minimum beyond it asks for the budget only.
    scanned = scan_hours(base)
    assert validate(with_sources(base, "M87", M87={"min_hours_per_day": 9.5})) == []
    full = with_ops(base, daily_budget_h=scanned)
    assert validate(with_sources(full, "M87", M87={"min_hours_per_day": 24.0})) == []
    lo, hi = gap_after_first_scan(base)
    assert validate(scenario_blackout(base, lo + minute, hi - minute)) == []
    assert validate(replace(base, state_in=PlanState(since_desat_s=1 * minute))) == []
    # Two overlapping blackouts of the scenario, shown as one activity (their union).
    two = scenario_blackout(base, lo + minute, lo + 20 * minute)
    ops = two.scenario.craft(two.spacecraft).operations
    later = ops.blackouts[0].model_copy(
        update={
            "start_utc": ops.blackouts[0].start_utc + timedelta(minutes=10),
            "end_utc": ops.blackouts[0].end_utc + timedelta(minutes=10),
        }
    )
    two = with_ops(two, blackouts=[*ops.blackouts, later])
    assert validate(add(two, Activity("blackout", lo + minute, lo + 30 * minute))) == []


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_seeded_violation_is_refused(base: Schedule, case: str) -> None:
    family, tamper = CASES[case]
    assert family in families(tamper(base)), case


def test_the_corpus_covers_the_rule_families() -> None:
    assert len(CASES) >= 30
    used = {family for family, _ in CASES.values()}
    assert used <= set(RULES)
    assert len(used) >= 15


# --- cases on the file itself -----------------------------------------------------------
def test_file_fields_that_would_switch_checks_off(raw: dict[str, Any]) -> None:
    assert validate(from_file(raw)) == []

    def end_of_geometry(d: dict[str, Any]) -> None:
        d["geometry_valid_from_utc"] = d["end_utc"]

    def coarse(d: dict[str, Any]) -> None:
        d["resolution_s"] = 1e7

    def no_links(d: dict[str, Any]) -> None:
        d["activities"] = [a for a in d["activities"] if a["kind"] != "link"]

    def replanned_later(d: dict[str, Any]) -> None:
        d["solver"]["replanned_from_utc"] = "2025-01-01T06:00:00Z"
        d["geometry_valid_from_utc"] = "2025-01-01T12:00:00Z"

    for edit, family in (
        (end_of_geometry, "steering"),
        (coarse, "steering"),
        (no_links, "link"),
        (replanned_later, "steering"),
    ):
        assert family in families(file_edit(raw, edit)), edit.__name__


def test_a_battery_record_of_unpaired_times_and_charges_is_refused(
    raw: dict[str, Any], tmp_path: Path
) -> None:
    from vlbisched.errors import ScheduleFileError
    from vlbisched.schedules.schedule import load_schedule

    for edit in (
        lambda soc: soc["wh"].pop(),
        lambda soc: soc["times_utc"].reverse(),
        lambda soc: soc["wh"].__setitem__(0, "12.5"),
    ):
        data = copy.deepcopy(raw)
        edit(data["state_of_charge"])
        path = tmp_path / "schedule.json"
        path.write_text(json.dumps(data))
        with pytest.raises(ScheduleFileError, match="state_of_charge"):
            load_schedule(path)


def test_a_minimum_asks_as_far_as_the_budget_and_the_legal_scans_reach(
    plan: tuple[Any, Schedule], base: Schedule
) -> None:
    # M87's legal scans reach 12 h on the reference day, which scans less. With a 24 h
    # budget a 24 h minimum asks for the 12 h; a minimum of what it scans is met.
    roomy = with_ops(base, daily_budget_h=24.0)
    scanned = scan_hours(base)
    assert validate(with_sources(roomy, "M87", M87={"min_hours_per_day": scanned})) == []
    (v,) = validate(with_sources(roomy, "M87", M87={"min_hours_per_day": 24.0}))
    assert v.rule == "sources" and v.t_s == 0.0
    assert v.message.startswith(f"{scanned:.2f} h of M87 scans on UTC day 2025-01-01; its ")
    assert "min_hours_per_day = 24 (of which the day's legal scans reach 12.00 h" in v.message
    # A plan made with an outage (its manifest's events say so) is not judged on them: the
    # embedded scenario does not hold the outage.
    manifest, _ = plan
    manifest = manifest.model_copy(update={"provenance": None})  # the scenario is changed
    under = without_last_scan(with_sources(base, "M87", M87={"min_hours_per_day": 10.0}))
    assert [v.rule for _, v in validate_plan(manifest, [under])] == ["sources"]
    line = "Perth outage 2025-01-01 09:00 to 2025-01-01 12:00: 180 bins masked"
    told = manifest.model_copy(update={"events": [line]})
    assert validate_plan(told, [under]) == []
    # A replanned schedule is judged only on the days before the replan instant.
    later = base.solver.model_copy(update={"replanned_from_utc": base.horizon().start_utc})
    short = without_last_scan(with_sources(base, "M87", M87={"min_hours_per_day": 10.0}))
    assert validate(replace(short, solver=later)) == []


def test_a_minimum_reaches_only_after_the_slew_from_the_attitude_carried_in(
    base: Schedule,
) -> None:
    # Carried in at roll 0, roll 180's legal scans from 00:00 start after the 11 min slew:
    # 12.00 h less that. A charge carried in leaves its first day's reach unknown: unjudged.
    ask = with_sources(with_ops(base, daily_budget_h=24.0), "M87", M87={"min_hours_per_day": 24.0})
    (v,) = [v for v in validate(replace(ask, state_in=PlanState(0.0))) if v.rule == "sources"]
    assert "legal scans reach 11.82 h" in v.message
    charging = replace(ask, state_in=PlanState(180.0, charging=True))
    assert "sources" not in families(charging)


def test_the_calibrator_clock_carried_in_counts(base: Schedule) -> None:
    # 3C279 a calibrator never scanned: M87's data needs the calibrator scan carried in,
    # which ended at the start (within 24 h of every link), but not within 2 h of the last.
    def roles(every_h: float, since: float | None) -> Schedule:
        s = with_sources(
            base, "M87,3C279", {"calibrator_every_h": every_h}, **{"3C279": {"role": "calibrator"}}
        )
        return replace(s, state_in=replace(s.state_in, since_calibrator_s=since))

    assert families(roles(24.0, None)) == {"sources"}
    assert validate(roles(24.0, 0.0)) == []
    assert families(roles(24.0, 6 * hour)) == {"sources"}  # the last links end after 18 h
    assert families(roles(2.0, 0.0)) == {"sources"}
    assert "steering" in families(roles(24.0, -1.0))


def test_the_geometry_start_moves_only_with_a_new_orbit_in_the_plan(
    plan: tuple[Any, Schedule], raw: dict[str, Any]
) -> None:
    # Both replan fields at the horizon's end would leave every scan unchecked against
    # geometry: a schedule on its own cannot tell, but its plan.json records no new orbit.
    manifest, _ = plan

    def unchecked(d: dict[str, Any]) -> None:
        d["solver"]["replanned_from_utc"] = d["end_utc"]
        d["geometry_valid_from_utc"] = d["end_utc"]

    s = file_edit(raw, unchecked)
    assert validate(s) == []
    found = [v for _, v in validate_plan(manifest, [s])]
    assert {v.rule for v in found} == {"steering"}
    assert any("hold no new orbit" in v.message for v in found)
    lines = [
        "now 2025-01-01T23:00:00Z, frozen until 2025-01-02T00:00:00Z",
        "planned from scratch: a new orbit: the pinned part flew the old one",
    ]
    assert validate_plan(manifest.model_copy(update={"events": lines}), [s]) == []
    # Nor is a replan instant a plan.json without a replan's log sets.
    (v,) = [v for _, v in validate_plan(manifest.model_copy(update={"events": lines[1:]}), [s])]
    assert "records 1 replan(s)" in v.message
    # Scan lengths are no geometry: checked whatever those fields say.
    scan = of(s, "scan")
    short = swap(s, scan, replace(scan, end_s=scan.start_s + 10 * minute))
    assert "scan_length" in families(short)


def test_a_schedule_is_checked_against_the_scenario_it_was_planned_with(
    plan: tuple[Any, Schedule], base: Schedule
) -> None:
    # The rules live in the embedded scenario; plan.json's provenance holds its hash.
    manifest, _ = plan
    relaxed = with_ops(base, min_scan_min=1.0)
    (v,) = [v for _, v in validate_plan(manifest, [relaxed])]
    assert v.rule == "steering" and "embedded scenario hashes to" in v.message
    assert validate(relaxed) == []


def test_a_csv_that_is_not_its_schedule_is_refused(tmp_path: Path) -> None:
    import shutil

    from vlbisched.schedules.validate import validate_path

    folder = tmp_path / "plan"
    shutil.copytree(REFERENCE, folder)
    assert validate_path(folder)[1] == []
    table = folder / "BHEX" / "schedule.csv"
    table.write_text(table.read_text().replace("Haleakala", "Goldstone", 1))
    ((who, v),) = validate_path(folder)[1]
    assert who == "BHEX" and v.rule == "plan" and "schedule.csv differs" in v.message
    table.unlink()  # the JSON stands alone
    assert validate_path(folder)[1] == []


def test_a_replan_may_move_the_geometry_start_to_its_instant(raw: dict[str, Any]) -> None:
    def replanned(d: dict[str, Any]) -> None:
        d["solver"]["replanned_from_utc"] = "2025-01-01T06:00:00Z"
        d["geometry_valid_from_utc"] = "2025-01-01T06:00:00Z"

    assert validate(file_edit(raw, replanned)) == []


def test_a_link_through_a_station_out_in_plan_json_is_refused(
    plan: tuple[Any, Schedule],
) -> None:
    # The 09:39 to 12:41 scan links through LaSilla; an outage from 12:00 meets it, one that
    # ends at 09:39 and another station's do not.
    from vlbisched.schedules.files import OutageRecord

    manifest, s = plan
    h = s.horizon()

    def out(station: str, lo_h: float, hi_h: float) -> OutageRecord:
        return OutageRecord(
            station=station,
            start_utc=h.start_utc + timedelta(hours=lo_h),
            end_utc=h.start_utc + timedelta(hours=hi_h),
        )

    clear = [out("LaSilla", 8.0, 9.65), out("Perth", 9.0, 13.0)]
    assert validate_plan(manifest.model_copy(update={"outages": clear}), [s]) == []
    told = manifest.model_copy(update={"outages": [*clear, out("LaSilla", 12.0, 13.0)]})
    ((_, v),) = validate_plan(told, [s])
    assert v.rule == "link" and v.t_s == 12 * hour and "LaSilla" in v.message


def test_a_wrong_manifest_is_refused(plan: tuple[Any, Schedule]) -> None:
    manifest, s = plan
    assert validate_plan(manifest, [s]) == []
    wrong = manifest.model_copy(update={"spacecraft": ["BHEX", "Other"]})
    assert {v.rule for _, v in validate_plan(wrong, [s])} == {"plan"}


# --- thermal recovery, with the Earth exit carried in from before the horizon ----------
def _wide_earth_cone(s: Schedule) -> Scenario:
    """The reference scenario with a wide antenna Earth cone, so that the Earth enters it
    once an orbit (the shipped cone never sees it on this day)."""
    craft = s.scenario.craft(s.spacecraft)
    antenna = craft.antenna.model_copy(
        update={"earth": BodyCone(angle_deg=75.0, measured_from="limb")}
    )
    return s.scenario.model_copy(
        update={"spacecraft": [craft.model_copy(update={"antenna": antenna})]}
    )


@pytest.fixture(scope="module")
def earth_exit(base: Schedule) -> tuple[Scenario, float, float]:
    """An exit of the Earth from the antenna cone and how long it then stays out, found at
    10 s by the validator's own geometry."""
    scenario = _wide_earth_cone(base)
    h = base.horizon()
    t = np.arange(0.0, h.duration_s, 10.0)
    out = check_times(scenario, base.spacecraft, base.source, h.start_utc, t, 0.0)
    clear = out["antenna_earth"]
    exits = np.flatnonzero(~clear[:-1] & clear[1:]) + 1
    assert exits.size, "the wide cone must see the Earth come and go"
    for i in exits:
        entries = np.flatnonzero(~clear[i:])
        stays = (entries[0] if entries.size else clear.size - i) * 10.0
        if stays > 2 * hour:
            return scenario, float(t[i]), float(stays)
    raise AssertionError("no exit followed by two hours clear")


def _short_schedule(base: Schedule, scenario: Scenario, start_s: float) -> Schedule:
    """A one-hour schedule from ``start_s`` of the reference day: one 40 min scan at its
    start, linked through the station that carries the reference's first link."""
    start = base.horizon().start_utc + timedelta(seconds=start_s)
    roll = of(base, "scan").roll_deg
    scan = Activity("scan", 0.0, 40 * minute, roll_deg=roll, source=base.source)
    link = replace(scan, kind="link", station=of(base, "link").station)
    return replace(
        base,
        scenario=scenario,
        start_utc=Horizon(start, 1.0).iso(0.0),
        days=1 / 24,
        activities=[scan, link],
        metrics={},
        state_in=PlanState(),
    )


def test_thermal_recovery_counts_the_earth_exit_before_the_horizon(
    base: Schedule, earth_exit: tuple[Scenario, float, float]
) -> None:
    scenario, exit_s, _ = earth_exit
    guard = scenario.craft(base.spacecraft).operations.thermal_recovery_min * minute
    early = validate(_short_schedule(base, scenario, exit_s + 5 * minute))
    thermal = [v for v in early if v.rule == "thermal"]
    assert thermal and "before the horizon" in thermal[0].message
    late = validate(_short_schedule(base, scenario, exit_s + guard + 5 * minute))
    assert "thermal" not in {v.rule for v in late}


def test_thermal_recovery_inside_the_horizon(
    base: Schedule, earth_exit: tuple[Scenario, float, float]
) -> None:
    scenario, exit_s, _ = earth_exit
    s = _short_schedule(base, scenario, exit_s - 10 * minute)
    moved = [replace(a, start_s=15 * minute, end_s=55 * minute) for a in s.activities]
    found = [v for v in validate(replace(s, activities=moved)) if v.rule == "thermal"]
    assert found and "before the horizon" not in found[0].message


def test_the_planner_keeps_the_guard_after_an_exit_before_the_horizon(
    base: Schedule, earth_exit: tuple[Scenario, float, float]
) -> None:
    """Planner and validator agree on the Earth exit carried in: a horizon that starts
    5 min after an exit blocks scans for the rest of the guard, and its plan is valid."""
    from vlbisched.pipeline import PlanRequest, plan_horizon

    scenario, exit_s, _ = earth_exit
    guard = scenario.craft(base.spacecraft).operations.thermal_recovery_min * minute
    start = base.horizon().start_utc + timedelta(seconds=exit_s + 5 * minute)
    request = PlanRequest(scenario, base.source, start, 2 / 24, planner="greedy")
    planned = plan_horizon(request)
    assert planned.valid, planned.violations
    blocked = planned.problems[0].thermal_guard
    assert blocked.starts[0] == 0.0
    # The planner finds the exit by its own route: within the validator's 10 s sampling.
    assert abs(blocked.ends[0] - (guard - 5 * minute)) <= 10 * one_second
    assert all(a.start_s >= blocked.ends[0] for a in planned.schedules[0].of_kind("scan"))


def test_blackouts_of_every_origin_live_in_the_embedded_scenario(base: Schedule) -> None:
    """plan --blackout and blackout or safe-mode events end up in the scenario a schedule
    embeds: deleting the blackout activities does not hide them from the validator."""
    from vlbisched.pipeline import PlanRequest, plan_horizon
    from vlbisched.planning.events import parse_event, with_events

    h = base.horizon()
    scan = of(base, "scan")
    lo = h.start_utc + timedelta(seconds=scan.start_s + 10 * minute)
    hi = lo + timedelta(minutes=20)
    start = h.start_utc + timedelta(seconds=scan.start_s - 10 * minute)
    request = PlanRequest(
        base.scenario, base.source, start, 1 / 24, blackouts=((lo, hi),), planner="greedy"
    )
    planned = plan_horizon(request)
    assert planned.valid, planned.violations
    s = planned.schedules[0]
    spans = s.scenario.craft(s.spacecraft).operations.blackouts
    assert [(b.start_utc, b.end_utc) for b in spans] == [(lo, hi)]
    # A scan across the blackout, its activity deleted: still refused.
    t_lo = s.horizon().seconds_since_start(lo)
    inside = Activity("scan", t_lo - minute, t_lo + 40 * minute, roll_deg=scan.roll_deg)
    tampered = drop(add(s, replace(inside, source=s.source)), "blackout")
    assert "blackout" in families(tampered)

    text = (
        "{kind='safe_mode', start_utc=2025-01-01T03:00:00Z, end_utc=2025-01-01T04:00:00Z}",
        "{kind='blackout', label='burn', start_utc=2025-01-01T05:00:00Z, "
        "end_utc=2025-01-01T05:30:00Z}",
    )
    events = [parse_event(t, base.scenario) for t in text]
    once = with_events(base.scenario, events)
    labels = [b.label for b in once.craft(base.spacecraft).operations.blackouts]
    assert labels == ["safe mode", "burn"]
    again = with_events(once, events)  # a replan of a replan adds nothing twice
    assert again.craft(base.spacecraft).operations.blackouts == (
        once.craft(base.spacecraft).operations.blackouts
    )


def test_a_charge_at_the_start_needs_one_carried_in(base: Schedule) -> None:
    """The reference day less its first scan, the array at the Sun from the start at that
    scan's roll and turned back before the first slew: refused unless the state carried in
    is that charge (``state_in.charging`` at that roll), and refused when it names another
    roll; a charge carried in must be held from the start or turned back from at once."""
    first = base.of_kind("scan")[0]
    assert first.start_s == 0.0 and first.roll_deg is not None
    inside = [a for a in base.activities if a.start_s < first.end_s and a.kind != "blackout"]
    metrics = {k: v for k, v in base.metrics.items() if k != "data_hours"}
    rest = replace(
        base, activities=[a for a in base.activities if a not in inside], metrics=metrics
    )
    r = first.roll_deg
    slew = rest.of_kind("slew")[0]
    assert slew.from_roll_deg in (None, r)
    # The turn back goes on to the next scan's roll in one slew (no slew follows a slew
    # before a scan): the turn home and the half turn on, 660 s + 360 s.
    back = Activity(
        "slew",
        slew.end_s - 1020.0,
        slew.end_s,
        roll_deg=slew.roll_deg,
        from_roll_deg=r,
        source="M87",
        from_source="M87",
        label="from sun-pointing",
    )
    charge = Activity("charge", 0.0, back.start_s, roll_deg=r, source="M87")
    opened = add(swap(rest, slew), charge, back)
    assert "charge" in families(opened)
    carried = replace(opened, state_in=replace(opened.state_in, roll_deg=r, charging=True))
    assert validate(carried) == []
    other = replace(carried, state_in=replace(carried.state_in, roll_deg=(r + 180.0) % 360))
    assert "charge" in families(other)
    bare = replace(base, state_in=replace(base.state_in, roll_deg=r, charging=True))
    assert "charge" in families(bare)


def test_a_turn_back_from_the_sun_may_end_at_the_other_roll(bhex: Scenario) -> None:
    """3C 279 on 2025-01-10 (1 s of search from greedy's plan) reaches its cell bound of
    205 with a charge in each of its two gaps that change roll. The charge before the
    14:58 scan at roll 0 turned from roll 180, and turns back to roll 0 in one slew as long
    as the turn and the roll slew together. Valid as planned; at 8 minutes, less than the
    half turn on alone needs (6 min at 0.5 deg/s plus the 5 min settle), it is refused,
    naming the charge rule and the angle on; named at roll 180 while the scan is at roll 0,
    refused too, as are a charge named at roll 0 as if the spacecraft held it (turned back in
    the turn's time alone) and a turn back naming another source."""
    from vlbisched.pipeline import PlanRequest, plan_horizon

    request = PlanRequest(bhex, "3C279", "2025-01-10", 1.0, time_limit_s=1.0, power_cost=False)
    plan = plan_horizon(request)
    # A charge in each gap that changes roll: the bound, proven at once.
    assert plan.result.phases[0]["status"] == "OPTIMAL" and plan.result.objective == 205.0
    s = plan.schedules[0]
    assert validate(s) == []
    (back,) = [
        a
        for a in s.of_kind("slew")
        if a.label == "from sun-pointing"
        and a.roll_deg != a.from_roll_deg
        and a.end_s == 14 * hour + 58 * minute
    ]
    (charge,) = [c for c in s.of_kind("charge") if c.end_s == back.start_s]
    assert charge.roll_deg == back.from_roll_deg
    short = replace(back, start_s=back.end_s - 8 * minute)
    longer = replace(charge, end_s=short.start_s)
    cut = replace(
        s, activities=[longer if a is charge else short if a is back else a for a in s.activities]
    )
    found = validate(cut)
    assert {v.rule for v in found} == {"charge"} and "deg on" in found[0].message
    home = replace(back, roll_deg=back.from_roll_deg)
    named = replace(s, activities=[home if a is back else a for a in s.activities])
    assert "slew" in families(named)
    # The charge named at the next scan's roll, as if the spacecraft held it, and turned
    # back home in the turn's time: the roll would change for nothing.
    (out,) = [
        a for a in s.of_kind("slew") if a.label == "to sun-pointing" and a.end_s == charge.start_s
    ]
    r = back.roll_deg
    fake = {
        id(out): replace(out, from_roll_deg=r, roll_deg=r),
        id(charge): replace(charge, roll_deg=r, end_s=back.end_s - 11 * minute),
        id(back): replace(back, from_roll_deg=r, start_s=back.end_s - 11 * minute),
    }
    faked = replace(s, activities=[fake.get(id(a), a) for a in s.activities])
    assert "charge" in families(faked)
    other = replace(
        s, activities=[replace(a, source="M87") if a is back else a for a in s.activities]
    )
    assert "source" in families(other)
