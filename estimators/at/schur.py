"""The Schur complement of the points, block by block (paper A, eq. 12).

``N_red = N_ee - N_ep N_pp^-1 N_pe`` has a 6 x 6 block for every pair of images that
share a ground point. Per point with ``L`` observations it receives ``L (L + 1) / 2``
products ``W_a U_b^T`` (``W = N_ep N_pp^-1`` and ``U = N_ep`` of observations ``a`` and
``b`` of the point, image of ``a`` <= image of ``b``). A general sparse product
(``V @ U.T`` in scipy) spends most of its time on index work for these small blocks;
here the pairs and the block each one adds to are worked out once per problem
(:class:`Pattern`, the structure does not change between iterations) and the products
are summed by a compiled loop (numba): 0.04 s instead of 0.28 s per reduction on
paper-a-200m-1x800's 141 images (57,330 observations, 0.56 M pairs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class Pattern:
    """Which observation pairs add to which image-pair block of ``N_red``.

    The compiled loops walk the points in turn, over the pairs ``x <= y`` of the point's
    observations (ordered by image), the ``k``-th pair adding to block ``slot[k]``.
    """

    order: np.ndarray  # (n,) the observations by point, then image
    starts: np.ndarray  # (p,) each point's first position in ``order``
    counts: np.ndarray  # (p,) its number of observations
    slot: np.ndarray  # (q,) block of N_red each pair adds to, in the loops' order
    block_row: np.ndarray  # (s,) image row of each block (block_row <= block_col)
    block_col: np.ndarray  # (s,) image column
    m: int  # images

    @property
    def pairs(self) -> int:
        return len(self.slot)


def pattern(image: np.ndarray, point: np.ndarray, m: int) -> Pattern:
    """The pairs of observations of each point, from observation indices ``image`` and ``point``.

    A point is observed at most once per image (:class:`.problem.Block` refuses more), so ordered by
    image within a point the pairs ``x <= y`` cover every upper block exactly once.
    """
    image = np.asarray(image)
    point = np.asarray(point)
    order = np.lexsort((image, point))
    pts = point[order]
    p = int(pts[-1]) + 1 if len(pts) else 0
    starts = np.searchsorted(pts, np.arange(p))
    counts = np.bincount(pts, minlength=p)
    img = image[order]
    keys, owner = [], []
    for L in np.unique(counts):
        if L == 0:
            continue
        sel = np.flatnonzero(counts == L)
        pos = starts[sel][:, None] + np.arange(L)[None, :]  # (P, L), images ascending
        x, y = np.triu_indices(L)  # x major: the loops' order
        keys.append((img[pos[:, x]].astype(np.int64) * m + img[pos[:, y]]).ravel())
        owner.append(np.repeat(sel, len(x)))
    key = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    if keys:
        key = key[np.argsort(np.concatenate(owner), kind="stable")]
    uk, slot = np.unique(key, return_inverse=True)
    return Pattern(order, starts, counts, slot.ravel(), uk // m, uk % m, m)


@numba.njit(cache=True, nogil=True)
def _sum_pairs(
    W, UT, starts, counts, slot, out
):  # pragma: no cover - compiled (checked against a dense Schur complement)
    k = 0
    for p in range(len(starts)):
        s0 = starts[p]
        L = counts[p]
        for x in range(L):
            a = s0 + x
            for y in range(x, L):
                b = s0 + y
                s = slot[k]
                k += 1
                for i in range(6):
                    w0 = W[a, i, 0]
                    w1 = W[a, i, 1]
                    w2 = W[a, i, 2]
                    for j in range(6):
                        out[s, i, j] += w0 * UT[b, 0, j] + w1 * UT[b, 1, j] + w2 * UT[b, 2, j]


def pair_sums(W: np.ndarray, U: np.ndarray, pat: Pattern) -> np.ndarray:
    """``sum W_a U_b^T`` per block of ``pat``, ``(s, 6, 6)``."""
    out = np.zeros((len(pat.block_row), 6, 6))
    if pat.pairs:
        Wp = np.ascontiguousarray(W[pat.order], dtype=float)
        UTp = np.ascontiguousarray(np.swapaxes(U[pat.order], 1, 2), dtype=float)
        _sum_pairs(Wp, UTp, pat.starts, pat.counts, pat.slot, out)
    return out


def reduced_blocks(N_ee: np.ndarray, W: np.ndarray, U: np.ndarray, pat: Pattern):
    """The blocks of ``N_red = N_ee - sum W_a U_b^T`` (both triangles): ``(k, 6, 6)`` blocks
    and their image rows and columns."""
    m = pat.m
    S = pair_sums(W, U, pat)
    r, c = pat.block_row, pat.block_col
    off = r != c
    blocks = np.concatenate([-S, -np.swapaxes(S[off], 1, 2)])
    diag = np.flatnonzero(~off)
    blocks[diag] += N_ee[r[diag]]
    rows = np.concatenate([r, c[off]])
    cols = np.concatenate([c, r[off]])
    # images without observations keep their (prior-only) diagonal block
    lone = np.setdiff1d(np.arange(m), r[diag])
    if len(lone):
        blocks = np.concatenate([blocks, N_ee[lone]])
        rows = np.concatenate([rows, lone])
        cols = np.concatenate([cols, lone])
    return blocks, rows, cols


@numba.njit(cache=True, nogil=True)
def _point_sums(W, Qb, starts, counts, slot, out):  # pragma: no cover - compiled (checked against a dense inverse)
    M = np.empty((6, 3))
    k = 0
    for p in range(len(starts)):
        s0 = starts[p]
        L = counts[p]
        for x in range(L):
            a = s0 + x
            for y in range(x, L):
                b = s0 + y
                q = slot[k]
                k += 1
                for r in range(6):
                    for c in range(3):
                        acc = 0.0
                        for s in range(6):
                            acc += Qb[q, r, s] * W[b, s, c]
                        M[r, c] = acc
                for r in range(3):
                    for c in range(3):
                        t = 0.0
                        for s in range(6):
                            t += W[a, s, r] * M[s, c]
                        out[p, r, c] += t
                        if x != y:
                            out[p, c, r] += t


def point_cofactors(W: np.ndarray, N_pp_inv: np.ndarray, Q_blocks: np.ndarray, pat: Pattern) -> np.ndarray:
    """``Q_pp = N_pp^-1 + N_pp^-1 N_pe Q_ee N_ep N_pp^-1`` per point, ``(p, 3, 3)``: the sum
    over the point's pairs of observations of ``W_a^T Q_ee(image a, image b) W_b``
    (``W = N_ep N_pp^-1``). ``Q_blocks (s, 6, 6)``: the blocks of ``Q_ee`` at ``pat``'s image
    pairs (``block_row``, ``block_col``), all the sum reads."""
    out = np.array(N_pp_inv, dtype=float)
    if pat.pairs:
        Wp = np.ascontiguousarray(W[pat.order], dtype=float)
        Qb = np.ascontiguousarray(Q_blocks, dtype=float)
        _point_sums(Wp, Qb, pat.starts, pat.counts, pat.slot, out)
    return out
