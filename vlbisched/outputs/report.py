"""A self-contained HTML report of a plan, for an operations team: figures embedded, tables
inline, no links out.

Top to bottom: the validator's verdict (read from the plan manifest, or checked again), the
plan in figures (the field's (u,v) metrics of each source apart, for a schedule of several),
an activity Gantt with every station on a UTC clock axis, each solver phase, each
spacecraft's constraint windows and (u,v) coverage (of each source, for a schedule of
several), battery and activities, the constraint summary that ``vlbisched windows`` prints,
each station's passes and scans (the station tables of :mod:`vlbisched.outputs.exports`),
and the provenance (version, scenario hash, command line, creation time). Figures span the
page.

The page checks its own images once loaded and records the count on ``<body>``
(``data-images-loaded``), and where each section lies (``data-layout``, JSON of
``{id: [top, height]}`` in CSS pixels), which the tests read back from headless Chromium.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from vlbisched.core.ephemeris import parse_iso_utc
from vlbisched.core.intervals import IntervalSet
from vlbisched.core.timeline import Timeline, compute_timeline
from vlbisched.core.uv import joint_uv_layers, loss_percent, uv_points
from vlbisched.io import write_text
from vlbisched.outputs.exports import station_tables
from vlbisched.outputs.plots import (
    plan_title,
    plot_activities,
    plot_joint_activities,
    plot_schedule_timeline,
    plot_soc,
    plot_uv_joint,
    plot_uv_schedule,
)
from vlbisched.outputs.summary import field_metrics_line, windows_text
from vlbisched.schedules.files import PlanManifest, package_version, scenario_sha256
from vlbisched.schedules.schedule import Schedule, load_plan
from vlbisched.schedules.validate import validate_plan, verdict

__all__ = [
    "render_report",
    "write_plan_report",
]

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1400px;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.3em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
h3 { font-size: 1.05em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.4em 0 1em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; }
th { background: #f2f2f2; }
figure { margin: 0.5em 0 1.2em; } figcaption { font-size: 0.85em; color: #555; }
img { width: 100%; height: auto; border: 1px solid #eee; display: block; }
img.square { width: auto; max-width: 100%; }
pre { font-size: 0.8em; background: #f7f7f7; padding: 0.6em; overflow-x: auto; }
.verdict { padding: 0.8em 1em; border-radius: 4px; font-size: 1.15em; color: #fff; }
.verdict.valid { background: #1b7a34; } .verdict.invalid { background: #b3261e; }
.verdict.unknown { background: #7a5a00; }
.verdict small { display: block; font-size: 0.75em; opacity: 0.9; margin-top: 0.2em; }
"""

CHECK = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute("data-images-loaded", ok + "/" + imgs.length);
  var layout = {};
  document.querySelectorAll("section[id]").forEach(function (s) {
    var r = s.getBoundingClientRect();
    layout[s.id] = [Math.round(r.top + window.scrollY), Math.round(r.height)];
  });
  document.body.setAttribute("data-layout", JSON.stringify(layout));
});
"""

STAMP = "%Y-%m-%d %H:%M:%S"
OPTICAL_COLUMNS = [
    "spacecraft",
    "kind",
    "start_utc",
    "end_utc",
    "duration_s",
    "max_elevation_deg",
    "max_elevation_utc",
    "az_aos_deg",
    "az_los_deg",
    "range_max_elevation_km",
    "cut_at_horizon_start",
    "cut_at_horizon_end",
    "detail",
]
RADIO_COLUMNS = [
    "vex_scan",
    "source",
    "spacecraft",
    "start_utc",
    "end_utc",
    "duration_s",
    "elevation_min_deg",
    "elevation_max_deg",
]


def _png(ax: Any, dpi: int = 110) -> str:
    fig = ax.figure
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in columns) + "</tr>"
        for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v: Any) -> str:
    if v is None or v is pd.NaT or (isinstance(v, float) and v != v):
        return ""
    if isinstance(v, pd.Timestamp):
        return v.strftime(STAMP)
    if isinstance(v, bool | np.bool_):
        return "yes" if v else ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _section(ident: str, title: str, body: str) -> str:
    return f'<section id="{ident}"><h2>{html.escape(title)}</h2>{body}</section>'


def _figures(figures: dict[str, str], square: tuple[str, ...] = ()) -> str:
    return "".join(
        f'<figure><img alt="{html.escape(t)}"'
        f'{" class=square" if t in square else ""} src="data:image/png;base64,{b64}">'
        f"<figcaption>{html.escape(t)}</figcaption></figure>"
        for t, b64 in figures.items()
    )


def _page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style>"
        f"<script>{CHECK}</script></head><body>"
        f"<h1>{html.escape(title)}</h1>{body}</body></html>\n"
    )


# --- sections ------------------------------------------------------------------------------
def _verdict(manifest: PlanManifest | None, schedules: list[Schedule], revalidate: bool) -> str:
    """The validator's verdict, first on the page: the manifest's, or checked now at 1 s."""
    n = sum(len(s.activities) for s in schedules)
    if manifest is not None and manifest.verdict is not None and not revalidate:
        v = manifest.verdict
        valid, count, first = v.valid, v.violations, v.first
        how = "verdict recorded in plan.json when the plan was written"
    else:
        v = verdict(validate_plan(manifest, schedules), schedules)
        valid, count, first = v.valid, v.violations, v.first
        how = "checked again now against geometry at 1 s"
    head = (
        f"VALID: {n} activities of {len(schedules)} spacecraft break no rule"
        if valid
        else f"INVALID: {count} violation(s); first {first}"
    )
    cls = "valid" if valid else "invalid"
    return _section(
        "verdict",
        "Validation verdict",
        f'<div class="verdict {cls}">{html.escape(head)}<small>{html.escape(how)}</small></div>',
    )


def _plan_summary(manifest: PlanManifest | None, schedules: list[Schedule]) -> str:
    first = schedules[0]
    sc = first.scenario
    rows: list[dict[str, Any]] = [
        {"item": "scenario", "value": sc.name},
        {"item": "spacecraft", "value": ", ".join(s.spacecraft for s in schedules)},
        {
            "item": "sources" if len(first.sources) > 1 else "source",
            "value": ", ".join(first.sources),
        },
        {"item": "start (UTC)", "value": first.start_utc},
        {"item": "days", "value": first.days},
        {"item": "frequency (GHz)", "value": sc.mission.frequency_ghz},
    ]
    for s in schedules:
        mt = s.metrics
        who = f"{s.spacecraft} " if len(schedules) > 1 else ""
        rows += [
            {"item": f"{who}scans", "value": mt.get("scans")},
            {"item": f"{who}scan hours", "value": mt.get("scan_hours")},
            *(
                {"item": f"{who}scan hours on {name}", "value": hours}
                for name, hours in s.scan_hours_by_source().items()
                if len(s.sources) > 1
            ),
            {"item": f"{who}data hours", "value": mt.get("data_hours")},
            {"item": f"{who}long-baseline (u,v) cells", "value": mt.get("long_baseline_cells")},
            *_field_rows(who, s),
        ]
    if manifest is not None:
        for pair in manifest.pairs:
            name = f"{pair.a}-{pair.b}"
            rows += [
                {"item": f"{name} space-space cells", "value": pair.space_space_cells},
                {"item": f"{name} minutes both observing", "value": pair.both_observing_minutes},
            ]
        if manifest.losses_percent:
            losses = ", ".join(f"{k} {v:g}" for k, v in manifest.losses_percent.items())
            rows.append({"item": "(u,v) points lost to each constraint (%)", "value": losses})
        for line in manifest.events:
            rows.append({"item": "event", "value": line})
    return _section("plan", "Plan", _table(rows, ["item", "value"]))


def _field_rows(who: str, s: Schedule) -> list[dict[str, Any]]:
    """The field's (u,v) metrics of a schedule: of each source apart when it has several (a
    file of several written before they were kept per source holds pooled ones, which
    describe no image: left out)."""
    mt = s.metrics
    if len(s.sources) > 1:
        return [
            {"item": f"{who}(u,v) field of {name}", "value": field_metrics_line(fm)}
            for name, fm in mt.get("by_source", {}).items()
        ]
    if "uv_filling_fraction" in mt:
        return [{"item": f"{who}(u,v) field", "value": field_metrics_line(mt)}]
    return []


def _gantt(schedules: list[Schedule], tables: dict[str, pd.DataFrame]) -> str:
    figures = {
        f"{s.spacecraft}: activities and stations (UTC)": _png(plot_activities(s, tables))
        for s in schedules
    }
    return _section("gantt", "Activities and stations", _figures(figures))


def _solver(schedules: list[Schedule]) -> str:
    """Each solver phase: status, objective, bound, time; then the overall figures."""
    parts = []
    for s in schedules:
        sv = s.solver
        rows = [
            {
                "phase": k + 1,
                "objective": ph.get("objective"),
                "status": ph.get("status"),
                "value": ph.get("value"),
                "bound": ph.get("bound"),
                "time (s)": ph.get("solve_time_s"),
                "note": ph.get("proof") or ph.get("note"),
            }
            for k, ph in enumerate(sv.phases)
        ]
        rows.append(
            {
                "phase": "overall",
                "objective": sv.objective_unit,
                "status": sv.status,
                "value": sv.objective,
                "bound": sv.bound,
                "time (s)": sv.solve_time_s,
                "note": f"{sv.planner}, gap {100 * sv.gap:.2f} %, seed {sv.seed}, "
                f"{sv.workers} worker(s)"
                + ("; stopped by the wall-clock cap" if sv.wall_clock_stop else ""),
            }
        )
        cols = ["phase", "objective", "status", "value", "bound", "time (s)", "note"]
        who = f"<h3>{html.escape(s.spacecraft)}</h3>" if len(schedules) > 1 else ""
        parts.append(who + _table(rows, cols))
        if len(schedules) > 1 and all(x.solver == sv for x in schedules):
            break  # a joint plan: one solve for all
    return _section("solver", "Solver phases", "".join(parts))


def _timelines(schedule: Schedule) -> list[Timeline]:
    """A timeline towards each of the schedule's sources."""
    sc = schedule.scenario
    craft = sc.craft(schedule.spacecraft)
    start = parse_iso_utc(schedule.start_utc)
    return [
        compute_timeline(sc, sc.source(name), start, schedule.days, spacecraft=craft)
        for name in schedule.sources
    ]


def _spacecraft(schedule: Schedule, tls: list[Timeline], joint: bool) -> str:
    """Windows over the activities and (u,v) coverage, a pair of figures per source (each
    has windows and an image of its own), then the battery and the activity table."""
    figures: dict[str, str] = {}
    square: list[str] = []
    for tl in tls:
        of = f" of {tl.source.name}" if len(tls) > 1 else ""
        figures[f"constraint windows{of} (roll plan) over the scheduled activities"] = _png(
            plot_schedule_timeline(tl, schedule)
        )
        if not joint:
            title = f"(u,v) coverage{of}: scheduled against what both ends could see"
            figures[title] = _png(plot_uv_schedule(tl, schedule))
            square.append(title)
    if schedule.soc is not None:
        figures["battery"] = _png(plot_soc(schedule))
    table = schedule.activity_table()
    acts: list[dict[str, Any]] = [
        {str(k): v for k, v in r.items()} for r in table.to_dict(orient="records")
    ]
    cols = [c for c in table.columns if table[c].notna().any()]
    notes = "".join(f"<li>{html.escape(x)}</li>" for x in schedule.explanation)
    body = (
        (f"<ul>{notes}</ul>" if notes else "")
        + _figures(figures, tuple(square))
        + f"<h3>Activities</h3>{_table(acts, cols)}"
    )
    return _section(f"spacecraft-{_ident(schedule.spacecraft)}", schedule.spacecraft, body)


def _joint(schedules: list[Schedule], timelines: list[Timeline]) -> str:
    first = schedules[0]
    sc = first.scenario
    layers = joint_uv_layers(schedules, timelines)
    uv = "(u,v) coverage: space-ground and space-space, scheduled and unused"
    figures = {
        uv: _png(plot_uv_joint(layers, sc.mission, title=plan_title(schedules, "(u,v) coverage")))
    }
    t = timelines[0].grid
    rows: dict[str, list[tuple[float, float]]] = {}
    both = np.ones(t.size, bool)
    for s in schedules:
        data = s.taking_data(t)
        both &= data
        rows[s.spacecraft] = IntervalSet.from_mask(t, data).to_data()
    rows["all at once"] = IntervalSet.from_mask(t, both).to_data()
    title = plan_title(schedules, "data taking, and all at once")
    figures["data taking"] = _png(
        plot_joint_activities(rows, first.days * 24, first.start_utc, title=title)
    )
    return _section("joint", "Joint figures", _figures(figures, (uv,)))


def _constraints(timelines: list[Timeline]) -> str:
    texts = []
    for tl in timelines:
        text = windows_text(tl, tl.table(), loss_percent(uv_points(tl)))
        texts.append(f"<pre>{html.escape(text)}</pre>")
    return _section("constraints", "Constraint summary", "".join(texts))


def _stations(tables: dict[str, pd.DataFrame], several: bool, sources: int = 1) -> str:
    """Each station's table; the spacecraft column with several spacecraft, the source
    column of radio scans with several sources."""
    parts = []
    for name, table in tables.items():
        radio = bool(len(table)) and table.station_type.iloc[0] == "radio"
        code = table.station_code.iloc[0] if len(table) else ""
        if not len(table):
            parts.append(f"<h3>{html.escape(name)}</h3><p>no pass, link or scan.</p>")
            continue
        cols = RADIO_COLUMNS if radio else OPTICAL_COLUMNS
        if not several:
            cols = [c for c in cols if c != "spacecraft"]
        if sources < 2:
            cols = [c for c in cols if c != "source"]
        rows = [{str(k): v for k, v in r.items()} for r in table.to_dict(orient="records")]
        what = "VEX scans" if radio else "passes, links and handovers"
        parts.append(
            f"<h3>{html.escape(name)} ({html.escape(str(code))}): {len(table)} {what}</h3>"
            + _table(rows, cols)
        )
    return _section("stations", "Stations: passes and scans", "".join(parts))


def _provenance(manifest: PlanManifest | None, schedules: list[Schedule]) -> str:
    digest = scenario_sha256(schedules[0].scenario.model_dump(mode="json"))
    rec = manifest.provenance if manifest is not None else None
    rows: list[dict[str, Any]] = [
        {
            "item": "made by",
            "value": f"vlbisched {rec.vlbisched_version}" if rec else "not recorded",
        },
        {"item": "scenario SHA-256", "value": rec.scenario_sha256 if rec else digest},
        {"item": "command", "value": (rec.command or "from Python") if rec else "not recorded"},
        {
            "item": "created (UTC)",
            "value": rec.created_utc.strftime(STAMP) if rec else "not recorded",
        },
        {"item": "report made by", "value": f"vlbisched {package_version()}"},
    ]
    if rec is not None and rec.scenario_sha256 != digest:
        rows.append(
            {"item": "warning", "value": f"the schedules' scenario hashes to {digest} instead"}
        )
    return _section("provenance", "Provenance", _table(rows, ["item", "value"]))


def _ident(name: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in name).lower()


def render_report(
    manifest: PlanManifest | None, schedules: list[Schedule], revalidate: bool = False
) -> str:
    """One page for a plan of N >= 1 spacecraft (see the module docstring). The verdict is
    the manifest's when it has one, else (or with ``revalidate``) checked again."""
    first = schedules[0]
    sc = first.scenario
    by_source = [_timelines(s) for s in schedules]
    timelines = [tls[0] for tls in by_source]
    tables = station_tables(schedules)
    joint = len(schedules) > 1
    body = _verdict(manifest, schedules, revalidate)
    body += _plan_summary(manifest, schedules)
    body += _gantt(schedules, tables)
    body += _solver(schedules)
    if joint:
        body += _joint(schedules, timelines)
    for s, tls in zip(schedules, by_source, strict=True):
        body += _spacecraft(s, tls, joint)
    body += _constraints([tl for tls in by_source for tl in tls])
    body += _stations(tables, joint, len(first.sources))
    body += _provenance(manifest, schedules)
    return _page(
        f"{sc.name} {', '.join(s.spacecraft for s in schedules)}: {', '.join(first.sources)}, "
        f"{first.start_utc} for {first.days:g} d at {sc.mission.frequency_ghz:g} GHz",
        body,
    )


def write_plan_report(plan: str | Path, path: str | Path, revalidate: bool = False) -> Path:
    """The report of a plan folder or a schedule file."""
    manifest, schedules = load_plan(plan)
    return write_text(path, render_report(manifest, schedules, revalidate))
