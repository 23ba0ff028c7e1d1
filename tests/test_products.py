"""The truth products (scenegen.products) and their scorers (benchmarks.products), each against an
independent construction: the products against the rendered frames' depth and colour through the
perspective cameras (not the orthographic pass), the grid's similarity against pyproj and the
ellipsoid, the scorers against analytic surfaces with known errors; and their bad inputs."""

import shutil

import cv2
import numpy as np
import pytest

from benchmarks.products.dsm import score_dsm
from benchmarks.products.ortho import score_ortho, tile_shift
from benchmarks.products.points import score_points
from benchmarks.survey import anchor_of
from scenegen.errors import DatasetError
from scenegen.geometry.axes import C_wc_from_opk
from scenegen.geometry.camera import points_w, project_c
from scenegen.geometry.earth import Anchor
from scenegen.products import classes
from scenegen.products.geotiff import CogWriter
from scenegen.products.grid import ProductGrid, projected_from_w, w_from_projected, window_frame
from scenegen.products.las import LasWriter
from scenegen.products.truth import NODATA, Products, read_products, write_truth
from scenegen.survey.projection import map_crs


@pytest.fixture(scope="module")
def truth(tiny_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("truth") / "ds"
    shutil.copytree(tiny_dataset.root, root)
    write_truth(root, 0.05, workers=2)
    return root, read_products(root)


def _bilinear(Z, g: ProductGrid, e, n):
    fx, fy = (e - g.west_m) / g.gsd_m - 0.5, (g.north_m - n) / g.gsd_m - 0.5
    c0, r0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
    ok = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < g.width) & (r0 + 1 < g.height)
    c0, r0, ax, ay = c0[ok], r0[ok], (fx - c0)[ok], (fy - r0)[ok]
    q = np.array([Z[r0, c0], Z[r0, c0 + 1], Z[r0 + 1, c0], Z[r0 + 1, c0 + 1]])
    b = (1 - ay) * ((1 - ax) * q[0] + ax * q[1]) + ay * ((1 - ax) * q[2] + ax * q[3])
    return ok, b, q


def test_window_frame_matches_the_projection_exactly():
    """A 2048-cell window 700 m from the anchor: the orthographic camera's cell centres, taken
    through pyproj and the ellipsoid, land on the grid's cell centres to < 1 mm."""
    anchor = Anchor(np.radians(35.9), np.radians(127.1), 80.0)
    crs = map_crs(35.9, 127.1)
    e0, n0, _ = projected_from_w(anchor, crs, np.array([[600.0, 350.0, 0.0]]))
    g = ProductGrid(crs.epsg, float(np.floor(e0[0])), float(np.floor(n0[0])), 0.05, 2048, 2048)
    wf = window_frame(anchor, crs, g, 0, 0, 2048, 2048, anchor.h)
    assert wf.skew < 1e-6
    pts = wf.plane_points()[::64, ::64]
    e, n, _ = projected_from_w(anchor, crs, pts)
    ec, nc = g.centres(0, 0, 2048, 2048)
    off = np.hypot(e - ec[::64][None, :], n - nc[::64][:, None])
    assert off.max() < 1e-3
    assert abs(wf.pixel_m / 0.05 - 1.0) < 1e-3  # UTM's scale near its central meridian's zone edge


def test_truth_dsm_agrees_with_the_frames_depth(truth, tiny_dataset):
    root, pr = truth
    import rasterio

    d = tiny_dataset
    anchor, crs, und = anchor_of(d)
    cam = d.camera()
    _, _, eo, _ = d.eo("eo/true.csv")
    Z = rasterio.open(pr.path("dsm.tif")).read(1).astype(np.float64)
    diffs = []
    for k in range(d.frames):
        z = d.depth(k)
        vs, us = np.mgrid[0 : z.shape[0] : 3, 0 : z.shape[1] : 3]
        zz = z[vs, us].ravel()
        ok = np.isfinite(zz)
        P = points_w(cam, C_wc_from_opk(eo[k, 3:]), eo[k, :3], np.column_stack([us.ravel(), vs.ravel()])[ok], zz[ok])
        e, n, h = projected_from_w(anchor, crs, P)
        inb, b, q = _bilinear(Z, pr.grid, e, n)
        valid = (q != NODATA).all(axis=0) & (np.ptp(q, axis=0) < 0.05)
        diffs.append(((h - und)[inb] - b)[valid])
    dh = np.concatenate(diffs)
    assert len(dh) > 10_000
    assert np.median(np.abs(dh)) <= 0.01  # the target; measured about 0.03 mm
    assert np.percentile(np.abs(dh), 95) <= 0.01


def test_truth_orthophoto_has_no_shift_against_the_frames(truth, tiny_dataset):
    """Each cell's DSM point projected into a frame and the frame's colour taken there: the
    orthophoto made so from a perspective frame matches the true orthophoto within 0.1 cell."""
    root, pr = truth
    import rasterio

    d = tiny_dataset
    anchor, crs, und = anchor_of(d)
    cam = d.camera()
    _, _, eo, _ = d.eo("eo/true.csv")
    g = pr.grid
    Z = rasterio.open(pr.path("dsm.tif")).read(1).astype(np.float64)
    ortho = rasterio.open(pr.path("ortho.tif")).read()
    k = d.frames // 2
    img = d.image(k)
    r0, c0 = (np.array(Z.shape) - 256) // 2
    win = Z[r0 : r0 + 256, c0 : c0 + 256]
    assert (win != NODATA).all()
    e, n = g.centres(r0, c0, 256, 256)
    E, N = np.meshgrid(e, n)
    P = w_from_projected(anchor, crs, E.ravel(), N.ravel(), win.ravel() + und)
    uv = project_c(cam, (P - eo[k, :3]) @ C_wc_from_opk(eo[k, 3:]))
    mx, my = uv[:, 0].reshape(256, 256).astype(np.float32), uv[:, 1].reshape(256, 256).astype(np.float32)
    from_frame = cv2.remap(img, mx, my, cv2.INTER_LINEAR).astype(np.float32).mean(axis=2)
    true = np.moveaxis(ortho[:3, r0 : r0 + 256, c0 : c0 + 256], 0, 2).astype(np.float32).mean(axis=2)
    dx, dy, resp = tile_shift(true, from_frame)
    assert resp > 0.3
    assert np.hypot(dx, dy) <= 0.1


def test_truth_products_are_valid_files(truth):
    root, pr = truth
    import laspy
    import rasterio

    for name in ("dsm.tif", "dtm.tif", "ortho.tif", "classes.tif", "land_cover.tif"):
        with rasterio.open(pr.path(name)) as s:
            assert s.crs.to_epsg() == pr.grid.epsg
            assert s.tags(ns="IMAGE_STRUCTURE").get("LAYOUT") == "COG"
            assert s.overviews(1)
            assert (s.width, s.height) == (pr.grid.width, pr.grid.height)
    las = laspy.read(pr.path("cloud.las"))
    assert str(las.header.version) == "1.4" and las.header.point_format.id == 7
    assert las.header.parse_crs().to_epsg() == pr.grid.epsg
    assert len(las.points) == pr.points
    dsm = rasterio.open(pr.path("dsm.tif")).read(1)
    dtm = rasterio.open(pr.path("dtm.tif")).read(1)
    cl = rasterio.open(pr.path("classes.tif")).read(1)
    assert ((dsm == NODATA) == (cl == classes.NEVER_CLASSIFIED)).all()
    ground = cl == classes.GROUND
    assert ground.sum() > 1000
    assert np.abs(dsm[ground] - dtm[ground]).max() < 1e-3  # bare ground: the DSM is the DTM
    mk = cl == classes.MARKER
    assert mk.any() and (dsm[mk] - dtm[mk]).min() > 0.005  # the markers' plates stand on it


def test_truth_scores_itself_perfectly_and_a_subsample_by_its_share(truth, tmp_path):
    root, pr = truth
    s = score_dsm(pr, pr.path("dsm.tif"))
    assert s.overall.completeness == 1.0 and abs(s.overall.errors.rmse_m) < 1e-9
    o = score_ortho(pr, pr.path("ortho.tif"))
    assert o.tiles_measured >= 1 and o.ce90_m < 1e-6
    p = score_points(pr, pr.path("cloud.las"))
    assert all(t.accuracy == 1.0 and t.completeness == 1.0 for t in p.tolerances)
    import laspy

    las = laspy.read(pr.path("cloud.las"))
    rng = np.random.default_rng(7)
    keep = rng.random(len(las.points)) < 0.3
    sub = laspy.LasData(las.header)
    sub.points = las.points[keep]
    sub.write(tmp_path / "sub.las")
    q = score_points(pr, tmp_path / "sub.las")
    t2 = q.at("2 cm")  # finer than the cloud's 10 cm spacing: only the subsample's own points count
    assert t2.accuracy == 1.0
    assert t2.completeness == pytest.approx(keep.mean(), abs=1e-9)


def test_changed_products_are_refused(truth, tmp_path):
    root, pr = truth
    copy = tmp_path / "ds"
    shutil.copytree(root, copy)
    p = copy / "truth/products/classes.tif"
    p.write_bytes(p.read_bytes() + b"\0")
    with pytest.raises(DatasetError, match="changed since it was made"):
        read_products(copy)
    (copy / "truth/products/products.json").unlink()
    with pytest.raises(DatasetError, match="no truth products"):
        read_products(copy)


# ----------------------------------------------------------------------------- analytic surfaces

EPSG = 32652
W0, N0 = 330000.0, 4160000.0


def _analytic(tmp_path, rng):
    """A synthetic truth: a sloping plane with two boxes (buildings), 400 x 300 cells of 5 cm."""
    g = ProductGrid(EPSG, W0, N0, 0.05, 400, 300)
    e, n = g.centres(0, 0, 300, 400)
    E, N = np.meshgrid(e - W0, n - N0)
    dsm = 50.0 + 0.02 * E - 0.01 * N
    cl = np.full(dsm.shape, classes.GROUND, np.uint8)
    for r, c in ((50, 60), (180, 250)):
        dsm[r : r + 60, c : c + 80] += 6.0
        cl[r : r + 60, c : c + 80] = classes.BUILDING
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (300, 400)).astype(np.float32), (0, 0), 2.0)
    rgb = np.clip((texture - texture.mean()) * 4 + 128, 0, 255).astype(np.uint8)
    folder = tmp_path / "truth"
    wr = [("dsm.tif", "float32", 1, NODATA, dsm.astype(np.float32)), ("classes.tif", "uint8", 1, 0, cl),
          ("land_cover.tif", "uint8", 1, 255, np.full(dsm.shape, 2, np.uint8)),
          ("ortho.tif", "uint8", 4, None, np.stack([rgb, rgb, rgb, np.full_like(rgb, 255)]))]  # fmt: skip
    for name, dt, cnt, nd, a in wr:
        w = CogWriter(folder / name, g, dt, cnt, nd, {}, alpha=cnt == 4)
        w.write(0, 0, a)
        w.close()
    R, C = np.mgrid[0:300:2, 0:400:2]
    xyz = np.column_stack([g.west_m + (C.ravel() + 0.5) * 0.05, g.north_m - (R.ravel() + 0.5) * 0.05,
                           dsm[R, C].ravel()])  # fmt: skip
    lw = LasWriter(folder / "cloud.las", EPSG, (W0, N0 - 20, 0.0), "test")
    lw.write(xyz, np.zeros((len(xyz), 3), np.uint8), cl[R, C].ravel())
    lw.close()
    pr = Products(folder, g, f"EPSG:{EPSG}", "test", 0.0, 0.1, 0.05, g.width * g.height, len(xyz))
    return pr, dsm, rgb, xyz


def _raster(path, a, transform, crs="EPSG:32652", nodata=NODATA, units=None):
    import rasterio

    a = a if a.ndim == 3 else a[None]
    with rasterio.open(path, "w", driver="GTiff", width=a.shape[2], height=a.shape[1], count=a.shape[0],
                       dtype=a.dtype, crs=crs, transform=transform, nodata=nodata) as s:  # fmt: skip
        s.write(a)
        if units:
            s.units = (units,) * a.shape[0]
    return path


def test_dsm_scorer_returns_a_known_shift_tilt_and_holes(tmp_path, rng):
    pr, dsm, _, _ = _analytic(tmp_path, rng)
    g = pr.grid
    e, n = g.centres(0, 0, 300, 400)
    tilt = 0.001 * (e - e.mean())[None, :] + 0.0 * n[:, None]
    pipe = dsm + 0.10 + tilt
    holes = rng.random(dsm.shape) < 0.1
    pipe[holes] = NODATA
    s = score_dsm(pr, _raster(tmp_path / "p.tif", pipe.astype(np.float32), g.transform))
    err = (0.10 + tilt)[~holes]
    assert s.overall.completeness == pytest.approx(1 - holes.mean(), abs=1e-12)
    assert s.overall.errors.mean_m == pytest.approx(err.mean(), abs=1e-6)
    assert s.overall.errors.rmse_m == pytest.approx(np.sqrt(np.mean(err**2)), abs=1e-6)
    assert s.overall.errors.std_m == pytest.approx(err.std(), abs=1e-6)
    assert s.overall.errors.le90_m == pytest.approx(np.quantile(np.abs(err), 0.9), abs=2e-4)
    assert s.overall.errors.nmad_m == pytest.approx(1.4826 * np.median(np.abs(err - np.median(err))), abs=2e-4)
    b = next(x for x in s.by_class if x.name == "building")
    assert b.cells == 2 * 60 * 80


def test_dsm_scorer_warps_another_crs_cell_size_and_feet(tmp_path, rng):
    """The same plane as a coarser raster in the neighbouring UTM zone, and in feet."""
    from rasterio.transform import from_origin
    from rasterio.warp import transform as warp_xy

    pr, dsm, _, _ = _analytic(tmp_path, rng)
    x, y = warp_xy("EPSG:32652", "EPSG:32653", [W0 - 5, W0 + 25], [N0 + 5, N0 - 20])
    t = from_origin(min(x), max(y), 0.1, 0.1)
    cols, rows = int((max(x) - min(x)) / 0.1), int((max(y) - min(y)) / 0.1)
    X, Y = np.meshgrid(min(x) + (np.arange(cols) + 0.5) * 0.1, max(y) - (np.arange(rows) + 0.5) * 0.1)
    e, n = warp_xy("EPSG:32653", "EPSG:32652", X.ravel(), Y.ravel())
    plane = (50.0 + 0.02 * (np.array(e) - W0) - 0.01 * (np.array(n) - N0)).reshape(rows, cols) + 0.25
    s = score_dsm(pr, _raster(tmp_path / "z53.tif", plane.astype(np.float64), t, crs="EPSG:32653"))
    ground = next(x for x in s.by_class if x.name == "ground")
    assert ground.completeness == 1.0
    assert ground.errors.median_m == pytest.approx(0.25, abs=1e-3)
    ft = _raster(tmp_path / "ft.tif", (plane / 0.3048).astype(np.float64), t, crs="EPSG:32653", units="ft")
    assert score_dsm(pr, ft).by_class[0].errors.median_m == pytest.approx(0.25, abs=1e-3)


def test_ortho_scorer_returns_a_known_shift(tmp_path, rng):
    pr, _, rgb, _ = _analytic(tmp_path, rng)
    M = np.float32([[1, 0, 3.3], [0, 1, 1.7]])  # content moved 3.3 cells east, 1.7 south
    moved = cv2.warpAffine(rgb, M, (400, 300), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    s = score_ortho(pr, _raster(tmp_path / "o.tif", np.stack([moved] * 3), pr.grid.transform, nodata=None))
    assert s.tiles_measured >= 1
    assert s.mean_shift_m[0] == pytest.approx(3.3 * 0.05, abs=0.1 * 0.05)
    assert s.mean_shift_m[1] == pytest.approx(-1.7 * 0.05, abs=0.1 * 0.05)
    assert s.ce90_m == pytest.approx(np.hypot(3.3, 1.7) * 0.05, abs=0.1 * 0.05)


def test_point_scorer_returns_the_normal_law_on_a_noisy_cloud(tmp_path, rng):
    """The truth cloud moved by N(0, 3 cm) vertically: its accuracy at 5 cm is P(|z| < 5/3 sigma)."""
    import laspy
    from scipy.special import erf

    pr, _, _, xyz = _analytic(tmp_path, rng)
    noisy = xyz + np.column_stack([np.zeros((len(xyz), 2)), rng.normal(0, 0.03, len(xyz))])
    lw = LasWriter(tmp_path / "noisy.las", EPSG, (W0, N0 - 20, 0.0), "test")
    lw.write(noisy, np.zeros((len(xyz), 3), np.uint8), np.full(len(xyz), 2, np.uint8))
    lw.close()
    s = score_points(pr, tmp_path / "noisy.las")
    t = s.at("5 cm")
    # the plane's own slope (2 %) makes the distance 1/1.0002 of the vertical offset; edges of the boxes aside
    assert t.accuracy == pytest.approx(erf(0.05 / 0.03 / np.sqrt(2)), abs=0.02)
    assert laspy.read(tmp_path / "noisy.las").header.point_count == len(xyz)


def test_bad_product_inputs_are_refused_in_one_line(tmp_path, rng):
    import laspy
    from rasterio.transform import from_origin

    pr, dsm, _, xyz = _analytic(tmp_path, rng)
    g = pr.grid
    a = dsm.astype(np.float32)
    cases = {
        "has no CRS": _raster(tmp_path / "nocrs.tif", a, g.transform, crs=None),
        "does not overlap the block": _raster(tmp_path / "far.tif", a, from_origin(W0 + 5000, N0, 0.05, 0.05)),
        "no valid height": _raster(tmp_path / "nodata.tif", np.full_like(a, NODATA), g.transform),
        "not a raster": tmp_path / "junk.tif",
    }
    (tmp_path / "junk.tif").write_bytes(b"II*\0garbage")
    for why, path in cases.items():
        with pytest.raises(DatasetError, match=why) as e:
            score_dsm(pr, path)
        assert "\n" not in str(e.value) and str(path) in str(e.value)
    hdr = laspy.LasHeader(point_format=7, version="1.4")
    hdr.scales = np.array([0.1, 0.1, 0.1])
    hdr.offsets = np.array([W0, N0, 0.0])
    las = laspy.LasData(hdr)
    las.x, las.y, las.z = xyz[:100, 0], xyz[:100, 1], xyz[:100, 2]
    las.write(tmp_path / "coarse.las")
    with pytest.raises(DatasetError, match="lose the centimetres"):
        score_points(pr, tmp_path / "coarse.las")
    ply = tmp_path / "nan.ply"
    v = xyz[:10].copy()
    v[3, 2] = np.nan
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 10\nproperty double x\nproperty double y\n"
                   "property double z\nend_header\n" + "".join(f"{p[0]} {p[1]} {p[2]}\n" for p in v))  # fmt: skip
    with pytest.raises(DatasetError, match="point 3 has a non-finite coordinate"):
        score_points(pr, ply, crs="EPSG:32652")
    good = tmp_path / "good.ply"
    good.write_text(ply.read_text().replace("nan", "50.0"))
    with pytest.raises(DatasetError, match="has no CRS"):
        score_points(pr, good)
    assert score_points(pr, good, crs="EPSG:32652").points_scored == 10


def test_truth_and_score_commands(truth, tmp_path, capsys):
    from benchmarks.cli import main

    root, pr = truth
    assert main(["truth", str(root)]) == 0
    assert "up to date, kept" in capsys.readouterr().out
    out = tmp_path / "scores"
    assert main(["score", str(root), "--dsm", str(pr.path("dsm.tif")), "--points", str(pr.path("cloud.las")),
                 "--out", str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "DSM over 100.0 %" in text and "accuracy 100.0 %" in text
    for name in ("report.md", "report.json", "dsm_error.png", "product_score.json"):
        assert (out / name).is_file()
    assert main(["score", str(root), "--dsm", str(pr.path("dsm.tif")), "--out", str(root / "x")]) == 1
    assert "inside the dataset" in capsys.readouterr().err
    assert main(["score", str(root), "--dsm", str(pr.path("dsm.tif")), "--colmap", "m"]) == 1
    assert main(["truth", str(root), "--gsd", "0.05", "--cloud-spacing", "0.07"]) == 1
    assert "whole multiple" in capsys.readouterr().err


def test_gates_on_a_product_score(truth, tmp_path, capsys):
    """A scenario's [gates] on products.* metrics check a product score; the score is refused when
    a file it scored has changed since; a run's gates leave the product metrics out."""
    from benchmarks.cli import main

    root, pr = truth
    mine = tmp_path / "dsm.tif"
    shutil.copy(pr.path("dsm.tif"), mine)
    out = tmp_path / "scores"
    assert main(["score", str(root), "--dsm", str(mine), "--out", str(out)]) == 0
    scn = tmp_path / "g.toml"
    scn.write_text('extends = "ci-at-clean"\nname = "g"\n[gates]\n'
                   '"products.dsm_rmse_m" = { min = 0.0, max = 0.001, unit = "m" }\n'
                   '"products.dsm_completeness" = { min = 0.999, max = 1.0, unit = "1" }\n'
                   '"at.a.after.X.rmse" = { min = 0.0, max = 0.3, unit = "m", stat = "mean" }\n')  # fmt: skip
    capsys.readouterr()
    assert main(["gate", str(out), "--scenario", str(scn)]) == 0
    text = capsys.readouterr().out
    assert "gates: 2 of 2 inside their bands" in text and "at.a.after" not in text
    mine.write_bytes(mine.read_bytes() + b"\0")
    assert main(["gate", str(out), "--scenario", str(scn)]) == 1
    assert "has changed since" in capsys.readouterr().err
