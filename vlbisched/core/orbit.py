"""Spacecraft orbits: Keplerian with J2 secular rates, Cowell, TLE and OEM sources.

Every orbit model answers ``state(t)`` with GCRS position (km) and velocity (km/s), shape
(3, N), at ``t`` in TT seconds since J2000.0. Numerical sources (Cowell, TLE, OEM) are
tabulated at nodes with velocities and interpolated with cubic Hermite polynomials, whose
error at these node spacings is far below a metre (see the tests).

Constants are those of EGM96 / WGS84 (GM, J2, J3, equatorial radius) and DE421 (Sun, Moon).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

from vlbisched.core.ephemeris import Horizon, SolarSystem, j2000_seconds, timescale
from vlbisched.core.interpolate import HermiteTable
from vlbisched.core.oem import read_oem
from vlbisched.core.vectors import cross
from vlbisched.errors import OrbitDataError

if TYPE_CHECKING:
    from vlbisched.scenario import KeplerOrbit, OemOrbit, TleOrbit

__all__ = [
    "Cowell",
    "KeplerJ2",
    "OrbitModel",
    "Tabulated",
    "elements_to_state",
    "make_orbit",
]

FloatArray = npt.NDArray[np.float64]

GM_EARTH = 398600.4418  # km^3 s^-2
R_EARTH = 6378.137  # km
J2 = 1.08262668e-3
J3 = -2.53265649e-6
GM_SUN = 132712440041.94  # km^3 s^-2
GM_MOON = 4902.800066  # km^3 s^-2


class OrbitModel(Protocol):
    @property
    def period_s(self) -> float: ...

    def state(self, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray]: ...


def solve_kepler(mean_anomaly: FloatArray, e: float) -> FloatArray:
    """Eccentric anomaly from mean anomaly (radians), Newton iterations to 1e-15 rad."""
    m = np.mod(mean_anomaly, 2 * np.pi)
    ecc = m + e * np.sin(m) if e < 0.8 else np.full_like(m, np.pi)
    for _ in range(30):
        f = ecc - e * np.sin(ecc) - m
        step = f / (1 - e * np.cos(ecc))
        ecc = ecc - step
        if np.max(np.abs(step), initial=0.0) < 1e-15:
            break
    return ecc


def true_to_mean(nu: float, e: float) -> float:
    ecc = 2 * math.atan2(math.sqrt(1 - e) * math.sin(nu / 2), math.sqrt(1 + e) * math.cos(nu / 2))
    return ecc - e * math.sin(ecc)


def state_to_elements(
    r_km: npt.ArrayLike, v_km_s: npt.ArrayLike, mu: float = GM_EARTH
) -> tuple[float, float, float, float, float, float]:
    """Osculating elements of one state: a (km), e, i, RAAN, argument of perigee and mean
    anomaly (rad). Circular or equatorial orbits take the node or perigee at the x axis or
    the node, as usual."""
    r = np.asarray(r_km, dtype=np.float64)
    v = np.asarray(v_km_s, dtype=np.float64)
    rn = float(np.linalg.norm(r))
    h = np.cross(r, v)
    node = np.cross([0.0, 0.0, 1.0], h)
    e_vec = np.cross(v, h) / mu - r / rn
    e = float(np.linalg.norm(e_vec))
    a = 1.0 / (2.0 / rn - float(v @ v) / mu)
    i = math.acos(float(np.clip(h[2] / np.linalg.norm(h), -1.0, 1.0)))
    n = float(np.linalg.norm(node))
    # Reference directions where the node or perigee is undefined.
    ref_node = node / n if n > 1e-12 else np.array([1.0, 0.0, 0.0])
    raan = math.atan2(ref_node[1], ref_node[0]) % (2 * math.pi)
    q = np.cross(h / np.linalg.norm(h), ref_node)
    peri = e_vec / e if e > 1e-12 else ref_node
    argp = math.atan2(float(peri @ q), float(peri @ ref_node)) % (2 * math.pi)
    p_dir = np.cross(h / np.linalg.norm(h), peri)
    nu = math.atan2(float(r @ p_dir), float(r @ peri))
    return a, e, i, raan, argp, true_to_mean(nu, e) % (2 * math.pi)


def elements_to_state(
    a_km: float,
    e: float,
    i_rad: float,
    raan_rad: npt.ArrayLike,
    argp_rad: npt.ArrayLike,
    mean_anomaly_rad: npt.ArrayLike,
    mu: float = GM_EARTH,
) -> tuple[FloatArray, FloatArray]:
    """Position (km) and velocity (km/s), (3, N), from Keplerian elements."""
    raan = np.asarray(raan_rad, dtype=np.float64)
    argp = np.asarray(argp_rad, dtype=np.float64)
    m = np.atleast_1d(np.asarray(mean_anomaly_rad, dtype=np.float64))
    ecc = solve_kepler(m, e)
    cos_e, sin_e = np.cos(ecc), np.sin(ecc)
    b = a_km * math.sqrt(1 - e * e)
    # Perifocal coordinates.
    xp = a_km * (cos_e - e)
    yp = b * sin_e
    rdot = math.sqrt(mu * a_km) / (a_km * (1 - e * cos_e))
    vxp = -a_km * sin_e * rdot / a_km
    vyp = b * cos_e * rdot / a_km
    co, so = np.cos(raan), np.sin(raan)
    cw, sw = np.cos(argp), np.sin(argp)
    ci, si = math.cos(i_rad), math.sin(i_rad)
    px = co * cw - so * sw * ci
    py = so * cw + co * sw * ci
    pz = sw * si
    qx = -co * sw - so * cw * ci
    qy = -so * sw + co * cw * ci
    qz = cw * si
    r = np.stack([px * xp + qx * yp, py * xp + qy * yp, pz * xp + qz * yp])
    v = np.stack([px * vxp + qx * vyp, py * vxp + qy * vyp, pz * vxp + qz * vyp])
    return r, v


@dataclass(frozen=True)
class KeplerJ2:
    """Keplerian orbit with the J2 secular drift of node, perigee and mean anomaly.

    The scenario's osculating elements are used as mean elements; the short-period J2 terms
    (a few km at BHEX) are ignored. This is the fast path: closed form at any epoch.
    """

    epoch_j2000_s: float
    a_km: float
    e: float
    i_rad: float
    raan_rad: float
    argp_rad: float
    mean_anomaly_rad: float
    j2: float = J2

    @classmethod
    def from_spec(cls, spec: KeplerOrbit, j2: float = J2) -> KeplerJ2:
        e = spec.eccentricity
        return cls(
            epoch_j2000_s=j2000_seconds(spec.epoch_utc),
            a_km=spec.semi_major_axis_km,
            e=e,
            i_rad=math.radians(spec.inclination_deg),
            raan_rad=math.radians(spec.raan_deg),
            argp_rad=math.radians(spec.arg_perigee_deg),
            mean_anomaly_rad=true_to_mean(math.radians(spec.true_anomaly_deg), e),
            j2=j2,
        )

    def fit_mean_elements(self, orbits: float = 2.0, samples: int = 400) -> KeplerJ2:
        """Mean elements whose J2 secular motion best fits the J2 numerical orbit.

        Treating osculating elements as mean ones puts the short-period J2 terms into the mean
        motion (an along-track drift of tens of km a day at BHEX). This least-squares fit over
        ``orbits`` revolutions of a J2-only Cowell integration removes that drift.
        """
        span = orbits * 2 * math.pi / self.mean_motion_rad_s
        t = self.epoch_j2000_s + np.linspace(0.0, span, samples)
        truth = Cowell.from_kepler(self, j3=0.0, third_body=False).propagate(t[0], t[-1])
        target = truth.state(t)[0].ravel()

        def model(p: FloatArray) -> FloatArray:
            return self._from_nonsingular(p).state(t)[0].ravel()

        p = self._nonsingular()
        scale = np.array([1.0, 1e-4, 1e-4, 1e-5, 1e-5, 1e-5])
        for _ in range(12):
            f0 = model(p)
            jac = np.empty((f0.size, 6))
            for k in range(6):
                dp = np.zeros(6)
                dp[k] = scale[k]
                jac[:, k] = (model(p + dp) - f0) / scale[k]
            step, *_ = np.linalg.lstsq(jac, target - f0, rcond=None)
            p = p + step
            if abs(step[0]) < 1e-7 and np.max(np.abs(step[1:])) < 1e-12:
                break
        return self._from_nonsingular(p)

    def _nonsingular(self) -> FloatArray:
        return np.array(
            [
                self.a_km,
                self.e * math.cos(self.argp_rad),
                self.e * math.sin(self.argp_rad),
                self.i_rad,
                self.raan_rad,
                self.argp_rad + self.mean_anomaly_rad,
            ]
        )

    def _from_nonsingular(self, p: FloatArray) -> KeplerJ2:
        a, ex, ey, inc, raan, lam = (float(x) for x in p)
        e = math.hypot(ex, ey)
        argp = math.atan2(ey, ex) if e > 0 else 0.0
        return KeplerJ2(self.epoch_j2000_s, a, e, inc, raan, argp, lam - argp, self.j2)

    @property
    def mean_motion_rad_s(self) -> float:
        return math.sqrt(GM_EARTH / self.a_km**3)

    @property
    def rates_rad_s(self) -> tuple[float, float, float]:
        """Secular rates of RAAN, argument of perigee and mean anomaly."""
        n = self.mean_motion_rad_s
        p = self.a_km * (1 - self.e**2)
        k = 1.5 * self.j2 * (R_EARTH / p) ** 2 * n
        si2 = math.sin(self.i_rad) ** 2
        raan_dot = -k * math.cos(self.i_rad)
        argp_dot = 0.5 * k * (4 - 5 * si2)
        m_dot = n + k * math.sqrt(1 - self.e**2) * (1 - 1.5 * si2)
        return raan_dot, argp_dot, m_dot

    @property
    def period_s(self) -> float:
        """Anomalistic period including the J2 rate of the mean anomaly."""
        return 2 * math.pi / self.rates_rad_s[2]

    def state(self, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        dt = np.atleast_1d(np.asarray(t, dtype=np.float64)) - self.epoch_j2000_s
        raan_dot, argp_dot, m_dot = self.rates_rad_s
        r, v = elements_to_state(
            self.a_km,
            self.e,
            self.i_rad,
            self.raan_rad + raan_dot * dt,
            self.argp_rad + argp_dot * dt,
            self.mean_anomaly_rad + m_dot * dt,
        )
        # v = dr/dt: the two-body velocity at the J2 mean-anomaly rate, plus the rotations
        # of the node about the pole and of the perigee about the orbit normal.
        h = cross(r, v)
        h /= np.linalg.norm(h, axis=0)
        node_spin = cross(np.array([0.0, 0.0, raan_dot]), r)
        v = v * (m_dot / self.mean_motion_rad_s) + node_spin + argp_dot * cross(h, r)
        return r, v


class Tabulated:
    """An orbit tabulated at nodes (positions and velocities) and Hermite-interpolated."""

    def __init__(self, t: FloatArray, r_km: FloatArray, v_km_s: FloatArray, label: str) -> None:
        self.table = HermiteTable(t, r_km, v_km_s)
        self.label = label
        r0 = r_km[:, 0]
        v0 = v_km_s[:, 0]
        energy = 0.5 * float(v0 @ v0) - GM_EARTH / float(np.linalg.norm(r0))
        a = -GM_EARTH / (2 * energy)
        self.period_s = 2 * math.pi * math.sqrt(a**3 / GM_EARTH)

    @property
    def start(self) -> float:
        return self.table.start

    @property
    def end(self) -> float:
        return self.table.end

    def state(self, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        tq = np.atleast_1d(np.asarray(t, dtype=np.float64))
        lo, hi = tq.min(initial=np.inf), tq.max(initial=-np.inf)
        slack = 1e-6
        if lo < self.start - slack or hi > self.end + slack:
            raise OrbitRangeError(
                f"{self.label} covers TT J2000 s {self.start:.0f} to {self.end:.0f}; "
                f"asked for {lo:.0f} to {hi:.0f}: give an orbit that spans the horizon"
            )
        return self.table(tq), self.table.derivative(tq)


class OrbitRangeError(OrbitDataError):
    """Times outside a tabulated orbit's span."""


class Cowell:
    """Numerical integration of the equations of motion in GCRS (the accuracy reference).

    Forces: point-mass Earth, J2 and J3 zonal terms about the celestial intermediate pole,
    and Sun and Moon third-body terms from DE421. Integrator: scipy's DOP853 (Dormand-Prince
    8(5,3)) with ``rtol``; the result is tabulated every ``node_step_s``.
    """

    def __init__(
        self,
        epoch_j2000_s: float,
        r0_km: FloatArray,
        v0_km_s: FloatArray,
        j2: float = J2,
        j3: float = J3,
        third_body: bool = True,
        rtol: float = 1e-12,
    ) -> None:
        self.epoch = epoch_j2000_s
        self.r0 = np.asarray(r0_km, dtype=np.float64)
        self.v0 = np.asarray(v0_km_s, dtype=np.float64)
        self.j2, self.j3, self.third_body, self.rtol = j2, j3, third_body, rtol

    @classmethod
    def from_kepler(cls, kep: KeplerJ2, **kwargs: float | bool) -> Cowell:
        """Start from the osculating state of ``kep`` at its epoch."""
        r, v = elements_to_state(
            kep.a_km, kep.e, kep.i_rad, kep.raan_rad, kep.argp_rad, kep.mean_anomaly_rad
        )
        return cls(kep.epoch_j2000_s, r[:, 0], v[:, 0], **kwargs)  # type: ignore[arg-type]

    def propagate(self, start: float, end: float, node_step_s: float = 60.0) -> Tabulated:
        """Tabulate the orbit over ``[start, end]`` (TT s since J2000)."""
        from scipy.integrate import solve_ivp

        lo, hi = min(start, self.epoch), max(end, self.epoch)
        span_utc = _utc_of_j2000(lo)
        horizon = Horizon(span_utc, max(hi - lo, 1.0) + 7200.0)
        offset = horizon.start_j2000_s
        sol_sys = SolarSystem(horizon, node_step_s=3600.0)
        # Pole of the celestial intermediate frame, fixed at the middle of the span: it moves
        # by about 50 arcsec a year, a negligible change of the J2 force direction.
        mid = 0.5 * (lo + hi) - offset
        pole = sol_sys._cmat(np.array([mid]))[2, :, 0]
        sun_at = _scalar_hermite(sol_sys._sun)
        moon_at = _scalar_hermite(sol_sys._moon)

        j2c = 1.5 * self.j2 * GM_EARTH * R_EARTH**2
        j3c = -2.5 * self.j3 * GM_EARTH * R_EARTH**3
        px, py, pz = (float(x) for x in pole)
        third = self.third_body

        def rhs(t: float, y: FloatArray) -> FloatArray:
            x, yy, z = y[0], y[1], y[2]
            r2 = x * x + yy * yy + z * z
            r = math.sqrt(r2)
            r3 = r2 * r
            ax, ay, az = -GM_EARTH * x / r3, -GM_EARTH * yy / r3, -GM_EARTH * z / r3
            # Zonal terms in the frame of the pole: s = sin(latitude).
            s = (x * px + yy * py + z * pz) / r
            r5 = r3 * r2
            f = j2c / r5
            c1 = f * (5 * s * s - 1)
            c2 = -2 * f * s * r
            ax += c1 * x + c2 * px
            ay += c1 * yy + c2 * py
            az += c1 * z + c2 * pz
            if j3c:
                a3 = j3c * (3 * s - 7 * s**3) / (r5 * r)
                b3 = j3c * (3 * s * s - 0.6) / r5
                ax += a3 * x + b3 * px
                ay += a3 * yy + b3 * py
                az += a3 * z + b3 * pz
            if third:
                for b, gm in ((sun_at(t - offset), GM_SUN), (moon_at(t - offset), GM_MOON)):
                    dx, dy, dz = b[0] - x, b[1] - yy, b[2] - z
                    d3 = (dx * dx + dy * dy + dz * dz) ** 1.5
                    b3 = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) ** 1.5
                    ax += gm * (dx / d3 - b[0] / b3)
                    ay += gm * (dy / d3 - b[1] / b3)
                    az += gm * (dz / d3 - b[2] / b3)
            return np.array([y[3], y[4], y[5], ax, ay, az])

        y0 = np.concatenate([self.r0, self.v0])
        nodes_fwd = np.arange(self.epoch, hi + node_step_s, node_step_s)
        nodes_bwd = np.arange(self.epoch, lo - node_step_s, -node_step_s)
        parts = []
        for nodes in (nodes_bwd[::-1], nodes_fwd):
            if nodes.size < 2:
                continue
            t_eval = nodes if nodes[0] == self.epoch else nodes[::-1]
            sol = solve_ivp(
                rhs,
                (t_eval[0], t_eval[-1]),
                y0,
                method="DOP853",
                t_eval=t_eval,
                rtol=self.rtol,
                atol=1e-9,
            )
            if not sol.success:
                raise RuntimeError(f"orbit integration failed: {sol.message}")
            tt, yy_ = sol.t, sol.y
            if tt[0] > tt[-1]:
                tt, yy_ = tt[::-1], yy_[:, ::-1]
            parts.append((tt, yy_))
        if len(parts) == 2:
            t_all = np.concatenate([parts[0][0][:-1], parts[1][0]])
            y_all = np.concatenate([parts[0][1][:, :-1], parts[1][1]], axis=1)
        else:
            t_all, y_all = parts[0]
        return Tabulated(t_all, y_all[:3], y_all[3:], "Cowell orbit")


def _scalar_hermite(table: HermiteTable) -> Callable[[float], tuple[float, float, float]]:
    """Fast scalar evaluation of a uniform (3, K) Hermite table, for ODE right-hand sides."""
    t0 = float(table.t[0])
    h = float(table.t[1] - table.t[0])
    ys = table.y.T.tolist()
    ds = (table.dydt.T * h).tolist()
    last = len(ys) - 2

    def at(t: float) -> tuple[float, float, float]:
        i = min(max(int((t - t0) // h), 0), last)
        s = (t - t0) / h - i
        s2 = s * s
        s3 = s2 * s
        a, b = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
        c, d = -2 * s3 + 3 * s2, s3 - s2
        y0, y1, d0, d1 = ys[i], ys[i + 1], ds[i], ds[i + 1]
        return (
            a * y0[0] + b * d0[0] + c * y1[0] + d * d1[0],
            a * y0[1] + b * d0[1] + c * y1[1] + d * d1[1],
            a * y0[2] + b * d0[2] + c * y1[2] + d * d1[2],
        )

    return at


def _utc_of_j2000(t: float) -> datetime:
    tt = timescale().tt_jd(2451545.0, t / 86400.0)
    dt = tt.utc_datetime()
    return (dt if dt.tzinfo else dt.replace(tzinfo=UTC)) - timedelta(seconds=3600)


def tle_orbit(spec: TleOrbit, start: float, end: float) -> Tabulated:
    """SGP4 via skyfield (TEME to GCRS included), tabulated over ``[start, end]``.

    Nodes are 1/200 of a period apart, which keeps the Hermite error near 1 cm at any altitude.
    """
    from skyfield.api import EarthSatellite

    ts = timescale()
    sat = EarthSatellite(spec.line1, spec.line2, ts=ts)
    node_step_s = 2 * math.pi / sat.model.no_kozai * 60.0 / 200.0  # no_kozai: rad/min
    t = np.arange(start - node_step_s, end + 2 * node_step_s, node_step_s)
    pos = sat.at(ts.tt_jd(2451545.0, t / 86400.0))
    r, v = pos.position.km, pos.velocity.km_per_s
    if not np.all(np.isfinite(r)):
        raise ValueError("the TLE could not be propagated over the horizon (SGP4 error)")
    return Tabulated(t, r, v, "TLE orbit")


def make_orbit(spec: KeplerOrbit | TleOrbit | OemOrbit, horizon: Horizon) -> KeplerJ2 | Tabulated:
    """The orbit model a scenario asks for, covering ``horizon``."""
    start = horizon.start_j2000_s
    end = start + horizon.duration_s
    pad = 3600.0
    if spec.kind == "kepler":
        if spec.propagator == "j2_secular":
            return _mean_elements(KeplerJ2.from_spec(spec))
        return Cowell.from_kepler(KeplerJ2.from_spec(spec)).propagate(start - pad, end + pad)
    if spec.kind == "tle":
        return tle_orbit(spec, start - pad, end + pad)
    return oem_orbit(spec.path)


@lru_cache(maxsize=16)
def _mean_elements(osculating: KeplerJ2) -> KeplerJ2:
    """Fitted mean elements: they depend on the elements alone, not on the horizon, so a
    season fits them once, not once a day (0.1 s each)."""
    return osculating.fit_mean_elements()


def oem_orbit(path: str | Path) -> Tabulated:
    """A CCSDS OEM file's states, all segments joined, as an orbit."""
    return Tabulated(*read_oem(path).states(), "OEM orbit")
