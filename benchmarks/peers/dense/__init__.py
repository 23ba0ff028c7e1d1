"""``uavbench peer sgm DIR``: a dense baseline of ours, named as a baseline in every table: OpenCV's
semi-global matching on rectified neighbouring pairs with the AT's adjusted orientations, fused
into a DSM, a true orthophoto and a point cloud, then scored against the truth products
(docs/products.md, "The dense baseline"). COLMAP's patch-match stereo needs CUDA (Debian's COLMAP
3.8 and pycolmap here have none) and no other CPU multi-view stereo installs from the registries
this project reaches, so this is the dense pipeline that runs here.

- :mod:`.stereo`: one pair: rectification (a common rotation, the baseline as the new x axis),
  SGBM disparity, back-projection to frame w;
- :mod:`.fusion`: per-pair rasters fused by the median into the DSM; the orthophoto from the most
  nadir image of each cell; the cloud;
- :mod:`.run`: the pairs, the tasks, the files and the scores.
"""
