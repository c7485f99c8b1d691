"""Benchmark: a 120-day BHEX M87* season, planned day by day with the state carried.

Prints wall time, the median and slowest day, and how many days were proven optimal.
With ``--workers 2`` (the default) a second process validates each day while the next is
planned. Target: 2 minutes on a 2-core machine.

    python tools/bench_season.py [--days 120] [--time-limit 4] [--workers 2]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

from vlbisched.operations.season import run_season
from vlbisched.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=int, default=120)
    parser.add_argument("--time-limit", type=float, default=4.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "bhex.toml")
    start = datetime(2025, 1, 1, tzinfo=UTC)
    end = start + timedelta(days=args.days - 1)
    stamps: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        table = run_season(
            scenario,
            scenario.source("M87"),
            start,
            end,
            out,
            args.time_limit,
            progress=False,
            on_day=lambda _: stamps.append(time.perf_counter()),
            workers=args.workers,
        )
        total = time.perf_counter() - t0
    per_day = [b - a for a, b in zip([t0, *stamps[:-1]], stamps, strict=True)]
    print(
        f"BHEX M87* season, {args.days} days from {start:%Y-%m-%d}, "
        f"{args.time_limit:g} s solver limit a day, {args.workers} process(es):"
    )
    print(f"  wall time                 {total:8.1f} s ({total / 60:.1f} min)")
    # With a second process, days are reported as their checks finish: the mean is the rate.
    print(
        f"  per day: mean {total / len(per_day):.2f} s, median {statistics.median(per_day):.2f} s, "
        f"slowest {max(per_day):.2f} s"
    )
    print(f"  days proven optimal       {(table.status == 'OPTIMAL').sum():5d} of {len(table)}")
    print(f"  first phase optimal       {(table.gap == 0).sum():5d} of {len(table)}")
    print(
        f"  {table.objective_unit.iloc[0]}: CP-SAT {table.objective.sum():g}, "
        f"greedy {table.greedy_objective.sum():g}"
    )
    print(f"  days valid at 1 s         {int(table.valid.sum()):5d} of {len(table)}")


if __name__ == "__main__":
    main()
