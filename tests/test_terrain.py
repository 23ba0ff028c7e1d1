"""Terrain: seamless tiles, the triangulated surface, and texture detail at the GSD."""

import cv2
import numpy as np

from scenegen.world import parcels, relief, terrain, texture
from scenegen.world.fbm import fbm_grid, fbm_points, hash_unit

SPEC = terrain.TerrainSpec(seed=5, texel_m=0.04, tile_texels=256, dem_cells=16)


def test_noise_is_position_only():
    xs, ys = np.arange(40) * 0.3, np.arange(30) * 0.3 - 4
    g = fbm_grid(xs, ys, 2.0, 4, 0.5, 9)
    X, Y = np.meshgrid(xs, ys)
    assert np.allclose(fbm_points(X, Y, 2.0, 4, 0.5, 9), g)
    assert np.allclose(fbm_grid(xs[10:], ys[5:], 2.0, 4, 0.5, 9), g[5:, 10:])  # sub-region identical
    assert not np.allclose(hash_unit(np.arange(10), 0, 1), hash_unit(np.arange(10), 0, 2))


def test_neighbouring_tiles_share_their_edge():
    va, _, _ = relief.tile_mesh(SPEC, 0, 0)
    vb, _, _ = relief.tile_mesh(SPEC, 1, 0)
    n = SPEC.dem_cells + 1
    east = va.reshape(n, n, 3)[:, -1]
    west = vb.reshape(n, n, 3)[:, 0]
    assert np.array_equal(east, west)


def test_surface_height_is_the_triangulated_mesh():
    v, f, _ = relief.tile_mesh(SPEC, 2, -1)
    rng = np.random.default_rng(0)
    for t in rng.integers(0, len(f), 50):
        w = rng.dirichlet([1, 1, 1])
        p = w @ v[f[t]]
        assert np.isclose(relief.surface_height(SPEC, p[0], p[1]), p[2], atol=1e-9)
    # triangles are counter-clockwise from above (normals up)
    tri = v[f]
    nz = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    assert (nz > 0).all()


def test_relief_is_tens_of_metres():
    spec = terrain.TerrainSpec(seed=1, texel_m=0.03)
    xs = np.linspace(-500, 500, 201)
    h = relief.height_grid(spec, xs, xs)
    assert 15 < np.ptp(h) < 80


def test_texture_has_features_except_on_water():
    spec = terrain.TerrainSpec(seed=3, texel_m=0.03)
    sift = cv2.SIFT_create()
    counts = {}
    for ij in [(0, 0), (3, 1), (-2, 4), (5, -3), (-6, -6), (8, 2)]:
        tex = texture.tile_texture(spec, *ij)
        S = spec.tile_m
        xs = ij[0] * S + (np.arange(0, spec.tile_texels, 32) + 0.5) * spec.texel_m
        ys = ij[1] * S + S - (np.arange(0, spec.tile_texels, 32) + 0.5) * spec.texel_m
        X, Y = np.meshgrid(xs, ys)
        cls = parcels.landcover_points(spec, X.ravel(), Y.ravel())
        n = len(sift.detect(cv2.cvtColor(tex, cv2.COLOR_RGB2GRAY), None))
        counts[ij] = (n, np.mean(cls == terrain.WATER))
    for ij, (n, water) in counts.items():
        if water < 0.2:
            assert n > 800, f"tile {ij}: only {n} SIFT keypoints on 1024^2 texels"


def test_uniform_texture_would_fail_the_feature_check():
    flat = np.full((1024, 1024), 120, np.uint8)
    assert len(cv2.SIFT_create().detect(flat, None)) == 0


def test_coarse_texture_is_the_same_ground():
    """The orthophoto's coarse tile textures show the same ground as the full textures:
    equal at the 8 x 8 block level (the fine micro-structure differs by design)."""
    from scenegen.scene import SceneModel

    scene = SceneModel(SPEC, None)

    def blocks(a):
        return cv2.resize(a, (8, 8), interpolation=cv2.INTER_AREA).astype(float)

    for ij in ((0, 0), (1, 0), (3, 2), (5, 5)):
        full, coarse = scene.tile_parts(*ij)[1], scene.tile_parts(*ij, texels=64)[1]
        assert coarse.shape == (64, 64, 3) and full.shape == (SPEC.tile_texels, SPEC.tile_texels, 3)
        assert np.abs(blocks(full) - blocks(coarse)).mean() < 8.0, ij
    # the comparison can fail: another tile's ground is far off
    assert np.abs(blocks(scene.tile_parts(5, 5)[1]) - blocks(scene.tile_parts(0, 0, texels=64)[1])).mean() > 30
