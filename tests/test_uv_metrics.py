"""The field's (u,v) metrics on cases with answers worked out by hand: a ring, a single
straight track, a filled disc."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vlbisched.core.uv import (
    MICROARCSEC_RAD,
    field_metrics,
    filling_cover,
    filling_fraction,
    largest_gap,
    natural_beam,
)

R = 20.0  # Glambda
FOV_UAS = 100.0
#: convolution radius 0.71 / FOV, Glambda (1.4645 Glambda for 100 microarcsec)
R_CONV = 0.71 / (FOV_UAS * MICROARCSEC_RAD) / 1e9
FWHM = 2 * math.sqrt(2 * math.log(2))
glambda = 1.0
percent = 0.01

pytestmark = pytest.mark.unit


def ring(n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Points on half a circle of radius R: with their conjugates, the whole circle."""
    th = np.linspace(0.0, math.pi, n, endpoint=False)
    return R * np.sin(th), R * np.cos(th)


def track(n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """One straight track through the origin along u, from -R to R."""
    return np.linspace(-R, R, n), np.zeros(n)


def disc(step: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    g = np.arange(-R, R + step / 2, step)
    u, v = np.meshgrid(g, g)
    inside = np.hypot(u, v) <= R
    return u[inside], v[inside]


def test_filling_fraction_of_a_ring_is_the_annulus_share() -> None:
    # The discs of radius r along a circle of radius R fill the annulus [R - r, R] of the
    # disc of radius R (and spill outside it): (R^2 - (R - r)^2) / R^2 = 0.1411.
    expected = (R**2 - (R - R_CONV) ** 2) / R**2
    assert filling_fraction(*ring(), fov_uas=FOV_UAS) == pytest.approx(expected, abs=1 * percent)


def test_filling_fraction_of_a_track_is_a_band_through_the_disc() -> None:
    # The band |v| <= r across the disc of radius R: 2 (r sqrt(R^2 - r^2) + R^2 asin(r/R)).
    band = 2 * (R_CONV * math.sqrt(R**2 - R_CONV**2) + R**2 * math.asin(R_CONV / R))
    expected = band / (math.pi * R**2)
    assert filling_fraction(*track(), fov_uas=FOV_UAS) == pytest.approx(expected, abs=0.5 * percent)


def test_filling_fraction_of_a_filled_disc_is_one_and_of_nothing_zero() -> None:
    assert filling_fraction(*disc(), fov_uas=FOV_UAS) == pytest.approx(1.0, abs=1e-9)
    assert filling_fraction(np.zeros(0), np.zeros(0)) == 0.0


def test_filling_fraction_grows_with_the_field_of_view() -> None:
    # A wider image needs finer (u,v) sampling: each point fills less.
    u, v = ring()
    assert filling_fraction(u, v, fov_uas=200.0) < filling_fraction(u, v, fov_uas=100.0)


def union_area(u: np.ndarray, v: np.ndarray, step: float) -> float:
    """The area of the discs of radius R_CONV around the points and their conjugates, by
    brute force on a fine grid (Glambda^2)."""
    uu, vv = np.concatenate([u, -u]), np.concatenate([v, -v])
    lo = min(uu.min(), vv.min()) - R_CONV - step
    hi = max(uu.max(), vv.max()) + R_CONV + step
    g = np.arange(lo, hi, step) + step / 2
    x, y = np.meshgrid(g, g, indexing="ij")
    filled = np.zeros(x.shape, bool)
    for a, b in zip(uu, vv, strict=True):
        filled |= (x - a) ** 2 + (y - b) ** 2 <= R_CONV**2
    return float(filled.sum()) * step**2


@pytest.mark.parametrize("per_radius", [2, 4])
def test_the_filling_cover_counts_the_union_of_the_discs(per_radius: int) -> None:
    """Two pixels per key (a pixel and its mirror): the keys' area is the union's, to the
    grid's half-pixel edges; a point and its conjugate fill the same keys."""
    rng = np.random.default_rng(7)
    u, v = rng.uniform(-12, 12, 40), rng.uniform(-12, 12, 40)
    keys = filling_cover(u, v, FOV_UAS, per_radius)
    assert keys.shape[1:] == u.shape
    h = R_CONV / per_radius
    area = 2 * np.unique(keys[keys >= 0]).size * h**2
    assert area == pytest.approx(union_area(u, v, R_CONV / 40), rel=2 * percent)
    mirrored = filling_cover(-u, -v, FOV_UAS, per_radius)
    assert all(
        set(keys[:, i][keys[:, i] >= 0]) == set(mirrored[:, i][mirrored[:, i] >= 0])
        for i in range(u.size)
    )
    # One point far from the origin fills its own disc twice over (with its conjugate).
    one = filling_cover(np.array([15.0]), np.array([3.0]), FOV_UAS, per_radius)
    assert 2 * (one >= 0).sum() * h**2 == pytest.approx(2 * math.pi * R_CONV**2, rel=10 * percent)


def test_largest_gap_of_a_ring_is_its_whole_interior() -> None:
    # The measured points only (the authors' own implementation): the largest empty circle
    # inside a ring is its interior, radius R, metric 0. With the origin counted as sampled
    # (a known total flux), it touches the origin and the ring: radius R/2, metric 1/2.
    tol = 5e-3 * R + 0.05 * glambda  # the search tolerance plus the ring's point spacing
    metric, r_gap, rmax = largest_gap(*ring())
    assert rmax == pytest.approx(R)
    assert r_gap == pytest.approx(R, abs=tol)
    assert metric == pytest.approx(0.0, abs=tol / R)
    metric, r_half, _ = largest_gap(*ring(), include_origin=True)
    assert r_half == pytest.approx(R / 2, abs=tol)
    assert metric == pytest.approx(0.5, abs=tol / R)


def test_natural_weights_are_the_noise_of_each_point() -> None:
    # Two points, on the u and the v axis at R, weights 3 and 1 (1 / sigma^2): the weighted
    # second moments are 3 R^2 / 4 along u and R^2 / 4 along v, so the beam is longest
    # north-south. Equal weights make it round.
    def fwhm_uas(c_glambda2: float) -> float:
        return FWHM / (2 * math.pi * math.sqrt(c_glambda2) * 1e9) / MICROARCSEC_RAD

    u, v = np.array([R, 0.0]), np.array([0.0, R])
    b = natural_beam(u, v, np.array([3.0, 1.0]))
    assert b.major_uas == pytest.approx(fwhm_uas(R**2 / 4), rel=1e-9)
    assert b.minor_uas == pytest.approx(fwhm_uas(3 * R**2 / 4), rel=1e-9)
    assert b.position_angle_deg == pytest.approx(0.0, abs=1e-9)
    even = natural_beam(u, v)
    assert even.major_uas == pytest.approx(even.minor_uas, rel=1e-9)
    assert even.major_uas == pytest.approx(fwhm_uas(R**2 / 2), rel=1e-9)
    with pytest.raises(ValueError, match="one finite weight"):
        natural_beam(u, v, np.array([1.0, -1.0]))


def test_largest_gap_of_a_track_and_of_a_disc() -> None:
    # Beside a straight diameter, the largest circle inside the disc has radius R/2.
    _, r_gap, _ = largest_gap(*track())
    assert r_gap == pytest.approx(R / 2, abs=5e-3 * R)
    # A square lattice of spacing s leaves holes of radius s / sqrt(2).
    step = 0.2
    metric, r_hole, _ = largest_gap(*disc(step))
    assert r_hole == pytest.approx(step / math.sqrt(2), abs=5e-3 * R)
    assert metric > 0.99


def test_natural_beam_of_a_ring_a_disc_and_a_track() -> None:
    # Second moments: a ring <u^2> = R^2/2, a uniform disc R^2/4, per axis; the beam's
    # FWHM along an axis of moment c is 2 sqrt(2 ln 2) / (2 pi sqrt(c)).
    def fwhm_uas(c_glambda2: float) -> float:
        return FWHM / (2 * math.pi * math.sqrt(c_glambda2) * 1e9) / MICROARCSEC_RAD

    b = natural_beam(*ring())
    assert b.major_uas == pytest.approx(fwhm_uas(R**2 / 2), rel=1e-3)
    assert b.minor_uas == pytest.approx(b.major_uas, rel=1e-3)
    b = natural_beam(*disc())
    assert b.major_uas == pytest.approx(fwhm_uas(R**2 / 4), rel=1e-2)
    # A track along u resolves only east-west: the beam is unbounded north-south.
    u, v = track()
    b = natural_beam(u, v)
    assert math.isinf(b.major_uas)
    assert b.minor_uas == pytest.approx(fwhm_uas(float(np.mean(u * u))), rel=1e-9)
    assert b.position_angle_deg == pytest.approx(0.0, abs=1e-6)  # the long axis is north


def test_field_metrics_are_json_ready() -> None:
    m = field_metrics(*track())
    assert m["beam_major_uas"] is None  # unbounded
    assert all(v is None or math.isfinite(v) for v in m.values())
    assert set(m) >= {"uv_filling_fraction", "largest_gap_metric", "beam_minor_uas"}


def test_the_plan_text_states_the_metrics() -> None:
    from vlbisched.outputs.summary import field_metrics_line

    m = {"largest_gap_glambda": 10.0, "max_uv_glambda": 20.0, **field_metrics(*track())}
    line = field_metrics_line(m)
    assert "filling fraction" in line and "beam unbounded x" in line and "of 20 Glambda" in line


def test_a_source_without_data_says_so() -> None:
    from vlbisched.outputs.summary import field_metrics_line

    none = field_metrics(np.zeros(0), np.zeros(0), 100.0)
    assert field_metrics_line(none) == "no (u,v) data"
