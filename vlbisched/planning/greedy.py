"""A greedy baseline planner under the same rules as the CP-SAT model.

Two ways of choosing scans, the better plan kept. Longest scan windows first: each
candidate run of bins where some optical station can carry the link is trimmed to leave
room for slews to neighbouring scans of another roll, to the maximum scan length and to the
day's remaining budget, and kept if it still meets the minimum. Most new cells per bin
(budgeted maximum coverage): again and again the legal window that adds the most weighted
long-baseline cells per scan bin, on any source, then the windows of most weighted data.
Within each scan the link stays on its station while it can, then hands over, after the
re-acquisition gap, to the station that can carry it longest; with recording blocks, data
then stops for a calibration gap after each block. Desaturations go in last, as
late as their deadlines allow, shortening a scan when no gap is free.

:func:`fill_data` grows another planner's scans into the free bins beside them and links
every scan bin it can, the CP-SAT planner's start for its second phase.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from vlbisched.errors import ScenarioError
from vlbisched.planning.problem import Coupling, PlanProblem, legal_scan_bins, runs, score
from vlbisched.planning.result import (
    Decisions,
    PlanResult,
    evaluate,
    minimums_met,
    power_ok,
    source_rules_ok,
)

__all__ = ["add_charges", "fill_data", "greedy_plan", "greedy_result"]


def greedy_result(
    problems: Sequence[PlanProblem], couplings: Sequence[Coupling] = ()
) -> PlanResult:
    """Each spacecraft's greedy plan, scored like any plan (space-space cells included).
    With several spacecraft, also every one's longest windows first: space-space cells need
    both observing at once, which each one's own most new cells does not seek."""
    t0 = time.perf_counter()
    choosers = [greedy_plan] if len(problems) < 2 else [greedy_plan, _longest_first]

    def rank(plans: list[Decisions]) -> tuple[bool, float]:
        return all(map(power_ok, problems, plans)), evaluate(problems, plans, couplings)[0]

    plans = max((_in_turn(problems, c) for c in choosers), key=rank)
    ok = all(map(power_ok, problems, plans))
    status = "FEASIBLE" if ok else "INFEASIBLE"
    value, pairs = evaluate(problems, plans, couplings)
    return PlanResult(
        status=status,
        objective=value,
        objective_unit=problems[0].settings.objective_unit,
        bound=float("nan"),
        solve_time_s=time.perf_counter() - t0,
        phases=[{"objective": "greedy", "status": status, "value": value}],
        plans=plans,
        pairs=pairs,
        explanations=[[] for _ in problems],
        planner="greedy",
    )


def _in_turn(
    problems: Sequence[PlanProblem], chooser: Callable[[PlanProblem], Decisions]
) -> list[Decisions]:
    """Spacecraft planned in turn: a station whose terminals are all held is not offered."""
    plans: list[Decisions] = []
    if not problems:
        return plans
    held = np.zeros((len(problems[0].stations), problems[0].n_bins), np.int64)
    for p in problems:
        full = np.array([held[s] >= p.terminals_at(s) for s in range(len(p.stations))])
        free = p if not full.any() else replace(p, link_ok=p.link_ok & ~full[None, :, :])
        start = pointed(free)
        plan = chooser(start)
        if start is not free:
            plan = add_charges(free, _charged_start(free, _without_charges(free, plan)))
        plans.append(plan)
        for s in range(len(p.stations)):
            held[s] += plan.station == s
    return plans


def greedy_plan(p: PlanProblem) -> Decisions:
    """The best, under every rule of the CP-SAT model, of the longest windows first and
    the most new cells per bin; with several sources, also of the longest windows of each
    source alone. Ranked by a plan the battery carries and the sources' rules hold, then
    weighted cells, then weighted long-baseline minutes."""
    plans = [_longest_first(p), _complete(p, _coverage_scans(p))]
    if p.several_sources:
        for s in range(len(p.sources)):
            other = np.asarray(p.state_source) != s
            alone = replace(
                p, scan_ok=p.scan_ok & ~other[:, None], link_ok=p.link_ok & ~other[:, None, None]
            )
            plans.append(_longest_first(alone))
    return max(plans, key=lambda d: _rank(p, d))


def _rank(p: PlanProblem, d: Decisions) -> tuple[bool, bool, float, float]:
    f = score(p, d)
    ok = power_ok(p, d) and source_rules_ok(p, d)
    return ok, minimums_met(p, d), f["weighted_cells"], f["weighted_long_baseline_minutes"]


def _longest_first(p: PlanProblem) -> Decisions:
    return _complete(p, _longest_scans(p))


def _longest_scans(p: PlanProblem) -> np.ndarray:
    """The state of the scan holding each bin (-1: none), longest windows first."""
    nb, nr = p.n_bins, len(p.roll_states)
    scan_roll = np.full(nb, -1, dtype=np.int64)  # roll of the scan holding the bin, or -1
    busy = p.blocked.copy()  # bins no new scan may take (blackouts, slews kept free)
    fixed_roll = p.initial_state()

    candidates = []
    for r in range(nr):
        linkable = p.link_ok[r].any(axis=0)
        for a, b in runs(linkable):
            candidates.append((b - a, a, b, r))
    candidates.sort(key=lambda c: (-c[0], c[1], c[3]))
    days = [int(d) for d in np.unique(p.day)]
    used_per_day = {d: 0 for d in days}
    n_src = len(p.sources)
    by_source = {(s, d): 0 for s in range(n_src) for d in days}

    # Sources with a minimum per day first, up to it; then every source, up to its maximum.
    passes = [True, False] if any(p.min_bins(s) > 0 for s in range(n_src)) else [False]
    for first_pass in passes:
        for _, a, b, r in candidates:
            src = p.state_source[r]
            if first_pass and p.min_bins(src) == 0:
                continue
            a, b = _trim_for_slews(p, scan_roll, busy, a, b, r, fixed_roll)
            if b - a < p.min_scan_bins:
                continue
            # A scan of this state that the window joins counts towards the maximum.
            lo, hi = _joined(scan_roll, r, a, b)
            end = min(b, lo + p.max_scan_bins)
            if end == b and hi > b and hi - lo > p.max_scan_bins:
                end = b - 1  # a bin apart from the scan after, not joined to it
            b = end
            # Respect the daily budget (and the source's share) bin by bin.
            keep = a
            for k in range(a, b):
                day = int(p.day[k])
                if used_per_day[day] >= p.budget_for(day):
                    break
                if by_source[(src, day)] >= _source_cap(p, src, first_pass):
                    break
                used_per_day[day] += 1
                by_source[(src, day)] += 1
                keep = k + 1
            if keep - a < p.min_scan_bins:
                for k in range(a, keep):
                    used_per_day[int(p.day[k])] -= 1
                    by_source[(src, int(p.day[k]))] -= 1
                continue
            scan_roll[a:keep] = r
    return scan_roll


def _coverage_scans(p: PlanProblem) -> np.ndarray:
    """The state of the scan holding each bin (-1: none), chosen as budgeted maximum
    coverage: again and again the window of a legal scan run that adds the most weighted
    long-baseline cells per scan bin to those already taken. Cells repeat along a (u,v)
    track, so a long scan adds ever fewer; this spends the budget where cells are new, on
    whichever source. Then, while budget is left, the windows of most data weight
    (``uv_weight``) per bin. Runs are re-scored lazily: a run's best ratio falls as scans
    take cells and budget (a heuristic: a freed slew trim could raise it)."""
    nb, nr = p.n_bins, len(p.roll_states)
    scan_roll = np.full(nb, -1, dtype=np.int64)
    fixed_roll = p.initial_state()
    legal = legal_scan_bins(p)
    state_source = np.asarray(p.state_source)
    every = np.arange(len(p.telescopes))
    rows_of = [
        every if p.row_source is None else np.flatnonzero(np.asarray(p.row_source) == s)
        for s in range(len(p.sources))
    ]
    long = p.long & (p.cell >= 0)
    # The previous bin of each row with the same cell: bin j is the first of its cell in a
    # window starting at a exactly when prev[k, j] < a.
    prev = np.full(p.cell.shape, -1, dtype=np.int64)
    for k in range(len(p.telescopes)):
        idx = np.flatnonzero(long[k])
        order = idx[np.lexsort((idx, p.cell[k][idx]))]
        same = p.cell[k][order[1:]] == p.cell[k][order[:-1]]
        prev[k, order[1:][same]] = order[:-1][same]
    best = np.zeros(int(p.cell.max(initial=-1)) + 2, dtype=np.int64)
    weights = np.asarray(p.weights, np.int64)
    days = [int(d) for d in np.unique(p.day)]
    left = {d: p.budget_for(d) for d in days}
    n_src = len(p.sources)
    by_source = {(s, d): 0 for s in range(n_src) for d in days}
    step = max(1, p.min_scan_bins // 6)

    def room(src: int, a: int, b: int, first_pass: bool) -> int:
        """How far from a a scan may run in [a, b) within the budgets of its days."""
        cap = _source_cap(p, src, first_pass)
        end = a
        while end < b:
            day = int(p.day[end])
            n = min(left[day], cap - by_source[(src, day)])
            stop = end + int(np.count_nonzero(p.day[end:b] == day))
            if n < stop - end:
                return end + max(n, 0)
            end = stop
        return end

    def best_window(
        r: int, a: int, b: int, first_pass: bool, cells_first: bool
    ) -> tuple[float, int, int, int]:
        """(gain per bin, gain, start, end) of the best window in the free run [a, b):
        new weighted cells, or (``cells_first`` false) weighted data."""
        src = int(state_source[r])
        a, b = _trim_for_slews(p, scan_roll, p.blocked, a, b, r, fixed_roll)
        none = (0.0, 0, a, a)
        if b <= a:
            return none
        before = scan_roll[a - 1] == r if a > 0 else False
        after = scan_roll[b] == r if b < nb else False
        # The lengths of the scans of this state a window would join at either end.
        lo, hi = _joined(scan_roll, r, a, b)
        rows = rows_of[src]
        starts = np.unique(np.append(np.arange(a, b, step), [a, max(a, b - p.min_scan_bins)]))
        if cells_first:
            cells = p.cell[rows, a:b]
            marg = np.where(
                long[rows, a:b], np.maximum(weights[rows, None] - best[np.maximum(cells, 0)], 0), 0
            )
            bins = np.arange(a, b)
            fresh = prev[rows, a:b][None, :, :] < starts[:, None, None]
            fresh &= (bins[None, :] >= starts[:, None])[:, None, :]
            gain = np.cumsum((marg[None] * fresh).sum(axis=1), axis=1)  # (starts, bins)
        else:
            data = np.cumsum(p.uv_weight[rows, a:b].sum(axis=0))
            gain = np.repeat(data[None, :], starts.size, axis=0)
            gain -= np.where(starts > a, data[np.maximum(starts - a - 1, 0)], 0)[:, None]
        choice = none
        for i, st in enumerate(starts.tolist()):
            end = room(src, st, b, first_pass)
            shortest = 1 if st == a and before else p.min_scan_bins
            lengths = np.arange(1, end - st + 1)
            ok = (lengths >= shortest) | ((st + lengths == b) & after)
            joined = (a - lo if st == a else 0) + np.where(st + lengths == b, hi - b, 0)
            ok &= lengths + joined <= p.max_scan_bins
            if not ok.any():
                continue
            g = gain[i, st - a : end - a]
            ratio = np.where(ok, g / lengths, -1.0)
            j = int(np.argmax(ratio))
            if g[j] > 0 and (ratio[j], g[j]) > (choice[0], choice[1]):
                choice = (float(ratio[j]), int(g[j]), st, st + j + 1)
        return choice

    minimums = any(p.min_bins(s) > 0 for s in range(n_src))
    passes = [(True, True)] if minimums else []
    passes += [(False, True), (False, False)]
    for first_pass, cells_first in passes:
        bounds: dict[tuple[int, int, int], float] = {}
        while True:
            free = legal & (scan_roll < 0)[None, :] & ~p.blocked[None, :]
            current = {(r, a, b) for r in range(nr) for a, b in runs(free[r])}
            if first_pass:
                current = {c for c in current if p.min_bins(int(state_source[c[0]])) > 0}
            # Lazy: score the run with the highest last known ratio until one stays on top.
            queue = sorted(current, key=lambda c: -bounds.get(c, np.inf))
            top: tuple[float, int, int, int, int] | None = None
            for c in queue:
                if top is not None and bounds.get(c, np.inf) <= top[0]:
                    break
                ratio, g, st, end = best_window(c[0], c[1], c[2], first_pass, cells_first)
                bounds[c] = ratio
                if g > 0 and (top is None or ratio > top[0]):
                    top = (ratio, g, st, end, c[0])
            if top is None:
                break
            _, _, st, end, r = top
            scan_roll[st:end] = r
            src = int(state_source[r])
            for k in range(st, end):
                left[int(p.day[k])] -= 1
                by_source[(src, int(p.day[k]))] += 1
            rows = rows_of[src]
            for k in rows.tolist():
                hit = np.flatnonzero(long[k, st:end]) + st
                np.maximum.at(best, p.cell[k, hit], int(weights[k]))
    return scan_roll


def _source_cap(p: PlanProblem, src: int, first_pass: bool) -> int:
    """Scan bins a source may take a day: up to its minimum in the first pass (sources
    with a minimum first), else up to its maximum."""
    hi = p.max_bins(src)
    hi = hi if hi >= 0 else p.n_bins
    return min(hi, p.min_bins(src)) if first_pass else hi


def _joined(scan_roll: np.ndarray, r: int, a: int, b: int) -> tuple[int, int]:
    """The extent of [a, b) with the scans of state ``r`` it touches at either end."""
    lo, hi = a, b
    while lo > 0 and scan_roll[lo - 1] == r:
        lo -= 1
    while hi < scan_roll.size and scan_roll[hi] == r:
        hi += 1
    return lo, hi


def _complete(p: PlanProblem, scan_roll: np.ndarray) -> Decisions:
    """The plan around chosen scans: roles, slews, desaturations, links, recording blocks
    and the battery, each trimming the scans where it must. With charge states, the best
    (:func:`_rank`) of the scans fitted to the battery as they are, the same with a charge
    in each idle stretch that holds one (:func:`add_charges`), and the scans fitted with
    those charges counted."""
    fixed_roll = p.initial_state()
    _obey_roles(p, scan_roll)

    slew = _slews(p, scan_roll, fixed_roll)
    desat = _desats(p, scan_roll, slew)
    slew = _settle_slews(p, scan_roll, desat, fixed_roll)
    station = _links(p, scan_roll)
    _record_blocks(p, station)
    slew = _data_only(p, scan_roll, station, desat, fixed_roll)
    plain = _fitted(p, scan_roll.copy(), slew, desat, station.copy(), fixed_roll, False)
    if p.energy is None or not p.charge_home:
        return plain
    charged = _fitted(p, scan_roll, slew, desat, station, fixed_roll, True)
    options = [plain, add_charges(p, plain), add_charges(p, charged)]
    return max(options, key=lambda d: _rank(p, d))


def _fitted(
    p: PlanProblem,
    scan_roll: np.ndarray,
    slew: np.ndarray,
    desat: np.ndarray,
    station: np.ndarray,
    fixed_roll: int | None,
    charges: bool,
) -> Decisions:
    """The scans trimmed to the battery (counting a charge in each idle stretch where
    ``charges``) and to the roles again; ``scan_roll`` and ``station`` change in place."""
    if p.energy is not None:
        for _ in range(p.n_bins):
            slew, station = _fit_battery(p, scan_roll, slew, desat, station, fixed_roll, charges)
            settled = _data_only(p, scan_roll, station, desat, fixed_roll)
            if np.array_equal(settled, slew):
                break
            slew = settled
    # Trimming for data and the battery can cut a calibrator or fringe-finder scan: the
    # roles again, until nothing changes (scans only shrink, so this ends).
    while _obey_roles(p, scan_roll):
        station[scan_roll < 0] = -1
        slew = _data_only(p, scan_roll, station, desat, fixed_roll)
    roll = _roll_track(p, scan_roll, slew, fixed_roll)
    return Decisions(roll=roll, scan=scan_roll >= 0, station=station, desat=desat, slew=slew)


def _obey_roles(p: PlanProblem, scan_roll: np.ndarray) -> bool:
    """Cut scans the roles forbid: on each UTC day, scans before its first fringe-finder
    scan; target scans beyond ``calibrator_bins`` after the last calibrator bin (cut where
    the rule ends, dropped when shorter than the minimum). Returns whether any changed."""
    if not (p.calibrator_bins or p.fringe_first):
        return False
    before = scan_roll.copy()
    src = np.where(scan_roll >= 0, np.asarray(p.state_source)[np.maximum(scan_roll, 0)], -1)
    role = np.array([p.role(int(x)) if x >= 0 else "" for x in src])
    if p.fringe_first:
        for day in np.unique(p.day).tolist():
            on = np.flatnonzero((scan_roll >= 0) & (p.day == day))
            ff = on[role[on] == "fringe_finder"]
            stop = int(ff[0]) if ff.size else (int(on[-1]) + 1 if on.size else 0)
            ahead = on[(on < stop) & (role[on] != "fringe_finder")]
            scan_roll[ahead] = -1
    if p.calibrator_bins:
        carried = p.carried_calibrator_bin
        last_cal = -(10**9) if carried is None else carried
        for b in range(p.n_bins):
            if scan_roll[b] < 0:
                continue
            if role[b] == "calibrator":
                last_cal = b
            elif role[b] == "target" and b - last_cal > p.calibrator_bins:
                scan_roll[b] = -1
    _drop_short(p, scan_roll)
    return not np.array_equal(before, scan_roll)


def _settle_slews(
    p: PlanProblem, scan_roll: np.ndarray, desat: np.ndarray, fixed_roll: int | None
) -> np.ndarray:
    """The slews the scans need, dropping any scan whose slew would clash with a
    desaturation, a blackout or another scan (cutting scans can move a roll change)."""
    nb = p.n_bins
    while True:
        slew = _slews(p, scan_roll, fixed_roll)
        clash = slew & (desat | p.blocked | (scan_roll >= 0))
        if not clash.any():
            return slew
        k = int(np.flatnonzero(clash)[0])
        nxt = k + int(np.flatnonzero(scan_roll[k:] >= 0)[0]) if (scan_roll[k:] >= 0).any() else k
        end = nxt
        while end < nb and scan_roll[end] >= 0:
            end += 1
        scan_roll[nxt:end] = -1


def _data_only(
    p: PlanProblem,
    scan_roll: np.ndarray,
    station: np.ndarray,
    desat: np.ndarray,
    fixed_roll: int | None,
) -> np.ndarray:
    """A scan is data taking over a link: trim scan bins without data from the ends of each
    scan, split scans where more than ``handover_bins`` lack it, drop pieces shorter than the
    minimum; then the slews again. Returns the slews."""
    g, gap = p.handover_bins, p.calibration_bins if p.record_block_bins else None
    while True:
        for a, b in runs(scan_roll >= 0):
            data = station[a:b] >= 0
            for lo, hi in runs(~data):
                calibration = gap is not None and hi - lo >= gap
                if lo == 0 or hi == b - a or (hi - lo > g and not calibration):
                    scan_roll[a + lo : a + hi] = -1
        for a, b in runs(scan_roll >= 0):
            if b - a < p.min_scan_bins:
                scan_roll[a:b] = -1
        station[scan_roll < 0] = -1
        slew = _settle_slews(p, scan_roll, desat, fixed_roll)
        station[scan_roll < 0] = -1
        stable = all(
            station[a] >= 0 and station[b - 1] >= 0 and b - a >= p.min_scan_bins
            for a, b in runs(scan_roll >= 0)
        )
        if stable:
            return slew


def _record_blocks(p: PlanProblem, station: np.ndarray) -> None:
    """Cut the data into blocks of ``record_block_bins`` from each block's first data bin,
    each followed by ``calibration_bins`` without data, across scans too (scan ends left
    without data are trimmed later, by :func:`_data_only`)."""
    block, gap = p.record_block_bins, p.calibration_bins
    if not block:
        return
    station[:gap] = -1  # each horizon opens with a calibration gap (see the model)
    k = 0
    while k < p.n_bins:
        data = np.flatnonzero(station[k:] >= 0)
        if not data.size:
            return
        k += int(data[0])
        station[k + block : k + block + gap] = -1
        k += block + gap


def _trim_for_slews(
    p: PlanProblem,
    scan_roll: np.ndarray,
    busy: np.ndarray,
    a: int,
    b: int,
    r: int,
    fixed_roll: int | None,
) -> tuple[int, int]:
    """The longest free part of [a, b), leaving a slew's room to scans of another state."""
    free = ~((scan_roll >= 0) | busy)[a:b]
    stretches = runs(free)
    if not stretches:
        return a, a
    lo, hi = max(stretches, key=lambda x: (x[1] - x[0], -x[0]))
    a, b = a + lo, a + hi
    prev = np.flatnonzero(scan_roll[:a] >= 0)
    prev_roll = int(scan_roll[prev[-1]]) if prev.size else fixed_roll
    prev_end = int(prev[-1]) + 1 if prev.size else 0
    if prev_roll is not None and prev_roll != r:
        d = p.slew_between(prev_roll, r)
        a = max(a, prev_end + d)
        while a < b and busy[a - d : a].any():
            a += 1
    nxt = np.flatnonzero(scan_roll[b:] >= 0)
    if nxt.size:
        next_start = b + int(nxt[0])
        if int(scan_roll[next_start]) != r:
            d = p.slew_between(r, int(scan_roll[next_start]))
            b = min(b, next_start - d)
            while b > a and busy[b : b + d].any():
                b -= 1
    return a, max(a, b)


def _slews(p: PlanProblem, scan_roll: np.ndarray, fixed_roll: int | None) -> np.ndarray:
    """A slew ending at the start of every scan whose roll differs from the one before."""
    slew = np.zeros(p.n_bins, bool)
    prev = fixed_roll
    for a, _ in runs(scan_roll >= 0):
        r = int(scan_roll[a])
        if prev is not None and r != prev:
            slew[a - p.slew_between(prev, r) : a] = True
        prev = r
    return slew


def _desats(p: PlanProblem, scan_roll: np.ndarray, slew: np.ndarray) -> np.ndarray:
    """Desaturations as late as each deadline allows; scans are cut where no gap is free."""
    nb, d, gap = p.n_bins, p.desat_bins, p.desat_max_bins
    desat = np.zeros(nb, bool)
    forced = sorted(p.forced_desat_bins)
    for f in forced:
        desat[f : f + d] = True
        scan_roll[f : f + d] = -1
    if forced:
        _drop_short(p, scan_roll)
    last = -math.ceil(p.state.since_desat_s / p.resolution_s - 1e-9)  # as the model rounds
    # The next start is due at bin last + gap; one due at or after the horizon end is the
    # next horizon's (it carries the clock).
    while last + gap <= nb - 1:
        deadline = max(min(last + gap, nb - d), 0)
        due = [f for f in forced if last < f <= deadline]
        if due:
            last = due[-1]
            continue
        spots = range(deadline, max(last, -1), -1)
        hard = p.blocked | desat

        def free(s: int, also_busy: bool, hard: np.ndarray = hard) -> bool:
            w = slice(s, s + d)
            if hard[w].any():
                return False
            return not (also_busy and ((scan_roll[w] >= 0).any() or slew[w].any()))

        spot = next((s for s in spots if free(s, True)), None)
        if spot is None:
            spot = next((s for s in spots if free(s, False)), None)
            if spot is None:
                raise ScenarioError(
                    "blackouts leave no room for a desaturation within "
                    "operations.desat_max_interval_h; shorten them or raise the interval"
                )
            scan_roll[spot : spot + d] = -1
            _drop_short(p, scan_roll)
        desat[spot : spot + d] = True
        last = spot
    return desat


def _drop_short(p: PlanProblem, scan_roll: np.ndarray) -> None:
    for a, b in runs(scan_roll >= 0):
        if b - a < p.min_scan_bins:
            scan_roll[a:b] = -1


def _links(p: PlanProblem, scan_roll: np.ndarray) -> np.ndarray:
    """Per bin the station carrying the data, or -1; at most one re-acquisition per switch."""
    nb, ns, g = p.n_bins, len(p.stations), p.handover_bins
    station = np.full(nb, -1, dtype=np.int64)
    last_station = p.station_index(p.state.link_station) if p.state.link_station else None
    last_data = -1 if last_station is not None else -(10**9)
    for a, b in runs(scan_roll >= 0):
        ok = p.link_ok[int(scan_roll[a])]  # (stations, bins)
        current: int | None = None
        k = a
        while k < b:
            if current is not None and ok[current, k]:
                station[k] = current
                last_data, last_station = k, current
                k += 1
                continue
            current = None
            best: tuple[int, int, int] | None = None  # (run length, station, first bin)
            for s in range(ns):
                q = k
                if last_station is not None and s != last_station:
                    q = max(k, last_data + g + 1)
                run = 0
                while q + run < b and ok[s, q + run]:
                    run += 1
                if run and (best is None or run > best[0]):
                    best = (run, s, q)
            if best is None:
                k += 1
                continue
            current, k = best[1], best[2]
    return station


def _fit_battery(
    p: PlanProblem,
    scan_roll: np.ndarray,
    slew: np.ndarray,
    desat: np.ndarray,
    station: np.ndarray,
    fixed_roll: int | None,
    charges: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Shorten (or drop) the scan before each point where the battery would fall too low,
    where ``charges``, with the array turned to the Sun in every idle stretch that holds a
    charge (:func:`add_charges`); when the bus alone drains it, the plan stays as it is (and
    fails the power check)."""
    e = p.energy
    assert e is not None
    saving = max(1, (e.observing + e.link) * e.eff_out // 1000)
    while True:
        roll = _roll_track(p, scan_roll, slew, fixed_roll)
        held = Decisions(roll=roll, scan=scan_roll >= 0, station=station, desat=desat, slew=slew)
        if charges:
            held = add_charges(p, held)
        soc = e.simulate(held.roll, scan_roll >= 0, station >= 0, held.slew, desat)
        low = np.flatnonzero(soc < e.floor)
        if not low.size:
            return slew, station
        k = int(low[0])  # boundary after bin k - 1
        before = np.flatnonzero(scan_roll[:k] >= 0)
        if not before.size:
            return slew, station
        cut_at = int(before[-1]) + 1  # the charge must be saved before bin k
        start = cut_at
        while start > 0 and scan_roll[start - 1] >= 0:
            start -= 1
        end = cut_at
        while end < p.n_bins and scan_roll[end] >= 0:
            end += 1
        cut = max(1, -(-(e.floor - int(soc[k])) // saving))
        new_end = max(start, cut_at - cut)
        if new_end - start < p.min_scan_bins:
            new_end = start
        # The scan ends earlier; what followed the cut goes too.
        scan_roll[new_end:end] = -1
        station[new_end:end] = -1
        slew = _slews(p, scan_roll, fixed_roll)


def _roll_track(
    p: PlanProblem, scan_roll: np.ndarray, slew: np.ndarray, fixed_roll: int | None
) -> np.ndarray:
    """Roll state per bin: held from one scan to the next slew; -1 while slewing."""
    roll = np.full(p.n_bins, -1, dtype=np.int64)
    current = fixed_roll
    first_scan = np.flatnonzero(scan_roll >= 0)
    if current is None:
        current = int(scan_roll[first_scan[0]]) if first_scan.size else 0
    for k in range(p.n_bins):
        if slew[k]:
            roll[k] = -1
            nxt = np.flatnonzero(scan_roll[k:] >= 0)
            if nxt.size:
                current = int(scan_roll[k + nxt[0]])
            continue
        if scan_roll[k] >= 0:
            current = int(scan_roll[k])
        roll[k] = current
    return roll


def add_charges(p: PlanProblem, plan: Decisions) -> Decisions:
    """The plan with the array turned to the Sun in every idle stretch that can hold a
    turn out, a charge and a turn back (desaturations may go on while charging, not while
    turning); a stretch that reaches the horizon end needs no turn back (the next horizon
    carries the charge on). A stretch that ends in a slew to another state of the source
    turns back to that state instead, ending where the slew did (a desaturation in the way
    moves just before the turn, and later ones with it where the clock needs it:
    :func:`_clear_turn`). Stretches right after a slew are left alone: a charge is a slew
    out and back, and two slews need a scan or a charge between."""
    if not p.charge_home:
        return plan
    nb = p.n_bins
    roll, slew = plan.roll.copy(), plan.slew.copy()
    desat = plan.desat.copy()
    charge_of = {h: i for i, h in enumerate(p.charge_home) if h >= 0}
    idle = ~plan.scan & ~plan.slew & ~p.blocked & (plan.roll >= 0)
    for a, b in runs(idle):
        home = int(plan.roll[a])
        if p.is_charge(home) or (a > 0 and plan.slew[a - 1]):
            continue
        c = charge_of[home]
        t = p.slew_between(home, c)
        # With no attitude carried in, the horizon's first bin names it: no slew there.
        lo = a if a > 0 or p.initial_state() is not None else 1
        while lo + t <= b and desat[lo : lo + t].any():
            lo += 1
        moved = desat  # the desaturations, one moved out of a turn back where it must
        if b < nb and plan.slew[b]:
            end = b
            while end < nb and plan.slew[end]:
                end += 1
            to = int(plan.roll[end]) if end < nb else -1
            back = p.slew_between(c, to) if to >= 0 else -1
            if back <= 0:
                continue
            busy = plan.scan | slew | p.blocked
            busy[lo : lo + t] = busy[end - back : end] = True  # this charge's own turns
            cleared = _clear_turn(p, desat, busy, end - back, end, lo + t)
            if cleared is None:
                continue
            moved, hi = cleared, end
        else:
            back = 0 if b == nb else t  # the turn back
            hi = b
            while back and hi - t >= lo and desat[hi - t : hi].any():
                hi -= 1
        if hi - lo < t + back + 1:
            continue
        # Two slews need a scan or a charge between: not across a blackout to another slew.
        before = np.flatnonzero(plan.scan[:lo] | slew[:lo])
        after = np.flatnonzero(plan.scan[hi:] | slew[hi:])
        if (before.size and slew[before[-1]]) or (back and after.size and slew[hi + after[0]]):
            continue
        desat = moved
        slew[lo : lo + t] = True
        roll[lo : lo + t] = -1
        roll[lo + t : hi - back] = c
        slew[hi - back : hi] = True
        roll[hi - back : hi] = -1
    return Decisions(roll=roll, scan=plan.scan, station=plan.station, desat=desat, slew=slew)


def _clear_turn(
    p: PlanProblem, desat: np.ndarray, busy: np.ndarray, lo: int, hi: int, first: int
) -> np.ndarray | None:
    """The desaturations with bins ``lo .. hi - 1`` (a turn) free of them, or None where
    that cannot be: one there (not forced) moves to end at ``lo``, inside a charge from
    ``first``; each later one that would then fall more than the clock's interval after
    the one before moves as far earlier, onto bins free of ``busy`` (scans, slews,
    blackouts), until one needs no move."""
    inside = np.flatnonzero(desat[lo:hi])
    if not inside.size:
        return desat
    nb = p.n_bins
    forced = set(p.forced_desat_bins)

    def run_at(d0: int) -> int:
        d1 = d0
        while d1 < nb and out[d1]:
            d1 += 1
        return d1

    out = desat.copy()
    d0 = lo + int(inside[0])
    while d0 > 0 and out[d0 - 1]:
        d0 -= 1  # the whole desaturation, from its start
    d1 = run_at(d0)
    new = lo - (d1 - d0)
    if d1 - d0 > p.desat_bins or out[d1:hi].any() or new < first or forced & set(range(d0, d1)):
        return None
    out[d0:d1] = False
    if out[new:lo].any():
        return None
    shift = d0 - new
    out[new:lo] = True
    prev, k = new, lo
    while True:
        later = np.flatnonzero(out[k:])
        if not later.size:
            return out
        n0 = k + int(later[0])
        n1 = run_at(n0)
        if n0 - prev <= p.desat_max_bins:
            return out
        m0 = n0 - shift
        if forced & set(range(n0, n1)) or busy[m0 : m0 + n1 - n0].any() or out[m0:n0].any():
            return None
        out[n0:n1] = False
        out[m0 : m0 + n1 - n0] = True
        prev, k = m0, m0 + n1 - n0


def _without_charges(p: PlanProblem, plan: Decisions) -> Decisions:
    """``plan`` holding the pointing attitude where it charges, its turns out and back
    removed (undoes :func:`add_charges`); a turn back to another state of the source
    becomes the slew there, ending where the turn did."""
    if not p.charge_home:
        return plan
    roll, slew = plan.roll.copy(), plan.slew.copy()
    at_sun = np.array([r >= 0 and p.is_charge(int(r)) for r in roll.tolist()], bool)
    for a, b in runs(at_sun):
        home = p.charge_home[int(roll[a])]
        lo, hi = a, b
        while lo > 0 and slew[lo - 1]:
            lo -= 1
        while hi < p.n_bins and slew[hi]:
            hi += 1
        reach = int(roll[hi]) if hi < p.n_bins and roll[hi] >= 0 else home
        d = p.slew_between(home, reach) if reach != home else 0
        roll[lo:hi] = home
        slew[lo:hi] = False
        roll[hi - d : hi] = -1
        slew[hi - d : hi] = True
    return replace(plan, roll=roll, slew=slew)


def _charged_start(p: PlanProblem, plan: Decisions) -> Decisions:
    """A plan made from the attitude a carried-in charge turned from (:func:`pointed`)
    starting in that charge: held up to the turn back, which ends where the first slew
    or scan begins (the whole horizon when there is none). Where the first is a slew,
    what comes before the first scan at that attitude is left out (all of it, where that
    breaks a source rule)."""
    c = p.initial_state()
    assert c is not None and p.is_charge(c)
    home = p.charge_home[c]
    nb, t = p.n_bins, p.slew_between(c, home)
    busy = np.flatnonzero(plan.scan | plan.slew)
    k = int(busy[0]) if busy.size else nb
    if k < nb and plan.slew[k]:
        # A slew away first would follow the turn back with no scan between: the plan
        # starts at its first scan at the charge's attitude instead, or, where that leaves
        # a source rule broken (a fringe finder first, a calibrator before the target),
        # charges all day.
        at_home = np.flatnonzero(plan.scan & (plan.roll == home))
        k = int(at_home[0]) if at_home.size else nb
        station = plan.station.copy()
        station[:k] = -1
        plan = replace(
            plan,
            roll=np.where(np.arange(nb) < k, home, plan.roll),
            scan=plan.scan & (np.arange(nb) >= k),
            station=station,
            slew=plan.slew & (np.arange(nb) >= k),
        )
        if not source_rules_ok(p, plan):
            k = nb
            plan = replace(
                plan, scan=np.zeros(nb, bool), station=np.full(nb, -1), slew=np.zeros(nb, bool)
            )
    roll, slew = plan.roll.copy(), plan.slew.copy()
    if k == nb:
        roll[:] = c
        return replace(plan, roll=roll, slew=slew)
    s = k - t
    while s > 0 and (plan.desat[s : s + t].any() or p.blocked[s : s + t].any()):
        s -= 1
    s = max(s, 0)
    roll[:s] = c
    roll[s : s + t] = -1
    slew[s : s + t] = True
    return replace(plan, roll=roll, slew=slew)


def pointed(p: PlanProblem) -> PlanProblem:
    """For a horizon that carries a charge in: the problem as if it started at the charge's
    attitude, no scan before the turn back and a slew from there could end (a
    desaturation may go on at the Sun). Otherwise ``p``."""
    c = p.initial_state()
    if c is None or not p.is_charge(c):
        return p
    home = p.charge_home[c]
    assert p.slew_matrix is not None
    t = p.slew_between(c, home) + int(p.slew_matrix[home].max(initial=0))
    scan_ok, link_ok = p.scan_ok.copy(), p.link_ok.copy()
    scan_ok[:, :t] = False
    link_ok[:, :, :t] = False
    return replace(p, state=replace(p.state, charging=False), scan_ok=scan_ok, link_ok=link_ok)


def fill_data(p: PlanProblem, plan: Decisions) -> Decisions:
    """``plan`` with every scan taking all the data it can: each scan grown into the free
    bins beside it at its roll (within the day's budget and the maximum scan), and every
    scan bin without data given a link where a station can carry it without a handover
    closer than ``handover_bins``. Data bins stay as they are, so no cell is lost; slews,
    desaturations and rolls do not move. Best effort: the caller checks the result against
    every rule (the battery, above all, pays for the extra data)."""
    nb, g = p.n_bins, p.handover_bins
    scan = plan.scan.copy()
    station = plan.station.copy()
    linkable = np.asarray(p.link_ok.any(axis=1), bool)  # (rolls, bins)
    used = {int(d): int(scan[p.day == d].sum()) for d in np.unique(p.day)}

    def free(k: int, r: int) -> bool:
        if not 0 <= k < nb:
            return False
        day = int(p.day[k])
        return bool(
            not (scan[k] or plan.slew[k] or plan.desat[k] or p.blocked[k])
            and plan.roll[k] == r
            and p.scan_ok[r, k]
            and linkable[r, k]
            and used[day] < p.budget_for(day)
        )

    for a, b in runs(plan.scan):
        r = int(plan.roll[a])
        lo, hi = a, b
        while hi - lo < p.max_scan_bins and free(hi, r):
            scan[hi], hi = True, hi + 1
            used[int(p.day[hi - 1])] += 1
        while hi - lo < p.max_scan_bins and free(lo - 1, r):
            scan[lo - 1], lo = True, lo - 1
            used[int(p.day[lo])] += 1
    # Growing may join scans; a joined one longer than the maximum is not kept whole.
    for a, b in runs(scan):
        if b - a > p.max_scan_bins:
            scan[a:b] = plan.scan[a:b]
    for k in np.flatnonzero(scan & (station < 0)).tolist():
        r = int(plan.roll[k])
        near = [int(station[j]) for j in range(k - g, k + g + 1) if 0 <= j < nb and station[j] >= 0]
        for s in sorted(range(len(p.stations)), key=lambda s: s not in near):
            if p.link_ok[r, s, k] and all(n == s for n in near):
                station[k] = s
                break
    # Grown bins without data go again where they would end a scan or make a gap longer
    # than a handover (the plan's own scans start and end with data, so such a run is all
    # grown); then grown pieces shorter than the minimum scan.
    station[~scan] = -1
    for a, b in runs(scan):
        for lo, hi in runs(station[a:b] < 0):
            if lo == 0 or hi == b - a or hi - lo > g:
                scan[a + lo : a + hi] &= plan.scan[a + lo : a + hi]
    for a, b in runs(scan):
        if b - a < p.min_scan_bins and not plan.scan[a:b].any():
            scan[a:b] = False
    station[~scan] = -1
    return replace(plan, scan=scan, station=station)
