"""(u,v) coverage of space-ground baselines, and the share of it each constraint loses.

With baseline ``b = r_space - r_ground`` (GCRS) and the source at (alpha, delta):
``e_u = (-sin a, cos a, 0)``, ``e_v = (-sin d cos a, -sin d sin a, cos d)``,
``u = b . e_u / lambda``, ``v = b . e_v / lambda``; here in gigawavelengths (Glambda).

A (u,v) point is one spacecraft-telescope pair at one sample time where both ends see the
source: the telescope above its mask and the source not occulted from the spacecraft.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from vlbisched.timeline import PLAN, RollKey, Timeline

if TYPE_CHECKING:
    from vlbisched.geometry import Snapshot

__all__ = ["UVPoints", "loss_percent", "sky_basis", "uv_glambda", "uv_points"]

FloatArray = npt.NDArray[np.float64]


def sky_basis(ra_deg: float, dec_deg: float) -> tuple[FloatArray, FloatArray]:
    a, d = np.radians(ra_deg), np.radians(dec_deg)
    e_u = np.array([-np.sin(a), np.cos(a), 0.0])
    e_v = np.array([-np.sin(d) * np.cos(a), -np.sin(d) * np.sin(a), np.cos(d)])
    return e_u, e_v


def uv_glambda(
    baseline_km: FloatArray, ra_deg: float, dec_deg: float, wavelength_m: float
) -> tuple[FloatArray, FloatArray]:
    """u and v (Glambda) of baselines (3, N) in km."""
    e_u, e_v = sky_basis(ra_deg, dec_deg)
    scale = 1e3 / wavelength_m / 1e9
    return (e_u @ baseline_km) * scale, (e_v @ baseline_km) * scale


@dataclass(frozen=True)
class UVPoints:
    """Space-ground (u,v) samples on the timeline grid, one row per (telescope, time)."""

    telescope: npt.NDArray[np.str_]
    t: FloatArray
    u_glambda: FloatArray
    v_glambda: FloatArray
    weight: FloatArray
    #: both ends see the source
    visible: npt.NDArray[np.bool_]
    #: per spacecraft constraint name (and "combined"): the constraint holds at the sample
    holds: dict[str, npt.NDArray[np.bool_]]
    long_baseline_glambda: float

    @property
    def radius_glambda(self) -> FloatArray:
        return np.hypot(self.u_glambda, self.v_glambda)

    @property
    def long(self) -> npt.NDArray[np.bool_]:
        return self.radius_glambda >= self.long_baseline_glambda


def _baselines(snap: Snapshot, telescope: str) -> FloatArray:
    pos, _ = snap.station(telescope)
    return snap.r_sc - pos


def uv_points(tl: Timeline, roll: RollKey = PLAN) -> UVPoints:
    sc = tl.scenario
    snap = tl.geometry.at(tl.grid)
    occ_ok = tl.grid_margin("occultation") >= 0
    names = [c.name for c in tl.constraints if c.role in ("spacecraft", "informative")]
    names = [n for n in names if n != "occultation"]
    per = {n: tl.grid_margin(n, roll) >= 0 for n in names}
    combined = np.logical_and.reduce(
        [per[c.name] for c in tl.spacecraft_constraints() if c.name != "occultation"]
        or [np.ones(tl.grid.size, bool)]
    )
    tels, ts, us, vs, ws, vis = [], [], [], [], [], []
    holds: dict[str, list[npt.NDArray[np.bool_]]] = {n: [] for n in [*names, "combined"]}
    for tel in sc.radio_telescopes:
        u, v = uv_glambda(
            _baselines(snap, tel.name),
            tl.source.ra_deg,
            tl.source.dec_deg,
            sc.mission.wavelength_m,
        )
        tels.append(np.full(tl.grid.size, tel.name))
        ts.append(tl.grid)
        us.append(u)
        vs.append(v)
        ws.append(np.full(tl.grid.size, tel.weight))
        vis.append((tl.grid_margin(f"ground:{tel.name}") >= 0) & occ_ok)
        for n in names:
            holds[n].append(per[n])
        holds["combined"].append(combined)
    cat = np.concatenate
    return UVPoints(
        telescope=cat(tels) if tels else np.empty(0, str),
        t=cat(ts) if ts else np.empty(0),
        u_glambda=cat(us) if us else np.empty(0),
        v_glambda=cat(vs) if vs else np.empty(0),
        weight=cat(ws) if ws else np.empty(0),
        visible=cat(vis) if vis else np.empty(0, bool),
        holds={k: cat(v) if v else np.empty(0, bool) for k, v in holds.items()},
        long_baseline_glambda=sc.mission.long_baseline_glambda,
    )


def loss_percent(points: UVPoints) -> dict[str, float]:
    """Per constraint: percentage of visible (u,v) points at which it fails."""
    n = int(points.visible.sum())
    out = {}
    for name, ok in points.holds.items():
        lost = int((points.visible & ~ok).sum())
        out[name] = 100.0 * lost / n if n else 0.0
    return out
