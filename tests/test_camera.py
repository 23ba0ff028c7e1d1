import numpy as np
import pytest

from scenegen.geometry import camera as cm


def test_presets_match_the_papers():
    a = cm.preset("gd155000c-17mm")
    assert (a.width_px, a.height_px) == (2456, 2058)
    assert np.isclose(a.sensor_size_m[0], 8.4732e-3) and np.isclose(a.sensor_size_m[1], 7.1001e-3)
    assert np.isclose(a.gsd_m(200.0), 0.040588, atol=1e-6)  # 4.06 cm (SPEC corrects 41 cm)
    b = cm.preset("paper-b-vision")
    fov = np.degrees(b.fov_rad)
    assert np.allclose(fov, [65.24, 51.28], atol=0.01)  # from the geometry, not the paper's 90 deg


def test_downscaled_preset_keeps_field_of_view():
    a, s = cm.preset("gd155000c-17mm"), cm.preset("gd155000c-17mm", 4)
    assert (s.width_px, s.height_px) == (614, 514)
    assert np.isclose(s.fov_rad[0], a.fov_rad[0], rtol=1e-9)
    assert np.isclose(s.fov_rad[1], a.fov_rad[1], rtol=2e-3)


def test_projection_round_trip_and_principal_point():
    cam = cm.preset("gd155000c-17mm", 4)
    assert np.allclose(cm.project_c(cam, [[0, 0, 5.0]]), [[cam.cx_px, cam.cy_px]])
    # a point 1 m right and 0.5 m down at 10 m: u = cx + f * 0.1, v = cy + f * 0.05
    assert np.allclose(cm.project_c(cam, [[1, 0.5, 10]]), [[cam.cx_px + cam.f_px * 0.1, cam.cy_px + cam.f_px * 0.05]])
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 600, (50, 2))
    X = cm.rays_c(cam, uv) * rng.uniform(5, 50, (50, 1))
    assert np.allclose(cm.project_c(cam, X), uv)
    assert np.isnan(cm.project_c(cam, [[0, 0, -1.0]])).all()


def test_distortion_against_opencv_and_inverse():
    import cv2

    cam = cm.Camera("d", 640, 480, 5e-6, 4e-3, 321.3, 239.1, k1=-0.12, k2=0.03, p1=1e-3, p2=-5e-4)
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.uniform(-0.4, 0.4, (40, 2)), np.ones(40)]) * 7
    ours = cm.project_c(cam, X)
    cv, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    assert np.allclose(ours, cv.reshape(-1, 2), atol=1e-9)
    assert np.allclose(cm.project_c(cam, cm.rays_c(cam, ours)), ours, atol=1e-7)


def test_photo_coordinates():
    cam = cm.preset("gd155000c-17mm")
    # one pixel right of and one above the principal point: x = +3.45 um, y = +3.45 um
    assert np.allclose(cm.photo_mm_from_px(cam, [cam.cx_px + 1, cam.cy_px - 1]), [3.45e-3, 3.45e-3])
    uv = np.array([[10.0, 20.0], [2400, 2000]])
    assert np.allclose(cm.px_from_photo_mm(cam, cm.photo_mm_from_px(cam, uv)), uv)


def test_bad_camera_inputs():
    with pytest.raises(ValueError, match="camera.preset: expected one of"):
        cm.preset("nikon")
    with pytest.raises(ValueError, match="camera.focal_m: expected a positive number"):
        cm.Camera("x", 100, 100, 1e-6, -1.0, 50, 50)
    with pytest.raises(ValueError, match=r"xyz_c: expected shape \(n, 3\)"):
        cm.project_c(cm.preset("gd155000c-17mm"), [1, 2, 3])
