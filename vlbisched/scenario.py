"""Scenarios: the mission, spacecraft, ground networks and sources, validated.

A scenario is a TOML file (see ``scenarios/bhex.toml``). Every field carries its unit in its
name; unknown keys are rejected. ``load_scenario(path, overrides)`` applies
``path.to.field=value`` overrides before validation, so they are checked like the file, and
any problem becomes a one-line :class:`ScenarioError` naming the file, field, value and what is
expected.

List entries are addressed by index or by name (``radio_telescopes.ALMA.min_elevation_deg``).
With a single spacecraft its fields may be set directly (``terminal.gimbal_deg``).

Numbers are strict: NaN, infinity and ``true``/``false`` are refused wherever a number is
expected. Names are unique without regard to case, across telescopes and optical stations,
and across source names and aliases.
"""

from __future__ import annotations

import copy
import itertools
import math
import tomllib
import types
import typing
from collections import Counter
from datetime import datetime, timedelta
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Self

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from vlbisched.core.ephemeris import DE421_FIRST, DE421_LAST
from vlbisched.core.times import utc_datetime
from vlbisched.errors import ScenarioError

__all__ = [
    "Detection",
    "Scenario",
    "ScenarioError",
    "Source",
    "Spacecraft",
    "load_scenario",
    "parse_override",
]


class Model(BaseModel):
    """Strict about numbers: no NaN or infinity, and ``true``/``false`` is not a number."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    #: fields where ``false`` means "none" (``terminal = false``): left to their own validator
    _switches: ClassVar[frozenset[str]] = frozenset()

    @model_validator(mode="before")
    @classmethod
    def _no_bool_numbers(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        for key, value in data.items():
            field = cls.model_fields.get(key)
            if field is None or key in cls._switches:
                continue
            if _bad_bool(value, field.annotation):
                # The leading dot joins the key to the table's path (see _describe).
                raise ValueError(
                    f".{key}{_shown(value)}: true/false is not a number here; write the value "
                    "(in the unit its name carries)"
                )
        return data


def _bad_bool(value: Any, annotation: Any) -> bool:
    """A true/false where the type wants none: as the value, an item, or a mapping's value."""
    if isinstance(value, bool):
        return not _admits_bool(annotation)
    if isinstance(value, list | tuple):
        return any(isinstance(v, bool) for v in value) and not _admits_bool(annotation)
    if isinstance(value, dict) and _is_mapping(annotation):
        return any(isinstance(v, bool) for v in value.values()) and not _admits_bool(annotation)
    return False  # a table of a model is checked when that model is validated


def _is_mapping(annotation: Any) -> bool:
    if typing.get_origin(annotation) is dict:
        return True
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is Annotated:
        args = args[:1]
    elif not isinstance(annotation, types.UnionType):
        return False
    return any(_is_mapping(a) for a in args)


def _admits_bool(annotation: Any) -> bool:
    """Whether ``bool`` appears anywhere in a type (``list[bool]``, ``bool | None``, ...)."""
    if annotation is bool or annotation is Any:
        return True
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return False  # its own fields are checked when it is validated
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is Annotated:
        args = args[:1]
    elif isinstance(annotation, types.UnionType):
        args = annotation.__args__
    return any(_admits_bool(a) for a in args)


def _utc_field(value: Any) -> datetime:
    return utc_datetime(value, None)


#: A UTC instant in a file or model: anything ``utc_datetime`` takes; a TOML local date-time
#: (no Z, no offset) is refused like a naive datetime.
UtcDatetime = Annotated[datetime, BeforeValidator(_utc_field)]


class UtcSpan(Model):
    """A span of UTC time, ``start_utc`` before ``end_utc``."""

    start_utc: UtcDatetime
    end_utc: UtcDatetime

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.end_utc <= self.start_utc:
            raise ValueError("end_utc must be after start_utc")
        return self


def _three(v: Any) -> Any:
    if isinstance(v, list | tuple) and len(v) != 3:
        raise ValueError(f"a direction is 3 numbers [x, y, z], got {len(v)}; give all three")
    return v


def _unit(v: tuple[float, float, float]) -> tuple[float, float, float]:
    n = float(np.linalg.norm(v))
    if not n > 1e-9:
        raise ValueError("a direction must be a non-zero 3-vector [x, y, z]")
    if abs(n - 1.0) < 1e-12:
        return v  # already unit: normalising again would drift in the last digit
    return (v[0] / n, v[1] / n, v[2] / n)


Direction = Annotated[tuple[float, float, float], BeforeValidator(_three), AfterValidator(_unit)]
Angle180 = Annotated[float, Field(ge=0.0, le=180.0)]


class BodyCone(Model):
    """An exclusion cone for one body: ``angle_deg`` from the centre or the limb."""

    angle_deg: Angle180
    measured_from: Literal["centre", "limb"] = "centre"


# --- orbit sources ---------------------------------------------------------------------------
class KeplerOrbit(Model):
    kind: Literal["kepler"]
    epoch_utc: UtcDatetime
    semi_major_axis_km: Annotated[float, Field(gt=6378.137)]
    eccentricity: Annotated[float, Field(ge=0.0, lt=1.0)]
    inclination_deg: Angle180
    raan_deg: float
    arg_perigee_deg: float
    true_anomaly_deg: float
    propagator: Literal["j2_secular", "cowell"] = "j2_secular"

    @field_validator("epoch_utc")
    @classmethod
    def _epoch_in_ephemeris(cls, v: datetime) -> datetime:
        # The mean elements are fitted over the two orbits after the epoch, with the Sun and
        # Moon of DE421: the epoch and a few days after it must lie inside the ephemeris.
        lo, hi = DE421_FIRST + timedelta(days=1), DE421_LAST - timedelta(days=5)
        if not lo <= v <= hi:
            raise ValueError(
                f"the orbit's epoch is outside the shipped JPL DE421 ephemeris "
                f"({lo:%Y-%m-%d} to {hi:%Y-%m-%d} for an epoch); give the epoch of elements "
                "near the dates you plan"
            )
        return v

    @model_validator(mode="after")
    def _perigee_above_earth(self) -> Self:
        perigee = self.semi_major_axis_km * (1 - self.eccentricity)
        if perigee <= 6378.137:
            raise ValueError(
                f"perigee radius {perigee:.1f} km is inside the Earth; raise semi_major_axis_km "
                "or lower eccentricity"
            )
        return self


class TleOrbit(Model):
    kind: Literal["tle"]
    line1: str
    line2: str

    @model_validator(mode="after")
    def _lines(self) -> Self:
        if not (self.line1.startswith("1 ") and self.line2.startswith("2 ")):
            raise ValueError("a TLE needs line1 starting with '1 ' and line2 starting with '2 '")
        if len(self.line1.rstrip()) < 69 or len(self.line2.rstrip()) < 69:
            raise ValueError("TLE lines must be 69 characters long")
        return self


class OemOrbit(Model):
    kind: Literal["oem"]
    path: Path


Orbit = Annotated[KeplerOrbit | TleOrbit | OemOrbit, Field(discriminator="kind")]


# --- spacecraft components ----------------------------------------------------------------------
class RollPlanSpec(Model):
    """How the roll is flown when no planner chooses it.

    ``earth_side``: between ``start_roll_deg`` and ``start_roll_deg + 180``, whichever keeps
    the terminal axis on the Earth side, flipping when both are at 90 deg from the Earth
    (about every half orbit); ``half_orbit``: 180 deg flips every half orbit, when the
    argument of latitude reaches ``phase_deg`` (mod 180), starting at ``start_roll_deg``;
    ``fixed``: ``start_roll_deg`` throughout; ``table``: ``rows`` of
    ``[seconds since the horizon start, roll_deg]``.
    """

    kind: Literal["earth_side", "half_orbit", "fixed", "table"] = "earth_side"
    phase_deg: float = 90.0
    start_roll_deg: float = 0.0
    rows: list[tuple[float, float]] = []


def distinct_rolls(v: list[float]) -> list[float]:
    """Roll states, refused when two are one attitude (equal modulo 360)."""
    seen: dict[float, float] = {}
    for roll in v:
        key = round(roll % 360.0, 9) % 360.0
        if key in seen:
            raise ValueError(
                f"roll states {seen[key]:g} and {roll:g} deg are the same attitude "
                "(equal modulo 360); list each roll state once"
            )
        seen[key] = roll
    return v


class Attitude(Model):
    reference_axis: Direction = (1.0, 0.0, 0.0)
    roll_states_deg: Annotated[list[float], Field(min_length=1)] = [0.0, 180.0]
    roll_plan: RollPlanSpec = RollPlanSpec()

    @field_validator("roll_states_deg")
    @classmethod
    def _distinct_rolls(cls, v: list[float]) -> list[float]:
        return distinct_rolls(v)

    @model_validator(mode="after")
    def _perpendicular(self) -> Self:
        if abs(self.reference_axis[2]) > 1e-6:
            raise ValueError(
                "reference_axis must be perpendicular to the boresight +Z (its z must be 0)"
            )
        return self


Efficiency = Annotated[float, Field(gt=0, le=1)]

#: Defaults of a ground station's receiving chain where no figure is given: an aperture
#: efficiency and a system temperature (above the atmosphere) typical of the EHT's stations
#: at 230-345 GHz, whose published SEFDs span about 100 Jy (phased ALMA) to 20,000 Jy
#: (EHT 2019, paper II). Assumptions, to be replaced by a station's own figures or
#: its ``sefd_jy``.
GROUND_APERTURE_EFFICIENCY = 0.6
GROUND_SYSTEM_TEMPERATURE_K = 150.0


def _sefd(diameter_m: float, efficiency: float, tsys_k: float) -> float:
    from vlbisched.core.sensitivity import sefd_jy

    return sefd_jy(diameter_m, efficiency, tsys_k)


class Antenna(Model):
    """The space antenna. ``aperture_efficiency`` and ``system_temperature_k`` give its
    SEFD (see :mod:`vlbisched.core.sensitivity`); ``sefd_jy`` overrides them."""

    diameter_m: Annotated[float, Field(gt=0)]
    aperture_efficiency: Efficiency = 0.6
    system_temperature_k: Annotated[float, Field(gt=0)] = 60.0
    sefd_jy: Annotated[float, Field(gt=0)] | None = None
    sun: BodyCone | None = BodyCone(angle_deg=90.0)
    earth: BodyCone | None = BodyCone(angle_deg=5.0, measured_from="limb")
    moon: BodyCone | None = BodyCone(angle_deg=5.0)

    @property
    def sefd(self) -> float:
        """System equivalent flux density, Jy."""
        if self.sefd_jy is not None:
            return self.sefd_jy
        return _sefd(self.diameter_m, self.aperture_efficiency, self.system_temperature_k)


class StarTrackerUnit(Model):
    name: str
    axis: Direction


class StarTrackers(Model):
    required: Annotated[int, Field(ge=0)] = 2
    min_separation_deg: Angle180 = 45.0
    sun: BodyCone | None = BodyCone(angle_deg=30.0)
    earth: BodyCone | None = BodyCone(angle_deg=30.0, measured_from="limb")
    moon: BodyCone | None = None
    units: list[StarTrackerUnit] = []

    @model_validator(mode="after")
    def _enough(self) -> Self:
        if self.required > len(self.units):
            raise ValueError(
                f"required = {self.required} but only {len(self.units)} units are defined; "
                "lower required or add [[...star_trackers.units]]"
            )
        return self


class Radiator(Model):
    normal: Direction
    baffle_deg: Angle180 = 40.0
    bodies: list[Literal["sun", "earth", "moon"]] = ["sun", "earth"]
    measured_from: Literal["centre", "limb"] = "limb"


class Terminal(Model):
    axis: Direction = (1.0, 0.0, 0.0)
    gimbal_deg: Angle180 = 70.0


class SolarPanel(Model):
    """A flat panel: fixed along ``normal``, or turning about ``steerable_axis`` (body frame)
    to face the Sun as closely as that one axis allows."""

    normal: Direction = (0.0, 0.0, -1.0)
    area_m2: Annotated[float, Field(gt=0)] = 4.0
    efficiency: Annotated[float, Field(gt=0, le=1)] = 0.3
    degradation: Annotated[float, Field(gt=0, le=1)] = 1.0
    max_incidence_deg: Annotated[float, Field(ge=0, le=90)] = 60.0
    steerable_axis: Direction | None = None


class Loads(Model):
    """Electrical loads in W: the bus always, the others on top in their modes."""

    bus_w: Annotated[float, Field(ge=0)] = 200.0
    observing_w: Annotated[float, Field(ge=0)] = 400.0
    link_w: Annotated[float, Field(ge=0)] = 100.0
    slew_w: Annotated[float, Field(ge=0)] = 50.0
    desat_w: Annotated[float, Field(ge=0)] = 30.0


class Battery(Model):
    capacity_wh: Annotated[float, Field(gt=0)]
    initial_soc: Annotated[float, Field(ge=0, le=1)] = 0.8
    min_soc: Annotated[float, Field(ge=0, lt=1)] = 0.3
    charge_efficiency: Annotated[float, Field(gt=0, le=1)] = 0.95
    discharge_efficiency: Annotated[float, Field(gt=0, le=1)] = 0.95
    max_charge_w: Annotated[float, Field(gt=0)] = 500.0

    @model_validator(mode="after")
    def _start_above_min(self) -> Self:
        if self.initial_soc < self.min_soc:
            raise ValueError(
                f"initial_soc {self.initial_soc:g} is below min_soc {self.min_soc:g}; "
                "the plan would start in violation"
            )
        return self


class Power(Model):
    """Loads and battery; the planner keeps the state of charge at or above ``min_soc``."""

    loads: Loads = Loads()
    battery: Battery
    #: ``when_needed``: when pointing at the sources cannot keep the battery above its
    #: floor, the planner may turn the array to the Sun between scans (a slew out and back
    #: to the same attitude); ``never``: it always points at a source
    charge_attitude: Literal["when_needed", "never"] = "when_needed"


class Blackout(UtcSpan):
    """A fixed span with no observing, slewing or desaturation (e.g. station keeping)."""

    label: str = "blackout"


class Operations(Model):
    """Operations rules of one spacecraft (defaults are assumptions for a BHEX-class bus)."""

    min_scan_min: Annotated[float, Field(gt=0)] = 30.0
    max_scan_min: Annotated[float, Field(gt=0)] = 600.0
    daily_budget_h: Annotated[float, Field(ge=0, le=24)] = 10.0
    slew_rate_deg_s: Annotated[float, Field(gt=0)] = 0.5
    slew_settle_s: Annotated[float, Field(ge=0)] = 300.0
    desat_duration_min: Annotated[float, Field(gt=0)] = 15.0
    desat_max_interval_h: Annotated[float, Field(gt=0)] = 12.0
    handover_gap_s: Annotated[float, Field(ge=0)] = 120.0
    thermal_recovery_min: Annotated[float, Field(ge=0)] = 30.0
    blackouts: list[Blackout] = []
    #: recording blocks: within a scan, data in blocks of at most ``record_block_min``, each
    #: followed by at least ``calibration_gap_min`` without recording (still pointed) for the
    #: ground array's calibration; None: one block per scan
    record_block_min: Annotated[float, Field(gt=0)] | None = None
    calibration_gap_min: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _scan_lengths(self) -> Self:
        if self.max_scan_min < self.min_scan_min:
            raise ValueError(
                f"max_scan_min {self.max_scan_min:g} is below min_scan_min {self.min_scan_min:g}"
            )
        return self

    @model_validator(mode="after")
    def _blocks_in_pairs(self) -> Self:
        # One without the other has no meaning: blocks need gaps, gaps need blocks.
        if (self.record_block_min is None) != (self.calibration_gap_min is None):
            given, missing = (
                ("record_block_min", "calibration_gap_min")
                if self.calibration_gap_min is None
                else ("calibration_gap_min", "record_block_min")
            )
            raise ValueError(
                f".{given}: recording blocks need both record_block_min and "
                f"calibration_gap_min; set {missing} too, or drop {given}"
            )
        return self


class Spacecraft(Model):
    _switches = frozenset({"terminal"})

    name: str
    orbit: Orbit
    attitude: Attitude = Attitude()
    antenna: Antenna
    star_trackers: StarTrackers = StarTrackers(required=0)
    radiator: Radiator | None = None
    #: ``terminal = false`` flies without an optical terminal: no downlink rule at all
    terminal: Terminal | None = Terminal()
    solar_panel: SolarPanel = SolarPanel()
    power: Power | None = None
    operations: Operations = Operations()

    @field_validator("terminal", mode="before")
    @classmethod
    def _terminal_off(cls, v: Any) -> Any:
        if v is False:
            return None
        if v is True:
            raise ValueError(
                "true is not a terminal; give a [spacecraft.terminal] table (axis, gimbal_deg), "
                "or false to fly without one"
            )
        return v

    def attitude_for(self, source: Source) -> Attitude:
        """The attitude strategy when pointing at ``source``: its own roll states, if any,
        replace the spacecraft's, and the default roll plan then starts at the first of them."""
        if source.roll_states_deg is None:
            return self.attitude
        rolls = list(source.roll_states_deg)
        plan = self.attitude.roll_plan.model_copy(update={"start_roll_deg": rolls[0]})
        return self.attitude.model_copy(update={"roll_states_deg": rolls, "roll_plan": plan})


# --- ground and sky ---------------------------------------------------------------------------
class Station(Model):
    name: str
    latitude_deg: Annotated[float, Field(ge=-90, le=90)]
    longitude_deg: Annotated[float, Field(ge=-180, le=360)]
    height_m: Annotated[float, Field(ge=-500, le=9000)]
    min_elevation_deg: Annotated[float, Field(ge=-5, le=90)] = 15.0
    #: two-character station code for VEX and the correlator (the EHT code when unset)
    code: Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9]$")] | None = None


class RadioTelescope(Station):
    """A ground radio telescope. ``weight`` (optional, default 1) ranks its (u,v) points in
    the planner's objective; with ``mission.detection`` on, whether a point counts at all
    follows from the SEFDs, so the weights may stay at 1."""

    dish_m: Annotated[float, Field(gt=0)]
    weight: Annotated[float, Field(ge=0)] = 1.0
    #: the highest frequency its receivers reach; above it the telescope forms no baseline
    max_frequency_ghz: Annotated[float, Field(gt=0)] | None = None
    aperture_efficiency: Efficiency = GROUND_APERTURE_EFFICIENCY
    system_temperature_k: Annotated[float, Field(gt=0)] = GROUND_SYSTEM_TEMPERATURE_K
    #: a published SEFD at the mission's frequency, Jy; overrides the two fields above
    sefd_jy: Annotated[float, Field(gt=0)] | None = None
    #: when the telescope takes part (campaign nights); None: always. Outside these spans it
    #: forms no baseline.
    available: list[UtcSpan] | None = None

    @field_validator("available")
    @classmethod
    def _some_time(cls, v: list[UtcSpan] | None) -> list[UtcSpan] | None:
        if v is not None and not v:
            raise ValueError(
                "an empty list leaves the telescope out of every baseline; give spans "
                "{start_utc = ..., end_utc = ...}, or drop the field for always available"
            )
        return v

    @property
    def sefd(self) -> float:
        """System equivalent flux density, Jy."""
        if self.sefd_jy is not None:
            return self.sefd_jy
        return _sefd(self.dish_m, self.aperture_efficiency, self.system_temperature_k)


class OpticalStation(Station):
    min_elevation_deg: Annotated[float, Field(ge=-5, le=90)] = 20.0
    #: optical terminals: how many spacecraft the station can link with at once
    terminals: Annotated[int, Field(ge=1)] = 1


class Source(Model):
    """A source. ``flux_jy``: its correlated flux density at baselines of
    ``flux_baseline_glambda``, falling as ``(|uv| / flux_baseline_glambda) ** -flux_index``
    (0: flat); needed only by the detection model (``mission.detection``)."""

    name: str
    ra_deg: Annotated[float, Field(ge=0, lt=360)]
    dec_deg: Annotated[float, Field(ge=-90, le=90)]
    aliases: list[str] = []
    flux_jy: Annotated[float, Field(gt=0)] | None = None
    flux_baseline_glambda: Annotated[float, Field(gt=0)] = 20.0
    flux_index: Annotated[float, Field(ge=0, le=4)] = 0.0
    #: this source's own roll states (its attitude strategy), in place of the spacecraft's
    roll_states_deg: Annotated[list[float], Field(min_length=1)] | None = None
    #: in a plan of several sources: its priority (multiplies its baselines' weights), and
    #: optional scan hours per UTC day it must get at least and may get at most
    weight: Annotated[float, Field(ge=0)] = 1.0
    min_hours_per_day: Annotated[float, Field(ge=0, le=24)] | None = None
    max_hours_per_day: Annotated[float, Field(ge=0, le=24)] | None = None
    #: target, calibrator or fringe finder (planner.calibrator_every_h and
    #: planner.fringe_finder_first say what the roles demand)
    role: Literal["target", "calibrator", "fringe_finder"] = "target"

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        if "," in v or not v.strip():
            raise ValueError(
                f"source name {v!r}: give a non-empty name without commas (plans of several "
                "sources list them comma-separated)"
            )
        return v

    @model_validator(mode="after")
    def _hours_in_order(self) -> Self:
        lo, hi = self.min_hours_per_day, self.max_hours_per_day
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(
                f"min_hours_per_day = {lo:g} exceeds max_hours_per_day = {hi:g}; "
                "lower the minimum or raise the maximum"
            )
        return self

    @field_validator("roll_states_deg")
    @classmethod
    def _distinct_rolls(cls, v: list[float] | None) -> list[float] | None:
        return None if v is None else distinct_rolls(v)

    def matches(self, key: str) -> bool:
        k = key.strip().lower().rstrip("*")
        return k in {n.lower().rstrip("*") for n in [self.name, *self.aliases]}


class Earth(Model):
    radius_km: Annotated[float, Field(gt=6000, lt=7000)] = 6378.137
    atmosphere_margin_km: Annotated[float, Field(ge=0, le=1000)] = 100.0


class Detection(Model):
    """Whether a (u,v) point counts: only when its baseline's SNR over
    ``mission.integration_s`` reaches ``snr_threshold``.

    Off by default, so plans depend on geometry and weights alone. ``snr_threshold`` 7: the
    EHT's fringe-detection threshold; ``efficiency`` 0.88: 2-bit sampling (Thompson, Moran
    & Swenson 2017, table 8.1).
    """

    enabled: bool = False
    snr_threshold: Annotated[float, Field(gt=0)] = 7.0
    efficiency: Efficiency = 0.88


class Mission(Model):
    """The observing band and the figures of merit.

    ``field_of_view_uas``: the image size the (u,v) filling fraction resolves (Palumbo et
    al. 2019 use 100 microarcsec for Sgr A* and M87*). ``bandwidth_ghz`` (recorded, both
    polarisations and sidebands combined) and ``integration_s`` (coherent integration) set
    each baseline's noise for ``detection``.
    """

    frequency_ghz: Annotated[float, Field(gt=0)]
    long_baseline_glambda: Annotated[float, Field(gt=0)] = 20.0
    field_of_view_uas: Annotated[float, Field(gt=0)] = 100.0
    bandwidth_ghz: Annotated[float, Field(gt=0)] | None = None
    integration_s: Annotated[float, Field(gt=0)] | None = None
    detection: Detection = Detection()
    #: data only where at least this many ground telescopes see the source with the
    #: spacecraft (2 or more for closure phases); 0: no such rule
    min_ground_telescopes: Annotated[int, Field(ge=0)] = 0

    @model_validator(mode="after")
    def _detection_inputs(self) -> Self:
        if self.detection.enabled:
            for name in ("bandwidth_ghz", "integration_s"):
                if getattr(self, name) is None:
                    raise ValueError(
                        f"detection.enabled needs mission.{name}; set it or turn detection off"
                    )
        return self

    earth: Earth = Earth()

    @property
    def wavelength_m(self) -> float:
        return 299792458.0 / (self.frequency_ghz * 1e9)


class TimelineSettings(Model):
    step_s: Annotated[float, Field(gt=0, le=3600)] = 60.0
    edge_tolerance_s: Annotated[float, Field(gt=0, le=1.0)] = 0.5
    informative: list[str] = ["panel_incidence", "sunlit"]
    #: the Sun's direction for exclusion angles: apparent (light time and the spacecraft's
    #: aberration, up to about 21 arcsec) or geometric
    sun: Literal["apparent", "geometric"] = "apparent"


#: a number of ``planner.uv_weight_curve``: finite, not negative, not true/false
CurveNumber = Annotated[float, Field(ge=0, strict=True)]


def _toml(x: Any) -> str:
    """A value as TOML writes it (true/false lower case), for messages."""
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_toml(y) for y in x) + "]"
    return str(x).lower() if isinstance(x, bool) else repr(x)


def _plain_number(x: Any) -> bool:
    """A finite int or float, not true/false."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


class PlannerSettings(Model):
    """How the planner scores and solves.

    ``objective``: ``cells`` maximises the weighted count of distinct long-baseline (u,v)
    cells (radial bins of ``cell_radial_glambda`` beyond the long-baseline threshold, times
    position-angle bins of ``cell_angle_deg``), then weighted data time (below); ``filling``
    maximises instead the (u,v) area filled, the filling fraction's numerator
    (:func:`~vlbisched.planning.problem.filling_view`); ``time`` maximises weighted data time
    alone.

    ``uv_weight_curve``: what a minute of data on one baseline is worth against its (u,v)
    radius, ``[[radius_glambda, weight], ...]``, linear between points and constant beyond
    the ends, times the telescope's weight. Data time is weighted by it (the second phase
    of ``cells``, all of ``time``), so every visible baseline counts while the daily budget
    is free and long ones win where it binds. Unset, it is ``[[0, 0.1], [L, 1.0], [2 L,
    1.5]]`` with L = ``mission.long_baseline_glambda``: long baselines are what only space
    gives (a ground array reaches about an Earth diameter), the longest the rarest and
    finest, so they weigh most; short ones repeat ground baselines but tie the spacecraft
    to the array for fringe search and calibration, so they stay above zero, ten short
    minutes worth one long one.
    """

    objective: Literal["cells", "filling", "time"] = "cells"
    resolution_s: Annotated[float, Field(ge=10, le=600)] = 60.0
    cell_radial_glambda: Annotated[float, Field(gt=0)] = 1.0
    cell_angle_deg: Annotated[float, Field(gt=0, le=90)] = 10.0
    uv_weight_curve: (
        Annotated[
            list[tuple[CurveNumber, CurveNumber]],
            Field(
                min_length=1,
                description="[[radius_glambda, weight], ...] sorted by radius: the worth of "
                "a data minute against |uv|, linear between points, constant beyond the "
                "ends; unset: [[0, 0.1], [L, 1.0], [2 L, 1.5]], L the long-baseline "
                "threshold, so long baselines weigh most and short ones stay above zero",
            ),
        ]
        | None
    ) = None
    time_limit_s: Annotated[float, Field(gt=0)] = 30.0
    #: the second phase (weighted data, among plans of the best cells) stops once its plan
    #: is proven within this share of its bound; 0 searches to the time limit
    tie_break_gap: Annotated[float, Field(ge=0, lt=1)] = 0.005
    workers: Annotated[int, Field(ge=1, le=64)] = 1
    seed: int = 1
    #: in a plan with calibrators: no target data more than this many hours after the
    #: last calibrator scan bin (None: no such rule)
    calibrator_every_h: Annotated[float, Field(gt=0, le=24)] | None = None
    #: in a plan with a fringe finder: each UTC day's first scan is on a fringe finder
    fringe_finder_first: bool = True

    @field_validator("uv_weight_curve", mode="before")
    @classmethod
    def _curve(cls, v: Any) -> Any:
        if v is None:
            return v
        example = "e.g. [[0, 0.1], [20, 1.0], [40, 1.5]]"
        if not isinstance(v, list) or not v:
            raise ValueError(f"give [radius_glambda, weight] points, {example}")
        for i, point in enumerate(v):
            ok = isinstance(point, list | tuple) and len(point) == 2
            ok = ok and all(_plain_number(x) for x in point)
            if not ok or not all(0 <= x for x in point):
                raise ValueError(
                    f"point {i} ({_toml(point)}) must be "
                    "[radius_glambda, weight], two finite numbers of at least 0; " + example
                )
        radii = [float(r) for r, _ in v]
        if any(b <= a for a, b in itertools.pairwise(radii)):
            raise ValueError(
                f"radii {', '.join(f'{r:g}' for r in radii)} Glambda must increase point by "
                "point; sort the [radius_glambda, weight] points and drop repeats"
            )
        if not any(w > 0 for _, w in v):
            raise ValueError(
                "every weight is 0, so no data would count; give the long baselines a "
                "weight above 0"
            )
        return v

    def uv_weights(self, long_baseline_glambda: float) -> tuple[tuple[float, float], ...]:
        """The curve's points, the default one built on the long-baseline threshold."""
        if self.uv_weight_curve is not None:
            return tuple(self.uv_weight_curve)
        lb = long_baseline_glambda
        return ((0.0, 0.1), (lb, 1.0), (2 * lb, 1.5))


class Scenario(Model):
    name: str
    description: str = ""
    mission: Mission
    spacecraft: Annotated[list[Spacecraft], Field(min_length=1)]
    radio_telescopes: list[RadioTelescope] = []
    optical_stations: list[OpticalStation] = []
    sources: Annotated[list[Source], Field(min_length=1)]
    timeline: TimelineSettings = TimelineSettings()
    planner: PlannerSettings = PlannerSettings()

    @field_validator("spacecraft", mode="before")
    @classmethod
    def _one_or_many(cls, v: Any) -> Any:
        return [v] if isinstance(v, dict) else v

    @model_validator(mode="after")
    def _unique_names(self) -> Self:
        # Names are looked up without regard to case (and sources by alias too), so they must
        # be unique that way; counted in one pass, so 200,000 sources cost no more than a scan.
        groups: list[tuple[str, list[Any]]] = [
            ("spacecraft", self.spacecraft),
            ("radio_telescopes", self.radio_telescopes),
            ("optical_stations", self.optical_stations),
        ]
        for label, items in groups:
            _refuse_repeats(label, [i.name.lower() for i in items], [i.name for i in items])
        tels = {t.name.lower() for t in self.radio_telescopes}
        both = sorted({s.name for s in self.optical_stations if s.name.lower() in tels})
        if both:
            raise ValueError(
                f"station name(s) {', '.join(both)} used by both a radio telescope and an "
                "optical station; events and exports name stations alone, so rename one "
                f"(e.g. {both[0]}-optical)"
            )
        keys: list[str] = []
        shown: list[str] = []
        for src in self.sources:
            names = {n.strip().lower().rstrip("*"): n for n in [src.name, *src.aliases]}
            keys += list(names)
            shown += list(names.values())
        _refuse_repeats("sources", keys, shown, "names and aliases")
        return self

    @model_validator(mode="after")
    def _downlink_possible(self) -> Self:
        if self.optical_stations:
            return self
        for i, craft in enumerate(self.spacecraft):
            if craft.terminal is not None:
                raise ValueError(
                    f"spacecraft.{i}.terminal: {craft.name} has an optical terminal but the "
                    "scenario has no [[optical_stations]] to take its downlink; add them, or "
                    "write terminal = false in its [spacecraft] table (and drop "
                    "[spacecraft.terminal]) to plan with no downlink rule"
                )
        return self

    @model_validator(mode="after")
    def _blocks_hold_a_bin(self) -> Self:
        res = self.planner.resolution_s
        for i, craft in enumerate(self.spacecraft):
            block = craft.operations.record_block_min
            if block is not None and block * 60 < res:
                raise ValueError(
                    f"spacecraft.{i}.operations.record_block_min = {block:g} is shorter than "
                    f"one planning bin (planner.resolution_s = {res:g} s); lengthen the block "
                    "or shorten the bins"
                )
        return self

    @model_validator(mode="after")
    def _enough_ground(self) -> Self:
        need, f = self.mission.min_ground_telescopes, self.mission.frequency_ghz
        if need > len(self.array):
            raise ValueError(
                f"mission.min_ground_telescopes = {need} but only {len(self.array)} radio "
                f"telescopes observe at {f:g} GHz (max_frequency_ghz); lower it or add "
                "[[radio_telescopes]]"
            )
        return self

    @property
    def array(self) -> list[RadioTelescope]:
        """The radio telescopes that observe at the mission's frequency."""
        f = self.mission.frequency_ghz
        return [t for t in self.radio_telescopes if (t.max_frequency_ghz or f) >= f]

    def craft(self, name: str) -> Spacecraft:
        """The spacecraft of that name (case aside)."""
        for c in self.spacecraft:
            if c.name.lower() == name.lower():
                return c
        known = ", ".join(c.name for c in self.spacecraft)
        raise ScenarioError(f"unknown spacecraft {name!r}; this scenario has: {known}")

    def source(self, key: str) -> Source:
        for s in self.sources:
            if s.matches(key):
                return s
        known = ", ".join(s.name for s in self.sources)
        raise ScenarioError(f"unknown source {key!r}; this scenario has: {known}")

    def station(self, name: str) -> Station:
        stations: list[Station] = [*self.radio_telescopes, *self.optical_stations]
        for st in stations:
            if st.name.lower() == name.lower():
                return st
        known = ", ".join(s.name for s in [*self.radio_telescopes, *self.optical_stations])
        raise ScenarioError(f"unknown station {name!r}; this scenario has: {known}")


# --- loading ---------------------------------------------------------------------------------
def _refuse_repeats(label: str, keys: list[str], shown: list[str], what: str = "names") -> None:
    counts = Counter(keys)
    repeated = sorted({name for key, name in zip(keys, shown, strict=True) if counts[key] > 1})
    if repeated:
        raise ValueError(
            f"{label} {what} must be unique (case aside); repeated: {', '.join(repeated[:5])}"
            f"{' ...' if len(repeated) > 5 else ''}; rename or remove the repeats"
        )


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=value`` -> (["a", "b", "c"], value); values are read as TOML, else as text."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected path.to.field=value")
    path, raw = text.split("=", 1)
    keys = [k for k in path.strip().split(".") if k]
    if not keys:
        raise ScenarioError(f"--set {text!r}: the field path is empty")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return keys, value


def _apply_override(data: dict[str, Any], keys: list[str], value: Any, text: str) -> None:
    if keys[0] == "spacecraft" and len(keys) > 1 and keys[1] in Spacecraft.model_fields:
        keys = keys[1:]  # spacecraft.orbit.x, as the file writes [spacecraft.orbit]
    if keys[0] not in Scenario.model_fields and keys[0] in Spacecraft.model_fields:
        craft = data.get("spacecraft")
        if isinstance(craft, dict) or (isinstance(craft, list) and len(craft) == 1):
            keys = ["spacecraft", "0", *keys]
        else:
            raise ScenarioError(
                f"--set {text}: the scenario has several spacecraft; "
                f"name one, e.g. spacecraft.<name>.{'.'.join(keys)}"
            )
    node: Any = data
    for i, key in enumerate(keys):
        last = i == len(keys) - 1
        if key == "spacecraft" and isinstance(node, dict) and isinstance(node.get(key), dict):
            node[key] = [node[key]]
        if isinstance(node, list):
            idx = _list_index(node, key)
            if idx is None:
                names = ", ".join(
                    str(x.get("name", j) if isinstance(x, dict) else j) for j, x in enumerate(node)
                )
                raise ScenarioError(
                    f"--set {text}: no entry {key!r} in {'.'.join(keys[:i])}; "
                    f"use an index or one of: {names}"
                )
            if last:
                node[idx] = value
            else:
                node = node[idx]
        elif isinstance(node, dict):
            if last:
                node[key] = value
            else:
                node = node.setdefault(key, {})
        else:
            raise ScenarioError(
                f"--set {text}: {'.'.join(keys[:i])} is a value, not a table; shorten the path"
            )


def _list_index(items: list[Any], key: str) -> int | None:
    if key.lstrip("-").isdigit():
        idx = int(key)
        return idx if -len(items) <= idx < len(items) else None
    for j, item in enumerate(items):
        if isinstance(item, dict) and str(item.get("name", "")).lower() == key.lower():
            return j
    return None


def _describe(err: Any, data: Any) -> str:
    loc = [str(p) for p in err["loc"]]
    path: list[str] = []
    node = data
    for k, p in enumerate(loc):
        last = k == len(loc) - 1
        if isinstance(node, list) and p.isdigit() and int(p) < len(node):
            path.append(p)
            node = node[int(p)]
        elif isinstance(node, dict) and p in node:
            path.append(p)
            node = node[p]
        elif isinstance(node, dict) and p == "0" and path and path[-1] == "spacecraft":
            path.append(p)  # a single [spacecraft] table stands for spacecraft.0
        elif isinstance(node, list) and p.isdigit() and err["type"] == "missing" and last:
            shown = _shown(node)
            return f"{'.'.join(path)}{shown}: item {p} (from 0) is missing; give every item"
        elif err["type"] == "missing" and last:
            path.append(p)
        # else: a tag pydantic inserts (a union's "kepler", ...) that is not in the data
    field = ".".join(path) or "(top level)"
    if err["type"] == "missing":
        return f"{field}: required field is missing; add it"
    msg = err["msg"].removeprefix("Value error, ")
    if msg.startswith(".") and err["type"] == "value_error":
        return f"{field if path else ''}{msg}".lstrip(".")  # a field named by its table
    if not path and err["type"] == "value_error":
        return msg  # a rule across fields: the message names them
    shown = _shown(err.get("input"))
    if err["type"] == "extra_forbidden":
        return f"{field}{shown}: unknown field; check its spelling and unit suffix"
    return f"{field}{shown}: {msg}"


def _shown(value: Any) -> str:
    """`` = value`` as the file writes it, or nothing for a table or a long list."""
    if isinstance(value, bool):
        return f" = {str(value).lower()}"
    if isinstance(value, datetime):
        return f" = {value.isoformat().replace('+00:00', 'Z')}"
    if isinstance(value, dict):
        return ""
    if isinstance(value, list | tuple):
        text = "[" + ", ".join(_shown(v)[3:] for v in value) + "]"
        return (
            f" = {text}" if len(text) <= 40 and not any(isinstance(v, dict) for v in value) else ""
        )
    return f" = {value!r}"


def validation_text(exc: ValidationError, data: Any) -> str:
    """A pydantic error in one line: the first field at fault, and how many more."""
    errors = exc.errors()
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{_describe(errors[0], data)}{more}"


def scenario_from_dict(data: dict[str, Any], origin: str = "<scenario>") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(f"{origin}: {validation_text(exc, data)}") from None


def read_utf8(path: Path, error: type[Exception]) -> str:
    """A text file's contents; a file that is not UTF-8 or cannot be read raises ``error``."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
            "save it as UTF-8"
        ) from None
    except OSError as exc:
        raise error(
            f"{path}: cannot be read ({exc.strerror}); check the path and permissions"
        ) from None


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override and validate a scenario file."""
    p = Path(path)
    if not p.is_file():
        hint = ", ".join(sorted(x.name for x in Path("scenarios").glob("*.toml")))
        extra = f"; shipped scenarios: {hint}" if hint else ""
        raise ScenarioError(f"{p}: no such scenario file{extra}")
    text = read_utf8(p, ScenarioError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        _apply_override(data, keys, value, text)
    _resolve_paths(data, p.parent)
    return scenario_from_dict(data, str(p))


def _resolve_paths(data: dict[str, Any], base: Path) -> None:
    craft = data.get("spacecraft")
    for c in [craft] if isinstance(craft, dict) else craft if isinstance(craft, list) else []:
        orbit = c.get("orbit") if isinstance(c, dict) else None
        if isinstance(orbit, dict) and orbit.get("kind") == "oem" and "path" in orbit:
            q = Path(str(orbit["path"]))
            orbit["path"] = str(q if q.is_absolute() else (base / q))
