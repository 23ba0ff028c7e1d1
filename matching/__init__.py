"""matching: tie points and landmark detections from the rendered images, each with its true error.

Stages (all in :func:`matching.pipeline.match_dataset`): features per image (OpenCV SIFT,
ORB or AKAZE, grid-bucketed, cached), pairs from the *measured* GPS/IMU exterior
orientation (predicted footprint overlap), matching (ratio test, mutual check, RANSAC on
the essential matrix of the known camera), tracks (union-find, conflicts dropped, a
minimum length, an optional evenly spread cap per image), ArUco landmark detections, and
the truth of every observation from the rendered depth and the true poses. The
estimators read ``tiepoints.csv`` and ``landmarks.csv``; only scoring reads the
``*_truth.csv`` files. Pixel coordinates follow OpenCV (top-left pixel centre at (0, 0));
photo coordinates are in mm from the principal point with x right and y up (frame p).
File formats: ``docs/matching.md``.
"""
