"""Seasons: plan day after day, carrying each spacecraft's state, resumable.

Each day is planned on its own horizon by the one pipeline (one CP-SAT model a day, which
closes its gap where a single model of a whole season would not), with the state the
previous day left: battery charge, roll state, time since the last desaturation, the
optical station carrying the link. A scenario of several spacecraft is planned jointly each
day. A day of several sources (one spacecraft) carries the source held with the roll;
``season.csv`` gains a ``scan_hours_SOURCE`` column per source, the field's (u,v) metrics
per source (``uv_filling_fraction_SOURCE``, ``largest_gap_metric_SOURCE``,
``beam_major_uas_SOURCE``, ``beam_minor_uas_SOURCE``, in place of the pooled columns: each
source is an image of its own) and the (u,v) samples keep each source apart too. Every
finished day is validated and written at once to ``DIR/days/<date>/`` (a plan folder, its
summary row and its (u,v) samples); a rerun reads those back and goes on from the first
missing day. The folder's ``inputs.json`` records what made it (see
:mod:`vlbisched.operations.fingerprint`): a rerun with other inputs is refused unless it
restarts the folder.

No day is independent of the one before (each starts from the state it left), and a guessed
state does not do: the desaturation clock carries a phase from day to day, so days planned
from a guess differ for good. Each written day is validated at 1 s from its files (as
``vlbisched validate`` would) and only then gets its verdict and its ``row.json``; that does
not feed the next day, so with ``workers`` > 1 it runs in other processes while this one
plans the next, and the days are those of one process. Seasons of several designs go to a
cluster as a sweep.
"""

from __future__ import annotations

import math
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.core.uv import field_metrics
from vlbisched.errors import ScenarioError, TimeInputError
from vlbisched.io import holds_output, write_atomic, write_csv, write_json
from vlbisched.operations.fingerprint import base_record, check_folder, date_text, scenario_record
from vlbisched.pipeline import Plan, PlanRequest, plan_horizon
from vlbisched.planning.events import applies_to, describe, event_end, event_time
from vlbisched.planning.problem import PlanState
from vlbisched.progress import Progress
from vlbisched.scenario import Scenario, Source, Spacecraft
from vlbisched.schedules.files import SeasonRow, StateRecord, read_model
from vlbisched.schedules.schedule import load_plan
from vlbisched.schedules.validate import validate_plan, verdict

__all__ = ["plan_day", "run_season", "season_days", "season_inputs", "season_row"]

#: the field's (u,v) metrics a season row keeps, each a column of season.csv
FIELD_COLUMNS = ("uv_filling_fraction", "largest_gap_metric", "beam_major_uas", "beam_minor_uas")
UV_STRIDE = 5  # keep every 5th bin of (u,v) samples for the season plots
DAY_EVENTS = ("station_outage", "safe_mode", "blackout", "forced_desaturation")
#: what a season writes in its folder (and ``restart`` removes)
SEASON_FILES = ("days", "season.csv", "losses.png", "uv.png", "uv-*.png")


def season_days(start: TimeLike, end: TimeLike) -> list[datetime]:
    """Days from ``start`` to ``end`` inclusive (UTC midnights); both may be anything
    :func:`~vlbisched.core.times.utc_datetime` takes."""
    start, end = utc_datetime(start, "start"), utc_datetime(end, "end")
    first = start.replace(hour=0, minute=0, second=0, microsecond=0)
    if end < first:
        raise TimeInputError(
            f"the season ends ({end:%Y-%m-%d}) before it starts ({first:%Y-%m-%d}); give an "
            "end on or after the start (--end on or after --start)"
        )
    n = (end.replace(hour=0, minute=0, second=0, microsecond=0) - first).days + 1
    return [first + timedelta(days=k) for k in range(n)]


def source_names(source: Source | Sequence[Source]) -> str:
    """The request's ``source``: one name, or several joined by commas (one spacecraft)."""
    return source.name if isinstance(source, Source) else ",".join(s.name for s in source)


def plan_day(
    scenario: Scenario,
    source: Source | Sequence[Source],
    day: TimeLike,
    states: dict[str, PlanState],
    time_limit_s: float | None,
    solar_system: SolarSystem | None = None,
    events: list[Any] | None = None,
    spacecraft: Spacecraft | None = None,
    planner: str = "cp-sat",
    validate: bool = True,
) -> tuple[Plan, SeasonRow, dict[str, np.ndarray]]:
    """One day of one spacecraft (the named one) or of every spacecraft jointly: its plan,
    its summary row and its (u,v) samples. ``events`` (outages, safe modes, blackouts,
    forced desaturations) apply where they fall in the day. Several sources (a list) make a
    day of several for one spacecraft, its (source, roll) state carried in ``states``.
    Without ``validate`` the row's verdict is the caller's to fill in (it says valid False,
    0 violations)."""
    day = utc_datetime(day, "day")
    todays, moved = _days_events(scenario, events or [], day)
    request = PlanRequest(
        scenario=scenario,
        source=source_names(source),
        start_utc=day,
        days=1.0,
        spacecraft=(spacecraft.name,) if spacecraft is not None else None,
        states=states,
        events=todays,
        planner=planner,
        time_limit_s=time_limit_s,
        validate=validate,
    )
    plan = plan_horizon(request, solar_system)
    plan.event_log[:0] = moved
    return plan, season_row(plan, f"{day:%Y-%m-%d}"), _samples(plan)


def _days_events(
    scenario: Scenario, events: Sequence[Any], day: datetime
) -> tuple[tuple[Any, ...], list[str]]:
    """The events a season's ``day`` plans with, and a line per one it moves: each span
    that overlaps the day; each forced desaturation from the one the day before cannot
    start in time (its next bin leaves too few bins before midnight, or none) to the last
    one the day can, those before midnight moved to its first bin."""
    res = scenario.planner.resolution_s
    n_bins = math.floor(86400.0 / res + 1e-9)
    out, lines = [], []
    for e in events:
        if e.kind not in DAY_EVENTS:
            continue
        if e.kind != "forced_desaturation":
            if event_time(e) < day + timedelta(days=1) and event_end(e) > day:
                out.append(e)
            continue
        crafts = [c for c in scenario.spacecraft if applies_to(e, c.name)]
        need = max(
            (math.ceil(c.operations.desat_duration_min * 60 / res - 1e-9) for c in crafts),
            default=1,
        )
        last = timedelta(seconds=(n_bins - max(1, need)) * res)  # the last start that fits
        if not day - timedelta(days=1) + last < e.time_utc <= day + last:
            continue
        if e.time_utc <= day - timedelta(seconds=res):
            lines.append(
                f"{describe(e)}: no room before midnight, done at the next day's first bin"
            )
            e = e.model_copy(update={"time_utc": day})
        out.append(e)
    return tuple(out), lines


def season_row(plan: Plan, date: str) -> SeasonRow:
    """A day's figures, the same columns whatever the number of spacecraft."""
    sv = plan.schedules[0].solver
    mts = [s.metrics for s in plan.schedules]
    socs = [m["min_soc_wh"] for m in mts if m.get("min_soc_wh") is not None]
    by_source = _field_by_source(plan)
    fm = dict.fromkeys(FIELD_COLUMNS) if by_source else _day_metrics(plan)
    return SeasonRow(
        date=date,
        status=sv.status,
        objective=sv.objective,
        objective_unit=sv.objective_unit,
        bound=sv.bound,
        gap=sv.gap,
        solve_time_s=sv.solve_time_s,
        wall_clock_stop=sv.wall_clock_stop,
        scans=sum(m["scans"] for m in mts),
        scan_hours=round(sum(m["scan_hours"] for m in mts), 4),
        data_hours=round(sum(m["data_hours"] for m in mts), 4),
        long_baseline_cells=sum(m["long_baseline_cells"] for m in mts),
        weighted_cells=round(sum(m["weighted_cells"] for m in mts), 4),
        long_baseline_minutes=sum(m["long_baseline_minutes"] for m in mts),
        space_space_cells=sum(f.space_space_cells for f in plan.result.pairs),
        greedy_objective=plan.greedy.objective,
        min_soc_wh=min(socs) if socs else None,
        uv_filling_fraction=fm["uv_filling_fraction"],
        largest_gap_metric=fm["largest_gap_metric"],
        beam_major_uas=fm["beam_major_uas"],
        beam_minor_uas=fm["beam_minor_uas"],
        valid=bool(plan.valid),
        violations=len(plan.violations or []),
        events="; ".join(plan.event_log),
        losses_percent={k: round(v, 3) for k, v in plan.losses_percent.items()},
        state_in={s.spacecraft: StateRecord(**asdict(s.state_in)) for s in plan.schedules},
        scan_hours_by_source=_hours_by_source(plan),
        field_metrics_by_source=by_source,
    )


def _hours_by_source(plan: Plan) -> dict[str, float]:
    """Scan hours on each source of a day of several (summed over spacecraft); {} for one."""
    out: dict[str, float] = {}
    for s in plan.schedules:
        if len(s.sources) > 1:
            for name, hours in s.scan_hours_by_source().items():
                out[name] = round(out.get(name, 0.0) + hours, 4)
    return out


def _field_by_source(plan: Plan) -> dict[str, dict[str, float | None]]:
    """A day of several sources (one spacecraft, no space-space baselines): the field's
    metrics of each source, as its schedule has them; {} for a day of one."""
    out: dict[str, dict[str, float | None]] = {}
    for s in plan.schedules:
        for name, fm in s.metrics.get("by_source", {}).items():
            out[name] = {k: fm[k] for k in FIELD_COLUMNS}
    return out


def _day_metrics(plan: Plan) -> dict[str, float | None]:
    """Filling fraction, largest gap and beam of every (u,v) point a day of one source
    takes: space-ground of each spacecraft, and space-space where both take data (mid-bin).
    One spacecraft alone: its schedule's own, which are those points."""
    if len(plan.schedules) == 1 and not plan.couplings:
        mt = plan.schedules[0].metrics
        if all(k in mt for k in FIELD_COLUMNS):
            return {k: mt[k] for k in FIELD_COLUMNS}
    us, vs, ws = [], [], []
    for p, d in zip(plan.problems, plan.result.plans, strict=True):
        assert p.u_glambda is not None and p.v_glambda is not None
        taken = p.taken(d)
        us.append(p.u_glambda[taken])
        vs.append(p.v_glambda[taken])
        w = np.ones(len(p.telescopes)) if p.noise_weight is None else p.noise_weight
        ws.append(np.broadcast_to(np.asarray(w)[:, None], taken.shape)[taken])
    for c in plan.couplings:
        both = plan.result.plans[c.a].data & plan.result.plans[c.b].data
        us.append(c.u_glambda[both])
        vs.append(c.v_glambda[both])
        ws.append(np.full(int(both.sum()), c.noise_weight))
    fov = plan.scenario.mission.field_of_view_uas
    return field_metrics(np.concatenate(us), np.concatenate(vs), fov, np.concatenate(ws))


def _samples(plan: Plan) -> dict[str, np.ndarray]:
    """(u,v) at every UV_STRIDE-th bin: all that both ends see, and what the plan uses;
    space-space points where both spacecraft could take data, and where both do."""
    all_u, all_v, used_u, used_v = [], [], [], []
    keep = np.zeros(plan.problems[0].n_bins, bool)
    keep[::UV_STRIDE] = True
    apart: dict[str, np.ndarray] = {}
    for p, d in zip(plan.problems, plan.result.plans, strict=True):
        assert p.u_glambda is not None and p.v_glambda is not None
        seen = p.visible & keep[None, :]
        all_u.append(p.u_glambda[seen])
        all_v.append(p.v_glambda[seen])
        used_u.append(p.u_glambda[seen & p.taken(d)])
        used_v.append(p.v_glambda[seen & p.taken(d)])
        if p.several_sources:
            # Each source is an image of its own: its samples apart, as KEY__SOURCE.
            assert p.row_source is not None
            for k, name in enumerate(p.sources):
                rows = p.row_source == k
                used = (seen & p.taken(d))[rows]
                u, v = p.u_glambda[rows], p.v_glambda[rows]
                apart[f"u_all__{name}"], apart[f"v_all__{name}"] = u[seen[rows]], v[seen[rows]]
                apart[f"u_planned__{name}"], apart[f"v_planned__{name}"] = u[used], v[used]
    for c in plan.couplings:
        pa, pb = plan.problems[c.a], plan.problems[c.b]
        could = pa.link_ok.any(axis=(0, 1)) & pb.link_ok.any(axis=(0, 1)) & keep
        both = plan.result.plans[c.a].data & plan.result.plans[c.b].data & keep
        all_u.append(c.u_glambda[could])
        all_v.append(c.v_glambda[could])
        used_u.append(c.u_glambda[both])
        used_v.append(c.v_glambda[both])
    return {
        "u_all": np.concatenate(all_u),
        "v_all": np.concatenate(all_v),
        "u_planned": np.concatenate(used_u),
        "v_planned": np.concatenate(used_v),
        **apart,
    }


def row_columns(row: SeasonRow) -> dict[str, Any]:
    """A row of season.csv: the row's fields, each loss a column of its own, and a day of
    several sources a ``scan_hours_SOURCE`` column per source and its field's (u,v) metrics
    per source (``uv_filling_fraction_SOURCE`` ...) instead of pooled ones."""
    skip = {
        "format",
        "version",
        "losses_percent",
        "state_in",
        "scan_hours_by_source",
        "field_metrics_by_source",
    }
    if row.scan_hours_by_source:
        # Several sources are several images: no pooled column (a row written before the
        # metrics were kept per source holds pooled values there).
        skip |= set(FIELD_COLUMNS)
    out = row.model_dump(exclude=skip)
    for name, value in row.losses_percent.items():
        out[f"loss_{name}_percent"] = value
    for name, hours in row.scan_hours_by_source.items():
        out[f"scan_hours_{name}"] = hours
    for name, fm in row.field_metrics_by_source.items():
        for key in FIELD_COLUMNS:
            out[f"{key}_{name}"] = fm.get(key)
    return out


def season_inputs(
    scenario: Scenario,
    source: Source | Sequence[Source],
    start: datetime,
    end: datetime,
    time_limit_s: float | None,
    events: list[Any] | None = None,
    spacecraft: Spacecraft | None = None,
    planner: str = "cp-sat",
) -> dict[str, Any]:
    """Everything that makes a season's days: its folder's input record."""
    limit = time_limit_s if time_limit_s is not None else scenario.planner.time_limit_s
    return {
        **base_record("season"),
        "scenario": scenario_record(scenario),
        "source": source_names(source),
        "from": date_text(start),
        "to": date_text(end),
        "spacecraft": spacecraft.name if spacecraft is not None else None,
        "events": [e.model_dump(mode="json") for e in events or []],
        "planner": {"planner": planner, "time_limit_s": limit},
    }


@holds_output("out_dir")
def run_season(
    scenario: Scenario,
    source: Source | Sequence[Source],
    start: TimeLike,
    end: TimeLike,
    out_dir: str | Path,
    time_limit_s: float | None = None,
    progress: bool = True,
    states: dict[str, PlanState] | None = None,
    on_day: Callable[[SeasonRow], None] | None = None,
    events: list[Any] | None = None,
    spacecraft: Spacecraft | None = None,
    planner: str = "cp-sat",
    restart: bool = False,
    workers: int = 1,
) -> pd.DataFrame:
    """Plan every day from ``start`` to ``end``; returns (and writes) the season table.

    The named spacecraft is planned alone; with none named, every spacecraft of the
    scenario is planned jointly, each spacecraft's state carried on its own. Several
    sources (a list) make every day a plan of several for one spacecraft, the source held
    carried with the roll from day to day. A folder made
    from other inputs is refused (:class:`InputsChangedError`) unless ``restart``, which
    removes the earlier season first. ``workers`` > 1 validates the days in ``workers - 1``
    other processes while this one plans on (see the module notes).
    """
    if workers < 1:
        raise ScenarioError(f"workers = {workers}: give 1 or more processes")
    out = Path(out_dir)
    days = season_days(start, end)
    first, last = utc_datetime(start, "start"), utc_datetime(end, "end")
    inputs = season_inputs(scenario, source, first, last, time_limit_s, events, spacecraft, planner)
    inputs["states_in"] = {k: asdict(v) for k, v in (states or {}).items()}
    check_folder(out, inputs, restart, SEASON_FILES)
    system = SolarSystem(Horizon(days[0], len(days) * 86400.0))
    bar = Progress(len(days), "days", "season ", enabled=progress)
    current = dict(states or {})
    rows: list[SeasonRow | Future[SeasonRow]] = []
    checks = _pool(workers - 1) if workers > 1 else None
    done = 0

    def finish(pending: int) -> None:
        """Report the days finished, in order, first waiting until at most ``pending``
        days are still being checked."""
        nonlocal done
        while done < len(rows):
            row = rows[done]
            if isinstance(row, Future):
                if len(rows) - done <= pending and not row.done():
                    return
                row = rows[done] = row.result()
            if on_day is not None:
                on_day(row)
            bar.step(f"{row.date}: {row.weighted_cells:g} weighted cells")
            done += 1

    planned = False  # once a day is planned, every later one is: an older one's state may differ
    try:
        for day in days:
            folder = out / "days" / f"{day:%Y-%m-%d}"
            row_file = folder / "row.json"
            if row_file.is_file() and not planned:
                rows.append(read_model(row_file, SeasonRow))
                schedules = load_plan(folder)[1]
            else:
                bar.note(f"planning {day:%Y-%m-%d}")
                planned = True
                plan, row, samples = plan_day(
                    scenario,
                    source,
                    day,
                    current,
                    time_limit_s,
                    system,
                    events,
                    spacecraft,
                    planner,
                    validate=False,
                )
                plan.write(folder)
                write_atomic(folder / "uv.npz", _npz_writer(samples))
                # Validated from its files, here or beside the next day's planning.
                rows.append(
                    check_day(folder, row)
                    if checks is None
                    else checks.submit(check_day, folder, row)
                )
                schedules = plan.schedules
            current = {s.spacecraft: s.state_out for s in schedules}
            finish(pending=2 * (workers - 1))
        finish(pending=0)
    finally:
        if checks is not None:
            checks.shutdown(cancel_futures=True)
    bar.close()
    table = [row_columns(r) for r in rows if isinstance(r, SeasonRow)]
    write_csv(out / "season.csv", pd.DataFrame(table))
    return pd.read_csv(out / "season.csv")  # the table as written, types and all


# The numerical libraries size their thread pools once, from these, when first imported.
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def _pool(n: int) -> ProcessPoolExecutor:
    """``n`` checking processes with one BLAS thread each. Their default pools (one thread
    a core) spin against the planner on the same cores: the 120-day season took 20 % longer."""
    # Spawned, not forked: the planner's process holds solver and BLAS threads.
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
    kept = {k: os.environ.get(k) for k in ONE_THREAD}
    try:
        os.environ.update(ONE_THREAD)
        # Processes start on demand and inherit the environment then: start them all now.
        for started in [pool.submit(os.getpid) for _ in range(n)]:
            started.result()
    except BaseException:
        pool.shutdown(cancel_futures=True)
        raise
    finally:
        for k, v in kept.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return pool


def check_day(folder: Path, row: SeasonRow) -> SeasonRow:
    """Validate a written day from its files at 1 s, record the verdict in its plan.json,
    then write its row (last: the day is complete). Runs in a worker process."""
    manifest, schedules = load_plan(folder)
    assert manifest is not None
    violations = validate_plan(manifest, schedules)
    checked = manifest.model_copy(update={"verdict": verdict(violations, schedules)})
    write_json(folder / "plan.json", checked.model_dump(mode="json"))
    row = row.model_copy(update={"valid": not violations, "violations": len(violations)})
    write_json(folder / "row.json", row.model_dump(mode="json"))
    return row


def _npz_writer(samples: dict[str, np.ndarray]) -> Callable[[Path], None]:
    def write(path: Path) -> None:
        with path.open("wb") as fh:
            np.savez_compressed(fh, allow_pickle=False, **samples)

    return write


def season_uv(out_dir: str | Path, source: str | None = None) -> dict[str, np.ndarray]:
    """All the season's (u,v) samples, planned and unconstrained (of ``source`` alone, for
    a season of several sources; days without its samples add none)."""
    parts: dict[str, list[np.ndarray]] = {
        "u_all": [],
        "v_all": [],
        "u_planned": [],
        "v_planned": [],
    }
    for f in sorted(Path(out_dir).glob("days/*/uv.npz")):
        with np.load(f) as data:
            for k in parts:
                key = k if source is None else f"{k}__{source}"
                if key in data:
                    parts[k].append(data[key])
    return {k: np.concatenate(v) if v else np.empty(0) for k, v in parts.items()}
