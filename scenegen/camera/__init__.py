"""The camera's signal chain, one module per stage: the lens (``optics``: PSF, vignetting,
distortion), the motion over the exposure (``motion_blur``), the exposure control
(``exposure``), the EMVA 1288 image sensor (``sensor``) and the colour filter array
(``cfa``: RGGB mosaic, demosaicing, white balance). The camera's geometric model is
``scenegen.geometry.camera``; the chain is run per frame by ``scenegen.frame``."""
