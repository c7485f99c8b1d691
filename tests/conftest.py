"""Shared fixtures and named tolerances."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest

from vlbisched.core.timeline import Timeline, compute_timeline
from vlbisched.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
BHEX = ROOT / "scenarios" / "bhex.toml"
THEZA = ROOT / "scenarios" / "theza.toml"
REFERENCE = ROOT / "schedules" / "bhex" / "M87-2025-01-01"
DAY0 = datetime(2025, 1, 1, tzinfo=UTC)
DAY1 = datetime(2025, 1, 2, tzinfo=UTC)
#: the solver limit of the tests that plan to see what a plan carries, not to reproduce the
#: reference day (which keeps the scenario's own, test_schedule.py)
SHORT_LIMIT_S = 0.5

# Named units for tolerances.
one_second = 1.0
meter = 1e-3  # km
km = 1.0
arcsecond = 1.0 / 3600.0  # degrees
arcminute = 1.0 / 60.0  # degrees


@pytest.fixture(scope="session")
def bhex() -> Scenario:
    return load_scenario(BHEX)


@pytest.fixture(scope="session")
def m87_day(bhex: Scenario) -> Timeline:
    return compute_timeline(bhex, bhex.source("M87"), DAY0, 1.0)


@pytest.fixture(scope="session")
def m87_season(bhex: Scenario, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """A BHEX season of M87 over the first two days of 2025 at SHORT_LIMIT_S, and its table.
    Read only: a test that changes the folder works on a copy."""
    from vlbisched.operations.season import run_season

    out = tmp_path_factory.mktemp("m87-season")
    table = run_season(bhex, bhex.source("M87"), DAY0, DAY1, out, SHORT_LIMIT_S, progress=False)
    return out, table


@pytest.fixture(scope="session")
def reference_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Station tables, OEM at 300 s and VEX of the shipped reference day. Read only."""
    from vlbisched.cli import main

    out = tmp_path_factory.mktemp("reference-export")
    args = ["export", str(REFERENCE), "--station-tables", "--oem", "--vex", "--oem-step", "300"]
    assert main([*args, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def theza_joint_day(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A joint THEZA plan of one day (both spacecraft), with its plots. Read only."""
    from vlbisched.cli import main

    out = tmp_path_factory.mktemp("theza-joint")
    args = ["plan", str(THEZA), "--source", "M87", "--date", "2025-01-01"]
    assert main([*args, "--time-limit", str(SHORT_LIMIT_S), "--plot", "--out", str(out)]) == 0
    return out


# The fast tier (`pytest -m unit`, under a minute): the numeric core and the model on
# hand-made instances; everything else plans real days.
UNIT_FILES = {
    "test_intervals.py",
    "test_attitude.py",
    "test_scenario.py",
    "test_planner.py",
    "test_orbit.py",
    "test_ephemeris.py",
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in UNIT_FILES:
            item.add_marker(pytest.mark.unit)
