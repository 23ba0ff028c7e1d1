"""The package layout's rules, read from the import statements of every module (at the top and
inside functions): the estimators take from scenegen only the geometry, the dataset I/O and the
error type; matching takes what it names here; the shared core (geometry, io, errors) imports
nothing above it; arrows between scenegen's rooms point down."""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

ESTIMATORS_MAY_USE = ("scenegen.errors", "scenegen.geometry", "scenegen.io")
MATCHING_MAY_USE = (
    "scenegen.errors",
    "scenegen.geometry",
    "scenegen.io",
    "scenegen.run.parallel",  # pairs and images as tasks
    "scenegen.run.progress",  # progress lines
    "scenegen.scenario",  # the dataset's scenario.json read back
    "scenegen.world.markers",  # the markers' ArUco dictionary
    "scenegen.world.masks",  # the cause codes of the truth masks
)
# what each room of scenegen may import from scenegen (besides itself)
ROOMS_MAY_USE = {
    "scenegen.errors": (),
    "scenegen.geometry": ("scenegen.errors",),
    "scenegen.io": ("scenegen.errors", "scenegen.geometry"),
    "scenegen.run": ("scenegen.errors", "scenegen.io"),
    "scenegen.survey": ("scenegen.errors", "scenegen.geometry", "scenegen.io"),
}


def _module_name(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute dotted names; ``from P import m`` counts as
    ``P.m``, which is P itself when m is not a module)."""
    name, is_pkg = _module_name(path)
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                sub = f"{mod}.{a.name}"
                file = REPO / sub.replace(".", "/")
                is_module = file.with_suffix(".py").is_file() or file.is_dir()
                out.add(sub if is_module else mod)
    return out


def _within(mod: str, allowed) -> bool:
    return any(mod == a or mod.startswith(a + ".") for a in allowed)


def _violations(package: str, allowed) -> list[str]:
    bad = []
    for path in sorted((REPO / package.replace(".", "/")).rglob("*.py")):
        own = _module_name(path)[0]
        for mod in sorted(imported_modules(path)):
            if _within(mod, ("scenegen",)) and not _within(mod, allowed) and not _within(mod, (package,)):
                bad.append(f"{own} imports {mod}")
    return bad


def test_estimators_take_only_the_shared_core():
    assert _violations("estimators", ESTIMATORS_MAY_USE) == []


def test_matching_takes_what_it_names():
    assert _violations("matching", MATCHING_MAY_USE) == []


@pytest.mark.parametrize("room", sorted(ROOMS_MAY_USE))
def test_arrows_point_down(room):
    if (REPO / (room.replace(".", "/") + ".py")).is_file():  # a module, not a package
        path = REPO / (room.replace(".", "/") + ".py")
        mods = imported_modules(path)
        bad = [f"{room} imports {m}" for m in mods if _within(m, ("scenegen",)) and not _within(m, ROOMS_MAY_USE[room])]
    else:
        bad = _violations(room, ROOMS_MAY_USE[room])
    assert bad == []


def test_the_rules_can_fail(tmp_path, monkeypatch):
    """The walk sees a relative import inside a function, so a rule broken there fails."""
    pkg = tmp_path / "estimators" / "x"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "m.py").write_text("def f():\n    from scenegen.world import terrain\n    from ..x import m\n")
    (tmp_path / "scenegen" / "world").mkdir(parents=True)
    (tmp_path / "scenegen" / "world" / "terrain.py").write_text("")
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    assert _violations("estimators", ESTIMATORS_MAY_USE) == ["estimators.x.m imports scenegen.world.terrain"]


def _readme_row(package: str) -> str:
    text = (REPO / "README.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith(f"| `{package}/` |")]
    assert len(rows) == 1, f"README's layout table has no single row for {package}/"
    return rows[0]


@pytest.mark.parametrize("package, recursive", [("scenegen", True), ("matching", False), ("benchmarks", False)])
def test_readme_layout_names_every_module_and_room(package, recursive):
    """README's layout table is how a newcomer finds a module: every module (and every room, a
    sub-package) of ``package`` is named in its row, so a module added or renamed shows there."""
    named = set(re.findall(r"`([\w/]+)`", _readme_row(package)))
    root = REPO / package
    files = root.rglob("*.py") if recursive else root.glob("*.py")
    missing = sorted(str(p.relative_to(root)) for p in files if p.name != "__init__.py" and p.stem not in named)
    rooms = [p.name for p in root.iterdir() if (p / "__init__.py").exists()]
    missing += sorted(f"{r}/" for r in rooms if f"{r}/" not in named)
    assert missing == []
