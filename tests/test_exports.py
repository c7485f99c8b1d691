"""Exports of the reference day: station tables and OEM, read back by independent parsers.

The VEX file has its own tests (test_vex.py), the calendars theirs (test_ical.py).
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from vlbisched.cli import main
from vlbisched.core.geometry import Geometry
from vlbisched.schedules.schedule import load_schedule

from .conftest import ROOT, meter, one_second

REFERENCE = ROOT / "schedules" / "bhex" / "M87-2025-01-01"
centimetre_per_second = 1e-5  # km/s


@pytest.fixture(scope="module")
def exported(reference_export: Path) -> Path:
    """The reference day's export, shared with the other file of exports (conftest)."""
    return reference_export


def _geometry() -> Geometry:
    schedule = load_schedule(REFERENCE)
    sc = schedule.scenario
    return Geometry(sc, sc.source(schedule.source), schedule.horizon())


def _seconds(when: datetime | pd.Timestamp) -> float:
    h = load_schedule(REFERENCE).horizon()
    stamp = when.to_pydatetime() if isinstance(when, pd.Timestamp) else when
    return h.seconds_since_start(stamp.replace(tzinfo=UTC))


# --- OEM -----------------------------------------------------------------------------------
def test_oem_reads_back_with_an_independent_parser(exported: Path) -> None:
    from astropy.time import Time, TimeDelta
    from oem import OrbitEphemerisMessage

    geo = _geometry()
    oem = OrbitEphemerisMessage.open(exported / "BHEX.oem")
    (segment,) = list(oem)
    meta = segment.metadata
    # Usable over the horizon; the data reach four steps beyond it for the Lagrange window.
    assert meta["USEABLE_START_TIME"].to_datetime() == datetime(2025, 1, 1)
    assert meta["USEABLE_STOP_TIME"].to_datetime() == datetime(2025, 1, 2)
    assert meta["START_TIME"].to_datetime() == datetime(2024, 12, 31, 23, 40)
    assert meta["STOP_TIME"].to_datetime() == datetime(2025, 1, 2, 0, 20)
    assert (meta["INTERPOLATION"], meta["INTERPOLATION_DEGREE"]) == ("LAGRANGE", 7)
    states = list(oem.states)
    assert len(states) == 86400 // 300 + 1 + 2 * 4
    for st in states[::37]:
        ours = geo.position_km(np.array([_seconds(st.epoch.to_datetime())]))[:, 0]
        assert np.linalg.norm(np.asarray(st.position) - ours) < 1 * meter
    # Between the nodes, the parser's own interpolation by the stated method and degree.
    for k in range(3, 86400, 7919):
        t = Time("2025-01-01T00:00:00", scale="utc") + TimeDelta(float(k), format="sec")
        ours = geo.position_km(np.array([_seconds(t.to_datetime())]))[:, 0]
        assert np.linalg.norm(np.asarray(oem(t).position) - ours) < 1 * meter


def test_oem_names_its_propagation_model(exported: Path) -> None:
    text = (exported / "BHEX.oem").read_text()
    meta = text.split("META_START\n")[1].split("META_STOP")[0]
    assert text.startswith("CCSDS_OEM_VERS = 2.0\n") and "MESSAGE_ID" not in text
    comments = [line for line in meta.splitlines() if line.startswith("COMMENT")]
    # The reference scenario uses the J2 secular model: the comment names it.
    assert comments and "KeplerJ2" in comments[0] and "J2 secular" in comments[0]


def test_oem_version_3_has_its_message_id_in_the_header(exported: Path, tmp_path: Path) -> None:
    from ccsds_ndm.ndm_io import NdmIo

    from vlbisched.outputs.exports import export_oem

    schedule = load_schedule(REFERENCE)
    path = export_oem(schedule, tmp_path, 300.0, version="3.0", message_id="BHEX-M87-0001")
    header = path.read_text().split("META_START")[0].splitlines()
    assert header[0] == "CCSDS_OEM_VERS = 3.0"
    # CCSDS 502.0-B-3 header order: CREATION_DATE, ORIGINATOR, MESSAGE_ID.
    keys = [line.split(" = ")[0] for line in header if " = " in line]
    assert keys == ["CCSDS_OEM_VERS", "CREATION_DATE", "ORIGINATOR", "MESSAGE_ID"]
    # An independent reader built from the CCSDS NDM/XML 4.0 schemas (ODM 3.0).
    message = NdmIo().from_path(path)
    assert message.header.message_id == "BHEX-M87-0001"
    meta = message.body.segment[0].metadata
    assert (meta.useable_start_time, meta.useable_stop_time) == (
        "2025-01-01T00:00:00.000",
        "2025-01-02T00:00:00.000",
    )
    geo = _geometry()
    vectors = message.body.segment[0].data.state_vector
    for sv in vectors[::41]:
        t = _seconds(datetime.fromisoformat(sv.epoch))
        ours = geo.position_km(np.array([t]))[:, 0]
        theirs = np.array([sv.x.value, sv.y.value, sv.z.value])
        assert np.linalg.norm(theirs - ours) < 1 * meter
    # The same ephemeris as the 2.0 file, line for line.
    v2 = (exported / "BHEX.oem").read_text().split("META_STOP")[1]
    assert path.read_text().split("META_STOP")[1] == v2


def test_oem_options_are_checked(tmp_path: Path) -> None:
    from vlbisched.outputs.exports import export_oem

    schedule = load_schedule(REFERENCE)
    with pytest.raises(ValueError, match=r"MESSAGE_ID exists from OEM 3\.0 on"):
        export_oem(schedule, tmp_path, message_id="x")
    with pytest.raises(ValueError, match=r"write one of 2\.0, 3\.0"):
        export_oem(schedule, tmp_path, version="1.0")
    path = export_oem(schedule, tmp_path, 600.0, version="3.0")
    (line,) = [x for x in path.read_text().splitlines() if x.startswith("MESSAGE_ID")]
    assert len(line.split(" = ")[1]) == 36  # a UUID when none is given


# --- station tables ------------------------------------------------------------------------
def test_station_tables_have_one_schema_and_real_timestamps(exported: Path) -> None:
    files = sorted((exported / "stations").glob("*.parquet"))
    per_station = [f for f in files if f.name != "all_stations.parquet"]
    schemas = {f.name: pq.read_schema(f) for f in per_station}
    first = next(iter(schemas.values()))
    assert all(s.equals(first) for s in schemas.values())
    assert str(first.field("start_utc").type) == "timestamp[ns, tz=UTC]"
    frames = [pd.read_parquet(f) for f in per_station]
    # SPT never sees M87 above its mask: an empty table, still of the same schema.
    assert any(len(f) == 0 for f in frames)
    combined = pd.concat(frames, ignore_index=True)  # warnings are errors: none here
    assert str(combined.start_utc.dtype) == "datetime64[ns, UTC]"
    assert str(combined.max_elevation_utc.dtype) == "datetime64[ns, UTC]"
    assert combined.cut_at_horizon_start.dtype == bool
    written = pd.read_parquet(exported / "stations" / "all_stations.parquet")
    assert len(written) == len(combined) and list(written.columns) == list(combined.columns)
    assert (written.end_utc >= written.start_utc).all()
    spans = (written.end_utc - written.start_utc).dt.total_seconds()
    np.testing.assert_allclose(spans, written.duration_s, atol=1e-9)


def test_station_tables_links_and_passes(exported: Path) -> None:
    schedule = load_schedule(REFERENCE)
    combined = pd.read_parquet(exported / "stations" / "all_stations.parquet")
    assert set(combined.station) >= {"Perth", "ALMA"}
    links = schedule.of_kind("link")
    assert links
    for lk in links:
        table = pd.read_csv(exported / "stations" / f"{lk.station}.csv")
        passes = table[table.kind == "pass"]
        start = schedule.horizon().iso(lk.start_s)
        # Every link lies inside one of its station's passes; CSV times read as ISO text.
        assert ((passes.start_utc <= start) & (passes.end_utc >= start)).any()
        assert (passes.max_elevation_deg >= 20).all()
        assert passes.az_aos_deg.between(0, 360).all()
        assert start in set(table[table.kind == "link"].start_utc)


def _skyfield_view(oem: object, station: object, when: pd.Timestamp) -> tuple[float, float]:
    """Elevation (deg) and range (km) of the OEM's spacecraft from a WGS84 site, computed
    with skyfield's own Earth model: nothing of vlbisched's geometry."""
    from astropy.time import Time
    from skyfield.api import load, wgs84

    ts = load.timescale(builtin=True)
    t = ts.from_datetime(when.to_pydatetime())
    sat = np.asarray(oem(Time(when.to_pydatetime())).position)  # type: ignore[operator]
    lat, lon, h = station.latitude_deg, station.longitude_deg, station.height_m  # type: ignore[attr-defined]
    site = wgs84.latlon(lat, lon, h).at(t).position.km
    up = wgs84.latlon(lat, lon, h + 1000.0).at(t).position.km - site
    d = sat - site
    rng = float(np.linalg.norm(d))
    return float(np.degrees(np.arcsin(d @ up / rng / np.linalg.norm(up)))), rng


def test_pass_geometry_against_skyfield(exported: Path) -> None:
    from oem import OrbitEphemerisMessage

    schedule = load_schedule(REFERENCE)
    sc = schedule.scenario
    oem = OrbitEphemerisMessage.open(exported / "BHEX.oem")
    table = pd.read_parquet(exported / "stations" / "all_stations.parquet")
    passes = table[table.kind == "pass"]
    assert len(passes) >= 4
    step = pd.Timedelta(seconds=3)  # AOS and LOS are to the second, found to half a second
    half = pd.Timedelta(seconds=0.5)
    for r in passes.itertuples(index=False):
        st = sc.station(r.station)
        mask = st.min_elevation_deg
        assert r.start_utc <= r.max_elevation_utc <= r.end_utc
        el_max, rng_max = _skyfield_view(oem, st, r.max_elevation_utc)
        assert el_max == pytest.approx(r.max_elevation_deg, abs=0.01)
        assert rng_max == pytest.approx(r.range_max_elevation_km, abs=5 * meter)
        for around in (-60.0, 60.0):
            when = r.max_elevation_utc + pd.Timedelta(seconds=around)
            if r.start_utc <= when <= r.end_utc:
                assert _skyfield_view(oem, st, when)[0] <= r.max_elevation_deg + 0.01
        el_aos, rng_aos = _skyfield_view(oem, st, r.start_utc)
        assert rng_aos == pytest.approx(r.range_aos_km, abs=5 * meter)
        # The OEM is usable over the plan only: at its start, a one-sided difference of the
        # same (second) order as the central one.
        steps = (0, 1, 2) if r.cut_at_horizon_start else (-1, 1)
        rng = [_skyfield_view(oem, st, r.start_utc + k * half)[1] for k in steps]
        rate = -3 * rng[0] + 4 * rng[1] - rng[2] if len(rng) == 3 else rng[1] - rng[0]
        assert rate == pytest.approx(r.range_rate_aos_km_s, abs=1 * centimetre_per_second)
        assert _skyfield_view(oem, st, r.end_utc)[1] == pytest.approx(r.range_los_km, abs=5 * meter)
        h = schedule.horizon()
        if r.cut_at_horizon_start:
            assert _seconds(r.start_utc) == pytest.approx(0.0, abs=one_second)
            assert el_aos >= mask  # already up when the plan starts
        else:
            assert _skyfield_view(oem, st, r.start_utc - step)[0] < mask
            assert _skyfield_view(oem, st, r.start_utc + step)[0] > mask
        if r.cut_at_horizon_end:
            assert _seconds(r.end_utc) == pytest.approx(h.duration_s, abs=one_second)
        else:
            assert _skyfield_view(oem, st, r.end_utc - step)[0] > mask
            assert _skyfield_view(oem, st, r.end_utc + step)[0] < mask
    # The reference day has passes cut at both ends (Perth): the flags are exercised.
    assert passes.cut_at_horizon_start.any() and passes.cut_at_horizon_end.any()
    others = table[table.kind != "pass"]
    assert not (others.cut_at_horizon_start | others.cut_at_horizon_end).any()


def test_radio_rows_name_their_vex_scan_and_station_code(exported: Path) -> None:
    import re

    text = next(exported.glob("*.vex")).read_text()
    site_of = dict(re.findall(r"def (\w+);\n    ref \$SITE = ([\w-]+);", text))
    scans = {
        sid: (start, dict(re.findall(r"station = (\w+) : (\d+ sec : \d+) sec", body)))
        for sid, start, body in re.findall(
            r"scan (No\d+);\n    start = (\S+);(.*?)endscan;", text, flags=re.S
        )
    }
    radio = pd.read_parquet(exported / "stations" / "all_stations.parquet")
    radio = radio[radio.station_type == "radio"]
    assert len(radio) and (radio.kind == "scan").all()
    assert (radio.elevation_min_deg >= 15 - 0.01).all()
    from vlbisched.outputs.exports import station_codes

    # The reference schedule's scenario sets no codes: the EHT ones apply.
    codes = station_codes(load_schedule(REFERENCE).scenario)
    assert (codes["ALMA"], codes["NOEMA"], codes["Haystack"]) == ("Aa", "Nn", "Hs")
    for r in radio.itertuples(index=False):
        assert r.station_code == codes[r.station]
        assert site_of[r.station_code] == r.station
        start, entries = scans[r.vex_scan]
        t0 = datetime.strptime(start, "%Yy%jd%Hh%Mm%Ss").replace(tzinfo=UTC)
        good, stop = (float(x) for x in entries[r.station_code].split(" sec : "))
        assert _seconds(r.start_utc) - _seconds(t0) == pytest.approx(good, abs=one_second)
        assert _seconds(r.end_utc) - _seconds(t0) == pytest.approx(stop, abs=one_second)
    # Every VEX entry of a telescope has its row.
    listed = {(sid, code) for sid, (_, e) in scans.items() for code in e if code != "BX"}
    assert listed == set(zip(radio.vex_scan, radio.station_code, strict=True))


def test_station_codes_come_from_the_scenario_then_the_eht_list(bhex) -> None:  # type: ignore[no-untyped-def]
    from vlbisched.outputs.exports import station_codes
    from vlbisched.scenario import scenario_from_dict

    data = bhex.model_dump(mode="json")
    for tel in data["radio_telescopes"]:
        tel["code"] = None
    data["radio_telescopes"][1]["code"] = "Xp"  # APEX given its own code
    data["radio_telescopes"].append({**data["radio_telescopes"][0], "name": "Effelsberg"})
    codes = station_codes(scenario_from_dict(data))
    assert codes["ALMA"] == "Aa" and codes["LMT"] == "Lm" and codes["IRAM30m"] == "Pv"
    assert codes["APEX"] == "Xp" and codes["Effelsberg"] == "Ef" and codes["BHEX"] == "BX"
    assert len(set(codes.values())) == len(codes)
    data["radio_telescopes"][2]["code"] = "Xp"
    with pytest.raises(ValueError, match="APEX and LMT both have code 'Xp'"):
        station_codes(scenario_from_dict(data))


# --- refusals and time round trips ---------------------------------------------------------
def test_export_refuses_an_invalid_schedule(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads((REFERENCE / "BHEX" / "schedule.json").read_text())
    data["activities"] = [a for a in data["activities"] if a["kind"] != "desaturation"]
    bad = tmp_path / "schedule.json"
    bad.write_text(json.dumps(data))
    assert main(["export", str(bad), "--vex", "--out", str(tmp_path / "x")]) == 2
    assert "--force" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["export", str(bad), "--vex", "--force", "--out", str(tmp_path / "x")]) == 0


def test_utc_round_trip_of_the_reference() -> None:
    s = load_schedule(REFERENCE)
    assert s.horizon().start_utc == datetime(2025, 1, 1, tzinfo=UTC)
