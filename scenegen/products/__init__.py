"""The survey's truth products: DSM, DTM, true orthophoto, class and land-cover rasters
(cloud-optimised GeoTIFF) and the classified point cloud (LAS 1.4), in the dataset's projected
CRS (docs/products.md).

- :mod:`.grid`: the north-up raster grid over the block and the local map from it to frame w;
- :mod:`.classes`: the ASPRS class codes of the world's surfaces;
- :mod:`.tiles`: one window of the products, drawn by the orthographic pass;
- :mod:`.geotiff`: the GeoTIFF writer (tiled, then COG) and the validated raster reader;
- :mod:`.las`: the LAS 1.4 writer and the validated LAS / PLY point reader;
- :mod:`.truth`: ``uavbench truth DIR``: every product of a dataset, streamed tile by tile.
"""
