"""JSON-safe values: JSON has no NaN or infinity (shared by the commands and the studies)."""

from __future__ import annotations

import math
from typing import Any


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float in it (in dict values, lists and tuples too) as
    None: JSON has no NaN or infinity, so a metric that was not reached becomes null
    (``"locked_window_s": [null, 0.01]``)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj
