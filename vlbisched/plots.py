"""Figures. Every function takes an optional ``ax`` and returns the axes it drew on."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vlbisched.io import write_atomic
from vlbisched.timeline import PLAN, RollKey, Timeline, roll_label

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vlbisched.uv import UVPoints

__all__ = ["plot_soc", "plot_timeline", "plot_uv", "save_figure"]

ROLE_COLOURS = {
    "spacecraft": "tab:blue",
    "link": "tab:purple",
    "ground": "tab:green",
    "informative": "tab:orange",
}


def plot_timeline(tl: Timeline, roll: RollKey = PLAN, ax: Axes | None = None) -> Axes:
    """One row per constraint window (hours since the start), the combined window last."""
    if ax is None:
        _, ax = plt.subplots(figsize=(11, 0.32 * (len(tl.constraints) + 2) + 1.2))
    rows = [(c.name, tl.window(c.name, roll), ROLE_COLOURS[c.role]) for c in tl.constraints]
    rows.append(("combined", tl.combined(roll), "black"))
    for y, (_, w, colour) in enumerate(reversed(rows)):
        bars = [(s / 3600, (e - s) / 3600) for s, e in w]
        ax.broken_barh(bars, (y - 0.35, 0.7), color=colour)
    ax.set_yticks(range(len(rows)), [r[0] for r in reversed(rows)], fontsize=8)
    ax.set_xlim(0, tl.horizon.duration_s / 3600)
    ax.set_xlabel(f"hours since {tl.horizon.start_utc:%Y-%m-%d %H:%M} UTC")
    ax.set_title(
        f"{tl.scenario.name}: {tl.source.name} windows, roll {roll_label(roll)}", fontsize=10
    )
    ax.grid(axis="x", alpha=0.3)
    return ax


def plot_uv(points: UVPoints, ax: Axes | None = None, title: str = "") -> Axes:
    """(u,v) points kept by the combined window, and those lost, with the long-baseline circle."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 6.4))
    kept = points.kept()
    lost = points.visible & ~kept
    for sign in (1, -1):  # a visibility and its conjugate
        ax.scatter(
            sign * points.u_glambda[lost],
            sign * points.v_glambda[lost],
            s=2,
            color="lightgrey",
            label="lost to constraints" if sign == 1 else None,
        )
        ax.scatter(
            sign * points.u_glambda[kept],
            sign * points.v_glambda[kept],
            s=2,
            color="tab:blue",
            label="observable" if sign == 1 else None,
        )
    circle = plt.Circle(
        (0, 0),
        points.long_baseline_glambda,
        fill=False,
        ls="--",
        color="tab:red",
        label=f"{points.long_baseline_glambda:g} G$\\lambda$",
    )
    ax.add_patch(circle)
    lim = (
        max(
            np.max(np.abs(points.u_glambda), initial=1), np.max(np.abs(points.v_glambda), initial=1)
        )
        * 1.05
    )
    ax.set_xlim(lim, -lim)  # u increases to the east (left)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("u (G$\\lambda$)")
    ax.set_ylabel("v (G$\\lambda$)")
    ax.legend(loc="upper right", fontsize=8, markerscale=4)
    ax.set_title(title or "space-ground (u,v) coverage", fontsize=10)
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
    ax.set_xlabel(f"hours since {schedule.start_utc}")
    ax.set_ylabel("charge (Wh)")
    ax.set_xlim(0, schedule.days * 24)
    ax.set_title(f"{schedule.spacecraft}: battery (scans shaded)", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def save_figure(ax: Axes | Any, path: str | Path) -> Path:
    fig: Any = ax.figure
    fig.tight_layout()

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=120, format=Path(path).suffix.lstrip(".") or "png")

    out = write_atomic(path, write)
    plt.close(fig)
    return out
