"""Planning data: the timeline turned into integer bins that planners can act on.

Time is cut into bins of ``planner.resolution_s`` (default 60 s) from the horizon start. A bin
is allowed for an activity only if it lies wholly inside the window that activity needs, so
any plan made of allowed bins is valid at every second. ``PlanProblem`` holds only NumPy
arrays and integers (validated on construction); the CP-SAT model and the greedy baseline
both read it, and neither touches geometry. A problem is frozen: its arrays are read-only,
and events (:mod:`vlbisched.planning.events`) make a new problem rather than change one.

Several spacecraft on one source share the bins; a :class:`Coupling` per pair holds the
space-space (u,v) cell of each bin, which counts only where both take data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from vlbisched.core.ephemeris import Horizon
from vlbisched.core.intervals import IntervalSet
from vlbisched.core.timeline import Timeline
from vlbisched.core.uv import filling_cover, space_space_uv, uv_points
from vlbisched.errors import ScenarioError

if TYPE_CHECKING:
    from vlbisched.scenario import Battery, Loads

__all__ = [
    "Coupling",
    "EnergyUnits",
    "PlanProblem",
    "PlanState",
    "SolverSettings",
    "add_charge_states",
    "blackout_spans",
    "block_bins",
    "build_coupling",
    "build_problem",
    "calibration_mask",
    "data_reach",
    "eigen_angle_deg",
    "empty_reasons",
    "filling_view",
    "ground_rule",
    "legal_scan_bins",
    "rest_mask",
    "runs",
    "score",
    "slew_matrix_bins",
    "slewed_runs_bound",
    "source_gaps",
    "uv_cells",
    "uv_weight_bins",
    "window_cell_bound",
    "with_charge_states",
]

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
WEIGHT_SCALE = 100  # telescope weights become integers in hundredths
SPACE_SPACE_WEIGHT = 100  # a space-space cell counts like a telescope of weight 1


@dataclass(frozen=True)
class PlanState:
    """What the spacecraft carries into the horizon (from the previous plan)."""

    roll_deg: float | None = None  # None: free
    #: the source the spacecraft points at with ``roll_deg`` (None: the plan's first source)
    source: str | None = None
    since_desat_s: float = 0.0  # time since the last desaturation started
    link_station: str | None = None  # station carrying the link at the start, if any
    soc_wh: float | None = None  # battery charge; None: the scenario's initial_soc
    #: time since the Earth last left the antenna's cone (thermal recovery); None: long ago
    since_earth_exit_s: float | None = None
    #: time since the last calibrator scan ended (the calibrator clock); None: no
    #: calibrator scan known, so target data waits for one inside the horizon
    since_calibrator_s: float | None = None
    #: the array is turned to the Sun from the ``roll_deg``/``source`` attitude (a charge
    #: under way): the horizon starts in that attitude's charge state
    charging: bool = False


@dataclass(frozen=True)
class SolverSettings:
    """How a problem is scored and solved (the scenario's ``[planner]`` minus the bins)."""

    objective: Literal["cells", "filling", "time"] = "cells"
    time_limit_s: float = 30.0  # deterministic time, split over the phases
    workers: int = 1
    seed: int = 1
    tie_break_gap: float = 0.0  # the second phase stops within this share of its bound

    @classmethod
    def of(cls, planner: Any) -> SolverSettings:
        return cls(
            planner.objective,
            planner.time_limit_s,
            planner.workers,
            planner.seed,
            planner.tie_break_gap,
        )

    @property
    def counts_cells(self) -> bool:
        """Whether the first phase counts distinct (u,v) cells: long-baseline cells, or the
        pixels of the filled (u,v) area (:func:`filling_view`)."""
        return self.objective in ("cells", "filling")

    @property
    def objective_unit(self) -> str:
        if self.objective == "cells":
            return "weighted long-baseline cells"
        if self.objective == "filling":
            return "weighted filled (u,v) pixels"
        return "weighted data minutes"


@dataclass(frozen=True)
class PlanProblem:
    """One spacecraft, one source, a horizon of ``n_bins`` bins of ``resolution_s``.

    Every array is read-only once built. ``day`` numbers the UTC calendar days of the
    horizon (0 for the day it starts in), the one definition of a day for the planner, the
    validator and replanning.
    """

    settings: SolverSettings
    resolution_s: float
    n_bins: int
    roll_states: tuple[float, ...]
    stations: tuple[str, ...]
    telescopes: tuple[str, ...]
    weights: IntArray  # per telescope, in hundredths
    scan_ok: BoolArray  # (rolls, bins): a scan may hold this bin at this roll
    link_ok: BoolArray  # (rolls, stations, bins): the station can carry the link
    blocked: BoolArray  # (bins,): a blackout touches the bin
    day: IntArray  # (bins,): UTC calendar day of the horizon the bin starts in
    visible: BoolArray  # (telescopes, bins): both ends see the source at mid-bin
    long: BoolArray  # (telescopes, bins): baseline beyond the long-baseline threshold
    cell: IntArray  # (telescopes, bins): (u,v) cell index, -1 when not a long baseline
    n_cells: int
    min_scan_bins: int
    max_scan_bins: int
    budget_bins: int
    slew_bins: int
    desat_bins: int
    desat_max_bins: int
    handover_bins: int
    state: PlanState = field(default_factory=PlanState)
    blackouts: IntervalSet = field(default_factory=IntervalSet)
    thermal_guard: IntervalSet = field(default_factory=IntervalSet)
    #: the last time the Earth left the antenna's cone, s from the horizon start (negative:
    #: carried in from before it); None when it has not in the memory the state carries
    last_earth_exit_s: float | None = None
    #: (u,v) at mid-bin per telescope, Glambda, (telescopes, bins)
    u_glambda: FloatArray | None = None
    v_glambda: FloatArray | None = None
    #: per telescope row, the natural weight of its space-ground visibility, in proportion
    #: to 1 / sigma^2 (:func:`noise_weight`); None: equal noise
    noise_weight: FloatArray | None = None
    #: the battery model in integers, when the scenario models power
    energy: EnergyUnits | None = None
    #: battery charge at the start, Wh (None without a power model)
    soc0_wh: float | None = None
    #: bins where a desaturation must start (forced by an event)
    forced_desat_bins: tuple[int, ...] = ()
    #: scan bins left per calendar day where less than the full budget remains (replans)
    budget_by_day: Mapping[int, int] = field(default_factory=dict)
    #: constraints that hold at no time of the horizon, in words (:func:`empty_reasons`)
    empty_reasons: tuple[str, ...] = ()
    #: per optical station, how many spacecraft it can link with at once (empty: one each)
    terminals: tuple[int, ...] = ()
    #: recording blocks (0: off): at most ``record_block_bins`` of scan between calibration
    #: gaps, each at least ``calibration_bins`` of scan without data
    record_block_bins: int = 0
    calibration_bins: int = 0
    #: (telescopes, bins): what a data bin on each baseline is worth, hundredths (telescope
    #: weight x ``planner.uv_weight_curve`` at its radius; 0 where not visible). Left empty
    #: (problems built by hand): the telescope's weight on long baselines only.
    uv_weight: IntArray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    #: labels: which spacecraft and source, and the horizon the bins cut (None in tests)
    spacecraft: str = "spacecraft"
    source: str = ""
    horizon: Horizon | None = None
    #: several sources in one plan: their names, each attitude state's source (an index into
    #: ``sources``) and each telescope row's. Empty: one source, ``source``.
    sources: tuple[str, ...] = ()
    state_source: tuple[int, ...] = ()
    row_source: IntArray | None = None
    #: slew time in bins from attitude state i to j, (states, states); None: ``slew_bins``
    #: between any two different states
    slew_matrix: IntArray | None = None
    #: per source: role ("target", "calibrator", "fringe_finder"), and scan bins per UTC
    #: day at least (0: no minimum) and at most (-1: no maximum). Empty: targets, free.
    source_roles: tuple[str, ...] = ()
    source_min_bins: tuple[int, ...] = ()
    source_max_bins: tuple[int, ...] = ()
    #: target data needs a calibrator scan bin in the last ``calibrator_bins`` (0: no rule;
    #: set only when a calibrator is among the sources)
    calibrator_bins: int = 0
    #: each UTC day's first scan is on a fringe finder (set only when one is among them)
    fringe_first: bool = False
    #: per attitude state: -1, or for a charge state (the array turned to the Sun) the
    #: state it is reached from and returns to. Empty: no charge states.
    charge_home: tuple[int, ...] = ()

    def is_charge(self, state: int) -> bool:
        return bool(self.charge_home) and self.charge_home[state] >= 0

    @property
    def charge_states(self) -> list[int]:
        return [i for i, h in enumerate(self.charge_home) if h >= 0]

    def role(self, source: int) -> str:
        return self.source_roles[source] if self.source_roles else "target"

    def min_bins(self, source: int) -> int:
        return self.source_min_bins[source] if self.source_min_bins else 0

    def max_bins(self, source: int) -> int:
        return self.source_max_bins[source] if self.source_max_bins else -1

    @property
    def carried_calibrator_bin(self) -> int | None:
        """The bin of the last calibrator scan bin carried in (negative: before the
        horizon; -1 when it ended at the start), its age rounded up to whole bins; None
        when the state knows none."""
        since = self.state.since_calibrator_s
        if since is None or not math.isfinite(since):
            return None
        return -1 - max(0, math.ceil(since / self.resolution_s - 1e-9))

    @property
    def has_source_rules(self) -> bool:
        limits = any(
            self.min_bins(s) > 0 or self.max_bins(s) >= 0 for s in range(len(self.sources))
        )
        return limits or self.calibrator_bins > 0 or self.fringe_first

    def terminals_at(self, station: int) -> int:
        return self.terminals[station] if self.terminals else 1

    def budget_for(self, day: int) -> int:
        return self.budget_by_day.get(day, self.budget_bins)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "roll_states", tuple(float(r) for r in self.roll_states))
        set_(self, "stations", tuple(self.stations))
        set_(self, "telescopes", tuple(self.telescopes))
        set_(self, "terminals", tuple(int(t) for t in self.terminals))
        if not self.sources:
            set_(self, "sources", (self.source,))
        set_(self, "sources", tuple(self.sources))
        set_(self, "state_source", tuple(int(i) for i in self.state_source))
        if not self.state_source:
            set_(self, "state_source", (0,) * len(self.roll_states))
        if self.row_source is None:
            set_(self, "row_source", np.zeros(len(self.telescopes), dtype=np.int64))
        if self.slew_matrix is None:
            n = len(self.roll_states)
            set_(self, "slew_matrix", self.slew_bins * (1 - np.eye(n, dtype=np.int64)))
        set_(self, "empty_reasons", tuple(self.empty_reasons))
        set_(self, "forced_desat_bins", tuple(sorted(int(b) for b in self.forced_desat_bins)))
        set_(self, "budget_by_day", MappingProxyType(dict(self.budget_by_day)))
        nr, ns, nb, nt = (
            len(self.roll_states),
            len(self.stations),
            self.n_bins,
            len(self.telescopes),
        )
        shapes = {
            "scan_ok": (self.scan_ok, (nr, nb)),
            "link_ok": (self.link_ok, (nr, ns, nb)),
            "blocked": (self.blocked, (nb,)),
            "day": (self.day, (nb,)),
            "visible": (self.visible, (nt, nb)),
            "long": (self.long, (nt, nb)),
            "cell": (self.cell, (nt, nb)),
            "row_source": (np.asarray(self.row_source), (nt,)),
            "slew_matrix": (np.asarray(self.slew_matrix), (nr, nr)),
        }
        if len(self.state_source) != nr:
            raise ValueError(
                f"plan data state_source has {len(self.state_source)} states, not {nr}"
            )
        for name, (arr, shape) in shapes.items():
            if arr.shape != shape:
                raise ValueError(f"plan data {name} has shape {arr.shape}, expected {shape}")
        for name in ("min_scan_bins", "max_scan_bins", "slew_bins", "desat_bins", "desat_max_bins"):
            if getattr(self, name) < 1:
                raise ValueError(f"plan data {name} must be at least one bin")
        if self.record_block_bins and self.calibration_bins < 1:
            raise ValueError("plan data calibration_bins must be at least one bin with blocks")
        # The model fills a cell wherever its bins take data; the bounds and the score
        # count long, visible baselines: the two agree only when cells lie on those.
        if (
            (np.asarray(self.cell) >= 0) & ~(np.asarray(self.long) & np.asarray(self.visible))
        ).any():
            raise ValueError("plan data cell must be -1 where a baseline is not long and visible")
        if self.desat_max_bins <= self.desat_bins:
            raise ScenarioError(
                "operations.desat_max_interval_h must exceed desat_duration_min; "
                "raise the interval or shorten the desaturation"
            )
        uv = np.asarray(self.uv_weight, np.int64)
        if uv.size == 0 and uv.shape != (nt, nb):
            uv = np.where(self.long, np.asarray(self.weights, np.int64)[:, None], 0)
        set_(self, "uv_weight", uv)
        if uv.shape != (nt, nb) or (uv < 0).any():
            raise ValueError(f"plan data uv_weight must be ({nt}, {nb}) and not negative")
        for name in (*shapes, "weights", "u_glambda", "v_glambda", "uv_weight", "noise_weight"):
            arr = getattr(self, name)
            if arr is not None:
                frozen = np.array(arr)  # a copy: the caller's arrays stay theirs
                frozen.flags.writeable = False
                set_(self, name, frozen)

    @property
    def bin_start_s(self) -> FloatArray:
        return self.resolution_s * np.arange(self.n_bins, dtype=np.float64)

    @property
    def several_sources(self) -> bool:
        return len(self.sources) > 1

    def state_label(self, i: int) -> str:
        if self.is_charge(i):
            return f"sun-pointing from {self.state_label(self.charge_home[i])}"
        roll = f"roll {self.roll_states[i]:g}"
        return f"{self.sources[self.state_source[i]]} {roll}" if self.several_sources else roll

    def roll_index(self, roll_deg: float, source: str | None = None) -> int:
        """The attitude state of ``roll_deg`` on ``source`` (default the first source)."""
        src = 0
        if source is not None:
            names = [n.lower() for n in self.sources]
            if source.lower() not in names:
                raise ScenarioError(
                    f"state source {source!r} is not one of the plan's sources "
                    f"{', '.join(self.sources)}"
                )
            src = names.index(source.lower())
        for i, r in enumerate(self.roll_states):
            if self.is_charge(i):
                continue
            if self.state_source[i] == src and abs((r - roll_deg + 180) % 360 - 180) < 1e-6:
                return i
        rolls = [r for i, r in enumerate(self.roll_states) if self.state_source[i] == src]
        raise ScenarioError(
            f"roll {roll_deg:g} deg is not one of the roll states "
            f"{', '.join(f'{r:g}' for r in rolls)}; add it to attitude.roll_states_deg"
        )

    def initial_state(self) -> int | None:
        """The attitude state carried in, if any: with a charge under way, the charge state
        of its attitude (without charge states, the attitude itself)."""
        st = self.state
        if st.roll_deg is None:
            return None
        home = self.roll_index(st.roll_deg, st.source)
        if st.charging and self.charge_home:
            return self.charge_home.index(home)
        return home

    def slew_between(self, i: int, j: int) -> int:
        """Bins of the slew from attitude state i to j."""
        assert self.slew_matrix is not None
        return int(self.slew_matrix[i, j])

    @property
    def uniform_slews(self) -> bool:
        """Every change of attitude state takes ``slew_bins`` (one source, two rolls)."""
        assert self.slew_matrix is not None
        off = ~np.eye(len(self.roll_states), dtype=bool)
        return bool(np.all(self.slew_matrix[off] == self.slew_bins))

    def taken(self, plan: Any) -> BoolArray:
        """(rows, bins): telescope rows a plan's data bins give baselines on (the row's
        source is the one observed in the bin)."""
        data = np.asarray(plan.station, np.int64) >= 0
        roll = np.asarray(plan.roll, np.int64)
        if not self.several_sources:
            return self.visible & data[None, :]
        src = np.where(roll >= 0, np.asarray(self.state_source, np.int64)[np.maximum(roll, 0)], -1)
        assert self.row_source is not None
        on = data[None, :] & (src[None, :] == self.row_source[:, None])
        return self.visible & on

    def station_index(self, name: str) -> int:
        for i, s in enumerate(self.stations):
            if s.lower() == name.lower():
                return i
        raise ScenarioError(f"unknown optical station {name!r}; known: {', '.join(self.stations)}")

    def longest_scan_window_min(self) -> dict[str, float]:
        """Longest run of allowed scan bins per attitude state (by label), minutes."""
        out = {}
        for i in range(len(self.roll_states)):
            runs = IntervalSet.from_mask(np.arange(self.n_bins + 1), np.append(self.scan_ok[i], 0))
            out[self.state_label(i)] = (
                float(runs.durations.max(initial=0.0)) * self.resolution_s / 60
            )
        return out


def covered_bins(windows: IntervalSet, edges: FloatArray) -> BoolArray:
    """Which bins ``[edges[k], edges[k+1])`` lie wholly inside one interval of ``windows``."""
    lo, hi = edges[:-1], edges[1:]
    i = np.searchsorted(windows.starts, lo, side="right") - 1
    ok = i >= 0
    out = np.zeros(lo.shape, bool)
    out[ok] = windows.ends[i[ok]] >= hi[ok]
    return out


def touched_bins(windows: IntervalSet, edges: FloatArray) -> BoolArray:
    """Which bins overlap ``windows`` at all."""
    lo, hi = edges[:-1], edges[1:]
    i = np.searchsorted(windows.starts, hi, side="left") - 1
    ok = i >= 0
    out = np.zeros(lo.shape, bool)
    out[ok] = windows.ends[i[ok]] > lo[ok]
    return out


def uv_cells(
    u: FloatArray, v: FloatArray, threshold: float, radial: float, angle_deg: float
) -> IntArray:
    """Cell index of (u,v) points beyond ``threshold`` (Glambda); -1 inside it.

    Position angle is measured east of north and folded to [0, 180): a visibility and its
    conjugate fill the same cell.
    """
    rho = np.hypot(u, v)
    pa = np.degrees(np.arctan2(u, v)) % 180.0
    n_angle = math.ceil(180.0 / angle_deg)
    radial_bin = np.floor((rho - threshold) / radial).astype(np.int64)
    angle_bin = np.minimum(np.floor(pa / angle_deg).astype(np.int64), n_angle - 1)
    return np.where(rho >= threshold, radial_bin * n_angle + angle_bin, -1)


def blackout_set(tl: Timeline, extra: list[tuple[datetime, datetime]] | None = None) -> IntervalSet:
    """The scenario's blackouts and any extra ones, in seconds of the horizon."""
    return blackout_spans(tl.spacecraft.operations.blackouts, tl.horizon, extra)


def blackout_spans(
    blackouts: Sequence[Any], h: Horizon, extra: list[tuple[datetime, datetime]] | None = None
) -> IntervalSet:
    """Blackouts (scenario entries) and extra (start, end) pairs, merged, in seconds of the
    horizon ``h``."""
    spans = [(b.start_utc, b.end_utc) for b in blackouts]
    spans += list(extra or [])
    starts = [h.seconds_since_start(a) for a, _ in spans]
    ends = [h.seconds_since_start(b) for _, b in spans]
    return IntervalSet(starts, ends).clip(0.0, h.duration_s)


def build_problem(
    tl: Timeline | Sequence[Timeline],
    state: PlanState | None = None,
    extra_blackouts: list[tuple[datetime, datetime]] | None = None,
) -> PlanProblem:
    """Bins, allowed activities and (u,v) samples for planning over a timeline's horizon.

    Several timelines (one spacecraft, one per source, one horizon) make a plan of several
    sources: an attitude state per (source, roll), a telescope row per (source, telescope)
    with cells of its own, and slews between states timed by their eigen-axis angle.
    """
    tls = [tl] if isinstance(tl, Timeline) else list(tl)
    first = tls[0]
    if any(t.horizon != first.horizon or t.spacecraft.name != first.spacecraft.name for t in tls):
        raise ValueError("the timelines of one problem need one spacecraft and one horizon")
    sc, craft = first.scenario, first.spacecraft
    ops, settings = craft.operations, sc.planner
    res = settings.resolution_s
    n_bins = math.floor(first.horizon.duration_s / res + 1e-9)
    if n_bins < 1:
        raise ScenarioError(f"the horizon is shorter than planner.resolution_s = {res:g} s")
    edges = res * np.arange(n_bins + 1, dtype=np.float64)
    st = state or PlanState()
    blackouts = blackout_set(first, extra_blackouts or [])
    blocks = [_source_block(t, st, blackouts, edges) for t in tls]
    # Cells of each source are their own: offset past the previous sources' cells.
    offset, cells = 0, []
    for b in blocks:
        cells.append(np.where(b.cell >= 0, b.cell + offset, -1))
        offset += int(b.cell.max(initial=-1)) + 1
    cell = np.concatenate(cells)
    states = [(i, r) for i, b in enumerate(blocks) for r in b.rolls]

    slew_s = 180.0 / ops.slew_rate_deg_s + ops.slew_settle_s
    slew_bins = max(1, math.ceil(slew_s / res - 1e-9))
    matrix = slew_matrix_bins(tls, states, res)
    energy, soc0 = None, None
    if craft.power is not None:
        bat = craft.power.battery
        soc0 = st.soc_wh if st.soc_wh is not None else bat.capacity_wh * bat.initial_soc
        gen = np.concatenate([bin_generation_w(t, edges) for t in tls])
        energy = EnergyUnits.build(gen, craft.power.loads, bat, soc0, res)
    exits = [b.last_exit for b in blocks if b.last_exit is not None]
    reasons = [tuple(empty_reasons(t)) for t in tls]
    if len(tls) > 1:
        # A day is empty by a constraint only when it empties every source.
        all_empty = all(reasons)
        reasons = [
            tuple(f"{t.source.name}: {r}" for t, rs in zip(tls, reasons, strict=True) for r in rs)
        ]
        reasons = reasons if all_empty else [()]
    # A source's weight scales its baselines' (its priority in a plan of several).
    weights = np.concatenate(
        [
            np.array([round(t.weight * x.source.weight * WEIGHT_SCALE) for t in sc.array], np.int64)
            for x in tls
        ]
    )
    roles = tuple(x.source.role for x in tls)
    per_day = [(x.source.min_hours_per_day, x.source.max_hours_per_day) for x in tls]
    recording = block_bins(ops, res)
    return PlanProblem(
        settings=SolverSettings.of(settings),
        resolution_s=res,
        n_bins=n_bins,
        roll_states=tuple(r for _, r in states),
        stations=tuple(o.name for o in sc.optical_stations),
        telescopes=tuple(name for b in blocks for name in b.telescopes),
        weights=weights,
        scan_ok=np.concatenate([b.scan_ok for b in blocks]),
        link_ok=np.concatenate([b.link_ok for b in blocks]),
        blocked=touched_bins(blackouts, edges),
        day=first.horizon.utc_day(edges[:-1]),
        visible=np.concatenate([b.visible for b in blocks]),
        long=np.concatenate([b.long for b in blocks]),
        cell=cell,
        n_cells=offset,
        min_scan_bins=max(1, math.ceil(ops.min_scan_min * 60 / res - 1e-9)),
        max_scan_bins=max(1, math.floor(ops.max_scan_min * 60 / res + 1e-9)),
        budget_bins=math.floor(ops.daily_budget_h * 3600 / res + 1e-9),
        slew_bins=slew_bins,
        desat_bins=max(1, math.ceil(ops.desat_duration_min * 60 / res - 1e-9)),
        desat_max_bins=math.floor(ops.desat_max_interval_h * 3600 / res + 1e-9),
        handover_bins=math.ceil(ops.handover_gap_s / res - 1e-9),
        state=st,
        blackouts=blackouts,
        thermal_guard=blocks[0].guard,
        # The latest exit over the sources: the thermal state carried on errs on the safe side.
        last_earth_exit_s=max(exits) if exits else None,
        u_glambda=np.concatenate([b.u for b in blocks]),
        v_glambda=np.concatenate([b.v for b in blocks]),
        noise_weight=np.array([noise_weight(craft.antenna, t) for _ in tls for t in sc.array]),
        uv_weight=uv_weight_bins(
            [t.weight * x.source.weight for x in tls for t in sc.array],
            np.concatenate([b.visible for b in blocks]),
            np.hypot(np.concatenate([b.u for b in blocks]), np.concatenate([b.v for b in blocks])),
            settings.uv_weights(sc.mission.long_baseline_glambda),
        ),
        energy=energy,
        soc0_wh=soc0,
        terminals=tuple(o.terminals for o in sc.optical_stations),
        empty_reasons=reasons[0],
        spacecraft=craft.name,
        source=",".join(t.source.name for t in tls),
        horizon=first.horizon,
        sources=tuple(t.source.name for t in tls),
        state_source=tuple(i for i, _ in states),
        row_source=np.repeat(np.arange(len(blocks)), [len(b.telescopes) for b in blocks]),
        slew_matrix=matrix,
        source_roles=roles,
        source_min_bins=tuple(
            0 if lo is None else math.ceil(lo * 3600 / res - 1e-9) for lo, _ in per_day
        ),
        source_max_bins=tuple(
            -1 if hi is None else math.floor(hi * 3600 / res + 1e-9) for _, hi in per_day
        ),
        calibrator_bins=(
            math.floor(settings.calibrator_every_h * 3600 / res + 1e-9)
            if settings.calibrator_every_h is not None and "calibrator" in roles
            else 0
        ),
        fringe_first=settings.fringe_finder_first and "fringe_finder" in roles,
        record_block_bins=recording[0],
        calibration_bins=recording[1],
    )


@dataclass(frozen=True)
class _SourceBlock:
    """What one source adds to a problem: its attitude states' windows and its rows."""

    rolls: list[float]
    scan_ok: BoolArray
    link_ok: BoolArray
    guard: IntervalSet
    last_exit: float | None
    telescopes: list[str]
    visible: BoolArray
    long: BoolArray
    cell: IntArray
    u: FloatArray
    v: FloatArray


def _source_block(
    tl: Timeline, st: PlanState, blackouts: IntervalSet, edges: FloatArray
) -> _SourceBlock:
    sc, ops, settings = tl.scenario, tl.spacecraft.operations, tl.scenario.planner
    res = edges[1] - edges[0]
    mids = edges[:-1] + 0.5 * res
    exits = earth_exits(tl)
    # An exit before the horizon: carried in, or found from the geometry (a day planned on
    # its own does not start cold either); the later one counts.
    guard_s = ops.thermal_recovery_min * 60
    prior = [] if st.since_earth_exit_s is None else [-float(st.since_earth_exit_s)]
    if guard_s > 0 and any(c.name == "antenna_earth" for c in tl.constraints):
        before = _exit_before(tl, guard_s)
        prior += [] if before is None else [before]
    if prior:
        exits = np.concatenate(([max(prior)], exits))
    guard = thermal_guard(exits, ops.thermal_recovery_min).clip(*tl.span)
    not_blocked = blackouts.complement(*tl.span)

    stations = [o.name for o in sc.optical_stations]
    nb = edges.size - 1
    scan_ok = np.zeros((len(tl.roll_states), nb), bool)
    link_ok = np.zeros((len(tl.roll_states), len(stations), nb), bool)
    for i, r in enumerate(tl.roll_states):
        allowed = (tl.combined(r) - guard) & not_blocked
        scan_ok[i] = covered_bins(allowed, edges)
        for j, name in enumerate(stations):
            link_ok[i, j] = scan_ok[i] & covered_bins(tl.window(f"downlink:{name}", r), edges)

    # The one (u,v) sampling of planning: every telescope at every bin's midpoint.
    points = uv_points(tl, mids)
    threshold = sc.mission.long_baseline_glambda
    long = points.visible & (points.radius_glambda >= threshold)
    cells = uv_cells(
        points.u_glambda,
        points.v_glambda,
        threshold,
        settings.cell_radial_glambda,
        settings.cell_angle_deg,
    )
    # Data only where enough telescopes see this source (the one helper of the rule).
    link_ok &= ground_rule(points.visible, sc.mission.min_ground_telescopes)[None, None, :]
    return _SourceBlock(
        rolls=list(tl.roll_states),
        scan_ok=scan_ok,
        link_ok=link_ok,
        guard=guard,
        last_exit=float(exits[-1]) if exits.size else None,
        telescopes=list(points.telescopes),
        visible=points.visible,
        long=long,
        cell=np.where(long, cells, -1),
        u=points.u_glambda,
        v=points.v_glambda,
    )


#: pixels per filling-fraction disc radius of the filling objective: the filled area to
#: about 1 % of a fine grid's (:func:`~vlbisched.core.uv.filling_cover`)
FILLING_PIXELS_PER_RADIUS = 2


def filling_view(p: PlanProblem, fov_uas: float, source_weights: Sequence[float]) -> PlanProblem:
    """The problem as the ``filling`` objective sees it: its cells are the pixels of the
    filled (u,v) area, the union of the filling fraction's discs (radius 0.71 / FOV) around
    every visible space-ground point of any length and its conjugate, each source's its
    own and worth the source's weight, whichever telescope fills it. A point fills several
    pixels, so the telescope rows repeat, one copy per layer of
    :func:`~vlbisched.core.uv.filling_cover`, each with one pixel per bin; the copies add
    no data weight (``uv_weight``), so the second phase is the plan's own. Plans are the
    same decisions in both problems; metrics are counted on ``p``. A key of the cover is a
    pixel and its mirror, so it counts two pixels (times the source's weight)."""
    assert p.u_glambda is not None and p.v_glambda is not None and p.row_source is not None
    cover = filling_cover(p.u_glambda, p.v_glambda, fov_uas, FILLING_PIXELS_PER_RADIUS)
    n_layers = max(1, cover.shape[0])
    cover = cover if cover.shape[0] else np.full((1, *p.visible.shape), -1, np.int64)
    cover = np.where(p.visible[None], cover, -1)
    offset = 0
    row_source = np.asarray(p.row_source)
    layered = np.full(cover.shape, -1, np.int64)
    for s in range(len(p.sources)):
        mine = cover[:, row_source == s]
        keys, index = np.unique(mine, return_inverse=True)
        index = index.reshape(mine.shape) - int(keys.size > 0 and keys[0] < 0)
        layered[:, row_source == s] = np.where(mine >= 0, index + offset, -1)
        offset += int(keys.size) - int(keys.size > 0 and keys[0] < 0)
    # A key is a pixel and its mirror: two pixels.
    worth = np.array(
        [2 * round(source_weights[int(k)] * WEIGHT_SCALE) for k in row_source.tolist()], np.int64
    )
    cell = layered.reshape(n_layers * len(p.telescopes), p.n_bins)

    def tile(a: Any) -> Any:
        return None if a is None else np.concatenate([np.asarray(a)] * n_layers)

    uv = np.asarray(p.uv_weight)
    return replace(
        p,
        telescopes=p.telescopes * n_layers,
        weights=tile(worth),
        visible=tile(p.visible),
        long=cell >= 0,  # a point's unused layers count nothing
        cell=cell,
        n_cells=offset,
        u_glambda=tile(p.u_glambda),
        v_glambda=tile(p.v_glambda),
        noise_weight=tile(p.noise_weight),
        row_source=tile(row_source),
        uv_weight=np.concatenate([uv, np.zeros(((n_layers - 1) * len(uv), p.n_bins), uv.dtype)]),
    )


def with_charge_states(p: PlanProblem, tls: Sequence[Timeline]) -> PlanProblem:
    """The problem with a charge state per attitude state: the array turned to the Sun by
    the shortest rotation from that state (its incidence angle, the worst over the horizon
    timing the slew), reached from it and left back to it only, no scan there, and the
    array's full output. A plan may not end in one (the state carried on is a pointing)."""
    from vlbisched.core.power import incidence_deg, sun_generation_w

    if p.energy is None or p.charge_home:
        return p
    nr, nb, res = len(p.roll_states), p.n_bins, p.resolution_s
    edges = res * np.arange(nb + 1, dtype=np.float64)
    craft = tls[0].spacecraft
    ops, panel = craft.operations, craft.solar_panel
    snaps = [t.geometry.at(bin_epochs(edges)) for t in tls]
    turn = np.zeros(nr, dtype=np.int64)
    for i in range(nr):
        snap = snaps[p.state_source[i]]
        worst = float(incidence_deg(snap, p.roll_states[i], panel).max(initial=0.0))
        turn[i] = max(1, math.ceil((worst / ops.slew_rate_deg_s + ops.slew_settle_s) / res - 1e-9))
    sun_w = sun_generation_w(snaps[0], panel).reshape(-1, BIN_SAMPLES).min(axis=1)
    # In the battery's integer units, rounded down like every generation row.
    charge_gen = np.floor(sun_w * res / 3600.0 * 100 + 1e-9).astype(np.int64)
    return add_charge_states(p, turn, charge_gen)


def add_charge_states(p: PlanProblem, turn_bins: IntArray, charge_gen: IntArray) -> PlanProblem:
    """A charge state after each attitude state: ``turn_bins[i]`` to reach it from state i
    and back, ``charge_gen`` (bins,) the array's output there in the battery's units. The
    turn back may end at another state j of the same source, in ``turn_bins[i]`` plus the
    slew from i to j (one slew no shorter than the two: a gap between scans that changes
    roll can hold a charge, where a turn back home and a slew on would be two slews with
    neither a scan nor a charge between)."""
    assert p.slew_matrix is not None and p.energy is not None
    nr = len(p.roll_states)
    matrix = np.full((2 * nr, 2 * nr), -1, dtype=np.int64)
    matrix[:nr, :nr] = p.slew_matrix
    for i in range(nr):
        matrix[i, nr + i] = matrix[nr + i, i] = int(turn_bins[i])
        matrix[nr + i, nr + i] = 0
        for j in range(nr):
            if j != i and p.state_source[j] == p.state_source[i] and p.slew_matrix[i, j] > 0:
                matrix[nr + i, j] = int(turn_bins[i]) + int(p.slew_matrix[i, j])
    gen = np.concatenate([p.energy.gen, np.tile(charge_gen, (nr, 1))])
    gen.flags.writeable = False
    return replace(
        p,
        roll_states=(*p.roll_states, *p.roll_states),
        scan_ok=np.concatenate([p.scan_ok, np.zeros_like(p.scan_ok)]),
        link_ok=np.concatenate([p.link_ok, np.zeros_like(p.link_ok)]),
        state_source=(*p.state_source, *p.state_source),
        slew_matrix=matrix,
        energy=replace(p.energy, gen=gen),
        charge_home=(*([-1] * nr), *range(nr)),
    )


def curve_weight(curve: Sequence[tuple[float, float]], radius: FloatArray) -> FloatArray:
    """A piecewise-linear weight curve at ``radius`` (Glambda), constant beyond its ends."""
    r, w = np.array(curve, dtype=np.float64).reshape(-1, 2).T
    return np.interp(radius, r, w)


def uv_weight_bins(
    telescope_weights: Sequence[float],
    visible: BoolArray,
    radius_glambda: FloatArray,
    curve: Sequence[tuple[float, float]],
) -> IntArray:
    """(telescopes, bins) worth of a data bin, hundredths: telescope weight x curve at the
    baseline's radius, 0 where not visible; a worth above zero stays at least 1, so no
    valid baseline rounds away."""
    raw = np.asarray(telescope_weights, np.float64)[:, None] * curve_weight(curve, radius_glambda)
    raw = np.where(visible, raw * WEIGHT_SCALE, 0.0)
    out = np.round(raw).astype(np.int64)
    return np.where(raw > 0, np.maximum(out, 1), 0)


def eigen_angle_deg(a: FloatArray, b: FloatArray) -> float:
    """Rotation angle between two inertial-to-body matrices (the eigen-axis slew)."""
    c = (np.trace(a @ b.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def slew_matrix_bins(
    tls: Sequence[Timeline], states: Sequence[tuple[int, float]], res_s: float
) -> IntArray:
    """Bins of the slew between every two attitude states (source index, roll): the
    eigen-axis angle over ``slew_rate_deg_s`` plus ``slew_settle_s``, rounded up. The
    attitude of a (source, roll) is fixed in inertial space, so one angle holds all day."""
    from vlbisched.core.attitude import Pointing, source_vector

    ops = tls[0].spacecraft.operations
    mats = []
    for i, roll in states:
        src = tls[i].source
        axis = np.asarray(tls[i].spacecraft.attitude_for(src).reference_axis, np.float64)
        axis = axis / np.linalg.norm(axis)
        pointing = Pointing(source_vector(src.ra_deg, src.dec_deg), np.radians([roll]), axis)
        mats.append(pointing.matrix()[0])
    n = len(states)
    out = np.zeros((n, n), dtype=np.int64)
    for i in range(n):
        for j in range(n):
            if i != j:
                s = eigen_angle_deg(mats[i], mats[j]) / ops.slew_rate_deg_s + ops.slew_settle_s
                out[i, j] = max(1, math.ceil(s / res_s - 1e-9))
    return out


def ground_rule(visible: BoolArray, need: int) -> BoolArray:
    """(bins,): where at least ``need`` ground telescopes see the source with the
    spacecraft (``visible``), the only bins data may be taken in (closure phases need 2)."""
    return np.asarray(visible.sum(axis=0) >= need)


def block_bins(ops: Any, res: float) -> tuple[int, int]:
    """Recording blocks in bins: the longest block rounded down, the calibration gap up;
    (0, 0) when the operations set none."""
    if ops.record_block_min is None or ops.calibration_gap_min is None:
        return 0, 0
    block = math.floor(ops.record_block_min * 60 / res + 1e-9)
    if block < 1:
        raise ScenarioError(
            f"operations.record_block_min = {ops.record_block_min:g} is shorter than one "
            f"planning bin (planner.resolution_s = {res:g} s); lengthen the block or "
            "shorten the bins"
        )
    return block, max(1, math.ceil(ops.calibration_gap_min * 60 / res - 1e-9))


def rest_mask(p: PlanProblem, data: BoolArray) -> BoolArray:
    """(bins,): the bins between recording blocks, runs without data of at least
    ``calibration_bins`` (or cut by the horizon's end); none without blocks."""
    out = np.zeros(p.n_bins, bool)
    if not p.record_block_bins:
        return out
    for lo, hi in runs(~np.asarray(data, bool)):
        if hi - lo >= p.calibration_bins or hi == p.n_bins:
            out[lo:hi] = True
    return out


def calibration_mask(p: PlanProblem, scan: BoolArray, data: BoolArray) -> BoolArray:
    """(bins,): the scan bins in calibration gaps, between blocks inside a scan."""
    return rest_mask(p, data) & np.asarray(scan, bool) & ~np.asarray(data, bool)


def empty_reasons(tl: Timeline) -> list[str]:
    """The spacecraft constraints that hold at no time of the horizon at any roll state, in
    words ("antenna-Sun exclusion all day: ..."): what empties a day on its own."""
    h = tl.horizon
    span = "day" if abs(h.duration_s - 86400.0) < 1.0 else "horizon"
    out = []
    for c in tl.spacecraft_constraints():
        rolls = tl.roll_states if c.roll_dependent else [tl.roll_states[0]]
        if any(tl.window(c.name, r).clip(*tl.span).durations.sum() > 0 for r in rolls):
            continue
        if c.name.startswith("antenna_"):
            label = f"antenna-{c.name.removeprefix('antenna_').capitalize()} exclusion"
        else:
            label = f"{c.name.replace('_', ' ')} ({c.family})"
        where = " at any roll state" if c.roll_dependent else ""
        out.append(f"{label} all {span}: {c.description} holds at no time{where}")
    return out


def earth_exits(tl: Timeline) -> FloatArray:
    """When the Earth leaves the antenna's cone within the horizon, s from its start."""
    if not any(c.name == "antenna_earth" for c in tl.constraints):
        return np.zeros(0)
    earth_in = tl.window("antenna_earth").complement(*tl.span)
    return np.asarray(earth_in.ends[earth_in.ends < tl.span[1]], dtype=np.float64)


def thermal_guard(exits: FloatArray, recovery_min: float) -> IntervalSet:
    """No scan in the guard time after each Earth exit (carried exits may be negative)."""
    if recovery_min <= 0 or not exits.size:
        return IntervalSet()
    return IntervalSet(exits, exits + recovery_min * 60)


def _exit_before(tl: Timeline, guard_s: float) -> float | None:
    """The last exit of the Earth from the antenna's cone in the ``guard_s`` before the
    horizon (negative seconds), when the Earth is out of the cone at the start; None when
    there is none or the orbit does not reach back that far."""
    from datetime import timedelta

    from vlbisched.core.geometry import Geometry
    from vlbisched.core.search import find_windows
    from vlbisched.errors import OrbitDataError

    c = tl.constraint("antenna_earth")
    back = Horizon(tl.horizon.start_utc - timedelta(seconds=guard_s), guard_s)
    try:
        geom = Geometry(tl.scenario, tl.source, back, tl.spacecraft, orbit=tl.geometry.orbit)
        found = find_windows(
            lambda t: np.array([c.margin(geom.at(t), 0.0)]),
            0.0,
            guard_s,
            min(tl.scenario.timeline.step_s, guard_s),
            tl.scenario.timeline.edge_tolerance_s,
        )[0]
    except OrbitDataError:
        return None
    earth_in = found.complement(0.0, guard_s)
    if not earth_in.ends.size or earth_in.ends[-1] >= guard_s:
        return None  # never in the cone, or still in it at the start (the horizon's exit)
    return float(earth_in.ends[-1] - guard_s)


@dataclass(frozen=True)
class Coupling:
    """Space-space baselines of spacecraft ``a`` and ``b`` (indices into the problems):
    the (u,v) cell of each bin (-1 inside the long-baseline threshold) and (u,v), Glambda;
    the baseline's natural weight (:func:`noise_weight`)."""

    a: int
    b: int
    cell: IntArray
    u_glambda: FloatArray
    v_glambda: FloatArray
    noise_weight: float = 1.0


def noise_weight(one: Any, other: Any) -> float:
    """The natural weight of a visibility between two antennas (each with its ``sefd``):
    ``1 / (SEFD_1 SEFD_2)`` (Jy^-2), which is ``1 / sigma^2`` up to the factor ``2 dnu tau
    eta^2`` that every baseline of the mission shares."""
    return float(1.0 / (one.sefd * other.sefd))


def build_coupling(
    a: int, b: int, tl_a: Timeline, tl_b: Timeline, problem: PlanProblem
) -> Coupling:
    """The space-space cells of two spacecraft on the bins of ``problem``."""
    sc = tl_a.scenario
    mids = problem.bin_start_s + 0.5 * problem.resolution_s
    u, v = space_space_uv(tl_a.geometry, tl_b.geometry, mids, sc.mission.wavelength_m)
    cells = uv_cells(
        u,
        v,
        sc.mission.long_baseline_glambda,
        sc.planner.cell_radial_glambda,
        sc.planner.cell_angle_deg,
    )
    for arr in (cells, u, v):
        arr.flags.writeable = False
    weight = noise_weight(tl_a.spacecraft.antenna, tl_b.spacecraft.antenna)
    return Coupling(a, b, cells, u, v, weight)


@dataclass(frozen=True)
class EnergyUnits:
    """The battery model in integers (hundredths of a Wh per bin), shared by the planners.

    Generation is rounded down, loads up, charge efficiency down and the cost of discharge
    up, so a plan that holds here holds for the true battery.
    """

    gen: IntArray  # (rolls, bins)
    bus: int
    observing: int
    link: int
    slew: int
    desat: int
    cap: int
    floor: int
    soc0: int
    eff_in: int  # per mille
    eff_out: int  # per mille of the energy drawn
    max_in: int

    @classmethod
    def build(
        cls, generation_w: FloatArray, loads: Loads, bat: Battery, soc0_wh: float, res_s: float
    ) -> EnergyUnits:
        per_bin = res_s / 3600.0 * 100

        def up(w: float) -> int:
            return math.ceil(w * per_bin - 1e-9)

        gen = np.floor(generation_w * per_bin + 1e-9).astype(np.int64)
        gen.flags.writeable = False
        return cls(
            gen=gen,
            bus=up(loads.bus_w),
            observing=up(loads.observing_w),
            link=up(loads.link_w),
            slew=up(loads.slew_w),
            desat=up(loads.desat_w),
            cap=math.floor(bat.capacity_wh * 100),
            floor=math.ceil(bat.min_soc * bat.capacity_wh * 100),
            soc0=min(math.floor(soc0_wh * 100), math.floor(bat.capacity_wh * 100)),
            eff_in=math.floor(bat.charge_efficiency * 1000),
            eff_out=math.ceil(1000 / bat.discharge_efficiency),
            max_in=math.floor(bat.max_charge_w * per_bin),
        )

    def net(
        self,
        roll: IntArray,
        scan: BoolArray,
        data: BoolArray,
        slew: BoolArray,
        desat: BoolArray,
    ) -> list[int]:
        """Each bin's supply less its load (hundredths of a Wh) for given per-bin decisions."""
        roll = np.asarray(roll)
        nb = roll.size
        low = self.gen.min(axis=0)
        supply = np.where(roll < 0, low, self.gen[np.maximum(roll, 0), np.arange(nb)])

        def on(x: BoolArray) -> IntArray:
            return np.asarray(x).astype(np.int64)

        load = (
            self.bus
            + self.observing * on(scan)
            + self.link * on(data)
            + self.slew * on(slew)
            + self.desat * on(desat)
        )
        result: list[int] = (supply - load).tolist()
        return result

    def gains(self, nets: Sequence[int]) -> list[int]:
        """Each bin's change of charge, in thousandths, before the cap: the charge limit and
        efficiency on a surplus, the cost of discharge on a deficit."""
        n = np.asarray(nets, np.int64)
        out: list[int] = (
            self.eff_in * np.clip(n, 0, self.max_in) - self.eff_out * np.maximum(-n, 0)
        ).tolist()
        return out

    def charge_from(self, level: int, nets: Sequence[int]) -> list[int]:
        """Charge at each bin boundary from ``level``, through bins of net supply ``nets``:
        the most the planner's inequalities allow (surplus beyond the charge limit or a full
        battery spilled). Nondecreasing in ``level``."""
        # On Python integers (the same floor division): a per-bin loop on numpy scalars
        # costs ten times as much.
        cap = self.cap
        out = [level]
        for gain in self.gains(nets):
            level = min(cap, (1000 * level + gain) // 1000)
            out.append(level)
        return out

    def least_start(self, nets: Sequence[int]) -> int:
        """The least charge from which bins of net supply ``nets`` keep the battery at or
        above its floor at every boundary after the first (``cap + 1`` if none does): the
        update ``min(cap, (1000 * level + gain) // 1000)`` reaches ``t`` exactly when
        ``t <= cap`` and ``level >= ceil(t - gain / 1000)``, so one pass backwards."""
        cap, floor = self.cap, self.floor
        gains = self.gains(nets)
        need = floor if gains else 0
        for k in range(len(gains) - 1, -1, -1):
            if need > cap:
                return cap + 1
            need = -((gains[k] - 1000 * need) // 1000)  # ceil((1000 * need - gain) / 1000)
            if k:
                need = max(need, floor)
        return min(max(need, 0), cap + 1)

    def simulate(
        self,
        roll: IntArray,
        scan: BoolArray,
        data: BoolArray,
        slew: BoolArray,
        desat: BoolArray,
    ) -> IntArray:
        """Charge at each bin boundary (hundredths of a Wh) for given per-bin decisions."""
        nets = self.net(roll, scan, data, slew, desat)
        return np.array(self.charge_from(int(self.soc0), nets), dtype=np.int64)


#: epochs a bin is sampled at for the array's output (its least counts) and the turn to the Sun
BIN_SAMPLES = 7


def bin_epochs(edges: FloatArray, samples: int = BIN_SAMPLES) -> FloatArray:
    """``samples`` epochs across each bin, both edges included, bin by bin."""
    width = edges[1] - edges[0]
    return (edges[:-1, None] + width * np.linspace(0.0, 1.0, samples)[None, :]).ravel()


def bin_generation_w(tl: Timeline, edges: FloatArray, samples: int = BIN_SAMPLES) -> FloatArray:
    """Least array power over each bin, per roll state, (rolls, bins), W."""
    from vlbisched.core.power import generation_w

    snap = tl.geometry.at(bin_epochs(edges, samples))
    panel = tl.spacecraft.solar_panel
    out = np.empty((len(tl.roll_states), edges.size - 1))
    for i, r in enumerate(tl.roll_states):
        out[i] = generation_w(snap, r, panel).reshape(-1, samples).min(axis=1)
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last + 1) of each run of True."""
    runs = IntervalSet.from_mask(np.arange(mask.size + 1), np.append(mask, False))
    return [(int(a), int(b)) for a, b in runs]


def legal_scan_bins(p: PlanProblem) -> BoolArray:
    """(rolls, bins): the bins that a scan obeying the scan rules can take data in.

    A scan holds one roll, from the first bin a plan can hold it (:func:`holdable`); it lies
    in the scan window less blackouts, on days with budget left; it starts and ends with
    data and its bins without a link are handover gaps of at most ``handover_bins`` (with
    recording blocks, calibration gaps of any length too); it lasts at least
    ``min_scan_bins`` and, within one day, fits that day's budget. Any
    plan's data bins are a subset, so cells outside these bins cannot be reached, and the
    cell bound counts only the rest.
    """
    nr, nb, g = len(p.roll_states), p.n_bins, p.handover_bins
    if p.record_block_bins:
        # A calibration gap may be as long as the scan allows: no gap splits a scan.
        g = nb
    has_budget = np.array([p.budget_for(int(d)) > 0 for d in p.day], bool)
    out = np.zeros((nr, nb), bool)
    held = holdable(p)
    for r in range(nr):
        window = p.scan_ok[r] & ~p.blocked & has_budget & held[r]
        linkable = window & p.link_ok[r].any(axis=0)
        for a, b in runs(window):
            data = np.flatnonzero(linkable[a:b]) + a
            if not data.size:
                continue
            # Pieces of data bins split where more than g bins lack a link.
            cuts = np.flatnonzero(np.diff(data) > g + 1)
            firsts = np.concatenate(([data[0]], data[cuts + 1]))
            lasts = np.concatenate((data[cuts], [data[-1]]))
            for lo, hi in zip(firsts.tolist(), (lasts + 1).tolist(), strict=True):
                if hi - lo < p.min_scan_bins:
                    continue
                days = np.unique(p.day[lo:hi])
                if days.size == 1 and p.budget_for(int(days[0])) < p.min_scan_bins:
                    continue
                out[r, lo:hi] = linkable[lo:hi]
    if p.record_block_bins:
        out[:, : p.calibration_bins] = False  # each horizon opens with a calibration gap
    return out


def data_reach(p: PlanProblem, legal: BoolArray | None = None) -> BoolArray:
    """(sources, bins): where a legal scan of each source (``legal``, default
    :func:`legal_scan_bins`) could take data worth something: a bin in which some telescope
    row of that source has a (u,v) point with weight. No plan's worthwhile data lies
    outside, whatever the sources it shares the day with; so the union over sources, within
    each day's budget, bounds the data time of any plan of those sources."""
    legal = legal_scan_bins(p) if legal is None else legal
    row_source = np.asarray(p.row_source)
    seen = np.array(
        [(np.asarray(p.uv_weight)[row_source == s] > 0).any(axis=0) for s in range(len(p.sources))]
    )
    return _source_bins(p, legal) & seen


def _source_bins(p: PlanProblem, legal: BoolArray) -> BoolArray:
    """(sources, bins): where some attitude state of each source has a bin of ``legal``
    (states, bins). Indexed by ``row_source``, it gives each telescope row's."""
    state_source = np.asarray(p.state_source)
    return np.array([legal[state_source == s].any(axis=0) for s in range(len(p.sources))])


def _pointable(p: PlanProblem, n_sources: int) -> BoolArray:
    """(sources, bins): where a scan on each source may point: its scan window in a state
    a plan can hold there (:func:`holdable`), no blackout, and a link of any attitude
    state or a recording gap (a handover gap bin of a scan needs only that some data
    literal exists there, whatever its source)."""
    state_source = np.asarray(p.state_source)
    out = np.zeros((n_sources, p.n_bins), bool)
    linked = p.link_ok.any(axis=(0, 1)) | bool(p.record_block_bins)
    window = p.scan_ok & holdable(p)
    for s in range(n_sources):
        out[s] = window[state_source == s].any(axis=0) & ~p.blocked & linked
    return out


def holdable(p: PlanProblem) -> BoolArray:
    """(states, bins): where a plan can hold each attitude state. With a state carried in,
    another state is reached no sooner than the quickest chain of slews to it, the first
    starting at bin 0 (``slew_matrix``, -1 where no slew goes); without one, anywhere."""
    n, nb = len(p.roll_states), p.n_bins
    r0 = p.initial_state()
    out = np.ones((n, nb), bool)
    if r0 is None:
        return out
    assert p.slew_matrix is not None  # filled in by __post_init__
    far = np.int64(nb + 1)
    d = np.where(np.asarray(p.slew_matrix) >= 0, p.slew_matrix, far).astype(np.int64)
    np.fill_diagonal(d, 0)
    for k in range(n):  # Floyd-Warshall: n is a handful of states
        d = np.minimum(d, d[:, [k]] + d[[k], :])
    first = np.minimum(d[r0], far)
    out &= np.arange(nb)[None, :] >= first[:, None]
    return out


def _day_caps(p: PlanProblem) -> dict[int, int]:
    """Scan bins each UTC day of the horizon may hold (its budget, at least 0)."""
    return {int(d): max(0, p.budget_for(int(d))) for d in np.unique(p.day).tolist()}


def _top_budget(p: PlanProblem) -> int:
    """The most scan bins any UTC day of the horizon may hold."""
    return max(_day_caps(p).values(), default=0)


#: the programme's "no such state" value: far below any worth, with room to add to it
_NEG = np.int64(-(1 << 60))


def scan_runs_bound(
    p: PlanProblem,
    start: IntArray,
    more: IntArray | None = None,
    runs_out: list[Any] | None = None,
    idle_out: list[Any] | None = None,
) -> int:
    """An upper bound on what a plan's scans are worth, by dynamic programming over the
    bins: the best choice of runs of pointable bins (:func:`_pointable`), each on one
    source and at least ``min_scan_bins`` long, within each UTC day's budget, a bin of
    source ``s`` worth ``start[s, b]`` where a run starts and ``more[s, b]`` where it goes
    on (``more`` defaults to ``start``). Every plan's scans are such runs (the horizon cuts
    none short; two sources are a slew apart), so no plan scores more where its worth is
    at most this; rolls, slews, handovers, desaturations and the battery are left out.
    State: each source's run length up to the minimum, or none, and the budget used that
    day. ``runs_out``: given, it receives the best runs' bins, (sources, bins) bool;
    ``idle_out``: the best value up to each bin with that bin not scanned, per budget
    used (:func:`forced_scan_bins` reads it)."""
    nb, lo = p.n_bins, max(1, p.min_scan_bins)
    start = np.atleast_2d(np.asarray(start, np.int64))
    more = start if more is None else np.atleast_2d(np.asarray(more, np.int64))
    ns = start.shape[0]
    possible, caps, top = _pointable(p, ns), _day_caps(p), _top_budget(p)
    if nb == 0 or top == 0:
        if runs_out is not None:
            runs_out.append(np.zeros((ns, nb), bool))
        return 0
    neg = _NEG
    # After bin b: off[u], bin b not scanned; run[s, l - 1, u], bin b the l-th bin of a run
    # on source s (l capped at lo); u bins of the day's budget used
    off = np.full(top + 1, neg, np.int64)
    off[0] = 0
    run = np.full((ns, lo, top + 1), neg, np.int64)
    trace = runs_out is not None
    ended: list[Any] = []  # per bin: the source whose run ended (-1: none), per u
    kept: list[Any] = []  # per bin: whether a full run went on (else it just got full)
    reset: dict[int, tuple[Any, Any]] = {}  # at a day's first bin: the u each state had
    day = p.day[0]
    pointable = np.asarray(possible.any(axis=0), dtype=bool).tolist()
    empty = False  # no run under way after the bin before
    for b in range(nb):
        if p.day[b] != day:
            day = p.day[b]
            if trace:
                reset[b] = (int(off.argmax()), run.argmax(axis=2))
            off[0], off[1:] = off.max(), neg
            run[:, :, 0], run[:, :, 1:] = run.max(axis=2), neg
        elif empty and not pointable[b]:
            # Nothing to scan and no run to end: the state stays as it is.
            if trace:
                ended.append(np.full(top + 1, -1))
                kept.append(np.zeros((ns, top + 1), bool))
            if idle_out is not None:
                idle_out.append(off.copy())
            continue
        cap = caps[int(day)]
        nxt = np.full_like(run, neg)
        went_on = np.zeros((ns, top + 1), bool)
        if cap > 0:
            w0, w1 = start[:, b, None], more[:, b, None]
            nxt[:, 0, 1:] = off[None, :-1] + w0
            nxt[:, 1:, 1:] = run[:, :-1, :-1] + w1[:, :, None]
            on_full = run[:, lo - 1, :-1] + w1
            went_on[:, 1:] = on_full > nxt[:, lo - 1, 1:]
            nxt[:, lo - 1, 1:] = np.maximum(nxt[:, lo - 1, 1:], on_full)
            nxt[~possible[:, b]] = neg
            nxt[:, :, cap + 1 :] = neg
        full = run[:, lo - 1]
        if trace:
            best_src = full.argmax(axis=0)
            ended.append(np.where(full.max(axis=0) > off, best_src, -1))
            kept.append(went_on)
        off = np.maximum(off, full.max(axis=0))  # a run may end once long enough
        run = nxt
        empty = not pointable[b]
        if idle_out is not None:
            idle_out.append(off.copy())
    value = int(max(off.max(), run[:, lo - 1].max(), 0))
    if trace:
        assert runs_out is not None
        runs_out.append(_trace_runs(off, run, ended, kept, reset, lo, nb, ns))
    return value


def source_gaps(p: PlanProblem) -> IntArray:
    """(sources, sources): the fewest bins between a scan bin of one source and the next
    of another, the quickest chain of slews between any of their attitude states
    (``slew_matrix``; no slew from a state to itself); 0 on the diagonal."""
    assert p.slew_matrix is not None  # filled in by __post_init__
    n, ns = len(p.roll_states), len(p.sources)
    far = np.int64(p.n_bins + 1)
    d = np.where(np.asarray(p.slew_matrix) >= 0, p.slew_matrix, far).astype(np.int64)
    np.fill_diagonal(d, 0)
    for k in range(n):  # Floyd-Warshall: n is a handful of states
        d = np.minimum(d, d[:, [k]] + d[[k], :])
    of = np.asarray(p.state_source)
    out = np.zeros((ns, ns), np.int64)
    for a in range(ns):
        for b in range(ns):
            if a != b and (of == a).any() and (of == b).any():
                out[a, b] = min(int(d[np.ix_(of == a, of == b)].min()), int(far))
    return out


def slewed_runs_bound(
    p: PlanProblem, credit: IntArray, gaps: IntArray, runs_out: list[Any] | None = None
) -> int:
    """:func:`scan_runs_bound` with two rules more: a run of one source starts at least
    ``gaps[s, s2]`` idle bins after a run of another ends (:func:`source_gaps`), and a run
    that starts again on the source of the run before, ``t`` idle bins after it, is worth
    ``credit[t, s, b]`` at its first bin ``b`` (``t`` capped at ``K = len(credit) - 1``; the
    cap, after another source, or with nothing before: ``credit[K]``); a run going on is
    worth ``credit[0]``. So a credit paid once per key run entered (:func:`_run_credit`) is
    not paid again by a scan that stops and starts inside the same run: ``credit[t]``
    holds the runs that start within the ``t`` idle bins or at ``b``. State: the source of
    the last run and the idle bins since it ended (up to K), or a run under way and its
    length up to the minimum scan, with the budget used that day."""
    nb, lo = p.n_bins, max(1, p.min_scan_bins)
    credit = np.asarray(credit, np.int64)
    big_k, ns = credit.shape[0] - 1, credit.shape[1]
    possible, caps, top = _pointable(p, ns), _day_caps(p), _top_budget(p)
    if nb == 0 or top == 0:
        if runs_out is not None:
            runs_out.append(np.zeros((ns, nb), bool))
        return 0
    if big_k < 1:
        raise ValueError("slewed_runs_bound needs credit for at least one idle bin")
    k1 = big_k + 1
    gaps = np.minimum(np.asarray(gaps, np.int64), big_k)
    own = np.arange(ns)
    # the distinct gaps between two sources, and each pair's among them
    levels, level_of = np.unique(np.where(np.eye(ns, dtype=bool), big_k, gaps), return_inverse=True)
    level_of = level_of.reshape(ns, ns)
    trace_on = runs_out is not None
    # A value and where it came from in one integer, so one max finds both: the value
    # shifted up by two fields of ``bits``, the idle bins t and the source s below it.
    bits = max(big_k, ns - 1, 1).bit_length()
    mask = (1 << bits) - 1
    neg = -(1 << (61 - 2 * bits))  # "no such state", shifted twice still inside int64
    if -neg < 1 << 44:
        raise ValueError("slewed_runs_bound: too many sources or idle bins to pack")
    ts = np.arange(k1)[None, :, None]
    # off[s, t, u]: the last run on s ended t idle bins ago (t = K: K or more, or none yet;
    # t = 0, before a bin: it ended at the bin before); run[s, l - 1, u]: the bin the l-th
    # of a run on s (l capped at lo); u: the day's budget used
    off = np.full((ns, k1, top + 1), neg, np.int64)
    off[:, big_k, 0] = 0
    run = np.full((ns, lo, top + 1), neg, np.int64)
    nxt = np.empty_like(run)
    trace: list[Any] = []
    day = p.day[0]
    pointable = np.asarray(possible.any(axis=0), dtype=bool).tolist()
    quiet = 0  # bins since the last pointable one: after K + 1, nothing changes
    for b in range(nb):
        reset = None
        if p.day[b] != day:
            day = p.day[b]
            if trace_on:
                reset = (off.argmax(axis=2), run.argmax(axis=2))
            off[:, :, 0], off[:, :, 1:] = off.max(axis=2), neg
            run[:, :, 0], run[:, :, 1:] = run.max(axis=2), neg
        elif not pointable[b] and quiet > big_k:
            if trace_on:
                trace.append(None)  # idle at t = K, as the bin before
            continue
        quiet = 0 if pointable[b] else quiet + 1
        full = run[:, lo - 1]
        ended = full > neg // 2
        off[:, 0] = full  # off is now the state before bin b
        cap = caps[int(day)]
        nxt.fill(neg)
        came = kept = None
        if cap > 0 and pointable[b]:
            # the same source, t idle bins on, at credit[t]
            again = (((off + credit[:, :, b].T[:, :, None]) << bits) | ts).max(axis=1)
            best = again >> bits
            # another source, at least its gap on, at credit[K]
            packed = (off << bits) | ts
            tails = np.stack([packed[:, g:].max(axis=1) for g in levels.tolist()])
            other = (tails[level_of, own[:, None]] << bits) | own[:, None, None]  # (s, s2, u)
            other[own, own] = neg << (2 * bits)
            other = other.max(axis=0)
            o_best = (other >> (2 * bits)) + credit[big_k, :, b, None]
            if trace_on:
                from_other = (other & mask) * k1 + ((other >> bits) & mask)
                came = np.where(o_best > best, from_other, own[:, None] * k1 + (again & mask))
            best = np.maximum(best, o_best)
            w1 = credit[0, :, b, None]
            nxt[:, 0, 1:] = best[:, :-1]
            nxt[:, 1:, 1:] = run[:, :-1, :-1] + w1[:, :, None]
            on_full = run[:, lo - 1, :-1] + w1
            if trace_on:
                kept = np.zeros((ns, top + 1), bool)
                kept[:, 1:] = on_full > nxt[:, lo - 1, 1:]
            np.maximum(nxt[:, lo - 1, 1:], on_full, out=nxt[:, lo - 1, 1:])
            nxt[~possible[:, b]] = neg
            nxt[:, :, cap + 1 :] = neg
        if trace_on:
            trace.append((ended, came, kept, off[:, big_k] > off[:, big_k - 1], reset))
        # bin b idle: every t one more, K staying K
        top_k = np.maximum(off[:, big_k - 1], off[:, big_k])
        off[:, 1:] = off[:, :-1].copy()
        off[:, big_k], off[:, 0] = top_k, neg
        run, nxt = nxt, run
    value = int(max(off.max(), run[:, lo - 1].max(), 0))
    if runs_out is not None:
        runs_out.append(_trace_slewed(off, run, trace, lo, big_k, nb, ns))
    return value


def _trace_slewed(
    off: Any, run: Any, trace: list[Any], lo: int, big_k: int, nb: int, ns: int
) -> BoolArray:
    """The bins of the best runs :func:`slewed_runs_bound` found, walked back from the end."""
    on = np.zeros((ns, nb), bool)
    k1 = big_k + 1
    if off.max() >= run[:, lo - 1].max():
        s, t, u = (int(x) for x in np.unravel_index(off.argmax(), off.shape))
        idle = True
    else:
        s, u = (int(x) for x in np.unravel_index(run[:, lo - 1].argmax(), run[:, lo - 1].shape))
        t, idle = lo - 1, False
    for b in range(nb - 1, -1, -1):
        if trace[b] is None:
            continue  # idle at t = K before and after
        ended, came, kept, stayed, reset = trace[b]
        # the state after bin b is (idle, s, t, u); find the one after bin b - 1
        if idle:
            t = big_k if t == big_k and stayed[s, u] else t - 1
            if t == 0:  # nothing idle before: a run ended at b - 1, or off at t = 0
                idle, t = not ended[s, u], (0 if not ended[s, u] else lo - 1)
        else:
            on[s, b] = True
            u -= 1
            if t == lo - 1 and kept[s, u + 1]:
                pass  # the run went on, full already
            elif t == 0:
                s, t = divmod(int(came[s, u]), k1)
                idle = not (t == 0 and ended[s, u])
                t = lo - 1 if not idle else t
            else:
                t -= 1
        if reset is not None and b > 0:
            u = int(reset[0][s, t]) if idle else int(reset[1][s, t])
    return on


def forced_scan_bins(
    p: PlanProblem, weight: IntArray, known: tuple[int, list[Any]] | None = None
) -> tuple[int, BoolArray]:
    """The best value of :func:`scan_runs_bound` (one worth per bin and source, ``weight``)
    and the bins that every choice of runs reaching it scans: the best value with a bin
    not scanned, forward to it and backward from it, falls short there. A plan whose
    scans reach the bound scans these bins. ``known``: the forward pass's value and
    ``idle_out``, when it has run already."""
    nb, lo = p.n_bins, max(1, p.min_scan_bins)
    weight = np.atleast_2d(np.asarray(weight, np.int64))
    ns = weight.shape[0]
    if known is None:
        idle: list[Any] = []
        known = scan_runs_bound(p, weight, idle_out=idle), idle
    value, idle = known
    if len(idle) != nb:
        return value, np.zeros(nb, bool)
    possible = _pointable(p, ns)
    pointable = np.asarray(possible.any(axis=0), dtype=bool).tolist()
    caps = _day_caps(p)
    top = idle[0].size - 1
    neg = _NEG
    # After bin b, the best value of the bins after it: back_off[u] from no scan,
    # back_run[s, l - 1, u] from the l-th bin of a run on s (the horizon end needs l = lo)
    back_off = np.zeros(top + 1, np.int64)
    back_run = np.full((ns, lo, top + 1), neg, np.int64)
    back_run[:, lo - 1] = 0
    forced = np.zeros(nb, bool)
    forced[nb - 1] = int((idle[nb - 1] + back_off).max()) < value
    for b in range(nb - 2, -1, -1):
        c = b + 1  # the bin the transitions go into
        if not pointable[c] and p.day[c] == p.day[b]:
            # Nothing to scan at c: after b, only no scan or a full run goes on.
            back_run = np.full_like(back_run, neg)
            back_run[:, lo - 1] = back_off[None, :]
            forced[b] = int((idle[b] + back_off).max()) < value
            continue
        cap = caps[int(p.day[c])]
        ahead_run = back_run.copy()
        ahead_run[~possible[:, c]] = neg
        ahead_run[:, :, cap + 1 :] = neg
        ahead_run[:, :, 0] = neg
        w = weight[:, c, None]
        on_off = np.full(top + 1, neg, np.int64)
        on_off[:-1] = (ahead_run[:, 0, 1:] + w).max(axis=0)
        new_off = np.maximum(back_off, on_off)
        new_run = np.full_like(back_run, neg)
        grown = np.r_[np.arange(1, lo), lo - 1]  # the run's next length, capped
        new_run[:, :, :-1] = ahead_run[:, grown, 1:] + w[:, :, None]
        new_run[:, lo - 1] = np.maximum(new_run[:, lo - 1], back_off[None, :])
        if p.day[c] != p.day[b]:
            # the budget starts again at bin c: every state after b goes on from u = 0
            new_off[:] = new_off[0]
            new_run[:, :, :] = new_run[:, :, :1]
        back_off, back_run = new_off, new_run
        forced[b] = int((idle[b] + back_off).max()) < value
    return value, forced


def _trace_runs(
    off: Any,
    run: Any,
    ended: list[Any],
    kept: list[Any],
    reset: dict[int, Any],
    lo: int,
    nb: int,
    ns: int,
) -> BoolArray:
    """The bins of the best runs :func:`scan_runs_bound` found, walked back from the end."""
    on = np.zeros((ns, nb), bool)
    full = run[:, lo - 1]
    if off.max() >= full.max():
        src, length, u = -1, 0, int(off.argmax())
    else:
        src, u = (int(x) for x in np.unravel_index(full.argmax(), full.shape))
        length = lo
    for b in range(nb - 1, -1, -1):
        # the state after bin b is (src, length, u); find the one after bin b - 1
        if src < 0:
            prev = int(ended[b][u])
            if prev >= 0:
                src, length = prev, lo
        else:
            on[src, b] = True
            u -= 1
            if length == lo and kept[b][src, u + 1]:
                pass  # the run was full already
            elif length == 1:
                src, length = -1, 0
            else:
                length -= 1
        if b in reset and b > 0:
            u_off, u_run = reset[b]
            u = u_off if src < 0 else int(u_run[src, length - 1])
    return on


def _cell_runs(
    p: PlanProblem, legal: BoolArray, best_rows: bool = False, held: IntArray | None = None
) -> tuple[IntArray, IntArray, IntArray, IntArray, IntArray] | None:
    """The cells of each source that a legal scan can take, as coverage keys: per run of
    bins where a key is seen, its source, first and last bin and key; and per key its worth.

    A cell's worth is the best weight among the telescope rows that see it in the plan's
    data, so it is split in layers, one per weight level ``v`` of its source's rows: the
    layer is seen where a row of weight at least ``v`` sees the cell, and is worth ``v``
    less the next level down. A plan's weight for the cell is the sum of the layers it
    sees; counting each at the cell's best weight wherever any row sees it would credit a
    small dish's bins with the largest dish's weight. ``held`` (per cell): weights a plan
    already holds; a layer is worth only what it adds above them. ``best_rows``: one key
    per cell, seen only by the rows of its best weight, worth that weight. Keys worth
    nothing are left out; None when no key is left."""
    ns = len(p.sources)
    state_source = np.asarray(p.state_source)
    row_source = np.asarray(p.row_source)
    weights = np.asarray(p.weights, np.int64)
    # Runs of a key fewer bins apart than the minimum scan are one: a scan that holds a
    # bin between them holds a bin of one of them, and one that goes on through both
    # fills the key once.
    join = max(0, p.min_scan_bins - 1)
    src, first, last, key, worth = [], [], [], [], []
    n_keys = 0
    for s in range(ns):
        rows = np.flatnonzero(row_source == s)
        ok = legal[state_source == s].any(axis=0)
        kk, bb = np.nonzero((p.cell[rows] >= 0) & p.long[rows] & ok[None, :])
        if not bb.size:
            continue
        cc, ww = p.cell[rows][kk, bb], weights[rows][kk]
        best = np.zeros(int(cc.max()) + 1, np.int64)
        np.maximum.at(best, cc, ww)
        base = np.zeros_like(best) if held is None else held[: best.size]
        levels = np.unique(ww)[::-1]
        for i, level in enumerate(levels.tolist()):
            below = int(levels[i + 1]) if i + 1 < levels.size and not best_rows else 0
            seen = ww == best[cc] if best_rows else ww >= level
            if best_rows:
                seen &= best[cc] == level
            gain = level - np.maximum(below, base)  # per cell
            seen &= gain[cc] > 0
            if not seen.any():
                continue
            pairs = np.unique(np.stack([cc[seen], bb[seen]], axis=1), axis=0)  # cell, bin
            c, b = pairs[:, 0], pairs[:, 1]
            opens = np.r_[True, (c[1:] != c[:-1]) | (b[1:] > b[:-1] + 1 + join)]
            closes = np.r_[opens[1:], True]
            used, index = np.unique(c, return_inverse=True)
            src.append(np.full(int(opens.sum()), s))
            first.append(b[opens])
            last.append(b[closes])
            key.append(n_keys + index[opens])
            worth.append(gain[used])
            n_keys += used.size
    if not n_keys:
        return None
    src_r, first_r, last_r, key_r = (np.concatenate(x) for x in (src, first, last, key))
    return src_r, first_r, last_r, key_r, np.concatenate(worth)


def _run_credit(
    p: PlanProblem, runs_of: tuple[IntArray, ...], credit: IntArray
) -> tuple[IntArray, IntArray]:
    """Worth arrays (start, more) of :func:`scan_runs_bound` that pay ``credit`` per key
    for each of its runs a scan enters: by starting inside it or going on into its first
    bin."""
    src_r, first_r, last_r, key_r = runs_of[:4]
    ns, nb = len(p.sources), p.n_bins
    start = np.zeros((ns, nb + 1), np.int64)
    more = np.zeros((ns, nb), np.int64)
    c = credit[key_r]
    np.add.at(start, (src_r, first_r), c)
    np.add.at(start, (src_r, last_r + 1), -c)
    np.add.at(more, (src_r, first_r), c)
    return np.cumsum(start, axis=1)[:, :nb], more


def _reentry_credit(
    p: PlanProblem, runs_of: tuple[IntArray, ...], credit: IntArray, big_k: int
) -> IntArray:
    """Worth arrays of :func:`slewed_runs_bound`, (K + 1, sources, bins): ``[t, s, b]``
    pays ``credit`` per key for each of its runs that holds bin ``b`` and starts at most
    ``t`` bins before it (``t = K``: every run holding ``b``)."""
    src_r, first_r, last_r, key_r = runs_of[:4]
    ns, nb = len(p.sources), p.n_bins
    c = credit[key_r]
    out = np.zeros((big_k + 1, ns, nb + 1), np.int64)
    for t in range(big_k + 1):
        end = last_r if t == big_k else np.minimum(last_r, first_r + t)
        np.add.at(out[t], (src_r, first_r), c)
        np.add.at(out[t], (src_r, end + 1), -c)
    return np.cumsum(out, axis=2)[:, :, :nb]


def _entered(runs_of: tuple[IntArray, ...], on: BoolArray, n_keys: int) -> FloatArray:
    """How many of each key's runs the scans ``on`` (sources, bins) enter."""
    src_r, first_r, last_r, key_r = runs_of[:4]
    ns = on.shape[0]
    entry = on & ~np.concatenate([np.zeros((ns, 1), bool), on[:, :-1]], axis=1)
    seen = np.concatenate([np.zeros((ns, 1), np.int64), np.cumsum(entry, axis=1)], axis=1)
    # A run is entered where a scan holds its first bin or starts inside it.
    hit = on[src_r, first_r] | (seen[src_r, last_r + 1] > seen[src_r, first_r + 1])
    return np.bincount(key_r, weights=hit.astype(np.float64), minlength=n_keys).astype(np.float64)


#: subgradient rounds of :func:`cell_runs_bound`'s Lagrangian, at most
LAGRANGE_ROUNDS = 20
#: the idle bins :func:`slewed_runs_bound` counts at most (a longer slew counts as this
#: long): its state grows with them
MAX_IDLE_BINS = 64


class _Polyak:
    """Subgradient steps of a Lagrangian bound towards ``target`` (Polyak's step, its scale
    halved after three rounds without a better bound); keeps the least bound."""

    def __init__(self, target: int | None) -> None:
        self.target = target
        self.best: int | None = None
        self.theta, self.stale = 1.0, 0

    def done(self, bound: int) -> bool:
        """Keep ``bound``; whether to stop: no target, reached, or the steps too small."""
        if self.best is None or bound < self.best:
            self.best, self.stale = bound, 0
        else:
            self.stale += 1
            if self.stale >= 3:
                self.theta, self.stale = self.theta / 2, 0
        return self.target is None or self.best <= self.target or self.theta < 1e-3

    def step(self, bound: int, g: FloatArray) -> float | None:
        """The step along ``-g`` (None when ``g`` is 0: no move left)."""
        norm = float((g * g).sum())
        if norm == 0.0 or self.target is None:
            return None
        return self.theta * (bound - self.target) / norm


def cell_runs_bound(
    p: PlanProblem,
    legal: BoolArray,
    target: int | None = None,
    rounds: int = LAGRANGE_ROUNDS,
    held: IntArray | None = None,
) -> int:
    """An upper bound on a plan's weighted cells (hundredths) that counts the budget and
    the minimum scan. Each layer of a cell (:func:`_cell_runs`), worth ``w``, is a set of
    bins where telescope rows of its source and weight see it and a legal scan (``legal``,
    :func:`legal_scan_bins`) could take data; a plan holds it only by entering one of that
    set's runs. A credit ``lam <= w`` for each run a scan enters, plus ``w - lam`` for
    every layer, is a bound for any ``lam`` in [0, w] (Lagrangian relaxation of "each layer
    counts once"), and :func:`scan_runs_bound` finds the best runs for it; with several
    sources, :func:`slewed_runs_bound`, which holds runs of two sources a slew apart and pays
    a run once when a scan stops and starts again inside it. ``lam`` starts
    at ``w`` (or at 0, where that bound is less) and moves by subgradient steps (Polyak's,
    towards ``target``, a plan's value when known) where the best runs enter a layer twice
    or more, or never; the least bound is kept, and the rounds stop once it reaches
    ``target``. ``held``: weights (per cell) a plan already holds; what a cell adds is the
    rest."""
    ns, nb = len(p.sources), p.n_bins
    runs_of = _cell_runs(p, legal, held=held)
    if runs_of is None:
        return 0
    w = runs_of[4]
    lam = w.copy()
    steps = _Polyak(target)
    gaps = source_gaps(p)
    big_k = min(int(gaps.max()), MAX_IDLE_BINS)
    for _ in range(max(1, rounds)):
        found: list[Any] = []
        if big_k:
            value = slewed_runs_bound(p, _reentry_credit(p, runs_of, lam, big_k), gaps, found)
        else:
            value = scan_runs_bound(p, *_run_credit(p, runs_of, lam), found)
        bound = int((w - lam).sum()) + value
        if steps.best is None and int(w.sum()) < bound:
            # Every cell once (no credit) is the better start: where the runs reach most
            # cells again and again, as when the budget binds.
            lam = np.zeros_like(w)
            bound, found = int(w.sum()), [np.zeros((ns, nb), bool)]
        if steps.done(bound):
            break
        g = _entered(runs_of, found[0], w.size) - 1.0
        g[(g < 0) & (lam >= w)] = 0.0  # a credit already at its layer's worth stays there
        step = steps.step(bound, g)
        if step is None:
            break
        lam = np.clip(np.round(lam - step * g), 0, w).astype(np.int64)
    assert steps.best is not None
    return steps.best


def window_cell_bound(p: PlanProblem, plan: Any, legal: BoolArray, inside: BoolArray) -> int:
    """An upper bound on the weighted cells (hundredths) of any plan that is ``plan`` (a
    :class:`Decisions`) outside the bins ``inside``: the cells its data outside already
    fills, at their weights there, plus :func:`cell_runs_bound` of what the legal bins
    inside (``legal``, :func:`legal_scan_bins`) can add to them, with each day's budget less
    the scan bins outside: a cell counts the best weight a row gives it inside less what it
    holds outside. Runs inside may be of any length (a scan may go on from a fixed one
    outside), so the bound stays valid. Its Lagrangian rounds aim at what ``plan`` itself
    adds inside."""
    nb = p.n_bins
    inside = np.asarray(inside, bool)
    window = legal & inside[None, :nb]
    n_cells = int(p.cell.max(initial=-1)) + 1
    weights = np.broadcast_to(np.asarray(p.weights, np.int64)[:, None], p.cell.shape)

    def best_of(mask: BoolArray) -> IntArray:
        """Per cell, the best weight of a row that fills it in ``mask`` (rows, bins)."""
        mask = mask & p.long & (p.cell >= 0)
        out = np.zeros(n_cells, np.int64)
        np.maximum.at(out, p.cell[mask], weights[mask])
        return out

    outside = replace(plan, station=np.where(inside, -1, np.asarray(plan.station)))
    got = best_of(p.taken(outside))
    # The plan itself is one of those plans: what it adds is the Lagrangian rounds' target.
    own = best_of(p.taken(plan))
    scanned = np.asarray(plan.scan, bool) & ~inside
    left = {
        int(d): max(0, p.budget_for(int(d)) - int(scanned[p.day == d].sum()))
        for d in np.unique(p.day)
    }
    rest = replace(p, min_scan_bins=1, budget_by_day=left)
    gain = cell_runs_bound(rest, window, target=int((own - got).sum()), held=got)
    return int(got.sum()) + gain


def covered_data_bound(
    p: PlanProblem, legal: BoolArray, worth: IntArray, target: int, rounds: int = LAGRANGE_ROUNDS
) -> int:
    """An upper bound on the weighted data (``worth``, (sources, bins), as for
    :func:`scan_runs_bound`) of the plans that fill every cell a legal scan can reach at
    its best weight, as a plan reaching the plain cell bound does: such a plan's scans
    enter at least one run of each cell's best-weighted bins. A credit ``mu >= 0`` for each
    run a scan enters, less ``mu`` for every cell, is a bound for any ``mu`` (Lagrangian
    relaxation of "each cell at least once"); ``mu`` starts at 0 (the plain bound) and
    moves by Polyak's subgradient steps towards ``target``, a plan's data, rising on cells
    the best runs miss. The least bound is kept; the rounds stop once it reaches
    ``target``."""
    runs_of = _cell_runs(p, legal, best_rows=True)
    worth = np.atleast_2d(np.asarray(worth, np.int64))
    if runs_of is None:
        return scan_runs_bound(p, worth)
    n_keys = runs_of[4].size
    mu = np.zeros(n_keys, np.int64)
    steps = _Polyak(target)
    for _ in range(max(1, rounds)):
        start, more = _run_credit(p, runs_of, mu)
        found: list[Any] = []
        bound = scan_runs_bound(p, worth + start, worth + more, found) - int(mu.sum())
        if steps.done(bound):
            break
        g = _entered(runs_of, found[0], n_keys) - 1.0
        g[(g > 0) & (mu <= 0)] = 0.0  # a credit at 0 stays there
        step = steps.step(bound, g)
        if step is None:
            break
        mu = np.maximum(np.round(mu - step * g), 0).astype(np.int64)
    assert steps.best is not None
    return steps.best


def score(problem: PlanProblem, plan: Any) -> dict[str, Any]:
    """Objective figures of a plan's data bins (a :class:`Decisions`), whatever the planner."""
    seen = problem.taken(plan)
    long = problem.long & seen
    best: dict[int, int] = {}
    for k in range(len(problem.telescopes)):
        for c in np.unique(problem.cell[k][long[k]]).tolist():
            best[c] = max(best.get(c, 0), int(problem.weights[k]))
    minutes = problem.resolution_s / 60
    return {
        "long_baseline_cells": len(best),
        "weighted_cells": sum(best.values()) / WEIGHT_SCALE,
        "baseline_minutes": float(seen.sum() * minutes),
        "long_baseline_minutes": float(long.sum() * minutes),
        "weighted_long_baseline_minutes": float(
            (long * problem.weights[:, None]).sum() * minutes / WEIGHT_SCALE
        ),
        # every visible baseline at its uv_weight: what phase two and "time" maximise
        "weighted_data_minutes": float((problem.uv_weight * seen).sum() * minutes / WEIGHT_SCALE),
    }
