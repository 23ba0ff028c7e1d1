"""The per-draw caches of ``DIR/at/seeds/`` and ``DIR/nav/seeds/``.

Each kept draw is a JSON file ``{"inputs": KEY, "run": {...}}``; ``KEY`` names the content
of everything the draw read (the dataset's verified manifest, the matching outputs'
sha256, the settings, the cache format). A draw is reused only under the same key; a
damaged file is deleted and the draw recomputed.
"""

from __future__ import annotations

import json
from pathlib import Path


def cached_draw(path: Path, key: str) -> dict | None:
    """The kept draw at ``path`` if it is whole and was computed from inputs ``key``, else None."""
    try:
        rec = json.loads(Path(path).read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        Path(path).unlink(missing_ok=True)
        return None
    if not isinstance(rec, dict) or rec.get("inputs") != key or not isinstance(rec.get("run"), dict):
        return None
    return rec["run"]
