"""Sun, Moon and Earth orientation against skyfield and astropy; interpolation error bounds."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
import pytest

from vlbisched.core.ephemeris import EphemerisRangeError, Horizon, SolarSystem, kernel
from vlbisched.core.geometry import angle_deg, geodetic_to_itrs

from .conftest import arcminute, arcsecond, meter

YEAR = Horizon(datetime(2025, 1, 1, tzinfo=UTC), 365 * 86400.0)
RNG = np.random.default_rng(7)
T_TEST = np.sort(RNG.uniform(0, YEAR.duration_s, 400))


@pytest.fixture(scope="module")
def system() -> SolarSystem:
    return SolarSystem(YEAR)


def test_interpolated_sun_and_moon_match_direct_ephemeris(system: SolarSystem) -> None:
    eph = kernel()
    t = YEAR.sf_time(T_TEST)
    sun = (eph["sun"] - eph["earth"]).at(t).position.km
    moon = (eph["moon"] - eph["earth"]).at(t).position.km
    # Hermite on hourly nodes with true velocities: the error is centimetres.
    assert np.abs(system.sun_km(T_TEST) - sun).max() < 1 * meter
    assert np.abs(system.moon_km(T_TEST) - moon).max() < 1 * meter


def test_station_rotation_matches_skyfield_itrs(system: SolarSystem) -> None:
    from skyfield.framelib import itrs

    pos, _ = geodetic_to_itrs(-23.0292, -67.7548, 5074)
    rot = itrs.rotation_at(YEAR.sf_time(T_TEST))  # GCRS -> ITRS
    reference = np.einsum("jin,j->in", rot, pos)
    ours = system.itrs_to_gcrs(pos, T_TEST)
    # Precession-nutation interpolated from hourly nodes, Earth rotation angle exact.
    assert np.linalg.norm(ours - reference, axis=0).max() < 0.1 * meter
    back = system.gcrs_to_itrs(ours, T_TEST)
    assert np.abs(back - pos[:, None]).max() < 1e-9


def test_sun_and_moon_directions_match_astropy(system: SolarSystem) -> None:
    from astropy import units as u
    from astropy.coordinates import get_body
    from astropy.time import Time
    from astropy.utils import iers

    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    t = T_TEST[::20]
    when = Time(YEAR.jd_tt(t), format="jd", scale="tt")
    for body, ours in (("sun", system.sun_km(t)), ("moon", system.moon_km(t))):
        # astropy's built-in analytic ephemerides (ERFA epv00 and moon98): an independent theory.
        ref = get_body(body, when).cartesian.xyz.to(u.km).value
        sep = angle_deg(ours / np.linalg.norm(ours, axis=0), ref / np.linalg.norm(ref, axis=0))
        # Our positions are geometric; astropy's include light time and aberration (~20").
        assert sep.max() < 1 * arcminute, (body, sep.max() * 3600)
        dist = np.abs(np.linalg.norm(ours, axis=0) - np.linalg.norm(ref, axis=0))
        # Light time moves the Sun by up to 499 s x 30 km/s = 15,000 km along the line; the
        # truncated moon98 series is good to some tens of km in distance.
        assert dist.max() < (20_000 if body == "sun" else 100), (body, dist.max())


def test_source_elevation_matches_skyfield_altaz(bhex) -> None:  # type: ignore[no-untyped-def]
    from skyfield.api import Star, wgs84

    from vlbisched.core.geometry import Geometry

    horizon = Horizon(datetime(2025, 1, 1, tzinfo=UTC), 2 * 86400.0)
    src = bhex.source("M87")
    geo = Geometry(bhex, src, horizon)
    t = np.linspace(0, horizon.duration_s, 97)
    snap = geo.at(t)
    star = Star(ra_hours=src.ra_deg / 15, dec_degrees=src.dec_deg)
    eph = kernel()
    for tel in bhex.radio_telescopes[:4]:
        topos = wgs84.latlon(tel.latitude_deg, tel.longitude_deg, elevation_m=tel.height_m)
        astrometric = (eph["earth"] + topos).at(horizon.sf_time(t)).observe(star)
        alt, _, _ = astrometric.frame_latlon(topos)
        diff = np.abs(snap.source_elevation_deg(tel.name) - alt.degrees)
        assert diff.max() < 1 * arcsecond, (tel.name, diff.max() / arcsecond)


def test_utc_labels_and_range_errors() -> None:
    h = Horizon(datetime(2025, 1, 1, tzinfo=UTC), 86400.0)
    assert h.iso(3600.0) == "2025-01-01T01:00:00Z"
    assert str(h.utc(np.array([0.25]))[0]) == "2025-01-01T00:00:00.250"
    # Across the leap second at the end of 2016, UTC labels skip it.
    h16 = Horizon(datetime(2016, 12, 31, 23, 0, tzinfo=UTC), 7200.0)
    assert h16.iso(7201.0) == "2017-01-01T01:00:00Z"
    with pytest.raises(EphemerisRangeError, match="outside the shipped JPL DE421"):
        Horizon(datetime(2060, 1, 1, tzinfo=UTC), 86400.0)
    with pytest.raises(ValueError, match="positive"):
        Horizon(datetime(2025, 1, 1, tzinfo=UTC), 0.0)


def test_planner_sun_is_skyfields_apparent_place_from_the_spacecraft(bhex) -> None:  # type: ignore[no-untyped-def]
    from skyfield.constants import AU_KM, DAY_S
    from skyfield.vectorlib import VectorFunction

    from vlbisched.core.geometry import Geometry

    start = datetime(2025, 1, 1, tzinfo=UTC)
    horizon = Horizon(start, 2 * 86400.0)
    geo = Geometry(bhex, bhex.source("M87"), horizon)
    t = np.linspace(0.0, horizon.duration_s, 9)
    snap = geo.at(t)
    r, v = snap.r_sc, snap.v_sc

    class Craft(VectorFunction):  # the spacecraft as a Skyfield observer, GCRS about Earth
        center = 399
        target = -1

        def _at(self, _t: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
            return r / AU_KM, v / AU_KM * DAY_S, r / AU_KM, None

    eph = kernel()
    seen = (eph["earth"] + Craft()).at(horizon.sf_time(t)).observe(eph["sun"]).apparent()
    ref = seen.position.km / np.linalg.norm(seen.position.km, axis=0)
    assert angle_deg(snap.sun.direction, ref).max() < 1 * arcsecond
    # Geometric and apparent differ by the aberration, so the test can tell which is used.
    flat = Geometry(
        bhex.model_copy(update={"timeline": bhex.timeline.model_copy(update={"sun": "geometric"})}),
        bhex.source("M87"),
        horizon,
    )
    assert angle_deg(flat.at(t).sun.direction, ref).min() > 15 * arcsecond


def test_a_whole_second_is_a_whole_number_of_horizon_seconds() -> None:
    # The TT day fractions put 10:15:00 at 36899.99999999999 s; a blackout from there blocked
    # the minute before it.
    h = Horizon(datetime(2025, 1, 1, tzinfo=UTC), 86400.0)
    for hour, minute in ((10, 15), (3, 7), (23, 59)):
        t = datetime(2025, 1, 1, hour, minute, tzinfo=UTC)
        assert h.seconds_since_start(t) == 3600.0 * hour + 60.0 * minute
