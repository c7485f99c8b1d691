"""Benchmark: the joint THEZA plan of a week (two spacecraft, M87*, 300 s bins).

Prints the time to build the two timelines and problems, the joint solve's wall time, its
status, objective, bound and gap, what the day-window search added, and the space-space
figures. The solver's limit is deterministic, so the plan is the same on every machine; the
wall time is what varies.

    python tools/bench_joint.py [--days 7] [--time-limit 30] [--repeat 1]
"""

from __future__ import annotations

import argparse
import statistics
import time
from datetime import UTC, datetime
from pathlib import Path

from vlbisched.joint import joint_problems, solve_joint
from vlbisched.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=7.0)
    parser.add_argument("--time-limit", type=float, default=30.0)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "theza.toml")
    start = datetime(2025, 1, 1, tzinfo=UTC)
    builds, solves = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        problems = joint_problems(scenario, scenario.source("M87"), start, args.days)
        t1 = time.perf_counter()
        joint = solve_joint(problems, args.time_limit)
        builds.append(t1 - t0)
        solves.append(time.perf_counter() - t1)
    print(
        f"joint THEZA plan, M87*, {args.days:g} d from {start:%Y-%m-%d}, "
        f"{problems[0].n_bins} bins a spacecraft, deterministic limit {args.time_limit:g} s; "
        f"median of {args.repeat}:"
    )
    print(f"  timelines and problems: {statistics.median(builds):.1f} s")
    print(f"  joint solve:            {statistics.median(solves):.1f} s")
    print(
        f"  {joint.status}: objective {joint.objective:g}, bound {joint.bound:g}, "
        f"gap {100 * joint.gap:.2f} %"
    )
    if joint.search:
        print(
            f"  day-window search: {joint.search['window_passes']:g} windows, "
            f"+{joint.search['window_gain']:g} to the first phase"
        )
    for name, figures in joint.pairs.items():
        print(
            f"  {name}: {figures['space_space_cells']} space-space cells, "
            f"{figures['both_observing_minutes']:g} min with both observing"
        )


if __name__ == "__main__":
    main()
