"""Design sweeps: the Cartesian product of scenario overrides, each point a season, on Dask.

``--set path=a,b,c`` gives the values of one swept field (any field path of the scenario);
fields given one value apply to every point. Each point runs as one Dask task: a season
planned day by day, or ``sample_days`` evenly spread days planned each from a fresh state.

Tasks carry data, not paths: a task holds the point's validated scenario (as JSON data, with
the text of any OEM file it names), the source, the dates and the planner settings, so a
worker needs only the installed package, not the client's files. The worker plans in a
private temporary folder and sends back the point's rows and files (the season's day
folders); the client alone writes ``--out``, each file atomically, ``rows.csv`` last. A
point's id hashes every input of the point, so a rerun skips exactly the points finished
with the same inputs; the folder's ``inputs.json`` refuses a rerun with other inputs unless
``restart``. A worker that dies mid-point is replaced by the scheduler, which runs the point
again elsewhere; the client writes what comes back once. A point that raises is reported
with its id and message while the others go on. The cluster is
:mod:`vlbisched.operations.cluster`'s.
"""

from __future__ import annotations

import itertools
import json
import os
import socket
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.errors import TimeInputError, VlbischedError
from vlbisched.io import holds_output, write_csv, write_json
from vlbisched.operations.cluster import (
    CONNECT_TIMEOUT_S,
    ClusterError,
    check_workers,
    connect,
    dashboard,
    first_line,
    folder_files,
    rebuild_scenario,
    scenario_data,
    store_files,
)
from vlbisched.operations.fingerprint import (
    base_record,
    check_folder,
    date_text,
    digest,
    package_version,
    scenario_record,
)
from vlbisched.progress import Progress
from vlbisched.scenario import ScenarioError, load_scenario, parse_override
from vlbisched.schedules.files import SweepFile, SweepPointFile, read_model

__all__ = [
    "ClusterError",
    "PointResult",
    "PointTask",
    "SweepError",
    "check_workers",
    "expand_overrides",
    "point_id",
    "point_tasks",
    "run_point",
    "run_sweep",
]

#: what a sweep writes in its folder (and ``restart`` removes)
SWEEP_FILES = ("points", "sweep.json", "sweep.csv", "sweep_*.png")
#: why a sweep takes one source: its points compare designs on the same days
ONE_SOURCE = (
    "a sweep plans one source a day; give one name (a season of several sources: "
    "vlbisched season --sources A,B)"
)


class SweepError(VlbischedError):
    """Points of a sweep that raised; the others are finished and kept."""


def expand_overrides(sets: list[str]) -> tuple[list[str], list[dict[str, Any]]]:
    """Fixed overrides, and the points: one {path: value} per combination of swept values."""
    fixed: list[str] = []
    swept: dict[str, list[Any]] = {}
    for text in sets:
        keys, value = parse_override(text)
        raw = text.split("=", 1)[1]
        if isinstance(value, str) and "," in raw:
            values = [parse_override(f"x={part}")[1] for part in raw.split(",") if part.strip()]
            swept[".".join(keys)] = values
        else:
            fixed.append(text)
    if not swept:
        return fixed, [{}]
    names = list(swept)
    points = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*swept.values())]
    return fixed, points


def point_id(point: Mapping[str, Any], inputs: Mapping[str, Any]) -> str:
    """A readable label of the swept values and the hash of every input of the point."""
    label = "_".join(f"{k.split('.')[-1]}-{v}" for k, v in sorted(point.items())) or "base"
    return f"{label[:60]}-{digest(inputs)[:12]}"


def _override_text(point: Mapping[str, Any]) -> list[str]:
    return [f"{k}={json.dumps(v) if not isinstance(v, str) else repr(v)}" for k, v in point.items()]


@dataclass(frozen=True)
class PointTask:
    """All a worker needs to plan one point: data only, no path of the client's."""

    id: str
    point: dict[str, Any]
    scenario: dict[str, Any]  # the validated scenario, model_dump(mode="json")
    oem_texts: dict[int, str]  # spacecraft index -> the text of the OEM file its orbit names
    source: str
    start: datetime
    end: datetime
    sample_days: int | None
    time_limit_s: float | None
    planner: str
    version: str  # the client's vlbisched version
    fingerprint: str  # hashes every input of the point (the id's hash, in full)


@dataclass
class PointResult:
    """What comes back from a worker: the point's rows and the files of its folder."""

    id: str
    rows: list[dict[str, Any]]
    files: dict[str, bytes] = field(default_factory=dict)  # path in the point's folder -> bytes
    seconds: float = 0.0
    worker: str = ""


def point_tasks(
    scenario_path: str | Path,
    sets: list[str],
    source: str,
    start: TimeLike,
    end: TimeLike,
    sample_days: int | None = None,
    time_limit_s: float | None = None,
    planner: str = "cp-sat",
) -> tuple[list[str], list[dict[str, Any]], list[PointTask]]:
    """Every point's scenario, validated here, and its task; (fixed, points, tasks)."""
    if "," in source:
        raise ScenarioError(f"source {source!r}: {ONE_SOURCE}")
    start, end = utc_datetime(start, "start"), utc_datetime(end, "end")
    fixed, points = expand_overrides(sets)
    tasks = []
    for point in points:
        scenario = load_scenario(scenario_path, [*fixed, *_override_text(point)])
        src = scenario.source(source)
        limit = time_limit_s if time_limit_s is not None else scenario.planner.time_limit_s
        inputs = {
            **base_record("sweep-point"),
            "scenario": scenario_record(scenario),
            "source": src.name,
            "from": date_text(start),
            "to": date_text(end),
            "sample_days": sample_days,
            "planner": {"planner": planner, "time_limit_s": limit},
        }
        fingerprint = digest(inputs)
        data, texts = scenario_data(scenario)
        tasks.append(
            PointTask(
                id=point_id(point, inputs),
                point=point,
                scenario=data,
                oem_texts=texts,
                source=src.name,
                start=start,
                end=end,
                sample_days=sample_days,
                time_limit_s=time_limit_s,
                planner=planner,
                version=package_version(),
                fingerprint=fingerprint,
            )
        )
    return fixed, points, tasks


def run_point(task: PointTask) -> PointResult:
    """Plan one point of a sweep (runs on a worker); files are made in a private folder."""
    from vlbisched.operations.season import plan_day, row_columns, run_season, season_days

    t0 = time.perf_counter()
    here = package_version()
    if here != task.version:
        raise ClusterError(
            f"this worker has vlbisched {here}, the client {task.version}; install the "
            "client's version on every worker"
        )
    with tempfile.TemporaryDirectory(prefix="vlbisched-point-") as tmp:
        folder = Path(tmp)
        scenario = rebuild_scenario(task.scenario, task.oem_texts, folder)
        src = scenario.source(task.source)
        if task.sample_days is None:
            out = folder / "season"
            table = run_season(
                scenario,
                src,
                task.start,
                task.end,
                out,
                task.time_limit_s,
                progress=False,
                planner=task.planner,
            )
            files = folder_files(out)
        else:
            days = season_days(task.start, task.end)
            picks = np.unique(np.linspace(0, len(days) - 1, min(task.sample_days, len(days))))
            rows = []
            for k in picks.round().astype(int).tolist():
                _, row, _ = plan_day(
                    scenario, src, days[k], {}, task.time_limit_s, planner=task.planner
                )
                rows.append(row_columns(row))
            table = pd.DataFrame(rows)
            files = {}
    for key, value in reversed(list(task.point.items())):
        table.insert(0, key, value)
    return PointResult(
        id=task.id,
        rows=[{str(k): v for k, v in r.items()} for r in table.to_dict(orient="records")],
        files=files,
        seconds=time.perf_counter() - t0,
        worker=f"{socket.gethostname()}:{os.getpid()}",
    )


def _finished(folder: Path, task: PointTask) -> bool:
    """A point folder whose rows are written and whose inputs are this task's."""
    if not (folder / "rows.csv").is_file() or not (folder / "point.json").is_file():
        return False
    try:
        return read_model(folder / "point.json", SweepPointFile).fingerprint == task.fingerprint
    except VlbischedError:
        return False


def store_point(out: Path, task: PointTask, result: PointResult) -> Path:
    """Write a point's folder from what its worker sent, each file atomically, rows last."""
    folder = out / "points" / task.id
    store_files(folder, result.files, f"point {task.id}")
    record = SweepPointFile(
        point=task.point,
        id=task.id,
        fingerprint=task.fingerprint,
        worker=result.worker or None,
        seconds=round(result.seconds, 3),
    )
    write_json(folder / "point.json", record.model_dump(mode="json"))
    write_csv(folder / "rows.csv", pd.DataFrame(result.rows))  # last: the point is complete
    return folder


@holds_output("out_dir")
def run_sweep(
    scenario_path: str | Path,
    sets: list[str],
    source: str,
    start: TimeLike,
    end: TimeLike,
    out_dir: str | Path,
    sample_days: int | None = None,
    time_limit_s: float | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    planner: str = "cp-sat",
    restart: bool = False,
    progress: bool = True,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    client: Any = None,
) -> pd.DataFrame:
    """Run every point on Dask; returns the tidy table (one row per point and day).


    ``start`` and ``end``: anything :func:`~vlbisched.core.times.utc_datetime` takes;
    ``scheduler``: the address of a running scheduler (``tcp://host:8786``); ``client``: a
    ``dask.distributed.Client`` of the caller's own; neither: a local cluster of ``workers``
    processes. Raises :class:`ClusterError` for a cluster that cannot be used and
    :class:`SweepError` when points raised (the others are written)."""
    start, end = utc_datetime(start, "start"), utc_datetime(end, "end")
    if end < start:
        raise TimeInputError(
            f"the sweep ends ({end:%Y-%m-%d}) before it starts ({start:%Y-%m-%d}); give an "
            "end on or after the start (--end on or after --start)"
        )
    fixed, points, tasks = point_tasks(
        scenario_path, sets, source, start, end, sample_days, time_limit_s, planner
    )
    out = Path(out_dir)
    base = load_scenario(scenario_path, fixed)
    limit = time_limit_s if time_limit_s is not None else base.planner.time_limit_s
    inputs = {
        **base_record("sweep"),
        "scenario": scenario_record(base),
        "swept": {k: [p[k] for p in points] for k in points[0]},
        "points": {t.id: t.fingerprint for t in tasks},
        "source": tasks[0].source,
        "from": date_text(start),
        "to": date_text(end),
        "sample_days": sample_days,
        "planner": {"planner": planner, "time_limit_s": limit},
    }
    fingerprint = check_folder(out, inputs, restart, SWEEP_FILES)
    manifest = SweepFile(
        scenario=str(scenario_path),
        fixed=fixed,
        points=points,
        ids=[t.id for t in tasks],
        source=tasks[0].source,
        start=date_text(start),
        end=date_text(end),
        sample_days=sample_days,
        planner=planner,  # type: ignore[arg-type]
        time_limit_s=time_limit_s,
        fingerprint=fingerprint,
    )
    write_json(out / "sweep.json", manifest.model_dump(mode="json"))
    todo = [t for t in tasks if not _finished(out / "points" / t.id, t)]
    if todo:
        _compute(out, tasks, todo, scheduler, workers, progress, connect_timeout_s, client)
    table = collect(out, tasks)
    write_csv(out / "sweep.csv", table)
    return pd.read_csv(out / "sweep.csv")  # the table as written, types and all


def _compute(
    out: Path,
    tasks: list[PointTask],
    todo: list[PointTask],
    scheduler: str | None,
    workers: int | None,
    progress: bool,
    connect_timeout_s: float,
    client: Any,
) -> None:
    from dask.distributed import as_completed

    own, cluster = client is None, None
    if client is None:
        client, cluster = connect(scheduler, workers, len(todo), connect_timeout_s)
    failed: list[str] = []
    try:
        check_workers(client, connect_timeout_s, scheduler or "the local cluster")
        link = dashboard(client)
        if link and progress:
            print(f"sweep: Dask dashboard at {link}", file=sys.stderr, flush=True)
        by_key = {}
        for t in todo:
            fut = client.submit(run_point, t, key=f"vlbisched-point-{t.id}", pure=False)
            by_key[fut.key] = (fut, t)
        done = len(tasks) - len(todo)
        with Progress(len(tasks), "points", "sweep ", enabled=progress, initial=done) as bar:
            futures = [f for f, _ in by_key.values()]
            for fut in as_completed(futures, loop=client.loop, raise_errors=False):
                task = by_key[fut.key][1]
                if fut.status != "finished":
                    exc = fut.exception()
                    failed.append(f"{task.id}: {type(exc).__name__}: {first_line(exc)}")
                    print(f"sweep: point {failed[-1]}", file=sys.stderr, flush=True)
                    bar.step(f"{task.id} failed")
                    continue
                result = fut.result()
                store_point(out, task, result)
                fut.release()
                bar.step(f"{task.id}: {result.seconds:.1f} s")
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()
    if failed:
        raise SweepError(
            f"{len(failed)} of {len(tasks)} points failed ({'; '.join(failed)}); the "
            f"others are in {out / 'points'}, and a rerun computes only the missing ones"
        )


def collect(out_dir: Path, tasks: list[PointTask]) -> pd.DataFrame:
    frames = [pd.read_csv(out_dir / "points" / t.id / "rows.csv") for t in tasks]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
