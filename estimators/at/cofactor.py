"""The posterior cofactors of the EO: the blocks of ``Q_ee = N_red^-1`` the statistics use.

The adjustment's statistics need only some 6 x 6 blocks of the inverse of the reduced normal
matrix (eq. 12): the diagonal blocks (the EO covariance and the priors' redundancy) and the
blocks of image pairs that share a ground point (each point's covariance, eq. 13's back
substitution). Two ways to get them:

- ``dense``: the whole inverse, ``(6 m)^2`` doubles, then the blocks picked out (blocks up to
  ``AUTO_COVARIANCE_MAX_IMAGES`` images, as before);
- ``band``: the **selected inverse** of the banded Cholesky factor the solver already uses
  (Takahashi's recurrence, ``Z = L^-T L^-1`` worked backwards a chunk of columns at a time): every
  entry of ``Q_ee`` within the band, in ``O(n b^2)`` for ``n = 6 m`` unknowns and a scalar
  band ``b``, without the dense matrix. Every block the statistics use lies in the band (two images
  that share a point are at most the band apart in the solver's order).

Both work on the Jacobi-scaled matrix the solver factors (:func:`.normal.band_storage`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from . import normal
from .problem import ATError


def band_inverse(ab: np.ndarray, chunk: int | None = None) -> np.ndarray:
    """Selected inverse of a symmetric positive definite band matrix.

    ``ab (b + 1, n)``: the lower band storage of ``A`` (``ab[d, j] = A[j + d, j]``, LAPACK's
    ``lower`` form as :func:`scipy.linalg.solveh_banded` takes it). Returns ``zb`` of the same
    shape with ``zb[d, j] = (A^-1)[j + d, j]``: the inverse within the band.

    With ``A = L L^T`` and ``Z = A^-1``, ``L^T Z = L^-1``. For a chunk ``J`` of columns and the
    window ``w`` of the ``b`` rows below it (where ``L[:, J]`` can be non-zero), row block ``J`` of
    that identity reads ``L_JJ^T Z_Jw + L_wJ^T Z_ww = 0`` and ``L_JJ^T Z_JJ + L_wJ^T Z_wJ = L_JJ^-1``.
    ``Z_ww`` lies within the band and is known once the later chunks are done, so the chunks are
    worked from the last to the first.
    """
    ab = np.asarray(ab, dtype=float)
    b = ab.shape[0] - 1
    n = ab.shape[1]
    try:
        cb = sla.cholesky_banded(ab, lower=True)
    except np.linalg.LinAlgError as e:
        raise ATError("the reduced normal matrix is not positive definite (datum not fixed?)") from e
    s = int(chunk) if chunk else int(np.clip(b // 2, 48, 512))
    zb = np.zeros_like(cb)
    for j0 in range(((n - 1) // s) * s, -1, -s):
        j1 = min(j0 + s, n)
        w1 = min(j1 + b, n)
        J = np.arange(j0, j1)
        W = np.arange(j1, w1)
        # L_JJ (lower, dense) and L_wJ from the factor's band
        d = J[:, None] - J[None, :]
        L_JJ = np.where((d >= 0) & (d <= b), cb[np.clip(d, 0, b), J[None, :]], 0.0)
        Linv = sla.solve_triangular(L_JJ, np.eye(len(J)), lower=True)
        if len(W):
            dw = W[:, None] - J[None, :]
            L_wJ = np.where(dw <= b, cb[np.clip(dw, 0, b), J[None, :]], 0.0)
            dz = W[:, None] - W[None, :]
            Z_ww = zb[np.abs(dz), np.minimum(W[:, None], W[None, :])]  # |dz| < b: within the band
            Z_Jw = -sla.solve_triangular(L_JJ, L_wJ.T @ Z_ww, lower=True, trans="T")
            Z_JJ = sla.solve_triangular(L_JJ, Linv - L_wJ.T @ Z_Jw.T, lower=True, trans="T")
        else:
            Z_Jw = np.zeros((len(J), 0))
            Z_JJ = sla.solve_triangular(L_JJ, Linv, lower=True, trans="T")
        Z_JJ = 0.5 * (Z_JJ + Z_JJ.T)
        # store what lies in the band: Z[i, j] for i >= j in the chunk, and Z[w, J] below it
        r, c = np.nonzero((d >= 0) & (d <= b))
        zb[d[r, c], J[c]] = Z_JJ[r, c]
        if len(W):
            r, c = np.nonzero(dw <= b)
            zb[dw[r, c], J[c]] = Z_Jw.T[r, c]
    return zb


def band_blocks(zb: np.ndarray, scale: np.ndarray, order: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The 6 x 6 blocks ``(rows[k], cols[k])`` of ``Q = D Z D`` (images in their own indices),
    ``(k, 6, 6)``, from the band ``zb`` of ``Z`` (:func:`band_inverse`) in the solver's image
    ``order`` and the Jacobi scale ``scale (6 m,)`` (``D = diag(scale)``). Raises if a block
    lies outside the band."""
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    b = zb.shape[0] - 1
    a = 6 * inv[np.asarray(rows)][:, None, None] + np.arange(6)[None, :, None]  # (k, 6, 1) scalar rows
    c = 6 * inv[np.asarray(cols)][:, None, None] + np.arange(6)[None, None, :]  # (k, 1, 6)
    dist = np.abs(a - c)
    if dist.size and dist.max() > b:
        raise ValueError(f"band_blocks: a block lies {int(dist.max())} off the diagonal, outside the band ({b})")
    Z = zb[dist, np.minimum(a, c)]
    ra = 6 * np.asarray(rows)[:, None, None] + np.arange(6)[None, :, None]
    ca = 6 * np.asarray(cols)[:, None, None] + np.arange(6)[None, None, :]
    return scale[ra] * Z * scale[ca]


def dense_blocks(Q: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The 6 x 6 blocks ``(rows[k], cols[k])`` of a dense ``(6 m, 6 m)`` matrix, ``(k, 6, 6)``."""
    m = Q.shape[0] // 6
    return Q.reshape(m, 6, m, 6)[np.asarray(rows), :, np.asarray(cols), :]


def eo_cofactor_blocks(
    A: normal.Reduced | sp.spmatrix, rows: np.ndarray, cols: np.ndarray, method: str, order=None, band: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """The diagonal blocks ``(m, 6, 6)`` of ``Q_ee = N_red^-1`` and its blocks at image pairs
    ``(rows[k], cols[k])``, ``(k, 6, 6)``; ``A`` the reduced system or ``N_red`` as a sparse
    matrix; ``method`` ``"dense"`` (the whole inverse) or ``"band"`` (the selected inverse in
    the solver's ``order`` and ``band``, in images)."""
    m = A.m if isinstance(A, normal.Reduced) else A.shape[0] // 6
    diag = np.arange(m)
    if method == "dense":
        Q = normal.eo_cofactor(A.N_red if isinstance(A, normal.Reduced) else A)
        return dense_blocks(Q, diag, diag), dense_blocks(Q, rows, cols)
    if method != "band":
        raise ValueError(f"method: expected 'dense' or 'band', got {method!r}")
    ab, scale, _ = normal.band_storage(A, order, band)
    zb = band_inverse(ab)
    return band_blocks(zb, scale, order, diag, diag), band_blocks(zb, scale, order, rows, cols)
