"""Benchmark: replan the rest of the reference BHEX day after an optical-station outage,
as a repair and from scratch.

Prints, for each method, the median wall time over runs, CP-SAT's deterministic time and
branches (which the machine's load does not change), the status and the whole day's
weighted cells, then what the repair changed. Target: the repair within 1 s of search.

    python tools/bench_replan.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from datetime import UTC, datetime
from pathlib import Path

from vlbisched.operations.replan import Replanned, replan
from vlbisched.planning.events import parse_event
from vlbisched.schedules.schedule import load_schedule

ROOT = Path(__file__).resolve().parents[1]
OUTAGE = (
    '{kind="station_outage", station="Achaea", start_utc=2025-01-01T14:00:00Z, '
    "end_utc=2025-01-01T16:00:00Z}"
)


def work(r: Replanned) -> tuple[float, int]:
    """Deterministic seconds and branches of every solver phase of the replanned part."""
    phases = r.schedule.solver.phases
    det = sum(float(ph.get("deterministic_time_s", 0.0)) for ph in phases)
    return det, sum(int(ph.get("branches", 0)) for ph in phases)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    schedule = load_schedule(ROOT / "schedules" / "bhex" / "M87-2025-01-01")
    events = [parse_event(OUTAGE, schedule.scenario)]
    now = datetime(2025, 1, 1, 8, 0, tzinfo=UTC)
    print(
        f"replan of the BHEX M87* day after an Achaea outage (now 08:00, freeze 2 h), "
        f"median of {args.repeat}; the old day had {schedule.metrics['weighted_cells']:g} "
        "weighted cells"
    )
    last: dict[bool, Replanned] = {}
    for repair in (True, False):
        times, solve = [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = replan(schedule, events, now, 2 * 3600, time_limit_s=6.0, repair=repair)
            times.append(time.perf_counter() - t0)
            solve.append(sum(ph.get("solve_time_s", 0.0) for ph in r.schedule.solver.phases))
        last[repair] = r
        det, branches = work(r)
        print(
            f"  {r.method:<12}  wall {statistics.median(times):6.2f} s "
            f"(search {statistics.median(solve):.2f} s, min {min(times):.2f}, "
            f"max {max(times):.2f}), deterministic {det:.3f} s, {branches} branches, "
            f"{r.schedule.solver.status}, day {r.schedule.metrics['weighted_cells']:g} "
            "weighted cells"
        )
        if r.why:
            print(f"    why: {r.why}")
    rep, scratch = last[True], last[False]
    gain = rep.schedule.metrics["weighted_cells"] - scratch.schedule.metrics["weighted_cells"]
    print(f"  repair minus from scratch: {gain:+g} weighted cells over the day")
    print(f"  {rep.log[-1]}")
    print(
        f"  {len(rep.changes)} changes: "
        + ", ".join(
            f"{c.change} {c.kind}{' ' + c.station if c.station else ''}" for c in rep.changes
        )
    )


if __name__ == "__main__":
    main()
