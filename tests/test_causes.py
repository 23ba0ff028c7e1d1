"""Outlier causes: moving things and water from the masks, repetitive texture from the image
(the observed and the true place look alike), the rest other."""

import cv2
import numpy as np

from matching import causes
from scenegen.world import masks, terrain, texture


def test_look_alike_places_are_repetitive_and_the_rest_other():
    rng = np.random.default_rng(4)
    g = np.clip(128 + 40 * rng.standard_normal((200, 300)), 0, 255).astype(np.uint8)
    g = cv2.GaussianBlur(g, (0, 0), 1.0)
    # crop rows on the left half: a period of 30 px
    u = np.arange(150)
    g[:, :150] = (128 + 60 * np.cos(2 * np.pi * u / 30.0))[None, :].astype(np.uint8)

    def gray_of(k):
        assert k == 0
        return g

    uv = np.array([[40.0, 100], [200, 100], [40, 100], [60, 100], [100, 60], [250, 150]])
    proj = np.array([[70.0, 100], [240, 100], [43, 100], [np.nan, np.nan], [130, 160], [260, 150]])
    bad = np.array([True, True, True, True, True, False])
    mask = np.array([masks.GROUND] * 4 + [masks.VEHICLE, masks.WATER])
    got = causes.classify(gray_of, np.zeros(6, int), uv, proj, bad, mask, (masks.VEHICLE, masks.WATER),
                          masks.WATER)  # fmt: skip
    # one period along the rows: repetitive; in noise: other; overlapping patches: other (they
    # share pixels); no true position: other; on a car: moving; an inlier on water: inlier
    assert got.tolist() == [causes.REPETITIVE, causes.OTHER, causes.OTHER, causes.OTHER, causes.MOVING,
                            causes.INLIER]  # fmt: skip
    water_bad = causes.classify(gray_of, np.zeros(1, int), uv[5:], proj[5:], np.array([True]),
                                mask[5:], (masks.WATER,), masks.WATER)  # fmt: skip
    assert water_bad.tolist() == [causes.WATER]
    # water that does not move (no [water]) explains nothing
    still = causes.classify(gray_of, np.zeros(1, int), uv[5:], proj[5:], np.array([True]), mask[5:], (),
                            masks.WATER)  # fmt: skip
    assert still.tolist() == [causes.OTHER]
    assert causes.counts(got) == {"moving": 1, "water": 0, "repetitive": 1, "other": 3}


def test_chance_look_alikes_in_our_textures_are_rare():
    """The threshold: two random, non-overlapping places of a meadow-and-crop texture seldom
    correlate at 0.8 (what the module docstring claims)."""
    spec = terrain.TerrainSpec(seed=7, texel_m=0.03, tile_texels=512, class_weights=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0),
                               road_count=0)  # fmt: skip
    g = cv2.cvtColor(texture.tile_texture(spec, 0, 0), cv2.COLOR_RGB2GRAY)
    g = cv2.GaussianBlur(g, (0, 0), 0.8)
    rng = np.random.default_rng(2)
    a = rng.uniform(20, 490, (20000, 2))
    b = a + rng.uniform(26, 200, (20000, 2)) * rng.choice([-1, 1], (20000, 2))
    r = causes.ncc(g, a, b)
    r = r[np.isfinite(r)]
    assert len(r) > 5000
    assert np.mean(r >= causes.REPETITIVE_NCC) < 1e-3
