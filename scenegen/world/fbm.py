"""Seeded, seamless procedural noise as pure functions of map coordinates.

Every value is a hash of integer lattice coordinates, a salt and the scenario seed, so
a tile computed alone equals the same region computed inside any larger region: tiles
are seamless and independent of the order or the process that computes them.
"""

from __future__ import annotations

import numba
import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_P1 = np.uint64(0x9E3779B97F4A7C15)
_P2 = np.uint64(0xC2B2AE3D27D4EB4F)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)


def hash_u64(ix, iy, salt: int) -> np.ndarray:
    """splitmix64-style hash of integer coordinates ``ix, iy`` (broadcast) and a salt."""
    with np.errstate(over="ignore"):
        x = np.asarray(ix).astype(np.int64).astype(np.uint64) * _P1
        y = np.asarray(iy).astype(np.int64).astype(np.uint64) * _P2
        z = x ^ (y + np.uint64(salt & 0xFFFFFFFFFFFFFFFF) * _P1 + (x >> _S27))
        z = (z ^ (z >> _S30)) * _M1
        z = (z ^ (z >> _S27)) * _M2
        return z ^ (z >> _S31)


def hash_unit(ix, iy, salt: int) -> np.ndarray:
    """Uniform floats in [0, 1) from :func:`hash_u64`."""
    return (hash_u64(ix, iy, salt) >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53)


def _fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def value_noise_grid(xs, ys, cell_m: float, salt: int) -> np.ndarray:
    """Value noise in [-1, 1] on the grid ``ys (rows) x xs (cols)`` (m); shape (len(ys), len(xs)).

    The lattice values are hashed only at the lattice nodes the grid touches, then
    interpolated with a quintic fade, separably.
    """
    gx, gy = np.asarray(xs) / cell_m, np.asarray(ys) / cell_m
    ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    ux, uy = _fade(gx - ix), _fade(gy - iy)
    x0, y0 = ix.min(), iy.min()
    lx = np.arange(x0, ix.max() + 2)
    ly = np.arange(y0, iy.max() + 2)
    lat = hash_unit(lx[None, :], ly[:, None], salt) * 2 - 1
    return _interpolate_grid(lat, ix - x0, iy - y0, ux, uy)


@numba.njit(cache=True, nogil=True)
def _interpolate_grid(lat, cx, cy, ux, uy):
    """Bilinear blend of the lattice values with the faded weights, row by row: the arithmetic of
    ``top = lat[cy][:, cx] (1 - ux) + lat[cy][:, cx + 1] ux`` (and ``bot`` on the next lattice row),
    ``top (1 - uy) + bot uy``, in that order (compiled: the same bits without the gathers)."""
    out = np.empty((len(cy), len(cx)))
    for r in range(len(cy)):
        a = cy[r]
        vy = uy[r]
        wy = 1 - vy
        for c in range(len(cx)):
            i = cx[c]
            vx = ux[c]
            wx = 1 - vx
            top = lat[a, i] * wx + lat[a, i + 1] * vx
            bot = lat[a + 1, i] * wx + lat[a + 1, i + 1] * vx
            out[r, c] = top * wy + bot * vy
    return out


def value_noise_points(x, y, cell_m: float, salt: int) -> np.ndarray:
    """Value noise in [-1, 1] at scattered points (m); same field as :func:`value_noise_grid`."""
    gx, gy = np.asarray(x, dtype=float) / cell_m, np.asarray(y, dtype=float) / cell_m
    ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    ux, uy = _fade(gx - ix), _fade(gy - iy)
    v = [hash_unit(ix + a, iy + b, salt) * 2 - 1 for b in (0, 1) for a in (0, 1)]
    top = v[0] * (1 - ux) + v[1] * ux
    bot = v[2] * (1 - ux) + v[3] * ux
    return top * (1 - uy) + bot * uy


def _fbm(noise, cell_m: float, octaves: int, gain: float, salt: int) -> np.ndarray:
    total, norm, amp, cell = 0.0, 0.0, 1.0, cell_m
    for o in range(octaves):
        total = total + amp * noise(cell, salt * 131 + o)
        norm += amp
        amp *= gain
        cell /= 2
    return total / norm


def fbm_grid(xs, ys, cell_m: float, octaves: int, gain: float, salt: int) -> np.ndarray:
    """Fractal sum of value noise on a grid, normalised to [-1, 1]."""
    return _fbm(lambda c, s: value_noise_grid(xs, ys, c, s), cell_m, octaves, gain, salt)


def fbm_points(x, y, cell_m: float, octaves: int, gain: float, salt: int) -> np.ndarray:
    """The same field as :func:`fbm_grid` at scattered points."""
    return _fbm(lambda c, s: value_noise_points(x, y, c, s), cell_m, octaves, gain, salt)
