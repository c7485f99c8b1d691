"""Figures. Every function takes an optional ``ax`` and returns the axes it drew on."""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MultipleLocator

from vlbisched.core.timeline import PLAN, RollKey, Timeline, roll_label
from vlbisched.io import write_atomic

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vlbisched.core.uv import UVPoints
    from vlbisched.scenario import Mission

__all__ = [
    "plan_title",
    "plot_activities",
    "plot_attitude_sphere",
    "plot_joint_activities",
    "plot_schedule_timeline",
    "plot_season_losses",
    "plot_soc",
    "plot_sweep",
    "plot_timeline",
    "plot_uv",
    "plot_uv_joint",
    "plot_uv_schedule",
    "plot_uv_season",
    "save_figure",
    "timeline_title",
    "utc_clock_axis",
]

ROLE_COLOURS = {
    "spacecraft": "tab:blue",
    "link": "tab:purple",
    "ground": "tab:green",
    "informative": "tab:orange",
}
ROLE_LABELS = {
    "spacecraft": "spacecraft rule",
    "link": "optical link",
    "ground": "ground telescope sees the source",
    "informative": "informative only",
}


def _hour_step(hours: float) -> float:
    """A tick step (h) that gives about 6 to 14 labelled ticks over ``hours``."""
    for step in (1, 2, 3, 6, 12, 24, 48, 168):
        if hours / step <= 14:
            return float(step)
    return 24.0 * 30


def utc_clock_axis(ax: Axes, start_utc: datetime | str, hours: float) -> Axes:
    """Label an x axis in hours since ``start_utc`` with UTC clock times: ``HH:MM`` and, at
    each new day, the date beneath. The data stay in hours since the start."""
    from vlbisched.core.ephemeris import parse_iso_utc

    start = parse_iso_utc(start_utc) if isinstance(start_utc, str) else start_utc
    step = _hour_step(hours)

    def label(x: float, _pos: int) -> str:
        when = start + timedelta(hours=float(x))
        when = when.replace(second=0, microsecond=0) + timedelta(minutes=round(when.second / 60))
        if step >= 24:
            return f"{when:%d %b}"
        clock = f"{when:%H:%M}"
        return f"{clock}\n{when:%d %b}" if when.hour == 0 and when.minute == 0 else clock

    ax.set_xlim(0, hours)
    ax.xaxis.set_major_locator(MultipleLocator(step))
    ax.xaxis.set_major_formatter(FuncFormatter(label))
    ax.set_xlabel(f"UTC (from {start:%Y-%m-%d %H:%M})")
    ax.grid(axis="x", alpha=0.3)
    return ax


def timeline_title(tl: Timeline, what: str) -> str:
    """Spacecraft, source, date, length and frequency: what every figure of a day names."""
    h = tl.horizon
    days = h.duration_s / 86400
    return (
        f"{tl.scenario.name} {tl.spacecraft.name}: {tl.source.name}, "
        f"{h.start_utc:%Y-%m-%d}{f' + {days:g} d' if days != 1 else ''}, "
        f"{tl.scenario.mission.frequency_ghz:g} GHz: {what}"
    )


def plan_title(schedules: Any, what: str) -> str:
    """A plan figure's title: scenario, spacecraft, source, date, length and frequency."""
    first = schedules[0]
    sc = first.scenario
    days = f" + {first.days:g} d" if first.days != 1 else ""
    return (
        f"{sc.name} {', '.join(s.spacecraft for s in schedules)}: {' + '.join(first.sources)}, "
        f"{first.start_utc[:10]}{days}, {sc.mission.frequency_ghz:g} GHz: {what}"
    )


def _never_note(tl: Timeline, name: str, roll: RollKey) -> str:
    """Why a constraint's row is empty: what it asks, and how far it stays from holding."""
    c = tl.constraint(name)
    key = roll if c.roll_dependent else None
    margin = tl.grid_margins.get((name, key))
    short = ""
    if margin is not None and margin.size:
        short = f", {-float(np.max(margin)):.1f} deg short at best"
    role = "; informative, not a rule of the plan" if c.role == "informative" else ""
    return f"never holds: {c.description or name}{short}{role}"


def plot_timeline(
    tl: Timeline, roll: RollKey = PLAN, ax: Axes | None = None, legend: bool = True
) -> Axes:
    """One row per constraint window on a UTC clock axis, the combined window last, coloured
    by role; an empty row says why it is empty."""
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 0.32 * (len(tl.constraints) + 2) + 1.6))
    rows = [(c.name, tl.window(c.name, roll), ROLE_COLOURS[c.role]) for c in tl.constraints]
    rows.append(("combined", tl.combined(roll), "black"))
    hours = tl.horizon.duration_s / 3600
    for y, (name, w, colour) in enumerate(reversed(rows)):
        bars = [(s / 3600, (e - s) / 3600) for s, e in w]
        ax.broken_barh(bars, (y - 0.35, 0.7), color=colour)
        if not bars and name != "combined":
            ax.text(
                0.01 * hours,
                y,
                _never_note(tl, name, roll),
                va="center",
                fontsize=7,
                color="dimgrey",
                style="italic",
            )
    ax.set_yticks(range(len(rows)), [r[0] for r in reversed(rows)], fontsize=8)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    utc_clock_axis(ax, tl.horizon.start_utc, hours)
    ax.set_title(
        timeline_title(tl, f"constraint windows, roll {roll_label(roll)}"),
        fontsize=10,
        pad=18 if legend else 6,
    )
    if legend:
        roles = sorted({c.role for c in tl.constraints}, key=list(ROLE_COLOURS).index)
        handles = [Patch(color=ROLE_COLOURS[r], label=ROLE_LABELS[r]) for r in roles]
        handles.append(Patch(color="black", label="combined: every spacecraft rule at once"))
        ax.legend(
            handles=handles,
            loc="lower left",
            bbox_to_anchor=(0, 1.005),
            ncol=len(handles),
            fontsize=7,
            frameon=False,
            borderaxespad=0,
        )
    ax.tick_params(axis="x", labelbottom=True)
    return ax


def plot_uv(
    points: UVPoints,
    mission: Mission,
    ax: Axes | None = None,
    title: str = "",
    labels: tuple[str, str] = ("observable", "lost to constraints"),
) -> Axes:
    """(u,v) points kept by the combined window, and those lost, with the long-baseline
    circle where it means something (:func:`long_baseline_ring`)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7.2, 7.6))
    kept = points.kept()
    lost = points.visible & ~kept
    return _uv_axes(
        ax,
        (points.u_glambda[lost], points.v_glambda[lost]),
        (points.u_glambda[kept], points.v_glambda[kept]),
        (labels[1], labels[0]),
        mission,
        max(
            np.max(np.abs(points.u_glambda), initial=1), np.max(np.abs(points.v_glambda), initial=1)
        ),
        title or "space-ground (u,v) coverage",
        size=2,
    )


def _uv_axes(
    ax: Axes,
    back: tuple[Any, Any],
    front: tuple[Any, Any],
    labels: tuple[str, str],
    mission: Mission,
    extent: float,
    title: str,
    size: float,
) -> Axes:
    """Two sets of (u,v) points with their conjugates, and the long-baseline circle."""
    layers = [(labels[0], *back, "lightgrey"), (labels[1], *front, "tab:blue")]
    return _uv_layers(ax, layers, mission, extent, title, size)


def earth_diameter_glambda(mission: Mission) -> float:
    """The longest ground-ground baseline, the Earth's diameter, in Glambda at the mission's
    frequency."""
    return 2e3 * mission.earth.radius_km / mission.wavelength_m / 1e9


def long_baseline_ring(mission: Mission, extent: float) -> tuple[bool, str]:
    """Whether the long-baseline circle (``mission.long_baseline_glambda``) means something on
    a plot reaching ``extent`` Glambda, and its label or the reason it is left out.

    It marks baselines no ground pair can form only when it lies beyond the Earth's
    diameter at the mission's frequency (13.6 Glambda at 320 GHz, 29.4 at 690 GHz); inside
    that, ground-ground baselines reach it too and the circle separates nothing."""
    thr = mission.long_baseline_glambda
    km = thr * 1e9 * mission.wavelength_m / 1e3
    earth = earth_diameter_glambda(mission)
    if thr <= earth:
        return False, (
            f"no {thr:g} G$\\lambda$ circle: at {mission.frequency_ghz:g} GHz the Earth's "
            f"diameter is {earth:.1f} G$\\lambda$"
        )
    if thr >= extent:
        return False, f"no baseline reaches {thr:g} G$\\lambda$"
    return True, (
        f"{thr:g} G$\\lambda$ = {km:,.0f} km at {mission.frequency_ghz:g} GHz (long baselines)"
    )


def _uv_layers(
    ax: Axes,
    layers: list[tuple[str, Any, Any, str]],
    mission: Mission,
    extent: float,
    title: str,
    size: float,
) -> Axes:
    """(u,v) point sets (label, u, v, colour), drawn in order with their conjugates; empty sets
    are left out of the legend. The Earth's diameter and, where it means something, the
    long-baseline circle. The legend sits under the axes, clear of the tracks."""
    for sign in (1, -1):  # a visibility and its conjugate
        for label, u, v, colour in layers:
            if np.size(u) == 0:
                continue
            ax.scatter(sign * u, sign * v, s=size, color=colour, label=label if sign == 1 else None)
    earth = earth_diameter_glambda(mission)
    ax.add_patch(
        plt.Circle(
            (0, 0),
            earth,
            fill=False,
            ls=":",
            color="dimgrey",
            label=f"Earth's diameter, {earth:.1f} G$\\lambda$",
        )
    )
    ring, text = long_baseline_ring(mission, extent)
    if ring:
        ax.add_patch(
            plt.Circle(
                (0, 0),
                mission.long_baseline_glambda,
                fill=False,
                ls="--",
                color="tab:red",
                label=text,
            )
        )
    else:
        ax.plot([], [], " ", label=text)  # the reason, as a legend line
    lim = 1.05 * max(extent, earth)
    ax.set_xlim(lim, -lim)  # u increases to the east (left)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("u (G$\\lambda$)")
    ax.set_ylabel("v (G$\\lambda$)")
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=2,
        fontsize=8,
        markerscale=6 / size,
        frameon=False,
    )
    ax.set_title(title, fontsize=10)
    return ax


def plot_uv_joint(
    layers: dict[str, tuple[Any, Any]],
    mission: Mission,
    ax: Axes | None = None,
    title: str = "",
) -> Axes:
    """A joint plan's (u,v) coverage: ``layers`` maps a label to (u, v) in Glambda, drawn in
    order; a label starting with "not scheduled" is drawn grey, the others in turn colours.
    Empty layers keep their colour but stay out of the legend."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7.6, 8.2))
    colours = iter(["tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown"])
    drawn = []
    for label, (u, v) in layers.items():
        colour = "lightgrey" if label.startswith("not scheduled") else next(colours)
        drawn.append((label, np.asarray(u), np.asarray(v), colour))
    extent = max(
        (float(np.abs(x).max(initial=1)) for _, u, v, _ in drawn for x in (u, v)), default=1
    )
    return _uv_layers(ax, drawn, mission, extent, title or "joint (u,v) coverage", size=2)


ACTIVITY_COLOURS = {
    "scan": "tab:blue",
    "link": "tab:purple",
    "slew": "tab:orange",
    "desaturation": "tab:red",
    "handover": "black",
    "calibration": "gold",
    "charge": "yellowgreen",
    "blackout": "grey",
    "pass": "thistle",
    "radio scan": "tab:green",
}


def _hours(table: Any, start: datetime) -> list[tuple[float, float]]:
    t0 = np.datetime64(start.replace(tzinfo=None), "ns")
    a = (table.start_utc.dt.tz_localize(None).to_numpy() - t0) / np.timedelta64(1, "s") / 3600
    b = (table.end_utc.dt.tz_localize(None).to_numpy() - t0) / np.timedelta64(1, "s") / 3600
    return [(float(x), float(y - x)) for x, y in zip(a, b, strict=True)]


def plot_activities(
    schedule: Any, stations: dict[str, Any] | None = None, ax: Axes | None = None
) -> Axes:
    """A Gantt of a schedule on a UTC clock axis: the spacecraft's scans, slews,
    desaturations, handovers, calibration gaps, charges and blackouts, then one row per
    station from its station table (``stations``, as
    :func:`vlbisched.outputs.exports.station_tables` gives): an optical station's passes
    (light) and link sessions (dark), a radio telescope's VEX scans."""
    rows: list[tuple[str, list[tuple[str, list[tuple[float, float]]]]]] = []
    several = len(schedule.sources) > 1
    for kind in ACTIVITY_COLOURS:
        if kind in ("link", "pass", "radio scan"):
            continue  # the station rows
        acts = schedule.of_kind(kind)
        # Several sources: a row of scans per source, so the figure shows which is observed.
        groups = (
            [
                (f" {n}", [a for a in acts if (a.source or schedule.sources[0]) == n])
                for n in schedule.sources
            ]
            if several and kind == "scan"
            else [("", acts)]
        )
        for suffix, group in groups:
            if group:
                bars = [(a.start_s / 3600, a.duration_s / 3600) for a in group]
                rows.append((f"{schedule.spacecraft} {kind}{suffix}", [(kind, bars)]))
    start = schedule.horizon().start_utc
    if stations is None:  # no station tables: the link sessions, a row per station
        links: dict[str, list[tuple[float, float]]] = {}
        for a in schedule.of_kind("link"):
            links.setdefault(f"link {a.station}", []).append(
                (a.start_s / 3600, a.duration_s / 3600)
            )
        rows += [(label, [("link", bars)]) for label, bars in sorted(links.items())]
    for name, table in (stations or {}).items():
        mine = table[table.spacecraft.fillna("").str.contains(schedule.spacecraft, regex=False)]
        if table.station_type.iloc[0:1].eq("radio").all() and len(table):
            rows.append((name, [("radio scan", _hours(mine, start))]))
        else:
            layers = [(k, _hours(mine[mine.kind == k], start)) for k in ("pass", "link")]
            rows.append((name, layers))
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 0.3 * len(rows) + 1.8))
    for y, (_, layers) in enumerate(reversed(rows)):
        for kind, bars in layers:
            height = 0.7 if kind != "pass" else 0.8
            ax.broken_barh(bars, (y - height / 2, height), color=ACTIVITY_COLOURS[kind])
    ax.set_yticks(range(len(rows)), [r[0] for r in reversed(rows)], fontsize=8)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    utc_clock_axis(ax, start, schedule.days * 24)
    kinds = [k for _, layers in rows for k, bars in layers if bars]
    handles = [Patch(color=c, label=k) for k, c in ACTIVITY_COLOURS.items() if k in kinds]
    ax.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0, 1.01),
        ncol=max(len(handles), 1),
        fontsize=7,
        frameon=False,
        borderaxespad=0,
    )
    ax.set_title(
        f"{schedule.scenario.name} {schedule.spacecraft}: {' + '.join(schedule.sources)}, "
        f"{start:%Y-%m-%d}, {schedule.scenario.mission.frequency_ghz:g} GHz: activities "
        "and stations",
        fontsize=10,
        pad=18,
    )
    return ax


def plot_schedule_timeline(tl: Timeline, schedule: Any) -> Axes:
    """The constraint windows (roll plan) over the schedule's spacecraft activities, on one
    UTC clock axis; returns the upper axes (their figure holds both). A schedule of several
    sources takes one figure per source (``tl`` towards it): each source has windows of its
    own, and the activities below show which source each scan observes."""
    n_rows = len(tl.constraints) + 1
    kinds = {a.kind for a in schedule.activities if a.kind not in ("link", "scan")}
    kinds |= {f"scan {a.source}" for a in schedule.of_kind("scan")}
    kinds |= {f"link {a.station}" for a in schedule.of_kind("link")}
    _fig, (top, bottom) = plt.subplots(
        2,
        1,
        figsize=(12, 0.3 * (n_rows + len(kinds)) + 3.2),
        sharex=True,
        gridspec_kw={"height_ratios": [n_rows, max(len(kinds), 2)]},
    )
    plot_timeline(tl, PLAN, ax=top)
    plot_activities(schedule, None, ax=bottom)
    bottom.set_title("")
    top.tick_params(axis="x", labelbottom=True)
    return top


def plot_uv_schedule(tl: Timeline, schedule: Any, ax: Axes | None = None) -> Axes:
    """Space-ground (u,v) points the schedule takes against those both ends could see, of
    the timeline's source (one figure per source: each source is an image of its own)."""
    from vlbisched.core.uv import uv_points

    points = uv_points(tl)
    points.holds["combined"] = schedule.taking_data(points.t, tl.source.name)
    return plot_uv(
        points,
        tl.scenario.mission,
        ax=ax,
        title=timeline_title(tl, "(u,v) coverage scheduled"),
        labels=("scheduled", "not scheduled"),
    )


def plot_joint_activities(
    rows: dict[str, list[tuple[float, float]]],
    hours: float,
    start_utc: str,
    ax: Axes | None = None,
    title: str = "",
) -> Axes:
    """One row of bars (start_s, end_s) per label, top to bottom: each spacecraft's data
    taking, then (last, in black) the time they all take data."""
    if ax is None:
        _, ax = plt.subplots(figsize=(11, 0.45 * len(rows) + 1.4))
    colours = ["tab:blue", "tab:green", "tab:purple", "tab:orange"]
    for i, spans in enumerate(rows.values()):
        bars = [(a / 3600, (b - a) / 3600) for a, b in spans]
        last = i == len(rows) - 1  # the time all take data, in black
        colour = "black" if last else colours[i % len(colours)]
        ax.broken_barh(bars, (len(rows) - 1 - i - 0.35, 0.7), color=colour)
    ax.set_yticks(range(len(rows)), list(reversed(rows)), fontsize=8)
    utc_clock_axis(ax, start_utc, hours)
    ax.set_title(title or "data taking of each spacecraft, and all at once", fontsize=10)
    return ax


def plot_soc(schedule: Any, ax: Axes | None = None) -> Axes:
    """Battery state of charge over a schedule, with its minimum and the scans shaded."""
    if ax is None:
        _, ax = plt.subplots(figsize=(10, 3.2))
    t, wh = schedule.soc
    ax.plot(t / 3600, wh, color="tab:green", label="state of charge")
    floor = schedule._floor_wh()
    ax.axhline(floor, color="tab:red", ls="--", label=f"minimum {floor:g} Wh")
    for a in schedule.of_kind("scan"):
        ax.axvspan(a.start_s / 3600, a.end_s / 3600, color="tab:blue", alpha=0.12)
    ax.set_ylabel("charge (Wh)")
    utc_clock_axis(ax, schedule.start_utc, schedule.days * 24)
    ax.set_title(plan_title([schedule], "battery (scans shaded)"), fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def plot_season_losses(table: Any, ax: Axes | None = None) -> Axes:
    """Share of (u,v) points each constraint loses, day by day."""
    if ax is None:
        _, ax = plt.subplots(figsize=(10, 4))
    dates = np.array(table["date"], dtype="datetime64[D]")
    for col in [c for c in table.columns if c.startswith("loss_") and c.endswith("_percent")]:
        name = col.removeprefix("loss_").removesuffix("_percent")
        style: dict[str, Any] = {"lw": 2 if name.endswith("combined") else 1}
        if name == "combined":
            style["color"] = "black"
        ax.plot(dates, table[col], label=name, **style)
    ax.set_ylabel("(u,v) points lost (%)")
    ax.set_ylim(0, 100)
    ax.set_title("losses across the season", fontsize=10)
    ax.legend(fontsize=7, ncol=3, loc="lower right")
    ax.grid(alpha=0.3)
    ax.figure.autofmt_xdate()
    return ax


def plot_uv_season(
    samples: dict[str, Any], mission: Mission, ax: Axes | None = None, title: str = ""
) -> Axes:
    """The season's planned (u,v) coverage against the unconstrained one."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7.2, 7.6))
    return _uv_axes(
        ax,
        (samples["u_all"], samples["v_all"]),
        (samples["u_planned"], samples["v_planned"]),
        ("unconstrained", "scheduled"),
        mission,
        max(np.abs(samples["u_all"]).max(initial=1), np.abs(samples["v_all"]).max(initial=1)),
        title or "season (u,v) coverage",
        size=1,
    )


def plot_attitude_sphere(
    tracks: Any, placement: Any = None, ax: Axes | None = None, stride: int = 7, top: int = 10
) -> Axes:
    """Body-frame tracks of the Sun, Earth and Moon (equal-area Mollweide projection), with
    the best directions of a placement and the spacecraft axes."""
    if ax is None:
        fig = plt.figure(figsize=(10, 5.4))
        ax = fig.add_subplot(projection="mollweide")

    def lonlat(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.arctan2(v[..., 1], v[..., 0]), np.arcsin(np.clip(v[..., 2], -1, 1))

    colours = {"sun": "gold", "earth": "tab:blue", "moon": "grey"}
    for body, colour in colours.items():
        pts = np.concatenate([per[body][::stride] for per in tracks.vectors.values()])
        lon, lat = lonlat(pts)
        ax.scatter(lon, lat, s=1, color=colour, alpha=0.4, label=f"{body} (body frame)")
    for name, v in {"+X": (1, 0, 0), "+Y": (0, 1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1)}.items():
        lon, lat = lonlat(np.array(v, dtype=float))
        ax.plot(lon, lat, "k+", ms=10)
        ax.annotate(name, (lon, lat), textcoords="offset points", xytext=(4, 4), fontsize=8)
    if placement is not None:
        best = np.array([v for v, _ in placement.ranked(top)])
        lon, lat = lonlat(best)
        ax.scatter(
            lon,
            lat,
            marker="*",
            s=90,
            color="tab:red",
            edgecolor="k",
            label=f"best {top} for the {placement.component}",
        )
        if placement.pair is not None:
            lon, lat = lonlat(placement.candidates[list(placement.pair)])
            ax.scatter(
                lon, lat, marker="D", s=60, color="tab:green", edgecolor="k", label="best pair"
            )
    ax.grid(alpha=0.3)
    ax.set_xlabel("body-frame longitude, atan2(y, x)")
    ax.set_ylabel("body-frame latitude, asin(z)")
    ax.legend(loc="lower right", fontsize=7, markerscale=3)
    ax.set_title("attitude sphere", fontsize=10)
    return ax


def plot_sweep(table: Any, params: list[str], metric: str, ax: Axes | None = None) -> Axes:
    """A metric (mean over days) against one swept parameter (line) or two (heatmap)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    means = table.groupby(params[:2])[metric].mean()
    if len(params) == 1:
        ax.plot(means.index, means.values, "o-")
        ax.set_xlabel(params[0])
        ax.set_ylabel(f"{metric} (mean per day)")
    else:
        grid = means.unstack(params[1])
        im = ax.imshow(grid.values, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(grid.shape[1]), [f"{v:g}" for v in grid.columns])
        ax.set_yticks(range(grid.shape[0]), [f"{v:g}" for v in grid.index])
        ax.set_xlabel(params[1])
        ax.set_ylabel(params[0])
        for (i, j), value in np.ndenumerate(grid.values):
            ax.text(j, i, f"{value:.1f}", ha="center", va="center", color="w", fontsize=8)
        ax.figure.colorbar(im, ax=ax, label=f"{metric} (mean per day)")
    ax.set_title(metric, fontsize=10)
    return ax


def plot_allsky(sky: Any, columns: list[str] | None = None) -> Any:
    """Sky maps (RA, Dec) of the (u,v) loss per constraint at opposition, one panel each;
    ``sky`` an :class:`~vlbisched.operations.allsky.AllSky`. Returns the first axes."""
    cols = columns or [c for c in sky.table.columns if c.startswith("loss_")]
    ncol = min(3, len(cols))
    nrow = -(-len(cols) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.6 * nrow), squeeze=False)
    half = sky.step_deg / 2
    for ax, col in zip(axes.ravel(), cols, strict=False):
        ra, dec, z = sky.grid(col)
        extent = (ra[-1] + half, ra[0] - half, dec[0] - half, dec[-1] + half)
        mesh = ax.imshow(
            z[:, ::-1],
            origin="lower",
            extent=extent,
            vmin=0,
            vmax=100,
            aspect="auto",
            cmap="magma_r",
        )
        ax.set_title(col.removeprefix("loss_").removesuffix("_percent"), fontsize=9)
        ax.set_xlabel("RA (deg)", fontsize=8)
        ax.set_ylabel("Dec (deg)", fontsize=8)
        ax.tick_params(labelsize=7)
        fig.colorbar(mesh, ax=ax).set_label("(u,v) points lost (%)", fontsize=7)
    for ax in axes.ravel()[len(cols) :]:
        ax.set_visible(False)
    fig.suptitle("(u,v) loss at opposition (RA increasing to the left)", fontsize=10)
    return axes[0, 0]


def save_figure(ax: Axes | Any, path: str | Path) -> Path:
    fig: Any = ax.figure
    fig.tight_layout()

    def write(tmp: Path) -> None:
        fig.savefig(
            tmp, dpi=120, format=Path(path).suffix.lstrip(".") or "png", bbox_inches="tight"
        )

    out = write_atomic(path, write)
    plt.close(fig)
    return out
