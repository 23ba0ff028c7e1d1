"""Wind in the tree crowns: every crown sways between exposures, and the truth follows.

A tree is a cantilever, its stem, loaded by the drag of its crown at the crown's centre,
height ``L`` above the ground:

- drag ``F = ½ ρ C_d A U²`` (air 1.2 kg/m³; ``C_d`` = 0.4, the drag coefficient of tree
  crowns at moderate wind speeds once they streamline, 0.3-0.5 in wind-tunnel and winching
  studies of whole crowns, Mayhead 1973, Vollsinger et al. 2005; ``A`` the crown's frontal
  area, ``π r r_z`` of its ellipsoid; ``U`` the wind speed at the crowns);
- stiffness ``k = 3 E I / L³`` of a stem of diameter ``d`` (``I = π d⁴ / 64``), green wood
  ``E`` = 8 GPa (green softwoods and hardwoods: 6-12 GPa, USDA Wood Handbook, table 5-3),
  ``d`` from the tree's height by a slenderness ``H / d`` = 70 (forest trees 60-100,
  open-grown ones less);
- mean deflection of the crown ``δ = F / k``, always down-wind, and a fluctuating part of RMS
  ``2 I_u δ`` (drag goes with ``U²``, so its fluctuation is twice the turbulence intensity
  ``I_u`` = σ_u / U = 0.4 at canopy height, Raupach et al. 1996, Finnigan 2000), along the
  wind and ``CROSSWIND`` = 0.6 of it across;
- the sway is narrow-band at the tree's first natural frequency
  ``f₀ = (1 / 2π) √(k / (M + 0.24 m L))`` (crown mass ``M`` at the load point, the stem's mass
  ``m L`` with its cantilever share 0.24; green wood 900 kg/m³, crown 0.35 of the stem's
  mass): 0.3-0.9 Hz for our 8-20 m trees, the range field studies of conifers and broadleaves
  report (Moore & Maguire 2004: 0.1-1 Hz), with damping ratio ``ζ`` = 0.1; it is drawn as
  ``N_MODES`` sinusoids spread over the resonance's half-power band ``f₀ (1 ± ζ)`` with
  seeded phases, so a crown's position is a function of the seed and the time only (a frame
  renders the same on any worker and after any resume).

The crown's vertices move with the stem's deflection line under a load at ``L``:
``y(z) = δ (z/L)² (3 − z/L) / 2`` below it and straight on above (slope ``1.5 δ / L``), so the
top of a crown leans further than its base. Over paper A's trees (tops 8-19 m, f₀ 0.29-0.93
Hz) the crown tops move by 5 cm RMS (median; 3-7 cm, 5-95 %) at 3 m/s (``survey``) and by
37 cm (19-52 cm) at 8 m/s (``hard``, Beaufort 4-5: "small trees begin to sway"): 1.7 and
12 pixels at paper A's 3 cm GSD, around a mean lean down-wind of the same size (the same in
every frame, so it does not show as motion).

What stays still: the crowns' shadows baked into the ground textures (at the rest position,
a few centimetres off under ``survey``), leaves (no flutter), stems (not drawn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fbm import hash_unit

AIR_DENSITY = 1.2  # kg/m^3
CROWN_DRAG = 0.4  # drag coefficient of a streamlined crown
WOOD_E_PA = 8.0e9  # modulus of elasticity of green wood (Pa)
SLENDERNESS = 70.0  # tree height over stem diameter
TURBULENCE = 0.4  # sigma_u / U at canopy height
CROSSWIND = 0.6  # crosswind sway over along-wind sway
WOOD_DENSITY = 900.0  # green wood (kg/m^3)
CROWN_MASS = 0.35  # crown mass over stem mass
DAMPING = 0.1  # damping ratio of the first mode
N_MODES = 6  # sinusoids per axis that make a crown's narrow-band sway


@dataclass(frozen=True)
class Wind:
    """The wind at the crowns: speed (m/s) and the azimuth it blows *towards* (rad, clockwise
    from north), plus the salt of the crowns' seeded phases."""

    speed_mps: float
    towards_rad: float
    salt: int

    @property
    def direction_w(self) -> np.ndarray:
        """Unit horizontal vector (2,) the wind blows towards, in w (x east, y north)."""
        return np.array([math.sin(self.towards_rad), math.cos(self.towards_rad)])


@dataclass(frozen=True)
class Sway:
    """The sway of n crowns: mean deflection (n, 2) m, RMS of the fluctuation along and across
    the wind (n, 2) m, frequencies (n, N_MODES) Hz and phases (n, 2, N_MODES) rad."""

    mean_w: np.ndarray
    rms: np.ndarray
    along_w: np.ndarray  # (2,) unit, down-wind
    freq_hz: np.ndarray
    phase: np.ndarray

    def offset(self, t_s: float) -> np.ndarray:
        """Horizontal deflection (n, 2) in w (m) of each crown's centre at time ``t_s``."""
        arg = 2 * np.pi * self.freq_hz[:, None, :] * t_s + self.phase  # (n, 2, K)
        unit = np.sqrt(2.0 / N_MODES) * np.sin(arg).sum(axis=2)  # unit-variance along, across
        across_w = np.array([-self.along_w[1], self.along_w[0]])
        fl = self.rms * unit
        return self.mean_w + fl[:, :1] * self.along_w + fl[:, 1:] * across_w


def stem_diameter_m(height_m) -> np.ndarray:
    return np.asarray(height_m, dtype=float) / SLENDERNESS


def crown_sway(wind: Wind, A, B, load_height_m, top_height_m, radius_m, rz_m) -> Sway:
    """The sway (:class:`Sway`) of crowns with lattice indices ``A, B`` (their seeded phases),
    centre ``load_height_m`` and top ``top_height_m`` above the ground, semi-axes ``radius_m``
    (horizontal) and ``rz_m`` (vertical), all (n,) arrays."""
    L = np.asarray(load_height_m, dtype=float)
    d = stem_diameter_m(top_height_m)
    I = np.pi * d**4 / 64  # noqa: E741 - the second moment of area
    k = 3 * WOOD_E_PA * I / L**3
    F = 0.5 * AIR_DENSITY * CROWN_DRAG * np.pi * np.asarray(radius_m) * np.asarray(rz_m) * wind.speed_mps**2
    delta = F / k
    stem_mass = WOOD_DENSITY * np.pi * d**2 / 4 * np.asarray(top_height_m)
    f0 = np.sqrt(k / (CROWN_MASS * stem_mass + 0.24 * stem_mass * L / np.asarray(top_height_m))) / (2 * np.pi)
    along = wind.direction_w
    spread = (np.arange(N_MODES) + 0.5) / N_MODES * 2 - 1  # -1..1 over the half-power band
    freq = f0[:, None] * (1 + DAMPING * spread[None, :])
    phase = np.stack(
        [2 * np.pi * hash_unit(A, B, wind.salt + 11 * q + m)[..., None] for q in range(2) for m in range(N_MODES)],
        axis=-1,
    ).reshape(len(L), 2, N_MODES)
    rms = np.column_stack([2 * TURBULENCE * delta, CROSSWIND * 2 * TURBULENCE * delta])
    return Sway(delta[:, None] * along[None, :], rms, along, freq, phase)


def deflection_shape(z_over_L) -> np.ndarray:
    """The deflection line of a cantilever loaded at ``L``, relative to the deflection there:
    ``(z/L)² (3 - z/L) / 2`` up to ``L``, straight on above it (0 at the foot, 1 at ``L``)."""
    u = np.clip(np.asarray(z_over_L, dtype=float), 0.0, None)
    return np.where(u <= 1.0, u**2 * (3 - u) / 2, 1.0 + 1.5 * (u - 1.0))


@dataclass(frozen=True)
class SwayingPart:
    """What moves in a mesh part: the crown of each vertex (k,), its weight along the
    deflection line (k,), and the crowns' sway."""

    crown: np.ndarray
    weight: np.ndarray
    sway: Sway

    def vertices_at(self, rest: np.ndarray, t_s: float) -> np.ndarray:
        """The part's vertices (k, 3) at time ``t_s`` from their rest positions."""
        off = self.sway.offset(t_s)[self.crown] * self.weight[:, None]
        out = np.array(rest, dtype=np.float64, copy=True)
        out[:, :2] += off
        return out
