"""Scenario validation: malformed inputs give one line naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from vlbisched.scenario import ScenarioError, load_scenario

from .conftest import BHEX


def test_reference_scenario_loads(bhex) -> None:  # type: ignore[no-untyped-def]
    craft = bhex.spacecraft[0]
    assert craft.orbit.semi_major_axis_km == 26563.88
    assert craft.terminal.gimbal_deg == 70.0
    assert craft.radiator.baffle_deg == 40.0
    assert len(craft.star_trackers.units) == 2
    assert len(bhex.radio_telescopes) == 10 and len(bhex.optical_stations) == 4
    assert bhex.source("m87*").name == "M87" and bhex.source("Sgr A*").name == "SgrA"
    assert abs(bhex.mission.wavelength_m - 0.000937) < 1e-6


def test_overrides_are_applied_and_validated() -> None:
    s = load_scenario(BHEX, ["terminal.gimbal_deg=90", "radio_telescopes.ALMA.weight=5"])
    assert s.spacecraft[0].terminal.gimbal_deg == 90.0
    assert s.station("ALMA").weight == 5.0  # type: ignore[union-attr]
    s = load_scenario(BHEX, ["spacecraft.0.radiator.bodies=['sun']"])
    assert s.spacecraft[0].radiator.bodies == ["sun"]


# (override, words the single-line message must contain)
MALFORMED = [
    (
        "terminal.gimbal_deg=200",
        ["spacecraft.0.terminal.gimbal_deg", "200", "less than or equal to 180"],
    ),
    ("spacecraft.0.orbit.eccentricity=1.5", ["orbit.eccentricity", "1.5", "less than 1"]),
    ("terminal.gimbl_deg=3", ["terminal.gimbl_deg", "unknown field"]),
    ("mission.frequency_ghz=-1", ["mission.frequency_ghz", "-1", "greater than 0"]),
    (
        "radio_telescopes.ALMA.min_elevation_deg='high'",
        ["radio_telescopes.0.min_elevation_deg", "'high'", "valid number"],
    ),
    ("radio_telescopes.FOO.dish_m=3", ["FOO", "ALMA"]),
    ("spacecraft.0.orbit.kind='sgp8'", ["spacecraft.0.orbit", "'sgp8'", "kepler"]),
    ("star_trackers.required=3", ["star_trackers", "only 2 units"]),
    ("attitude.reference_axis=[0,0,1]", ["attitude", "perpendicular to the boresight"]),
    (
        "spacecraft.0.orbit.semi_major_axis_km=6000",
        ["semi_major_axis_km", "6000", "greater than 6378"],
    ),
    ("spacecraft.0.orbit.eccentricity=0.8", ["spacecraft.0.orbit", "perigee", "inside the Earth"]),
    ("radiator.normal=[0,0,0]", ["radiator.normal", "non-zero"]),
    ("sources.M87.dec_deg=95", ["sources.0.dec_deg", "95", "less than or equal to 90"]),
    ("optical_stations.Perth.name='LaSilla'", ["optical_stations names must be unique", "LaSilla"]),
    ("timeline.edge_tolerance_s=5", ["timeline.edge_tolerance_s", "5", "less than or equal to 1"]),
    ("spacecraft.0.orbit.epoch_utc='yesterday'", ["orbit.epoch_utc", "'yesterday'", "datetime"]),
    (
        "antenna.sun.measured_from='rim'",
        ["antenna.sun.measured_from", "'rim'", "'centre' or 'limb'"],
    ),
    ("mission", ["expected path.to.field=value"]),
]


@pytest.mark.parametrize(("override", "words"), MALFORMED)
def test_malformed_scenarios_name_the_field(override: str, words: list[str]) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(BHEX, [override])
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message, message


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\nmission = [\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: not valid TOML"):
        load_scenario(bad)
    incomplete = tmp_path / "incomplete.toml"
    incomplete.write_text("name = 'x'\n[mission]\nfrequency_ghz = 230.0\n")
    with pytest.raises(
        ScenarioError, match=r"incomplete.toml: spacecraft: required field is missing"
    ):
        load_scenario(incomplete)


def test_unknown_source_lists_the_known_ones(bhex) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ScenarioError, match=r"unknown source 'M88'.*M87, SgrA"):
        bhex.source("M88")
