"""Operator rules and bounds of the planner, each on a tiny instance solved by hand."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime

import numpy as np
from ortools.sat.python import cp_model

from tests.test_planner import NB, arrays, assert_optimal, put_cells, tiny, units
from vlbisched.planning.greedy import greedy_result
from vlbisched.planning.planner import _Model, cell_upper_bound, solve
from vlbisched.planning.problem import IntervalSet, legal_scan_bins, runs, thermal_guard
from vlbisched.schedules.files import StateRecord


def test_the_cap_counts_only_cells_a_legal_scan_reaches() -> None:
    # Cell 0 lies in a 4-bin window (bins 2-5), shorter than the 5-bin minimum scan; cell 1
    # in a 10-bin window (bins 10-19). Only cell 1 can be had: bound and optimum are 1.
    a = arrays()
    a.scan_ok[0, 2:6] = a.link_ok[0, 0, 2:6] = True
    a.scan_ok[0, 10:20] = a.link_ok[0, 0, 10:20] = True
    put_cells(a, 0, [3, 12], [0, 1])
    p = tiny(a, min_scan_bins=5)
    assert legal_scan_bins(p)[0].tolist() == [10 <= b < 20 for b in range(NB)]
    assert cell_upper_bound(p) == 100
    assert_optimal(solve(p), 1.0)


def test_no_scan_bin_without_a_link() -> None:
    # The scan window is bins 2-13 but the link only holds 2-5 and 10-13; cells at 3 and 11.
    # One 12-bin scan would fill both, four of its bins without data; pieces with data are
    # 4 bins, shorter than the 8-bin minimum: nothing can be observed, bound 0.
    a = arrays()
    a.scan_ok[0, 2:14] = True
    a.link_ok[0, 0, 2:6] = a.link_ok[0, 0, 10:14] = True
    put_cells(a, 0, [3, 11], [0, 1])
    p = tiny(a, min_scan_bins=8, handover_bins=1)
    assert cell_upper_bound(p) == 0
    r = solve(p)
    assert r.objective == 0.0 and not r.plans[0].scan.any()
    # With a 4-bin minimum both pieces are scans of their own, each bin with data: 2 cells.
    r = solve(tiny(a, min_scan_bins=4, handover_bins=1))
    assert_optimal(r, 2.0)
    d = r.plans[0]
    assert (d.station[d.scan] >= 0).all()
    g = greedy_result([tiny(a, min_scan_bins=4, handover_bins=1)]).plans[0]
    assert (g.station[g.scan] >= 0).all() and g.scan.sum() == 8


def test_a_handover_gap_is_the_only_scan_bin_without_data() -> None:
    # Station A holds bins 2-7, B bins 8-13, a handover takes 1 bin, minimum scan 12 bins:
    # the only legal scan is 2-13 with one bin without data at 7 or 8, so 11 data bins.
    a = arrays(n_stations=2)
    a.scan_ok[0, 2:14] = True
    a.link_ok[0, 0, 2:8] = True
    a.link_ok[0, 1, 8:14] = True
    put_cells(a, 0, list(range(2, 14)), list(range(12)))
    r = solve(tiny(a, min_scan_bins=12, handover_bins=1))
    d = r.plans[0]
    assert d.scan[2:14].all() and int(d.data.sum()) == 11
    assert_optimal(r, 11.0)


def _solve_with(p, forced: dict[str, list[int]]) -> str:  # type: ignore[no-untyped-def]
    m = cp_model.CpModel()
    mod = _Model(p, model=m)
    mod.build()
    for b in forced.get("slew_start", []):
        m.add(mod.slew_starts[b] == 1)
    for b in forced.get("scan", []):
        m.add(mod.on[b] == 1)
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    return str(solver.status_name(solver.solve(m)))


def test_no_back_to_back_slews() -> None:
    # Two rolls, 2-bin slews, scans possible everywhere. Slews at bins 4-5 and 6-7 with no
    # scan between join roll r to roll r through another: infeasible. With a 2-bin scan at
    # 6-7 between slews at 4-5 and 8-9, feasible.
    a = arrays(n_rolls=2)
    a.scan_ok[:, :] = a.link_ok[:, 0, :] = True
    p = tiny(a, slew_bins=2, min_scan_bins=2)
    assert _solve_with(p, {"slew_start": [4, 6], "scan": [8, 9]}) == "INFEASIBLE"
    assert _solve_with(p, {"slew_start": [4, 8], "scan": [6, 7, 10, 11]}) in ("OPTIMAL", "FEASIBLE")


def test_only_the_needed_slews_and_desaturations() -> None:
    # Everything observable at roll 0, a desaturation (1 bin) due every 12 bins of 24: one
    # is needed (at bin 12, 12 bins after the start carried in and 12 before the end),
    # and no slew.
    a = arrays(n_rolls=2)
    a.scan_ok[:, :] = a.link_ok[:, 0, :] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    r = solve(tiny(a, min_scan_bins=1, desat_bins=1, desat_max_bins=12))
    d = r.plans[0]
    assert r.phases[-1]["status"] == "OPTIMAL"
    assert not d.slew.any()
    assert np.flatnonzero(d.desat).tolist() == [12]
    assert_optimal(r, NB - 1)


def test_thermal_recovery_is_carried_across_days() -> None:
    # The Earth left the antenna's cone 10 min before the horizon; 30 min of recovery: no
    # scan for the first 20 min. An exit inside the horizon guards the 30 min after it.
    guard = thermal_guard(np.array([-600.0, 5000.0]), 30.0)
    assert guard == IntervalSet([-600.0, 5000.0], [1200.0, 6800.0])
    assert thermal_guard(np.zeros(0), 30.0) == IntervalSet()
    record = StateRecord(since_earth_exit_s=600.0)
    assert StateRecord.model_validate_json(record.model_dump_json()).since_earth_exit_s == 600.0


def test_thermal_state_enters_the_problem(m87_day) -> None:  # type: ignore[no-untyped-def]
    from vlbisched.planning.problem import PlanState, build_problem, earth_exits

    plain = build_problem(m87_day)
    carried = build_problem(m87_day, PlanState(since_earth_exit_s=600.0))
    guard_bins = 1200 // int(plain.resolution_s)
    assert not carried.scan_ok[:, :guard_bins].any()
    np.testing.assert_array_equal(carried.scan_ok[:, guard_bins:], plain.scan_ok[:, guard_bins:])
    exits = earth_exits(m87_day)
    if exits.size:
        assert plain.last_earth_exit_s == exits[-1]
    else:
        assert plain.last_earth_exit_s is None and carried.last_earth_exit_s == -600.0


def test_a_station_links_one_spacecraft_per_terminal() -> None:
    # Spacecraft 1 sees cell 0 only at bin 4; spacecraft 2 sees cell 0 at bin 4 and cell 1
    # at bin 10; one station with one terminal. Both cannot link at bin 4: one of them takes
    # it, spacecraft 2 takes bin 10, 2 cells. With two terminals, 3.
    one, two = arrays(), arrays()
    for a in (one, two):
        a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(one, 0, [4], [0])
    put_cells(two, 0, [4, 10], [0, 1])
    for terminals, objective in ((1, 2.0), (2, 3.0)):
        ps = [tiny(a, terminals=(terminals,)) for a in (one, two)]
        r = solve(ps)
        assert_optimal(r, objective)
        both = (r.plans[0].station == 0) & (r.plans[1].station == 0)
        assert terminals > 1 or not both.any()
        g = greedy_result(ps)
        both = (g.plans[0].station == 0) & (g.plans[1].station == 0)
        assert terminals > 1 or not both.any()


def test_an_empty_day_names_the_constraint_that_empties_it(m87_day) -> None:  # type: ignore[no-untyped-def]
    # No scan window at all, and the problem carries the constraint that holds nowhere: the
    # plan is empty (desaturations only) and its explanation names that constraint, with no
    # search for conflicting rule families.
    from vlbisched.planning.problem import empty_reasons

    assert empty_reasons(m87_day) == []  # the reference day has windows
    reason = (
        "antenna-Sun exclusion all day: Sun at least 90 deg from the boresight holds at no time"
    )
    a = arrays()
    r = solve(tiny(a, empty_reasons=(reason,), desat_max_bins=12))
    assert r.feasible and not r.plans[0].scan.any() and r.plans[0].desat.any()
    assert r.explanations[0] == ["no scan can be planned:", reason]


def test_a_joint_plan_is_never_below_its_hint() -> None:
    # Two spacecraft, station A for one and B for the other, both able to observe bins 2-21
    # with a space-space cell per bin. The greedy plans take all 20 bins each: 20
    # space-space cells. The hint is complete (space-space literals included), so even a
    # search stopped at once keeps it; with time, the same 20 cells are proven optimal.
    from vlbisched.planning.problem import Coupling

    one, two = arrays(n_stations=2), arrays(n_stations=2)
    one.scan_ok[0, 2:22] = one.link_ok[0, 0, 2:22] = True
    two.scan_ok[0, 2:22] = two.link_ok[0, 1, 2:22] = True
    ps = [tiny(a) for a in (one, two)]
    cell = np.full(NB, -1, dtype=np.int64)
    cell[2:22] = np.arange(20)
    pair = Coupling(0, 1, cell, np.zeros(NB), np.zeros(NB))
    g = greedy_result(ps, [pair])
    assert g.objective == 20.0
    for limit in (1e-4, 10.0):
        r = solve(ps, [pair], time_limit_s=limit, hints=g.plans)
        assert r.objective >= g.objective
    assert_optimal(r, 20.0)


def test_joint_greedy_keeps_the_spacecraft_observing_together() -> None:
    # Both observe bins 2-21 on a budget of 4, with a space-space cell per bin. Craft one's
    # ground track changes cell at bin 12, craft two's at bin 6: each one's most new cells
    # alone puts them apart (2 + 2 ground cells, no space-space cell), while both taking
    # their first 4 bins gives 1 + 1 ground cells and 4 space-space cells, 6 in all.
    from vlbisched.planning.problem import Coupling

    one, two = arrays(n_stations=2), arrays(n_stations=2)
    one.scan_ok[0, 2:22] = one.link_ok[0, 0, 2:22] = True
    two.scan_ok[0, 2:22] = two.link_ok[0, 1, 2:22] = True
    put_cells(one, 0, list(range(2, 22)), [0] * 10 + [1] * 10)
    put_cells(two, 0, list(range(2, 22)), [0] * 4 + [1] * 16)
    ps = [tiny(a, budget_bins=4) for a in (one, two)]
    cell = np.full(NB, -1, dtype=np.int64)
    cell[2:22] = np.arange(20)
    pair = Coupling(0, 1, cell, np.zeros(NB), np.zeros(NB))
    assert [greedy_result([p]).objective for p in ps] == [2.0, 2.0]
    g = greedy_result(ps, [pair])
    assert g.objective == 6.0
    assert solve(ps, [pair], hints=g.plans).objective >= 6.0


def _drained() -> object:
    """One roll, the Sun behind the array all day: pointing at the source, the battery
    drains 10 units a bin from 100 to a floor of 50, so not even idling lasts the horizon."""
    e = units(bus=10, floor=50, soc0=100)
    return tiny(arrays(), energy=e, soc0_wh=1.0)


def test_a_charge_attitude_keeps_the_battery_up() -> None:
    from vlbisched.planning.problem import add_charge_states
    from vlbisched.planning.result import power_ok

    p = _drained()
    assert solve(p).status == "INFEASIBLE"
    # Turning the array to the Sun takes 2 bins each way and gives 30 a bin there.
    charged = add_charge_states(p, np.array([2]), np.full(NB, 30, dtype=np.int64))
    assert charged.charge_states == [1] and charged.slew_between(0, 1) == 2
    r = solve(charged)
    assert r.feasible
    d = r.plans[0]
    assert power_ok(charged, d)
    at_sun = d.roll == 1
    assert at_sun.any()  # it charges (and may end at the Sun: the next horizon carries it)
    slews = [b - a for a, b in runs(d.slew)]
    assert slews and all(n == 2 for n in slews)
    assert len(slews) % 2 == (1 if d.roll[-1] == 1 else 0)


def test_greedy_charges_in_idle_stretches() -> None:
    from vlbisched.planning.greedy import add_charges, greedy_plan
    from vlbisched.planning.problem import add_charge_states
    from vlbisched.planning.result import power_ok

    assert not power_ok(_drained(), greedy_plan(_drained()))
    charged = add_charge_states(_drained(), np.array([2]), np.full(NB, 30, dtype=np.int64))
    plan = greedy_plan(charged)
    assert power_ok(charged, plan)
    again = add_charges(charged, plan)  # a charge already made is kept as it is
    assert np.array_equal(again.roll, plan.roll) and np.array_equal(again.slew, plan.slew)
    # Out after the first bin (which names the attitude), and at the Sun to the end: the
    # state carried on is the charge.
    assert runs(plan.slew) == [(1, 3)]
    assert (plan.roll[3:] == 1).all()
    # A complete hint the model accepts as it is.
    r = solve(charged, hints=[plan], time_limit_s=0.01)
    assert r.feasible and r.phases[0].get("note") is None


def test_a_charge_carried_in_starts_the_horizon_at_the_sun() -> None:
    """A horizon whose state carried in is a charge starts in the charge state: held, or
    turned back from before anything else; greedy holds it through the idle horizon."""
    from dataclasses import replace

    from vlbisched.planning.greedy import add_charges
    from vlbisched.planning.problem import PlanState, add_charge_states
    from vlbisched.planning.result import power_ok

    charged = add_charge_states(_drained(), np.array([2]), np.full(NB, 30, dtype=np.int64))
    roll = charged.roll_states[0]
    carried = replace(charged, state=PlanState(roll_deg=roll, charging=True))
    pointing = replace(charged, state=PlanState(roll_deg=roll))
    assert carried.initial_state() == 1 and pointing.initial_state() == 0
    (idle,) = greedy_result([carried]).plans
    assert (idle.roll == 1).all() and not idle.slew.any() and power_ok(carried, idle)
    assert add_charges(carried, idle).roll.tolist() == idle.roll.tolist()
    r = solve(carried, hints=[idle], time_limit_s=0.01)
    assert r.feasible and r.phases[0].get("note") is None
    d = solve(carried).plans[0]
    assert d.roll[0] == 1 or (d.slew[0] and d.roll[2] == 0)
    # Without the charge carried in, a horizon may not start at the Sun.
    assert solve(pointing).plans[0].roll[0] != 1


def test_a_half_day_ends_on_its_desaturation_deadline(bhex) -> None:  # type: ignore[no-untyped-def]
    # 12 h of 60 s bins with desat_max_interval_h = 12 and nothing carried in: the deadline
    # is the horizon end, so the greedy plan has no desaturation, CP-SAT accepts it with
    # every bin pinned and the validator passes it; the next horizon carries the 12 h.
    from dataclasses import replace

    from vlbisched.core.timeline import compute_timeline
    from vlbisched.pipeline import PlanRequest, plan_horizon
    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.problem import PlanState, build_problem
    from vlbisched.schedules.validate import validate

    from .conftest import DAY0

    p = build_problem(compute_timeline(bhex, bhex.source("M87"), DAY0, 0.5))
    assert p.n_bins == p.desat_max_bins == 720
    g = greedy_plan(p)
    assert not g.desat.any()
    assert solve(p, hints=[g], fixed=p.n_bins).feasible
    request = PlanRequest(bhex, "M87", DAY0, 0.5, planner="greedy", power_cost=False)
    planned = plan_horizon(request)
    s = planned.schedules[0]
    assert planned.violations == [] and not s.of_kind("desaturation")
    assert s.state_out.since_desat_s == 12 * 3600.0
    # A minute carried in puts the deadline a bin inside the horizon: one is due.
    late = validate(replace(s, state_in=PlanState(since_desat_s=60.0)))
    assert [v.rule for v in late] == ["desat"]


def test_greedy_charges_between_scans_where_the_battery_binds() -> None:
    # Windows 2-9 and 16-23, a cell per bin. A scan bin costs 30 units and an idle one 10,
    # from 400 to a floor of 50: pointing at the source all day, the battery carries the
    # first scan and not the second. Turned to the Sun in 10-15 (2 bins each way, 200 a
    # bin there) it carries both, and the pipeline sees that the battery binds.
    from vlbisched.pipeline import _battery_binds
    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.problem import add_charge_states
    from vlbisched.planning.result import power_ok

    a = arrays()
    for lo, hi in ((2, 10), (16, NB)):
        a.scan_ok[0, lo:hi] = a.link_ok[0, 0, lo:hi] = True
    put_cells(a, 0, list(range(2, 10)) + list(range(16, NB)), list(range(16)))
    e = units(bus=10, observing=20, floor=50, soc0=400)
    p = tiny(a, energy=e, soc0_wh=4.0)
    assert _battery_binds(p)
    pointing = greedy_plan(p)
    assert power_ok(p, pointing) and not pointing.scan[16:].any()
    charged = add_charge_states(p, np.array([2]), np.full(NB, 200, dtype=np.int64))
    plan = greedy_plan(charged)
    assert power_ok(charged, plan)
    assert plan.scan[2:10].all() and plan.scan[16:].all()
    assert (plan.roll == 1).any()  # at the Sun in between


def test_a_charge_in_a_gap_that_changes_roll_turns_back_to_the_other_roll() -> None:
    # Roll 0 observes bins 2-9, roll 180 bins 17-23, a cell per bin. A scan bin costs 30 and
    # an idle or turning one 10, from 400 to a floor of 50: the first scan leaves 140, too
    # little for the second. The gap 10-16 changes roll, so a charge there must turn back to
    # roll 180: out in 2 bins (10-11), one bin at the Sun (12, +190), back in the 2 of the
    # turn and the 2 of the roll slew (13-16); a turn back home and a slew on would be two
    # slews with nothing between. Then the battery carries both scans: all 15 cells, from
    # the model and from greedy.
    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.problem import add_charge_states
    from vlbisched.planning.result import power_ok

    a = arrays(n_rolls=2)
    a.scan_ok[0, 2:10] = a.link_ok[0, 0, 2:10] = True
    a.scan_ok[1, 17:NB] = a.link_ok[1, 0, 17:NB] = True
    put_cells(a, 0, list(range(2, 10)), list(range(8)))
    put_cells(a, 0, list(range(17, NB)), list(range(8, 15)))
    e = units(gen=np.zeros((2, NB), np.int64), bus=10, observing=20, floor=50, soc0=400)
    p = tiny(a, energy=e, soc0_wh=4.0, slew_bins=2, min_scan_bins=2)
    assert solve(p).objective < 15
    charged = add_charge_states(p, np.array([2, 2]), np.full(NB, 200, dtype=np.int64))
    assert charged.slew_between(2, 1) == 4 and charged.slew_between(3, 0) == 4
    assert charged.slew_between(1, 2) == -1  # out only to the Sun from the state itself
    r = solve(charged)
    assert_optimal(r, 15.0)
    for d in (r.plans[0], greedy_plan(charged)):
        assert power_ok(charged, d) and d.scan[2:10].all() and d.scan[17:].all()
        assert d.roll[12] == 2 and runs(d.slew[10:17]) == [(0, 2), (3, 7)]
        assert d.roll[17] == 1


def test_a_desaturation_in_a_turn_back_moves_before_it_and_later_ones_with_it() -> None:
    # A turn back in bins 6-9; a 2-bin desaturation at 7-8 moves to end at 6 (4-5), and the
    # next one, 7 bins after the old one (at 14-15, clock 7 bins), would then fall 10 after
    # it: it moves as far earlier (11-12), and so does the one after (21-22 -> 18-19); the
    # charge begins at 3. Where a scan holds the bins one would move to, or the
    # desaturation in the turn is forced, or the charge has no room for it, none moves.
    from vlbisched.planning.greedy import _clear_turn

    a = arrays()
    p = tiny(a, desat_bins=2, desat_max_bins=7)
    desat = np.zeros(NB, bool)
    desat[[7, 8, 14, 15, 21, 22]] = True
    free = np.zeros(NB, bool)
    out = _clear_turn(p, desat, free, 6, 10, 3)
    assert out is not None and runs(out) == [(4, 6), (11, 13), (18, 20)]
    assert runs(desat) == [(7, 9), (14, 16), (21, 23)]  # the input is left as it was
    busy = free.copy()
    busy[12] = True
    assert _clear_turn(p, desat, busy, 6, 10, 3) is None
    forced = tiny(a, desat_bins=2, desat_max_bins=7, forced_desat_bins=(7,))
    assert _clear_turn(forced, desat, free, 6, 10, 3) is None
    assert _clear_turn(p, desat, free, 6, 10, 5) is None
    assert _clear_turn(p, np.zeros(NB, bool), busy, 6, 10, 3) is not None


def test_greedy_keeps_a_plan_its_charges_would_spoil() -> None:
    # The turn to the Sun costs 60 a bin at the least generation: charging after the first
    # scan would sink the battery below its floor. Greedy on the problem with charge states
    # keeps the plan without them (13 cells, the battery carried), not a charged, worse one.
    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.problem import add_charge_states, score
    from vlbisched.planning.result import power_ok

    a = arrays()
    for lo, hi in ((2, 10), (16, NB)):
        a.scan_ok[0, lo:hi] = a.link_ok[0, 0, lo:hi] = True
    put_cells(a, 0, list(range(2, 10)) + list(range(16, NB)), list(range(16)))
    e = units(gen=np.full((1, NB), 25, dtype=np.int64), bus=10, observing=30, slew=60, soc0=100)
    e = replace(e, floor=50)
    p = tiny(a, energy=e, soc0_wh=1.0)
    charged = add_charge_states(p, np.array([2]), np.full(NB, 40, dtype=np.int64))
    plan = greedy_plan(charged)
    assert power_ok(charged, plan)
    assert score(charged, plan)["weighted_cells"] >= score(p, greedy_plan(p))["weighted_cells"]


def test_a_charge_is_not_put_between_two_slews_across_a_blackout() -> None:
    # Rolls 0 and 1 observe apart, a blackout at 14-15 and the roll slew at 16-17: a charge
    # in the idle stretch before the blackout would turn back just before it, two slews
    # with no scan or charge between; greedy's plan must be one the model accepts.
    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.planner import _hint, _hint_feasible
    from vlbisched.planning.problem import add_charge_states

    a = arrays(n_rolls=2, n_tel=2)
    a.scan_ok[0, 1:6] = a.link_ok[0, 0, 1:6] = True
    a.scan_ok[1, 18:24] = a.link_ok[1, 0, 18:24] = True
    a.blocked[14:16] = True
    put_cells(a, 0, list(range(1, 6)), list(range(5)))
    put_cells(a, 1, list(range(18, 24)), list(range(5, 11)))
    e = units(gen=np.zeros((2, NB), dtype=np.int64), bus=1, floor=0, soc0=1000)
    p = tiny(a, energy=e, soc0_wh=10.0, slew_matrix=np.array([[0, 2], [2, 0]]))
    charged = add_charge_states(p, np.array([2, 2]), np.full(NB, 30, dtype=np.int64))
    plan = greedy_plan(charged)
    mod = _Model(charged, model=cp_model.CpModel())
    mod.build()
    _hint(mod, plan)
    assert _hint_feasible(mod.m, [mod], charged.settings)


def test_a_charge_carried_in_is_not_followed_by_two_slews(bhex) -> None:  # type: ignore[no-untyped-def]
    # Sgr A* on 22 March, a charge at roll 90 carried in: the best plan from roll 90 slews
    # first to roll 270, which after the turn back would be two slews with no scan between.
    # Greedy starts at its first scan at roll 90 instead; the model accepts the plan and the
    # validator passes it.
    from vlbisched.pipeline import PlanRequest, plan_horizon
    from vlbisched.planning.problem import PlanState

    request = PlanRequest(
        bhex,
        "SgrA",
        datetime(2025, 3, 22, tzinfo=UTC),
        1.0,
        planner="greedy",
        states={"BHEX": PlanState(roll_deg=90.0, soc_wh=1500.0, charging=True)},
        power_cost=False,
    )
    plan = plan_horizon(request)
    assert plan.violations == []
    s = plan.schedules[0]
    first = min((a for a in s.activities if a.kind in ("scan", "slew")), key=lambda a: a.start_s)
    assert first.label == "from sun-pointing" and first.roll_deg == 90.0
    # The model accepts it: with no time to search, the hint stands.
    result = solve(plan.problems, hints=plan.greedy.plans, time_limit_s=1e-5)
    assert result.objective == plan.greedy.objective > 0


def test_a_charged_start_that_would_break_the_fringe_finder_rule_charges_on() -> None:
    # A fringe finder (B) first each day; the charge carried in turned from A. The plan made
    # from A slews to B first: trimmed to its first scan at A, the day would open on the
    # target, so greedy's start charges all day instead.
    from vlbisched.planning.greedy import _charged_start
    from vlbisched.planning.problem import PlanState, add_charge_states
    from vlbisched.planning.result import Decisions, source_rules_ok

    a = arrays(n_rolls=2, n_tel=2)
    p = tiny(
        a,
        energy=units(),
        soc0_wh=10.0,
        sources=("A", "B"),
        state_source=(0, 1),
        row_source=np.array([0, 1]),
        slew_matrix=np.array([[0, 2], [2, 0]]),
        source="A,B",
        source_roles=("target", "fringe_finder"),
        source_min_bins=(0, 0),
        source_max_bins=(-1, -1),
        fringe_first=True,
        state=PlanState(0.0, "A", charging=True),
    )
    p = add_charge_states(p, np.array([2, 2]), np.zeros(NB, np.int64))
    roll = np.full(NB, -1, np.int64)
    roll[:3], roll[5:8], roll[10:14] = 0, 1, 0
    slew = np.zeros(NB, bool)
    slew[3:5] = slew[8:10] = True
    scan = np.zeros(NB, bool)
    scan[5:8] = scan[10:14] = True
    plan = Decisions(roll, scan, np.where(scan, 0, -1), np.zeros(NB, bool), slew)
    start = _charged_start(p, plan)
    assert source_rules_ok(p, start) and not start.scan.any() and not start.slew.any()
    assert (start.roll == p.initial_state()).all()
