"""Schedules end to end: the reference day, the files, and the validator on broken plans."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

from vlbisched.cli import main
from vlbisched.schedules.schedule import ACTIVITY_COLUMNS, Activity, Schedule, load_schedule
from vlbisched.schedules.validate import validate

from .conftest import BHEX, ROOT

REFERENCE = ROOT / "schedules" / "bhex" / "M87-2025-01-01"
STABLE = ACTIVITY_COLUMNS


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    code = main(["plan", str(BHEX), "--source", "M87", "--date", "2025-01-01", "--out", str(out)])
    assert code == 0
    return out


def _stable(activities: list[dict]) -> list[dict]:
    return [{k: a.get(k) for k in STABLE} for a in activities]


def test_reference_day_is_reproduced(planned: Path) -> None:
    new = json.loads((planned / "BHEX" / "schedule.json").read_text())
    ref = json.loads((REFERENCE / "BHEX" / "schedule.json").read_text())
    assert _stable(new["activities"]) == _stable(ref["activities"])
    assert new["metrics"] == ref["metrics"]
    sv, ref_sv = new["solver"], ref["solver"]
    for key in ("status", "objective", "bound", "gap"):
        assert sv[key] == ref_sv[key], key
    assert sv["objective"] <= sv["bound"]
    # Both phases are proven with no search: the start reaches the cell bound, and its
    # data, slews and desaturations reach the tie-break's bound.
    cells, tie = sv["phases"]
    assert cells["status"] == "OPTIMAL" and cells["value"] == cells["bound"]
    assert tie["status"] == "OPTIMAL" and tie["value"] == tie["bound"] and tie["gap"] == 0
    assert "proof" in tie and "branches" not in tie
    kinds = {a["kind"] for a in new["activities"]}
    assert {"scan", "link", "desaturation"} <= kinds
    for a in new["activities"]:
        assert {"kind", "start_utc", "end_utc", "duration_s"} <= set(a)
    table = pd.read_csv(planned / "BHEX" / "schedule.csv")
    assert len(table) == len(new["activities"])


def test_cp_sat_scores_at_least_the_greedy_plan(planned: Path, tmp_path: Path) -> None:
    code = main(
        [
            "plan",
            str(BHEX),
            "--source",
            "M87",
            "--date",
            "2025-01-01",
            "--planner",
            "greedy",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    greedy = json.loads((tmp_path / "BHEX" / "schedule.json").read_text())["metrics"]
    best = json.loads((planned / "BHEX" / "schedule.json").read_text())["metrics"]
    assert best["weighted_cells"] >= greedy["weighted_cells"]
    assert validate(load_schedule(tmp_path)) == []


def test_validator_accepts_the_plan(planned: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(planned / "BHEX" / "schedule.json")]) == 0
    assert "valid:" in capsys.readouterr().out


def _with(s: Schedule, activities: list[Activity]) -> Schedule:
    return replace(s, activities=sorted(activities, key=lambda a: a.start_s))


def _rules(s: Schedule) -> set[str]:
    return {v.rule for v in validate(s)}


def test_validator_catches_each_kind_of_break(planned: Path) -> None:
    s = load_schedule(planned)
    acts = s.activities
    scans = [a for a in acts if a.kind == "scan"]
    first = scans[0]
    others = [a for a in acts if a is not first]
    ops = s.scenario.spacecraft[0].operations

    # A scan stretched 3 hours past its window's end.
    longer = replace(first, end_s=first.end_s + 3 * 3600)
    assert "geometry" in _rules(_with(s, [*others, longer]))
    # A scan shorter than the minimum.
    short = replace(first, end_s=first.start_s + 60 * ops.min_scan_min / 2)
    assert "scan_length" in _rules(_with(s, [*others, short]))
    # A desaturation in the middle of a scan.
    mid = 0.5 * (first.start_s + first.end_s)
    assert "overlap" in _rules(_with(s, [*acts, Activity("desaturation", mid, mid + 900)]))
    # A roll change between scans without a slew.
    flipped = replace(scans[1], roll_deg=(scans[1].roll_deg + 180) % 360)
    assert "slew" in _rules(_with(s, [a for a in acts if a is not scans[1]] + [flipped]))
    # Desaturations dropped: the spacing rule fails.
    assert "desat" in _rules(_with(s, [a for a in acts if a.kind != "desaturation"]))
    # Two links of different stations with no re-acquisition gap.
    link = next(a for a in acts if a.kind == "link")
    split = 0.5 * (link.start_s + link.end_s)
    other = next(n for n in ("Perth", "LaSilla", "Haleakala", "Achaea") if n != link.station)
    pair = [replace(link, end_s=split), replace(link, start_s=split, station=other)]
    assert "handover" in _rules(_with(s, [a for a in acts if a is not link] + pair))
    # The daily budget exceeded: a tight budget makes the plan too long.
    tight = s.scenario.model_copy(
        update={
            "spacecraft": [
                s.scenario.spacecraft[0].model_copy(
                    update={"operations": ops.model_copy(update={"daily_budget_h": 1.0})}
                )
            ]
        }
    )
    assert "budget" in _rules(replace(s, scenario=tight))
    # A blackout across a scan.
    blk = Activity("blackout", first.start_s + 60, first.start_s + 600, label="blackout")
    assert "blackout" in _rules(_with(s, [*acts, blk]))


def test_validate_command_reports_violations(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads((planned / "BHEX" / "schedule.json").read_text())
    data["activities"] = [a for a in data["activities"] if a["kind"] != "desaturation"]
    broken = tmp_path / "schedule.json"
    broken.write_text(json.dumps(data))
    assert main(["validate", str(broken)]) == 1
    out = capsys.readouterr().out
    assert "desaturation" in out and "violation(s)" in out
    (tmp_path / "bad.json").write_text("{")
    assert main(["validate", str(tmp_path / "bad.json")]) == 2
    assert "not valid JSON" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"spacecraft": "BHEX-2"}, "unknown spacecraft 'BHEX-2'"),
        ({"source": "Vega"}, "unknown source 'Vega'"),
        ({"resolution_s": None}, "resolution_s: required field is missing"),
    ],
)
def test_a_schedule_file_that_does_not_fit_its_scenario_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: dict, message: str
) -> None:
    data = json.loads((REFERENCE / "BHEX" / "schedule.json").read_text())
    for key, value in change.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    bad = tmp_path / "schedule.json"
    bad.write_text(json.dumps(data))
    assert main(["validate", str(bad)]) == 2
    assert message in capsys.readouterr().err


def test_an_unfinished_phase_gives_its_own_gap() -> None:
    from vlbisched.outputs.summary import _phase_state

    assert _phase_state({"status": "OPTIMAL", "gap": 0.0}) == "OPTIMAL"
    assert _phase_state({"status": "FEASIBLE", "gap": 0.0016}).endswith("0.16 % from its bound)")
    # A tiny gap is not rounded away into a FEASIBLE beside 0.00 %.
    assert "0.004 %" in _phase_state({"status": "FEASIBLE", "gap": 4e-5})
    assert _phase_state({"status": "FEASIBLE"}) == "FEASIBLE (unfinished)"
    # A bound of 0 (a day with no data to take: the tie-break counts slews and
    # desaturations only) has no meaningful share: the distance itself.
    empty = {"status": "FEASIBLE", "value": -3.0, "bound": 0.0, "gap": 3.0}
    assert _phase_state(empty) == "FEASIBLE (unfinished, 3 below its bound of 0)"
    assert _phase_state({**empty, "bound": -0.0}) == _phase_state(empty)  # not "-0"
