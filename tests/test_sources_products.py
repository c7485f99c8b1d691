"""Everything downstream of a plan of several sources: exports, report, figures, replan,
season and the validator's source rules, all from one planned day (M87 and 3C279 for
BHEX, a second of solver time) shared by the module."""

from __future__ import annotations

import importlib.util
import re
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vlbisched.cli import main
from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.planning.problem import data_reach
from vlbisched.scenario import Scenario
from vlbisched.schedules.schedule import Schedule, load_plan
from vlbisched.schedules.validate import validate

from .conftest import BHEX
from .test_vex import pyvexfile_verify

SOURCES = ["M87", "3C279"]
DAY = ["--start", "2025-03-01", "--set", "planner.time_limit_s=1", "--quiet"]


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The plan folder of one several-source day with its figures, and what plan printed."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("sources-day")
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(
            ["plan", str(BHEX), "--sources", ",".join(SOURCES), *DAY, "--out", str(out), "--plot"]
        )
    assert code == 0
    return out, text.getvalue()


@pytest.fixture(scope="module")
def schedule(day: tuple[Path, str]) -> Schedule:
    _, (s,) = load_plan(day[0])
    return s


def _vex_utc(stamp: str) -> datetime:
    return datetime.strptime(stamp, "%Yy%jd%Hh%Mm%Ss").replace(tzinfo=UTC)


def test_the_plan_observes_both_and_draws_each(day: tuple[Path, str], schedule: Schedule) -> None:
    out, text = day
    assert schedule.sources == SOURCES
    assert {a.source for a in schedule.of_kind("scan")} == set(SOURCES)
    hours = schedule.scan_hours_by_source()
    assert sum(hours.values()) == pytest.approx(schedule.metrics["scan_hours"], abs=1e-3)
    assert f"scan hours by source: M87 {hours['M87']:.2f}, 3C279 {hours['3C279']:.2f}" in text
    assert "BHEX: M87 + 3C279" in text
    # Each source is an image of its own: its field metrics apart, none pooled.
    mt = schedule.metrics
    assert list(mt["by_source"]) == SOURCES and "uv_filling_fraction" not in mt
    for name in SOURCES:
        fm = mt["by_source"][name]
        assert f"{name}: (u,v) filling fraction {fm['uv_filling_fraction']:.3f}" in text
    assert "\n(u,v) filling fraction" not in text
    for name in SOURCES:  # a timeline and an image per source
        assert (out / "BHEX" / f"timeline-{name}.png").stat().st_size > 0
        assert (out / "BHEX" / f"uv-{name}.png").stat().st_size > 0
    assert not (out / "BHEX" / "timeline.png").exists()


def test_exports_give_each_scan_its_source(
    day: tuple[Path, str], schedule: Schedule, tmp_path: Path
) -> None:
    assert main(["export", str(day[0]), "--out", str(tmp_path)]) == 0
    (vex,) = tmp_path.glob("*.vex")
    assert vex.name == "bhex_m87+3c279_20250301.vex"  # no comma in a VEX name
    text = vex.read_text()
    block = text.split("$SOURCE;")[1].split("$MODE;")[0]
    assert re.findall(r"def (\w+);", block) == SOURCES
    scans = re.findall(r"scan (No\d+);\s+start = (\S+);.*?source = (\S+);", text, flags=re.S)
    assert {src for _, _, src in scans} == set(SOURCES)
    h = schedule.horizon()
    for _, start, src in scans:
        t = h.seconds_since_start(_vex_utc(start))
        (hit,) = [a for a in schedule.of_kind("scan") if a.start_s - 1 <= t < a.end_s]
        assert hit.source == src
    if importlib.util.find_spec("pyvexfile") is not None:
        run = pyvexfile_verify(vex)
        assert run.returncode == 0 and "no problems found" in run.stdout, run.stdout
    # Station tables: a radio row has the source of its VEX scan, elevations towards it.
    table = pd.read_csv(tmp_path / "stations" / "all_stations.csv")
    radio = table[table.kind == "scan"]
    assert dict(zip(radio.vex_scan, radio.source, strict=True)) == {
        scan_id: src for scan_id, _, src in scans if scan_id in set(radio.vex_scan)
    }
    assert (radio.elevation_min_deg >= 15.0 - 0.05).all()
    links = table[table.kind == "link"]
    assert set(links.source) == {a.source for a in schedule.of_kind("link")}
    # Calendars: a link names the source it carries; the plan label lists both.
    station = next(a.station for a in schedule.of_kind("link") if a.source == "3C279")
    ics = (tmp_path / "stations" / f"{station}.ics").read_text().replace("\r\n ", "")
    assert f"SUMMARY:{station}: BHEX optical downlink\\, 3C279" in ics
    assert "Plan: bhex M87\\, 3C279 from" in ics
    assert (tmp_path / "BHEX.oem").read_text().count("OBJECT_NAME") == 1


def test_report_lists_the_sources_and_draws_each(day: tuple[Path, str], tmp_path: Path) -> None:
    out = tmp_path / "report.html"
    assert main(["report", str(day[0]), "-o", str(out)]) == 0
    page = out.read_text()
    assert "<title>bhex BHEX: M87, 3C279, 2025-03-01" in page
    assert "<td>sources</td><td>M87, 3C279</td>" in page
    assert "<td>scan hours on 3C279</td>" in page
    assert "<td>(u,v) field of M87</td><td>(u,v) filling fraction" in page
    assert "<td>(u,v) field of 3C279</td>" in page and "<td>(u,v) field</td>" not in page
    assert "<th>source</th>" in page  # the source of each radio telescope's VEX scan
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", page)
    for name in SOURCES:
        assert f"constraint windows of {name} (roll plan) over the scheduled activities" in captions
        assert any(c.startswith(f"(u,v) coverage of {name}:") for c in captions)


def test_replan_keeps_the_sources_and_carries_the_one_held(
    day: tuple[Path, str], schedule: Schedule, tmp_path: Path
) -> None:
    from vlbisched.operations.replan import _state_at

    h = schedule.horizon()
    # From inside the first 3C279 scan: the kept part ends on 3C279, and an outage of the
    # next link's station later on makes the rest of the day be planned again.
    other = next(a for a in schedule.of_kind("scan") if a.source == "3C279")
    t_now = other.start_s + 60.0
    kept = [a for a in schedule.activities if a.start_s < t_now]
    assert _state_at(schedule, kept, other.end_s).source == "3C279"
    later = next(a for a in schedule.of_kind("link") if a.start_s >= other.end_s)
    outage = (
        f'{{kind="station_outage", station="{later.station}", '
        f"start_utc={h.iso(later.start_s)}, end_utc={h.iso(later.end_s)}}}"
    )
    out = tmp_path / "replan"
    args = ["replan", str(day[0]), "--now", h.iso(t_now)[:16], "--event", outage]
    assert main([*args, "--time-limit", "2", "--out", str(out)]) == 0
    _, (new,) = load_plan(out)
    assert new.source == schedule.source and new.sources == SOURCES
    assert not any(
        a.station == later.station and a.start_s < later.end_s and a.end_s > later.start_s
        for a in new.of_kind("link")
    )
    # The replanned part leaves 3C279 (the state carried in) on its first slew.
    moves = [a for a in new.of_kind("slew") if a.start_s >= other.end_s]
    if moves:
        assert moves[0].from_source == "3C279"
    assert main(["validate", str(out)]) == 0


def test_a_season_of_several_sources(tmp_path: Path) -> None:
    out = tmp_path / "season"
    args = ["season", str(BHEX), "--sources", ",".join(SOURCES), "--end", "2025-03-02"]
    assert main([*args, *DAY, "--time-limit", "1", "--out", str(out)]) == 0
    table = pd.read_csv(out / "season.csv")
    assert len(table) == 2 and table.valid.all()
    by_source = table.scan_hours_M87 + table.scan_hours_3C279
    assert by_source.to_numpy() == pytest.approx(table.scan_hours.to_numpy(), abs=1e-3)
    (first,), (second,) = (load_plan(out / "days" / d)[1] for d in ("2025-03-01", "2025-03-02"))
    # The field's metrics of each source, as its day's schedule has them; no pooled column.
    fields = ("uv_filling_fraction", "largest_gap_metric", "beam_major_uas", "beam_minor_uas")
    assert not set(fields) & set(table.columns)
    for name in SOURCES:
        for key in ("uv_filling_fraction", "largest_gap_metric", "beam_minor_uas"):
            assert table[f"{key}_{name}"].iloc[0] == first.metrics["by_source"][name][key]
        assert f"beam_major_uas_{name}" in table.columns
    assert first.sources == second.sources == SOURCES
    assert second.state_in == first.state_out and second.state_in.source in SOURCES
    # A (u,v) figure per source, each from that source's samples alone.
    from vlbisched.operations.season import season_uv

    assert not (out / "uv.png").exists()
    pooled = season_uv(out)["u_planned"].size
    apart = [season_uv(out, name)["u_planned"].size for name in SOURCES]
    assert all(apart) and sum(apart) == pooled
    for name in SOURCES:
        assert (out / f"uv-{name}.png").stat().st_size > 0


def test_sweep_takes_one_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["sweep", str(BHEX), "--source", "M87,3C279", "--start", "2025-03-01"]
    assert main([*args, "--end", "2025-03-01", "--out", str(tmp_path / "sw")]) == 2
    assert "season --sources" in capsys.readouterr().err


# --- the validator's source rules, on the planned day ----------------------------------------
def test_a_source_change_slew_too_short_for_its_turn_is_refused(schedule: Schedule) -> None:
    turn = next(a for a in schedule.of_kind("slew") if a.from_source != a.source)
    short = replace(turn, start_s=turn.end_s - 60.0)
    acts = sorted(
        [a for a in schedule.activities if a is not turn] + [short], key=lambda a: a.start_s
    )
    found = validate(replace(schedule, activities=acts))
    assert any(v.rule == "slew" and "is needed" in v.message for v in found), found


def test_a_scan_of_a_source_outside_the_schedule_is_refused(schedule: Schedule) -> None:
    scan = schedule.of_kind("scan")[0]
    acts = [replace(a, source="SgrA") if a is scan else a for a in schedule.activities]
    found = validate(replace(schedule, activities=acts))
    assert any(v.rule == "source" and "'SgrA'" in v.message for v in found), found


def test_several_sources_take_more_data_time_than_any_one_could(bhex: Scenario) -> None:
    # 2025-04-01: no source alone has more than about 9.4 h of bins a legal scan could fill
    # with (u,v) points, and together they have 13.7 h, more than the 10 h budget. Greedy's
    # plan of all four (valid) takes more such data time than any plan of one source could.
    # (On 2025-03-01, M87's such bins are those of all four together: no gain is possible.)
    four = "M87,SgrA,3C279,3C273"
    plan = plan_horizon(PlanRequest(bhex, four, "2025-04-01", 1.0, planner="greedy"))
    assert plan.valid
    p, d = plan.problems[0], plan.result.plans[0]
    reach = data_reach(p)
    hours = p.resolution_s / 3600
    alone = np.minimum(reach.sum(axis=1), p.budget_for(0)) * hours
    assert reach.any(axis=0).sum() * hours > 12.0
    source = np.asarray(p.state_source)[np.maximum(d.roll, 0)]
    mine = np.asarray(p.row_source)[:, None] == source[None, :]
    seen = (np.asarray(p.uv_weight) * mine).sum(axis=0) > 0
    assert (d.data & seen).sum() * hours > alone.max() + 0.25
