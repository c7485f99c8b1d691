"""Readable and machine-readable summaries of a timeline."""

from __future__ import annotations

from typing import Any

import pandas as pd

from vlbisched.core.timeline import PLAN, Timeline, roll_label

__all__ = ["windows_summary", "windows_text"]

MAX_LISTED = 24


def _fmt(ts: pd.Timestamp) -> str:
    return ts.strftime("%Y-%m-%d %H:%M:%S")


def windows_summary(tl: Timeline, table: pd.DataFrame, loss: dict[str, float]) -> dict[str, Any]:
    horizon = tl.horizon
    rows = []
    for (name, roll), group in table.groupby(["constraint", "roll_state"], sort=False):
        rows.append(
            {
                "constraint": name,
                "role": group.role.iloc[0],
                "roll_state": roll,
                "windows": len(group),
                "hours": round(float(group.duration_s.sum()) / 3600, 4),
            }
        )
    return {
        "scenario": tl.scenario.name,
        "spacecraft": tl.spacecraft.name,
        "source": tl.source.name,
        "start_utc": horizon.iso(0.0),
        "end_utc": horizon.iso(horizon.duration_s),
        "step_s": float(tl.grid[1] - tl.grid[0]) if tl.grid.size > 1 else None,
        "edge_tolerance_s": tl.scenario.timeline.edge_tolerance_s,
        "roll_states_deg": tl.roll_states,
        "roll_plan_switches_utc": [horizon.iso(t) for t in tl.roll_plan.switch_times_s],
        "windows": rows,
        "combined_hours": {
            roll_label(k): round(tl.combined(k).duration / 3600, 4) for k in tl.roll_keys
        },
        "loss_uv_percent": {k: round(v, 3) for k, v in loss.items()},
    }


def _array_line(sc: Any) -> list[str]:
    """The telescopes left out at the mission's frequency, when there are any."""
    left_out = [t for t in sc.radio_telescopes if t not in sc.array]
    if not left_out:
        return []
    names = ", ".join(f"{t.name} (to {t.max_frequency_ghz:g} GHz)" for t in left_out)
    return [f"at {sc.mission.frequency_ghz:g} GHz no baselines from {names}"]


def windows_text(tl: Timeline, table: pd.DataFrame, loss: dict[str, float]) -> str:
    h = tl.horizon
    lines = [
        f"{tl.scenario.name} / {tl.spacecraft.name}: {tl.source.name} from {h.iso(0.0)} "
        f"to {h.iso(h.duration_s)}",
        f"roll states {', '.join(f'{r:g}' for r in tl.roll_states)} deg; plan flips "
        f"{tl.roll_plan.switch_times_s.size} times; edges to "
        f"{tl.scenario.timeline.edge_tolerance_s:g} s",
        *_array_line(tl.scenario),
        "",
        f"{'constraint':<20} {'role':<11} {'roll':>5} {'windows':>7} {'hours':>8} "
        f"{'% time':>7} {'uv loss %':>9}",
    ]
    span_h = h.duration_s / 3600
    for c in tl.constraints:
        keys = tl.roll_keys if c.roll_dependent else [None]
        for k in keys:
            w = tl.windows[(c.name, k)]
            lost = loss.get(c.name) if k in (None, PLAN) else None
            lost_txt = f"{lost:9.1f}" if lost is not None else ""
            lines.append(
                f"{c.name:<20} {c.role:<11} {roll_label(k):>5} {len(w):>7} "
                f"{w.duration / 3600:>8.2f} {100 * w.duration / h.duration_s:>7.1f} {lost_txt}"
            )
    for k in tl.roll_keys:
        w = tl.combined(k)
        lost_txt = f"{loss['combined']:9.1f}" if k == PLAN else ""
        lines.append(
            f"{'combined':<20} {'':<11} {roll_label(k):>5} {len(w):>7} "
            f"{w.duration / 3600:>8.2f} {100 * w.duration / h.duration_s:>7.1f} {lost_txt}"
        )
    comb = table[(table.constraint == "combined") & (table.roll_state == PLAN)]
    lines += ["", f"combined windows (roll plan), {span_h:g} h horizon:"]
    lines.append(
        f"  {'start (UTC)':<19}  {'end (UTC)':<19}  {'minutes':>8}  opened by -> closed by"
    )
    for _, r in comb.head(MAX_LISTED).iterrows():
        lines.append(
            f"  {_fmt(r.start_utc)}  {_fmt(r.end_utc)}  {r.duration_s / 60:>8.1f}  "
            f"{r.opened_by} -> {r.closed_by}"
        )
    if len(comb) > MAX_LISTED:
        lines.append(f"  ... {len(comb) - MAX_LISTED} more (use --out for the full table)")
    return "\n".join(lines)


def solver_line(sv: Any) -> str:
    """The solver's figures in one line, the objective in its unit."""
    if sv.planner == "greedy":
        return f"greedy: {sv.status}, objective {sv.objective:g} {sv.objective_unit}"
    bound = "none" if sv.bound is None else f"{sv.bound:g}"
    stop = "; stopped by the wall-clock cap, not reproducible" if sv.wall_clock_stop else ""
    phases = "; ".join(f"phase {k + 1} {_phase_state(ph)}" for k, ph in enumerate(sv.phases))
    return (
        f"solver: {sv.status}, objective {sv.objective:g} {sv.objective_unit}, bound {bound}, "
        f"gap {100 * sv.gap:.2f} %, {sv.solve_time_s:.1f} s (seed {sv.seed}, "
        f"{sv.workers} workers){stop}" + (f"; {phases}" if phases else "")
    )


def _phase_state(ph: dict[str, Any]) -> str:
    status = ph.get("status")
    if status == "OPTIMAL":
        return "OPTIMAL"
    value, bound = ph.get("value"), ph.get("bound")
    if value is not None and bound is not None and abs(bound) < 1:
        return f"{status} (unfinished, {bound - value:g} below its bound of {bound + 0.0:g})"
    if ph.get("gap") is not None:
        pct = 100 * ph["gap"]
        # A gap under 0.01 % is still a gap: not rounded to 0.00.
        shown = f"{pct:.2f}" if pct >= 0.01 or pct == 0 else f"{pct:.1g}"
        return f"{status} (unfinished, {shown} % from its bound)"
    return f"{status} (unfinished)"


def field_metrics_line(mt: dict[str, Any]) -> str:
    """Filling fraction, largest gap and beam of a schedule's metrics, in one line."""

    def axis(x: float | None) -> str:
        return "unbounded" if x is None else f"{x:.2f}"

    if not mt.get("max_uv_glambda"):
        return "no (u,v) data"
    return (
        f"(u,v) filling fraction {mt['uv_filling_fraction']:.3f}, largest gap metric "
        f"{mt['largest_gap_metric']:.3f} (gap {mt['largest_gap_glambda']:g} of "
        f"{mt['max_uv_glambda']:g} Glambda), beam {axis(mt['beam_major_uas'])} x "
        f"{axis(mt['beam_minor_uas'])} uas at {mt['beam_pa_deg']:g} deg"
    )


def schedule_text(schedule: Any) -> str:
    """A readable account of a schedule: solver figures, metrics and the activities."""
    sv, mt = schedule.solver, schedule.metrics
    h = schedule.horizon()
    lines = [
        f"{schedule.scenario.name} / {schedule.spacecraft}: {' + '.join(schedule.sources)}, "
        f"{schedule.start_utc} for {schedule.days:g} d ({schedule.planner}, "
        f"{schedule.resolution_s:g} s bins)",
    ]
    lines.append(solver_line(sv))
    lines.append(
        f"scans {mt['scans']} ({mt['scan_hours']:.2f} h, data {mt['data_hours']:.2f} h), "
        f"handovers {mt['handovers']}, slews {mt['slews']}, desaturations {mt['desaturations']}"
        + (f", calibration gaps {mt['calibrations']}" if mt.get("calibrations") else "")
    )
    line = (
        f"long-baseline (u,v) cells {mt['long_baseline_cells']} (weighted "
        f"{mt['weighted_cells']:g}); long-baseline minutes {mt['long_baseline_minutes']:g} "
        f"(weighted {mt['weighted_long_baseline_minutes']:g})"
    )
    if "weighted_data_minutes" in mt:  # schedules written before the (u,v) weight lack it
        line += (
            f"; baseline minutes {mt['baseline_minutes']:g} "
            f"(weighted by |uv| {mt['weighted_data_minutes']:g})"
        )
    lines.append(line)
    several = len(schedule.sources) > 1
    if several:
        # Each source is an image of its own; a schedule of several written before its
        # metrics were kept per source holds them pooled, which describe no image: not shown.
        for name, fm in mt.get("by_source", {}).items():
            lines.append(f"{name}: {field_metrics_line(fm)}")
    elif "uv_filling_fraction" in mt:
        lines.append(field_metrics_line(mt))
    if several:
        hours = schedule.scan_hours_by_source()
        lines.append("scan hours by source: " + ", ".join(f"{k} {v:.2f}" for k, v in hours.items()))
    for line in schedule.explanation:
        lines.append(f"  {line}")
    lines += ["", f"  {'kind':<13} {'start (UTC)':<19}  {'end (UTC)':<19}  {'min':>6}  detail"]
    for a in schedule.activities:
        detail = []
        # Several sources: a state is (source, roll); a slew names the one it reaches.
        to = f"{a.source} " if several and a.source is not None else ""
        left = f"{a.from_source} roll " if several and a.from_source is not None else ""
        if a.roll_deg is not None:
            detail.append(f"{to}roll {a.roll_deg:g}")
        elif to:
            detail.append(to.strip())
        if a.from_roll_deg is not None:
            detail.append(f"from {left}{a.from_roll_deg:g}")
        if a.kind == "handover":
            detail.append(f"{a.from_station} -> {a.station}")
        elif a.station:
            detail.append(a.station)
        if a.kind in ("slew", "charge") and a.label:
            detail.append(a.label)  # to and from the charge attitude
        lines.append(
            f"  {a.kind:<13} {h.iso(a.start_s)[:-1].replace('T', ' '):<19}  "
            f"{h.iso(a.end_s)[:-1].replace('T', ' '):<19}  {a.duration_s / 60:>6.1f}  "
            f"{', '.join(detail)}"
        )
    return "\n".join(lines)


def plan_text(manifest: Any, schedules: list[Any]) -> str:
    """Each spacecraft's schedule, then a plan's pairs."""
    parts = [schedule_text(s) for s in schedules]
    for pair in manifest.pairs:
        parts.append(
            f"{pair.a}-{pair.b}: {pair.space_space_cells} space-space cells, "
            f"{pair.both_observing_minutes:g} min with both observing"
        )
    return "\n\n".join(parts)
