"""Data weighted by its (u,v) radius: every visible baseline counts while the budget is free,
long ones win where it binds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.test_planner import NB, arrays, put_cells, tiny, units
from vlbisched.planning.greedy import greedy_result
from vlbisched.planning.planner import solve
from vlbisched.planning.problem import curve_weight, runs, score, uv_weight_bins

CURVE = [(0.0, 0.1), (20.0, 1.0), (40.0, 1.5)]


def test_the_curve_is_linear_between_points_and_constant_beyond() -> None:
    radius = np.array([0.0, 10.0, 20.0, 30.0, 40.0, 90.0])
    np.testing.assert_allclose(curve_weight(CURVE, radius), [0.1, 0.55, 1.0, 1.25, 1.5, 1.5])
    assert curve_weight([(5.0, 2.0)], np.array([0.0, 50.0])).tolist() == [2.0, 2.0]
    # Telescope weight 4 x curve, in hundredths; not visible: 0; a tiny worth stays 1.
    w = uv_weight_bins(
        [4.0, 0.001],
        np.array([[True, True, False], [True, True, True]]),
        np.array([[0.0, 30.0, 30.0], [0.0, 30.0, 30.0]]),
        CURVE,
    )
    assert w.tolist() == [[40, 500, 0], [1, 1, 1]]


def test_short_baselines_are_kept_while_the_budget_is_free() -> None:
    # Station A links bins 2-11, B bins 12-16; a handover takes 2 bins without data and a
    # scan at least 5 bins. Long baselines (a cell each) at 2-11 on A; at 14-16 only a short
    # baseline (5 Glambda) on B. Those 3 bins cannot be a scan of their own: only a scan
    # 2-16 through a 2-bin handover gap (12-13) reaches them. The budget is free, so they
    # are kept: 10 long bins at 1.25 (30 Glambda) and 3 short at 0.325 (0.32 in
    # hundredths, rounded half to even), 13.46 weighted minutes, for the same 10 cells.
    # Counted at +1 a bin against -2 a gap bin, as before, they were cut.
    a = arrays(n_stations=2)
    a.scan_ok[0, 2:17] = True
    a.link_ok[0, 0, 2:12] = True
    a.link_ok[0, 1, 12:17] = True
    put_cells(a, 0, list(range(2, 12)), list(range(10)))
    a.visible[0, 14:17] = True
    radius = np.where(a.long, 30.0, 5.0)
    p = tiny(
        a,
        min_scan_bins=5,
        handover_bins=2,
        uv_weight=uv_weight_bins([1.0], a.visible, radius, CURVE),
    )
    for plans in (solve(p).plans, greedy_result([p]).plans):
        d = plans[0]
        assert np.flatnonzero(d.scan).tolist() == list(range(2, 17))
        assert np.flatnonzero(d.data).tolist() == [*range(2, 12), 14, 15, 16]
        figures = score(p, d)
        assert figures["weighted_cells"] == 10.0
        assert figures["weighted_data_minutes"] == pytest.approx(10 * 1.25 + 3 * 0.32)
    r = solve(p)
    assert r.status == "OPTIMAL" and r.phases[1]["status"] == "OPTIMAL"


def test_long_baselines_win_where_the_budget_binds() -> None:
    # Everything linkable; a short baseline (5 Glambda, worth 0.325 -> 32) at bins 2-9 and
    # a long one (30 Glambda, 1.25 -> 125) at 14-16; budget 6 bins, scans of at least 3.
    # Best: the 3 long bins and 3 short ones, 3 x 125 + 3 x 32 = 471 hundredths of a
    # weighted bin; 6 short bins make only 192. Objective "time": the weighted data alone.
    a = arrays()
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    a.visible[0, 2:10] = True
    a.visible[0, 14:17] = a.long[0, 14:17] = True
    radius = np.where(a.long, 30.0, 5.0)
    p = tiny(
        a,
        budget_bins=6,
        min_scan_bins=3,
        uv_weight=uv_weight_bins([1.0], a.visible, radius, CURVE),
    )
    p = replace(p, settings=replace(p.settings, objective="time"))
    r = solve(p)
    assert r.status == "OPTIMAL"
    assert r.objective_unit == "weighted data minutes"
    assert r.objective == r.bound == pytest.approx(4.71)
    d = r.plans[0]
    assert d.data[14:17].all() and int(d.data.sum()) == 6
    assert int(d.data[2:10].sum()) == 3


def test_the_curve_is_a_planner_setting() -> None:
    # Unset, the curve stands on the long-baseline threshold; set, it is taken as given.
    from vlbisched.scenario import PlannerSettings

    assert PlannerSettings().uv_weights(25.0) == ((0.0, 0.1), (25.0, 1.0), (50.0, 1.5))
    given = PlannerSettings(uv_weight_curve=[[0, 0.5], [10, 2]])
    assert given.uv_weights(25.0) == ((0.0, 0.5), (10.0, 2.0))


def test_no_data_bin_is_worth_less_than_nothing() -> None:
    # A problem built by hand without uv_weight: the telescope weight on long baselines.
    a = arrays()
    put_cells(a, 0, [3], [0])
    p = tiny(a)
    assert p.uv_weight.tolist() == [[100 if b == 3 else 0 for b in range(NB)]]
    with pytest.raises(ValueError, match="uv_weight"):
        tiny(a, uv_weight=-np.ones((1, NB), np.int64))


def test_a_fragmented_plan_is_filled_with_the_data_its_scans_can_take() -> None:
    # Roll 0 all through, links at bins 2-15, a 2-bin handover. The plan scans 4-9 with data
    # only at 4, 7 and 9 (the rest handover gaps), the shape a first phase that counts only
    # cells can leave. Filled: the scan grows to 2-15, all data; with a budget of 9 bins it
    # grows forward to 4-12, then stops; the plan's data bins are all kept.
    from vlbisched.planning.greedy import fill_data
    from vlbisched.planning.result import Decisions

    a = arrays()
    a.scan_ok[0, :] = True
    a.link_ok[0, 0, 2:16] = True
    plan = replace(
        Decisions.idle(NB),
        roll=np.zeros(NB, dtype=np.int64),
        scan=np.isin(np.arange(NB), range(4, 10)),
        station=np.where(np.isin(np.arange(NB), [4, 7, 9]), 0, -1),
    )
    free = fill_data(tiny(a, handover_bins=2), plan)
    assert np.flatnonzero(free.scan).tolist() == list(range(2, 16))
    assert np.flatnonzero(free.data).tolist() == list(range(2, 16))
    tight = fill_data(tiny(a, handover_bins=2, budget_bins=9), plan)
    assert np.flatnonzero(tight.scan).tolist() == list(range(4, 13))
    assert tight.data[[4, 7, 9]].all()


def test_the_filled_plan_is_used_only_when_it_obeys_every_rule() -> None:
    # The fragmented plan above, long baselines at every bin. Filled, it takes 14 data
    # bins instead of 3 and is the next phase's start. A battery that the 11 extra links
    # would drain below its minimum (10 hundredths of a Wh a data bin, 50 to spare) refuses
    # it, and the hint stays the plan as it was.
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _Couplings, _fill_hint, _Model
    from vlbisched.planning.result import Decisions

    a = arrays()
    a.scan_ok[0, :] = True
    a.link_ok[0, 0, 2:16] = True
    put_cells(a, 0, list(range(NB)), [0] * NB)
    plan = replace(
        Decisions.idle(NB),
        roll=np.zeros(NB, dtype=np.int64),
        scan=np.isin(np.arange(NB), range(4, 10)),
        station=np.where(np.isin(np.arange(NB), [4, 7, 9]), 0, -1),
    )
    battery = units(link=10, floor=950, max_in=0)
    for energy, used in ((None, True), (battery, False)):
        p = tiny(a, handover_bins=2, energy=energy)
        m = cp_model.CpModel()
        mod = _Model(p, model=m)
        mod.build()
        pairs = _Couplings(m, [mod], [])
        expr = 100 * mod.time_expr() + mod.tidy_expr()
        fill, filled = _fill_hint(m, [mod], pairs, [plan], expr, 100 * 300 - 6, p.settings)
        assert bool(fill) is used and (filled is not None) is used
        hinted = dict(zip(m.proto.solution_hint.vars, m.proto.solution_hint.values, strict=True))
        data = [b for (_, _, b), v in mod.link.items() if hinted.get(v.index)]
        assert data == (list(range(2, 16)) if used else [])
        if used:
            assert fill["value"] == 100 * 1400


def test_a_hard_day_keeps_its_free_budget_in_data() -> None:
    # M87 on 2025-03-01 with a 90 deg gimbal (issue #14 item 4): at the scenario's 10 s limit
    # the first phase ends on scans of the 30-minute minimum riddled with handover gaps, 5 h
    # of scans and 2.15 h of data, and the second phase could not repair them in its share
    # (a 4 min run on a busy machine, measured). The same start, cheaply: greedy's three
    # scans cut to their first 30 minutes, data every third bin. From there, even with a
    # 1 s limit, the plan takes data all through its scans and fills the 10 h budget.
    from datetime import UTC, datetime

    from vlbisched.core.timeline import compute_timeline
    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.problem import build_problem
    from vlbisched.scenario import load_scenario

    from .conftest import BHEX

    scenario = load_scenario(BHEX, ["terminal.gimbal_deg=90"])
    tl = compute_timeline(scenario, scenario.source("M87"), datetime(2025, 3, 1, tzinfo=UTC), 1)
    p = build_problem(tl)
    greedy = greedy_plan(p)
    scan = np.zeros(p.n_bins, bool)
    station = np.full(p.n_bins, -1, dtype=np.int64)
    for a, _ in runs(greedy.scan):
        scan[a : a + 30] = True
        data = [*range(a, a + 30, 3), a + 29]
        station[data] = greedy.station[data]
    start = replace(greedy, scan=scan, station=station)
    r = solve(p, time_limit_s=1.0, hints=[start])
    d = r.plans[0]
    assert r.feasible and r.objective >= score(p, start)["weighted_cells"]
    assert r.phases[1]["start"]["from"] == "the first phase's plan with its scans filled"
    assert d.data.sum() == d.scan.sum() >= p.budget_bins - 30
    # The second phase stops once within planner.tie_break_gap of its bound.
    gap = p.settings.tie_break_gap
    assert (
        score(p, d)["weighted_data_minutes"]
        >= (1 - gap) * score(p, greedy)["weighted_data_minutes"]
    )
