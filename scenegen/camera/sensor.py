"""The image sensor: the EMVA 1288 linear camera model, one function per stage.

Signal chain (units in the names), as in the EMVA 1288 standard and its reference code:

    reflectance -> irradiance on the sensor (W/m^2; f-number, lens transmission, vignetting)
    -> photons per pixel (exposure time, pixel area, wavelength)
    -> electrons (quantum efficiency; Poisson shot noise; PRNU)
    -> + dark current (Poisson) + DSNU (fixed) + read noise (Gaussian)
    -> clip at the full well
    -> digital numbers (system gain K DN/e-, black level, ADC bits; rounding)

Mean and variance follow ``mu_y = K (mu_e + mu_d) + black`` and
``sigma_y^2 = K^2 (sigma_d^2 + mu_e) + 1/12`` (the photon-transfer line: slope K,
intercept the dark variance), which the tests check on flat fields.

A scaled camera (``camera.downscale`` b) stands for the full sensor binned b x b: full
well, dark current and DSNU scale with b^2, read noise with b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

H_PLANCK = 6.62607015e-34  # J s
C_LIGHT = 299_792_458.0  # m/s
BANDWIDTH_NM = 100.0  # effective bandwidth of one colour channel (nm)
LENS_TRANSMISSION = 0.9


@dataclass(frozen=True)
class SensorSpec:
    """EMVA 1288 figures of one sensor (per pixel)."""

    name: str
    pixel_pitch_m: float  # the pitch these figures are for (m)
    qe: tuple[float, float, float]  # quantum efficiency of the R, G, B channels (fraction)
    full_well_e: float  # saturation capacity (e-)
    dark_noise_e: float  # temporal dark (read) noise (e- rms)
    dark_current_e_s: float  # dark current (e-/s)
    dsnu_e: float  # dark signal non-uniformity (e- rms, fixed per pixel)
    prnu: float  # photo-response non-uniformity (fraction rms, fixed per pixel)
    adc_bits: int = 12
    black_dn: float = 64.0  # black level (DN)

    @property
    def dynamic_range_db(self) -> float:
        return 20 * math.log10(self.full_well_e / self.dark_noise_e)

    def base_gain(self) -> float:
        """System gain K (DN/e-) at 0 dB: the full well fills the ADC range above black."""
        return (2**self.adc_bits - 1 - self.black_dn) / self.full_well_e


SENSORS = {
    # Sony IMX250/IMX264 class (3.45 um): vendors' EMVA 1288 sheets (see scenegen.realism)
    "gd155000c-17mm": SensorSpec("IMX264-class", 3.45e-6, (0.52, 0.64, 0.50), 10_500.0, 2.3, 3.0, 1.0, 0.005),
    # paper B's 8 um sensor: assumed (full well by pixel area, higher read noise, QE 55 % green)
    "paper-b-vision": SensorSpec("assumed-8um", 8e-6, (0.45, 0.55, 0.42), 56_000.0, 5.0, 10.0, 2.0, 0.007),
}


def sensor_for(preset: str, pixel_pitch_m: float) -> SensorSpec:
    """The sensor of a camera preset at ``pixel_pitch_m`` (binned if the camera is scaled)."""
    s = SENSORS[preset]
    b2 = (pixel_pitch_m / s.pixel_pitch_m) ** 2
    if abs(b2 - 1) < 1e-9:
        return s
    return replace(
        s,
        name=f"{s.name} binned {math.sqrt(b2):g}x",
        pixel_pitch_m=pixel_pitch_m,
        full_well_e=s.full_well_e * b2,
        dark_noise_e=s.dark_noise_e * math.sqrt(b2),
        dark_current_e_s=s.dark_current_e_s * b2,
        dsnu_e=s.dsnu_e * math.sqrt(b2),
    )


def sensor_irradiance_w_m2(reflectance, irradiance_w_m2_nm: float, f_number: float, relative_illumination=1.0):
    """Irradiance on the sensor (W/m^2) in one channel's band: a Lambertian surface of
    ``reflectance`` under ``irradiance_w_m2_nm`` has radiance ``rho E / pi``; the image
    irradiance is ``pi L T / (4 N^2)`` times the relative illumination (vignetting)."""
    E = irradiance_w_m2_nm * BANDWIDTH_NM
    return np.asarray(reflectance) * E * LENS_TRANSMISSION / (4 * f_number**2) * relative_illumination


def photons(irradiance_w_m2, pixel_pitch_m: float, exposure_s: float, wavelength_m) -> np.ndarray:
    """Mean photons per pixel: energy on the pixel area over the exposure / photon energy."""
    return np.asarray(irradiance_w_m2) * pixel_pitch_m**2 * exposure_s / (H_PLANCK * C_LIGHT / np.asarray(wavelength_m))


def electrons(mean_photons, qe, prnu_map, rng: np.random.Generator) -> np.ndarray:
    """Photo-electrons: ``Poisson(qe * photons)`` times the fixed PRNU map (1 + deviation)."""
    mean_e = np.asarray(mean_photons) * qe * prnu_map
    return rng.poisson(np.maximum(mean_e, 0.0)).astype(np.float32)


def dark(shape, spec: SensorSpec, exposure_s: float, dsnu_map, rng: np.random.Generator) -> np.ndarray:
    """Dark signal: Poisson dark current, the fixed DSNU offsets and Gaussian read noise (e-)."""
    current = rng.poisson(spec.dark_current_e_s * exposure_s, size=shape).astype(np.float32)
    read = rng.standard_normal(shape, dtype=np.float32) * np.float32(spec.dark_noise_e)
    return current + dsnu_map + read


def saturate(e, spec: SensorSpec) -> np.ndarray:
    return np.clip(e, 0.0, spec.full_well_e)


def digitise(e, spec: SensorSpec, gain_db: float) -> np.ndarray:
    """Digital numbers (uint16): ``round(black + K e)`` clipped to the ADC's range."""
    K = spec.base_gain() * 10 ** (gain_db / 20)
    dn = np.rint(spec.black_dn + K * np.asarray(e, dtype=np.float32))
    return np.clip(dn, 0, 2**spec.adc_bits - 1).astype(np.uint16)


def fixed_patterns(shape, spec: SensorSpec, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The camera's PRNU gain map (1 + N(0, prnu)) and DSNU offset map (N(0, dsnu) e-),
    drawn once per camera from its own generator: the same in every frame."""
    prnu = (1.0 + rng.standard_normal(shape, dtype=np.float32) * np.float32(spec.prnu)).astype(np.float32)
    dsnu = (rng.standard_normal(shape, dtype=np.float32) * np.float32(spec.dsnu_e)).astype(np.float32)
    return prnu, dsnu


def capture(
    mean_photons, qe, spec: SensorSpec, exposure_s: float, gain_db: float, fpn, rng: np.random.Generator
) -> np.ndarray:
    """The whole chain from mean photons per pixel (same shape as the FPN maps) to DN."""
    prnu, dsnu = fpn
    e = electrons(mean_photons, qe, prnu, rng) + dark(np.shape(mean_photons), spec, exposure_s, dsnu, rng)
    return digitise(saturate(e, spec), spec, gain_db)


def capture_mean(mean_photons, qe, spec: SensorSpec, exposure_s: float, gain_db: float) -> np.ndarray:
    """The chain without its noise: each pixel's expected electrons (``qe`` times the photons
    plus the mean dark current; no shot, read or dark-current noise, no PRNU or DSNU), clipped
    at the full well and digitised as :func:`capture` does. The same exposure, gain and ADC:
    what the ablation's noise-only row leaves when the noise terms are taken away."""
    e = np.asarray(mean_photons, dtype=np.float32) * np.asarray(qe, np.float32)
    e = e + np.float32(spec.dark_current_e_s * exposure_s)
    return digitise(saturate(e, spec), spec, gain_db)
