"""The dataset on disk: the verified reader and atomic writers (``dataset``), the
interchange formats for other programs (``interchange``: COLMAP, TUM, EuRoC) and the image
storage (``storage``: PNG through libdeflate, JPEG)."""
