"""The whole sky at opposition: what each constraint costs in (u,v) coverage, direction by
direction.

Each direction of an RA/Dec grid (cell centres, ``step_deg`` apart) is observed on the UTC
day of the year when it stands farthest from the Sun (its opposition: the Sun's direction
at noon is most nearly opposite). On that day, sampled every ``sample_s``, a (u,v) point is
a spacecraft-telescope pair where both ends see the direction (telescope above its mask,
line of sight clear of the Earth); a constraint's loss is the share of those points at
which it fails, under the scenario's roll plan as flown (as ``windows`` reports it).
The optical downlink is left out of ``combined`` (the paper's all-sky study leaves it out,
since it depends on a roll strategy chosen per source) unless ``downlink`` is set; its own
loss is reported either way.

Samples are evaluated on a grid, not refined to window edges: a loss is exact to about one
sample in each window.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from vlbisched.core.constraints import build_constraints
from vlbisched.core.ephemeris import Horizon, SolarSystem, as_utc
from vlbisched.core.geometry import Geometry, Snapshot
from vlbisched.core.orbit import make_orbit
from vlbisched.core.times import TimeLike
from vlbisched.scenario import Scenario, Source

__all__ = ["AllSky", "allsky", "opposition_days", "opposition_snapshots", "plan_roll", "sky_grid"]

FloatArray = npt.NDArray[np.float64]


def sky_grid(step_deg: float) -> tuple[FloatArray, FloatArray]:
    """Cell centres of an RA/Dec grid: RA from step/2 to 360, Dec from -90 + step/2 to 90."""
    if not 0 < step_deg <= 90:
        raise ValueError(f"step_deg = {step_deg!r}: give a step in (0, 90] degrees")
    ra = np.arange(step_deg / 2, 360.0, step_deg)
    dec = np.arange(-90.0 + step_deg / 2, 90.0, step_deg)
    return ra, dec


def _unit(ra_deg: FloatArray, dec_deg: FloatArray) -> FloatArray:
    a, d = np.radians(ra_deg), np.radians(dec_deg)
    return np.stack([np.cos(d) * np.cos(a), np.cos(d) * np.sin(a), np.sin(d)])


def opposition_snapshots(
    scenario: Scenario,
    craft: Any,
    system: SolarSystem,
    orbit: Any,
    ra: FloatArray,
    dec: FloatArray,
    days: npt.NDArray[np.int64],
    start: datetime,
    t: FloatArray,
) -> Iterator[tuple[int, Geometry, Snapshot]]:
    """Each direction ``k`` (a source of its own) on its day ``start + days[k]`` at times
    ``t`` of that day, day by day, so that a day's source-independent geometry is computed
    once and shared by its directions."""
    base = None
    for k in np.argsort(days, kind="stable").tolist():
        day0 = start + timedelta(days=int(days[k]))
        src = Source(name=f"ra{ra[k]:g}_dec{dec[k]:g}", ra_deg=float(ra[k]), dec_deg=float(dec[k]))
        geo = Geometry(scenario, src, Horizon(day0, 86400.0), craft, system, orbit)
        if base is None or base.geometry.horizon.start_utc != day0:
            base = geo.at(t)
        yield k, geo, base.for_geometry(geo)


def opposition_days(
    system: SolarSystem, ra_deg: FloatArray, dec_deg: FloatArray, n_days: int
) -> npt.NDArray[np.int64]:
    """Day index (from the system's start) on which each direction is farthest from the
    Sun, judged at noon UTC."""
    noon = (np.arange(n_days) + 0.5) * 86400.0
    sun = system.sun_km(noon)
    sun = sun / np.linalg.norm(sun, axis=0)
    cos_sep = _unit(ra_deg, dec_deg).T @ sun  # (directions, days)
    return np.argmin(cos_sep, axis=1).astype(np.int64)


@dataclass
class AllSky:
    """Losses per direction: a table with ra_deg, dec_deg, date, points and one
    ``loss_<constraint>_percent`` column per constraint (and ``combined``)."""

    table: pd.DataFrame
    step_deg: float
    downlink: bool

    def grid(self, column: str) -> tuple[FloatArray, FloatArray, FloatArray]:
        """RA and Dec cell centres and the column as a (dec, ra) array."""
        ra = np.sort(self.table.ra_deg.unique())
        dec = np.sort(self.table.dec_deg.unique())
        pivot = self.table.pivot(index="dec_deg", columns="ra_deg", values=column)
        return ra, dec, pivot.reindex(index=dec, columns=ra).to_numpy(dtype=np.float64)


def allsky(
    scenario: Scenario,
    start_utc: TimeLike,
    step_deg: float = 10.0,
    sample_s: float = 300.0,
    downlink: bool = False,
) -> AllSky:
    """Map the (u,v) loss to each constraint over the sky, each direction at opposition in
    the year from ``start_utc`` (first spacecraft of the scenario)."""
    start = as_utc(start_utc).replace(hour=0, minute=0, second=0, microsecond=0)
    n_days = 366
    year = Horizon(start, n_days * 86400.0)
    system = SolarSystem(year)
    craft = scenario.spacecraft[0]
    orbit = make_orbit(craft.orbit, year)
    constraints = build_constraints(scenario, craft)
    spacecraft = [c for c in constraints if c.role == "spacecraft" and c.name != "occultation"]
    if not downlink:
        spacecraft = [c for c in spacecraft if not c.name.startswith("downlink")]
    reported = [c for c in constraints if c.role == "link" or c.name == "downlink_any"]
    names = [c.name for c in spacecraft] + [
        c.name for c in reported if c.name == "downlink_any" and c not in spacecraft
    ]
    ground = [c for c in constraints if c.role == "ground"]
    ra_c, dec_c = sky_grid(step_deg)
    ra, dec = (a.ravel() for a in np.meshgrid(ra_c, dec_c))
    days = opposition_days(system, ra, dec, n_days)
    t_day = np.arange(0.0, 86400.0, sample_s)
    by_name = {c.name: c for c in constraints}
    rows = []
    for k, geo, snap in opposition_snapshots(
        scenario, craft, system, orbit, ra, dec, days, start, t_day
    ):
        roll = plan_roll(geo, snap)
        occ = snap.occultation_margin_deg() >= 0
        seen = np.stack([c.margin(snap, roll) >= 0 for c in ground]) & occ[None, :]
        n = int(seen.sum())
        row: dict[str, float | int | str] = {
            "ra_deg": float(ra[k]),
            "dec_deg": float(dec[k]),
            "date": f"{geo.horizon.start_utc:%Y-%m-%d}",
            "points": n,
        }
        combined = np.ones(t_day.size, bool)
        for name in names:
            ok = by_name[name].margin(snap, roll) >= 0
            if any(c.name == name for c in spacecraft):
                combined &= ok
            row[f"loss_{name}_percent"] = 100.0 * int((seen & ~ok[None, :]).sum()) / n if n else 0.0
        row["loss_combined_percent"] = (
            100.0 * int((seen & ~combined[None, :]).sum()) / n if n else 0.0
        )
        rows.append(row)
    table = pd.DataFrame(rows).sort_values(["dec_deg", "ra_deg"], kind="stable")
    return AllSky(table.reset_index(drop=True), step_deg, downlink)


def plan_roll(geo: Geometry, snap: Snapshot) -> FloatArray:
    """The scenario's roll plan at the samples. The Earth-side plan is taken sample by
    sample (the state that keeps the terminal axis towards the Earth), which is what its
    refined flips give on any grid finer than its half-orbit flips."""
    craft = geo.spacecraft
    spec = craft.attitude.roll_plan
    if spec.kind != "earth_side":
        return geo.roll_plan().roll_at(snap.t)
    axis = craft.terminal.axis if craft.terminal else craft.attitude.reference_axis
    d = snap.body_vector(axis, spec.start_roll_deg)
    towards = np.einsum("ij,ij->j", d, snap.earth.direction) >= 0
    return np.where(towards, spec.start_roll_deg, spec.start_roll_deg + 180.0)
