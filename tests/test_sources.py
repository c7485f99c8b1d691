"""Several sources in one plan: attitude states per (source, roll), slews timed by their
eigen-axis angle, and a validator that checks each scan against its own source."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.test_planner import NB, arrays, assert_optimal, tiny
from vlbisched.planning.greedy import greedy_result
from vlbisched.planning.planner import solve
from vlbisched.planning.problem import (
    PlanProblem,
    PlanState,
    data_reach,
    eigen_angle_deg,
    runs,
)

# States: (A, roll 0), (A, roll 180), (B, roll 0). A roll flip takes 3 bins, a change of
# source 2 (a small angle on the sky) or 4 (to the flipped roll).
MATRIX = np.array([[0, 3, 2], [3, 0, 4], [2, 4, 0]])


def two_sources(a_bins: range, b_bins: range, **kw) -> PlanProblem:  # type: ignore[no-untyped-def]
    """Source A observable in ``a_bins`` at roll 0, B in ``b_bins``; one telescope row per
    source, a cell per data bin (A's cells 0.., B's from 100)."""
    a = arrays(n_rolls=3, n_tel=2)
    for b in a_bins:
        a.scan_ok[0, b] = a.link_ok[0, 0, b] = True
        a.visible[0, b] = a.long[0, b] = True
        a.cell[0, b] = b
    for b in b_bins:
        a.scan_ok[2, b] = a.link_ok[2, 0, b] = True
        a.visible[1, b] = a.long[1, b] = True
        a.cell[1, b] = 100 + b
    base = dict(
        roll_states=[0.0, 180.0, 0.0],
        telescopes=["T1", "T1"],
        weights=np.array([100, 100]),
        n_cells=200,
        sources=("A", "B"),
        state_source=(0, 0, 1),
        row_source=np.array([0, 1]),
        slew_matrix=MATRIX,
        source="A,B",
    )
    base.update(kw)
    return tiny(a, **base)


def test_the_plan_takes_both_sources_with_a_slew_of_its_pair() -> None:
    # A holds bins 0-9, B bins 12-23: scan A 0-9, a 2-bin slew in 10-11, scan B 12-23 gives
    # every cell of both, 22; either source alone gives 10 or 12.
    p = two_sources(range(10), range(12, NB))
    r = solve(p)
    assert_optimal(r, 22.0)
    d = r.plans[0]
    assert runs(d.slew) == [(10, 12)]
    assert d.roll[:10].tolist() == [0] * 10 and d.roll[12:].tolist() == [2] * 12
    alone = [solve(two_sources(range(10), range(0))), solve(two_sources(range(0), range(12, NB)))]
    assert [x.objective for x in alone] == [10.0, 12.0]


def test_data_reach_is_each_source_own_legal_bins_with_uv_points() -> None:
    # A's (u,v) points stop at bin 6 though its link goes on to 9; B has a link in 12-23 but
    # a 1-bin piece at 12, short of the 2-bin minimum scan once bin 13 loses its link.
    p = two_sources(range(10), range(12, NB))
    uv = p.uv_weight.copy()
    uv[0, 6:] = 0
    link = p.link_ok.copy()
    link[2, 0, 13] = False
    p = replace(p, uv_weight=uv, link_ok=link, handover_bins=0)
    reach = data_reach(p)
    assert np.flatnonzero(reach[0]).tolist() == list(range(6))
    assert np.flatnonzero(reach[1]).tolist() == list(range(14, NB))


def test_a_source_change_waits_for_its_slew() -> None:
    # A holds 0-11 and B 12-23, no gap between: going from A to B costs the 2 bins of the
    # slew, taken from either side; 22 of the 24 cells.
    r = solve(two_sources(range(12), range(12, NB)))
    assert_optimal(r, 22.0)
    d = r.plans[0]
    ((lo, hi),) = runs(d.slew)
    assert hi - lo == 2
    # From roll 180 of A (carried in) to B the slew takes 4 bins.
    r = solve(two_sources(range(0), range(NB), state=PlanState(roll_deg=180.0, source="A")))
    d = r.plans[0]
    assert runs(d.slew) == [(0, 4)] and r.objective == NB - 4


def test_greedy_plans_several_sources_under_the_same_rules() -> None:
    p = two_sources(range(10), range(12, NB))
    g = greedy_result([p]).plans[0]
    assert g.scan[:10].all() and g.scan[12:].all()
    assert runs(g.slew) == [(10, 12)]


def test_greedy_shares_the_budget_between_sources() -> None:
    # A's track crosses cells 0 and 1 in 0-11, B's cells 100 and 101 in 12-23; budget 8.
    # The longest window first spends it all on A (2 cells); the most new cells per bin
    # takes both boundaries, A's and then B's after a 2-bin slew: all 4 cells.
    p = two_sources(range(12), range(12, NB), budget_bins=8)
    half = np.arange(NB) // 6  # 0, 1 on A's bins, 2, 3 on B's
    cell = np.stack([np.where(half < 2, half, -1), np.where(half >= 2, 98 + half, -1)])
    p = replace(p, cell=cell)
    g = greedy_result([p])
    assert g.objective == 4.0
    d = g.plans[0]
    assert d.scan[5] and d.scan[6] and d.scan[17] and d.scan[18]
    assert d.scan.sum() <= 8 and len(runs(d.slew)) == 1
    assert_optimal(solve(p, hints=g.plans), 4.0)


def test_field_metrics_are_of_each_source_not_pooled() -> None:
    # A's (u,v) points lie along u, B's along v: each alone is a line, whose beam is
    # unbounded across it, while pooled they would make a cross of one bounded beam.
    from vlbisched.core.uv import field_metrics
    from vlbisched.schedules.schedule import plan_metrics

    r = np.linspace(1.0, 10.0, NB)
    u, v = np.zeros((2, NB)), np.zeros((2, NB))
    u[0], v[1] = r, r
    p = two_sources(range(10), range(12, NB), u_glambda=u, v_glambda=v)
    d = solve(p).plans[0]
    m = plan_metrics(p, d, [], None, fov_uas=100.0)
    taken = p.taken(d)
    assert taken[0].any() and taken[1].any()
    assert list(m["by_source"]) == ["A", "B"]
    for k, name in enumerate(("A", "B")):
        own = field_metrics(u[k][taken[k]], v[k][taken[k]], 100.0)
        assert m["by_source"][name] == own
        assert own["beam_major_uas"] is None
    pooled = field_metrics(u[taken], v[taken], 100.0)
    assert pooled["beam_major_uas"] is not None
    for name in ("A", "B"):
        assert pooled["uv_filling_fraction"] != m["by_source"][name]["uv_filling_fraction"]
    # Several images: no pooled figure at the top as if they were one.
    assert "uv_filling_fraction" not in m and "beam_major_uas" not in m
    # One source keeps the top-level keys, and no by_source.
    one = two_sources(range(10), range(0), u_glambda=u, v_glambda=v)
    one = replace(one, sources=("A",), state_source=(0, 0, 0), row_source=np.array([0, 0]))
    d1 = solve(one).plans[0]
    m1 = plan_metrics(one, d1, [], None, fov_uas=100.0)
    assert "by_source" not in m1
    t1 = one.taken(d1)
    assert {k: m1[k] for k in pooled} == field_metrics(u[t1], v[t1], 100.0)


def test_state_labels_and_unknown_state_source() -> None:
    from vlbisched.errors import ScenarioError

    p = two_sources(range(10), range(12, NB))
    assert [p.state_label(i) for i in range(3)] == ["A roll 0", "A roll 180", "B roll 0"]
    assert p.roll_index(0.0, "b") == 2
    with pytest.raises(ScenarioError, match="not one of the plan's sources"):
        p.roll_index(0.0, "C")


def test_eigen_angles_of_rolls_and_sources() -> None:
    from vlbisched.core.attitude import Pointing, source_vector

    def at(ra: float, dec: float, roll: float) -> np.ndarray:
        axis = np.array([0.0, 1.0, 0.0])
        return Pointing(source_vector(ra, dec), np.radians([roll]), axis).matrix()[0]

    # A roll flip about the boresight is 180 deg; two sources on the equator 30 deg apart,
    # both with the roll reference north, differ by a 30 deg turn about the pole.
    assert eigen_angle_deg(at(10, 0, 0), at(10, 0, 180)) == pytest.approx(180.0, abs=1e-6)
    assert eigen_angle_deg(at(10, 0, 0), at(40, 0, 0)) == pytest.approx(30.0, abs=1e-9)
    assert eigen_angle_deg(at(10, 0, 0), at(10, 0, 90)) == pytest.approx(90.0, abs=1e-9)


def _source_bins(d, source: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    state_source = np.array([0, 0, 1])
    return np.flatnonzero(d.scan & (state_source[np.maximum(d.roll, 0)] == source))


def test_a_source_keeps_its_maximum_per_day() -> None:
    # A at most 4 bins a day: 4 of A's cells and all 12 of B's.
    p = two_sources(range(10), range(12, NB), source_max_bins=(4, -1))
    r = solve(p)
    assert_optimal(r, 16.0)
    assert _source_bins(r.plans[0], 0).size == 4
    g = greedy_result([p]).plans[0]
    assert _source_bins(g, 0).size <= 4


def test_a_source_gets_its_minimum_per_day() -> None:
    # Budget 14 bins; B's baselines weigh 3. Alone, B takes its 12 bins and A 2 (38); with
    # a 6-bin minimum for A: A 6 bins, a 2-bin slew, B 8 bins (6 + 24 = 30).
    weights = np.array([100, 300])
    free = solve(two_sources(range(10), range(12, NB), budget_bins=14, weights=weights))
    assert free.objective == 38.0
    p = two_sources(
        range(10), range(12, NB), budget_bins=14, weights=weights, source_min_bins=(6, 0)
    )
    r = solve(p)
    assert_optimal(r, 30.0)
    assert _source_bins(r.plans[0], 0).size == 6
    g = greedy_result([p]).plans[0]
    assert _source_bins(g, 0).size >= 6


def test_target_data_needs_a_recent_calibrator() -> None:
    # B is a calibrator (bins 0-3), A a target (6-23); target data at most 5 bins after the
    # last calibrator bin: B 0-3, slew 4-5, A 6-8. 4 + 3 = 7 cells (A alone would give 18).
    p = two_sources(
        range(6, NB), range(4), source_roles=("target", "calibrator"), calibrator_bins=5
    )
    r = solve(p)
    assert_optimal(r, 7.0)
    assert _source_bins(r.plans[0], 0).max() == 8
    g = greedy_result([p]).plans[0]
    assert _source_bins(g, 0).size == 0 or _source_bins(g, 0).max() <= 8


def test_the_day_opens_on_a_fringe_finder() -> None:
    # A (target) all day, B a fringe finder at bins 10-13: nothing of A before B; B from
    # 10 (to 12 or 13), a 2-bin slew, A to the end: 12 cells (A alone would give 24), and
    # 12 bins of data either way.
    p = two_sources(
        range(NB), range(10, 14), source_roles=("target", "fringe_finder"), fringe_first=True
    )
    r = solve(p)
    assert_optimal(r, 12.0)
    d = r.plans[0]
    b, a = _source_bins(d, 1), _source_bins(d, 0)
    assert np.flatnonzero(d.scan)[0] == 10 and b.tolist() in ([10, 11, 12], [10, 11, 12, 13])
    assert a.tolist() == list(range(b[-1] + 3, NB))
    g = greedy_result([p]).plans[0]
    first = np.flatnonzero(g.scan)
    assert first.size == 0 or first[0] in _source_bins(g, 1)


def test_the_greedy_hint_is_a_complete_solution_of_the_timed_model() -> None:
    # A, then B, then A again: two source changes. Every variable fixed at its hinted
    # value must leave the model feasible (a hint CP-SAT can take as its first solution).
    from ortools.sat.python import cp_model

    from vlbisched.planning.greedy import greedy_plan
    from vlbisched.planning.planner import _hint, _Model

    p = two_sources(list(range(6)) + list(range(16, NB)), range(8, 14))
    plan = greedy_plan(p)
    assert len(runs(plan.slew)) == 2
    mod = _Model(p)
    mod.build()
    mod.cell_terms()
    _hint(mod, plan)
    hint = mod.m.proto.solution_hint
    assert len(hint.vars) == len(mod.m.proto.variables)
    for i, v in zip(hint.vars, hint.values, strict=True):
        mod.m.add(mod.m.get_int_var_from_proto_index(i) == v)
    solver = cp_model.CpSolver()
    assert solver.status_name(solver.solve(mod.m)) == "OPTIMAL"


def test_the_calibrator_clock_carries_into_the_next_horizon() -> None:
    # Day 1: only B (the calibrator) can be scanned, bins 16-21; the clock leaves with the
    # 2 bins after its last bin (120 s). Day 2: only A (a target), data at most 8 bins
    # after a calibrator bin. The one carried in sits at bin -3, so A's data may run to
    # bin 5; the spacecraft holds B, so a 2-bin slew (0-1) comes first: A 2-5, 4 cells.
    # Without the clock no target data at all.
    from vlbisched.schedules.schedule import _state_out

    roles = {"source_roles": ("target", "calibrator"), "calibrator_bins": 8}
    day1 = two_sources(range(0), range(16, 22), **roles)
    r1 = solve(day1)
    assert_optimal(r1, 6.0)
    carried = _state_out(day1, r1.plans[0], None)
    assert carried.since_calibrator_s == 120.0 and carried.source == "B"
    day2 = two_sources(range(NB), range(0), state=carried, **roles)
    assert day2.carried_calibrator_bin == -3
    r2 = solve(day2)
    assert_optimal(r2, 4.0)
    d = r2.plans[0]
    assert runs(d.slew) == [(0, 2)] and _source_bins(d, 0).tolist() == [2, 3, 4, 5]
    # No calibrator on day 2: the clock ages by the horizon.
    assert _state_out(day2, d, None).since_calibrator_s == 120.0 + NB * 60.0
    cold = two_sources(
        range(NB), range(0), state=replace(carried, since_calibrator_s=None), **roles
    )
    assert solve(cold).objective == 0.0
    # Half a bin more is rounded to the safe side: one bin less for A.
    later = two_sources(
        range(NB), range(0), state=replace(carried, since_calibrator_s=150.0), **roles
    )
    assert later.carried_calibrator_bin == -4
    assert solve(later).objective == 3.0
    # Greedy uses the carried clock too, and a plan that does keeps the rules.
    from vlbisched.planning.result import source_rules_ok

    g = greedy_result([day2]).plans[0]
    assert _source_bins(g, 0).tolist() == [2, 3, 4, 5]
    assert source_rules_ok(day2, g) and source_rules_ok(day2, d)
    assert not source_rules_ok(cold, d)


def test_the_calibrator_clock_is_written_and_read_back() -> None:
    from vlbisched.schedules.files import StateRecord

    record = StateRecord(since_calibrator_s=120.0)
    assert StateRecord.model_validate_json(record.model_dump_json()).since_calibrator_s == 120.0
    assert StateRecord().since_calibrator_s is None


def test_longest_first_never_joins_a_minimum_scan_beyond_the_maximum() -> None:
    # A's minimum of 4 bins is taken first, 0-3; the second pass then extends that scan,
    # but only up to the 8-bin maximum (it made one scan of 12 before).
    from vlbisched.planning.greedy import _longest_first

    p = two_sources(range(NB), range(0), max_scan_bins=8, source_min_bins=(4, 0))
    d = _longest_first(p)
    assert runs(d.scan) and all(hi - lo <= 8 for lo, hi in runs(d.scan))
    assert greedy_result([p]).plans[0].scan.sum() >= 8
