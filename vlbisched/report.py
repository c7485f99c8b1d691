"""A self-contained HTML report of a schedule: figures embedded, tables inline, no links out.

The page checks its own images once loaded and records the count on ``<body>``
(``data-images-loaded``), which the tests read back from headless Chromium.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from vlbisched.ephemeris import parse_iso_utc
from vlbisched.io import write_text
from vlbisched.plots import plot_soc, plot_timeline, plot_uv
from vlbisched.schedule import Schedule
from vlbisched.timeline import PLAN, compute_timeline
from vlbisched.uv import uv_points

__all__ = ["render_report", "write_report"]

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.85em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; }
th { background: #f2f2f2; } img { max-width: 100%; border: 1px solid #eee; }
.figures { display: grid; grid-template-columns: 1fr 1fr; gap: 1em; }
"""

CHECK = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute("data-images-loaded", ok + "/" + imgs.length);
});
"""


def _png(ax: Any) -> str:
    fig = ax.figure
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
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
    if v is None or (isinstance(v, float) and v != v):
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def activity_axes(schedule: Schedule, ax: Any) -> Any:
    """Activities in rows beneath a timeline: scans, links per station, slews, desats."""
    rows: dict[str, list[tuple[float, float]]] = {}
    colours = {
        "scan": "tab:blue",
        "slew": "tab:orange",
        "desaturation": "tab:red",
        "handover": "black",
        "blackout": "grey",
    }
    for a in schedule.activities:
        label = f"link {a.station}" if a.kind == "link" else a.kind
        rows.setdefault(label, []).append((a.start_s / 3600, a.duration_s / 3600))
    for y, (label, bars) in enumerate(sorted(rows.items())):
        kind = label.split()[0]
        ax.broken_barh(bars, (y - 0.35, 0.7), color=colours.get(kind, "tab:purple"))
    ax.set_yticks(range(len(rows)), sorted(rows), fontsize=8)
    ax.set_xlim(0, schedule.days * 24)
    ax.set_xlabel(f"hours since {schedule.start_utc}")
    ax.set_title("scheduled activities", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    return ax


def render_report(schedule: Schedule) -> str:
    sc = schedule.scenario
    craft = next(c for c in sc.spacecraft if c.name == schedule.spacecraft)
    start = parse_iso_utc(schedule.start_utc)
    tl = compute_timeline(sc, sc.source(schedule.source), start, schedule.days, spacecraft=craft)
    n_rows = len(tl.constraints) + 1
    _fig, (top, bottom) = plt.subplots(
        2,
        1,
        figsize=(11, 0.3 * n_rows + 3.5),
        sharex=True,
        gridspec_kw={"height_ratios": [n_rows, 6]},
    )
    plot_timeline(tl, PLAN, ax=top)
    activity_axes(schedule, bottom)
    figures = {"Constraint windows (roll plan) and the schedule": _png(top)}
    points = uv_points(tl)
    links = [a for a in schedule.activities if a.kind == "link"]
    taken = np.zeros(points.t.size, bool)
    for lk in links:
        taken |= (points.t >= lk.start_s) & (points.t < lk.end_s)
    points.holds["combined"] = taken
    figures["(u,v) coverage: scheduled against what both ends could see"] = _png(
        plot_uv(
            points, title="scheduled and unused (u,v) points", labels=("scheduled", "not scheduled")
        )
    )
    if schedule.soc is not None:
        figures["Battery"] = _png(plot_soc(schedule))
    sv, mt = schedule.solver, schedule.metrics
    summary: list[dict[str, Any]] = [
        {"item": "scenario", "value": sc.name},
        {"item": "spacecraft", "value": craft.name},
        {"item": "source", "value": schedule.source},
        {"item": "start (UTC)", "value": schedule.start_utc},
        {"item": "days", "value": schedule.days},
        {"item": "planner", "value": schedule.planner},
        *(
            {"item": f"solver {k}", "value": sv.get(k)}
            for k in ("status", "objective", "bound", "gap", "solve_time_s")
            if k in sv
        ),
        *({"item": k, "value": v} for k, v in mt.items()),
    ]
    table = schedule.activity_table()
    acts: list[dict[str, Any]] = [
        {str(k): v for k, v in r.items()} for r in table.to_dict(orient="records")
    ]
    cols = [c for c in table.columns if table[c].notna().any()]
    imgs = "".join(
        f'<figure><img alt="{html.escape(t)}" src="data:image/png;base64,{b64}">'
        f"<figcaption>{html.escape(t)}</figcaption></figure>"
        for t, b64 in figures.items()
    )
    title = f"{sc.name}: {schedule.source} from {schedule.start_utc}"
    notes = "".join(f"<li>{html.escape(x)}</li>" for x in schedule.explanation)
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style>"
        f"<script>{CHECK}</script></head><body>"
        f"<h1>{html.escape(title)}</h1>"
        f"<h2>Summary</h2>{_table(summary, ['item', 'value'])}"
        + (f"<ul>{notes}</ul>" if notes else "")
        + f'<h2>Figures</h2><div class="figures">{imgs}</div>'
        f"<h2>Activities</h2>{_table(acts, cols)}"
        "</body></html>\n"
    )


def write_report(schedule: Schedule, path: str | Path) -> Path:
    return write_text(path, render_report(schedule))
