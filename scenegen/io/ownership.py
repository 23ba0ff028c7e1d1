"""Which folders and files are ours to write: the rule every command's outputs go through.

A folder is **managed** by uavbench when it holds one of our records:

| kind | record | written |
| --- | --- | --- |
| dataset (``render``, ``run``) | ``scenario.json`` | first, before any frame (the manifest last) |
| export (``export``) | ``export.json``, ``"format": "uavbench-export"`` | with its files' hashes |
| ablation (``ablate``) | ``ablation.json``, ``"format": "uavbench-ablation"`` | first, then after every row |
| product score (``score --dsm --out``) | ``product_score.json``, ``"format": "uavbench-product-score"`` | first |

- :func:`claim` lets a command write a folder of its kind only when the folder is new, empty,
  or holds that kind's record. *Empty* means empty: a ``.git/`` or a ``.notes`` counts, and the
  only entries that do not are our own atomic writers' temporaries (:func:`is_temporary`), which
  a killed first write can leave behind.
- :func:`check_output_file` refuses an output file (``--json`` and the like) inside a managed
  folder, so no option can overwrite a dataset's truth or a run's report.
- :func:`check_not_inside` refuses a new folder inside a dataset or an export.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import DatasetError
from .dataset import is_temporary
from .records import read_json

DATASET_RECORD = "scenario.json"
EXPORT_RECORD = "export.json"
ABLATION_RECORD = "ablation.json"
PRODUCT_SCORE_RECORD = "product_score.json"
_FORMATS = {EXPORT_RECORD: "uavbench-export", ABLATION_RECORD: "uavbench-ablation",
            PRODUCT_SCORE_RECORD: "uavbench-product-score"}  # fmt: skip
KINDS = {"dataset": DATASET_RECORD, "export": EXPORT_RECORD, "ablation": ABLATION_RECORD,
         "product score": PRODUCT_SCORE_RECORD}  # fmt: skip


def _real(path) -> Path:
    """``path`` absolute with its links followed; a link loop is left as it is (no error)."""
    return Path(os.path.realpath(os.path.abspath(path)))


def holds_record(folder: Path, kind: str) -> bool:
    """True if ``folder`` holds the record of a ``kind`` folder (:data:`KINDS`); an export's or
    an ablation's record must also name its format (a user's own ``export.json`` is not ours)."""
    rec = Path(folder) / KINDS[kind]
    if not rec.is_file():
        return False
    if rec.name not in _FORMATS:
        return True
    try:
        data = read_json(rec, {"format": str})
    except DatasetError:
        return False  # a user's file of that name: not our record
    return data["format"] == _FORMATS[rec.name]


def kind_of(folder: Path) -> str | None:
    """The kind of managed folder ``folder`` is (``dataset``, ``export``, ``ablation``), or None."""
    for kind in KINDS:
        if holds_record(folder, kind):
            return kind
    return None


def managing_folder(path, kinds=("dataset", "export", "ablation")) -> tuple[Path, str] | None:
    """The nearest folder above ``path`` (not ``path`` itself) that is managed as one of ``kinds``,
    with its kind; None if there is none."""
    for parent in _real(path).parents:
        for kind in kinds:
            if holds_record(parent, kind):
                return parent, kind
    return None


def check_output_file(path, option: str) -> Path:
    """Refuse an output file that lies inside a dataset, a run, an export or an ablation folder
    (it would overwrite or add to what uavbench manages there), or that is a folder."""
    p = Path(path)
    if p.is_symlink() and not p.exists():
        raise DatasetError(f"{option}: {path} is a link that leads nowhere (a loop, or its target is gone)")
    inside = managing_folder(p)
    if inside is not None:
        raise DatasetError(
            f"{option}: {path} is inside the {inside[1]} {inside[0]}, which uavbench manages; choose a path outside it"
        )
    if p.is_dir():
        raise DatasetError(f"{option}: {path} is a folder, not a file")
    return p


def check_not_inside(folder, option: str, kinds=("dataset", "export")) -> None:
    """Refuse a folder to be written inside a dataset or an export (``render --out DATA/images``)."""
    inside = managing_folder(folder, kinds)
    if inside is not None:
        raise DatasetError(f"{option}: {folder} is inside the {inside[1]} {inside[0]}; choose a folder outside it")


def _a(kind: str) -> str:
    return ("an " if kind[0] in "aeiou" else "a ") + kind


def claim(folder, kind: str, option: str = "--out") -> bool:
    """May a ``kind`` folder be written at ``folder``? It may when the folder does not exist, is
    empty but for our own temporaries, or holds the record of a ``kind`` folder; otherwise one
    line says why not. Returns True when the folder already holds that record (a resume)."""
    folder = Path(folder)
    if folder.is_symlink() and not folder.exists():
        raise DatasetError(f"{option}: {folder} is a link that leads nowhere (a loop, or its target is gone)")
    if folder.exists() and not folder.is_dir():
        raise DatasetError(f"{option}: {folder} is a file, not a folder")
    check_not_inside(folder, option)
    if not folder.is_dir():
        return False
    if holds_record(folder, kind):
        return True
    other = kind_of(folder)
    if other is not None:
        raise DatasetError(f"{option}: {folder} holds {_a(other)}, not {_a(kind)}; choose another folder")
    entries = sorted(e.name for e in folder.iterdir() if not is_temporary(e.name))
    if entries:
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise DatasetError(
            f"{option}: {folder} is not empty and holds no {kind} of uavbench (no {KINDS[kind]}; it holds {shown}); "
            "choose a new or empty folder"
        )
    return False
