"""Benchmark: plan one BHEX M87* day at 60 s resolution with CP-SAT.

Prints wall time per stage, solver status, objective and proven bound, as medians over runs.
Target: proven optimal (or gap <= 1 %) in under 30 s on a 2-core machine.

    python tools/bench_plan.py [--date 2025-01-01] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from datetime import UTC, datetime
from pathlib import Path

from vlbisched.greedy import greedy_plan
from vlbisched.planner import solve
from vlbisched.problem import build_problem
from vlbisched.scenario import load_scenario
from vlbisched.timeline import compute_timeline

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--date", default="2025-01-01")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "bhex.toml")
    start = datetime.fromisoformat(args.date).replace(tzinfo=UTC)
    stages: dict[str, list[float]] = {}
    result = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        tl = compute_timeline(scenario, scenario.source("M87"), start, 1.0)
        t1 = time.perf_counter()
        problem = build_problem(tl)
        t2 = time.perf_counter()
        greedy = greedy_plan(problem)
        t3 = time.perf_counter()
        result = solve(problem, hint=greedy)
        t4 = time.perf_counter()
        for name, value in [
            ("windows (timeline)", t1 - t0),
            ("plan data (bins, (u,v) cells)", t2 - t1),
            ("greedy baseline", t3 - t2),
            ("CP-SAT, both phases", t4 - t3),
            ("total", t4 - t0),
        ]:
            stages.setdefault(name, []).append(value)
    assert result is not None
    print(
        f"BHEX M87* {args.date}, one day at {scenario.planner.resolution_s:g} s, "
        f"{scenario.planner.workers} workers, median of {args.repeat}:"
    )
    for name, values in stages.items():
        print(f"  {name:<32} {statistics.median(values):8.2f} s")
    print(
        f"  status {result.status}; objective {result.objective:g}, bound {result.bound:g}, "
        f"gap {100 * result.gap:.2f} %"
    )
    for ph in result.phases:
        print(
            f"    phase {ph['objective']}: {ph['status']} {ph['value']:g} "
            f"(bound {ph['bound']:g}) in {ph['solve_time_s']:.2f} s"
        )
    print(
        f"  greedy baseline objective {greedy.objective * 100:g} "
        f"(ratio CP-SAT / greedy {result.objective / max(greedy.objective * 100, 1e-9):.3f})"
    )


if __name__ == "__main__":
    main()
