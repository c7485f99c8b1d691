"""(u,v) coverage of space-ground baselines, and the share of it each constraint loses.

With baseline ``b = r_space - r_ground`` (GCRS) and the source at (alpha, delta):
``e_u = (-sin a, cos a, 0)``, ``e_v = (-sin d cos a, -sin d sin a, cos d)``,
``u = b . e_u / lambda``, ``v = b . e_v / lambda``; here in gigawavelengths (Glambda).

A (u,v) point is one spacecraft-telescope pair at one sample time where both ends see the
source: the telescope above its mask and the source not occulted from the spacecraft. With
the scenario's ``mission.detection`` on, it must also detect: the baseline's SNR
(:mod:`vlbisched.core.sensitivity`) on the source's correlated flux density at that |uv|
must reach the threshold.

Field metrics of a set of points: the (u,v) filling fraction, the largest circular gap and
the natural-weighted beam (:func:`field_metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from vlbisched.core.sensitivity import baseline_snr
from vlbisched.core.timeline import PLAN, RollKey, Timeline
from vlbisched.errors import ScenarioError

if TYPE_CHECKING:
    from vlbisched.core.geometry import Geometry
    from vlbisched.schedules.schedule import Schedule

__all__ = [
    "Beam",
    "UVPoints",
    "convolution_radius_glambda",
    "detection_snr",
    "field_metrics",
    "filling_cover",
    "filling_fraction",
    "joint_uv_layers",
    "largest_gap",
    "loss_percent",
    "natural_beam",
    "sky_basis",
    "space_space_uv",
    "uv_glambda",
    "uv_points",
    "with_conjugates",
]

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
    """Space-ground (u,v) samples on the timeline grid: arrays of (telescopes, times)."""

    telescopes: list[str]
    t: FloatArray
    u_glambda: FloatArray
    v_glambda: FloatArray
    weights: FloatArray
    #: both ends see the source, (telescopes, times)
    visible: npt.NDArray[np.bool_]
    #: per spacecraft constraint name (and "combined"): the constraint holds, (times,)
    holds: dict[str, npt.NDArray[np.bool_]]
    long_baseline_glambda: float
    #: baseline SNR over the integration time, (telescopes, times); None without the
    #: detection model (then ``visible`` does not depend on it)
    snr: FloatArray | None = None

    @property
    def radius_glambda(self) -> FloatArray:
        return np.hypot(self.u_glambda, self.v_glambda)

    @property
    def long(self) -> npt.NDArray[np.bool_]:
        return self.radius_glambda >= self.long_baseline_glambda

    def kept(self, name: str = "combined") -> npt.NDArray[np.bool_]:
        """Visible points at which constraint ``name`` holds, (telescopes, times)."""
        return self.visible & self.holds[name][None, :]


def uv_points(tl: Timeline, t: FloatArray | None = None, roll: RollKey = PLAN) -> UVPoints:
    """Space-ground (u,v) samples at times ``t`` (default: the timeline's grid).

    Whether a constraint holds is read from its exact windows, so any sampling agrees with
    the windows; the planner samples at its bins' midpoints, and so do the season losses.
    """
    sc = tl.scenario
    times = tl.grid if t is None else np.asarray(t, dtype=np.float64)
    snap = tl.grid_snapshot if t is None else tl.geometry.at(times)
    occ_ok = tl.window("occultation").contains(times)
    names = [c.name for c in tl.constraints if c.role in ("spacecraft", "informative")]
    names = [n for n in names if n != "occultation"]
    holds = {n: tl.window(n, roll).contains(times) for n in names}
    in_combined = [c.name for c in tl.spacecraft_constraints() if c.name != "occultation"]
    holds["combined"] = np.logical_and.reduce(
        [holds[n] for n in in_combined] or [np.ones(times.size, bool)]
    )
    tels = sc.array
    u = np.empty((len(tels), times.size))
    v = np.empty_like(u)
    visible = np.empty(u.shape, bool)
    for k, tel in enumerate(tels):
        pos, _ = snap.station(tel.name)
        u[k], v[k] = uv_glambda(
            snap.r_sc - pos, tl.source.ra_deg, tl.source.dec_deg, sc.mission.wavelength_m
        )
        visible[k] = tl.window(f"ground:{tel.name}").contains(times) & occ_ok
    snr = None
    if sc.mission.detection.enabled:
        snr = detection_snr(sc, tl.spacecraft, tl.source, np.hypot(u, v))
        visible &= snr >= sc.mission.detection.snr_threshold
    return UVPoints(
        telescopes=[t.name for t in tels],
        t=times,
        u_glambda=u,
        v_glambda=v,
        weights=np.array([t.weight for t in tels]),
        visible=visible,
        holds=holds,
        long_baseline_glambda=sc.mission.long_baseline_glambda,
        snr=snr,
    )


def detection_snr(scenario: Any, craft: Any, source: Any, radius_glambda: FloatArray) -> FloatArray:
    """SNR of each space-ground point (telescopes, times) of ``scenario.array``: the source's
    correlated flux density at that |uv| over the baseline's noise."""
    mission = scenario.mission
    if source.flux_jy is None:
        raise ScenarioError(
            f"sources.{source.name}.flux_jy: the detection model (mission.detection.enabled) "
            "needs the source's correlated flux density in Jy; set it or turn detection off"
        )
    ratio = np.maximum(radius_glambda, 1e-9) / source.flux_baseline_glambda
    flux = source.flux_jy * ratio ** (-source.flux_index)
    ground = np.array([t.sefd for t in scenario.array])[:, None]
    return baseline_snr(
        flux,
        craft.antenna.sefd,
        ground,
        mission.bandwidth_ghz * 1e9,
        mission.integration_s,
        mission.detection.efficiency,
    )


def loss_percent(points: UVPoints) -> dict[str, float]:
    """Per constraint: percentage of visible (u,v) points at which it fails."""
    n = int(points.visible.sum())
    out = {}
    for name, ok in points.holds.items():
        lost = int((points.visible & ~ok[None, :]).sum())
        out[name] = 100.0 * lost / n if n else 0.0
    return out


def space_space_uv(
    geo_a: Geometry, geo_b: Geometry, t: FloatArray, wavelength_m: float
) -> tuple[FloatArray, FloatArray]:
    """(u,v) in Glambda of the baseline between two spacecraft observing the same source."""
    if geo_a.source.name != geo_b.source.name:
        raise ValueError("a space-space baseline needs both spacecraft on the same source")
    b = geo_a.position_km(t) - geo_b.position_km(t)
    return uv_glambda(b, geo_a.source.ra_deg, geo_a.source.dec_deg, wavelength_m)


def joint_uv_layers(
    schedules: Sequence[Schedule], timelines: Sequence[Timeline]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A joint plan's (u,v) samples on the timeline grid: scheduled space-ground points of
    each spacecraft, scheduled space-space points of each pair (both taking data), and the
    points either could have had but the plan does not use."""
    unused_u: list[np.ndarray] = []
    unused_v: list[np.ndarray] = []
    layers: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    taking, possible = [], []
    for s, tl in zip(schedules, timelines, strict=True):
        pts = uv_points(tl)
        data = s.taking_data(pts.t)
        taking.append(data)
        possible.append(pts.holds["combined"])
        used = pts.visible & data[None, :]
        spare = pts.visible & ~data[None, :]
        layers[f"{s.spacecraft}-ground"] = (pts.u_glambda[used], pts.v_glambda[used])
        unused_u.append(pts.u_glambda[spare])
        unused_v.append(pts.v_glambda[spare])
    wavelength = schedules[0].scenario.mission.wavelength_m
    t = timelines[0].grid
    for i, j in combinations(range(len(schedules)), 2):
        u, v = space_space_uv(timelines[i].geometry, timelines[j].geometry, t, wavelength)
        both = taking[i] & taking[j]
        spare = possible[i] & possible[j] & ~both
        name = f"{schedules[i].spacecraft}-{schedules[j].spacecraft} (space-space)"
        layers[name] = (u[both], v[both])
        unused_u.append(u[spare])
        unused_v.append(v[spare])
    return {
        "not scheduled": (np.concatenate(unused_u), np.concatenate(unused_v)),
        **layers,
    }


# --- field metrics ---------------------------------------------------------------------------
#: 1 microarcsecond in radians
MICROARCSEC_RAD = math.pi / 180.0 / 3600.0 / 1e6
#: 2 sqrt(2 ln 2): full width at half maximum of a Gaussian of unit standard deviation
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))


def with_conjugates(u: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Points and their conjugates (-u, -v): a real image's visibilities are Hermitian."""
    u = np.asarray(u, dtype=np.float64).ravel()
    v = np.asarray(v, dtype=np.float64).ravel()
    return np.concatenate([u, -u]), np.concatenate([v, -v])


def filling_fraction(
    u_glambda: FloatArray,
    v_glambda: FloatArray,
    fov_uas: float = 100.0,
    pixels_per_radius: int = 8,
) -> float:
    """(u,v) filling fraction of Palumbo, Doeleman, Johnson, Bouman & Chael (2019, ApJ 881, 62).

    Each point and its conjugate is convolved with a disc of radius ``0.71 / FOV`` (the
    resolution element in (u,v) of an image ``fov_uas`` across); the result is the share of
    the disc of radius max |uv| that the union of those discs covers. Area is counted on a
    square grid of ``pixels_per_radius`` pixels per convolution radius, a pixel filled when
    its centre lies within the radius of a point: each boundary is placed to within half a
    pixel (1/16 of the radius by default). 0 without points.
    """
    u, v = with_conjugates(u_glambda, v_glambda)
    if u.size == 0:
        return 0.0
    rmax = float(np.hypot(u, v).max())
    if rmax <= 0.0:
        return 1.0
    r_conv = convolution_radius_glambda(fov_uas)
    h = r_conv / pixels_per_radius
    k = int(pixels_per_radius)
    n = math.ceil(rmax / h)
    pad = k + 2
    size = 2 * (n + pad)
    # pixel i has its centre at (i + 0.5 - n - pad) h; points in pixel-index units:
    fi = (u / h + n + pad - 0.5).ravel()
    fj = (v / h + n + pad - 0.5).ravel()
    # one point per occupied 1/4-pixel cell: moves a point by at most 0.18 pixel
    key = np.unique(np.rint(4 * fi).astype(np.int64) * (8 * size) + np.rint(4 * fj))
    fi, fj = (key // (8 * size)) / 4.0, (key % (8 * size)) / 4.0
    bi, bj = np.rint(fi).astype(np.int64), np.rint(fj).astype(np.int64)
    ri, rj = fi - bi, fj - bj
    filled = np.zeros((size, size), bool)
    for di in range(-k - 1, k + 2):
        for dj in range(-k - 1, k + 2):
            near = (di - ri) ** 2 + (dj - rj) ** 2 <= k * k
            filled[bi[near] + di, bj[near] + dj] = True
    centre = (np.arange(size) + 0.5 - n - pad) * h
    inside = np.hypot(centre[:, None], centre[None, :]) <= rmax
    return float((filled & inside).sum() / inside.sum())


def convolution_radius_glambda(fov_uas: float) -> float:
    """The filling fraction's disc radius ``0.71 / FOV``, Glambda."""
    return 0.71 / (fov_uas * MICROARCSEC_RAD) / 1e9


#: pixel index offset of :func:`filling_cover`'s keys: columns and rows within 2**20 of 0
_KEY_OFFSET = 1 << 20


def filling_cover(
    u_glambda: FloatArray, v_glambda: FloatArray, fov_uas: float, pixels_per_radius: int = 2
) -> npt.NDArray[np.int64]:
    """The pixels each point's filling-fraction disc fills, on :func:`filling_fraction`'s
    grid rule at ``pixels_per_radius``: square pixels of side ``0.71 / FOV`` over
    ``pixels_per_radius``, centred off the origin, a pixel filled when its centre lies
    within the radius of the point. A pixel and its mirror through the origin are one key
    (a point's conjugate fills the mirror of what the point fills), so distinct keys count
    the union of the discs of points and conjugates, each key two pixels. Shape
    ``(K, *u.shape)``: a point's keys in its first layers, -1 after them."""
    u = np.asarray(u_glambda, np.float64)
    v = np.asarray(v_glambda, np.float64)
    k = int(pixels_per_radius)
    h = convolution_radius_glambda(fov_uas) / k
    fi, fj = (u / h - 0.5).ravel(), (v / h - 0.5).ravel()  # pixel i's centre at fi = i
    bi, bj = np.rint(fi).astype(np.int64), np.rint(fj).astype(np.int64)
    d = np.arange(-k - 1, k + 2)
    di, dj = (x.ravel()[:, None] for x in np.meshgrid(d, d, indexing="ij"))
    i, j = bi[None, :] + di, bj[None, :] + dj  # (offsets, points)
    near = (i - fi[None, :]) ** 2 + (j - fj[None, :]) ** 2 <= k * k
    key = (i + _KEY_OFFSET) * (1 << 21) + (j + _KEY_OFFSET)
    mirror = (-i - 1 + _KEY_OFFSET) * (1 << 21) + (-j - 1 + _KEY_OFFSET)
    key = np.where(near, np.minimum(key, mirror), np.iinfo(np.int64).max)
    key.sort(axis=0)
    key[1:][key[1:] == key[:-1]] = np.iinfo(np.int64).max  # a pixel and its mirror both near
    key.sort(axis=0)
    n = int((key < np.iinfo(np.int64).max).sum(axis=0).max(initial=0))
    out = np.where(key[:n] < np.iinfo(np.int64).max, key[:n], -1)
    return out.reshape((n, *u.shape))


def largest_gap(
    u_glambda: FloatArray,
    v_glambda: FloatArray,
    include_origin: bool = False,
    tolerance: float = 5e-3,
) -> tuple[float, float, float]:
    """Largest circular gap (Wielgus, Palumbo & Hamilton 2020, ApJ 901, 67).

    The gap is the largest circle lying wholly inside the disc of radius max |uv| with no
    (u,v) point nor conjugate strictly inside it: the measured baselines, as the authors'
    own implementation takes them (``include_origin``: the origin counted too, the zero
    baseline that a known total flux density stands for). Its radius at
    a centre c is ``min(distance to the nearest point, max|uv| - |c|)``, a function that
    changes by at most |dc|; a branch and bound over square cells (split while a cell's
    bound ``r(centre) + half-diagonal`` can beat the best found, nearest points from a k-d
    tree) finds the largest radius to within ``tolerance * max|uv|``.

    Returns (metric ``1 - r_gap / max|uv|``, r_gap in Glambda, max|uv| in Glambda); without
    points the metric is 0 (the whole disc is one gap).
    """
    u, v = with_conjugates(u_glambda, v_glambda)
    if u.size == 0:
        return 0.0, 0.0, 0.0
    rmax = float(np.hypot(u, v).max())
    if rmax <= 0.0:
        return 1.0, 0.0, 0.0
    if include_origin:
        u, v = np.append(u, 0.0), np.append(v, 0.0)

    from scipy.spatial import cKDTree

    tree = cKDTree(np.stack([u, v], axis=1))

    def radius(cx: FloatArray, cy: FloatArray) -> FloatArray:
        nearest, _ = tree.query(np.stack([cx, cy], axis=1))
        return np.minimum(nearest, rmax - np.hypot(cx, cy))

    n0 = 32
    half = rmax / n0
    grid = (np.arange(n0) + 0.5) * 2 * half - rmax
    cx, cy = (a.ravel() for a in np.meshgrid(grid, grid, indexing="ij"))
    best = 0.0
    eps = tolerance * rmax
    while cx.size:
        r = radius(cx, cy)
        best = max(best, float(r.max()))
        keep = r + half * math.sqrt(2.0) > best + eps
        if half * math.sqrt(2.0) <= eps or not keep.any():
            break
        cx, cy = cx[keep], cy[keep]
        half /= 2
        offsets = np.array([[-half, -half], [-half, half], [half, -half], [half, half]])
        cx = (cx[:, None] + offsets[None, :, 0]).ravel()
        cy = (cy[:, None] + offsets[None, :, 1]).ravel()
    return 1.0 - best / rmax, best, rmax


@dataclass(frozen=True)
class Beam:
    """Natural-weighted beam: full widths at half maximum (microarcsec) and the major axis's
    position angle (deg east of north)."""

    major_uas: float
    minor_uas: float
    position_angle_deg: float


def natural_beam(
    u_glambda: FloatArray, v_glambda: FloatArray, weights: FloatArray | None = None
) -> Beam:
    """The Gaussian with the curvature of the natural-weighted dirty beam at its peak.

    Natural weighting gives each visibility the weight ``w = 1 / sigma^2`` of its noise
    (``weights``, any common scale; None: equal noise): the dirty beam is ``B(x) = sum w
    cos(2 pi (u x + v y)) / sum w`` over points and conjugates; near its peak
    ``B ~ 1 - 2 pi^2 x^T C x`` with ``C`` the weighted second-moment matrix of (u,v) in
    wavelengths.
    A Gaussian ``exp(-x^T S^-1 x / 2)`` of the same curvature has ``S = C^-1 / (4 pi^2)``:
    along each principal axis of ``C`` with eigenvalue ``c`` the beam's standard deviation
    is ``1 / (2 pi sqrt(c))`` and its FWHM ``2 sqrt(2 ln 2)`` times that. The major axis is
    where (u,v) spread least; a single straight track leaves it unbounded (infinite).
    """
    u, v = with_conjugates(u_glambda, v_glambda)
    if u.size == 0:
        return Beam(math.inf, math.inf, 0.0)
    w = np.ones(u.size) if weights is None else np.tile(np.asarray(weights, np.float64).ravel(), 2)
    if w.shape != u.shape or not (np.isfinite(w).all() and (w >= 0).all() and w.sum() > 0):
        raise ValueError("natural_beam: one finite weight >= 0 per point, not all 0")
    lam = 1e9  # Glambda -> lambda

    def moment(x: FloatArray, y: FloatArray) -> float:
        return float(np.average(x * y, weights=w))

    c = np.array([[moment(u, u), moment(u, v)], [moment(u, v), moment(v, v)]]) * (lam * lam)
    vals, vecs = np.linalg.eigh(c)  # ascending: the first is the major axis's direction
    vals = np.clip(vals, 0.0, None)

    def fwhm_uas(ev: float) -> float:
        if ev <= 1e-12 * max(float(vals[-1]), 1.0):
            return math.inf
        return FWHM_PER_SIGMA / (2 * math.pi * math.sqrt(ev)) / MICROARCSEC_RAD

    eu, ev_ = vecs[:, 0]  # (u, v) direction of least spread = the beam's long axis
    pa = math.degrees(math.atan2(eu, ev_)) % 180.0
    return Beam(fwhm_uas(float(vals[0])), fwhm_uas(float(vals[1])), pa)


def field_metrics(
    u_glambda: FloatArray,
    v_glambda: FloatArray,
    fov_uas: float = 100.0,
    weights: FloatArray | None = None,
) -> dict[str, float | None]:
    """The field's coverage metrics of a set of (u,v) points (Glambda), JSON-ready (an
    unbounded beam axis is None); ``weights``: each point's ``1 / sigma^2`` for the
    natural-weighted beam (None: equal noise)."""
    metric, r_gap, rmax = largest_gap(u_glambda, v_glambda)
    beam = natural_beam(u_glambda, v_glambda, weights)

    def finite(x: float, digits: int) -> float | None:
        return round(x, digits) if math.isfinite(x) else None

    return {
        "uv_filling_fraction": round(filling_fraction(u_glambda, v_glambda, fov_uas), 4),
        "largest_gap_metric": round(metric, 4),
        "largest_gap_glambda": round(r_gap, 3),
        "max_uv_glambda": round(rmax, 3),
        "beam_major_uas": finite(beam.major_uas, 3),
        "beam_minor_uas": finite(beam.minor_uas, 3),
        "beam_pa_deg": round(beam.position_angle_deg, 2),
    }
