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
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from . import storage
from .records import NUM, read_json, read_text

FORMAT = "uavbench-dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


# ----------------------------------------------------------------------------- writing


TEMPORARY_TAG = "uavbench"  # in every temporary file name our writers make, so no one else's file matches
_TEMPORARY = re.compile(rf"^\.(?P<name>.+)\.(?P<pid>\d+)\.{TEMPORARY_TAG}\.tmp(?P<ext>\.exr|\.npy)?$")


def temporary_path(path: Path, ext: str = "") -> Path:
    """The temporary name an atomic writer of this process writes ``path`` under before the
    rename: ``.NAME.PID.uavbench.tmp`` in the same folder (``ext``: ``.exr`` or ``.npy``, for
    writers that choose their format by the name's ending)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{TEMPORARY_TAG}.tmp{ext}")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(path)
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def process_alive(pid: int) -> bool:
    """True if process ``pid`` runs. A zombie (killed, not yet reaped by its parent) is dead:
    it writes nothing more. Killed pool workers are reparented to the system's init, which
    may reap them late (1-2 s seen in a Firecracker VM) or never (a Docker container without
    ``--init``); seen as alive, their temporary files and tile locks outlived them."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process: it exists
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return not Path("/proc/self/stat").is_file()  # reaped meanwhile; or no /proc: trust the signal
    return stat[stat.rindex(")") + 2] not in "ZX"  # the state field follows the command's ")"


def temporary_pid(name: str) -> int | None:
    """The writer's PID in one of our atomic writers' temporary file names
    (:func:`temporary_path`), or None if ``name`` is not one."""
    m = _TEMPORARY.match(name)
    return int(m.group("pid")) if m else None


def is_temporary(name: str) -> bool:
    """True if ``name`` is a temporary file name of our atomic writers (:func:`temporary_path`)."""
    return _TEMPORARY.match(name) is not None


def remove_stale_temporaries(*folders) -> int:
    """Remove the temporary files our atomic writers leave in ``folders`` when their process is
    killed between write and rename, if that PID is no longer alive (:func:`process_alive`): a
    writer still running keeps its file. Only the folders named are looked in, not their
    subfolders, and only names of :func:`temporary_path`'s form (with its tag) are touched,
    so a user's ``.notes.123.tmp`` is never ours to remove. Returns how many were removed."""
    n = 0
    for folder in dict.fromkeys(Path(f) for f in folders):
        if not folder.is_dir() or folder.is_symlink():
            continue
        for p in folder.iterdir():
            pid = temporary_pid(p.name)
            if pid is None or pid == os.getpid() or process_alive(pid) or not p.is_file() or p.is_symlink():
                continue
            p.unlink(missing_ok=True)
            n += 1
    return n


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def disk_shortfall(folder: Path, frame_bytes: float, frames_left: int) -> str | None:
    """One line saying that ``frames_left`` frames of ``frame_bytes`` each will not fit on the
    file system holding ``folder`` (None when they fit, or the free space cannot be read). A
    warning, not a refusal: the sizes vary from frame to frame, and a full disk stops a render
    with one line that says to free space and resume."""
    need = frame_bytes * frames_left
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return None
    if need <= free:
        return None
    return (
        f"render: {folder}: the {frames_left} frames left need about {need / 1e9:.1f} GB "
        f"({frame_bytes / 1e6:.1f} MB each, from the frames written so far), and its file system "
        f"has {free / 1e9:.1f} GB free; the render will stop when the disk is full (resumable). "
        f'JPEG storage ([realism] image_format = "jpeg") takes about a fifth of PNG\'s, '
        f"[render] depth = false drops the depth (docs/throughput.md)"
    )


def json_text(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n"


def csv_text(
    header: list[str], rows: np.ndarray, first: list[str] | None = None, int_cols: tuple[int, ...] = ()
) -> str:
    """CSV with a header line; numbers as Python's shortest round-trip repr, the
    columns ``int_cols`` (indices into ``rows``) as integers."""
    a = np.asarray(rows, dtype=float)
    a = a.reshape(len(a), -1) if a.size else np.zeros((len(a), 0))
    if first is not None and len(first) < len(a):
        raise ValueError(f"csv_text: {len(first)} first fields for {len(a)} rows")
    cols = [iter(first)] if first is not None else []  # each column's fields
    for i in range(a.shape[1]):
        c = a[:, i]
        if i in int_cols:  # str(int(v)): truncated toward zero
            if not np.all(np.abs(c) < 2.0**63):
                raise ValueError(f"csv_text: integer column {i} holds NaN, inf or a value beyond int64")
            cols.append(map(str, c.astype(np.int64).tolist()))
        else:  # repr(float(v)): the shortest round-trip repr
            cols.append(map(repr, c.tolist()))
    body = [",".join(f) for f in zip(*cols)] if cols else [""] * len(a)
    lines = [",".join(header), *body]
    return "\n".join(lines) + "\n"


def encode_png(rgb: np.ndarray) -> bytes:
    """PNG bytes of RGB uint8 (:mod:`scenegen.io.storage`)."""
    return storage.encode(rgb, "png")


def decode_png(data: bytes) -> np.ndarray:
    """RGB uint8 of PNG (or JPEG) bytes (:mod:`scenegen.io.storage`)."""
    return storage.decode(data)


# the depth's compressions (both lossless): ZIP, which every OpenEXR reader has; HTJ2K (OpenEXR
# 3.4's high-throughput JPEG 2000, bit-exact on float32), about a third of ZIP's size and twice
# as fast to write, but unreadable before OpenEXR 3.4 (docs/throughput.md, docs/dataset.md)
DEPTH_COMPRESSION = {"zip": "ZIP_COMPRESSION", "htj2k": "HTJ2K256_COMPRESSION"}


def write_depth_exr(path: Path, depth: np.ndarray, compression: str = "zip") -> None:
    """float32 z-depth (m) as a single-channel ``Z`` OpenEXR, atomically; ``compression`` one
    of :data:`DEPTH_COMPRESSION`."""
    import OpenEXR

    d = np.ascontiguousarray(depth, dtype=np.float32)
    header = {
        "compression": getattr(OpenEXR, DEPTH_COMPRESSION[compression]),
        "type": OpenEXR.scanlineimage,
        "comment": "Z = z-depth along the optical axis (m), inf where no surface",
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(path, ".exr")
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


@dataclass(frozen=True)
class Table:
    """One of our CSV files: its header, the first column (names) and the numeric columns
    ``values (rows, len(header) - 1)``; unpacks as ``header, names, values``. Read columns
    by their header names (:meth:`cols`): a file with its columns reordered reads right."""

    header: list[str]
    names: list[str]
    values: np.ndarray
    path: Path

    def __iter__(self):
        return iter((self.header, self.names, self.values))

    def has(self, column: str) -> bool:
        return column in self.header[1:]

    def col(self, column: str) -> np.ndarray:
        """The numeric column named ``column`` ``(rows,)``."""
        try:
            return self.values[:, self.header.index(column, 1) - 1]
        except ValueError:
            raise DatasetError(f"{self.path}: no column {column!r} (header: {','.join(self.header)})") from None

    def cols(self, *columns: str) -> np.ndarray:
        """The numeric columns named ``columns``, ``(rows, len(columns))``."""
        return np.column_stack([self.col(c) for c in columns]) if columns else self.values[:, :0]


def read_csv(path: Path, finite: bool = True, rows: int | None = None) -> Table:
    """One of our CSV files (a header line, then a name and numbers per line).

    A cell that is not a number, a line with the wrong number of fields, and (``finite``)
    NaN or inf are refused with the file, line and column named; ``rows`` checks the count.
    """
    path = Path(path)
    lines = read_text(path, "a CSV file").splitlines()
    if not lines or not lines[0].strip():
        raise DatasetError(f"{path}: empty; expected a CSV header")
    header = lines[0].split(",")
    body = [ln for ln in lines[1:] if ln.strip()]
    width = len(header)
    fields = np.fromiter((ln.count(",") for ln in body), int, len(body)) + 1
    if np.any(fields != width):
        k = int(np.flatnonzero(fields != width)[0])
        raise DatasetError(f"{path}:{k + 2}: {fields[k]} fields, the header has {width}")
    # one split of the whole body and one conversion (2 x faster than a split per line)
    cells = ",".join(body).split(",") if body else []
    names = cells[0::width]
    del cells[0::width]
    try:
        vals = np.array(cells, dtype=float).reshape(len(body), width - 1)
    except ValueError:
        vals = None
    if vals is None or (finite and not np.all(np.isfinite(vals))):
        for k, f in enumerate(ln.split(",") for ln in body):
            for c, cell in enumerate(f[1:], start=1):
                try:
                    v = float(cell)
                except ValueError:
                    raise DatasetError(f"{path}:{k + 2}: column {header[c]!r}: {cell!r} is not a number") from None
                if finite and not np.isfinite(v):
                    raise DatasetError(f"{path}:{k + 2}: column {header[c]!r}: {cell} (expected a finite number)")
    if rows is not None and len(names) != rows:
        raise DatasetError(f"{path}: {len(names)} rows, expected {rows} (one per image)")
    return Table(header, names, vals, path)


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
    root_r = Path(os.path.realpath(root))  # realpath: a link loop stays a path (Path.resolve raises)
    full = Path(os.path.realpath(root_r / rel))
    if root_r != full and root_r not in full.parents:
        raise DatasetError(f"manifest: path {rel!r} resolves outside the dataset folder")
    return full


MANIFEST_SCHEMA = {
    "format": str,
    "format_version": int,
    "scenario": dict,
    "seed": int,
    "versions": dict,
    "frames": int,
    "files": {"*": {"sha256": str, "bytes": int}},
}


# the dataset's JSON files as their writers make them (scenegen.metadata.metadata_files): a field
# is a type (float: a finite number), a list [type, n] of n of them, or a nested table
JSON_SCHEMAS: dict[str, dict] = {
    "anchor.json": {
        "lat_deg": NUM,
        "lon_deg": NUM,
        "h_m": NUM,
        "?geoid_undulation_m": NUM,
        "?crs": {"epsg": int, "name": str},
    },  # fmt: skip
    "camera.json": {
        "model": dict,
        "C_bc": [[NUM, 3], 3],
        "lever_arm_b_m": [NUM, 3],
        "?true": {"model": dict, "C_bc": [[NUM, 3], 3], "lever_arm_b_m": [NUM, 3]},
    },
    "imu/errors.json": {
        "rate_hz": NUM,
        "accel_bias_b_mps2": [NUM, 3],
        "gyro_bias_b_radps": [NUM, 3],
        "accel_noise_density_mps_rts": NUM,
        "gyro_noise_density_rad_rts": NUM,
        "spec": {
            "accel_bias_mg": NUM,
            "accel_vrw_mps_rthr": NUM,
            "gyro_bias_dph": NUM,
            "gyro_arw_deg_rthr": NUM,
            "align_sigma_deg": [NUM, 3],
        },  # fmt: skip
        "initial_truth": {"lat_deg": NUM, "lon_deg": NUM, "h_m": NUM, "vel_n_mps": [NUM, 3], "rpy_n_deg": [NUM, 3]},
        "initial_ins_rpy_n_deg": [NUM, 3],
    },
    "markers/survey.json": {"dictionary": str, "count": int, "side_m": NUM},
    "scenario.json": {"name": str, "seed": int},
}


VERIFIED = ".verified.json"  # size, mtime and sha256 of files already checked (the fast path)


def _read_verified(root: Path) -> dict:
    """The record of earlier checks, or an empty one where it is missing or damaged (every file
    is then hashed again: the record only ever saves work)."""
    try:
        return read_json(root / VERIFIED, {"*": [(int, str), 3]}, missing={})
    except DatasetError:
        return {}


TRUE_RATES = "eo/true_rates.csv"  # a rolling shutter's truth: every image's motion at its time
TRUE_RATES_COLUMNS = ("vX_mps", "vY_mps", "vZ_mps", "omega_x_radps", "omega_y_radps", "omega_z_radps")


class Dataset:
    """A complete dataset folder, validated on opening.

    ``verify=True`` (the default) checks every file against its sha256 in the manifest. A
    file whose size and modification time match a record of an earlier check
    (``.verified.json`` in the folder, kept beside the manifest, never part of it) is
    trusted without hashing it again, as make and rsync trust timestamps; any edit
    changes the time, and the file is hashed again. ``verify=False`` checks sizes only
    (``--no-verify``).
    """

    def __init__(self, root, verify: bool = True, full: bool = False):
        """``verify``: check every file's sha256 (False: sizes only); ``full``: hash every file
        now, not trusting the size-and-time record of ``.verified.json``. ``hashed`` and
        ``trusted`` say afterwards how many files were hashed now and how many were taken on
        that record."""
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise DatasetError(f"{self.root}: not a folder")
        mpath = self.root / MANIFEST
        if not mpath.is_file():
            raise DatasetError(f"{self.root}: no {MANIFEST} (not a dataset, or its generation has not finished)")
        m = read_json(mpath, MANIFEST_SCHEMA)
        if m["format"] != FORMAT or m["format_version"] != FORMAT_VERSION:
            raise DatasetError(
                f"{mpath}: format {m['format']!r} v{m['format_version']}, expected {FORMAT!r} v{FORMAT_VERSION}"
            )
        known = _read_verified(self.root) if verify and not full else {}
        checked: dict[str, list] = {}
        self.hashed = self.trusted = 0
        for rel, entry in m["files"].items():
            p = safe_path(self.root, rel)
            if not p.is_file():
                raise DatasetError(f"{self.root}: {rel} is listed in the manifest but missing")
            st = p.stat()
            if st.st_size != entry["bytes"]:
                raise DatasetError(f"{self.root}: {rel} has {st.st_size} bytes, manifest says {entry['bytes']}")
            if verify:
                stamp = [st.st_size, st.st_mtime_ns, entry["sha256"]]
                if known.get(rel) == stamp:
                    self.trusted += 1
                else:
                    self.hashed += 1
                    if sha256_file(p) != entry["sha256"]:
                        raise DatasetError(
                            f"{self.root}: {rel} does not match its sha256 in the manifest (changed after rendering)"
                        )
                checked[rel] = stamp
        images = sum(1 for rel in m["files"] if rel.startswith("images/"))
        if images != m["frames"]:
            raise DatasetError(f"{mpath}: field 'frames' is {m['frames']}, but the manifest lists {images} images")
        if verify and checked != (known if not full else _read_verified(self.root)):
            try:
                atomic_write_text(self.root / VERIFIED, json.dumps(checked, sort_keys=True))
            except OSError:  # a read-only dataset: verify in full each time
                pass
        self.manifest = m
        self.verified = verify
        self._size: tuple[int, int] | None = None  # image_size(), once read

    def path(self, rel: str) -> Path:
        if rel not in self.manifest["files"]:
            raise DatasetError(f"{self.root}: {rel} is not part of this dataset")
        return safe_path(self.root, rel)

    def sha256(self, rel: str) -> str:
        """The manifest's sha256 of ``rel`` (verified on opening unless ``verify=False``)."""
        self.path(rel)
        return self.manifest["files"][rel]["sha256"]

    @property
    def content_key(self) -> str:
        """A sha256 over every file of the dataset (its manifest entries): what a cache of
        anything computed from the dataset is keyed by."""
        return hashlib.sha256(json.dumps(self.manifest["files"], sort_keys=True).encode()).hexdigest()

    def json(self, rel: str):
        """The parsed JSON file ``rel``; where :data:`JSON_SCHEMAS` has the file, checked against
        it (shape, types, finite numbers), so a field read from it is there and of its type."""
        return read_json(self.path(rel), JSON_SCHEMAS.get(rel, object))

    def csv(self, rel: str, finite: bool = True, per_image: bool = False) -> Table:
        """One of the dataset's CSV files (:func:`read_csv`); ``per_image``: one row per frame."""
        return read_csv(self.path(rel), finite=finite, rows=self.frames if per_image else None)

    def eo(self, rel: str) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray | None]:
        """An exterior-orientation table (``eo/true.csv``, ``eo/measured.csv``): image names,
        exposure times ``(n,)`` s, EO ``(n, 6)`` X Y Z (m) omega phi kappa (rad), and the
        sigmas ``(n, 6)`` in the same units where the table has them (else None)."""
        t = self.csv(rel, per_image=True)
        row = join_by_name(t, self.image_names())  # frame k's row: the table is joined by name, not position
        t = Table(t.header, [t.names[r] for r in row], t.values[row], t.path)
        eo = np.column_stack([t.cols("X_m", "Y_m", "Z_m"), np.radians(t.cols("omega_deg", "phi_deg", "kappa_deg"))])
        sig = None
        names = ("sigma_X_m", "sigma_Y_m", "sigma_Z_m", "sigma_omega_deg", "sigma_phi_deg", "sigma_kappa_deg")
        have = [n for n in names if t.has(n)]
        if have and len(have) != len(names) or rel == "eo/measured.csv" and not have:
            lack = next(n for n in names if n not in have)
            raise DatasetError(f"{t.path}: no column {lack!r} (the GPS/IMU EO's sigmas are six columns)")
        if t.has("sigma_X_m"):
            sig = np.column_stack(
                [
                    t.cols("sigma_X_m", "sigma_Y_m", "sigma_Z_m"),
                    np.radians(t.cols("sigma_omega_deg", "sigma_phi_deg", "sigma_kappa_deg")),
                ]
            )
            if np.any(sig <= 0):
                raise DatasetError(f"{t.path}: sigma columns must be positive")
        return t.names, t.col("t_s"), eo, sig

    def strips(self, rel: str = "eo/measured.csv") -> np.ndarray:
        """Every frame's strip index ``(n,)`` int from an EO table, frame k's at index k (joined by
        name, as :meth:`eo` joins the rest)."""
        t = self.csv(rel, per_image=True)
        return t.col("strip")[join_by_name(t, self.image_names())].astype(int)

    def true_rates(self) -> np.ndarray:
        """A rolling-shutter camera's true motion at every image's time (``eo/true_rates.csv``),
        ``(n, 6)``: the centre's velocity ``vel_w`` (m/s) and the angular rate ``omega_c`` (rad/s,
        camera axes), frame k's row at index k (joined by name)."""
        t = self.csv(TRUE_RATES, per_image=True)
        row = join_by_name(t, self.image_names())
        cols = t.cols(*TRUE_RATES_COLUMNS)[row]
        if np.any(np.abs(cols[:, :3]) > 1000.0) or np.any(np.abs(cols[:, 3:]) > 100.0):
            raise DatasetError(f"{t.path}: a velocity beyond 1000 m/s or a rate beyond 100 rad/s")
        return cols

    @property
    def frames(self) -> int:
        return self.manifest["frames"]

    @property
    def images_dir(self) -> Path:
        """The folder of the images, for a program that takes a folder (COLMAP, ODM, a copy)."""
        return safe_path(self.root, "images")

    def image_path(self, name: str) -> Path:
        """The file of the image ``name`` (``000007.jpg``), one the manifest lists."""
        return self.path(f"images/{name}")

    def image_names(self) -> list[str]:
        """The image file name of every frame, frame k's at index k (``000007.png``), from the
        manifest; a frame without exactly one image is refused."""
        by_frame: dict[int, list[str]] = {}
        for rel in self.manifest["files"]:
            if rel.startswith("images/"):
                name = rel[len("images/") :]
                stem = name.rsplit(".", 1)[0]
                if not (stem.isdigit() and len(stem) == 6):
                    raise DatasetError(f"{self.root / MANIFEST}: {rel} is not a frame's image (images/NNNNNN.png|jpg)")
                by_frame.setdefault(int(stem), []).append(name)
        out = []
        for k in range(self.frames):
            got = by_frame.get(k, [])
            if len(got) != 1:
                raise DatasetError(f"{self.root / MANIFEST}: frame {k} has {len(got)} images listed, expected 1")
            out.append(got[0])
        return out

    def camera(self):
        """The camera model of ``camera.json`` (a :class:`scenegen.geometry.camera.Camera`) as
        the rig's owner knows it (its calibration certificate: what a pipeline is given),
        validated: one line naming the file and the field."""
        return self._camera_of(self.json("camera.json"), "model")

    def true_camera(self):
        """The camera as it flew (camera.json's ``true.model``; the nominal when the rig has no
        calibration error): what the truth is measured with (docs/calibration.md)."""
        cj = self.json("camera.json")
        nominal = self.camera()
        if not (isinstance(cj, dict) and "true" in cj):
            return nominal
        true = self._camera_of(cj["true"], "true.model")
        if (true.width_px, true.height_px) != (nominal.width_px, nominal.height_px):
            raise DatasetError(
                f"{self.path('camera.json')}: true.model: {true.width_px} x {true.height_px} px, "
                f"but model says {nominal.width_px} x {nominal.height_px} px"
            )
        return true

    def _camera_of(self, cam, where: str):
        from ..geometry.camera import camera_from_dict

        if not isinstance(cam, dict) or "model" not in cam:
            raise DatasetError(f"{self.path('camera.json')}: expected an object with the camera's 'model'")
        try:
            cam = camera_from_dict(cam["model"])
        except ValueError as e:
            raise DatasetError(f"{self.path('camera.json')}: {where}: {e}") from None
        return cam

    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` px of every image and depth map, from ``camera.json`` (read once)."""
        if self._size is None:
            cam = self.camera()
            self._size = (cam.width_px, cam.height_px)
        return self._size

    def _check_size(self, rel: str, shape) -> None:
        w, h = self.image_size()
        if tuple(shape[:2]) != (h, w):
            raise DatasetError(f"{self.root / rel}: {shape[1]} x {shape[0]} px, but camera.json says {w} x {h} px")

    def image(self, k: int) -> np.ndarray:
        """Frame k's image, RGB uint8 (PNG or JPEG), of the camera's size."""
        rel = next((r for r in (f"images/{k:06d}.png", f"images/{k:06d}.jpg") if r in self.manifest["files"]), None)
        if rel is None:
            raise DatasetError(f"{self.root}: no image of frame {k} in the manifest")
        try:
            img = storage.decode(self.path(rel).read_bytes())
        except DatasetError as e:
            raise DatasetError(f"{self.root / rel}: {e}") from None
        self._check_size(rel, img.shape)
        return img

    def depth(self, k: int) -> np.ndarray:
        """Frame k's z-depth (m), ``(h, w)`` float32, of the camera's size."""
        rel = f"depth/{k:06d}.exr"
        z = read_depth_exr(self.path(rel))
        self._check_size(rel, z.shape)
        return z


def join_by_name(t: Table, names: list[str]) -> np.ndarray:
    """The row of table ``t`` for each of ``names``, in that order: a per-image table is joined by
    its first column, never by position. A name given twice, a row for no image and an image
    without a row are refused naming the file and line."""
    first: dict[str, int] = {}
    for r, n in enumerate(t.names):
        if n in first:
            raise DatasetError(f"{t.path}:{r + 2}: image {n} again (its first row is line {first[n] + 2})")
        first[n] = r
    want = set(names)
    for r, n in enumerate(t.names):
        if n not in want:
            raise DatasetError(f"{t.path}:{r + 2}: image {n!r} is not one of the dataset's images")
    missing = [n for n in names if n not in first]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise DatasetError(f"{t.path}: no row for image {missing[0]}{more}")
    return np.array([first[n] for n in names], dtype=np.int64)


def read_survey(d: Dataset) -> dict[int, np.ndarray]:
    """``markers/survey.csv``: marker id -> its four corners ``(4, 3)`` in w (m), ArUco order."""
    t = d.csv("markers/survey.csv")
    corner = t.col("corner").astype(int)
    if np.any((corner < 0) | (corner > 3)):
        raise DatasetError(f"{t.path}: column 'corner' must be 0..3")
    xyz = t.cols("X_m", "Y_m", "Z_m")
    survey: dict[int, np.ndarray] = {}
    line: dict[tuple[int, int], int] = {}
    for r, (mid, c, X) in enumerate(zip(t.names, corner, xyz)):
        try:
            key = int(mid)
        except ValueError:
            raise DatasetError(f"{t.path}:{r + 2}: marker id {mid!r} is not an integer") from None
        if (key, int(c)) in line:
            raise DatasetError(f"{t.path}:{r + 2}: marker {key} corner {c} again (first at line {line[(key, int(c))]})")
        line[(key, int(c))] = r + 2
        survey.setdefault(key, np.full((4, 3), np.nan))[c] = X
    for key, C in survey.items():
        if not np.all(np.isfinite(C)):
            raise DatasetError(f"{t.path}: marker {key} lacks one of its four corners")
    count = d.json("markers/survey.json")["count"]
    if len(survey) != count:
        raise DatasetError(f"{t.path}: {len(survey)} markers, but markers/survey.json says {count}")
    return survey
