"""The HTML report: self-contained, its sections in the order an operations team reads them,
and it renders in headless Chromium with every image and nothing blank where it matters."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from datetime import UTC, datetime, timedelta
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from vlbisched.cli import main
from vlbisched.outputs.report import _verdict
from vlbisched.outputs.summary import field_metrics_line
from vlbisched.schedules.files import PlanManifest, Verdict, read_model, scenario_sha256
from vlbisched.schedules.schedule import load_plan

from .conftest import ROOT

REFERENCE = ROOT / "schedules" / "bhex" / "M87-2025-01-01"
WINDOW = (1400, 2400)  # CSS pixels: the verdict and the Gantt lie within
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--force-device-scale-factor=1",
    f"--window-size={WINDOW[0]},{WINDOW[1]}",
    "--virtual-time-budget=5000",
]
SECTIONS = ["verdict", "plan", "gantt", "solver", "constraints", "stations", "provenance"]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "report.html"
    assert main(["report", str(REFERENCE), "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def joint_report(tmp_path_factory: pytest.TempPathFactory, theza_joint_day: Path) -> Path:
    out = tmp_path_factory.mktemp("report") / "joint.html"
    assert main(["report", str(theza_joint_day), "-o", str(out)]) == 0
    return out


def _self_contained(text: str) -> None:
    # No external resources: every src and href is inline data.
    for ref in re.findall(r'(?:src|href)="([^"]+)"', text):
        assert ref.startswith("data:"), ref
    assert "http://" not in text and "https://" not in text


def _section(text: str, ident: str) -> str:
    start = text.index(f'<section id="{ident}">')
    return text[start : text.index("</section>", start)]


def test_report_sections_in_reading_order(report: Path) -> None:
    text = report.read_text()
    _self_contained(text)
    where = [text.index(f'<section id="{s}">') for s in SECTIONS]
    assert where == sorted(where) and where[0] == text.index("<section")  # verdict first
    verdict = _section(text, "verdict")
    assert 'class="verdict valid"' in verdict and "recorded in plan.json" in verdict
    # Each solver phase, then the overall figures, as the manifest holds them.
    manifest = read_model(REFERENCE / "plan.json", PlanManifest)
    solver = _section(text, "solver")
    assert solver.count("<tr>") == 1 + len(manifest.solver.phases) + 1
    for phase in manifest.solver.phases:
        assert html_text(phase["objective"]) in solver
    # The field's (u,v) metrics of the plan's one source, as the plan text has them.
    _, (one,) = load_plan(REFERENCE)
    line = html_text(field_metrics_line(one.metrics))
    assert f"<td>(u,v) field</td><td>{line}</td>" in _section(text, "plan")
    # The constraint summary is the one `windows` prints.
    constraints = _section(text, "constraints")
    assert "bhex / BHEX: M87 from 2025-01-01T00:00:00Z" in constraints
    assert "combined windows (roll plan)" in constraints
    # Per-station tables from the station-table code: every station of the scenario.
    _, (schedule,) = load_plan(REFERENCE)
    stations = _section(text, "stations")
    for st in [*schedule.scenario.optical_stations, *schedule.scenario.array]:
        assert f"<h3>{st.name}" in stations
    assert "VEX scans" in stations and "max_elevation_utc" in stations
    # Provenance: the reference plan.json records the command that made it.
    prov = _section(text, "provenance")
    assert scenario_sha256(schedule.scenario.model_dump(mode="json")) in prov
    assert "vlbisched plan" in prov and "--source M87" in prov
    # Figures: the Gantt, windows over activities, (u,v) and battery.
    assert len(re.findall(r'<img [^>]*src="data:image/png;base64,', text)) == 4


def html_text(s: str) -> str:
    import html

    return html.escape(s)


def test_joint_report_has_each_spacecraft_the_joint_figures_and_provenance(
    joint_report: Path, theza_joint_day: Path
) -> None:
    text = joint_report.read_text()
    _self_contained(text)
    assert '<section id="joint">' in text
    assert "<h2>THEZA-A</h2>" in text and "<h2>THEZA-B</h2>" in text
    assert "space-space cells" in text and "(space-space)" not in text  # figures are images
    # Gantt per spacecraft, joint (u,v) and data taking, per spacecraft windows and battery.
    assert len(re.findall(r'<img [^>]*src="data:image/png;base64,', text)) == 2 + 2 + 2 * 2
    manifest = read_model(theza_joint_day / "plan.json", PlanManifest)
    rec = manifest.provenance
    assert rec is not None and rec.command is not None
    assert rec.command.startswith("vlbisched plan ") and "--plot" in rec.command
    assert datetime.now(UTC) - rec.created_utc < timedelta(hours=6)
    _, plans = load_plan(theza_joint_day)
    assert rec.scenario_sha256 == scenario_sha256(plans[0].scenario.model_dump(mode="json"))
    prov = _section(text, "provenance")
    assert rec.scenario_sha256 in prov and html_text(rec.command) in prov
    assert "warning" not in prov
    # plan --plot wrote each spacecraft's windows-over-activities figure, and the joint (u,v).
    for png in ("uv.png", "THEZA-A/timeline.png", "THEZA-B/timeline.png"):
        assert (theza_joint_day / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_verdict_reads_the_manifest_or_checks_again() -> None:
    manifest, plans = load_plan(REFERENCE)
    assert manifest is not None
    bad = manifest.model_copy(
        update={"verdict": Verdict(valid=False, violations=2, first="BHEX: radiator at X")}
    )
    text = _verdict(bad, plans, revalidate=False)
    assert 'class="verdict invalid"' in text and "2 violation(s)" in text and "radiator" in text
    # Checked again, the reference plan is valid whatever its manifest says.
    text = _verdict(bad, plans, revalidate=True)
    assert 'class="verdict valid"' in text and "checked again" in text


def _chromium() -> str:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing; .ci/run installs the Debian package")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return browser


def _run(browser: str, page: Path, profile: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *extra, page.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


@pytest.mark.parametrize("which", ["report", "joint_report"])
def test_report_renders_in_headless_chromium(
    which: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    page: Path = request.getfixturevalue(which)
    browser = _chromium()
    dom = _run(browser, page, tmp_path / "profile", "--dump-dom").stdout
    loaded = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert loaded is not None, dom[:500]
    ok, total = map(int, loaded.groups())
    assert total >= 4 and ok == total
    for ident in SECTIONS:
        assert f'<section id="{ident}">' in dom


def test_report_screenshot_shows_the_verdict_and_the_gantt(report: Path, tmp_path: Path) -> None:
    """The page as a browser draws it: the verdict banner is there and green, the Gantt's
    region holds a drawn figure, not a blank."""
    browser = _chromium()
    dom = _run(browser, report, tmp_path / "profile", "--dump-dom").stdout
    found = re.search(r"data-layout=\"([^\"]+)\"", dom)
    assert found is not None, dom[:500]
    layout = json.loads(found.group(1).replace("&quot;", '"'))
    shot = tmp_path / "shot.png"
    _run(browser, report, tmp_path / "profile", f"--screenshot={shot}")
    image = plt.imread(shot)[..., :3]
    assert image.shape[:2] == (WINDOW[1], WINDOW[0])
    for ident in ("verdict", "gantt"):
        top, height = layout[ident]
        assert top + height <= WINDOW[1], f"{ident} lies below the screenshot"
        region = image[top : top + height]
        ink = (region < 0.9).any(axis=2).mean()  # share of pixels that are not near white
        assert region.std() > 0.05 and ink > 0.02, (ident, region.std(), ink)
    top, height = layout["verdict"]
    banner = image[top : top + height]
    green = (banner[..., 1] > banner[..., 0] + 0.2) & (banner[..., 1] > banner[..., 2] + 0.2)
    assert green.mean() > 0.2  # the valid banner, drawn
    # The Gantt's figure spans the page: drawn pixels reach past 80 % of the width.
    top, height = layout["gantt"]
    cols = np.flatnonzero((image[top : top + height] < 0.9).any(axis=(0, 2)))
    assert cols.max() - cols.min() > 0.8 * min(WINDOW[0], 1400)


def test_report_command_passes_revalidate(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import vlbisched.outputs.report as report_module

    seen: dict[str, object] = {}

    def fake(plan: Path, path: Path, revalidate: bool = False) -> Path:
        seen.update(plan=plan, revalidate=revalidate)
        return path

    monkeypatch.setattr(report_module, "write_plan_report", fake)
    out = tmp_path / "r.html"
    assert main(["report", str(REFERENCE), "-o", str(out), "--revalidate"]) == 0
    assert seen == {"plan": REFERENCE, "revalidate": True}
    assert main(["report", str(REFERENCE), "-o", str(out)]) == 0
    assert seen["revalidate"] is False
