"""The dataset on disk: atomic writes, the manifest, and a validating reader.

Layout and file formats: ``docs/dataset.md``. Every file is written to a temporary
name in its folder and renamed into place, so a killed run leaves whole files only;
``manifest.json`` is written last and lists the sha256 of every other file, so its
presence means the dataset is complete.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import cv2
import numpy as np

from .errors import DatasetError

FORMAT = "uavbench-dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


# ----------------------------------------------------------------------------- writing


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def json_text(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n"


def csv_text(
    header: list[str], rows: np.ndarray, first: list[str] | None = None, int_cols: tuple[int, ...] = ()
) -> str:
    """CSV with a header line; numbers as Python's shortest round-trip repr, the
    columns ``int_cols`` (indices into ``rows``) as integers."""
    lines = [",".join(header)]
    for k, row in enumerate(np.asarray(rows, dtype=float)):
        vals = [str(int(v)) if i in int_cols else repr(float(v)) for i, v in enumerate(row)]
        lines.append(",".join(([first[k]] if first is not None else []) + vals))
    return "\n".join(lines) + "\n"


def encode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover
        raise DatasetError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if im is None:
        raise DatasetError("not a PNG image")
    return im[..., ::-1].copy()


def write_depth_exr(path: Path, depth: np.ndarray) -> None:
    """float32 z-depth (m) as a single-channel ``Z`` OpenEXR (ZIP), atomically."""
    import OpenEXR

    d = np.ascontiguousarray(depth, dtype=np.float32)
    header = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        "comment": "Z = z-depth along the optical axis (m), inf where no surface",
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.exr")
    with OpenEXR.File(header, {"Z": d}) as f:
        f.write(str(tmp))
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_depth_exr(path: Path) -> np.ndarray:
    import OpenEXR

    try:
        with OpenEXR.File(str(path)) as f:
            return np.array(f.channels()["Z"].pixels, dtype=np.float32)
    except Exception as e:
        raise DatasetError(f"{path}: not a depth EXR with a Z channel ({e})") from None


def read_csv(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    """Header, first column (names) and the numeric columns ``(rows, k)`` of one of our CSV files."""
    lines = Path(path).read_text().splitlines()
    if not lines:
        raise DatasetError(f"{path}: empty; expected a CSV header")
    header = lines[0].split(",")
    names = [ln.split(",", 1)[0] for ln in lines[1:]]
    vals = np.array([[float(v) for v in ln.split(",")[1:]] for ln in lines[1:]]).reshape(len(names), -1)
    return header, names, vals


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ----------------------------------------------------------------------------- reading


def safe_path(root: Path, rel: str) -> Path:
    """``root / rel``, refusing absolute paths, ``..`` and links that leave ``root``."""
    if not isinstance(rel, str) or not rel or rel.startswith(("/", "\\")) or ":" in rel:
        raise DatasetError(f"manifest: path {rel!r} is not a relative path inside the dataset")
    parts = Path(rel).parts
    if any(p in ("..", ".") for p in parts):
        raise DatasetError(f"manifest: path {rel!r} leaves the dataset folder")
    root_r = Path(root).resolve()
    full = (root_r / rel).resolve()
    if root_r != full and root_r not in full.parents:
        raise DatasetError(f"manifest: path {rel!r} resolves outside the dataset folder")
    return full


_SCHEMA = {
    "format": str,
    "format_version": int,
    "scenario": dict,
    "seed": int,
    "versions": dict,
    "frames": int,
    "files": dict,
}


class Dataset:
    """A complete dataset folder, validated on opening.

    ``verify=True`` recomputes every file's sha256 against the manifest.
    """

    def __init__(self, root, verify: bool = True):
        self.root = Path(root)
        mpath = self.root / MANIFEST
        if not mpath.is_file():
            raise DatasetError(f"{self.root}: no {MANIFEST} (not a dataset, or its generation has not finished)")
        try:
            m = json.loads(mpath.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(f"{mpath}: not valid JSON ({e})") from None
        for key, typ in _SCHEMA.items():
            if not isinstance(m.get(key), typ):
                raise DatasetError(f"{mpath}: field {key!r} must be {typ.__name__}, got {type(m.get(key)).__name__}")
        if m["format"] != FORMAT or m["format_version"] != FORMAT_VERSION:
            raise DatasetError(
                f"{mpath}: format {m['format']!r} v{m['format_version']}, expected {FORMAT!r} v{FORMAT_VERSION}"
            )
        for rel, entry in m["files"].items():
            p = safe_path(self.root, rel)
            if (
                not isinstance(entry, dict)
                or not isinstance(entry.get("sha256"), str)
                or not isinstance(entry.get("bytes"), int)
            ):
                raise DatasetError(f"{mpath}: files[{rel!r}] must hold sha256 and bytes")
            if not p.is_file():
                raise DatasetError(f"{self.root}: {rel} is listed in the manifest but missing")
            if p.stat().st_size != entry["bytes"]:
                raise DatasetError(f"{self.root}: {rel} has {p.stat().st_size} bytes, manifest says {entry['bytes']}")
            if verify and sha256_file(p) != entry["sha256"]:
                raise DatasetError(f"{self.root}: {rel} does not match its sha256 in the manifest")
        self.manifest = m

    def path(self, rel: str) -> Path:
        if rel not in self.manifest["files"]:
            raise DatasetError(f"{self.root}: {rel} is not part of this dataset")
        return safe_path(self.root, rel)

    def json(self, rel: str):
        return json.loads(self.path(rel).read_text())

    def csv(self, rel: str) -> tuple[list[str], list[str], np.ndarray]:
        """Header, first column (names) and the numeric columns of one of the dataset's CSV files."""
        return read_csv(self.path(rel))

    def eo(self, rel: str) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray | None]:
        """An exterior-orientation table (``eo/true.csv``, ``eo/measured.csv``): image names,
        exposure times ``(n,)`` s, EO ``(n, 6)`` X Y Z (m) omega phi kappa (rad), and the
        sigmas ``(n, 6)`` in the same units where the table has them (else None)."""
        head, names, v = self.csv(rel)
        eo = np.column_stack([v[:, 1:4], np.radians(v[:, 4:7])])
        sig = None
        if "sigma_X_m" in head:
            c = head.index("sigma_X_m") - 1
            sig = np.column_stack([v[:, c : c + 3], np.radians(v[:, c + 3 : c + 6])])
        return names, v[:, 0], eo, sig

    @property
    def frames(self) -> int:
        return self.manifest["frames"]

    def image(self, k: int) -> np.ndarray:
        return decode_png(self.path(f"images/{k:06d}.png").read_bytes())

    def depth(self, k: int) -> np.ndarray:
        return read_depth_exr(self.path(f"depth/{k:06d}.exr"))
