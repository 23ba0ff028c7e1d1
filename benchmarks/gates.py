"""Two-sided accuracy gates on a report's metrics (``uavbench gate DIR``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .spec import Gate


@dataclass(frozen=True)
class GateResult:
    gate: Gate
    value: float | None  # the gated statistic, None if the report lacks it
    passed: bool
    message: str  # one line


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def check(metrics: dict, gates: list[Gate]) -> list[GateResult]:
    """Evaluate every gate against report.json's ``metrics`` (name -> {value, unit, seeds})."""
    out = []
    for g in gates:
        label = f"{g.metric} ({g.stat})"
        band = f"[{_fmt(g.min)}, {_fmt(g.max)}] {g.unit}"
        m = metrics.get(g.metric)
        if not isinstance(m, dict) or "unit" not in m:
            if m is not None:
                out.append(GateResult(g, None, False, f"{label}: malformed in the report (expected value and unit)"))
                continue
            out.append(GateResult(g, None, False, f"{label}: not in the report (a metric name from report.json)"))
            continue
        if m["unit"] != g.unit:
            out.append(GateResult(g, None, False, f"{label}: the gate is in {g.unit}, the metric in {m['unit']}"))
            continue
        v = m.get("value") if g.stat == "value" else (m.get("seeds") or {}).get(g.stat)
        if v is None and m.get("not_computed"):
            out.append(GateResult(g, None, False, f"{label}: not computed: {m['not_computed']}"))
            continue
        if v is None:
            out.append(GateResult(g, None, False, f"{label}: no {g.stat} in the report (run more seeds?)"))
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            out.append(GateResult(g, None, False, f"{label}: {v!r} in the report is not a number"))
            continue
        v = float(v)
        if not math.isfinite(v):
            out.append(GateResult(g, None, False, f"{label} = {v}: not a finite number, outside {band}"))
            continue
        if v < g.min:
            msg = f"{label} = {_fmt(v)} {g.unit}: below its band {band} by {_fmt(g.min - v)} {g.unit}"
        elif v > g.max:
            msg = f"{label} = {_fmt(v)} {g.unit}: above its band {band} by {_fmt(v - g.max)} {g.unit}"
        else:
            msg = f"{label} = {_fmt(v)} {g.unit}: inside {band}"
        out.append(GateResult(g, v, g.min <= v <= g.max, msg))
    return out
