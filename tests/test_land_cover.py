"""The land cover painted to aerial photographs' statistics (scenegen.world.land_cover): the
scale-free field's spectrum and window contrast measured by an FFT (an independent
construction), the repainted classes at their targets, every other texel untouched, and the
looks and the tile cache's key."""

import dataclasses

import numpy as np
import pytest

from benchmarks.studies.texture_stats import linear_luminance, radial_spectrum, slope
from scenegen import scenario
from scenegen.plan import make_plan
from scenegen.run.tile_cache import TileCache, world_key
from scenegen.world import land_cover, parcels, terrain, texture

T = 0.03  # the paper blocks' texel (m)
N = 1024


def _grid(i, j):
    S = N * T
    return i * S + (np.arange(N) + 0.5) * T, j * S + S - (np.arange(N) + 0.5) * T


def _windows(a, n=64):
    h, w = a.shape
    return a.reshape(h // n, n, w // n, n).transpose(0, 2, 1, 3).reshape(-1, n, n)


def test_the_scale_free_field_has_the_spectrum_of_photographs_and_its_window_std():
    """Equal variance per octave is ``P(f) ~ f^-2``: the radially averaged FFT power of the
    field's windows falls with a slope near 2 from 4 to 32 texels, and the windows' median
    standard deviation is the constant that sets the contrast."""
    w = np.concatenate([_windows(land_cover.scale_free(*_grid(i, 1), T, 1234)) for i in range(3)])
    f, P = radial_spectrum(w)
    assert slope(f, P, 1 / 32, 1 / 4) == pytest.approx(2.0, abs=0.2)
    assert slope(f, P, 1 / 32, 1 / 8) == pytest.approx(2.0, abs=0.2)
    assert np.median(w.std(axis=(1, 2))) == pytest.approx(land_cover.F_WINDOW_STD, rel=0.05)
    # seamless across tiles: the same map points give the same values whatever the grid
    xs, ys = _grid(0, 0)
    whole = land_cover.scale_free(xs, ys, T, 7)
    np.testing.assert_array_equal(land_cover.scale_free(xs[100:300], ys[50:60], T, 7), whole[50:60, 100:300])


@pytest.fixture(scope="module")
def paper_spec():
    return make_plan(scenario.load("paper-a-200m-1x800-clean")).terrain


def _class_windows(spec, i, j, k):
    """Unshaded linear-luminance windows of tile (i, j) wholly in class ``k``, off the roads and
    clear of the hedges along the parcels' edges, in the clean look and with the photographs'
    land cover: ``(clean (m, 64, 64), photo (m, 64, 64))``."""
    flat = lambda p, n: np.ones(len(p), np.float32)  # noqa: E731
    clean = texture.tile_texture(spec, i, j, shading=flat)
    photo = texture.tile_texture(dataclasses.replace(spec, land_cover=True), i, j, shading=flat)
    X, Y = np.meshgrid(*_grid(i, j))
    cls = parcels.landcover_points(spec, X.ravel(), Y.ravel()).reshape(N, N)
    road = parcels.on_road(spec, X.ravel(), Y.ravel()).reshape(N, N)
    hedge = parcels.parcel_texels(spec, *_grid(i, j))[3] < texture.HEDGE_HALF_WIDTH_M
    keep = (_windows(cls) == k).all(axis=(1, 2)) & ~_windows(road | hedge).any(axis=(1, 2))
    return _windows(linear_luminance(clean))[keep], _windows(linear_luminance(photo))[keep]


@pytest.mark.parametrize(("i", "j", "k", "target"), [(1, 3, terrain.MEADOW, land_cover.MEADOW_CONTRAST),
                                                      (-2, 3, terrain.SOIL, land_cover.SOIL_CONTRAST)])  # fmt: skip
def test_the_repainted_classes_have_the_photographs_contrast(paper_spec, i, j, k, target):
    w0, w = _class_windows(paper_spec, i, j, k)
    assert len(w) > 50
    each = w.std(axis=(1, 2)) / w.mean(axis=(1, 2))
    assert np.median(each) == pytest.approx(target, rel=0.1)
    # a window's contrast does not depend on its level (the larger octaves move the level)
    assert abs(np.corrcoef(w.mean(axis=(1, 2)), each)[0, 1]) < 0.3
    assert np.median(w0.std(axis=(1, 2)) / w0.mean(axis=(1, 2))) > 3 * target  # the clean pattern's speckle
    f, P = radial_spectrum(w)
    assert 1.8 < slope(f, P, 1 / 32, 1 / 4) < 2.5
    # the class keeps its albedo colour (within the clean pattern's own spread of means)
    assert w.mean() == pytest.approx(w0.mean(), rel=0.35)


def test_every_texel_of_the_classes_the_photographs_do_not_show_is_the_clean_looks(paper_spec):
    i, j = -2, 2  # crop, meadow and soil
    X, Y = np.meshgrid(*_grid(i, j))
    cls = parcels.landcover_points(paper_spec, X.ravel(), Y.ravel()).reshape(N, N)
    road = parcels.on_road(paper_spec, X.ravel(), Y.ravel()).reshape(N, N)
    tex = texture.tile_texture(dataclasses.replace(paper_spec, land_cover=True), i, j)
    tex0 = texture.tile_texture(paper_spec, i, j)
    other = ~np.isin(cls, [terrain.MEADOW, terrain.SOIL]) & ~road
    assert other.mean() > 0.3
    np.testing.assert_array_equal(tex[other], tex0[other])
    assert (tex[cls == terrain.MEADOW] != tex0[cls == terrain.MEADOW]).any()


def test_survey_and_hard_repaint_the_land_cover_and_clean_does_not():
    for look, on in (("clean", False), ("survey", True), ("hard", True)):
        s = scenario.with_overrides("ci-at-clean", {"realism": {"preset": look}})
        assert s.land_cover.enabled is on
        assert make_plan(s).terrain.land_cover is on
    off = scenario.with_overrides("ci-at-clean", {"realism": {"preset": "survey"}, "land_cover": {"enabled": False}})
    assert not make_plan(off).terrain.land_cover


def test_the_clean_tile_cache_key_is_the_one_before_the_land_cover_and_the_photographs_have_their_own():
    spec = make_plan(scenario.load("ci-at-clean")).terrain
    key = lambda s: TileCache("/x", world_key(s, None, [], False)).dir.name  # noqa: E731
    # the folder of tile cache format 2 (tiles with their name and sha256; format 1's folder, of
    # bare .npy tiles, was 7a0c112a91544a5fa816 at b2603d6): the clean key leaves out land_cover
    assert key(spec) == "44ac7526990654b316a8"
    assert "land_cover" not in world_key(spec, None, [], False)["terrain"]
    assert key(dataclasses.replace(spec, land_cover=True)) != key(spec)


def test_the_roads_asphalt_carries_the_photographs_contrast_and_keeps_its_lines(paper_spec):
    """Texels on a road and off its lines: their linear luminance over the asphalt's is the
    field's ``exp(c F / F_WINDOW_STD)``, so its log has the std of ``F`` scaled by c; the white
    lines are the clean look's."""
    photo = dataclasses.replace(paper_spec, land_cover=True)
    x, y, _ = parcels.roads(paper_spec)[0]  # a point on the first road
    i, j = int(np.floor(x / (N * T))), int(np.floor(y / (N * T)))
    X, Y = np.meshgrid(*_grid(i, j))
    rd, _ = parcels.road_distance(paper_spec, X, Y)
    tex = linear_luminance(texture.tile_texture(photo, i, j, shading=lambda p, n: np.ones(len(p), np.float32)))
    tex0 = texture.tile_texture(paper_spec, i, j)
    lines = (rd > parcels.EDGE_LINE_M[0]) & (rd < parcels.EDGE_LINE_M[1])
    asphalt = (rd < parcels.ROAD_HALF_WIDTH_M) & ~lines & (rd > parcels.CENTRE_LINE_HALF_WIDTH_M)
    assert asphalt.sum() > 50_000 and lines.sum() > 1_000
    salt = terrain.salt(paper_spec, 97) + 13
    F = land_cover.scale_free(*_grid(i, j), T, salt)
    spread = np.log(tex[asphalt]).std() / F[asphalt].std()
    assert spread == pytest.approx(land_cover.ASPHALT_CONTRAST / land_cover.F_WINDOW_STD, rel=0.1)
    np.testing.assert_array_equal(texture.tile_texture(photo, i, j)[lines], tex0[lines])


def test_ties_by_cover_counts_each_class_and_its_true_error(tmp_path):
    """A run folder made by hand: tracks at points of known class, observations with known
    errors and causes; the study counts the ground's observations per class and takes their
    median and p95 (a moving thing's observation is left out)."""
    import json

    from benchmarks.studies.ties_by_cover import by_cover

    s = scenario.load("ci-at-clean")
    spec = make_plan(s).terrain
    X, Y = np.meshgrid(np.arange(-300.0, 300.0, 7.0), np.arange(-300.0, 300.0, 7.0))
    cls = parcels.landcover_points(spec, X.ravel(), Y.ravel())
    road = parcels.on_road(spec, X.ravel(), Y.ravel())
    pick = {k: np.flatnonzero((cls == k) & ~road)[:2] for k in (terrain.CROP, terrain.MEADOW)}
    pts = np.concatenate(list(pick.values()))
    (tmp_path / "matching").mkdir()
    (tmp_path / "scenario.json").write_text(json.dumps(scenario.to_dict(s)))
    rows = [f"{t},{float(X.ravel()[p])!r},{float(Y.ravel()[p])!r},0.0,0,0" for t, p in enumerate(pts)]
    (tmp_path / "matching" / "tracks_truth.csv").write_text("track,X_m,Y_m,Z_m,best_image,moving\n" + "\n".join(rows))
    obs = ["image,track,err_u_px,err_v_px,outlier,cause,outlier_cause"]
    for t in range(len(pts)):  # 60 observations per track, error 0.01 t .. ; one on a moving thing
        obs += [f"{i:06d}.png,{t},{0.01 * (t + 1) * (i + 1)!r},0.0,0,1,0" for i in range(60)]
        obs.append(f"999999.png,{t},50.0,0.0,1,3,3")
    (tmp_path / "matching" / "tiepoints_truth.csv").write_text("\n".join(obs) + "\n")
    got = {name: (n, med, p95) for name, n, med, p95 in by_cover(tmp_path)}
    assert set(got) == {"crop", "meadow"}
    for k, name in ((terrain.CROP, "crop"), (terrain.MEADOW, "meadow")):
        e = np.concatenate([0.01 * (t + 1) * np.arange(1, 61) for t in np.flatnonzero(np.isin(pts, pick[k]))])
        assert got[name] == (120, pytest.approx(np.median(e)), pytest.approx(np.percentile(e, 95)))


def test_a_tile_with_nothing_to_repaint_skips_the_field_and_is_the_clean_tile(paper_spec, monkeypatch):
    """The field is made only for a tile that holds meadow, soil or road; a tile of crops alone
    is the clean look's, byte for byte, and never computes it."""
    calls = []
    field = texture.scale_free
    monkeypatch.setattr(texture, "scale_free", lambda *a: calls.append(a) or field(*a))
    photo_spec = dataclasses.replace(paper_spec, land_cover=True)
    flat = lambda p, n: np.ones(len(p), np.float32)  # noqa: E731
    bare = texture.tile_texture(photo_spec, 0, 1, shading=flat)  # crops only (paper-a-200m-1x800)
    assert calls == []
    assert np.array_equal(bare, texture.tile_texture(paper_spec, 0, 1, shading=flat))
    texture.tile_texture(photo_spec, 2, 1, shading=flat)  # with meadow or soil
    assert len(calls) == 1
