"""GCP-free aerial triangulation (paper A, section 3).

Modules, one concept each:

- :mod:`.collinearity` — eq. (1) and its analytic Jacobians.
- :mod:`.intersection` — least-squares intersection of image rays (section 3.3) and
  direct georeferencing.
- :mod:`.problem` — the block (observations, EO priors) and the configuration.
- :mod:`.normal` — normal equations (eqs. 8-9), Schur reduction (eqs. 10-13), the
  reduced solve (band or sparse) and back-substitution.
- :mod:`.bundle` — the adjustment: Gauss-Newton / Levenberg-Marquardt iterations,
  robust reweighting, outlier rejection and a-posteriori statistics.
- :mod:`.synthetic` — the paper's injected-noise block (regular ground grid, 5 x 5
  image points per image).
- :mod:`.inputs` — blocks from a matched dataset (rendered tie points).
"""
