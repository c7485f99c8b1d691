"""THEZA: two spacecraft, space-space baselines against the analytic range."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from vlbisched.attitude import source_vector
from vlbisched.cli import main
from vlbisched.ephemeris import Horizon, SolarSystem
from vlbisched.geometry import Geometry
from vlbisched.scenario import ScenarioError, load_scenario
from vlbisched.uv import space_space_uv

from .conftest import ROOT

THEZA = ROOT / "scenarios" / "theza.toml"


def test_two_spacecraft_scenario_and_overrides_by_name() -> None:
    sc = load_scenario(THEZA)
    assert [c.name for c in sc.spacecraft] == ["THEZA-A", "THEZA-B"]
    assert sc.mission.frequency_ghz == 690.0
    assert all(c.antenna.diameter_m == 15.0 for c in sc.spacecraft)
    with pytest.raises(ScenarioError, match="several spacecraft"):
        load_scenario(THEZA, ["terminal.gimbal_deg=80"])
    tuned = load_scenario(THEZA, ["spacecraft.THEZA-B.terminal.gimbal_deg=80"])
    assert tuned.spacecraft[1].terminal.gimbal_deg == 80.0


def test_space_space_baselines_span_the_analytic_range() -> None:
    """Coplanar circular orbits: |b| runs from r_B - r_A to r_A + r_B; on the sky of M87*,
    projected lengths stay within [(r_B - r_A) sin(beta), r_A + r_B], beta the source's angle
    from the orbit plane."""
    sc = load_scenario(THEZA)
    src = sc.source("M87")
    horizon = Horizon(datetime(2025, 1, 1, tzinfo=UTC), 7 * 86400.0)
    system = SolarSystem(horizon)
    a, b = (Geometry(sc, src, horizon, c, solar_system=system) for c in sc.spacecraft)
    t = np.arange(0.0, horizon.duration_s, 60.0)
    length = np.linalg.norm(a.position_km(t) - b.position_km(t), axis=0)
    ra, rb = 39100.0, 47800.0
    # The sampling step (60 s) moves the pair by at most a few hundred km near the extremes.
    assert length.min() == pytest.approx(rb - ra, rel=0.01)
    assert length.max() == pytest.approx(ra + rb, rel=0.005)
    u, v = space_space_uv(a, b, t, sc.mission.wavelength_m)
    radius_km = np.hypot(u, v) * 1e9 * sc.mission.wavelength_m / 1e3
    raan = math.radians(227.06)
    normal = np.array([math.sin(raan), -math.cos(raan), 0.0])  # i = 90 deg
    sin_beta = abs(float(normal @ source_vector(src.ra_deg, src.dec_deg)))
    assert radius_km.min() >= (rb - ra) * sin_beta * 0.99
    assert radius_km.max() <= (ra + rb) * 1.005
    glambda = np.hypot(u, v)
    assert 10 < glambda.min() and glambda.max() < 201  # the brief's 20-200 Glambda regime


def test_one_theza_spacecraft_plans_alone(tmp_path: Path) -> None:
    code = main(
        [
            "plan",
            str(THEZA),
            "--source",
            "M87",
            "--date",
            "2025-01-01",
            "--spacecraft",
            "THEZA-B",
            "--time-limit",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert main(["validate", str(tmp_path)]) == 0


def test_joint_plan_counts_space_space_only_where_both_observe(tmp_path: Path) -> None:
    import json

    from vlbisched.schedule import load_schedule

    code = main(
        [
            "plan",
            str(THEZA),
            "--source",
            "M87",
            "--date",
            "2025-01-01",
            "--time-limit",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    joint = json.loads((tmp_path / "joint.json").read_text())
    pair = joint["pairs"]["THEZA-A-THEZA-B"]
    plans = [load_schedule(tmp_path / name) for name in ("THEZA-A", "THEZA-B")]
    for plan in plans:
        assert main(["validate", str(tmp_path / plan.spacecraft)]) == 0
    # Recount, from the two schedules alone, the minutes in which both take data.
    t = np.arange(0.0, 86400.0, 300.0) + 150.0
    links = [np.zeros(t.size, bool) for _ in plans]
    for mask, plan in zip(links, plans, strict=True):
        for a in plan.of_kind("link"):
            mask |= (t >= a.start_s) & (t < a.end_s)
    both = links[0] & links[1]
    assert pair["both_observing_minutes"] == pytest.approx(both.sum() * 5.0)
    assert pair["space_space_long_minutes"] <= pair["both_observing_minutes"]
    assert pair["space_space_cells"] >= 1
    # The validator recounts it too, and catches a joint.json that claims more.
    assert main(["validate", str(tmp_path)]) == 0
    joint["pairs"]["THEZA-A-THEZA-B"]["both_observing_minutes"] += 30
    (tmp_path / "joint.json").write_text(json.dumps(joint))
    assert main(["validate", str(tmp_path)]) == 1
