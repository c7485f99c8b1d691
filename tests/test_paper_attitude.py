"""The shipped BHEX scenario holds the published attitude, checked by attitude-sphere reasoning.

The published TRIAD puts the boresight (+Z) on the source and the constraint axis +Y on the
roll reference. During a day the pointing is inertial, so the Sun stays on one side of the
body (it moves about 1 deg a day) while the Earth circles the spacecraft's sky once an orbit.
These tests predict from that picture, with their own TRIAD and Skyfield's Sun, which windows
a roll state can have, and check the timeline agrees.
"""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime

import numpy as np
import pytest

from vlbisched.core.attitude import Pointing, source_vector
from vlbisched.core.ephemeris import Horizon, kernel
from vlbisched.core.geometry import Geometry, angle_deg
from vlbisched.core.timeline import compute_timeline
from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.scenario import Scenario
from vlbisched.schedules.validate import validate

degree = 1.0
MARGIN = 1 * degree  # the Sun's motion in a day, so that a prediction holds all day
QUARTERS = [0.0, 90.0, 180.0, 270.0]


def body_axes(ra_deg: float, dec_deg: float, roll_deg: float) -> dict[str, np.ndarray]:
    """GCRS images of body +X, +Y, +Z by the published TRIAD, written out here."""
    a, d = np.radians(ra_deg), np.radians(dec_deg)
    s = np.array([np.cos(d) * np.cos(a), np.cos(d) * np.sin(a), np.sin(d)])
    north = np.array([-np.sin(d) * np.cos(a), -np.sin(d) * np.sin(a), np.cos(d)])
    th = np.radians(roll_deg)
    y = north * np.cos(th) + np.cross(s, north) * np.sin(th)
    return {"x": np.cross(y, s), "y": y, "z": s}


def to_gcrs(axes: dict[str, np.ndarray], b: tuple[float, float, float]) -> np.ndarray:
    return axes["x"] * b[0] + axes["y"] * b[1] + axes["z"] * b[2]


def sun_unit(day: datetime) -> np.ndarray:
    """Skyfield's geocentric Sun over the day (3, 25); parallax from orbit is under 0.02 deg."""
    h = Horizon(day, 86400.0)
    eph = kernel()
    p = eph["earth"].at(h.sf_time(np.linspace(0, 86400.0, 25))).observe(eph["sun"]).position.km
    return p / np.linalg.norm(p, axis=0)


def quarter_rolls(bhex: Scenario, name: str, day: datetime):  # type: ignore[no-untyped-def]
    src = bhex.source(name).model_copy(update={"roll_states_deg": QUARTERS})
    return compute_timeline(bhex, src, day, 1.0, step_s=120.0)


def test_plus_y_reference_is_plus_x_reference_turned_a_quarter() -> None:
    s = source_vector(187.7, 12.4)
    rolls = np.radians(np.arange(0.0, 360.0, 15.0))
    on_y = Pointing(s, rolls + np.pi / 2, np.array([0.0, 1.0, 0.0]))
    on_x = Pointing(s, rolls, np.array([1.0, 0.0, 0.0]))
    assert np.abs(on_y.matrix() - on_x.matrix()).max() < 1e-12


def test_shipped_bhex_uses_the_published_triad(bhex: Scenario) -> None:
    craft = bhex.spacecraft[0]
    assert craft.attitude.reference_axis == (0.0, 1.0, 0.0)
    src = bhex.source("M87")
    geo = Geometry(bhex, src, Horizon(datetime(2025, 1, 1, tzinfo=UTC), 3600.0))
    snap = geo.at(np.array([0.0]))
    mine = body_axes(src.ra_deg, src.dec_deg, 0.0)
    for name, b in (("x", (1.0, 0.0, 0.0)), ("y", (0.0, 1.0, 0.0)), ("z", (0.0, 0.0, 1.0))):
        assert angle_deg(snap.body_vector(b, 0.0)[:, 0], mine[name]) < 1e-9
    # At roll 0 the terminal (+X) points east on the sky, 90 deg from the roll reference.
    a = np.radians(src.ra_deg)
    east = np.array([-np.sin(a), np.cos(a), 0.0])
    assert angle_deg(mine["x"], east) < 1e-9


def test_m87_in_january_keeps_the_sun_off_the_trackers_at_roll_0(bhex: Scenario) -> None:
    day = datetime(2025, 1, 29, tzinfo=UTC)
    craft = bhex.spacecraft[0]
    src = bhex.source("M87")
    sun = sun_unit(day)
    cone = craft.star_trackers.sun
    assert cone is not None and craft.radiator is not None

    def min_sun_angle(roll: float, b: tuple[float, float, float]) -> float:
        axis = to_gcrs(body_axes(src.ra_deg, src.dec_deg, roll), b)
        return float(angle_deg(axis[:, None], sun).min())

    def max_sun_angle(roll: float, b: tuple[float, float, float]) -> float:
        axis = to_gcrs(body_axes(src.ra_deg, src.dec_deg, roll), b)
        return float(angle_deg(axis[:, None], sun).max())

    units = [u.axis for u in craft.star_trackers.units]
    # Roll 0 (published): the Sun stays outside both trackers' and the radiator's cones.
    for b in units:
        assert min_sun_angle(0.0, b) > cone.angle_deg + MARGIN
    assert min_sun_angle(0.0, craft.radiator.normal) > craft.radiator.baffle_deg + MARGIN
    # Roll 90 (the body turned back a quarter): the Sun sits inside one tracker all day.
    assert min(max_sun_angle(90.0, b) for b in units) < cone.angle_deg - MARGIN

    tl = quarter_rolls(bhex, "M87", day)
    assert tl.window("star_trackers", 0.0).durations.sum() > 6 * 3600
    assert tl.window("star_trackers", 90.0).durations.sum() == 0
    assert tl.window("radiator", 0.0).durations.sum() > 6 * 3600


def test_sgra_needs_its_own_rolls_for_the_downlink(bhex: Scenario) -> None:
    day = datetime(2025, 6, 15, tzinfo=UTC)
    craft = bhex.spacecraft[0]
    src = bhex.source("SgrA")
    assert craft.terminal is not None
    geo = Geometry(bhex, src, Horizon(day, 86400.0))
    snap = geo.at(np.linspace(0.0, 86400.0, 289))
    r, v = snap.r_sc, snap.v_sc
    normal = np.cross(r, v, axis=0)
    normal /= np.linalg.norm(normal, axis=0)
    # At rolls 0/180 the terminal lies within 20 deg of the orbit normal, so the Earth, which
    # stays in the orbit plane, never comes inside its gimbal range.
    for roll in (0.0, 180.0):
        x = to_gcrs(body_axes(src.ra_deg, src.dec_deg, roll), craft.terminal.axis)
        off_normal = angle_deg(x[:, None], normal)
        assert np.minimum(off_normal, 180 - off_normal).max() < 20 * degree
        assert angle_deg(x[:, None], -r).min() > craft.terminal.gimbal_deg
    # At rolls 90/270 it lies in the plane and reaches the Earth half of each orbit.
    x90 = to_gcrs(body_axes(src.ra_deg, src.dec_deg, 90.0), craft.terminal.axis)
    earthward = angle_deg(x90[:, None], -r) < craft.terminal.gimbal_deg
    assert 0.3 < earthward.mean() < 0.7

    tl = quarter_rolls(bhex, "SgrA", day)
    for roll in (0.0, 180.0):
        assert tl.window("downlink_any", roll).durations.sum() == 0
    assert (tl.window("downlink_any", 90.0) | tl.window("downlink_any", 270.0)).durations.sum() > (
        6 * 3600
    )
    # So the scenario gives Sgr A* those rolls, and its timeline has the downlink.
    assert bhex.source("SgrA").roll_states_deg == [90.0, 270.0]
    assert craft.attitude_for(src).roll_states_deg == [90.0, 270.0]


@pytest.mark.parametrize("name", ["M87", "3C273", "3C279"])
def test_sources_near_m87_fly_the_spacecraft_rolls(bhex: Scenario, name: str) -> None:
    """They give no rolls of their own, so they fly the spacecraft's 0/180: in January both
    rolls have hours of combined window, the plan scans at both and at no other roll and
    validates, and the validator refuses a scan turned a quarter, to a roll not theirs."""
    assert bhex.source(name).roll_states_deg is None
    assert bhex.spacecraft[0].attitude_for(bhex.source(name)).roll_states_deg == [0.0, 180.0]
    day = datetime(2025, 1, 29, tzinfo=UTC)
    plan = plan_horizon(PlanRequest(bhex, name, day, 0.5, planner="greedy"))
    assert plan.valid, plan.violations
    (problem,) = plan.problems
    assert problem.roll_states == (0.0, 180.0)
    # About 12 h of combined window a day in January (6 h in these 12 h), half at each roll.
    hours = problem.scan_ok.sum(axis=1) * problem.resolution_s / 3600
    assert min(hours) > 2.5 and sum(hours) > 5.5, hours
    (schedule,) = plan.schedules
    scans = schedule.of_kind("scan")
    assert {a.roll_deg for a in scans} == {0.0, 180.0}
    assert {a.roll_deg for a in schedule.activities if a.roll_deg is not None} <= {0.0, 180.0}
    turned = replace(scans[0], roll_deg=90.0)
    others = [a for a in schedule.activities if a is not scans[0]]
    acts = sorted([*others, turned], key=lambda a: a.start_s)
    assert "roll" in {v.rule for v in validate(replace(schedule, activities=acts))}
