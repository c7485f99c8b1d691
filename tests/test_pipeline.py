"""The one pipeline: seasons, replans and plans agree, files are typed, units are one."""

from __future__ import annotations

import json
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from vlbisched.cli import main
from vlbisched.errors import EventsError, ScheduleFileError
from vlbisched.operations.season import run_season
from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.planning.events import apply_events, load_events, with_events
from vlbisched.planning.greedy import greedy_result
from vlbisched.planning.planner import reachable_cells, solve
from vlbisched.scenario import load_scenario
from vlbisched.schedules.files import FORMATS, PlanManifest, ScheduleFile, read_model
from vlbisched.schedules.schedule import load_plan

from .conftest import BHEX, SHORT_LIMIT_S, THEZA
from .test_planner import NB, arrays, tiny


def _acts(schedule) -> list[tuple]:  # type: ignore[no-untyped-def]
    return [(a.kind, a.start_s, a.end_s, a.station, a.roll_deg) for a in schedule.activities]


def test_a_season_day_equals_that_day_planned_alone(bhex, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # 2025-01-21 has no link-able M87* time under its own sky; a season that reused the
    # first day's Sun, Moon and Earth rotation planned hours of scans on it.
    d0, d1 = datetime(2025, 1, 20, tzinfo=UTC), datetime(2025, 1, 21, tzinfo=UTC)
    table = run_season(bhex, bhex.source("M87"), d0, d1, tmp_path, SHORT_LIMIT_S, progress=False)
    assert table.valid.all() and (table.violations == 0).all()
    _, (first,) = load_plan(tmp_path / "days" / "2025-01-20")
    _, (second,) = load_plan(tmp_path / "days" / "2025-01-21")
    alone = plan_horizon(
        PlanRequest(
            bhex, "M87", d1, 1.0, states={"BHEX": first.state_out}, time_limit_s=SHORT_LIMIT_S
        )
    )
    assert _acts(alone.schedules[0]) == _acts(second)
    assert alone.schedules[0].metrics == second.metrics


def test_a_new_orbit_for_the_second_spacecraft_changes_only_it(tmp_path: Path) -> None:
    theza = load_scenario(THEZA)
    a, b = theza.spacecraft
    events = tmp_path / "orbit.toml"
    events.write_text(
        '[[events]]\nkind = "new_orbit"\nspacecraft = "THEZA-B"\n'
        "valid_from_utc = 2025-01-01T06:00:00Z\n"
        '[events.orbit]\nkind = "kepler"\nepoch_utc = 2025-01-01T00:00:00Z\n'
        "semi_major_axis_km = 48000.0\neccentricity = 0.0\ninclination_deg = 90.0\n"
        "raan_deg = 230.0\narg_perigee_deg = 0.0\ntrue_anomaly_deg = 10.0\n"
    )
    changed = with_events(theza, load_events(events, theza))
    assert changed.craft("THEZA-A").orbit == a.orbit
    assert changed.craft("THEZA-B").orbit != b.orbit
    assert changed.craft("THEZA-B").orbit.semi_major_axis_km == 48000.0
    # Without the spacecraft named, a scenario of several cannot tell whose orbit it is.
    events.write_text(events.read_text().replace('spacecraft = "THEZA-B"\n', ""))
    with pytest.raises(EventsError, match=r"events.0.spacecraft: a new orbit needs"):
        load_events(events, theza)


def test_a_plan_starting_at_noon_validates() -> None:
    # Budget 1 h a UTC day from a noon start: the planner may scan 1 h on each of the two
    # calendar days the horizon touches, which one 24 h window from the start would refuse.
    scenario = load_scenario(BHEX, ["spacecraft.operations.daily_budget_h=1"])
    start = datetime(2025, 1, 1, 12, tzinfo=UTC)
    plan = plan_horizon(PlanRequest(scenario, "M87", start, 1.0, planner="greedy"))
    (s,) = plan.schedules
    h = s.horizon()
    days = {str(h.utc(a.start_s).astype("datetime64[D]")) for a in s.of_kind("scan")}
    assert days == {"2025-01-01", "2025-01-02"}  # the case bites: scans on both dates
    assert plan.valid, plan.violations


def test_a_phase_reports_the_least_bound_it_knows(bhex) -> None:  # type: ignore[no-untyped-def]
    # M87* on 2025-01-01 with a 4 h budget: the budget binds, the cell phase searches, and
    # the bound it states is the least it knows, the budgeted cap (194 against every cell a
    # legal scan reaches, 203.5), as the plan's; each phase's value is within its bound.
    craft = bhex.spacecraft[0]
    ops = craft.operations.model_copy(update={"daily_budget_h": 4.0})
    scenario = bhex.model_copy(
        update={"spacecraft": [craft.model_copy(update={"operations": ops})]}
    )
    start = datetime(2025, 1, 1, tzinfo=UTC)
    plan = plan_horizon(PlanRequest(scenario, "M87", start, 1.0, time_limit_s=0.5, validate=False))
    result = plan.result
    cells, _ = result.phases
    # Every cell a legal scan reaches, at its best weight: a bound read from the problem.
    (p,) = plan.problems
    assert cells["bound"] < reachable_cells(p) / 100
    assert cells["status"] == "FEASIBLE" and cells["bound"] == result.bound
    assert cells["gap"] == pytest.approx(1 - result.objective / result.bound, abs=1e-6)
    assert all(ph["value"] <= ph["bound"] for ph in result.phases)


def test_a_day_a_bin_of_data_short_is_proven_after_the_edge_search(bhex) -> None:  # type: ignore[no-untyped-def]
    # M87* on 2025-03-14: greedy's slew to the roll of the 19:15 scan ends a minute after
    # that scan's data begins, within planner.tie_break_gap of the bound, so the whole
    # model is not searched. The edge search moves the slew a minute earlier: one more bin
    # of data, both phases proven, the same cells, valid.
    from vlbisched.planning.problem import score

    plan = plan_horizon(PlanRequest(bhex, "M87", "2025-03-14", 1.0, time_limit_s=SHORT_LIMIT_S))
    cells, tie = plan.result.phases
    assert cells["status"] == tie["status"] == "OPTIMAL" and tie["value"] == tie["bound"]
    assert tie["edge_search"]["status"] == "OPTIMAL" and plan.valid
    (p,) = plan.problems
    got, greedy = plan.result.plans[0], plan.greedy.plans[0]
    assert plan.result.objective == plan.greedy.objective
    assert got.data.sum() == greedy.data.sum() + 1
    assert (
        score(p, got)["weighted_long_baseline_minutes"]
        >= score(p, greedy)["weighted_long_baseline_minutes"]
    )


def test_the_edge_search_leaves_no_desaturation_the_clock_does_not_need(bhex) -> None:  # type: ignore[no-untyped-def]
    # Sgr A* on 2025-03-26: greedy desaturates at 11:59, just before the slew to the 12:25
    # scan, so the clock needs a second at 23:45. Its scans are the best runs of data, so
    # the edge search frees its slews and desaturations: the slew goes first and the one
    # desaturation at 12:00 lasts the day, both phases proven, valid (at the season's 4 s
    # limit: the edge search takes 0.17 of its 0.33 deterministic seconds).
    plan = plan_horizon(PlanRequest(bhex, "SgrA", "2025-03-26", 1.0, time_limit_s=4.0))
    cells, tie = plan.result.phases
    assert cells["status"] == tie["status"] == "OPTIMAL" and plan.valid
    assert tie["edge_search"]["status"] == "OPTIMAL"
    assert plan.greedy.plans[0].desat.sum() == 2 * plan.problems[0].desat_bins
    assert plan.schedules[0].metrics["desaturations"] == 1


def test_a_horizon_proven_without_a_search_reads_no_window_structure(  # type: ignore[no-untyped-def]
    bhex, monkeypatch
) -> None:
    # Two M87* days: both phases proven by bounds known without a search, so the windows'
    # structure (a pass over every constraint; 9 s of a 15 s seven-day plan) is not read.
    from vlbisched.planning import planner

    def unread(*_: object) -> None:
        raise AssertionError("the window structure was read with no window to search")

    monkeypatch.setattr(planner, "_Structure", unread)
    start = datetime(2025, 1, 1, tzinfo=UTC)
    plan = plan_horizon(PlanRequest(bhex, "M87", start, 2.0, validate=False))
    assert [ph["status"] for ph in plan.result.phases] == ["OPTIMAL", "OPTIMAL"]
    assert all("proof" in ph for ph in plan.result.phases)


def test_objectives_compare_without_conversion() -> None:
    a = arrays()
    a.scan_ok[0, 2:12] = a.link_ok[0, 0, 2:12] = True
    for b, c in zip([4, 5, 6, 7], [0, 0, 1, 1], strict=True):
        a.visible[0, b] = a.long[0, b] = True
        a.cell[0, b] = c
    p = tiny(a)
    greedy = greedy_result([p])
    best = solve(p, hints=greedy.plans)
    assert greedy.objective_unit == best.objective_unit == "weighted long-baseline cells"
    assert greedy.objective == best.objective == best.bound == 2.0  # two cells of weight 1
    timed = replace(p, settings=replace(p.settings, objective="time"))
    assert solve(timed).objective_unit == greedy_result([timed]).objective_unit
    assert solve(timed).objective == greedy_result([timed]).objective == 4.0  # minutes


def test_events_make_a_new_problem_and_never_change_one(bhex) -> None:  # type: ignore[no-untyped-def]
    plan = plan_horizon(
        PlanRequest(bhex, "M87", datetime(2025, 1, 1, tzinfo=UTC), 1.0, planner="greedy")
    )
    p = plan.problems[0]
    before = p.link_ok.copy()
    with pytest.raises(ValueError, match="read-only"):
        p.link_ok[0, 0, 0] = True
    outage = tmp_events = load_events_text(
        '[[events]]\nkind = "station_outage"\nstation = "Achaea"\n'
        "start_utc = 2025-01-01T15:30:00Z\nend_utc = 2025-01-01T17:30:00Z\n",
        bhex,
    )
    new, log = apply_events(p, outage)
    assert new is not p and log and tmp_events
    assert (p.link_ok == before).all()
    assert new.link_ok.sum() < p.link_ok.sum()


def load_events_text(text: str, scenario):  # type: ignore[no-untyped-def]
    import tomllib

    from vlbisched.planning.events import _validate

    return _validate(tomllib.loads(text)["events"], "test", scenario, None)


def test_plan_folders_round_trip_and_files_are_typed(tmp_path: Path) -> None:
    theza = load_scenario(THEZA)
    plan = plan_horizon(
        PlanRequest(theza, "M87", datetime(2025, 1, 1, tzinfo=UTC), 1.0, planner="greedy")
    )
    plan.write(tmp_path)
    manifest, schedules = load_plan(tmp_path)
    assert manifest == plan.manifest()
    assert [s.to_file() for s in schedules] == [s.to_file() for s in plan.schedules]
    assert manifest is not None and manifest.verdict is not None and manifest.verdict.valid
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["format"] == "vlbisched-plan" and doc["version"] == 1
    # Unknown keys and wrong types are refused with the field named.
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**doc, "colour": "red"}))
    with pytest.raises(ScheduleFileError, match="colour = 'red': unknown field"):
        read_model(bad, PlanManifest)
    sched = json.loads((tmp_path / "THEZA-A" / "schedule.json").read_text())
    bad.write_text(json.dumps({**sched, "days": "one"}))
    with pytest.raises(ScheduleFileError, match="days"):
        read_model(bad, ScheduleFile)
    bad.write_text(json.dumps([sched]))
    with pytest.raises(ScheduleFileError, match="expected a JSON object"):
        read_model(bad, ScheduleFile)
    bad.write_text(json.dumps({**sched, "state_in": {**sched["state_in"], "x": 1}}))
    with pytest.raises(ScheduleFileError, match=r"state_in.x"):
        read_model(bad, ScheduleFile)


@pytest.mark.parametrize("name", sorted(FORMATS))
def test_schema_command_prints_each_format(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema", name]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["additionalProperties"] is False
    assert "format" in schema["properties"]


def test_tiny_problem_has_the_bins_it_was_given() -> None:
    assert tiny(arrays()).n_bins == NB
    assert np.all(tiny(arrays()).day == 0)


def test_the_validator_catches_a_planner_margin_broken_on_purpose(
    bhex,  # type: ignore[no-untyped-def]
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A sign error in the planner's star-tracker margin lets it plan scans while the
    trackers are blinded; the validator, which shares no margin code, refuses them."""
    import vlbisched.core.constraints as planner_margins

    start = datetime(2025, 4, 9, tzinfo=UTC)  # the Sun in a tracker at roll 0 all day
    honest = plan_horizon(PlanRequest(bhex, "M87", start, 1.0, planner="greedy"))
    assert honest.valid

    def always_clear(craft):  # type: ignore[no-untyped-def]
        def margin(snap, roll):  # type: ignore[no-untyped-def]
            return np.ones(snap.size)

        return margin

    monkeypatch.setattr(planner_margins, "_tracker_margin", always_clear)
    broken = plan_horizon(PlanRequest(bhex, "M87", start, 1.0, planner="greedy"))
    assert broken.violations
    assert {v.rule for _, v in broken.violations} == {"geometry"}
    assert all("star_trackers" in v.message for _, v in broken.violations)
    assert broken.manifest().verdict is not None and not broken.manifest().verdict.valid


def test_each_objective_wins_on_its_own_measure_where_the_budget_binds(
    tmp_path: Path,
) -> None:
    """M87 on 1 January with 4 h of scans: the filled-area objective's plan fills more of
    the (u,v) plane (the filling fraction, counted on the fine grid of the metric), the
    cells objective's holds more weighted long-baseline cells. Neither is proven here, so
    neither follows from the other."""
    budget = "spacecraft.0.operations.daily_budget_h=4"
    out = {}
    for objective in ("cells", "filling"):
        sc = load_scenario(BHEX, [f"planner.objective={objective}", budget])
        plan = plan_horizon(PlanRequest(sc, "M87", "2025-01-01", 1.0, time_limit_s=1.0))
        assert plan.valid
        out[objective] = plan.schedules[0]
    cells, filled = out["cells"], out["filling"]
    # The objective is the pixels the plan's own points fill, recounted from them: a key of
    # the cover is a pixel and its mirror.
    from vlbisched.core.uv import filling_cover

    p = plan.problems[0]
    taken = p.taken(plan.result.plans[0])
    keys = filling_cover(p.u_glambda[taken], p.v_glambda[taken], 100.0)
    assert plan.result.objective == 2 * np.unique(keys[keys >= 0]).size
    assert filled.metrics["uv_filling_fraction"] > cells.metrics["uv_filling_fraction"]
    assert cells.metrics["weighted_cells"] > filled.metrics["weighted_cells"]
    assert filled.solver.objective_unit == "weighted filled (u,v) pixels"
    filled.write(tmp_path / "f")
    record = read_model(tmp_path / "f" / "schedule.json", ScheduleFile)
    assert record.solver.objective_kind == "filling"


def test_a_blackout_from_a_bin_edge_blocks_its_own_bins_only(bhex) -> None:  # type: ignore[no-untyped-def]
    from vlbisched.planning.events import with_blackouts

    lo, hi = datetime(2025, 1, 1, 10, 15, tzinfo=UTC), datetime(2025, 1, 1, 10, 45, tzinfo=UTC)
    sc = with_blackouts(bhex, [(lo, hi)])
    plan = plan_horizon(PlanRequest(sc, "M87", "2025-01-01", 1.0, planner="greedy", validate=False))
    assert np.flatnonzero(plan.problems[0].blocked).tolist() == list(range(615, 645))


def test_a_search_that_finds_nothing_keeps_the_hint_that_holds() -> None:
    # M87 with 4 h of scans is not proven without search; with no time for any, the greedy
    # start (checked against the model) is the plan, not an empty day.
    sc = load_scenario(BHEX, ["spacecraft.0.operations.daily_budget_h=4"])
    request = PlanRequest(sc, "M87", "2025-01-01", 1.0, planner="greedy", validate=False)
    plan = plan_horizon(request)
    result = solve(plan.problems[0], time_limit_s=1e-9, hints=plan.greedy.plans)
    assert result.phases[0]["status"] == "UNKNOWN"
    assert result.status == "FEASIBLE" and result.objective == plan.greedy.objective > 0
