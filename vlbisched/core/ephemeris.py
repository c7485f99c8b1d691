"""Time, Sun and Moon, and Earth orientation, all offline.

Time inside vlbisched is float seconds (SI) since the start of a :class:`Horizon`, on the TT
scale, so differences are exact and leap seconds do not break arithmetic. Labels are UTC.

Sun and Moon come from JPL DE421 as shipped by the ``skyfield-data`` package, and Earth
orientation from skyfield's built-in tables (``load.timescale(builtin=True)``): nothing is
downloaded. Both vary slowly, so they are computed at coarse nodes and interpolated
(:mod:`vlbisched.core.interpolate`); the Earth rotation angle, which does not vary slowly, is
evaluated exactly at every epoch.

Positions are geocentric, in GCRS axes (ICRF), in km. The Moon's is geometric; the Sun's is
offered both geometric and astrometric (light time from the geocentre), with the geocentre's
barycentric velocity, so that a spacecraft can see the apparent Sun (aberration reaches about
21 arcsec, which moves an exclusion edge by minutes on an inertially held pointing).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
import numpy.typing as npt

from vlbisched.core.interpolate import HermiteTable
from vlbisched.core.times import TimeLike, utc_datetime
from vlbisched.errors import TimeInputError, VlbischedError

__all__ = [
    "EphemerisRangeError",
    "Horizon",
    "SolarSystem",
    "era_rad",
    "kernel",
    "timescale",
]

FloatArray = npt.NDArray[np.float64]

SECONDS_PER_DAY = 86400.0
DE421_FIRST = datetime(1900, 1, 2, tzinfo=UTC)
DE421_LAST = datetime(2053, 10, 1, tzinfo=UTC)


class EphemerisRangeError(VlbischedError):
    """A time outside the span the shipped ephemeris covers."""

    def __init__(self, start: datetime, end: datetime | None, duration_s: float = 0.0) -> None:
        span = (
            f"{start:%Y-%m-%d} to {end:%Y-%m-%d}"
            if end is not None
            else f"from {start:%Y-%m-%d} lasting {duration_s / SECONDS_PER_DAY:g} days"
        )
        super().__init__(
            f"horizon {span} is outside the shipped JPL DE421 ephemeris "
            f"({DE421_FIRST:%Y-%m-%d} to {DE421_LAST:%Y-%m-%d}); choose dates inside it"
        )
        self.start = start
        self.end = end


@cache
def timescale() -> Any:
    """skyfield's timescale from its built-in leap-second and Delta T tables."""
    from skyfield.api import load

    return load.timescale(builtin=True)


@cache
def kernel() -> Any:
    """JPL DE421 from the installed ``skyfield-data`` package (never downloaded)."""
    from skyfield.jpllib import SpiceKernel

    path = resources.files("skyfield_data") / "data" / "de421.bsp"
    return SpiceKernel(str(path))


def j2000_seconds(when: TimeLike) -> float:
    """TT seconds since J2000.0 of an instant (anything :func:`utc_datetime` takes)."""
    tt = timescale().from_datetime(utc_datetime(when, "when"))
    return float(((tt.whole - 2451545.0) + tt.tt_fraction) * SECONDS_PER_DAY)


def parse_iso_utc(text: str) -> datetime:
    """An ISO 8601 time (``Z`` or an offset, or none for UTC) as an aware UTC datetime."""
    return utc_datetime(str(text), "time")


def as_utc(value: TimeLike) -> datetime:
    """Any time :func:`~vlbisched.core.times.utc_datetime` takes, as an aware UTC datetime."""
    return utc_datetime(value, "time")


@dataclass(frozen=True, init=False)
class Horizon:
    """A span of time: ``start_utc`` and a length in seconds.

    ``t`` values are SI seconds since ``start_utc`` on the TT scale. The start may be
    anything :func:`~vlbisched.core.times.utc_datetime` takes (an aware datetime, an ISO
    string, a numpy datetime64, an astropy or Skyfield Time); it is kept as a UTC datetime.
    """

    start_utc: datetime
    duration_s: float
    _jd_tt: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __init__(self, start_utc: TimeLike, duration_s: float) -> None:
        start = utc_datetime(start_utc, "Horizon start_utc")
        object.__setattr__(self, "start_utc", start)
        if not (isinstance(duration_s, int | float | np.number) and duration_s > 0):
            raise TimeInputError(
                f"Horizon duration_s = {duration_s!r}: the horizon length must be a positive "
                "number of seconds"
            )
        object.__setattr__(self, "duration_s", float(duration_s))
        if start < DE421_FIRST or self.duration_s > (DE421_LAST - start).total_seconds():
            try:
                end: datetime | None = start + timedelta(seconds=self.duration_s)
            except OverflowError:  # a huge or infinite length
                end = None
            raise EphemerisRangeError(start, end, self.duration_s)
        t0 = timescale().from_datetime(start)
        object.__setattr__(self, "_jd_tt", (float(t0.whole), float(t0.tt_fraction)))

    @property
    def end_utc(self) -> datetime:
        return self.start_utc + timedelta(seconds=self.duration_s)

    def sf_time(self, t: npt.ArrayLike) -> Any:
        """skyfield ``Time`` for seconds ``t`` since the start."""
        whole, frac = self._jd_tt
        return timescale().tt_jd(whole, frac + np.asarray(t, dtype=np.float64) / SECONDS_PER_DAY)

    def jd_tt(self, t: npt.ArrayLike) -> FloatArray:
        whole, frac = self._jd_tt
        return whole + (frac + np.asarray(t, dtype=np.float64) / SECONDS_PER_DAY)

    @property
    def start_j2000_s(self) -> float:
        """The start as TT seconds since J2000.0 (the time argument of the orbit models)."""
        whole, frac = self._jd_tt
        return ((whole - 2451545.0) + frac) * SECONDS_PER_DAY

    def seconds_since_start(self, when: TimeLike) -> float:
        """TT seconds from the start to an instant (anything ``utc_datetime`` takes), to the
        microsecond: the day fractions put 10:15:00 at 36899.99999999999 s, and an edge a
        hair before a bin's would take that bin (a blackout from 10:15 blocked 10:14)."""
        tt = timescale().from_datetime(utc_datetime(when, "when"))
        whole, frac = self._jd_tt
        return round(float(((tt.whole - whole) + (tt.tt_fraction - frac)) * SECONDS_PER_DAY), 6)

    def _jd_tt_pair(self, t: FloatArray) -> tuple[float, FloatArray]:
        whole, frac = self._jd_tt
        return whole, frac + t / SECONDS_PER_DAY

    def utc(self, t: npt.ArrayLike) -> npt.NDArray[np.datetime64]:
        """UTC labels (numpy ``datetime64[ms]``) of seconds since the start."""
        t = np.asarray(t, dtype=np.float64)
        ts = timescale()
        # TT - UTC at the start and the end; they differ only across a leap second.
        ends = ts.tt_jd(*self._jd_tt_pair(np.array([0.0, self.duration_s])))
        offsets = (ends.tt - _utc_jd(ends)) * SECONDS_PER_DAY
        base = np.datetime64(self.start_utc.replace(tzinfo=None), "ms")
        if abs(offsets[1] - offsets[0]) < 1e-3:
            return base + np.round(t * 1e3).astype("timedelta64[ms]")
        times = ts.tt_jd(*self._jd_tt_pair(t.ravel()))
        utc_jd = _utc_jd(times)
        start_utc_jd = _utc_jd(ts.from_datetime(self.start_utc))
        ms = np.round((utc_jd - start_utc_jd) * SECONDS_PER_DAY * 1e3).astype("timedelta64[ms]")
        return (base + ms).reshape(t.shape)

    def utc_day(self, t: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """UTC calendar day of seconds ``t`` since the start: 0 for the day the horizon
        starts in. The one definition of a day for budgets, in planner and validator."""
        labels = self.utc(t)
        first = np.datetime64(self.start_utc.replace(tzinfo=None), "D")
        return (labels.astype("datetime64[D]") - first).astype(np.int64)

    def iso_ms(self, t: float) -> str:
        """ISO 8601 UTC label with a Z, to the millisecond."""
        return str(np.datetime_as_string(self.utc(t), unit="ms")) + "Z"

    def iso(self, t: float) -> str:
        """ISO 8601 UTC label with a Z, to the second."""
        return str(np.datetime_as_string(self.utc(t), unit="s")) + "Z"


def _utc_jd(times: Any) -> FloatArray:
    """UTC as a Julian date, counting a leap second day as 86401 s."""
    year, month, day, hour, minute, second = times.utc
    dt = np.asarray(
        [
            datetime(int(y), int(mo), int(d), tzinfo=UTC).timestamp()
            for y, mo, d in zip(
                np.atleast_1d(year), np.atleast_1d(month), np.atleast_1d(day), strict=True
            )
        ]
    )
    sod = np.atleast_1d(hour) * 3600.0 + np.atleast_1d(minute) * 60.0 + np.atleast_1d(second)
    out = 2440587.5 + (dt + sod) / SECONDS_PER_DAY
    return out if np.ndim(year) else out[0]


def era_rad(jd_ut1: npt.ArrayLike) -> FloatArray:
    """Earth rotation angle (IAU 2000), radians, from a UT1 Julian date."""
    jd = np.asarray(jd_ut1, dtype=np.float64)
    d = jd - 2451545.0
    turns = 0.7790572732640 + 0.00273781191135448 * d + np.mod(jd, 1.0)
    return 2 * np.pi * np.mod(turns, 1.0)


class SolarSystem:
    """Sun, Moon and Earth orientation over a horizon, from coarse nodes.

    ``node_step_s`` is the node spacing for the Sun, Moon and the celestial-to-intermediate
    matrix (precession-nutation). The tests bound the interpolation error at the default.
    """

    def __init__(self, horizon: Horizon, node_step_s: float = 3600.0) -> None:
        self.horizon = horizon
        self.node_step_s = node_step_s
        pad = 2 * node_step_s
        n = int(np.ceil((horizon.duration_s + 2 * pad) / node_step_s)) + 1
        nodes = -pad + node_step_s * np.arange(n)
        self.nodes = nodes
        t = horizon.sf_time(nodes)
        eph = kernel()
        earth = eph["earth"]
        sun = (eph["sun"] - earth).at(t)
        moon = (eph["moon"] - earth).at(t)
        self._sun = HermiteTable(nodes, sun.position.km, sun.velocity.km_per_s)
        self._moon = HermiteTable(nodes, moon.position.km, moon.velocity.km_per_s)
        geocentre = earth.at(t)
        astrometric = geocentre.observe(eph["sun"])
        self._sun_astrometric = HermiteTable(
            nodes, astrometric.position.km, astrometric.velocity.km_per_s
        )
        self._earth_velocity = HermiteTable(nodes, geocentre.velocity.km_per_s)

        from skyfield.framelib import itrs

        gcrs_to_itrs = itrs.rotation_at(t)  # (3, 3, n)
        delta_t = np.asarray(t.delta_t, dtype=np.float64)
        era = era_rad(t.tt - delta_t / SECONDS_PER_DAY)
        # Strip the fast Earth rotation: C = R3(-ERA) @ M varies only with precession-nutation.
        c, s = np.cos(era), np.sin(era)
        m = gcrs_to_itrs
        cmat = np.empty_like(m)
        cmat[0] = c * m[0] - s * m[1]
        cmat[1] = s * m[0] + c * m[1]
        cmat[2] = m[2]
        self._cmat = HermiteTable(nodes, cmat)
        self._delta_t = HermiteTable(nodes, delta_t)

    def sun_km(self, t: npt.ArrayLike) -> FloatArray:
        """Geocentric Sun position, GCRS, km, shape (3, N)."""
        return self._sun(t)

    def sun_astrometric_km(self, t: npt.ArrayLike) -> FloatArray:
        """Sun position seen from the geocentre with light time, GCRS, km, shape (3, N)."""
        return self._sun_astrometric(t)

    def earth_velocity_km_s(self, t: npt.ArrayLike) -> FloatArray:
        """Barycentric velocity of the geocentre, km/s, shape (3, N)."""
        return self._earth_velocity(t)

    def moon_km(self, t: npt.ArrayLike) -> FloatArray:
        """Geocentric Moon position, GCRS, km, shape (3, N)."""
        return self._moon(t)

    def era_rad(self, t: npt.ArrayLike) -> FloatArray:
        jd_tt = self.horizon.jd_tt(t)
        return era_rad(jd_tt - self._delta_t(t) / SECONDS_PER_DAY)

    def earth_rotation(self, t: npt.ArrayLike) -> EarthRotation:
        """ITRS <-> GCRS rotation at times ``t`` (N,), shared by every station."""
        t = np.asarray(t, dtype=np.float64)
        era = self.era_rad(t)
        return EarthRotation(np.cos(era), np.sin(era), self._cmat(t))

    def itrs_to_gcrs(self, r_itrs: npt.ArrayLike, t: npt.ArrayLike) -> FloatArray:
        """Rotate body-fixed vectors (3,) or (3, N) to GCRS at times ``t`` (N,)."""
        return self.earth_rotation(t).to_gcrs(r_itrs)

    def gcrs_to_itrs(self, r_gcrs: npt.ArrayLike, t: npt.ArrayLike) -> FloatArray:
        """Inverse of :meth:`itrs_to_gcrs`."""
        return self.earth_rotation(t).to_itrs(r_gcrs)


@dataclass(frozen=True)
class EarthRotation:
    """r_gcrs = C^T R3(-ERA) r_itrs at a set of epochs (cos and sin of ERA, C as (3, 3, N))."""

    cos_era: FloatArray
    sin_era: FloatArray
    cmat: FloatArray

    def to_gcrs(self, r_itrs: npt.ArrayLike) -> FloatArray:
        r = np.asarray(r_itrs, dtype=np.float64)
        c, s, cm = self.cos_era, self.sin_era, self.cmat
        x, y, z = r[0], r[1], r[2]
        xi = c * x - s * y
        yi = s * x + c * y
        zi = np.broadcast_to(z, xi.shape)
        return np.stack(
            [
                cm[0, 0] * xi + cm[1, 0] * yi + cm[2, 0] * zi,
                cm[0, 1] * xi + cm[1, 1] * yi + cm[2, 1] * zi,
                cm[0, 2] * xi + cm[1, 2] * yi + cm[2, 2] * zi,
            ]
        )

    def to_itrs(self, r_gcrs: npt.ArrayLike) -> FloatArray:
        r = np.asarray(r_gcrs, dtype=np.float64)
        cm = self.cmat
        xi = cm[0, 0] * r[0] + cm[0, 1] * r[1] + cm[0, 2] * r[2]
        yi = cm[1, 0] * r[0] + cm[1, 1] * r[1] + cm[1, 2] * r[2]
        zi = cm[2, 0] * r[0] + cm[2, 1] * r[1] + cm[2, 2] * r[2]
        c, s = self.cos_era, self.sin_era
        return np.stack([c * xi + s * yi, -s * xi + c * yi, zi])
