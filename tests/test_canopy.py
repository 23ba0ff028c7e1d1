"""The crops' canopy (scenegen.world.canopy): the image-space relief against a ray marched through the
height field in the world, the truth of two views against each other, and the heights against
the texture they raise."""

from __future__ import annotations

import numpy as np
import pytest

from scenegen import plan, scenario
from scenegen.geometry.camera import Camera
from scenegen.world import canopy, parcels, terrain, texture

ROW_M, TALL_M = 0.7, 0.8  # rows 0.7 m apart, 0.8 m tall (the module's crops)


class Rows:
    """Row crops on flat ground at z = 0: a canopy ``TALL_M (0.5 + 0.5 cos(2 pi x / ROW_M))``."""

    def heights(self, x, y):
        return (TALL_M * (0.5 + 0.5 * np.cos(2 * np.pi * np.asarray(x) / ROW_M))).astype(np.float32)

    def surface(self, x, y):
        return np.zeros(np.shape(x))


def colour_at(x, y):
    """A smooth pattern painted on the ground (RGB, float)."""
    g = 128 + 90 * np.sin(x / 0.23) * np.cos(y / 0.31)
    return np.stack([g, 255 - g, 0.5 * g + 40], axis=-1)


def view(cam: Camera, C_wc, pos_w):
    """The flat ground's pinhole view (RGB uint8) and z-depth, by ray-plane intersection."""
    v, u = np.mgrid[0 : cam.height_px, 0 : cam.width_px].astype(float)
    ray_c = np.stack([(u - cam.cx_px) / cam.f_px, (v - cam.cy_px) / cam.f_px, np.ones_like(u)], axis=-1)
    ray_w = ray_c @ np.asarray(C_wc).T
    z = -pos_w[2] / ray_w[..., 2]  # ground at z = 0; z-depth, since ray_c's third component is 1
    pts = pos_w + z[..., None] * ray_w
    rgb = np.clip(np.rint(colour_at(pts[..., 0], pts[..., 1])), 0, 255).astype(np.uint8)
    return rgb, z.astype(np.float32), ray_w


def nadir(yaw=0.0):
    """C_wc of a camera looking down: image x east, image y south (turned by ``yaw``)."""
    cz, sz = np.cos(yaw), np.sin(yaw)
    return np.array([[cz, sz, 0.0], [sz, -cz, 0.0], [0.0, 0.0, -1.0]])


CAM = Camera("test", 240, 200, 1e-5, 4e-3, 119.5, 99.5)  # f 400 px; 16 m up: 4 cm pixels, up to 0.39 off nadir


def first_hit(pos_w, ray_w, field, step=2e-4):
    """Where a ray first enters the canopy: marched in the world, in 0.2 mm of height."""
    a = np.arange(TALL_M + 0.05, -step, -step)
    s = (pos_w[2] - a) / -ray_w[2]
    pts = pos_w + s[:, None] * ray_w
    inside = a <= field.heights(pts[:, 0], pts[:, 1])
    return pts[np.argmax(inside)]


def test_relief_finds_the_ray_first_entry_into_the_canopy():
    field, C, pos = Rows(), nadir(0.3), np.array([1.3, -0.4, 16.0])
    rgb, depth, ray_w = view(CAM, C, pos)
    out, new_depth, n = canopy.relief(CAM, C, pos, rgb, depth, field)
    assert n > 0.9 * depth.size  # every pixel is crop ground; all but the rows' troughs rise
    rng = np.random.default_rng(4)
    err_h, err_px = [], []
    for v, u in zip(rng.integers(0, CAM.height_px, 300), rng.integers(0, CAM.width_px, 300), strict=True):
        hit = first_hit(pos, ray_w[v, u], field)
        got = pos + new_depth[v, u] * ray_w[v, u]  # the relief's point on the pixel's ray
        err_h.append(got[2] - hit[2])
        # the colour: that of the ground under the hit, as the view drew it
        want = colour_at(hit[0], hit[1])
        err_px.append(np.abs(out[v, u].astype(float) - want).max())
    err_h = np.abs(err_h)
    # the march looks the heights up at whole pixels (4 cm, where a row's flank rises 18 cm):
    # the crossing is found to a few centimetres of height, not to the texel
    assert np.median(err_h) < 0.02 and np.percentile(err_h, 95) < 0.08
    assert np.median(err_px) < 2.0


def bilinear(img, u, v):
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = (u - u0)[:, None], (v - v0)[:, None]
    im = img.astype(float)
    top = im[v0, u0] * (1 - fu) + im[v0, u0 + 1] * fu
    bottom = im[v0 + 1, u0] * (1 - fu) + im[v0 + 1, u0 + 1] * fu
    return top * (1 - fv) + bottom * fv


def test_the_truth_of_two_views_agrees_on_the_plants():
    field = Rows()
    views = []
    for pos, yaw in ((np.array([0.0, 0.0, 16.0]), 0.0), (np.array([3.1, 1.2, 16.2]), 0.4)):
        C = nadir(yaw)
        rgb, depth, ray_w = view(CAM, C, pos)
        out, new_depth, _ = canopy.relief(CAM, C, pos, rgb, depth, field)
        views.append((C, pos, out, new_depth, depth, ray_w))
    (C1, p1, img1, d1, flat1, ray1), (C2, p2, img2, *_) = views
    v, u = np.mgrid[20 : CAM.height_px - 20 : 3, 20 : CAM.width_px - 20 : 3]

    def mismatch(depth1):
        """The colour view 2 shows where view 1's truth (a 3-D point per pixel) projects (DN)."""
        pts = p1 + depth1[v, u][..., None] * ray1[v, u]
        cam2 = (pts - p2) @ C2  # into view 2's camera frame
        u2 = CAM.f_px * cam2[..., 0] / cam2[..., 2] + CAM.cx_px
        v2 = CAM.f_px * cam2[..., 1] / cam2[..., 2] + CAM.cy_px
        ok = (u2 > 1) & (u2 < CAM.width_px - 2) & (v2 > 1) & (v2 < CAM.height_px - 2)
        diff = np.abs(img1[v, u][ok].astype(float) - bilinear(img2, u2[ok], v2[ok])).max(axis=1)
        return diff, ok.mean()

    raised, inside = mismatch(d1)
    assert inside > 0.6
    # a plant seen in view 1 is where view 2 shows it (a few rays see another plant first)
    assert np.median(raised) < 2.0 and np.mean(raised < 12.0) > 0.9
    # the flat ground's points are not the plants: that truth misses them in view 2
    flat, _ = mismatch(flat1)
    assert np.median(flat) > 3 * np.median(raised)


def test_a_view_without_crops_is_unchanged():
    class Bare(Rows):
        def heights(self, x, y):
            return np.zeros(np.shape(x), dtype=np.float32)

    C, pos = nadir(), np.array([0.0, 0.0, 16.0])
    rgb, depth, _ = view(CAM, C, pos)
    out, new_depth, n = canopy.relief(CAM, C, pos, rgb, depth, Bare())
    assert n == 0 and out is rgb and new_depth is depth


@pytest.fixture(scope="module")
def spec():
    s = scenario.with_overrides("ci-at-clean", {"realism": {"preset": "survey"}})
    return plan.make_plan(s).terrain


def test_the_canopy_stands_on_the_crop_texels_the_texture_paints_as_plants(spec):
    for i, j in ((0, 0), (1, 0), (-1, 1), (2, -1)):
        h = texture.crop_canopy(spec, i, j)
        xs, ys = texture.texel_centres(spec, i, j)
        _, _, cls, edge = parcels.parcel_texels(spec, xs, ys)
        road, _ = parcels.road_distance(spec, *np.meshgrid(xs, ys))
        flat = (cls != terrain.CROP) | (edge < texture.HEDGE_HALF_WIDTH_M) | (road < parcels.ROAD_HALF_WIDTH_M)
        assert (h[flat] == 0).all()  # other land cover, the hedges and the roads lie on the ground
        assert h.max() <= texture.CANOPY_MAX_M
        if (h > 0).sum() < 1000:
            continue
        tex = texture.tile_texture(spec, i, j).astype(float)
        green = tex[..., 1] - tex[..., 0]  # plants green, soil brown
        on = h > 0
        # the tall texels are the green ones: rows stand, the soil between them lies
        assert np.corrcoef(h[on], green[on])[0, 1] > 0.5


def test_the_heights_are_made_once_and_shared_through_the_tile_cache(spec, tmp_path):
    from scenegen.run.tile_cache import TileCache

    key = {"terrain": "test"}
    first = canopy.CanopyField(spec, (), TileCache(tmp_path, key))
    S, t = spec.tile_m, spec.texel_m
    x, y = np.array([0.1, 0.6, 0.99, 1.2]) * S, np.array([0.1, 0.3, 0.5, 0.01]) * S
    got = first.heights(x, y)
    assert first.cache.made == 2 and first.cache.read == 0  # tiles (0, 0) and (1, 0)
    second = canopy.CanopyField(spec, (), TileCache(tmp_path, key))
    assert (second.heights(x, y) == got).all() and second.cache.made == 0 and second.cache.read == 2
    for k in range(len(x)):  # the texel each point falls in, from the tile computed afresh
        i, j = int(np.floor(x[k] / S)), int(np.floor(y[k] / S))
        col, row = int((x[k] - i * S) / t), int((j * S + S - y[k]) / t)
        assert got[k] == texture.crop_canopy(spec, i, j)[row, col]


def test_a_far_reaching_view_looks_its_heights_up_tile_by_tile(spec, monkeypatch):
    """Points over more tiles than a mosaic holds give the same heights as the mosaic."""
    rng = np.random.default_rng(7)
    S = spec.tile_m
    x, y = rng.uniform(-2.5 * S, 3.5 * S, 3000), rng.uniform(-1.5 * S, 2.5 * S, 3000)  # 7 x 5 tiles
    field = canopy.CanopyField(spec)
    mosaic = field.heights(x, y)
    monkeypatch.setattr(canopy, "_MOSAIC_TILES", 4)
    assert (field.heights(x, y) == mosaic).all() and (mosaic > 0).mean() > 0.1


def march_vectorised(xc, above, up, ground_z, hc, H, G, f, cx, cy, w, h, step, steps):
    """The relief march written for all rays at once (numpy), as it was before it was compiled:
    the reference :func:`scenegen.world.canopy._march` must match bit for bit."""
    a_hit = np.zeros(len(above), dtype=np.float32)
    act = np.arange(len(above))
    f_prev = np.full(len(above), -np.inf, dtype=np.float32)
    for k in range(steps, 0, -1):
        a = step * k
        q = (1.0 - a / above[act]) * xc[:, act] - up[:, None] * a
        u, v = f * q[0] / q[2] + cx, f * q[1] / q[2] + cy
        ui, vi = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
        inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        idx = np.where(inside, vi * w + ui, 0)
        fval = np.where(inside, H[idx] - a + (G[idx] - ground_z[act]), -np.inf).astype(np.float32)
        hit = fval >= 0
        fh, fp = fval[hit], f_prev[hit]
        a_hit[act[hit]] = a + step * np.clip(fh / (fh - fp), 0.0, 1.0)
        act, f_prev = act[~hit], fval[~hit]
    fh = hc[act]
    a_hit[act] = step * np.clip(fh / (fh - f_prev), 0.0, 1.0)
    return a_hit


class Patches(Rows):
    """Rows over part of the ground, bare soil (no canopy) over the rest, on ground at ``Z0``: rays
    that meet plants, rays that reach their own ground point's canopy, rays that leave the view,
    and elevations whose rounding the order of the operations shows."""

    Z0 = 101.7

    def heights(self, x, y):
        h = super().heights(x, y)
        return np.where(np.sin(np.asarray(x) / 1.7) * np.cos(np.asarray(y) / 2.3) > -0.2, h, 0).astype(np.float32)

    def surface(self, x, y):
        return np.full(np.shape(x), self.Z0)


def test_the_compiled_relief_gives_the_bits_of_its_vectorised_form():
    """Back-projection, the march and the texel lookups, compiled, against the numpy expressions
    they replace, on an oblique view whose rays take every branch."""
    field = Patches()
    C = nadir(0.3) @ np.array([[1, 0, 0], [0, np.cos(0.35), -np.sin(0.35)], [0, np.sin(0.35), np.cos(0.35)]])
    pos = np.array([1.3, -0.4, 16.0])
    rgb, depth, _ = view(CAM, C, pos)
    depth[::7, ::5] = np.nan  # pixels that see nothing
    R, c = np.asarray(C, dtype=np.float64), pos + [0.0, 0.0, Patches.Z0]  # the same view over ground at Z0
    for dep in (depth, depth.astype(np.float64)):
        flat = np.flatnonzero(np.isfinite(dep))
        vv, uu = np.divmod(flat, CAM.width_px)
        d = dep.ravel()[flat]
        rx = (uu.astype(np.float32) - np.float32(CAM.cx_px)) / np.float32(CAM.f_px)
        ry = (vv.astype(np.float32) - np.float32(CAM.cy_px)) / np.float32(CAM.f_px)
        Rf = R.astype(np.float32)
        want = [np.float32(c[q]) + d * (Rf[q, 0] * rx + Rf[q, 1] * ry + Rf[q, 2]) for q in (0, 1)]
        got = canopy._back_project_xy(dep, np.float32(CAM.f_px), np.float32(CAM.cx_px), np.float32(CAM.cy_px),
                                      Rf, np.float32(c[0]), np.float32(c[1]))  # fmt: skip
        assert np.array_equal(got[0], flat) and np.array_equal(got[1], rx) and np.array_equal(got[2], ry)
        assert got[3].dtype == dep.dtype and np.array_equal(got[3], want[0]) and np.array_equal(got[4], want[1])
    flat, X, hc, xc = canopy._crop_ground(CAM, R, c, depth, field)
    h, w = depth.shape
    H = np.zeros(h * w, dtype=np.float32)
    G = np.full(h * w, canopy._NOT_CROP, dtype=np.float32)
    H[flat], G[flat] = hc, X[:, 2]
    f, cx, cy = np.float32(CAM.f_px), np.float32(CAM.cx_px), np.float32(CAM.cy_px)
    up = (R.T @ np.array([0.0, 0.0, 1.0])).astype(np.float32)
    ground_z = X[:, 2].astype(np.float32)
    above = np.float32(c[2]) - ground_z
    step = np.float32(float(hc.max()) / canopy.STEPS)
    args = (xc, above, up, ground_z, hc, H, G, f, cx, cy, w, h, step, canopy.STEPS)
    want = march_vectorised(*args)
    got = np.zeros(len(flat), dtype=np.float32)
    canopy._march(*args, got)
    assert np.array_equal(got, want)
    # rays stopped by a plant on the way down and rays that reach their own point's canopy
    assert 0.2 < (want >= step).mean() < 0.95 and (want > 0).all()


def test_the_compiled_texel_lookups_give_the_bits_of_the_numpy_indexing(spec):
    """The mosaic and tile-by-tile lookups of CanopyField.heights against the indexing they replace,
    for float32 and float64 points."""
    rng = np.random.default_rng(11)
    S, t, N = spec.tile_m, spec.texel_m, spec.tile_texels
    field = canopy.CanopyField(spec)
    for dtype in (np.float32, np.float64):
        x = rng.uniform(-1.5 * S, 1.5 * S, 4000).astype(dtype)
        y = rng.uniform(-0.5 * S, 1.5 * S, 4000).astype(dtype)
        i0, i1 = int(np.floor(x.min() / S)), int(np.floor(x.max() / S))
        j0, j1 = int(np.floor(y.min() / S)), int(np.floor(y.max() / S))
        mosaic = np.zeros(((j1 - j0 + 1) * N, (i1 - i0 + 1) * N), dtype=np.float32)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                mosaic[(j1 - j) * N : (j1 - j + 1) * N, (i - i0) * N : (i - i0 + 1) * N] = field.tile(i, j)
        col = np.clip(((x - i0 * S) / t).astype(np.int64), 0, mosaic.shape[1] - 1)
        row = np.clip((((j1 + 1) * S - y) / t).astype(np.int64), 0, mosaic.shape[0] - 1)
        assert np.array_equal(field.heights(x, y), mosaic[row, col])
        i, j = np.floor(x / S).astype(np.int64), np.floor(y / S).astype(np.int64)
        col = np.clip(((x - i * S) / t).astype(np.int64), 0, N - 1)
        row = np.clip(((j * S + S - y) / t).astype(np.int64), 0, N - 1)
        want = np.array([field.tile(int(a), int(b))[r, q] for a, b, r, q in zip(i, j, row, col, strict=True)])
        rs, cs, order, starts = canopy._by_tile(x, y, dtype(S), dtype(S), S, t, N, i0, j0, j1 - j0 + 1,
                                                (i1 - i0 + 1) * (j1 - j0 + 1))  # fmt: skip
        assert np.array_equal(rs, row) and np.array_equal(cs, col)
        keys = (i - i0) * (j1 - j0 + 1) + (j - j0)
        assert np.array_equal(order, np.argsort(keys, kind="stable")) and starts[-1] == len(x)
        out, nj = np.zeros(len(x), dtype=np.float32), j1 - j0 + 1
        for cell in np.flatnonzero(np.diff(starts)):
            sel = order[starts[cell] : starts[cell + 1]]
            canopy._gather_rc(field.tile(i0 + int(cell) // nj, j0 + int(cell) % nj), rs, cs, sel, out)
        assert np.array_equal(out, want) and (want > 0).mean() > 0.05
