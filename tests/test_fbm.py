"""Value noise: the compiled grid interpolation against numpy's gathers (the same arithmetic,
so the same bits) and against the scattered-point evaluation (another code path)."""

import numpy as np

from scenegen.world import fbm as noise


def _numpy_grid(xs, ys, cell_m, salt):
    gx, gy = np.asarray(xs) / cell_m, np.asarray(ys) / cell_m
    ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    ux, uy = noise._fade(gx - ix), noise._fade(gy - iy)
    x0, y0 = ix.min(), iy.min()
    lat = noise.hash_unit(np.arange(x0, ix.max() + 2)[None, :], np.arange(y0, iy.max() + 2)[:, None], salt) * 2 - 1
    cx, cy = ix - x0, iy - y0
    top = lat[cy][:, cx] * (1 - ux) + lat[cy][:, cx + 1] * ux
    bot = lat[cy + 1][:, cx] * (1 - ux) + lat[cy + 1][:, cx + 1] * ux
    return top * (1 - uy)[:, None] + bot * uy[:, None]


def test_the_compiled_grid_is_bit_identical_to_numpy_and_equals_the_point_evaluation():
    xs = 30.72 + (np.arange(300) + 0.5) * 0.03
    ys = 61.44 - (np.arange(200) + 0.5) * 0.03
    for cell in (45.0, 9.0, 1.2, 0.12, 0.09):
        got = noise.value_noise_grid(xs, ys, cell, 77)
        assert got.shape == (200, 300)
        assert np.array_equal(got, _numpy_grid(xs, ys, cell, 77)), cell
        X, Y = np.meshgrid(xs, ys)
        assert np.allclose(noise.value_noise_points(X, Y, cell, 77), got, rtol=0, atol=1e-12), cell
    assert noise.value_noise_grid(xs, ys, 1.2, 77).std() > 0.2  # not a constant field
