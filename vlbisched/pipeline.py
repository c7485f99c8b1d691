"""The one path from a request to a plan, for one spacecraft or several.

``plan_horizon(request)`` strings the stages together, top to bottom: events applied to the
scenario, each spacecraft's timeline on one shared Sun and Moon (one per source when the
request names several), its planning problem with the state it carries in, the space-space
couplings, the greedy plan, CP-SAT seeded with it (with charge states where the greedy plan
cannot keep the battery up), the schedules, what the battery costs, and the validator's
verdict. ``plan``, ``replan``,
each ``season`` day, each ``sweep`` point and the tools/ scripts all call it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, date, datetime
from itertools import combinations
from pathlib import Path
from typing import Any, cast

import numpy as np

from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.timeline import Timeline, compute_timeline
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.core.uv import loss_percent, uv_points
from vlbisched.errors import ScenarioError
from vlbisched.planning.events import applies_to, apply_events, with_blackouts, with_events
from vlbisched.planning.greedy import greedy_plan, greedy_result
from vlbisched.planning.planner import power_cost, solve
from vlbisched.planning.problem import (
    Coupling,
    PlanProblem,
    PlanState,
    build_coupling,
    build_problem,
    filling_view,
    with_charge_states,
)
from vlbisched.planning.result import Decisions, PlanResult, power_ok
from vlbisched.progress import Progress
from vlbisched.scenario import Scenario
from vlbisched.schedules.files import (
    PairRecord,
    PlanManifest,
    Provenance,
    outage_records,
    package_version,
    scenario_sha256,
)
from vlbisched.schedules.schedule import Schedule, from_plan, solver_record, write_plan
from vlbisched.schedules.validate import validate_plan, verdict

__all__ = ["Plan", "PlanRequest", "plan_horizon"]

PLANNERS = ("cp-sat", "greedy")


@dataclass(frozen=True)
class PlanRequest:
    """Everything that makes a plan. ``spacecraft`` None plans every spacecraft jointly.

    ``start_utc`` and the blackouts' ends may be given as anything
    :func:`~vlbisched.core.times.utc_datetime` takes (aware datetimes, ISO strings, numpy
    datetime64, astropy or Skyfield times); they are kept as aware UTC datetimes.
    """

    scenario: Scenario
    source: str
    start_utc: TimeLike
    days: float = 1.0
    spacecraft: tuple[str, ...] | None = None
    states: Mapping[str, PlanState] = field(default_factory=dict)
    events: tuple[Any, ...] = ()
    blackouts: tuple[tuple[TimeLike, TimeLike], ...] = ()
    planner: str = "cp-sat"
    time_limit_s: float | None = None
    #: scan seconds already used per spacecraft and UTC date (a replan's kept part)
    used_scan_s: Mapping[str, Mapping[date, float]] = field(default_factory=dict)
    #: validate every schedule at 1 s before returning (the verdict goes in the manifest)
    validate: bool = True
    #: price the battery when it binds (the horizon planned again with an unlimited one)
    power_cost: bool = True
    #: a progress bar of the stages on stderr (shown on a terminal only)
    progress: bool = False
    #: per spacecraft, the plan CP-SAT starts from instead of the greedy one, made from its
    #: problem (a repair's: the old plan cut where the events break it)
    hints: Mapping[str, Callable[[PlanProblem], Decisions]] = field(default_factory=dict)
    #: seconds from the start whose decisions the hints fix (a repair pins its prefix)
    fixed_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_utc", utc_datetime(self.start_utc, "PlanRequest start_utc"))
        spans = tuple(
            (
                utc_datetime(a, f"PlanRequest blackouts[{i}] start"),
                utc_datetime(b, f"PlanRequest blackouts[{i}] end"),
            )
            for i, (a, b) in enumerate(self.blackouts)
        )
        object.__setattr__(self, "blackouts", spans)


@dataclass
class Plan:
    request: PlanRequest
    scenario: Scenario  # the request's, with the events' orbits and weights
    timelines: list[Timeline]
    problems: list[PlanProblem]
    couplings: list[Coupling]
    greedy: PlanResult
    result: PlanResult
    schedules: list[Schedule]
    event_log: list[str]
    losses_percent: dict[str, float]
    violations: list[tuple[str, Any]] | None = None
    #: the command line that asked for the plan (None from Python), for its provenance
    command: str | None = None
    created_utc: datetime = field(default_factory=lambda: datetime.now(UTC))
    #: per spacecraft, a timeline per source (``timelines`` holds the first of each)
    source_timelines: list[list[Timeline]] = field(default_factory=list)

    @property
    def valid(self) -> bool | None:
        return None if self.violations is None else not self.violations

    def manifest(self) -> PlanManifest:
        checked = None if self.violations is None else verdict(self.violations, self.schedules)
        return PlanManifest(
            scenario_name=self.scenario.name,
            source=self.request.source,
            start_utc=self.timelines[0].horizon.start_utc,
            days=self.request.days,
            spacecraft=[s.spacecraft for s in self.schedules],
            solver=self.schedules[0].solver,
            pairs=[PairRecord(**vars(f)) for f in self.result.pairs],
            losses_percent={k: round(v, 3) for k, v in self.losses_percent.items()},
            events=self.event_log,
            outages=outage_records(self.request.events),
            verdict=checked,
            provenance=Provenance(
                vlbisched_version=package_version(),
                scenario_sha256=scenario_sha256(self.scenario.model_dump(mode="json")),
                command=self.command,
                created_utc=self.created_utc.replace(microsecond=0),
            ),
        )

    def write(self, out_dir: str | Path) -> list[Path]:
        return write_plan(out_dir, self.manifest(), self.schedules)


def plan_horizon(request: PlanRequest, solar_system: SolarSystem | None = None) -> Plan:
    """Plan a horizon. ``solar_system``: Sun and Moon tables to share (they must cover it)."""
    if request.planner not in PLANNERS:
        raise ScenarioError(f"planner {request.planner!r}: expected one of {', '.join(PLANNERS)}")
    if not (math.isfinite(request.days) and request.days > 0):
        raise ScenarioError(f"days = {request.days!r}: give a positive number of days")
    # PlanRequest made these aware UTC datetimes.
    start = cast(datetime, request.start_utc)
    blackouts = cast(list[tuple[datetime, datetime]], list(request.blackouts))
    # Every blackout, whatever its origin, lives in the scenario the schedules embed.
    scenario = with_blackouts(with_events(request.scenario, list(request.events)), blackouts)
    sources = plan_sources(scenario, request.source)
    names = request.spacecraft or tuple(c.name for c in scenario.spacecraft)
    crafts = [scenario.craft(n) for n in names]
    if len(sources) > 1 and len(crafts) > 1:
        raise ScenarioError(
            f"several sources ({request.source}) are planned for one spacecraft at a time; "
            f"give --spacecraft (one of {', '.join(c.name for c in crafts)})"
        )
    system = solar_system or SolarSystem(Horizon(start, request.days * 86400.0))

    cp_sat = request.planner == "cp-sat"
    stages = len(crafts) + 1 + cp_sat + (request.power_cost and cp_sat) + request.validate
    with Progress(stages, "stages", "plan ", enabled=request.progress) as bar:
        return _plan(request, scenario, sources, start, crafts, system, bar)


def _plan(
    request: PlanRequest,
    scenario: Scenario,
    sources: Sequence[Any],
    start: datetime,
    crafts: Sequence[Any],
    system: SolarSystem,
    bar: Progress,
) -> Plan:
    timelines, problems, log = [], [], []
    by_source: list[list[Timeline]] = []
    for craft in crafts:
        bar.note(f"timeline and problem of {craft.name}")
        tls = [
            compute_timeline(
                scenario, source, start, request.days, spacecraft=craft, solar_system=system
            )
            for source in sources
        ]
        tl = tls[0]
        by_source.append(tls)
        events = [e for e in request.events if applies_to(e, craft.name)]
        problem = build_problem(tls, request.states.get(craft.name))
        problem, lines = apply_events(problem, events)
        used = request.used_scan_s.get(craft.name, {})
        if used:
            problem = replace(problem, budget_by_day=_budget_left(problem, tl.horizon, used))
        if problem.state.charging:
            # A charge carried in: the horizon starts in its charge state, whatever the
            # battery needs later.
            problem = with_charge_states(problem, tls)
        timelines.append(tl)
        problems.append(problem)
        log += [f"{craft.name}: {line}" if len(crafts) > 1 else line for line in lines]
        bar.step(f"{craft.name}: {problem.n_bins} bins")
    bar.note("greedy plan")
    couplings = [
        build_coupling(i, j, timelines[i], timelines[j], problems[i])
        for i, j in combinations(range(len(problems)), 2)
    ]

    # What the solvers plan on: the filling objective counts pixels of the filled (u,v)
    # area; the schedules' metrics are counted on ``problems``.
    def objective_view(ps: list[PlanProblem]) -> list[PlanProblem]:
        if scenario.planner.objective != "filling":
            return ps
        worth = [s.weight for s in sources]
        return [filling_view(p, scenario.mission.field_of_view_uas, worth) for p in ps]

    solving = objective_view(problems)

    greedy = greedy_result(solving, couplings)
    bar.step(f"greedy {greedy.objective:g} {greedy.objective_unit}")
    if request.planner == "greedy":
        result = greedy
    else:
        # Where the battery binds (pointing at the sources, it cannot carry the plan that
        # ignores it), CP-SAT and greedy may also turn the array to the Sun between scans.
        charge = [
            c.power is not None
            and c.power.charge_attitude == "when_needed"
            and (not power_ok(p, g) or _battery_binds(p))
            for p, c, g in zip(solving, crafts, greedy.plans, strict=True)
        ]
        if any(charge):
            pairs = zip(problems, by_source, charge, strict=True)
            problems = [with_charge_states(p, tls) if c else p for p, tls, c in pairs]
            solving = objective_view(problems)
            greedy = greedy_result(solving, couplings)
        bar.note("CP-SAT")
        fixed = 0
        if request.hints:
            hints = [request.hints[c.name](p) for c, p in zip(crafts, problems, strict=True)]
            fixed = round(request.fixed_s / problems[0].resolution_s)
            problems = [
                _end_pinned_scans(p, h, fixed) for p, h in zip(problems, hints, strict=True)
            ]
            solving = objective_view(problems)
        else:
            # Greedy's plans, their charges included (a request's own hints replace them).
            hints = list(greedy.plans)
        result = solve(solving, couplings, request.time_limit_s, hints=hints, fixed=fixed)
        bar.step(f"CP-SAT {result.status} {result.objective:g} {result.objective_unit}")
    schedules = []
    for i, (p, tl) in enumerate(zip(problems, timelines, strict=True)):
        record = solver_record(result, p)
        s = from_plan(p, tl, result.plans[i], record, result.explanations[i], by_source[i])
        schedules.append(s)
    if request.power_cost and request.planner == "cp-sat":
        bar.note("battery cost")
        _price_battery(problems, solving, schedules, result, request.time_limit_s)
        bar.step("battery priced")
    plan = Plan(
        request=request,
        scenario=scenario,
        timelines=timelines,
        problems=problems,
        couplings=couplings,
        greedy=greedy,
        result=result,
        schedules=schedules,
        event_log=log,
        losses_percent=plan_losses(
            [t for tls in by_source for t in tls],
            [p for p, tls in zip(problems, by_source, strict=True) for _ in tls],
        ),
        source_timelines=by_source,
    )
    if request.validate:
        bar.note("validation at 1 s")
        plan.violations = validate_plan(plan.manifest(), schedules)
        bar.step(f"{len(plan.violations)} violations")
    return plan


def plan_sources(scenario: Scenario, names: str) -> list[Any]:
    """The sources a request names, comma-separated ("M87,SgrA"), each once."""
    keys = [n.strip() for n in names.split(",")]
    if not all(keys):
        raise ScenarioError(
            f"sources {names!r}: give source names separated by commas, e.g. M87,SgrA"
        )
    found = [scenario.source(k) for k in keys]
    seen = [s.name for s in found]
    if len(set(seen)) < len(seen):
        raise ScenarioError(f"sources {names!r} name one source twice; list each once")
    return found


def _end_pinned_scans(p: PlanProblem, hint: Decisions, fixed: int) -> PlanProblem:
    """No scan in the first free bin when a pinned scan ends just before it: the scan kept
    as it was committed, not lengthened by the repair."""
    if not 0 < fixed < p.n_bins or not hint.scan[fixed - 1]:
        return p
    scan_ok, link_ok = p.scan_ok.copy(), p.link_ok.copy()
    scan_ok[:, fixed] = False
    link_ok[:, :, fixed] = False
    return replace(p, scan_ok=scan_ok, link_ok=link_ok)


def _battery_binds(p: PlanProblem) -> bool:
    """Whether the battery cuts the greedy plan: the plan made with no battery at all
    falls below its minimum. Not looked for where the battery carries a scan with a link
    in every bin a scan could hold, at each bin's best attitude (most days)."""
    e = p.energy
    if e is None:
        return False
    window = p.scan_ok.any(axis=0) & ~p.blocked
    best = np.asarray(e.gen)[: len(p.roll_states)].argmax(axis=0)
    off = np.zeros(p.n_bins, bool)
    if e.simulate(best, window, window, off, off).min() >= e.floor:
        return False
    return not power_ok(p, greedy_plan(replace(p, energy=None)))


def _budget_left(p: PlanProblem, h: Horizon, used: Mapping[date, float]) -> dict[int, int]:
    """Scan bins left on the UTC days this horizon shares with time already planned."""
    first = h.start_utc.date()
    out = {}
    for day in np.unique(p.day).tolist():
        when = date.fromordinal(first.toordinal() + int(day))
        if used.get(when):
            out[int(day)] = max(0, p.budget_bins - math.ceil(used[when] / p.resolution_s - 1e-9))
    return out


def _price_battery(
    problems: Sequence[PlanProblem],
    solving: Sequence[PlanProblem],
    schedules: Sequence[Schedule],
    result: PlanResult,
    time_limit_s: float | None,
) -> None:
    """Where the battery comes within 1 % of its floor, what it costs in coverage (planned
    on ``solving``, counted on ``problems``)."""
    for i, (p, q, s) in enumerate(zip(problems, solving, schedules, strict=True)):
        craft = s.scenario.craft(s.spacecraft)
        if s.soc is None or craft.power is None:
            continue
        bat = craft.power.battery
        floor = bat.min_soc * bat.capacity_wh
        if s.soc[1].min() <= floor + 0.01 * bat.capacity_wh:
            s.metrics.update(power_cost(p, result.plans[i], time_limit_s, q))


def plan_losses(timelines: Sequence[Timeline], problems: Sequence[PlanProblem]) -> dict[str, float]:
    """Per constraint: the share of (u,v) points it loses, pooled over every spacecraft, on
    the planner's own samples (the bins' midpoints)."""
    lost: dict[str, int] = {}
    total = 0
    for tl, p in zip(timelines, problems, strict=True):
        pts = uv_points(tl, p.bin_start_s + 0.5 * p.resolution_s)
        n = int(pts.visible.sum())
        total += n
        for name, value in loss_percent(pts).items():
            lost[name] = lost.get(name, 0) + round(value * n / 100)
    return {k: 100.0 * v / total if total else 0.0 for k, v in lost.items()}
