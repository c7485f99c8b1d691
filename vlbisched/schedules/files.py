"""Every file vlbisched writes and reads, as a typed model with a format name and version.

Loading checks types and rejects unknown keys, so a file that does not fit its format is
refused with the field that is wrong. ``vlbisched schema NAME`` prints each JSON Schema.

=============  ==============  ======================================================
name           file            what it holds
=============  ==============  ======================================================
schedule       schedule.json   one spacecraft's plan, with the scenario it was made with
plan           plan.json       a plan folder's manifest: solver figures, spacecraft, pairs
season-row     row.json        one day of a season (also a row of season.csv)
replan         replan.json     a replan: the events, the log and the changes
sweep          sweep.json      a sweep's inputs and points
sweep-point    point.json      one sweep point: its overrides, id and input fingerprint
inputs         inputs.json     what made a season or sweep folder, and its fingerprint
=============  ==============  ======================================================
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any, Literal, Self, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from vlbisched.errors import ScheduleFileError
from vlbisched.scenario import UtcDatetime, validation_text

__all__ = [
    "FORMATS",
    "TIME_TOLERANCE_S",
    "ActivityRecord",
    "InputsFile",
    "OutageRecord",
    "PairRecord",
    "PlanManifest",
    "Provenance",
    "ReplanFile",
    "ScheduleFile",
    "SeasonRow",
    "SolverRecord",
    "StateRecord",
    "SweepFile",
    "SweepPointFile",
    "outage_records",
    "package_version",
    "read_model",
    "scenario_sha256",
]

M = TypeVar("M", bound=BaseModel)
Number = float | int
#: a number as the files write it: no NaN or infinity, and neither a string nor true/false
Real = Annotated[float, Field(strict=True, allow_inf_nan=False)]
#: times are written to the millisecond: a duration read from them agrees to this
TIME_TOLERANCE_S = 2e-3
#: and at least 0
Seconds = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]


class Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StateRecord(Record):
    """What a spacecraft carries into or out of a horizon."""

    roll_deg: Real | None = None
    source: str | None = None
    since_desat_s: Seconds = 0.0
    link_station: str | None = None
    soc_wh: Seconds | None = None
    #: seconds since the Earth last left the antenna's cone (thermal recovery); None when
    #: it has not within the state's memory
    since_earth_exit_s: Seconds | None = None
    #: seconds since the last calibrator scan ended; None when no calibrator scan is known
    since_calibrator_s: Seconds | None = None
    #: the array turned to the Sun from the ``roll_deg``/``source`` attitude (a charge
    #: under way across the boundary)
    charging: bool = False


class ActivityRecord(Record):
    kind: Literal[
        "scan", "link", "handover", "calibration", "slew", "desaturation", "blackout", "charge"
    ]
    start_utc: UtcDatetime
    end_utc: UtcDatetime
    duration_s: Seconds
    roll_deg: Real | None = None
    station: str | None = None
    source: str | None = None
    from_station: str | None = None
    from_roll_deg: Real | None = None
    label: str | None = None
    from_source: str | None = None
    soc_start_wh: Real | None = None
    soc_end_wh: Real | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.end_utc < self.start_utc:
            raise ValueError(
                f"end_utc {self.end_utc:%Y-%m-%dT%H:%M:%SZ} is before start_utc "
                f"{self.start_utc:%Y-%m-%dT%H:%M:%SZ}; an activity ends after it starts"
            )
        span = (self.end_utc - self.start_utc).total_seconds()
        if abs(self.duration_s - span) > TIME_TOLERANCE_S:
            raise ValueError(
                f"duration_s = {self.duration_s:g} but end_utc - start_utc is {span:g} s; "
                "give the duration of the activity's own times"
            )
        return self


class SolverRecord(Record):
    """The planner's figures; ``objective`` and ``bound`` in ``objective_unit``."""

    planner: Literal["cp-sat", "greedy"]
    status: str
    objective: float
    objective_unit: str
    bound: float | None  # None when no bound is proven (greedy)
    gap: float
    solve_time_s: float
    seed: int
    workers: int
    objective_kind: Literal["cells", "filling", "time"]
    phases: list[dict[str, Any]]
    wall_clock_stop: bool = False
    replanned_from_utc: UtcDatetime | None = None
    #: the instants of the replans before the latest, oldest first: the validator lets the
    #: first slew after each follow one flown before it, as after the latest
    earlier_replans_utc: list[UtcDatetime] = []


class SocRecord(Record):
    """The battery's charge at each time (Wh), as planned."""

    times_utc: list[UtcDatetime]
    wh: list[Real]
    min_wh: Real
    floor_wh: Real

    @model_validator(mode="after")
    def _paired(self) -> Self:
        if not self.wh or len(self.wh) != len(self.times_utc):
            raise ValueError(
                f"times_utc holds {len(self.times_utc)} times and wh {len(self.wh)} charges; "
                "give one charge per time"
            )
        if any(b <= a for a, b in zip(self.times_utc, self.times_utc[1:], strict=False)):
            raise ValueError("times_utc must increase")
        return self


class ScheduleFile(Record):
    format: Literal["vlbisched-schedule"] = "vlbisched-schedule"
    version: Literal[2] = 2
    scenario_name: str
    spacecraft: str
    source: str
    start_utc: UtcDatetime
    end_utc: UtcDatetime
    days: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
    resolution_s: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
    solver: SolverRecord
    #: a plan of several sources holds its field's (u,v) metrics per source, under
    #: ``by_source`` (source name -> metric -> value)
    metrics: dict[str, Number | bool | dict[str, dict[str, Number | None]] | None]
    explanation: list[str]
    state_in: StateRecord
    state_out: StateRecord
    activities: list[ActivityRecord]
    state_of_charge: SocRecord | None = None
    geometry_valid_from_utc: UtcDatetime
    scenario: dict[str, Any]


class PairRecord(Record):
    a: str
    b: str
    space_space_cells: int
    space_space_long_minutes: float
    both_observing_minutes: float


class Verdict(Record):
    """The validator's verdict on a plan when it was written."""

    valid: bool
    violations: int
    first: str | None = None


class OutageRecord(Record):
    """A station or telescope outage the plan was made (or replanned) for."""

    station: str
    start_utc: UtcDatetime
    end_utc: UtcDatetime


def outage_records(events: Iterable[Any]) -> list[OutageRecord]:
    """The station outages among ``events`` (:mod:`~vlbisched.planning.events`)."""
    return [
        OutageRecord(station=e.station, start_utc=e.start_utc, end_utc=e.end_utc)
        for e in events
        if e.kind == "station_outage"
    ]


class Provenance(Record):
    """Where a plan came from: the vlbisched that made it, the scenario it was made with
    (:func:`scenario_sha256`), the command line (None from Python) and when, UTC."""

    vlbisched_version: str
    scenario_sha256: str
    command: str | None = None
    created_utc: UtcDatetime


def package_version() -> str:
    """The installed vlbisched's version ("unknown" when run from an uninstalled tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vlbisched")
    except PackageNotFoundError:
        return "unknown"


def scenario_sha256(scenario: dict[str, Any]) -> str:
    """SHA-256 of a scenario as a schedule file holds it (``Scenario.model_dump(mode="json")``),
    serialised with sorted keys and no spaces: the same scenario gives the same hash."""
    import hashlib

    text = json.dumps(scenario, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


class PlanManifest(Record):
    """A plan folder: this file and a folder per spacecraft holding its schedule."""

    format: Literal["vlbisched-plan"] = "vlbisched-plan"
    version: Literal[1] = 1
    scenario_name: str
    source: str
    start_utc: UtcDatetime
    days: Annotated[float, Field(gt=0)]
    spacecraft: Annotated[list[str], Field(min_length=1)]
    solver: SolverRecord
    pairs: list[PairRecord] = []
    losses_percent: dict[str, float] = {}
    events: list[str] = []
    #: the outages among the events (the embedded scenario does not hold them)
    outages: list[OutageRecord] = []
    verdict: Verdict | None = None
    provenance: Provenance | None = None


class SeasonRow(Record):
    """One day of a season; the same columns whatever the number of spacecraft."""

    format: Literal["vlbisched-season-row"] = "vlbisched-season-row"
    version: Literal[1] = 1
    date: str
    status: str
    objective: float
    objective_unit: str
    bound: float | None
    gap: float
    solve_time_s: float
    wall_clock_stop: bool
    scans: int
    scan_hours: float
    data_hours: float
    long_baseline_cells: int
    weighted_cells: float
    long_baseline_minutes: float
    space_space_cells: int
    greedy_objective: float
    min_soc_wh: float | None
    #: the field's (u,v) metrics of every point the day takes, pooled over spacecraft and
    #: space-space baselines (None in rows written before they were reported, and for a day
    #: of several sources, which has them per source in ``field_metrics_by_source``)
    uv_filling_fraction: float | None = None
    largest_gap_metric: float | None = None
    beam_major_uas: float | None = None
    beam_minor_uas: float | None = None
    valid: bool
    violations: int
    events: str
    losses_percent: dict[str, float]
    state_in: dict[str, StateRecord]
    #: a day of several sources: scan hours on each (empty for a day of one)
    scan_hours_by_source: dict[str, float] = Field(default_factory=dict)
    #: a day of several sources: the field's (u,v) metrics of each, from its own points
    #: (source -> metric -> value; empty for a day of one)
    field_metrics_by_source: dict[str, dict[str, float | None]] = Field(default_factory=dict)


class ChangeRecord(Record):
    change: Literal["added", "removed", "moved"]
    kind: str
    station: str | None
    old_start_utc: UtcDatetime | None
    old_end_utc: UtcDatetime | None
    new_start_utc: UtcDatetime | None
    new_end_utc: UtcDatetime | None
    reason: str


class ReplanFile(Record):
    """A replan. Version 2 adds ``method``: how the rest was planned (a repair of the old
    plan, from scratch, or unchanged), and ``why`` a repair was not used."""

    format: Literal["vlbisched-replan"] = "vlbisched-replan"
    version: Literal[2] = 2
    now_utc: UtcDatetime
    freeze: str
    method: Literal["repair", "from scratch", "unchanged"]
    why: str | None = None
    events: list[str]
    log: list[str]
    changes: list[ChangeRecord]


class SweepFile(Record):
    format: Literal["vlbisched-sweep"] = "vlbisched-sweep"
    version: Literal[2] = 2
    scenario: str
    fixed: list[str]
    points: list[dict[str, Any]]
    ids: list[str]
    source: str
    start: str
    end: str
    sample_days: int | None
    planner: Literal["cp-sat", "greedy"]
    time_limit_s: float | None
    fingerprint: str


class SweepPointFile(Record):
    """A finished point; ``fingerprint`` hashes every input of the point."""

    format: Literal["vlbisched-sweep-point"] = "vlbisched-sweep-point"
    version: Literal[2] = 2
    point: dict[str, Any]
    id: str
    fingerprint: str
    worker: str | None = None
    seconds: float | None = None


class InputsFile(Record):
    """What made a season or sweep folder; ``fingerprint`` is the SHA-256 of ``inputs`` as
    canonical JSON (sorted keys, no spaces)."""

    format: Literal["vlbisched-inputs"] = "vlbisched-inputs"
    version: Literal[1] = 1
    kind: Literal["season", "sweep"]
    fingerprint: str
    inputs: dict[str, Any]


FORMATS: dict[str, type[BaseModel]] = {
    "schedule": ScheduleFile,
    "plan": PlanManifest,
    "season-row": SeasonRow,
    "replan": ReplanFile,
    "sweep": SweepFile,
    "sweep-point": SweepPointFile,
    "inputs": InputsFile,
}


def read_model(path: str | Path, model: type[M]) -> M:
    """Read and validate one JSON file of a format; errors name the file and the field."""
    p = Path(path)
    if not p.is_file():
        raise ScheduleFileError(f"{p}: no such file")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ScheduleFileError(
            f"{p}: not UTF-8 text; give the JSON file vlbisched wrote"
        ) from None
    except json.JSONDecodeError as exc:
        raise ScheduleFileError(f"{p}: not valid JSON: {exc}") from None
    return parse_model(data, model, str(p))


def parse_model(data: Any, model: type[M], origin: str) -> M:
    name = model.model_fields["format"].default
    if not isinstance(data, dict):
        raise ScheduleFileError(f"{origin}: expected a JSON object of format {name!r}")
    if data.get("format") != name:
        raise ScheduleFileError(
            f"{origin}: format {data.get('format')!r}, expected {name!r}; "
            "write it again with the current vlbisched"
        )
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ScheduleFileError(f"{origin}: {validation_text(exc, data)}") from None
