"""Power: energy balance by hand, the Earth's shadow, and plans the battery can carry."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vlbisched.cli import main
from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.geometry import Geometry
from vlbisched.core.power import generation_w, incidence_deg, integrate_soc, lit_fraction
from vlbisched.scenario import Battery, SolarPanel
from vlbisched.schedules.schedule import load_schedule
from vlbisched.schedules.validate import validate

from .conftest import BHEX, DAY0, SHORT_LIMIT_S, one_second
from .test_windows import _custom

Wh = 1.0


def battery(**kw: float) -> Battery:
    base = dict(
        capacity_wh=1000.0,
        initial_soc=0.5,
        min_soc=0.1,
        charge_efficiency=0.9,
        discharge_efficiency=0.8,
        max_charge_w=400.0,
    )
    base.update(kw)
    return Battery(**base)  # type: ignore[arg-type]


def test_energy_balance_by_hand() -> None:
    b = battery()
    # 2 h at 500 W generated, 300 W used: +200 W x 2 h x 0.9 = +360 Wh.
    soc = integrate_soc(np.full(120, 500.0), np.full(120, 300.0), 60.0, b)
    assert soc[-1] == pytest.approx(500 + 360, abs=1e-9 * Wh)
    # 1 h at 100 W generated, 400 W used: -300 W x 1 h / 0.8 = -375 Wh.
    soc = integrate_soc(np.full(60, 100.0), np.full(60, 400.0), 60.0, b)
    assert soc[-1] == pytest.approx(500 - 375, abs=1e-9 * Wh)
    # Charging is capped at 400 W: 1 h of +900 W surplus stores 400 x 0.9 = 360 Wh.
    soc = integrate_soc(np.full(60, 1000.0), np.full(60, 100.0), 60.0, b)
    assert soc[-1] == pytest.approx(860, abs=1e-9 * Wh)
    # A full battery spills: 3 h of surplus end at the capacity, and the next drain counts
    # from there.
    gen = np.r_[np.full(180, 1000.0), np.full(60, 0.0)]
    soc = integrate_soc(gen, np.full(240, 200.0), 60.0, b)
    assert soc[180] == pytest.approx(1000.0)
    assert soc[-1] == pytest.approx(1000.0 - 200 / 0.8, abs=1e-9 * Wh)


def test_lit_fraction_of_two_discs() -> None:
    sun, earth = 0.2666, 14.0
    assert lit_fraction(sun, earth, earth + sun + 0.01) == 1.0
    assert lit_fraction(sun, earth, earth - sun - 0.01) == 0.0
    half = float(lit_fraction(sun, earth, earth))  # Sun's centre on the Earth's limb
    assert half == pytest.approx(0.5, abs=0.01)
    seps = np.linspace(earth - sun, earth + sun, 50)
    assert np.all(np.diff(lit_fraction(sun, earth, seps)) >= 0)


def test_eclipse_and_penumbra_durations(bhex) -> None:  # type: ignore[no-untyped-def]
    horizon = Horizon(DAY0, 86400.0)
    system = SolarSystem(horizon)
    sun = system.sun_km(np.array([43200.0]))[:, 0]
    ra = math.degrees(math.atan2(sun[1], sun[0])) % 360
    sc = _custom(bhex, {"spacecraft.0.orbit.eccentricity": 0.0, "spacecraft.0.orbit.raan_deg": ra})
    geo = Geometry(sc, sc.sources[0], horizon, solar_system=system)
    t = np.arange(0.0, 86400.0, 1.0)
    snap = geo.at(t)
    from vlbisched.core.vectors import angle_deg

    lit = lit_fraction(
        snap.sun.radius_deg,
        snap.earth.radius_deg,
        angle_deg(snap.sun.direction, snap.earth.direction),
    )
    r = float(np.linalg.norm(snap.r_sc[:, 0]))
    cylinder = geo.orbit.period_s * math.asin(sc.mission.earth.radius_km / r) / math.pi
    eclipses = int(86400 // geo.orbit.period_s)
    shadowed = (lit < 1).sum() / eclipses
    umbra = (lit == 0).sum() / eclipses
    assert umbra < cylinder < shadowed
    assert abs(0.5 * (umbra + shadowed) - cylinder) < 10 * one_second
    # The Sun's 0.53 deg crossed at the orbit's angular rate, stretched by the geometry.
    assert 60 < (shadowed - umbra) / 2 < 240
    # No power in the umbra, full power in sunlight.
    gen = generation_w(snap, 0.0, sc.spacecraft[0].solar_panel)
    assert gen[lit == 0].max() == 0.0 and gen[lit == 1].min() > 0


def test_steerable_panel_faces_the_sun(bhex) -> None:  # type: ignore[no-untyped-def]
    horizon = Horizon(DAY0, 3600.0)
    geo = Geometry(bhex, bhex.source("M87"), horizon)
    snap = geo.at(np.array([0.0]))
    fixed = SolarPanel(normal=(0.0, 0.0, -1.0))
    sun_body = snap.pointing(0.0).matrix()[0] @ snap.sun.direction[:, 0]
    # An axis perpendicular to both the Sun and the normal lets the panel face it exactly.
    axis = np.cross(sun_body, [0.0, 0.0, -1.0])
    steer = SolarPanel(normal=(0.0, 0.0, -1.0), steerable_axis=tuple(axis))
    assert float(incidence_deg(snap, 0.0, steer)[0]) == pytest.approx(0.0, abs=1e-6)
    assert float(incidence_deg(snap, 0.0, fixed)[0]) > 60.0


def test_a_tilted_steerable_panel_reaches_the_sun_only_as_its_cone_allows(bhex) -> None:  # type: ignore[no-untyped-def]
    # A normal 37 deg from its axis sweeps a cone about it: the best incidence, found here by
    # turning the normal about the axis in 0.01 deg steps, is the Sun's angle from that cone.
    snap = Geometry(bhex, bhex.source("M87"), Horizon(DAY0, 3600.0)).at(np.array([0.0]))
    sun_body = snap.pointing(0.0).matrix()[0] @ snap.sun.direction[:, 0]
    axis = np.array([0.6, 0.0, 0.8])
    normal = (0.0, 0.0, -1.0)
    panel = SolarPanel(normal=normal, steerable_axis=tuple(axis))
    k = np.radians(np.arange(0.0, 360.0, 0.01))
    n = np.asarray(normal)
    # Rodrigues: the normal turned by each angle about the (unit) axis.
    turned = (
        n[None, :] * np.cos(k)[:, None]
        + np.cross(axis, n)[None, :] * np.sin(k)[:, None]
        + axis[None, :] * (axis @ n) * (1 - np.cos(k))[:, None]
    )
    best = np.degrees(np.arccos(np.clip(turned @ sun_body, -1, 1))).min()
    assert float(incidence_deg(snap, 0.0, panel)[0]) == pytest.approx(best, abs=0.01)


def test_power_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["power", str(BHEX), "--source", "M87", "--start", "2025-01-01", "--days", "3"]) == 0
    )
    out = capsys.readouterr().out
    assert "incidence_min_deg" in out and "eclipse_min" in out and "array_h" in out
    assert out.count("2025-01-0") == 3


def test_power_command_of_several_sources(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # A table of each source, as if pointed at it all day; one source keeps its own columns.
    args = ["power", str(BHEX), "--start", "2025-01-01", "--days", "2"]
    assert main([*args, "--source", "M87", "--out", str(tmp_path / "one")]) == 0
    one = pd.read_csv(tmp_path / "one" / "power.csv")
    assert "source" not in one.columns
    capsys.readouterr()
    assert main([*args, "--sources", "M87,3C279", "--out", str(tmp_path / "two")]) == 0
    out = capsys.readouterr().out
    assert "BHEX: M87, panel" in out and "BHEX: 3C279, panel" in out
    assert out.count("2025-01-0") == 4
    two = pd.read_csv(tmp_path / "two" / "power.csv")
    assert list(two.columns) == ["spacecraft", "source", *one.columns[1:]]
    assert list(two.source) == ["M87", "M87", "3C279", "3C279"]
    m87 = two[two.source == "M87"].drop(columns="source").reset_index(drop=True)
    pd.testing.assert_frame_equal(m87, one)


@pytest.fixture(scope="module")
def small_battery(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("small")
    code = main(
        [
            "plan",
            str(BHEX),
            "--source",
            "M87",
            "--date",
            "2025-01-01",
            "--out",
            str(out),
            "--time-limit",
            str(SHORT_LIMIT_S),
            "--plot",
            "--set",
            "spacecraft.0.power.battery.capacity_wh=600",
        ]
    )
    assert code == 0
    return out


def test_a_filling_plan_prices_the_battery_in_its_own_pixels(tmp_path: Path) -> None:
    """Planned for the filled (u,v) area, the battery's cost is also given in that
    objective's weighted pixels: the unlimited battery's plan, planned for pixels too, less
    the plan's own objective."""
    out = tmp_path / "filling"
    args = ["plan", str(BHEX), "--source", "M87", "--date", "2025-01-01", "--out", str(out)]
    args += [
        "--time-limit",
        str(SHORT_LIMIT_S),
        "--set",
        "spacecraft.0.power.battery.capacity_wh=600",
    ]
    assert main([*args, "--set", "planner.objective=filling"]) == 0
    data = json.loads((out / "BHEX" / "schedule.json").read_text())
    mt = data["metrics"]
    assert mt["power_limited"] is True
    assert mt["power_loss_filled_pixels"] > 0
    assert mt["power_loss_filled_pixels"] == pytest.approx(
        mt["unlimited_battery_filled_pixels"] - data["solver"]["objective"], abs=1e-3
    )


def test_a_small_battery_shortens_scans_and_reports_the_loss(small_battery: Path) -> None:
    data = json.loads((small_battery / "BHEX" / "schedule.json").read_text())
    reference = Path(BHEX).parents[1] / "schedules" / "bhex" / "M87-2025-01-01"
    ref = json.loads((reference / "BHEX" / "schedule.json").read_text())
    soc = data["state_of_charge"]
    assert soc["min_wh"] >= soc["floor_wh"] == 0.3 * 600
    assert data["metrics"]["scan_hours"] < ref["metrics"]["scan_hours"]
    assert data["metrics"]["power_limited"] is True
    assert data["metrics"]["power_loss_weighted_cells"] > 0
    assert data["solver"]["objective"] <= data["solver"]["bound"]
    scan = next(a for a in data["activities"] if a["kind"] == "scan")
    assert "soc_start_wh" in scan and "soc_end_wh" in scan
    assert (small_battery / "BHEX" / "battery.png").read_bytes()[:4] == b"\x89PNG"
    assert validate(load_schedule(small_battery)) == []


def test_validator_integrates_the_battery_itself(small_battery: Path) -> None:
    s = load_schedule(small_battery)
    craft = s.scenario.spacecraft[0]
    assert craft.power is not None
    tighter = craft.power.model_copy(
        update={
            "battery": craft.power.battery.model_copy(update={"min_soc": 0.7, "initial_soc": 0.8})
        }
    )
    scenario = s.scenario.model_copy(
        update={"spacecraft": [craft.model_copy(update={"power": tighter})]}
    )
    rules = {v.rule for v in validate(replace(s, scenario=scenario))}
    assert "power" in rules


def test_validator_battery_starts_a_free_roll_where_its_first_slew_leaves() -> None:
    """With no roll carried in and a slew as the first move, the attitude held until that
    slew is the one it leaves (``from_roll_deg``), not the one it reaches: on a panel whose
    output depends on the roll, the battery is that of the same day started at that roll."""
    from vlbisched.schedules.validate import _soc, schedule_sky

    from .conftest import REFERENCE

    s = load_schedule(REFERENCE / "BHEX" / "schedule.json")
    craft = s.scenario.spacecraft[0]
    tilted = craft.solar_panel.model_copy(update={"normal": (0.6, 0.0, -0.8)})
    scenario = s.scenario.model_copy(
        update={"spacecraft": [craft.model_copy(update={"solar_panel": tilted})]}
    )
    first = next(a for a in s.activities if a.kind == "scan")
    assert first.start_s == 0.0
    # The day less its first scan (and what ran in it): it opens idle, then slews.
    acts = [a for a in s.activities if a.end_s <= 0.0 or a.start_s >= first.end_s]
    moves = [a for a in acts if a.kind in ("scan", "slew")]
    assert moves[0].kind == "slew" and moves[0].from_roll_deg != moves[0].roll_deg
    day = replace(s, scenario=scenario, activities=acts)
    states = [(s.source, r) for r in craft.attitude.roll_states_deg]
    grid = schedule_sky(day)
    _, free = _soc(day, grid, None, states)
    _, held = _soc(day, grid, (s.source, moves[0].from_roll_deg), states)
    np.testing.assert_allclose(free, held)


def test_a_free_start_holds_the_roll_its_first_slew_leaves() -> None:
    from vlbisched.core.power import roll_at
    from vlbisched.schedules.schedule import Activity

    acts = [
        Activity("slew", 100.0, 200.0, roll_deg=0.0, from_roll_deg=180.0),
        Activity("scan", 200.0, 300.0, roll_deg=0.0),
    ]
    roll = roll_at(np.array([0.0, 99.0, 150.0, 250.0]), acts, None)
    assert roll[:2].tolist() == [180.0, 180.0] and np.isnan(roll[2]) and roll[3] == 0.0


def test_validator_battery_is_not_reused_for_another_panel_on_the_same_sky() -> None:
    """Two designs of one orbit and day share the validator's sky: the array's output
    cached for one is not the other's (a sweep over panels validates both in one process)."""
    from vlbisched.schedules.validate import _soc, schedule_sky

    from .conftest import REFERENCE

    s = load_schedule(REFERENCE / "BHEX" / "schedule.json")
    craft = s.scenario.spacecraft[0]
    small = craft.solar_panel.model_copy(update={"area_m2": craft.solar_panel.area_m2 / 4})
    other = replace(
        s,
        scenario=s.scenario.model_copy(
            update={"spacecraft": [craft.model_copy(update={"solar_panel": small})]}
        ),
    )
    states = [(s.source, r) for r in craft.attitude.roll_states_deg]
    grid = schedule_sky(s)
    assert schedule_sky(other) is grid  # the sky does not depend on the panel
    _, first = _soc(s, grid, None, states)
    _, second = _soc(other, grid, None, states)
    from vlbisched.schedules import validate as v

    v._GENERATION.clear()
    _, fresh = _soc(other, grid, None, states)
    np.testing.assert_allclose(second, fresh)
    assert fresh.min() < first.min()


def test_the_validators_battery_is_the_step_by_step_balance() -> None:
    """The validator's unrolled battery (:func:`battery_levels`) against the balance taken
    a step at a time: surpluses through the charge limit and efficiency, spilling at
    capacity; deficits through the discharge efficiency; from below, at and above capacity
    (a charge carried in may sit there). Agreement to 1e-9 Wh."""
    from vlbisched.schedules.validate import battery_levels

    bat = Battery(
        capacity_wh=2000.0, initial_soc=0.8, min_soc=0.3, max_charge_w=600.0,
        charge_efficiency=0.95, discharge_efficiency=0.9,
    )  # fmt: skip
    rng = np.random.default_rng(7)
    for level0 in (100.0, 1500.0, 2000.0, 2100.0):
        net = rng.normal(0.0, 900.0, 5000)
        net[rng.random(5000) < 0.05] = 0.0
        level, out = level0, [level0]
        for x in net.tolist():
            if x >= 0.0:
                level = min(2000.0, level + min(x, 600.0) * 0.95 * 60.0 / 3600.0)
            else:
                level += x / 0.9 * 60.0 / 3600.0
            out.append(level)
        np.testing.assert_allclose(battery_levels(net, level0, bat, 60.0), out, rtol=0, atol=1e-9)
    assert battery_levels(np.zeros(0), 1500.0, bat, 60.0).tolist() == [1500.0]
