"""Flight plans: photogrammetric strips (paper A) and a figure-eight (paper B).

Each builder returns a :class:`Flight`: the continuous truth trajectory and the
exposure times. Azimuths are clockwise from north (deg in configs, rad here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError
from ..geometry.camera import Camera
from .trajectory import Path2D, Tilt, Trajectory, Wobble, straight, turn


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
    *,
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
    cross_strip: bool = False,
    oblique_deg: float = 0.0,
) -> Flight:
    """Parallel strips flown in alternating directions, joined by U-turns; with ``cross_strip``,
    one more strip across them through the block's middle (strip index ``strip_count``); with
    ``oblique_deg``, one more strip parallel to them whose camera is rolled by that angle toward
    the block, flown so that it looks at the block's middle line (:func:`_oblique_leg`).

    The block is centred on the map origin; the first strip flies along ``azimuth_rad``. The
    cross strip's exposures cover the block's width (its footprints inside the outer strips'
    footprints), at the strips' base; the aircraft reaches it by three quarter turns away from
    the block after the last strip.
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
    cross_s0 = None
    if cross_strip:
        seg_c, lead_c, n_c = _cross_leg(geo, strip_count, span, run_in_m, turn_radius_m, ramp_m)
        cross_s0 = s + sum(x.length_m for x in seg_c[:-1]) + lead_c
        segs += seg_c + straight(run_in_m)
    tilts = ()
    oblique_s0 = None
    if oblique_deg:
        seg_o, _, dir_o = _oblique_leg(geo, strip_count, altitude_m, oblique_deg, run_in_m, turn_radius_m, ramp_m)
        oblique_s0 = s + sum(x.length_m for x in seg_o) + run_in_m
        s_end = oblique_s0 + span + run_in_m
        # the camera looks toward the block (+y, the left flying +x): a positive roll (the right side
        # down) turns the belly, and the nadir camera with it, to the left
        roll = dir_o * np.radians(oblique_deg)
        tilts = (Tilt(oblique_s0 - run_in_m, s_end, roll, run_in_m / 2),)
        segs += seg_o + straight(run_in_m + span + run_in_m)
    # local strip frame: x along the first strip, y to its left; exposures of strip 0 run
    # from x = -span/2 to +span/2, strips stacked to the left, block centred
    heading0 = _rotate(0.0, azimuth_rad)
    c, s_ = np.cos(heading0), np.sin(heading0)
    y0 = -(strip_count - 1) * geo.spacing_m / 2
    start_local = np.array([-span / 2 - run_in_m, y0])
    start = np.array([c * start_local[0] - s_ * start_local[1], s_ * start_local[0] + c * start_local[1]])
    path = Path2D(start, heading0, segs)
    traj = Trajectory(path, altitude_m, speed_mps, wobble, tilts)
    k = np.arange(geo.images_per_strip)
    times, strip_idx = [], []
    for i, s0 in enumerate(strip_s0):
        times.append((s0 + k * geo.base_m) / speed_mps)
        strip_idx.append(np.full(len(k), i))
    if cross_s0 is not None:
        kc = np.arange(n_c)
        times.append((cross_s0 + kc * geo.base_m) / speed_mps)
        strip_idx.append(np.full(n_c, strip_count))
    if oblique_s0 is not None:
        times.append((oblique_s0 + k * geo.base_m) / speed_mps)
        strip_idx.append(np.full(len(k), strip_count))
    return Flight(traj, np.concatenate(times), np.concatenate(strip_idx))


def _oblique_leg(geo: StripGeometry, strip_count: int, altitude_m: float, tilt_deg: float, run_in_m: float,
                 radius_m: float, ramp_m: float):  # fmt: skip
    """The U-turn from the last strip's end onto the oblique strip's line: parallel to the strips,
    ``altitude tan(tilt)`` outside the block's middle line (at y = 0 of the strip frame), on the
    first strip's side, so that the rolled camera's centre line meets the ground on the middle
    line (flat ground at the datum). Returns the turn's segments, the line's offset y (m) and its
    direction (+1: along +x)."""
    quarter = Path2D((0.0, 0.0), 0.0, turn(np.pi / 2, radius_m, ramp_m))
    (_, lat), _, _, _ = (v[0] for v in quarter.evaluate([quarter.length]))
    y_last = (strip_count - 1) * geo.spacing_m / 2
    y_o = -altitude_m * np.tan(np.radians(tilt_deg))
    gap = y_last - y_o - 2 * lat
    if gap < 0:
        raise ScenarioError(
            f"flight.oblique_strip_deg: a U-turn of radius {radius_m} m does not fit the {y_last - y_o:.1f} m to the "
            "oblique strip's line; lower flight.turn_radius_m"
        )
    last_dir = 1.0 if strip_count % 2 == 1 else -1.0  # the last strip flies +x (odd count) or -x
    q = -last_dir * np.pi / 2  # turn toward -y
    return turn(q, radius_m, ramp_m) + straight(gap) + turn(q, radius_m, ramp_m), y_o, -last_dir


def _cross_leg(geo: StripGeometry, strip_count: int, span: float, run_in_m: float, radius_m: float, ramp_m: float):
    """The path from the last strip's end to the cross strip and along it: three quarter turns
    away from the block and back over its middle, then the straight that holds the exposures.
    Returns the segments (the last one the straight, from its start through the last exposure),
    the straight's length before the first exposure and the number of exposures."""
    quarter = Path2D((0.0, 0.0), 0.0, turn(np.pi / 2, radius_m, ramp_m))
    (fwd, lat), _, _, _ = (v[0] for v in quarter.evaluate([quarter.length]))
    sign = 1.0 if strip_count % 2 == 1 else -1.0  # the last strip flies +x (odd count) or -x
    x_end = span / 2 + run_in_m  # |x| where the last strip's run-out ends
    y_last = (strip_count - 1) * geo.spacing_m / 2
    width = (strip_count - 1) * geo.spacing_m + geo.footprint_across_m
    n_c = max(2, int(np.floor((width - geo.footprint_along_m) / geo.base_m + 1e-9)) + 1)
    span_c = (n_c - 1) * geo.base_m
    d2 = x_end - lat  # the straight after the second turn, to reach x = 0
    if d2 < 0:
        raise ScenarioError(
            f"flight.cross_strip: the turns of radius {radius_m} m do not fit the strips' run-out; "
            "lower flight.turn_radius_m or raise flight.run_in_m"
        )
    d1 = max(0.0, span_c / 2 + run_in_m - y_last - fwd)  # the straight after the first turn
    lead = y_last + d1 + fwd - span_c / 2  # the cross strip's straight before its first exposure
    q = sign * np.pi / 2
    segs = turn(q, radius_m, ramp_m) + straight(d1) + turn(q, radius_m, ramp_m) + straight(d2)
    segs += turn(q, radius_m, ramp_m) + straight(lead + span_c)
    return segs, lead, n_c


def figure_eight(
    *,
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
