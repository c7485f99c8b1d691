"""Operational events, validated like the scenario, and what they do to a plan.

An events file (TOML or JSON) holds a list ``events``; each has a ``kind``:

=====================  ========================================================================
kind                   fields and effect
=====================  ========================================================================
station_outage         ``station``, ``start_utc``, ``end_utc``: an optical station cannot carry
                       the link, or a radio telescope takes no data, in that span
safe_mode              ``start_utc``, ``end_utc`` (expected end): nothing but the bus
forced_desaturation    ``time_utc``: a desaturation starts then (at the next bin)
new_orbit              ``orbit`` (a kepler, tle or oem table) and ``valid_from_utc``
weights                ``weights`` {telescope: weight} and ``from_utc``
blackout               ``start_utc``, ``end_utc``, optional ``label``
=====================  ========================================================================

Times in a file carry ``Z`` or an offset; a TOML local date-time (neither) is refused, as it
could be any zone's. Events built in Python take anything
:func:`~vlbisched.core.times.utc_datetime` takes.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, TypeAdapter, ValidationError

from vlbisched.core.ephemeris import Horizon
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.errors import EventsError
from vlbisched.planning.problem import PlanProblem
from vlbisched.scenario import (
    Blackout,
    Model,
    Orbit,
    Scenario,
    ScenarioError,
    UtcDatetime,
    UtcSpan,
    read_utf8,
    validation_text,
)

__all__ = [
    "Event",
    "apply_events",
    "desat_bin",
    "event_bins",
    "event_time",
    "load_events",
    "parse_event",
    "validate_events",
    "with_blackouts",
    "with_events",
]


class StationOutage(UtcSpan):
    kind: Literal["station_outage"]
    station: str


class SafeMode(UtcSpan):
    kind: Literal["safe_mode"]
    spacecraft: str | None = None  # None: every spacecraft


class BlackoutEvent(UtcSpan):
    kind: Literal["blackout"]
    label: str = "blackout"
    spacecraft: str | None = None


class ForcedDesaturation(Model):
    kind: Literal["forced_desaturation"]
    time_utc: UtcDatetime
    spacecraft: str | None = None


class NewOrbit(Model):
    kind: Literal["new_orbit"]
    orbit: Orbit
    valid_from_utc: UtcDatetime
    spacecraft: str | None = None  # required when the scenario has several


class Weights(Model):
    kind: Literal["weights"]
    weights: dict[str, Annotated[float, Field(ge=0)]]
    from_utc: UtcDatetime


Event = Annotated[
    StationOutage | SafeMode | BlackoutEvent | ForcedDesaturation | NewOrbit | Weights,
    Field(discriminator="kind"),
]
_EVENTS = TypeAdapter(list[Event])


def event_time(e: Any) -> datetime:
    """When an event starts to matter."""
    for name in ("start_utc", "time_utc", "valid_from_utc", "from_utc"):
        if hasattr(e, name):
            return getattr(e, name)
    raise TypeError(f"not an event: {e!r}")


def event_end(e: Any) -> datetime:
    return getattr(e, "end_utc", event_time(e))


def event_bins(h: Horizon, res: float, start: datetime, end: datetime) -> tuple[int, int]:
    """The bins (first, past the last) that a span of the horizon ``h`` touches: every bin
    it overlaps, unclipped."""
    lo = math.floor(h.seconds_since_start(start) / res + 1e-6)
    return lo, max(lo, math.ceil(h.seconds_since_start(end) / res - 1e-6))


def desat_bin(h: Horizon, res: float, e: Any) -> int:
    """The bin a forced desaturation starts at: the next one from its time, unclipped."""
    return math.ceil(h.seconds_since_start(e.time_utc) / res - 1e-9)


def describe(e: Any) -> str:
    t = f"{event_time(e):%Y-%m-%d %H:%M}"
    if e.kind == "station_outage":
        return f"{e.station} outage {t} to {e.end_utc:%Y-%m-%d %H:%M}"
    if e.kind in ("safe_mode", "blackout"):
        return f"{e.kind.replace('_', ' ')} {t} to {e.end_utc:%Y-%m-%d %H:%M}"
    if e.kind == "forced_desaturation":
        return f"forced desaturation at {t}"
    if e.kind == "new_orbit":
        return f"new {e.orbit.kind} orbit from {t}"
    return f"new telescope weights from {t}"


def _validate(
    data: list[Any], origin: str, scenario: Scenario, span: tuple[TimeLike, TimeLike] | None
) -> list[Any]:
    try:
        events = _EVENTS.validate_python(data)
    except ValidationError as exc:
        raise EventsError(f"{origin}: events.{validation_text(exc, data)}") from None
    for i, e in enumerate(events):
        where = f"{origin}: events.{i}"
        name = getattr(e, "spacecraft", None)
        if name is not None:
            try:
                # Names are matched case aside, then used as the scenario spells them.
                e = events[i] = e.model_copy(update={"spacecraft": scenario.craft(name).name})
            except ScenarioError as exc:
                raise EventsError(f"{where}.spacecraft: {exc}") from None
        elif e.kind == "new_orbit" and len(scenario.spacecraft) > 1:
            crafts = ", ".join(c.name for c in scenario.spacecraft)
            raise EventsError(
                f"{where}.spacecraft: a new orbit needs the spacecraft it belongs to "
                f"(one of {crafts})"
            )
        if e.kind == "station_outage":
            try:
                e = events[i] = e.model_copy(update={"station": scenario.station(e.station).name})
            except ScenarioError as exc:
                raise EventsError(f"{where}.station: {exc}") from None
        if e.kind == "weights":
            names = {t.name.lower(): t.name for t in scenario.radio_telescopes}
            unknown = sorted(k for k in e.weights if k.lower() not in names)
            if unknown:
                raise EventsError(
                    f"{where}.weights: unknown telescope(s) {', '.join(unknown)}"
                    f"; known: {', '.join(sorted(names.values()))}"
                )
            spelt = {names[k.lower()]: w for k, w in e.weights.items()}
            e = events[i] = e.model_copy(update={"weights": spelt})
        if span is not None:
            lo, hi = utc_datetime(span[0], "span start"), utc_datetime(span[1], "span end")
            if event_end(e) < lo or event_time(e) > hi:
                raise EventsError(
                    f"{where}: {describe(e)} lies outside the horizon {lo:%Y-%m-%d %H:%M} to "
                    f"{hi:%Y-%m-%d %H:%M}; drop it or move it inside"
                )
    return sorted(events, key=event_time)


def validate_events(
    data: list[Any], scenario: Scenario, span: tuple[TimeLike, TimeLike] | None = None
) -> list[Any]:
    """Events from Python: a list of dicts (``kind`` and its fields, times as anything
    :func:`~vlbisched.core.times.utc_datetime` takes), checked like a file's, sorted."""
    if not isinstance(data, list):
        raise EventsError(f"events: expected a list of dicts, got {type(data).__name__}")
    return _validate(data, "validate_events", scenario, span)


def load_events(
    path: str | Path, scenario: Scenario, span: tuple[TimeLike, TimeLike] | None = None
) -> list[Any]:
    p = Path(path)
    if not p.is_file():
        raise EventsError(f"{p}: no such events file")
    text = read_utf8(p, EventsError)
    try:
        data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise EventsError(f"{p}: cannot be read: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("events"), list):
        raise EventsError(f"{p}: expected a list 'events' ([[events]] tables in TOML)")
    return _validate(data["events"], str(p), scenario, span)


def parse_event(
    text: str, scenario: Scenario, span: tuple[TimeLike, TimeLike] | None = None
) -> Any:
    """One event from the command line, as a TOML inline table."""
    try:
        data = tomllib.loads(f"e = {text}")["e"]
    except tomllib.TOMLDecodeError as exc:
        raise EventsError(
            f"--event {text!r}: expected a TOML inline table such as "
            '{kind="station_outage", station="Perth", start_utc=2025-01-01T09:00:00Z, '
            "end_utc=2025-01-01T12:00:00Z} "
            f"({exc})"
        ) from None
    return _validate([data], "--event", scenario, span)[0]


def applies_to(e: Any, spacecraft: str) -> bool:
    """Whether an event concerns this spacecraft (events naming none concern all)."""
    name = getattr(e, "spacecraft", None)
    return name is None or name == spacecraft


def with_events(scenario: Scenario, events: list[Any]) -> Scenario:
    """The scenario with new orbits (each on its own spacecraft) and weights applied, the
    latest of each, and the blackouts and safe modes added to the blackouts of the
    spacecraft they concern (so that a schedule's embedded scenario holds every blackout
    it was planned with)."""
    crafts = list(scenario.spacecraft)
    tels = list(scenario.radio_telescopes)
    for e in events:
        if e.kind == "new_orbit":
            crafts = [
                c.model_copy(update={"orbit": e.orbit}) if applies_to(e, c.name) else c
                for c in crafts
            ]
        if e.kind == "weights":
            tels = [t.model_copy(update={"weight": e.weights.get(t.name, t.weight)}) for t in tels]
    out = scenario.model_copy(update={"spacecraft": crafts, "radio_telescopes": tels})
    for e in events:
        if e.kind in ("blackout", "safe_mode"):
            label = e.label if e.kind == "blackout" else "safe mode"
            names = tuple(c.name for c in crafts if applies_to(e, c.name))
            out = with_blackouts(out, [(e.start_utc, e.end_utc)], label, names)
    return out


def with_blackouts(
    scenario: Scenario,
    spans: Sequence[tuple[datetime, datetime]],
    label: str = "blackout",
    spacecraft: Sequence[str] | None = None,
) -> Scenario:
    """The scenario with ``spans`` added to ``spacecraft.operations.blackouts`` of the named
    spacecraft (every one by default); a span already there is not added twice."""
    crafts = []
    for c in scenario.spacecraft:
        if spacecraft is not None and c.name not in spacecraft:
            crafts.append(c)
            continue
        held = list(c.operations.blackouts)
        have = {(b.start_utc, b.end_utc) for b in held}
        for a, b in spans:
            if (a, b) not in have:
                held.append(Blackout(start_utc=a, end_utc=b, label=label))
                have.add((a, b))
        ops = c.operations.model_copy(update={"blackouts": held})
        crafts.append(c.model_copy(update={"operations": ops}))
    return scenario.model_copy(update={"spacecraft": crafts})


def apply_events(p: PlanProblem, events: list[Any]) -> tuple[PlanProblem, list[str]]:
    """A new problem with the events' bins masked, and a line per event that touched it.

    Safe modes and blackouts are not masked here: :func:`with_events` puts them in the
    scenario's blackouts, which :func:`~vlbisched.planning.problem.build_problem` blocks."""
    if p.horizon is None:
        raise ValueError("events need a problem with a horizon")
    h = p.horizon
    res = p.resolution_s
    log: list[str] = []
    link_ok, visible, long = p.link_ok.copy(), p.visible.copy(), p.long.copy()
    cell = p.cell.copy()
    forced = list(p.forced_desat_bins)

    def bins(a: datetime, b: datetime) -> slice:
        lo, hi = event_bins(h, res, a, b)
        lo, hi = max(0, lo), min(p.n_bins, hi)
        return slice(lo, max(lo, hi))

    for e in events:
        if not applies_to(e, p.spacecraft):
            continue
        if e.kind == "station_outage":
            span = bins(e.start_utc, e.end_utc)
            if span.stop <= span.start:
                continue
            if e.station in p.stations:
                link_ok[:, p.station_index(e.station), span] = False
            elif e.station not in p.telescopes:
                log.append(f"{describe(e)}: no effect (not observing at this frequency)")
                continue
            else:
                # Every row of the telescope: one per source of the plan.
                for k in [i for i, name in enumerate(p.telescopes) if name == e.station]:
                    visible[k, span] = False
                    long[k, span] = False
                    cell[k, span] = -1
            log.append(f"{describe(e)}: {span.stop - span.start} bins masked")
        elif e.kind in ("safe_mode", "blackout"):
            # Blocked where the problem was built (the scenario's blackouts), so that the
            # schedule shows them and embeds them; only the log is written here.
            span = bins(e.start_utc, e.end_utc)
            if span.stop > span.start:
                log.append(f"{describe(e)}: {span.stop - span.start} bins blocked")
        elif e.kind == "forced_desaturation":
            b = desat_bin(h, res, e)
            if 0 <= b <= p.n_bins - p.desat_bins:
                forced.append(int(b))
                log.append(f"{describe(e)}: desaturation at bin {b}")
            elif 0 <= b < p.n_bins:
                log.append(
                    f"{describe(e)}: not done, {p.desat_bins} bins of desaturation from bin {b} "
                    "do not fit before the horizon ends"
                )
    new = replace(
        p,
        link_ok=link_ok,
        visible=visible,
        long=long,
        cell=cell,
        uv_weight=np.where(visible, p.uv_weight, 0),  # an outage takes its data's worth
        forced_desat_bins=tuple(forced),
        n_cells=int(np.max(cell, initial=-1)) + 1,
    )
    return new, log
