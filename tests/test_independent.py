"""The independent checks against the planner's windows, astropy and Skyfield.

The planner refines each window edge to ``timeline.edge_tolerance_s`` (0.5 s). On the days
below, and on the moved sources, every edge of the two routes was measured within 0.51 s of
the other. Samples closer than ``EDGE_SLACK_S`` to an edge are left out of the comparisons,
since there the two may rightly differ.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

import vlbisched.core.constraints as planner_constraints
from vlbisched.core.ephemeris import Horizon
from vlbisched.core.intervals import IntervalSet
from vlbisched.core.orbit import make_orbit
from vlbisched.core.timeline import PLAN, Timeline, compute_timeline
from vlbisched.scenario import Scenario, load_scenario
from vlbisched.schedules import independent as ind

from .conftest import BHEX, DAY0, arcminute, arcsecond, meter, one_second

EDGE_SLACK_S = 2 * one_second
SAMPLE_S = 60 * one_second
#: the Sun near the orbit plane, so the day has eclipses (the January day has none)
ECLIPSE_DAY = datetime(2025, 12, 1, tzinfo=UTC)
#: in Sgr A*'s season the Earth's limb crosses the antenna's cone
SGRA_DAY = datetime(2025, 6, 1, tzinfo=UTC)
CRAFT = "BHEX"
SOURCE = "M87"

FloatArray = npt.NDArray[np.float64]


@pytest.fixture(scope="module")
def eclipse_day(bhex: Scenario) -> Timeline:
    return compute_timeline(bhex, bhex.source(SOURCE), ECLIPSE_DAY, 1.0)


@pytest.fixture(scope="module", params=["M87 2025-01-01", "M87 2025-12-01", "SgrA 2025-06-01"])
def day(
    request: pytest.FixtureRequest, bhex: Scenario, m87_day: Timeline, eclipse_day: Timeline
) -> Timeline:
    if request.param == "M87 2025-01-01":
        return m87_day
    if request.param == "M87 2025-12-01":
        return eclipse_day
    return compute_timeline(bhex, bhex.source("SgrA"), SGRA_DAY, 1.0)


@pytest.fixture(scope="module")
def grid(
    bhex: Scenario, day: Timeline
) -> tuple[FloatArray, ind.Sky, dict[float, dict[str, npt.NDArray[np.bool_]]]]:
    t = np.arange(0.0, day.horizon.duration_s, SAMPLE_S)
    sky = ind.sky_at(bhex, CRAFT, day.horizon.start_utc, t)
    rules = {
        r: ind.check_times(bhex, CRAFT, day.source.name, day.horizon.start_utc, t, r, sky=sky)
        for r in day.roll_states
    }
    return t, sky, rules


def away_from_edges(t: FloatArray, windows: list[IntervalSet], times: FloatArray) -> np.ndarray:
    """Samples farther than EDGE_SLACK_S from every window edge and from ``times``."""
    edges = np.concatenate([times, *[np.concatenate([w.starts, w.ends]) for w in windows]])
    if edges.size == 0:
        return np.ones(t.size, dtype=bool)
    return np.min(np.abs(t[:, None] - edges[None, :]), axis=1) > EDGE_SLACK_S


def assert_agrees(
    t: FloatArray,
    mine: np.ndarray,
    planner: IntervalSet,
    label: str,
    also_skip: FloatArray | None = None,
) -> int:
    keep = away_from_edges(t, [planner], np.array([]) if also_skip is None else also_skip)
    # Only a sliver of the day is near an edge; otherwise the comparison would say little.
    assert keep.mean() > 0.95, label
    theirs = planner.contains(t)
    bad = t[keep & (mine != theirs)]
    assert bad.size == 0, f"{label}: disagree at t = {bad[:5]} s"
    return int(np.count_nonzero(mine != mine[0]))


# --- (a) against the planner's windows ------------------------------------------------------
def test_spacecraft_rules_and_combined_window_match_planner(
    bhex: Scenario, day: Timeline, grid: tuple
) -> None:
    t, sky, rules = grid
    names = [c.name for c in day.spacecraft_constraints()]
    assert set(names) == set(ind.spacecraft_rules(bhex, CRAFT))
    changes = 0
    for roll in day.roll_states:
        for name in [*names, "panel_incidence", "sunlit"]:
            changes += assert_agrees(t, rules[roll][name], day.window(name, roll), f"{name}@{roll}")
        combined = ind.holds_all(
            bhex, CRAFT, day.source.name, day.horizon.start_utc, t, roll, sky=sky
        )
        changes += assert_agrees(t, combined, day.combined(roll), f"combined@{roll}")
    assert changes > 0  # some rule opens or closes in the day


def test_each_downlink_matches_planner(bhex: Scenario, day: Timeline, grid: tuple) -> None:
    t, _, rules = grid
    for roll in day.roll_states:
        for st in bhex.optical_stations:
            name = f"downlink:{st.name}"
            assert_agrees(t, rules[roll][name], day.window(name, roll), f"{name}@{roll}")


def test_each_radio_telescope_matches_planner(bhex: Scenario, day: Timeline, grid: tuple) -> None:
    t, _, rules = grid
    for tel in bhex.radio_telescopes:
        name = f"ground:{tel.name}"
        first, second = day.roll_states[:2]
        assert_agrees(t, rules[first][name], day.window(name), name)
        # A telescope's view of the source does not depend on the spacecraft's roll.
        np.testing.assert_array_equal(rules[first][name], rules[second][name])


def test_roll_plan_as_flown_matches_planner(bhex: Scenario, day: Timeline, grid: tuple) -> None:
    t, sky, _ = grid
    roll = day.roll_plan.roll_at(t)  # one roll per epoch, as a schedule gives it
    assert np.unique(roll).size > 1
    rules = ind.check_times(bhex, CRAFT, day.source.name, day.horizon.start_utc, t, roll, sky=sky)
    switches = day.roll_plan.switch_times_s
    for c in day.constraints:
        if c.roll_dependent:
            assert_agrees(t, rules[c.name], day.window(c.name, PLAN), c.name, also_skip=switches)


def assert_every_edge_close_by(scenario: Scenario, tl: Timeline) -> int:
    """Each planner window edge has an independent edge of that rule within EDGE_SLACK_S."""
    step = 0.05 * one_second
    offsets = np.arange(-EDGE_SLACK_S, EDGE_SLACK_S + step, step)
    edges = []
    for (name, key), w in tl.windows.items():
        if key == PLAN:
            continue
        for e in np.concatenate([w.starts, w.ends]):
            if 0.0 < e < tl.horizon.duration_s:
                edges.append((name, tl.roll_states[0] if key is None else float(key), float(e)))
    t = np.concatenate([e + offsets for *_, e in edges])
    start = tl.horizon.start_utc
    sky = ind.sky_at(scenario, CRAFT, start, t)
    src = tl.source.name
    rules = {r: ind.check_times(scenario, CRAFT, src, start, t, r, sky=sky) for r in tl.roll_states}
    for i, (name, roll, e) in enumerate(edges):
        seg = rules[roll][name][i * offsets.size : (i + 1) * offsets.size]
        assert seg[0] != seg[-1], f"{name}@{roll}: no independent edge within the slack of {e} s"
    return len(edges)


def test_every_planner_edge_has_an_independent_edge_close_by(bhex: Scenario, day: Timeline) -> None:
    assert assert_every_edge_close_by(bhex, day) > 20


def sky_place(v: FloatArray) -> tuple[float, float]:
    u = v[:, 0] / np.linalg.norm(v[:, 0])
    return float(np.degrees(np.arctan2(u[1], u[0])) % 360.0), float(np.degrees(np.arcsin(u[2])))


def synthetic_source(bhex: Scenario, case: str) -> list[str]:
    """Overrides that move M87 to where one exclusion opens or closes during the day."""
    if case.startswith("orbit plane"):
        ra, dec = 247.7, 10.0  # the orbit's RAAN: the Earth passes in front twice an orbit
    else:
        sky = ind.sky_at(bhex, CRAFT, DAY0, [12 * 3600.0])
        if case == "at the Moon":
            ra, dec = sky_place(sky.moon_km - sky.craft_km)
        else:  # 90 deg ahead of the Sun on the ecliptic: the Sun cone closes near noon
            sun = sky.sun_km / np.linalg.norm(sky.sun_km)
            eps = np.radians(23.44)
            ecliptic_pole = np.array([[0.0], [-np.sin(eps)], [np.cos(eps)]])
            ra, dec = sky_place(np.cross(ecliptic_pole, sun, axis=0))
    out = [f"sources.M87.ra_deg={ra}", f"sources.M87.dec_deg={dec}"]
    if case == "orbit plane, no atmosphere":
        out.append("mission.earth.atmosphere_margin_km=0.0")
    return out


SYNTHETIC = {
    "at the Moon": "antenna_moon",
    "ahead of the Sun": "antenna_sun",
    "orbit plane": "occultation",
    "orbit plane, no atmosphere": "occultation",
}


@pytest.mark.parametrize("case", list(SYNTHETIC))
def test_exclusions_that_never_change_for_m87_match_on_a_moved_source(
    bhex: Scenario, m87_day: Timeline, case: str
) -> None:
    scenario = load_scenario(BHEX, synthetic_source(bhex, case))
    tl = compute_timeline(scenario, scenario.source(SOURCE), DAY0, 1.0)
    rule = SYNTHETIC[case]
    assert len(tl.window(rule)) > 0 and tl.window(rule) != IntervalSet.span(0.0, 86400.0)
    assert m87_day.window(rule) == IntervalSet.span(0.0, 86400.0)  # why the source is moved
    assert_every_edge_close_by(scenario, tl)
    t = np.arange(0.0, 86400.0, SAMPLE_S)
    mine = ind.check_times(scenario, CRAFT, SOURCE, DAY0, t, 0.0)
    assert_agrees(t, mine[rule], tl.window(rule), f"{rule} ({case})")
    if case == "orbit plane, no atmosphere":
        with_margin = load_scenario(BHEX, synthetic_source(bhex, "orbit plane"))
        other = ind.check_times(with_margin, CRAFT, SOURCE, DAY0, t, 0.0)
        assert np.count_nonzero(other[rule]) < np.count_nonzero(mine[rule])


def test_a_day_at_one_second_has_the_planner_edges(bhex: Scenario, m87_day: Timeline) -> None:
    t = np.arange(0.0, 86400.0, 1.0)
    sky = ind.sky_at(bhex, CRAFT, DAY0, t)
    rules = {r: ind.check_times(bhex, CRAFT, SOURCE, DAY0, t, r, sky=sky) for r in (0.0, 180.0)}
    for (name, key), w in m87_day.windows.items():
        if key == PLAN:
            continue
        mine = rules[0.0 if key is None else float(key)][name]
        opened_or_closed = t[1:][mine[1:] != mine[:-1]]
        theirs = np.concatenate([w.starts, w.ends])
        theirs = theirs[(theirs > 0) & (theirs < 86400.0)]
        assert opened_or_closed.size == theirs.size, (name, key)
        if theirs.size:
            gap = np.min(np.abs(opened_or_closed[:, None] - theirs[None, :]), axis=1)
            assert gap.max() <= EDGE_SLACK_S, (name, key, gap.max())


# --- (b) Sun, Moon and stations against astropy ---------------------------------------------
#: epochs where skyfield-data's polar motion is measured, not predicted (it ends 2025-08)
EPOCHS_S = np.array([0.0, 3 * 3600 + 17.5, 40000.0, 45.3 * 86400, 170.7 * 86400])


def separation_deg(a: FloatArray, b: FloatArray) -> FloatArray:
    a = a / np.linalg.norm(a, axis=0)
    b = b / np.linalg.norm(b, axis=0)
    sin = np.linalg.norm(np.cross(a, b, axis=0), axis=0)
    return np.degrees(np.arctan2(sin, np.sum(a * b, axis=0)))


@pytest.fixture
def astropy_offline() -> Iterator[object]:
    from astropy.utils import iers

    with iers.conf.set_temp("auto_download", False), iers.conf.set_temp("auto_max_age", None):
        yield iers


def astropy_times(t: FloatArray) -> object:
    import astropy.units as u
    from astropy.time import Time

    return Time(DAY0).tt + t * u.s  # TT seconds since the start, as the module takes them


def test_sun_and_moon_against_astropy(bhex: Scenario, astropy_offline: object) -> None:
    import astropy.units as u
    from astropy.coordinates import get_body

    sky = ind.sky_at(bhex, CRAFT, DAY0, EPOCHS_S)
    at = astropy_times(EPOCHS_S)
    sun = get_body("sun", at).cartesian.xyz.to(u.km).value
    moon = get_body("moon", at).cartesian.xyz.to(u.km).value
    # astropy's places are apparent; the module's are geometric (about 20 arcsec apart).
    assert separation_deg(sky.sun_km, sun).max() < 1 * arcminute
    assert separation_deg(sky.moon_km, moon).max() < 1 * arcminute
    # The apparent Sun of a geocentric observer at rest is astropy's to the arcsecond.
    zero = np.zeros((3, EPOCHS_S.size))
    apparent = ind.apparent_sun_unit(DAY0, EPOCHS_S, zero, zero)
    assert separation_deg(apparent, sun).max() < 1 * arcsecond


def test_stations_against_astropy(bhex: Scenario, astropy_offline: object) -> None:
    import astropy.units as u
    from astropy.coordinates import EarthLocation

    sky = ind.sky_at(bhex, CRAFT, DAY0, EPOCHS_S)
    at = astropy_times(EPOCHS_S)
    for group, mine in ((bhex.radio_telescopes, sky.radio), (bhex.optical_stations, sky.optical)):
        for st in group:
            loc = EarthLocation.from_geodetic(
                st.longitude_deg * u.deg, st.latitude_deg * u.deg, st.height_m * u.m
            )
            ref = loc.get_gcrs(at).cartesian.xyz.to(u.km).value
            err_km = np.linalg.norm(mine[st.name].position_km - ref, axis=0)
            assert err_km.max() < 1 * meter, (st.name, err_km.max() / meter)


# --- (c) the apparent Sun against Skyfield --------------------------------------------------
def test_apparent_sun_against_skyfield(bhex: Scenario) -> None:
    from skyfield.constants import AU_KM, DAY_S
    from skyfield.vectorlib import VectorFunction

    t = np.linspace(0.0, 3 * 86400.0, 13)
    sky = ind.sky_at(bhex, CRAFT, DAY0, t)
    sf_t = ind.skyfield_times(DAY0, t)
    eph = ind._ephemeris()

    # Skyfield's geocentric apparent place plus the spacecraft's own velocity term.
    geo = eph["earth"].at(sf_t).observe(eph["sun"]).apparent().position.km
    u = geo / np.linalg.norm(geo, axis=0)
    beta = sky.craft_km_s / 299792.458
    moving = u + beta - np.sum(u * beta, axis=0) * u
    at_geocentre = ind.apparent_sun_unit(DAY0, t, np.zeros_like(sky.craft_km), sky.craft_km_s)
    assert separation_deg(at_geocentre, moving).max() < 1 * arcsecond
    # The spacecraft's velocity term is big enough for the test to tell it is there.
    assert separation_deg(u, moving).max() > 2 * arcsecond

    # Skyfield observing from the spacecraft itself (parallax of about 27 arcsec included).
    class Craft(VectorFunction):
        center = 399
        target = -1

        def _at(self, _t: object) -> tuple[FloatArray, FloatArray, FloatArray, None]:
            r = sky.craft_km / AU_KM
            return r, sky.craft_km_s / AU_KM * DAY_S, r, None

    seen = (eph["earth"] + Craft()).at(sf_t).observe(eph["sun"]).apparent().position.km
    apparent = ind.apparent_sun_unit(DAY0, t, sky.craft_km, sky.craft_km_s)
    assert separation_deg(apparent, seen).max() < 1 * arcsecond
    assert separation_deg(apparent, at_geocentre).max() > 10 * arcsecond


# --- (d) the sky against Skyfield's own objects, one per body and station --------------------
#: stations: turning every station by one rotation an epoch was measured within 3e-9 m of
#: Skyfield's ``wgs84.latlon(...).at(t)``; polar motion moves them by metres, IAU 2000A
#: nutation instead of 2000B by up to 2.5 cm
STATION_TOLERANCE_KM = 1e-3 * meter
#: the Sun and Moon from the ephemeris's segments: within 0.03 mm of ``eph[...] - eph[...]``
BODY_TOLERANCE_KM = 1e-3 * meter
#: the zeniths and the apparent Sun: measured within 1e-15 rad
DIRECTION_TOLERANCE_RAD = 1e-12
#: epochs over five months where polar motion is measured, a run of them a few seconds apart
SKY_EPOCHS_S = np.concatenate(
    [np.linspace(-1800.0, 170.7 * 86400, 250), 40000.0 + 1.37 * np.arange(50)]
)


def angle_rad(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.radians(separation_deg(a, b))


def skyfield_tt(t_s: FloatArray, polar_motion: bool = True) -> Any:
    """A Skyfield Time of TT seconds since DAY0, made here: IAU 2000B nutation, polar motion
    from skyfield-data's finals2000A.all unless ``polar_motion`` is False."""
    from importlib import resources

    from skyfield.api import load
    from skyfield.data import iers
    from skyfield.nutationlib import iau2000b_radians

    ts = load.timescale(builtin=True)
    if polar_motion:
        with (resources.files("skyfield_data") / "data" / "finals2000A.all").open("rb") as f:
            iers.install_polar_motion_table(ts, iers.parse_x_y_dut1_from_finals_all(f))
    t0 = ts.from_datetime(DAY0)
    t = ts.tt_jd(t0.whole, t0.tt_fraction + t_s / 86400.0)
    t._nutation_angles_radians = iau2000b_radians(t)
    return t


def apparent_sun_the_old_way(
    t_s: FloatArray, craft_km: FloatArray, craft_km_s: FloatArray
) -> FloatArray:
    """Light time from ``eph['sun']`` at a new Time each iteration, then the same aberration
    formula as the module's (which Skyfield's observe().apparent() matches to 1 arcsec)."""
    eph = ind._ephemeris()
    earth = eph["earth"].at(skyfield_tt(t_s))
    obs = earth.position.km + craft_km
    tau = np.zeros_like(t_s)
    for _ in range(3):
        rel = eph["sun"].at(skyfield_tt(t_s - tau)).position.km - obs
        tau = np.linalg.norm(rel, axis=0) / 299792.458
    u = rel / np.linalg.norm(rel, axis=0)
    beta = (earth.velocity.km_per_s + craft_km_s) / 299792.458
    ub = np.sum(u * beta, axis=0)
    gamma = 1.0 / np.sqrt(1.0 - np.sum(beta * beta, axis=0))
    seen: FloatArray = (u / gamma + beta + (gamma / (1.0 + gamma)) * ub * beta) / (1.0 + ub)
    return seen / np.linalg.norm(seen, axis=0)


@pytest.mark.parametrize("block", [ind.BLOCK_EPOCHS, 64])
def test_sky_matches_skyfield_bodies_and_stations_epoch_by_epoch(
    bhex: Scenario, monkeypatch: pytest.MonkeyPatch, block: int
) -> None:
    from skyfield.api import wgs84

    monkeypatch.setattr(ind, "BLOCK_EPOCHS", block)  # 64: blocks end inside the run
    t_s = SKY_EPOCHS_S
    sky = ind.sky_at(bhex, CRAFT, DAY0, t_s)
    t = skyfield_tt(t_s)
    eph = ind._ephemeris()
    for body, mine in (("sun", sky.sun_km), ("moon", sky.moon_km)):
        ref = (eph[body] - eph["earth"]).at(t).position.km
        err = np.linalg.norm(mine - ref, axis=0).max()
        assert err < BODY_TOLERANCE_KM, (body, err / meter)

    bare = skyfield_tt(t_s, polar_motion=False)  # stations move by metres without it
    for group, skies in ((bhex.radio_telescopes, sky.radio), (bhex.optical_stations, sky.optical)):
        for st in group:
            place = wgs84.latlon(st.latitude_deg, st.longitude_deg, elevation_m=st.height_m)
            mine = skies[st.name]
            err = np.linalg.norm(mine.position_km - place.at(t).position.km, axis=0).max()
            assert err < STATION_TOLERANCE_KM, (st.name, err / meter)
            assert angle_rad(mine.up, place.rotation_at(t)[2]).max() < DIRECTION_TOLERANCE_RAD
            wobble = np.linalg.norm(mine.position_km - place.at(bare).position.km, axis=0)
            assert wobble.min() > 1000 * STATION_TOLERANCE_KM, st.name

    assert bhex.timeline.sun == "apparent"
    seen = apparent_sun_the_old_way(t_s, sky.craft_km, sky.craft_km_s)
    assert angle_rad(sky.sun_seen_km, seen).max() < DIRECTION_TOLERANCE_RAD
    geometric = np.linalg.norm(sky.sun_km - sky.craft_km, axis=0)
    np.testing.assert_allclose(np.linalg.norm(sky.sun_seen_km, axis=0), geometric, rtol=1e-14)
    zero = np.zeros_like(sky.craft_km)
    at_rest = ind.apparent_sun_unit(DAY0, t_s, zero, zero)
    assert angle_rad(at_rest, apparent_sun_the_old_way(t_s, zero, zero)).max() < (
        DIRECTION_TOLERANCE_RAD
    )
    # Light time and aberration are each far above the bound (some 20 arcsec).
    assert angle_rad(seen, sky.sun_km - sky.craft_km).min() > 1e6 * DIRECTION_TOLERANCE_RAD


# --- (e) no shared margin code ---------------------------------------------------------------
def test_a_planner_margin_flip_moves_the_planner_not_the_check(
    bhex: Scenario, m87_day: Timeline, monkeypatch: pytest.MonkeyPatch
) -> None:
    t = np.arange(0.0, 86400.0, SAMPLE_S)
    before = ind.check_times(bhex, CRAFT, SOURCE, DAY0, t, 0.0)
    sun_cone = bhex.craft(CRAFT).antenna.sun
    margin = planner_constraints.cone_margin

    def flipped(direction: FloatArray, body: object, cone: object) -> FloatArray:
        m = margin(direction, body, cone)  # type: ignore[arg-type]
        return -m if cone is sun_cone else m

    monkeypatch.setattr(planner_constraints, "cone_margin", flipped)
    broken = compute_timeline(bhex, bhex.source(SOURCE), DAY0, 1.0)
    after = ind.check_times(bhex, CRAFT, SOURCE, DAY0, t, 0.0)

    assert broken.window("antenna_sun") != m87_day.window("antenna_sun")
    assert broken.window("antenna_earth") == m87_day.window("antenna_earth")
    assert before.keys() == after.keys()
    for name in before:
        np.testing.assert_array_equal(before[name], after[name], err_msg=name)
    # So a validator built on these checks catches the planner's error.
    assert np.any(after["antenna_sun"] != broken.window("antenna_sun").contains(t))


def _assert_imports(module: Any, allowed: dict[str, set[str] | None]) -> None:
    """Every vlbisched import of ``module`` is of an allowed module (and names, where given)."""
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("vlbisched") for a in node.names)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("vlbisched"):
            assert node.module in allowed, node.module
            names = allowed[node.module]
            assert names is None or {a.name for a in node.names} <= names, node.module


def test_the_module_imports_no_planner_geometry_or_margins() -> None:
    _assert_imports(
        ind,
        {
            "vlbisched.scenario": None,  # the input: any name
            "vlbisched.core.orbit": {"make_orbit"},
            "vlbisched.core.ephemeris": {"Horizon"},  # to hand the orbit model its span
        },
    )


def test_the_validator_imports_no_planner_geometry_or_power() -> None:
    """The battery and every rule come from this module's sky, not the planner's."""
    from vlbisched.schedules import validate

    _assert_imports(
        validate,
        {
            "vlbisched.core.intervals": None,  # interval algebra: no physics
            "vlbisched.errors": None,
            "vlbisched.schedules.files": None,
            "vlbisched.schedules.independent": None,
            "vlbisched.schedules.schedule": None,  # the schedule read, not how it was planned
        },
    )


# --- attitude --------------------------------------------------------------------------------
def test_triad_maps_the_pair_exactly() -> None:
    b1, b2 = np.array([0.0, 0.0, 1.0]), np.array([0.6, 0.8, 0.0])
    r1 = np.array([[0.3, -0.2], [0.5, 0.9], [0.81, 0.1]])
    r1 /= np.linalg.norm(r1, axis=0)
    other = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
    r2 = other - np.sum(other * r1, axis=0) * r1  # perpendicular to r1
    r2 /= np.linalg.norm(r2, axis=0)
    a = ind.triad(b1, b2, r1, r2)
    for k in range(2):
        np.testing.assert_allclose(a[k] @ a[k].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(a[k]) == pytest.approx(1.0)
        np.testing.assert_allclose(a[k] @ r1[:, k], b1, atol=1e-12)
        np.testing.assert_allclose(a[k] @ r2[:, k], b2, atol=1e-12)


def test_roll_is_right_handed_from_north() -> None:
    src = ind._source_unit(187.70593, 12.391123)
    north = np.array([0.0, 0.0, 1.0]) - src[2] * src
    north /= np.linalg.norm(north)
    a = ind.attitude(187.70593, 12.391123, [0.0, 90.0], (1.0, 0.0, 0.0))
    x = np.einsum("nji,j->in", a, [1.0, 0.0, 0.0])
    z = np.einsum("nji,j->in", a, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(z.T, [src, src], atol=1e-12)
    np.testing.assert_allclose(x[:, 0], north, atol=1e-12)
    np.testing.assert_allclose(x[:, 1], np.cross(src, north), atol=1e-12)
    with pytest.raises(ValueError, match="celestial pole"):
        ind.attitude(10.0, 90.0, 0.0)


def test_roll_axis_defaults_to_the_scenario_and_is_a_parameter(bhex: Scenario) -> None:
    t = np.arange(0.0, 86400.0, SAMPLE_S)
    sky = ind.sky_at(bhex, CRAFT, DAY0, t)
    assert bhex.craft(CRAFT).attitude.reference_axis == (0.0, 1.0, 0.0)

    def rules(roll: float, axis: tuple[float, float, float] | None) -> dict[str, np.ndarray]:
        return ind.check_times(bhex, CRAFT, SOURCE, DAY0, t, roll, roll_axis=axis, sky=sky)

    default, plus_x = rules(0.0, None), rules(0.0, (1.0, 0.0, 0.0))
    plus_y, plus_y_turned = rules(0.0, (0.0, 1.0, 0.0)), rules(90.0, (0.0, 1.0, 0.0))
    # +Y on the reference at roll r + 90 is +X on it at roll r: the same attitude.
    for name in default:
        np.testing.assert_array_equal(default[name], plus_y[name], err_msg=name)
        np.testing.assert_array_equal(plus_x[name], plus_y_turned[name], err_msg=name)
    assert any(np.any(default[n] != plus_x[n]) for n in default)


# --- power -----------------------------------------------------------------------------------
def test_sunlit_fraction_on_an_eclipse_day(bhex: Scenario, eclipse_day: Timeline) -> None:
    t = np.arange(0.0, 86400.0, 10.0)
    sky = ind.sky_at(bhex, CRAFT, ECLIPSE_DAY, t)
    rules = ind.check_times(bhex, CRAFT, SOURCE, ECLIPSE_DAY, t, 0.0, sky=sky)
    fraction = ind.sunlit_fraction(sky, bhex.mission.earth.radius_km)
    assert np.all((fraction >= 0.0) & (fraction <= 1.0))
    np.testing.assert_array_equal(fraction == 1.0, rules["sunlit"])
    assert fraction.min() == 0.0  # the umbra is reached
    assert np.any((fraction > 0.0) & (fraction < 1.0))  # through a penumbra
    shadow = ~eclipse_day.window("sunlit").contains(t)
    assert 0 < np.count_nonzero(shadow) and fraction[shadow].max() < 1.0


ARRAY_TOLERANCE_W = 0.05  # measured 2e-8 W: both see the same Sun to well under an arcsecond
PENUMBRA_TOLERANCE_W = 1.0  # measured 1e-5 W; the shadow's edge moves fastest there


def test_array_power_agrees_with_the_planners_model(bhex: Scenario) -> None:
    """Two routes to the array's output: the validator's (Skyfield at each epoch, its own
    attitude) and the planner's (interpolated geometry), pointed at the source on the first
    day of the year (the array lit) and facing the Sun over the eclipse day."""
    from vlbisched.core.geometry import Geometry
    from vlbisched.core.power import generation_w, sun_generation_w

    craft = bhex.craft(CRAFT)
    t = np.arange(0.0, 86400.0, 10.0)
    for day in (DAY0, ECLIPSE_DAY):
        sky = ind.sky_at(bhex, CRAFT, day, t)
        snap = Geometry(bhex, bhex.source(SOURCE), Horizon(day, 86400.0), craft).at(t)
        lit = ind.sunlit_fraction(sky, bhex.mission.earth.radius_km)
        penumbra = (lit > 0.0) & (lit < 1.0)
        pairs = [
            (
                ind.array_power_w(bhex, CRAFT, SOURCE, sky, r),
                generation_w(snap, r, craft.solar_panel),
            )
            for r in craft.attitude.roll_states_deg
        ]
        facing = ind.array_power_w(bhex, CRAFT, None, sky)
        pairs.append((facing, sun_generation_w(snap, craft.solar_panel)))
        assert facing.max() > 100.0
        if day == DAY0:
            assert max(mine.max() for mine, _ in pairs[:-1]) > 100.0  # pointed, and lit
        else:
            assert penumbra.any() and facing.min() == 0.0  # through the shadow
        for mine, planner in pairs:
            diff = np.abs(mine - planner)
            assert diff[~penumbra].max() < ARRAY_TOLERANCE_W
            assert not penumbra.any() or diff[penumbra].max() < PENUMBRA_TOLERANCE_W


# --- inputs and offline ----------------------------------------------------------------------
def test_a_sky_for_other_epochs_is_refused(bhex: Scenario) -> None:
    sky = ind.sky_at(bhex, CRAFT, DAY0, [0.0, 60.0])
    with pytest.raises(ValueError, match="other epochs"):
        ind.check_times(bhex, CRAFT, SOURCE, DAY0, [0.0, 120.0], 0.0, sky=sky)
    with pytest.raises(ValueError, match="1-D"):
        ind.sky_at(bhex, CRAFT, DAY0, np.zeros((2, 2)))


def test_time_is_tt_seconds_since_the_start_as_in_horizon(bhex: Scenario) -> None:
    t = np.array([0.0, 1234.5, 80000.0])
    sky = ind.sky_at(bhex, CRAFT, DAY0, t)
    horizon = Horizon(DAY0, 86400.0)
    r, _ = make_orbit(bhex.craft(CRAFT).orbit, horizon).state(horizon.start_j2000_s + t)
    assert np.abs(sky.craft_km - r).max() < 1 * meter
    # t = 0 is start_utc, read on TT (TT - UTC = 69.184 s in 2025; JD 2460676.5 is its 0h).
    sf = ind.skyfield_times(DAY0, [0.0, 86400.0])
    assert (sf.tt[0] - 2460676.5) * 86400.0 == pytest.approx(69.184, abs=1e-4)
    assert (sf.tt[1] - sf.tt[0]) * 86400.0 == pytest.approx(86400.0, abs=1e-4)
