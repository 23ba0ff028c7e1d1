"""Collinearity (paper A eq. 1), its Jacobians and the OPK convention, against independent constructions."""

import numpy as np
import pytest

from estimators.at.collinearity import R_from_opk, depth, jacobians, project
from estimators.at.intersection import direct_georeferencing, intersect, rays_w
from scenegen.geometry.axes import C_wc_from_opk, opk_from_C_wc
from scenegen.geometry.camera import preset, project_c


def _classical_M(o, p, k):
    """The textbook omega-phi-kappa matrix (Wolf & Dewitt), written out element by element."""
    co, so, cp, sp, ck, sk = np.cos(o), np.sin(o), np.cos(p), np.sin(p), np.cos(k), np.sin(k)
    return np.array(
        [
            [cp * ck, co * sk + so * sp * ck, so * sk - co * sp * ck],
            [-cp * sk, co * ck - so * sp * sk, so * ck + co * sp * sk],
            [sp, -so * cp, co * cp],
        ]
    )


def _random_pose(rng, n):
    opk = rng.uniform(-0.3, 0.3, (n, 3)) + np.array([0.0, 0.0, 1.0]) * rng.uniform(-3, 3, (n, 1))
    eo = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(150, 250, n), opk])
    X = np.column_stack(
        [eo[:, 0] + rng.uniform(-40, 40, n), eo[:, 1] + rng.uniform(-40, 40, n), rng.uniform(-5, 20, n)]
    )
    return eo, X


def test_R_is_the_classical_omega_phi_kappa_matrix(rng):
    for o, p, k in rng.uniform(-np.pi, np.pi, (20, 3)):
        np.testing.assert_allclose(R_from_opk(np.array([[o, p, k]]))[0], _classical_M(o, p, k), atol=1e-14)


def test_nadir_analytic_case():
    # level camera (omega = phi = kappa = 0) at height H: x = c dX / H, y = c dY / H
    eo = np.array([[10.0, 20.0, 200.0, 0.0, 0.0, 0.0]])
    X = np.array([[16.0, 17.0, 0.0]])
    xy = project(eo, X, 0.017)
    np.testing.assert_allclose(xy, [[0.017 * 6 / 200, 0.017 * -3 / 200]], rtol=1e-14)
    assert depth(eo, X)[0] == pytest.approx(200.0)
    # kappa = 90 deg turns the image: the ground x axis appears along image -y
    eo[0, 5] = np.pi / 2
    np.testing.assert_allclose(project(eo, X, 0.017), [[0.017 * -3 / 200, -0.017 * 6 / 200]], atol=1e-15)


def test_collinearity_agrees_with_the_opencv_camera_model(rng):
    """Eq. (1) in frame p against the renderer's OpenCV pinhole in frame c (a second derivation)."""
    cam = preset("gd155000c-17mm")
    eo, X = _random_pose(rng, 200)
    xy = project(eo, X, cam.focal_m)
    C_wc = C_wc_from_opk(eo[:, 3:])
    X_c = np.einsum("nji,nj->ni", C_wc, X - eo[:, :3])
    uv = np.array([project_c(cam, X_c[i : i + 1])[0] for i in range(len(X))])
    pitch = cam.pixel_pitch_m
    np.testing.assert_allclose(xy[:, 0], (uv[:, 0] - cam.cx_px) * pitch, atol=1e-12)
    np.testing.assert_allclose(xy[:, 1], -(uv[:, 1] - cam.cy_px) * pitch, atol=1e-12)
    dopk = (opk_from_C_wc(C_wc) - eo[:, 3:] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(dopk, 0.0, atol=1e-12)


def test_jacobians_match_central_differences(rng):
    eo, X = _random_pose(rng, 50)
    c = 0.017
    xy, J_eo, J_X = jacobians(eo, X, c)
    np.testing.assert_allclose(xy, project(eo, X, c), rtol=1e-13)
    for j in range(6):
        h = 1e-4 if j < 3 else 1e-7
        d = np.zeros(6)
        d[j] = h
        fd = (project(eo + d, X, c) - project(eo - d, X, c)) / (2 * h)
        rel = np.abs(fd - J_eo[:, :, j]) / np.maximum(np.abs(J_eo[:, :, j]).max(), 1e-30)
        assert rel.max() < 1e-6, (j, rel.max())
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1e-4
        fd = (project(eo, X + d, c) - project(eo, X - d, c)) / 2e-4
        rel = np.abs(fd - J_X[:, :, j]) / np.abs(J_X[:, :, j]).max()
        assert rel.max() < 1e-6, (j, rel.max())


def test_intersection_of_exact_rays_is_the_point(rng):
    eo, _ = _random_pose(rng, 6)
    X = np.array([[3.0, -4.0, 10.0]])
    xy = project(eo, np.repeat(X, 6, axis=0), 0.017)
    Xi, spread = direct_georeferencing(eo, 0.017, np.arange(6), np.zeros(6, int), xy, 1)
    np.testing.assert_allclose(Xi, X, atol=1e-8)
    assert spread[0] > 0
    # a point with parallel rays (same ray twice) is not intersected
    d = rays_w(eo[:1], xy[:1], 0.017)
    Xp, _ = intersect(np.repeat(eo[:1, :3], 2, 0), np.repeat(d, 2, 0), np.zeros(2, int), 1)
    assert np.isnan(Xp).all()
