"""Rotation conventions against independent, hand-written constructions."""

import numpy as np
import pytest

from scenegen.geometry import rotations as R


def classical_M(omega, phi, kappa):
    """Photogrammetric ground-to-image matrix written out element by element
    (Wolf & Dewitt, Elements of Photogrammetry, eq. C-33): M = M_kappa M_phi M_omega."""
    so, co, sp, cp, sk, ck = np.sin(omega), np.cos(omega), np.sin(phi), np.cos(phi), np.sin(kappa), np.cos(kappa)
    return np.array(
        [
            [cp * ck, so * sp * ck + co * sk, -co * sp * ck + so * sk],
            [-cp * sk, -so * sp * sk + co * ck, co * sp * sk + so * ck],
            [sp, -so * cp, co * cp],
        ]
    )


def paper_b_dcm(a, b, g):
    """Paper B eq. (3) with the corrected row 2, column 3 (SPEC.md)."""
    Ca, Sa, Cb, Sb, Cg, Sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    return np.array(
        [
            [Cb * Cg, Sa * Sb * Cg - Ca * Sg, Ca * Sb * Cg + Sa * Sg],
            [Cb * Sg, Sa * Sb * Sg + Ca * Cg, Ca * Sb * Sg - Sa * Cg],
            [-Sb, Sa * Cb, Ca * Cb],
        ]
    )


def test_opk_matches_classical_ground_to_image_matrix():
    rng = np.random.default_rng(1)
    for opk in rng.uniform(-1.2, 1.2, (20, 3)):
        assert np.allclose(R.C_wp_from_opk(opk).T, classical_M(*opk), atol=1e-14)


def test_opk_round_trip_and_stack():
    rng = np.random.default_rng(2)
    opk = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (100, 3))
    C = R.C_wp_from_opk(opk)
    assert C.shape == (100, 3, 3)
    assert np.allclose(R.opk_from_C_wp(C), opk, atol=1e-10)


def test_rpy_matches_paper_b_eq3_and_round_trips():
    rng = np.random.default_rng(3)
    rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3))
    for k in range(50):
        assert np.allclose(R.C_nb_from_rpy(rpy[k]), paper_b_dcm(*rpy[k]), atol=1e-14)
    assert np.allclose(R.rpy_from_C_nb(R.C_nb_from_rpy(rpy)), rpy, atol=1e-10)


def test_known_poses():
    # yaw 90 deg: body x (nose) points east, i.e. NED y
    C = R.C_nb_from_rpy([0, 0, np.pi / 2])
    assert np.allclose(C @ [1, 0, 0], [0, 1, 0])
    # kappa 90 deg: the camera's x axis points along ground +Y
    assert np.allclose(R.C_wp_from_opk([0, 0, np.pi / 2]) @ [1, 0, 0], [0, 1, 0])
    # positive roll puts the right wing (body y) down (NED +z)
    assert R.C_nb_from_rpy([0.3, 0, 0])[2, 1] > 0


def test_quaternions_scalar_first():
    q = R.q_wxyz_from_matrix(R.rot_z(np.pi / 2))
    assert np.allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    rng = np.random.default_rng(4)
    C = R.rotvec_exp(rng.normal(size=(30, 3)))
    assert np.allclose(R.matrix_from_q_wxyz(R.q_wxyz_from_matrix(C)), C, atol=1e-12)


def test_skew_and_rotvec():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 3))
    assert np.allclose(R.skew(a) @ b, np.cross(a, b))
    phi = np.array([0.1, -0.2, 0.3])
    # exp against the series of the matrix exponential
    S = R.skew(phi)
    series = np.eye(3) + S + S @ S / 2 + S @ S @ S / 6 + S @ S @ S @ S / 24 + np.linalg.matrix_power(S, 5) / 120
    assert np.allclose(R.rotvec_exp(phi), series, atol=1e-5)
    assert np.allclose(R.rotvec_log(R.rotvec_exp(phi)), phi)
    assert np.isclose(R.angle_between(np.eye(3), R.rotvec_exp(phi)), np.linalg.norm(phi))


def test_check_rotation_rejects():
    with pytest.raises(ValueError, match="proper rotation"):
        R.check_rotation("C", np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 3, 3\)"):
        R.check_rotation("C", np.eye(4))
