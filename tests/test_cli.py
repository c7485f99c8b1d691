"""The command line, end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from vlbisched.cli import main

from .conftest import BHEX


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_windows_table(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "windows", BHEX, "--source", "M87", "--start", "2025-01-01")
    assert code == 0
    assert "combined windows (roll plan)" in out
    for name in ("antenna_sun", "star_trackers", "radiator", "downlink:Perth", "ground:ALMA"):
        assert name in out


def test_windows_json_out_and_plots(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "w"
    code, out, _ = run(
        capsys,
        "windows",
        BHEX,
        "--source",
        "SgrA",
        "--start",
        "2025-06-01",
        "--days",
        "0.5",
        "--step",
        "120",
        "--json",
        "--out",
        out_dir,
        "--plot",
        "--set",
        "terminal.gimbal_deg=90",
    )
    assert code == 0
    summary = json.loads(out)
    loss = summary["loss_uv_percent"]
    assert "combined" in loss and "star_trackers" in loss and "downlink_any" in loss
    assert all(0 <= v <= 100 for v in loss.values())
    table = pd.read_csv(out_dir / "windows.csv")
    assert list(table.columns) == [
        "spacecraft",
        "constraint",
        "family",
        "role",
        "station",
        "roll_state",
        "start_utc",
        "end_utc",
        "duration_s",
        "opened_by",
        "closed_by",
    ]
    assert set(table.roll_state.astype(str)) >= {"any", "90", "270", "plan"}  # Sgr A*'s own
    parquet = pd.read_parquet(out_dir / "windows.parquet")
    assert len(parquet) == len(table)
    assert str(parquet.start_utc.dt.tz) == "UTC"
    for png in ("timeline.png", "uv.png"):
        assert (out_dir / png).read_bytes()[:4] == b"\x89PNG"
    assert not list(out_dir.glob(".*.tmp"))


def test_windows_of_several_sources(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # What a station acts on is a source's own windows: a table of each, a source column.
    out_dir = tmp_path / "w"
    args = ["--sources", "M87,3C279", "--start", "2025-03-01", "--days", "0.25", "--step", "300"]
    code, out, _ = run(capsys, "windows", BHEX, *args, "--json", "--out", out_dir, "--plot")
    assert code == 0
    doc = json.loads(out)
    assert [(s["spacecraft"], s["source"]) for s in doc["sources"]] == [
        ("BHEX", "M87"),
        ("BHEX", "3C279"),
    ]
    table = pd.read_csv(out_dir / "windows.csv")
    assert list(table.columns[:3]) == ["spacecraft", "source", "constraint"]
    assert list(table.source.unique()) == ["M87", "3C279"]
    parquet = pd.read_parquet(out_dir / "windows.parquet")
    assert len(parquet) == len(table)
    for name in ("M87", "3C279"):
        for png in (f"timeline-{name}.png", f"uv-{name}.png"):
            assert (out_dir / png).read_bytes()[:4] == b"\x89PNG"
            assert str(out_dir / png) in doc["files"]
    assert not (out_dir / "timeline.png").exists()
    code, out, _ = run(capsys, "windows", BHEX, *args)
    assert code == 0
    assert "BHEX: M87 from" in out and "BHEX: 3C279 from" in out
    assert out.count("combined windows (roll plan)") == 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--source", "M88", "--start", "2025-01-01"], "unknown source 'M88'"),
        (["--source", "M87", "--start", "2025-13-01"], "--start '2025-13-01': expected a UTC date"),
        (["--source", "M87", "--start", "2070-01-01"], "outside the shipped JPL DE421"),
        (
            ["--source", "M87", "--start", "2025-01-01", "--set", "terminal.gimbal_deg=-5"],
            "spacecraft.0.terminal.gimbal_deg = -5: Input should be greater than or equal to 0",
        ),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str], message: str
) -> None:
    out_dir = tmp_path / "never"
    code, _, err = run(capsys, "windows", BHEX, *args, "--out", out_dir)
    assert code == 2
    assert err.count("\n") == 1 and message in err and err.startswith("vlbisched: error:")
    assert not out_dir.exists()


def test_bad_numbers_are_rejected_by_the_parser(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["windows", str(BHEX), "--source", "M87", "--start", "2025-01-01", "--days", "-1"])
    assert info.value.code == 2
    assert "--days must be positive" in capsys.readouterr().err
