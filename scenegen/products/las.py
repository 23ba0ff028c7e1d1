"""Point clouds: the truth cloud's LAS 1.4 writer and the one reader of the clouds the scorer
takes (LAS/LAZ through laspy, PLY through trimesh).

**Writing** (:class:`LasWriter`): LAS 1.4, point data format 7 (x, y, z, RGB, the ASPRS class of
:mod:`.classes`), coordinates stored at 1 mm (scale 0.001, offsets at the block's south-west
corner), the CRS as an OGC WKT VLR (laspy ``add_crs``), the heights in the DSM's datum. Points go
to a temporary file chunk by chunk and the file is renamed when whole.

**Reading** (:func:`read_points`): ``(n, 3)`` float64 in the truth CRS and datum and the points'
classes where the file has them. Refused in one line: scale factors coarser than
:data:`MAX_SCALE_M` (they lose the centimetres the tolerances need), no CRS and none named
(``--crs``; a PLY never has one), a CRS the truth's cannot be reached from, a non-finite
coordinate, no point.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..io.dataset import temporary_path

MAX_SCALE_M = 0.01  # coarser LAS scale factors lose the centimetres the 2 cm tolerance needs
SCALE_M = 0.001


class LasWriter:
    def __init__(self, path: Path, epsg: int, offset: tuple[float, float, float], description: str):
        import laspy
        from pyproj import CRS

        self.path = Path(path)
        self._tmp = temporary_path(self.path)
        hdr = laspy.LasHeader(point_format=7, version="1.4")
        hdr.scales = np.array([SCALE_M] * 3)
        hdr.offsets = np.asarray(offset, float)
        hdr.add_crs(CRS.from_epsg(epsg))
        hdr.system_identifier = "uavbench truth"[:32]
        hdr.generating_software = description[:32]
        self._header = hdr
        self._fh = open(self._tmp, "wb")
        self._w = laspy.open(self._fh, mode="w", header=hdr, closefd=False)
        self.count = 0

    def write(self, xyz: np.ndarray, rgb: np.ndarray, cls: np.ndarray) -> None:
        import laspy

        if not len(xyz):
            return
        p = laspy.ScaleAwarePointRecord.zeros(len(xyz), header=self._header)
        p.x, p.y, p.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        c = rgb.astype(np.uint16) * 257  # 8 to 16 bits, 255 -> 65535
        p.red, p.green, p.blue = c[:, 0], c[:, 1], c[:, 2]
        p.classification = cls.astype(np.uint8)
        self._w.write_points(p)
        self.count += len(xyz)

    def close(self) -> None:
        self._w.close()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        try:
            self._w.close()
        except Exception:  # noqa: BLE001 - an abort after a failure: the temporary goes either way
            pass
        self._fh.close()
        if self._tmp.exists():
            self._tmp.unlink()


def _transformer(path: Path, src_crs, epsg: int):
    from pyproj import CRS, Transformer

    dst = CRS.from_epsg(epsg)
    if src_crs is None:
        raise DatasetError(f"{path}: has no CRS; give the one it is in (--crs EPSG:NNNN)")
    try:
        src = CRS.from_user_input(src_crs)
    except Exception as e:  # pyproj's CRSError
        raise DatasetError(f"{path}: CRS {str(src_crs)[:60]!r} is not one pyproj reads ({e})") from None
    h = src.sub_crs_list[0] if src.is_compound else src
    if not h.is_projected and not h.is_geographic:
        raise DatasetError(f"{path}: its CRS {src.name!r} is neither projected nor geographic")
    z_scale = 1.0
    units = [a.unit_name.lower() for a in src.axis_info]
    if len(units) >= 3:  # a compound or 3-D CRS says its heights' unit
        z_scale = 0.3048 if "foot" in units[2] and "us" not in units[2] else 1200 / 3937 if "foot" in units[2] else 1.0
    elif h.is_projected and units and "foot" in units[0]:
        z_scale = 0.3048 if "us" not in units[0] else 1200 / 3937  # heights taken in the CRS's unit
    if src == dst or h == dst:
        return None, z_scale
    return Transformer.from_crs(h, dst, always_xy=True), z_scale


def read_points(path, epsg: int, crs: str | None = None, chunk: int = 5_000_000):
    """``(xyz (n, 3), classes (n,) uint8 or None)`` of a LAS/LAZ or PLY file in EPSG ``epsg``
    (module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")
    ext = path.suffix.lower()
    if ext in (".las", ".laz"):
        xyz, cls, src_crs = _read_las(path, chunk)
    elif ext == ".ply":
        xyz, cls, src_crs = _read_ply(path), None, None
    else:
        raise DatasetError(f"{path}: expected a .las, .laz or .ply point cloud")
    if crs:
        src_crs = crs
    if not len(xyz):
        raise DatasetError(f"{path}: holds no point")
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DatasetError(f"{path}: point {k} has a non-finite coordinate ({bad.sum()} of {len(xyz)} points)")
    tr, z_scale = _transformer(path, src_crs, epsg)
    if tr is not None:
        x, y = tr.transform(xyz[:, 0], xyz[:, 1])
        xyz = np.column_stack([x, y, xyz[:, 2]])
        if not np.isfinite(xyz).all():
            raise DatasetError(f"{path}: its points do not transform into EPSG:{epsg}")
    if z_scale != 1.0:
        xyz[:, 2] *= z_scale
    return xyz, cls


def _read_las(path: Path, chunk: int):
    import laspy
    from laspy.errors import LaspyException

    try:
        with laspy.open(path) as r:
            h = r.header
            scales = np.asarray(h.scales, float)
            if np.any(scales > MAX_SCALE_M) or np.any(scales <= 0):
                raise DatasetError(
                    f"{path}: scale factors {' '.join(f'{s:g}' for s in scales)} m: coarser than "
                    f"{MAX_SCALE_M:g} m, they lose the centimetres (write it with 0.001)"
                )
            try:
                src_crs = h.parse_crs()
            except Exception:  # a damaged or unknown CRS record: treated as none
                src_crs = None
            n = h.point_count
            xyz = np.empty((n, 3))
            cls = np.empty(n, np.uint8)
            k = 0
            for pts in r.chunk_iterator(chunk):
                m = len(pts)
                xyz[k : k + m, 0], xyz[k : k + m, 1], xyz[k : k + m, 2] = pts.x, pts.y, pts.z
                cls[k : k + m] = pts.classification
                k += m
            if k != n:
                raise DatasetError(f"{path}: header says {n} points, the file holds {k}")
    except (LaspyException, ValueError, OSError) as e:
        raise DatasetError(f"{path}: not a LAS file laspy reads ({str(e).splitlines()[0][:120]})") from None
    return xyz, cls, src_crs


def _read_ply(path: Path) -> np.ndarray:
    import trimesh

    try:
        geom = trimesh.load(path, file_type="ply", process=False)
    except Exception as e:  # trimesh raises many kinds on a damaged file
        why = str(e).splitlines()[0][:120] if str(e) else type(e).__name__
        raise DatasetError(f"{path}: not a PLY file trimesh reads ({why})") from None
    v = getattr(geom, "vertices", None)
    if v is None:
        raise DatasetError(f"{path}: holds no vertex element")
    return np.asarray(v, dtype=np.float64)
