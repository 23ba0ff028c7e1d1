"""The survey programs' side files (scenegen.survey.odm, metashape, pix4d; benchmarks.peers.
survey_export) and the checkpoint scores (benchmarks.checkpoints): each camera file checked by
projecting with the program's own documented equations against OpenCV's projection, ODM's camera
id computed as ODM computes it from exifread's values, the files read back by their readers, and
checkpoints scored with true and with shifted cameras."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.checkpoints import _class_cm, score_file, triangulate
from benchmarks.peers.export import export
from benchmarks.peers.opk import write_opk
from benchmarks.peers.survey_export import odm_camera_id
from benchmarks.survey import read_control
from scenegen.errors import DatasetError
from scenegen.geometry.camera import Camera
from scenegen.geometry.rotations import rotvec_exp
from scenegen.io.dataset import Dataset
from scenegen.survey import metashape, odm, pix4d
from scenegen.survey.reference import ImageReference

CAM = Camera("t", 640, 480, 5e-6, 0.008, 321.3, 236.9, k1=-0.08, k2=0.02, p1=4e-4, p2=-7e-4)


def _opencv(cam, X):
    import cv2

    px, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    return px.reshape(-1, 2)


def _points(rng, n=200):
    return np.column_stack([rng.uniform(-0.35, 0.35, (n, 2)), np.ones(n)])


def test_metashape_calibration_projects_as_opencv(tmp_path, rng):
    """Metashape's frame model (manual, appendix "Camera models"), written out here on its own."""
    p = tmp_path / "c.xml"
    p.write_text(metashape.calibration_xml(CAM, "2026-12-24"))
    c = metashape.read_calibration_xml(p)
    X = _points(rng)
    x, y = X[:, 0], X[:, 1]
    r2 = x * x + y * y
    rad = 1 + c["k1"] * r2 + c["k2"] * r2**2 + c["k3"] * r2**3
    xd = x * rad + c["p1"] * (r2 + 2 * x * x) + 2 * c["p2"] * x * y
    yd = y * rad + c["p2"] * (r2 + 2 * y * y) + 2 * c["p1"] * x * y
    u = c["width"] * 0.5 + c["cx"] + xd * c["f"]  # pixel origin: the image's top-left corner
    v = c["height"] * 0.5 + c["cy"] + yd * c["f"]
    np.testing.assert_allclose(np.column_stack([u, v]) - 0.5, _opencv(CAM, X), atol=1e-9)


def test_opensfm_brown_projects_as_opencv(tmp_path, rng):
    """OpenSfM's brown camera (opensfm/src/geometry: radial k1-k3, tangential p1 p2, in units of
    the larger image side) and its denormalized_image_coordinates, written out on their own."""
    p = tmp_path / "cameras.json"
    p.write_text(odm.cameras_json("key", CAM))
    c = odm.read_cameras_json(p)["key"]
    X = _points(rng)
    x, y = X[:, 0], X[:, 1]
    r2 = x * x + y * y
    rad = 1 + c["k1"] * r2 + c["k2"] * r2**2 + c["k3"] * r2**3
    xd = x * rad + 2 * c["p1"] * x * y + c["p2"] * (r2 + 2 * x * x)
    yd = y * rad + c["p1"] * (r2 + 2 * y * y) + 2 * c["p2"] * x * y
    nx, ny = c["focal_x"] * xd + c["c_x"], c["focal_y"] * yd + c["c_y"]
    size = max(c["width"], c["height"])
    u = nx * size - 0.5 + c["width"] / 2.0
    v = ny * size - 0.5 + c["height"] / 2.0
    np.testing.assert_allclose(np.column_stack([u, v]), _opencv(CAM, X), atol=1e-9)


def test_odm_camera_id_is_the_one_odm_computes(tiny_dataset):
    """opendm/photo.py: focal ratio = FocalLength / (width / FocalPlaneXResolution * mm per unit),
    from exifread's ratios; camera_id = 'v2 make model w h brown ratio[:6]', lower case."""
    exifread = pytest.importorskip("exifread")
    with open(tiny_dataset.path("images/000000.png"), "rb") as f:
        t = exifread.process_file(f, details=True)

    def val(tag):
        v = t[tag].values[0]
        return float(v.num) / float(v.den) if hasattr(v, "den") else float(v)

    assert val("EXIF FocalPlaneResolutionUnit") == 4  # mm: ODM's get_mm_per_unit gives 1
    width = int(t["EXIF ExifImageWidth"].values[0])
    ratio = val("EXIF FocalLength") / (width * (1 / val("EXIF FocalPlaneXResolution")) * 1)
    make, model = t["Image Make"].values.strip(), t["Image Model"].values.strip()
    height = int(t["EXIF ExifImageLength"].values[0])
    want = " ".join(["v2", make, model, str(width), str(height), "brown", str(float(ratio))[:6]]).lower()
    assert odm_camera_id(tiny_dataset) == want
    cam = tiny_dataset.camera()
    assert ratio == pytest.approx(cam.focal_m / (cam.width_px * cam.pixel_pitch_m), rel=1e-12)


def test_geo_txt_and_gcp_list_read_back(tmp_path):
    refs = [ImageReference("a.png", 500000.5, 4100000.25, 120.0, 12.5, -1.0, 0.5, 2.25, 2.25, 2.0)]
    p = tmp_path / "geo.txt"
    p.write_text(odm.geo_txt("EPSG:32652", refs))
    crs, back = odm.read_geo_txt(p)
    assert crs == "EPSG:32652" and back[0].name == "a.png" and back[0].yaw_deg == 12.5
    p.write_text("EPSG:32652\na.png 1 2 3 4 5 6 7 8\na.png 1 2 3 4 5 6 7 8\n")
    with pytest.raises(DatasetError, match=r"geo.txt:3: image 'a.png' listed twice"):
        odm.read_geo_txt(p)
    p.write_text("EPSG:32652\na.png 1 2 x 4 5 6 7 8\n")
    with pytest.raises(DatasetError, match=r"geo.txt:2: z: expected a number"):
        odm.read_geo_txt(p)
    p.write_text("WGS84 UTM 52N\n")
    with pytest.raises(DatasetError, match=r"geo.txt:1: expected the CRS line"):
        odm.read_geo_txt(p)


@pytest.fixture(scope="module")
def exported(matched_tiny, tmp_path_factory):
    root, _ = matched_tiny
    base = tmp_path_factory.mktemp("survey-export")
    out = {}
    for fmt in ("odm", "opensfm", "metashape", "pix4d"):
        export(root, fmt, base / fmt)
        out[fmt] = base / fmt
    return Dataset(root), out


def test_odm_project_gives_gcps_never_checkpoints(exported):
    d, out = exported
    ctl = read_control(d)
    assert ctl.checkpoint.any() and (~ctl.checkpoint).any()  # "alternate"
    crs, xyz, obs = odm.read_gcp_list(out["odm"] / "gcp_list.txt")
    assert crs == f"EPSG:{d.json('anchor.json')['crs']['epsg']}"
    assert obs and all(o.label.startswith("gcp-") for o in obs)
    gcp_ids = set(ctl.ids[~ctl.checkpoint].tolist())
    assert {int(o.label.split("-")[1]) for o in obs} <= gcp_ids
    # each GCP line's coordinates are its marker's surveyed centre in the projected CRS
    at = {int(i): k for k, i in enumerate(ctl.ids)}
    for (x, y, _), o in zip(xyz, obs):
        k = at[int(o.label.split("-")[1])]
        assert abs(x - ctl.easting_m[k]) < 1e-3 and abs(y - ctl.northing_m[k]) < 1e-3
    _, refs = odm.read_geo_txt(out["odm"] / "geo.txt")
    assert [r.name for r in refs] == d.image_names()
    assert (out["odm"] / "images").resolve() == (d.root / "images").resolve()
    assert list(odm.read_cameras_json(out["odm"] / "cameras.json")) == [odm_camera_id(d)]
    # no file of any project names a checkpoint
    for folder in out.values():
        for f in folder.iterdir():
            if f.is_file():
                assert "check-" not in f.read_text(), f


def test_metashape_and_pix4d_read_back(exported):
    d, out = exported
    epsg = d.json("anchor.json")["crs"]["epsg"]
    crs, rows = metashape.read_reference_csv(out["metashape"] / "reference_cameras.csv")
    assert crs == f"EPSG:{epsg}" and [r[0] for r in rows] == d.image_names()
    _, marks = metashape.read_reference_csv(out["metashape"] / "reference_markers.csv", metashape.MARKER_COLUMNS)
    assert marks and all(m[0].startswith("gcp-") for m in marks)
    geo = pix4d.read_csv(out["pix4d"] / pix4d.file_name("image_geolocation", epsg), 9)
    np.testing.assert_allclose([g[1:3] for g in geo], [r[1:3] for r in rows], atol=1e-5)
    assert len(pix4d.read_csv(out["pix4d"] / pix4d.file_name("gcp", epsg), 6)) == len(marks)


def test_export_refuses_a_users_images_folder(matched_tiny, tmp_path):
    root, _ = matched_tiny
    (tmp_path / "odm" / "images").mkdir(parents=True)
    (tmp_path / "odm" / "images" / "mine.jpg").write_bytes(b"x")
    with pytest.raises(DatasetError):
        export(root, "odm", tmp_path / "odm")
    assert (tmp_path / "odm" / "images" / "mine.jpg").read_bytes() == b"x"


def test_triangulation_is_exact_on_a_constructed_case(rng):
    X = np.array([12.0, -7.0, 3.0])
    C = rotvec_exp(rng.normal(0, 0.1, (4, 3))) @ np.diag([1.0, -1.0, -1.0])  # roughly nadir
    c = np.column_stack([rng.uniform(-30, 30, (4, 2)), np.full(4, 100.0)])
    x_c = np.einsum("nji,nj->ni", C, X - c)
    xn = x_c[:, :2] / x_c[:, 2:]
    np.testing.assert_allclose(triangulate(C, c, xn), X, atol=1e-8)


def test_asprs_class_rounds_up_to_a_millimetre():
    assert _class_cm(0.0301) == 3.1 and _class_cm(0.03) == 3.0 and _class_cm(0.00049) == 0.1


def test_checkpoints_with_true_and_shifted_cameras(matched_tiny, tmp_path):
    root, _ = matched_tiny
    d = Dataset(root)
    names, _, eo, _ = d.eo("eo/true.csv")
    write_opk(tmp_path / "true.opk", names, eo)
    s = score_file(root, "opk", tmp_path / "true.opk")
    assert s.checkpoints_scored >= 2
    assert s.rmse_h_m < 0.05 and s.rmse_v_m < 0.25  # only the detections' error is left
    shifted = eo.copy()
    shifted[:, 0] += 1.0  # every camera 1 m east: the checkpoints move with them
    write_opk(tmp_path / "shifted.opk", names, shifted)
    t = score_file(root, "opk", tmp_path / "shifted.opk")
    assert t.mean_m[0] == pytest.approx(s.mean_m[0] + 1.0, abs=1e-6)
    assert t.rmse_h_m > 0.9 and not t.meets_asprs_minimum
    # a result made without ground control: every marker is a check, the GCPs too
    ctl = read_control(d)
    a = score_file(root, "opk", tmp_path / "true.opk", every_marker=True)
    assert a.checkpoints_total == len(ctl.ids) > s.checkpoints_total == int(ctl.checkpoint.sum())
    assert set(s.ids) <= set(a.ids)
