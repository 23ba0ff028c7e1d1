"""Other people's pipelines on our datasets: exports in the formats they read, imports of
their results, scoring exactly like ours, and COLMAP (pycolmap) as the first peer.

- :mod:`.colmap_model` — COLMAP sparse models (text or binary) read into arrays;
- :mod:`.opk` — OPK exterior-orientation files (image, X Y Z, omega phi kappa, accuracies);
- :mod:`.export` — a dataset as COLMAP, OPK, EuRoC/ASL and TUM;
- :mod:`.score` — imported poses and points against the truth: absolute (the GPS fixes the
  datum), or after a 7-parameter similarity to the truth, always labelled;
- :mod:`.colmap_run` — ``uavbench peer colmap DIR``: COLMAP's own features, matching and
  incremental mapping with GPS position priors, scored beside our AT.

Frames and conventions are the dataset's (docs/dataset.md): map frame ``w`` (local ENU, m),
OpenCV camera axes ``c``, photogrammetric camera axes ``p`` for omega-phi-kappa.
"""
