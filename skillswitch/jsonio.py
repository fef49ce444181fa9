"""Strict JSON out: what `--json` prints and the JSON files the apps write.

Python's `json` writes NaN and Infinity, which are not JSON and which strict
parsers (jq, JavaScript's JSON.parse, Go, Rust) reject.  A metric that is not
a number (no episode moved far enough for a cost of transport, say) is null.
"""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def strict(value: Any) -> Any:
    """`value` with every non-finite float replaced by None and numpy scalars and arrays as Python values."""
    if isinstance(value, dict):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, **kwargs) -> str:
    """`json.dumps` of `strict(value)`; never writes NaN or Infinity."""
    return json.dumps(strict(value), allow_nan=False, **kwargs)
