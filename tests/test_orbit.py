"""Orbits: analytic cases, the fast path against the Cowell reference, TLE and OEM sources."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from vlbisched.core.ephemeris import Horizon, j2000_seconds
from vlbisched.core.oem import OemError, read_oem, write_oem
from vlbisched.core.orbit import (
    GM_EARTH,
    J2,
    R_EARTH,
    Cowell,
    KeplerJ2,
    make_orbit,
    oem_orbit,
    tle_orbit,
)
from vlbisched.scenario import TleOrbit, load_scenario

from .conftest import BHEX, km, meter

DAY = 86400.0
ISS = (
    "1 25544U 98067A   14020.93268519  .00009878  00000-0  18200-3 0  5082",
    "2 25544  51.6498 109.4756 0003572  55.9686 274.8005 15.49815350868473",
)


@pytest.fixture(scope="module")
def kepler(bhex) -> KeplerJ2:  # type: ignore[no-untyped-def]
    return KeplerJ2.from_spec(bhex.spacecraft[0].orbit)


def test_period_is_keplerian_without_j2(kepler: KeplerJ2) -> None:
    two_body = KeplerJ2(**{**kepler.__dict__, "j2": 0.0})
    assert two_body.period_s == pytest.approx(2 * math.pi * math.sqrt(26563.88**3 / GM_EARTH))
    assert two_body.period_s / 3600 == pytest.approx(11.97, abs=0.01)  # the brief's figure
    r0 = two_body.state(np.array([two_body.epoch_j2000_s]))[0]
    r1 = two_body.state(np.array([two_body.epoch_j2000_s + two_body.period_s]))[0]
    assert np.linalg.norm(r1 - r0) < 1 * meter


def test_cowell_two_body_matches_kepler(kepler: KeplerJ2) -> None:
    t0 = kepler.epoch_j2000_s
    cowell = Cowell.from_kepler(kepler, j2=0.0, j3=0.0, third_body=False).propagate(
        t0, t0 + 7 * DAY
    )
    two_body = KeplerJ2(**{**kepler.__dict__, "j2": 0.0})
    t = np.linspace(t0, t0 + 7 * DAY, 500)
    assert np.linalg.norm(cowell.state(t)[0] - two_body.state(t)[0], axis=0).max() < 1 * meter


def test_j2_nodal_regression_matches_secular_rate() -> None:
    # An inclined orbit (i = 55 deg): the node drifts at -3/2 n J2 (R/p)^2 cos i.
    a, inc = 26563.88, math.radians(55.0)
    kep = KeplerJ2(j2000_seconds(datetime(2025, 1, 1, tzinfo=UTC)), a, 0.001, inc, 1.0, 0.0, 0.0)
    t0 = kep.epoch_j2000_s
    span = 30 * DAY
    orbit = Cowell.from_kepler(kep, j3=0.0, third_body=False).propagate(t0, t0 + span)
    t = np.linspace(t0, t0 + span, 3000)
    r, v = orbit.state(t)
    h = np.cross(r, v, axis=0)
    raan = np.unwrap(np.arctan2(h[0], -h[1]))
    # The numerical orbit uses the true pole; compare the drift rate of the fitted line.
    rate = np.polyfit(t - t0, raan, 1)[0]
    n = math.sqrt(GM_EARTH / a**3)
    expected = -1.5 * n * J2 * (R_EARTH / (a * (1 - 0.001**2))) ** 2 * math.cos(inc)
    assert rate == pytest.approx(expected, rel=0.02)


def test_fast_path_against_cowell_after_1_7_90_days(kepler: KeplerJ2) -> None:
    """The J2 secular fast path against the full Cowell reference (J2, J3, Sun, Moon).

    Measured at BHEX: about 3 km after 1 day, 28 km after 7 days and 320 km after 90 days,
    nearly all from the Sun and Moon (the brief expects ~20 km a week from them).
    """
    fast = kepler.fit_mean_elements()
    t0 = kepler.epoch_j2000_s
    ref = Cowell.from_kepler(kepler).propagate(t0, t0 + 90 * DAY)
    bounds_km = {1: 5 * km, 7: 40 * km, 90: 450 * km}
    for days, bound in bounds_km.items():
        t = np.linspace(t0 + (days - 1) * DAY, t0 + days * DAY, 400)
        diff = np.linalg.norm(ref.state(t)[0] - fast.state(t)[0], axis=0).max()
        assert diff < bound, (days, diff)
    # Without the mean-element fit the along-track drift is several times larger.
    t = np.array([t0 + 7 * DAY])
    raw = np.linalg.norm(ref.state(t)[0] - kepler.state(t)[0])
    fitted = np.linalg.norm(ref.state(t)[0] - fast.state(t)[0])
    assert raw > 3 * fitted


def test_kepler_velocity_is_the_derivative_of_position(kepler: KeplerJ2) -> None:
    t = kepler.epoch_j2000_s + np.array([1000.0, 50_000.0])
    dt = 0.5
    numeric = (kepler.state(t + dt)[0] - kepler.state(t - dt)[0]) / (2 * dt)
    assert np.abs(numeric - kepler.state(t)[1]).max() < 1e-6  # km/s


def test_tle_source_matches_skyfield_sgp4() -> None:
    from skyfield.api import EarthSatellite

    from vlbisched.core.ephemeris import timescale

    spec = TleOrbit(kind="tle", line1=ISS[0], line2=ISS[1])
    ts = timescale()
    sat = EarthSatellite(*ISS, ts=ts)
    start = (sat.epoch.tt - 2451545.0) * DAY
    orbit = tle_orbit(spec, start, start + DAY)
    t = np.sort(np.random.default_rng(1).uniform(start, start + DAY, 300))
    ref = sat.at(ts.tt_jd(2451545.0, t / DAY)).position.km
    # Tabulated every 120 s with velocities; a LEO orbit is the hardest case for this.
    assert np.linalg.norm(orbit.state(t)[0] - ref, axis=0).max() < 1 * meter


def test_oem_round_trip_as_orbit_source(kepler: KeplerJ2, tmp_path: Path) -> None:
    horizon = Horizon(datetime(2025, 1, 1, tzinfo=UTC), DAY)
    path = write_oem(tmp_path / "bhex.oem", kepler, horizon, step_s=60.0, object_name="BHEX")
    text = path.read_text()
    assert text.startswith("CCSDS_OEM_VERS = 2.0") and "REF_FRAME = GCRF" in text
    orbit = oem_orbit(path)
    t = horizon.start_j2000_s + np.linspace(0, DAY, 777)
    assert np.linalg.norm(orbit.state(t)[0] - kepler.state(t)[0], axis=0).max() < 1 * meter
    scenario = load_scenario(BHEX, ["spacecraft.0.orbit={kind='oem', path='" + str(path) + "'}"])
    model = make_orbit(scenario.spacecraft[0].orbit, horizon)
    assert np.linalg.norm(model.state(t)[0] - kepler.state(t)[0], axis=0).max() < 1 * meter
    late = Horizon(datetime(2025, 1, 3, tzinfo=UTC), DAY)
    with pytest.raises(ValueError, match="give an orbit that spans the horizon"):
        make_orbit(scenario.spacecraft[0].orbit, late).state(np.array([late.start_j2000_s]))


def test_malformed_oem_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.oem"
    bad.write_text(
        "CCSDS_OEM_VERS = 2.0\nMETA_START\nCENTER_NAME = MARS\nREF_FRAME = GCRF\n"
        "TIME_SYSTEM = UTC\nMETA_STOP\n"
    )
    with pytest.raises(OemError, match="only EARTH"):
        read_oem(bad)
    bad.write_text(
        "CCSDS_OEM_VERS = 2.0\nMETA_START\nCENTER_NAME = EARTH\nREF_FRAME = ITRF\n"
        "TIME_SYSTEM = UTC\nMETA_STOP\n"
    )
    with pytest.raises(OemError, match="REF_FRAME 'ITRF'"):
        read_oem(bad)


@pytest.mark.parametrize(
    "elements",
    [
        (39100.0, 0.0, 90.0, 227.06, 0.0, 0.0),  # THEZA-A: circular, polar
        (26000.0, 0.3, 63.4, 40.0, 270.0, 200.0),  # eccentric, inclined
        (42164.0, 0.001, 0.0, 0.0, 0.0, 10.0),  # near-equatorial
    ],
)
def test_state_to_elements_inverts_elements_to_state(
    elements: tuple[float, float, float, float, float, float],
) -> None:
    from vlbisched.core.orbit import elements_to_state, state_to_elements

    a, e, i, raan, argp, mean = elements
    r, v = elements_to_state(a, e, *np.radians([i, raan, argp, mean]))
    back = state_to_elements(r[:, 0], v[:, 0])
    assert back[0] == pytest.approx(a, abs=1 * meter)
    assert back[1] == pytest.approx(e, abs=1e-9)
    assert math.degrees(back[2]) == pytest.approx(i, abs=1e-7)
    # Where the node or the perigee is undefined, only their sums with the anomaly are.
    lon = math.degrees(back[3] + back[4] + back[5]) % 360
    assert lon == pytest.approx((raan + argp + mean) % 360, abs=1e-6)
    if i > 0:
        assert math.degrees(back[3]) == pytest.approx(raan, abs=1e-7)
    if e > 0 and i > 0:
        assert math.degrees(back[4]) == pytest.approx(argp, abs=1e-6)


def test_osculating_elements_of_a_tle_orbit_match_its_mean_elements() -> None:
    """Osculating and SGP4 mean elements differ by the J2 short-period terms: tens of km in
    a and a few hundredths of a degree in i for a LEO orbit. The TLE's node is in TEME of
    2014, ours in GCRS: 14 years of precession move it by about 0.2 deg."""
    from skyfield.api import EarthSatellite

    from vlbisched.core.ephemeris import timescale
    from vlbisched.core.orbit import state_to_elements

    ts = timescale()
    sat = EarthSatellite(*ISS, ts=ts)
    start = (sat.epoch.tt - 2451545.0) * DAY
    orbit = tle_orbit(TleOrbit(kind="tle", line1=ISS[0], line2=ISS[1]), start, start + DAY)
    r, v = orbit.state(np.array([start]))
    a, e, i, raan, _, _ = state_to_elements(r[:, 0], v[:, 0])
    n_rad_s = float(ISS[1][52:63]) * 2 * math.pi / 86400.0
    assert a == pytest.approx((GM_EARTH / n_rad_s**2) ** (1 / 3), abs=30 * km)
    assert math.degrees(i) == pytest.approx(float(ISS[1][8:16]), abs=0.1)
    assert math.degrees(raan) == pytest.approx(float(ISS[1][17:25]), abs=0.3)
    assert e < 0.01


def test_mean_elements_are_fitted_once_per_orbit() -> None:
    # The fit depends on the elements alone: every day of a season shares it, and another
    # orbit gets its own.
    spec = load_scenario(BHEX).spacecraft[0].orbit
    day1 = Horizon(datetime(2025, 1, 1, tzinfo=UTC), 86400.0)
    day2 = Horizon(datetime(2025, 3, 1, tzinfo=UTC), 86400.0)
    assert make_orbit(spec, day1) is make_orbit(spec, day2)
    other = spec.model_copy(update={"semi_major_axis_km": spec.semi_major_axis_km + 1.0})
    assert make_orbit(other, day1).a_km != make_orbit(spec, day1).a_km
