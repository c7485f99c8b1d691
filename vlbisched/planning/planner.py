"""The CP-SAT planner: a time-indexed model of scans, slews, desaturations and links, for
one spacecraft or several on one source, or one spacecraft on several sources.

Time tick: one bin of ``PlanProblem.resolution_s`` (60 s by default). Per spacecraft and
bin ``b``:

- ``att[r, b]``: the spacecraft holds attitude state ``r`` (a source and a roll, or a charge
  state with the array to the Sun); ``slew[b]``: it is slewing. Exactly one of them holds.
  The state can only change through a slew: of exactly ``slew_bins`` when every change takes
  that long (one source, two rolls), else of the pair's ``slew_matrix`` entry.
- ``scan[r, b]``: pointing at the state's source in roll ``r`` (only where ``scan_ok``).
- ``link[r, s, b]``: taking data through optical station ``s`` (only where ``link_ok``).
- ``desat[b]``: a reaction-wheel desaturation, runs of exactly ``desat_bins``, at most
  ``desat_max_bins`` from one start to the next.

Families of rules are added in this order, one method each: windows, attitude and slews,
scans (length and budget), links and handovers, recording blocks, desaturations,
blackouts, power, the sources' hours and roles. Several
spacecraft share one model: each has its own rules, and each :class:`Coupling` adds a
literal per bin that holds only when both take data, which space-space cells need. The
objective is lexicographic: first the weighted number of distinct long-baseline (u,v)
cells, then the data time weighted by telescope and (u,v) radius (``uv_weight``;
``planner.objective = "time"`` keeps only the second). Results
(:class:`~vlbisched.planning.result.PlanResult`) always carry status, objective and bound
in the objective's unit, gap and time. The second phase starts from the first one's plan
with its scans filled with the data they can take (:func:`_fill_hint`), once CP-SAT has
checked that the filled plan keeps every rule.

When a plan has no scan, the model is solved again with every family behind an assumption
literal and a demand for one scan; CP-SAT's sufficient assumptions name the families in
conflict, which :func:`explain` turns into words.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from ortools.sat import cp_model_pb2
from ortools.sat.python import cp_model

from vlbisched.planning.greedy import fill_data, greedy_plan
from vlbisched.planning.problem import (
    SPACE_SPACE_WEIGHT,
    WEIGHT_SCALE,
    Coupling,
    PlanProblem,
    cell_runs_bound,
    covered_data_bound,
    forced_scan_bins,
    legal_scan_bins,
    rest_mask,
    runs,
    scan_runs_bound,
    score,
    window_cell_bound,
)
from vlbisched.planning.result import (
    Decisions,
    PlanResult,
    as_pinned,
    evaluate,
    power_ok,
    source_rules_ok,
)

__all__ = ["cell_upper_bound", "explain", "power_cost", "solve", "tidy_scale"]

FAMILY_WORDS = {
    "windows": "scans must lie inside the combined windows (less thermal recovery and blackouts)",
    "scan_length": "scans last between operations.min_scan_min and max_scan_min",
    "budget": "total scan time per UTC day is at most operations.daily_budget_h",
    "slews": "a roll change needs a slew of 180 deg / slew_rate_deg_s + slew_settle_s",
    "desats": "a desaturation of desat_duration_min at least every desat_max_interval_h",
    "links": "every data bin needs an optical station whose window holds it",
    "record_blocks": "data in blocks of at most operations.record_block_min, each followed "
    "by calibration_gap_min without recording",
    "blackouts": "nothing may overlap a blackout",
    "initial_state": "the state carried in (roll, time since the last desaturation)",
    "power": "the battery stays at or above battery.min_soc (array, loads and capacity)",
    "sources": "each source's min/max_hours_per_day and the roles (planner.calibrator_every_h, "
    "planner.fringe_finder_first)",
    "want_scan": "at least one scan",
}


def _when(ct: cp_model.Constraint, lits: list[cp_model.IntVar]) -> None:
    """``ct`` enforced only if ``lits`` (a family's assumption when explaining): the call
    skipped when there are none, which writes the same proto and saves tens of thousands
    of calls of a microsecond or two on a day's model."""
    if lits:
        ct.only_enforce_if(lits)


class _Model:
    def __init__(
        self,
        p: PlanProblem,
        explain: bool = False,
        model: cp_model.CpModel | None = None,
        pinned: int = 0,
    ) -> None:
        self.p = p
        self.m = model if model is not None else cp_model.CpModel()
        self.explain = explain
        self.pinned = pinned  # the first bins keep a plan already made (a repair)
        self.families: dict[str, cp_model.IntVar] = {}
        self.cells: dict[tuple[int, int], cp_model.IntVar] = {}
        self._variables()

    @cached_property
    def legal(self) -> np.ndarray:
        """The problem's :func:`legal_scan_bins`, read by the rules, the bounds and the
        window search."""
        return legal_scan_bins(self.p)

    @cached_property
    def decision_index(self) -> _DecisionIndex:
        """Where :func:`_extract` reads this spacecraft's decisions."""
        keys = list(self.link)
        variables = [
            *(v for row in self.att for v in row),
            *self.on,
            *self.desat,
            *self.slew,
            *self.link.values(),
        ]
        return _DecisionIndex(
            shape=(len(self.att), self.p.n_bins),
            all=np.array([v.index for v in variables], np.int64),
            link_station=np.array([s for _, s, _ in keys], np.int64),
            link_bin=np.array([b for _, _, b in keys], np.int64),
        )

    def lits(self, family: str) -> list[cp_model.IntVar]:
        """Enforcement literals of a family: none normally, one assumption when explaining."""
        if not self.explain:
            return []
        if family not in self.families:
            self.families[family] = self.m.new_bool_var(f"family_{family}")
        return [self.families[family]]

    def _variables(self) -> None:
        # Variables are unnamed (but for the families, which explain reads): naming some
        # 20,000 a day cost 40 ms of each day's build, and nothing reads the names.
        p, m = self.p, self.m
        nr, ns, nb = len(p.roll_states), len(p.stations), p.n_bins
        self.att = [[m.new_bool_var("") for _ in range(nb)] for _ in range(nr)]
        self.slew = [m.new_bool_var("") for _ in range(nb)]
        self.scan = [[m.new_bool_var("") for _ in range(nb)] for _ in range(nr)]
        self.link: dict[tuple[int, int, int], cp_model.IntVar] = {}
        for r in range(nr):
            for s in range(ns):
                for b in np.flatnonzero(p.link_ok[r, s]).tolist():
                    self.link[(r, s, b)] = m.new_bool_var("")
        self.desat = [m.new_bool_var("") for _ in range(nb)]
        self.pointing = [sum(self.scan[r][b] for r in range(nr)) for b in range(nb)]
        self.on = [m.new_bool_var("") for _ in range(nb)]
        for b in range(nb):
            m.add(self.pointing[b] == self.on[b])
        by_bin: dict[int, list[cp_model.IntVar]] = {b: [] for b in range(nb)}
        by_source: list[dict[int, list[cp_model.IntVar]]] = [
            {b: [] for b in range(nb)} for _ in p.sources
        ]
        for (r, _, b), v in self.link.items():
            by_bin[b].append(v)
            by_source[p.state_source[r]][b].append(v)
        self.data_lits = by_bin
        #: per source, the data literals of each bin (a telescope row counts only these)
        self.source_data = by_source

    # --- families ---------------------------------------------------------------------------
    def add_windows(self) -> None:
        p, m = self.p, self.m
        lits = self.lits("windows")
        for r in range(len(p.roll_states)):
            for b in np.flatnonzero(~p.scan_ok[r]).tolist():
                _when(m.add(self.scan[r][b] == 0), lits)

    def add_attitude_and_slews(self) -> None:
        p, m = self.p, self.m
        nr, nb = len(p.roll_states), p.n_bins
        lits = self.lits("slews")
        for b in range(nb):
            m.add_exactly_one([*(self.att[r][b] for r in range(nr)), self.slew[b]])
            for r in range(nr):
                m.add_implication(self.scan[r][b], self.att[r][b])
        starts = [m.new_bool_var("") for _ in range(nb)]
        self.last: list[list[cp_model.IntVar]] = []
        self.slew_run: list[cp_model.IntVar] = []
        if p.uniform_slews:
            self._uniform_slews(starts, lits)
        else:
            self._timed_slews(starts, lits)
        self._slew_rules(starts, lits)

    def _uniform_slews(self, starts: list[cp_model.IntVar], lits: list[cp_model.IntVar]) -> None:
        """Every change of state takes ``slew_bins``: each slew bin belongs to one start."""
        p, m = self.p, self.m
        nr, nb, d = len(p.roll_states), p.n_bins, p.slew_bins
        for b in range(nb):
            # Every slew bin belongs to exactly one slew started in the last d bins.
            window = [starts[b - i] for i in range(d) if b - i >= 0]
            _when(m.add(self.slew[b] == sum(window)), lits)
            if b + d > nb:
                _when(m.add(starts[b] == 0), lits)
            if b >= 1:
                for r in range(nr):
                    # No roll change without a slew: a roll held at b was held at b - 1,
                    # or a slew was under way.
                    _when(
                        m.add_bool_or([self.att[r][b].Not(), self.att[r][b - 1], self.slew[b - 1]]),
                        lits,
                    )
                    # A slew must end in another roll state than it began in.
                    if b + d < nb:
                        _when(
                            m.add_bool_or(
                                [
                                    self.att[r][b - 1].Not(),
                                    starts[b].Not(),
                                    self.att[r][b + d].Not(),
                                ]
                            ),
                            lits,
                        )
        r0 = p.initial_state()
        if r0 is not None:
            init = self.lits("initial_state")
            for r2 in range(nr):
                if r2 != r0:
                    _when(m.add(self.att[r2][0] == 0), init)

    def _timed_slews(self, starts: list[cp_model.IntVar], lits: list[cp_model.IntVar]) -> None:
        """Slews timed per pair of states (``slew_matrix``): ``last[r][b]`` holds when r is
        the state held at b or, while slewing, the one the slew left; ``slew_run[b]`` counts
        the slew bins up to b. Entering state j after a slew from i needs a run of exactly
        ``slew_matrix[i, j]`` bins, and the diagonal's 0 forbids a slew back to the same
        state: one linear constraint per (state, bin)."""
        p, m = self.p, self.m
        nr, nb = len(p.roll_states), p.n_bins
        dmax = int(p.slew_matrix.max()) if p.slew_matrix is not None else p.slew_bins
        last = [[m.new_bool_var("") for _ in range(nb)] for _ in range(nr)]
        run = [m.new_int_var(0, dmax, "") for _ in range(nb)]
        r0 = p.initial_state()
        for b in range(nb):
            if b == 0:
                m.add(starts[0] == self.slew[0])
                m.add(run[0] == self.slew[0])
            else:
                m.add_implication(starts[b], self.slew[b])
                m.add_implication(starts[b], self.slew[b - 1].Not())
                m.add_bool_or([self.slew[b].Not(), self.slew[b - 1], starts[b]])
                m.add(run[b] == run[b - 1] + 1).only_enforce_if(self.slew[b])
            m.add(run[b] == 0).only_enforce_if(self.slew[b].Not())
            for r in range(nr):
                held, was = self.att[r][b], last[r][b]
                m.add_implication(held, was)
                if b == 0:
                    if r == r0:
                        m.add_implication(self.slew[0], was)
                        m.add_bool_or([was.Not(), held, self.slew[0]])
                    else:
                        m.add_implication(was, held)
                    continue
                # No change of state without a slew.
                _when(m.add_bool_or([held.Not(), self.att[r][b - 1], self.slew[b - 1]]), lits)
                m.add_bool_or([self.slew[b].Not(), last[r][b - 1].Not(), was])
                m.add_bool_or([was.Not(), held, self.slew[b]])
                m.add_bool_or([was.Not(), held, last[r][b - 1]])
                # Entering r at b after a slew: the slew lasted what its pair of states needs.
                need = sum(int(p.slew_between(i, r)) * last[i][b - 1] for i in range(nr))
                m.add(run[b - 1] == need).only_enforce_if([held, self.slew[b - 1], *lits])
        if r0 is None:
            m.add(self.slew[0] == 0)  # nothing to slew from
        else:
            init = self.lits("initial_state")
            for r2 in range(nr):
                if r2 != r0:
                    m.add(self.att[r2][0] == 0).only_enforce_if([*init, self.slew[0].Not()])
        self.last, self.slew_run = last, run

    def _slew_rules(self, starts: list[cp_model.IntVar], lits: list[cp_model.IntVar]) -> None:
        p, m = self.p, self.m
        nb = p.n_bins
        # At a charge state (the array to the Sun): as good as a scan for the slew rules,
        # since a charge is a slew out and back.
        charging: list[Any] = [0] * nb
        if p.charge_home:
            for b in range(nb):
                c = m.new_bool_var("")
                m.add(c == sum(self.att[r][b] for r in p.charge_states))
                charging[b] = c
            # A horizon starts pointing unless it carries a charge in (then it starts in
            # that charge state, or turning back from it); it may end in a charge, which
            # the next horizon carries on.
            r0 = p.initial_state()
            if r0 is None or not p.is_charge(r0):
                m.add(charging[0] == 0)
        self.charging = charging
        # Slews as late as possible: a slew ends just before a scan, a desaturation or a
        # blackout. Any plan can be shifted to this form, and it removes idle symmetry; the
        # pinned bins are as flown (a scan an event stopped may leave its slew idle).
        for b in range(self.pinned, nb - 1):
            if p.charge_home:
                break  # the turn back from a charge may end in an idle stretch
            if not p.blocked[b + 1]:
                after = [self.slew[b + 1], self.on[b + 1], self.desat[b + 1]]
                m.add_bool_or([self.slew[b].Not(), *after])
        m.add(self.slew[nb - 1] == 0)  # a slew ends inside the horizon
        # No back-to-back slews: a slew joins two rolls a scan uses, so between two slews
        # there is a scan. ``scanned[b]`` may hold only if a scan bin came after the last
        # slew, up to bin b; a slew may start only where it holds. The horizon start counts,
        # and so do a blackout (a safe mode may stop the scan a slew was for) and a repair's
        # first free bin (as for the rest planned on its own).
        scanned = [m.new_bool_var("") for _ in range(nb)]
        for b in range(nb):
            m.add_implication(scanned[b], self.slew[b].Not())
            if b >= 1 and not p.blocked[b] and b != self.pinned:
                since = [self.on[b], scanned[b - 1]]
                if p.charge_home:
                    since.append(charging[b])
                m.add_bool_or([scanned[b].Not(), *since])
                _when(m.add_implication(starts[b], scanned[b - 1]), lits)
        self.scanned = scanned
        self.slew_starts = starts

    def add_scans(self) -> None:
        """Scan length as clauses on starts and a prefix count, no run counters: a scan that
        starts at b holds bins b .. b + min - 1 (the horizon end cuts none short), and no
        ``max + 1`` consecutive bins all point."""
        p, m = self.p, self.m
        nb, lo, hi = p.n_bins, p.min_scan_bins, p.max_scan_bins
        lits = self.lits("scan_length")
        on = self.on
        starts = []
        for b in range(nb):
            st = m.new_bool_var("")
            # st == on[b] and not on[b - 1]
            if b == 0:
                m.add(st == on[0])
            else:
                m.add_implication(st, on[b])
                m.add_implication(st, on[b - 1].Not())
                m.add_bool_or([on[b].Not(), on[b - 1], st])
            starts.append(st)
        count = [m.new_int_var(0, nb, "") for _ in range(nb + 1)]
        m.add(count[0] == 0)
        for b in range(nb):
            m.add(count[b + 1] == count[b] + on[b])
            if b + lo > nb:
                _when(m.add(starts[b] == 0), lits)
            elif lo > 1:
                m.add(count[b + lo] - count[b] >= lo).only_enforce_if([starts[b], *lits])
        for b in range(nb - hi):
            _when(m.add(count[b + hi + 1] - count[b] <= hi), lits)
        budget = self.lits("budget")
        for day in np.unique(p.day).tolist():
            bins = np.flatnonzero(p.day == day)
            first, last = int(bins[0]), int(bins[-1]) + 1
            _when(m.add(count[last] - count[first] <= p.budget_for(day)), budget)
        self.scan_starts = starts
        self.scan_count = count

    def add_links(self) -> None:
        p, m = self.p, self.m
        nb, ns, g = p.n_bins, len(p.stations), p.handover_bins
        lits = self.lits("links")
        per_station: list[list[list[cp_model.IntVar]]] = [
            [[] for _ in range(nb)] for _ in range(ns)
        ]
        for (r, s, b), v in self.link.items():
            m.add_implication(v, self.scan[r][b])
            per_station[s][b].append(v)
        for b in range(nb):
            m.add_at_most_one(self.data_lits[b])
        # A change of station needs g bins without data for re-acquisition: data on s at b
        # and on another station d <= g bins later exclude each other.
        use = [[sum(per_station[s][b]) for b in range(nb)] for s in range(ns)]
        self.station_use = use
        self.station_lits = per_station
        for s in range(ns):
            for b in range(nb):
                if not per_station[s][b]:
                    continue
                for d in range(1, g + 1):
                    if b + d >= nb:
                        break
                    others = [
                        use[s2][b + d] for s2 in range(ns) if s2 != s and per_station[s2][b + d]
                    ]
                    if others:
                        _when(m.add(use[s][b] + sum(others) <= 1), lits)
        # A scan is data taking over a link: a scan bin without data only inside a
        # handover, at most g bins, with scan bins on both sides (so, in the end, data).
        nodata = [self.on[b] - sum(self.data_lits[b]) for b in range(nb)]
        self.gap_bins: dict[int, cp_model.IntVar] = {}
        for b in range(nb):
            # A calibration gap needs no link: with recording blocks, any scan bin may be one.
            if not self.data_lits[b] and not p.record_block_bins:
                _when(m.add(self.on[b] == 0), lits)
                continue
            gap_bin = m.new_bool_var("")
            m.add(nodata[b] == gap_bin)
            self.gap_bins[b] = gap_bin
            if b == 0 or b == nb - 1 or (g == 0 and not p.record_block_bins):
                _when(m.add(gap_bin == 0), lits)
                continue
            _when(m.add_implication(gap_bin, self.on[b - 1]), lits)
            _when(m.add_implication(gap_bin, self.on[b + 1]), lits)
        # With recording blocks, add_record_blocks writes this rule less its calibration gaps.
        for b in range(nb - g if not p.record_block_bins else 0):
            _when(m.add(sum(nodata[b : b + g + 1]) <= g), lits)
        if p.state.link_station is not None and g > 0:
            s0 = p.station_index(p.state.link_station)
            for d in range(min(g, nb)):
                for s2 in range(ns):
                    if s2 != s0:
                        for v in per_station[s2][d]:
                            _when(m.add(v == 0), self.lits("initial_state"))

    def add_record_blocks(self) -> None:
        """Recording blocks. ``rest[b]``: bin b lies in a run of at least
        ``calibration_bins`` without data (idle, slewing or a calibration gap inside a
        scan; the horizon opens with one, and one cut by its end may be shorter). Every
        ``record_block_bins + 1`` consecutive bins hold a rest bin, so the data between two
        rests (handover gaps and short pauses included) spans at most ``record_block_bins``.
        Inside a scan, a bin without data is a calibration bin (``cal``, in a rest) or a
        handover gap of at most ``handover_bins``."""
        p, m = self.p, self.m
        nb, g, block, gap = p.n_bins, p.handover_bins, p.record_block_bins, p.calibration_bins
        self.rest: list[cp_model.IntVar] = []
        self.cal: dict[int, cp_model.IntVar] = {}
        if not block:
            return
        lits = self.lits("record_blocks")
        rest = [m.new_bool_var("") for _ in range(nb)]
        for b in range(nb):
            if self.data_lits[b]:
                _when(m.add(rest[b] + sum(self.data_lits[b]) <= 1), lits)
            if b < gap:
                # The state carried in does not say when recording last stopped: each
                # horizon opens with a calibration gap, so blocks never join across one.
                _when(m.add(rest[b] == 1), lits)
                continue
            for k in range(1, min(gap, nb - b)):
                # A run starting at b holds the next gap - 1 bins too.
                _when(m.add_bool_or([rest[b].Not(), rest[b - 1], rest[b + k]]), lits)
        for b in range(nb - block):
            _when(m.add(sum(rest[b : b + block + 1]) >= 1), lits)
        for b, gap_bin in self.gap_bins.items():
            c = m.new_bool_var("")
            m.add_implication(c, gap_bin)
            m.add_implication(c, rest[b])
            m.add_bool_or([gap_bin.Not(), rest[b].Not(), c])
            self.cal[b] = c
        handover = [self.gap_bins[b] - self.cal[b] if b in self.cal else 0 for b in range(nb)]
        for b in range(nb - g):
            _when(m.add(sum(handover[b : b + g + 1]) <= g), self.lits("links"))
        self.rest = rest

    def add_desats(self) -> None:
        p, m = self.p, self.m
        nb, d, gap = p.n_bins, p.desat_bins, p.desat_max_bins
        lits = self.lits("desats")
        starts = [m.new_bool_var("") for _ in range(nb)]
        for b in range(nb):
            window = [starts[b - i] for i in range(d) if b - i >= 0]
            m.add(self.desat[b] == sum(window))
            if b + d > nb:
                m.add(starts[b] == 0)
            m.add(self.pointing[b] + self.desat[b] + self.slew[b] <= 1)
        # From one start to the next at most `gap` bins, the last start carried in (at bin
        # -since) included; a deadline at or after the horizon end is the next horizon's,
        # which carries the clock. Written with prefix counts (count[b] = starts before b),
        # so each window is a two-term constraint with the same relaxation as the sliding sum.
        count = [m.new_int_var(0, nb, "") for _ in range(nb + 1)]
        m.add(count[0] == 0)
        for b in range(nb):
            m.add(count[b + 1] == count[b] + starts[b])
        # Whole bins since the last start, rounded up: the deadline never moves later.
        init_since = math.ceil(p.state.since_desat_s / p.resolution_s - 1e-9)
        first = gap - init_since  # the bin the first start is due at, at the latest
        init = self.lits("initial_state")
        if first <= 0:
            _when(m.add(starts[0] == 1), init)
        elif first < nb:
            _when(m.add(count[first + 1] >= 1), [*init, *lits])
        # A start before bin b (the one carried in, at the latest) has the next one within
        # bins b .. b + gap - 1, unless that window reaches past the horizon end.
        for b in range(1, nb - gap + 1):
            _when(m.add(count[b + gap] - count[b] >= 1), lits)
        for b in p.forced_desat_bins:
            _when(m.add(starts[b] == 1), self.lits("initial_state"))
        self.desat_starts = starts
        self.desat_count = count

    def add_blackouts(self) -> None:
        p, m = self.p, self.m
        lits = self.lits("blackouts")
        for b in np.flatnonzero(p.blocked).tolist():
            _when(m.add(self.pointing[b] == 0), lits)
            _when(m.add(self.slew[b] == 0), lits)
            _when(m.add(self.desat[b] == 0), lits)

    def add_power(self) -> None:
        """State of charge per bin boundary, kept at or above the battery's minimum.

        Energy in hundredths of a Wh (:class:`EnergyUnits`, rounded in the safe direction).
        A bin's net supply ``net`` adds ``eff_in * min(net, max_in)`` per mille when
        positive and ``eff_out * net`` when negative: with ``eff_out >= eff_in`` a concave
        function, so "at most it" is the three linear cuts below, exactly, with no
        variables for the charge and drain (whose chains presolve's dual reductions walk
        one link per loop: 2 s of each THEZA day window). The update is an inequality, so
        surplus beyond the charge limit or a full battery is spilled, as a real battery does.
        """
        p, m = self.p, self.m
        if p.energy is None:
            self.soc = None
            return
        e = p.energy
        if e.eff_out < e.eff_in:
            raise ValueError("the battery model needs eff_out >= eff_in (efficiencies at most 1)")
        nb, nr = p.n_bins, len(p.roll_states)
        if e.soc0 >= 0 and _battery_holds(self, e.soc0, range(nb), e.floor):
            # No plan can take the battery to its floor (most days pointed at M87): its
            # rows would only cost building and presolve.
            self.soc = None
            return
        lits = self.lits("power")
        soc = [m.new_int_var(0, e.cap, "") for _ in range(nb + 1)]
        self.soc_steps: list[list[int]] = []  # each bin's charge update, by constraint index
        m.add(soc[0] == e.soc0)
        # Python integers, not numpy scalars read bin by bin: the same coefficients.
        gen, low = e.gen.tolist(), e.gen.min(axis=0).tolist()
        most_net = (e.gen.max(axis=0) + e.gen.min(axis=0) - e.bus).tolist()
        for b in range(nb):
            load = (
                e.bus
                + e.observing * self.on[b]
                + e.link * sum(self.data_lits[b])
                + e.slew * self.slew[b]
                + e.desat * self.desat[b]
            )
            supply = sum(gen[r][b] * self.att[r][b] for r in range(nr)) + low[b] * self.slew[b]
            step = 1000 * soc[b + 1] - 1000 * soc[b]
            cuts = [
                m.add(step <= e.eff_in * (supply - load)),
                m.add(step <= e.eff_out * (supply - load)),
            ]
            if most_net[b] > e.max_in:
                cuts.append(m.add(step <= e.eff_in * e.max_in))
            self.soc_steps.append([ct.index for ct in cuts])
            _when(m.add(soc[b + 1] >= e.floor), lits)
        self.soc = soc

    def build(self) -> None:
        self.add_windows()
        self.add_attitude_and_slews()
        self.add_scans()
        self.add_links()
        self.add_record_blocks()
        self.add_desats()
        self.add_blackouts()
        self.add_power()
        self.add_source_rules()

    def add_source_rules(self) -> None:
        """Per source: scan bins per UTC day within its minimum (as far as its legal scans
        reach) and maximum; target data within ``calibrator_bins`` after a calibrator scan
        bin (the one carried in counts); each day's first scan on a fringe finder."""
        p, m = self.p, self.m
        #: prefix counts of scan bins of a role, for hints: (role, counts)
        self.role_counts: list[tuple[str, list[cp_model.IntVar]]] = []
        if not p.has_source_rules:
            return
        lits = self.lits("sources")
        nb, nr = p.n_bins, len(p.roll_states)
        of = [[r for r in range(nr) if p.state_source[r] == s] for s in range(len(p.sources))]
        on = [[sum(self.scan[r][b] for r in rs) for b in range(nb)] for rs in of]
        legal = self.legal
        for s, rs in enumerate(of):
            hi, lo = p.max_bins(s), p.min_bins(s)
            for day in np.unique(p.day).tolist():
                bins = np.flatnonzero(p.day == day).tolist()
                total = sum(on[s][b] for b in bins)
                if hi >= 0:
                    _when(m.add(total <= hi), lits)
                reach = int(legal[rs][:, bins].any(axis=0).sum()) if rs else 0
                need = min(lo, reach, p.budget_for(day))
                if need > 0:
                    _when(m.add(total >= need), lits)

        def prefix(expr: list[Any], name: str) -> list[cp_model.IntVar]:
            count = [m.new_int_var(0, nb, "") for _ in range(nb + 1)]
            m.add(count[0] == 0)
            for b in range(nb):
                m.add(count[b + 1] == count[b] + expr[b])
            return count

        roles = [p.role(s) for s in range(len(p.sources))]
        if p.calibrator_bins > 0:
            cal = prefix(
                [
                    sum(on[s][b] for s, x in enumerate(roles) if x == "calibrator")
                    for b in range(nb)
                ],
                "calibrator_count",
            )
            self.role_counts.append(("calibrator", cal))
            n = p.calibrator_bins
            # A calibrator scan before the horizon (the state carried in) covers the bins
            # up to ``calibrator_bins`` after its last bin.
            carried = p.carried_calibrator_bin
            covered = 0 if carried is None else max(0, carried + n + 1)
            for b in range(covered, nb):
                target = [
                    v for s, x in enumerate(roles) if x == "target" for v in self.source_data[s][b]
                ]
                if target:
                    _when(m.add(cal[b] - cal[max(0, b - n)] >= sum(target)), lits)
        if p.fringe_first:
            ff = prefix(
                [
                    sum(on[s][b] for s, x in enumerate(roles) if x == "fringe_finder")
                    for b in range(nb)
                ],
                "fringe_count",
            )
            self.role_counts.append(("fringe_finder", ff))
            for day in np.unique(p.day).tolist():
                bins = np.flatnonzero(p.day == day).tolist()
                first = bins[0]
                for b in bins:
                    other = [on[s][b] for s, x in enumerate(roles) if x != "fringe_finder"]
                    _when(m.add(ff[b] - ff[first] >= sum(other)), lits)
        self.source_on = on

    def prefix_counts(self) -> list[list[cp_model.IntVar]]:
        """Counts of bins before each bin boundary (``n_bins + 1`` each): a change in a
        window shifts all later ones alike, and the constraints on them are differences or
        a bound on one count (which a window keeps)."""
        return [self.scan_count, self.desat_count, *(c for _, c in self.role_counts)]

    # --- objective ---------------------------------------------------------------------------
    def cell_terms(self) -> list[tuple[int, cp_model.IntVar]]:
        """(weight, literal) per (cell, telescope) that data can fill; one telescope per cell."""
        p, m = self.p, self.m
        terms = []
        per_cell: dict[int, list[cp_model.IntVar]] = {}
        for k in range(len(p.telescopes)):
            cells = p.cell[k]
            lits = self.source_data[int(np.asarray(p.row_source)[k])]
            for c in np.unique(cells[cells >= 0]).tolist():
                bins = np.flatnonzero(cells == c).tolist()
                data = [v for b in bins for v in lits[b]]
                if not data:
                    continue
                y = m.new_bool_var("")
                m.add_bool_or(data).only_enforce_if(y)
                per_cell.setdefault(c, []).append(y)
                terms.append((int(p.weights[k]), y))
                self.cells[(c, k)] = y
        for ys in per_cell.values():
            m.add_at_most_one(ys)
        return terms

    def _source_weights(self) -> list[np.ndarray]:
        p = self.p
        return [p.uv_weight[p.row_source == s].sum(axis=0) for s in range(len(self.source_data))]

    def time_terms(self) -> list[tuple[int, Any]]:
        """Weighted data per bin (``uv_weight``: every visible baseline, each row on its own
        source's data), so short baselines are kept while the budget is free and long ones
        win where it binds; as (weight, data literal) pairs."""
        out = []
        for w, by_bin in zip(self._source_weights(), self.source_data, strict=True):
            out += [(int(w[b]), v) for b, lits in by_bin.items() for v in lits if w[b]]
        return out

    def time_expr(self) -> Any:
        return sum(c * v for c, v in self.time_terms())

    def tidy_terms(self) -> list[tuple[int, Any]]:
        """The tie-break among plans of equal weighted data: -2 per scan bin without data
        (handover gaps), -1 per slew and per desaturation. Between -3 and 0 per bin, so
        ``tidy_scale`` keeps it below one unit of weighted data."""
        return [
            *((-2, v) for v in self.gap_bins.values()),
            *((-1, v) for v in self.slew_starts),
            *((-1, v) for v in self.desat_starts),
        ]

    def tidy_expr(self) -> Any:
        return sum(c * v for c, v in self.tidy_terms())

    def fewest_desats(self, scanned: np.ndarray | None = None) -> int:
        """The fewest desaturations a plan makes: each as late as the clock allows (the
        one carried in first) and, where given, off the bins ``scanned`` (a plan's scans
        hold them), forced ones where they are; slews and other scans left out, so no such
        plan makes fewer."""
        p = self.p
        nb, gap, d = p.n_bins, p.desat_max_bins, p.desat_bins
        busy = p.blocked if scanned is None else p.blocked | scanned
        held = np.concatenate(([0], np.cumsum(busy)))
        free = [x for x in range(nb - d + 1) if held[x + d] == held[x]]
        forced = sorted(set(p.forced_desat_bins))
        # The start carried in, at bin -since; the next is due within ``gap`` of each.
        last = -math.ceil(p.state.since_desat_s / p.resolution_s - 1e-9)
        lo, placed = 0, 0
        while last + gap < nb:
            hi = last + gap
            inside = [b for b in forced if lo <= b <= hi]
            room = [x for x in free if lo <= x <= hi]
            if inside:
                last = inside[-1]
            elif room:
                last, placed = room[-1], placed + 1
            else:
                break  # no room: no such plan, and any count is a bound
            lo = last + 1
        return len(forced) + placed

    def fewest_slews(self, scanned: np.ndarray) -> int:
        """The fewest changes of attitude state along the bins ``scanned`` (each held at a
        state whose scan window has it), from the one carried in: a slew each, at least."""
        p = self.p
        r0 = p.initial_state()
        current: set[int] | None = None if r0 is None else {r0}
        changes = 0
        for b in np.flatnonzero(scanned).tolist():
            here = set(np.flatnonzero(p.scan_ok[:, b]).tolist())
            both = here if current is None else current & here
            if not both:
                changes += 1
                both = here
            current = both
        return changes

    @cached_property
    def data_runs(self) -> tuple[int, list[Any]]:
        """The best runs of scan bins at :meth:`data_weights` (:func:`scan_runs_bound`):
        their value and the best value with each bin not scanned (per budget used). Read by
        the second phase's bound, once however often it is asked."""
        idle: list[Any] = []
        return scan_runs_bound(self.p, self.data_weights(), idle_out=idle), idle

    @cached_property
    def data_run_bins(self) -> np.ndarray:
        """(sources, bins): the bins of one choice of the best runs of :attr:`data_runs`
        (traced only where asked: the edge search)."""
        found: list[Any] = []
        scan_runs_bound(self.p, self.data_weights(), runs_out=found)
        return np.asarray(found[0], bool)

    @cached_property
    def forced_scans(self) -> np.ndarray:
        """The bins every choice of :attr:`data_runs` reaching their value scans
        (:func:`forced_scan_bins`)."""
        return forced_scan_bins(self.p, self.data_weights(), self.data_runs)[1]

    def data_weights(self) -> np.ndarray:
        """(sources, bins): what a scan bin on each source can be worth in weighted data:
        the most a data literal holds there, where a legal scan can reach it."""
        p = self.p
        legal = self.legal
        state_source = np.asarray(p.state_source)
        best = np.zeros((len(self.source_data), p.n_bins), np.int64)
        for s, (w, by_bin) in enumerate(zip(self._source_weights(), self.source_data, strict=True)):
            held = np.array([bool(by_bin[b]) for b in range(p.n_bins)], bool)
            held &= legal[state_source == s].any(axis=0)
            best[s] = np.where(held, w.astype(np.int64), 0)
        return best

    def data_bound(self) -> int:
        """An upper bound on :meth:`time_expr`: the best runs of scan bins within each
        day's budget (:func:`scan_runs_bound`) at :meth:`data_weights` (at most one source
        a bin carries data, and only scan bins do)."""
        return self.data_runs[0]


# Only the deterministic limit should end a search, so that a plan does not depend on the
# machine's load; the wall-clock cap is an emergency stop, recorded when it binds. With
# every core busy, wall time has run past 50x the deterministic time, and loading and
# presolving a model cost wall time that deterministic time hardly counts: hence the
# fixed allowance beside the factor.
WALL_FACTOR = 200.0
WALL_BASE_S = 120.0
# A day window's model is the whole horizon's with most decisions fixed.
WINDOW_WALL_FACTOR = WALL_FACTOR


def _solver(
    settings: Any, time_limit_s: float, wall_factor: float = WALL_FACTOR
) -> cp_model.CpSolver:
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = settings.workers
    solver.parameters.random_seed = settings.seed
    # A deterministic limit keeps results reproducible; the wall-clock one is a safety net.
    solver.parameters.max_deterministic_time = time_limit_s
    solver.parameters.max_time_in_seconds = WALL_BASE_S + wall_factor * time_limit_s
    # One worker is deterministic as it is; several need interleaved search to be.
    solver.parameters.interleave_search = settings.workers > 1
    # The time-indexed model is long chains of small constraints: presolve's dual
    # reductions loop over them for several times the search's cost (and deterministic
    # time does not count it), while the search proves the reference day with few branches
    # without them. Measured on the reference day: CPU 20 s -> 3.5 s under load, the same
    # optimum.
    solver.parameters.keep_all_feasible_solutions_in_presolve = True
    solver.parameters.cp_model_probing_level = 0
    solver.parameters.max_presolve_iterations = 1
    # A complete feasible hint is taken as the first solution in presolve; the search that
    # then follows the hint decision by decision costs more wall time than the proof
    # (CPU 3.6 s -> 1.2 s on the reference day, deterministic time 0.27 -> 0.38 s).
    solver.parameters.hint_conflict_limit = 0
    return solver


def _wall_capped(solver: cp_model.CpSolver, status: str) -> bool:
    """Whether the wall-clock cap, not the deterministic limit, ended an unfinished search."""
    params = solver.parameters
    return (
        status not in ("OPTIMAL", "INFEASIBLE")
        and solver.wall_time >= 0.99 * params.max_time_in_seconds
        and solver.deterministic_time < 0.99 * params.max_deterministic_time
    )


class _Couplings:
    """Space-space terms of every coupled pair: per bin a literal true only when both
    spacecraft take data, and per cell a literal that one of its bins fills."""

    def __init__(self, m: cp_model.CpModel, models: list[_Model], couplings: Sequence[Coupling]):
        self.both: list[Any] = []
        self.cells: list[Any] = []
        #: (pair, bins) of each literal, for hints
        self.both_at: list[tuple[Coupling, int]] = []
        self.cell_bins: list[tuple[Coupling, list[int]]] = []
        for c in couplings:
            ma, mb = models[c.a], models[c.b]
            both: dict[int, Any] = {}
            for b in range(ma.p.n_bins):
                da, db = ma.data_lits[b], mb.data_lits[b]
                if c.cell[b] < 0 or not da or not db:
                    continue
                z = m.new_bool_var("")
                m.add(z <= sum(da))
                m.add(z <= sum(db))
                both[b] = z
                self.both_at.append((c, b))
            for cell in np.unique(c.cell[c.cell >= 0]).tolist():
                lits = [both[b] for b in np.flatnonzero(c.cell == cell).tolist() if b in both]
                if lits:
                    y = m.new_bool_var("")
                    m.add_bool_or(lits).only_enforce_if(y)
                    self.cells.append(y)
                    self.cell_bins.append(
                        (c, [b for b in np.flatnonzero(c.cell == cell).tolist() if b in both])
                    )
            self.both += list(both.values())

    def hint(self, m: cp_model.CpModel, plans: Sequence[Decisions]) -> None:
        """Complete the hint: which bins both take data in, which cells they fill."""
        for z, (c, b) in zip(self.both, self.both_at, strict=True):
            m.add_hint(z, bool(plans[c.a].station[b] >= 0 and plans[c.b].station[b] >= 0))
        for y, (c, bins) in zip(self.cells, self.cell_bins, strict=True):
            m.add_hint(
                y, any(plans[c.a].station[b] >= 0 and plans[c.b].station[b] >= 0 for b in bins)
            )


def _share_stations(m: cp_model.CpModel, models: list[_Model]) -> None:
    """Spacecraft planned together link with one optical station at once at most as many
    as it has terminals."""
    if len(models) < 2:
        return
    p = models[0].p
    for s in range(len(p.stations)):
        cap = p.terminals_at(s)
        for b in range(p.n_bins):
            users = [mod.station_use[s][b] for mod in models if mod.station_lits[s][b]]
            if len(users) > cap:
                m.add(sum(users) <= cap)


def solve(
    problems: PlanProblem | Sequence[PlanProblem],
    couplings: Sequence[Coupling] = (),
    time_limit_s: float | None = None,
    hints: Sequence[Decisions] | None = None,
    fixed: int = 0,
) -> PlanResult:
    """Plan the horizon of one spacecraft or several (coupled by space-space baselines).

    ``hints``: a feasible plan per spacecraft (e.g. the greedy ones) to start from, so the
    result is never worse than it even when the time limit stops the search.
    ``fixed``: the first ``fixed`` bins keep the hints' decisions (a repair); the hints need
    not then be feasible after them, and are trusted only if they are.
    """
    problems = [problems] if isinstance(problems, PlanProblem) else list(problems)
    first = problems[0]
    if any(p.n_bins != first.n_bins or p.resolution_s != first.resolution_s for p in problems):
        raise ValueError("spacecraft planned together need the same bins")
    settings = first.settings
    limit = time_limit_s if time_limit_s is not None else settings.time_limit_s
    t0 = time.perf_counter()
    m = cp_model.CpModel()
    models = [_Model(p, model=m, pinned=fixed) for p in problems]
    for mod in models:
        mod.build()
    pairs = _Couplings(m, models, couplings)
    _share_stations(m, models)
    cells_phase = settings.counts_cells
    # The tie-break may stop short of a proof; the main objective never does.
    gap = settings.tie_break_gap if cells_phase else 0.0
    objectives: list[tuple[str, Any]] = []
    cap = 0  # hundredths of a weighted cell
    every = 0  # every cell a legal scan reaches, at its best weight
    floor: int | None = None  # the cells the second phase keeps
    window_caps: _WindowCaps | None = None
    if cells_phase:
        ground = []
        window_caps = _WindowCaps(models, pairs)
        for i, (mod, p) in enumerate(zip(models, problems, strict=True)):
            weighted = mod.cell_terms()
            terms = [w * y for w, y in weighted]
            # A valid bound the relaxation can miss, tightened until it meets the hint.
            reach = None
            if hints is not None:
                reach = round(evaluate([p], [hints[i]])[0] * WEIGHT_SCALE)
            legal = mod.legal
            window_caps.add(weighted)
            every_p = reachable_cells(p, legal)
            cap_p = cell_upper_bound(p, reach, legal, every_p)
            every += every_p
            if terms:
                m.add(sum(terms) <= cap_p)
            ground += terms
            cap += cap_p
        cap += SPACE_SPACE_WEIGHT * len(pairs.cells)
        cells = sum(ground) + sum(SPACE_SPACE_WEIGHT * y for y in pairs.cells)
        label = "filled (u,v) pixels" if settings.objective == "filling" else "long-baseline cells"
        objectives.append((f"{label} (weighted)", cells))
    time_expr = sum(mod.time_expr() for mod in models) + sum(
        SPACE_SPACE_WEIGHT * z for z in pairs.both
    )
    tidy = sum(mod.tidy_expr() for mod in models)
    scale = tidy_scale(problems)
    objectives.append(
        (
            f"weighted data bins x {scale} + tie-break",
            scale * time_expr + tidy,
        )
    )
    hint_ok = hints is not None and all(
        power_ok(p, h) and source_rules_ok(p, h) for p, h in zip(problems, hints, strict=True)
    )
    if hints is not None:
        for mod, h in zip(models, hints, strict=True):
            _hint(mod, h)
        pairs.hint(m, hints)
    if fixed > 0:
        if hints is None:
            raise ValueError("fixed bins take their decisions from the hints; give hints")
        # Pinned whatever the hint is worth: those bins have been flown.
        pinned = _pin(m, models, hint_values(m), fixed, settings)
        hint_ok = hint_ok and pinned
    elif hint_ok:
        # Greedy's rules are not the model's: a hint no CP-SAT run accepts is only a start.
        hint_ok = _hint_feasible(m, models, settings)
    hint_cells = None
    if cells_phase and hints is not None:
        hint_cells = round(evaluate(problems, hints, couplings)[0] * WEIGHT_SCALE)
    # Longer than a day, one search over the horizon makes slow progress (and its wall-clock
    # cap would bind): each phase re-optimises day-long windows in turn instead.
    windows = hint_ok and _longer_than_a_day(first)
    window_values = hint_values(m) if windows else {}
    structure: _Structure | None = None  # read once, at the first window search

    phases: list[dict[str, Any]] = []
    best: list[Decisions] | None = None
    wall_stop = False
    fill: dict[str, Any] = {}
    filled: list[Decisions] | None = None  # the next phase's start, when the fill made it
    known_bound: int | None = None  # the second phase's bound known without a search
    for k, (label, expr) in enumerate(objectives):
        is_cells = k == 0 and cells_phase
        if is_cells and hint_ok and hint_cells == cap:
            # The hint reaches the reachable-cell bound: it is optimal, and a search would
            # only prove it again.
            assert hints is not None
            phases.append(
                {
                    "objective": label,
                    "status": "OPTIMAL",
                    "value": cap / WEIGHT_SCALE,
                    "bound": cap / WEIGHT_SCALE,
                    "solve_time_s": 0.0,
                    "proof": "the hint reaches the reachable-cell bound",
                }
            )
            m.add(expr >= cap)
            floor = cap
            best = list(hints)
            continue
        edge_search: dict[str, Any] | None = None
        if not is_cells and not couplings and best is not None:
            # Where the start is already within the gap of a bound known without a search
            # (on most days: greedy takes each day's best data bins), none is needed.
            cover = floor is not None and floor >= every + SPACE_SPACE_WEIGHT * len(pairs.cells)
            known = _data_phase_bound(m, models, cover)
            within = known is not None and 0 < known[1] - known[0] <= gap * max(abs(known[1]), 1)
            if known is not None and within and not windows and not fixed:
                # Short of the bound but within the gap, where the whole model is not
                # searched: re-optimise where the bound's runs leave the plan. (Not in a
                # repair, which must be quick: 2 s of the reference day's; nor where the
                # whole model is searched after it anyway: 4 h budget days took 10 % longer.)
                t1 = time.perf_counter()
                edges = _edge_search(
                    m, models, expr, known[0], settings, EDGE_LIMIT_SHARE * limit / 3
                )
                if edges is not None:
                    polished, edge_search = edges
                    edge_search["solve_time_s"] = round(time.perf_counter() - t1, 3)
                    wall_stop |= bool(edge_search.pop("capped"))
                    if polished is not None:
                        m.clear_hints()
                        _write_hint(m, list(polished), list(polished.values()))
                        filled = [_extract(mod, Solution(polished)) for mod in models]
                        known = _data_phase_bound(m, models, cover)
            # Relative to the bound, or absolute under 1 (CP-SAT's convention).
            if known is not None and known[1] - known[0] > gap * max(abs(known[1]), 1):
                known_bound = known[1]  # for a window search to report
                known = None
            if known is not None:
                start_value, data_bound, cover = known
                best = filled if filled is not None else best
                phases.append(
                    {
                        "objective": label,
                        "status": "OPTIMAL" if start_value >= data_bound else "FEASIBLE",
                        "value": float(start_value),
                        "bound": float(data_bound),
                        "solve_time_s": 0.0,
                        "proof": (
                            "each day's best scan runs of weighted data"
                            + (", entering every cell the first phase keeps" if cover else "")
                            + ", and the fewest desaturations and slews the clock and the "
                            "battery allow"
                        ),
                    }
                )
                if edge_search is not None:
                    phases[-1]["solve_time_s"] = edge_search["solve_time_s"]
                    phases[-1]["edge_search"] = edge_search
                if start_value < data_bound:
                    phases[-1]["note"] = (
                        f"stopped within planner.tie_break_gap = {gap:g} of its bound, "
                        + ("with no search" if edge_search is None else "after the edge search")
                    )
                continue
        # The phase's bound known without a search, if any: the cell cap, or the one the
        # skip check computed.
        known_top = cap if is_cells else known_bound
        # Fixed shares of the limit (not what is left), so that a run is reproducible.
        share = limit if len(objectives) == 1 else limit * (1 / 3 if k else 2 / 3)
        if windows:
            t1 = time.perf_counter()
            start = hint_cells if is_cells else None
            work: dict[str, float] = {}
            # The constraints a phase adds after it are copied into every window.
            structure = structure if structure is not None else _Structure(m)
            value, window_values, n, capped = window_search(
                m,
                models,
                window_values,
                expr,
                start,
                share,
                work,
                0.0 if is_cells else gap,
                window_caps if is_cells else None,
                structure=structure,
            )
            wall_stop |= capped
            # One spacecraft's bound from the skip check is the plain one's, tightened.
            top = known_top if known_top is not None else _tie_break_bound(models, pairs)
            phases.append(
                {
                    "objective": label,
                    "status": "OPTIMAL" if value >= top else "FEASIBLE",
                    "value": value / WEIGHT_SCALE if is_cells else value,
                    "bound": top / WEIGHT_SCALE if is_cells else float(top),
                    "solve_time_s": round(time.perf_counter() - t1, 3),
                    "search": f"{n} day windows"
                    + (f", {work['at_bound']:g} at their bound" if work.get("at_bound") else "")
                    + (
                        f", {work['proven']:g} searched to "
                        + ("their optimum" if is_cells or not gap else "within the gap")
                        if work.get("proven")
                        else ""
                    ),
                    "deterministic_time_s": round(work.get("deterministic_time_s", 0.0), 3),
                    "branches": int(work.get("branches", 0)),
                }
            )
            found = Solution(window_values)
            best = [_extract(mod, found) for mod in models]
            if k + 1 < len(objectives):
                m.add(expr >= round(value))
                floor = round(value) if is_cells else floor
                # The next phase's start is this plan: the bound check reads the model's
                # hint, which must describe ``best``, not the plan the windows began from.
                m.clear_hints()
                _write_hint(m, list(window_values), list(window_values.values()))
            continue
        m.maximize(expr)
        solver = _solver(settings, share)
        if any(p.several_sources for p in problems):
            # A source per bin multiplies the attitude chains; presolve's dual reductions
            # shorten them. Four BHEX sources on 2025-03-01: 132 s -> 84 s (two runs each,
            # alternating), 2025-04-01: 165 s -> 102 s, the same plans and bounds. With one
            # source they cost time (3C 279's two-day windows: 67 s -> 129 s).
            solver.parameters.keep_all_feasible_solutions_in_presolve = False
        if not is_cells:
            solver.parameters.relative_gap_limit = gap
        status = solver.status_name(solver.solve(m))
        wall_stop |= _wall_capped(solver, status)
        ok = status in ("OPTIMAL", "FEASIBLE")
        bound = solver.best_objective_bound
        # A bound known without a search holds too (CP-SAT's may stay above it).
        if ok and known_top is not None and solver.objective_value <= known_top:
            bound = min(bound, known_top)
        within = status == "OPTIMAL" and solver.objective_value < bound
        if within:
            # Stopped by the gap limit, not by a proof: say so.
            status = "FEASIBLE"
        elif ok and solver.objective_value >= bound:
            status = "OPTIMAL"
        scale = WEIGHT_SCALE if is_cells else 1
        phases.append(
            {
                "objective": label,
                "status": status,
                "value": solver.objective_value / scale if ok else None,
                "bound": bound / scale if ok else None,
                "solve_time_s": round(solver.wall_time, 3),
                "deterministic_time_s": round(solver.deterministic_time, 3),
                "branches": solver.num_branches,
            }
        )
        if edge_search is not None:
            phases[-1]["edge_search"] = edge_search
        if within:
            phases[-1]["note"] = f"stopped within planner.tie_break_gap = {gap:g} of its bound"
        if k > 0 and fill:
            phases[-1]["start"] = fill
        if not ok:
            if k == 0 and hint_ok and status == "UNKNOWN":
                # No solution within the limit: the hints obey every rule and stand.
                assert hints is not None
                phases[-1]["note"] = "no solution within the limit; the hint is kept"
                best = list(hints)
            elif k > 0 and filled is not None:
                best = filled  # the start the search had (filled or edge-searched)
            break
        best = [_extract(mod, solver) for mod in models]
        if k + 1 < len(objectives):
            # Keep this phase's value and start the next from the complete solution.
            m.add(expr >= round(solver.objective_value))
            floor = round(solver.objective_value) if is_cells else floor
            values = list(solver.response_proto.solution)
            m.clear_hints()
            _write_hint(m, range(len(values)), values)
            nxt = objectives[k + 1][1]
            fill, filled = _fill_hint(
                m, models, pairs, best, nxt, solver.value(nxt), settings, fixed
            )
    elapsed = time.perf_counter() - t0
    for ph in phases:
        # Each phase's own gap, so a tie-break that did not finish shows as such.
        if ph.get("value") is not None and ph.get("bound") is not None:
            # Relative to the bound, or absolute where it is under 1 (CP-SAT's convention).
            ph["gap"] = round(abs(ph["bound"] - ph["value"]) / max(abs(ph["bound"]), 1.0), 9)
    done = len(phases) == len(objectives) and phases[-1]["value"] is not None
    if done and all(ph["status"] == "OPTIMAL" for ph in phases):
        overall = "OPTIMAL"
    elif best is not None:
        overall = "FEASIBLE"
    else:
        overall = phases[-1]["status"]
    plans = best if best is not None else [Decisions.idle(p.n_bins) for p in problems]
    value, figures = evaluate(problems, plans, couplings)
    if hint_ok and hints is not None and best is not None:
        # Never below a feasible hint, whatever stopped the search.
        hint_value, hint_figures = evaluate(problems, hints, couplings)
        if hint_value > value:
            plans, value, figures = list(hints), hint_value, hint_figures
            phases[-1]["note"] = "the search ended below the hint; the hint is kept"
    bound = _bound(phases[0], cap, cells_phase, problems)
    result = PlanResult(
        status=overall,
        objective=value,
        objective_unit=settings.objective_unit,
        bound=max(bound, value) if best is not None else bound,
        solve_time_s=elapsed,
        phases=phases,
        plans=plans,
        pairs=figures,
        explanations=[[] for _ in problems],
        wall_clock_stop=wall_stop,
    )
    for i, (p, d) in enumerate(zip(problems, plans, strict=True)):
        if fixed and not result.feasible:
            # The pins, not the rules, are what fails (and explaining the unpinned day can
            # cost minutes): the caller plans otherwise.
            result.explanations[i] = [f"the first {fixed} bins, pinned, leave no feasible plan"]
        elif not result.feasible or not d.scan.any():
            result.explanations[i] = explain(p)
    return result


def _bound(
    phase: dict[str, Any], cap: int, cells_phase: bool, problems: list[PlanProblem]
) -> float:
    """The main phase's proven bound in the objective's unit."""
    if cells_phase:
        found = phase.get("bound")
        return min(float(found), cap / WEIGHT_SCALE) if found is not None else cap / WEIGHT_SCALE
    if phase.get("bound") is None:
        return float("nan")
    # Weighted bins x scale plus a tie-break of at least -3 per bin; the weighted bins are
    # a whole number of hundredths, so the floor is still a bound. Back to minutes.
    slack = 3 * sum(p.n_bins for p in problems)
    res_min = problems[0].resolution_s / 60
    data = math.floor((float(phase["bound"]) + slack) / tidy_scale(problems) + 1e-9)
    return data / WEIGHT_SCALE * res_min


def _fill_hint(
    m: cp_model.CpModel,
    models: list[_Model],
    pairs: _Couplings,
    plans: list[Decisions],
    expr: Any,
    current: float,
    settings: Any,
    fixed: int = 0,
) -> tuple[dict[str, Any], list[Decisions] | None]:
    """Start the next phase from ``plans`` with every scan filled with the data it can take
    (:func:`fill_data`), when that obeys every rule and scores higher on ``expr``: the
    search alone, starting from a first phase that counted cells only, leaves most of a
    free budget unused on hard days. Checked by CP-SAT with every per-bin decision fixed,
    so a filled plan that breaks a rule (the battery, a shared station) is never used.
    The first ``fixed`` bins (pinned, a repair's) stay as they are: the check fixes every
    decision to the filled plan's, over the pins. Returns what the fill did and the filled
    plans (empty and None when it was not used)."""
    filled = [
        as_pinned(fill_data(mod.p, d), d, fixed) for mod, d in zip(models, plans, strict=True)
    ]
    if all(np.array_equal(f.data, d.data) for f, d in zip(filled, plans, strict=True)):
        return {}, None
    kept = hint_values(m)
    m.clear_hints()
    for mod, plan in zip(models, filled, strict=True):
        _hint(mod, plan)
    pairs.hint(m, filled)
    check, status = _solve_fixed(m, models, settings, expr)
    m.clear_hints()
    if status not in ("OPTIMAL", "FEASIBLE") or check.objective_value <= current:
        _write_hint(m, list(kept), list(kept.values()))
        return {}, None
    solution = list(check.response_proto.solution)
    _write_hint(m, range(len(solution)), solution)
    info = {
        "from": "the first phase's plan with its scans filled",
        "value": check.objective_value,
        "was": current,
        "deterministic_time_s": round(check.deterministic_time, 3),
    }
    return info, filled


def tidy_scale(problems: Sequence[PlanProblem]) -> int:
    """Weight of one unit of weighted data (a hundredth) in phase two: more than the
    tie-break's whole range (-3 to 0 per bin), so the tie-break never trades data away."""
    return 3 * sum(p.n_bins for p in problems) + 1


def cell_upper_bound(
    p: PlanProblem,
    target: int | None = None,
    legal: np.ndarray | None = None,
    every: int | None = None,
) -> int:
    """Sum over cells of the best weight (hundredths) of a telescope that some bin a legal
    scan can take data in gives it (:func:`legal_scan_bins`), or less where the budget and
    the minimum scan bind (:func:`cell_runs_bound`, tightened until it meets ``target``, a
    plan's cells, when given; not needed where that plan reaches the sum already).
    ``legal``: :func:`legal_scan_bins`, and ``every``: that sum, when known."""
    legal = legal_scan_bins(p) if legal is None else legal
    every = reachable_cells(p, legal) if every is None else every
    if target is not None and target >= every:
        return every
    return min(every, cell_runs_bound(p, legal, target))


def reachable_cells(p: PlanProblem, legal: np.ndarray | None = None) -> int:
    """Sum over cells of the best weight (hundredths) of a telescope that some bin a legal
    scan can take data in (``legal``, default :func:`legal_scan_bins`) gives it."""
    legal = legal_scan_bins(p) if legal is None else legal
    state_source = np.asarray(p.state_source)
    best: dict[int, int] = {}
    for k in range(len(p.telescopes)):
        linkable = legal[state_source == np.asarray(p.row_source)[k]].any(axis=0)
        for c in np.unique(p.cell[k][p.long[k] & linkable]).tolist():
            best[c] = max(best.get(c, 0), int(p.weights[k]))
    return sum(best.values())


def _extract(model: _Model, solver: Solution | cp_model.CpSolver) -> Decisions:
    """A spacecraft's decisions in a solution: a solver's after a solve, or a
    :class:`Solution`, read through the proto indices at once (a read variable by variable
    cost a week's window search 0.8 s)."""
    ix = model.decision_index
    if isinstance(solver, Solution):
        x = np.fromiter(map(solver.values.__getitem__, ix.all.tolist()), np.int64, ix.all.size)
    else:
        x = np.asarray(solver.response_proto.solution, np.int64)[ix.all]
    nr, nb = ix.shape
    att = x[: nr * nb].reshape(nr, nb)
    scan, desat, slew = x[nr * nb : (nr + 3) * nb].reshape(3, nb).astype(bool)
    station = np.full(nb, -1, dtype=np.int64)
    taken = x[(nr + 3) * nb :].astype(bool)
    station[ix.link_bin[taken]] = ix.link_station[taken]
    return Decisions(
        roll=np.where(att.any(axis=0), att.argmax(axis=0), -1),
        scan=scan,
        station=station,
        desat=desat,
        slew=slew,
    )


@dataclass(frozen=True)
class _DecisionIndex:
    """Proto indices of a spacecraft's decisions (``all``): attitude by roll state and bin
    (``shape``); then pointing, desaturation and slew per bin; then the links, with their
    station and bin."""

    shape: tuple[int, int]
    all: np.ndarray
    link_station: np.ndarray
    link_bin: np.ndarray


class _HintWriter:
    """A hint gathered in order and written to the model's proto at once: ``add_hint`` one
    literal at a time costs several microseconds each, and a day's hint has tens of
    thousands. The proto is the same as with ``add_hint``."""

    def __init__(self) -> None:
        self.vars: list[int] = []
        self.values: list[int] = []

    def add(self, v: Any, x: Any) -> None:
        i = v.index
        if i >= 0:
            self.vars.append(i)
            self.values.append(int(x))
        else:  # a negated literal, as add_hint writes it
            self.vars.append(-i - 1)
            self.values.append(int(not x))

    def many(self, vs: Sequence[Any], xs: Sequence[Any]) -> None:
        for v, x in zip(vs, xs, strict=True):
            self.add(v, x)

    def write(self, m: cp_model.CpModel) -> None:
        _write_hint(m, self.vars, self.values)


def _hint(model: _Model, plan: Decisions) -> None:
    p, m = model.p, model.m
    nb, nr = p.n_bins, len(p.roll_states)
    out = _HintWriter()
    roll = plan.roll.tolist()
    scan = np.asarray(plan.scan, bool).tolist()
    station = plan.station.tolist()
    slew = np.asarray(plan.slew, bool).tolist()
    desat = np.asarray(plan.desat, bool).tolist()
    for r in range(nr):
        att_r, scan_r = model.att[r], model.scan[r]
        for b in range(nb):
            out.add(att_r[b], roll[b] == r)
            out.add(scan_r[b], scan[b] and roll[b] == r)
    for b in range(nb):
        out.add(model.slew[b], slew[b])
        out.add(model.desat[b], desat[b])
    for (r, s, b), v in model.link.items():
        out.add(v, station[b] == s and roll[b] == r)
    taken = p.taken(plan)
    best: dict[int, int] = {}
    for k in range(len(p.telescopes)):
        for c in np.unique(p.cell[k][p.long[k] & taken[k]]).tolist():
            if c not in best or p.weights[k] > p.weights[best[c]]:
                best[c] = k
    for (c, k), y in model.cells.items():
        out.add(y, best.get(c) == k)
    desat_first: set[int] = set()
    # Timed slews: one slew per run of slew bins (length 0 below).
    slew_length = p.slew_bins if p.uniform_slews else 0
    for flags, starts, length in (
        (slew, model.slew_starts, slew_length),
        (desat, model.desat_starts, p.desat_bins),
    ):
        first = set()
        b = 0
        while b < nb:
            if flags[b]:
                first.add(b)
                b += length if length else 1
                while not length and b < nb and flags[b]:
                    b += 1
            else:
                b += 1
        for b, v in enumerate(starts):
            out.add(v, b in first)
        desat_first = first
    # Counters and the battery, so that the hint is complete and accepted at once.
    for b in range(nb):
        out.add(model.on[b], scan[b])
        out.add(model.scan_starts[b], scan[b] and (b == 0 or not scan[b - 1]))
    for b, v in model.gap_bins.items():
        out.add(v, scan[b] and station[b] < 0)
    if model.rest:
        rest = np.asarray(rest_mask(p, plan.data), bool).tolist()
        out.many(model.rest, rest[: len(model.rest)])
        for b, v in model.cal.items():
            out.add(v, rest[b] and scan[b] and station[b] < 0)
    scanned_before = np.concatenate(([0], np.cumsum(plan.scan, dtype=np.int64))).tolist()
    for b, v in enumerate(model.scan_count):
        out.add(v, scanned_before[b])
    charge = [r >= 0 and p.is_charge(r) for r in roll]
    if p.charge_home:
        for b, v in enumerate(model.charging):
            out.add(v, charge[b])
    since_slew = True
    for b in range(nb):
        reset = bool(scan[b] or charge[b] or p.blocked[b]) or b == model.pinned > 0
        since_slew = not slew[b] and (reset or since_slew)
        out.add(model.scanned[b], since_slew)
    roll_source = np.asarray(p.state_source)[np.maximum(plan.roll, 0)]
    for role, counts in model.role_counts:
        roles = np.array([p.role(int(x)) == role for x in roll_source])
        prefix = np.concatenate(([0], np.cumsum(plan.scan & roles))).tolist()
        for b, v in enumerate(counts):
            out.add(v, prefix[b])
    if model.last:
        held = p.initial_state()
        run = 0
        for b in range(nb):
            held = roll[b] if roll[b] >= 0 else held
            run = run + 1 if slew[b] else 0
            out.add(model.slew_run[b], run)
            for r in range(nr):
                out.add(model.last[r][b], held == r)
    total = 0
    for b, v in enumerate(model.desat_count):
        out.add(v, total)
        total += b in desat_first
    if model.soc is not None:
        e = p.energy
        assert e is not None
        soc = e.simulate(plan.roll, plan.scan, plan.station >= 0, plan.slew, plan.desat)
        out.many(model.soc, soc.tolist())
    out.write(m)


class Solution:
    """A solution by proto index, read like a solver (``value(var)``)."""

    def __init__(self, values: Mapping[int, int]) -> None:
        self.values = values

    def value(self, v: Any) -> int:
        return self.values[v.index]


def _bin_variables(mod: _Model) -> list[list[int]]:
    """Proto indices of a spacecraft's decisions, per bin."""
    nb = mod.p.n_bins
    out: list[list[int]] = [[] for _ in range(nb)]
    for b in range(nb):
        out[b] += [row[b].index for row in (*mod.att, *mod.scan)]
        out[b] += [
            v[b].index
            for v in (
                mod.slew,
                mod.desat,
                mod.on,
                mod.slew_starts,
                mod.desat_starts,
                mod.scan_starts,
                mod.scanned,
            )
        ]
        if b in mod.gap_bins:
            out[b].append(mod.gap_bins[b].index)
        if b in mod.cal:
            out[b].append(mod.cal[b].index)
        if mod.rest:
            out[b].append(mod.rest[b].index)
        if mod.last:
            out[b] += [row[b].index for row in mod.last] + [mod.slew_run[b].index]
        if mod.p.charge_home:
            out[b].append(mod.charging[b].index)
    for (_, _, b), v in mod.link.items():
        out[b].append(v.index)
    return out


def _fix_bins(
    m: cp_model.CpModel,
    per_bin: list[list[list[int]]],
    values: Mapping[int, int],
    bins: Sequence[int],
) -> None:
    """Fix each decision of ``bins`` (proto indices per bin, per spacecraft) to ``values``,
    in the proto's domains."""
    _fix(m, values, [i for by_bin in per_bin for b in bins for i in by_bin[b]])


def _fix_charge(m: cp_model.CpModel, models: list[_Model], values: Mapping[int, int]) -> None:
    """Fix the battery's charge to ``values`` (a hint's: the most its decisions allow, so
    with every decision fixed as well the model is feasible exactly when it is); left free,
    presolve walks its chain of bounds one link per loop (1 s of a seven-day plan)."""
    _fix(m, values, [v.index for mod in models if mod.soc is not None for v in mod.soc])


def _fix(m: cp_model.CpModel, values: Mapping[int, int], indices: Iterable[int]) -> None:
    """Fix each variable of ``indices`` (proto indices) to ``values``, in the proto."""
    variables = m.proto.variables
    for i in indices:
        domain = variables[i].domain
        domain[0] = domain[1] = values[i]


_BOOLEAN_KINDS = ("bool_or", "bool_and", "at_most_one", "exactly_one")


def _variable(refs: np.ndarray) -> np.ndarray:
    """The variable of each proto reference (a negated literal ``-i - 1`` is variable i)."""
    return np.where(refs < 0, -refs - 1, refs)


class _Structure:
    """Each constraint's variables and linear coefficients (0 for literals), read once
    from a model's proto: the first ``n`` constraints, as flat arrays cut by ``ptr``."""

    def __init__(self, m: cp_model.CpModel) -> None:
        var: list[int] = []
        coef: list[int] = []
        ptr = [0]
        # Read through protobuf's own runtime, from the model's bytes: a third of the time
        # of the model's Python accessors (THEZA week: 2.2 s).
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "model.pb"
            m.export_to_file(str(path))
            proto = cp_model_pb2.CpModelProto.FromString(path.read_bytes())
        for ct in proto.constraints:
            lits = list(ct.enforcement_literal)
            kind = ct.WhichOneof("constraint")
            if kind == "linear":
                var += lits
                var += ct.linear.vars
                coef += [0] * len(lits)
                coef += ct.linear.coeffs
            elif kind in _BOOLEAN_KINDS:
                literals = getattr(ct, kind).literals
                var += lits
                var += literals
                coef += [0] * (len(lits) + len(literals))
            else:
                raise ValueError("a window keeps only linear and Boolean constraints")
            ptr.append(len(var))
        self.n = len(ptr) - 1
        self.var = _variable(np.asarray(var, np.int64))
        self.coef = np.asarray(coef, np.int64)
        self.ptr = np.asarray(ptr, np.int64)
        self.row = np.repeat(np.arange(self.n), np.diff(self.ptr))

    @staticmethod
    def refs(ct: Any) -> list[int]:
        """The references of one constraint of a model (a negated literal ``-i - 1``)."""
        lits = list(ct.enforcement_literal)
        if ct.has_linear():
            return lits + list(ct.linear.vars)
        kind = next((k for k in _BOOLEAN_KINDS if getattr(ct, f"has_{k}")()), None)
        if kind is None:
            raise ValueError("a window keeps only linear and Boolean constraints")
        return lits + list(getattr(ct, kind).literals)

    def per_constraint(self, x: np.ndarray) -> np.ndarray:
        """Sum of ``x`` (one value per entry) over each constraint."""
        total = np.concatenate(([0], np.cumsum(x)))
        return total[self.ptr[1:]] - total[self.ptr[:-1]]


def _window_model(
    m: cp_model.CpModel,
    structure: _Structure,
    models: list[_Model],
    per_bin: list[list[list[int]]],
    values: dict[int, int],
    inside: range,
    limits: Sequence[tuple[list[tuple[int, Any]], int]] = (),
    template: cp_model.CpModel | None = None,
) -> _Window:
    """The model of one day window, the plan ``values`` (by proto index, complete and
    feasible) kept outside it, with only what the window can change: each decision
    outside fixed; each prefix count before the window fixed and after it following the
    one at its end (``count[j] = count[end] + old difference``, substituted); the battery's
    charge the most the plan allows at every boundary (set in ``values``, which the
    window's hint then holds), fixed outside the window, its updates from the window's
    end on left out for the least end charge from which the plan after it holds the floor
    (the charge is monotone in where it starts, so this is exact, and no chain of charge
    states after the window is left to presolve), or no charge state at all where no
    decision inside can break the battery (:func:`_battery_holds`); and every constraint
    the fixed and following values satisfy whatever the window holds, left out;
    ``limits``: (terms, cap) constraints added; ``template``: :func:`_window_template` of
    ``m`` (built if None). A variable the model holds nowhere stays fixed at 0 and out of
    the hint (in a day window of a week, most of them): :meth:`_Window.read` keeps its
    value."""
    lo, hi = inside.start, inside.stop
    nb = models[0].p.n_bins
    fixed: list[int] = []
    follows: dict[int, tuple[int, int]] = {}
    settled: list[int] = []  # constraints the least end charge stands for
    least: dict[int, int] = {}
    for mod, by_bin in zip(models, per_bin, strict=True):
        fixed += [i for b in range(nb) if not lo <= b < hi for i in by_bin[b]]
        for count in mod.prefix_counts():
            idx = [v.index for v in count]
            fixed += idx[: lo + 1]
            end = idx[hi]
            for j in idx[hi + 1 :]:
                follows[j] = (end, values[j] - values[end])
        if mod.soc is not None:
            e = mod.p.energy
            assert e is not None
            nets = _set_charge(mod, values)
            need = e.least_start(nets[hi:]) if hi < nb else 0
            if _battery_holds(mod, values[mod.soc[lo].index], inside, need):
                # No decision inside can break it: no charge state is left to presolve.
                fixed += [v.index for v in mod.soc]
                settled += [i for row in mod.soc_steps for i in row]
                continue
            fixed += [v.index for v in mod.soc[: lo + 1] + mod.soc[hi + 1 :]]
            settled += [i for row in mod.soc_steps[hi:] for i in row]
            if hi < nb:
                least[mod.soc[hi].index] = need
    # Free: 0, fixed: 1, following: 2. A count in the objective stays free.
    status = np.zeros(len(m.proto.variables), np.int8)
    status[fixed] = 1
    for j in set(m.proto.objective.vars) & follows.keys():
        del follows[j]
    status[list(follows)] = 2
    st = status[structure.var]
    free = structure.per_constraint(st == 0) > 0
    follow = structure.per_constraint(st == 2) > 0
    # A difference of counts following one end is what it was; a sum is not.
    ends = sorted({end for end, _ in follows.values()})
    series = np.full(len(status), -1, np.int64)
    series[list(follows)] = np.searchsorted(ends, [end for end, _ in follows.values()])
    on = st == 2
    net_by = np.zeros(structure.n * max(len(ends), 1), np.int64)
    np.add.at(net_by, structure.row[on] * len(ends) + series[structure.var[on]], structure.coef[on])
    net = (net_by.reshape(structure.n, -1) != 0).any(axis=1)
    keep_rows = free | net
    keep_rows[settled] = False
    keep = np.flatnonzero(keep_rows).tolist()
    sub = (template if template is not None else _window_template(m)).clone()
    sub.proto.objective.copy_from(m.proto.objective)
    source, out = m.proto.constraints, sub.proto.constraints
    for i in keep:
        ct = out.add()
        ct.copy_from(source[i])
        if follow[i]:
            _substitute(ct.linear, follows)
    held = [structure.var[keep_rows[structure.row]], list(m.proto.objective.vars)]
    for i in range(structure.n, len(source)):
        ct = out.add()
        ct.copy_from(source[i])
        if ct.has_linear():
            _substitute(ct.linear, follows)
        held.append(_Structure.refs(ct))
    for terms, cap in limits:
        _add_at_most(sub, terms, cap)
        held.append([y.index for _, y in terms])
    used = np.zeros(len(status), bool)
    used[_variable(np.concatenate([np.asarray(h, np.int64) for h in held]))] = True
    free_vars = np.flatnonzero(status == 0).tolist()
    _fix(sub, values, np.flatnonzero(used & (status == 1)).tolist())
    variables, domains = sub.proto.variables, m.proto.variables
    for i in free_vars:
        variables[i].copy_from(domains[i])
    for i, x in least.items():
        domain = variables[i].domain
        domain[0] = max(domain[0], x)
    # The following counts are substituted out, held at the template's 0 (their rows, read
    # before that, mark them used): hinted so, the hint stays complete.
    hinted = np.flatnonzero(used | (status == 0)).tolist()
    _write_hint(sub, hinted, [0 if status[i] == 2 else values[i] for i in hinted])
    return _Window(sub, follows, np.flatnonzero(status != 1))


def _battery_holds(mod: _Model, level: int, inside: range, need: int) -> bool:
    """Whether the battery keeps its floor in the bins ``inside``, from the charge
    ``level`` at their start, and ends at ``need`` or more, whatever the bins decide. The
    charge is nondecreasing in each bin's net supply, and a bin's least is its lowest
    generation (one attitude or a slew holds it) less the bus and the largest of what it
    can add at once: observing with one link, a slew or a desaturation (a link needs a
    scan, a bin holds one link, and pointing, slewing and desaturating exclude each
    other)."""
    e = mod.p.energy
    assert e is not None
    bins = np.arange(inside.start, inside.stop)
    links = np.array([bool(mod.data_lits[b]) for b in bins.tolist()], np.int64)
    extra = np.maximum(e.observing + e.link * links, max(e.slew, e.desat))
    worst = e.gen[:, bins].min(axis=0) - e.bus - extra
    path = e.charge_from(level, worst.tolist())
    return min(path[1:], default=level) >= e.floor and path[-1] >= need


def _window_template(m: cp_model.CpModel) -> cp_model.CpModel:
    """``m``'s variables, each fixed at 0, and nothing else: what a window's model starts
    from, so that the variables it holds nowhere are ones presolve drops at once."""
    t = m.clone()
    t.proto.constraints.clear()
    t.proto.clear_objective()
    t.clear_hints()
    variables = t.proto.variables
    for i in range(len(variables)):
        domain = variables[i].domain
        if len(domain) != 2:
            raise ValueError("a window needs each variable's domain as one interval")
        domain[0] = domain[1] = 0
    return t


class _Window:
    """A day window's model, the counts following the one at its end (index: (count at
    the window's end, difference)) and the variables its solution sets."""

    def __init__(
        self, model: cp_model.CpModel, follows: dict[int, tuple[int, int]], free: np.ndarray
    ) -> None:
        self.model, self.follows, self.free = model, follows, free

    def read(
        self, values: Mapping[int, int], solution: Sequence[int], models: list[_Model]
    ) -> dict[int, int]:
        """The plan ``values`` with the window's ``solution`` (by proto index) in it."""
        out = dict(values)
        got = list(solution)
        for i in self.free.tolist():
            out[i] = got[i]
        _follow(out, self.follows, models)
        return out


def _substitute(lin: Any, follows: Mapping[int, tuple[int, int]]) -> None:
    """Write each following count of a linear constraint as the count it follows plus
    its difference."""
    terms: dict[int, int] = {}
    shift = 0
    for v, a in zip(list(lin.vars), list(lin.coeffs), strict=True):
        if v in follows:
            v, d = follows[v]
            shift += a * d
        terms[v] = terms.get(v, 0) + a
    terms = {v: a for v, a in terms.items() if a}
    domain = [x if abs(x) >= 2**62 else x - shift for x in list(lin.domain)]
    lin.vars.clear()
    lin.vars.extend(list(terms))
    lin.coeffs.clear()
    lin.coeffs.extend(list(terms.values()))
    lin.domain.clear()
    lin.domain.extend(domain)


def _follow(
    values: dict[int, int], follows: Mapping[int, tuple[int, int]], models: list[_Model]
) -> None:
    """Set the following counts of a window's solution from the counts they follow, and
    the battery's charge from its decisions."""
    for j, (end, d) in follows.items():
        values[j] = values[end] + d
    for mod in models:
        if mod.soc is not None:
            _set_charge(mod, values)


def _set_charge(mod: _Model, values: dict[int, int]) -> list[int]:
    """Set the battery's charge in the plan ``values`` (by proto index) to the most its
    decisions allow; return each bin's net supply."""
    e = mod.p.energy
    assert e is not None and mod.soc is not None
    plan = _extract(mod, Solution(values))
    nets = e.net(plan.roll, plan.scan, plan.station >= 0, plan.slew, plan.desat)
    for v, x in zip(mod.soc, e.charge_from(e.soc0, nets), strict=True):
        values[v.index] = x
    return nets


def _pin(
    m: cp_model.CpModel, models: list[_Model], values: dict[int, int], fixed: int, settings: Any
) -> bool:
    """Fix every decision of the first ``fixed`` bins to ``values`` (a complete hint by
    proto index); return whether the hint is feasible as a whole, which a model with every
    bin pinned shows in presolve, so that a repaired hint is trusted only when it holds."""
    per_bin = [_bin_variables(mod) for mod in models]
    n_bins = len(per_bin[0])
    # The prefix first, then a copy with the rest fixed too: each bin is fixed once.
    _fix_bins(m, per_bin, values, range(min(fixed, n_bins)))
    check = m.clone()
    _fix_bins(check, per_bin, values, range(min(fixed, n_bins), n_bins))
    _fix_charge(check, models, values)
    status = _solver(settings, 1.0).solve(check)
    return status in (cp_model.OPTIMAL, cp_model.FEASIBLE)


class _WindowCaps:
    """Per window of a window search, bounds on the weighted cells (hundredths) of each
    spacecraft (:func:`window_cell_bound`) and of the space-space pairs, given the plan
    outside the window, with the model terms they bound."""

    def __init__(self, models: list[_Model], pairs: _Couplings) -> None:
        self.models = models
        self.pairs = pairs
        self.terms: list[list[tuple[int, Any]]] = []

    def add(self, terms: list[tuple[int, Any]]) -> None:
        """The next spacecraft's (weight, literal) cell terms."""
        self.terms.append(terms)

    def limits(
        self, values: Mapping[int, int], inside: np.ndarray
    ) -> list[tuple[list[tuple[int, Any]], int]]:
        """(terms, cap) per spacecraft, then one for the space-space cells (if any), in
        hundredths, for the plan ``values`` (by proto index) changed only ``inside``."""
        found = Solution(values)
        plans = [_extract(mod, found) for mod in self.models]
        out = [
            (terms, window_cell_bound(mod.p, plan, mod.legal, inside))
            for mod, plan, terms in zip(self.models, plans, self.terms, strict=True)
        ]
        if self.pairs.cells:
            # A space-space cell counts where both took data outside, or where both may
            # take data legally in the window.
            n = 0
            legal = [mod.legal.any(axis=0) & inside for mod in self.models]
            for c, bins in self.pairs.cell_bins:
                a, b = plans[c.a].station, plans[c.b].station
                n += any(
                    (legal[c.a][k] and legal[c.b][k]) or (a[k] >= 0 and b[k] >= 0 and not inside[k])
                    for k in bins
                )
            terms = [(SPACE_SPACE_WEIGHT, y) for y in self.pairs.cells]
            out.append((terms, SPACE_SPACE_WEIGHT * n))
        return out


def _add_at_most(m: cp_model.CpModel, terms: list[tuple[int, Any]], cap: int) -> None:
    """``sum(w * y) <= cap`` on the literals' proto indices, for a copy of the model that
    built them."""
    if not terms:
        return
    ct = m.proto.constraints.add().linear
    for w, y in terms:
        ct.vars.append(y.index)
        ct.coeffs.append(int(w))
    ct.domain.extend([-(2**62), int(cap)])


def window_starts(n_bins: int, day: int) -> list[int]:
    """First bins of day-long windows every half day, the last one ending the horizon."""
    last = max(n_bins - day, 0)
    starts = list(range(0, last + 1, max(day // 2, 1)))
    if starts[-1] != last:
        starts.append(last)
    return starts


def window_search(
    m: cp_model.CpModel,
    models: list[_Model],
    values: dict[int, int],
    expr: Any,
    value: float | None,
    limit_s: float,
    work: dict[str, float] | None = None,
    gap: float = 0.0,
    caps: _WindowCaps | None = None,
    *,
    structure: _Structure,
) -> tuple[float, dict[int, int], int, bool]:
    """Maximise ``expr`` one day at a time, every decision outside the day fixed, from a
    plan (``values`` by proto index, every decision included): a time-window neighbourhood
    search. Windows a day long start every half day (the last one at the end), each with an
    equal share of ``limit_s`` (deterministic). A window's plan is kept when it improves on
    ``value`` (any feasible plan when None). Returns the objective, the plan, the number of
    windows and whether a wall-clock cap stopped any of them; ``work`` (if given) gathers
    their deterministic time, branches and windows proven. ``gap``: a window stops once
    proven within this share of its own bound. ``caps`` (the cells phase): each window's
    own bound on the cells of each spacecraft and of the space-space pairs, given the plan
    outside it, added to the window's model; a window whose plan already reaches it is not
    searched. ``structure``: the model's constraints (:class:`_Structure`), for each
    window's own model (:func:`_window_model`)."""
    p = models[0].p
    day = max(1, round(86400.0 / p.resolution_s))
    starts = window_starts(p.n_bins, day)
    per_bin = [_bin_variables(mod) for mod in models]
    m.maximize(expr)
    template = _window_template(m)
    capped = False
    for lo in starts:
        limits = []
        if caps is not None:
            inside = np.zeros(p.n_bins, bool)
            inside[lo : lo + day] = True
            limits = caps.limits(values, inside)
            if value is not None and value >= sum(cap for _, cap in limits):
                if work is not None:
                    work["at_bound"] = work.get("at_bound", 0) + 1
                continue
        window_bins = range(lo, min(lo + day, p.n_bins))
        win = _window_model(m, structure, models, per_bin, values, window_bins, limits, template)
        sub = win.model
        window = _window_solver(p.settings, limit_s / len(starts), gap, len(models) > 1)
        st = window.status_name(window.solve(sub))
        capped |= _wall_capped(window, st)
        if work is not None:
            # What the windows cost, in figures that do not depend on the machine's load.
            work["deterministic_time_s"] = (
                work.get("deterministic_time_s", 0.0) + window.deterministic_time
            )
            work["branches"] = work.get("branches", 0) + window.num_branches
            work["proven"] = work.get("proven", 0) + (st == "OPTIMAL")
        if st in ("OPTIMAL", "FEASIBLE") and (value is None or window.objective_value > value):
            values = win.read(values, window.response_proto.solution, models)
            value = window.objective_value
    return (value if value is not None else 0.0), values, len(starts), capped


def _window_solver(settings: Any, limit_s: float, gap: float, joint: bool) -> cp_model.CpSolver:
    """The solver of one day window: its share of the limit, stopping within ``gap``;
    ``joint``: several spacecraft."""
    window = _solver(settings, limit_s, wall_factor=WINDOW_WALL_FACTOR)
    window.parameters.relative_gap_limit = gap
    if joint:
        # Where spacecraft compete for terminals, a cell's "some bin takes data" clause is
        # what bounds it, and only the full relaxation holds clauses; presolve's dual
        # reductions (with the rest of the horizon fixed) then leave a window its proof in
        # a few hundred branches. THEZA week: 957 -> 1013 cells, every searched window of
        # both phases proven. One spacecraft's windows gain nothing from either and lose
        # wall time to the presolve.
        window.parameters.linearization_level = 2
        window.parameters.keep_all_feasible_solutions_in_presolve = False
    return window


def _longer_than_a_day(p: PlanProblem) -> bool:
    return p.n_bins * p.resolution_s > 86400.0 + 1e-6


def _write_hint(m: cp_model.CpModel, indices: Iterable[int], values: Iterable[int]) -> None:
    """Append hint values by proto index, as ``add_hint`` on each variable would, at once."""
    hint = m.proto.solution_hint
    hint.vars.extend(list(indices))
    hint.values.extend([int(x) for x in values])


def _solve_fixed(
    m: cp_model.CpModel, models: list[_Model], settings: Any, expr: Any = None
) -> tuple[cp_model.CpSolver, str]:
    """A copy of the model with every per-bin decision fixed to its hint, solved (on
    ``expr`` when given): whether the hint satisfies the model, and what it scores."""
    sub = m.clone()
    bins = range(models[0].p.n_bins)
    hint = hint_values(m)
    _fix_bins(sub, [_bin_variables(mod) for mod in models], hint, bins)
    _fix_charge(sub, models, hint)
    if expr is not None:
        sub.maximize(expr)
    check = _solver(settings, 1.0)
    return check, check.status_name(check.solve(sub))


def _hint_feasible(m: cp_model.CpModel, models: list[_Model], settings: Any) -> bool:
    """Whether the model's hint, every per-bin decision fixed to it, satisfies the model."""
    return _solve_fixed(m, models, settings)[1] in ("OPTIMAL", "FEASIBLE")


#: bins beyond the longest slew that the edge search frees on either side of a stretch
#: where plan and bound differ (2, against the minimum scan: the same proofs on 12 season
#: days, 0.30 s a day rather than 0.46 s)
EDGE_MARGIN_BINS = 2
#: the most time the edge search frees; more is no neighbourhood (Sgr A* on 2025-03-20, its
#: 13 slews and charge turns: 15.5 h, 14 s unproven; the days it proves free 1.3 to 4.3 h)
EDGE_MAX_HOURS = 6.0
#: the edge search's deterministic limit, as a share of the second phase's (spent before
#: it and beside it: a phase still short of its gap afterwards searches its whole share)
EDGE_LIMIT_SHARE = 0.25


def _edge_search(
    m: cp_model.CpModel, models: list[_Model], expr: Any, start: int, settings: Any, limit_s: float
) -> tuple[dict[int, int] | None, dict[str, Any]] | None:
    """The second phase re-optimised where the model's hint (a plan worth ``start``) and
    the best runs of weighted data (:meth:`_Model.data_bound`) do not scan alike, every
    other bin's decisions fixed: each such stretch widened by the longest slew and
    :data:`EDGE_MARGIN_BINS` (a scan's edge moves with the slew before it), all in one model,
    so that a bin of the day's budget may move from one scan to another. Where they scan
    alike (only the tie-break falls short), the stretches are the plan's desaturations,
    widened by a desaturation more, so that the slews next to them move too (Sgr A* on
    2025-03-26: the slew before the 12:25 scan earlier, one desaturation rather than two;
    every slew as well freed 259 bins rather than 114, and on 90 deg gimbal days 3 s of
    search for no proof). On the days whose greedy
    start stops short of the bound, the search that the whole model's tree search did not
    finish in its share (2025-03-14: one bin of data, the slew before a scan a minute
    early). Returns the plan found (by proto index; None if no better one) and the search's
    figures; None where nothing differs, where that is more than :data:`EDGE_MAX_HOURS`, or
    where the hint is not complete."""
    values = hint_values(m)
    free = np.zeros(models[0].p.n_bins, bool)
    for mod in models:
        p = mod.p
        try:
            plan = _extract(mod, Solution(values))
        except KeyError:
            return None
        assert p.slew_matrix is not None  # filled in by __post_init__
        pad = int(np.max(p.slew_matrix, initial=0)) + EDGE_MARGIN_BINS
        differ = plan.scan != mod.data_run_bins.any(axis=0)
        if not differ.any():
            differ = plan.desat.copy()
            pad += p.desat_bins
        for a, b in runs(differ):
            free[max(0, a - pad) : b + pad] = True
    if not free.any() or free.sum() * models[0].p.resolution_s > EDGE_MAX_HOURS * 3600.0:
        return None
    # The charge the most the decisions allow (a phase's solution may hold less), so that
    # the charge before the first free bin, which fixed decisions settle, is fixed there.
    for mod in models:
        if mod.soc is not None:
            _set_charge(mod, values)
    sub = m.clone()
    sub.maximize(expr)
    sub.clear_hints()
    _write_hint(sub, list(values), list(values.values()))
    _fix_bins(sub, [_bin_variables(mod) for mod in models], values, np.flatnonzero(~free).tolist())
    first = int(np.argmax(free))
    before = [v.index for mod in models if mod.soc is not None for v in mod.soc[: first + 1]]
    _fix(sub, values, before)
    solver = _window_solver(settings, limit_s, 0.0, False)
    status = solver.status_name(solver.solve(sub))
    work: dict[str, Any] = {
        "bins": int(free.sum()),
        "status": status,
        "deterministic_time_s": round(solver.deterministic_time, 3),
        "branches": solver.num_branches,
        "capped": _wall_capped(solver, status),
    }
    if status in ("OPTIMAL", "FEASIBLE") and solver.objective_value > start:
        work["value"] = solver.objective_value
        return dict(enumerate(solver.response_proto.solution)), work
    return None, work


def _data_phase_bound(
    m: cp_model.CpModel, models: list[_Model], cover: bool = False
) -> tuple[int, int, bool] | None:
    """The model's hint's value on the second phase and a bound of that phase's optimum
    (a plan at least as good as the hint): weighted data at most each day's best runs
    (:meth:`_Model.data_bound`); the tie-break at most minus the fewest desaturations the
    clock allows (:meth:`_Model.fewest_desats`) and, where the hint's data reaches its
    bound (so a better plan's does too, and scans every bin that any plan reaching it
    scans, :func:`forced_scan_bins`), off those bins, with the fewest slews between their
    attitudes (:meth:`_Model.fewest_slews`); one slew less where the battery forces one
    (:func:`_slew_needed`, checked only where that closes the gap). ``cover``: the first
    phase keeps every cell a legal scan reaches, so the data is also at most what the runs
    take while entering each of them (:func:`covered_data_bound`); the third value says
    whether that bound was needed.
    None when the hint is not complete (or above the bound)."""
    values = hint_values(m)
    scale = tidy_scale([mod.p for mod in models])

    def total(terms: list[tuple[int, Any]]) -> int:
        out = 0
        for c, v in terms:
            i = v.index
            out += c * (values[i] if i >= 0 else 1 - values[-i - 1])
        return out

    try:
        data_values = [total(mod.time_terms()) for mod in models]
        value = scale * sum(data_values) + sum(total(mod.tidy_terms()) for mod in models)
    except KeyError:
        return None
    data_value = sum(data_values)
    weights = [mod.data_weights() for mod in models]
    most = [mod.data_runs[0] for mod in models]
    data = plain = sum(most)
    if cover and data_value < plain:
        # What the cells cost: the best runs leave out cells the first phase keeps.
        data = sum(
            covered_data_bound(mod.p, mod.legal, w, dv) if dv < v else v
            for mod, w, v, dv in zip(models, weights, most, data_values, strict=True)
        )
    covered = data < plain
    if data_value < plain:
        slews, desats = 0, sum(mod.fewest_desats() for mod in models)
    else:
        slews, desats = 0, 0
        for mod in models:
            scanned = mod.forced_scans
            slews += mod.fewest_slews(scanned)
            desats += mod.fewest_desats(scanned)
    bound = scale * data - slews - desats
    if value == bound - 1 and slews == 0 and _slew_needed(models):
        bound -= 1
    if value > bound:
        return None
    return value, bound, covered


def _tie_break_bound(models: list[_Model], pairs: _Couplings) -> int:
    """A bound on the second phase known without a search: each spacecraft's weighted
    data at most its best scan runs (:meth:`_Model.data_bound`), each space-space bin
    counted where both spacecraft have a legal scan bin, and the tie-break at most minus
    the fewest desaturations the clock allows."""
    scale = tidy_scale([mod.p for mod in models])
    data = sum(mod.data_bound() for mod in models)
    legal = [np.asarray(mod.legal.any(axis=0), bool) for mod in models]
    both = sum(bool(legal[c.a][b] and legal[c.b][b]) for c, b in pairs.both_at)
    desats = sum(mod.fewest_desats() for mod in models)
    return scale * (data + SPACE_SPACE_WEIGHT * both) - desats


def _slew_needed(models: list[_Model]) -> bool:
    """Whether every plan slews: some spacecraft's battery falls below its minimum even
    holding, all day with only the bus load, any attitude it can hold without a slew (the
    one carried in, or any roll state that is not a charge). The battery recursion
    (:meth:`EnergyUnits.simulate`) is the most charge the model's inequalities allow, and
    more load never leaves more, so no plan without a slew holds it."""
    for mod in models:
        p, e = mod.p, mod.p.energy
        if e is None or e.eff_in > e.eff_out:
            continue
        r0 = p.initial_state()
        held = (
            [r0] if r0 is not None else [r for r in range(len(p.roll_states)) if not p.is_charge(r)]
        )
        off = np.zeros(p.n_bins, bool)
        if all(e.simulate(np.full(p.n_bins, r), off, off, off, off).min() < e.floor for r in held):
            return True
    return False


def hint_values(m: cp_model.CpModel) -> dict[int, int]:
    """The model's hint, by proto index."""
    hint = m.proto.solution_hint
    return dict(zip(hint.vars, hint.values, strict=True))


def explain(p: PlanProblem, time_limit_s: float = 10.0) -> list[str]:
    """Why no scan can be planned: a constraint that holds at no time of the horizon, or
    else the rule families that conflict, in words."""
    if p.empty_reasons:
        return ["no scan can be planned:", *p.empty_reasons]
    model = _Model(p, explain=True)
    model.build()
    m = model.m
    want = model.lits("want_scan")
    m.add(sum(model.pointing) >= 1).only_enforce_if(want)
    literals = list(model.families.values())
    m.add_assumptions(literals)
    solver = _solver(replace(p.settings, workers=1), time_limit_s)
    code = solver.solve(m)
    status = solver.status_name(code)
    if status == "UNKNOWN":
        return [f"no reason found within {time_limit_s:g} s of search"]
    if status != "INFEASIBLE":
        return ["a scan is possible; none pays off in the objective (no long baselines?)"]
    names = {v.index: k for k, v in model.families.items()}
    core = [names[i] for i in solver.sufficient_assumptions_for_infeasibility() if i in names]
    lines = [f"{k}: {FAMILY_WORDS[k]}" for k in core if k != "want_scan"]
    longest = p.longest_scan_window_min()
    facts = ", ".join(f"{m:.0f} min at {label}" for label, m in longest.items())
    minimum = p.min_scan_bins * p.resolution_s / 60
    lines.append(f"longest scan window: {facts}; minimum scan {minimum:g} min")
    return ["no scan can be planned; these rules conflict:", *lines]


def power_cost(
    p: PlanProblem,
    plan: Decisions,
    time_limit_s: float | None = None,
    solving: PlanProblem | None = None,
) -> dict[str, Any]:
    """What the battery costs: the same horizon planned with an unlimited battery (on
    ``solving``, the problem the objective counts, default ``p``), compared on ``p``; and,
    where the objective is the filled (u,v) area, in that objective's own pixels."""
    q = solving or p
    free = replace(q, energy=None)
    unlimited = solve(free, time_limit_s=time_limit_s, hints=[greedy_plan(free)])
    with_battery = score(p, plan)
    without = score(replace(p, energy=None), unlimited.plans[0])
    out = {
        "power_limited": True,
        "unlimited_battery_weighted_cells": without["weighted_cells"],
        "power_loss_weighted_cells": round(
            without["weighted_cells"] - with_battery["weighted_cells"], 3
        ),
        "power_loss_long_baseline_minutes": round(
            without["long_baseline_minutes"] - with_battery["long_baseline_minutes"], 3
        ),
    }
    if q.settings.objective == "filling":
        pixels = evaluate([free], [unlimited.plans[0]])[0]
        out["unlimited_battery_filled_pixels"] = pixels
        out["power_loss_filled_pixels"] = round(pixels - evaluate([q], [plan])[0], 3)
    return out
