"""Functional constraints as signed margins in degrees (>= 0 where the constraint holds).

Each :class:`Constraint` is a vectorised function of a :class:`~vlbisched.core.geometry.Snapshot`
and a roll (scalar or per epoch). ``build_constraints`` lists them for a spacecraft:

==================  ================================================================
name                holds when
==================  ================================================================
antenna_sun         the Sun is outside the antenna's Sun exclusion cone
antenna_earth       the Earth (limb by default) is outside the antenna's cone
antenna_moon        the Moon is outside the antenna's cone
occultation         the line of sight to the source clears the Earth and atmosphere
ground:<telescope>  the radio telescope sees the source above its elevation mask
star_trackers       at least ``required`` trackers are unblinded, pairwise separated
radiator            the bodies listed are outside the radiator's baffle cone
downlink:<station>  the optical station sees the spacecraft above its mask, and the
                    station lies within the terminal's gimbal range
downlink_any        at least one optical station is in ``downlink:<station>``
panel_incidence     the Sun is within ``max_incidence_deg`` of the panel normal
sunlit              the Sun's disc is clear of the Earth's (no umbra or penumbra)
==================  ================================================================

Roles: ``spacecraft`` constraints make up the combined observing window; ``ground``
constraints decide which baselines exist; ``link`` ones (one optical station each) are the
candidates for link sessions and handovers; ``informative`` ones (by default the power pair,
see the scenario's ``timeline.informative``) are reported but not combined.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from vlbisched.core.geometry import Body, Snapshot, angle_deg
from vlbisched.core.power import incidence_deg

if TYPE_CHECKING:
    from vlbisched.scenario import BodyCone, Scenario, Spacecraft

__all__ = ["Constraint", "build_constraints", "cone_margin"]

FloatArray = npt.NDArray[np.float64]
Roll = float | FloatArray
Margin = Callable[[Snapshot, Roll], FloatArray]
Role = Literal["spacecraft", "ground", "link", "informative"]

NEVER = -180.0


@dataclass(frozen=True)
class Constraint:
    name: str
    family: str
    role: Role
    roll_dependent: bool
    margin: Margin
    station: str | None = None
    description: str = ""


@dataclass(frozen=True)
class _Cone:
    """An exclusion cone built here (the radiator's baffle), shaped like a scenario's."""

    angle_deg: float
    measured_from: str


def cone_margin(direction: FloatArray, body: Body, cone: BodyCone | _Cone) -> FloatArray:
    """How far (deg) the body is outside a cone around ``direction``."""
    sep = angle_deg(direction, body.direction)
    if cone.measured_from == "limb":
        sep = sep - body.radius_deg
    return sep - cone.angle_deg


def _along_boresight(v: tuple[float, float, float]) -> bool:
    return abs(v[0]) < 1e-12 and abs(v[1]) < 1e-12


def _cones_margin(
    vector: tuple[float, float, float], cones: Mapping[str, BodyCone | _Cone | None]
) -> Margin:
    active = {k: c for k, c in cones.items() if c is not None}

    def margin(snap: Snapshot, roll: Roll) -> FloatArray:
        d = snap.body_vector(vector, roll)
        out = np.full(snap.size, 180.0)
        for body, cone in active.items():
            out = np.minimum(out, cone_margin(d, snap.body(body), cone))
        return out

    return margin


def build_constraints(scenario: Scenario, craft: Spacecraft) -> list[Constraint]:
    informative = set(scenario.timeline.informative)
    out: list[Constraint] = []

    def add(name: str, family: str, roll_dep: bool, margin: Margin, **kw: str) -> None:
        role: Role
        if name in informative or family in informative:
            role = "informative"
        elif family == "ground":
            role = "ground"
        elif family == "downlink" and name != "downlink_any":
            role = "link"
        else:
            role = "spacecraft"
        out.append(Constraint(name, family, role, roll_dep, margin, **kw))

    boresight = (0.0, 0.0, 1.0)
    ant = craft.antenna
    for body in ("sun", "earth", "moon"):
        cone = getattr(ant, body)
        if cone is not None:
            add(
                f"antenna_{body}",
                "antenna",
                False,
                _cones_margin(boresight, {body: cone}),
                description=f"{body.capitalize()} at least {cone.angle_deg:g} deg from the "
                f"boresight ({cone.measured_from})",
            )

    def occult(snap: Snapshot, roll: Roll) -> FloatArray:
        return snap.occultation_margin_deg()

    add("occultation", "occultation", False, occult, description="source clear of the Earth")

    for tel in scenario.array:
        add(
            f"ground:{tel.name}",
            "ground",
            False,
            _ground_margin(tel.name, tel.min_elevation_deg),
            station=tel.name,
            description=f"source above {tel.min_elevation_deg:g} deg at {tel.name}",
        )

    st = craft.star_trackers
    if st.required > 0:
        add(
            "star_trackers",
            "star_trackers",
            True,
            _tracker_margin(craft),
            description=f"{st.required} of {len(st.units)} trackers unblinded",
        )

    if craft.radiator is not None:
        rad = craft.radiator
        cones: dict[str, BodyCone | _Cone | None] = {}
        for body in rad.bodies:
            cones[body] = _Cone(rad.baffle_deg, rad.measured_from)
        add(
            "radiator",
            "radiator",
            not _along_boresight(rad.normal),
            _cones_margin(rad.normal, cones),
            description=f"{', '.join(rad.bodies)} outside the {rad.baffle_deg:g} deg baffle",
        )

    if craft.terminal is not None and scenario.optical_stations:
        term = craft.terminal
        margins = []
        for ops in scenario.optical_stations:
            m = _downlink_margin(ops.name, ops.min_elevation_deg, term.axis, term.gimbal_deg)
            margins.append(m)
            add(
                f"downlink:{ops.name}",
                "downlink",
                True,
                m,
                station=ops.name,
                description=f"{ops.name} above {ops.min_elevation_deg:g} deg and within "
                f"{term.gimbal_deg:g} deg of the terminal axis",
            )

        def any_link(snap: Snapshot, roll: Roll, _ms: list[Margin] = margins) -> FloatArray:
            return np.max([m(snap, roll) for m in _ms], axis=0)

        add("downlink_any", "downlink", True, any_link, description="some optical station")

    panel = craft.solar_panel

    def incidence(snap: Snapshot, roll: Roll) -> FloatArray:
        # A steerable panel at its best setting about its axis, as the power model has it.
        return panel.max_incidence_deg - incidence_deg(snap, roll, panel)

    add(
        "panel_incidence",
        "power",
        not _along_boresight(panel.steerable_axis or panel.normal),
        incidence,
        description=f"Sun within {panel.max_incidence_deg:g} deg of the panel normal",
    )

    def sunlit(snap: Snapshot, roll: Roll) -> FloatArray:
        sep = angle_deg(snap.sun.direction, snap.earth.direction)
        return sep - (snap.sun.radius_deg + snap.earth.radius_deg)

    add("sunlit", "power", False, sunlit, description="no Earth shadow (umbra or penumbra)")
    return out


def _ground_margin(name: str, mask_deg: float) -> Margin:
    def margin(snap: Snapshot, roll: Roll) -> FloatArray:
        return snap.source_elevation_deg(name) - mask_deg

    return margin


def _downlink_margin(
    name: str, mask_deg: float, axis: tuple[float, float, float], gimbal_deg: float
) -> Margin:
    def margin(snap: Snapshot, roll: Roll) -> FloatArray:
        el, los = snap.spacecraft_from_station(name)
        term = snap.body_vector(axis, roll)
        off_axis = angle_deg(term, -los)
        return np.minimum(el - mask_deg, gimbal_deg - off_axis)

    return margin


def _tracker_margin(craft: Spacecraft) -> Margin:
    st = craft.star_trackers
    units = st.units
    cones = {"sun": st.sun, "earth": st.earth, "moon": st.moon}
    per_unit = [_cones_margin(u.axis, cones) for u in units]
    # Sets of trackers that may be used together: pairwise at least min_separation apart.
    axes = np.array([u.axis for u in units])
    sets = [
        c
        for c in combinations(range(len(units)), st.required)
        if all(
            np.degrees(np.arccos(np.clip(axes[a] @ axes[b], -1, 1))) >= st.min_separation_deg
            for a, b in combinations(c, 2)
        )
    ]

    def margin(snap: Snapshot, roll: Roll) -> FloatArray:
        if not sets:
            return np.full(snap.size, NEVER)
        m = np.array([f(snap, roll) for f in per_unit])
        return np.max([m[list(c)].min(axis=0) for c in sets], axis=0)

    return margin
