"""A frame's files in a dataset: their names, the write of one frame (image, depth, cause mask)
and its completion record, which says the frame is complete and which a resumed render checks."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from . import dataset as ds
from . import storage
from .records import read_json


def frame_name(k: int) -> str:
    return f"{k:06d}"


@dataclass(frozen=True)
class FrameFormat:
    """How a dataset stores a frame: the image's extension, format and JPEG quality, and the
    depth's EXR compression."""

    extension: str  # ".png" or ".jpg"
    image_format: str
    jpeg_quality: int
    depth_compression: str

    def image_name(self, k: int) -> str:
        """File name of frame k's image (``NNNNNN.png`` or ``.jpg``)."""
        return frame_name(k) + self.extension


FRAME_FOLDERS = ("images", "depth", "masks", "frames")  # where write_frame writes


def dataset_folders(root: Path, meta) -> list[Path]:
    """Every folder a render writes files into (the root, the metadata files' folders and
    :data:`FRAME_FOLDERS`): where its killed writers' temporaries can be."""
    return [root, *(root / Path(rel).parent for rel in meta), *(root / f for f in FRAME_FOLDERS)]


def frame_record_path(root: Path, k: int) -> Path:
    return root / "frames" / f"{frame_name(k)}.json"


FRAME_RECORD = {"files": {"*": str}, "?metadata": bool}  # frames/NNNNNN.json, as write_frame makes it


def frame_done(root: Path, k: int, needs: tuple[str, ...] = (), metadata: bool = False) -> dict | None:
    """The completion record of frame k if it exists, its files match it and it has the
    files ``needs`` (relative paths: a mask the scenario now asks for) and (``metadata``) an
    image with its EXIF/XMP (a frame of an older render has none: it is rendered again), else None."""
    rec = frame_record_path(root, k)
    if not rec.is_file():
        return None
    try:
        r = read_json(rec, FRAME_RECORD)
    except DatasetError:
        return None  # a damaged record: the frame is rendered again
    ok = all((root / rel).is_file() and ds.sha256_file(root / rel) == h for rel, h in r["files"].items())
    ok = ok and all(rel in r["files"] for rel in needs) and (r.get("metadata") is True or not metadata)
    return r if ok else None


def write_frame(
    root: Path, fmt: FrameFormat, k: int, rgb: np.ndarray, depth: np.ndarray | None, camera: dict | None = None,
    mask: np.ndarray | None = None, tag=None,
) -> dict:  # fmt: skip
    """The frame's image, (unless None) depth and cause mask, then its completion record
    (with ``camera``: the frame's exposure time and gain, when the sensor is simulated).
    ``tag(data) -> data``: the image file's bytes with its EXIF/XMP (:class:`FlightTags`)."""
    img_rel, dep_rel = f"images/{fmt.image_name(k)}", f"depth/{frame_name(k)}.exr"
    data = storage.encode(rgb, fmt.image_format, fmt.jpeg_quality)
    ds.atomic_write_bytes(root / img_rel, data if tag is None else tag(data))
    files = {img_rel: ds.sha256_file(root / img_rel)}
    if depth is not None:
        ds.write_depth_exr(root / dep_rel, depth, fmt.depth_compression)
        files[dep_rel] = ds.sha256_file(root / dep_rel)
    if mask is not None:
        mask_rel = f"masks/{frame_name(k)}.png"
        ds.atomic_write_bytes(root / mask_rel, storage.encode_grey_png(mask))
        files[mask_rel] = ds.sha256_file(root / mask_rel)
    rec = {"frame": k, "files": files, **({"camera": camera} if camera else {}), **({"metadata": True} if tag else {})}
    ds.atomic_write_text(frame_record_path(root, k), ds.json_text(rec))
    return rec
