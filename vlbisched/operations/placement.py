"""Component placement: score body-frame directions for a component over a season.

A component with an exclusion cone (star tracker, radiator) wants the Sun, Earth and Moon out
of it; one that needs a body in view (optical terminal towards the Earth, solar panel
towards the Sun) wants it inside. Instead of testing every candidate at every epoch, the
body-frame directions of each body are accumulated once on an equal-area sphere grid (a
histogram), and each candidate's score is the histogram summed over its cone: a convolution,
costing candidates x pixels however long the season.

Scores are fractions of epochs (per source, averaged over sources) at which a body is inside
the cone, summed over the bodies that count. Cones measured from the limb are widened by
the body's mean apparent radius over the season.

Candidates respect the mounting regions of the reference design (``mount="paper"``): star
trackers only in the -Z hemisphere (the antenna obscures +Z), radiator normals on the side
panels, in the body XY plane. ``mount="anywhere"`` searches the whole sphere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations
from typing import Literal

import numpy as np
import numpy.typing as npt

from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.geometry import Geometry
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.scenario import Scenario, Source

__all__ = [
    "BodyTracks",
    "Placement",
    "allsky_tracks",
    "body_tracks",
    "fibonacci_sphere",
    "mount_candidates",
    "place",
]

FloatArray = npt.NDArray[np.float64]
Component = Literal["star_tracker", "radiator", "terminal", "solar_panel"]
Mount = Literal["paper", "anywhere"]
MOUNTS: tuple[str, ...] = ("paper", "anywhere")


def fibonacci_sphere(n: int) -> FloatArray:
    """``n`` nearly uniform unit vectors, (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def mount_candidates(component: str, n: int, mount: str = "paper") -> FloatArray:
    """``n`` candidate body directions (n, 3) where the component may be mounted: star
    trackers in the -Z hemisphere and radiator normals in the XY plane (1 turn / n apart)
    under ``mount="paper"``; anywhere on the sphere otherwise."""
    if mount not in MOUNTS:
        raise ValueError(f"mount {mount!r}: expected one of {', '.join(MOUNTS)}")
    if mount == "paper" and component == "star_tracker":
        v = fibonacci_sphere(2 * n)
        return v[v[:, 2] < 0]  # exactly n: the lattice is symmetric in z
    if mount == "paper" and component == "radiator":
        phi = 2 * math.pi * (np.arange(n) + 0.5) / n
        return np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
    return fibonacci_sphere(n)


class EqualAreaGrid:
    """Bins of equal area: uniform in z = cos(colatitude) and in longitude."""

    def __init__(self, n_z: int = 90, n_lon: int = 180) -> None:
        self.n_z, self.n_lon = n_z, n_lon
        z = 1 - (np.arange(n_z) + 0.5) * 2 / n_z
        lon = (np.arange(n_lon) + 0.5) * 2 * math.pi / n_lon
        zz, ll = np.meshgrid(z, lon, indexing="ij")
        r = np.sqrt(1 - zz * zz)
        self.centres = np.stack([r * np.cos(ll), r * np.sin(ll), zz], axis=-1).reshape(-1, 3)

    @property
    def size(self) -> int:
        return self.n_z * self.n_lon

    def index(self, v: FloatArray) -> npt.NDArray[np.int64]:
        """Bin of each unit vector of ``v`` (N, 3)."""
        iz = np.clip(((1 - v[:, 2]) * self.n_z / 2).astype(np.int64), 0, self.n_z - 1)
        lon = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * math.pi)
        il = np.clip((lon * self.n_lon / (2 * math.pi)).astype(np.int64), 0, self.n_lon - 1)
        return iz * self.n_lon + il

    def histogram(self, v: FloatArray) -> FloatArray:
        return np.bincount(self.index(v), minlength=self.size).astype(np.float64)


@dataclass
class BodyTracks:
    """Body-frame unit vectors of the bodies, per source: {source: {body: (N, 3)}}."""

    vectors: dict[str, dict[str, FloatArray]]
    radius_deg: dict[str, float]  # mean apparent radius per body
    n_epochs: int


def body_tracks(
    scenario: Scenario, sources: list[Source], start: TimeLike, days: float, step_s: float
) -> BodyTracks:
    """Sun, Earth and Moon in the body frame under each source's roll plan."""
    horizon = Horizon(utc_datetime(start, "start"), days * 86400.0)
    system = SolarSystem(horizon)
    t = np.arange(0.0, horizon.duration_s, step_s)
    out: dict[str, dict[str, FloatArray]] = {}
    radii: dict[str, list[float]] = {"sun": [], "earth": [], "moon": []}
    for src in sources:
        geo = Geometry(scenario, src, horizon, solar_system=system)
        snap = geo.at(t)
        a = snap.pointing(geo.roll_plan().roll_at(t)).matrix()  # (N, 3, 3) inertial->body
        out[src.name] = {}
        for body in ("sun", "earth", "moon"):
            b = snap.body(body)
            out[src.name][body] = np.einsum("nij,jn->ni", a, b.direction)
            radii[body].append(float(b.radius_deg.mean()))
    return BodyTracks(out, {k: float(np.mean(v)) for k, v in radii.items()}, t.size)


def allsky_tracks(
    scenario: Scenario, start: TimeLike, step_deg: float = 10.0, step_s: float = 600.0
) -> BodyTracks:
    """The paper's all-sky source set: every direction of an RA/Dec grid (cell centres,
    ``step_deg`` apart) over one day, its opposition day in the year from ``start``, under
    the scenario's roll plan. Each direction counts as one source."""

    from vlbisched.core.orbit import make_orbit
    from vlbisched.operations.allsky import (
        opposition_days,
        opposition_snapshots,
        plan_roll,
        sky_grid,
    )

    day0 = utc_datetime(start, "start").replace(hour=0, minute=0, second=0, microsecond=0)
    n_days = 366
    year = Horizon(day0, n_days * 86400.0)
    system = SolarSystem(year)
    craft = scenario.spacecraft[0]
    orbit = make_orbit(craft.orbit, year)
    ra_c, dec_c = sky_grid(step_deg)
    ra, dec = (a.ravel() for a in np.meshgrid(ra_c, dec_c))
    days = opposition_days(system, ra, dec, n_days)
    t = np.arange(0.0, 86400.0, step_s)
    out: dict[str, dict[str, FloatArray]] = {}
    radii: dict[str, list[float]] = {"sun": [], "earth": [], "moon": []}
    for _, geo, snap in opposition_snapshots(
        scenario, craft, system, orbit, ra, dec, days, day0, t
    ):
        a = snap.pointing(plan_roll(geo, snap)).matrix()
        name = geo.source.name
        out[name] = {}
        for body in ("sun", "earth", "moon"):
            b = snap.body(body)
            out[name][body] = np.einsum("nij,jn->ni", a, b.direction)
            radii[body].append(float(b.radius_deg.mean()))
    return BodyTracks(out, {k: float(np.mean(v)) for k, v in radii.items()}, t.size)


@dataclass
class Placement:
    component: str
    candidates: FloatArray  # (M, 3)
    score: FloatArray  # (M,) fraction of epochs with a body inside the cone
    maximise: bool
    cones_deg: dict[str, float]
    pair: tuple[int, int] | None = None
    pair_score: float | None = None

    def ranked(self, top: int = 10) -> list[tuple[FloatArray, float]]:
        order = np.argsort(-self.score if self.maximise else self.score, kind="stable")
        return [(self.candidates[i], float(self.score[i])) for i in order[:top]]


def cone_scores(
    tracks: BodyTracks,
    candidates: FloatArray,
    cones_deg: dict[str, float],
    grid: EqualAreaGrid | None = None,
) -> FloatArray:
    """Fraction of epochs (averaged over sources, summed over bodies) inside each cone."""
    grid = grid or EqualAreaGrid()
    score = np.zeros(candidates.shape[0])
    n_src = len(tracks.vectors)
    for body, cone in cones_deg.items():
        hist = sum(grid.histogram(per[body]) for per in tracks.vectors.values())
        assert isinstance(hist, np.ndarray)
        cos_cone = math.cos(math.radians(cone))
        occupied = np.flatnonzero(hist)
        centres, weights = grid.centres[occupied], hist[occupied]
        for lo in range(0, candidates.shape[0], 1024):
            inside = candidates[lo : lo + 1024] @ centres.T >= cos_cone
            score[lo : lo + 1024] += inside @ weights
    return score / (tracks.n_epochs * n_src)


def component_cones(
    scenario: Scenario, component: Component, cone_deg: float | None
) -> tuple[dict[str, float], bool, dict[str, float]]:
    """Cone per body (deg, limb widening applied later), whether to maximise, limb flags."""
    craft = scenario.spacecraft[0]
    limb: dict[str, float] = {}
    if component == "star_tracker":
        st = craft.star_trackers
        cones = {b: c for b in ("sun", "earth", "moon") if (c := getattr(st, b)) is not None}
        out = {b: (cone_deg if cone_deg is not None else c.angle_deg) for b, c in cones.items()}
        limb = {b: 1.0 for b, c in cones.items() if c.measured_from == "limb"}
        return out, False, limb
    if component == "radiator":
        rad = craft.radiator
        baffle = cone_deg if cone_deg is not None else (rad.baffle_deg if rad else 40.0)
        bodies = rad.bodies if rad else ["sun", "earth"]
        if rad is None or rad.measured_from == "limb":
            limb = {b: 1.0 for b in bodies}
        return {b: baffle for b in bodies}, False, limb
    if component == "terminal":
        gimbal = (
            cone_deg
            if cone_deg is not None
            else (craft.terminal.gimbal_deg if craft.terminal else 70.0)
        )
        return {"earth": gimbal}, True, {}
    panel = cone_deg if cone_deg is not None else craft.solar_panel.max_incidence_deg
    return {"sun": panel}, True, {}


def place(
    scenario: Scenario,
    component: Component,
    sources: list[Source],
    start: TimeLike,
    days: float,
    step_s: float = 600.0,
    n_candidates: int = 3072,
    cone_deg: float | None = None,
    pair_separation_deg: tuple[float, float] | None = None,
    tracks: BodyTracks | None = None,
    mount: Mount = "paper",
) -> Placement:
    """Rank body-frame directions for a component (and the best pair, if asked), among
    those its mounting region allows (see :func:`mount_candidates`)."""
    tracks = tracks or body_tracks(scenario, sources, start, days, step_s)
    cones, maximise, limb = component_cones(scenario, component, cone_deg)
    widened = {b: c + tracks.radius_deg[b] * limb.get(b, 0.0) for b, c in cones.items()}
    cand = mount_candidates(component, n_candidates, mount)
    score = cone_scores(tracks, cand, widened)
    result = Placement(component, cand, score, maximise, widened)
    if pair_separation_deg is not None:
        result.pair, result.pair_score = best_pair(tracks, result, pair_separation_deg)
    return result


def best_pair(
    tracks: BodyTracks,
    placement: Placement,
    separation_deg: tuple[float, float],
    shortlist: int = 60,
) -> tuple[tuple[int, int] | None, float | None]:
    """Among the best-scored candidates, the pair within the separation range that is most
    often usable together (both clear of their cones), checked exactly on the tracks."""
    order = np.argsort(placement.score, kind="stable")[:shortlist]
    lo, hi = (math.cos(math.radians(x)) for x in separation_deg)
    best: tuple[int, int] | None = None
    best_value = math.inf
    blocked = {}
    for i in order.tolist():
        v = placement.candidates[i]
        hit = np.zeros(0, bool)
        parts = []
        for per in tracks.vectors.values():
            inside = np.zeros(tracks.n_epochs, bool)
            for body, cone in placement.cones_deg.items():
                inside |= per[body] @ v >= math.cos(math.radians(cone))
            parts.append(inside)
        hit = np.concatenate(parts)
        blocked[i] = hit
    for i, j in combinations(order.tolist(), 2):
        c = float(placement.candidates[i] @ placement.candidates[j])
        if not (hi <= c <= lo):
            continue
        value = float((blocked[i] | blocked[j]).mean())
        if value < best_value:
            best, best_value = (i, j), value
    return best, (best_value if best is not None else None)
