"""estimators: what is scored against the rendered truth.

- :mod:`estimators.at` — GCP-free aerial triangulation (paper A): bundle block
  adjustment of image observations with the GPS/IMU exterior orientation as weighted
  direct observations.
- :mod:`estimators.nav` — INS/vision integrated navigation (paper B): strapdown
  mechanisation, landmark resection with DOP, 15-state error-state Kalman filter.

Frames, angle conventions and units are those of :mod:`scenegen` (its package
docstring): ``w`` map ENU, ``n`` NED local level, ``b`` body FRD, ``c`` OpenCV camera,
``p`` photogrammetric image space (eq. 1 of paper A), ``v`` paper B's camera. SI units
and radians inside; ``_deg``, ``_px``, ``_mm`` suffixes where a name says otherwise.

Estimators read only what a real system would have (images' observations, measured
EO, IMU, GPS, landmark survey); the truth is read by :mod:`benchmarks` for scoring.
"""
