"""Camera-axis conventions: each constant checked by what it must do physically."""

import numpy as np

from scenegen.geometry import axes
from scenegen.geometry.rotations import C_nb_from_rpy, C_wp_from_opk


def test_camera_frames():
    # OpenGL looks along -z with y up; OpenCV looks along +z with y down
    assert np.allclose(axes.C_cg @ [0, 0, -1], [0, 0, 1])
    assert np.allclose(axes.C_cg @ [0, 1, 0], [0, -1, 0])
    # paper B: x along the optical axis, z down in the focal plane, y completes a right hand
    assert np.allclose(axes.C_cv @ [1, 0, 0], [0, 0, 1])
    assert np.allclose(axes.C_cv @ [0, 0, 1], [0, 1, 0])
    for C in (axes.C_cg, axes.C_cv, axes.C_cp, axes.C_wa):
        assert np.isclose(abs(np.linalg.det(C)), 1)
    assert np.isclose(np.linalg.det(axes.C_cv), 1)
    assert np.allclose(axes.C_wa @ [1, 0, 0], [0, 1, 0])  # north is ENU y


def test_nadir_mount_flying_east():
    """Level flight heading east with the nadir mount: the camera looks down, image x
    (the long side) points along track, OPK = 0 (SPEC: long side along the flight line)."""
    C_wb = axes.C_wa @ C_nb_from_rpy([0, 0, np.pi / 2])
    C_wc = C_wb @ axes.MOUNTS["nadir"]
    assert np.allclose(C_wc @ [0, 0, 1], [0, 0, -1])  # optical axis down
    assert np.allclose(C_wc @ [1, 0, 0], [1, 0, 0])  # image x east
    assert np.allclose(axes.opk_from_C_wc(C_wc), 0, atol=1e-12)
    assert np.allclose(axes.C_wc_from_opk([0, 0, 0]), C_wc)
    # flying north: kappa = +90 deg
    C_wc_n = axes.C_wa @ C_nb_from_rpy([0, 0, 0]) @ axes.MOUNTS["nadir"]
    assert np.allclose(axes.opk_from_C_wc(C_wc_n), [0, 0, np.pi / 2])


def test_forward_mount_is_paper_b_identity():
    # C_bv = C_bc C_cv must be I for the paper's mounting
    assert np.allclose(axes.MOUNTS["forward"] @ axes.C_cv, np.eye(3))


def test_pyrender_pose_and_colmap_round_trip():
    rng = np.random.default_rng(0)
    C_wc = C_wp_from_opk(rng.uniform(-1, 1, (5, 3))) @ axes.C_cp.T
    pos = rng.normal(size=(5, 3)) * 100
    T = axes.gl_pose_from_cv(C_wc, pos)
    # a point 10 m along the OpenCV optical axis is at z = -10 in the OpenGL camera
    X = pos[0] + C_wc[0] @ [0, 0, 10.0]
    x_g = np.linalg.inv(T[0]) @ np.append(X, 1)
    assert np.allclose(x_g[:3], [0, 0, -10])
    R_cw, t = axes.colmap_from_cv(C_wc, pos)
    assert np.allclose(R_cw[0] @ X + t[0], [0, 0, 10])
    C2, p2 = axes.cv_from_colmap(R_cw, t)
    assert np.allclose(C2, C_wc) and np.allclose(p2, pos)
