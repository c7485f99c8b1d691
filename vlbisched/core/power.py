"""Power: solar generation with a penumbral Earth shadow, loads by mode, the battery.

Generation is ``flux * area * efficiency * degradation * cos(incidence) * lit``, with the flux
1361 W/m^2 scaled by the inverse square of the Sun's distance, ``cos(incidence)`` zero when
the Sun is behind the panel, and ``lit`` the visible fraction of the Sun's disc beside the
Earth's (1 in sunlight, 0 in the umbra, in between in the penumbra). A steerable panel turns
about one body axis to the angle that best faces the Sun.

The battery integrates ``generation - load``: surplus charges it at ``charge_efficiency`` up to
``max_charge_w`` and spills once full; deficit drains it through ``discharge_efficiency``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from vlbisched.core.vectors import angle_deg, dot

if TYPE_CHECKING:
    from collections.abc import Mapping

    import pandas as pd

    from vlbisched.core.geometry import Geometry, Snapshot
    from vlbisched.scenario import Battery, Loads, Power, SolarPanel
    from vlbisched.schedules.schedule import Activity

__all__ = [
    "generation_w",
    "incidence_deg",
    "integrate_soc",
    "lit_fraction",
    "load_w",
    "soc_curve",
    "sun_generation_w",
]

FloatArray = npt.NDArray[np.float64]
SOLAR_CONSTANT_W_M2 = 1361.0
AU_KM = 149597870.7


def lit_fraction(
    sun_radius: FloatArray, earth_radius: FloatArray, separation: FloatArray
) -> FloatArray:
    """Visible fraction of the Sun's disc next to the Earth's, all angles in degrees.

    Two discs on the sky (small-angle geometry for the overlap of the Sun's half-degree disc):
    1 when apart, 0 when the Earth's disc covers the Sun's, the lens area in between.
    """
    a = np.radians(np.asarray(sun_radius, dtype=np.float64))
    b = np.radians(np.asarray(earth_radius, dtype=np.float64))
    d = np.radians(np.asarray(separation, dtype=np.float64))
    a, b, d = np.broadcast_arrays(a, b, d)
    overlap = np.zeros(d.shape)
    full = d <= b - a
    annular = d <= a - b
    partial = (d < a + b) & ~full & ~annular
    overlap[full] = np.pi * a[full] ** 2
    overlap[annular] = np.pi * b[annular] ** 2
    ap, bp, dp = a[partial], b[partial], d[partial]
    c1 = np.clip((dp**2 + ap**2 - bp**2) / (2 * dp * ap), -1, 1)
    c2 = np.clip((dp**2 + bp**2 - ap**2) / (2 * dp * bp), -1, 1)
    k = (-dp + ap + bp) * (dp + ap - bp) * (dp - ap + bp) * (dp + ap + bp)
    overlap[partial] = (
        ap**2 * np.arccos(c1) + bp**2 * np.arccos(c2) - 0.5 * np.sqrt(np.maximum(k, 0.0))
    )
    return np.clip(1.0 - overlap / (np.pi * a**2), 0.0, 1.0)


def incidence_deg(snap: Snapshot, roll: float | FloatArray, panel: SolarPanel) -> FloatArray:
    """Angle between the panel normal (or its best setting) and the Sun, degrees."""
    if panel.steerable_axis is None:
        return angle_deg(snap.body_vector(panel.normal, roll), snap.sun.direction)
    axis = snap.body_vector(panel.steerable_axis, roll)
    # Turning about the axis, the normal sweeps a cone of its own angle from the axis: the
    # best incidence is the Sun's angle from that cone (from the plane, for a normal
    # perpendicular to the axis).
    n, a = np.asarray(panel.normal, float), np.asarray(panel.steerable_axis, float)
    cone = np.degrees(np.arccos(np.clip(n @ a / (np.linalg.norm(n) * np.linalg.norm(a)), -1, 1)))
    return np.abs(angle_deg(axis, snap.sun.direction) - cone)


def generation_w(snap: Snapshot, roll: float | FloatArray, panel: SolarPanel) -> FloatArray:
    """Electrical power from the array, W, at the snapshot's epochs."""
    cos_i = np.maximum(np.cos(np.radians(incidence_deg(snap, roll, panel))), 0.0)
    return sun_generation_w(snap, panel) * cos_i


def sun_generation_w(snap: Snapshot, panel: SolarPanel) -> FloatArray:
    """Array power with the panel turned to face the Sun (the charge attitude), W: the
    flux at the spacecraft's distance, the Earth's shadow, the panel's conversion."""
    sun = snap.sun
    sep = angle_deg(sun.direction, snap.earth.direction)
    lit = lit_fraction(sun.radius_deg, snap.earth.radius_deg, sep)
    sun_km = snap.geometry.sun_km(snap.t) - snap.r_sc
    flux = SOLAR_CONSTANT_W_M2 * (AU_KM / np.sqrt(dot(sun_km, sun_km))) ** 2
    return flux * panel.area_m2 * panel.efficiency * panel.degradation * lit


def integrate_soc(
    generation: npt.ArrayLike,
    load: npt.ArrayLike,
    dt_s: float,
    battery: Battery,
    initial_wh: float | None = None,
) -> FloatArray:
    """State of charge (Wh) at each step boundary, len(steps) + 1, piecewise constant power.

    Not clipped below: a level under ``min_soc`` (or zero) is reported as it is, for the
    caller to flag.
    """
    gen = np.asarray(generation, dtype=np.float64)
    use = np.asarray(load, dtype=np.float64)
    net = gen - use
    charge = np.minimum(np.maximum(net, 0.0), battery.max_charge_w) * battery.charge_efficiency
    drain = np.maximum(-net, 0.0) / battery.discharge_efficiency
    delta_wh = (charge - drain) * dt_s / 3600.0
    cap = battery.capacity_wh
    s0 = cap * battery.initial_soc if initial_wh is None else initial_wh
    # s[k] = min(cap, s[k-1] + delta): once clipped at step j the level is cap + C[k] - C[j],
    # so s[k] = C[k] + min(s0, min over j <= k of cap - C[j]), with C the running sum.
    running = np.concatenate([[0.0], np.cumsum(delta_wh)])
    headroom = np.concatenate([[s0], cap - running[1:]])
    return running + np.minimum.accumulate(headroom)


def load_w(loads: Loads, t: FloatArray, activities: list[Activity]) -> FloatArray:
    """Electrical load at times ``t`` from the activities in progress, W."""
    out = np.full(t.shape, loads.bus_w)
    extra = {
        "scan": loads.observing_w,
        "link": loads.link_w,
        "slew": loads.slew_w,
        "desaturation": loads.desat_w,
    }
    for a in activities:
        w = extra.get(a.kind)
        if w:
            out[(t >= a.start_s) & (t < a.end_s)] += w
    return out


def source_at(t: FloatArray, activities: list[Activity], start: str) -> npt.NDArray[np.object_]:
    """Source pointed at, at times ``t``: a scan's from its start, a slew's from its end."""
    moves = sorted((a for a in activities if a.kind in ("scan", "slew")), key=lambda a: a.start_s)
    out = np.full(t.shape, start, dtype=object)
    for a in moves:
        if a.source is not None:
            out[t >= (a.end_s if a.kind == "slew" else a.start_s)] = a.source
    return out


def roll_at(t: FloatArray, activities: list[Activity], start_roll: float | None) -> FloatArray:
    """Roll held at times ``t``: a scan's roll during it and until the next slew ends; NaN
    while slewing (the caller takes the worse of the two states there)."""
    scans = sorted((a for a in activities if a.kind in ("scan", "slew")), key=lambda a: a.start_s)
    # A free roll at the start: the one the first move leaves (a slew's origin), else takes.
    lead = scans[0] if scans else None
    if lead is not None and lead.kind == "slew" and lead.from_roll_deg is not None:
        first = lead.from_roll_deg
    else:
        first = next((a.roll_deg for a in scans if a.roll_deg is not None), 0.0)
    roll = np.full(t.shape, start_roll if start_roll is not None else first, dtype=np.float64)
    for a in scans:
        if a.kind == "slew":
            roll[(t >= a.start_s) & (t < a.end_s)] = np.nan
            if a.roll_deg is not None:
                roll[t >= a.end_s] = a.roll_deg
        elif a.roll_deg is not None:
            roll[t >= a.start_s] = a.roll_deg
    return roll


def soc_curve(
    geometry: Geometry,
    activities: list[Activity],
    power: Power,
    panel: SolarPanel,
    duration_s: float,
    step_s: float,
    start_roll: float | None = None,
    initial_wh: float | None = None,
    roll_states: list[float] | None = None,
    *,
    sources: Mapping[str, Geometry] | None = None,
    states: list[tuple[str, float]] | None = None,
    start_source: str | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Times (s) and state of charge (Wh) over a schedule, integrated at ``step_s``.

    Several sources: ``sources`` maps each to its geometry and ``states`` lists the
    (source, roll) attitude states; a state is held as the scans' and slews' sources say."""
    t = np.arange(0.0, duration_s, step_s)
    roll = roll_at(t, activities, start_roll)
    if sources is None or states is None:
        snap = geometry.at(t)
        keys = [("", r) for r in (roll_states or [0.0])]
        gens = {k: generation_w(snap, k[1], panel) for k in keys}
        on = np.full(t.shape, "", dtype=object)
    else:
        snaps = {name: g.at(t) for name, g in sources.items()}
        keys = list(states)
        gens = {k: generation_w(snaps[k[0]], k[1], panel) for k in keys}
        on = source_at(t, activities, start_source or keys[0][0])
    gen = np.full(t.shape, np.inf)
    for k in keys:
        held = np.isclose(roll, k[1]) & (on == k[0])
        gen[held] = gens[k][held]
    slewing = ~np.isfinite(gen)
    if slewing.any():
        gen[slewing] = np.min([gens[k][slewing] for k in keys], axis=0)
    charging = np.zeros(t.shape, bool)
    for a in activities:
        if a.kind == "charge":
            charging |= (t >= a.start_s) & (t < a.end_s)
    if charging.any():
        gen[charging] = sun_generation_w(geometry.at(t[charging]), panel)
    soc = integrate_soc(gen, load_w(power.loads, t, activities), step_s, power.battery, initial_wh)
    return np.append(t, duration_s), soc


def daily_power(
    geometry: Geometry,
    power: Power,
    panel: SolarPanel,
    days: int,
    step_s: float = 60.0,
    roll_deg: float = 0.0,
) -> pd.DataFrame:
    """Per day: incidence range, eclipse minutes, generation, and sustainable observing.

    ``array_h``: observing hours a day the array can pay for (daily energy balance, with the
    battery's charge and discharge losses on the energy it has to store); ``battery_h``: the
    longest scan a full battery carries down to ``min_soc`` at the day's lowest generation.
    """
    import pandas as pd

    loads, bat = power.loads, power.battery
    t = np.arange(0.0, days * 86400.0, step_s)
    snap = geometry.at(t)
    sep = angle_deg(snap.sun.direction, snap.earth.direction)
    lit = lit_fraction(snap.sun.radius_deg, snap.earth.radius_deg, sep)
    inc = incidence_deg(snap, roll_deg, panel)
    gen = generation_w(snap, roll_deg, panel)
    rows = []
    extra = loads.observing_w + loads.link_w
    usable = bat.capacity_wh * (1 - bat.min_soc)
    for d in range(days):
        sel = (t >= d * 86400.0) & (t < (d + 1) * 86400.0)
        e_gen = float(gen[sel].sum() * step_s / 3600)
        surplus = e_gen - 24 * loads.bus_w
        store = bat.charge_efficiency * bat.discharge_efficiency
        array_h = max(0.0, min(24.0, surplus * store / extra)) if extra else 24.0
        deficit = loads.bus_w + extra - float(gen[sel].min())
        battery_h = 24.0 if deficit <= 0 else min(24.0, usable * bat.discharge_efficiency / deficit)
        rows.append(
            {
                "date": geometry.horizon.iso(d * 86400.0)[:10],
                "incidence_min_deg": round(float(inc[sel].min()), 1),
                "incidence_max_deg": round(float(inc[sel].max()), 1),
                "eclipse_min": round(float((lit[sel] < 1).sum() * step_s / 60), 1),
                "generation_mean_w": round(float(gen[sel].mean()), 1),
                "energy_wh": round(e_gen, 1),
                "array_h": round(array_h, 2),
                "battery_h": round(battery_h, 2),
            }
        )
    return pd.DataFrame(rows)
