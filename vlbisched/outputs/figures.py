"""The mission-design figures: ground track and optical visibility, the orbit in 3-D with
the ground array, the body-frame configuration, and the solar panel's incidence over a year.

Each ``plot_*`` takes ``ax=`` (a new figure when None) and returns the axes it drew on;
``vlbisched figure NAME SCENARIO`` draws each from the command line (:data:`FIGURES`).
Coastlines come from :mod:`vlbisched.outputs.coastlines`, installed with the package.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import UTC, date, datetime
from typing import TYPE_CHECKING, Any

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt

from vlbisched.core.ephemeris import Horizon, SolarSystem
from vlbisched.core.geometry import Geometry
from vlbisched.core.power import incidence_deg
from vlbisched.outputs.coastlines import coastlines, map_lines

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vlbisched.scenario import Scenario, Spacecraft

__all__ = [
    "FIGURES",
    "REFERENCE_SEASONS",
    "central_angle_deg",
    "ground_track_deg",
    "panel_incidence_year",
    "plot_body_frame",
    "plot_ground_track",
    "plot_orbit_3d",
    "plot_panel_incidence_year",
    "visibility_radius_deg",
]

FloatArray = npt.NDArray[np.float64]

#: The observing seasons of the reference mission (BHEX): M87* January to April, Sgr A*
#: June to September, as (first month, first day, last month, last day).
REFERENCE_SEASONS = {"M87": (1, 1, 4, 30), "SgrA": (6, 1, 9, 30)}


def _new_axes(figsize: tuple[float, float], projection: str | None = None) -> Axes:
    fig = plt.figure(figsize=figsize)
    return fig.add_subplot(projection=projection)


def _sampled(
    scenario: Scenario, craft: Spacecraft, start: datetime, days: float, step_s: float
) -> tuple[Geometry, FloatArray]:
    """The geometry over ``days`` and its epochs every ``step_s``, both ends included."""
    horizon = Horizon(start, days * 86400.0)
    geo = Geometry(scenario, scenario.sources[0], horizon, craft, SolarSystem(horizon))
    return geo, np.arange(0.0, days * 86400.0 + step_s / 2, step_s)


def _legend_below(ax: Axes, y: float) -> None:
    """A light grid and the legend in three columns under the axes, ``y`` below them."""
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, y), ncol=3, fontsize=8, frameon=False)


def _cube(a3: Any, half: float, label: str) -> None:
    """Equal 3-D axes from ``-half`` to ``half``, each labelled ``label`` with its letter."""
    for setter in (a3.set_xlim, a3.set_ylim, a3.set_zlim):
        setter(-half, half)
    a3.set_box_aspect((1, 1, 1))
    for letter, set_label in zip("xyz", (a3.set_xlabel, a3.set_ylabel, a3.set_zlabel), strict=True):
        set_label(label.format(letter))


# --- ground track ----------------------------------------------------------------------------
def visibility_radius_deg(
    orbit_radius_km: npt.ArrayLike, earth_radius_km: float, min_elevation_deg: float
) -> FloatArray:
    """Earth-central angle (deg) between a station and the sub-spacecraft point at which a
    spacecraft ``orbit_radius_km`` from the geocentre stands at ``min_elevation_deg``, on a
    spherical Earth: ``arccos(R cos(el) / r) - el``."""
    el = np.radians(min_elevation_deg)
    ratio = earth_radius_km * np.cos(el) / np.asarray(orbit_radius_km, dtype=np.float64)
    return np.asarray(np.degrees(np.arccos(np.clip(ratio, -1.0, 1.0)) - el))


def central_angle_deg(
    lat1_deg: npt.ArrayLike,
    lon1_deg: npt.ArrayLike,
    lat2_deg: npt.ArrayLike,
    lon2_deg: npt.ArrayLike,
) -> FloatArray:
    """Great-circle angle (deg) between points on a sphere, by the haversine formula."""
    la1, lo1, la2, lo2 = (
        np.radians(np.asarray(x, dtype=np.float64))
        for x in (lat1_deg, lon1_deg, lat2_deg, lon2_deg)
    )
    h = np.sin((la2 - la1) / 2) ** 2 + np.cos(la1) * np.cos(la2) * np.sin((lo2 - lo1) / 2) ** 2
    return np.asarray(np.degrees(2 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))))


def ground_track_deg(geo: Geometry, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Geocentric latitude and longitude (deg) of the sub-spacecraft point at ``t`` (s since
    the horizon start), and the spacecraft's distance from the geocentre (km)."""
    snap = geo.at(t)
    r = snap.rotation.to_itrs(snap.r_sc)
    dist = np.sqrt(np.sum(r * r, axis=0))
    lat = np.degrees(np.arcsin(r[2] / dist))
    lon = np.degrees(np.arctan2(r[1], r[0]))
    return lat, lon, dist


def _coast(ax: Axes) -> None:
    for poly in coastlines("c"):
        lon, lat = map_lines(poly[:, 0], poly[:, 1])
        ax.plot(lon, lat, color="0.45", lw=0.5)


def plot_ground_track(
    scenario: Scenario,
    craft: Spacecraft,
    start: datetime,
    days: float = 1.0,
    step_s: float = 60.0,
    ax: Axes | None = None,
) -> Axes:
    """The sub-spacecraft track over ``days`` on coastlines, with each optical station's
    visibility region: where the spacecraft, seen from the station, stands above the
    station's minimum elevation (at the track's mean distance; spherical Earth)."""
    if ax is None:
        ax = _new_axes((12, 6.4))
    geo, t = _sampled(scenario, craft, start, days, step_s)
    lat, lon, dist = ground_track_deg(geo, t)
    _coast(ax)
    colours = ["tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:cyan", "tab:olive"]
    radius_km = float(np.mean(dist))
    grid_lon, grid_lat = np.meshgrid(np.linspace(-180, 180, 361), np.linspace(-90, 90, 181))
    for k, st in enumerate(scenario.optical_stations):
        rad = float(
            visibility_radius_deg(radius_km, scenario.mission.earth.radius_km, st.min_elevation_deg)
        )
        # The region is every point within ``rad`` (central angle) of the station: drawn as a
        # level set of that angle, which wraps the antimeridian and the poles by itself.
        sep = central_angle_deg(st.latitude_deg, st.longitude_deg, grid_lat, grid_lon)
        colour = colours[k % len(colours)]
        ax.contourf(grid_lon, grid_lat, sep, levels=[0, rad], colors=[colour], alpha=0.12)
        ax.contour(grid_lon, grid_lat, sep, levels=[rad], colors=[colour], linewidths=1.2)
        ax.plot(
            [], [], color=colour, lw=1.2, label=f"{st.name}: above {st.min_elevation_deg:g} deg"
        )
        ax.plot(st.longitude_deg, st.latitude_deg, "s", color=colour, ms=6, mec="k")
    for tel in scenario.array:
        ax.plot(tel.longitude_deg, tel.latitude_deg, "^", color="tab:green", ms=5, mec="k")
    ax.plot([], [], "^", color="tab:green", mec="k", label="radio telescopes")
    x, y = map_lines(lon, lat)
    ax.plot(x, y, color="black", lw=1.4, label=f"{craft.name} ground track")
    ax.plot(lon[0], lat[0], "o", color="black", mec="w", ms=7, label="start")
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_aspect("equal")
    ax.set_xticks(range(-180, 181, 60))
    ax.set_yticks(range(-90, 91, 30))
    ax.set_xlabel("longitude (deg)")
    ax.set_ylabel("geocentric latitude (deg)")
    _legend_below(ax, -0.12)
    ax.set_title(
        f"{scenario.name} {craft.name}: ground track from {start:%Y-%m-%d %H:%M} UTC for "
        f"{days:g} d, optical stations' visibility (orbit radius {radius_km:,.0f} km)",
        fontsize=10,
    )
    return ax


# --- orbit in 3-D ----------------------------------------------------------------------------
def plot_orbit_3d(
    scenario: Scenario,
    craft: Spacecraft,
    start: datetime,
    days: float = 1.0,
    step_s: float = 120.0,
    ax: Axes | None = None,
) -> Axes:
    """The orbit in GCRS (km) over ``days`` around a wireframe Earth, with the radio
    telescopes and optical stations where they are at the start."""
    ax = ax if ax is not None else _new_axes((8, 8), projection="3d")
    a3: Any = ax  # mplot3d's Axes3D
    geo, t = _sampled(scenario, craft, start, days, step_s)
    r = geo.at(t).r_sc
    earth = scenario.mission.earth.radius_km
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 37), np.linspace(0, np.pi, 19))
    a3.plot_wireframe(
        earth * np.cos(u) * np.sin(v),
        earth * np.sin(u) * np.sin(v),
        earth * np.cos(v),
        color="tab:blue",
        lw=0.3,
        alpha=0.5,
    )
    a3.plot(r[0], r[1], r[2], color="tab:red", lw=1.2, label=f"{craft.name} orbit")
    a3.scatter(*r[:, :1], color="tab:red", s=30, edgecolor="k", label="start")
    snap = geo.at(np.array([0.0]))
    for group, marker, colour, label in (
        (scenario.array, "^", "tab:green", "radio telescopes"),
        (scenario.optical_stations, "s", "tab:purple", "optical stations"),
    ):
        pos = np.concatenate([snap.station(s.name)[0] for s in group], axis=1) if group else None
        if pos is not None:
            a3.scatter(pos[0], pos[1], pos[2], marker=marker, color=colour, s=25, label=label)
    _cube(a3, float(np.max(np.abs(r))) * 1.05, "{} GCRS (km)")
    a3.legend(loc="upper left", fontsize=8)
    a3.set_title(
        f"{scenario.name} {craft.name}: orbit from {start:%Y-%m-%d %H:%M} UTC for {days:g} d, "
        "ground array at the start",
        fontsize=10,
    )
    return ax


# --- body frame ------------------------------------------------------------------------------
def _cone(ax: Any, axis: FloatArray, half_deg: float, length: float, colour: Any) -> None:
    """A cone of half-angle ``half_deg`` about ``axis`` (wireframe rim and a few rulings)."""
    a = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    phi = np.linspace(0, 2 * np.pi, 73)
    h = np.radians(min(half_deg, 89.0))
    rim = length * (
        np.cos(h) * a[:, None] + np.sin(h) * (np.cos(phi) * e1[:, None] + np.sin(phi) * e2[:, None])
    )
    ax.plot(rim[0], rim[1], rim[2], color=colour, lw=0.8, alpha=0.8)
    for k in range(0, 72, 12):
        ax.plot([0, rim[0, k]], [0, rim[1, k]], [0, rim[2, k]], color=colour, lw=0.5, alpha=0.5)


def plot_body_frame(craft: Spacecraft, ax: Axes | None = None) -> Axes:
    """The body-frame configuration: the antenna boresight (+Z) and the roll reference axis,
    each star tracker with its Sun cone, the radiator normal and baffle, the optical
    terminal's mount axis and gimbal range, the solar panel normal and its useful incidence
    cone. Arrows are unit vectors; cones are drawn at their half-angles."""
    ax = ax if ax is not None else _new_axes((8, 8), projection="3d")
    a3: Any = ax  # mplot3d's Axes3D
    items: list[tuple[str, tuple[float, float, float], float | None, Any]] = [
        ("antenna boresight +Z", (0.0, 0.0, 1.0), None, "black"),
        ("roll reference", craft.attitude.reference_axis, None, "grey"),
    ]
    colours = iter(plt.get_cmap("tab10")(np.arange(10)))
    st = craft.star_trackers
    sun_cone = st.sun.angle_deg if st.sun is not None else None
    for unit in st.units:
        items.append((f"star tracker {unit.name}", unit.axis, sun_cone, next(colours)))
    if craft.radiator is not None:
        rad = craft.radiator
        items.append(("radiator", rad.normal, rad.baffle_deg, next(colours)))
    if craft.terminal is not None:
        term = craft.terminal
        items.append(("optical terminal", term.axis, term.gimbal_deg, next(colours)))
    panel = craft.solar_panel
    items.append(("solar panel normal", panel.normal, panel.max_incidence_deg, next(colours)))
    for label, vec, cone, colour in items:
        v = np.asarray(vec, dtype=np.float64) / np.linalg.norm(vec)
        what = f"{label} ({v[0]:.2f}, {v[1]:.2f}, {v[2]:.2f})"
        if cone is not None:
            what += f", {cone:g} deg cone"
            _cone(a3, v, cone, 0.8, colour)
        a3.quiver(0, 0, 0, *v, color=colour, lw=2, arrow_length_ratio=0.08, label=what)
    for name, tip in {"+X": (1.2, 0, 0), "+Y": (0, 1.2, 0), "+Z": (0, 0, 1.2)}.items():
        a3.text(*tip, name, fontsize=9)
    _cube(a3, 1.2, "body {}")
    a3.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), fontsize=7, ncol=2, frameon=False)
    a3.set_title(f"{craft.name}: body-frame configuration", fontsize=10)
    return ax


# --- solar panel over a year -----------------------------------------------------------------
def panel_incidence_year(
    scenario: Scenario,
    craft: Spacecraft,
    sources: list[str],
    year: int,
    step_days: float = 1.0,
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Days since 1 January of ``year`` and, per source, the solar panel's incidence (deg)
    while the spacecraft points at it, at the first roll state, at 00:00 UTC each step."""
    start = datetime(year, 1, 1, tzinfo=UTC)
    n_days = (date(year + 1, 1, 1) - date(year, 1, 1)).days
    horizon = Horizon(start, n_days * 86400.0)
    system = SolarSystem(horizon, node_step_s=6 * 3600.0)
    days = np.arange(0.0, n_days, step_days)
    roll = craft.attitude.roll_states_deg[0]
    out = {}
    for name in sources:
        geo = Geometry(scenario, scenario.source(name), horizon, craft, system)
        out[name] = incidence_deg(geo.at(days * 86400.0), roll, craft.solar_panel)
    return days, out


def plot_panel_incidence_year(
    scenario: Scenario,
    craft: Spacecraft,
    sources: list[str],
    year: int,
    seasons: Mapping[str, tuple[date, date]] | None = None,
    ax: Axes | None = None,
) -> Axes:
    """The solar panel's incidence over a year for each source, with its useful limit
    (``max_incidence_deg``) and each source's observing season shaded (``seasons``: source
    to first and last day; default :data:`REFERENCE_SEASONS` of the sources given)."""
    if ax is None:
        ax = _new_axes((12, 4.8))
    if seasons is None:
        seasons = {
            s: (date(year, m0, d0), date(year, m1, d1))
            for s, (m0, d0, m1, d1) in REFERENCE_SEASONS.items()
            if s in sources
        }
    days, incidence = panel_incidence_year(scenario, craft, sources, year)
    colours = plt.get_cmap("tab10")
    jan1 = date(year, 1, 1)
    for k, name in enumerate(sources):
        colour = colours(k % 10)
        ax.plot(days, incidence[name], color=colour, lw=1.5, label=f"{name}: incidence")
        if name in seasons:
            a, b = seasons[name]
            ax.axvspan(
                (a - jan1).days,
                (b - jan1).days + 1,
                color=colour,
                alpha=0.15,
                label=f"{name} season {a:%d %b} to {b:%d %b}",
            )
    limit = craft.solar_panel.max_incidence_deg
    ax.axhline(limit, color="tab:red", ls="--", lw=1, label=f"useful limit {limit:g} deg")
    months = [(date(year, m, 1) - jan1).days for m in range(1, 13)]
    ax.set_xticks(months, [f"{date(year, m, 1):%b}" for m in range(1, 13)])
    ax.set_xlim(0, float(days[-1]) + 1)
    ax.set_ylim(0, 180)
    ax.set_yticks(range(0, 181, 30))
    ax.set_ylabel("Sun from the panel normal (deg)")
    ax.set_xlabel(f"{year} (00:00 UTC each day)")
    _legend_below(ax, -0.16)
    ax.set_title(
        f"{scenario.name} {craft.name}: solar-panel incidence over {year}, pointing at "
        f"{', '.join(sources)} (roll {craft.attitude.roll_states_deg[0]:g} deg)",
        fontsize=10,
    )
    return ax


#: the figures ``vlbisched figure NAME`` draws, and what each shows
FIGURES = {
    "ground-track": "ground track and each optical station's visibility region",
    "orbit-3d": "the orbit in 3-D with the ground array",
    "body-frame": "antenna, star trackers, radiator, terminal and panel axes and cones",
    "panel-incidence": "solar-panel incidence over a year, observing seasons shaded",
}
