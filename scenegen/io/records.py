"""The one reader of the project's JSON files: parsed strictly, checked against a schema.

Every JSON file the project reads (the dataset's, the stages' summaries and caches, reports,
peer summaries, records of exports) goes through :func:`read_json` with the schema of its kind,
so a field read from the result is there and of its type, and anything else is refused in one
line naming the file, the line (for syntax) or the field. ``tests/test_readers.py`` walks the
code and fails on a JSON decode anywhere but here.

A schema is:
- a type: ``str``, ``int`` (not a bool), ``bool``, :data:`NUM` (a finite number), ``dict`` or
  ``list`` (any such value: a part the reader does not look into), ``None`` (JSON null);
- ``[item, n]``: a list of ``n`` items (``n`` None: any length);
- a dict ``{"key": schema}``: an object with these keys (``"?key"``: checked when present;
  extra keys are allowed, they are documentation), or ``{"*": schema}``: an object whose every
  value fits ``schema`` (a map keyed by names);
- a tuple of schemas: any one of them (``(NUM, None)``: a number or null).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from ..errors import DatasetError

NUM = float  # in a schema: a finite number (int or float, never a bool)
_MISSING = object()
SEAL = "seal_sha256"  # a sealed record's own field: the sha256 of its canonical JSON without it


def seal_of(obj: dict) -> str:
    """The sha256 of ``obj``'s canonical JSON (sorted keys), its :data:`SEAL` left out."""
    body = {k: v for k, v in obj.items() if k != SEAL}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=False).encode()).hexdigest()


def sealed(obj: dict) -> dict:
    """``obj`` with its seal: a record edited after it was written (a digit changed by hand or by
    a failing disk, a key dropped) no longer matches it. JSON has no checksum of its own, so a
    record whose values are reused or reported (a kept draw, a report, a peer's summary) carries one."""
    return {k: v for k, v in obj.items() if k != SEAL} | {SEAL: seal_of(obj)}


def seal_holds(obj) -> bool:
    return isinstance(obj, dict) and obj.get(SEAL) == seal_of(obj)


class _DuplicateKey(ValueError):
    pass


class _BadConstant(ValueError):
    pass


def _unique_keys(pairs) -> dict:
    """A JSON object's pairs as a dict, refusing a key given twice (json.loads keeps the last)."""
    out = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def _no_constant(name: str):
    raise _BadConstant(name)  # NaN, Infinity: not JSON; our writers refuse them (allow_nan=False)


def _describe(schema) -> str:
    if isinstance(schema, tuple):
        return " or ".join(_describe(s) for s in schema)
    if schema is None:
        return "null"
    if schema is NUM:
        return "a finite number"
    if isinstance(schema, dict):
        return "an object"
    if isinstance(schema, list):
        return "a list" if schema[1] is None else f"a list of {schema[1]}"
    return {int: "an integer", str: "a string", bool: "true or false", list: "a list"}.get(schema, schema.__name__)


def _fits(obj, schema) -> bool:
    try:
        check_json(obj, schema, "")
        return True
    except DatasetError:
        return False


def check_json(obj, schema, where: str, field: str = "", error: type[Exception] = DatasetError) -> None:
    """Refuse ``obj`` unless it fits ``schema`` (module docstring); one line names ``where``
    (the file) and the field."""
    name = field or "the file"
    if isinstance(schema, tuple):
        if not any(_fits(obj, s) for s in schema):
            raise error(f"{where}: field {name!r}: expected {_describe(schema)}, got {obj!r:.60}")
    elif isinstance(schema, dict):
        if not isinstance(obj, dict):
            raise error(f"{where}: {name}: expected a JSON object, got {type(obj).__name__}")
        if "*" in schema:
            for k, v in obj.items():
                check_json(v, schema["*"], where, f"{field}.{k}" if field else k, error)
            return
        for k, sub in schema.items():
            optional = k.startswith("?")  # a field later versions added: checked when present
            k = k.lstrip("?")
            path = f"{field}.{k}" if field else k
            if k not in obj:
                if optional:
                    continue
                raise error(f"{where}: field {path!r} is missing")
            check_json(obj[k], sub, where, path, error)
    elif isinstance(schema, list):
        item, n = schema
        if not isinstance(obj, list) or (n is not None and len(obj) != n):
            raise error(f"{where}: field {name!r}: expected {_describe(schema)}, got {obj!r:.60}")
        for i, v in enumerate(obj):
            check_json(v, item, where, f"{field}[{i}]", error)
    elif schema is None:
        if obj is not None:
            raise error(f"{where}: field {name!r}: expected null, got {obj!r:.60}")
    elif schema is NUM:
        if isinstance(obj, bool) or not isinstance(obj, (int, float)) or not np.isfinite(obj):
            raise error(f"{where}: field {name!r}: expected a finite number, got {obj!r:.60}")
    elif schema is int:
        if isinstance(obj, bool) or not isinstance(obj, int):
            raise error(f"{where}: field {name!r}: expected an integer, got {obj!r:.60}")
    elif not isinstance(obj, schema):
        raise error(f"{where}: field {name!r}: expected {_describe(schema)}, got {type(obj).__name__}")


def parse_json(text: str | bytes, where: str, schema=object, error: type[Exception] = DatasetError):
    """``text`` parsed as strict JSON (no duplicate keys, no NaN or Infinity) and checked
    against ``schema`` (``object``: any JSON value, for a reader that only hashes it)."""
    try:
        obj = json.loads(text, object_pairs_hook=_unique_keys, parse_constant=_no_constant)
    except json.JSONDecodeError as e:
        raise error(f"{where}:{e.lineno}: not valid JSON ({e.msg}, column {e.colno})") from None
    except UnicodeDecodeError:
        raise error(f"{where}: not a text (UTF-8) JSON file") from None
    except _DuplicateKey as e:
        raise error(f"{where}: field {e.args[0]!r} given twice") from None
    except _BadConstant as e:
        raise error(f"{where}: {e.args[0]} is not a JSON number") from None
    except RecursionError:
        raise error(f"{where}: nested too deeply to be one of our files") from None
    if schema is not object:
        check_json(obj, schema, where, error=error)
    return obj


def read_text(path, what: str = "a text file", error: type[Exception] = DatasetError) -> str:
    """The text of the UTF-8 file ``path`` (``what`` it should be, with its article, for the message); a missing,
    unreadable or binary file is one line naming it."""
    path = Path(path)
    try:
        return path.read_text()
    except UnicodeDecodeError as e:
        raise error(f"{path}: not {what} (not UTF-8 text: byte {e.start})") from None
    except IsADirectoryError:
        raise error(f"{path}: a folder, expected {what}") from None
    except FileNotFoundError:
        raise error(f"{path}: missing") from None
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror})") from None


def read_json(path, schema=object, error: type[Exception] = DatasetError, missing=_MISSING):
    """The JSON file ``path`` parsed by :func:`parse_json` and checked against ``schema``;
    ``missing``: what to return when there is no such file (else that is an ``error`` too)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        if missing is not _MISSING:
            return missing
        raise error(f"{path}: missing") from None
    except IsADirectoryError:
        raise error(f"{path}: a folder, expected a JSON file") from None
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror})") from None
    return parse_json(data, str(path), schema, error)


def read_toml(path, schema=object, error: type[Exception] = DatasetError):
    """A TOML file of ours that is not a scenario (those are read by :mod:`scenegen.scenario`,
    which also refuses unknown keys), checked against ``schema``."""
    import tomllib

    path = Path(path)
    try:
        obj = tomllib.loads(path.read_text())
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text (UTF-8) TOML file") from None
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML ({e})") from None
    if schema is not object:
        check_json(obj, schema, str(path), error=error)
    return obj
