"""THEZA: two spacecraft, space-space baselines against the analytic range."""

from __future__ import annotations

import json
import math
import re
import shutil
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vlbisched.cli import main
from vlbisched.core.attitude import source_vector
from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.geometry import Geometry
from vlbisched.core.uv import space_space_uv
from vlbisched.scenario import ScenarioError, load_scenario
from vlbisched.schedules.schedule import load_schedule

from .conftest import DAY0, SHORT_LIMIT_S, THEZA, km, meter, one_second


def test_two_spacecraft_scenario_and_overrides_by_name() -> None:
    sc = load_scenario(THEZA)
    assert [c.name for c in sc.spacecraft] == ["THEZA-A", "THEZA-B"]
    assert sc.mission.frequency_ghz == 690.0
    assert all(c.antenna.diameter_m == 15.0 for c in sc.spacecraft)
    with pytest.raises(ScenarioError, match="several spacecraft"):
        load_scenario(THEZA, ["terminal.gimbal_deg=80"])
    tuned = load_scenario(THEZA, ["spacecraft.THEZA-B.terminal.gimbal_deg=80"])
    assert tuned.spacecraft[1].terminal.gimbal_deg == 80.0


def test_only_telescopes_that_reach_the_frequency_form_baselines() -> None:
    from vlbisched.core.timeline import compute_timeline
    from vlbisched.core.uv import uv_points

    sc = load_scenario(THEZA)
    assert [t.name for t in sc.array] == ["ALMA", "APEX"]  # at 690 GHz
    tl = compute_timeline(sc, sc.source("M87"), DAY0, 0.25, spacecraft=sc.spacecraft[0])
    assert uv_points(tl).telescopes == ["ALMA", "APEX"]
    assert not [c.name for c in tl.constraints if c.name in ("ground:SMA", "ground:NOEMA")]
    # At 345 GHz every one of them observes.
    low = load_scenario(THEZA, ["mission.frequency_ghz=345"])
    assert [t.name for t in low.array] == ["ALMA", "APEX", "SMA", "JCMT", "NOEMA"]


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


def test_windows_of_each_spacecraft(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["windows", str(THEZA), "--source", "M87", "--start", "2025-01-01", "--days", "0.5"]
    assert main([*args, "--json", "--out", str(tmp_path), "--plot"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [s["spacecraft"] for s in doc["spacecraft"]] == ["THEZA-A", "THEZA-B"]
    table = pd.read_csv(tmp_path / "windows.csv")
    assert set(table.spacecraft) == {"THEZA-A", "THEZA-B"}
    for name in ("THEZA-A", "THEZA-B"):
        assert (tmp_path / f"timeline-{name}.png").is_file()
        assert (tmp_path / f"uv-{name}.png").is_file()
    # The two orbits differ, so do their windows.
    a, b = (table[table.spacecraft == n] for n in ("THEZA-A", "THEZA-B"))
    assert list(a.start_utc) != list(b.start_utc)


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


def test_joint_plan_counts_space_space_only_where_both_observe(
    theza_joint_day: Path, tmp_path: Path
) -> None:
    joint = json.loads((theza_joint_day / "plan.json").read_text())
    (pair,) = joint["pairs"]
    assert (pair["a"], pair["b"]) == ("THEZA-A", "THEZA-B")
    plans = [load_schedule(theza_joint_day / name) for name in ("THEZA-A", "THEZA-B")]
    for plan in plans:
        assert main(["validate", str(theza_joint_day / plan.spacecraft)]) == 0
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
    # The validator recounts it too, and catches a plan.json that claims more.
    assert main(["validate", str(theza_joint_day)]) == 0
    tampered = tmp_path / "plan"
    shutil.copytree(theza_joint_day, tampered)
    joint["pairs"][0]["both_observing_minutes"] += 30
    (tampered / "plan.json").write_text(json.dumps(joint))
    assert main(["validate", str(tampered)]) == 1
    assert main(["export", str(tampered), "--vex", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()
    # A joint plan is replanned as a whole or not at all: the command says so.
    now = ["--now", "2025-01-01T08:00", "--out", str(tmp_path / "r")]
    assert main(["replan", str(theza_joint_day), *now]) == 2
    assert not (tmp_path / "r").exists()


def test_joint_uv_space_space_points_only_where_both_take_data(theza_joint_day: Path) -> None:
    from vlbisched.core.timeline import compute_timeline
    from vlbisched.core.uv import joint_uv_layers, uv_points

    plans = [load_schedule(theza_joint_day / name) for name in ("THEZA-A", "THEZA-B")]
    sc = plans[0].scenario
    tls = [
        compute_timeline(sc, sc.source("M87"), DAY0, 1.0, spacecraft=c, step_s=300.0)
        for c in sc.spacecraft
    ]
    layers = joint_uv_layers(plans, tls)
    u, v = layers["THEZA-A-THEZA-B (space-space)"]
    t = tls[0].grid
    both = plans[0].taking_data(t) & plans[1].taking_data(t)
    assert u.size == both.sum() >= 1
    ref_u, ref_v = space_space_uv(
        tls[0].geometry, tls[1].geometry, t[both], sc.mission.wavelength_m
    )
    np.testing.assert_allclose(u, ref_u, atol=1e-9)
    np.testing.assert_allclose(v, ref_v, atol=1e-9)
    # Space-ground points: where the telescope sees the source and the spacecraft takes data.
    for plan, tl in zip(plans, tls, strict=True):
        pts = uv_points(tl)
        expected = (pts.visible & plan.taking_data(pts.t)[None, :]).sum()
        assert layers[f"{plan.spacecraft}-ground"][0].size == expected
    assert sum(layers[f"{n}-ground"][0].size for n in ("THEZA-A", "THEZA-B")) >= 1
    for png in ("uv.png", "THEZA-A/battery.png", "THEZA-B/battery.png"):
        assert (theza_joint_day / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_joint_export_one_vex_with_each_orbiting_site(
    theza_joint_day: Path, tmp_path: Path
) -> None:
    from oem import OrbitEphemerisMessage

    from vlbisched.core.ephemeris import parse_iso_utc
    from vlbisched.core.intervals import IntervalSet

    out = tmp_path / "export"
    assert main(["export", str(theza_joint_day), "--oem-step", "600", "--out", str(out)]) == 0
    plans = [load_schedule(theza_joint_day / name) for name in ("THEZA-A", "THEZA-B")]
    sc = plans[0].scenario
    h = plans[0].horizon()
    # One OEM per spacecraft, each its own orbit (independent parser, within 1 m).
    for craft in sc.spacecraft:
        geo = Geometry(sc, sc.source("M87"), h, craft)
        states = list(OrbitEphemerisMessage.open(out / f"{craft.name}.oem").states)
        for st in states[::29]:
            t = h.seconds_since_start(st.epoch.to_datetime().replace(tzinfo=UTC))
            ours = geo.position_km(np.array([t]))[:, 0]
            assert np.linalg.norm(np.asarray(st.position) - ours) < 1 * meter
    # One VEX: both spacecraft as orbiting sites with their own elements.
    (vex,) = out.glob("*.vex")
    text = vex.read_text()
    sites = re.findall(r"def ([\w-]+);\n    site_type = (\w+);", text)
    assert [n for n, kind in sites if kind == "earth_orbit"] == ["THEZA-A", "THEZA-B"]
    # Osculating elements of the planned orbits (mean J2 elements fitted), near the nominal.
    axes = [float(x) for x in re.findall(r"semi-major_axis = ([\d.]+) m;", text)]
    assert axes == pytest.approx([39_100_000.0, 47_800_000.0], abs=20 * km * 1e3)
    codes = dict(re.findall(r"def (\w+);\n    ref \$SITE = ([\w-]+);", text))
    seen: dict[str, list[tuple[float, float]]] = {}
    for start, body in re.findall(
        r"scan No\d+;\n    start = (\S+);(.*?)endscan;", text, flags=re.S
    ):
        t0 = h.seconds_since_start(datetime.strptime(start, "%Yy%jd%Hh%Mm%Ss").replace(tzinfo=UTC))
        entries = re.findall(r"station = (\w+) : (\d+) sec : (\d+) sec", body)
        names = [codes[c] for c, _, _ in entries]
        assert len(names) == len(set(names))  # each station once a scan
        assert {"THEZA-A", "THEZA-B"} & set(names)
        for name, (_, a, b) in zip(names, entries, strict=True):
            seen.setdefault(name, []).append((t0 + float(a), t0 + float(b)))
    # Each spacecraft takes part exactly over its own scans.
    for plan in plans:
        scans = IntervalSet(
            [a.start_s for a in plan.of_kind("scan")], [a.end_s for a in plan.of_kind("scan")]
        )
        assert (IntervalSet.from_data(seen[plan.spacecraft]) ^ scans).duration < 1 * one_second
    # Radio telescopes: over what their station tables list (both spacecraft's scans).
    stations = pd.read_csv(out / "stations" / "all_stations.csv")
    assert set(stations[stations.station_type == "radio"].station) <= {"ALMA", "APEX"}
    assert (stations.station_type == "radio").any()
    assert "SMA" not in codes.values()  # no 690 GHz receiver: not in the VEX either
    for tel in sc.radio_telescopes:
        rows = stations[(stations.station == tel.name) & (stations.kind == "scan")]
        listed = IntervalSet(
            [h.seconds_since_start(parse_iso_utc(x)) for x in rows.start_utc],
            [h.seconds_since_start(parse_iso_utc(x)) for x in rows.end_utc],
        )
        got = IntervalSet.from_data(seen.get(tel.name, []))
        # Offsets are whole seconds: up to half a second at each end of a row.
        assert (got ^ listed).duration <= len(rows) * one_second
    # Optical stations: each link of each spacecraft, with its spacecraft named.
    for plan in plans:
        for lk in plan.of_kind("link"):
            rows = stations[
                (stations.station == lk.station)
                & (stations.kind == "link")
                & (stations.spacecraft == plan.spacecraft)
            ]
            assert h.iso(lk.start_s) in set(rows.start_utc)


def test_two_day_joint_plan_beats_greedy_and_reports_what_its_schedules_hold() -> None:
    """Over two days the day-window search runs. Greedy gives each spacecraft its scans in
    turn, THEZA-A first; where both want the one terminal of a station, the windows of the
    cells phase, searched with the relaxation that sees which bins take data and presolve's
    dual reductions, find a better share (279 -> 284 cells), each window proven at its own
    optimum. The reported objective is the plans' own count of cells, each phase states
    its bound, and both schedules validate."""
    from vlbisched.pipeline import PlanRequest, plan_horizon
    from vlbisched.planning.problem import score

    sc = load_scenario(THEZA)
    plan = plan_horizon(PlanRequest(sc, "M87", DAY0, 2.0, time_limit_s=5.0))
    result = plan.result
    assert all(ph["search"].startswith("3 day windows") for ph in result.phases)
    assert result.phases[0]["search"] == "3 day windows, 3 searched to their optimum"
    # The tie-break's bound is known without a search.
    assert all("gap" in ph and ph["value"] <= ph["bound"] for ph in result.phases)
    ground = sum(
        score(p, d)["weighted_cells"] for p, d in zip(plan.problems, result.plans, strict=True)
    )
    (pair,) = result.pairs
    assert result.objective == pytest.approx(ground + pair.space_space_cells)
    assert result.objective >= plan.greedy.objective + 5
    assert plan.valid, plan.violations


def test_multi_day_plan_of_one_spacecraft_searches_day_windows_deterministically(
    tmp_path: Path,
) -> None:
    args = ["plan", str(THEZA), "--source", "M87", "--date", "2025-01-01", "--days", "2"]
    args += ["--spacecraft", "THEZA-A", "--time-limit", str(SHORT_LIMIT_S)]
    runs = []
    for k in range(2):
        assert main([*args, "--out", str(tmp_path / str(k))]) == 0
        runs.append(json.loads((tmp_path / str(k) / "THEZA-A" / "schedule.json").read_text()))
    assert all(ph["search"].startswith("3 day windows") for ph in runs[0]["solver"]["phases"])
    assert runs[0]["activities"] == runs[1]["activities"]
    assert runs[0]["solver"]["objective"] <= runs[0]["solver"]["bound"]
