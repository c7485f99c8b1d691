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

from vlbisched.pipeline import PlanRequest, plan_horizon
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
    walls, solves = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        request = PlanRequest(
            scenario, "M87", start, args.days, time_limit_s=args.time_limit, validate=False
        )
        plan = plan_horizon(request)
        walls.append(time.perf_counter() - t0)
        solves.append(plan.result.solve_time_s)
    result = plan.result
    print(
        f"joint THEZA plan, M87*, {args.days:g} d from {start:%Y-%m-%d}, "
        f"{plan.problems[0].n_bins} bins a spacecraft, deterministic limit {args.time_limit:g} s; "
        f"median of {args.repeat}:"
    )
    print(f"  whole pipeline (timelines to schedules): {statistics.median(walls):.1f} s")
    print(f"  joint solve:                             {statistics.median(solves):.1f} s")
    print(
        f"  {result.status}: objective {result.objective:g} {result.objective_unit}, "
        f"bound {result.bound:g}, gap {100 * result.gap:.2f} %; greedy {plan.greedy.objective:g}"
    )
    for ph in result.phases:
        figures = ""
        if "gap" in ph:
            figures = f" {ph['value']:.6g} (bound {ph['bound']:.6g}, gap {100 * ph['gap']:.2f} %)"
        print(f"    phase {ph['objective']}: {ph['status']}{figures} {ph.get('search', '')}")
    for pair in result.pairs:
        print(
            f"  {pair.a}-{pair.b}: {pair.space_space_cells} space-space cells, "
            f"{pair.both_observing_minutes:g} min with both observing"
        )


if __name__ == "__main__":
    main()
