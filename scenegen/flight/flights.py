"""Flight plans: photogrammetric strips (paper A) and a figure-eight (paper B).

Each builder returns a :class:`Flight`: the continuous truth trajectory and the
exposure times. Azimuths are clockwise from north (deg in configs, rad here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError
from ..geometry.camera import Camera
from .trajectory import Path2D, Trajectory, Wobble, straight, turn


@dataclass(frozen=True)
class Flight:
    trajectory: Trajectory
    exposure_t: np.ndarray  # (m,) s, exposure times
    strip: np.ndarray  # (m,) int, strip index of each exposure (0 for a figure-eight)


@dataclass(frozen=True)
class StripGeometry:
    footprint_along_m: float  # ground footprint along track at the nominal height (m)
    footprint_across_m: float  # across track (m)
    base_m: float  # distance between exposures (m)
    spacing_m: float  # distance between strips (m)
    images_per_strip: int
    forward_overlap: float  # fraction
    sidelap: float  # fraction


def strip_geometry(
    camera: Camera, altitude_m: float, strip_length_m: float, sidelap: float, speed_mps: float, frame_rate_hz: float
) -> StripGeometry:
    """Footprints, base and image count: the long side of the sensor lies along track and
    the footprints of a strip's exposures stay inside its ``strip_length_m``."""
    w_m, h_m = camera.sensor_size_m
    along = w_m * altitude_m / camera.focal_m
    across = h_m * altitude_m / camera.focal_m
    base = speed_mps / frame_rate_hz
    if strip_length_m < along:
        raise ScenarioError(
            f"flight.strip_length_m: expected at least the footprint {along:.1f} m, got {strip_length_m}"
        )
    n = int(np.floor((strip_length_m - along) / base + 1e-9)) + 1
    return StripGeometry(along, across, base, (1 - sidelap) * across, n, 1 - base / along, sidelap)


def _rotate(path_heading_east: float, azimuth_rad: float) -> float:
    return path_heading_east + (np.pi / 2 - azimuth_rad)


def strips(
    camera: Camera,
    altitude_m: float,
    strip_count: int,
    strip_length_m: float,
    sidelap: float,
    speed_mps: float,
    frame_rate_hz: float,
    azimuth_rad: float,
    turn_radius_m: float,
    ramp_m: float,
    run_in_m: float,
    wobble: Wobble,
) -> Flight:
    """Parallel strips flown in alternating directions, joined by U-turns.

    The block is centred on the map origin; the first strip flies along ``azimuth_rad``.
    """
    geo = strip_geometry(camera, altitude_m, strip_length_m, sidelap, speed_mps, frame_rate_hz)
    span = (geo.images_per_strip - 1) * geo.base_m
    # quarter turn: its lateral offset decides whether a U-turn fits the strip spacing
    quarter = Path2D((0.0, 0.0), 0.0, turn(np.pi / 2, turn_radius_m, ramp_m))
    end_xy, _, _, _ = quarter.evaluate([quarter.length])
    lateral = float(end_xy[0, 1])
    gap = geo.spacing_m - 2 * lateral
    if strip_count > 1 and gap < 0:
        raise ScenarioError(
            f"flight.turn_radius_m: {turn_radius_m} m is too large for strips {geo.spacing_m:.1f} m apart "
            f"(a U-turn needs {2 * lateral:.1f} m)"
        )
    segs = []
    strip_s0 = []
    s = 0.0
    for i in range(strip_count):
        lead = run_in_m
        segs += straight(lead)
        s += lead
        strip_s0.append(s)
        segs += straight(span + run_in_m)
        s += span + run_in_m
        if i < strip_count - 1:
            sign = 1.0 if i % 2 == 0 else -1.0
            u = (
                turn(sign * np.pi / 2, turn_radius_m, ramp_m)
                + straight(gap)
                + turn(sign * np.pi / 2, turn_radius_m, ramp_m)
            )
            segs += u
            s += sum(x.length_m for x in u)
    # local strip frame: x along the first strip, y to its left; exposures of strip 0 run
    # from x = -span/2 to +span/2, strips stacked to the left, block centred
    heading0 = _rotate(0.0, azimuth_rad)
    c, s_ = np.cos(heading0), np.sin(heading0)
    y0 = -(strip_count - 1) * geo.spacing_m / 2
    start_local = np.array([-span / 2 - run_in_m, y0])
    start = np.array([c * start_local[0] - s_ * start_local[1], s_ * start_local[0] + c * start_local[1]])
    path = Path2D(start, heading0, segs)
    traj = Trajectory(path, altitude_m, speed_mps, wobble)
    k = np.arange(geo.images_per_strip)
    times, strip_idx = [], []
    for i, s0 in enumerate(strip_s0):
        times.append((s0 + k * geo.base_m) / speed_mps)
        strip_idx.append(np.full(len(k), i))
    return Flight(traj, np.concatenate(times), np.concatenate(strip_idx))


def figure_eight(
    altitude_m: float,
    radius_m: float,
    laps: int,
    speed_mps: float,
    frame_rate_hz: float,
    azimuth_rad: float,
    ramp_m: float,
    wobble: Wobble,
) -> Flight:
    """A figure-eight of two 270-degree loops joined by straights crossing at the origin."""
    d0 = np.pi / 4
    loop = Path2D((0.0, 0.0), d0, turn(1.5 * np.pi, radius_m, ramp_m))
    delta = loop.evaluate([loop.length])[0][0]
    d1 = np.array([np.cos(-d0), np.sin(-d0)])
    u0 = np.array([np.cos(d0), np.sin(d0)])
    cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
    lead = -cross(delta, d1) / cross(u0, d1)
    if lead <= 0:
        raise ScenarioError("flight.ramp_m: too long for the figure-eight radius")
    lap = (
        straight(lead)
        + turn(1.5 * np.pi, radius_m, ramp_m)
        + straight(2 * lead)
        + turn(-1.5 * np.pi, radius_m, ramp_m)
        + straight(lead)
    )
    path = Path2D((0.0, 0.0), _rotate(d0, azimuth_rad), lap * laps)
    traj = Trajectory(path, altitude_m, speed_mps, wobble)
    n = int(np.floor(traj.duration_s * frame_rate_hz + 1e-9)) + 1
    t = np.arange(n) / frame_rate_hz
    return Flight(traj, t, np.zeros(n, dtype=int))
