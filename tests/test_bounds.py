"""The planner's bounds against exhaustive search: every way to point a few bins."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from tests.test_planner import NB, arrays, put_cells, tiny, units
from vlbisched.planning.problem import (
    PlanProblem,
    PlanState,
    cell_runs_bound,
    covered_data_bound,
    holdable,
    legal_scan_bins,
    scan_runs_bound,
    slewed_runs_bound,
    window_cell_bound,
)

N = 8  # bins that may point; the rest of the tiny horizon may not
DAY = np.r_[np.zeros(4, np.int64), np.ones(NB - 4, np.int64)]


def random_problem(rng: np.random.Generator, n_sources: int) -> PlanProblem:
    """``n_sources`` sources, a roll state and a telescope row each; the first N bins may
    point where a random mask allows; random cells (several bins share some)."""
    a = arrays(n_rolls=n_sources, n_tel=n_sources)
    for s in range(n_sources):
        ok = rng.random(N) < 0.8
        a.scan_ok[s, :N] = a.link_ok[s, 0, :N] = ok
        seen = ok & (rng.random(N) < 0.7)
        a.visible[s, :N] = a.long[s, :N] = seen
        a.cell[s, :N] = np.where(seen, rng.integers(0, 3, N), -1)
    return tiny(
        a,
        roll_states=[0.0] * n_sources,
        telescopes=["T"] * n_sources,
        weights=rng.integers(1, 4, n_sources) * 100,
        sources=tuple("AB"[:n_sources]),
        state_source=tuple(range(n_sources)),
        row_source=np.arange(n_sources),
        slew_matrix=np.ones((n_sources, n_sources), np.int64) - np.eye(n_sources, dtype=np.int64),
        source=",".join("AB"[:n_sources]),
        min_scan_bins=int(rng.integers(1, 4)),
        budget_bins=int(rng.integers(2, 7)),
        day=DAY,
        n_cells=3,
    )


def pointings(p: PlanProblem, n_sources: int, gap: int = 1):  # type: ignore[no-untyped-def]
    """Every legal way to point the first N bins: -1 (not) or a source per bin, runs of
    one source at least the minimum scan, ``gap`` idle bins at least between two sources,
    each day within its budget."""
    ok = p.scan_ok[:, :N] & p.link_ok[:, 0, :N]
    for choice in itertools.product(range(-1, n_sources), repeat=N):
        c = np.array(choice)
        if any(x >= 0 and not ok[x, b] for b, x in enumerate(choice)):
            continue
        on = [(b, x) for b, x in enumerate(choice) if x >= 0]
        if any(x != y and b2 - b1 <= gap for (b1, x), (b2, y) in itertools.pairwise(on)):
            continue
        edges = np.flatnonzero(np.diff(np.r_[-1, c, -1]) != 0)
        lengths = [(hi - lo, c[lo]) for lo, hi in itertools.pairwise(edges)]
        if any(n < p.min_scan_bins for n, x in lengths if x >= 0):
            continue
        if any(((c >= 0) & (DAY[:N] == d)).sum() > p.budget_bins for d in (0, 1)):
            continue
        yield c


def _worth(c: np.ndarray, start: np.ndarray, more: np.ndarray) -> int:
    """A pointing's worth: ``start`` where a run of a source begins, ``more`` after."""
    return sum(
        int(start[x, b] if b == 0 or c[b - 1] != x else more[x, b])
        for b, x in enumerate(c.tolist())
        if x >= 0
    )


def test_the_scan_runs_bound_is_the_best_pointing_and_traces_it() -> None:
    rng = np.random.default_rng(7)
    for n_sources in (1, 2):
        for _ in range(25):
            p = random_problem(rng, n_sources)
            start = np.zeros((n_sources, NB), np.int64)
            more = np.zeros((n_sources, NB), np.int64)
            start[:, :N] = rng.integers(0, 50, (n_sources, N))
            more[:, :N] = rng.integers(0, 50, (n_sources, N))

            best = max(_worth(c, start, more) for c in pointings(p, n_sources))
            found: list[np.ndarray] = []
            assert scan_runs_bound(p, start, more, found) == best
            on = found[0]
            assert not on[:, N:].any() and (on.sum(axis=0) <= 1).all()
            traced = np.where(on[:, :N].any(axis=0), on[:, :N].argmax(axis=0), -1)
            assert any(np.array_equal(traced, c) for c in pointings(p, n_sources))
            assert _worth(traced, start, more) == best


def _slewed_worth(c: np.ndarray, credit: np.ndarray, gaps: np.ndarray, lo: int) -> int | None:
    """A pointing's worth under :func:`slewed_runs_bound`'s rules, None if they forbid it:
    ``credit[t]`` where a run starts ``t`` idle bins after a run of its own source (``K``
    after another's, capped, or first), ``credit[0]`` after; ``gaps`` idle bins between
    runs of two sources."""
    big_k = credit.shape[0] - 1
    edges = np.flatnonzero(np.diff(np.r_[-1, c, -1]) != 0)
    scans = [(lo_, hi, int(c[lo_])) for lo_, hi in itertools.pairwise(edges) if c[lo_] >= 0]
    total, before = 0, None
    for a, b, x in scans:
        if b - a < lo:
            return None
        t = big_k
        if before is not None:
            idle = a - before[0]
            if before[1] != x and idle < gaps[before[1], x]:
                return None
            t = min(idle, big_k) if before[1] == x else big_k
        total += int(credit[t, x, a]) + int(credit[0, x, a + 1 : b].sum())
        before = (b, x)
    return total


def test_the_slewed_runs_bound_is_the_best_pointing_and_traces_it() -> None:
    rng = np.random.default_rng(8)
    for _ in range(30):
        p = random_problem(rng, 2)
        g = int(rng.integers(1, 4))
        gaps = np.array([[0, g], [g, 0]])
        big_k = int(rng.integers(g, 5))
        credit = np.zeros((big_k + 1, 2, NB), np.int64)
        credit[:, :, :N] = rng.integers(0, 50, (big_k + 1, 2, N))
        worths = [_slewed_worth(c, credit, gaps, p.min_scan_bins) for c in pointings(p, 2)]
        best = max(w for w in worths if w is not None)
        found: list[np.ndarray] = []
        assert slewed_runs_bound(p, credit, gaps, found) == best
        on = found[0]
        assert not on[:, N:].any() and (on.sum(axis=0) <= 1).all()
        traced = np.where(on[:, :N].any(axis=0), on[:, :N].argmax(axis=0), -1)
        assert any(np.array_equal(traced, c) for c in pointings(p, 2))
        assert _slewed_worth(traced, credit, gaps, p.min_scan_bins) == best


def test_the_cell_bound_is_never_below_the_best_coverage() -> None:
    # Each cell counts once, at the best weight of a row that fills it; the bound, with
    # its Lagrangian rounds run towards the optimum itself, stays at or above it.
    rng = np.random.default_rng(11)
    tighter = 0
    for n_sources in (1, 2, 2):
        for _ in range(25):
            p = random_problem(rng, n_sources)
            gap = int(rng.integers(1, 4))  # the slew between the two sources
            p = replace(p, slew_matrix=gap * np.asarray(p.slew_matrix))
            legal = legal_scan_bins(p)
            best = 0
            for c in pointings(p, n_sources, gap):
                filled: dict[int, int] = {}
                for b, x in enumerate(c.tolist()):
                    if x >= 0 and legal[x, b] and p.cell[x, b] >= 0:
                        key = 100 * x + int(p.cell[x, b])  # cells of each source are its own
                        filled[key] = max(filled.get(key, 0), int(p.weights[x]))
                best = max(best, sum(filled.values()))
            assert cell_runs_bound(p, legal) >= best
            assert cell_runs_bound(p, legal, target=best) >= best
            every = sum(
                int(p.weights[x]) * np.unique(p.cell[x][legal[x] & (p.cell[x] >= 0)]).size
                for x in range(n_sources)
            )
            tighter += cell_runs_bound(p, legal, target=best) < every
    assert tighter > 0  # the budget and the minimum scan do bind on some of them


def test_a_cell_is_worth_the_weight_of_the_rows_a_plan_can_take_it_with() -> None:
    # Cell 0 is seen by the heavy dish (3) in bins 0-1 and by the light one (1) in 4-5,
    # where the light one also sees cell 1. Two bins of budget: bins 0-1 give 3, bins 4-5
    # give 1 + 1. Crediting cell 0 at 3 wherever any row sees it would give 4.
    a = arrays(n_tel=2)
    a.scan_ok[0, :6] = a.link_ok[0, 0, :6] = True
    put_cells(a, 1, [0, 1], [0, 0])
    put_cells(a, 0, [4, 5], [0, 1])
    p = tiny(a, budget_bins=2, sources=("A",), row_source=np.array([0, 0]))
    assert cell_runs_bound(p, legal_scan_bins(p)) == 300


def test_the_cell_bound_holds_with_dishes_of_several_weights() -> None:
    # One source seen by two dishes of different weights: a plan holds a cell at the best
    # weight among the rows it takes it with; the bound stays at or above the best plan.
    rng = np.random.default_rng(5)
    for _ in range(40):
        a = arrays(n_tel=2)
        ok = rng.random(N) < 0.9
        a.scan_ok[0, :N] = a.link_ok[0, 0, :N] = ok
        for t in (0, 1):
            seen = ok & (rng.random(N) < 0.6)
            a.visible[t, :N] = a.long[t, :N] = seen
            a.cell[t, :N] = np.where(seen, rng.integers(0, 3, N), -1)
        p = tiny(
            a,
            weights=rng.integers(1, 5, 2) * 100,
            sources=("A",),
            row_source=np.array([0, 0]),
            min_scan_bins=int(rng.integers(1, 4)),
            budget_bins=int(rng.integers(2, 7)),
            day=DAY,
            n_cells=3,
        )
        legal = legal_scan_bins(p)
        best = 0
        for c in pointings(p, 1):
            filled: dict[int, int] = {}
            for t, b in itertools.product((0, 1), range(N)):
                if c[b] >= 0 and legal[0, b] and p.cell[t, b] >= 0:
                    k = int(p.cell[t, b])
                    filled[k] = max(filled.get(k, 0), int(p.weights[t]))
            best = max(best, sum(filled.values()))
        assert cell_runs_bound(p, legal) >= best
        assert cell_runs_bound(p, legal, target=best) >= best


def _sources_a_and_b(a, slew: int, **kw):  # type: ignore[no-untyped-def]
    """A tiny problem of sources A and B, a roll state and a dish each, ``slew`` bins apart."""
    return tiny(
        a,
        roll_states=[0.0, 0.0],
        telescopes=["T", "T"],
        weights=np.array([100, 100]),
        sources=("A", "B"),
        state_source=(0, 1),
        row_source=np.arange(2),
        slew_matrix=np.array([[0, slew], [slew, 0]]),
        source="A,B",
        **kw,
    )


def test_the_cell_bound_of_two_sources_counts_the_slew_between_them() -> None:
    # A's cell is seen in bins 0-1, B's in 2-3, and the slew from A to B takes 3 bins:
    # a plan takes one of the two cells. Runs that switch source at once would take both.
    a = arrays(n_rolls=2, n_tel=2)
    a.scan_ok[0, :4] = a.link_ok[0, 0, :4] = True
    a.scan_ok[1, 2:8] = a.link_ok[1, 0, 2:8] = True
    put_cells(a, 0, [0, 1], [0, 0])
    put_cells(a, 1, [2, 3], [0, 0])
    p = _sources_a_and_b(a, 3)
    assert cell_runs_bound(p, legal_scan_bins(p)) == 100


def test_runs_of_a_cell_closer_than_the_minimum_scan_count_once() -> None:
    # A may scan bins 0-4 only, as one scan (the minimum), and sees its cell in 0-1 and
    # 3-4; B's cell is in bins 10-14. The budget takes one of the two scans: 100 at best.
    # Counted as two runs, the scan on A enters its cell twice and the Lagrangian rounds
    # stop at 150 (credit 50 on A's cell); as one run they reach 100.
    a = arrays(n_rolls=2, n_tel=2)
    a.scan_ok[0, :5] = a.link_ok[0, 0, :5] = True
    a.scan_ok[1, 10:15] = a.link_ok[1, 0, 10:15] = True
    put_cells(a, 0, [0, 1, 3, 4], [0, 0, 0, 0])
    put_cells(a, 1, [10, 11, 12, 13, 14], [0, 0, 0, 0, 0])
    p = _sources_a_and_b(a, 1, min_scan_bins=5, budget_bins=5)
    assert cell_runs_bound(p, legal_scan_bins(p), target=100) == 100


def test_a_slew_longer_than_the_counted_idle_bins_still_bounds() -> None:
    # 300 bins, a 290-bin slew between the sources, A's cell in bins 0-9, B's in 50-59:
    # a plan takes one. The programme counts idle bins up to MAX_IDLE_BINS only, which
    # still bounds, and packs its states without overflow.
    nb = 300
    scan_ok = np.zeros((2, nb), bool)
    scan_ok[0, :10] = scan_ok[1, 50:60] = True
    cell = np.where(scan_ok, 0, -1)
    p = _sources_a_and_b(
        arrays(n_rolls=2, n_tel=2),
        290,
        n_bins=nb,
        scan_ok=scan_ok,
        link_ok=scan_ok[:, None, :].copy(),
        blocked=np.zeros(nb, bool),
        day=np.zeros(nb, np.int64),
        visible=scan_ok.copy(),
        long=scan_ok.copy(),
        cell=cell,
        max_scan_bins=nb,
        budget_bins=nb,
    )
    assert cell_runs_bound(p, legal_scan_bins(p)) == 100


def test_the_covered_data_bound_holds_over_every_plan_that_fills_each_cell() -> None:
    # Among the pointings that fill every cell a legal scan reaches, none takes more data
    # than the bound, with its rounds run towards that best; it is tighter on some.
    rng = np.random.default_rng(17)
    tighter = 0
    for n_sources in (1, 2):
        for _ in range(25):
            p = random_problem(rng, n_sources)
            legal = legal_scan_bins(p)
            worth = np.zeros((n_sources, NB), np.int64)
            worth[:, :N] = rng.integers(0, 50, (n_sources, N))
            every = {
                (x, int(c))
                for x in range(n_sources)
                for c in p.cell[x][legal[x] & (p.cell[x] >= 0)]
            }
            best = None
            for c in pointings(p, n_sources):
                filled = {
                    (x, int(p.cell[x, b]))
                    for b, x in enumerate(c.tolist())
                    if x >= 0 and legal[x, b] and p.cell[x, b] >= 0
                }
                if filled == every:
                    best = max(best or 0, _worth(c, worth, worth))
            if best is None:
                continue
            bound = covered_data_bound(p, legal, worth, target=best)
            assert bound >= best
            tighter += bound < scan_runs_bound(p, worth)
    assert tighter > 0


def _tie_break_optimum(p: PlanProblem, cells: float = 0.0) -> float:
    """The second phase's optimum, searched and proven by CP-SAT on the whole model with
    at least ``cells`` weighted cells (the first phase's value)."""
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _Model, tidy_scale

    mod = _Model(p, model=cp_model.CpModel())
    mod.build()
    mod.m.add(sum(w * y for w, y in mod.cell_terms()) >= round(100 * cells))
    mod.m.maximize(tidy_scale([p]) * mod.time_expr() + mod.tidy_expr())
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    assert solver.solve(mod.m) == cp_model.OPTIMAL
    return solver.objective_value


def test_the_fewest_desaturations_are_what_a_search_finds() -> None:
    # Nothing to observe: the tie-break is minus the desaturations alone, and the count
    # the clock allows (carried in, forced, every 7 bins) is the proven optimum.

    from vlbisched.planning.greedy import greedy_result
    from vlbisched.planning.planner import _Model, solve
    from vlbisched.planning.problem import PlanState

    base = tiny(arrays(), desat_max_bins=7, desat_bins=2)
    for since_bins, forced in [(0, ()), (6, ()), (7, ()), (3, (4,)), (0, (9, 20))]:
        p = replace(
            base, state=PlanState(since_desat_s=60.0 * since_bins), forced_desat_bins=forced
        )
        fewest = _Model(p).fewest_desats()
        assert -fewest == _tie_break_optimum(p)
        tie = solve(p, hints=greedy_result([p]).plans).phases[1]
        assert tie["status"] == "OPTIMAL" and tie["value"] == -fewest and "proof" in tie


def test_a_slew_the_battery_forces_is_proven_with_no_search() -> None:
    # Pointing at the source drains the battery below its floor within the horizon; the
    # one turn to the Sun that greedy makes is the fewest, as a search confirms.
    from vlbisched.planning.greedy import add_charges, greedy_plan
    from vlbisched.planning.planner import solve
    from vlbisched.planning.problem import add_charge_states
    from vlbisched.planning.result import power_ok

    e = units(bus=10, floor=50, soc0=100)
    p = add_charge_states(
        tiny(arrays(), energy=e, soc0_wh=1.0), np.array([2]), np.full(NB, 30, dtype=np.int64)
    )
    hint = add_charges(p, greedy_plan(p))
    assert power_ok(p, hint) and hint.slew.any()
    tie = solve(p, hints=[hint]).phases[1]
    assert tie["status"] == "OPTIMAL" and "proof" in tie and "branches" not in tie
    assert tie["value"] == _tie_break_optimum(p) == -1


def test_the_forced_scan_bins_are_those_every_best_pointing_scans() -> None:
    from vlbisched.planning.problem import forced_scan_bins

    rng = np.random.default_rng(5)
    for n_sources in (1, 2):
        for _ in range(25):
            p = random_problem(rng, n_sources)
            weight = np.zeros((n_sources, NB), np.int64)
            weight[:, :N] = rng.integers(0, 4, (n_sources, N))  # ties, so several optima
            worths = [(_worth(c, weight, weight), c) for c in pointings(p, n_sources)]
            best = max(w for w, _ in worths)
            every = np.ones(NB, bool)
            for w, c in worths:
                if w == best:
                    every[:N] &= c >= 0
            every[N:] = False
            value, forced = forced_scan_bins(p, weight)
            assert value == best
            assert forced.tolist() == every.tolist()


def test_a_tie_break_proven_with_no_search_is_the_searched_optimum() -> None:
    # Two roll states with windows apart, cells, a budget and a desaturation clock: where
    # the start's data reaches its bound, the bins every best plan scans and the fewest
    # slews and desaturations off them prove the tie-break; a full search must agree.
    from vlbisched.planning.greedy import greedy_result
    from vlbisched.planning.planner import solve

    rng = np.random.default_rng(3)
    proven = 0
    for _ in range(30):
        a = arrays(n_rolls=2, n_tel=2)
        for r in range(2):
            lo = int(rng.integers(0, NB - 8))
            hi = lo + int(rng.integers(4, 9))
            a.scan_ok[r, lo:hi] = a.link_ok[r, 0, lo:hi] = True
            bins = list(range(lo, hi))
            put_cells(a, r, bins, rng.integers(0, 4, len(bins)).tolist())
        p = tiny(
            a,
            budget_bins=int(rng.integers(4, 12)),
            min_scan_bins=int(rng.integers(1, 4)),
            desat_max_bins=int(rng.integers(6, 14)),
            desat_bins=1,
        )
        hint = greedy_result([p])
        if not hint.feasible:
            continue
        cells, tie = solve(p, hints=hint.plans).phases
        optimum = _tie_break_optimum(p, cells["value"])
        assert tie["value"] <= optimum <= tie["bound"]
        if "proof" in tie and tie["status"] == "OPTIMAL":
            assert tie["value"] == optimum
            proven += 1
    assert proven >= 5


def _model_optimum(p: PlanProblem, objective: str, min_cells: int = 0) -> float:
    """The whole model's optimum of ``cells`` (weighted, hundredths) or ``data`` (weighted
    data, with at least ``min_cells``), with no bound added: what the bounds must never
    fall below."""
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _Model

    mod = _Model(p, model=cp_model.CpModel())
    mod.build()
    if objective == "cells":
        mod.m.maximize(sum(w * y for w, y in mod.cell_terms()))
    else:
        mod.m.add(sum(w * y for w, y in mod.cell_terms()) >= min_cells)
        mod.m.maximize(mod.time_expr())
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    status = solver.solve(mod.m)
    assert status in (cp_model.OPTIMAL, cp_model.INFEASIBLE)
    return solver.objective_value if status == cp_model.OPTIMAL else 0.0


def test_a_handover_gap_may_lean_on_another_sources_link() -> None:
    # Source A's roll has links at bins 4 and 6 only; at bin 5 only source B's roll does.
    # A scan of A over 4-6 takes both cells with bin 5 a handover gap (the model needs a
    # data literal of any source there), so the bounds must count it despite the minimum
    # scan of 3 bins.
    from vlbisched.planning.planner import _Model, cell_upper_bound, solve

    a = arrays(n_rolls=2, n_tel=2)
    a.scan_ok[0, 2:11] = True
    a.link_ok[0, 0, [4, 6]] = True
    a.scan_ok[1, 5] = a.link_ok[1, 0, 5] = True
    put_cells(a, 0, [4, 6], [0, 1])
    p = tiny(
        a,
        min_scan_bins=3,
        handover_bins=1,
        sources=("A", "B"),
        state_source=(0, 1),
        row_source=np.array([0, 1]),
        slew_matrix=np.array([[0, 1], [1, 0]]),
        source="A,B",
    )
    assert _model_optimum(p, "cells") == 200
    assert cell_upper_bound(p) >= 200 and _Model(p).data_bound() >= _model_optimum(p, "data")
    assert solve(p).objective == 2.0


def _two_source_day(
    rng: np.random.Generator, state: PlanState, shared: bool = False, **kw
) -> PlanProblem:  # type: ignore[no-untyped-def]
    """A random day of two sources (A at two rolls, B at one) with links by station, a
    blackout, a budget and ``state`` carried in; a telescope per source, or (``shared``)
    two on A (weights 1 and 3) sharing some cells, so a cell held at one weight may be
    raised to the other. ``kw`` changes any field."""
    n_tel = 3 if shared else 2
    a = arrays(n_rolls=3, n_stations=2, n_tel=n_tel)
    for r in range(3):
        lo = int(rng.integers(0, NB - 10))
        a.scan_ok[r, lo : lo + int(rng.integers(5, 11))] = True
        a.link_ok[r] = a.scan_ok[r][None, :] & (rng.random((2, NB)) < 0.6)
    a.blocked[int(rng.integers(0, NB))] = True
    rows_of = (
        ((0, [0, 1], 0), (1, [0, 1], 0), (2, [2], 10)) if shared else ((0, [0, 1], 0), (1, [2], 10))
    )
    for k, rows, first in rows_of:
        seen = a.link_ok[rows].any(axis=(0, 1)) & (rng.random(NB) < (0.6 if shared else 0.7))
        a.visible[k] = a.long[k] = seen
        a.cell[k] = np.where(seen, rng.integers(0, 4, NB) + first, -1)
    fields = dict(
        roll_states=[0.0, 180.0, 0.0],
        telescopes=["T1", "T2", "T3"][:n_tel],
        weights=np.array([100, 300, 200] if shared else [100, 300]),
        sources=("A", "B"),
        state_source=(0, 0, 1),
        row_source=np.array([0, 0, 1] if shared else [0, 1]),
        slew_matrix=np.array([[0, 2, 1], [2, 0, 2], [1, 2, 0]]),
        source="A,B",
        n_cells=20,
        min_scan_bins=int(rng.integers(1, 4)),
        handover_bins=1,
        budget_bins=int(rng.integers(4, 14)),
        state=state,
    )
    fields.update(kw)
    return tiny(a, **fields)


def test_the_bounds_hold_over_the_whole_model() -> None:
    # Random two-source days with handover gaps, links by station, blackouts, a budget and
    # an attitude carried in or not:
    # the cell and data bounds never fall below the model's own optimum, and the plan
    # solve() returns reaches the cell optimum.
    from vlbisched.planning.planner import _Model, cell_upper_bound, reachable_cells, solve

    rng = np.random.default_rng(13)
    covered = 0
    carried = [PlanState(), PlanState(0.0, "A"), PlanState(180.0, "A"), PlanState(0.0, "B")]
    for i in range(20):
        p = _two_source_day(rng, carried[i % len(carried)])
        cells = _model_optimum(p, "cells")
        assert cell_upper_bound(p) >= cells
        assert _Model(p).data_bound() >= _model_optimum(p, "data")
        if cells == reachable_cells(p) > 0:
            # Every reachable cell kept: the data that costs stays within its bound.
            kept = _model_optimum(p, "data", min_cells=round(cells))
            w = _Model(p).data_weights()
            assert covered_data_bound(p, legal_scan_bins(p), w, target=round(kept)) >= kept
            covered += 1
        assert round(100 * solve(p).objective) == cells
    assert covered > 0


def test_a_carried_attitude_delays_what_the_bounds_count() -> None:
    # The day starts at roll 180 and the scan window is roll 0's from bin 0: no plan takes
    # data before the 3-bin slew ends, and both bounds know it (they had counted bins 0-2).
    from vlbisched.planning.planner import _Model, cell_upper_bound

    a = arrays(n_rolls=2, n_tel=1)
    a.scan_ok[0, :8] = a.link_ok[0, 0, :8] = True
    put_cells(a, 0, list(range(8)), list(range(8)))
    p = tiny(a, state=PlanState(180.0), min_scan_bins=2)
    assert holdable(p)[0].tolist() == [False] * 3 + [True] * (NB - 3)
    assert holdable(p)[1].all()
    assert _Model(p).data_bound() == _model_optimum(p, "data") == 5 * 100
    assert cell_upper_bound(p) == _model_optimum(p, "cells") == 5 * 100


def _pulled_plan(p: PlanProblem, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """A feasible plan of ``p``, pulled by random weights on its scan bins (None if none)."""
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _extract, _Model

    start = _Model(p, model=cp_model.CpModel())
    start.build()
    pull = rng.integers(-3, 4, NB).tolist()
    start.m.maximize(sum(w * v for w, v in zip(pull, start.on, strict=True)))
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    if solver.solve(start.m) not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None
    return _extract(start, solver)


def _pinned_best(p: PlanProblem, plan, inside: np.ndarray) -> int:  # type: ignore[no-untyped-def]
    """The model's best weighted cells (hundredths) with every decision outside ``inside``
    fixed to ``plan``."""
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _bin_variables, _fix_bins, _hint, _Model, hint_values

    mod = _Model(p, model=cp_model.CpModel())
    mod.build()
    mod.m.maximize(sum(w * y for w, y in mod.cell_terms()))
    _hint(mod, plan)
    _fix_bins(mod.m, [_bin_variables(mod)], hint_values(mod.m), np.flatnonzero(~inside))
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    assert solver.solve(mod.m) == cp_model.OPTIMAL
    return round(solver.objective_value)


def _random_window(rng: np.random.Generator) -> np.ndarray:
    inside = np.zeros(NB, bool)
    lo = int(rng.integers(0, NB - 6))
    inside[lo : lo + int(rng.integers(4, 13))] = True
    return inside


def test_the_window_cell_bound_holds_over_every_plan_the_window_can_change() -> None:
    # A random feasible plan of a random day, and a window of it: with every decision
    # outside the window fixed to the plan, the model's best cells never exceed the bound,
    # which often meets them; some of those raise a cell held outside to a better weight.
    rng = np.random.default_rng(19)
    carried = [PlanState(), PlanState(0.0, "A"), PlanState(0.0, "B")]
    met = raised = 0
    for i in range(40):
        p = _two_source_day(rng, carried[i % len(carried)], shared=True, day=DAY)
        plan = _pulled_plan(p, rng)
        if plan is None:
            continue
        inside = _random_window(rng)
        best = _pinned_best(p, plan, inside)
        bound = window_cell_bound(p, plan, legal_scan_bins(p), inside)
        assert bound >= best
        met += bound == best
        held = p.cell[0][(p.taken(plan) & p.long)[0] & ~inside]
        raised += bool(np.isin(p.cell[1][inside & p.long[1]], held).any())
    assert met > 5 and raised > 5


def _joint(ps: list[PlanProblem], pair):  # type: ignore[no-untyped-def]
    """The joint model of two spacecraft: each one's, the pair's terms, shared stations."""
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _Couplings, _Model, _share_stations

    m = cp_model.CpModel()
    models = [_Model(p, model=m) for p in ps]
    for mod in models:
        mod.build()
    pairs = _Couplings(m, models, [pair])
    _share_stations(m, models)
    return m, models, pairs


def test_the_window_caps_of_a_pair_hold_with_the_outside_pinned() -> None:
    # Two spacecraft sharing the stations' terminals, coupled by random space-space cells:
    # each of the window's caps (each spacecraft's cells, the space-space cells) is at
    # least the model's best of what it caps with the outside fixed to a random plan.
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import (
        _bin_variables,
        _extract,
        _fix_bins,
        _hint,
        _WindowCaps,
        hint_values,
    )
    from vlbisched.planning.problem import Coupling

    rng = np.random.default_rng(23)
    met = checked = 0
    for _ in range(15):
        ps = [_two_source_day(rng, PlanState(), shared=True, day=DAY) for _ in range(2)]
        pair = Coupling(
            0, 1, np.where(rng.random(NB) < 0.7, rng.integers(0, 5, NB), -1), *[np.zeros(NB)] * 2
        )

        m, models, pairs = _joint(ps, pair)
        m.maximize(
            sum(
                int(w) * v
                for mod in models
                for w, v in zip(rng.integers(-3, 4, NB).tolist(), mod.on, strict=True)
            )
            + 2 * sum(pairs.both)
        )
        solver = cp_model.CpSolver()
        solver.parameters.num_workers = 1
        if solver.solve(m) not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            continue
        plans = [_extract(mod, solver) for mod in models]
        m, models, pairs = _joint(ps, pair)
        caps = _WindowCaps(models, pairs)
        for mod in models:
            caps.add(mod.cell_terms())
        for mod, plan in zip(models, plans, strict=True):
            _hint(mod, plan)
        pairs.hint(m, plans)
        values = hint_values(m)
        inside = _random_window(rng)
        limits = caps.limits(values, inside)
        assert len(limits) == 3
        for terms, cap in limits:
            sub = m.clone()
            _fix_bins(sub, [_bin_variables(mod) for mod in models], values, np.flatnonzero(~inside))
            sub.maximize(sum(w * y for w, y in terms))
            assert solver.solve(sub) == cp_model.OPTIMAL
            assert round(solver.objective_value) <= cap
            met += round(solver.objective_value) == cap
            checked += 1
    assert checked > 20 and met > 5


def test_the_joint_tie_break_bound_holds_over_the_whole_model() -> None:
    # Two random spacecraft sharing the stations' terminals, coupled by random space-space
    # cells: the second phase's bound known without a search (each one's best data runs,
    # the space-space bins both can take, the fewest desaturations) is at least the joint
    # model's own optimum of that phase; exact where nothing competes.
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import SPACE_SPACE_WEIGHT, _tie_break_bound, tidy_scale
    from vlbisched.planning.problem import Coupling

    def best(ps: list[PlanProblem], cells: np.ndarray) -> tuple[int | None, int]:
        """The joint model's optimum of the second phase (None if not proven), the bound."""
        m, models, pairs = _joint(ps, Coupling(0, 1, cells, *[np.zeros(NB)] * 2))
        scale = tidy_scale(ps)
        m.maximize(
            scale * sum(mod.time_expr() for mod in models)
            + scale * SPACE_SPACE_WEIGHT * sum(pairs.both)
            + sum(mod.tidy_expr() for mod in models)
        )
        solver = cp_model.CpSolver()
        solver.parameters.num_workers = 1
        found = solver.solve(m) == cp_model.OPTIMAL
        return (round(solver.objective_value) if found else None), _tie_break_bound(models, pairs)

    rng = np.random.default_rng(29)
    solved = 0
    for _ in range(15):
        ps = [
            _two_source_day(rng, PlanState(), desat_max_bins=int(rng.integers(8, 30)))
            for _ in range(2)
        ]
        optimum, bound = best(ps, np.where(rng.random(NB) < 0.7, rng.integers(0, 5, NB), -1))
        if optimum is not None:
            assert bound >= optimum
            solved += 1
    assert solved > 10
    # Each spacecraft with a station of its own, data all day, both always: exact.
    ps = []
    for k in range(2):
        a = arrays(n_stations=2)
        a.scan_ok[0] = a.link_ok[0, k] = True
        put_cells(a, 0, list(range(NB)), list(range(NB)))
        ps.append(tiny(a, n_cells=NB))
    data = sum(int(p.uv_weight.sum()) for p in ps)
    assert data > 0
    expected = tidy_scale(ps) * (data + SPACE_SPACE_WEIGHT * NB)
    assert best(ps, np.arange(NB)) == (expected, expected)


def test_the_window_cell_bound_counts_what_a_fixed_scan_can_go_on_to() -> None:
    # One source, two telescopes (weights 1 and 3), minimum scan 4, budget 9 bins. The plan
    # scans 0-5. A window over bins 6-8 can extend that scan by 3 bins, fewer than the
    # minimum and all the budget left: bins 6 and 7 add cells 6 and 7 of telescope 1, and
    # bin 8 gives cell 2 (held by telescope 1 at bin 2) to telescope 2 at weight 3. The
    # best plan with bins 6-8 free is worth 6 + 2 + (3 - 1) = 10 weighted cells, and the
    # bound, which counts cell 2 for what it adds to the weight held, meets it.
    from .test_planner import scanning

    a = arrays(n_tel=2)
    a.scan_ok[0, :12] = a.link_ok[0, 0, :12] = True
    put_cells(a, 0, list(range(8)), list(range(8)))
    put_cells(a, 1, [8], [2])
    p = tiny(a, min_scan_bins=4, budget_bins=9)
    plan = scanning(range(6))
    inside = np.zeros(NB, bool)
    inside[6:9] = True
    assert _pinned_best(p, plan, inside) == 1000
    assert window_cell_bound(p, plan, legal_scan_bins(p), inside) == 1000


def test_the_model_battery_allows_the_simulated_charge_and_no_more() -> None:
    # Each decision fixed to a random feasible plan: the most charge the model allows at a
    # random boundary is the simulation's, and a floor just above the simulated path's
    # lowest point leaves the model infeasible (the charge and drain are three cuts on
    # the net supply, no variables of their own).
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import Solution, _bin_variables, _extract, _fix_bins, _Model

    rng = np.random.default_rng(4)
    for _ in range(12):
        gen = rng.integers(0, 25, (3, NB))
        e = units(gen=gen, bus=8, observing=6, floor=20, soc0=60, cap=120, max_in=14)
        e = replace(e, eff_in=int(rng.integers(850, 1001)), eff_out=int(rng.integers(1000, 1200)))
        p = _two_source_day(rng, PlanState(), day=DAY, energy=e, soc0_wh=1.0)
        mod = _Model(p)
        mod.build()
        m = mod.m
        m.maximize(sum(int(w) * v for w, v in zip(rng.integers(-2, 4, NB), mod.on, strict=True)))
        s = cp_model.CpSolver()
        s.parameters.num_workers = 1
        assert s.solve(m) == cp_model.OPTIMAL
        values = dict(enumerate(s.response_proto.solution))
        _fix_bins(m, [_bin_variables(mod)], values, range(NB))
        plan = _extract(mod, Solution(values))
        path = e.simulate(plan.roll, plan.scan, plan.station >= 0, plan.slew, plan.desat)
        b = int(rng.integers(1, NB + 1))
        m.maximize(mod.soc[b])
        assert s.solve(m) == cp_model.OPTIMAL
        assert round(s.objective_value) == path[b]
        high = _Model(replace(p, energy=replace(e, floor=int(path[1:].min()) + 1)))
        high.build()
        _fix_bins(high.m, [_bin_variables(high)], values, range(NB))
        assert s.solve(high.m) == cp_model.INFEASIBLE


def test_a_window_holds_the_battery_only_where_a_decision_inside_can_break_it() -> None:
    # A window whose worst decisions (every bin at its lowest generation and its largest
    # load) keep the floor holds no charge state; one where scanning drains the battery
    # past it holds them. Both have the whole model's optimum. Generous: the net supply is
    # positive whatever a bin does. Tight: the idle day keeps the floor, but at most one
    # bin of scans does. The same holds for the whole model (the window is the horizon).
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import _bin_variables, _Model, _Structure, _window_model

    def best(p: PlanProblem, idle: bool = False) -> tuple[_Model, cp_model.CpSolver]:
        mod = _Model(p)
        mod.build()
        if idle:
            mod.m.add(sum(mod.on) == 0)
        mod.m.maximize(sum(mod.on))
        s = cp_model.CpSolver()
        s.parameters.num_workers = 1
        assert s.solve(mod.m) == cp_model.OPTIMAL
        return mod, s

    rng = np.random.default_rng(5)
    generous = units(gen=np.full((3, NB), 40), bus=8, observing=6, floor=20, soc0=60, cap=120)
    tight = units(gen=np.zeros((3, NB), np.int64), bus=1, observing=12, floor=20, soc0=60)
    for energy, binds in ((generous, False), (tight, True)):
        p = _two_source_day(rng, PlanState(), day=DAY, energy=energy, soc0_wh=1.0)
        whole = best(p)[1].objective_value
        assert (whole < best(replace(p, energy=None))[1].objective_value) == binds
        mod, start = best(p, idle=True)
        values = dict(enumerate(start.response_proto.solution))
        mod, _ = best(p)  # the same variables, without the idle rule
        m = mod.m
        win = _window_model(m, _Structure(m), [mod], [_bin_variables(mod)], values, range(NB))
        # The whole model holds the battery only where a decision can break it, too.
        assert (mod.soc is not None) == binds
        soc = {v.index for v in mod.soc or []}
        rows = win.model.proto.constraints
        held = {i for ct in rows if ct.has_linear() for i in ct.linear.vars if i in soc}
        assert bool(held) == binds
        s = cp_model.CpSolver()
        s.parameters.num_workers = 1
        assert s.solve(win.model) == cp_model.OPTIMAL
        assert s.objective_value == whole


def test_the_window_structure_is_what_the_model_holds() -> None:
    # Read from the model's bytes, each constraint's references and coefficients are those
    # of the model's own accessors, enforcement and negated literals included (an
    # explaining model enforces its families by literals).
    from vlbisched.planning.planner import _Model, _Structure

    rng = np.random.default_rng(6)
    for explain in (False, True):
        p = _two_source_day(rng, PlanState(), day=DAY)
        mod = _Model(p, explain=explain)
        mod.build()
        x = mod.m.new_bool_var("x")
        mod.m.add_bool_or([~x, ~mod.on[0]]).only_enforce_if(~mod.on[1])
        st = _Structure(mod.m)
        cts = mod.m.proto.constraints
        assert st.n == len(cts)
        negated = 0
        for i in range(len(cts)):
            ct = cts[i]
            refs = _Structure.refs(ct)
            negated += sum(r < 0 for r in refs)
            row = slice(int(st.ptr[i]), int(st.ptr[i + 1]))
            assert st.var[row].tolist() == [-r - 1 if r < 0 else r for r in refs]
            lits = len(ct.enforcement_literal)
            coef = [0] * lits + (
                list(ct.linear.coeffs) if ct.has_linear() else [0] * (len(refs) - lits)
            )
            assert st.coef[row].tolist() == coef
        assert negated >= 3


def test_a_window_model_holds_what_the_whole_model_holds_with_the_outside_fixed() -> None:
    # Random days of two sources, budgets on two UTC days and a battery or none, a random
    # feasible plan and a random window of it: the window's own model (the counts after
    # it following the one at its end, every constraint the outside settles left out) has
    # the optimum of the whole model with each decision outside fixed, and its solution,
    # the following counts filled in, satisfies the whole model. With a battery too: before
    # the window it starts from the most charge the plan allows, not the lower charge a
    # solution may hold (seed 2, case 15: 5 against 7 without that), and after it the least
    # end charge from which the plan after it holds stands for the charge states there.
    from ortools.sat.python import cp_model

    from vlbisched.planning.planner import (
        _bin_variables,
        _fix_bins,
        _Model,
        _Structure,
        _window_model,
    )

    def solved(m: cp_model.CpModel) -> tuple[cp_model.CpSolver, int]:
        s = cp_model.CpSolver()
        s.parameters.num_workers = 1
        assert s.solve(m) == cp_model.OPTIMAL
        return s, round(s.objective_value)

    rng = np.random.default_rng(2)
    for k in range(24):
        battery = k % 2 == 1
        gen = rng.integers(0, 25, (3, NB))
        e = units(gen=gen, bus=8, observing=6, floor=20, soc0=60, cap=120)
        extra = dict(energy=e, soc0_wh=1.0) if battery else {}
        p = _two_source_day(rng, PlanState(), day=DAY, **extra)
        mod = _Model(p)
        mod.build()
        m = mod.m
        m.maximize(sum(int(w) * v for w, v in zip(rng.integers(-2, 4, NB), mod.on, strict=True)))
        plan, _ = solved(m)
        values = dict(enumerate(plan.response_proto.solution))
        lo = int(rng.integers(0, NB - 4))
        inside = range(lo, min(NB, lo + int(rng.integers(3, 9))))
        m.maximize(sum(int(w) * v for w, v in zip(rng.integers(-2, 4, NB), mod.on, strict=True)))
        per_bin = [_bin_variables(mod)]
        whole = m.clone()
        _fix_bins(whole, per_bin, values, [b for b in range(NB) if b not in inside])
        _, best = solved(whole)
        win = _window_model(m, _Structure(m), [mod], per_bin, values, inside)
        sub = win.model
        # Its hint, the plan, lies in its domains (the counts substituted out are not hinted).
        hint, domains = sub.proto.solution_hint, sub.proto.variables
        for i, x in zip(hint.vars, hint.values, strict=True):
            assert domains[i].domain[0] <= x <= domains[i].domain[1], (k, domains[i].name)
        assert len(sub.proto.constraints) < len(m.proto.constraints)
        window, got = solved(sub)
        assert got == best, (k, got, best)
        found = win.read(values, window.response_proto.solution, [mod])
        check = m.clone()
        for i, x in found.items():
            check.proto.variables[i].domain[0] = check.proto.variables[i].domain[1] = x
        assert solved(check)[1] == got


def test_the_edge_search_starts_from_the_most_charge_its_decisions_allow() -> None:
    # From a solution that holds less charge than its decisions allow (a first phase's may),
    # the edge search fixes the charge before its free bins: at the most, or it would start
    # them short. Random battery days from such starts: the same result as from the start
    # with its charge raised first (seed 0 had one a bin of data short, 72,985 against
    # 80,283, before the charge was raised).
    from ortools.sat.python import cp_model

    from vlbisched.planning import planner as pl

    rng = np.random.default_rng(0)
    compared = 0
    for _ in range(40):
        gen = rng.integers(0, 25, (3, NB))
        e = units(gen=gen, bus=8, observing=6, floor=20, soc0=60, cap=120, max_in=14)
        p = _two_source_day(rng, PlanState(), day=DAY, energy=e, soc0_wh=1.0)
        mod = pl._Model(p)
        mod.build()
        m = mod.m
        if mod.soc is None:
            continue
        expr = pl.tidy_scale([p]) * mod.time_expr() + mod.tidy_expr()
        m.maximize(sum(int(w) * v for w, v in zip(rng.integers(-1, 3, NB), mod.on, strict=True)))
        s = cp_model.CpSolver()
        s.parameters.num_workers = 1
        if s.solve(m) != cp_model.OPTIMAL:
            continue
        sol = list(s.response_proto.solution)
        m.clear_hints()
        pl._write_hint(m, range(len(sol)), sol)
        known = pl._data_phase_bound(m, [mod])
        if known is None:
            continue
        got = pl._edge_search(m, [mod], expr, known[0], p.settings, 5.0)
        raised = pl.hint_values(m)
        pl._set_charge(mod, raised)
        m2 = m.clone()
        m2.clear_hints()
        pl._write_hint(m2, list(raised), list(raised.values()))
        want = pl._edge_search(m2, [mod], expr, known[0], p.settings, 5.0)
        if got is None or want is None:
            assert got is None and want is None
            continue
        compared += 1
        assert got[1].get("value", known[0]) == want[1].get("value", known[0])
    assert compared >= 10


def test_a_charge_below_zero_keeps_the_battery_rows() -> None:
    # The worst path from a negative start may keep the floor (a generous array), but the
    # charge's domain refuses the start: the model keeps its rows and is infeasible.
    from ortools.sat.python import cp_model

    from vlbisched.planning import planner as pl

    a = arrays()
    a.scan_ok[0, 2:12] = a.link_ok[0, 0, 2:12] = True
    e = units(gen=np.full((1, NB), 50), soc0=-5, floor=0, cap=1000)
    mod = pl._Model(tiny(a, energy=e))
    mod.build()
    assert mod.soc is not None
    assert cp_model.CpSolver().solve(mod.m) == cp_model.INFEASIBLE
