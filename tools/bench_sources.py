"""Benchmark: one BHEX day of several sources against each of them alone.

Plans each source on its own, then all of them in one plan (the planner choosing the source
bin by bin), and prints per plan the scan hours, the objective, status, bound and gap, the
wall time and CP-SAT's deterministic time (which does not depend on the machine's load), as
medians over runs, and the most data time worth something that any plan could take: each
source alone, and all of them (the union of their legal data bins, within the budget). Target:
the several-source plan uses more scan time than any source alone (unless one alone already
takes every such bin of them all, as on 2025-03-01) and is proven optimal in at most 10 s.

    python tools/bench_sources.py [--sources M87,SgrA,3C279,3C273] [--date 2025-03-01]
                                  [--repeat 3] [--time-limit S]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from vlbisched.pipeline import PlanRequest, plan_horizon
from vlbisched.planning.problem import data_reach
from vlbisched.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def run(scenario: Any, sources: str, date: str, repeat: int, limit: float | None) -> dict[str, Any]:
    walls, det = [], []
    plan = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        plan = plan_horizon(
            PlanRequest(scenario, sources, date, 1.0, time_limit_s=limit, power_cost=False)
        )
        walls.append(time.perf_counter() - t0)
        det.append(sum(ph.get("deterministic_time_s") or 0.0 for ph in plan.result.phases))
    assert plan is not None
    s = plan.schedules[0]
    per_source: dict[str, float] = {}
    for a in s.of_kind("scan"):
        per_source[a.source or ""] = per_source.get(a.source or "", 0.0) + a.duration_s / 3600
    return {
        "plan": plan,
        "wall_s": statistics.median(walls),
        "deterministic_s": statistics.median(det),
        "scan_h": s.metrics["scan_hours"],
        "data_h": s.metrics["data_hours"],
        "slews": s.metrics["slews"],
        "per_source": per_source,
        "valid": plan.valid,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", default="M87,SgrA,3C279,3C273")
    parser.add_argument("--date", default="2025-03-01")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--time-limit", type=float, default=None)
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "bhex.toml")
    names = args.sources.split(",")
    print(
        f"BHEX {args.date}, one day at {scenario.planner.resolution_s:g} s, "
        f"{scenario.planner.workers} worker(s), daily budget "
        f"{scenario.spacecraft[0].operations.daily_budget_h:g} h, median of {args.repeat}:"
    )
    rows = [(n, run(scenario, n, args.date, args.repeat, args.time_limit)) for n in names]
    rows.append(
        (args.sources, run(scenario, args.sources, args.date, args.repeat, args.time_limit))
    )
    for label, r in rows:
        res = r["plan"].result
        split = ", ".join(f"{k} {v:.2f} h" for k, v in r["per_source"].items()) or "no scan"
        print(
            f"  {label:24s} {r['scan_h']:5.2f} h scans ({split}), {r['slews']} slews; "
            f"{res.status} {res.objective:g} / bound {res.bound:g} {res.objective_unit} "
            f"(gap {100 * res.gap:.1f} %, greedy {r['plan'].greedy.objective:g}); "
            f"{r['wall_s']:.1f} s wall, {r['deterministic_s']:.2f} s deterministic; "
            f"valid {r['valid']}"
        )
    p = rows[-1][1]["plan"].problems[0]
    reach = data_reach(p)
    hours = p.resolution_s / 3600

    def most(mask: np.ndarray) -> float:
        days = np.unique(p.day).tolist()
        return hours * sum(min(int(mask[p.day == d].sum()), p.budget_for(d)) for d in days)

    alone = ", ".join(f"{n} {most(reach[i]):.2f} h" for i, n in enumerate(names))
    print(
        f"  most data time worth something (legal scan, some (u,v) point), within the budget: "
        f"{alone}; all together {most(reach.any(axis=0)):.2f} h"
    )
    best_alone = max(r["scan_h"] for _, r in rows[:-1])
    best_value = max(r["plan"].result.objective for _, r in rows[:-1])
    joint = rows[-1][1]
    ratio = joint["plan"].result.objective / max(best_value, 1e-9)
    print(
        f"  several sources: {joint['scan_h']:.2f} h of scans against {best_alone:.2f} h for the "
        f"best single source ({joint['data_h']:.2f} h of data against "
        f"{max(r['data_h'] for _, r in rows[:-1]):.2f} h); objective ratio to the best single "
        f"source {ratio:.3f}"
    )


if __name__ == "__main__":
    main()
