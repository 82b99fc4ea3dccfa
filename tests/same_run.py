"""Two runs compared as the same run: every series and metric, the wall-clock timings aside."""

from __future__ import annotations

import json

from sim.trace import differences


def assert_same_trace(a, b) -> None:
    """Every series of two traces equal (NaN where NaN), the controller's wall-clock
    timings aside (:func:`sim.trace.differences`)."""
    assert differences(a, b) == []


def _timing(name: str) -> bool:
    return name.endswith("_time") or name.endswith("_time_ms")


def _untimed(metrics: dict) -> dict:
    out = {}
    for k, v in metrics.items():
        if k == "wall_time_s" or _timing(k):
            continue
        out[k] = _untimed(v) if isinstance(v, dict) else v
    return out


def untimed(metrics: dict) -> str:
    """A metrics dict as sorted JSON text (as written to disk: NaN as NaN, arrays as
    lists), its wall-clock timings left out."""
    return json.dumps(_untimed(metrics), sort_keys=True, default=lambda x: x.tolist())
