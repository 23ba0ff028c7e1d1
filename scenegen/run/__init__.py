"""Where and how the work runs: task executors (``parallel``: a local process pool or a Dask
cluster), progress lines (``progress``), a worker's reused frame memory (``heap``) and the
tile textures shared by the render workers (``tile_cache``)."""
