"""Two runs compared as the same run: every series and metric, the wall-clock timings aside."""

from __future__ import annotations

import dataclasses
import json

import numpy as np


def _timing(name: str) -> bool:
    return name.endswith("_time") or name.endswith("_time_ms")


def assert_same_trace(a, b) -> None:
    """Every series of two traces equal (NaN where NaN), the controller's wall-clock
    timings aside."""
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, dict):
            assert set(x) == set(y), f.name
            for k in x:
                if not _timing(k):
                    np.testing.assert_array_equal(x[k], y[k], err_msg=f"{f.name}.{k}")
        else:
            np.testing.assert_array_equal(x, y, err_msg=f.name)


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
