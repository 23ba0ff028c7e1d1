"""The AT's compiled loops (:mod:`estimators.at.observations`, :mod:`estimators.at.schur`)
against the straightforward constructions: numpy's collinearity Jacobians and sums, the
dense Schur complement of the full normal matrix and its dense inverse."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import AT_C_M as C_M
from conftest import AT_PIX as PIX
from conftest import strip_eo, synthetic_block

from estimators.at import cofactor, normal, observations
from estimators.at.bundle import Problem, _huber_k, _prior_residual, _robust, initial_points
from estimators.at.collinearity import jacobians, project
from estimators.at.problem import ATConfig


def _problem(rng, lone_image=False, gross=0.1):
    """Two strips of 8 images over rolling ground, 1 px noise, ``gross`` of the observations
    off by 3-8 px (Huber's weights active); with ``lone_image`` one image sees nothing."""
    eo_true = strip_eo(strips=2, n=8)
    if lone_image:  # far away from the others: no tie point in common
        eo_true = np.vstack([eo_true, [5000.0, 5000.0, 100.0, 0.0, 0.0, 0.0]])
    block, _ = synthetic_block(rng, eo_true)
    bad = rng.random(len(block.image)) < gross
    xy = block.xy_m.copy()
    xy[bad] += rng.uniform(3, 8, (bad.sum(), 1)) * PIX * rng.choice([-1, 1], (bad.sum(), 2))
    block = replace(block, xy_m=xy)
    cfg = ATConfig()
    X0, ok, _ = initial_points(block, block.eo_prior, np.ones(len(block.image), bool), cfg)
    pb = Problem(block, ok[block.point])
    return pb, X0[pb.points], cfg


@pytest.mark.parametrize("robust", ["huber", "none"])
def test_the_normal_equations_equal_numpy_jacobians_and_sums(rng, robust):
    pb, X, cfg = _problem(rng)
    cfg = replace(cfg, robust=robust)
    sig = 1.0 * PIX
    eo = pb.block.eo_prior
    ne, w = pb.normal(eo, X, sig, cfg)
    # the straightforward way: collinearity's Jacobians, Huber's weight, the sums of eq. (8)
    xy, Je, Jp = jacobians(eo, X[pb.point], C_M, pb.image)
    r = pb.xy - xy
    _, w_ref = _robust(np.linalg.norm(r, axis=1) / sig, cfg)
    w_ref = w_ref / sig**2
    ref = normal.assemble(Je, Jp, r, w_ref, pb.image, pb.point, pb.m, pb.p, pb.prior_w, _prior_residual(pb.block, eo))
    if robust == "huber":
        assert (w_ref < 1.0 / sig**2).sum() > 10  # reweighting is exercised
    np.testing.assert_allclose(w, w_ref, rtol=1e-12)
    for name in ("N_ee", "b_e", "N_pp", "b_p", "N_ep"):
        a, b = getattr(ne, name), getattr(ref, name)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max(), err_msg=name)


def test_the_cost_and_the_point_step_equal_numpy(rng):
    pb, X, cfg = _problem(rng)
    sig, eo = 1.0 * PIX, pb.block.eo_prior
    t = np.linalg.norm(pb.xy - project(eo, X[pb.point], C_M, pb.image), axis=1) / sig
    rho2, w = _robust(t, cfg)
    assert (t > cfg.huber_k).sum() > 10
    got = observations.image_cost(eo, X, pb.image, pb.point, pb.xy, C_M, sig, _huber_k(cfg))
    assert got == pytest.approx(rho2.sum(), rel=1e-12)
    # one Gauss-Newton step per point, the EO held
    xy, _, Jp = jacobians(eo, X[pb.point], C_M, pb.image)
    wJT = np.swapaxes(Jp * w[:, None, None], 1, 2)
    N = normal.sum_by(pb.point, wJT @ Jp, pb.p)
    b = normal.sum_by(pb.point, (wJT @ (pb.xy - xy)[:, :, None])[:, :, 0], pb.p)
    X_ref = X + np.linalg.solve(N, b[:, :, None])[:, :, 0]
    X_new = observations.point_step(eo, X, pb.image, pb.point, pb.xy, C_M, sig, _huber_k(cfg))
    assert np.abs(X_ref - X).max() > 1e-3  # the step is not nothing
    np.testing.assert_allclose(X_new, X_ref, rtol=0, atol=1e-9)
    # stepping a subset leaves the others
    some = rng.random(pb.p) < 0.5
    X_some = observations.point_step(eo, X, pb.image, pb.point, pb.xy, C_M, sig, _huber_k(cfg), solve=some)
    np.testing.assert_array_equal(X_some[~some], X[~some])
    np.testing.assert_allclose(X_some[some], X_ref[some], rtol=0, atol=1e-9)


@pytest.mark.parametrize("lone_image", [False, True])
def test_the_reduced_system_is_the_dense_schur_complement(rng, lone_image):
    pb, X, cfg = _problem(rng, lone_image=lone_image)
    ne, _ = pb.normal(pb.block.eo_prior, X, PIX, cfg)
    N, b = normal.full_matrix(ne)
    k = 6 * pb.m
    S = N[:k, :k] - N[:k, k:] @ np.linalg.solve(N[k:, k:], N[k:, :k])
    b_ref = b[:k] - N[:k, k:] @ np.linalg.solve(N[k:, k:], b[k:])
    red = normal.reduce(ne, pb.pattern)
    assert pb.pattern.pairs > len(pb.image)  # points seen in several images
    np.testing.assert_allclose(red.N_red.toarray(), S, rtol=0, atol=1e-9 * np.abs(S).max())
    np.testing.assert_allclose(red.b_red, b_ref, rtol=0, atol=1e-9 * np.abs(b_ref).max())
    if lone_image:  # the image without tie points keeps its prior alone
        np.testing.assert_allclose(red.N_red.toarray()[-6:, -6:], np.diag(pb.prior_w[-1]))


def test_the_point_covariance_is_the_dense_inverse(rng):
    pb, X, cfg = _problem(rng)
    ne, _ = pb.normal(pb.block.eo_prior, X, PIX, cfg)
    N, _ = normal.full_matrix(ne)
    Q = np.linalg.inv(N)
    k = 6 * pb.m
    red = normal.reduce(ne, pb.pattern)
    pat = pb.pattern
    Q_pp = normal.point_covariance(ne, red, cofactor.dense_blocks(Q[:k, :k], pat.block_row, pat.block_col), pat)
    idx = np.arange(pb.p)
    ref = Q[k:, k:].reshape(pb.p, 3, pb.p, 3)[idx, :, idx, :]
    np.testing.assert_allclose(Q_pp, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
