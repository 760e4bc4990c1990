"""Non-finite numbers in nested results: found once, for the driver's check and the JSON writer."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite"]


def finite(obj, where: str = "", replaced: list | None = None):
    """``obj`` with every NaN/±Inf (float, numpy scalar or array entry) replaced by ``None``;
    the dotted paths of the replacements are appended to ``replaced``."""
    if isinstance(obj, dict):
        return {k: finite(v, f"{where}.{k}" if where else str(k), replaced) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v, f"{where}[{i}]", replaced) for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return finite(obj.tolist(), where, replaced)
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        if replaced is not None:
            replaced.append(where)
        return None
    return obj
