"""The posterior cofactors: the band's selected inverse against a dense inverse."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import strip_eo, synthetic_block

from estimators.at import bundle, cofactor, normal
from estimators.at.bundle import Problem, adjust, initial_points
from estimators.at.problem import ATConfig


def _band_spd(rng, n: int, b: int) -> np.ndarray:
    """A random symmetric positive definite matrix with band ``b`` (dense), badly scaled."""
    B = np.triu(np.tril(rng.standard_normal((n, n)), 0), -b)  # lower band
    A = B @ B.T  # band 2b: cut back to b and made dominant
    A = np.triu(np.tril(A, b), -b)
    A += np.diag(np.abs(A).sum(axis=1) + 0.1)
    s = 10.0 ** rng.uniform(-4, 4, n)
    return A * s[:, None] * s[None, :]


def _lower_band(A: np.ndarray, b: int) -> np.ndarray:
    n = len(A)
    ab = np.zeros((b + 1, n))
    for d in range(b + 1):
        ab[d, : n - d] = np.diagonal(A, -d)
    return ab


@pytest.mark.parametrize(("n", "b", "chunk"), [(200, 23, None), (200, 23, 7), (197, 23, 23), (131, 9, 60), (40, 5, 64)])
def test_the_band_inverse_is_the_inverse_within_the_band(rng, n, b, chunk):
    A = _band_spd(rng, n, b)
    d = np.sqrt(np.diag(A))
    As = A / d[:, None] / d[None, :]  # the solver factors the Jacobi-scaled matrix
    zb = cofactor.band_inverse(_lower_band(As, b), chunk)
    ref = np.linalg.inv(As)
    for k in range(b + 1):
        np.testing.assert_allclose(zb[k, : n - k], np.diagonal(ref, -k), rtol=1e-9, atol=1e-12 * np.abs(ref).max())
        assert not np.any(zb[k, n - k :])  # LAPACK's unused corner stays zero


def _block(rng, strips=3, n=10):
    block, _ = synthetic_block(rng, strip_eo(strips=strips, n=n))
    cfg = ATConfig()
    X0, ok, _ = initial_points(block, block.eo_prior, np.ones(len(block.image), bool), cfg)
    return block, X0, ok, cfg


def test_the_band_blocks_equal_the_dense_inverse_on_a_gcp_free_block(rng):
    block, X0, ok, cfg = _block(rng)
    pb = Problem(block, ok[block.point])
    ne, _ = pb.normal(block.eo_prior, X0[pb.points], cfg.sigma_image_px * block.pixel_m, cfg)
    red = normal.reduce(ne, pb.pattern)
    _, order, band, _ = normal.choose_solver("band", red.N_red, pb.m, block.eo_prior[:, :2])
    assert 0 < band < pb.m - 1  # a real band: the test would not see a wrong order otherwise
    pat = pb.pattern
    Qd, Qp = cofactor.eo_cofactor_blocks(red.N_red, pat.block_row, pat.block_col, "band", order, band)
    Rd, Rp = cofactor.eo_cofactor_blocks(red.N_red, pat.block_row, pat.block_col, "dense")
    # the GCP-free datum rests on the GPS/IMU weights: compare each block on its own diagonal scale
    sd = np.sqrt(np.einsum("mii->mi", Rd))
    for Q, R, r, c in ((Qd, Rd, np.arange(pb.m), np.arange(pb.m)), (Qp, Rp, pat.block_row, pat.block_col)):
        scale = sd[r][:, :, None] * sd[c][:, None, :]
        np.testing.assert_allclose(Q / scale, R / scale, rtol=0, atol=1e-8)
    assert np.any(pat.block_row != pat.block_col)  # off-diagonal blocks were compared
    with pytest.raises(ValueError, match="outside the band"):
        ab, scale, _ = normal.band_storage(red.N_red, order, band)
        far = np.array([order[0]]), np.array([order[-1]])
        cofactor.band_blocks(cofactor.band_inverse(ab), scale, order, *far)


def _same_correlations(C, ref):
    """Covariance blocks ``(k, d, d)`` equal on each block's own scale (the reference's sigmas)."""
    sd = np.sqrt(np.einsum("kii->ki", ref))
    scale = sd[:, :, None] * sd[:, None, :]
    np.testing.assert_allclose(C / scale, ref / scale, rtol=0, atol=1e-8)


def test_a_block_above_the_dense_limit_gets_its_covariance_from_the_band(rng, monkeypatch):
    block, _ = synthetic_block(rng, strip_eo(strips=2, n=12))
    ref = adjust(block, ATConfig(solver="band"))  # 24 images: the dense inverse
    monkeypatch.setattr(bundle, "AUTO_COVARIANCE_MAX_IMAGES", 10)
    res = adjust(block, ATConfig(solver="band"))
    assert res.covariance_skipped == ""
    np.testing.assert_allclose(res.eo, ref.eo, rtol=0, atol=1e-9)
    _same_correlations(res.eo_cov, ref.eo_cov)
    used = res.point_used
    _same_correlations(res.X_cov[used], ref.X_cov[used])
    assert res.sigma_image_estimated_px == pytest.approx(ref.sigma_image_estimated_px, rel=1e-9)
    # a block too wide for the band (solved as a sparse matrix) says why it has none, unless asked
    wide = adjust(block, ATConfig(solver="sparse"))
    assert wide.eo_cov is None and "sparse matrix" in wide.covariance_skipped
    asked = adjust(block, replace(ATConfig(solver="sparse"), covariance="yes"))
    assert asked.covariance_skipped == ""
    _same_correlations(asked.eo_cov, ref.eo_cov)
