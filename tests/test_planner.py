"""The CP-SAT planner on small instances whose optimum is worked out by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vlbisched.greedy import greedy_plan
from vlbisched.planner import TIDY_SCALE, solve
from vlbisched.problem import PlanProblem, PlanState, uv_cells
from vlbisched.scenario import PlannerSettings

NB = 24


def tiny(**kw) -> PlanProblem:  # type: ignore[no-untyped-def]
    """24 one-minute bins, one roll state, one station, one telescope (weight 1)."""
    n_rolls = kw.pop("n_rolls", 1)
    n_stations = kw.pop("n_stations", 1)
    n_tel = kw.pop("n_tel", 1)
    base = dict(
        timeline=None,
        settings=PlannerSettings(resolution_s=60.0, time_limit_s=10.0, workers=1),
        resolution_s=60.0,
        n_bins=NB,
        roll_states=[0.0, 180.0][:n_rolls],
        stations=["A", "B"][:n_stations],
        telescopes=["T1", "T2"][:n_tel],
        weights=np.array([100, 300][:n_tel]),
        scan_ok=np.zeros((n_rolls, NB), bool),
        link_ok=np.zeros((n_rolls, n_stations, NB), bool),
        blocked=np.zeros(NB, bool),
        day=np.zeros(NB, dtype=np.int64),
        visible=np.zeros((n_tel, NB), bool),
        long=np.zeros((n_tel, NB), bool),
        cell=np.full((n_tel, NB), -1, dtype=np.int64),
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


def put_cells(p: PlanProblem, tel: int, bins: list[int], cells: list[int]) -> None:
    for b, c in zip(bins, cells, strict=True):
        p.visible[tel, b] = p.long[tel, b] = True
        p.cell[tel, b] = c


def assert_optimal(result, objective: float) -> None:  # type: ignore[no-untyped-def]
    assert result.status == "OPTIMAL"
    assert result.objective == result.bound == objective
    assert result.gap == 0.0


def test_two_cells_in_one_window() -> None:
    # Window bins 2..11; cells 0 and 1 at bins 4-5 and 6-7: one scan over 4..7 fills both,
    # worth 2 x 100. Phase two: 4 long-baseline bins x 100, with no idle pointing.
    p = tiny()
    p.scan_ok[0, 2:12] = p.link_ok[0, 0, 2:12] = True
    put_cells(p, 0, [4, 5, 6, 7], [0, 0, 1, 1])
    r = solve(p)
    assert_optimal(r, 200)
    assert r.phases[1]["status"] == "OPTIMAL"
    assert r.phases[1]["value"] == TIDY_SCALE * 400 - 0
    assert np.flatnonzero(r.scan).tolist() == [4, 5, 6, 7]


def test_budget_picks_the_heavier_telescope() -> None:
    # Budget 3 bins: T1 (weight 1) has a cell at bins 2-4, T2 (weight 3) at bins 15-17.
    p = tiny(n_tel=2, budget_bins=3, min_scan_bins=3)
    p.scan_ok[0, :] = p.link_ok[0, 0, :] = True
    put_cells(p, 0, [2, 3, 4], [0, 0, 0])
    put_cells(p, 1, [15, 16, 17], [1, 1, 1])
    r = solve(p)
    assert_optimal(r, 300)
    assert np.flatnonzero(r.scan).tolist() == [15, 16, 17]


def test_one_cell_counts_once_at_the_best_weight() -> None:
    # The same cell from both telescopes counts once, at weight 3.
    p = tiny(n_tel=2)
    p.scan_ok[0, :] = p.link_ok[0, 0, :] = True
    put_cells(p, 0, [5, 6], [4, 4])
    put_cells(p, 1, [5, 6], [4, 4])
    assert_optimal(solve(p), 300)


@pytest.mark.parametrize(("slew_bins", "objective"), [(3, 100), (1, 200)])
def test_a_roll_change_needs_a_slew(slew_bins: int, objective: int) -> None:
    # Cell 0 only at roll 0 (bins 2-4), cell 1 only at roll 180 (bins 6-8); the 1-bin gap
    # holds a 1-bin slew but not a 3-bin one.
    p = tiny(n_rolls=2, slew_bins=slew_bins, min_scan_bins=3)
    p.scan_ok[0, 2:5] = p.link_ok[0, 0, 2:5] = True
    p.scan_ok[1, 6:9] = p.link_ok[1, 0, 6:9] = True
    put_cells(p, 0, [2, 3, 4, 6, 7, 8], [0, 0, 0, 1, 1, 1])
    r = solve(p)
    assert_optimal(r, objective)
    if objective == 200:
        assert r.slew[5] and r.roll[4] == 0 and r.roll[6] == 1


@pytest.mark.parametrize(("gap_bins", "objective"), [(0, 200), (1, 100)])
def test_handover_costs_a_reacquisition_gap(gap_bins: int, objective: int) -> None:
    # Station A covers bins 2-5, B bins 6-9; cell 0 needs bin 5 (A), cell 1 bin 6 (B).
    p = tiny(n_stations=2, handover_bins=gap_bins, min_scan_bins=1)
    p.scan_ok[0, 2:10] = True
    p.link_ok[0, 0, 2:6] = True
    p.link_ok[0, 1, 6:10] = True
    put_cells(p, 0, [5, 6], [0, 1])
    assert_optimal(solve(p), objective)


def test_desaturations_are_spaced_and_never_during_a_scan() -> None:
    p = tiny(desat_bins=2, desat_max_bins=10, min_scan_bins=1)
    p.scan_ok[0, :] = p.link_ok[0, 0, :] = True
    put_cells(p, 0, list(range(NB)), list(range(NB)))
    r = solve(p)
    starts = [b for b in range(NB) if r.desat[b] and (b == 0 or not r.desat[b - 1])]
    assert starts and starts[0] <= 9
    assert all(b - a <= 10 for a, b in itertools.pairwise(starts))
    assert not (r.desat & r.scan).any()
    # 24 bins, each desaturation takes 2 and one is due in every 10: at least 2 of them.
    assert r.objective == 100 * (NB - 2 * len(starts))
    assert_optimal(r, r.objective)


def test_blackouts_and_the_carried_state() -> None:
    p = tiny(n_rolls=2, min_scan_bins=1, state=PlanState(roll_deg=180.0))
    p.scan_ok[:, :] = p.link_ok[:, 0, :] = True
    p.blocked[10:14] = True
    put_cells(p, 0, list(range(NB)), list(range(NB)))
    r = solve(p)
    assert not (r.scan[10:14] | r.slew[10:14] | r.desat[10:14]).any()
    assert r.roll[0] == 1  # starts in the carried roll
    assert_optimal(r, 100 * (NB - 4))


def test_infeasible_rules_are_explained_by_family() -> None:
    # The longest window (10 bins) is shorter than the minimum scan (15 bins).
    p = tiny(min_scan_bins=15)
    p.scan_ok[0, 2:12] = p.link_ok[0, 0, 2:12] = True
    put_cells(p, 0, [4, 5], [0, 1])
    r = solve(p)
    assert not r.scan.any()
    text = "\n".join(r.explanation)
    assert "windows" in text and "scan_length" in text and "minimum scan 15 min" in text


def test_greedy_follows_the_same_rules_and_cp_sat_beats_it() -> None:
    p = tiny(
        n_rolls=2, n_stations=2, handover_bins=1, min_scan_bins=3, desat_max_bins=12, desat_bins=2
    )
    rng = np.random.default_rng(3)
    p.scan_ok[:] = rng.random(p.scan_ok.shape) < 0.8
    p.link_ok[:] = p.scan_ok[:, None, :] & (rng.random(p.link_ok.shape) < 0.7)
    put_cells(p, 0, list(range(NB)), list(rng.integers(0, 6, NB)))
    g = greedy_plan(p)
    r = solve(p, hint=g)
    assert r.status == "OPTIMAL"
    assert r.objective >= g.objective * 100  # greedy reports weighted cells, CP-SAT hundredths


def test_uv_cells_fold_conjugates() -> None:
    u, v = np.array([0.0, 0.0, 21.0, -21.0, 5.0]), np.array([21.0, -21.0, 0.0, 0.0, 5.0])
    cells = uv_cells(u, v, 20.0, 1.0, 10.0)
    assert cells[0] == cells[1] and cells[2] == cells[3]  # (u,v) and (-u,-v) share a cell
    assert cells[4] == -1  # inside the long-baseline threshold


def test_day_windows_cover_the_whole_horizon() -> None:
    from vlbisched.planner import window_starts

    assert window_starts(576, 288) == [0, 144, 288]  # two days of 300 s bins
    assert window_starts(374, 288) == [0, 86]  # the last window ends the horizon
    assert window_starts(100, 288) == [0]
    for n in range(289, 2000, 37):
        starts = window_starts(n, 288)
        covered = np.zeros(n, bool)
        for lo in starts:
            covered[lo : lo + 288] = True
        assert covered.all() and starts[-1] + 288 == n
