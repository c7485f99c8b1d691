"""Command line: ``vlbisched <command> SCENARIO ...``.

Errors in the input (scenario, dates, names) print one line, ``vlbisched: error: ...``, and
exit with status 2; no traceback and no partial output.
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
import json
import math
import os
import shlex
import sys
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from vlbisched.core.ephemeris import DE421_FIRST, DE421_LAST, parse_iso_utc
from vlbisched.errors import UsageError, VlbischedError
from vlbisched.scenario import Scenario, ScenarioError, load_scenario

__all__ = ["main"]


def parse_utc(text: str, flag: str) -> datetime:
    try:
        return parse_iso_utc(text)
    except ValueError:
        raise UsageError(
            f"{flag} {text!r}: expected a UTC date or time such as 2025-01-01 or 2025-01-01T06:00"
        ) from None


#: no horizon is longer than the shipped ephemeris (JPL DE421)
MAX_DAYS = math.floor((DE421_LAST - DE421_FIRST).total_seconds() / 86400.0)


def positive_int(flag: str) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{flag} must be a whole number, got {text!r}"
            ) from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{flag} must be 1 or more, got {text}")
        return value

    return parse


def positive(flag: str, most: float = math.inf, unit: str = "") -> Any:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{flag} must be a finite number, got {text}")
        if not value > 0:
            raise argparse.ArgumentTypeError(f"{flag} must be positive, got {text}")
        if value > most:
            raise argparse.ArgumentTypeError(f"{flag} {text}: at most {most:g}{unit}")
        return value

    return parse


DAYS = positive("--days", MAX_DAYS, " (the span of the shipped JPL DE421 ephemeris)")


class Parser(argparse.ArgumentParser):
    """Usage errors in one line, like every other error, with where to find help."""

    def error(self, message: str) -> Any:
        self.exit(2, f"vlbisched: error: {message} (see {self.prog} --help)\n")


class _HelpFormatter(argparse.HelpFormatter):
    """Appends an option's default to its help, unless the help says it already or there is
    none to show (a flag, a required option, or a default the help explains)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        shown = action.default not in (None, False, [], argparse.SUPPRESS)
        if "default" in text or action.required or not action.option_strings or not shown:
            return text
        return f"{text} (default: %(default)s)"


def _command(sub: Any, name: str, summary: str) -> argparse.ArgumentParser:
    """A subcommand whose --help opens with its one-line summary and shows defaults."""
    p: argparse.ArgumentParser = sub.add_parser(
        name, help=summary, description=summary, formatter_class=_HelpFormatter
    )
    return p


# One flag name per meaning across commands; the older names stay as aliases.
START_FLAGS = ("--start", "--date", "--from")
END_FLAGS = ("--end", "--to")
OUT_FLAGS = ("-o", "--out")
SCHEDULE_HELP = "schedule.json, or the directory of a plan (one spacecraft's or a joint one)"


def _start(p: argparse.ArgumentParser, example: str, what: str = "UTC start") -> None:
    p.add_argument(
        *START_FLAGS, dest="start", required=True, metavar="UTC", help=f"{what}, e.g. {example}"
    )


def _end(p: argparse.ArgumentParser, example: str) -> None:
    p.add_argument(
        *END_FLAGS, dest="end", required=True, metavar="UTC", help=f"last day, e.g. {example}"
    )


def _out(p: argparse.ArgumentParser, text: str, *aliases: str, required: bool = False) -> None:
    p.add_argument(
        *OUT_FLAGS, *aliases, dest="out", type=Path, required=required, default=None, help=text
    )


def _sources(p: argparse.ArgumentParser, several: str, one_craft: bool = True) -> None:
    """--source or --sources, one of them required (``one_craft``: several sources are
    planned for one spacecraft)."""
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--source", help="source name, e.g. M87 (no default: give --source or --sources)"
    )
    craft = "one spacecraft; " if one_craft else ""
    which.add_argument(
        "--sources",
        metavar="A,B,...",
        help=f"{several} ({craft}no default: give --source or --sources)",
    )


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="scenario file, e.g. scenarios/bhex.toml")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override a scenario field, e.g. --set terminal.gimbal_deg=80 (repeatable; "
        "default: none)",
    )


def _sky_map(p: argparse.ArgumentParser, step_flag: str, step_s: float, files: str) -> None:
    """The options of the commands that sample the sky over a span (place, allsky): the
    scenario and its overrides, the sampling step, and a folder for the ``files`` written."""
    _common(p)
    p.add_argument(step_flag, type=positive(step_flag), default=step_s, help="sampling step in s")
    _out(p, f"write {files} to this directory (default: print only)")


def _run_flags(p: argparse.ArgumentParser, unit: str) -> None:
    """Planner, restart and progress flags of the resumable runs (season, sweep)."""
    p.add_argument(
        "--planner",
        choices=["cp-sat", "greedy"],
        default="cp-sat",
        help="planner of every day (default cp-sat)",
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help=f"start --out afresh: remove what an earlier run wrote there (finished {unit}s "
        "are otherwise kept and reused when the inputs are the same)",
    )
    p.add_argument(
        "--quiet",
        "--no-progress",
        dest="quiet",
        action="store_true",
        help="no progress bar on stderr (none is drawn when stderr is not a terminal)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="vlbisched",
        description="Constraint windows and observing schedules for space VLBI telescopes.",
        epilog="vlbisched COMMAND --help shows a command's options and their defaults.",
    )
    from vlbisched.schedules.files import package_version

    parser.add_argument("--version", action="version", version=f"vlbisched {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    w = _command(sub, "windows", "windows of every constraint, combined, and (u,v) loss")
    _common(w)
    _sources(
        w,
        "several sources, e.g. M87,3C279: each one's windows in turn, a source column in "
        "windows.csv, timeline-SOURCE.png and uv-SOURCE.png",
        one_craft=False,
    )
    w.add_argument("--spacecraft", default=None, help="one spacecraft (default: each in turn)")
    _start(w, "2025-01-01 or 2025-01-01T06:00")
    w.add_argument("--days", type=DAYS, default=1.0, help="length in days")
    w.add_argument(
        "--step",
        type=positive("--step"),
        default=None,
        help="sampling step in s (default: the scenario's timeline.step_s)",
    )
    _out(
        w,
        "write windows.csv and windows.parquet (and plots) to this directory (default: print only)",
    )
    w.add_argument("--json", action="store_true", help="print a machine-readable summary")
    w.add_argument(
        "--plot",
        action="store_true",
        help="save timeline.png and uv.png (to --out, else ./windows-SCENARIO-SOURCE-DATE/)",
    )
    w.set_defaults(func=cmd_windows)

    p = _command(sub, "plan", "plan scans, slews, desaturations and links (CP-SAT)")
    _common(p)
    _sources(
        p,
        "several sources, e.g. M87,SgrA,3C279: the planner picks one bin by bin, changing "
        "source by an eigen-axis slew",
    )
    p.add_argument(
        "--spacecraft",
        default=None,
        help="plan this spacecraft alone (default: all of a scenario's spacecraft, jointly)",
    )
    _start(p, "2025-01-01 or 2025-01-01T06:00")
    p.add_argument("--days", type=DAYS, default=1.0, help="length in days")
    _out(p, "output directory (default: plans/SCENARIO/SOURCE-DATE/)")
    p.add_argument(
        "--planner",
        choices=["cp-sat", "greedy"],
        default="cp-sat",
        help="CP-SAT seeded with the greedy plan, or the greedy plan alone",
    )
    p.add_argument(
        "--time-limit",
        type=positive("--time-limit"),
        default=None,
        help="solver time limit in s (default: the scenario's planner.time_limit_s)",
    )
    p.add_argument(
        "--blackout",
        action="append",
        default=[],
        metavar="START/END",
        help="an extra blackout, e.g. 2025-01-01T06:00/2025-01-01T07:30 (repeatable; "
        "default: the scenario's only)",
    )
    p.add_argument("--json", action="store_true", help="print schedule.json to stdout too")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar on stderr (none is drawn when stderr is not a terminal)",
    )
    p.add_argument(
        "--plot",
        action="store_true",
        help="also write each spacecraft's timeline.png, uv.png and battery.png "
        "(a joint plan: one uv.png of all; several sources: timeline-SOURCE.png and "
        "uv-SOURCE.png of each)",
    )
    p.set_defaults(func=cmd_plan)

    pw = _command(sub, "power", "daily solar power, eclipses and sustainable observing")
    _common(pw)
    _sources(
        pw,
        "several sources, e.g. M87,3C279: a table of each, as if pointed at it all day (a "
        "source column in power.csv); a plan that shares a day between them draws on each "
        "for the time it spends there, and plan --sources gives that plan's battery",
        one_craft=False,
    )
    _start(pw, "2025-01-01")
    pw.add_argument("--days", type=DAYS, default=30.0, help="number of days")
    pw.add_argument("--spacecraft", default=None, help="one spacecraft (default: each in turn)")
    _out(pw, "also write power.csv to this directory (default: print only)")
    pw.set_defaults(func=cmd_power)

    se = _command(sub, "season", "plan day after day, carrying the state (resumable)")
    _common(se)
    _sources(
        se,
        "several sources each day, e.g. M87,3C279, the source held carried from day to day "
        "with the roll",
    )
    _start(se, "2025-01-01", "first day")
    _end(se, "2025-04-30")
    se.add_argument(
        "--spacecraft",
        default=None,
        help="plan this spacecraft alone (default: all of a scenario's spacecraft, jointly)",
    )
    _out(se, "output directory; an existing one is resumed", required=True)
    se.add_argument(
        "--time-limit",
        type=positive("--time-limit"),
        default=5.0,
        help="solver time limit per day in s",
    )
    _run_flags(se, "day")
    se.add_argument(
        "--events",
        type=Path,
        default=None,
        help="events file (TOML or JSON) to replay: outages, safe modes, blackouts, "
        "desaturations (default: none)",
    )
    se.add_argument(
        "--workers",
        type=positive_int("--workers"),
        default=min(2, os.cpu_count() or 1),
        help="processes: with N > 1, N-1 others validate each finished day while the next "
        "is planned; the days are the same (default 2, or 1 on a 1-core machine)",
    )
    se.set_defaults(func=cmd_season)

    sw = _command(sub, "sweep", "seasons over a product of design choices, on Dask")
    sw.add_argument("scenario", type=Path, help="scenario file, e.g. scenarios/bhex.toml")
    sw.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="PATH=V1,V2,...",
        help="a field and its values to sweep, or one value to fix (repeatable; default: "
        "none, one point)",
    )
    sw.add_argument("--source", required=True, help="source name, e.g. M87")
    _start(sw, "2025-01-01", "first day")
    _end(sw, "2025-04-30")
    _out(sw, "output directory; points already done are kept", required=True)
    sw.add_argument(
        "--sample-days",
        type=int,
        default=None,
        help="plan N evenly spread days per point (default: every day of the season)",
    )
    sw.add_argument(
        "--time-limit",
        type=positive("--time-limit"),
        default=5.0,
        help="solver time limit per day in s",
    )
    sw.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, e.g. tcp://host:8786 (default: a local "
        "cluster); its workers need vlbisched installed, none of the client's files",
    )
    sw.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local cluster workers (default: one per core, at most the points)",
    )
    sw.add_argument(
        "--connect-timeout",
        type=positive("--connect-timeout"),
        default=10.0,
        help="seconds to wait for the scheduler and its first worker",
    )
    _run_flags(sw, "point")
    sw.set_defaults(func=cmd_sweep)

    pl = _command(sub, "place", "rank body-frame directions for a component")
    _sky_map(pl, "--step", 600.0, "placement.csv and sphere.png")
    pl.add_argument(
        "--component",
        required=True,
        choices=["star_tracker", "radiator", "terminal", "solar_panel"],
        help="the component to place",
    )
    pl.add_argument(
        "--cone-deg",
        "--baffle-deg",
        dest="cone_deg",
        type=positive("--cone-deg"),
        default=None,
        help="cone half-angle in degrees (default: the scenario's for the component)",
    )
    pl.add_argument(
        "--sources",
        required=True,
        help="comma-separated, e.g. M87,SgrA; or allsky[:STEP_DEG], a grid of directions "
        "each on its opposition day in the year from --start",
    )
    _start(pl, "2025-01-01", "first day")
    _end(pl, "2025-12-31")
    pl.add_argument(
        "--candidates", type=int, default=3072, help="candidate directions on the sphere"
    )
    pl.add_argument(
        "--pair-deg",
        default=None,
        help="MIN,MAX separation in degrees for a pair (default: for star trackers, the "
        "scenario's min_separation_deg to 90; for others, no pair)",
    )
    pl.add_argument(
        "--mount",
        choices=["paper", "anywhere"],
        default="paper",
        help="paper: star trackers in -Z, radiator normals in the body XY plane; anywhere",
    )
    pl.set_defaults(func=cmd_place)

    al = _command(sub, "allsky", "map the (u,v) loss to each constraint over the sky")
    _sky_map(al, "--sample", 300.0, "allsky.csv and allsky.png")
    al.add_argument(
        *START_FLAGS,
        dest="start",
        default=None,
        metavar="UTC",
        help="start of the year of opposition days (default: the orbit epoch)",
    )
    al.add_argument(
        "--step-deg", type=positive("--step-deg"), default=10.0, help="grid step in degrees"
    )
    al.add_argument("--downlink", action="store_true", help="count the downlink in combined")
    al.set_defaults(func=cmd_allsky)

    ex = _command(
        sub,
        "export",
        "station tables, CCSDS OEM and VEX 2.0 of a schedule; with no format flag, all three",
    )
    ex.add_argument("schedule", type=Path, help=SCHEDULE_HELP)
    ex.add_argument(
        "--station-tables",
        action="store_true",
        help="per-station CSV, Parquet and iCalendar tables",
    )
    ex.add_argument("--oem", action="store_true", help="CCSDS OEM 2.0 ephemeris per spacecraft")
    ex.add_argument("--oem-step", type=positive("--oem-step"), default=60.0, help="OEM step in s")
    ex.add_argument("--vex", action="store_true", help="VEX 2.0 schedule")
    _out(ex, "output directory", required=True)
    ex.add_argument(
        "--force", action="store_true", help="export even if the validator rejects the schedule"
    )
    ex.set_defaults(func=cmd_export)

    rl = _command(sub, "replan", "replan the rest of a schedule after events")
    rl.add_argument("schedule", type=Path, help="schedule.json of one spacecraft, or its directory")
    rl.add_argument(
        "--events", type=Path, default=None, help="events file, TOML or JSON (default: none)"
    )
    rl.add_argument(
        "--event",
        action="append",
        default=[],
        metavar="TABLE",
        help='one event as a TOML inline table, e.g. {kind="station_outage", '
        'station="Perth", start_utc=2025-01-01T09:00:00Z, end_utc=2025-01-01T12:00:00Z} '
        "(repeatable; default: none)",
    )
    rl.add_argument(
        "--now", required=True, metavar="UTC", help="the current UTC time, e.g. 2025-01-01T08:00"
    )
    rl.add_argument(
        "--freeze",
        default="0",
        help="time after --now that is committed and kept, e.g. 90m, 1h30m or 2h; a bare "
        "number is seconds",
    )
    _out(rl, "output directory", required=True)
    rl.add_argument(
        "--time-limit",
        type=positive("--time-limit"),
        default=6.0,
        help="solver time limit in s of a plan from scratch (a repair searches at most "
        "0.25 s of deterministic time)",
    )
    rl.add_argument(
        "--from-scratch",
        action="store_true",
        help="plan the rest on its own horizon instead of repairing the old plan "
        "(default: repair, from scratch only where a repair cannot hold)",
    )
    rl.set_defaults(func=cmd_replan)

    rp = _command(sub, "report", "one self-contained HTML report of a schedule")
    rp.add_argument("schedule", type=Path, help=SCHEDULE_HELP)
    _out(rp, "the HTML file to write, e.g. report.html", "--output", required=True)
    rp.add_argument(
        "--revalidate",
        action="store_true",
        help="check the plan again at 1 s for the verdict (default: plan.json's, when it has one)",
    )
    rp.add_argument(
        "--force", action="store_true", help="report even if the validator rejects the schedule"
    )
    rp.set_defaults(func=cmd_report, out_is_file=True)

    fg = _command(
        sub,
        "figure",
        "a mission-design figure: ground-track, orbit-3d, body-frame, panel-incidence",
    )
    fg.add_argument(
        "name",
        choices=["ground-track", "orbit-3d", "body-frame", "panel-incidence"],
        help="which figure",
    )
    _common(fg)
    fg.add_argument("--spacecraft", default=None, help="one spacecraft (default: the first)")
    fg.add_argument(
        *START_FLAGS,
        dest="start",
        default=None,
        metavar="UTC",
        help="UTC start of a track or orbit (default: the orbit epoch)",
    )
    fg.add_argument("--days", type=DAYS, default=1.0, help="track or orbit length")
    fg.add_argument(
        "--sources",
        default=None,
        help="panel-incidence: comma-separated sources (default: every source)",
    )
    fg.add_argument(
        "--year", type=int, default=None, help="panel-incidence: the year (default: the start's)"
    )
    fg.add_argument(
        "--season",
        action="append",
        default=[],
        metavar="SOURCE=START/END",
        help="panel-incidence: an observing season to shade, e.g. M87=2025-01-01/2025-04-30 "
        "(repeatable; default: the reference mission's for M87 and SgrA)",
    )
    _out(fg, "the image to write (.png, .pdf)", "--output", required=True)
    fg.set_defaults(func=cmd_figure, out_is_file=True)

    v = _command(sub, "validate", "re-check a schedule from geometry, second by second")
    v.add_argument("schedule", type=Path, help=SCHEDULE_HELP)
    v.set_defaults(func=cmd_validate)

    sh = _command(sub, "show", "list what a scenario holds: spacecraft, sources, stations")
    _common(sh)
    sh.add_argument("--json", action="store_true", help="print it as JSON")
    sh.set_defaults(func=cmd_show)

    from vlbisched.schedules.files import FORMATS

    sc = _command(sub, "schema", "print the JSON Schema of a file vlbisched writes")
    sc.add_argument("name", choices=sorted(FORMATS), help="the file format")
    sc.set_defaults(func=cmd_schema)
    return parser


def _load(args: argparse.Namespace) -> Scenario:
    return load_scenario(args.scenario, args.overrides)


def _craft(scenario: Scenario, name: str | None) -> Any:
    """The spacecraft named by --spacecraft; the first when none is named."""
    if name is None:
        return scenario.spacecraft[0]
    try:
        return scenario.craft(name)
    except ScenarioError as exc:
        raise UsageError(f"--spacecraft {name!r}: {exc}") from None


def cmd_windows(args: argparse.Namespace) -> int:
    import pandas as pd

    from vlbisched.core.ephemeris import Horizon, SolarSystem
    from vlbisched.core.timeline import compute_timeline
    from vlbisched.core.uv import loss_percent, uv_points
    from vlbisched.outputs.summary import windows_summary, windows_text
    from vlbisched.pipeline import plan_sources

    scenario = _load(args)
    sources = plan_sources(scenario, args.sources or args.source)
    start = parse_utc(args.start, "--start")
    crafts = [_craft(scenario, args.spacecraft)] if args.spacecraft else scenario.spacecraft
    system = SolarSystem(Horizon(start, args.days * 86400.0))
    several = len(crafts) > 1
    many = len(sources) > 1  # a source column and figures of each
    out_dir = args.out
    if args.plot and out_dir is None:
        names = "+".join(s.name for s in sources)
        out_dir = Path(f"windows-{scenario.name}-{names}-{start:%Y%m%d}")
    written: list[Path] = []
    summaries, texts, tables = [], [], []
    for craft in crafts:
        for source in sources:
            tl = compute_timeline(
                scenario,
                source,
                start,
                args.days,
                step_s=args.step,
                spacecraft=craft,
                solar_system=system,
            )
            points = uv_points(tl)
            loss = loss_percent(points)
            table = tl.table()
            summaries.append(windows_summary(tl, table, loss))
            texts.append(windows_text(tl, table, loss))
            table = table.assign(spacecraft=craft.name)
            tables.append(table.assign(source=source.name) if many else table)
            if args.plot:
                from vlbisched.outputs.plots import (
                    plot_timeline,
                    plot_uv,
                    save_figure,
                    timeline_title,
                )

                suffix = f"-{craft.name}" if several else ""
                suffix += f"-{_file_part(source.name)}" if many else ""
                written.append(save_figure(plot_timeline(tl), out_dir / f"timeline{suffix}.png"))
                title = timeline_title(tl, "space-ground (u,v) coverage")
                uv = plot_uv(points, scenario.mission, title=title)
                written.append(save_figure(uv, out_dir / f"uv{suffix}.png"))
    if args.out is not None:
        from vlbisched.io import write_csv, write_parquet

        table = pd.concat(tables, ignore_index=True)
        first = ["spacecraft", "source"] if many else ["spacecraft"]
        table = table[[*first, *[c for c in table.columns if c not in first]]]
        frame = table.assign(
            start_utc=table.start_utc.dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ").str[:-4] + "Z",
            end_utc=table.end_utc.dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ").str[:-4] + "Z",
        )
        written.append(write_csv(args.out / "windows.csv", frame))
        written.append(write_parquet(args.out / "windows.parquet", table))

    if args.json:
        files = [str(p) for p in written]
        if many:  # each summary names its spacecraft and source
            doc = {"sources": summaries, "files": files}
        elif several:
            doc = {"spacecraft": summaries, "files": files}
        else:
            doc = {**summaries[0], "files": files}
        print(json.dumps(doc, indent=2))
    else:
        print("\n\n".join(texts))
        for p in written:
            print(f"wrote {p}")
    return 0


def parse_blackout(text: str) -> tuple[datetime, datetime]:
    if "/" not in text:
        raise UsageError(
            f"--blackout {text!r}: expected START/END, e.g. 2025-01-01T06:00/2025-01-01T07:30"
        )
    a, b = text.split("/", 1)
    start, end = parse_utc(a, "--blackout"), parse_utc(b, "--blackout")
    if end <= start:
        raise UsageError(f"--blackout {text!r}: the end must be after the start")
    return start, end


def cmd_plan(args: argparse.Namespace) -> int:
    from vlbisched.outputs.summary import plan_text
    from vlbisched.pipeline import PlanRequest, plan_horizon, plan_sources

    scenario = _load(args)
    sources = plan_sources(scenario, args.sources or args.source)
    start = parse_utc(args.start, "--start")
    crafts = (_craft(scenario, args.spacecraft).name,) if args.spacecraft else None
    if len(sources) > 1 and crafts is None and len(scenario.spacecraft) > 1:
        names = ", ".join(c.name for c in scenario.spacecraft)
        raise UsageError(f"--sources plans one spacecraft; add --spacecraft (one of {names})")
    folder = f"{'+'.join(s.name for s in sources)}-{start:%Y-%m-%d}"
    if args.spacecraft and len(scenario.spacecraft) > 1:
        folder += f"-{args.spacecraft}"
    out = args.out or Path("plans") / scenario.name / folder
    _check_out_dir(out, "--out")
    request = PlanRequest(
        scenario=scenario,
        source=",".join(s.name for s in sources),
        start_utc=start,
        days=args.days,
        spacecraft=crafts,
        blackouts=tuple(parse_blackout(b) for b in args.blackout),
        planner=args.planner,
        time_limit_s=args.time_limit,
        progress=not args.quiet,
    )
    plan = plan_horizon(request)
    if plan.violations:
        for who, v in plan.violations:
            print(
                f"vlbisched: invalid plan: {who} {plan.schedules[0].horizon().iso(v.t_s)} "
                f"{v.rule}: {v.message}",
                file=sys.stderr,
            )
        print("vlbisched: error: the plan failed validation; nothing written", file=sys.stderr)
        return 1
    plan.command = shlex.join(["vlbisched", *args.argv])
    written = plan.write(out)
    if args.plot:
        written += _plan_figures(plan, out)
    if args.json:
        print(json.dumps(plan.manifest().model_dump(mode="json"), indent=2))
    else:
        print(plan_text(plan.manifest(), plan.schedules))
        print("validated at 1 s: no violations")
        for p in written:
            print(f"wrote {p}")
    return 0


#: what the running command holds: the locks of its output folders
_CLAIMS: contextvars.ContextVar[tuple[contextlib.ExitStack, str]] = contextvars.ContextVar("claims")


def _check_out_dir(out: Path, flag: str) -> None:
    """Refuse an output folder that is a file, and hold it until the command ends."""
    from vlbisched.errors import OutputError
    from vlbisched.io import output_lock

    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag} {out}: is a file; give a directory")
    claims = _CLAIMS.get(None)
    if claims is not None:
        stack, command = claims
        try:
            stack.enter_context(output_lock(out, command))
        except OutputError as exc:
            raise UsageError(f"{flag} {exc}") from None


def _plan_figures(plan: Any, out: Path) -> list[Path]:
    """Each spacecraft's windows over its activities, (u,v) coverage and battery; a joint
    plan's (u,v) coverage."""
    from vlbisched.core.uv import joint_uv_layers
    from vlbisched.outputs.plots import (
        plan_title,
        plot_schedule_timeline,
        plot_soc,
        plot_uv_joint,
        plot_uv_schedule,
        save_figure,
    )

    written = []
    joint = len(plan.schedules) > 1
    if joint:
        layers = joint_uv_layers(plan.schedules, plan.timelines)
        title = plan_title(plan.schedules, "(u,v) coverage")
        uv = plot_uv_joint(layers, plan.scenario.mission, title=title)
        written.append(save_figure(uv, out / "uv.png"))
    by_source = plan.source_timelines or [[tl] for tl in plan.timelines]
    for s, tls in zip(plan.schedules, by_source, strict=True):
        folder = out / s.spacecraft
        for tl in tls:
            # Several sources: a figure of each, as each has windows and an image of its own.
            tail = f"-{_file_part(tl.source.name)}" if len(tls) > 1 else ""
            timeline = plot_schedule_timeline(tl, s)
            written.append(save_figure(timeline, folder / f"timeline{tail}.png"))
            if not joint:
                written.append(save_figure(plot_uv_schedule(tl, s), folder / f"uv{tail}.png"))
        if s.soc is not None:
            written.append(save_figure(plot_soc(s), folder / "battery.png"))
    return written


def _file_part(name: str) -> str:
    """A source name as part of a file name (SgrA* -> SgrA_)."""
    return "".join(ch if ch.isalnum() or ch in "+-." else "_" for ch in name)


def cmd_power(args: argparse.Namespace) -> int:
    import pandas as pd

    from vlbisched.core.ephemeris import Horizon, SolarSystem
    from vlbisched.core.geometry import Geometry
    from vlbisched.core.power import daily_power
    from vlbisched.pipeline import plan_sources

    scenario = _load(args)
    sources = plan_sources(scenario, args.sources or args.source)
    start = parse_utc(args.start, "--start")
    if args.days < 1 or args.days != round(args.days):
        raise UsageError(f"--days {args.days:g}: power is tabulated by whole days; give 1 or more")
    days = round(args.days)
    crafts = [_craft(scenario, args.spacecraft)] if args.spacecraft else scenario.spacecraft
    horizon = Horizon(start, days * 86400.0)
    system = SolarSystem(horizon)
    many = len(sources) > 1  # a table of each source, as if pointed at it all day
    tables = []
    for craft in crafts:
        if craft.power is None:
            raise UsageError(
                f"{args.scenario}: spacecraft {craft.name} has no [spacecraft.power] section "
                "(loads and battery); add one to model power"
            )
        for source in sources:
            geo = Geometry(scenario, source, horizon, craft, solar_system=system)
            table = daily_power(
                geo,
                craft.power,
                craft.solar_panel,
                days,
                roll_deg=craft.attitude_for(source).roll_states_deg[0],
            )
            loads = craft.power.loads
            print(
                f"{scenario.name} / {craft.name}: {source.name}, panel "
                f"{craft.solar_panel.area_m2:g} m2, bus {loads.bus_w:g} W, observing + link "
                f"{loads.observing_w + loads.link_w:g} W, battery "
                f"{craft.power.battery.capacity_wh:g} Wh (min {craft.power.battery.min_soc:g})"
            )
            print(table.to_string(index=False))
            table = table.assign(spacecraft=craft.name)
            tables.append(table.assign(source=source.name) if many else table)
    if args.out is not None:
        from vlbisched.io import write_csv

        combined = pd.concat(tables, ignore_index=True)
        first = ["spacecraft", "source"] if many else ["spacecraft"]
        combined = combined[[*first, *[c for c in combined.columns if c not in first]]]
        write_csv(args.out / "power.csv", combined)
    return 0


def cmd_season(args: argparse.Namespace) -> int:
    from vlbisched.operations.season import run_season, season_uv
    from vlbisched.outputs.plots import plot_season_losses, plot_uv_season, save_figure
    from vlbisched.pipeline import plan_sources

    scenario = _load(args)
    sources = plan_sources(scenario, args.sources or args.source)
    start, end = parse_utc(args.start, "--start"), parse_utc(args.end, "--end")
    if end < start:
        raise UsageError(f"--end {args.end} is before --start {args.start}; swap them")
    craft = _craft(scenario, args.spacecraft) if args.spacecraft else None
    if len(sources) > 1 and craft is None and len(scenario.spacecraft) > 1:
        names = ", ".join(c.name for c in scenario.spacecraft)
        raise UsageError(f"--sources plans one spacecraft; add --spacecraft (one of {names})")
    events = []
    if args.events is not None:
        from vlbisched.planning.events import load_events

        events = load_events(args.events, scenario, (start, end + timedelta(days=1)))
        changing = sorted({e.kind for e in events if e.kind in ("new_orbit", "weights")})
        if changing:
            raise UsageError(
                f"--events {args.events}: {', '.join(changing)} events change the scenario "
                "and are not replayed day by day; give them with --set, or use replan"
            )
    table = run_season(
        scenario,
        sources[0] if len(sources) == 1 else sources,
        start,
        end,
        args.out,
        args.time_limit,
        progress=not args.quiet,
        events=events,
        spacecraft=craft,
        planner=args.planner,
        restart=args.restart,
        workers=args.workers,
    )
    title = f"{scenario.name}: {' + '.join(s.name for s in sources)}, {args.start} to {args.end}"
    save_figure(plot_season_losses(table), args.out / "losses.png")
    # Several sources: a (u,v) figure of each, as each is an image of its own.
    for name in [s.name for s in sources] if len(sources) > 1 else [None]:
        of = f" (u,v) of {name}" if name else ""
        save_figure(
            plot_uv_season(season_uv(args.out, name), scenario.mission, title=title + of),
            args.out / (f"uv-{_file_part(name)}.png" if name else "uv.png"),
        )
    space_space = (
        f", {table.space_space_cells.sum():g} space-space cells"
        if len(scenario.spacecraft) > 1 and craft is None
        else ""
    )
    print(
        f"{title}: {len(table)} days, {table.scan_hours.sum():.1f} h of scans, "
        f"{table.objective.sum():g} {table.objective_unit.iloc[0]} "
        f"(greedy {table.greedy_objective.sum():g}){space_space}; "
        f"{(table.status == 'OPTIMAL').sum()} days proven optimal; "
        f"{int(table.valid.sum())} of {len(table)} days valid"
    )
    if len(sources) > 1:
        hours = ", ".join(f"{s.name} {table[f'scan_hours_{s.name}'].sum():.1f}" for s in sources)
        print(f"scan hours by source: {hours}")
    figures = (
        "uv.png"
        if len(sources) == 1
        else ", ".join(f"uv-{_file_part(s.name)}.png" for s in sources)
    )
    print(f"wrote {args.out / 'season.csv'}, losses.png, {figures} and days/")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from vlbisched.operations.sweep import expand_overrides, run_sweep
    from vlbisched.outputs.plots import plot_sweep, save_figure

    start, end = parse_utc(args.start, "--start"), parse_utc(args.end, "--end")
    if end < start:
        raise UsageError(f"--end {args.end} is before --start {args.start}; swap them")
    if args.sample_days is not None and args.sample_days < 1:
        raise UsageError("--sample-days must be at least 1")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: give at least 1, or leave it out")
    if "," in args.source:
        from vlbisched.operations.sweep import ONE_SOURCE

        raise UsageError(f"--source {args.source}: {ONE_SOURCE}")
    scenario = load_scenario(args.scenario, expand_overrides(args.overrides)[0])
    scenario.source(args.source)
    _, points = expand_overrides(args.overrides)
    params = list(points[0]) if points and points[0] else []
    table = run_sweep(
        args.scenario,
        args.overrides,
        args.source,
        start,
        end,
        args.out,
        args.sample_days,
        args.time_limit,
        args.scheduler,
        args.workers,
        planner=args.planner,
        restart=args.restart,
        progress=not args.quiet,
        connect_timeout_s=args.connect_timeout,
    )
    if params:
        summary = table.groupby(params)[
            ["weighted_cells", "loss_combined_percent", "scan_hours"]
        ].mean()
        print(summary.round(3).to_string())
        for metric in ("loss_combined_percent", "weighted_cells"):
            save_figure(plot_sweep(table, params, metric), args.out / f"sweep_{metric}.png")
    print(f"wrote {args.out / 'sweep.csv'} ({len(table)} rows, {len(points)} points)")
    return 0


def _allsky_step(text: str) -> float | None:
    """The grid step of ``--sources allsky[:STEP_DEG]`` (10 deg by default), else None."""
    head, _, step = text.strip().partition(":")
    if head.lower() != "allsky":
        return None
    try:
        value = float(step) if step else 10.0
    except ValueError:
        value = float("nan")
    if not 0 < value <= 90:
        raise UsageError(f"--sources {text}: expected allsky or allsky:STEP with 0 < STEP <= 90")
    return value


def cmd_place(args: argparse.Namespace) -> int:
    from vlbisched.operations.placement import body_tracks, place

    scenario = _load(args)
    sky_step = _allsky_step(args.sources)
    names = [] if sky_step else [x for x in args.sources.split(",") if x.strip()]
    sources = [scenario.source(x) for x in names]
    if not sources and not sky_step:
        raise UsageError(f"--sources {args.sources!r}: name at least one source, e.g. M87,SgrA")
    start, end = parse_utc(args.start, "--start"), parse_utc(args.end, "--end")
    days = (end - start).total_seconds() / 86400.0 + 1.0
    if days <= 0:
        raise UsageError(f"--end {args.end} is before --start {args.start}; swap them")
    if args.candidates < 12:
        raise UsageError("--candidates must be at least 12")
    pair = None
    if args.pair_deg:
        try:
            lo, hi = (float(x) for x in args.pair_deg.split(","))
        except ValueError:
            raise UsageError(f"--pair-deg {args.pair_deg!r}: expected MIN,MAX in degrees") from None
        pair = (lo, hi)
    elif args.component == "star_tracker":
        pair = (scenario.spacecraft[0].star_trackers.min_separation_deg, 90.0)
    if sky_step:
        from vlbisched.operations.placement import allsky_tracks

        tracks = allsky_tracks(scenario, start, sky_step, args.step)
    else:
        tracks = body_tracks(scenario, sources, start, days, args.step)
    result = place(
        scenario,
        args.component,
        sources,
        start,
        days,
        args.step,
        args.candidates,
        args.cone_deg,
        pair,
        tracks=tracks,
        mount=args.mount,
    )
    verb = "in view" if result.maximise else "inside the cone"
    cones = ", ".join(f"{b} {c:.1f} deg" for b, c in result.cones_deg.items())
    print(
        f"{scenario.name}: {args.component}, cones {cones}; {len(tracks.vectors)} source(s), "
        f"{tracks.n_epochs} epochs each, {args.candidates} candidates"
    )
    print(f"  rank  {'x':>7} {'y':>7} {'z':>7}  fraction of epochs with a body {verb}")
    rows = []
    for k, (v, sc) in enumerate(result.ranked(10), start=1):
        print(f"  {k:>4}  {v[0]:7.3f} {v[1]:7.3f} {v[2]:7.3f}  {sc:.4f}")
    for k, (v, sc) in enumerate(result.ranked(len(result.score)), start=1):
        rows.append({"rank": k, "x": v[0], "y": v[1], "z": v[2], "score": sc})
    if result.pair is not None:
        a, b = (result.candidates[i] for i in result.pair)
        sep = float(np.degrees(np.arccos(np.clip(a @ b, -1, 1))))
        print(
            f"  best pair: ({a[0]:.3f}, {a[1]:.3f}, {a[2]:.3f}) and ({b[0]:.3f}, {b[1]:.3f}, "
            f"{b[2]:.3f}), {sep:.1f} deg apart; either blinded "
            f"{100 * (result.pair_score or 0):.2f} % of epochs"
        )
    if args.out is not None:
        import pandas as pd

        from vlbisched.io import write_csv
        from vlbisched.outputs.plots import plot_attitude_sphere, save_figure

        write_csv(args.out / "placement.csv", pd.DataFrame(rows))
        save_figure(plot_attitude_sphere(tracks, result), args.out / "sphere.png")
        print(f"wrote {args.out / 'placement.csv'} and sphere.png")
    return 0


def cmd_allsky(args: argparse.Namespace) -> int:
    from vlbisched.operations.allsky import allsky

    scenario = _load(args)
    if args.step_deg > 90:
        raise UsageError(f"--step-deg {args.step_deg:g}: give at most 90 degrees")
    epoch = getattr(scenario.spacecraft[0].orbit, "epoch_utc", None)
    if args.start is not None:
        start = parse_utc(args.start, "--start")
    elif epoch is not None:
        start = epoch
    else:
        raise UsageError("--start: this orbit states no epoch; give the year's first day")
    sky = allsky(scenario, start, args.step_deg, args.sample, args.downlink)
    t = sky.table
    print(
        f"{scenario.name}: {len(t)} directions on a {args.step_deg:g} deg grid, each on its "
        f"opposition day from {start:%Y-%m-%d}; downlink {'in' if args.downlink else 'not in'} "
        "combined"
    )
    print(f"  {'constraint':<20} {'mean loss %':>11} {'worst %':>8}")
    for col in [c for c in t.columns if c.startswith("loss_")]:
        name = col.removeprefix("loss_").removesuffix("_percent")
        print(f"  {name:<20} {t[col].mean():>11.1f} {t[col].max():>8.1f}")
    if args.out is not None:
        from vlbisched.io import write_csv
        from vlbisched.outputs.plots import plot_allsky, save_figure

        write_csv(args.out / "allsky.csv", t)
        save_figure(plot_allsky(sky), args.out / "allsky.png")
        print(f"wrote {args.out / 'allsky.csv'} and allsky.png")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from vlbisched.outputs.exports import export_oem, export_station_tables, export_vex
    from vlbisched.schedules.validate import validate_path

    plans, found = validate_path(args.schedule)
    parts = {"station_tables": args.station_tables, "oem": args.oem, "vex": args.vex}
    if not args.force:
        _refuse_rejected(args.schedule, plans, found, "export")
    if not any(parts.values()):
        parts = dict.fromkeys(parts, True)
        print(
            "no format flag given: writing station tables, OEM and VEX "
            "(choose with --station-tables, --oem, --vex)"
        )
    written: list[Path] = []
    if parts["station_tables"]:
        written += export_station_tables(plans, args.out)
    if parts["oem"]:
        written += [export_oem(s, args.out, args.oem_step) for s in plans]
    if parts["vex"]:
        written.append(export_vex(plans, args.out))
    for p in written:
        print(f"wrote {p}")
    return 0


def _refuse_rejected(path: Path, plans: list[Any], found: list[Any], verb: str) -> None:
    """Refuse to hand on a plan the validator rejects; ``--force`` is the way past."""
    if found:
        who, first = found[0]
        raise UsageError(
            f"{path}: the validator rejects this plan ({len(found)} violation(s), "
            f"first: {who} {first.rule} at {plans[0].horizon().iso(first.t_s)}: "
            f"{first.message}); run vlbisched validate, or {verb} anyway with --force"
        )


def cmd_replan(args: argparse.Namespace) -> int:
    import pandas as pd

    from vlbisched.io import write_csv, write_json, write_text
    from vlbisched.operations.replan import REPAIR_LIMIT_S, parse_duration, replan
    from vlbisched.outputs.summary import schedule_text
    from vlbisched.planning.events import describe, event_time, load_events, parse_event
    from vlbisched.schedules.files import (
        ChangeRecord,
        PlanManifest,
        Provenance,
        ReplanFile,
        outage_records,
        package_version,
        scenario_sha256,
    )
    from vlbisched.schedules.schedule import load_plan, write_plan
    from vlbisched.schedules.validate import validate_plan

    manifest, plans = load_plan(args.schedule)
    if len(plans) > 1:
        raise UsageError(
            f"{args.schedule} is a plan of {len(plans)} spacecraft; replan works on one "
            f"spacecraft's schedule (e.g. {Path(args.schedule) / plans[0].spacecraft}), which "
            "leaves the others as they are: to keep the space-space samples, plan them again "
            "from --now"
        )
    schedule = plans[0]
    _check_out_dir(args.out, "--out")
    h = schedule.horizon()
    span = (h.start_utc, h.end_utc)
    events = load_events(args.events, schedule.scenario, span) if args.events else []
    events += [parse_event(t, schedule.scenario, span) for t in args.event]
    events.sort(key=event_time)
    now = parse_utc(args.now, "--now")
    done = replan(
        schedule,
        events,
        now,
        parse_duration(args.freeze),
        args.time_limit,
        repair=not args.from_scratch,
        repair_limit_s=min(args.time_limit, REPAIR_LIMIT_S),
    )
    new, changes, log = done
    new_manifest = PlanManifest(
        scenario_name=new.scenario.name,
        source=new.source,
        start_utc=h.start_utc,
        days=new.days,
        spacecraft=[new.spacecraft],
        solver=new.solver,
        losses_percent=manifest.losses_percent if manifest else {},
        # What the plan went through before (an earlier replan's new orbit, its outages),
        # then this replan's log.
        events=[*(manifest.events if manifest else []), *log],
        outages=[*(manifest.outages if manifest else []), *outage_records(done.events)],
        provenance=Provenance(
            vlbisched_version=package_version(),
            scenario_sha256=scenario_sha256(new.scenario.model_dump(mode="json")),
            command=shlex.join(["vlbisched", *args.argv]),
            created_utc=datetime.now(UTC).replace(microsecond=0),
        ),
    )
    violations = validate_plan(new_manifest, [new])
    if violations:
        for who, v in violations:
            print(
                f"vlbisched: invalid replan: {who} {h.iso(v.t_s)} {v.rule}: {v.message}",
                file=sys.stderr,
            )
        print(
            "vlbisched: error: the replanned schedule failed validation; nothing written",
            file=sys.stderr,
        )
        return 1
    records = [
        ChangeRecord.model_validate(
            {
                "change": c.change,
                "kind": c.kind,
                "station": c.station,
                "old_start_utc": h.iso(c.old[0]) if c.old else None,
                "old_end_utc": h.iso(c.old[1]) if c.old else None,
                "new_start_utc": h.iso(c.new[0]) if c.new else None,
                "new_end_utc": h.iso(c.new[1]) if c.new else None,
                "reason": c.reason,
            }
        )
        for c in changes
    ]
    rows = [r.model_dump(mode="json") for r in records]
    write_plan(args.out, new_manifest.model_copy(update={"verdict": None}), [new])
    columns = list(ChangeRecord.model_fields)
    write_csv(args.out / "diff.csv", pd.DataFrame(rows, columns=columns))
    record = ReplanFile(
        now_utc=now,
        freeze=args.freeze,
        method=done.method,
        why=done.why,
        events=[describe(e) for e in events],
        log=log,
        changes=records,
    )
    write_json(args.out / "replan.json", record.model_dump(mode="json"))
    write_text(args.out / "events.log", "\n".join(log) + "\n")
    print(schedule_text(new))
    print("")
    for line in log:
        print(f"log: {line}")
    for r in rows:
        old = f"{r['old_start_utc']}-{r['old_end_utc']}" if r["old_start_utc"] else ""
        newt = f"{r['new_start_utc']}-{r['new_end_utc']}" if r["new_start_utc"] else ""
        print(
            f"{r['change']:<8} {r['kind']:<13} {r['station'] or '':<10} {old:<42} "
            f"{newt:<42} {r['reason']}"
        )
    print(f"validated at 1 s: no violations; wrote {args.out}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from vlbisched.outputs.report import write_plan_report
    from vlbisched.schedules.validate import validate_path

    if args.out.is_dir():
        raise UsageError(
            f"-o {args.out}: is a folder; give a file, e.g. {args.out / 'report.html'}"
        )
    if not args.force:
        _refuse_rejected(args.schedule, *validate_path(args.schedule), "report")
    path = write_plan_report(args.schedule, args.out, revalidate=args.revalidate)
    print(f"wrote {path}")
    return 0


def _season(text: str) -> tuple[str, Any, Any]:
    name, _, span = text.partition("=")
    a, _, b = span.partition("/")
    if not (name and a and b):
        raise UsageError(
            f"--season {text!r}: expected SOURCE=START/END, e.g. M87=2025-01-01/2025-04-30"
        )
    first, last = parse_utc(a, "--season").date(), parse_utc(b, "--season").date()
    if last < first:
        raise UsageError(f"--season {text!r}: the end is before the start; swap them")
    return name, first, last


def cmd_figure(args: argparse.Namespace) -> int:
    from vlbisched.outputs import figures
    from vlbisched.outputs.plots import save_figure

    scenario = _load(args)
    craft = _craft(scenario, args.spacecraft)
    if args.start is not None:
        start = parse_utc(args.start, "--start")
    else:
        epoch = getattr(craft.orbit, "epoch_utc", None)
        if epoch is None:
            raise UsageError(
                f"{craft.name}'s orbit has no epoch; give the start with --start, e.g. 2025-01-01"
            )
        start = epoch
    if args.name == "ground-track":
        ax = figures.plot_ground_track(scenario, craft, start, args.days)
    elif args.name == "orbit-3d":
        ax = figures.plot_orbit_3d(scenario, craft, start, args.days)
    elif args.name == "body-frame":
        ax = figures.plot_body_frame(craft)
    else:
        names = [x.strip() for x in (args.sources or "").split(",") if x.strip()]
        sources = [scenario.source(x).name for x in names] or [s.name for s in scenario.sources]
        seasons = None
        if args.season:
            seasons = {}
            for text in args.season:
                name, first, last = _season(text)
                seasons[scenario.source(name).name] = (first, last)
        year = args.year if args.year is not None else start.year
        ax = figures.plot_panel_incidence_year(scenario, craft, sources, year, seasons)
    print(f"wrote {save_figure(ax, args.out)}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from vlbisched.schedules.validate import validate_path

    plans, found = validate_path(args.schedule)
    h = plans[0].horizon()
    for who, v in found:
        print(f"{who}: {h.iso(v.t_s)}  {v.rule:<16} {v.message}")
    n = sum(len(s.activities) for s in plans)
    if found:
        print(f"{len(found)} violation(s) in {n} activities")
        return 1
    print(f"valid: {n} activities of {len(plans)} spacecraft checked against geometry at 1 s")
    given = Path(args.schedule)
    if given.name == "schedule.json" or not (given / "plan.json").is_file():
        print("a schedule.json on its own: plan.json's records (scenario hash, events) unchecked")
    for s in plans:
        if s.geometry_valid_from_s > 0:
            # What was flown on the old orbit before a new one is not in the file to check.
            print(
                f"{s.spacecraft}: geometry checked from {h.iso(s.geometry_valid_from_s)} on, "
                "where the new orbit the plan records takes over"
            )
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from vlbisched.outputs.inventory import inventory_text, scenario_inventory

    inventory = scenario_inventory(_load(args))
    print(json.dumps(inventory, indent=2) if args.json else inventory_text(inventory))
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from vlbisched.schedules.files import FORMATS

    print(json.dumps(FORMATS[args.name].model_json_schema(), indent=2))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # for a plan's provenance
    command = shlex.join(["vlbisched", *args.argv])
    try:
        with contextlib.ExitStack() as stack:
            token = _CLAIMS.set((stack, command))
            try:
                if getattr(args, "out", None) is not None and not getattr(
                    args, "out_is_file", False
                ):
                    _check_out_dir(args.out, "--out")
                return int(args.func(args))
            finally:
                _CLAIMS.reset(token)
    except VlbischedError as exc:
        print(f"vlbisched: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vlbisched: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output (head, less) has gone; what was written stands.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a file the system refused: a full disk, a permission
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"vlbisched: error: {where}{exc.strerror or exc}; check the path, its permissions "
            "and the free space",
            file=sys.stderr,
        )
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
