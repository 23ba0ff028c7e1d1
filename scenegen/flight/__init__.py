"""The flight and its navigation sensors: the continuous true trajectory (``trajectory``),
the flight plans of the papers (``flights``: strips, the figure-eight) and the GPS/IMU
measurement models (``gps_imu``)."""
