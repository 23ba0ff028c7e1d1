"""The one place that converts between camera-axis conventions and pose encodings.

Frames (see the package docstring): ``c`` OpenCV/COLMAP (x right, y down, z forward),
``g`` OpenGL/pyrender (x right, y up, z back), ``p`` photogrammetric (same axes as g),
``v`` paper B (x optical axis, y right, z down), ``b`` body FRD, ``w`` map ENU,
``a`` NED at the anchor.
"""

from __future__ import annotations

import numpy as np

from .rotations import C_wp_from_opk, opk_from_C_wp

#: OpenGL camera axes in OpenCV axes: flip y and z.
C_cg = np.diag([1.0, -1.0, -1.0])
#: photogrammetric image space in OpenGL axes: identical.
C_gp = np.eye(3)
#: photogrammetric image space in OpenCV axes.
C_cp = C_cg @ C_gp
#: paper B camera axes in OpenCV axes: v_x = c_z (optical axis), v_y = c_x, v_z = c_y.
C_cv = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
#: NED at the anchor in ENU map axes.
C_wa = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

#: Camera mountings (C_bc, OpenCV camera in body FRD).
#: ``nadir``: optical axis along body z (down), image x (the long side) along body x
#: (forward), image y (down in the image) along body y (right): the top of the image
#: points to the left wing. ``forward``: paper B's ``C_c^b = I`` for its frame v, i.e.
#: the optical axis along the nose: ``C_bc = C_bv @ C_vc = C_cv.T``.
MOUNTS = {
    "nadir": np.eye(3),
    "forward": C_cv.T.copy(),
}


def C_wc_from_opk(opk) -> np.ndarray:
    """OpenCV camera-to-map rotation from omega-phi-kappa (rad), ``(..., 3) -> (..., 3, 3)``."""
    return C_wp_from_opk(opk) @ C_cp.T


def opk_from_C_wc(C_wc) -> np.ndarray:
    """omega-phi-kappa (rad) of an OpenCV camera-to-map rotation."""
    return opk_from_C_wp(np.asarray(C_wc) @ C_cp)


def gl_pose_from_cv(C_wc, pos_w) -> np.ndarray:
    """4x4 camera-to-world pose with OpenGL axes (what pyrender takes), ``(..., 4, 4)``."""
    C_wc = np.asarray(C_wc, dtype=float)
    pos_w = np.asarray(pos_w, dtype=float)
    T = np.zeros(C_wc.shape[:-2] + (4, 4))
    T[..., :3, :3] = C_wc @ C_cg
    T[..., :3, 3] = pos_w
    T[..., 3, 3] = 1.0
    return T


def colmap_from_cv(C_wc, pos_w) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP's world-to-camera pose: ``(C_cw, t_c)`` with ``x_c = C_cw @ x_w + t_c``."""
    C_cw = np.swapaxes(np.asarray(C_wc, dtype=float), -1, -2)
    t_c = -np.einsum("...ij,...j->...i", C_cw, np.asarray(pos_w, dtype=float))
    return C_cw, t_c


def cv_from_colmap(C_cw, t_c) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`colmap_from_cv`: ``(C_wc, pos_w)``."""
    C_wc = np.swapaxes(np.asarray(C_cw, dtype=float), -1, -2)
    pos_w = -np.einsum("...ij,...j->...i", C_wc, np.asarray(t_c, dtype=float))
    return C_wc, pos_w
