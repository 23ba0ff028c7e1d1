"""Geometry the simulator and the estimators share: rotations and angle conventions
(``rotations``), the fixed axes between frames (``axes``: camera mounts, OpenCV/OpenGL/
photogrammetric camera axes, ENU/NED), the WGS-84 earth and the local map frame (``earth``)
and the camera model (``camera``: pinhole, distortion, projection). Besides ``scenegen.io``
and ``scenegen.errors`` this is all that ``estimators/`` imports from scenegen."""
