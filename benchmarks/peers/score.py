"""Imported poses and points scored against a dataset's truth with our metrics.

``align="none"`` (default): absolute — the estimate is in the map frame w because the GPS
fixes the datum, and is scored as it is. ``align="sim3"``: after the 7-parameter similarity
(scale, rotation, translation; Umeyama 1991, least squares on the projection centres) that
takes the estimate onto the truth — the pipeline's internal accuracy, without its datum
error. Every result says which (``alignment``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenegen.errors import DatasetError
from scenegen.geometry.axes import C_wc_from_opk, opk_from_C_wc
from scenegen.geometry.rotations import angle_between
from scenegen.io import dataset as ds
from scenegen.io.interchange import read_tum

from .. import metrics
from .colmap_model import ColmapModel

ALIGNMENTS = ("none", "sim3")


@dataclass(frozen=True)
class Poses:
    names: list[str]  # (n,) image file names
    C_wc: np.ndarray  # (n, 3, 3) OpenCV camera axes to w
    pos_w: np.ndarray  # (n, 3) projection centres (m)


@dataclass(frozen=True)
class Similarity:
    """``x_target = scale * C @ x_source + t``."""

    scale: float
    C: np.ndarray  # (3, 3)
    t: np.ndarray  # (3,) m

    def points(self, X) -> np.ndarray:
        return self.scale * np.asarray(X, dtype=float) @ self.C.T + self.t

    def poses(self, p: Poses) -> Poses:
        return Poses(p.names, np.einsum("ij,njk->nik", self.C, p.C_wc), self.points(p.pos_w))


def similarity(source, target) -> Similarity:
    """Least-squares similarity taking points ``source`` (n, 3) onto ``target`` (n, 3), n >= 3
    and not collinear (Umeyama 1991)."""
    a, b = np.asarray(source, dtype=float), np.asarray(target, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
        raise ValueError(f"source, target: expected two (n >= 3, 3) arrays, got {a.shape} and {b.shape}")
    ma, mb = a.mean(0), b.mean(0)
    A, B = a - ma, b - mb
    var = np.mean(np.sum(A * A, axis=1))
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))
    if S[1] < 1e-9 * max(S[0], 1e-300):
        raise ValueError("source: the points are collinear; a similarity is not determined")
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    C = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / var)
    return Similarity(s, C, mb - s * C @ ma)


def check_model_size(m: ColmapModel, size: tuple[int, int], path) -> None:
    """Refuse a model whose cameras are not the size of the dataset's images: a model made from
    other images (another dataset's with the same names, or images resized before matching)."""
    w, h = size
    for cid in sorted(set(int(c) for c in m.camera_ids)):
        cam = m.cameras.get(cid)
        if cam is None:
            first = m.names[int(np.flatnonzero(np.asarray(m.camera_ids) == cid)[0])]
            raise DatasetError(
                f"{path}: image {first} (images.txt or images.bin) uses camera {cid}, which the model's cameras "
                f"(cameras.txt or cameras.bin) do not hold"
            )
        if (cam.width_px, cam.height_px) != (w, h):
            raise DatasetError(
                f"{path}: camera {cid} is {cam.width_px} x {cam.height_px} px, the dataset's images are {w} x {h} px"
                " (a model of other images)"
            )


def poses_from_colmap(m: ColmapModel) -> Poses:
    return Poses(list(m.names), m.C_wc, m.pos_w)


def poses_from_opk(names, eo) -> Poses:
    eo = np.asarray(eo, dtype=float)
    return Poses(list(names), C_wc_from_opk(eo[:, 3:]), eo[:, :3].copy())


def poses_from_tum(d: ds.Dataset, path, tol_s: float = 1e-3) -> Poses:
    """A TUM trajectory of the camera (``T_world_cam``, OpenCV axes, map frame w) at the
    exposure times; every pose is matched to the exposure within ``tol_s`` of its timestamp."""
    t, pos, C = read_tum(path)
    names, te, _, _ = d.eo("eo/true.csv")
    j, ok = _nearest(te, t, tol_s)
    if not ok.any():
        raise DatasetError(f"{path}: no timestamp within {tol_s} s of an exposure time of {d.root}")
    return Poses([names[k] for k in j[ok]], C[ok], pos[ok])


def _nearest(t_ref, t, tol_s: float) -> tuple[np.ndarray, np.ndarray]:
    """For every time ``t`` the index of the nearest of the sorted ``t_ref``, and whether it
    lies within ``tol_s``."""
    t_ref = np.asarray(t_ref, dtype=float)
    j = np.clip(np.searchsorted(t_ref, t), 1, len(t_ref) - 1)
    j = np.where(np.abs(t_ref[j - 1] - t) <= np.abs(t_ref[j] - t), j - 1, j)
    return j, np.abs(t_ref[j] - t) <= tol_s


def _truth(d: ds.Dataset):
    names, _, eo, _ = d.eo("eo/true.csv")
    return names, eo


def score_poses(d: ds.Dataset, est: Poses, align: str = "none", source=None) -> tuple[dict, Similarity | None]:
    """EO errors of the images ``est`` holds (matched by name) against the dataset's truth;
    ``source``: the file the estimate was read from, named when it names an image the dataset lacks."""
    names, eo_true = _truth(d)
    try:
        return score_against(names, eo_true, est, align)
    except KeyError as e:
        raise DatasetError(
            f"{source or d.root}: names image {e.args[0]}, which is not one of the images of {d.root}"
        ) from None


def score_against(names, eo_true, est: Poses, align: str = "none") -> tuple[dict, Similarity | None]:
    """EO errors of ``est`` against the true EO ``eo_true`` (n, 6: m, rad) of images ``names``,
    with our metrics; also the similarity applied (``align="sim3"``), else None."""
    if align not in ALIGNMENTS:
        raise ValueError(f"align: expected one of {', '.join(ALIGNMENTS)}, got {align!r}")
    at = {n: k for k, n in enumerate(names)}
    for n in est.names:
        if n not in at:
            raise KeyError(n)
    idx = np.array([at[n] for n in est.names], dtype=int)
    sim = None
    if align == "sim3":
        sim = similarity(est.pos_w, eo_true[idx, :3])
        est = sim.poses(est)
    eo = np.column_stack([est.pos_w, opk_from_C_wc(est.C_wc)])
    e = metrics.eo_errors(eo, eo_true[idx])
    out = {
        "alignment": "absolute (the GPS fixes the datum)" if align == "none" else "after a 7-parameter similarity",
        "eo": metrics.eo_table(e),
        "images_registered": int(len(idx)),
        "images_total": int(len(names)),
    }
    if sim is not None:
        out["similarity"] = {"scale": sim.scale, "rotation_deg": float(np.degrees(angle_between(np.eye(3), sim.C))),
                             "translation_m": sim.t.tolist()}  # fmt: skip
    return out, sim


def true_points(d: ds.Dataset, m: ColmapModel, outlier_px: float = 3.0) -> np.ndarray:
    """The true 3D point (n, 3) of every model point: the rendered depth along the ray of its
    observation nearest the principal point, through the true pose. NaN without depth, and where
    that point reprojects within ``outlier_px`` into fewer than two or fewer than half of the
    point's observations: a feature of no 3D point, not scored (the rule of our AT's score,
    :func:`benchmarks.at.true_point_seen`)."""
    from benchmarks.at import true_point_seen
    from matching.truth import backproject, depth_at, project_w

    cam = d.true_camera()  # the truth is seen through the camera as it flew
    names, eo_true = _truth(d)
    at = {n: k for k, n in enumerate(names)}
    C_true = C_wc_from_opk(eo_true[:, 3:])
    rates = d.true_rates() if cam.readout_s > 0 else None  # a rolling shutter's truth is per line

    def rate(k):
        return None if rates is None else rates[k]

    row = {int(i): k for k, i in enumerate(m.image_ids)}
    best_img = np.full(len(m.point_ids), -1)
    best_uv = np.zeros((len(m.point_ids), 2))
    best_r = np.full(len(m.point_ids), np.inf)
    for p, tr in enumerate(m.tracks):
        for img_id, k2 in tr:
            r = row.get(int(img_id))
            if r is None:
                continue
            uv = m.xy_px[r][k2] - 0.5  # COLMAP -> OpenCV pixels
            dist = np.hypot(uv[0] - cam.cx_px, uv[1] - cam.cy_px)
            if dist < best_r[p]:
                best_r[p], best_img[p], best_uv[p] = dist, r, uv
    X = np.full((len(m.point_ids), 3), np.nan)
    for r in np.unique(best_img[best_img >= 0]):
        sel = np.nonzero(best_img == r)[0]
        k = at.get(m.names[r])
        if k is None or f"depth/{k:06d}.exr" not in d.manifest["files"]:
            continue
        z = depth_at(d.depth(k), best_uv[sel])
        X[sel] = backproject(cam, C_true[k], eo_true[k, :3], best_uv[sel], z, rate(k))
    obs = [(p, row[int(i)], k2) for p, tr in enumerate(m.tracks) for i, k2 in tr if int(i) in row]
    if not obs:
        return X
    pt, r_of, k2_of = (np.array(c) for c in zip(*obs))
    outlier = np.ones(len(pt), dtype=bool)  # an observation the truth does not reach misses it
    for r in np.unique(r_of):
        k = at.get(m.names[r])
        sel = np.nonzero((r_of == r) & np.isfinite(X[pt, 0]))[0]
        if k is None or not len(sel):
            continue
        uv = np.array([m.xy_px[r][j] for j in k2_of[sel]]) - 0.5
        pr = project_w(cam, C_true[k], eo_true[k, :3], X[pt[sel]], rate(k))
        outlier[sel] = np.linalg.norm(pr - uv, axis=1) > outlier_px
    X[~true_point_seen(pt, outlier, np.arange(len(X)))] = np.nan
    return X


def score_points(d: ds.Dataset, m: ColmapModel, sim: Similarity | None = None) -> dict:
    """Ground-point errors of the model's points against :func:`true_points`."""
    X_true = true_points(d, m)
    X = sim.points(m.X_w) if sim is not None else m.X_w
    ok = np.isfinite(X_true[:, 0])
    e = X - X_true
    n_obs = np.array([len(t) for t in m.tracks], dtype=int)
    long = ok & (n_obs >= 3)
    return {
        "gp": metrics.gp_table(e[ok]),
        "gp_3plus": metrics.gp_table(e[long]),  # points seen in 3 or more images (a usual filter)
        "gp_median_abs_m": {
            a: float(np.median(np.abs(e[ok, i]))) if ok.any() else None for i, a in enumerate(metrics.GP_AXES)
        },  # fmt: skip
        "points": int(len(X)),
        "points_with_truth": int(ok.sum()),
        "points_3plus": int(long.sum()),
    }


KINDS = ("colmap", "opk", "tum", "tum-body")


def score_tum_body(d: ds.Dataset, path, tol_s: float = 1e-3) -> dict:
    """A TUM trajectory of the body (``T_world_body``, FRD axes, map frame w), e.g. another INS
    or VIO, scored like our navigation: N E D and roll pitch yaw errors at its timestamps
    (each matched to the truth sample within ``tol_s``), mean, variance and RMSE per axis."""
    from estimators.nav.inputs import anchor_of
    from scenegen.geometry.rotations import rpy_from_C_nb

    from ..nav import nav_errors, stats, truth_of

    t, pos_w, C_wb = read_tum(path)
    truth = truth_of(d)
    j, ok = _nearest(truth[0], t, tol_s)
    if not ok.any():
        raise DatasetError(f"{path}: no timestamp within {tol_s} s of the dataset's truth samples")
    a = anchor_of(d)
    lla = a.lla_from_w(pos_w[ok])
    C_nb = np.swapaxes(a.C_wn(lla), -1, -2) @ C_wb[ok]
    e = nav_errors(lla[:, 0], lla[:, 1], lla[:, 2], rpy_from_C_nb(C_nb), truth, j[ok])
    return {
        "alignment": "absolute",
        "navigation": stats(e),
        "position_rmse_m": float(np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))),
        "epochs": int(ok.sum()),
        "epochs_total": int(len(t)),
    }


def score_file(root, kind: str, path, align: str = "none") -> dict:
    """Score a result file against dataset ``root``: a COLMAP model folder (poses and points),
    an OPK file, a TUM camera trajectory (poses at the exposure times), or a TUM body
    trajectory (``tum-body``: navigation metrics)."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    from .colmap_model import read_model
    from .opk import read_opk

    d = ds.Dataset(root)
    if kind == "colmap":
        m = read_model(path)
        check_model_size(m, d.image_size(), path)
        out, sim = score_poses(d, poses_from_colmap(m), align, path)
        return out | score_points(d, m, sim) | {"input": f"COLMAP model {path}"}
    if kind == "tum-body":
        if align != "none":
            raise ValueError("align: a body trajectory is scored absolute only")
        return score_tum_body(d, path) | {"input": f"TUM body trajectory {path}"}
    if kind == "opk":
        names, eo, _ = read_opk(path)
        return score_poses(d, poses_from_opk(names, eo), align, path)[0] | {"input": f"OPK {path}"}
    return score_poses(d, poses_from_tum(d, path), align, path)[0] | {"input": f"TUM {path}"}
