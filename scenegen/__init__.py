"""scenegen: rendered UAV image blocks and flights with exact ground truth.

Frames (one letter each; a vector in frame a is ``v_a``, a rotation taking
b-coordinates into a is ``C_ab`` so chains cancel: ``C_wc = C_wb @ C_bc``):

- ``e``  ECEF (WGS-84).
- ``w``  local map frame: east-north-up tangent plane at the scenario's geodetic
  anchor (lat, lon, h). Earth-fixed. All scene geometry, ground points, markers and
  photogrammetric exterior orientation (EO) live here. Unit: metre.
- ``n``  local-level north-east-down frame at the vehicle's *current* geodetic
  position (the navigation frame of the INS). ``a`` is the NED frame at the anchor.
- ``b``  body frame: x forward, y right, z down (FRD).
- ``c``  OpenCV / COLMAP camera: x right in the image, y down, z along the optical axis.
- ``g``  OpenGL / pyrender camera: x right, y up, z backwards (looks along -z).
- ``p``  photogrammetric image space of the collinearity equation (paper A, eq. 1):
  x along the image's x (right), y up, z towards the projection centre; same axes as g.
- ``v``  paper B camera frame: x along the optical axis, y right, z down in the
  focal plane.
- ``i``  image pixels, OpenCV convention: u right, v down, the centre of the top-left
  pixel is (0, 0). COLMAP puts that centre at (0.5, 0.5); the COLMAP export adds 0.5.

Angles: omega-phi-kappa (OPK) give ``C_wp = Rx(omega) @ Ry(phi) @ Rz(kappa)``;
paper A's R of eq. (1) is ``C_pw = C_wp.T`` (ground to camera). Roll-pitch-yaw give
``C_nb = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (Z-Y-X, paper B eq. 3).
Quaternions are Hamilton, scalar first, and named ``q_wxyz``.

Units: SI and radians inside; names ending in ``_deg``, ``_px``, ``_mm``, ``_ns`` say
otherwise. File formats state their units in their headers (see docs/dataset.md).
"""

__version__ = "0.1.0"
