"""The camera's attitude as the drone-survey XMP tags give it: yaw, pitch and roll of the camera
(gimbal) in local north-east-down, in the convention ODM's reader (``opendm/photo.py``) and
Pix4D's ``Camera:`` namespace use for makes other than DJI:

- yaw: the direction the *top of the image* points, degrees clockwise from north (0: north,
  90: east);
- pitch: 0 when the camera looks straight down (nadir), +90 when it looks level, forward;
- roll: about the image's up axis; + tilts the view to the image's left (the aircraft's
  right-wing-down roll, for a camera whose image top points along the nose).

As a rotation: ``C_nc = Rz(yaw) Ry(pitch) Rx(roll) @ C_bc`` with ``C_bc`` the camera in a body
whose x is the image's top, y its right and z the optical axis (down at zero pitch): the
OpenCV camera (x right, y down, z forward) in that body is ``[[0, -1, 0], [1, 0, 0], [0, 0, 1]]``.
This is ODM's ``cbb`` (its image frame x right, y up, z back) times the flip from OpenCV to it.
(DJI's ``drone-dji:GimbalPitchDegree`` has -90 at nadir; ODM adds 90 only for DJI and Hasselblad
makes, so these files carry the ``Camera:`` tags, not DJI's.)
"""

from __future__ import annotations

import numpy as np

from ..geometry.earth import C_en
from ..geometry.rotations import C_nb_from_rpy, rpy_from_C_nb

#: the OpenCV camera in the image-top-forward body of the yaw/pitch/roll convention
C_BC_YPR = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def ypr_from_C_nc(C_nc) -> np.ndarray:
    """(yaw, pitch, roll) in degrees, yaw in [0, 360), of OpenCV-camera-to-NED rotations
    ``(..., 3, 3) -> (..., 3)``."""
    rpy = np.degrees(rpy_from_C_nb(np.asarray(C_nc, float) @ C_BC_YPR.T))
    return np.stack([np.mod(rpy[..., 2], 360.0), rpy[..., 1], rpy[..., 0]], axis=-1)


def C_nc_from_ypr(ypr_deg) -> np.ndarray:
    """Inverse of :func:`ypr_from_C_nc`."""
    y = np.radians(np.asarray(ypr_deg, float))
    return C_nb_from_rpy(np.stack([y[..., 2], y[..., 1], y[..., 0]], axis=-1)) @ C_BC_YPR


def ypr_from_C_wc(C_wc, C_ew, lat_rad, lon_rad) -> np.ndarray:
    """Yaw, pitch, roll (deg) of OpenCV cameras given in the map frame w (``C_ew``: w to ECEF), each
    in the NED of its own position (lat, lon in rad): north at the image, not at the anchor."""
    C_ne = np.swapaxes(C_en(np.asarray(lat_rad, float), np.asarray(lon_rad, float)), -1, -2)
    return ypr_from_C_nc(C_ne @ C_ew @ np.asarray(C_wc, float))
