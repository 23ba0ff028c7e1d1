"""``uavbench score DIR --ortho F.tif``: a pipeline's orthophoto against the true orthophoto.

The file is warped onto the truth grid (bilinear) and both are cut into tiles of
:data:`TILE_CELLS` cells; on every tile that both cover whole and that has texture (the truth's
grey standard deviation at least :data:`MIN_STD_DN`; both covering :data:`MIN_COVER` of it, the
cells either lacks set to the tile's mean), OpenCV's phase correlation (a Hanning window,
sub-pixel peak) gives the shift of the pipeline's image against the truth, kept when its peak's
response is at least :data:`MIN_RESPONSE`. Shifts are planimetric errors in metres (east, north:
where the pipeline shows a point, minus where it is). Reported: the tiles measured, the mean shift
(the systematic part), the RMSE of the radial shift and CE90, the 90 % quantile of the radial
shifts (the circular error at 90 %; the empirical quantile, not the normal-theory factor).
Phase correlation is blind to brightness and contrast, so a pipeline's tone (its camera chain,
its blending) does not count as error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scenegen.errors import DatasetError
from scenegen.products.geotiff import open_raster, read_window, warped
from scenegen.products.truth import Products

TILE_CELLS = 256
MIN_STD_DN = 4.0
MIN_RESPONSE = 0.1
MIN_COVER = 0.9  # a tile is measured where both cover this share of it


@dataclass(frozen=True)
class OrthoScore:
    input: str
    tiles_total: int  # tiles of the block both cover (MIN_COVER)
    tiles_measured: int
    centres_en: np.ndarray  # (n, 2) m: the measured tiles' centres
    shifts_en: np.ndarray  # (n, 2) m: east, north
    mean_shift_m: tuple[float, float]
    rmse_radial_m: float
    ce90_m: float
    gsd_m: float  # the truth grid's cell

    def to_dict(self) -> dict:
        return {"input": self.input, "tiles_total": self.tiles_total, "tiles_measured": self.tiles_measured,
                "mean_shift_e_m": self.mean_shift_m[0], "mean_shift_n_m": self.mean_shift_m[1],
                "rmse_radial_m": self.rmse_radial_m, "ce90_m": self.ce90_m, "gsd_m": self.gsd_m}  # fmt: skip


def grey(rgb: np.ndarray) -> np.ndarray:
    """BT.601 luma of ``(3, h, w)`` or ``(h, w, 3)`` RGB, float32."""
    a = np.asarray(rgb, np.float32)
    if a.shape[0] == 3 and a.ndim == 3:
        a = np.moveaxis(a, 0, 2)
    return a[..., 0] * 0.299 + a[..., 1] * 0.587 + a[..., 2] * 0.114


def tile_shift(truth: np.ndarray, image: np.ndarray, refinements: int = 2) -> tuple[float, float, float]:
    """``(dx, dy, response)``: ``image``'s content is ``truth``'s moved by (dx, dy) pixels (x right,
    y down), by phase correlation with a Hanning window. OpenCV's sub-pixel peak (a centroid) is
    biased towards whole pixels by up to 0.15 px away from zero shift and is unbiased at zero, so
    the image is moved back by the estimate (bicubic) and correlated again, ``refinements`` times;
    the response is the first correlation's."""
    win = cv2.createHanningWindow(truth.shape[::-1], cv2.CV_32F)
    t, im = np.float32(truth), np.float32(image)
    (dx, dy), resp = cv2.phaseCorrelate(t, im, win)
    for _ in range(refinements):
        back = cv2.warpAffine(im, np.float32([[1, 0, -dx], [0, 1, -dy]]), im.shape[::-1], flags=cv2.INTER_CUBIC,
                              borderMode=cv2.BORDER_REFLECT)  # fmt: skip
        (rx, ry), _ = cv2.phaseCorrelate(t, back, win)
        dx, dy = dx + rx, dy + ry
    return float(dx), float(dy), float(resp)


def score_ortho(pr: Products, path, crs: str | None = None) -> OrthoScore:
    import rasterio
    from rasterio.windows import Window

    g = pr.grid
    info = open_raster(path, g, crs, heights=False)
    if info.count < 3:
        raise DatasetError(f"{path}: {info.count} band(s); an orthophoto has 3 (RGB) or 4 (RGBA)")
    T = TILE_CELLS
    centres, shifts = [], []
    total = 0
    with rasterio.open(pr.path("ortho.tif")) as tor, warped(info, g) as vrt:
        for r0, c0, rows, cols in g.windows(2048):
            win = Window(c0, r0, cols, rows)
            t_rgba = tor.read(window=win)
            t_ok = t_rgba[3] > 0
            if not t_ok.any():
                continue
            bands = [read_window(vrt, b, r0, c0, rows, cols) for b in (1, 2, 3)]
            p_ok = ~np.any([np.ma.getmaskarray(b) for b in bands], axis=0)
            tg = grey(t_rgba[:3])
            pg = grey(np.stack([b.filled(0) for b in bands]))
            for a in range(0, rows - T + 1, T):
                for b in range(0, cols - T + 1, T):
                    both = t_ok[a : a + T, b : b + T] & p_ok[a : a + T, b : b + T]
                    if both.mean() < MIN_COVER:
                        continue
                    total += 1
                    tt, pp = tg[a : a + T, b : b + T].copy(), pg[a : a + T, b : b + T].copy()
                    for x in (tt, pp):  # the few cells either lacks: the tile's mean (no edge for the FFT)
                        x[~both] = x[both].mean()
                    if tt.std() < MIN_STD_DN or pp.std() < MIN_STD_DN:
                        continue
                    dx, dy, resp = tile_shift(tt, pp)
                    if resp < MIN_RESPONSE or max(abs(dx), abs(dy)) > T / 4:
                        continue
                    e, n = g.centres(r0 + a, c0 + b, T, T)
                    centres.append([0.5 * (e[0] + e[-1]), 0.5 * (n[0] + n[-1])])
                    shifts.append([dx * g.gsd_m, -dy * g.gsd_m])
    if total == 0:
        raise DatasetError(f"{path}: covers {100 * MIN_COVER:g} % of no {T} x {T}-cell tile of the block "
                           "(nodata or outside)")  # fmt: skip
    if not shifts:
        raise DatasetError(f"{path}: no tile of the {total} it covers matched the true orthophoto "
                           f"(phase-correlation response < {MIN_RESPONSE}): not this block's orthophoto?")  # fmt: skip
    s = np.array(shifts)
    r = np.hypot(s[:, 0], s[:, 1])
    return OrthoScore(str(path), total, len(s), np.array(centres), s, (float(s[:, 0].mean()), float(s[:, 1].mean())),
                      float(np.sqrt(np.mean(r**2))), float(np.quantile(r, 0.9)), g.gsd_m)  # fmt: skip


def shift_plot(s: OrthoScore, out: Path) -> None:
    """The shift vectors over the block, magnified to be seen."""
    from ..plots import _figure, _save

    plt, fig, ax = _figure(figsize=(10, 8))
    c, v = s.centres_en, s.shifts_en
    span = float(max(np.ptp(c[:, 0]), np.ptp(c[:, 1]), 1.0))
    mag = float(np.quantile(np.hypot(v[:, 0], v[:, 1]), 0.9)) or s.gsd_m
    scale = 0.05 * span / mag
    ax.quiver(c[:, 0] - c[:, 0].min(), c[:, 1] - c[:, 1].min(), v[:, 0] * scale, v[:, 1] * scale, angles="xy",
              scale_units="xy", scale=1.0, color="tab:red", width=0.002)  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("east from the westmost tile (m)")
    ax.set_ylabel("north from the southmost tile (m)")
    ax.set_title(f"{Path(s.input).name}: orthophoto shift per {TILE_CELLS}-cell tile, x{scale:.0f}\n"
                 f"mean ({s.mean_shift_m[0]:+.3f}, {s.mean_shift_m[1]:+.3f}) m, CE90 {s.ce90_m:.3f} m, "
                 f"{s.tiles_measured} of {s.tiles_total} tiles", fontsize=9)  # fmt: skip
    _save(plt, fig, out)
