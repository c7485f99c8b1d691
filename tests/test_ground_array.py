"""The ground array as a partner: enough telescopes per data bin, recording blocks with
calibration gaps, and telescopes available on their campaign nights only."""

from __future__ import annotations

from dataclasses import replace
from datetime import timedelta

import numpy as np

from tests.test_planner import NB, arrays, assert_optimal, put_cells, tiny
from vlbisched.core.timeline import compute_timeline
from vlbisched.core.uv import uv_points
from vlbisched.planning.greedy import greedy_plan, greedy_result
from vlbisched.planning.planner import solve
from vlbisched.planning.problem import (
    PlanProblem,
    build_problem,
    calibration_mask,
    legal_scan_bins,
    rest_mask,
    runs,
)
from vlbisched.planning.result import Decisions
from vlbisched.scenario import Scenario, UtcSpan

from .conftest import DAY0


def blocks_hold(p: PlanProblem, d: Decisions) -> bool:
    """The block rules written out on a plan: data between pauses of at least the
    calibration gap spans at most a block; inside a scan, a pause is a handover gap or a
    calibration gap."""
    data = d.data
    rest = rest_mask(p, data)
    for lo, hi in runs(~rest):
        inside = np.flatnonzero(data[lo:hi])
        if inside.size and inside[-1] - inside[0] + 1 > p.record_block_bins:
            return False
    for a, b in runs(d.scan):
        for lo, hi in runs(~data[a:b]):
            if hi - lo > p.handover_bins and hi - lo < p.calibration_bins:
                return False
    return True


def all_open(**kw) -> PlanProblem:  # type: ignore[no-untyped-def]
    a = arrays()
    a.scan_ok[0, :] = a.link_ok[0, 0, :] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    return tiny(a, **kw)


def test_recording_blocks_leave_calibration_gaps_in_the_scans() -> None:
    # Every bin observable, one cell each, a 10-bin minimum scan. Blocks of 4 bins, 2-bin
    # calibration gaps, and the horizon opens with one: 2 + 4 + 2 + 4 + 2 + 4 + 2 + 4 = 24
    # bins hold 16 cells instead of 24, and scans of 10 bins or more hold the gaps.
    assert_optimal(solve(all_open(min_scan_bins=10)), 24.0)
    p = all_open(min_scan_bins=10, record_block_bins=4, calibration_bins=2)
    r = solve(p)
    assert_optimal(r, 16.0)
    d = r.plans[0]
    assert blocks_hold(p, d)
    assert calibration_mask(p, d.scan, d.data).sum() >= 2
    g = greedy_result([p])
    assert g.objective == 16.0 and blocks_hold(p, g.plans[0])
    gaps = calibration_mask(p, g.plans[0].scan, g.plans[0].data)
    assert [(a, b) for a, b in runs(gaps)] == [(6, 8), (12, 14), (18, 20)]


def test_a_new_scan_does_not_skip_the_calibration_gap() -> None:
    # Scans of 2 bins or more: ending a scan for one bin and starting the next is no
    # calibration gap of 3 bins. Blocks of 4 bins need 3-bin pauses, one first:
    # 3 + 4 + 3 + 4 + 3 + 4 + 3 = 24 bins, 12 cells (one-bin pauses would give 20).
    p = all_open(min_scan_bins=2, record_block_bins=4, calibration_bins=3)
    r = solve(p)
    assert_optimal(r, 12.0)
    assert blocks_hold(p, r.plans[0])
    g = greedy_plan(p)
    assert blocks_hold(p, g) and int(g.data.sum()) == 12


def test_a_handover_counts_towards_its_block() -> None:
    # Station A holds bins 0-11, B bins 12-23; a switch takes one bin without data. Blocks
    # of 8 bins, 2-bin calibration gaps, 20-bin minimum scan: a block's clock runs through a
    # handover. After the opening gap (bins 0-1), blocks 2-9 on A and 12-19 on B with the
    # switch in the gap between, then 22-23: 8 + 8 + 2 = 18 data bins; with the switch
    # inside a block, one of its bins would carry no data.
    a = arrays(n_stations=2)
    a.scan_ok[0, :] = True
    a.link_ok[0, 0, :12] = True
    a.link_ok[0, 1, 12:] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    p = tiny(a, min_scan_bins=20, handover_bins=1, record_block_bins=8, calibration_bins=2)
    r = solve(p)
    d = r.plans[0]
    assert blocks_hold(p, d)
    assert_optimal(r, 18.0)
    g = greedy_result([p])
    assert blocks_hold(p, g.plans[0]) and g.objective <= r.objective


def test_the_cell_bound_bridges_calibration_gaps() -> None:
    # Links at bins 0-9 and 14-23 only, a 20-bin minimum scan, no handover gap: without
    # blocks no legal scan exists; with 4-bin calibration gaps (the horizon opening with
    # one, bins 0-3) the scan 4-23 bridges 10-13: 6 + 10 data bins.
    a = arrays()
    a.scan_ok[0, :] = True
    a.link_ok[0, 0, :10] = a.link_ok[0, 0, 14:] = True
    put_cells(a, 0, list(range(NB)), list(range(NB)))
    assert not legal_scan_bins(tiny(a, min_scan_bins=20)).any()
    p = tiny(a, min_scan_bins=20, record_block_bins=10, calibration_bins=4)
    assert legal_scan_bins(p)[0].sum() == 16
    assert_optimal(solve(p), 16.0)


def _with(bhex: Scenario, **mission: object) -> Scenario:
    return bhex.model_copy(update={"mission": bhex.mission.model_copy(update=mission)})


def test_data_only_where_enough_ground_telescopes_see_the_source(m87_day, bhex) -> None:  # type: ignore[no-untyped-def]
    plain = build_problem(m87_day)
    two = build_problem(replace(m87_day, scenario=_with(bhex, min_ground_telescopes=2)))
    seen = two.visible.sum(axis=0)
    linkable = two.link_ok.any(axis=(0, 1))
    # Measured on the reference day: 720 linkable bins, 533 of them with two telescopes.
    assert plain.link_ok.any(axis=(0, 1)).sum() == 720 and linkable.sum() == 533
    assert (seen[linkable] >= 2).all()
    np.testing.assert_array_equal(two.link_ok, plain.link_ok & (seen >= 2))
    d = greedy_plan(two)
    assert d.data.any() and (seen[d.data] >= 2).all()


def test_a_telescope_forms_baselines_on_its_nights_only(bhex: Scenario) -> None:
    night = UtcSpan(start_utc=DAY0 + timedelta(hours=2), end_utc=DAY0 + timedelta(hours=8))
    tels = [
        t.model_copy(update={"available": [night]}) if t.name == "ALMA" else t
        for t in bhex.radio_telescopes
    ]
    sc = bhex.model_copy(update={"radio_telescopes": tels})
    tl = compute_timeline(sc, sc.source("M87"), DAY0, 1.0)
    window = tl.window("ground:ALMA")
    assert window.starts.min() >= 2 * 3600 - 1e-6 and window.ends.max() <= 8 * 3600 + 1e-6
    k = [t.name for t in sc.array].index("ALMA")
    points = uv_points(tl, np.arange(0.0, 86400.0, 600.0))
    outside = (points.t < 2 * 3600) | (points.t >= 8 * 3600)
    assert not points.visible[k][outside].any() and points.visible[k][~outside].any()
    p = build_problem(tl)
    mids = p.bin_start_s + 30.0
    assert not p.visible[k][(mids < 2 * 3600) | (mids >= 8 * 3600)].any()


def test_vex_scans_are_the_recording_blocks() -> None:
    # The reference day's first scan with ALMA gets a 10-min calibration gap in its first
    # link, and ALMA is available only from the next scan on: that scan becomes two VEX
    # scans that leave the gap out, and ALMA records in neither.
    from vlbisched.outputs.exports import _geometry, _plan_scans
    from vlbisched.schedules.schedule import Activity, load_schedule

    from .conftest import ROOT

    s = load_schedule(ROOT / "schedules" / "bhex" / "M87-2025-01-01")
    before = _plan_scans([s], {s.source: _geometry(s)})
    assert len(before) == len(s.of_kind("scan"))  # no recording blocks: one VEX scan each
    i = next(k for k, x in enumerate(before) if "ALMA" in x.entries)
    scan = s.of_kind("scan")[i]
    link = next(a for a in s.of_kind("link") if a.start_s == scan.start_s)
    mid = scan.start_s + 3600.0
    gap = Activity("calibration", mid, mid + 600.0, roll_deg=scan.roll_deg, source=s.source)
    acts = [a for a in s.activities if a is not link]
    acts += [replace(link, end_s=mid), gap, replace(link, start_s=mid + 600.0)]
    second = s.of_kind("scan")[i + 1].start_s
    night = UtcSpan(start_utc=DAY0 + timedelta(seconds=second), end_utc=DAY0 + timedelta(hours=24))
    tels = [
        t.model_copy(update={"available": [night]}) if t.name == "ALMA" else t
        for t in s.scenario.radio_telescopes
    ]
    sc = s.scenario.model_copy(update={"radio_telescopes": tels})
    cut = replace(s, activities=sorted(acts, key=lambda a: a.start_s), scenario=sc)
    after = _plan_scans([cut], {cut.source: _geometry(cut)})
    assert len(after) == len(before) + 1
    first, next_ = after[i], after[i + 1]
    assert (first.start_s, first.end_s) == (scan.start_s, mid)
    assert (next_.start_s, next_.end_s) == (mid + 600.0, scan.end_s)
    assert not any("ALMA" in x.entries for x in after[: i + 2])
    assert any("ALMA" in x.entries for x in after[i + 2 :])


def test_a_day_planned_with_the_ground_array_validates(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # The reference day with two telescopes per data bin and 10-min blocks 2 min apart,
    # through the command line: the plan validates at 1 s, its links are blocks.
    from vlbisched.cli import main
    from vlbisched.schedules.schedule import load_schedule
    from vlbisched.schedules.validate import validate

    from .conftest import BHEX

    sets = [
        "mission.min_ground_telescopes=2",
        "spacecraft.operations.record_block_min=10",
        "spacecraft.operations.calibration_gap_min=2",
    ]
    argv = ["plan", str(BHEX), "--source", "M87", "--start", "2025-01-01", "--time-limit", "4"]
    argv += [x for s in sets for x in ("--set", s)]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    s = load_schedule(tmp_path)
    assert validate(s) == []
    assert s.of_kind("calibration") and s.of_kind("scan")
    assert max(a.duration_s for a in s.of_kind("link")) <= 600.0
