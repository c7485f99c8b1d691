"""The CP-SAT planner on small instances whose optimum is worked out by hand."""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pytest

from vlbisched.planning.greedy import greedy_result
from vlbisched.planning.planner import solve, tidy_scale
from vlbisched.planning.problem import (
    EnergyUnits,
    PlanProblem,
    PlanState,
    SolverSettings,
    filling_view,
    runs,
    uv_cells,
)
from vlbisched.planning.result import Decisions

NB = 24


@dataclass
class Arrays:
    """The arrays of a tiny problem, filled in by a test before the problem freezes them."""

    n_rolls: int = 1
    n_stations: int = 1
    n_tel: int = 1

    def __post_init__(self) -> None:
        nr, ns, nt = self.n_rolls, self.n_stations, self.n_tel
        self.scan_ok = np.zeros((nr, NB), bool)
        self.link_ok = np.zeros((nr, ns, NB), bool)
        self.blocked = np.zeros(NB, bool)
        self.visible = np.zeros((nt, NB), bool)
        self.long = np.zeros((nt, NB), bool)
        self.cell = np.full((nt, NB), -1, dtype=np.int64)


def arrays(**kw) -> Arrays:  # type: ignore[no-untyped-def]
    return Arrays(**kw)


def tiny(a: Arrays, **kw) -> PlanProblem:  # type: ignore[no-untyped-def]
    """24 one-minute bins; one or two roll states, stations and telescopes (weights 1, 3)."""
    base = dict(
        settings=SolverSettings(time_limit_s=10.0, workers=1),
        resolution_s=60.0,
        n_bins=NB,
        roll_states=[0.0, 180.0][: a.n_rolls],
        stations=["A", "B"][: a.n_stations],
        telescopes=["T1", "T2"][: a.n_tel],
        weights=np.array([100, 300][: a.n_tel]),
        scan_ok=a.scan_ok,
        link_ok=a.link_ok,
        blocked=a.blocked,
        day=np.zeros(NB, dtype=np.int64),
        visible=a.visible,
        long=a.long,
        cell=a.cell,
        n_cells=8,
        min_scan_bins=2,
        max_scan_bins=NB,
        budget_bins=NB,
        slew_bins=3,
        desat_bins=1,
        desat_max_bins=100,  # longer than the horizon: no desaturation is due
        handover_bins=0,
    )
    base.update(kw)
    return PlanProblem(**base)


def units(**kw) -> EnergyUnits:  # type: ignore[no-untyped-def]
    """A battery in integer units for a tiny problem: no generation, no loads, lossless,
    capacity 1000 full; ``kw`` changes any field."""
    base = dict(
        gen=np.zeros((1, NB), dtype=np.int64),
        bus=0,
        observing=0,
        link=0,
        slew=0,
        desat=0,
        cap=1000,
        floor=0,
        soc0=1000,
        eff_in=1000,
        eff_out=1000,
        max_in=1000,
    )
    base.update(kw)
    return EnergyUnits(**base)


def put_cells(a: Arrays, tel: int, bins: list[int], cells: list[int]) -> None:
    for b, c in zip(bins, cells, strict=True):
        a.visible[tel, b] = a.long[tel, b] = True
        a.cell[tel, b] = c


def assert_optimal(result, objective: float) -> None:  # type: ignore[no-untyped-def]
    assert result.status == "OPTIMAL"
    assert result.objective == result.bound == objective
    assert result.gap == 0.0


def test_two_cells_in_one_window() -> None:
    # Window bins 2..11; cells 0 and 1 at bins 4-5 and 6-7: one scan over 4..7 fills both,
    # worth 2 weighted cells. Phase two: 4 long-baseline bins x 100, with no idle pointing.
    a = arrays()
    a.scan_ok[0, 2:12] = a.link_ok[0, 0, 2:12] = True
    put_cells(a, 0, [4, 5, 6, 7], [0, 0, 1, 1])
    r = solve(tiny(a))
    assert_optimal(r, 2.0)
    assert r.phases[1]["status"] == "OPTIMAL"
    # Phase two: 4 long-baseline bins of weight 100 each, with no tie-break cost.
    assert r.phases[1]["value"] == tidy_scale([tiny(a)]) * 400
    assert np.flatnonzero(r.plans[0].scan).tolist() == [4, 5, 6, 7]


def test_the_filling_objective_takes_the_spread_points_the_cells_objective_does_not() -> None:
    """A budget of one 6-bin scan, two windows. A: six points 1 Glambda apart along one
    radius, six radial cells, their filling discs (radius 1.46 Glambda) overlapping to
    about 21 Glambda^2. B: six points 8 deg apart on a circle of 20 Glambda, one cell, the
    discs nearly apart, about 39 Glambda^2. Cells take A, the filled area B."""
    a = arrays()
    window_a, window_b = list(range(2, 8)), list(range(14, 20))
    for w in (window_a, window_b):
        a.scan_ok[0, w] = a.link_ok[0, 0, w] = True
    put_cells(a, 0, window_a, list(range(6)))
    put_cells(a, 0, window_b, [6] * 6)
    u, v = np.zeros((1, NB)), np.zeros((1, NB))
    v[0, window_a] = 20.0 + np.arange(6)
    angle = np.radians(30.0 + 8.0 * np.arange(6))
    u[0, window_b], v[0, window_b] = 20.0 * np.sin(angle), 20.0 * np.cos(angle)
    kw = dict(budget_bins=6, u_glambda=u, v_glambda=v)
    cells = solve(tiny(a, **kw))
    assert_optimal(cells, 6.0)
    assert np.flatnonzero(cells.plans[0].scan).tolist() == window_a
    p = tiny(a, settings=SolverSettings(objective="filling", time_limit_s=10.0), **kw)
    filled = solve(filling_view(p, 100.0, [1.0]))
    assert filled.status == "OPTIMAL" and filled.objective == filled.bound
    assert np.flatnonzero(filled.plans[0].scan).tolist() == window_b


def test_the_tie_break_is_proven_at_its_data_bound_with_no_search() -> None:
    # Greedy's plan of test_two_cells_in_one_window takes every bin of data the day has,
    # with no slew, desaturation or gap: the second phase starts at its bound, so nothing
    # is searched.
    a = arrays()
    a.scan_ok[0, 2:12] = a.link_ok[0, 0, 2:12] = True
    put_cells(a, 0, [4, 5, 6, 7], [0, 0, 1, 1])
    p = tiny(a)
    tie = solve(p, hints=greedy_result([p]).plans).phases[1]
    assert tie["status"] == "OPTIMAL" and tie["value"] == tie["bound"]
    assert "proof" in tie and "branches" not in tie


def test_a_start_the_model_rejects_is_searched_from_not_kept() -> None:
    # The hint reaches the cell bound and the data bound, but also scans bin 20, where no
    # scan is allowed: the model must see it before it is kept, and it is searched instead.
    from dataclasses import replace

    a = arrays()
    a.scan_ok[0, 2:12] = a.link_ok[0, 0, 2:12] = True
    put_cells(a, 0, [4, 5, 6, 7], [0, 0, 1, 1])
    p = tiny(a)
    good = greedy_result([p]).plans[0]
    scan = good.scan.copy()
    scan[20:22] = True
    bad = replace(good, scan=scan, roll=np.where(scan, 0, good.roll))
    r = solve(p, hints=[bad])
    assert not r.plans[0].scan[20:22].any()
    assert "branches" in r.phases[0] and "proof" not in r.phases[0]


def test_the_data_bound_leaves_out_what_no_legal_run_reaches() -> None:
    # Budget 4 bins, minimum scan 3: the heavy bins 14-16 (300 each) fill one run, and the
    # light data at 2-6 needs a second run of 3 bins the budget no longer has. The bound is
    # the heavy run alone, 900, not the 4 heaviest bins (1000), and the optimum reaches it.
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _Model

    a = arrays(n_rolls=2, n_tel=2)
    a.scan_ok[0, 1:9] = a.link_ok[0, 0, 1:9] = True
    a.scan_ok[1, 12:20] = a.link_ok[1, 0, 12:20] = True
    put_cells(a, 0, [2, 3, 4, 5, 6], [0, 0, 1, 1, 2])
    put_cells(a, 1, [14, 15, 16], [3, 3, 4])
    p = tiny(a, budget_bins=4, min_scan_bins=3)
    mod = _Model(p, model=cp_model.CpModel())
    mod.build()
    assert mod.data_bound() == 3 * 300
    tie = solve(p).phases[1]
    assert tie["status"] == "OPTIMAL"
    assert tie["value"] == tidy_scale([p]) * 3 * 300  # a free start roll: no slew


def test_the_data_bound_holds_above_the_optimum() -> None:
    # Two runs of 300-weight data at rolls 0 and 1, two bins apart: the bound leaves out
    # slews, so it counts both (1800); a 3-bin slew between them does not fit, so the
    # optimum takes one, and the phase is searched to its proof.
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _Model

    a = arrays(n_rolls=2, n_tel=2)
    a.scan_ok[0, 2:5] = a.link_ok[0, 0, 2:5] = True
    a.scan_ok[1, 7:10] = a.link_ok[1, 0, 7:10] = True
    put_cells(a, 1, [2, 3, 4, 7, 8, 9], [0, 1, 2, 3, 4, 5])
    p = tiny(a, min_scan_bins=3)
    mod = _Model(p, model=cp_model.CpModel())
    mod.build()
    assert mod.data_bound() == 6 * 300
    tie = solve(p).phases[1]
    assert tie["status"] == "OPTIMAL" and "branches" in tie  # a search proved it
    assert tie["value"] == tidy_scale([p]) * 3 * 300


def test_the_data_bound_reads_the_plan_the_day_windows_found() -> None:
    # Two days of 12 two-hour bins, so each phase searches day windows. The hint scans
    # three bins of heavy data (weight 300, no cell) and reaches the data bound; the first
    # phase moves to the two cells at bins 9-10, whose best data is 9-11 (100 + 100 + 300).
    # The second phase must start from that plan, not claim the hint's value as proven.
    a = arrays(n_tel=2)
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(a, 0, [9, 10], [1, 2])
    uv = np.zeros((2, NB), np.int64)
    uv[0, [9, 10]] = 100
    for b in (2, 3, 4, 11):
        a.visible[1, b] = True
        uv[1, b] = 300
    p = tiny(a, resolution_s=7200.0, day=np.repeat([0, 1], 12), budget_bins=3, uv_weight=uv)
    hint = Decisions.idle(NB)
    hint.roll[:] = 0
    hint.scan[2:5] = True
    hint.station[2:5] = 0
    r = solve(p, hints=[hint])
    assert "windows" in r.phases[0]["search"]
    assert r.phases[1]["value"] == tidy_scale([p]) * 500
    assert np.flatnonzero(r.plans[0].data).tolist() == [9, 10, 11]
    # The start was not within the gap of the bound known without a search; the windows'
    # plan reaches it, so that bound (the cells kept cost the heavy bins) proves the
    # second phase, which the plain best runs of data would not.
    assert "windows" in r.phases[1]["search"]
    assert r.phases[1]["status"] == "OPTIMAL" and r.phases[1]["bound"] == r.phases[1]["value"]


def test_budget_picks_the_heavier_telescope() -> None:
    # Budget 3 bins: T1 (weight 1) has a cell at bins 2-4, T2 (weight 3) at bins 15-17.
    a = arrays(n_tel=2)
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(a, 0, [2, 3, 4], [0, 0, 0])
    put_cells(a, 1, [15, 16, 17], [1, 1, 1])
    r = solve(tiny(a, budget_bins=3, min_scan_bins=3))
    assert_optimal(r, 3.0)
    assert np.flatnonzero(r.plans[0].scan).tolist() == [15, 16, 17]


def test_one_cell_counts_once_at_the_best_weight() -> None:
    # The same cell from both telescopes counts once, at weight 3.
    a = arrays(n_tel=2)
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(a, 0, [5, 6], [4, 4])
    put_cells(a, 1, [5, 6], [4, 4])
    assert_optimal(solve(tiny(a)), 3.0)


@pytest.mark.parametrize(("slew_bins", "objective"), [(3, 1.0), (1, 2.0)])
def test_a_roll_change_needs_a_slew(slew_bins: int, objective: float) -> None:
    # Cell 0 only at roll 0 (bins 2-4), cell 1 only at roll 180 (bins 6-8); the 1-bin gap
    # holds a 1-bin slew but not a 3-bin one.
    a = arrays(n_rolls=2)
    a.scan_ok[0, 2:5] = a.link_ok[0, 0, 2:5] = True
    a.scan_ok[1, 6:9] = a.link_ok[1, 0, 6:9] = True
    put_cells(a, 0, [2, 3, 4, 6, 7, 8], [0, 0, 0, 1, 1, 1])
    r = solve(tiny(a, slew_bins=slew_bins, min_scan_bins=3))
    assert_optimal(r, objective)
    d = r.plans[0]
    if objective == 2.0:
        assert d.slew[5] and d.roll[4] == 0 and d.roll[6] == 1


@pytest.mark.parametrize(("gap_bins", "objective"), [(0, 2.0), (1, 1.0)])
def test_handover_costs_a_reacquisition_gap(gap_bins: int, objective: float) -> None:
    # Station A covers bins 2-5, B bins 6-9; cell 0 needs bin 5 (A), cell 1 bin 6 (B).
    a = arrays(n_stations=2)
    a.scan_ok[0, 2:10] = True
    a.link_ok[0, 0, 2:6] = True
    a.link_ok[0, 1, 6:10] = True
    put_cells(a, 0, [5, 6], [0, 1])
    assert_optimal(solve(tiny(a, handover_bins=gap_bins, min_scan_bins=1)), objective)


def test_desaturations_are_spaced_and_never_during_a_scan() -> None:
    a = arrays()
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    r = solve(tiny(a, desat_bins=2, desat_max_bins=10, min_scan_bins=1))
    d = r.plans[0]
    starts = [b for b in range(NB) if d.desat[b] and (b == 0 or not d.desat[b - 1])]
    assert starts and starts[0] <= 10  # 10 bins after the start carried in, at bin 0
    assert all(b - a <= 10 for a, b in itertools.pairwise(starts))
    assert not (d.desat & d.scan).any()
    # 24 bins, each desaturation takes 2 and one is due in every 10: at least 2 of them.
    assert r.objective == NB - 2 * len(starts)
    assert_optimal(r, r.objective)


def desat_starts(d: Decisions) -> list[int]:
    return [b for b in range(NB) if d.desat[b] and (b == 0 or not d.desat[b - 1])]


@pytest.mark.parametrize(
    ("gap", "since_s", "window", "objective", "starts"),
    [
        # The deadline (gap bins after the last start, carried in at bin -since) is the
        # horizon end: none is due here, the next horizon carries the clock.
        (24, 0, NB, 24.0, []),
        (30, 360, NB, 24.0, []),
        # The deadline is the last bin, outside the scan window: a start there is on time
        # and costs no cell; one bin earlier would cost one.
        (23, 0, NB - 1, 23.0, [23]),
        (27, 240, NB - 1, 23.0, [23]),
        # Part of a bin carried in counts as a whole one: the deadline is bin 23 again.
        (24, 30, NB - 1, 23.0, [23]),
        # From that start, 12 more bins reach the horizon end: one suffices.
        (12, 0, NB, 23.0, [12]),
    ],
)
def test_a_desaturation_is_due_only_where_its_deadline_falls_in_the_horizon(
    gap: int, since_s: float, window: int, objective: float, starts: list[int]
) -> None:
    # Every bin of the scan window has a cell of its own; a desaturation takes one bin.
    a = arrays()
    a.scan_ok[0, :window] = a.link_ok[0, 0, :window] = True
    put_cells(a, 0, list(range(window)), list(range(window)))
    state = PlanState(since_desat_s=since_s)
    p = tiny(a, min_scan_bins=1, desat_bins=1, desat_max_bins=gap, state=state)
    r = solve(p)
    assert_optimal(r, objective)
    assert desat_starts(r.plans[0]) == starts
    # The greedy plan keeps the same deadline, and CP-SAT accepts it with every bin pinned.
    g = greedy_result([p])
    assert desat_starts(g.plans[0]) == starts and g.objective == objective
    pinned = solve(p, hints=g.plans, fixed=NB)
    assert pinned.feasible and pinned.objective == objective


def test_blackouts_and_the_carried_state() -> None:
    a = arrays(n_rolls=2)
    a.scan_ok[:, :] = a.link_ok[:, 0, :] = True
    a.blocked[10:14] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    r = solve(tiny(a, min_scan_bins=1, state=PlanState(roll_deg=180.0)))
    d = r.plans[0]
    assert not (d.scan[10:14] | d.slew[10:14] | d.desat[10:14]).any()
    assert d.roll[0] == 1  # starts in the carried roll
    assert_optimal(r, NB - 4)


def test_infeasible_rules_are_explained_by_family() -> None:
    # The longest window (10 bins) is shorter than the minimum scan (15 bins).
    a = arrays()
    a.scan_ok[0, 2:12] = a.link_ok[0, 0, 2:12] = True
    put_cells(a, 0, [4, 5], [0, 1])
    r = solve(tiny(a, min_scan_bins=15))
    assert not r.plans[0].scan.any()
    text = "\n".join(r.explanations[0])
    assert "windows" in text and "scan_length" in text and "minimum scan 15 min" in text


def test_greedy_follows_the_same_rules_and_cp_sat_beats_it() -> None:
    # Random windows where the greedy plan is not optimal; CP-SAT starts without its hint.
    a = arrays(n_rolls=2, n_stations=2)
    rng = np.random.default_rng(3)
    a.scan_ok[:] = rng.random(a.scan_ok.shape) < 0.8
    a.link_ok[:] = a.scan_ok[:, None, :] & (rng.random(a.link_ok.shape) < 0.7)
    put_cells(a, 0, list(range(NB)), list(rng.integers(0, 6, NB)))
    p = tiny(a, handover_bins=1, min_scan_bins=3, desat_max_bins=12, desat_bins=2)
    g = greedy_result([p])
    r = solve(p)
    assert r.status == "OPTIMAL"
    assert r.objective >= g.objective  # both in weighted cells


def test_greedy_spends_the_budget_where_cells_are_new() -> None:
    # One window 0-11 whose track stays in cell 0 for six bins, then in cell 1; budget 4.
    # The longest window first would take 0-3 (cell 0 alone); the most new cells per bin
    # takes a scan across the boundary, both cells, and CP-SAT has nothing left to prove.
    a = arrays()
    a.scan_ok[0, :12] = a.link_ok[0, 0, :12] = True
    put_cells(a, 0, list(range(12)), [0] * 6 + [1] * 6)
    p = tiny(a, budget_bins=4)
    g = greedy_result([p])
    assert g.objective == 2.0
    d = g.plans[0]
    assert d.scan[5] and d.scan[6] and d.scan.sum() <= 4
    r = solve(p, hints=g.plans)
    assert_optimal(r, 2.0)
    assert r.phases[0]["proof"] == "the hint reaches the reachable-cell bound"


def test_greedy_never_joins_scans_beyond_the_maximum() -> None:
    # T2 (weight 3) has new cells in 3-8, T1 in 0-2: the densest window, 3-8, is taken
    # first at the maximum scan of 6 bins; a window of 0-2 ending against it would make
    # one scan of 9. Greedy keeps a bin free between them instead.
    a = arrays(n_tel=2)
    a.scan_ok[0, :12] = a.link_ok[0, 0, :12] = True
    put_cells(a, 0, [0, 1, 2], [0, 1, 2])
    put_cells(a, 1, list(range(3, 9)), list(range(3, 9)))
    p = tiny(a, max_scan_bins=6)
    g = greedy_result([p])
    assert all(hi - lo <= 6 for lo, hi in runs(g.plans[0].scan))
    assert g.objective == 20.0  # T2's six cells at 3, T1's two of 0-1
    assert_optimal(solve(p, hints=g.plans), 20.0)


def test_uv_cells_fold_conjugates() -> None:
    u, v = np.array([0.0, 0.0, 21.0, -21.0, 5.0]), np.array([21.0, -21.0, 0.0, 0.0, 5.0])
    cells = uv_cells(u, v, 20.0, 1.0, 10.0)
    assert cells[0] == cells[1] and cells[2] == cells[3]  # (u,v) and (-u,-v) share a cell
    assert cells[4] == -1  # inside the long-baseline threshold


def test_day_windows_cover_the_whole_horizon() -> None:
    from vlbisched.planning.planner import window_starts

    assert window_starts(576, 288) == [0, 144, 288]  # two days of 300 s bins
    assert window_starts(374, 288) == [0, 86]  # the last window ends the horizon
    assert window_starts(100, 288) == [0]
    for n in range(289, 2000, 37):
        starts = window_starts(n, 288)
        covered = np.zeros(n, bool)
        for lo in starts:
            covered[lo : lo + 288] = True
        assert covered.all() and starts[-1] + 288 == n


def test_fixed_bins_keep_the_hint_and_a_hint_that_breaks_a_rule_is_not_trusted() -> None:
    # Budget 2 bins: T1's cell at bins 2-3 (weight 1), T2's at 15-16 (weight 3).
    a = arrays(n_tel=2)
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(a, 0, [2, 3], [0, 0])
    put_cells(a, 1, [15, 16], [1, 1])
    p = tiny(a, budget_bins=2)

    def plan(bins: list[int]) -> Decisions:
        d = Decisions.idle(NB)
        roll, scan, station = np.zeros(NB, np.int64), d.scan.copy(), d.station.copy()
        scan[bins] = True
        station[bins] = 0
        return Decisions(roll, scan, station, d.desat, d.slew)

    assert solve(p, hints=[plan([2, 3])]).objective == 3.0
    pinned = solve(p, hints=[plan([2, 3])], fixed=10)
    assert pinned.feasible and pinned.objective == 1.0
    assert np.flatnonzero(pinned.plans[0].scan).tolist() == [2, 3]
    # Both scans break the budget: the hint scores 4 but is not what the result keeps.
    broken = solve(p, hints=[plan([2, 3, 15, 16])], fixed=10)
    assert broken.feasible and broken.objective == 1.0
    with pytest.raises(ValueError, match="give hints"):
        solve(p, fixed=10)


def test_data_the_cells_cost_is_proven_with_no_search() -> None:
    # A 4-bin budget: cell 0 is only at bins 0-1, worth 100 a bin; bins 4-11 are worth 300
    # and hold cell 1 (bins 2-3 cannot point). Every plan keeping both cells takes 800 of
    # data, against 1200 for the best runs alone: that proves the tie-break, no search.
    from vlbisched.planning.planner import _Model
    from vlbisched.planning.problem import covered_data_bound, legal_scan_bins, scan_runs_bound

    a = arrays(n_rolls=1, n_tel=2)
    a.scan_ok[0, [0, 1, *range(4, 12)]] = a.link_ok[0, 0, [0, 1, *range(4, 12)]] = True
    put_cells(a, 0, [0, 1], [0, 0])
    put_cells(a, 1, list(range(4, 12)), [1] * 8)
    p = tiny(a, budget_bins=4, min_scan_bins=2)
    w = _Model(p).data_weights()
    assert scan_runs_bound(p, w) == 1200
    assert covered_data_bound(p, legal_scan_bins(p), w, target=800) == 800
    result = solve(p, hints=greedy_result([p]).plans)
    assert result.objective == 4.0
    tie_break = result.phases[1]
    assert "entering every cell" in tie_break["proof"] and tie_break["solve_time_s"] == 0.0


def scanning(bins: Iterable[int]) -> Decisions:
    """A plan at roll 0 scanning ``bins`` with station 0's link, and nothing else."""
    on = np.zeros(NB, bool)
    on[list(bins)] = True
    return Decisions(
        roll=np.zeros(NB, np.int64),
        scan=on,
        station=np.where(on, 0, -1),
        desat=np.zeros(NB, bool),
        slew=np.zeros(NB, bool),
    )


def test_a_hint_the_model_rejects_is_never_the_plan() -> None:
    # Carried in at roll 180, the hint scans at roll 0 from bin 5 with no slew: it reaches
    # the cell bound but breaks the model. With no time to search, the result is no plan
    # (UNKNOWN), not the hint with a first phase "proven" by it.
    from vlbisched.planning.problem import PlanState

    a = arrays(n_rolls=2, n_tel=1)
    a.scan_ok[0, 5:11] = a.link_ok[0, 0, 5:11] = True
    put_cells(a, 0, list(range(5, 11)), list(range(6)))
    p = tiny(a, state=PlanState(180.0))
    bad = scanning(range(5, 11))
    hurried = solve(p, hints=[bad], time_limit_s=1e-5)
    assert "proof" not in hurried.phases[0] and not hurried.plans[0].scan.any()
    searched = solve(p, hints=[bad])
    assert searched.objective == 6.0 and searched.plans[0].slew[2:5].all()


def test_a_repair_pins_its_flown_bins_even_when_its_hint_breaks_the_battery() -> None:
    # The old plan scans bins 2-9 and 14-21, more than the battery carries; 0-5 are flown.
    # Planned freely, the day would scan only the later, heavier cells; the repair keeps
    # the scan under way at bin 5 (it had dropped the pins with the hint).
    from vlbisched.planning.result import power_ok

    a = arrays(n_tel=2)
    for lo, hi in ((2, 10), (14, 22)):
        a.scan_ok[0, lo:hi] = a.link_ok[0, 0, lo:hi] = True
    put_cells(a, 0, list(range(2, 10)), list(range(8)))
    put_cells(a, 1, list(range(14, 22)), list(range(8, 16)))
    p = tiny(a, energy=units(bus=10, observing=20, floor=50, soc0=400), soc0_wh=4.0)
    assert not solve(p).plans[0].scan[2:6].any()
    old = scanning([*range(2, 10), *range(14, 22)])
    assert not power_ok(p, old)
    repaired = solve(p, hints=[old], fixed=6)
    assert repaired.feasible and repaired.plans[0].scan[2:6].all()


def test_a_day_window_at_its_own_bound_is_not_searched(monkeypatch: pytest.MonkeyPatch) -> None:
    # Two days of 12 two-hour bins, a cell per bin: greedy scans everything, every cell.
    # With the horizon's bound made loose, the cell phase searches day windows; each
    # window's own bound (the cells its plan outside already holds, plus what it can add)
    # is what the hint has, so no window is searched and the plan is the hint's.
    import vlbisched.planning.planner as planner

    a = arrays()
    a.scan_ok[0] = a.link_ok[0, 0] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    p = tiny(a, resolution_s=7200.0, day=np.repeat([0, 1], NB // 2), n_cells=NB)
    loose = planner.cell_upper_bound
    monkeypatch.setattr(planner, "cell_upper_bound", lambda *x: loose(*x) + 500)
    r = solve(p, hints=greedy_result([p]).plans)
    cells = r.phases[0]
    assert cells["search"] == "3 day windows, 3 at their bound"
    assert cells["deterministic_time_s"] == 0.0 and cells["branches"] == 0
    assert r.objective == float(NB) and r.plans[0].scan.all()


def test_a_cell_off_a_long_visible_baseline_is_refused() -> None:
    # The model would fill such a cell while the bounds and the score never count it.
    a = arrays()
    a.scan_ok[0] = a.link_ok[0, 0] = True
    put_cells(a, 0, [3], [0])
    a.long[0, 3] = False
    with pytest.raises(ValueError, match="cell must be -1 where a baseline is not long"):
        tiny(a)


def test_a_tie_break_short_of_its_bound_is_searched_at_the_scan_edges() -> None:
    # A 4-bin budget; cell 0 at bins 6-7, data worth 1 a bin at bins 6-13. The start scans
    # 4-7: the cell, but 2 bins of data where 4 are reachable. Within a tie-break gap that
    # skips the whole model's search, the edge search frees the bins around where the start
    # and the best runs of data differ, the rest fixed, and reaches the bound: 4 bins.
    from dataclasses import replace

    a = arrays()
    a.scan_ok[0, 2:21] = a.link_ok[0, 0, 2:21] = True
    put_cells(a, 0, [6, 7], [0, 0])
    a.visible[0, 6:14] = True
    uv = np.zeros((1, NB), np.int64)
    uv[0, 6:14] = 1
    p = tiny(a, budget_bins=4, uv_weight=uv)
    p = replace(p, settings=replace(p.settings, tie_break_gap=0.6))
    result = solve(p, hints=[scanning(range(4, 8))])
    cells, tie = result.phases
    assert cells["status"] == "OPTIMAL" and result.objective == 1.0
    assert tie["status"] == "OPTIMAL" and tie["value"] == tie["bound"] == 4 * tidy_scale([p])
    assert tie["edge_search"]["status"] == "OPTIMAL"
    scan = np.flatnonzero(result.plans[0].scan)
    assert scan.size == 4 and set(scan) <= set(range(6, 14)) and {6, 7} & set(scan)
