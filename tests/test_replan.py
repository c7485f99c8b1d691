"""Replanning after events: outages, new orbits, the freeze point, determinism, repair
against from scratch, the thermal state carried."""

from __future__ import annotations

import copy
import itertools
import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from vlbisched.cli import main
from vlbisched.errors import OrbitDataError, VlbischedError
from vlbisched.operations.replan import (
    REPAIR_LIMIT_S,
    _state_at,
    decisions_of,
    diff,
    parse_duration,
    replan,
)
from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.planning.events import event_time, load_events, parse_event
from vlbisched.scenario import load_scenario
from vlbisched.schedules.files import PlanManifest, ReplanFile, read_model
from vlbisched.schedules.schedule import load_plan, load_schedule
from vlbisched.schedules.validate import validate, validate_plan

from .conftest import BHEX, REFERENCE, SHORT_LIMIT_S

NOW = datetime(2025, 1, 1, 8, 0, tzinfo=UTC)
OUTAGE = (
    '{kind="station_outage", station="Achaea", start_utc=2025-01-01T14:00:00Z, '
    "end_utc=2025-01-01T16:00:00Z}"
)


def new_orbit_file(path: Path, day: str, valid_from: str = "10:00") -> None:
    """An events file of one new orbit (a polar one, epoch 0h of ``day``) valid from
    ``valid_from`` that day."""
    path.write_text(
        f'[[events]]\nkind = "new_orbit"\nvalid_from_utc = {day}T{valid_from}:00Z\n'
        f'[events.orbit]\nkind = "kepler"\nepoch_utc = {day}T00:00:00Z\n'
        "semi_major_axis_km = 26563.88\neccentricity = 0.001\ninclination_deg = 90.0\n"
        "raan_deg = 247.7\narg_perigee_deg = 0.0\ntrue_anomaly_deg = 40.0\n"
    )


def frozen(schedule, until_s: float) -> list:  # type: ignore[no-untyped-def]
    return [a for a in schedule.activities if a.start_s < until_s and a.kind != "blackout"]


@pytest.fixture(scope="module")
def outage_replan():  # type: ignore[no-untyped-def]
    s = load_schedule(REFERENCE)
    events = [parse_event(OUTAGE, s.scenario, (s.horizon().start_utc, s.horizon().end_utc))]
    return s, events, replan(s, events, NOW, 2 * 3600, time_limit_s=SHORT_LIMIT_S)


def test_outage_moves_the_link_and_the_plan_stays_valid(outage_replan) -> None:  # type: ignore[no-untyped-def]
    old, _, (new, changes, log) = outage_replan
    h = new.horizon()
    lo, hi = (
        h.seconds_since_start(datetime(2025, 1, 1, 14, tzinfo=UTC)),
        h.seconds_since_start(datetime(2025, 1, 1, 16, tzinfo=UTC)),
    )
    # No link through Achaea during its outage any more; there was one before.
    assert any(
        a.station == "Achaea" and a.start_s < hi and a.end_s > lo for a in old.of_kind("link")
    )
    assert not any(
        a.station == "Achaea" and a.start_s < hi - 1e-3 and a.end_s > lo + 1e-3
        for a in new.of_kind("link")
    )
    assert validate(new) == []
    assert any(c.kind == "link" and "Achaea outage" in c.reason for c in changes)
    assert any("masked" in line for line in log)


def test_a_change_names_only_the_events_that_met_the_old_plan(outage_replan) -> None:  # type: ignore[no-untyped-def]
    """At the time of the Achaea outage (14:00 to 16:00), other events: a Perth outage
    (the old plan linked through Achaea then), outages of SPT (never sees M87 that day) and
    ALMA (sees it only while the old plan did not scan), and another spacecraft's safe
    mode met nothing the old plan did, so no change names them. LMT, seeing M87 in the
    scan from 15:33, and this spacecraft's safe mode are named."""
    old, events, (new, _, _) = outage_replan
    span = (old.horizon().start_utc, old.horizon().end_utc)
    at_two = "start_utc=2025-01-01T14:00:00Z, end_utc=2025-01-01T16:00:00Z"
    others = [
        parse_event(text, old.scenario, span)
        for text in (
            *(
                f'{{kind="station_outage", station="{name}", {at_two}}}'
                for name in ("Perth", "SPT", "ALMA", "LMT")
            ),
            f'{{kind="safe_mode", {at_two}}}',
        )
    ]
    theirs = others[-1].model_copy(update={"spacecraft": "BHEX-2"})
    reasons = " ".join(c.reason for c in diff(old, new, [*events, *others, theirs]))
    assert "Achaea outage" in reasons and "LMT outage" in reasons
    assert not any(f"{name} outage" in reasons for name in ("Perth", "SPT", "ALMA")), reasons
    assert reasons.count("safe mode") == len(diff(old, new, [*events, *others]))


def _without(schedule, scan):  # type: ignore[no-untyped-def]
    """The schedule with ``scan`` removed, as a replan that dropped it would leave it."""
    new = copy.copy(schedule)
    new.activities = [a for a in schedule.activities if a is not scan]
    return new


def test_a_telescope_outage_is_named_where_the_old_plan_saw_through_it(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """On the reference day, without its 15:33 scan: an LMT outage of one minute off the bin
    grid (15:33:31 to 15:34:29) masks two bins of that scan, so it is named; where the
    geometry cannot be computed again, any scan the outage overlaps names it."""
    old = load_schedule(REFERENCE)
    scan = next(a for a in old.of_kind("scan") if a.start_s == 15 * 3600 + 33 * 60)
    new = _without(old, scan)
    span = (old.horizon().start_utc, old.horizon().end_utc)
    times = "start_utc=2025-01-01T15:33:31Z, end_utc=2025-01-01T15:34:29Z"
    short = [
        parse_event(f'{{kind="station_outage", station="{n}", {times}}}', old.scenario, span)
        for n in ("LMT", "SPT")
    ]
    reasons = " ".join(c.reason for c in diff(old, new, short))
    assert "LMT outage" in reasons and "SPT outage" not in reasons
    import vlbisched.operations.replan as rp

    def gone(*a, **k):  # type: ignore[no-untyped-def]
        raise OrbitDataError("no such OEM file")

    monkeypatch.setattr(rp, "compute_timeline", gone)
    assert "SPT outage" in " ".join(c.reason for c in diff(old, new, short))


def test_a_telescope_outage_counts_for_the_source_it_sees(bhex) -> None:  # type: ignore[no-untyped-def]
    """With two sources, an outage of a telescope that sees only the other source during a
    scan does not explain that scan's change; one that sees the scan's own source does."""
    from vlbisched.operations.replan import _telescopes_seen

    plan = plan_horizon(PlanRequest(bhex, "M87,SgrA", "2025-03-20", 1.0, planner="greedy"))
    old = plan.schedules[0]
    seen = _telescopes_seen(old)
    assert seen is not None
    res, h = old.resolution_s, old.horizon()
    for scan in old.of_kind("scan"):
        inside = slice(round(scan.start_s / res), round(scan.end_s / res))
        other = next(n for n in old.sources if n != scan.source)
        blind = [
            t
            for (n, t), v in seen.items()
            if n == other
            and v[inside].any()
            and not seen.get((scan.source, t), np.zeros(1, bool))[inside].any()
        ]
        sighted = [t for (n, t), v in seen.items() if n == scan.source and v[inside].any()]
        if blind and sighted:
            break
    else:
        pytest.fail("no scan with a telescope of each kind")
    span = (h.start_utc, h.end_utc)
    times = f"start_utc={h.iso(scan.start_s)}, end_utc={h.iso(scan.end_s)}"
    events = [
        parse_event(f'{{kind="station_outage", station="{t}", {times}}}', old.scenario, span)
        for t in (blind[0], sighted[0])
    ]
    reasons = [c.reason for c in diff(old, _without(old, scan), events) if c.kind == "scan"]
    assert reasons and all(f"{sighted[0]} outage" in r for r in reasons)
    assert not any(f"{blind[0]} outage" in r for r in reasons), reasons


def test_frozen_activities_are_kept_exactly(outage_replan) -> None:  # type: ignore[no-untyped-def]
    old, _, (new, _, _) = outage_replan
    until = 10 * 3600.0
    assert frozen(new, until) == frozen(old, until)


@pytest.fixture(scope="module")
def scratch_replan(outage_replan):  # type: ignore[no-untyped-def]
    old, events, _ = outage_replan
    return replan(old, events, NOW, 2 * 3600, time_limit_s=1.0, repair=False)


def test_repair_keeps_the_prefix_byte_for_byte(outage_replan) -> None:  # type: ignore[no-untyped-def]
    old, _, done = outage_replan
    new = done.schedule
    assert done.method == "repair" and done.why is None
    t = new.solver.replanned_from_utc
    assert t is not None
    before = [a for a in old.to_file().activities if a.start_utc < t and a.kind != "blackout"]
    after = [a for a in new.to_file().activities if a.start_utc < t and a.kind != "blackout"]
    assert before and after == before
    assert validate(new) == []


def test_a_repair_does_not_search_the_scan_edges(outage_replan) -> None:  # type: ignore[no-untyped-def]
    # The reference day's repair stops its tie-break within the gap: the edge search, which
    # proves it, cost 2 s of a repair that must take about 1 s.
    _, _, done = outage_replan
    tie = done.schedule.solver.phases[-1]
    assert done.method == "repair" and "proof" in tie and "edge_search" not in tie


def test_repair_reaches_the_from_scratch_objective(outage_replan, scratch_replan) -> None:  # type: ignore[no-untyped-def]
    """The day's weighted cells, counted once over the whole day: the repair knows the
    cells the kept part took, from scratch counts them again in the rest."""
    _, _, done = outage_replan
    assert scratch_replan.method == "from scratch" and "not asked" in (scratch_replan.why or "")
    assert validate(scratch_replan.schedule) == []
    repaired = done.schedule.metrics["weighted_cells"]
    assert repaired >= scratch_replan.schedule.metrics["weighted_cells"]

    # Within the repair's limit (a phase the hint proves costs no search).
    work = sum(ph.get("deterministic_time_s", 0.0) for ph in done.schedule.solver.phases)
    assert work <= 1.5 * REPAIR_LIMIT_S


@pytest.mark.parametrize(
    ("event", "moved"),
    [
        # The roll-0 scan loses its start: it starts later, its slew after the safe mode.
        (
            '{kind="safe_mode", start_utc=2025-01-01T15:00:00Z, end_utc=2025-01-01T17:00:00Z}',
            "slew",
        ),
        # The evening desaturation falls in the blackout: it moves before it.
        (
            '{kind="blackout", start_utc=2025-01-01T21:00:00Z, end_utc=2025-01-01T22:00:00Z}',
            "desaturation",
        ),
    ],
)
def test_a_repair_cuts_the_old_plan_to_fit_the_event(event: str, moved: str) -> None:
    s = load_schedule(REFERENCE)
    events = [parse_event(event, s.scenario, (s.horizon().start_utc, s.horizon().end_utc))]
    done = replan(s, events, NOW, 2 * 3600)
    assert done.method == "repair", done.why
    assert validate(done.schedule) == []
    e = events[0]
    lo = done.schedule.horizon().seconds_since_start(e.start_utc)
    hi = done.schedule.horizon().seconds_since_start(e.end_utc)
    kept = [a for a in s.of_kind(moved) if lo - 3600 < a.start_s < hi]
    now = [a for a in done.schedule.of_kind(moved) if lo - 3600 < a.start_s < hi + 3600]
    assert kept and now and all(a.end_s <= lo or a.start_s >= hi for a in now)
    # As many scan hours as the budget and the windows allow: no less than before the
    # event, less what it blocks.
    assert done.schedule.metrics["scan_hours"] >= s.metrics["scan_hours"] - (hi - lo) / 3600


def test_a_repair_that_cannot_hold_falls_back_to_from_scratch(monkeypatch, outage_replan) -> None:  # type: ignore[no-untyped-def]
    """Where no repair holds, the rest is planned from scratch, and the replan says why;
    what is frozen stays."""
    import vlbisched.operations.replan as rp

    s, events, _ = outage_replan
    monkeypatch.setattr(rp, "_repair", lambda *a, **k: (None, "the repair found no plan (test)"))
    done = replan(s, events, NOW, 2 * 3600, time_limit_s=SHORT_LIMIT_S)
    assert done.method == "from scratch"
    assert done.why == "the repair found no plan (test)"
    assert any("planned from scratch" in line for line in done.log)
    until = 10 * 3600.0
    assert frozen(done.schedule, until) == frozen(s, until)
    assert validate(done.schedule) == []


def _at_ten(event: str) -> tuple:  # type: ignore[type-arg]
    """The reference day replanned at 10:00, frozen for an hour (the 09:39 to 12:41 scan,
    under way, is committed), for one event."""
    s = load_schedule(REFERENCE)
    e = parse_event(event, s.scenario, (s.horizon().start_utc, s.horizon().end_utc))
    return s, replan(s, [e], datetime(2025, 1, 1, 10, tzinfo=UTC), 3600)


@pytest.mark.parametrize(
    "event",
    [
        '{kind="safe_mode", start_utc=2025-01-01T12:00:00Z, end_utc=2025-01-01T13:00:00Z}',
        '{kind="station_outage", station="LaSilla", start_utc=2025-01-01T12:00:00Z, '
        "end_utc=2025-01-01T13:00:00Z}",
    ],
)
def test_an_event_inside_a_committed_scan_ends_it_there(event: str) -> None:
    """The freeze keeps commands, not what an event stops: the committed scan (and its
    LaSilla link) ends at 12:00, and the rest is replanned from there."""
    old, done = _at_ten(event)
    assert validate(done.schedule) == []
    h = old.horizon()
    noon = h.seconds_since_start(datetime(2025, 1, 1, 12, tzinfo=UTC))
    scan = next(a for a in done.schedule.of_kind("scan") if a.start_s == 9 * 3600 + 39 * 60)
    assert scan.end_s == noon
    assert not any(
        a.station == "LaSilla" and a.start_s < noon + 3600 and a.end_s > noon
        for a in done.schedule.of_kind("link")
    )
    assert any("ends at 2025-01-01T12:00:00Z" in line for line in done.log)
    assert done.schedule.solver.replanned_from_utc == datetime(2025, 1, 1, 12, tzinfo=UTC)


def test_an_event_over_before_the_freeze_point_still_ends_the_committed_scan() -> None:
    """A safe mode from 10:15 to 10:45, inside the frozen hour: the committed scan stops at
    10:15, is recorded so (moved, not removed), and the rest takes up the pass again at the
    freeze point, as a repair (the second phase's fill may not touch the pinned bins)."""
    _, done = _at_ten(
        '{kind="safe_mode", start_utc=2025-01-01T10:15:00Z, end_utc=2025-01-01T10:45:00Z}'
    )
    assert done.method == "repair", done.why
    assert validate(done.schedule) == []
    assert done.events and done.events[0].kind == "safe_mode"
    scans = [(a.start_s / 3600, a.end_s / 3600) for a in done.schedule.of_kind("scan")]
    assert (9.65, 10.25) in scans and any(lo == 11.0 for lo, _ in scans)
    assert any(b.label == "safe mode" for b in done.schedule.of_kind("blackout"))
    moved = [c for c in done.changes if c.kind == "scan" and c.change == "moved"]
    assert moved and moved[0].new == (9.65 * 3600, 10.25 * 3600)


def test_a_repair_takes_up_the_pass_an_event_stopped() -> None:
    # Stopped at 10:30 by an hour's safe mode, the LaSilla pass goes on after it.
    _, done = _at_ten(
        '{kind="safe_mode", start_utc=2025-01-01T10:30:00Z, end_utc=2025-01-01T11:30:00Z}'
    )
    assert done.method == "repair" and validate(done.schedule) == []
    assert any(
        a.station == "LaSilla" and a.start_s == 11.5 * 3600 for a in done.schedule.of_kind("link")
    )


@pytest.mark.parametrize("repair", [True, False])
def test_overlapping_safe_modes_make_one_blackout_as_in_a_plan(repair: bool) -> None:
    """Two safe modes that overlap (12:00 to 13:00 and 12:30 to 13:30) are one blackout,
    12:00 to 13:30, in the replanned schedule, repaired or planned from scratch, as in a
    plan of the same scenario."""
    done = _replan_reference(
        [
            '{kind="safe_mode", start_utc=2025-01-01T12:00:00Z, end_utc=2025-01-01T13:00:00Z}',
            '{kind="safe_mode", start_utc=2025-01-01T12:30:00Z, end_utc=2025-01-01T13:30:00Z}',
        ],
        "2025-01-01T10:00:00",
        1.0,
        repair=repair,
        time_limit_s=SHORT_LIMIT_S,
    )
    assert done.method == ("repair" if repair else "from scratch"), done.why
    spans = [(b.start_s / 3600, b.end_s / 3600, b.label) for b in done.schedule.of_kind("blackout")]
    assert spans == [(12.0, 13.5, "safe mode")], spans
    assert validate(done.schedule) == []


def test_a_cut_that_reaches_the_end_of_the_horizon_is_its_own_plan() -> None:
    s = load_schedule(REFERENCE)
    e = parse_event(
        '{kind="station_outage", station="Achaea", start_utc=2025-01-01T16:00:00Z, '
        "end_utc=2025-01-02T00:00:00Z}",
        s.scenario,
        (s.horizon().start_utc, s.horizon().end_utc),
    )
    done = replan(s, [e], datetime(2025, 1, 1, 15, 40, tzinfo=UTC), 9 * 3600)
    assert validate(done.schedule) == []
    assert not any(a.start_s > 15 * 3600 for a in done.schedule.of_kind("scan"))
    assert {c.change for c in done.changes} == {"removed"} and done.events == (e,)
    assert done.schedule.metrics["scan_hours"] < s.metrics["scan_hours"]


def _replan_reference(events: list[str], now: str, freeze_h: float, **kw):  # type: ignore[no-untyped-def]
    s = load_schedule(REFERENCE)
    span = (s.horizon().start_utc, s.horizon().end_utc)
    es = sorted((parse_event(e, s.scenario, span) for e in events), key=event_time)
    at = datetime.fromisoformat(now).replace(tzinfo=UTC)
    return replan(s, es, at, freeze_h * 3600, **kw)


SAFE_0945 = '{kind="safe_mode", start_utc=2025-01-01T09:45:00Z, end_utc=2025-01-01T10:05:00Z}'
LASILLA_1030 = (
    '{kind="station_outage", station="LaSilla", start_utc=2025-01-01T10:30:00Z, '
    "end_utc=2025-01-01T13:00:00Z}"
)


def test_a_safe_mode_between_two_committed_slews_drops_the_scan_between_them() -> None:
    # The 04:09 scan, stopped at 04:15, is dropped; its slew and the 09:28 one stay, a
    # blackout between them as the scan was.
    done = _replan_reference(
        ['{kind="safe_mode", start_utc=2025-01-01T04:15:00Z, end_utc=2025-01-01T04:40:00Z}'],
        "2025-01-01T04:00",
        6.0,
    )
    assert validate(done.schedule) == []
    slews = [a.start_s / 3600 for a in done.schedule.of_kind("slew")]
    assert 3.9 < slews[0] < 4.0 and any(9.4 < t < 9.5 for t in slews)
    assert not any(4 < a.start_s / 3600 < 7.2 for a in done.schedule.of_kind("scan"))


def test_a_slew_whose_scan_was_dropped_leaves_later_slews_free() -> None:
    """The 09:28 slew's scan goes (a safe mode at 09:45), LaSilla then goes out: the repair
    still flies the Achaea pass after 15:00, as planning the rest from scratch does."""
    done = _replan_reference([SAFE_0945, LASILLA_1030], "2025-01-01T10:00", 1.0)
    assert done.method == "repair" and validate(done.schedule) == []
    assert any(
        a.start_s > 15 * 3600 and a.station == "Achaea" for a in done.schedule.of_kind("link")
    )
    scratch = _replan_reference([SAFE_0945, LASILLA_1030], "2025-01-01T10:00", 1.0, repair=False)
    assert done.schedule.metrics["weighted_cells"] >= scratch.schedule.metrics["weighted_cells"]


def test_a_repair_may_follow_a_committed_slew_with_idle_time() -> None:
    # The 15:22 slew ends at the replan instant, its scan's station out until 17:00.
    done = _replan_reference(
        [
            '{kind="station_outage", station="Achaea", start_utc=2025-01-01T15:30:00Z, '
            "end_utc=2025-01-01T17:00:00Z}"
        ],
        "2025-01-01T15:00",
        0.5,
    )
    assert done.method == "repair", done.why
    assert validate(done.schedule) == []


def test_a_replan_of_a_replan_keeps_the_first_replans_instant(tmp_path: Path) -> None:
    first = _replan_reference([SAFE_0945, LASILLA_1030], "2025-01-01T10:00", 1.0, repair=False)
    s = first.schedule
    span = (s.horizon().start_utc, s.horizon().end_utc)
    perth = parse_event(
        '{kind="station_outage", station="Perth", start_utc=2025-01-01T22:00:00Z, '
        "end_utc=2025-01-01T22:30:00Z}",
        s.scenario,
        span,
    )
    again = replan(s, [perth], datetime(2025, 1, 1, 16, tzinfo=UTC), 3600)
    assert again.schedule.solver.earlier_replans_utc == [s.solver.replanned_from_utc]
    assert validate(again.schedule) == []


def test_new_weights_from_now_apply_to_the_rest() -> None:
    weights = (
        '{kind="weights", from_utc=2025-01-01T10:00:00Z, '
        "weights={ALMA=0.0, APEX=0.0, SMA=5.0, JCMT=5.0}}"
    )
    safe = '{kind="safe_mode", start_utc=2025-01-01T10:15:00Z, end_utc=2025-01-01T10:45:00Z}'
    with_weights = _replan_reference([safe, weights], "2025-01-01T10:00", 1.0)
    assert any(e.kind == "weights" for e in with_weights.events)
    without = _replan_reference([safe], "2025-01-01T10:00", 1.0)
    assert with_weights.schedule.solver.objective != without.schedule.solver.objective


def test_a_committed_scan_an_event_leaves_too_short_is_dropped() -> None:
    _, done = _at_ten(
        '{kind="safe_mode", start_utc=2025-01-01T09:50:00Z, end_utc=2025-01-01T13:00:00Z}'
    )
    assert validate(done.schedule) == []
    assert not any(9 * 3600 < a.end_s <= 13 * 3600 for a in done.schedule.of_kind("scan"))
    assert any("dropped" in line for line in done.log)


@pytest.mark.parametrize("repair", [True, False])
@pytest.mark.parametrize(
    ("now", "freeze_h", "at"),
    [("2025-01-01T10:00:00", 0.0, "10:30"), ("2025-01-01T08:00:00", 2.0, "08:30")],
)
def test_a_forced_desaturation_the_kept_part_meets_is_done(
    repair: bool, now: str, freeze_h: float, at: str
) -> None:
    """Forced at 10:30, inside the kept scan from 09:39, it ends the scan there and is done
    from 10:30; forced at 08:30, inside the frozen two hours, it is done there too. Before,
    the repair found the pinned scan infeasible and the plan from scratch began after it,
    so the desaturation was not done at all."""
    done = _replan_reference(
        [f'{{kind="forced_desaturation", time_utc=2025-01-01T{at}:00Z}}'],
        now,
        freeze_h,
        repair=repair,
        time_limit_s=SHORT_LIMIT_S,
    )
    assert done.method == ("repair" if repair else "from scratch"), done.why
    t = int(at[:2]) * 3600 + int(at[3:]) * 60
    assert any(a.start_s == t for a in done.schedule.of_kind("desaturation"))
    assert not any(a.start_s < t < a.end_s for a in done.schedule.of_kind("scan"))
    assert validate(done.schedule) == []


def _forced(times: list[str], now: str, freeze_h: float):  # type: ignore[no-untyped-def]
    return _replan_reference(
        [f'{{kind="forced_desaturation", time_utc=2025-01-01T{t}Z}}' for t in times],
        f"2025-01-01T{now}:00",
        freeze_h,
        time_limit_s=SHORT_LIMIT_S,
    )


@pytest.mark.parametrize(
    ("times", "now", "freeze_h", "starts", "line"),
    [
        # the second falls inside the first: done by it
        (["10:30:00", "10:35:00"], "10:00", 0.0, [10.5], "done by the desaturation"),
        # its next bin is the freeze point: the rest does it there
        (["12:59:30"], "12:00", 1.0, [13.0], "desaturation at bin 780"),
        # a kept desaturation from 09:13 meets it: that one does it
        (["09:05:00"], "08:00", 2.0, [9.0 + 13 / 60], "done by the desaturation"),
        # under the kept slew 09:28 to 09:39: from the slew's end
        (["09:30:00"], "08:00", 2.0, [9.65], "kept, 2025-01-01T09:39"),
        # no room before the horizon ends
        (["23:50:00"], "23:00", 1.0, [], "not done"),
    ],
)
def test_a_forced_desaturation_is_done_once_off_kept_slews(  # type: ignore[no-untyped-def]
    times, now, freeze_h, starts, line
) -> None:
    done = _forced(times, now, freeze_h)
    assert validate(done.schedule) == []
    assert any(line in x for x in done.log), done.log
    got = [a.start_s / 3600 for a in done.schedule.of_kind("desaturation")]
    assert all(any(abs(g - t) < 1e-6 for g in got) for t in starts), got
    assert not any(
        a.start_s < b.end_s and b.start_s < a.end_s
        for a, b in itertools.combinations(done.schedule.of_kind("desaturation"), 2)
    )


def test_a_forced_desaturation_that_drops_the_scan_between_kept_slews_is_refused() -> None:
    # At 04:20 it leaves 11 minutes of the 04:09 scan, which is dropped; the kept slews
    # at 03:58 and 09:28 would then have no scan between them.
    with pytest.raises(VlbischedError, match="no scan between the kept slews"):
        _forced(["04:20:00"], "04:00", 6.0)


def test_a_safe_mode_inside_a_committed_slew_is_refused() -> None:
    s = load_schedule(REFERENCE)
    e = parse_event(
        '{kind="safe_mode", start_utc=2025-01-01T09:30:00Z, end_utc=2025-01-01T10:30:00Z}',
        s.scenario,
        (s.horizon().start_utc, s.horizon().end_utc),
    )
    with pytest.raises(VlbischedError, match=r"meets the slew 2025-01-01T09:28:00Z.*--freeze"):
        replan(s, [e], datetime(2025, 1, 1, 9, tzinfo=UTC), 3600)


def test_a_charging_day_is_repaired_with_its_charge(bhex) -> None:  # type: ignore[no-untyped-def]
    """M87 on 1 July: the battery needs the array at the Sun all day. The schedule reads
    back as the planned decisions, charge states included, so a repair pins the charge
    under way at the replan instant; it runs to the horizon end (the next day carries it on),
    so a blackout over the day's last minutes leaves it as it was, with no turn back."""
    start = datetime(2025, 7, 1, tzinfo=UTC)
    request = PlanRequest(
        bhex, "M87", start, 1.0, time_limit_s=SHORT_LIMIT_S, validate=False, power_cost=False
    )
    planned = plan_horizon(request)
    s, p, plan = planned.schedules[0], planned.problems[0], planned.result.plans[0]
    assert p.charge_home and s.of_kind("charge")
    back = decisions_of(s, p)
    for name in ("roll", "scan", "station", "desat", "slew"):
        np.testing.assert_array_equal(getattr(back, name), getattr(plan, name), err_msg=name)
    h = s.horizon()
    blackout = parse_event(
        '{kind="blackout", start_utc=2025-07-01T23:40:00Z, end_utc=2025-07-01T23:55:00Z}',
        s.scenario,
        (h.start_utc, h.end_utc),
    )
    done = replan(s, [blackout], start.replace(hour=8), 2 * 3600)
    assert done.method == "repair", done.why
    assert validate(done.schedule) == []
    t_replan = done.schedule.solver.replanned_from_utc
    assert t_replan is not None
    t = h.seconds_since_start(t_replan)

    def pinned(x):  # type: ignore[no-untyped-def]
        return [a for a in frozen(x, t) if a.kind != "charge"]

    assert pinned(done.schedule) == pinned(s)
    (old,) = [a for a in s.of_kind("charge") if a.start_s < t < a.end_s]
    (new,) = [a for a in done.schedule.of_kind("charge") if a.start_s < t]
    assert (new.start_s, new.roll_deg) == (old.start_s, old.roll_deg)
    assert old.end_s == new.end_s == h.duration_s
    assert done.schedule.state_out.charging
    turns = [a for a in done.schedule.of_kind("slew") if a.label == "from sun-pointing"]
    assert turns == []


def _charge_cut_by_a_blackout(  # type: ignore[no-untyped-def]
    bhex, source: str, day: datetime, blackout_utc: tuple[str, str], known_hour: int
):
    """A day of ``source`` planned, and repaired for a blackout (``blackout_utc``, ISO
    times) known at ``known_hour`` that falls inside a charge: the schedule, the old charge
    and its turn back, the repair, and the repaired charge (the same start) and its turn
    back. The repair is checked to be one and valid."""
    request = PlanRequest(
        bhex, source, day, 1.0, time_limit_s=SHORT_LIMIT_S, validate=False, power_cost=False
    )
    planned = plan_horizon(request)
    s = planned.schedules[0]
    h = s.horizon()
    t0 = h.seconds_since_start(datetime.fromisoformat(blackout_utc[0]))
    (old,) = [a for a in s.of_kind("charge") if a.start_s < t0 < a.end_s]

    def turn_back(x, charge):  # type: ignore[no-untyped-def]
        (turn,) = [
            a
            for a in x.of_kind("slew")
            if a.label == "from sun-pointing" and a.start_s == charge.end_s
        ]
        return turn

    event = f'{{kind="blackout", start_utc={blackout_utc[0]}, end_utc={blackout_utc[1]}}}'
    blackout = parse_event(event, s.scenario, (h.start_utc, h.end_utc))
    done = replan(s, [blackout], day.replace(hour=known_hour), 600, time_limit_s=SHORT_LIMIT_S)
    assert done.method == "repair", done.why
    assert validate(done.schedule) == []
    (new,) = [a for a in done.schedule.of_kind("charge") if a.start_s == old.start_s]
    return planned, old, turn_back(s, old), done, new, turn_back(done.schedule, new)


def test_a_repair_ends_a_charge_early_to_turn_back_before_a_blackout(bhex) -> None:  # type: ignore[no-untyped-def]
    """Sgr A* on 21 March charges between scans: from 02:15 to 04:24, then turns back from
    the Sun for the 04:32 scan. A blackout from 04:20 to 04:45, known at 03:00: the repair
    keeps the charge's start, ends it sooner, turns back before the blackout and scans after
    it, and the day stays valid."""
    t0, t1 = 4 * 3600 + 20 * 60, 4 * 3600 + 45 * 60
    _, old, back, done, new, turn = _charge_cut_by_a_blackout(
        bhex,
        "SgrA",
        datetime(2025, 3, 21, tzinfo=UTC),
        ("2025-03-21T04:20:00Z", "2025-03-21T04:45:00Z"),
        3,
    )
    assert back.end_s > t0  # the old turn back runs into the blackout
    assert 3 * 3600 < new.end_s < old.end_s and turn.end_s <= t0
    assert not [a for a in done.schedule.of_kind("scan") if a.start_s < t1 and a.end_s > t0]


def test_a_repair_keeps_a_charge_that_turns_back_to_the_other_roll(bhex) -> None:  # type: ignore[no-untyped-def]
    """3C 279 on 10 January charges from 12:15 at roll 180 and turns back from the Sun to
    roll 0 for the 14:58 scan. A blackout from 14:20 to 14:45, known at 13:00: the repair
    keeps the charge's start and home roll, ends it sooner, turns back to roll 0 before the
    blackout (the state the turn reaches, read back from the schedule) and keeps the 14:58
    scan at roll 0; the day stays valid."""
    t0, t1 = 14 * 3600 + 20 * 60, 14 * 3600 + 45 * 60
    planned, old, turn, done, new, new_turn = _charge_cut_by_a_blackout(
        bhex,
        "3C279",
        datetime(2025, 1, 10, tzinfo=UTC),
        ("2025-01-10T14:20:00Z", "2025-01-10T14:45:00Z"),
        13,
    )
    s, p, plan = planned.schedules[0], planned.problems[0], planned.result.plans[0]
    back = decisions_of(s, p)
    for name in ("roll", "scan", "station", "desat", "slew"):
        np.testing.assert_array_equal(getattr(back, name), getattr(plan, name), err_msg=name)
    assert (old.roll_deg, turn.roll_deg) == (180.0, 0.0) and turn.end_s > t1
    (next_scan,) = [a for a in s.of_kind("scan") if a.start_s == turn.end_s]
    assert new.roll_deg == 180.0 and new.end_s < old.end_s
    assert (new_turn.from_roll_deg, new_turn.roll_deg) == (180.0, 0.0) and new_turn.end_s <= t0
    assert next_scan in done.schedule.of_kind("scan")
    assert not [a for a in done.schedule.of_kind("scan") if a.start_s < t1 and a.end_s > t0]


def test_a_replan_from_scratch_keeps_the_charge_under_way(bhex, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """M87 on 1 July, the array at the Sun all day; a new orbit from 10:00 forces a replan
    from scratch at the charge's middle. The state at the instant is the charge, so the rest
    starts in it: one charge from the old start on, no turn back and out at the instant,
    and the whole day valid."""
    start = datetime(2025, 7, 1, tzinfo=UTC)
    request = PlanRequest(
        bhex, "M87", start, 1.0, time_limit_s=SHORT_LIMIT_S, validate=False, power_cost=False
    )
    s = plan_horizon(request).schedules[0]
    ev = tmp_path / "orbit.toml"
    ev.write_text(
        '[[events]]\nkind = "new_orbit"\nvalid_from_utc = 2025-07-01T10:00:00Z\n'
        '[events.orbit]\nkind = "kepler"\nepoch_utc = 2025-01-01T00:00:00Z\n'
        "semi_major_axis_km = 26563.88\neccentricity = 0.001\ninclination_deg = 90.0\n"
        "raan_deg = 247.7\narg_perigee_deg = 0.0\ntrue_anomaly_deg = 40.0\n"
    )
    h = s.horizon()
    events = load_events(ev, s.scenario, (h.start_utc, h.end_utc))
    t = 10 * 3600.0
    (old,) = [a for a in s.of_kind("charge") if a.start_s < t < a.end_s]
    kept = [a for a in s.activities if a.kind in ("scan", "slew") and a.start_s < t]
    state = _state_at(s, kept, t)
    assert state.charging and state.roll_deg == old.roll_deg
    done = replan(s, events, start.replace(hour=8), 2 * 3600, time_limit_s=SHORT_LIMIT_S)
    assert done.method == "from scratch"
    new = done.schedule
    (kept_on,) = [a for a in new.of_kind("charge") if a.start_s < t]
    assert kept_on.start_s == old.start_s and kept_on.end_s > t
    assert not [a for a in new.of_kind("slew") if abs(a.start_s - t) < 1 or abs(a.end_s - t) < 1]
    assert validate(new) == []


def test_the_thermal_state_is_carried_into_the_rest(bhex) -> None:  # type: ignore[no-untyped-def]
    """Sgr A* on 1 January: the Earth leaves the antenna's cone twice; the state at a
    replan instant after an exit holds the time since it, so that the rest (on its own
    horizon, perhaps a new orbit) keeps the thermal recovery."""
    from vlbisched.core.timeline import compute_timeline
    from vlbisched.planning.problem import earth_exits

    start = datetime(2025, 1, 1, tzinfo=UTC)
    plan = plan_horizon(
        PlanRequest(bhex, "SgrA", start, 1.0, planner="greedy", validate=False, power_cost=False)
    )
    s = plan.schedules[0]
    exits = earth_exits(compute_timeline(bhex, bhex.source("SgrA"), start, 1.0))
    assert exits.size
    guard = bhex.spacecraft[0].operations.thermal_recovery_min * 60
    t = float(np.ceil((exits[0] + 600) / 60) * 60)
    state = _state_at(s, [], t)
    assert state.since_earth_exit_s == pytest.approx(t - exits[0], abs=1.0)
    assert _state_at(s, [], t + guard).since_earth_exit_s is None


def test_replanning_is_deterministic_and_no_events_change_nothing(outage_replan) -> None:  # type: ignore[no-untyped-def]
    old, events, (new, _, _) = outage_replan
    again, _, _ = replan(old, events, NOW, 2 * 3600, time_limit_s=SHORT_LIMIT_S)
    assert again.activities == new.activities
    same, changes, log = replan(old, [], NOW, 2 * 3600)
    assert same.activities == old.activities and changes == []
    assert "unchanged" in log[-1]


def test_a_new_orbit_shifts_the_windows(tmp_path: Path) -> None:
    s = load_schedule(REFERENCE)
    ev = tmp_path / "orbit.toml"
    new_orbit_file(ev, "2025-01-01")
    events = load_events(ev, s.scenario, (s.horizon().start_utc, s.horizon().end_utc))
    done = replan(s, events, NOW, 3600, time_limit_s=SHORT_LIMIT_S)
    new, changes, log = done
    assert done.method == "from scratch" and "new orbit" in (done.why or "")
    assert new.scenario.spacecraft[0].orbit.true_anomaly_deg == 40.0
    assert changes  # the windows moved, so did the plan
    assert new.geometry_valid_from_s > 0
    assert validate(new) == []  # checked against the new orbit after the switch
    # The plan.json a replan writes records the new orbit, which moves the geometry's start.
    manifest = PlanManifest(
        scenario_name=new.scenario.name,
        source=new.source,
        start_utc=s.horizon().start_utc,
        days=new.days,
        spacecraft=[new.spacecraft],
        solver=new.solver,
        events=log,
    )
    assert validate_plan(manifest, [new]) == []
    assert validate_plan(manifest.model_copy(update={"events": []}), [new]) != []


def test_a_replan_of_a_replan_after_a_new_orbit_keeps_the_orbit_on_record(
    tmp_path: Path,
) -> None:
    # The second replan's plan.json carries the first's events on, the new orbit among
    # them, so its moved geometry start validates; each is checked against its scenario's
    # hash (a replan's scenario holds its events).
    ev = tmp_path / "orbit.toml"
    new_orbit_file(ev, "2025-01-01")
    first, second = tmp_path / "a", tmp_path / "b"
    limit = ["--time-limit", str(SHORT_LIMIT_S)]
    args = ["replan", str(REFERENCE), "--events", str(ev), "--now", "2025-01-01T08:00"]
    assert main([*args, "--freeze", "1h", "--out", str(first), *limit]) == 0
    outage = (
        '{kind="station_outage", station="Achaea", start_utc=2025-01-01T16:30:00Z, '
        "end_utc=2025-01-01T17:00:00Z}"
    )
    args = ["replan", str(first), "--event", outage, "--now", "2025-01-01T12:00"]
    assert main([*args, "--out", str(second), *limit]) == 0
    manifest, (plan,) = load_plan(second)
    assert manifest is not None and manifest.provenance is not None
    assert plan.geometry_valid_from_s > 0
    assert any("new kepler orbit" in line or "a new orbit" in line for line in manifest.events)
    assert validate_plan(manifest, [plan]) == []
    assert main(["validate", str(second)]) == 0


def test_a_replan_from_scratch_keeps_the_charges_flown_before_it(bhex, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # Sgr A* on 2025-03-20 charges between its scans. A new orbit from 14:00, replanned at
    # noon from scratch: the charges before the replan instant were flown and stay, framed
    # by the turns that stay too (they were dropped, leaving the turns bare and the battery
    # below its floor).
    plan = plan_horizon(PlanRequest(bhex, "SgrA", "2025-03-20", 1.0, time_limit_s=4.0))
    old = plan.schedules[0]
    h = old.horizon()
    ev = tmp_path / "orbit.toml"
    new_orbit_file(ev, "2025-03-20", "14:00")
    events = load_events(ev, old.scenario, (h.start_utc, h.end_utc))
    now = datetime(2025, 3, 20, 12, 0, tzinfo=UTC)
    done = replan(old, events, now, 3600, time_limit_s=4.0)  # the season's limit
    assert done.method == "from scratch"
    t_replan = h.seconds_since_start(done.schedule.solver.replanned_from_utc)
    before = [(a.start_s, a.end_s) for a in old.of_kind("charge") if a.end_s < t_replan]
    assert len(before) >= 2
    kept = [(a.start_s, a.end_s) for a in done.schedule.of_kind("charge") if a.end_s < t_replan]
    assert kept == before
    assert validate(done.schedule) == []


def test_event_names_are_taken_as_the_scenario_spells_them(outage_replan) -> None:  # type: ignore[no-untyped-def]
    # Matched case aside, then used as spelt there: else the outage masked nothing.
    old = outage_replan[0]
    e = parse_event(OUTAGE.replace('"Achaea"', '"achaea"'), old.scenario)
    assert e.station == "Achaea"
    safe = parse_event(
        '{kind="safe_mode", spacecraft="bhex", start_utc=2025-01-01T20:00:00Z, '
        "end_utc=2025-01-01T20:30:00Z}",
        old.scenario,
    )
    assert safe.spacecraft == "BHEX"
    weights = parse_event(
        '{kind="weights", from_utc=2025-01-01T20:00:00Z, weights={alma=2.0}}', old.scenario
    )
    assert weights.weights == {"ALMA": 2.0}
    done = replan(old, [e], NOW, 2 * 3600, time_limit_s=SHORT_LIMIT_S)
    assert not any("no effect" in line for line in done.log)
    assert any(c.kind == "link" and "Achaea outage" in c.reason for c in done.changes)


def test_bad_events_are_clear_errors(tmp_path: Path) -> None:
    s = load_schedule(REFERENCE)
    span = (s.horizon().start_utc, s.horizon().end_utc)
    with pytest.raises(VlbischedError, match=r"events.0.station: unknown station 'Paris'"):
        parse_event(OUTAGE.replace("Achaea", "Paris"), s.scenario, span)
    with pytest.raises(VlbischedError, match="outside the horizon"):
        parse_event(
            OUTAGE.replace("2025-01-01T14", "2025-03-01T14").replace(
                "2025-01-01T16", "2025-03-01T16"
            ),
            s.scenario,
            span,
        )
    with pytest.raises(VlbischedError, match="end_utc must be after start_utc"):
        parse_event(OUTAGE.replace("T16:00", "T13:00"), s.scenario, span)
    with pytest.raises(VlbischedError, match="does not match any of the expected tags"):
        parse_event('{kind="eclipse", start_utc=2025-01-01T14:00:00Z}', s.scenario, span)
    bad = tmp_path / "e.toml"
    bad.write_text("events = 3\n")
    with pytest.raises(VlbischedError, match=r"expected a list 'events'"):
        load_events(bad, s.scenario, span)
    assert parse_duration("1h30m") == 5400 and parse_duration("45") == 45
    with pytest.raises(VlbischedError, match="expected a duration"):
        parse_duration("soon")


def test_replan_command_writes_the_diff_and_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ev = tmp_path / "events.toml"
    ev.write_text(
        '[[events]]\nkind = "station_outage"\nstation = "Achaea"\n'
        "start_utc = 2025-01-01T14:00:00Z\nend_utc = 2025-01-01T16:00:00Z\n"
    )
    code = main(
        [
            "replan",
            str(REFERENCE),
            "--events",
            str(ev),
            "--now",
            "2025-01-01T08:00",
            "--freeze",
            "2h",
            "--out",
            str(tmp_path / "out"),
            "--time-limit",
            str(SHORT_LIMIT_S),
        ]
    )
    assert code == 0
    report = json.loads((tmp_path / "out" / "replan.json").read_text())
    typed = read_model(tmp_path / "out" / "replan.json", ReplanFile)  # the typed file reads back
    assert typed.model_dump(mode="json") == report
    manifest, (replanned,) = load_plan(tmp_path / "out")
    assert manifest is not None and replanned.solver.replanned_from_utc is not None
    # The outage is on record for the validator (the embedded scenario cannot hold it).
    assert [(o.station, o.start_utc.hour, o.end_utc.hour) for o in manifest.outages] == [
        ("Achaea", 14, 16)
    ]
    assert report["changes"] and report["log"]
    assert report["version"] == 2 and report["method"] == "repair" and report["why"] is None
    assert (tmp_path / "out" / "diff.csv").is_file() and (tmp_path / "out" / "events.log").is_file()
    assert main(["validate", str(tmp_path / "out")]) == 0
    capsys.readouterr()
    assert (
        main(["replan", str(REFERENCE), "--now", "2025-02-01T08:00", "--out", str(tmp_path / "x")])
        == 2
    )
    assert "outside the schedule's horizon" in capsys.readouterr().err


def test_season_replays_outages(bhex, m87_season, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from vlbisched.operations.season import run_season

    d = datetime(2025, 1, 1, tzinfo=UTC)
    outage = parse_event(
        '{kind="station_outage", station="Achaea", '
        "start_utc=2025-01-01T00:00:00Z, end_utc=2025-01-02T00:00:00Z}",
        bhex,
    )
    # Another season's events: not this day's, so not in its files.
    later = [
        parse_event(
            f'{{kind="{kind}", {station}start_utc=2025-01-05T00:00:00Z, '
            "end_utc=2025-01-05T06:00:00Z}",
            bhex,
        )
        for kind, station in (("station_outage", 'station="Perth", '), ("safe_mode", ""))
    ]
    _, clear = m87_season  # its first day, planned with no events at the same limit
    cloudy = run_season(
        bhex,
        bhex.source("M87"),
        d,
        d,
        tmp_path / "b",
        SHORT_LIMIT_S,
        progress=False,
        events=[outage, *later],
    )
    assert "Achaea outage" in cloudy.events[0]
    manifest = json.loads((tmp_path / "b" / "days" / "2025-01-01" / "plan.json").read_text())
    assert [o["station"] for o in manifest["outages"]] == ["Achaea"]
    assert cloudy.weighted_cells[0] <= clear.weighted_cells[0]
    plan = load_schedule(tmp_path / "b" / "days" / "2025-01-01")
    assert not [a for a in plan.of_kind("link") if a.station == "Achaea"]
    held = plan.scenario.craft(plan.spacecraft).operations.blackouts
    assert not [b for b in held if b.start_utc >= datetime(2025, 1, 2, tzinfo=UTC)]


@pytest.mark.parametrize("at", ["23:59:30", "23:50:00"])
def test_a_season_day_takes_the_desaturation_the_day_before_has_no_room_for(bhex, at: str) -> None:  # type: ignore[no-untyped-def]
    """Forced at 23:59:30, a desaturation starts at the next bin: 00:00 the next day. At
    23:50, its 15 minutes do not fit before midnight: the next day does it at 00:00 and
    says so. The day before takes neither."""
    from vlbisched.operations.season import plan_day

    e = parse_event(f'{{kind="forced_desaturation", time_utc=2025-01-01T{at}Z}}', bhex)
    m87, days = bhex.source("M87"), {}
    for day in (datetime(2025, 1, 1, tzinfo=UTC), datetime(2025, 1, 2, tzinfo=UTC)):
        days[day.day] = plan_day(bhex, m87, day, {}, SHORT_LIMIT_S, events=[e], planner="greedy")[0]
    assert not days[1].event_log
    assert any("desaturation at bin 0" in line for line in days[2].event_log)
    assert days[2].schedules[0].of_kind("desaturation")[0].start_s == 0.0
    moved = [line for line in days[2].event_log if "no room before midnight" in line]
    assert len(moved) == (at == "23:50:00")


def test_a_season_day_at_bins_that_do_not_divide_a_day_keeps_its_desaturation() -> None:
    # 7-minute bins: 205 a day, the last from 23:55; forced at 23:52, the day's bin 205
    # does not exist, so the next day does it at its first bin.
    from vlbisched.operations.season import _days_events

    sc = load_scenario(BHEX).model_copy(deep=True)
    sc = sc.model_copy(update={"planner": sc.planner.model_copy(update={"resolution_s": 420.0})})
    e = parse_event('{kind="forced_desaturation", time_utc=2025-01-01T23:52:00Z}', sc)
    one, _ = _days_events(sc, [e], datetime(2025, 1, 1, tzinfo=UTC))
    two, lines = _days_events(sc, [e], datetime(2025, 1, 2, tzinfo=UTC))
    assert one == () and len(two) == 1 and len(lines) == 1
    assert two[0].time_utc == datetime(2025, 1, 2, tzinfo=UTC)


def test_the_calibrator_clock_is_carried_into_the_rest() -> None:
    """With M87 a calibrator, the state at a replan instant holds the time since the last
    kept M87 scan ended; with none kept, the clock carried in, aged."""
    from dataclasses import replace

    s = load_schedule(REFERENCE)
    sources = [x.model_copy(update={"role": "calibrator"}) for x in s.scenario.sources]
    s = replace(s, scenario=s.scenario.model_copy(update={"sources": sources}))
    first = s.of_kind("scan")[0]
    t = first.end_s + 600.0
    assert _state_at(s, [first], t).since_calibrator_s == pytest.approx(600.0)
    assert _state_at(s, [], t).since_calibrator_s is None
    held = replace(s, state_in=replace(s.state_in, since_calibrator_s=100.0))
    assert _state_at(held, [], t).since_calibrator_s == pytest.approx(100.0 + t)


def test_a_rest_that_carries_a_charge_in_plans_at_a_short_limit(bhex, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Sgr A* on 20 March, a new orbit from 14:00, replanned at noon: the rest starts at the
    Sun. Its greedy start turned back from the Sun to the other roll in the time of a turn
    back home, which the model refused, so at half a second nothing was found and the
    turn out was left bare."""
    start = datetime(2025, 3, 20, tzinfo=UTC)
    request = PlanRequest(
        bhex, "SgrA", start, 1.0, time_limit_s=4.0, validate=False, power_cost=False
    )
    s = plan_horizon(request).schedules[0]
    ev = tmp_path / "orbit.toml"
    new_orbit_file(ev, "2025-03-20", "14:00")
    h = s.horizon()
    events = load_events(ev, s.scenario, (h.start_utc, h.end_utc))
    done = replan(s, events, start.replace(hour=12), 0.0, time_limit_s=SHORT_LIMIT_S)
    assert done.method == "from scratch" and done.schedule.solver.status != "UNKNOWN"
    assert validate(done.schedule) == []
