"""``uavbench render``: a scenario to a dataset folder, resumable and byte-reproducible.

Order of work: (1) the plan (:mod:`scenegen.plan`), a pure function of the resolved scenario:
camera, flight, sensor draws, marker survey; (2) the metadata files (:mod:`scenegen.metadata`:
EO, GPS, IMU, truth, survey, interchange), written atomically; (3) the frames, in worker processes, each frame's
image and depth followed by a small completion record; (4) ``manifest.json``, once
every frame is there. Re-running the same command skips complete frames.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import platform
import shutil
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .errors import DatasetError, ScenarioError
from .frame import FrameRenderer
from .image_tags import FlightTags
from .io import dataset as ds
from .io import frames as frame_files
from .io import ownership
from .io.records import read_json
from .metadata import metadata_files
from .plan import frame_format, make_plan
from .realism import WORLD_PRESETS
from .run import parallel
from .run.progress import Progress
from .scenario import Scenario, from_dict, to_dict
from .world import masks as masks_mod


def versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version(), "scenegen": __version__}
    for pkg in ("numpy", "scipy", "opencv-contrib-python-headless", "pyrender", "trimesh", "PyOpenGL", "OpenEXR"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


# ----------------------------------------------------------------------------- frames


def frame_needs(s: Scenario, k: int) -> tuple[str, ...]:
    """Files frame k's record must hold besides its image: the cause mask when the world moves."""
    return (f"masks/{frame_files.frame_name(k)}.png",) if masks_mod.wanted(s) else ()


_WORKER: dict = {}


def _render_task(
    scenario_dict: dict, root: str, frames: list[int], parent_pid: int | None, tile_cache: str | None = None
) -> list[dict]:
    """Render and write ``frames`` (one task); the scene is built once per worker process, its
    tile textures shared by every worker through ``tile_cache`` (:mod:`scenegen.run.tile_cache`)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    key = ds.json_text({"scenario": scenario_dict, "tile_cache": tile_cache})
    if _WORKER.get("key") != key:
        if "fr" in _WORKER:
            _WORKER["fr"].close()
        _WORKER.clear()
        _WORKER["key"] = key
        _WORKER["fr"] = FrameRenderer(make_plan(from_dict(scenario_dict)), tile_cache)
        # release the GL context before the interpreter tears down (else PyOpenGL prints
        # its handler table on stdout while deleting it at exit)
        atexit.register(_WORKER["fr"].close)
        _WORKER["tags"] = FlightTags(_WORKER["fr"].plan) if _WORKER["fr"].plan.scenario.camera.metadata else None
    fr, tags = _WORKER["fr"], _WORKER["tags"]
    keep = fr.plan.scenario.render.depth
    fmt = frame_format(fr.plan.scenario)
    out = []
    for k in frames:
        if parent_pid is not None and os.getppid() != parent_pid:  # the parent was killed: stop writing
            os._exit(1)
        rgb, depth = fr.render(k)
        mask = fr.mask(k) if fr.masks else None
        record, exposure = fr.record(k), fr.exposure(k)
        tag = None if tags is None else (lambda data, k=k, e=exposure: tags.embed(data, k, *e))
        out.append(frame_files.write_frame(Path(root), fmt, k, rgb, depth if keep else None, record, mask, tag))
    return out


def _parse_frames(spec: str | None, total: int) -> range:
    if spec is None:
        return range(total)
    try:
        a, b = spec.split(":")
        lo = int(a) if a else 0
        hi = int(b) if b else total
    except ValueError:
        raise ScenarioError(f"--frames: expected A:B with integers, got {spec!r}") from None
    if not (0 <= lo < hi <= total):
        raise ScenarioError(f"--frames: expected 0 <= A < B <= {total}, got {spec!r}")
    return range(lo, hi)


def _same_scenario(path: Path, s: Scenario) -> bool:
    """True if ``path`` (a dataset's scenario.json) resolves to ``s``: written by an older
    version that lacked a field whose default ``s`` keeps, it is the same dataset. A world
    table it lacks (``[foliage]``, ``[water]``, ...) is that effect switched off, not the
    preset's: the effect did not exist when the dataset was made."""
    try:
        data = read_json(path, dict)
        for name in WORLD_PRESETS:
            data.setdefault(name, {"enabled": False})
        return from_dict(data) == s
    except (ScenarioError, DatasetError, ValueError, TypeError):
        return False


def _how_it_differs(path: Path, s: Scenario) -> str:
    """`` (...)``: the folder's scenario and seed beside the run's, and the tables whose settings
    differ; empty when ``path`` cannot be read as a scenario."""
    try:
        old = read_json(path, ds.JSON_SCHEMAS["scenario.json"])
    except DatasetError:
        return ""
    name, seed = old["name"], old["seed"]
    new = to_dict(s)
    tables = sorted(
        k for k in set(old) | set(new) if k not in ("name", "description", "seed") and old.get(k) != new.get(k)
    )
    shown = ", ".join(tables[:6]) + (", ..." if len(tables) > 6 else "")
    return (
        f" ('{name}' seed {seed}; this run: '{s.name}' seed {s.seed}"
        + (f"; other settings in: {shown}" if tables else "")
        + ")"
    )


def claim_folder(root: Path, s: Scenario, scenario_json: bytes | None = None) -> None:
    """Refuse to write the dataset of ``s`` into ``root`` unless the folder is new, empty, or
    already holds this scenario's dataset (resume): never into a file, another scenario's
    dataset, or a folder of someone else's files."""
    root = Path(root)
    if not ownership.claim(root, "dataset"):  # new, or empty but for our own temporaries
        return
    existing = root / ownership.DATASET_RECORD
    if existing.is_file():
        if scenario_json is None:
            scenario_json = ds.json_text(to_dict(s)).encode()
        if existing.read_bytes() != scenario_json and not _same_scenario(existing, s):
            raise DatasetError(
                f"{root}: holds a dataset of another scenario or seed{_how_it_differs(existing, s)}; "
                "choose another --out or delete the folder"
            )


@dataclass(frozen=True)
class RenderResult:
    root: Path
    frames_total: int
    frames_rendered: int
    complete: bool


TILE_CACHE = "cache/tiles"  # a dataset's own tile cache, removed when its render completes


def render_dataset(
    s: Scenario, out, frames: str | None = None, workers: int | None = None, progress_stream=None, executor=None,
    tile_cache=None,
) -> RenderResult:  # fmt: skip
    """Render (or resume) the dataset of scenario ``s`` into ``out``; frames run as tasks on
    ``executor`` (default: a local pool of ``workers`` processes, see :mod:`scenegen.run.parallel`).
    Tile textures are made once and shared by the workers in ``tile_cache`` (a folder, kept:
    datasets of the same world can share it), by default in ``out/cache/tiles`` (removed
    when the render completes)."""
    root = Path(out)
    own_cache = tile_cache is None
    cache_dir = root / TILE_CACHE if own_cache else Path(tile_cache)
    plan = make_plan(s)
    want = _parse_frames(frames, plan.frames)
    meta = metadata_files(plan)
    claim_folder(root, s, meta["scenario.json"])
    if (root / ds.MANIFEST).is_file():
        (root / ds.MANIFEST).unlink()  # re-validated and re-written at the end
    ds.remove_stale_temporaries(*frame_files.dataset_folders(root, meta))  # left by a killed run
    for rel, data in meta.items():
        p = root / rel
        if not (p.is_file() and p.read_bytes() == data):
            if rel == "scenario.json" and p.is_file() and _same_scenario(p, s):
                # written by a version that lacked a field whose default s keeps: the same
                # dataset, and rewriting it would change the dataset's content key and so
                # throw away every result computed from it (matching, AT draws)
                continue
            ds.atomic_write_bytes(p, data)
    records: dict[int, dict] = {}
    for k in want:
        r = frame_files.frame_done(root, k, frame_needs(s, k), s.camera.metadata)
        if r is not None:
            records[k] = r
    todo = [k for k in want if k not in records]
    if todo:
        prog = Progress("render frames", len(todo), progress_stream)
        with contextlib.ExitStack() as stack:
            ex = executor
            if ex is None:
                n = max(1, min(workers or s.render.workers or parallel.cores(), len(todo)))
                ex = stack.enter_context(parallel.pool(n))
            parent = os.getpid() if parallel.is_local(ex) else None
            # small tasks (about 4 frames): even load and a live progress line; the scene is
            # built once per worker process, not per task
            size = max(1, min(4, len(todo) // 8))
            chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
            sd, cd = to_dict(s), str(cache_dir.resolve())
            futs = [ex.submit(_render_task, sd, str(root), [int(k) for k in c], parent, cd) for c in chunks]
            checked_disk = False
            for fut in as_completed(futs):
                recs = fut.result()  # re-raises a worker's exception
                for rec in recs:
                    records[rec["frame"]] = rec
                    prog.update()
                if not checked_disk and recs:  # once, from the first frames' sizes
                    checked_disk = True
                    size = sum((root / rel).stat().st_size for rec in recs for rel in rec["files"]) / len(recs)
                    warning = ds.disk_shortfall(root, size, len(todo) - prog.done)
                    if warning:
                        print(warning, file=prog.stream, flush=True)
    for k in range(plan.frames):
        if k not in records:
            r = frame_files.frame_done(root, k, frame_needs(s, k), s.camera.metadata)
            if r is not None:
                records[k] = r
    complete = len(records) == plan.frames
    if complete:
        write_manifest(root, s, records, sorted(meta))
        if own_cache:
            shutil.rmtree(root / "cache", ignore_errors=True)
    return RenderResult(root, plan.frames, len(todo), complete)


def write_manifest(root: Path, s: Scenario, records: dict[int, dict], meta: list[str]) -> dict:
    """Write ``manifest.json`` over the dataset's own files (metadata ``meta``, frames and
    their records; anything else in the folder is not part of it). Frame files take their
    hashes from their verified records."""
    files = {}
    for rel in meta:
        files[rel] = {"sha256": ds.sha256_file(root / rel), "bytes": (root / rel).stat().st_size}
    for k in sorted(records):
        for rel, h in sorted(records[k]["files"].items()):
            files[rel] = {"sha256": h, "bytes": (root / rel).stat().st_size}
        rel = frame_files.frame_record_path(root, k).relative_to(root).as_posix()
        files[rel] = {"sha256": ds.sha256_file(root / rel), "bytes": (root / rel).stat().st_size}
    files = dict(sorted(files.items()))
    m = {
        "format": ds.FORMAT,
        "format_version": ds.FORMAT_VERSION,
        "scenario": to_dict(s),
        "seed": s.seed,
        "versions": versions(),
        "frames": len(records),
        "files": files,
        "units": "SI and radians unless a column name says _deg; see docs/dataset.md",
    }
    ds.atomic_write_text(root / ds.MANIFEST, ds.json_text(m))
    return m
