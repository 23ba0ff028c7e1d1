"""OPK exterior-orientation files, as photogrammetry packages (Pix4D, Metashape, MicMac)
read and write them: one image per line, whitespace or comma separated, ``#`` comments::

    # image X_m Y_m Z_m omega_deg phi_deg kappa_deg sigma_X_m sigma_Y_m sigma_Z_m ...
    000000.png -344.407 2.488 197.175 2.165 1.109 2.719 2.25 2.25 2.25 2.0 2.0 2.0

X Y Z: projection centre in the map frame w (local ENU, m). omega phi kappa (deg):
``C_wp = Rx(omega) Ry(phi) Rz(kappa)`` with p the photogrammetric camera axes (x right,
y up, z back, opposite the view) — the Pix4D / Metashape definition. The six accuracy
columns are optional when reading.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scenegen.errors import DatasetError
from scenegen.io import dataset as ds
from scenegen.io.records import read_text

HEADER = (
    "# image X_m Y_m Z_m omega_deg phi_deg kappa_deg "
    "sigma_X_m sigma_Y_m sigma_Z_m sigma_omega_deg sigma_phi_deg sigma_kappa_deg"
)


def opk_text(names, eo, sigma=None) -> str:
    """``eo`` (n, 6): X Y Z (m), omega phi kappa (rad); ``sigma`` (n, 6) the same units, or None."""
    eo = np.asarray(eo, dtype=float)
    if eo.ndim != 2 or eo.shape[1] != 6 or len(eo) != len(names):
        raise ValueError(f"eo: expected ({len(names)}, 6), got {eo.shape}")
    lines = [HEADER]
    for k, n in enumerate(names):
        if any(c.isspace() for c in n) or "," in n:
            raise ValueError(f"names: image name {n!r} holds whitespace or a comma")
        v = [*eo[k, :3], *np.degrees(eo[k, 3:])]
        if sigma is not None:
            v += [*sigma[k, :3], *np.degrees(sigma[k, 3:])]
        lines.append(" ".join([n] + [repr(float(x)) for x in v]))
    return "\n".join(lines) + "\n"


def write_opk(path, names, eo, sigma=None) -> None:
    ds.atomic_write_text(Path(path), opk_text(names, eo, sigma))


def read_opk(path) -> tuple[list[str], np.ndarray, np.ndarray | None]:
    """Names, EO (n, 6) in m and rad, accuracies (n, 6) in m and rad if every line has them."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    names, rows, sig = [], [], []
    line_of: dict[str, int] = {}
    for no, ln in enumerate(read_text(path, "an OPK file").splitlines(), 1):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        f = s.replace(",", " ").split()
        if len(f) not in (7, 13):
            raise DatasetError(f"{path}:{no}: expected 7 or 13 fields (image X Y Z omega phi kappa [6 accuracies]), "
                               f"got {len(f)}")  # fmt: skip
        try:
            v = [float(x) for x in f[1:]]
        except ValueError:
            if not rows:  # a header line without '#'
                continue
            raise DatasetError(f"{path}:{no}: not a number in {s[:60]!r}") from None
        if not all(math.isfinite(x) for x in v):
            raise DatasetError(f"{path}:{no}: a value is not finite")
        if f[0] in line_of:
            raise DatasetError(f"{path}:{no}: image {f[0]} again (first at line {line_of[f[0]]})")
        line_of[f[0]] = no
        names.append(f[0])
        rows.append(v[:6])
        sig.append(v[6:] if len(v) == 12 else None)
    if not rows:
        raise DatasetError(f"{path}: no image lines")
    eo = np.array(rows)
    eo[:, 3:] = np.radians(eo[:, 3:])
    if any(s is None for s in sig):
        return names, eo, None
    sg = np.array(sig)
    sg[:, 3:] = np.radians(sg[:, 3:])
    return names, eo, sg
